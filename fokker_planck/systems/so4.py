"""The stochastic SO(4) rigid body on the coadjoint orbits S²_{r₊} × S²_{r₋} of so(4)*.

Coordinates (docs/maths.md §14; :mod:`fokker_planck.conventions`)
    so(4) ≅ R⁶ ∋ (Π₁, Π₂), Π₁, Π₂ ∈ R³, with the bracket

        [(X₁, X₂), (Y₁, Y₂)] = (X₁ × Y₁ + X₂ × Y₂,  X₁ × Y₂ + X₂ × Y₁)

    (the matrix commutator under :func:`vector_from_matrix`).  With Π± = Π₁ ± Π₂ the
    bracket splits into two copies of so(3): [X, Y]± = X± × Y±, and the coadjoint orbits
    are the products of spheres |Π₊| = r₊, |Π₋| = r₋.  The package works in the split
    coordinates Y = (Π₊, Π₋) ∈ R⁶ (the *state*, shape (..., 6)).

Dynamics (Stratonovich), for s ∈ {+, -}, with Ω = ∇h ∈ R⁶ in (Π₁, Π₂) coordinates and
Ω± = Ω₁ ± Ω₂ = 2 ∂h/∂Π±:

    dΠ_s = [Π_s × Ω_s + D_s] dt + Σ_i Π_s × σ_s^i ∘ dW_i,      σ±^i = σ₁^i ± σ₂^i,

the paper's §7.1 equations written per sphere.  One Wiener process W_i drives both spheres.
The double bracket of C₂ = Π₁·Π₂ (the paper's) and that of C₁ = ½(|Π₁|² + |Π₂|²) are the
same drift, D_s = θ Π_s × (Π_s × Ω_s) (the Casimir's gradient has ± parts (Π₊, ∓Π₋) and
enters twice); the noise-matched form is D = -θ Σ_i (X_i h) X_i with X_i the i-th noise
field, X_i h = ½ Σ_s (Π_s × σ_s^i)·Ω_s.  Every term is a rotation of its sphere:

    dΠ_s = (ω_s dt - Σ_i σ_s^i ∘ dW_i) × Π_s,
    ω_s = -Ω_s - θ Π_s × Ω_s                           (casimir),
    ω_s = -Ω_s + θ Σ_i (X_i h) σ_s^i                   (noise-matched).

Invariant laws (docs/maths.md §14.3), densities against the product area measure
dA₊ dA₋: uniform for θ = 0 when the noise fields generate so(3) ⊕ so(3) (Lie algebra of
dimension 6); Gibbs exp(-βh)/Z with β = 4θ/κ for the Casimir form when the split-coordinate
noise covariance is κ 𝟙₆ (β = 2θ/σ² for σ_i = σ e_i in (Π₁, Π₂) coordinates), and β = 2θ
for the noise-matched form with generating noise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from fokker_planck.checks import finite_array as _finite_array
from fokker_planck.checks import real
from fokker_planck.errors import InvalidParameterError, InvalidTypeError
from fokker_planck.systems.model import Dissipation, check_noise_scale
from fokker_planck.schema import SO4_CASIMIRS
from fokker_planck.geometry.orbits import SpherePair

__all__ = [
    "SO4Hamiltonian",
    "so4_rigid_body",
    "SO4Noise",
    "SO4Model",
    "SO4_CASIMIRS",
    "vector_from_matrix",
    "matrix_from_vector",
    "split",
    "unsplit",
    "SPLIT",
]

#: Y = SPLIT @ (Π₁, Π₂): the split coordinates (Π₊, Π₋) = (Π₁ + Π₂, Π₁ - Π₂); its inverse is SPLIT / 2
SPLIT = np.block([[np.eye(3), np.eye(3)], [np.eye(3), -np.eye(3)]])
SPLIT.setflags(write=False)

#: the antisymmetric 4×4 entries (i, j) behind (Π₁, Π₂), with signs (vector_from_matrix)
_PAIRS = ((0, 1, 1.0), (0, 2, 1.0), (1, 2, -1.0), (2, 3, 1.0), (1, 3, -1.0), (0, 3, -1.0))


def vector_from_matrix(X) -> np.ndarray:
    """(Π₁, Π₂) ∈ R⁶ of an antisymmetric 4×4 matrix X (shape (..., 4, 4) -> (..., 6)).

    Π₁ = (X₁₂, X₁₃, -X₂₃), Π₂ = (X₃₄, -X₂₄, -X₁₄): a signed relabelling of the entries that
    is an isometry (Σ_{i<j} X_ij Y_ij = Π₁·Π₁' + Π₂·Π₂'), maps the matrix commutator to the
    bracket of the module docstring, and the Pfaffian to C₂ = Π₁·Π₂.  (The paper's "X = (X₁, X₂)"
    with X₁ = (x₁, x₂, x₃) does not satisfy its own bracket formula; docs/maths.md §14.1.)
    """
    X = np.asarray(X, dtype=float)
    return np.stack([s * X[..., i, j] for i, j, s in _PAIRS], axis=-1)


def matrix_from_vector(v) -> np.ndarray:
    """The antisymmetric 4×4 matrix of (Π₁, Π₂) (inverse of :func:`vector_from_matrix`)."""
    v = np.asarray(v, dtype=float)
    X = np.zeros(v.shape[:-1] + (4, 4))
    for k, (i, j, s) in enumerate(_PAIRS):
        X[..., i, j] = s * v[..., k]
        X[..., j, i] = -s * v[..., k]
    return X


def split(P) -> np.ndarray:
    """(Π₁, Π₂) -> (Π₊, Π₋), shape (..., 6)."""
    P = np.asarray(P, dtype=float)
    return np.concatenate([P[..., :3] + P[..., 3:], P[..., :3] - P[..., 3:]], axis=-1)


def unsplit(Y) -> np.ndarray:
    """(Π₊, Π₋) -> (Π₁, Π₂), shape (..., 6)."""
    Y = np.asarray(Y, dtype=float)
    return 0.5 * np.concatenate([Y[..., :3] + Y[..., 3:], Y[..., :3] - Y[..., 3:]], axis=-1)


@dataclass(frozen=True)
class SO4Hamiltonian:
    """h(Π) = ½ Π·AΠ + b·Π on so(4)* ≅ R⁶, Π = (Π₁, Π₂); A symmetric (6, 6), b (6,).

    In split coordinates Y = (Π₊, Π₋): Ω± = 2∂h/∂Π± = G Y + g with G = 2 T A T, g = 2 T b,
    T = SPLIT/2 (:meth:`split_form`).
    """

    matrix: np.ndarray
    field: np.ndarray = field(default_factory=lambda: np.zeros(6))
    degree: int = 2

    def __post_init__(self) -> None:
        A = _finite_array("matrix", self.matrix, (6, 6))
        if not np.allclose(A, A.T, rtol=0, atol=1e-14 * max(1.0, np.abs(A).max())):
            raise InvalidParameterError(f"matrix must be symmetric, got {A.tolist()}")
        b = _finite_array("field", self.field, (6,))
        A = 0.5 * (A + A.T)
        for name, v in (("matrix", A), ("field", b.copy())):
            v.setflags(write=False)
            object.__setattr__(self, name, v)
        object.__setattr__(self, "degree", 2 if np.any(A != 0) else (1 if np.any(b != 0) else 0))

    def value(self, P: np.ndarray) -> np.ndarray:
        """h at points (..., 6) in (Π₁, Π₂) coordinates."""
        P = np.asarray(P, dtype=float)
        return 0.5 * np.einsum("...i,ij,...j->...", P, self.matrix, P) + P @ self.field

    def gradient(self, P: np.ndarray) -> np.ndarray:
        """Ω = ∇h (..., 6) in (Π₁, Π₂) coordinates."""
        return np.asarray(P, dtype=float) @ self.matrix + self.field

    def split_value(self, Y: np.ndarray) -> np.ndarray:
        """h at states Y = (Π₊, Π₋), shape (..., 6) -> (...)."""
        return self.value(unsplit(Y))

    @cached_property
    def split_form(self) -> tuple[np.ndarray, np.ndarray]:
        """(G, g), shapes (6, 6), (6,): Ω± = G Y + g for Y = (Π₊, Π₋)."""
        T = SPLIT / 2
        G = 2 * T @ self.matrix @ T
        g = 2 * T @ self.field
        G.setflags(write=False)
        g.setflags(write=False)
        return G, g

    def split_gradient(self, Y: np.ndarray) -> np.ndarray:
        """(Ω₊, Ω₋) = 2(∂h/∂Π₊, ∂h/∂Π₋) at states Y (..., 6)."""
        G, g = self.split_form
        return np.asarray(Y, dtype=float) @ G.T + g

    def describe(self) -> dict:
        return {"kind": "quadratic", "matrix": self.matrix.tolist(), "field": self.field.tolist()}


def so4_rigid_body(moments) -> SO4Hamiltonian:
    """The SO(4) free rigid body: Π = JΩ + ΩJ with J = diag(λ₁, …, λ₄) (``moments``, shape (4,)).

    Π_ij = (λ_i + λ_j) Ω_ij, so h = ½ Σ_{i<j} Π_ij²/(λ_i + λ_j); every λ_i + λ_j must be > 0.
    (The paper writes "J = diag(λ₁, …, λ₆)": J is 4 × 4, docs/maths.md §14.1.)
    """
    lam = _finite_array("moments (lambda_1..lambda_4)", moments, (4,))
    diag = []
    for i, j, _ in _PAIRS:
        s = lam[i] + lam[j]
        if s <= 0:
            raise InvalidParameterError(
                f"moments lambda = {lam.tolist()} give lambda_{i + 1} + lambda_{j + 1} = {s:g}; expected every pairwise sum > 0"
            )
        diag.append(1.0 / s)
    return SO4Hamiltonian(matrix=np.diag(diag))


@dataclass(frozen=True)
class SO4Noise:
    """Noise vectors σ_i = (σ₁^i, σ₂^i) ∈ R⁶ in (Π₁, Π₂) coordinates, as rows (k, 6).

    In split coordinates the i-th noise field is X_i = (Π₊ × σ₊^i, Π₋ × σ₋^i).
    """

    vectors: np.ndarray

    def __post_init__(self) -> None:
        v = _finite_array("noise vectors", self.vectors)
        if v.ndim == 1 and v.shape == (6,):
            v = v[None, :]
        if v.ndim != 2 or v.shape[1] != 6:
            raise InvalidTypeError(f"so(4) noise vectors must have shape (k, 6), got shape {v.shape}")
        if v.shape[0] == 0 or not np.any(v != 0):
            raise InvalidParameterError(f"noise vectors must include at least one non-zero 6-vector, got {v.tolist()}")
        check_noise_scale(v)
        v = v.copy()
        v.setflags(write=False)
        object.__setattr__(self, "vectors", v)

    @classmethod
    def isotropic(cls, sigma: float) -> "SO4Noise":
        """σ_i = σ e_i, i = 1, …, 6, in (Π₁, Π₂) coordinates (split covariance 2σ² 𝟙₆)."""
        return cls(vectors=real("sigma", sigma, minimum=0.0, strict=True) * np.eye(6))

    @cached_property
    def split_vectors(self) -> np.ndarray:
        """(σ₊^i, σ₋^i) as rows (k, 6)."""
        s = split(self.vectors)
        s.setflags(write=False)
        return s

    @cached_property
    def split_covariance(self) -> np.ndarray:
        """Σ_i (σ₊^i, σ₋^i)(σ₊^i, σ₋^i)ᵀ, shape (6, 6): the diffusion is ½ Σ_ab S_ab L_a L_b
        with L = (L⁺₁, L⁺₂, L⁺₃, L⁻₁, L⁻₂, L⁻₃)."""
        s = self.split_vectors
        S = s.T @ s
        S.setflags(write=False)
        return S

    @cached_property
    def isotropic_kappa(self) -> float | None:
        """κ if the split covariance is κ 𝟙₆ (to round-off), else None."""
        S = self.split_covariance
        k = float(np.trace(S)) / 6.0
        if np.allclose(S, k * np.eye(6), rtol=0, atol=1e-13 * max(k, 1e-300)):
            return k
        return None

    @cached_property
    def lie_algebra_dimension(self) -> int:
        """Dimension of the Lie subalgebra of so(3) ⊕ so(3) generated by the noise vectors.

        The noise fields X_i = (σ₊^i·L⁺, σ₋^i·L⁻) close under brackets like their vectors
        under (a, b), (a', b') ↦ (a × a', b × b'); they act transitively on S² × S² (and the
        noise alone makes the law unique) exactly when the algebra is all of so(3) ⊕ so(3),
        dimension 6.
        """
        vecs = [v for v in self.split_vectors]
        scale = max(float(np.abs(self.split_vectors).max()), 1e-300)

        def rank(vs):
            return int(np.linalg.matrix_rank(np.array(vs) / scale, tol=1e-10)) if vs else 0

        basis = []
        for v in vecs:
            if rank(basis + [v]) > len(basis):
                basis.append(v)
        grew = True
        while grew and len(basis) < 6:
            grew = False
            for a in list(basis):
                for b in list(basis):
                    w = np.concatenate([np.cross(a[:3], b[:3]), np.cross(a[3:], b[3:])]) / scale
                    if rank(basis + [w]) > len(basis):
                        basis.append(w)
                        grew = True
        return len(basis)

    def describe(self) -> dict:
        return {"vectors": self.vectors.tolist()}


@dataclass(frozen=True)
class SO4Model:
    """The stochastic SO(4) rigid body (module docstring) on S²_{r₊} × S²_{r₋}.

    ``radii`` = (r₊, r₋) = (|Π₁ + Π₂|, |Π₁ - Π₂|), both > 0; ``casimir`` names the Casimir of
    the double bracket when ``dissipation.form == "casimir"`` (``"C2"`` = Π₁·Π₂, the paper's,
    or ``"C1"`` = ½(|Π₁|² + |Π₂|²); the two drifts are equal).
    """

    hamiltonian: SO4Hamiltonian
    noise: SO4Noise
    dissipation: Dissipation = field(default_factory=Dissipation)
    radii: tuple[float, float] = (1.0, 1.0)
    casimir: str = "C2"

    def __post_init__(self) -> None:
        if not isinstance(self.hamiltonian, SO4Hamiltonian):
            raise InvalidTypeError(f"hamiltonian must be an SO4Hamiltonian (quadratic on R^6), got {self.hamiltonian!r}")
        if not isinstance(self.noise, SO4Noise):
            raise InvalidTypeError(f"noise must be an SO4Noise, got {self.noise!r}")
        if not isinstance(self.dissipation, Dissipation):
            raise InvalidTypeError(f"dissipation must be a Dissipation, got {self.dissipation!r}")
        r = _finite_array("radii (|Pi_1 + Pi_2|, |Pi_1 - Pi_2|)", self.radii, (2,))
        if np.any(r <= 0) or np.any(r < 1e-75) or np.any(r > 1e75):
            raise InvalidParameterError(f"radii must be two numbers in [1e-75, 1e75], got {list(self.radii)!r}")
        if self.casimir not in SO4_CASIMIRS:
            raise InvalidParameterError(f"so(4) casimir must be one of {', '.join(SO4_CASIMIRS)}, got {self.casimir!r}")
        object.__setattr__(self, "radii", (float(r[0]), float(r[1])))

    @property
    def orbit(self) -> SpherePair:
        """The phase space S²_{r₊} × S²_{r₋} (:mod:`fokker_planck.geometry.orbits`)."""
        return SpherePair(self.radii)

    # -- the rotation rates (ω₊, ω₋) of the drift ----------------------------------
    def omega(self, Y: np.ndarray) -> np.ndarray:
        """(ω₊, ω₋) at states Y = (Π₊, Π₋), shape (..., 6): drift_s = ω_s × Π_s."""
        Y = np.asarray(Y, dtype=float)
        Om = self.hamiltonian.split_gradient(Y)
        w = -Om
        theta = self.dissipation.theta
        if theta > 0:
            if self.dissipation.form == "casimir":
                w = w - theta * np.concatenate([np.cross(Y[..., :3], Om[..., :3]), np.cross(Y[..., 3:], Om[..., 3:])], axis=-1)
            else:
                w = w + theta * self.noise_derivatives(Y) @ self.noise.split_vectors
        return w

    def noise_derivatives(self, Y: np.ndarray) -> np.ndarray:
        """X_i h at states Y, shape (..., k): X_i h = ½ Σ_s σ_s^i·(Ω_s × Π_s)."""
        Y = np.asarray(Y, dtype=float)
        Om = self.hamiltonian.split_gradient(Y)
        r = np.concatenate([np.cross(Om[..., :3], Y[..., :3]), np.cross(Om[..., 3:], Y[..., 3:])], axis=-1)
        return 0.5 * r @ self.noise.split_vectors.T

    def drift(self, Y: np.ndarray) -> np.ndarray:
        """The Stratonovich drift (ω₊ × Π₊, ω₋ × Π₋), shape (..., 6)."""
        Y = np.asarray(Y, dtype=float)
        w = self.omega(Y)
        return np.concatenate([np.cross(w[..., :3], Y[..., :3]), np.cross(w[..., 3:], Y[..., 3:])], axis=-1)

    def energy(self, Y: np.ndarray) -> np.ndarray:
        """h at states Y = (Π₊, Π₋), shape (..., 6) -> (...)."""
        return self.hamiltonian.split_value(Y)

    def casimirs(self, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(|Π₊|, |Π₋|) at states Y (the orbit's radii; C₁ = ¼(r₊² + r₋²), C₂ = ¼(r₊² - r₋²))."""
        Y = np.asarray(Y, dtype=float)
        return np.linalg.norm(Y[..., :3], axis=-1), np.linalg.norm(Y[..., 3:], axis=-1)

    @property
    def omega_degree(self) -> int:
        """Polynomial degree of ω in Y."""
        d = max(self.hamiltonian.degree - 1, 0)
        return d + 1 if self.dissipation.theta > 0 else d

    # -- the exact invariant law -------------------------------------------------------
    @property
    def gibbs_beta(self) -> float | None:
        """β of the invariant law exp(-βh)/Z where docs/maths.md §14.3 gives it (0: uniform), else None."""
        if self.noise.lie_algebra_dimension < 6:
            return None
        theta = self.dissipation.theta
        if theta == 0:
            return 0.0
        if self.dissipation.form == "noise-matched":
            return 2.0 * theta
        kappa = self.noise.isotropic_kappa
        return None if kappa is None else 4.0 * theta / kappa

    def describe(self) -> dict:
        return {
            "kind": "so4-rigid-body",
            "hamiltonian": self.hamiltonian.describe(),
            "noise": self.noise.describe(),
            "dissipation": self.dissipation.describe(),
            "casimir": self.casimir,
            "radii": list(self.radii),
        }

