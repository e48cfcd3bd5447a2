"""The command line under hostile use: it never deletes what it did not write, never leaves a
partial directory or a temporary file, gives one line (no traceback) for bad input and OS
errors, exits 3 for a result that is not trusted, and blames a value on where it came from."""

from __future__ import annotations

import dataclasses
import errno
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fokker_planck as fp
import fokker_planck.io.files as files
import fokker_planck.spectral.sphere.problem as problem_module
from fokker_planck.cli.main import main
from fokker_planck.errors import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_NOT_TRUSTED, InvalidParameterError, SolverError
MARKER = ".fokker-planck-output"  # the documented marker of an output directory

ROOT = Path(__file__).resolve().parent.parent
PAPER = str(ROOT / "validation" / "cases" / "paper-rigid-body.toml")
HEAVY = str(ROOT / "validation" / "cases" / "heavy-top-uniform.toml")
SMALL = "[solver]\nlmax = 8\n"


def _write(d: Path, text: str, name: str = "case.toml") -> str:
    p = d / name
    p.write_text(text)
    return str(p)


def _solve(case, out, *extra) -> list[str]:
    return ["solve", str(case), "--direct", "--no-plot", "--out", str(out), *extra]


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    return err[0]


def _tree(d: Path) -> dict[str, bytes]:
    """Every file under d with its bytes (to show that nothing changed)."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


@pytest.fixture
def earlier(tmp_path, capsys):
    """An earlier output of the tool (a marked directory) and its contents."""
    case = _write(tmp_path, SMALL)
    out = tmp_path / "run"
    assert main(_solve(case, out)) == 0
    capsys.readouterr()
    return case, out, _tree(out)


# -- --force replaces only what the tool wrote --------------------------------------------
def test_force_with_an_empty_out_never_touches_the_current_directory(tmp_path, monkeypatch, capsys):
    case = _write(tmp_path, SMALL)
    (tmp_path / "mine.txt").write_text("my notes")
    monkeypatch.chdir(tmp_path)
    before = _tree(tmp_path)
    for out in ("", "."):
        assert main(_solve(case, out, "--force")) == EXIT_BAD_INPUT
        assert "--out" in _one_line(capsys)
        assert _tree(tmp_path) == before and sorted(os.listdir(tmp_path)) == ["case.toml", "mine.txt"]


def test_force_never_deletes_a_plain_file(tmp_path, capsys):
    case = _write(tmp_path, SMALL)
    target = tmp_path / "results.dat"
    target.write_text("precious")
    assert main(_solve(case, target, "--force")) == EXIT_BAD_INPUT
    assert "is a file" in _one_line(capsys)
    assert target.read_text() == "precious"


def test_force_never_deletes_a_directory_of_the_user(tmp_path, capsys):
    """The case file inside DIR (or any file of the user's) is kept: DIR has no marker."""
    d = tmp_path / "project"
    d.mkdir()
    case = _write(d, SMALL)
    assert main(_solve(case, d, "--force")) == EXIT_BAD_INPUT
    assert "not written by fokker-planck" in _one_line(capsys)
    assert Path(case).read_text() == SMALL and os.listdir(d) == ["case.toml"]


def test_force_keeps_a_file_the_user_added_to_an_earlier_output(earlier, capsys):
    case, out, _ = earlier
    (out / "notes.txt").write_text("mine")
    assert main(_solve(case, out, "--force")) == EXIT_BAD_INPUT
    assert "notes.txt" in _one_line(capsys)
    assert (out / "notes.txt").read_text() == "mine"
    moved = out / "case.toml"  # the case file itself moved into the earlier output
    (out / "notes.txt").unlink()
    moved.write_text(SMALL)
    assert main(_solve(moved, out, "--force")) == EXIT_BAD_INPUT
    assert "case.toml" in _one_line(capsys)
    assert moved.read_text() == SMALL


def test_force_replaces_an_earlier_output_and_the_marker_says_what_it_holds(earlier, capsys):
    case, out, before = earlier
    marker = json.loads((out / MARKER).read_text())
    assert marker["tool"] == "fokker-planck" and marker["complete"] and "--direct" in marker["command"]
    assert set(marker["files"]) == set(before) - {MARKER}
    assert main(_solve(case, out)) == EXIT_BAD_INPUT  # no --force: kept
    assert "--force" in _one_line(capsys) and _tree(out) == before
    assert main(_solve(case, out, "--force", "--lmax", "10")) == 0
    assert int(np.load(out / "solution.npz")["lmax"]) == 10
    assert sorted(p.name for p in out.parent.iterdir() if p.name.startswith(".")) == []  # no staging or old copy left


def test_a_new_nested_or_empty_output_directory_is_used(tmp_path, capsys):
    case = _write(tmp_path, SMALL)
    (tmp_path / "empty").mkdir()
    for out in (tmp_path / "empty", tmp_path / "x" / "y"):
        assert main(_solve(case, out)) == 0
        assert (out / "solution.npz").exists() and (out / MARKER).exists()
    assert sorted(os.listdir(tmp_path)) == ["case.toml", "empty", "x"]


def test_plot_keeps_the_marker_complete_so_force_still_works(tmp_path, capsys):
    case = _write(tmp_path, SMALL + "[time]\nt_end = 1.0\noutputs = 4\nsnapshots = [0.5]\n")
    out = tmp_path / "run"
    assert main(["solve", case, "--no-plot", "--out", str(out)]) == 0
    assert main(["plot", str(out)]) == 0
    assert (out / "density.png").exists() and (out / "snapshots" / "t=0.5.png").exists()
    assert main(["solve", case, "--no-plot", "--out", str(out), "--force"]) == 0


@pytest.mark.parametrize("argv", [["--theta", "-1"], ["--lmax", "1"], ["--method", "rk45"]])
def test_a_bad_value_keeps_the_earlier_result(earlier, capsys, argv):
    case, out, before = earlier
    assert main(["solve", case, "--no-plot", "--out", str(out), "--force", *argv]) == EXIT_BAD_INPUT
    assert argv[0] in _one_line(capsys)
    assert _tree(out) == before
    bad = _write(out.parent, "[dissipation]\ntheta = -1\n", name="bad.toml")
    assert main(["validate", bad, "--out", str(out), "--force"]) == EXIT_BAD_INPUT
    assert "bad.toml: [dissipation] theta = -1" in _one_line(capsys)
    assert _tree(out) == before


@pytest.mark.parametrize("extra", [["--lmax", "1"], ["--lmax", "99999999999999999999"], ["--theta", "nan"], ["--sigma", "0"]])
def test_a_refused_run_creates_no_directory(tmp_path, capsys, extra):
    case = _write(tmp_path, SMALL)
    out = tmp_path / "a" / "b" / "run"
    assert main(_solve(case, out, *extra)) == EXIT_BAD_INPUT
    assert extra[0] in _one_line(capsys)
    assert sorted(os.listdir(tmp_path)) == ["case.toml"]


def test_a_run_that_fails_midway_leaves_nothing_and_keeps_the_earlier_result(earlier, tmp_path, monkeypatch, capsys):
    case, out, before = earlier

    def fail(self, **kw):
        raise SolverError("singular factorisation (test)")

    monkeypatch.setattr(problem_module.FokkerPlanckProblem, "steady_state", fail)
    assert main(_solve(case, out, "--force")) == EXIT_NOT_TRUSTED
    assert "numerical failure: singular factorisation" in _one_line(capsys)
    assert _tree(out) == before
    assert main(_solve(case, tmp_path / "new" / "run")) == EXIT_NOT_TRUSTED
    capsys.readouterr()
    assert sorted(os.listdir(tmp_path)) == ["case.toml", "run"]


# -- OS errors on output: one line, nothing left behind -------------------------------------
class _FullDisk:
    """open() whose files take a few bytes and then fail with ENOSPC."""

    def __init__(self):
        self.real = open

    def __call__(self, path, mode="r", *a, **k):
        fh = self.real(path, mode, *a, **k)
        if "w" not in mode:
            return fh

        class Full:
            def __enter__(s):
                return s

            def __exit__(s, *exc):
                fh.close()

            def write(s, data):
                fh.write(data[:10])
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

        return Full()


def test_atomic_write_removes_its_temporary_on_a_full_disk(tmp_path, monkeypatch):
    monkeypatch.setattr(files, "open", _FullDisk(), raising=False)
    with pytest.raises(OSError, match="No space left"):
        files.write_json(tmp_path / "summary.json", {"a": 1})
    assert os.listdir(tmp_path) == []


def test_figure_save_removes_its_temporary_on_a_full_disk(tmp_path, monkeypatch):
    import matplotlib.figure

    from fokker_planck.io.plotting import save

    def savefig(self, path, **kw):
        Path(path).write_bytes(b"\x89PNG half")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    import matplotlib.pyplot as plt

    with pytest.raises(OSError, match="No space left"):
        save(plt.figure(), tmp_path / "density.png")
    assert os.listdir(tmp_path) == []


def test_full_disk_during_a_run_is_one_line_and_keeps_the_earlier_result(earlier, tmp_path, monkeypatch, capsys):
    case, out, before = earlier
    monkeypatch.setattr(files, "open", _FullDisk(), raising=False)
    assert main(_solve(case, out, "--force")) == EXIT_BAD_INPUT
    assert "No space left on device" in _one_line(capsys)
    assert _tree(out) == before
    assert sorted(os.listdir(tmp_path)) == ["case.toml", "run"]


def test_output_under_a_file_or_without_permission_is_one_line(tmp_path, monkeypatch, capsys):
    case = _write(tmp_path, SMALL)
    (tmp_path / "plain").write_text("x")
    assert main(_solve(case, tmp_path / "plain" / "run")) == EXIT_BAD_INPUT
    assert "is a file, not a directory" in _one_line(capsys)

    def denied(self, *a, **k):  # a read-only parent (the tests may run as root, who may write anywhere)
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(self))

    monkeypatch.setattr(Path, "mkdir", denied)
    assert main(_solve(case, tmp_path / "ro" / "run")) == EXIT_BAD_INPUT
    assert "Permission denied" in _one_line(capsys)
    assert sorted(os.listdir(tmp_path)) == ["case.toml", "plain"]


