"""Iterative refinement of the direct steady state with long-double residuals and entries (fokker_planck.spectral.sphere.steady.refine):
where it lifts the precision limit of high barriers, where it reaches a floor, and where it cannot help.

The magnets are uniaxial (easy axis e₃) with a 10 mT field at 30° to it; their law is Gibbs, so each error is
exact.  The thresholds are the documented ones (docs/calibration-steady.md): the plain LU's rounding sensitivity
s ≈ 3e-7 · e^(barrier - 20) for these, and refinement in long double leaves about s · u_ext/ε."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import fokker_planck as fp
from fokker_planck.geometry.harmonics import SpectralLayout
from fokker_planck.magnets import Magnet, UniaxialAnisotropy

KT = 1.380649e-23 * 300.0
LONG_DOUBLE_IS_EXTENDED = np.finfo(np.longdouble).eps < np.finfo(float).eps
extended = pytest.mark.skipif(not LONG_DOUBLE_IS_EXTENDED, reason="long double is double on this platform")


def magnet_model(barrier: float, damping: float = 0.1) -> fp.Model:
    V = 1.2e-24
    return Magnet(anisotropy=UniaxialAnisotropy(k1=barrier * KT / V, axis=(0.0, 0.0, 1.0)), volume=V, saturation_magnetisation=4.8e5,
                  temperature=300.0, damping=damping, field=(0.005, 0.0, 0.008660254037844387)).model().model


def solve(barrier: float, rtol: float, *, damping: float = 0.1, lmax: int = 64):
    p = fp.FokkerPlanckProblem(magnet_model(barrier, damping), lmax=lmax, tol=rtol)
    return fp.steady_state(p.operator, exact=p.exact, rtol=rtol)


@extended
@pytest.mark.parametrize("damping", [0.1, 0.01])  # 0.01: precession dominates the drift
def test_refinement_certifies_a_20_kT_steady_state(damping):
    """The plain LU was off by 3e-9 (sensitivity 3e-7) and NOT CONVERGED at 1e-10; refined, it is right to 1e-12
    and certified: the estimate bounds the error and is within the tolerance."""
    r = solve(20.0, 1e-10, damping=damping)
    assert r.counters["rounding_sensitivity"] > 1e-8 and r.counters["refinement_steps"] >= 1
    assert r.converged, r.message
    assert r.error_vs_exact < 1e-11 and r.counters["error_estimate"] >= r.error_vs_exact


@extended
@pytest.mark.parametrize("barrier, reached", [(27.0, 1e-8), (30.0, 1e-6)])
def test_refinement_says_which_precision_it_reaches_at_27_and_30_kT(barrier, reached):
    """At 27 and 30 kT long double leaves an error of ~2e-9 and ~5e-8: NOT CONVERGED at 1e-10, saying so (its floor),
    converged at the looser tolerance asked for, and right to it."""
    r = solve(barrier, 1e-10)
    assert not r.converged and "floor" in r.message, r.message
    assert r.counters["precision_error"] >= r.error_vs_exact > 1e-10
    loose = solve(barrier, reached)
    assert loose.converged, loose.message
    assert loose.error_vs_exact <= reached <= 10 * loose.counters["error_estimate"]


def test_refinement_cannot_contract_at_40_kT_and_says_so():
    """At 40 kT the LU's sensitivity is ~20 (condition number beyond 1/ε): refinement does not contract; the
    estimate stays at least the error (0.2) and the message says what limits it."""
    r = solve(40.0, 1e-10, lmax=96)
    assert not r.converged and "did not contract" in r.message, r.message
    assert r.counters["precision_error"] >= r.error_vs_exact > 1e-2


def test_refinement_of_a_rank_one_noise_steady_state_matches_a_finer_solve():
    """Rank-1 noise with a field (a unique law, no exact one): the full path with the degeneracy check; at
    rtol 1e-13 it is refined, and the refined state agrees with the solve at lmax 56 within its estimate."""
    h = fp.QuadraticHamiltonian(matrix=np.diag([1.0, 0.5, 1 / 3]), field=[0.2, 0.1, 0.3])
    m = fp.Model(hamiltonian=h, noise=fp.Noise(vectors=[[0.3, 0.4, 0.5]]), dissipation=fp.Dissipation(0.3))
    r = fp.steady_state(fp.FokkerPlanckOperator(m, lmax=40), rtol=1e-13)
    fine = fp.steady_state(fp.FokkerPlanckOperator(m, lmax=56), rtol=1e-13)
    assert r.counters["refinement_steps"] >= 1
    x = np.zeros(fine.coefficients.size)
    x[SpectralLayout(56).restriction(40)] = r.coefficients
    true = np.linalg.norm(x - fine.coefficients) / np.linalg.norm(fine.coefficients)
    assert true <= r.counters["error_estimate"] <= 10 * max(true, 1e-14)


def test_long_double_entries_are_the_double_ones_to_round_off():
    """block_entries in long double computes the same matrix (to double round-off), in long double."""
    op = fp.FokkerPlanckOperator(magnet_model(5.0), lmax=12)
    order = np.arange(op.size)
    r, c, v = op.block_entries(order)
    rl, cl, vl = op.block_entries(order, dtype=np.longdouble)
    assert vl.dtype == np.longdouble and op.extended_precision_entries
    A = sp.csr_matrix((v, (r, c)), shape=(op.size,) * 2).toarray()
    B = sp.csr_matrix((vl.astype(float), (rl, cl)), shape=(op.size,) * 2).toarray()
    assert np.max(np.abs(A - B)) <= 64 * np.finfo(float).eps * np.max(np.abs(A))
