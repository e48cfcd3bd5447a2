"""The relaxation spectrum of the discretised generator 𝓛: its slowest nonzero eigenvalues.

Deflation of the mass.  The row of the l = 0 coefficient of 𝓛 is identically zero (mass
is conserved), so

    𝓛 = [[0, 0], [g, 𝓛']]     (x = (x₀, x'), x₀ the l = 0 coefficient),

and spec(𝓛) = {0} ∪ spec(𝓛').  A forward eigenvector of λ ≠ 0 is (0, v') with
𝓛'v' = λv'; a backward one (𝓛ᵀw = λw, the L²(dA) adjoint since the basis is
orthonormal) is (w₀, w') with 𝓛'ᵀw' = λw' and w₀ fixed by ∫ f π dA = 0.

Selection by real part.  The slowest modes are the eigenvalues of largest real part,
which need not be those of smallest modulus: a Zeeman field makes slow modes with large
imaginary parts (λ = -0.425 ± 20i next to the real -0.81).  The eigenvalues are taken
from shift-invert Arnoldi runs, each at a shift σ with Re σ = s > 0 (right of the
spectrum, so 𝓛' - σ is never singular for a generator):

1. a map: the dense spectrum of the leading block of 𝓛' of degree ≤ ``COARSE_LMAX``
   (the Galerkin matrix of that degree; for lmax ≤ ``COARSE_LMAX`` it is the whole
   matrix and the selection is exact, by LAPACK);
2. a run at the real shift s; the eigenvalues it returns are all those in the open
   disc |λ - s| < R around its shift (R = the distance of the farthest one returned);
3. the rectangle R = [Re λ_k - 10 %, max(0, Re of the map)] × [-Y, Y], Y the largest
   |Im| of the map's eigenvalues in that strip (and of the k found), must be covered by
   the discs: a sweep up the imaginary axis places a run at σ = s + iy at the first
   height y not covered (its conjugate disc comes free: 𝓛' is real).  Each eigenvalue is
   taken from the first disc that contains it, so the union keeps multiplicities.  The
   k of largest real part are returned.

Certified: every eigenvalue of 𝓛' inside R is found, and R holds every slow mode of
the map.  Limit: a slow mode with |Im λ| > Y, i.e. beyond every slow mode the
degree-``COARSE_LMAX`` map shows (its eigenfunction not resolved at that degree), would
be missed.  The resolution check below flags most such problems (their
slow eigenvectors are then themselves under-resolved), but it is not a proof.

Precision.  An eigenvalue of a well-conditioned matrix is known to about ε‖𝓛'‖₁ (ε the
double-precision epsilon): a relative error of ε‖𝓛'‖₁/|λ|, which exceeds any useful
tolerance when |λ₁| ≈ e⁻⁴⁰ of the fast rates (energy barriers of 40 kT).  When the model
has a Gibbs law π = exp(-βh)/Z (``Model.gibbs_beta`` is not None: Casimir dissipation
with isotropic noise, or noise-matched dissipation), the backward generator splits in
L²(π) into a symmetric part, the noise and dissipation, with the Dirichlet form

    E(f, g) = ½ Σ_i ∫ (A_i f)(A_i g) π dA,      A_i f = (Π × σ_i)·∇f,

and an antisymmetric part, the Hamiltonian transport X_h·∇ (X_h = Π × ∇h, div(π X_h) = 0).
For a real eigenpair λ = -E(f, f)/⟨f, f⟩_π: a ratio of sums of non-negative terms, with
no cancellation.  Such precision-limited eigenvalues ((r + ε)‖𝓛'‖₁ > tol |λ| / 10 with the backward
error r at round-off: precision may take a tenth of tol) are recomputed
so: the backward eigenvectors of the p of them span the dominant invariant subspace of
𝓛'⁻ᵀ (block inverse iteration at 0: its rate |λ_p/λ_{p+1}| is tiny exactly there), and
λ is the eigenvalue of the p × p pencil (-E + T) c = λ M c with T_ij = ⟨f_i, X_h·∇f_j⟩_π,
M_ij = ⟨f_i, f_j⟩_π (for p = 1, T = 0: the formula above).  The integrals use a Gauss
grid fine enough for π = exp(-β(h - h_min)) and are repeated on a finer one; their
agreement is the precision reported.  Without a Gibbs law, or for a complex
precision-limited eigenvalue, the value is returned with ``converged = False``.

Resolution.  For peaked laws the forward eigenvector ~ π f is what the truncation must
resolve.  The truncation error of an eigenvalue is estimated from the spectral tail of its
eigenvector as tail² ‖𝓛'‖₁/|λ| (Galerkin eigenvalues err like the square of the
eigenvector's truncation; the factor ‖𝓛'‖₁/|λ| makes it relative, and carries the
amplification for |λ₁| ≪ the fast rates).  This is an empirical estimate, not a bound: on
the paper's rigid body it overestimates the error 50 to 10⁴ times, on the 40 kT magnet
about 10⁴ times.  Each eigenvector is checked with
:func:`~fokker_planck.geometry.resolution.check_resolution` at the tail tolerance that makes the
estimate ≤ tol; ``resolution`` is the worst of these checks (largest tail/tolerance) over
the k forward eigenvectors and the refined backward eigenfunctions.

Degenerate noise.  Noise of rank < 2 can leave conserved quantities (the Kubo
oscillator conserves Π₃): 𝓛' then has eigenvalues 0 and the invariant law is not
unique.  That is a :class:`~fokker_planck.errors.SolverError` (one line), not a spectrum.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fokker_planck.checks import integer, real
from fokker_planck.geometry.harmonics import SpectralLayout, SphereBasis
from fokker_planck.errors import InvalidParameterError, SolverError
from fokker_planck.spectral.sphere.operator import FokkerPlanckOperator, rotation_generators
from fokker_planck.geometry.resolution import Resolution, check_resolution
from fokker_planck.threads import limit_threads

__all__ = ["SpectrumResult", "relaxation_spectrum", "COARSE_LMAX"]

#: degree of the dense map of the slow spectrum (the whole problem when lmax ≤ it); 80 unknowns keep
#: LAPACK on its unblocked, single-threaded paths (a threaded 120 × 120 eig stalls on a busy machine)
COARSE_LMAX = 8
#: at most this many shift-invert runs per call
MAX_RUNS = 24
#: ε, the unit round-off of double precision
#: seed of the Arnoldi start vector (results reproducible whatever ran before in the process)
ARNOLDI_SEED = 20180101
EPS = float(np.finfo(float).eps)
#: the share of Re λ_k by which the map's slow eigenvalues are looked for beyond λ_k
SELECTION_MARGIN = 0.1
#: a backward error at most this is round-off (the eigenpair converged): an error over tol is then precision's
ROUND_OFF_RESIDUAL = 1e3 * EPS
#: the share of tol an eigenvalue's precision may take (the rest is the truncation's); beyond it the Dirichlet
#: form recomputes the eigenvalue where the model has a Gibbs law
PRECISION_SHARE = 0.1
#: how much the trusted radius of a disc is shrunk (eigenvalues on its rim are not trusted)
RIM = 1e-6


@dataclass(frozen=True)
class SpectrumResult:
    """The k slowest nonzero eigenvalues of 𝓛, by decreasing real part (slowest first).

    ``eigenvalues`` (k,) complex; ``eigenvectors`` (size, k) the forward eigenvectors
    (l = 0 coefficient 0, unit 2-norm); ``relaxation_time`` = 1/|Re λ₁|; ``residuals`` the
    backward errors ‖𝓛'v - λv‖/(‖𝓛'‖₁‖v‖); ``errors`` the estimated relative error of
    each eigenvalue; ``refined`` which eigenvalues are Dirichlet-form Rayleigh quotients;
    ``resolution`` the worst resolution check; ``converged`` every check passed
    (:func:`relaxation_spectrum`).
    """

    eigenvalues: np.ndarray
    relaxation_time: float
    residuals: np.ndarray
    converged: bool
    wall_time_s: float
    counters: dict
    message: str
    lmax: int
    resolution: Resolution
    errors: np.ndarray
    refined: np.ndarray
    eigenvectors: np.ndarray = field(repr=False)
    truncation: np.ndarray | None = None
    reference_lmax: int | None = None


@limit_threads
def relaxation_spectrum(operator: FokkerPlanckOperator, *, k: int = 6, tol: float = 1e-12,
                        lmax_cap: int | None = None) -> SpectrumResult:
    """The ``k`` nonzero eigenvalues of 𝓛 with the largest real parts (the slowest decays).

    𝓛 is the Galerkin matrix of the forward generator on densities with respect to the
    area element dA of S²_c; its eigenvalue 0 (the invariant law) is deflated exactly.
    Complex eigenvalues come in conjugate pairs and both members are counted; ties in
    the real part are kept in the order of the imaginary part (the negative first).
    The method and its limits are in the module docstring.

    ``tol`` is the relative accuracy asked of each eigenvalue.  ``errors`` is each eigenvalue's
    precision plus its truncation error in lmax (``truncation``: the spectrum at degree
    ``reference_lmax`` = lmax + ΔL, :mod:`fokker_planck.spectral.truncation`).  ``converged`` means all of:
    the selection is certified (module docstring), every error is ≤ ``tol``, and Re λ₁ < 0.
    Otherwise ``message`` says which failed.  With ``lmax_cap`` (lmax = "auto") the degree is
    raised until the errors are ≤ tol, up to ``lmax_cap``; ``lmax`` says where the result was
    computed.  Raises :class:`SolverError` when the noise is degenerate and 𝓛' is singular
    (the invariant law is not unique).
    """
    from fokker_planck.spectral.truncation import compare_degrees

    k = integer("k (number of eigenvalues)", k, minimum=1)
    tol = real("tol (relative accuracy of the eigenvalues)", tol, minimum=0.0, strict=True)
    model, L0 = operator.model, operator.lmax
    t0 = time.perf_counter()

    operators = {L0: operator}

    def op(L: int) -> FokkerPlanckOperator:
        if L not in operators:
            operators[L] = FokkerPlanckOperator(model, lmax=L)
        return operators[L]

    s, ref, trunc, _ = compare_degrees(lambda L: _spectrum_at(op(L), k=k, tol=tol), L0, difference=_eigenvalue_difference,
                                       error=lambda r: r.errors, tol=tol, cap=lmax_cap,
                                       reference=lambda L, q: _spectrum_at(op(L), k=k, tol=tol, near=q.eigenvalues))
    errors = s.errors + trunc
    precise = bool(np.all(errors <= tol))
    notes = [] if s.converged else [s.message.split("NOT CONVERGED: ", 1)[-1]]
    if s.converged and not precise:
        bad = int(np.argmax(errors))
        notes.append(f"estimated relative error {errors[bad]:.2g} > tol {tol:g} for lambda_{bad + 1} = {s.eigenvalues[bad]:.6g}, "
                     f"of which {trunc[bad]:.2g} is truncation (against lmax {ref.lmax}); raise lmax or use lmax = \"auto\"")
    converged = bool(s.converged and precise)
    method = s.message.split("; NOT CONVERGED", 1)[0] + f"; truncation error from lmax {ref.lmax}"
    return replace(s, errors=errors, truncation=trunc, reference_lmax=ref.lmax, converged=converged,
                   wall_time_s=time.perf_counter() - t0,
                   message=method + ("" if converged else "; NOT CONVERGED: " + "; ".join(notes)))


def _eigenvalue_difference(a: SpectrumResult, b: SpectrumResult) -> np.ndarray:
    """|λ_i(L) - λ(L')| / |λ_i(L)| for the eigenvalue of the degree-L' spectrum nearest each λ_i(L)."""
    lam, ref = a.eigenvalues, b.eigenvalues
    return np.array([np.min(np.abs(ref - z)) / abs(z) for z in lam])


def _spectrum_at(operator: FokkerPlanckOperator, *, k: int, tol: float, near: np.ndarray | None = None) -> SpectrumResult:
    """The spectrum at this degree, ``errors`` its precision only (no truncation).  With ``near``
    (the truncation reference): the eigenvalue nearest each of ``near`` instead of a certified
    selection (:func:`_nearest_each`), refined and checked as the selection's are."""
    n = operator.size - 1
    if k > n - 2:
        raise InvalidParameterError(f"k must be <= {n - 2} for lmax={operator.lmax}, got {k}")
    t0 = time.perf_counter()
    Gp = operator.matrix[1:, 1:].tocsc()
    gnorm = float(abs(Gp).sum(axis=0).max())
    counter = {"solves": 0, "runs": 0}
    notes: list[str] = []

    if near is None:
        lam, vecs, certified = _select(operator, Gp, k, tol, counter, notes)
    else:
        lam, vecs, certified = *_nearest_each(operator, Gp, np.asarray(near), tol, counter), True
    _refuse_degenerate(operator, lam, gnorm)
    resid = np.array([np.linalg.norm(Gp @ vecs[:, i] - lam[i] * vecs[:, i]) / (gnorm * np.linalg.norm(vecs[:, i])) for i in range(k)])
    errors = (resid + EPS) * gnorm / np.abs(lam)
    refined = np.zeros(k, bool)
    # precision-limited: the error estimate is over its share of tol while the residual is at round-off (a converged
    # eigenpair whose |λ| is small against ‖𝓛'‖), not a poor iteration
    limited = np.flatnonzero((errors > PRECISION_SHARE * tol) & (resid <= ROUND_OFF_RESIDUAL))
    extra: list[Resolution] = []
    if limited.size:
        lam, errors, refined, extra = _refine_limited(operator, Gp, lam, errors, limited, tol, gnorm, counter, notes)
        order = np.lexsort((lam.imag, -lam.real))
        lam, vecs, resid, errors, refined = lam[order], vecs[:, order], resid[order], errors[order], refined[order]
    resolutions = [check_resolution(np.concatenate([[0.0], vecs[:, i]]), operator.lmax, tol=_tail_tolerance(lam[i], tol, gnorm),
                                    what=f"eigenvector {i + 1}") for i in range(k)] + extra
    worst = max(resolutions, key=lambda r: r.tail / r.tolerance)
    precise = bool(np.all(errors <= tol))
    rate = -float(lam[0].real)
    if not precise:
        bad = np.flatnonzero(errors > tol)
        notes.append(f"estimated relative error {errors[bad].max():.2g} > tol {tol:g} for lambda_{bad[0] + 1} = {lam[bad[0]]:.6g}")
    if not rate > 0:
        notes.append(f"lambda_1 = {lam[0]:.6g} does not decay")
    converged = bool(certified and precise and rate > 0)
    wall = time.perf_counter() - t0
    method = ("dense eigensolves of the order-m blocks (the model commutes with rotations about e3), "
              f"{counter['orders']} of {operator.lmax + 1} above the k-th real part by their Bendixson bound" if "orders" in counter
              else "shift-invert Arnoldi on the mass-deflated generator, selected by real part")
    if refined.any():
        method += f"; {int(refined.sum())} eigenvalue(s) from the Dirichlet form in L2(pi)"
    return SpectrumResult(
        eigenvalues=lam,
        relaxation_time=1.0 / rate if rate > 0 else math.inf,
        residuals=resid,
        converged=converged,
        wall_time_s=wall,
        counters={"unknowns": n, "solves": counter["solves"], "shift_invert_runs": counter["runs"]},
        message=method + ("" if converged else "; NOT CONVERGED: " + "; ".join(notes)),
        lmax=operator.lmax,
        resolution=worst,
        errors=errors,
        refined=refined,
        eigenvectors=np.vstack([np.zeros((1, k), vecs.dtype), vecs]),
    )


# -- selection by real part ------------------------------------------------------------
def _factor(A: sp.spmatrix, operator: FokkerPlanckOperator):
    """Sparse LU; a singular factor is a SolverError naming the likely cause."""
    try:
        return spla.splu(A.tocsc(), permc_spec="COLAMD")
    except RuntimeError as exc:  # SuperLU: "Factor is exactly singular"
        raise SolverError(_degenerate_message(operator, f"the deflated generator is singular ({exc})")) from None


def _degenerate_message(operator: FokkerPlanckOperator, what: str) -> str:
    cause = operator.numerical_degeneracy()
    if cause is not None:
        return f"{what}: {cause}"
    rank = operator.model.noise.rank
    if rank < 2:
        return (f"{what}: degenerate noise of rank {rank} leaves conserved quantities or fixed points, so the invariant law is not unique "
                "and there is no relaxation spectrum; use noise vectors spanning at least two directions")
    return f"{what}: the invariant law is not unique"


def _refuse_degenerate(operator: FokkerPlanckOperator, lam: np.ndarray, gnorm: float) -> None:
    """Eigenvalues 0 of 𝓛' (to round-off) with noise of rank < 2 are conserved quantities."""
    if operator.model.noise.rank >= 2:
        return  # ergodic (Hörmander: L₁, L₂ and [L₁, L₂] span): tiny λ are real physics
    zero = np.abs(lam) <= 1e3 * EPS * gnorm
    if zero.any():
        raise SolverError(_degenerate_message(operator, f"{int(zero.sum())} eigenvalue(s) of the deflated generator are 0 to round-off"))


def _nearest(Gp: sp.csc_matrix, shift: complex, count: int, tol: float, operator, counter: dict):
    """The ``count`` eigenvalues of 𝓛' nearest ``shift`` and the trusted radius of their disc."""
    n = Gp.shape[0]
    cplx = shift.imag != 0
    A = Gp - (shift if cplx else shift.real) * sp.identity(n, format="csc")
    lu = _factor(A, operator)
    counter["runs"] += 1

    def inv(v):
        counter["solves"] += 1
        if not cplx and np.iscomplexobj(v):
            return lu.solve(np.ascontiguousarray(v.real)) + 1j * lu.solve(np.ascontiguousarray(v.imag))
        return lu.solve(np.asarray(v, dtype=complex if cplx else float))

    op = spla.LinearOperator((n, n), matvec=inv, dtype=complex if cplx else float)
    ncv = min(n - 1, max(2 * count + 1, 40))
    ok = True
    try:
        # a fixed start vector: ARPACK's own is drawn from a generator shared by the process, so the
        # answer (within tol) would depend on what ran before
        v0 = np.random.default_rng(ARNOLDI_SEED).standard_normal(n).astype(complex if cplx else float)
        mu, V = spla.eigs(op, k=count, which="LM", ncv=ncv, tol=0.01 * tol, v0=v0)  # residuals well inside tol
    except spla.ArpackNoConvergence as exc:
        mu, V, ok = exc.eigenvalues, exc.eigenvectors, False
    lam = shift + 1.0 / mu
    radius = float(np.max(np.abs(lam - shift))) if lam.size else 0.0
    return lam, V, radius * (1 - RIM), ok


#: the shift for the eigenvalue nearest λ is λ(1 + this): never exactly on an eigenvalue, and nearer the one
#: sought than any other unless the two lie within this share of |λ|
NEAR_OFFSET = 1e-7


def _nearest_each(operator, Gp, targets: np.ndarray, tol: float, counter: dict):
    """For each target z (a degree-L eigenvalue), the eigenpair of 𝓛' nearest z: one shift-invert run per
    cluster of targets within 1 % of each other (conjugate pairs from one run).  Not a selection: the truncation
    reference (:func:`relaxation_spectrum`) only needs the degree-L' continuation of each degree-L eigenvalue."""
    lam = np.empty(targets.size, complex)
    vecs = np.empty((Gp.shape[0], targets.size), complex)
    done = np.zeros(targets.size, bool)
    for i, z in enumerate(targets):
        if done[i]:
            continue
        zc = complex(z.real, abs(z.imag))
        group = [j for j in range(targets.size) if not done[j]
                 and abs(complex(targets[j].real, abs(targets[j].imag)) - zc) <= 0.01 * abs(zc)]
        shift = zc * (1 + NEAR_OFFSET)
        mu, V, _, _ = _nearest(Gp, shift, min(Gp.shape[0] - 2, len(group) + 2), tol, operator, counter)
        cand, cvec = list(mu), list(V.T)
        if shift.imag != 0:  # the mirror eigenvalues come free: 𝓛' is real
            cand, cvec = cand + [np.conj(x) for x in mu], cvec + [np.conj(v) for v in V.T]
        cand = np.array(cand)
        for j in group:
            b = int(np.argmin(np.abs(cand - targets[j])))
            lam[j], vecs[:, j], done[j] = cand[b], cvec[b], True
    return lam, vecs


def _gather(runs: list) -> tuple[np.ndarray, np.ndarray]:
    """Each eigenvalue from the first disc (or mirror disc of a complex shift) that holds it."""
    vals, vecs = [], []
    for j, (shift, lam, V, rho) in enumerate(runs):
        def earlier(z):
            return any(abs(z - c) < r or (c.imag != 0 and abs(z - np.conj(c)) < r) for c, _, _, r in runs[:j])
        for i, z in enumerate(lam):
            if abs(z - shift) < rho and not earlier(z):
                vals.append(z)
                vecs.append(V[:, i])
            zc = np.conj(z)
            if shift.imag != 0 and abs(z - shift) < rho and abs(zc - shift) >= rho and not earlier(zc):
                vals.append(zc)
                vecs.append(np.conj(V[:, i]))
    if not vals:
        return np.zeros(0, complex), np.zeros((runs[0][2].shape[0], 0), complex)
    return np.array(vals, complex), np.array(vecs).T


def _first_gap(left: float, right: float, top: float, runs: list) -> float | None:
    """The least height y ∈ [0, top] at which no single disc holds both left + iy and right + iy, or None.

    Discs are convex, so a disc holding both ends holds the segment; the sweep climbs from one
    disc's upper reach to the next, so the rectangle [left, right] × [0, top] is covered iff None.
    """
    y = 0.0
    while y <= top:
        reach = None
        for c, _, _, r in runs:
            cy = abs(c.imag)
            dx = max(abs(left - c.real), abs(right - c.real))
            if dx < r:
                half = math.sqrt(r * r - dx * dx)
                if cy - half < y < cy + half or (y == 0.0 and c.imag == 0 and half > 0):
                    reach = max(reach or y, cy + half)
        if reach is None or reach <= y:
            return y
        y = reach * (1 + 1e-12) + 1e-300
    return None


def _slowest(lam: np.ndarray, k: int) -> np.ndarray:
    """Indices of the k eigenvalues of largest real part (ties: by imaginary part)."""
    lam = np.where(np.abs(lam.imag) <= 1e-14 * np.abs(lam), lam.real + 0j, lam)
    return np.lexsort((lam.imag, -lam.real))[:k]


def _select(operator, Gp, k: int, tol: float, counter: dict, notes: list):
    """The k eigenpairs of 𝓛' of largest real part (module docstring) and whether certified."""
    n = Gp.shape[0]
    Lc = min(COARSE_LMAX, operator.lmax)
    if commutes_with_rotations_about_e3(operator.model):
        picked = _select_orders(operator, Gp, k)
        if picked is not None:
            counter["orders"] = picked[2]
            return picked[0], picked[1], True
    if Lc == operator.lmax:  # small: the dense spectrum is the answer
        lam, V = sla.eig(Gp.toarray())
        pick = _slowest(lam, k)
        return lam[pick], V[:, pick], True
    idx = SpectralLayout(operator.lmax).restriction(Lc)[1:] - 1
    coarse = sla.eigvals(Gp[idx][:, idx].toarray())
    mags = np.sort(np.abs(coarse))
    scale = float(np.abs(Gp[idx][:, idx]).sum(axis=0).max())
    s = max(0.25 * float(mags[min(k, mags.size) - 1]), 1e-8 * scale)
    count = min(n - 2, max(2 * k, k + 6))
    bound = _ImaginaryBound(operator, Gp)
    runs = []
    lam, V, rho, ok = _nearest(Gp, complex(s, 0.0), count, tol, operator, counter)
    runs.append((complex(s, 0.0), lam, V, rho))
    all_ok = ok
    while True:
        vals, vecs = _gather(runs)
        gap: float | None = 0.0
        if vals.size >= k:
            pick = _slowest(vals, k)
            edge = float(vals[pick[-1]].real)
            left = edge - SELECTION_MARGIN * abs(edge)
            slow_map = coarse[coarse.real >= left]
            right = max(0.0, float(slow_map.real.max(initial=0.0)))
            top = max(float(np.abs(slow_map.imag).max(initial=0.0)), float(np.abs(vals[pick].imag).max()), bound(left))
            gap = _first_gap(left, right, top, runs)
        if gap is None:
            return vals[pick], vecs[:, pick], all_ok
        if counter["runs"] >= MAX_RUNS:
            notes.append(f"selection not certified after {MAX_RUNS} shift-invert runs: the strip Re lambda >= {left:.4g} is covered "
                         f"up to |Im lambda| = {gap:.4g}, not to the numerical-range bound {top:.4g}")
            if vals.size < k:
                raise SolverError(f"could not find {k} eigenvalues of the deflated generator in {MAX_RUNS} shift-invert runs")
            return vals[pick], vecs[:, pick], False
        if gap == 0.0:  # the real disc is too small: widen it
            count = min(n - 2, 2 * count)
            lam, V, rho, ok = _nearest(Gp, complex(s, 0.0), count, tol, operator, counter)
            runs[0] = (complex(s, 0.0), lam, V, rho)
        else:
            shift = complex(s, gap)
            lam, V, rho, ok = _nearest(Gp, shift, min(n - 2, k + 4), tol, operator, counter)
            runs.append((shift, lam, V, rho))
        all_ok = all_ok and ok


class _ImaginaryBound:
    """y(left) ≥ |Im λ| of every eigenvalue of 𝓛' with Re λ ≥ left (docs/maths.md §9.5).

    With H, K the symmetric and antisymmetric parts of 𝓛' and N = diag(½ μ_min(S) l(l+1)) ≤ the noise's
    Dirichlet form (μ_min the least eigenvalue of the noise covariance S), an eigenvector v (‖v‖ = 1) with
    Re λ ≥ left has v*Nv ≤ c - left, c = λ_max(H + N), so |Im λ| = |v*Kv| ≤ ‖N^-1/4 K N^-1/4‖ ‖N^1/4 v‖²
    ≤ κ (c - left)^1/2.  Without full-rank noise (μ_min = 0), Bendixson's ‖K‖ alone.
    """

    def __init__(self, operator, Gp) -> None:
        K = ((Gp - Gp.T) * 0.5).tocsr()
        self.bendixson = float(abs(K).sum(axis=0).max())  # ‖K‖₁ ≥ ‖K‖₂ (K antisymmetric)
        self.kappa = None
        mu = float(np.linalg.eigvalsh(operator.model.noise.covariance)[0])
        if mu > 1e-12 * float(np.trace(operator.model.noise.covariance)):
            l = SpectralLayout(operator.lmax).arrays[0][1:].astype(float)
            N = 0.5 * mu * l * (l + 1)
            H = ((Gp + Gp.T) * 0.5).tocsr() + sp.diags(N)
            try:
                c = float(spla.eigsh(H, k=1, which="LA", return_eigenvectors=False, v0=np.ones(H.shape[0]))[0])
            except spla.ArpackNoConvergence:
                return
            D = sp.diags(N ** -0.25)
            self.c, self.kappa = c + 1e-8 * abs(c), float(abs(D @ K @ D).sum(axis=0).max())

    def __call__(self, left: float) -> float:
        if self.kappa is None:
            return self.bendixson
        return min(self.bendixson, self.kappa * math.sqrt(max(self.c - left, 0.0)))


# -- models that commute with rotations about e₃: one block per order m (issue of modes the map misses)
def commutes_with_rotations_about_e3(model) -> bool:
    """Whether 𝓛 commutes with every rotation about e₃, read off the model exactly (docs/maths.md §9.5).

    With J the generator of those rotations (JΠ = e₃ × Π), 𝓛 commutes with them when the drift
    ω(Π) = w0 + W1Π + W2(Π, Π) is equivariant, Jω(Π) = Dω(Π)JΠ, and JS = SJ for the noise
    covariance S (the proof of :func:`~fokker_planck.spectral.sphere.operator.parity_symmetries` with R = e^{tJ},
    differentiated at t = 0).  J has integer entries, so the conditions are sums of ±coefficients,
    tested in exact rational arithmetic: never claimed on round-off.  A non-quadratic h: False.
    """
    from fractions import Fraction

    poly = model.omega_polynomial()
    if poly is None:
        return False
    w0, W1, W2 = ([[Fraction(x) for x in np.ravel(a)]] for a in poly)
    w0, W1, W2 = w0[0], np.array(W1[0], dtype=object).reshape(3, 3), np.array(W2[0], dtype=object).reshape(3, 3, 3)
    S = np.array([Fraction(x) for x in np.ravel(model.noise.covariance)], dtype=object).reshape(3, 3)
    J = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 0]], dtype=object)
    Q = (W2 + W2.transpose(0, 2, 1)) / 2  # the symmetric part: the quadratic form that ω has
    lin = J.dot(W1) - W1.dot(J)
    quad = np.einsum("jk,kab->jab", J, Q) - np.einsum("jab,ac->jcb", Q, J) - np.einsum("jab,bc->jac", Q, J)
    quad = quad + quad.transpose(0, 2, 1)
    return (all(x == 0 for x in J.dot(np.array(w0, dtype=object))) and all(x == 0 for x in lin.ravel())
            and all(x == 0 for x in quad.ravel()) and all(x == 0 for x in (J.dot(S) - S.dot(J)).ravel()))


