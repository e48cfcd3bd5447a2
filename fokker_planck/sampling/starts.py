"""Initial distributions of the sampler: uniform on the orbit, von Mises–Fisher."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from fokker_planck.checks import finite_array, real
from fokker_planck.errors import InvalidParameterError
from fokker_planck.geometry.orbits import Sphere

__all__ = ["uniform_on_sphere", "von_mises_fisher_sample", "VonMisesFisherInitial"]


# -- initial distributions ----------------------------------------------------------------
def uniform_on_sphere(rng: np.random.Generator, n: int, radius: float = 1.0) -> np.ndarray:
    """n points uniform on the sphere of the given radius, shape (n, 3) (the orbit's uniform start)."""
    return Sphere(radius).uniform(rng, n)


def von_mises_fisher_sample(rng: np.random.Generator, n: int, *, mean, kappa: float, radius: float = 1.0) -> np.ndarray:
    """Exact samples of the von Mises–Fisher law on S²_c, shape (n, 3).

    Inverse CDF of w = μ·n: 1 - w = -log(1 + (1 - u)(e^{-2κ} - 1))/κ, u uniform on [0, 1),
    written with log1p/expm1 and for 1 - w (not w) so that it stays exact for κ → 0
    (1 - w → 2(1 - u)) and for huge κ (1 - w ~ 1/κ; e^{-2κ} underflows, and the argument 0
    at u = 0 is the end point w = -1).
    """
    mu = finite_array("mean", mean, (3,))
    scale = float(np.max(np.abs(mu)))  # a direction: scaled first, so that neither 1e300 nor 1e-320 over- or underflows
    if scale == 0:
        raise InvalidParameterError(f"mean must be a finite non-zero 3-vector, got {mu.tolist()}")
    mu = mu / scale
    mu = mu / float(np.linalg.norm(mu))
    kappa = real("kappa", kappa, minimum=0.0)
    u = rng.random(n)
    if kappa == 0:
        w = 2 * u - 1
        t = 1.0 - w
    else:
        x = (1.0 - u) * math.expm1(-2.0 * kappa)  # in [e^{-2κ} - 1, 0]
        with np.errstate(divide="ignore"):
            t = np.where(x > -1.0, np.minimum(2.0, -np.log1p(x) / kappa), 2.0)  # 1 - w
        w = 1.0 - t
    phi = 2 * np.pi * rng.random(n)
    s = np.sqrt(np.maximum(0.0, t * (2.0 - t)))
    # orthonormal frame (e1, e2, mu)
    a = np.array([1.0, 0.0, 0.0]) if abs(mu[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(mu, a)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(mu, e1)
    return radius * (np.outer(s * np.cos(phi), e1) + np.outer(s * np.sin(phi), e2) + np.outer(w, mu))


@dataclass(frozen=True)
class VonMisesFisherInitial:
    """A picklable initial law for :func:`sample`: von Mises–Fisher on S²_c (``f(rng, n) -> (n, 3)``)."""

    mean: Sequence[float]
    kappa: float
    radius: float = 1.0

    def __call__(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return von_mises_fisher_sample(rng, n, mean=self.mean, kappa=self.kappa, radius=self.radius)
