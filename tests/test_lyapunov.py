"""Lyapunov exponents of the sampler's schemes and the exact exponent sum (docs/maths.md §13).

Exact cases: the tangent map against finite differences of the one-step map; the base path
against the sampler's, to round-off; isometric dynamics (both exponents zero to round-off); the
deterministic limit at the stable equilibrium (the scheme's exponents equal log|eig| of its
own linearised one-step map, computed here in numpy, and converge to the real parts of the
SDE's linearised drift with the scheme's order); the Kubo body (I₁ = I₂, one noise vector
along e₃: exponents known for any noise strength); θ = 0.  Hypothesis tests: the sampler's sum
against the spectral prediction within 4 standard errors, a 5 % error of β rejected, the
Lie–Trotter bias of the sum of order 1 in dt.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import fokker_planck as fp
from fokker_planck.sampling.sde import STREAM_SIZE
from fokker_planck.errors import InvalidParameterError, InvalidTypeError
from fokker_planck.dynamics.lyapunov import (
    compare_exponent_sum,
    drift_divergence,
    exponent_sum_prediction,
    heavy_top_log_liouville_density,
    lyapunov_exponents,
    tangent_basis,
)
from fokker_planck.systems.laws import GibbsDensity
from fokker_planck.sampling.sde import so3_kernel_args

from .conftest import mc_seed

I123 = np.array([1.0, 2.0, 3.0])


def rigid(theta, sigma, inertia=I123, form="casimir"):
    noise = fp.Noise.isotropic(sigma) if np.ndim(sigma) == 0 else fp.Noise(np.atleast_2d(sigma))
    return fp.Model(hamiltonian=fp.rigid_body(inertia), noise=noise, dissipation=fp.Dissipation(theta, form))


# -- numpy references, independent of the kernels -------------------------------------------------
def cay(a, v):
    """(𝟙 - â/2)⁻¹(𝟙 + â/2) v by a linear solve."""
    ax = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.linalg.solve(np.eye(3) - 0.5 * ax, (np.eye(3) + 0.5 * ax) @ v)


def drift_map(model, Pi, dt, scheme):
    """The scheme's deterministic one-step map (noise zero) from Model.omega."""
    if scheme == "lie-trotter":
        return cay(dt * model.omega(Pi), Pi)
    h = 0.5 * dt
    for _ in range(2):
        m = cay(0.5 * h * model.omega(Pi), Pi)
        Pi = cay(h * model.omega(m), Pi)
    return Pi


def tangent_jacobian(f, Pi, eps=1e-6):
    """The derivative of a map of the sphere at a fixed point Pi, in a basis of the tangent plane (2, 2)."""
    E = tangent_basis(Pi[None])[0]
    J = np.empty((2, 2))
    for j in range(2):
        d = (f(Pi + eps * E[j]) - f(Pi - eps * E[j])) / (2 * eps)
        J[:, j] = E @ d
    return J


def fixed_point_exponents(model, Pi, dt, scheme):
    """log|eig| / dt of the scheme's linearised one-step map at the fixed point Pi, largest first."""
    J = tangent_jacobian(lambda x: drift_map(model, x, dt, scheme), Pi)
    return np.sort(np.log(np.abs(np.linalg.eigvals(J))))[::-1] / dt


def linearised_drift_real_parts(model, Pi):
    """Real parts of the eigenvalues of the SDE's drift linearised at the fixed point Pi (Model.drift)."""
    J = tangent_jacobian(model.drift, Pi)
    return np.sort(np.linalg.eigvals(J).real)[::-1]


# -- the tangent map ------------------------------------------------------------------------------
def one_step_derivative_error(system, scheme, X, V, dt, seed):
    """max |finite difference of the kernel's step along V - the kernel's tangent map of V| for states X
    (n, d) and directions V (n, d) (not tangent to the orbit: the maps are those of the ambient space).
    The three calls draw the same increments (same seed), and no Gram–Schmidt is done (every > 1)."""
    from fokker_planck.dynamics.lyapunov import _resolve_tangent_kernel
    from fokker_planck.systems.registry import system_kind

    kind = system_kind(system)
    kernel = _resolve_tangent_kernel(kind, scheme)
    args = kind.sampler_arguments(system)
    q = 2 if X.shape[1] == 3 else 4
    eps = 1e-6
    out = []
    for x in (X, X + eps * V, X - eps * V):
        x = x.copy()
        T = np.repeat(V[:, None, :], q, axis=1)
        kernel(x, T, np.zeros((X.shape[0], q)), 1, 0, 2, False, dt, *args, np.random.Generator(np.random.SFC64(seed)))
        out.append((x, T[:, 0]))
    # central differences: error O(eps²·|D³Φ|) + round-off O(1e-16/eps)
    return np.max(np.abs((out[1][0] - out[2][0]) / (2 * eps) - out[0][1]))


