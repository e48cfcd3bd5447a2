"""One description of a stochastic Lie–Poisson system on the coadjoint sphere of so(3).

The same :class:`Model` drives the spectral Fokker–Planck solver and the Monte Carlo
sampler.  The Stratonovich SDE (docs/maths.md §3) is

    dΠ = [Π × ∇h + D_θ(Π)] dt + Σ_i Π × σ_i ∘ dW_i,     |Π| = c,

with the dissipative drift D_θ either the Casimir double bracket θ Π × (Π × ∇h)
(``form="casimir"``) or the noise-matched drift -θ D ∇h, D = Σ_i a_i a_iᵀ,
a_i = Π × σ_i (``form="noise-matched"``).  Every term is a rotation of Π:

    dΠ = (ω(Π) dt - Σ_i σ_i ∘ dW_i) × Π,

    ω = -∇h - θ Π × ∇h                       (casimir),
    ω = -∇h + θ Σ_i ((Π × σ_i)·∇h) σ_i       (noise-matched),

which is how both the solver and the sampler consume the model (:meth:`Model.omega`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable, Literal, Protocol, runtime_checkable

import numpy as np

from fokker_planck.checks import finite_array as _finite_array
from fokker_planck.checks import integer, real
from fokker_planck.errors import InvalidParameterError, InvalidTypeError
from fokker_planck.schema import DISSIPATION_FORMS, HEAVY_TOP_CASIMIRS
from fokker_planck.geometry.orbits import HeavyTopOrbit, Sphere

__all__ = [
    "Hamiltonian",
    "QuadraticHamiltonian",
    "FunctionHamiltonian",
    "rigid_body",
    "Noise",
    "Dissipation",
    "Model",
    "LEVI_CIVITA",
    "DISSIPATION_FORMS",
    "HeavyTop",
    "HEAVY_TOP_CASIMIRS",
    "RADIUS_RANGE",
    "NOISE_RANGE",
]

#: ε_ijk as a (3, 3, 3) array.
LEVI_CIVITA = np.zeros((3, 3, 3))
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    LEVI_CIVITA[_i, _j, _k] = 1.0
    LEVI_CIVITA[_i, _k, _j] = -1.0

#: the nonzero ε_jae with j ≠ a as (j, a, e, ε_jae), e = 3 - j - a
_EPSILON_TERMS = tuple((j, a, 3 - j - a, float(LEVI_CIVITA[j, a, 3 - j - a])) for j in range(3) for a in range(3) if j != a)

#: admissible radii c = |Π| of the orbit: c⁴ and c⁻⁴ stay finite normal floats
RADIUS_RANGE = (1e-75, 1e75)
#: admissible sizes of the largest noise-vector component: its square (the covariance S, the diffusion
#: rates ½σ²l(l+1)) stays a finite normal float, with room for the factors of the operator
NOISE_RANGE = (1e-150, 1e150)


def check_noise_scale(vectors: np.ndarray) -> None:
    """Refuse noise vectors whose largest component is outside :data:`NOISE_RANGE` (InvalidParameterError)."""
    big = float(np.max(np.abs(vectors)))
    if not NOISE_RANGE[0] <= big <= NOISE_RANGE[1]:
        raise InvalidParameterError(
            f"noise sigma = {big!r} (the largest noise-vector component) is outside [{NOISE_RANGE[0]:g}, {NOISE_RANGE[1]:g}]: "
            "the covariance S = sigma^2 and the rates derived from it must stay finite, non-zero normal floats")


@runtime_checkable
class Hamiltonian(Protocol):
    """A smooth Hamiltonian h(Π) on R³.

    ``value(Pi)`` and ``gradient(Pi)`` take arrays of shape (..., 3) and return shapes
    (...) and (..., 3).  ``degree`` is the polynomial degree of h in Π (the solver
    dealiases products with ∇h exactly up to it); ``quadratic_form`` returns (A, b) with
    h = ½ Π·AΠ + b·Π when h has that form, else None.
    """

    degree: int

    def value(self, Pi: np.ndarray) -> np.ndarray: ...

    def gradient(self, Pi: np.ndarray) -> np.ndarray: ...

    def quadratic_form(self) -> tuple[np.ndarray, np.ndarray] | None: ...


@dataclass(frozen=True)
class QuadraticHamiltonian:
    """h(Π) = ½ Π·AΠ + b·Π with A symmetric (any sign) and b a constant field.

    Covers the rigid body (A = I⁻¹, b = 0) and magnets with uniaxial or easy-plane
    anisotropy in a Zeeman field.
    """

    matrix: np.ndarray
    field: np.ndarray = field(default_factory=lambda: np.zeros(3))
    degree: int = 2

    def __post_init__(self) -> None:
        # (9 + 3 numbers: plain Python, which costs less than numpy's first calls on such small arrays)
        A = _finite_array("matrix", self.matrix, (3, 3)).tolist()
        R = range(3)
        # |A - Aᵀ| ≤ atol entrywise (np.allclose with rtol = 0 on finite values)
        if not max(abs(A[i][j] - A[j][i]) for i in R for j in R) <= 1e-14 * max(1.0, *(abs(x) for row in A for x in row)):
            raise InvalidParameterError(f"matrix must be symmetric, got {A}")
        b = _finite_array("field", self.field, (3,)).tolist()
        S = [[0.5 * (A[i][j] + A[j][i]) for j in R] for i in R]  # the stored matrix, which the degree is read from
        sym = np.array(S)
        sym.setflags(write=False)
        field = np.array(b)
        field.setflags(write=False)
        object.__setattr__(self, "matrix", sym)
        object.__setattr__(self, "field", field)
        object.__setattr__(self, "degree", 2 if any(x != 0 for row in S for x in row) else (1 if any(x != 0 for x in b) else 0))

    def value(self, Pi: np.ndarray) -> np.ndarray:
        Pi = np.asarray(Pi, dtype=float)
        return 0.5 * np.einsum("...i,...i->...", Pi @ self.matrix, Pi) + Pi @ self.field

    def gradient(self, Pi: np.ndarray) -> np.ndarray:
        Pi = np.asarray(Pi, dtype=float)
        return Pi @ self.matrix + self.field

    def quadratic_form(self) -> tuple[np.ndarray, np.ndarray]:
        return self.matrix, self.field

    def describe(self) -> dict:
        return {"kind": "quadratic", "matrix": self.matrix.tolist(), "field": self.field.tolist()}


def rigid_body(inertia) -> QuadraticHamiltonian:
    """The free rigid body h = ½ Π·I⁻¹Π with principal moments ``inertia`` (3,), all > 0."""
    I = _finite_array("inertia", inertia, (3,)).tolist()
    if min(I) <= 0:
        raise InvalidParameterError(f"inertia must be three positive moments, got {I}")
    return QuadraticHamiltonian(matrix=[[1.0 / I[i] if i == j else 0.0 for j in range(3)] for i in range(3)])


@dataclass(frozen=True)
class FunctionHamiltonian:
    """A user Hamiltonian given by two vectorised callables.

    ``degree`` means what it means for every :class:`Hamiltonian`: the polynomial degree of
    h in Π (quartic anisotropy: 4).  For an h that is not a polynomial, the degree of the
    polynomial that equals it to round-off on the orbit.  The solver's dealiasing grid is
    exact for ω of degree ``degree - 1`` (+ 1 with dissipation), and the operator checks that
    ω has no spectral content beyond that degree (an InvalidParameterError names it).
    """

    value_fn: Callable[[np.ndarray], np.ndarray]
    gradient_fn: Callable[[np.ndarray], np.ndarray]
    degree: int = 8

    def __post_init__(self) -> None:
        if not callable(self.value_fn) or not callable(self.gradient_fn):
            raise InvalidTypeError("value_fn and gradient_fn must be callables of Pi (..., 3)")
        integer("degree", self.degree, minimum=0)

    def value(self, Pi: np.ndarray) -> np.ndarray:
        return np.asarray(self.value_fn(np.asarray(Pi, dtype=float)), dtype=float)

    def gradient(self, Pi: np.ndarray) -> np.ndarray:
        return np.asarray(self.gradient_fn(np.asarray(Pi, dtype=float)), dtype=float)

    def quadratic_form(self) -> None:
        return None

    def describe(self) -> dict:
        return {"kind": "function", "degree": int(self.degree)}


@dataclass(frozen=True)
class Noise:
    """Noise from linear stochastic potentials Φ_i = σ_i·Π: the vectors σ_i as rows (k, 3).

    The Fokker–Planck operator depends only on S = Σ_i σ_i σ_iᵀ (:attr:`covariance`).
    """

    vectors: np.ndarray

    def __post_init__(self) -> None:
        v = _finite_array("noise vectors", self.vectors)
        if v.ndim == 1 and v.shape == (3,):
            v = v[None, :]
        if v.ndim != 2 or v.shape[1] != 3:
            raise InvalidTypeError(f"noise vectors must have shape (k, 3), got shape {v.shape}")
        if v.shape[0] == 0:
            raise InvalidParameterError("noise needs at least one vector sigma_i, got none")
        if not (any(x != 0 for x in v.ravel().tolist()) if v.size <= 27 else v.any()):
            raise InvalidParameterError(f"noise vectors are all zero: {v.tolist()}; expected at least one non-zero")
        check_noise_scale(v)
        v = v.copy()
        v.setflags(write=False)
        object.__setattr__(self, "vectors", v)

    @classmethod
    def isotropic(cls, sigma: float) -> "Noise":
        """σ_i = σ e_i, i = 1, 2, 3 (σ > 0)."""
        s = real("sigma", sigma, minimum=0.0, strict=True)
        return cls(vectors=[[s if i == j else 0.0 for j in range(3)] for i in range(3)])

    @cached_property
    def covariance(self) -> np.ndarray:
        """S = Σ_i σ_i σ_iᵀ, shape (3, 3) (read-only).  When no two vectors share an axis and each lies
        along one (isotropic or axis-aligned noise), S is diagonal with the single squares σ_ij²: built
        so in plain Python (the same numbers as the matrix product; no first matmul in a fresh process)."""
        if self._axis_aligned and all(sum(1 for row in self._rows if row[j] != 0) <= 1 for j in range(3)):
            S = np.zeros((3, 3))
            for row in self._rows:
                for j, x in enumerate(row):
                    if x != 0:
                        S[j, j] = x * x
        else:
            S = self.vectors.T @ self.vectors
        S.setflags(write=False)
        return S

    @cached_property
    def _rows(self) -> list:
        """The vectors as lists of floats (k × 3)."""
        return self.vectors.tolist()

    @cached_property
    def _axis_aligned(self) -> bool:
        """Whether every vector has at most one nonzero component."""
        return all(sum(1 for x in row if x != 0) <= 1 for row in self._rows)

    @cached_property
    def isotropic_sigma(self) -> float | None:
        """σ if S = σ² 𝟙 (to round-off), else None."""
        S = self.covariance.tolist()
        s2 = (S[0][0] + S[1][1] + S[2][2]) / 3.0
        # |S - s² 𝟙| ≤ atol entrywise (np.allclose with rtol = 0 on finite values; 9 numbers in plain Python)
        if max(abs(S[i][j] - (s2 if i == j else 0.0)) for i in range(3) for j in range(3)) <= 1e-13 * max(s2, 1e-300):
            return math.sqrt(s2)
        return None

    @cached_property
    def rank(self) -> int:
        """Number of independent noise directions (ergodic on the sphere when ≥ 2): the singular values
        of the vectors (k, 3) above 1e-12 of their largest entry.

        When every vector lies along a coordinate axis (isotropic or axis-aligned noise), the columns
        have disjoint supports, so they are exactly orthogonal and the singular values are exactly the
        column norms: those are compared with the same threshold, without an SVD (the first LAPACK
        call of a process costs more than the rest of this class).  Otherwise: the SVD's rank."""
        rows = self._rows
        top = max(abs(x) for row in rows for x in row)
        tol = 1e-12 * top
        if self._axis_aligned:  # (in plain Python; scaled by top: no overflow or underflow of the squares)
            norms = [top * math.sqrt(sum((row[j] / top) * (row[j] / top) for row in rows)) for j in range(3)]
            return sum(1 for x in norms if x > tol)
        return int(np.linalg.matrix_rank(self.vectors, tol=tol))

    def describe(self) -> dict:
        return {"vectors": self.vectors.tolist()}