#: dense eigensolves of the order blocks are used while the work Σ size³ stays below this
ORDER_BLOCK_WORK = 4e9


def _select_orders(operator, Gp, k: int):
    """The k eigenpairs of 𝓛' of largest real part for a model that commutes with rotations about e₃, or
    None when the dense work is too large (docs/maths.md §9.5).

    𝓛' is block diagonal over the order m (the rotations act on (cos mφ, sin mφ) by rotation; cross entries
    are round-off and dropped).  The blocks are taken by decreasing Bendixson bound λ_max((B + Bᵀ)/2) ≥ Re λ of
    every eigenvalue of block B, each solved densely (LAPACK), until the bound of the next block is below the
    k-th real part found: no eigenvalue that is left out can be slower.
    """
    m = SpectralLayout(operator.lmax).arrays[1][1:]
    blocks = [np.flatnonzero(m == j) for j in range(operator.lmax + 1)]
    if sum(float(b.size) ** 3 for b in blocks) > ORDER_BLOCK_WORK:
        return None
    subs = [Gp[b][:, b].toarray() for b in blocks]
    bounds = np.array([float(np.linalg.eigvalsh(0.5 * (B + B.T))[-1]) for B in subs])
    vals, vecs = [], []
    n = Gp.shape[0]
    for j in np.argsort(-bounds):
        if len(vals) >= k and bounds[j] < np.sort(np.real(vals))[-k]:
            break
        lam, V = sla.eig(subs[j])
        for i in range(lam.size):
            v = np.zeros(n, complex)
            v[blocks[j]] = V[:, i]
            vals.append(lam[i])
            vecs.append(v)
    vals = np.array(vals)
    pick = _slowest(vals, k)
    return vals[pick], np.array(vecs).T[:, pick], len({int(i) for i in range(len(blocks)) if bounds[i] >= np.sort(np.real(vals))[-k]})