@pytest.mark.parametrize("form", ["casimir", "noise-matched"])
def test_tangent_map_is_the_derivative_of_the_step(form):
    A = np.array([[1.0, 0.2, 0.0], [0.2, 0.5, 0.1], [0.0, 0.1, 1 / 3]])
    model = fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=A, field=np.array([0.1, -0.2, 0.3])),
                     noise=fp.Noise(np.array([[0.5, 0.1, 0.0], [0.0, 0.3, 0.2], [1.5, 0.0, 0.0]])), dissipation=fp.Dissipation(0.7, form))
    rng = np.random.default_rng(1)
    P = fp.uniform_on_sphere(rng, 40)
    V = rng.standard_normal((40, 3))
    for scheme in ("lie-trotter", "strang"):  # dt = 0.3: noise angles 1.5·√0.3 ≈ 0.8, some beyond Strang's series (|θ| > 1)
        assert one_step_derivative_error(model, scheme, P, V, 0.3, seed=4) < 1e-8


def _same_path(a: np.ndarray, b: np.ndarray, steps: int) -> bool:
    """Two compiled kernels of one scheme, fed the same random numbers: the compiler may contract or
    reorder their sums differently (fast math, the CPU's vector width), so the paths agree to a
    round-off of at most 100 ulps a step, amplified by at most e³ over these short runs."""
    return float(np.max(np.abs(a - b))) <= 100 * np.finfo(float).eps * steps * math.exp(3.0) * max(1.0, float(np.max(np.abs(b))))


@pytest.mark.parametrize("scheme", ["lie-trotter", "strang"])
def test_base_path_is_the_samplers_to_round_off(scheme):
    model = rigid(0.5, 0.5)
    n = 4096 + 7  # two streams
    r = lyapunov_exponents(model, particles=n, dt=0.05, t_end=0.5, burn_in=0.1, seed=11, scheme=scheme,
                           reorthonormalise_every=3, keep_final=True)
    s = fp.sample(model, particles=n, dt=0.05, t_end=0.5, seed=11, scheme=scheme)
    assert _same_path(r.final, s.final, 10)


@pytest.mark.parametrize("scheme", ["lie-trotter", "strang"])
def test_chunking_does_not_change_a_bit_and_orthonormalisation_only_round_off(scheme):
    from fokker_planck.dynamics.lyapunov import _resolve_tangent_kernel
    from fokker_planck.systems.registry import system_kind

    model = rigid(0.5, 0.5)
    kernel = _resolve_tangent_kernel(system_kind(model), scheme)
    args = so3_kernel_args(model)
    X0 = fp.uniform_on_sphere(np.random.default_rng(2), 600)
    out = []
    for every, cuts in ((4, (40,)), (4, (8, 12, 20)), (1, (40,))):
        X, T, logs = X0.copy(), tangent_basis(X0), np.zeros((600, 2))
        rng = np.random.Generator(np.random.SFC64(5))
        step = 0
        for k, c in enumerate(cuts):
            kernel(X, T, logs, c, step, every, k == len(cuts) - 1, 0.05, *args, rng)
            step += c
        out.append((X, logs))
    assert np.array_equal(out[0][0], out[1][0]) and np.array_equal(out[0][1], out[1][1])
    assert np.array_equal(out[0][0], out[2][0])  # the base path does not see the tangent vectors
    assert np.max(np.abs(out[0][1] - out[2][1])) < 1e-12  # QR every step or every 4: the same products


