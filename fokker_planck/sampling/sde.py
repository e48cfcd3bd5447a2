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
from fokker_planck.systems.model import HeavyTop, Model
from fokker_planck.schema import DEFAULT_SDE_SCHEME
from fokker_planck.geometry.orbits import ORBIT_RTOL as _ORBIT_RTOL
from fokker_planck.geometry.orbits import Sphere
from fokker_planck.systems.registry import system_kind
from fokker_planck.resources import available_memory_bytes, format_bytes, usable_cores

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
    "DriftRates",
    "drift_rates",
    "PRECESSION_STEP_MAX",
    "CHUNK_SECONDS",
    "PeriodicDrive",
    "HarmonicAverage",
    "DRIVE_STEP_MAX",
]

#: particles per random stream (fixed: changing it changes the numbers drawn)
STREAM_SIZE = 4096
#: off-orbit tolerance for user initial states, relative to the radius
ORBIT_RTOL = _ORBIT_RTOL
#: largest dt·(precession rate) accepted: a drift rotation of at most 2 atan(1) = 90° per step
PRECESSION_STEP_MAX = 2.0
#: largest DriftRates.balance accepted, by weak order: where the invariant law's bias reaches
#: about 5 % (Lie–Trotter: 6 % at dt·|∇h| = 2 with σ = 0.5; Strang: 0.4 % there, and the
#: balance scales the bias from one noise level to another)
NOISE_BALANCE_MAX = {1: 6.7, 2: 200.0}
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


@dataclass(frozen=True)
class SDEScheme:
    """A split-step scheme.  ``max_relaxation_step`` is the largest dt·λ accepted, λ the
    relaxation rate of the dissipation (:class:`DriftRates`).

    Its drift step is explicit: near the energy minimum it multiplies a deviation by
    1 - λdt (Lie–Euler) or by 1 - λh + (λh)²/2 per half step h = dt/2 (midpoint), so it is
    stable for λdt < 2 (Lie–Trotter) and λdt < 4 (Strang); beyond it the mass is thrown
    off the minimum (θ = 1000, dt = 0.1: λdt = 67 puts it on the wrong axis).  The limits
    are set by accuracy, from the bias of the invariant mean energy above its minimum,
    ⟨h⟩ - h_min, against the exact Gibbs value (rigid body I = (1, 2, 3), c = 1, θ = 1000,
    β = 4 and 8000, 8192 particles, time averages; relative bias):

        λdt           0.05    0.1     0.2     0.5     1.0    2.0    3.0
        lie-trotter   +1.4%   +2.9%   +5.6%   +13%    +21%   +26%   +26%    (β = 4)
                      +1.8%   +3.4%   +6.9%   +20%    +57%   ×25    ×880    (β = 8000)
        strang        -0.04%  -0.1%   -0.2%   -1.6%   -5.9%  -19%   -34%    (β = 4)
                      -0.05%  -0.08%  -0.3%   -1.4%   -4.2%  +1.9%  +84%    (β = 8000)

    so the limits are where that bias reaches about 5 %: λdt ≤ 0.15 (Lie–Trotter) and
    λdt ≤ 1 (Strang).
    """

    name: str
    weak_order: int
    citation: str
    summary: str
    max_relaxation_step: float

    def kernel(self, system) -> Callable:
        """The compiled kernel of this scheme for ``system`` (from :data:`fokker_planck.systems.registry.SYSTEMS`;
        the first call imports the kernels' module, numba)."""
        return system_kind(system).kernel(self.name)


SDE_SCHEMES: dict[str, SDEScheme] = {
    s.name: s
    for s in (
        SDEScheme(
            name="lie-trotter",
            weak_order=1,
            citation="H. F. Trotter, Proc. AMS 10 (1959) 545; the paper's split step (appendix 'Numerical scheme')",
            summary="Lie-Euler drift rotation (Cayley), then the noise rotation exp(-(sum_i sigma_i dW_i)^)",
            max_relaxation_step=0.15,
        ),
        SDEScheme(
            name="strang",
            weak_order=2,
            citation="G. Strang, SIAM J. Numer. Anal. 5 (1968) 506; S. Ninomiya, N. Victoir, Appl. Math. Finance 15 (2008) 107; "
            "O. Rodrigues, J. Math. Pures Appl. 5 (1840) 380 (the exact single-axis rotations)",
            summary="half drift (Lie midpoint), exact single-axis noise rotations (Rodrigues) in random order, half drift; "
            "vectorised over blocks of particles, random numbers drawn per particle in step order",
            max_relaxation_step=1.0,
        ),
    )
}


