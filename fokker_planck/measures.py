"""Densities on S²_c: the exact invariant measures of MATH.md §4 and initial densities.

All densities are with respect to the area element dA of S²_c and satisfy ∫ P dA = 1.

* Gibbs:  P∞(Π) = exp(-β h(Π)) / Z,  Z = ∫ exp(-β h) dA  (β = 0: uniform, 1/(4πc²)).
* von Mises–Fisher bump with mean direction μ and concentration κ ≥ 0:
  P(Π) = κ exp(κ μ·n) / (4π c² sinh κ),  n = Π/c.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Callable

import numpy as np

from .arguments import real
from .basis import SphereBasis
from .errors import InvalidParameterError, InvalidTypeError
from .model import Hamiltonian, Model

__all__ = [
    "sphere_quadrature",
    "GibbsDensity",
    "exact_invariant_density",
    "uniform_coefficients",
    "von_mises_fisher",
    "von_mises_fisher_coefficients",
    "function_coefficients",
    "check_density_coefficients",
    "MASS_TOLERANCE",
]

#: How far from 1 the mass of a user density may be before it is refused.
MASS_TOLERANCE = 1e-8


@lru_cache(maxsize=32)
def _unit_quadrature(n: int) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(n)
    phi = 2.0 * np.pi * np.arange(2 * n) / (2 * n)
    st = np.sqrt(1.0 - x**2)
    pts = np.stack(
        [np.outer(st, np.cos(phi)), np.outer(st, np.sin(phi)), np.outer(x, np.ones_like(phi))], axis=-1
    ).reshape(-1, 3)
    wts = np.outer(w, np.full(2 * n, np.pi / n)).ravel()
    return pts, wts


def sphere_quadrature(*, n: int, radius: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre (n) × trapezoid (2n) rule on S²_c: points (2n², 3), area weights (2n²,).

    Exact for spherical polynomials of degree ≤ 2n - 1.
    """
    pts, wts = _unit_quadrature(int(n))
    return radius * pts, radius**2 * wts


@dataclass(frozen=True)
class GibbsDensity:
    """P(Π) = exp(-β h(Π))/Z on S²_c, with Z from a quadrature refined to round-off."""

    hamiltonian: Hamiltonian
    beta: float
    radius: float
    log_z: float
    h_shift: float
    quadrature_nodes: int

    @classmethod
    def build(cls, *, hamiltonian: Hamiltonian, beta: float, radius: float, rtol: float = 1e-15) -> "GibbsDensity":
        if not (math.isfinite(beta) and beta >= 0):
            raise InvalidParameterError(f"beta must be finite and >= 0, got {beta!r}")
        n = 32
        pts, _ = sphere_quadrature(n=256, radius=radius)
        shift = float(np.min(hamiltonian.value(pts)))  # exp(-β(h - h_min)) ≤ 1: no overflow
        prev = None
        while True:
            pts, w = sphere_quadrature(n=n, radius=radius)
            z = float(np.sum(w * np.exp(-beta * (hamiltonian.value(pts) - shift))))
            if prev is not None and abs(z - prev) <= rtol * z * 4:
                break
            if n >= 2048:
                break
            prev = z
            n *= 2
        return cls(hamiltonian=hamiltonian, beta=float(beta), radius=float(radius), log_z=math.log(z), h_shift=shift, quadrature_nodes=n)

    def __call__(self, Pi: np.ndarray) -> np.ndarray:
        """Density values at points Π (..., 3) on the orbit."""
        return np.exp(-self.beta * (self.hamiltonian.value(Pi) - self.h_shift) - self.log_z)

    @property
    def is_uniform(self) -> bool:
        return self.beta == 0.0

    def expectation(self, f: Callable[[np.ndarray], np.ndarray], *, n: int | None = None) -> np.ndarray:
        """∫ f P dA by the same refined quadrature (f maps (M, 3) → (M, ...))."""
        pts, w = sphere_quadrature(n=n or self.quadrature_nodes, radius=self.radius)
        vals = np.asarray(f(pts))
        return np.tensordot(w * self(pts), vals, axes=(0, 0))

    def describe(self) -> dict:
        return {"law": "uniform" if self.is_uniform else "gibbs", "beta": self.beta, "log_Z": self.log_z + 0.0}


