"""SIGTERM and SIGINT sent to the command line as a process, and what an interrupted run leaves.

The runs are subprocesses; a signal is sent once the run is seen working (a file it wrote, or
its progress bar on a pseudo-terminal), never after a fixed sleep.
"""

from __future__ import annotations

import json
import os
import pty
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fokker_planck.cli.main import main
from fokker_planck.io.files import MARKER, OutputDirectory

#: how long a run may take to show it has started (a slow, loaded machine; numba compiles first)
START_TIMEOUT = 120.0

BODY = '[system]\nkind = "rigid-body"\ninertia = [1.0, 2.0, 3.0]\n[noise]\nsigma = 0.5\n[dissipation]\ntheta = 0.5\n'


def _write(tmp_path: Path, text: str, name: str = "case.toml") -> str:
    p = tmp_path / name
    p.write_text(BODY + text)
    return str(p)


def _command(*args: str) -> list[str]:
    return [sys.executable, "-m", "fokker_planck", *args]


def _wait_for(predicate, proc: subprocess.Popen, what: str) -> None:
    deadline = time.monotonic() + START_TIMEOUT
    while not predicate():
        if proc.poll() is not None:
            raise AssertionError(f"the run ended (status {proc.returncode}) before {what}")
        if time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(f"no {what} after {START_TIMEOUT:g} s")
        time.sleep(0.05)


def _finish(proc: subprocess.Popen) -> tuple[int, str]:
    try:
        _, err = proc.communicate(timeout=START_TIMEOUT)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    return proc.returncode, err.decode() if isinstance(err, bytes) else (err or "")


def _marker(d: Path) -> dict:
    return json.loads((d / MARKER).read_text())