def get_sde_scheme(name: str) -> SDEScheme:
    """The SDE scheme registered as ``name`` in :data:`SDE_SCHEMES`, or an InvalidParameterError listing the valid names."""
    try:
        return SDE_SCHEMES[name]
    except (KeyError, TypeError):
        raise InvalidParameterError(f"unknown SDE scheme {name!r}; valid schemes: {', '.join(sorted(SDE_SCHEMES))}") from None


# -- the step the drift allows -------------------------------------------------------------
@dataclass(frozen=True)
class DriftRates:
    """Rates (1/time) of the deterministic drift ω(Π) × Π, which bound the explicit drift step.

    ``relaxation`` λ: the largest relaxation rate of the dissipation at the energy minimum.
    Linearising the dissipative drift (K(g × Π)) × Π at a minimum Π*, where g = μΠ* and
    A - μ ⪰ 0, gives δ ↦ -(K((A - μ)δ × Π*)) × Π*, of norm ≤ |K| c² (a_max - μ), and
    a_min - μ ≤ |b|/c since |(A - μ)Π*| = |b|; so λ ≤ |K| (c² (a_max - a_min) + c|b|), with
    K = θ𝟙 (Casimir form: θc² times the spread of the eigenvalues of A) or θS (noise-matched).
    ``precession``: the rotation rate of the Hamiltonian part, max |∇h| ≤ c|A| + |b|.

    Heavy top, at the momentum and Γ scales P and G of the initial states: precession
    a_max P + (mg|χ| a_max G)^½ (the rotation by Ω and the pendulum frequency); relaxation
    θ a_max G² (Γ × (Γ × Ω)), plus θ((a_max - a_min) P² + mg|χ| G²) for the "Pi.Gamma"
    bracket (Π × (Π × Ω) and Γ × (mg Γ × χ)).

    The step must satisfy dt·precession ≤ :data:`PRECESSION_STEP_MAX` and
    dt·relaxation ≤ the scheme's ``max_relaxation_step`` (:class:`SDEScheme`).  At
    dt·|∇h| = 2 (θ = 0, uniform law) the measured bias of ⟨h⟩ - h_min is 6 % (Lie–Trotter)
    and 0.4 % (Strang); the rotations stay rotations, so it does not grow much beyond.
    """

    precession: float
    relaxation: float
    precession_formula: str
    relaxation_formula: str
    mixing: float = math.inf

    def balance(self, dt: float, scheme: SDEScheme) -> float:
        """(dt·ω)^p ω / (σ² + λ): the weak error of an order-p drift step, relative to how fast
        noise (σ² = tr S / 3) and dissipation (λ) restore the law.  The invariant law's bias
        is about a constant times this (the scheme's modified generator, δπ = -𝓛⁻¹ δ𝓛* π),
        so it must stay below :data:`NOISE_BALANCE_MAX` of the scheme's order."""
        w = self.precession
        return (dt * w) ** scheme.weak_order * w / self.mixing if self.mixing > 0 else math.inf

    def max_dt(self, scheme: SDEScheme) -> float:
        """The largest dt both limits allow (0 when a rate is not finite)."""
        out = math.inf
        for rate, limit in ((self.precession, PRECESSION_STEP_MAX), (self.relaxation, scheme.max_relaxation_step)):
            if not math.isfinite(rate):
                return 0.0
            if rate > 0:
                out = min(out, limit / rate)
        return out

    def check(self, dt: float, scheme: SDEScheme, t_end: float) -> None:
        """Refuse (InvalidParameterError) a dt beyond either limit, naming the rate and a step that works."""
        limits = (
            ("precession", self.precession, self.precession_formula, PRECESSION_STEP_MAX),
            ("dissipation", self.relaxation, self.relaxation_formula, scheme.max_relaxation_step),
        )
        for kind, rate, formula, _ in limits:
            if not math.isfinite(rate):
                raise InvalidParameterError(
                    f"the {kind} rate {formula} of this system is {rate} in double precision: its parameters are out of range"
                )
        for kind, rate, formula, limit in limits:
            if rate * dt > limit:
                dt_max = self.max_dt(scheme)
                raise InvalidParameterError(
                    f"dt = {dt:g} is too large for the {kind} rate {formula} = {rate:.4g}: {scheme.name}'s drift step needs "
                    f"dt·rate <= {limit:g}, i.e. dt <= {dt_max:.3g}; {_suggest_dt(dt_max, t_end)}"
                )
        bound = NOISE_BALANCE_MAX[scheme.weak_order]
        if math.isfinite(self.mixing) and self.balance(dt, scheme) > bound:
            dt_max = min(self.max_dt(scheme), (bound * self.mixing / self.precession) ** (1 / scheme.weak_order) / self.precession)
            raise InvalidParameterError(
                f"dt = {dt:g} is too large for this noise: the drift's error (dt·|∇h|)^{scheme.weak_order}·|∇h| = "
                f"{self.balance(dt, scheme) * self.mixing:.3g} against the mixing rate σ² + λ = {self.mixing:.3g} "
                f"(σ² = tr S/3) exceeds {bound:g} of it, where {scheme.name}'s invariant law is biased by about 5 %; "
                f"dt <= {dt_max:.3g}; {_suggest_dt(dt_max, t_end)}"
            )


