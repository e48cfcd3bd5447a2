"""Magnetic nanoparticles: Brown's equation in SI units, mapped onto the package's Model.

A single-domain particle of volume V [m³] and saturation magnetisation M_s [A/m] has the
moment μ m, μ = M_s V [A m²], |m| = 1, and the energy (J; constants dropped)

    E(m) = V e_a(m) - μ B·m,        B the applied field [T],

with the anisotropy energy density e_a [J/m³] one of

    uniaxial   e_a = -K₁ (m·u)²                                  (K₁ > 0: easy axis u),
    cubic      e_a = K₁ (α₁²α₂² + α₂²α₃² + α₃²α₁²) + K₂ α₁²α₂²α₃²,  α_i = m·a_i (crystal axes a_i),
    tensor     e_a = m·𝒦m                                         (𝒦 symmetric [J/m³]).

The stochastic Landau–Lifshitz–Gilbert equation (Brown 1963), Stratonovich, with the
effective field B_eff = -(1/μ) ∇_m E [T], damping α and gyromagnetic ratio γ [rad/(s T)],

    dm/dt = -γ m × (B_eff + b) + α m × dm/dt,   ⟨b_i(t) b_j(s)⟩ = 2 (αkT/(γμ)) δ_ij δ(t - s),

in the Landau–Lifshitz form dm/dt = -γ' [m × (B_eff + b) + α m × (m × (B_eff + b))],
γ' = γ/(1 + α²), has Brown's Fokker–Planck equation for the density W(m) on the unit sphere

    ∂W/∂t = -div_S(v W) + (1/(2τ_N)) Δ_S W,   v = -γ'[m × B_eff + α m × (m × B_eff)],
    τ_N = μ (1 + α²) / (2 α γ k T)                           (the free-diffusion time),

whose invariant law is exp(-E/kT).  On S²_c with Π = c m, isotropic noise σ and Casimir
dissipation θ, the package's model (docs/maths.md §3–§5) is the same equation when

    α = θ c,    h(Π) = κ E(Π/c),  κ = σ²/(2θ k T)  (so βh = E/kT, β = 2θ/σ²),
    t = σ² τ_N t'   (t' the model's time: τ_N = 1/σ² in model time),

derived with signs in docs/maths.md §15.  :meth:`Magnet.model` gives the model for any c
and σ (default 1: the time unit is τ_N, θ = α); :meth:`Magnet.from_model` inverts it.

What magnet users compute (:class:`MagnetProblem`), with A = m·e for a probe direction e:

* ⟨m⟩ from the steady state (compared with the Gibbs law's, by adaptive cubature); along a curve of fields
  :func:`magnetisation_curve` takes it from the Gibbs law (the steady state of every magnet's model, §5.2) by
  :func:`gibbs_magnetisation` and checks the steady state at 3 of the fields;
* the slowest eigenvalues λ_k [1/s] and the relaxation time 1/|Re λ₁| [s];
* the integral relaxation time τ_int = ∫₀^∞ C(t)/C(0) dt, C(t) = ⟨δA(t) δA(0)⟩ at equilibrium,

      τ_int = -⟨A, 𝓛⁻¹(δA P∞)⟩ / var(A)     (𝓛⁻¹ on densities of zero mass),

  and the effective time τ_ef = -C(0)/C'(0) = var(A) / -⟨A, 𝓛(δA P∞)⟩;
* the linear susceptibility to a probe field B₁ e cos ωt.  In reduced units ξ₁ = μB₁/kT
  (δE = -kT ξ₁ A), the fluctuation–dissipation form of the resolvent

      χ̃(ω) = var(A) - iω ⟨A, (iω - 𝓛)⁻¹ (δA P∞)⟩,     χ = χ′ - iχ″,

  which follows from 𝓛₁P∞ = β𝓛(δh P∞) (the perturbed law is Gibbs at the same β; §15), at many frequencies
  from a reduced-order model (extended Krylov space, :meth:`_Correlation.reduced_solves`, checked against direct
  solves), and
  equals the direct ⟨A, (iω - 𝓛)⁻¹ 𝓛₁P∞⟩ (``method="direct"``).  χ̃(0) = var(A); in SI the
  particle's volume susceptibility is χ = μ₀ M_s² V / (kT) · χ̃ (dimensionless, M per H);
* the periodic state under B₀ + B₁(e cos ωt + e′ sin ωt), linear or rotating (:meth:`MagnetProblem.periodic_state`:
  harmonic balance on the half-period-symmetric sector, docs/maths.md §15.6): ⟨m⟩(t), its harmonics, the loop and
  the loss per cycle.

Precision at high barriers.  The slow modes (λ ≈ e^{-barrier} of the fast rates) make 𝓛
ill-conditioned: a direct solve is wrong along them by ε‖𝓛‖/|λ|.  When some eigenvalues
of the block that carries δA P∞ are below ε‖𝓛‖₁/tol, the solve is split: the slow
invariant subspaces (right V, left W, block inverse iteration) carry the part
V (WᵀV)⁻¹ (iω - Rᵀ)⁻¹ Wᵀ r, with the p × p matrix R of 𝓛* on the backward functions f_i of
W computed without cancellation from the Dirichlet form, R = M⁻¹(-E + T) (docs/maths.md §9.3;
two quadrature grids, their agreement the reported precision); the rest is the direct solve
projected by I - V(WᵀV)⁻¹Wᵀ, which removes the rounding along the slow modes.

The compiled Monte Carlo sampler takes quadratic h only: uniaxial and tensor anisotropy.
Cubic anisotropy (quartic or sextic h) runs in the spectral solver (the exact monomial
assembly of :meth:`FokkerPlanckOperator._general_drift_matrix`); ``fp.sample`` refuses it
with an InvalidParameterError.
"""

from __future__ import annotations

import dataclasses

import math
import time
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla

from fokker_planck.checks import finite_array, integer, real
from fokker_planck.errors import InvalidParameterError, InvalidTypeError, SolverError
from fokker_planck.systems.model import Dissipation, FunctionHamiltonian, Model, Noise, QuadraticHamiltonian
from fokker_planck.threads import limit_threads

__all__ = [
    "ELECTRON_GYROMAGNETIC_RATIO",
    "BOLTZMANN",
    "MU_0",
    "UniaxialAnisotropy",
    "CubicAnisotropy",
    "TensorAnisotropy",
    "Magnet",
    "MagnetModel",
    "MagnetProblem",
    "MagnetisationResult",
    "MagnetisationCurveResult",
    "magnetisation_curve",
    "gibbs_magnetisation",
    "PeriodicStateResult",
    "RelaxationResult",
    "SusceptibilityResult",
]

#: γ of the free electron [rad/(s T)] (CODATA 2018)
ELECTRON_GYROMAGNETIC_RATIO = 1.76085963023e11
#: Boltzmann's constant [J/K] (exact, SI 2019)
BOLTZMANN = 1.380649e-23
#: the vacuum permeability [T m/A] (CODATA 2018)
MU_0 = 1.25663706212e-6
EPS = float(np.finfo(float).eps)


def _unit(name: str, v) -> np.ndarray:
    u = finite_array(name, v, (3,))
    n = float(np.linalg.norm(u))
    if n == 0:
        raise InvalidParameterError(f"{name} must be a non-zero 3-vector, got {u.tolist()}")
    return u / n


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


# -- anisotropy ------------------------------------------------------------------------------
@dataclass(frozen=True)
class UniaxialAnisotropy:
    """e_a(m) = -K₁ (m·u)² [J/m³]: K₁ > 0 an easy axis u, K₁ < 0 an easy plane ⟂ u."""

    k1: float
    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))

    def __post_init__(self) -> None:
        object.__setattr__(self, "k1", real("uniaxial anisotropy K1 [J/m^3]", self.k1))
        object.__setattr__(self, "axis", _frozen(_unit("uniaxial anisotropy axis", self.axis)))

    degree = 2

    @property
    def tensor(self) -> np.ndarray:
        """𝒦 with e_a = m·𝒦m, shape (3, 3) [J/m³]."""
        return -self.k1 * np.outer(self.axis, self.axis)

    def energy_density(self, m: np.ndarray) -> np.ndarray:
        return -self.k1 * (np.asarray(m) @ self.axis) ** 2

    def gradient(self, m: np.ndarray) -> np.ndarray:
        """∇_m e_a (..., 3) of the polynomial extension."""
        return -2.0 * self.k1 * (np.asarray(m) @ self.axis)[..., None] * self.axis

    def describe(self) -> dict:
        return {"kind": "uniaxial", "k1": self.k1, "axis": self.axis.tolist()}


