"""Steady states against the exact invariant measures of docs/maths.md §5, and the relaxation spectrum."""

from __future__ import annotations

import math

import numpy as np
import pytest

import fokker_planck as fp


def test_spectral_convergence_to_gibbs(paper_model):
    """Rigid body I = (1,2,3), c = 1, σ = θ = 0.5: error falls exponentially to round-off.

    The Gibbs density exp(-βh) is entire, so its degree-l coefficients (and the
    Galerkin error) decay faster than any exponential; we require a log-linear fit of
    the error over lmax = 4…20 to have a clearly negative slope and the error below
    1e-12 from lmax = 24.
    """
    lmaxes = [4, 8, 12, 16, 20]
    errs = [fp.FokkerPlanckProblem(paper_model, lmax=L).steady_state().error_vs_exact for L in lmaxes]
    slope = np.polyfit(lmaxes, np.log10(errs), 1)[0]
    assert slope < -0.6, (errs, slope)  # at least 0.6 decades per degree
    assert all(b < a for a, b in zip(errs, errs[1:])), errs
    for L in (24, 32):
        r = fp.FokkerPlanckProblem(paper_model, lmax=L).steady_state()
        assert r.converged and r.error_vs_exact < 1e-12, r
        assert abs(r.mass - 1) < 1e-14


NOISES = {
    "isotropic": fp.Noise.isotropic(0.7),
    "anisotropic": fp.Noise(vectors=[[0.9, 0, 0], [0, 0.4, 0], [0, 0, 0.2]]),
    "two vectors": fp.Noise(vectors=[[0.8, 0.0, 0.0], [0.0, 0.3, 0.2]]),
}


@pytest.mark.parametrize("noise", sorted(NOISES))
def test_uniform_without_dissipation(noise):
    m = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=NOISES[noise])
    r = fp.FokkerPlanckProblem(m, lmax=16).steady_state()
    assert r.converged and r.error_vs_exact < 1e-12, r


def test_gibbs_for_noise_matched_dissipation_with_anisotropic_noise():
    """Drift -θD∇h: the steady state is exp(-2θh)/Z for any σ_i (docs/maths.md §5)."""
    A = np.array([[0.7, 0.2, 0.0], [0.2, -0.4, 0.1], [0.0, 0.1, 0.3]])
    m = fp.Model(
        hamiltonian=fp.QuadraticHamiltonian(matrix=A, field=[0.3, 0.0, -0.2]),
        noise=fp.Noise(vectors=[[0.8, 0.0, 0.0], [0.0, 0.3, 0.2]]),
        dissipation=fp.Dissipation(0.9, "noise-matched"),
    )
    assert m.gibbs_beta == pytest.approx(1.8)
    r = fp.FokkerPlanckProblem(m, lmax=32).steady_state()
    assert r.converged and r.error_vs_exact < 1e-11, r


def test_casimir_dissipation_with_anisotropic_noise_is_not_gibbs():
    """No closed form (docs/maths.md §5): the steady state differs from every exp(-βh)/Z by O(1)."""
    m = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise(vectors=[[0.9, 0, 0], [0, 0.3, 0], [0, 0, 0.5]]), dissipation=fp.Dissipation(0.5))
    assert m.gibbs_beta is None
    p = fp.FokkerPlanckProblem(m, lmax=28)
    r = p.steady_state()
    assert r.converged and r.error_vs_exact is None
    P = p.density(r.coefficients)
    h = p.operator.energy_grid
    # best Gibbs fit in log space: log P = a - βh; the misfit stays O(1) in relative terms
    coef = np.polyfit(h.ravel(), np.log(P.ravel()), 1)
    fit = np.exp(np.polyval(coef, h))
    assert np.max(np.abs(fit - P)) / P.max() > 0.01


def test_other_radius():
    """c = 2: the Gibbs law exp(-βh(Π)) on |Π| = 2, normalised with dA = c² dΩ."""
    m = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.8), dissipation=fp.Dissipation(0.2), radius=2.0)
    p = fp.FokkerPlanckProblem(m, lmax=40)
    r = p.steady_state()
    assert r.converged and r.error_vs_exact < 1e-11, r
    assert p.basis.weights.sum() == pytest.approx(16 * math.pi, rel=1e-14)


def test_pure_diffusion_spectrum_is_analytic():
    """h = 0: eigenvalues -½σ² l(l+1); λ₁ = -σ² with multiplicity 3."""
    m = fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=np.zeros((3, 3))), noise=fp.Noise.isotropic(0.6))
    s = fp.FokkerPlanckProblem(m, lmax=10).spectrum(k=4)
    expect = np.array([-0.36] * 3 + [-0.18 * 6])
    assert np.max(np.abs(s.eigenvalues - expect)) < 1e-12
    assert s.relaxation_time == pytest.approx(1 / 0.36, rel=1e-12)


def test_spectrum_is_independent_of_truncation(paper_model):
    a = fp.FokkerPlanckProblem(paper_model, lmax=24).spectrum(k=4)
    b = fp.FokkerPlanckProblem(paper_model, lmax=40).spectrum(k=4)
    assert a.converged and b.converged
    assert np.max(np.abs(a.eigenvalues - b.eigenvalues)) < 1e-11


def test_tiny_relaxation_rate_is_accurate():
    """A uniaxial magnet with a high barrier, h = -½K Π₃²: λ₁ ≈ 2e-10 of the fastest rates.

    The axially symmetric problem keeps the m = 0, odd-l block to itself; its eigenvalues,
    computed in 40-digit arithmetic (mpmath), are the reference for the double-precision
    deflated shift-invert.  Relative agreement to 1e-8 is required.
    """
    mpmath = pytest.importorskip("mpmath")
    K, sigma, theta = 1.0, 0.5, 5.0  # β = 2θ/σ² = 40, barrier βK/2 = 20
    m = fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=np.diag([0.0, 0.0, -K])), noise=fp.Noise.isotropic(sigma), dissipation=fp.Dissipation(theta))
    p = fp.FokkerPlanckProblem(m, lmax=40)
    s = p.spectrum(k=3)
    G = p.operator.matrix.toarray()
    b = p.basis
    block = np.flatnonzero((b.m == 0) & (b.l % 2 == 1))
    assert np.all(G[np.ix_(block, np.setdiff1d(np.arange(b.size), block))] == 0)
    mpmath.mp.dps = 40
    ev = mpmath.eig(mpmath.matrix(G[np.ix_(block, block)].tolist()), left=False, right=False)
    ref = max(float(mpmath.re(e)) for e in ev)
    fast = np.max(np.abs(np.linalg.eigvals(G)))
    assert abs(ref) < 1e-7 * fast
    assert s.eigenvalues[0].real == pytest.approx(ref, rel=1e-8)
