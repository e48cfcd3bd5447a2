"""Magnetic nanoparticles (issue 11): the SI mapping both ways, and the results magnet users compute
checked against formulas no one here computed (docs/maths.md §15).

Reference values are computed in this file from their own formulas with scipy.integrate.quad:
the exact integral relaxation time of the axially symmetric diffusion (Coffey et al., PRE 49, 1869
(1994); Garanin, PRE 54, 3250 (1996)), derived again in docs/maths.md §15.4, with or without a
field along the axis; the effective time; the low-barrier series of λ₁ and Brown's high-barrier
asymptote; the Gibbs moments.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

import fokker_planck as fp
from fokker_planck import magnets as mg
from fokker_planck.errors import InvalidParameterError, InvalidTypeError

T = 300.0
KT = mg.BOLTZMANN * T
MS = 4.8e5  # A/m (magnetite)


def uniaxial(barrier: float, *, damping: float = 1.0, xi: float = 0.0, axis=(0.0, 0.0, 1.0), field_dir=None, k1: float = 1e4) -> mg.Magnet:
    """A uniaxial particle with K₁V/kT = ``barrier`` and μB/kT = ``xi`` along ``field_dir`` (default the axis)."""
    V = barrier * KT / k1
    d = np.asarray(axis if field_dir is None else field_dir, float)
    B = xi * KT / (MS * V) * d / np.linalg.norm(d)
    return mg.Magnet(anisotropy=mg.UniaxialAnisotropy(k1=k1, axis=axis), volume=V, saturation_magnetisation=MS, temperature=T, damping=damping, field=B)


# -- exact one-dimensional references (z = cos ϑ, time in τ_N: the diffusion is (1/2τ_N) Δ) --------------
def q(f, a, b, **kw):
    return quad(f, a, b, epsabs=0.0, epsrel=1e-13, limit=400, **kw)[0]


def tau_int_zero_field(s: float) -> float:
    """τ_int/τ_N = ∫_{-1}^{1} (e^σ - e^{σz²})² e^{-σz²} / (1 - z²) dz / (2σ² ∫_{-1}^{1} z² e^{σz²} dz) (§15.4), scaled by e^{-σ}."""
    num = q(lambda z: (-math.expm1(-s * (1 - z * z))) ** 2 * math.exp(-s * z * z) / (1 - z * z), 0.0, 1.0)
    den = q(lambda z: z * z * math.exp(-s * (1 - z * z)), 0.0, 1.0)
    return math.exp(s) * num / (2 * s * s * den)


def tau_int_axial(s: float, xi: float) -> float:
    """τ_int/τ_N = (2/var) ∫ Φ(z)² / ((1 - z²) p(z)) dz, p ∝ exp(σz² + ξz), Φ(z) = ∫_{-1}^{z} (y - ⟨z⟩) p(y) dy (§15.4)."""
    e0 = s + abs(xi)
    w = lambda z: math.exp(s * z * z + xi * z - e0)  # noqa: E731
    Z = q(w, -1, 1, points=[0.0])
    mean = q(lambda z: z * w(z), -1, 1, points=[0.0]) / Z
    var = q(lambda z: (z - mean) ** 2 * w(z), -1, 1, points=[0.0]) / Z

    def Phi(z):
        return q(lambda y: (y - mean) * w(y), -1, z) / Z

    return 2 * q(lambda z: Phi(z) ** 2 / ((1 - z * z) * w(z) / Z), -1, 1, points=[0.0]) / var


def tau_ef_zero_field(s: float) -> float:
    """τ_ef/τ_N = 2⟨z²⟩/(1 - ⟨z²⟩): C(0) = ⟨z²⟩, -C'(0) = ½⟨1 - z²⟩ (the Dirichlet form of §15.4)."""
    z2 = q(lambda z: z * z * math.exp(s * (z * z - 1)), 0, 1) / q(lambda z: math.exp(s * (z * z - 1)), 0, 1)
    return 2 * z2 / (1 - z2)


# -- 1. the mapping ------------------------------------------------------------------------------
MAGNETS = {
    "uniaxial oblique axis, field": lambda: mg.Magnet(anisotropy=mg.UniaxialAnisotropy(k1=2e4, axis=(1.0, 2.0, 2.0)), volume=2e-24,
                                                      saturation_magnetisation=MS, temperature=310.0, damping=0.05, field=(0.01, -0.02, 0.005)),
    "cubic K1 > 0, K2": lambda: mg.Magnet(anisotropy=mg.CubicAnisotropy(k1=4.8e4, k2=1e4, axes=_rotation(0.3, 0.5)), volume=1e-24,
                                          saturation_magnetisation=1.7e6, temperature=300.0, damping=0.2, field=(0.0, 0.01, 0.02)),
    "cubic K1 < 0": lambda: mg.Magnet(anisotropy=mg.CubicAnisotropy(k1=-1.1e4), volume=4e-24, saturation_magnetisation=MS,
                                      temperature=300.0, damping=0.1),
    "tensor": lambda: mg.Magnet(anisotropy=mg.TensorAnisotropy(tensor=[[1e4, 2e3, 0], [2e3, -3e4, 1e3], [0, 1e3, 5e3]]), volume=3e-24,
                                saturation_magnetisation=MS, temperature=250.0, damping=1.5, field=(0.02, 0.0, 0.0), gyromagnetic_ratio=1.9e11),
}


