"""The Monte Carlo sampler: Casimirs, weak orders, invariant laws, the Kubo law, reproducibility.

Monte Carlo checks are hypothesis tests: a deviation is measured in units of its CLT
standard error, and the seed comes from FOKKER_PLANCK_SEED when set (tests/conftest.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

import fokker_planck as fp
from fokker_planck.sampling.sde import STREAM_SIZE

from .conftest import mc_seed

#: two-sided significance of each single Monte Carlo check (a false alarm in 1e4 runs)
ALPHA = 1e-4
Z_CRIT = stats.norm.isf(ALPHA / 2)


def _paper():
    return fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(0.5))


@pytest.mark.parametrize("scheme", sorted(fp.SDE_SCHEMES))
def test_so3_casimir_is_kept_over_a_million_steps(scheme):
    m = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise(vectors=[[0.8, 0, 0], [0, 0.3, 0.2]]), dissipation=fp.Dissipation(0.5), radius=1.7)
    X0 = fp.uniform_on_sphere(np.random.default_rng(0), 8, 1.7)
    r = fp.sample(m, particles=8, dt=0.01, t_end=1e4, seed=1, scheme=scheme, initial=X0)
    assert r.steps == 10**6
    # round-off accumulates like a random walk: ~ sqrt(1e6) * 1e-16 per unit radius
    assert np.max(np.abs(np.linalg.norm(r.final, axis=1) - 1.7)) < 1e-11


@pytest.mark.parametrize("scheme", sorted(fp.SDE_SCHEMES))
@pytest.mark.parametrize("casimir", ["Pi.Gamma", "Gamma^2"])
def test_heavy_top_casimirs_are_kept(scheme, casimir):
    ht = fp.HeavyTop(inertia=[1, 2, 3], chi=[0.1, 0.2, 1.0], sigma=0.3 * np.eye(3), eta=0.1 * np.eye(3), theta=0.2, casimir=casimir)
    rng = np.random.default_rng(3)
    X0 = np.concatenate([rng.standard_normal((4, 3)), fp.uniform_on_sphere(rng, 4)], axis=1)
    r = fp.sample(ht, particles=4, dt=0.01, t_end=1e4, seed=2, scheme=scheme, initial=X0)
    g0, c0 = ht.casimirs(X0)
    g1, c1 = ht.casimirs(r.final)
    assert np.max(np.abs(g1 - g0)) < 1e-11 and np.max(np.abs(c1 - c0)) < 1e-11
    assert np.all(np.isfinite(r.final))


def _vmf_reference(model, *, mean, kappa, t, feats, lmax=32):
    p = fp.FokkerPlanckProblem(model, lmax=lmax)
    x = p.evolve(p.initial("von-mises-fisher", mean=mean, kappa=kappa), t_end=t, output_times=[t]).coefficients
    b = p.basis
    F = feats(b.points.reshape(-1, 3))
    return (b.weights * p.density(x)).ravel() @ F


def _weak_errors(scheme, dts, *, particles, t_end, seed):
    m = _paper()
    mean, kappa = [1.0, 1.0, 1.0], 5.0
    feats = lambda X: np.column_stack([X[:, 2] ** 2, m.hamiltonian.value(X)])  # noqa: E731
    ref = _vmf_reference(m, mean=mean, kappa=kappa, t=t_end, feats=feats)
    init = lambda rng, n: fp.von_mises_fisher_sample(rng, n, mean=mean, kappa=kappa)  # noqa: E731
    out = []
    for dt in dts:
        r = fp.sample(m, particles=particles, dt=dt, t_end=t_end, seed=seed, scheme=scheme, initial=init)
        F = feats(r.final)
        out.append((F.mean(0) - ref, F.std(0) / math.sqrt(len(F))))
    return out


def _fitted_order(dts, errs):
    """Slope of log|bias| against log dt, with its standard error from the CLT errors."""
    bias = np.array([e for e, _ in errs])
    se = np.array([s for _, s in errs])
    slope = np.polyfit(np.log(dts), np.log(np.abs(bias)), 1)[0]
    rel = se / np.abs(bias)
    spread = math.sqrt(rel[0] ** 2 + rel[-1] ** 2) / abs(math.log(dts[0] / dts[-1]))
    return slope, spread, bias / se


def test_weak_order_lie_trotter():
    """E[Π₃²(T)] from a von Mises–Fisher start against the spectral solution: bias ∝ dt."""
    dts = [0.25, 0.125, 0.0625]
    errs = _weak_errors("lie-trotter", dts, particles=2 * 10**6, t_end=1.0, seed=mc_seed(7))
    slope, spread, z = _fitted_order(dts, [(e[0], s[0]) for e, s in errs])
    assert np.all(np.abs(z) > 5), z  # the bias is resolved, else the fit means nothing
    assert abs(slope - fp.get_sde_scheme("lie-trotter").weak_order) < 0.15 + 3 * spread, (slope, spread)


def test_weak_order_strang():
    """Same for the symmetric scheme, in the energy ⟨h⟩(T = 2): bias ∝ dt²."""
    dts = [1.0, 0.5]
    errs = _weak_errors("strang", dts, particles=8 * 10**6, t_end=2.0, seed=mc_seed(7))
    slope, spread, z = _fitted_order(dts, [(e[1], s[1]) for e, s in errs])
    assert np.all(np.abs(z) > 5), z
    assert abs(slope - fp.get_sde_scheme("strang").weak_order) < 0.15 + 3 * spread, (slope, spread)


def _moment_features(model):
    def f(X):
        return np.column_stack([X, X[:, 0] * X[:, 1], X[:, 0] * X[:, 2], X[:, 1] * X[:, 2], X[:, 0] ** 2, X[:, 1] ** 2, model.hamiltonian.value(X)])

    return f


def _chi2_against_exact(model, *, particles, dt, t_end, t_start, seed, scheme="strang"):
    feats = _moment_features(model)
    exact = fp.exact_invariant_density(model)
    ref = exact.expectation(feats)
    acc = lambda: fp.TimeAverage(feats, t_start=t_start)  # noqa: E731
    r = fp.sample(model, particles=particles, dt=dt, t_end=t_end, seed=seed, scheme=scheme, accumulators=[acc], record_every=5)
    a = r.accumulators[0]
    d = a.mean - ref
    chi2 = float(d @ np.linalg.solve(a.cov, d))
    return chi2, len(d), stats.chi2.sf(chi2, len(d)), a


@pytest.mark.parametrize(
    "name",
    ["gibbs isotropic", "uniform two vectors", "gibbs noise-matched anisotropic"],
)
def test_invariant_moments_within_clt_error(name):
    """Time-averaged moments (per-particle averages: autocorrelation included) vs the exact law; χ² test."""
    models = {
        "gibbs isotropic": _paper(),
        "uniform two vectors": fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise(vectors=[[0.8, 0, 0], [0, 0.3, 0.4]])),
        "gibbs noise-matched anisotropic": fp.Model(
            hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise(vectors=[[0.7, 0, 0], [0, 0.4, 0.3]]), dissipation=fp.Dissipation(0.6, "noise-matched")
        ),
    }
    chi2, df, p, acc = _chi2_against_exact(models[name], particles=4 * STREAM_SIZE * 6, dt=0.05, t_end=40.0, t_start=15.0, seed=mc_seed(11))
    assert p > ALPHA, (chi2, df, p)
    assert np.all(acc.effective_sample_size > acc.particles)  # time averaging adds information


@pytest.mark.slow
def test_strang_bias_below_noise_of_the_paper_run():
    """The paper's case at dt = 0.1 with 4·10⁵ particles: Strang's bias is not detectable."""
    chi2, df, p, _ = _chi2_against_exact(_paper(), particles=400_000, dt=0.1, t_end=40.0, t_start=15.0, seed=mc_seed(13))
    assert p > ALPHA, (chi2, df, p)


def test_lie_trotter_bias_is_detected_at_large_dt():
    """The first-order split at dt = 0.2 is visibly biased with 10⁵ particles: the χ² test has power."""
    chi2, df, p, _ = _chi2_against_exact(_paper(), particles=100_000, dt=0.2, t_end=30.0, t_start=10.0, seed=mc_seed(17), scheme="lie-trotter")
    assert p < 1e-6, (chi2, df, p)


def test_kubo_oscillator_exact_law():
    """One noise vector along e₃, θ = 0: from one point, φ(t) - φ₀ - γt ~ N(0, σ₃²t) and Π₃ is fixed."""
    I1, I3, s3, t = 1.0, 2.5, 0.6, 1.5
    m = fp.Model(hamiltonian=fp.rigid_body([I1, I1, I3]), noise=fp.Noise(vectors=[[0.0, 0.0, s3]]))
    p0 = np.array([0.6, 0.0, 0.8])
    n = 200_000
    r = fp.sample(m, particles=n, dt=0.01, t_end=t, seed=mc_seed(19), scheme="strang", initial=np.tile(p0, (n, 1)))
    X = r.final
    assert np.max(np.abs(X[:, 2] - 0.8)) < 1e-3  # the scheme moves Π₃ only by O(dt²) per step
    gamma = p0[2] * (1 / I1 - 1 / I3)
    psi = np.arctan2(X[:, 1], X[:, 0]) - gamma * t
    for k in (1, 2):
        c, s = np.cos(k * psi), np.sin(k * psi)
        expect = math.exp(-0.5 * s3**2 * k * k * t)
        assert abs(c.mean() - expect) < Z_CRIT * c.std() / math.sqrt(n)
        assert abs(s.mean()) < Z_CRIT * s.std() / math.sqrt(n)


def test_heavy_top_energy_decays_at_the_stated_rate():
    """No noise: dh/dt = -θ(|w₁|² + |w₂|²) holds for the vector field at every state of a run
    (round-off), and the scheme's energy loss converges to ∫ rate dt at its order (2)."""
    ht = fp.HeavyTop(inertia=[1, 2, 3], chi=[0.1, 0.2, 1.0], mg=1.0, theta=0.2)
    rng = np.random.default_rng(5)
    X0 = np.concatenate([rng.standard_normal((1, 3)), fp.uniform_on_sphere(rng, 1)], axis=1)
    T = 2.0
    r = fp.sample(ht, particles=1, dt=1e-3, t_end=T, seed=0, scheme="strang", initial=X0, snapshot_times=np.linspace(0.1, T, 20))
    for X in r.snapshots.values():
        F = ht.drift(X)
        dh = (X[:, :3] / ht.inertia) @ F[0, :3] + ht.mg * ht.chi @ F[0, 3:]
        assert dh == pytest.approx(ht.energy_rate(X)[0], rel=1e-13)
    # integrated: h(T) - h(0) = ∫ rate dt along the trajectory (trapezoid on the steps)
    gaps = []
    for dt in (0.02, 0.01):
        rr = fp.sample(ht, particles=1, dt=dt, t_end=T, seed=0, scheme="strang", initial=X0, snapshot_times=np.arange(dt, T + dt / 2, dt))
        ts = np.array([0.0] + sorted(rr.snapshots))
        Xs = np.concatenate([X0] + [rr.snapshots[k] for k in sorted(rr.snapshots)])
        rate = ht.energy_rate(Xs)
        integral = np.sum(0.5 * (rate[1:] + rate[:-1]) * np.diff(ts))
        gaps.append(abs(ht.energy(Xs[-1]) - ht.energy(Xs[0]) - integral))
    assert ht.energy(r.final)[0] < ht.energy(X0)[0]
    assert gaps[1] < gaps[0] / 3.0 and gaps[1] < 1e-5, gaps  # O(dt²): a factor ≈ 4


