"""A Fokker–Planck problem: a model, a truncation degree, and what one does with them.

:class:`FokkerPlanckProblem` bundles the discretised generator of
:mod:`fokker_planck.spectral.sphere.operator`, the exact invariant density of
:mod:`fokker_planck.systems.laws` (when the model has one), initial densities, and the
solvers: :meth:`~FokkerPlanckProblem.steady_state`, :meth:`~FokkerPlanckProblem.evolve`,
:meth:`~FokkerPlanckProblem.spectrum`.

``lmax="auto"`` picks the truncation degree: the steady state is solved at
:data:`AUTO_START`, and while it is not resolved (spectral tail, sign, or estimated
truncation error above ``tol``: :mod:`fokker_planck.spectral.sphere.steady`) the degree predicted by
the geometric decay of its degree norms (:func:`fokker_planck.geometry.resolution.predict_lmax`,
at least ×1.25 and at most ×2 per try) is tried next, up to :data:`AUTO_MAX`.  The
chosen degree and the tries are in :attr:`FokkerPlanckProblem.lmax_choice`.
"""

from __future__ import annotations

import math
from functools import cached_property
from typing import Callable, Literal

import numpy as np

from fokker_planck.checks import real
from fokker_planck.errors import InvalidParameterError, InvalidTypeError, SolverError
from fokker_planck.spectral.sphere.evolution import EvolutionResult, evolve
from fokker_planck.systems.laws import (
    GibbsDensity,
    check_density_coefficients,
    exact_invariant_density,
    function_coefficients,
    uniform_coefficients,
    von_mises_fisher_coefficients,
)
from fokker_planck.systems.model import Model
from fokker_planck.spectral.sphere.operator import FokkerPlanckOperator, max_lmax_for_memory
from fokker_planck.schema import INITIAL_KINDS
from fokker_planck.geometry.resolution import predict_lmax
from fokker_planck.spectral.sphere.spectrum import SpectrumResult, relaxation_spectrum
from fokker_planck.spectral.sphere.steady import SteadyStateResult, steady_state

__all__ = ["FokkerPlanckProblem", "INITIAL_KINDS", "AUTO_START", "AUTO_MAX"]

#: the first degree tried by lmax = "auto"
AUTO_START = 16
#: the largest degree lmax = "auto" tries (less when the memory would not hold it)
AUTO_MAX = 384


def _auto_cap() -> int:
    """The largest degree lmax = "auto" may try: :data:`AUTO_MAX`, or less if memory is short."""
    return min(AUTO_MAX, max_lmax_for_memory())


def _next_degree(L: int, guesses, cap: int) -> int:
    """The next degree lmax = "auto" tries after L: the largest of the predictions (None: no
    prediction), but at least 1.25 L and at most 2 L and ``cap``."""
    known = [g for g in guesses if g is not None]
    guess = max(known) if known else 2 * L
    return min(cap, 2 * L, max(math.ceil(1.25 * L), guess))