def _rotation(a: float, b: float) -> np.ndarray:
    ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
    return np.array([[ca, -sa, 0], [sa, ca, 0], [0, 0, 1]]) @ np.array([[1, 0, 0], [0, cb, -sb], [0, sb, cb]])


def unit_points(n: int, seed: int = 7) -> np.ndarray:
    m = np.random.default_rng(seed).standard_normal((n, 3))
    return m / np.linalg.norm(m, axis=1, keepdims=True)


@pytest.mark.parametrize("name", sorted(MAGNETS))
@pytest.mark.parametrize("c,sigma", [(1.0, 1.0), (2.5, 0.3)])
def test_model_drift_is_the_landau_lifshitz_gilbert_rate(name, c, sigma):
    """The model's deterministic drift, in SI time, is the Landau–Lifshitz form -γ'[m × B_eff + α m × (m × B_eff)]
    computed from E(m) directly; the diffusion σ²/(2τ) is 1/(2τ_N); the issue's α = θc, τ_N = 1/σ² (model time)."""
    magnet = MAGNETS[name]()
    mm = magnet.model(radius=c, sigma=sigma)
    m = unit_points(64)
    rate = mm.model.drift(c * m) / (c * mm.time_unit)  # dm/dt = (1/c) dΠ/dt' · dt'/dt
    ref = magnet.llg_rate(m)
    assert np.max(np.abs(rate - ref)) <= 1e-12 * np.max(np.abs(ref))
    assert mm.model.dissipation.theta * c == pytest.approx(magnet.damping, rel=1e-15)
    assert mm.neel_time_model == pytest.approx(1 / sigma**2, rel=1e-14)
    assert sigma**2 / (2 * mm.time_unit) == pytest.approx(1 / (2 * magnet.neel_time), rel=1e-14)


@pytest.mark.parametrize("name", sorted(MAGNETS))
def test_gibbs_law_of_the_model_is_boltzmann(name):
    """βh(cm) = E(m)/kT + const with β = 2θ/σ² (the issue's βE = 2θh/σ²), and E = energy_unit · h."""
    magnet = MAGNETS[name]()
    mm = magnet.model(radius=1.7, sigma=0.6)
    m = unit_points(50)
    h = mm.model.hamiltonian.value(1.7 * m)
    beta = mm.model.gibbs_beta
    assert beta == pytest.approx(2 * mm.model.dissipation.theta / 0.6**2, rel=1e-15)
    d = beta * h - magnet.energy(m) / magnet.thermal_energy
    assert np.ptp(d) <= 1e-12 * np.max(np.abs(magnet.energy(m) / magnet.thermal_energy))
    assert np.max(np.abs(mm.energy_unit * h - magnet.energy(m))) <= 1e-12 * np.max(np.abs(magnet.energy(m)))


def test_neel_time_formula_and_the_damping_factor():
    """τ_N = μ(1 + α²)/(2αγkT) [s], by hand: μ = 4.8e5 · 1e-24 A m², γ = 1.76085963023e11, T = 300 K, α = 0.1."""
    m = mg.Magnet(anisotropy=mg.UniaxialAnisotropy(k1=1e4), volume=1e-24, saturation_magnetisation=4.8e5, temperature=300.0, damping=0.1)
    expected = 4.8e5 * 1e-24 * 1.01 / (2 * 0.1 * 1.76085963023e11 * 1.380649e-23 * 300.0)
    assert m.neel_time == pytest.approx(expected, rel=1e-15)
    assert m.neel_time == pytest.approx(3.3236e-9, rel=1e-4)  # 4.848e-19 / (3.5217e10 · 4.1419e-21)


@pytest.mark.parametrize("name", ["uniaxial oblique axis, field", "tensor"])
def test_si_to_model_to_si(name):
    magnet = MAGNETS[name]()
    for c, s in ((1.0, 1.0), (0.4, 2.0)):
        mm = magnet.model(radius=c, sigma=s)
        back = mg.Magnet.from_model(mm.model, time_unit=mm.time_unit, temperature=magnet.temperature, volume=magnet.volume,
                                    saturation_magnetisation=magnet.saturation_magnetisation)
        K = magnet.anisotropy.tensor
        assert np.max(np.abs(back.anisotropy.tensor - K)) <= 1e-12 * np.max(np.abs(K))
        assert np.max(np.abs(back.field - magnet.field)) <= 1e-12 * np.max(np.abs(magnet.field))
        assert back.damping == pytest.approx(magnet.damping, rel=1e-14)
        assert back.gyromagnetic_ratio == pytest.approx(magnet.gyromagnetic_ratio, rel=1e-14)
        assert back.neel_time == pytest.approx(magnet.neel_time, rel=1e-14)


def test_model_to_si_to_model():
    """A dimensionless model (h = ½Π·AΠ + b·Π, σ, θ, c) and a time unit give a magnet whose model is the same."""
    A = np.array([[0.3, 0.1, 0.0], [0.1, -2.0, 0.2], [0.0, 0.2, 0.5]])
    b = np.array([0.1, -0.4, 0.3])
    c, sigma, theta, tau = 1.3, 0.8, 0.25, 2e-9
    model = fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=A, field=b), noise=fp.Noise.isotropic(sigma), dissipation=fp.Dissipation(theta), radius=c)
    magnet = mg.Magnet.from_model(model, time_unit=tau, temperature=200.0, volume=5e-25, saturation_magnetisation=3e5)
    mm = magnet.model(radius=c, sigma=sigma)
    A2, b2 = mm.model.hamiltonian.quadratic_form()
    assert np.max(np.abs(A2 - A)) <= 1e-14 and np.max(np.abs(b2 - b)) <= 1e-14
    assert mm.model.dissipation.theta == pytest.approx(theta, rel=1e-14)
    assert mm.model.noise.isotropic_sigma == pytest.approx(sigma, rel=1e-14)
    assert mm.time_unit == pytest.approx(tau, rel=1e-14)


