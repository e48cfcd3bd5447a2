"""Sweeps: one case run over a grid of case-file values, as a resumable table and a figure.

    fokker-planck sweep CASE --set dissipation.theta=0:1.5:16 --set noise.sigma=0.05:1.5:16 --run lyapunov --out DIR

**Grid.**  Each ``--set SECTION.KEY=VALUES`` names a scalar key of the case file (numbers,
integers, names, booleans) and its values: ``start:stop:num`` (``numpy.linspace(start, stop,
num)``, both ends included), a comma list ``a,b,c``, or one value.  The grid is the Cartesian
product in the order the keys were given (the first key varies slowest); point i is the i-th
element of that product.  Every point's case is built and checked before anything runs, so a
bad value is refused up front naming its ``--set``.

**Seeds.**  Point i runs with the case-file seed replaced by

    seed_i = 1 + (SeedSequence([SEED_ENTROPY, seed], spawn_key=(i,)).generate_state(1, uint64)[0] mod (2⁶³ - 1)),

``seed`` the case's [monte-carlo] seed: a function of the case seed and the point index only,
so a point's numbers do not depend on the executor, the number of workers, the order in which
points finish, or on which run (first or resumed) computed it.

**Runs** (:data:`RUNS`): a name for a picklable ``function(case) -> dict`` of scalar results,
each ``q`` with its standard error ``q_se`` (empty for a deterministic result, whose accuracy
is the ``converged`` status instead):

* ``lyapunov``: the exponents λ₁ ≥ λ₂ (≥ … on the heavy top's orbit) and their sum of the
  scheme (:func:`fokker_planck.dynamics.lyapunov.lyapunov_exponents`, CLT errors over particles);
* ``steady``: the mean energy E∞h of the spectral steady state (so(3));
* ``spectrum``: the relaxation time 1/|Re λ₁| of the generator (so(3)), with its estimated error
  (in model time; a magnet case also in seconds, ``relaxation_time_s``);
* ``sample``: time averages after the burn-in of the standard observables
  (:class:`fokker_planck.sampling.observables.StateObservables`) with their Monte Carlo errors.

**Table** ``sweep.csv``: one row per point — ``point``, the swept keys, the results, ``seed``,
``wall_time_s``, ``status`` (ok, not-converged, failed) and ``message``; floats are written to
the last bit (``repr``).  The sidecar ``sweep.json`` records the case hash (SHA-256 of the case's
sections after defaults and overrides, the swept keys blanked), the run and its settings, the
grid and the columns.  Rows are appended and flushed to disk as points finish, so an interrupt
(Ctrl-C, a lost machine) keeps every finished point; rerunning the same command in the same
directory skips the points already in the table (a failed point is a finished point — its
failure is reproducible — unless ``--retry-failed``) and, once every point is done, rewrites
the table in point order, so it equals a one-shot run's (the wall times apart).  A directory
holding a sweep of other settings is not touched unless ``--force`` (then it is replaced).

**Figure** ``sweep.png``: two keys, a heat map of the main result with its standard-error map
(for lyapunov, the zero contour of λ₁, and the λ₁ = -1 contour); one key, the results against
it with error bars.
"""

from __future__ import annotations

import copy
import csv
import hashlib
import io
import itertools
import json
import math
import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, Executor, wait
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from fokker_planck.io.cases import Case, apply_overrides
from fokker_planck.errors import CaseError, FokkerPlanckError, InvalidParameterError, InvalidTypeError
from fokker_planck.schema import BOOLEAN, LMAX_VALUE, NON_NEGATIVE, NUMBER, POSITIVE, POSITIVE_INT, SCHEMA

__all__ = [
    "SweepRun", "RUNS", "get_run", "SweepKey", "parse_set", "SweepPlan", "plan_sweep", "point_seed", "case_hash",
    "SweepResult", "run_sweep", "read_table", "plot_sweep", "SEED_ENTROPY", "TABLE", "SIDECAR", "FIGURE", "SWEEP_FORMAT_VERSION",
]

#: the first word of every point's seed entropy (the sweep's own, so that no point's seed is the case seed's stream)
SEED_ENTROPY = 0x5377656570  # "Sweep"
#: layout version of sweep.csv / sweep.json
SWEEP_FORMAT_VERSION = 1
TABLE, SIDECAR, FIGURE = "sweep.csv", "sweep.json", "sweep.png"
#: columns before and after the results
_HEAD, _TAIL = ("point",), ("seed", "wall_time_s", "status", "message")
STATUSES = ("ok", "not-converged", "failed")


