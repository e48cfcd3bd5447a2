"""A hostile review of the new numerical paths (parity-block steady state, polynomial Gibbs normaliser,
MagnetProblem.periodic_state, the driven sampler, chi with lmax auto).

The tests pin down attacks that held, each against an independent reference: a dense
LAPACK solve of the full assembled generator, the adaptive cubature, a harmonic balance on the whole space
(no sector) by one sparse LU, and the quasi-static limit computed from steady states.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import fokker_planck as fp
from fokker_planck import magnets as mg
from fokker_planck.magnets import response as magnet_response
from fokker_planck.cli.main import main
from fokker_planck.errors import InvalidParameterError, InvalidTypeError
from fokker_planck.systems.laws import GibbsDensity, _polynomial_normaliser, exact_invariant_density
from fokker_planck.systems.model import Dissipation, Hamiltonian, Model, Noise, QuadraticHamiltonian, rigid_body
from fokker_planck.spectral.sphere.operator import FokkerPlanckOperator, parity_symmetries
from fokker_planck.sampling.sde import PeriodicDrive, sample
from fokker_planck.spectral.sphere.steady import steady_state

from .test_magnets import KT, MS, T

CASES = Path(__file__).resolve().parent.parent / "validation" / "cases"


# -- findings (fail today) ---------------------------------------------------------------------------------
class _NonSymmetricForm:
    """A user Hamiltonian through the public runtime-checkable Protocol: h = ½Π·AΠ with A not symmetric.
    value and gradient are those of h (they see only the symmetric part); quadratic_form returns A as given,
    which the Protocol's docstring allows ("(A, b) with h = ½ Π·AΠ + b·Π")."""

    degree = 2

    def __init__(self, A) -> None:
        self.A = np.asarray(A, dtype=float)
        self.S = 0.5 * (self.A + self.A.T)

    def value(self, Pi):
        Pi = np.asarray(Pi, dtype=float)
        return 0.5 * np.einsum("...i,ij,...j->...", Pi, self.S, Pi)

    def gradient(self, Pi):
        return np.asarray(Pi, dtype=float) @ self.S

    def quadratic_form(self):
        return self.A, np.zeros(3)


def test_nonsymmetric_quadratic_form_is_symmetrised_or_refused():
    h = _NonSymmetricForm([[1.0, 0.6, 0.0], [-0.6, 0.5, 0.0], [0.0, 0.0, 1.0 / 3.0]])  # symmetric part: the rigid body (1, 2, 3)
    assert isinstance(h, Hamiltonian)
    try:
        model = Model(hamiltonian=h, noise=Noise.isotropic(1.0), dissipation=Dissipation(theta=0.5))
        r = fp.FokkerPlanckProblem(model, lmax=24).steady_state()
    except (InvalidParameterError, InvalidTypeError):
        return  # a clear refusal is an acceptable fix
    assert r.error_vs_exact is not None
    assert not r.converged or r.error_vs_exact <= 1e-10, (r.converged, r.error_vs_exact)


def _ac_case(tmp_path) -> str:
    text = (CASES / "magnet-ac.toml").read_text()
    p = tmp_path / "ac.toml"
    p.write_text(text)
    return str(p)


def _drive_honoured(rc: int, summary: dict) -> bool:
    """A run of a case with [system] ac_* keys is right when it refuses it (status 2, bad input) or says it ran the AC field."""
    if rc == 2:
        return True
    return "driven" in summary.get("message", "") or "drive" in summary or "ac_field" in summary


