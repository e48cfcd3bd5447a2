"""Quadrature on S²_c: the Gauss product rule and an adaptive cube-sphere cubature."""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Callable

import numpy as np

from fokker_planck.errors import SolverError

__all__ = ["sphere_quadrature", "adaptive_sphere_cubature"]


@lru_cache(maxsize=32)
def _unit_quadrature(n: int) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(n)
    phi = 2.0 * np.pi * np.arange(2 * n) / (2 * n)
    st = np.sqrt(1.0 - x**2)
    pts = np.stack(
        [np.outer(st, np.cos(phi)), np.outer(st, np.sin(phi)), np.outer(x, np.ones_like(phi))], axis=-1
    ).reshape(-1, 3)
    wts = np.outer(w, np.full(2 * n, np.pi / n)).ravel()
    return pts, wts


def sphere_quadrature(*, n: int, radius: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre (n) × trapezoid (2n) rule on S²_c: points (2n², 3), area weights (2n²,).

    Exact for spherical polynomials of degree ≤ 2n - 1.
    """
    pts, wts = _unit_quadrature(int(n))
    return radius * pts, radius**2 * wts


#: Gauss–Legendre order per side of a cubature square
_CUBE_ORDER = 16
#: a square is final when the Legendre coefficients of its integrand of degree ≥ q - 2 are
#: below this fraction of Z: they decay geometrically, so the q-point Gauss rule (exact to
#: degree 2q - 1) errs by about the square of that, far below round-off
_CUBE_TAIL = 1e-9
#: squares whose contribution is below this fraction of Z are not refined
_CUBE_NEGLIGIBLE = 1e-18
_GL = np.polynomial.legendre.leggauss(_CUBE_ORDER)
#: orthonormal Legendre polynomials at the Gauss nodes times the weights, (q, q): row n is
#: the functional giving the degree-n coefficient on [-1, 1]
_LEG = (np.polynomial.legendre.legvander(_GL[0], _CUBE_ORDER - 1) * np.sqrt(np.arange(_CUBE_ORDER) + 0.5)).T * _GL[1]
#: cube faces as frames (normal, tangent 1, tangent 2), shape (6, 3, 3)
_FRAMES = np.array([[np.eye(3)[a] * s, np.eye(3)[(a + 1) % 3], np.eye(3)[(a + 2) % 3]] for a in range(3) for s in (1.0, -1.0)])


def _cube_nodes(face: np.ndarray, u0: np.ndarray, v0: np.ndarray, hs: np.ndarray, radius: float):
    """Gauss nodes of squares [u0 ± hs] × [v0 ± hs] of equiangular coordinates on cube faces, on S²_c.

    A face point with angles (u, v) ∈ [-π/4, π/4]² is n ∝ N + tan u T₁ + tan v T₂, with the
    area element dA = c² (1 + tan²u)(1 + tan²v) / (1 + tan²u + tan²v)^{3/2} du dv.
    Returns points (k, q², 3) and area weights (k, q²).
    """
    g, w = _GL
    tu = np.tan(u0[:, None] + hs[:, None] * g[None, :])  # (k, q)
    tv = np.tan(v0[:, None] + hs[:, None] * g[None, :])
    F = _FRAMES[face]  # (k, 3, 3)
    q = g.size
    p = (F[:, None, None, 0, :] + tu[:, :, None, None] * F[:, None, None, 1, :] + tv[:, None, :, None] * F[:, None, None, 2, :])
    r2 = 1.0 + tu[:, :, None] ** 2 + tv[:, None, :] ** 2
    p *= (radius / np.sqrt(r2))[..., None]
    jac = (1.0 + tu[:, :, None] ** 2) * (1.0 + tv[:, None, :] ** 2) / r2**1.5
    wt = (hs * hs)[:, None, None] * (w[:, None] * w[None, :])[None] * jac * radius**2
    k = face.size
    return p.reshape(k, q * q, 3), wt.reshape(k, q * q)


@lru_cache(maxsize=8)
def _first_level_nodes(radius: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_cube_nodes` of the six whole faces (read-only): the first level of
    :func:`adaptive_sphere_cubature`, and where the Gibbs normaliser looks for the least energy."""
    p, w = _cube_nodes(np.arange(6), np.zeros(6), np.zeros(6), np.full(6, math.pi / 4), radius)
    for a in (p, w):
        a.flags.writeable = False
    return p, w


def adaptive_sphere_cubature(f: Callable[[np.ndarray], np.ndarray], *, radius: float, max_levels: int = 30):
    """Nodes and area weights on which ∫ f dA of a positive, possibly sharply peaked f is exact to round-off.

    The sphere is the six faces of a cube (equiangular map); each face starts as one square
    with a 16 × 16 Gauss rule.  A square is final when the 2-D Legendre coefficients of its
    integrand (f times the area element, in the square's coordinates) of degree ≥ 14 are
    below 1e-9 of the running integral (its Gauss rule then errs by about their square);
    else it is split into four.  Returns points (M, 3), weights (M,), values f (M,) and the
    number of levels; raises SolverError if the refinement does not settle in ``max_levels``.
    """
    q = _CUBE_ORDER
    face = np.arange(6)
    u0 = np.zeros(6)
    v0 = np.zeros(6)
    hs = np.full(6, math.pi / 4)
    kept_p, kept_w, kept_f = [], [], []
    total_kept = 0.0
    for level in range(max_levels):
        p, w = _first_level_nodes(radius) if level == 0 else _cube_nodes(face, u0, v0, hs, radius)
        fv = f(p)
        part = np.sum(w * fv, axis=1)
        z = total_kept + float(np.sum(part))
        # Legendre coefficients of (f · area element) on each square, scaled as integrals
        g = (w * fv).reshape(-1, q, q) / np.outer(_GL[1], _GL[1])[None]
        coef = _LEG @ g @ _LEG.T
        high = np.maximum(np.abs(coef[:, q - 2 :, :]).max(axis=(1, 2)), np.abs(coef[:, :, q - 2 :]).max(axis=(1, 2)))
        done = (high <= _CUBE_TAIL * z) | (np.abs(part) <= _CUBE_NEGLIGIBLE * z)
        kept_p.append(p[done].reshape(-1, 3))
        kept_w.append(w[done].ravel())
        kept_f.append(fv[done].ravel())
        total_kept += float(np.sum(part[done]))
        if np.all(done):
            return np.concatenate(kept_p), np.concatenate(kept_w), np.concatenate(kept_f), level + 1
        go = ~done
        h2 = np.repeat(hs[go] / 2, 4)
        face = np.repeat(face[go], 4)
        u0 = np.repeat(u0[go], 4) + np.tile([-1.0, 1.0, -1.0, 1.0], int(go.sum())) * h2
        v0 = np.repeat(v0[go], 4) + np.tile([-1.0, -1.0, 1.0, 1.0], int(go.sum())) * h2
        hs = h2
    raise SolverError(f"the adaptive cubature did not settle in {max_levels} levels ({face.size} squares still refining)")
