"""The discretised Fokker–Planck generator: matrix vs matrix-free, mass, equivariance."""

from __future__ import annotations

import numpy as np
import pytest

import fokker_planck as fp

ROUND_OFF = 1e-13


def _models():
    A = np.array([[1.0, 0.3, -0.2], [0.3, -1.0, 0.2], [-0.2, 0.2, 0.5]])
    quad = fp.QuadraticHamiltonian(matrix=A, field=[0.1, 0.4, -0.3])
    aniso = fp.Noise(vectors=[[0.8, 0.0, 0.0], [0.0, 0.3, 0.2], [0.1, 0.1, 0.6]])
    two = fp.Noise(vectors=[[0.8, 0.0, 0.1], [0.0, 0.5, 0.0]])
    return {
        "rigid-body casimir": fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(0.5)),
        "quadratic anisotropic casimir c=1.5": fp.Model(hamiltonian=quad, noise=aniso, dissipation=fp.Dissipation(0.3), radius=1.5),
        "quadratic two-vector noise-matched": fp.Model(hamiltonian=quad, noise=two, dissipation=fp.Dissipation(0.7, "noise-matched"), radius=0.8),
        "rigid-body no dissipation": fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=two),
    }


MODELS = _models()


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("lmax", [8, 24])
def test_matrix_equals_matrix_free(name, lmax, rng):
    op = fp.FokkerPlanckOperator(MODELS[name], lmax=lmax)
    x = rng.standard_normal(op.size)
    Gx = op.matrix @ x
    assert np.max(np.abs(op.apply(x) - Gx)) < ROUND_OFF * np.max(np.abs(Gx))


@pytest.mark.parametrize("name", sorted(MODELS))
def test_mass_row_is_exactly_zero(name, rng):
    op = fp.FokkerPlanckOperator(MODELS[name], lmax=12)
    assert abs(op.matrix[0]).sum() == 0.0
    x = rng.standard_normal(op.size)
    assert op.apply(x)[0] == 0.0  # matrix-free too, exactly


def test_omega_polynomial_matches_omega(rng):
    for model in MODELS.values():
        w0, W1, W2 = model.omega_polynomial()
        P = rng.standard_normal((20, 3))
        poly = w0 + P @ W1.T + np.einsum("jab,na,nb->nj", W2, P, P)
        assert np.max(np.abs(poly - model.omega(P))) < ROUND_OFF


def test_function_hamiltonian_assembles_like_quadratic(rng):
    """A user h with the same values as a quadratic one gives the same matrix (pseudo-spectral assembly)."""
    quad = MODELS["quadratic anisotropic casimir c=1.5"]
    h = quad.hamiltonian
    user = fp.FunctionHamiltonian(value_fn=h.value, gradient_fn=h.gradient, degree=2)
    m = fp.Model(hamiltonian=user, noise=quad.noise, dissipation=quad.dissipation, radius=quad.radius)
    a = fp.FokkerPlanckOperator(quad, lmax=10).matrix
    b = fp.FokkerPlanckOperator(m, lmax=10).matrix
    assert abs(a - b).max() < ROUND_OFF * abs(a).max()


def test_drift_is_divergence_free_without_dissipation():
    """Lie–Poisson transport alone leaves the uniform density invariant: 𝓛 1 = 0."""
    m = MODELS["rigid-body no dissipation"]
    op = fp.FokkerPlanckOperator(m, lmax=16)
    one = op.basis.constant(1.0)
    assert np.max(np.abs(op.drift_matrix @ one)) < ROUND_OFF


def _rotation(axis, angle):
    c, s = np.cos(angle), np.sin(angle)
    R = np.eye(3)
    i, j = [k for k in range(3) if k != axis]
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def test_steady_state_is_rotation_equivariant():
    """Rotating the model (h ∘ Rᵀ, σ_i → Rσ_i) rotates its steady state: P_R(RΠ) = P(Π)."""
    base = MODELS["quadratic anisotropic casimir c=1.5"]
    A, b = base.hamiltonian.quadratic_form()
    R = _rotation(0, 0.7) @ _rotation(2, -1.1)
    rot = fp.Model(
        hamiltonian=fp.QuadraticHamiltonian(matrix=R @ A @ R.T, field=R @ b),
        noise=fp.Noise(vectors=base.noise.vectors @ R.T),
        dissipation=base.dissipation,
        radius=base.radius,
    )
    p0 = fp.FokkerPlanckProblem(base, lmax=28)
    p1 = fp.FokkerPlanckProblem(rot, lmax=28)
    x0 = p0.steady_state().coefficients
    x1 = p1.steady_state().coefficients
    pts = fp.sphere_quadrature(n=12, radius=base.radius)[0]
    v0 = p0.density(x0, pts)
    v1 = p1.density(x1, pts @ R.T)
    # both are spectrally converged at lmax 28 (coefficients below 1e-12 of the largest)
    assert np.max(np.abs(v0 - v1)) < 1e-10 * np.max(np.abs(v0))


