"""A magnet case's AC field ([system] ac_*) end to end (issue 11): every command either honours it or refuses.

* ``sample`` drives the sampler with the case's B(t) (the same bits as sde.sample with
  PeriodicDrive.from_magnet) and says so in summary.json; the static run differs;
* ``solve``, ``spectrum``, ``sweep`` and the static validation kinds refuse such a case (status 2, one
  line naming the key and pointing to ``magnet`` / ``validate``), writing nothing;
* ``magnet`` computes the case's own periodic state when --ac is not given;
* a rotating field ([system] ac_sine_direction): the sampler against periodic_state(sine_direction=...)
  passes, and the same sampled features reject the opposite sense of rotation and a 20 % amplitude error.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from fokker_planck.sampling import sde
from fokker_planck.io.cases import CaseError, apply_overrides, load_case, parse_case
from fokker_planck.cli.main import main
from fokker_planck.validation.checks import magnet_harmonics_check

from .conftest import mc_seed

CASES = Path(__file__).resolve().parent.parent / "validation" / "cases"
AC = str(CASES / "magnet-ac.toml")
ROTATING = str(CASES / "magnet-rotating.toml")
BASE = {"kind": "magnet", "k1": 1.1e4, "volume": 1.2e-24, "saturation_magnetisation": 4.8e5, "temperature": 300.0, "damping": 0.3}


def _write(path: Path, raw: dict) -> str:
    """A TOML file of ``raw`` (tables of scalars, lists and inline tables only)."""

    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    lines = []
    for sec, table in raw.items():
        lines.append(f"[{sec}]")
        lines += [f"{k} = {value(v)}" for k, v in table.items()]
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def _static_copy(tmp_path: Path, kind: str = "magnet-ac") -> str:
    raw = tomllib.loads(Path(AC).read_text())
    for k in ("ac_amplitude", "ac_angular_frequency", "ac_direction"):
        raw["system"].pop(k)
    if kind != "magnet-ac":
        raw["validation"] = {"kind": kind}
    return _write(tmp_path / "static.toml", raw)


# -- the refusals ---------------------------------------------------------------------------------
@pytest.mark.parametrize("argv", [["solve", AC, "--direct", "--no-plot"], ["solve", AC, "--t-end", "1", "--no-plot"], ["spectrum", AC, "--k", "1"],
                                  ["sweep", AC, "--set", "monte-carlo.seed=1,2", "--run", "steady"]])
def test_static_commands_refuse_an_ac_case(tmp_path, capsys, argv):
    """Before: solve/spectrum/sweep ran the static field B₀ of an AC case with status 0. Now: status 2, one line."""
    out = tmp_path / "out"
    assert main(argv + (["--out", str(out)] if argv[0] != "spectrum" else [])) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert "[system] ac_amplitude = 0.01" in err and "fokker-planck magnet" in err and "validate" in err, err
    assert not out.exists()


def test_sweep_refuses_an_ac_key_on_its_points(tmp_path, capsys):
    static = _static_copy(tmp_path)
    argv = ["sweep", static, "--set", "system.ac_angular_frequency=2e8", "--set", "system.ac_amplitude=0.01,0.02", "--run", "steady"]
    assert main(argv + ["--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert "--set system.ac_angular_frequency=2e8: 'sweep' works with the static field only" in err, err
    assert not (tmp_path / "s").exists()


def test_validate_refuses_an_ac_case_of_a_static_kind(tmp_path, capsys):
    raw = tomllib.loads(Path(AC).read_text())
    raw["validation"] = {"kind": "invariant"}
    path = _write(tmp_path / "ac-invariant.toml", raw)
    out = tmp_path / "v"
    assert main(["validate", path, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "ac_amplitude" in err and "magnet-ac" in err, err
    assert not out.exists()


# -- sample honours the drive ---------------------------------------------------------------------
def test_sample_runs_the_case_ac_field(tmp_path, capsys):
    """Before: ``sample`` of magnet-ac.toml ran the static field (no drive, the static run's bits). Now its final
    states are those of sde.sample under PeriodicDrive.from_magnet of the case's AC field, summary.json describes the
    drive, and the static case gives other states."""
    args = ["--particles", "600", "--t-end", "4", "--dt", "0.02", "--seed", "5"]
    out, ref = tmp_path / "ac", tmp_path / "static"
    assert main(["sample", AC, "--out", str(out), *args]) == 0, capsys.readouterr().err
    text = capsys.readouterr().out
    assert "driven by the AC field (linear)" in text
    assert main(["sample", _static_copy(tmp_path), "--out", str(ref), *args]) == 0
    summary = json.loads((out / "summary.json").read_text())
    case = load_case(AC)
    drive = sde.PeriodicDrive.from_magnet(case.magnet.model(), amplitude=0.01, frequency=2.0e8, direction=[0.0, 0.0, 1.0])
    d = summary["drive"]
    assert d["amplitude_T"] == 0.01 and d["angular_frequency_rad_per_s"] == 2.0e8 and d["direction"] == [0.0, 0.0, 1.0]
    assert d["sine_direction"] is None and d["model_drive"] == drive.describe()
    assert "under the AC field" in summary["time_averages"]["description"]
    assert json.loads((ref / "summary.json").read_text())["drive"] is None
    with np.load(out / "samples.npz") as z, np.load(ref / "samples.npz") as zr:
        final, static = z["points"], zr["points"]
    direct = sde.sample(case.system, particles=600, dt=0.02, t_end=4.0, seed=5, scheme="strang", drive=drive)
    assert np.array_equal(final, direct.final)
    assert not np.array_equal(final, static)


# -- magnet uses the case's AC field --------------------------------------------------------------
def test_magnet_command_computes_the_case_periodic_state(tmp_path, capsys):
    out = tmp_path / "m"
    assert main(["magnet", ROTATING, "--k", "0", "--no-plot", "--out", str(out)]) == 0, capsys.readouterr().err
    assert "(rotating)" in capsys.readouterr().out
    p = json.loads((out / "summary.json").read_text())["periodic"]
    assert p["from"].endswith("[system] ac_amplitude = 0.01") and p["amplitude_T"] == 0.01
    assert p["frequency_Hz"] == pytest.approx(2.0e8 / (2 * np.pi), rel=1e-15)
    assert p["direction"] == [1.0, 0.0, 0.0] and p["sine_direction"] == [0.0, 1.0, 0.0] and p["converged"]
    assert (out / "periodic.csv").is_file()


# -- the rotating-field case keys -----------------------------------------------------------------
@pytest.mark.parametrize("system,needle", [
    (BASE | {"ac_amplitude": 0.01, "ac_angular_frequency": 1e8, "ac_sine_direction": [0.0, 0.0, 0.0]}, "ac_sine_direction = [0.0, 0.0, 0.0]: expected a non-zero"),
    (BASE | {"ac_sine_direction": [0.0, 1.0, 0.0]}, "an AC field needs ac_amplitude [T] and ac_angular_frequency [rad/s]"),
    (BASE | {"ac_amplitude": 0.01, "ac_angular_frequency": 1e8, "ac_sine_direction": [0.0, 1.0]}, "ac_sine_direction = [0.0, 1.0]: expected a list of 3"),
    ({"kind": "rigid-body", "ac_sine_direction": [0.0, 1.0, 0.0]}, "applies only to [system] kind = \"magnet\""),
])
def test_bad_sine_direction_names_the_key(system, needle):
    with pytest.raises(CaseError) as exc:
        parse_case({"system": system}, source="c.toml")
    assert needle in str(exc.value), str(exc.value)


def test_rotating_case_reads_its_field():
    case = load_case(ROTATING)
    assert case.ac_field == {"amplitude": 0.01, "angular_frequency": 2.0e8, "direction": [1.0, 0.0, 0.0], "sine_direction": [0.0, 1.0, 0.0]}


def test_rotating_field_sampler_agrees_with_the_solver_and_rejects_the_wrong_sense_and_amplitude():
    """magnet-rotating.toml (quick, 4096 paths): the Wald χ² of the sampled harmonics of (m·x, m·y) against
    periodic_state(sine_direction = y) and the loss z-test pass (p > 1e-3); against the periodic state of the
    opposite sense (sine_direction = -y) and of a 20 % smaller amplitude the same features give p < 1e-8."""
    from fokker_planck.magnets import MagnetProblem
    from fokker_planck.validation.strategies import strategy_for

    case = load_case(ROTATING).with_mode("quick")
    case = apply_overrides(case, {("monte-carlo", "particles"): 4096, ("monte-carlo", "seed"): mc_seed(13)})
    out = strategy_for(case).run(case, None, "t")
    assert all(c.passed for c in out.checks if c.kind == "deterministic"), [(c.name, c.detail) for c in out.checks]
    stat = [c for c in out.checks if c.kind == "statistical"]
    assert len(stat) == 2 and all(c.p_value > 1e-3 for c in stat), [(c.name, c.p_value, c.detail) for c in stat]
    assert out.info["probe_names"] == ["m·e", "m·e′"]
    mean, cov = np.array(out.info["features_mean"]), np.array(out.info["features_cov"])
    E = np.array(out.info["probes"])
    right = np.array([[complex(*z) for z in col] for col in out.info["solver_harmonics_by_probe"]]).T
    assert abs(right[1, 0]) > 0.05 and abs(right[1, 1] + 1j * right[1, 0]) < 1e-10  # a rigid rotation, counter-clockwise about z
    assert magnet_harmonics_check(mean, cov, right).p_value == pytest.approx(stat[0].p_value, rel=1e-12)
    mp = MagnetProblem(case.magnet, lmax=out.info["lmax"], tol=case["solver"]["tol"])
    K = out.info["harmonics"]
    for amplitude, sine in ((0.01, [0.0, -1.0, 0.0]), (0.008, [0.0, 1.0, 0.0])):
        ps = mp.periodic_state(amplitude=amplitude, frequency=2.0e8, direction=[1.0, 0.0, 0.0], sine_direction=sine)
        assert ps.converged, ps.message
        wrong = ps.harmonics[: K + 1] @ E.T
        assert magnet_harmonics_check(mean, cov, wrong).p_value < 1e-8, (amplitude, sine)
