"""``fokker-planck compare SOLVE_DIR SAMPLE_DIR``: a solve and a sample of the same case side by side.

The two directories must hold the same case: the physical sections ([system], [noise],
[dissipation]) of the ``parameters`` of their summary.json are equal (the initial law, the
solver and the Monte Carlo settings may differ).  The solve must be a steady state (direct,
or an evolution that reached it): the sample's time averages over [burn-in, t_end] estimate
expectations under the invariant law.

For each standard observable f of the sample's ``time_averages`` that the solver's density
gives (the so(3) mean Π₁, Π₂, Π₃, and the energy h for a quadratic Hamiltonian
h = ½ Π·AΠ + b·Π), with E_solver[f] = Σ_nodes w P f / Σ_nodes w P on the solution's
Gauss grid (exact for polynomials of degree ≤ 2 at the solver's lmax, to round-off):

    z_f = (mean_MC[f] - E_solver[f]) / s.e._MC[f],    p_f = 2 (1 - Φ(|z_f|)),

with the standard errors the sample wrote (across particles of their time averages).  The
z's are one Holm family at :data:`~fokker_planck.validation.checks.FAMILY_ALPHA`: the exit
status is 1 when Holm rejects any (a |z| beyond its Holm bound Φ⁻¹(1 - α/(2(m - k)))), else 0.
The solver's own error (≤ its tolerance, 1e-10) is negligible against the standard errors.
"""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path

import numpy as np

from fokker_planck.errors import InvalidParameterError

__all__ = ["compare_runs", "compare_figure", "compare_text", "PHYSICAL_SECTIONS"]

#: the sections of summary.json ``parameters`` that make two runs the same case
PHYSICAL_SECTIONS = ("system", "noise", "dissipation")


def _summary(d: Path, what: str) -> dict:
    p = Path(d) / "summary.json"
    try:
        return json.loads(p.read_text())
    except FileNotFoundError:
        raise InvalidParameterError(f"{str(d)!r} has no summary.json; expected the output directory of 'fokker-planck {what}'") from None
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise InvalidParameterError(f"{p}: not a summary written by 'fokker-planck {what}' ({exc})") from None


def _solver_expectations(solve_dir: Path, summary: dict) -> dict[str, float]:
    """E[f] under the solver's density for the observables it gives (module docstring)."""
    p = Path(solve_dir) / "solution.npz"
    try:
        with np.load(p, allow_pickle=False) as z:
            if "orbit" in z.files and str(z["orbit"]) != "sphere":
                raise InvalidParameterError(f"{p}: compare works on so(3) solves (orbit 'sphere'), got orbit {str(z['orbit'])!r}")
            points, weights, density = z["points"], z["weights"], z["density"]
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        if isinstance(exc, InvalidParameterError):
            raise
        raise InvalidParameterError(f"{p}: cannot read it as a solution file ({type(exc).__name__}: {exc}); expected a file written by 'fokker-planck solve'") from None
    wP = weights * density
    mass = float(wP.sum())
    out = {f"Pi_{i + 1}": float(wP @ points[:, i]) / mass for i in range(3)}
    h = (summary.get("system") or {}).get("hamiltonian") or {}
    if h.get("kind") == "quadratic":
        A, b = np.asarray(h["matrix"], dtype=float), np.asarray(h["field"], dtype=float)
        energy = 0.5 * np.einsum("ni,ij,nj->n", points, A, points) + points @ b
        out["energy"] = float(wP @ energy) / mass
    return out


