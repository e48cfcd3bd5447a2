"""The Fokker–Planck generator of the SO(4) rigid body on S²_{r₊} × S²_{r₋}, as a short sum of Kronecker products.

The equation (docs/maths.md §8; :mod:`fokker_planck.systems.so4`), densities against dA₊ dA₋:

    ∂P/∂t = 𝓛P = -Σ_a L_a(ω_a P) + ½ Σ_ab S_ab L_a L_b P,

L = (L⁺₁, L⁺₂, L⁺₃, L⁻₁, L⁻₂, L⁻₃) the rotation generators of each sphere (L_j f = (e_j × Π)·∇f,
:func:`fokker_planck.spectral.sphere.operator.rotation_generators`), ω = (ω₊, ω₋) the rotation rates of the
drift (``SO4Model.omega``) and S = ``noise.split_covariance``.  Each term is a rotation
generator of one sphere applied to something, so the row of B₀ ⊗ B₀ vanishes: mass is conserved
exactly.

ω is a polynomial of degree ≤ 2 in Y = (Π₊, Π₋) (:func:`omega_polynomial`),

    ω_a(Y) = c_a + Σ_b C_ab Y_b + Σ_bc Q_abc Y_b Y_c,

with, for Ω = G Y + g (``hamiltonian.split_form``), ε the Levi-Civita symbol and (s, j) the
component j of sphere s:

    casimir:        ω_s = -Ω_s - θ Y_s × Ω_s,
                    Q[(s,j),(s,k),c] = -θ ε_jkl G[(s,l),c],  C[(s,j),(s,k)] = -θ ε_jkl g_(s,l);
    noise-matched:  ω = -Ω + θ Σ_i (X_i h) σ^i,  X_i h = ½ Σ_s σ^i_s·(Ω_s × Y_s),
                    Q[a,(s,l),c] = (θ/2) Σ_i σ^i_a ε_jkl σ^i_(s,j) G[(s,k),c],
                    C[a,(s,l)]   = (θ/2) Σ_i σ^i_a ε_jkl σ^i_(s,j) g_(s,k);

and C -= G, c = -g in both.  With Y_b = r_s n_b, multiplication by Y_b is r₊ M_b ⊗ 𝟙 or 𝟙 ⊗ r₋ M_b
(M the coordinate multipliers, :func:`fokker_planck.spectral.sphere.operator.coordinate_multipliers`), so

    𝓛 = A₀ ⊗ 𝟙 + 𝟙 ⊗ B₀ + Σ_t A_t ⊗ B_t:

A₀ (B₀) collects the drift of sphere + (-) that does not depend on the other sphere and that
sphere's own diffusion ½ Σ_jk S_(s,j)(s,k) L_j L_k; the other terms are the drift of one sphere
that depends on the other (grouped by the monomial 1, n_c or n_c n_d of the other sphere: at most
2 × 9 terms) and the cross diffusion Σ_jk S_(+,j)(-,k) L⁺_j ⊗ L⁻_k, written through the singular
value decomposition of that 3 × 3 block as at most 3 terms.  Every per-sphere factor is exact for
the truncated space: products of two multipliers are formed at degree lmax + 1 and restricted
(M_c raises the degree by at most one, and every L_j keeps it), so the Galerkin matrix of 𝓛 on
the tensor basis of degree ≤ lmax per sphere is exact, and its restriction from a higher lmax is
this lmax's matrix (nested).

Applied matrix-free through the factors, X ↦ Σ_t A_t X B_tᵀ on the (n, n) reshape of x
(n = (lmax+1)²): work O(n³) per term for nnz(A_t) = O(n); the assembled sparse matrix
(:attr:`SO4Operator.matrix`) only on request.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import scipy.sparse as sp

from fokker_planck.checks import integer
from fokker_planck.errors import InvalidTypeError
from fokker_planck.spectral.sphere.operator import _restriction_matrix, coordinate_multipliers, rotation_generators
from fokker_planck.geometry.product_harmonics import ProductBasis
from fokker_planck.resources import available_memory_bytes, require_memory
from fokker_planck.systems.so4 import SO4Model

__all__ = ["SO4Operator", "omega_polynomial", "gibbs_coefficients", "so4_memory_bytes", "max_so4_lmax_for_memory", "KRYLOV_VECTORS"]

#: the Levi-Civita symbol ε_jkl
EPSILON = np.zeros((3, 3, 3))
for _j, _k, _l in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    EPSILON[_j, _k, _l], EPSILON[_j, _l, _k] = 1.0, -1.0

#: vectors of length (lmax+1)⁴ that the iterative solvers hold at once (GMRES basis + work), for the memory estimate
KRYLOV_VECTORS = 90


def omega_polynomial(model: SO4Model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(c (6,), C (6, 6), Q (6, 6, 6)) with ω_a(Y) = c_a + C_ab Y_b + Q_abc Y_b Y_c (module docstring), exact."""
    G, g = (np.asarray(a, dtype=float) for a in model.hamiltonian.split_form)
    theta = model.dissipation.theta
    c = -g.copy()
    C = -G.copy()
    Q = np.zeros((6, 6, 6))
    if theta > 0:
        if model.dissipation.form == "casimir":
            for s in (0, 3):
                blk = slice(s, s + 3)
                # Q[(s,j),(s,k),c] = -θ ε_jkl G[(s,l),c]
                Q[blk, blk, :] -= theta * np.einsum("jkl,lc->jkc", EPSILON, G[blk, :])
                C[blk, blk] -= theta * np.einsum("jkl,l->jk", EPSILON, g[blk])
        else:
            sig = np.asarray(model.noise.split_vectors, dtype=float)  # (k, 6)
            for s in (0, 3):
                blk = slice(s, s + 3)
                # X_i h ⊃ ½ ε_jkl σ^i_(s,j) (G[(s,k),c] Y_c + g_(s,k)) Y_(s,l)
                qi = 0.5 * np.einsum("jkl,ij,kc->ilc", EPSILON, sig[:, blk], G[blk, :])  # (k, 3, 6): [i, l, c]
                li = 0.5 * np.einsum("jkl,ij,k->il", EPSILON, sig[:, blk], g[blk])  # (k, 3)
                Q[:, blk, :] += theta * np.einsum("ia,ilc->alc", sig, qi)
                C[:, blk] += theta * np.einsum("ia,il->al", sig, li)
    Q = 0.5 * (Q + np.swapaxes(Q, 1, 2))  # Y_b Y_c = Y_c Y_b
    for a in (c, C, Q):
        a.setflags(write=False)
    return c, C, Q


