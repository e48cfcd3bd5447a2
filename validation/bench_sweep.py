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

``python validation/bench_sweep.py --lambda-line`` runs only the λ₁ = -1 question (docs/maths.md §13.5):
:func:`lambda_line_claim` on the saved maps and two small maps (the paper's printed sign, the package's
beyond θ = 4.5), into benchmarks-sweep-lambda-line.json and .png (≈ 4 min on 2 loaded cores).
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

from fokker_planck.io.cases import parse_case  # noqa: E402
from fokker_planck.io.files import write_json  # noqa: E402
from fokker_planck.io.provenance import provenance  # noqa: E402
from fokker_planck.io.sweep import plan_sweep, run_sweep  # noqa: E402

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


# -- the paper's "slope ≈ 0.4 of the λ⁺ = -1 line" (§5.4): why our map never reaches -1 (docs/maths.md §13.5) --------------
#: the paper's rigid-body equation (RB-diss) as printed: +θ Π × (Π × Ω) on the left-hand side, i.e. energy-INCREASING
#: dissipation (docs/maths.md §12).  In law it is the package's SDE with h → -h (drift -Π×Ω - θΠ×(Π×Ω); the noise sign is W → -W):
#: a quadratic h with A = -I⁻¹, whose stable equilibrium is the maximum-energy axis e₁ (I₁ = 1) instead of e₃.
PRINTED_SIGN_BASE = {"system": {"kind": "quadratic", "matrix": [[-1.0, 0.0, 0.0], [0.0, -0.5, 0.0], [0.0, 0.0, -1.0 / 3.0]], "radius": 1.0},
                     "noise": {"sigma": 0.5}, "dissipation": {"theta": 0.5, "form": "casimir"}, "monte-carlo": {"seed": 1}}
#: where the printed-sign map's λ₁ = -1 line lies (its σ → 0 end is θ = 12/7)
PRINTED_SIGN_GRID = ["dissipation.theta=1:4:7", "noise.sigma=0.05:1.5:16"]
#: the package's sign beyond the saved extension (its σ → 0 end of λ₁ = -1 is θ = 5.77)
BEYOND_GRID = ["dissipation.theta=5:8:4", "noise.sigma=0.05:1.5:16"]
#: the paper's words: "the slope of the line λ⁺ = -1 ... is close to 0.4"; read off a spline-smoothed figure sampled in
#: steps of 0.1, so "close" is taken as ± 0.1
PAPER_SLOPE, PAPER_SLOPE_TOL = 0.4, 0.1


