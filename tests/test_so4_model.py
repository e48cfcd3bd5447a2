"""The SO(4) rigid body's model: coordinates, bracket, Casimirs, invariance of the orbit."""

import numpy as np
import pytest

from fokker_planck.errors import InvalidParameterError, InvalidTypeError
from fokker_planck.systems.model import Dissipation
from fokker_planck.systems.so4 import (
    SO4Hamiltonian, SO4Model, SO4Noise, matrix_from_vector, so4_rigid_body, split, unsplit, vector_from_matrix,
)

RNG = np.random.default_rng(20261217)


def bracket(x, y):
    x1, x2, y1, y2 = x[..., :3], x[..., 3:], y[..., :3], y[..., 3:]
    return np.concatenate([np.cross(x1, y1) + np.cross(x2, y2), np.cross(x1, y2) + np.cross(x2, y1)], axis=-1)


def test_matrix_identification_bracket_pairing_pfaffian():
    for _ in range(5):
        x, y = RNG.normal(size=6), RNG.normal(size=6)
        X, Y = matrix_from_vector(x), matrix_from_vector(y)
        assert np.allclose(X, -X.T)
        assert np.allclose(vector_from_matrix(X), x)
        assert np.allclose(vector_from_matrix(X @ Y - Y @ X), bracket(x, y), atol=1e-13)
        assert np.isclose(np.sum(np.triu(X * Y, 1)), x @ y)
        assert np.isclose(np.sqrt(np.linalg.det(X)), abs(x[:3] @ x[3:]))


def test_split_coordinates_decouple_the_bracket():
    x, y = RNG.normal(size=6), RNG.normal(size=6)
    bx, by, bz = split(x), split(y), split(bracket(x, y))
    assert np.allclose(bz[:3], np.cross(bx[:3], by[:3]))
    assert np.allclose(bz[3:], np.cross(bx[3:], by[3:]))
    assert np.allclose(unsplit(split(x)), x)


def test_rigid_body_energy_from_J():
    lam = np.array([1.0, 1.5, 2.5, 4.0])
    h = so4_rigid_body(lam)
    Om = RNG.normal(size=(4, 4))
    Om = Om - Om.T
    J = np.diag(lam)
    Pi = J @ Om + Om @ J
    # h = ½ <Π, Ω> with the pairing Σ_{i<j}
    assert np.isclose(h.value(vector_from_matrix(Pi)), 0.5 * np.sum(np.triu(Pi * Om, 1)))
    assert np.allclose(h.gradient(vector_from_matrix(Pi)), vector_from_matrix(Om))
    with pytest.raises(InvalidParameterError, match="lambda_1 \\+ lambda_2"):
        so4_rigid_body([1.0, -1.0, 2.0, 3.0])


@pytest.mark.parametrize("form", ["casimir", "noise-matched"])
def test_drift_keeps_radii_and_dissipates_energy(form):
    noise = SO4Noise(vectors=RNG.normal(size=(3, 6)))
    m = SO4Model(hamiltonian=so4_rigid_body([1.0, 1.5, 2.5, 4.0]), noise=noise, dissipation=Dissipation(theta=0.7, form=form))
    Y = RNG.normal(size=(50, 6))
    d = m.drift(Y)
    assert np.allclose(np.sum(d[:, :3] * Y[:, :3], axis=1), 0, atol=1e-12)
    assert np.allclose(np.sum(d[:, 3:] * Y[:, 3:], axis=1), 0, atol=1e-12)
    dh = np.sum(0.5 * m.hamiltonian.split_gradient(Y) * d, axis=1)  # ∂h/∂Π± = Ω±/2
    assert np.all(dh <= 1e-12)
    m0 = SO4Model(hamiltonian=m.hamiltonian, noise=noise)
    d0 = m0.drift(Y)
    assert np.allclose(np.sum(0.5 * m.hamiltonian.split_gradient(Y) * d0, axis=1), 0, atol=1e-12)
    # the split-coordinate precession is the paper's unsplit Lie–Poisson vector field
    P = unsplit(Y)
    assert np.allclose(unsplit(d0), bracket(P, m.hamiltonian.gradient(P)))


def test_casimir_double_bracket_matches_the_papers_C2_formula():
    h = so4_rigid_body([1.0, 1.5, 2.5, 4.0])
    m = SO4Model(hamiltonian=h, noise=SO4Noise.isotropic(0.3), dissipation=Dissipation(theta=1.0))
    Y = RNG.normal(size=6)
    P = unsplit(Y)
    Om = h.gradient(P)
    grad_c2 = np.concatenate([P[3:], P[:3]])
    sd = bracket(grad_c2, bracket(grad_c2, Om))  # paper §7.1: ad_{∇C₂} ad_{∇C₂} Ω
    grad_c1 = P
    sd1 = bracket(grad_c1, bracket(grad_c1, Om))
    assert np.allclose(sd, sd1)
    assert np.allclose(unsplit(m.drift(Y) - SO4Model(hamiltonian=h, noise=m.noise).drift(Y)), sd)


def test_gibbs_beta_and_generated_algebra():
    h = so4_rigid_body([1.0, 1.5, 2.5, 4.0])
    iso = SO4Noise.isotropic(0.5)
    assert iso.isotropic_kappa == pytest.approx(0.5)
    assert SO4Model(hamiltonian=h, noise=iso, dissipation=Dissipation(theta=0.3)).gibbs_beta == pytest.approx(2 * 0.3 / 0.25)
    assert SO4Model(hamiltonian=h, noise=iso).gibbs_beta == 0.0
    # noise on Π₁ only rotates both spheres alike: the diagonal so(3), n₊·n₋ is conserved
    diag = SO4Noise(vectors=np.hstack([np.eye(3), np.zeros((3, 3))]))
    assert diag.lie_algebra_dimension == 3
    assert SO4Model(hamiltonian=h, noise=diag).gibbs_beta is None
    # (e₁, 0), (0, e₂) in (Π₁, Π₂) split to the graph of a rotation by π about e₁: dimension 3
    assert SO4Noise(vectors=[[1, 0, 0, 0, 0, 0], [0, 0, 0, 0, 1, 0]]).lie_algebra_dimension == 3
    two = SO4Noise(vectors=[[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 0, 1, 0, 0]])
    assert two.lie_algebra_dimension == 6
    assert SO4Model(hamiltonian=h, noise=two, dissipation=Dissipation(theta=0.4, form="noise-matched")).gibbs_beta == pytest.approx(0.8)
    assert SO4Model(hamiltonian=h, noise=two, dissipation=Dissipation(theta=0.4)).gibbs_beta is None


def test_bad_input():
    h = so4_rigid_body([1, 2, 3, 4])
    with pytest.raises(InvalidTypeError, match="shape \\(k, 6\\)"):
        SO4Noise(vectors=np.eye(3))
    with pytest.raises(InvalidParameterError, match="radii"):
        SO4Model(hamiltonian=h, noise=SO4Noise.isotropic(1.0), radii=(1.0, 0.0))
    with pytest.raises(InvalidParameterError, match="C2, C1"):
        SO4Model(hamiltonian=h, noise=SO4Noise.isotropic(1.0), casimir="C3")
    with pytest.raises(InvalidTypeError):
        SO4Model(hamiltonian=object(), noise=SO4Noise.isotropic(1.0))
    with pytest.raises(InvalidParameterError, match="symmetric"):
        SO4Hamiltonian(matrix=np.triu(np.ones((6, 6))))