def _cli(*argv, **kw):
    return subprocess.run([sys.executable, "-m", "fokker_planck.cli", *argv], cwd=ROOT, capture_output=kw.pop("capture", True), text=True, timeout=120, **kw)


def test_stdout_on_a_full_device_is_one_line():
    with open("/dev/full", "w") as full:
        r = subprocess.run([sys.executable, "-m", "fokker_planck.cli", "spectrum", PAPER, "--lmax", "8", "--k", "2", "--json"], cwd=ROOT,
                           stdout=full, stderr=subprocess.PIPE, text=True, timeout=120)
    assert r.returncode == EXIT_BAD_INPUT
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and "No space left on device" in err[0], r.stderr


@pytest.mark.parametrize("argv", [["spectrum", PAPER, "--lmax", "8", "--k", "2", "--json"], ["solve", "--help"]])
def test_a_closed_pipe_ends_quietly(argv):
    p = subprocess.Popen([sys.executable, "-m", "fokker_planck.cli", *argv], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()  # like `| head -c 0`: the reader is gone before anything is written
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == (141 if argv[0] != "solve" else 0)  # argparse itself ignores a failed write of --help
    assert err == ""


# -- bad input: one line naming where the value came from --------------------------------
def test_a_non_utf8_case_file_is_one_line(tmp_path, capsys):
    case = tmp_path / "latin1.toml"
    case.write_bytes("[system]\n# Moment d'inertie: \xe9\n".encode("latin-1"))
    assert main(_solve(case, tmp_path / "o")) == EXIT_BAD_INPUT
    assert "not UTF-8" in _one_line(capsys)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--theta", "-1"], "--theta -1: expected a number >= 0"),
        (["--sigma", "abc"], "--sigma abc: expected a number"),
        (["--lmax", "1"], "--lmax 1: "),
        (["--lmax", "x"], '--lmax x: expected an integer or "auto"'),
        (["--lmax", "99999999999999999999"], "--lmax 99999999999999999999: expected a positive integer below 2^63"),
        (["--radius", "-2"], "--radius -2: expected a number > 0"),
    ],
)
def test_a_value_given_as_an_option_is_blamed_on_the_option(tmp_path, capsys, argv, message):
    case = _write(tmp_path, SMALL)
    assert main(_solve(case, tmp_path / "o", *argv)) == EXIT_BAD_INPUT
    line = _one_line(capsys)
    assert message in line and "case.toml" not in line, line