def _suggest_dt(dt_max: float, t_end: float) -> str:
    """A round step ≤ dt_max that divides t_end, with its number of steps."""
    if not dt_max > 0:
        return "no positive step is small enough"
    if t_end / dt_max > 2.0**53:
        return f"that is {t_end / dt_max:.3g} steps to t_end = {t_end:g}, out of reach: the system is too stiff to sample"
    k = math.floor(math.log10(dt_max))
    for e in range(k, k - 4, -1):
        for m in (5, 2, 1):
            cand = float(f"{m}e{e}")
            n = round(t_end / cand)
            if cand <= dt_max and n >= 1 and abs(n * cand - t_end) <= 1e-9 * t_end:
                return f"use e.g. dt = {cand:g} ({n} steps to t_end = {t_end:g})"
    n = math.ceil(t_end / dt_max)
    return f"use e.g. dt = t_end/{n} = {t_end / n:.6g} ({n} steps to t_end = {t_end:g})"


def _spectrum(M: np.ndarray) -> np.ndarray:
    """Eigenvalues of a symmetric matrix, scaled first so that huge entries do not overflow."""
    s = float(np.max(np.abs(M)))
    return np.zeros(3) if s == 0 else s * np.linalg.eigvalsh(M / s)


def drift_rates(system, **scales) -> DriftRates:
    """The :class:`DriftRates` of ``system`` (its registry entry's rates; the heavy top takes the
    scales ``momentum``, ``gamma`` of |Π|, |Γ| of its states)."""
    return system_kind(system).rates(system, **scales)


def so3_drift_rates(system: Model, *, extra_field: float = 0.0) -> DriftRates:
    """:class:`DriftRates` of a quadratic so(3) model; ``extra_field`` a bound on the norm of a
    time-dependent linear term added to b (a :class:`PeriodicDrive`: |b(t) - b| ≤ (|b_c|² + |b_s|²)^½)."""
    qf = system.hamiltonian.quadratic_form()
    if qf is None:
        raise InvalidParameterError("the compiled sampler needs a quadratic Hamiltonian (QuadraticHamiltonian or rigid_body)")
    A, b = (np.asarray(q, dtype=float) for q in qf)
    a = _spectrum(A)
    c, bn, theta = system.radius, float(np.linalg.norm(b)), system.dissipation.theta
    if extra_field:
        bn += float(extra_field)
    if system.dissipation.form == "casimir":
        k, kname = theta, "θ"
    else:
        k, kname = theta * float(np.max(_spectrum(system.noise.covariance))), "θ|S|"
    field_term = " + c|b|" if bn else ""
    relaxation = k * (c * c * float(a[-1] - a[0]) + c * bn)
    return DriftRates(
        precession=c * float(np.max(np.abs(a))) + bn,
        relaxation=relaxation,
        mixing=float(np.trace(system.noise.covariance)) / 3.0 + relaxation,
        precession_formula="|∇h| <= c|A|" + (" + |b|" if bn else ""),
        relaxation_formula=f"{kname}(c²·gap(A){field_term})" if field_term else f"{kname}c²·gap(A)",
    )


