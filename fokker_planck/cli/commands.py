"""The commands of the command line (solve, spectrum, sample, validate, plot) over the Python API.

:mod:`fokker_planck.cli.main` parses the arguments with no numerics imported (so ``--help`` and a
bad option answer at once) and calls ``cmd_<name>(args)`` here; each returns the summary dict
the command line prints (``_text``, ``_status`` and ``_warnings`` are its private keys).
"""

from __future__ import annotations

import csv
import json
import math
import time
import zipfile
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from fokker_planck.io.cases import APPLIES_TO, Case, CaseError
from fokker_planck.cli.shared import (UsageError, _case, _figure_formats, _flag, _output, _Progress,
                                       law_failure)
from fokker_planck.errors import EXIT_INTERRUPTED, EXIT_NOT_TRUSTED, EXIT_OK, EXIT_VALIDATION_FAILED, FokkerPlanckError, SolverError
from fokker_planck.io.files import foreign_files, jsonable, record_files, write_json, write_npz
from fokker_planck.schema import OBSERVABLE_NAMES
from fokker_planck.io.provenance import provenance

__all__ = ["cmd_solve", "cmd_spectrum", "cmd_sample", "cmd_validate", "cmd_plot", "cmd_compare", "cmd_sweep", "run_parameters", "SOLUTION_FORMAT_VERSION", "SOLUTION_NORMALISATION"]

#: version of the layout of solution.npz and of the snapshot files (README "Output files")
SOLUTION_FORMAT_VERSION = 1
#: what the ``coefficients`` and ``density`` of a solution file mean (fokker_planck/conventions.py)
SOLUTION_NORMALISATION = (
    "P(Pi) = sum_k coefficients[k] B_k(Pi/c) on the sphere |Pi| = c = radius, normalised by int P dA = 1 (dA = c^2 dOmega, "
    "so the uniform law is 1/(4 pi c^2)); B_k real spherical harmonics orthonormal on the unit sphere with the Condon-Shortley phase: "
    "B = Y_l0 (m = 0), sqrt(2) Re Y_lm (part 0, m > 0), sqrt(2) Im Y_lm (part 1); (l, m, part) of index k are l[k], m[k], part[k]"
)


def _problem(case: Case):
    """The spectral problem of an so(3) case, with a refusal blamed on [solver] lmax / tol."""
    from fokker_planck.spectral.sphere.problem import FokkerPlanckProblem

    solver = case["solver"]
    try:
        return FokkerPlanckProblem(case.system, lmax=solver["lmax"], tol=solver["tol"])
    except SolverError:
        raise
    except FokkerPlanckError as exc:
        raise case.blame(exc, ("solver", "lmax"), ("solver", "tol")) from None
    except (MemoryError, OverflowError):
        raise CaseError(f"{case.origin('solver', 'lmax')}: too large for this machine (out of memory); use a smaller lmax") from None


def _exact_law(case: Case, problem) -> None:
    """Build the exact invariant law now, before any output (failures: :func:`law_failure`)."""
    try:
        if problem.exact is not None:
            problem.exact.describe()  # (its normaliser: the cubature is where a law out of reach fails)
    except FokkerPlanckError as exc:
        raise law_failure(case, exc) from None


def _static_only(case: Case, command: str) -> None:
    """Refuse (status 2) a magnet case with an AC field in a command that cannot honour a drive: it would run the static field."""
    if case["system"]["kind"] == "magnet":
        from fokker_planck.cli.shared import refuse_ac

        refuse_ac(case, command)


def _not_converged(summary: dict, what: str) -> None:
    """Mark a summary whose result is not trusted: exit status 3 and one line on stderr."""
    summary["_status"] = EXIT_NOT_TRUSTED
    summary.setdefault("_warnings", []).append(f"NOT CONVERGED: {what}")


def _with_resolution(summary: dict, result) -> None:
    res = getattr(result, "resolution", None)
    if res is not None:
        summary["resolution"] = res.as_dict()


def _whole_steps(t: float, dt: float) -> int | None:
    """n when t = n·dt to round-off, else None."""
    n = round(t / dt)
    return int(n) if n >= 1 and abs(t - n * dt) <= 1e-9 * max(t, dt) else None


def _step_that_fits(times: Sequence[float], dt: float) -> float | None:
    """The largest step <= dt of which every time is a whole multiple (None if none is near)."""
    t_end = max(times)
    n0 = max(1, math.ceil(t_end / dt - 1e-9))
    for n in range(n0, n0 + 100000):
        h = t_end / n
        if all(_whole_steps(t, h) is not None for t in times):
            return h
    return None


def _record_times(case: Case) -> np.ndarray:
    """Output times of an evolution: the [time] outputs records and the snapshots.

    For a stepping method every output time must be a whole number of steps: the records
    this tool picks are put on the step grid, a snapshot (or t_end) off it is refused."""
    tsec, solver = case["time"], case["solver"]
    t_end, snaps = tsec["t_end"], list(tsec["snapshots"])
    late = [s for s in snaps if s > t_end * (1 + 1e-12)]
    if late:
        raise CaseError(f"{case.origin('time', 'snapshots')}: snapshot t = {late[0]:g} is after {case.origin('time', 't_end')}; "
                        "expected snapshot times in (0, t_end]")
    records = np.linspace(0, t_end, tsec["outputs"] + 1)[1:]
    if solver["method"] == "exponential":
        return np.unique(np.concatenate([records, snaps]))
    dt = solver["dt"]
    for t, what in [(t_end, case.origin("time", "t_end"))] + [(s, f"{case.origin('time', 'snapshots')}: snapshot t = {s:g}") for s in snaps if s <= t_end]:
        if _whole_steps(t, dt) is None:
            h = _step_that_fits([t_end] + snaps, dt)
            fix = f"use dt = {h:.12g} (it divides t_end and every snapshot)" if h is not None else "choose a dt that divides t_end and every snapshot"
            raise CaseError(f"{what}: not a whole number of steps of {case.origin('solver', 'dt')} (method {solver['method']!r}); {fix}")
    on_grid = np.unique(np.maximum(1, np.rint(records / dt))) * dt
    return np.unique(np.concatenate([on_grid[on_grid <= t_end], snaps]))


