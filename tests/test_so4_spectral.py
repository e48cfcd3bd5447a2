"""The spectral Fokker–Planck solver of the SO(4) rigid body on S² × S² (product basis, Kronecker operator, solvers).

Tolerances: identities of exact matrices hold to round-off (a few ε times the matrix norm); the
Gibbs law is annihilated to the size of its own truncation (spectral tail) plus round-off; the
steady state matches the Gibbs law to the solver tolerance once resolved.
"""

import math

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp

from fokker_planck.errors import InvalidParameterError, InvalidTypeError, SolverError
from fokker_planck.systems.model import Dissipation
from fokker_planck.spectral.sphere.operator import rotation_generators
from fokker_planck.geometry.product_harmonics import ProductBasis
from fokker_planck.systems.so4 import SO4Hamiltonian, SO4Model, SO4Noise, so4_rigid_body
from fokker_planck.spectral.sphere_pair.operator import SO4Operator, gibbs_coefficients, omega_polynomial
from fokker_planck.spectral.sphere_pair.solver import so4_evolve, so4_relaxation_spectrum, so4_steady_state

RNG = np.random.default_rng(20261218)
MOMENTS = [1.0, 1.5, 2.5, 4.0]  # distinct λ's: h couples Π₊ and Π₋


def casimir_model(theta=0.5, sigma=0.7, radii=(1.5, 1.0)):
    return SO4Model(hamiltonian=so4_rigid_body(MOMENTS), noise=SO4Noise.isotropic(sigma), dissipation=Dissipation(theta=theta), radii=radii)


def matched_model(theta=0.6, radii=(1.2, 0.9)):
    vecs = np.eye(6) * np.array([0.9, 0.5, 0.7, 0.4, 0.8, 0.6]) + 0.2 * RNG.normal(size=(6, 6))  # anisotropic, generating
    return SO4Model(hamiltonian=so4_rigid_body(MOMENTS), noise=SO4Noise(vectors=vecs),
                    dissipation=Dissipation(theta=theta, form="noise-matched"), radii=radii)


def on_orbit(N, radii):
    Y = RNG.normal(size=(N, 6))
    Y[:, :3] *= radii[0] / np.linalg.norm(Y[:, :3], axis=1)[:, None]
    Y[:, 3:] *= radii[1] / np.linalg.norm(Y[:, 3:], axis=1)[:, None]
    return Y


# -- the product basis ------------------------------------------------------------------------
def test_product_basis_mass_marginals_evaluation():
    pb = ProductBasis(lmax=4, radii=(1.3, 0.7))
    u = pb.uniform()
    assert math.isclose(pb.mass(u), 1.0, rel_tol=1e-14)
    Y = on_orbit(7, pb.radii)
    assert np.allclose(pb.evaluate(u, Y), 1 / (16 * math.pi**2 * (1.3 * 0.7) ** 2), rtol=1e-13)
    x = RNG.normal(size=pb.size)
    f = pb.grid_values(x)
    (wp, wm) = pb.grid_weights()
    assert math.isclose(np.einsum("ij,ijkl,kl->", wp, f, wm), pb.mass(x), rel_tol=1e-12, abs_tol=1e-12)
    assert math.isclose(math.sqrt(np.einsum("ij,ijkl,kl->", wp, f**2, wm)), pb.l2_norm(x), rel_tol=1e-12)
    assert np.allclose(pb.project(f), x, atol=1e-12)
    # marginal on S²₊: ∫ P dA₋ on the grid equals the SphereBasis field of the marginal coefficients
    mp, mm = pb.marginals(x)
    assert np.allclose(np.einsum("ijkl,kl->ij", f, wm), pb.spheres[0].grid_values(mp), atol=1e-12)
    assert np.allclose(np.einsum("ij,ijkl->kl", wp, f), pb.spheres[1].grid_values(mm), atol=1e-12)
    assert math.isclose(pb.spheres[0].mass(mp), pb.mass(x), rel_tol=1e-12, abs_tol=1e-13)
    # pointwise evaluation equals the grid values at the grid nodes
    Pp, Pm = pb.grid_points()
    Yg = np.concatenate([Pp[3, 5], Pm[7, 2]])[None, :]
    assert np.isclose(pb.evaluate(x, Yg)[0], f[3, 5, 7, 2], rtol=1e-12)
    with pytest.raises(InvalidTypeError):
        pb.mass(np.zeros(5))
    with pytest.raises(InvalidTypeError):
        pb.evaluate(x, np.zeros((3, 5)))
    with pytest.raises(InvalidParameterError):
        ProductBasis(lmax=4, radii=(1.0, -1.0))