# -- runs -------------------------------------------------------------------------------------
def _initial(case: Case):
    """The case's initial law as the sampler takes it."""
    from fokker_planck.sampling.sde import VonMisesFisherInitial

    init = case["initial"]
    if init["kind"] == "von-mises-fisher":
        return VonMisesFisherInitial(mean=init["mean"], kappa=init["kappa"], radius=case.system.radius)
    return "uniform"


def _lyapunov_quantities(case: Case) -> tuple[str, ...]:
    from fokker_planck.dynamics.lyapunov import _tangent_setup

    q = _tangent_setup(case.system)[1]  # the orbit's dimension: 2 on S², 4 on the heavy top's orbit
    return tuple(f"lambda_{j + 1}" for j in range(q)) + ("lambda_sum",)


def _run_lyapunov(case: Case) -> dict:
    from fokker_planck.dynamics.lyapunov import lyapunov_exponents

    mc = case["monte-carlo"]
    r = lyapunov_exponents(case.system, particles=mc["particles"], dt=mc["dt"], t_end=case.mc_t_end, burn_in=case.burn_in, seed=mc["seed"],
                           scheme=mc["scheme"], initial=_initial(case))
    out: dict[str, Any] = {}
    for j, (v, s) in enumerate(zip(r.exponents, r.standard_errors)):
        out[f"lambda_{j + 1}"], out[f"lambda_{j + 1}_se"] = float(v), float(s)
    out["lambda_sum"], out["lambda_sum_se"] = r.sum, r.sum_standard_error
    out["status"] = "not-converged" if "NOT YET ORDERED" in r.message else "ok"
    out["message"] = r.message
    return out


def _check_lyapunov(case: Case) -> None:
    from fokker_planck.dynamics.lyapunov import _tangent_setup

    _tangent_setup(case.system)
    _check_sampler(case)


def _check_sampler(case: Case) -> None:
    """The step against the drift's limits at this point (as the sampler will check it)."""
    from fokker_planck.sampling.sde import drift_rates, get_sde_scheme

    if case.kind.state_scaled_rates:  # the heavy top: checked at the initial states' scales when it runs
        return
    mc = case["monte-carlo"]
    if not case.burn_in < case.mc_t_end:
        raise CaseError(f"{case.origin('monte-carlo', 'burn_in')}: the burn-in must end before t_end = {case.mc_t_end:g} "
                        "(set it with --set monte-carlo.burn_in=T)")
    drift_rates(case.system).check(mc["dt"], get_sde_scheme(mc["scheme"]), case.mc_t_end)


def _check_spectral(case: Case) -> None:
    if case.kind.name != "so3":
        raise InvalidParameterError(f"[system] kind = {case['system']['kind']!r}: this run needs the so(3) spectral solver")


def _problem(case: Case):
    from fokker_planck.spectral.sphere.problem import FokkerPlanckProblem

    return FokkerPlanckProblem(case.system, lmax=case["solver"]["lmax"], tol=case["solver"]["tol"])


def _run_steady(case: Case) -> dict:
    import numpy as np

    problem = _problem(case)
    ss = problem.steady_state()
    b = problem.basis
    w = b.weights * b.grid_values(ss.coefficients)
    energy = float(np.sum(w * case.system.hamiltonian.value(b.points)))
    return {"mean_energy": energy, "mean_energy_se": math.nan, "status": "ok" if ss.converged else "not-converged",
            "message": f"lmax {ss.lmax}: {ss.message}"}


def _time_unit_s(case: Case) -> float | None:
    """A magnet case's model time unit in seconds (its model is the c = σ = 1 gauge: the unit is τ_N), else None."""
    m = case.magnet
    return None if m is None else float(m.model().time_unit)


def _spectrum_quantities(case: Case) -> tuple[str, ...]:
    """relaxation_time (model time); for a magnet also relaxation_time_s [s]: τ_N changes along a sweep over
    temperature, volume or damping, so model times at different points are not comparable."""
    return ("relaxation_time",) + (("relaxation_time_s",) if case.magnet is not None else ())


def _run_spectrum(case: Case) -> dict:
    s = _problem(case).spectrum(k=2)
    tau = float(s.relaxation_time)
    err = float(s.errors[0]) * tau if len(s.errors) else math.nan
    out = {"relaxation_time": tau, "relaxation_time_se": err}
    unit = _time_unit_s(case)
    if unit is not None:
        out["relaxation_time_s"], out["relaxation_time_s_se"] = tau * unit, err * unit
    out.update(status="ok" if s.converged else "not-converged", message=f"lmax {s.lmax}: {s.message}")
    return out


def _sample_quantities(case: Case) -> tuple[str, ...]:
    from fokker_planck.sampling.observables import StateObservables

    return tuple(StateObservables(case.system).names)