def run_parameters(case: Case, *, command: str, direct: bool = False, steady: bool | None = None) -> dict:
    """The case parameters a run of ``command`` ("solve" or "sample") uses, by section.

    [system]       kind and the keys of that kind (rigid-body: inertia, radius; quadratic:
                   matrix, field, radius; heavy-top: inertia, chi, mg, casimir;
                   so4-rigid-body: moments or matrix and field, radii, casimir; magnet: its SI keys,
                   with its model's noise sigma and dissipation theta).
    [noise]        vectors when given, else sigma (its default 0.5 filled in); eta for the
                   heavy top only (zeros when not given).
    [dissipation]  theta, and form for so(3) (the heavy top takes its Casimir from casimirs).
    [initial]      kind, with mean and kappa for a von Mises–Fisher start; none for a direct
                   solve, which has no initial density.
    solve:         [solver] lmax, tol (+ method, and dt for a stepping method, unless direct);
                   [time] t_end, steady, snapshots, outputs (+ steady_tol when steady), none
                   when direct; ``steady`` (the --steady flag) wins over [time] steady when given.
    sample:        [monte-carlo] particles, dt, t_end (resolved), seed, scheme, block, workers.
    Values are the case's after defaults and command-line overrides.
    """
    if command not in ("solve", "sample"):
        raise ValueError(f"command must be 'solve' or 'sample', got {command!r}")
    kind = case["system"]["kind"]

    def applies(sec: str, key: str) -> bool:
        return kind in APPLIES_TO.get((sec, key), (kind,))

    system = {k: v for k, v in case["system"].items() if applies("system", k)}
    if kind == "so4-rigid-body":
        for k in (("matrix", "field") if system["matrix"] is None else ("moments",)):
            system.pop(k)
    if system.get("field", 0) is None:
        system["field"] = [0.0] * (6 if kind == "so4-rigid-body" else 3)
    if "casimir" in system:
        system["casimir"] = case.system.casimir
    out: dict[str, dict] = {"system": system}
    noise = case["noise"]
    out["noise"] = {"vectors": noise["vectors"]} if noise["vectors"] is not None else {"sigma": 0.5 if noise["sigma"] is None else noise["sigma"]}
    if applies("noise", "eta"):
        out["noise"]["eta"] = jsonable(case.system.eta)
    diss = case["dissipation"]
    out["dissipation"] = {"theta": diss["theta"]} if case.is_heavy_top else dict(diss)
    init = case["initial"]
    if not (command == "solve" and direct):
        out["initial"] = dict(init) if init["kind"] == "von-mises-fisher" else {"kind": init["kind"]}
    if command == "solve":
        solver, tsec = case["solver"], case["time"]
        out["solver"] = {"lmax": solver["lmax"], "tol": solver["tol"]}
        if not direct:
            out["solver"]["method"] = solver["method"]
            if solver["method"] != "exponential":
                out["solver"]["dt"] = solver["dt"]
            steady = bool(tsec["steady"] if steady is None else steady)
            out["time"] = {"t_end": tsec["t_end"], "steady": steady} | ({"steady_tol": tsec["steady_tol"]} if steady else {})
            out["time"].update(snapshots=tsec["snapshots"], outputs=tsec["outputs"])
    else:
        mc = case["monte-carlo"]
        out["monte-carlo"] = {k: (case.mc_t_end if k == "t_end" else mc[k]) for k in ("particles", "dt", "t_end", "seed", "scheme", "block", "workers")}
    if kind == "magnet":
        from fokker_planck.io.magnet_cases import magnet_parameters

        magnet_parameters(case, out)
    return out


# -- commands -----------------------------------------------------------------------
def cmd_solve(args) -> dict:
    """``fokker-planck solve``: evolve the case's initial density (or solve for the steady state with --direct) and write solution.npz, summary.json, observables.csv, the snapshots and the figures."""
    case = _case(args.case, args)
    _static_only(case, "solve")
    _figure_formats(args)  # a bad --format is refused before any work
    if not case.kind.spectral:
        raise UsageError(f"{case.source}: kind = {case['system']['kind']!r} has no spectral solver (its orbit is not compact); it works with 'sample' and 'validate'")
    if args.direct:
        for dest in ("t_end", "method"):
            if getattr(args, dest) is not None:
                raise UsageError(f"{_flag(dest)} {getattr(args, dest)}: does not apply to --direct, which solves for the steady state without time stepping")
    out = _output(args, [args.case])
    problem = _problem(case)
    tsec, init = case["time"], case["initial"]
    steady = bool(args.steady or tsec["steady"])
    if case.kind.name == "so4":
        from fokker_planck.cli.so4 import solve_so4

        with out as d:
            summary = solve_so4(d, args, case, problem, steady, args.direct)
            summary["parameters"] = run_parameters(case, command="solve", direct=args.direct, steady=steady)
            write_json(d / "summary.json", summary)
        if steady and not args.direct and not summary["reached_steady_state"]:
            _not_converged(summary, f"the t_end cap ({case.origin('time', 't_end')}) was reached before the steady-state criterion; raise --t-end")
        elif not summary["converged"]:
            _not_converged(summary, f"{summary['mode']}: {summary['message']}")
        err = summary.get("error_vs_exact")
        summary["_text"] = (
            f"{case.name}: {summary['mode']}" + ("" if summary["time"] is None else f" at t = {summary['time']:g}")
            + f", lmax {problem.lmax} per sphere ({problem.basis.size} unknowns); mass {summary['mass']:.15g}; residual {summary['residual']:.3g}; "
            + ("converged" if summary["converged"] else "NOT CONVERGED") + "; "
            + ("error vs exact invariant law: n/a" if err is None else f"max relative error vs the {summary['exact_law']['law']} law: {err:.3e}")
            + f"; <n+.n-> = {summary['observables']['mean_n_plus_dot_n_minus']:+.6f}; wrote {out.target}"
        )
        return summary
    _exact_law(case, problem)
    if not args.direct:
        outs = _record_times(case)
        try:
            x0 = problem.initial(init["kind"], mean=init["mean"], kappa=init["kappa"])
        except (SolverError, UsageError):
            raise
        except FokkerPlanckError as exc:
            raise case.blame(exc, ("initial", "kind"), ("initial", "mean"), ("initial", "kappa"), ("solver", "lmax")) from None
    with out as d:
        summary = _solve_into(d, args, case, problem, steady, None if args.direct else (x0, outs))
    summary["_text"] = summary["_text"].replace(str(d), str(out.target))
    return summary


