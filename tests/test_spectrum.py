"""The relaxation spectrum (issue 8, items 1, 2, 3 and 7): selection by real part, relative
accuracy of tiny λ₁ at high barriers, resolution, degenerate noise."""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest
import scipy.linalg as sla

import fokker_planck as fp
import fokker_planck.spectral.sphere.spectrum as spectrum_module
from fokker_planck.errors import SolverError
from tests.conftest import mc_seed


def quadratic(A, b=(0.0, 0.0, 0.0), *, noise=None, theta=0.0, form="casimir", c=1.0) -> fp.Model:
    return fp.Model(hamiltonian=fp.QuadraticHamiltonian(matrix=np.asarray(A, float), field=b),
                    noise=noise if noise is not None else fp.Noise.isotropic(1.0), dissipation=fp.Dissipation(theta, form), radius=c)


def magnet(barrier: float, field=(0.0, 0.0, 0.0), *, noise=None) -> fp.Model:
    """h = -(barrier/2) Π₃² + b·Π on c = 1, θ = σ = 1 (β = 2): βΔE = barrier at zero field."""
    return quadratic(np.diag([0.0, 0.0, -float(barrier)]), field, noise=noise, theta=1.0)


def slowest_dense(model: fp.Model, lmax: int, k: int) -> np.ndarray:
    G = fp.FokkerPlanckProblem(model, lmax=lmax).operator.matrix[1:, 1:].toarray()
    ev = sla.eigvals(G)
    return ev[np.lexsort((ev.imag, -ev.real))][: k + 4]


# -- 1. selection by real part ------------------------------------------------------------------
def zeeman(b3=-20.0, s11=0.9, s33=0.2):
    return quadratic(np.zeros((3, 3)), (0.0, 0.0, b3), noise=fp.Noise(vectors=np.diag([s11, s11, s33])))


def zeeman_exact(b3, S11, S33, lmax):
    """𝓛 commutes with L₃: Y_lm is an eigenfunction, λ_lm = -½(S11 (l(l+1) - m²) + S33 m²) + i m b₃.

    (-Σ_j L_j(ω_j P) with ω = -b gives b₃ L₃ = b₃ ∂_φ → i m b₃; ½(S11(L₁² + L₂²) + S33 L₃²) with
    L₁² + L₂² + L₃² = -l(l+1) and L₃² = -m² on Y_lm.)"""
    lam = np.array([-0.5 * (S11 * (l * (l + 1) - m * m) + S33 * m * m) + 1j * m * b3 for l in range(1, lmax + 1) for m in range(-l, l + 1)])
    return lam[np.lexsort((lam.imag, -lam.real))]


def test_zeeman_slowest_modes_have_large_imaginary_parts():
    """Issue 8.1: h = b·Π, b = (0, 0, -20), θ = 0, noise diag(0.9, 0.9, 0.2): λ = -0.425 ± 20i, τ = 1/0.425
    (before: τ = 1.2346 = 1/0.81, the real mode Y₁₀, reported converged)."""
    s = fp.FokkerPlanckProblem(zeeman(), lmax=16).spectrum(k=8)
    exact = zeeman_exact(-20.0, 0.81, 0.04, 16)[:8]
    assert s.converged, s.message
    assert s.relaxation_time == pytest.approx(1 / 0.425, rel=1e-10)
    assert np.max(np.abs(s.eigenvalues - exact)) < 1e-10, (s.eigenvalues, exact)
    assert s.eigenvalues[0] == pytest.approx(-0.5 * (0.81 + 0.04) - 20j, abs=1e-10)
    assert s.eigenvalues[1] == pytest.approx(-0.5 * (0.81 + 0.04) + 20j, abs=1e-10)


@pytest.mark.parametrize("b3,s11,s33,lmax", [(-20.0, 0.9, 0.2, 12), (7.0, 0.5, 1.3, 14), (-3.0, 1.1, 0.05, 20)])
def test_axially_symmetric_cases_against_closed_form(b3, s11, s33, lmax):
    s = fp.FokkerPlanckProblem(zeeman(b3, s11, s33), lmax=lmax).spectrum(k=7)
    exact = zeeman_exact(b3, s11**2, s33**2, lmax)
    # compare real parts in order, and each eigenvalue with the closed form (ties in Re are pairs ± i m b₃)
    assert np.max(np.abs(s.eigenvalues.real - exact[:7].real)) < 1e-10
    assert all(np.min(np.abs(exact[:12] - z)) < 1e-10 for z in s.eigenvalues)


