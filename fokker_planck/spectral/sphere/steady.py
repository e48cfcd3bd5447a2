"""Direct steady state of the discretised generator 𝓛.

Because every term of 𝓛 is a rotation generator applied to something, the row of the
l = 0 coefficient of the matrix is identically zero (mass is conserved), so the matrix
has the block form

    𝓛 = [[0, 0], [g, 𝓛']]     (x = (x₀, x'), x₀ the l = 0 coefficient).

* Steady state:  𝓛P = 0 with ∫P dA = 1.  Replacing the zero row by the mass functional
  gives a non-singular sparse system, solved by one sparse LU.
* Symmetry blocks: when the matrix couples no two basis functions of different parity
  under a rotation by π about a coordinate axis (or of different order m, for a model
  symmetric about e₃), it is block diagonal in those labels and the right-hand side (the
  mass) lives in the block of B₀, so only that block is factored (:func:`symmetry_block`):
  a quarter of the unknowns for the rigid body, the same solution to round-off.  This is
  done only when the noise has rank ≥ 2 — the diffusion is then hypoelliptic and the
  invariant law unique, so no other block can hide a second zero eigenvalue; with rank
  < 2 the whole matrix is factored and its degeneracy reported.
* The parity path: when the π-rotations that commute with 𝓛 can be read off the model
  (:func:`fokker_planck.spectral.sphere.operator.parity_symmetries`, a proof from the operator, exact tests on
  ω's coefficients and S), the generator at degree L + 4 is assembled for the parity block of
  B₀ alone (:meth:`FokkerPlanckOperator.block_entries`), and every check is done on it.  Each is
  the full path's quantity, because the block's span V and its complement are both invariant
  (𝓛 commutes with the rotations, and so does the truncation to any degree):
  the solution lies in V (the right-hand side does, A maps V to V and the complement to
  itself, A is non-singular); the residual ‖𝓛x‖ has no component off V; in the truncation
  estimate G_hl x, y = -G_hh⁻¹ G_hl x and G_lh y lie in the block at degree L + 4 (G_hh maps
  the block to itself; a singular G_hh on the complement alone does not enter y); the rounding
  perturbations δ are built on the pattern of |A||x| anyway, which lies in V.  The factor is
  LAPACK's band LU with partial pivoting when the block, ordered by (m, l, part), is narrow
  enough for it to be cheap (the generator couples only orders m ± 3), else SuperLU; a model
  without such a symmetry (an oblique field, a general inertia tensor, anisotropic noise with
  cross terms, a non-quadratic h) takes the full path above.

The relaxation spectrum, which uses the same block form, is in :mod:`fokker_planck.spectral.sphere.spectrum`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg import lapack

from fokker_planck.checks import real
from fokker_planck.geometry.harmonics import SpectralLayout
from fokker_planck.errors import SolverError
from fokker_planck.spectral.sphere.operator import FokkerPlanckOperator, parity_labels
from fokker_planck.geometry.resolution import Resolution, check_resolution
from fokker_planck.threads import limit_threads

__all__ = ["SteadyStateResult", "steady_state", "factor_deflated", "rounding_sensitivity", "symmetry_block", "truncation_error"]


#: a known exact law may differ from a converged steady state by at most this many times rtol in the max norm (the
#: checks bound an L²-relative error; the factor covers the change of norm): beyond it the result is NOT CONVERGED
EXACT_LAW_SLACK = 10.0


@dataclass(frozen=True)
class SteadyStateResult:
    """The outcome of :func:`steady_state`.

    ``coefficients`` (size,) of P∞ in the real basis of degree ≤ ``lmax``;
    ``residual`` = ‖𝓛P∞‖_{L²(dA)} / ‖P∞‖_{L²(dA)}; ``resolution`` the check of
    :mod:`fokker_planck.geometry.resolution` (spectral tail of P∞ and its sign on the grid);
    ``error_vs_exact`` = max over the grid of |P - P_exact| / max P_exact (None when no
    exact measure is known); ``min_density`` = min P on the grid.  "The grid" is the basis's
    Gauss grid (nlat × nphi, :attr:`SphereBasis.points`), where P is evaluated by
    :meth:`SphereBasis.grid_values`.

    ``converged`` is True only when the number is right to ``tolerance``: the residual is
    below it, the result is resolved (tail ≤ tolerance, no negative density beyond it, and
    the estimated truncation error :func:`truncation_error` ≤ tolerance) and well
    conditioned (:func:`rounding_sensitivity` ≤ tolerance; high barriers between wells are
    where it is not), and, when an exact law is known, within :data:`EXACT_LAW_SLACK` × tolerance
    of it.  ``counters`` holds both estimates, the unknowns and those factored, the
    stored entries of the generator among the unknowns it was assembled for (degree ≤ lmax;
    the parity block alone on the parity path) and of the factors.
    """

    coefficients: np.ndarray = field(repr=False)
    converged: bool
    residual: float
    mass: float
    min_density: float
    error_vs_exact: float | None
    resolution: Resolution
    lmax: int
    tolerance: float
    wall_time_s: float
    counters: dict
    message: str


def _singular_message(operator: FokkerPlanckOperator) -> str:
    noise = operator.model.noise
    cause = operator.numerical_degeneracy()
    if cause is not None:
        return f"the generator is singular to working precision at lmax {operator.lmax}: {cause}"
    return (
        f"the generator has more than one zero eigenvalue at lmax {operator.lmax}: the invariant law is not unique "
        f"(noise of rank {noise.rank}"
        + (", fewer than the 2 independent directions that make the process ergodic" if noise.rank < 2 else "")
        + "; there are conserved quantities), so the steady state depends on the initial law: evolve from one instead"
    )


#: statistical condition estimation: perturbations of this many units of round-off times |A||x|
ROUNDING_FACTOR = 16.0


def rounding_sensitivity(lu, A: sp.spmatrix, x: np.ndarray, *, draws: int = 2) -> float:
    """How far rounding-size perturbations of A x = b move x: max over ``draws`` of ‖A⁻¹δ‖/‖x‖.

    δ = 16 ε s∘(|A||x|) with pseudo-random signs s (fixed, :func:`random_signs`), the size and the sparsity
    pattern of the backward error of a sparse LU (statistical condition estimation,
    C. S. Kenney, A. J. Laub, SIAM J. Matrix Anal. Appl. 15 (1994) 36).  Because δ keeps the
    pattern of |A||x|, a slow mode that symmetry decouples from the solution (the odd mode
    between two symmetric wells) is not excited, as it is not by the LU's own rounding.
    """
    return _sensitivity(lu.solve, abs(A) @ np.abs(x), x, draws=draws)


def _norm(v: np.ndarray) -> float:
    """‖v‖₂ of a real vector (n,): np.linalg.norm's own arithmetic (√(v·v)) without its Python layer."""
    return math.sqrt(float(v.dot(v)))