def test_bad_input_is_named():
    an = mg.UniaxialAnisotropy(k1=1e4)
    good = dict(anisotropy=an, volume=1e-24, saturation_magnetisation=MS, temperature=300.0, damping=0.1)
    for key, bad in (("volume", -1.0), ("temperature", 0.0), ("damping", 0.0), ("saturation_magnetisation", float("nan"))):
        with pytest.raises(InvalidParameterError, match=key.split("_")[0]):
            mg.Magnet(**{**good, key: bad})
    with pytest.raises(InvalidTypeError, match="field"):
        mg.Magnet(**good, field=(0.0, 1.0))
    with pytest.raises(InvalidTypeError, match="anisotropy"):
        mg.Magnet(**{**good, "anisotropy": 1e4})
    with pytest.raises(InvalidParameterError, match="axis"):
        mg.UniaxialAnisotropy(k1=1.0, axis=(0, 0, 0))
    with pytest.raises(InvalidParameterError, match="orthonormal"):
        mg.CubicAnisotropy(k1=1.0, axes=np.diag([1.0, 2.0, 1.0]))
    with pytest.raises(InvalidParameterError, match="symmetric"):
        mg.TensorAnisotropy(tensor=[[0, 1, 0], [0, 0, 0], [0, 0, 0]])
    with pytest.raises(TypeError):
        mg.Magnet(an, 1e-24, MS, 300.0, 0.1)  # keyword-only


def test_sampler_refuses_cubic_anisotropy():
    """The compiled sampler takes quadratic h only; cubic anisotropy is quartic: a clear refusal."""
    model = MAGNETS["cubic K1 < 0"]().model().model
    with pytest.raises(InvalidParameterError, match="quadratic Hamiltonian"):
        fp.sample(model, particles=4, dt=1e-3, t_end=1e-2, seed=1)


# -- 2. zero field, uniaxial: τ_int against the exact integral, τ_ef, λ₁ ------------------------------
@pytest.mark.parametrize("barrier", [1.0, 5.0, 10.0, 20.0, 40.0])
def test_integral_relaxation_time_exact_zero_field(barrier):
    """τ_int of m·u to 1e-10 (the issue's target) for barriers 1 to 40 kT; the 40 kT case needs the slow split."""
    P = mg.MagnetProblem(uniaxial(barrier, damping=1.0), lmax="auto", tol=1e-10)
    r = P.relaxation(k=0)
    assert r.converged, r.message
    assert r.integral_time_reduced == pytest.approx(tau_int_zero_field(barrier), rel=1e-10)
    assert r.integral_time == pytest.approx(r.integral_time_reduced * P.magnet.neel_time, rel=1e-14)
    assert r.effective_time_reduced == pytest.approx(tau_ef_zero_field(barrier), rel=1e-10)
    assert r.slow_modes == (1 if barrier >= 10 else 0)


def test_integral_relaxation_time_does_not_depend_on_damping_or_gauge():
    """At zero field the longitudinal relaxation is the 1D diffusion: τ_int/τ_N is the same for α = 0.05 and any (c, σ)."""
    ref = tau_int_zero_field(15.0)
    for damping, c, s in ((0.05, 1.0, 1.0), (1.0, 2.0, 0.5)):
        r = mg.MagnetProblem(uniaxial(15.0, damping=damping), lmax="auto", radius=c, sigma=s).relaxation(k=0)
        assert r.converged, r.message
        assert r.integral_time_reduced == pytest.approx(ref, rel=1e-10)


@pytest.mark.parametrize("barrier,xi", [(5.0, 1.0), (10.0, 2.0), (20.0, 4.0)])
def test_integral_relaxation_time_field_along_the_axis(barrier, xi):
    """Field along the axis (asymmetric wells, Brown–Aharoni geometry): τ_int against the 1D integral to 1e-9."""
    r = mg.MagnetProblem(uniaxial(barrier, xi=xi), lmax="auto").relaxation(k=0)
    assert r.converged, r.message
    assert r.integral_time_reduced == pytest.approx(tau_int_axial(barrier, xi), rel=1e-9)


@pytest.mark.parametrize("s", [1e-3, 1e-2, 0.1])
def test_lambda1_low_barrier_series(s):
    """λ₁τ_N = 1 - 2σ/5 + 48σ²/875 + O(σ³) (time in τ_N: λ₁τ_N → 1, the l = 1 rate of (1/2τ_N)Δ).
    The σ² coefficient is checked to within O(σ): |(λ₁τ_N - 1 + 2σ/5)/σ² - 48/875| ≤ σ/10."""
    r = mg.MagnetProblem(uniaxial(s), lmax=16).relaxation(k=1)
    assert r.converged, r.message
    lam = -r.eigenvalues_reduced[0].real
    assert abs((lam - 1 + 0.4 * s) / s**2 - 48 / 875) <= s / 10


