"""Time evolution of a density under ∂P/∂t = 𝓛P, with observables along the way.

Two ways to advance:
* ``method="exponential"`` (default): P(t) = exp(t𝓛)P(0) applied by the truncated-Taylor
  action of Al-Mohy & Higham (SIAM J. Sci. Comput. 33 (2011) 488, scipy's
  ``expm_multiply``) between output times: accurate in time to its tolerance, whatever
  the stiffness, so transients are exact up to the spatial truncation.
* a scheme name from :data:`~fokker_planck.spectral.timestepping.SCHEMES` with a step ``dt``.

Observables at each output time: mass ∫P dA, min P and max P on the grid, ⟨h⟩ = ∫hP dA,
⟨Π⟩ = ∫ΠP dA (grid quadrature, exact for the degree-lmax density times a quadratic),
the residual ‖𝓛P‖_{L²(dA)} (= ‖∂P/∂t‖), the distance ‖P - P∞‖/‖P∞‖ to the direct steady
state when one is asked for, and, when an exact invariant density is known, the max
relative error against it.

What is checked (so that ``converged`` means the numbers are right):
* stepping schemes meet every output time exactly: each must be a whole number of steps;
  a time that is not is refused, with a step that would work;
* stability: the χ² distance ∫ (P - P∞)²/P∞ dA of the exact evolution never grows (it is
  a Lyapunov function of every Fokker–Planck equation with invariant density P∞ > 0; for
  θ = 0, P∞ is uniform).  A scheme under which it grows, or that produces NaN, has blown
  up: :class:`~fokker_planck.errors.SolverError`;
* "to steady state" stops on the distance to the direct steady state P∞ (one sparse LU),
  not on ‖∂P/∂t‖, which a metastable state meets long before it has relaxed; reaching
  ``t_end`` first is reported as not converged, with the time the observed decay needs;
* resolution of the final density (:mod:`fokker_planck.geometry.resolution`).
* time accuracy: a fixed-step scheme's error is estimated by step doubling (a companion run
  at 2dt, or dt/2, and Richardson's formula with the declared order p) and must be ≤ tol;
  the exponential propagator is accurate to round-off in time.
"""

from __future__ import annotations

import math
import time
from fractions import Fraction
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import scipy.sparse.linalg as spla

from fokker_planck.checks import float_array, function, real
from fokker_planck.errors import InvalidParameterError, SolverError
from fokker_planck.spectral.sphere.operator import FokkerPlanckOperator
from fokker_planck.schema import OBSERVABLE_NAMES
from fokker_planck.geometry.resolution import Resolution, check_resolution
from fokker_planck.spectral.sphere.steady import steady_state
from fokker_planck.spectral.timestepping import get_scheme
from fokker_planck.threads import limit_threads

__all__ = ["EvolutionResult", "evolve", "observables", "OBSERVABLE_NAMES", "STABILITY_SLACK", "steps_for"]

#: relative growth of the χ² distance tolerated before a run is called unstable (round-off
#: and the truncation of the Galerkin semigroup, which keeps the monotonicity only to that level)
STABILITY_SLACK = 1e-6
#: relative tolerance of "a whole number of steps"
WHOLE_STEP_RTOL = 1e-9
#: most time steps a fixed-step run may take (a day of steps at ~10 µs each)
MAX_STEPS = 10**10
#: largest t·‖𝓛‖₁ the exponential propagator takes in one run (its cost grows with it; the steady
#: state itself is one direct solve away)
MAX_EXPONENT_NORM = 1e9


def observables(operator: FokkerPlanckOperator, x: np.ndarray, *, t: float, exact_grid: np.ndarray | None = None,
                steady: np.ndarray | None = None) -> dict:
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
        "max_density": float(P.max()),
        "mean_energy": float(np.sum(wP * h)),
        "mean_Pi_1": float(mean_pi[0]),
        "mean_Pi_2": float(mean_pi[1]),
        "mean_Pi_3": float(mean_pi[2]),
        "residual": operator.residual_norm(x),
        "distance_to_steady_state": math.nan if steady is None else float(np.linalg.norm(x - steady) / np.linalg.norm(steady)),
        "error_vs_exact": err,
    }


