"""Spectral operators on S²_c and the Fokker–Planck operator of a :class:`~fokker_planck.systems.model.Model`.

The forward Kolmogorov equation (docs/maths.md §4), conservative form, with respect to the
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

import itertools
import math
from functools import cached_property, lru_cache

import numpy as np
import scipy.sparse as sp

from fokker_planck.checks import integer
from fokker_planck.geometry.harmonics import SpectralLayout, SphereBasis
from fokker_planck.errors import InvalidParameterError, InvalidTypeError, SolverError
from fokker_planck.systems.model import Model
from fokker_planck.resources import available_memory_bytes, require_memory

SQRT2 = math.sqrt(2.0)

__all__ = ["rotation_generators", "coordinate_multipliers", "FokkerPlanckOperator", "operator_memory_bytes", "max_lmax_for_memory",
           "parity_labels", "parity_symmetries"]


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


#: the largest shift in l or m of a composed band (the drift: J± ν_p ν_q reaches δm = ±3)
_PAD = 3


@lru_cache(maxsize=8)
def _band_tables(K: int, dtype=float) -> tuple[dict, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Closed-form matrix elements of the band operators of the complex basis Y_lm, degree ≤ K.

    An operator O with O Y_lm = Σ_(δl,δm) c_(δl,δm)(l, m) Y_{l+δl, m+δm} is stored as bands
    {(δl, δm): c}.  The tables here are c over -3 ≤ l ≤ K + 3, -6 ≤ m ≤ K + 3 (index
    [l + 3, m + 6]; zero outside |m| ≤ l ≤ K), read shifted by :func:`_band_view`.  With
    ν₊ = n₁ + i n₂ = sin ϑ e^{iφ}, ν₋ = n₁ - i n₂, ν₃ = n₃ = cos ϑ (Condon–Shortley phase,
    orthonormal Y_lm):

        ν₊ Y_lm = -√((l+m+1)(l+m+2)/((2l+1)(2l+3))) Y_{l+1,m+1} + √((l-m)(l-m-1)/((2l-1)(2l+1))) Y_{l-1,m+1},
        ν₋ Y_lm =  √((l-m+1)(l-m+2)/((2l+1)(2l+3))) Y_{l+1,m-1} - √((l+m)(l+m-1)/((2l-1)(2l+1))) Y_{l-1,m-1},
        ν₃ Y_lm =  √(((l+1)²-m²)/((2l+1)(2l+3))) Y_{l+1,m} + √((l²-m²)/((2l-1)(2l+1))) Y_{l-1,m},

    and J± (module docstring), m (L₃ = i m) and 1.  Returns (ν, J₊, J₋, m, 1): ν maps 0, 1, 2
    (ν₊, ν₋, ν₃) to its two bands, the others are one band each (δl = 0, δm = ±1, 0, 0).
    Only the orders m ≥ -3 are kept: the real basis reads the rows m' ≥ 0 (:func:`_bands_to_real`).
    ``dtype``: the real type of the tables (np.longdouble for the residuals of :mod:`fokker_planck.spectral.sphere.steady`).
    """
    P = _PAD
    l = np.arange(-P, K + 1 + P, dtype=dtype)[:, None]
    m = np.arange(-2 * P, K + 1 + P, dtype=dtype)[None, :]
    one = ((np.abs(m) <= l) & (l <= K)).astype(dtype)
    up = np.abs((2 * l + 1) * (2 * l + 3))  # (nonzero for integer l)
    dn = np.abs((2 * l - 1) * (2 * l + 1))
    lpm, lmm = l + m, l - m
    # all eight tables at once: sign · one · √(max(num, 0)/den), den > 0 (outside the valid (l, m) masked by 0)
    num = np.empty((8,) + one.shape, dtype=dtype)
    for i, v in enumerate(((lpm + 1) * (lpm + 2), lmm * (lmm - 1), (lmm + 1) * (lmm + 2), lpm * (lpm - 1),
                           (l + 1) ** 2 - m * m, l * l - m * m, lmm * (lpm + 1), lpm * (lmm + 1))):
        num[i] = v
    den = np.concatenate([up, dn, up, dn, up, dn, np.ones_like(up), np.ones_like(up)], axis=1).T[:, :, None]  # (8, l, 1)
    sign = np.array([-1.0, 1.0, 1.0, -1.0, 1.0, 1.0, 1.0, 1.0], dtype=dtype)[:, None, None]
    t = (sign * one) * np.sqrt(np.maximum(num, 0.0, out=num) / den)
    t.flags.writeable = False
    nu = {0: {(1, 1): t[0], (-1, 1): t[1]}, 1: {(1, -1): t[2], (-1, -1): t[3]}, 2: {(1, 0): t[4], (-1, 0): t[5]}}
    mm = one * m
    for a in (mm, one):
        a.flags.writeable = False
    return nu, t[6], t[7], mm, one


