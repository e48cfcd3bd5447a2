"""Where tasks run: a :class:`concurrent.futures.Executor` chosen by name.

=========  ==================================================================================
name       what runs the tasks
=========  ==================================================================================
local      worker processes on this machine (:class:`LocalExecutor`, a ProcessPoolExecutor
           whose workers ignore Ctrl-C; ``workers`` of them, default every usable core)
serial     this process, one task at a time, at ``submit`` (:class:`SerialExecutor`: tests,
           debugging, profiling; a KeyboardInterrupt raised by a task propagates from submit)
dask       a Dask cluster (``dask.distributed``, an optional extra: ``pip install
           "fokker_planck[dask]"``): the scheduler at ``scheduler`` (``tcp://host:8786``), or a
           ``dask.distributed.LocalCluster`` of ``workers`` single-threaded worker processes when
           ``local_cluster`` is set (:class:`DaskExecutor`)
=========  ==================================================================================

Every executor has ``workers`` (how many tasks run at once, for sizing the queue) and
``stop()`` (cancel what has not started and give the resources back now, without waiting:
the local pool's processes are terminated; a Dask client and its local cluster are closed).
Results never depend on the executor: a task's random numbers come from its own seed.

Importing this module imports neither dask nor the numerics; :func:`get_executor` imports dask
only for ``"dask"``, and says which extra to install when it is missing.
"""

from __future__ import annotations

import logging
from concurrent.futures import Executor, Future, ProcessPoolExecutor

from fokker_planck.errors import InvalidParameterError, InvalidTypeError
from fokker_planck.resources import usable_cores

__all__ = ["EXECUTORS", "get_executor", "SerialExecutor", "LocalExecutor", "DaskExecutor", "stop_executor", "DASK_EXTRA"]

#: the names :func:`get_executor` knows
EXECUTORS = ("local", "serial", "dask")
#: how to install the optional Dask support
DASK_EXTRA = 'pip install "fokker_planck[dask]" (or pip install "dask[distributed]")'