def _run_sample(case: Case) -> dict:
    import numpy as np

    from fokker_planck.sampling.observables import StateObservables
    from fokker_planck.sampling.sde import TimeAverage, sample

    mc = case["monte-carlo"]
    feats = StateObservables(case.system)
    r = sample(case.system, particles=mc["particles"], dt=mc["dt"], t_end=case.mc_t_end, seed=mc["seed"], scheme=mc["scheme"], initial=_initial(case),
               record_every=case["validation"]["record_every"], block=mc["block"], keep_final=False,
               accumulators=[partial(TimeAverage, feats, t_start=case.burn_in, name="observables")]).whole()
    acc = r.accumulators[0]
    se = np.sqrt(np.maximum(np.diag(acc.cov), 0.0))
    out: dict[str, Any] = {}
    for i, name in enumerate(feats.names):
        out[name], out[f"{name}_se"] = float(acc.mean[i]), float(se[i])
    out["status"], out["message"] = "ok", r.message
    return out


@dataclass(frozen=True)
class SweepRun:
    """What a sweep computes at each point: ``function(case) -> dict`` with, for each name of
    ``quantities(case)``, the value ``q`` and its standard error ``q_se`` (NaN when not a Monte
    Carlo estimate), plus ``status`` (ok / not-converged) and ``message``.  ``check(case)``
    refuses a point before anything runs; ``main`` is the quantity the figure shows, with
    ``contours`` (levels drawn on a heat map).  Everything must pickle (module-level functions)."""

    name: str
    function: Callable[[Case], dict]
    quantities: Callable[[Case], tuple[str, ...]]
    main: str
    summary: str
    check: Callable[[Case], None] | None = None
    contours: tuple[float, ...] = ()
    settings: Mapping[str, Any] = field(default_factory=dict)


def _const(names: tuple[str, ...], case: Case) -> tuple[str, ...]:
    return names


RUNS: dict[str, SweepRun] = {
    r.name: r
    for r in (
        SweepRun("lyapunov", _run_lyapunov, _lyapunov_quantities, "lambda_1", "Lyapunov exponents of the scheme ([monte-carlo] particles, dt, t_end, burn_in, scheme)",
                 check=_check_lyapunov, contours=(0.0, -1.0)),
        SweepRun("steady", _run_steady, partial(_const, ("mean_energy",)), "mean_energy", "mean energy of the spectral steady state ([solver] lmax, tol)",
                 check=_check_spectral),
        SweepRun("spectrum", _run_spectrum, _spectrum_quantities, "relaxation_time", "relaxation time 1/|Re λ₁| of the generator ([solver] lmax, tol; "
                 "magnets also in seconds)",
                 check=_check_spectral),
        SweepRun("sample", _run_sample, _sample_quantities, "energy", "time averages of the standard observables ([monte-carlo] ...)", check=_check_sampler),
    )
}


def get_run(run: str | SweepRun) -> SweepRun:
    """The :class:`SweepRun` named ``run`` in :data:`RUNS` (an InvalidParameterError lists the valid names)."""
    if isinstance(run, SweepRun):
        return run
    try:
        return RUNS[run]
    except (KeyError, TypeError):
        raise InvalidParameterError(f"--run {run!r}: expected one of {', '.join(RUNS)}") from None


# -- the grid ---------------------------------------------------------------------------------
_SPEC_HELP = "expected SECTION.KEY=VALUES with VALUES start:stop:num (numpy.linspace, both ends included), a comma list a,b,c, or one value"


@dataclass(frozen=True)
class SweepKey:
    """One swept key: ``section``, ``key``, its ``values`` and the ``text`` it was given as."""

    section: str
    key: str
    values: tuple
    text: str

    @property
    def name(self) -> str:
        return f"{self.section}.{self.key}"


def _scalar(text: str, expected, where: str):
    t = text.strip()
    if expected in (NUMBER, POSITIVE, NON_NEGATIVE):
        try:
            v = float(t)
        except ValueError:
            raise CaseError(f"{where}: {t!r} is not a number; {_SPEC_HELP}") from None
        if not math.isfinite(v):
            raise CaseError(f"{where}: {t!r} is not a finite number")
        return v
    if expected == POSITIVE_INT or (expected == LMAX_VALUE and t != "auto"):
        try:
            v = float(t)
        except ValueError:
            raise CaseError(f"{where}: {t!r} is not an integer; {_SPEC_HELP}") from None
        if not (math.isfinite(v) and v.is_integer()):
            raise CaseError(f"{where}: {t!r} is not an integer")
        return int(v)
    if expected == BOOLEAN:
        if t.lower() not in ("true", "false"):
            raise CaseError(f"{where}: {t!r}: expected true or false")
        return t.lower() == "true"
    return t  # a name (a choice, "auto"): checked by the case