def _source_orders(K: int, step: int = 1) -> np.ndarray:
    """The orders m of the bands' common grid of sources: -3 … K (``step`` 1), or the even ones
    -2, 0, … ≤ K (``step`` 2: an operator that commutes with the π-rotation about e₃ couples
    only orders of equal parity, and the block of B₀ has even orders)."""
    return np.arange(-_PAD, K + 1) if step == 1 else np.arange(-2, K + 1, 2)


def _band_view(table: np.ndarray, L: int, dl: int = 0, dm: int = 0, step: int = 1) -> np.ndarray:
    """table[l + dl, m + dm] over the sources 0 ≤ l ≤ L and the orders m of :func:`_source_orders`
    (a view; the bands' common grid)."""
    P = _PAD
    if step == 1:
        return table[P + dl : P + dl + L + 1, P + dm : P + dm + table.shape[1] - 2 * P]
    K = table.shape[1] - 3 * P - 1
    start = 2 * P - 2 + dm  # the column of m = -2 (table index m + 2P)
    return table[P + dl : P + dl + L + 1, start : start + 2 * ((K + 2) // 2) + 1 : 2]


def _accumulate(bands: dict, key: tuple[int, int], term: np.ndarray) -> None:
    if key in bands:
        bands[key] += term
    else:
        bands[key] = term


def _compose(outer: dict, inner: dict, L: int, coef: complex = 1.0, into: dict | None = None, step: int = 1) -> dict:
    """coef · (outer ∘ inner) as bands over the sources of degree ≤ L (outer: tables, inner: bands)."""
    out = {} if into is None else into
    for (dli, dmi), ci in inner.items():
        c = ci if coef == 1.0 else coef * ci
        for (dlo, dmo), co in outer.items():
            _accumulate(out, (dli + dlo, dmi + dmo), c * _band_view(co, L, dli, dmi, step))
    return out


@lru_cache(maxsize=16)
def _real_index_tables(lmax: int) -> tuple[np.ndarray, np.ndarray]:
    """Real-layout positions of (l, m, cosine) and (l, m, sine), flat over [l, m] with 0 ≤ m ≤ l ≤ lmax (-1 elsewhere)."""
    l, m, part = SpectralLayout(lmax).arrays
    C = np.full((lmax + 1) ** 2, -1, dtype=np.int64)
    S = np.full((lmax + 1) ** 2, -1, dtype=np.int64)
    k = np.arange(l.size)
    C[(l * (lmax + 1) + m)[part == 0]] = k[part == 0]
    S[(l * (lmax + 1) + m)[part == 1]] = k[part == 1]
    for a in (C, S):
        a.flags.writeable = False
    return C, S


def _bands_to_entries(bands: dict, K: int, lmax: int, step: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The real-basis entries (rows, cols, vals) (degree ≤ lmax; duplicates not summed) of a real
    operator given by its complex bands on degree ≤ K over the sources of :func:`_source_orders`.

    With z_lm = (x_C - i x_S)/√2, z_{l,-m} = (-1)^m conj z_lm (m > 0) and z_l0 = x_C, a complex
    element v = a + ib from (l, m) to (l', m' ≥ 0) gives, with s = 1 (m ≥ 0) or (-1)^m,
    t = -1 (m > 0) or (-1)^m, g = 1 (m = 0) or 1/√2, f = 1 (m' = 0) or √2:
    (C', C) += f s g a,  (C', S) += -f t g b,  (S', C) += -√2 s g b,  (S', S) += -√2 t g a
    (the sine entries only where m ≠ 0, m' > 0).  Only the rows m' ≥ 0 are read (those of a
    real operator with m' < 0 are their conjugates).  With ``step`` 2 (even orders only) the
    entries are those of the columns of even order, all that an operator commuting with the
    π-rotation about e₃ needs for them.
    """
    L = int(lmax)
    keys = list(bands)
    dl = np.array([k[0] for k in keys], dtype=np.int64)
    dm = np.array([k[1] for k in keys], dtype=np.int64)
    mo = _source_orders(K, step)  # the order of each column of the grid
    V = np.empty((len(keys), L + 1, mo.size), dtype=np.result_type(complex, *(b.dtype for b in bands.values())))
    m0 = int(mo[0])
    for q, key in enumerate(keys):  # with the targets out of range (l' > lmax, m' < 0) zeroed
        V[q] = bands[key]
        if key[0] > 0:
            V[q, L + 1 - key[0] :] = 0.0
        low = max(0, -((key[1] + m0) // step))  # the columns with m + δm < 0: m0 + step·i < -δm
        if low:
            V[q, :, :low] = 0.0
    k = np.flatnonzero(V != 0)
    v = V.ravel()[k]
    q, k = np.divmod(k, V.shape[1] * V.shape[2])
    l_src, j = np.divmod(k, V.shape[2])
    m_src = mo[j]
    l_dst, m_dst = l_src + dl[q], m_src + dm[q]
    # the factors by order (source)
    sqrt2 = np.sqrt(V.real.dtype.type(2))  # (in the bands' precision)
    par = np.where(mo % 2 == 0, 1.0, -1.0)
    g = np.where(mo == 0, 1.0, 1.0 / sqrt2)
    sg = (np.where(mo >= 0, 1.0, par) * g)[j]
    tg = (np.where(mo > 0, -1.0, par) * g)[j]
    f = np.where(m_dst == 0, 1.0, sqrt2)
    IC, IS = _real_index_tables(L)
    dst, src = l_dst * (L + 1) + m_dst, l_src * (L + 1) + np.abs(m_src)
    rc, cc = IC[dst], IC[src]
    a, b = v.real, v.imag
    ra, rb = a != 0, b != 0  # the parts that are exactly zero (by symmetry) give no entries
    src_s, dst_s = m_src != 0, m_dst > 0
    cs, sc, ss, cc_ = src_s & rb, dst_s & rb, src_s & dst_s & ra, ra
    rows = np.concatenate([rc[cc_], rc[cs], IS[dst[sc]], IS[dst[ss]]])
    cols = np.concatenate([cc[cc_], IS[src[cs]], cc[sc], IS[src[ss]]])
    vals = np.concatenate([(f * sg * a)[cc_], (-f * tg * b)[cs], (-sqrt2 * sg * b)[sc], (-sqrt2 * tg * a)[ss]])
    return rows, cols, vals


def _prune(M: sp.spmatrix) -> sp.spmatrix:
    """Drop the stored entries below 1e-15 of the largest (round-off of cancellations), in place."""
    M.data[np.abs(M.data) < 1e-15 * max(1.0, np.abs(M.data).max(initial=0.0))] = 0.0
    M.eliminate_zeros()
    return M


def _bands_to_real(bands: dict, K: int, lmax: int) -> sp.csr_matrix:
    """The real-basis matrix (degree ≤ lmax) of a real operator given by its complex bands on degree
    ≤ K (:func:`_bands_to_entries`); duplicates summed, round-off of cancellations dropped."""
    rows, cols, vals = _bands_to_entries(bands, K, lmax)
    n = (int(lmax) + 1) ** 2
    return _prune(sp.csr_matrix((vals, (rows, cols)), shape=(n, n)))


#: n_a = Σ_p T_ap ν_p with ν = (ν₊, ν₋, ν₃):  n₁ = (ν₊ + ν₋)/2,  n₂ = (ν₊ - ν₋)/(2i)
_NU_OF_N = np.array([[0.5, 0.5, 0.0], [-0.5j, 0.5j, 0.0], [0.0, 0.0, 1.0]])
#: L_j = Σ_p V_jp G_p with G = (J₊, J₋, m):  L₁ = i(J₊ + J₋)/2,  L₂ = (J₊ - J₋)/2,  L₃ = i m
_GENERATORS_OF_LADDER = np.array([[0.5j, 0.5j, 0.0], [0.5, -0.5, 0.0], [0.0, 0.0, 1.0j]])
#: the same as nested lists (plain Python for the 3 × 3 sums below): V, U = -Vᵀ, T, and the nonzero
#: U_kj of each j as (k, U_kj) and T_ap of each a as (p, T_ap)
_V_OF_LADDER = _GENERATORS_OF_LADDER.tolist()
_U_OF_LADDER = [[-_V_OF_LADDER[j][k] for j in range(3)] for k in range(3)]
_T_OF_NU = _NU_OF_N.tolist()
_U_NONZERO = tuple(tuple((k, _U_OF_LADDER[k][j]) for k in range(3) if _U_OF_LADDER[k][j] != 0) for j in range(3))
_U_ROW_NONZERO = tuple(tuple((j, _U_OF_LADDER[k][j]) for j in range(3) if _U_OF_LADDER[k][j] != 0) for k in range(3))
_T_NONZERO = tuple(tuple((p, _T_OF_NU[a][p]) for p in range(3) if _T_OF_NU[a][p] != 0) for a in range(3))


def _omega_ladder_coefficients(c: float, w0, W1, W2) -> tuple[list, list, list]:
    """The coefficients of Ω_k = -Σ_j V_jk ω_j = b0_k + Σ_p b1_kp ν_p + Σ_(p≤q) b2_kpq ν_p ν_q
    (:func:`_quadratic_drift_bands`) as nested lists of complex numbers [k], [k][p], [k][p][q]:
    with U = -Vᵀ, b0 = U w0, b1 = c U W1 T, b2_kpq = c² Σ U_kj W2_jab T_ap T_bq, symmetrised onto
    p ≤ q (b2_kpq + b2_kqp for p < q).  Plain Python on these 3 × 3 (× 3) arrays, skipping the zeros
    (cheaper than numpy's first calls in a fresh process).  Every real number is made complex(x, 0.0)
    before it multiplies: products of complex numbers only, whose rounding (signed zeros and
    non-finite values included) every Python version shares (from 3.14 a float times a complex is
    not promoted)."""
    w0, W1, W2 = (np.asarray(a, dtype=float).tolist() for a in (w0, W1, W2))
    w0 = [complex(x) for x in w0]
    W1 = [[complex(x) for x in row] for row in W1]
    W2 = [[[complex(x) for x in row] for row in plane] for plane in W2]
    cc, c = complex(c * c), complex(c)
    R = range(3)
    b0, b1 = [0j] * 3, [[0j] * 3 for _ in R]
    for k in R:  # (loops, not generator expressions: a fresh generator costs more than these sums)
        for j, ukj in _U_ROW_NONZERO[k]:
            if w0[j] != 0:
                b0[k] += ukj * w0[j]
        for a in R:
            uw = 0j  # (U W1)_ka
            for j, ukj in _U_ROW_NONZERO[k]:
                if W1[j][a] != 0:
                    uw += ukj * W1[j][a]
            for p, tap in _T_NONZERO[a]:
                b1[k][p] += uw * tap
        b1[k] = [c * z for z in b1[k]]
    b2 = [[[0j] * 3 for _ in R] for _ in R]
    for j in R:  # (over the nonzero U_kj, T_ap, T_bq only)
        for a in R:
            for b in R:
                w = W2[j][a][b]
                if w == 0:
                    continue
                for k, ukj in _U_NONZERO[j]:
                    u = cc * ukj * w
                    for p, tap in _T_NONZERO[a]:
                        for q, tbq in _T_NONZERO[b]:
                            b2[k][p][q] += u * tap * tbq
    for k in R:  # ν_p ν_q = ν_q ν_p: the terms p > q onto p < q
        for p in R:
            for q in range(p + 1, 3):
                b2[k][p][q] += b2[k][q][p]
    return b0, b1, b2


def _quadratic_drift_bands(lmax: int, c: float, w0: np.ndarray, W1: np.ndarray, W2: np.ndarray, step: int = 1,
                           dtype=float) -> dict:
    """The complex bands of -Σ_j L_j P M_{ω_j} P for ω_j = w0_j + c W1_ja n_a + c² W2_jab n_a n_b
    (P: degree ≤ lmax), exact, over the sources of :func:`_source_orders` (tables of degree lmax + 1).

    In the complex basis every factor is a band operator with closed-form elements
    (:func:`_band_tables`): with n = Tν (:data:`_NU_OF_N`) and L = VG
    (:data:`_GENERATORS_OF_LADDER`), -Σ_j L_j ω_j = Σ_k G_k Ω_k, Ω_k = -Σ_j V_jk ω_j a
    polynomial of degree 2 in ν.  The products ν_p ν_q are composed on the degrees ≤ lmax + 1,
    so the truncated product P ν_p ν_q P is exact (ν_q raises the degree by at most one) and
    ν_p ν_q = ν_q ν_p.
    """
    L = int(lmax)
    K = L + 1
    nu, jp, jm, mm, one = _band_tables(K, dtype)
    b0, b1, b2 = _omega_ladder_coefficients(c, w0, W1, W2)
    nz0 = [z != 0 for z in b0]
    nz1 = [[z != 0 for z in row] for row in b1]
    nz2 = [[[z != 0 for z in row] for row in plane] for plane in b2]
    products = {}  # the model-independent ν_p ν_q, p ≤ q (real bands)
    for p in range(3):
        for q in range(p, 3):
            if nz2[0][p][q] or nz2[1][p][q] or nz2[2][p][q]:
                products[p, q] = _compose(nu[p], {key: _band_view(tab, L, step=step) for key, tab in nu[q].items()}, L, step=step)
    drift: dict = {}
    for k, ladder in enumerate((jp, jm, mm)):
        omega: dict = {}
        if nz0[k]:
            omega[0, 0] = b0[k] * _band_view(one, L, step=step)
        for p in range(3):
            if nz1[k][p]:
                for key, tab in nu[p].items():
                    _accumulate(omega, key, b1[k][p] * _band_view(tab, L, step=step))
        for (p, q), bands in products.items():
            if nz2[k][p][q]:
                for key, band in bands.items():
                    _accumulate(omega, key, b2[k][p][q] * band)
        _compose({(0, (1, -1, 0)[k]): ladder}, omega, L, into=drift, step=step)
    return drift


def _quadratic_drift_matrix(lmax: int, c: float, w0: np.ndarray, W1: np.ndarray, W2: np.ndarray) -> sp.csr_matrix:
    """-Σ_j L_j P M_{ω_j} P (:func:`_quadratic_drift_bands`), exact, in the real basis of degree ≤ lmax:
    one conversion (:func:`_bands_to_real`)."""
    return _bands_to_real(_quadratic_drift_bands(lmax, c, w0, W1, W2), int(lmax) + 1, lmax)


def _diffusion_bands(lmax: int, S: np.ndarray, step: int = 1, dtype=float) -> dict:
    """The complex bands of ½ Σ_jk S_jk L_j L_k (degree ≤ lmax), from those of G_p G_q (L = VG,
    :data:`_GENERATORS_OF_LADDER`): ½ Σ_pq (VᵀSV)_pq G_p G_q (tables of degree lmax + 1)."""
    L = int(lmax)
    K = L + 1  # (the tables of the drift; G_p keeps the degree)
    nu, jp, jm, mm, one = _band_tables(K, dtype)
    V = _GENERATORS_OF_LADDER
    C = 0.5 * (V.T @ np.asarray(S, dtype=complex) @ V)
    G = [{(0, 1): jp}, {(0, -1): jm}, {(0, 0): mm}]
    bands: dict = {}
    for q in range(3):
        inner = {key: _band_view(tab, L, step=step) for key, tab in G[q].items()}
        for p in range(3):
            if C[p, q] != 0:
                _compose(G[p], inner, L, C[p, q], into=bands, step=step)
    return bands


def _diffusion_bands_matrix(lmax: int, S: np.ndarray) -> sp.csr_matrix:
    """½ Σ_jk S_jk L_j L_k in the real basis of degree ≤ lmax (:func:`_diffusion_bands`, :func:`_bands_to_real`)."""
    return _bands_to_real(_diffusion_bands(lmax, S), int(lmax) + 1, lmax)


#: the π-rotations about e₁, e₂, e₃ as diagonal matrices R = diag(s), rows s
_AXIS_SIGNS = ((1, -1, -1), (-1, 1, -1), (-1, -1, 1))
#: for the coefficients w0_j, W1_ja, S_ja, W2_jab (in this order, each in C order) the bit mask of the
#: rotations R = diag(s) under which the coefficient's sign product s_j (s_a (s_b)) is -1
_BROKEN_ROTATIONS = tuple(
    sum(1 << r for r, s in enumerate(_AXIS_SIGNS) if math.prod(s[i] for i in idx) < 0)
    for idx in [*itertools.product(range(3), repeat=1), *itertools.product(range(3), repeat=2),
                *itertools.product(range(3), repeat=2), *itertools.product(range(3), repeat=3)])


def parity_labels(l: np.ndarray, m: np.ndarray, part: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The signs (0: +1, 1: -1) of the real basis functions (l, m, part) under the π-rotations about
    e₁, e₂, e₃: (l + m + part) mod 2, (l + part) mod 2, m mod 2.

    (About e₃, φ → φ + π multiplies cos mφ and sin mφ by (-1)^m; about e₁, ϑ → π - ϑ and φ → -φ
    multiply P_l^m(cos ϑ) by (-1)^(l+m) and sin mφ by -1; about e₂, their product.)
    """
    return (l + m + part) % 2, (l + part) % 2, m % 2


def parity_symmetries(model: Model, poly=None) -> tuple[bool, bool, bool]:
    """Whether 𝓛 commutes with the π-rotation R_a about e_a, a = 1, 2, 3, read off the model exactly.

    Proof.  For a rotation R, (R f)(Π) = f(RᵀΠ) and the generators transform as vectors,
    R L_j R⁻¹ = Σ_k R_kj L_k, while R M_w R⁻¹ = M_{w∘Rᵀ} for a multiplier.  Hence

        R 𝓛 R⁻¹ P = -Σ_k L_k((R ω(RᵀΠ))_k P) + ½ Σ_kl (R S Rᵀ)_kl L_k L_l P,

    so 𝓛 commutes with R when ω is equivariant, R ω(RᵀΠ) = ω(Π), and R S Rᵀ = S.  For
    R = diag(s) and the polynomial ω_j = w0_j + W1_ja Π_a + W2_jab Π_a Π_b of a quadratic h
    (:meth:`Model.omega_polynomial`) these are: every coefficient w0_j, W1_ja, W2_jab, S_jk whose
    sign product s_j, s_j s_a, s_j s_a s_b, s_j s_k is -1 vanishes — tested exactly (== 0), so a
    symmetry is never claimed on round-off.  The truncation to degree ≤ lmax commutes with
    rotations, so the Galerkin matrix commutes with R too: it couples no two basis functions of
    different sign under R (:func:`parity_labels`).  A non-quadratic h: no symmetry is claimed.
    ``poly``: :meth:`Model.omega_polynomial` when known (else it is computed).
    """
    poly = model.omega_polynomial() if poly is None else poly
    if poly is None:
        return (False, False, False)
    # (3 + 9 + 9 + 27 numbers: plain Python, which costs less than numpy's first calls on such small arrays)
    w0, W1, W2 = poly
    if [np.shape(a) for a in poly] != [(3,), (3, 3), (3, 3, 3)]:
        raise InvalidTypeError(f"parity_symmetries: poly must be (w0, W1, W2) of shapes (3,), (3, 3), (3, 3, 3), got shapes "
                               f"{', '.join(str(np.shape(a)) for a in poly)}")
    values = [*np.ravel(w0).tolist(), *np.ravel(W1).tolist(), *model.noise.covariance.ravel().tolist(), *np.ravel(W2).tolist()]
    broken = 0  # bit a: a coefficient of sign product -1 under the rotation about e_a does not vanish
    for v, mask in zip(values, _BROKEN_ROTATIONS):
        if v != 0:
            broken |= mask
    return tuple(not broken >> a & 1 for a in range(3))  # type: ignore[return-value]


#: spectral content of ω above its declared degree (relative) that counts as aliasing
ALIASING_TOL = 1e-12
#: monomial coefficients of ω below this times max |ω| are the round-off of its fit, set to zero (:meth:`FokkerPlanckOperator._general_drift_matrix`)
FIT_ROUNDOFF = 1e-13
#: entries of the general drift matrix below this times its largest are round-off, dropped (64 ulps: sums of up to
#: 35 products of a fit; 1e-15 kept couplings of 8e-15 that an ulp in the fitting grid creates or removes)
GENERAL_PRUNE = 64 * 2.0**-52


#: a rotation symmetry whose forbidden couplings in a fitted drift matrix are all below this times its largest
#: entry is taken as a symmetry of the model (the fit's round-off is ~1e-14); those couplings are set to zero
SYMMETRY_TOL = 1e-10
#: the k-fold rotations about e₃ tried (0: every angle); k = 2 is the π-rotation of :func:`parity_labels`
_E3_FOLDS = (0, 2, 3, 4, 6)


def _forbidden_couplings(rows: np.ndarray, cols: np.ndarray, basis: SphereBasis, width: int):
    """For each rotation symmetry tried, the entries (rows, cols) of a real operator whose orders |Δm| ≤
    ``width`` that the symmetry forbids: the π-rotations about e₁, e₂ (the parities of :func:`parity_labels`)
    and the k-fold rotations about e₃ (:data:`_E3_FOLDS`).  A k-fold rotation multiplies the complex
    Y_l^{±m} by e^{±2πim/k}, so it couples the real orders m, m' only through a complex Δm = m' ∓ m ≡ 0
    mod k with |Δm| ≤ width."""
    l, m, part = basis.l, basis.m, basis.part
    for label in parity_labels(l, m, part)[:2]:
        yield label[rows] != label[cols]
    mr, mc = m[rows], m[cols]
    d, s = np.abs(mr - mc), mr + mc
    for k in _E3_FOLDS:
        ok_d = (d == 0) if k == 0 else (d % k == 0) & (d <= width)
        ok_s = (s == 0) if k == 0 else (s % k == 0) & (s <= width)
        yield ~(ok_d | ok_s)


def _symmetric_part(M: sp.csr_matrix, basis: SphereBasis, width: int) -> sp.csr_matrix:
    """M without the couplings that break a rotation symmetry M has to :data:`SYMMETRY_TOL`, in place.

    The drift of a fitted ω (a non-quadratic h) carries the fit's round-off in every entry, including
    those that a symmetry of h makes exactly zero; kept, they would make the sparsity pattern, and the
    symmetry sectors read off it, depend on an ulp of the fitting grid.  A symmetry is taken as
    respected when every coupling it forbids (:func:`_forbidden_couplings`) is below SYMMETRY_TOL of the
    largest entry: far above the fit's round-off, far below any physical term (docs/maths.md §4).
    """
    rows = np.repeat(np.arange(M.shape[0]), np.diff(M.indptr))
    scale = SYMMETRY_TOL * float(np.abs(M.data).max(initial=0.0))
    drop = np.zeros(M.data.size, dtype=bool)
    for forbidden in _forbidden_couplings(rows, M.indices, basis, width):
        if not np.any(np.abs(M.data[forbidden]) > scale):
            drop |= forbidden
    M.data[drop] = 0.0
    M.eliminate_zeros()
    return M


def check_omega_degree(model: Model) -> None:
    """Refuse a Hamiltonian whose ``degree`` understates the degree of ω(Π) (the grid would alias).

    ω is analysed on a grid six degrees finer than its declared degree d; a relative share
    above :data:`ALIASING_TOL` of its coefficients beyond degree d is an InvalidParameterError.
    """
    d = max(model.omega_degree, 0)
    probe = SphereBasis(lmax=d + 6, radius=model.radius, extra_degree=0)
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


#: an operator estimated below this many bytes is built without asking the system for its free memory
#: (what any machine that runs the interpreter has; reading it costs more than assembling such an operator)
MEMORY_CHECK_FLOOR = 64 * 2**20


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
        poly = model.omega_polynomial()
        self._setup(model, lmax, poly)
        if poly is None:
            check_omega_degree(model)

    def _setup(self, model: Model, lmax: int, poly) -> None:
        """The memory check and the attributes, for a model and degree already validated."""
        need = operator_memory_bytes(lmax)
        if need > MEMORY_CHECK_FLOOR and need > available_memory_bytes():  # (the hint searches the largest lmax that fits: only on refusal)
            require_memory(f"lmax = {lmax} ({(lmax + 1) ** 2} unknowns)", need,
                           hint=f"expected an lmax whose operator fits, e.g. lmax <= {max_lmax_for_memory()}")
        self.model = model
        self.basis = SphereBasis(lmax=lmax, radius=model.radius, extra_degree=max(model.omega_degree, 1))
        self.lmax = self.basis.lmax
        self.size = self.basis.size
        #: ω's polynomial coefficients (:meth:`Model.omega_polynomial`), None for a non-quadratic h
        self.omega_poly = poly

    def extended(self, extra: int) -> "FokkerPlanckOperator":
        """The same generator at degree lmax + ``extra`` (cached).  Galerkin matrices are nested:
        its matrix restricted to the degrees ≤ lmax is this operator's :attr:`matrix`, so it serves
        both the solve and the estimate of the truncation error (:mod:`fokker_planck.spectral.sphere.steady`).
        The model's checks are this operator's (not repeated)."""
        cache = self.__dict__.setdefault("_extended", {})
        if extra not in cache:
            op = FokkerPlanckOperator.__new__(FokkerPlanckOperator)
            op._setup(self.model, self.lmax + int(extra), self.omega_poly)
            cache[extra] = op
        return cache[extra]

    @cached_property
    def parity_respected(self) -> tuple[bool, bool, bool]:
        """Whether 𝓛 commutes with the π-rotation about e₁, e₂, e₃ (:func:`parity_symmetries`)."""
        return parity_symmetries(self.model, self.omega_poly)

    @cached_property
    def parity_block(self) -> np.ndarray | None:
        """Indices (increasing) of the basis functions with the signs of B₀ (all +1) under each
        π-rotation about a coordinate axis that commutes with 𝓛 (:func:`parity_symmetries`), or None
        when none does.  The Galerkin matrix maps this span into itself and its complement into the
        complement (read-only)."""
        respected = self.parity_respected
        if not any(respected):
            return None
        keep = np.ones(self.size, dtype=bool)
        for ok, label in zip(respected, parity_labels(self.basis.l, self.basis.m, self.basis.part)):
            if ok:
                keep &= label == 0
        block = np.flatnonzero(keep)
        block.flags.writeable = False
        return block

    def block_entries(self, order: np.ndarray, *, dtype=float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The entries of :attr:`matrix` between the basis functions ``order`` (distinct indices),
        as (rows, cols, vals) at their positions in ``order``, duplicates not summed, without
        assembling the rest.

        For a quadratic h the bands are converted for the columns of ``order`` only, over the even
        orders alone when every m in ``order`` is even (:func:`_bands_to_entries`); the values are
        those of :attr:`matrix` to round-off (sums in another order, no pruning).  ``dtype``: the real
        type of the values, np.longdouble for the extended-precision residuals of
        :mod:`fokker_planck.spectral.sphere.steady` (the same formulas in that precision; a general h gives the
        assembled matrix's values, float, whatever is asked: :attr:`extended_precision_entries`).
        """
        order = np.asarray(order, dtype=np.int64)
        position = np.full(self.size, -1, dtype=np.int64)
        position[order] = np.arange(order.size)
        poly = self.omega_poly
        if poly is None:  # a general h: read the assembled matrix
            G = self.matrix
            parts = [(np.repeat(np.arange(self.size), np.diff(G.indptr)), G.indices, G.data)]
        else:
            step = 2 if not np.any(self.basis.m[order] % 2) else 1
            L = self.lmax
            drift = _quadratic_drift_bands(L, self.model.radius, *poly, step=step, dtype=dtype)
            parts = [_bands_to_entries(drift, L + 1, L, step)]
            sigma = self.model.noise.isotropic_sigma
            if sigma is None:
                diffusion = _diffusion_bands(L, self.model.noise.covariance, step=step, dtype=dtype)
                parts.append(_bands_to_entries(diffusion, L + 1, L, step))
            else:
                l = self.basis.l[order].astype(dtype)
                k = np.flatnonzero(l)
                parts.append((order[k], order[k], -0.5 * sigma**2 * l[k] * (l[k] + 1)))
        rows, cols, vals = (np.concatenate(a) for a in zip(*parts))
        r, c = position[rows], position[cols]
        ok = (r >= 0) & (c >= 0)
        return r[ok], c[ok], vals[ok]

    @property
    def extended_precision_entries(self) -> bool:
        """Whether :meth:`block_entries` computes its values in the dtype asked for (a quadratic h:
        closed-form bands), rather than reading the double-precision :attr:`matrix`."""
        return self.omega_poly is not None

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
            d = -0.5 * sigma**2 * l * (l + 1)
            k = np.flatnonzero(d)  # (the l = 0 entry is not stored)
            return sp.csr_matrix((d[k], (k, k)), shape=(self.size, self.size))
        return _diffusion_bands_matrix(self.lmax, S)

    @cached_property
    def drift_matrix(self) -> sp.csr_matrix:
        """-Σ_j L_j M_{ω_j}, the transport and dissipative drift."""
        poly = self.omega_poly
        A = self._general_drift_matrix() if poly is None else _quadratic_drift_matrix(self.lmax, self.model.radius, *poly)
        if not np.isfinite(A.data).all():
            raise SolverError("the drift of the generator is not finite: the rotation rate omega(Pi) (grad h, with "
                              "the dissipation) is NaN or overflows on the sphere; check the Hamiltonian and the "
                              "size of the rates")
        return A

    def _general_drift_matrix(self) -> sp.csr_matrix:
        """-Σ_j L_j M_{ω_j} for a polynomial ω of any degree d (a non-quadratic h), assembled exactly.

        ω_j(Π) restricted to the orbit is fitted, to round-off, by the monomials n^α, |α| ≤ d,
        of the unit vector n = Π/c (least squares on a grid that resolves degree d); then
        M_{ω_j} = Σ_α c_jα M₁^α₁ M₂^α₂ M₃^α₃ with the coordinate multipliers of degree lmax + d,
        truncated once, as for the quadratic case.
        """
        d = max(self.model.omega_degree, 0)
        alphas = [(a, b, k - a - b) for k in range(d + 1) for a in range(k + 1) for b in range(k - a + 1)]
        probe = SphereBasis(lmax=d + 2, radius=self.model.radius, extra_degree=0)
        n = probe.unit_points.reshape(-1, 3)
        V = np.stack([n[:, 0] ** a * n[:, 1] ** b * n[:, 2] ** c for a, b, c in alphas], axis=1)
        W = self.model.omega(probe.points).reshape(-1, 3)
        C, *_ = np.linalg.lstsq(V, W, rcond=None)
        scale = max(float(np.max(np.abs(W))), 1e-300)
        # coefficients at the fit's round-off are noise (the monomials are dependent on the sphere, n·n = 1, and an ulp
        # in the grid moves them): kept, they couple basis functions that a symmetry of h keeps apart, by ~1e-14
        C[np.abs(C) <= FIT_ROUNDOFF * scale] = 0.0
        misfit = float(np.max(np.abs(V @ C - W))) / scale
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
        out = _symmetric_part(out.tocsr(), self.basis, d + 1)  # (L_j M_ω: |Δm| ≤ d + 1)
        # the round-off of the fit and of the sums over monomials (each entry sums ~(d+1)(d+2)(d+3)/6 products) is dropped
        out.data[np.abs(out.data) < GENERAL_PRUNE * max(1.0, np.abs(out.data).max(initial=0.0))] = 0.0
        out.eliminate_zeros()
        return out

    def numerical_degeneracy(self) -> str | None:
        """Why the generator can be singular in double precision although its noise spans (a cause
        for the message of a singular solve; None when there is none of these): diffusion that
        underflows to zero, or drift rates beyond 1/(64ε) times the diffusion's, which the diffusion
        then no longer moves.  (A drift that is not finite is refused by :attr:`drift_matrix`.)"""
        drift, diffusion = self.drift_matrix, self.diffusion_matrix
        a = float(np.max(np.abs(drift.data), initial=0.0))
        d = float(np.max(np.abs(diffusion.data), initial=0.0))
        if d == 0.0:
            s = float(np.max(np.abs(self.model.noise.covariance)))
            return (f"the diffusion underflows to 0 in double precision (noise covariance up to {s:.3g}): noise "
                    "this weak is no noise to the solver")
        bound = 1 / (64 * np.finfo(float).eps)
        if a > d * bound:
            return (f"the drift rates (up to {a:.3g} in the generator) exceed the diffusion ({d:.3g}) by more "
                    f"than 1/(64 eps) = {bound:.3g}: in double precision the noise is lost against them; "
                    "rescale the model")
        return None

    @cached_property
    def matrix(self) -> sp.csr_matrix:
        """The assembled generator, sparse (size, size); row 0 (mass) is identically zero."""
        parts = [self.drift_matrix, self.diffusion_matrix]
        rows = np.concatenate([np.repeat(np.arange(self.size), np.diff(P.indptr)) for P in parts])
        G = sp.csr_matrix((np.concatenate([P.data for P in parts]), (rows, np.concatenate([P.indices for P in parts]))),
                          shape=(self.size, self.size))  # one sum per common entry, as the sparse addition
        G.eliminate_zeros()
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