def random_signs(n: int, draws: int) -> np.ndarray:
    """Signs ±1 of shape (n, draws), pseudo-random and fixed (the same in every process): bit 63 of
    SplitMix64 (S. Vigna's finaliser of a Weyl sequence, as in Steele, Lea and Flood, OOPSLA 2014)
    of the counter draw·n + i + 1.

    What statistical condition estimation needs of its signs is only that they be independent of
    the matrix: a sign pattern that followed its structure (alternating signs against a parity
    block, say) could miss or single out a mode.  A fixed seed of numpy's PCG64 gives exactly that
    guarantee and no more (the matrix does not know the seed); so does this hash, whose output
    bits pass the same statistical test batteries, at a fraction of the cost of a generator's
    first construction in a process (0.25 ms, half the rest of the check)."""
    k = np.arange(1, n * draws + 1, dtype=np.uint64).reshape(draws, n).T
    z = k * np.uint64(0x9E3779B97F4A7C15)  # (modulo 2⁶⁴)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z ^= z >> np.uint64(31)
    return 1.0 - 2.0 * (z >> np.uint64(63)).astype(float)


def _sensitivity(solve, ax: np.ndarray, x: np.ndarray, *, draws: int = 2) -> float:
    """:func:`rounding_sensitivity` from ``solve`` (applies A⁻¹ to a vector or to columns) and ax = |A||x|;
    the signs: :func:`random_signs`."""
    return _response(solve, (ROUNDING_FACTOR * np.finfo(float).eps) * ax, x, draws=draws)


def _response(solve, size: np.ndarray, x: np.ndarray, *, draws: int = 2) -> float:
    """max over ``draws`` of ‖A⁻¹δ‖/‖x‖ for δ = s∘``size`` (signs s: :func:`random_signs`)."""
    if not draws:
        return 0.0
    delta = random_signs(x.size, draws) * size[:, None]
    y = solve(delta)
    moved = np.sqrt((y * y).sum(axis=0))  # (np.linalg.norm(y, axis=0), without its Python layer)
    return float(moved.max() / _norm(x))  # (numpy's division: x = 0 gives inf or nan, as np.linalg.norm did, not an exception)


#: the unit round-off of the extended precision of the refinement (2⁻⁶⁴ for x86-64's 80-bit long double; where
#: long double is double, refinement cannot go below double precision and its estimate says so)
EXTENDED_EPS = float(np.finfo(np.longdouble).eps)
#: at most this many steps of iterative refinement
REFINEMENT_STEPS = 10


@dataclass(frozen=True)
class Refinement:
    """The outcome of :func:`refine`: ``x`` (the refined solution, double), ``steps`` taken, ``correction``
    ‖d‖/‖x‖ of the last correction (the error of the iterate it was computed from: :func:`refine`),
    ``entries`` the estimated error from the precision of the matrix entries, ``error`` the sum of both
    and of the final rounding to double (the precision part of the error estimate), ``contracted``:
    whether the first correction was accepted and the corrections then decreased (the LU contracts:
    rounding sensitivity ≲ ½); they stop at the floor that the extended precision's residuals and
    entries leave, about s·u_ext/ε."""

    x: np.ndarray
    steps: int
    correction: float
    entries: float
    error: float
    contracted: bool