def so4_memory_bytes(lmax: int, *, krylov_vectors: int = KRYLOV_VECTORS) -> float:
    """Estimated peak memory of the iterative solvers at degree ``lmax`` per sphere: ``krylov_vectors``
    vectors of (lmax+1)⁴ doubles, the dense per-sphere Schur factors of the preconditioner (4 matrices
    (n, n), n = (lmax+1)²) and the sparse per-sphere factors (negligible)."""
    n = (int(lmax) + 1) ** 2
    return 8.0 * n * n * (krylov_vectors + 8)


def max_so4_lmax_for_memory(*, krylov_vectors: int = KRYLOV_VECTORS) -> int:
    """The largest degree per sphere whose S² × S² solve (:func:`so4_memory_bytes` with ``krylov_vectors``) fits in the available memory (at least 2, at most 512)."""
    have = available_memory_bytes()
    L = 2
    while so4_memory_bytes(L + 1, krylov_vectors=krylov_vectors) <= have and L < 512:
        L += 1
    return L


def _clean(M) -> sp.csr_matrix:
    M = sp.csr_matrix(M)
    if M.nnz:
        M.data[np.abs(M.data) < 1e-15 * max(1.0, float(np.abs(M.data).max()))] = 0.0
    M.eliminate_zeros()
    M.sort_indices()
    return M


class _SphereFactors:
    """Per-sphere matrices at degree ≤ lmax: L_j, M_b (truncated), and M_b M_c formed at lmax + 1 and restricted."""

    def __init__(self, lmax: int) -> None:
        self.lmax = lmax
        self.n = (lmax + 1) ** 2
        self.L = rotation_generators(lmax)
        self.M = coordinate_multipliers(lmax)
        K = lmax + 1
        R = _restriction_matrix(K, lmax)
        MK = coordinate_multipliers(K)
        self.MM = {(b, c): _clean(R @ (MK[b] @ MK[c]) @ R.T) for b in range(3) for c in range(b, 3)}
        self.I = sp.identity(self.n, format="csr")

    def mm(self, b: int, c: int) -> sp.csr_matrix:
        return self.MM[(min(b, c), max(b, c))]


