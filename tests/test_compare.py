"""fokker-planck compare: a steady-state solve against the time averages a sample wrote.

The sample's summary.json is written here by hand from the solve's expectations shifted by
known multiples of the standard error, so the z-scores, the Holm decision and the exit
status are known exactly (the sampler itself is tested elsewhere)."""

from __future__ import annotations

import json

import pytest

from fokker_planck.cli.main import main
from fokker_planck.validation.compare import compare_runs

CASE = '[system]\nkind = "rigid-body"\ninertia = [1.0, 2.0, 3.0]\n[noise]\nsigma = 0.5\n[dissipation]\ntheta = 0.5\n[solver]\nlmax = 28\n'


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    d = tmp_path_factory.mktemp("cmp")
    (d / "case.toml").write_text(CASE)
    assert main(["solve", str(d / "case.toml"), "--direct", "--out", str(d / "solve"), "--no-plot"]) == 0
    return d


def _fake_sample(d, solved, shifts, *, theta=0.5):
    """A sample directory whose time averages are the exact Gibbs values (β = 4) + shift·s.e."""
    import fokker_planck as fp

    s = json.loads((solved / "solve" / "summary.json").read_text())
    m = fp.Model(hamiltonian=fp.rigid_body([1.0, 2.0, 3.0]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(theta=0.5))
    g = fp.exact_invariant_density(m)
    exact = {"Pi_1": 0.0, "Pi_2": 0.0, "Pi_3": 0.0, "energy": float(g.expectation(m.hamiltonian.value))}
    se = 1e-3
    params = json.loads(json.dumps(s["parameters"]))
    params["dissipation"]["theta"] = theta
    summary = {"case": "case", "parameters": params, "system": s["system"],
               "time_averages": {"from_time": 30.0, "to_time": 60.0, "particles": 1000,
                                 "observables": {k: {"mean": v + shifts.get(k, 0.0) * se, "standard_error": se, "effective_sample_size": 1000.0}
                                                 for k, v in exact.items()}}}
    d.mkdir()
    (d / "summary.json").write_text(json.dumps(summary))
    return d


def test_compare_passes_a_sample_of_the_same_law(solved, tmp_path, capsys):
    sample = _fake_sample(tmp_path / "mc", solved, {"Pi_1": 1.0, "energy": -2.0})
    r = compare_runs(solved / "solve", sample)
    z = {row["observable"]: row["z"] for row in r["rows"]}
    assert set(z) == {"Pi_1", "Pi_2", "Pi_3", "energy"}
    assert z["Pi_1"] == pytest.approx(1.0, abs=1e-6) and z["energy"] == pytest.approx(-2.0, abs=1e-6)  # solver exact to 1e-9 s.e.
    assert r["passed"]
    out = tmp_path / "cmp"
    assert main(["compare", str(solved / "solve"), str(sample), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "energy" in text and "PASS" in text
    assert (out / "compare.png").stat().st_size > 5000 and json.loads((out / "compare.json").read_text())["passed"]


def test_compare_fails_beyond_the_holm_bound(solved, tmp_path):
    # 4 z's at α = 0.01: the largest is tested at α/4, bound Φ⁻¹(1 - 0.00125) ≈ 3.02
    sample = _fake_sample(tmp_path / "mc", solved, {"energy": 3.5})
    r = compare_runs(solved / "solve", sample)
    row = {x["observable"]: x for x in r["rows"]}["energy"]
    assert row["holm_bound"] == pytest.approx(3.0233, abs=1e-3) and not row["passed"] and not r["passed"]
    assert main(["compare", str(solved / "solve"), str(sample)]) == 1
    ok = _fake_sample(tmp_path / "mc2", solved, {"energy": 2.9})
    assert main(["compare", str(solved / "solve"), str(ok)]) == 0


def test_compare_refuses_two_different_cases(solved, tmp_path, capsys):
    sample = _fake_sample(tmp_path / "mc", solved, {}, theta=1.0)
    assert main(["compare", str(solved / "solve"), str(sample)]) == 2
    err = capsys.readouterr().err
    assert "not the same case" in err and "[dissipation]" in err
