"""The fresh-process steady state of issue 13: the parity block, the band LU, the polynomial-rule
Gibbs normaliser.

* the π-rotations about the axes that the model's coefficients leave invariant are exactly those
  under which the assembled Galerkin matrix couples no two basis functions of different sign (the
  claim of :func:`fokker_planck.spectral.sphere.operator.parity_symmetries` is right and tight);
* the parity-block solve equals the full bordered LU to round-off, with the same residual,
  truncation estimate and converged flag, on models with and without the symmetry; models that
  break it (oblique field, off-diagonal inertia, anisotropic noise) take the full path;
* the block entries are the assembled matrix's; the band LU solves as SuperLU and reports a
  singular matrix; the polynomial rule is exact to its degree and gives the adaptive cubature's
  log Z.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import fokker_planck as fp
from fokker_planck.spectral.sphere import steady
from fokker_planck.errors import InvalidTypeError
from fokker_planck.systems.laws import GibbsDensity, _polynomial_rule
from fokker_planck.spectral.sphere.operator import parity_labels, parity_symmetries

EPS = np.finfo(float).eps
RB = fp.rigid_body([1, 2, 3])
ISO = fp.Noise.isotropic(0.5)
DIAG = fp.Noise(vectors=[[0.8, 0.0, 0.0], [0.0, 0.3, 0.0], [0.0, 0.0, 0.6]])
FULL = fp.Noise(vectors=[[0.8, 0.0, 0.0], [0.0, 0.3, 0.2], [0.1, 0.1, 0.6]])
A_FULL = np.array([[1.0, 0.3, -0.2], [0.3, -1.0, 0.2], [-0.2, 0.2, 0.5]])

#: name -> (model, the symmetries (about e1, e2, e3) it has)
MODELS = {
    "paper": (fp.Model(hamiltonian=RB, noise=ISO, dissipation=fp.Dissipation(0.5)), (True, True, True)),
    "paper c=1.7": (fp.Model(hamiltonian=RB, noise=ISO, dissipation=fp.Dissipation(0.5), radius=1.7), (True, True, True)),
    "diagonal noise, noise-matched": (fp.Model(hamiltonian=RB, noise=DIAG, dissipation=fp.Dissipation(0.5, "noise-matched")), (True, True, True)),
    "no dissipation": (fp.Model(hamiltonian=RB, noise=DIAG), (True, True, True)),
    "field along e1": (fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=np.diag([1.0, 0.5, 0.3]), field=[0.4, 0.0, 0.0]), noise=ISO,
                                dissipation=fp.Dissipation(0.5)), (True, False, False)),
    "inertia coupling e1 e2": (fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=[[1.0, 0.2, 0.0], [0.2, 0.5, 0.0], [0.0, 0.0, 0.3]]), noise=ISO,
                                        dissipation=fp.Dissipation(0.5)), (False, False, True)),
    "uniaxial magnet": (fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=np.diag([0.0, 0.0, -3.0]), field=[0.0, 0.0, 0.5]), noise=fp.Noise.isotropic(1.0),
                                 dissipation=fp.Dissipation(1.0)), (False, False, True)),
    "oblique field": (fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=np.diag([1.0, 0.5, 0.3]), field=[0.2, 0.1, 0.3]), noise=ISO,
                               dissipation=fp.Dissipation(0.5)), (False, False, False)),
    "off-diagonal inertia": (fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=A_FULL), noise=ISO, dissipation=fp.Dissipation(0.5)), (False, False, False)),
    "anisotropic noise": (fp.Model(hamiltonian=RB, noise=FULL, dissipation=fp.Dissipation(0.5)), (False, False, False)),
}


def _labels(lmax):
    b = fp.SphereBasis(lmax=lmax)
    return parity_labels(b.l, b.m, b.part)


def test_a_polynomial_of_the_wrong_shapes_claims_nothing():
    """Coefficients of other shapes are refused, not read short (a flattened read once claimed all three
    symmetries for a W2 of shape (3, 3))."""
    model = MODELS["paper"][0]
    w0, W1, W2 = model.omega_polynomial()
    for poly in ((w0, W1, W2[0]), (w0, W1.ravel(), W2), (w0[:2], W1, W2)):
        with pytest.raises(InvalidTypeError, match="shapes"):
            parity_symmetries(model, poly)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_claimed_symmetries_are_those_of_the_matrix(name):
    """The claim is read off the model; the matrix is the judge: every claimed π-rotation leaves
    no stored entry between different signs, every other one has such entries."""
    model, expected = MODELS[name]
    assert parity_symmetries(model) == expected
    G = fp.FokkerPlanckOperator(model, lmax=9).matrix.tocoo()
    for label, claimed in zip(_labels(9), expected):
        couples = bool(np.any(label[G.row] != label[G.col]))
        assert couples == (not claimed), (name, claimed)


def _full_solve(op):
    """The bordered generator factored whole: the reference the block must equal."""
    A = sp.csc_matrix(op.matrix + sp.csr_matrix(([1.0], ([0], [0])), shape=op.matrix.shape))
    rhs = np.zeros(op.size)
    rhs[0] = 1.0 / (op.basis.radius**2 * math.sqrt(4 * math.pi))
    return spla.splu(A, permc_spec="COLAMD").solve(rhs)


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("lmax", [6, 20])
def test_block_solve_equals_the_full_solve(name, lmax):
    model, expected = MODELS[name]
    op = fp.FokkerPlanckOperator(model, lmax=lmax)
    r = fp.steady_state(op)
    full = _full_solve(op)
    assert np.max(np.abs(r.coefficients - full)) <= 1e-14 * np.max(np.abs(full))
    # the checks: the residual is round-off, the truncation estimate the full path's
    GK = op.extended(steady.TRUNCATION_PROBE_DEGREES).matrix
    full_path = steady._full_system(op, GK, lmax + steady.TRUNCATION_PROBE_DEGREES)
    xw = r.coefficients[full_path.index]
    assert r.residual <= 64 * EPS * float(abs(op.matrix).max())
    t_full = full_path.truncation(xw, lambda v: _solve_sub(full_path, v))
    assert r.counters["truncation_error"] == pytest.approx(t_full, rel=1e-8, abs=1e-14)
    if any(expected):
        assert r.counters["factored_unknowns"] < op.size


def _solve_sub(system, v):
    out = np.zeros_like(v)
    out[system.sub] = system.lu.solve(v[system.sub])
    return out


@pytest.mark.parametrize("name", ["oblique field", "off-diagonal inertia", "anisotropic noise"])
def test_models_without_the_symmetry_take_the_full_path(name, monkeypatch):
    model, _ = MODELS[name]
    op = fp.FokkerPlanckOperator(model, lmax=12)
    assert op.extended(steady.TRUNCATION_PROBE_DEGREES).parity_block is None

    def refuse(*args, **kwargs):
        raise AssertionError("the parity path was taken")

    monkeypatch.setattr(steady, "_parity_system", refuse)
    r = fp.steady_state(op)
    assert r.counters["factored_unknowns"] == op.size


def test_the_paper_case_factors_a_quarter_with_the_band_lu(monkeypatch):
    model, _ = MODELS["paper"]
    op = fp.FokkerPlanckOperator(model, lmax=32)
    calls = []
    monkeypatch.setattr(spla, "splu", lambda *a, **k: calls.append(1) or (_ for _ in ()).throw(AssertionError("SuperLU used")))
    r = fp.steady_state(op, exact=fp.exact_invariant_density(model))
    assert r.converged and r.error_vs_exact < 1e-13
    assert r.counters["factored_unknowns"] == 273 and not calls
    assert "_sh" not in vars(op.basis), "the steady state planned an SHTns transform"


@pytest.mark.parametrize("name", ["paper", "field along e1", "anisotropic noise"])
@pytest.mark.parametrize("even", [True, False])
def test_block_entries_are_the_matrix_entries(name, even, rng):
    model, _ = MODELS[name]
    op = fp.FokkerPlanckOperator(model, lmax=11)
    b = op.basis
    pool = np.flatnonzero(b.m % 2 == 0) if even else np.arange(op.size)
    order = rng.permutation(pool)[: pool.size // 2]
    r, c, v = op.block_entries(order)
    got = sp.csr_matrix((v, (r, c)), shape=(order.size,) * 2).toarray()
    want = op.matrix[order][:, order].toarray()
    assert np.max(np.abs(got - want)) <= 16 * EPS * np.max(np.abs(want))


def test_band_lu_solves_as_superlu_and_reports_a_singular_matrix(rng):
    n = 60
    l = np.arange(n) // 6
    m = np.arange(n) % 6
    part = np.zeros(n, dtype=np.int64)
    M = np.diag(4.0 + rng.random(n)) + np.diag(rng.standard_normal(n - 1), 1) + np.diag(rng.standard_normal(n - 6), -6)
    r, c = np.nonzero(M)
    E = steady._Entries(r, c, M[r, c], (n, n))
    lu = steady._factor(E, l, m, part)
    assert isinstance(lu, steady._BandLU)
    b = rng.standard_normal(n)
    assert np.max(np.abs(lu.solve(b) - np.linalg.solve(M, b))) <= 1e-13 * np.max(np.abs(np.linalg.solve(M, b)))
    M[:, 7] = 0.0  # an empty column: exactly singular
    r, c = np.nonzero(M)
    assert steady._factor(steady._Entries(r, c, M[r, c], (n, n)), l, m, part) is None


@pytest.mark.parametrize("degree", [1, 2, 7, 20])
def test_polynomial_rule_is_exact_to_its_degree(degree):
    """Monomials x^a y^b z^c on the unit sphere: 2 Γ((a+1)/2)Γ((b+1)/2)Γ((c+1)/2)/Γ((a+b+c+3)/2) (even a, b, c)."""
    p, w = _polynomial_rule(degree, 1.0)
    assert np.all(w > 0) and w.sum() == pytest.approx(4 * math.pi, rel=1e-15)
    worst = 0.0
    for a in range(degree + 1):
        for b in range(degree + 1 - a):
            for c in range(degree + 1 - a - b):
                exact = 0.0 if a % 2 or b % 2 or c % 2 else 2 * math.gamma((a + 1) / 2) * math.gamma((b + 1) / 2) * math.gamma((c + 1) / 2) / math.gamma((a + b + c + 3) / 2)
                worst = max(worst, abs(float(np.sum(w * p[:, 0] ** a * p[:, 1] ** b * p[:, 2] ** c)) - exact))
    assert worst <= 64 * EPS


@pytest.mark.parametrize("beta", [0.0, 0.5, 4.0, 16.0, 40.0])
@pytest.mark.parametrize("field", [(0.0, 0.0, 0.0), (0.3, -0.2, 0.1)])
def test_polynomial_rule_normaliser_equals_the_adaptive_cubature(beta, field):
    h = fp.QuadraticHamiltonian(matrix=A_FULL, field=field)
    g = GibbsDensity(hamiltonian=h, beta=beta, radius=1.3)
    h0, log_z, *_ = g._cubature  # the adaptive cubature, independent of the rule
    rule = g.describe()["normaliser"].startswith("polynomial rule")
    if beta <= 4.0:
        assert rule
    if beta >= 16.0:
        assert not rule  # the bound would need more than n = 64: the adaptive cubature
    hmax = float(np.abs(np.linalg.eigvalsh(A_FULL)).max()) * 1.3**2 / 2 + 1.3 * float(np.linalg.norm(field))
    assert (g.log_z - beta * g.h_shift) - (log_z - beta * h0) == pytest.approx(0.0, abs=8 * (1 + beta * hmax) * EPS)