def test_a_model_refusal_of_an_option_is_blamed_on_the_option(tmp_path, capsys):
    with pytest.raises(InvalidParameterError, match="radius"):
        fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(0.5), radius=1e-200)
    case = _write(tmp_path, SMALL)
    assert main(_solve(case, tmp_path / "o", "--radius", "1e-200")) == EXIT_BAD_INPUT
    assert _one_line(capsys).startswith("fokker-planck: error: --radius 1e-200: ")
    assert not (tmp_path / "o").exists()


def test_huge_sizes_are_refused_before_any_directory(tmp_path, monkeypatch, capsys):
    """The solver and sampler refuse sizes up front (their messages carry the memory); the
    command line blames the option and has made no directory yet."""
    case = _write(tmp_path, SMALL)

    class TooBig(problem_module.FokkerPlanckProblem):
        def __init__(self, model, *, lmax, **kw):
            raise InvalidParameterError(f"lmax = {lmax} would need 96 GB for the generator")

    monkeypatch.setattr(problem_module, "FokkerPlanckProblem", TooBig)
    assert main(_solve(case, tmp_path / "o", "--lmax", "2000")) == EXIT_BAD_INPUT
    assert _one_line(capsys).startswith("fokker-planck: error: --lmax 2000: lmax = 2000 would need")

    import fokker_planck.sampling.sde as sde

    def refuse(model, *, particles, dt, **kw):
        raise InvalidParameterError(f"particles = {particles} would need 24 TB")

    monkeypatch.setattr(sde, "sample", refuse)
    assert main(["sample", case, "--particles", "1e12", "--out", str(tmp_path / "o")]) == EXIT_BAD_INPUT
    assert _one_line(capsys).startswith("fokker-planck: error: --particles 1e12: particles = 1000000000000 would need")
    assert sorted(os.listdir(tmp_path)) == ["case.toml"]