# -- precision-limited eigenvalues: the Dirichlet form in L²(π) -------------------------------
def _tail_tolerance(lam: complex, tol: float, gnorm: float) -> float:
    """The largest spectral tail of an eigenvector for which tail² ‖𝓛'‖₁/|λ| ≤ tol (module docstring)."""
    return math.sqrt(tol * abs(lam) / gnorm)


def _refine_limited(operator, Gp, lam, errors, limited, tol, gnorm, counter, notes):
    """Recompute the precision-limited eigenvalues from the Dirichlet form (module docstring)."""
    lam, errors = lam.copy(), errors.copy()
    refined = np.zeros(lam.size, bool)
    model = operator.model
    beta = model.gibbs_beta
    if beta is None:
        notes.append(f"|lambda| below the double-precision floor eps*||L'|| / tol = {EPS * gnorm / tol:.2g} "
                     "and the model has no Gibbs law to recompute it from")
        return lam, errors, refined, []
    if np.any(np.abs(lam[limited].imag) > tol * np.abs(lam[limited])):
        notes.append("a precision-limited eigenvalue is complex: the Dirichlet-form quotient needs a real eigenpair")
        return lam, errors, refined, []
    p = limited.size
    if np.max(np.abs(lam[limited])) >= np.min(np.abs(np.delete(lam, limited)), initial=math.inf):
        notes.append("the precision-limited eigenvalues are not the smallest in modulus: no invariant subspace to refine them in")
        return lam, errors, refined, []
    p = _cluster_size(operator, Gp, p, counter)
    W = _backward_subspace(operator, Gp, p, counter)
    if W is None:
        notes.append(f"the backward eigenvectors of the {p} slowest modes did not separate from the rest under inverse iteration")
        return lam, errors, refined, []
    L = operator.lmax
    values = []
    extra_res = []
    for extra in _quadrature_degrees(operator, beta):
        values.append(_pencil(operator, W, beta, extra))
    ref, fine = values[0], values[1]
    disagreement = np.abs(fine - ref) / np.abs(fine)
    for i in limited:  # the pencil's eigenvalue nearest each (a cluster of p ≥ limited.size: degenerate slow modes)
        j = int(np.argmin(np.abs(fine - lam[i])))
        lam[i] = fine[j]
        errors[i] = max(float(disagreement[j]), 1e-14)
        refined[i] = True
    for j in range(p):
        w = np.concatenate([[0.0], W[:, j]])
        extra_res.append(check_resolution(w, L, tol=_tail_tolerance(fine[j], tol, gnorm), what=f"backward eigenfunction {j + 1}"))
    return lam, errors, refined, extra_res


