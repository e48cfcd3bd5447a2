"""The command line's solve and spectrum for the SO(4) rigid body (kind = "so4-rigid-body").

Called by :mod:`fokker_planck.cli.commands` when the case's system lives on S² × S²; the files
it writes (solution.npz, observables.csv, summary.json, solution.png) are described in the
README ("Output files"); solution.npz has ``orbit = "sphere-pair"``.
"""

from __future__ import annotations

import csv
import json
import math
import time
from pathlib import Path

import numpy as np

from fokker_planck.geometry.harmonics import SpectralLayout
from fokker_planck.cli.shared import UsageError, _flag, _Progress
from fokker_planck.errors import FokkerPlanckError, SolverError
from fokker_planck.io.files import jsonable, write_npz
from fokker_planck.io.provenance import provenance

__all__ = ["solve_so4", "spectrum_so4", "SO4_SOLUTION_NORMALISATION", "CORRELATION_POINTS"]

SO4_SOLUTION_NORMALISATION = (
    "P(Pi_plus, Pi_minus) = sum_{k,k'} coefficients[k*n + k'] B_k(Pi_plus/r_plus) B_k'(Pi_minus/r_minus), n = (lmax+1)^2, "
    "normalised by int P dA_plus dA_minus = 1 (the uniform law is 1/(16 pi^2 r_plus^2 r_minus^2)); B_k the real spherical harmonics "
    "of one sphere (orthonormal on the unit sphere, Condon-Shortley phase; (l, m, part) of index k are l[k], m[k], part[k]); "
    "the marginals are densities per unit area of each sphere; correlation_density is the density of u = n_plus . n_minus on [-1, 1]"
)
#: points of u = n₊·n₋ at which the correlation law is written
CORRELATION_POINTS = 201


def _write_solution(path: Path, problem, x, t: float, model_json: str) -> None:
    l, m, part = SpectralLayout(problem.lmax).arrays
    (pp, dp), (pm, dm) = problem.marginal_grids(x)
    u = np.linspace(-1.0, 1.0, CORRELATION_POINTS)
    write_npz(path, orbit="sphere-pair", coefficients=x, lmax=problem.lmax, time=t, radii=np.array(problem.model.radii), l=l, m=m, part=part,
              nlat=pp.shape[0], nphi=pp.shape[1], marginal_plus_points=pp.reshape(-1, 3), marginal_plus_density=dp.ravel(),
              marginal_minus_points=pm.reshape(-1, 3), marginal_minus_density=dm.ravel(), correlation_u=u,
              correlation_density=problem.correlation_law(x, u), normalisation=SO4_SOLUTION_NORMALISATION, parameters=model_json, format_version=1)


def figure_from_solution(z, path: Path, title: str, *, formats=("png",), scale: str = "auto") -> list[Path]:
    """The S² × S² figure (marginals and correlation law) from a solution file's arrays, in each of
    ``formats`` (``path``'s suffix replaced); returns the files written."""
    from fokker_planck.io.plotting import figure_paths, plot_sphere_pair

    nlat, nphi = int(z["nlat"]), int(z["nphi"])
    marg = [(z[f"marginal_{s}_points"].reshape(nlat, nphi, 3), z[f"marginal_{s}_density"].reshape(nlat, nphi)) for s in ("plus", "minus")]
    plot_sphere_pair(marg, z["correlation_u"], z["correlation_density"], path, title=title, formats=formats, scale=scale)
    return figure_paths(path, formats)


