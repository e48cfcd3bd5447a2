"""The command line: files it writes, its JSON, and one-line errors with status 2."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from fokker_planck.cli.main import main

PAPER = str(Path(__file__).resolve().parent.parent / "validation" / "cases" / "paper-rigid-body.toml")


def _write(tmp_path, text, name="case.toml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_solve_direct_json(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["solve", PAPER, "--direct", "--lmax", "24", "--out", str(out), "--json", "--no-plot"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["converged"] and summary["error_vs_exact"] < 1e-12
    z = np.load(out / "solution.npz")
    assert z["points"].shape[1] == 3 and z["weights"].shape == z["density"].shape
    assert z["weights"].sum() == pytest.approx(4 * math.pi, rel=1e-13)
    assert np.sum(z["weights"] * z["density"]) == pytest.approx(1.0, rel=1e-13)
    assert int(z["lmax"]) == 24 and int(z["format_version"]) == 1 and z["l"].shape == z["coefficients"].shape
    on_disk = json.loads((out / "summary.json").read_text())
    for key in ("mass", "time", "converged", "residual", "wall_time_s", "error_vs_exact"):
        assert key in on_disk
    assert on_disk["provenance"]["git_revision"]


def test_solve_evolution_writes_snapshots_and_observables(tmp_path, capsys):
    case = _write(tmp_path, '[initial]\nkind = "von-mises-fisher"\nmean = [0, 0, 1]\nkappa = 5.0\n[time]\nt_end = 2.0\nsnapshots = [0.5, 1.0]\noutputs = 8\n[solver]\nlmax = 22\n')
    out = tmp_path / "run"
    assert main(["solve", case, "--out", str(out)]) == 0
    assert "error vs" in capsys.readouterr().out
    rows = (out / "observables.csv").read_text().strip().splitlines()
    assert rows[0].startswith("time,mass") and len(rows) == 1 + 9  # t = 0 and 8 outputs
    assert sorted(p.name for p in (out / "snapshots").iterdir()) == ["t=0.5.npz", "t=1.npz"]
    assert (out / "density.png").exists() and (out / "observables.png").exists()
    assert main(["plot", str(out)]) == 0
    assert (out / "snapshots" / "t=1.png").exists()


def test_existing_output_needs_force(tmp_path, capsys):
    """An earlier output of the tool is replaced only with --force (a directory the tool did
    not write is never replaced: tests/test_cli_trust.py)."""
    out = tmp_path / "run"
    argv = ["solve", PAPER, "--direct", "--lmax", "24", "--out", str(out), "--no-plot"]
    assert main(argv) == 0
    capsys.readouterr()
    first = (out / "summary.json").read_text()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--force" in err[0]
    assert (out / "summary.json").read_text() == first
    assert main(argv + ["--force"]) == 0


@pytest.mark.parametrize(
    "text, needle",
    [
        ("[system]\ninertia = [1, 2]\n", "[system] inertia"),
        ("[system]\ninertai = [1, 2, 3]\n", "unknown key [system] 'inertai'"),
        ("[noise]\nsigma = -1\n", "[noise] sigma = -1"),
        ("[dissipation]\ntheta = -0.5\n", "[dissipation] theta = -0.5"),
        ("[solver]\nlmax = 1\n", "lmax must be >= 2"),
        ("[bogus]\nx = 1\n", "unknown section [bogus]"),
        ("[dissipation]\nform = \"lindblad\"\n", "one of casimir, noise-matched"),
        ("[system\n", "not valid TOML"),
    ],
)
def test_bad_case_file_is_one_line_status_2(tmp_path, capsys, text, needle):
    case = _write(tmp_path, text)
    assert main(["solve", case, "--direct", "--out", str(tmp_path / "o"), "--no-plot"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert "Traceback" not in err[0]


def test_bad_option_is_status_2(tmp_path, capsys):
    assert main(["solve", PAPER, "--lmax", "abc", "--out", str(tmp_path / "o")]) == 2
    assert "--lmax" in capsys.readouterr().err
    assert main(["solve", PAPER, "--theta", "-1", "--direct", "--out", str(tmp_path / "o")]) == 2
    assert "theta" in capsys.readouterr().err
    assert main(["solve", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "cannot read case file" in capsys.readouterr().err


def test_help_everywhere(capsys):
    for argv in (["--help"], ["solve", "--help"], ["validate", "--help"], ["sample", "--help"]):
        assert main(argv) == 0
    assert "example" in capsys.readouterr().out


def test_spectrum_and_sample(tmp_path, capsys):
    assert main(["spectrum", PAPER, "--lmax", "20", "--k", "3", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["relaxation_time"] == pytest.approx(4.218, rel=1e-3) and len(s["eigenvalues"]) == 3
    out = tmp_path / "mc"
    assert main(["sample", PAPER, "--particles", "5000", "--dt", "0.1", "--t-end", "1.0", "--seed", "4", "--out", str(out)]) == 2
    err = capsys.readouterr().err  # both the option and the case key are named, by the blame mechanism
    assert "--dt 0.1" in err and "[time] snapshots = [0.25, 1.0, 4.0]" in err and "0.25 is not a whole number of steps" in err
    assert main(["sample", PAPER, "--particles", "5000", "--dt", "0.05", "--t-end", "1.0", "--seed", "4", "--out", str(out)]) == 0
    z = np.load(out / "samples.npz")
    assert z["points"].shape == (5000, 3) and int(z["seed"]) == 4 and float(z["time"]) == pytest.approx(1.0)
    assert np.allclose(np.linalg.norm(z["points"], axis=1), 1.0, atol=1e-13)
    on_disk = json.loads((out / "summary.json").read_text())
    assert set(on_disk["parameters"]) == {"system", "noise", "dissipation", "initial", "monte-carlo"}  # no [solver], [time], [validation]
    assert on_disk["parameters"]["monte-carlo"]["particles"] == 5000 and on_disk["system"]["radius"] == 1.0


def test_interrupted_solve_keeps_written_snapshots(tmp_path, monkeypatch, capsys):
    """A Ctrl-C during the run: status 130, and the snapshots and rows already written are intact."""
    from fokker_planck.cli.shared import _Progress

    def interrupt_late(self, done, total):
        if done >= 1.0:
            raise KeyboardInterrupt

    monkeypatch.setattr(_Progress, "__call__", interrupt_late)
    case = _write(tmp_path, "[time]\nt_end = 2.0\nsnapshots = [0.5, 1.0]\noutputs = 4\n[solver]\nlmax = 12\n")
    out = tmp_path / "run"
    assert main(["solve", case, "--out", str(out), "--no-plot"]) == 130
    assert "interrupted" in capsys.readouterr().err
    z = np.load(out / "snapshots" / "t=0.5.npz")
    assert float(z["time"]) == 0.5 and np.isfinite(z["coefficients"]).all()
    assert not list(out.glob(".*.tmp")) and not list((out / "snapshots").glob(".*.tmp"))
    rows = (out / "observables.csv").read_text().strip().splitlines()
    assert len(rows) >= 3  # header, t = 0, t = 0.5 at least


def test_command_line_overrides_win_over_the_mode_tables():
    from fokker_planck.io.cases import apply_overrides, load_case

    case = apply_overrides(load_case(PAPER), {("monte-carlo", "particles"): 5000})
    assert case.with_mode("quick")["monte-carlo"]["particles"] == 5000
    assert case.with_mode("quick")["monte-carlo"]["dt"] == 0.1  # the rest of the quick table still applies
    assert load_case(PAPER).with_mode("full")["monte-carlo"]["particles"] == 400000