@pytest.mark.parametrize("s", [20.0, 30.0, 40.0])
def test_lambda1_brown_high_barrier(s):
    """Brown (1963): λ₁τ_N ≈ (2/√π) σ^{3/2} e^{-σ} (time in τ_N as above), with a relative correction O(1/σ).
    The slow eigenvalue of the probe's block (Dirichlet form) is λ₁: checked against the spectrum at 20 kT."""
    P = mg.MagnetProblem(uniaxial(s), lmax="auto")
    r = P.relaxation(k=1 if s == 20.0 else 0)
    assert r.converged, r.message
    lam = -r.block_eigenvalues[0].real * P.magnet.neel_time
    brown = 2 / math.sqrt(math.pi) * s**1.5 * math.exp(-s)
    assert abs(lam / brown - 1) <= 1.5 / s
    if s == 20.0:
        assert r.block_eigenvalues[0] == pytest.approx(r.eigenvalues[0], rel=1e-10)


# -- 3. susceptibility --------------------------------------------------------------------------------
def gibbs_variance(P: mg.MagnetProblem, e) -> float:
    e = np.asarray(e, float) / np.linalg.norm(e)
    c = P.mapping.model.radius
    ex = P.problem.exact
    m1 = float(ex.expectation(lambda p: p @ e / c))
    m2 = float(ex.expectation(lambda p: (p @ e / c) ** 2))
    return m2 - m1 * m1


@pytest.mark.parametrize("direction", [(0, 0, 1), (1, 0, 0), (1, 2, 2)])
def test_static_susceptibility_is_the_equilibrium_variance(direction):
    """χ̃(ω → 0) = var(m·e) (fluctuation–dissipation), the variance from the Gibbs law by cubature; the direct
    resolvent ⟨A, (iω - 𝓛)⁻¹ 𝓛₁P∞⟩ with the probe's own generator agrees at all frequencies (8 kT: no slow split
    needed to 1e-9); the SI value is μ₀M_s²V/kT · χ̃."""
    magnet = uniaxial(8.0, damping=0.3, xi=1.5, field_dir=(1.0, 0.0, 1.0))
    P = mg.MagnetProblem(magnet, lmax="auto")
    w = np.concatenate([[0.0, 1e-9], np.logspace(-4, 3, 15)]) / magnet.neel_time
    chi = P.susceptibility(w, direction=direction)
    assert chi.converged, chi.message
    var = gibbs_variance(P, direction)
    assert chi.static == pytest.approx(var, rel=1e-10)
    assert chi.reduced[0] == pytest.approx(var, rel=1e-10)
    assert chi.reduced[1] == pytest.approx(var, rel=1e-5)
    direct = P.susceptibility(w, direction=direction, method="direct")
    assert np.max(np.abs(direct.reduced - chi.reduced)) <= 1e-9 * var
    scale = mg.MU_0 * MS**2 * magnet.volume / KT
    assert np.allclose(chi.volume, scale * chi.reduced, rtol=1e-15, atol=0)


def test_kramers_kronig():
    """χ′(ω₀) = (2/π) P∫₀^∞ ω χ″(ω)/(ω² - ω₀²) dω (χ(∞) = 0), by adaptive quadrature with a Cauchy weight, for the
    transverse probe in a field along the axis (a precessional resonance at α = 0.2), to 1e-8 of χ(0)."""
    magnet = uniaxial(6.0, damping=0.2, xi=2.0)
    P = mg.MagnetProblem(magnet, lmax="auto")
    e = (1.0, 0.0, 0.0)
    tn = magnet.neel_time

    def chi(x):  # x = ωτ_N
        return P.susceptibility(np.atleast_1d(x) / tn, direction=e).reduced[0]

    chi0 = chi(0.0).real
    top = 1e4
    for x0 in (0.05, 1.0, 40.0):
        f = lambda x: x * (-chi(x).imag) / (x + x0)  # noqa: E731  (χ″ = -Im χ)
        pv = quad(f, 0.0, top, weight="cauchy", wvar=x0, limit=400, epsabs=1e-12 * chi0, epsrel=1e-11)[0]
        tail = quad(lambda x: x * (-chi(x).imag) / (x * x - x0 * x0), top, np.inf, limit=200, epsabs=1e-12 * chi0)[0]
        kk = 2 / math.pi * (pv + tail)
        assert abs(kk - chi(x0).real) <= 1e-8 * chi0, (x0, kk, chi(x0).real)


def test_debye_limit_at_high_barrier():
    """At 30 kT, for ωτ_N ≪ 1, χ̃ = var [a/(1 + iω/λ₁) + 1 - a] (the slow mode and the static fast ones), with
    a = λ₁τ_int (τ_int = a/λ₁ + O((1 - a)τ_N)); a is 1 - O(1/σ²), so the Debye law alone is off by ~1e-3."""
    P = mg.MagnetProblem(uniaxial(30.0), lmax="auto")
    r = P.relaxation(k=0)
    lam = -r.block_eigenvalues[0].real
    a = lam * r.integral_time
    assert 0.99 < a < 1
    w = np.array([0.1, 1.0, 10.0]) * lam
    chi = P.susceptibility(w)
    assert chi.converged, chi.message
    two = chi.static * (a / (1 + 1j * w / lam) + 1 - a)
    assert np.max(np.abs(chi.reduced - two)) <= 1e-9 * chi.static