#: the slow cluster ends at the first Ritz value this many times larger in modulus than the one before
CLUSTER_GAP = 10.0


def _cluster_size(operator, Gp, p: int, counter: dict) -> int:
    """The number p' ≥ p of slowest modes that block inverse iteration separates quickly from the rest:
    up to the first gap |λ_j+1| ≥ :data:`CLUSTER_GAP` |λ_j|, j ≥ p (degenerate or near slow modes, such as
    a cubic magnet's triplet and doublet of inter-well modes, go together)."""
    n = Gp.shape[0]
    q = min(n - 2, p + 8)
    lu = _factor(Gp, operator)
    Q = np.linalg.qr(np.random.default_rng(20240614).standard_normal((n, q)))[0]
    for _ in range(6):
        Q = np.linalg.qr(np.column_stack([lu.solve(np.ascontiguousarray(Q[:, j]), trans="T") for j in range(q)]))[0]
        counter["solves"] += q
    mu = np.sort(np.abs(sla.eigvals(Q.T @ (Gp.T @ Q))))
    for j in range(p - 1, q - 1):
        if mu[j + 1] >= CLUSTER_GAP * mu[j]:
            return j + 1
    return p


def _backward_subspace(operator, Gp, p: int, counter: dict, max_iter: int = 60) -> np.ndarray | None:
    """Orthonormal basis (n, p) of the dominant invariant subspace of 𝓛'⁻ᵀ (block inverse iteration)."""
    lu = _factor(Gp, operator)
    Q = np.linalg.qr(np.random.default_rng(20240613).standard_normal((Gp.shape[0], p)))[0]
    for _ in range(max_iter):
        Z = np.column_stack([lu.solve(np.ascontiguousarray(Q[:, j]), trans="T") for j in range(p)])
        counter["solves"] += p
        Qn = np.linalg.qr(Z)[0]
        change = np.linalg.norm(Qn - Q @ (Q.T @ Qn))
        Q = Qn
        if change < 1e-14 * math.sqrt(p):
            return Q
    return None