def exact_invariant_density(model: Model) -> GibbsDensity | None:
    """The invariant density MATH.md §4 gives for this model, or None when none is known."""
    beta = model.gibbs_beta
    if beta is None:
        return None
    return GibbsDensity.build(hamiltonian=model.hamiltonian, beta=beta, radius=model.casimir)


def uniform_coefficients(basis: SphereBasis) -> np.ndarray:
    """Coefficients of the uniform density 1/(4πc²)."""
    return basis.constant(1.0 / (4.0 * math.pi * basis.radius**2))


def _unit_vector(name: str, v) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidTypeError(f"{name} must be a 3-vector, got {v!r}") from exc
    if a.shape != (3,):
        raise InvalidTypeError(f"{name} must be a 3-vector, got shape {a.shape}")
    nrm = float(np.linalg.norm(a))
    if not math.isfinite(nrm) or nrm == 0:
        raise InvalidParameterError(f"{name} must be a finite non-zero vector, got {a.tolist()}")
    return a / nrm


def von_mises_fisher(*, mean, kappa: float, radius: float) -> Callable[[np.ndarray], np.ndarray]:
    """The von Mises–Fisher density on S²_c as a callable of points (..., 3)."""
    mu = _unit_vector("mean", mean)
    k = real("kappa", kappa, minimum=0.0)
    c = float(radius)

    def density(Pi: np.ndarray) -> np.ndarray:
        n = np.asarray(Pi, dtype=float) / c
        if k == 0:
            return np.full(n.shape[:-1], 1.0 / (4 * math.pi * c * c))
        # κ e^{κ(μ·n - 1)} / (2π c² (1 - e^{-2κ})): stable for large κ
        return k * np.exp(k * (n @ mu - 1.0)) / (2 * math.pi * c * c * -math.expm1(-2 * k))

    return density


def von_mises_fisher_coefficients(basis: SphereBasis, *, mean, kappa: float) -> np.ndarray:
    """Projection of a von Mises–Fisher bump onto the basis (degree ≤ lmax), mass exactly 1.

    The projection truncates the bump at degree lmax; its error decays like the
    coefficients of exp(κ μ·n), i.e. faster than any power once lmax ≳ e κ / 2.
    """
    f = von_mises_fisher(mean=mean, kappa=kappa, radius=basis.radius)
    x = basis.analysis(f(basis.points))
    x[0] = 1.0 / (basis.radius**2 * math.sqrt(4 * math.pi))  # the exact l = 0 coefficient
    return x


def check_density_coefficients(basis: SphereBasis, x, *, tol: float = MASS_TOLERANCE) -> np.ndarray:
    """Validate user coefficients: right shape, finite, ∫ P dA = 1 within ``tol``."""
    x = basis.check_coefficients(x)
    if not np.all(np.isfinite(x)):
        raise InvalidParameterError("density coefficients must be finite")
    mass = basis.mass(x)
    if abs(mass - 1.0) > tol:
        raise InvalidParameterError(f"the density integrates to {mass!r} over the orbit; expected 1 (within {tol:g})")
    return x


def function_coefficients(basis: SphereBasis, f: Callable[[np.ndarray], np.ndarray], *, tol: float = MASS_TOLERANCE) -> np.ndarray:
    """Project a user density f(Π) (vectorised over (..., 3)) onto the basis; it must integrate to 1."""
    vals = np.asarray(f(basis.points), dtype=float)
    if vals.shape != (basis.nlat, basis.nphi):
        raise InvalidTypeError(f"the density function must return shape {(basis.nlat, basis.nphi)} for points of shape {basis.points.shape}, got {vals.shape}")
    if not np.all(np.isfinite(vals)):
        raise InvalidParameterError("the density function returned non-finite values")
    return check_density_coefficients(basis, basis.analysis(vals), tol=tol)
