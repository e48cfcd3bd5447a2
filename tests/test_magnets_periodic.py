"""Periodic states under AC and rotating fields (issue 11; MagnetProblem.periodic_state, docs/maths.md §15.6):
the harmonic balance against a brute-force time integration, its quasi-static limit ω → 0 (⟨m⟩(t) follows the
equilibrium curve), its linear-response limit B₁ → 0 at 20 kT (the first harmonic is ½ξ₁χ̃(ω) of the
susceptibility, an independent code path with the slow-mode split), and a rotating field about the easy axis
against the stationary state of the rotating frame."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse.linalg as spla
from scipy.integrate import solve_ivp

from fokker_planck import magnets as mg
from fokker_planck.magnets import response as magnet_response
from fokker_planck.errors import InvalidParameterError
from fokker_planck.spectral.sphere.operator import rotation_generators

from .test_magnets import KT, uniaxial


def _m_of(P: mg.MagnetProblem, X: np.ndarray) -> np.ndarray:
    """⟨m⟩ (…, 3) of coefficient vectors X (size, …) (c = 1)."""
    a = np.array([magnet_response._unit_coefficients(P.lmax, u) for u in np.eye(3)])
    return (a @ X).T


def test_periodic_state_equals_brute_force_time_integration():
    """2 kT, a static field at 45° (no symmetry: the whole block), ξ₁ = 1 along the axis, ωτ_N = 0.5: Radau
    (rtol 1e-11) from the steady state of B₀ for 6 periods; the transient decays as e^{-λ₁t} with λ₁τ_N ≥ 0.4 at
    this barrier (the low-barrier series), e^{-25} after 5 periods, so the last period is the periodic state to
    the integrator's accuracy (1e-9 allowed for its accumulated error)."""
    m = uniaxial(2.0, damping=0.3, xi=0.5, field_dir=(1.0, 0.0, 1.0))
    P = mg.MagnetProblem(m, lmax=16)  # the same truncated system for both (lmax auto is 26; 16 keeps Radau quick)
    w, B1, e = 0.5 / m.neel_time, KT / m.moment, np.array([0.0, 0.0, 1.0])
    r = P.periodic_state(amplitude=B1, frequency=w, direction=e, points=64)
    assert r.residual <= 1e-12 and r.harmonic_tail <= 1e-10 and r.rounding <= 1e-12 and not r.symmetric, r.message
    L0, L1 = P.problem.operator.matrix.tocsr(), P._field_drift(B1 * e).tocsr()
    om = w * P.mapping.time_unit
    period = 2 * np.pi / om
    sol = solve_ivp(lambda t, x: L0 @ x + math.cos(om * t) * (L1 @ x), (0.0, 6 * period), P._steady[1], method="Radau",
                    jac=lambda t, x: (L0 + math.cos(om * t) * L1).tocsc(), rtol=1e-11, atol=1e-13,
                    t_eval=5 * period + r.times / P.mapping.time_unit)
    assert sol.success
    assert np.max(np.abs(_m_of(P, sol.y) - r.mean)) <= 1e-9
    assert np.max(np.abs(r.mean[:, 2] - np.mean(r.mean[:, 2]))) > 1e-2  # a real oscillation, not a trivial agreement


def test_quasi_static_limit_follows_the_equilibrium_curve():
    """ω ≪ λ₁ (2 kT, λ₁τ_N ≈ 0.5; ωτ_N = 1e-3 and 2.5e-4): ⟨m⟩(t) = ⟨m⟩_eq(B(t)) + O(ω) (the Gibbs law at the
    instantaneous field, by cubature): the deviation is first order in ω, so it shrinks 4x when ω does (to O(ω))."""
    m = uniaxial(2.0, damping=0.3, xi=0.5, field_dir=(1.0, 0.0, 1.0))
    P = mg.MagnetProblem(m, lmax="auto")
    B1, e = KT / m.moment, (0.0, 0.0, 1.0)
    dev = []
    for wt in (1e-3, 2.5e-4):
        r = P.periodic_state(amplitude=B1, frequency=wt / m.neel_time, direction=e, points=32)
        assert r.converged, r.message
        eq, qerr, _ = mg.gibbs_magnetisation(m, r.field)
        assert np.all(qerr <= 1e-10)
        dev.append(float(np.max(np.abs(r.mean - eq))))
    assert dev[1] <= 2.5e-4 * 2  # O(ω) with an O(1) constant (the lag is about 1.1 ωτ_N here)
    assert dev[0] / dev[1] == pytest.approx(4.0, rel=4e-3)


