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

The relaxation spectrum, which uses the same block form, is in :mod:`fokker_planck.spectrum`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .arguments import real
from .basis import SpectralLayout
from .errors import SolverError
from .operators import FokkerPlanckOperator, _prune
from .resolution import Resolution, check_resolution

__all__ = ["SteadyStateResult", "steady_state", "factor_deflated", "rounding_sensitivity", "symmetry_block", "truncation_error"]


@dataclass(frozen=True)
class SteadyStateResult:
    """The outcome of :func:`steady_state`.

    ``coefficients`` (size,) of P∞ in the real basis of degree ≤ ``lmax``;
    ``residual`` = ‖𝓛P∞‖_{L²(dA)} / ‖P∞‖_{L²(dA)}; ``resolution`` the check of
    :mod:`fokker_planck.resolution` (spectral tail of P∞ and its sign on the grid);
    ``error_vs_exact`` = max over the grid of |P - P_exact| / max P_exact (None when no
    exact measure is known); ``min_density`` = min P on the grid.  "The grid" is the basis's
    Gauss grid (nlat × nphi, :attr:`SphereBasis.points`), where P is evaluated by
    :meth:`SphereBasis.grid_values`.

    ``converged`` is True only when the number is right to ``tolerance``: the residual is
    below it, the result is resolved (tail ≤ tolerance, no negative density beyond it, and
    the estimated truncation error :func:`truncation_error` ≤ tolerance) and well
    conditioned (:func:`rounding_sensitivity` ≤ tolerance; high barriers between wells are
    where it is not).  ``counters`` holds both estimates.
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

    δ = 16 ε s∘(|A||x|) with random signs s (a fixed seed), the size and the sparsity
    pattern of the backward error of a sparse LU (statistical condition estimation,
    C. S. Kenney, A. J. Laub, SIAM J. Matrix Anal. Appl. 15 (1994) 36).  Because δ keeps the
    pattern of |A||x|, a slow mode that symmetry decouples from the solution (the odd mode
    between two symmetric wells) is not excited, as it is not by the LU's own rounding.
    """
    rng = np.random.default_rng(0)
    ax = abs(A) @ np.abs(x)
    worst = 0.0
    for _ in range(draws):
        delta = ROUNDING_FACTOR * np.finfo(float).eps * rng.choice([-1.0, 1.0], size=x.size) * ax
        worst = max(worst, float(np.linalg.norm(lu.solve(delta)) / np.linalg.norm(x)))
    return worst


#: degrees above lmax that the truncation-error estimate brings in
TRUNCATION_PROBE_DEGREES = 2


def truncation_error(Ghh: sp.spmatrix, Ghl, Glh, x: np.ndarray, solve) -> float:
    """Estimate ‖x_{L+2} - x_L‖/‖x_L‖: one block Gauss–Seidel step towards the steady state at
    two more degrees.  The degrees above L driven by x_L, y = -G_hh⁻¹ G_hl x, feed back into the
    kept ones as δ = -𝓛_L⁻¹ G_lh y (``solve`` applies 𝓛_L⁻¹ with the mass row, which G_lh leaves 0).

    Where the drift is strong against the noise (high Péclet number), that feedback makes the
    truncation error far larger than the spectral tail of x itself (450× in a case found by
    review), so the tail alone does not certify the solution.  ``Ghl`` and ``Glh`` need only ``@``.
    """
    if Ghh.shape[0] == 0:
        return 0.0
    try:
        y = -spla.splu(sp.csc_matrix(Ghh), permc_spec="COLAMD").solve(Ghl @ x)
    except RuntimeError:
        return math.inf
    delta = solve(-(Glh @ y))
    est = math.sqrt(float(np.sum(delta**2) + np.sum(y**2))) / float(np.linalg.norm(x))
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
    """The labels of :func:`symmetry_block` of the real basis functions (l, m, part)."""
    return (m % 2, (l + m + part) % 2, (l + part) % 2, m)


def _block_of(labels, rows: np.ndarray, cols: np.ndarray) -> np.ndarray | None:
    """Where every label that the entries (rows, cols) respect equals that of index 0; None if everywhere."""
    keep = np.ones(labels[0].size, dtype=bool)
    for label in labels:
        if np.array_equal(label[rows], label[cols]):
            keep &= label == label[0]
    return None if keep.all() else np.flatnonzero(keep)


