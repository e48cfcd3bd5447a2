"""Time evolution: exact transients (pure diffusion, the Kubo oscillator), measured orders, mass."""

from __future__ import annotations

import math

import numpy as np
import pytest

import fokker_planck as fp

ZERO_H = fp.QuadraticHamiltonian(matrix=np.zeros((3, 3)))


def test_ylm_decays_at_its_diffusion_rate():
    """h = 0, isotropic σ: each Y_lm decays as exp(-½σ² l(l+1) t) (docs/maths.md §6)."""
    sigma = 0.7
    p = fp.FokkerPlanckProblem(fp.Model(hamiltonian=ZERO_H, noise=fp.Noise.isotropic(sigma)), lmax=8)
    b = p.basis
    x0 = p.initial("uniform")
    modes = [(1, 0, 0), (3, 2, 1), (6, 5, 0)]
    for mode in modes:
        x0[b.index(*mode)] = 0.01
    r = p.evolve(x0, t_end=2.0, output_times=[0.5, 1.0, 2.0])
    for t, x in zip(r.times[1:], r.snapshots[1:]):
        for l, m, part in modes:
            assert x[b.index(l, m, part)] == pytest.approx(0.01 * math.exp(-0.5 * sigma**2 * l * (l + 1) * t), rel=1e-12, abs=1e-17)


def _kubo_exact(basis, x0_grid, t, *, I1, I3, sigma3):
    """At fixed Π₃ every e^{imφ} mode turns at γ(Π₃) = Π₃(1/I₁ - 1/I₃) and decays as exp(-½σ₃²m²t)."""
    F = np.fft.fft(x0_grid, axis=1)
    m = np.fft.fftfreq(basis.nphi, d=1.0 / basis.nphi)
    gamma = basis.radius * basis.cos_theta * (1 / I1 - 1 / I3)
    F = F * np.exp(-1j * np.outer(gamma, m) * t - 0.5 * sigma3**2 * m[None, :] ** 2 * t)
    return np.fft.ifft(F, axis=1).real


def test_kubo_oscillator_exact_transient():
    I1, I3, s3 = 1.0, 2.5, 0.6
    m = fp.Model(hamiltonian=fp.rigid_body([I1, I1, I3]), noise=fp.Noise(vectors=[[0.0, 0.0, s3]]), radius=1.2)
    assert m.gibbs_beta is None  # one noise vector: not ergodic, no invariant law is claimed
    errs = {}
    for L in (16, 40):
        p = fp.FokkerPlanckProblem(m, lmax=L, tol=1e-6)  # the κ = 4 start has tail 1.6e-7 at lmax 16
        mean, kappa = [1.0, 0.0, 1.0], 4.0
        x0 = p.initial("von-mises-fisher", mean=mean, kappa=kappa)
        vmf = fp.von_mises_fisher(mean=mean, kappa=kappa, radius=m.radius)
        r = p.evolve(x0, t_end=2.0, output_times=[0.25, 1.0, 2.0])
        worst = 0.0
        for t, x in zip(r.times[1:], r.snapshots[1:]):
            exact = _kubo_exact(p.basis, vmf(p.basis.points), t, I1=I1, I3=I3, sigma3=s3)
            worst = max(worst, np.max(np.abs(p.density(x) - exact)) / np.max(exact))
        errs[L] = worst
        assert np.max(np.abs(r.history["mass"] - 1)) < 1e-13
    # spectral convergence in lmax: the κ = 4 bump and its sheared images are resolved at 40
    assert errs[40] < 1e-9 and errs[16] > 100 * errs[40], errs


@pytest.mark.parametrize("name", sorted(fp.SCHEMES))
def test_scheme_order_is_measured(name, paper_model):
    """Log-log fit of the error at t = 1 against dt; the slope must match the declared order."""
    scheme = fp.get_scheme(name)
    p = fp.FokkerPlanckProblem(paper_model, lmax=16, tol=1e-5)  # the time error is measured at one lmax; the κ = 5 start has tail 1.4e-6 there
    x0 = p.initial("von-mises-fisher", mean=[1, 1, 1], kappa=5.0)
    ref = p.evolve(x0, t_end=1.0, output_times=[1.0]).coefficients
    dts = np.array([0.1, 0.05, 0.025, 0.0125])
    errs = [np.linalg.norm(p.evolve(x0, t_end=1.0, output_times=[1.0], method=name, dt=dt).coefficients - ref) for dt in dts]
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert abs(slope - scheme.order) < 0.15, (name, slope, errs)
    assert scheme.citation and scheme.summary


