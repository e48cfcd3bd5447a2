"""The SO(4) problem façade: dispatch, observables, the exact law of n₊·n₋ (addition theorem)."""

from __future__ import annotations

import numpy as np
import pytest

import fokker_planck as fp
from fokker_planck.orbits import SpherePair
from fokker_planck.so4 import SO4Model, SO4Noise, so4_rigid_body
from fokker_planck.so4_problem import SO4Problem


def _model(theta=0.6, radii=(1.5, 1.2)):
    return SO4Model(hamiltonian=so4_rigid_body([1.0, 1.5, 2.5, 4.0]), noise=SO4Noise.isotropic(0.8), dissipation=fp.Dissipation(theta), radii=radii)


def _gibbs_quadrature(model, f, n=24):
    """E_Gibbs[f] by the product Gauss rule on S² × S² (independent of the spectral basis)."""
    pts, w = SpherePair(model.radii).quadrature(n=n)
    g = np.exp(-model.gibbs_beta * model.energy(pts))
    return float(np.sum(w * g * f(pts)) / np.sum(w * g))


def test_facade_dispatches_and_refuses_the_heavy_top():
    assert isinstance(fp.FokkerPlanckProblem(_model(), lmax=4), SO4Problem)
    with pytest.raises(fp.InvalidParameterError, match="no spectral Fokker–Planck solver"):
        fp.FokkerPlanckProblem(fp.HeavyTop(inertia=[1, 2, 3], chi=[0, 0, 1]), lmax=8)
    with pytest.raises(fp.InvalidTypeError):
        fp.FokkerPlanckProblem(object(), lmax=8)


def test_observables_of_the_steady_state_match_the_gibbs_law():
    m = _model()
    p = fp.FokkerPlanckProblem(m, lmax=14)
    r = p.steady_state()
    assert r.converged, r.message
    obs = p.observables(r.coefficients)
    assert obs["mass"] == pytest.approx(1.0, abs=1e-12)
    assert obs["mean_energy"] == pytest.approx(_gibbs_quadrature(m, m.energy), rel=1e-9)
    corr = _gibbs_quadrature(m, lambda Y: np.sum(Y[:, :3] * Y[:, 3:], axis=1) / (m.radii[0] * m.radii[1]))
    assert obs["mean_n_plus_dot_n_minus"] == pytest.approx(corr, rel=1e-9)
    assert abs(corr) > 0.01  # the coupled body correlates the spheres: the check has something to see


def test_correlation_law_is_exact_by_the_addition_theorem():
    """(14.8) against a direct histogram-free check: ⟨P_l(u)⟩ by quadrature on the product grid, l ≤ 4,
    and f(u) integrates to 1 with f = 1/2 for the uniform law."""
    m = _model()
    p = fp.FokkerPlanckProblem(m, lmax=14)
    x = p.steady_state().coefficients
    mom = p.correlation_moments(x)
    for l in range(5):
        Pl = np.polynomial.legendre.Legendre.basis(l)
        want = _gibbs_quadrature(m, lambda Y: Pl(np.sum(Y[:, :3] * Y[:, 3:], axis=1) / (m.radii[0] * m.radii[1])))
        assert mom[l] == pytest.approx(want, rel=1e-8, abs=1e-12), l
    u, w = np.polynomial.legendre.leggauss(40)
    assert np.sum(w * p.correlation_law(x, u)) == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(p.correlation_law(p.initial(), u), 0.5, atol=1e-14)
    with pytest.raises(fp.InvalidParameterError, match="-1, 1"):
        p.correlation_law(x, [1.5])


def test_auto_lmax_reaches_the_tolerance():
    p = fp.FokkerPlanckProblem(_model(), lmax="auto", tol=1e-8)
    r = p.steady_state()
    assert r.converged and p.lmax_choice["chosen"] == p.lmax >= 8
    assert r.error_vs_exact <= 1e-8
