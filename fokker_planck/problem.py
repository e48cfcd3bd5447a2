"""A Fokker–Planck problem: a model, a truncation degree, and what one does with them.

:class:`FokkerPlanckProblem` bundles the discretised generator of
:mod:`fokker_planck.operators`, the exact invariant density of
:mod:`fokker_planck.measures` (when MATH.md §4 gives one), initial densities, and the
solvers: :meth:`steady_state`, :meth:`evolve`, :meth:`spectrum`.
"""

from __future__ import annotations

from functools import cached_property
from typing import Callable

import numpy as np

from .evolution import EvolutionResult, evolve
from .errors import InvalidParameterError, InvalidTypeError
from .measures import (
    GibbsDensity,
    check_density_coefficients,
    exact_invariant_density,
    function_coefficients,
    uniform_coefficients,
    von_mises_fisher_coefficients,
)
from .model import Model
from .operators import FokkerPlanckOperator
from .spectrum import SpectrumResult, relaxation_spectrum
from .steady import SteadyStateResult, steady_state

__all__ = ["FokkerPlanckProblem", "INITIAL_KINDS"]

INITIAL_KINDS = ("uniform", "von-mises-fisher")


class FokkerPlanckProblem:
    """The Fokker–Planck equation of ``model`` truncated at degree ``lmax``."""

    def __init__(self, model: Model, *, lmax: int) -> None:
        if not isinstance(model, Model):
            raise InvalidTypeError(f"model must be a fokker_planck.Model, got {model!r}")
        self.model = model
        self.operator = FokkerPlanckOperator(model, lmax=lmax)
        self.basis = self.operator.basis
        self.lmax = self.operator.lmax

    @cached_property
    def exact(self) -> GibbsDensity | None:
        """The exact invariant density (uniform or Gibbs), or None when none is known."""
        return exact_invariant_density(self.model)

    # -- initial densities ------------------------------------------------------
    def initial(self, kind: str = "uniform", *, mean=None, kappa: float | None = None) -> np.ndarray:
        """Coefficients of a named initial density: one of :data:`INITIAL_KINDS`."""
        if kind == "uniform":
            return uniform_coefficients(self.basis)
        if kind == "von-mises-fisher":
            if mean is None or kappa is None:
                raise InvalidParameterError("a von-mises-fisher initial density needs mean (3-vector) and kappa (>= 0)")
            return von_mises_fisher_coefficients(self.basis, mean=mean, kappa=kappa)
        raise InvalidParameterError(f"unknown initial density {kind!r}; valid kinds: {', '.join(INITIAL_KINDS)}")

    def from_function(self, f: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """Coefficients of a user density f(Π) (vectorised over (..., 3)), which must integrate to 1."""
        return function_coefficients(self.basis, f)

    def from_coefficients(self, x) -> np.ndarray:
        """Validated user coefficients (shape ((lmax+1)²,), ∫P dA = 1)."""
        return check_density_coefficients(self.basis, x)

    # -- solvers ----------------------------------------------------------------
    def steady_state(self, *, rtol: float = 1e-10) -> SteadyStateResult:
        return steady_state(self.operator, exact=self.exact, rtol=rtol)

    def spectrum(self, *, k: int = 6) -> SpectrumResult:
        return relaxation_spectrum(self.operator, k=k)

    def evolve(self, x0: np.ndarray, *, t_end: float, **kwargs) -> EvolutionResult:
        """See :func:`fokker_planck.evolution.evolve`; the exact density is supplied when known."""
        x0 = check_density_coefficients(self.basis, x0)
        kwargs.setdefault("exact", self.exact)
        return evolve(self.operator, x0, t_end=t_end, **kwargs)

    def density(self, x: np.ndarray, points: np.ndarray | None = None) -> np.ndarray:
        """Density values on the grid (nlat, nphi), or at ``points`` (..., 3)."""
        if points is None:
            return self.basis.synthesis(x)
        return self.basis.evaluate(x, points)
