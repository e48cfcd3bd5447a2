"""Sweeps and executors (fokker_planck.io.sweep, fokker_planck.executors): the grid and its errors,
the same numbers to the bit on every executor (serial, local processes, a real Dask LocalCluster),
resumption after an interrupt equal to a one-shot run, and everything shipped to workers pickles
(validation with workers = 2 gives the numbers of workers = 1)."""

from __future__ import annotations

import pickle
from functools import partial
from pathlib import Path

import numpy as np
import pytest

import fokker_planck as fp
from fokker_planck.sampling.sde import STREAM_SIZE
from fokker_planck.io.cases import apply_overrides, load_case, parse_case
from fokker_planck.errors import CaseError, InvalidParameterError
from fokker_planck.executors import LocalExecutor, SerialExecutor, get_executor
from fokker_planck.io.sweep import RUNS, SweepRun, parse_set, plan_sweep, point_seed, read_table, run_sweep

CASES = Path(__file__).resolve().parent.parent / "validation" / "cases"

try:
    import dask.distributed  # noqa: F401

    HAVE_DASK = True
except ImportError:  # the optional extra: pip install "fokker_planck[dask]"
    HAVE_DASK = False
needs_dask = pytest.mark.skipif(not HAVE_DASK, reason='dask.distributed is not installed (optional extra: pip install "fokker_planck[dask]")')


def _case(**mc):
    raw = {"system": {"kind": "rigid-body", "inertia": [1.0, 2.0, 3.0]}, "noise": {"sigma": 0.5}, "dissipation": {"theta": 0.5},
           "monte-carlo": {"particles": 64, "dt": 0.01, "t_end": 1.0, "burn_in": 0.5, "seed": 3, "scheme": "strang"} | mc,
           "solver": {"lmax": 8}}
    return parse_case(raw, source="test-case", name="test")


GRID = ["dissipation.theta=0:1:2", "noise.sigma=0.3,0.6"]


def _numbers(result):
    """The rows without their wall times (the only column that may differ between runs)."""
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in result.rows]


# -- the grid ----------------------------------------------------------------------------------
def test_grid_forms():
    k = parse_set("dissipation.theta=0:1.5:16")
    assert (k.section, k.key, k.name) == ("dissipation", "theta", "dissipation.theta")
    assert k.values == tuple(np.linspace(0, 1.5, 16)) and k.values[-1] == 1.5  # both ends included
    assert parse_set("noise.sigma=0.1, 0.2,0.5").values == (0.1, 0.2, 0.5)
    assert parse_set("noise.sigma=0.25").values == (0.25,)
    assert parse_set("monte-carlo.particles=1000:4000:4").values == (1000, 2000, 3000, 4000)
    assert all(isinstance(v, int) for v in parse_set("monte-carlo.particles=1000:4000:4").values)
    assert parse_set("monte-carlo.scheme=strang,lie-trotter").values == ("strang", "lie-trotter")
    plan = plan_sweep(_case(), ["dissipation.theta=0:1:3", "noise.sigma=0.2,0.4"])
    assert plan.size == 6 and plan.points[:3] == ((0.0, 0.2), (0.0, 0.4), (0.5, 0.2))  # first key slowest
    assert [c["dissipation"]["theta"] for c in plan.cases] == [0.0, 0.0, 0.5, 0.5, 1.0, 1.0]
    assert plan.columns[:3] == ("point", "dissipation.theta", "noise.sigma")
    assert plan.columns[3:9] == ("lambda_1", "lambda_1_se", "lambda_2", "lambda_2_se", "lambda_sum", "lambda_sum_se")


@pytest.mark.parametrize("text, words", [
    ("dissipation.theta", ["--set dissipation.theta", "start:stop:num"]),
    ("theta=0:1:3", ["--set theta=0:1:3", "SECTION.KEY"]),
    ("dissipation.theta=0:x:3", ["'x'", "not a number"]),
    ("dissipation.theta=0:1:0", ["num = '0'", "positive integer"]),
    ("dissipation.theta=0:1:2:4", ["'0:1:2:4'"]),
    ("dissipation.theta=nan", ["'nan'", "finite"]),
    ("nosuch.theta=1", ["unknown section [nosuch]"]),
    ("dissipation.nosuch=1", ["unknown key [dissipation] 'nosuch'"]),
    ("system.inertia=1,2", ["[system] inertia", "3-vector"]),
    ("monte-carlo.particles=1:2:3", ["integers", "1.5"]),
    ("monte-carlo.particles=10,abc", ["'abc'", "not an integer"]),
    ("noise.sigma=0.1,0.1", ["0.1", "twice"]),
])
def test_bad_set_is_refused_naming_it(text, words):
    with pytest.raises(CaseError) as err:
        parse_set(text)
    for w in words:
        assert w in str(err.value)