def test_heavy_top_momentum_bound():
    """θ = 0, η = 0: |Π(t)| ≤ |Π₀| + mg|χ||Γ| t on every path (paper §6.3)."""
    ht = fp.HeavyTop(inertia=[1, 2, 3], chi=[0.0, 0.0, 1.0], mg=1.0, sigma=0.5 * np.eye(3))
    times = [0.5, 1.0, 2.0, 4.0]
    r = fp.sample(ht, particles=20_000, dt=0.005, t_end=4.0, seed=mc_seed(23), snapshot_times=times)
    for t in times:
        X = r.snapshots[t]
        assert ht.momentum_bound(t) == pytest.approx(1.0 + t)
        assert np.all(np.linalg.norm(X[:, :3], axis=1) <= ht.momentum_bound(t) + 1e-9)
    assert np.max(np.linalg.norm(r.snapshots[4.0][:, :3], axis=1)) > 1.5  # the bound is not vacuous


def test_reproducible_from_seed_independent_of_blocks_and_workers():
    m = _paper()
    n = 3 * STREAM_SIZE + 100
    a = fp.sample(m, particles=n, dt=0.1, t_end=1.0, seed=5, block=1)
    b = fp.sample(m, particles=n, dt=0.1, t_end=1.0, seed=5, block=3)
    c = fp.sample(m, particles=n, dt=0.1, t_end=1.0, seed=5, block=1, workers=2)
    d = fp.sample(m, particles=n, dt=0.1, t_end=1.0, seed=6)
    assert np.array_equal(a.final, b.final) and np.array_equal(a.final, c.final)
    assert not np.array_equal(a.final, d.final)
    assert a.final.shape == (n, 3)


