"""The standard observables of a sampled state, one set per orbit kind (docs/maths.md §11).

:class:`StateObservables` turns states X (n, d) into the features (n, F) whose time averages
``fokker-planck sample`` reports: the state's coordinates (named by the orbit:
``Pi_1..3`` on S²_c, ``Pi_plus_1..3, Pi_minus_1..3`` on S² × S², ``Pi_1..3, Gamma_1..3`` for
the heavy top), the energy h, and on S² × S² the correlation n₊·n₋ of the two unit vectors.
It is a plain picklable object (no closures), so worker processes can use it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["StateObservables", "ProductHarmonicFeatures"]


class StateObservables:
    """Features of states for time averages; ``names`` lists them in column order."""

    def __init__(self, system) -> None:
        self.system = system
        orbit = system.orbit
        self.names = tuple(orbit.coordinate_names) + ("energy",) + (("n_plus.n_minus",) if orbit.kind == "sphere-pair" else ())

    def __call__(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        cols = [X, self.system.energy(X)[:, None]]
        if self.system.orbit.kind == "sphere-pair":
            r = self.system.orbit.radii
            cols.append((np.sum(X[:, :3] * X[:, 3:], axis=1) / (r[0] * r[1]))[:, None])
        return np.concatenate(cols, axis=1)

    def __reduce__(self):
        return (StateObservables, (self.system,))


class ProductHarmonicFeatures:
    """The products B_k(n₊) B_k'(n₋) of real spherical harmonics of degree ≤ ``degree`` on each
    sphere, (k, k') ≠ (0, 0), for states (n, 6) on S²_{r₊} × S²_{r₋}: shape (n, ((degree+1)²)² - 1).

    Under a density with product-basis coefficients X (n × n matrix form), their expectations
    are exactly r₊² r₋² X[k, k'] (orthonormality), which is how the sampler is compared with the
    solver (:mod:`fokker_planck.validation`).  Picklable.
    """

    def __init__(self, *, degree: int, radii) -> None:
        self.degree = int(degree)
        self.radii = (float(radii[0]), float(radii[1]))

    @property
    def size(self) -> int:
        return ((self.degree + 1) ** 2) ** 2 - 1

    def __call__(self, X: np.ndarray) -> np.ndarray:
        from fokker_planck.geometry.harmonics import real_harmonics

        X = np.asarray(X, dtype=float)
        Bp = real_harmonics(lmax=self.degree, points=X[:, :3] / self.radii[0])
        Bm = real_harmonics(lmax=self.degree, points=X[:, 3:] / self.radii[1])
        return (Bp[:, :, None] * Bm[:, None, :]).reshape(X.shape[0], -1)[:, 1:]

    def expectations(self, matrix_form: np.ndarray) -> np.ndarray:
        """E[features] under the density with coefficient matrix (n, n) of any degree ≥ ``degree``."""
        from fokker_planck.geometry.harmonics import SpectralLayout

        X = np.asarray(matrix_form)
        lmax = int(round(np.sqrt(X.shape[0]))) - 1
        idx = SpectralLayout(lmax).restriction(self.degree)  # degree ≤ D, in the order of real_harmonics(lmax=D)
        return (self.radii[0] ** 2 * self.radii[1] ** 2 * X[np.ix_(idx, idx)]).ravel()[1:]