def refine(lu, A: sp.csr_matrix, b: np.ndarray, x: np.ndarray, *,
           exact_entries: sp.csr_matrix | None, sensitivity: float) -> Refinement:
    """Iterative refinement of A x = b with residuals in extended precision (docs/maths.md §9.2).

    ``A`` (double, the matrix ``lu`` factors), ``exact_entries``: A's entries computed in long double
    (the same formulas, :meth:`FokkerPlanckOperator.block_entries`) or None when only the double
    values exist.  Each step computes r = b - A_ext x in long double with x kept in long double and
    adds d = LU⁻¹ r.  The LU contracts the error by about the rounding sensitivity s per step (the
    error of d as an approximation of A⁻¹ r), so while s < ½ the iterates converge to the solution of
    A_ext x = b, and ‖d‖ estimates the error of the iterate it corrects.

    The error left is then that of the entries themselves: A_ext - A_exact.  The long-double
    assembly performs the double assembly's operations at the unit u_ext instead of ε, so its
    entry errors are those of the double assembly, E = A - A_ext (known to u_ext), scaled by
    u_ext/ε; their effect on x is estimated as in :func:`rounding_sensitivity`, with
    δ = (u_ext/ε) s∘(|E||x|) (row sums of |E||x|, which bound Σ_j E_ij x_j whatever its signs).
    Without long-double entries the entries are known to double precision only: that part is
    the rounding sensitivity s itself (16 ε |A||x|, as for the LU's own backward error).
    """
    ld = np.longdouble
    Al = A.astype(ld) if exact_entries is None else exact_entries
    bl = b.astype(ld)
    xl = x.astype(ld)
    nx = _norm(x)
    steps, last, first = 0, math.inf, math.inf
    while steps < REFINEMENT_STEPS:
        r = bl - Al @ xl
        d = lu.solve(np.asarray(r, dtype=float))
        nu = _norm(d) / nx
        if not math.isfinite(nu) or nu > 0.5 * last:
            last = nu  # (the error estimate of the current iterate)
            break  # no contraction: the LU's solves are too inaccurate (s ≳ ½), or d is round-off
        xl += d
        steps += 1
        first = nu if steps == 1 else first
        last = nu
        if nu <= 4.0 * EXTENDED_EPS:
            break
    contracted = steps >= 2 and last <= 0.5 * first or last <= 64.0 * EXTENDED_EPS
    xr = np.asarray(xl, dtype=float)
    if exact_entries is None:
        entries = sensitivity
    else:
        E = abs(A.astype(ld) - exact_entries)
        size = np.asarray(E @ np.abs(xl), dtype=float) * (EXTENDED_EPS / np.finfo(float).eps)
        entries = _response(lu.solve, size, xr)
    eps = float(np.finfo(float).eps)
    error = last + entries + eps
    # without contraction the iterates are no better than the LU's own solve: its sensitivity bounds them too
    return Refinement(x=xr, steps=steps, correction=last, entries=entries,
                      error=error if contracted else max(error, sensitivity), contracted=contracted)


#: degrees above lmax that the truncation-error estimate brings in
TRUNCATION_PROBE_DEGREES = 4


def truncation_error(Ghh: sp.spmatrix, Ghl, Glh, x: np.ndarray, solve, *,
                     degrees: np.ndarray | None = None, lmax: int = 0) -> float:
    """Estimate ‖x_∞ - x_L‖/‖x_L‖ from one block Gauss–Seidel step towards the steady state at
    :data:`TRUNCATION_PROBE_DEGREES` = 4 more degrees.  The degrees above L driven by x_L,
    y = -G_hh⁻¹ G_hl x, feed back into the kept ones as δ = -𝓛_L⁻¹ G_lh y (``solve`` applies 𝓛_L⁻¹
    with the mass row, which G_lh leaves 0): e₄ = ‖(δ, y)‖/‖x‖ estimates ‖x_{L+4} - x_L‖/‖x_L‖.

    The degrees beyond L + 4 add to it.  With spectral (geometric) convergence each pair of degrees
    carries q times the previous one, q = ‖y₃₄‖/‖y₁₂‖ (y's parts of degree L + 3, L + 4 and L + 1,
    L + 2; ``degrees``: the degree of each of y's coordinates, ``lmax`` = L), so the rest sums to
    ‖y₃₄‖ q/(1 - q) (docs/calibration-steady.md: with two degrees and no rest the estimate was
    0.8 of the truth where the coefficients decay slowly); q ≥ 1 (no decay yet) gives inf.
    Without ``degrees``: e₄ alone.

    Where the drift is strong against the noise (high Péclet number), that feedback makes the
    truncation error far larger than the spectral tail of x itself (450× in a case found by
    review), so the tail alone does not certify the solution.  ``Ghl`` and ``Glh`` need only ``@``.
    """
    if Ghh.shape[0] == 0:
        return 0.0
    try:
        solve_hh = spla.splu(sp.csc_matrix(Ghh), permc_spec="COLAMD").solve
    except RuntimeError:
        return math.inf
    return _truncation(solve_hh, Ghl, Glh, x, solve, degrees, lmax)


def _truncation(solve_hh, Ghl, Glh, x: np.ndarray, solve, degrees: np.ndarray | None = None,
                lmax: int = 0) -> float:
    """:func:`truncation_error` from ``solve_hh`` (applies G_hh⁻¹)."""
    y = -solve_hh(Ghl @ x)
    delta = solve(-(Glh @ y))
    nx = _norm(x)
    est = math.sqrt(float((delta**2).sum() + (y**2).sum())) / nx
    if degrees is not None and est > 0:
        near, far = _norm(y[degrees <= lmax + 2]), _norm(y[degrees > lmax + 2])
        q = far / near if near > 0 else (0.0 if far == 0 else math.inf)
        est = est + far / nx * q / (1.0 - q) if q < 1.0 else math.inf
    return est if math.isfinite(est) else math.inf


def _has_second_zero_eigenvalue(lu, A: sp.spmatrix) -> bool:
    """Whether 𝓛' (the generator without its mass row) has an eigenvalue 0 to round-off.

    The bordered matrix [[1, 0], [g, 𝓛']] has the eigenvalues {1} ∪ spec(𝓛'), so a few steps
    of inverse iteration with its LU give 1/|λ_min(𝓛')|.  Only degenerate noise (rank < 2) can
    leave more than one invariant law (fixed points where the noise vanishes, conserved
    quantities), and an LU need not fail for it: the eigenvalue is 0 only to round-off.
    """
    n = lu.shape[0]
    z = np.random.default_rng(1).standard_normal(n)
    for _ in range(8):
        z = lu.solve(z / np.linalg.norm(z))
    grow = float(np.linalg.norm(lu.solve(z / np.linalg.norm(z))))
    norm = float(abs(A).sum(axis=0).max())
    return not grow * np.finfo(float).eps * norm < 1e-3


def factor_deflated(operator: FokkerPlanckOperator, matrix: sp.spmatrix):
    """Sparse LU of a matrix built from 𝓛, with a singular factor reported as :class:`SolverError`."""
    try:
        return spla.splu(sp.csc_matrix(matrix), permc_spec="COLAMD")
    except RuntimeError as exc:  # SuperLU: "Factor is exactly singular"
        if "singular" in str(exc).lower():
            raise SolverError(_singular_message(operator)) from None
        raise