@pytest.mark.parametrize("direction", [(0.0, 0.0, 1.0), (1.0, 0.0, 1.0)])
def test_linear_response_limit_at_20kT(direction):
    """20 kT, B₀ = 0, ωτ_N = 0.1 (the issue's target, far above the inter-well rate λ₁τ_N ≈ 2e-7), ξ₁ = 1e-3 along the
    axis and at 45°: the half-period symmetry removes the inter-well mode, the state is converged, and its first
    harmonic along e is ½ξ₁χ̃(ω) of the susceptibility (fluctuation–dissipation resolvent with the slow split) to
    O(ξ₁²) relative (B₀ = 0: no even orders); the mean is zero by the symmetry."""
    m = uniaxial(20.0, damping=1.0)
    P = mg.MagnetProblem(m, lmax="auto")
    xi1, w = 1e-3, 0.1 / m.neel_time
    r = P.periodic_state(amplitude=xi1 * KT / m.moment, frequency=w, direction=direction)
    assert r.converged and r.symmetric and r.rounding <= 1e-10, r.message
    e = np.asarray(direction) / np.linalg.norm(direction)
    chi = P.susceptibility(np.array([w]), direction=e, method="fdt")
    assert chi.converged, chi.message
    assert abs((e @ r.harmonics[1]) / (0.5 * xi1 * chi.reduced[0]) - 1) <= 10 * xi1**2
    assert np.max(np.abs(r.harmonics[0])) <= 1e-12


def test_rotating_field_about_the_axis_is_stationary_in_the_rotating_frame():
    """B₀ along the easy axis, B₁(e₁ cos ωt + e₂ sin ωt) in the plane ⟂ it: in the frame rotating with the field the
    generator is 𝓛(B₀ + B₁e₁) + ωL₃ (docs/maths.md §15.6), time independent; its steady state W (one sparse solve)
    gives ⟨m⟩(t) = R₃(ωt)⟨m⟩_W in the laboratory.  The loss per cycle equals -μ∮⟨m⟩·dB on the loop (periodic
    trapezoid rule, spectrally accurate) and is the torque's work, > 0."""
    m = uniaxial(2.0, damping=0.3, xi=0.5)
    P = mg.MagnetProblem(m, lmax="auto")
    w, B1 = 0.7 / m.neel_time, 1.5 * KT / m.moment
    e1, e2 = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    r = P.periodic_state(amplitude=B1, frequency=w, direction=e1, sine_direction=e2)
    assert r.converged, r.message
    om = w * P.mapping.time_unit
    G = (P.problem.operator.matrix + P._field_drift(B1 * e1) + om * rotation_generators(P.lmax)[2]).tolil()
    G[0, :] = 0.0
    G[0, 0] = 1.0
    rhs = np.zeros(G.shape[0])
    rhs[0] = 1 / math.sqrt(4 * math.pi)
    mw = _m_of(P, spla.spsolve(G.tocsc(), rhs))
    ph = w * r.times
    lab = np.stack([np.cos(ph) * mw[0] - np.sin(ph) * mw[1], np.sin(ph) * mw[0] + np.cos(ph) * mw[1], np.full_like(ph, mw[2])], axis=1)
    assert np.max(np.abs(r.mean - lab)) <= 1e-12
    dBdt = B1 * w * (-np.sin(ph)[:, None] * e1 + np.cos(ph)[:, None] * e2)
    loop = -m.moment * np.sum(np.einsum("ij,ij->i", r.mean, dBdt)) * (r.times[1] - r.times[0])
    assert loop == pytest.approx(r.loss_per_cycle, rel=1e-10) and r.loss_per_cycle > 0
    assert np.allclose(r.field[0], m.field + B1 * e1, rtol=0, atol=1e-15) and r.sine_direction is not None


