"""Densities on S²_c: the exact invariant measures of docs/maths.md §5 and initial densities.

All densities are with respect to the area element dA of S²_c and satisfy ∫ P dA = 1.

* Gibbs:  P∞(Π) = exp(-β h(Π)) / Z,  Z = ∫ exp(-β h) dA  (β = 0: uniform, 1/(4πc²)); Z to
  round-off by one polynomial rule with an a-priori error bound where that is cheap (a quadratic
  h of moderate β·range(h), :func:`_polynomial_normaliser`), else by an adaptive cubature.
* von Mises–Fisher bump with mean direction μ and concentration κ ≥ 0:
  P(Π) = κ exp(κ μ·n) / (4π c² sinh κ),  n = Π/c.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Callable

import numpy as np
from scipy import special

from fokker_planck.checks import real
from fokker_planck.geometry.harmonics import SphereBasis
from fokker_planck.errors import InvalidParameterError, InvalidTypeError, SolverError
from fokker_planck.systems.model import Hamiltonian, Model
from fokker_planck.geometry.quadrature import _first_level_nodes, adaptive_sphere_cubature
from fokker_planck.geometry.resolution import TAIL_DEGREES

__all__ = [
    "GibbsDensity",
    "exact_invariant_density",
    "uniform_coefficients",
    "von_mises_fisher",
    "von_mises_fisher_coefficients",
    "von_mises_fisher_degree_norms",
    "von_mises_fisher_lmax",
    "function_coefficients",
    "check_density_coefficients",
    "MASS_TOLERANCE",
]

#: How far from 1 the mass of a user density may be before it is refused.
MASS_TOLERANCE = 1e-8


def _least_energy(hamiltonian: Hamiltonian, starts: np.ndarray, radius: float, *, beta: float, steps: int = 60) -> float:
    """min h on S²_c by projected gradient descent (adaptive steps, then a retraction to the sphere)
    from several starts (k, 3), to within about 0.01/β (all the normaliser needs: exp(-β(h - h₀))
    then peaks at about 1); the least value seen is returned (never above the starts')."""
    X = np.array(starts, dtype=float)
    hx = hamiltonian.value(X)
    best = float(np.min(hx))
    step = np.full(len(X), 0.1 * radius)
    for _ in range(steps):
        g = hamiltonian.gradient(X)
        n = X / radius
        g = g - np.sum(g * n, axis=1, keepdims=True) * n  # tangent part
        gn = np.linalg.norm(g, axis=1, keepdims=True)
        if np.all(gn[:, 0] * step < 0.01 / max(beta, 1e-300)) or np.all(step < 1e-14 * radius):
            break
        Y = X - step[:, None] * g / np.maximum(gn, 1e-300)
        Y *= radius / np.linalg.norm(Y, axis=1, keepdims=True)
        hy = hamiltonian.value(Y)
        better = hy < hx
        X[better], hx[better] = Y[better], hy[better]
        step = np.where(better, step * 1.5, step * 0.5)
        best = min(best, float(np.min(hx)))
    return best


#: the relative error bound below which the polynomial rule gives the Gibbs normaliser (far below round-off)
_POLY_Z_BOUND = 1e-18
#: the largest n tried for it (a rule exact to degree 2n - 1, 4n² nodes); beyond, the adaptive cubature is cheaper
_POLY_Z_MAX_ORDER = 64


def _polynomial_rule(degree: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Points (M, 3) and positive area weights (M,) on S²_c exact for spherical polynomials of degree ≤ ``degree`` = D.

    Clenshaw–Curtis in z = cos ϑ (N = D + 1 nodes cos(kπ/D), weights in closed form, to
    round-off) times the trapezoid rule in φ (D + 1 nodes).  The trapezoid integrates e^{imφ}
    exactly for |m| ≤ D (to 0 for m ≠ 0); what is left of a harmonic of even order m ≤ D is
    (1 - z²)^{m/2} times a polynomial, of degree ≤ D in z, which Clenshaw–Curtis integrates exactly.
    """
    D = max(int(degree), 1)
    k = np.arange(D + 1)
    theta = k * (math.pi / D)
    j = np.arange(1, D // 2 + 1)
    b = np.where(2 * j == D, 1.0, 2.0) / (4.0 * j * j - 1.0)
    wz = (1.0 - b @ np.cos(2.0 * np.outer(j, theta))) * np.where((k == 0) | (k == D), 1.0, 2.0) / D
    z, st = np.cos(theta), np.sin(theta)
    phi = (2.0 * math.pi / (D + 1)) * np.arange(D + 1)
    pts = np.empty((D + 1, D + 1, 3))
    pts[..., 0] = np.outer(st, np.cos(phi))
    pts[..., 1] = np.outer(st, np.sin(phi))
    pts[..., 2] = z[:, None]
    wts = np.repeat(wz * (2.0 * math.pi / (D + 1)) * radius**2, D + 1)
    return radius * pts.reshape(-1, 3), wts


def _polynomial_normaliser(hamiltonian: Hamiltonian, beta: float, radius: float) -> tuple[float, float, int] | None:
    """(h_lo, log ∫ exp(-β(h - h_lo)) dA, nodes) by one rule of :func:`_polynomial_rule`, when a quadratic
    h is smooth enough against 1/β for it to be exact to round-off; else None.

    With h = ½Π·AΠ + b·Π on S²_c, h ∈ [h_lo, h_hi] = [½c²λ_lo - c|b|, ½c²λ_hi + c|b|], where
    [λ_lo, λ_hi] holds the eigenvalues of A (Gershgorin's discs: exact for a diagonal A).  Put
    h_c = (h_lo + h_hi)/2, t = β(h_hi - h_lo)/2 and g = -β(h - h_c), |g| ≤ t.  A rule exact to
    degree 2n - 1 with positive weights of sum 4πc² integrates the terms g^k/k!, k < n, of e^g
    exactly (g^k has degree ≤ 2k); the rest, of sup ≤ Σ_{k≥n} t^k/k! ≤ e^t tⁿ/n!, errs by at
    most twice 4πc² times that, against ∫e^g dA ≥ 4πc² e^{-t}: relative error ≤ 2 e^{2t} tⁿ/n!.
    The least n with a bound ≤ 1e-18 is used (none above n = 64).
    """
    qf = hamiltonian.quadratic_form()
    if qf is None:
        return None
    A, b = (np.asarray(q, dtype=float).tolist() for q in qf)  # (3 × 3 and 3 numbers: plain Python)
    off = [(abs(A[i][0]) + abs(A[i][1]) + abs(A[i][2])) - abs(A[i][i]) for i in range(3)]  # Gershgorin: the eigenvalues
    lam_lo, lam_hi = min(A[i][i] - off[i] for i in range(3)), max(A[i][i] + off[i] for i in range(3))  # lie in ∪ [A_ii ∓ off_i]
    c = float(radius)
    reach = c * math.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2])
    h_lo, h_hi = 0.5 * c * c * lam_lo - reach, 0.5 * c * c * lam_hi + reach
    t = 0.5 * beta * (h_hi - h_lo)
    if not math.isfinite(t):
        return None
    log_term = math.log(2.0) + 2.0 * t  # log of 2 e^{2t} tⁿ/n!, from n = 0
    for n in range(1, _POLY_Z_MAX_ORDER + 1):
        log_term += math.log(t / n) if t > 0 else -math.inf
        if log_term <= math.log(_POLY_Z_BOUND):
            break
    else:
        return None
    D = 2 * n - 1
    pts, wts = _polynomial_rule(D, c)
    z = float(np.sum(wts * np.exp(-beta * (hamiltonian.value(pts) - h_lo))))
    if not (math.isfinite(z) and z > 0):
        return None
    return h_lo, math.log(z), (D + 1) ** 2


@dataclass(frozen=True)
class GibbsDensity:
    """P(Π) = exp(-β h(Π))/Z on S²_c,  Z = ∫ exp(-βh) dA, normalised against the area element.

    Z is computed when first needed (:attr:`log_z`): for a quadratic h of moderate β·(range of h),
    by one polynomial rule with an error bound below round-off (:func:`_polynomial_normaliser`, a fraction
    of a millisecond); otherwise by :func:`adaptive_sphere_cubature` of exp(-β(h - h₀)) (h₀ the
    least h seen on a first grid, so nothing overflows): exact to round-off for peaked laws too
    (β up to 1000 and beyond), in milliseconds.
    """

    hamiltonian: Hamiltonian
    beta: float
    radius: float

    def __post_init__(self) -> None:
        if isinstance(self.beta, bool) or not isinstance(self.beta, (int, float, np.floating)) or not (math.isfinite(self.beta) and self.beta >= 0):
            raise InvalidParameterError(f"beta must be finite and >= 0, got {self.beta!r}")
        object.__setattr__(self, "beta", float(self.beta))
        object.__setattr__(self, "radius", real("radius", self.radius, minimum=0.0, strict=True))

    @classmethod
    def build(cls, *, hamiltonian: Hamiltonian, beta: float, radius: float) -> "GibbsDensity":
        """The Gibbs density (kept for callers of earlier versions; the normaliser is lazy)."""
        return cls(hamiltonian=hamiltonian, beta=beta, radius=radius)

    @cached_property
    def _cubature(self):
        # h₀: the least h, found from the best of the first 6 × 16² nodes by projected gradient
        # descent on the orbit, so that exp(-β(h - h₀)) ≤ 1 nearly everywhere and is O(1) at the peak
        first, _ = _first_level_nodes(self.radius)
        h_first = self.hamiltonian.value(first)
        pts, h = first.reshape(-1, 3), h_first.reshape(-1)
        h0 = _least_energy(self.hamiltonian, pts[np.argsort(h)[:8]], self.radius, beta=self.beta)
        beta = self.beta

        def integrand(p):  # (the first level's h is known already)
            return np.exp(-beta * ((h_first if p is first else self.hamiltonian.value(p)) - h0))

        p, w, fv, levels = adaptive_sphere_cubature(integrand, radius=self.radius)
        z = float(np.sum(w * fv))
        if not (math.isfinite(z) and z > 0 and np.max(fv) >= 0.5):
            raise SolverError(
                f"the Gibbs normaliser of beta = {self.beta:g} is out of reach of the adaptive cubature (its peak, of width "
                f"about {1 / math.sqrt(max(self.beta, 1e-300)):.2g}/sqrt(curvature of h), fell between the nodes); "
                "expected a smaller beta, or a smaller range of h"
            )
        return h0, math.log(z), p, w, levels

    @cached_property
    def _normaliser(self) -> tuple[float, float, int, str]:
        """(h_shift, log Z, nodes, how): one polynomial rule where it is exact to round-off
        (:func:`_polynomial_normaliser`: a quadratic h with β·(range of h) moderate), else the
        adaptive cubature."""
        fast = _polynomial_normaliser(self.hamiltonian, self.beta, self.radius)
        if fast is not None:
            return fast + (f"polynomial rule, {fast[2]} nodes, round-off",)
        h0, log_z, _, w, _ = self._cubature
        return h0, log_z, int(w.size), f"adaptive cubature, {w.size} nodes, round-off"

    @property
    def h_shift(self) -> float:
        """The shift of h in the normaliser (at or below the least h, so nothing overflows)."""
        return self._normaliser[0]

    @property
    def log_z(self) -> float:
        """log ∫ exp(-β(h - h_shift)) dA."""
        return self._normaliser[1]

    @property
    def quadrature_nodes(self) -> int:
        """Number of nodes the normaliser used."""
        return self._normaliser[2]

    def __call__(self, Pi: np.ndarray) -> np.ndarray:
        """Density values at points Π (..., 3) on the orbit."""
        return np.exp(-self.beta * (self.hamiltonian.value(Pi) - self.h_shift) - self.log_z)

    @property
    def is_uniform(self) -> bool:
        return self.beta == 0.0

    def expectation(self, f: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """∫ f P dA on the nodes of the adaptive cubature of exp(-βh) (f smooth, maps (M, 3) → (M, ...))."""
        _, _, pts, w, _ = self._cubature
        vals = np.asarray(f(pts))
        return np.tensordot(w * self(pts), vals, axes=(0, 0))

    def describe(self) -> dict:
        return {"law": "uniform" if self.is_uniform else "gibbs", "beta": self.beta, "log_Z": self.log_z - self.beta * self.h_shift, "normaliser": self._normaliser[3]}


def exact_invariant_density(model: Model) -> GibbsDensity | None:
    """The invariant density docs/maths.md §5 gives for this model, or None when none is known."""
    beta = model.gibbs_beta
    if beta is None:
        return None
    return GibbsDensity.build(hamiltonian=model.hamiltonian, beta=beta, radius=model.radius)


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


def von_mises_fisher_degree_norms(kappa: float, lmax: int) -> np.ndarray:
    """‖x_l‖ / ‖x‖ of the von Mises–Fisher bump, l = 0 … lmax, shape (lmax + 1,) (rotation invariant).

    About its mean the bump is zonal: κe^{κw}/(4π sinh κ) = Σ_l a_l Y_l0 with
    a_l ∝ √(2l+1) I_{l+½}(κ) (modified Bessel); ‖x‖² = Σ a_l² = κ coth κ / (4π) on the
    unit sphere.  Computed with exponentially scaled Bessel functions (no overflow).
    """
    k = float(kappa)
    l = np.arange(lmax + 1)
    if k == 0:
        return (l == 0).astype(float)
    # a_l = √(4π(2l+1)) i_l(κ) κ/(4π sinh κ),  i_l(κ) = √(π/(2κ)) I_{l+½}(κ)
    a = np.sqrt(4 * math.pi * (2 * l + 1)) * math.sqrt(math.pi / (2 * k)) * special.ive(l + 0.5, k) * k / (2 * math.pi * -math.expm1(-2 * k))
    total = math.sqrt(k / math.tanh(k) / (4 * math.pi)) if k < 350 else math.sqrt(k / (4 * math.pi))
    return a / total


def von_mises_fisher_lmax(kappa: float, *, tol: float) -> int:
    """The least degree at which the bump's spectral tail (:mod:`fokker_planck.geometry.resolution`) is ≤ ``tol``."""
    k = real("kappa", kappa, minimum=0.0)
    n = int(min(10**6, 20 + 4 * math.sqrt(k * max(1.0, math.log(1.0 / tol))) + 1))
    d2 = von_mises_fisher_degree_norms(k, n) ** 2
    tails = np.sqrt(np.convolve(d2, np.ones(TAIL_DEGREES))[: n + 1])  # tails[L]: the top TAIL_DEGREES degrees of degree L
    ok = np.flatnonzero(tails <= tol)
    return int(ok[0]) if ok.size else n


def von_mises_fisher_coefficients(basis: SphereBasis, *, mean, kappa: float, tol: float | None = None) -> np.ndarray:
    """Projection of a von Mises–Fisher bump onto the basis (degree ≤ lmax), mass exactly 1.

    The projection truncates the bump at degree lmax; its error decays like the degree
    norms of exp(κ μ·n) (:func:`von_mises_fisher_degree_norms`), once lmax ≳ √(2κ log(1/tol)).
    With ``tol``, a bump whose spectral tail at this lmax exceeds ``tol`` is refused
    (InvalidParameterError naming the lmax that would resolve it).
    """
    k = real("kappa", kappa, minimum=0.0)
    if tol is not None:
        d = von_mises_fisher_degree_norms(k, basis.lmax)
        tail = float(np.sqrt(np.sum(d[-TAIL_DEGREES:] ** 2)))
        if not tail <= tol:
            need = von_mises_fisher_lmax(k, tol=tol)
            raise InvalidParameterError(
                f"a von Mises-Fisher start with kappa = {kappa!r} is not resolved at lmax {basis.lmax} "
                f"(spectral tail {tail:.2g} > tol {tol:g}); expected a smaller kappa or lmax >= {need}"
            )
    f = von_mises_fisher(mean=mean, kappa=k, radius=basis.radius)
    x = basis.analysis(f(basis.points))
    x[0] = 1.0 / (basis.radius**2 * math.sqrt(4 * math.pi))  # the exact l = 0 coefficient
    return x


def check_density_coefficients(basis: SphereBasis, x, *, tol: float = MASS_TOLERANCE,
                               name: str = "coefficients") -> np.ndarray:
    """Validate user coefficients (argument ``name``): right shape, finite, ∫ P dA = 1 within ``tol``."""
    x = basis.check_coefficients(x, name=name)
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
