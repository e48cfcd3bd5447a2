"""Monte Carlo sampling of the Stratonovich SDEs of docs/maths.md §3 (so(3)) and §7 (heavy top).

Schemes are data in :data:`SDE_SCHEMES`, each with its declared weak order; the kernels
are in :mod:`fokker_planck.sampling.kernels.rotations` (every update a group action, so |Π| — or |Γ|²
and Π·Γ — are kept to round-off).  The registry names them; numba and the compiled
kernels are imported when a kernel is first asked for (:meth:`SDEScheme.kernel`), not
when this module is.

Reproducibility: particles are cut into fixed *streams* of :data:`STREAM_SIZE`; stream
s draws from ``Generator(SFC64(SeedSequence(seed, spawn_key=(s,))))``.  Results depend
only on the seed and the stream size — not on how many streams are processed at once
(``block``) nor on the number of worker processes.  Memory is O(block), whatever the
number of particles, unless final states are kept.

Each stream's steps run in chunks of about :data:`CHUNK_SECONDS` of compiled work, so
that Python regains control (Ctrl-C is honoured within a second) and every chunk's states
are checked to be finite.  The kernels draw their normals from the stream's Generator in
step order, so the chunking does not change a single bit of the result.

Before anything runs, :func:`sample` checks the step against the rates of the drift
(:func:`drift_rates`), and the run's size against the memory and time it would need.

Accumulators (:class:`TimeAverage`) take per-particle time averages of features along
the run; since particles are independent, the spread of those averages across particles
gives the Monte Carlo error of a time average with its autocorrelation included (the
effective sample size is reported).  :class:`HarmonicAverage` does the same for the
Fourier coefficients of a periodic state.

A time-dependent field (so(3) only): ``sample(..., drive=PeriodicDrive(...))`` adds to h the
linear term (cos(ωt) b_c + sin(ωt) b_s)·Π (:class:`PeriodicDrive`; a magnet's
B(t) = B₀ + B₁(e₁ cos ωt + e₂ sin ωt) by :meth:`PeriodicDrive.from_magnet`).  The driven
kernels (:func:`~fokker_planck.sampling.kernels.rotations.so3_strang_driven`, ``so3_lie_trotter_driven``)
evaluate the field from the global step index; without a drive the static kernels run, bit
for bit as before.
"""

from __future__ import annotations

import math
import sys
import time
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field
from functools import partial
from typing import Callable, Sequence

import numpy as np

from fokker_planck.checks import finite_array, integer, real
from fokker_planck.errors import InvalidParameterError, InvalidTypeError, SolverError
from fokker_planck.executors import worker_signals as _worker_signals
from fokker_planck.geometry.orbits import ORBIT_RTOL as _ORBIT_RTOL
from fokker_planck.resources import available_memory_bytes, format_bytes, usable_cores
from fokker_planck.sampling.averages import HarmonicAverage, TimeAverage
from fokker_planck.sampling.drive import PeriodicDrive
from fokker_planck.sampling.rates import (
    PRECESSION_STEP_MAX,
    DriftRates,
    drift_rates,
    so3_drift_rates,
)
from fokker_planck.sampling.schemes import SDE_SCHEMES, SDEScheme, get_sde_scheme
from fokker_planck.sampling.starts import (
    VonMisesFisherInitial,
    uniform_on_sphere,
    von_mises_fisher_sample,
)
from fokker_planck.schema import DEFAULT_SDE_SCHEME
from fokker_planck.systems.model import HeavyTop, Model
from fokker_planck.systems.registry import system_kind

__all__ = ["SDEScheme", "SDE_SCHEMES", "get_sde_scheme", "TimeAverage", "SampleResult", "sample", "uniform_on_sphere", "von_mises_fisher_sample", "VonMisesFisherInitial", "STREAM_SIZE", "DriftRates", "drift_rates", "PRECESSION_STEP_MAX", "CHUNK_SECONDS", "PeriodicDrive", "HarmonicAverage", "DRIVE_STEP_MAX"]