def test_isotropic_and_equivalent_anisotropic_diffusion_agree():
    """Noise vectors σ R (R orthogonal) give S = σ²𝟙: the same diffusion as the isotropic shortcut."""
    R = _rotation(1, 0.4) @ _rotation(0, 1.3)
    iso = fp.FokkerPlanckOperator(fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5)), lmax=10)
    vec = fp.FokkerPlanckOperator(fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise(vectors=0.5 * R)), lmax=10)
    l = iso.basis.l
    assert np.allclose(iso.diffusion_matrix.diagonal(), -0.125 * l * (l + 1), rtol=0, atol=ROUND_OFF)
    assert abs(iso.diffusion_matrix - vec.diffusion_matrix).max() < ROUND_OFF * 100


def test_rotation_rate_reproduces_the_stated_drift(rng):
    """ω × Π equals docs/maths.md §3's Π × ∇h + θ Π × (Π × ∇h) (Casimir) and Π × ∇h - θ D∇h (noise-matched)."""
    h = fp.QuadraticHamiltonian(matrix=[[1.0, 0.3, 0.0], [0.3, -0.5, 0.2], [0.0, 0.2, 0.8]], field=[0.1, -0.2, 0.3])
    noise = fp.Noise(vectors=[[0.8, 0.0, 0.1], [0.0, 0.5, 0.0]])
    P = rng.standard_normal((10, 3))
    g = h.gradient(P)
    cas = fp.Model(hamiltonian=h, noise=noise, dissipation=fp.Dissipation(0.7))
    assert np.max(np.abs(cas.drift(P) - (np.cross(P, g) + 0.7 * np.cross(P, np.cross(P, g))))) < ROUND_OFF
    nm = fp.Model(hamiltonian=h, noise=noise, dissipation=fp.Dissipation(0.7, "noise-matched"))
    a = np.cross(P[:, None, :], noise.vectors[None, :, :])  # a_i = Π × σ_i, (10, k, 3)
    D_grad = np.einsum("nia,nib,nb->na", a, a, g)
    assert np.max(np.abs(nm.drift(P) - (np.cross(P, g) - 0.7 * D_grad))) < ROUND_OFF
    # the energy decays along the Casimir drift: dh/dt = -θ|Π × ∇h|²
    assert np.max(np.abs(np.einsum("na,na->n", g, cas.drift(P)) + 0.7 * np.sum(np.cross(P, g) ** 2, axis=1))) < ROUND_OFF * 10


# -- a non-quadratic h: the couplings come from the model's symmetries, not from the fit's round-off ------------
def _quartic_models():
    from fokker_planck import magnets as mg

    kT = mg.BOLTZMANN * 300.0
    V = 3.0 * kT / 1e4  # a 3 kT cubic barrier with 1 kT of field

    def cubic(field_dir, k2=0.0):
        B = kT / (4.8e5 * V) * np.asarray(field_dir, dtype=float)
        m = mg.Magnet(anisotropy=mg.CubicAnisotropy(k1=1e4, k2=k2), volume=V, saturation_magnetisation=4.8e5,
                      temperature=300.0, damping=0.5, field=B)
        return mg.MagnetProblem(m, lmax=8).problem.model

    axial = fp.FunctionHamiltonian(value_fn=lambda P: -P[..., 2] ** 2 - 0.3 * P[..., 2] ** 4 + 0.2 * P[..., 2],
                                   gradient_fn=lambda P: np.stack([0 * P[..., 0], 0 * P[..., 1],
                                                                   -2 * P[..., 2] - 1.2 * P[..., 2] ** 3 + 0.2], axis=-1),
                                   degree=4)
    return {
        "cubic, field along e3 (4-fold about e3)": cubic((0.0, 0.0, 1.0)),
        "cubic with K2, field along e1": cubic((1.0, 0.0, 0.0), k2=3e3),
        "axial quartic h": fp.Model(hamiltonian=axial, noise=fp.Noise.isotropic(1.0), dissipation=fp.Dissipation(0.4)),
    }


QUARTIC = _quartic_models()


@pytest.mark.parametrize("name", sorted(QUARTIC))
@pytest.mark.parametrize("shift", [-np.inf, np.inf])
def test_general_drift_pattern_does_not_depend_on_an_ulp_of_the_fitting_grid(monkeypatch, name, shift):
    """ω of a non-quadratic h is fitted on a Gauss grid; moving every node by an ulp changes the fit's
    round-off, never which couplings the generator has (its symmetry sectors are read off them)."""
    from fokker_planck.geometry import harmonics as basis

    ref = fp.FokkerPlanckOperator(QUARTIC[name], lmax=10).matrix
    nodes = basis.gauss_legendre_nodes
    monkeypatch.setattr(basis, "gauss_legendre_nodes", lambda n: np.nextafter(nodes(n), shift))
    moved = fp.FokkerPlanckOperator(QUARTIC[name], lmax=10).matrix
    assert moved.nnz == ref.nnz
    assert np.array_equal(moved.indptr, ref.indptr) and np.array_equal(moved.indices, ref.indices)
    assert abs(moved - ref).max() <= 64 * np.finfo(float).eps * abs(ref).max()


def test_an_axial_quartic_h_couples_no_two_orders():
    G = fp.FokkerPlanckOperator(QUARTIC["axial quartic h"], lmax=10).matrix.tocoo()
    m = fp.SphereBasis(lmax=10).m
    assert np.array_equal(m[G.row], m[G.col]) and G.nnz > 0