# -- 4. magnetisation and cubic anisotropy -----------------------------------------------------------
def test_magnetisation_is_langevin_without_anisotropy():
    """K = 0: ⟨m⟩ = L(ξ) B/|B|, L(ξ) = coth ξ - 1/ξ."""
    for xi in (0.5, 3.0):
        magnet = mg.Magnet(anisotropy=mg.TensorAnisotropy(tensor=np.zeros((3, 3))), volume=1e-24, saturation_magnetisation=MS, temperature=T,
                           damping=0.5, field=xi * KT / (MS * 1e-24) * np.array([0.6, 0.0, 0.8]))
        r = mg.MagnetProblem(magnet, lmax="auto").magnetisation()
        assert r.converged, r.message
        L = 1 / math.tanh(xi) - 1 / xi
        assert np.max(np.abs(r.mean - L * np.array([0.6, 0.0, 0.8]))) <= 1e-10


@pytest.mark.parametrize("k1", [2e4, -2e4])
def test_cubic_anisotropy_steady_state_and_relaxation(k1):
    """Quartic h through the general-h assembly: the steady state is the Gibbs law (no aliasing), ⟨m⟩ matches
    the Gibbs law in a field, and τ_int, τ_ef converge."""
    V = 6.0 * KT / abs(k1)  # |K₁|V/kT = 6
    magnet = mg.Magnet(anisotropy=mg.CubicAnisotropy(k1=k1, axes=_rotation(0.2, 0.4)), volume=V, saturation_magnetisation=MS, temperature=T,
                       damping=0.5, field=1.0 * KT / (MS * V) * np.array([0.0, 0.6, 0.8]))
    P = mg.MagnetProblem(magnet, lmax="auto")
    st = P.problem.steady_state()
    assert st.converged and st.error_vs_exact < 1e-10, st.message
    mag = P.magnetisation()
    assert mag.converged and mag.error < 1e-10, mag.message
    r = P.relaxation(k=0, direction=(0, 0, 1))
    assert r.converged, r.message
    assert 0 < r.effective_time_reduced <= r.integral_time_reduced or r.integral_time_reduced > 0


# -- 5. the fast paths: the curve from the Gibbs law, χ(ω) from a reduced model ----------------------------
def test_magnetisation_curve_gibbs_equals_steady_states():
    """The curve's ⟨m⟩ (Gibbs law by product cubature) equals the steady state of Brown's equation at every
    field of a short curve (12 kT, field at 30° to the axis, α = 0.3) to 1e-10, and the curve's own checks pass."""
    d = np.array([0.5, 0.0, math.sqrt(3) / 2])
    magnet = uniaxial(12.0, damping=0.3)
    B = np.outer(np.linspace(0.0, 6.0, 5) * KT / magnet.moment, d)
    r = mg.magnetisation_curve(magnet, B)
    assert r.converged, r.message
    assert len(r.checked) == 3 and np.all(r.steady_error <= 1e-10)
    s = mg.magnetisation_curve(magnet, B, method="steady")
    assert s.converged, s.message
    assert np.max(np.abs(s.mean - r.mean)) <= 1e-10
    assert np.allclose(r.projection, r.mean @ d, rtol=0, atol=1e-15)
    assert r.projection[0] == pytest.approx(0.0, abs=1e-13) and 0 < r.projection[-1] < 1


def test_magnetisation_curve_refuses_bad_fields():
    with pytest.raises(InvalidParameterError, match="fields"):
        mg.magnetisation_curve(uniaxial(5.0), np.zeros((4, 2)))
    with pytest.raises(InvalidParameterError, match="method"):
        mg.magnetisation_curve(uniaxial(5.0), np.zeros((4, 3)), method="langevin")


def test_reduced_model_susceptibility_equals_direct_solves():
    """Oblique field and probe (10 kT, field at 30°, α = 0.1: precession couples every m): χ from the reduced
    model over 80 frequencies equals the per-frequency split solves (method="fdt") to 1e-9 of var(A) at 10 of them,
    and its direct checks are reported in the message."""
    d = (0.5, 0.0, math.sqrt(3) / 2)
    magnet = uniaxial(10.0, damping=0.1, xi=1.5, field_dir=d)
    P = mg.MagnetProblem(magnet, lmax="auto")
    w = np.logspace(-8, 3, 80) / magnet.neel_time
    e = (1.0, 0.0, 1.0)
    red = P.susceptibility(w, direction=e)
    assert red.converged, red.message
    assert "reduced model" in red.message and "direct check" in red.message
    sub = np.arange(0, 80, 8)
    ref = P.susceptibility(w[sub], direction=e, method="fdt")
    assert ref.converged, ref.message
    assert np.max(np.abs(red.reduced[sub] - ref.reduced)) <= 1e-9 * red.static


# -- 6. escape rates against the literature's asymptotic formulas (docs/maths.md §15.5) -------------------
# Time in τ_N throughout (λ₁τ_N → 1 at zero barrier); σ = K₁V/kT, ξ = μB/kT, h = ξ/(2σ).
def brown_aharoni(s: float, h: float) -> float:
    """Field along the easy axis, high barriers (Brown, Phys. Rev. 130, 1677 (1963), §4; Aharoni, Phys. Rev. 177,
    793 (1969), who checked it against the exact eigenvalue), in τ_N units:

        λ₁τ_N ≈ π^{-1/2} σ^{3/2} (1 - h²) [(1 + h) e^{-σ(1+h)²} + (1 - h) e^{-σ(1-h)²}],   0 ≤ h < 1,

    the sum of Kramers' one-dimensional escape rates out of the two wells (re-derived in docs/maths.md §15.5).
    The Laplace approximations behind it leave a relative error O(1/ΔE), ΔE = σ(1 - h)² the lower barrier."""
    return s**1.5 / math.sqrt(math.pi) * (1 - h * h) * ((1 + h) * math.exp(-s * (1 + h) ** 2) + (1 - h) * math.exp(-s * (1 - h) ** 2))