@pytest.mark.parametrize(
    "text, extra, needle",
    [
        ("[system]\nmatrix = [[1, 0, 0], [0, 2, 0], [0, 0, 3]]\n", [], "[system] matrix: applies only to [system] kind = \"quadratic\""),
        ("[system]\nfield = [0, 0, 1]\n", [], "[system] field: applies only"),
        ("[system]\nkind = \"quadratic\"\nmatrix = [[1, 0, 0], [0, 2, 0], [0, 0, 3]]\ninertia = [1, 2, 3]\n", [], "[system] inertia: applies only"),
        ("[system]\nchi = [0, 0, 1]\n", [], "[system] chi: applies only to [system] kind = \"heavy-top\""),
        ("[system]\nmg = 2.0\n", [], "[system] mg: applies only"),
        ("[system]\ncasimir = \"Pi.Gamma\"\n", [], "[system] casimir: applies only"),
        ("[noise]\neta = [[1, 0, 0]]\n", [], "[noise] eta: applies only"),
        ("[initial]\nkappa = 3.0\n", [], "[initial] kappa: applies only to [initial] kind = \"von-mises-fisher\""),
        ("", ["--t-end", "5"], "--t-end 5: does not apply to --direct"),
        ("", ["--method", "bdf2"], "--method bdf2: does not apply to --direct"),
    ],
)
def test_keys_that_do_not_apply_are_refused(tmp_path, capsys, text, extra, needle):
    case = _write(tmp_path, SMALL + text)
    assert main(_solve(case, tmp_path / "o", *extra)) == EXIT_BAD_INPUT
    assert needle in _one_line(capsys)
    assert not (tmp_path / "o").exists()