@dataclass(frozen=True)
class Dissipation:
    """Double-bracket dissipation of strength θ ≥ 0 in one of :data:`DISSIPATION_FORMS`."""

    theta: float = 0.0
    form: Literal["casimir", "noise-matched"] = "casimir"

    def __post_init__(self) -> None:
        t = real("theta", self.theta, minimum=0.0)
        if self.form not in DISSIPATION_FORMS:
            raise InvalidParameterError(
                f"dissipation form must be one of {', '.join(DISSIPATION_FORMS)}, got {self.form!r}"
            )
        object.__setattr__(self, "theta", t)

    def describe(self) -> dict:
        return {"theta": self.theta, "form": self.form}


def _check_quadratic_form(hamiltonian) -> None:
    """A user Hamiltonian's ``quadratic_form()`` (A, b) must be finite, of shapes (3, 3) and (3,), with A symmetric:
    the exact assembly, the sampler and the Gibbs normaliser read ∇h = AΠ + b from it, which holds only for
    symmetric A (a non-symmetric A gave a drift that is not -∇h, and a steady state 'converged' 1.6 off the Gibbs
    law of the same h).  ½Π·AΠ does not change when A is replaced by (A + Aᵀ)/2, so that is what to return."""
    qf = hamiltonian.quadratic_form()
    if qf is None:
        return
    try:
        A, b = (np.asarray(q, dtype=float) for q in qf)
    except (TypeError, ValueError):
        raise InvalidTypeError(f"quadratic_form() of {hamiltonian!r} must return (A, b) of real arrays, got {qf!r}") from None
    if A.shape != (3, 3) or b.shape != (3,) or not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        raise InvalidParameterError(f"quadratic_form() of {hamiltonian!r} must return finite A (3, 3) and b (3,), got shapes {A.shape}, {b.shape}")
    asym = float(np.max(np.abs(A - A.T)))
    if asym > 1e-12 * max(float(np.max(np.abs(A))), 1e-300):
        raise InvalidParameterError(f"quadratic_form() of {hamiltonian!r} returned a non-symmetric A (max |A - Aᵀ| = {asym:.3g}); "
                                    f"h = ½Π·AΠ + b·Π needs A symmetric: return (A + Aᵀ)/2, which defines the same h")