def saddle_rate(c1: float, c2: float, alpha: float) -> float:
    """λ₊τ_N, the unstable rate of the linearised Landau–Lifshitz–Gilbert flow at a saddle whose βE has Hessian
    eigenvalues c₁ < 0 < c₂ (in orthonormal tangent coordinates): (1/(4α))[-α(c₁ + c₂) + √(α²(c₁ - c₂)² - 4c₁c₂)]
    (docs/maths.md §15.5; with γ'/μ = 1/(2αkTτ_N))."""
    return (-alpha * (c1 + c2) + math.sqrt(alpha**2 * (c1 - c2) ** 2 - 4 * c1 * c2)) / (4 * alpha)


def kramers_langer_transverse(s: float, h: float, alpha: float) -> float:
    """Field ⟂ the easy axis, intermediate-to-high damping (Langer, Ann. Phys. 54, 258 (1969); for spins Brown,
    IEEE Trans. Magn. 15, 1196 (1979) and Coffey et al., Phys. Rev. Lett. 80, 5655 (1998)):
    λ₁ = 2Γ, Γτ_N = (λ₊τ_N/2π) √(det H_min/|det H_saddle|) e^{-σ(1-h)²}, with, for βE = -σm_z² - ξm_x, the saddle
    at m = x̂ (c₁ = -2σ(1 - h), c₂ = 2σh), the minima at m = (h, 0, ±√(1 - h²)) (det = 4σ²(1 - h²)):

        λ₁τ_N = (σ/(2πα)) [α(1 - 2h) + √(α² + 4h(1 - h))] √((1 + h)/h) e^{-σ(1-h)²}."""
    return 2 * saddle_rate(-2 * s * (1 - h), 2 * s * h, alpha) / (2 * math.pi) * math.sqrt((1 + h) / h) * math.exp(-s * (1 - h) ** 2)


def separatrix_action(s: float, h: float) -> float:
    """S = ∮ |grad_S βE| dl along the contour βE = βE_saddle around one well (transverse field), so that the
    energy lost in one undamped turn is ΔE/kT = αS (docs/maths.md §15.5).  By the divergence theorem S is the
    integral of Δ_S(βE) = 6σ(m_z² - 1/3) + 2ξm_x over the well: S = ∫_{-π}^{π} [2σz(1 - z²) + ξ cos φ (ϑ - sin ϑ cos ϑ)] dφ
    with sin ϑ(φ) = h cos φ + √(h² cos²φ + 1 - 2h) on the contour and z = cos ϑ."""
    xi = 2 * s * h

    def f(phi):
        c = math.cos(phi)
        sn = min(1.0, h * c + math.sqrt(h * h * c * c + 1 - 2 * h))
        z = math.sqrt(max(0.0, 1 - sn * sn))
        return 2 * s * z * (1 - z * z) + xi * c * (math.asin(sn) - sn * z)

    return 2 * q(f, 0.0, math.pi)


def depopulation(delta: float) -> float:
    """Mel'nikov–Meshkov's A(Δ) = exp[(1/π) ∫₀^∞ ln(1 - e^{-Δ(λ² + 1/4)}) dλ/(λ² + 1/4)] (J. Chem. Phys. 85, 1018 (1986))."""
    return math.exp(quad(lambda x: math.log(-math.expm1(-delta * (x * x + 0.25))) / (x * x + 0.25), 0, np.inf, limit=400)[0] / math.pi)


def melnikov_meshkov_transverse(s: float, h: float, alpha: float) -> float:
    """The turnover formula for two equivalent wells, Γ = [A²(Δ)/A(2Δ)] Γ_IHD, Δ = αS (Mel'nikov, Phys. Rep. 209, 1
    (1991); for spins Coffey, Garanin and McCarthy, Adv. Chem. Phys. 117, 483 (2001)): Kramers–Langer at α ≫ 1/S,
    the energy-controlled (VLD) rate ∝ α at α ≪ 1/S."""
    d = alpha * separatrix_action(s, h)
    return depopulation(d) ** 2 / depopulation(2 * d) * kramers_langer_transverse(s, h, alpha)


def slowest_rate(magnet: mg.Magnet, **kw) -> float:
    P = mg.MagnetProblem(magnet, lmax="auto", **kw)
    sp = P.problem.spectrum(k=1)
    assert sp.converged, sp.message
    return -sp.eigenvalues[0].real * P.mapping.neel_time_model  # model time is σ²τ_N: λτ_N = λ'·(τ_N in model time)