def random_model(rng: np.random.Generator) -> fp.Model:
    B = rng.normal(size=(3, 3)) * rng.uniform(0.3, 3.0)
    field = rng.normal(size=3) * rng.choice([0.0, 1.0, 8.0])
    while True:
        nvec = int(rng.integers(1, 5))
        vecs = rng.normal(size=(nvec, 3)) * rng.uniform(0.3, 1.2)
        if nvec == 1:  # one vector has rank 1: add a second, so that the law is unique
            vecs = np.vstack([vecs, rng.normal(size=3)])
        if np.linalg.matrix_rank(vecs) >= 2:
            break
    theta = float(rng.choice([0.0, rng.uniform(0.05, 1.5)]))
    form = str(rng.choice(["casimir", "noise-matched"]))
    return quadratic(B + B.T, field, noise=fp.Noise(vectors=vecs), theta=theta, form=form, c=float(rng.uniform(0.7, 1.5)))


@pytest.mark.parametrize("coarse", [4, spectrum_module.COARSE_LMAX])
def test_selection_matches_dense_eigenvalues_on_random_models(coarse, monkeypatch):
    """24 random models (quadratic h with field, 2–4 noise vectors, both forms, θ ≥ 0 incl. 0), lmax 8–12:
    the k slowest by real part equal those of scipy.linalg.eig, with the low-degree map at degree 4
    (a weak map: the discs must do the work) and at the default degree."""
    monkeypatch.setattr(spectrum_module, "COARSE_LMAX", coarse)
    rng = np.random.default_rng(mc_seed(8001))
    k = 6
    for case in range(12):
        model = random_model(rng)
        lmax = int(rng.integers(8, 13))
        s = fp.FokkerPlanckProblem(model, lmax=lmax).spectrum(k=k)
        ref = slowest_dense(model, lmax, k)
        scale = max(1.0, float(np.abs(ref[0])))
        assert np.max(np.abs(s.eigenvalues.real - ref[:k].real)) < 1e-9 * scale, (case, s.eigenvalues, ref)
        assert all(np.min(np.abs(ref - z)) < 1e-9 * max(1.0, abs(z)) for z in s.eigenvalues), (case, s.eigenvalues, ref)
        assert "not certified" not in s.message, s.message


# -- 2. high barriers: relative accuracy of tiny λ₁ ----------------------------------------------
def mp_slowest(G_block: np.ndarray, dps: int = 50) -> float:
    """The eigenvalue of least modulus of a real banded matrix, by inverse iteration in ``dps`` digits
    (Gaussian elimination inside the band, without pivoting: exact enough at 50 digits for these blocks)."""
    mpmath = pytest.importorskip("mpmath")
    n = G_block.shape[0]
    rows, cols = np.nonzero(G_block)
    bw = int(np.max(np.abs(rows - cols)))
    with mpmath.workdps(dps):
        A = [[mpmath.mpf(float(G_block[i, j])) for j in range(n)] for i in range(n)]
        for j in range(n):  # LU in place, L unit lower
            for i in range(j + 1, min(n, j + bw + 1)):
                A[i][j] /= A[j][j]
                for c in range(j + 1, min(n, j + bw + 1)):
                    A[i][c] -= A[i][j] * A[j][c]

        def solve(b):
            y = list(b)
            for i in range(n):
                for j in range(max(0, i - bw), i):
                    y[i] -= A[i][j] * y[j]
            for i in reversed(range(n)):
                for j in range(i + 1, min(n, i + bw + 1)):
                    y[i] -= A[i][j] * y[j]
                y[i] /= A[i][i]
            return y

        x = [mpmath.mpf(1)] * n
        lam = None
        for _ in range(8):
            y = solve(x)
            new = mpmath.fsum(a * a for a in x) / mpmath.fsum(a * b for a, b in zip(x, y))
            nrm = mpmath.sqrt(mpmath.fsum(a * a for a in y))
            x = [a / nrm for a in y]
            if lam is not None and abs(new - lam) < mpmath.mpf(10) ** (-30) * abs(new):
                break
            lam = new
        return float(new)


def axial_block_reference(model: fp.Model, lmax: int, *, odd_only: bool) -> tuple[float, float]:
    """λ₁ of the exact Galerkin matrix restricted to m = 0 (to odd l when the field is zero), in 50 digits."""
    p = fp.FokkerPlanckProblem(model, lmax=lmax)
    G = p.operator.matrix.tocsr()
    b = p.basis
    keep = (b.m == 0) & (b.l >= 1) & ((b.l % 2 == 1) if odd_only else True)
    block = np.flatnonzero(keep)
    rest = np.setdiff1d(np.arange(1, b.size), block)
    off = max(np.abs(G[block][:, rest].data).max(initial=0.0), np.abs(G[rest][:, block].data).max(initial=0.0))
    assert off <= 64 * np.finfo(float).eps * abs(G).max()  # an invariant block (to round-off)
    fast = float(abs(G).sum(axis=0).max())
    return mp_slowest(G[block][:, block].toarray()), fast