def test_sample_command_does_not_silently_drop_the_ac_field(tmp_path, capsys):
    out = tmp_path / "mc"
    rc = main(["sample", _ac_case(tmp_path), "--particles", "64", "--dt", "0.02", "--t-end", "0.04", "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text()) if rc != 2 else {}
    assert _drive_honoured(rc, summary), summary.get("message")


def test_solve_command_does_not_silently_drop_the_ac_field(tmp_path, capsys):
    out = tmp_path / "solve"
    rc = main(["solve", _ac_case(tmp_path), "--direct", "--lmax", "32", "--out", str(out), "--no-plot"])
    summary = json.loads((out / "summary.json").read_text()) if rc != 2 else {}
    assert _drive_honoured(rc, summary), summary.get("message")


# -- attacks that held: the parity-block steady state against a dense full solve ----------------------------
def _dense_steady(op: FokkerPlanckOperator) -> np.ndarray:
    G = op.matrix.toarray()
    G[0, :] = 0.0
    G[0, 0] = 1.0
    rhs = np.zeros(op.size)
    rhs[0] = 1.0 / (op.basis.radius**2 * math.sqrt(4.0 * math.pi))
    return la.solve(G, rhs)


_ISO = Noise.isotropic(1.0)
PARITY_MODELS = {
    "paper-radius-2": (Model(rigid_body([1.0, 2.0, 3.0]), _ISO, Dissipation(0.5), 2.0), (True, True, True)),
    "field-e1": (Model(QuadraticHamiltonian(np.diag([1.0, 2.0, 3.0]), np.array([1.5, 0.0, 0.0])), _ISO, Dissipation(0.5)), (True, False, False)),
    "field-e2-theta0": (Model(QuadraticHamiltonian(np.diag([1.0, 2.0, 3.0]), np.array([0.0, 2.0, 0.0])), _ISO, Dissipation(0.0)), (False, True, False)),
    "axisymmetric-field-e1": (Model(QuadraticHamiltonian(np.diag([1.0, 1.0, 3.0]), np.array([1.0, 0.0, 0.0])), _ISO, Dissipation(0.5)), (True, False, False)),
    "axisymmetric-field-e3": (Model(QuadraticHamiltonian(np.diag([1.0, 1.0, 3.0]), np.array([0.0, 0.0, 1.0])), _ISO, Dissipation(0.5)), (False, False, True)),
    "A12-field-e3": (Model(QuadraticHamiltonian(np.array([[1.0, 0.3, 0.0], [0.3, 2.0, 0.0], [0.0, 0.0, 3.0]]), np.array([0.0, 0.0, 1.0])), _ISO, Dissipation(0.5)), (False, False, True)),
    "rank2-noise-matched": (Model(rigid_body([1.0, 2.0, 3.0]), Noise(np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])), Dissipation(0.5, "noise-matched")), (True, True, True)),
    "S12-casimir": (Model(rigid_body([1.0, 2.0, 3.0]), Noise(np.array([[1.0, 0.4, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])), Dissipation(0.5)), (False, False, True)),
    "near-degenerate-inertia": (Model(rigid_body([1.0, 1.0 + 1e-13, 3.0]), _ISO, Dissipation(0.5)), (True, True, True)),
}


@pytest.mark.parametrize("name", sorted(PARITY_MODELS))
def test_parity_path_equals_a_dense_solve_of_the_full_matrix(name):
    """Every claimed symmetry is one the model has, and the block solve (band LU on the parity block, m-block
    inside it) is the dense LAPACK solve of the whole assembled generator to round-off (1e-13 relative: the
    Galerkin matrices are O(l²) and the dense solve's error is a few ε times its condition)."""
    model, claims = PARITY_MODELS[name]
    assert parity_symmetries(model) == claims
    op = FokkerPlanckOperator(model, lmax=24)
    r = steady_state(op, exact=exact_invariant_density(model))
    xd = _dense_steady(op)
    assert r.converged, r.message
    assert np.linalg.norm(r.coefficients - xd) <= 1e-13 * np.linalg.norm(xd)
    if r.error_vs_exact is not None:
        assert r.error_vs_exact <= 1e-12


def test_polynomial_normaliser_agrees_with_the_cubature_wherever_it_is_used():
    """Random symmetric A (any sign, |A| 1e-2 … 1e2), fields, radii 1e-2 … 1e2 and β 1e-3 … 1e3: wherever the
    polynomial rule accepts the case (its a-priori bound ≤ 1e-18), log Z equals the adaptive cubature's to 1e-13."""
    rng = np.random.default_rng(3)
    used = 0
    for _ in range(120):
        A = rng.normal(size=(3, 3)) * 10 ** rng.uniform(-2, 2)
        h = QuadraticHamiltonian(A + A.T, rng.normal(size=3) * 10 ** rng.uniform(-3, 2) * (rng.random() < 0.7))
        c, beta = 10 ** rng.uniform(-2, 2), 10 ** rng.uniform(-3, 3)
        fast = _polynomial_normaliser(h, beta, c)
        if fast is None:
            continue
        used += 1
        h0, lz, *_ = GibbsDensity(hamiltonian=h, beta=beta, radius=c)._cubature
        assert abs((fast[1] - beta * fast[0]) - (lz - beta * h0)) <= 1e-13 * max(1.0, abs(lz - beta * h0))
    assert used >= 10


# -- periodic states: the sector and GMRES against a whole-space harmonic balance -------------------------
def _magnet(an, *, barrier=3.0, B=(0.0, 0.0, 0.0), k1=1e4, damping=0.5) -> mg.Magnet:
    V = barrier * KT / k1
    return mg.Magnet(anisotropy=an, volume=V, saturation_magnetisation=MS, temperature=T, damping=damping,
                     field=np.asarray(B, float) * KT / (MS * V))


def _whole_space_harmonics(P: mg.MagnetProblem, B1: float, w: float, e, e2, K: int) -> np.ndarray:
    """m_k, k = 0 … K, of (15.15) on all coefficients and k = -K … K, one sparse LU (no sector, no Krylov)."""
    L0 = P.problem.operator.matrix.tocsr().astype(complex)
    L1 = P._field_drift(B1 * np.asarray(e, float) / np.linalg.norm(e))
    L2 = P._field_drift(B1 * np.asarray(e2, float) / np.linalg.norm(e2)) if e2 is not None else 0 * L1
    Cm, Cp = 0.5 * (L1 - 1j * L2), 0.5 * (L1 + 1j * L2)
    n, om = L0.shape[0], w * P.mapping.time_unit
    rows = []
    for a, k in enumerate(range(-K, K + 1)):
        row = [None] * (2 * K + 1)
        row[a] = 1j * k * om * sp.identity(n) - L0
        if a > 0:
            row[a - 1] = -Cm
        if a < 2 * K:
            row[a + 1] = -Cp
        rows.append(row)
    M = sp.bmat(rows, format="lil")
    M[K * n, :] = 0.0
    M[K * n, K * n] = 1.0
    rhs = np.zeros((2 * K + 1) * n, complex)
    rhs[K * n] = 1.0 / math.sqrt(4.0 * math.pi)
    Pk = spla.spsolve(M.tocsc(), rhs).reshape(2 * K + 1, n)[K:]
    a = np.array([magnet_response._unit_coefficients(P.lmax, u) for u in np.eye(3)])
    return (a @ Pk.T).T


_K1 = 1e4
_B1 = 1.0 * KT / (MS * 3.0 * KT / _K1)  # ξ₁ = 1 at the 3 kT volume
PERIODIC_CASES = {
    "uniaxial-B0-0-oblique": (mg.UniaxialAnisotropy(k1=_K1), (0, 0, 0), (1, 0, 1), None, True),
    "uniaxial-B0-x-e-y": (mg.UniaxialAnisotropy(k1=_K1), (1, 0, 0), (0, 1, 0), None, True),
    "uniaxial-rotating-about-x-B0-x": (mg.UniaxialAnisotropy(k1=_K1), (1, 0, 0), (0, 1, 0), (0, 0, 1), True),
    "uniaxial-elliptic-nonorthogonal": (mg.UniaxialAnisotropy(k1=_K1), (0, 0, 0), (1, 0, 0), (1, 1, 0), True),
    "uniaxial-axis-111": (mg.UniaxialAnisotropy(k1=_K1, axis=(1, 1, 1)), (0, 0, 0), (1, 0, 0), None, True),  # solved in the axis frame
    "cubic-B0-z-e-x": (mg.CubicAnisotropy(k1=_K1), (0, 0, 1), (1, 0, 0), None, True),
    "cubic-111": (mg.CubicAnisotropy(k1=_K1), (0, 0, 0), (1, 1, 1), None, False),
    "tensor-B0-x": (mg.TensorAnisotropy(np.array([[-1.0, 0.3, 0.1], [0.3, 0.2, 0.0], [0.1, 0.0, 0.5]]) * _K1), (1, 0, 0), (0, 1, 0), None, False),
}


@pytest.mark.parametrize("name", sorted(PERIODIC_CASES))
def test_periodic_state_sector_equals_the_whole_space_harmonic_balance(name):
    """ξ₁ = 1, ωτ_N = 0.5, 3 kT, lmax 8 (the same truncated system for both): the half-period-symmetric sector
    (when claimed) and the preconditioned GMRES give the harmonics of the whole-space direct solve to 1e-13."""
    an, B0, e, e2, sym = PERIODIC_CASES[name]
    m = _magnet(an, B=B0)
    P = mg.MagnetProblem(m, lmax=8)
    w = 0.5 / m.neel_time
    r = P.periodic_state(amplitude=_B1, frequency=w, direction=e, sine_direction=e2, points=16)
    assert r.symmetric == sym and r.residual <= 1e-12 and r.harmonic_tail <= 1e-10
    mk = _whole_space_harmonics(P, _B1, w, e, e2, r.harmonic_count + 6)
    assert np.max(np.abs(mk[: r.harmonic_count + 1] - r.harmonics)) <= 1e-13
    assert np.max(np.abs(mk[r.harmonic_count + 1 :])) <= 1e-10  # the dropped harmonics are below the tail


def test_periodic_state_at_a_tiny_frequency_is_the_quasi_static_curve():
    """ωτ_N = 1e-13 (blocks ikω - 𝓛₀ nearly singular on the mass): the harmonics are those of the steady states
    along the field's cycle (dense solves at 64 phases, FFT) to O(ω) + round-off."""
    from .test_magnets import uniaxial

    m = uniaxial(2.0, damping=0.3, xi=0.5, field_dir=(1.0, 0.0, 1.0))
    P = mg.MagnetProblem(m, lmax=8)
    B1 = KT / m.moment
    L0 = P.problem.operator.matrix.toarray()
    L1 = P._field_drift(B1 * np.array([0.0, 0.0, 1.0])).toarray()
    a = np.array([magnet_response._unit_coefficients(8, u) for u in np.eye(3)])
    M = 64
    ms = []
    for j in range(M):
        G = L0 + math.cos(2 * math.pi * j / M) * L1
        G[0, :] = 0.0
        G[0, 0] = 1.0
        rhs = np.zeros(G.shape[0])
        rhs[0] = 1.0 / math.sqrt(4.0 * math.pi)
        ms.append(a @ la.solve(G, rhs))
    mk = np.fft.fft(np.array(ms), axis=0) / M
    r = P.periodic_state(amplitude=B1, frequency=1e-13 / m.neel_time, direction=(0, 0, 1), points=16)
    K = r.harmonic_count
    assert np.max(np.abs(r.harmonics - mk[: K + 1])) <= 1e-12


# -- the driven sampler's inputs ------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, error", [
    (dict(cos=(1, 0, 0), frequency=float("nan")), InvalidParameterError),
    (dict(cos=(1, 0, 0), frequency=float("inf")), InvalidParameterError),
    (dict(cos=(1, 0, 0), frequency=0.0), InvalidParameterError),
    (dict(cos=(1, 0, 0), frequency=True), InvalidTypeError),
    (dict(cos=(np.nan, 0, 0), frequency=1.0), InvalidParameterError),
    (dict(cos=(1, 0), frequency=1.0), InvalidTypeError),
])
def test_periodic_drive_refuses_bad_input(kwargs, error):
    with pytest.raises(error):
        PeriodicDrive(**kwargs)