def _symmetry_labels(l: np.ndarray, m: np.ndarray, part: np.ndarray) -> tuple[np.ndarray, ...]:
    """The labels of :func:`symmetry_block` of the real basis functions (l, m, part): the three parities of
    :func:`fokker_planck.spectral.sphere.operator.parity_labels` and m (the block is their intersection, in any order)."""
    return (*parity_labels(l, m, part), m)


#: the generator of the rotations about e₃ (R(φ) = exp(φJ))
_J3 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


def axially_symmetric(model, poly) -> bool:
    """Whether 𝓛 commutes with every rotation about e₃, read off the model exactly (as
    :func:`fokker_planck.spectral.sphere.operator.parity_symmetries` for the π-rotations): then the Galerkin matrix
    couples only equal orders m (a rotation by φ multiplies the pair (cos mφ', sin mφ') by a
    rotation of angle mφ, and distinct m are distinct characters of the circle group).

    By the proof of :func:`~fokker_planck.spectral.sphere.operator.parity_symmetries`, 𝓛 commutes with R(φ) = exp(φJ) for all φ when ω is
    equivariant and S is invariant; differentiating at φ = 0, with ω_j = w0_j + W1_ja Π_a +
    W2_jab Π_a Π_b: J w0 = 0, [J, W1] = 0, [J, S] = 0 and the symmetrised part in (a, b) of
    J_jk W2_kab + J_ac W2_jcb + J_bc W2_jac vanishes.  J has entries 0 and ±1, so each is a
    sum of at most six of the coefficients with signs, tested == 0: a false "no" only costs
    speed; a sum that rounds to 0 although its terms differ is a model whose asymmetry is below
    the coefficients' own rounding (treated as exact, a perturbation of ω of relative size ε, not
    of the matrix entries).  ``poly``: :meth:`Model.omega_polynomial`; None (a non-quadratic h): False."""
    if poly is None:
        return False
    w0, W1, W2 = (np.asarray(a, dtype=float) for a in poly)
    S = model.noise.covariance
    J = _J3
    d2 = (np.einsum("jk,kab->jab", J, W2) + np.einsum("ac,jcb->jab", J, W2)
          + np.einsum("bc,jac->jab", J, W2))
    return bool(not np.any(J @ w0) and not np.any(J @ W1 - W1 @ J) and not np.any(J @ S - S @ J)
                and not np.any(d2 + d2.transpose(0, 2, 1)))


#: couplings below this many units of round-off, times the largest entry and the entries per row, are taken to be
#: the round-off of the assembly of a general h when symmetry labels are read off the matrix (:func:`_respected`)
LABEL_ROUNDOFF_UNITS = 1e3


def _block_of(labels, rows: np.ndarray, cols: np.ndarray,
              vals: np.ndarray | None = None) -> np.ndarray | None:
    """Where every label that the entries (rows, cols) respect equals that of index 0; None if everywhere.
    With ``vals``, entries at round-off (:func:`_respected`) do not count."""
    if vals is not None:
        big = np.abs(vals) > _roundoff_level(rows, vals)
        rows, cols = rows[big], cols[big]
    keep = np.ones(labels[0].size, dtype=bool)
    for label in labels:
        if np.array_equal(label[rows], label[cols]):
            keep &= label == label[0]
    return None if keep.all() else np.flatnonzero(keep)


def _roundoff_level(rows: np.ndarray, vals: np.ndarray) -> float:
    """:data:`LABEL_ROUNDOFF_UNITS` · k · ε · max |A| (k the most entries of a row).

    Why it is safe.  Where the exact operator has a symmetry, an entry of the assembled matrix that
    couples two labels is the rounding of a sum that is exactly 0: of at most k' products, each at
    most max |A| · g in size (g the growth of the monomial products of a general h, a few units), so
    it is below k' g ε max |A|, far below this level (k' ≤ k here, and 10³ covers g).  The level is
    machine independent to a factor 1 ± 10⁻¹³ (ε and max |A|), so no round-off entry decides the
    pattern.  A true coupling below it is dropped from the factored block, but not from the residual
    ‖𝓛x‖, which is computed with every entry: were the dropped couplings to matter, the residual
    would show it (they move the solution by at most ‖A⁻¹‖ times the same residual)."""
    if not vals.size:
        return 0.0
    k = int(np.bincount(rows).max())
    return LABEL_ROUNDOFF_UNITS * k * float(np.finfo(float).eps) * float(np.abs(vals).max())


def symmetry_block(matrix: sp.csr_matrix, lmax: int) -> np.ndarray | None:
    """Indices of the block of B₀ when ``matrix`` respects one of the symmetry labels below, else None.

    Labels of the real basis function (l, m, part): its sign under the rotation by π about
    e₃ ((-1)^m), about e₁ ((-1)^(l+m+part)), about e₂ (the product), and its order m
    (rotations about e₃).  A label is respected when every stored entry above round-off
    (:func:`_roundoff_level`, relative to the largest) joins two equal labels; the block is where
    every respected label equals that of B₀ (l = m = 0).  (The solver reads the symmetries of a
    quadratic h off the model instead: :func:`axially_symmetric`, :func:`~fokker_planck.spectral.sphere.operator.parity_symmetries`.)
    """
    G = sp.csr_matrix(matrix)
    rows = np.repeat(np.arange(G.shape[0]), np.diff(G.indptr))
    return _block_of(_symmetry_labels(*SpectralLayout(lmax).arrays), rows, G.indices, G.data)


