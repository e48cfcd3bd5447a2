"""The Fokker–Planck problem of the SO(4) rigid body on S²_{r₊} × S²_{r₋} (docs/maths.md §14).

:class:`SO4Problem` is what :class:`fokker_planck.FokkerPlanckProblem` returns for an
:class:`~fokker_planck.systems.so4.SO4Model`: the generator (:mod:`fokker_planck.spectral.sphere_pair.operator`) at
degree ``lmax`` per sphere, its steady state, slowest modes and time evolution
(:mod:`fokker_planck.spectral.sphere_pair.solver`), and the observables of a density: the mean of Π₊, Π₋ and
of h, and the law of the correlation u = n₊·n₋ of the two unit vectors, which is exact from
the coefficients by the addition theorem (Σ_m B_lm(a) B_lm(b) = (2l+1)/(4π) P_l(a·b) for any
orthonormal real basis of degree l):

    ⟨P_l(n₊·n₋)⟩ = 4π r₊² r₋²/(2l+1) Σ_m X[(l, m), (l, m)],
    f(u) = Σ_l (2l+1)/2 ⟨P_l⟩ P_l(u)  on [-1, 1],                                (14.8)

X the (n, n) matrix form of the coefficients.

``lmax="auto"`` solves at :data:`AUTO_START` and raises the degree by :data:`AUTO_STEP` while the
steady state is not converged for resolution reasons (its truncation error estimate above tol),
up to what the memory holds.
"""

from __future__ import annotations

import math
from functools import cached_property
from typing import Literal

import numpy as np
from numpy.polynomial import legendre

import dataclasses
import warnings

from fokker_planck.checks import real
from fokker_planck.errors import FokkerPlanckError, InvalidParameterError, InvalidTypeError, SolverError
from fokker_planck.systems.so4 import SO4Model
from fokker_planck.spectral.sphere_pair.operator import SO4Operator, max_so4_lmax_for_memory
from fokker_planck.spectral.sphere_pair.solver import SO4EvolutionResult, SO4SpectrumResult, SO4SteadyStateResult, so4_evolve, so4_relaxation_spectrum, so4_steady_state

__all__ = ["SO4Problem", "AUTO_START", "AUTO_STEP", "AUTO_MAX", "SO4_OBSERVABLE_NAMES"]

#: the first degree lmax = "auto" tries, the step, and the largest degree it tries
AUTO_START = 8
AUTO_STEP = 4
AUTO_MAX = 32
#: the most SDIRK3 steps one evolution may take
MAX_STEPS = 10**6
#: the observables of an SO(4) density, in CSV order
SO4_OBSERVABLE_NAMES = (
    "time", "mass", "mean_energy", "mean_Pi_plus_1", "mean_Pi_plus_2", "mean_Pi_plus_3",
    "mean_Pi_minus_1", "mean_Pi_minus_2", "mean_Pi_minus_3", "mean_n_plus_dot_n_minus", "distance_to_steady_state",
)


