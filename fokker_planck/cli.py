"""The command line: a thin layer over the Python API.

    fokker-planck solve CASE --out DIR [--steady | --direct] [overrides]
    fokker-planck spectrum CASE [--k K]
    fokker-planck sample CASE --out DIR
    fokker-planck validate CASE... --out DIR [--full]
    fokker-planck plot DIR

User errors (bad file, key, value or option) exit with status 2 and one line on stderr.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shutil
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .cases import Case, CaseError, apply_overrides, load_case, schema_text
from .errors import FokkerPlanckError
from .evolution import OBSERVABLE_NAMES
from .files import jsonable as _jsonable
from .files import write_json, write_npz
from .provenance import provenance

__all__ = ["main"]

PROG = "fokker-planck"


class UsageError(Exception):
    """A command-line mistake: exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, status 2, no usage dump
        raise UsageError(message)


# -- files -------------------------------------------------------------------------
def _prepare_out(path: str, force: bool) -> Path:
    out = Path(path)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        if not force:
            raise UsageError(f"output {str(out)!r} exists and is not empty; pass --force to overwrite it")
        if out.is_dir():
            shutil.rmtree(out)
        else:
            out.unlink()
    out.mkdir(parents=True, exist_ok=True)
    return out


class _Progress:
    """A one-line progress bar on stderr, only when stderr is a terminal."""

    def __init__(self, label: str, enabled: bool | None = None) -> None:
        self.label = label
        self.enabled = sys.stderr.isatty() if enabled is None else enabled

    def __call__(self, done: float, total: float) -> None:
        if not self.enabled:
            return
        frac = min(1.0, done / total) if total else 1.0
        bar = "#" * int(30 * frac)
        print(f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}%", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled:
            print(file=sys.stderr)


# -- options ------------------------------------------------------------------------
_OVERRIDES = {
    "lmax": ("solver", "lmax", int),
    "method": ("solver", "method", str),
    "theta": ("dissipation", "theta", float),
    "sigma": ("noise", "sigma", float),
    "casimir": ("system", "casimir", float),
    "t_end": ("time", "t_end", float),
    "particles": ("monte-carlo", "particles", int),
    "mc_dt": ("monte-carlo", "dt", float),
    "mc_t_end": ("monte-carlo", "t_end", float),
    "seed": ("monte-carlo", "seed", int),
    "scheme": ("monte-carlo", "scheme", str),
}


def _add_overrides(p: argparse.ArgumentParser, keys: Sequence[str]) -> None:
    g = p.add_argument_group("overrides of the case file")
    flags = {"t_end": "--t-end", "mc_dt": "--dt", "mc_t_end": "--t-end"}
    for k in keys:
        sec, key, typ = _OVERRIDES[k]
        g.add_argument(flags.get(k, "--" + k), dest=k, type=typ, default=None, metavar=typ.__name__.upper(), help=f"[{sec}] {key}")


def _case(path: str, args) -> Case:
    case = load_case(path)
    over = {}
    for k, (sec, key, _) in _OVERRIDES.items():
        v = getattr(args, k, None)
        if v is not None:
            over[(sec, key)] = v
    return apply_overrides(case, over)