class _Coupling:
    """The block G[rows, cols] of a sparse matrix G, applied without extracting it: v ↦ (G z)[rows], z = v on cols."""

    def __init__(self, G: sp.csr_matrix, rows: np.ndarray, cols: np.ndarray) -> None:
        self.G, self.rows, self.cols = G, rows, cols

    def __matmul__(self, v: np.ndarray) -> np.ndarray:
        z = np.zeros(self.G.shape[1])
        z[self.cols] = v
        return (self.G @ z)[self.rows]


def _submatrix(rows: np.ndarray, cols: np.ndarray, vals: np.ndarray, position: np.ndarray, n: int, extra=None) -> sp.csc_matrix:
    """The entries (rows, cols, vals) whose two ends have a ``position`` ≥ 0, at those positions (n × n, csc),
    plus ``extra`` = (i, j, value) entries; duplicates summed."""
    pr, pc = position[rows], position[cols]
    ok = (pr >= 0) & (pc >= 0)
    r, c, v = pr[ok], pc[ok], vals[ok]
    if extra is not None:
        r, c, v = (np.concatenate([a, [b]]) for a, b in zip((r, c, v), extra))
    return sp.csc_matrix((v, (r, c)), shape=(n, n))


@dataclass(frozen=True)
class _System:
    """The factored bordered generator and its checks, on the working coordinates ``index``
    (indices into the layout of degree L, increasing, B₀ first) of the steady state.

    ``sub``: the positions (in the working coordinates) of the unknowns factored, B₀ first;
    ``lu``: the factor of A = 𝓛 + e₀e₀ᵀ on them (``solve``); ``A``: A as a sparse matrix where it
    exists (the full system); ``abs_times(v)``: |A| v; ``residual(x)``: ‖𝓛x‖ over the working
    coordinates (x on them); ``truncation(x, solve)``: :func:`truncation_error`; ``nnz`` and
    ``lu_nnz``: the stored entries of 𝓛 among the working coordinates and of the factors;
    ``csr()``: A (the matrix factored) as a csr matrix, for :func:`refine`."""

    index: np.ndarray
    sub: np.ndarray
    lu: object
    A: sp.spmatrix | None
    abs_times: object
    residual: object
    truncation: object
    nnz: int
    lu_nnz: int
    csr: object


def _full_system(operator: FokkerPlanckOperator, GK: sp.csr_matrix, K: int) -> _System:
    """The system on all coefficients of degree ≤ L, from the assembled generator GK at degree K = L + 4.

    The blocks are read off its entries (no sparse slicing): lo, the degrees ≤ L, in increasing
    order (both layouts are m-major, cosine then sine), so the L-layout index of lo[i] is i.  The
    symmetry block of B₀ (of a general h: from the entries above round-off, :func:`_roundoff_level`) is factored when the
    noise has rank ≥ 2."""
    L = operator.lmax
    n, nK = operator.size, GK.shape[0]
    layout_K = SpectralLayout(K)
    lo = layout_K.restriction(L)
    hi = np.flatnonzero(layout_K.arrays[0] > L)
    rows = np.repeat(np.arange(nK), np.diff(GK.indptr))
    cols, vals = GK.indices, GK.data
    to_low = np.full(nK, -1)
    to_low[lo] = np.arange(n)
    # A = 𝓛 + e₀e₀ᵀ: row 0 of the generator is identically zero, and adding e₀e₀ᵀ imposes the mass
    rl, cl = to_low[rows], to_low[cols]
    in_low = (rl >= 0) & (cl >= 0)
    block = None
    # a quadratic h on this path has no symmetry that the labels see (one about e₃, of any angle, includes
    # the π-rotation, which would have taken the parity path); a general h's is read off the entries
    # above round-off (_roundoff_level)
    if operator.model.noise.rank >= 2 and operator.omega_poly is None:
        labels = _symmetry_labels(*SpectralLayout(L).arrays)
        block = _block_of(labels, rl[in_low], cl[in_low], vals[in_low])
    kept = np.arange(n) if block is None else block
    position = np.full(nK, -1)
    position[lo[kept]] = np.arange(kept.size)
    A = _submatrix(rows, cols, vals, position, kept.size, extra=(0, 0, 1.0))
    lu = factor_deflated(operator, A)

    def residual(x: np.ndarray) -> float:
        xK = np.zeros(nK)
        xK[lo] = x
        return float(np.linalg.norm((GK @ xK)[lo]))

    to_high = np.full(nK, -1)
    to_high[hi] = np.arange(hi.size)
    Ghh = _submatrix(rows, cols, vals, to_high, hi.size)
    return _System(index=np.arange(n), sub=kept, lu=lu, A=A, abs_times=lambda v: abs(A) @ v, residual=residual,
                   truncation=lambda x, solve: truncation_error(
                       Ghh, _Coupling(GK, hi, lo), _Coupling(GK, lo, hi), x, solve,
                       degrees=layout_K.arrays[0][hi], lmax=L),
                   nnz=int(np.count_nonzero(in_low)), lu_nnz=int(lu.L.nnz + lu.U.nnz),
                   csr=lambda: sp.csr_matrix(A))


class _Entries:
    """A sparse (n_rows, n_cols) matrix as its entries (rows, cols, vals), no two at one place:
    ``@`` and |·| ``@`` by bincount (no sparse-matrix object)."""

    def __init__(self, rows: np.ndarray, cols: np.ndarray, vals: np.ndarray, shape: tuple[int, int]) -> None:
        self.rows, self.cols, self.vals, self.shape = rows, cols, vals, shape

    def __matmul__(self, v: np.ndarray) -> np.ndarray:
        return np.bincount(self.rows, weights=self.vals * v[self.cols], minlength=self.shape[0])

    def abs_times(self, v: np.ndarray) -> np.ndarray:
        return np.bincount(self.rows, weights=np.abs(self.vals) * v[self.cols], minlength=self.shape[0])

    def part(self, rows: slice, cols: slice) -> "_Entries":
        """The entries in the index ranges ``rows`` × ``cols`` (slices with start and stop), shifted to them."""
        ok = (self.rows >= rows.start) & (self.rows < rows.stop) & (self.cols >= cols.start) & (self.cols < cols.stop)
        return _Entries(self.rows[ok] - rows.start, self.cols[ok] - cols.start, self.vals[ok], (rows.stop - rows.start, cols.stop - cols.start))


