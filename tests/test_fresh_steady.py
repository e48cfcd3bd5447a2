"""The direct steady state without SHTns planning (issue 13): same numbers, no grid built.

* the Gauss nodes and the numpy synthesis on the basis grid agree with SHTns and with
  :func:`fokker_planck.real_harmonics` to round-off;
* the exact quadratic assembly in the complex basis equals the former real-basis
  construction (products of truncated multipliers in degree lmax + 2) to round-off;
* the symmetry-block solve equals the full LU solve to round-off, and is not used when the
  noise has rank < 2;
* a steady state plans no SHTns transform and builds no ω grid.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import fokker_planck as fp
from fokker_planck.geometry.harmonics import SpectralLayout, gauss_legendre_nodes
from fokker_planck.spectral.sphere.operator import _restriction_matrix, coordinate_multipliers, rotation_generators
from fokker_planck.spectral.sphere.steady import symmetry_block

EPS = np.finfo(float).eps


@pytest.mark.parametrize("nlat", [32, 34, 66, 130])
def test_gauss_nodes_match_shtns(nlat):
    b = fp.SphereBasis(lmax=nlat - 2, extra_degree=2)
    assert b.nlat == nlat
    assert np.max(np.abs(gauss_legendre_nodes(nlat) - np.asarray(b._sh.cos_theta))) <= 2 * EPS


@pytest.mark.parametrize("lmax", [2, 12, 40])
def test_grid_values_match_real_harmonics_and_synthesis(lmax, rng):
    b = fp.SphereBasis(lmax=lmax, radius=1.3)
    x = rng.standard_normal(b.size) / (1.0 + b.l) ** 2  # a field with a decaying spectrum
    g = b.grid_values(x)
    ref = fp.real_harmonics(lmax=lmax, points=b.points) @ x
    scale = np.max(np.abs(ref))
    # same nodes, the same recurrence summed in another order: a few ulp per degree
    assert np.max(np.abs(g - ref)) <= 50 * EPS * lmax * scale
    # SHTns (its own nodes, equal to an ulp; polar optimisation 1e-10 of the Legendre values)
    assert np.max(np.abs(g - b.synthesis(x))) <= 1e-12 * scale


def _former_drift(model, lmax):
    """The real-basis construction used before issue 13 (products in degree lmax + 2, truncated once)."""
    w0, W1, W2 = model.omega_polynomial()
    c = model.radius
    K = lmax + 2
    R = _restriction_matrix(K, lmax)
    E = R.T.tocsr()
    M = coordinate_multipliers(K)
    I = sp.identity((K + 1) ** 2, format="csr")
    gens = rotation_generators(lmax)
    out = sp.csr_matrix(((lmax + 1) ** 2,) * 2)
    for j in range(3):
        Mw = w0[j] * I + c * sum(M[a] @ (W1[j, a] * I + c * sum((W2[j, a, b] * M[b] for b in range(3)), sp.csr_matrix(I.shape))) for a in range(3))
        out = out - gens[j] @ (R @ sp.csr_matrix(Mw) @ E)
    return out.tocsr()


def _models():
    A = np.array([[1.0, 0.3, -0.2], [0.3, -1.0, 0.2], [-0.2, 0.2, 0.5]])
    quad = fp.QuadraticHamiltonian(matrix=A, field=[0.1, 0.4, -0.3])
    two = fp.Noise(vectors=[[0.8, 0.0, 0.1], [0.0, 0.5, 0.0]])
    return {
        "paper": fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(0.5)),
        "quadratic field casimir c=1.5": fp.Model(hamiltonian=quad, noise=two, dissipation=fp.Dissipation(0.3), radius=1.5),
        "quadratic noise-matched": fp.Model(hamiltonian=quad, noise=two, dissipation=fp.Dissipation(0.7, "noise-matched"), radius=0.8),
        "magnet": fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=np.diag([0.0, 0.0, -3.0]), field=[0.0, 0.0, 0.5]), noise=fp.Noise.isotropic(1.0), dissipation=fp.Dissipation(1.0)),
    }


MODELS = _models()


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("lmax", [2, 9, 20])
def test_quadratic_assembly_equals_former_construction(name, lmax):
    new = fp.FokkerPlanckOperator(MODELS[name], lmax=lmax).drift_matrix
    old = _former_drift(MODELS[name], lmax)
    scale = abs(old).max()
    assert abs(new - old).max() <= 1e-13 * scale


@pytest.mark.parametrize("name", sorted(MODELS))
def test_symmetry_block_solve_equals_full_solve(name):
    op = fp.FokkerPlanckOperator(MODELS[name], lmax=20)
    r = fp.steady_state(op)
    A = sp.csc_matrix(op.matrix + sp.csr_matrix(([1.0], ([0], [0])), shape=op.matrix.shape))
    rhs = np.zeros(op.size)
    rhs[0] = 1.0 / (op.basis.radius**2 * math.sqrt(4 * math.pi))
    full = spla.splu(A, permc_spec="COLAMD").solve(rhs)
    assert np.max(np.abs(r.coefficients - full)) <= 1e-12 * np.max(np.abs(full))


def test_symmetry_blocks_of_the_paper_case_and_the_magnet():
    # rigid body: symmetric under the three π-rotations about the axes → a quarter
    op = fp.FokkerPlanckOperator(MODELS["paper"], lmax=32)
    assert fp.steady_state(op).counters["factored_unknowns"] == 273
    # axisymmetric magnet: the m = 0 block only (with the π-rotation about e₁ if the field is 0)
    op = fp.FokkerPlanckOperator(MODELS["magnet"], lmax=16)
    block = symmetry_block(op.matrix, 16)
    l, m, part = SpectralLayout(16).arrays
    assert np.array_equal(block, np.flatnonzero(m == 0))


def test_rank_one_noise_still_reports_a_non_unique_law():
    model = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise(vectors=[[0.0, 0.0, 0.5]]))
    with pytest.raises(fp.SolverError, match="not unique"):
        fp.steady_state(fp.FokkerPlanckOperator(model, lmax=8))


def test_steady_state_builds_no_grid():
    p = fp.FokkerPlanckProblem(MODELS["paper"], lmax=32)
    r = p.steady_state()
    assert r.converged and r.error_vs_exact < 1e-13
    assert "_sh" not in vars(p.basis), "the steady state planned an SHTns transform"
    assert "_omega_grid" not in vars(p.operator), "the steady state built the ω grid"
    # the grid-free values are those of the planned synthesis
    assert r.min_density == pytest.approx(float(p.basis.synthesis(r.coefficients).min()), rel=1e-13)


def test_symmetry_block_does_not_depend_on_round_off_entries():
    """The block read off a matrix is the same when round-off-size couplings (1e-14 of the largest
    entry, what an ulp of a fitting grid creates for a general h) join basis functions of different
    symmetry labels: a pattern, and a block, must not depend on round-off."""
    op = fp.FokkerPlanckOperator(MODELS["paper"], lmax=16)
    G = op.matrix.tocsr()
    clean = symmetry_block(G, 16)
    l, m, part = SpectralLayout(16).arrays
    odd = np.flatnonzero(m % 2 == 1)[:20]
    noise = sp.csr_matrix((1e-14 * abs(G).max() * np.ones(odd.size), (odd, np.zeros(odd.size, dtype=int) + 4)), shape=G.shape)
    assert clean is not None and np.array_equal(symmetry_block(G + noise, 16), clean)


def test_axial_symmetry_is_read_off_the_model():
    from fokker_planck.spectral.sphere.steady import axially_symmetric

    def model(inertia, field=(0.0, 0.0, 0.0), noise=None):
        h = fp.rigid_body(inertia) if field is None else fp.QuadraticHamiltonian(matrix=np.diag(1.0 / np.asarray(inertia)), field=field)
        return fp.Model(hamiltonian=h, noise=noise or fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(0.3))

    for m, want in ((model([1.0, 1.0, 2.0]), True), (model([1.0, 1.5, 2.0]), False),
                    (model([1.0, 1.0, 2.0], field=(0.0, 0.0, 0.3)), True), (model([1.0, 1.0, 2.0], field=(0.1, 0.0, 0.3)), False),
                    (model([1.0, 1.0, 2.0], noise=fp.Noise(vectors=[[0.5, 0, 0], [0, 0.4, 0], [0, 0, 0.5]])), False)):
        assert axially_symmetric(m, m.omega_polynomial()) == want
    r = fp.steady_state(fp.FokkerPlanckOperator(model([1.0, 1.0, 2.0], field=(0.0, 0.0, 0.3)), lmax=12))
    assert r.counters["factored_unknowns"] == 13  # m = 0: l = 0 … 12
