"""Sizes of the tests of :mod:`fokker_planck.validation.statistics`: under the null a test at level α
rejects with probability α.  Each is checked by simulating the null many times (fixed seeds)
and a binomial test of the number of rejections."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from fokker_planck.validation.statistics import PolynomialTrend, merge_cells, paired_mean_z, pearson_chi2

from .conftest import mc_seed

REPEATS = 4000


def _geometric_cells(n_cells=24, ratio=0.6):
    p = ratio ** np.arange(n_cells)
    return p / p.sum()


def test_merging_depends_on_expected_counts_only():
    expected = np.array([0.003, 0.01, 2.0, 3.0, 1.0, 10.0, 20.0, -0.001, 50.0])
    labels = merge_cells(expected)
    sums = np.bincount(labels, weights=expected)
    assert np.all(sums >= 5.0)
    # cells expecting >= 5 on their own keep their own group
    assert len({labels[5], labels[6], labels[8]}) == 3 and np.sum(labels == labels[8]) == 1
    assert np.all(merge_cells(np.full(3, 1.0)) == 0)  # nothing reaches 5: one group, nothing to test
    chk = pearson_chi2("few", np.array([1.0, 1.0, 1.0]), np.full(3, 1 / 3))
    assert chk.p_value == 1.0 and chk.dof == 0


@pytest.mark.parametrize("alpha", [0.01, 0.05])
def test_pearson_size_with_tiny_expected_counts(alpha):
    """Expected counts from 800 down to 0.006 (a sharp bump, like the transient at t = 0.25).

    Unpooled, a single sample in a cell expecting 0.006 adds ~160 to χ²: the false-alarm
    rate at α = 0.01 is ~8 %.  Pooled to expected counts >= 5, the size is α within its
    binomial error.
    """
    p = _geometric_cells()
    n = 2000
    assert n * p.min() < 0.01
    rng = np.random.default_rng(mc_seed(11))
    counts = rng.multinomial(n, p, size=REPEATS).astype(float)
    expected = n * p
    unpooled = stats.chi2.sf(np.sum((counts - expected) ** 2 / expected, axis=1), len(p) - 1)
    assert np.mean(unpooled <= alpha) > 2 * alpha  # what the unpooled test does (it must be wrong here)
    pooled = np.array([pearson_chi2("t", c, p).p_value for c in counts])
    rejections = int(np.sum(pooled <= alpha))
    assert stats.binomtest(rejections, REPEATS, alpha).pvalue > 1e-3, (rejections / REPEATS, alpha)


def test_paired_z_has_the_right_size_for_correlated_snapshots():
    """Two snapshots of the same particles (correlation 0.9): the paired z is N(0, 1), the
    two-sample z that treats them as independent is far too small (size ≪ α)."""
    rng = np.random.default_rng(mc_seed(12))
    n, rho, alpha = 500, 0.9, 0.05
    ps, two_sample = [], []
    for _ in range(REPEATS // 2):
        a = rng.standard_normal(n)
        b = rho * a + np.sqrt(1 - rho**2) * rng.standard_normal(n)
        ps.append(paired_mean_z("z", a, b).p_value)
        z = (b.mean() - a.mean()) / np.sqrt(a.var() / n + b.var() / n)
        two_sample.append(2 * stats.norm.sf(abs(z)))
    m = len(ps)
    assert stats.binomtest(int(np.sum(np.array(ps) <= alpha)), m, alpha).pvalue > 1e-3
    assert np.mean(np.array(two_sample) <= alpha) < alpha / 5


def test_trend_limit_is_unbiased_with_its_standard_error():
    """GLS with correlated errors: (a - a_true)/s.e. is N(0, 1) and the goodness of fit is χ²(K-2)."""
    rng = np.random.default_rng(mc_seed(13))
    u = np.array([0.26, 0.22, 0.19, 0.155, 0.12, 0.09, 0.07, 0.055])
    K = u.size
    cov = 1e-4 * (0.3 ** np.abs(np.subtract.outer(np.arange(K), np.arange(K))))
    L = np.linalg.cholesky(cov)
    for degree in (1, 2):
        zs, gof = [], []
        for _ in range(1000):
            y = 0.01 - 0.7 * u + 3.0 * u**2 + L @ rng.standard_normal(K)
            fit = PolynomialTrend.fit(u, y, cov, degree=degree)
            zs.append((fit.a - 0.01) / fit.a_se)
            gof.append(fit.gof_p)
        if degree == 1:  # the model misses the u² term: biased limit, and the fit says so
            assert abs(np.mean(zs)) > 3 and np.mean(np.array(gof) < 0.05) > 0.1
        else:
            assert stats.kstest(zs, "norm").pvalue > 1e-3
            assert stats.kstest(gof, "uniform").pvalue > 1e-3
