"""Bad input to the API and the command line: an error naming the value and what was expected, never
a traceback, a plain numpy error or a silent garbage result; summaries that say what was computed."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fokker_planck as fp
from fokker_planck.cli.main import main
from fokker_planck.errors import InvalidParameterError, InvalidTypeError, SolverError

BODY = '[system]\nkind = "rigid-body"\ninertia = [1.0, 2.0, 3.0]\n[noise]\nsigma = 0.5\n[dissipation]\ntheta = 0.5\n'
CASES = Path(__file__).resolve().parent.parent / "validation" / "cases"


def _write(tmp_path: Path, text: str, name: str = "case.toml") -> str:
    p = tmp_path / name
    p.write_text(BODY + text)
    return str(p)


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


@pytest.fixture(scope="module")
def problem():
    model = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(theta=0.5))
    p = fp.FokkerPlanckProblem(model, lmax=8)
    return model, p, p.initial("uniform")


@pytest.mark.parametrize("call, name", [
    (lambda m, p, x0: p.evolve(x0, t_end=1.0, output_times="a"), "output_times"),
    (lambda m, p, x0: p.evolve("abc", t_end=1.0), "x0"),
    (lambda m, p, x0: p.evolve(x0, t_end=1.0, callback=1), "callback"),
    (lambda m, p, x0: p.density(x0, points="a"), "points"),
    (lambda m, p, x0: fp.sample(m, particles=8, dt=0.1, t_end=1.0, seed=1, snapshot_times=["a"]), "snapshot_times"),
    (lambda m, p, x0: fp.sample(m, particles=8, dt=0.1, t_end=1.0, seed=1, snapshot_times=[math.nan]), "snapshot_times"),
    (lambda m, p, x0: fp.exponent_sum_prediction(fp.HeavyTop(inertia=[1, 2, 3], chi=[0, 0, 1], sigma=0.5 * np.eye(3))), "model"),
], ids=["output_times", "x0", "callback", "points", "snapshot-text", "snapshot-nan", "heavy-top-exponent-sum"])
def test_a_bad_argument_is_named_with_what_was_expected(problem, call, name):
    with pytest.raises((InvalidTypeError, InvalidParameterError), match=rf"^{name} must (be|have)"):
        call(*problem)


def test_so4_observables_of_text_name_the_coefficients():
    body = fp.SO4Model(hamiltonian=fp.so4_rigid_body([0.5, 1, 2, 4]), noise=fp.SO4Noise.isotropic(0.5), dissipation=fp.Dissipation(theta=0.5))
    with pytest.raises(InvalidTypeError, match="^coefficients must be an array of real numbers"):
        fp.FokkerPlanckProblem(body, lmax=2).observables("abc")


@pytest.mark.parametrize("change", [{"period": 1e300}, {"theta": 1e6}], ids=["period", "theta"])
def test_a_kicked_flow_the_steps_cannot_follow_is_an_error_not_nan(change):
    system = fp.KickedRigidBody(**({"inertia": [1.0, 2.0, 3.0], "theta": 0.2, "kick": [0.3, 0.3, 0.3]} | change))
    with pytest.raises(SolverError, match="non-finite states.*raise substeps"):
        fp.kicked_map(system, "uniform", kicks=3, bodies=4)
    with pytest.raises(SolverError, match="non-finite states"):
        fp.kicked_lyapunov(system, transient=0, kicks=2, blocks=1, bodies=4)


def test_spectrum_with_stdout_closed_does_not_trace_back(tmp_path):
    case = _write(tmp_path, "[solver]\nlmax = 24\n")
    r = subprocess.run(["sh", "-c", 'exec "$0" -m fokker_planck spectrum "$1" --k 2 >&-', sys.executable, case], capture_output=True, text=True, timeout=300)
    assert "Traceback" not in r.stderr and r.returncode == 0, r.stderr


# -- plot of files that cannot be a density ----------------------------------------------------------
@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    d = tmp_path_factory.mktemp("solved")
    case = d / "case.toml"
    case.write_text(BODY + "[solver]\nlmax = 24\n")
    assert main(["solve", str(case), "--direct", "--no-plot", "--out", str(d / "run")]) == 0
    return d / "run"


@pytest.mark.parametrize("damage, words", [
    ({"density": lambda z: z["density"] * np.nan}, "non-finite value(s) (NaN or inf)"),
    ({"radius": lambda z: np.array(-1.0)}, "radius = -1 is not a positive number"),
    ({"radius": lambda z: np.array(1e308)}, "radius = 1e+308 is not a positive number up to"),
    ({"weights": lambda z: 0 * z["weights"]}, "area weights are not"),
    ({"format_version": lambda z: np.array(99)}, "format_version = 99; expected 1"),
    ({"density": lambda z: z["density"] + 1j}, "density are not real numbers"),
], ids=["nan-density", "negative-radius", "huge-radius", "zero-weights", "format-version", "complex-density"])
def test_plot_refuses_a_file_that_cannot_be_a_density(solved, tmp_path, capsys, damage, words):
    import shutil

    out = tmp_path / "run"
    shutil.copytree(solved, out)
    capsys.readouterr()
    sol = out / "solution.npz"
    z = dict(np.load(sol))
    z.update({k: f(z) for k, f in damage.items()})
    np.savez(sol, **z)
    assert main(["plot", str(out)]) == 2
    line = _one_line(capsys)
    assert str(sol) in line and words in line
    assert not (out / "density.png").exists()


# -- what the sampler's summary says about its time averages ------------------------------------------
def _averages(tmp_path, capsys, mc: str, extra: str = "") -> dict:
    case = _write(tmp_path, "[monte-carlo]\n" + mc + extra)
    assert main(["sample", case, "--out", str(tmp_path / "mc")]) == 0
    capsys.readouterr()
    return json.loads((tmp_path / "mc" / "summary.json").read_text())["time_averages"]


def test_time_averages_report_the_window_actually_recorded(tmp_path, capsys):
    # records every 10 steps of 0.01: the burn-in 0.013 is off that grid, the first state averaged is at t = 0.1
    ta = _averages(tmp_path, capsys, "particles = 64\ndt = 0.01\nt_end = 0.3\nburn_in = 0.013\nseed = 2\n")
    assert (ta["from_time"], ta["to_time"], ta["burn_in"], ta["states_per_path"]) == (pytest.approx(0.1), pytest.approx(0.3), 0.013, 3)
    assert ta["note"] == ""


def test_one_state_per_path_is_not_called_a_time_average(tmp_path, capsys):
    ta = _averages(tmp_path, capsys, "particles = 64\ndt = 0.5\nt_end = 4.0\nburn_in = 2.0\nseed = 2\n", "[validation]\nrecord_every = 10\n")
    assert (ta["from_time"], ta["to_time"], ta["states_per_path"]) == (4.0, 4.0, 1)
    assert "one state per path" in ta["note"] and "record_every = 10" in ta["note"]


def test_one_particle_says_why_there_are_no_averages(tmp_path, capsys):
    ta = _averages(tmp_path, capsys, "particles = 1\ndt = 0.1\nt_end = 1.0\nburn_in = 0.5\nseed = 2\n")
    assert ta["observables"] == {} and "one particle" in ta["note"] and "particles" in ta["note"]


def test_validate_refuses_lmax_for_a_case_without_a_spectral_solver(tmp_path, capsys):
    assert main(["validate", str(CASES / "heavy-top-uniform.toml"), "--lmax", "auto", "--out", str(tmp_path / "v")]) == 2
    line = _one_line(capsys)
    assert "--lmax auto: does not apply" in line and "heavy-top" in line
    assert not (tmp_path / "v").exists()


# -- messages that name the real cause ------------------------------------------------------------------
def _magnet_case(tmp_path, volume: float, lmax: int = 16) -> str:
    text = (CASES / "magnet-uniaxial.toml").read_text().replace("volume = 1.2e-24", f"volume = {volume!r}").replace('lmax = "auto"', f"lmax = {lmax}")
    p = tmp_path / "magnet.toml"
    p.write_text(text)
    return str(p)


def test_a_magnet_whose_law_is_out_of_reach_is_told_its_own_keys(tmp_path, capsys):
    case = _magnet_case(tmp_path, 1.2e-19)  # K V / kT ~ 3e5
    assert main(["magnet", case, "--out", str(tmp_path / "m"), "--no-plot"]) == 3
    line = _one_line(capsys)
    assert "K V/kT = 3.187e+05" in line and "[system] k1, volume" in line and "temperature" in line
    assert "beta" not in line and not (tmp_path / "m").exists()


def test_magnet_k_beyond_the_basis_is_blamed_on_k(tmp_path, capsys):
    case = _magnet_case(tmp_path, 1.2e-24)
    assert main(["magnet", case, "--out", str(tmp_path / "m"), "--no-plot", "--k", "100000"]) == 2
    assert _one_line(capsys).startswith("fokker-planck: error: --k 100000: ")


def test_noise_so_weak_that_beta_overflows_names_sigma(tmp_path, capsys):
    case = _write(tmp_path, "[solver]\nlmax = 8\n")
    assert main(["solve", case, "--direct", "--no-plot", "--out", str(tmp_path / "o"), "--sigma", "1e-140", "--theta", "1e30"]) == 2
    line = _one_line(capsys)
    assert "--sigma 1e-140" in line and "--theta 1e30" in line and "beta = 2 theta / sigma^2" in line
    assert main(["solve", case, "--direct", "--no-plot", "--out", str(tmp_path / "o"), "--sigma", "1e-160"]) == 2
    line = _one_line(capsys)  # sigma^2 itself would underflow: refused with the range a model takes
    assert "--sigma 1e-160" in line and "outside [1e-150, 1e+150]" in line


def test_a_bad_initial_mean_in_sample_is_blamed_on_initial_mean(tmp_path, capsys):
    init = '[initial]\nkind = "von-mises-fisher"\nmean = {m}\nkappa = 5.0\n[monte-carlo]\nparticles = 8\ndt = 0.1\nt_end = 1.0\nburn_in = 0.5\n'
    case = _write(tmp_path, init.format(m="[0.0, 0.0, 0.0]"))
    assert main(["sample", case, "--out", str(tmp_path / "a")]) == 2
    line = _one_line(capsys)
    assert "[initial] mean = [0.0, 0.0, 0.0]" in line and "[monte-carlo]" not in line
    huge = _write(tmp_path, init.format(m="[1e300, 1e300, 0.0]"), "huge.toml")  # a direction: no overflow, no warning
    assert main(["sample", huge, "--out", str(tmp_path / "b")]) == 0
    assert capsys.readouterr().err == ""


def test_a_snapshot_after_t_end_names_the_snapshots_and_the_value(tmp_path, capsys):
    case = _write(tmp_path, "[solver]\nlmax = 8\n[time]\nt_end = 1.0\nsnapshots = [0.5, 2.0]\n")
    assert main(["solve", case, "--no-plot", "--out", str(tmp_path / "o")]) == 2
    line = _one_line(capsys)
    assert "[time] snapshots = [0.5, 2.0]" in line and "t = 2 is after" in line and "[time] t_end = 1.0" in line


@pytest.mark.parametrize("model, words", [
    (lambda: fp.Model(hamiltonian=fp.rigid_body([1e-300, 1, 1]), noise=fp.Noise.isotropic(0.5)), "drift rates"),
    (lambda: fp.Model(hamiltonian=fp.FunctionHamiltonian(lambda P: np.full(P.shape[:-1], np.nan), lambda P: np.full(P.shape, np.nan), degree=2),
                      noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(theta=0.5)), "drift of the generator is not finite"),
], ids=["rates-1e300", "nan-hamiltonian"])
def test_a_singular_generator_names_its_numerical_cause(model, words):
    with pytest.raises(SolverError, match=words) as info:
        fp.FokkerPlanckProblem(model(), lmax=8).steady_state()
    assert "not unique" not in str(info.value)


def test_so4_noise_on_the_first_block_only_is_refused_before_solving():
    body = fp.SO4Model(hamiltonian=fp.so4_rigid_body([0.5, 1, 2, 4]), noise=fp.SO4Noise(vectors=0.5 * np.eye(6)[:3]),
                       dissipation=fp.Dissipation(theta=0.5))
    p = fp.FokkerPlanckProblem(body, lmax=4)
    for call in (p.steady_state, lambda: p.spectrum(k=2)):
        with pytest.raises(SolverError, match="Lie algebra of dimension 3 < 6.*not unique"):
            call()
    with pytest.raises(SolverError, match="dimension 3 < 6"):
        fp.FokkerPlanckProblem(body, lmax="auto")


def test_an_evolution_too_long_for_its_method_names_t_end_or_dt(tmp_path, capsys):
    m = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(theta=0.5))
    p = fp.FokkerPlanckProblem(m, lmax=8)
    x0 = p.initial("uniform")
    with pytest.raises(fp.InvalidParameterError, match=r"t_end = 1e\+308: t_end·‖𝓛‖₁ = .* beyond the exponential propagator"):
        p.evolve(x0, t_end=1e308)
    with pytest.raises(fp.InvalidParameterError, match=r"dt = 1e-308: t / dt = .* expected at most"):
        p.evolve(x0, t_end=1.0, method="bdf2", dt=1e-308)
    case = _write(tmp_path, "[solver]\nlmax = 8\n")
    assert main(["solve", case, "--no-plot", "--out", str(tmp_path / "o"), "--t-end", "1e308"]) == 2
    assert "--t-end 1e308" in _one_line(capsys)


def test_a_kick_whose_angle_overflows_is_refused_by_name():
    body = fp.KickedRigidBody(inertia=[1, 2, 3], theta=0.1, kick=[1e300, 1e300, 0])
    with pytest.raises(fp.InvalidParameterError, match="kick must have a finite angle"):
        fp.kicked_map(body, np.array([0.0, 0.0, 1.0]), kicks=3)