def test_tails_per_sphere():
    pb = ProductBasis(lmax=6)
    X = np.zeros((pb.n, pb.n))
    X[pb.spheres[0].index(6, 2), 0] = 1.0
    X[0, 0] = 1.0
    tp, tm = pb.tails(X.ravel())
    assert math.isclose(tp, 1 / math.sqrt(2)) and tm == 0.0


# -- the operator: analytic identities ---------------------------------------------------------
def test_omega_polynomial_is_the_models_omega():
    for m in (casimir_model(), matched_model(), SO4Model(hamiltonian=SO4Hamiltonian(matrix=np.diag(np.arange(1.0, 7.0)), field=RNG.normal(size=6)),
                                                         noise=SO4Noise(vectors=RNG.normal(size=(3, 6))), dissipation=Dissipation(theta=0.3))):
        c, C, Q = omega_polynomial(m)
        Y = RNG.normal(size=(30, 6))
        assert np.allclose(c + Y @ C.T + np.einsum("abc,nb,nc->na", Q, Y, Y), m.omega(Y), atol=1e-13)


def test_product_generators_commutators_and_casimirs():
    L = 4
    n = (L + 1) ** 2
    I = sp.identity(n)
    gens = rotation_generators(L)
    Lp = [sp.kron(g, I).tocsr() for g in gens]
    Lm = [sp.kron(I, g).tocsr() for g in gens]
    # L_j f = (e_j × Π)·∇f: as derivations [L₁, L₂] = -L₃ (the vector fields' bracket is e₃ × Π with a sign)
    s = -1.0
    for G in (Lp, Lm):
        for a, b, c in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
            assert abs(G[a] @ G[b] - G[b] @ G[a] - s * G[c]).max() < 1e-12  # one sign for the cyclic triple
    for a in range(3):
        for b in range(3):
            assert abs(Lp[a] @ Lm[b] - Lm[b] @ Lp[a]).max() < 1e-13
    lb = ProductBasis(lmax=L).l
    for G, deg in ((Lp, np.repeat(lb, n)), (Lm, np.tile(lb, n))):
        C = (G[0] @ G[0] + G[1] @ G[1] + G[2] @ G[2]).toarray()
        assert np.allclose(C, -np.diag(deg * (deg + 1.0)), atol=1e-11)


@pytest.mark.parametrize("make", [casimir_model, matched_model])
def test_apply_equals_matrix_and_mass_row_vanishes(make):
    op = SO4Operator(make(), lmax=5)
    x = RNG.normal(size=op.size)
    A = op.matrix
    assert np.allclose(op.apply(x), A @ x, rtol=0, atol=1e-13 * np.abs(A @ x).max())
    assert abs(A[0]).max() == 0.0  # 𝓛ᵀ1 = 0: mass conserved exactly
    # nested Galerkin matrices: the restriction of lmax + 2 is lmax's matrix
    big = op.extended(2)
    idx = big.basis.restriction(op.lmax)
    assert abs(big.matrix[idx][:, idx] - A).max() < 1e-12 * abs(A).max()
    with pytest.raises(InvalidTypeError):
        op.apply(np.zeros(7))


@pytest.mark.parametrize("make", [casimir_model, matched_model])
def test_gibbs_law_is_annihilated(make):
    """𝓛 P_Gibbs = 0 for the Casimir form with isotropic noise and for the noise-matched form (β = model.gibbs_beta)."""
    m = make()
    assert m.gibbs_beta is not None and m.gibbs_beta > 0
    prev = None
    for L in (4, 8, 10):
        op = SO4Operator(m, lmax=L)
        xg = gibbs_coefficients(m, L)
        r = np.linalg.norm(op.apply(xg)) / np.linalg.norm(xg)
        if prev is not None:
            assert r < 0.05 * prev or r < 1e-11  # spectral decay of the truncation residual
        prev = r
    assert r < 1e-9
    # a wrong β is not annihilated
    op = SO4Operator(m, lmax=10)
    xw = gibbs_coefficients(m, 10, beta=1.1 * m.gibbs_beta)
    assert np.linalg.norm(op.apply(xw)) / np.linalg.norm(xw) > 1e-4


