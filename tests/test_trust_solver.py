"""Regression tests of issue 8 for the spectral solver: every answer right or loudly not trusted.

Each test reproduces a case where the solver used to return a wrong number marked as
converged (or a traceback), and checks that it now says so or gets it right.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

import fokker_planck as fp
from fokker_planck.systems.laws import von_mises_fisher_degree_norms, von_mises_fisher_lmax
from fokker_planck.geometry.resolution import check_resolution, degree_norms, predict_lmax, spectral_tail


def magnet(K: float, *, theta: float = 1.0, sigma: float = 1.0, field=(0.0, 0.0, 0.0), radius: float = 1.0) -> fp.Model:
    """Uniaxial magnet h = -K Π₃² - b·Π... as h = ½Π·AΠ + b·Π with A = diag(0, 0, -2K); barrier βK (c = 1)."""
    h = fp.QuadraticHamiltonian(matrix=np.diag([0.0, 0.0, -2.0 * K]), field=field)
    return fp.Model(hamiltonian=h, noise=fp.Noise.isotropic(sigma), dissipation=fp.Dissipation(theta), radius=radius)


# -- resolution -------------------------------------------------------------------------
def test_spectral_tail_measures_the_top_four_degrees():
    L = 8
    x = np.zeros((L + 1) ** 2)
    lay = fp.SphereBasis(lmax=L)
    x[lay.index(0, 0)] = 1.0
    x[lay.index(L - 3, 3, 1)] = 1e-3  # the lowest degree of the tail
    assert spectral_tail(x, L) == pytest.approx(1e-3 / math.hypot(1.0, 1e-3), rel=1e-12)
    x[lay.index(L - 3, 3, 1)] = 0.0
    x[lay.index(L - 4, 1)] = 1e-3  # below the tail: not counted
    assert spectral_tail(x, L) == 0.0
    assert degree_norms(x, L)[L - 4] == pytest.approx(1e-3)


def test_a_law_with_gaps_in_its_degrees_is_not_called_resolved():
    """Cubic anisotropy at lmax 3: the law has no content at degrees 1-3, so a two-degree tail
    was exactly 0 and the (uniform) answer was called converged; the error was 0.81."""
    val = lambda P: 5 * np.sum(P**4, axis=-1)  # noqa: E731
    grad = lambda P: 20 * P**3  # noqa: E731
    m = fp.Model(hamiltonian=fp.FunctionHamiltonian(val, grad, degree=4), noise=fp.Noise.isotropic(1.0), dissipation=fp.Dissipation(1.0))
    for L in (3, 5, 6):
        r = fp.FokkerPlanckProblem(m, lmax=L).steady_state()
        assert r.error_vs_exact > 1e-3 and not r.converged, (L, r.error_vs_exact, r.resolution)


def test_ill_conditioned_high_barrier_steady_state_is_not_converged():
    """A 40 kT magnet with a small field breaking the symmetry of the wells: the direct solve's
    well populations were off by 16 % and 11 %, reported converged.  Rounding-size perturbations
    of the system (statistical condition estimation) show it, and refinement cannot help (the LU
    does not contract); with symmetric wells (no field) the slow mode is decoupled and the solve is
    exact, and stays converged.  At 20 kT (K = 10) refinement with long-double residuals and entries
    makes the solve right to ~1e-12, and it is certified so (it was NOT CONVERGED on its rounding
    sensitivity, 3e-10 > rtol)."""
    for K, b, converged in ((20.0, 0.1, False), (10.0, 0.1, True), (20.0, 0.0, True)):
        p = fp.FokkerPlanckProblem(magnet(K, field=(0.0, 0.0, b)), lmax=96)
        r = p.steady_state()
        assert r.converged == converged, (K, b, r.error_vs_exact, r.message)
        if not converged:
            assert r.error_vs_exact > 1e-10 and "ill-conditioned" in r.message
            assert r.counters["precision_error"] >= r.error_vs_exact  # the estimate is conservative
        else:
            assert r.error_vs_exact < 1e-11 and r.counters["error_estimate"] <= p.tol


def test_under_resolved_steady_state_is_not_converged():
    """c = 100 (β h spans ~10⁴): at lmax 32 most of the 'density' was negative, reported converged."""
    m = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(0.5), radius=100.0)
    p = fp.FokkerPlanckProblem(m, lmax=32)
    r = p.steady_state()
    P = p.density(r.coefficients)
    assert -np.sum(p.basis.weights * np.minimum(P, 0)) > 0.5  # the failure is real: half the mass negative
    assert r.residual < 1e-10  # ... and the residual alone does not see it
    assert not r.converged and not r.resolution.resolved
    assert "under-resolved" in r.message and "lmax" in r.message


def test_resolved_steady_state_is_converged_and_the_tail_bounds_the_error(paper_model):
    for L in (12, 16, 24):
        p = fp.FokkerPlanckProblem(paper_model, lmax=L)
        r = p.steady_state()
        assert r.converged == (r.resolution.tail <= 1e-10)
        # the tail is an upper estimate of the error against the exact law (geometric decay)
        assert r.error_vs_exact <= 10 * r.resolution.tail + 1e-14, (L, r.error_vs_exact, r.resolution.tail)
    assert r.converged and r.lmax == 24


def test_lmax_auto_picks_a_degree_that_meets_the_tolerance(paper_model):
    p = fp.FokkerPlanckProblem(paper_model, lmax="auto")
    r = p.steady_state()
    assert r.converged and r.error_vs_exact < 1e-10
    choice = p.lmax_choice
    assert choice["requested"] == "auto" and choice["chosen"] == p.lmax == r.lmax
    assert choice["tries"][-1]["tail"] <= 1e-10 and all(t["tail"] > 1e-10 for t in choice["tries"][:-1])
    # not wastefully large: the degree below the chosen one is not resolved (a 1.25-2x step)
    assert p.lmax <= 2 * 24


@pytest.mark.parametrize("K", [5.0, 10.0])
def test_lmax_auto_for_peaked_magnets(K):
    """10 and 20 kT uniaxial magnets (β = 2): the law exp(2K cos²ϑ) needs lmax ≈ 40-64."""
    p = fp.FokkerPlanckProblem(magnet(K), lmax="auto")
    r = p.steady_state()
    assert r.converged and r.error_vs_exact < 1e-10, r
    assert not fp.FokkerPlanckProblem(magnet(K), lmax=p.lmax_choice["tries"][-2]["lmax"]).steady_state().converged


def test_lmax_auto_refuses_when_no_degree_resolves(monkeypatch):
    monkeypatch.setattr("fokker_planck.spectral.sphere.problem.AUTO_MAX", 64)  # the same path as at the real cap, faster
    with pytest.raises(fp.SolverError, match="no degree up to 64"):
        m = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(0.5), radius=100.0)
        fp.FokkerPlanckProblem(m, lmax="auto", tol=1e-10)


def test_predict_lmax_from_geometric_decay():
    L = 20
    lay = fp.SphereBasis(lmax=L)
    x = np.zeros(lay.size)
    for l in range(L + 1):
        x[lay.index(l, 0)] = 0.5**l
    need = predict_lmax(x, L, tol=1e-12, margin=0)
    # tail at degree n ≈ 0.5^(n-1) √(1 + 1/4) / ‖x‖ ≤ 1e-12  ⇒  n ≈ 41
    assert 39 <= need <= 43


# -- degenerate noise ---------------------------------------------------------------------
def test_degenerate_noise_steady_state_is_a_one_line_solver_error():
    """The Kubo oscillator (one noise vector, θ = 0): Π₃ is conserved, no unique invariant law."""
    m = fp.Model(hamiltonian=fp.rigid_body([1, 1, 3]), noise=fp.Noise(vectors=[[0, 0, 0.5]]))
    p = fp.FokkerPlanckProblem(m, lmax=12)
    with pytest.raises(fp.SolverError) as exc:
        p.steady_state()
    msg = str(exc.value)
    assert "not unique" in msg and "rank 1" in msg and "\n" not in msg
    with pytest.raises(fp.SolverError, match="not unique"):
        p.evolve(p.initial("uniform"), t_end=1.0, steady_tol=1e-10)


# -- evolution ---------------------------------------------------------------------------
def test_metastable_state_is_not_called_steady():
    """A 30 kT two-well magnet started 88/12 between the wells: ‖∂P/∂t‖/‖P‖ < 1e-10 by t = 1,
    which the old criterion called steady, while the law is 50/50 (relaxation time ~10¹⁰)."""
    p = fp.FokkerPlanckProblem(magnet(15.0), lmax=64)
    x0 = p.initial("von-mises-fisher", mean=[1, 0, 1.2], kappa=3.0)
    r = p.evolve(x0, t_end=4.0, output_times=np.arange(0.5, 4.01, 0.5), steady_tol=1e-10)
    rel_residual = r.history["residual"] / np.array([p.basis.l2_norm(x) for x in r.snapshots])
    assert np.any(rel_residual[1:] < 1e-10)  # the old stopping rule would have stopped here
    P = p.density(r.coefficients)
    upper = np.sum((p.basis.weights * P)[p.basis.cos_theta > 0])
    assert upper > 0.85
    assert not r.converged and not r.reached_steady_state
    assert r.distance_to_steady_state > 0.5
    assert "t_end" in r.message and "needs about" in r.message


def test_evolution_to_steady_state_bounds_the_distance(paper_model):
    p = fp.FokkerPlanckProblem(paper_model, lmax=28)
    x0 = p.initial("von-mises-fisher", mean=[1, 1, 1], kappa=10.0)
    r = p.evolve(x0, t_end=400.0, output_times=np.arange(5.0, 401.0, 5.0), steady_tol=1e-9)
    assert r.converged and r.reached_steady_state
    assert r.distance_to_steady_state < 1e-9
    d = r.history["distance_to_steady_state"]
    assert d[-2] >= 1e-9  # it stopped at the first output time within the tolerance


def test_inaccurate_explicit_stepper_is_not_converged(paper_model):
    """imex-euler at dt = 5 (the explicit drift far beyond its limit) gave a negative density
    in the transient and reported converged."""
    p = fp.FokkerPlanckProblem(paper_model, lmax=32)
    x0 = p.initial("von-mises-fisher", mean=[1, 1, 1], kappa=10.0)
    r = p.evolve(x0, t_end=20.0, method="imex-euler", dt=5.0, output_times=[5.0, 10.0, 15.0, 20.0])
    assert not r.converged
    assert "negative density" in r.message and "dt" in r.message
    loose = fp.FokkerPlanckProblem(paper_model, lmax=32, tol=1e-4)  # bdf2 at dt = 0.05 is accurate to ~1e-5
    good = loose.evolve(x0, t_end=20.0, method="bdf2", dt=0.05, output_times=[5.0, 10.0, 15.0, 20.0])
    assert good.converged, good.message


@pytest.mark.parametrize("method, dt", [("implicit-euler", 10.0), ("bdf2", 0.5), ("crank-nicolson", 0.02)])
def test_fixed_step_time_error_is_estimated_and_decides_converged(paper_model, method, dt):
    """implicit-euler at dt = t_end = 10 was 35 % off the exact-in-time propagator and said
    converged.  Step doubling with the declared order estimates the error (within a factor 2
    here), and converged needs it below tol."""
    p = fp.FokkerPlanckProblem(paper_model, lmax=32)
    x0 = p.initial("von-mises-fisher", mean=[1, 1, 1], kappa=10.0)
    ref = p.evolve(x0, t_end=10.0, output_times=[10.0]).coefficients
    r = p.evolve(x0, t_end=10.0, method=method, dt=dt, output_times=[10.0])
    true = np.linalg.norm(r.coefficients - ref) / np.linalg.norm(r.coefficients)
    assert 0.5 * true <= r.time_error <= 2.0 * true, (r.time_error, true)
    assert not r.converged and "time-stepping error" in r.message
    assert fp.FokkerPlanckProblem(paper_model, lmax=32, tol=3 * r.time_error).evolve(x0, t_end=10.0, method=method, dt=dt, output_times=[10.0]).converged


def test_blow_up_is_a_solver_error(paper_model):
    """An unstable scheme is caught by the growth of the χ² distance to the steady state
    (a Lyapunov function of the exact evolution), before NaN."""
    m = fp.Model(hamiltonian=fp.rigid_body([0.1, 0.2, 0.3]), noise=fp.Noise.isotropic(0.1))  # fast precession, weak noise
    p = fp.FokkerPlanckProblem(m, lmax=32)
    x0 = p.initial("von-mises-fisher", mean=[1, 1, 1], kappa=10.0)
    with pytest.raises(fp.SolverError, match="unstable") as exc:
        p.evolve(x0, t_end=100.0, method="imex-euler", dt=0.5)
    assert not isinstance(exc.value, fp.InvalidParameterError)


@pytest.mark.parametrize("dt, t_end, outs", [(10.0, 1.0, None), (0.3, 1.0, [0.5, 1.0])])
def test_steppers_meet_output_times_exactly_or_refuse(paper_model, dt, t_end, outs):
    """bdf2 at dt = 10 ran to t = 10 for t_end = 1; at dt = 0.3 the snapshot at 0.5 was never taken."""
    p = fp.FokkerPlanckProblem(paper_model, lmax=24)
    x0 = p.initial("von-mises-fisher", mean=[1, 1, 1], kappa=5.0)
    with pytest.raises(fp.InvalidParameterError, match="whole number of steps") as exc:
        p.evolve(x0, t_end=t_end, method="bdf2", dt=dt, output_times=outs)
    # the suggested step fits every time, and then the times are met exactly
    fit = float(str(exc.value).split("e.g. dt = ")[1].split()[0])
    r = p.evolve(x0, t_end=t_end, method="bdf2", dt=fit, output_times=outs)
    assert r.time == t_end
    if outs is not None:
        assert np.array_equal(r.times[1:], outs)


# -- initial densities, degrees, sizes ---------------------------------------------------------
def test_vmf_degree_norms_match_the_projection():
    p = fp.FokkerPlanckProblem(fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5)), lmax=64)
    x = p.initial("von-mises-fisher", mean=[1, 2, 0.5], kappa=20.0)
    d = degree_norms(x, 64)
    assert np.max(np.abs(d / np.linalg.norm(d) - von_mises_fisher_degree_norms(20.0, 64))) < 1e-12
    assert spectral_tail(x, 64) <= 1e-10 < spectral_tail(x[: 31**2], 30)


@pytest.mark.parametrize("kappa", [300.0, 1e6])
def test_vmf_start_too_sharp_for_lmax_is_refused_with_the_lmax_that_works(kappa):
    """κ = 1e6 silently became uniform, κ = 300 negative at lmax 32."""
    m = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5))
    with pytest.raises(fp.InvalidParameterError, match="lmax >=") as exc:
        fp.FokkerPlanckProblem(m, lmax=32).initial("von-mises-fisher", mean=[0, 0, 1], kappa=kappa)
    need = int(str(exc.value).rsplit("lmax >= ", 1)[1])
    assert need == von_mises_fisher_lmax(kappa, tol=1e-10)
    if need <= 160:  # the suggestion works
        p = fp.FokkerPlanckProblem(m, lmax=need)
        x = p.initial("von-mises-fisher", mean=[0, 0, 1], kappa=kappa)
        assert check_resolution(x, need, tol=1e-10, density_grid=p.density(x)).resolved


def test_quartic_hamiltonian_degree_has_one_meaning():
    """Cubic anisotropy h = K Σ Π_i⁴ (degree 4): declaring 3 (the degree of ∇h, as the old
    docstring said) aliased silently; it is refused, and degree 4 converges to the Gibbs law."""
    val = lambda P: np.sum(P**4, axis=-1)  # noqa: E731
    grad = lambda P: 4 * P**3  # noqa: E731
    noise, diss = fp.Noise.isotropic(1.0), fp.Dissipation(1.0)
    with pytest.raises(fp.InvalidParameterError, match="degree = 3"):
        fp.FokkerPlanckProblem(fp.Model(hamiltonian=fp.FunctionHamiltonian(val, grad, degree=3), noise=noise, dissipation=diss), lmax=16)
    m = fp.Model(hamiltonian=fp.FunctionHamiltonian(val, grad, degree=4), noise=noise, dissipation=diss)
    p = fp.FokkerPlanckProblem(m, lmax="auto")
    r = p.steady_state()
    assert r.converged and r.error_vs_exact < 1e-10, r
    # the exact assembly for a quartic h equals the matrix-free pseudo-spectral application
    x = np.random.default_rng(1).standard_normal(p.operator.size)
    y = p.operator.matrix @ x
    assert np.max(np.abs(y - p.operator.apply(x))) < 1e-13 * np.max(np.abs(y))


def test_huge_lmax_is_refused_with_the_memory_it_needs():
    m = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5))
    for L in (2000, 10**20):
        t0 = time.perf_counter()
        with pytest.raises(fp.InvalidParameterError, match=r"needs about .* of memory") as exc:
            fp.FokkerPlanckProblem(m, lmax=L)
        assert f"lmax = {L}" in str(exc.value) and "lmax <=" in str(exc.value)
        assert time.perf_counter() - t0 < 1.0  # refused before anything is built


@pytest.mark.parametrize("radius", [1e-200, 1e200])
def test_radius_whose_powers_overflow_is_refused(radius):
    with pytest.raises(fp.InvalidParameterError, match="radius c"):
        fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), radius=radius)


# -- the exact Gibbs law -----------------------------------------------------------------------
@pytest.mark.parametrize("beta", [0.1, 4.0, 16.0, 100.0, 1000.0])
@pytest.mark.parametrize("K, b", [(1.0, 0.0), (1.0, 0.4), (0.0, 1.0)])
def test_gibbs_normaliser_to_round_off_for_peaked_laws(beta, K, b):
    """Z of a uniaxial magnet with a field, on a rotated axis (nothing aligned with the
    cubature), against the 1-D integral in 30-digit arithmetic.  Round-off of the density
    itself is β·max|h|·ε (h is known to ε relative), which bounds the error of log Z."""
    mpmath = pytest.importorskip("mpmath")
    from scipy.spatial.transform import Rotation

    c = 1.3
    R = Rotation.from_euler("zyx", [0.3, 0.7, 0.2]).as_matrix()
    h = fp.QuadraticHamiltonian(matrix=R @ np.diag([0.0, 0.0, -2.0 * K]) @ R.T, field=R @ np.array([0.0, 0.0, -b]))
    g = fp.GibbsDensity(hamiltonian=h, beta=beta, radius=c)
    mpmath.mp.dps = 30
    shift = g.h_shift
    z = 2 * mpmath.pi * c * c * mpmath.quad(lambda s: mpmath.exp(-beta * (-K * c * c * s * s - b * c * s - shift)), [-1, -0.5, 0, 0.5, 1])
    hmax = K * c * c + abs(b) * c
    assert abs(g.log_z - float(mpmath.log(z))) <= 8 * (1 + beta * hmax) * np.finfo(float).eps


def test_gibbs_density_is_lazy_and_integrates_to_one():
    g = fp.GibbsDensity(hamiltonian=fp.rigid_body([1, 2, 3]), beta=16.0, radius=1.0)
    assert "_cubature" not in g.__dict__  # nothing computed until asked
    assert g.expectation(lambda P: np.ones(len(P))) == pytest.approx(1.0, rel=1e-14)


@pytest.mark.parametrize("beta, radius", [(1e6, 1.0), (1000.0, 1000.0)])
def test_gibbs_normaliser_out_of_reach_is_a_solver_error(beta, radius):
    """The peak narrower than the first nodes: log Z came out inf and the density 0, silently."""
    h = fp.QuadraticHamiltonian(matrix=np.zeros((3, 3)), field=[-1.0, 0.0, 0.0]) if radius == 1.0 else fp.rigid_body([1, 2, 3])
    with pytest.raises(fp.SolverError, match="out of reach"):
        fp.GibbsDensity(hamiltonian=h, beta=beta, radius=radius).log_z


def test_truncation_feedback_at_high_peclet_number_is_not_converged():
    """Noise-matched dissipation with a strong indefinite A and weak anisotropic noise: at lmax 32
    the spectral tail was 1e-5, the error 4.7e-3, and tol = 1e-4 was met 'converged'.  The
    block Gauss-Seidel estimate of the truncation error sees the feedback of the dropped degrees."""
    A = np.array([[-34.754, 19.927, -26.582], [19.927, -148.345, 58.185], [-26.582, 58.185, -30.93]])
    V = np.array([[-0.1283, -0.2421, 0.0143], [0.0341, -0.015, 0.0518], [-0.6596, 0.3816, 0.5445]])
    m = fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=A), noise=fp.Noise(vectors=V), dissipation=fp.Dissipation(0.1, "noise-matched"))
    for L in (32, 40):
        r = fp.FokkerPlanckProblem(m, lmax=L, tol=1e-4).steady_state()
        assert r.counters["truncation_error"] >= r.error_vs_exact  # conservative where it matters
        assert r.converged == (r.error_vs_exact <= 1e-4), (L, r.error_vs_exact, r.counters)


def test_a_second_invariant_law_is_found_even_when_the_lu_succeeds():
    """One noise vector along a principal axis of the rigid body: the noise vanishes at ±e₁,
    an equilibrium of the drift, so point masses there are invariant too.  The LU succeeded
    (the second zero eigenvalue is 1e-16, not exactly 0) and the steady state said converged
    while the spectrum said "not unique"; both say it now.  Dense eigenvalues are the referee."""
    for vec, unique in (([[0.5, 0.0, 0.0]], False), ([[0.3, 0.4, 0.5]], True)):
        m = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise(vectors=vec))
        p = fp.FokkerPlanckProblem(m, lmax=12)
        ev = np.linalg.eigvals(p.operator.matrix.toarray()[1:, 1:])
        assert (np.min(np.abs(ev)) > 1e-6) == unique
        if unique:
            assert p.steady_state().converged
        else:
            with pytest.raises(fp.SolverError, match="not unique"):
                p.steady_state()