def parse_set(text: str) -> SweepKey:
    """A ``--set SECTION.KEY=VALUES`` option (module docstring); CaseError naming it when it is bad."""
    if not isinstance(text, str):
        raise InvalidTypeError(f"--set {text!r}: expected a string SECTION.KEY=VALUES")
    where = f"--set {text}"
    name, eq, spec = text.partition("=")
    sec, dot, key = name.strip().partition(".")
    if not eq or not dot or not spec.strip():
        raise CaseError(f"{where}: {_SPEC_HELP}")
    if sec not in SCHEMA or sec == "validation":
        raise CaseError(f"{where}: unknown section [{sec}]; expected one of {', '.join(s for s in SCHEMA if s != 'validation')}")
    if key not in SCHEMA[sec]:
        raise CaseError(f"{where}: unknown key [{sec}] {key!r}; valid keys: {', '.join(SCHEMA[sec])}")
    expected = SCHEMA[sec][key][0]
    if not (isinstance(expected, tuple) or expected in (NUMBER, POSITIVE, NON_NEGATIVE, POSITIVE_INT, LMAX_VALUE, BOOLEAN)):
        raise CaseError(f"{where}: [{sec}] {key} takes a {expected}; a sweep sets keys of one number, integer, name or boolean")
    spec = spec.strip()
    parts = spec.split(":")
    if len(parts) == 3:
        if isinstance(expected, tuple) or expected == BOOLEAN:
            raise CaseError(f"{where}: [{sec}] {key} takes names; give them as a comma list")
        lo, hi = (_scalar(p, NUMBER, where) for p in parts[:2])
        try:
            num = int(parts[2])
        except ValueError:
            num = 0
        if num < 1:
            raise CaseError(f"{where}: num = {parts[2].strip()!r} in start:stop:num must be a positive integer")
        import numpy as np

        values = [float(v) for v in np.linspace(lo, hi, num)]
        if expected in (POSITIVE_INT, LMAX_VALUE):
            bad = [v for v in values if abs(v - round(v)) > 1e-9 * max(1.0, abs(v))]
            if bad:
                raise CaseError(f"{where}: [{sec}] {key} takes integers, but {spec} gives {bad[0]:g}; choose start, stop and num with integer steps")
            values = [int(round(v)) for v in values]
    elif len(parts) == 1:
        values = [_scalar(p, expected, where) for p in spec.split(",")]
    else:
        raise CaseError(f"{where}: {spec!r}: {_SPEC_HELP}")
    if len(set(values)) != len(values):
        dup = next(v for v in values if values.count(v) > 1)
        raise CaseError(f"{where}: the value {dup!r} is given twice; every point of a sweep must differ")
    return SweepKey(section=sec, key=key, values=tuple(values), text=text)


def point_seed(seed: int, index: int) -> int:
    """The seed of point ``index`` of a sweep of a case with seed ``seed`` (module docstring), in [1, 2⁶³)."""
    import numpy as np

    state = np.random.SeedSequence([SEED_ENTROPY, int(seed)], spawn_key=(int(index),)).generate_state(1, np.uint64)[0]
    return 1 + int(state) % (2**63 - 1)