def test_memory_refusal_and_bad_input():
    with pytest.raises(InvalidParameterError, match="memory"):
        SO4Operator(casimir_model(), lmax=300)
    with pytest.raises(InvalidTypeError):
        SO4Operator("model", lmax=4)
    with pytest.raises(InvalidParameterError):
        SO4Operator(casimir_model(), lmax=1)
    with pytest.raises(InvalidTypeError):
        SO4Operator(casimir_model(), lmax=4.0)
    op = SO4Operator(casimir_model(), lmax=4)
    with pytest.raises(InvalidParameterError):
        so4_steady_state(op, tol=-1.0)
    with pytest.raises(InvalidTypeError):
        so4_steady_state("op")
    with pytest.raises(InvalidParameterError):
        so4_relaxation_spectrum(op, k=0)
    with pytest.raises(InvalidParameterError):
        so4_evolve(op, op.basis.uniform(), t_final=1.0, dt=-0.1)
    with pytest.raises(InvalidTypeError):
        so4_evolve(op, np.zeros(3), t_final=1.0, dt=0.1)


# -- steady state -------------------------------------------------------------------------------
def test_steady_state_converges_exponentially_to_gibbs():
    m = casimir_model(theta=0.6, sigma=0.8, radii=(3.0, 2.4))  # β = 1.875
    Ls, errs = [4, 6, 8, 10], []
    for L in Ls:
        r = so4_steady_state(SO4Operator(m, lmax=L), tol=1e-10, truncation=False)
        assert math.isclose(r.mass, 1.0, rel_tol=1e-12)
        errs.append(r.l2_error_vs_exact)
        assert not r.converged  # under-resolved at these degrees, and says so
        assert "tail" in r.message
    slope, _ = np.polyfit(Ls, np.log(errs), 1)
    assert slope < -1.5  # a factor > 4.5 per degree: exponential, not algebraic convergence
    assert np.all(np.diff(np.log(errs)) < -2.0)


def test_steady_state_verdict_tests_its_error_not_the_size_of_its_top_degrees():
    """At lmax 8 the Gibbs law's top four degrees carry 4e-5 of its norm while the steady state is right
    to ~4e-9 (its truncation error, from the solve at lmax 10, says so): at tol 1e-6 it is converged
    (it was not, on the tail); at tol 1e-10 it is not, on that estimate."""
    op = SO4Operator(casimir_model(sigma=0.5, theta=0.5), lmax=8)
    r = so4_steady_state(op, tol=1e-6)
    assert max(r.tails) > 10 * 1e-6 and r.converged, r.message
    assert r.error_vs_exact <= 1e-6 and r.truncation_error >= 0.5 * r.l2_error_vs_exact  # (both L² relative)
    fine = so4_steady_state(op, tol=1e-10)
    assert not fine.converged and "truncation error" in fine.message


@pytest.mark.parametrize("make", [casimir_model, matched_model])
def test_steady_state_is_the_gibbs_law(make):
    m = make()
    r = so4_steady_state(SO4Operator(m, lmax=12), tol=1e-9)
    assert r.converged, r.message
    assert r.residual <= 1e-9 and max(r.tails) <= 1e-9 and r.truncation_error <= 1e-9
    assert r.error_vs_exact < 1e-9 and r.l2_error_vs_exact < 1e-9
    assert r.counters["gmres_iterations"] < 40


def test_uniform_for_theta_zero():
    m = SO4Model(hamiltonian=so4_rigid_body(MOMENTS), noise=SO4Noise(vectors=RNG.normal(size=(4, 6))), radii=(1.1, 0.6))
    assert m.gibbs_beta == 0.0 and m.noise.lie_algebra_dimension == 6
    op = SO4Operator(m, lmax=6)
    r = so4_steady_state(op, tol=1e-10)
    assert r.converged, r.message
    assert np.allclose(r.coefficients, op.basis.uniform(), rtol=0, atol=1e-11 * op.basis.uniform()[0])
    assert r.error_vs_exact < 1e-10