def test_uniaxial_magnet_at_40kT_against_extended_precision():
    """Issue 8.2: h = -20 Π₃², θ = σ = 1 (barrier 40 kT).  Before: λ₁ = -2.8e-14 at lmax 64–80 against the
    true -1.18e-15, reported converged.  Now: the Dirichlet-form quotient, right to 1e-8 relative."""
    model = magnet(40.0)
    s = fp.FokkerPlanckProblem(model, lmax=96).spectrum(k=1)
    ref, fast = axial_block_reference(model, 96, odd_only=True)
    assert abs(ref) < 1e-16 * fast  # λ₁ is far below ε of the fast rates
    assert s.converged and s.refined[0], s.message
    assert s.eigenvalues[0].real == pytest.approx(ref, rel=1e-8)


def test_uniaxial_magnet_with_axial_field_at_40kT():
    model = magnet(40.0, (0.0, 0.0, 2.0))
    s = fp.FokkerPlanckProblem(model, lmax=96).spectrum(k=1)
    ref, _ = axial_block_reference(model, 96, odd_only=False)
    assert s.converged and s.refined[0], s.message
    assert s.eigenvalues[0].real == pytest.approx(ref, rel=1e-8)


def integral_relaxation_time(barrier: float, D: float = 0.5) -> float:
    """Coffey et al. (1994): τ_int = (1/D⟨x²⟩) ∫ Φ(x)² / ((1 - x²) π(x)) dx, Φ(x) = ∫_{-1}^x y π(y) dy, for the
    axially symmetric diffusion f ↦ D (1/π) d/dx((1 - x²) π f'), x = cos ϑ, π ∝ exp(barrier x²)."""
    from scipy.integrate import quad

    Z = quad(lambda x: math.exp(barrier * (x * x - 1)), -1, 1)[0]
    pi = lambda x: math.exp(barrier * (x * x - 1)) / Z  # noqa: E731
    x2 = quad(lambda x: x * x * pi(x), -1, 1)[0]
    phi = lambda x: (math.exp(barrier * (x * x - 1)) - 1) / (2 * barrier * Z)  # ∫_{-1}^x y π(y) dy  # noqa: E731
    return 2 * quad(lambda x: phi(x) ** 2 / ((1 - x * x) * pi(x)), 0, 1, limit=200)[0] / (D * x2)


@pytest.mark.parametrize("barrier,lmax", [(10.0, 40), (20.0, 64)])
def test_relaxation_time_against_integral_relaxation_time(barrier, lmax):
    """Sanity check: for a reversible diffusion τ_int = Σ_j c_j/|λ_j| with Σ c_j = 1, c_j ≥ 0, so
    c₁/|λ₁| ≤ τ_int ≤ 1/|λ₁|, and the overlap c₁ of cos ϑ with the slow mode tends to 1 with the barrier."""
    s = fp.FokkerPlanckProblem(magnet(barrier), lmax=lmax).spectrum(k=1)
    assert s.converged, s.message
    ratio = integral_relaxation_time(barrier) / s.relaxation_time
    assert 1 - 2 / barrier**2 < ratio <= 1 + 1e-9, ratio


@pytest.mark.parametrize("name", ["oblique field", "biaxial rigid body"])
def test_tiny_rate_without_symmetry(name):
    """Oblique field and the rigid body as a biaxial magnet (h = ½Π·I⁻¹Π, I = (1/46, 1/41, 1): wells ±e₃,
    saddles ±e₂, barrier 40 kT at β = 2).  No exact value: λ₁ is converged, agrees between lmax 80 and 96 to 1e-9,
    and at a low barrier (where double precision suffices) the quotient equals the Arnoldi value."""
    if name == "oblique field":
        make = lambda K: magnet(K, (1.0, 0.5, 2.0))  # noqa: E731
    else:
        make = lambda K: quadratic(np.diag([46.0, 41.0, 1.0]) * K / 40.0, theta=1.0)  # noqa: E731
    a = fp.FokkerPlanckProblem(make(40.0), lmax=80).spectrum(k=1)
    b = fp.FokkerPlanckProblem(make(40.0), lmax=96).spectrum(k=1)
    assert b.converged and b.refined[0], b.message
    assert -1e-8 < b.eigenvalues[0].real < 0
    assert a.eigenvalues[0].real == pytest.approx(b.eigenvalues[0].real, rel=1e-9)
    low = fp.FokkerPlanckProblem(make(6.0), lmax=32)
    plain = fp.relaxation_spectrum(low.operator, k=1, tol=1e-6)  # the Arnoldi value, good to ~ε‖𝓛'‖/|λ| ≈ 1e-11
    forced = fp.relaxation_spectrum(low.operator, k=1, tol=1e-17)  # every eigenvalue precision-limited: the Dirichlet form is used
    assert forced.refined[0] and not plain.refined[0]
    assert forced.eigenvalues[0].real == pytest.approx(plain.eigenvalues[0].real, rel=1e-9)