def test_streams_split_and_combined_give_the_same_numbers():
    from fokker_planck.dynamics.lyapunov import combine_lyapunov_results

    model = rigid(0.5, 0.5)
    kw = dict(particles=2 * 4096 + 100, dt=0.1, t_end=2.0, burn_in=0.5, seed=5, keep_final=True)
    whole = lyapunov_exponents(model, **kw)
    parts = [lyapunov_exponents(model, **kw, streams=[2]), lyapunov_exponents(model, **kw, streams=[0, 1])]
    assert parts[0].per_particle.shape == (100, 2) and "streams 2" in parts[0].message
    both = combine_lyapunov_results(parts)
    assert both.streams == (0, 1, 2) == whole.streams
    assert np.array_equal(both.per_particle, whole.per_particle) and np.array_equal(both.final, whole.final)
    assert both.sum == whole.sum and np.array_equal(both.standard_errors, whole.standard_errors)
    with pytest.raises(InvalidParameterError, match="overlap"):
        combine_lyapunov_results([parts[1], parts[1]])
    with pytest.raises(InvalidParameterError, match="streams"):
        lyapunov_exponents(model, **kw, streams=[3])


def test_isometric_dynamics_have_zero_exponents_to_round_off():
    """h = b·Π and θ = 0: every step is a rigid rotation, so both exponents vanish per particle."""
    model = fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=np.zeros((3, 3)), field=np.array([0.3, -1.0, 0.5])),
                     noise=fp.Noise.isotropic(0.7))
    for scheme in ("lie-trotter", "strang"):
        r = lyapunov_exponents(model, particles=50, dt=0.05, t_end=20.0, burn_in=0.0, seed=1, scheme=scheme)
        assert np.max(np.abs(r.per_particle)) < 1e-13


# -- deterministic limit at the stable equilibrium ---------------------------------------------------
@pytest.mark.parametrize(("scheme", "dts", "order"), [("lie-trotter", (0.08, 0.04, 0.02), 1), ("strang", (0.4, 0.2, 0.1), 2)])
def test_stable_equilibrium_exponents_and_their_order(scheme, dts, order):
    """θ = 2 (real eigenvalues -0.461, -1.206 on the tangent plane at e₃), noise 1e-9, all at e₃."""
    model = rigid(2.0, 1e-9)
    e3 = np.array([0.0, 0.0, 1.0])
    exact = linearised_drift_real_parts(model, e3)
    assert np.allclose(exact, [(-10 + math.sqrt(20)) / 12, (-10 - math.sqrt(20)) / 12], atol=1e-8)  # docs/maths.md §13
    errors = []
    for dt in dts:
        r = lyapunov_exponents(model, particles=2, dt=dt, t_end=80.0, burn_in=40.0, seed=0, scheme=scheme, initial=np.tile(e3, (2, 1)))
        want = fixed_point_exponents(model, e3, dt, scheme)
        assert np.allclose(r.exponents, want, rtol=0, atol=1e-7)
        assert abs(r.sum - 2 * model.dissipation.theta * -5 / 12) < 3 * dt**order  # the trace -5θ/6
        errors.append(np.abs(want - exact))
    slopes = np.diff(np.log(errors), axis=0) / np.diff(np.log(dts))[:, None]
    assert np.all(np.abs(slopes - order) < 0.15)


# -- the Kubo body --------------------------------------------------------------------------------
def test_kubo_prolate_poles_attract_at_rate_theta_c2_kappa():
    """I = (1, 1, 2), σ = 0.8 e₃, θ = 1: Π₃ obeys a deterministic ODE to the poles, where both exponents
    are -θc²(1/I₁ - 1/I₃) = -0.5 for any noise strength (the noise rotates the tangent plane)."""
    model = rigid(1.0, [0.0, 0.0, 0.8], inertia=[1.0, 1.0, 2.0])
    for scheme, dt in (("lie-trotter", 0.02), ("strang", 0.1)):
        r = lyapunov_exponents(model, particles=64, dt=dt, t_end=100.0, burn_in=60.0, seed=3, scheme=scheme)
        want = fixed_point_exponents(model, np.array([0.0, 0.0, 1.0]), dt, scheme)
        assert np.allclose(want, want[0], atol=1e-9) and abs(want[0] + 0.5) < 2 * dt**2 + 0.1 * dt
        assert np.max(np.abs(r.per_particle - want)) < 1e-6


