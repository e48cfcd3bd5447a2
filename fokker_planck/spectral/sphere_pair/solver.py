"""Steady state, slowest modes and time evolution of the SO(4) rigid body's generator on S² × S².

The generator 𝓛 = A₀ ⊗ 𝟙 + 𝟙 ⊗ B₀ + Σ_t A_t ⊗ B_t (:mod:`fokker_planck.spectral.sphere_pair.operator`) has
(lmax+1)⁴ unknowns, too many for a sparse LU at lmax ≳ 12, so every solve here is a Krylov
method (GMRES, right-preconditioned, so its residual is that of the original system)
preconditioned by the Kronecker sum K = A₀ ⊗ 𝟙 + 𝟙 ⊗ B₀ of the uncoupled per-sphere generators
(each sphere's diffusion and the part of its drift that does not depend on the other sphere).
K is inverted exactly, as a Sylvester equation A₀ Y + Y B₀ᵀ = R (Bartels–Stewart): the real
Schur forms A = Z_A T_A Z_Aᵀ, Bᵀ = Z_B T_B Z_Bᵀ are computed once per sphere (O(n³), n = (lmax+1)²),
then each application costs four products of n × n matrices and one quasi-triangular
Sylvester solve (blocked back substitution, LAPACK trsyl on the diagonal blocks), O(n³) =
O(N^{3/2}) for N = n² unknowns.

Mass deflation.  Row B₀ ⊗ B₀ of 𝓛 vanishes, so with x = (x₀, x') (x₀ the l₊ = l₋ = 0 coefficient)
𝓛 = [[0, 0], [g, 𝓛']] and the steady state with ∫P dA₊dA₋ = 1 is x₀ = 1/(4π r₊² r₋²),
𝓛'x' = -x₀ g (the reduced system).  K has the same block form, and with A₀ = [[0, 0], [a, A']],
B₀ = [[0, 0], [b, B']] its reduced part K' is inverted by block elimination (y₀₀ = 0):

    B' y_{0·} = r_{0·},   A' y_{·0} = r_{·0},   A' Y' + Y' B'ᵀ = R' - a y_{0·}ᵀ - y_{·0} bᵀ,

non-singular when each sphere's own noise makes its generator ergodic (A', B' stable).  When
the per-sphere spectra nearly cancel (α + β ≈ 0), the Sylvester equation is regularised by a
shift (the preconditioner is then approximate; GMRES still converges to the true residual).

Uniqueness.  With noise whose Lie algebra is all of so(3) ⊕ so(3) (dimension 6) the invariant
law is unique.  Otherwise (e.g. noise on Π₁ only: the same rotation of both spheres conserves
n₊·n₋) it may not be: the steady state is then accepted only after inverse iteration on 𝓛'
(random start) shows no eigenvalue 0 to round-off; a singular 𝓛' makes that Krylov solve fail,
and the result is a :class:`~fokker_planck.errors.SolverError` with a one-line explanation.

Time evolution.  x(t) = exp(t𝓛)x(0) by Alexander's three-stage, L-stable, stiffly accurate
SDIRK method of order 3 (R. Alexander, SIAM J. Numer. Anal. 14 (1977) 1006), constant step dt:
each stage solves (𝟙 - γ dt 𝓛) k = rhs by GMRES preconditioned by (𝟙 - γ dt K)⁻¹ (the same Schur
forms: the shift only moves their diagonals).  Global error O(dt³); mass is conserved to the
Krylov tolerance.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
import scipy.sparse.linalg as spla
from scipy.linalg.lapack import dtrsyl

from fokker_planck.checks import finite_array, integer, real
from fokker_planck.errors import InvalidParameterError, InvalidTypeError, SolverError
from fokker_planck.geometry.product_harmonics import ProductBasis
from fokker_planck.spectral.sphere_pair.operator import SO4Operator, gibbs_coefficients
from fokker_planck.threads import limit_threads

__all__ = [
    "KroneckerSumPreconditioner",
    "SO4SteadyStateResult",
    "SO4SpectrumResult",
    "SO4EvolutionResult",
    "so4_steady_state",
    "so4_relaxation_spectrum",
    "so4_evolve",
    "SDIRK3_GAMMA",
]

EPS = float(np.finfo(float).eps)
#: the spectra of A' and B' may come this close (relative) to cancelling before the Sylvester solve is regularised
SYLVESTER_SEPARATION = 1e-10


class _Schur:
    """Real Schur form M = Z T Zᵀ of a dense matrix, with the eigenvalues (from T's diagonal blocks)."""

    def __init__(self, M: np.ndarray) -> None:
        self.T, self.Z = sla.schur(np.asarray(M, dtype=float), output="real")
        self.eig = sla.eigvals(self.T)
        self._shifted: dict[float, np.ndarray] = {}

    def shifted(self, s: float) -> np.ndarray:
        if s not in self._shifted:
            self._shifted[s] = self.T + s * np.eye(self.T.shape[0])
        return self._shifted[s]


#: block size of the blocked Bartels–Stewart back substitution (LAPACK's trsyl is unblocked: level-2 speed)
SYLVESTER_BLOCK = 56


def _block_cuts(T: np.ndarray, b: int) -> list[int]:
    """Block boundaries of a quasi-triangular T every ~b rows, never inside a 2 × 2 diagonal block."""
    n = T.shape[0]
    cuts, k = [0], b
    while k < n:
        if T[k, k - 1] != 0:
            k += 1
            if k >= n:
                break
        cuts.append(k)
        k += b
    cuts.append(n)
    return cuts


def _trsyl(TA: np.ndarray, TB: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Y with TA Y + Y TB = C for upper quasi-triangular TA, TB: blocked back substitution (bottom block row of
    TA first, left block column of TB first; the updates are matrix products), trsyl on the diagonal blocks.
    Falls back to one unblocked trsyl when a block needs scaling against overflow."""
    ra, rb = _block_cuts(TA, SYLVESTER_BLOCK), _block_cuts(TB, SYLVESTER_BLOCK)
    Y = np.array(C, dtype=float, order="C", copy=True)
    for i in range(len(ra) - 2, -1, -1):
        a0, a1 = ra[i], ra[i + 1]
        if a1 < TA.shape[0]:
            Y[a0:a1] -= TA[a0:a1, a1:] @ Y[a1:]
        for j in range(len(rb) - 1):
            b0, b1 = rb[j], rb[j + 1]
            if b0 > 0:
                Y[a0:a1, b0:b1] -= Y[a0:a1, :b0] @ TB[:b0, b0:b1]
            y, scale, info = dtrsyl(TA[a0:a1, a0:a1], TB[b0:b1, b0:b1], Y[a0:a1, b0:b1])
            if info < 0:
                raise SolverError(f"LAPACK trsyl rejected argument {-info}")
            if scale != 1.0:
                y, scale, info = dtrsyl(TA, TB, C)
                return y / scale
            Y[a0:a1, b0:b1] = y
    return Y


def _sylvester(SA: _Schur, SB: _Schur, R: np.ndarray, p: float, q: float) -> np.ndarray:
    """Y with (A + p)Y + Y(Bᵀ + q) = R, for the Schur forms SA of A and SB of Bᵀ (Bartels–Stewart)."""
    C = SA.Z.T @ R @ SB.Z
    return SA.Z @ _trsyl(SA.shifted(p), SB.shifted(q), C) @ SB.Z.T


class KroneckerSumPreconditioner:
    """Exact inverses of shifted Kronecker sums A ⊗ 𝟙 + 𝟙 ⊗ B (A, B of shape (n, n), row 0 zero: generators).

    * :meth:`solve_reduced` (r, σ): (K' - σ)⁻¹ on the vectors without the B₀ ⊗ B₀ entry (module
      docstring), σ real ≥ 0, input and output of shape (n² - 1,);
    * :meth:`solve_shifted` (r, μ): (μ - K)⁻¹ r on the full space, μ > 0, shape (n²,).
    """

    def __init__(self, A, B) -> None:
        Ad = np.asarray(A.toarray() if hasattr(A, "toarray") else A, dtype=float)
        Bd = np.asarray(B.toarray() if hasattr(B, "toarray") else B, dtype=float)
        if Ad.shape != Bd.shape or Ad.ndim != 2 or Ad.shape[0] != Ad.shape[1]:
            raise InvalidTypeError(f"A and B must be square of one shape, got {Ad.shape} and {Bd.shape}")
        self.n = Ad.shape[0]
        self._A, self._B = Ad, Bd
        self._full: tuple[_Schur, _Schur] | None = None
        self._red: tuple[_Schur, _Schur] | None = None
        self._lu: dict = {}
        self.applications = 0
        self.regularisation = 0.0
        self.setup_time_s = 0.0

    def _reduced_schur(self) -> tuple[_Schur, _Schur]:
        if self._red is None:
            t0 = time.perf_counter()
            SA, SB = _Schur(self._A[1:, 1:]), _Schur(self._B[1:, 1:].T)
            gap = float(np.min(np.abs(SA.eig[:, None] + SB.eig[None, :])))
            scale = float(np.max(np.abs(SA.eig))) + float(np.max(np.abs(SB.eig)))
            if not gap > SYLVESTER_SEPARATION * scale:
                self.regularisation = 1e-3 * scale  # approximate preconditioner: (A' - δ/2) ⊕ (B' - δ/2)
            self._red = (SA, SB)
            self.setup_time_s += time.perf_counter() - t0
        return self._red

    def _full_schur(self) -> tuple[_Schur, _Schur]:
        if self._full is None:
            t0 = time.perf_counter()
            self._full = (_Schur(self._A), _Schur(self._B.T))
            self.setup_time_s += time.perf_counter() - t0
        return self._full

    def _small_solve(self, which: str, M: np.ndarray, s: float, v: np.ndarray) -> np.ndarray:
        key = (which, s)
        if key not in self._lu:
            self._lu[key] = sla.lu_factor(M - s * np.eye(M.shape[0]))
        return sla.lu_solve(self._lu[key], v)

    def solve_reduced(self, r: np.ndarray, sigma: float = 0.0) -> np.ndarray:
        SA, SB = self._reduced_schur()
        n = self.n
        s = sigma + self.regularisation
        R = np.concatenate([[0.0], np.asarray(r, dtype=float)]).reshape(n, n)
        y_row = self._small_solve("B", self._B[1:, 1:], s, R[0, 1:])
        y_col = self._small_solve("A", self._A[1:, 1:], s, R[1:, 0])
        rhs = R[1:, 1:] - np.outer(self._A[1:, 0], y_row) - np.outer(y_col, self._B[1:, 0])
        Y = np.zeros((n, n))
        Y[0, 1:], Y[1:, 0] = y_row, y_col
        Y[1:, 1:] = _sylvester(SA, SB, rhs, -0.5 * s, -0.5 * s)
        self.applications += 1
        return Y.ravel()[1:]

    def solve_shifted(self, r: np.ndarray, mu: float) -> np.ndarray:
        SA, SB = self._full_schur()
        n = self.n
        self.applications += 1
        return _sylvester(SA, SB, -np.asarray(r, dtype=float).reshape(n, n), -0.5 * mu, -0.5 * mu).ravel()


def _preconditioner(operator: SO4Operator) -> KroneckerSumPreconditioner:
    cache = operator.__dict__
    if "_so4_preconditioner" not in cache:
        cache["_so4_preconditioner"] = KroneckerSumPreconditioner(operator.plus, operator.minus)
    return cache["_so4_preconditioner"]


def _one_norm(operator: SO4Operator) -> float:
    """Σ_t ‖A_t‖₁ ‖B_t‖₁ ≥ ‖𝓛‖₁."""
    return float(sum(abs(A).sum(axis=0).max() * abs(B).sum(axis=0).max() for A, B in operator.terms))


def _gmres(matvec, b: np.ndarray, *, atol: float, restart: int, maxiter: int, x0=None, dtype=float):
    """Right-preconditioned GMRES on the operator ``matvec`` (already A M⁻¹): (z, info, iterations)."""
    N = b.size
    op = spla.LinearOperator((N, N), matvec=matvec, dtype=dtype)
    count = [0]

    def cb(_):
        count[0] += 1

    z, info = spla.gmres(op, b, x0=x0, rtol=0.0, atol=atol, restart=restart, maxiter=maxiter, callback=cb, callback_type="pr_norm")
    return z, info, count[0]


class _Reduced:
    """𝓛' (the generator without the B₀ ⊗ B₀ row and column) and its preconditioned solves."""

    def __init__(self, operator: SO4Operator) -> None:
        self.op = operator
        self.pre = _preconditioner(operator)
        self.matvecs = 0
        self.iterations = 0

    def apply(self, v: np.ndarray) -> np.ndarray:
        self.matvecs += 1
        x = np.concatenate([[0.0], v])
        return self.op.apply(x)[1:]

    def solve(self, rhs: np.ndarray, *, atol: float, sigma: float = 0.0, restart: int = 60, maxiter: int = 30, x0=None):
        """(𝓛' - σ)⁻¹ rhs (real σ ≥ 0; complex rhs by parts): (y, converged, iterations)."""
        if np.iscomplexobj(rhs):
            yr, okr, ir = self.solve(np.ascontiguousarray(rhs.real), atol=atol, sigma=sigma, restart=restart, maxiter=maxiter)
            yi, oki, ii = self.solve(np.ascontiguousarray(rhs.imag), atol=atol, sigma=sigma, restart=restart, maxiter=maxiter)
            return yr + 1j * yi, okr and oki, ir + ii
        pre = self.pre

        def mv(z):
            w = pre.solve_reduced(z, sigma)
            out = self.apply(w)
            return out - sigma * w if sigma else out

        z0 = None
        if x0 is not None:  # initial guess y₀ → z₀ = (K' - σ) y₀ is not available cheaply: start from the residual instead
            r0 = rhs - (self.apply(x0) - (sigma * x0 if sigma else 0.0))
            dz, info, it = _gmres(mv, r0, atol=atol, restart=restart, maxiter=maxiter)
            self.iterations += it
            y = x0 + pre.solve_reduced(dz, sigma)
            return y, info == 0, it
        z, info, it = _gmres(mv, rhs, atol=atol, restart=restart, maxiter=maxiter, x0=z0)
        self.iterations += it
        return pre.solve_reduced(z, sigma), info == 0, it


# -- the steady state -----------------------------------------------------------------------------
@dataclass(frozen=True)
class SO4SteadyStateResult:
    """The outcome of :func:`so4_steady_state`.

    ``coefficients`` (size,) of P∞ on the :class:`~fokker_planck.geometry.product_harmonics.ProductBasis` of degree
    ≤ ``lmax`` per sphere (mass 1 against dA₊ dA₋); ``residual`` = ‖𝓛P∞‖/‖P∞‖ in L²(dA₊dA₋),
    recomputed from the returned coefficients; ``tails`` the spectral tails per sphere;
    ``truncation_error`` ≈ ‖P_∞ - P_lmax‖/‖P_lmax‖ (the steady state solved again at two more
    degrees from this one, the rest summed as a geometric series: :func:`_truncation_sum`; None when
    not asked); ``error_vs_exact`` = max |P - P_Gibbs| / max P_Gibbs on the product grid, as on S²
    (docs/maths.md §9), when ``model.gibbs_beta`` is known (Gibbs coefficients by quadrature at
    lmax + 4), ``l2_error_vs_exact`` = ‖P - P_Gibbs‖/‖P_Gibbs‖ in L²(dA₊dA₋);
    ``min_over_max`` = min P / max P on the product grid.  ``converged``: the Krylov solve met its
    tolerance, the residual and the truncation error are ≤ ``tolerance`` (both tails too when the
    truncation error is not estimated: they are the size of the top degrees, not an error), P is not
    negative beyond it, and the law is unique (module docstring); otherwise ``message`` says which failed.
    """

    coefficients: np.ndarray = field(repr=False)
    converged: bool
    residual: float
    mass: float
    tails: tuple[float, float]
    truncation_error: float | None
    error_vs_exact: float | None
    l2_error_vs_exact: float | None
    min_over_max: float
    lmax: int
    tolerance: float
    wall_time_s: float
    counters: dict
    message: str


def _not_unique_message(operator: SO4Operator, what: str) -> str:
    dim = operator.model.noise.lie_algebra_dimension
    return (f"the invariant law is not unique at lmax {operator.lmax}: {what} (the noise vectors generate a Lie algebra of dimension {dim} < 6, "
            "so there are conserved quantities such as n+ . n-); the steady state depends on the initial law: evolve from one instead")


def _check_unique(red: _Reduced, atol_scale: float, norm: float, counters: dict) -> None:
    """Inverse iteration on 𝓛' from a random start: SolverError if an eigenvalue is 0 to round-off."""
    N = red.op.size - 1
    z = np.random.default_rng(1).standard_normal(N)
    z /= np.linalg.norm(z)
    grow = 0.0
    for _ in range(3):
        y, ok, _ = red.solve(z, atol=1e-8, maxiter=5)
        counters["uniqueness_iterations"] = counters.get("uniqueness_iterations", 0) + 1
        if not ok or not np.all(np.isfinite(y)):
            raise SolverError(_not_unique_message(red.op, "the deflated generator is singular (an inverse iteration did not converge)"))
        grow = float(np.linalg.norm(y))
        z = y / grow
    if not grow * EPS * norm < 1e-3:
        raise SolverError(_not_unique_message(red.op, f"the deflated generator has an eigenvalue of size {1 / grow:.2g}, 0 to round-off"))


def _padded(x: np.ndarray, small: ProductBasis, big: ProductBasis) -> np.ndarray:
    out = np.zeros(big.size)
    out[big.restriction(small.lmax)] = x
    return out


def _truncation_sum(basis: ProductBasis, xb: np.ndarray, L: int, e2: float) -> float:
    """‖x_∞ - x_L‖/‖x_L‖ from e₂ = ‖x_{L+2} - x_L‖/‖x_L‖: the degrees beyond L + 2 summed as a geometric series,
    e₂/(1 - q), with q the decay per two degrees of x_{L+2} on the slower sphere (degrees L + 1, L + 2 against
    L - 1, L); q ≥ 1 (no decay yet) gives inf (docs/calibration-steady.md: e₂ alone was 0.97 of the truth)."""
    q = 0.0
    for d in basis.degree_norms(xb):
        near, far = math.hypot(d[L - 1], d[L]), math.hypot(d[L + 1], d[L + 2])
        q = max(q, far / near if near > 0 else (0.0 if far == 0 else math.inf))
    return e2 / (1.0 - q) if q < 1.0 else math.inf


def _solve_mass_one(operator: SO4Operator, red: _Reduced, *, atol_rel: float, restart: int, maxiter: int, x0=None):
    pb = operator.basis
    x00 = 1.0 / (4.0 * math.pi * (pb.radii[0] * pb.radii[1]) ** 2)
    e0 = np.zeros(operator.size)
    e0[0] = x00
    rhs = -operator.apply(e0)[1:]
    y, ok, it = red.solve(rhs, atol=atol_rel * x00, restart=restart, maxiter=maxiter, x0=x0)
    return np.concatenate([[x00], y]), ok, it


@limit_threads
def so4_steady_state(operator: SO4Operator, *, tol: float = 1e-10, exact: bool = True, truncation: bool = True,
                     restart: int = 60, maxiter: int = 20) -> SO4SteadyStateResult:
    """Solve 𝓛P = 0, ∫P dA₊dA₋ = 1 by preconditioned GMRES on the reduced system (module docstring).

    ``tol``: the tolerance of ``converged`` (:class:`SO4SteadyStateResult`); the Krylov solve stops at
    a residual 0.1·tol·x₀.  ``exact``: compare with the Gibbs law when the model has one.
    ``truncation``: estimate the truncation error by a second solve at lmax + 2 (from this solution).
    ``restart``, ``maxiter``: GMRES's restart length and number of cycles.  Raises :class:`SolverError`
    when the invariant law is not unique or the numbers are not finite.
    """
    if not isinstance(operator, SO4Operator):
        raise InvalidTypeError(f"operator must be an SO4Operator, got {operator!r}")
    tol = real("tol", tol, minimum=0.0, strict=True)
    restart = integer("restart", restart, minimum=1)
    maxiter = integer("maxiter", maxiter, minimum=1)
    t0 = time.perf_counter()
    pb = operator.basis
    red = _Reduced(operator)
    counters: dict = {"unknowns": operator.size, "kronecker_terms": len(operator.terms)}
    x, ok, it = _solve_mass_one(operator, red, atol_rel=0.1 * tol, restart=restart, maxiter=maxiter)
    t_solve = time.perf_counter() - t0
    if not np.all(np.isfinite(x)):
        raise SolverError(f"the steady-state solve at lmax {operator.lmax} gave non-finite numbers")
    norm = _one_norm(operator)
    if operator.model.noise.lie_algebra_dimension < 6:
        _check_unique(red, tol, norm, counters)
    res = float(np.linalg.norm(operator.apply(x)) / np.linalg.norm(x))
    tails = pb.tails(x)
    counters.update(gmres_iterations=it, matvecs=red.matvecs, preconditioner_applications=red.pre.applications,
                    preconditioner_setup_s=red.pre.setup_time_s, solve_s=t_solve, preconditioner_regularisation=red.pre.regularisation)
    trunc = None
    if truncation:
        big = operator.extended(2)
        red_big = _Reduced(big)
        xb0 = _padded(x, pb, big.basis)
        xb, ok_b, it_b = _solve_mass_one(big, red_big, atol_rel=0.01 * tol, restart=restart, maxiter=maxiter, x0=xb0[1:])
        e2 = float(np.linalg.norm(xb - xb0) / np.linalg.norm(x))
        trunc = _truncation_sum(big.basis, xb, operator.lmax, e2) if ok_b else math.inf
        counters.update(truncation_gmres_iterations=it_b, truncation_preconditioner_setup_s=red_big.pre.setup_time_s)
    P = pb.grid_values(x)
    pmax = float(P.max())
    mom = float(P.min()) / pmax if pmax > 0 else -math.inf
    err = maxerr = None
    beta = operator.model.gibbs_beta if exact else None
    if beta is not None:
        L4 = operator.lmax + 4
        xe = gibbs_coefficients(operator.model, L4, beta=beta)
        big4 = ProductBasis(lmax=L4, radii=pb.radii)
        diff = _padded(x, pb, big4) - xe
        err = float(np.linalg.norm(diff) / np.linalg.norm(xe))
        maxerr = float(np.max(np.abs(big4.grid_values(diff))) / np.max(big4.grid_values(xe)))
    problems = []
    if not ok:
        problems.append(f"GMRES did not reach its tolerance in {maxiter} cycles of {restart}")
    if not res <= tol:
        problems.append(f"residual {res:.3g} above tol {tol:g}")
    # the tails are the size of the top degrees, not an error: with the truncation error estimated (the
    # difference to the solve at lmax + 2, which holds the coefficients the truncation drops), that is the
    # verdict's test (for the quadratic h of an SO(4) model the law's next nonzero degree is at most lmax + 2,
    # which that solve holds); without it the tails are the only sign of resolution left
    for name, tl in zip(("+", "-"), tails if trunc is None else ()):
        if not tl <= tol:
            problems.append(f"spectral tail {tl:.2g} > {tol:g} on the sphere S2_{name} (raise lmax)")
    if trunc is not None and not trunc <= tol:
        problems.append(f"truncation error estimated at {trunc:.2g} > {tol:g} by the solve at lmax {operator.lmax + 2} (raise lmax)")
    if not mom >= -tol:
        problems.append(f"negative density beyond the tolerance (min P / max P = {mom:.2g})")
    converged = not problems
    wall = time.perf_counter() - t0
    msg = (f"GMRES ({it} iterations) preconditioned by the per-sphere Kronecker sum; "
           + (f"residual {res:.2g}, tails {tails[0]:.2g}/{tails[1]:.2g}"
              + (f", truncation error {trunc:.2g}" if trunc is not None else " (truncation error not estimated)")
              + f" within {tol:g}" if converged else "NOT CONVERGED: " + "; ".join(problems)))
    return SO4SteadyStateResult(coefficients=x, converged=converged, residual=res, mass=pb.mass(x), tails=tails,
                                truncation_error=trunc, error_vs_exact=maxerr, l2_error_vs_exact=err, min_over_max=mom,
                                lmax=operator.lmax, tolerance=tol, wall_time_s=wall, counters=counters, message=msg)


# -- slowest modes ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class SO4SpectrumResult:
    """The ``k`` slowest nonzero eigenvalues of 𝓛 found by :func:`so4_relaxation_spectrum`, by decreasing real part.

    ``eigenvalues`` (k,) complex; ``eigenvectors`` (size, k) (B₀ ⊗ B₀ entry 0, unit 2-norm);
    ``residuals`` ‖𝓛'v - λv‖/(‖𝓛‖₁‖v‖) with ‖𝓛‖₁ bounded by Σ_t ‖A_t‖₁‖B_t‖₁; ``errors`` the estimated
    relative errors (residual·‖𝓛‖₁/|λ| + the truncation estimate max(tail)²·‖𝓛‖₁/|λ|); ``tails`` the worst
    per-sphere spectral tail of each eigenvector; ``disc_radius`` the radius about 0 inside which every
    eigenvalue was found; ``map_eigenvalues`` the dense spectrum of the degree-``coarse_lmax`` Galerkin
    matrix used to check the selection.  ``converged``: ARPACK and every inner solve converged, every
    error ≤ ``tol``, and every eigenvalue of the map at least as slow as λ_k (Re ≥ (1 + 10 %) Re λ_k)
    lies inside the disc (so none of large imaginary part was skipped).
    """

    eigenvalues: np.ndarray
    relaxation_time: float
    residuals: np.ndarray
    errors: np.ndarray
    tails: np.ndarray
    disc_radius: float
    map_eigenvalues: np.ndarray = field(repr=False)
    converged: bool = False
    lmax: int = 0
    tolerance: float = 0.0
    wall_time_s: float = 0.0
    counters: dict = field(default_factory=dict)
    message: str = ""
    eigenvectors: np.ndarray = field(default=None, repr=False)


#: how far beyond Re λ_k (relative) the coarse map's slow eigenvalues must be covered by the disc
SELECTION_MARGIN = 0.1


@limit_threads
def so4_relaxation_spectrum(operator: SO4Operator, *, k: int = 4, tol: float = 1e-8, coarse_lmax: int = 3,
                            extra: int = 2) -> SO4SpectrumResult:
    """The ``k`` nonzero eigenvalues of 𝓛 of largest real part, by shift-invert Arnoldi at 0 on the deflated 𝓛'.

    Each Arnoldi step is one preconditioned GMRES solve 𝓛'⁻¹v (to a residual 0.1·tol relative; the residuals
    reported are recomputed from the eigenpairs);
    ARPACK returns the k + ``extra`` eigenvalues nearest 0, of which the k of largest real part are
    kept.  Shift-invert selects by modulus, not by real part: a slow mode of large imaginary part could
    be missed, which the dense spectrum of the degree-``coarse_lmax`` Galerkin matrix (the map) checks
    (:class:`SO4SpectrumResult`).  Raises :class:`SolverError` when 𝓛' is singular (no unique law).
    """
    if not isinstance(operator, SO4Operator):
        raise InvalidTypeError(f"operator must be an SO4Operator, got {operator!r}")
    k = integer("k (number of eigenvalues)", k, minimum=1)
    tol = real("tol (relative accuracy of the eigenvalues)", tol, minimum=0.0, strict=True)
    coarse_lmax = integer("coarse_lmax", coarse_lmax, minimum=2)
    extra = integer("extra", extra, minimum=0)
    N = operator.size - 1
    count = k + extra
    if count > N - 2:
        raise InvalidParameterError(f"k + extra must be <= {N - 2} for lmax={operator.lmax}, got {count}")
    t0 = time.perf_counter()
    red = _Reduced(operator)
    norm = _one_norm(operator)
    failed, calls = [0], [0]
    inner_atol = 0.1 * tol

    def inv(v):
        calls[0] += 1
        nv = float(np.linalg.norm(v))
        if nv == 0:
            return np.zeros_like(v)
        y, ok, _ = red.solve(v / nv, atol=inner_atol, maxiter=40 if operator.model.noise.lie_algebra_dimension == 6 else 5)
        if not ok:
            failed[0] += 1
            if failed[0] > 2 or operator.model.noise.lie_algebra_dimension < 6:
                raise SolverError(_not_unique_message(operator, "the inner solves of 𝓛'⁻¹ do not converge (𝓛' is singular to round-off)")
                                  if operator.model.noise.lie_algebra_dimension < 6 else
                                  f"the inner Krylov solves of shift-invert Arnoldi did not converge at lmax {operator.lmax}")
        return y * nv

    op = spla.LinearOperator((N, N), matvec=inv, dtype=float)
    ncv = min(N - 1, max(2 * count + 1, 16))
    arpack_ok = True
    try:
        mu, V = spla.eigs(op, k=count, which="LM", ncv=ncv, tol=tol, v0=np.random.default_rng(3).standard_normal(N))
    except spla.ArpackNoConvergence as exc:
        mu, V, arpack_ok = exc.eigenvalues, exc.eigenvectors, False
    if mu.size < k:
        raise SolverError(f"ARPACK returned {mu.size} of the {k} eigenvalues asked for at lmax {operator.lmax}")
    lam_all = 1.0 / mu
    radius = float(np.max(np.abs(lam_all))) * (1 - 1e-6)
    order = np.lexsort((lam_all.imag, -lam_all.real))[:k]
    lam, V = lam_all[order], V[:, order]
    V = V / np.linalg.norm(V, axis=0)
    resid = np.array([np.linalg.norm(red.apply(V[:, i].real) + 1j * red.apply(V[:, i].imag) - lam[i] * V[:, i]) / norm for i in range(k)])
    pb = operator.basis
    tails = np.array([max(pb.tails(np.abs(np.concatenate([[0.0], V[:, i]])))) for i in range(k)])
    errors = (resid + EPS + tails**2) * norm / np.abs(lam)
    # the map: dense spectrum of the coarse Galerkin matrix (nested: the leading block of 𝓛 at degree coarse_lmax)
    coarse = SO4Operator(operator.model, lmax=min(coarse_lmax, operator.lmax))
    mu_map = sla.eigvals(coarse.matrix.toarray()[1:, 1:])
    slow = mu_map[mu_map.real >= (1 + SELECTION_MARGIN) * lam[-1].real]
    uncovered = slow[np.abs(slow) >= radius]
    notes = []
    if not arpack_ok:
        notes.append("ARPACK did not converge")
    if failed[0]:
        notes.append(f"{failed[0]} inner solve(s) missed their tolerance")
    if np.any(errors > tol):
        b = int(np.argmax(errors))
        notes.append(f"estimated relative error {errors[b]:.2g} > tol {tol:g} for lambda_{b + 1} = {lam[b]:.6g}")
    if uncovered.size:
        notes.append(f"the degree-{coarse.lmax} map has {uncovered.size} slow eigenvalue(s) outside the searched disc |lambda| < {radius:.3g} "
                     f"(e.g. {uncovered[0]:.4g}): the selection by real part is not certified")
    rate = -float(lam[0].real)
    if not rate > 0:
        notes.append(f"lambda_1 = {lam[0]:.6g} does not decay")
    converged = not notes
    wall = time.perf_counter() - t0
    return SO4SpectrumResult(
        eigenvalues=lam, relaxation_time=1.0 / rate if rate > 0 else math.inf, residuals=resid, errors=errors, tails=tails,
        disc_radius=radius, map_eigenvalues=mu_map, converged=converged, lmax=operator.lmax, tolerance=tol, wall_time_s=wall,
        counters={"unknowns": N, "inner_solves": calls[0],
                  "gmres_iterations": red.iterations, "matvecs": red.matvecs, "preconditioner_applications": red.pre.applications,
                  "preconditioner_setup_s": red.pre.setup_time_s},
        message="shift-invert Arnoldi at 0 with preconditioned GMRES inner solves, selected by real part"
        + ("" if converged else "; NOT CONVERGED: " + "; ".join(notes)),
        eigenvectors=np.vstack([np.zeros((1, k), V.dtype), V]),
    )


# -- time evolution -----------------------------------------------------------------------------------
#: Alexander's SDIRK3: γ the root of γ³ - 3γ² + 3γ/2 - 1/6 = 0 in (1/6, 1/2) (L-stable, stiffly accurate)
SDIRK3_GAMMA = 0.43586652150845899941
_T2 = (1 + SDIRK3_GAMMA) / 2
_B1 = -(6 * SDIRK3_GAMMA**2 - 16 * SDIRK3_GAMMA + 1) / 4
_B2 = (6 * SDIRK3_GAMMA**2 - 20 * SDIRK3_GAMMA + 5) / 4
#: the Butcher tableau: a_ij (lower triangular, diagonal γ), b = last row
SDIRK3_A = np.array([[SDIRK3_GAMMA, 0.0, 0.0], [_T2 - SDIRK3_GAMMA, SDIRK3_GAMMA, 0.0], [_B1, _B2, SDIRK3_GAMMA]])


@dataclass(frozen=True)
class SO4EvolutionResult:
    """x(t) at ``times`` (m,), ``coefficients`` (m, size); ``masses`` (m,) ∫P dA₊dA₋; ``steps`` taken with ``dt``;
    ``converged`` every stage's Krylov solve met its tolerance; the method's declared global error is O(dt³)."""

    times: np.ndarray
    coefficients: np.ndarray = field(repr=False)
    masses: np.ndarray = field(repr=False)
    dt: float = 0.0
    steps: int = 0
    converged: bool = False
    wall_time_s: float = 0.0
    counters: dict = field(default_factory=dict)
    message: str = ""


@limit_threads
def so4_evolve(operator: SO4Operator, x0, *, t_final: float, dt: float, save_every: int = 1, krylov_tol: float = 1e-12,
               restart: int = 40, maxiter: int = 20) -> SO4EvolutionResult:
    """Integrate ∂x/∂t = 𝓛x from ``x0`` (size,) to ``t_final`` with SDIRK3 steps of ``dt`` (module docstring).

    The step is shortened to t_final / ceil(t_final / dt).  Each stage solve stops at a residual
    ``krylov_tol`` relative to ‖x‖ (the stage error it leaves is that size per step).
    """
    if not isinstance(operator, SO4Operator):
        raise InvalidTypeError(f"operator must be an SO4Operator, got {operator!r}")
    x = operator.basis.check_coefficients(finite_array("x0", x0)).copy()
    t_final = real("t_final", t_final, minimum=0.0, strict=True)
    dt = real("dt", dt, minimum=0.0, strict=True)
    save_every = integer("save_every", save_every, minimum=1)
    krylov_tol = real("krylov_tol", krylov_tol, minimum=0.0, strict=True)
    t0 = time.perf_counter()
    steps = max(1, math.ceil(t_final / dt - 1e-12))
    h = t_final / steps
    pre = _preconditioner(operator)
    g = SDIRK3_GAMMA
    mu = 1.0 / (g * h)
    counters = {"gmres_iterations": 0, "matvecs": 0}
    ok_all = True

    def stage(rhs: np.ndarray, atol: float) -> np.ndarray:
        """k with (𝟙 - γh𝓛) k = rhs, i.e. (μ - 𝓛) k = μ rhs, right-preconditioned by (μ - K)⁻¹."""
        nonlocal ok_all

        def mv(z):
            w = pre.solve_shifted(z, mu)
            counters["matvecs"] += 1
            return mu * w - operator.apply(w)

        z, info, it = _gmres(mv, mu * rhs, atol=mu * atol, restart=restart, maxiter=maxiter)
        counters["gmres_iterations"] += it
        ok_all = ok_all and info == 0
        return pre.solve_shifted(z, mu)

    times, saved, masses = [0.0], [x.copy()], [operator.basis.mass(x)]
    for s in range(1, steps + 1):
        atol = krylov_tol * float(np.linalg.norm(x))
        # stage values U_i = x + h Σ_j a_ij 𝓛U_j; with F_j = 𝓛U_j: U_i = (𝟙 - γh𝓛)⁻¹ (x + h Σ_{j<i} a_ij F_j)
        F = []
        U = x
        for i in range(3):
            rhs = x + h * sum(SDIRK3_A[i, j] * F[j] for j in range(i)) if i else x
            U = stage(rhs, atol)
            F.append((U - rhs) / (g * h))  # 𝓛U_i without another application
        x = U  # stiffly accurate: the last stage is the step
        if not np.all(np.isfinite(x)):
            raise SolverError(f"the SDIRK3 evolution gave non-finite numbers at step {s}")
        if s % save_every == 0 or s == steps:
            times.append(s * h)
            saved.append(x.copy())
            masses.append(operator.basis.mass(x))
    wall = time.perf_counter() - t0
    return SO4EvolutionResult(times=np.array(times), coefficients=np.array(saved), masses=np.array(masses), dt=h, steps=steps,
                              converged=ok_all, wall_time_s=wall, counters=counters,
                              message="SDIRK3 (Alexander, L-stable, order 3) with preconditioned GMRES stages"
                              + ("" if ok_all else "; NOT CONVERGED: a stage's Krylov solve missed its tolerance"))