def symmetry_block(matrix: sp.csr_matrix, lmax: int) -> np.ndarray | None:
    """Indices of the block of B₀ when ``matrix`` respects one of the symmetry labels below, else None.

    Labels of the real basis function (l, m, part): its sign under the rotation by π about
    e₃ ((-1)^m), about e₁ ((-1)^(l+m+part)), about e₂ (the product), and its order m
    (rotations about e₃).  A label is respected when every stored entry joins two equal
    labels; the block is where every respected label equals that of B₀ (l = m = 0).
    """
    G = sp.csr_matrix(matrix)
    rows = np.repeat(np.arange(G.shape[0]), np.diff(G.indptr))
    return _block_of(_symmetry_labels(*SpectralLayout(lmax).arrays), rows, G.indices)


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
    """The bordered generator and its couplings, on the working coordinates ``index`` (indices into
    the layout of degree L, increasing; B₀ first) of the steady state.

    ``sub``: the positions (in the working coordinates) of the unknowns factored, B₀ first;
    ``A``: 𝓛 + e₀e₀ᵀ on them (csc); ``residual(x)``: ‖𝓛x‖ over the working coordinates (x on
    them); ``Ghh``, ``Ghl``, ``Glh``: the blocks of the generator at degree L + 2 between the
    degrees above L and the working coordinates (:func:`truncation_error`); ``nnz``: the stored
    entries of 𝓛 among the working coordinates."""

    index: np.ndarray
    sub: np.ndarray
    A: sp.csc_matrix
    residual: object
    Ghh: sp.spmatrix
    Ghl: object
    Glh: object
    nnz: int