def solve_so4(d: Path, args, case, problem, steady: bool, direct: bool) -> dict:
    """solve on S² × S²: the direct steady state, or an SDIRK3 evolution from the uniform law."""
    from fokker_planck.spectral.sphere_pair.problem import SO4_OBSERVABLE_NAMES

    solver, tsec = case["solver"], case["time"]
    t0 = time.perf_counter()
    model_json = json.dumps(jsonable(case.system.describe()), sort_keys=True)
    beta = problem.exact_beta
    summary: dict = {"case": case.name, "case_file": case.source, "orbit": "sphere-pair", "lmax": problem.lmax, "unknowns": problem.basis.size,
                     "exact_law": None if beta is None else {"law": "uniform" if beta == 0 else "gibbs", "beta": beta}}
    r = problem.steady_state()  # the direct solve: the answer, or the reference of the evolution
    if direct:
        x, t_final = r.coefficients, math.inf
        summary.update(mode="direct steady state", time=None, mass=r.mass, converged=r.converged, residual=r.residual,
                       error_vs_exact=r.error_vs_exact, l2_error_vs_exact=r.l2_error_vs_exact, message=r.message, tails=list(r.tails), truncation_error=r.truncation_error)
    else:
        if case.given("solver", "method"):
            raise UsageError(f"{case.origin('solver', 'method')}: does not apply to kind = \"so4-rigid-body\", which is evolved by SDIRK3 with [solver] dt")
        t_end, dt = tsec["t_end"], solver["dt"]
        outs = max(1, int(tsec["outputs"]))
        times = np.linspace(0.0, t_end, outs + 1)[1:]
        x = problem.initial()
        csv_path = d / "observables.csv"
        with csv_path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(SO4_OBSERVABLE_NAMES)
            row = problem.observables(x, t=0.0, steady=r.coefficients)
            w.writerow([row[k] for k in SO4_OBSERVABLE_NAMES])
        progress = _Progress("solve", None if not args.json else False)
        t, ok, reached, time_error = 0.0, True, False, 0.0
        try:
            for t_next in times:
                seg = problem.evolve(x, t_end=float(t_next - t), dt=dt)
                # each segment starts from the dt/2 run's state: the errors of the segments add up
                time_error += seg.counters["time_error"]
                x, t, ok = seg.coefficients[-1], float(t_next), ok and seg.counters["gmres_converged"]
                row = problem.observables(x, t=t, steady=r.coefficients)
                with csv_path.open("a", newline="") as fh:
                    csv.writer(fh).writerow([row[k] for k in SO4_OBSERVABLE_NAMES])
                progress(t, t_end)
                if steady and row["distance_to_steady_state"] <= tsec["steady_tol"]:
                    reached = True
                    break
        except (SolverError, UsageError):
            raise
        except FokkerPlanckError as exc:
            raise case.blame(exc, ("solver", "dt"), ("time", "t_end")) from None
        finally:
            progress.close()
        t_final = t
        dist = row["distance_to_steady_state"]
        time_ok = time_error <= problem.tol
        summary.update(mode="evolution to steady state" if steady else "evolution", time=t_final, mass=row["mass"], method="sdirk3", dt=dt,
                       time_error=time_error,
                       converged=ok and time_ok and r.converged and (reached or not steady), reached_steady_state=reached, distance_to_steady_state=dist,
                       residual=problem.operator.residual_norm(x), error_vs_exact=None,
                       message=("SDIRK3 with preconditioned GMRES stages" + ("" if ok else "; a stage's Krylov solve missed its tolerance")
                                + f"; time error (step doubling, summed over the output intervals) {time_error:.2g}"
                                + ("" if time_ok else f" > tol {problem.tol:g}: use a smaller [solver] dt")
                                + "; reference steady state: " + r.message))
    summary["observables"] = problem.observables(x, t=0.0 if direct else t_final)
    _write_solution(d / "solution.npz", problem, x, t_final, model_json)
    if not args.no_plot:
        with np.load(d / "solution.npz") as z:
            from fokker_planck.cli.shared import _figure_formats

            figure_from_solution(z, d / "solution.png", f"{case.name}, t = {t_final:g}, lmax {problem.lmax}", formats=_figure_formats(args),
                                 scale=getattr(args, "scale", "auto"))
    summary["wall_time_s"] = time.perf_counter() - t0
    summary["system"] = case.system.describe()
    summary["provenance"] = provenance()
    return summary


def spectrum_so4(case, problem, k: int) -> dict:
    """``fokker-planck spectrum`` on S² × S²: the ``k`` slowest eigenvalues of the generator and the relaxation time, as the summary dict the command line prints."""
    try:
        s = problem.spectrum(k=k)
    except SolverError:
        raise
    except FokkerPlanckError as exc:
        raise UsageError(f"{_flag('k')} {k}: {exc}") from None
    ev = [{"re": float(z.real), "im": float(z.imag)} for z in s.eigenvalues]
    text = "\n".join(f"  lambda_{i + 1} = {z.real:+.12e} {z.imag:+.6e}i" for i, z in enumerate(s.eigenvalues))
    return {
        "case": case.name, "orbit": "sphere-pair", "lmax": s.lmax, "eigenvalues": ev, "relaxation_time": s.relaxation_time,
        "backward_errors": s.residuals, "relative_errors": s.errors, "tails": s.tails, "converged": s.converged, "wall_time_s": s.wall_time_s,
        "message": s.message,
        "_text": f"{case.name} (lmax {s.lmax} per sphere): slowest eigenvalues of the generator\n{text}\nrelaxation time 1/|Re lambda_1| = {s.relaxation_time:.10g}"
        + ("" if s.converged else f"\nNOT CONVERGED: {s.message}"),
    }