def test_exponential_propagator_is_exact_in_time(paper_model):
    """Splitting the interval changes nothing, and it agrees with a fine Crank–Nicolson run
    to the scheme's O(dt²) error (Richardson: the fine/coarse errors differ by 4)."""
    p = fp.FokkerPlanckProblem(paper_model, lmax=12, tol=1e-4)  # time accuracy at one lmax (the κ = 3 start has tail 2.8e-5)
    x0 = p.initial("von-mises-fisher", mean=[0, 1, 1], kappa=3.0)
    one = p.evolve(x0, t_end=1.5, output_times=[1.5]).coefficients
    many = p.evolve(x0, t_end=1.5, output_times=np.linspace(0.1, 1.5, 15)).coefficients
    assert np.max(np.abs(one - many)) < 1e-13
    e1 = np.linalg.norm(p.evolve(x0, t_end=1.5, output_times=[1.5], method="crank-nicolson", dt=0.01).coefficients - one)
    e2 = np.linalg.norm(p.evolve(x0, t_end=1.5, output_times=[1.5], method="crank-nicolson", dt=0.005).coefficients - one)
    assert e1 / e2 == pytest.approx(4.0, rel=0.05)


def test_mass_is_conserved_over_many_steps(paper_model):
    p = fp.FokkerPlanckProblem(paper_model, lmax=26)
    x0 = p.initial("von-mises-fisher", mean=[1, 0, 0], kappa=8.0)
    r = p.evolve(x0, t_end=20.0, method="sbdf2", dt=0.02)
    assert r.steps == 1000
    assert np.max(np.abs(r.history["mass"] - 1)) < 1e-13


def test_evolution_to_steady_state(paper_model):
    p = fp.FokkerPlanckProblem(paper_model, lmax=28)
    x0 = p.initial("von-mises-fisher", mean=[1, 1, 1], kappa=10.0)
    r = p.evolve(x0, t_end=400.0, output_times=np.arange(5.0, 401.0, 5.0), steady_tol=1e-10)
    assert r.reached_steady_state and r.converged and r.time < 400
    # the stopping rule is the distance to the direct steady state, which is exact to 1e-15 here
    assert r.distance_to_steady_state < 1e-10
    assert r.error_vs_exact < 1e-9
    assert np.all(np.diff(r.history["mean_energy"][-10:]) <= 1e-15)  # relaxes monotonically at the end
    assert r.history["min_density"][-1] > 0


@pytest.mark.parametrize("name", ["sbdf2", "cnab2", "bdf2"])
def test_steppers_are_stable_for_stiff_diffusion_at_large_lmax(name, paper_model):
    """lmax 64: the diffusion eigenvalues reach -½σ²·64·65 = -520, so an explicit treatment
    would need dt < 2/520 ≈ 0.004; at dt = 0.05 (13× that) the schemes stay accurate."""
    p = fp.FokkerPlanckProblem(paper_model, lmax=64)
    x0 = p.initial("von-mises-fisher", mean=[1, 0, 1], kappa=20.0)
    ref = p.evolve(x0, t_end=2.0, output_times=[2.0]).coefficients
    r = p.evolve(x0, t_end=2.0, output_times=[2.0], method=name, dt=0.05)
    assert r.steps == 40
    assert np.linalg.norm(r.coefficients - ref) < 1e-2 * np.linalg.norm(ref - p.initial("uniform"))
    assert abs(r.history["mass"][-1] - 1) < 1e-13


def test_blow_up_is_reported_not_returned(paper_model):
    """Explicit drift at a step far beyond its stability limit: a clear error, not garbage."""
    m = fp.Model(hamiltonian=fp.rigid_body([0.1, 0.2, 0.3]), noise=fp.Noise.isotropic(0.1), dissipation=fp.Dissipation(2.0))
    p = fp.FokkerPlanckProblem(m, lmax=48)
    x0 = p.initial("von-mises-fisher", mean=[1, 1, 1], kappa=10.0)
    with pytest.raises(fp.SolverError, match="non-finite|unstable"):
        p.evolve(x0, t_end=200.0, method="imex-euler", dt=1.0)
