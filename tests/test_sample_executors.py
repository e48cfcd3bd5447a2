"""``fokker-planck sample --executor local|serial|dask``: the same files to the bit whatever runs
the streams (this process, serial, two local processes, a Dask cluster), the flags checked
before anything is written, and a Ctrl-C that stops the executor and keeps the finished streams.

The case has three streams in batches of one (``block = 1``), so that two workers really
share them and the parent merges the accumulators of streams computed elsewhere."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fokker_planck.cli.main import main
from fokker_planck.sampling.sde import STREAM_SIZE

from .test_sweep import dask_cluster, needs_dask  # noqa: F401 - the module's LocalCluster of two workers (a fixture)

PARTICLES = 2 * STREAM_SIZE + 10  # three streams, the last one short

CASE = f"""
[system]
kind = "rigid-body"
inertia = [1.0, 2.0, 3.0]
[noise]
sigma = 0.5
[dissipation]
theta = 0.5
[time]
snapshots = [0.5]
[monte-carlo]
particles = {PARTICLES}
dt = 0.1
t_end = 1.0
burn_in = 0.5
seed = 7
scheme = "strang"
block = 1
"""


@pytest.fixture(scope="module")
def case_file(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("case") / "case.toml"
    p.write_text(CASE)
    return p


def _run(case_file: Path, out: Path, *flags: str) -> dict:
    assert main(["sample", str(case_file), "--out", str(out), "--json", *flags]) == 0
    return json.loads((out / "summary.json").read_text())


def _files(out: Path):
    with np.load(out / "samples.npz") as z:
        arrays = {k: z[k] for k in ("points", "snapshots", "snapshot_times")}
    summary = json.loads((out / "summary.json").read_text())
    return arrays, summary["particles"], summary["time_averages"]


def _same(a: Path, b: Path) -> None:
    (xa, na, ta), (xb, nb, tb) = _files(a), _files(b)
    assert na == nb == PARTICLES
    for k in xa:
        assert np.array_equal(xa[k], xb[k]), k
    assert ta == tb  # means, standard errors, ESS: JSON keeps every bit of a float


@pytest.fixture(scope="module")
def reference(case_file, tmp_path_factory) -> Path:
    """The run in this process (no --executor, [monte-carlo] workers = 1)."""
    out = tmp_path_factory.mktemp("ref") / "in-process"
    s = _run(case_file, out)
    assert s["executor"]["name"] == "in-process" and s["time_averages"]["particles"] == PARTICLES
    return out


def test_serial_and_two_local_processes_give_the_same_bits(case_file, reference, tmp_path):
    s = _run(case_file, tmp_path / "serial", "--executor", "serial")
    assert s["executor"] == {"name": "serial", "workers": 1}
    _same(reference, tmp_path / "serial")
    s = _run(case_file, tmp_path / "local2", "--executor", "local", "--workers", "2")
    assert s["executor"] == {"name": "local", "workers": 2}
    _same(reference, tmp_path / "local2")


@needs_dask
def test_a_dask_scheduler_gives_the_same_bits(case_file, reference, dask_cluster, tmp_path):  # noqa: F811 - the fixture
    s = _run(case_file, tmp_path / "dask", "--executor", "dask", "--scheduler", dask_cluster.address)
    assert s["executor"] == {"name": "dask", "workers": 2, "scheduler": dask_cluster.address}
    _same(reference, tmp_path / "dask")


@pytest.mark.parametrize("flags, words", [
    (["--scheduler", "tcp://h:1"], "--scheduler: applies only to --executor dask"),
    (["--local-cluster"], "--local-cluster: applies only to --executor dask"),
    (["--executor", "local", "--scheduler", "tcp://h:1"], "--scheduler: applies only to --executor dask, not local"),
    (["--executor", "dask"], "--executor dask: give either --scheduler ADDRESS or --local-cluster"),
    (["--executor", "dask", "--scheduler", "tcp://h:1", "--local-cluster"], "give either --scheduler ADDRESS or --local-cluster"),
    (["--executor", "dask", "--scheduler", "tcp://h:1", "--workers", "2"], "--workers 2: a running scheduler has the workers it has"),
    (["--executor", "serial", "--workers", "2"], "--workers 2: --executor serial runs one stream at a time"),
    (["--workers", "0"], "--workers 0: expected a positive integer"),
    (["--executor", "threads"], "invalid choice: 'threads'"),
])
def test_bad_executor_flags_are_refused_before_anything_is_written(case_file, tmp_path, capsys, flags, words):
    out = tmp_path / "never"
    assert main(["sample", str(case_file), "--out", str(out), *flags]) == 2
    assert words in capsys.readouterr().err
    assert not out.exists()


def _interrupted_run(case_file, out, monkeypatch):
    """``sample --executor local --workers 2`` with a Ctrl-C as soon as the first batch is absorbed
    (raised by the progress callback, which the parent calls after each batch); returns the
    status and the executors that were stopped (their stop(), not a wait for the other batches)."""
    from fokker_planck.cli.shared import _Progress
    import fokker_planck.executors as executors

    stopped = []
    real_stop = executors.stop_executor

    def record_stop(ex):
        stopped.append(type(ex).__name__)
        real_stop(ex)

    def interrupt(self, done, total):
        if done > 0:
            raise KeyboardInterrupt

    monkeypatch.setattr(executors, "stop_executor", record_stop)
    monkeypatch.setattr(_Progress, "__call__", interrupt)
    return main(["sample", str(case_file), "--out", str(out), "--executor", "local", "--workers", "2"]), stopped


def test_ctrl_c_stops_the_local_processes_and_keeps_the_finished_streams(case_file, tmp_path, monkeypatch):
    status, stopped = _interrupted_run(case_file, tmp_path / "cut", monkeypatch)
    assert status == 130 and stopped == ["LocalExecutor"]
    with np.load(tmp_path / "cut" / "samples.npz") as z:
        kept, dim = z["points"].shape
    # whole streams only (the first, and the second when it had finished by then), never the unfinished last one
    assert dim == 3 and kept in (STREAM_SIZE, 2 * STREAM_SIZE)
    assert "interrupted" in json.loads((tmp_path / "cut" / "summary.json").read_text())["message"]


def test_an_interrupted_run_averages_each_finished_particle_once(case_file, tmp_path, monkeypatch):
    status, _ = _interrupted_run(case_file, tmp_path / "cut", monkeypatch)
    assert status == 130
    s = json.loads((tmp_path / "cut" / "summary.json").read_text())
    # each kept particle averaged once (a double merge of the first batch counted it twice)
    assert s["time_averages"]["particles"] == s["particles"] and s["particles"] in (STREAM_SIZE, 2 * STREAM_SIZE)
    with np.load(tmp_path / "cut" / "samples.npz") as z:
        assert z["points"].shape[0] == s["particles"]