# -- commands -----------------------------------------------------------------------
def _cmd_solve(args) -> dict:
    from .plotting import plot_density, plot_observables
    from .problem import FokkerPlanckProblem

    case = _case(args.case, args)
    if case.is_heavy_top:
        raise UsageError(f"{case.source}: the spectral solver is for the so(3) sphere; kind = \"heavy-top\" works with 'sample' and 'validate'")
    out = _prepare_out(args.out, args.force)
    solver, tsec, init = case["solver"], case["time"], case["initial"]
    t0 = time.perf_counter()
    problem = FokkerPlanckProblem(case.system, lmax=solver["lmax"])
    b = problem.basis
    summary: dict[str, Any] = {"case": case.name, "case_file": case.source, "lmax": problem.lmax, "grid": [b.nlat, b.nphi]}
    exact = problem.exact
    summary["exact_law"] = None if exact is None else exact.describe()

    def solution(path, x, t):
        """One density file: the grid, its area weights and the density, with the coefficients."""
        write_npz(path, points=b.points.reshape(-1, 3), weights=b.weights.ravel(), density=problem.density(x).ravel(), coefficients=x,
                  lmax=problem.lmax, time=t, nlat=b.nlat, nphi=b.nphi, radius=b.radius)

    if args.direct:
        r = problem.steady_state()
        x, t_final = r.coefficients, math.inf
        summary.update(mode="direct steady state", time=None, mass=r.mass, converged=r.converged, residual=r.residual, error_vs_exact=r.error_vs_exact, message=r.message, min_density=r.min_density)
        history = None
    else:
        steady = bool(args.steady or tsec["steady"])
        x0 = problem.initial(init["kind"], mean=init["mean"], kappa=init["kappa"])
        t_end = tsec["t_end"]
        outs = np.unique(np.concatenate([np.linspace(0, t_end, tsec["outputs"] + 1)[1:], tsec["snapshots"]]))
        snaps = {float(s) for s in tsec["snapshots"]}
        (out / "snapshots").mkdir(exist_ok=True)
        csv_path = out / "observables.csv"
        with csv_path.open("w", newline="") as fh:
            csv.writer(fh).writerow(OBSERVABLE_NAMES)
        progress = _Progress("solve", None if not args.json else False)

        def on_output(t, x, row):
            with csv_path.open("a", newline="") as fh:
                csv.writer(fh).writerow([row[k] for k in OBSERVABLE_NAMES])
            if any(abs(t - s) <= 1e-9 * max(1.0, s) for s in snaps):
                solution(out / "snapshots" / f"t={t:.6g}.npz", x, t)
            progress(t, t_end)

        kw = {"method": solver["method"]}
        if solver["method"] != "exponential":
            kw["dt"] = solver["dt"]
        try:
            r = problem.evolve(x0, t_end=t_end, output_times=outs, steady_tol=tsec["steady_tol"] if steady else None, callback=on_output, **kw)
        finally:
            progress.close()
        x, t_final, history = r.coefficients, r.time, r.history
        summary.update(
            mode="evolution to steady state" if steady else "evolution",
            time=r.time, mass=float(history["mass"][-1]), converged=r.converged, reached_steady_state=r.reached_steady_state,
            residual=r.residual, error_vs_exact=r.error_vs_exact, message=r.message, method=r.method, steps=r.steps, min_density=float(history["min_density"][-1]),
        )
    solution(out / "solution.npz", x, t_final)
    summary["wall_time_s"] = time.perf_counter() - t0
    summary["parameters"] = case.sections
    summary["provenance"] = provenance()
    if not args.no_plot:
        plot_density(b.points, problem.density(x), out / "density.png", title=f"{case.name}, t = {t_final:g}")
        if history is not None:
            plot_observables(history, out / "observables.png")
    write_json(out / "summary.json", summary)
    summary["_text"] = (
        f"{case.name}: {summary['mode']} at t = {t_final:g}, lmax {problem.lmax}; mass {summary['mass']:.15g}; "
        f"residual {summary['residual']:.3g}; converged {summary['converged']}; "
        + ("error vs exact invariant law: n/a (none known)" if summary["error_vs_exact"] is None else f"max relative error vs the {summary['exact_law']['law']} law: {summary['error_vs_exact']:.3e}")
        + f"; wrote {out}"
    )
    return summary


def _cmd_spectrum(args) -> dict:
    from .problem import FokkerPlanckProblem

    case = _case(args.case, args)
    if case.is_heavy_top:
        raise UsageError(f"{case.source}: the relaxation spectrum needs the so(3) spectral solver, not kind = \"heavy-top\"")
    problem = FokkerPlanckProblem(case.system, lmax=case["solver"]["lmax"])
    s = problem.spectrum(k=args.k)
    ev = [{"re": float(z.real), "im": float(z.imag)} for z in s.eigenvalues]
    text = "\n".join(f"  lambda_{i + 1} = {z.real:+.12e} {z.imag:+.6e}i" for i, z in enumerate(s.eigenvalues))
    return {
        "case": case.name, "lmax": problem.lmax, "eigenvalues": ev, "relaxation_time": s.relaxation_time, "backward_errors": s.residuals,
        "converged": s.converged, "wall_time_s": s.wall_time_s, "message": s.message,
        "_text": f"{case.name} (lmax {problem.lmax}): slowest eigenvalues of the generator\n{text}\nrelaxation time 1/|Re lambda_1| = {s.relaxation_time:.10g}",
    }


