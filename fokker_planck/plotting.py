"""Figures: densities on the sphere and observables against time (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["plot_density", "plot_observables", "plot_density_pair", "plot_sphere_pair", "save"]


def save(fig, path: Path) -> Path:
    """Write a figure atomically (a reader never sees half a PNG; a failed write leaves no temporary)."""
    path = Path(path)
    tmp = path.with_name("." + path.name + ".tmp.png")
    try:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        plt.close(fig)
    return path


def _map(ax, points, values, title, vmin=None, vmax=None):
    """Equal-area cylindrical map: longitude φ against cos ϑ = Π₃/c."""
    r = np.linalg.norm(points, axis=-1)
    phi = np.mod(np.arctan2(points[..., 1], points[..., 0]), 2 * np.pi)
    ct = points[..., 2] / r
    order = np.argsort(phi[0])
    im = ax.pcolormesh(phi[:, order], ct[:, order], values[:, order], shading="nearest", cmap="viridis", vmin=vmin, vmax=vmax)
    ax.set_xlabel("longitude φ")
    ax.set_ylabel("cos ϑ = Π₃/c")
    ax.set_title(title)
    return im


def _sphere(ax, points, values, title, elev, azim, vmin, vmax):
    r = np.linalg.norm(points, axis=-1, keepdims=True)
    n = points / r
    # close the longitude seam
    n = np.concatenate([n, n[:, :1]], axis=1)
    v = np.concatenate([values, values[:, :1]], axis=1)
    colors = plt.cm.viridis((v - vmin) / max(vmax - vmin, 1e-300))
    ax.plot_surface(n[..., 0], n[..., 1], n[..., 2], facecolors=colors, rstride=1, cstride=1, linewidth=0, antialiased=False, shade=False)
    ax.view_init(elev=elev, azim=azim)
    ax.set_box_aspect((1, 1, 1))
    ax.set_axis_off()
    ax.set_title(title, fontsize=9)


def plot_density(points: np.ndarray, density: np.ndarray, path: Path, *, title: str = "density") -> Path:
    """Density on the grid (nlat, nphi) with nodes ``points`` (nlat, nphi, 3): a map and three views."""
    vmin, vmax = float(density.min()), float(density.max())
    fig = plt.figure(figsize=(13, 4.2))
    ax = fig.add_subplot(1, 4, 1)
    im = _map(ax, points, density, title, vmin, vmax)
    fig.colorbar(im, ax=ax, fraction=0.046, label="P (per unit area)")
    for k, (elev, azim, name) in enumerate(((20, 30, "view from (1,1,0.4)"), (20, 210, "view from (-1,-1,0.4)"), (85, 0, "from above (+Π₃)"))):
        _sphere(fig.add_subplot(1, 4, 2 + k, projection="3d"), points, density, name, elev, azim, vmin, vmax)
    return save(fig, path)


def plot_density_pair(points, left, right, path: Path, *, titles=("solver", "sampler")) -> Path:
    """Two densities side by side on the same colour scale (e.g. solver and sampler histogram)."""
    vmin = float(min(np.nanmin(left), np.nanmin(right)))
    vmax = float(max(np.nanmax(left), np.nanmax(right)))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, vals, t in zip(axes, (left, right), titles):
        im = _map(ax, points, vals, t, vmin, vmax)
    axes[1].set_ylabel("")
    fig.colorbar(im, ax=axes, fraction=0.03, label="P (per unit area)")
    return save(fig, path)


def plot_observables(history: dict, path: Path) -> Path:
    """Residual, ⟨h⟩, min P and the error against the exact law against time."""
    t = np.asarray(history["time"])
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    ax = axes[0, 0]
    ax.semilogy(t, np.maximum(history["residual"], 1e-300))
    ax.set_ylabel("‖∂P/∂t‖ (L²)")
    axes[0, 1].plot(t, history["mean_energy"])
    axes[0, 1].set_ylabel("⟨h⟩")
    axes[1, 0].plot(t, history["min_density"])
    axes[1, 0].set_ylabel("min P")
    err = np.asarray(history["error_vs_exact"], dtype=float)
    ax = axes[1, 1]
    if np.all(np.isnan(err)):
        ax.text(0.5, 0.5, "no exact invariant law known", ha="center", va="center", transform=ax.transAxes)
    else:
        ax.semilogy(t, np.maximum(err, 1e-300))
    ax.set_ylabel("max |P - P∞| / max P∞")
    for a in axes[1]:
        a.set_xlabel("t")
    fig.tight_layout()
    return save(fig, path)


def plot_sphere_pair(marginals, u: np.ndarray, f_u: np.ndarray, path: Path, *, title: str = "") -> Path:
    """An S² × S² density: its marginals on S²_{r₊} and S²_{r₋} (maps, each with its colour bar)
    and the law f(u) of the correlation u = n₊·n₋ (uniform law: 1/2, dashed)."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for ax, (points, dens), name in zip(axes[:2], marginals, ("Π₊", "Π₋")):
        im = _map(ax, points, dens, f"marginal on S²({name})")
        ax.set_ylabel(f"cos ϑ = {name}₃/r")
        fig.colorbar(im, ax=ax, fraction=0.046, label="marginal density (per unit area)")
    ax = axes[2]
    ax.plot(u, f_u, label="f(u)")
    ax.axhline(0.5, ls="--", color="0.5", label="uniform law (1/2)")
    ax.set_xlabel("u = n₊·n₋")
    ax.set_ylabel("density of u")
    ax.set_title("correlation of the two spheres")
    ax.legend()
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save(fig, path)