class SO4Operator:
    """The generator 𝓛 of an :class:`~fokker_planck.systems.so4.SO4Model` on the product basis of degree ≤ ``lmax`` per sphere.

    ``apply(x)`` (x of shape ((lmax+1)⁴,), :class:`~fokker_planck.geometry.product_harmonics.ProductBasis`
    layout) is matrix-free through the Kronecker factors (module docstring); ``matrix`` is
    the assembled sparse matrix (built on first access).  ``plus`` = A₀ and ``minus`` = B₀ are
    the uncoupled per-sphere generators (n, n), ``coupling`` the list of the other terms (A_t, B_t).
    Refuses (InvalidParameterError) an lmax whose iterative solve would not fit in memory.
    """

    def __init__(self, model: SO4Model, *, lmax: int) -> None:
        if not isinstance(model, SO4Model):
            raise InvalidTypeError(f"model must be a fokker_planck.systems.so4.SO4Model, got {model!r}")
        lmax = integer("lmax", lmax, minimum=2)
        need = so4_memory_bytes(lmax)
        if need > available_memory_bytes():
            require_memory(f"lmax = {lmax} per sphere ({(lmax + 1) ** 4} unknowns)", need,
                           hint=f"expected an lmax whose iterative solve fits, e.g. lmax <= {max_so4_lmax_for_memory()}")
        self.model = model
        self.lmax = lmax
        self.basis = ProductBasis(lmax=lmax, radii=model.radii)
        self.n = self.basis.n
        self.size = self.basis.size
        self._build()

    # -- assembly of the Kronecker factors ----------------------------------------------
    def _build(self) -> None:
        f = _SphereFactors(self.lmax)
        r = self.model.radii
        c0, C1, C2 = omega_polynomial(self.model)
        S = np.asarray(self.model.noise.split_covariance, dtype=float)
        n = self.n
        zero = sp.csr_matrix((n, n))
        own = [zero, zero]  # A₀, B₀
        # other[s][key]: the factor on sphere s of the term whose other-sphere factor is the monomial `key`
        other: list[dict] = [{}, {}]

        def add(s: int, key, mat) -> None:
            if key == ():
                own[s] = own[s] + mat
            else:
                other[s][key] = other[s].get(key, zero) + mat

        for s in (0, 1):
            t = 1 - s  # the other sphere
            for j in range(3):
                a = 3 * s + j
                Lj = f.L[j]
                if c0[a] != 0:
                    add(s, (), -c0[a] * Lj)
                for b in range(6):
                    cb = C1[a, b]
                    if cb == 0:
                        continue
                    if b // 3 == s:
                        add(s, (), -cb * r[s] * (Lj @ f.M[b % 3]))
                    else:
                        add(s, (b % 3,), -cb * r[t] * Lj)
                for b in range(6):
                    for c in range(b, 6):
                        q = C2[a, b, c] * (1.0 if b == c else 2.0)  # Q symmetric: the pair (b, c) and (c, b)
                        if q == 0:
                            continue
                        sb, sc = b // 3, c // 3
                        if sb == s and sc == s:
                            add(s, (), -q * r[s] ** 2 * (Lj @ f.mm(b % 3, c % 3)))
                        elif sb == t and sc == t:
                            add(s, (b % 3, c % 3), -q * r[t] ** 2 * Lj)
                        else:  # one factor on each sphere
                            mine, theirs = (b, c) if sb == s else (c, b)
                            add(s, (theirs % 3,), -q * r[0] * r[1] * (Lj @ f.M[mine % 3]))
            blk = slice(3 * s, 3 * s + 3)
            Ss = S[blk, blk]
            D = zero
            for j in range(3):
                for k in range(3):
                    if Ss[j, k] != 0:
                        D = D + 0.5 * Ss[j, k] * (f.L[j] @ f.L[k])
            own[s] = own[s] + D

        def monomial(key) -> sp.csr_matrix:
            return f.M[key[0]] if len(key) == 1 else f.mm(*key)

        terms = []
        for key, A in other[0].items():
            terms.append((_clean(A), monomial(key)))
        for key, B in other[1].items():
            terms.append((monomial(key), _clean(B)))
        cross = S[:3, 3:]
        if np.any(cross != 0):
            U, sv, Vt = np.linalg.svd(cross)
            for i in range(3):
                if sv[i] > 1e-15 * sv[0]:
                    Ap = sum(U[j, i] * f.L[j] for j in range(3))
                    Bm = sum(Vt[i, k] * f.L[k] for k in range(3))
                    terms.append((_clean(sv[i] * Ap), _clean(Bm)))
        self.plus = _clean(own[0])
        self.minus = _clean(own[1])
        self.coupling = [(A, B) for A, B in terms if A.nnz and B.nnz]
        terms = self.terms
        self._T = len(terms)
        self._A_stack = sp.vstack([A for A, _ in terms], format="csr")  # (T n, n)
        self._B_hstack = sp.hstack([B for _, B in terms], format="csr")  # (n, T n)

    @property
    def terms(self) -> list[tuple[sp.csr_matrix, sp.csr_matrix]]:
        """All Kronecker factors (A_t, B_t) with 𝓛 = Σ_t A_t ⊗ B_t (the first two: A₀ ⊗ 𝟙 and 𝟙 ⊗ B₀)."""
        eye = sp.identity(self.n, format="csr")
        return [(self.plus, eye), (eye, self.minus)] + list(self.coupling)

    # -- application -------------------------------------------------------------------
    def apply_matrix_form(self, X: np.ndarray) -> np.ndarray:
        """Σ_t A_t X B_tᵀ for X of shape (n, n), as two sparse products with the stacked factors:
        W = [A_1; …; A_T] X, then (Σ_t A_t X B_tᵀ)ᵀ = [B_1 … B_T] [(A_1X)ᵀ; …; (A_TX)ᵀ]."""
        n = self.n
        W = self._A_stack @ np.ascontiguousarray(X)
        V = W.reshape(self._T, n, n).transpose(0, 2, 1).reshape(self._T * n, n)
        return (self._B_hstack @ V).T

    def apply(self, x) -> np.ndarray:
        """𝓛x, matrix-free; x and the result of shape (size,)."""
        X = self.basis.matrix_form(x)
        return np.ascontiguousarray(self.apply_matrix_form(X)).ravel()

    @cached_property
    def matrix(self) -> sp.csr_matrix:
        """The assembled sparse generator (size, size) = Σ_t A_t ⊗ B_t (built on first access)."""
        nnz = sum(A.nnz * B.nnz for A, B in self.terms)
        require_memory(f"the assembled SO(4) generator at lmax = {self.lmax}", 3 * 16.0 * nnz,
                       hint="use apply() (matrix-free) or a lower lmax")
        M = sum(sp.kron(A, B, format="csr") for A, B in self.terms)
        return _clean(M)

    def kronecker_nnz(self) -> int:
        """Σ_t nnz(A_t) nnz(B_t): an upper bound on the nonzeros of :attr:`matrix`."""
        return int(sum(A.nnz * B.nnz for A, B in self.terms))

    def extended(self, extra: int) -> "SO4Operator":
        """The same generator at degree lmax + ``extra`` (cached); its restriction is this one (nested)."""
        cache = self.__dict__.setdefault("_extended", {})
        if extra not in cache:
            cache[extra] = SO4Operator(self.model, lmax=self.lmax + int(extra))
        return cache[extra]

    def residual_norm(self, x) -> float:
        """‖𝓛P‖ in L²(dA₊ dA₋)."""
        return self.basis.l2_norm(self.apply(x))

    def describe(self) -> dict:
        return {"lmax": self.lmax, "unknowns": self.size, "kronecker_terms": 2 + len(self.coupling),
                "per_sphere_nnz": [int(self.plus.nnz), int(self.minus.nnz)] + [int(A.nnz + B.nnz) for A, B in self.coupling]}


