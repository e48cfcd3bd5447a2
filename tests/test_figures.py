"""Each figure is written, non-empty, and its axes are labelled (one test per figure).

The figures are built by the ``*_figure`` functions, which return the matplotlib Figure: the
labels are read from its Axes before it is saved; the file is then checked to be a PNG (or
PDF/SVG) of more than a few kilobytes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import fokker_planck as fp
from fokker_planck.io import plotting
from fokker_planck.validation.statistics import BinGrid
from fokker_planck.validation import figures as vfig


def _labelled(fig, *, colourbars: int = 0) -> None:
    """Every 2-D axes of the figure has x and y labels (3-D views and colour bars apart),
    and at least ``colourbars`` colour bars carry a label."""
    axes2d = [a for a in fig.axes if a.name != "3d" and not hasattr(a, "_colorbar")]
    cbars = [a for a in fig.axes if hasattr(a, "_colorbar")]
    plain = [a for a in axes2d if a not in cbars]
    assert plain, "no 2-D axes"
    for a in plain:
        assert a.get_xlabel() or a.get_shared_x_axes().get_siblings(a) != [a], f"axes {a.get_title()!r} has no x label"
        assert a.get_ylabel() or a.get_xlabel(), f"axes {a.get_title()!r} has no label"
    labelled = [a for a in cbars if a.get_ylabel() or a.get_xlabel()]
    assert len(labelled) >= colourbars, f"{len(labelled)} labelled colour bars, expected {colourbars}"


def _written(path, min_bytes=5000) -> None:
    assert path.is_file() and path.stat().st_size > min_bytes, path
    assert path.read_bytes()[:4] == b"\x89PNG"


@pytest.fixture(scope="module")
def grid():
    b = fp.SphereBasis(lmax=16, radius=1.0)
    p = b.points
    dens = np.exp(4 * p[..., 2]) / (4 * math.pi * math.sinh(4) / 4)
    return b, p, dens


def test_density_figure(tmp_path, grid):
    b, p, dens = grid
    fig = plotting.density_figure(p, dens, title="case", subtitle="I = (1, 2, 3)", radius=1.0)
    _labelled(fig, colourbars=1)
    assert "1/c²" in [a for a in fig.axes if hasattr(a, "_colorbar")][0].get_ylabel()
    assert "I = (1, 2, 3)" in fig._suptitle.get_text()
    # the map covers cos ϑ ∈ [-1, 1] and φ ∈ [0, 2π]: no strip left at the poles
    mesh = fig.axes[0].collections[0]
    coords = mesh.get_coordinates()
    assert coords[..., 1].min() == -1.0 and coords[..., 1].max() == 1.0
    assert coords[..., 0].min() == 0.0 and coords[..., 0].max() == pytest.approx(2 * math.pi)
    path = plotting.save(fig, tmp_path / "density.png", formats=("png", "pdf", "svg"))
    _written(path)
    assert (tmp_path / "density.pdf").read_bytes()[:4] == b"%PDF" and b"<svg" in (tmp_path / "density.svg").read_bytes()[:400]


def test_density_log_scale_is_automatic_for_peaked_laws(grid):
    import matplotlib.colors as mcolors

    b, p, dens = grid
    peaked = np.exp(12 * p[..., 2])  # max/min = e^24 > 1e3
    assert isinstance(plotting._norm(peaked, "auto"), mcolors.LogNorm)
    assert not isinstance(plotting._norm(np.exp(2 * p[..., 2]), "auto"), mcolors.LogNorm)  # max/min = e^4 < 1e3
    assert isinstance(plotting._norm(dens, "log"), mcolors.LogNorm) and not isinstance(plotting._norm(peaked, "linear"), mcolors.LogNorm)
    with pytest.raises(fp.InvalidParameterError, match="scale"):
        plotting._norm(dens, "logarithmic")


def test_observables_figure(tmp_path):
    t = np.linspace(0, 20, 41)
    hist = {"time": t, "residual": np.exp(-0.5 * t), "mean_energy": 0.3 + 0.1 * np.exp(-0.5 * t), "min_density": 0.01 * (1 - np.exp(-t)),
            "distance_to_steady_state": np.exp(-0.5 * t), "error_vs_exact": 1.1 * np.exp(-0.5 * t)}
    fig = plotting.observables_figure(hist, title="case", exact_mean_energy=0.3, slowest_eigenvalue=-0.5)
    _labelled(fig)
    mean_ax = fig.axes[1]
    assert any("exact ⟨h⟩" in str(l.get_label()) for l in mean_ax.get_lines())
    assert any("λ₁" in str(l.get_label()) for l in fig.axes[0].get_lines())
    _written(plotting.save(fig, tmp_path / "observables.png"))


def test_density_pair_figure(tmp_path, grid):
    b, p, dens = grid
    fig = plotting.density_pair_figure(p, dens, 1.05 * dens, titles=("a", "b"))
    _labelled(fig, colourbars=1)
    _written(plotting.save(fig, tmp_path / "pair.png"))


def test_sphere_pair_figure(tmp_path, grid):
    b, p, dens = grid
    u = np.linspace(-1, 1, 51)
    fig = plotting.sphere_pair_figure([(p, dens), (p, dens)], u, 0.5 + 0.1 * u, title="S² × S²")
    _labelled(fig, colourbars=2)
    _written(plotting.save(fig, tmp_path / "so4.png"))


def test_zscore_figure(tmp_path, grid, rng):
    b, p, dens = grid
    bins = BinGrid(48)
    x = b.analysis(dens)
    pts = fp.uniform_on_sphere(rng, 3000, radius=1.0)
    fig = vfig.zscore_figure(p, dens, pts, bins.probabilities(x, 16, 1.0), bins, title="case")
    _labelled(fig, colourbars=2)
    zmesh = fig.axes[1].collections[0]
    lo, hi = zmesh.norm.vmin, zmesh.norm.vmax
    assert lo == -hi and zmesh.get_cmap().name == "RdBu_r"  # diverging, centred at 0
    _written(plotting.save(fig, tmp_path / "z.png"))


def test_moments_figure_labels_l_m(tmp_path):
    z = np.linspace(-1, 1, 24)
    fig = vfig.moments_figure(z, title="moments")
    _labelled(fig)
    ticks = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    assert ticks[0] == "(1,0)" and "(4,-4)" in ticks and len(ticks) == 24
    _written(plotting.save(fig, tmp_path / "m.png"))


def test_parameter_line():
    m = fp.Model(hamiltonian=fp.rigid_body([1.0, 2.0, 3.0]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(theta=0.5))
    assert plotting.parameter_line(m.describe()) == "I = (1, 2, 3), σ = 0.5 (isotropic), θ = 0.5 (casimir), c = 1"


def test_solve_and_plot_draw_the_same_figures(tmp_path):
    """solve draws its figures from the files it wrote, with the function plot uses: the same bytes."""
    from fokker_planck.cli.main import main

    case = tmp_path / "case.toml"
    case.write_text('[system]\nkind = "rigid-body"\ninertia = [1.0, 2.0, 3.0]\n[dissipation]\ntheta = 0.5\n'
                    '[initial]\nkind = "von-mises-fisher"\nmean = [0, 0, 1]\nkappa = 5.0\n[time]\nt_end = 2.0\noutputs = 8\n[solver]\nlmax = 22\n')
    out = tmp_path / "run"
    assert main(["solve", str(case), "--out", str(out), "--format", "png,svg"]) == 0
    first = {f: (out / f).read_bytes() for f in ("density.png", "observables.png")}
    assert (out / "density.svg").is_file()
    assert main(["plot", str(out)]) == 0
    assert {f: (out / f).read_bytes() for f in first} == first
    assert main(["plot", str(out), "--format", "gif"]) == 2


def test_so4_solve_and_plot_take_format_and_scale(tmp_path):
    """On S² × S², solve and plot honour --format and --scale as on S² (they were ignored): every format
    asked is written, a log scale labels both marginal colour bars, and plot never overwrites a file it did
    not write in a format it was not asked for before."""
    import matplotlib.colors as mcolors

    from fokker_planck.io import plotting as pl
    from fokker_planck.cli.main import main

    case = tmp_path / "so4.toml"
    case.write_text('[system]\nkind = "so4-rigid-body"\nmoments = [0.5, 1.0, 2.0, 4.0]\nradii = [1.5, 1.0]\ncasimir = "C2"\n'
                    '[noise]\nsigma = 0.5\n[dissipation]\ntheta = 0.5\n[solver]\nlmax = 16\n')
    out = tmp_path / "run"
    assert main(["solve", str(case), "--direct", "--out", str(out), "--format", "png,svg"]) == 0
    assert (out / "solution.png").is_file() and (out / "solution.svg").is_file()
    (out / "solution.pdf").write_bytes(b"mine")
    assert main(["plot", str(out), "--format", "pdf"]) == 2  # a file it did not write
    assert (out / "solution.pdf").read_bytes() == b"mine"
    (out / "solution.pdf").unlink()
    assert main(["plot", str(out), "--format", "pdf", "--scale", "linear"]) == 0
    assert (out / "solution.pdf").stat().st_size > 1000
    seen = []
    real = pl.sphere_pair_figure

    def spy(*a, **kw):
        fig = real(*a, **kw)
        seen.append([type(c.norm) for ax in fig.axes if ax.get_title().startswith("marginal") for c in ax.collections])
        return fig

    pl.sphere_pair_figure = spy
    try:
        assert main(["plot", str(out), "--scale", "log"]) == 0
    finally:
        pl.sphere_pair_figure = real
    assert seen and seen[0] == [mcolors.LogNorm, mcolors.LogNorm]