def test_sigterm_during_a_solve_keeps_the_snapshots_marked_incomplete(tmp_path):
    case = _write(tmp_path, '[solver]\nlmax = 24\nmethod = "crank-nicolson"\ndt = 0.001\n'
                            "[time]\nt_end = 1000.0\nsnapshots = [0.002, 0.004]\noutputs = 10\n")
    out = tmp_path / "run"
    proc = subprocess.Popen(_command("solve", case, "--out", str(out), "--no-plot"), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    _wait_for(lambda: any(tmp_path.glob(".run.fokker-planck-new-*/snapshots/t=0.004.npz")), proc, "second snapshot")
    proc.send_signal(signal.SIGTERM)
    status, err = _finish(proc)
    assert status == 130
    assert err.count("\n") == 1 and "SIGTERM" in err and "files already written are complete" in err, err
    marker = _marker(out)
    assert marker["complete"] is False and {"snapshots/t=0.002.npz", "snapshots/t=0.004.npz"} <= set(marker["files"])
    assert not list(tmp_path.glob(".run.fokker-planck-*"))


def _interrupt(command: list[str], sig: int, started) -> tuple[int, str]:
    """Run ``command`` with stderr on a pseudo-terminal (so progress bars are drawn), send ``sig``
    once ``started(stderr so far)`` holds, and return the status and the lines of stderr (each
    as its last redraw left it)."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=slave)
    os.close(slave)
    seen = b""

    def read(timeout: float) -> bool:
        """Read what is there; False once the terminal is closed."""
        nonlocal seen
        if select.select([master], [], [], timeout)[0]:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # closed: everything is read
                return False
            seen += chunk
            return bool(chunk)
        return True

    try:
        _wait_for(lambda: read(0.05) and started(seen), proc, "the run's start")
        proc.send_signal(sig)
        deadline = time.monotonic() + START_TIMEOUT
        while read(0.05) and (proc.poll() is None or select.select([master], [], [], 0)[0]):
            if time.monotonic() > deadline:
                proc.kill()
                raise AssertionError("the run did not end after the signal")
    finally:
        os.close(master)
    proc.wait()
    lines = [ln.split("\r")[-1] for ln in seen.decode().replace("\r\n", "\n").split("\n")]
    return proc.returncode, "\n".join(ln for ln in lines if ln.strip())


def _sample_until_started(case: str, out: Path, sig: int, *extra: str) -> tuple[int, str]:
    """``sample``, sent ``sig`` at its progress bar's first redraw (the first stream is far from finished then)."""
    return _interrupt(_command("sample", case, "--out", str(out), *extra), sig, lambda seen: b"sample [" in seen)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_an_interrupted_sample_never_replaces_a_complete_one(tmp_path, capsys, sig):
    case = _write(tmp_path, "[monte-carlo]\nparticles = 64\ndt = 0.01\nseed = 3\nt_end = 1.0\nburn_in = 0.5\n")
    out = tmp_path / "mc"
    assert main(["sample", case, "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    status, err = _sample_until_started(case, out, sig, "--force", "--t-end", "1e5")
    assert status == 130, err
    line = err.splitlines()[-1]
    assert line.startswith("fokker-planck: " + ("terminated (SIGTERM)" if sig == signal.SIGTERM else "interrupted")), err
    assert f"the earlier complete result in {str(out)!r} is kept" in line
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # the complete result, byte for byte
    (aside,) = tmp_path.glob("mc.interrupted-*")
    assert repr(str(aside)) in line
    assert _marker(aside)["complete"] is False
    summary = json.loads((aside / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["particles"] == 0


def test_an_interrupted_sample_into_a_new_directory_is_marked_incomplete(tmp_path):
    case = _write(tmp_path, "[monte-carlo]\nparticles = 64\ndt = 0.01\nseed = 3\nt_end = 1e5\nburn_in = 0.5\n")
    status, err = _sample_until_started(case, tmp_path / "mc", signal.SIGTERM)
    assert status == 130 and "SIGTERM" in err.splitlines()[-1], err
    assert _marker(tmp_path / "mc")["complete"] is False
    assert not list(tmp_path.glob("mc.interrupted-*"))


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _leftover(parent: Path, name: str, marker: dict | None) -> Path:
    d = parent / f".{name}.fokker-planck-new-{len(list(parent.iterdir()))}x"
    (d / "snapshots").mkdir(parents=True)
    (d / "snapshots" / "t=1.npz").write_bytes(b"x")
    if marker is not None:
        (d / MARKER).write_text(json.dumps(marker))
    return d


def test_leftovers_of_a_killed_run_are_removed_by_the_next_run_and_nothing_else(tmp_path):
    import socket

    ours = {"tool": "fokker-planck", "command": ["fokker-planck", "solve"], "complete": False, "files": [], "host": socket.gethostname()}
    killed = _leftover(tmp_path, "out", ours | {"pid": _dead_pid()})
    running = _leftover(tmp_path, "out", ours | {"pid": os.getppid()})  # a live process: a run still writing
    elsewhere = _leftover(tmp_path, "out", ours | {"pid": _dead_pid(), "host": socket.gethostname() + "-other"})
    unmarked = _leftover(tmp_path, "out", None)
    other_name = _leftover(tmp_path, "outer", ours | {"pid": _dead_pid()})
    with OutputDirectory(tmp_path / "out", force=False) as d:
        (d / "a.txt").write_text("a")
    assert not killed.exists()
    assert all(p.is_dir() for p in (running, elsewhere, unmarked, other_name))
    assert (tmp_path / "out" / "a.txt").read_text() == "a"


def test_a_killed_solve_leaves_a_sibling_the_next_run_removes(tmp_path, capsys):
    case = _write(tmp_path, '[solver]\nlmax = 8\nmethod = "crank-nicolson"\ndt = 0.001\n[time]\nt_end = 1000.0\nsnapshots = [0.002]\noutputs = 10\n')
    proc = subprocess.Popen(_command("solve", case, "--out", str(tmp_path / "run"), "--no-plot"), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _wait_for(lambda: any(tmp_path.glob(".run.fokker-planck-new-*/snapshots/t=0.002.npz")), proc, "snapshot")
    proc.kill()
    proc.wait()
    assert list(tmp_path.glob(".run.fokker-planck-new-*"))
    assert main(["solve", case, "--out", str(tmp_path / "run"), "--no-plot", "--t-end", "0.002"]) == 0
    assert not list(tmp_path.glob(".run.fokker-planck-*")) and _marker(tmp_path / "run")["complete"] is True


def test_sigterm_during_validate_keeps_the_finished_cases_in_one_line(tmp_path):
    mc = "[monte-carlo]\nparticles = 256\ndt = 0.05\nseed = 3\nt_end = {t}\nburn_in = 5.0\n[solver]\nlmax = 8\n"
    quick = _write(tmp_path, mc.format(t=10.0), "quick.toml")
    slow = _write(tmp_path, mc.format(t=1e5), "slow.toml")
    out = tmp_path / "v"
    status, err = _interrupt(_command("validate", quick, slow, "--out", str(out)), signal.SIGTERM, lambda seen: b"[2/2]" in seen)
    assert status == 130, err
    assert err.splitlines()[-1].startswith("[2/2] slow (quick) ... fokker-planck: terminated (SIGTERM)"), err
    assert [c["case"] for c in json.loads((out / "report.json").read_text())["cases"]] == ["quick"]
    assert _marker(out)["complete"] is False


def test_sigterm_during_a_sweep_keeps_the_finished_points_marked_incomplete(tmp_path):
    case = _write(tmp_path, "[monte-carlo]\nparticles = 64\ndt = 0.01\nseed = 3\nt_end = 20.0\nburn_in = 0.5\n")
    out = tmp_path / "sw"

    def a_point_done(_seen) -> bool:
        return (out / "sweep.csv").is_file() and (out / "sweep.csv").read_text().count("\n") >= 2

    status, err = _interrupt(_command("sweep", case, "--set", "noise.sigma=0.3:0.6:40", "--run", "sample", "--executor", "serial",
                                      "--no-plot", "--out", str(out)), signal.SIGTERM, a_point_done)
    assert status == 130, err
    assert "terminated (SIGTERM)" in err.splitlines()[-1], err
    assert _marker(out)["complete"] is False
    rows = (out / "sweep.csv").read_text().splitlines()[1:]
    assert 1 <= len(rows) < 40 and all(r.count(",") == rows[0].count(",") for r in rows)
