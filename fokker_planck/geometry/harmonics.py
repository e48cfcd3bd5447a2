"""The spherical-harmonic basis of the orbit S²_c and its quadrature grid (SHTns).

A density on S²_c is stored as the real coefficient vector ``x`` of length (lmax+1)²
described in :mod:`fokker_planck.conventions`:  P(Π) = Σ_k x_k B_k(Π/c), with
∫ P dA = c² √(4π) x₀ (B₀ = Y₀₀ = 1/√(4π)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from fokker_planck.checks import float_array, integer, real
from fokker_planck.conventions import MIN_NLAT, SHTNS_GRID_FLAGS, SHTNS_NORM, shtns
from fokker_planck.errors import InvalidParameterError, InvalidTypeError
from fokker_planck.threads import thread_count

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


@lru_cache(maxsize=64)
def _layout_arrays(lmax: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(l, m, part) of the real layout of degree ≤ lmax: m-major (SHTns order), cosine then sine; read-only."""
    out = _layout_arrays_numpy(lmax)
    for a in out:
        a.flags.writeable = False
    return out


def _layout_arrays_numpy(lmax: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_layout_arrays`, computed."""
    L = int(lmax)
    count = np.arange(L + 1, 0, -1)  # degrees m … L in the block of order m
    m0 = np.repeat(np.arange(L + 1), count)
    start = np.cumsum(count) - count
    l0 = np.arange(m0.size) - np.repeat(start, count) + m0
    pos = m0 > 0
    return (np.concatenate([l0, l0[pos]]), np.concatenate([m0, m0[pos]]),
            np.concatenate([np.zeros(l0.size, np.int64), np.ones(int(pos.sum()), np.int64)]))


def grid_shape(lmax: int, extra_degree: int) -> tuple[int, int]:
    """(nlat, nphi) of the dealiasing Gauss grid of :class:`SphereBasis`.

    Exact quadrature of degree 2·lmax + d in cos ϑ needs nlat ≥ (2·lmax + d + 1)/2 (even,
    at least SHTns' minimum); nphi is the least FFT-friendly size ≥ max(2·lmax + d + 1, 2·nlat).
    """
    L, d = int(lmax), int(extra_degree)
    nlat = max(MIN_NLAT, L + 2, (2 * L + d + 2) // 2)
    nlat += nlat % 2
    return nlat, fft_size(max(2 * L + d + 1, 2 * nlat))


@lru_cache(maxsize=64)
def gauss_legendre_nodes(n: int) -> np.ndarray:
    """The n Gauss–Legendre nodes cos ϑ_j, descending (SHTns' order), n even; read-only.

    Newton's iteration on P_n(cos ϑ) in the angle ϑ, from Tricomi's asymptotic guess, on the
    northern half (the rule is symmetric); P_n and P_{n-1} by :func:`scipy.special.eval_legendre`
    (the three-term recurrence, compiled).  They agree with SHTns' nodes to 2·eps (a few ulps near
    the equator), and cost no SHTns planning.
    """
    return _gauss_legendre_nodes_numpy(n)


def _gauss_legendre_nodes_numpy(n: int) -> np.ndarray:
    """:func:`gauss_legendre_nodes` by numpy and scipy."""
    from scipy.special import eval_legendre  # (loaded with the solvers; not at import)

    n = int(n)
    k = np.arange(1, n // 2 + 1)
    th = math.pi * (4 * k - 1) / (4 * n + 2)
    th = th + (n - 1) / (8.0 * n**3) / np.tan(th)  # cos θ₀ (1 - (n-1)/(8n³)) to first order in θ
    for _ in range(20):
        x = np.cos(th)
        p, q = eval_legendre(n, x), eval_legendre(n - 1, x)
        # dP_n/dθ = -sin θ P_n'(x) = -n (P_{n-1} - x P_n) / sin θ
        step = p * np.sin(th) / (n * (q - x * p))
        th = th + step
        if np.max(np.abs(step)) < 1e-10:  # quadratic convergence: the next step is below round-off
            break
    x = np.cos(th)
    nodes = np.concatenate([x, -x[::-1]])
    nodes.flags.writeable = False
    return nodes


def _check_lmax(lmax) -> int:
    return integer("lmax", lmax, minimum=MIN_LMAX)  # degree 2 is the least that resolves a quadratic h


@dataclass(frozen=True)
class SpectralLayout:
    """Index arithmetic of the real basis of degree ≤ lmax (no SHTns object needed)."""

    lmax: int

    @property
    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(l, m, part) of every real index, shape (size,) each (read-only, cached per lmax)."""
        return _layout_arrays(self.lmax)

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
        self.nlat, self.nphi = grid_shape(self.lmax, self.extra_degree)
        L = self.lmax
        self.size = (L + 1) ** 2
        #: degree, order and part (0: cosine/zonal, 1: sine) of every real index, shape (size,)
        self.l, self.m, self.part = _layout_arrays(L)
        self._nlm = (L + 1) * (L + 2) // 2

    @cached_property
    def _pos(self) -> np.ndarray:
        """Where the SHTns coefficients (nlm,) have m > 0 (the complex conversions; built on first use)."""
        return self.m[: self._nlm] > 0

    @cached_property
    def _scale(self) -> np.ndarray:
        return np.where(self._pos, SQRT2, 1.0)

    @cached_property
    def _sh(self):
        """The SHTns transform, planned on first use (synthesis, analysis): planning costs
        far more than anything else this class does, and a direct solve never needs it.
        Its OpenMP threads are the package's (:func:`~fokker_planck.threads.thread_count`)."""
        sh = shtns.sht(self.lmax, self.lmax, 1, SHTNS_NORM, nthreads=thread_count())
        sh.set_grid(self.nlat, self.nphi, SHTNS_GRID_FLAGS)
        if (sh.nlat, sh.nphi) != (self.nlat, self.nphi):
            raise AssertionError(f"SHTns changed the grid {(self.nlat, self.nphi)} to {(sh.nlat, sh.nphi)}")
        return sh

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

    def check_coefficients(self, x, *, name: str = "coefficients") -> np.ndarray:
        x = float_array(name, x)
        if x.shape != (self.size,):
            raise InvalidTypeError(f"{name} must have shape ({self.size},) for lmax={self.lmax}, got {x.shape}")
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

    def grid_values(self, x: np.ndarray) -> np.ndarray:
        """The field's values on the grid, to round-off (about 1e-15 relative), computed without SHTns.

        :meth:`synthesis` (SHTns, planned with its default polar optimisation, which neglects Legendre
        values below 1e-10) agrees with it within that threshold; how close depends on SHTns' build
        (about 1e-12 relative at lmax 33-128 on some, round-off on others).

        For one or a few fields this is cheaper than planning the transform: Clenshaw's
        recurrence in l for all orders at once on the Gauss latitudes, then one matrix product
        with the cosines and sines in φ (see :func:`_grid_synthesis`).
        """
        x = self.check_coefficients(x)
        return _grid_synthesis(x, self.lmax, self.cos_theta, self.nphi)

    # -- grid -----------------------------------------------------------------
    @cached_property
    def cos_theta(self) -> np.ndarray:
        """cos ϑ of the Gauss latitudes, descending (no SHTns planning needed)."""
        return gauss_legendre_nodes(self.nlat)

    @cached_property
    def phi(self) -> np.ndarray:
        return 2.0 * np.pi * np.arange(self.nphi) / self.nphi

    @cached_property
    def unit_points(self) -> np.ndarray:
        """Unit vectors n of the grid nodes, shape (nlat, nphi, 3)."""
        ct = self.cos_theta
        st = np.sqrt(1.0 - ct**2)
        out = np.empty((self.nlat, self.nphi, 3))
        np.multiply.outer(st, np.cos(self.phi), out=out[..., 0])
        np.multiply.outer(st, np.sin(self.phi), out=out[..., 1])
        out[..., 2] = ct[:, None]
        return out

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


@lru_cache(maxsize=16)
def _legendre_recurrence(lmax: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coefficients of the recurrence for normalised P̄_l^m (Condon–Shortley phase), shape (L+1, L+1) [l, m]:

    P̄_m^m = -√((2m+1)/(2m)) sin ϑ P̄_{m-1}^{m-1},  P̄_{m+1}^m = √(2m+3) cos ϑ P̄_m^m,
    P̄_l^m = a_lm (cos ϑ P̄_{l-1}^m - b_lm P̄_{l-2}^m),
    a_lm = √((4l² - 1)/(l² - m²)),  b_lm = √(((l-1)² - m²)/(4(l-1)² - 1)).
    """
    L = int(lmax)
    l = np.arange(L + 1, dtype=float)[:, None]
    m = np.arange(L + 1, dtype=float)[None, :]
    ok = l >= m + 2
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(ok, np.sqrt((4 * l * l - 1) / np.where(ok, l * l - m * m, 1.0)), 0.0)
        b = np.where(ok, np.sqrt(np.maximum((l - 1) ** 2 - m * m, 0.0) / (4 * (l - 1) ** 2 - 1)), 0.0)
    mm = np.arange(1, L + 1, dtype=float)
    diag = np.concatenate([[1.0], -np.sqrt((2 * mm + 1) / (2 * mm))])
    for arr in (a, b, diag):
        arr.flags.writeable = False
    return a, b, diag


@lru_cache(maxsize=16)
def _clenshaw_tables(lmax: int) -> tuple[np.ndarray, np.ndarray]:
    """The recurrence P̄_l^m = α_l P̄_{l-1}^m + β_l P̄_{l-2}^m as α_l = A[l, m] cos ϑ and β_l = B[l, m],
    shape (L+2, L+1) and (L+3, L+1) (zero rows beyond L): from :func:`_legendre_recurrence` for
    l ≥ m + 2, and P̄_{m+1}^m = √(2m+3) cos ϑ P̄_m^m (A[m+1, m] = √(2m+3), B[m+1, m] = 0); read-only."""
    L = int(lmax)
    a, b, _ = _legendre_recurrence(L)
    A = np.zeros((L + 2, L + 1))
    B = np.zeros((L + 3, L + 1))
    A[: L + 1] = a
    B[: L + 1] = -a * b
    m = np.arange(L + 1)
    A[m + 1, m] = np.sqrt(2.0 * m + 3.0)
    for arr in (A, B):
        arr.flags.writeable = False
    return A, B


def _grid_synthesis(x: np.ndarray, lmax: int, cos_theta: np.ndarray, nphi: int) -> np.ndarray:
    """Σ_k x_k B_k on the grid cos_theta × (2πj/nphi), shape (nlat, nphi), by numpy alone.

    F_m^C(ϑ) = Σ_l √2 x^C_lm P̄_l^m (√2 → 1 for m = 0) and F_m^S likewise, by Clenshaw's
    recurrence over l for all (part, m) with a nonzero coefficient at once
    (:func:`_clenshaw_tables`: y_k = c_k + α_{k+1} y_{k+1} + β_{k+2} y_{k+2} from k = L down,
    F_m = y_m P̄_m^m, the sectoral P̄_m^m by their product formula); then
    f = Σ_m F_m^C cos mφ + F_m^S sin mφ as one matrix product with the exact cos and sin of
    2π((m j) mod nphi)/nphi.  Work O(lmax² (nlat + nphi)).
    """
    L = int(lmax)
    l, m, part = _layout_arrays(L)
    nz = x != 0
    active = np.zeros((L + 1, 2), dtype=bool)  # [m, part]
    active[m[nz], part[nz]] = True
    mr, pr = np.nonzero(active)  # the rows (m, part), by m
    ct = np.asarray(cos_theta, dtype=float)
    if mr.size == 0:
        return np.zeros((ct.size, nphi))
    row_of = np.full((L + 1, 2), -1)
    row_of[mr, pr] = np.arange(mr.size)
    C = np.zeros((L + 1, mr.size))  # c_l per row
    C[l[nz], row_of[m[nz], part[nz]]] = x[nz] * np.where(m[nz] > 0, SQRT2, 1.0)
    A, B = _clenshaw_tables(L)
    Act = A[:, mr, None] * ct  # α_l = A cos ϑ, (L+2, rows, nlat)
    Br = B[:, mr, None]
    ends = np.searchsorted(mr, np.arange(L + 2))  # the rows of order k: ends[k] … ends[k+1]
    F = np.empty((mr.size, ct.size))
    y1 = np.zeros((mr.size, ct.size))  # y_{k+1}, y_{k+2}
    y2 = np.zeros_like(y1)
    tmp = np.empty_like(y1)
    Cc = C[:, :, None]
    for k in range(L, -1, -1):  # y_k = α_{k+1} y_{k+1} + β_{k+2} y_{k+2} + c_k, in place (y_{k+2} is not needed after)
        np.multiply(Br[k + 2], y2, out=y2)
        y2 += np.multiply(Act[k + 1], y1, out=tmp)
        y2 += Cc[k]
        F[ends[k] : ends[k + 1]] = y2[ends[k] : ends[k + 1]]  # y_m of order m = k is final
        y1, y2 = y2, y1
    _, _, diag = _legendre_recurrence(L)
    st = np.sqrt(np.maximum(0.0, 1.0 - ct * ct))
    pmm = np.cumprod(diag[:, None] * np.where(np.arange(L + 1)[:, None] > 0, st, 1.0), axis=0) / math.sqrt(4.0 * math.pi)
    F *= pmm[mr]
    angle = (2.0 * math.pi / nphi) * ((mr[:, None] * np.arange(nphi)) % nphi)
    trig = np.where(pr[:, None] == 0, np.cos(angle), np.sin(angle))  # (rows, nphi)
    return F.T @ trig


def real_harmonics(*, lmax: int, points: np.ndarray) -> np.ndarray:
    """The real basis B_k of :mod:`conventions` at ``points`` (..., 3) (any radius), shape (..., (lmax+1)²).

    Columns follow the ordering of :class:`SphereBasis` (SHTns m-major, cosine then sine).
    Built from the stable recurrences for normalised associated Legendre functions.
    """
    lmax = int(lmax)
    P = float_array("points", points)
    if P.ndim == 0 or P.shape[-1] != 3:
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
