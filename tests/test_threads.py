"""The thread policy (fokker_planck.threads): the count, its one override and its error, the
command line's --threads, SHTns planning, and limits that are restored (docs/guide.md, Threads)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from fokker_planck import threads

from fokker_planck.geometry import harmonics as basis

from fokker_planck.cli import main as cli

from fokker_planck.cli import commands
from fokker_planck.geometry.harmonics import SphereBasis
from fokker_planck.errors import InvalidParameterError

ROOT = Path(__file__).resolve().parent.parent
PAPER = str(ROOT / "validation" / "cases" / "paper-rigid-body.toml")


@pytest.fixture(autouse=True)
def fresh_policy(monkeypatch):
    """Each test starts with no override and leaves none (set_threads also writes the variable)."""
    monkeypatch.delenv(threads.THREADS_ENV, raising=False)
    threads.set_threads(None)
    yield
    threads.set_threads(None)


def pool_threads() -> dict[str, int]:
    return {i["filepath"]: i["num_threads"] for i in threadpool_info()}


def skip_unless_pools_take_two() -> None:
    """The checks below need pools that can run 2 threads (not so on a 1-core machine)."""
    with threadpool_limits(limits=2):
        if set(pool_threads().values()) != {2}:
            pytest.skip(f"a pool cannot run 2 threads here: {pool_threads()}")


def test_the_count_is_the_default_unless_the_variable_or_the_setter_says_otherwise(monkeypatch):
    assert threads.thread_count() == threads.DEFAULT_THREADS
    monkeypatch.setenv(threads.THREADS_ENV, " 3 ")
    assert threads.thread_count() == 3
    threads.set_threads(2)
    assert threads.thread_count() == 2
    threads.set_threads(None)
    assert threads.thread_count() == 3


@pytest.mark.parametrize("text", ["abc", "0", "-2", "1.5", "2 threads"])
def test_a_bad_variable_is_refused_in_one_line_naming_it_and_what_was_expected(monkeypatch, text):
    monkeypatch.setenv(threads.THREADS_ENV, text)
    with pytest.raises(InvalidParameterError) as err:
        threads.thread_count()
    message = str(err.value)
    assert "\n" not in message and threads.THREADS_ENV in message and repr(text) in message
    assert "positive integer" in message


def test_the_command_line_refuses_a_bad_variable_or_option_with_status_2_and_one_line():
    base = [sys.executable, "-m", "fokker_planck.cli", "spectrum", PAPER, "--lmax", "4", "--k", "1"]
    env = {**os.environ, threads.THREADS_ENV: "many"}
    bad = ((base, {"env": env}, threads.THREADS_ENV), ([*base, "--threads", "0"], {}, "--threads"))
    for argv, kw, name in bad:
        p = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=120, **kw)
        assert p.returncode == 2, p.stderr
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and name in lines[0] and "positive integer" in lines[0], p.stderr


@pytest.mark.parametrize("where", ["global", "command"])
def test_the_threads_option_sets_the_count_and_the_pools_the_command_runs_with(monkeypatch, where):
    seen = {}

    def fake_spectrum(args):  # what the command sees, instead of computing
        seen["count"] = threads.thread_count()
        seen["pools"] = set(pool_threads().values())
        return {"_text": ""}

    skip_unless_pools_take_two()
    monkeypatch.setattr(commands, "cmd_spectrum", fake_spectrum)
    argv = ["spectrum", PAPER, "--threads", "2"]
    if where == "global":
        argv = ["--threads", "2", "spectrum", PAPER]
    with threadpool_limits(limits=1):
        assert cli.main(argv) == 0
    assert seen == {"count": 2, "pools": {2}}
    assert os.environ[threads.THREADS_ENV] == "2"  # processes the command starts follow


def test_limited_sets_every_pool_to_the_count_and_restores_the_previous_limits(monkeypatch):
    skip_unless_pools_take_two()
    with threadpool_limits(limits=2):
        before = pool_threads()
        monkeypatch.setenv(threads.THREADS_ENV, "1")
        with threads.limited() as n:
            assert n == 1 and set(pool_threads().values()) == {1}
            with threads.limited():  # nested: still limited after the inner scope ends
                pass
            assert set(pool_threads().values()) == {1}
        assert pool_threads() == before


def test_the_decorated_solvers_restore_the_limits_even_when_they_raise(monkeypatch):
    skip_unless_pools_take_two()
    monkeypatch.setenv(threads.THREADS_ENV, "1")

    @threads.limit_threads
    def failing():
        assert set(pool_threads().values()) == {1}
        raise RuntimeError("inside")

    with threadpool_limits(limits=2):
        before = pool_threads()
        with pytest.raises(RuntimeError, match="inside"):
            failing()
        assert pool_threads() == before


def test_shtns_is_planned_with_the_policy_s_thread_count(monkeypatch):
    planned = []
    real = basis.shtns.sht

    def recording(*args, **kwargs):
        planned.append(kwargs.get("nthreads"))
        return real(*args, **kwargs)

    monkeypatch.setattr(basis.shtns, "sht", recording)
    monkeypatch.setenv(threads.THREADS_ENV, "2")
    b = SphereBasis(lmax=4)
    assert b.synthesis(b.analysis(b.points[..., 2])).shape == (b.nlat, b.nphi)
    assert planned == [2]


POOLS_AFTER_CLAIM = """
from fokker_planck import threads
threads.claim_process()
import numpy
from threadpoolctl import threadpool_info
print(sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}))
"""


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="one core: every pool has one thread anyway")
@pytest.mark.parametrize("user, expected", [(None, "[1]"), ("2", "[2]")])
def test_the_command_line_process_sizes_the_blas_pool_at_start_unless_the_user_did(user, expected):
    pools = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")
    env = {k: v for k, v in os.environ.items() if k not in pools}
    env[threads.THREADS_ENV] = "1"
    if user is not None:
        env["OPENBLAS_NUM_THREADS"] = user
    p = subprocess.run([sys.executable, "-c", POOLS_AFTER_CLAIM], capture_output=True, text=True,
                       env=env, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().splitlines()[-1] == expected
