"""A periodic drive: a time-periodic field added to h, for the driven kernels (docs/maths.md §15.6)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fokker_planck.checks import finite_array, real
from fokker_planck.errors import InvalidParameterError

__all__ = ["PeriodicDrive"]


# -- a periodic drive -------------------------------------------------------------------
@dataclass(frozen=True)
class PeriodicDrive:
    """A periodic linear term of h (so(3) models): h(Π, t) = h₀(Π) + (cos(ωt) b_c + sin(ωt) b_s)·Π.

    ``cos`` b_c and ``sin`` b_s (3,) in the units of ∇h (model units), ``frequency`` ω > 0 in
    1/(model time).  A field along one axis is b_s = 0; a rotating field has b_c ⟂ b_s of equal
    norms.  Keyword-only; :meth:`from_magnet` builds it from a magnet's AC field in SI units.
    """

    cos: np.ndarray
    sin: np.ndarray
    frequency: float

    def __init__(self, *, cos, sin=(0.0, 0.0, 0.0), frequency) -> None:
        c = np.array(finite_array("drive cos vector b_c", cos, (3,)), dtype=float)
        s = np.array(finite_array("drive sin vector b_s", sin, (3,)), dtype=float)
        c.setflags(write=False)
        s.setflags(write=False)
        object.__setattr__(self, "cos", c)
        object.__setattr__(self, "sin", s)
        object.__setattr__(self, "frequency", real("drive frequency omega (model units)", frequency, minimum=0.0, strict=True))

    @property
    def period(self) -> float:
        """2π/ω (model time)."""
        return 2.0 * math.pi / self.frequency

    @property
    def field_bound(self) -> float:
        """max_t |cos(ωt) b_c + sin(ωt) b_s| ≤ (|b_c|² + |b_s|²)^½ (Cauchy–Schwarz), the bound the step check uses."""
        return float(math.hypot(float(np.linalg.norm(self.cos)), float(np.linalg.norm(self.sin))))

    def field(self, t) -> np.ndarray:
        """The added linear term b(t) - b₀, shape (..., 3) for times t (...)."""
        t = np.asarray(t, dtype=float)[..., None]
        return np.cos(self.frequency * t) * self.cos + np.sin(self.frequency * t) * self.sin

    @classmethod
    def from_magnet(cls, mapping, *, amplitude: float, frequency: float, direction, direction2=None) -> "PeriodicDrive":
        """The drive of B₁(t) = B₁ (e₁ cos ωt + e₂ sin ωt) [T] on a magnet's model (``mapping`` a
        :class:`~fokker_planck.magnets.MagnetModel`, its static field B₀ already in h).

        h is linear in B: b = -κμB/c (κ = 1/energy_unit, μ the moment, c the model's radius), so
        b_c = -κμB₁e₁/c, b_s = -κμB₁e₂/c (zero without ``direction2``: a linearly polarised field);
        ω = ``frequency`` [rad/s] × time_unit.  e₁, e₂ are normalised; e₂ ⟂ e₁ gives a rotating field."""
        B1 = real("AC amplitude B1 [T]", amplitude, minimum=0.0)
        w = real("AC angular frequency omega [rad/s]", frequency, minimum=0.0, strict=True)
        scale = -mapping.magnet.moment * B1 / (mapping.energy_unit * mapping.model.radius)

        def unit(name, v):
            u = finite_array(name, v, (3,))
            n = float(np.linalg.norm(u))
            if n == 0:
                raise InvalidParameterError(f"{name} must be a non-zero 3-vector, got {u.tolist()}")
            return u / n

        e1 = unit("AC direction", direction)
        e2 = np.zeros(3) if direction2 is None else unit("AC second direction", direction2)
        return cls(cos=scale * e1, sin=scale * e2, frequency=w * mapping.time_unit)

    def describe(self) -> dict:
        return {"cos": self.cos.tolist(), "sin": self.sin.tolist(), "frequency": self.frequency, "period": self.period}