@dataclass(frozen=True)
class EvolutionResult:
    """The outcome of :func:`evolve`.

    ``times`` (k + 1,) are t = 0 followed by the k output times reached; ``history`` maps
    each of :data:`OBSERVABLE_NAMES` to an array (k + 1,) over those times; ``snapshots``
    (k + 1, size) the coefficients there (row 0 is the initial state); ``coefficients``
    the final state.  ``resolution`` checks the final density; ``time_error`` is the
    step-doubling estimate of a fixed-step scheme's relative error (0 for the exponential
    propagator).  ``converged``: the run reached ``t_end`` stably with a resolved density,
    a time error ≤ tol and, when a steady state was asked for, came within ``steady_tol``
    of it (``reached_steady_state``).
    """

    coefficients: np.ndarray = field(repr=False)
    time: float
    times: np.ndarray = field(repr=False)
    snapshots: np.ndarray = field(repr=False)
    history: dict = field(repr=False)
    converged: bool
    reached_steady_state: bool
    residual: float
    distance_to_steady_state: float | None
    error_vs_exact: float | None
    resolution: Resolution
    lmax: int
    time_error: float
    method: str
    steps: int
    matvecs: int
    wall_time_s: float
    message: str


def steps_for(times: np.ndarray, dt: float) -> np.ndarray:
    """Whole step counts n_k with n_k·dt = t_k, or InvalidParameterError naming a time that is not one
    and a step that fits every time."""
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        ratio = times / dt
    if not np.all(np.isfinite(ratio)) or float(np.max(ratio, initial=0.0)) > MAX_STEPS:
        raise InvalidParameterError(
            f"dt = {dt:g}: t / dt = {float(np.max(ratio)):g} steps to t = {float(np.max(times)):g}; expected at most "
            f"{MAX_STEPS:.0e} steps (a larger dt, a shorter t_end, or the direct steady state)")
    n = np.rint(ratio)
    bad = np.abs(n * dt - times) > WHOLE_STEP_RTOL * np.maximum(times, dt)
    if np.any(bad) or np.any(n < 1):
        t_bad = float(times[np.argmax(bad | (n < 1))])
        frac = [Fraction(float(t)).limit_denominator(10**6) for t in times]
        g = frac[0]
        for f in frac[1:]:
            g = Fraction(math.gcd(g.numerator * f.denominator, f.numerator * g.denominator), g.denominator * f.denominator)
        fit = float(g) / math.ceil(float(g) / dt - 1e-12)
        raise InvalidParameterError(
            f"output time {t_bad:g} (an output time or t_end) is not a whole number of steps of dt = {dt:g}; "
            f"expected output times that are multiples of dt, e.g. dt = {fit:.6g} fits every output time"
        )
    return n.astype(np.int64)


def _chi2_functional(operator: FokkerPlanckOperator, steady_grid: np.ndarray):
    """x ↦ ∫ (P - P∞)²/P∞ dA on the grid (the Lyapunov function of the module docstring)."""
    w = operator.basis.weights / steady_grid

    def chi2(x: np.ndarray) -> float:
        return float(np.sum(w * (operator.basis.synthesis(x) - steady_grid) ** 2))

    return chi2


