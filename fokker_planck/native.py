"""The compiled kernels (``fokker_planck/_native.c``) and their Python interfaces.

Loops of the direct steady state that numpy runs as hundreds of small array operations,
each a few microseconds (tens on its first call in a fresh process):

* :func:`grid_synthesis`: Σ_k x_k B_k on the Gauss grid, the same sums as
  :func:`fokker_planck.basis._grid_synthesis` (Clenshaw in l, then the Fourier sum in φ);
* :func:`ladder_coefficients`: the 48 coefficients of the generator's ladder form of
  :meth:`fokker_planck.operators.FokkerPlanckOperator.ladder_coefficients` (the same sums over the
  same nonzero terms; a few dozen small Python loops otherwise);
* :func:`generator_blocks`: the Galerkin entries of the generator between a set of basis
  functions for a quadratic ω, summed and split in blocks, as
  :meth:`fokker_planck.operators.FokkerPlanckOperator.block_entries` followed by
  :func:`fokker_planck.steady._summed_blocks` (the same closed-form matrix elements applied to
  one basis function at a time instead of band by band);
* :func:`layout` and :func:`gauss_nodes`: :func:`fokker_planck.basis._layout_arrays` and
  :func:`fokker_planck.basis.gauss_legendre_nodes` (the Newton iteration of the numpy version,
  per node and in extended precision, rounded: within an ulp of SHTns' nodes, which a near tie
  can split; on platforms where long double is double it is a double-precision Newton);
* :func:`gibbs_sum` and :func:`gibbs_values`: the sum of
  :func:`fokker_planck.measures._polynomial_normaliser` over the nodes of its rule (without building
  them) and the density of :class:`fokker_planck.measures.GibbsDensity` at points, for
  h = ½Π·AΠ + b·Π;
* :func:`random_signs`: the fixed signs of :func:`fokker_planck.steady.random_signs` (its hash
  in uint64 arithmetic, the same integers);
* :func:`band_order`: the ordering of the band LU of :func:`fokker_planck.steady._factor` and its
  bandwidths.

The numpy versions are the reference: the tests compare both (``tests/test_native.py``), and
they are the path taken when the extension is not built (``AVAILABLE`` False; pip builds it
with the package) or when ``FOKKER_PLANCK_NATIVE=0`` is set at import (``USE``).  The layout, the
ladder coefficients and the signs are the same bits; the other results agree to round-off (sums in
another order), not bit for bit.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

#: the interface version of ``_native.c`` this module speaks (``NATIVE_API`` there)
API = 3

try:
    from . import _native
except ImportError:  # (not built: the numpy paths)
    _native = None
# only this checkout's build of this interface: an editable install's finder can resolve ``_native`` to another
# checkout's build when this one has none, and a stale build of an older interface must not be called
if _native is not None and (Path(_native.__file__).resolve().parent != Path(__file__).resolve().parent or getattr(_native, "API", None) != API):
    _native = None

__all__ = ["AVAILABLE", "USE", "enabled", "grid_synthesis", "ladder_coefficients", "generator_blocks", "layout", "gauss_nodes", "gibbs_sum", "gibbs_values", "band_order", "random_signs"]

#: whether the compiled module is importable (built in this checkout, of interface :data:`API`)
AVAILABLE = _native is not None
#: whether to use it when it is (``FOKKER_PLANCK_NATIVE=0`` at import: the numpy paths)
USE = os.environ.get("FOKKER_PLANCK_NATIVE", "1") != "0"


def enabled() -> bool:
    """Whether the compiled kernels are used: built, and :data:`USE`."""
    return AVAILABLE and USE


def layout(lmax: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(l, m, part) of the real layout of degree ≤ lmax, each ((lmax+1)²,) int64 (m-major, cosine then sine)."""
    n = (int(lmax) + 1) ** 2
    out = np.empty((3, n), dtype=np.int64)
    _native.layout(int(lmax), out[0], out[1], out[2])
    return out[0], out[1], out[2]


def gauss_nodes(n: int) -> np.ndarray:
    """The n Gauss–Legendre nodes cos ϑ_j, descending (n even): Newton's iteration in extended
    precision, rounded (within an ulp of SHTns' nodes)."""
    nodes = np.empty(int(n))
    _native.gauss_nodes(int(n), nodes)
    return nodes


def _form(A, b) -> tuple[np.ndarray, np.ndarray]:
    """A (3, 3) and b (3,) of h = ½Π·AΠ + b·Π as the kernels read them: contiguous float64, (9,) and (3,)."""
    return np.ascontiguousarray(A, dtype=float).reshape(9), np.ascontiguousarray(b, dtype=float).reshape(3)


def gibbs_sum(A, b, beta: float, h_lo: float, radius: float, degree: int) -> float:
    """Σ w exp(-β(h - h_lo)) over the rule :func:`fokker_planck.measures._polynomial_rule` (degree, radius)
    for h = ½Π·AΠ + b·Π (A (3, 3), b (3,))."""
    if not 1 <= int(degree) <= 4096:
        raise ValueError(f"gibbs_sum: degree must be 1..4096, got {degree}")
    return _native.gibbs_sum(*_form(A, b), float(beta), float(h_lo), float(radius), int(degree))