class FokkerPlanckProblem:
    """The Fokker–Planck equation of ``model`` truncated at degree ``lmax``.

    For an :class:`~fokker_planck.systems.so4.SO4Model` this returns a
    :class:`~fokker_planck.spectral.sphere_pair.problem.SO4Problem` (degree lmax on each sphere); a heavy top,
    whose orbit is not compact, is refused (InvalidParameterError).

    Parameters (keyword-only after ``model``)
    ----------
    lmax:
        The truncation degree (≥ 2), or ``"auto"``: the least degree tried (module
        docstring) at which the steady state is resolved to ``tol``.
    tol:
        The tolerance of every result's ``converged``: residual, spectral tail, sign of
        the density (:mod:`fokker_planck.geometry.resolution`).
    """

    def __new__(cls, model=None, **kwargs):
        # one façade: a model of another system gets its own problem class (fokker_planck.systems.registry)
        if cls is FokkerPlanckProblem and not isinstance(model, Model):
            from fokker_planck.systems.registry import system_kind

            other = system_kind(model).problem_class
            if other is not cls:
                return other(model, **kwargs)
        return super().__new__(cls)

    def __init__(self, model: Model, *, lmax: int | Literal["auto"], tol: float = 1e-10) -> None:
        if not isinstance(model, Model):
            raise InvalidTypeError(f"model must be a fokker_planck.Model, got {model!r}")
        self.model = model
        self.tol = real("tol", tol, minimum=0.0, strict=True)
        self._steady: SteadyStateResult | None = None
        if isinstance(lmax, str):
            if lmax != "auto":
                raise InvalidParameterError(f"lmax must be an integer >= 2 or 'auto', got {lmax!r}")
            self.operator, tries = self._auto_operator()
            self.lmax_choice = {"requested": "auto", "chosen": self.operator.lmax, "tol": self.tol, "tries": tries}
        else:
            self.operator = FokkerPlanckOperator(model, lmax=lmax)
            self.lmax_choice = {"requested": self.operator.lmax, "chosen": self.operator.lmax, "tol": self.tol, "tries": []}
        self.basis = self.operator.basis
        self.lmax = self.operator.lmax

    def _auto_operator(self):
        cap = _auto_cap()
        L = AUTO_START
        tries = []
        while True:
            op = FokkerPlanckOperator(self.model, lmax=L)
            try:
                r = steady_state(op, exact=self.exact, rtol=self.tol)
            except SolverError as exc:
                raise SolverError(f"lmax = 'auto' resolves the steady state, and {exc}; give lmax explicitly") from None
            trunc = r.counters["truncation_error"]
            tries.append({"lmax": L, "tail": r.resolution.tail, "min_over_max": r.resolution.min_over_max, "truncation_error": trunc})
            if r.resolution.resolved and trunc <= self.tol:
                self._steady = r  # the answer of steady_state() at the chosen degree: not solved twice
                return op, tries
            sens = r.counters.get("rounding_sensitivity")
            if r.resolution.tail <= self.tol and trunc <= self.tol and sens is not None and not sens <= self.tol:
                # the degrees suffice and rounding errors are amplified beyond tol: more degrees do not cure that
                raise SolverError(
                    f"lmax = 'auto': lmax {L} resolves the degrees (spectral tail {r.resolution.tail:.2g}, "
                    f"truncation error {trunc:.2g} <= tol {self.tol:g}) but not the law ({r.resolution.message}): "
                    f"the solve is ill-conditioned (rounding sensitivity {sens:.2g}), which a higher degree does "
                    f"not cure; give lmax = {L} and a looser tol")
            if L >= cap:
                conditioning = sens is not None and not sens <= self.tol
                why = (f"the solve is ill-conditioned (rounding sensitivity {sens:.2g} > tol)" if conditioning
                       else "the law is too peaked for this tolerance")
                raise SolverError(f"lmax = 'auto': no degree up to {cap} resolves the steady state to tol = {self.tol:g} "
                                  f"(at lmax {L}: {r.resolution.message}); {why}")
            L = _next_degree(L, [predict_lmax(r.coefficients, L, tol=self.tol)], cap)

    @cached_property
    def exact(self) -> GibbsDensity | None:
        """The exact invariant density (uniform or Gibbs), or None when none is known."""
        return exact_invariant_density(self.model)

    # -- initial densities ------------------------------------------------------
    def initial(self, kind: str = "uniform", *, mean=None, kappa: float | None = None) -> np.ndarray:
        """Coefficients (size,) of a named initial density, one of :data:`INITIAL_KINDS`.

        A von Mises–Fisher bump that this degree does not resolve to ``tol`` is refused,
        with the degree that would.
        """
        if kind == "uniform":
            return uniform_coefficients(self.basis)
        if kind == "von-mises-fisher":
            if mean is None or kappa is None:
                raise InvalidParameterError("a von-mises-fisher initial density needs mean (3-vector) and kappa (>= 0)")
            return von_mises_fisher_coefficients(self.basis, mean=mean, kappa=kappa, tol=self.tol)
        raise InvalidParameterError(f"unknown initial density {kind!r}; valid kinds: {', '.join(INITIAL_KINDS)}")

    def from_function(self, f: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """Coefficients of a user density f(Π) (vectorised over (..., 3)), which must integrate to 1."""
        return function_coefficients(self.basis, f)

    def from_coefficients(self, x) -> np.ndarray:
        """Validated user coefficients (shape ((lmax+1)²,), ∫P dA = 1)."""
        return check_density_coefficients(self.basis, x)

    # -- solvers ----------------------------------------------------------------
    def steady_state(self) -> SteadyStateResult:
        """The steady state P∞ (𝓛P∞ = 0, ∫P∞ dA = 1) by a direct sparse solve, compared with the
        exact law when one is known; see :func:`fokker_planck.spectral.sphere.steady.steady_state`."""
        if self._steady is None:
            self._steady = steady_state(self.operator, exact=self.exact, rtol=self.tol)
        return self._steady

    def spectrum(self, *, k: int = 6, tol: float | None = None) -> SpectrumResult:
        """The ``k`` slowest relaxation rates to relative accuracy ``tol`` (default: the problem's);
        see :func:`fokker_planck.spectral.sphere.spectrum.relaxation_spectrum`.

        Its errors include the truncation error in lmax (:mod:`fokker_planck.spectral.truncation`); with
        ``lmax="auto"`` the degree is raised until they are ≤ tol (up to :data:`AUTO_MAX`), and
        the result's ``lmax`` says where it was computed.
        """
        tol = self.tol if tol is None else tol
        auto = self.lmax_choice["requested"] == "auto"
        return relaxation_spectrum(self.operator, k=k, tol=tol, lmax_cap=_auto_cap() if auto else None)

    def evolve(self, x0: np.ndarray, *, t_end: float, **kwargs) -> EvolutionResult:
        """Evolve a density (coefficients (size,), mass 1) to ``t_end``; see
        :func:`fokker_planck.spectral.sphere.evolution.evolve` for the keywords.  The exact density is
        supplied when known, and ``tol`` is the problem's."""
        x0 = check_density_coefficients(self.basis, x0, name="x0")
        kwargs.setdefault("exact", self.exact)
        kwargs.setdefault("tol", self.tol)
        return evolve(self.operator, x0, t_end=t_end, **kwargs)

    def density(self, x: np.ndarray, points: np.ndarray | None = None) -> np.ndarray:
        """Density values on the grid (nlat, nphi), or at ``points`` (..., 3)."""
        if points is None:
            return self.basis.synthesis(x)
        return self.basis.evaluate(x, points)
