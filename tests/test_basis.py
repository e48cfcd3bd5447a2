"""The spherical-harmonic basis: transforms, conventions, and the analytic spectral operators."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp

import fokker_planck as fp
from fokker_planck.geometry.harmonics import SpectralLayout
from fokker_planck.spectral.sphere.operator import coordinate_multipliers, rotation_generators

ROUND_OFF = 1e-13


@pytest.mark.parametrize("lmax", [2, 7, 31, 64])
def test_transform_round_trip(lmax, rng):
    b = fp.SphereBasis(lmax=lmax, radius=1.7)
    x = rng.standard_normal(b.size)
    assert np.max(np.abs(b.analysis(b.synthesis(x)) - x)) < ROUND_OFF * max(1, lmax)
    assert b.nlat >= 32 and b.weights.shape == (b.nlat, b.nphi)
    assert abs(b.weights.sum() - 4 * math.pi * 1.7**2) < ROUND_OFF * 40


def test_layout_matches_shtns():
    b = fp.SphereBasis(lmax=9)
    l, m, part = SpectralLayout(9).arrays
    assert np.array_equal(l, b.l) and np.array_equal(m, b.m) and np.array_equal(part, b.part)


def test_real_harmonics_orthonormal_and_match_synthesis(rng):
    b = fp.SphereBasis(lmax=12, radius=2.0)
    Y = fp.real_harmonics(lmax=12, points=b.points)
    gram = np.einsum("ijk,ijl,ij->kl", Y, Y, b.weights) / b.radius**2
    assert np.max(np.abs(gram - np.eye(b.size))) < ROUND_OFF
    x = rng.standard_normal(b.size)
    assert np.max(np.abs(Y @ x - b.synthesis(x))) < ROUND_OFF * 10


def test_condon_shortley_convention():
    """Y₁₁ = -√(3/8π) sin ϑ e^{iφ}: the C₁₁ basis function is -√(3/4π) n₁."""
    pts = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    b = fp.SphereBasis(lmax=3)
    Y = fp.real_harmonics(lmax=3, points=pts)
    k = b.index(1, 1, 0)
    assert Y[0, k] == pytest.approx(-math.sqrt(3 / (4 * math.pi)), abs=1e-15)
    assert Y[2, b.index(1, 1, 1)] == pytest.approx(-math.sqrt(3 / (4 * math.pi)), abs=1e-15)
    assert Y[1, b.index(1, 0)] == pytest.approx(math.sqrt(3 / (4 * math.pi)), abs=1e-15)


def _rotate(points, axis, angle):
    e = np.eye(3)[axis]
    return points * np.cos(angle) + np.cross(e, points) * np.sin(angle) + np.outer(points @ e, e) * (1 - np.cos(angle))


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_rotation_generators_are_derivatives_along_rotations(axis, rng):
    """(L_j f)(n) = d/dα f(R_j(α) n) at α = 0, by a 4th-order central difference."""
    L = 10
    b = fp.SphereBasis(lmax=L)
    x = rng.standard_normal(b.size)
    pts = b.unit_points.reshape(-1, 3)
    h = 1e-3
    f = lambda a: fp.real_harmonics(lmax=L, points=_rotate(pts, axis, a)) @ x  # noqa: E731
    d = (8 * (f(h) - f(-h)) - (f(2 * h) - f(-2 * h))) / (12 * h)
    got = b.synthesis(rotation_generators(L)[axis] @ x).ravel()
    # truncation error of the stencil: h⁴/30 |f⁽⁵⁾| with |f⁽⁵⁾| ≤ L⁵ max|f|
    assert np.max(np.abs(got - d)) < h**4 / 30 * L**5 * np.max(np.abs(f(0.0))) + 1e-9


def test_rotation_algebra_and_laplacian():
    """[L₁, L₂] = -L₃ (cyclic) and Σ L_j² = -l(l+1): Y_lm are eigenfunctions of the Laplacian."""
    L = 12
    Lx, Ly, Lz = rotation_generators(L)
    for A, B, C in ((Lx, Ly, Lz), (Ly, Lz, Lx), (Lz, Lx, Ly)):
        assert abs(A @ B - B @ A + C).max() < ROUND_OFF * L
    lap = (Lx @ Lx + Ly @ Ly + Lz @ Lz).toarray()
    l = SpectralLayout(L).arrays[0]
    assert np.max(np.abs(lap - np.diag(-l * (l + 1.0)))) < ROUND_OFF * L * L


def test_coordinate_multipliers_match_grid_products(rng):
    L = 14
    x = rng.standard_normal((L + 1) ** 2)
    big = fp.SphereBasis(lmax=L + 1)
    idx = SpectralLayout(L + 1).restriction(L)
    y = np.zeros((L + 2) ** 2)
    y[idx] = x
    f = fp.real_harmonics(lmax=L, points=big.points) @ x
    for j, M in enumerate(coordinate_multipliers(L + 1)):
        ref = big.analysis(big.unit_points[..., j] * f)
        assert np.max(np.abs(M @ y - ref)) < ROUND_OFF * 10
        assert abs(M - M.T).max() < ROUND_OFF  # multiplication by a real function is symmetric


def test_generators_are_antisymmetric():
    for Lj in rotation_generators(9):
        assert abs(Lj + Lj.T).max() < ROUND_OFF
        assert isinstance(Lj, sp.csr_matrix)
