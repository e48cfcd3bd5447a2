"""The truncation error in lmax of a result, by the same result at a higher degree (docs/maths.md §9.4).

A Galerkin result q(L) of a smooth problem converges geometrically, |q(L) - q| ≈ C ρ^L.  With
L' = L + ΔL (:func:`degree_step`),

    |q(L) - q| ≤ |q(L) - q(L')| / (1 - ρ^ΔL),

so :data:`TRUNCATION_FACTOR` · |q(L) - q(L')| bounds the error of q(L) whenever ρ^ΔL ≤ ½ (the
calibration of validation/calibrate_spectra.py, docs/calibration.md, checks this).  The result
reported is q(L), with that bound as its truncation part (not q(L'), whose error would be
unknown).  :func:`compare_degrees` does this once for every caller; with ``cap`` (lmax =
"auto") it raises L until the total error is ≤ tol.
"""

from __future__ import annotations

import math
from typing import Callable, TypeVar

import numpy as np

__all__ = ["TRUNCATION_FACTOR", "degree_step", "compare_degrees", "relative_difference"]

#: the bound's factor 1/(1 - ρ^ΔL) for ρ^ΔL ≤ ½ (module docstring)
TRUNCATION_FACTOR = 2.0

R = TypeVar("R")


def degree_step(lmax: int) -> int:
    """ΔL: even (fields of one parity, such as cubic harmonics, gain degrees) and at least 4."""
    return max(4, 2 * math.ceil(lmax / 16))


def relative_difference(a, b, scale=None) -> np.ndarray:
    """|a - b| / |scale| elementwise (scale: b when not given; a zero scale gives |a - b|)."""
    a, b = np.asarray(a), np.asarray(b)
    s = np.abs(b if scale is None else np.asarray(scale))
    return np.abs(a - b) / np.where(s > 0, s, 1.0)


def compare_degrees(compute: Callable[[int], R], lmax: int, *, difference: Callable[[R, R], np.ndarray],
                    error: Callable[[R], np.ndarray], tol: float, cap: int | None = None,
                    reference: Callable[[int, R], R] | None = None):
    """(q(L), q(L'), truncation, L') for the results ``compute(L)``: ``truncation`` is
    :data:`TRUNCATION_FACTOR` · ``difference(q(L), q(L'))`` (module docstring).

    ``error(q)``: the result's own error (precision, iterations), the part a higher degree does not
    change.  With ``cap`` (lmax = "auto"), L is raised while own error + truncation > tol, up to
    ``cap``, unless the difference is within the two results' own errors (TRUNCATION_FACTOR ·
    (own(L) + own(L')) ≥ truncation) and own(L') > own(L)/2 (a higher degree does not reduce them:
    precision): first to L' and then to the
    degree that the geometric decay of the last two truncation estimates predicts.  A non-finite
    own error (a failed result) returns (q(L), q(L), inf, L) without computing q(L').
    ``reference(L', q(L))``: q(L') as the comparison needs it (e.g. only the eigenvalues nearest
    q(L)'s), cheaper than ``compute(L')``; a degree that becomes L is computed in full.
    """
    cache: dict[int, R] = {}
    refs: dict[int, R] = {}

    def at(L: int) -> R:
        if L not in cache:
            cache[L] = compute(L)
        return cache[L]

    L, history = int(lmax), []
    while True:
        Lf = L + degree_step(L)
        q = at(L)
        own = np.asarray(error(q), dtype=float)
        if not np.all(np.isfinite(own)):  # a failed result: no reference degree can say more
            return q, q, np.full(own.shape, math.inf), L
        if reference is None or Lf in cache:
            qf = at(Lf)
        else:
            qf = refs[Lf] = refs[Lf] if Lf in refs else reference(Lf, q)
        trunc = TRUNCATION_FACTOR * np.asarray(difference(q, qf), dtype=float)
        worst = float(np.max(own + trunc, initial=0.0))
        own_f = np.asarray(error(qf), dtype=float)
        # futile: the difference is within the own errors and the higher degree did not reduce them (precision,
        # not an under-resolved part of the own error, such as a slow block's consistency check)
        futile = (trunc <= TRUNCATION_FACTOR * (own + own_f)) & (own_f > 0.5 * own)
        if cap is None or not worst > tol or Lf >= cap or np.all(futile):
            return q, qf, trunc, Lf
        history.append((L, float(np.max(trunc, initial=0.0))))
        nxt = Lf
        if len(history) >= 2:
            (L0, t0), (L1, t1) = history[-2:]
            if 0 < t1 < t0:  # geometric decay: the degree where the estimate meets tol/2, +ΔL margin
                rate = math.log(t1 / t0) / (L1 - L0)
                nxt = min(2 * L, max(Lf, L1 + math.ceil(math.log(0.5 * tol / t1) / rate) + degree_step(L1)))
        L = min(nxt, max(Lf, cap - degree_step(cap)))