def test_heavy_top_refuses_casimir_and_a_von_mises_fisher_start(tmp_path, capsys):
    out = str(tmp_path / "o")
    assert main(["sample", HEAVY, "--radius", "2", "--particles", "10", "--out", out]) == EXIT_BAD_INPUT
    assert "--radius 2: applies only to [system] kind = \"rigid-body\" or \"quadratic\"" in _one_line(capsys)
    text = Path(HEAVY).read_text() + '\n[initial]\nkind = "von-mises-fisher"\nmean = [0, 0, 1]\nkappa = 5.0\n'
    assert main(["sample", _write(tmp_path, text), "--particles", "10", "--out", out]) == EXIT_BAD_INPUT
    assert "does not apply to kind = \"heavy-top\"" in _one_line(capsys)


# -- results that are not trusted: exit 3, as loud in text as in JSON ---------------------------
def _not_converged(monkeypatch, method, message):
    real = getattr(problem_module.FokkerPlanckProblem, method)

    def worse(self, **kw):
        return dataclasses.replace(real(self, **kw), converged=False, message=message)

    monkeypatch.setattr(problem_module.FokkerPlanckProblem, method, worse)


def test_a_result_that_is_not_converged_exits_3_and_says_so(tmp_path, monkeypatch, capsys):
    case = _write(tmp_path, SMALL)
    _not_converged(monkeypatch, "steady_state", "under-resolved: spectral tail 3e-2 above tol 1e-10; raise lmax")
    assert main(_solve(case, tmp_path / "o")) == EXIT_NOT_TRUSTED
    captured = capsys.readouterr()
    assert "NOT CONVERGED (under-resolved" in captured.out
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and "NOT CONVERGED" in err[0] and "raise lmax" in err[0]
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["converged"] is False
    assert main(_solve(case, tmp_path / "o2", "--json")) == EXIT_NOT_TRUSTED
    assert json.loads(capsys.readouterr().out)["converged"] is False


def test_a_spectrum_that_is_not_converged_exits_3(tmp_path, monkeypatch, capsys):
    _not_converged(monkeypatch, "spectrum", "backward errors above 1e-12")
    assert main(["spectrum", PAPER, "--lmax", "8", "--k", "2"]) == EXIT_NOT_TRUSTED
    captured = capsys.readouterr()
    assert "NOT CONVERGED: backward errors" in captured.out and "NOT CONVERGED" in captured.err


def test_steady_evolution_that_hits_the_t_end_cap_exits_3(tmp_path, capsys):
    case = _write(tmp_path, SMALL + "[initial]\nkind = \"von-mises-fisher\"\nkappa = 0.05\n[time]\nt_end = 0.5\noutputs = 2\n")
    assert main(["solve", case, "--steady", "--no-plot", "--out", str(tmp_path / "o")]) == EXIT_NOT_TRUSTED
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "t_end cap" in err[0] and "raise --t-end" in err[0], err


