"""The fresh-process shortcuts of issue 13 (H13b) decide exactly as what they replace.

* ``Noise.rank`` without an SVD (vectors along coordinate axes: exactly orthogonal columns, the
  singular values are the column norms) gives ``np.linalg.matrix_rank`` with the same threshold,
  also next to the threshold and at extreme scales; other noise still takes the SVD;
* ``Noise.isotropic_sigma`` and the symmetry test of :class:`QuadraticHamiltonian` decide as
  ``np.allclose`` with rtol = 0, on both sides of their tolerances;
* the rounding-sensitivity signs (:func:`fokker_planck.spectral.sphere.steady.random_signs`) are fixed, ±1,
  balanced and uncorrelated between draws and neighbours (CLT bounds), and the sensitivity of a
  well-conditioned solve stays a few units of round-off, of the size the PCG64 signs gave;
* ``QuadraticHamiltonian.value`` equals ½Π·AΠ + b·Π.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import fokker_planck as fp
from fokker_planck.errors import InvalidParameterError
from fokker_planck.spectral.sphere.steady import random_signs


def _svd_rank(v: np.ndarray) -> int:
    v = np.asarray(v, dtype=float)
    return int(np.linalg.matrix_rank(v, tol=1e-12 * np.abs(v).max()))


AXIS_ALIGNED = [
    np.eye(3),
    0.5 * np.eye(3),
    np.diag([1.0, 1e-11, 1e-13]),  # one singular value above 1e-12, one below
    np.diag([1.0, 2e-12, 0.5e-12]),  # next to the threshold, both sides
    [[1.0, 0, 0], [2.0, 0, 0]],  # two vectors on one axis: rank 1, column norm √5
    [[1.0, 0, 0], [0, -3.0, 0], [0, 0, 0], [0, 0, 7e-13]],  # negative entries, a zero row, a tiny one
    [[0, 0, 1.0]],
    1e-140 * np.diag([1.0, 3.0, 1e-13]),  # tiny scale, the smallest noise a model takes
    1e140 * np.diag([1.0, 3.0, 1e-13]),  # huge scale, the largest
]


@pytest.mark.parametrize("scale", [1e-200, 1e200])
def test_noise_whose_covariance_leaves_the_floats_is_refused(scale):
    # σ² = 1e±400 would underflow to 0 or overflow: the covariance, the rank and every rate built on it
    with pytest.raises(fp.InvalidParameterError, match=r"noise sigma = .* is outside \[1e-150, 1e\+150\]"):
        fp.Noise(vectors=scale * np.diag([1.0, 3.0, 1e-13]))


@pytest.mark.parametrize("vectors", AXIS_ALIGNED)
def test_rank_of_axis_aligned_noise_is_the_svd_rank(vectors):
    n = fp.Noise(vectors=vectors)
    assert n.rank == _svd_rank(vectors)


def test_rank_counts_the_threshold_as_the_svd_does():
    # exactly at 1e-12 of the largest entry: not counted (matrix_rank counts S > tol)
    assert fp.Noise(vectors=np.diag([1.0, 1.0, 1e-12])).rank == 2
    assert fp.Noise(vectors=np.diag([1.0, 1.0, 1.0000001e-12])).rank == 3


@pytest.mark.parametrize("vectors", [
    [[1.0, 1.0, 0], [0, 1.0, 1.0]],  # rank 2, not axis aligned
    [[1.0, 1.0, 1.0]],
    [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0 + 1e-9]],  # nearly parallel: rank 2 by the SVD
    [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0]],  # parallel: rank 1
])
def test_rank_of_general_noise_is_the_svd_rank(vectors):
    assert fp.Noise(vectors=vectors).rank == _svd_rank(vectors)


@pytest.mark.parametrize("rel", [0.0, 0.5e-13, 0.99e-13, 1.01e-13, 2e-13, 1e-6])
@pytest.mark.parametrize("where", ["diagonal", "offdiagonal"])
def test_isotropic_sigma_decides_as_allclose(rel, where):
    s = 0.7
    v = s * np.eye(3)
    if where == "diagonal":
        v[2, 2] = math.sqrt(s * s * (1.0 + 3.0 * rel))  # S₂₂ - tr S/3 = 2 s² rel (about)
    else:
        v[0, 1] = math.sqrt(rel) * s  # S₁₁ and S₀₁ move by O(s² rel), O(s² √rel)
    n = fp.Noise(vectors=v)
    S = n.covariance
    s2 = np.trace(S) / 3.0
    expect = np.allclose(S, s2 * np.eye(3), rtol=0, atol=1e-13 * max(s2, 1e-300))
    assert (n.isotropic_sigma is not None) == expect
    if expect:
        assert n.isotropic_sigma == math.sqrt(s2)


@pytest.mark.parametrize("vectors", AXIS_ALIGNED + [[[0, 0.3, 0], [0.7, 0, 0]], [[1.0, 1.0, 0], [0, 1.0, 1.0]]])
def test_covariance_is_the_matrix_product(vectors):
    v = np.asarray(vectors, dtype=float)
    with np.errstate(over="ignore"):  # (1e200: both overflow to inf alike)
        assert np.array_equal(fp.Noise(vectors=v).covariance, v.T @ v)


def test_covariance_is_read_only_and_cached():
    n = fp.Noise(vectors=[[1.0, 2.0, 0.0], [0.0, 1.0, 3.0]])
    assert n.covariance is n.covariance
    assert not n.covariance.flags.writeable
    assert np.array_equal(n.covariance, n.vectors.T @ n.vectors)


@pytest.mark.parametrize("skew", [0.0, 0.4e-14, 0.99e-14, 1.01e-14, 1e-13])
@pytest.mark.parametrize("scale", [1e-3, 1.0, 1e5])
def test_symmetry_check_decides_as_allclose(skew, scale):
    A = scale * np.array([[1.0, 0.2, 0.0], [0.2, 0.5, 0.1], [0.0, 0.1, 0.3]])
    A[0, 1] += skew * max(1.0, scale)
    expect = np.allclose(A, A.T, rtol=0, atol=1e-14 * max(1.0, np.abs(A).max()))
    if expect:
        h = fp.QuadraticHamiltonian(matrix=A)
        assert np.array_equal(h.matrix, 0.5 * (A + A.T))
    else:
        with pytest.raises(InvalidParameterError, match="symmetric"):
            fp.QuadraticHamiltonian(matrix=A)


def test_degree_of_quadratic_hamiltonians():
    assert fp.QuadraticHamiltonian(matrix=np.diag([0.0, 0.0, 1.0])).degree == 2
    assert fp.QuadraticHamiltonian(matrix=np.zeros((3, 3)), field=[0.0, 0.0, -0.0]).degree == 0
    assert fp.QuadraticHamiltonian(matrix=np.zeros((3, 3)), field=[0.0, 1e-300, 0.0]).degree == 1


@pytest.mark.parametrize("matrix", [[[0, 1e-15, 0], [-1e-15, 0, 0], [0, 0, 0]], [[0, 5e-324, 0], [0, 0, 0], [0, 0, 0]]])
def test_degree_is_read_from_the_stored_symmetric_matrix(matrix):
    """A skew part within the symmetry tolerance, or a subnormal that halves to zero, leaves A = 0 stored: h is
    linear (or constant), as the stored matrix says, not quadratic (an outside review found degree 2 here)."""
    h = fp.QuadraticHamiltonian(matrix=matrix, field=[0.0, 0.0, 1.0])
    assert not h.matrix.any() and h.degree == 1
    assert fp.QuadraticHamiltonian(matrix=matrix).degree == 0


def test_quadratic_value(rng):
    A = np.array([[1.0, 0.2, 0.0], [0.2, 0.5, 0.1], [0.0, 0.1, 0.3]])
    b = np.array([0.3, -0.2, 0.1])
    h = fp.QuadraticHamiltonian(matrix=A, field=b)
    P = rng.standard_normal((4, 5, 3))
    direct = np.array([[0.5 * p @ A @ p + b @ p for p in row] for row in P])
    assert np.max(np.abs(h.value(P) - direct)) <= 8 * np.finfo(float).eps * np.max(np.abs(direct))
    assert h.value(P[0, 0]).shape == ()


def _splitmix_signs(n: int, draws: int) -> np.ndarray:
    """SplitMix64's finaliser of the Weyl sequence, counter draw·n + i + 1, bit 63 -> sign, in Python integers."""
    M = 2**64 - 1
    out = np.empty((n, draws))
    for d in range(draws):
        for i in range(n):
            z = ((d * n + i + 1) * 0x9E3779B97F4A7C15) & M
            z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & M
            z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & M
            z ^= z >> 31
            out[i, d] = -1.0 if z >> 63 else 1.0
    return out


