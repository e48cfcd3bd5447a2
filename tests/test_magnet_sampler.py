"""The sampler with a periodic drive of the linear term of h (a magnet's AC field), and the Monte Carlo
validation of magnets against the solver (issue 11): the periodic state under B₀ + B₁e cos ωt and a
transient from a point start.

* the driven kernels with no noise integrate the time-dependent drift ODE: Strang to second order,
  Lie–Trotter to first (against solve_ivp); a field evaluated at the wrong time would show as order 1;
* the drive does not change how random numbers are drawn: a zero drive gives the static kernels' bits,
  chunking does not change a bit, a seed fixes the result;
* the validation cases pass, and their tests reject a 20 % amplitude error and a phase error.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import fokker_planck as fp
from fokker_planck.sampling import sde
from fokker_planck.io.cases import CaseError, load_case, parse_case
from fokker_planck.validation.checks import magnet_harmonics_check

from .conftest import mc_seed

CASES = Path(__file__).resolve().parent.parent / "validation" / "cases"
BASE = {"kind": "magnet", "k1": 1.1e4, "volume": 1.2e-24, "saturation_magnetisation": 4.8e5, "temperature": 300.0, "damping": 0.3}

A = np.array([[1.0, 0.2, 0.0], [0.2, 0.5, 0.1], [0.0, 0.1, -0.4]])
B0 = np.array([0.1, -0.2, 0.3])
KM = 0.4 * np.eye(3)
BC = np.array([0.5, 0.0, 0.8])
BS = np.array([0.0, 0.6, 0.0])
OMEGA = 2.0


def _ode(t, p):
    g = A @ p + B0 + math.cos(OMEGA * t) * BC + math.sin(OMEGA * t) * BS
    w = -g + KM @ np.cross(g, p)
    return np.cross(w, p)


@pytest.mark.parametrize("scheme,order", [("strang", 2), ("lie-trotter", 1)])
def test_driven_kernel_without_noise_has_its_order_in_time(scheme, order):
    """No noise (k = 0 vectors): the kernel is a one-step method for Π' = ω(Π, t) × Π; its global error at
    t = 3 from dt = 0.02 to 0.005 falls as dt^order (the field sampled at the declared times)."""
    kernel = sde._driven_kernel(scheme)
    p0 = np.array([0.6, 0.0, 0.8])
    ref = solve_ivp(_ode, (0.0, 3.0), p0, rtol=1e-12, atol=1e-13, method="DOP853").y[:, -1]
    errs = []
    dts = [0.02, 0.01, 0.005]
    for dt in dts:
        P = np.tile(p0, (3, 1))
        kernel(P, int(round(3.0 / dt)), dt, 0, A, B0, KM, np.zeros((0, 3)), BC, BS, OMEGA, np.random.Generator(np.random.SFC64(1)))
        assert np.allclose(np.linalg.norm(P, axis=1), 1.0, rtol=0, atol=1e-13)  # a group action
        errs.append(float(np.linalg.norm(P[0] - ref)))
    slopes = np.diff(np.log(errs)) / np.diff(np.log(dts))
    assert np.all(np.abs(slopes - order) < 0.15), (errs, slopes)


def _model():
    return fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=A, field=B0), noise=fp.Noise.isotropic(0.7), dissipation=fp.Dissipation(theta=0.4))


@pytest.mark.parametrize("scheme", ["strang", "lie-trotter"])
def test_zero_drive_gives_the_static_bits_and_chunks_do_not_matter(scheme):
    model = _model()
    static = sde.sample(model, particles=700, dt=0.05, t_end=1.0, seed=3, scheme=scheme)
    zero = sde.sample(model, particles=700, dt=0.05, t_end=1.0, seed=3, scheme=scheme, drive=sde.PeriodicDrive(cos=[0, 0, 0], frequency=1.0))
    assert np.array_equal(static.final, zero.final)
    # chunking: one call of 20 steps against 7 + 13 from the global step index
    drive = sde.PeriodicDrive(cos=BC, sin=BS, frequency=OMEGA)
    args = sde.so3_kernel_args(model) + (drive.cos.copy(), drive.sin.copy(), drive.frequency)
    k = sde._driven_kernel(scheme)
    X0 = fp.uniform_on_sphere(np.random.default_rng(1), 600)
    X1, X2 = X0.copy(), X0.copy()
    r1, r2 = (np.random.Generator(np.random.SFC64(np.random.SeedSequence(9))) for _ in range(2))
    k(X1, 20, 0.05, 0, *args, r1)
    k(X2, 7, 0.05, 0, *args, r2)
    k(X2, 13, 0.05, 7, *args, r2)
    assert np.array_equal(X1, X2)
    a = sde.sample(model, particles=5000, dt=0.05, t_end=1.0, seed=4, scheme=scheme, drive=drive)
    b = sde.sample(model, particles=5000, dt=0.05, t_end=1.0, seed=4, scheme=scheme, drive=drive, block=1)
    assert np.array_equal(a.final, b.final)


def test_drive_refusals():
    model = _model()
    drive = sde.PeriodicDrive(cos=BC, frequency=100.0)
    with pytest.raises(fp.InvalidParameterError, match="drive's frequency"):
        sde.sample(model, particles=10, dt=0.01, t_end=0.1, seed=1, drive=drive)
    with pytest.raises(fp.InvalidParameterError, match="so\\(3\\) models"):
        sde.sample(fp.HeavyTop(inertia=[1, 2, 3], chi=[0, 0, 1], mg=1.0, sigma=0.5 * np.eye(3), theta=0.2), particles=10, dt=0.01, t_end=0.1, seed=1,
                   drive=sde.PeriodicDrive(cos=BC, frequency=1.0))
    with pytest.raises(fp.InvalidParameterError, match="frequency"):
        sde.PeriodicDrive(cos=BC, frequency=0.0)
    with pytest.raises(fp.InvalidTypeError, match="PeriodicDrive"):
        sde.sample(model, particles=10, dt=0.01, t_end=0.1, seed=1, drive=(BC, 1.0))
    # the step check sees the largest field the drive reaches: a drive that is too strong for dt is refused
    with pytest.raises(fp.InvalidParameterError, match="precession"):
        sde.sample(model, particles=10, dt=0.05, t_end=0.1, seed=1, drive=sde.PeriodicDrive(cos=[80.0, 0, 0], frequency=1.0))


def test_from_magnet_matches_the_static_linear_term():
    """PeriodicDrive.from_magnet's b_c is the change of the model's b for a static field change B₁e."""
    m = parse_case({"system": BASE | {"field": [0.0, 0.0, 0.01]}}).magnet
    mapping = m.model()
    d = sde.PeriodicDrive.from_magnet(mapping, amplitude=0.004, frequency=1e8, direction=[0, 0, 2.0], direction2=[1.0, 0, 0])
    m2 = parse_case({"system": BASE | {"field": [0.0, 0.0, 0.014]}}).magnet
    b1 = mapping.model.hamiltonian.quadratic_form()[1]
    b2 = m2.model().model.hamiltonian.quadratic_form()[1]
    assert np.allclose(d.cos, b2 - b1, rtol=1e-12, atol=0)
    assert np.allclose(d.sin, [d.cos[2], 0, 0], rtol=1e-12) and d.cos[2] < 0  # b = -κμB/c
    assert d.frequency == pytest.approx(1e8 * mapping.time_unit, rel=1e-15)


def test_harmonic_average_is_an_exact_fourier_sum():
    """Features with known harmonics, recorded at 16 points per period over whole periods (t_start excluded)."""
    w = 0.7
    acc = sde.HarmonicAverage(lambda X: X[:, 0], frequency=w, harmonics=2, t_start=2 * np.pi / w)
    acc.start_chunk(2)
    P = 2 * np.pi / w
    for j in range(0, 3 * 16 + 1):
        t = P + j * P / 16
        f = 0.3 + 0.5 * np.cos(w * t - 0.4) + 0.1 * np.sin(2 * w * t)
        acc.observe(np.array([[f, 0, 0], [2 * f, 0, 0]]), t)
    acc.end_chunk()
    h = acc.harmonics()[:, 0]
    # 0.5 cos(wt - 0.4) = Re(0.5 e^{-0.4i} e^{iwt}) → m₁ = 0.25 e^{-0.4i}; 0.1 sin(2wt) → m₂ = -0.05i; two particles (f, 2f)
    assert np.allclose(h, 1.5 * np.array([0.3, 0.25 * np.exp(-0.4j), -0.05j]), rtol=0, atol=1e-14)


# -- case files -----------------------------------------------------------------------------------
@pytest.mark.parametrize("raw,needle", [
    ({"system": BASE | {"ac_amplitude": 0.01}}, "ac_angular_frequency missing"),
    ({"system": BASE | {"ac_angular_frequency": 1e8, "ac_direction": [0, 0, 1.0]}}, "ac_amplitude missing"),
    ({"system": BASE | {"ac_amplitude": 0.01, "ac_angular_frequency": 1e8, "ac_direction": [0, 0, 0.0]}}, "non-zero 3-vector"),
    ({"system": BASE | {"ac_amplitude": -0.01, "ac_angular_frequency": 1e8}}, "ac_amplitude = -0.01: expected a number > 0"),
    ({"system": {"kind": "rigid-body", "ac_amplitude": 0.01}}, "applies only to [system] kind = \"magnet\""),
    ({"system": BASE, "validation": {"kind": "invariant", "start": [0, 0, 1.0]}}, "start: applies only to [validation] kind = \"magnet-transient\""),
    ({"system": {"kind": "rigid-body"}, "validation": {"kind": "magnet-ac"}}, "needs [system] kind = \"magnet\""),
])
def test_bad_ac_keys_name_the_key(raw, needle):
    with pytest.raises(CaseError) as exc:
        parse_case(raw, source="c.toml")
    assert needle in str(exc.value), str(exc.value)


def test_ac_case_reads_its_field():
    case = load_case(CASES / "magnet-ac.toml")
    assert case.ac_field == {"amplitude": 0.01, "angular_frequency": 2.0e8, "direction": [0.0, 0.0, 1.0], "sine_direction": None}
    assert parse_case({"system": BASE}).ac_field is None


# -- the validations: they pass, and they can fail ---------------------------------------------------
def _run(name, **mc):
    from fokker_planck.validation.strategies import strategy_for

    case = load_case(CASES / name).with_mode("quick")
    from fokker_planck.io.cases import apply_overrides

    case = apply_overrides(case, {("monte-carlo", k): v for k, v in mc.items()})
    return strategy_for(case).run(case, None, "t")


def test_magnet_ac_periodic_state_agrees_and_wrong_amplitude_or_phase_is_rejected():
    out = _run("magnet-ac.toml", seed=mc_seed(11), particles=8192)
    det = [c for c in out.checks if c.kind == "deterministic"]
    stat = [c for c in out.checks if c.kind == "statistical"]
    assert all(c.passed for c in det), [(c.name, c.detail) for c in det]
    assert all(c.p_value > 1e-3 for c in stat), [(c.name, c.p_value, c.detail) for c in stat]
    mean, cov = np.array(out.info["features_mean"]), np.array(out.info["features_cov"])
    sol = np.array([complex(*z) for z in out.info["solver_harmonics"]])
    assert abs(sol[1]) > 0.05 and abs(sol[1].imag) > 0.02  # a real loop: in-phase and out-of-phase parts
    bigger = sol.copy()
    bigger[1] *= 1.2
    turned = sol.copy()
    turned[1] *= np.exp(0.1j)
    for wrong in (bigger, turned):
        assert magnet_harmonics_check(mean, cov, wrong).p_value < 1e-8
    assert magnet_harmonics_check(mean, cov, sol).p_value == pytest.approx(stat[0].p_value, rel=1e-12)


def test_magnet_transient_agrees_and_a_wrong_curve_is_rejected():
    out = _run("magnet-transient.toml", seed=mc_seed(12), particles=8192)
    assert all(c.passed for c in out.checks if c.kind == "deterministic"), [c.detail for c in out.checks]
    stat = [c for c in out.checks if c.kind == "statistical"]
    assert stat[0].p_value > 1e-3, stat[0].detail
    # the same Wald χ² from the info's means and covariance, against curves whose relaxation is 20 % too large / small
    from fokker_planck.validation.statistics import wald_chi2

    mean, cov, sol = (np.array(out.info[k]) for k in ("sampled_means", "covariance", "solver_means"))
    assert wald_chi2("same", mean - sol, cov).p_value == pytest.approx(stat[0].p_value, rel=1e-9)
    final = sol[-1]
    for wrong in (final + 1.2 * (sol - final), final + 0.8 * (sol - final)):
        assert wald_chi2("wrong", mean - wrong, cov).p_value < 1e-8


def test_magnet_equilibrium_law_agrees_and_a_wrong_field_is_rejected():
    """magnet-uniaxial.toml's law (the [validation] kind "invariant" case): time-averaged moments and bins of the
    sampler against the exact Gibbs law exp(-E/kT) — and against the law of the same magnet in a field 20 % larger."""
    from functools import partial

    from fokker_planck.validation.statistics import BinGrid
    from fokker_planck.validation.checks import compare_time_averages
    from fokker_planck.validation.references import exact_reference
    from fokker_planck.validation.strategies import _Moments

    case = load_case(CASES / "magnet-uniaxial.toml")
    model, bins = case.system, BinGrid(24)
    accs = [partial(sde.TimeAverage, _Moments(3), t_start=30.0, name="moments"), partial(sde.TimeAverage, bins.one_hot, t_start=30.0, name="bins")]
    r = sde.sample(model, particles=8192, dt=0.02, t_end=50.0, seed=mc_seed(5), scheme="strang", accumulators=accs, record_every=10, keep_final=False)
    mom, occ = r.accumulators
    right = compare_time_averages(mom, occ, exact_reference(model, degree=3, bins=bins), degree=3, label="sampler")
    assert all(c.p_value > 1e-3 for c in right), [(c.name, c.p_value) for c in right]
    m = case.magnet
    stronger = parse_case({"system": BASE | {"field": (1.2 * np.asarray(m.field)).tolist()}}).system
    wrong = compare_time_averages(mom, occ, exact_reference(stronger, degree=3, bins=bins), degree=3, label="sampler")
    assert wrong[0].p_value < 1e-8, wrong[0]


def test_rotating_field_turns_the_periodic_state_rigidly():
    """Easy axis and static field along z, B₁(x cos ωt + y sin ωt): the problem is symmetric under rotations about z
    combined with time shifts, so the periodic state is a rigid rotation: m_y,1 = -i m_x,1 and m_z,1 = 0 (Wald χ² of the
    four real conditions).  The opposite sense of rotation (m_y,1 = +i m_x,1: a sign error of the sin term) is rejected."""
    from fokker_planck.validation.statistics import wald_chi2

    case = parse_case({"system": BASE | {"field": [0.0, 0.0, 0.005]}})
    mapping = case.magnet.model()
    drive = sde.PeriodicDrive.from_magnet(mapping, amplitude=0.01, frequency=2e8, direction=[1.0, 0, 0], direction2=[0, 1.0, 0])
    P = drive.period
    every = math.ceil(P / 32 / 0.04)
    dt = P / (32 * every)
    acc = lambda: sde.HarmonicAverage(lambda X: X, frequency=drive.frequency, harmonics=1, t_start=2 * P)  # noqa: E731
    r = sde.sample(case.system, particles=8192, dt=dt, t_end=4 * P, seed=mc_seed(21), scheme="strang", accumulators=[acc], record_every=every,
                   keep_final=False, drive=drive)
    h = r.accumulators[0]
    # features: f = (m_x, m_y, m_z) at 0..2, C = 2cos·f at 3..5, S = 2sin·f at 6..8; m₁ = (C - iS)/2
    L = np.zeros((4, 9))
    L[0, 4], L[0, 6] = 1, 1    # C_y + S_x = 2 Re(m_y,1 + i m_x,1)
    L[1, 3], L[1, 7] = 1, -1   # C_x - S_y = 2 Im(m_y,1 + i m_x,1)
    L[2, 5] = L[3, 8] = 1      # m_z,1 = 0
    ok = wald_chi2("rigid rotation", L @ h.mean, L @ h.cov @ L.T)
    assert ok.p_value > 1e-3, (ok, h.harmonics())
    m1 = h.harmonics()[1]
    assert abs(m1[0]) > 0.05  # a response to test against
    L[0, 6], L[1, 7] = -1, 1   # m_y,1 - i m_x,1 = 0: the other sense
    assert wald_chi2("reversed", L @ h.mean, L @ h.cov @ L.T).p_value < 1e-8


def test_driven_run_is_the_same_in_worker_processes():
    """The drive travels to worker processes (pickled) and the streams give the same bits as in one process."""
    model = _model()
    drive = sde.PeriodicDrive(cos=BC, sin=BS, frequency=OMEGA)
    one = sde.sample(model, particles=2 * sde.STREAM_SIZE, dt=0.05, t_end=0.5, seed=8, drive=drive, scheme="strang")
    two = sde.sample(model, particles=2 * sde.STREAM_SIZE, dt=0.05, t_end=0.5, seed=8, drive=drive, scheme="strang", workers=2, block=1)
    assert np.array_equal(one.final, two.final)
