"""The standard observables of a sampled state, one set per orbit kind (docs/maths.md §11).

:class:`StateObservables` turns states X (n, d) into the features (n, F) whose time averages
``fokker-planck sample`` reports: the state's coordinates (named by the orbit:
``Pi_1..3`` on S²_c, ``Pi_plus_1..3, Pi_minus_1..3`` on S² × S², ``Pi_1..3, Gamma_1..3`` for
the heavy top), the energy h, and on S² × S² the correlation n₊·n₋ of the two unit vectors.
It is a plain picklable object (no closures), so worker processes can use it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["StateObservables"]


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
