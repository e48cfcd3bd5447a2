"""Magnet case files ([system] kind = "magnet") and the command line: the case builds the magnet's model,
the commands report SI quantities, ``fokker-planck magnet`` writes its curve, χ(ω) and figures, and bad
input is one line with status 2."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from fokker_planck import magnets as mg
from fokker_planck.io.cases import CaseError, load_case, parse_case
from fokker_planck.cli.main import main

CASE = str(Path(__file__).resolve().parent.parent / "validation" / "cases" / "magnet-uniaxial.toml")

BASE = {"kind": "magnet", "k1": 1.1e4, "volume": 1.2e-24, "saturation_magnetisation": 4.8e5, "temperature": 300.0, "damping": 0.3}


def test_case_builds_the_magnet_and_its_model():
    """The case's system is Magnet.model().model (c = σ = 1, θ = α) and case.magnet the SI magnet."""
    case = load_case(CASE)
    m = case.magnet
    assert isinstance(m, mg.Magnet) and isinstance(m.anisotropy, mg.UniaxialAnisotropy)
    assert m.volume == 1.2e-24 and m.damping == 0.3 and m.gyromagnetic_ratio == mg.ELECTRON_GYROMAGNETIC_RATIO
    assert np.allclose(m.field, [0.005, 0.0, 0.008660254037844387], rtol=0, atol=0)
    ref = m.model().model
    assert case.system.describe() == ref.describe()
    assert case.system.dissipation.theta == 0.3 and case.system.noise.isotropic_sigma == 1.0
    assert case.kind.name == "so3"


def test_cubic_and_tensor_cases():
    cub = parse_case({"system": {**BASE, "anisotropy": "cubic", "k1": -1.1e4, "k2": 2e3}})
    assert isinstance(cub.magnet.anisotropy, mg.CubicAnisotropy) and cub.magnet.anisotropy.k2 == 2e3
    assert np.array_equal(cub.magnet.anisotropy.axes, np.eye(3))
    ten = parse_case({"system": {k: v for k, v in BASE.items() if k != "k1"} | {"anisotropy": "tensor", "tensor": [[1e4, 0, 0], [0, 0, 0], [0, 0, -1e4]]}})
    assert np.allclose(ten.magnet.anisotropy.tensor, np.diag([1e4, 0.0, -1e4]))


@pytest.mark.parametrize("system,needle", [
    ({k: v for k, v in BASE.items() if k != "volume"}, "needs volume"),
    (BASE | {"volume": -1.0}, "volume = -1.0: expected a number > 0"),
    (BASE | {"tensor": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}, "tensor: does not apply to anisotropy = \"uniaxial\""),
    (BASE | {"field": [0.0, 0.01]}, "applied field B [T] of a magnet"),
    (BASE | {"axis": [0.0, 0.0, 0.0]}, "axis"),
    (BASE | {"inertia": [1.0, 2.0, 3.0]}, "inertia: applies only to"),
    ({"kind": "rigid-body", "volume": 1e-24}, "volume: applies only to [system] kind = \"magnet\""),
])
def test_bad_magnet_case_names_the_key(system, needle):
    with pytest.raises(CaseError, match=None) as exc:
        parse_case({"system": system}, source="c.toml")
    assert needle in str(exc.value), str(exc.value)


def test_noise_and_dissipation_do_not_apply_to_a_magnet():
    for sec, key, val in (("noise", "sigma", 0.5), ("dissipation", "theta", 1.0)):
        with pytest.raises(CaseError, match=f"{key}: applies only to"):
            parse_case({"system": BASE, sec: {key: val}}, source="c.toml")


def test_spectrum_and_solve_report_si(tmp_path, capsys):
    """spectrum: the relaxation time in seconds is the model's times τ_N; solve: ⟨m⟩ of the Gibbs law in the summary."""
    assert main(["spectrum", CASE, "--k", "1", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    tn = load_case(CASE).magnet.neel_time
    assert s["magnet"]["neel_time_s"] == pytest.approx(tn, rel=1e-15)
    assert s["magnet"]["relaxation_time_s"] == pytest.approx(s["relaxation_time"] * tn, rel=1e-14)
    out = tmp_path / "solve"
    assert main(["solve", CASE, "--direct", "--out", str(out), "--no-plot"]) == 0
    assert "tau_N =" in capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["parameters"]["noise"]["sigma"] == 1.0 and summary["parameters"]["dissipation"]["theta"] == 0.3
    assert "tensor" not in summary["parameters"]["system"]
    assert summary["magnet"]["equilibrium_mean_m_error"] <= 1e-10


def test_magnet_command_writes_curve_chi_and_figures(tmp_path, capsys):
    out = tmp_path / "m"
    argv = ["magnet", CASE, "--curve", "field=0:0.04:9", "--chi", "1e4:1e11:30", "--k", "0", "--out", str(out)]
    assert main(argv) == 0, capsys.readouterr().err
    text = capsys.readouterr().out
    assert "tau_int" in text and "converged" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["converged"] and summary["curve"]["converged"] and summary["chi"]["converged"]
    assert {p.name for p in out.iterdir()} >= {"curve.csv", "chi.csv", "summary.json", "magnetisation.png", "chi-debye.png", "chi-cole-cole.png"}
    rows = list(csv.DictReader((out / "curve.csv").open()))
    assert len(rows) == 9 and float(rows[0]["B_T"]) == 0.0 and 0 < float(rows[-1]["m_along_u"]) < 1
    chi = list(csv.DictReader((out / "chi.csv").open()))
    assert len(chi) == 30
    # the lowest frequency is far below the Néel rate: χ′ ≈ the static value, χ″ ≥ 0 everywhere (dissipation)
    assert float(chi[0]["chi_reduced_real"]) == pytest.approx(summary["chi"]["static_reduced"], rel=1e-3)
    assert all(float(r["chi_reduced_imag_double_prime"]) >= -1e-12 for r in chi)
    assert summary["relaxation"]["integral_time_s"] == pytest.approx(summary["relaxation"]["integral_time_tau_N"] * summary["neel_time_s"], rel=1e-14)


@pytest.mark.parametrize("extra,needle", [(["--curve", "0:1"], "--curve 0:1: expected START:STOP:COUNT"),
                                          (["--chi", "0:1e6:10"], "--chi 0:1e6:10: expected START, STOP > 0"),
                                          (["--probe", "0,0"], "--probe 0,0")])
def test_magnet_command_bad_options(tmp_path, capsys, extra, needle):
    assert main(["magnet", CASE, "--out", str(tmp_path / "x"), *extra]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_magnet_command_refuses_other_kinds(tmp_path, capsys):
    paper = str(Path(CASE).with_name("paper-rigid-body.toml"))
    assert main(["magnet", paper, "--out", str(tmp_path / "x")]) == 2
    assert "needs [system] kind = \"magnet\"" in capsys.readouterr().err


def test_si_seconds_follow_the_model_time():
    """The mapping both ways through a case: τ_int [s] from the case's magnet equals the model's τ_int × τ_N."""
    case = load_case(CASE)
    r = mg.MagnetProblem(case.magnet).relaxation(k=0)
    assert r.converged, r.message
    assert r.integral_time == pytest.approx(r.integral_time_reduced * case.magnet.neel_time, rel=1e-14)
    assert math.isfinite(r.effective_time) and 0 < r.effective_time < r.integral_time
