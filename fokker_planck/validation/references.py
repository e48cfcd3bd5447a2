"""The references the samples are compared with: densities given by spectral coefficients
(the solver's, or the exact law projected), and laws known in closed form.

* :class:`Reference`: what the statistics need of a density on S²_c, its moments
  ⟨Y_lm⟩ (l ≤ degree), its bin probabilities, and the law of h under it;
* :func:`exact_reference`: the exact invariant law of docs/maths.md §5 as a Reference;
* :func:`rigid_body_uniform_energy_cdf`: the law of the rigid body's energy h under the
  uniform measure, by a 1-D integral (its density has a log singularity at the saddle energy);
* :func:`backward_means`: ⟨A⟩(t) from a point start (all paths at one Π₀) by the backward equation;
* :func:`heavy_top_gamma_laws`: two candidate Γ-marginals of the dissipative heavy top, the
  paper's §3 law and the marginal of the joint Gibbs law (the fibre integral of
  :func:`_log_fibre_gibbs`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fokker_planck.geometry.harmonics import SphereBasis
from fokker_planck.geometry.quadrature import sphere_quadrature
from fokker_planck.systems.laws import exact_invariant_density
from fokker_planck.systems.model import HeavyTop, Model
from fokker_planck.validation.statistics import BinGrid, EnergyLaw, moment_reference

__all__ = ["Reference", "exact_reference", "rigid_body_uniform_energy_cdf", "GammaLaws", "heavy_top_gamma_laws", "backward_means"]


# -- reference quantities of a density given by coefficients --------------------------
class Reference:
    """What the statistics need of a density: moments, bin probabilities, energy law."""

    def __init__(self, *, name: str, x: np.ndarray, lmax: int, radius: float, hamiltonian, degree: int, bins: BinGrid, with_energy: bool = True) -> None:
        self.name = name
        self.x, self.lmax, self.radius = x, lmax, radius
        self.moments = moment_reference(x, lmax, degree, radius)
        self.bin_probs = bins.probabilities(x, lmax, radius)
        self.energy = EnergyLaw(hamiltonian, x, lmax, radius) if with_energy else None


def exact_reference(model: Model, *, degree: int, bins: BinGrid, lmax: int = 64) -> Reference | None:
    """The exact law of docs/maths.md §5 as a Reference (projected at degree ``lmax``: entire functions)."""
    exact = exact_invariant_density(model)
    if exact is None:
        return None
    basis = SphereBasis(lmax=lmax, radius=model.radius, extra_degree=0)
    x = basis.analysis(exact(basis.points))
    return Reference(name="exact", x=x, lmax=lmax, radius=model.radius, hamiltonian=model.hamiltonian, degree=degree, bins=bins)


def rigid_body_uniform_energy_cdf(E: np.ndarray, inertia, radius: float, nodes: int = 4000) -> np.ndarray:
    """P(h < E) under the uniform law on S²_c for h = ½ Σ Π_i²/I_i, I₁ ≠ I₂, by a 1-D integral.

    At height Π₃ = s, h < E ⇔ cos²φ (1/I₁ - 1/I₂) < q(s) with q = (2E - s²/I₃)/(c² - s²) - 1/I₂;
    the fraction of longitudes with cos²φ < t is 1 - (2/π) arccos √t; and dA = c ds dφ.
    """
    I1, I2, I3 = (float(v) for v in inertia)
    c = float(radius)
    # split [-c, c] into panels, each with a Gauss–Legendre rule: the integrand has square-root kinks
    n_panels = 40
    g, w = np.polynomial.legendre.leggauss(max(2, int(nodes) // n_panels))
    panels = np.linspace(-c, c, n_panels + 1)
    E = np.atleast_1d(np.asarray(E, dtype=float))
    out = np.zeros_like(E)
    k = 1.0 / I1 - 1.0 / I2
    for a, b in zip(panels[:-1], panels[1:]):
        s = 0.5 * (b - a) * g + 0.5 * (a + b)
        ws = 0.5 * (b - a) * w
        rho2 = np.maximum(c * c - s * s, 1e-300)
        q = (2 * E[:, None] - s[None, :] ** 2 / I3) / rho2[None, :] - 1.0 / I2
        if k > 0:
            t = q / k
            frac = np.where(t <= 0, 0.0, np.where(t >= 1, 1.0, 1 - 2 / np.pi * np.arccos(np.sqrt(np.clip(t, 0, 1)))))
        else:  # cos²φ·k < q with k < 0  ⇔  cos²φ > q/k
            t = q / k
            frac = np.where(t <= 0, 1.0, np.where(t >= 1, 0.0, 2 / np.pi * np.arccos(np.sqrt(np.clip(t, 0, 1)))))
        out += frac @ ws
    return out / (2 * c)


# -- the heavy top's Γ-marginals -----------------------------------------------------------
@dataclass(frozen=True)
class GammaLaws:
    """Two candidate Γ-marginals of the dissipative heavy top (θ > 0) on a quadrature of S².

    ``points`` (n, 3), ``weights`` (n,): :func:`~fokker_planck.geometry.quadrature.sphere_quadrature`;
    ``claimed`` (n,): the paper's §3 law ∝ exp(-2θ mg Γ·χ/σ²), written exp(κ(Γ·μ - 1)) with
    μ = -χ/|χ|, κ = 2θ mg|χ|/σ², and σ² taken as tr(S)/3 (S = σᵀσ);
    ``gibbs`` (n,): the Γ-marginal of the joint Gibbs law exp(-βh) on the orbit, β = 2θ/σ²;
    both normalised so that Σ weights · density = 1.
    """

    kappa: float
    points: np.ndarray
    weights: np.ndarray
    claimed: np.ndarray
    gibbs: np.ndarray


def heavy_top_gamma_laws(ht: HeavyTop) -> GammaLaws:
    """The :class:`GammaLaws` of ``ht`` on the quadrature of degree 64."""
    sig = ht.sigma
    S = sig.T @ sig
    s2 = np.trace(S) / 3
    kappa = 2 * ht.theta * ht.mg * np.linalg.norm(ht.chi) / s2
    pts, w = sphere_quadrature(n=64)
    mu = -ht.chi / np.linalg.norm(ht.chi)
    dens = np.exp(kappa * (pts @ mu - 1))
    dens /= np.sum(w * dens)
    # the Γ-marginal the joint Gibbs law exp(-βh) on the orbit would have (β = 2θ/σ²): the
    # fibre Π = (Π·Γ)Γ + p, p ⊥ Γ, integrated in closed form (a 2-D Gaussian integral)
    beta = 2 * ht.theta / s2
    gdens = np.exp(_log_fibre_gibbs(pts, ht, beta, casimir=1.0) - np.log(np.sum(w * np.exp(_log_fibre_gibbs(pts, ht, beta, casimir=1.0)))))
    return GammaLaws(kappa=kappa, points=pts, weights=w, claimed=dens, gibbs=gdens)


def _log_fibre_gibbs(G: np.ndarray, ht: HeavyTop, beta: float, *, casimir: float) -> np.ndarray:
    """log ∫ exp(-β h(Π, Γ)) d²p over the fibre Π = cΓ + p, p ⊥ Γ (|Γ| = 1), up to a constant.

    With A = I⁻¹ and an orthonormal basis (e₁, e₂) of Γ⊥: Q = [eᵢ·Aeⱼ], g = [eᵢ·AΓ] c, and
    ∫ exp(-β/2 (c²Γ·AΓ + 2p·g + p·Qp)) d²p = (2π/β) det(Q)^{-1/2} exp(-β/2 (c²Γ·AΓ - g·Q⁻¹g)).
    """
    A = ht.inverse_inertia
    a = np.where(np.abs(G[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    e1 = np.cross(G, a)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(G, e1)
    E = np.stack([e1, e2], axis=1)  # (n, 2, 3)
    Q = np.einsum("nia,ab,njb->nij", E, A, E)
    g = casimir * np.einsum("nia,ab,nb->ni", E, A, G)
    sol = np.linalg.solve(Q, g[..., None])[..., 0]
    quad = casimir**2 * np.einsum("na,ab,nb->n", G, A, G) - np.einsum("ni,ni->n", g, sol)
    return -0.5 * beta * quad - 0.5 * np.log(np.linalg.det(Q)) - beta * ht.mg * G @ ht.chi


# -- a point start: the backward equation ------------------------------------------------------
def backward_means(matrix, a: np.ndarray, start: np.ndarray, times, *, lmax: int) -> tuple[np.ndarray, np.ndarray]:
    """⟨A⟩(t) = E[A(Π_t) | Π₀ = ``start``] at ``times`` (T,), and the spectral tails of the backward functions (T,).

    With the real orthonormal harmonics Y_k on S²_c (∫ Y_j Y_k dA = c² δ_jk), a density x evolves as ẋ = Gx
    (``matrix`` G, the generator on coefficients), the point mass at Π₀ has x₀ = Y(Π₀)/c² and A = Σ a_k Y_k
    has ⟨A⟩ = c² a·x; so ⟨A⟩(t) = c² a·e^{tG}x₀ = (e^{tGᵀ}a)·Y(Π₀): the backward function w(t) = e^{tGᵀ}a
    (exact, by expm_multiply) evaluated at Π₀.  No delta is ever resolved: w(t) is smooth, and its
    truncation at lmax is judged by its spectral tail.  At t = 0 it is A(Π₀) itself.
    """
    import scipy.sparse.linalg as spla

    from fokker_planck.geometry.harmonics import real_harmonics
    from fokker_planck.geometry.resolution import spectral_tail

    GT = matrix.T.tocsr()
    Y = real_harmonics(lmax=lmax, points=np.asarray(start, dtype=float)[None, :])[0]
    w, t0 = np.asarray(a, dtype=float), 0.0
    values, tails = [], []
    for t in times:
        if t > t0:
            w = spla.expm_multiply((t - t0) * GT, w)
        t0 = t
        values.append(float(w @ Y))
        tails.append(spectral_tail(w, lmax))
    return np.array(values), np.array(tails)
