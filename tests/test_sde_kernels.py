"""The fast Strang kernels (issue 13) against a plain reference of the same scheme, their speed
against Lie–Trotter's, and the import of the sampler without numba.

The kernels sweep blocks of particles with vectorised loops and draw the random numbers of
a block first; the reference here steps one particle at a time with matrix exponentials
(scipy) and solves for the Cayley maps, drawing from the same Generator in the order the
kernels document (per particle: the order uniform, then the k increments).  Agreement to
round-off shows that neither the blocks, the series for sin/cos with their exact fallback
(|θ| > 1), nor the forward/backward selection changed the scheme.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

import fokker_planck as fp
from fokker_planck.sampling import sde

ROOT = Path(__file__).resolve().parent.parent


def _hat(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _cay(a):
    """Cayley map (I - â/2)⁻¹ (I + â/2)."""
    return np.linalg.solve(np.eye(3) - 0.5 * _hat(a), np.eye(3) + 0.5 * _hat(a))


def _so3_reference(P, nsteps, dt, A, b, K, sig, rng):
    """Half drift (explicit midpoint, Cayley), exp(-σ̂_j ΔW_j) in random order, half drift."""
    h = 0.5 * dt
    omega = lambda p: -(A @ p + b) + K @ np.cross(A @ p + b, p)  # noqa: E731

    def drift(p):
        m = _cay(0.5 * h * omega(p)) @ p
        return _cay(h * omega(m)) @ p

    k = len(sig)
    P = P.copy()
    for _ in range(nsteps):
        for i in range(len(P)):
            p = drift(P[i])
            forward = rng.random() < 0.5
            for jj in range(k):
                j = jj if forward else k - 1 - jj
                p = expm(_hat(sig[j] * (-rng.standard_normal() * np.sqrt(dt)))) @ p
            P[i] = drift(p)
    return P


def _ht_action_matrix(xi, u):
    """The coadjoint generator (δΠ, δΓ) = (ξ × Π + u × Γ, ξ × Γ) as a 6 × 6 matrix."""
    M = np.zeros((6, 6))
    M[:3, :3] = M[3:, 3:] = _hat(xi)
    M[:3, 3:] = _hat(u)
    return M


def _ht_reference(X, nsteps, dt, A, mgchi, theta, casimir_kind, sig, eta, rng):
    h = 0.5 * dt
    th2 = theta if casimir_kind == 0 else 0.0

    def generator(x):
        P, G = x[:3], x[3:]
        O = A @ P
        return -O - th2 * (np.cross(P, O) + np.cross(G, mgchi)), -mgchi - theta * np.cross(G, O)

    def act_cayley(xi, u, t, x):
        R = _cay(t * xi)
        bb = t * u + 0.5 * np.cross(t * xi, t * u)
        RP, RG = R @ x[:3], R @ x[3:]
        return np.concatenate([RP + np.cross(bb, RG), RG])

    def drift(x):
        m = act_cayley(*generator(x), 0.5 * h, x)
        return act_cayley(*generator(m), h, x)

    k = len(sig)
    X = X.copy()
    for _ in range(nsteps):
        for i in range(len(X)):
            x = drift(X[i])
            forward = rng.random() < 0.5
            for jj in range(k):
                j = jj if forward else k - 1 - jj
                z = rng.standard_normal() * np.sqrt(dt)
                x = expm(z * _ht_action_matrix(-sig[j], -eta[j])) @ x
            X[i] = drift(x)
    return X


@pytest.mark.parametrize("dt", [0.05, 1.0])  # at dt = 1 about a fifth of the angles take the exact fallback
def test_strang_kernels_are_the_reference_step(dt):
    from fokker_planck.sampling.kernels import rotations as K

    n, steps = K.LANES + 37, 2  # a full block and a partial one
    rng0 = np.random.default_rng(4)
    G = fp.uniform_on_sphere(rng0, n)
    m = fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise(vectors=[[0.8, 0, 0], [0, 0.3, 0.4]]), dissipation=fp.Dissipation(0.6, "noise-matched"))
    _, (A, b, Km, sig) = sde._kernel_args(m)
    sig = np.ascontiguousarray(np.vstack([sig, np.zeros(3)]))  # and a zero noise vector
    P = G.copy()
    K.so3_strang(P, steps, dt, A, b, Km, sig, np.random.Generator(np.random.SFC64(7)))
    ref = _so3_reference(G, steps, dt, A, b, Km, sig, np.random.Generator(np.random.SFC64(7)))
    assert np.max(np.abs(P - ref)) < 1e-13

    ht = fp.HeavyTop(inertia=[1, 2, 3], chi=[0.1, 0.2, 1.0], sigma=[[0.6, 0, 0], [0, 0.5, 0.2], [0, 0, 0]],
                     eta=[[0.1, 0, 0], [0, 0, 0], [0, 0.2, 0.1]], theta=0.2)
    X0 = np.concatenate([rng0.standard_normal((n, 3)), G], axis=1)
    for kind in (0, 1):
        _, (A, mgchi, theta, _, sig, eta) = sde._kernel_args(ht)
        X = X0.copy()
        K.heavy_top_strang(X, steps, dt, A, mgchi, theta, kind, sig, eta, np.random.Generator(np.random.SFC64(8)))
        ref = _ht_reference(X0, steps, dt, A, mgchi, theta, kind, sig, eta, np.random.Generator(np.random.SFC64(8)))
        assert np.max(np.abs(X - ref)) < 1e-12 * max(1.0, np.max(np.abs(ref)))


def test_importing_the_sampler_does_not_load_numba():
    """issue 13: numba is imported when a kernel is first needed, not with fokker_planck.sampling.sde."""
    code = ("import sys, fokker_planck.sampling.sde as s; assert s.get_sde_scheme('strang').weak_order == 2; "
            "print(sorted(m for m in sys.modules if m == 'numba' or m.endswith('sde_kernels')))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["rigid body", "heavy top"])
def test_strang_throughput_is_at_least_0_6_of_lie_trotter(kind):
    """issue 13 target, measured as a ratio in one run (best of 3, repeats interleaved); one core."""
    system = (fp.Model(hamiltonian=fp.rigid_body([1, 2, 3]), noise=fp.Noise.isotropic(0.5), dissipation=fp.Dissipation(0.5)) if kind == "rigid body"
              else fp.HeavyTop(inertia=[1, 2, 3], chi=[0, 0, 1], mg=1.0, sigma=0.5 * np.eye(3), theta=0.2))
    best = {"lie-trotter": 0.0, "strang": 0.0}
    for s in best:
        fp.sample(system, particles=64, dt=0.01, t_end=0.01, seed=0, scheme=s)  # compile
    for k in range(3):
        for s in best:
            t = time.perf_counter()
            fp.sample(system, particles=16 * sde.STREAM_SIZE, dt=0.01, t_end=2.0, seed=k, scheme=s, keep_final=False)
            best[s] = max(best[s], 1.0 / (time.perf_counter() - t))
    assert best["strang"] / best["lie-trotter"] >= 0.6, best