def _step_doubling_error(operator, scheme, dt: float, *, x0: np.ndarray, n_out: np.ndarray, states: list) -> float:
    """Richardson estimate of the time error of a fixed-step run: max over the output times of
    ‖x_dt - x_c‖ / ‖x_dt‖ scaled to the error of x_dt, with the companion run x_c at 2dt (when
    every output is an even number of steps: error ≈ ‖x_dt - x_2dt‖/(2^p - 1)) or else at dt/2
    (error ≈ 2^p ‖x_dt - x_dt/2‖/(2^p - 1)); p the scheme's declared order."""
    if len(states) == 0:
        return 0.0
    p = scheme.order
    coarse = bool(np.all(n_out % 2 == 0))
    dtc, counts, factor = (2 * dt, n_out // 2, 1.0 / (2**p - 1)) if coarse else (dt / 2, n_out * 2, 2.0**p / (2**p - 1))
    companion = scheme.stepper(drift=operator.drift_matrix, diffusion=operator.diffusion_matrix, dt=dtc)
    x, n, worst = x0.copy(), 0, 0.0
    for nk, xs in zip(counts, states):
        while n < nk:
            x = companion.step(x)
            n += 1
        if not np.all(np.isfinite(x)):
            return math.inf
        worst = max(worst, factor * float(np.linalg.norm(xs - x) / np.linalg.norm(xs)))
    return worst


def _reference_steady_state(operator: FokkerPlanckOperator, *, required: bool, tol: float) -> tuple[np.ndarray | None, str | None]:
    """The direct steady state (and why it is not trusted, if it is not), or the uniform law for
    θ = 0 when it is not unique (None when neither)."""
    try:
        r = steady_state(operator, rtol=tol)
        return r.coefficients, None if r.converged else r.message
    except SolverError as exc:
        if required:
            raise SolverError(f"evolution to steady state needs a unique steady state: {exc}") from None
    if operator.model.dissipation.theta == 0:  # divergence-free drift and noise: the uniform law is invariant
        return operator.basis.constant(1.0 / (4 * math.pi * operator.basis.radius**2)), None
    return None, None


@limit_threads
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
    tol: float = 1e-10,
) -> EvolutionResult:
    """Evolve coefficients ``x0`` (size,) of a density under ∂P/∂t = 𝓛P from t = 0 to ``t_end``.

    ``output_times``: increasing times in (0, t_end] at which observables and snapshots
    are taken (default: 50 equal intervals; t_end is always included).  For a stepping
    ``method`` (a name of :data:`~fokker_planck.spectral.timestepping.SCHEMES`) ``dt`` is required
    and every output time must be a whole number of steps.
    ``steady_tol``: stop at the first output time where ‖P - P∞‖/‖P∞‖ < steady_tol, P∞
    the direct steady state.  ``tol``: the tolerance of ``converged`` (resolution and sign of
    the densities, and a fixed-step scheme's estimated time error).
    ``callback(t, x, observables)`` is called at t = 0 and every output time (e.g. to write
    snapshots as they come, so an interrupted run keeps them).

    Raises :class:`~fokker_planck.errors.SolverError` when the run blows up (NaN, or the χ²
    distance to the invariant law grows: module docstring).
    """
    x = operator.basis.check_coefficients(x0, name="x0").copy()
    function("callback", callback, optional=True)
    if not np.all(np.isfinite(x)):
        raise InvalidParameterError("initial coefficients must be finite")
    t_end = real("t_end", t_end, minimum=0.0, strict=True)
    tol = real("tol", tol, minimum=0.0, strict=True)
    if steady_tol is not None:
        steady_tol = real("steady_tol", steady_tol, minimum=0.0, strict=True)
    if output_times is None:
        out = np.linspace(0.0, t_end, 51)[1:]
        if method != "exponential" and isinstance(dt, (int, float)) and dt > 0:  # on the step grid, t_end included
            n_end = int(steps_for(np.array([t_end]), float(dt))[0])
            out = np.unique(np.append(np.arange(1, 51) * max(1, n_end // 50), n_end)) * float(dt)
            out = out[out <= t_end * (1 + 1e-12)]
    else:
        out = float_array("output_times", output_times).ravel()
        if out.size == 0 or not np.all(np.isfinite(out)) or np.any(np.diff(out) <= 0) or out[0] <= 0 or out[-1] > t_end * (1 + 1e-12):
            raise InvalidParameterError(f"output_times must be increasing values in (0, t_end={t_end}], got {out.tolist()[:8]}")
        if out[-1] < t_end:
            out = np.append(out, t_end)
    if method == "exponential":
        if dt is not None:
            raise InvalidParameterError("dt is not used by method='exponential'; pass a scheme name to step with dt")
        reach = t_end * float(abs(operator.matrix).sum(axis=0).max())
        if not reach <= MAX_EXPONENT_NORM:
            raise InvalidParameterError(
                f"t_end = {t_end:g}: t_end·‖𝓛‖₁ = {reach:.3g} is beyond the exponential propagator (expected at most "
                f"{MAX_EXPONENT_NORM:.0e}, t_end <= {t_end * MAX_EXPONENT_NORM / reach:.3g}); for the long-time law "
                "use the direct steady state")
        stepper = None
    else:
        scheme = get_scheme(method)
        if dt is None:
            raise InvalidParameterError(f"scheme {method!r} needs a time step dt > 0")
        dt = real("dt", dt, minimum=0.0, strict=True)
        n_out = steps_for(out, dt)
        stepper = scheme.stepper(drift=operator.drift_matrix, diffusion=operator.diffusion_matrix, dt=dt)
    exact_grid = exact(operator.basis.points) if exact is not None else None
    steady, steady_doubt = (_reference_steady_state(operator, required=steady_tol is not None, tol=tol)
                            if (steady_tol is not None or stepper is not None) else (None, None))
    chi2 = None
    if stepper is not None and steady is not None and steady_doubt is None:  # χ² is a Lyapunov function for the true P∞ only
        steady_grid = operator.basis.synthesis(steady)
        if np.min(steady_grid) > 0:
            chi2 = _chi2_functional(operator, steady_grid)
    track = steady if steady_tol is not None else None
    t0 = time.perf_counter()
    rows = [observables(operator, x, t=0.0, exact_grid=exact_grid, steady=track)]
    snaps = [x.copy()]
    if callback is not None:
        callback(0.0, x, rows[0])
    chi2_0 = chi2(x) if chi2 is not None else None
    steps = matvecs = 0
    reached = False

    def record(t: float, x: np.ndarray) -> bool:
        row = observables(operator, x, t=t, exact_grid=exact_grid, steady=track)
        rows.append(row)
        snaps.append(x.copy())
        if callback is not None:
            callback(t, x, row)
        return steady_tol is not None and row["distance_to_steady_state"] < steady_tol

    time_error = 0.0  # the exponential propagator is exact in time (to round-off)
    if stepper is None:
        G = operator.matrix
        t = 0.0
        for tk in out:
            x = spla.expm_multiply((tk - t) * G, x, traceA=(tk - t) * G.diagonal().sum())
            t = float(tk)
            steps += 1
            if record(t, x):
                reached = True
                break
    else:
        n = 0
        for nk, tk in zip(n_out, out):
            while n < nk:
                x = stepper.step(x)
                n += 1
            growth = None if chi2 is None else chi2(x)
            if not np.all(np.isfinite(x)) or (growth is not None and growth > chi2_0 * (1 + STABILITY_SLACK) + 1e-300):
                what = "produced non-finite values" if not np.all(np.isfinite(x)) else (
                    f"is unstable: the χ² distance to the steady state grew from {chi2_0:.3g} to {growth:.3g}")
                raise SolverError(f"scheme {method!r} with dt = {dt:g} {what} by t = {float(tk):g}; "
                                  "reduce dt (explicit drift) or use an implicit scheme such as bdf2")
            if record(float(tk), x):
                reached = True
                break
        steps, matvecs = n, stepper.matvecs
        time_error = _step_doubling_error(operator, scheme, dt, x0=snaps[0], n_out=n_out[: len(snaps) - 1], states=snaps[1:])
    wall = time.perf_counter() - t0
    history = {k: np.array([r[k] for r in rows]) for k in OBSERVABLE_NAMES}
    last = rows[-1]
    resolution = check_resolution(x, operator.lmax, tol=tol, density_grid=operator.basis.synthesis(x), what="final density")
    problems = []
    # the exact evolution keeps P ≥ 0: a negative density beyond the tolerance at an output time
    # means that time step (or lmax) does not resolve the transient there
    ratios = [(r["time"], r["min_density"] / r["max_density"]) for r in rows[1:] if r["max_density"] > 0]
    worst = min(ratios, key=lambda p: p[1], default=None)
    if worst is not None and not worst[1] >= -tol:
        problems.append(f"negative density at t = {worst[0]:g} (min P / max P = {worst[1]:.2g} < -{tol:g}): "
                        + ("reduce dt or " if stepper is not None else "") + "raise lmax")
    if steady_tol is not None and not reached:
        d = history["distance_to_steady_state"]
        need = ""
        if len(d) >= 3 and d[-1] < d[-2] and d[-1] > 0:
            rate = math.log(d[-2] / d[-1]) / (history["time"][-1] - history["time"][-2])
            need = f"; at the observed decay rate {rate:.3g} it needs about t_end = {last['time'] + math.log(d[-1] / steady_tol) / rate:.3g}"
        problems.append(f"t_end = {t_end:g} reached before ‖P - P∞‖/‖P∞‖ < {steady_tol:g} (distance {d[-1]:.3g}){need}")
    if not time_error <= tol:
        problems.append(f"estimated time-stepping error {time_error:.2g} > tol {tol:g} ({method} of order {stepper.scheme.order} at dt = {dt:g}, "
                        f"by step doubling); reduce dt (about {dt * (tol / time_error) ** (1 / stepper.scheme.order):.2g}) or use the exponential propagator")
    if steady_tol is not None and steady_doubt is not None:
        problems.append(f"the direct steady state that the distance is measured to is not trusted: {steady_doubt}")
    if not resolution.resolved:
        problems.append(resolution.message)
    converged = not problems
    if converged:
        msg = (f"within {steady_tol:g} of the direct steady state at t = {last['time']:g}" if reached else f"t_end = {t_end:g} reached") + (
            "" if stepper is None else f"; {method} (order {stepper.scheme.order}) at dt = {dt:g}, estimated time error {time_error:.2g}")
    else:
        msg = "; ".join(problems)
    return EvolutionResult(
        coefficients=x,
        time=last["time"],
        times=history["time"],
        snapshots=np.array(snaps),
        history=history,
        converged=converged,
        reached_steady_state=reached,
        residual=last["residual"],
        distance_to_steady_state=None if track is None else last["distance_to_steady_state"],
        error_vs_exact=None if exact_grid is None else last["error_vs_exact"],
        resolution=resolution,
        lmax=operator.lmax,
        time_error=time_error,
        method=method,
        steps=steps,
        matvecs=matvecs,
        wall_time_s=wall,
        message=msg,
    )
