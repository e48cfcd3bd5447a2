"""Inputs whose derived quantities leave the floats, samples too small for a statistic, and numerical
failures that escape a solver: each ends in one line and an exit status, never a traceback."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import fokker_planck as fp
from fokker_planck.cli.main import main
from fokker_planck.errors import EXIT_BAD_INPUT, EXIT_NOT_TRUSTED

CASES = Path(__file__).resolve().parent.parent / "validation" / "cases"
GIBBS = str(CASES / "gibbs-beta-0.5.toml")


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    return err


@pytest.mark.parametrize("sigma", [1e-300, 1e-160, 1e200])
def test_noise_whose_square_leaves_the_floats_is_refused_at_construction(sigma):
    with pytest.raises(fp.InvalidParameterError, match="noise sigma"):
        fp.Noise.isotropic(sigma)
    from fokker_planck.systems.so4 import SO4Noise

    with pytest.raises(fp.InvalidParameterError, match="noise sigma"):
        SO4Noise(vectors=sigma * np.eye(6))


def test_a_gibbs_beta_that_overflows_is_refused_at_construction():
    with pytest.raises(fp.InvalidParameterError, match="overflows"):
        fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(1e-140), dissipation=fp.Dissipation(1e30))


@pytest.mark.parametrize("argv", [
    ["solve", GIBBS, "--sigma", "1e-300"],
    ["sweep", GIBBS, "--set", "noise.sigma=1e-300"],
    ["solve", str(CASES / "so4-gibbs.toml"), "--sigma", "1e-300", "--direct"],
])
def test_tiny_sigma_on_the_command_line_is_one_line_naming_it(tmp_path, capsys, argv):
    assert main([*argv, "--out", str(tmp_path / "o")]) == EXIT_BAD_INPUT
    assert "1e-300" in _one_line(capsys)


def test_tiny_sigma_in_a_case_file_names_its_key(tmp_path, capsys):
    case = tmp_path / "bad.toml"
    case.write_text(Path(GIBBS).read_text().replace("sigma = 0.5", "sigma = 1e-300"))
    assert "sigma = 1e-300" in case.read_text()
    for command in ("solve", "validate"):
        assert main([command, str(case), "--out", str(tmp_path / command)]) == EXIT_BAD_INPUT
        err = capsys.readouterr().err
        assert "Traceback" not in err and "[noise] sigma = 1e-300" in err.strip().splitlines()[-1]


def test_validation_with_too_few_particles_for_its_statistics_names_particles(tmp_path, capsys):
    from fokker_planck.validation.strategies import minimum_particles

    assert minimum_particles(4, 24) == 240  # 24 moments (l <= 4): 10 per degree of freedom
    assert main(["validate", str(CASES / "uniform-isotropic.toml"), "--particles", "1", "--out", str(tmp_path / "o")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "Traceback" not in err and "--particles 1" in err.strip().splitlines()[-1]  # (after the case's progress line)


@pytest.mark.parametrize("error", [np.linalg.LinAlgError("SVD did not converge"), ZeroDivisionError("float division by zero"),
                                   FloatingPointError("overflow"), OverflowError("math range error")])
def test_a_numerical_failure_escaping_a_command_is_one_line_and_status_3(tmp_path, capsys, monkeypatch, error):
    from fokker_planck.cli import commands

    def fail(args):
        raise error

    monkeypatch.setattr(commands, "cmd_solve", fail)
    assert main(["solve", GIBBS, "--out", str(tmp_path / "o")]) == EXIT_NOT_TRUSTED
    assert _one_line(capsys).startswith("fokker-planck: numerical failure:")
