"""Spectral operators on S²_c and the Fokker–Planck operator of a :class:`~fokker_planck.model.Model`.

The forward Kolmogorov equation (MATH.md §3), conservative form, with respect to the
area element dA of S²_c:

    ∂P/∂t = 𝓛P = -div_S[(ω × Π) P] + ½ Σ_i A_i(A_i P),        A_i = (Π × σ_i)·∇.

With the rotation generators L_j f = (e_j × Π)·∇f, which are divergence-free on the
sphere, a drift of the form v = ω(Π) × Π = Σ_j ω_j (e_j × Π) has div_S(vP) = Σ_j L_j(ω_j P),
and A_i = -Σ_j σ_ij L_j.  Hence

    𝓛P = -Σ_j L_j(ω_j P) + ½ Σ_jk S_jk L_j L_k P,            S = Σ_i σ_i σ_iᵀ.

Every term is L_j applied to something, and L_j maps each degree l to itself with no
l = 0 component: mass ∫P dA is conserved exactly, to round-off, by the discretisation.

Spectral facts used (real basis of :mod:`conventions`):
  * L₃ = ∂_φ;  L₁ = i(J₊ + J₋)/2,  L₂ = (J₊ - J₋)/2 with the ladder operators
    J_± Y_lm = √((l ∓ m)(l ± m + 1)) Y_{l,m±1} (Condon–Shortley phase);
  * cos ϑ Y_lm = a_lm Y_{l+1,m} + a_{l-1,m} Y_{l-1,m},  a_lm = √(((l+1)² - m²)/((2l+1)(2l+3)));
  * multiplication by n₁ = [n₃, L₂] and by n₂ = [L₁, n₃]  (from [L_j, n_k] = L_j n_k).
Products with ω (a polynomial of degree d in Π for quadratic h) are assembled in the
space of degree lmax + d and truncated once, which makes the Galerkin matrix exact.
"""

from __future__ import annotations

import math
from functools import cached_property, lru_cache

import numpy as np
import scipy.sparse as sp

from .arguments import integer
from .basis import SpectralLayout, SphereBasis
from .errors import InvalidParameterError, InvalidTypeError
from .model import Model
from .resources import available_memory_bytes, require_memory

__all__ = ["rotation_generators", "coordinate_multipliers", "FokkerPlanckOperator", "operator_memory_bytes", "max_lmax_for_memory"]


def _full_index(l: np.ndarray, m: np.ndarray) -> np.ndarray:
    return l * l + l + m


@lru_cache(maxsize=16)
def _real_complex_maps(lmax: int) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """E: real coefficients → complex coefficients for all m; F: back (take the real part)."""
    l, m, part = SpectralLayout(lmax).arrays
    n_full = (lmax + 1) ** 2
    n = l.size
    k = np.arange(n)
    s2 = math.sqrt(2.0)
    ip = l * l + l + m
    im = l * l + l - m
    zero, pos = m == 0, m > 0
    cos_, sin_ = pos & (part == 0), pos & (part == 1)
    sgn = np.where(m % 2 == 0, 1.0, -1.0)
    # E: x → complex coefficients of all m (z = (x_C - i x_S)/√2, z_{-m} = (-1)^m conj z)
    rows = np.concatenate([ip[zero], ip[cos_], im[cos_], ip[sin_], im[sin_]])
    cols = np.concatenate([k[zero], k[cos_], k[cos_], k[sin_], k[sin_]])
    vals = np.concatenate([np.ones(zero.sum()), np.full(cos_.sum(), 1 / s2), sgn[cos_] / s2, np.full(sin_.sum(), -1j / s2), sgn[sin_] * 1j / s2])
    # F: back, taking the real part: x_C = Re z (m = 0), √2 Re z; x_S = Re(i√2 z)
    frows, fcols = k, ip
    fvals = np.where(zero, 1.0 + 0j, np.where(part == 0, s2 + 0j, 1j * s2))
    E = sp.csr_matrix((np.array(vals, complex), (rows, cols)), shape=(n_full, n))
    F = sp.csr_matrix((np.array(fvals, complex), (frows, fcols)), shape=(n, n_full))
    return E, F


def _to_real(K: sp.spmatrix, lmax: int) -> sp.csr_matrix:
    E, F = _real_complex_maps(lmax)
    R = (F @ K @ E).tocsr()
    R = sp.csr_matrix(R.real)
    R.eliminate_zeros()
    return R


