"""The command line: a thin layer over the Python API.

    fokker-planck solve CASE --out DIR [--steady | --direct] [overrides]
    fokker-planck spectrum CASE [--k K]
    fokker-planck sample CASE --out DIR [--executor local|serial|dask] [--workers N] [--scheduler ADDRESS | --local-cluster]
    fokker-planck validate CASE... --out DIR [--full]
    fokker-planck plot DIR
    fokker-planck compare SOLVE_DIR SAMPLE_DIR [--out DIR]
    fokker-planck sweep CASE --set SECTION.KEY=VALUES... --run NAME --out DIR

Every input (case file, options, values) is checked, and the problem built, before the
output directory is touched; the directory is written aside and put in place at the end
(:class:`~fokker_planck.io.files.OutputDirectory`), so a failed run leaves no partial
directory and loses no earlier result.  Exit statuses: :data:`EXIT_TEXT`.
This module imports no numerics; the commands are in :mod:`fokker_planck.cli.commands`.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Sequence

from fokker_planck.cli.shared import _METAVAR, _OVERRIDES, UsageError, _flag
from fokker_planck.errors import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_NOT_TRUSTED, EXIT_OK, EXIT_VALIDATION_FAILED, CaseError, FokkerPlanckError, SolverError
from fokker_planck.schema import OUTPUT_MARKER as MARKER
from fokker_planck.schema import schema_text
from fokker_planck.threads import THREADS_ENV, claim_process, limited, parse_threads, set_threads, thread_count

__all__ = ["main"]

PROG = "fokker-planck"

#: status of a run whose standard output was closed early (128 + SIGPIPE, as a shell reports it)
EXIT_BROKEN_PIPE = 141

EXIT_TEXT = f"""exit status:
  {EXIT_OK}    done (every result converged; every validation check passed)
  {EXIT_VALIDATION_FAILED}    a validation check failed (see the report)
  {EXIT_BAD_INPUT}    bad input: a file, key, value or option, or an output that cannot be written;
       one line on stderr names it (nothing is left behind)
  {EXIT_NOT_TRUSTED}    numerical failure (nothing is written) or a result that is not converged
       (written, with converged = false in summary.json); one line on stderr says
       what and what to try
  {EXIT_INTERRUPTED}  interrupted (Ctrl-C or SIGTERM); what was finished is kept, marked
       "complete": false; an earlier complete result is never replaced by it (the
       partial one is put beside it, as DIR.interrupted-<time>)
  {EXIT_BROKEN_PIPE}  standard output closed early (e.g. piped into head); nothing printed

