"""The kicked rigid body (fokker_planck.dynamics.kicked): exact kicks, the stroboscopic map's order in the
substep, the exponent at a stable fixed point against an independent finite-difference Jacobian,
and the common-noise driver against the sampler's Lie–Trotter step."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

import fokker_planck as fp
from fokker_planck.errors import InvalidParameterError, InvalidTypeError
from fokker_planck.dynamics.kicked import (
    KickedRigidBody,
    common_noise_lie_trotter,
    kick_rotation,
    kicked_attractors,
    kicked_lyapunov,
    kicked_map,
)


def _hat(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def test_kick_is_the_noise_rotation_with_unit_increment():
    s = np.array([0.3, -0.7, 1.1])
    R = kick_rotation(s)
    np.testing.assert_allclose(R, scipy.linalg.expm(-_hat(s)), atol=1e-14)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
    # the angle is |σ|: tr R = 1 + 2 cos |σ|; the axis -σ: R σ = σ
    assert np.arccos((np.trace(R) - 1) / 2) == pytest.approx(np.linalg.norm(s), abs=1e-12)
    np.testing.assert_allclose(R @ s, s, atol=1e-15)
    # the paper's direction, unit-normalised: |σ| = the rotation angle
    k = KickedRigidBody.paper(1.3)
    assert np.linalg.norm(k.kick) == pytest.approx(1.3, abs=1e-15)


def test_norm_kept_to_round_off_over_ten_thousand_kicks():
    rng = np.random.default_rng(3)
    P = rng.standard_normal((50, 3))
    P /= np.linalg.norm(P, axis=1, keepdims=True)
    R = kick_rotation(np.array([1.0, 1.0, 1.0]) * 1.7 / math.sqrt(3))
    Q = P.copy()
    for _ in range(10_000):
        Q = Q @ R.T
    # round-off: each product changes |Π| by at most a few ulps (|RᵀR - 1| ~ ε), so ≤ 4ε per kick
    assert np.max(np.abs(np.linalg.norm(Q, axis=1) - 1.0)) < 10_000 * 4 * np.finfo(float).eps
    # the full map (flow, projection, kick) stays on the sphere too
    out = kicked_map(KickedRigidBody.paper(1.7, substeps=4), P, kicks=10_000).final
    assert np.max(np.abs(np.linalg.norm(out, axis=1) - 1.0)) < 1e-13


def test_stroboscopic_map_converges_at_fourth_order_in_the_substep():
    rng = np.random.default_rng(5)
    P = rng.standard_normal((20, 3))
    P /= np.linalg.norm(P, axis=1, keepdims=True)
    ref = kicked_map(KickedRigidBody.paper(0.9, substeps=2048), P, kicks=3).final
    ms = np.array([8, 16, 32, 64])
    err = np.array([np.max(np.linalg.norm(kicked_map(KickedRigidBody.paper(0.9, substeps=int(m)), P, kicks=3).final - ref, axis=1)) for m in ms])
    slope = np.polyfit(np.log(ms), np.log(err), 1)[0]
    assert -4.3 < slope < -3.7, (slope, err)
    assert err[-1] < 1e-7


def _fd_jacobian(system, x, eps=1e-5):
    """The stroboscopic map's Jacobian at x on the tangent plane (u, w), by central differences."""
    n = x / np.linalg.norm(x)
    u = np.cross(n, np.eye(3)[np.argmin(np.abs(n))])
    u /= np.linalg.norm(u)
    w = np.cross(n, u)
    E = np.stack([u, w])
    J = np.zeros((2, 2))
    for j in range(2):
        pts = []
        for sgn in (1.0, -1.0):
            y = x + sgn * eps * E[j]
            pts.append(kicked_map(system, y[None, :] / np.linalg.norm(y), kicks=1).final[0])
        d = (pts[0] - pts[1]) / (2 * eps)
        J[:, j] = E @ d
    return J


def test_top_exponent_at_a_stable_fixed_point_is_log_of_the_jacobian_eigenvalue():
    system = KickedRigidBody.paper(0.1, substeps=50)
    plus, minus = system.poles()
    x = kicked_map(system, plus[None, :], kicks=3000).final[0]
    assert np.linalg.norm(kicked_map(system, x[None, :], kicks=1).final[0] - x) < 1e-12  # a fixed point
    J = _fd_jacobian(system, x)
    mu, vec = np.linalg.eig(J)
    assert np.max(np.abs(mu)) < 1.0  # stable
    n = 2000
    res = kicked_lyapunov(system, x[None, :], transient=0, kicks=n, blocks=1)
    lam = res.per_body[0]
    # the finite-time error of one vector's growth is at most log(cond(eigenvectors))/n; FD error ~eps²
    tol = 2 * math.log(np.linalg.cond(vec)) / n + 1e-6
    assert lam[0] == pytest.approx(math.log(np.max(np.abs(mu))), abs=tol)
    assert lam.sum() == pytest.approx(math.log(abs(np.linalg.det(J))), abs=1e-6)


def test_attractors_at_small_kick_are_two_fixed_points_near_the_poles():
    system = KickedRigidBody.paper(0.1, substeps=25)
    res = kicked_attractors(system, bodies=30, seed=2, transient=600, kicks=100, window=20)
    labels = sorted(a.label for a in res.attractors)
    assert labels == ["A+", "A-"], res.message
    for a in res.attractors:
        assert a.kind == "fixed point" and a.top < 0
    assert res.by_label("A+").centroid[2] * system.poles()[0][2] > 0
    assert sum(res.basin_fractions.values()) == pytest.approx(1.0)


def test_common_noise_driver_equals_the_samplers_lie_trotter_step():
    model = fp.Model(hamiltonian=fp.rigid_body([1.0, 2.0, 3.0]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(theta=0.5))
    x0 = np.array([[0.6, -0.48, 0.64]])
    dt, steps, seed = 0.01, 200, 7
    ref = fp.sample(model, particles=1, dt=dt, t_end=dt * steps, seed=seed, scheme="lie-trotter", initial=x0).final
    # the sampler's stream 0 draws the increments step by step, component by component (no draws for an array start)
    rng = np.random.Generator(np.random.SFC64(np.random.SeedSequence(seed, spawn_key=(0,))))
    dW = np.array([[rng.standard_normal() * math.sqrt(dt) for _ in range(3)] for _ in range(steps)])
    got = common_noise_lie_trotter(model, np.repeat(x0, 3, axis=0), dt=dt, steps=steps, increments=dW, snapshot_steps=[50])
    np.testing.assert_allclose(got.final, np.repeat(ref, 3, axis=0), atol=1e-12)
    assert set(got.snapshots) == {50}
    np.testing.assert_allclose(np.linalg.norm(got.final, axis=1), 1.0, atol=1e-13)


def test_bad_input_is_refused():
    with pytest.raises(InvalidParameterError, match="inertia"):
        KickedRigidBody(inertia=[1.0, -2.0, 3.0], theta=0.2, kick=[0.0, 0.0, 1.0])
    with pytest.raises(InvalidParameterError, match="sphere"):
        kicked_map(KickedRigidBody.paper(0.5), np.array([[1.0, 1.0, 0.0]]), kicks=1)
    with pytest.raises(InvalidParameterError, match="multiple of blocks"):
        kicked_lyapunov(KickedRigidBody.paper(0.5), np.array([[0.0, 0.0, 1.0]]), transient=0, kicks=7, blocks=2)
    with pytest.raises(InvalidTypeError):
        kicked_map("not a system", np.array([[0.0, 0.0, 1.0]]), kicks=1)
