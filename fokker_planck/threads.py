"""How many threads the package's numerics use, decided in one place (docs/guide.md, Threads).

SHTns (OpenMP) and OpenBLAS start one thread per core by default.  The package's dense work
(eigensolves, the SO(4) direct solve, band LU, small products in loops) and its transforms are
small: on a shared machine the extra threads wait for each other and the default path ran
3-13 times slower than with one thread (docs/benchmarks.md).  So the package chooses:

* :func:`thread_count` -- the number: :func:`set_threads` (the command line's ``--threads``),
  else the environment variable ``FOKKER_PLANCK_THREADS``, else :data:`DEFAULT_THREADS`;
* :func:`limited` / :func:`limit_threads` -- the BLAS/LAPACK and OpenMP pools limited to that
  number (threadpoolctl) while the package computes, the caller's limits restored after;
* SHTns plans (:class:`~fokker_planck.geometry.harmonics.SphereBasis`) take ``nthreads = thread_count()``.

numba runs no ``parallel=True`` kernel here, so its threading layer is never started.
This module imports no numerics (the command line uses it before parsing a case).
"""

from __future__ import annotations

import functools
import os
import sys
import threading
from contextlib import contextmanager
from typing import Callable, Iterator, TypeVar

from fokker_planck.errors import InvalidParameterError

__all__ = [
    "DEFAULT_THREADS", "THREADS_ENV", "claim_process", "limit_threads", "limited", "parse_threads",
    "set_threads", "thread_count",
]

#: the environment variable of the override (a positive integer)
THREADS_ENV = "FOKKER_PLANCK_THREADS"
#: threads when nothing is set: one (measured: docs/benchmarks.md)
DEFAULT_THREADS = 1

_F = TypeVar("_F", bound=Callable)
_chosen: int | None = None  # set_threads ...
_env_before: str | None = None  # ... and the variable it replaced
_lock = threading.RLock()
_depth = 0  # nesting of limited() (in any thread): the pools are limited while it is > 0
_limiters: list = []  # threadpoolctl limiters of the current outermost scope, restored at its end
_limited_paths: set[str] = set()  # the libraries they limit
_controller = None  # threadpoolctl's view of the loaded pools ...
_controller_modules = -1  # ... and len(sys.modules) when it was made


def parse_threads(text, *, source: str = THREADS_ENV) -> int:
    """A thread count as typed (``source`` names where it came from, for the message)."""
    try:
        n = int(str(text).strip())
    except ValueError:
        n = 0
    if n < 1:
        raise InvalidParameterError(f"{source}={text!r}: expected a positive integer, the threads "
                                    f"of BLAS, LAPACK and SHTns (default {DEFAULT_THREADS})")
    return n


def set_threads(n: int | None) -> None:
    """Use ``n`` threads from now on in this process and the processes it starts (``None``:
    back to the ``FOKKER_PLANCK_THREADS`` of before, or the default).  SHTns plans made
    before keep theirs."""
    global _chosen, _env_before
    if n is None:
        if _chosen is not None:
            if _env_before is None:
                os.environ.pop(THREADS_ENV, None)
            else:
                os.environ[THREADS_ENV] = _env_before
        _chosen = None
        return
    n = parse_threads(n, source="threads")
    if _chosen is None:
        _env_before = os.environ.get(THREADS_ENV)
    _chosen = n
    os.environ[THREADS_ENV] = str(n)  # worker processes (sweeps, executors) follow


def thread_count() -> int:
    """The threads of the package's numerics: :func:`set_threads`, else ``FOKKER_PLANCK_THREADS``,
    else :data:`DEFAULT_THREADS`.  A bad environment value raises InvalidParameterError."""
    if _chosen is not None:
        return _chosen
    text = os.environ.get(THREADS_ENV, "")
    return parse_threads(text) if text.strip() else DEFAULT_THREADS


def claim_process() -> None:
    """For a process the package owns (the command line), before numpy is imported: pools
    sized to :func:`thread_count` from the start (unless OPENBLAS_NUM_THREADS / OMP_NUM_THREADS
    are set), so OpenBLAS does not start, and spin, threads that the limits leave idle.
    Does nothing once numpy is loaded (the package called from a program of yours)."""
    if "numpy" in sys.modules:
        return
    for variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
        os.environ.setdefault(variable, str(thread_count()))


def _pools():
    """threadpoolctl's controller of the loaded BLAS and OpenMP libraries, made again when
    modules were imported since (an import may have loaded another pool)."""
    global _controller, _controller_modules
    if _controller is None or _controller_modules != len(sys.modules):
        from threadpoolctl import ThreadpoolController

        _controller, _controller_modules = ThreadpoolController(), len(sys.modules)
    return _controller


@contextmanager
def limited() -> Iterator[int]:
    """Inside, the BLAS/LAPACK and OpenMP pools use :func:`thread_count` threads (yielded).
    Nested scopes share the outermost one: a pool loaded by an import inside is limited too,
    and every pool gets its previous limit back when the outermost scope ends."""
    global _depth
    n = thread_count()
    with _lock:
        pools = _pools()
        new = [lib.filepath for lib in pools.lib_controllers if lib.filepath not in _limited_paths]
        if new:
            _limiters.append(pools.select(filepath=new).limit(limits=n))
            _limited_paths.update(new)
        _depth += 1
    try:
        yield n
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                for limiter in reversed(_limiters):
                    limiter.restore_original_limits()
                _limiters.clear()
                _limited_paths.clear()


def limit_threads(func: _F) -> _F:
    """Decorator: ``func`` runs inside :func:`limited`."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with limited():
            return func(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
