"""The PNG figures of one case, written as ``{tag}-{name}.png`` (matplotlib on first use).

:func:`case_figures` (so(3) sphere): ``density`` (solver density beside the sampler's
histogram), ``energy`` (law of h: sampler, solver, exact), ``moments`` (z-scores of the
moment check), ``convergence`` (solver error against lmax); :func:`momentum_figure`
(heavy top): ``momentum``, the law of |Π|² against time with the §6.3 bound;
:func:`so4_figures` (S² × S²): the marginals and the law of n₊·n₋.  The density figure of
so(3) is a z-score map (:func:`zscore_figure`): the sampler's bin counts against the
solver's expected counts, not a histogram.  Each returns
figure name -> file name, the ``figures`` of a case's result.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fokker_planck.systems.model import HeavyTop
from fokker_planck.validation.statistics import BinGrid

__all__ = ["case_figures", "momentum_figure", "so4_figures", "zscore_figure", "moments_figure", "moment_labels", "Z_BINS"]

#: equal-area bins of the z-score map of the density comparison
Z_BINS = 192


def zscore_figure(grid_points, density, points, probs, bins: BinGrid, *, title: str = "", radius: float = 1.0):
    """The solver's density beside the sampler's counts against it: in each equal-area bin
    of ``bins`` the z-score (O - E)/√E of the observed count O of ``points`` (n, 3) against the
    expected count E = n p (``probs``: the solver's bin probabilities), on a diverging colour map
    centred at 0.  For n independent samples of the solver's law each z is about N(0, 1)
    (E ≥ 5), and Σ z² is Pearson's χ² with ``nbins - 1`` degrees of freedom (shown)."""
    import matplotlib.colors as mcolors
    import matplotlib.pyplot as plt
    from scipy import stats

    from fokker_planck.io.plotting import _density_label, _map, _map_axes, _norm

    n = len(points)
    counts = np.bincount(bins.index(points), minlength=bins.nbins).astype(float)
    expected = n * np.asarray(probs, dtype=float)
    z = (counts - expected) / np.sqrt(np.maximum(expected, 1e-300))
    chi2 = float(np.sum(z * z))
    dof = bins.nbins - 1
    fig, axes = plt.subplots(1, 2, figsize=(12.5, 4.4))
    im = _map(axes[0], grid_points, density, "solver density", norm=_norm(density, "auto"))
    cb = fig.colorbar(im, ax=axes[0], fraction=0.046)
    cb.set_label(_density_label(radius), fontsize=8)
    zmax = max(3.0, float(np.max(np.abs(z))))
    zi = axes[1].pcolormesh(bins.phi_edges, bins.z_edges, z.reshape(bins.nz, bins.nphi), shading="flat", cmap="RdBu_r",
                            norm=mcolors.TwoSlopeNorm(vcenter=0.0, vmin=-zmax, vmax=zmax))
    _map_axes(axes[1])
    axes[1].set_ylabel("")
    axes[1].set_title(f"sampler vs solver: {n} states in {bins.nbins} equal-area bins\n"
                      f"Σz² = {chi2:.1f} ({dof} dof, p = {stats.chi2.sf(chi2, dof):.2g}); least E = {expected.min():.3g}", fontsize=9)
    cz = fig.colorbar(zi, ax=axes[1], fraction=0.046)
    cz.set_label("z = (O - E)/√E", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def moment_labels(count: int) -> list[str]:
    """The labels (l, m) of the moments ⟨B_k⟩, 1 ≤ l ≤ L, in the order of
    :func:`~fokker_planck.validation.statistics.moment_features` (``count`` = (L + 1)² - 1); the sine
    part of order m is labelled (l, -m)."""
    from fokker_planck.geometry.harmonics import SpectralLayout

    L = int(round(math.sqrt(count + 1))) - 1
    if (L + 1) ** 2 - 1 != count:
        raise ValueError(f"{count} moments is not (L + 1)² - 1 for an integer L")
    l, m, part = SpectralLayout(L).arrays
    return [f"({a},{-b if p else b})" for a, b, p in zip(l[1:], m[1:], part[1:])]


def moments_figure(z: np.ndarray, *, title: str = ""):
    """The z-scores (MC - solver)/s.e. of the moments ⟨B_k⟩, labelled (l, m), with ±2 bands."""
    import matplotlib.pyplot as plt

    z = np.asarray(z, dtype=float)
    labels = moment_labels(z.size)
    fig, ax = plt.subplots(figsize=(max(7.0, 0.28 * z.size + 2), 3.6))
    k = np.arange(z.size)
    ax.axhspan(-2, 2, color="0.92", zorder=0, label="|z| < 2")
    ax.errorbar(k, z, yerr=1.0, fmt="o", ms=3, label="z ± 1")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xticks(k, labels, rotation=90, fontsize=7)
    ax.set_xlim(-0.7, z.size - 0.3)
    ax.set_xlabel("moment (l, m) of the real harmonic B_lm (m < 0: sine part)")
    ax.set_ylabel("(MC - solver) / s.e.")
    ax.set_title(title, fontsize=8)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return fig


def case_figures(out: Path, tag: str, *, problem, x, law, points, ref_exact, energies, moment_checks, convergence):
    """The so(3) figures of a case: solver coefficients ``x`` of ``problem``; sampler states
    ``points`` (n, 3) and their energies (n,) against the solver's and the exact law of h
    (``law``, ``ref_exact``: :class:`~.references.Reference` parts, or None); the first of
    ``moment_checks`` with z-scores; ``convergence`` [(lmax, error)] or empty.  The density
    figure is :func:`zscore_figure` of the states ``points`` against the solver's bin
    probabilities.  A figure whose data is missing is left out."""
    from fokker_planck.io.plotting import parameter_line, save
    import matplotlib.pyplot as plt

    figs = {}
    b = problem.basis
    subtitle = parameter_line(problem.model.describe()) if hasattr(problem.model, "describe") else ""
    if points is not None and len(points):
        fig = zscore_figure(b.points, problem.density(x), points, BinGrid(Z_BINS).probabilities(x, problem.lmax, b.radius), BinGrid(Z_BINS),
                            title=tag + (f"\n{subtitle}" if subtitle else ""), radius=b.radius)
        figs["density"] = save(fig, out / f"{tag}-density.png")
    if energies is not None and len(energies):
        fig, ax = plt.subplots(figsize=(6.5, 4))
        ax.hist(energies, bins=law.hist_edges, density=True, alpha=0.45, label=f"sampler ({len(energies)} states)")
        ctr = 0.5 * (law.hist_edges[1:] + law.hist_edges[:-1])
        ax.plot(ctr, law.hist_density, "k-", lw=1.2, label="solver")
        if ref_exact is not None and ref_exact.energy is not None:
            ax.plot(ctr, ref_exact.energy.hist_density, "r--", lw=1, label="exact law")
        ax.set_xlabel("h")
        ax.set_ylabel("probability density of h")
        ax.set_title(f"{tag}: law of the energy" + (f"\n{subtitle}" if subtitle else ""), fontsize=9)
        ax.legend(fontsize=8)
        figs["energy"] = save(fig, out / f"{tag}-energy.png")
    for chk in moment_checks:
        if "z_scores" in chk.extra:
            figs["moments"] = save(moments_figure(np.asarray(chk.extra["z_scores"]), title=chk.name), out / f"{tag}-moments.png")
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

    from fokker_planck.io.plotting import save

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
    from fokker_planck.io.plotting import plot_density_pair, save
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