class SO4Problem:
    """The Fokker–Planck equation of an SO(4) ``model`` truncated at degree ``lmax`` per sphere.

    ``lmax``: an integer ≥ 2 or ``"auto"`` (module docstring); ``tol``: the tolerance of every
    result's ``converged``.
    """

    def __init__(self, model: SO4Model, *, lmax: int | Literal["auto"], tol: float = 1e-10) -> None:
        if not isinstance(model, SO4Model):
            raise InvalidTypeError(f"model must be an SO4Model, got {model!r}")
        for s_, name in ((slice(0, 3), "S²_{r+} (Pi_plus)"), (slice(3, 6), "S²_{r-} (Pi_minus)")):
            if not np.any(model.noise.split_vectors[:, s_]):
                raise SolverError(
                    f"the noise does not act on {name} (every split noise vector has a zero part there): that sphere only "
                    "drifts, the invariant law on it is set by the start and is not unique, and the solver's per-sphere "
                    "preconditioner is singular; give noise vectors that move both spheres"
                )
        self.model = model
        self.tol = real("tol", tol, minimum=0.0, strict=True)
        self._steady: SO4SteadyStateResult | None = None
        if isinstance(lmax, str):
            if lmax != "auto":
                raise InvalidParameterError(f"lmax must be an integer >= 2 or 'auto', got {lmax!r}")
            self.operator, tries = self._auto_operator()
            self.lmax_choice = {"requested": "auto", "chosen": self.operator.lmax, "tol": self.tol, "tries": tries}
        else:
            self.operator = SO4Operator(model, lmax=lmax)
            self.lmax_choice = {"requested": self.operator.lmax, "chosen": self.operator.lmax, "tol": self.tol, "tries": []}
        self.basis = self.operator.basis
        self.lmax = self.operator.lmax

    def _refuse_not_unique(self, what: str) -> None:
        """SolverError (before any solve) when the noise vectors generate less than so(3) ⊕ so(3):
        the law then depends on the start (docs/maths.md §14, "Uniform law")."""
        dim = self.model.noise.lie_algebra_dimension
        if dim < 6:
            raise SolverError(
                f"{what}: the noise vectors generate a Lie algebra of dimension {dim} < 6 (so(3) + so(3)): "
                "the diffusion does not move the two spheres independently, it conserves a quantity (noise "
                "on Pi_1 only: n+ . n-), and the invariant law is not unique; give noise vectors whose "
                "brackets span so(3) + so(3), or evolve from an initial law instead")

    def _auto_operator(self):
        self._refuse_not_unique("lmax = 'auto' (chosen by steady states)")
        cap = min(AUTO_MAX, max_so4_lmax_for_memory())
        L, tries = AUTO_START, []
        while True:
            op = SO4Operator(self.model, lmax=L)
            r = so4_steady_state(op, tol=self.tol)
            tries.append({"lmax": L, "tails": list(r.tails), "truncation_error": r.truncation_error})
            # (the verdict's test of so4_steady_state)
            resolved = r.truncation_error is not None and r.truncation_error <= self.tol
            if resolved:
                self._steady = r
                return op, tries
            if L >= cap:
                raise SolverError(f"lmax = 'auto': no degree up to {cap} resolves the SO(4) steady state to tol = {self.tol:g} "
                                  f"(at lmax {L}: {r.message}); give lmax explicitly or loosen tol")
            L = min(cap, L + AUTO_STEP)

    @property
    def exact_beta(self) -> float | None:
        """β of the exact invariant law exp(-βh)/Z (0: uniform), or None (docs/maths.md §14.3)."""
        return self.model.gibbs_beta

    # -- densities -------------------------------------------------------------------
    def initial(self, kind: str = "uniform") -> np.ndarray:
        """Coefficients (size,) of the uniform density 1/(16π² r₊² r₋²)."""
        if kind != "uniform":
            raise InvalidParameterError(f"the SO(4) problem starts from 'uniform' or given coefficients, got {kind!r}")
        return self.basis.uniform()

    def from_coefficients(self, x) -> np.ndarray:
        """Validated user coefficients (size,) of a density of mass 1 (to 1e-10)."""
        x = self.basis.check_coefficients(x)
        m = self.basis.mass(x)
        if not abs(m - 1.0) <= 1e-10:
            raise InvalidParameterError(f"initial coefficients have mass {m!r}; expected 1 (to 1e-10)")
        return x

    # -- solvers ---------------------------------------------------------------------
    def _guarded(self, what: str, fn):
        """fn() with scipy's numerical failures (singular factors, non-finite numbers) as one SolverError."""
        from scipy.linalg import LinAlgWarning

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error", LinAlgWarning)
                return fn()
        except FokkerPlanckError:
            raise
        except (ValueError, ArithmeticError, LinAlgWarning, np.linalg.LinAlgError) as exc:
            dim = self.model.noise.lie_algebra_dimension
            raise SolverError(
                f"the SO(4) {what} at lmax {self.lmax} failed numerically ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})"
                + (f"; the noise generates a Lie algebra of dimension {dim} < 6, so the law need not be unique" if dim < 6 else "")
            ) from None

    def steady_state(self) -> SO4SteadyStateResult:
        """P∞ by preconditioned GMRES (:func:`fokker_planck.spectral.sphere_pair.solver.so4_steady_state`), cached."""
        if self._steady is None:
            self._refuse_not_unique("steady state")
            self._steady = self._guarded("steady state", lambda: so4_steady_state(self.operator, tol=self.tol))
        return self._steady

    def spectrum(self, *, k: int = 4, tol: float | None = None) -> SO4SpectrumResult:
        """The ``k`` slowest relaxation rates (:func:`fokker_planck.spectral.sphere_pair.solver.so4_relaxation_spectrum`);
        ``tol`` defaults to 1e-8 (the inner solves bound what is reachable)."""
        self._refuse_not_unique("relaxation spectrum")
        return self._guarded("relaxation spectrum", lambda: so4_relaxation_spectrum(self.operator, k=k, tol=1e-8 if tol is None else tol))

    def evolve(self, x0, *, t_end: float, dt: float, save_every: int = 1, time_error: bool = True) -> SO4EvolutionResult:
        """x(t) from ``x0`` to ``t_end`` by SDIRK3 with step ``dt`` (:func:`fokker_planck.spectral.sphere_pair.solver.so4_evolve`).

        With ``time_error`` (default) the run is repeated with dt/2 and ``counters["time_error"]`` is the
        step-doubling (Richardson, order 3) estimate ‖x_dt - x_{dt/2}‖/‖x_{dt/2}‖ · 8/7 of the relative error
        of the dt run's final state; the dt/2 run is returned (its error is about 1/8 of that, so the
        estimate is conservative), ``converged`` only when the estimate is ≤ ``tol`` too.  More than
        :data:`MAX_STEPS` steps are refused.
        """
        x0 = self.from_coefficients(x0)
        t_end = real("t_end", t_end, minimum=0.0, strict=True)
        dt = real("dt", dt, minimum=0.0, strict=True)
        steps = t_end / dt * (2 if time_error else 1)
        if not steps <= MAX_STEPS:
            raise InvalidParameterError(f"dt = {dt:g} gives {steps:.3g} SDIRK3 steps to t_end = {t_end:g}, more than {MAX_STEPS}; "
                                        f"expected dt >= {t_end * (2 if time_error else 1) / MAX_STEPS:.3g} (the method is L-stable and of order 3)")
        run = self._guarded("evolution", lambda: so4_evolve(self.operator, x0, t_final=t_end, dt=dt, save_every=save_every))
        if not time_error:
            return dataclasses.replace(run, counters={**run.counters, "gmres_converged": run.converged})
        fine = self._guarded("evolution", lambda: so4_evolve(self.operator, x0, t_final=t_end, dt=dt / 2, save_every=2 * save_every))
        a, b = run.coefficients[-1], fine.coefficients[-1]
        err = float(np.linalg.norm(a - b) / np.linalg.norm(b)) * 8.0 / 7.0
        ok = run.converged and fine.converged and err <= self.tol
        msg = fine.message + f"; time error (step doubling) {err:.2g}" + ("" if err <= self.tol else f" > tol {self.tol:g}: NOT CONVERGED, use a smaller dt")
        return dataclasses.replace(fine, converged=ok, message=msg,
                                   counters={**fine.counters, "time_error": err, "dt_requested": dt, "gmres_converged": run.converged and fine.converged})

    # -- observables -----------------------------------------------------------------------
    @cached_property
    def _moment_grids(self):
        b = self.basis
        (pp, pm), (wp, wm) = b.grid_points(), b.grid_weights()
        pp, pm, wp, wm = pp.reshape(-1, 3), pm.reshape(-1, 3), wp.ravel(), wm.ravel()
        Y = np.concatenate(np.broadcast_arrays(pp[:, None, :], pm[None, :, :]), axis=-1)
        return pp, pm, wp, wm, self.model.energy(Y)

    def correlation_moments(self, x) -> np.ndarray:
        """⟨P_l(n₊·n₋)⟩ for l = 0..lmax, shape (lmax + 1,), by (14.8)."""
        X = self.basis.matrix_form(x)
        d = np.diag(X)
        l = self.basis.l
        r = self.model.radii
        sums = np.bincount(l, weights=d, minlength=self.lmax + 1)
        return 4 * math.pi * r[0] ** 2 * r[1] ** 2 * sums / (2 * np.arange(self.lmax + 1) + 1)

    def correlation_law(self, x, u) -> np.ndarray:
        """The density f(u) of u = n₊·n₋ on [-1, 1] at the points ``u`` (any shape), by (14.8)."""
        u = np.asarray(u, dtype=float)
        if np.any(np.abs(u) > 1):
            raise InvalidParameterError("u = n_plus . n_minus lies in [-1, 1]")
        m = self.correlation_moments(x)
        c = (2 * np.arange(m.size) + 1) / 2.0 * m
        return legendre.legval(u, c)

    def observables(self, x, *, t: float = 0.0, steady: np.ndarray | None = None) -> dict:
        """The observables of :data:`SO4_OBSERVABLE_NAMES` for the density with coefficients x."""
        pp, pm, wp, wm, h = self._moment_grids
        b = self.basis
        P = b.grid_values(x).reshape(pp.shape[0], pm.shape[0])
        W = wp[:, None] * P * wm[None, :]
        mp = (W.sum(axis=1)) @ pp
        mm = (W.sum(axis=0)) @ pm
        out = {"time": float(t), "mass": b.mass(x), "mean_energy": float(np.sum(W * h))}
        for j in range(3):
            out[f"mean_Pi_plus_{j + 1}"] = float(mp[j])
        for j in range(3):
            out[f"mean_Pi_minus_{j + 1}"] = float(mm[j])
        out["mean_n_plus_dot_n_minus"] = float(self.correlation_moments(x)[1])
        out["distance_to_steady_state"] = math.nan if steady is None else float(np.linalg.norm(x - steady) / np.linalg.norm(steady))
        return out

    def marginal_grids(self, x) -> list[tuple[np.ndarray, np.ndarray]]:
        """[(points (nlat, nphi, 3), marginal density (nlat, nphi))] on S²_{r₊} and S²_{r₋}."""
        out = []
        for sph, m in zip(self.basis.spheres, self.basis.marginals(x)):
            out.append((sph.points, sph.grid_values(m)))
        return out

    def describe(self) -> dict:
        return {"lmax": self.lmax, "unknowns": self.basis.size, "lmax_choice": self.lmax_choice}