@lru_cache(maxsize=16)
def rotation_generators(lmax: int) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
    """The matrices of L₁, L₂, L₃ in the real basis of degree ≤ lmax (each maps degree l to l)."""
    n_full = (lmax + 1) ** 2
    ls = np.concatenate([np.full(2 * l + 1, l) for l in range(lmax + 1)])
    ms = np.concatenate([np.arange(-l, l + 1) for l in range(lmax + 1)])
    src = _full_index(ls, ms)
    up = ms < ls
    cp = np.sqrt((ls[up] - ms[up]) * (ls[up] + ms[up] + 1.0))
    Jp = sp.csr_matrix((cp, (_full_index(ls[up], ms[up] + 1), src[up])), shape=(n_full, n_full))
    dn = ms > -ls
    cm = np.sqrt((ls[dn] + ms[dn]) * (ls[dn] - ms[dn] + 1.0))
    Jm = sp.csr_matrix((cm, (_full_index(ls[dn], ms[dn] - 1), src[dn])), shape=(n_full, n_full))
    Lz = sp.diags(1j * ms.astype(float))
    Lx = 0.5j * (Jp + Jm)
    Ly = 0.5 * (Jp - Jm)
    return tuple(_to_real(K, lmax) for K in (Lx, Ly, Lz))  # type: ignore[return-value]


@lru_cache(maxsize=16)
def coordinate_multipliers(lmax: int) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
    """Multiplication by n₁, n₂, n₃ (unit vector components), truncated to degree ≤ lmax."""
    lay = SpectralLayout(lmax)
    l, m, part = lay.arrays
    n = l.size
    cols = np.arange(n)
    lf, mf = l.astype(float), m.astype(float)
    up = l + 1 <= lmax
    a = np.sqrt(((lf + 1) ** 2 - mf**2) / ((2 * lf + 1) * (2 * lf + 3)))
    dn = l - 1 >= m
    bcoef = np.sqrt(np.maximum(lf**2 - mf**2, 0.0) / ((2 * lf - 1) * (2 * lf + 1)))
    rows = np.concatenate([lay.index(l[up] + 1, m[up], part[up]), lay.index(l[dn] - 1, m[dn], part[dn])])
    vals = np.concatenate([a[up], bcoef[dn]])
    cols = np.concatenate([cols[up], cols[dn]])
    Mz = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
    Lx, Ly, _ = rotation_generators(lmax)
    Mx = (Mz @ Ly - Ly @ Mz).tocsr()
    My = (Lx @ Mz - Mz @ Lx).tocsr()
    for M in (Mx, My):
        M.data[np.abs(M.data) < 1e-15] = 0.0
        M.eliminate_zeros()
    return Mx, My, Mz


@lru_cache(maxsize=16)
def _restriction_matrix(lmax_big: int, lmax: int) -> sp.csr_matrix:
    idx = SpectralLayout(lmax_big).restriction(lmax)
    n_big = (lmax_big + 1) ** 2
    return sp.csr_matrix((np.ones(idx.size), (np.arange(idx.size), idx)), shape=(idx.size, n_big))


def _complex_generators(lmax: int) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
    """L₁, L₂, L₃ and the multiplier n₃ in the complex basis Y_lm of degree ≤ lmax (index l² + l + m).

    The index is degree-major, so the restriction to degree ≤ L is the leading (L+1)² block.
    """
    n_full = (lmax + 1) ** 2
    ls = np.repeat(np.arange(lmax + 1), 2 * np.arange(lmax + 1) + 1)
    ms = np.arange(n_full) - ls * ls - ls
    lf, mf = ls.astype(float), ms.astype(float)
    up = ms < ls
    cp = np.sqrt((lf[up] - mf[up]) * (lf[up] + mf[up] + 1.0))
    src = np.arange(n_full)
    # J₊ has real entries and J₋ = J₊ᵀ
    jp_r, jp_c = src[up] + 1, src[up]
    Lx = sp.csr_matrix((np.concatenate([0.5j * cp, 0.5j * cp]), (np.concatenate([jp_r, jp_c]), np.concatenate([jp_c, jp_r]))), shape=(n_full, n_full))
    Ly = sp.csr_matrix((np.concatenate([0.5 * cp, -0.5 * cp]) + 0j, (np.concatenate([jp_r, jp_c]), np.concatenate([jp_c, jp_r]))), shape=(n_full, n_full))
    Lz = sp.diags(1j * mf).tocsr()
    # cos ϑ Y_lm = a_lm Y_{l+1,m} + a_{l-1,m} Y_{l-1,m}
    ok = ls + 1 <= lmax
    a = np.sqrt(((lf[ok] + 1) ** 2 - mf[ok] ** 2) / ((2 * lf[ok] + 1) * (2 * lf[ok] + 3)))
    to = (ls[ok] + 1) ** 2 + (ls[ok] + 1) + ms[ok]
    Mz = sp.csr_matrix((np.concatenate([a, a]) + 0j, (np.concatenate([to, src[ok]]), np.concatenate([src[ok], to]))), shape=(n_full, n_full))
    return Lx, Ly, Lz, Mz


