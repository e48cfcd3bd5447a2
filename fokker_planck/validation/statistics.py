"""Statistical comparisons of samples with densities on S²_c, and family-wise error control.

Every check returns a :class:`Check` with its statistic, degrees of freedom, p-value and
(after :func:`holm`) verdict.  The references are computed to round-off from spectral
coefficients, so the only randomness is the Monte Carlo one:

* moments ⟨B_k⟩ of the real harmonics up to degree L (l ≥ 1): with coefficients x of a
  density, ∫ B_k P dA = c² x_k exactly;  Wald χ² = dᵀ C⁻¹ d with C the Monte Carlo
  covariance of the sample means (iid, or per-particle time averages);
* equal-area bins (bands uniform in cos ϑ × equal longitude sectors): bin probabilities
  c² Σ_k x_k ∫_band P̄_k dz ∫_sector trig_k dφ, the z-integral by Gauss–Legendre and the
  φ-integral in closed form;  Pearson χ² for iid samples (cells expecting < 5 pooled by a
  rule that looks at the expected counts only, :func:`merge_cells`), Wald χ² for time averages;
* the law of the energy h: Kolmogorov–Smirnov of h + δZ (Z standard normal, a fixed seed)
  against F_h * N(0, δ²), the smoothed CDF being a smooth integral that quadrature gets
  right to round-off, whereas the raw CDF of h has a kink at every critical level.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy import special, stats

from fokker_planck.geometry.harmonics import SpectralLayout, SphereBasis, real_harmonics

__all__ = [
    "Check",
    "holm",
    "moment_features",
    "wald_chi2",
    "BinGrid",
    "pearson_chi2",
    "EnergyLaw",
    "ks_energy",
    "embed_coefficients",
    "moment_reference",
    "merge_cells",
    "MIN_EXPECTED",
    "paired_mean_z",
    "PolynomialTrend",
]


@dataclass
class Check:
    """One check.  ``kind``: "statistical" (a p-value, Holm-controlled), "deterministic"
    (a number against a tolerance) or "claim" (a statistical test of a claim of the paper,
    reported as holds/refuted)."""

    name: str
    kind: str
    statistic: float
    dof: float | None
    p_value: float | None
    tolerance: float | None = None
    passed: bool = False
    detail: str = ""
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return asdict(self)


def holm(checks: list[Check], *, alpha: float, kinds: tuple[str, ...] = ("statistical",)) -> None:
    """Holm's step-down procedure over the checks of the given kinds: sets ``passed``.

    A check passes when its null hypothesis (agreement) is not rejected at family-wise
    level ``alpha``.  Checks of other kinds are left as they are.
    """
    stat = [c for c in checks if c.kind in kinds]
    order = sorted(range(len(stat)), key=lambda i: stat[i].p_value)
    m = len(stat)
    rejecting = True
    for rank, i in enumerate(order):
        c = stat[i]
        threshold = alpha / (m - rank)
        if rejecting and c.p_value <= threshold:
            c.passed = False
        else:
            rejecting = False
            c.passed = True
        c.extra["holm_threshold"] = threshold


def embed_coefficients(x: np.ndarray, lmax: int, lmax_big: int) -> np.ndarray:
    """Coefficients of degree ≤ lmax placed in the layout of degree ≤ lmax_big."""
    y = np.zeros((lmax_big + 1) ** 2)
    y[SpectralLayout(lmax_big).restriction(lmax)] = x
    return y


def moment_features(degree: int):
    """f(points) = (B_k(n))_{1 ≤ l ≤ degree}, shape (n, (degree+1)² - 1)."""

    def f(points):
        return real_harmonics(lmax=degree, points=points)[:, 1:]

    return f


def moment_reference(x: np.ndarray, lmax: int, degree: int, radius: float) -> np.ndarray:
    """⟨B_k⟩ = c² x_k for 1 ≤ l ≤ degree, in the order of :func:`moment_features`."""
    y = x[SpectralLayout(lmax).restriction(degree)] if degree <= lmax else embed_coefficients(x, lmax, degree)
    return radius**2 * y[1:]


def wald_chi2(name: str, d: np.ndarray, cov: np.ndarray, *, kind: str = "statistical", detail: str = "") -> Check:
    """χ² = dᵀ C⁻¹ d for a difference of means d with covariance C (pseudo-inverse on its range)."""
    w, V = np.linalg.eigh(0.5 * (cov + cov.T))
    keep = w > w.max() * 1e-12
    z = (V[:, keep].T @ d) / np.sqrt(w[keep])
    chi2 = float(z @ z)
    dof = int(keep.sum())
    return Check(name=name, kind=kind, statistic=chi2, dof=dof, p_value=float(stats.chi2.sf(chi2, dof)), detail=detail,
                 extra={"max_abs_z": float(np.max(np.abs(z))) if z.size else 0.0})


class BinGrid:
    """Equal-area bins: ``nz`` bands uniform in cos ϑ times ``nphi`` longitude sectors."""

    def __init__(self, nbins: int) -> None:
        nz = max(1, int(round(math.sqrt(nbins / 2))))
        while nbins % nz:
            nz -= 1
        self.nz, self.nphi = nz, nbins // nz
        self.nbins = nbins
        self.z_edges = np.linspace(-1, 1, self.nz + 1)
        self.phi_edges = np.linspace(0, 2 * np.pi, self.nphi + 1)

    def index(self, points: np.ndarray) -> np.ndarray:
        n = points / np.linalg.norm(points, axis=-1, keepdims=True)
        iz = np.clip(np.searchsorted(self.z_edges, n[..., 2], side="right") - 1, 0, self.nz - 1)
        phi = np.mod(np.arctan2(n[..., 1], n[..., 0]), 2 * np.pi)
        ip = np.clip(np.searchsorted(self.phi_edges, phi, side="right") - 1, 0, self.nphi - 1)
        return iz * self.nphi + ip

    def one_hot(self, points: np.ndarray) -> np.ndarray:
        out = np.zeros((points.shape[0], self.nbins))
        out[np.arange(points.shape[0]), self.index(points)] = 1.0
        return out

    def probabilities(self, x: np.ndarray, lmax: int, radius: float) -> np.ndarray:
        """∫_bin P dA for the density with coefficients x (degree ≤ lmax), to round-off."""
        l, m, part = SpectralLayout(lmax).arrays
        nq = 2 * lmax + 40
        g, w = np.polynomial.legendre.leggauss(nq)
        Z = np.zeros((self.nz, x.size))
        for b in range(self.nz):
            za, zb = self.z_edges[b], self.z_edges[b + 1]
            z = 0.5 * (zb - za) * g + 0.5 * (za + zb)
            pts = np.stack([np.sqrt(1 - z * z), np.zeros_like(z), z], axis=-1)
            Y = real_harmonics(lmax=lmax, points=pts)  # at φ = 0: the z-dependence of every basis function
            Z[b] = 0.5 * (zb - za) * (w @ Y)
        Phi = np.zeros((self.nphi, x.size))
        for s in range(self.nphi):
            a, b = self.phi_edges[s], self.phi_edges[s + 1]
            with np.errstate(divide="ignore", invalid="ignore"):
                cos_int = np.where(m == 0, b - a, (np.sin(m * b) - np.sin(m * a)) / np.maximum(m, 1))
                sin_int = (np.cos(m * a) - np.cos(m * b)) / np.maximum(m, 1)
            Phi[s] = np.where(part == 0, cos_int, sin_int)
        # the value at φ = 0 of a sine basis function is 0: use its cosine partner's z-profile
        sine = part == 1
        zprof = Z.copy()
        zprof[:, sine] = Z[:, SpectralLayout(lmax).index(l[sine], m[sine], 0)]
        P = np.einsum("bk,sk,k->bs", zprof, Phi, x) * radius**2
        return P.ravel()


#: smallest expected count of a cell of a Pearson χ² test (Cochran's rule)
MIN_EXPECTED = 5.0


def merge_cells(expected: np.ndarray, *, min_expected: float = MIN_EXPECTED) -> np.ndarray:
    """Group labels (one per cell) pooling cells until every group expects ≥ ``min_expected``.

    The rule depends on the expected counts only (never on the observed ones), so the
    pooled statistic is still χ² under the null: cells are taken in increasing order of
    expected count (ties by index) and pooled into the current group until it reaches
    ``min_expected``; a last group short of it joins the one before.  Cells that already
    expect ≥ ``min_expected`` stay on their own.
    """
    expected = np.asarray(expected, dtype=float)
    order = np.argsort(expected, kind="stable")
    labels = np.empty(expected.size, dtype=int)
    group, acc = 0, 0.0
    for i in order:
        labels[i] = group
        acc += expected[i]
        if acc >= min_expected:
            group, acc = group + 1, 0.0
    if group > 0 and np.any(labels == group):  # an unfinished last group
        labels[labels == group] = group - 1
    return labels


def pearson_chi2(name: str, counts: np.ndarray, probs: np.ndarray, *, kind: str = "statistical", cells: str = "equal-area bins") -> Check:
    """Pearson χ² of counts against cell probabilities, cells pooled by :func:`merge_cells`.

    χ² = Σ_g (O_g - E_g)² / E_g over the pooled groups g, with G - 1 degrees of freedom.
    Fewer than two groups leave nothing to test (p = 1, said in the detail).
    """
    counts = np.asarray(counts, dtype=float)
    probs = np.asarray(probs, dtype=float)
    n = counts.sum()
    expected = n * probs
    labels = merge_cells(expected)
    groups = int(labels.max()) + 1
    O = np.bincount(labels, weights=counts, minlength=groups)
    E = np.bincount(labels, weights=expected, minlength=groups)
    sizes = np.bincount(labels)
    merged = ""
    if groups < len(counts):
        merged = (f"; {int(np.count_nonzero(expected < MIN_EXPECTED))} cells expect < {MIN_EXPECTED:g}: {int(np.sum(sizes[sizes > 1]))} cells pooled into "
                  f"{int(np.count_nonzero(sizes > 1))} groups (by increasing expected count), {groups} cells tested")
    detail = f"{int(n)} samples in {len(counts)} {cells}; min expected count {expected.min():.3g}{merged}"
    if groups < 2:
        return Check(name=name, kind=kind, statistic=0.0, dof=0, p_value=1.0, detail=detail + "; fewer than two cells expect >= 5: nothing to test",
                     extra={"groups": labels.tolist()})
    chi2 = float(np.sum((O - E) ** 2 / E))
    dof = groups - 1
    return Check(name=name, kind=kind, statistic=chi2, dof=dof, p_value=float(stats.chi2.sf(chi2, dof)), detail=detail,
                 extra={"groups": labels.tolist(), "min_pooled_expected": float(E.min())})


def paired_mean_z(name: str, before: np.ndarray, after: np.ndarray, *, kind: str = "statistical", detail: str = "") -> Check:
    """z = mean(d) / (sd(d)/√n) for per-particle differences d = after - before of the same particles.

    The particles are independent, the two values of one particle are not: the variance of
    the mean change is that of the differences, Var(a) + Var(b) - 2 Cov(a, b), over n.
    """
    d = np.asarray(after, dtype=float) - np.asarray(before, dtype=float)
    n = d.size
    se = float(d.std(ddof=1) / math.sqrt(n))
    z = float(d.mean() / se) if se > 0 else 0.0
    return Check(name=name, kind=kind, statistic=z, dof=None, p_value=float(2 * stats.norm.sf(abs(z))),
                 detail=(detail + "; " if detail else "") + f"paired over {n} particles: mean change {d.mean():.4g} ± {se:.2g} (s.e.)",
                 extra={"mean_change": float(d.mean()), "standard_error": se})


@dataclass(frozen=True)
class PolynomialTrend:
    """Generalised least squares fit y_k = Σ_{j ≤ d} c_j u_k^j with the covariance C of the y's.

    c = (XᵀC⁻¹X)⁻¹ XᵀC⁻¹y with X = [u^0 … u^d], cov c = (XᵀC⁻¹X)⁻¹; the goodness of fit
    rᵀC⁻¹r (r the residuals) is χ² with K - d - 1 degrees of freedom when the model holds.
    ``a`` = c₀ is the limit of y as u → 0, ``a_se`` its standard error.
    """

    degree: int
    coefficients: tuple
    a: float
    a_se: float
    gof_chi2: float
    gof_dof: int
    gof_p: float

    @classmethod
    def fit(cls, u: np.ndarray, y: np.ndarray, cov: np.ndarray, *, degree: int = 1) -> "PolynomialTrend":
        u, y = np.asarray(u, dtype=float), np.asarray(y, dtype=float)
        if u.size < degree + 2:
            raise ValueError(f"a degree-{degree} trend with a goodness of fit needs >= {degree + 2} points, got {u.size}")
        X = u[:, None] ** np.arange(degree + 1)[None, :]
        W = np.linalg.inv(0.5 * (cov + cov.T))
        cc = np.linalg.inv(X.T @ W @ X)
        c = cc @ X.T @ W @ y
        r = y - X @ c
        g = float(r @ W @ r)
        dof = u.size - degree - 1
        return cls(degree=degree, coefficients=tuple(float(v) for v in c), a=float(c[0]), a_se=float(math.sqrt(cc[0, 0])), gof_chi2=g, gof_dof=dof,
                   gof_p=float(stats.chi2.sf(g, dof)))


class EnergyLaw:
    """The law of h(Π) under a density given by its coefficients: smoothed CDF and density."""

    def __init__(self, hamiltonian, x: np.ndarray, lmax: int, radius: float, *, delta_fraction: float = 0.02, lmax_fine: int = 384) -> None:
        # δ = 2% of the range of h: the smoothed integrand varies on an angular scale the
        # fine Gauss grid (lmax_fine) integrates to round-off
        fine = SphereBasis(lmax=lmax_fine, radius=radius, extra_degree=0)
        y = embed_coefficients(x, lmax, lmax_fine) if lmax < lmax_fine else x
        P = fine.synthesis(y)
        h = hamiltonian.value(fine.points).ravel()
        mass = (fine.weights * P).ravel()
        self.h_min, self.h_max = float(h.min()), float(h.max())
        span = self.h_max - self.h_min
        self.delta = delta_fraction * span if span > 0 else 1e-3
        self.grid = np.linspace(self.h_min - 6 * self.delta, self.h_max + 6 * self.delta, 2049)
        # node masses binned at span/8000 (a shift 160 times below δ), then smoothed
        edges = np.linspace(self.h_min, self.h_max + 1e-12 * max(span, 1.0), 8001)
        binned = np.histogram(h, bins=edges, weights=mass)[0]
        centres = 0.5 * (edges[1:] + edges[:-1])
        self.cdf_values = special.ndtr((self.grid[:, None] - centres[None, :]) / self.delta) @ binned
        # the unsmoothed density of h, for figures
        self.hist_edges = np.linspace(self.h_min, self.h_max, 121)
        self.hist_density = np.histogram(h, bins=self.hist_edges, weights=mass)[0] / np.diff(self.hist_edges)

    def cdf(self, e: np.ndarray) -> np.ndarray:
        return np.interp(e, self.grid, self.cdf_values, left=0.0, right=1.0)


def ks_energy(name: str, energies: np.ndarray, law: EnergyLaw, *, seed: int, kind: str = "statistical") -> Check:
    """KS test of h + δZ against the smoothed law (module docstring)."""
    rng = np.random.default_rng(seed)
    e = energies + law.delta * rng.standard_normal(energies.shape)
    res = stats.kstest(e, law.cdf)
    return Check(name=name, kind=kind, statistic=float(res.statistic), dof=None, p_value=float(res.pvalue),
                 detail=f"KS on h + δZ, δ = {law.delta:.3g} (2% of the range of h), smoothing seed {seed}; n = {len(e)}")