def test_kubo_oblate_equator_has_a_zero_exponent():
    """I = (2, 2, 1), σ = 0.8 e₃, θ = 1: the equator of minima attracts; along it the flow is an
    isometry (λ₁ = 0), across it the contraction is -θc²(1/I₃ - 1/I₁) = -0.5."""
    model = rigid(1.0, [0.0, 0.0, 0.8], inertia=[2.0, 2.0, 1.0])
    for scheme, dt in (("lie-trotter", 0.02), ("strang", 0.1)):
        r = lyapunov_exponents(model, particles=64, dt=dt, t_end=100.0, burn_in=60.0, seed=4, scheme=scheme)
        want = fixed_point_exponents(model, np.array([1.0, 0.0, 0.0]), dt, scheme)
        assert abs(want[0]) < 1e-8 and abs(want[1] + 0.5) < 2 * dt**2 + 0.1 * dt
        assert np.max(np.abs(r.per_particle - want)) < 1e-6


# -- θ = 0 ----------------------------------------------------------------------------------------
def test_theta_zero_sum_is_zero_for_the_sde_and_order_dt2_for_lie_trotter():
    """θ = 0: the SDE preserves area (Σλ = 0).  Lie–Trotter's drift step does not (log det = O(dt²) per
    step, of zero mean under the uniform law), so its sum is O(dt²) and ≤ 0 (no common invariant
    density of the random maps); Strang's is below its error bar."""
    model = rigid(0.0, 0.5)
    seed = mc_seed(21)
    lt = [lyapunov_exponents(model, particles=2000, dt=dt, t_end=100.0, burn_in=10.0, seed=seed, scheme="lie-trotter") for dt in (0.2, 0.1)]
    assert lt[0].sum + 4 * lt[0].sum_standard_error < 0  # about 14 standard errors below 0 at dt = 0.2
    ratio_se = math.hypot(lt[0].sum_standard_error / lt[0].sum, lt[1].sum_standard_error / lt[1].sum)
    assert abs(math.log2(lt[0].sum / lt[1].sum) - 2) < 4 * ratio_se / math.log(2)
    st = lyapunov_exponents(model, particles=2000, dt=0.2, t_end=100.0, burn_in=10.0, seed=seed, scheme="strang")
    assert abs(st.sum) < 4 * st.sum_standard_error + 1e-7
    assert st.exponents[0] > 20 * st.standard_errors[0]  # chaotic: the top exponent is positive


# -- the exponent sum -----------------------------------------------------------------------------
def test_drift_divergence_closed_forms():
    rng = np.random.default_rng(0)
    P = rng.standard_normal((50, 3))
    c = 1.7
    P *= c / np.linalg.norm(P, axis=1, keepdims=True)
    A = rng.standard_normal((3, 3))
    A = A + A.T
    b = rng.standard_normal(3)
    sig = rng.standard_normal((2, 3))
    h = fp.QuadraticHamiltonian(matrix=A, field=b)
    cas = fp.Model(hamiltonian=h, noise=fp.Noise(sig), dissipation=fp.Dissipation(0.8), radius=c)
    want = -0.8 * (c * c * np.trace(A) - 6 * h.value(P) + 4 * P @ b)
    assert np.allclose(drift_divergence(cas, P), want, rtol=1e-12, atol=1e-12)
    nm = fp.Model(hamiltonian=h, noise=fp.Noise(sig), dissipation=fp.Dissipation(0.8, "noise-matched"), radius=c)
    X = [np.array([[0, -s[2], s[1]], [s[2], 0, -s[0]], [-s[1], s[0], 0]]) for s in sig]
    M = sum(x @ (x @ A - A @ x) - (x @ A - A @ x) @ x for x in X)
    S = sig.T @ sig
    want = -0.8 * (0.5 * np.einsum("ni,ij,nj->n", P, M, P) + P @ ((S - np.trace(S) * np.eye(3)) @ b))
    assert np.allclose(drift_divergence(nm, P), want, rtol=1e-12, atol=1e-12)
    # and the surface divergence itself, by finite differences of the drift on the sphere
    F = cas.drift
    eps = 1e-5
    for p in P[:5]:
        E = tangent_basis(p[None])[0]
        div = sum(E[j] @ (F(p + eps * E[j]) - F(p - eps * E[j])) / (2 * eps) for j in range(2))
        assert abs(div - drift_divergence(cas, p)) < 1e-7


def test_prediction_matches_the_gibbs_law():
    model = rigid(1.0, 0.5)
    p = exponent_sum_prediction(model, lmax=32)
    g = GibbsDensity(hamiltonian=model.hamiltonian, beta=8.0, radius=1.0)
    Eh = float(g.expectation(model.hamiltonian.value))
    assert p.converged and p.error < 1e-9
    assert abs(p.mean_energy - Eh) < 1e-12
    assert abs(p.value + (np.sum(1 / I123) - 6 * Eh)) < 1e-12


