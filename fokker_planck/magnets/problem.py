"""Magnetic nanoparticles: Brown's equation in SI units, mapped onto the package's Model.

A single-domain particle of volume V [m³] and saturation magnetisation M_s [A/m] has the
moment μ m, μ = M_s V [A m²], |m| = 1, and the energy (J; constants dropped)

    E(m) = V e_a(m) - μ B·m,        B the applied field [T],

with the anisotropy energy density e_a [J/m³] one of

    uniaxial   e_a = -K₁ (m·u)²                                  (K₁ > 0: easy axis u),
    cubic      e_a = K₁ (α₁²α₂² + α₂²α₃² + α₃²α₁²) + K₂ α₁²α₂²α₃²,  α_i = m·a_i (crystal axes a_i),
    tensor     e_a = m·𝒦m                                         (𝒦 symmetric [J/m³]).

The stochastic Landau–Lifshitz–Gilbert equation (Brown 1963), Stratonovich, with the
effective field B_eff = -(1/μ) ∇_m E [T], damping α and gyromagnetic ratio γ [rad/(s T)],

    dm/dt = -γ m × (B_eff + b) + α m × dm/dt,   ⟨b_i(t) b_j(s)⟩ = 2 (αkT/(γμ)) δ_ij δ(t - s),

in the Landau–Lifshitz form dm/dt = -γ' [m × (B_eff + b) + α m × (m × (B_eff + b))],
γ' = γ/(1 + α²), has Brown's Fokker–Planck equation for the density W(m) on the unit sphere

    ∂W/∂t = -div_S(v W) + (1/(2τ_N)) Δ_S W,   v = -γ'[m × B_eff + α m × (m × B_eff)],
    τ_N = μ (1 + α²) / (2 α γ k T)                           (the free-diffusion time),

whose invariant law is exp(-E/kT).  On S²_c with Π = c m, isotropic noise σ and Casimir
dissipation θ, the package's model (docs/maths.md §3–§5) is the same equation when

    α = θ c,    h(Π) = κ E(Π/c),  κ = σ²/(2θ k T)  (so βh = E/kT, β = 2θ/σ²),
    t = σ² τ_N t'   (t' the model's time: τ_N = 1/σ² in model time),

derived with signs in docs/maths.md §15.  :meth:`Magnet.model` gives the model for any c
and σ (default 1: the time unit is τ_N, θ = α); :meth:`Magnet.from_model` inverts it.

What magnet users compute (:class:`MagnetProblem`), with A = m·e for a probe direction e:

* ⟨m⟩ from the steady state (compared with the Gibbs law's, by adaptive cubature); along a curve of fields
  :func:`magnetisation_curve` takes it from the Gibbs law (the steady state of every magnet's model, §5.2) by
  :func:`gibbs_magnetisation` and checks the steady state at 3 of the fields;
* the slowest eigenvalues λ_k [1/s] and the relaxation time 1/|Re λ₁| [s];
* the integral relaxation time τ_int = ∫₀^∞ C(t)/C(0) dt, C(t) = ⟨δA(t) δA(0)⟩ at equilibrium,

      τ_int = -⟨A, 𝓛⁻¹(δA P∞)⟩ / var(A)     (𝓛⁻¹ on densities of zero mass),

  and the effective time τ_ef = -C(0)/C'(0) = var(A) / -⟨A, 𝓛(δA P∞)⟩;
* the linear susceptibility to a probe field B₁ e cos ωt.  In reduced units ξ₁ = μB₁/kT
  (δE = -kT ξ₁ A), the fluctuation–dissipation form of the resolvent

      χ̃(ω) = var(A) - iω ⟨A, (iω - 𝓛)⁻¹ (δA P∞)⟩,     χ = χ′ - iχ″,

  which follows from 𝓛₁P∞ = β𝓛(δh P∞) (the perturbed law is Gibbs at the same β; §15), at many frequencies
  from a reduced-order model (extended Krylov space, :meth:`_Correlation.reduced_solves`, checked against direct
  solves), and
  equals the direct ⟨A, (iω - 𝓛)⁻¹ 𝓛₁P∞⟩ (``method="direct"``).  χ̃(0) = var(A); in SI the
  particle's volume susceptibility is χ = μ₀ M_s² V / (kT) · χ̃ (dimensionless, M per H);
* the periodic state under B₀ + B₁(e cos ωt + e′ sin ωt), linear or rotating (:meth:`MagnetProblem.periodic_state`:
  harmonic balance on the half-period-symmetric sector, docs/maths.md §15.6): ⟨m⟩(t), its harmonics, the loop and
  the loss per cycle.

Precision at high barriers.  The slow modes (λ ≈ e^{-barrier} of the fast rates) make 𝓛
ill-conditioned: a direct solve is wrong along them by ε‖𝓛‖/|λ|.  When some eigenvalues
of the block that carries δA P∞ are below ε‖𝓛‖₁/tol, the solve is split: the slow
invariant subspaces (right V, left W, block inverse iteration) carry the part
V (WᵀV)⁻¹ (iω - Rᵀ)⁻¹ Wᵀ r, with the p × p matrix R of 𝓛* on the backward functions f_i of
W computed without cancellation from the Dirichlet form, R = M⁻¹(-E + T) (docs/maths.md §9.3;
two quadrature grids, their agreement the reported precision); the rest is the direct solve
projected by I - V(WᵀV)⁻¹Wᵀ, which removes the rounding along the slow modes.

The compiled Monte Carlo sampler takes quadratic h only: uniaxial and tensor anisotropy.
Cubic anisotropy (quartic or sextic h) runs in the spectral solver (the exact monomial
assembly of :meth:`FokkerPlanckOperator._general_drift_matrix`); ``fp.sample`` refuses it
with an InvalidParameterError.
"""

from __future__ import annotations

import dataclasses
import math
import time
from functools import cached_property
from typing import Literal

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla

from fokker_planck.checks import finite_array, integer, real
from fokker_planck.errors import InvalidParameterError, InvalidTypeError
from fokker_planck.magnets.response import _Block, _Correlation, _gmres, _unit_coefficients
from fokker_planck.magnets.results import (
    MagnetisationResult,
    PeriodicStateResult,
    RelaxationResult,
    SusceptibilityResult,
)
from fokker_planck.magnets.units import (
    BOLTZMANN,
    EPS,
    MU_0,
    CubicAnisotropy,
    Magnet,
    TensorAnisotropy,
    UniaxialAnisotropy,
    _frozen,
    _unit,
)
from fokker_planck.systems.model import Model, QuadraticHamiltonian
from fokker_planck.threads import limit_threads

__all__ = ["MagnetProblem"]


def _is_signed_permutation(R: np.ndarray) -> bool:
    return bool(np.all(np.sort(np.abs(R), axis=1)[:, :2] == 0.0))


def _anisotropy_frame(magnet: "Magnet", prefer: np.ndarray | None = None) -> tuple[np.ndarray, "Magnet"] | None:
    """(R, the same magnet in the frame R) with R a rotation (rows: the new axes in the old coordinates) that puts
    the anisotropy's axes on the coordinate axes, or None when they are there already (a signed permutation).

    Brown's equation is rotation-covariant: the magnet R·(magnet) under the field R B(t) has ⟨m⟩ = R⟨m⟩.  The
    symmetries the solvers detect exactly (π-rotations about coordinate axes, read off the matrices' sparsity)
    are then those of the magnet, whatever its axes' orientation (a random easy axis is the common case).
    For a uniaxial magnet the new first axis is ``prefer``'s part ⟂ the easy axis when it has one (a probe or AC
    direction then lies in a coordinate plane: sparser matrices)."""
    an = magnet.anisotropy
    if isinstance(an, UniaxialAnisotropy):
        u = np.asarray(an.axis, float)
        if _is_signed_permutation(u[None, :]):
            return None
        a = None
        if prefer is not None:
            a = np.asarray(prefer, float) - (np.asarray(prefer, float) @ u) * u
            a = a / np.linalg.norm(a) if np.linalg.norm(a) > 1e-8 else None
        if a is None:
            k = int(np.argmin(np.abs(u)))
            a = np.eye(3)[k] - u[k] * u
            a /= np.linalg.norm(a)
        R = np.array([a, np.cross(u, a), u])
        new = UniaxialAnisotropy(k1=an.k1, axis=(0.0, 0.0, 1.0))
    elif isinstance(an, CubicAnisotropy):
        R = np.array(an.axes, float)
        if _is_signed_permutation(R):
            return None
        if np.linalg.det(R) < 0:  # the cubic energy is even in each α_i: flip one axis to make R a rotation
            R[2] = -R[2]
        new = CubicAnisotropy(k1=an.k1, k2=an.k2)
    elif isinstance(an, TensorAnisotropy):
        K = np.asarray(an.tensor, float)
        if _is_signed_permutation(K + np.eye(3) * 0.0) and np.count_nonzero(K - np.diag(np.diag(K))) == 0:
            return None
        vals, V = np.linalg.eigh(K)
        R = V.T.copy()
        if np.linalg.det(R) < 0:
            R[2] = -R[2]
        new = TensorAnisotropy(tensor=np.diag(vals))
    else:
        return None
    rotated = Magnet(anisotropy=new, volume=magnet.volume, saturation_magnetisation=magnet.saturation_magnetisation,
                     temperature=magnet.temperature, damping=magnet.damping, field=R @ np.asarray(magnet.field, float),
                     gyromagnetic_ratio=magnet.gyromagnetic_ratio)
    return R, rotated


#: harmonic systems (15.15) up to this many unknowns are solved by one sparse LU (fill-in is harmless there; the
#: preconditioned GMRES stalls at low damping and large amplitudes), larger ones by GMRES
PERIODIC_DIRECT_LIMIT = 12000
#: the most harmonics ``harmonics="auto"`` tries for a periodic state
MAX_HARMONICS = 256