def test_tiny_rate_without_gibbs_law_is_not_converged():
    """Casimir dissipation with anisotropic noise: no Gibbs law, so a λ₁ below ε‖𝓛'‖/tol cannot be trusted."""
    model = magnet(40.0, noise=fp.Noise(vectors=np.diag([1.0, 1.0, 0.8])))
    assert model.gibbs_beta is None
    s = fp.FokkerPlanckProblem(model, lmax=80).spectrum(k=1)
    assert not s.converged and "no Gibbs law" in s.message


# -- 3. resolution --------------------------------------------------------------------------------
def test_under_resolved_high_barrier_is_not_converged():
    """Issue 8.3: at 40 kT λ₁ moves from ~-1e-2 (lmax 24) and ~-1e-5 (lmax 32) to -1.2e-15 (lmax 96);
    before, lmax 24 and 32 were reported converged (τ off by 1e11).  The truncation estimate (the same spectrum
    at lmax + ΔL) flags them: its error is of order one (no digit right), not a small number."""
    fine = fp.FokkerPlanckProblem(magnet(40.0), lmax=96).spectrum(k=1)
    for lmax in (24, 32):
        s = fp.FokkerPlanckProblem(magnet(40.0), lmax=lmax).spectrum(k=1)
        assert abs(s.eigenvalues[0]) > 1e6 * abs(fine.eigenvalues[0])  # the number is wrong ...
        assert not s.converged and s.errors[0] >= 1.0 and s.truncation[0] >= 1.0  # ... and says so
        assert s.lmax == lmax and s.reference_lmax > lmax and "truncation" in s.message and "raise lmax" in s.message


def test_paper_case_is_resolved_and_converged(paper_model):
    s = fp.FokkerPlanckProblem(paper_model, lmax=32).spectrum(k=6)
    assert s.converged and s.resolution.resolved, s.message
    assert s.relaxation_time == pytest.approx(4.2182333947, rel=1e-10)
    assert not s.refined.any()
    low = fp.FokkerPlanckProblem(paper_model, lmax=8).spectrum(k=6)
    assert not low.converged and not low.resolution.resolved


# -- 7. degenerate noise -----------------------------------------------------------------------------
@pytest.mark.parametrize("inertia", [(1.0, 1.0, 3.0), (1.0, 2.0, 3.0)])
@pytest.mark.parametrize("lmax", [8, 16])
def test_degenerate_noise_is_one_line_solver_error(inertia, lmax):
    """Issue 8.7: one noise vector, θ = 0 (the Kubo oscillator, and with I₁ ≠ I₂ the fixed poles ±c e₃):
    the invariant law is not unique.  Before: "Factor is exactly singular" with a scipy traceback."""
    m = fp.Model(hamiltonian=fp.rigid_body(inertia), noise=fp.Noise(vectors=[[0.0, 0.0, 0.5]]))
    with pytest.raises(SolverError) as info:
        fp.FokkerPlanckProblem(m, lmax=lmax).spectrum(k=4)
    msg = str(info.value)
    assert "\n" not in msg and "rank 1" in msg and "not unique" in msg
    assert info.value.__cause__ is None


# -- the interface --------------------------------------------------------------------------------
def test_signature_and_bad_arguments(paper_model):
    sig = inspect.signature(fp.relaxation_spectrum)
    assert all(p.kind is inspect.Parameter.KEYWORD_ONLY for name, p in sig.parameters.items() if name != "operator")
    op = fp.FokkerPlanckProblem(paper_model, lmax=4).operator
    with pytest.raises(fp.InvalidParameterError, match="k must be <="):
        fp.relaxation_spectrum(op, k=100)
    with pytest.raises(fp.InvalidParameterError, match="tol"):
        fp.relaxation_spectrum(op, k=2, tol=0.0)
    s = fp.relaxation_spectrum(op, k=2)
    with pytest.raises(Exception):
        s.converged = True  # frozen