def test_bad_values_are_refused_before_anything_runs():
    with pytest.raises(CaseError, match=r"--set dissipation.theta=-1.0: expected a number >= 0"):
        plan_sweep(_case(), ["dissipation.theta=-1,0"])
    with pytest.raises(CaseError, match=r"--set noise.sigma=0.0: expected a number > 0"):
        plan_sweep(_case(), ["noise.sigma=0,1"])
    with pytest.raises(CaseError, match="scheme.*one of"):
        plan_sweep(_case(), ["monte-carlo.scheme=strang,euler"])
    with pytest.raises(CaseError, match="given twice"):
        plan_sweep(_case(), ["noise.sigma=0.1", "noise.sigma=0.2"])
    with pytest.raises(CaseError, match="seed"):
        plan_sweep(_case(), ["monte-carlo.seed=1,2"])
    with pytest.raises(CaseError, match=r"sweep point 1 \(dissipation.theta = 1000.0\).*dt = 0.01 is too large"):
        plan_sweep(_case(), ["dissipation.theta=0.5,1000"])
    with pytest.raises(CaseError, match="burn-in must end before"):
        plan_sweep(_case(burn_in=2.0), GRID)
    with pytest.raises(InvalidParameterError, match="--run 'nothing'.*lyapunov"):
        plan_sweep(_case(), GRID, run="nothing")
    with pytest.raises(CaseError, match="at least one --set"):
        plan_sweep(_case(), [])


def test_point_seeds_come_from_the_case_seed_and_the_index():
    plan = plan_sweep(_case(), GRID)
    seeds = [c["monte-carlo"]["seed"] for c in plan.cases]
    assert seeds == [point_seed(3, i) for i in range(4)] and len(set(seeds)) == 4
    assert all(1 <= s < 2**63 for s in seeds)
    # the documented rule, pinned: 1 + SeedSequence([SEED_ENTROPY, seed], spawn_key=(i,)).generate_state(1, uint64)[0] mod (2^63 - 1)
    assert point_seed(1, 0) == 3348298735890759584
    assert point_seed(1, 0) != point_seed(2, 0)


# -- executors -----------------------------------------------------------------------------------
def test_executor_names_and_errors():
    with pytest.raises(InvalidParameterError, match="executor 'nope': expected one of local, serial, dask"):
        get_executor("nope")
    with pytest.raises(InvalidParameterError, match="applies only to executor 'dask'"):
        get_executor("local", scheduler="tcp://x:1")
    with pytest.raises(InvalidParameterError, match="needs a scheduler address"):
        get_executor("dask")
    with pytest.raises(InvalidParameterError, match="workers = 0"):
        get_executor("local", workers=0)
    assert isinstance(get_executor("serial"), SerialExecutor)


def test_missing_dask_names_the_extra(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_dask(name, *a, **k):
        if name.startswith("dask"):
            raise ImportError("No module named 'dask'")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_dask)
    with pytest.raises(InvalidParameterError, match=r'fokker_planck\[dask\]'):
        get_executor("dask", local_cluster=True)


def test_importing_the_package_imports_no_dask():
    import subprocess
    import sys

    code = "import fokker_planck, fokker_planck.executors, fokker_planck.io.sweep, fokker_planck.cli.main, sys; print(any(m.startswith(('dask', 'distributed')) for m in sys.modules))"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"


@pytest.fixture(scope="module")
def dask_cluster():
    if not HAVE_DASK:
        pytest.skip('dask.distributed is not installed (optional extra: pip install "fokker_planck[dask]")')
    ex = get_executor("dask", local_cluster=True, workers=2)
    assert ex.workers == 2
    yield ex
    ex.shutdown()


@pytest.fixture(scope="module")
def serial_sweep(tmp_path_factory):
    plan = plan_sweep(_case(), GRID)
    return plan, run_sweep(plan, tmp_path_factory.mktemp("sweeps") / "serial", executor="serial", progress=False)


