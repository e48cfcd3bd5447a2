"""The tensor spectral basis of the orbit S²_{r₊} × S²_{r₋} (the SO(4) rigid body's phase space).

Coefficients
    A density on the product of spheres is stored as the real vector ``x`` of length n²,
    n = (lmax + 1)², in C order with the sphere S²_{r₊} outer:

        P(Π₊, Π₋) = Σ_{k₊, k₋} x[k₊ n + k₋] B_{k₊}(Π₊/r₊) B_{k₋}(Π₋/r₋),

    with B_k the real orthonormal harmonics of :mod:`fokker_planck.conventions` (the layout of
    :class:`~fokker_planck.geometry.harmonics.SphereBasis` on each factor).  ``X = x.reshape(n, n)`` is the
    matrix X[k₊, k₋]; an operator A ⊗ B (A on the first sphere, B on the second) acts as
    X ↦ A X Bᵀ.
Measure and normalisation
    Densities are normalised against the product area element dA₊ dA₋ (dA± = r±² dΩ±):
    ∫ P dA₊ dA₋ = 4π r₊² r₋² x₀ (B₀ = 1/√(4π) on each sphere), so the uniform density
    1/(16π² r₊² r₋²) has x₀ = 1/(4π r₊² r₋²).  ‖P‖²_{L²(dA₊dA₋)} = r₊² r₋² ‖x‖² (Parseval).
Marginals
    ∫ P dA₋ = Σ_{k₊} (r₋² √(4π) X[k₊, 0]) B_{k₊}(Π₊/r₊): the marginal on S²_{r₊} has the
    SphereBasis coefficients r₋² √(4π) X[:, 0] (likewise r₊² √(4π) X[0, :] on S²_{r₋}).
Grid
    The product of the two spheres' Gauss grids (:class:`SphereBasis` grids, shape
    (nlat, nphi) each); values on it have shape (nlat, nphi, nlat, nphi) and are B₊ X B₋ᵀ with
    B± the harmonics at the nodes of each sphere.
"""

from __future__ import annotations

import math
from functools import cached_property

import numpy as np

from fokker_planck.checks import finite_array, float_array, integer, real
from fokker_planck.geometry.harmonics import SphereBasis, real_harmonics
from fokker_planck.errors import InvalidParameterError, InvalidTypeError
from fokker_planck.geometry.resolution import TAIL_DEGREES

__all__ = ["ProductBasis"]


