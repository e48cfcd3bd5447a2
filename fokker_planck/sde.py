"""Monte Carlo sampling of the Stratonovich SDEs of MATH.md §2 (so(3)) and §6 (heavy top).

Schemes are data in :data:`SDE_SCHEMES`, each with its declared weak order; the kernels
are in :mod:`fokker_planck.sde_kernels` (every update a group action, so |Π| — or |Γ|²
and Π·Γ — are kept to round-off).

Reproducibility: particles are cut into fixed *streams* of :data:`STREAM_SIZE`; stream
s draws from ``Generator(SFC64(SeedSequence(seed, spawn_key=(s,))))``.  Results depend
only on the seed and the stream size — not on how many streams are processed at once
(``block``) nor on the number of worker processes.  Memory is O(block), whatever the
number of particles, unless final states are kept.

Accumulators (:class:`TimeAverage`) take per-particle time averages of features along
the run; since particles are independent, the spread of those averages across particles
gives the Monte Carlo error of a time average with its autocorrelation included (the
effective sample size is reported).
"""

from __future__ import annotations

import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from functools import partial
from typing import Callable, Sequence

import numpy as np

from . import sde_kernels as K
from .arguments import integer, real
from .errors import InvalidParameterError, InvalidTypeError
from .model import HeavyTop, Model

__all__ = [
    "SDEScheme",
    "SDE_SCHEMES",
    "get_sde_scheme",
    "TimeAverage",
    "SampleResult",
    "sample",
    "uniform_on_sphere",
    "von_mises_fisher_sample",
    "VonMisesFisherInitial",
    "STREAM_SIZE",
]

#: particles per random stream (fixed: changing it changes the numbers drawn)
STREAM_SIZE = 4096
#: off-orbit tolerance for user initial states, relative to the radius
ORBIT_RTOL = 1e-10


@dataclass(frozen=True)
class SDEScheme:
    name: str
    weak_order: int
    citation: str
    summary: str
    so3_kernel: Callable
    heavy_top_kernel: Callable


SDE_SCHEMES: dict[str, SDEScheme] = {
    s.name: s
    for s in (
        SDEScheme(
            "lie-trotter",
            1,
            "H. F. Trotter, Proc. AMS 10 (1959) 545; the paper's split step (appendix 'Numerical scheme')",
            "Lie-Euler drift rotation (Cayley), then the noise rotation exp(-(sum_i sigma_i dW_i)^)",
            K.so3_lie_trotter,
            K.heavy_top_lie_trotter,
        ),
        SDEScheme(
            "strang",
            2,
            "G. Strang, SIAM J. Numer. Anal. 5 (1968) 506; S. Ninomiya, N. Victoir, Appl. Math. Finance 15 (2008) 107",
            "half drift (Lie midpoint), exact single-axis noise rotations in random order, half drift",
            K.so3_strang,
            K.heavy_top_strang,
        ),
    )
}


def get_sde_scheme(name: str) -> SDEScheme:
    try:
        return SDE_SCHEMES[name]
    except (KeyError, TypeError):
        raise InvalidParameterError(f"unknown SDE scheme {name!r}; valid schemes: {', '.join(sorted(SDE_SCHEMES))}") from None


# -- initial distributions ----------------------------------------------------------------
def uniform_on_sphere(rng: np.random.Generator, n: int, radius: float = 1.0) -> np.ndarray:
    """n points uniform on the sphere of the given radius, shape (n, 3)."""
    x = rng.standard_normal((n, 3))
    return radius * x / np.linalg.norm(x, axis=1, keepdims=True)