def test_serial_sweep_table(serial_sweep):
    plan, r = serial_sweep
    assert (r.points, r.done, r.computed, r.skipped, r.failed, r.interrupted) == (4, 4, 4, 0, 0, False)
    header, rows = read_table(r.table)
    assert tuple(header) == plan.columns and [int(x["point"]) for x in rows] == [0, 1, 2, 3]
    lam = np.array([float(x["lambda_1"]) for x in rows])
    s = np.array([float(x["lambda_sum"]) for x in rows])
    assert np.all(np.isfinite(lam)) and all(x["status"] == "ok" for x in rows)
    assert abs(s[0]) < 1e-6 and abs(s[1]) < 1e-6  # θ = 0: the flow preserves area, the exponents sum to 0
    assert np.all(s[2:] < 0)  # θ = 1: dissipative
    # the point's numbers are those of lyapunov_exponents with the point's seed
    c = plan.cases[3]
    mc = c["monte-carlo"]
    ly = fp.lyapunov_exponents(c.system, particles=mc["particles"], dt=mc["dt"], t_end=c.mc_t_end, burn_in=c.burn_in, seed=mc["seed"], scheme="strang")
    assert float(rows[3]["lambda_1"]) == ly.top and float(rows[3]["lambda_2_se"]) == ly.standard_errors[1]
    assert r.figure is not None and r.figure.is_file()


def test_local_processes_give_the_same_bits(serial_sweep, tmp_path):
    plan, ref = serial_sweep
    r = run_sweep(plan, tmp_path / "local", executor="local", workers=2, progress=False)
    assert _numbers(r) == _numbers(ref)


@needs_dask
def test_dask_local_cluster_gives_the_same_bits(serial_sweep, dask_cluster, tmp_path):
    plan, ref = serial_sweep
    r = run_sweep(plan, tmp_path / "dask", executor=dask_cluster, progress=False)
    assert _numbers(r) == _numbers(ref)