@pytest.mark.parametrize(("theta", "sigma"), [(1.0, 0.5), (0.5, 1.0)])
def test_sampler_sum_agrees_with_the_solver_and_a_wrong_beta_is_rejected(theta, sigma):
    model = rigid(theta, sigma)
    pred = exponent_sum_prediction(model, lmax=32)
    r = lyapunov_exponents(model, particles=3000, dt=0.1, t_end=100.0, burn_in=10.0, seed=mc_seed(7), scheme="strang")
    cmp = compare_exponent_sum(r, pred)
    assert cmp.agrees, cmp.message
    if theta == 1.0:  # the β-off alternative moves the sum by 0.011 here: 11 standard errors
        wrong = GibbsDensity(hamiltonian=model.hamiltonian, beta=1.05 * 2 * theta / sigma**2, radius=1.0)
        Eh = float(wrong.expectation(model.hamiltonian.value))
        assert not compare_exponent_sum(r, -theta * (np.sum(1 / I123) - 6 * Eh)).agrees


@pytest.mark.slow
@pytest.mark.parametrize(("theta", "sigma"), [(0.5, 0.5), (1.5, 0.5), (0.3, 0.3), (1.0, 0.7), (0.5, 0.3), (1.0, 1.0)])
def test_sampler_sum_agrees_with_the_solver_on_more_points(theta, sigma):
    model = rigid(theta, sigma)
    r = lyapunov_exponents(model, particles=4000, dt=0.1, t_end=100.0, burn_in=10.0, seed=mc_seed(8), scheme="strang")
    cmp = compare_exponent_sum(r, exponent_sum_prediction(model, lmax=40))
    assert cmp.agrees, cmp.message


@pytest.mark.slow
@pytest.mark.parametrize("form", ["casimir", "noise-matched"])
def test_sampler_sum_agrees_with_the_solver_for_anisotropic_noise_and_a_field(form):
    """No Gibbs law here: the prediction is the spectral steady state's alone."""
    model = fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=np.diag(1 / I123), field=np.array([0.2, 0.0, -0.1])),
                     noise=fp.Noise(np.array([[0.6, 0.0, 0.1], [0.0, 0.3, 0.0], [0.0, 0.2, 0.4]])), dissipation=fp.Dissipation(0.8, form))
    r = lyapunov_exponents(model, particles=4000, dt=0.1, t_end=100.0, burn_in=10.0, seed=mc_seed(9), scheme="strang")
    cmp = compare_exponent_sum(r, exponent_sum_prediction(model, lmax=40))
    assert cmp.agrees, cmp.message


def test_lie_trotter_sum_bias_is_first_order():
    """|Σλ(dt) - Σλ_SDE| ∝ dt^p: the weighted log-log fit over dt = 0.2, 0.1, 0.05 gives p = 1 within 4 σ."""
    model = rigid(1.0, 0.5)
    exact = exponent_sum_prediction(model, lmax=32).value
    dts = np.array([0.2, 0.1, 0.05])
    bias, se = [], []
    for dt in dts:
        r = lyapunov_exponents(model, particles=3000, dt=dt, t_end=100.0, burn_in=10.0, seed=mc_seed(5), scheme="lie-trotter")
        bias.append(r.sum - exact)
        se.append(r.sum_standard_error)
    bias, se = np.array(bias), np.array(se)
    assert np.all(bias > 4 * se)  # the bias is resolved at every dt
    w = (bias / se) ** 2  # weights 1/Var(log|bias|)
    x, y = np.log(dts), np.log(bias)
    xm, ym = np.sum(w * x) / w.sum(), np.sum(w * y) / w.sum()
    slope = np.sum(w * (x - xm) * (y - ym)) / np.sum(w * (x - xm) ** 2)
    slope_se = 1 / math.sqrt(np.sum(w * (x - xm) ** 2))
    assert abs(slope - 1) < 4 * slope_se and slope_se < 0.3