class ProductBasis:
    """Tensor basis B_{k₊}(Π₊/r₊) B_{k₋}(Π₋/r₋) of degree ≤ ``lmax`` on each sphere (module docstring).

    Parameters (keyword-only): ``lmax`` (≥ 2) the degree on each sphere; ``radii`` = (r₊, r₋) > 0;
    ``extra_degree`` the dealiasing degree of each sphere's grid (:class:`SphereBasis`).
    """

    def __init__(self, *, lmax: int, radii=(1.0, 1.0), extra_degree: int = 0) -> None:
        self.lmax = integer("lmax", lmax, minimum=2)
        r = finite_array("radii (r_plus, r_minus)", radii, (2,))
        self.radii = (real("r_plus", float(r[0]), minimum=0.0, strict=True), real("r_minus", float(r[1]), minimum=0.0, strict=True))
        self.spheres = tuple(SphereBasis(lmax=self.lmax, radius=c, extra_degree=extra_degree) for c in self.radii)
        self.n = self.spheres[0].size
        self.size = self.n * self.n
        #: degree of every per-sphere index, shape (n,)
        self.l = self.spheres[0].l

    # -- layout --------------------------------------------------------------------
    def check_coefficients(self, x, *, name: str = "coefficients") -> np.ndarray:
        x = float_array(name, x)
        if x.shape != (self.size,):
            raise InvalidTypeError(f"{name} must have shape ({self.size},) for lmax={self.lmax}, got {x.shape}")
        return x

    def matrix_form(self, x) -> np.ndarray:
        """X[k₊, k₋] (n, n), a view of x (size,)."""
        return self.check_coefficients(x).reshape(self.n, self.n)

    def index(self, plus: tuple, minus: tuple) -> int:
        """Position of B_{(l,m,part)₊} ⊗ B_{(l,m,part)₋} in ``x``."""
        return self.spheres[0].index(*plus) * self.n + self.spheres[1].index(*minus)

    # -- integrals -------------------------------------------------------------------
    def mass(self, x) -> float:
        """∫ P dA₊ dA₋ = 4π r₊² r₋² x₀."""
        return 4.0 * math.pi * (self.radii[0] * self.radii[1]) ** 2 * float(self.check_coefficients(x)[0])

    def l2_norm(self, x) -> float:
        """(∫ P² dA₊ dA₋)^{1/2} = r₊ r₋ ‖x‖."""
        return self.radii[0] * self.radii[1] * float(np.linalg.norm(self.check_coefficients(x)))

    def constant(self, value: float) -> np.ndarray:
        """Coefficients of the constant function ``value`` (x₀ = 4π value)."""
        x = np.zeros(self.size)
        x[0] = 4.0 * math.pi * real("value", value)
        return x

    def uniform(self) -> np.ndarray:
        """The uniform density 1/(16π² r₊² r₋²) (mass 1)."""
        return self.constant(1.0 / (16.0 * math.pi**2 * (self.radii[0] * self.radii[1]) ** 2))

    def marginals(self, x) -> tuple[np.ndarray, np.ndarray]:
        """The SphereBasis coefficients (n,) of ∫ P dA₋ on S²_{r₊} and of ∫ P dA₊ on S²_{r₋}."""
        X = self.matrix_form(x)
        s = math.sqrt(4.0 * math.pi)
        return self.radii[1] ** 2 * s * X[:, 0].copy(), self.radii[0] ** 2 * s * X[0, :].copy()

    # -- grids and points ----------------------------------------------------------------
    @cached_property
    def grid_harmonics(self) -> tuple[np.ndarray, np.ndarray]:
        """B± at the Gauss nodes of each sphere, shape (nlat·nphi, n) each."""
        return tuple(real_harmonics(lmax=self.lmax, points=b.unit_points.reshape(-1, 3)) for b in self.spheres)

    @property
    def grid_shape(self) -> tuple[int, int, int, int]:
        b0, b1 = self.spheres
        return (b0.nlat, b0.nphi, b1.nlat, b1.nphi)

    def grid_values(self, x) -> np.ndarray:
        """P on the product grid, shape (nlat₊, nphi₊, nlat₋, nphi₋) (module docstring)."""
        Bp, Bm = self.grid_harmonics
        return (Bp @ self.matrix_form(x) @ Bm.T).reshape(self.grid_shape)

    def grid_points(self) -> tuple[np.ndarray, np.ndarray]:
        """(Π₊ nodes (nlat₊, nphi₊, 3), Π₋ nodes (nlat₋, nphi₋, 3)) of the product grid."""
        return self.spheres[0].points, self.spheres[1].points

    def grid_weights(self) -> tuple[np.ndarray, np.ndarray]:
        """Area weights of each sphere's grid (nlat, nphi) (product: the outer product, summing to 16π² r₊² r₋²)."""
        return self.spheres[0].weights, self.spheres[1].weights

    def project(self, f) -> np.ndarray:
        """Coefficients (size,) of ∫∫ f B B dΩ₊ dΩ₋ for f given on the product grid
        (nlat₊, nphi₊, nlat₋, nphi₋): the L² projection, exact when f times any basis function
        is integrated exactly by the grids (raise ``extra_degree`` for a non-polynomial f)."""
        f = np.asarray(f, dtype=float)
        if f.shape != self.grid_shape:
            raise InvalidTypeError(f"grid values must have shape {self.grid_shape}, got {f.shape}")
        (wp, wm), (Bp, Bm) = self.grid_weights(), self.grid_harmonics
        wp = wp.ravel() / self.radii[0] ** 2  # unit-sphere weights
        wm = wm.ravel() / self.radii[1] ** 2
        F = f.reshape(wp.size, wm.size)
        return ((Bp * wp[:, None]).T @ F @ (Bm * wm[:, None])).ravel()

    def project_function(self, density, *, chunk: int = 64) -> np.ndarray:
        """Coefficients of a callable density of states Y = (Π₊, Π₋) (..., 6) -> (...), by :meth:`project`
        (evaluated in blocks of ``chunk`` nodes of the first sphere, to bound the memory)."""
        Pp, Pm = self.grid_points()
        Pp, Pm = Pp.reshape(-1, 3), Pm.reshape(-1, 3)
        (wp, wm), (Bp, Bm) = self.grid_weights(), self.grid_harmonics
        wp = wp.ravel() / self.radii[0] ** 2
        Bmw = Bm * (wm.ravel() / self.radii[1] ** 2)[:, None]
        X = np.zeros((self.n, self.n))
        for i in range(0, Pp.shape[0], chunk):
            Y = np.concatenate(np.broadcast_arrays(Pp[i : i + chunk, None, :], Pm[None, :, :]), axis=-1)
            F = np.asarray(density(Y), dtype=float).reshape(Y.shape[0], Pm.shape[0])
            X += (Bp[i : i + chunk] * wp[i : i + chunk, None]).T @ (F @ Bmw)
        return X.ravel()

    def evaluate(self, x, points) -> np.ndarray:
        """P at states Y = (Π₊, Π₋), shape (N, 6) -> (N,) (direct summation, any radii of the points)."""
        Y = finite_array("points (Pi_plus, Pi_minus)", points)
        if Y.ndim != 2 or Y.shape[1] != 6:
            raise InvalidTypeError(f"points must have shape (N, 6), got {Y.shape}")
        Bp = real_harmonics(lmax=self.lmax, points=Y[:, :3])
        Bm = real_harmonics(lmax=self.lmax, points=Y[:, 3:])
        return np.einsum("ij,jk,ik->i", Bp, self.matrix_form(x), Bm)

    # -- resolution ------------------------------------------------------------------------
    def degree_norms(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(‖x_{l₊}‖, ‖x_{l₋}‖), shape (lmax + 1,) each: the norm of the coefficients of degree l on one
        sphere and any degree on the other."""
        X2 = self.matrix_form(x) ** 2
        L = self.lmax
        return (np.sqrt(np.bincount(self.l, weights=X2.sum(axis=1), minlength=L + 1)),
                np.sqrt(np.bincount(self.l, weights=X2.sum(axis=0), minlength=L + 1)))

    def tails(self, x) -> tuple[float, float]:
        """Spectral tails per sphere: the share of ‖x‖ in the top TAIL_DEGREES degrees of that sphere
        (:mod:`fokker_planck.geometry.resolution`); 0 for x = 0."""
        out = []
        for d in self.degree_norms(x):
            total = float(np.sqrt(np.sum(d**2)))
            out.append(0.0 if total == 0 else float(np.sqrt(np.sum(d[-TAIL_DEGREES:] ** 2)) / total))
        return out[0], out[1]

    def restriction(self, lmax: int) -> np.ndarray:
        """Indices (into this basis's x) of the product basis of degree ≤ ``lmax`` per sphere, in its order."""
        lmax = integer("lmax", lmax, minimum=2)
        if lmax > self.lmax:
            raise InvalidParameterError(f"cannot restrict degree {self.lmax} to a higher degree {lmax}")
        from fokker_planck.geometry.harmonics import SpectralLayout

        idx = SpectralLayout(self.lmax).restriction(lmax)
        return (idx[:, None] * self.n + idx[None, :]).ravel()

    def describe(self) -> dict:
        b = self.spheres[0]
        return {"lmax": self.lmax, "radii": list(self.radii), "unknowns": self.size, "grid_per_sphere": [b.nlat, b.nphi]}