@dataclass(frozen=True)
class Model:
    """A stochastic Lie–Poisson system on S²_c: Hamiltonian, noise, dissipation, radius c = |Π| (the Casimir is ½c²)."""

    hamiltonian: Hamiltonian
    noise: Noise
    dissipation: Dissipation = field(default_factory=Dissipation)
    radius: float = 1.0

    def __post_init__(self) -> None:
        c = real("radius c = |Pi|", self.radius, minimum=0.0, strict=True)
        if not RADIUS_RANGE[0] <= c <= RADIUS_RANGE[1]:
            raise InvalidParameterError(
                f"radius c = |Pi| = {self.radius!r} is outside [{RADIUS_RANGE[0]:g}, {RADIUS_RANGE[1]:g}]: "
                "densities scale as 1/c² and moments as powers of c, which must stay finite, normal floats"
            )
        object.__setattr__(self, "radius", c)
        # (the runtime Protocol check is slow: the package's own Hamiltonians are known to satisfy it)
        if type(self.hamiltonian) not in (QuadraticHamiltonian, FunctionHamiltonian) and not isinstance(self.hamiltonian, Hamiltonian):
            raise InvalidTypeError(
                f"hamiltonian must provide value, gradient, degree and quadratic_form, got {self.hamiltonian!r}"
            )
        if type(self.hamiltonian) is not QuadraticHamiltonian:  # (its own constructor checks A and b)
            _check_quadratic_form(self.hamiltonian)
        if not isinstance(self.noise, Noise):
            raise InvalidTypeError(f"noise must be a Noise, got {self.noise!r}")
        if not isinstance(self.dissipation, Dissipation):
            raise InvalidTypeError(f"dissipation must be a Dissipation, got {self.dissipation!r}")
        theta, sigma = self.dissipation.theta, self.noise.isotropic_sigma
        if theta > 0 and self.dissipation.form == "casimir" and sigma is not None and not math.isfinite(2.0 * theta / sigma**2):
            raise InvalidParameterError(f"theta / sigma^2 = {theta!r} / {sigma!r}^2 overflows (beta = 2 theta / sigma^2 of the Gibbs law); "
                                        f"expected theta <= {sigma**2 * 1e300:.3g} for this sigma")

    @property
    def orbit(self) -> Sphere:
        """The phase space S²_c (:mod:`fokker_planck.geometry.orbits`)."""
        return Sphere(self.radius)

    # -- the rotation rate ω(Π) of the drift --------------------------------------
    def omega(self, Pi: np.ndarray) -> np.ndarray:
        """ω(Π) with deterministic drift ω × Π (see module docstring); shape (..., 3)."""
        Pi = np.asarray(Pi, dtype=float)
        g = self.hamiltonian.gradient(Pi)
        w = -g
        theta = self.dissipation.theta
        if theta > 0:
            if self.dissipation.form == "casimir":
                w = w - theta * np.cross(Pi, g)
            else:
                sig = self.noise.vectors
                proj = np.einsum("...e,...ie->...i", g, np.cross(Pi[..., None, :], sig))  # (Π×σ_i)·∇h
                w = w + theta * proj @ sig
        return w

    def energy(self, Pi: np.ndarray) -> np.ndarray:
        """h(Π) at states (..., 3) -> (...)."""
        return self.hamiltonian.value(np.asarray(Pi, dtype=float))

    def drift(self, Pi: np.ndarray) -> np.ndarray:
        """Deterministic Stratonovich drift ω(Π) × Π, shape (..., 3)."""
        Pi = np.asarray(Pi, dtype=float)
        return np.cross(self.omega(Pi), Pi)

    def omega_polynomial(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Coefficients of ω_j = w0_j + W1_ja Π_a + W2_jab Π_a Π_b, or None if h is not quadratic.

        Shapes (3,), (3, 3), (3, 3, 3).  Used for the exact sparse assembly.
        """
        qf = self.hamiltonian.quadratic_form()
        if qf is None:
            return None
        A, b = (np.asarray(q, dtype=float) for q in qf)
        theta = self.dissipation.theta
        if theta > 0 and self.dissipation.form != "casimir":
            # θ Σ_i σ_ij ε_eab Π_a σ_ib (AΠ + b)_e = T_jae Π_a (AΠ + b)_e,  T = θ S_jb ε_eab
            T = theta * np.einsum("jb,eab->jae", self.noise.covariance, LEVI_CIVITA)
            return -b, -A + np.einsum("jae,e->ja", T, b), np.einsum("jae,ed->jad", T, A)
        # no dissipation, or the Casimir form: -θ (Π × (AΠ + b))_j = -θ ε_jae Π_a (A_ed Π_d + b_e), and for
        # j ≠ a the one e = 3 - j - a with ε_jae ≠ 0 makes the sums over e single terms (plain Python on
        # these 3 + 9 + 27 numbers, which costs less than numpy's first calls on such small arrays)
        Al, bl = A.tolist(), b.tolist()
        R = range(3)
        W1 = [[-x for x in row] for row in Al]
        W2 = [[[0.0] * 3 for _ in R] for _ in R]
        if theta > 0:
            for j, a, e, sign in _EPSILON_TERMS:
                W1[j][a] += -theta * (sign * bl[e])
                for d in R:
                    W2[j][a][d] += -theta * (sign * Al[e][d])
        return np.array([-x for x in bl]), np.array(W1), np.array(W2)

    def omega_coefficients(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(A, b, K) with ω = -g + K (g × Π), g = ∇h = AΠ + b, or None if h is not quadratic.

        Casimir form: K = θ𝟙 (since -θ Π × g = θ g × Π); noise-matched form: K = θS, since
        Σ_i ((Π × σ_i)·g) σ_i = Σ_i σ_i (σ_i·(g × Π)) = S (g × Π).  The sampler's kernels use it.
        """
        qf = self.hamiltonian.quadratic_form()
        if qf is None:
            return None
        A, b = (np.array(q, dtype=float) for q in qf)
        theta = self.dissipation.theta
        K = theta * (np.eye(3) if self.dissipation.form == "casimir" else self.noise.covariance)
        return A, b, K

    @property
    def omega_degree(self) -> int:
        """Polynomial degree of ω in Π (what the dealiasing grid must resolve)."""
        d = max(self.hamiltonian.degree - 1, 0)
        if self.dissipation.theta > 0:
            d += 1
        return d

    # -- the exact invariant measure, where docs/maths.md §5 gives one --------------------
    @property
    def gibbs_beta(self) -> float | None:
        """β of the Gibbs law exp(-βh)/Z when one is known, 0 for the uniform law, else None.

        θ = 0 with noise of rank ≥ 2: uniform (β = 0).  Casimir form with isotropic
        noise: β = 2θ/σ².  Noise-matched form, any noise of rank ≥ 2: β = 2θ.
        """
        if self.noise.rank < 2:
            return None
        theta = self.dissipation.theta
        if theta == 0:
            return 0.0
        if self.dissipation.form == "noise-matched":
            return 2.0 * theta
        sigma = self.noise.isotropic_sigma
        if sigma is None:
            return None
        return 2.0 * theta / sigma**2

    def describe(self) -> dict:
        h = self.hamiltonian
        return {
            "hamiltonian": h.describe() if hasattr(h, "describe") else repr(h),
            "noise": self.noise.describe(),
            "dissipation": self.dissipation.describe(),
            "radius": self.radius,
        }




@dataclass(frozen=True)
class HeavyTop:
    """The stochastic heavy top on se(3)*-like so(3) ⋉ R³ (docs/maths.md §7).

    h = ½ Π·I⁻¹Π + mg Γ·χ, Ω = I⁻¹Π;  Stratonovich SDE

        dΠ = [Π × Ω + mg Γ × χ + D_Π] dt + Σ_i (Π × σ_i + Γ × η_i) ∘ dW_i
        dΓ = [Γ × Ω + D_Γ] dt + Σ_i Γ × σ_i ∘ dW_i

    with w₁ = Γ × Ω, w₂ = Π × Ω + mg Γ × χ and the double bracket for the Casimir
    ``"Pi.Gamma"``: D_Π = θ(Γ × w₁ + Π × w₂), D_Γ = θ Γ × w₂ (dh/dt = -θ(|w₁|² + |w₂|²)), or
    ``"Gamma^2"``: D_Π = θ Γ × w₁, D_Γ = 0 (dh/dt = -θ|w₁|²).  Casimirs |Γ|², Π·Γ.
    """

    inertia: np.ndarray
    chi: np.ndarray
    mg: float = 1.0
    sigma: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    eta: np.ndarray | None = None
    theta: float = 0.0
    casimir: str = "Pi.Gamma"

    def __post_init__(self) -> None:
        I = _finite_array("inertia", self.inertia, (3,))
        if np.any(I <= 0):
            raise InvalidParameterError(f"inertia must be three positive moments, got {I.tolist()}")
        chi = _finite_array("chi", self.chi, (3,))
        mg = real("mg", self.mg)
        sig = _finite_array("sigma", self.sigma)
        if sig.ndim == 1 and sig.shape == (3,):
            sig = sig[None, :]
        if sig.ndim != 2 or sig.shape[1] != 3:
            raise InvalidTypeError(f"sigma must have shape (k, 3), got shape {sig.shape}")
        eta = np.zeros_like(sig) if self.eta is None else _finite_array("eta", self.eta)
        if eta.ndim == 1 and eta.shape == (3,):
            eta = eta[None, :]
        if eta.shape != sig.shape:
            raise InvalidTypeError(f"eta must have the shape of sigma {sig.shape}, got {eta.shape}")
        theta = real("theta", self.theta, minimum=0.0)
        if self.casimir not in HEAVY_TOP_CASIMIRS:
            raise InvalidParameterError(f"heavy-top casimir must be one of {', '.join(HEAVY_TOP_CASIMIRS)}, got {self.casimir!r}")
        for name, v in (("inertia", I), ("chi", chi), ("sigma", sig), ("eta", eta)):
            v = v.copy()
            v.setflags(write=False)
            object.__setattr__(self, name, v)
        object.__setattr__(self, "mg", mg)
        object.__setattr__(self, "theta", theta)

    @property
    def orbit(self) -> HeavyTopOrbit:
        """The phase space in (Π, Γ) (:mod:`fokker_planck.geometry.orbits`; sampler only)."""
        return HeavyTopOrbit()

    @property
    def inverse_inertia(self) -> np.ndarray:
        return np.diag(1.0 / self.inertia)

    def energy(self, X: np.ndarray) -> np.ndarray:
        """h(Π, Γ) for states X (..., 6)."""
        P, G = X[..., :3], X[..., 3:]
        return 0.5 * np.sum(P * P / self.inertia, axis=-1) + self.mg * G @ self.chi

    def casimirs(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(|Γ|², Π·Γ) for states X (..., 6)."""
        P, G = X[..., :3], X[..., 3:]
        return np.sum(G * G, axis=-1), np.sum(P * G, axis=-1)

    def _w(self, X):
        P, G = X[..., :3], X[..., 3:]
        O = P / self.inertia
        return P, G, O, np.cross(G, O), np.cross(P, O) + self.mg * np.cross(G, self.chi)

    def drift(self, X: np.ndarray) -> np.ndarray:
        """Deterministic Stratonovich vector field (dΠ/dt, dΓ/dt), shape (..., 6)."""
        P, G, O, w1, w2 = self._w(X)
        dP = np.cross(P, O) + self.mg * np.cross(G, self.chi)
        dG = np.cross(G, O)
        if self.theta > 0:
            if self.casimir == "Pi.Gamma":
                dP = dP + self.theta * (np.cross(G, w1) + np.cross(P, w2))
                dG = dG + self.theta * np.cross(G, w2)
            else:
                dP = dP + self.theta * np.cross(G, w1)
        return np.concatenate([dP, dG], axis=-1)

    def energy_rate(self, X: np.ndarray) -> np.ndarray:
        """dh/dt of the deterministic flow as docs/maths.md §7 states it."""
        _, _, _, w1, w2 = self._w(X)
        rate = np.sum(w1 * w1, axis=-1)
        if self.casimir == "Pi.Gamma":
            rate = rate + np.sum(w2 * w2, axis=-1)
        return -self.theta * rate

    def momentum_bound(self, t, *, pi0: float = 1.0, gamma: float = 1.0):
        """|Π₀| + mg|χ||Γ| t, the bound on |Π(t)| of paper §6.3 (θ = 0, η = 0: only gravity changes |Π|)."""
        return pi0 + abs(self.mg) * float(np.linalg.norm(self.chi)) * gamma * np.asarray(t, dtype=float)

    def describe(self) -> dict:
        return {
            "kind": "heavy-top",
            "inertia": self.inertia.tolist(),
            "chi": self.chi.tolist(),
            "mg": self.mg,
            "sigma": self.sigma.tolist(),
            "eta": self.eta.tolist(),
            "theta": self.theta,
            "casimir": self.casimir,
        }