def test_default_workers_use_every_usable_core_with_the_bits_of_one(monkeypatch):
    """workers=None on a run long enough for a pool: every usable core (at most one per stream), in
    batches small enough to balance them, and the bits of one process (the streams are seeded alone)."""
    from fokker_planck.sampling import sde
    from fokker_planck.resources import usable_cores

    m = _paper()
    kw = dict(particles=3 * STREAM_SIZE + 100, dt=0.1, t_end=1.0, seed=5)
    one = fp.sample(m, **kw, workers=1)
    monkeypatch.setattr(sde, "POOL_MIN_SECONDS", 0.0)
    default = fp.sample(m, **kw)
    assert one.workers == 1 and default.workers == min(usable_cores(), 4)
    assert np.array_equal(default.final, one.final)


def test_every_sampling_entry_point_defaults_to_the_case_files_scheme():
    from fokker_planck.schema import SCHEMA

    m = _paper()
    expect = SCHEMA["monte-carlo"]["scheme"][1]
    assert expect == "strang"
    assert fp.sample(m, particles=8, dt=0.1, t_end=0.2, seed=1).scheme == expect
    assert fp.lyapunov_exponents(m, particles=8, dt=0.1, t_end=0.4, burn_in=0.2, seed=1).scheme == expect


def test_bad_input_is_refused():
    m = _paper()
    with pytest.raises(fp.InvalidParameterError, match="dt"):
        fp.sample(m, particles=10, dt=0.0, t_end=1.0, seed=1)
    with pytest.raises(fp.InvalidParameterError, match="particles"):
        fp.sample(m, particles=0, dt=0.1, t_end=1.0, seed=1)
    with pytest.raises(fp.InvalidParameterError, match="not finite"):
        fp.sample(m, particles=2, dt=0.1, t_end=1.0, seed=1, initial=np.array([[1.0, 0, 0], [np.nan, 0, 0]]))
    with pytest.raises(fp.InvalidParameterError, match="off the orbit"):
        fp.sample(m, particles=2, dt=0.1, t_end=1.0, seed=1, initial=np.array([[1.0, 0, 0], [1.1, 0, 0]]))
    with pytest.raises(fp.InvalidParameterError, match="valid schemes: lie-trotter, strang"):
        fp.sample(m, particles=2, dt=0.1, t_end=1.0, seed=1, scheme="euler-maruyama")
    with pytest.raises(fp.InvalidParameterError, match="seed"):
        fp.sample(m, particles=2, dt=0.1, t_end=1.0, seed=-1)


