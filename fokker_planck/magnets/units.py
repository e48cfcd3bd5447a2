"""A magnet in SI units: anisotropies, the particle, its mapping onto the model (docs/maths.md §15.1–15.2)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fokker_planck.checks import finite_array, real
from fokker_planck.errors import InvalidParameterError, InvalidTypeError
from fokker_planck.systems.model import (
    Dissipation,
    FunctionHamiltonian,
    Model,
    Noise,
    QuadraticHamiltonian,
)

__all__ = ["ELECTRON_GYROMAGNETIC_RATIO", "BOLTZMANN", "MU_0", "UniaxialAnisotropy", "CubicAnisotropy", "TensorAnisotropy", "Magnet", "MagnetModel"]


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
