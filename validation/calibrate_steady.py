"""Calibration of the steady state's error estimates against the truth (docs/calibration-steady.md).

For each model of the test set (rigid bodies, magnets, SO(4) Gibbs cases) and each tolerance 1e-4 … 1e-12, the
direct steady state is solved on a ladder of degrees, and its reported error estimate (truncation + precision,
``counters["error_estimate"]``; on S² × S² ``truncation_error``) is compared with its true error: the relative L²
(coefficient) distance to the exact Gibbs law where the model has one (its coefficients by quadrature at a much
higher degree), else to a much finer solve (32 degrees more, refined to 1e-13).  A point is calibrated when

    true ≤ estimate ≤ 10 · true   (true ≤ FLOOR: estimate ≤ 10 · FLOOR),

FLOOR = 1e-13 being the level below which the reference itself cannot resolve an error (the Gibbs law
exp(-E/kT) with E/kT up to 30 is evaluated to ~30 ε = 7e-15 per point, its quadrature and the solve add as
much).  Points whose true error exceeds UNDER_RESOLVED = 1e-3 are listed apart: there the estimate (a
linearisation) only says "far from converged"; no tolerance of 1e-4 or below is then met.  ``converged`` at tol
must mean true ≤ tol.  Writes validation/results/calibration-steady.json and
prints a table.  Run from the repository root (about 5 minutes, one core):

    .venv/bin/python validation/calibrate_steady.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import fokker_planck as fp  # noqa: E402
from fokker_planck.geometry.harmonics import SpectralLayout, SphereBasis  # noqa: E402
from fokker_planck.io.cases import load_case  # noqa: E402
from fokker_planck.magnets import CubicAnisotropy, Magnet, UniaxialAnisotropy  # noqa: E402
from fokker_planck.spectral.sphere.problem import FokkerPlanckProblem  # noqa: E402
from fokker_planck.spectral.sphere.steady import steady_state  # noqa: E402

OUT = ROOT / "validation" / "results" / "calibration-steady.json"
TOLERANCES = (1e-4, 1e-6, 1e-8, 1e-10, 1e-12)
FLOOR = 1e-13
FACTOR = 10.0
UNDER_RESOLVED = 1e-3
LADDER = (8, 12, 16, 20, 24, 32, 40, 48, 64, 80, 96, 128)
SO4_LADDER = (6, 8, 10, 12)
KT = 1.380649e-23 * 300.0


def magnet(barrier: float, *, field=(0.005, 0.0, 0.008660254037844387), damping: float = 0.1, cubic: bool = False,
           volume: float = 1.2e-24) -> fp.Model:
    """A magnetite-like particle at 300 K with K V/kT = ``barrier`` (uniaxial, easy axis e₃; or cubic, K₁ > 0)."""
    k = barrier * KT / volume
    an = CubicAnisotropy(k1=k) if cubic else UniaxialAnisotropy(k1=k, axis=(0.0, 0.0, 1.0))
    return Magnet(anisotropy=an, volume=volume, saturation_magnetisation=4.8e5, temperature=300.0, damping=damping,
                  field=field).model().model


def rigid(inertia, *, sigma=None, vectors=None, theta=0.5, form="casimir", radius=1.0, field=None) -> fp.Model:
    h = fp.rigid_body(inertia) if field is None else fp.QuadraticHamiltonian(matrix=np.diag(1.0 / np.asarray(inertia)), field=field)
    noise = fp.Noise.isotropic(sigma) if vectors is None else fp.Noise(vectors=vectors)
    return fp.Model(hamiltonian=h, noise=noise, dissipation=fp.Dissipation(theta, form=form), radius=radius)


ANISO = [[0.5, 0.1, 0.0], [0.0, 0.4, 0.15], [0.1, 0.0, 0.6]]


def sphere_models() -> dict:
    return {
        "paper rigid body (case file)": load_case(ROOT / "validation/cases/paper-rigid-body.toml").system,
        "rigid body, beta 4": rigid([1, 2, 3], sigma=0.5, theta=0.5),
        "rigid body, beta 10, radius 2": rigid([1, 2, 3], sigma=0.3, theta=0.45, radius=2.0),
        "rigid body, beta 30 (large)": rigid([1, 2, 3], sigma=0.2, theta=0.6),
        "rigid body, noise-matched anisotropic": rigid([1, 1.5, 4], vectors=ANISO, theta=0.4, form="noise-matched"),
        "rigid body, anisotropic noise (no Gibbs law)": rigid([1, 2, 3], vectors=ANISO, theta=0.3),
        "rigid body, rank-1 noise, field (no Gibbs law)": rigid([1, 2, 3], vectors=[[0.3, 0.4, 0.5]], theta=0.3, field=[0.2, 0.1, 0.3]),
        "uniaxial magnet 5 kT, oblique field": magnet(5.0),
        "uniaxial magnet 10 kT, oblique field": magnet(10.0),
        "uniaxial magnet 20 kT, oblique field": magnet(20.0),
        "uniaxial magnet 27 kT, oblique field": magnet(27.0),
        "uniaxial magnet 30 kT, oblique field": magnet(30.0),
        "uniaxial magnet 20 kT, alpha 0.01 (precessing)": magnet(20.0, damping=0.01),
        "uniaxial magnet 20 kT, field on the axis": magnet(20.0, field=(0.0, 0.0, 0.01)),
        "cubic magnet 10 kT (K1 > 0), alpha 0.1": magnet(40.0, cubic=True, field=(0.0, 0.0, 0.0), volume=4.18879e-24),
        "cubic magnet 10 kT (K1 > 0), alpha 1": magnet(40.0, cubic=True, field=(0.0, 0.0, 0.0), volume=4.18879e-24, damping=1.0),
        "cubic magnet 5 kT, oblique field": magnet(20.0, cubic=True),
    }


def so4_models() -> dict:
    from fokker_planck.systems.model import Dissipation
    from fokker_planck.systems.so4 import SO4Model, SO4Noise, so4_rigid_body

    return {
        "SO(4) Gibbs (case file)": load_case(ROOT / "validation/cases/so4-gibbs.toml").system,
        "SO(4) Casimir, sigma 0.7": SO4Model(hamiltonian=so4_rigid_body([0.5, 1.0, 2.0, 4.0]), noise=SO4Noise.isotropic(0.7),
                                             dissipation=Dissipation(theta=0.5), radii=(1.5, 1.0)),
    }


def padded(x: np.ndarray, L: int, Lref: int) -> np.ndarray:
    out = np.zeros((Lref + 1) ** 2)
    out[SpectralLayout(Lref).restriction(L)] = x
    return out


def reference(model: fp.Model, Lref: int) -> tuple[np.ndarray, str]:
    """The truth at degree Lref: the Gibbs law's coefficients (quadrature) or a refined fine solve."""
    exact = FokkerPlanckProblem(model, lmax=8).exact
    if exact is not None:
        b = SphereBasis(lmax=Lref, radius=model.radius, extra_degree=Lref)
        return b.analysis(exact(b.points)), "Gibbs law"
    r = steady_state(fp.FokkerPlanckOperator(model, lmax=Lref), rtol=1e-13)
    return np.asarray(r.coefficients), f"solve at lmax {Lref}"