#: particles per random stream (fixed: changing it changes the numbers drawn)
STREAM_SIZE = 4096
#: off-orbit tolerance for user initial states, relative to the radius
ORBIT_RTOL = _ORBIT_RTOL
#: target wall time of one compiled call; Python checks Ctrl-C and finiteness between calls
CHUNK_SECONDS = 0.1
#: particle-steps of the first call of a stream (then adapted to CHUNK_SECONDS from the measured time)
FIRST_CHUNK_PARTICLE_STEPS = 2**18
#: a throughput the compiled kernels beat on one core (particle-steps/s): the run-time estimate
NOMINAL_THROUGHPUT = 3e7
#: ``workers=None`` starts a pool of every usable core for a run expected (at NOMINAL_THROUGHPUT) to last this
#: long: starting the workers (imports, the compiled kernels' cache) costs about a second
POOL_MIN_SECONDS = 2.0
#: a pool of w workers gets at least this many batches each, so that the last ones end at about the same time
BATCHES_PER_WORKER = 4
#: runs estimated above this wall time (one day at NOMINAL_THROUGHPUT) are refused
MAX_RUN_SECONDS = 86400.0
#: most observations per particle along a run (each is a Python call per stream)
MAX_RECORDS = 10**7
#: largest dt·ω of a periodic drive accepted: at least 16 steps per period
DRIVE_STEP_MAX = math.pi / 8


# -- the driver ---------------------------------------------------------------------------
@dataclass(frozen=True)
class SampleResult:
    """Outcome of :func:`sample`.

    ``final`` (N, d) final states (None if not kept); ``snapshots`` maps each requested
    time to its states (N, d); ``accumulators`` the :class:`TimeAverage` objects filled
    along the run.  ``interrupted``: a KeyboardInterrupt stopped the run after
    ``particles_done`` particles (whole streams); everything returned is for those.
    """

    final: np.ndarray | None = field(repr=False)
    snapshots: dict = field(repr=False)
    accumulators: Sequence[TimeAverage] = field(repr=False)
    particles: int
    particles_done: int
    steps: int
    dt: float
    t_end: float
    seed: int
    scheme: str
    wall_time_s: float
    particle_steps_per_s: float
    interrupted: bool
    message: str
    #: the processes of the run's own pool (1: this process); None when an ``executor`` ran it
    workers: int | None = None

    def whole(self) -> "SampleResult":
        """This result, or KeyboardInterrupt when it was interrupted: for a caller that needs
        every particle (a validation check, a sweep's point) and keeps only whole results."""
        if self.interrupted:
            raise KeyboardInterrupt
        return self


def so3_kernel_args(system: Model) -> tuple:
    """(A, b, K, σ) of the so(3) kernels: ω = -g + K(g × Π), g = AΠ + b (:meth:`Model.omega_coefficients`)."""
    coeffs = system.omega_coefficients()
    if coeffs is None:
        raise InvalidParameterError("the compiled sampler needs a quadratic Hamiltonian (QuadraticHamiltonian or rigid_body)")
    A, b, Km = (np.ascontiguousarray(a, dtype=float) for a in coeffs)
    return (A, b, Km, np.ascontiguousarray(system.noise.vectors))


def heavy_top_kernel_args(system: HeavyTop) -> tuple:
    """(I⁻¹, mgχ, θ, casimir code, σ, η) of the heavy-top kernels."""
    sig = np.zeros((0, 3)) if system.sigma.shape[0] == 0 else np.ascontiguousarray(system.sigma)
    return (
        np.ascontiguousarray(system.inverse_inertia),
        np.ascontiguousarray(system.mg * system.chi),
        float(system.theta),
        0 if system.casimir == "Pi.Gamma" else 1,
        sig,
        np.ascontiguousarray(system.eta),
    )


def _kernel_args(system) -> tuple[int, tuple]:
    """(state dimension, the kernel's coefficient arrays) of ``system``."""
    kind = system_kind(system)
    return system.orbit.state_dim, kind.sampler_arguments(system)


def _check_initial(system, X: np.ndarray, n: int) -> np.ndarray:
    return system.orbit.check_states(X, n)


@dataclass(frozen=True)
class _UniformInitial:
    """The orbit's uniform start (:meth:`fokker_planck.geometry.orbits.Orbit.uniform`)."""

    orbit: object

    def __call__(self, rng, lo, hi):
        return self.orbit.uniform(rng, hi - lo)


@dataclass(frozen=True)
class _ArrayInitial:
    states: np.ndarray

    def __call__(self, rng, lo, hi):
        return self.states[lo:hi]