def worker_signals() -> None:
    """Initializer of worker processes: Ctrl-C is the parent's to handle, and SIGTERM ends the
    worker (a worker forked from the command line would inherit its SIGTERM handler, and a pool
    could no longer end its workers)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class SerialExecutor(Executor):
    """Runs each task in this process when it is submitted; the returned future is done.

    An ``Exception`` of the task is stored in its future (as any executor would); a
    KeyboardInterrupt (or SystemExit) is not: it propagates from :meth:`submit`."""

    workers = 1

    def __init__(self) -> None:
        self._shut = False

    def submit(self, fn, /, *args, **kwargs) -> Future:
        if self._shut:
            raise RuntimeError("cannot submit to a SerialExecutor after shutdown")
        fut: Future = Future()
        try:
            value = fn(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - delivered through the future, as by any executor
            fut.set_exception(exc)
        else:
            fut.set_result(value)
        return fut

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._shut = True

    def stop(self) -> None:
        self.shutdown()


class LocalExecutor(ProcessPoolExecutor):
    """A process pool of ``workers`` processes that ignore SIGINT (Ctrl-C is the parent's), with
    :meth:`stop` to end them at once."""

    def __init__(self, workers: int) -> None:
        super().__init__(max_workers=workers, initializer=worker_signals)
        self.workers = workers

    def stop(self) -> None:
        """Cancel the queued tasks and terminate the worker processes now (not when they finish)."""
        terminate_process_pool(self)


def terminate_process_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel ``pool``'s queued tasks and end its worker processes now (not when they finish).

    A worker terminated while it writes a result leaves half a message in the result pipe; the pool's
    manager thread then waits for the rest forever, and the interpreter, which joins that thread at
    exit, hangs.  Once the workers are gone the parent's own write end of that pipe is closed too, so
    the read ends (EOF) and the thread finishes.
    """
    procs = list((getattr(pool, "_processes", None) or {}).values())  # CPython's pool keeps them here
    queue = getattr(pool, "_result_queue", None)  # (shutdown drops the reference)
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    for proc in procs:
        proc.join(timeout=1.0)
    if procs and not any(proc.is_alive() for proc in procs):
        writer = getattr(queue, "_writer", None)
        if writer is not None:
            try:
                writer.close()
            except OSError:
                pass


class DaskExecutor(Executor):
    """Tasks on a Dask cluster through ``Client.get_executor()``: a scheduler's ``address``, or a
    ``LocalCluster(n_workers=workers, threads_per_worker=1, processes=True)`` made (and closed) here.

    Functions and arguments travel by (cloud)pickle: module-level functions and plain objects."""

    def __init__(self, *, address: str | None = None, workers: int | None = None) -> None:
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as exc:
            raise InvalidParameterError(f"executor 'dask' needs dask.distributed, which is not installed ({exc}); "
                                        f"it is an optional extra: {DASK_EXTRA}") from None
        self._cluster = None
        if address is not None:
            try:
                self._client = Client(address, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise InvalidParameterError(f"scheduler {address!r}: cannot connect ({exc}); expected the address of a running "
                                            "dask scheduler, e.g. tcp://host:8786") from None
        else:
            n = workers or usable_cores()
            # the workers' own log lines are silenced (task errors still reach the caller through their futures):
            # at close a worker's heartbeat can race the scheduler's shutdown and log a traceback after a good run
            self._cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                                         silence_logs=logging.CRITICAL)
            self._client = Client(self._cluster)
        self._executor = self._client.get_executor(pure=False)
        self.address = self._client.scheduler.address
        self.workers = max(1, sum(self._client.nthreads().values()))

    @property
    def client(self):
        """The ``dask.distributed.Client``."""
        return self._client

    def submit(self, fn, /, *args, **kwargs) -> Future:
        return self._executor.submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        try:
            self._executor.shutdown(wait=wait and not cancel_futures)
        finally:
            self._client.close()
            if self._cluster is not None:
                self._cluster.close()

    def stop(self) -> None:
        self.shutdown(wait=False, cancel_futures=True)


def get_executor(name: str = "local", *, workers: int | None = None, scheduler: str | None = None, local_cluster: bool = False) -> Executor:
    """The executor ``name`` (module docstring): "local" (``workers`` processes, default
    every usable core, :func:`~fokker_planck.resources.usable_cores`), "serial", or "dask" (``scheduler`` address, or ``local_cluster=True``
    for a LocalCluster of ``workers`` processes).  The caller shuts it down (``with`` works)."""
    if name not in EXECUTORS:
        raise InvalidParameterError(f"executor {name!r}: expected one of {', '.join(EXECUTORS)}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InvalidParameterError(f"workers = {workers!r}: expected a positive integer (or None for the number of CPUs)")
    if name != "dask" and (scheduler is not None or local_cluster):
        raise InvalidParameterError(f"executor {name!r}: a scheduler address or a local cluster applies only to executor 'dask'")
    if name == "serial":
        if workers not in (None, 1):
            raise InvalidParameterError(f"workers = {workers}: the serial executor runs one task at a time (use executor 'local' for {workers} processes)")
        return SerialExecutor()
    if name == "local":
        return LocalExecutor(workers or usable_cores())
    if scheduler is not None and local_cluster:
        raise InvalidParameterError("executor 'dask': give a scheduler address or ask for a local cluster, not both")
    if scheduler is None and not local_cluster:
        raise InvalidParameterError("executor 'dask' needs a scheduler address (e.g. --scheduler tcp://host:8786) or a local cluster (--local-cluster)")
    if scheduler is not None:
        if not isinstance(scheduler, str) or not scheduler.strip():
            raise InvalidTypeError(f"scheduler = {scheduler!r}: expected an address such as tcp://host:8786")
        if workers is not None:
            raise InvalidParameterError(f"workers = {workers}: a remote scheduler has the workers it has; workers applies to a local cluster")
        return DaskExecutor(address=scheduler)
    return DaskExecutor(workers=workers)


def stop_executor(executor: Executor) -> None:
    """Cancel what has not started and release ``executor`` now (its ``stop()`` when it has one)."""
    stop = getattr(executor, "stop", None)
    if callable(stop):
        stop()
    else:
        executor.shutdown(wait=False, cancel_futures=True)