@pytest.mark.parametrize("s", [10.0, 20.0, 30.0])
def test_brown_aharoni_field_along_the_axis(s):
    """λ₁ (certified spectrum) against Brown–Aharoni for h = 0.1, 0.3 within 1.5/ΔE (ΔE = σ(1 - h)², the asymptote's
    O(1/ΔE) error; observed about -1.0/ΔE at σ = 10 … 30, so the difference shrinks like 1/σ and a wrong prefactor or
    exponent fails)."""
    for h in (0.1, 0.3):
        lam = slowest_rate(uniaxial(s, xi=2 * s * h))
        dE = s * (1 - h) ** 2
        assert abs(lam / brown_aharoni(s, h) - 1) <= 1.5 / dE, (s, h, lam, brown_aharoni(s, h))
        assert abs(lam / brown_aharoni(s, h) - 1) >= 0.3 / dE  # the O(1/ΔE) correction is there: the test can see a wrong formula


def test_transverse_field_turnover_and_kramers_langer():
    """Field ⟂ the axis, σ = 10, h = 0.3 (ΔE = σ(1 - h)² = 4.9): λ₁ against Mel'nikov–Meshkov within 1/ΔE at
    α = 1 … 0.03; Kramers–Langer (IHD) alone agrees at α = 1 but is off by more than 1/ΔE at α = 0.03 (the VLD range
    αS < 1, S ≈ 41); and in SI (fixed γ, μ, T: the rate is λ₁τ_N · 2αγkT/(μ(1 + α²))) the rate is not monotonic in α
    (its maximum between α = 1 and 0.03), as the turnover formula says."""
    s, h = 10.0, 0.3
    dE = s * (1 - h) ** 2
    alphas = (1.0, 0.3, 0.1, 0.03)
    lam = {a: slowest_rate(uniaxial(s, damping=a, xi=2 * s * h, field_dir=(1.0, 0.0, 0.0))) for a in alphas}
    for a in alphas:
        assert abs(lam[a] / melnikov_meshkov_transverse(s, h, a) - 1) <= 1 / dE, (a, lam[a], melnikov_meshkov_transverse(s, h, a))
    assert abs(lam[1.0] / kramers_langer_transverse(s, h, 1.0) - 1) <= 1 / dE
    assert abs(lam[0.03] / kramers_langer_transverse(s, h, 0.03) - 1) > 1 / dE
    si = {a: lam[a] * a / (1 + a * a) for a in alphas}  # ∝ the rate in 1/s at fixed γ, μ, T
    ref = {a: melnikov_meshkov_transverse(s, h, a) * a / (1 + a * a) for a in alphas}
    best = max(si, key=si.get)
    assert best not in (alphas[0], alphas[-1]) and best == max(ref, key=ref.get)
    assert si[0.03] < 0.5 * si[best]


@pytest.mark.slow
def test_transverse_field_at_a_higher_barrier():
    """σ = 20, h = 0.3 (ΔE = 9.8): Mel'nikov–Meshkov within 1/ΔE at α = 1 and 0.1, and closer than at σ = 10 (O(1/ΔE))."""
    for a in (1.0, 0.1):
        lo = slowest_rate(uniaxial(10.0, damping=a, xi=6.0, field_dir=(1.0, 0.0, 0.0))) / melnikov_meshkov_transverse(10.0, 0.3, a) - 1
        hi = slowest_rate(uniaxial(20.0, damping=a, xi=12.0, field_dir=(1.0, 0.0, 0.0))) / melnikov_meshkov_transverse(20.0, 0.3, a) - 1
        assert abs(hi) <= 1 / 9.8 and abs(hi) < 0.7 * abs(lo), (a, lo, hi)