--out DIR is created for the run; an existing DIR is replaced only with --force and only
if fokker-planck wrote it (it holds a {MARKER} marker listing its files), never a
file, a directory of yours, or one holding a case file. It is replaced only after every
input has been checked and the run has finished, so a failed run keeps the earlier result."""


class _StdoutGone(Exception):
    """Standard output could not be written (a closed pipe, a full device)."""

    def __init__(self, error: OSError) -> None:
        super().__init__(str(error))
        self.error = error


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, status 2, no usage dump
        raise UsageError(message)


# -- options ------------------------------------------------------------------------
def _add_overrides(p: argparse.ArgumentParser, keys: Sequence[str]) -> None:
    g = p.add_argument_group("overrides of the case file")
    for k in keys:
        sec, key, kind = _OVERRIDES[k]
        g.add_argument(_flag(k), dest=k, default=None, metavar=_METAVAR[kind], help=f"[{sec}] {key}")


def _add_figure_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("figures")
    g.add_argument("--format", dest="formats", default="png", metavar="FMT[,FMT]", help="figure files: png, pdf, svg, comma-separated (default png)")
    g.add_argument("--scale", choices=("auto", "linear", "log"), default="auto",
                   help="colour scale of the densities; auto (default): log when max P / min P > 1e3, else linear")
    g.add_argument("--log", dest="scale", action="store_const", const="log", help="log colour scale (same as --scale log)")


def _add_sample_executor_options(p: argparse.ArgumentParser) -> None:
    """Where ``sample`` runs its batches of streams (the names of :mod:`fokker_planck.executors`, as ``sweep``)."""
    g = p.add_argument_group("where the streams run (the numbers are the same to the bit on every executor)")
    g.add_argument("--executor", default=None, choices=("local", "serial", "dask"),
                   help="local: --workers processes; serial: this process; dask: a Dask cluster (--scheduler or --local-cluster); "
                        "default: [monte-carlo] workers processes (1: this process), or local when --workers is given")
    g.add_argument("--workers", type=int, default=None, metavar="N",
                   help="processes of --executor local (default: the number of CPUs) or of a dask --local-cluster; instead of [monte-carlo] workers")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS", help="address of a running dask scheduler, e.g. tcp://host:8786 (with --executor dask)")
    g.add_argument("--local-cluster", action="store_true", help="start a dask LocalCluster of --workers processes for this run (with --executor dask)")


# -- parser ------------------------------------------------------------------------
EXAMPLES = {
    "solve": "examples:\n  fokker-planck solve validation/cases/paper-rigid-body.toml --steady --out runs/paper\n  fokker-planck solve case.toml --direct --lmax 48 --out runs/direct --json",
    "spectrum": "example:\n  fokker-planck spectrum validation/cases/paper-rigid-body.toml --lmax 48 --k 4",
    "sample": "examples:\n  fokker-planck sample validation/cases/paper-rigid-body.toml --particles 400000 --dt 0.1 --out runs/mc\n"
              "  fokker-planck sample validation/cases/paper-rigid-body.toml --particles 4000000 --executor dask --scheduler tcp://host:8786 --out runs/mc-big",
    "validate": "examples:\n  fokker-planck validate validation/cases/*.toml --out runs/validation\n  fokker-planck validate validation/cases/paper-rigid-body.toml --full --out runs/paper-full",
    "plot": "example:\n  fokker-planck plot runs/paper",
    "sweep": "examples:\n  fokker-planck sweep validation/cases/paper-rigid-body.toml --set dissipation.theta=0:1.5:16 --set noise.sigma=0.05:1.5:16 "
             "--run lyapunov --particles 2000 --dt 0.01 --t-end 100 --out runs/lyapunov-map\n"
             "  fokker-planck sweep case.toml --set noise.sigma=0.2,0.5,1 --run steady --executor dask --scheduler tcp://host:8786 --out runs/energy",
}


_OUT_HELP = "output directory (created for the run)"
_FORCE_HELP = f"replace DIR if it is an earlier output of fokker-planck ({MARKER} marker); never anything else"


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description="Noise and dissipation on coadjoint orbits: spectral Fokker-Planck solves, Monte Carlo, validation.",
                epilog="\n\n".join(EXAMPLES.values()) + "\n\n" + EXIT_TEXT + "\n\ncase-file keys (section, key, expected, default):\n" + schema_text(),
                formatter_class=argparse.RawDescriptionHelpFormatter)
    threads_help = (f"threads of BLAS, LAPACK and SHTns (default: ${THREADS_ENV}, else 1; "
                    "docs/guide.md, Threads)")
    p.add_argument("--threads", default=argparse.SUPPRESS, metavar="N", help=threads_help)
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    common = _Parser(add_help=False)
    common.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    common.add_argument("--threads", default=argparse.SUPPRESS, metavar="N", help=threads_help)

    s = sub.add_parser("solve", parents=[common], help="evolve a density (or solve for the steady state)", epilog=EXAMPLES["solve"] + "\n\n" + EXIT_TEXT, formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("case")
    s.add_argument("--out", required=True, help=_OUT_HELP)
    s.add_argument("--force", action="store_true", help=_FORCE_HELP)
    mode = s.add_mutually_exclusive_group()
    mode.add_argument("--steady", action="store_true", help="evolve until the steady-state criterion of [time] holds")
    mode.add_argument("--direct", action="store_true", help="solve for the steady state directly (sparse LU)")
    s.add_argument("--no-plot", action="store_true", help="skip the figures")
    _add_overrides(s, ["lmax", "method", "theta", "sigma", "radius", "t_end"])
    _add_figure_options(s)
    s.set_defaults(func="solve")

    s = sub.add_parser("spectrum", parents=[common], help="slowest eigenvalues and the relaxation time", epilog=EXAMPLES["spectrum"] + "\n\n" + EXIT_TEXT, formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("case")
    s.add_argument("--k", type=int, default=6, help="number of eigenvalues (default 6)")
    _add_overrides(s, ["lmax", "theta", "sigma", "radius"])
    s.set_defaults(func="spectrum")

    s = sub.add_parser("sample", parents=[common], help="Monte Carlo sampling of the SDE", epilog=EXAMPLES["sample"] + "\n\n" + EXIT_TEXT, formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("case")
    s.add_argument("--out", required=True, help=_OUT_HELP)
    s.add_argument("--force", action="store_true", help=_FORCE_HELP)
    _add_overrides(s, ["particles", "mc_dt", "seed", "scheme", "theta", "sigma", "radius", "mc_t_end"])
    _add_sample_executor_options(s)
    s.set_defaults(func="sample")

    s = sub.add_parser("validate", parents=[common], help="solver vs sampler vs exact law, with a report", epilog=EXAMPLES["validate"] + "\n\n" + EXIT_TEXT, formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("cases", nargs="+", metavar="CASE")
    s.add_argument("--out", required=True, help=_OUT_HELP)
    s.add_argument("--force", action="store_true", help=_FORCE_HELP)
    s.add_argument("--full", action="store_true", help="full mode (paper-size runs); default quick")
    _add_overrides(s, ["particles", "seed", "lmax"])
    s.set_defaults(func="validate")

    s = sub.add_parser("compare", parents=[common], help="a steady-state solve and a sample of the same case side by side",
                       epilog="example:\n  fokker-planck compare runs/paper runs/mc --out runs/compare\n\n" + EXIT_TEXT, formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("solve_dir", metavar="SOLVE_DIR")
    s.add_argument("sample_dir", metavar="SAMPLE_DIR")
    s.add_argument("--out", default=None, help="directory for compare.json and the figure (default: print only)")
    s.add_argument("--force", action="store_true", help=_FORCE_HELP)
    s.add_argument("--format", dest="formats", default="png", metavar="FMT[,FMT]", help="figure files: png, pdf, svg, comma-separated (default png)")
    s.set_defaults(func="compare")
    s = sub.add_parser("sweep", parents=[common], help="one case over a grid of case-file values: a resumable table and a figure",
                       epilog=EXAMPLES["sweep"] + "\n\nVALUES: start:stop:num (numpy.linspace, both ends included), a comma list a,b,c, or one value; "
                       "the grid is the Cartesian product (first --set slowest); point i runs with a seed drawn from the case seed and i. "
                       "Rerunning the same command with the same --out skips the points already in its sweep.csv.\n\n" + EXIT_TEXT,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("case")
    s.add_argument("--set", dest="sets", action="append", default=[], metavar="SECTION.KEY=VALUES", help="a swept key and its values (repeat for a grid)")
    s.add_argument("--run", default="lyapunov", metavar="NAME", help="what each point computes: lyapunov, steady, spectrum, sample (default lyapunov)")
    s.add_argument("--out", required=True, help="output directory (created; an earlier sweep of the same settings is resumed)")
    s.add_argument("--force", action="store_true", help=_FORCE_HELP + "; starts the sweep afresh")
    s.add_argument("--retry-failed", action="store_true", help="run again the points whose status is failed")
    s.add_argument("--executor", default="local", choices=("local", "serial", "dask"), help="where the points run (default local processes)")
    s.add_argument("--workers", type=int, default=None, metavar="N", help="worker processes (local, dask --local-cluster; default: the number of CPUs)")
    s.add_argument("--scheduler", default=None, metavar="ADDRESS", help="address of a dask scheduler (with --executor dask)")
    s.add_argument("--local-cluster", action="store_true", help="start a dask LocalCluster of --workers processes (with --executor dask)")
    s.add_argument("--no-plot", action="store_true", help="skip the figure")
    _add_overrides(s, ["particles", "mc_dt", "seed", "scheme", "mc_t_end", "lmax"])
    s.set_defaults(func="sweep")
    s = sub.add_parser("magnet", parents=[common], help="a magnet case in SI units: <m>, relaxation times, magnetisation curve, AC susceptibility",
                       epilog="examples:\n  fokker-planck magnet validation/cases/magnet-uniaxial.toml --curve field=0:0.05:50 --chi 1e3:1e10:200 --out runs/magnet"
                       "\n  fokker-planck magnet validation/cases/magnet-uniaxial.toml --ac 0.02:1e8 --ac-direction 1,0,0 --rotating 0,1,0 --out runs/rotating"
                       "\n\n" + EXIT_TEXT, formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("case")
    s.add_argument("--out", required=True, help=_OUT_HELP)
    s.add_argument("--force", action="store_true", help=_FORCE_HELP)
    s.add_argument("--curve", metavar="field=B0:B1:N", help="magnetisation curve at N field magnitudes B0..B1 [T] along the case's field (else the axis)")
    s.add_argument("--chi", metavar="F0:F1:N", help="AC susceptibility at N log-spaced frequencies F0..F1 [Hz]")
    s.add_argument("--probe", metavar="X,Y,Z", help="direction of the probe field and of m.e (default: the field's, else the axis)")
    s.add_argument("--ac", metavar="B1:F", help="periodic state under B0 + B1 e cos(2 pi F t): amplitude B1 [T], frequency F [Hz]")
    s.add_argument("--ac-direction", metavar="X,Y,Z", help="e, the direction of the AC field (default: the field's, else the axis)")
    s.add_argument("--rotating", metavar="X,Y,Z", help="e', adds B1 e' sin(2 pi F t) to --ac: a rotating field when e' is perpendicular to e")
    s.add_argument("--k", type=int, default=1, help="eigenvalues of the certified spectrum (default 1; 0 skips it)")
    s.add_argument("--no-plot", action="store_true", help="skip the figures")
    _add_overrides(s, ["lmax"])
    s.set_defaults(func="magnet")

    s = sub.add_parser("plot", parents=[common], help="figures of a solution directory", epilog=EXAMPLES["plot"] + "\n\n" + EXIT_TEXT, formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("dir")
    _add_figure_options(s)
    s.set_defaults(func="plot")
    return p


def _error(message: str, status: int) -> int:
    print(f"{PROG}: {message}", file=sys.stderr)
    return status


def _stdout_gone(exc: OSError) -> int:
    """Standard output cannot be written: point it at /dev/null (so the interpreter's last
    flush cannot fail again) and give the status: quiet for a closed pipe, one line otherwise."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass
    if isinstance(exc, BrokenPipeError):
        return EXIT_BROKEN_PIPE
    return _error(f"error: cannot write to standard output: {exc.strerror or exc}", EXIT_BAD_INPUT)


