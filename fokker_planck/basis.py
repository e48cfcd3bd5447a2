"""The spherical-harmonic basis of the orbit S²_c and its quadrature grid (SHTns).

A density on S²_c is stored as the real coefficient vector ``x`` of length (lmax+1)²
described in :mod:`fokker_planck.conventions`:  P(Π) = Σ_k x_k B_k(Π/c), with
∫ P dA = c² √(4π) x₀ (B₀ = Y₀₀ = 1/√(4π)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .arguments import integer, real
from .conventions import MIN_NLAT, SHTNS_GRID_FLAGS, SHTNS_NORM, shtns
from .errors import InvalidParameterError, InvalidTypeError

__all__ = ["SpectralLayout", "SphereBasis", "real_harmonics", "fft_size"]

SQRT2 = math.sqrt(2.0)
MIN_LMAX = 2


def fft_size(n: int) -> int:
    """Smallest even integer ≥ n whose prime factors are 2, 3, 5."""
    k = max(int(n), 2)
    while True:
        if k % 2 == 0:
            r = k
            for p in (2, 3, 5):
                while r % p == 0:
                    r //= p
            if r == 1:
                return k
        k += 1


def _check_lmax(lmax) -> int:
    return integer("lmax", lmax, minimum=MIN_LMAX)  # degree 2 is the least that resolves a quadratic h


@dataclass(frozen=True)
class SpectralLayout:
    """Index arithmetic of the real basis of degree ≤ lmax (no SHTns object needed)."""

    lmax: int

    @cached_property
    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(l, m, part) of every real index, shape (size,) each."""
        L = self.lmax
        lm = [(l, m) for m in range(L + 1) for l in range(m, L + 1)]
        l0 = np.array([p[0] for p in lm])
        m0 = np.array([p[1] for p in lm])
        pos = m0 > 0
        return (
            np.concatenate([l0, l0[pos]]),
            np.concatenate([m0, m0[pos]]),
            np.concatenate([np.zeros(l0.size, int), np.ones(int(pos.sum()), int)]),
        )

    @property
    def size(self) -> int:
        return (self.lmax + 1) ** 2

    def index(self, l, m, part) -> np.ndarray:
        """Positions of (l, m, part) in this layout (vectorised; m-major, cosine then sine)."""
        l, m, part = (np.asarray(a, dtype=np.int64) for a in (l, m, part))
        L = self.lmax
        n_cos = (L + 1) * (L + 2) // 2
        cos_off = m * (L + 1) - m * (m - 1) // 2  # Σ_{m' < m} (L + 1 - m')
        sin_off = n_cos + cos_off - (L + 1)  # the sine block starts at m = 1
        return np.where(part == 0, cos_off + (l - m), sin_off + (l - m))

    def restriction(self, lmax: int) -> np.ndarray:
        """Indices (into this layout) of the basis functions of degree ≤ lmax, in that layout's order."""
        return self.index(*SpectralLayout(lmax).arrays)