def _cmd_sample(args) -> dict:
    from .sde import sample

    case = _case(args.case, args)
    out = _prepare_out(args.out, args.force)
    mc = case["monte-carlo"]
    progress = _Progress("sample", None if not args.json else False)
    init: Any = "uniform"
    if not case.is_heavy_top and case["initial"]["kind"] == "von-mises-fisher":
        from .sde import VonMisesFisherInitial

        init = VonMisesFisherInitial(mean=case["initial"]["mean"], kappa=case["initial"]["kappa"], radius=case.system.casimir)
    r = sample(case.system, particles=mc["particles"], dt=mc["dt"], t_end=case.mc_t_end, seed=mc["seed"], scheme=mc["scheme"], initial=init, block=mc["block"], workers=mc["workers"], progress=progress)
    progress.close()
    write_npz(out / "samples.npz", points=r.final, time=r.t_end, seed=r.seed, dt=r.dt, scheme=r.scheme)
    summary = {
        "case": case.name, "particles": r.particles_done, "steps": r.steps, "dt": r.dt, "time": r.t_end, "seed": r.seed, "scheme": r.scheme,
        "interrupted": r.interrupted, "wall_time_s": r.wall_time_s, "particle_steps_per_s": r.particle_steps_per_s, "message": r.message,
        "parameters": case.sections, "provenance": provenance(),
    }
    write_json(out / "summary.json", summary)
    summary["_text"] = f"{case.name}: {r.message}; {r.particle_steps_per_s / 1e6:.1f} M particle-steps/s; wrote {out / 'samples.npz'}"
    if r.interrupted:
        summary["_status"] = 130
    return summary


def _cmd_validate(args) -> dict:
    from .validation import validate_cases

    out = _prepare_out(args.out, args.force)
    cases = [_case(c, args) for c in args.cases]
    report = validate_cases(cases, out=out, mode="full" if args.full else "quick", progress=not args.json and sys.stderr.isatty())
    lines = []
    for c in report["cases"]:
        own = [k for k in c["checks"] if k["kind"] != "claim"]
        claims = [k for k in c["checks"] if k["kind"] == "claim"]
        line = f"{c['case']}: {'PASS' if c['passed'] else 'FAIL'} ({sum(k['passed'] for k in own)}/{len(own)} checks pass)"
        if claims:
            line += "; paper claims: " + ", ".join("holds" if k["passed"] else "REFUTED" for k in claims)
        lines.append(line)
    report["_text"] = "\n".join(lines) + f"\nreport: {out / 'report.html'}"
    report["_status"] = 0 if report["passed"] else 1
    return report


def _cmd_plot(args) -> dict:
    from .evolution import OBSERVABLE_NAMES as names
    from .plotting import plot_density, plot_observables

    d = Path(args.dir)
    sol = d / "solution.npz"
    if not sol.is_file():
        raise UsageError(f"{str(d)!r} has no solution.npz; expected the output directory of 'fokker-planck solve'")
    z = np.load(sol)
    nlat, nphi = int(z["nlat"]), int(z["nphi"])
    made = [plot_density(z["points"].reshape(nlat, nphi, 3), z["density"].reshape(nlat, nphi), d / "density.png", title=f"t = {float(z['time']):g}")]
    obs = d / "observables.csv"
    if obs.is_file():
        data = np.genfromtxt(obs, delimiter=",", names=True)
        if data.size > 1:
            made.append(plot_observables({k: data[k] for k in names}, d / "observables.png"))
    for snap in sorted((d / "snapshots").glob("t=*.npz")) if (d / "snapshots").is_dir() else []:
        s = np.load(snap)
        made.append(plot_density(s["points"].reshape(nlat, nphi, 3), s["density"].reshape(nlat, nphi), snap.with_suffix(".png"), title=snap.stem))
    return {"figures": [str(p) for p in made], "_text": "wrote " + ", ".join(str(p) for p in made)}