def point(est: float, true: float) -> bool:
    """Calibrated: true ≤ est ≤ 10 true; below the floor, est ≤ 10 FLOOR (neither is resolved there)."""
    return est <= FACTOR * FLOOR if true <= FLOOR else true <= est <= FACTOR * true


def sphere_rows(name: str, model: fp.Model, ladder) -> list[dict]:
    rows, runs = [], []
    for L in ladder:
        op = fp.FokkerPlanckOperator(model, lmax=L)
        per_tol = {tol: steady_state(op, rtol=tol) for tol in TOLERANCES}
        runs.append((L, per_tol))
        if min(r.counters["error_estimate"] for r in per_tol.values()) <= 1e-13 and L >= 16:
            break
    Lref = runs[-1][0] + 32
    xref, how = reference(model, Lref)
    nref = float(np.linalg.norm(xref))
    for L, per_tol in runs:
        for tol, r in per_tol.items():
            true = float(np.linalg.norm(padded(r.coefficients, L, Lref) - xref)) / nref
            rows.append(dict(model=name, lmax=L, tol=tol, estimate=r.counters["error_estimate"],
                             truncation=r.counters["truncation_error"], precision=r.counters["precision_error"],
                             true=true, converged=r.converged, reference=how))
    return rows


def so4_rows(name: str, model, ladder) -> list[dict]:
    from fokker_planck.spectral.sphere_pair.operator import SO4Operator
    from fokker_planck.spectral.sphere_pair.solver import so4_steady_state

    rows = []
    for L in ladder:
        op = SO4Operator(model, lmax=L)
        for tol in TOLERANCES:
            r = so4_steady_state(op, tol=tol)
            rows.append(dict(model=name, lmax=L, tol=tol, estimate=r.truncation_error, truncation=r.truncation_error,
                             precision=None, true=r.error_vs_exact, converged=r.converged, reference=f"Gibbs law at lmax {L + 4}"))
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="degrees up to 64 and no SO(4) (about 30 s)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    rows: list[dict] = []
    ladder = tuple(L for L in LADDER if L <= 64) if args.quick else LADDER
    for name, model in sphere_models().items():
        rows += sphere_rows(name, model, ladder)
        print(f"  {name}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    if not args.quick:
        for name, model in so4_models().items():
            rows += so4_rows(name, model, SO4_LADDER)
            print(f"  {name}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    for r in rows:
        r["calibrated"] = point(r["estimate"], r["true"])
        r["right_if_converged"] = (not r["converged"]) or r["true"] <= r["tol"]
    resolved = [r for r in rows if r["true"] <= UNDER_RESOLVED]
    wrong = [r for r in rows if not r["right_if_converged"]]
    summary = dict(mode="quick" if args.quick else "full", points=len(rows), models=len({r["model"] for r in rows}),
                   resolved_points=len(resolved), resolved_calibrated=sum(r["calibrated"] for r in resolved),
                   resolved_below_truth=sum(r["estimate"] < r["true"] for r in resolved),
                   resolved_over_10x=sum(r["estimate"] > FACTOR * max(r["true"], FLOOR) for r in resolved),
                   under_resolved_points=len(rows) - len(resolved),
                   under_resolved_below_truth=sum(r["estimate"] < r["true"] for r in rows if r["true"] > UNDER_RESOLVED),
                   converged_but_wrong=len(wrong), floor=FLOOR, factor=FACTOR, wall_s=time.perf_counter() - t0)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(dict(summary=summary, rows=rows), indent=1))
    print(table(rows))
    print(json.dumps(summary))
    return 0 if not wrong else 1


def table(rows: list[dict]) -> str:
    """One line per (model, lmax) at the default tolerance 1e-10 (the estimate does not depend on tol but for
    refinement, below), then the verdicts: per model and tol, the first lmax called converged and its true error."""
    out = ["| model | lmax | estimate | true | est/true | calibrated |", "|---|---:|---:|---:|---:|:---:|"]
    for r in rows:
        if r["tol"] != 1e-10:
            continue
        ratio = r["estimate"] / r["true"] if r["true"] > 0 else math.inf
        verdict = "yes" if r["calibrated"] else ("under-resolved" if r["true"] > UNDER_RESOLVED else "NO")
        out.append(f"| {r['model']} | {r['lmax']} | {r['estimate']:.1e} | {r['true']:.1e} | {ratio:.3g} | {verdict} |")
    out += ["", "| model | " + " | ".join(f"tol {t:g}" for t in TOLERANCES) + " |", "|---|" + "---|" * len(TOLERANCES)]
    for name in dict.fromkeys(r["model"] for r in rows):
        cells = []
        for tol in TOLERANCES:
            first = next((r for r in rows if r["model"] == name and r["tol"] == tol and r["converged"]), None)
            cells.append("not reached" if first is None else
                         f"lmax {first['lmax']}: {first['true']:.1e}{'' if first['true'] <= tol else ' WRONG'}")
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(out)


if __name__ == "__main__":
    raise SystemExit(main())