def _linearised_parts(*, inertia=(1.0, 2.0, 3.0), radius: float = 1.0, sign: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(J₀, J₁), each (2, 2): the drift's Jacobian on the tangent plane at the stable equilibrium is J₀ + θJ₁
    (:func:`linearised_exponents`)."""
    A = sign * np.diag(1.0 / np.asarray(inertia, dtype=float))
    k = int(np.argmin(np.diag(A)))
    P = radius * np.eye(3)[k]
    g = A @ P
    E = [np.eye(3)[j] for j in range(3) if j != k]
    J0 = np.array([[ei @ (np.cross(ej, g) + np.cross(P, A @ ej)) for ej in E] for ei in E])
    J1 = np.array([[ei @ (np.cross(ej, np.cross(P, g)) + np.cross(P, np.cross(ej, g)) + np.cross(P, np.cross(P, A @ ej))) for ej in E] for ei in E])
    return J0, J1


def linearised_exponents(theta, *, inertia=(1.0, 2.0, 3.0), radius: float = 1.0, sign: float = 1.0) -> np.ndarray:
    """The σ → 0 limit of (λ₁, λ₂), shape (2,) (or (n, 2) for n values of θ), largest first: the real parts of the
    eigenvalues of the drift b(Π) = Π × g + θ Π × (Π × g), g = AΠ, A = sign·I⁻¹, linearised at its stable
    equilibrium c·e_k, e_k the axis of the smallest eigenvalue of A (the minimum of h = ½Π·AΠ).  sign = +1: the
    package's SDE (docs/maths.md §3); sign = -1: the paper's (RB-diss) as printed (:data:`PRINTED_SIGN_BASE`).  On the
    tangent plane (the other two axes) Db δ = δ × g + Π × Aδ + θ[δ × (Π × g) + Π × (δ × g) + Π × (Π × Aδ)] = (J₀ + θJ₁)δ,
    whose eigenvalues are tr/2 ± √(tr²/4 - det)."""
    J0, J1 = _linearised_parts(inertia=inertia, radius=radius, sign=sign)
    t = np.atleast_1d(np.asarray(theta, dtype=float))[:, None, None]
    J = J0 + t * J1
    tr = J[:, 0, 0] + J[:, 1, 1]
    det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
    root = np.sqrt((0.25 * tr * tr - det).astype(complex)).real
    out = np.stack([0.5 * tr + root, 0.5 * tr - root], axis=-1)
    return out[0] if np.ndim(theta) == 0 else out


def linearised_theta_at(level: float, *, sign: float = 1.0, theta_max: float = 50.0, **kw) -> float | None:
    """The smallest θ > 0 at which the σ → 0 limit of λ₁ (:func:`linearised_exponents`) reaches ``level``
    (bisection to 1e-10 after a scan in steps of 1e-3), None if not up to ``theta_max``."""
    grid = np.arange(1e-3, theta_max, 1e-3)
    vals = linearised_exponents(grid, sign=sign, **kw)[:, 0]
    below = np.nonzero(vals <= level)[0]
    if below.size == 0:
        return None
    i = int(below[0])
    if i == 0:
        return float(grid[0])
    a, b = grid[i - 1], grid[i]
    while b - a > 1e-10:
        mid = 0.5 * (a + b)
        a, b = (a, mid) if linearised_exponents(mid, sign=sign, **kw)[0] <= level else (mid, b)
    return float(b)


def _linearised_minimum(lo: float, hi: float, **kw) -> tuple[float, float]:
    """(min, argmin) of the σ → 0 limit of λ₁ over θ ∈ [lo, hi]: a scan in 3000 steps, then a bounded
    minimisation around the scan's best point (the minimum can be a cusp, where the complex pair splits)."""
    from scipy.optimize import minimize_scalar

    grid = np.linspace(lo, hi, 3001)
    vals = linearised_exponents(grid, **kw)[:, 0]
    i = int(np.argmin(vals))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    r = minimize_scalar(lambda t: linearised_exponents(t, **kw)[0], bounds=(a, b), method="bounded", options={"xatol": 1e-10})
    return (float(r.fun), float(r.x)) if r.fun < vals[i] else (float(vals[i]), float(grid[i]))


def lambda_line_claim(m: dict, *, level: float = -1.0, sign: float = 1.0, inertia=(1.0, 2.0, 3.0), radius: float = 1.0) -> dict:
    """The paper's claim "the slope of the line λ⁺ = ``level`` is close to 0.4" checked on a map ``m`` (a dict with
    theta (nθ,), sigma (nσ,), lambda_1 and lambda_1_se (nσ, nθ), as the 'map' and 'extension' entries of
    benchmarks-sweep.json; ``sign`` and ``inertia`` say which system the map is of, for its σ → 0 limit).

    Returns: whether the map reaches the level (some λ₁ below it by 2 s.e.); the line's points (one per σ row,
    :func:`contours`) and its slopes dσ/dθ and d(σ²)/dθ with the standard error of the fit; the σ → 0 limit of
    λ₁ (:func:`linearised_exponents`): its minimum over the map's θ range and the θ at which it reaches the level,
    and the largest |z| of the map's smallest-σ row against it; a verdict (holds / fails / not testable) and why."""
    th, sg = np.asarray(m["theta"], float), np.asarray(m["sigma"], float)
    L, E = np.asarray(m["lambda_1"], float), np.asarray(m["lambda_1_se"], float)
    reached = bool(np.any(L < level - 2 * E))
    lin_min, lin_at = _linearised_minimum(th.min(), th.max(), sign=sign, inertia=inertia, radius=radius)
    row0 = linearised_exponents(th, sign=sign, inertia=inertia, radius=radius)[:, 0]
    z0 = (L[0] - row0) / np.maximum(E[0], 1e-300)
    theta_level = linearised_theta_at(level, sign=sign, inertia=inertia, radius=radius)
    pts = _crossings(th, sg, L, level)
    out: dict = {
        "level": level, "sign": sign, "reached": reached,
        "lambda_1_min": float(np.nanmin(L)), "lambda_1_min_se": float(E.flat[int(np.nanargmin(L))]),
        "linearisation": {"min_over_theta_range": lin_min, "at_theta": lin_at,
                          "theta_where_it_reaches_level": theta_level,
                          "smallest_sigma": float(sg[0]), "max_abs_z_of_smallest_sigma_row": float(np.nanmax(np.abs(z0[th > 0]))) if np.any(th > 0) else None,
                          "max_abs_difference_of_smallest_sigma_row": float(np.nanmax(np.abs((L[0] - row0)[th > 0]))) if np.any(th > 0) else None},
        "points": [[float(a), float(b)] for a, b in pts],
    }
    if len(pts) >= 3:
        x, y = np.array(pts).T
        (k, c0), cov = np.polyfit(x, y, 1, cov=True)
        (k2, _), cov2 = np.polyfit(x, y ** 2, 1, cov=True)
        out["slope_dsigma_dtheta"] = float(k)
        out["slope_se"] = float(math.sqrt(cov[0, 0]))
        out["slope_dsigma2_dtheta"] = float(k2)
        out["slope_dsigma2_dtheta_se"] = float(math.sqrt(cov2[0, 0]))
        ok = abs(k - PAPER_SLOPE) <= PAPER_SLOPE_TOL
        out["verdict"] = "holds" if ok else "fails"
        out["why"] = (f"the line λ₁ = {level:g} runs from θ = {x[0]:.3g} at σ = {y[0]:.3g} with dσ/dθ = {k:.3f} ± {out['slope_se']:.3f} "
                      f"(paper: ≈ {PAPER_SLOPE} ± {PAPER_SLOPE_TOL}); its σ → 0 end is the linearisation's θ = {theta_level:.4g}")
    else:
        out["slope_dsigma_dtheta"] = None
        out["verdict"] = "not testable"
        floor = out["linearisation"]["min_over_theta_range"]
        out["why"] = (f"λ₁ = {level:g} is not crossed on enough σ rows ({len(pts)}); λ₁ ≥ {out['lambda_1_min']:.3f} on this map "
                      f"(θ ≤ {th.max():g}), and its σ → 0 limit is ≥ {floor:.3f} there: the linearisation reaches {level:g} only at "
                      + (f"θ = {theta_level:.4g}" if theta_level is not None else "no θ ≤ 50"))
    return out


def _map_of(plan, rows) -> dict:
    th, sg, L, E = _maps(plan, rows)
    return {"theta": th.tolist(), "sigma": sg.tolist(), "lambda_1": L.tolist(), "lambda_1_se": E.tolist()}


def lambda_line_main() -> None:
    """``python validation/bench_sweep.py --lambda-line``: the λ₁ = -1 claim on the saved maps (no run), then two
    small maps (500 paths per point to t = 100, dt = 0.01, Strang, as the saved 'map'; about a minute each on 2
    workers): the paper's equation as printed (:data:`PRINTED_SIGN_GRID`) and the package's beyond θ = 4.5
    (:data:`BEYOND_GRID`).  Writes validation/results/benchmarks-sweep-lambda-line.json and -lambda-line.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res_dir = HERE / "results"
    saved = json.loads((res_dir / "benchmarks-sweep.json").read_text())
    report: dict = {"provenance": provenance(), "load_average_at_start": list(os.getloadavg()),
                    "settings": {f"{s}.{k}": v for (s, k), v in FEWER.items()},
                    "linearisation": {"package_sign": {"lambda_1_min": _linearised_minimum(0.0, 5.0)[0],
                                                       "theta_at_minus_1": linearised_theta_at(-1.0)},
                                      "printed_sign": {"theta_at_minus_1": linearised_theta_at(-1.0, sign=-1.0)}},
                    "saved_map": lambda_line_claim(saved["map"]), "saved_extension": lambda_line_claim(saved["extension"])}
    tmp = Path(tempfile.mkdtemp(prefix="bench-lambda-line-"))
    maps = {}
    for name, base, grid, sign in (("printed_sign", PRINTED_SIGN_BASE, PRINTED_SIGN_GRID, -1.0), ("beyond", BASE, BEYOND_GRID, 1.0)):
        raw = json.loads(json.dumps(base))
        for (sec, key), v in FEWER.items():
            raw.setdefault(sec, {})[key] = v
        plan = plan_sweep(parse_case(raw, source="bench_sweep", name=f"rigid-body-I123-{name}"), grid, run="lyapunov")
        r, wall = _run(plan, tmp / name, executor="local", workers=WORKERS, figure=False)
        maps[name] = _map_of(plan, r.rows)
        report[name] = {"grid": grid, "wall_s": wall, "failed": r.failed, "not_converged": r.not_converged, **maps[name],
                        "claim": lambda_line_claim(maps[name], sign=sign),
                        "contours": contours(np.array(maps[name]["theta"]), np.array(maps[name]["sigma"]), np.array(maps[name]["lambda_1"]),
                                             (-0.5, -0.75, -1.0, -1.25))}
        print(f"{name} {grid}: {wall:.0f} s; λ₁ = -1: {report[name]['claim']['verdict']}: {report[name]['claim']['why']}", flush=True)
    report["load_average_at_end"] = list(os.getloadavg())
    write_json(res_dir / "benchmarks-sweep-lambda-line.json", report)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, (name, title) in zip(axes, (("printed_sign", "paper's (RB-diss) as printed (energy-increasing; h → -h)"),
                                        ("beyond", "package's SDE (energy-decreasing), θ ≥ 5"))):
        mm = maps[name]
        th, sg, L = np.array(mm["theta"]), np.array(mm["sigma"]), np.array(mm["lambda_1"])
        im = ax.pcolormesh(th, sg, L, shading="nearest", cmap="viridis")
        cs = ax.contour(th, sg, L, levels=[-1.25, -1.0, -0.75, -0.5], colors="w", linewidths=0.8)
        ax.clabel(cs, fmt="%g", fontsize=7)
        c = report[name]["claim"]
        ax.set_title(f"{title}\nλ₁ = -1: dσ/dθ = " + ("—" if c["slope_dsigma_dtheta"] is None else f"{c['slope_dsigma_dtheta']:.2f} ± {c['slope_se']:.2f}"),
                     fontsize=9)
        ax.set_xlabel("θ")
        ax.set_ylabel("σ")
        fig.colorbar(im, ax=ax, label="λ₁")
    fig.suptitle("top exponent, I = (1, 2, 3), c = 1, 500 paths per point to t = 100 (Strang, dt = 0.01)", fontsize=9)
    fig.tight_layout()
    fig.savefig(res_dir / "benchmarks-sweep-lambda-line.png", dpi=120)
    plt.close(fig)
    shutil.rmtree(tmp, ignore_errors=True)
    print(f"wrote {res_dir / 'benchmarks-sweep-lambda-line.json'}")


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
    if sys.argv[1:] == ["--lambda-line"]:
        lambda_line_main()
    else:
        main()
