"""The σ → 0 limit of the top exponent that pins the θ scale of the paper's (θ, σ) map
(validation/bench_sweep.py, docs/maths.md §13.5): the analytic linearisation against a finite-difference
Jacobian of the package's drift, its closed forms, and the paper's printed equation as the package's SDE
with h → -h."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

import fokker_planck as fp

_spec = importlib.util.spec_from_file_location("bench_sweep", Path(__file__).resolve().parent.parent / "validation" / "bench_sweep.py")
bench_sweep = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench_sweep)

I123 = np.array([1.0, 2.0, 3.0])


def _model(theta: float, sign: float) -> fp.Model:
    h = fp.rigid_body(I123) if sign > 0 else fp.QuadraticHamiltonian(matrix=-np.diag(1.0 / I123))
    return fp.Model(hamiltonian=h, noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(theta=theta))


def _fd_real_parts(model: fp.Model, P: np.ndarray) -> np.ndarray:
    """Real parts of the eigenvalues of the package's drift (Model.drift) linearised at P, by central differences
    on the tangent plane (error O(eps²) ≈ 1e-10)."""
    k = int(np.argmax(np.abs(P)))
    E = [np.eye(3)[j] for j in range(3) if j != k]
    eps = 1e-5
    J = np.array([[ei @ (model.drift(P + eps * ej) - model.drift(P - eps * ej)) / (2 * eps) for ej in E] for ei in E])
    return np.sort(np.linalg.eigvals(J).real)[::-1]


@pytest.mark.parametrize("sign, axis", [(1.0, 2), (-1.0, 0)])
@pytest.mark.parametrize("theta", [0.3, 1.0, 2.0, 7.5])
def test_linearisation_is_the_drifts(sign, axis, theta):
    P = np.eye(3)[axis]  # the stable equilibrium: e₃ (minimum of h) for the package's sign, e₁ for the printed one
    m = _model(theta, sign)
    assert np.max(np.abs(m.drift(P))) < 1e-15
    assert np.allclose(bench_sweep.linearised_exponents(theta, sign=sign), _fd_real_parts(m, P), atol=1e-8)


def test_closed_forms_and_where_minus_one_is_reached():
    for t in (0.5, 1.0, 1.3):  # a complex pair: real part tr/2 = -5θ/12 (package), -7θ/12 (printed)
        assert bench_sweep.linearised_exponents(t)[0] == pytest.approx(-5 * t / 12, abs=1e-14)
        assert bench_sweep.linearised_exponents(t, sign=-1.0)[0] == pytest.approx(-7 * t / 12, abs=1e-14)
    for t in (2.0, 4.5):  # beyond θ = 4/3 two real eigenvalues (-5θ ± √(9θ² - 16))/12
        assert bench_sweep.linearised_exponents(t)[0] == pytest.approx((-5 * t + math.sqrt(9 * t * t - 16)) / 12, abs=1e-14)
    # the package's λ₁ never goes below -5/9 before θ = (15 + √65)/4 = 5.766; the printed sign reaches -1 at 12/7
    assert bench_sweep.linearised_theta_at(-1.0) == pytest.approx((15 + math.sqrt(65)) / 4, abs=1e-8)
    assert bench_sweep.linearised_theta_at(-1.0, sign=-1.0) == pytest.approx(12 / 7, abs=1e-8)
    assert bench_sweep.linearised_theta_at(-0.56, theta_max=2.5) is None  # the minimum before θ = 2.87 is -5/9 at 4/3


def test_the_printed_equation_is_the_package_sde_with_h_reversed():
    """(RB-diss) as printed: dΠ = -[Π × Ω + θ Π × (Π × Ω)] dt - Σ Π × σ_i ∘ dW_i, Ω = I⁻¹Π; the package's drift
    with A = -I⁻¹ is the same field (and the noise differs only by W → -W)."""
    rng = np.random.default_rng(3)
    P = rng.standard_normal((5, 3))
    P /= np.linalg.norm(P, axis=1, keepdims=True)
    m = _model(0.7, -1.0)
    for p in P:
        om = p / I123
        assert np.allclose(m.drift(p), -(np.cross(p, om) + 0.7 * np.cross(p, np.cross(p, om))), atol=1e-15)


def test_claim_on_a_map_that_does_not_reach_the_level_is_not_testable():
    th = np.linspace(0, 1.5, 4)
    m = {"theta": th, "sigma": [0.05, 0.5], "lambda_1": [[bench_sweep.linearised_exponents(t)[0] for t in th], [0.0] * 4],
         "lambda_1_se": [[1e-3] * 4] * 2}
    c = bench_sweep.lambda_line_claim(m)
    assert c["verdict"] == "not testable" and not c["reached"] and c["linearisation"]["max_abs_z_of_smallest_sigma_row"] < 1e-9
    assert c["linearisation"]["min_over_theta_range"] == pytest.approx(-5 / 9, abs=1e-3)