# -- arguments ------------------------------------------------------------------------------------
def test_bad_arguments_are_refused():
    model = rigid(0.5, 0.5)
    kw = dict(particles=10, dt=0.1, t_end=1.0, burn_in=0.2, seed=0)
    with pytest.raises(InvalidParameterError, match="burn_in"):
        lyapunov_exponents(model, **{**kw, "burn_in": 1.0})
    with pytest.raises(InvalidParameterError, match="whole number"):
        lyapunov_exponents(model, **{**kw, "burn_in": 0.25})
    with pytest.raises(InvalidParameterError, match="scheme"):
        lyapunov_exponents(model, **kw, scheme="euler")
    with pytest.raises(InvalidParameterError, match="dt"):
        lyapunov_exponents(model, **{**kw, "dt": 5.0, "t_end": 10.0, "burn_in": 5.0})
    with pytest.raises(InvalidTypeError):
        lyapunov_exponents(object(), **kw)


# -- path by path: the sum against the time average of div b along the same paths ---------------------
class _PerParticleAverage(fp.TimeAverage):
    """A TimeAverage that keeps each particle's time average (one stream, one worker)."""

    def end_chunk(self) -> None:
        self.per_particle = self._chunk_sum[:, 0] / self._chunk_count
        super().end_chunk()

    def merge(self, other) -> None:
        self.per_particle = other.per_particle
        super().merge(other)


def _paired_difference(system, *, particles, dt, t_end, burn_in, seed, scheme, record_every):
    """Per particle, λ₁ + … + λ_q minus the time average of div_S b over [burn_in, t_end] on the same path
    (the sampler with the same seed draws the same path): for the SDE the two are equal path by path,
    since d log det = div b dt exactly."""
    from functools import partial

    r = lyapunov_exponents(system, particles=particles, dt=dt, t_end=t_end, burn_in=burn_in, seed=seed, scheme=scheme)
    assert particles <= STREAM_SIZE
    s = fp.sample(system, particles=particles, dt=dt, t_end=t_end, seed=seed, scheme=scheme, record_every=record_every,
                  snapshot_times=[burn_in], accumulators=[partial(_PerParticleAverage, partial(drift_divergence, system), t_start=burn_in)])
    d = r.per_particle.sum(axis=1) - s.accumulators[0].per_particle
    if isinstance(system, fp.HeavyTop):  # Euclidean against Liouville volume at both ends of the window (§13.4)
        f = heavy_top_log_liouville_density
        d -= (f(s.snapshots[burn_in]) - f(s.final)) / (r.t_end - r.burn_in)
    print(f"sum {r.sum:.5f} ± {r.sum_standard_error:.5f}; paired difference {d.mean():.2e} ± {d.std(ddof=1) / math.sqrt(particles):.1e}")
    return r, d


def _first_order(pairs, resolved=8.0):
    """(slope, its standard error) of log|d| against log dt from two (dt, differences) pairs, each mean
    at least ``resolved`` standard errors from 0."""
    (dt1, d1), (dt2, d2) = pairs
    m1, m2 = d1.mean(), d2.mean()
    s1, s2 = d1.std(ddof=1) / math.sqrt(d1.size), d2.std(ddof=1) / math.sqrt(d2.size)
    assert abs(m1) > resolved * s1 and abs(m2) > resolved * s2 and np.sign(m1) == np.sign(m2)  # the difference is resolved
    return math.log(m1 / m2) / math.log(dt1 / dt2), math.hypot(s1 / m1, s2 / m2) / math.log(dt1 / dt2)


def test_rigid_body_sum_equals_the_path_average_of_the_divergence():
    """Path by path, Lie–Trotter's log det growth differs from ∫ div b dt by O(dt) (measured -0.0066, -0.0034
    at dt = 0.1, 0.05 with errors 1e-4, 5e-5: slope 1 to 0.03); Strang's agrees within its error bar
    (the paired difference is about 300 times more precise than the sum itself)."""
    model = rigid(1.0, 0.5)
    seed = mc_seed(31)
    lt = [(dt, _paired_difference(model, particles=500, dt=dt, t_end=60.0, burn_in=10.0, seed=seed, scheme="lie-trotter", record_every=1)[1])
          for dt in (0.1, 0.05)]
    slope, se = _first_order(lt)
    assert abs(slope - 1) < 4 * se and se < 0.1
    r, d = _paired_difference(model, particles=500, dt=0.05, t_end=60.0, burn_in=10.0, seed=seed, scheme="strang", record_every=1)
    assert d.std() < 0.1 * r.sum_standard_error * math.sqrt(500)
    assert abs(d.mean()) < 4 * d.std(ddof=1) / math.sqrt(500)


