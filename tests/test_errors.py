"""Bad input: a clear error naming the value and what was expected, of a ValueError/TypeError subclass."""

from __future__ import annotations

import math

import numpy as np
import pytest

import fokker_planck as fp


def _model(**kw):
    base = dict(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(0.5))
    base.update(kw)
    return fp.Model(**base)


@pytest.mark.parametrize("c", [0.0, -1.0, math.nan, math.inf])
def test_bad_radius(c):
    with pytest.raises(fp.InvalidParameterError, match="radius"):
        _model(radius=c)


@pytest.mark.parametrize("theta", [-0.1, math.nan])
def test_bad_theta(theta):
    with pytest.raises(fp.InvalidParameterError, match="theta"):
        fp.Dissipation(theta)


def test_bad_dissipation_form_lists_valid_ones():
    with pytest.raises(fp.InvalidParameterError, match="casimir, noise-matched"):
        fp.Dissipation(0.1, "lindblad")


@pytest.mark.parametrize("inertia", [[1, 0, 3], [1, -2, 3], [1, math.nan, 3], [1, math.inf, 3]])
def test_bad_inertia(inertia):
    with pytest.raises(fp.InvalidParameterError, match="inertia"):
        fp.rigid_body(inertia)


def test_inertia_wrong_shape():
    with pytest.raises(fp.InvalidTypeError, match="shape"):
        fp.rigid_body([1, 2])


@pytest.mark.parametrize("lmax", [0, 1, -3])
def test_lmax_too_small(lmax):
    with pytest.raises(fp.InvalidParameterError, match="lmax"):
        fp.FokkerPlanckProblem(_model(), lmax=lmax)


def test_lmax_not_integer():
    with pytest.raises(fp.InvalidTypeError, match="lmax"):
        fp.FokkerPlanckProblem(_model(), lmax=12.5)


def test_empty_or_bad_noise():
    with pytest.raises(fp.InvalidParameterError, match="at least one"):
        fp.Noise(vectors=np.zeros((0, 3)))
    with pytest.raises(fp.InvalidParameterError, match="finite"):
        fp.Noise(vectors=[[0.1, math.nan, 0.0]])
    with pytest.raises(fp.InvalidParameterError, match="all zero"):
        fp.Noise(vectors=[[0.0, 0.0, 0.0]])
    with pytest.raises(fp.InvalidTypeError, match=r"\(k, 3\)"):
        fp.Noise(vectors=[[0.1, 0.2]])
    with pytest.raises(fp.InvalidParameterError, match="sigma"):
        fp.Noise.isotropic(0.0)


def test_density_that_does_not_integrate_to_one():
    p = fp.FokkerPlanckProblem(_model(), lmax=8)
    with pytest.raises(fp.InvalidParameterError, match="integrates to 1.99"):
        p.from_function(lambda Pi: np.full(Pi.shape[:-1], 2.0 / (4 * math.pi)))
    x = p.initial("uniform") * 1.5
    with pytest.raises(fp.InvalidParameterError, match="expected 1"):
        p.evolve(x, t_end=1.0)
    with pytest.raises(fp.InvalidTypeError, match="shape"):
        p.from_coefficients(np.zeros(5))


def test_bad_time_stepping_arguments():
    p = fp.FokkerPlanckProblem(_model(), lmax=8)
    x0 = p.initial("uniform")
    with pytest.raises(fp.InvalidParameterError, match="valid schemes: bdf2, cnab2"):
        p.evolve(x0, t_end=1.0, method="rk45", dt=0.1)
    with pytest.raises(fp.InvalidParameterError, match="dt"):
        p.evolve(x0, t_end=1.0, method="sbdf2", dt=-0.1)
    with pytest.raises(fp.InvalidParameterError, match="t_end"):
        p.evolve(x0, t_end=0.0)
    with pytest.raises(fp.InvalidParameterError, match="output_times"):
        p.evolve(x0, t_end=1.0, output_times=[0.5, 0.2])
    with pytest.raises(fp.InvalidParameterError, match="kappa"):
        p.initial("von-mises-fisher", mean=[0, 0, 1], kappa=-1.0)
    with pytest.raises(fp.InvalidParameterError, match="valid kinds"):
        p.initial("gaussian")


def test_errors_are_builtin_subclasses():
    assert issubclass(fp.InvalidParameterError, ValueError)
    assert issubclass(fp.InvalidTypeError, TypeError)
