"""The kicked body with the paper's printed dissipation sign (``KickedRigidBody(flow_sign=-1)``,
docs/maths.md §13.5): the reversed field, attraction to the maximum-energy poles, and the
literal paper map (printed sign, kick exp(σ̂)) as the inverse of a conjugate of the package's."""

from __future__ import annotations

import numpy as np
import pytest

from fokker_planck.errors import InvalidParameterError
from fokker_planck.dynamics.kicked import KickedRigidBody, kick_rotation, kicked_map


def test_flow_sign_reverses_the_field_and_is_checked():
    rng = np.random.default_rng(2)
    P = rng.standard_normal((4, 3))
    P /= np.linalg.norm(P, axis=1, keepdims=True)
    plus, minus = KickedRigidBody.paper(0.7), KickedRigidBody.paper(0.7, flow_sign=-1)
    assert np.array_equal(minus.drift(P), -plus.drift(P))
    assert abs(minus.poles()[0][0]) == 1.0 and abs(plus.poles()[0][2]) == 1.0  # ±e₁ (I₁ = 1) against ±e₃
    for bad in (0, 2, True, "-1"):
        with pytest.raises(InvalidParameterError, match="flow_sign must be"):
            KickedRigidBody(inertia=[1, 2, 3], theta=0.2, kick=[0, 0, 0], flow_sign=bad)


@pytest.mark.parametrize("flow_sign, axis", [(1.0, 2), (-1.0, 0)])
def test_without_kicks_the_bodies_reach_the_stable_poles(flow_sign, axis):
    """θ = 1: the poles attract at rate 5θ/12 (package) or 7θ/12 (printed); 200 periods bring generic
    starts within 1e-9 of them (e^{-0.4·200}, plus the slower passage near the saddles)."""
    sys_ = KickedRigidBody(inertia=[1.0, 2.0, 3.0], theta=1.0, kick=[0.0, 0.0, 0.0], flow_sign=flow_sign)
    X = kicked_map(sys_, "uniform", kicks=200, bodies=20, seed=5).final
    assert np.max(1.0 - np.abs(X[:, axis])) < 1e-9


def test_the_literal_paper_map_inverts_a_conjugate_of_the_package_map():
    """F = exp(-σ̂)∘Φ_T (package) and F⁻ = exp(σ̂)∘Φ_{-T} (printed sign, kick Π ← exp(σ̂)Π): F⁻(exp(σ̂)F(x)) = exp(σ̂)x,
    up to the RK4 error of Φ_{-T}∘Φ_T (h = 0.01: O(h⁴) per unit time ≈ 1e-9)."""
    rng = np.random.default_rng(8)
    x = rng.standard_normal((6, 3))
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    F = KickedRigidBody.paper(1.1)
    Fm = KickedRigidBody.paper(1.1, sign=-1.0, flow_sign=-1.0)
    up = kick_rotation(-F.kick)  # exp(+σ̂)
    y = kicked_map(F, x, kicks=1).final
    back = kicked_map(Fm, y @ up.T, kicks=1).final
    assert np.max(np.abs(back - x @ up.T)) < 1e-7
    assert np.max(np.abs(y - x)) > 0.1  # the map moved the points: the identity is not trivial
