"""The SO(4) rigid body's sampler kernels (fokker_planck.sampling.kernels.so4): coefficients, the step
against a plain numpy reference, the radii over 10⁶ steps, invariant laws and weak orders.

Monte Carlo checks are hypothesis tests: each particle's time average is one independent
draw, so the spread of those averages across particles is the standard error of their
mean with the autocorrelation along the paths included; seeds come from
FOKKER_PLANCK_SEED when set (tests/conftest.py).  Exact expectations under the Gibbs law
exp(-βh)/Z on S²_{r₊} × S²_{r₋} are product Gauss quadratures (:func:`gibbs_expectation`).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from scipy.linalg import expm

from fokker_planck.errors import InvalidTypeError
from fokker_planck.systems.model import Dissipation
from fokker_planck.systems.so4 import SO4Hamiltonian, SO4Model, SO4Noise, so4_rigid_body

from .conftest import mc_seed

#: two-sided significance of each Monte Carlo check (a false alarm in 1e4 runs)
ALPHA = 1e-4
#: the rigid body of the statistics tests: β = 2θ/σ² = 8 makes ⟨n₊·n₋⟩ = -0.24 (0 when uniform)
LAMBDA = (0.5, 1.0, 2.0, 4.0)
RADII = (1.5, 1.0)
#: stationary biases of (⟨n₊·n₋⟩, ⟨h⟩) for the Gibbs model below, measured by
#: validation/bench_so4_sampler.py (Lie–Trotter ≈ (0.13, 0.019) dt, Strang ≈ -(0.015, 0.0035) dt²),
#: doubled: (C, p) of the allowance C dt^p of the one-dt tests
BIAS_BOUND = {"lie_trotter": (np.array([0.26, 0.04]), 1), "strang": (np.array([0.03, 0.007]), 2)}


def gibbs_model(theta: float = 1.0) -> SO4Model:
    """Casimir form, isotropic σ = 0.5 (split covariance κ = 0.5): Gibbs with β = 4θ/κ = 8θ."""
    return SO4Model(hamiltonian=so4_rigid_body(LAMBDA), noise=SO4Noise.isotropic(0.5), dissipation=Dissipation(theta), radii=RADII)


def uniform_model() -> SO4Model:
    return SO4Model(hamiltonian=so4_rigid_body(LAMBDA), noise=SO4Noise.isotropic(0.5), radii=RADII)


def sphere_grid(n: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre in cos θ (n nodes) × 2n uniform φ on S²_r: points (2n², 3), area weights (2n²,)."""
    x, w = np.polynomial.legendre.leggauss(n)
    phi = np.pi * np.arange(2 * n) / n
    s = np.sqrt(1.0 - x * x)
    pts = radius * np.stack([np.outer(s, np.cos(phi)), np.outer(s, np.sin(phi)), np.outer(x, np.ones(2 * n))], axis=-1)
    return pts.reshape(-1, 3), np.outer(w * radius * radius, np.full(2 * n, np.pi / n)).ravel()


def gibbs_expectation(model: SO4Model, beta: float, features, n: int = 16) -> np.ndarray:
    """E[features(Y)] (F,) under exp(-βh) dA₊ dA₋ / Z, by the product of :func:`sphere_grid` on both
    spheres ((2n²)² points; exact for polynomials of degree < 2n per sphere in cos θ, spectral
    for the entire exp(-βh))."""
    Pp, Wp = sphere_grid(n, model.radii[0])
    Pm, Wm = sphere_grid(n, model.radii[1])
    Y = np.concatenate([np.repeat(Pp, len(Pm), axis=0), np.tile(Pm, (len(Pp), 1))], axis=1)
    h = model.energy(Y)
    w = np.outer(Wp, Wm).ravel() * np.exp(-beta * (h - h.min()))
    return w @ np.asarray(features(Y)).reshape(len(Y), -1) / w.sum()