def test_interrupted_run_keeps_finished_streams():
    """Ctrl-C after the first batch: the finished stream is returned, identical to a full run's."""
    m = _paper()
    full = fp.sample(m, particles=3 * STREAM_SIZE, dt=0.1, t_end=0.5, seed=9, block=1)

    calls = []

    def stop(done, total):  # Ctrl-C as soon as the first of three streams is done
        calls.append(done)
        if done >= total // 3:
            raise KeyboardInterrupt

    part = fp.sample(m, particles=3 * STREAM_SIZE, dt=0.1, t_end=0.5, seed=9, block=1, progress=stop)
    assert part.interrupted and part.particles_done == STREAM_SIZE
    assert np.array_equal(part.final, full.final[:STREAM_SIZE])
    assert calls == sorted(calls) and calls[-1] == STREAM_SIZE * 5  # particle-steps, in order


@pytest.mark.parametrize("scheme", sorted(fp.SDE_SCHEMES))
def test_stochastic_lagrange_top_keeps_h_and_pi_chi_up_to_the_scheme_error(scheme):
    """Paper §6.2: I = (I₁, I₁, I₃), χ ∥ e₃ and the single noise σ = χ keep h and Π·χ on every path.

    The noise rotations keep them exactly, so what is left is the drift integrator's
    error: it must fall as dt^order (pathwise, no Monte Carlo noise in the comparison).
    """
    ht = fp.HeavyTop(inertia=[1.0, 1.0, 2.5], chi=[0, 0, 0.8], mg=1.0, sigma=[[0, 0, 0.8]])
    rng = np.random.default_rng(1)
    X0 = np.concatenate([rng.standard_normal((200, 3)), fp.uniform_on_sphere(rng, 200)], axis=1)
    errs = []
    for dt in (0.02, 0.01):
        X = fp.sample(ht, particles=200, dt=dt, t_end=5.0, seed=3, scheme=scheme, initial=X0).final
        errs.append([np.max(np.abs(ht.energy(X) - ht.energy(X0))), np.max(np.abs((X[:, :3] - X0[:, :3]) @ ht.chi))])
    ratio = np.array(errs[0]) / np.array(errs[1])
    order = fp.get_sde_scheme(scheme).weak_order
    assert np.all(np.log2(ratio) > order - 0.3), (errs, ratio)
    if order == 2:
        assert errs[1][0] < 1e-3


