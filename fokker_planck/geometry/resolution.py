"""Is a spectral result resolved?  The tail of its coefficients and the sign of its density.

A smooth field on the sphere has degree norms ‖x_l‖ = (Σ_m x_lm²)^{1/2} that decay
geometrically (faster, for entire functions); the truncation error of a Galerkin
solution at degree L is then of the size of its last few degree norms.  The
*spectral tail* of coefficients x of degree ≤ L is

    tail(x) = (Σ_{L-3 ≤ l ≤ L} ‖x_l‖²)^{1/2} / ‖x‖,

four degrees, so that fields with gaps in their degrees are measured too: only even (or
only odd) degrees, and cubic symmetry, whose harmonics skip degrees 1, 2, 3, 5, 7 and 11.
A result is resolved at tolerance ``tol`` when tail ≤ tol and, for a density, when it
is not negative beyond that tolerance: min P ≥ -tol · max P on the grid.

The degree needed for a tolerance is predicted from the geometric decay of the degree
norms (a least-squares fit of log ‖x_l‖ over the upper half of the degrees):
:func:`predict_lmax`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fokker_planck.geometry.harmonics import SpectralLayout

__all__ = ["Resolution", "degree_norms", "spectral_tail", "check_resolution", "predict_lmax", "TAIL_DEGREES"]

#: how many of the highest degrees make the tail
TAIL_DEGREES = 4


@dataclass(frozen=True)
class Resolution:
    """The resolution check of one coefficient vector.

    ``tail``: the spectral tail (module docstring); ``min_over_max``: min P / max P on the
    grid (None for a field that is not a density); ``resolved``: both within ``tolerance``.
    """

    lmax: int
    tail: float
    min_over_max: float | None
    tolerance: float
    resolved: bool
    message: str

    def as_dict(self) -> dict:
        return {"lmax": self.lmax, "tail": self.tail, "min_over_max": self.min_over_max, "tolerance": self.tolerance,
                "resolved": self.resolved, "message": self.message}


def degree_norms(x: np.ndarray, lmax: int) -> np.ndarray:
    """‖x_l‖ for l = 0 … lmax, shape (lmax + 1,); x real (size,) or complex (size,)."""
    l, _, _ = SpectralLayout(lmax).arrays
    return np.sqrt(np.bincount(l, weights=np.abs(np.asarray(x)) ** 2, minlength=lmax + 1))


def spectral_tail(x: np.ndarray, lmax: int) -> float:
    """(Σ of the top :data:`TAIL_DEGREES` degree norms²)^{1/2} / ‖x‖ (0 for x = 0)."""
    d = degree_norms(x, lmax)
    total = math.sqrt(float((d**2).sum()))
    if total == 0:
        return 0.0
    return math.sqrt(float((d[-TAIL_DEGREES:] ** 2).sum())) / total


def check_resolution(x: np.ndarray, lmax: int, *, tol: float, density_grid: np.ndarray | None = None, what: str = "result") -> Resolution:
    """Check the tail of ``x`` and, when grid values of a density are given, its sign."""
    tail = spectral_tail(x, lmax)
    mom = None
    problems = []
    if not math.isfinite(tail):
        problems.append("non-finite coefficients")
    elif tail > tol:
        problems.append(f"spectral tail {tail:.2g} > {tol:.2g} (the top {TAIL_DEGREES} degrees still carry that share of the norm)")
    if density_grid is not None:
        density_grid = np.asarray(density_grid)
        pmax = float(density_grid.max())
        mom = float(density_grid.min()) / pmax if pmax > 0 else -math.inf
        if not mom >= -tol:
            neg = "" if pmax <= 0 else f" (min P / max P = {mom:.2g} < -{tol:.2g})"
            problems.append("negative density beyond the tolerance" + neg)
    ok = not problems
    msg = (f"{what} resolved at lmax {lmax}: tail {tail:.2g} <= {tol:.2g}" if ok
           else f"{what} under-resolved at lmax {lmax}: " + "; ".join(problems) + "; raise lmax or use lmax = \"auto\"")
    return Resolution(lmax=int(lmax), tail=tail, min_over_max=mom, tolerance=float(tol), resolved=ok, message=msg)


def predict_lmax(x: np.ndarray, lmax: int, *, tol: float, margin: int = 4) -> int | None:
    """The degree at which the tail of ``x`` would fall below ``tol``, from its geometric decay.

    Fits log ‖x_l‖ (l in the upper half, zero norms dropped) by a line; returns None when
    the norms do not decay (no prediction possible), else lmax when already resolved.
    """
    d = degree_norms(x, lmax)
    total = float(np.sqrt(np.sum(d**2)))
    if total == 0 or spectral_tail(x, lmax) <= tol:
        return lmax
    ls = np.arange(lmax + 1)
    keep = (ls >= lmax // 2) & (d > 1e-300)
    if keep.sum() < 3:
        return None
    slope, icpt = np.polyfit(ls[keep], np.log(d[keep] / total), 1)
    if not slope < 0:
        return None
    need = (math.log(tol) - icpt) / slope
    return int(max(lmax + 1, math.ceil(need) + margin))
