"""Accumulators of a run: time averages of observables and their harmonics, with CLT errors across paths."""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from fokker_planck.checks import integer, real

__all__ = ["TimeAverage", "HarmonicAverage"]


# -- accumulators -------------------------------------------------------------------------
class TimeAverage:
    """Per-particle time averages of features f(state) (n, F) over t ∈ [t_start, t_end].

    After the run: ``mean`` (F,) over particles of the time averages; ``cov`` (F, F) the
    covariance of that mean (the spread of the independent particles' averages / N, so the
    autocorrelation along each path is accounted for); ``effective_sample_size`` (F,) the
    number of independent draws the estimate is worth, Var(one draw) / Var(mean).
    ``first_time``, ``last_time`` and ``observations``: the window actually averaged over (the
    first and last recorded times at or after ``t_start``) and the states per path in it (None,
    None, 0 before any).
    """

    def __init__(self, features: Callable[[np.ndarray], np.ndarray], *, t_start: float = 0.0, name: str = "time-average") -> None:
        self.features = features
        self.t_start = float(t_start)
        self.name = name
        self._sum = None
        self._outer = None
        self._inst_sum = None
        self._inst_sq = None
        self._n_particles = 0
        self._n_obs = 0
        self._chunk_sum = None
        self._chunk_count = 0
        self.first_time: float | None = None
        self.last_time: float | None = None
        self.observations = 0

    def start_chunk(self, n: int) -> None:
        self._chunk_sum = None
        self._chunk_count = 0

    def observe(self, states: np.ndarray, t: float) -> None:
        if t < self.t_start - 1e-12:
            return
        self._add(np.asarray(self.features(states), dtype=float), t)

    def _add(self, f: np.ndarray, t: float) -> None:
        if self.first_time is None or t < self.first_time:  # every path is recorded at the same times
            self.first_time = float(t)
        if self.last_time is None or t > self.last_time:
            self.last_time, self.observations = float(t), self._chunk_count + 1
        if f.ndim == 1:
            f = f[:, None]
        self._chunk_sum = f.copy() if self._chunk_sum is None else self._chunk_sum + f
        self._chunk_count += 1
        s, q = f.sum(axis=0), (f * f).sum(axis=0)
        self._inst_sum = s if self._inst_sum is None else self._inst_sum + s
        self._inst_sq = q if self._inst_sq is None else self._inst_sq + q
        self._n_obs += f.shape[0]

    def end_chunk(self) -> None:
        if self._chunk_sum is None:
            return
        a = self._chunk_sum / self._chunk_count
        self._sum = a.sum(axis=0) if self._sum is None else self._sum + a.sum(axis=0)
        o = a.T @ a
        self._outer = o if self._outer is None else self._outer + o
        self._n_particles += a.shape[0]

    def merge(self, other: "TimeAverage") -> None:
        for name in ("_sum", "_outer", "_inst_sum", "_inst_sq"):
            mine, theirs = getattr(self, name), getattr(other, name)
            if theirs is not None:
                setattr(self, name, theirs.copy() if mine is None else mine + theirs)
        self._n_particles += other._n_particles
        self._n_obs += other._n_obs
        if self.first_time is None:
            self.first_time, self.last_time, self.observations = other.first_time, other.last_time, other.observations

    @property
    def particles(self) -> int:
        return self._n_particles

    @property
    def mean(self) -> np.ndarray:
        return self._sum / self._n_particles

    @property
    def cov(self) -> np.ndarray:
        n = self._n_particles
        m = self.mean
        return (self._outer / n - np.outer(m, m)) * n / (n - 1) / n

    @property
    def effective_sample_size(self) -> np.ndarray:
        """Var of one instantaneous draw / Var of the time-averaged mean."""
        inst_mean = self._inst_sum / self._n_obs
        inst_var = self._inst_sq / self._n_obs - inst_mean**2
        return inst_var / np.maximum(np.diag(self.cov), 1e-300)


class HarmonicAverage(TimeAverage):
    """Per-particle Fourier coefficients of features f(state) (n, F) over a window of whole periods.

    Observed at t ∈ (t_start, t_end] (t_start excluded: with records at equal spacings that divide
    the period, over whole periods, the discrete sums are exact Fourier sums up to aliasing from
    harmonics beyond records/period - K).  The averaged features are, in this order (F(2K + 1),),
    f, then for k = 1..K: 2 cos(kωt) f and 2 sin(kωt) f; so for ⟨f⟩(t) = Σ_k f_k e^{ikωt}
    (f_{-k} = f̄_k) their means are f₀, 2 Re f_k, -2 Im f_k.  :meth:`harmonics` gives the complex
    f_k (K + 1, F); ``mean`` and ``cov`` (the CLT covariance across particles) those real features.
    """

    def __init__(self, features: Callable[[np.ndarray], np.ndarray], *, frequency: float, harmonics: int = 1, t_start: float = 0.0,
                 name: str = "harmonics") -> None:
        super().__init__(features, t_start=t_start, name=name)
        self.frequency = real("frequency", frequency, minimum=0.0, strict=True)
        self.harmonic_count = integer("harmonics", harmonics, minimum=1)

    def observe(self, states: np.ndarray, t: float) -> None:
        if t <= self.t_start + 1e-12 * max(1.0, abs(self.t_start)):
            return
        f = np.asarray(self.features(states), dtype=float)
        if f.ndim == 1:
            f = f[:, None]
        parts = [f]
        for k in range(1, self.harmonic_count + 1):
            parts += [2.0 * math.cos(k * self.frequency * t) * f, 2.0 * math.sin(k * self.frequency * t) * f]
        self._add(np.concatenate(parts, axis=1), t)

    def harmonics(self) -> np.ndarray:
        """f_k = (C_k - i S_k)/2 (k ≥ 1) and f₀, complex (K + 1, F), from the means C_k, S_k of 2cos·f, 2sin·f."""
        m = self.mean
        F = m.size // (2 * self.harmonic_count + 1)
        out = np.zeros((self.harmonic_count + 1, F), complex)
        out[0] = m[:F]
        for k in range(1, self.harmonic_count + 1):
            C, S = m[(2 * k - 1) * F:2 * k * F], m[2 * k * F:(2 * k + 1) * F]
            out[k] = 0.5 * (C - 1j * S)
        return out