def test_weak_order_heavy_top_lie_trotter():
    """Richardson: with E_dt = E + C dt^p, (E_dt - E_dt/2)/(E_dt/2 - E_dt/4) = 2^p; p from ⟨Γ₃⟩(1) and ⟨h⟩(1)."""
    ht = fp.HeavyTop(inertia=[1, 2, 3], chi=[0, 0, 1], mg=1.0, sigma=0.5 * np.eye(3), theta=0.2)
    n = 2 * 10**6
    means, ses = [], []
    for dt in (0.2, 0.1, 0.05):
        X = fp.sample(ht, particles=n, dt=dt, t_end=1.0, seed=mc_seed(5), scheme="lie-trotter").final
        f = np.column_stack([X[:, 5], ht.energy(X)])
        means.append(f.mean(0))
        ses.append(f.std(0) / math.sqrt(n))
    d1, d2 = means[0] - means[1], means[1] - means[2]
    se_d = math.sqrt(2) * np.array(ses[2])
    assert np.all(np.abs(d2) > 8 * se_d), (d2, se_d)  # the differences are resolved
    p = np.log2(d1 / d2)
    spread = (se_d / np.abs(d2) + se_d / np.abs(d1)) / math.log(2)
    assert np.all(np.abs(p - fp.get_sde_scheme("lie-trotter").weak_order) < 0.15 + 3 * spread), (p, spread)