class SphereBasis:
    """Real orthonormal spherical harmonics up to degree ``lmax`` on S²_c, with a Gauss grid.

    Parameters (keyword-only)
    ----------
    lmax:
        Highest degree kept (≥ 2).
    radius:
        c = |Π| > 0.
    extra_degree:
        The grid integrates exactly products of a degree-``lmax`` field with a polynomial
        of this degree, projected back onto degree ≤ ``lmax`` (dealiasing).  For the
        Fokker–Planck operator it is the degree of ω(Π) (2 for quadratic h with θ > 0).
    """

    def __init__(self, *, lmax: int, radius: float = 1.0, extra_degree: int = 2) -> None:
        self.lmax = _check_lmax(lmax)
        self.radius = real("radius", radius, minimum=0.0, strict=True)
        self.extra_degree = integer("extra_degree", extra_degree, minimum=0)
        L = self.lmax
        self._sh = shtns.sht(L, L, 1, SHTNS_NORM)
        # exact quadrature of degree 2L + d in cos(theta): nlat >= (2L + d + 1) / 2
        nlat = max(MIN_NLAT, L + 2, (2 * L + self.extra_degree + 2) // 2)
        nlat += nlat % 2
        nphi = fft_size(max(2 * L + self.extra_degree + 1, 2 * nlat))
        self._sh.set_grid(nlat, nphi, SHTNS_GRID_FLAGS)
        self.nlat, self.nphi = self._sh.nlat, self._sh.nphi
        sh_l = np.asarray(self._sh.l, dtype=int)
        sh_m = np.asarray(self._sh.m, dtype=int)
        self._nlm = sh_l.size
        self._pos = sh_m > 0
        self.size = self._nlm + int(self._pos.sum())
        assert self.size == (L + 1) ** 2
        #: degree, order and part (0: cosine/zonal, 1: sine) of every real index, shape (size,)
        self.l = np.concatenate([sh_l, sh_l[self._pos]])
        self.m = np.concatenate([sh_m, sh_m[self._pos]])
        self.part = np.concatenate([np.zeros(self._nlm, int), np.ones(int(self._pos.sum()), int)])
        self._scale = np.where(self._pos, SQRT2, 1.0)

    # -- layout ---------------------------------------------------------------
    def index(self, l: int, m: int, part: int = 0) -> int:
        """Position of (l, m, part) in ``x``; part 1 (sine) needs m > 0."""
        if not (0 <= m <= l <= self.lmax) or part not in (0, 1) or (part == 1 and m == 0):
            raise InvalidParameterError(f"no basis function (l={l}, m={m}, part={part}) for lmax={self.lmax}")
        return int(SpectralLayout(self.lmax).index(l, m, part))

    def to_complex(self, x: np.ndarray) -> np.ndarray:
        """Real coefficients (size,) → SHTns complex coefficients (nlm,)."""
        x = self.check_coefficients(x)
        z = x[: self._nlm] / self._scale + 0j
        z[self._pos] -= 1j * x[self._nlm :] / SQRT2
        return z

    def from_complex(self, z: np.ndarray) -> np.ndarray:
        """SHTns complex coefficients (nlm,) of a real field → real coefficients (size,)."""
        z = np.asarray(z)
        return np.concatenate([z.real * self._scale, -SQRT2 * z.imag[self._pos]])

    def check_coefficients(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.size,):
            raise InvalidTypeError(f"coefficients must have shape ({self.size},) for lmax={self.lmax}, got {x.shape}")
        return x

    # -- transforms -----------------------------------------------------------
    def synthesis(self, x: np.ndarray) -> np.ndarray:
        """Values on the grid, shape (nlat, nphi), of the field with coefficients ``x``."""
        return self._sh.synth(self.to_complex(x))

    def analysis(self, f: np.ndarray) -> np.ndarray:
        """Coefficients (size,) of the degree-≤lmax projection of grid values ``f`` (nlat, nphi)."""
        f = np.ascontiguousarray(f, dtype=float)
        if f.shape != (self.nlat, self.nphi):
            raise InvalidTypeError(f"grid values must have shape {(self.nlat, self.nphi)}, got {f.shape}")
        return self.from_complex(self._sh.analys(f))

    # -- grid -----------------------------------------------------------------
    @cached_property
    def cos_theta(self) -> np.ndarray:
        return np.asarray(self._sh.cos_theta, dtype=float)

    @cached_property
    def phi(self) -> np.ndarray:
        return 2.0 * np.pi * np.arange(self.nphi) / self.nphi

    @cached_property
    def unit_points(self) -> np.ndarray:
        """Unit vectors n of the grid nodes, shape (nlat, nphi, 3)."""
        ct = self.cos_theta[:, None]
        st = np.sqrt(1.0 - ct**2)
        ph = self.phi[None, :]
        return np.stack(np.broadcast_arrays(st * np.cos(ph), st * np.sin(ph), ct), axis=-1)

    @cached_property
    def points(self) -> np.ndarray:
        """Grid nodes Π = c n on the orbit, shape (nlat, nphi, 3)."""
        return self.radius * self.unit_points

    @cached_property
    def weights(self) -> np.ndarray:
        """Area weights of the grid nodes, shape (nlat, nphi), summing to 4πc²."""
        half = np.asarray(self._sh.gauss_wts(), dtype=float)
        w_lat = np.concatenate([half, half[::-1]]) if half.size * 2 == self.nlat else half
        return np.outer(w_lat, np.full(self.nphi, 2.0 * np.pi / self.nphi)) * self.radius**2

    def integrate(self, f: np.ndarray) -> float:
        """∫ f dA for grid values f (nlat, nphi): exact for polynomials of degree ≤ 2·nlat - 1."""
        return float(np.sum(self.weights * f))

    def mass(self, x: np.ndarray) -> float:
        """∫ P dA = c² √(4π) x₀."""
        return self.radius**2 * math.sqrt(4.0 * math.pi) * float(x[0])

    def constant(self, value: float) -> np.ndarray:
        """Coefficients of the constant function ``value``."""
        x = np.zeros(self.size)
        x[0] = value * math.sqrt(4.0 * math.pi)
        return x

    def l2_norm(self, x: np.ndarray) -> float:
        """(∫ f² dA)^{1/2} of the field with coefficients x (Parseval)."""
        return self.radius * float(np.linalg.norm(x))

    def evaluate(self, x: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Values of the field at arbitrary points on the orbit (…, 3) (direct summation)."""
        Y = real_harmonics(lmax=self.lmax, points=points)
        return Y @ self.check_coefficients(x)

    def describe(self) -> dict:
        return {"lmax": self.lmax, "nlat": self.nlat, "nphi": self.nphi, "radius": self.radius}


def real_harmonics(*, lmax: int, points: np.ndarray) -> np.ndarray:
    """The real basis B_k of :mod:`conventions` at ``points`` (..., 3) (any radius), shape (..., (lmax+1)²).

    Columns follow the ordering of :class:`SphereBasis` (SHTns m-major, cosine then sine).
    Built from the stable recurrences for normalised associated Legendre functions.
    """
    lmax = int(lmax)
    P = np.asarray(points, dtype=float)
    if P.shape[-1] != 3:
        raise InvalidTypeError(f"points must have shape (..., 3), got {P.shape}")
    r = np.linalg.norm(P, axis=-1)
    if np.any(r == 0) or not np.all(np.isfinite(r)):
        raise InvalidParameterError("points must be finite and non-zero")
    n = P / r[..., None]
    ct = np.clip(n[..., 2], -1.0, 1.0)
    st = np.sqrt(np.maximum(0.0, 1.0 - ct**2))
    ph = np.arctan2(n[..., 1], n[..., 0])
    shape = ct.shape
    ct, st, ph = ct.ravel(), st.ravel(), ph.ravel()
    cols_c: dict[tuple[int, int], np.ndarray] = {}
    # normalised P̄_l^m with ∫|Y|² = 1 and Condon–Shortley phase
    pmm = np.full_like(ct, 1.0 / math.sqrt(4.0 * math.pi))
    for m in range(lmax + 1):
        if m > 0:
            pmm = -math.sqrt((2 * m + 1) / (2 * m)) * st * pmm
        cols_c[(m, m)] = pmm
        if m < lmax:
            p1 = math.sqrt(2 * m + 3) * ct * pmm
            cols_c[(m + 1, m)] = p1
            p0 = pmm
            for l in range(m + 2, lmax + 1):
                a = math.sqrt((4 * l * l - 1) / (l * l - m * m))
                b = math.sqrt(((l - 1) ** 2 - m * m) / (4 * (l - 1) ** 2 - 1))
                p2 = a * (ct * p1 - b * p0)
                cols_c[(l, m)] = p2
                p0, p1 = p1, p2
    order = [(l, m) for m in range(lmax + 1) for l in range(m, lmax + 1)]
    cos_cols = []
    sin_cols = []
    for l, m in order:
        p = cols_c[(l, m)]
        if m == 0:
            cos_cols.append(p)
        else:
            cos_cols.append(SQRT2 * p * np.cos(m * ph))
            sin_cols.append(SQRT2 * p * np.sin(m * ph))
    out = np.stack(cos_cols + sin_cols, axis=-1)
    return out.reshape(shape + (out.shape[-1],))