def heavy_top_drift_rates(system: HeavyTop, *, momentum: float = 1.0, gamma: float = 1.0) -> DriftRates:
    """:class:`DriftRates` of the heavy top at the scales |Π| = ``momentum``, |Γ| = ``gamma``."""
    a = 1.0 / system.inertia
    amax, gap = float(a.max()), float(a.max() - a.min())
    mgx = abs(system.mg) * float(np.linalg.norm(system.chi))
    P, G, theta = float(momentum), float(gamma), system.theta
    relax = amax * G * G
    formula = "θ a_max|Γ|²"
    if system.casimir == "Pi.Gamma":
        relax += gap * P * P + mgx * G * G
        formula = "θ(a_max|Γ|² + gap(A)|Π|² + mg|χ||Γ|²)"
    return DriftRates(
        precession=amax * P + math.sqrt(mgx * amax * G),
        relaxation=theta * relax,
        precession_formula="a_max|Π| + (mg|χ| a_max|Γ|)^½",
        relaxation_formula=formula,
    )


def so4_drift_rates(system) -> DriftRates:
    """:class:`DriftRates` of the SO(4) rigid body (:mod:`fokker_planck.systems.so4`), sphere by sphere.

    With Ω± = G Y + g, on sphere s the own block G_ss plays the role of A on S²_c and the other
    sphere's G_st Π_t + g_s that of a field b (|b| ≤ |G_st| r_t + |g_s|); the so(3) bounds then
    give precession max_s (r_s|G_ss| + |b_s|) and relaxation max_s k (r_s² gap(G_ss) + r_s|b_s|),
    k = θ (Casimir form) or θ|S| (noise-matched, S the split covariance).
    """
    G, g = system.hamiltonian.split_form
    r = system.radii
    theta = system.dissipation.theta
    S = system.noise.split_covariance
    k = theta if system.dissipation.form == "casimir" else theta * float(np.max(_spectrum(S)))
    prec, relax = 0.0, 0.0
    for s_, (own, other) in enumerate(((slice(0, 3), slice(3, 6)), (slice(3, 6), slice(0, 3)))):
        a = _spectrum(0.5 * (G[own, own] + G[own, own].T))
        bn = float(np.linalg.norm(G[own, other], 2)) * r[1 - s_] + float(np.linalg.norm(g[own]))
        prec = max(prec, r[s_] * float(np.max(np.abs(a))) + bn)
        relax = max(relax, k * (r[s_] ** 2 * float(a[-1] - a[0]) + r[s_] * bn))
    return DriftRates(
        precession=prec,
        relaxation=relax,
        mixing=float(np.trace(S)) / 6.0 + relax,
        precession_formula="max_s |Ω_s| <= r_s|G_ss| + |G_st| r_t + |g_s|",
        relaxation_formula=("θ" if system.dissipation.form == "casimir" else "θ|S|") + " max_s (r_s²·gap(G_ss) + r_s(|G_st| r_t + |g_s|))",
    )


# -- initial distributions ----------------------------------------------------------------
def uniform_on_sphere(rng: np.random.Generator, n: int, radius: float = 1.0) -> np.ndarray:
    """n points uniform on the sphere of the given radius, shape (n, 3) (the orbit's uniform start)."""
    return Sphere(radius).uniform(rng, n)