@dataclass(frozen=True)
class _FunctionInitial:
    system: object
    f: Callable

    def __call__(self, rng, lo, hi):
        return _check_initial(self.system, self.f(rng, hi - lo), hi - lo)


@dataclass(frozen=True)
class _GrowthMonitor:
    """The heavy top's rates grow with |Π| (at θ = 0 it grows without bound): between compiled
    calls, the step is checked again at the largest |Π| and |Γ| of the states (SolverError when
    dt has fallen behind, so a run never goes on with a step it would have refused at the start)."""

    system: HeavyTop
    scheme: str
    dt: float
    t_end: float

    def __call__(self, X: np.ndarray, step: int) -> None:
        P = float(np.sqrt(np.max(np.sum(X[:, :3] ** 2, axis=1))))
        G = float(np.sqrt(np.max(np.sum(X[:, 3:] ** 2, axis=1))))
        rates = drift_rates(self.system, momentum=P, gamma=G)
        scheme = get_sde_scheme(self.scheme)
        try:
            rates.check(self.dt, scheme, self.t_end)
        except InvalidParameterError as exc:
            raise SolverError(f"by step {step} (t = {step * self.dt:g}) the momentum grew to max |Π| = {P:.3g}, and {exc}; "
                              "the run was stopped rather than continued with that step") from None


class _SigintDeferred:
    """A block Ctrl-C cannot cut in two: SIGINT inside it is held and raised as KeyboardInterrupt at its end
    (as is SIGTERM when a Python handler has it: the command line's, handing it on at the end).

    Absorbing a finished batch (copying its states, merging its accumulators, counting it) must happen
    wholly or not at all; an interrupt between the merge and the count made the interrupt handler merge
    the batch a second time (doubled particle counts, standard errors √2 too small).  Outside the main
    thread, where signal handlers cannot be set, the block is plain.
    """

    def __enter__(self):
        import signal
        import threading

        self._caught = None
        self._old = {}
        if threading.current_thread() is threading.main_thread():
            def hold(signum, frame):
                self._caught = self._caught or signum

            for sig in (signal.SIGINT, signal.SIGTERM):
                if sig == signal.SIGINT or callable(signal.getsignal(sig)):
                    self._old[sig] = signal.signal(sig, hold)
        return self

    def __exit__(self, *exc) -> bool:
        import signal

        for sig, old in self._old.items():
            signal.signal(sig, old)
        if self._caught is not None and exc[0] is None:
            old = self._old[self._caught]
            if callable(old):
                old(self._caught, None)  # the handler the signal would have met (SIGINT's raises KeyboardInterrupt)
            if old != signal.SIG_IGN:
                raise KeyboardInterrupt
        return False


def _stop_pool(ex: ProcessPoolExecutor) -> None:
    """Cancel the queued batches and end the worker processes now (:func:`executors.terminate_process_pool`)."""
    from fokker_planck.executors import terminate_process_pool

    terminate_process_pool(ex)


def _advance(kernel, X, nsteps, dt, args, rng, chunk, *, step0, where, hint, monitor=None, tick=None, timed=False):
    """Run ``nsteps`` steps of ``kernel`` on X in calls of about :data:`CHUNK_SECONDS`.

    Consecutive calls draw from ``rng`` in the order one call would, so the result is the
    same to the bit.  Between calls Python handles signals (Ctrl-C) and checks that the
    states are finite (SolverError otherwise).  Returns the chunk length adapted to the
    measured speed, for the next call.  ``tick(n)`` is told the particle-steps of each call.
    ``timed``: the kernel takes the global index of its first step after dt (a driven kernel).
    """
    done = 0
    while done < nsteps:
        k = min(chunk, nsteps - done)
        t = time.perf_counter()
        if timed:
            kernel(X, k, dt, step0 + done, *args, rng)
        else:
            kernel(X, k, dt, *args, rng)
        elapsed = time.perf_counter() - t
        done += k
        if not np.isfinite(X).all():
            i = int(np.argmax(~np.isfinite(X).all(axis=1)))
            first, last = step0 + done - k + 1, step0 + done
            raise SolverError(
                f"the sampler's state of particle {where + i} is not finite after step {last} (t = {last * dt:g}; "
                f"finite after step {first - 1}): the states outgrew the step dt = {dt:g}; {hint}; try a smaller dt"
            )
        if monitor is not None:
            monitor(X, step0 + done)
        if tick is not None:
            tick(k * X.shape[0])
        if k == chunk:
            chunk = max(1, min(4 * chunk, int(chunk * CHUNK_SECONDS / max(elapsed, 1e-9))))
    return chunk


