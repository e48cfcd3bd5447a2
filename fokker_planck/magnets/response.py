"""The linear algebra of correlations and response: the slow block, τ_int, τ_ef, χ(ω) (docs/maths.md §15.3)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla

from fokker_planck.errors import SolverError
from fokker_planck.magnets.units import EPS
from fokker_planck.systems.model import Model, QuadraticHamiltonian

if TYPE_CHECKING:  # (the problem builds its blocks: an annotation only)
    from fokker_planck.magnets.problem import MagnetProblem

_SQRT_4PI_3 = math.sqrt(4.0 * math.pi / 3.0)


def _unit_coefficients(lmax: int, e: np.ndarray) -> np.ndarray:
    """Real coefficients (size,) of e·n: n₃ = √(4π/3) B₁₀, n₁ = -√(4π/3) C₁₁, n₂ = -√(4π/3) S₁₁ (Condon–Shortley)."""
    from fokker_planck.geometry.harmonics import SpectralLayout

    lay = SpectralLayout(lmax)
    a = np.zeros(lay.size)
    a[int(lay.index(1, 0, 0))] = _SQRT_4PI_3 * e[2]
    a[int(lay.index(1, 1, 0))] = -_SQRT_4PI_3 * e[0]
    a[int(lay.index(1, 1, 1))] = -_SQRT_4PI_3 * e[1]
    return a


class _Block:
    """A block of 𝓛′ (the connected components of its sparsity graph that hold ``support``, indices into
    x′ = x without its l = 0 coefficient), its LU and its precision-limited slow invariant subspaces."""

    #: at most this many slow modes are looked for
    MAX_SLOW = 16

    def __init__(self, mp: MagnetProblem, support: np.ndarray) -> None:
        self.mp = mp
        op = mp.problem.operator
        self.op = op
        self.model = op.model
        self.c = self.model.radius
        Gp, self.gnorm = mp._mass_free
        ncomp, labels = csgraph.connected_components(Gp, directed=True, connection="weak")
        keep = np.isin(labels, np.unique(labels[support]))
        self.idx = np.flatnonzero(keep)
        self.n_block = int(self.idx.size)
        self.G = Gp[self.idx][:, self.idx].tocsc()
        self.lu = spla.splu(self.G, permc_spec="COLAMD")
        self._slow()


    # -- slow subspaces
    def _slow(self) -> None:
        n = self.n_block
        thr = EPS * self.gnorm / self.mp.tol
        self.p, self.slowest = 0, math.inf
        self.slow_eigenvalues = np.zeros(0, complex)
        self.slow_tail = 0.0
        if n < 3:
            return
        q = min(n - 1, 8)
        while True:
            Q = _block_inverse(lambda v: self.lu.solve(v), n, q, seed=1, iters=8)
            H = Q.T @ (self.G @ Q)
            mu = sla.eigvals(H)
            small = np.abs(mu) < thr
            p = int(small.sum())
            if p < q or q >= min(n - 1, self.MAX_SLOW):
                break
            q = min(n - 1, 2 * q)
        self.slowest = float(np.min(np.abs(mu)))
        if p == 0:
            return
        if p >= q:
            raise SolverError(f"more than {q} precision-limited slow modes in the probe's block: not handled")
        beta = self.model.gibbs_beta
        if beta is None:
            raise SolverError("precision-limited slow modes and no Gibbs law: the Dirichlet form is not available")
        self.p = p
        self.V = _block_inverse(lambda v: self.lu.solve(v), n, p, seed=2, iters=60, converge=True)
        self.W = _block_inverse(lambda v: self.lu.solve(v, trans="T"), n, p, seed=3, iters=60, converge=True)
        if self.V is None or self.W is None:
            raise SolverError(f"the {p} slow modes did not separate from the rest under inverse iteration")
        self.WV = self.W.T @ self.V
        Rs = [self._dirichlet(extra) for extra in self._grids(beta)]
        self.R = Rs[1]
        self.R_error = float(np.linalg.norm(Rs[1] - Rs[0]) / np.linalg.norm(Rs[1]))
        from fokker_planck.geometry.resolution import spectral_tail

        full = np.zeros(self.op.size)
        tails = []
        for M_ in (self.V, self.W):
            for j in range(p):
                full[1:][self.idx] = M_[:, j]
                tails.append(spectral_tail(full, self.op.lmax))
        self.slow_tail = float(max(tails))
        # R's own error is its quadrature's.  An under-resolved slow mode (R off when the backward functions are not
        # resolved: at lmax 59, 20 kT, transverse field, α = 0.1, by 8e-8) shows in the truncation error of every
        # result (MagnetProblem._compare: the same result at lmax + ΔL), which judges the quantity asked for; R against
        # the matrix's own (VᵀW)⁻¹VᵀGᵀW, checked here before, is limited by the matrix's rounding (on the cubic magnet at
        # lmax 138 they differ by 1e-10 while τ_int's truncation error is 7e-12)
        self.slowest = float(np.min(np.abs(np.linalg.eigvals(self.R))))
        self.fast_floor = float(np.sort(np.abs(mu))[p])  # the slowest rate left to the direct solve
        ev = np.linalg.eigvals(self.R)
        self.slow_eigenvalues = ev[np.lexsort((ev.imag, -ev.real))]

    def _grids(self, beta: float) -> tuple[int, int]:
        h = self.op.energy_grid
        spread = beta * float(h.max() - h.min())
        base = 2 * int(math.ceil(spread)) + 32
        return base, base + 32 + self.op.lmax // 2

    def _dirichlet(self, extra: int) -> np.ndarray:
        """R = M⁻¹(-E + T) on the backward functions of W, on a Gauss grid of extra degree ``extra``."""
        from fokker_planck.geometry.harmonics import SphereBasis
        from fokker_planck.spectral.sphere.operator import rotation_generators

        L = self.op.lmax
        grid = SphereBasis(lmax=L, radius=self.c, extra_degree=extra)
        pts, wts = grid.points, _grid_weights(grid)  # (values by grid_values and weights by Gauss–Legendre: no SHTns planning)
        h = self.model.hamiltonian.value(pts)
        beta = self.model.gibbs_beta
        wpi = wts * np.exp(-beta * (h - h.min()))
        gens = rotation_generators(L)
        grad = self.model.hamiltonian.gradient(pts)
        S = self.model.noise.covariance
        F, LF = [], []
        for j in range(self.p):
            w = np.zeros(grid.size)
            w[1:][self.idx] = self.W[:, j]
            f = grid.grid_values(w)
            F.append(f - np.sum(wpi * f) / np.sum(wpi))
            LF.append([grid.grid_values(g @ w) for g in gens])
        p = self.p
        M, E, T = np.empty((p, p)), np.empty((p, p)), np.empty((p, p))
        X = [-sum(grad[..., b] * LF[j][b] for b in range(3)) for j in range(p)]  # X_h·∇f = -Σ_b ∂_b h L_b f
        for i in range(p):
            for j in range(p):
                M[i, j] = np.sum(wpi * F[i] * F[j])
                # E(f, g) = ½ Σ_i ∫ (A_i f)(A_i g) π dA = ½ Σ_ab S_ab ∫ (L_a f)(L_b g) π dA
                E[i, j] = 0.5 * sum(S[a, b] * np.sum(wpi * LF[i][a] * LF[j][b]) for a in range(3) for b in range(3) if S[a, b] != 0)
                T[i, j] = np.sum(wpi * F[i] * X[j])
        # X_h is tangent to the level sets of h and divergence-free, so div(πX_h) = 0 and T is exactly antisymmetric
        # (T = 0 for p = 1); its quadrature, of a non-polynomial integrand that cancels, is not: at 20 kT, α = 0.1 and
        # an oblique field the computed T₁₁ was 1e-10 – 4e-10 of E₁₁ and moved R by that much between lmax 61 … 76,
        # while -E/M agreed to 3e-12.  Only the exact antisymmetric part is kept.
        return np.linalg.solve(0.5 * (M + M.T), -0.5 * (E + E.T) + 0.5 * (T - T.T))


class _Correlation(_Block):
    """δA P∞ on the block of 𝓛′ that A reads, and the solves (module docstring)."""

    def __init__(self, mp: MagnetProblem, e: np.ndarray) -> None:
        from fokker_planck.spectral.sphere.operator import coordinate_multipliers

        L = mp.problem.operator.lmax
        self.steady, x, self.steady_ok, self.steady_message = mp._steady
        c2 = mp.mapping.model.radius ** 2
        self.a = _unit_coefficients(L, e)
        mean = c2 * float(self.a @ x)
        M = coordinate_multipliers(L)
        r = sum(e[j] * (M[j] @ x) for j in range(3) if e[j] != 0) - mean * x
        r[0] = 0.0  # the mass of δA P∞ (zero to round-off)
        self.e, self.r, self.mean, self.x = e, r, mean, x
        self.var = c2 * float(self.a @ r)
        super().__init__(mp, np.flatnonzero(self.a[1:] != 0))  # only the blocks that A reads matter
        self.rb = r[1:][self.idx]
        self.ab = self.a[1:][self.idx]

    def inner(self, y: np.ndarray):
        """⟨A, y⟩ = c² a·y for a block vector y of zero mass (float for real y, complex for complex y)."""
        v = self.c * self.c * (self.ab @ y)
        return complex(v) if np.iscomplexobj(y) else float(v)

    # -- solves
    def plain_solve(self, om: float, rhs: np.ndarray) -> np.ndarray:
        """(iω - 𝓛')⁻¹ rhs on the block, a direct sparse LU (no split of the slow modes)."""
        if om == 0:
            return -self.lu.solve(rhs)
        A = (1j * om) * sp.identity(self.n_block, format="csc") - self.G
        return spla.splu(A.tocsc(), permc_spec="COLAMD").solve(rhs.astype(complex))

    def solve(self, om: float) -> tuple[np.ndarray, np.ndarray, float, list]:
        """u = (iω - 𝓛')⁻¹ (δA P∞) on the block and 𝓛'u, so τ_int = ⟨A, u(0)⟩/var and
        χ̃ = var - iω⟨A, u⟩ = -⟨A, 𝓛'u⟩; with the relative error estimate and notes (the spectral tail of u
        against √tol).  The slow part of 𝓛'u is V(WᵀV)⁻¹Rᵀ(iω - Rᵀ)⁻¹Wᵀr, without the ill-conditioned product."""
        r = self.rb
        notes: list[str] = []
        if self.p == 0:
            u = self.plain_solve(om, r)
            Gu = self.G @ u
            err = EPS * self.gnorm / max(abs(complex(-self.slowest, om)), 1e-300) if math.isfinite(self.slowest) else EPS
        else:
            V, W, WV = self.V, self.W, self.WV

            def project(v):
                return v - V @ np.linalg.solve(WV, W.T @ v)

            uf = project(self.plain_solve(om, project(r)))  # the fast part, its rounding along the slow modes removed
            RT = self.R.T
            s_ = np.linalg.solve(1j * om * np.eye(self.p) - RT if om else -RT, W.T @ r)  # (iω - Rᵀ)⁻¹ Wᵀ r
            u = uf + V @ np.linalg.solve(WV, s_)
            Gu = self.G @ uf + V @ np.linalg.solve(WV, RT @ s_)
            err = max(self.R_error, EPS * self.gnorm / self.fast_floor)
        return u, Gu, float(err), notes  # (its truncation error in lmax: MagnetProblem._compare)

    #: the extended Krylov space grows by this many vectors (half from 𝓛′⁻¹, half from 𝓛′) per step
    KRYLOV_STEP = 20
    #: and stops at this dimension (NOT CONVERGED beyond)
    KRYLOV_MAX = 600

    def _project(self, v: np.ndarray) -> np.ndarray:
        if not self.p:
            return v
        return v - self.V @ np.linalg.solve(self.WV, self.W.T @ v)

    def reduced_solves(self, oms: np.ndarray, *, checks: int = 2):
        """⟨A, u(ω)⟩ and ⟨A, 𝓛′u(ω)⟩ (complex (n,)) for u = (iω - 𝓛′)⁻¹ r at model frequencies ``oms``, with
        the relative error estimate, notes and a description.

        The fast part Pr (P = I - V(WᵀV)⁻¹Wᵀ, or I without slow modes) is solved on Q, an orthonormal basis of
        the extended Krylov space span{Pr, P𝓛′⁻¹Pr, P𝓛′Pr, (P𝓛′⁻¹)²Pr, …} (P after every step: the slow
        directions the real LU amplifies are removed), by the Galerkin model H = Qᵀ𝓛′Q = Z T Z* (complex Schur
        form once; per frequency one triangular solve), u_f ≈ Q Z (iω - T)⁻¹ Z*QᵀPr and 𝓛′u_f ≈ (𝓛′Q)(…).
        The space grows by :attr:`KRYLOV_STEP` until the model of two successive sizes agrees to tol·var(A) at
        every frequency; then ``checks`` frequencies (the largest last change and the highest) are compared with
        the direct split solve (:meth:`solve`).  The slow part is the exact p × p one of :meth:`solve`."""
        oms = np.asarray(oms, dtype=float)
        n = self.n_block
        r = self.rb
        rf = self._project(r)
        c2 = self.c * self.c
        var = self.var
        tol = self.mp.tol
        notes: list[str] = []
        nz = oms != 0

        def model(Q, GQ, sel):
            """(⟨A,u⟩, ⟨A,𝓛′u⟩) of the fast part at oms[sel]: batched dense solves (few frequencies)."""
            H = Q.T @ GQ
            b = Q.T @ rf
            M = 1j * oms[sel][:, None, None] * np.eye(H.shape[0])[None] - H[None]
            y = np.linalg.solve(M, np.broadcast_to(b, (M.shape[0], b.size))[..., None])[..., 0]
            return c2 * (y @ (self.ab @ Q)), c2 * (y @ (self.ab @ GQ))

        def model_all(Q, GQ):
            """The same at every frequency: complex Schur form H = Z T Z* once, one triangular solve per frequency."""
            H = Q.T @ GQ
            T, Z = sla.schur(H.astype(complex), output="complex")
            b = Z.conj().T @ (Q.T @ rf)
            aQ, aGQ = c2 * (self.ab @ Q) @ Z, c2 * (self.ab @ GQ) @ Z
            I = np.eye(T.shape[0])
            us, Gus = np.zeros(oms.size, complex), np.zeros(oms.size, complex)
            for i, om in enumerate(oms):
                y = sla.solve_triangular(1j * om * I - T, b, check_finite=False)
                us[i], Gus[i] = aQ @ y, aGQ @ y
            return us, Gus

        # the frequencies watched while the space grows: up to 32, log-spaced over the nonzero ones, both ends
        pos = np.flatnonzero(nz)
        if pos.size == 0:
            us = np.zeros(oms.size, complex)
            u2, g2 = self._add_slow(oms, us, us.copy())
            return u2, g2, self._floor_error(), notes, "zero frequency only"
        order = pos[np.argsort(oms[pos])]
        sel = np.unique(order[np.round(np.linspace(0, order.size - 1, min(32, order.size))).astype(int)])

        # the extended Krylov basis, grown in steps
        Q = np.zeros((n, min(n, self.KRYLOV_MAX) + 1))
        nrm = float(np.linalg.norm(rf))
        if nrm == 0:
            us = np.zeros(oms.size, complex)
            u2, g2 = self._add_slow(oms, us, us.copy())
            return u2, g2, self._floor_error(), notes, "no fast part"
        Q[:, 0] = rf / nrm
        k = 1
        lo = hi = Q[:, 0]
        done_lo = done_hi = False
        prev = None
        change = math.inf
        arg = int(sel[0])
        while True:
            target = min(k + self.KRYLOV_STEP, Q.shape[1] - 1, n - self.p)
            while k < target and not (done_lo and done_hi):
                for kind in (0, 1):
                    if k >= target or (done_lo if kind == 0 else done_hi):
                        continue
                    v = self._project(self.lu.solve(lo) if kind == 0 else self.G @ hi)
                    v0 = float(np.linalg.norm(v))
                    for _ in range(2):
                        v = v - Q[:, :k] @ (Q[:, :k].T @ v)
                    nv = float(np.linalg.norm(v))
                    if not nv > 1e-12 * v0:  # the sequence spans an invariant subspace: exact on it
                        if kind == 0:
                            done_lo = True
                        else:
                            done_hi = True
                        continue
                    Q[:, k] = v / nv
                    if kind == 0:
                        lo = Q[:, k]
                    else:
                        hi = Q[:, k]
                    k += 1
            Qk = Q[:, :k]
            GQ = np.asarray(self.G @ Qk)
            _, Gs = model(Qk, GQ, sel)
            exhausted = (done_lo and done_hi) or k >= n - self.p
            if prev is not None:
                d = np.abs(Gs - prev)
                change = float(d.max()) / var
                arg = int(sel[int(np.argmax(d))])
            prev = Gs
            if change <= 0.5 * tol or exhausted or k >= min(n, self.KRYLOV_MAX):  # ½: χ's error is twice this (|χ| ≥ var/2)
                break
        if exhausted:
            change = 0.0  # the space is invariant (or all of the fast block): the model is exact up to rounding
        us, Gus = model_all(Qk, GQ)
        dim = k
        if not (change <= 0.5 * tol or exhausted):
            notes.append(f"the reduced model did not settle at dimension {dim}: last change {change:.2g} of var(A) > tol/2 = {0.5 * tol:g}")
        us, Gus = self._add_slow(oms, us, Gus)
        # checks against the direct split solve
        cand = [arg, int(np.argmax(oms))] + [int(i) for i in np.argsort(-oms)]
        idx: list[int] = []
        for i in cand:
            if oms[i] != 0 and i not in idx:
                idx.append(i)
            if len(idx) >= checks:
                break
        dev = 0.0
        for i in idx:
            u, Gu, _, nt = self.solve(float(oms[i]))
            dev = max(dev, abs(self.inner(u) - us[i]) * oms[i] / var, abs(self.inner(Gu) - Gus[i]) / var)
            notes.extend(x for x in nt if x not in notes)
        err = max(self._floor_error(), dev, change if math.isfinite(change) else 0.0)
        detail = (f"reduced model of dimension {dim} (extended Krylov on a block of {n} unknowns), "
                  f"last change {change:.1g}, {len(idx)} direct check(s) within {dev:.1g} of var(A)")
        return us, Gus, float(err), notes, detail

    def _floor_error(self) -> float:
        if self.p:
            return max(self.R_error, EPS * self.gnorm / self.fast_floor)
        return EPS * self.gnorm / max(self.slowest, 1e-300) if math.isfinite(self.slowest) else EPS

    def _add_slow(self, oms, us, Gus):
        if not self.p:
            return us, Gus
        RT = self.R.T
        Wr = self.W.T @ self.rb
        aV = self.c * self.c * (self.ab @ self.V)
        us, Gus = us.copy(), Gus.copy()
        for i, om in enumerate(oms):
            s_ = np.linalg.solve(1j * om * np.eye(self.p) - RT if om else -RT, Wr)
            z = np.linalg.solve(self.WV, s_)
            us[i] += aV @ z
            Gus[i] += aV @ np.linalg.solve(self.WV, RT @ s_)
        return us, Gus

    def effective_time(self) -> tuple[float, float]:
        """τ_ef = var / -⟨A, 𝓛(δA P∞)⟩ (model time) and the relative difference to the Dirichlet form
        ½Σ S_ab ∫ (L_a A)(L_b A) P∞ dA of the same derivative (evaluated on the steady state by quadrature)."""
        d = -self.inner(self.G @ self.rb)
        # Dirichlet form: for A = e·n, L_a A = e·(e_a × n) = (n × e)_a
        from fokker_planck.geometry.harmonics import SphereBasis

        grid = SphereBasis(lmax=self.op.lmax, radius=self.c, extra_degree=4)
        P = grid.grid_values(self.x)
        n = grid.unit_points
        nxe = np.cross(n, self.e)
        S = self.model.noise.covariance
        dq = 0.5 * float(np.sum(_grid_weights(grid) * P * np.einsum("...a,ab,...b->...", nxe, S, nxe)))
        return self.var / d, abs(d - dq) / abs(dq)

    def direct_rhs(self) -> np.ndarray:
        """𝓛₁P∞ on the block: the drift of h₁ = -(σ²/2θ) e·Π/c (the probe per unit ξ₁ = μB₁/kT) applied to P∞."""
        from fokker_planck.spectral.sphere.operator import FokkerPlanckOperator

        m = self.model
        sig2 = float(np.trace(m.noise.covariance)) / 3.0
        h1 = QuadraticHamiltonian(matrix=np.zeros((3, 3)), field=-(sig2 / (2 * m.dissipation.theta)) * self.e / self.c)
        probe = Model(hamiltonian=h1, noise=m.noise, dissipation=m.dissipation, radius=m.radius)
        D1 = FokkerPlanckOperator(probe, lmax=self.op.lmax).drift_matrix
        r1 = D1 @ self.x
        return r1[1:][self.idx]


def _grid_weights(grid) -> np.ndarray:
    """Area weights (nlat, nphi) of a SphereBasis grid (Gauss–Legendre in cos ϑ, uniform in φ), without SHTns."""
    x, w = np.polynomial.legendre.leggauss(grid.nlat)
    if not np.allclose(x[::-1], grid.cos_theta, rtol=0, atol=1e-12):
        raise AssertionError("the grid is not the Gauss–Legendre grid")
    return np.outer(w[::-1], np.full(grid.nphi, 2.0 * np.pi / grid.nphi)) * grid.radius**2


def _gmres(apply, precondition, b: np.ndarray, *, rtol: float, maxiter: int) -> tuple[np.ndarray, int]:
    """x ≈ A⁻¹b (complex (N,)) by GMRES with the right preconditioner M (x = M z; Arnoldi on AM, classical
    Gram–Schmidt twice), stopping when the least-squares residual is ≤ rtol‖b‖ or after ``maxiter`` steps."""
    nb = float(np.linalg.norm(b))
    if nb == 0:
        return np.zeros_like(b), 0
    V = np.zeros((maxiter + 1, b.size), complex)
    H = np.zeros((maxiter + 1, maxiter), complex)
    V[0] = b / nb
    g = np.zeros(maxiter + 1, complex)
    g[0] = nb
    y = np.zeros(0, complex)
    j = 0
    for j in range(maxiter):
        with np.errstate(over="ignore", invalid="ignore"):  # a useless preconditioner can overflow: caught below
            w = apply(precondition(V[j]))
            Vj = V[: j + 1]
            for _ in range(2):
                h = np.conj(Vj @ np.conj(w))
                w = w - h @ Vj
                H[: j + 1, j] += h
            H[j + 1, j] = np.linalg.norm(w)
        if not np.all(np.isfinite(H[: j + 2, j])):  # overflow: keep the last finite least-squares solution
            H[: j + 2, j] = 0.0
            j -= 1
            break
        if H[j + 1, j] > 0:
            V[j + 1] = w / H[j + 1, j]
        y, *_ = np.linalg.lstsq(H[: j + 2, : j + 1], g[: j + 2], rcond=None)
        if np.linalg.norm(H[: j + 2, : j + 1] @ y - g[: j + 2]) <= rtol * nb or H[j + 1, j] == 0:
            break
    if y.size == 0:
        return np.zeros_like(b), max(j + 1, 0)
    return precondition(V[: y.size].T @ y), j + 1


def _block_inverse(solve, n: int, q: int, *, seed: int, iters: int, converge: bool = False) -> np.ndarray | None:
    """Orthonormal (n, q) basis of the dominant invariant subspace of the inverse (block inverse iteration)."""
    Q = np.linalg.qr(np.random.default_rng(seed).standard_normal((n, q)))[0]
    for _ in range(iters):
        Z = np.column_stack([solve(np.ascontiguousarray(Q[:, j])) for j in range(q)])
        Qn = np.linalg.qr(Z)[0]
        change = float(np.linalg.norm(Qn - Q @ (Q.T @ Qn)))
        Q = Qn
        if converge and change < 1e-14 * math.sqrt(q):
            return Q
    return None if converge else Q