def von_mises_fisher_sample(rng: np.random.Generator, n: int, *, mean, kappa: float, radius: float = 1.0) -> np.ndarray:
    """Exact samples of the von Mises–Fisher law on S²_c, shape (n, 3).

    Inverse CDF of w = μ·n: 1 - w = -log(1 + (1 - u)(e^{-2κ} - 1))/κ, u uniform on [0, 1),
    written with log1p/expm1 and for 1 - w (not w) so that it stays exact for κ → 0
    (1 - w → 2(1 - u)) and for huge κ (1 - w ~ 1/κ; e^{-2κ} underflows, and the argument 0
    at u = 0 is the end point w = -1).
    """
    mu = finite_array("mean", mean, (3,))
    scale = float(np.max(np.abs(mu)))  # a direction: scaled first, so that neither 1e300 nor 1e-320 over- or underflows
    if scale == 0:
        raise InvalidParameterError(f"mean must be a finite non-zero 3-vector, got {mu.tolist()}")
    mu = mu / scale
    mu = mu / float(np.linalg.norm(mu))
    kappa = real("kappa", kappa, minimum=0.0)
    u = rng.random(n)
    if kappa == 0:
        w = 2 * u - 1
        t = 1.0 - w
    else:
        x = (1.0 - u) * math.expm1(-2.0 * kappa)  # in [e^{-2κ} - 1, 0]
        with np.errstate(divide="ignore"):
            t = np.where(x > -1.0, np.minimum(2.0, -np.log1p(x) / kappa), 2.0)  # 1 - w
        w = 1.0 - t
    phi = 2 * np.pi * rng.random(n)
    s = np.sqrt(np.maximum(0.0, t * (2.0 - t)))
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


# -- a periodic drive -------------------------------------------------------------------
@dataclass(frozen=True)
class PeriodicDrive:
    """A periodic linear term of h (so(3) models): h(Π, t) = h₀(Π) + (cos(ωt) b_c + sin(ωt) b_s)·Π.

    ``cos`` b_c and ``sin`` b_s (3,) in the units of ∇h (model units), ``frequency`` ω > 0 in
    1/(model time).  A field along one axis is b_s = 0; a rotating field has b_c ⟂ b_s of equal
    norms.  Keyword-only; :meth:`from_magnet` builds it from a magnet's AC field in SI units.
    """

    cos: np.ndarray
    sin: np.ndarray
    frequency: float

    def __init__(self, *, cos, sin=(0.0, 0.0, 0.0), frequency) -> None:
        c = np.array(finite_array("drive cos vector b_c", cos, (3,)), dtype=float)
        s = np.array(finite_array("drive sin vector b_s", sin, (3,)), dtype=float)
        c.setflags(write=False)
        s.setflags(write=False)
        object.__setattr__(self, "cos", c)
        object.__setattr__(self, "sin", s)
        object.__setattr__(self, "frequency", real("drive frequency omega (model units)", frequency, minimum=0.0, strict=True))

    @property
    def period(self) -> float:
        """2π/ω (model time)."""
        return 2.0 * math.pi / self.frequency

    @property
    def field_bound(self) -> float:
        """max_t |cos(ωt) b_c + sin(ωt) b_s| ≤ (|b_c|² + |b_s|²)^½ (Cauchy–Schwarz), the bound the step check uses."""
        return float(math.hypot(float(np.linalg.norm(self.cos)), float(np.linalg.norm(self.sin))))

    def field(self, t) -> np.ndarray:
        """The added linear term b(t) - b₀, shape (..., 3) for times t (...)."""
        t = np.asarray(t, dtype=float)[..., None]
        return np.cos(self.frequency * t) * self.cos + np.sin(self.frequency * t) * self.sin

    @classmethod
    def from_magnet(cls, mapping, *, amplitude: float, frequency: float, direction, direction2=None) -> "PeriodicDrive":
        """The drive of B₁(t) = B₁ (e₁ cos ωt + e₂ sin ωt) [T] on a magnet's model (``mapping`` a
        :class:`~fokker_planck.magnets.MagnetModel`, its static field B₀ already in h).

        h is linear in B: b = -κμB/c (κ = 1/energy_unit, μ the moment, c the model's radius), so
        b_c = -κμB₁e₁/c, b_s = -κμB₁e₂/c (zero without ``direction2``: a linearly polarised field);
        ω = ``frequency`` [rad/s] × time_unit.  e₁, e₂ are normalised; e₂ ⟂ e₁ gives a rotating field."""
        B1 = real("AC amplitude B1 [T]", amplitude, minimum=0.0)
        w = real("AC angular frequency omega [rad/s]", frequency, minimum=0.0, strict=True)
        scale = -mapping.magnet.moment * B1 / (mapping.energy_unit * mapping.model.radius)

        def unit(name, v):
            u = finite_array(name, v, (3,))
            n = float(np.linalg.norm(u))
            if n == 0:
                raise InvalidParameterError(f"{name} must be a non-zero 3-vector, got {u.tolist()}")
            return u / n

        e1 = unit("AC direction", direction)
        e2 = np.zeros(3) if direction2 is None else unit("AC second direction", direction2)
        return cls(cos=scale * e1, sin=scale * e2, frequency=w * mapping.time_unit)

    def describe(self) -> dict:
        return {"cos": self.cos.tolist(), "sin": self.sin.tolist(), "frequency": self.frequency, "period": self.period}


