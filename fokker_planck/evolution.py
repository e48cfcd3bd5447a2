"""Time evolution of a density under ∂P/∂t = 𝓛P, with observables along the way.

Two ways to advance:
* ``method="exponential"`` (default): P(t) = exp(t𝓛)P(0) applied by the truncated-Taylor
  action of Al-Mohy & Higham (SIAM J. Sci. Comput. 33 (2011) 488, scipy's
  ``expm_multiply``) between output times: accurate in time to its tolerance, whatever
  the stiffness, so transients are exact up to the spatial truncation.
* a scheme name from :data:`~fokker_planck.timestepping.SCHEMES` with a step ``dt``.

Observables at each output time: mass ∫P dA, min P on the grid, ⟨h⟩ = ∫hP dA,
⟨Π⟩ = ∫ΠP dA (grid quadrature, exact for the degree-lmax density times a quadratic),
the residual ‖𝓛P‖_{L²(dA)} (= ‖∂P/∂t‖) and, when an exact invariant density is known,
the max relative error against it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import scipy.sparse.linalg as spla

from .arguments import real
from .errors import InvalidParameterError
from .operators import FokkerPlanckOperator
from .timestepping import get_scheme

__all__ = ["EvolutionResult", "evolve", "observables", "OBSERVABLE_NAMES"]

OBSERVABLE_NAMES = ("time", "mass", "min_density", "mean_energy", "mean_Pi_1", "mean_Pi_2", "mean_Pi_3", "residual", "error_vs_exact")


def observables(operator: FokkerPlanckOperator, x: np.ndarray, *, t: float, exact_grid: np.ndarray | None = None) -> dict:
    """The observables of the density with coefficients x (module docstring)."""
    b = operator.basis
    P = b.synthesis(x)
    wP = b.weights * P
    mean_pi = np.tensordot(wP, b.points, axes=([0, 1], [0, 1]))
    h = operator.energy_grid
    err = math.nan
    if exact_grid is not None:
        err = float(np.max(np.abs(P - exact_grid)) / np.max(np.abs(exact_grid)))
    return {
        "time": float(t),
        "mass": b.mass(x),
        "min_density": float(P.min()),
        "mean_energy": float(np.sum(wP * h)),
        "mean_Pi_1": float(mean_pi[0]),
        "mean_Pi_2": float(mean_pi[1]),
        "mean_Pi_3": float(mean_pi[2]),
        "residual": operator.residual_norm(x),
        "error_vs_exact": err,
    }


@dataclass(frozen=True)
class EvolutionResult:
    """The outcome of :func:`evolve`.

    ``times`` (k,) output times reached; ``history`` maps each of
    :data:`OBSERVABLE_NAMES` to an array (k,); ``snapshots`` (k, size) coefficients at
    the output times; ``coefficients`` the final state.  ``converged``: the steady-state
    criterion held (when one was asked for), else that t_end was reached.
    """

    coefficients: np.ndarray = field(repr=False)
    time: float
    times: np.ndarray = field(repr=False)
    snapshots: np.ndarray = field(repr=False)
    history: dict = field(repr=False)
    converged: bool
    reached_steady_state: bool
    residual: float
    error_vs_exact: float | None
    method: str
    steps: int
    matvecs: int
    wall_time_s: float
    message: str


def evolve(
    operator: FokkerPlanckOperator,
    x0: np.ndarray,
    *,
    t_end: float,
    output_times: np.ndarray | None = None,
    method: str = "exponential",
    dt: float | None = None,
    steady_tol: float | None = None,
    exact: Callable[[np.ndarray], np.ndarray] | None = None,
    callback: Callable[[float, np.ndarray, dict], None] | None = None,
) -> EvolutionResult:
    """Evolve coefficients ``x0`` (size,) from t = 0 to ``t_end``.

    ``output_times``: increasing times in (0, t_end] at which observables and snapshots
    are taken (default: 50 equal intervals; t_end is always included).
    ``steady_tol``: stop at the first output time where ‖𝓛P‖/‖P‖ < steady_tol.
    ``callback(t, x, observables)`` is called at t = 0 and every output time (e.g. to write
    snapshots as they come, so an interrupted run keeps them).
    For a stepping scheme, ``dt`` is required; output times are rounded to whole steps.
    """
    x = operator.basis.check_coefficients(x0).copy()
    if not np.all(np.isfinite(x)):
        raise InvalidParameterError("initial coefficients must be finite")
    t_end = real("t_end", t_end, minimum=0.0, strict=True)
    if steady_tol is not None:
        steady_tol = real("steady_tol", steady_tol, minimum=0.0, strict=True)
    if output_times is None:
        out = np.linspace(0.0, t_end, 51)[1:]
    else:
        out = np.asarray(output_times, dtype=float).ravel()
        if out.size == 0 or not np.all(np.isfinite(out)) or np.any(np.diff(out) <= 0) or out[0] <= 0 or out[-1] > t_end * (1 + 1e-12):
            raise InvalidParameterError(f"output_times must be increasing values in (0, t_end={t_end}], got {out.tolist()[:8]}")
        if out[-1] < t_end:
            out = np.append(out, t_end)
    exact_grid = exact(operator.basis.points) if exact is not None else None
    G = operator.matrix
    t0 = time.perf_counter()
    rows = [observables(operator, x, t=0.0, exact_grid=exact_grid)]
    snaps = [x.copy()]
    if callback is not None:
        callback(0.0, x, rows[0])
    norm0 = operator.basis.l2_norm(x)
    steps = matvecs = 0
    reached = False
    if method == "exponential":
        if dt is not None:
            raise InvalidParameterError("dt is not used by method='exponential'; pass a scheme name to step with dt")
        t = 0.0
        for tk in out:
            x = spla.expm_multiply((tk - t) * G, x, traceA=(tk - t) * G.diagonal().sum())
            t = float(tk)
            steps += 1
            row = observables(operator, x, t=t, exact_grid=exact_grid)
            rows.append(row)
            snaps.append(x.copy())
            if callback is not None:
                callback(t, x, row)
            if steady_tol is not None and row["residual"] < steady_tol * operator.basis.l2_norm(x):
                reached = True
                break
    else:
        scheme = get_scheme(method)
        if dt is None:
            raise InvalidParameterError(f"scheme {method!r} needs a time step dt > 0")
        stepper = scheme.stepper(drift=operator.drift_matrix, diffusion=operator.diffusion_matrix, dt=dt)
        n_out = np.maximum(1, np.rint(out / stepper.dt).astype(int))
        n_out = np.unique(n_out)
        n = 0
        for nk in n_out:
            while n < nk:
                x = stepper.step(x)
                n += 1
            if not np.all(np.isfinite(x)) or operator.basis.l2_norm(x) > 1e6 * max(norm0, 1e-300):
                raise InvalidParameterError(
                    f"scheme {method!r} blew up at t = {n * stepper.dt:g} with dt = {dt:g}; reduce dt or use an implicit scheme"
                )
            row = observables(operator, x, t=n * stepper.dt, exact_grid=exact_grid)
            rows.append(row)
            snaps.append(x.copy())
            if callback is not None:
                callback(row["time"], x, row)
            if steady_tol is not None and row["residual"] < steady_tol * operator.basis.l2_norm(x):
                reached = True
                break
        steps, matvecs = n, stepper.matvecs
    wall = time.perf_counter() - t0
    history = {k: np.array([r[k] for r in rows]) for k in OBSERVABLE_NAMES}
    last = rows[-1]
    converged = reached if steady_tol is not None else True
    msg = (
        f"steady-state criterion ‖𝓛P‖/‖P‖ < {steady_tol:g} met at t = {last['time']:g}"
        if reached
        else (f"t_end = {t_end:g} reached before ‖𝓛P‖/‖P‖ < {steady_tol:g}" if steady_tol is not None else f"t_end = {t_end:g} reached")
    )
    return EvolutionResult(
        coefficients=x,
        time=last["time"],
        times=history["time"],
        snapshots=np.array(snaps),
        history=history,
        converged=converged,
        reached_steady_state=reached,
        residual=last["residual"],
        error_vs_exact=None if exact_grid is None else last["error_vs_exact"],
        method=method,
        steps=steps,
        matvecs=matvecs,
        wall_time_s=wall,
        message=msg,
    )