class _Signals:
    """SIGTERM (a batch scheduler ending a job, ``kill``) handled as Ctrl-C while a command runs:
    KeyboardInterrupt, so finished work is kept; :attr:`terminated` says which signal came."""

    def __init__(self) -> None:
        self.terminated = False
        self._old = None

    def _handle(self, signum, frame):
        self.terminated = True
        raise KeyboardInterrupt

    def __enter__(self):
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGTERM, self._handle)
        return self

    def __exit__(self, *exc) -> bool:
        import signal

        if self._old is not None:
            signal.signal(signal.SIGTERM, self._old)
        return False

    def message(self, note: str = "") -> str:
        """The one line of an interrupted run (``note``: where its result went, when it says)."""
        how = "terminated (SIGTERM)" if self.terminated else "interrupted"
        return f"{how}; files already written are complete" + (f"; {note}" if note else "")


def _os_message(exc: OSError) -> str:
    where = " -> ".join(str(f) for f in (exc.filename, exc.filename2) if f is not None)
    return f"{where}: {exc.strerror}" if where and exc.strerror else str(exc)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (:data:`EXIT_TEXT`)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    with _Signals() as signals:
        return _main(argv, signals)


def _main(argv: list[str], signals: _Signals) -> int:
    parser = _parser()
    try:
        try:
            args = parser.parse_args(argv)
            if args.command is None:
                parser.print_help()
                return EXIT_BAD_INPUT
            args.argv = [PROG, *argv]
            if hasattr(args, "threads"):
                set_threads(parse_threads(args.threads, source="--threads"))
            thread_count()  # a bad $FOKKER_PLANCK_THREADS is refused before any work
            claim_process()
            # the numerics, imported only to run a command
            if args.func == "magnet":
                from fokker_planck.cli import magnet as commands
            else:
                from fokker_planck.cli import commands

            with limited():
                result = getattr(commands, f"cmd_{args.func}")(args)
        except (UsageError, CaseError) as exc:
            return _error(f"error: {exc}", EXIT_BAD_INPUT)
        except SolverError as exc:
            return _error(f"numerical failure: {exc}", EXIT_NOT_TRUSTED)
        except FokkerPlanckError as exc:
            return _error(f"error: {exc}", EXIT_BAD_INPUT)
        except KeyboardInterrupt as exc:
            return _error(signals.message("; ".join(getattr(exc, "__notes__", ()))), EXIT_INTERRUPTED)
        except MemoryError:
            return _error("error: out of memory; use a smaller lmax, fewer particles or a smaller block", EXIT_BAD_INPUT)
        except OSError as exc:
            return _error(f"error: {_os_message(exc)}", EXIT_BAD_INPUT)
        except SystemExit as exc:  # argparse after --help
            return int(exc.code or 0)
        except (ArithmeticError, ValueError) as exc:  # the last line of defence against a solver failure
            if isinstance(exc, ValueError) and type(exc).__name__ != "LinAlgError":  # (numpy's LinAlgError is a ValueError)
                raise
            return _error(f"numerical failure: {type(exc).__name__}: {exc}", EXIT_NOT_TRUSTED)
        status = int(result.pop("_status", EXIT_OK))
        warnings = result.pop("_warnings", [])
        if status == EXIT_INTERRUPTED:  # a command that kept its finished part and returned
            warnings.insert(0, signals.message(result.pop("_note", "")))
        if result.get("converged") is False and status == EXIT_OK:  # whatever command: a result not converged is not trusted
            status = EXIT_NOT_TRUSTED
            warnings.append(f"NOT CONVERGED: {result.get('message', 'the result is not converged')}")
        text = result.pop("_text", "")
        try:
            if getattr(args, "json", False):
                from fokker_planck.io.files import jsonable

                print(json.dumps(jsonable(result), indent=2))
            elif text:
                print(text)
            if sys.stdout is not None:  # (None when the shell closed it: print wrote nothing)
                sys.stdout.flush()
        except OSError as exc:
            raise _StdoutGone(exc) from None
    except _StdoutGone as gone:
        return _stdout_gone(gone.error)
    for w in warnings:
        print(f"{PROG}: {w}", file=sys.stderr)
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