def gibbs_coefficients(model: SO4Model, lmax: int, *, beta: float | None = None, extra_degree: int = 40) -> np.ndarray:
    """Coefficients (size,) of exp(-βh)/Z (β = ``model.gibbs_beta`` unless given) by quadrature on the product
    Gauss grid of dealiasing degree ``extra_degree`` per sphere, Z by the same grid (mass 1 to round-off).

    h(Y) = ¼ YᵀGY + ½ g·Y in split coordinates ((G, g) = ``split_form``), so on the grid
    h = h₊(Π₊) + h₋(Π₋) + Π₊ᵀ(½G₊₋)Π₋: two per-sphere vectors and one matrix product.
    """
    if beta is None:
        beta = model.gibbs_beta
    if beta is None:
        raise InvalidTypeError("this model has no known Gibbs law (model.gibbs_beta is None); pass beta explicitly")
    pb = ProductBasis(lmax=lmax, radii=model.radii, extra_degree=extra_degree)
    G, g = (np.asarray(a, dtype=float) for a in model.hamiltonian.split_form)
    Pp, Pm = (p.reshape(-1, 3) for p in pb.grid_points())
    hp = 0.25 * np.einsum("ni,ij,nj->n", Pp, G[:3, :3], Pp) + 0.5 * Pp @ g[:3]
    hm = 0.25 * np.einsum("ni,ij,nj->n", Pm, G[3:, 3:], Pm) + 0.5 * Pm @ g[3:]
    H = hp[:, None] + hm[None, :] + (Pp @ (0.5 * G[:3, 3:])) @ Pm.T
    F = np.exp(-beta * (H - H.min()))
    x = pb.project(F.reshape(pb.grid_shape))
    return x / pb.mass(x)
