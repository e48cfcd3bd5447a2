"""The weak order of the driven sampler, measured against the solver's periodic state (issue 11).

A magnet at a low barrier under B(t) = B₁e cos ωt: the first harmonic m₁ of ⟨m·e⟩(t) from the sampler
(:class:`~fokker_planck.sampling.sde.HarmonicAverage` over whole periods after a burn-in; CLT standard errors
across paths) against the harmonic-balance periodic state (:meth:`MagnetProblem.periodic_state`, to 1e-10).
The bias b(dt) = m₁(dt) - m₁ (complex) is projected on the direction of the bias at the largest step
(signed, so noise does not inflate it as it does a modulus) and fitted as C dt^p by weighted least
squares in log-log over the steps where it stands above 3 standard errors; p is the measured weak
order (declared: Strang 2, Lie–Trotter 1), with the standard error of the fitted slope; the local
slopes between successive steps are reported too.  The burn-in (8 periods ≈ 12 relaxation times)
leaves an initial bias ≈ e^-12, far below the standard errors.  Also the speed of the driven Strang kernel against the static one.

Run:  python validation/bench_magnet_sampler.py [--particles N]   (about 2 min on one free core)
Writes validation/results/magnet_sampler.json.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from fokker_planck.magnets import Magnet, MagnetProblem, UniaxialAnisotropy
from fokker_planck.sampling.sde import HarmonicAverage, PeriodicDrive, sample
from fokker_planck.io.provenance import provenance

OUT = Path(__file__).resolve().parent / "results" / "magnet_sampler.json"


class _Mz:
    def __call__(self, X):
        return X[:, 2]


def magnet(alpha: float) -> Magnet:
    # barrier K1 V/kT = 3 at 300 K with V = 1.2e-24 m^3
    kT = 1.380649e-23 * 300.0
    return Magnet(anisotropy=UniaxialAnisotropy(k1=3.0 * kT / 1.2e-24), volume=1.2e-24, saturation_magnetisation=4.8e5, temperature=300.0, damping=alpha)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--particles", type=int, default=2**18)
    ap.add_argument("--alpha", type=float, default=1.0)
    ap.add_argument("--xi", type=float, default=2.0, help="mu B1 / kT")
    ap.add_argument("--omega-tau", type=float, default=1.0, help="omega tau_N")
    ap.add_argument("--periods", type=int, default=8)
    ap.add_argument("--burn-periods", type=int, default=8)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--dts", default="strang:0.25,0.125,0.0625;lie-trotter:0.0375,0.019")
    args = ap.parse_args()
    m = magnet(args.alpha)
    B1 = args.xi * m.thermal_energy / m.moment
    w = args.omega_tau / m.neel_time
    mp = MagnetProblem(m, lmax="auto", tol=1e-10)
    t0 = time.perf_counter()
    ps = mp.periodic_state(amplitude=B1, frequency=w, direction=[0, 0, 1.0])
    solver_s = time.perf_counter() - t0
    ref = complex(ps.harmonics[1, 2])
    drive = PeriodicDrive.from_magnet(mp.mapping, amplitude=B1, frequency=w, direction=[0, 0, 1.0])
    P = drive.period
    rel = mp.relaxation(k=1)
    rows = []
    for part in args.dts.split(";"):
        scheme, dts = part.split(":")
        for dt0 in map(float, dts.split(",")):
            n_rec = max(1, math.ceil(P / dt0 / 16))  # record every n_rec steps: 16 records per period, dt <= dt0
            steps_per_period = 16 * n_rec
            dt = P / steps_per_period
            acc = lambda: HarmonicAverage(_Mz(), frequency=drive.frequency, harmonics=1, t_start=args.burn_periods * P)  # noqa: E731
            t1 = time.perf_counter()
            r = sample(mp.mapping.model, particles=args.particles, dt=dt, t_end=(args.burn_periods + args.periods) * P, seed=args.seed, scheme=scheme,
                       accumulators=[acc], record_every=n_rec, keep_final=False, drive=drive)
            wall = time.perf_counter() - t1
            h = r.accumulators[0]
            m1 = complex(h.harmonics()[1, 0])
            b = m1 - ref
            first = [q for q in rows if q["scheme"] == scheme]
            u = b / abs(b) if not first else complex(*first[0]["direction"])
            # projection Re(b ū) = u_r Re b + u_i Im b, Re m₁ = C/2, Im m₁ = -S/2 (features 1, 2 of the accumulator)
            g = np.array([0.5 * u.real, -0.5 * u.imag])
            se = float(math.sqrt(g @ h.cov[1:3, 1:3] @ g))
            bias = float((b * u.conjugate()).real)
            rows.append({"scheme": scheme, "dt": dt, "dt_omega": dt * drive.frequency, "m1": [m1.real, m1.imag], "direction": [u.real, u.imag],
                         "bias": bias, "standard_error": se, "wall_s": wall, "particle_steps_per_s": r.particle_steps_per_s})
            print(f"{scheme:12s} dt = {dt:.4f}  m1 = {m1.real:+.5f}{m1.imag:+.5f}i  projected bias = {bias:.3e} ± {se:.1e}  ({wall:.1f} s)", flush=True)
    fits = {}
    for scheme in {r["scheme"] for r in rows}:
        mine = [r for r in rows if r["scheme"] == scheme]
        local = [math.log(a["bias"] / b["bias"]) / math.log(a["dt"] / b["dt"]) if a["bias"] > 0 and b["bias"] > 0 else None for a, b in zip(mine, mine[1:])]
        pts = [(r["dt"], r["bias"], r["standard_error"]) for r in mine if r["bias"] > 3 * r["standard_error"]]
        if len(pts) >= 2:
            x = np.log([p[0] for p in pts])
            y = np.log([p[1] for p in pts])
            sw = np.array([p[1] / p[2] for p in pts]) ** 2  # weights 1/var(log bias) ≈ (bias/se)²
            X = np.stack([np.ones_like(x), x], axis=1)
            cov = np.linalg.inv(X.T @ (sw[:, None] * X))
            coef = cov @ (X.T @ (sw * y))
            fits[scheme] = {"order": float(coef[1]), "order_se": float(math.sqrt(cov[1, 1])), "points": len(pts), "local_slopes": local}
        else:
            fits[scheme] = {"order": None, "points": len(pts), "note": "bias not above 3 s.e. at two steps", "local_slopes": local}
        print(scheme, fits[scheme])
    # speed: the driven Strang kernel against the static one at the same step
    speed = {}
    for name, d in (("static", None), ("driven", drive)):
        t1 = time.perf_counter()
        r = sample(mp.mapping.model, particles=2**17, dt=0.05, t_end=20.0, seed=1, scheme="strang", keep_final=False, drive=d)
        speed[name] = r.particle_steps_per_s
    print("particle-steps/s", speed)
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps({"magnet": m.describe(), "xi1": args.xi, "omega_tau_N": args.omega_tau, "period_tau_N": P,
                               "relaxation_time_tau_N": rel.relaxation_time / m.neel_time, "solver_m1": [ref.real, ref.imag],
                               "solver_converged": ps.converged, "solver_s": solver_s, "particles": args.particles, "seed": args.seed,
                               "burn_in_periods": args.burn_periods, "periods": args.periods, "rows": rows, "fits": fits,
                               "particle_steps_per_s": speed, "provenance": provenance()}, indent=1))


if __name__ == "__main__":
    main()