def _solve_into(d: Path, args, case: Case, problem, steady: bool, evolution) -> dict:
    from fokker_planck.geometry.harmonics import SpectralLayout

    solver, tsec = case["solver"], case["time"]
    t0 = time.perf_counter()
    b = problem.basis
    summary: dict[str, Any] = {"case": case.name, "case_file": case.source, "lmax": problem.lmax, "grid": [b.nlat, b.nphi]}
    exact = problem.exact
    summary["exact_law"] = None if exact is None else exact.describe()

    l_index, m_index, part_index = SpectralLayout(problem.lmax).arrays
    model = json.dumps(jsonable(case.system.describe()), sort_keys=True)

    def solution(path, x, t):
        """One density file: the grid, its area weights and the density, with the coefficients and their conventions."""
        write_npz(path, points=b.points.reshape(-1, 3), weights=b.weights.ravel(), density=problem.density(x).ravel(), coefficients=x,
                  lmax=problem.lmax, time=t, nlat=b.nlat, nphi=b.nphi, radius=b.radius, l=l_index, m=m_index, part=part_index,
                  normalisation=SOLUTION_NORMALISATION, parameters=model, format_version=SOLUTION_FORMAT_VERSION)

    if evolution is None:
        r = problem.steady_state()
        x, t_final = r.coefficients, math.inf
        summary.update(mode="direct steady state", time=None, mass=r.mass, converged=r.converged, residual=r.residual, error_vs_exact=r.error_vs_exact, message=r.message, min_density=r.min_density)
        history = None
    else:
        x0, outs = evolution
        t_end = tsec["t_end"]
        snaps = {float(s) for s in tsec["snapshots"]}
        (d / "snapshots").mkdir()
        csv_path = d / "observables.csv"
        with csv_path.open("w", newline="") as fh:
            csv.writer(fh).writerow(OBSERVABLE_NAMES)
        progress = _Progress("solve", None if not args.json else False)

        def on_output(t, x, row):
            with csv_path.open("a", newline="") as fh:
                csv.writer(fh).writerow([row[k] for k in OBSERVABLE_NAMES])
            if any(abs(t - s) <= 1e-9 * max(1.0, s) for s in snaps):
                solution(d / "snapshots" / f"t={t:.6g}.npz", x, t)
            progress(t, t_end)

        kw = {"method": solver["method"]}
        if solver["method"] != "exponential":
            kw["dt"] = solver["dt"]
        try:
            r = problem.evolve(x0, t_end=t_end, output_times=outs, steady_tol=tsec["steady_tol"] if steady else None, callback=on_output, **kw)
        except (SolverError, UsageError):
            raise
        except FokkerPlanckError as exc:
            raise case.blame(exc, ("solver", "method"), ("solver", "dt"), ("time", "t_end"), ("time", "snapshots"), ("time", "steady_tol")) from None
        finally:
            progress.close()
        x, t_final, history = r.coefficients, r.time, r.history
        summary.update(
            mode="evolution to steady state" if steady else "evolution",
            time=r.time, mass=float(history["mass"][-1]), converged=r.converged, reached_steady_state=r.reached_steady_state,
            residual=r.residual, error_vs_exact=r.error_vs_exact, message=r.message, method=r.method, steps=r.steps, min_density=float(history["min_density"][-1]),
            distance_to_steady_state=r.distance_to_steady_state,
        )
        unwritten = sorted(t for t in snaps if t > r.time * (1 + 1e-12))
        if unwritten:
            summary["snapshots_not_written"] = unwritten
            summary.setdefault("_warnings", []).append(
                f"note: the run stopped at the steady state at t = {r.time:g}; the snapshots at t = {', '.join(f'{t:g}' for t in unwritten)} were not written")
    _with_resolution(summary, r)
    solution(d / "solution.npz", x, t_final)
    summary["wall_time_s"] = time.perf_counter() - t0
    summary["parameters"] = run_parameters(case, command="solve", direct=evolution is None, steady=steady)
    summary["system"] = case.system.describe()
    summary["reference"] = _reference_values(case, problem, evolution is not None)
    _magnet_si(case, summary, "solve")
    summary["provenance"] = provenance()
    write_json(d / "summary.json", summary)
    if not args.no_plot:  # from the files just written: the figures 'plot' draws again
        _so3_figures(d, snapshots=False, formats=_figure_formats(args), scale=getattr(args, "scale", "auto"))
    if steady and evolution is not None and not summary["reached_steady_state"]:
        _not_converged(summary, f"the t_end cap ({case.origin('time', 't_end')}) was reached before the steady-state criterion; raise --t-end: {r.message}")
    elif not summary["converged"]:
        _not_converged(summary, f"{summary['mode']}: {r.message}")
    summary["_text"] = (
        f"{case.name}: {summary['mode']} at t = {t_final:g}, lmax {problem.lmax}; mass {summary['mass']:.15g}; "
        f"residual {summary['residual']:.3g}; "
        + ("" if summary.get("distance_to_steady_state") is None else f"distance to the direct steady state {summary['distance_to_steady_state']:.2g}; ")
        + ("converged" if summary["converged"] else f"NOT CONVERGED ({r.message})") + "; "
        + ("error vs exact invariant law: n/a (none known)" if summary["error_vs_exact"] is None else f"max relative error vs the {summary['exact_law']['law']} law: {summary['error_vs_exact']:.3e}")
        + f"; wrote {d}"
    )
    _magnet_si(case, summary, "solve")
    return summary