def _quadrature_degrees(operator, beta: float) -> tuple[int, int]:
    """Extra grid degrees for π f²: enough for exp(-β(h - h_min)), and a finer grid to check it."""
    h = operator.energy_grid
    spread = beta * float(h.max() - h.min())
    base = 2 * int(math.ceil(spread)) + 32
    return base, base + 32 + operator.lmax // 2


def _pencil(operator, W: np.ndarray, beta: float, extra: int) -> np.ndarray:
    """Eigenvalues of (-E + T) c = λ M c on a Gauss grid of extra degree ``extra`` (module docstring)."""
    L = operator.lmax
    model = operator.model
    grid = SphereBasis(lmax=L, radius=model.radius, extra_degree=extra)
    pts, wts = grid.points, grid.weights
    h = model.hamiltonian.value(pts)
    wpi = wts * np.exp(-beta * (h - h.min()))  # π dA up to 1/Z, ≤ 1: no overflow, no cancellation
    gens = rotation_generators(L)
    p = W.shape[1]
    F = []      # f_j on the grid, π-orthogonal to constants
    Lf = []     # L_a f_j on the grid, a = 1, 2, 3
    for j in range(p):
        w = np.concatenate([[0.0], W[:, j]])
        f = grid.synthesis(w)
        f = f - np.sum(wpi * f) / np.sum(wpi)  # the l = 0 coefficient from ∫ f π dA = 0
        F.append(f)
        Lf.append([grid.synthesis(g @ w) for g in gens])
    sig = model.noise.vectors
    grad = model.hamiltonian.gradient(pts)
    M = np.empty((p, p))
    E = np.empty((p, p))
    T = np.empty((p, p))
    Af = [[sum(-sig[a, b] * Lf[j][b] for b in range(3)) for a in range(sig.shape[0])] for j in range(p)]
    Xf = [sum(-grad[..., b] * Lf[j][b] for b in range(3)) for j in range(p)]  # X_h·∇f = -Σ_b ∂_b h L_b f
    for i in range(p):
        for j in range(p):
            M[i, j] = np.sum(wpi * F[i] * F[j])
            E[i, j] = 0.5 * sum(np.sum(wpi * Af[i][a] * Af[j][a]) for a in range(sig.shape[0]))
            T[i, j] = np.sum(wpi * F[i] * Xf[j])
    if p == 1:
        return np.array([-E[0, 0] / M[0, 0]], complex)
    vals = sla.eigvals(-E + T, M)
    return vals[np.lexsort((vals.imag, -vals.real))]
