"""The band assembly of the exact Galerkin matrices (issue 13): closed-form matrix elements,
composed by index arithmetic, one real-basis conversion and one sparse construction.

Oracles: the complex-basis construction by scipy products that it replaces (kept here, with
n₁ = [n₃, L₂] and n₂ = [L₁, n₃] as commutators), and the sum of products of the real rotation
generators for the anisotropic diffusion.  The commutators lose about ε·l relative to the
largest element (entries of size l cancel to size 1), hence tolerances of 8ε(lmax + 2).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import fokker_planck as fp
from fokker_planck.spectral.sphere import operator as operators
from fokker_planck.spectral.sphere.operator import _band_tables, _band_view, _bands_to_real, _to_real, rotation_generators

EPS = np.finfo(float).eps


def _former_complex_generators(lmax: int) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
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


def _former_complex_drift(lmax: int, c: float, w0: np.ndarray, W1: np.ndarray, W2: np.ndarray) -> sp.csr_matrix:
    """-Σ_j L_j P M_{ω_j} P for ω_j = w0_j + c W1_ja n_a + c² W2_jab n_a n_b (P: degree ≤ lmax), exact.

    Built in the complex basis of degree ≤ lmax + 1 (:func:`_complex_generators`), where the
    truncated products P n_a n_b P = P n_a P' n_b P are exact (n_b raises the degree by one),
    with n₁ = [n₃, L₂] and n₂ = [L₁, n₃]; ω for all j is one sparse matrix of the stacked
    blocks, and -Σ_j L_j (…) one more product; then the real basis (:func:`_to_real`).
    """
    L = int(lmax)
    n = (L + 1) ** 2
    K = L + 1
    Lx, Ly, Lz, Mz = _former_complex_generators(K)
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


def _models():
    A = np.array([[1.0, 0.3, -0.2], [0.3, -1.0, 0.2], [-0.2, 0.2, 0.5]])
    quad = fp.QuadraticHamiltonian(matrix=A, field=[0.1, 0.4, -0.3])
    aniso = fp.Noise(vectors=[[0.8, 0.0, 0.0], [0.0, 0.3, 0.2], [0.1, 0.1, 0.6]])
    two = fp.Noise(vectors=[[0.8, 0.0, 0.1], [0.0, 0.5, 0.0]])
    magnet = fp.QuadraticHamiltonian(matrix=np.diag([0.0, 0.0, -3.0]), field=[0.0, 0.0, 0.5])
    return {
        "paper": fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(0.5)),
        "field anisotropic casimir c=1.5": fp.Model(hamiltonian=quad, noise=aniso, dissipation=fp.Dissipation(0.3), radius=1.5),
        "field two-vector noise-matched c=0.8": fp.Model(hamiltonian=quad, noise=two, dissipation=fp.Dissipation(0.7, "noise-matched"), radius=0.8),
        "field anisotropic noise-matched": fp.Model(hamiltonian=quad, noise=aniso, dissipation=fp.Dissipation(0.4, "noise-matched")),
        "rigid body without dissipation": fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=two),
        "magnet": fp.Model(hamiltonian=magnet, noise=fp.Noise.isotropic(1.0), dissipation=fp.Dissipation(1.0)),
    }


MODELS = _models()


def _same_pattern(a, b, tol: float = 0.0) -> bool:
    """The same stored entries, except ones of size ≤ tol (round-off of a cancellation, kept by one side)."""
    only = abs((a != 0).astype(int) - (b != 0).astype(int))
    return abs(abs(a - b).multiply(only)).max() <= tol


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("lmax", [2, 3, 7, 16, 40])
def test_band_drift_equals_former_complex_construction(name, lmax):
    model = MODELS[name]
    new = fp.FokkerPlanckOperator(model, lmax=lmax).drift_matrix
    old = _former_complex_drift(lmax, model.radius, *model.omega_polynomial())
    tol = 8 * EPS * (lmax + 2) * abs(old).max()
    assert abs(new - old).max() <= tol
    # the same stored entries (the symmetry blocks of the steady state read the pattern), but for
    # round-off of a cancellation that one side keeps above the threshold of 1e-15 of the largest
    assert _same_pattern(new, old, tol)


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("lmax", [2, 9, 40])
def test_band_diffusion_equals_products_of_generators(name, lmax):
    S = MODELS[name].noise.covariance
    g = rotation_generators(lmax)
    old = sum((0.5 * S[j, k]) * (g[j] @ g[k]) for j in range(3) for k in range(3) if S[j, k] != 0).tocsr()
    old.eliminate_zeros()
    new = operators._diffusion_bands_matrix(lmax, S)
    tol = 8 * EPS * abs(old).max()
    assert abs(new - old).max() <= tol
    assert _same_pattern(new, old, tol)


def _complex_matrix(bands, L, K):
    """The complex matrix (index l² + l + m, degree ≤ L) of bands over the grid of _band_view, rows m' ≥ 0 only."""
    rows, cols, vals = [], [], []
    for (dl, dm), c in bands.items():
        l, j = np.nonzero(c)
        m = j - operators._PAD
        lt, mt = l + dl, m + dm
        ok = (lt <= L) & (lt >= 0) & (mt >= 0) & (mt <= lt)
        rows.append(lt[ok] ** 2 + lt[ok] + mt[ok]), cols.append(l[ok] ** 2 + l[ok] + m[ok]), vals.append(c[l[ok], j[ok]])
    n = (L + 1) ** 2
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))