@pytest.mark.parametrize("casimir", ["Pi.Gamma", pytest.param("Gamma^2", marks=pytest.mark.slow)])
def test_heavy_top_sum_equals_the_path_average_of_the_divergence(casimir):
    """Four exponents on the heavy top's orbit (the paper's θ = 0.2, σ = 0.5, I = (1, 2, 3), χ = e₃).  With
    the Liouville correction, the Lie–Trotter sum minus the path average of div b is O(dt) (measured
    0.00472 ± 0.00006, 0.00232 ± 0.00003 at dt = 0.01, 0.005 for Pi.Gamma)."""
    ht = fp.HeavyTop(inertia=I123, chi=[0.0, 0.0, 1.0], mg=1.0, sigma=0.5 * np.eye(3), theta=0.2, casimir=casimir)
    runs = [_paired_difference(ht, particles=400, dt=dt, t_end=40.0, burn_in=10.0, seed=mc_seed(32), scheme="lie-trotter", record_every=1)
            for dt in (0.01, 0.005)]
    assert all(r.exponents.shape == (4,) and np.all(np.diff(r.exponents) < 0) for r, _ in runs)
    slope, se = _first_order([(0.01, runs[0][1]), (0.005, runs[1][1])])
    assert abs(slope - 1) < 4 * se and se < 0.1


@pytest.mark.slow
@pytest.mark.parametrize("casimir", ["Pi.Gamma", "Gamma^2"])
def test_heavy_top_strang_sum_equals_the_path_average_of_the_divergence(casimir):
    """Strang's paired difference is second order: at dt = 0.01 below 1 % of Lie–Trotter's (measured 8e-7 and
    1.6e-6 against 0.0047 and 0.0028)."""
    ht = fp.HeavyTop(inertia=I123, chi=[0.0, 0.0, 1.0], mg=1.0, sigma=0.5 * np.eye(3), theta=0.2, casimir=casimir)
    kw = dict(particles=400, dt=0.01, t_end=40.0, burn_in=10.0, seed=mc_seed(33), record_every=1)
    _, d_lt = _paired_difference(ht, scheme="lie-trotter", **kw)
    _, d_st = _paired_difference(ht, scheme="strang", **kw)
    assert abs(d_st.mean()) < 0.01 * abs(d_lt.mean()) and abs(d_lt.mean()) > 8 * d_lt.std(ddof=1) / math.sqrt(400)


@pytest.mark.parametrize("scheme", ["lie-trotter", pytest.param("strang", marks=pytest.mark.slow)])
def test_heavy_top_tangent_map_is_the_derivative_of_the_step(scheme):
    rng = np.random.default_rng(0)
    for casimir in ("Pi.Gamma", "Gamma^2"):
        ht = fp.HeavyTop(inertia=I123, chi=[0.1, 0.2, 1.0], mg=1.3, sigma=0.5 * np.eye(3), eta=0.3 * np.ones((3, 3)), theta=0.4, casimir=casimir)
        X, V = rng.standard_normal((20, 6)), rng.standard_normal((20, 6))
        assert one_step_derivative_error(ht, scheme, X, V, 0.05, seed=5) < 1e-8
        # and the divergence of the drift is the trace of its Jacobian
        eps = 1e-6
        for x in X[:3]:
            J = np.array([(ht.drift(x + eps * e) - ht.drift(x - eps * e)) / (2 * eps) for e in np.eye(6)]).T
            assert abs(np.trace(J) - drift_divergence(ht, x)) < 1e-7


@pytest.mark.parametrize("scheme", ["lie-trotter", pytest.param("strang", marks=pytest.mark.slow)])  # (Strang's compile: 13 s)
def test_heavy_top_base_path_is_the_samplers_to_round_off(scheme):
    ht = fp.HeavyTop(inertia=I123, chi=[0.0, 0.0, 1.0], mg=1.0, sigma=0.5 * np.eye(3), eta=0.2 * np.eye(3), theta=0.2)
    r = lyapunov_exponents(ht, particles=300, dt=0.01, t_end=0.5, burn_in=0.1, seed=3, scheme=scheme, keep_final=True, reorthonormalise_every=7)
    s = fp.sample(ht, particles=300, dt=0.01, t_end=0.5, seed=3, scheme=scheme)
    assert _same_path(r.final, s.final, 50)