def test_resolution_goes_into_the_summary_when_the_result_has_one(tmp_path, monkeypatch, capsys):
    from fokker_planck.geometry.resolution import check_resolution

    real = problem_module.FokkerPlanckProblem.steady_state

    class WithResolution:
        def __init__(self, r, lmax):
            self.__dict__.update(vars(r))
            self.resolution = check_resolution(r.coefficients, lmax, tol=1e-10)

    monkeypatch.setattr(problem_module.FokkerPlanckProblem, "steady_state", lambda self, **kw: WithResolution(real(self, **kw), self.lmax))
    case = _write(tmp_path, SMALL)
    main(_solve(case, tmp_path / "o"))
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert set(summary["resolution"]) >= {"tail", "resolved"}


def test_help_documents_the_exit_statuses_and_force(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for code in ("0 ", "1 ", "2 ", "3 ", "130", "141"):
        assert f"\n  {code}" in out
    assert MARKER in out and "--force" in out


def test_interrupt_keeps_what_was_finished_and_marks_it_incomplete(tmp_path, monkeypatch, capsys):
    from fokker_planck.cli.shared import _Progress

    def interrupt_late(self, done, total):
        if done >= 1.0:
            raise KeyboardInterrupt

    monkeypatch.setattr(_Progress, "__call__", interrupt_late)
    case = _write(tmp_path, SMALL + "[time]\nt_end = 2.0\nsnapshots = [0.5]\noutputs = 4\n")
    assert main(["solve", case, "--no-plot", "--out", str(tmp_path / "o")]) == EXIT_INTERRUPTED
    marker = json.loads((tmp_path / "o" / MARKER).read_text())
    assert marker["complete"] is False and "snapshots/t=0.5.npz" in marker["files"]


# -- plot on corrupt or partial files ----------------------------------------------------
@pytest.mark.parametrize("damage", ["truncate", "garbage", "missing-key", "wrong-grid", "csv", "snapshot"])
def test_plot_of_corrupt_files_is_one_line(earlier, capsys, damage):
    _, out, _ = earlier
    sol = out / "solution.npz"
    if damage == "truncate":
        sol.write_bytes(sol.read_bytes()[:300])
    elif damage == "garbage":
        sol.write_bytes(os.urandom(2000))
    elif damage == "missing-key":
        z = dict(np.load(sol))
        del z["density"]
        np.savez(sol, **z)
    elif damage == "wrong-grid":
        z = dict(np.load(sol))
        z["nlat"] = np.array(7)
        np.savez(sol, **z)
    elif damage == "csv":
        (out / "observables.csv").write_text("time,mass\n1,2,3\nnot,numbers\n")
    else:
        (out / "snapshots").mkdir()
        (out / "snapshots" / "t=1.npz").write_bytes(b"PK\x03\x04 half a zip")
    assert main(["plot", str(out)]) == EXIT_BAD_INPUT
    assert str(out) in _one_line(capsys)
    assert not (out / "density.png").exists()


# -- stepping methods: output times on the step grid -------------------------------------------
def test_the_record_times_the_cli_picks_are_whole_steps(tmp_path, monkeypatch, capsys):
    seen = {}
    real = problem_module.FokkerPlanckProblem.evolve

    def spy(self, x0, *, t_end, **kw):
        seen.update(kw, t_end=t_end)
        return real(self, x0, t_end=t_end, **kw)

    monkeypatch.setattr(problem_module.FokkerPlanckProblem, "evolve", spy)
    case = _write(tmp_path, "[solver]\nlmax = 8\nmethod = \"bdf2\"\ndt = 0.3\n[time]\nt_end = 3.0\noutputs = 7\nsnapshots = [1.5]\n")
    assert main(["solve", case, "--no-plot", "--out", str(tmp_path / "o")]) == 0
    n = np.asarray(seen["output_times"]) / 0.3
    assert np.all(np.abs(n - np.rint(n)) < 1e-9) and 5 in np.rint(n)
    assert (tmp_path / "o" / "snapshots" / "t=1.5.npz").exists()


@pytest.mark.parametrize("time_table, needle", [("t_end = 3.0\nsnapshots = [0.5]", "snapshot t = 0.5"), ("t_end = 1.0", "[time] t_end = 1.0")])
def test_output_times_off_the_step_grid_are_refused_with_a_step_that_works(tmp_path, capsys, time_table, needle):
    case = _write(tmp_path, f"[solver]\nlmax = 8\nmethod = \"bdf2\"\ndt = 0.3\n[time]\n{time_table}\n")
    assert main(["solve", case, "--no-plot", "--out", str(tmp_path / "o")]) == EXIT_BAD_INPUT
    line = _one_line(capsys)
    assert needle in line and "dt = 0.3" in line and "use dt = 0.25" in line, line
    assert not (tmp_path / "o").exists()


# -- lmax = "auto" and [solver] tol are passed to the problem ---------------------------------
@pytest.mark.parametrize("text, extra", [('[solver]\nlmax = "auto"\ntol = 1e-8\n', []), ("[solver]\nlmax = 8\ntol = 1e-8\n", ["--lmax", "auto"])])
def test_lmax_auto_and_tol_reach_the_problem(tmp_path, monkeypatch, capsys, text, extra):
    seen = {}

    class Spy:
        def __init__(self, model, *, lmax, tol=None):
            seen.update(lmax=lmax, tol=tol)
            raise SolverError("stop here (test)")

    monkeypatch.setattr(problem_module, "FokkerPlanckProblem", Spy)
    case = _write(tmp_path, text)
    assert main(_solve(case, tmp_path / "o", *extra)) == EXIT_NOT_TRUSTED
    capsys.readouterr()
    assert seen == {"lmax": "auto", "tol": 1e-8}


def test_plot_neither_adopts_nor_overwrites_files_it_did_not_write(tmp_path, capsys):
    """A note the user left in an output directory: plot used to list it in the marker, after
    which --force deleted it; and a figure file of the user's was overwritten."""
    case = _write(tmp_path, SMALL)
    out = tmp_path / "res"
    assert main(_solve(case, out)) == 0
    (out / "notes.txt").write_text("mine")
    assert main(["plot", str(out)]) == 0
    assert main(_solve(case, out, "--force")) == EXIT_BAD_INPUT  # the note is foreign: refused
    assert (out / "notes.txt").read_text() == "mine"
    capsys.readouterr()
    (out / "notes.txt").unlink()
    (out / "density.png").unlink()
    (out / "density.png").write_text("my own figure")
    marker = json.loads((out / MARKER).read_text())
    marker["files"].remove("density.png")
    (out / MARKER).write_text(json.dumps(marker))
    assert main(["plot", str(out)]) == EXIT_BAD_INPUT
    assert (out / "density.png").read_text() == "my own figure"


def test_an_existing_staging_name_is_never_discarded(tmp_path, monkeypatch, capsys):
    """The hidden staging directory gets a fresh name: a directory of the same pattern that is
    already there (not this run's) survives a failed run."""
    import os

    case = _write(tmp_path, SMALL)
    precious = tmp_path / f".res.fokker-planck-new-{os.getpid()}"
    precious.mkdir()
    (precious / "keep.txt").write_text("x")
    assert main(_solve(case, tmp_path / "res")) == 0
    assert (precious / "keep.txt").read_text() == "x"
    assert oct((tmp_path / "res").stat().st_mode & 0o777) == oct(0o777 & ~_current_umask())


def _current_umask() -> int:
    import os

    m = os.umask(0)
    os.umask(m)
    return m


def test_snapshots_after_a_steady_stop_are_reported_not_silently_dropped(tmp_path, capsys):
    case = _write(tmp_path, "[solver]\nlmax = 24\n[dissipation]\ntheta = 0.5\n[time]\nsteady = true\nt_end = 300.0\nsnapshots = [1.0, 300.0]\noutputs = 300\n")
    assert main(["solve", case, "--no-plot", "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    assert "t = 300 were not written" in err
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["snapshots_not_written"] == [300.0] and summary["time"] < 300