def _quadratic_drift_matrix(lmax: int, c: float, w0: np.ndarray, W1: np.ndarray, W2: np.ndarray) -> sp.csr_matrix:
    """-Σ_j L_j P M_{ω_j} P for ω_j = w0_j + c W1_ja n_a + c² W2_jab n_a n_b (P: degree ≤ lmax), exact.

    Built in the complex basis of degree ≤ lmax + 1 (:func:`_complex_generators`), where the
    truncated products P n_a n_b P = P n_a P' n_b P are exact (n_b raises the degree by one),
    with n₁ = [n₃, L₂] and n₂ = [L₁, n₃]; ω for all j is one sparse matrix of the stacked
    blocks, and -Σ_j L_j (…) one more product; then the real basis (:func:`_to_real`).
    """
    L = int(lmax)
    n = (L + 1) ** 2
    K = L + 1
    Lx, Ly, Lz, Mz = _complex_generators(K)
    Mx = (Mz @ Ly - Ly @ Mz).tocsr()
    My = (Lx @ Mz - Mz @ Lx).tocsr()
    mult = (Mx, My, Mz)
    rows, cols, vals = [np.arange(3 * n)], [np.tile(np.arange(n), 3)], [np.repeat(np.asarray(w0, dtype=complex), n)]

    def add(M, coef):  # coef[j] · M into the stacked blocks j = 0, 1, 2
        M = M.tocoo()
        for j in np.flatnonzero(coef):
            rows.append(M.row + j * n), cols.append(M.col), vals.append(coef[j] * M.data)

    for a in range(3):
        if np.any(W1[:, a] != 0):
            add(mult[a][:n, :n], c * W1[:, a])
    # n_a n_b = n_b n_a (exact products): the symmetrised coefficients, a ≤ b
    for a in range(3):
        for b in range(a, 3):
            coef = c * c * (W2[:, a, b] + W2[:, b, a] if a != b else W2[:, a, a])
            if np.any(coef != 0):
                add(mult[a][:n, :] @ mult[b][:, :n], coef)
    Omega = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * n, n))
    G = sp.hstack([Lj[:n, :n] for Lj in (Lx, Ly, Lz)], format="csr")
    out = _to_real(-(G @ Omega), L)
    out.data[np.abs(out.data) < 1e-15 * max(1.0, np.abs(out.data).max(initial=0.0))] = 0.0
    out.eliminate_zeros()
    return out


#: spectral content of ω above its declared degree (relative) that counts as aliasing
ALIASING_TOL = 1e-12


def check_omega_degree(model: Model) -> None:
    """Refuse a Hamiltonian whose ``degree`` understates the degree of ω(Π) (the grid would alias).

    ω is analysed on a grid six degrees finer than its declared degree d; a relative share
    above :data:`ALIASING_TOL` of its coefficients beyond degree d is an InvalidParameterError.
    """
    d = max(model.omega_degree, 0)
    probe = SphereBasis(lmax=d + 6, radius=model.casimir, extra_degree=0)
    w = model.omega(probe.points)
    total = tail = 0.0
    for j in range(3):
        x = probe.analysis(np.ascontiguousarray(w[..., j]))
        total += float(np.sum(x**2))
        tail += float(np.sum(x[probe.l > d] ** 2))
    share = math.sqrt(tail / total) if total > 0 else 0.0
    if not share <= ALIASING_TOL:
        deg = model.hamiltonian.degree
        raise InvalidParameterError(
            f"the Hamiltonian's degree = {deg} understates it: the drift's rotation rate ω(Π) has a share {share:.2g} "
            f"of its norm above degree {d}, which the dealiasing grid would alias; "
            "expected degree = the polynomial degree of h (for a non-polynomial h, one at which it is a polynomial to round-off)"
        )


