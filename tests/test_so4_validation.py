"""Validation on S² × S²: the products-of-harmonics test has power (it rejects Gibbs laws whose β is
20 % off and the law without the coupling of the spheres), and the features' expectations are exact."""

from __future__ import annotations

import numpy as np
import pytest

import fokker_planck as fp
from fokker_planck.sampling.observables import ProductHarmonicFeatures
from fokker_planck.geometry.orbits import SpherePair
from fokker_planck.geometry.product_harmonics import ProductBasis
from fokker_planck.sampling.sde import TimeAverage
from fokker_planck.systems.so4 import SO4Model, SO4Noise, so4_rigid_body
from fokker_planck.spectral.sphere_pair.operator import gibbs_coefficients
from fokker_planck.validation.checks import FAMILY_ALPHA, product_moment_check
from tests.conftest import mc_seed


def test_feature_expectations_are_exact(rng):
    feats = ProductHarmonicFeatures(degree=2, radii=(1.5, 1.2))
    b = ProductBasis(lmax=3, radii=(1.5, 1.2))
    x = b.uniform() + 1e-3 * rng.standard_normal(b.size)
    x[0] = b.uniform()[0]
    pts, w = SpherePair((1.5, 1.2)).quadrature(n=6)  # exact to degree 11 per sphere: P·feature has degree 5
    got = (w * b.evaluate(x, pts)) @ feats(pts)
    assert np.max(np.abs(got - feats.expectations(b.matrix_form(x)))) <= 1e-14 * max(1.0, np.max(np.abs(got)))
    assert feats(pts).shape == (pts.shape[0], feats.size) == (pts.shape[0], 80)


def _model(theta=0.5, sigma=0.5):
    return SO4Model(hamiltonian=so4_rigid_body([0.5, 1.0, 2.0, 4.0]), noise=SO4Noise.isotropic(sigma), dissipation=fp.Dissipation(theta), radii=(1.5, 1.0))


@pytest.fixture(scope="module")
def sampled():
    """Strang time averages of the 80 products under the Gibbs law (β = 4), 16384 paths, t ∈ [20, 40]."""
    m = _model()
    feats = ProductHarmonicFeatures(degree=2, radii=m.radii)
    from functools import partial

    r = fp.sample(m, particles=16384, dt=0.05, t_end=40.0, seed=mc_seed(61), scheme="strang", record_every=10,
                  accumulators=[partial(TimeAverage, feats, t_start=20.0)])
    return m, feats, r.accumulators[0]


def test_sampler_agrees_with_the_solver_and_the_exact_law(sampled):
    m, feats, acc = sampled
    p = fp.FokkerPlanckProblem(m, lmax=14)
    x = p.steady_state().coefficients
    for X in (p.basis.matrix_form(x), p.basis.matrix_form(gibbs_coefficients(m, 14))):
        c = product_moment_check("agree", acc.mean, acc.cov, feats.expectations(X), degree=2)
        assert c.p_value > FAMILY_ALPHA / 4, c


@pytest.mark.parametrize("wrong", ["beta 20% high", "beta 20% low", "independent spheres"])
def test_a_wrong_law_is_rejected(sampled, wrong):
    """Gibbs laws with β off by 20 % (θ scaled), and the product of the exact marginals (the
    coupling of the spheres dropped): the same samples reject each (β 5 % off is within this
    sample's power: p ≈ 0.02–0.1 at 16384 paths)."""
    m, feats, acc = sampled
    b = ProductBasis(lmax=14, radii=m.radii)
    if wrong == "independent spheres":
        X = b.matrix_form(gibbs_coefficients(m, 14))
        X = np.outer(X[:, 0], X[0, :]) / X[0, 0]  # P₊(n₊) P₋(n₋): same marginals, no correlation
    else:
        bad = _model(theta=0.5 * (1.2 if "high" in wrong else 0.8))
        X = b.matrix_form(gibbs_coefficients(bad, 14))
    c = product_moment_check("wrong", acc.mean, acc.cov, feats.expectations(X), degree=2)
    assert c.p_value < 1e-6, c