def _summed(rows: np.ndarray, cols: np.ndarray, vals: np.ndarray, n: int) -> _Entries:
    """Entries of an n × n matrix with duplicates summed and the round-off of cancellations
    (below 1e-15 of the largest, as :func:`fokker_planck.spectral.sphere.operator._prune`) dropped."""
    k, v = _sum_duplicates(rows * n + cols, vals)
    return _Entries(k // n, k % n, v, (n, n))


def _sum_duplicates(key: np.ndarray, vals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sorted distinct keys, the sums of their values): one stable sort, the sums in the input order of each
    key's values, and sums below 1e-15 of the largest (the round-off of cancellations) dropped."""
    order = np.argsort(key, kind="stable")
    key = key[order]
    first = np.flatnonzero(np.concatenate([[True], key[1:] != key[:-1]]))
    v = np.add.reduceat(vals[order], first) if first.size else vals[:0]
    k = key[first]
    keep = np.abs(v) >= 1e-15 * max(1.0, float(np.abs(v).max(initial=0.0)))
    return k[keep], v[keep]


def _summed_blocks(rows: np.ndarray, cols: np.ndarray, vals: np.ndarray, n: int, nl: int) -> tuple[_Entries, ...]:
    """:func:`_summed` of an n × n matrix, split at index ``nl`` into its blocks (G_ll, G_lh, G_hl, G_hh),
    each shifted to its own indices: one stable sort by (block, row, column), so each block's entries
    are those of :func:`_summed`, in the same order, with the same sums and the same dropped round-off."""
    group = (rows >= nl).astype(np.int64) * 2 + (cols >= nl)
    k, v = _sum_duplicates((group * n + rows) * n + cols, vals)
    cut = np.searchsorted(k, np.arange(1, 4) * (n * n))
    rc, c = np.divmod(k, n)
    r = rc % n
    nh = n - nl
    out = []
    for g, (lo, hi) in enumerate(zip(np.concatenate([[0], cut]), np.concatenate([cut, [k.size]]))):
        r0, c0 = (nl if g >= 2 else 0), (nl if g % 2 else 0)
        out.append(_Entries(r[lo:hi] - r0, c[lo:hi] - c0, v[lo:hi], (nh if g >= 2 else nl, nh if g % 2 else nl)))
    return tuple(out)


def _generator_blocks(ext: FokkerPlanckOperator, order: np.ndarray, labels, nl: int) -> tuple[_Entries, ...]:
    """The generator's entries between the basis functions ``order`` (labels (l, m, part) of each),
    summed and split at ``nl`` (:func:`_summed_blocks` of :meth:`FokkerPlanckOperator.block_entries`)."""
    return _summed_blocks(*ext.block_entries(order), order.size, nl)


#: the band LU (LAPACK gbtrf) is used while its work n·kl·(kl + ku) stays below this; else SuperLU
BAND_WORK_LIMIT = 2.5e7


class _BandLU:
    """LU with partial pivoting (LAPACK gbtrf) of a sparse matrix, in an ordering ``perm`` of its
    unknowns (perm[i]: the unknown in place i) that makes it banded; ``solve`` as SuperLU's."""

    def __init__(self, E: _Entries, perm: np.ndarray, inv: np.ndarray, kl: int, ku: int) -> None:
        n = E.shape[0]
        r, c = inv[E.rows], inv[E.cols]
        ab = np.zeros((2 * kl + ku + 1, n), order="F")
        ab[kl + ku + r - c, c] = E.vals
        self.lub, self.piv, info = lapack.dgbtrf(ab, kl, ku, overwrite_ab=1)
        if info < 0:
            raise AssertionError(f"LAPACK dgbtrf: argument {-info} is invalid")
        self.singular = info > 0  # U has an exact zero on its diagonal
        self.perm, self.kl, self.ku, self.shape = perm, kl, ku, (n, n)
        self.nnz = int(np.count_nonzero(self.lub))

    def solve(self, b: np.ndarray) -> np.ndarray:
        xb, info = lapack.dgbtrs(self.lub, self.kl, self.ku, b[self.perm], self.piv)
        x = np.empty_like(xb)
        x[self.perm] = xb
        return x


def _factor(E: _Entries, l: np.ndarray, m: np.ndarray, part: np.ndarray):
    """A factor of the square matrix E (unknowns labelled (l, m, part)) with ``solve``, or None when
    it is exactly singular: the band LU in the order (m, l, part) — the generator couples only
    nearby orders, so the bandwidth is about one order's worth of unknowns — when that is cheap
    (:data:`BAND_WORK_LIMIT`), else SuperLU (COLAMD)."""
    n = E.shape[0]
    perm = np.lexsort((part, l, m))
    inv = np.empty(n, dtype=np.int64)
    inv[perm] = np.arange(n)
    d = inv[E.rows] - inv[E.cols]
    kl, ku = int(max(d.max(initial=0), 0)), int(max(-d.min(initial=0), 0))
    if n * kl * (kl + ku) <= BAND_WORK_LIMIT:
        lu = _BandLU(E, perm, inv, kl, ku)
        return None if lu.singular else lu
    try:
        lu = spla.splu(sp.csc_matrix((E.vals, (E.rows, E.cols)), shape=E.shape), permc_spec="COLAMD")
    except RuntimeError as exc:  # SuperLU: "Factor is exactly singular"
        if "singular" in str(exc).lower():
            return None
        raise
    return _SuperLUFactor(lu)


class _SuperLUFactor:
    """A SuperLU factor with the count of its stored entries (``nnz``, as :class:`_BandLU`'s): scipy's
    SuperLU objects take no new attributes."""

    def __init__(self, lu) -> None:
        self.solve = lu.solve
        self.nnz = int(lu.L.nnz + lu.U.nnz)


def _parity_system(operator: FokkerPlanckOperator, ext: FokkerPlanckOperator, block_K: np.ndarray) -> _System:
    """The system on the parity block of B₀ (:attr:`FokkerPlanckOperator.parity_block` of the
    generator at degree L + 4, ``ext``), assembled for that block alone (module docstring).

    The block's basis functions are numbered degrees ≤ L first (both in increasing layout order),
    so its generator G_b (duplicates summed, round-off of cancellations dropped) has the blocks
    [[G_ll, G_lh], [G_hl, G_hh]] and A = G_ll + e₀e₀ᵀ.  When the model is symmetric about e₃
    (:func:`axially_symmetric`) the block couples equal orders only, and only B₀'s order, m = 0,
    is factored.  The factors: :func:`_factor`."""
    L = operator.lmax
    lK = ext.basis.l[block_K]
    low = lK <= L
    order = np.concatenate([block_K[low], block_K[~low]])
    nl, nb = int(np.count_nonzero(low)), order.size
    lab = [a[order] for a in (ext.basis.l, ext.basis.m, ext.basis.part)]
    l, m, part = (a[:nl] for a in lab)
    index = SpectralLayout(L).index(l, m, part)  # the working coordinates in the layout of degree L
    Gll, Glh, Ghl, Ghh = _generator_blocks(ext, order, lab, nl)
    # within the block, the order m when the model is symmetric about e₃ (read off the model, not the entries)
    axial = axially_symmetric(operator.model, operator.omega_poly)
    sub = np.flatnonzero(m == m[0]) if axial else None
    if sub is None:
        sub = np.arange(nl)
        r, c, v = Gll.rows, Gll.cols, Gll.vals
    else:
        position = np.full(nl, -1)
        position[sub] = np.arange(sub.size)
        r, c = position[Gll.rows], position[Gll.cols]
        ok = (r >= 0) & (c >= 0)
        r, c, v = r[ok], c[ok], Gll.vals[ok]
    # A = 𝓛 + e₀e₀ᵀ: row 0 of the generator stores nothing (every term is a rotation generator applied to something)
    A = _Entries(np.concatenate([r, [0]]), np.concatenate([c, [0]]), np.concatenate([v, [1.0]]), (sub.size, sub.size))
    lu = _factor(A, l[sub], m[sub], part[sub])
    if lu is None:
        raise SolverError(_singular_message(operator))

    def truncation(x: np.ndarray, solve) -> float:
        if nb == nl:
            return 0.0
        lu_hh = _factor(Ghh, *(a[nl:] for a in lab))
        if lu_hh is None:
            return math.inf
        return _truncation(lu_hh.solve, Ghl, Glh, x, solve, lab[0][nl:], L)

    return _System(index=index, sub=sub, lu=lu, A=None, abs_times=A.abs_times, residual=lambda x: _norm(Gll @ x),
                   truncation=truncation, nnz=int(Gll.vals.size), lu_nnz=lu.nnz,
                   csr=lambda: sp.csr_matrix((A.vals, (A.rows, A.cols)), shape=A.shape))


#: refine when the rounding sensitivity of the plain LU solve exceeds this fraction of the tolerance, or
#: REFINE_FLOOR: below it the sensitivity (16 ε perturbations, ~100× the LU's own error) is itself the estimate,
#: above it the refined estimate is the tighter one (docs/calibration-steady.md)
REFINE_ABOVE = 0.1
REFINE_FLOOR = 1e-12
_EXTENDED_NAME = ("double" if EXTENDED_EPS >= np.finfo(float).eps
                  else f"long-double (unit {EXTENDED_EPS:.2g})")


def _extended_entries(operator: FokkerPlanckOperator, system: _System) -> sp.csr_matrix | None:
    """A = 𝓛 + e₀e₀ᵀ on the factored unknowns with entries in long double
    (:meth:`FokkerPlanckOperator.block_entries`), or None when only double values exist (a general h)
    or long double is double."""
    if not operator.extended_precision_entries or EXTENDED_EPS >= np.finfo(float).eps:
        return None
    r, c, v = operator.block_entries(system.index[system.sub], dtype=np.longdouble)
    m = system.sub.size
    vals = np.concatenate([v, [np.longdouble(1)]])
    ij = (np.concatenate([r, [0]]), np.concatenate([c, [0]]))
    return sp.csr_matrix((vals, ij), shape=(m, m), dtype=np.longdouble)


def _precision_message(sensitivity: float, refined: Refinement | None, rtol: float) -> str:
    """Why the precision part of the error estimate exceeds ``rtol``."""
    head = (f"ill-conditioned: rounding errors of double precision move the LU solution by {sensitivity:.2g} "
            "(relative; metastable states: the relaxation between wells is too slow for the arithmetic to fix "
            "their populations)")
    if refined is None:
        return head
    if not refined.contracted:
        return (head + f"; iterative refinement with {_EXTENDED_NAME} residuals did not contract "
                f"(last correction {refined.correction:.2g}): the generator's condition number is beyond "
                f"1/eps of double precision, so its LU cannot reach rtol; the error is estimated at "
                f"{refined.error:.2g}: lower the barrier, or accept a looser rtol")
    return (head + f"; {refined.steps} step(s) of refinement with {_EXTENDED_NAME} residuals and entries "
            f"reach an error estimated at {refined.error:.2g} (of it {refined.entries:.2g} from the precision "
            "of the matrix entries), the floor that this precision leaves (about the sensitivity times its "
            f"unit / eps), above rtol {rtol:g}: accept a looser rtol")


@limit_threads
def steady_state(operator: FokkerPlanckOperator, *, exact=None, rtol: float = 1e-10) -> SteadyStateResult:
    """Solve 𝓛P = 0 with ∫P dA = 1 by one sparse LU of the bordered generator (module docstring).

    ``exact``: a callable density of points (…, 3) to compare with (optional).
    ``rtol``: the tolerance of ``converged`` (residual and resolution, see
    :class:`SteadyStateResult`).  Raises :class:`~fokker_planck.errors.SolverError` when the
    zero eigenvalue is degenerate (no unique invariant law, e.g. a single noise vector
    without mixing drift) or the solve gives non-finite numbers.
    """
    rtol = real("rtol", rtol, minimum=0.0, strict=True)
    t0 = time.perf_counter()
    basis = operator.basis
    # the generator at four more degrees: its restriction is 𝓛 (nested Galerkin matrices), the rest
    # couples to the degrees that the truncation drops (the estimate of the truncation error below)
    L = operator.lmax
    ext = operator.extended(TRUNCATION_PROBE_DEGREES)
    n = operator.size
    parity = ext.parity_block if operator.model.noise.rank >= 2 else None
    system = _full_system(operator, ext.matrix, ext.lmax) if parity is None else _parity_system(operator, ext, parity)
    sub, lu = system.sub, system.lu
    rhs = np.zeros(sub.size)
    rhs[0] = 1.0 / (basis.radius**2 * math.sqrt(4.0 * math.pi))  # B₀ is the first of the block
    xw = np.zeros(system.index.size)  # x on the working coordinates
    xw[sub] = lu.solve(rhs)
    if not np.isfinite(xw).all():
        raise SolverError(_singular_message(operator))
    if operator.model.noise.rank < 2 and _has_second_zero_eigenvalue(lu, system.A):
        raise SolverError(_singular_message(operator))
    sensitivity = _sensitivity(lu.solve, system.abs_times(np.abs(xw[sub])), xw[sub])
    precision, steps, refined = sensitivity, 0, None
    if sensitivity > min(REFINE_ABOVE * rtol, REFINE_FLOOR):  # refine (docs/maths.md §9.2)
        refined = refine(lu, system.csr(), rhs, xw[sub], sensitivity=sensitivity,
                         exact_entries=_extended_entries(operator, system))
        xw[sub] = refined.x
        precision, steps = refined.error, refined.steps
    x = np.zeros(n)
    x[system.index] = xw
    res = system.residual(xw) / _norm(xw)  # ‖𝓛P‖/‖P‖ in L²(dA)

    def solve(v: np.ndarray) -> np.ndarray:
        out = np.zeros(v.shape, dtype=v.dtype)
        out[sub] = lu.solve(v[sub])
        return out

    truncation = system.truncation(xw, solve)
    P = basis.grid_values(x)  # the grid of the basis, without planning SHTns
    err = None
    if exact is not None:
        Pe = exact(basis.points)
        err = float(np.abs(P - Pe).max() / np.abs(Pe).max())
    resolution = check_resolution(x, operator.lmax, tol=rtol, density_grid=P, what="steady state")
    estimate = truncation + precision
    problems = []
    if not (np.isfinite(res) and res < rtol):
        problems.append(f"residual {res:.3g} above rtol {rtol:g}")
    if not truncation <= rtol:
        problems.append(f"truncation error estimated at {truncation:.2g} > {rtol:g} (the degrees above lmax {L} still feed back; raise lmax or use lmax = \"auto\")")
    if not precision <= rtol:
        problems.append(_precision_message(sensitivity, refined, rtol))
    elif truncation <= rtol and not estimate <= rtol:
        problems.append(f"estimated error {estimate:.2g} (truncation {truncation:.2g} + precision "
                        f"{precision:.2g}) > {rtol:g}")
    if not resolution.resolved:
        problems.append(resolution.message)
    if err is not None and not err <= EXACT_LAW_SLACK * rtol:
        # the checks above bound the error of the discretised law; a known exact law this far off means the model's
        # claimed law or its discretisation is wrong (e.g. a Hamiltonian whose quadratic_form disagrees with its gradient)
        problems.append(f"the known exact invariant law differs by {err:.2g} (max relative), more than {EXACT_LAW_SLACK:g} x rtol: "
                        "the model's drift and its claimed law disagree")
    converged = not problems
    wall = time.perf_counter() - t0  # the solve, the exact-law comparison and the checks
    return SteadyStateResult(
        coefficients=x,
        converged=converged,
        residual=float(res),
        mass=basis.mass(x),
        min_density=float(P.min()),
        error_vs_exact=err,
        resolution=resolution,
        lmax=operator.lmax,
        tolerance=rtol,
        wall_time_s=wall,
        counters={"unknowns": operator.size, "factored_unknowns": int(sub.size), "matrix_nnz": system.nnz,
                  "lu_nnz": system.lu_nnz, "rounding_sensitivity": sensitivity, "truncation_error": truncation,
                  "precision_error": precision, "refinement_steps": steps, "error_estimate": estimate},
        message="sparse LU of the generator with the mass constraint"
        + (f" and {steps} step(s) of refinement with {_EXTENDED_NAME} residuals" if refined else "") + "; "
        + (f"residual {res:.2g}, spectral tail {resolution.tail:.2g}, estimated error {estimate:.2g} "
           f"(truncation {truncation:.2g}, precision {precision:.2g}) within {rtol:g}"
           if converged else "; ".join(problems)),
    )
