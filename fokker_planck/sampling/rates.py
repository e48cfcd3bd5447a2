"""The step the drift allows: rates of the drift of each system, and the largest dt they accept (docs/maths.md §11)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fokker_planck.errors import InvalidParameterError
from fokker_planck.sampling.schemes import SDEScheme
from fokker_planck.systems.model import HeavyTop, Model
from fokker_planck.systems.registry import system_kind

__all__ = ["DriftRates", "drift_rates", "PRECESSION_STEP_MAX"]


#: largest DriftRates.balance accepted, by weak order: where the invariant law's bias reaches
#: about 5 % (Lie–Trotter: 6 % at dt·|∇h| = 2 with σ = 0.5; Strang: 0.4 % there, and the
#: balance scales the bias from one noise level to another)
NOISE_BALANCE_MAX = {1: 6.7, 2: 200.0}


#: largest dt·(precession rate) accepted: a drift rotation of at most 2 atan(1) = 90° per step
PRECESSION_STEP_MAX = 2.0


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
