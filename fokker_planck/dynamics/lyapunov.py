"""Lyapunov exponents of the sampler's schemes, and the exact sum of the exponents (docs/maths.md §13).

**Exponents of a scheme.**  Each particle carries, besides its state Π, a basis of the tangent
space of its orbit at Π (two vectors on S²_c), advanced by the exact derivative of the scheme's
one-step map with the same noise increments (:mod:`fokker_planck.dynamics.tangent_kernels`).  Every
``reorthonormalise_every`` steps the basis is re-orthonormalised by Gram–Schmidt (QR) and the
logarithms of the diagonal of R are accumulated; after the burn-in (time discarded: the
tangent vectors align with the Oseledets flag and the law of Π relaxes), the per-particle
finite-time exponents are

    λ_j(particle) = (1/(t_end - burn_in)) Σ log R_jj,     λ₁ ≥ λ₂ asymptotically.

They are the exponents of the *scheme*, which converge to those of the SDE as dt → 0 with the
scheme's weak order (the exponents are stationary averages of the tangent process), so every
result carries its dt.  Particles are independent, so the mean over particles has the
standard error std/√N (the central limit theorem over particles; each particle's estimate has
its own path-wise autocorrelation built in).  The finite-time bias is O(1/(t_end - burn_in)).

Reproducibility: as in :func:`fokker_planck.sampling.sde.sample` — streams of
:data:`~fokker_planck.sampling.sde.STREAM_SIZE` particles, stream s drawing from
``Generator(SFC64(SeedSequence(seed, spawn_key=(s,))))``, the initial states drawn first, the
normals in the sampler's order; the base path is the one ``sample`` produces for the same
seed, scheme and dt, to the bit.  The initial tangent basis is a function of Π (no draws).

**The exact sum.**  For a Stratonovich flow dΠ = b dt + Σ_i a_i ∘ dW_i on the orbit,
d log det DΦ_t = div_S b dt + Σ_i div_S a_i ∘ dW_i, and the noise fields a_i = Π × σ_i are
divergence-free (Killing fields), so by ergodicity

    λ₁ + λ₂ = E∞[div_S b],    b = ω(Π) × Π,    div_S b = -tr([Π]_× Dω(Π)),

with Dω(Π) = -A + K(g_× - [Π]_× A), g = AΠ + b (ω = -g + K(g × Π), [v]_× w = v × w).  Closed
forms, h = ½Π·AΠ + b·Π on S²_c:

* Casimir bracket (K = θ𝟙):   Σλ = -θ (c² tr A - 6 E∞h + 4 b·E∞Π);
  for the rigid body (A = I⁻¹, b = 0)  Σλ = -θ (c² tr I⁻¹ - 6 E∞h).
* Noise-matched (K = θS):      Σλ = -θ E∞[Σ_i L_i² h] = -θ E∞[½ Π·MΠ + ((S - tr S 𝟙) b)·Π],
  M = Σ_i [Σ_i×, [Σ_i×, A]], Σ_i× = [σ_i]_×; isotropic S = σ²𝟙 gives the Casimir formula with θσ².

:func:`exponent_sum_prediction` computes E∞[div_S b] from the spectral steady state.  The
identity holds for the SDE; a scheme's sum differs from it by its dt bias.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from fokker_planck.checks import integer, real
from fokker_planck.errors import InvalidParameterError, InvalidTypeError, SolverError
from fokker_planck.systems.model import HeavyTop, Model
from fokker_planck.schema import DEFAULT_SDE_SCHEME
from fokker_planck.systems.registry import system_kind

__all__ = [
    "LyapunovResult",
    "lyapunov_exponents",
    "combine_lyapunov_results",
    "ExponentSumPrediction",
    "exponent_sum_prediction",
    "drift_divergence",
    "ExponentSumComparison",
    "compare_exponent_sum",
    "tangent_basis",
    "heavy_top_tangent_basis",
    "heavy_top_log_liouville_density",
    "DEFAULT_REORTHONORMALISE_EVERY",
]

#: steps between Gram–Schmidt re-orthonormalisations by default: growth and alignment over 10
#: steps stay far from overflow and from losing the second vector to round-off for any step
#: the drift limits allow (|λ| dt ≤ 2 per step)
DEFAULT_REORTHONORMALISE_EVERY = 10
#: a throughput the tangent kernels beat on one core (particle-steps/s): the run-time estimate
NOMINAL_TANGENT_THROUGHPUT = 5e6
#: target wall time of one compiled call (as the sampler's), so Ctrl-C and finiteness are checked
CHUNK_SECONDS = 0.1


@dataclass(frozen=True)
class LyapunovResult:
    """The outcome of :func:`lyapunov_exponents`.

    ``exponents`` (q,) the mean over particles of the finite-time exponents in Gram–Schmidt order,
    which is largest first once the window is long enough (the message says when it is not yet)
    (q = the orbit's dimension); ``standard_errors`` (q,) their CLT standard errors over
    particles; ``per_particle`` (N, q); ``sum`` and ``sum_standard_error`` of λ₁ + … + λ_q (per
    particle, then averaged); the run: ``burn_in`` (discarded time), ``t_end``, ``dt``,
    ``steps``, ``reorthonormalise_every``, ``scheme``, ``seed``, ``particles`` (of the case; N is
    fewer when only some ``streams`` ran); ``final`` (N, d) the final states when kept (None
    otherwise); ``streams`` the stream indices whose particles these are, in order.
    """

    exponents: np.ndarray
    standard_errors: np.ndarray
    per_particle: np.ndarray = field(repr=False)
    sum: float
    sum_standard_error: float
    burn_in: float
    t_end: float
    dt: float
    steps: int
    reorthonormalise_every: int
    scheme: str
    seed: int
    particles: int
    wall_time_s: float
    particle_steps_per_s: float
    message: str
    final: np.ndarray | None = field(default=None, repr=False)
    streams: tuple[int, ...] = ()

    @property
    def top(self) -> float:
        """λ₁, the top exponent."""
        return float(self.exponents[0])


def tangent_basis(P: np.ndarray) -> np.ndarray:
    """An orthonormal basis (u, w) of the tangent plane of S²_c at each Π, shape (n, 2, 3) for P (n, 3):
    u = n × e_k/|n × e_k| with e_k the axis least aligned with n = Π/|Π|, w = n × u."""
    P = np.asarray(P, dtype=float)
    n = P / np.linalg.norm(P, axis=1, keepdims=True)
    k = np.argmin(np.abs(n), axis=1)
    e = np.zeros_like(n)
    e[np.arange(n.shape[0]), k] = 1.0
    u = np.cross(n, e)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return np.ascontiguousarray(np.stack([u, np.cross(n, u)], axis=1))


def heavy_top_tangent_basis(X: np.ndarray) -> np.ndarray:
    """An orthonormal basis (in R⁶) of the tangent space of the heavy top's orbit {|Γ|², Π·Γ fixed} at
    each X = (Π, Γ), shape (n, 4, 6) for X (n, 6): the eigenvectors of eigenvalue 1 of the projector
    on the complement of the normals (0, Γ) and (Γ, Π)."""
    X = np.asarray(X, dtype=float)
    N = np.stack([np.concatenate([np.zeros_like(X[:, 3:]), X[:, 3:]], 1), np.concatenate([X[:, 3:], X[:, :3]], 1)], 2)  # (n, 6, 2)
    Q, _ = np.linalg.qr(N)
    Pr = np.eye(6) - Q @ np.swapaxes(Q, 1, 2)
    _, vecs = np.linalg.eigh(Pr)
    return np.ascontiguousarray(np.swapaxes(vecs[:, :, 2:], 1, 2))


def heavy_top_log_liouville_density(X: np.ndarray) -> np.ndarray:
    """log |Pf ω(e_i, e_j)| at states X (n, 6) of the heavy top, shape (n,): the Liouville volume of the
    Euclidean-orthonormal tangent basis e of :func:`heavy_top_tangent_basis`, ω the orbit's KKS form
    ω(Lζ₁, Lζ₂) = Π·(ξ₁ × ξ₂) + Γ·(ξ₁ × u₂ - ξ₂ × u₁), Lζ = (ξ × Π + u × Γ, ξ × Γ), ζ = (ξ, u).

    The exponents are measured with the Euclidean metric; along a path the log-det growth is
    ∫ div b dt + f(X_start) - f(X_end) with this f (docs/maths.md §13.4)."""
    X = np.asarray(X, dtype=float)
    P, G = X[:, :3], X[:, 3:]
    L = np.zeros((X.shape[0], 6, 6))
    L[:, :3, :3] = -_cross_matrix(P)
    L[:, :3, 3:] = -_cross_matrix(G)
    L[:, 3:, :3] = -_cross_matrix(G)
    E = heavy_top_tangent_basis(X)
    Z = np.einsum("nab,njb->nja", np.linalg.pinv(L), E)  # preimages ζ_j = (ξ_j, u_j) of the basis (n, 4, 6)
    xi, u = Z[..., :3], Z[..., 3:]
    om = (np.einsum("nc,nijc->nij", P, np.cross(xi[:, :, None], xi[:, None, :]))
          + np.einsum("nc,nijc->nij", G, np.cross(xi[:, :, None], u[:, None, :]) - np.cross(xi[:, None, :], u[:, :, None])))
    return np.log(np.abs(om[:, 0, 1] * om[:, 2, 3] - om[:, 0, 2] * om[:, 1, 3] + om[:, 0, 3] * om[:, 1, 2]))


def _tangent_setup(system):
    """(kind, orbit dimension, initial tangent basis function) of ``system``."""
    kind = system_kind(system)
    if not kind.tangent_kernels:
        raise InvalidTypeError(f"Lyapunov exponents are not implemented for the {kind.name} system (no tangent kernels)")
    if kind.name == "so3":
        return kind, 2, tangent_basis
    if kind.name == "heavy-top":
        return kind, 4, heavy_top_tangent_basis
    raise InvalidTypeError(f"no tangent basis for the {kind.name} system")


def lyapunov_exponents(
    system: Model | HeavyTop,
    *,
    particles: int,
    dt: float,
    t_end: float,
    burn_in: float,
    seed: int,
    scheme: str = DEFAULT_SDE_SCHEME,
    reorthonormalise_every: int = DEFAULT_REORTHONORMALISE_EVERY,
    initial: np.ndarray | Callable[[np.random.Generator, int], np.ndarray] | str = "uniform",
    keep_final: bool = False,
    streams: Sequence[int] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> LyapunovResult:
    """The Lyapunov exponents of ``scheme`` for ``system`` (module docstring).

    ``burn_in`` (≥ 0, < t_end, a whole number of steps) is run but not counted;
    ``initial`` as for :func:`fokker_planck.sampling.sde.sample` ("uniform", an array (N, d) or
    ``f(rng, n)``).  The step is checked against the drift's limits as the sampler checks it.
    ``streams``: run only these stream indices (of :data:`~fokker_planck.sampling.sde.STREAM_SIZE` particles
    each; default all), for splitting a large ensemble over workers — the per-particle numbers
    are those of the full run, and :func:`combine_lyapunov_results` joins the parts.
    ``progress(done, particles)`` is called after each stream.
    """
    from fokker_planck.sampling import sde

    particles = integer("particles", particles, minimum=2)
    dt = real("dt", dt, minimum=0.0, strict=True)
    t_end = real("t_end", t_end, minimum=0.0, strict=True)
    burn_in = real("burn_in", burn_in, minimum=0.0)
    seed = integer("seed", seed, minimum=0)
    every = integer("reorthonormalise_every", reorthonormalise_every, minimum=1)
    sch = sde.get_sde_scheme(scheme)
    kind, q, basis = _tangent_setup(system)
    if scheme not in kind.tangent_kernels:
        raise InvalidParameterError(f"no tangent kernel of scheme {scheme!r} for the {kind.name} system; expected one of {', '.join(sorted(kind.tangent_kernels))}")
    if not burn_in < t_end:
        raise InvalidParameterError(f"burn_in = {burn_in:g} must be less than t_end = {t_end:g}: nothing would be accumulated")
    ratio = t_end / dt
    if not ratio <= 2.0**53:
        raise InvalidParameterError(f"t_end / dt = {ratio:.3g} steps, beyond the 2^53 steps that can be counted")
    nsteps = int(round(ratio))
    if nsteps < 1 or abs(nsteps * dt - t_end) > 1e-9 * t_end:
        raise InvalidParameterError(f"t_end = {t_end} is not a whole number of steps dt = {dt}")
    nburn = int(round(burn_in / dt))
    if abs(nburn * dt - burn_in) > 1e-9 * max(burn_in, dt):
        raise InvalidParameterError(f"burn_in = {burn_in} is not a whole number of steps dt = {dt}")

    if isinstance(initial, str):
        if initial != "uniform":
            raise InvalidParameterError(f"initial must be 'uniform', an array or a callable, got {initial!r}")
        init = sde._UniformInitial(system.orbit)
    elif callable(initial):
        init = sde._FunctionInitial(system, initial)
    else:
        init = sde._ArrayInitial(sde._check_initial(system, initial, particles))
    monitor = None
    if kind.state_scaled_rates:  # the heavy top: the rates at the scales of the initial states (as sample), checked again along the run
        X0 = init.states if isinstance(init, sde._ArrayInitial) else init(np.random.Generator(np.random.SFC64(np.random.SeedSequence(seed, spawn_key=(0,)))), 0, min(particles, sde.STREAM_SIZE))
        rates = sde.drift_rates(system, momentum=float(np.max(np.linalg.norm(X0[:, :3], axis=1))), gamma=float(np.max(np.linalg.norm(X0[:, 3:], axis=1))))
        monitor = sde._GrowthMonitor(system, scheme, dt, t_end)
    else:
        rates = sde.drift_rates(system)
    rates.check(dt, sch, t_end)

    seconds = particles * nsteps / NOMINAL_TANGENT_THROUGHPUT
    if seconds > sde.MAX_RUN_SECONDS:
        raise InvalidParameterError(
            f"particles x steps = {particles} x {nsteps} would take about {seconds:.3g} s at {NOMINAL_TANGENT_THROUGHPUT:.0e} particle-steps/s, "
            f"beyond the limit of {sde.MAX_RUN_SECONDS:g} s; expected fewer particles or a larger dt")
    kernel = _resolve_tangent_kernel(kind, scheme)
    args = kind.sampler_arguments(system)
    n_streams = (particles + sde.STREAM_SIZE - 1) // sde.STREAM_SIZE
    if streams is None:
        todo = tuple(range(n_streams))
    else:
        todo = tuple(sorted({integer("stream", st, minimum=0) for st in streams}))
        if not todo or todo[-1] >= n_streams:
            raise InvalidParameterError(f"streams must be a non-empty set of indices in [0, {n_streams}) for {particles} particles "
                                        f"({sde.STREAM_SIZE} per stream), got {list(streams)!r}")
    logs_parts, final_parts = [], []
    done = 0
    t0 = time.perf_counter()
    for s in todo:
        lo, hi = s * sde.STREAM_SIZE, min(particles, (s + 1) * sde.STREAM_SIZE)
        rng = np.random.Generator(np.random.SFC64(np.random.SeedSequence(seed, spawn_key=(s,))))
        X = np.array(init(rng, lo, hi), dtype=float, order="C", copy=True)
        T = basis(X)
        logs = np.zeros((hi - lo, q))
        chunk = max(every, (sde.FIRST_CHUNK_PARTICLE_STEPS // (hi - lo)) // every * every)
        step = 0
        for phase_end in (nburn, nsteps):
            if phase_end == nsteps:
                logs[:] = 0.0  # the burn-in's growth is discarded; the basis is orthonormal here
            while step < phase_end:
                target = min(phase_end, max((step + chunk) // every * every, step + 1))
                tc = time.perf_counter()
                kernel(X, T, logs, target - step, step, every, target == phase_end, dt, *args, rng)
                elapsed = time.perf_counter() - tc
                if not (np.isfinite(X).all() and np.isfinite(T).all() and np.isfinite(logs).all()):
                    raise SolverError(
                        f"a state or tangent vector of stream {s} is not finite after step {target} (t = {target * dt:g}) "
                        f"with dt = {dt:g}; try a smaller dt or a smaller reorthonormalise_every (now {every})"
                    )
                if monitor is not None:
                    monitor(X, target)
                if target - step == chunk:
                    chunk = max(every, int(chunk * CHUNK_SECONDS / max(elapsed, 1e-9)) // every * every)
                step = target
        logs_parts.append(logs)
        if keep_final:
            final_parts.append(X)
        done += hi - lo
        if progress is not None:
            progress(done, particles)
    wall = time.perf_counter() - t0
    lam = np.concatenate(logs_parts) / ((nsteps - nburn) * dt)
    return _result(lam, burn_in=nburn * dt, t_end=nsteps * dt, dt=dt, steps=nsteps, every=every, scheme=scheme, seed=seed,
                   particles=particles, streams=todo, wall=wall, final=np.concatenate(final_parts) if keep_final else None)


def _result(lam, *, burn_in, t_end, dt, steps, every, scheme, seed, particles, streams, wall, final) -> LyapunovResult:
    """The statistics of per-particle exponents lam (N, q) as a :class:`LyapunovResult`."""
    from fokker_planck.sampling.sde import get_sde_scheme

    n = lam.shape[0]
    if n < 2:
        raise InvalidParameterError(f"the error bars need at least 2 particles, got {n}")
    total = lam.sum(axis=1)
    t_acc = t_end - burn_in
    part = "" if n == particles else f" (streams {_ranges(streams)} of the {particles})"
    mean, se = lam.mean(axis=0), lam.std(axis=0, ddof=1) / math.sqrt(n)
    unordered = np.any(np.diff(mean) > 2 * np.hypot(se[1:], se[:-1]))
    warn = "; NOT YET ORDERED (an exponent exceeds the one before it by 2 standard errors): use a longer window" if unordered else ""
    msg = (f"{n} particles{part} x {steps} steps of {scheme} (dt = {dt:g}), burn-in {burn_in:g} discarded, exponents averaged "
           f"over t in [{burn_in:g}, {t_end:g}] (finite-time bias O(1/{t_acc:g})); Gram-Schmidt every {every} steps; "
           f"error bars: CLT over particles; these are the exponents of the scheme (bias O(dt^{get_sde_scheme(scheme).weak_order}) from the SDE's)"
           + warn)
    return LyapunovResult(
        exponents=mean, standard_errors=se, per_particle=lam, sum=float(total.mean()),
        sum_standard_error=float(total.std(ddof=1) / math.sqrt(n)), burn_in=burn_in, t_end=t_end, dt=dt, steps=steps,
        reorthonormalise_every=every, scheme=scheme, seed=seed, particles=particles, wall_time_s=wall,
        particle_steps_per_s=n * steps / wall if wall > 0 else math.inf, message=msg, final=final, streams=tuple(streams),
    )


def _ranges(ix) -> str:
    ix = list(ix)
    return f"{ix[0]}" if len(ix) == 1 else f"{ix[0]}-{ix[-1]}" if ix == list(range(ix[0], ix[-1] + 1)) else ",".join(map(str, ix))


def combine_lyapunov_results(results: Sequence[LyapunovResult]) -> LyapunovResult:
    """One result from runs of disjoint streams of the same case (``lyapunov_exponents(..., streams=...)``
    on several workers): the per-particle exponents in stream order, so the numbers are those of one
    run over the union of the streams, to the bit.  Wall time: the sum of the runs'."""
    results = list(results)
    if not results or not all(isinstance(r, LyapunovResult) for r in results):
        raise InvalidTypeError("results must be a non-empty sequence of LyapunovResult")
    keys = ("burn_in", "t_end", "dt", "steps", "reorthonormalise_every", "scheme", "seed", "particles")
    first = results[0]
    for r in results[1:]:
        bad = [k for k in keys if getattr(r, k) != getattr(first, k)]
        if bad:
            raise InvalidParameterError(f"results of different runs cannot be combined: they differ in {', '.join(bad)}")
    streams = [s for r in results for s in r.streams]
    if len(set(streams)) != len(streams):
        raise InvalidParameterError(f"results overlap in streams {sorted(s for s in set(streams) if streams.count(s) > 1)}")
    order = sorted(range(len(results)), key=lambda i: results[i].streams[0])
    lam = np.concatenate([results[i].per_particle for i in order])
    final = None
    if all(r.final is not None for r in results):
        final = np.concatenate([results[i].final for i in order])
    return _result(lam, burn_in=first.burn_in, t_end=first.t_end, dt=first.dt, steps=first.steps, every=first.reorthonormalise_every,
                   scheme=first.scheme, seed=first.seed, particles=first.particles, streams=sorted(streams),
                   wall=sum(r.wall_time_s for r in results), final=final)


def _resolve_tangent_kernel(kind, scheme: str):
    from fokker_planck.systems.registry import resolve

    return resolve(kind.tangent_kernels[scheme])


# -- the exact sum ----------------------------------------------------------------------------
def _cross_matrix(v: np.ndarray) -> np.ndarray:
    """[v]_× (..., 3, 3) with [v]_× w = v × w."""
    z = np.zeros(v.shape[:-1])
    return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1), np.stack([v[..., 2], z, -v[..., 0]], -1),
                     np.stack([-v[..., 1], v[..., 0], z], -1)], -2)


