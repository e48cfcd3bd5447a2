"""Magnetic nanoparticles (issue 11): the SI mapping both ways, and the results magnet users compute
checked against formulas no one here computed (docs/maths.md §15).

Reference values are computed in this file from their own formulas with scipy.integrate.quad:
the exact integral relaxation time of the axially symmetric diffusion (Coffey et al., PRE 49, 1869
(1994); Garanin, PRE 54, 3250 (1996)), derived again in docs/maths.md §15.5, with or without a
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
    """τ_int/τ_N = ∫_{-1}^{1} (e^σ - e^{σz²})² e^{-σz²} / (1 - z²) dz / (2σ² ∫_{-1}^{1} z² e^{σz²} dz) (§15.5), scaled by e^{-σ}."""
    num = q(lambda z: (-math.expm1(-s * (1 - z * z))) ** 2 * math.exp(-s * z * z) / (1 - z * z), 0.0, 1.0)
    den = q(lambda z: z * z * math.exp(-s * (1 - z * z)), 0.0, 1.0)
    return math.exp(s) * num / (2 * s * s * den)


def tau_int_axial(s: float, xi: float) -> float:
    """τ_int/τ_N = (2/var) ∫ Φ(z)² / ((1 - z²) p(z)) dz, p ∝ exp(σz² + ξz), Φ(z) = ∫_{-1}^{z} (y - ⟨z⟩) p(y) dy (§15.5)."""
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