# -- the problem ------------------------------------------------------------------------------
class MagnetProblem:
    """Brown's equation for ``magnet`` truncated at ``lmax`` (or "auto"), results to ``tol``.

    ``radius`` and ``sigma`` choose the model's gauge (:meth:`Magnet.model`); results in SI do not depend on it.
    ``problem`` is the underlying :class:`~fokker_planck.spectral.sphere.problem.FokkerPlanckProblem`.
    """

    def __init__(self, magnet: Magnet, *, lmax: int | Literal["auto"] = "auto", tol: float = 1e-10, radius: float = 1.0, sigma: float = 1.0) -> None:
        from fokker_planck.spectral.sphere.problem import FokkerPlanckProblem

        if not isinstance(magnet, Magnet):
            raise InvalidTypeError(f"magnet must be a fokker_planck.magnets.problem.Magnet, got {magnet!r}")
        self.magnet = magnet
        self._gauge = (radius, sigma)
        self.mapping = magnet.model(radius=radius, sigma=sigma)
        self.problem = FokkerPlanckProblem(self.mapping.model, lmax=lmax, tol=tol)
        self.tol = self.problem.tol
        self.lmax = self.problem.lmax

    # -- helpers
    def _at_degree(self, lmax: int) -> "MagnetProblem":
        """This problem at another degree (cached: relaxation, χ and periodic states share it)."""
        if lmax == self.lmax:
            return self
        cache = self.__dict__.setdefault("_degrees", {})
        if lmax not in cache:
            cache[lmax] = MagnetProblem(self.magnet, lmax=lmax, tol=self.tol, radius=self._gauge[0], sigma=self._gauge[1])
        return cache[lmax]

    def _compare(self, what, *, difference, error):
        """(q(L), q(L'), truncation) of ``what(problem at degree L)``, raising L with lmax = "auto"
        (:func:`fokker_planck.spectral.truncation.compare_degrees`; docs/maths.md §9.4)."""
        from fokker_planck.spectral.sphere.problem import _auto_cap
        from fokker_planck.spectral.truncation import compare_degrees

        cap = _auto_cap() if self.problem.lmax_choice["requested"] == "auto" else None
        q, qf, trunc, _ = compare_degrees(lambda L: what(self._at_degree(L)), self.lmax, difference=difference, error=error,
                                          tol=self.tol, cap=cap)
        return q, qf, trunc

    def _direction(self, direction) -> np.ndarray:
        if direction is not None:
            return _unit("direction", direction)
        B = np.asarray(self.magnet.field)
        if np.any(B != 0):
            return B / np.linalg.norm(B)
        an = self.magnet.anisotropy
        if isinstance(an, UniaxialAnisotropy):
            return np.array(an.axis)
        return np.array([0.0, 0.0, 1.0])

    @cached_property
    def _mass_free(self):
        """(G' csr, ‖G'‖₁): the generator without its mass row and column."""
        G = self.problem.operator.matrix
        Gp = G[1:, 1:].tocsr()
        return Gp, float(abs(Gp).sum(axis=0).max())

    @cached_property
    def _steady(self):
        """(SteadyStateResult, coefficients, ok, message).  When the steady state is right but for its
        rounding sensitivity (metastable wells: §9.2), its components along the precision-limited slow modes of
        its block are replaced by those of the Gibbs law's projection, F̂ᵀx = 0 for the backward slow
        functions F̂ (docs/maths.md §15.3): the rest of the checks must pass."""
        st = self.problem.steady_state()
        x = np.array(st.coefficients)
        if st.converged:
            return st, x, True, st.message
        others = st.residual < self.tol and st.resolution.resolved and st.counters["truncation_error"] <= self.tol
        sens = st.counters["rounding_sensitivity"]
        if not others or sens <= self.tol:
            return st, x, False, st.message
        blk = _Block(self, np.flatnonzero(x[1:] != 0))
        if blk.p == 0:
            return st, x, False, st.message
        basis = self.problem.operator.basis
        xp = basis.analysis(self.problem.exact(basis.points))
        xp *= x[0] / xp[0]
        xb, xpb = x[1:][blk.idx], xp[1:][blk.idx]
        xb = xb - blk.V @ np.linalg.solve(blk.WV, blk.W.T @ (xb - xpb))
        x[1:][blk.idx] = xb
        res = float(np.linalg.norm(self.problem.operator.matrix @ x) / np.linalg.norm(x))
        ok = res < self.tol and blk.R_error <= self.tol
        msg = (f"steady state with its {blk.p} slow component(s) from the Gibbs law (rounding sensitivity {sens:.2g} of the direct solve); "
               f"residual {res:.2g}, tail {st.resolution.tail:.2g}, truncation error {st.counters['truncation_error']:.2g}")
        return st, x, ok, msg if ok else "NOT CONVERGED: " + msg

    @limit_threads
    def magnetisation(self) -> MagnetisationResult:
        """⟨m⟩ = ∫ m P∞ dA from the steady state, with the Gibbs law's value for comparison."""
        t0 = time.perf_counter()
        st, x, st_ok, st_msg = self._steady
        c = self.mapping.model.radius
        mean = np.array([c * c * (_unit_coefficients(self.lmax, e) @ x) for e in np.eye(3)])
        gibbs = np.asarray(self.problem.exact.expectation(lambda p: p / c), dtype=float)
        err = float(np.linalg.norm(mean - gibbs))
        ok = bool(st_ok and err <= self.tol)
        msg = st_msg if ok else "; ".join(p for p in [None if st_ok else st_msg,
                                                        None if err <= self.tol else f"<m> differs from the Gibbs law's by {err:.2g} > {self.tol:g}"] if p)
        return MagnetisationResult(mean=_frozen(mean), gibbs=_frozen(gibbs), error=err, converged=ok, tolerance=self.tol, lmax=self.lmax,
                                   wall_time_s=time.perf_counter() - t0, message=msg)

    def _field_drift(self, B: np.ndarray) -> sp.csr_matrix:
        """The drift matrix (size, size) of h₁ = -κμB·Π/c, the part of 𝓛 linear in a field B [T] (3,)."""
        from fokker_planck.spectral.sphere.operator import FokkerPlanckOperator

        model = self.mapping.model
        c = model.radius
        h1 = QuadraticHamiltonian(matrix=np.zeros((3, 3)), field=-(self.magnet.moment / self.mapping.energy_unit) * np.asarray(B, float) / c)
        return FokkerPlanckOperator(Model(hamiltonian=h1, noise=model.noise, dissipation=model.dissipation, radius=c),
                                    lmax=self.problem.operator.lmax).drift_matrix

    @limit_threads
    def periodic_state(self, *, amplitude: float, frequency: float, direction=None, sine_direction=None,
                       harmonics: int | Literal["auto"] = "auto", points: int = 256) -> PeriodicStateResult:
        """The periodic state of Brown's equation under B(t) = B₀ + B₁(e cos ωt + e′ sin ωt): B₀ the magnet's field,
        B₁ = ``amplitude`` [T], e = ``direction`` (default as :meth:`relaxation`), e′ = ``sine_direction`` (default
        none: a linearly polarised field; e′ ⟂ e: a rotating field), ω = ``frequency`` [rad/s] > 0.

        h is linear in B, so the generator is 𝓛₀ + cos(ωt)𝓛₁ + sin(ωt)𝓛₂ (𝓛₁, 𝓛₂ the drifts of B₁e, B₁e′).  The
        periodic density P(t) = Σ_{|k|≤K} P_k e^{ikωt} (P_{-k} = P̄_k) satisfies the harmonic balance

            ikω P_k = 𝓛₀ P_k + C₋ P_{k-1} + C₊ P_{k+1},   C∓ = ½(𝓛₁ ∓ i𝓛₂),   P_{±(K+1)} = 0,     (15.15)

        mass(P₀) = 1, mass(P_{k≠0}) = 0 (docs/maths.md §15.6).  When a rotation S by π maps the anisotropy and B₀ to
        themselves and e, e′ to -e, -e′ (uniaxial, B₀ = 0: any e; a field rotating about the axis, or linear ⟂ it,
        with B₀ along it), (15.15) commutes with "rotate and shift by half a period", P_k ↦ (-1)^k S P_k: it is solved on the even
        sector only (the components of the sparsity graph of (15.15) that hold the mass).  When S exchanges the two
        wells of a uniaxial magnet (an axis ⟂ the easy one: B₀ = 0) the slow inter-well mode is odd and not in the
        sector: the solve is well conditioned at any barrier.  Otherwise (B₀ ≠ 0, or a field rotating about the easy
        axis, at a high barrier) the k = 0 equation carries that mode; the rounding sensitivity of the solve is
        measured, and above tol the state is NOT CONVERGED.  The solve: GMRES on
        (15.15) preconditioned by the per-harmonic blocks ikω - 𝓛₀ (K + 1 sparse LUs of the sector's size; a joint
        LU fills in; symmetric block Gauss–Seidel in k), to a residual of 1e-13, with its error estimate (residual ×
        the rounding estimate's gain).
        ``harmonics="auto"``: K = 8, then the K the geometric decay of ‖P_k‖ predicts (+4), … (≤ 256), until
        ‖P_K‖/‖P₀‖ ≤ tol.  ``converged``: harmonic tail, residual, rounding sensitivity and the truncation error in lmax of the
        harmonics m_k (against lmax + ΔL, :mod:`fokker_planck.spectral.truncation`; lmax = "auto" raises lmax until it
        is ≤ tol) ≤ tol."""
        t0 = time.perf_counter()
        kw = dict(amplitude=amplitude, frequency=frequency, direction=direction, sine_direction=sine_direction,
                  harmonics=harmonics, points=points)

        def diff(a, b):
            K = min(a.harmonics.shape[0], b.harmonics.shape[0])
            extra = [np.abs(h[K:]).max(initial=0.0) for h in (a.harmonics, b.harmonics)]
            return max(float(np.abs(a.harmonics[:K] - b.harmonics[:K]).max()), *extra)

        r, ref, trunc = self._compare(lambda mp: mp._periodic_at(**kw), difference=diff,
                                      error=lambda q: 0.0 if q.converged else math.inf)
        trunc = float(trunc)
        ok = bool(r.converged and trunc <= self.tol)
        part = f"truncation error {trunc:.2g} of the harmonics of <m> (against lmax {ref.lmax})"
        msg = (r.message + "; " + part) if ok else (r.message if not r.converged else "NOT CONVERGED: " + part + f" > {self.tol:g}; " + r.message)
        return dataclasses.replace(r, converged=ok, message=msg, truncation=trunc, wall_time_s=time.perf_counter() - t0)

    def _periodic_at(self, *, amplitude: float, frequency: float, direction=None, sine_direction=None,
                     harmonics: int | Literal["auto"] = "auto", points: int = 256) -> PeriodicStateResult:
        """:meth:`periodic_state` at this degree (no truncation error)."""
        t0 = time.perf_counter()
        from fokker_planck.geometry.resolution import spectral_tail
        from fokker_planck.spectral.sphere.steady import ROUNDING_FACTOR

        B1 = real("amplitude [T]", amplitude, minimum=0.0, strict=True)
        w = real("frequency [rad/s]", frequency, minimum=0.0, strict=True)
        e = self._direction(direction)
        e2 = None if sine_direction is None else _unit("sine_direction", sine_direction)
        points = integer("points", points, minimum=8)
        if harmonics != "auto":
            harmonics = integer("harmonics", harmonics, minimum=1)
        frame = _anisotropy_frame(self.magnet, prefer=e)
        if frame is not None:  # solve where the anisotropy's axes are the coordinate axes, and rotate back
            R, rotated = frame
            mp = MagnetProblem(rotated, lmax=self.lmax, tol=self.tol, radius=self._gauge[0], sigma=self._gauge[1])
            r = mp._periodic_at(amplitude=B1, frequency=w, direction=R @ e, sine_direction=None if e2 is None else R @ e2,
                                  harmonics=harmonics, points=points)
            return dataclasses.replace(r, direction=_frozen(e), sine_direction=None if e2 is None else _frozen(e2),
                                       harmonics=r.harmonics @ R, mean=_frozen(r.mean @ R), field=_frozen(r.field @ R),
                                       wall_time_s=time.perf_counter() - t0,
                                       message=r.message + "; solved in the anisotropy's frame and rotated back")
        op = self.problem.operator
        c = op.model.radius
        n = op.size
        L0 = op.matrix.tocsr()
        L1 = self._field_drift(B1 * e)
        L2 = self._field_drift(B1 * e2) if e2 is not None else None
        Cm = (0.5 * L1).astype(complex) if L2 is None else (0.5 * (L1 - 1j * L2)).tocsr()
        Cp = Cm.conj().tocsr()
        # the sector: components of the graph on (j, parity of k) that hold the mass (j = 0, k = 0)
        pattern = (abs(L1) + (abs(L2) if L2 is not None else 0 * abs(L1))).tocsr()
        D = sp.bmat([[abs(L0), pattern], [pattern, abs(L0)]], format="csr")
        _, labels = csgraph.connected_components(D, directed=True, connection="weak")
        inside = labels == labels[0]
        idx = (np.flatnonzero(inside[:n]), np.flatnonzero(inside[n:]))
        symmetric = not np.any(inside[:n] & inside[n:])
        sub0 = [L0[i][:, i].tocsc() for i in idx]
        subm = {(p, q): Cm[idx[p]][:, idx[q]] for p in (0, 1) for q in (0, 1)}
        subp = {(p, q): Cp[idx[p]][:, idx[q]] for p in (0, 1) for q in (0, 1)}
        abs0, absm, absp = [abs(M) for M in sub0], {k: abs(M) for k, M in subm.items()}, {k: abs(M) for k, M in subp.items()}
        om = w * self.mapping.time_unit  # model frequency
        mass0 = 1.0 / (c * c * math.sqrt(4.0 * math.pi))

        lus: dict = {}

        def block_solve(k, v):
            """(ikω - 𝓛₀)⁻¹ v on the sector of harmonic k (k = 0: the mass row replaced); P_{-k} by conjugation."""
            a = abs(k)
            if a not in lus:
                M = -sub0[a % 2]
                if a:
                    M = (1j * a * om) * sp.identity(M.shape[0], format="csc") + M
                else:
                    M = M + sp.csc_matrix(([1.0], ([0], [0])), shape=M.shape)
                lus[a] = spla.splu(M.tocsc(), permc_spec="COLAMD")
            lu = lus[a]
            if a == 0:
                return lu.solve(np.ascontiguousarray(v.real)) + 1j * lu.solve(np.ascontiguousarray(v.imag))
            return lu.solve(v) if k > 0 else np.conj(lu.solve(np.conj(v)))

        def system(K):
            """The harmonic-balance operator (15.15) on the stacked sectors of k = -K … K (mass row of P₀ replaced),
            |operator| (for the rounding estimate), the symmetric block Gauss–Seidel preconditioner and the offsets."""
            ks = np.arange(-K, K + 1)
            sizes = [idx[k % 2].size for k in ks]
            offs = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
            N = int(offs[-1])
            r0 = int(offs[K])

            def apply(y, absolute=False):
                """(15.15) applied to y (N,), or with ``absolute`` its |entries| to y (real entries ≥ 0)."""
                d0, dm, dp = (abs0, absm, absp) if absolute else (sub0, subm, subp)
                sign = 1.0 if absolute else -1.0
                out = np.empty(N, complex)
                for a, k in enumerate(ks):
                    p = k % 2
                    ya = y[offs[a]:offs[a + 1]]
                    o = (abs(k * om) if absolute else 1j * k * om) * ya + sign * (d0[p] @ ya)
                    if a > 0:
                        o = o + sign * (dm[p, 1 - p] @ y[offs[a - 1]:offs[a]])
                    if a + 1 < len(ks):
                        o = o + sign * (dp[p, 1 - p] @ y[offs[a + 1]:offs[a + 2]])
                    out[offs[a]:offs[a + 1]] = o
                out[r0] += abs(y[r0]) if absolute else y[r0]
                return out.real if absolute else out

            def precondition(v):
                """Symmetric block Gauss–Seidel, M = (D - L)D⁻¹(D - U) with D the blocks ikω - 𝓛₀ and -L, -U the
                couplings C₋, C₊ of (15.15): a forward and a backward sweep over k."""
                w_ = np.empty(N, complex)
                prev = None
                for a, k in enumerate(ks):
                    p = k % 2
                    rhs_a = v[offs[a]:offs[a + 1]].astype(complex)
                    if prev is not None:
                        rhs_a = rhs_a + subm[p, 1 - p] @ prev
                    prev = block_solve(int(k), rhs_a)
                    w_[offs[a]:offs[a + 1]] = prev
                z = w_
                for a in range(len(ks) - 2, -1, -1):
                    p = ks[a] % 2
                    z[offs[a]:offs[a + 1]] += block_solve(int(ks[a]), subp[p, 1 - p] @ z[offs[a + 1]:offs[a + 2]])
                return z

            direct = None
            if N <= PERIODIC_DIRECT_LIMIT:  # small: one sparse LU of the whole system (GMRES stalls at low damping)
                rows = []
                for a, k in enumerate(ks):
                    p = k % 2
                    row = [None] * len(ks)
                    row[a] = (1j * k * om) * sp.identity(sizes[a], format="csr") - sub0[p]
                    if a > 0:
                        row[a - 1] = -subm[p, 1 - p]
                    if a + 1 < len(ks):
                        row[a + 1] = -subp[p, 1 - p]
                    rows.append(row)
                A = (sp.bmat(rows, format="csc") + sp.csc_matrix(([1.0], ([r0], [r0])), shape=(N, N))).astype(complex).tocsc()
                direct = spla.splu(A, permc_spec="COLAMD").solve
            return apply, precondition, offs, N, r0, direct

        def krylov(apply, precondition, N, b, y0=None, rtol=1e-13, direct=None):
            """Right-preconditioned GMRES (:func:`_gmres`) to a true residual ≤ rtol‖b‖ (restarts from the true residual);
            with ``direct`` (an LU's solve) one direct solve and its refinement instead."""
            if direct is not None:
                y = direct(np.asarray(b, complex))
                y = y + direct(np.asarray(b, complex) - apply(y))  # one step of iterative refinement
                return y, 0
            """Right-preconditioned GMRES (:func:`_gmres`) to a true residual ≤ rtol‖b‖ (restarts from the true residual)."""
            y = np.zeros(N, complex) if y0 is None else y0.astype(complex)
            nb = float(np.linalg.norm(b))
            its, last = 0, math.inf
            for _ in range(6):
                r = b - apply(y)
                nr = float(np.linalg.norm(r))
                if not nr > rtol * nb or not nr < 0.5 * last:  # converged, stagnating or not finite
                    break
                last = nr
                # the Krylov basis is (m + 1) × N complex: at most 120 vectors and about 200 MB
                m_ = int(min(120, max(20, 2e8 // (16 * N))))
                d, k = _gmres(apply, precondition, r, rtol=rtol * nb / nr, maxiter=m_)
                y = y + d
                its += k
            return y, its

        def solve(K, start=None):
            apply, precondition, offs, N, r0, direct = system(K)
            rhs = np.zeros(N, complex)
            rhs[r0] = mass0
            y0 = None
            if start is not None:  # the state at a smaller K: its harmonics, zero above
                y0 = np.zeros(N, complex)
                Kp = start.shape[0] - 1
                for k in range(-min(K, Kp), min(K, Kp) + 1):
                    v = start[abs(k)] if k >= 0 else np.conj(start[-k])
                    y0[offs[K + k]:offs[K + k + 1]] = v[idx[k % 2]]
            y, its = krylov(apply, precondition, N, rhs, y0, direct=direct)
            res = float(np.linalg.norm(apply(y) - rhs) / np.linalg.norm(y))
            P = np.zeros((K + 1, n), complex)
            for k in range(K + 1):
                P[k, idx[k % 2]] = y[offs[K + k]:offs[K + k + 1]]
            return P, res, (apply, precondition, N, y, its, rhs, direct)

        def failed(P, res):
            """The solve did not reach its residual (the preconditioner fails for a strong drive) or overflowed."""
            return not res <= self.tol or not np.all(np.isfinite(P))

        if harmonics == "auto":
            K, P = 8, None
            while True:
                P, res, sysinfo = solve(K, P)
                tail = float(np.linalg.norm(P[-1]) / np.linalg.norm(P[0]))
                if tail <= self.tol or K >= MAX_HARMONICS or failed(P, res):  # more harmonics cannot mend a failed solve
                    break
                # the geometric decay of ‖P_k‖ over the upper half predicts the K that meets tol (a margin of 4)
                rho = (np.linalg.norm(P[K]) / max(np.linalg.norm(P[K // 2]), 1e-300)) ** (2.0 / K)
                guess = K + int(math.ceil(math.log(self.tol / tail) / math.log(rho))) + 4 if 0 < rho < 1 else 2 * K
                K = int(min(MAX_HARMONICS, max(K + 4, guess)))
        else:
            K = harmonics
            P, res, sysinfo = solve(K)
            tail = float(np.linalg.norm(P[-1]) / np.linalg.norm(P[0]))
        # statistical condition estimation as for the steady state (fokker_planck.spectral.sphere.steady.rounding_sensitivity):
        # δ = 16ε s∘(|A||y|) with random signs, ‖A⁻¹δ‖/‖y‖ (two draws)
        apply, precondition, N, y, its, rhs, direct = sysinfo
        broken = failed(P, res)
        if broken:  # nothing to estimate: the state is not a solution (its values are not reported)
            P[:] = np.nan
        rng = np.random.default_rng(0)
        ay = apply(np.abs(y).astype(complex), absolute=True)
        rounding = math.nan if broken else 0.0
        for _ in range(0 if broken else 2):
            delta = ROUNDING_FACTOR * EPS * rng.choice([-1.0, 1.0], size=N) * ay
            z, _ = krylov(apply, precondition, N, delta.astype(complex), rtol=1e-2, direct=direct)  # a norm estimate: two digits suffice
            rounding = max(rounding, float(np.linalg.norm(z) / np.linalg.norm(y)))
        # the solve's own error, ‖A⁻¹r‖/‖y‖ for its residual r, estimated as the rounding estimate scaled from ‖δ‖ to ‖r‖
        rr = float(np.linalg.norm(apply(y) - rhs))
        solve_error = rounding * rr / (ROUNDING_FACTOR * EPS * float(np.linalg.norm(ay)))
        a = [_unit_coefficients(op.lmax, u) for u in np.eye(3)]
        mk = np.array([[c * c * (a[j] @ P[k]) for j in range(3)] for k in range(K + 1)])  # (K+1, 3)
        tt = np.arange(points) / points * (2 * np.pi / w)
        ph = np.exp(1j * np.outer(tt * w, np.arange(K + 1)))  # (n, K+1)
        mean = (ph[:, :1] @ mk[:1]).real + 2 * (ph[:, 1:] @ mk[1:]).real
        osc = np.cos(w * tt)[:, None] * e[None, :] + (np.sin(w * tt)[:, None] * e2[None, :] if e2 is not None else 0.0)
        field = np.asarray(self.magnet.field)[None, :] + B1 * osc
        mu = self.magnet.moment
        # -μ∮⟨m⟩·dB over a period: dB/dt = B₁ω(-e sin ωt + e′ cos ωt) picks Im(e·m₁) and Re(e′·m₁)
        lead = (e @ mk[1]).imag + ((e2 @ mk[1]).real if e2 is not None else 0.0)
        loss = float(-2 * np.pi * mu * B1 * lead)
        n0 = float(np.linalg.norm(P[0]))
        stail = max(spectral_tail(np.real(P[k]), op.lmax) * np.linalg.norm(np.real(P[k])) + spectral_tail(np.imag(P[k]), op.lmax) * np.linalg.norm(np.imag(P[k]))
                    for k in range(K + 1)) / n0
        problems = []
        if broken or (not tail <= self.tol and K >= MAX_HARMONICS):
            problems.append(self._drive_too_strong(B1, w, f"the solve's residual {res:.2g} > {self.tol:g} at K = {K} harmonics"
                                                   if broken else f"harmonic tail {tail:.2g} > {self.tol:g} at K = {K} harmonics"))
        elif not tail <= self.tol:
            problems.append(f"harmonic tail {tail:.2g} > {self.tol:g} at K = {K}")
        if not res <= self.tol and not broken:
            problems.append(f"residual {res:.2g} > {self.tol:g}")
        if not solve_error <= self.tol and not broken:
            problems.append(f"the iterative solve's error estimate {solve_error:.2g} > {self.tol:g}")
        if not rounding <= self.tol and not broken:
            why = ("the slow inter-well mode is odd under the half-period symmetry and enters through the odd harmonics, whose "
                   "blocks ik omega - L0 are then ill-conditioned (a drive near or below the inter-well rate, at a high barrier)"
                   if symmetric else
                   "the slow inter-well mode is in the harmonic system: no rotation by pi exchanges the wells while mapping the "
                   "static field to itself and the oscillating one to minus itself, e.g. B0 != 0 or a field rotating about the easy "
                   "axis, at a high barrier")
            problems.append(f"ill-conditioned: rounding sensitivity {rounding:.2g} > {self.tol:g} ({why}; the wells' populations are "
                            "then fixed by rates that double precision resolves only to this, and the periodic state has no "
                            "slow-mode split as chi(omega) has: --chi gives the linear response to tol, the sampler any drive)")
        ok = not problems
        how = (f"harmonic balance with K = {K} harmonics on the {'half-period-symmetric sector' if symmetric else 'block'} of "
               f"{N} unknowns, " + ("one sparse LU" if direct is not None else f"{its} preconditioned GMRES steps"))
        return PeriodicStateResult(direction=_frozen(e), amplitude=B1, frequency=w, harmonics=mk, times=_frozen(tt), mean=_frozen(mean),
                                   field=_frozen(field), loss_per_cycle=loss, loss_power=loss * w / (2 * np.pi), harmonic_count=K,
                                   harmonic_tail=tail, rounding=rounding, residual=res, converged=ok, tolerance=self.tol, lmax=self.lmax,
                                   wall_time_s=time.perf_counter() - t0,
                                   message=(how + f", tail {tail:.2g}, residual {res:.2g} (solve error {solve_error:.1g}), rounding sensitivity {rounding:.2g}, "
                                            f"spectral tail {stail:.2g}") if ok else "NOT CONVERGED: " + "; ".join(problems) + f" ({how})",
                                   sine_direction=None if e2 is None else _frozen(e2), symmetric=symmetric, unknowns=N)

    def _drive_too_strong(self, B1: float, w: float, what: str) -> str:
        """Why the harmonic balance gave up on this AC drive, and what works instead (one line)."""
        xi = self.magnet.moment * B1 / (BOLTZMANN * self.magnet.temperature)
        return (f"the AC drive is too strong for the harmonic balance ({what}): amplitude B1 = {B1:g} T (mu B1/kT = {xi:.3g}) "
                f"at omega tau_N = {w * self.magnet.neel_time:.3g}; the harmonics needed grow with mu B1/kT and the preconditioned "
                "solve fails for strong drives: use a smaller amplitude (--ac B1:F, [system] ac_amplitude), or the sampler "
                "('fokker-planck sample' or 'validate' with the case's [system] ac_* keys), which takes any drive")

    def _correlation(self, e: np.ndarray) -> "_Correlation":
        cache = self.__dict__.setdefault("_corr", {})
        key = tuple(np.round(e, 15))
        if key not in cache:
            cache[key] = _Correlation(self, e)
        return cache[key]

    @limit_threads
    def relaxation(self, *, direction=None, k: int = 4) -> RelaxationResult:
        """λ₁…λ_k, 1/|Re λ₁|, τ_int and τ_ef of m·``direction`` (default: the field's direction, else the
        uniaxial axis, else e₃); module docstring.  ``k = 0`` skips the spectrum (its certified selection by
        real part is the costly part at low damping, where precession makes the slow modes oscillate)."""
        from fokker_planck.spectral.truncation import relative_difference

        t0 = time.perf_counter()
        e = self._direction(direction)
        k = integer("k", k, minimum=0)
        spec = self.problem.spectrum(k=k) if k else None
        (mp, tint, teff, err_int, err_eff, notes), ref, trunc = self._compare(
            lambda p: p._times(e), difference=lambda a, b: relative_difference(a[1:3], b[1:3]), error=lambda a: a[3:5])
        err_int, err_eff = err_int + trunc[0], err_eff + trunc[1]
        cor = mp._correlation(e)
        tau = self.mapping.time_unit
        tn = self.mapping.neel_time_model
        lam = np.asarray(spec.eigenvalues) if spec is not None else np.zeros(0, complex)
        problems = list(notes)
        if spec is not None and not spec.converged:
            problems.append("spectrum: " + spec.message)
        if not cor.steady_ok:
            problems.append("steady state: " + cor.steady_message)
        if not err_int <= self.tol:
            problems.append(f"tau_int estimated relative error {err_int:.2g} > {self.tol:g} (truncation {trunc[0]:.2g} against lmax {ref[0].lmax})")
        if not err_eff <= self.tol:
            problems.append(f"tau_ef estimated relative error {err_eff:.2g} > {self.tol:g} (truncation {trunc[1]:.2g} against lmax {ref[0].lmax})")
        ok = not problems
        return RelaxationResult(
            direction=_frozen(e), eigenvalues=lam / tau, relaxation_time=spec.relaxation_time * tau if spec is not None else math.nan,
            block_eigenvalues=cor.slow_eigenvalues / tau,
            integral_time=tint * tau, effective_time=teff * tau, eigenvalues_reduced=lam * tn,
            integral_time_reduced=tint / tn, effective_time_reduced=teff / tn, variance=cor.var, slow_modes=cor.p,
            errors={"spectrum": float(np.max(spec.errors)) if spec is not None else math.nan, "integral_time": float(err_int),
                    "effective_time": float(err_eff)},
            converged=ok, tolerance=self.tol, lmax=mp.lmax, wall_time_s=time.perf_counter() - t0,
            message=("tau_int by a direct solve" + (f" with {cor.p} slow mode(s) split off" if cor.p else "") + ", tau_ef from the generator"
                     + f"; truncation errors from lmax {ref[0].lmax}" + (f"; spectrum at lmax {spec.lmax}" if spec is not None else ""))
            if ok else "NOT CONVERGED: " + "; ".join(problems))

    def _times(self, e: np.ndarray):
        """(self, τ_int, τ_ef, their relative errors without truncation, notes) at this degree (model time)."""
        cor = self._correlation(e)
        u, _, err_int, notes = cor.solve(0.0)
        teff, err_eff = cor.effective_time()
        return self, cor.inner(u) / cor.var, teff, err_int, err_eff, notes

    @limit_threads
    def susceptibility(self, frequencies, *, direction=None, method: Literal["reduced", "fdt", "direct"] = "reduced", checks: int = 2) -> SusceptibilityResult:
        """χ(ω) at angular frequencies ω [rad/s] (n,) ≥ 0 of m·``direction`` to a probe field along it.

        ``method="reduced"`` (default): the fluctuation–dissipation form var(A) - iω⟨A, (iω - 𝓛)⁻¹ δA P∞⟩ with the
        slow modes split off, its fast part from a reduced-order model on an extended Krylov space (docs/maths.md
        §15.3: Galerkin projection on span{r, 𝓛⁻¹r, 𝓛r, 𝓛⁻²r, …}, Schur form once, O(m²) per frequency), grown
        until two sizes agree to tol on every frequency, then checked against the direct split solve at
        ``checks`` frequencies (those of the largest last change, and the highest): ``converged`` needs both
        (with at most 2·``checks`` nonzero frequencies the direct split solves are used instead);
        ``"fdt"``: the same form with one direct split solve per frequency;
        ``"direct"``: ⟨A, (iω - 𝓛)⁻¹ 𝓛₁ P∞⟩ with 𝓛₁ the generator's derivative in the probe field (no split:
        at high barriers and ω below the slowest rate it is not precise, and says so).

        ``error`` includes the truncation error in lmax (against lmax + ΔL, :mod:`fokker_planck.spectral.truncation`);
        with ``lmax="auto"`` the degree is raised until it is ≤ tol (up to :data:`~fokker_planck.spectral.sphere.problem.AUTO_MAX`);
        the result's ``lmax`` says where it was computed.
        """
        t0 = time.perf_counter()
        r, ref, trunc = self._compare(
            lambda p: p._susceptibility(frequencies, direction=direction, method=method, checks=checks),
            difference=lambda a, b: float(np.max(np.abs(a.reduced - b.reduced))) / b.static, error=lambda a: a.error)
        trunc = float(trunc)
        err = r.error + trunc
        ok = bool(r.converged and err <= self.tol)
        part = f"truncation error {trunc:.2g} of var(A) (against lmax {ref.lmax})"
        msg = (r.message + "; " + part) if ok else (r.message if not r.converged else f"NOT CONVERGED: estimated relative error {err:.2g} > {self.tol:g}: " + part + "; " + r.message)
        return dataclasses.replace(r, error=err, converged=ok, message=msg, wall_time_s=time.perf_counter() - t0)

    def _susceptibility(self, frequencies, *, direction, method, checks) -> "SusceptibilityResult":
        """:meth:`susceptibility` at this lmax (its error without truncation)."""
        t0 = time.perf_counter()
        w = finite_array("frequencies [rad/s]", frequencies)
        if w.ndim != 1 or w.size == 0 or np.any(w < 0):
            raise InvalidParameterError(f"frequencies must be a non-empty 1-d array of angular frequencies >= 0 [rad/s], got {frequencies!r}")
        if method not in ("reduced", "fdt", "direct"):
            raise InvalidParameterError(f"method must be 'reduced', 'fdt' or 'direct', got {method!r}")
        checks = integer("checks", checks, minimum=1)
        e = self._direction(direction)
        cor = self._correlation(e)
        tau = self.mapping.time_unit
        wm = w * tau  # model frequencies
        out = np.empty(w.size, complex)
        worst = 0.0
        notes: list[str] = []
        detail = ""
        if method in ("fdt", "reduced"):
            if method == "reduced" and np.count_nonzero(wm) > 2 * checks:
                ru, rGu, err, nt, detail = cor.reduced_solves(wm, checks=checks)
            else:
                ru, rGu, err, nt = np.empty(w.size, complex), np.empty(w.size, complex), 0.0, []
                for i, om in enumerate(wm):
                    u, Gu, e_i, n_i = cor.solve(om)
                    ru[i], rGu[i] = cor.inner(u), cor.inner(Gu)
                    err = max(err, e_i)
                    nt.extend(n for n in n_i if n not in nt)
            for i, om in enumerate(wm):
                if om == 0:
                    out[i] = cor.var
                    continue
                low = cor.var - 1j * om * ru[i]  # no cancellation while |χ| ≳ var/2 (low frequencies)
                out[i] = low if abs(low) >= 0.5 * cor.var else -rGu[i]  # (high frequencies)
            worst = 2 * err
            notes.extend(n for n in nt if n not in notes)
        else:
            r1 = cor.direct_rhs()
            for i, om in enumerate(wm):
                y = cor.plain_solve(om, r1)
                out[i] = cor.inner(y)
            if cor.p:
                worst = EPS * cor.gnorm / max(cor.slowest, 1e-300)
                notes.append(f"{cor.p} precision-limited slow mode(s): the direct resolvent errs by about {worst:.2g} (relative) below their rate")
        mag = self.magnet
        scale = MU_0 * mag.saturation_magnetisation**2 * mag.volume / mag.thermal_energy
        problems = list(notes)
        if not cor.steady_ok:
            problems.append("steady state: " + cor.steady_message)
        if not worst <= self.tol:
            hint = ""
            if cor.p and cor.slow_tail > 0 and 2 * cor.slow_tail >= worst:
                hint = f" (the slow modes' spectral tail {cor.slow_tail:.2g} at lmax {self.lmax} bounds it: raise lmax)"
            problems.append(f"estimated relative error {worst:.2g} > {self.tol:g}{hint}")
        ok = not problems
        what = detail or f"resolvent solves on a block of {cor.n_block} unknowns"
        return SusceptibilityResult(
            direction=_frozen(e), frequencies=_frozen(w), reduced_frequencies=_frozen(w * mag.neel_time), reduced=out, volume=scale * out,
            static=cor.var, method=method, slow_modes=cor.p, error=worst, converged=ok, tolerance=self.tol, lmax=self.lmax,
            wall_time_s=time.perf_counter() - t0,
            message=(what + (f", {cor.p} slow mode(s) split off" if cor.p else "")) if ok
            else "NOT CONVERGED: " + "; ".join(problems + [what]))
