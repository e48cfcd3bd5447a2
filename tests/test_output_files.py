"""The files `solve` and `sample` write describe themselves (issue 12).

solution.npz and the snapshots carry the (l, m, part) index of every coefficient, the
normalisation, the radius, the model and a format version: a reader with no access to this
package rebuilds the density from them (scipy's harmonics, independent of SHTns and of
fokker_planck.geometry.harmonics). summary.json lists only the parameters the run used.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.special import sph_harm_y

from fokker_planck.geometry.harmonics import SpectralLayout
from fokker_planck.io.cases import load_case, parse_case
from fokker_planck.cli.main import main
from fokker_planck.cli import commands

CASES = Path(__file__).resolve().parent.parent / "validation" / "cases"
PAPER = str(CASES / "paper-rigid-body.toml")


def _write(tmp_path, text, name="case.toml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def _density_from_file(z) -> np.ndarray:
    """P(Π) = Σ_k x_k B_k(Π/c) from the file's own index arrays and scipy's complex Y_lm
    (orthonormal, Condon–Shortley phase): B_l0 = Y_l0, C_lm = √2 Re Y_lm, S_lm = √2 Im Y_lm."""
    n = z["points"] / float(z["radius"])
    polar, azimuth = np.arccos(np.clip(n[:, 2], -1, 1)), np.arctan2(n[:, 1], n[:, 0])
    out = np.zeros(len(n))
    for x, l, m, part in zip(z["coefficients"], z["l"], z["m"], z["part"]):
        y = sph_harm_y(int(l), int(m), polar, azimuth)
        b = y.real if m == 0 else math.sqrt(2) * (y.imag if part else y.real)
        out += x * b
    return out


def _check_self_describing(z, case) -> None:
    lmax = int(z["lmax"])
    for name, arr in zip(("l", "m", "part"), SpectralLayout(lmax).arrays):
        assert np.array_equal(z[name], arr), name
    assert z["l"].shape == z["coefficients"].shape == ((lmax + 1) ** 2,)
    assert int(z["format_version"]) == 1
    assert float(z["radius"]) == case.system.radius
    assert json.loads(str(z["parameters"])) == json.loads(json.dumps(case.system.describe()))
    norm = str(z["normalisation"])
    for needle in ("orthonormal", "Condon", "dA = 1"):
        assert needle in norm, needle
    # the conventions are the ones the density was computed with (round-off of a degree-lmax sum)
    rebuilt = _density_from_file(z)
    assert np.max(np.abs(rebuilt - z["density"])) <= 1e-12 * np.max(np.abs(z["density"]))
    assert np.sum(z["weights"] * rebuilt) == pytest.approx(1.0, rel=1e-12)


def test_solution_file_carries_its_conventions(tmp_path, capsys):
    case = _write(tmp_path, "[system]\ninertia = [1, 2, 3]\nradius = 2.0\n[dissipation]\ntheta = 0.5\n[solver]\nlmax = 10\ntol = 0.1\n")
    out = tmp_path / "run"
    assert main(["solve", case, "--direct", "--out", str(out), "--no-plot"]) == 0
    with np.load(out / "solution.npz", allow_pickle=False) as z:
        _check_self_describing(z, load_case(case))


def test_snapshot_files_carry_their_conventions(tmp_path, capsys):
    case = _write(tmp_path, '[initial]\nkind = "von-mises-fisher"\nkappa = 1.0\n[time]\nt_end = 0.5\nsnapshots = [0.25]\noutputs = 2\n[solver]\nlmax = 10\ntol = 0.1\n')
    out = tmp_path / "run"
    assert main(["solve", case, "--out", str(out), "--no-plot"]) == 0
    for f in (out / "snapshots" / "t=0.25.npz", out / "solution.npz"):
        with np.load(f, allow_pickle=False) as z:
            _check_self_describing(z, load_case(case))
    assert main(["plot", str(out)]) == 0


def _case(text: str):
    import tomllib

    return parse_case(tomllib.loads(text), source="case.toml")


@pytest.mark.parametrize(
    "text, system_keys",
    [
        ("", {"kind", "inertia", "radius"}),
        ('[system]\nkind = "quadratic"\nmatrix = [[1, 0, 0], [0, 2, 0], [0, 0, 3]]\n', {"kind", "matrix", "field", "radius"}),
        ('[system]\nkind = "heavy-top"\n', {"kind", "inertia", "chi", "mg", "casimir"}),
    ],
)
def test_parameters_are_the_ones_the_system_uses(text, system_keys):
    case = _case(text)
    for command in ("solve", "sample"):
        p = commands.run_parameters(case, command=command)
        assert set(p["system"]) == system_keys
        assert set(p["noise"]) <= {"sigma", "vectors", "eta"} and ("eta" in p["noise"]) == case.is_heavy_top
        assert ("form" in p["dissipation"]) != case.is_heavy_top and "theta" in p["dissipation"]
        assert "validation" not in p
    assert "monte-carlo" not in commands.run_parameters(case, command="solve")
    assert not {"solver", "time"} & set(commands.run_parameters(case, command="sample"))


def test_parameters_resolve_defaults_and_keep_only_used_sections():
    case = _case('[solver]\nlmax = 12\n')
    p = commands.run_parameters(case, command="solve")
    assert p["noise"] == {"sigma": 0.5} and p["initial"] == {"kind": "uniform"}
    assert "dt" not in p["solver"] and p["time"]["t_end"] == 20.0 and "steady_tol" not in p["time"]
    assert commands.run_parameters(case, command="solve", steady=True)["time"]["steady_tol"] == 1e-10  # the --steady flag
    direct = commands.run_parameters(case, command="solve", direct=True)
    assert "initial" not in direct and "time" not in direct and set(direct["solver"]) == {"lmax", "tol"}
    vmf = commands.run_parameters(_case('[initial]\nkind = "von-mises-fisher"\nkappa = 3.0\n[noise]\nvectors = [[1, 0, 0], [0, 1, 0]]\n'), command="sample")
    assert vmf["initial"] == {"kind": "von-mises-fisher", "mean": [0.0, 0.0, 1.0], "kappa": 3.0}
    assert vmf["noise"] == {"vectors": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]}
    assert vmf["monte-carlo"]["t_end"] == 20.0 and "burn_in" not in vmf["monte-carlo"]
    stepped = commands.run_parameters(_case('[solver]\nmethod = "bdf2"\ndt = 0.1\n[time]\nsteady = true\n'), command="solve")
    assert stepped["solver"]["dt"] == 0.1 and stepped["time"]["steady_tol"] == 1e-10


def test_solve_summary_lists_the_used_parameters_and_the_system(tmp_path, capsys):
    case = _write(tmp_path, '[system]\nkind = "quadratic"\nmatrix = [[1, 0, 0], [0, 2, 0], [0, 0, 3]]\nfield = [0, 0, 0.5]\n[dissipation]\ntheta = 0.25\n[solver]\nlmax = 10\ntol = 0.1\n')
    out = tmp_path / "run"
    assert main(["solve", case, "--direct", "--out", str(out), "--no-plot"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert set(s["parameters"]) == {"system", "noise", "dissipation", "solver"}
    assert set(s["parameters"]["system"]) == {"kind", "matrix", "field", "radius"}
    assert s["system"] == json.loads(json.dumps(load_case(case).system.describe()))


def test_sample_writes_time_averages_with_errors_snapshots_and_final_states(tmp_path):
    """`sample` reports the time averages of the orbit's coordinates and of h after the burn-in,
    with standard errors and effective sample sizes; the snapshots the case asks for are in
    samples.npz.  Hypothesis test: under the exact Gibbs law (β = 2θ/σ² = 4) the sampled ⟨h⟩
    lies within 4 standard errors plus twice Strang's bias at this step (< 0.1 %, the table of
    sde.SDEScheme) of the exact value."""
    from tests.conftest import mc_seed

    seed = mc_seed(4)
    case = _write(tmp_path, "[system]\ninertia = [1, 2, 3]\n[noise]\nsigma = 0.5\n[dissipation]\ntheta = 0.5\n"
                  f"[time]\nsnapshots = [0.5, 1.0]\n[monte-carlo]\nparticles = 8192\ndt = 0.05\nt_end = 12.0\nburn_in = 6.0\nseed = {seed}\n")
    out = tmp_path / "s"
    assert main(["sample", case, "--out", str(out), "--json"]) == 0
    s = json.loads((out / "summary.json").read_text())
    ta = s["time_averages"]
    assert ta["from_time"] == 6.0 and ta["to_time"] == 12.0 and ta["particles"] == 8192
    names = list(ta["observables"])
    assert names == ["Pi_1", "Pi_2", "Pi_3", "energy"]
    import fokker_planck as fp

    model = load_case(case).system
    law = fp.exact_invariant_density(model)
    exact_h = float(law.expectation(model.energy))
    h = ta["observables"]["energy"]
    assert h["effective_sample_size"] > 8192  # each path contributes more than one draw
    assert abs(h["mean"] - exact_h) <= 4 * h["standard_error"] + 2e-3 * exact_h, (h, exact_h)
    for k in ("Pi_1", "Pi_2", "Pi_3"):  # the law is symmetric under Π -> -Π
        v = ta["observables"][k]
        assert abs(v["mean"]) <= 4 * v["standard_error"]
    with np.load(out / "samples.npz") as z:
        assert list(z["snapshot_times"]) == [0.5, 1.0] and z["snapshots"].shape == (2, 8192, 3)
        assert z["points"].shape == (8192, 3) and list(z["coordinates"]) == ["Pi_1", "Pi_2", "Pi_3"]
        assert np.allclose(np.linalg.norm(z["snapshots"], axis=2), 1.0, rtol=1e-12)
