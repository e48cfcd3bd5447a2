"""The spectrum certifies its selection (no omitted eigenvalue is slower than the k-th returned) and its
errors include the truncation in lmax (docs/maths.md §9.4, §9.5)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

import fokker_planck as fp
from fokker_planck import magnets as M
from fokker_planck.spectral.sphere.spectrum import commutes_with_rotations_about_e3
from tests.conftest import mc_seed


def zeeman_model(b: float, sigma: float, *, tilt: float = 0.0) -> fp.Model:
    """h = b Π₃ (tilted by ``tilt`` towards e₂), θ = 0, noise σe₁, σe₂."""
    return fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=np.zeros((3, 3)), field=(0.0, tilt, b)),
                    noise=fp.Noise(vectors=[[sigma, 0, 0], [0, sigma, 0]]), dissipation=fp.Dissipation(0.0))


def closed_form(b: float, sigma: float, lmax: int) -> np.ndarray:
    """λ = -½σ²(l(l+1) - m²) ± i b m, 1 ≤ l ≤ lmax, |m| ≤ l (the Galerkin matrix is exact here)."""
    return np.array([complex(-0.5 * sigma**2 * (l * (l + 1) - m * m), b * m) for l in range(1, lmax + 1) for m in range(-l, l + 1)])


def as_set(z: np.ndarray) -> np.ndarray:
    z = np.round(np.asarray(z), 9)
    return z[np.lexsort((z.imag, z.real))]


@pytest.mark.parametrize("b, sigma, lmax, k", [(10.0, 0.5, 16, 24), (100.0, 0.5, 16, 24), (1000.0, 0.5, 24, 24),
                                               (10.0, 1.0, 12, 9), (37.0, 0.3, 20, 40)])
def test_spectrum_of_a_precessing_field_is_the_closed_form(b, sigma, lmax, k):
    """Modes of high degree and large |Im λ| (Y₉,±₉ at -1.125 ± 90i) are not missed."""
    exact = closed_form(b, sigma, lmax)
    order = np.argsort(-exact.real, kind="stable")
    edge, next_ = exact.real[order[k - 1]], exact.real[order[k]]
    if np.isclose(edge, next_):  # a tie across the k-th: the set is ambiguous; take the whole tie
        k = int(np.sum(exact.real >= edge - 1e-12))
    s = fp.FokkerPlanckProblem(zeeman_model(b, sigma), lmax=lmax, tol=1e-10).spectrum(k=k)
    assert s.converged, s.message
    np.testing.assert_allclose(as_set(s.eigenvalues), as_set(exact[order[:k]]), rtol=0, atol=1e-8 * b)


def test_rotation_symmetry_about_e3_is_read_off_the_model_exactly():
    assert commutes_with_rotations_about_e3(zeeman_model(10.0, 0.5))
    assert not commutes_with_rotations_about_e3(zeeman_model(10.0, 0.5, tilt=1e-300))
    axial = fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=np.diag([0.1, 0.1, 0.7]), field=(0, 0, 3.0)),
                     noise=fp.Noise(vectors=np.diag([0.3, 0.3, 0.9])), dissipation=fp.Dissipation(0.4))
    assert commutes_with_rotations_about_e3(axial)
    skewed = fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=np.diag([0.1, 0.1 + 2**-40, 0.7]), field=(0, 0, 3.0)),
                      noise=fp.Noise(vectors=np.diag([0.3, 0.3, 0.9])), dissipation=fp.Dissipation(0.4))
    assert not commutes_with_rotations_about_e3(skewed)


def random_model(rng: np.random.Generator, *, axial: bool) -> fp.Model:
    """A random quadratic model with strong precession (|b| ~ 20-60), with or without the axial symmetry."""
    if axial:
        a, c = rng.normal(size=2)
        A, b = np.diag([a, a, c]), np.array([0.0, 0.0, rng.uniform(20, 60)])
        s, t = rng.uniform(0.3, 1.0, size=2)
        vectors = np.diag([s, s, t])
    else:
        A = rng.normal(size=(3, 3))
        A = A + A.T
        b = rng.normal(size=3) * 20
        vectors = rng.normal(size=(2, 3))
    return fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=A, field=b), noise=fp.Noise(vectors=vectors),
                    dissipation=fp.Dissipation(float(rng.uniform(0, 0.5))))


@pytest.mark.parametrize("axial", [True, False])
def test_slowest_modes_of_random_precessing_models_match_a_dense_eigensolve(axial):
    rng = np.random.default_rng(mc_seed(2025))
    lmax, k = 10, 8
    for _ in range(3):
        model = random_model(rng, axial=axial)
        op = fp.FokkerPlanckOperator(model, lmax=lmax)
        dense = sla.eigvals(op.matrix[1:, 1:].toarray())
        dense = dense[np.argsort(-dense.real, kind="stable")]
        s = fp.relaxation_spectrum(op, k=k, tol=1e-8)
        if not s.converged:  # an honest refusal is allowed (truncation at this small degree); a wrong selection is not
            continue
        # every returned eigenvalue is one of the matrix's, and none omitted is slower than the k-th returned
        assert np.min(np.abs(dense[:, None] - s.eigenvalues[None, :]), axis=0).max() <= 1e-7 * np.abs(dense).max()
        assert s.eigenvalues.real.min() >= dense.real[k - 1] - 1e-7 * abs(dense.real[k - 1])


def cubic_magnet() -> M.Magnet:
    return M.Magnet(anisotropy=M.CubicAnisotropy(k1=39552.68), volume=4.18879e-24, saturation_magnetisation=4.8e5,
                    temperature=300.0, damping=0.1)


@pytest.mark.slow
def test_truncated_relaxation_time_is_not_called_converged():
    """lmax 64 at tol 1e-6: 1/|Re λ₁| is off by 1.8e-5 (against lmax 90); the reported error covers it."""
    low = M.MagnetProblem(cubic_magnet(), lmax=64, tol=1e-6).relaxation(k=1)
    high = M.MagnetProblem(cubic_magnet(), lmax=90, tol=1e-6).relaxation(k=1)
    true = abs(low.relaxation_time / high.relaxation_time - 1)
    assert true > 1e-6
    assert not low.converged
    assert true <= low.errors["spectrum"] <= 10 * true
    true_int = abs(low.integral_time / high.integral_time - 1)
    assert true_int <= low.errors["integral_time"] <= 10 * true_int


@pytest.mark.slow
def test_auto_raises_the_degree_until_the_relaxation_times_converge():
    r = M.MagnetProblem(cubic_magnet(), lmax="auto", tol=1e-6).relaxation(k=1)
    ref = M.MagnetProblem(cubic_magnet(), lmax=120, tol=1e-8).relaxation(k=1)
    assert r.converged, r.message
    assert abs(r.relaxation_time / ref.relaxation_time - 1) <= 1e-6
    assert abs(r.integral_time / ref.integral_time - 1) <= 1e-6


@pytest.mark.slow
def test_cubic_magnet_relaxation_converges_at_the_default_tol():
    """Issue: lmax auto picked 83 and ended NOT CONVERGED on the slow block's consistency check (3.6e-5, a check
    limited by the matrix's rounding) although the answer was right; the truncation estimate of τ_int decides now."""
    r = M.MagnetProblem(cubic_magnet(), lmax="auto").relaxation(k=1)
    assert r.converged, r.message
    assert r.errors["integral_time"] <= 1e-10 and r.errors["spectrum"] <= 1e-10