def _reference_values(case: Case, problem, evolution: bool) -> dict:
    """Exact values the figures draw as reference lines (summary.json ``reference``): the
    exact ⟨h⟩ of the invariant law (None when no exact law is known) and, for an evolution,
    Re λ₁ of the slowest mode of the generator (None when the eigensolver does not converge)."""
    ref: dict[str, Any] = {"exact_mean_energy": None, "slowest_eigenvalue": None}
    if problem.exact is not None:
        ref["exact_mean_energy"] = float(problem.exact.expectation(case.system.hamiltonian.value))
    if evolution:
        try:
            s = problem.spectrum(k=1)
            if s.converged:
                ref["slowest_eigenvalue"] = float(np.real(s.eigenvalues[0]))
        except FokkerPlanckError:
            pass
    return ref


def cmd_spectrum(args) -> dict:
    """``fokker-planck spectrum``: the slowest eigenvalues of the generator and the relaxation time 1/|Re λ₁| (nothing is written)."""
    case = _case(args.case, args)
    _static_only(case, "spectrum")
    if not case.kind.spectral:
        raise UsageError(f"{case.source}: the relaxation spectrum needs the spectral solver, which kind = {case['system']['kind']!r} does not have")
    problem = _problem(case)
    if case.kind.name == "so4":
        from fokker_planck.cli.so4 import spectrum_so4

        summary = spectrum_so4(case, problem, args.k)
        if not summary["converged"]:
            _not_converged(summary, f"relaxation spectrum: {summary['message']}")
        return summary
    try:
        s = problem.spectrum(k=args.k)
    except SolverError:
        raise
    except FokkerPlanckError as exc:
        raise UsageError(f"--k {args.k}: {exc}") from None
    lmax = getattr(s, "lmax", problem.lmax)
    ev = [{"re": float(z.real), "im": float(z.imag)} for z in s.eigenvalues]
    text = "\n".join(f"  lambda_{i + 1} = {z.real:+.12e} {z.imag:+.6e}i" for i, z in enumerate(s.eigenvalues))
    summary = {
        "case": case.name, "lmax": lmax, "eigenvalues": ev, "relaxation_time": s.relaxation_time, "backward_errors": s.residuals,
        "relative_errors": s.errors, "refined_by_dirichlet_form": s.refined, "converged": s.converged, "wall_time_s": s.wall_time_s, "message": s.message,
        "_text": f"{case.name} (lmax {lmax}): slowest eigenvalues of the generator\n{text}\nrelaxation time 1/|Re lambda_1| = {s.relaxation_time:.10g}"
        + ("" if s.converged else f"\nNOT CONVERGED: {s.message}"),
    }
    _with_resolution(summary, s)
    _magnet_si(case, summary, "spectrum")
    if not s.converged:
        _not_converged(summary, f"relaxation spectrum: {s.message}")
    return summary


_MC_KEYS = tuple(("monte-carlo", k) for k in ("particles", "dt", "t_end", "seed", "scheme", "block", "workers")) + (("time", "t_end"),)


def _sample_executor_choice(args) -> dict | None:
    """The executor of ``sample`` asked for on the command line, checked (UsageError naming the
    flag): None when neither --executor nor --workers is given (then [monte-carlo] workers
    processes, 1 being this process), else the keywords of
    :func:`fokker_planck.executors.get_executor`; --workers alone means --executor local."""
    name, workers = getattr(args, "executor", None), getattr(args, "workers", None)
    scheduler, local_cluster = getattr(args, "scheduler", None), bool(getattr(args, "local_cluster", False))
    if workers is not None and workers < 1:
        raise UsageError(f"--workers {workers}: expected a positive integer")
    if name is None and (scheduler is not None or local_cluster):
        raise UsageError(f"{'--scheduler' if scheduler is not None else '--local-cluster'}: applies only to --executor dask")
    if name is None and workers is None:
        return None
    name = name or "local"
    if name != "dask" and (scheduler is not None or local_cluster):
        raise UsageError(f"{'--scheduler' if scheduler is not None else '--local-cluster'}: applies only to --executor dask, not {name}")
    if name == "serial" and workers not in (None, 1):
        raise UsageError(f"--workers {workers}: --executor serial runs one stream at a time in this process; use --executor local for {workers} processes")
    if name == "dask":
        if (scheduler is None) == (not local_cluster):
            raise UsageError("--executor dask: give either --scheduler ADDRESS or --local-cluster")
        if scheduler is not None and workers is not None:
            raise UsageError(f"--workers {workers}: a running scheduler has the workers it has; --workers applies to --local-cluster")
    return {"name": name, "workers": workers, "scheduler": scheduler, "local_cluster": local_cluster}


