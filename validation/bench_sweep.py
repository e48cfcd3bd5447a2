"""Benchmark of sweeps: the top Lyapunov exponent of the stochastic damped rigid body over (θ, σ).

The issue's target (paper §5.4): I = (1, 2, 3), c = 1, Casimir dissipation, isotropic noise, the
16 × 16 grid θ = 0:1.5:16, σ = 0.05:1.5:16 (steps ≈ 0.1, as the paper samples), 2,000 particles per
point to t = 100 with dt = 0.01 (Strang; burn-in 20, exponents averaged over [20, 100]), in
≤ 6 min on this 2-core machine, and the same numbers on a two-worker Dask LocalCluster.

1. The whole grid at 1/40 and 1/20 of the steps (t = 2.5 and 5) on 2 local workers: the wall
   time T = a + b·W fitted to the work W (particle-steps; a is the start-up: processes, numba's
   cache, the first tasks) and extrapolated to the full map; and the 1/20 map on a Dask
   LocalCluster of 2 workers and in serial, compared bit for bit.
2. The full map on 2 local workers when the extrapolation says ≤ 6 min (or with --full); else
   the same grid and times with 500 particles per point, for the claims.
3. The paper's qualitative claims checked on the map: a large region of positive λ₁, a negative
   region that varies rapidly with (θ, σ), λ₁ at θ = 0 first rising then falling with σ, and the
   slope dσ/dθ ≈ 0.4 of the line λ₁ = -1.

Writes validation/results/benchmarks-sweep.json and benchmarks-sweep.png (the heat map with the
zero contour and the standard-error map).  Run: python validation/bench_sweep.py [--full] [--no-dask]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

import numpy as np  # noqa: E402

from fokker_planck.cases import parse_case  # noqa: E402
from fokker_planck.files import write_json  # noqa: E402
from fokker_planck.provenance import provenance  # noqa: E402
from fokker_planck.sweep import plan_sweep, read_table, run_sweep  # noqa: E402

#: the paper's rigid body (validation/cases/paper-rigid-body.toml without its von Mises-Fisher start: uniform, as the paper's runs)
BASE = {"system": {"kind": "rigid-body", "inertia": [1.0, 2.0, 3.0], "radius": 1.0}, "noise": {"sigma": 0.5},
        "dissipation": {"theta": 0.5, "form": "casimir"}, "monte-carlo": {"seed": 1}}
GRID = ["dissipation.theta=0:1.5:16", "noise.sigma=0.05:1.5:16"]
FULL = {("monte-carlo", "particles"): 2000, ("monte-carlo", "dt"): 0.01, ("monte-carlo", "t_end"): 100.0, ("monte-carlo", "burn_in"): 20.0,
        ("monte-carlo", "scheme"): "strang"}
REDUCED = dict(FULL) | {("monte-carlo", "t_end"): 5.0, ("monte-carlo", "burn_in"): 1.0}
HALF = dict(FULL) | {("monte-carlo", "t_end"): 2.5, ("monte-carlo", "burn_in"): 0.5}
#: when the full map would take too long: the same grid and time, fewer particles (the claims need t = 100 more than N)
FEWER = dict(FULL) | {("monte-carlo", "particles"): 500}
#: beyond the issue's grid, where λ₁ reaches -1 (its deterministic limit is about -5θ/12: θ ≈ 2.4)
EXTENSION = ["dissipation.theta=1.5:4.5:7", "noise.sigma=0.05:1.5:16"]
TARGET_S = 360.0
WORKERS = 2


def _case(over):
    raw = json.loads(json.dumps(BASE))
    for (sec, key), v in over.items():
        raw.setdefault(sec, {})[key] = v
    return parse_case(raw, source="bench_sweep", name="rigid-body-I123")


def _steps(over) -> int:
    return int(round(over[("monte-carlo", "t_end")] / over[("monte-carlo", "dt")]))


def _run(plan, out: Path, **kw):
    if out.exists():
        shutil.rmtree(out)
    t = time.perf_counter()
    r = run_sweep(plan, out, progress=sys.stderr.isatty(), **kw)
    return r, time.perf_counter() - t


def _numbers(rows, cols):
    return [[r[c] for c in cols] for r in rows]


def _maps(plan, rows):
    th = np.array(plan.keys[0].values)
    sg = np.array(plan.keys[1].values)
    L = np.full((len(sg), len(th)), np.nan)
    E = np.full_like(L, np.nan)
    for r in rows:
        i = int(r["point"])
        a, b = plan.points[i]
        L[list(sg).index(b), list(th).index(a)] = float(r["lambda_1"]) if r["lambda_1"] else np.nan
        E[list(sg).index(b), list(th).index(a)] = float(r["lambda_1_se"]) if r["lambda_1_se"] else np.nan
    return th, sg, L, E


def _crossings(th, sg, L, level):
    """For each σ row, the θ where λ₁ first crosses ``level`` going up in θ (linear interpolation)."""
    pts = []
    for j, s in enumerate(sg):
        row = L[j]
        for i in range(len(th) - 1):
            a, b = row[i] - level, row[i + 1] - level
            if np.isfinite(a) and np.isfinite(b) and a > 0 >= b:
                pts.append((th[i] + (th[i + 1] - th[i]) * a / (a - b), s))
                break
    return pts


def claims(th, sg, L, E) -> dict:
    pos = L > 2 * E
    neg = L < -2 * E
    gy, gx = np.gradient(L, sg, th)
    grad = np.hypot(gx, gy)
    out = {
        "positive_fraction": float(np.mean(pos)),
        "negative_fraction": float(np.mean(neg)),
        "mean_abs_gradient_negative": float(np.nanmean(grad[L < 0])) if np.any(L < 0) else None,
        "mean_abs_gradient_positive": float(np.nanmean(grad[L > 0])) if np.any(L > 0) else None,
        "lambda_1_min": float(np.nanmin(L)), "lambda_1_max": float(np.nanmax(L)),
    }
    col = L[:, 0]  # θ = 0
    k = int(np.nanargmax(col))
    out["theta0_argmax_sigma"] = float(sg[k])
    out["theta0_rises_then_falls"] = bool(0 < k < len(sg) - 1 and col[k] - col[0] > 2 * math.hypot(E[k, 0], E[0, 0]) and col[k] - col[-1] > 2 * math.hypot(E[k, 0], E[-1, 0]))
    out["theta0_min_over_sigma"] = float(np.nanmin(col))
    out["contours"] = contours(th, sg, L, (0.0, -0.25, -0.5, -1.0))
    return out


def contours(th, sg, L, levels) -> dict:
    """For each level: the points (θ, σ) of the line λ₁ = level (one per σ row) and the slope dσ/dθ
    of a straight-line fit (None with fewer than 3 points)."""
    out = {}
    for level in levels:
        pts = _crossings(th, sg, L, level)
        slope = float(np.polyfit(*np.array(pts).T, 1)[0]) if len(pts) >= 3 else None
        out[f"{level:g}"] = {"points": [[float(a), float(b)] for a, b in pts], "slope_dsigma_dtheta": slope}
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--full", action="store_true", help="run the full map whatever the extrapolation")
    ap.add_argument("--no-full", action="store_true", help="never run the full map")
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--dask-full", action="store_true", help="also run the map on a 2-worker Dask LocalCluster and compare it bit for bit")
    ap.add_argument("--no-extension", action="store_true", help="skip the map beyond θ = 1.5 (where λ₁ reaches -1)")
    args = ap.parse_args()
    res_dir = HERE / "results"
    tmp = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    report: dict = {"provenance": provenance(), "load_average_at_start": list(os.getloadavg()), "grid": GRID, "workers": WORKERS,
                    "target_s": TARGET_S, "settings": {f"{s}.{k}": v for (s, k), v in FULL.items()}}

    # 1. the reduced map: throughput, and bit-for-bit the same on every executor
    plan_r = plan_sweep(_case(REDUCED), GRID, run="lyapunov")
    work_r = plan_r.size * REDUCED[("monte-carlo", "particles")] * _steps(REDUCED)
    plan_h = plan_sweep(_case(HALF), GRID, run="lyapunov")
    work_h = plan_h.size * HALF[("monte-carlo", "particles")] * _steps(HALF)
    _, t_half = _run(plan_h, tmp / "half-local", executor="local", workers=WORKERS, figure=False)
    r_local, t_local = _run(plan_r, tmp / "reduced-local", executor="local", workers=WORKERS, figure=False)
    cols = [c for c in plan_r.columns if c not in ("wall_time_s",)]
    ref = _numbers(r_local.rows, cols)
    thr = work_r / t_local
    full_work = plan_r.size * FULL[("monte-carlo", "particles")] * _steps(FULL)
    b = (t_local - t_half) / (work_r - work_h)
    a = t_half - b * work_h
    report["reduced"] = {"t_end": REDUCED[("monte-carlo", "t_end")], "particle_steps": work_r, "wall_s_local_2": t_local,
                         "aggregate_M_particle_steps_per_s": thr / 1e6, "failed": r_local.failed,
                         "half": {"t_end": HALF[("monte-carlo", "t_end")], "particle_steps": work_h, "wall_s_local_2": t_half},
                         "fit_startup_s": a, "fit_M_particle_steps_per_s": 1e-6 / b if b > 0 else None}
    report["extrapolated_full_s"] = a + b * full_work
    report["extrapolated_full_s_no_startup_split"] = full_work / thr
    print(f"reduced maps: {plan_r.size} points, {work_h:.3g} and {work_r:.3g} particle-steps in {t_half:.1f} and {t_local:.1f} s on {WORKERS} "
          f"local workers: start-up {a:.1f} s + {1e-6 / b:.1f} M particle-steps/s; full map extrapolated: {report['extrapolated_full_s']:.0f} s", flush=True)
    r_ser, t_ser = _run(plan_r, tmp / "reduced-serial", executor="serial", figure=False)
    report["reduced"]["wall_s_serial"] = t_ser
    report["reduced"]["serial_identical"] = _numbers(r_ser.rows, cols) == ref
    if not args.no_dask:
        try:
            r_dask, t_dask = _run(plan_r, tmp / "reduced-dask", executor="dask", local_cluster=True, workers=WORKERS, figure=False)
            report["reduced"]["wall_s_dask_2"] = t_dask
            report["reduced"]["dask_identical"] = _numbers(r_dask.rows, cols) == ref
        except Exception as exc:  # noqa: BLE001 - dask missing: said in the report
            report["reduced"]["dask_identical"] = f"not run: {exc}"
    print(f"reduced map identical: serial {report['reduced']['serial_identical']}, dask {report['reduced'].get('dask_identical')}", flush=True)

    # 2. the full map
    run_full = args.full or (not args.no_full and report["extrapolated_full_s"] <= TARGET_S)
    report["full_run"] = bool(run_full)
    settings = FULL if run_full else FEWER
    report["map_settings"] = {f"{s}.{k}": v for (s, k), v in settings.items()}
    if True:
        plan = plan_sweep(_case(settings), GRID, run="lyapunov")
        out = tmp / "full"
        report["load_average_before_map"] = list(os.getloadavg())
        r, t_full = _run(plan, out, executor="local", workers=WORKERS)
        work = plan.size * settings[("monte-carlo", "particles")] * _steps(settings)
        report["map"] = {"particles": settings[("monte-carlo", "particles")], "wall_s": t_full, "within_target": t_full <= TARGET_S if run_full else None,
                          "failed": r.failed, "not_converged": r.not_converged,
                          "aggregate_M_particle_steps_per_s": work / t_full / 1e6, "load_average_after": list(os.getloadavg())}
        th, sg, L, E = _maps(plan, r.rows)
        report["map"]["claims"] = claims(th, sg, L, E)
        report["map"]["theta"] = th.tolist()
        report["map"]["sigma"] = sg.tolist()
        report["map"]["lambda_1"] = L.tolist()
        report["map"]["lambda_1_se"] = E.tolist()
        report["map"]["lambda_sum"] = [[None] * len(th) for _ in sg]
        for row in r.rows:
            a, b = plan.points[int(row["point"])]
            report["map"]["lambda_sum"][list(sg).index(b)][list(th).index(a)] = float(row["lambda_sum"]) if row["lambda_sum"] else None
        if r.figure is not None:
            shutil.copy(r.figure, res_dir / "benchmarks-sweep.png")
        shutil.copy(r.table, res_dir / "benchmarks-sweep.csv")
        if args.dask_full:
            r_d, t_d = _run(plan, tmp / "full-dask", executor="dask", local_cluster=True, workers=WORKERS, figure=False)
            cols_f = [c for c in plan.columns if c not in ("wall_time_s",)]
            report["map"]["wall_s_dask_2"] = t_d
            report["map"]["dask_identical"] = _numbers(r_d.rows, cols_f) == _numbers(r.rows, cols_f)
            print(f"map on a 2-worker Dask LocalCluster: {t_d:.0f} s, identical to the local run: {report['map']['dask_identical']}", flush=True)
        print(f"map with {settings[('monte-carlo', 'particles')]} particles per point: {t_full:.0f} s; "
              f"claims: {json.dumps(report['map']['claims'], default=str)[:800]}", flush=True)
    if not args.no_extension:  # the paper's λ⁺ = -1 line lies beyond θ = 1.5
        plan = plan_sweep(_case(FEWER), EXTENSION, run="lyapunov")
        r, t_ext = _run(plan, tmp / "extension", executor="local", workers=WORKERS)
        th, sg, L, E = _maps(plan, r.rows)
        report["extension"] = {"grid": EXTENSION, "particles": FEWER[("monte-carlo", "particles")], "wall_s": t_ext, "failed": r.failed,
                               "theta": th.tolist(), "sigma": sg.tolist(), "lambda_1": L.tolist(), "lambda_1_se": E.tolist(),
                               "contours": contours(th, sg, L, (-0.5, -0.75, -1.0, -1.25))}
        if r.figure is not None:
            shutil.copy(r.figure, res_dir / "benchmarks-sweep-extension.png")
        print(f"extension {EXTENSION}: {t_ext:.0f} s; contours: {json.dumps(report['extension']['contours'])[:600]}", flush=True)
    write_json(res_dir / "benchmarks-sweep.json", report)
    shutil.rmtree(tmp, ignore_errors=True)
    print(f"wrote {res_dir / 'benchmarks-sweep.json'}")


if __name__ == "__main__":
    main()
