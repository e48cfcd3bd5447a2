"""The frozen results of the magnet façade (docs/maths.md §15.3)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["MagnetisationResult", "PeriodicStateResult", "RelaxationResult", "SusceptibilityResult"]


# -- results -------------------------------------------------------------------------------
@dataclass(frozen=True)
class MagnetisationResult:
    """⟨m⟩ (3,) from the steady state, and from the Gibbs law by adaptive cubature (``gibbs``);
    ``error`` = |⟨m⟩ - gibbs|; ``converged``: the steady state converged and error ≤ tolerance."""

    mean: np.ndarray
    gibbs: np.ndarray
    error: float
    converged: bool
    tolerance: float
    lmax: int
    wall_time_s: float
    message: str


@dataclass(frozen=True)
class RelaxationResult:
    """Relaxation of A = m·``direction``: times in seconds and in τ_N (``*_reduced``).

    ``eigenvalues`` [1/s] (k,) the slowest nonzero eigenvalues of 𝓛 (:meth:`FokkerPlanckProblem.spectrum`;
    none with k = 0); ``relaxation_time`` = 1/|Re λ₁| [s] (nan with k = 0); ``block_eigenvalues`` [1/s] (p,) the
    precision-limited slow eigenvalues of the block of 𝓛 that A reads (Dirichlet form; module docstring); ``integral_time`` τ_int and ``effective_time`` τ_ef [s] of A;
    ``variance`` var(A) at equilibrium; ``slow_modes`` p, the precision-limited modes split off (module
    docstring); ``errors`` the estimated relative errors {"spectrum", "integral_time", "effective_time"}.
    ``converged``: spectrum, steady state and the τ_int solve all right to ``tolerance``.
    """

    direction: np.ndarray
    eigenvalues: np.ndarray
    relaxation_time: float
    block_eigenvalues: np.ndarray
    integral_time: float
    effective_time: float
    eigenvalues_reduced: np.ndarray
    integral_time_reduced: float
    effective_time_reduced: float
    variance: float
    slow_modes: int
    errors: dict
    converged: bool
    tolerance: float
    lmax: int
    wall_time_s: float
    message: str


@dataclass(frozen=True)
class SusceptibilityResult:
    """χ(ω) = χ′ - iχ″ of A = m·``direction`` to a probe field along it, at angular ``frequencies`` ω [rad/s].

    ``reduced`` (n,) complex: the response of ⟨A⟩ per unit ξ₁ = μB₁/kT (χ̃(0) = var A); ``volume`` (n,) complex:
    μ₀M_s²V/(kT)·χ̃, the particle's dimensionless volume susceptibility; ``static`` = var(A) from the steady state;
    ``reduced_frequencies`` ωτ_N.  ``converged``: steady state and every solve right to ``tolerance``.
    """

    direction: np.ndarray
    frequencies: np.ndarray
    reduced_frequencies: np.ndarray
    reduced: np.ndarray
    volume: np.ndarray
    static: float
    method: str
    slow_modes: int
    error: float
    converged: bool
    tolerance: float
    lmax: int
    wall_time_s: float
    message: str


@dataclass(frozen=True)
class PeriodicStateResult:
    """The periodic state under B(t) = B₀ + B₁(e cos ωt + e′ sin ωt) (harmonic balance; :meth:`MagnetProblem.periodic_state`).

    ``direction`` e, ``sine_direction`` e′ (None: linear polarisation); ``harmonics`` (K + 1, 3) complex: the Fourier
    coefficients m_k of ⟨m⟩(t) = Σ_{|k|≤K} m_k e^{ikωt} (m_{-k} = m̄_k), k = 0 … K; ``times`` (n,) [s] one period,
    ``mean`` (n, 3) ⟨m⟩(t), ``field`` (n, 3) B(t) [T] (the loop is ``mean @ e`` against ``field @ e``);
    ``loss_per_cycle`` [J] = -μ∮⟨m⟩·dB = -2πμB₁[Im(e·m₁) + Re(e′·m₁)] ≥ 0, ``loss_power`` [W] its rate (× ω/2π);
    ``harmonic_tail`` ‖P_K‖/‖P₀‖; ``rounding`` the rounding sensitivity of the harmonic system's solve (statistical
    condition estimation, :func:`fokker_planck.spectral.sphere.steady.rounding_sensitivity`); ``residual`` of the harmonic system;
    ``symmetric`` whether it was solved on the half-period-symmetric sector; ``unknowns`` its size; ``truncation``
    the truncation error in lmax of the harmonics (docs/maths.md §9.4).
    ``converged``: tail, residual, rounding and truncation ≤ tol.
    """

    direction: np.ndarray
    amplitude: float
    frequency: float
    harmonics: np.ndarray
    times: np.ndarray
    mean: np.ndarray
    field: np.ndarray
    loss_per_cycle: float
    loss_power: float
    harmonic_count: int
    harmonic_tail: float
    rounding: float
    residual: float
    converged: bool
    tolerance: float
    lmax: int
    wall_time_s: float
    message: str
    sine_direction: np.ndarray | None = None
    symmetric: bool = False
    unknowns: int = 0
    truncation: float = math.nan