def case_hash(case: Case, keys: Sequence[tuple[str, str]] = ()) -> str:
    """SHA-256 of the case's sections (after defaults and overrides) with ``keys`` blanked."""
    from fokker_planck.io.files import jsonable

    sections = copy.deepcopy(case.sections)
    for sec, key in keys:
        sections[sec][key] = "<swept>"
    text = json.dumps(jsonable(sections), sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class SweepPlan:
    """A checked sweep: the ``keys``, each point's ``cases`` (seed included) in point order,
    the ``run``, the ``columns`` of the table and the ``identity`` a resumed run must match."""

    base: Case
    keys: tuple[SweepKey, ...]
    run: SweepRun
    points: tuple[tuple, ...] = field(repr=False)
    cases: tuple[Case, ...] = field(repr=False)
    quantities: tuple[str, ...]
    columns: tuple[str, ...]
    identity: dict

    @property
    def size(self) -> int:
        return len(self.points)


def plan_sweep(case: Case, sets: Sequence[str | SweepKey], *, run: str | SweepRun = "lyapunov") -> SweepPlan:
    """Check a sweep and build every point's case (the grid, the seeds, the run's own checks)."""
    run = get_run(run)
    keys = tuple(s if isinstance(s, SweepKey) else parse_set(s) for s in sets)
    if not keys:
        raise CaseError("a sweep needs at least one --set SECTION.KEY=VALUES")
    names = [k.name for k in keys]
    dup = [n for n in names if names.count(n) > 1]
    if dup:
        raise CaseError(f"--set {dup[0]}: given twice; set each key once")
    if ("monte-carlo", "seed") in {(k.section, k.key) for k in keys}:
        raise CaseError("--set monte-carlo.seed: the points' seeds are drawn from the case seed and the point index; sweep another key")
    points = tuple(itertools.product(*(k.values for k in keys)))
    base_seed = case["monte-carlo"]["seed"]
    cases = []
    for i, vals in enumerate(points):
        over = {(k.section, k.key): v for k, v in zip(keys, vals)}
        labels = {(k.section, k.key): f"--set {k.name}={v}" for k, v in zip(keys, vals)}
        over[("monte-carlo", "seed")] = point_seed(base_seed, i)
        labels[("monte-carlo", "seed")] = f"point {i}'s seed {over[('monte-carlo', 'seed')]}"
        c = apply_overrides(case, over, options=labels)
        if c.ac_field is not None:  # no run here can honour an AC field: refused, not silently run static
            raise CaseError(f"{c.origin('system', 'ac_amplitude')}: a sweep works with the static field only and cannot honour the case's "
                            "AC field ([system] ac_*); loop over fokker_planck.magnets.MagnetProblem.periodic_state, or remove the ac_* keys")
        if run.check is not None:
            try:
                run.check(c)
            except CaseError:
                raise
            except FokkerPlanckError as exc:
                at = ", ".join(f"{k.name} = {v!r}" for k, v in zip(keys, vals))
                raise CaseError(f"sweep point {i} ({at}): {exc}") from None
        cases.append(c)
    quantities = tuple(run.quantities(cases[0]))
    results = tuple(itertools.chain.from_iterable((q, f"{q}_se") for q in quantities))
    columns = _HEAD + tuple(names) + results + _TAIL
    from fokker_planck.io.files import jsonable

    identity = jsonable({
        "format": SWEEP_FORMAT_VERSION, "case_hash": case_hash(case, [(k.section, k.key) for k in keys]), "run": run.name,
        "run_settings": dict(run.settings), "keys": names, "grid": {k.name: list(k.values) for k in keys}, "base_seed": base_seed,
        "columns": list(columns),
    })
    return SweepPlan(base=case, keys=keys, run=run, points=points, cases=tuple(cases), quantities=quantities, columns=columns, identity=identity)


# -- one point ----------------------------------------------------------------------------------
def _run_point(run: SweepRun, index: int, case: Case) -> dict:
    """Worker: one point's results (a failure of the computation is a result: status failed)."""
    t0 = time.perf_counter()
    try:
        out = dict(run.function(case))
        status = out.pop("status", "ok")
        message = out.pop("message", "")
    except (FokkerPlanckError, MemoryError) as exc:
        out, status, message = {}, "failed", f"{type(exc).__name__}: {exc}"
    return {"point": index, "values": out, "status": status, "message": message, "wall_time_s": time.perf_counter() - t0,
            "seed": case["monte-carlo"]["seed"]}


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("" if math.isnan(v) else repr(v))
    return str(v)


def _row(plan: SweepPlan, res: dict) -> list[str]:
    i = res["point"]
    vals = res["values"]
    row = [str(i)] + [_fmt(v) for v in plan.points[i]]
    for q in plan.quantities:
        row += [_fmt(vals.get(q)), _fmt(vals.get(f"{q}_se"))]
    msg = " ".join(str(res["message"]).split())  # one line
    return row + [str(res["seed"]), _fmt(float(res["wall_time_s"])), res["status"], msg]


def _line(row: Sequence[str]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(row)
    return buf.getvalue()


def read_table(path: str | Path) -> tuple[list[str], list[dict[str, str]]]:
    """(columns, rows as dicts of text) of a sweep table; an incomplete last line (a write cut
    short) and rows of the wrong width are dropped."""
    text = Path(path).read_text()
    lines = text.splitlines(keepends=True)
    if lines and not lines[-1].endswith("\n"):
        lines = lines[:-1]
    rows = list(csv.reader(lines))
    if not rows:
        return [], []
    header = rows[0]
    return header, [dict(zip(header, r)) for r in rows[1:] if len(r) == len(header)]


# -- progress -----------------------------------------------------------------------------------
class _Progress:
    """``sweep: 37/256 points (2 failed), elapsed 1 min 02 s, ETA 5 min 10 s`` on stderr (a terminal only)."""

    def __init__(self, total: int, already: int, enabled: bool | None) -> None:
        self.total, self.already = total, already
        self.enabled = sys.stderr.isatty() if enabled is None else bool(enabled)
        self.t0 = time.monotonic()
        self.done = 0
        self.failed = 0

    def __call__(self, res: dict | None = None) -> None:
        if res is not None:
            self.done += 1
            self.failed += res["status"] == "failed"
        if not self.enabled:
            return
        from fokker_planck.io.progress import duration as _duration

        elapsed = time.monotonic() - self.t0
        left = self.total - self.already - self.done
        eta = f", ETA {_duration(elapsed / self.done * left)}" if self.done and left else ""
        failed = f" ({self.failed} failed)" if self.failed else ""
        print(f"\rsweep: {self.already + self.done}/{self.total} points{failed}, elapsed {_duration(elapsed)}{eta}   ", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled:
            print(file=sys.stderr)


# -- the driver -------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepResult:
    """The outcome of :func:`run_sweep`: ``points`` in the grid, ``done`` in the table now,
    ``computed`` by this call, ``skipped`` (already in the table), ``failed`` and
    ``not_converged`` (in the table), ``interrupted``; the files; ``rows`` the table's rows in
    point order (text, as in the file)."""

    table: Path
    sidecar: Path
    figure: Path | None
    points: int
    done: int
    computed: int
    skipped: int
    failed: int
    not_converged: int
    interrupted: bool
    wall_time_s: float
    columns: tuple[str, ...]
    rows: tuple = field(repr=False)
    message: str


def _sidecar_matches(d: Path, identity: dict) -> tuple[bool, list[str]]:
    try:
        old = json.loads((d / SIDECAR).read_text())
    except (OSError, ValueError):
        return False, ["no readable sweep.json"]
    old_id = old.get("identity", {}) if isinstance(old, dict) else {}
    diff = [k for k in identity if old_id.get(k) != identity[k]]
    return not diff, diff


def run_sweep(
    plan: SweepPlan,
    out: str | Path,
    *,
    executor: str | Executor = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    local_cluster: bool = False,
    force: bool = False,
    retry_failed: bool = False,
    progress: bool | None = None,
    command: Sequence[str] = (),
    inputs: Sequence[str | Path] = (),
    figure: bool = True,
) -> SweepResult:
    """Run the points of ``plan`` not yet in the table in directory ``out`` (module docstring).

    ``executor``: a name of :data:`fokker_planck.executors.EXECUTORS` (made here with
    ``workers``, ``scheduler``, ``local_cluster``, and stopped at the end) or an Executor the
    caller owns.  ``out`` is created through :class:`fokker_planck.io.files.OutputDirectory`
    (never replacing what this tool did not write); an existing sweep there with the same
    identity is resumed, one of other settings is refused unless ``force`` (replaced).
    Ctrl-C stops the run, keeps the finished points and returns ``interrupted=True``."""
    from fokker_planck.executors import get_executor, stop_executor
    from fokker_planck.io.files import OutputDirectory, atomic_write_bytes, foreign_files, mark_complete, record_files, write_json
    from fokker_planck.io.provenance import provenance

    t0 = time.perf_counter()
    target = Path(out)
    table, sidecar = target / TABLE, target / SIDECAR
    resume = False
    if target.is_dir() and (target / SIDECAR).exists() and not force:
        ok, diff = _sidecar_matches(target, plan.identity)
        if not ok:
            raise InvalidParameterError(f"--out {str(target)!r} holds a sweep of other settings (they differ in: {', '.join(diff)}); "
                                        "pass --force to replace it, or choose another directory")
        bad = foreign_files(target, [table, sidecar])
        if bad or not table.is_file():
            raise InvalidParameterError(f"--out {str(target)!r}: {str(bad[0]) if bad else TABLE!r} was not written by fokker-planck sweep; it is not touched")
        resume = True
    if not resume:
        od = OutputDirectory(target, force=force, command=command, inputs=inputs, label="--out")
        with od as d:
            write_json(d / SIDECAR, {"identity": plan.identity, "case_file": plan.base.source, "case": plan.base.name, "run_summary": plan.run.summary,
                                     "seed_rule": f"point i: 1 + SeedSequence([{SEED_ENTROPY}, {plan.identity['base_seed']}], spawn_key=(i,)).generate_state(1, uint64)[0] mod (2^63 - 1)",
                                     "command": list(command), "provenance": provenance()})
            atomic_write_bytes(d / TABLE, _line(plan.columns).encode())
    header, rows = read_table(table)
    if tuple(header) != plan.columns:
        raise InvalidParameterError(f"{table}: its header is not the columns of this sweep; pass --force to replace it")
    done: dict[int, list[str]] = {}
    for r in rows:
        try:
            i = int(r["point"])
        except ValueError:
            continue
        if 0 <= i < plan.size and (not retry_failed or r["status"] != "failed"):
            done[i] = [r[c] for c in plan.columns]
    # the file holds exactly the kept rows (a cut line or dropped failures removed) before appending
    atomic_write_bytes(table, (_line(plan.columns) + "".join(_line(done[i]) for i in sorted(done))).encode())
    todo = [i for i in range(plan.size) if i not in done]
    skipped = len(done)
    mark_complete(target, not todo)  # filled in place: complete only once every point is in the table

    own = isinstance(executor, str)
    if own:
        ex = get_executor(executor, workers=workers, scheduler=scheduler, local_cluster=local_cluster) if todo else None
    elif isinstance(executor, Executor):
        ex = executor
    else:
        raise InvalidTypeError(f"executor must be a name ({', '.join(['local', 'serial', 'dask'])}) or a concurrent.futures.Executor, got {type(executor).__name__}")
    prog = _Progress(plan.size, skipped, progress)
    computed, interrupted = 0, False
    fh = table.open("a", newline="")
    pending: dict = {}

    def absorb(fut) -> None:
        nonlocal computed
        res = fut.result()
        row = _row(plan, res)
        fh.write(_line(row))
        fh.flush()
        os.fsync(fh.fileno())
        done[res["point"]] = row
        computed += 1
        prog(res)

    try:
        prog()
        window = max(2, 2 * getattr(ex, "workers", 1)) if ex is not None else 0
        queue = iter(todo)
        try:
            exhausted = False
            while True:
                while not exhausted and len(pending) < window:
                    i = next(queue, None)
                    if i is None:
                        exhausted = True
                        break
                    pending[ex.submit(_run_point, plan.run, i, plan.cases[i])] = i
                if not pending:
                    break
                finished, _ = wait(list(pending), return_when=FIRST_COMPLETED)
                for fut in sorted(finished, key=pending.get):
                    del pending[fut]
                    absorb(fut)
        except KeyboardInterrupt:
            interrupted = True
            for fut in list(pending):  # keep whatever finished meanwhile
                if fut.done() and not fut.cancelled() and fut.exception() is None:
                    del pending[fut]
                    absorb(fut)
        except BaseException:
            for fut in list(pending):
                if fut.done() and not fut.cancelled() and fut.exception() is None:
                    del pending[fut]
                    absorb(fut)
            raise
    finally:
        fh.close()
        prog.close()
        if ex is not None:
            if own:
                if pending or interrupted:
                    stop_executor(ex)
                else:
                    ex.shutdown(wait=True)
            else:
                for fut in pending:
                    fut.cancel()

    complete = len(done) == plan.size
    mark_complete(target, complete)
    fig_path = None
    if complete:
        atomic_write_bytes(table, (_line(plan.columns) + "".join(_line(done[i]) for i in sorted(done))).encode())
    _, rows = read_table(table)
    rows = sorted(rows, key=lambda r: int(r["point"]))
    if complete and figure:
        fig_path = target / FIGURE
        if foreign_files(target, [fig_path]):
            raise InvalidParameterError(f"{str(fig_path)!r} exists and fokker-planck did not write it; it is not overwritten")
        fig_path = plot_sweep(plan, rows, fig_path)
        if fig_path is not None:
            record_files(target, [fig_path])
    failed = sum(r["status"] == "failed" for r in rows)
    nconv = sum(r["status"] == "not-converged" for r in rows)
    msg = (f"{len(rows)}/{plan.size} points of {plan.run.name} over {' x '.join(f'{k.name} ({len(k.values)})' for k in plan.keys)}: "
           f"{computed} computed now, {skipped} already in the table" + (f", {failed} failed" if failed else "") + (f", {nconv} not converged" if nconv else "")
           + ("; INTERRUPTED: rerun the same command to finish" if interrupted else ""))
    return SweepResult(table=table, sidecar=sidecar, figure=fig_path, points=plan.size, done=len(rows), computed=computed, skipped=skipped, failed=failed,
                       not_converged=nconv, interrupted=interrupted, wall_time_s=time.perf_counter() - t0, columns=plan.columns, rows=tuple(rows), message=msg)


# -- the figure ---------------------------------------------------------------------------------
def _num(text: str) -> float:
    try:
        return float(text) if text != "" else math.nan
    except ValueError:
        return math.nan


def _edges(v):
    import numpy as np

    v = np.asarray(v, dtype=float)
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def plot_sweep(plan: SweepPlan, rows: Sequence[Mapping[str, str]], path: str | Path, *, quantity: str | None = None) -> Path | None:
    """The sweep's figure (module docstring) of ``quantity`` (default the run's main result);
    None when the grid has more than two keys or a key is not numeric."""
    import numpy as np

    from fokker_planck.io.plotting import plt, save

    q = quantity or (plan.run.main + "_s" if plan.run.main + "_s" in plan.quantities else plan.run.main)  # SI when there is one
    if q not in plan.quantities:
        raise InvalidParameterError(f"quantity {q!r}: expected one of {', '.join(plan.quantities)}")
    pos = [j for j, k in enumerate(plan.keys) if len(k.values) > 1] or [0]  # keys of one value are fixed, not axes
    keys = [plan.keys[j] for j in pos]
    if len(keys) > 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for k in keys for v in k.values):
        return None
    by_point = {int(r["point"]): r for r in rows}
    label = {"lambda_1": "top exponent λ₁", "mean_energy": "E∞h", "relaxation_time": "relaxation time (model time)",
             "relaxation_time_s": "relaxation time [s]"}.get(q, q)
    if len(keys) == 1:
        x = np.array([pt[pos[0]] for pt in plan.points], dtype=float)
        fig, ax = plt.subplots(figsize=(6, 4))
        shown = [q] + ([p for p in plan.quantities if p != q] if plan.run.name == "lyapunov" else [])
        for p in shown:
            y = np.array([_num(by_point[i][p]) if i in by_point else math.nan for i in range(plan.size)])
            e = np.array([_num(by_point[i][f"{p}_se"]) if i in by_point else math.nan for i in range(plan.size)])
            ax.errorbar(x, y, yerr=np.where(np.isfinite(e), e, 0.0), marker="o", ms=3, capsize=2, label=p)
        if plan.run.name == "lyapunov":
            ax.axhline(0.0, color="k", lw=0.6)
            ax.legend(fontsize=8)
        ax.set_xlabel(keys[0].name)
        ax.set_ylabel(label)
        ax.set_title(f"{plan.base.name}: {plan.run.name} (± 1 standard error)", fontsize=10)
        return save(fig, Path(path))
    x, y = (np.array(k.values, dtype=float) for k in keys)
    Z = np.full((len(y), len(x)), np.nan)
    E = np.full((len(y), len(x)), np.nan)
    for i, pt in enumerate(plan.points):
        a, b = pt[pos[0]], pt[pos[1]]
        if i in by_point:
            ia, ib = keys[0].values.index(a), keys[1].values.index(b)
            Z[ib, ia] = _num(by_point[i][q])
            E[ib, ia] = _num(by_point[i][f"{q}_se"])
    has_se = np.isfinite(E).any()
    fig, axes = plt.subplots(1, 2 if has_se else 1, figsize=(12 if has_se else 6, 4.5), squeeze=False, layout="constrained")
    ax = axes[0, 0]
    from matplotlib.colors import TwoSlopeNorm

    finite = Z[np.isfinite(Z)]
    norm = None
    if plan.run.name == "lyapunov" and finite.size and finite.min() < 0 < finite.max():
        norm = TwoSlopeNorm(vcenter=0.0, vmin=float(finite.min()), vmax=float(finite.max()))
    im = ax.pcolormesh(_edges(x), _edges(y), np.ma.masked_invalid(Z), cmap="RdBu_r" if norm is not None else "viridis", norm=norm, shading="flat")
    fig.colorbar(im, ax=ax, label=label)
    if len(x) > 1 and len(y) > 1 and finite.size:
        for level, style in zip(plan.run.contours, ("-", "--", ":")):
            if finite.min() < level < finite.max():
                cs = ax.contour(x, y, np.ma.masked_invalid(Z), levels=[level], colors="k", linestyles=style, linewidths=1.2)
                ax.clabel(cs, fmt={level: f"{q} = {level:g}"}, fontsize=7)
    ax.set_xlabel(keys[0].name)
    ax.set_ylabel(keys[1].name)
    ax.set_title(f"{plan.base.name}: {label}", fontsize=10)
    if has_se:
        ax2 = axes[0, 1]
        im2 = ax2.pcolormesh(_edges(x), _edges(y), np.ma.masked_invalid(E), cmap="magma", shading="flat")
        fig.colorbar(im2, ax=ax2, label=f"standard error of {q}")
        ax2.set_xlabel(keys[0].name)
        ax2.set_ylabel(keys[1].name)
        ax2.set_title("standard error (CLT over particles)" if plan.run.name in ("lyapunov", "sample") else "estimated error", fontsize=10)
    failed = [i for i in range(plan.size) if i in by_point and by_point[i]["status"] == "failed"]
    if failed:
        fig.text(0.01, 0.01, f"{len(failed)} failed point(s) left blank (see sweep.csv)", fontsize=8)
    return save(fig, Path(path))
