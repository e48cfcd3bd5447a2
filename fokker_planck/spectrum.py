"""The relaxation spectrum of the discretised generator 𝓛: its slowest nonzero eigenvalues.

The row of the l = 0 coefficient of 𝓛 is identically zero (mass is conserved), so

    𝓛 = [[0, 0], [g, 𝓛']]     (x = (x₀, x'), x₀ the l = 0 coefficient),

and spec(𝓛) = {0} ∪ spec(𝓛').  The zero eigenvalue is removed exactly, not by a shift,
so shift-invert at σ = 0 on 𝓛' finds the slowest relaxation rates λ₁, λ₂, … even when
|λ₁| is 10⁻⁷ of the fast rates (high energy barriers), where a shift near 0 of the full
𝓛 cannot separate λ₁ from the null eigenvalue.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as spla

from .arguments import integer
from .errors import InvalidParameterError
from .operators import FokkerPlanckOperator

__all__ = ["SpectrumResult", "relaxation_spectrum"]


@dataclass(frozen=True)
class SpectrumResult:
    """The slowest nonzero eigenvalues of 𝓛 (sorted by decreasing real part, i.e. slowest first)."""

    eigenvalues: np.ndarray
    relaxation_time: float
    residuals: np.ndarray  # backward errors ‖𝓛'v - λv‖ / (‖𝓛'‖₁‖v‖)
    converged: bool
    wall_time_s: float
    counters: dict
    message: str


def relaxation_spectrum(operator: FokkerPlanckOperator, *, k: int = 6, tol: float = 1e-12) -> SpectrumResult:
    """The ``k`` slowest nonzero eigenvalues by shift-invert Arnoldi on the deflated 𝓛'."""
    k = integer("k (number of eigenvalues)", k, minimum=1)
    n = operator.size - 1
    if k > n - 2:
        raise InvalidParameterError(f"k must be <= {n - 2} for lmax={operator.lmax}, got {k}")
    t0 = time.perf_counter()
    Gp = operator.matrix[1:, 1:].tocsc()
    lu = spla.splu(Gp, permc_spec="COLAMD")
    counter = {"solves": 0}

    def inv(v):
        counter["solves"] += 1
        if np.iscomplexobj(v):
            return lu.solve(np.ascontiguousarray(v.real)) + 1j * lu.solve(np.ascontiguousarray(v.imag))
        return lu.solve(v)

    op = spla.LinearOperator((n, n), matvec=inv, dtype=float)
    ncv = min(n - 1, max(2 * k + 1, 40))
    mu, vecs = spla.eigs(op, k=k, which="LM", ncv=ncv, tol=tol)
    lam = 1.0 / mu
    order = np.argsort(-lam.real, kind="stable")
    lam = lam[order]
    vecs = vecs[:, order]
    # backward error of each pair: ‖𝓛'v - λv‖ / (‖𝓛'‖₁ ‖v‖)
    gnorm = float(spla.onenormest(Gp))
    resid = np.array([np.linalg.norm(Gp @ vecs[:, i] - lam[i] * vecs[:, i]) / (gnorm * np.linalg.norm(vecs[:, i])) for i in range(k)])
    wall = time.perf_counter() - t0
    rate = -float(lam[0].real)
    converged = bool(np.all(resid < 1e-12) and rate > 0)
    return SpectrumResult(
        eigenvalues=lam,
        relaxation_time=1.0 / rate if rate > 0 else math.inf,
        residuals=resid,
        converged=converged,
        wall_time_s=wall,
        counters={"unknowns": n, "solves": counter["solves"]},
        message="shift-invert Arnoldi at 0 on the mass-deflated generator"
        + ("" if converged else "; backward errors above 1e-12 or a non-decaying mode"),
    )
