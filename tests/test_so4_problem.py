"""The SO(4) problem façade: dispatch, observables, the exact law of n₊·n₋ (addition theorem)."""

from __future__ import annotations

import numpy as np
import pytest

import fokker_planck as fp
from fokker_planck.geometry.orbits import SpherePair
from fokker_planck.systems.so4 import SO4Model, SO4Noise, so4_rigid_body
from fokker_planck.spectral.sphere_pair.problem import SO4Problem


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


def test_evolution_with_a_step_too_large_is_not_converged():
    """Review finding: a fixed-step SDIRK3 run at dt = t_end was 'converged' with ⟨n₊·n₋⟩ 10 % off.
    The step-doubling estimate now flags it, and a small step passes; absurd step counts are refused."""
    m = SO4Model(hamiltonian=so4_rigid_body([0.5, 1.0, 2.0, 4.0]), noise=SO4Noise.isotropic(1.0), dissipation=fp.Dissipation(0.5), radii=(1.5, 1.0))
    p = fp.FokkerPlanckProblem(m, lmax=8, tol=1e-6)
    coarse = p.evolve(p.initial(), t_end=1.0, dt=1.0)
    assert not coarse.converged and coarse.counters["time_error"] > 1e-6 and "smaller dt" in coarse.message
    fine = p.evolve(p.initial(), t_end=1.0, dt=0.02)
    assert fine.converged and fine.counters["time_error"] <= 1e-6
    # the estimate is that of the dt run's error (the returned dt/2 state is about 8 times better):
    # of the right size against the dt = 0.02 reference
    plain = p.evolve(p.initial(), t_end=1.0, dt=1.0, time_error=False)
    true = np.linalg.norm(plain.coefficients[-1] - fine.coefficients[-1]) / np.linalg.norm(fine.coefficients[-1])
    assert 0.3 * true <= coarse.counters["time_error"] <= 3 * true, (coarse.counters["time_error"], true)
    with pytest.raises(fp.InvalidParameterError, match="more than"):
        p.evolve(p.initial(), t_end=1.0, dt=1e-300)


def test_noise_on_one_sphere_only_is_refused_in_one_line():
    """Review finding: noise vectors (e_i, e_i) in (Π₁, Π₂) leave Π₋ without noise; the spectrum raised a raw
    scipy ValueError.  Now a SolverError says why, before any solve."""
    noise = SO4Noise(vectors=np.hstack([np.eye(3), np.eye(3)]))
    m = SO4Model(hamiltonian=so4_rigid_body([0.5, 1.0, 2.0, 4.0]), noise=noise, radii=(1.0, 1.0))
    with pytest.raises(fp.SolverError, match="does not act on S²_{r-}"):
        fp.FokkerPlanckProblem(m, lmax=6)
