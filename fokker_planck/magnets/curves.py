"""Magnetisation curves: ⟨m⟩ against the applied field, from the Gibbs law (docs/maths.md §15.3)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal

import numpy as np

from fokker_planck.checks import finite_array, integer, real
from fokker_planck.errors import InvalidParameterError, InvalidTypeError
from fokker_planck.magnets.problem import MagnetProblem
from fokker_planck.magnets.units import Magnet, UniaxialAnisotropy, _frozen
from fokker_planck.threads import limit_threads

__all__ = ["MagnetisationCurveResult", "magnetisation_curve", "gibbs_magnetisation"]


# -- magnetisation curves ------------------------------------------------------------------------
@dataclass(frozen=True)
class MagnetisationCurveResult:
    """⟨m⟩ along a list of applied fields.

    ``fields`` (n, 3) [T]; ``mean`` (n, 3) ⟨m⟩; ``projection`` (n,) ⟨m⟩·u with u the unit vector of ``direction``
    (the curve's direction); ``quadrature_error`` (n,) |⟨m⟩_fine - ⟨m⟩_coarse| of the Gibbs cubature;
    ``checked`` the indices whose steady state (:meth:`MagnetProblem.magnetisation`) was computed and
    ``steady_error`` their |⟨m⟩_steady - ⟨m⟩| (k,); ``converged``: every quadrature error ≤ tol, every
    checked steady state converged and within tol of the curve.
    """

    fields: np.ndarray
    direction: np.ndarray
    mean: np.ndarray
    projection: np.ndarray
    quadrature_error: np.ndarray
    checked: tuple
    steady_error: np.ndarray
    method: str
    converged: bool
    tolerance: float
    lmax: int | None
    wall_time_s: float
    message: str


def gibbs_magnetisation(magnet: Magnet, fields, *, tol: float = 1e-10, max_nodes: int = 2048) -> tuple[np.ndarray, np.ndarray, int]:
    """⟨m⟩ (n, 3) under exp(-E/kT) for the magnet in each field B (n, 3) [T], its error estimate (n,) and the
    number of Gauss–Legendre nodes in cos ϑ used.

    Product cubature: Gauss–Legendre in cos ϑ (N nodes) times the trapezoid rule in φ (2N nodes), both
    spectrally accurate for the smooth (entire) integrands; N doubles from 64 until the results at N and N/2
    agree to ``tol`` (the estimate is that difference, an over-estimate of the fine grid's error)."""
    B = finite_array("fields [T]", fields)
    if B.ndim != 2 or B.shape[1] != 3:
        raise InvalidParameterError(f"fields must be an (n, 3) array of fields [T], got shape {B.shape}")
    tol = real("tol", tol, minimum=0.0, strict=True)
    kT = magnet.thermal_energy

    def at(N):
        x, wz = np.polynomial.legendre.leggauss(N)
        phi = 2 * np.pi * np.arange(2 * N) / (2 * N)
        st = np.sqrt(1 - x * x)
        m = np.stack([np.outer(st, np.cos(phi)), np.outer(st, np.sin(phi)), np.outer(x, np.ones(2 * N))], axis=-1).reshape(-1, 3)
        w = np.repeat(wz, 2 * N) * (np.pi / N)
        ea = magnet.volume * magnet.anisotropy.energy_density(m) / kT  # (M,)
        z = (magnet.moment / kT) * (B @ m.T)  # (n, M)
        a = z - ea[None, :]
        a -= a.max(axis=1, keepdims=True)
        p = np.exp(a) * w[None, :]
        return (p @ m) / p.sum(axis=1, keepdims=True)

    N = 32
    prev = at(N)
    while True:
        N *= 2
        cur = at(N)
        err = np.linalg.norm(cur - prev, axis=1)
        if np.all(err <= tol) or 2 * N > max_nodes:
            return cur, err, N
        prev = cur


@limit_threads
def magnetisation_curve(magnet: Magnet, fields, *, method: Literal["gibbs", "steady"] = "gibbs", checks: int = 3,
                        lmax: int | Literal["auto"] = "auto", tol: float = 1e-10) -> MagnetisationCurveResult:
    """⟨m⟩ of ``magnet`` (its own field ignored) in each applied field B (n, 3) [T].

    ``method="gibbs"`` (default): ⟨m⟩ from the exact invariant law exp(-E/kT) by :func:`gibbs_magnetisation`.
    Every magnet's model (isotropic noise, Casimir dissipation) has this law as its steady state (docs/maths.md
    §5.2, §15.2), so the steady state of Brown's equation gives the same ⟨m⟩: that is checked at ``checks``
    fields (the largest, the smallest and then evenly between) by the full steady-state solve
    (:meth:`MagnetProblem.magnetisation` at ``lmax``, ``tol``), and ``converged`` needs them within tol.
    ``method="steady"``: the steady-state solve at every field (slow: one factorisation and, at high barriers,
    one slow-mode repair per field)."""
    t0 = time.perf_counter()
    if not isinstance(magnet, Magnet):
        raise InvalidTypeError(f"magnet must be a fokker_planck.magnets.problem.Magnet, got {magnet!r}")
    B = finite_array("fields [T]", fields)
    if B.ndim != 2 or B.shape[1] != 3 or B.shape[0] == 0:
        raise InvalidParameterError(f"fields must be a non-empty (n, 3) array of fields [T], got shape {B.shape}")
    if method not in ("gibbs", "steady"):
        raise InvalidParameterError(f"method must be 'gibbs' or 'steady', got {method!r}")
    checks = integer("checks", checks, minimum=0)
    tol = real("tol", tol, minimum=0.0, strict=True)
    norms = np.linalg.norm(B, axis=1)
    big = int(np.argmax(norms))
    u = B[big] / norms[big] if norms[big] > 0 else (np.array(magnet.anisotropy.axis) if isinstance(magnet.anisotropy, UniaxialAnisotropy) else np.array([0.0, 0.0, 1.0]))

    def at(i):
        return Magnet(anisotropy=magnet.anisotropy, volume=magnet.volume, saturation_magnetisation=magnet.saturation_magnetisation,
                      temperature=magnet.temperature, damping=magnet.damping, field=B[i], gyromagnetic_ratio=magnet.gyromagnetic_ratio)

    problems: list[str] = []
    L = None
    if method == "gibbs":
        mean, qerr, N = gibbs_magnetisation(magnet, B, tol=tol)
        if not np.all(qerr <= tol):
            problems.append(f"Gibbs cubature not settled at {N} nodes: error {qerr.max():.2g} > {tol:g}")
        order = list(np.argsort(norms, kind="stable"))
        picks = [big, int(order[0])] + [int(order[j]) for j in np.round(np.linspace(0, len(order) - 1, max(checks, 2))).astype(int)[1:-1]]
        idx: list[int] = []
        for i in picks:
            if i not in idx and len(idx) < checks:
                idx.append(i)
        steady_err = []
        for i in idx:
            P = MagnetProblem(at(i), lmax=lmax if L is None or lmax != "auto" else L, tol=tol)
            L = P.lmax if L is None else max(L, P.lmax)
            r = P.magnetisation()
            d = float(np.linalg.norm(r.mean - mean[i]))
            steady_err.append(d)
            if not r.converged:
                problems.append(f"steady state at B = {B[i].tolist()} T: {r.message}")
            if not d <= tol:
                problems.append(f"steady state and Gibbs law differ by {d:.2g} > {tol:g} at B = {B[i].tolist()} T")
        detail = f"Gibbs law by a {N} x {2 * N} product cubature; steady state checked at {len(idx)} field(s), within {max(steady_err, default=0.0):.2g}"
    else:
        mean, qerr, idx, steady_err = np.empty((B.shape[0], 3)), np.zeros(B.shape[0]), list(range(B.shape[0])), []
        for i in idx:
            P = MagnetProblem(at(i), lmax=lmax if L is None else L, tol=tol)
            L = P.lmax
            r = P.magnetisation()
            mean[i] = r.mean
            steady_err.append(r.error)
            if not r.converged:
                problems.append(f"B = {B[i].tolist()} T: {r.message}")
        detail = f"steady state at every field (lmax {L}), within {max(steady_err, default=0.0):.2g} of the Gibbs law"
    ok = not problems
    return MagnetisationCurveResult(fields=_frozen(B), direction=_frozen(u), mean=_frozen(mean), projection=_frozen(mean @ u),
                                    quadrature_error=_frozen(qerr), checked=tuple(int(i) for i in idx), steady_error=_frozen(np.array(steady_err)),
                                    method=method, converged=ok, tolerance=tol, lmax=L, wall_time_s=time.perf_counter() - t0,
                                    message=detail if ok else "NOT CONVERGED: " + "; ".join(problems))