def cmd_sample(args) -> dict:
    """``fokker-planck sample``: Monte Carlo of the case's SDE; writes samples.npz (final states, snapshots) and summary.json (time averages with standard errors and ESS)."""
    from functools import partial

    from fokker_planck.sampling.observables import StateObservables
    from fokker_planck.sampling.sde import TimeAverage, VonMisesFisherInitial, sample

    from fokker_planck.executors import get_executor, stop_executor

    case = _case(args.case, args)
    choice = _sample_executor_choice(args)
    drive, drive_info = (None, None)
    if case["system"]["kind"] == "magnet":  # a magnet's AC field ([system] ac_*) drives the sampler
        from fokker_planck.io.magnet_cases import ac_drive

        try:
            drive, drive_info = ac_drive(case)
        except FokkerPlanckError as exc:
            raise case.blame(exc, *(("system", k) for k in ("ac_amplitude", "ac_angular_frequency", "ac_direction", "ac_sine_direction"))) from None
    out = _output(args, [args.case])
    mc = case["monte-carlo"]
    init: Any = "uniform"
    try:
        if case["initial"]["kind"] == "von-mises-fisher":
            init = VonMisesFisherInitial(mean=case["initial"]["mean"], kappa=case["initial"]["kappa"], radius=case.system.radius)
    except FokkerPlanckError as exc:
        raise case.blame(exc, ("initial", "mean"), ("initial", "kappa")) from None
    features = StateObservables(case.system)
    burn_in = case.burn_in
    averaging = burn_in < case.mc_t_end  # else only the final states and snapshots (said in the summary)
    snapshot_times = [t for t in case["time"]["snapshots"] if t <= case.mc_t_end * (1 + 1e-12)]
    progress = _Progress("sample", None if not args.json else False)
    # the executor is made last, after every input is checked; ours to stop (at once when the run did not finish)
    ex = None if choice is None else get_executor(choice["name"], workers=choice["workers"], scheduler=choice["scheduler"], local_cluster=choice["local_cluster"])
    finished = False
    try:
        r = sample(case.system, particles=mc["particles"], dt=mc["dt"], t_end=case.mc_t_end, seed=mc["seed"], scheme=mc["scheme"], initial=init,
                   block=mc["block"], workers=mc["workers"], executor=ex, progress=progress, snapshot_times=snapshot_times,
                   record_every=case["validation"]["record_every"],
                   accumulators=[partial(TimeAverage, features, t_start=burn_in, name="observables")] if averaging else [], drive=drive)
        finished = not r.interrupted
    except SolverError:
        raise
    except FokkerPlanckError as exc:
        raise case.blame(exc, *_MC_KEYS, ("initial", "mean"), ("initial", "kappa"), ("time", "snapshots"), ("validation", "record_every"),
                         *((("system", "ac_angular_frequency"), ("system", "ac_amplitude")) if drive is not None else ())) from None
    except MemoryError:
        raise case.blame(MemoryError("out of memory; use fewer particles or a smaller block"), *_MC_KEYS) from None
    finally:
        progress.close()
        if ex is not None:
            if finished:
                ex.shutdown(wait=True)
            else:
                stop_executor(ex)
    if choice is None:
        executor_info = {"name": "in-process" if r.workers == 1 else "processes", "workers": r.workers, "from": case.origin("monte-carlo", "workers")}
    else:
        executor_info = {"name": choice["name"], "workers": ex.workers} | ({"scheduler": ex.address} if choice["name"] == "dask" else {})
    acc = r.accumulators[0] if averaging else None
    averages = {}
    window = (burn_in, r.t_end) if acc is None or acc.first_time is None else (acc.first_time, acc.last_time)
    if acc is not None and acc.particles >= 2:
        se = np.sqrt(np.maximum(np.diag(acc.cov), 0.0))
        ess = acc.effective_sample_size
        averages = {name: {"mean": float(acc.mean[i]), "standard_error": float(se[i]), "effective_sample_size": float(ess[i])}
                    for i, name in enumerate(features.names)}
    summary = {
        "case": case.name, "particles": r.particles_done, "steps": r.steps, "dt": r.dt, "time": r.t_end, "seed": r.seed, "scheme": r.scheme,
        "interrupted": r.interrupted, "wall_time_s": r.wall_time_s, "particle_steps_per_s": r.particle_steps_per_s, "message": r.message,
        "time_averages": {"from_time": window[0], "to_time": window[1], "burn_in": burn_in, "record_every_steps": case["validation"]["record_every"],
                          "states_per_path": acc.observations if acc is not None else 0,
                          "particles": acc.particles if acc is not None else 0, "observables": averages,
                          "note": _averages_note(case, acc, burn_in, r.t_end, r.dt),
                          "description": _averages_description(drive, *window)},
        "drive": drive_info,
        "snapshot_times": sorted(r.snapshots),
        "parameters": run_parameters(case, command="sample"), "system": case.system.describe(), "provenance": provenance(),
        "executor": executor_info,
    }
    _magnet_si(case, summary, "sample")
    with out as d:
        if r.interrupted:
            out.interrupted()
        times = sorted(r.snapshots)
        snaps = np.stack([r.snapshots[t] for t in times]) if times else np.zeros((0,) + r.final.shape)
        write_npz(d / "samples.npz", points=r.final, time=r.t_end, seed=r.seed, dt=r.dt, scheme=r.scheme,
                  coordinates=np.array(case.system.orbit.coordinate_names), snapshot_times=np.array(times, dtype=float), snapshots=snaps,
                  format_version=1)
        write_json(d / "summary.json", summary)
    lines = [f"{case.name}: {r.message}; {r.particle_steps_per_s / 1e6:.1f} M particle-steps/s; wrote {out.path / 'samples.npz'}"]
    if drive_info is not None:
        lines.append(f"driven by the AC field ({drive_info['polarisation']}): B1 = {drive_info['amplitude_T']:g} T, omega = {drive_info['angular_frequency_rad_per_s']:g} rad/s "
                     f"(period {drive.period:.6g} tau_N); {summary['time_averages']['description']}")
    if not averages:
        lines.append(f"no time averages: {summary['time_averages']['note']}")
    else:
        lines.append(f"time averages over t in [{window[0]:g}, {window[1]:g}] ({acc.particles} particles, {acc.observations} state(s) per path; "
                     f"± one standard error; ESS){': ' + summary['time_averages']['note'] if summary['time_averages']['note'] else ''}:")
        lines += [f"  {name:<16} {v['mean']:+.6f} ± {v['standard_error']:.2g}   ESS {v['effective_sample_size']:.3g}" for name, v in averages.items()]
    summary["_text"] = "\n".join(lines)
    _magnet_si(case, summary, "sample")
    if r.interrupted:
        summary["_status"], summary["_note"] = EXIT_INTERRUPTED, out.note
    return summary