def test_driven_sampler_refusals_and_a_zero_drive_is_the_static_run():
    m = Model(rigid_body([1.0, 2.0, 3.0]), _ISO, Dissipation(0.5))
    d = PeriodicDrive(cos=(1.0, 0.0, 0.0), frequency=1.0)
    top = fp.HeavyTop(inertia=[1.0, 2.0, 3.0], chi=[0.0, 0.0, 1.0], sigma=np.eye(3), theta=0.1)
    with pytest.raises(InvalidParameterError, match="so\\(3\\)"):
        sample(top, particles=8, dt=0.01, t_end=0.1, seed=0, drive=d)
    with pytest.raises(InvalidParameterError, match="dt·omega"):
        sample(m, particles=8, dt=0.5, t_end=1.0, seed=0, drive=d)
    with pytest.raises(InvalidTypeError):
        sample(m, particles=8, dt=0.01, t_end=0.1, seed=0, drive=(1.0, 0.0, 0.0))
    a = sample(m, particles=32, dt=0.01, t_end=0.2, seed=1, scheme="strang")
    b = sample(m, particles=32, dt=0.01, t_end=0.2, seed=1, scheme="strang", drive=PeriodicDrive(cos=(0.0, 0.0, 0.0), frequency=1.0))
    c = sample(m, particles=32, dt=0.01, t_end=0.2, seed=1, scheme="strang", drive=PeriodicDrive(cos=(2.0, 0.0, 0.0), frequency=1.0))
    assert np.array_equal(a.final, b.final) and np.max(np.abs(a.final - c.final)) > 1e-3


