"""Benchmark of the tangent-dynamics sampler (one core), and the exponent sum against the solver.

Throughput (M particle-steps/s, best of 3) of :func:`fokker_planck.dynamics.lyapunov.lyapunov_exponents`
for the rigid body I = (1, 2, 3), c = 1, θ = σ = 0.5, dt = 0.1, both schemes, interleaved with
the plain sampler's runs of the same size (so that the ratio is measured under the same load;
target: ≥ 8 M particle-steps/s for the rigid body).  On a shared machine the wall-time figure
depends on the load; the throughput per CPU second of the process (time.process_time) does not
as much, and both are recorded.  Then the exponent sum of the Strang scheme
(dt = 0.1, 4,000 particles to t = 100, burn-in 10) against exponent_sum_prediction at eight
(θ, σ) points, with the β-off-by-5 % alternative's z; and the heavy top's four exponents.

Prints its figures and writes them, with the machine, versions and load average, to
validation/results/benchmarks-lyapunov.json.  Run:
    .venv/bin/python validation/bench_lyapunov.py [--skip-sums]
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # measure this checkout's package, not whichever one is installed

import fokker_planck as fp  # noqa: E402
from fokker_planck.io.files import write_json  # noqa: E402
from fokker_planck.dynamics.lyapunov import compare_exponent_sum, exponent_sum_prediction, lyapunov_exponents  # noqa: E402
from fokker_planck.systems.laws import GibbsDensity  # noqa: E402
from fokker_planck.io.provenance import provenance  # noqa: E402

OUT = ROOT / "validation" / "results" / "benchmarks-lyapunov.json"
SCHEMES = ("lie-trotter", "strang")
TARGET_M_PER_S = 8.0
SUM_POINTS = ((0.5, 0.5), (1.0, 0.5), (1.5, 0.5), (0.5, 1.0), (1.0, 1.0), (0.3, 0.3), (1.0, 0.7), (0.5, 0.3))
I123 = np.array([1.0, 2.0, 3.0])


def rigid(theta: float, sigma: float) -> fp.Model:
    return fp.Model(hamiltonian=fp.rigid_body(I123), noise=fp.Noise.isotropic(sigma), dissipation=fp.Dissipation(theta))


def throughput(system, particles: int, steps: int, dt: float, repeats: int = 3) -> dict:
    """Best of ``repeats`` (M particle-steps/s) of the tangent sampler and the plain sampler, interleaved."""
    for s in SCHEMES:  # compile / load the caches
        lyapunov_exponents(system, particles=64, dt=dt, t_end=10 * dt, burn_in=0.0, seed=0, scheme=s)
        fp.sample(system, particles=64, dt=dt, t_end=dt, seed=0, scheme=s)
    best = {f"{kind}_{s}{per}": 0.0 for kind in ("tangent", "plain") for s in SCHEMES for per in ("", "_per_cpu_s")}
    for k in range(repeats):
        for s in SCHEMES:
            for kind in ("tangent", "plain"):
                c = time.process_time()
                if kind == "tangent":
                    r = lyapunov_exponents(system, particles=particles, dt=dt, t_end=steps * dt, burn_in=0.0, seed=k, scheme=s)
                else:
                    r = fp.sample(system, particles=particles, dt=dt, t_end=steps * dt, seed=k, scheme=s, keep_final=False)
                cpu = time.process_time() - c
                best[f"{kind}_{s}"] = max(best[f"{kind}_{s}"], r.particle_steps_per_s / 1e6)
                best[f"{kind}_{s}_per_cpu_s"] = max(best[f"{kind}_{s}_per_cpu_s"], particles * steps / cpu / 1e6)
    for s in SCHEMES:
        best[f"tangent_over_plain_{s}"] = best[f"tangent_{s}"] / best[f"plain_{s}"]
    return best


def heavy_top() -> dict:
    """The paper's heavy top (I = (1, 2, 3), χ = e₃, mg = 1, θ = 0.2, "Pi.Gamma"): throughput and the four
    exponents at σ = 0.5 and σ = 0.1 (Strang, dt = 0.02, 1,000 particles to t = 100, burn-in 30)."""
    out: dict = {}
    for sigma in (0.5, 0.1):
        ht = fp.HeavyTop(inertia=I123, chi=[0.0, 0.0, 1.0], mg=1.0, sigma=sigma * np.eye(3), theta=0.2)
        r = lyapunov_exponents(ht, particles=1000, dt=0.02, t_end=100.0, burn_in=30.0, seed=1, scheme="strang")
        out[f"sigma_{sigma}"] = {"exponents": r.exponents.tolist(), "standard_errors": r.standard_errors.tolist(), "sum": r.sum,
                                 "sum_standard_error": r.sum_standard_error, "M_per_s": r.particle_steps_per_s / 1e6}
    ht = fp.HeavyTop(inertia=I123, chi=[0.0, 0.0, 1.0], mg=1.0, sigma=0.5 * np.eye(3), theta=0.2)
    for s in SCHEMES:
        c = time.process_time()
        r = lyapunov_exponents(ht, particles=20_000, dt=0.01, t_end=0.5, burn_in=0.0, seed=0, scheme=s)
        out[f"tangent_{s}_M_per_s"] = r.particle_steps_per_s / 1e6
        out[f"tangent_{s}_M_per_cpu_s"] = 20_000 * r.steps / (time.process_time() - c) / 1e6
    out["run"] = {"scheme": "strang", "dt": 0.02, "particles": 1000, "t_end": 100.0, "burn_in": 30.0, "seed": 1}
    return out


def sums() -> list[dict]:
    out = []
    for theta, sigma in SUM_POINTS:
        model = rigid(theta, sigma)
        pred = exponent_sum_prediction(model, lmax=40)
        r = lyapunov_exponents(model, particles=4000, dt=0.1, t_end=100.0, burn_in=10.0, seed=1, scheme="strang")
        cmp = compare_exponent_sum(r, pred)
        wrong = GibbsDensity(hamiltonian=model.hamiltonian, beta=1.05 * 2 * theta / sigma**2, radius=1.0)
        alt = -theta * (np.sum(1 / I123) - 6 * float(wrong.expectation(model.hamiltonian.value)))
        z_alt = compare_exponent_sum(r, alt).z
        out.append({"theta": theta, "sigma": sigma, "top_exponent": r.top, "top_standard_error": float(r.standard_errors[0]),
                    "exponents": r.exponents.tolist(), "sum": r.sum, "sum_standard_error": r.sum_standard_error,
                    "predicted": pred.value, "prediction_error": pred.error, "mean_energy": pred.mean_energy, "z": cmp.z,
                    "agrees": cmp.agrees, "beta_off_5pc_predicted": alt, "beta_off_5pc_z": z_alt, "beta_off_5pc_rejected": abs(z_alt) > 4})
    return out


def main(*, with_sums: bool = True) -> dict:
    res: dict = {"provenance": provenance(), "package": str(Path(fp.__file__).parent), "load_average_at_start": os.getloadavg()}
    res["rigid_body_M_per_s"] = throughput(rigid(0.5, 0.5), 200_000, 100, 0.1)
    res["target_M_per_s"] = TARGET_M_PER_S
    res["heavy_top"] = heavy_top()
    if with_sums:
        res["exponent_sums"] = sums()
        res["exponent_sum_run"] = {"scheme": "strang", "dt": 0.1, "particles": 4000, "t_end": 100.0, "burn_in": 10.0, "seed": 1, "lmax": 40}
    res["load_average_at_end"] = os.getloadavg()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    write_json(OUT, res)
    return res


if __name__ == "__main__":
    r = main(with_sums="--skip-sums" not in sys.argv)
    print(f"package {r['package']}")
    print(f"load average (1, 5, 15 min) at start {r['load_average_at_start']}, at end {r['load_average_at_end']}")
    v = r["rigid_body_M_per_s"]
    for s in SCHEMES:
        print(f"rigid body, 2e5 particles x 100 steps, {s}: tangent {v[f'tangent_{s}']:.1f} M particle-steps/s of wall time, "
              f"{v[f'tangent_{s}_per_cpu_s']:.1f} per CPU second (target >= {TARGET_M_PER_S:g}); plain sampler {v[f'plain_{s}']:.1f} "
              f"({v[f'plain_{s}_per_cpu_s']:.1f} per CPU s); tangent / plain = {v[f'tangent_over_plain_{s}']:.2f}")
    h = r["heavy_top"]
    print(f"heavy top, tangent sampler: lie-trotter {h['tangent_lie-trotter_M_per_s']:.1f}, strang {h['tangent_strang_M_per_s']:.1f} M particle-steps/s")
    for sg in ("0.5", "0.1"):
        e = h[f"sigma_{sg}"]
        print(f"heavy top theta 0.2 sigma {sg}: exponents " + ", ".join(f"{x:+.4f}" for x in e["exponents"])
              + f" (± {max(e['standard_errors']):.4f}); sum {e['sum']:+.4f} ± {e['sum_standard_error']:.4f}")
    for p in r.get("exponent_sums", []):
        print(f"theta {p['theta']:.1f} sigma {p['sigma']:.1f}: lambda_1 = {p['top_exponent']:+.4f} ± {p['top_standard_error']:.4f}, "
              f"sum {p['sum']:+.5f} ± {p['sum_standard_error']:.5f} vs solver {p['predicted']:+.5f} (z = {p['z']:+.2f}); "
              f"beta +5 %: {p['beta_off_5pc_predicted']:+.5f}, z = {p['beta_off_5pc_z']:+.1f}")
    print(f"wrote {OUT}")