def drift_divergence(model: Model | HeavyTop, Pi: np.ndarray) -> np.ndarray:
    """The divergence on the orbit of the drift b at states Pi (..., d), shape (...).

    so(3), b = ω(Π) × Π: -tr([Π]_× Dω(Π)), Dω = -A + K(g_× - [Π]_× A), g = AΠ + b (module docstring).
    Heavy top (states (Π, Γ)): the trace of Db in R⁶, equal to the divergence on the orbit for the
    Liouville measure (docs/maths.md §13.4): θ(Γ·AΓ - |Γ|² tr A) for the "Gamma^2" bracket, plus
    θ(3Π·AΠ - |Π|² tr A + 2mg Γ·χ) for "Pi.Gamma" (A = I⁻¹).
    """
    from fokker_planck.systems.registry import resolve, system_kind

    kind = system_kind(model)
    if not kind.drift_divergence:
        raise InvalidTypeError(f"the divergence of the drift is implemented for the so(3) and heavy-top systems, not {kind.name}")
    return resolve(kind.drift_divergence)(model, Pi)


def heavy_top_drift_divergence(model: HeavyTop, Pi: np.ndarray) -> np.ndarray:
    """:func:`drift_divergence` of the heavy top (states (Π, Γ), (..., 6))."""
    X = np.asarray(Pi, dtype=float)
    P, G = X[..., :3], X[..., 3:]
    a = 1.0 / model.inertia
    tr = float(np.sum(a))
    out = np.sum(a * G * G, axis=-1) - np.sum(G * G, axis=-1) * tr
    if model.casimir == "Pi.Gamma":
        out = out + 3 * np.sum(a * P * P, axis=-1) - np.sum(P * P, axis=-1) * tr + 2 * model.mg * G @ model.chi
    return model.theta * out