# -- periodic states: the half-period symmetry of a uniaxial magnet whose axis is not a coordinate axis ---------
_U111 = tuple(np.ones(3) / math.sqrt(3.0))
_E_PERP = (1.0 / math.sqrt(2.0), -1.0 / math.sqrt(2.0), 0.0)


def _tilted_pair(barrier: float, lmax):
    """The same physics twice: easy axis e₃ with the AC field along e₁, and easy axis (1,1,1)/√3 with the AC field
    along (1,-1,0)/√2 (both ⟂ the axis, B₀ = 0, ξ₁ = 0.5, ωτ_N = 0.1): a rotation maps one onto the other."""
    from .test_magnets import uniaxial

    out = []
    for axis, e in (((0.0, 0.0, 1.0), (1.0, 0.0, 0.0)), (_U111, _E_PERP)):
        m = uniaxial(barrier, damping=1.0, axis=axis)
        P = mg.MagnetProblem(m, lmax=lmax)
        out.append((P.periodic_state(amplitude=0.5 * KT / m.moment, frequency=0.1 / m.neel_time, direction=e, points=16), np.asarray(e)))
    return out


def test_tilted_uniaxial_axis_keeps_the_half_period_sector():
    (ref, e0), (tilted, e1) = _tilted_pair(3.0, 8)
    assert ref.symmetric
    assert e1 @ tilted.harmonics[1] == pytest.approx(e0 @ ref.harmonics[1], rel=1e-12, abs=0)  # (this part holds today)
    assert tilted.symmetric and tilted.unknowns == ref.unknowns