def _sample_args():
    m = fp.Model(hamiltonian=fp.rigid_body([1.0, 2.0, 3.0]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(theta=0.5))
    acc = partial(fp.TimeAverage, fp.StateObservables(m), t_start=0.5, name="observables")
    return m, dict(particles=3 * STREAM_SIZE + 100, dt=0.1, t_end=1.0, seed=5, block=1, accumulators=[acc])


def _same_sample(a, b):
    assert np.array_equal(a.final, b.final)
    assert np.array_equal(a.accumulators[0].mean, b.accumulators[0].mean) and np.array_equal(a.accumulators[0].cov, b.accumulators[0].cov)


def test_sample_streams_on_an_executor_give_the_same_bits():
    m, kw = _sample_args()
    ref = fp.sample(m, **kw)
    _same_sample(ref, fp.sample(m, **kw | {"block": 3}))
    _same_sample(ref, fp.sample(m, **kw, executor=SerialExecutor()))
    _same_sample(ref, fp.sample(m, **kw | {"workers": 2}))  # accumulators merged stream by stream: the same sums
    with LocalExecutor(2) as ex:
        _same_sample(ref, fp.sample(m, **kw, executor=ex))
    with pytest.raises(fp.InvalidTypeError, match="executor must be a concurrent.futures.Executor"):
        fp.sample(m, **kw, executor="local")


@needs_dask
def test_sample_streams_on_dask_give_the_same_bits(dask_cluster):
    m, kw = _sample_args()
    _same_sample(fp.sample(m, **kw), fp.sample(m, **kw, executor=dask_cluster))


# -- resumption ----------------------------------------------------------------------------------
class _InterruptAt:
    """The lyapunov run, but Ctrl-C arrives while point ``seed`` is being computed (picked by its seed)."""

    def __init__(self, seed: int) -> None:
        self.seed = seed

    def __call__(self, case):
        if case["monte-carlo"]["seed"] == self.seed:
            raise KeyboardInterrupt
        return RUNS["lyapunov"].function(case)


def _complete(d: Path) -> bool:
    import json

    from fokker_planck.io.files import MARKER

    return json.loads((d / MARKER).read_text())["complete"]


def test_interrupted_sweep_resumes_to_the_one_shot_table(serial_sweep, tmp_path):
    plan, ref = serial_sweep
    k = 2
    flaky = SweepRun(**{f: getattr(RUNS["lyapunov"], f) for f in ("name", "quantities", "main", "summary", "check", "contours", "settings")},
                     function=_InterruptAt(point_seed(3, k)))
    out = tmp_path / "resumed"
    r1 = run_sweep(plan_sweep(_case(), GRID, run=flaky), out, executor="serial", progress=False)
    assert r1.interrupted and (r1.done, r1.computed) == (k, k) and r1.figure is None
    assert [int(x["point"]) for x in read_table(out / "sweep.csv")[1]] == [0, 1]
    assert _complete(out) is False
    with (out / "sweep.csv").open("a") as fh:  # a write cut short by a crash: dropped on resume
        fh.write("3,1.0,0.6,0.1")
    r2 = run_sweep(plan, out, executor="serial", progress=False)
    assert not r2.interrupted and (r2.skipped, r2.computed, r2.done) == (k, 4 - k, 4)
    assert _numbers(r2) == _numbers(ref)
    assert (out / "sweep.csv").read_text().count("\n") == 5 and r2.figure is not None and _complete(out) is True
    r3 = run_sweep(plan, out, executor="serial", progress=False)
    assert (r3.computed, r3.skipped) == (0, 4)


def test_a_sweep_of_other_settings_is_not_touched(serial_sweep, tmp_path):
    plan, _ = serial_sweep
    out = tmp_path / "s"
    run_sweep(plan, out, executor="serial", progress=False)
    before = (out / "sweep.csv").read_text()
    other = plan_sweep(_case(), ["dissipation.theta=0:1:2", "noise.sigma=0.3,0.7"])
    with pytest.raises(InvalidParameterError, match="other settings.*grid.*--force"):
        run_sweep(other, out, executor="serial", progress=False)
    with pytest.raises(InvalidParameterError, match="other settings.*case_hash"):
        run_sweep(plan_sweep(_case(particles=65), GRID), out, executor="serial", progress=False)
    assert (out / "sweep.csv").read_text() == before
    r = run_sweep(other, out, executor="serial", progress=False, force=True)
    assert r.computed == 4 and "0.7" in (out / "sweep.csv").read_text()
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    with pytest.raises(InvalidParameterError, match="not written by fokker-planck"):
        run_sweep(plan, mine, executor="serial", progress=False, force=True)
    assert (mine / "notes.txt").read_text() == "mine"


def test_failed_points_are_rows_and_can_be_retried(tmp_path):
    case = apply_overrides(_case(), {("solver", "lmax"): 24})  # resolved to the solver's 1e-10 (lmax 8 is not: not-converged)
    plan = plan_sweep(case, ["noise.sigma=0.5"], run="steady")
    bad = SweepRun(name="steady", function=_fail, quantities=RUNS["steady"].quantities, main="mean_energy", summary="")
    r = run_sweep(plan_sweep(case, ["noise.sigma=0.5"], run=bad), tmp_path / "f", executor="serial", progress=False)
    assert r.failed == 1 and r.rows[0]["status"] == "failed" and "SolverError: no" in r.rows[0]["message"]
    assert run_sweep(plan, tmp_path / "f", executor="serial", progress=False).computed == 0  # a failure is a result
    r = run_sweep(plan, tmp_path / "f", executor="serial", progress=False, retry_failed=True)
    assert r.computed == 1 and r.failed == 0 and r.rows[0]["status"] == "ok"
    e = float(r.rows[0]["mean_energy"])
    assert 1 / 6 < e < 1 / 2  # between the minimum and the maximum of h on the unit sphere


def _fail(case):
    raise fp.SolverError("no")


# -- the command line ------------------------------------------------------------------------------
def test_cli_sweep_steady_and_resume(tmp_path, capsys):
    from fokker_planck.cli.main import main

    out = tmp_path / "cli"
    argv = ["sweep", str(CASES / "paper-rigid-body.toml"), "--set", "noise.sigma=0.4,0.8", "--run", "steady", "--lmax", "28",
            "--executor", "serial", "--out", str(out)]
    assert main(argv) == 0
    assert "2/2 points of steady" in capsys.readouterr().out
    rows = read_table(out / "sweep.csv")[1]
    assert [r["status"] for r in rows] == ["ok", "ok"] and (out / "sweep.png").is_file() and (out / "sweep.json").is_file()
    # the Gibbs law exp(-βh), β = 2θ/σ²: more noise, a higher mean energy
    assert float(rows[0]["mean_energy"]) < float(rows[1]["mean_energy"])
    assert main(argv) == 0
    assert "0 computed now, 2 already in the table" in capsys.readouterr().out
    assert main(argv[:-2] + ["--out", str(tmp_path / "x"), "--set", "noise.sigma=0:1:x"]) == 2
    assert "--set noise.sigma=0:1:x" in capsys.readouterr().err
    assert main(argv[:-2] + ["--out", str(tmp_path / "y"), "--scheduler", "tcp://h:1"]) == 2
    assert "--scheduler: applies only to --executor dask" in capsys.readouterr().err


# -- pickling --------------------------------------------------------------------------------------
def test_everything_shipped_to_workers_pickles():
    plan = plan_sweep(_case(), GRID)
    for name, run in RUNS.items():
        assert pickle.loads(pickle.dumps(run)).name == name
    pickle.loads(pickle.dumps(plan.cases[0]))
    m, kw = _sample_args()
    acc = kw["accumulators"][0]()
    acc.observe(np.array([[0.0, 0.0, 1.0]]), 1.0)
    assert pickle.loads(pickle.dumps(acc)).name == "observables"
    pickle.loads(pickle.dumps(kw["accumulators"][0]))


def _quick(path: str, over: dict, **mc):
    case = load_case(CASES / path)
    return apply_overrides(case, over | {("monte-carlo", k): v for k, v in mc.items()})


#: two streams in batches of one, so that workers = 2 ships the accumulators to worker processes; small solves
_SMALL = {("monte-carlo", "particles"): 2 * 4096 + 10, ("monte-carlo", "block"): 1}


@pytest.mark.parametrize("path, over", [
    ("paper-rigid-body.toml", _SMALL | {("monte-carlo", "t_end"): 2.0, ("monte-carlo", "burn_in"): 1.0, ("monte-carlo", "dt"): 0.1, ("solver", "lmax"): 8}),
    ("heavy-top-uniform.toml", _SMALL | {("monte-carlo", "t_end"): 1.0, ("monte-carlo", "burn_in"): 0.25, ("monte-carlo", "dt"): 0.05,
                                         ("validation", "times"): [0.25, 0.5, 0.75, 1.0]}),
])
def test_validation_with_two_workers_pickles_and_gives_the_same_numbers(path, over):
    from fokker_planck.validation.strategies import strategy_for

    two = _quick(path, over, workers=2)
    b = strategy_for(two).run(two, None, "b")  # used to raise a PicklingError (lambdas as accumulator factories)
    assert b.info["particles"] == 2 * 4096 + 10 and b.checks
    if two.is_heavy_top:  # (the rigid body's reference laws take 5 s: its numbers against workers = 1 are test_sample_streams_...)
        one = _quick(path, over, workers=1)
        a = strategy_for(one).run(one, None, "a")
        assert [(c.name, c.statistic, c.p_value) for c in a.checks] == [(c.name, c.statistic, c.p_value) for c in b.checks]


def test_magnet_sweep_reports_relaxation_times_in_seconds(tmp_path):
    """Over temperature the magnet's time unit τ_N changes from point to point, so model times are not
    comparable: a magnet sweep carries relaxation_time_s = (model time) × (the point's τ_N in seconds), and
    that column, not the model time, is what agrees with the magnet API's SI relaxation time."""
    from fokker_planck import magnets as mg
    from fokker_planck.cli.main import main

    out = tmp_path / "msw"
    assert main(["sweep", str(CASES / "magnet-uniaxial.toml"), "--set", "system.temperature=250,350", "--run", "spectrum",
                 "--executor", "serial", "--out", str(out)]) == 0
    cols, rows = read_table(out / "sweep.csv")
    assert "relaxation_time_s" in cols
    plan_case = load_case(CASES / "magnet-uniaxial.toml")
    for r in rows:
        T = float(r["system.temperature"])
        m = plan_case.magnet
        magnet = mg.Magnet(anisotropy=m.anisotropy, volume=m.volume, saturation_magnetisation=m.saturation_magnetisation, temperature=T,
                           damping=m.damping, field=m.field, gyromagnetic_ratio=m.gyromagnetic_ratio)
        P = mg.MagnetProblem(magnet, lmax=32)
        ref = P.problem.spectrum(k=2).relaxation_time * P.mapping.time_unit
        assert float(r["relaxation_time_s"]) == pytest.approx(ref, rel=1e-9)
    # hotter: faster in seconds, though not in units of the (hotter, shorter) τ_N
    t_s = [float(r["relaxation_time_s"]) for r in rows]
    assert t_s[1] < t_s[0]


def test_plan_sweep_refuses_an_ac_magnet_case():
    """The API (not only the command line) refuses a sweep of a case with an AC field: every run here would
    silently use the static field."""
    case = load_case(CASES / "magnet-ac.toml")
    assert case.ac_field is not None
    for run in ("spectrum", "steady", "sample"):
        with pytest.raises(CaseError, match="ac_amplitude"):
            plan_sweep(case, ["system.temperature=290,300"], run=run)
