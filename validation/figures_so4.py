"""README figures for the SO(4) rigid body on S² × S² (issue 9).

* validation/results/so4-convergence.png: the steady state's relative L² error against the exact
  Gibbs law as a function of the degree L per sphere (from validation/results/bench_so4.json,
  written by validation/bench_so4.py);
* validation/results/so4-gibbs.png: the marginals and the law of n₊·n₋ of the steady state of
  validation/cases/so4-gibbs.toml (the same figure `fokker-planck solve` writes).

Run:  .venv/bin/python validation/figures_so4.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import fokker_planck as fp  # noqa: E402
from fokker_planck.io.cases import load_case  # noqa: E402
from fokker_planck.io.plotting import plot_sphere_pair, save  # noqa: E402

RESULTS = ROOT / "validation" / "results"


def convergence() -> Path:
    r = json.loads((RESULTS / "bench_so4.json").read_text())
    c, m = r["convergence"], r["model"]
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    ax.semilogy(c["lmax"], c["error_vs_gibbs"], "o-")
    ax.axhline(1e-10, ls="--", color="0.5", lw=0.8, label="1e-10")
    ax.set_xlabel("degree L per sphere ((L+1)⁴ unknowns)")
    ax.set_ylabel("‖P_L - P_Gibbs‖ / ‖P_Gibbs‖ (L²)")
    ax.set_title(f"SO(4) body λ = {tuple(m['moments'])}, radii {tuple(m['radii'])}, β = {m['beta']:.3g}", fontsize=9)
    ax.legend()
    return save(fig, RESULTS / "so4-convergence.png")


def steady() -> Path:
    case = load_case(ROOT / "validation" / "cases" / "so4-gibbs.toml")
    p = fp.FokkerPlanckProblem(case.system, lmax=case["solver"]["lmax"])
    x = p.steady_state().coefficients
    u = np.linspace(-1, 1, 201)
    return plot_sphere_pair(p.marginal_grids(x), u, p.correlation_law(x, u), RESULTS / "so4-gibbs.png",
                            title=f"so4-gibbs: steady state at L = {p.lmax} (β = {case.system.gibbs_beta:g})")


if __name__ == "__main__":
    print(convergence())
    print(steady())
