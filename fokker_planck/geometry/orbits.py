"""The phase spaces the systems move on, as objects (docs/maths.md §1, §7, §14).

Each system's model has an ``orbit``; everything that depends on the phase space (state
shape, invariants to keep, uniform starts, spectral basis, quadrature, names of the
coordinates, sphere coordinates for figures) asks it, never the model's class.

=================  ===========================  =========  =============================
kind               the orbit                    state      spectral basis
=================  ===========================  =========  =============================
``sphere``         S²_c = {|Π| = c} ⊂ so(3)*    (..., 3)   SphereBasis (Y_lm)
``sphere-pair``    S²_{r₊} × S²_{r₋} ⊂ so(4)*   (..., 6)   ProductBasis (Y_lm ⊗ Y_l'm')
``heavy-top``      {|Γ| = 1, Π·Γ = k} ≅ T*S²    (..., 6)   none (not compact: sampler only)
=================  ===========================  =========  =============================

Densities are normalised against the orbit's area measure (dA on a sphere, dA₊ dA₋ on
the pair; :mod:`fokker_planck.conventions`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fokker_planck.errors import InvalidParameterError, InvalidTypeError

__all__ = ["Orbit", "Sphere", "SpherePair", "HeavyTopOrbit", "ORBIT_RTOL"]

#: relative distance from the orbit accepted for given states
ORBIT_RTOL = 1e-10


def _uniform_directions(rng: np.random.Generator, n: int) -> np.ndarray:
    x = rng.standard_normal((n, 3))
    return x / np.linalg.norm(x, axis=1, keepdims=True)


class Orbit:
    """What every orbit provides (the subclasses below are its kinds).

    ``kind``: the name in the table above; ``state_dim``: the length of a state;
    ``spectral``: whether it has a spectral basis; ``coordinate_names``: the names of the
    state's components (observables ``mean_<name>``); ``invariant_names``: the conserved
    quantities the dynamics keep (:meth:`invariants`).
    """

    kind: str
    state_dim: int
    spectral: bool
    coordinate_names: tuple[str, ...]
    invariant_names: tuple[str, ...]

    def invariants(self, X: np.ndarray) -> np.ndarray:
        """The conserved quantities at states X (..., state_dim) -> (..., len(invariant_names))."""
        raise NotImplementedError

    def invariant_values(self) -> tuple[float, ...] | None:
        """The invariants' values on this orbit (None when the orbit is fixed by the start)."""
        raise NotImplementedError

    def uniform(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """n states from the orbit's uniform start (n, state_dim)."""
        raise NotImplementedError

    def check_states(self, X, n: int) -> np.ndarray:
        """X as a float array (n, state_dim) of finite states on the orbit, else a clear error."""
        X = np.asarray(X, dtype=float)
        if X.shape != (n, self.state_dim):
            raise InvalidTypeError(f"initial states must have shape ({n}, {self.state_dim}), got {X.shape}")
        if not np.all(np.isfinite(X)):
            bad = np.argwhere(~np.isfinite(X))[0][0]
            raise InvalidParameterError(f"initial state {bad} is not finite: {X[bad].tolist()}")
        want = self.invariant_values()
        if want is not None:
            got = self.invariants(X)
            for k, (name, w) in enumerate(zip(self.invariant_names, want)):
                off = np.abs(got[:, k] - w) > ORBIT_RTOL * w
                if np.any(off):
                    i = int(np.argmax(off))
                    raise InvalidParameterError(
                        f"initial state {i} has {name} = {got[i, k]!r}, off the orbit {name} = {w} (relative tolerance {ORBIT_RTOL:g})"
                    )
        return X

    def basis(self, *, lmax: int, extra_degree: int = 2):
        """The spectral basis of degree ≤ lmax (InvalidParameterError where there is none)."""
        raise InvalidParameterError(f"the {self.kind} orbit has no spectral basis: the Fokker–Planck solver does not apply (sample it instead)")

    def sphere_coordinates(self, X: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """(colatitude, longitude) of states X (..., state_dim) on each sphere factor, for figures."""
        raise NotImplementedError

    def describe(self) -> dict:
        raise NotImplementedError


def _angles(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r = np.linalg.norm(P, axis=-1)
    theta = np.arccos(np.clip(P[..., 2] / np.where(r > 0, r, 1.0), -1.0, 1.0))
    phi = np.mod(np.arctan2(P[..., 1], P[..., 0]), 2 * np.pi)
    return theta, phi


@dataclass(frozen=True)
class Sphere(Orbit):
    """The coadjoint sphere S²_c of so(3): |Π| = c (``radius``); the Casimir is ½c²."""

    radius: float = 1.0

    kind = "sphere"
    state_dim = 3
    spectral = True
    coordinate_names = ("Pi_1", "Pi_2", "Pi_3")
    invariant_names = ("|Pi|",)

    @property
    def area(self) -> float:
        """4πc²."""
        return 4 * math.pi * self.radius**2

    def invariants(self, X):
        return np.linalg.norm(np.asarray(X, dtype=float), axis=-1)[..., None]

    def invariant_values(self):
        return (self.radius,)

    def uniform(self, rng, n):
        x = rng.standard_normal((n, 3))
        return self.radius * x / np.linalg.norm(x, axis=1, keepdims=True)

    def basis(self, *, lmax: int, extra_degree: int = 2):
        from fokker_planck.geometry.harmonics import SphereBasis

        return SphereBasis(lmax=lmax, radius=self.radius, extra_degree=extra_degree)

    def quadrature(self, *, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Gauss–Legendre × trapezoid rule: points (2n², 3), area weights; exact to degree 2n - 1."""
        from fokker_planck.geometry.quadrature import sphere_quadrature

        return sphere_quadrature(n=n, radius=self.radius)

    def sphere_coordinates(self, X):
        return [_angles(np.asarray(X, dtype=float))]

    def describe(self) -> dict:
        return {"kind": self.kind, "radius": self.radius}


@dataclass(frozen=True)
class SpherePair(Orbit):
    """The coadjoint orbit S²_{r₊} × S²_{r₋} of so(4)* ≅ so(3) ⊕ so(3), states (Π₊, Π₋)."""

    radii: tuple[float, float] = (1.0, 1.0)

    kind = "sphere-pair"
    state_dim = 6
    spectral = True
    coordinate_names = ("Pi_plus_1", "Pi_plus_2", "Pi_plus_3", "Pi_minus_1", "Pi_minus_2", "Pi_minus_3")
    invariant_names = ("|Pi_plus|", "|Pi_minus|")

    @property
    def area(self) -> float:
        """(4π)² r₊² r₋²."""
        return (4 * math.pi) ** 2 * self.radii[0] ** 2 * self.radii[1] ** 2

    def invariants(self, X):
        X = np.asarray(X, dtype=float)
        return np.stack([np.linalg.norm(X[..., :3], axis=-1), np.linalg.norm(X[..., 3:], axis=-1)], axis=-1)

    def invariant_values(self):
        return tuple(self.radii)

    def uniform(self, rng, n):
        # one draw of 6 normals per state, in state order (a stream's states do not depend on n's split)
        x = rng.standard_normal((n, 6))
        p, m = x[:, :3], x[:, 3:]
        return np.concatenate([self.radii[0] * p / np.linalg.norm(p, axis=1, keepdims=True),
                               self.radii[1] * m / np.linalg.norm(m, axis=1, keepdims=True)], axis=1)

    def basis(self, *, lmax: int, extra_degree: int = 2):
        from fokker_planck.geometry.product_harmonics import ProductBasis

        return ProductBasis(lmax=lmax, radii=self.radii)

    def quadrature(self, *, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The product of two sphere rules: points (4n⁴, 6), weights (4n⁴,) summing to the area."""
        from fokker_planck.geometry.quadrature import sphere_quadrature

        p1, w1 = sphere_quadrature(n=n, radius=self.radii[0])
        p2, w2 = sphere_quadrature(n=n, radius=self.radii[1])
        pts = np.concatenate([np.repeat(p1, len(p2), axis=0), np.tile(p2, (len(p1), 1))], axis=1)
        return pts, np.outer(w1, w2).ravel()

    def sphere_coordinates(self, X):
        X = np.asarray(X, dtype=float)
        return [_angles(X[..., :3]), _angles(X[..., 3:])]

    def describe(self) -> dict:
        return {"kind": self.kind, "radii": list(self.radii)}


@dataclass(frozen=True)
class HeavyTopOrbit(Orbit):
    """The heavy top's phase space in (Π, Γ) ∈ R⁶, Casimirs |Γ|² and Π·Γ (fixed by the start;
    the uniform start is Γ uniform on the unit sphere and Π = Γ, so |Γ|² = Π·Γ = 1)."""

    kind = "heavy-top"
    state_dim = 6
    spectral = False
    coordinate_names = ("Pi_1", "Pi_2", "Pi_3", "Gamma_1", "Gamma_2", "Gamma_3")
    invariant_names = ("|Gamma|^2", "Pi.Gamma")

    def invariants(self, X):
        X = np.asarray(X, dtype=float)
        P, G = X[..., :3], X[..., 3:]
        return np.stack([np.sum(G * G, axis=-1), np.sum(P * G, axis=-1)], axis=-1)

    def invariant_values(self):
        return None

    def uniform(self, rng, n):
        G = _uniform_directions(rng, n)
        return np.concatenate([G, G], axis=1)

    def sphere_coordinates(self, X):
        return [_angles(np.asarray(X, dtype=float)[..., 3:])]

    def describe(self) -> dict:
        return {"kind": self.kind}
