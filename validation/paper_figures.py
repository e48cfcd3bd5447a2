"""The paper's attractor figures (§5.3, §5.5, §6.5), reproduced with fokker_planck.dynamics.kicked and lyapunov.

Writes into validation/results/:
* kicked-exponents.png  the top exponent of A⁺ and A⁻ of the kicked rigid body (I = (1, 2, 3),
  θ = 0.2, T = 1, c = 1, σ = s(1, 1, 1)/√3, s = the kick's rotation angle) against s, with the
  regimes found by the code and the paper's estimates (in both readings of its normalisation);
* kicked-attractors.png  the attractors at t = nT (last 60 kicks of 300 bodies) in each regime;
* kicked-basins.png      the initial conditions coloured by the attractor they reach;
* random-attractor.png   400,000 bodies from the uniform law, one noise path, θ = σ = 0.5, log density;
* heavy-top-attractor.png  the heavy top's attractor (one noise path) projected on Γ, Π/|Π| and |Π|;
* paper-figures.json     the numbers (heavy_top.chi_axes: the heavy top's exponents for χ along e₁, e₂, e₃).

Run:  .venv/bin/python validation/paper_figures.py [kicked] [snapshots] [random] [heavy] [heavy-chi] [kicked-printed] [kicked-conventions]
(default: all but the last two: the regimes of the paper's equation taken literally, printed sign and kick exp(σ̂), and
where A⁻ lies under each of the four sign conventions)
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import fokker_planck as fp  # noqa: E402
from fokker_planck.dynamics.kicked import (  # noqa: E402
    KickedRigidBody,
    common_noise_heavy_top,
    common_noise_lie_trotter,
    kicked_attractors,
)

RESULTS = ROOT / "validation" / "results"
JSON = RESULTS / "paper-figures.json"
#: the paper's regime boundaries ε₀ … ε₄ in its ‖σ‖
PAPER_BOUNDARIES = [0.2, 0.8, 1.1, 1.3, 1.7]
SQRT3 = math.sqrt(3.0)
#: the heavy top's centre of mass χ (body frame, from the fixed point) in the §6.5 figure.  The paper does not give it:
#: the caption has θ = 0.2, σ = 0.1, I = diag(1, 2, 3), "g = 1", 20,000 bodies, the start uniform on the part
#: |Π|² = 1 of one orbit; the text before it restricts to "the simple generic case" in which χ is an eigenvector
#: ("eigenvalue", a misprint) of I, the equilibria then being Ω ∥ Γ ∥ χ; and the paper's only numerical χ is
#: (0, 0, 1) "in accordance with our choice of inertia tensor" (§7.2, the spring pendulum built on the heavy
#: top).  So χ = e₃, |χ| = 1, with m = 1 (mg = 1): the axis of the largest moment.  :func:`heavy_top_chi_axes`
#: measures the exponents for each principal axis, so that the figure's conclusion does not rest on the choice.
HEAVY_TOP_CHI = (0.0, 0.0, 1.0)
HEAVY_TOP_CHI_SOURCE = ("not given in §6.5; its 'simple generic case' has χ along a principal axis of I, and the paper's only "
                        "numerical χ is (0, 0, 1) (§7.2); mg = 1 from the caption's g = 1 with m = 1")


def _update_json(key, value):
    data = json.loads(JSON.read_text()) if JSON.exists() else {}
    data[key] = value
    JSON.write_text(json.dumps(data, indent=1))


def _lonlat(P):
    n = P / np.linalg.norm(P, axis=-1, keepdims=True)
    return np.degrees(np.arctan2(n[..., 1], n[..., 0])), n[..., 2]  # longitude, cos(colatitude): equal-area


def _signature(r):
    return " | ".join(sorted(f"{a.label}: {a.kind}" for a in r.attractors if a.bodies.size >= 3))


# ------------------------------------------------------------------------------------------------
def kicked_scan(step=0.05, s_max=3.5, bodies=60, *, sign=1.0, flow_sign=1.0, key="kicked"):
    """The regimes of the kicked body against the kick angle s (``KickedRigidBody.paper(s, sign=, flow_sign=)``), into
    paper-figures.json under ``key``; ``sign = flow_sign = -1`` ("kicked_printed_sign"): the paper's equation taken
    literally (docs/maths.md §13.5)."""
    rows = []
    t0 = time.perf_counter()
    for s in np.round(np.arange(0.0, s_max + 1e-9, step), 4):
        r = kicked_attractors(KickedRigidBody.paper(float(s), sign=sign, flow_sign=flow_sign), bodies=bodies, seed=1, transient=1500, kicks=500, window=60)
        rows.append({"angle": float(s), "paper_norm_unit": float(s), "paper_norm_literal": float(s / SQRT3), "signature": _signature(r),
                     "attractors": [{"label": a.label, "kind": a.kind, "period": a.period, "bodies": int(a.bodies.size),
                                     "top": float(a.exponents[0]), "top_se": float(a.standard_errors[0]),
                                     "second": float(a.exponents[1]), "centroid": a.centroid.tolist()} for a in r.attractors],
                     "basins": r.basin_fractions})
        print(f"{s:5.2f}  {rows[-1]['signature']}", flush=True)
    bounds = []
    for a, b in zip(rows[:-1], rows[1:]):
        if a["signature"] != b["signature"]:
            bounds.append({"between": [a["angle"], b["angle"]], "from": a["signature"], "to": b["signature"]})
    _update_json(key, {"sign": sign, "flow_sign": flow_sign,
                       "system": "I = (1, 2, 3), theta = 0.2, T = 1, c = 1, kick = s (1,1,1)/sqrt(3), s = rotation angle; "
                                      "RK4 100 substeps/period; 60 uniform bodies + 2 pole seeds, transient 1500 kicks, exponents over 500 kicks (10 blocks)",
                            "rows": rows, "boundaries": bounds, "paper_boundaries": PAPER_BOUNDARIES,
                            "wall_time_s": time.perf_counter() - t0})
    return rows, bounds


def kicked_conventions(angles=(2.1, 2.5), bodies=60):
    """Where A⁻ lies for each of the four sign conventions (flow_sign: the dissipation and Euler sign together; sign: the
    kick's sense, -1 being the paper's literal Π ← exp(σ̂)Π) at kick angles in the period-3 and limit-cycle regimes; the
    paper puts them around the kicking axis (-1, -1, -1) (docs/maths.md §13.5).  Into paper-figures.json, kicked_conventions."""
    out = []
    for flow_sign in (1.0, -1.0):
        for sign in (1.0, -1.0):
            for s in angles:
                r = kicked_attractors(KickedRigidBody.paper(float(s), sign=sign, flow_sign=flow_sign), bodies=bodies, seed=1, transient=1500, kicks=500, window=60)
                am = [a for a in r.attractors if a.label in ("A-", "A+=A-")]
                c = am[0].centroid if am else None
                out.append({"flow_sign": flow_sign, "sign": sign, "angle": float(s), "signature": _signature(r),
                            "A_minus_centroid": None if c is None else c.tolist(),
                            "A_minus_side_of_111": None if c is None else ("+(1,1,1)" if float(np.sum(c)) > 0 else "-(1,1,1)")})
                print(out[-1], flush=True)
    _update_json("kicked_conventions", out)
    return out


def kicked_exponent_figure(rows, bounds):
    fig, ax = plt.subplots(figsize=(9, 4.6))
    marker = {"fixed point": "o", "invariant circle": "s", "chaotic": "^", "not settled": "x"}
    colour = {"A+": "tab:blue", "A-": "tab:red", "A+=A-": "tab:purple", "other": "tab:gray"}
    seen = set()
    for r in rows:
        for a in r["attractors"]:
            if a["bodies"] < 3 and a["label"] == "other":
                continue
            m = marker.get(a["kind"], "D")  # "period p": diamonds
            lab = f"{a['label']} ({a['kind'] if m != 'D' else 'period p'})"
            ax.errorbar(r["angle"], a["top"], yerr=2 * a["top_se"], fmt=m, ms=4, color=colour[a["label"]],
                        label=None if lab in seen else lab, mfc="none" if m in "sD" else None)
            seen.add(lab)
            if a["kind"].startswith("period"):
                ax.annotate(str(a["period"]), (r["angle"], a["top"]), fontsize=6, xytext=(2, 2), textcoords="offset points")
    for b in bounds:
        ax.axvline(np.mean(b["between"]), color="k", lw=0.6, ls=":")
    for e in PAPER_BOUNDARIES:
        ax.axvline(e, color="tab:green", lw=1.0, ls="--", alpha=0.6)
        ax.axvline(e * SQRT3, color="tab:orange", lw=1.0, ls="--", alpha=0.6)
    ax.plot([], [], color="tab:green", ls="--", label="paper's ε (unit σ direction)")
    ax.plot([], [], color="tab:orange", ls="--", label="paper's ε × √3 (σ = ‖σ‖(1,1,1) literally)")
    ax.plot([], [], color="k", ls=":", label="regime changes found here")
    ax.axhline(0, color="0.5", lw=0.5)
    ax.set_xlabel("kick rotation angle s = ‖σ‖ (σ = s(1,1,1)/√3)")
    ax.set_ylabel("top exponent λ₁ of F (per kick)")
    ax.set_title("kicked damped rigid body I = (1,2,3), θ = 0.2, T = 1: top exponent of each attractor (±2 s.e.)", fontsize=9)
    ax.legend(fontsize=6.5, ncol=2, loc="lower right")
    fig.tight_layout()
    fig.savefig(RESULTS / "kicked-exponents.png", dpi=130)
    plt.close(fig)


def kicked_snapshots(values):
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.6), sharex=True, sharey=True)
    info = {}
    for ax, s in zip(axes.ravel(), values):
        r = kicked_attractors(KickedRigidBody.paper(s), bodies=300, seed=4, transient=1500, kicks=200, window=60)
        W = r.lyapunov.window  # (60, N, 3)
        for k, a in enumerate(r.attractors):
            lon, z = _lonlat(W[:, a.bodies].reshape(-1, 3))
            ax.scatter(lon, z, s=1.5, label=f"{a.label}: {a.kind} ({a.bodies.size}), λ₁ = {a.top:+.3f}")
        ax.set_title(f"s = {s:g} (paper ‖σ‖ = {s:g} or {s / SQRT3:.2f})", fontsize=9)
        ax.legend(fontsize=6, loc="lower left", markerscale=4)
        info[str(s)] = r.message
    for ax in axes[-1]:
        ax.set_xlabel("longitude of Π (deg)")
    for ax in axes[:, 0]:
        ax.set_ylabel("Π₃ / c")
    fig.suptitle("attractors of the kicked rigid body at t = nT (last 60 kicks after 1500, 300 bodies + 2 pole seeds)", fontsize=10)
    fig.tight_layout()
    fig.savefig(RESULTS / "kicked-attractors.png", dpi=130)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, s in zip(axes, (0.1, 1.8)):
        r = kicked_attractors(KickedRigidBody.paper(s), bodies=1500, seed=5, transient=1500, kicks=100, window=30)
        X0 = r.initial[2:]
        for k, a in enumerate(r.attractors):
            m = r.labels[2:] == k
            lon, z = _lonlat(X0[m])
            ax.scatter(lon, z, s=3, label=f"→ {a.label} ({a.kind}): {m.mean():.2f}")
        ax.set_title(f"basins at s = {s:g}", fontsize=9)
        ax.set_xlabel("longitude of Π(0) (deg)")
        ax.set_ylabel("Π₃(0) / c")
        ax.legend(fontsize=7, markerscale=3)
        info[f"basins {s}"] = r.basin_fractions
    fig.tight_layout()
    fig.savefig(RESULTS / "kicked-basins.png", dpi=130)
    plt.close(fig)
    _update_json("kicked_snapshots", info)


# ------------------------------------------------------------------------------------------------
def random_attractor(n=400_000, dt=0.01, times=(2.0, 5.0, 10.0, 20.0), seed=11):
    model = fp.Model(hamiltonian=fp.rigid_body([1.0, 2.0, 3.0]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(theta=0.5))
    rng = np.random.default_rng(seed)
    X = rng.standard_normal((n, 3))
    X /= np.linalg.norm(X, axis=1, keepdims=True)
    steps = [int(round(t / dt)) for t in times]
    t0 = time.perf_counter()
    res = common_noise_lie_trotter(model, X, dt=dt, steps=steps[-1], seed=seed + 1, snapshot_steps=steps)
    wall = time.perf_counter() - t0
    ly = fp.lyapunov_exponents(model, particles=2000, dt=dt, t_end=100.0, burn_in=10.0, seed=3)
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.4))
    occ = {}
    for ax, st, t in zip(axes.ravel(), steps, times):
        lon, z = _lonlat(res.snapshots[st])
        H, xe, ye = np.histogram2d(lon, z, bins=(360, 180), range=((-180, 180), (-1, 1)))
        occ[str(t)] = float(np.mean(H > 0))
        im = ax.imshow(np.log10(np.maximum(H.T, 0.5)), origin="lower", extent=(-180, 180, -1, 1), aspect="auto", cmap="magma", vmin=np.log10(0.5))
        ax.set_title(f"t = {t:g}: {occ[str(t)]:.1%} of the equal-area cells occupied", fontsize=9)
        fig.colorbar(im, ax=ax, label="log₁₀ bodies per cell")
    for ax in axes[-1]:
        ax.set_xlabel("longitude (deg)")
    for ax in axes[:, 0]:
        ax.set_ylabel("Π₃")
    l1, l2 = ly.exponents
    ky = 1 + l1 / abs(l2) if l1 > 0 else 0.0
    fig.suptitle(f"random attractor, one noise path: 400,000 bodies from the uniform law, I = (1,2,3), θ = σ = 0.5, dt = {dt} (Lie–Trotter)\n"
                 f"λ₁ = {l1:+.4f} ± {ly.standard_errors[0]:.4f}, λ₂ = {l2:+.4f} ± {ly.standard_errors[1]:.4f}, Kaplan–Yorke dimension {ky:.3f}", fontsize=9)
    fig.tight_layout()
    fig.savefig(RESULTS / "random-attractor.png", dpi=130)
    plt.close(fig)
    _update_json("random_attractor", {"bodies": n, "dt": dt, "times": list(times), "wall_time_s": wall, "occupied_cell_fraction": occ,
                                      "lyapunov": {"exponents": ly.exponents.tolist(), "standard_errors": ly.standard_errors.tolist(),
                                                   "sum": ly.sum, "sum_se": ly.sum_standard_error, "message": ly.message},
                                      "kaplan_yorke_dimension": ky})


# ------------------------------------------------------------------------------------------------
def _paper_heavy_top(chi=HEAVY_TOP_CHI) -> fp.HeavyTop:
    """The §6.5 heavy top: I = (1, 2, 3), θ = 0.2 with the Π·Γ bracket (the paper's §6.5 equations), isotropic σ = 0.1,
    no Γ-noise, mg = 1, centre of mass ``chi`` (:data:`HEAVY_TOP_CHI`)."""
    return fp.HeavyTop(inertia=np.array([1.0, 2.0, 3.0]), chi=np.array(chi, dtype=float), mg=1.0, sigma=0.1 * np.eye(3), theta=0.2, casimir="Pi.Gamma")


def heavy_top_chi_axes(particles=500, dt=0.005, t_end=100.0, burn_in=20.0, seed=4) -> dict:
    """The four exponents of the §6.5 heavy top for χ along each principal axis e₁, e₂, e₃ (same settings as the
    figure's: Lie–Trotter, start Π = Γ uniform), written under heavy_top.chi_axes of paper-figures.json."""
    out = {}
    for k, name in enumerate(("e1", "e2", "e3")):
        chi = np.eye(3)[k]
        t0 = time.perf_counter()
        ly = fp.lyapunov_exponents(_paper_heavy_top(chi), particles=particles, dt=dt, t_end=t_end, burn_in=burn_in, seed=seed)
        out[name] = {"chi": chi.tolist(), "exponents": ly.exponents.tolist(), "standard_errors": ly.standard_errors.tolist(), "sum": ly.sum,
                     "sum_se": ly.sum_standard_error, "all_negative": bool(np.all(ly.exponents + 3 * ly.standard_errors < 0)),
                     "wall_time_s": time.perf_counter() - t0, "message": ly.message}
        print(f"heavy top, chi = {name}: " + ", ".join(f"{x:+.4f}±{e:.4f}" for x, e in zip(ly.exponents, ly.standard_errors)), flush=True)
    data = json.loads(JSON.read_text()) if JSON.exists() else {}
    entry = data.get("heavy_top", {})
    entry["chi_axes"] = out
    entry["chi"] = list(HEAVY_TOP_CHI)
    entry["chi_source"] = HEAVY_TOP_CHI_SOURCE
    _update_json("heavy_top", entry)
    return out


def heavy_top(n=20_000, dt=0.005, times=(20.0, 40.0), seed=21):
    ht = _paper_heavy_top()
    rng = np.random.default_rng(seed)
    G = rng.standard_normal((n, 3))
    G /= np.linalg.norm(G, axis=1, keepdims=True)
    X = np.hstack([G, G])  # Π = Γ: |Π|² = 1, Π·Γ = 1, |Γ| = 1 (the sampler's uniform start)
    steps = [int(round(t / dt)) for t in times]
    t0 = time.perf_counter()
    res = common_noise_heavy_top(ht, X, dt=dt, steps=steps[-1], seed=seed + 1, snapshot_steps=steps)
    wall = time.perf_counter() - t0
    ly = fp.lyapunov_exponents(ht, particles=500, dt=dt, t_end=100.0, burn_in=20.0, seed=4)
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.4))
    for row, st, t in zip(axes, steps, times):
        S = res.snapshots[st]
        for ax, V, name in ((row[0], S[:, 3:], "Γ"), (row[1], S[:, :3], "Π/|Π|")):
            lon, z = _lonlat(V)
            H, _, _ = np.histogram2d(lon, z, bins=(180, 90), range=((-180, 180), (-1, 1)))
            ax.imshow(np.log10(np.maximum(H.T, 0.5)), origin="lower", extent=(-180, 180, -1, 1), aspect="auto", cmap="magma")
            ax.set_title(f"t = {t:g}: {name} (log density)", fontsize=9)
            ax.set_xlabel("longitude (deg)")
        row[2].hist(np.linalg.norm(S[:, :3], axis=1), bins=100, color="0.3")
        row[2].set_title(f"t = {t:g}: |Π|", fontsize=9)
    e = ly.exponents
    fig.suptitle(f"heavy top attractor, one noise path: {n} bodies, I = (1,2,3), χ = e₃ (not given in the paper: its generic case, a principal axis), "
                 f"mg = 1, θ = 0.2 (Π·Γ bracket), σ = 0.1 isotropic, dt = {dt}\n"
                 f"exponents (500 particles, t ≤ 100): " + ", ".join(f"{x:+.4f}±{s:.4f}" for x, s in zip(e, ly.standard_errors))
                 + f"; sum {ly.sum:+.4f}", fontsize=9)
    fig.tight_layout()
    fig.savefig(RESULTS / "heavy-top-attractor.png", dpi=130)
    plt.close(fig)
    C1 = np.linalg.norm(res.final[:, 3:], axis=1)
    C2 = np.sum(res.final[:, :3] * res.final[:, 3:], axis=1)
    previous = json.loads(JSON.read_text()).get("heavy_top", {}) if JSON.exists() else {}
    _update_json("heavy_top", {"bodies": n, "dt": dt, "times": list(times), "wall_time_s": wall, "chi": list(HEAVY_TOP_CHI), "chi_source": HEAVY_TOP_CHI_SOURCE,
                               **({"chi_axes": previous["chi_axes"]} if "chi_axes" in previous else {}),
                               "casimir_drift": {"|Gamma|-1": float(np.max(np.abs(C1 - 1))), "Pi.Gamma-1": float(np.max(np.abs(C2 - 1)))},
                               "lyapunov": {"exponents": e.tolist(), "standard_errors": ly.standard_errors.tolist(), "sum": ly.sum,
                                            "sum_se": ly.sum_standard_error, "message": ly.message}})


if __name__ == "__main__":
    parts = sys.argv[1:] or ["kicked", "snapshots", "random", "heavy", "heavy-chi"]
    if "kicked-printed" in parts:
        kicked_scan(sign=-1.0, flow_sign=-1.0, key="kicked_printed_sign")
    if "kicked-conventions" in parts:
        kicked_conventions()
    if "kicked" in parts:
        rows, bounds = kicked_scan()
        kicked_exponent_figure(rows, bounds)
    if "snapshots" in parts:
        kicked_snapshots([0.1, 0.5, 1.8, 2.1, 2.3, 3.0])
    if "random" in parts:
        random_attractor()
    if "heavy" in parts:
        heavy_top()
    if "heavy-chi" in parts:
        heavy_top_chi_axes()