@pytest.mark.parametrize("L", [2, 11, 30])
def test_closed_form_multipliers_equal_the_commutators(L):
    """ν± = n₁ ± i n₂ and ν₃ from their closed forms equal [n₃, L₂] ± i[L₁, n₃] and cos ϑ (rows m' ≥ 0)."""
    K = L + 1
    nu, jp, jm, mm, one = _band_tables(K)
    Lx, Ly, Lz, Mz = _former_complex_generators(K)
    Mx, My = Mz @ Ly - Ly @ Mz, Lx @ Mz - Mz @ Lx
    n = (L + 1) ** 2
    ms = np.arange(n) - np.repeat(np.arange(L + 1), 2 * np.arange(L + 1) + 1) ** 2 - np.repeat(np.arange(L + 1), 2 * np.arange(L + 1) + 1)
    rows = sp.diags((ms >= 0).astype(float))  # the rows the real basis reads
    for p, ref in enumerate((Mx + 1j * My, Mx - 1j * My, Mz)):
        got = _complex_matrix({key: _band_view(t, L) for key, t in nu[p].items()}, L, K)
        want = rows @ ref[:n, :n]
        assert abs(got - want).max() <= 4 * EPS * (L + 2)
    for tab, ref in ((jp, (Ly - 1j * Lx)), (jm, -(Ly + 1j * Lx))):  # J₊ = L₂ - iL₁, J₋ = -(L₂ + iL₁)
        got = _complex_matrix({(0, 1 if tab is jp else -1): _band_view(tab, L)}, L, K)
        assert abs(got - rows @ ref[:n, :n]).max() <= 4 * EPS * (L + 2)


def test_real_conversion_equals_the_sparse_maps(rng):
    """_bands_to_real of random bands equals Re(F K E) of their complex matrix K (:func:`_to_real`)."""
    L = 7
    K = L + 1
    l = np.arange(L + 1)[:, None]
    m = np.arange(-operators._PAD, K + 1)[None, :]
    bands = {}
    for dl in range(-2, 3):
        for dm in range(-3, 4):
            ok = (np.abs(m) <= l) & (np.abs(m + dm) <= l + dl)  # valid source and target
            bands[dl, dm] = np.where(ok, rng.standard_normal(ok.shape) + 1j * rng.standard_normal(ok.shape), 0.0)
    got = _bands_to_real(bands, K, L)
    want = _to_real(_complex_matrix(bands, L, K), L)
    assert abs(got - want).max() <= 8 * EPS * abs(want).max()
    assert _same_pattern(got, want)


def test_assembly_makes_a_bounded_number_of_sparse_matrices(monkeypatch):
    """Issue 13: the exact Galerkin matrix of a quadratic h is one real conversion and one sparse
    construction, not ~70 scipy products (60 µs of overhead each): count the compressed matrices."""
    from scipy.sparse import _compressed

    model = MODELS["field anisotropic casimir c=1.5"]
    op = fp.FokkerPlanckOperator(model, lmax=24)
    count = {"n": 0}
    init = _compressed._cs_matrix.__init__

    def counting(self, *args, **kwargs):
        count["n"] += 1
        init(self, *args, **kwargs)

    monkeypatch.setattr(_compressed._cs_matrix, "__init__", counting)
    op.matrix
    assert count["n"] <= 8, f"{count['n']} sparse matrices built for one assembly"