# -- accumulators -------------------------------------------------------------------------
class TimeAverage:
    """Per-particle time averages of features f(state) (n, F) over t ∈ [t_start, t_end].

    After the run: ``mean`` (F,) over particles of the time averages; ``cov`` (F, F) the
    covariance of that mean (the spread of the independent particles' averages / N, so the
    autocorrelation along each path is accounted for); ``effective_sample_size`` (F,) the
    number of independent draws the estimate is worth, Var(one draw) / Var(mean).
    ``first_time``, ``last_time`` and ``observations``: the window actually averaged over (the
    first and last recorded times at or after ``t_start``) and the states per path in it (None,
    None, 0 before any).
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
        self.first_time: float | None = None
        self.last_time: float | None = None
        self.observations = 0

    def start_chunk(self, n: int) -> None:
        self._chunk_sum = None
        self._chunk_count = 0

    def observe(self, states: np.ndarray, t: float) -> None:
        if t < self.t_start - 1e-12:
            return
        self._add(np.asarray(self.features(states), dtype=float), t)

    def _add(self, f: np.ndarray, t: float) -> None:
        if self.first_time is None or t < self.first_time:  # every path is recorded at the same times
            self.first_time = float(t)
        if self.last_time is None or t > self.last_time:
            self.last_time, self.observations = float(t), self._chunk_count + 1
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
        if self.first_time is None:
            self.first_time, self.last_time, self.observations = other.first_time, other.last_time, other.observations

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


class HarmonicAverage(TimeAverage):
    """Per-particle Fourier coefficients of features f(state) (n, F) over a window of whole periods.

    Observed at t ∈ (t_start, t_end] (t_start excluded: with records at equal spacings that divide
    the period, over whole periods, the discrete sums are exact Fourier sums up to aliasing from
    harmonics beyond records/period - K).  The averaged features are, in this order (F(2K + 1),),
    f, then for k = 1..K: 2 cos(kωt) f and 2 sin(kωt) f; so for ⟨f⟩(t) = Σ_k f_k e^{ikωt}
    (f_{-k} = f̄_k) their means are f₀, 2 Re f_k, -2 Im f_k.  :meth:`harmonics` gives the complex
    f_k (K + 1, F); ``mean`` and ``cov`` (the CLT covariance across particles) those real features.
    """

    def __init__(self, features: Callable[[np.ndarray], np.ndarray], *, frequency: float, harmonics: int = 1, t_start: float = 0.0,
                 name: str = "harmonics") -> None:
        super().__init__(features, t_start=t_start, name=name)
        self.frequency = real("frequency", frequency, minimum=0.0, strict=True)
        self.harmonic_count = integer("harmonics", harmonics, minimum=1)

    def observe(self, states: np.ndarray, t: float) -> None:
        if t <= self.t_start + 1e-12 * max(1.0, abs(self.t_start)):
            return
        f = np.asarray(self.features(states), dtype=float)
        if f.ndim == 1:
            f = f[:, None]
        parts = [f]
        for k in range(1, self.harmonic_count + 1):
            parts += [2.0 * math.cos(k * self.frequency * t) * f, 2.0 * math.sin(k * self.frequency * t) * f]
        self._add(np.concatenate(parts, axis=1), t)

    def harmonics(self) -> np.ndarray:
        """f_k = (C_k - i S_k)/2 (k ≥ 1) and f₀, complex (K + 1, F), from the means C_k, S_k of 2cos·f, 2sin·f."""
        m = self.mean
        F = m.size // (2 * self.harmonic_count + 1)
        out = np.zeros((self.harmonic_count + 1, F), complex)
        out[0] = m[:F]
        for k in range(1, self.harmonic_count + 1):
            C, S = m[(2 * k - 1) * F:2 * k * F], m[2 * k * F:(2 * k + 1) * F]
            out[k] = 0.5 * (C - 1j * S)
        return out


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