def features(model: SO4Model):
    """(n₊ (3), n₋ (3), n₊·n₋, h) at states (N, 6): the unit vectors n_s = Π_s / r_s, and
    h = ¼ Y·GY + ½ g·Y (since 2∂h/∂Y = GY + g, :meth:`SO4Hamiltonian.split_form`)."""
    rp, rm = model.radii
    G, g = model.hamiltonian.split_form

    def f(Y):
        npl, nmi = Y[:, :3] / rp, Y[:, 3:] / rm
        h = 0.25 * np.sum((Y @ G) * Y, axis=1) + 0.5 * (Y @ g)
        return np.column_stack([npl, nmi, np.sum(npl * nmi, axis=1), h])

    return f


def uniform_states(rng: np.random.Generator, n: int, radii) -> np.ndarray:
    x = rng.standard_normal((n, 6))
    x[:, :3] *= radii[0] / np.linalg.norm(x[:, :3], axis=1, keepdims=True)
    x[:, 3:] *= radii[1] / np.linalg.norm(x[:, 3:], axis=1, keepdims=True)
    return x


def time_averages(model: SO4Model, scheme: str, *, dt: float, Y0: np.ndarray, t_burn: float, t_avg: float, seed: int,
                  feats, every: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Run ``scheme`` ("lie_trotter" or "strang") from Y0 (N, 6) for t_burn, then average
    feats(Y) every ``every`` steps over t_avg: (mean (F,), its standard error (F,)) across particles."""
    from fokker_planck.sampling.kernels import so4 as K

    kernel = getattr(K, f"so4_{scheme}")
    args = K.so4_kernel_args(model)
    rng = np.random.Generator(np.random.SFC64(np.random.SeedSequence(seed)))
    Y = np.array(Y0, dtype=float, order="C", copy=True)
    kernel(Y, int(round(t_burn / dt)), dt, *args, rng)
    n_obs = int(round(t_avg / dt)) // every
    acc = 0.0
    for _ in range(n_obs):
        kernel(Y, every, dt, *args, rng)
        acc = acc + feats(Y)
    a = acc / n_obs
    return a.mean(axis=0), a.std(axis=0, ddof=1) / math.sqrt(len(a))


# -- coefficients ----------------------------------------------------------------------------
def test_kernel_omega_is_the_models():
    from fokker_planck.sampling.kernels import so4 as K

    rng = np.random.default_rng(3)
    A = rng.normal(size=(6, 6))
    h = SO4Hamiltonian(matrix=A + A.T, field=rng.normal(size=6))
    noise = SO4Noise(vectors=rng.normal(size=(4, 6)))
    Y = rng.normal(size=(200, 6)) * 2.0
    for hamiltonian in (h, so4_rigid_body(LAMBDA)):
        for diss in (Dissipation(), Dissipation(0.7), Dissipation(0.7, "noise-matched")):
            for casimir in ("C1", "C2"):
                m = SO4Model(hamiltonian=hamiltonian, noise=noise, dissipation=diss, radii=(2.0, 0.5), casimir=casimir)
                G, g, Km, sig = K.so4_kernel_args(m)
                assert np.array_equal(sig, m.noise.split_vectors)
                ref = m.omega(Y)
                assert np.max(np.abs(K.so4_omega(Y, G, g, Km) - ref)) <= 1e-13 * np.max(np.abs(ref))
    with pytest.raises(InvalidTypeError, match="SO4Model"):
        K.so4_kernel_args(object())


# -- the step against a plain reference --------------------------------------------------------
def _hat(v):
    """The matrices v̂ (..., 3, 3) of v × · for v (..., 3)."""
    z = np.zeros(v.shape[:-1])
    return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1), np.stack([v[..., 2], z, -v[..., 0]], -1),
                     np.stack([-v[..., 1], v[..., 0], z], -1)], -2)


def _cay(a):
    """Cayley maps (I - â/2)⁻¹ (I + â/2), a (N, 3) -> (N, 3, 3)."""
    return np.linalg.solve(np.eye(3) - 0.5 * _hat(a), np.eye(3) + 0.5 * _hat(a))


def _rot(Y, Rp, Rm):
    """Both spheres' rotations (N, 3, 3) applied to states Y (N, 6)."""
    return np.concatenate([np.einsum("nij,nj->ni", Rp, Y[:, :3]), np.einsum("nij,nj->ni", Rm, Y[:, 3:])], axis=1)


def reference_step(model: SO4Model, scheme: str, Y: np.ndarray, nsteps: int, dt: float, sig: np.ndarray, rng) -> np.ndarray:
    """The schemes of fokker_planck.sampling.kernels.so4 written plainly: SO4Model.omega, the Cayley maps by
    linear solves, the noise rotations by matrix exponentials (scipy), the random numbers drawn
    one at a time from ``rng`` in the order the kernels document (per particle: Lie–Trotter the k
    normals; Strang the order uniform, then the k normals).  ``sig`` (k, 6): split noise vectors."""
    k, N = len(sig), len(Y)
    Y = np.array(Y, dtype=float, copy=True)

    def drift(Y, h):  # explicit midpoint
        w = model.omega(Y)
        mid = _rot(Y, _cay(0.5 * h * w[:, :3]), _cay(0.5 * h * w[:, 3:]))
        w = model.omega(mid)
        return _rot(Y, _cay(h * w[:, :3]), _cay(h * w[:, 3:]))

    for _ in range(nsteps):
        if scheme == "lie_trotter":
            Z = np.array([[rng.standard_normal() for _ in range(k)] for _ in range(N)]) * math.sqrt(dt)
            w = model.omega(Y)
            Y = _rot(Y, _cay(dt * w[:, :3]), _cay(dt * w[:, 3:]))
            xi = Z @ sig
            Y = _rot(Y, expm(_hat(-xi[:, :3])), expm(_hat(-xi[:, 3:])))
        else:
            forward, Z = [], []
            for _ in range(N):
                forward.append(rng.random() < 0.5)
                Z.append([rng.standard_normal() * math.sqrt(dt) for _ in range(k)])
            forward, Z = np.array(forward), np.array(Z)
            Y = drift(Y, 0.5 * dt)
            for jj in range(k):
                s = np.where(forward[:, None], sig[jj], sig[k - 1 - jj]) * Z[:, jj, None]
                Y = _rot(Y, expm(_hat(-s[:, :3])), expm(_hat(-s[:, 3:])))
            Y = drift(Y, 0.5 * dt)
    return Y


@pytest.mark.parametrize("dt", [0.05, 1.0])  # at dt = 1 most angles take the exact fallback of the series
@pytest.mark.parametrize("scheme", ["lie_trotter", "strang"])
def test_kernels_are_the_reference_step(scheme, dt):
    from fokker_planck.sampling.kernels import so4 as K
    from fokker_planck.sampling.kernels.rotations import LANES

    n, steps = LANES + 37, 2  # a full block and a partial one
    # (e₁, e₁) in (Π₁, Π₂) splits to (2e₁, 0): a noise vector that leaves Π₋ alone
    noise = SO4Noise(vectors=[[0.8, 0, 0, 0, 0.3, 0], [0, 0.4, 0, 0, 0, 0.5], [0.3, 0, 0, 0.3, 0, 0]])
    m = SO4Model(hamiltonian=so4_rigid_body(LAMBDA), noise=noise, dissipation=Dissipation(0.6, "noise-matched"), radii=RADII)
    G, g, Km, sig = K.so4_kernel_args(m)
    sig = np.ascontiguousarray(np.vstack([sig, np.zeros(6)]))  # and a zero noise vector
    Y0 = uniform_states(np.random.default_rng(4), n, RADII)
    Y = Y0.copy()
    getattr(K, f"so4_{scheme}")(Y, steps, dt, G, g, Km, sig, np.random.Generator(np.random.SFC64(7)))
    ref = reference_step(m, scheme, Y0, steps, dt, sig, np.random.Generator(np.random.SFC64(7)))
    assert np.max(np.abs(Y - ref)) < 1e-13 * max(RADII)
    # chunked steps draw the same numbers: the result is the same to the bit
    Y2 = Y0.copy()
    rng = np.random.Generator(np.random.SFC64(7))
    for _ in range(steps):
        getattr(K, f"so4_{scheme}")(Y2, 1, dt, G, g, Km, sig, rng)
    assert np.array_equal(Y, Y2)


@pytest.mark.parametrize("scheme", ["lie_trotter", "strang"])
def test_radii_are_kept_over_a_million_steps(scheme):
    from fokker_planck.sampling.kernels import so4 as K

    noise = SO4Noise(vectors=[[0.8, 0, 0, 0, 0.3, 0], [0, 0.4, 0, 0, 0, 0.5], [0.3, 0, 0.2, 0.3, 0, 0]])
    m = SO4Model(hamiltonian=so4_rigid_body(LAMBDA), noise=noise, dissipation=Dissipation(0.5), radii=(1.7, 0.6))
    Y = uniform_states(np.random.default_rng(0), 8, m.radii)
    getattr(K, f"so4_{scheme}")(Y, 10**6, 0.01, *K.so4_kernel_args(m), np.random.Generator(np.random.SFC64(1)))
    rp, rm = m.casimirs(Y)
    # round-off accumulates like a random walk: ~ sqrt(1e6) · 1e-16 per unit radius
    assert np.max(np.abs(rp / 1.7 - 1)) < 1e-11 and np.max(np.abs(rm / 0.6 - 1)) < 1e-11


# -- invariant laws ---------------------------------------------------------------------------
@pytest.mark.parametrize("scheme", ["lie_trotter", "strang"])
def test_uniform_law_for_theta_zero(scheme):
    """θ = 0, isotropic (generating) noise: ⟨n₊⟩ = ⟨n₋⟩ = 0 and ⟨n₊·n₋⟩ = 0, from all particles
    started at one point (n₊ = e₃, n₋ = e₁); z-tests, Bonferroni over the 7 moments."""
    m = uniform_model()
    N = 16384
    Y0 = np.tile([0, 0, RADII[0], RADII[1], 0, 0], (N, 1)).astype(float)
    mu, se = time_averages(m, scheme, dt=0.1, Y0=Y0, t_burn=20.0, t_avg=20.0, seed=mc_seed(21), feats=features(m), every=5)
    z = mu[:7] / se[:7]
    assert np.all(np.abs(z) < stats.norm.isf(ALPHA / 14)), z


@pytest.mark.parametrize("scheme,dt", [("lie_trotter", 0.05), ("strang", 0.1)])
def test_gibbs_law_for_the_casimir_form(scheme, dt):
    """Casimir form, isotropic noise: ⟨h⟩ and ⟨n₊·n₋⟩ against the exact Gibbs values (β = 8),
    within the z-test's standard errors (ALPHA over 2 moments) plus the scheme's bias bound C dt^p
    (BIAS_BOUND: the measured constants doubled)."""
    m = gibbs_model()
    assert m.gibbs_beta == pytest.approx(8.0)
    f = features(m)
    exact = gibbs_expectation(m, m.gibbs_beta, f)
    assert np.allclose(exact, gibbs_expectation(m, m.gibbs_beta, f, n=20), rtol=0, atol=1e-13)  # quadrature converged
    Y = uniform_states(np.random.default_rng(0), 5, RADII)
    assert np.allclose(f(Y)[:, 7], m.energy(Y), rtol=1e-14, atol=0)
    assert exact[6] < -0.2  # far from the uniform law's 0
    N = 8192 if scheme == "lie_trotter" else 32768  # Lie–Trotter's allowance is its bias bound, not the noise
    Y0 = uniform_states(np.random.default_rng(mc_seed(5)), N, RADII)
    mu, se = time_averages(m, scheme, dt=dt, Y0=Y0, t_burn=10.0, t_avg=30.0, seed=mc_seed(22), feats=f, every=max(1, round(0.5 / dt)))
    C, p = BIAS_BOUND[scheme]
    zc = stats.norm.isf(ALPHA / 4)
    bound = C * dt**p
    d = np.abs(mu[6:] - exact[6:])
    assert np.all(d < zc * se[6:] + bound), (mu[6:], exact[6:], se[6:], bound)


# -- weak orders ------------------------------------------------------------------------------
def fitted_order(dts, bias, se) -> tuple[float, float]:
    """Weighted least-squares slope of log|bias| against log dt, with its standard error from
    the CLT errors (σ(log|b|) = se/|b|)."""
    x, yv, s = np.log(dts), np.log(np.abs(bias)), np.asarray(se) / np.abs(bias)
    w = 1.0 / s**2
    xb = np.sum(w * x) / np.sum(w)
    sxx = np.sum(w * (x - xb) ** 2)
    slope = np.sum(w * (x - xb) * (yv - np.sum(w * yv) / np.sum(w))) / sxx
    return float(slope), float(1.0 / math.sqrt(sxx))


def stationary_biases(scheme, dts, *, particles, t_avg, seed):
    """Bias of the stationary ⟨h⟩ (Gibbs model) at each dt, with its standard error."""
    m = gibbs_model()
    f = lambda Y: m.energy(Y)[:, None]  # noqa: E731
    exact = gibbs_expectation(m, m.gibbs_beta, f)[0]
    Y0 = uniform_states(np.random.default_rng(seed), particles, RADII)
    out = []
    for dt in dts:
        mu, se = time_averages(m, scheme, dt=dt, Y0=Y0, t_burn=10.0, t_avg=t_avg, seed=seed, feats=f, every=max(1, round(0.1 / dt)))
        out.append((float(mu[0] - exact), float(se[0])))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("scheme,dts", [("lie_trotter", [0.4, 0.2, 0.1]), ("strang", [0.8, 0.565685, 0.4])])
def test_weak_order_from_the_stationary_energy(scheme, dts):
    """log-log slope of the bias of ⟨h⟩ against dt: 1 (Lie–Trotter), 2 (Strang)."""
    order = {"lie_trotter": 1, "strang": 2}[scheme]
    res = stationary_biases(scheme, dts, particles=2**17, t_avg=40.0, seed=mc_seed(31))
    bias, se = np.array(res).T
    assert np.all(np.abs(bias / se) > 5), bias / se  # the bias is resolved, else the fit means nothing
    slope, spread = fitted_order(dts, bias, se)
    assert abs(slope - order) < 0.15 + 3 * spread, (slope, spread)


# -- the sampler's dispatch (fokker_planck.systems.registry) -------------------------------------------
@pytest.mark.parametrize("scheme", ["lie-trotter", "strang"])
def test_sample_runs_the_so4_kernels(scheme):
    """fp.sample on an SO4Model: stream 0's uniform start and steps are the kernel's, to the bit."""
    import fokker_planck as fp
    from fokker_planck.sampling.kernels import so4 as K

    m = gibbs_model()
    r = fp.sample(m, particles=300, dt=0.1, t_end=2.0, seed=9, scheme=scheme)
    rng = np.random.Generator(np.random.SFC64(np.random.SeedSequence(9, spawn_key=(0,))))
    Y = np.ascontiguousarray(m.orbit.uniform(rng, 300))
    getattr(K, f"so4_{scheme.replace('-', '_')}")(Y, 20, 0.1, *K.so4_kernel_args(m), rng)
    assert np.array_equal(r.final, Y)