@pytest.mark.parametrize("xi,sine", [(2.0, None), (0.0, (0.0, 1.0, 0.0))])
def test_inter_well_mode_at_a_high_barrier_is_reported_not_converged(xi, sine):
    """20 kT with B₀ ≠ 0 along the axis and an AC field along it (no symmetry), or a field rotating about the axis
    (a symmetry that keeps the wells: the sense of rotation tells them apart): the inter-well mode is in the
    harmonic system, its rounding sensitivity (≈ ε‖𝓛‖/λ₁ ≫ tol) is measured and the state is NOT CONVERGED,
    saying why."""
    m = uniaxial(20.0, damping=1.0, xi=xi)
    r = mg.MagnetProblem(m, lmax="auto").periodic_state(amplitude=KT / m.moment, frequency=0.1 / m.neel_time,
                                                        direction=(0.0, 0.0, 1.0) if sine is None else (1.0, 0.0, 0.0), sine_direction=sine)
    assert not r.converged and r.symmetric == (sine is not None) and r.rounding > 1e-10
    assert "slow inter-well mode" in r.message


def test_periodic_state_bad_input_is_named():
    P = mg.MagnetProblem(uniaxial(2.0), lmax=8)
    with pytest.raises(InvalidParameterError, match="sine_direction"):
        P.periodic_state(amplitude=1e-3, frequency=1e9, sine_direction=(0.0, 0.0, 0.0))
    with pytest.raises(InvalidParameterError, match="frequency"):
        P.periodic_state(amplitude=1e-3, frequency=0.0)


@pytest.mark.slow
def test_large_amplitude_20kT_converges_in_harmonics_and_degree():
    """20 kT, B₀ = 0, ξ₁ = 10 at 45° (a quarter of the anisotropy field), ωτ_N = 0.1: the state with K + 6 harmonics
    and at lmax + 8 agrees with the automatic one to 1e-9 (tol 1e-10, the densities resolved)."""
    m = uniaxial(20.0, damping=1.0)
    P = mg.MagnetProblem(m, lmax="auto")
    kw = dict(amplitude=10 * KT / m.moment, frequency=0.1 / m.neel_time, direction=(1.0, 0.0, 1.0), points=64)
    r = P.periodic_state(**kw)
    assert r.converged, r.message
    rK = P.periodic_state(**kw, harmonics=r.harmonic_count + 6)
    rL = mg.MagnetProblem(m, lmax=P.lmax + 8).periodic_state(**kw)
    assert np.max(np.abs(rK.mean - r.mean)) <= 1e-9 and np.max(np.abs(rL.mean - r.mean)) <= 1e-9


def test_a_drive_too_strong_for_the_harmonic_balance_is_not_converged_and_says_what_works():
    """μB₁/kT ≈ 14 at ωτ_N = 0.14 (0.1 T at 15.9 MHz on the uniaxial case): the harmonics needed pass the direct
    solve's size and the preconditioned GMRES fails.  Before: overflow warnings, then numpy's "SVD did not converge"."""
    m = mg.Magnet(anisotropy=mg.UniaxialAnisotropy(k1=1.1e4), volume=1.2e-24, saturation_magnetisation=4.8e5,
                  temperature=300.0, damping=0.3, field=[0.005, 0.0, 0.008660254037844387])
    with np.errstate(all="raise"):  # no overflow on the way either
        r = mg.MagnetProblem(m, lmax=8).periodic_state(amplitude=0.1, frequency=2 * math.pi * 1.5915e7)
    assert not r.converged and "\n" not in r.message
    assert "too strong" in r.message and "--ac" in r.message and "sampler" in r.message
    assert np.all(np.isnan(r.harmonics))  # no number is reported as the state