def compare_runs(solve_dir: Path, sample_dir: Path, *, alpha: float | None = None) -> dict:
    """Compare a steady-state solve with a sample of the same case (module docstring).

    Returns a JSON-ready dict: ``same_case`` (True, or an InvalidParameterError names the
    first section that differs), ``rows`` [{observable, solver, sampler, standard_error,
    effective_sample_size, z, p_value, holm_bound, passed}], ``passed``, ``alpha`` and
    ``time_averages`` (the sample's averaging window)."""
    from scipy import stats

    from fokker_planck.validation.statistics import Check, holm
    from fokker_planck.validation.checks import FAMILY_ALPHA

    alpha = FAMILY_ALPHA if alpha is None else float(alpha)
    s_solve, s_sample = _summary(solve_dir, "solve"), _summary(sample_dir, "sample")
    p1, p2 = s_solve.get("parameters") or {}, s_sample.get("parameters") or {}
    for sec in PHYSICAL_SECTIONS:
        if p1.get(sec) != p2.get(sec):
            raise InvalidParameterError(f"{solve_dir} and {sample_dir} are not the same case: their [{sec}] differ "
                                        f"({json.dumps(p1.get(sec))} vs {json.dumps(p2.get(sec))}); expected a solve and a sample of one case file")
    if not (s_solve.get("mode") == "direct steady state" or s_solve.get("reached_steady_state")):
        raise InvalidParameterError(f"{solve_dir}: mode {s_solve.get('mode')!r} did not reach the steady state; "
                                    "expected 'fokker-planck solve --direct' or '--steady' (the sample's time averages estimate the invariant law)")
    ta = s_sample.get("time_averages") or {}
    averages = ta.get("observables") or {}
    if not averages:
        raise InvalidParameterError(f"{sample_dir}: the sample wrote no time averages ({ta.get('note') or 'none'}); expected a run longer than its burn-in")
    expected = _solver_expectations(solve_dir, s_solve)
    names = [k for k in expected if k in averages]
    if not names:
        raise InvalidParameterError(f"{sample_dir}: none of the observables {', '.join(expected)} in its time averages")
    checks, rows = [], []
    for k in names:
        a = averages[k]
        se = float(a["standard_error"])
        z = (float(a["mean"]) - expected[k]) / se if se > 0 else (0.0 if float(a["mean"]) == expected[k] else math.inf)
        c = Check(name=k, kind="statistical", statistic=z, dof=None, p_value=float(2 * stats.norm.sf(abs(z))))
        checks.append(c)
        rows.append({"observable": k, "solver": expected[k], "sampler": float(a["mean"]), "standard_error": se,
                     "effective_sample_size": a.get("effective_sample_size"), "z": z})
    holm(checks, alpha=alpha)
    for r, c in zip(rows, checks):
        thr = c.extra["holm_threshold"]
        r.update(p_value=c.p_value, holm_threshold=thr, holm_bound=float(stats.norm.isf(thr / 2)), passed=bool(c.passed))
    return {"solve": str(solve_dir), "sample": str(sample_dir), "case": s_solve.get("case"), "same_case": True,
            "time_averages": {"from_time": ta.get("from_time"), "to_time": ta.get("to_time"), "particles": ta.get("particles")},
            "alpha": alpha, "multiple_testing": f"Holm over the {len(rows)} observables at family-wise α = {alpha:g}",
            "rows": rows, "passed": all(r["passed"] for r in rows), "system": s_solve.get("system")}


def compare_figure(result: dict):
    """The z-scores of :func:`compare_runs` with their Holm bounds ±b (the Figure)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fokker_planck.io.plotting import parameter_line

    rows = result["rows"]
    fig, ax = plt.subplots(figsize=(max(5.0, 1.1 * len(rows) + 2), 3.8))
    k = np.arange(len(rows))
    z = np.array([r["z"] for r in rows])
    bound = np.array([r["holm_bound"] for r in rows])
    ax.bar(k, z, color=["C0" if r["passed"] else "C3" for r in rows])
    ax.plot(np.repeat(k, 2).reshape(-1, 2).T + np.array([[-0.4], [0.4]]), np.vstack([bound, bound]), "k--", lw=0.9)
    ax.plot(np.repeat(k, 2).reshape(-1, 2).T + np.array([[-0.4], [0.4]]), -np.vstack([bound, bound]), "k--", lw=0.9)
    ax.plot([], [], "k--", lw=0.9, label=f"Holm bound (α = {result['alpha']:g})")
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xticks(k, [r["observable"] for r in rows])
    ax.set_xlabel("observable (time average after the burn-in)")
    ax.set_ylabel("z = (sampler - solver) / s.e.")
    ax.set_title(f"{result.get('case')}: sample vs solve\n{parameter_line(result.get('system') or {})}", fontsize=9)
    top = 1.35 * max(float(np.max(bound)), float(np.max(np.abs(z))))
    ax.set_ylim(-top, top)
    ax.legend(fontsize=8, loc="upper right", ncol=1)
    fig.tight_layout()
    return fig


def compare_text(result: dict) -> str:
    """The one-screen table of :func:`compare_runs` for the terminal."""
    ta = result["time_averages"]
    lines = [f"{result.get('case')}: sample {result['sample']} vs solve {result['solve']} (same case); time averages over t in "
             f"[{ta['from_time']:g}, {ta['to_time']:g}], {ta['particles']} particles",
             f"  {'observable':<10} {'solver':>13} {'sampler':>13} {'s.e.':>9} {'z':>7} {'bound':>6}  verdict"]
    for r in result["rows"]:
        lines.append(f"  {r['observable']:<10} {r['solver']:>+13.6f} {r['sampler']:>+13.6f} {r['standard_error']:>9.2g} {r['z']:>+7.2f} "
                     f"{r['holm_bound']:>6.2f}  {'pass' if r['passed'] else 'FAIL'}")
    lines.append(f"{'PASS' if result['passed'] else 'FAIL'}: {result['multiple_testing']}")
    return "\n".join(lines)