def von_mises_fisher_sample(rng: np.random.Generator, n: int, *, mean, kappa: float, radius: float = 1.0) -> np.ndarray:
    """Exact samples of the von Mises–Fisher law on S²_c (inverse CDF of w = μ·n), shape (n, 3)."""
    mu = np.asarray(mean, dtype=float)
    mu = mu / np.linalg.norm(mu)
    u = rng.random(n)
    if kappa == 0:
        w = 2 * u - 1
    else:
        w = 1.0 + np.log(u + (1.0 - u) * np.exp(-2.0 * kappa)) / kappa
    phi = 2 * np.pi * rng.random(n)
    s = np.sqrt(np.maximum(0.0, 1.0 - w * w))
    # orthonormal frame (e1, e2, mu)
    a = np.array([1.0, 0.0, 0.0]) if abs(mu[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(mu, a)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(mu, e1)
    return radius * (np.outer(s * np.cos(phi), e1) + np.outer(s * np.sin(phi), e2) + np.outer(w, mu))


@dataclass(frozen=True)
class VonMisesFisherInitial:
    """A picklable initial law for :func:`sample`: von Mises–Fisher on S²_c (``f(rng, n) -> (n, 3)``)."""

    mean: Sequence[float]
    kappa: float
    radius: float = 1.0

    def __call__(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return von_mises_fisher_sample(rng, n, mean=self.mean, kappa=self.kappa, radius=self.radius)


# -- accumulators -------------------------------------------------------------------------
class TimeAverage:
    """Per-particle time averages of features f(state) (n, F) over t ∈ [t_start, t_end].

    After the run: ``mean`` (F,) over particles of the time averages; ``cov`` (F, F) the
    covariance of that mean (the spread of the independent particles' averages / N, so the
    autocorrelation along each path is accounted for); ``effective_sample_size`` (F,) the
    number of independent draws the estimate is worth, Var(one draw) / Var(mean).
    """

    def __init__(self, features: Callable[[np.ndarray], np.ndarray], *, t_start: float = 0.0, name: str = "time-average") -> None:
        self.features = features
        self.t_start = float(t_start)
        self.name = name
        self._sum = None
        self._outer = None
        self._inst_sum = None
        self._inst_sq = None
        self._n_particles = 0
        self._n_obs = 0
        self._chunk_sum = None
        self._chunk_count = 0

    def start_chunk(self, n: int) -> None:
        self._chunk_sum = None
        self._chunk_count = 0

    def observe(self, states: np.ndarray, t: float) -> None:
        if t < self.t_start - 1e-12:
            return
        f = np.asarray(self.features(states), dtype=float)
        if f.ndim == 1:
            f = f[:, None]
        self._chunk_sum = f.copy() if self._chunk_sum is None else self._chunk_sum + f
        self._chunk_count += 1
        s, q = f.sum(axis=0), (f * f).sum(axis=0)
        self._inst_sum = s if self._inst_sum is None else self._inst_sum + s
        self._inst_sq = q if self._inst_sq is None else self._inst_sq + q
        self._n_obs += f.shape[0]

    def end_chunk(self) -> None:
        if self._chunk_sum is None:
            return
        a = self._chunk_sum / self._chunk_count
        self._sum = a.sum(axis=0) if self._sum is None else self._sum + a.sum(axis=0)
        o = a.T @ a
        self._outer = o if self._outer is None else self._outer + o
        self._n_particles += a.shape[0]

    def merge(self, other: "TimeAverage") -> None:
        for name in ("_sum", "_outer", "_inst_sum", "_inst_sq"):
            mine, theirs = getattr(self, name), getattr(other, name)
            if theirs is not None:
                setattr(self, name, theirs.copy() if mine is None else mine + theirs)
        self._n_particles += other._n_particles
        self._n_obs += other._n_obs

    @property
    def particles(self) -> int:
        return self._n_particles

    @property
    def mean(self) -> np.ndarray:
        return self._sum / self._n_particles

    @property
    def cov(self) -> np.ndarray:
        n = self._n_particles
        m = self.mean
        return (self._outer / n - np.outer(m, m)) * n / (n - 1) / n

    @property
    def effective_sample_size(self) -> np.ndarray:
        """Var of one instantaneous draw / Var of the time-averaged mean."""
        inst_mean = self._inst_sum / self._n_obs
        inst_var = self._inst_sq / self._n_obs - inst_mean**2
        return inst_var / np.maximum(np.diag(self.cov), 1e-300)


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


def _kernel_args(system):
    if isinstance(system, Model):
        coeffs = system.omega_coefficients()
        if coeffs is None:
            raise InvalidParameterError("the compiled sampler needs a quadratic Hamiltonian (QuadraticHamiltonian or rigid_body)")
        A, b, Km = (np.ascontiguousarray(a, dtype=float) for a in coeffs)
        return 3, (A, b, Km, np.ascontiguousarray(system.noise.vectors))
    if isinstance(system, HeavyTop):
        if system.sigma.shape[0] == 0:
            sig = np.zeros((0, 3))
        else:
            sig = np.ascontiguousarray(system.sigma)
        return 6, (
            np.ascontiguousarray(system.inverse_inertia),
            np.ascontiguousarray(system.mg * system.chi),
            float(system.theta),
            0 if system.casimir == "Pi.Gamma" else 1,
            sig,
            np.ascontiguousarray(system.eta),
        )
    raise InvalidTypeError(f"system must be a Model or a HeavyTop, got {system!r}")


def _check_initial(system, X: np.ndarray, n: int) -> np.ndarray:
    d = 3 if isinstance(system, Model) else 6
    X = np.asarray(X, dtype=float)
    if X.shape != (n, d):
        raise InvalidTypeError(f"initial states must have shape ({n}, {d}), got {X.shape}")
    if not np.all(np.isfinite(X)):
        bad = np.argwhere(~np.isfinite(X))[0][0]
        raise InvalidParameterError(f"initial state {bad} is not finite: {X[bad].tolist()}")
    if isinstance(system, Model):
        r = np.linalg.norm(X, axis=1)
        off = np.abs(r - system.casimir) > ORBIT_RTOL * system.casimir
        if np.any(off):
            i = int(np.argmax(off))
            raise InvalidParameterError(
                f"initial state {i} has |Pi| = {r[i]!r}, off the orbit |Pi| = c = {system.casimir} (relative tolerance {ORBIT_RTOL:g})"
            )
    return X


@dataclass(frozen=True)
class _UniformInitial:
    """Uniform on the orbit; heavy top: Γ uniform on the unit sphere and Π = Γ."""

    dim: int
    radius: float

    def __call__(self, rng, lo, hi):
        G = uniform_on_sphere(rng, hi - lo, self.radius)
        return G if self.dim == 3 else np.concatenate([G, G], axis=1)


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


def _run_streams(system, scheme_name, streams, *, n_total, seed, dt, seg_steps, seg_times, initial, keep_final, snapshot_idx, acc_factories):
    """Worker: run the given stream indices; returns (finals, snapshots, accumulators)."""
    scheme = get_sde_scheme(scheme_name)
    d, args = _kernel_args(system)
    kernel = scheme.so3_kernel if d == 3 else scheme.heavy_top_kernel
    accs = [f() for f in acc_factories]
    finals, snaps = {}, {i: {} for i in snapshot_idx}
    for s in streams:
        lo, hi = s * STREAM_SIZE, min(n_total, (s + 1) * STREAM_SIZE)
        rng = np.random.Generator(np.random.SFC64(np.random.SeedSequence(seed, spawn_key=(s,))))
        X = np.array(initial(rng, lo, hi), dtype=float, order="C", copy=True)  # the kernels work in place
        for a in accs:
            a.start_chunk(hi - lo)
            a.observe(X, 0.0)
        for k, (ns, t) in enumerate(zip(seg_steps, seg_times)):
            if ns > 0:
                kernel(X, ns, dt, *args, rng)
            for a in accs:
                a.observe(X, t)
            if k in snaps:
                snaps[k][s] = X.copy()
        for a in accs:
            a.end_chunk()
        if keep_final:
            finals[s] = X
    return finals, snaps, accs


def sample(
    system: Model | HeavyTop,
    *,
    particles: int,
    dt: float,
    t_end: float,
    seed: int,
    scheme: str = "lie-trotter",
    initial: np.ndarray | Callable[[np.random.Generator, int], np.ndarray] | str = "uniform",
    snapshot_times: Sequence[float] = (),
    record_every: int = 1,
    accumulators: Sequence[Callable[[], TimeAverage]] = (),
    keep_final: bool = True,
    block: int = 16,
    workers: int = 1,
    progress: bool | Callable[[int, int], None] = False,
) -> SampleResult:
    """Sample ``particles`` independent paths of the SDE of ``system`` up to ``t_end``.

    ``initial``: "uniform" (on the orbit; for the heavy top: Γ uniform on the unit sphere
    and Π = Γ, so Π·Γ = |Γ|² = 1), an array (N, d), or ``f(rng, n) -> (n, d)``.
    ``snapshot_times`` are rounded to whole steps.  ``accumulators`` are factories of
    :class:`TimeAverage`, observed every ``record_every`` steps.  ``block`` streams are run
    per batch and ``workers`` processes share the streams; the numbers do not depend on
    either.  Ctrl-C returns what finished (``interrupted=True``).
    """
    particles = integer("particles", particles, minimum=1)
    dt = real("dt", dt, minimum=0.0, strict=True)
    t_end = real("t_end", t_end, minimum=0.0, strict=True)
    record_every = integer("record_every", record_every, minimum=1)
    block = integer("block", block, minimum=1)
    workers = integer("workers", workers, minimum=1)
    seed = integer("seed", seed, minimum=0)
    get_sde_scheme(scheme)
    d, _ = _kernel_args(system)
    nsteps = max(1, int(round(t_end / dt)))
    if abs(nsteps * dt - t_end) > 1e-9 * t_end:
        raise InvalidParameterError(f"t_end = {t_end} is not a whole number of steps dt = {dt}")
    snap_steps = sorted({int(round(float(t) / dt)) for t in snapshot_times})
    for t, k in zip(sorted(snapshot_times), snap_steps):
        if not (0 < k <= nsteps):
            raise InvalidParameterError(f"snapshot time {t} is outside (0, t_end = {t_end}]")
    records = set(range(record_every, nsteps + 1, record_every)) if accumulators else set()
    marks = sorted(records | set(snap_steps) | {nsteps})
    seg_steps = np.diff([0] + marks).tolist()
    seg_times = [round(m * dt, 12) for m in marks]  # snapshot keys: whole steps, round-off removed
    snapshot_idx = [marks.index(k) for k in snap_steps]

    if isinstance(initial, str):
        if initial != "uniform":
            raise InvalidParameterError(f"initial must be 'uniform', an array or a callable, got {initial!r}")
        init = _UniformInitial(d, system.casimir if d == 3 else 1.0)
    elif callable(initial):
        init = _FunctionInitial(system, initial)
    else:
        init = _ArrayInitial(_check_initial(system, initial, particles))

    n_streams = (particles + STREAM_SIZE - 1) // STREAM_SIZE
    batches = [list(range(b, min(n_streams, b + block))) for b in range(0, n_streams, block)]
    run = partial(_run_streams, system, scheme, n_total=particles, seed=int(seed), dt=dt, seg_steps=seg_steps, seg_times=seg_times,
                  initial=init, keep_final=keep_final, snapshot_idx=snapshot_idx, acc_factories=tuple(accumulators))
    finals, snaps, accs_total = {}, {i: {} for i in snapshot_idx}, [f() for f in accumulators]
    done_streams: list[int] = []
    interrupted = False
    t0 = time.perf_counter()

    def absorb(res, streams):
        f, s, a = res
        finals.update(f)
        for k in s:
            snaps[k].update(s[k])
        for mine, theirs in zip(accs_total, a):
            mine.merge(theirs)
        done_streams.extend(streams)
        if progress:
            done = min(particles, len(done_streams) * STREAM_SIZE)
            if callable(progress):
                progress(done, particles)
            else:
                print(f"\rsampled {done}/{particles} particles", end="", file=sys.stderr, flush=True)

    try:
        if workers == 1 or len(batches) == 1:
            for b in batches:
                absorb(run(b), b)
        else:
            with ProcessPoolExecutor(max_workers=workers) as ex:
                futs = [(ex.submit(run, b), b) for b in batches]
                for fut, b in futs:
                    absorb(fut.result(), b)
    except KeyboardInterrupt:
        interrupted = True
    if progress is True:
        print(file=sys.stderr)
    wall = time.perf_counter() - t0
    # batches are absorbed in order, so the finished streams are always a prefix 0, 1, …, k-1:
    # an interrupted result is the first k streams of the full run
    keep = done_streams
    n_done = min(particles, len(keep) * STREAM_SIZE)
    final = np.concatenate([finals[s] for s in keep]) if keep_final and keep else (None if not keep_final else np.zeros((0, d)))
    snapshots = {seg_times[k]: np.concatenate([snaps[k][s] for s in keep]) if keep else np.zeros((0, d)) for k in snapshot_idx}
    ps = n_done * nsteps / wall if wall > 0 else math.inf
    msg = f"{n_done} particles x {nsteps} steps of {scheme} (dt = {dt:g})" + (" — interrupted, finished streams kept" if interrupted else "")
    return SampleResult(
        final=final,
        snapshots=snapshots,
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
    )
