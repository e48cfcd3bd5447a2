"""Direct steady state of the discretised generator 𝓛.

Because every term of 𝓛 is a rotation generator applied to something, the row of the
l = 0 coefficient of the matrix is identically zero (mass is conserved), so the matrix
has the block form

    𝓛 = [[0, 0], [g, 𝓛']]     (x = (x₀, x'), x₀ the l = 0 coefficient).

* Steady state:  𝓛P = 0 with ∫P dA = 1.  Replacing the zero row by the mass functional
  gives a non-singular sparse system, solved by one sparse LU.

The relaxation spectrum, which uses the same block form, is in :mod:`fokker_planck.spectrum`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .operators import FokkerPlanckOperator

__all__ = ["SteadyStateResult", "steady_state"]


@dataclass(frozen=True)
class SteadyStateResult:
    """The outcome of :func:`steady_state`.

    ``coefficients`` (size,) of P∞; ``residual`` = ‖𝓛P∞‖_{L²(dA)} relative to ‖P∞‖;
    ``error_vs_exact`` = max over the grid of |P - P_exact| / max P_exact (None when no
    exact measure is known); ``min_density`` on the grid.
    """

    coefficients: np.ndarray = field(repr=False)
    converged: bool
    residual: float
    mass: float
    min_density: float
    error_vs_exact: float | None
    wall_time_s: float
    counters: dict
    message: str


def steady_state(operator: FokkerPlanckOperator, *, exact=None, rtol: float = 1e-10) -> SteadyStateResult:
    """Solve 𝓛P = 0, ∫P dA = 1 by one sparse LU (module docstring).

    ``exact``: a callable density of points (…, 3) to compare with (optional).
    ``converged`` means the relative residual is below ``rtol``.
    """
    t0 = time.perf_counter()
    basis = operator.basis
    # row 0 of the generator is identically zero: adding e₀e₀ᵀ imposes the mass
    A = (operator.matrix + sp.csr_matrix(([1.0], ([0], [0])), shape=operator.matrix.shape)).tocsc()
    rhs = np.zeros(operator.size)
    rhs[0] = 1.0 / (basis.radius**2 * math.sqrt(4.0 * math.pi))
    lu = spla.splu(A, permc_spec="COLAMD")
    x = lu.solve(rhs)
    wall = time.perf_counter() - t0
    res = operator.residual_norm(x) / basis.l2_norm(x)
    P = basis.synthesis(x)
    err = None
    if exact is not None:
        Pe = exact(basis.points)
        err = float(np.max(np.abs(P - Pe)) / np.max(np.abs(Pe)))
    converged = bool(np.isfinite(res) and res < rtol)
    return SteadyStateResult(
        coefficients=x,
        converged=converged,
        residual=float(res),
        mass=basis.mass(x),
        min_density=float(P.min()),
        error_vs_exact=err,
        wall_time_s=wall,
        counters={"unknowns": operator.size, "matrix_nnz": int(operator.matrix.nnz), "lu_nnz": int(lu.L.nnz + lu.U.nnz)},
        message="sparse LU of the generator with the mass constraint" + ("" if converged else f"; residual {res:.3g} above rtol {rtol:g}"),
    )
