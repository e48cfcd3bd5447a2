"""The truncation estimate in lmax (docs/maths.md §9.4): q(L) against q(L + ΔL), and lmax = "auto" raising L."""

import numpy as np
import pytest

from fokker_planck.spectral.truncation import TRUNCATION_FACTOR, compare_degrees, degree_step


@pytest.mark.parametrize("rho", [0.5, 0.7, 0.9])
def test_auto_raises_the_degree_until_a_geometric_error_meets_tol(rho):
    """q(L) = 1 + ρ^L (limit 1): the result returned is right to tol, at a degree above the start, and the
    reported truncation bounds the true error within the factor the bound allows."""
    tol, seen = 1e-10, []

    def compute(L):
        seen.append(L)
        return np.array([1.0 + rho ** L])

    q, qf, trunc, Lf = compare_degrees(compute, 16, difference=lambda a, b: np.abs(a - b), error=lambda a: np.zeros(1),
                                       tol=tol, cap=2000)
    L = max(x for x in seen if x + degree_step(x) == Lf)  # the degree of q, with Lf = L + ΔL(L)
    assert L > 16 and trunc[0] <= tol
    true = abs(q[0] - 1.0)
    assert true <= trunc[0] <= TRUNCATION_FACTOR * true / (1 - rho ** degree_step(L)) * (1 + 1e-9)
    assert max(seen) <= 4 * L  # the extrapolation does not run far past the degree needed


def test_a_fixed_degree_is_not_raised_and_reports_its_truncation():
    q, qf, trunc, Lf = compare_degrees(lambda L: np.array([0.9 ** L]), 16, difference=lambda a, b: np.abs(a - b),
                                       error=lambda a: np.zeros(1), tol=1e-10)
    assert Lf == 16 + degree_step(16) and trunc[0] == pytest.approx(2 * (0.9 ** 16 - 0.9 ** Lf))


def test_auto_stops_when_the_difference_is_within_the_own_errors():
    """A higher degree cannot cure a precision limit: the degree is raised while the difference of two degrees
    exceeds their own errors (2^-16 against 1e-6), and no further once it does not (2^-20)."""
    seen = []

    def compute(L):
        seen.append(L)
        return np.array([0.5 ** L])

    q, *_ = compare_degrees(compute, 16, difference=lambda a, b: np.abs(a - b), error=lambda a: np.array([1e-6]),
                            tol=1e-10, cap=400)
    assert q[0] == 0.5 ** 20 and max(seen) == 20 + degree_step(20)


def test_a_reference_function_serves_the_comparison_and_a_raised_degree_is_computed_in_full():
    full, cheap = [], []

    def compute(L):
        full.append(L)
        return np.array([1.0 + 0.6 ** L])

    def reference(L, q):
        cheap.append(L)
        return np.array([1.0 + 0.6 ** L])

    q, qf, trunc, Lf = compare_degrees(compute, 16, difference=lambda a, b: np.abs(a - b), error=lambda a: np.zeros(1),
                                       tol=1e-8, cap=1000, reference=reference)
    assert trunc[0] <= 1e-8 and Lf in cheap and Lf not in full and max(full) > 16  # raised, q(L) in full


def test_auto_keeps_raising_while_the_own_error_falls_with_the_degree():
    """An own error that is resolution (it falls with L, here 2·0.8^L) is not precision: raised until it meets tol."""
    q, *_ = compare_degrees(lambda L: np.array([L]), 16, difference=lambda a, b: np.zeros(1),
                            error=lambda a: np.array([2 * 0.8 ** a[0]]), tol=1e-6, cap=1000)
    assert 2 * 0.8 ** q[0] <= 1e-6
