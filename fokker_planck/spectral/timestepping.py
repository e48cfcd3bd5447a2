"""Time-stepping schemes for dx/dt = 𝓛x = (A + D)x, held as data in a registry.

A is the drift (transport and dissipative drift, non-stiff, skew-ish), D the diffusion
½ Σ S_jk L_j L_k (stiff: eigenvalues down to -½σ² lmax(lmax+1), block diagonal in l, so
implicit solves with D are cheap).  IMEX schemes treat A explicitly and D implicitly;
fully implicit schemes factor I - γ dt 𝓛 once (sparse LU) and are stable for any dt.

Each scheme declares its order; ``tests/test_timestepping.py`` measures it by a log-log
fit against the exact exponential propagator.  Multistep schemes start with one step of
their one-step companion (IMEX Euler / implicit Euler), which keeps the global order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Literal

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fokker_planck.checks import real
from fokker_planck.errors import InvalidParameterError

__all__ = ["Scheme", "SCHEMES", "get_scheme", "Stepper"]


class _Solver:
    """Factor c·I - γ·M once; diagonal M is solved by division."""

    def __init__(self, M: sp.spmatrix, c: float, gamma: float) -> None:
        M = sp.csr_matrix(M)
        n = M.shape[0]
        off = M - sp.diags(M.diagonal())
        if off.count_nonzero() == 0:
            self._diag = c - gamma * M.diagonal()
            self._lu = None
        else:
            self._diag = None
            self._lu = spla.splu((c * sp.identity(n, format="csc") - gamma * M).tocsc(), permc_spec="COLAMD")

    def solve(self, b: np.ndarray) -> np.ndarray:
        if self._lu is None:
            return b / self._diag
        return self._lu.solve(b)


class Stepper:
    """Advance x by steps of fixed size dt with one scheme; counts matrix applications."""

    def __init__(self, scheme: "Scheme", *, drift: sp.spmatrix, diffusion: sp.spmatrix, dt: float) -> None:
        self.scheme = scheme
        self.dt = real("dt", dt, minimum=0.0, strict=True)
        self.A = sp.csr_matrix(drift)
        self.D = sp.csr_matrix(diffusion)
        self.G = (self.A + self.D).tocsr()
        self.matvecs = 0
        self.solves = 0
        self._prev: tuple[np.ndarray, np.ndarray] | None = None  # (x_{n-1}, A x_{n-1})
        self._solvers: dict[tuple[str, float, float], _Solver] = {}

    def _solver(self, which: str, c: float, gamma: float) -> _Solver:
        key = (which, c, gamma)
        if key not in self._solvers:
            self._solvers[key] = _Solver(self.D if which == "D" else self.G, c, gamma)
        return self._solvers[key]

    def _A(self, x: np.ndarray) -> np.ndarray:
        self.matvecs += 1
        return self.A @ x

    def reset(self) -> None:
        self._prev = None

    def step(self, x: np.ndarray) -> np.ndarray:
        """One step from x_n; multistep schemes remember x_{n-1} between calls."""
        x_new = self.scheme.advance(self, x)
        self.solves += 1
        return x_new


def _imex_euler(s: Stepper, x):
    Ax = s._A(x)
    s._prev = (x, Ax)
    return s._solver("D", 1.0, s.dt).solve(x + s.dt * Ax)


def _imex_history(s: Stepper, x):
    """(x_{n-1}, A x_{n-1}, A x_n), remembering x_n for the next step."""
    xm, Axm = s._prev
    Ax = s._A(x)
    s._prev = (x, Ax)
    return xm, Axm, Ax


def _sbdf2(s: Stepper, x):
    if s._prev is None:
        return _imex_euler(s, x)
    xm, Axm, Ax = _imex_history(s, x)
    return s._solver("D", 1.5, s.dt).solve(2.0 * x - 0.5 * xm + s.dt * (2.0 * Ax - Axm))


def _cnab2(s: Stepper, x):
    if s._prev is None:
        return _imex_euler(s, x)
    xm, Axm, Ax = _imex_history(s, x)
    return s._solver("D", 1.0, 0.5 * s.dt).solve(x + 0.5 * s.dt * (s.D @ x) + s.dt * (1.5 * Ax - 0.5 * Axm))


def _implicit_euler(s: Stepper, x):
    s._prev = (x, None)
    return s._solver("G", 1.0, s.dt).solve(x)


def _crank_nicolson(s: Stepper, x):
    s.matvecs += 1
    return s._solver("G", 1.0, 0.5 * s.dt).solve(x + 0.5 * s.dt * (s.G @ x))


def _bdf2(s: Stepper, x):
    if s._prev is None:
        return _implicit_euler(s, x)
    xm, _ = s._prev
    s._prev = (x, None)
    return s._solver("G", 1.5, s.dt).solve(2.0 * x - 0.5 * xm)


@dataclass(frozen=True)
class Scheme:
    """A time-stepping scheme: its name, declared order, kind, citation and update rule."""

    name: str
    order: int
    kind: Literal["imex", "implicit"]
    citation: str
    summary: str
    advance: Callable[[Stepper, np.ndarray], np.ndarray]

    def stepper(self, *, drift: sp.spmatrix, diffusion: sp.spmatrix, dt: float) -> Stepper:
        return Stepper(self, drift=drift, diffusion=diffusion, dt=dt)


_ARW = "U. M. Ascher, S. J. Ruuth, B. T. R. Wetton, SIAM J. Numer. Anal. 32 (1995) 797-823"
SCHEMES: dict[str, Scheme] = {
    s.name: s
    for s in (
        Scheme("imex-euler", 1, "imex", _ARW, "explicit Euler drift, implicit Euler diffusion (SBDF1)", _imex_euler),
        Scheme("sbdf2", 2, "imex", _ARW, "2nd-order semi-implicit BDF: extrapolated drift, BDF2 diffusion", _sbdf2),
        Scheme("cnab2", 2, "imex", _ARW, "Crank-Nicolson diffusion, Adams-Bashforth 2 drift", _cnab2),
        Scheme("implicit-euler", 1, "implicit", "L. Euler (1768); any numerical ODE text, e.g. Hairer & Wanner, Solving ODEs II", "backward Euler on the whole generator (L-stable)", _implicit_euler),
        Scheme("crank-nicolson", 2, "implicit", "J. Crank, P. Nicolson, Proc. Camb. Phil. Soc. 43 (1947) 50-67", "trapezoidal rule on the whole generator (A-stable)", _crank_nicolson),
        Scheme("bdf2", 2, "implicit", "C. W. Gear, Numerical Initial Value Problems in ODEs (1971)", "2-step backward differentiation on the whole generator (L-stable)", _bdf2),
    )
}


def get_scheme(name: str) -> Scheme:
    """The scheme called ``name``; an unknown name fails with the list of valid ones."""
    try:
        return SCHEMES[name]
    except (KeyError, TypeError):
        raise InvalidParameterError(
            f"unknown time-stepping scheme {name!r}; valid schemes: {', '.join(sorted(SCHEMES))} (or 'exponential')"
        ) from None