def _averages_note(case: Case, acc, burn_in: float, t_end: float, dt: float) -> str:
    """What is wrong with (or missing from) the time averages of ``sample`` ("" when nothing)."""
    if acc is None:
        return f"none: the burn-in {case.origin('monte-carlo', 'burn_in')} is not before t_end = {t_end:g}"
    if acc.particles == 0:
        return "none: the run was interrupted before any path finished"
    if acc.particles < 2:
        return f"none: one particle gives no standard error; expected {case.origin('monte-carlo', 'particles')} >= 2"
    if acc.observations < 2:
        after = round((t_end - burn_in) / dt)
        return (f"one state per path (at t = {acc.last_time:g}), not a time average: "
                f"{case.origin('validation', 'record_every')} is more than the {after} step(s) after the "
                f"burn-in at t = {burn_in:g}; expected a smaller record_every")
    return ""


def _averages_description(drive, t0: float, t1: float) -> str:
    """What the time averages of ``sample`` are: of the static field's model, or over a window of the driven run."""
    if drive is None:
        return "time averages of the case's (static) model over [from_time, to_time] per path, then over paths"
    periods = (t1 - t0) / drive.period
    whole = abs(periods - round(periods)) <= 1e-9 * max(1.0, periods) and round(periods) >= 1
    return (f"under the AC field B(t) (t = 0 at the start of the run): averages over t in [{t0:g}, {t1:g}] = {periods:.6g} period(s) of "
            f"{drive.period:.6g}" + (" (whole periods: the period average of the periodic state once burnt in)" if whole else
                                   " (not a whole number of periods: not the period average of the periodic state)")
            + "; mean_energy is h of the static field B0 (without the AC term)")


def cmd_validate(args) -> dict:
    """``fokker-planck validate``: the validation of each case (solver vs sampler vs exact law) into report.json and report.html; status 1 if a check fails."""
    from fokker_planck.validation import claim_verdict, validate_cases

    from fokker_planck.validation import strategy_for

    cases = [_case(c, args) for c in args.cases]
    for c in cases:  # refused up front: a case a strategy cannot honour (an AC field outside kind "magnet-ac")
        strategy_for(c)
        if args.lmax is not None and not c.kind.spectral:  # as solve and sample refuse an option that does not apply
            raise UsageError(f"--lmax {args.lmax}: does not apply to {c.source} (kind = {c['system']['kind']!r} has no spectral solver; "
                             "its validation runs the sampler only)")
    out = _output(args, args.cases)
    with out as d:
        report = validate_cases(cases, out=d, mode="full" if args.full else "quick", progress=not args.json)
    lines = []
    for c in report["cases"]:
        own = [k for k in c["checks"] if k["kind"] != "claim"]
        claims = [k for k in c["checks"] if k["kind"] == "claim"]
        line = f"{c['case']}: {'PASS' if c['passed'] else 'FAIL'} ({sum(k['passed'] for k in own)}/{len(own)} checks pass)"
        if claims:
            line += "; paper claims: " + ", ".join(claim_verdict(k) for k in claims)
        lines.append(line)
    report["_text"] = "\n".join(lines) + f"\nreport: {out.target / 'report.html'}"
    report["_status"] = EXIT_OK if report["passed"] else EXIT_VALIDATION_FAILED
    return report


def _load_npz(path: Path, keys: Sequence[str]) -> dict:
    """The arrays ``keys`` of a solution file, or a one-line error if it is corrupt or partial."""
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in keys if k not in z.files]
            if missing:
                raise UsageError(f"{path}: not a complete solution file (no {', '.join(missing)}); expected a file written by 'fokker-planck solve'")
            return {k: z[k] for k in keys}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise UsageError(f"{path}: cannot read it as a solution file ({type(exc).__name__}: {exc}); expected a file written by 'fokker-planck solve'") from None


def _check_format_version(path: Path, version) -> None:
    """Refuse a solution file of another layout (a later version of the tool, or not ours)."""
    v = np.asarray(version)
    if version is not None and not (v.ndim == 0 and np.issubdtype(v.dtype, np.integer) and int(v) == SOLUTION_FORMAT_VERSION):
        raise UsageError(f"{path}: format_version = {v.tolist()!r}; expected {SOLUTION_FORMAT_VERSION}, the layout "
                         "this version of fokker-planck reads (was it written by another version?)")