def test_tilted_uniaxial_axis_at_15kT_converges_like_its_rotated_copy():
    (ref, e0), (tilted, e1) = _tilted_pair(15.0, "auto")
    assert ref.converged, ref.message
    assert e1 @ tilted.harmonics[1] == pytest.approx(e0 @ ref.harmonics[1], rel=1e-9, abs=0)
    assert tilted.converged, tilted.message


# -- periodic states at a low damping: the preconditioned GMRES stagnates ----------------------------------------
def test_periodic_state_at_low_damping_converges_on_a_tiny_system():
    import time

    from .test_magnets import uniaxial

    m = uniaxial(3.0, damping=0.02, xi=0.5)
    P = mg.MagnetProblem(m, lmax=8)
    B1, w = KT / m.moment, 0.5 / m.neel_time
    t0 = time.perf_counter()
    r = P.periodic_state(amplitude=B1, frequency=w, direction=(1, 0, 0), sine_direction=(0, 1, 0), points=16, harmonics=8)
    took = time.perf_counter() - t0
    mk = _whole_space_harmonics(P, B1, w, (1, 0, 0), (0, 1, 0), 14)
    assert r.residual <= 1e-12 and np.max(np.abs(mk[:9] - r.harmonics)) <= 1e-12, r.message
    assert took < 20.0, f"{took:.0f} s for {r.unknowns} unknowns"