def so3_drift_divergence(model: Model, Pi: np.ndarray) -> np.ndarray:
    """:func:`drift_divergence` of an so(3) model (states (..., 3))."""
    coeffs = model.omega_coefficients()
    if coeffs is None:
        raise InvalidParameterError("the divergence of the drift is implemented for quadratic Hamiltonians (QuadraticHamiltonian or rigid_body)")
    A, b, K = coeffs
    Pi = np.asarray(Pi, dtype=float)
    g = Pi @ A + b
    Px = _cross_matrix(Pi)
    Domega = -A + K @ (_cross_matrix(g) - Px @ A)
    return -np.trace(Px @ Domega, axis1=-2, axis2=-1)


@dataclass(frozen=True)
class ExponentSumPrediction:
    """The exponent sum of the SDE, E∞[div_S b], from the spectral steady state at degree ``lmax``.

    ``error``: |value(lmax) - value(lmax_check)| with ``lmax_check`` < lmax (under spectral
    convergence an upper bound of the error at lmax), or the solver's tolerance if larger;
    ``mean_energy`` E∞h; ``converged``: the steady state at ``lmax`` converged to the solver's
    tolerance (both solves' messages in ``message``)."""

    value: float
    error: float
    mean_energy: float
    lmax: int
    lmax_check: int
    converged: bool
    message: str