def band_order(rows: np.ndarray, cols: np.ndarray, l: np.ndarray, m: np.ndarray, part: np.ndarray) -> tuple[np.ndarray, np.ndarray, int, int]:
    """(perm, inv, kl, ku): perm (n,) sorts the n unknowns labelled (l, m, part) by (m, l, part) as
    ``numpy.lexsort((part, l, m))``, inv its inverse, and kl, ku the lower and upper bandwidths of the
    entries (rows, cols) in that order."""
    n = int(np.size(l))
    perm, inv = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    arrays = (np.ascontiguousarray(a, dtype=np.int64) for a in (rows, cols, l, m, part))
    kl, ku = _native.band_order(*arrays, perm, inv)
    return perm, inv, kl, ku


def gibbs_values(A, b, beta: float, h_shift: float, log_z: float, points: np.ndarray) -> np.ndarray:
    """exp(-β(h - h_shift) - log_z) at ``points`` (..., 3), shape (...), for h = ½Π·AΠ + b·Π."""
    pts = np.ascontiguousarray(points, dtype=float)
    if pts.ndim == 0 or pts.shape[-1] != 3:
        raise ValueError(f"points must have shape (..., 3), got {pts.shape}")
    out = np.empty(pts.shape[:-1])
    _native.gibbs_values(*_form(A, b), float(beta), float(h_shift), float(log_z), pts, out)
    return out[()] if out.ndim == 0 else out  # (one point: a numpy float, as numpy's exp gives)


def grid_synthesis(x: np.ndarray, lmax: int, cos_theta: np.ndarray, nphi: int) -> np.ndarray:
    """Σ_k x_k B_k on the grid ``cos_theta`` × (2πj/nphi), shape (nlat, nphi); x: (lmax+1)² real coefficients."""
    x = np.ascontiguousarray(x, dtype=float)
    ct = np.ascontiguousarray(cos_theta, dtype=float)
    if x.shape != ((lmax + 1) ** 2,) or ct.ndim != 1:
        raise ValueError(f"expected coefficients of shape ({(lmax + 1) ** 2},) and 1-d cos_theta, got {x.shape} and {ct.shape}")
    out = np.empty((ct.size, int(nphi)))
    _native.grid_synthesis(x, int(lmax), ct, int(nphi), out)
    return out


def ladder_coefficients(radius: float, w0: np.ndarray, W1: np.ndarray, W2: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """The 48 complex coefficients (48,) of :func:`generator_blocks` from ω's polynomial (w0 (3,),
    W1 (3, 3), W2 (3, 3, 3)), the radius and the noise covariance S (3, 3), as
    :meth:`fokker_planck.operators.FokkerPlanckOperator.ladder_coefficients` computes them."""
    w0, W1, W2, S = (np.ascontiguousarray(a, dtype=float) for a in (w0, W1, W2, covariance))
    if w0.shape != (3,) or W1.shape != (3, 3) or W2.shape != (3, 3, 3) or S.shape != (3, 3):
        raise ValueError("ladder_coefficients: inconsistent shapes")
    out = np.empty(48, dtype=complex)
    _native.ladder(float(radius), w0, W1, W2, S, out)
    return out


def random_signs(n: int, draws: int) -> np.ndarray:
    """The signs (n, draws) of :func:`fokker_planck.steady.random_signs` (the same numbers)."""
    out = np.empty((int(n), int(draws)))
    _native.random_signs(int(n), int(draws), out)
    return out


def generator_blocks(lmax: int, coefficients: np.ndarray, sigma: float | None, labels, position: np.ndarray, nl: int):
    """The generator's entries between the basis functions ``labels`` = (l, m, part) (arrays (nb,)) of
    the real layout of degree ``lmax``, at their positions 0 … nb-1 (``position``: ((lmax+1)²,), the
    position of each real index, -1 outside), duplicates summed and round-off of cancellations
    (below 1e-15 of the largest) dropped, split at ``nl`` into the blocks (G_ll, G_lh, G_hl, G_hh)
    as (rows, cols, vals, shape) each shifted to its own indices, ordered by (row, column), read-only.

    ``coefficients``: 48 complex numbers: b0 (3), b1 (3 × 3), b2 (3 × 3 × 3, p ≤ q read) of
    :func:`fokker_planck.operators._omega_ladder_coefficients`, then ½VᵀSV (3 × 3) of the
    diffusion, read when ``sigma`` is None (else the isotropic -½σ²l(l+1))."""
    l, m, part = (np.ascontiguousarray(a, dtype=np.int64) for a in labels)
    nb = l.size
    coef = np.ascontiguousarray(coefficients, dtype=complex)
    pos = np.ascontiguousarray(position, dtype=np.int64)
    if coef.shape != (48,) or m.shape != (nb,) or part.shape != (nb,) or pos.shape != ((lmax + 1) ** 2,) or not 0 <= nl <= nb:
        raise ValueError("generator_blocks: inconsistent shapes")
    mode = 0 if sigma is not None else 1
    r, c, v, (c1, c2, c3) = _native.generator_block(int(lmax), coef, mode, float(sigma or 0.0), l, m, part, pos, int(nl))
    rows, cols, vals = np.frombuffer(r, dtype=np.int64), np.frombuffer(c, dtype=np.int64), np.frombuffer(v)  # (read-only)
    n, nh = vals.size, nb - nl
    return [(rows[lo:hi], cols[lo:hi], vals[lo:hi], shape)
            for lo, hi, shape in ((0, c1, (nl, nl)), (c1, c2, (nl, nh)), (c2, c3, (nh, nl)), (c3, n, (nh, nh)))]