#: the so(3) kernels with a periodic drive (:class:`PeriodicDrive`), by scheme
DRIVEN_KERNELS = {"lie-trotter": "so3_lie_trotter_driven", "strang": "so3_strang_driven"}


def _driven_kernel(scheme_name: str):
    from fokker_planck.sampling.kernels import rotations as sde_kernels

    return getattr(sde_kernels, DRIVEN_KERNELS[scheme_name])


def _run_streams(system, scheme_name, streams, *, n_total, seed, dt, seg_steps, seg_times, initial, keep_final, snapshot_idx, acc_factories, hint, tick=None,
                 drive=None):
    """Worker: run the given stream indices; returns (finals, snapshots, accumulators of each stream).

    Each stream has its own accumulators, merged by the caller stream by stream in stream order,
    so the sums are associated the same way however the streams were batched."""
    scheme = get_sde_scheme(scheme_name)
    d, args = _kernel_args(system)
    if drive is None:
        kernel = scheme.kernel(system)
    else:
        kernel = _driven_kernel(scheme_name)
        args = tuple(args) + (np.array(drive.cos, dtype=float), np.array(drive.sin, dtype=float), float(drive.frequency))  # writable copies: one compiled signature
    monitor = _GrowthMonitor(system, scheme_name, dt, dt * sum(seg_steps)) if system_kind(system).state_scaled_rates else None
    per_stream = []
    finals, snaps = {}, {i: {} for i in snapshot_idx}
    for s in streams:
        accs = [f() for f in acc_factories]
        per_stream.append(accs)
        lo, hi = s * STREAM_SIZE, min(n_total, (s + 1) * STREAM_SIZE)
        rng = np.random.Generator(np.random.SFC64(np.random.SeedSequence(seed, spawn_key=(s,))))
        X = np.array(initial(rng, lo, hi), dtype=float, order="C", copy=True)  # the kernels work in place
        chunk = max(1, FIRST_CHUNK_PARTICLE_STEPS // (hi - lo))
        for a in accs:
            a.start_chunk(hi - lo)
            a.observe(X, 0.0)
        step = 0
        for k, (ns, t) in enumerate(zip(seg_steps, seg_times)):
            chunk = _advance(kernel, X, ns, dt, args, rng, chunk, step0=step, where=lo, hint=hint, monitor=monitor, tick=tick, timed=drive is not None)
            step += ns
            for a in accs:
                a.observe(X, t)
            if k in snaps:
                snaps[k][s] = X.copy()
        for a in accs:
            a.end_chunk()
        if keep_final:
            finals[s] = X
    return finals, snaps, per_stream


def _check_size(*, particles: int, steps: int, dim: int, kept_sets: int, available: int | None) -> None:
    """Refuse, before anything is allocated, a run beyond the memory available or MAX_RUN_SECONDS."""
    need = kept_sets * particles * dim * 8
    if available is not None and need > available:
        raise InvalidParameterError(
            f"particles = {particles} would need {format_bytes(need)} to keep {kept_sets} set(s) of states (final and snapshots, "
            f"particles x {dim} x 8 bytes each), more than the {format_bytes(available)} of memory available; expected at most "
            f"{available // (kept_sets * dim * 8)} particles, or keep_final=False and fewer snapshot times"
        )
    seconds = particles * steps / NOMINAL_THROUGHPUT
    if seconds > MAX_RUN_SECONDS:
        raise InvalidParameterError(
            f"particles x steps = {particles} x {steps} = {particles * steps:.3g} particle-steps would take about {seconds:.3g} s "
            f"({seconds / 86400:.3g} days) at {NOMINAL_THROUGHPUT:.0e} particle-steps/s, beyond the limit of {MAX_RUN_SECONDS / 86400:g} day(s); "
            f"expected fewer particles or a larger dt"
        )


def _picklable(task) -> bool:
    """Whether ``task`` can be sent to a worker process (a user's lambda accumulator cannot)."""
    import pickle

    try:
        pickle.dumps(task)
    except Exception:  # (pickling raises whatever the object's reducer raises)
        return False
    return True


def sample(
    system: Model | HeavyTop,
    *,
    particles: int,
    dt: float,
    t_end: float,
    seed: int,
    scheme: str = DEFAULT_SDE_SCHEME,
    initial: np.ndarray | Callable[[np.random.Generator, int], np.ndarray] | str = "uniform",
    snapshot_times: Sequence[float] = (),
    record_every: int = 1,
    accumulators: Sequence[Callable[[], TimeAverage]] = (),
    keep_final: bool = True,
    block: int = 16,
    workers: int | None = None,
    executor: Executor | None = None,
    progress: bool | Callable[[int, int], None] = False,
    drive: PeriodicDrive | None = None,
) -> SampleResult:
    """Sample ``particles`` independent paths of the SDE of ``system`` up to ``t_end``.

    ``initial``: "uniform" (on the orbit; for the heavy top: Γ uniform on the unit sphere
    and Π = Γ, so Π·Γ = |Γ|² = 1), an array (N, d), or ``f(rng, n) -> (n, d)``.
    ``snapshot_times`` are rounded to whole steps.  ``accumulators`` are factories of
    :class:`TimeAverage`, observed every ``record_every`` steps.  ``workers`` processes
    share the streams, at most ``block`` streams at a time; the numbers do not depend on either.
    ``workers=None`` (the default): every usable core (:func:`~fokker_planck.resources.usable_cores`)
    for a run expected to last :data:`POOL_MIN_SECONDS` or more, else this process.
    ``scheme``: :data:`~fokker_planck.schema.DEFAULT_SDE_SCHEME` by default, as in case files.
    ``executor``: a :class:`concurrent.futures.Executor` (e.g. from
    :func:`fokker_planck.executors.get_executor`: local processes, Dask) that runs the batches of
    ``block`` streams instead (``workers`` is then not used; the caller owns and shuts it down);
    the numbers are the same to the bit whatever the executor.
    Ctrl-C returns the streams that finished (``interrupted=True``).  ``progress``: True for a
    line on stderr, or ``f(done, total)`` called with particle-steps done and in all, about every
    0.1 s within a stream (in this process) and when a stream or batch of streams finishes.
    ``drive``: a :class:`PeriodicDrive` of the linear term of h (so(3) models), with t = 0 at the
    start of the run; the step is then also checked against its frequency (dt·ω ≤
    :data:`DRIVE_STEP_MAX`) and the drift's rates against the largest field it reaches.

    Refused up front (InvalidParameterError): a dt beyond the drift's limits
    (:class:`DriftRates`, the message names a step that works), a step count beyond 2⁵³,
    more observations than :data:`MAX_RECORDS`, states to keep beyond the memory available,
    a run beyond :data:`MAX_RUN_SECONDS` at :data:`NOMINAL_THROUGHPUT`.  A state that turns
    non-finite during the run raises SolverError.
    """
    particles = integer("particles", particles, minimum=1)
    dt = real("dt", dt, minimum=0.0, strict=True)
    t_end = real("t_end", t_end, minimum=0.0, strict=True)
    record_every = integer("record_every", record_every, minimum=1)
    block = integer("block", block, minimum=1)
    workers = None if workers is None else integer("workers", workers, minimum=1)
    if executor is not None and not isinstance(executor, Executor):
        raise InvalidTypeError(f"executor must be a concurrent.futures.Executor or None, got {type(executor).__name__}")
    seed = integer("seed", seed, minimum=0)
    sch = get_sde_scheme(scheme)
    d, _ = _kernel_args(system)
    if drive is not None:
        if not isinstance(drive, PeriodicDrive):
            raise InvalidTypeError(f"drive must be a fokker_planck.sampling.sde.PeriodicDrive or None, got {type(drive).__name__}")
        if system_kind(system).name != "so3":
            raise InvalidParameterError(f"a periodic drive applies to so(3) models (a linear term of h on S²_c), not to the {system_kind(system).name} system")
        if dt * drive.frequency > DRIVE_STEP_MAX:
            raise InvalidParameterError(f"dt = {dt:g} is too large for the drive's frequency omega = {drive.frequency:.4g}: dt·omega = {dt * drive.frequency:.3g} "
                                        f"> {DRIVE_STEP_MAX:.3g} (at least 16 steps per period {drive.period:.4g}); expected dt <= {DRIVE_STEP_MAX / drive.frequency:.3g}")

    if isinstance(initial, str):
        if initial != "uniform":
            raise InvalidParameterError(f"initial must be 'uniform', an array or a callable, got {initial!r}")
        init = _UniformInitial(system.orbit)
    elif callable(initial):
        init = _FunctionInitial(system, initial)
    else:
        init = _ArrayInitial(_check_initial(system, initial, particles))
    if system_kind(system).state_scaled_rates and not isinstance(init, _UniformInitial):
        # the heavy top's rates scale with |Π| and |Γ|: take them from the states (stream 0 for a function)
        X0 = init.states if isinstance(init, _ArrayInitial) else init(np.random.Generator(np.random.SFC64(np.random.SeedSequence(int(seed), spawn_key=(0,)))), 0, min(particles, STREAM_SIZE))
        rates = drift_rates(system, momentum=float(np.max(np.linalg.norm(X0[:, :3], axis=1))), gamma=float(np.max(np.linalg.norm(X0[:, 3:], axis=1))))
    elif drive is not None:
        rates = so3_drift_rates(system, extra_field=drive.field_bound)
    else:
        rates = drift_rates(system)
    rates.check(dt, sch, t_end)

    ratio = t_end / dt
    if not ratio <= 2.0**53:
        raise InvalidParameterError(f"t_end / dt = {t_end:g} / {dt:g} = {ratio:.3g} steps, beyond the 2^53 steps that can be counted; expected dt >= {t_end / 2.0**53:.3g}")
    nsteps = max(1, int(round(ratio)))
    if abs(nsteps * dt - t_end) > 1e-9 * t_end:
        raise InvalidParameterError(f"t_end = {t_end} is not a whole number of steps dt = {dt}")
    if accumulators and nsteps // record_every > MAX_RECORDS:
        raise InvalidParameterError(
            f"record_every = {record_every} gives {nsteps // record_every} observations per particle over {nsteps} steps, more than "
            f"{MAX_RECORDS}; expected record_every >= {-(-nsteps // MAX_RECORDS)}"
        )
    snapshot_times = finite_array("snapshot_times", snapshot_times).ravel().tolist()
    for t in snapshot_times:
        if not (0 < float(t) <= t_end * (1 + 1e-12)):
            raise InvalidParameterError(f"snapshot time {t} is outside (0, t_end = {t_end}]")
        k = round(float(t) / dt)
        if abs(k * dt - float(t)) > 1e-9 * max(float(t), dt):
            raise InvalidParameterError(f"snapshots: time {t} is not a whole number of steps dt = {dt:g}; expected a multiple of dt")
    snap_steps = sorted({int(round(float(t) / dt)) for t in snapshot_times})
    _check_size(particles=particles, steps=nsteps, dim=d, kept_sets=int(keep_final) + len(snap_steps), available=available_memory_bytes())
    records = set(range(record_every, nsteps + 1, record_every)) if accumulators else set()
    marks = sorted(records | set(snap_steps) | {nsteps})
    seg_steps = np.diff([0] + marks).tolist()
    seg_times = [round(m * dt, 12) for m in marks]  # snapshot keys: whole steps, round-off removed
    snapshot_idx = [marks.index(k) for k in snap_steps]

    hint = (f"at the start dt·rate = {dt * rates.precession:.3g} (precession {rates.precession_formula}) and "
            f"{dt * rates.relaxation:.3g} (dissipation {rates.relaxation_formula})")
    n_streams = (particles + STREAM_SIZE - 1) // STREAM_SIZE
    run = partial(_run_streams, system, scheme, n_total=particles, seed=int(seed), dt=dt, seg_steps=seg_steps, seg_times=seg_times,
                  initial=init, keep_final=keep_final, snapshot_idx=snapshot_idx, acc_factories=tuple(accumulators), hint=hint,
                  drive=drive)
    if workers is None:
        workers = usable_cores() if particles * nsteps >= POOL_MIN_SECONDS * NOMINAL_THROUGHPUT and _picklable(run) else 1
    workers = min(workers, n_streams)
    if executor is None and workers > 1:  # batches small enough that the workers finish together
        block = min(block, -(-n_streams // (BATCHES_PER_WORKER * workers)))
    final = np.empty((particles, d)) if keep_final else None
    snaps = {k: np.empty((particles, d)) for k in snapshot_idx}
    accs_total = [f() for f in accumulators]
    n_done = 0  # streams are absorbed in order: the finished particles are always a prefix
    interrupted = False
    t0 = time.perf_counter()
    total_work = particles * nsteps

    def report(done_work: int) -> None:
        if callable(progress):
            progress(done_work, total_work)
        elif progress:
            print(f"\rsampled {100 * done_work / total_work:5.1f}% ({n_done}/{particles} particles finished)", end="", file=sys.stderr, flush=True)

    class _Tick:  # particle-steps of the running stream, on top of the finished prefix
        def __init__(self, stream: int) -> None:
            self.work = 0
            self.size = (min(particles, (stream + 1) * STREAM_SIZE) - stream * STREAM_SIZE) * nsteps

        def __call__(self, n: int) -> None:
            self.work += n
            if self.work < self.size:  # the stream's end is reported when it is absorbed
                report(n_done * nsteps + self.work)

    absorbed_streams: set[int] = set()

    def absorb(res, streams):
        """Keep a finished batch, once: the states, the accumulators and the count change together
        (:class:`_SigintDeferred`), and a batch already kept is not kept again."""
        nonlocal n_done
        if absorbed_streams.issuperset(streams):
            return
        f, s, a = res
        with _SigintDeferred():
            for st in streams:
                lo, hi = st * STREAM_SIZE, min(particles, (st + 1) * STREAM_SIZE)
                if keep_final:
                    final[lo:hi] = f[st]
                for k in snaps:
                    snaps[k][lo:hi] = s[k][st]
                n_done = hi
            for accs in a:  # stream by stream, in stream order: the same sums for any batching
                for mine, theirs in zip(accs_total, accs):
                    mine.merge(theirs)
            absorbed_streams.update(streams)
        if progress:
            report(n_done * nsteps)

    try:
        if executor is None and workers == 1:
            for st in range(n_streams):  # one stream at a time: an interrupt loses at most the running one
                absorb(run([st], tick=_Tick(st) if progress else None), [st])
        else:
            batches = [list(range(b, min(n_streams, b + block))) for b in range(0, n_streams, block)]
            # workers ignore SIGINT: the parent alone decides, keeps the finished batches and stops the rest
            ex = executor or ProcessPoolExecutor(max_workers=workers, initializer=_worker_signals)
            futs, absorbed = [], 0
            try:
                for b in batches:  # one by one: an executor that runs a task at submit (serial) keeps the finished prefix
                    futs.append((ex.submit(run, b), b))
                for fut, b in futs:
                    absorb(fut.result(), b)
                    absorbed += 1
            except BaseException:  # Ctrl-C or a failure: keep the finished prefix, do not wait for the rest
                try:
                    for fut, b in futs[absorbed:]:
                        if not (fut.done() and not fut.cancelled() and fut.exception() is None):
                            break
                        absorb(fut.result(), b)
                finally:
                    if executor is None:
                        _stop_pool(ex)
                    else:  # the caller's executor: cancel what has not started, leave it running
                        for fut, _ in futs[absorbed:]:
                            fut.cancel()
                raise
            if executor is None:
                ex.shutdown(wait=True)
    except KeyboardInterrupt:
        interrupted = True
    if progress is True:
        print(file=sys.stderr)
    wall = time.perf_counter() - t0
    ps = n_done * nsteps / wall if wall > 0 else math.inf
    msg = f"{n_done} particles x {nsteps} steps of {scheme} (dt = {dt:g})" + ("" if drive is None else f", driven at omega = {drive.frequency:.4g}") + (" — interrupted, finished streams kept" if interrupted else "")
    return SampleResult(
        final=final[:n_done] if keep_final else None,
        snapshots={seg_times[k]: v[:n_done] for k, v in snaps.items()},
        accumulators=accs_total,
        particles=particles,
        particles_done=n_done,
        steps=nsteps,
        dt=dt,
        t_end=nsteps * dt,
        seed=int(seed),
        scheme=scheme,
        wall_time_s=wall,
        particle_steps_per_s=ps,
        interrupted=interrupted,
        message=msg,
        workers=workers if executor is None else None,
    )
