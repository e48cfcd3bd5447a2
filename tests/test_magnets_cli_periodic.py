"""``fokker-planck magnet --ac``: the periodic state under a linear or rotating field, in SI units (seconds, tesla,
A m², joules, watts), its CSV consistent with the summary, and bad options as one line with status 2."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from fokker_planck.io.cases import load_case
from fokker_planck.cli.main import main

CASE = str(Path(__file__).resolve().parent.parent / "validation" / "cases" / "magnet-uniaxial.toml")


def test_magnet_command_rotating_field_in_si(tmp_path, capsys):
    """A rotating field of 5 mT at 100 MHz (ωτ_N ≈ 0.9): periodic.csv has one period of t [s], B [T], ⟨m⟩ and μ⟨m⟩
    [A m²]; the field in it is B₀ + B₁(e cos ωt + e′ sin ωt); the loss per cycle [J] in the summary is
    -∮ μ⟨m⟩·dB from the CSV (periodic trapezoid rule), the power [W] is it times F."""
    out = tmp_path / "rot"
    argv = ["magnet", CASE, "--ac", "0.005:1e8", "--ac-direction", "1,0,0", "--rotating", "0,1,0", "--k", "0", "--out", str(out)]
    assert main(argv) == 0, capsys.readouterr().err
    text = capsys.readouterr().out
    assert "periodic state: B1 = 0.005 T at 1e+08 Hz (rotating)" in text
    summary = json.loads((out / "summary.json").read_text())
    per = summary["periodic"]
    assert per["converged"] and summary["converged"], per["message"]
    assert {"periodic.csv", "hysteresis.png"} <= {p.name for p in out.iterdir()}
    rows = list(csv.DictReader((out / "periodic.csv").open()))
    t = np.array([float(r["t_s"]) for r in rows])
    B = np.array([[float(r[f"B_{c}_T"]) for c in "xyz"] for r in rows])
    mom = np.array([[float(r[f"moment_{c}_A_m2"]) for c in "xyz"] for r in rows])
    m = load_case(CASE).magnet
    w = 2 * np.pi * 1e8
    assert t[-1] < 1e-8 and t[1] - t[0] == pytest.approx(1e-8 / len(t), rel=1e-12)
    assert np.allclose(B, m.field + 0.005 * np.stack([np.cos(w * t), np.sin(w * t), 0 * t], axis=1), rtol=0, atol=1e-15)
    assert np.allclose(mom, m.moment * np.array([[float(r[f"m_{c}"]) for c in "xyz"] for r in rows]), rtol=1e-15, atol=0)
    dBdt = 0.005 * w * np.stack([-np.sin(w * t), np.cos(w * t), 0 * t], axis=1)
    loop = -np.sum(np.einsum("ij,ij->i", mom, dBdt)) * (t[1] - t[0])
    assert per["loss_per_cycle_J"] == pytest.approx(loop, rel=1e-9) and per["loss_per_cycle_J"] > 0
    assert per["loss_power_W"] == pytest.approx(per["loss_per_cycle_J"] * 1e8, rel=1e-14)
    assert per["omega_tau_N"] == pytest.approx(w * m.neel_time, rel=1e-14)


@pytest.mark.parametrize("extra,needle", [(["--ac", "0.01"], "--ac 0.01: expected AMPLITUDE_T:FREQUENCY_HZ"),
                                          (["--ac", "0.01:-5"], "--ac 0.01:-5: expected an amplitude [T] > 0 and a frequency [Hz] > 0"),
                                          (["--rotating", "0,1,0"], "--ac-direction and --rotating need --ac B1:F"),
                                          (["--ac", "0.01:1e6", "--rotating", "0,0"], "--rotating 0,0: expected a non-zero direction")])
def test_magnet_command_bad_ac_options(tmp_path, capsys, extra, needle):
    assert main(["magnet", CASE, "--out", str(tmp_path / "x"), *extra]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()