# -- grid values: Clenshaw (no SHTns) against direct evaluation, and SHTns' own accuracy ---------------------------
def _grid_case(L: int = 64):
    from fokker_planck.geometry.harmonics import SphereBasis

    b = SphereBasis(lmax=L, extra_degree=2)
    x = np.random.default_rng(0).normal(size=b.size) / (1.0 + b.l)
    rows = np.arange(0, b.nlat, 6)  # a subset of latitudes, poles included
    ref = b.evaluate(x, b.points[rows])  # direct summation of the real harmonics (stable recurrences)
    return b, x, rows, ref


def test_clenshaw_grid_values_are_the_field_to_round_off():
    b, x, rows, ref = _grid_case()
    assert np.max(np.abs(b.grid_values(x)[rows] - ref)) <= 1e-14 * np.max(np.abs(ref)) * 10


def test_shtns_synthesis_agrees_with_clenshaw_within_the_polar_threshold():
    """SHTns is planned with set_grid's default polar optimisation, which neglects Legendre values below
    polar_opt = 1e-10; each of the two syntheses otherwise sums Σ|x_k| |Y_k| with a round-off growing like
    (lmax + 1) ulps, and |Y_k| ≤ √((2 lmax + 1)/4π).  (How close SHTns gets inside that bound depends on
    its build: 2e-12 relative on some, round-off on others.)"""
    b, x, rows, ref = _grid_case()
    L, eps = b.lmax, np.finfo(float).eps
    bound = (1e-10 + 16 * eps * (L + 1)) * math.sqrt((2 * L + 1) / (4 * math.pi)) * np.sum(np.abs(x))
    assert np.max(np.abs(b.synthesis(x) - b.grid_values(x))) <= bound
    assert np.max(np.abs(b.synthesis(x)[rows] - ref)) <= bound


def test_periodic_state_with_a_large_amplitude_finishes_on_a_tiny_system():
    import time

    from .test_magnets import uniaxial

    m = uniaxial(2.0, damping=0.3, xi=0.5, field_dir=(1.0, 0.0, 1.0))
    P = mg.MagnetProblem(m, lmax=8)
    t0 = time.perf_counter()
    r = P.periodic_state(amplitude=6.0 * KT / m.moment, frequency=0.5 / m.neel_time, direction=(0, 0, 1), points=16)
    took = time.perf_counter() - t0
    assert r.residual <= 1e-12 and r.harmonic_tail <= 1e-10, r.message
    assert took < 20.0, f"{took:.0f} s for {r.unknowns} unknowns"


def test_a_steady_state_far_from_its_known_exact_law_is_not_converged():
    """Every other check can pass while the model's drift and its claimed law disagree (found with a user
    Hamiltonian whose quadratic_form did not match its gradient): a known exact law more than 10 tol off makes
    the steady state NOT CONVERGED, and says why."""
    model = Model(hamiltonian=fp.rigid_body([1.0, 2.0, 3.0]), noise=Noise.isotropic(1.0), dissipation=Dissipation(theta=0.5))
    P = fp.FokkerPlanckProblem(model, lmax=24)
    good = P.steady_state()
    assert good.converged and good.error_vs_exact <= 1e-13
    wrong = Model(hamiltonian=fp.rigid_body([1.0, 2.0, 3.3]), noise=Noise.isotropic(1.0), dissipation=Dissipation(theta=0.5))
    from fokker_planck.systems.laws import exact_invariant_density
    from fokker_planck.spectral.sphere.steady import steady_state

    r = steady_state(P.operator, exact=exact_invariant_density(wrong), rtol=1e-10)
    assert not r.converged and "exact invariant law differs" in r.message