def test_random_signs_are_fixed_balanced_and_uncorrelated():
    s = random_signs(200_000, 2)
    assert s.shape == (200_000, 2) and s.dtype == float
    assert set(np.unique(s)) == {-1.0, 1.0}
    assert np.array_equal(s, random_signs(200_000, 2))  # fixed: the same in every call and process
    assert np.array_equal(random_signs(7, 3), _splitmix_signs(7, 3))  # the documented generator, in exact integers
    # independent fair signs: mean, lag-1 and cross-draw correlations are N(0, 1/n); 5 sigma each
    bound = 5.0 / math.sqrt(s.shape[0])
    assert np.all(np.abs(s.mean(axis=0)) < bound)
    assert np.all(np.abs(np.mean(s[1:] * s[:-1], axis=0)) < bound)
    assert abs(np.mean(s[:, 0] * s[:, 1])) < bound
    # no alignment with the layout's parities: the mean over even and odd indices is also fair
    assert np.all(np.abs(s[::2].mean(axis=0)) < bound * math.sqrt(2)) and np.all(np.abs(s[1::2].mean(axis=0)) < bound * math.sqrt(2))


def test_sensitivity_of_a_well_conditioned_solve_is_round_off():
    m = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(0.5))
    r = fp.FokkerPlanckProblem(m, lmax=24).steady_state()
    s = r.counters["rounding_sensitivity"]
    # δ = 16 ε |A||x| moves x by about 16 ε κ-ish: the PCG64 signs gave 4.4e-15 here
    assert 16 * np.finfo(float).eps <= s <= 1e-13
    assert r.converged