# -- parser ------------------------------------------------------------------------
EXAMPLES = {
    "solve": "examples:\n  fokker-planck solve validation/cases/paper-rigid-body.toml --steady --out runs/paper\n  fokker-planck solve case.toml --direct --lmax 48 --out runs/direct --json",
    "spectrum": "example:\n  fokker-planck spectrum validation/cases/paper-rigid-body.toml --lmax 48 --k 4",
    "sample": "example:\n  fokker-planck sample validation/cases/paper-rigid-body.toml --particles 400000 --dt 0.1 --out runs/mc",
    "validate": "examples:\n  fokker-planck validate validation/cases/*.toml --out runs/validation\n  fokker-planck validate validation/cases/paper-rigid-body.toml --full --out runs/paper-full",
    "plot": "example:\n  fokker-planck plot runs/paper",
}


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description="Noise and dissipation on coadjoint orbits: spectral Fokker-Planck solves, Monte Carlo, validation.",
                epilog="\n\n".join(EXAMPLES.values()) + "\n\ncase-file keys (section, key, expected, default):\n" + schema_text(),
                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    common = _Parser(add_help=False)
    common.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")

    s = sub.add_parser("solve", parents=[common], help="evolve a density (or solve for the steady state)", epilog=EXAMPLES["solve"], formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("case")
    s.add_argument("--out", required=True, help="output directory")
    s.add_argument("--force", action="store_true", help="overwrite a non-empty output directory")
    mode = s.add_mutually_exclusive_group()
    mode.add_argument("--steady", action="store_true", help="evolve until the steady-state criterion of [time] holds")
    mode.add_argument("--direct", action="store_true", help="solve for the steady state directly (sparse LU)")
    s.add_argument("--no-plot", action="store_true", help="skip the figures")
    _add_overrides(s, ["lmax", "method", "theta", "sigma", "casimir", "t_end"])
    s.set_defaults(func=_cmd_solve)

    s = sub.add_parser("spectrum", parents=[common], help="slowest eigenvalues and the relaxation time", epilog=EXAMPLES["spectrum"], formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("case")
    s.add_argument("--k", type=int, default=6, help="number of eigenvalues (default 6)")
    _add_overrides(s, ["lmax", "theta", "sigma", "casimir"])
    s.set_defaults(func=_cmd_spectrum)

    s = sub.add_parser("sample", parents=[common], help="Monte Carlo sampling of the SDE", epilog=EXAMPLES["sample"], formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("case")
    s.add_argument("--out", required=True)
    s.add_argument("--force", action="store_true")
    _add_overrides(s, ["particles", "mc_dt", "seed", "scheme", "theta", "sigma", "casimir", "mc_t_end"])
    s.set_defaults(func=_cmd_sample)

    s = sub.add_parser("validate", parents=[common], help="solver vs sampler vs exact law, with a report", epilog=EXAMPLES["validate"], formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("cases", nargs="+", metavar="CASE")
    s.add_argument("--out", required=True)
    s.add_argument("--force", action="store_true")
    s.add_argument("--full", action="store_true", help="full mode (paper-size runs); default quick")
    _add_overrides(s, ["particles", "seed", "lmax"])
    s.set_defaults(func=_cmd_validate)

    s = sub.add_parser("plot", parents=[common], help="figures of a solution directory", epilog=EXAMPLES["plot"], formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("dir")
    s.set_defaults(func=_cmd_plot)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 1 failed validation, 2 user error, 130 interrupted)."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 2
        result = args.func(args)
    except UsageError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except (CaseError, FokkerPlanckError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; files already written are complete", file=sys.stderr)
        return 130
    except SystemExit as exc:  # argparse after --help
        return int(exc.code or 0)
    status = int(result.pop("_status", 0))
    text = result.pop("_text", "")
    if getattr(args, "json", False):
        print(json.dumps(_jsonable(result), indent=2))
    elif text:
        print(text)
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