#: the largest radius of a density file (4πc² and the densities' products stay finite)
RADIUS_MAX = 1e100


def _check_density_file(path: Path, z: dict) -> None:
    """Refuse a density file whose numbers cannot be a density on its sphere: a radius that is not
    positive, points off that sphere, area weights that are not positive or do not sum to its area,
    a density that is not finite (a figure of it would be garbage or a traceback)."""
    arrays = {k: np.asarray(z[k]) for k in ("radius", "points", "weights", "density")}
    complex_ = [k for k, a in arrays.items() if a.dtype.kind not in "biuf"]
    if complex_:
        raise UsageError(f"{path}: {', '.join(complex_)} are not real numbers (dtype "
                         f"{arrays[complex_[0]].dtype}); expected a file written by 'fokker-planck solve'")
    try:
        radius, pts = float(arrays["radius"]), arrays["points"].astype(float).reshape(-1, 3)
        w, dens = (arrays[k].astype(float).ravel() for k in ("weights", "density"))
    except (TypeError, ValueError) as exc:
        raise UsageError(f"{path}: radius, points, weights or density are not numbers of the "
                         f"expected shapes ({exc})") from None
    area = 4 * math.pi * min(abs(radius), RADIUS_MAX) ** 2 if math.isfinite(radius) else math.nan
    why = None
    if not (math.isfinite(radius) and 0 < radius <= RADIUS_MAX):
        why = f"radius = {radius:g} is not a positive number up to {RADIUS_MAX:g}"
    elif not (np.isfinite(pts).all() and np.allclose(np.linalg.norm(pts, axis=1), radius, rtol=1e-9, atol=0)):
        why = f"the points are not on the sphere of radius {radius:g}"
    elif not (w.size == dens.size == pts.shape[0] and np.isfinite(w).all() and (w > 0).all()
              and math.isclose(float(w.sum()), area, rel_tol=1e-9)):
        why = f"the area weights are not {pts.shape[0]} positive numbers summing to the sphere's area 4 pi c^2 = {area:.6g}"
    elif not np.isfinite(dens).all():
        why = f"the density has {int(np.sum(~np.isfinite(dens)))} non-finite value(s) (NaN or inf) of {dens.size}"
    if why is not None:
        raise UsageError(f"{path}: {why}; expected a file written by 'fokker-planck solve'")


def _load_observables(path: Path) -> dict[str, np.ndarray]:
    """The columns of observables.csv, or a one-line error if it is not the file 'solve' writes."""
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
        if not rows or tuple(rows[0]) != OBSERVABLE_NAMES:
            raise ValueError(f"the header is not {','.join(OBSERVABLE_NAMES)}")
        data = np.array([[float(v) for v in row] for row in rows[1:]], dtype=float).reshape(-1, len(OBSERVABLE_NAMES))
    except (OSError, ValueError, UnicodeDecodeError, csv.Error) as exc:
        raise UsageError(f"{path}: not an observables file written by 'fokker-planck solve' ({exc})") from None
    return {k: data[:, i] for i, k in enumerate(OBSERVABLE_NAMES)}


def _so3_figures(d: Path, *, snapshots: bool, formats: Sequence[str] = ("png",), scale: str = "auto", foreign_check: bool = False) -> list[Path]:
    """The figures of an so(3) solve directory, drawn from its files by
    :func:`fokker_planck.io.plotting.solution_figures`: ``solve`` calls it on what it has just
    written, ``plot`` on what it finds, so both draw the same figures; ``snapshots`` adds one
    figure per snapshots/t=*.npz.  Returns the files written."""
    from fokker_planck.io.plotting import figure_paths, solution_figures

    keys = ("points", "weights", "density", "radius", "time")
    z = _load_npz(d / "solution.npz", keys + ("nlat", "nphi"))
    _check_density_file(d / "solution.npz", z)
    try:
        nlat, nphi = int(z["nlat"]), int(z["nphi"])
        grids = [(z["points"].reshape(nlat, nphi, 3), z["density"].reshape(nlat, nphi), d / "density.png", float(z["time"]))]
        for snap in sorted((d / "snapshots").glob("t=*.npz")) if snapshots and (d / "snapshots").is_dir() else []:
            s = _load_npz(snap, keys)
            _check_density_file(snap, s)
            grids.append((s["points"].reshape(nlat, nphi, 3), s["density"].reshape(nlat, nphi), snap.with_suffix(".png"), float(s["time"])))
    except (TypeError, ValueError) as exc:
        raise UsageError(f"{d}: the solution files do not fit their grid ({exc}); expected the output of 'fokker-planck solve'") from None
    obs = d / "observables.csv"
    history = _load_observables(obs) if obs.is_file() else None
    summary = None
    if (d / "summary.json").is_file():
        try:
            summary = json.loads((d / "summary.json").read_text())
        except (OSError, ValueError, UnicodeDecodeError) as exc:
            raise UsageError(f"{d / 'summary.json'}: not a summary written by 'fokker-planck solve' ({exc})") from None
    if foreign_check:
        targets = [p for g in grids for p in figure_paths(g[2], formats)]
        if history is not None and history["time"].size > 1:
            targets += figure_paths(d / "observables.png", formats)
        foreign = foreign_files(d, targets)
        if foreign:
            raise UsageError(f"{str(foreign[0])!r} exists and fokker-planck did not write it; it is not overwritten (move it away first)")
    return solution_figures(d, densities=grids, history=history, summary=summary, formats=formats, scale=scale)