def exponent_sum_prediction(model: Model, *, lmax: int = 32, lmax_check: int | None = None, tol: float = 1e-10) -> ExponentSumPrediction:
    """λ₁ + λ₂ = E∞[div_S b] of the SDE of ``model`` from the steady state of the Fokker–Planck
    solver at degree ``lmax`` (checked against ``lmax_check``, default ⌈3 lmax / 4⌉).

    The invariant law must be unique (noise of rank ≥ 2; SolverError otherwise, from the solver).
    """
    from fokker_planck.spectral.sphere.problem import FokkerPlanckProblem

    if not isinstance(model, Model):
        raise InvalidTypeError(f"model must be a Model (so(3), on a sphere: the prediction needs its spectral "
                               f"steady state), got {type(model).__name__}")
    lmax = integer("lmax", lmax, minimum=4)
    lmax_check = math.ceil(0.75 * lmax) if lmax_check is None else integer("lmax_check", lmax_check, minimum=2)
    if lmax_check >= lmax:
        raise InvalidParameterError(f"lmax_check = {lmax_check} must be below lmax = {lmax}")
    drift_divergence(model, np.array([0.0, 0.0, model.radius]))  # refuses a non-quadratic h early
    vals, energies, msgs, ok = [], [], [], None
    for L in (lmax, lmax_check):
        prob = FokkerPlanckProblem(model, lmax=L, tol=tol)
        ss = prob.steady_state()
        basis = prob.basis
        wP = basis.weights * basis.grid_values(ss.coefficients)
        pts = basis.points
        vals.append(float(np.sum(wP * drift_divergence(model, pts))))
        energies.append(float(np.sum(wP * model.hamiltonian.value(pts))))
        ok = ss.converged if ok is None else ok  # the check's degree need not be resolved to tol: it bounds the error
        msgs.append(f"lmax {L}: {ss.message}")
    err = max(abs(vals[0] - vals[1]), tol * max(1.0, abs(vals[0])))
    return ExponentSumPrediction(value=vals[0], error=err, mean_energy=energies[0], lmax=lmax, lmax_check=lmax_check,
                                 converged=ok, message="; ".join(msgs))


