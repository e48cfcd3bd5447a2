"""Figures: densities on the sphere and observables against time (matplotlib, Agg backend).

Every figure is built by a ``*_figure`` function that returns the matplotlib Figure (so a
test or a notebook can inspect its axes) and written by :func:`save`, in one or more formats
(``png``, ``pdf``, ``svg``).  :func:`solution_figures` makes the figures of a ``solve``
directory from its files: ``solve`` and ``plot`` both call it on what ``solve`` wrote, so the
two commands draw the same figures.

Densities P are per unit area of S²_c (∫ P dA = 1, dA = c² dΩ; unit 1/c², the uniform law is
1/(4πc²)).  The equal-area map shows longitude φ ∈ [0, 2π] against cos ϑ = Π₃/c ∈ [-1, 1]:
the cells are bounded by the midpoints between the grid's nodes and by the poles cos ϑ = ±1
and φ = 0, 2π, so the map covers the whole sphere and each cell shows the value of its node.
The 3-D views draw the same cells on the sphere (the pole caps included: no hole at the poles).

Colour scale: ``scale="auto"`` (the default) is logarithmic when the density is positive and
max P / min P > :data:`LOG_SCALE_RATIO` (a peaked law, whose low values a linear scale shows
as one colour), else linear; ``"log"`` and ``"linear"`` force one.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.colors as mcolors  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = [
    "plot_density", "plot_observables", "plot_density_pair", "plot_sphere_pair", "save", "density_figure", "observables_figure",
    "parameter_line", "solution_figures", "figure_paths", "FORMATS", "LOG_SCALE_RATIO",
]

#: the file formats :func:`save` writes
FORMATS = ("png", "pdf", "svg")
#: ``scale="auto"`` is logarithmic above this ratio max P / min P
LOG_SCALE_RATIO = 1e3
#: the unit of a density per unit area of S²_c
DENSITY_UNIT = "1/c²"


def figure_paths(path: Path, formats: Sequence[str] = ("png",)) -> list[Path]:
    """The files :func:`save` writes for ``path`` in ``formats``: its suffix replaced by each."""
    path = Path(path)
    return [path.with_suffix("." + f) for f in _formats(formats)]


def _formats(formats) -> tuple[str, ...]:
    if isinstance(formats, str):
        formats = [f.strip() for f in formats.split(",") if f.strip()]
    out = tuple(dict.fromkeys(str(f).lower().lstrip(".") for f in formats))
    bad = [f for f in out if f not in FORMATS]
    if bad or not out:
        from fokker_planck.errors import InvalidParameterError

        raise InvalidParameterError(f"figure formats must be among {', '.join(FORMATS)}, got {', '.join(bad) if bad else 'none'}")
    return out


def save(fig, path: Path, *, formats: Sequence[str] = ("png",)) -> Path:
    """Write a figure atomically in each of ``formats`` (a reader never sees half a file; a
    failed write leaves no temporary) and close it; returns the file of the first format."""
    written = []
    try:
        for target in figure_paths(path, formats):
            tmp = target.with_name("." + target.name + ".tmp" + target.suffix)
            try:
                fig.savefig(tmp, dpi=110, bbox_inches="tight")
                tmp.replace(target)
            except BaseException:
                tmp.unlink(missing_ok=True)
                raise
            written.append(target)
    finally:
        plt.close(fig)
    return written[0]


# -- the case in one line ---------------------------------------------------------------------
def _num(v) -> str:
    return f"{float(v):.4g}"


def _vec(v) -> str:
    return "(" + ", ".join(_num(a) for a in v) + ")"


def _noise_text(vectors) -> str:
    V = np.asarray(vectors, dtype=float)
    if V.ndim == 2 and V.shape[0] == V.shape[1] and np.allclose(V, V[0, 0] * np.eye(V.shape[0])):
        return f"σ = {_num(V[0, 0])} (isotropic)"
    if V.ndim == 2 and V.shape[0] <= 2:
        return "σ_i = " + ", ".join(_vec(v) for v in V)
    return f"{V.shape[0]} noise vectors"


def _hamiltonian_text(h: dict) -> str:
    if h.get("kind") != "quadratic":
        return f"h: {h.get('kind', '?')}"
    A, b = np.asarray(h["matrix"], dtype=float), np.asarray(h["field"], dtype=float)
    diag = np.allclose(A, np.diag(np.diag(A)))
    if diag and np.all(np.diag(A) > 0) and not np.any(b):
        return "I = " + _vec(1.0 / np.diag(A))
    a = ("A = diag" + _vec(np.diag(A))) if diag else ("A = " + "[" + "; ".join(" ".join(_num(x) for x in row) for row in A) + "]")
    return a + ("" if not np.any(b) else ", b = " + _vec(b))


def parameter_line(system: dict) -> str:
    """A compact one-line description of a system from its ``describe()`` dict: the
    Hamiltonian (I, or A and b), the noise (σ or the noise vectors), θ and the dissipation
    form, and the radius c (heavy top: I, χ, mg, σ, θ; S² × S²: the quadratic form, σ, θ, radii)."""
    if not isinstance(system, dict):
        return ""
    if system.get("kind") == "heavy-top":
        parts = [f"heavy top: I = {_vec(system['inertia'])}", f"χ = {_vec(system['chi'])}", f"mg = {_num(system['mg'])}",
                 _noise_text(system["sigma"])]
        if np.any(np.asarray(system.get("eta", 0.0))):
            parts.append("η ≠ 0")
        parts.append(f"θ = {_num(system['theta'])}")
        return ", ".join(parts)
    parts = []
    if "hamiltonian" in system:
        parts.append(_hamiltonian_text(system["hamiltonian"]))
    if "noise" in system and "vectors" in system["noise"]:
        parts.append(_noise_text(system["noise"]["vectors"]))
    diss = system.get("dissipation") or {}
    if "theta" in diss:
        parts.append(f"θ = {_num(diss['theta'])}" + (f" ({diss['form']})" if diss.get("form") else ""))
    if "radius" in system:
        parts.append(f"c = {_num(system['radius'])}")
    elif "radii" in system:
        parts.append("radii " + _vec(system["radii"]))
    return ", ".join(parts)


# -- densities on the sphere ------------------------------------------------------------------
def _cells(points: np.ndarray):
    """Cell edges of a (nlat, nphi) grid of nodes on a sphere: cos ϑ edges (nlat + 1,) from
    -1 to 1 (midpoints between the rows' heights), φ edges (nphi + 2,) from 0 to 2π (midpoints
    between the columns' longitudes, the first column split at φ = 0 = 2π), and the column
    order ``cols`` (nphi + 1,) of the values in those cells."""
    r = np.linalg.norm(points, axis=-1)
    ct = (points[..., 2] / r).mean(axis=1)
    phi = np.mod(np.arctan2(points[..., 1], points[..., 0]), 2 * np.pi)[ct.size // 2]
    rows = np.argsort(ct)
    ct = ct[rows]
    z_edges = np.concatenate([[-1.0], 0.5 * (ct[1:] + ct[:-1]), [1.0]])
    cols = np.argsort(phi)
    ph = phi[cols]
    ext = np.concatenate([[ph[-1] - 2 * np.pi], ph, [ph[0] + 2 * np.pi]])
    mids = 0.5 * (ext[1:] + ext[:-1])  # column k's cell is [mids[k], mids[k + 1]]
    if mids[0] <= 0:  # the first column's cell straddles φ = 0: its two halves at both ends
        phi_edges = np.concatenate([[0.0], mids[1:], [2 * np.pi]])
        cols = np.concatenate([cols, cols[:1]])
    else:  # the last column's cell straddles φ = 2π
        phi_edges = np.concatenate([[0.0], mids[:-1], [2 * np.pi]])
        cols = np.concatenate([cols[-1:], cols])
    return rows, cols, z_edges, phi_edges


def _norm(values, scale: str, vmin=None, vmax=None):
    """The colour normalisation of ``values`` for ``scale`` ("auto", "log", "linear")."""
    v = np.asarray(values, dtype=float)
    finite = v[np.isfinite(v)]
    lo = float(finite.min()) if vmin is None else vmin
    hi = float(finite.max()) if vmax is None else vmax
    if scale not in ("auto", "log", "linear"):
        from fokker_planck.errors import InvalidParameterError

        raise InvalidParameterError(f"scale must be 'auto', 'log' or 'linear', got {scale!r}")
    log = scale == "log" or (scale == "auto" and lo > 0 and hi / lo > LOG_SCALE_RATIO)
    if log:
        positive = finite[finite > 0]
        lo = max(lo, float(positive.min()) if positive.size else hi * 1e-12, hi * 1e-12)  # spectral ripples ≤ 0: clipped
        return mcolors.LogNorm(vmin=lo, vmax=hi)
    return mcolors.Normalize(vmin=lo, vmax=hi)


def _map(ax, points, values, title="", vmin=None, vmax=None, *, norm=None, cmap="viridis", coordinate="Π₃/c"):
    """Equal-area cylindrical map: longitude φ against cos ϑ, the whole sphere (module docstring)."""
    rows, cols, z_edges, phi_edges = _cells(points)
    v = np.asarray(values)[rows][:, cols]
    if norm is None:
        norm = mcolors.Normalize(vmin=float(np.nanmin(v)) if vmin is None else vmin, vmax=float(np.nanmax(v)) if vmax is None else vmax)
    im = ax.pcolormesh(phi_edges, z_edges, v, shading="flat", cmap=cmap, norm=norm, rasterized=True)
    _map_axes(ax, coordinate)
    if title:
        ax.set_title(title, fontsize=10)
    return im


def _map_axes(ax, coordinate="Π₃/c"):
    ax.set_xlim(0, 2 * np.pi)
    ax.set_ylim(-1, 1)
    ax.set_xticks(np.linspace(0, 2 * np.pi, 5), ["0", "π/2", "π", "3π/2", "2π"])
    ax.set_xlabel("longitude φ")
    ax.set_ylabel(f"cos ϑ = {coordinate}")


def _sphere(ax, points, values, title, elev, azim, norm, cmap="viridis"):
    """The cells of :func:`_map` drawn on the unit sphere, seen from (elev, azim)."""
    rows, cols, z_edges, phi_edges = _cells(points)
    v = np.asarray(values)[rows][:, cols]
    Z, PH = np.meshgrid(z_edges, phi_edges, indexing="ij")
    S = np.sqrt(np.clip(1 - Z * Z, 0, None))
    X, Y = S * np.cos(PH), S * np.sin(PH)
    colours = np.zeros(Z.shape + (4,))
    colours[:-1, :-1] = plt.get_cmap(cmap)(norm(v))  # face (i, j) takes the colour at its first vertex
    ax.plot_surface(X, Y, Z, facecolors=colours, rstride=1, cstride=1, linewidth=0, antialiased=False, shade=False)
    ax.view_init(elev=elev, azim=azim)
    ax.set_box_aspect((1, 1, 1), zoom=1.35)
    ax.set_axis_off()
    ax.text2D(0.5, 1.0, title, transform=ax.transAxes, ha="center", va="bottom", fontsize=9)  # above the sphere, not over it


def _density_label(radius) -> str:
    c = "" if radius is None else f", c = {_num(radius)}"
    return f"P [{DENSITY_UNIT}{c}]\nprobability per unit area of S²_c"


def density_figure(points: np.ndarray, density: np.ndarray, *, title: str = "density", subtitle: str = "", radius: float | None = None,
                   scale: str = "auto"):
    """The Figure of a density (nlat, nphi) on the grid ``points`` (nlat, nphi, 3): the
    equal-area map with its labelled colour bar and three 3-D views on the same scale."""
    radius = float(np.linalg.norm(points, axis=-1).mean()) if radius is None else radius
    norm = _norm(density, scale)
    fig = plt.figure(figsize=(14, 4.6))
    ax = fig.add_axes([0.05, 0.14, 0.25, 0.7])
    im = _map(ax, points, density, norm=norm)
    cb = fig.colorbar(im, ax=ax, fraction=0.06, pad=0.03)
    cb.set_label(_density_label(radius) + (" (log scale)" if isinstance(norm, mcolors.LogNorm) else ""), fontsize=9)
    for k, (elev, azim, name) in enumerate(((20, 30, "seen from (1, 1, 0.4)"), (20, 210, "seen from (-1, -1, 0.4)"), (88, 0, "seen from +Π₃ (above)"))):
        _sphere(fig.add_axes([0.38 + 0.21 * k, 0.08, 0.2, 0.74], projection="3d"), points, density, name, elev, azim, norm)
    fig.suptitle(title + ("\n" + subtitle if subtitle else ""), fontsize=11, y=0.99)
    return fig


def plot_density(points: np.ndarray, density: np.ndarray, path: Path, *, title: str = "density", subtitle: str = "", radius: float | None = None,
                 scale: str = "auto", formats: Sequence[str] = ("png",)) -> Path:
    """Write :func:`density_figure` to ``path`` (in ``formats``); returns the first file."""
    return save(density_figure(points, density, title=title, subtitle=subtitle, radius=radius, scale=scale), path, formats=formats)


def density_pair_figure(points, left, right, *, titles=("solver", "sampler"), title: str = "", scale: str = "linear"):
    """Two densities side by side on one colour scale (e.g. the solver's and an estimate)."""
    norm = _norm(np.concatenate([np.ravel(left), np.ravel(right)]), scale)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, vals, t in zip(axes, (left, right), titles):
        im = _map(ax, points, vals, t, norm=norm)
    axes[1].set_ylabel("")
    cb = fig.colorbar(im, ax=axes, fraction=0.03)
    cb.set_label(_density_label(None), fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def plot_density_pair(points, left, right, path: Path, *, titles=("solver", "sampler"), title: str = "", formats: Sequence[str] = ("png",)) -> Path:
    """Write :func:`density_pair_figure` to ``path``; returns the first file."""
    return save(density_pair_figure(points, left, right, titles=titles, title=title), path, formats=formats)


# -- observables against time -------------------------------------------------------------------
def _decay_line(ax, t, y, rate, label):
    """C e^{rate t} through the geometric middle of the positive part of the curve y(t)."""
    ok = np.isfinite(y) & (y > 0) & (t > 0)
    if rate is None or not np.any(ok) or not rate < 0:
        return
    tt, yy = t[ok], y[ok]
    i = int(np.argmin(np.abs(np.log(yy) - 0.5 * (np.log(yy.max()) + np.log(yy.min())))))
    C = yy[i] * math.exp(-rate * tt[i])
    ax.semilogy(t, C * np.exp(rate * t), "k--", lw=0.9, label=label)
    ax.set_ylim(max(yy.min() * 0.3, 1e-300), yy.max() * 3)
    ax.legend(fontsize=8)


def observables_figure(history: dict, *, title: str = "", subtitle: str = "", exact_mean_energy: float | None = None,
                       slowest_eigenvalue: float | None = None):
    """The Figure of the observables of an evolution against t: the residual ‖∂P/∂t‖, ⟨h⟩
    (with the exact ⟨h⟩ of the invariant law when known), min P, and the distance to the
    steady state and the error against the exact law; ``slowest_eigenvalue`` Re λ₁ < 0 adds
    the decay C e^{Re λ₁ t} to the residual and distance panels."""
    t = np.asarray(history["time"], dtype=float)
    fig, axes = plt.subplots(2, 2, figsize=(10.5, 7), sharex=True)
    rate = None if slowest_eigenvalue is None else float(slowest_eigenvalue)
    decay = None if rate is None else f"C e^(Re λ₁ t), Re λ₁ = {rate:.4g}"
    ax = axes[0, 0]
    res = np.asarray(history["residual"], dtype=float)
    ax.semilogy(t, np.maximum(res, 1e-300), label="‖∂P/∂t‖")
    ax.set_ylabel("‖∂P/∂t‖ (L² on S²_c)")
    ax.set_title("residual", fontsize=10)
    _decay_line(ax, t, res, rate, decay)
    ax = axes[0, 1]
    ax.plot(t, history["mean_energy"], label="⟨h⟩(t)")
    if exact_mean_energy is not None:
        ax.axhline(exact_mean_energy, color="r", ls="--", lw=1, label=f"exact ⟨h⟩ of the invariant law = {exact_mean_energy:.6g}")
    ax.set_ylabel("⟨h⟩")
    ax.set_title("mean energy", fontsize=10)
    ax.legend(fontsize=8)
    ax = axes[1, 0]
    ax.plot(t, history["min_density"])
    ax.set_ylabel(f"min P [{DENSITY_UNIT}]")
    ax.set_title("least density (negative: spectral ripples)", fontsize=10)
    ax = axes[1, 1]
    drawn = False
    for key, lab in (("distance_to_steady_state", "‖P - P_steady‖ / ‖P_steady‖ (L²)"), ("error_vs_exact", "max |P - P∞| / max P∞ (exact law)")):
        if key in history:
            y = np.asarray(history[key], dtype=float)
            if np.any(np.isfinite(y) & (y > 0)):
                ax.semilogy(t, np.where(y > 0, y, np.nan), label=lab)
                drawn = True
    if drawn:
        y = np.asarray(history.get("distance_to_steady_state", history.get("error_vs_exact")), dtype=float)
        _decay_line(ax, t, y, rate, decay)
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no steady state or exact invariant law to compare with", ha="center", va="center", transform=ax.transAxes)
    ax.set_ylabel("relative distance")
    ax.set_title("distance to the steady state", fontsize=10)
    for a in axes[1]:
        a.set_xlabel("t")
    if title or subtitle:
        fig.suptitle(title + ("\n" + subtitle if subtitle else ""), fontsize=11)
    fig.tight_layout()
    return fig


def plot_observables(history: dict, path: Path, *, title: str = "", subtitle: str = "", exact_mean_energy: float | None = None,
                     slowest_eigenvalue: float | None = None, formats: Sequence[str] = ("png",)) -> Path:
    """Write :func:`observables_figure` to ``path`` (in ``formats``); returns the first file."""
    return save(observables_figure(history, title=title, subtitle=subtitle, exact_mean_energy=exact_mean_energy, slowest_eigenvalue=slowest_eigenvalue),
                path, formats=formats)


# -- the figures of a solve directory -----------------------------------------------------------
def solution_figures(directory: Path, *, densities: Sequence[tuple], history: dict | None, summary: dict | None,
                     formats: Sequence[str] = ("png",), scale: str = "auto") -> list[Path]:
    """The figures of a ``solve`` directory from what its files hold, so that ``solve`` and
    ``plot`` draw the same: ``densities`` [(points (nlat, nphi, 3), density (nlat, nphi),
    path, time)], read from solution.npz and snapshots/*.npz; ``history`` the columns of
    observables.csv (None: no evolution); ``summary`` summary.json (case name, system, the
    reference values ``reference.exact_mean_energy`` and ``reference.slowest_eigenvalue``).
    Returns every file written."""
    summary = summary or {}
    name = summary.get("case", Path(directory).name)
    subtitle = parameter_line(summary.get("system") or {})
    ref = summary.get("reference") or {}
    made: list[Path] = []
    for points, density, path, t in densities:
        when = "steady state" if t is None or not math.isfinite(t) else f"t = {t:g}"
        radius = float(summary.get("system", {}).get("radius", np.linalg.norm(points, axis=-1).mean()))
        plot_density(points, density, path, title=f"{name}: density at {when}", subtitle=subtitle, radius=radius, scale=scale, formats=formats)
        made += figure_paths(path, formats)
    if history is not None and np.asarray(history["time"]).size > 1:
        path = Path(directory) / "observables.png"
        plot_observables(history, path, title=f"{name}: observables against time", subtitle=subtitle,
                         exact_mean_energy=ref.get("exact_mean_energy"), slowest_eigenvalue=ref.get("slowest_eigenvalue"), formats=formats)
        made += figure_paths(path, formats)
    return made


# -- S² × S² --------------------------------------------------------------------------------------
def sphere_pair_figure(marginals, u: np.ndarray, f_u: np.ndarray, *, title: str = "", scale: str = "auto"):
    """An S² × S² density: its marginals on S²_{r₊} and S²_{r₋} (maps, each with its colour bar,
    on the colour ``scale`` of the module docstring) and the law f(u) of the correlation
    u = n₊·n₋ (uniform law: 1/2, dashed)."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4))
    for ax, (points, dens), name in zip(axes[:2], marginals, ("Π₊", "Π₋")):
        norm = _norm(dens, scale)
        im = _map(ax, points, dens, f"marginal on S²({name})", norm=norm, coordinate=f"{name}₃/r")
        cb = fig.colorbar(im, ax=ax, fraction=0.046)
        cb.set_label("marginal density per unit area [1/r²]" + (" (log scale)" if isinstance(norm, mcolors.LogNorm) else ""), fontsize=8)
    ax = axes[2]
    ax.plot(u, f_u, label="f(u)")
    ax.axhline(0.5, ls="--", color="0.5", label="uniform law (1/2)")
    ax.set_xlabel("u = n₊·n₋")
    ax.set_ylabel("density of u")
    ax.set_title("correlation of the two spheres", fontsize=10)
    ax.legend()
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_sphere_pair(marginals, u: np.ndarray, f_u: np.ndarray, path: Path, *, title: str = "", formats: Sequence[str] = ("png",),
                     scale: str = "auto") -> Path:
    """Write :func:`sphere_pair_figure` to ``path`` in each of ``formats``; returns the first file."""
    return save(sphere_pair_figure(marginals, u, f_u, title=title, scale=scale), path, formats=formats)