def test_degenerate_noise_is_detected():
    """Noise on Π₁ only rotates both spheres alike: n₊·n₋ is conserved; with h of equal moments there is no drift."""
    noise = SO4Noise(vectors=np.hstack([np.eye(3), np.zeros((3, 3))]))
    assert noise.lie_algebra_dimension == 3
    m = SO4Model(hamiltonian=so4_rigid_body([1.0, 1.0, 1.0, 1.0]), noise=noise)
    op = SO4Operator(m, lmax=4)
    # the conserved quantity n₊·n₋ (degree 1 ⊗ 1) is an exact left null vector of 𝓛
    f = np.zeros((op.n, op.n))
    for j, (l, mm, part) in enumerate(((1, 1, 0), (1, 1, 1), (1, 0, 0))):
        i = op.basis.spheres[0].index(l, mm, part)
        f[i, i] = 1.0
    assert np.abs(op.matrix.T @ f.ravel()).max() < 1e-12
    with pytest.raises(SolverError, match="not unique"):
        so4_steady_state(op)
    with pytest.raises(SolverError, match="not unique"):
        so4_relaxation_spectrum(op, k=2)


# -- spectrum -----------------------------------------------------------------------------------
def test_spectrum_closed_form_theta_zero_linear_h():
    """θ = 0, isotropic noise (split covariance κ𝟙), h = b·Π: 𝓛 = Σ_s g_s·L^s + ½κ(Δ₊ + Δ₋) with g = Ω± constant, so
    λ = -½κ(l₊(l₊+1) + l₋(l₋+1)) + i(m₊|g₊| + m₋|g₋|); the slowest six have Re λ = -κ and Im λ ∈ {0, 0, ±|g₊|, ±|g₋|}."""
    b = np.array([0.2, -0.1, 0.25, 0.05, 0.3, -0.1])
    sigma = 0.5
    m = SO4Model(hamiltonian=SO4Hamiltonian(matrix=np.zeros((6, 6)), field=b), noise=SO4Noise.isotropic(sigma), radii=(1.0, 1.3))
    kappa = 2 * sigma**2
    G, g = m.hamiltonian.split_form
    gp, gm = np.linalg.norm(g[:3]), np.linalg.norm(g[3:])
    res = so4_relaxation_spectrum(SO4Operator(m, lmax=6), k=6, tol=1e-8)
    assert res.converged, res.message
    assert np.allclose(res.eigenvalues.real, -kappa, atol=1e-9)
    assert np.allclose(np.sort(res.eigenvalues.imag), np.sort([0, 0, gp, -gp, gm, -gm]), atol=1e-9)
    assert np.all(res.residuals < 1e-10)


def test_spectrum_matches_dense_eigenvalues():
    """The Galerkin eigenvalues at lmax 4 (dense LAPACK for reference); their eigenvectors are not resolved there, which is reported."""
    m = casimir_model()
    op = SO4Operator(m, lmax=4)
    res = so4_relaxation_spectrum(op, k=4, tol=1e-8, coarse_lmax=3)
    dense = sla.eigvals(op.matrix.toarray()[1:, 1:])
    dense = dense[np.lexsort((dense.imag, -dense.real))][:4]
    assert np.allclose(res.eigenvalues, dense, atol=1e-8 * np.abs(dense).max())
    assert np.all(res.residuals < 1e-10)
    assert not res.converged and "estimated relative error" in res.message and np.max(res.tails) > 1e-4


# -- time evolution -----------------------------------------------------------------------------
def test_evolution_third_order_and_to_the_steady_state():
    m = casimir_model(theta=0.5, sigma=0.6, radii=(1.2, 1.0))
    op = SO4Operator(m, lmax=4)
    pb = op.basis
    # initial law: a smooth bump (coefficients of exp(κ₀ n₊·e₃) exp(κ₀ n₋·e₁)), mass 1
    x0 = pb.project_function(lambda Y: np.exp(2.0 * Y[..., 2] / 1.2 + 1.5 * Y[..., 3]))
    x0 /= pb.mass(x0)
    A = op.matrix.toarray()
    t = 0.6
    exact = sla.expm(t * A) @ x0
    errs = []
    for dt in (0.1, 0.05, 0.025):
        r = so4_evolve(op, x0, t_final=t, dt=dt)
        assert r.converged
        assert np.allclose(r.masses, 1.0, atol=1e-10)
        errs.append(np.linalg.norm(r.coefficients[-1] - exact) / np.linalg.norm(exact))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 2.6), (errs, orders)  # declared order 3
    # to the steady state: exp(t𝓛) x0 → P∞ at the slowest rate
    ss = so4_steady_state(op, tol=1e-8, truncation=False)
    r = so4_evolve(op, x0, t_final=40.0, dt=0.5, save_every=80)
    assert np.linalg.norm(r.coefficients[-1] - ss.coefficients) < 1e-8 * np.linalg.norm(ss.coefficients)
