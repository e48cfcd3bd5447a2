"""The PNG figures of one case, written as ``{tag}-{name}.png`` (matplotlib on first use).

:func:`case_figures` (so(3) sphere): ``density`` (solver density beside the sampler's
histogram), ``energy`` (law of h: sampler, solver, exact), ``moments`` (z-scores of the
moment check), ``convergence`` (solver error against lmax); :func:`momentum_figure`
(heavy top): ``momentum``, the law of |Π|² against time with the §6.3 bound.  Each returns
figure name -> file name, the ``figures`` of a case's result.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..model import HeavyTop
from ..statistics import BinGrid

__all__ = ["case_figures", "momentum_figure"]


def case_figures(out: Path, tag: str, *, problem, x, law, points, ref_exact, energies, moment_checks, convergence):
    """The so(3) figures of a case: solver coefficients ``x`` of ``problem``; sampler states
    ``points`` (n, 3) and their energies (n,) against the solver's and the exact law of h
    (``law``, ``ref_exact``: :class:`~.references.Reference` parts, or None); the first of
    ``moment_checks`` with z-scores; ``convergence`` [(lmax, error)] or empty.  A figure
    whose data is missing is left out."""
    from ..plotting import plot_density_pair, save
    import matplotlib.pyplot as plt

    figs = {}
    b = problem.basis
    if points is not None and len(points):
        bg = BinGrid(192)
        counts = np.bincount(bg.index(points), minlength=bg.nbins)
        area = 4 * math.pi * b.radius**2 / bg.nbins
        hist_grid = (counts / len(points) / area)[bg.index(b.points.reshape(-1, 3))].reshape(b.nlat, b.nphi)
        figs["density"] = plot_density_pair(b.points, problem.density(x), hist_grid, out / f"{tag}-density.png",
                                             titles=("solver density", f"sampler histogram ({len(points)} samples, 192 bins)"))
    if energies is not None and len(energies):
        fig, ax = plt.subplots(figsize=(6.5, 4))
        ax.hist(energies, bins=law.hist_edges, density=True, alpha=0.45, label=f"sampler ({len(energies)})")
        ctr = 0.5 * (law.hist_edges[1:] + law.hist_edges[:-1])
        ax.plot(ctr, law.hist_density, "k-", lw=1.2, label="solver")
        if ref_exact is not None and ref_exact.energy is not None:
            ax.plot(ctr, ref_exact.energy.hist_density, "r--", lw=1, label="exact law")
        ax.set_xlabel("h")
        ax.set_ylabel("density of h")
        ax.legend()
        figs["energy"] = save(fig, out / f"{tag}-energy.png")
    for chk in moment_checks:
        if "z_scores" in chk.extra:
            fig, ax = plt.subplots(figsize=(7, 3.2))
            z = np.asarray(chk.extra["z_scores"])
            ax.errorbar(np.arange(1, len(z) + 1), z, yerr=1.0, fmt="o", ms=3)
            ax.axhline(0, color="k", lw=0.8)
            ax.set_xlabel("moment index k (l = 1 … L)")
            ax.set_ylabel("(MC - solver) / s.e.")
            ax.set_title(chk.name, fontsize=8)
            figs["moments"] = save(fig, out / f"{tag}-moments.png")
            break
    if convergence:
        fig, ax = plt.subplots(figsize=(5, 3.5))
        ls, errs = zip(*convergence)
        ax.semilogy(ls, errs, "o-")
        ax.set_xlabel("lmax")
        ax.set_ylabel("max relative error")
        ax.set_title("solver convergence in lmax")
        figs["convergence"] = save(fig, out / f"{tag}-convergence.png")
    return {k: str(v.name) for k, v in figs.items()}


def momentum_figure(out: Path, tag: str, *, name: str, ht: HeavyTop, snapshots: dict) -> dict:
    """The law of |Π|² at (at most five of) the snapshot times, with the bound (|Π₀| + mg|χ| t)² of paper §6.3."""
    import matplotlib.pyplot as plt

    from ..plotting import save

    fig, ax = plt.subplots(figsize=(6.5, 4))
    shown = sorted(snapshots)
    shown = [shown[i] for i in sorted({round(j * (len(shown) - 1) / 4) for j in range(5)})]  # at most five times
    for t in shown:
        Xt = snapshots[t]
        line = ax.hist(np.sum(Xt[:, :3] ** 2, axis=1), bins=80, density=True, histtype="step", label=f"t = {t:g}")[2][0]
        bound = ht.momentum_bound(t) ** 2  # |Π₀| = 1 for the uniform start
        ax.axvline(bound, color=line.get_edgecolor(), ls=":", lw=1)
    ax.plot([], [], "k:", lw=1, label="(|Π₀| + mg|χ| t)², §6.3 bound")
    ax.set_xscale("log")
    ax.set_xlabel("|Π|²")
    ax.set_ylabel("density")
    ax.set_title(f"{name}: law of |Π|² against time")
    ax.legend(fontsize=8)
    return {"momentum": save(fig, out / f"{tag}-momentum.png").name}


def so4_figures(out: Path, tag: str, *, problem, x, points, name: str) -> dict:
    """S² × S²: the solver's marginals against the sampler's histograms on each sphere (192
    equal-area bins) and the law of u = n₊·n₋, solver (14.8) against the sampler's histogram."""
    from ..plotting import plot_density_pair, save
    import matplotlib.pyplot as plt

    figs = {}
    bg = BinGrid(192)
    for (grid_pts, marg), s, sl in zip(problem.marginal_grids(x), ("plus", "minus"), (slice(0, 3), slice(3, 6))):
        r = problem.model.radii[0 if s == "plus" else 1]
        counts = np.bincount(bg.index(points[:, sl]), minlength=bg.nbins)
        hist = (counts / len(points) / (4 * math.pi * r**2 / bg.nbins))[bg.index(grid_pts.reshape(-1, 3))].reshape(marg.shape)
        figs[f"marginal_{s}"] = plot_density_pair(grid_pts, marg, hist, out / f"{tag}-marginal-{s}.png",
                                                  titles=(f"solver marginal on S²(Π_{s})", f"sampler histogram ({len(points)} samples, 192 bins)"))
    u = np.sum(points[:, :3] * points[:, 3:], axis=1) / (problem.model.radii[0] * problem.model.radii[1])
    fig, ax = plt.subplots(figsize=(6.5, 4))
    ax.hist(u, bins=40, range=(-1, 1), density=True, alpha=0.45, label=f"sampler ({len(u)})")
    grid = np.linspace(-1, 1, 201)
    ax.plot(grid, problem.correlation_law(x, grid), "k-", lw=1.2, label="solver (exact from the coefficients)")
    ax.axhline(0.5, ls="--", color="0.5", lw=0.8, label="uniform law")
    ax.set_xlabel("u = n₊·n₋")
    ax.set_ylabel("density of u")
    ax.set_title(name)
    ax.legend()
    figs["correlation"] = save(fig, out / f"{tag}-correlation.png")
    return {k: str(v.name) for k, v in figs.items()}