@dataclass(frozen=True)
class ExponentSumComparison:
    """The sampler's exponent sum against a prediction: z = (sampled - predicted)/√(se² + err²),
    the two-sided normal p-value, and ``agrees`` = |z| ≤ ``bound``."""

    sampled: float
    standard_error: float
    predicted: float
    prediction_error: float
    z: float
    p_value: float
    bound: float
    agrees: bool
    message: str


def compare_exponent_sum(result: LyapunovResult, predicted: float | ExponentSumPrediction, *, prediction_error: float = 0.0,
                         bound: float = 4.0) -> ExponentSumComparison:
    """Hypothesis test of "the scheme's exponent sum equals the prediction" at |z| ≤ ``bound``.

    The scheme's dt bias is not in the error bar: choose dt so that it is below the standard error
    (or compare at several dt)."""
    if isinstance(predicted, ExponentSumPrediction):
        prediction_error = predicted.error
        predicted = predicted.value
    predicted = real("predicted", predicted)
    prediction_error = real("prediction_error", prediction_error, minimum=0.0)
    bound = real("bound", bound, minimum=0.0, strict=True)
    scale = math.hypot(result.sum_standard_error, prediction_error)
    z = (result.sum - predicted) / scale if scale > 0 else (0.0 if result.sum == predicted else math.inf)
    p = math.erfc(abs(z) / math.sqrt(2.0))
    agrees = abs(z) <= bound
    return ExponentSumComparison(
        sampled=result.sum, standard_error=result.sum_standard_error, predicted=predicted, prediction_error=prediction_error,
        z=z, p_value=p, bound=bound, agrees=agrees,
        message=f"sum {result.sum:.6g} ± {result.sum_standard_error:.2g} (dt = {result.dt:g}, {result.scheme}) vs predicted "
                f"{predicted:.6g} ± {prediction_error:.2g}: z = {z:.2f}, p = {p:.3g} ({'agrees' if agrees else 'disagrees'} at |z| <= {bound:g})",
    )
