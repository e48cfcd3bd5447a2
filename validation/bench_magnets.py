"""Benchmark of the magnet layer (issue 11 targets): a magnetisation curve, τ_int and λ₁ at 40 kT, χ(ω), periodic
states under an AC field at 20 kT (ωτ_N = 0.1; along the axis and at 45°; checked against K + 6 harmonics and lmax + 8).

The curve takes ⟨m⟩ from the Gibbs law (checked against the steady state at 3 fields inside the call, and at 10
more here); χ(ω) comes from the reduced model (checked against direct solves at 2 frequencies inside the call,
and at 10 more here).

Prints its figures and writes them, with the machine and versions, to
validation/results/benchmarks-magnets.json.  Run:  .venv/bin/python validation/bench_magnets.py
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
from scipy.integrate import quad

from fokker_planck import magnets as mg
from fokker_planck.io.files import write_json
from fokker_planck.io.provenance import provenance

OUT = Path(__file__).resolve().parent / "results" / "benchmarks-magnets.json"
T, MS, K1 = 300.0, 4.8e5, 1e4
KT = mg.BOLTZMANN * T


def uniaxial(barrier, *, damping=1.0, xi=0.0, direction=(0.0, 0.0, 1.0)):
    V = barrier * KT / K1
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    return mg.Magnet(anisotropy=mg.UniaxialAnisotropy(k1=K1), volume=V, saturation_magnetisation=MS, temperature=T, damping=damping,
                     field=xi * KT / (MS * V) * d)


def tau_int_exact(s):
    """docs/maths.md §15.4, zero field."""
    kw = dict(epsabs=0.0, epsrel=1e-13, limit=400)
    num = quad(lambda z: (-math.expm1(-s * (1 - z * z))) ** 2 * math.exp(-s * z * z) / (1 - z * z), 0, 1, **kw)[0]
    den = quad(lambda z: z * z * math.exp(-s * (1 - z * z)), 0, 1, **kw)[0]
    return math.exp(s) * num / (2 * s * s * den)


def timed(fn, repeats=3):
    best, out = math.inf, None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main() -> dict:
    res: dict = {"provenance": provenance()}

    # 1. magnetisation curve: 50 fields at 20 kT, field at 30° to the easy axis, to 1e-10: the Gibbs law by cubature,
    #    the steady state (to 1e-10) checked at 3 fields inside the call; then the steady state at 10 fields separately
    direction = np.array((math.sin(math.pi / 6), 0.0, math.cos(math.pi / 6)))
    xis = np.linspace(0.0, 10.0, 50)
    base = uniaxial(20.0, direction=direction)
    fields = np.outer(xis * KT / base.moment, direction)
    L = mg.MagnetProblem(uniaxial(20.0, xi=xis[-1], direction=direction), lmax="auto").lmax  # the most peaked law fixes lmax
    t, cr = timed(lambda: mg.magnetisation_curve(base, fields, lmax=L), repeats=3)
    sub = np.arange(0, 50, 5)
    t_st, st = timed(lambda: mg.magnetisation_curve(base, fields[sub], lmax=L, method="steady"), repeats=1)
    res["magnetisation_curve_20kT"] = {"fields": 50, "lmax": L, "wall_s": t, "target_s": 5.0, "converged": cr.converged, "message": cr.message,
                                       "max_quadrature_error": float(cr.quadrature_error.max()), "checked_fields": list(cr.checked),
                                       "max_steady_minus_curve_at_checks": float(cr.steady_error.max()),
                                       "steady_at_10_fields_wall_s": t_st, "steady_at_10_fields_converged": st.converged,
                                       "max_steady_minus_curve_at_10_fields": float(np.abs(st.mean - cr.mean[sub]).max()),
                                       "m_along_field_at_xi_10": float(cr.projection[-1])}

    # 2. τ_int and λ₁ at 40 kT to 1e-6
    for damping in (1.0, 0.1):
        m = uniaxial(40.0, damping=damping)
        t_int, r = timed(lambda: mg.MagnetProblem(m, lmax="auto").relaxation(k=0))
        t_spec, rs_ = timed(lambda: mg.MagnetProblem(m, lmax="auto").relaxation(k=1), repeats=1)
        ex = tau_int_exact(40.0)
        res[f"relaxation_40kT_alpha_{damping:g}"] = {
            "lmax": r.lmax, "tau_int_reduced": r.integral_time_reduced, "tau_int_exact": ex, "tau_int_relative_difference": r.integral_time_reduced / ex - 1,
            "tau_int_and_block_lambda1_wall_s": t_int, "block_lambda1_reduced": float(-r.block_eigenvalues[0].real * m.neel_time),
            "spectrum_lambda1_reduced": float(-rs_.eigenvalues_reduced[0].real), "with_certified_spectrum_wall_s": t_spec, "target_s": 0.5,
            "converged": bool(r.converged and rs_.converged)}

    # 3. χ(ω) at 200 frequencies
    w = np.logspace(-12, 3, 200)
    oblique = uniaxial(20.0, damping=0.1, xi=2.0, direction=direction)
    L_auto = mg.MagnetProblem(oblique, lmax="auto").lmax
    for name, m, e, L in (("longitudinal 20 kT, zero field", uniaxial(20.0), (0, 0, 1), "auto"),
                          ("oblique probe, 20 kT, field at 30 deg", oblique, (1.0, 0.0, 1.0), "auto"),
                          ("oblique probe, 20 kT, field at 30 deg, lmax auto + 3", oblique, (1.0, 0.0, 1.0), L_auto + 3)):
        P = mg.MagnetProblem(m, lmax=L)
        P.relaxation(k=0, direction=e)  # the steady state and the slow split, set up once
        t, chi = timed(lambda: P.susceptibility(w / m.neel_time, direction=e))
        t_setup, _ = timed(lambda: mg.MagnetProblem(m, lmax=P.lmax).susceptibility(w / m.neel_time, direction=e), repeats=1)
        spot = np.arange(0, 200, 20)
        ref = P.susceptibility(w[spot] / m.neel_time, direction=e, method="fdt")
        res[f"susceptibility {name}"] = {"method": chi.method, "message": chi.message,
                                         "max_reduced_minus_direct_at_10_frequencies": float(np.abs(chi.reduced[spot] - ref.reduced).max() / chi.static),
                                         "frequencies": 200, "lmax": P.lmax, "block_unknowns": P._correlation(np.asarray(e, float) / np.linalg.norm(e)).n_block,
                                         "wall_s": t, "wall_s_with_setup": t_setup, "target_s": 2.0, "converged": chi.converged,
                                         "static_minus_chi_at_lowest": float(abs(chi.reduced[0] - chi.static) / chi.static)}
    # 4. periodic states at 20 kT, B₀ = 0, ωτ_N = 0.1 (B₁ = ξ₁kT/μ), each checked against K + 6 harmonics and lmax + 8
    m = uniaxial(20.0)
    for xi1 in (1.0, 10.0):
        for dname, d in (("axis", (0.0, 0.0, 1.0)), ("45 deg", (1.0, 0.0, 1.0))):
            for tol in (1e-8, 1e-10):
                kw = dict(amplitude=xi1 * KT / m.moment, frequency=0.1 / m.neel_time, direction=d, points=128)
                t_all = time.perf_counter()
                P = mg.MagnetProblem(m, lmax="auto", tol=tol)
                r = P.periodic_state(**kw)
                t_all = time.perf_counter() - t_all
                rK = P.periodic_state(**kw, harmonics=r.harmonic_count + 6)
                rL = mg.MagnetProblem(m, lmax=P.lmax + 8, tol=tol).periodic_state(**kw)
                res[f"periodic_state 20 kT, xi1 {xi1:g} along {dname}, tol {tol:g}"] = {
                    "omega_tau_N": 0.1, "xi1": xi1, "lmax": P.lmax, "harmonics": r.harmonic_count, "unknowns": r.unknowns, "symmetric_sector": r.symmetric,
                    "wall_s": t_all, "target_s": 10.0, "converged": r.converged, "message": r.message, "rounding": r.rounding,
                    "max_mean_change_with_K_plus_6": float(np.abs(rK.mean - r.mean).max()),
                    "max_mean_change_with_lmax_plus_8": float(np.abs(rL.mean - r.mean).max()),
                    "loss_per_cycle_J": r.loss_per_cycle, "m1_along_field": complex(np.asarray(d) @ r.harmonics[1] / np.linalg.norm(d))}
    OUT.parent.mkdir(parents=True, exist_ok=True)
    write_json(OUT, res)
    return res


if __name__ == "__main__":
    r = main()
    c = r["magnetisation_curve_20kT"]
    print(f"magnetisation curve, 50 fields at 20 kT (lmax {c['lmax']}): {c['wall_s']:.2f} s (target 5 s), converged {c['converged']}, "
          f"steady - curve at the 3 checks {c['max_steady_minus_curve_at_checks']:.2g}, at 10 more fields {c['max_steady_minus_curve_at_10_fields']:.2g} "
          f"({c['steady_at_10_fields_wall_s']:.1f} s)")
    for a in ("1", "0.1"):
        v = r[f"relaxation_40kT_alpha_{a}"]
        print(f"40 kT, alpha {a}: tau_int/tau_N = {v['tau_int_reduced']:.15g} (exact {v['tau_int_exact']:.15g}, rel. diff {v['tau_int_relative_difference']:.1e}); "
              f"tau_int + block lambda_1 {v['tau_int_and_block_lambda1_wall_s']:.2f} s (target 0.5 s); with the certified spectrum {v['with_certified_spectrum_wall_s']:.2f} s; "
              f"lambda_1 tau_N block {v['block_lambda1_reduced']:.12g}, spectrum {v['spectrum_lambda1_reduced']:.12g}")
    for k, v in r.items():
        if k.startswith("susceptibility"):
            print(f"{k}: 200 frequencies {v['wall_s']:.2f} s ({v['wall_s_with_setup']:.2f} s with set-up; target 2 s), block {v['block_unknowns']} unknowns, "
                  f"converged {v['converged']}, reduced - direct at 10 frequencies {v['max_reduced_minus_direct_at_10_frequencies']:.2g} of var")
    for k, v in r.items():
        if k.startswith("periodic_state"):
            print(f"{k}: lmax {v['lmax']}, K = {v['harmonics']} ({v['unknowns']} unknowns), {v['wall_s']:.2f} s (target 10 s), converged {v['converged']}, "
                  f"change with K + 6 {v['max_mean_change_with_K_plus_6']:.1e}, with lmax + 8 {v['max_mean_change_with_lmax_plus_8']:.1e}")
    print(f"wrote {OUT}")