def _tangent_hessian(f, p: np.ndarray) -> np.ndarray:
    """The 2 × 2 Hessian of f on the unit sphere at a critical point p, by central differences in the chart
    m(u) = (p + u₁t₁ + u₂t₂)/|…| (orthonormal t₁, t₂ ⟂ p; at a critical point the chart's curvature does not enter)."""
    p = p / np.linalg.norm(p)
    a = np.array([1.0, 0.0, 0.0]) if abs(p[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(p, a)
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(p, t1)

    def g(u1, u2):
        m = p + u1 * t1 + u2 * t2
        return float(f(m / np.linalg.norm(m)))

    d = 1e-4
    H = np.empty((2, 2))
    H[0, 0] = (g(d, 0) - 2 * g(0, 0) + g(-d, 0)) / d**2
    H[1, 1] = (g(0, d) - 2 * g(0, 0) + g(0, -d)) / d**2
    H[0, 1] = H[1, 0] = (g(d, d) - g(d, -d) - g(-d, d) + g(-d, -d)) / (4 * d * d)
    return H


def langer_rate(f, minimum, saddle, alpha: float) -> float:
    """Γτ_N = (λ₊τ_N/2π) √(det H_min/|det H_saddle|) e^{-(βE_saddle - βE_min)} (Langer 1969; Brown 1979) for βE = f."""
    Hm, Hs = _tangent_hessian(f, np.asarray(minimum, float)), _tangent_hessian(f, np.asarray(saddle, float))
    c1, c2 = np.linalg.eigvalsh(Hs)
    barrier = f(np.asarray(saddle, float) / np.linalg.norm(saddle)) - f(np.asarray(minimum, float) / np.linalg.norm(minimum))
    return saddle_rate(c1, c2, alpha) / (2 * math.pi) * math.sqrt(np.linalg.det(Hm) / abs(np.linalg.det(Hs))) * math.exp(-barrier)


def test_langer_rate_reproduces_the_closed_form():
    """The numerical-Hessian Langer rate equals the closed transverse-field formula (a check of both)."""
    s, h, a = 10.0, 0.3, 0.5

    def f(m):
        return -s * m[2] ** 2 - 2 * s * h * m[0]

    got = 2 * langer_rate(f, (h, 0.0, math.sqrt(1 - h * h)), (1.0, 0.0, 0.0), a)
    assert got == pytest.approx(kramers_langer_transverse(s, h, a), rel=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("k1,barrier_kT", [(1e4, 15.0), (-1e4, 10.0)])
def test_cubic_anisotropy_escape_rates(k1, barrier_kT):
    """Cubic anisotropy, zero field, α = 1 (IHD).  K₁ > 0: six wells along ⟨100⟩, saddles along ⟨110⟩, barrier K₁V/4;
    hopping at rate Γ between neighbouring wells (octahedron) gives the master-equation rates 4Γ (×3) and 6Γ (×2).
    K₁ < 0: eight wells along ⟨111⟩, saddles along ⟨110⟩, barrier |K₁|V/12; the cube gives 2Γ, 4Γ, 6Γ (×3, ×3, ×1).
    Γ from Langer's formula (numerical Hessians); the slow eigenvalues of the m₃ block (Dirichlet form) against them
    within 1/ΔE, their ratios against the graph's to 1/ΔE."""
    s = barrier_kT * (4 if k1 > 0 else 12)  # |K₁|V/kT
    V = s * KT / abs(k1)
    magnet = mg.Magnet(anisotropy=mg.CubicAnisotropy(k1=k1), volume=V, saturation_magnetisation=MS, temperature=T, damping=1.0)

    def f(m):
        return magnet.energy(m) / KT

    if k1 > 0:
        rates, ratios = 4 * langer_rate(f, (0.0, 0.0, 1.0), (1.0, 1.0, 0.0), 1.0), (1.0, 1.5, 1.5)
    else:
        rates, ratios = 2 * langer_rate(f, (1.0, 1.0, 1.0), (1.0, 1.0, 0.0), 1.0), (1.0, 2.0, 3.0)
    P = mg.MagnetProblem(magnet, lmax="auto")
    r = P.relaxation(k=0, direction=(0.0, 0.0, 1.0))
    assert r.slow_modes == 3 and r.errors["integral_time"] <= 1e-6, r.message
    lam = np.sort(-r.block_eigenvalues.real * magnet.neel_time)
    assert abs(lam[0] / rates - 1) <= 1 / barrier_kT, (lam, rates)
    assert np.max(np.abs(lam / lam[0] - np.array(ratios))) <= 1 / barrier_kT, lam / lam[0]


# -- 7. an AC field: the periodic state by harmonic balance -----------------------------------------------
def _ac_problem():
    return mg.MagnetProblem(uniaxial(2.0, damping=0.3, xi=0.5, field_dir=(1.0, 0.0, 1.0)), lmax="auto")


def test_periodic_state_small_amplitude_is_linear_response():
    """B₁ ≪ kT/μ (ξ₁ = 1e-3): the first harmonic of ⟨m₃⟩(t) is ½ξ₁χ̃(ω) of the susceptibility (an independent
    code path: the fluctuation–dissipation resolvent) to O(ξ₁²) (here 10ξ₁² relative), the mean is the steady
    state's to O(ξ₁²), and the loss per cycle is πμB₁ξ₁χ̃″ (linear response) to the same order."""
    P = _ac_problem()
    m = P.magnet
    xi1 = 1e-3
    w = 0.5 / m.neel_time
    r = P.periodic_state(amplitude=xi1 * KT / m.moment, frequency=w, direction=(0.0, 0.0, 1.0), harmonics=4)
    assert r.converged, r.message
    chi = P.susceptibility(np.array([w]), direction=(0.0, 0.0, 1.0), method="fdt").reduced[0]
    assert abs(r.harmonics[1, 2] / (0.5 * xi1 * chi) - 1) <= 10 * xi1**2
    assert np.max(np.abs(r.harmonics[0].real - P.magnetisation().mean)) <= 10 * xi1**2
    assert r.loss_per_cycle == pytest.approx(math.pi * m.moment * (xi1 * KT / m.moment) * xi1 * (-chi.imag), rel=10 * xi1**2)


@pytest.mark.slow
def test_periodic_state_large_amplitude_loop():
    """ξ₁ = 0.5 (nonlinear): K chosen automatically (tail ≤ tol; the same result with K + 8 to 1e-12), the loss per
    cycle from the first harmonic equals -μ∮⟨m⟩·dB by the (spectrally accurate) periodic trapezoid rule on the loop,
    and it is positive; the third harmonic is present (nonlinear response, the particle-imaging signal)."""
    P = _ac_problem()
    m = P.magnet
    B1, w = 0.5 * KT / m.moment, 0.5 / m.neel_time
    r = P.periodic_state(amplitude=B1, frequency=w, direction=(0.0, 0.0, 1.0))
    assert r.converged, r.message
    r2 = P.periodic_state(amplitude=B1, frequency=w, direction=(0.0, 0.0, 1.0), harmonics=r.harmonic_count + 8)
    assert np.max(np.abs(r2.harmonics[: r.harmonic_count + 1] - r.harmonics)) <= 1e-12
    dBdt = -B1 * w * np.sin(w * r.times)
    loop = -m.moment * np.sum(r.mean[:, 2] * dBdt) * (r.times[1] - r.times[0])
    assert loop == pytest.approx(r.loss_per_cycle, rel=1e-10) and r.loss_per_cycle > 0
    assert abs(r.harmonics[3, 2]) > 1e-6