def _full_system(operator: FokkerPlanckOperator, GK: sp.csr_matrix, K: int) -> _System:
    """The system on all coefficients of degree ≤ L, from the assembled generator GK at degree L + 2.

    The blocks are read off its entries (no sparse slicing): lo, the degrees ≤ L, in increasing
    order (both layouts are m-major, cosine then sine), so the L-layout index of lo[i] is i.  The
    symmetry block of B₀ (:func:`symmetry_block`, from the stored entries) is factored when the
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
    if operator.model.noise.rank >= 2:
        block = _block_of(_symmetry_labels(*SpectralLayout(L).arrays), rl[in_low], cl[in_low])
    kept = np.arange(n) if block is None else block
    position = np.full(nK, -1)
    position[lo[kept]] = np.arange(kept.size)

    def residual(x: np.ndarray) -> float:
        xK = np.zeros(nK)
        xK[lo] = x
        return float(np.linalg.norm((GK @ xK)[lo]))

    to_high = np.full(nK, -1)
    to_high[hi] = np.arange(hi.size)
    return _System(index=np.arange(n), sub=kept, A=_submatrix(rows, cols, vals, position, kept.size, extra=(0, 0, 1.0)),
                   residual=residual, Ghh=_submatrix(rows, cols, vals, to_high, hi.size),
                   Ghl=_Coupling(GK, hi, lo), Glh=_Coupling(GK, lo, hi), nnz=int(np.count_nonzero(in_low)))


def _parity_system(operator: FokkerPlanckOperator, ext: FokkerPlanckOperator, block_K: np.ndarray) -> _System:
    """The system on the parity block of B₀ (:attr:`FokkerPlanckOperator.parity_block` of the
    generator at degree L + 2, ``ext``), assembled for that block alone (module docstring).

    The block's basis functions are numbered degrees ≤ L first (both in increasing layout order),
    so its generator G_b (csc, duplicates summed, round-off of cancellations dropped) has the
    blocks [[G_ll, G_lh], [G_hl, G_hh]]; e₀e₀ᵀ is added to it (row 0 of 𝓛 is zero), which only
    A = G_ll + e₀e₀ᵀ sees: the residual subtracts it again.  Within the block, the stored entries
    may respect the order m too (a model symmetric about e₃): then only the block of B₀'s m is
    factored (:func:`_block_of`)."""
    L = operator.lmax
    lK = ext.basis.l[block_K]
    low = lK <= L
    order = np.concatenate([block_K[low], block_K[~low]])
    nl, nb = int(np.count_nonzero(low)), order.size
    l, m, part = (a[order[:nl]] for a in (ext.basis.l, ext.basis.m, ext.basis.part))
    index = SpectralLayout(L).index(l, m, part)  # the working coordinates in the layout of degree L
    r, c, v = ext.block_entries(order)
    G = sp.csc_matrix((np.concatenate([v, [1.0]]), (np.concatenate([r, [0]]), np.concatenate([c, [0]]))), shape=(nb, nb))
    _prune(G)
    rows, cols = G.indices, np.repeat(np.arange(nb), np.diff(G.indptr))
    in_low = (rows < nl) & (cols < nl)
    sub = _block_of(_symmetry_labels(l, m, part), rows[in_low], cols[in_low])
    if sub is None:
        sub = np.arange(nl)
        A = G[:nl, :nl]
    else:
        position = np.full(nb, -1)
        position[sub] = np.arange(sub.size)
        A = _submatrix(rows, cols, G.data, position, sub.size)

    def residual(x: np.ndarray) -> float:
        z = np.zeros(nb)
        z[:nl] = x
        y = (G @ z)[:nl]
        y[0] -= x[0]  # the e₀e₀ᵀ added above
        return float(np.linalg.norm(y))

    hi, lo = np.arange(nl, nb), np.arange(nl)
    nnz = int(np.count_nonzero(in_low)) - 1  # (the e₀e₀ᵀ entry is not the generator's: row 0 of 𝓛 stores nothing)
    return _System(index=index, sub=sub, A=A, residual=residual, Ghh=G[nl:, nl:], Ghl=_Coupling(G, hi, lo), Glh=_Coupling(G, lo, hi), nnz=nnz)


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
    # the generator at two more degrees: its restriction is 𝓛 (nested Galerkin matrices), the rest
    # couples to the degrees that the truncation drops (the estimate of the truncation error below)
    L = operator.lmax
    ext = operator.extended(TRUNCATION_PROBE_DEGREES)
    n = operator.size
    parity = ext.parity_block if operator.model.noise.rank >= 2 else None
    system = _full_system(operator, ext.matrix, ext.lmax) if parity is None else _parity_system(operator, ext, parity)
    sub, Ab = system.sub, system.A
    rhs = np.zeros(sub.size)
    rhs[0] = 1.0 / (basis.radius**2 * math.sqrt(4.0 * math.pi))  # B₀ is the first of the block
    lu = factor_deflated(operator, Ab)
    xw = np.zeros(system.index.size)  # x on the working coordinates
    xw[sub] = lu.solve(rhs)
    if not np.all(np.isfinite(xw)):
        raise SolverError(_singular_message(operator))
    if operator.model.noise.rank < 2 and _has_second_zero_eigenvalue(lu, Ab):
        raise SolverError(_singular_message(operator))
    x = np.zeros(n)
    x[system.index] = xw
    res = system.residual(xw) / float(np.linalg.norm(xw))  # ‖𝓛P‖/‖P‖ in L²(dA)

    def solve(v: np.ndarray) -> np.ndarray:
        out = np.zeros_like(v)
        out[sub] = lu.solve(v[sub])
        return out

    truncation = truncation_error(system.Ghh, system.Ghl, system.Glh, xw, solve)
    P = basis.grid_values(x)  # the grid of the basis, without planning SHTns
    err = None
    if exact is not None:
        Pe = exact(basis.points)
        err = float(np.max(np.abs(P - Pe)) / np.max(np.abs(Pe)))
    resolution = check_resolution(x, operator.lmax, tol=rtol, density_grid=P, what="steady state")
    sensitivity = rounding_sensitivity(lu, Ab, xw[sub])
    problems = []
    if not (np.isfinite(res) and res < rtol):
        problems.append(f"residual {res:.3g} above rtol {rtol:g}")
    if not truncation <= rtol:
        problems.append(f"truncation error estimated at {truncation:.2g} > {rtol:g} (the degrees above lmax {L} still feed back; raise lmax or use lmax = \"auto\")")
    if not sensitivity <= rtol:
        problems.append(
            f"ill-conditioned: rounding errors of the size of the arithmetic's move the solution by {sensitivity:.2g} (relative), "
            "more than the tolerance (metastable states: the relaxation between wells is too slow for double precision to fix their populations)"
        )
    if not resolution.resolved:
        problems.append(resolution.message)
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
                  "lu_nnz": int(lu.L.nnz + lu.U.nnz), "rounding_sensitivity": sensitivity, "truncation_error": truncation},
        message="sparse LU of the generator with the mass constraint; "
        + (f"residual {res:.2g}, spectral tail {resolution.tail:.2g}, truncation error {truncation:.2g} and rounding sensitivity {sensitivity:.2g} within {rtol:g}"
           if converged else "; ".join(problems)),
    )
