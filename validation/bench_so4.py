"""Benchmark of the SO(4) spectral solver on S² × S² (issue 9 targets).

* convergence in L of the steady state to the exact Gibbs law (relative L² error, lmax 4 … 24);
* steady state at lmax 16 (83,521 unknowns) to 1e-10: wall time and peak memory (≤ 10 s, ≤ 2 GB);
* steady state at lmax 24 (390,625 unknowns): wall time (≤ 120 s);
* one slowest-mode computation (k = 4) at lmax 16: wall time (≤ 30 s).

Each timed case runs in a fresh interpreter (its peak resident memory is that process's), in the
environment a user has: the package chooses its own thread counts (fokker_planck.threads), so
no thread variable is set here.  The model: the SO(4) rigid body J = diag(1, 1.5, 2.5, 4) (coupled
Π₊·BΠ₋), radii (3, 2.4), isotropic noise σ = 0.8, Casimir dissipation θ = 0.6: β = 2θ/σ² = 1.875.
Prints the figures and writes validation/results/bench_so4.json.
Run:  .venv/bin/python validation/bench_so4.py
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

OUT = Path(__file__).resolve().parent / "results" / "bench_so4.json"
RADII, SIGMA, THETA, MOMENTS = (3.0, 2.4), 0.8, 0.6, [1.0, 1.5, 2.5, 4.0]

WORKER = """
import json, resource, sys, time
import numpy as np
from fokker_planck.systems.model import Dissipation
from fokker_planck.systems.so4 import SO4Model, SO4Noise, so4_rigid_body
from fokker_planck.spectral.sphere_pair.operator import SO4Operator
from fokker_planck.spectral.sphere_pair.solver import so4_steady_state, so4_relaxation_spectrum
case, L = sys.argv[1], int(sys.argv[2])
m = SO4Model(hamiltonian=so4_rigid_body({moments}), noise=SO4Noise.isotropic({sigma}), dissipation=Dissipation(theta={theta}), radii={radii})
t = time.perf_counter()
op = SO4Operator(m, lmax=L)
out = {{"lmax": L, "unknowns": op.size}}
if case == "steady":
    r = so4_steady_state(op, tol=1e-10)
    out.update(wall_s=time.perf_counter() - t, converged=r.converged, residual=r.residual, tails=list(r.tails),
               truncation_error=r.truncation_error, error_vs_gibbs=r.error_vs_exact, l2_error_vs_gibbs=r.l2_error_vs_exact,
               counters=r.counters, message=r.message)
elif case == "steady-nocheck":
    r = so4_steady_state(op, tol=1e-10, truncation=False)
    out.update(wall_s=time.perf_counter() - t, converged=r.converged, residual=r.residual, tails=list(r.tails),
               error_vs_gibbs=r.error_vs_exact, gmres_iterations=r.counters["gmres_iterations"])
else:
    r = so4_relaxation_spectrum(op, k=4, tol=1e-8)
    out.update(wall_s=time.perf_counter() - t, converged=r.converged, eigenvalues=[[z.real, z.imag] for z in r.eigenvalues],
               residuals=r.residuals.tolist(), errors=r.errors.tolist(), counters=r.counters, message=r.message)
out["peak_rss_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(json.dumps(out, default=float))
"""


def run(case: str, L: int) -> dict:
    code = WORKER.format(moments=MOMENTS, sigma=SIGMA, theta=THETA, radii=RADII)
    out = subprocess.run([sys.executable, "-c", code, case, str(L)], capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    import numpy as np

    from fokker_planck.io.files import write_json
    from fokker_planck.io.provenance import provenance

    from fokker_planck.threads import thread_count

    report: dict = {"provenance": provenance(), "threads": thread_count(),
                    "model": {"moments": MOMENTS, "radii": list(RADII), "sigma": SIGMA, "theta": THETA, "beta": 2 * THETA / SIGMA**2}}
    conv = [run("steady-nocheck", L) for L in range(4, 25, 2)]
    Ls = np.array([c["lmax"] for c in conv])
    errs = np.array([c["error_vs_gibbs"] for c in conv])
    above = errs > 1e-12  # the fit over the degrees above the solver's floor
    slope = float(np.polyfit(Ls[above], np.log10(errs[above]), 1)[0]) if above.sum() >= 2 else None
    report["convergence"] = {"lmax": Ls.tolist(), "error_vs_gibbs": errs.tolist(), "wall_s": [c["wall_s"] for c in conv],
                             "gmres_iterations": [c["gmres_iterations"] for c in conv], "log10_error_per_degree": slope,
                             "first_lmax_below_1e-10": next((int(L) for L, e in zip(Ls, errs) if e < 1e-10), None)}
    print("convergence to Gibbs (L, max relative error):")
    for L, e in zip(Ls, errs):
        print(f"  {L:3d}  {e:.3e}")
    print(f"  slope {slope:.3f} decades per degree; first below 1e-10 at L = {report['convergence']['first_lmax_below_1e-10']}")
    for key, case, L, target in (("steady_state_lmax16", "steady", 16, 10.0), ("steady_state_lmax24", "steady", 24, 120.0),
                                 ("slowest_modes_lmax16", "spectrum", 16, 30.0)):
        r = run(case, L)
        r["target_s"] = target
        r["meets_target"] = bool(r["wall_s"] <= target and r["converged"] and (L != 16 or case != "steady" or r["peak_rss_bytes"] <= 2 * 2**30))
        report[key] = r
        print(f"{key}: {r['wall_s']:.2f} s (target {target:g} s), peak RSS {r['peak_rss_bytes'] / 2**20:.0f} MiB, converged {r['converged']}"
              + (f", error vs Gibbs {r['error_vs_gibbs']:.2e}" if "error_vs_gibbs" in r else f", eigenvalues {r['eigenvalues']}"))
    write_json(OUT, report)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