def cmd_plot(args) -> dict:
    """``fokker-planck plot``: (re)draw the figures of a solve directory from its files, the same figures ``solve`` draws."""
    d = Path(args.dir)
    sol = d / "solution.npz"
    if not sol.is_file():
        raise UsageError(f"{str(d)!r} has no solution.npz; expected the output directory of 'fokker-planck solve'")
    try:
        with np.load(sol, allow_pickle=False) as probe:
            orbit = str(probe["orbit"]) if "orbit" in probe.files else "sphere"
            version = probe["format_version"][()] if "format_version" in probe.files else None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise UsageError(f"{sol}: cannot read it as a solution file ({type(exc).__name__}: {exc}); expected a file written by 'fokker-planck solve'") from None
    _check_format_version(sol, version)
    if orbit == "sphere-pair":
        from fokker_planck.cli.so4 import figure_from_solution

        z = _load_npz(sol, ("nlat", "nphi", "time", "marginal_plus_points", "marginal_plus_density", "marginal_minus_points",
                            "marginal_minus_density", "correlation_u", "correlation_density"))
        from fokker_planck.io.plotting import figure_paths

        formats = _figure_formats(args)
        foreign = foreign_files(d, figure_paths(d / "solution.png", formats))
        if foreign:
            raise UsageError(f"{str(foreign[0])!r} exists and fokker-planck did not write it; it is not overwritten (move it away first)")
        made = figure_from_solution(z, d / "solution.png", f"{d.name}, t = {float(z['time']):g}", formats=formats, scale=getattr(args, "scale", "auto"))
        record_files(d, made)
        return {"figures": [str(p) for p in made], "_text": "wrote " + ", ".join(str(p) for p in made)}
    made = _so3_figures(d, snapshots=True, formats=_figure_formats(args), scale=getattr(args, "scale", "auto"), foreign_check=True)
    record_files(d, made)
    return {"figures": [str(p) for p in made], "_text": "wrote " + ", ".join(str(p) for p in made)}


def cmd_compare(args) -> dict:
    """``fokker-planck compare``: a steady-state solve and a sample of the same case side by
    side (:mod:`fokker_planck.validation.compare`); status 1 when a z-score is beyond its Holm bound."""
    from fokker_planck.validation.compare import compare_figure, compare_runs, compare_text

    formats = _figure_formats(args)
    out = _output(args, [args.solve_dir, args.sample_dir]) if args.out else None
    try:
        result = compare_runs(Path(args.solve_dir), Path(args.sample_dir))
    except FokkerPlanckError as exc:
        raise UsageError(str(exc)) from None
    if out is not None:
        from fokker_planck.io.plotting import save

        with out as d:
            write_json(d / "compare.json", result)
            save(compare_figure(result), d / "compare.png", formats=formats)
    result["_text"] = compare_text(result) + (f"\nwrote {out.target}" if out is not None else "")
    result["_status"] = EXIT_OK if result["passed"] else EXIT_VALIDATION_FAILED
    return result
def cmd_sweep(args) -> dict:
    """``fokker-planck sweep``: :mod:`fokker_planck.io.sweep` (the grid, seeds, table and resumption)."""
    from fokker_planck.io.sweep import plan_sweep, run_sweep

    case = _case(args.case, args)
    _static_only(case, "sweep")
    for text in args.sets or ():  # nor a sweep that puts an AC field on its points
        if text.split("=", 1)[0].strip().startswith("system.ac_"):
            raise UsageError(f"--set {text}: 'sweep' works with the static field only and cannot honour an AC field ([system] ac_*); "
                             "loop over 'fokker-planck magnet --ac B1:F' or 'fokker-planck validate' with [validation] kind = \"magnet-ac\" instead")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: expected a positive integer")
    if args.executor != "dask" and (args.scheduler is not None or args.local_cluster):
        raise UsageError(f"{'--scheduler' if args.scheduler is not None else '--local-cluster'}: applies only to --executor dask")
    if args.executor == "dask" and (args.scheduler is None) == (not args.local_cluster):
        raise UsageError("--executor dask: give either --scheduler ADDRESS or --local-cluster")
    plan = plan_sweep(case, args.sets, run=args.run)
    r = run_sweep(plan, args.out, executor=args.executor, workers=args.workers, scheduler=args.scheduler, local_cluster=args.local_cluster,
                  force=args.force, retry_failed=args.retry_failed, progress=None if not args.json else False, command=args.argv,
                  inputs=[args.case], figure=not args.no_plot)
    summary = {
        "case": case.name, "run": plan.run.name, "keys": [k.name for k in plan.keys], "points": r.points, "done": r.done, "computed": r.computed,
        "skipped": r.skipped, "failed": r.failed, "not_converged": r.not_converged, "interrupted": r.interrupted, "wall_time_s": r.wall_time_s,
        "table": str(r.table), "figure": None if r.figure is None else str(r.figure), "message": r.message,
    }
    summary["_text"] = f"{case.name}: {r.message}; wrote {r.table}" + ("" if r.figure is None else f" and {r.figure}")
    if r.interrupted:
        summary["_status"] = EXIT_INTERRUPTED
    elif r.failed or r.not_converged:
        _not_converged(summary, f"{r.failed} point(s) failed and {r.not_converged} did not converge (status column of {r.table})")
    return summary


# -- magnets ([system] kind = "magnet"; fokker_planck.cli.magnet) ---------------------------
def _magnet_si(case: Case, summary: dict, command: str) -> None:
    """Add a magnet case's SI quantities to ``summary`` (nothing for other kinds)."""
    if case["system"]["kind"] == "magnet":
        from fokker_planck.io.magnet_cases import add_si

        add_si(case, summary, command)