def operator_memory_bytes(lmax: int) -> float:
    """Estimated peak memory of assembling 𝓛 at degree ``lmax`` and factoring it once (sparse LU).

    Measured on this package's operators: the Galerkin matrix has about 15 nonzeros per
    row (assembly holds about six such matrices at once) and the COLAMD-ordered LU fill grows
    like (lmax + 1)³ (2.1·10⁶ nonzeros at lmax 128); 16 bytes per stored nonzero.
    """
    n = (lmax + 1) ** 2
    lu_nnz = 2.1e6 * ((lmax + 1) / 129.0) ** 3
    grid = 8.0 * 3 * 2 * (lmax + 2) * (4 * lmax + 8)  # points and ω on the dealiasing grid
    return 16.0 * (6 * 15 * n + lu_nnz) + grid


def max_lmax_for_memory() -> int:
    """The largest lmax whose :func:`operator_memory_bytes` fits in the available memory."""
    have = available_memory_bytes()
    lo, hi = 2, 4096
    while lo < hi:
        mid = (lo + hi + 1) // 2
        lo, hi = (mid, hi) if operator_memory_bytes(mid) <= have else (lo, mid - 1)
    return lo


class FokkerPlanckOperator:
    """The Fokker–Planck generator 𝓛 of a model, discretised up to degree ``lmax``.

    𝓛P = -Σ_j L_j(ω_j P) + ½ Σ_jk S_jk L_j L_k P   (module docstring), acting on the real
    coefficient vector x of shape ((lmax+1)²,).

    * :meth:`apply` is the matrix-free pseudo-spectral application: one synthesis, three
      products ω_j P on a grid that is exact for quadratic h, three analyses, and the
      sparse generators.
    * :attr:`matrix` = :attr:`drift_matrix` + :attr:`diffusion_matrix` is the assembled
      sparse Galerkin matrix (exact assembly for quadratic h; column-wise pseudo-spectral
      assembly otherwise).
    """

    def __init__(self, model: Model, *, lmax: int) -> None:
        if not isinstance(model, Model):
            raise InvalidTypeError(f"model must be a fokker_planck.Model, got {model!r}")
        lmax = integer("lmax", lmax, minimum=2)
        require_memory(f"lmax = {lmax} ({(lmax + 1) ** 2} unknowns)", operator_memory_bytes(lmax),
                       hint=f"expected an lmax whose operator fits, e.g. lmax <= {max_lmax_for_memory()}")
        self.model = model
        self.basis = SphereBasis(lmax=lmax, radius=model.casimir, extra_degree=max(model.omega_degree, 1))
        self.lmax = self.basis.lmax
        self.size = self.basis.size
        if model.omega_polynomial() is None:
            check_omega_degree(model)

    def extended(self, extra: int) -> "FokkerPlanckOperator":
        """The same generator at degree lmax + ``extra`` (cached).  Galerkin matrices are nested:
        its matrix restricted to the degrees ≤ lmax is this operator's :attr:`matrix`, so it serves
        both the solve and the estimate of the truncation error (:mod:`fokker_planck.steady`)."""
        cache = self.__dict__.setdefault("_extended", {})
        if extra not in cache:
            cache[extra] = FokkerPlanckOperator(self.model, lmax=self.lmax + extra)
        return cache[extra]

    @cached_property
    def _gens(self) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
        return rotation_generators(self.lmax)

    @cached_property
    def _omega_grid(self) -> np.ndarray:
        """ω_j at the grid nodes, shape (3, nlat, nphi): only :meth:`apply` needs it (built on first use)."""
        return np.ascontiguousarray(np.moveaxis(self.model.omega(self.basis.points), -1, 0))

    @cached_property
    def energy_grid(self) -> np.ndarray:
        """h at the grid nodes, shape (nlat, nphi)."""
        return self.model.hamiltonian.value(self.basis.points)

    # -- pieces ----------------------------------------------------------------
    @cached_property
    def diffusion_matrix(self) -> sp.csr_matrix:
        """½ Σ_jk S_jk L_j L_k: block diagonal in l (isotropic: -½σ² l(l+1), diagonal)."""
        S = self.model.noise.covariance
        sigma = self.model.noise.isotropic_sigma
        if sigma is not None:
            l = self.basis.l.astype(float)
            return sp.diags(-0.5 * sigma**2 * l * (l + 1)).tocsr()
        D = sp.csr_matrix((self.size, self.size))
        for j in range(3):
            for k in range(3):
                if S[j, k] != 0:
                    D = D + (0.5 * S[j, k]) * (self._gens[j] @ self._gens[k])
        D = D.tocsr()
        D.eliminate_zeros()
        return D

    @cached_property
    def drift_matrix(self) -> sp.csr_matrix:
        """-Σ_j L_j M_{ω_j}, the transport and dissipative drift."""
        poly = self.model.omega_polynomial()
        if poly is None:
            return self._drift_matrix_by_columns()
        return _quadratic_drift_matrix(self.lmax, self.model.casimir, *poly)

    def _drift_matrix_by_columns(self) -> sp.csr_matrix:
        """-Σ_j L_j M_{ω_j} for a polynomial ω of any degree d (a non-quadratic h), assembled exactly.

        ω_j(Π) restricted to the orbit is fitted, to round-off, by the monomials n^α, |α| ≤ d,
        of the unit vector n = Π/c (least squares on a grid that resolves degree d); then
        M_{ω_j} = Σ_α c_jα M₁^α₁ M₂^α₂ M₃^α₃ with the coordinate multipliers of degree lmax + d,
        truncated once, as for the quadratic case.
        """
        d = max(self.model.omega_degree, 0)
        alphas = [(a, b, k - a - b) for k in range(d + 1) for a in range(k + 1) for b in range(k - a + 1)]
        probe = SphereBasis(lmax=d + 2, radius=self.model.casimir, extra_degree=0)
        n = probe.unit_points.reshape(-1, 3)
        V = np.stack([n[:, 0] ** a * n[:, 1] ** b * n[:, 2] ** c for a, b, c in alphas], axis=1)
        W = self.model.omega(probe.points).reshape(-1, 3)
        C, *_ = np.linalg.lstsq(V, W, rcond=None)
        misfit = float(np.max(np.abs(V @ C - W))) / max(float(np.max(np.abs(W))), 1e-300)
        if misfit > 1e3 * ALIASING_TOL:
            raise InvalidParameterError(f"ω(Π) is not a polynomial of degree {d} on the orbit (misfit {misfit:.2g}); give the Hamiltonian's true degree")
        K = self.lmax + d
        R = _restriction_matrix(K, self.lmax)
        E = R.T.tocsr()
        M = coordinate_multipliers(K)
        mono = {(0, 0, 0): sp.identity((K + 1) ** 2, format="csr")}
        for alpha in alphas[1:]:
            a = next(i for i in range(3) if alpha[i] > 0)
            prev = tuple(alpha[i] - (i == a) for i in range(3))
            mono[alpha] = (M[a] @ mono[prev]).tocsr()
        out = sp.csr_matrix((self.size, self.size))
        for j in range(3):
            Mw = sum((C[i, j] * mono[alpha] for i, alpha in enumerate(alphas) if C[i, j] != 0), sp.csr_matrix(mono[(0, 0, 0)].shape))
            out = out - self._gens[j] @ (R @ sp.csr_matrix(Mw) @ E)
        out = out.tocsr()
        out.data[np.abs(out.data) < 1e-15 * max(1.0, np.abs(out.data).max(initial=0.0))] = 0.0
        out.eliminate_zeros()
        return out

    @cached_property
    def matrix(self) -> sp.csr_matrix:
        """The assembled generator, sparse (size, size); row 0 (mass) is identically zero."""
        G = (self.drift_matrix + self.diffusion_matrix).tocsr()
        G.sort_indices()
        return G

    # -- matrix-free -------------------------------------------------------------
    def apply_drift(self, x: np.ndarray) -> np.ndarray:
        """-Σ_j L_j(ω_j P) by pseudo-spectral products on the dealiasing grid."""
        b = self.basis
        P = b.synthesis(x)
        out = np.zeros(self.size)
        for j in range(3):
            out -= self._gens[j] @ b.analysis(self._omega_grid[j] * P)
        return out

    def apply(self, x: np.ndarray) -> np.ndarray:
        """𝓛x, matrix-free (pseudo-spectral drift + sparse diffusion); shape (size,)."""
        x = self.basis.check_coefficients(x)
        return self.apply_drift(x) + self.diffusion_matrix @ x

    def residual_norm(self, x: np.ndarray) -> float:
        """‖𝓛P‖ in L²(dA) — the size of ∂P/∂t."""
        return self.basis.l2_norm(self.matrix @ x)