@dataclass(frozen=True)
class CubicAnisotropy:
    """e_a = K₁(α₁²α₂² + α₂²α₃² + α₃²α₁²) + K₂ α₁²α₂²α₃², α_i = m·a_i, with the crystal axes a_i the rows
    of ``axes`` (orthonormal).  K₁ > 0: easy axes ⟨100⟩ (iron); K₁ < 0: easy axes ⟨111⟩ (magnetite).
    A polynomial of degree 4 (6 with K₂ ≠ 0)."""

    k1: float
    k2: float = 0.0
    axes: np.ndarray = field(default_factory=lambda: np.eye(3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "k1", real("cubic anisotropy K1 [J/m^3]", self.k1))
        object.__setattr__(self, "k2", real("cubic anisotropy K2 [J/m^3]", self.k2))
        R = finite_array("cubic anisotropy axes", self.axes, (3, 3))
        if not np.allclose(R @ R.T, np.eye(3), rtol=0, atol=1e-12):
            raise InvalidParameterError(f"cubic anisotropy axes must be three orthonormal rows, got {R.tolist()}")
        object.__setattr__(self, "axes", _frozen(R))

    @property
    def degree(self) -> int:
        return 6 if self.k2 != 0 else (4 if self.k1 != 0 else 0)

    tensor = None  # not quadratic

    def energy_density(self, m: np.ndarray) -> np.ndarray:
        a = np.asarray(m) @ self.axes.T
        s = a * a
        return self.k1 * (s[..., 0] * s[..., 1] + s[..., 1] * s[..., 2] + s[..., 2] * s[..., 0]) + self.k2 * s[..., 0] * s[..., 1] * s[..., 2]

    def gradient(self, m: np.ndarray) -> np.ndarray:
        a = np.asarray(m) @ self.axes.T
        s = a * a
        tot = s[..., 0] + s[..., 1] + s[..., 2]
        prod = s[..., 0] * s[..., 1] * s[..., 2]
        # ∂/∂α_i: K₁ 2α_i (Σ_j α_j² - α_i²) + K₂ 2α_i Π_{j≠i} α_j²
        others = np.stack([s[..., 1] * s[..., 2], s[..., 0] * s[..., 2], s[..., 0] * s[..., 1]], axis=-1)
        g = 2.0 * a * (self.k1 * (tot[..., None] - s) + self.k2 * others)
        del prod
        return g @ self.axes

    def describe(self) -> dict:
        return {"kind": "cubic", "k1": self.k1, "k2": self.k2, "axes": self.axes.tolist()}


@dataclass(frozen=True)
class TensorAnisotropy:
    """e_a(m) = m·𝒦m [J/m³] with 𝒦 symmetric (3, 3): any quadratic (biaxial) anisotropy."""

    tensor: np.ndarray

    def __post_init__(self) -> None:
        K = finite_array("anisotropy tensor [J/m^3]", self.tensor, (3, 3))
        if not np.allclose(K, K.T, rtol=0, atol=1e-14 * max(1.0, float(np.abs(K).max()))):
            raise InvalidParameterError(f"anisotropy tensor must be symmetric, got {K.tolist()}")
        object.__setattr__(self, "tensor", _frozen(0.5 * (K + K.T)))

    degree = 2

    def energy_density(self, m: np.ndarray) -> np.ndarray:
        m = np.asarray(m)
        return np.einsum("...i,ij,...j->...", m, self.tensor, m)

    def gradient(self, m: np.ndarray) -> np.ndarray:
        return 2.0 * np.asarray(m) @ self.tensor

    def describe(self) -> dict:
        return {"kind": "tensor", "tensor": self.tensor.tolist()}


_ANISOTROPIES = (UniaxialAnisotropy, CubicAnisotropy, TensorAnisotropy)


# -- the magnet and its model --------------------------------------------------------------
@dataclass(frozen=True)
class Magnet:
    """A single-domain particle in SI units (module docstring).  Keyword-only.

    anisotropy: :class:`UniaxialAnisotropy`, :class:`CubicAnisotropy` or :class:`TensorAnisotropy`;
    volume V [m³] > 0; saturation_magnetisation M_s [A/m] > 0; temperature T [K] > 0;
    damping α > 0 (Gilbert); field B [T] (3,), static; gyromagnetic_ratio γ [rad/(s T)] > 0.
    """

    anisotropy: UniaxialAnisotropy | CubicAnisotropy | TensorAnisotropy
    volume: float
    saturation_magnetisation: float
    temperature: float
    damping: float
    field: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gyromagnetic_ratio: float = ELECTRON_GYROMAGNETIC_RATIO

    def __init__(self, *, anisotropy, volume, saturation_magnetisation, temperature, damping, field=(0.0, 0.0, 0.0),
                 gyromagnetic_ratio=ELECTRON_GYROMAGNETIC_RATIO) -> None:
        if not isinstance(anisotropy, _ANISOTROPIES):
            raise InvalidTypeError(f"anisotropy must be a UniaxialAnisotropy, CubicAnisotropy or TensorAnisotropy, got {anisotropy!r}")
        set_ = object.__setattr__
        set_(self, "anisotropy", anisotropy)
        set_(self, "volume", real("volume V [m^3]", volume, minimum=0.0, strict=True))
        set_(self, "saturation_magnetisation", real("saturation magnetisation M_s [A/m]", saturation_magnetisation, minimum=0.0, strict=True))
        set_(self, "temperature", real("temperature T [K]", temperature, minimum=0.0, strict=True))
        set_(self, "damping", real("Gilbert damping alpha", damping, minimum=0.0, strict=True))
        set_(self, "field", _frozen(finite_array("applied field B [T]", field, (3,))))
        set_(self, "gyromagnetic_ratio", real("gyromagnetic ratio gamma [rad/(s T)]", gyromagnetic_ratio, minimum=0.0, strict=True))

    # -- derived SI quantities
    @property
    def moment(self) -> float:
        """μ = M_s V [A m²]."""
        return self.saturation_magnetisation * self.volume

    @property
    def thermal_energy(self) -> float:
        """kT [J]."""
        return BOLTZMANN * self.temperature

    @property
    def neel_time(self) -> float:
        """τ_N = μ(1 + α²)/(2αγkT) [s], the free-diffusion time of Brown's equation."""
        a = self.damping
        return self.moment * (1 + a * a) / (2 * a * self.gyromagnetic_ratio * self.thermal_energy)

    @property
    def anisotropy_kT(self) -> float:
        """|K₁|V/kT for uniaxial or cubic anisotropy (the zero-field barrier of a uniaxial one), else ‖𝒦‖₂V/kT."""
        a = self.anisotropy
        k = abs(a.k1) if hasattr(a, "k1") else float(np.linalg.norm(a.tensor, 2))
        return k * self.volume / self.thermal_energy

    @property
    def zeeman_kT(self) -> float:
        """ξ = μ|B|/kT."""
        return self.moment * float(np.linalg.norm(self.field)) / self.thermal_energy

    def energy(self, m) -> np.ndarray:
        """E(m) [J] for unit vectors m (..., 3)."""
        m = np.asarray(m, dtype=float)
        return self.volume * self.anisotropy.energy_density(m) - self.moment * (m @ self.field)

    def effective_field(self, m) -> np.ndarray:
        """B_eff = -(1/μ)∇_m E [T], (..., 3) (its component along m does not act)."""
        m = np.asarray(m, dtype=float)
        return -(self.volume / self.moment) * self.anisotropy.gradient(m) + self.field

    def llg_rate(self, m) -> np.ndarray:
        """Deterministic dm/dt [1/s] of the Landau–Lifshitz form, -γ'[m × B_eff + α m × (m × B_eff)]."""
        m = np.asarray(m, dtype=float)
        a = self.damping
        B = self.effective_field(m)
        mxB = np.cross(m, B)
        return -self.gyromagnetic_ratio / (1 + a * a) * (mxB + a * np.cross(m, mxB))

    # -- the model
    def model(self, *, radius: float = 1.0, sigma: float = 1.0) -> "MagnetModel":
        """The package's model on S²_c of this magnet: α = θc, h(Π) = κE(Π/c), κ = σ²/(2θkT), time unit σ²τ_N.

        ``radius`` c and ``sigma`` σ are free (the mapping has this gauge); with the defaults
        θ = α, β = 2α and the model's time is measured in τ_N.
        """
        c = real("radius c", radius, minimum=0.0, strict=True)
        s = real("sigma", sigma, minimum=0.0, strict=True)
        theta = self.damping / c
        kappa = s * s / (2 * theta * self.thermal_energy)  # h per joule
        an = self.anisotropy
        Bvec = np.array(self.field)
        lin = -kappa * self.moment * Bvec / c  # b of h: -κμ B·Π/c
        if an.tensor is not None:
            A = 2 * kappa * self.volume * np.asarray(an.tensor) / (c * c)  # ½ΠᵀAΠ = κV (Π/c)·𝒦(Π/c)
            h = QuadraticHamiltonian(matrix=A, field=lin)
        else:
            V = self.volume

            def value(Pi, an=an, V=V, kappa=kappa, c=c, lin=lin):
                Pi = np.asarray(Pi, dtype=float)
                return kappa * V * an.energy_density(Pi / c) + Pi @ lin

            def gradient(Pi, an=an, V=V, kappa=kappa, c=c, lin=lin):
                Pi = np.asarray(Pi, dtype=float)
                return (kappa * V / c) * an.gradient(Pi / c) + lin

            h = FunctionHamiltonian(value_fn=value, gradient_fn=gradient, degree=max(an.degree, 1))
        model = Model(hamiltonian=h, noise=Noise.isotropic(s), dissipation=Dissipation(theta=theta), radius=c)
        return MagnetModel(magnet=self, model=model, time_unit=s * s * self.neel_time, energy_unit=1.0 / kappa)

    @classmethod
    def from_model(cls, model: Model, *, time_unit: float, temperature: float, volume: float, saturation_magnetisation: float) -> "Magnet":
        """The magnet whose :meth:`model` is ``model`` with time unit ``time_unit`` [s] (the inverse map).

        Needs a quadratic h (the anisotropy comes back as a :class:`TensorAnisotropy`), Casimir
        dissipation θ > 0 and isotropic noise.  γ follows from the time unit: γ = σ²μ(1 + α²)/(2αkT τ).
        """
        if not isinstance(model, Model):
            raise InvalidTypeError(f"model must be a fokker_planck.Model, got {model!r}")
        qf = model.hamiltonian.quadratic_form()
        sigma = model.noise.isotropic_sigma
        theta = model.dissipation.theta
        if qf is None or sigma is None or model.dissipation.form != "casimir" or not theta > 0:
            raise InvalidParameterError("a magnet's model has a quadratic h, isotropic noise and Casimir dissipation theta > 0; "
                                        f"got {model.describe()}")
        tau = real("time_unit [s]", time_unit, minimum=0.0, strict=True)
        T = real("temperature T [K]", temperature, minimum=0.0, strict=True)
        V = real("volume V [m^3]", volume, minimum=0.0, strict=True)
        Ms = real("saturation magnetisation M_s [A/m]", saturation_magnetisation, minimum=0.0, strict=True)
        c = model.radius
        alpha = theta * c
        kT = BOLTZMANN * T
        kappa = sigma * sigma / (2 * theta * kT)
        mu = Ms * V
        A, b = (np.asarray(q, dtype=float) for q in qf)
        gamma = sigma * sigma * mu * (1 + alpha * alpha) / (2 * alpha * kT * tau)
        return cls(anisotropy=TensorAnisotropy(tensor=c * c * A / (2 * kappa * V)), volume=V, saturation_magnetisation=Ms,
                   temperature=T, damping=alpha, field=-c * b / (kappa * mu), gyromagnetic_ratio=gamma)

    def describe(self) -> dict:
        return {"kind": "magnet", "anisotropy": self.anisotropy.describe(), "volume_m3": self.volume,
                "saturation_magnetisation_A_per_m": self.saturation_magnetisation, "temperature_K": self.temperature,
                "damping": self.damping, "field_T": self.field.tolist(), "gyromagnetic_ratio_rad_per_s_T": self.gyromagnetic_ratio,
                "neel_time_s": self.neel_time, "anisotropy_kT": self.anisotropy_kT, "zeeman_kT": self.zeeman_kT}


@dataclass(frozen=True)
class MagnetModel:
    """A magnet's dimensionless model: ``model`` (h, σ, θ, c), its time unit [s] (σ²τ_N: model time t' = t/time_unit)
    and energy unit [J] (E = energy_unit · h(c m))."""

    magnet: Magnet
    model: Model
    time_unit: float
    energy_unit: float

    @property
    def neel_time_model(self) -> float:
        """τ_N in model time: 1/σ²."""
        return self.magnet.neel_time / self.time_unit

    def describe(self) -> dict:
        return {"model": self.model.describe(), "time_unit_s": self.time_unit, "energy_unit_J": self.energy_unit,
                "neel_time_model": self.neel_time_model, "gibbs_beta": self.model.gibbs_beta}


# -- results -------------------------------------------------------------------------------
@dataclass(frozen=True)
class MagnetisationResult:
    """⟨m⟩ (3,) from the steady state, and from the Gibbs law by adaptive cubature (``gibbs``);
    ``error`` = |⟨m⟩ - gibbs|; ``converged``: the steady state converged and error ≤ tolerance."""

    mean: np.ndarray
    gibbs: np.ndarray
    error: float
    converged: bool
    tolerance: float
    lmax: int
    wall_time_s: float
    message: str


@dataclass(frozen=True)
class RelaxationResult:
    """Relaxation of A = m·``direction``: times in seconds and in τ_N (``*_reduced``).

    ``eigenvalues`` [1/s] (k,) the slowest nonzero eigenvalues of 𝓛 (:meth:`FokkerPlanckProblem.spectrum`;
    none with k = 0); ``relaxation_time`` = 1/|Re λ₁| [s] (nan with k = 0); ``block_eigenvalues`` [1/s] (p,) the
    precision-limited slow eigenvalues of the block of 𝓛 that A reads (Dirichlet form; module docstring); ``integral_time`` τ_int and ``effective_time`` τ_ef [s] of A;
    ``variance`` var(A) at equilibrium; ``slow_modes`` p, the precision-limited modes split off (module
    docstring); ``errors`` the estimated relative errors {"spectrum", "integral_time", "effective_time"}.
    ``converged``: spectrum, steady state and the τ_int solve all right to ``tolerance``.
    """

    direction: np.ndarray
    eigenvalues: np.ndarray
    relaxation_time: float
    block_eigenvalues: np.ndarray
    integral_time: float
    effective_time: float
    eigenvalues_reduced: np.ndarray
    integral_time_reduced: float
    effective_time_reduced: float
    variance: float
    slow_modes: int
    errors: dict
    converged: bool
    tolerance: float
    lmax: int
    wall_time_s: float
    message: str


@dataclass(frozen=True)
class SusceptibilityResult:
    """χ(ω) = χ′ - iχ″ of A = m·``direction`` to a probe field along it, at angular ``frequencies`` ω [rad/s].

    ``reduced`` (n,) complex: the response of ⟨A⟩ per unit ξ₁ = μB₁/kT (χ̃(0) = var A); ``volume`` (n,) complex:
    μ₀M_s²V/(kT)·χ̃, the particle's dimensionless volume susceptibility; ``static`` = var(A) from the steady state;
    ``reduced_frequencies`` ωτ_N.  ``converged``: steady state and every solve right to ``tolerance``.
    """

    direction: np.ndarray
    frequencies: np.ndarray
    reduced_frequencies: np.ndarray
    reduced: np.ndarray
    volume: np.ndarray
    static: float
    method: str
    slow_modes: int
    error: float
    converged: bool
    tolerance: float
    lmax: int
    wall_time_s: float
    message: str


@dataclass(frozen=True)
class PeriodicStateResult:
    """The periodic state under B(t) = B₀ + B₁(e cos ωt + e′ sin ωt) (harmonic balance; :meth:`MagnetProblem.periodic_state`).

    ``direction`` e, ``sine_direction`` e′ (None: linear polarisation); ``harmonics`` (K + 1, 3) complex: the Fourier
    coefficients m_k of ⟨m⟩(t) = Σ_{|k|≤K} m_k e^{ikωt} (m_{-k} = m̄_k), k = 0 … K; ``times`` (n,) [s] one period,
    ``mean`` (n, 3) ⟨m⟩(t), ``field`` (n, 3) B(t) [T] (the loop is ``mean @ e`` against ``field @ e``);
    ``loss_per_cycle`` [J] = -μ∮⟨m⟩·dB = -2πμB₁[Im(e·m₁) + Re(e′·m₁)] ≥ 0, ``loss_power`` [W] its rate (× ω/2π);
    ``harmonic_tail`` ‖P_K‖/‖P₀‖; ``rounding`` the rounding sensitivity of the harmonic system's solve (statistical
    condition estimation, :func:`fokker_planck.spectral.sphere.steady.rounding_sensitivity`); ``residual`` of the harmonic system;
    ``symmetric`` whether it was solved on the half-period-symmetric sector; ``unknowns`` its size; ``truncation``
    the truncation error in lmax of the harmonics (docs/maths.md §9.4).
    ``converged``: tail, residual, rounding and truncation ≤ tol.
    """

    direction: np.ndarray
    amplitude: float
    frequency: float
    harmonics: np.ndarray
    times: np.ndarray
    mean: np.ndarray
    field: np.ndarray
    loss_per_cycle: float
    loss_power: float
    harmonic_count: int
    harmonic_tail: float
    rounding: float
    residual: float
    converged: bool
    tolerance: float
    lmax: int
    wall_time_s: float
    message: str
    sine_direction: np.ndarray | None = None
    symmetric: bool = False
    unknowns: int = 0
    truncation: float = math.nan


def _is_signed_permutation(R: np.ndarray) -> bool:
    return bool(np.all(np.sort(np.abs(R), axis=1)[:, :2] == 0.0))


def _anisotropy_frame(magnet: "Magnet", prefer: np.ndarray | None = None) -> tuple[np.ndarray, "Magnet"] | None:
    """(R, the same magnet in the frame R) with R a rotation (rows: the new axes in the old coordinates) that puts
    the anisotropy's axes on the coordinate axes, or None when they are there already (a signed permutation).

    Brown's equation is rotation-covariant: the magnet R·(magnet) under the field R B(t) has ⟨m⟩ = R⟨m⟩.  The
    symmetries the solvers detect exactly (π-rotations about coordinate axes, read off the matrices' sparsity)
    are then those of the magnet, whatever its axes' orientation (a random easy axis is the common case).
    For a uniaxial magnet the new first axis is ``prefer``'s part ⟂ the easy axis when it has one (a probe or AC
    direction then lies in a coordinate plane: sparser matrices)."""
    an = magnet.anisotropy
    if isinstance(an, UniaxialAnisotropy):
        u = np.asarray(an.axis, float)
        if _is_signed_permutation(u[None, :]):
            return None
        a = None
        if prefer is not None:
            a = np.asarray(prefer, float) - (np.asarray(prefer, float) @ u) * u
            a = a / np.linalg.norm(a) if np.linalg.norm(a) > 1e-8 else None
        if a is None:
            k = int(np.argmin(np.abs(u)))
            a = np.eye(3)[k] - u[k] * u
            a /= np.linalg.norm(a)
        R = np.array([a, np.cross(u, a), u])
        new = UniaxialAnisotropy(k1=an.k1, axis=(0.0, 0.0, 1.0))
    elif isinstance(an, CubicAnisotropy):
        R = np.array(an.axes, float)
        if _is_signed_permutation(R):
            return None
        if np.linalg.det(R) < 0:  # the cubic energy is even in each α_i: flip one axis to make R a rotation
            R[2] = -R[2]
        new = CubicAnisotropy(k1=an.k1, k2=an.k2)
    elif isinstance(an, TensorAnisotropy):
        K = np.asarray(an.tensor, float)
        if _is_signed_permutation(K + np.eye(3) * 0.0) and np.count_nonzero(K - np.diag(np.diag(K))) == 0:
            return None
        vals, V = np.linalg.eigh(K)
        R = V.T.copy()
        if np.linalg.det(R) < 0:
            R[2] = -R[2]
        new = TensorAnisotropy(tensor=np.diag(vals))
    else:
        return None
    rotated = Magnet(anisotropy=new, volume=magnet.volume, saturation_magnetisation=magnet.saturation_magnetisation,
                     temperature=magnet.temperature, damping=magnet.damping, field=R @ np.asarray(magnet.field, float),
                     gyromagnetic_ratio=magnet.gyromagnetic_ratio)
    return R, rotated


#: harmonic systems (15.15) up to this many unknowns are solved by one sparse LU (fill-in is harmless there; the
#: preconditioned GMRES stalls at low damping and large amplitudes), larger ones by GMRES
PERIODIC_DIRECT_LIMIT = 12000
#: the most harmonics ``harmonics="auto"`` tries for a periodic state
MAX_HARMONICS = 256


# -- the problem ------------------------------------------------------------------------------
class MagnetProblem:
    """Brown's equation for ``magnet`` truncated at ``lmax`` (or "auto"), results to ``tol``.

    ``radius`` and ``sigma`` choose the model's gauge (:meth:`Magnet.model`); results in SI do not depend on it.
    ``problem`` is the underlying :class:`~fokker_planck.spectral.sphere.problem.FokkerPlanckProblem`.
    """

    def __init__(self, magnet: Magnet, *, lmax: int | Literal["auto"] = "auto", tol: float = 1e-10, radius: float = 1.0, sigma: float = 1.0) -> None:
        from fokker_planck.spectral.sphere.problem import FokkerPlanckProblem

        if not isinstance(magnet, Magnet):
            raise InvalidTypeError(f"magnet must be a fokker_planck.magnets.problem.Magnet, got {magnet!r}")
        self.magnet = magnet
        self._gauge = (radius, sigma)
        self.mapping = magnet.model(radius=radius, sigma=sigma)
        self.problem = FokkerPlanckProblem(self.mapping.model, lmax=lmax, tol=tol)
        self.tol = self.problem.tol
        self.lmax = self.problem.lmax

    # -- helpers
    def _at_degree(self, lmax: int) -> "MagnetProblem":
        """This problem at another degree (cached: relaxation, χ and periodic states share it)."""
        if lmax == self.lmax:
            return self
        cache = self.__dict__.setdefault("_degrees", {})
        if lmax not in cache:
            cache[lmax] = MagnetProblem(self.magnet, lmax=lmax, tol=self.tol, radius=self._gauge[0], sigma=self._gauge[1])
        return cache[lmax]

    def _compare(self, what, *, difference, error):
        """(q(L), q(L'), truncation) of ``what(problem at degree L)``, raising L with lmax = "auto"
        (:func:`fokker_planck.spectral.truncation.compare_degrees`; docs/maths.md §9.4)."""
        from fokker_planck.spectral.sphere.problem import _auto_cap
        from fokker_planck.spectral.truncation import compare_degrees

        cap = _auto_cap() if self.problem.lmax_choice["requested"] == "auto" else None
        q, qf, trunc, _ = compare_degrees(lambda L: what(self._at_degree(L)), self.lmax, difference=difference, error=error,
                                          tol=self.tol, cap=cap)
        return q, qf, trunc

    def _direction(self, direction) -> np.ndarray:
        if direction is not None:
            return _unit("direction", direction)
        B = np.asarray(self.magnet.field)
        if np.any(B != 0):
            return B / np.linalg.norm(B)
        an = self.magnet.anisotropy
        if isinstance(an, UniaxialAnisotropy):
            return np.array(an.axis)
        return np.array([0.0, 0.0, 1.0])

    @cached_property
    def _mass_free(self):
        """(G' csr, ‖G'‖₁): the generator without its mass row and column."""
        G = self.problem.operator.matrix
        Gp = G[1:, 1:].tocsr()
        return Gp, float(abs(Gp).sum(axis=0).max())

    @cached_property
    def _steady(self):
        """(SteadyStateResult, coefficients, ok, message).  When the steady state is right but for its
        rounding sensitivity (metastable wells: §9.2), its components along the precision-limited slow modes of
        its block are replaced by those of the Gibbs law's projection, F̂ᵀx = 0 for the backward slow
        functions F̂ (docs/maths.md §15.3): the rest of the checks must pass."""
        st = self.problem.steady_state()
        x = np.array(st.coefficients)
        if st.converged:
            return st, x, True, st.message
        others = st.residual < self.tol and st.resolution.resolved and st.counters["truncation_error"] <= self.tol
        sens = st.counters["rounding_sensitivity"]
        if not others or sens <= self.tol:
            return st, x, False, st.message
        blk = _Block(self, np.flatnonzero(x[1:] != 0))
        if blk.p == 0:
            return st, x, False, st.message
        basis = self.problem.operator.basis
        xp = basis.analysis(self.problem.exact(basis.points))
        xp *= x[0] / xp[0]
        xb, xpb = x[1:][blk.idx], xp[1:][blk.idx]
        xb = xb - blk.V @ np.linalg.solve(blk.WV, blk.W.T @ (xb - xpb))
        x[1:][blk.idx] = xb
        res = float(np.linalg.norm(self.problem.operator.matrix @ x) / np.linalg.norm(x))
        ok = res < self.tol and blk.R_error <= self.tol
        msg = (f"steady state with its {blk.p} slow component(s) from the Gibbs law (rounding sensitivity {sens:.2g} of the direct solve); "
               f"residual {res:.2g}, tail {st.resolution.tail:.2g}, truncation error {st.counters['truncation_error']:.2g}")
        return st, x, ok, msg if ok else "NOT CONVERGED: " + msg

    @limit_threads
    def magnetisation(self) -> MagnetisationResult:
        """⟨m⟩ = ∫ m P∞ dA from the steady state, with the Gibbs law's value for comparison."""
        t0 = time.perf_counter()
        st, x, st_ok, st_msg = self._steady
        c = self.mapping.model.radius
        mean = np.array([c * c * (_unit_coefficients(self.lmax, e) @ x) for e in np.eye(3)])
        gibbs = np.asarray(self.problem.exact.expectation(lambda p: p / c), dtype=float)
        err = float(np.linalg.norm(mean - gibbs))
        ok = bool(st_ok and err <= self.tol)
        msg = st_msg if ok else "; ".join(p for p in [None if st_ok else st_msg,
                                                        None if err <= self.tol else f"<m> differs from the Gibbs law's by {err:.2g} > {self.tol:g}"] if p)
        return MagnetisationResult(mean=_frozen(mean), gibbs=_frozen(gibbs), error=err, converged=ok, tolerance=self.tol, lmax=self.lmax,
                                   wall_time_s=time.perf_counter() - t0, message=msg)

    def _field_drift(self, B: np.ndarray) -> sp.csr_matrix:
        """The drift matrix (size, size) of h₁ = -κμB·Π/c, the part of 𝓛 linear in a field B [T] (3,)."""
        from fokker_planck.spectral.sphere.operator import FokkerPlanckOperator

        model = self.mapping.model
        c = model.radius
        h1 = QuadraticHamiltonian(matrix=np.zeros((3, 3)), field=-(self.magnet.moment / self.mapping.energy_unit) * np.asarray(B, float) / c)
        return FokkerPlanckOperator(Model(hamiltonian=h1, noise=model.noise, dissipation=model.dissipation, radius=c),
                                    lmax=self.problem.operator.lmax).drift_matrix

    @limit_threads
    def periodic_state(self, *, amplitude: float, frequency: float, direction=None, sine_direction=None,
                       harmonics: int | Literal["auto"] = "auto", points: int = 256) -> PeriodicStateResult:
        """The periodic state of Brown's equation under B(t) = B₀ + B₁(e cos ωt + e′ sin ωt): B₀ the magnet's field,
        B₁ = ``amplitude`` [T], e = ``direction`` (default as :meth:`relaxation`), e′ = ``sine_direction`` (default
        none: a linearly polarised field; e′ ⟂ e: a rotating field), ω = ``frequency`` [rad/s] > 0.

        h is linear in B, so the generator is 𝓛₀ + cos(ωt)𝓛₁ + sin(ωt)𝓛₂ (𝓛₁, 𝓛₂ the drifts of B₁e, B₁e′).  The
        periodic density P(t) = Σ_{|k|≤K} P_k e^{ikωt} (P_{-k} = P̄_k) satisfies the harmonic balance

            ikω P_k = 𝓛₀ P_k + C₋ P_{k-1} + C₊ P_{k+1},   C∓ = ½(𝓛₁ ∓ i𝓛₂),   P_{±(K+1)} = 0,     (15.15)

        mass(P₀) = 1, mass(P_{k≠0}) = 0 (docs/maths.md §15.6).  When a rotation S by π maps the anisotropy and B₀ to
        themselves and e, e′ to -e, -e′ (uniaxial, B₀ = 0: any e; a field rotating about the axis, or linear ⟂ it,
        with B₀ along it), (15.15) commutes with "rotate and shift by half a period", P_k ↦ (-1)^k S P_k: it is solved on the even
        sector only (the components of the sparsity graph of (15.15) that hold the mass).  When S exchanges the two
        wells of a uniaxial magnet (an axis ⟂ the easy one: B₀ = 0) the slow inter-well mode is odd and not in the
        sector: the solve is well conditioned at any barrier.  Otherwise (B₀ ≠ 0, or a field rotating about the easy
        axis, at a high barrier) the k = 0 equation carries that mode; the rounding sensitivity of the solve is
        measured, and above tol the state is NOT CONVERGED.  The solve: GMRES on
        (15.15) preconditioned by the per-harmonic blocks ikω - 𝓛₀ (K + 1 sparse LUs of the sector's size; a joint
        LU fills in; symmetric block Gauss–Seidel in k), to a residual of 1e-13, with its error estimate (residual ×
        the rounding estimate's gain).
        ``harmonics="auto"``: K = 8, then the K the geometric decay of ‖P_k‖ predicts (+4), … (≤ 256), until
        ‖P_K‖/‖P₀‖ ≤ tol.  ``converged``: harmonic tail, residual, rounding sensitivity and the truncation error in lmax of the
        harmonics m_k (against lmax + ΔL, :mod:`fokker_planck.spectral.truncation`; lmax = "auto" raises lmax until it
        is ≤ tol) ≤ tol."""
        t0 = time.perf_counter()
        kw = dict(amplitude=amplitude, frequency=frequency, direction=direction, sine_direction=sine_direction,
                  harmonics=harmonics, points=points)

        def diff(a, b):
            K = min(a.harmonics.shape[0], b.harmonics.shape[0])
            extra = [np.abs(h[K:]).max(initial=0.0) for h in (a.harmonics, b.harmonics)]
            return max(float(np.abs(a.harmonics[:K] - b.harmonics[:K]).max()), *extra)

        r, ref, trunc = self._compare(lambda mp: mp._periodic_at(**kw), difference=diff,
                                      error=lambda q: 0.0 if q.converged else math.inf)
        trunc = float(trunc)
        ok = bool(r.converged and trunc <= self.tol)
        part = f"truncation error {trunc:.2g} of the harmonics of <m> (against lmax {ref.lmax})"
        msg = (r.message + "; " + part) if ok else (r.message if not r.converged else "NOT CONVERGED: " + part + f" > {self.tol:g}; " + r.message)
        return dataclasses.replace(r, converged=ok, message=msg, truncation=trunc, wall_time_s=time.perf_counter() - t0)

    def _periodic_at(self, *, amplitude: float, frequency: float, direction=None, sine_direction=None,
                     harmonics: int | Literal["auto"] = "auto", points: int = 256) -> PeriodicStateResult:
        """:meth:`periodic_state` at this degree (no truncation error)."""
        t0 = time.perf_counter()
        from fokker_planck.geometry.resolution import spectral_tail
        from fokker_planck.spectral.sphere.steady import ROUNDING_FACTOR

        B1 = real("amplitude [T]", amplitude, minimum=0.0, strict=True)
        w = real("frequency [rad/s]", frequency, minimum=0.0, strict=True)
        e = self._direction(direction)
        e2 = None if sine_direction is None else _unit("sine_direction", sine_direction)
        points = integer("points", points, minimum=8)
        if harmonics != "auto":
            harmonics = integer("harmonics", harmonics, minimum=1)
        frame = _anisotropy_frame(self.magnet, prefer=e)
        if frame is not None:  # solve where the anisotropy's axes are the coordinate axes, and rotate back
            R, rotated = frame
            mp = MagnetProblem(rotated, lmax=self.lmax, tol=self.tol, radius=self._gauge[0], sigma=self._gauge[1])
            r = mp._periodic_at(amplitude=B1, frequency=w, direction=R @ e, sine_direction=None if e2 is None else R @ e2,
                                  harmonics=harmonics, points=points)
            return dataclasses.replace(r, direction=_frozen(e), sine_direction=None if e2 is None else _frozen(e2),
                                       harmonics=r.harmonics @ R, mean=_frozen(r.mean @ R), field=_frozen(r.field @ R),
                                       wall_time_s=time.perf_counter() - t0,
                                       message=r.message + "; solved in the anisotropy's frame and rotated back")
        op = self.problem.operator
        c = op.model.radius
        n = op.size
        L0 = op.matrix.tocsr()
        L1 = self._field_drift(B1 * e)
        L2 = self._field_drift(B1 * e2) if e2 is not None else None
        Cm = (0.5 * L1).astype(complex) if L2 is None else (0.5 * (L1 - 1j * L2)).tocsr()
        Cp = Cm.conj().tocsr()
        # the sector: components of the graph on (j, parity of k) that hold the mass (j = 0, k = 0)
        pattern = (abs(L1) + (abs(L2) if L2 is not None else 0 * abs(L1))).tocsr()
        D = sp.bmat([[abs(L0), pattern], [pattern, abs(L0)]], format="csr")
        _, labels = csgraph.connected_components(D, directed=True, connection="weak")
        inside = labels == labels[0]
        idx = (np.flatnonzero(inside[:n]), np.flatnonzero(inside[n:]))
        symmetric = not np.any(inside[:n] & inside[n:])
        sub0 = [L0[i][:, i].tocsc() for i in idx]
        subm = {(p, q): Cm[idx[p]][:, idx[q]] for p in (0, 1) for q in (0, 1)}
        subp = {(p, q): Cp[idx[p]][:, idx[q]] for p in (0, 1) for q in (0, 1)}
        abs0, absm, absp = [abs(M) for M in sub0], {k: abs(M) for k, M in subm.items()}, {k: abs(M) for k, M in subp.items()}
        om = w * self.mapping.time_unit  # model frequency
        mass0 = 1.0 / (c * c * math.sqrt(4.0 * math.pi))

        lus: dict = {}

        def block_solve(k, v):
            """(ikω - 𝓛₀)⁻¹ v on the sector of harmonic k (k = 0: the mass row replaced); P_{-k} by conjugation."""
            a = abs(k)
            if a not in lus:
                M = -sub0[a % 2]
                if a:
                    M = (1j * a * om) * sp.identity(M.shape[0], format="csc") + M
                else:
                    M = M + sp.csc_matrix(([1.0], ([0], [0])), shape=M.shape)
                lus[a] = spla.splu(M.tocsc(), permc_spec="COLAMD")
            lu = lus[a]
            if a == 0:
                return lu.solve(np.ascontiguousarray(v.real)) + 1j * lu.solve(np.ascontiguousarray(v.imag))
            return lu.solve(v) if k > 0 else np.conj(lu.solve(np.conj(v)))

        def system(K):
            """The harmonic-balance operator (15.15) on the stacked sectors of k = -K … K (mass row of P₀ replaced),
            |operator| (for the rounding estimate), the symmetric block Gauss–Seidel preconditioner and the offsets."""
            ks = np.arange(-K, K + 1)
            sizes = [idx[k % 2].size for k in ks]
            offs = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
            N = int(offs[-1])
            r0 = int(offs[K])

            def apply(y, absolute=False):
                """(15.15) applied to y (N,), or with ``absolute`` its |entries| to y (real entries ≥ 0)."""
                d0, dm, dp = (abs0, absm, absp) if absolute else (sub0, subm, subp)
                sign = 1.0 if absolute else -1.0
                out = np.empty(N, complex)
                for a, k in enumerate(ks):
                    p = k % 2
                    ya = y[offs[a]:offs[a + 1]]
                    o = (abs(k * om) if absolute else 1j * k * om) * ya + sign * (d0[p] @ ya)
                    if a > 0:
                        o = o + sign * (dm[p, 1 - p] @ y[offs[a - 1]:offs[a]])
                    if a + 1 < len(ks):
                        o = o + sign * (dp[p, 1 - p] @ y[offs[a + 1]:offs[a + 2]])
                    out[offs[a]:offs[a + 1]] = o
                out[r0] += abs(y[r0]) if absolute else y[r0]
                return out.real if absolute else out

            def precondition(v):
                """Symmetric block Gauss–Seidel, M = (D - L)D⁻¹(D - U) with D the blocks ikω - 𝓛₀ and -L, -U the
                couplings C₋, C₊ of (15.15): a forward and a backward sweep over k."""
                w_ = np.empty(N, complex)
                prev = None
                for a, k in enumerate(ks):
                    p = k % 2
                    rhs_a = v[offs[a]:offs[a + 1]].astype(complex)
                    if prev is not None:
                        rhs_a = rhs_a + subm[p, 1 - p] @ prev
                    prev = block_solve(int(k), rhs_a)
                    w_[offs[a]:offs[a + 1]] = prev
                z = w_
                for a in range(len(ks) - 2, -1, -1):
                    p = ks[a] % 2
                    z[offs[a]:offs[a + 1]] += block_solve(int(ks[a]), subp[p, 1 - p] @ z[offs[a + 1]:offs[a + 2]])
                return z

            direct = None
            if N <= PERIODIC_DIRECT_LIMIT:  # small: one sparse LU of the whole system (GMRES stalls at low damping)
                rows = []
                for a, k in enumerate(ks):
                    p = k % 2
                    row = [None] * len(ks)
                    row[a] = (1j * k * om) * sp.identity(sizes[a], format="csr") - sub0[p]
                    if a > 0:
                        row[a - 1] = -subm[p, 1 - p]
                    if a + 1 < len(ks):
                        row[a + 1] = -subp[p, 1 - p]
                    rows.append(row)
                A = (sp.bmat(rows, format="csc") + sp.csc_matrix(([1.0], ([r0], [r0])), shape=(N, N))).astype(complex).tocsc()
                direct = spla.splu(A, permc_spec="COLAMD").solve
            return apply, precondition, offs, N, r0, direct

        def krylov(apply, precondition, N, b, y0=None, rtol=1e-13, direct=None):
            """Right-preconditioned GMRES (:func:`_gmres`) to a true residual ≤ rtol‖b‖ (restarts from the true residual);
            with ``direct`` (an LU's solve) one direct solve and its refinement instead."""
            if direct is not None:
                y = direct(np.asarray(b, complex))
                y = y + direct(np.asarray(b, complex) - apply(y))  # one step of iterative refinement
                return y, 0
            """Right-preconditioned GMRES (:func:`_gmres`) to a true residual ≤ rtol‖b‖ (restarts from the true residual)."""
            y = np.zeros(N, complex) if y0 is None else y0.astype(complex)
            nb = float(np.linalg.norm(b))
            its, last = 0, math.inf
            for _ in range(6):
                r = b - apply(y)
                nr = float(np.linalg.norm(r))
                if not nr > rtol * nb or not nr < 0.5 * last:  # converged, stagnating or not finite
                    break
                last = nr
                # the Krylov basis is (m + 1) × N complex: at most 120 vectors and about 200 MB
                m_ = int(min(120, max(20, 2e8 // (16 * N))))
                d, k = _gmres(apply, precondition, r, rtol=rtol * nb / nr, maxiter=m_)
                y = y + d
                its += k
            return y, its

        def solve(K, start=None):
            apply, precondition, offs, N, r0, direct = system(K)
            rhs = np.zeros(N, complex)
            rhs[r0] = mass0
            y0 = None
            if start is not None:  # the state at a smaller K: its harmonics, zero above
                y0 = np.zeros(N, complex)
                Kp = start.shape[0] - 1
                for k in range(-min(K, Kp), min(K, Kp) + 1):
                    v = start[abs(k)] if k >= 0 else np.conj(start[-k])
                    y0[offs[K + k]:offs[K + k + 1]] = v[idx[k % 2]]
            y, its = krylov(apply, precondition, N, rhs, y0, direct=direct)
            res = float(np.linalg.norm(apply(y) - rhs) / np.linalg.norm(y))
            P = np.zeros((K + 1, n), complex)
            for k in range(K + 1):
                P[k, idx[k % 2]] = y[offs[K + k]:offs[K + k + 1]]
            return P, res, (apply, precondition, N, y, its, rhs, direct)

        def failed(P, res):
            """The solve did not reach its residual (the preconditioner fails for a strong drive) or overflowed."""
            return not res <= self.tol or not np.all(np.isfinite(P))

        if harmonics == "auto":
            K, P = 8, None
            while True:
                P, res, sysinfo = solve(K, P)
                tail = float(np.linalg.norm(P[-1]) / np.linalg.norm(P[0]))
                if tail <= self.tol or K >= MAX_HARMONICS or failed(P, res):  # more harmonics cannot mend a failed solve
                    break
                # the geometric decay of ‖P_k‖ over the upper half predicts the K that meets tol (a margin of 4)
                rho = (np.linalg.norm(P[K]) / max(np.linalg.norm(P[K // 2]), 1e-300)) ** (2.0 / K)
                guess = K + int(math.ceil(math.log(self.tol / tail) / math.log(rho))) + 4 if 0 < rho < 1 else 2 * K
                K = int(min(MAX_HARMONICS, max(K + 4, guess)))
        else:
            K = harmonics
            P, res, sysinfo = solve(K)
            tail = float(np.linalg.norm(P[-1]) / np.linalg.norm(P[0]))
        # statistical condition estimation as for the steady state (fokker_planck.spectral.sphere.steady.rounding_sensitivity):
        # δ = 16ε s∘(|A||y|) with random signs, ‖A⁻¹δ‖/‖y‖ (two draws)
        apply, precondition, N, y, its, rhs, direct = sysinfo
        broken = failed(P, res)
        if broken:  # nothing to estimate: the state is not a solution (its values are not reported)
            P[:] = np.nan
        rng = np.random.default_rng(0)
        ay = apply(np.abs(y).astype(complex), absolute=True)
        rounding = math.nan if broken else 0.0
        for _ in range(0 if broken else 2):
            delta = ROUNDING_FACTOR * EPS * rng.choice([-1.0, 1.0], size=N) * ay
            z, _ = krylov(apply, precondition, N, delta.astype(complex), rtol=1e-2, direct=direct)  # a norm estimate: two digits suffice
            rounding = max(rounding, float(np.linalg.norm(z) / np.linalg.norm(y)))
        # the solve's own error, ‖A⁻¹r‖/‖y‖ for its residual r, estimated as the rounding estimate scaled from ‖δ‖ to ‖r‖
        rr = float(np.linalg.norm(apply(y) - rhs))
        solve_error = rounding * rr / (ROUNDING_FACTOR * EPS * float(np.linalg.norm(ay)))
        a = [_unit_coefficients(op.lmax, u) for u in np.eye(3)]
        mk = np.array([[c * c * (a[j] @ P[k]) for j in range(3)] for k in range(K + 1)])  # (K+1, 3)
        tt = np.arange(points) / points * (2 * np.pi / w)
        ph = np.exp(1j * np.outer(tt * w, np.arange(K + 1)))  # (n, K+1)
        mean = (ph[:, :1] @ mk[:1]).real + 2 * (ph[:, 1:] @ mk[1:]).real
        osc = np.cos(w * tt)[:, None] * e[None, :] + (np.sin(w * tt)[:, None] * e2[None, :] if e2 is not None else 0.0)
        field = np.asarray(self.magnet.field)[None, :] + B1 * osc
        mu = self.magnet.moment
        # -μ∮⟨m⟩·dB over a period: dB/dt = B₁ω(-e sin ωt + e′ cos ωt) picks Im(e·m₁) and Re(e′·m₁)
        lead = (e @ mk[1]).imag + ((e2 @ mk[1]).real if e2 is not None else 0.0)
        loss = float(-2 * np.pi * mu * B1 * lead)
        n0 = float(np.linalg.norm(P[0]))
        stail = max(spectral_tail(np.real(P[k]), op.lmax) * np.linalg.norm(np.real(P[k])) + spectral_tail(np.imag(P[k]), op.lmax) * np.linalg.norm(np.imag(P[k]))
                    for k in range(K + 1)) / n0
        problems = []
        if broken or (not tail <= self.tol and K >= MAX_HARMONICS):
            problems.append(self._drive_too_strong(B1, w, f"the solve's residual {res:.2g} > {self.tol:g} at K = {K} harmonics"
                                                   if broken else f"harmonic tail {tail:.2g} > {self.tol:g} at K = {K} harmonics"))
        elif not tail <= self.tol:
            problems.append(f"harmonic tail {tail:.2g} > {self.tol:g} at K = {K}")
        if not res <= self.tol and not broken:
            problems.append(f"residual {res:.2g} > {self.tol:g}")
        if not solve_error <= self.tol and not broken:
            problems.append(f"the iterative solve's error estimate {solve_error:.2g} > {self.tol:g}")
        if not rounding <= self.tol and not broken:
            why = ("the slow inter-well mode is odd under the half-period symmetry and enters through the odd harmonics, whose "
                   "blocks ik omega - L0 are then ill-conditioned (a drive near or below the inter-well rate, at a high barrier)"
                   if symmetric else
                   "the slow inter-well mode is in the harmonic system: no rotation by pi exchanges the wells while mapping the "
                   "static field to itself and the oscillating one to minus itself, e.g. B0 != 0 or a field rotating about the easy "
                   "axis, at a high barrier")
            problems.append(f"ill-conditioned: rounding sensitivity {rounding:.2g} > {self.tol:g} ({why}; the wells' populations are "
                            "then fixed by rates that double precision resolves only to this, and the periodic state has no "
                            "slow-mode split as chi(omega) has: --chi gives the linear response to tol, the sampler any drive)")
        ok = not problems
        how = (f"harmonic balance with K = {K} harmonics on the {'half-period-symmetric sector' if symmetric else 'block'} of "
               f"{N} unknowns, " + ("one sparse LU" if direct is not None else f"{its} preconditioned GMRES steps"))
        return PeriodicStateResult(direction=_frozen(e), amplitude=B1, frequency=w, harmonics=mk, times=_frozen(tt), mean=_frozen(mean),
                                   field=_frozen(field), loss_per_cycle=loss, loss_power=loss * w / (2 * np.pi), harmonic_count=K,
                                   harmonic_tail=tail, rounding=rounding, residual=res, converged=ok, tolerance=self.tol, lmax=self.lmax,
                                   wall_time_s=time.perf_counter() - t0,
                                   message=(how + f", tail {tail:.2g}, residual {res:.2g} (solve error {solve_error:.1g}), rounding sensitivity {rounding:.2g}, "
                                            f"spectral tail {stail:.2g}") if ok else "NOT CONVERGED: " + "; ".join(problems) + f" ({how})",
                                   sine_direction=None if e2 is None else _frozen(e2), symmetric=symmetric, unknowns=N)

    def _drive_too_strong(self, B1: float, w: float, what: str) -> str:
        """Why the harmonic balance gave up on this AC drive, and what works instead (one line)."""
        xi = self.magnet.moment * B1 / (BOLTZMANN * self.magnet.temperature)
        return (f"the AC drive is too strong for the harmonic balance ({what}): amplitude B1 = {B1:g} T (mu B1/kT = {xi:.3g}) "
                f"at omega tau_N = {w * self.magnet.neel_time:.3g}; the harmonics needed grow with mu B1/kT and the preconditioned "
                "solve fails for strong drives: use a smaller amplitude (--ac B1:F, [system] ac_amplitude), or the sampler "
                "('fokker-planck sample' or 'validate' with the case's [system] ac_* keys), which takes any drive")

    def _correlation(self, e: np.ndarray) -> "_Correlation":
        cache = self.__dict__.setdefault("_corr", {})
        key = tuple(np.round(e, 15))
        if key not in cache:
            cache[key] = _Correlation(self, e)
        return cache[key]

    @limit_threads
    def relaxation(self, *, direction=None, k: int = 4) -> RelaxationResult:
        """λ₁…λ_k, 1/|Re λ₁|, τ_int and τ_ef of m·``direction`` (default: the field's direction, else the
        uniaxial axis, else e₃); module docstring.  ``k = 0`` skips the spectrum (its certified selection by
        real part is the costly part at low damping, where precession makes the slow modes oscillate)."""
        from fokker_planck.spectral.truncation import relative_difference

        t0 = time.perf_counter()
        e = self._direction(direction)
        k = integer("k", k, minimum=0)
        spec = self.problem.spectrum(k=k) if k else None
        (mp, tint, teff, err_int, err_eff, notes), ref, trunc = self._compare(
            lambda p: p._times(e), difference=lambda a, b: relative_difference(a[1:3], b[1:3]), error=lambda a: a[3:5])
        err_int, err_eff = err_int + trunc[0], err_eff + trunc[1]
        cor = mp._correlation(e)
        tau = self.mapping.time_unit
        tn = self.mapping.neel_time_model
        lam = np.asarray(spec.eigenvalues) if spec is not None else np.zeros(0, complex)
        problems = list(notes)
        if spec is not None and not spec.converged:
            problems.append("spectrum: " + spec.message)
        if not cor.steady_ok:
            problems.append("steady state: " + cor.steady_message)
        if not err_int <= self.tol:
            problems.append(f"tau_int estimated relative error {err_int:.2g} > {self.tol:g} (truncation {trunc[0]:.2g} against lmax {ref[0].lmax})")
        if not err_eff <= self.tol:
            problems.append(f"tau_ef estimated relative error {err_eff:.2g} > {self.tol:g} (truncation {trunc[1]:.2g} against lmax {ref[0].lmax})")
        ok = not problems
        return RelaxationResult(
            direction=_frozen(e), eigenvalues=lam / tau, relaxation_time=spec.relaxation_time * tau if spec is not None else math.nan,
            block_eigenvalues=cor.slow_eigenvalues / tau,
            integral_time=tint * tau, effective_time=teff * tau, eigenvalues_reduced=lam * tn,
            integral_time_reduced=tint / tn, effective_time_reduced=teff / tn, variance=cor.var, slow_modes=cor.p,
            errors={"spectrum": float(np.max(spec.errors)) if spec is not None else math.nan, "integral_time": float(err_int),
                    "effective_time": float(err_eff)},
            converged=ok, tolerance=self.tol, lmax=mp.lmax, wall_time_s=time.perf_counter() - t0,
            message=("tau_int by a direct solve" + (f" with {cor.p} slow mode(s) split off" if cor.p else "") + ", tau_ef from the generator"
                     + f"; truncation errors from lmax {ref[0].lmax}" + (f"; spectrum at lmax {spec.lmax}" if spec is not None else ""))
            if ok else "NOT CONVERGED: " + "; ".join(problems))

    def _times(self, e: np.ndarray):
        """(self, τ_int, τ_ef, their relative errors without truncation, notes) at this degree (model time)."""
        cor = self._correlation(e)
        u, _, err_int, notes = cor.solve(0.0)
        teff, err_eff = cor.effective_time()
        return self, cor.inner(u) / cor.var, teff, err_int, err_eff, notes

    @limit_threads
    def susceptibility(self, frequencies, *, direction=None, method: Literal["reduced", "fdt", "direct"] = "reduced", checks: int = 2) -> SusceptibilityResult:
        """χ(ω) at angular frequencies ω [rad/s] (n,) ≥ 0 of m·``direction`` to a probe field along it.

        ``method="reduced"`` (default): the fluctuation–dissipation form var(A) - iω⟨A, (iω - 𝓛)⁻¹ δA P∞⟩ with the
        slow modes split off, its fast part from a reduced-order model on an extended Krylov space (docs/maths.md
        §15.3: Galerkin projection on span{r, 𝓛⁻¹r, 𝓛r, 𝓛⁻²r, …}, Schur form once, O(m²) per frequency), grown
        until two sizes agree to tol on every frequency, then checked against the direct split solve at
        ``checks`` frequencies (those of the largest last change, and the highest): ``converged`` needs both
        (with at most 2·``checks`` nonzero frequencies the direct split solves are used instead);
        ``"fdt"``: the same form with one direct split solve per frequency;
        ``"direct"``: ⟨A, (iω - 𝓛)⁻¹ 𝓛₁ P∞⟩ with 𝓛₁ the generator's derivative in the probe field (no split:
        at high barriers and ω below the slowest rate it is not precise, and says so).

        ``error`` includes the truncation error in lmax (against lmax + ΔL, :mod:`fokker_planck.spectral.truncation`);
        with ``lmax="auto"`` the degree is raised until it is ≤ tol (up to :data:`~fokker_planck.spectral.sphere.problem.AUTO_MAX`);
        the result's ``lmax`` says where it was computed.
        """
        t0 = time.perf_counter()
        r, ref, trunc = self._compare(
            lambda p: p._susceptibility(frequencies, direction=direction, method=method, checks=checks),
            difference=lambda a, b: float(np.max(np.abs(a.reduced - b.reduced))) / b.static, error=lambda a: a.error)
        trunc = float(trunc)
        err = r.error + trunc
        ok = bool(r.converged and err <= self.tol)
        part = f"truncation error {trunc:.2g} of var(A) (against lmax {ref.lmax})"
        msg = (r.message + "; " + part) if ok else (r.message if not r.converged else f"NOT CONVERGED: estimated relative error {err:.2g} > {self.tol:g}: " + part + "; " + r.message)
        return dataclasses.replace(r, error=err, converged=ok, message=msg, wall_time_s=time.perf_counter() - t0)

    def _susceptibility(self, frequencies, *, direction, method, checks) -> "SusceptibilityResult":
        """:meth:`susceptibility` at this lmax (its error without truncation)."""
        t0 = time.perf_counter()
        w = finite_array("frequencies [rad/s]", frequencies)
        if w.ndim != 1 or w.size == 0 or np.any(w < 0):
            raise InvalidParameterError(f"frequencies must be a non-empty 1-d array of angular frequencies >= 0 [rad/s], got {frequencies!r}")
        if method not in ("reduced", "fdt", "direct"):
            raise InvalidParameterError(f"method must be 'reduced', 'fdt' or 'direct', got {method!r}")
        checks = integer("checks", checks, minimum=1)
        e = self._direction(direction)
        cor = self._correlation(e)
        tau = self.mapping.time_unit
        wm = w * tau  # model frequencies
        out = np.empty(w.size, complex)
        worst = 0.0
        notes: list[str] = []
        detail = ""
        if method in ("fdt", "reduced"):
            if method == "reduced" and np.count_nonzero(wm) > 2 * checks:
                ru, rGu, err, nt, detail = cor.reduced_solves(wm, checks=checks)
            else:
                ru, rGu, err, nt = np.empty(w.size, complex), np.empty(w.size, complex), 0.0, []
                for i, om in enumerate(wm):
                    u, Gu, e_i, n_i = cor.solve(om)
                    ru[i], rGu[i] = cor.inner(u), cor.inner(Gu)
                    err = max(err, e_i)
                    nt.extend(n for n in n_i if n not in nt)
            for i, om in enumerate(wm):
                if om == 0:
                    out[i] = cor.var
                    continue
                low = cor.var - 1j * om * ru[i]  # no cancellation while |χ| ≳ var/2 (low frequencies)
                out[i] = low if abs(low) >= 0.5 * cor.var else -rGu[i]  # (high frequencies)
            worst = 2 * err
            notes.extend(n for n in nt if n not in notes)
        else:
            r1 = cor.direct_rhs()
            for i, om in enumerate(wm):
                y = cor.plain_solve(om, r1)
                out[i] = cor.inner(y)
            if cor.p:
                worst = EPS * cor.gnorm / max(cor.slowest, 1e-300)
                notes.append(f"{cor.p} precision-limited slow mode(s): the direct resolvent errs by about {worst:.2g} (relative) below their rate")
        mag = self.magnet
        scale = MU_0 * mag.saturation_magnetisation**2 * mag.volume / mag.thermal_energy
        problems = list(notes)
        if not cor.steady_ok:
            problems.append("steady state: " + cor.steady_message)
        if not worst <= self.tol:
            hint = ""
            if cor.p and cor.slow_tail > 0 and 2 * cor.slow_tail >= worst:
                hint = f" (the slow modes' spectral tail {cor.slow_tail:.2g} at lmax {self.lmax} bounds it: raise lmax)"
            problems.append(f"estimated relative error {worst:.2g} > {self.tol:g}{hint}")
        ok = not problems
        what = detail or f"resolvent solves on a block of {cor.n_block} unknowns"
        return SusceptibilityResult(
            direction=_frozen(e), frequencies=_frozen(w), reduced_frequencies=_frozen(w * mag.neel_time), reduced=out, volume=scale * out,
            static=cor.var, method=method, slow_modes=cor.p, error=worst, converged=ok, tolerance=self.tol, lmax=self.lmax,
            wall_time_s=time.perf_counter() - t0,
            message=(what + (f", {cor.p} slow mode(s) split off" if cor.p else "")) if ok
            else "NOT CONVERGED: " + "; ".join(problems + [what]))


# -- magnetisation curves ------------------------------------------------------------------------
@dataclass(frozen=True)
class MagnetisationCurveResult:
    """⟨m⟩ along a list of applied fields.

    ``fields`` (n, 3) [T]; ``mean`` (n, 3) ⟨m⟩; ``projection`` (n,) ⟨m⟩·u with u the unit vector of ``direction``
    (the curve's direction); ``quadrature_error`` (n,) |⟨m⟩_fine - ⟨m⟩_coarse| of the Gibbs cubature;
    ``checked`` the indices whose steady state (:meth:`MagnetProblem.magnetisation`) was computed and
    ``steady_error`` their |⟨m⟩_steady - ⟨m⟩| (k,); ``converged``: every quadrature error ≤ tol, every
    checked steady state converged and within tol of the curve.
    """

    fields: np.ndarray
    direction: np.ndarray
    mean: np.ndarray
    projection: np.ndarray
    quadrature_error: np.ndarray
    checked: tuple
    steady_error: np.ndarray
    method: str
    converged: bool
    tolerance: float
    lmax: int | None
    wall_time_s: float
    message: str


def gibbs_magnetisation(magnet: Magnet, fields, *, tol: float = 1e-10, max_nodes: int = 2048) -> tuple[np.ndarray, np.ndarray, int]:
    """⟨m⟩ (n, 3) under exp(-E/kT) for the magnet in each field B (n, 3) [T], its error estimate (n,) and the
    number of Gauss–Legendre nodes in cos ϑ used.

    Product cubature: Gauss–Legendre in cos ϑ (N nodes) times the trapezoid rule in φ (2N nodes), both
    spectrally accurate for the smooth (entire) integrands; N doubles from 64 until the results at N and N/2
    agree to ``tol`` (the estimate is that difference, an over-estimate of the fine grid's error)."""
    B = finite_array("fields [T]", fields)
    if B.ndim != 2 or B.shape[1] != 3:
        raise InvalidParameterError(f"fields must be an (n, 3) array of fields [T], got shape {B.shape}")
    tol = real("tol", tol, minimum=0.0, strict=True)
    kT = magnet.thermal_energy

    def at(N):
        x, wz = np.polynomial.legendre.leggauss(N)
        phi = 2 * np.pi * np.arange(2 * N) / (2 * N)
        st = np.sqrt(1 - x * x)
        m = np.stack([np.outer(st, np.cos(phi)), np.outer(st, np.sin(phi)), np.outer(x, np.ones(2 * N))], axis=-1).reshape(-1, 3)
        w = np.repeat(wz, 2 * N) * (np.pi / N)
        ea = magnet.volume * magnet.anisotropy.energy_density(m) / kT  # (M,)
        z = (magnet.moment / kT) * (B @ m.T)  # (n, M)
        a = z - ea[None, :]
        a -= a.max(axis=1, keepdims=True)
        p = np.exp(a) * w[None, :]
        return (p @ m) / p.sum(axis=1, keepdims=True)

    N = 32
    prev = at(N)
    while True:
        N *= 2
        cur = at(N)
        err = np.linalg.norm(cur - prev, axis=1)
        if np.all(err <= tol) or 2 * N > max_nodes:
            return cur, err, N
        prev = cur


@limit_threads
def magnetisation_curve(magnet: Magnet, fields, *, method: Literal["gibbs", "steady"] = "gibbs", checks: int = 3,
                        lmax: int | Literal["auto"] = "auto", tol: float = 1e-10) -> MagnetisationCurveResult:
    """⟨m⟩ of ``magnet`` (its own field ignored) in each applied field B (n, 3) [T].

    ``method="gibbs"`` (default): ⟨m⟩ from the exact invariant law exp(-E/kT) by :func:`gibbs_magnetisation`.
    Every magnet's model (isotropic noise, Casimir dissipation) has this law as its steady state (docs/maths.md
    §5.2, §15.2), so the steady state of Brown's equation gives the same ⟨m⟩: that is checked at ``checks``
    fields (the largest, the smallest and then evenly between) by the full steady-state solve
    (:meth:`MagnetProblem.magnetisation` at ``lmax``, ``tol``), and ``converged`` needs them within tol.
    ``method="steady"``: the steady-state solve at every field (slow: one factorisation and, at high barriers,
    one slow-mode repair per field)."""
    t0 = time.perf_counter()
    if not isinstance(magnet, Magnet):
        raise InvalidTypeError(f"magnet must be a fokker_planck.magnets.problem.Magnet, got {magnet!r}")
    B = finite_array("fields [T]", fields)
    if B.ndim != 2 or B.shape[1] != 3 or B.shape[0] == 0:
        raise InvalidParameterError(f"fields must be a non-empty (n, 3) array of fields [T], got shape {B.shape}")
    if method not in ("gibbs", "steady"):
        raise InvalidParameterError(f"method must be 'gibbs' or 'steady', got {method!r}")
    checks = integer("checks", checks, minimum=0)
    tol = real("tol", tol, minimum=0.0, strict=True)
    norms = np.linalg.norm(B, axis=1)
    big = int(np.argmax(norms))
    u = B[big] / norms[big] if norms[big] > 0 else (np.array(magnet.anisotropy.axis) if isinstance(magnet.anisotropy, UniaxialAnisotropy) else np.array([0.0, 0.0, 1.0]))

    def at(i):
        return Magnet(anisotropy=magnet.anisotropy, volume=magnet.volume, saturation_magnetisation=magnet.saturation_magnetisation,
                      temperature=magnet.temperature, damping=magnet.damping, field=B[i], gyromagnetic_ratio=magnet.gyromagnetic_ratio)

    problems: list[str] = []
    L = None
    if method == "gibbs":
        mean, qerr, N = gibbs_magnetisation(magnet, B, tol=tol)
        if not np.all(qerr <= tol):
            problems.append(f"Gibbs cubature not settled at {N} nodes: error {qerr.max():.2g} > {tol:g}")
        order = list(np.argsort(norms, kind="stable"))
        picks = [big, int(order[0])] + [int(order[j]) for j in np.round(np.linspace(0, len(order) - 1, max(checks, 2))).astype(int)[1:-1]]
        idx: list[int] = []
        for i in picks:
            if i not in idx and len(idx) < checks:
                idx.append(i)
        steady_err = []
        for i in idx:
            P = MagnetProblem(at(i), lmax=lmax if L is None or lmax != "auto" else L, tol=tol)
            L = P.lmax if L is None else max(L, P.lmax)
            r = P.magnetisation()
            d = float(np.linalg.norm(r.mean - mean[i]))
            steady_err.append(d)
            if not r.converged:
                problems.append(f"steady state at B = {B[i].tolist()} T: {r.message}")
            if not d <= tol:
                problems.append(f"steady state and Gibbs law differ by {d:.2g} > {tol:g} at B = {B[i].tolist()} T")
        detail = f"Gibbs law by a {N} x {2 * N} product cubature; steady state checked at {len(idx)} field(s), within {max(steady_err, default=0.0):.2g}"
    else:
        mean, qerr, idx, steady_err = np.empty((B.shape[0], 3)), np.zeros(B.shape[0]), list(range(B.shape[0])), []
        for i in idx:
            P = MagnetProblem(at(i), lmax=lmax if L is None else L, tol=tol)
            L = P.lmax
            r = P.magnetisation()
            mean[i] = r.mean
            steady_err.append(r.error)
            if not r.converged:
                problems.append(f"B = {B[i].tolist()} T: {r.message}")
        detail = f"steady state at every field (lmax {L}), within {max(steady_err, default=0.0):.2g} of the Gibbs law"
    ok = not problems
    return MagnetisationCurveResult(fields=_frozen(B), direction=_frozen(u), mean=_frozen(mean), projection=_frozen(mean @ u),
                                    quadrature_error=_frozen(qerr), checked=tuple(int(i) for i in idx), steady_error=_frozen(np.array(steady_err)),
                                    method=method, converged=ok, tolerance=tol, lmax=L, wall_time_s=time.perf_counter() - t0,
                                    message=detail if ok else "NOT CONVERGED: " + "; ".join(problems))


# -- linear algebra of the correlation and response ---------------------------------------------
_SQRT_4PI_3 = math.sqrt(4.0 * math.pi / 3.0)


def _unit_coefficients(lmax: int, e: np.ndarray) -> np.ndarray:
    """Real coefficients (size,) of e·n: n₃ = √(4π/3) B₁₀, n₁ = -√(4π/3) C₁₁, n₂ = -√(4π/3) S₁₁ (Condon–Shortley)."""
    from fokker_planck.geometry.harmonics import SpectralLayout

    lay = SpectralLayout(lmax)
    a = np.zeros(lay.size)
    a[int(lay.index(1, 0, 0))] = _SQRT_4PI_3 * e[2]
    a[int(lay.index(1, 1, 0))] = -_SQRT_4PI_3 * e[0]
    a[int(lay.index(1, 1, 1))] = -_SQRT_4PI_3 * e[1]
    return a


class _Block:
    """A block of 𝓛′ (the connected components of its sparsity graph that hold ``support``, indices into
    x′ = x without its l = 0 coefficient), its LU and its precision-limited slow invariant subspaces."""

    #: at most this many slow modes are looked for
    MAX_SLOW = 16

    def __init__(self, mp: MagnetProblem, support: np.ndarray) -> None:
        self.mp = mp
        op = mp.problem.operator
        self.op = op
        self.model = op.model
        self.c = self.model.radius
        Gp, self.gnorm = mp._mass_free
        ncomp, labels = csgraph.connected_components(Gp, directed=True, connection="weak")
        keep = np.isin(labels, np.unique(labels[support]))
        self.idx = np.flatnonzero(keep)
        self.n_block = int(self.idx.size)
        self.G = Gp[self.idx][:, self.idx].tocsc()
        self.lu = spla.splu(self.G, permc_spec="COLAMD")
        self._slow()


    # -- slow subspaces
    def _slow(self) -> None:
        n = self.n_block
        thr = EPS * self.gnorm / self.mp.tol
        self.p, self.slowest = 0, math.inf
        self.slow_eigenvalues = np.zeros(0, complex)
        self.slow_tail = 0.0
        if n < 3:
            return
        q = min(n - 1, 8)
        while True:
            Q = _block_inverse(lambda v: self.lu.solve(v), n, q, seed=1, iters=8)
            H = Q.T @ (self.G @ Q)
            mu = sla.eigvals(H)
            small = np.abs(mu) < thr
            p = int(small.sum())
            if p < q or q >= min(n - 1, self.MAX_SLOW):
                break
            q = min(n - 1, 2 * q)
        self.slowest = float(np.min(np.abs(mu)))
        if p == 0:
            return
        if p >= q:
            raise SolverError(f"more than {q} precision-limited slow modes in the probe's block: not handled")
        beta = self.model.gibbs_beta
        if beta is None:
            raise SolverError("precision-limited slow modes and no Gibbs law: the Dirichlet form is not available")
        self.p = p
        self.V = _block_inverse(lambda v: self.lu.solve(v), n, p, seed=2, iters=60, converge=True)
        self.W = _block_inverse(lambda v: self.lu.solve(v, trans="T"), n, p, seed=3, iters=60, converge=True)
        if self.V is None or self.W is None:
            raise SolverError(f"the {p} slow modes did not separate from the rest under inverse iteration")
        self.WV = self.W.T @ self.V
        Rs = [self._dirichlet(extra) for extra in self._grids(beta)]
        self.R = Rs[1]
        self.R_error = float(np.linalg.norm(Rs[1] - Rs[0]) / np.linalg.norm(Rs[1]))
        from fokker_planck.geometry.resolution import spectral_tail

        full = np.zeros(self.op.size)
        tails = []
        for M_ in (self.V, self.W):
            for j in range(p):
                full[1:][self.idx] = M_[:, j]
                tails.append(spectral_tail(full, self.op.lmax))
        self.slow_tail = float(max(tails))
        # R's own error is its quadrature's.  An under-resolved slow mode (R off when the backward functions are not
        # resolved: at lmax 59, 20 kT, transverse field, α = 0.1, by 8e-8) shows in the truncation error of every
        # result (MagnetProblem._compare: the same result at lmax + ΔL), which judges the quantity asked for; R against
        # the matrix's own (VᵀW)⁻¹VᵀGᵀW, checked here before, is limited by the matrix's rounding (on the cubic magnet at
        # lmax 138 they differ by 1e-10 while τ_int's truncation error is 7e-12)
        self.slowest = float(np.min(np.abs(np.linalg.eigvals(self.R))))
        self.fast_floor = float(np.sort(np.abs(mu))[p])  # the slowest rate left to the direct solve
        ev = np.linalg.eigvals(self.R)
        self.slow_eigenvalues = ev[np.lexsort((ev.imag, -ev.real))]

    def _grids(self, beta: float) -> tuple[int, int]:
        h = self.op.energy_grid
        spread = beta * float(h.max() - h.min())
        base = 2 * int(math.ceil(spread)) + 32
        return base, base + 32 + self.op.lmax // 2

    def _dirichlet(self, extra: int) -> np.ndarray:
        """R = M⁻¹(-E + T) on the backward functions of W, on a Gauss grid of extra degree ``extra``."""
        from fokker_planck.geometry.harmonics import SphereBasis
        from fokker_planck.spectral.sphere.operator import rotation_generators

        L = self.op.lmax
        grid = SphereBasis(lmax=L, radius=self.c, extra_degree=extra)
        pts, wts = grid.points, _grid_weights(grid)  # (values by grid_values and weights by Gauss–Legendre: no SHTns planning)
        h = self.model.hamiltonian.value(pts)
        beta = self.model.gibbs_beta
        wpi = wts * np.exp(-beta * (h - h.min()))
        gens = rotation_generators(L)
        grad = self.model.hamiltonian.gradient(pts)
        S = self.model.noise.covariance
        F, LF = [], []
        for j in range(self.p):
            w = np.zeros(grid.size)
            w[1:][self.idx] = self.W[:, j]
            f = grid.grid_values(w)
            F.append(f - np.sum(wpi * f) / np.sum(wpi))
            LF.append([grid.grid_values(g @ w) for g in gens])
        p = self.p
        M, E, T = np.empty((p, p)), np.empty((p, p)), np.empty((p, p))
        X = [-sum(grad[..., b] * LF[j][b] for b in range(3)) for j in range(p)]  # X_h·∇f = -Σ_b ∂_b h L_b f
        for i in range(p):
            for j in range(p):
                M[i, j] = np.sum(wpi * F[i] * F[j])
                # E(f, g) = ½ Σ_i ∫ (A_i f)(A_i g) π dA = ½ Σ_ab S_ab ∫ (L_a f)(L_b g) π dA
                E[i, j] = 0.5 * sum(S[a, b] * np.sum(wpi * LF[i][a] * LF[j][b]) for a in range(3) for b in range(3) if S[a, b] != 0)
                T[i, j] = np.sum(wpi * F[i] * X[j])
        # X_h is tangent to the level sets of h and divergence-free, so div(πX_h) = 0 and T is exactly antisymmetric
        # (T = 0 for p = 1); its quadrature, of a non-polynomial integrand that cancels, is not: at 20 kT, α = 0.1 and
        # an oblique field the computed T₁₁ was 1e-10 – 4e-10 of E₁₁ and moved R by that much between lmax 61 … 76,
        # while -E/M agreed to 3e-12.  Only the exact antisymmetric part is kept.
        return np.linalg.solve(0.5 * (M + M.T), -0.5 * (E + E.T) + 0.5 * (T - T.T))


class _Correlation(_Block):
    """δA P∞ on the block of 𝓛′ that A reads, and the solves (module docstring)."""

    def __init__(self, mp: MagnetProblem, e: np.ndarray) -> None:
        from fokker_planck.spectral.sphere.operator import coordinate_multipliers

        L = mp.problem.operator.lmax
        self.steady, x, self.steady_ok, self.steady_message = mp._steady
        c2 = mp.mapping.model.radius ** 2
        self.a = _unit_coefficients(L, e)
        mean = c2 * float(self.a @ x)
        M = coordinate_multipliers(L)
        r = sum(e[j] * (M[j] @ x) for j in range(3) if e[j] != 0) - mean * x
        r[0] = 0.0  # the mass of δA P∞ (zero to round-off)
        self.e, self.r, self.mean, self.x = e, r, mean, x
        self.var = c2 * float(self.a @ r)
        super().__init__(mp, np.flatnonzero(self.a[1:] != 0))  # only the blocks that A reads matter
        self.rb = r[1:][self.idx]
        self.ab = self.a[1:][self.idx]

    def inner(self, y: np.ndarray):
        """⟨A, y⟩ = c² a·y for a block vector y of zero mass (float for real y, complex for complex y)."""
        v = self.c * self.c * (self.ab @ y)
        return complex(v) if np.iscomplexobj(y) else float(v)

    # -- solves
    def plain_solve(self, om: float, rhs: np.ndarray) -> np.ndarray:
        """(iω - 𝓛')⁻¹ rhs on the block, a direct sparse LU (no split of the slow modes)."""
        if om == 0:
            return -self.lu.solve(rhs)
        A = (1j * om) * sp.identity(self.n_block, format="csc") - self.G
        return spla.splu(A.tocsc(), permc_spec="COLAMD").solve(rhs.astype(complex))

    def solve(self, om: float) -> tuple[np.ndarray, np.ndarray, float, list]:
        """u = (iω - 𝓛')⁻¹ (δA P∞) on the block and 𝓛'u, so τ_int = ⟨A, u(0)⟩/var and
        χ̃ = var - iω⟨A, u⟩ = -⟨A, 𝓛'u⟩; with the relative error estimate and notes (the spectral tail of u
        against √tol).  The slow part of 𝓛'u is V(WᵀV)⁻¹Rᵀ(iω - Rᵀ)⁻¹Wᵀr, without the ill-conditioned product."""
        r = self.rb
        notes: list[str] = []
        if self.p == 0:
            u = self.plain_solve(om, r)
            Gu = self.G @ u
            err = EPS * self.gnorm / max(abs(complex(-self.slowest, om)), 1e-300) if math.isfinite(self.slowest) else EPS
        else:
            V, W, WV = self.V, self.W, self.WV

            def project(v):
                return v - V @ np.linalg.solve(WV, W.T @ v)

            uf = project(self.plain_solve(om, project(r)))  # the fast part, its rounding along the slow modes removed
            RT = self.R.T
            s_ = np.linalg.solve(1j * om * np.eye(self.p) - RT if om else -RT, W.T @ r)  # (iω - Rᵀ)⁻¹ Wᵀ r
            u = uf + V @ np.linalg.solve(WV, s_)
            Gu = self.G @ uf + V @ np.linalg.solve(WV, RT @ s_)
            err = max(self.R_error, EPS * self.gnorm / self.fast_floor)
        return u, Gu, float(err), notes  # (its truncation error in lmax: MagnetProblem._compare)

    #: the extended Krylov space grows by this many vectors (half from 𝓛′⁻¹, half from 𝓛′) per step
    KRYLOV_STEP = 20
    #: and stops at this dimension (NOT CONVERGED beyond)
    KRYLOV_MAX = 600

    def _project(self, v: np.ndarray) -> np.ndarray:
        if not self.p:
            return v
        return v - self.V @ np.linalg.solve(self.WV, self.W.T @ v)

    def reduced_solves(self, oms: np.ndarray, *, checks: int = 2):
        """⟨A, u(ω)⟩ and ⟨A, 𝓛′u(ω)⟩ (complex (n,)) for u = (iω - 𝓛′)⁻¹ r at model frequencies ``oms``, with
        the relative error estimate, notes and a description.

        The fast part Pr (P = I - V(WᵀV)⁻¹Wᵀ, or I without slow modes) is solved on Q, an orthonormal basis of
        the extended Krylov space span{Pr, P𝓛′⁻¹Pr, P𝓛′Pr, (P𝓛′⁻¹)²Pr, …} (P after every step: the slow
        directions the real LU amplifies are removed), by the Galerkin model H = Qᵀ𝓛′Q = Z T Z* (complex Schur
        form once; per frequency one triangular solve), u_f ≈ Q Z (iω - T)⁻¹ Z*QᵀPr and 𝓛′u_f ≈ (𝓛′Q)(…).
        The space grows by :attr:`KRYLOV_STEP` until the model of two successive sizes agrees to tol·var(A) at
        every frequency; then ``checks`` frequencies (the largest last change and the highest) are compared with
        the direct split solve (:meth:`solve`).  The slow part is the exact p × p one of :meth:`solve`."""
        oms = np.asarray(oms, dtype=float)
        n = self.n_block
        r = self.rb
        rf = self._project(r)
        c2 = self.c * self.c
        var = self.var
        tol = self.mp.tol
        notes: list[str] = []
        nz = oms != 0

        def model(Q, GQ, sel):
            """(⟨A,u⟩, ⟨A,𝓛′u⟩) of the fast part at oms[sel]: batched dense solves (few frequencies)."""
            H = Q.T @ GQ
            b = Q.T @ rf
            M = 1j * oms[sel][:, None, None] * np.eye(H.shape[0])[None] - H[None]
            y = np.linalg.solve(M, np.broadcast_to(b, (M.shape[0], b.size))[..., None])[..., 0]
            return c2 * (y @ (self.ab @ Q)), c2 * (y @ (self.ab @ GQ))

        def model_all(Q, GQ):
            """The same at every frequency: complex Schur form H = Z T Z* once, one triangular solve per frequency."""
            H = Q.T @ GQ
            T, Z = sla.schur(H.astype(complex), output="complex")
            b = Z.conj().T @ (Q.T @ rf)
            aQ, aGQ = c2 * (self.ab @ Q) @ Z, c2 * (self.ab @ GQ) @ Z
            I = np.eye(T.shape[0])
            us, Gus = np.zeros(oms.size, complex), np.zeros(oms.size, complex)
            for i, om in enumerate(oms):
                y = sla.solve_triangular(1j * om * I - T, b, check_finite=False)
                us[i], Gus[i] = aQ @ y, aGQ @ y
            return us, Gus

        # the frequencies watched while the space grows: up to 32, log-spaced over the nonzero ones, both ends
        pos = np.flatnonzero(nz)
        if pos.size == 0:
            us = np.zeros(oms.size, complex)
            u2, g2 = self._add_slow(oms, us, us.copy())
            return u2, g2, self._floor_error(), notes, "zero frequency only"
        order = pos[np.argsort(oms[pos])]
        sel = np.unique(order[np.round(np.linspace(0, order.size - 1, min(32, order.size))).astype(int)])

        # the extended Krylov basis, grown in steps
        Q = np.zeros((n, min(n, self.KRYLOV_MAX) + 1))
        nrm = float(np.linalg.norm(rf))
        if nrm == 0:
            us = np.zeros(oms.size, complex)
            u2, g2 = self._add_slow(oms, us, us.copy())
            return u2, g2, self._floor_error(), notes, "no fast part"
        Q[:, 0] = rf / nrm
        k = 1
        lo = hi = Q[:, 0]
        done_lo = done_hi = False
        prev = None
        change = math.inf
        arg = int(sel[0])
        while True:
            target = min(k + self.KRYLOV_STEP, Q.shape[1] - 1, n - self.p)
            while k < target and not (done_lo and done_hi):
                for kind in (0, 1):
                    if k >= target or (done_lo if kind == 0 else done_hi):
                        continue
                    v = self._project(self.lu.solve(lo) if kind == 0 else self.G @ hi)
                    v0 = float(np.linalg.norm(v))
                    for _ in range(2):
                        v = v - Q[:, :k] @ (Q[:, :k].T @ v)
                    nv = float(np.linalg.norm(v))
                    if not nv > 1e-12 * v0:  # the sequence spans an invariant subspace: exact on it
                        if kind == 0:
                            done_lo = True
                        else:
                            done_hi = True
                        continue
                    Q[:, k] = v / nv
                    if kind == 0:
                        lo = Q[:, k]
                    else:
                        hi = Q[:, k]
                    k += 1
            Qk = Q[:, :k]
            GQ = np.asarray(self.G @ Qk)
            _, Gs = model(Qk, GQ, sel)
            exhausted = (done_lo and done_hi) or k >= n - self.p
            if prev is not None:
                d = np.abs(Gs - prev)
                change = float(d.max()) / var
                arg = int(sel[int(np.argmax(d))])
            prev = Gs
            if change <= 0.5 * tol or exhausted or k >= min(n, self.KRYLOV_MAX):  # ½: χ's error is twice this (|χ| ≥ var/2)
                break
        if exhausted:
            change = 0.0  # the space is invariant (or all of the fast block): the model is exact up to rounding
        us, Gus = model_all(Qk, GQ)
        dim = k
        if not (change <= 0.5 * tol or exhausted):
            notes.append(f"the reduced model did not settle at dimension {dim}: last change {change:.2g} of var(A) > tol/2 = {0.5 * tol:g}")
        us, Gus = self._add_slow(oms, us, Gus)
        # checks against the direct split solve
        cand = [arg, int(np.argmax(oms))] + [int(i) for i in np.argsort(-oms)]
        idx: list[int] = []
        for i in cand:
            if oms[i] != 0 and i not in idx:
                idx.append(i)
            if len(idx) >= checks:
                break
        dev = 0.0
        for i in idx:
            u, Gu, _, nt = self.solve(float(oms[i]))
            dev = max(dev, abs(self.inner(u) - us[i]) * oms[i] / var, abs(self.inner(Gu) - Gus[i]) / var)
            notes.extend(x for x in nt if x not in notes)
        err = max(self._floor_error(), dev, change if math.isfinite(change) else 0.0)
        detail = (f"reduced model of dimension {dim} (extended Krylov on a block of {n} unknowns), "
                  f"last change {change:.1g}, {len(idx)} direct check(s) within {dev:.1g} of var(A)")
        return us, Gus, float(err), notes, detail

    def _floor_error(self) -> float:
        if self.p:
            return max(self.R_error, EPS * self.gnorm / self.fast_floor)
        return EPS * self.gnorm / max(self.slowest, 1e-300) if math.isfinite(self.slowest) else EPS

    def _add_slow(self, oms, us, Gus):
        if not self.p:
            return us, Gus
        RT = self.R.T
        Wr = self.W.T @ self.rb
        aV = self.c * self.c * (self.ab @ self.V)
        us, Gus = us.copy(), Gus.copy()
        for i, om in enumerate(oms):
            s_ = np.linalg.solve(1j * om * np.eye(self.p) - RT if om else -RT, Wr)
            z = np.linalg.solve(self.WV, s_)
            us[i] += aV @ z
            Gus[i] += aV @ np.linalg.solve(self.WV, RT @ s_)
        return us, Gus

    def effective_time(self) -> tuple[float, float]:
        """τ_ef = var / -⟨A, 𝓛(δA P∞)⟩ (model time) and the relative difference to the Dirichlet form
        ½Σ S_ab ∫ (L_a A)(L_b A) P∞ dA of the same derivative (evaluated on the steady state by quadrature)."""
        d = -self.inner(self.G @ self.rb)
        # Dirichlet form: for A = e·n, L_a A = e·(e_a × n) = (n × e)_a
        from fokker_planck.geometry.harmonics import SphereBasis

        grid = SphereBasis(lmax=self.op.lmax, radius=self.c, extra_degree=4)
        P = grid.grid_values(self.x)
        n = grid.unit_points
        nxe = np.cross(n, self.e)
        S = self.model.noise.covariance
        dq = 0.5 * float(np.sum(_grid_weights(grid) * P * np.einsum("...a,ab,...b->...", nxe, S, nxe)))
        return self.var / d, abs(d - dq) / abs(dq)

    def direct_rhs(self) -> np.ndarray:
        """𝓛₁P∞ on the block: the drift of h₁ = -(σ²/2θ) e·Π/c (the probe per unit ξ₁ = μB₁/kT) applied to P∞."""
        from fokker_planck.spectral.sphere.operator import FokkerPlanckOperator

        m = self.model
        sig2 = float(np.trace(m.noise.covariance)) / 3.0
        h1 = QuadraticHamiltonian(matrix=np.zeros((3, 3)), field=-(sig2 / (2 * m.dissipation.theta)) * self.e / self.c)
        probe = Model(hamiltonian=h1, noise=m.noise, dissipation=m.dissipation, radius=m.radius)
        D1 = FokkerPlanckOperator(probe, lmax=self.op.lmax).drift_matrix
        r1 = D1 @ self.x
        return r1[1:][self.idx]


def _grid_weights(grid) -> np.ndarray:
    """Area weights (nlat, nphi) of a SphereBasis grid (Gauss–Legendre in cos ϑ, uniform in φ), without SHTns."""
    x, w = np.polynomial.legendre.leggauss(grid.nlat)
    if not np.allclose(x[::-1], grid.cos_theta, rtol=0, atol=1e-12):
        raise AssertionError("the grid is not the Gauss–Legendre grid")
    return np.outer(w[::-1], np.full(grid.nphi, 2.0 * np.pi / grid.nphi)) * grid.radius**2


def _gmres(apply, precondition, b: np.ndarray, *, rtol: float, maxiter: int) -> tuple[np.ndarray, int]:
    """x ≈ A⁻¹b (complex (N,)) by GMRES with the right preconditioner M (x = M z; Arnoldi on AM, classical
    Gram–Schmidt twice), stopping when the least-squares residual is ≤ rtol‖b‖ or after ``maxiter`` steps."""
    nb = float(np.linalg.norm(b))
    if nb == 0:
        return np.zeros_like(b), 0
    V = np.zeros((maxiter + 1, b.size), complex)
    H = np.zeros((maxiter + 1, maxiter), complex)
    V[0] = b / nb
    g = np.zeros(maxiter + 1, complex)
    g[0] = nb
    y = np.zeros(0, complex)
    j = 0
    for j in range(maxiter):
        with np.errstate(over="ignore", invalid="ignore"):  # a useless preconditioner can overflow: caught below
            w = apply(precondition(V[j]))
            Vj = V[: j + 1]
            for _ in range(2):
                h = np.conj(Vj @ np.conj(w))
                w = w - h @ Vj
                H[: j + 1, j] += h
            H[j + 1, j] = np.linalg.norm(w)
        if not np.all(np.isfinite(H[: j + 2, j])):  # overflow: keep the last finite least-squares solution
            H[: j + 2, j] = 0.0
            j -= 1
            break
        if H[j + 1, j] > 0:
            V[j + 1] = w / H[j + 1, j]
        y, *_ = np.linalg.lstsq(H[: j + 2, : j + 1], g[: j + 2], rcond=None)
        if np.linalg.norm(H[: j + 2, : j + 1] @ y - g[: j + 2]) <= rtol * nb or H[j + 1, j] == 0:
            break
    if y.size == 0:
        return np.zeros_like(b), max(j + 1, 0)
    return precondition(V[: y.size].T @ y), j + 1


def _block_inverse(solve, n: int, q: int, *, seed: int, iters: int, converge: bool = False) -> np.ndarray | None:
    """Orthonormal (n, q) basis of the dominant invariant subspace of the inverse (block inverse iteration)."""
    Q = np.linalg.qr(np.random.default_rng(seed).standard_normal((n, q)))[0]
    for _ in range(iters):
        Z = np.column_stack([solve(np.ascontiguousarray(Q[:, j])) for j in range(q)])
        Qn = np.linalg.qr(Z)[0]
        change = float(np.linalg.norm(Qn - Q @ (Q.T @ Qn)))
        Q = Qn
        if converge and change < 1e-14 * math.sqrt(q):
            return Q
    return None if converge else Q
