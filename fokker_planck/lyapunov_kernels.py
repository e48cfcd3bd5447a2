"""Compiled (numba) kernels of the tangent dynamics of the so(3) schemes (docs/maths.md §13).

Each kernel advances the states exactly as its scheme's kernel in :mod:`fokker_planck.sde_kernels`
does (the same inline building blocks, the same draws from the stream's Generator in the same
order, so the base path is the sampler's to the bit), and with them two tangent vectors per
particle through the exact derivative of the scheme's one-step map.

Lie–Trotter, Π' = R(ξ) cay(a(Π)) Π with a = dt ω(Π) and R(ξ) = exp(-ξ̂) independent of Π:

    δΠ' = R(ξ) [ cay(a) δΠ + (∂_a cay(a) Π)[δa] ],     δa = dt Dω(Π) δΠ,

    ∂_a cay(a)v [δa] = δf (a×v + ½ a×(a×v)) + f (δa×v + ½ δa×(a×v) + ½ a×(δa×v)),
    f = 1/(1 + |a|²/4),  δf = -½ f² a·δa,

    Dω(Π) δ = -Aδ + K(Aδ × Π + g × δ),     g = AΠ + b      (ω = -g + K(g × Π)).

Strang: each half drift is Π ↦ cay(h ω(m)) Π with m = cay(½h ω(Π)) Π, whose derivative is the
chain rule through m (δm first, then δa = h Dω(m) δm); the noise rotations are linear in Π and
act on the tangent vectors as on the states.

Re-orthonormalisation (Gram–Schmidt on the tangent plane): at every global step count that is
a multiple of ``every``, and at the end of a call with ``flush``, the tangent vectors u, w are
projected on the tangent plane at Π (removing round-off normal parts), then u ← u/r₁,
w ← (w - (u·w)u)/r₂, and log r₁, log r₂ are added to ``logs`` (n, 2).  Since the decisions
depend on the global step (``step0`` + the step of the call) and the driver cuts its calls at
multiples of ``every``, the numbers do not depend on how the steps are chunked.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .sde_kernels import (
    FASTMATH,
    _cayley,
    _cross,
    _draw_block,
    _draw_buffers,
    _omega,
    _rotate,
    _so3_coefficients,
    _so3_noise_pass,
    _unit_axes,
)

__all__ = ["so3_lie_trotter_tangent", "so3_strang_tangent", "so3_step_jacobian"]


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _domega(p0, p1, p2, d0, d1, d2, C):
    """Dω(Π) δ = -Aδ + K(Aδ × Π + g × δ), g = AΠ + b; C = (A, b, K) of :func:`_so3_coefficients`."""
    g0 = C[0] * p0 + C[1] * p1 + C[2] * p2 + C[9]
    g1 = C[3] * p0 + C[4] * p1 + C[5] * p2 + C[10]
    g2 = C[6] * p0 + C[7] * p1 + C[8] * p2 + C[11]
    e0 = C[0] * d0 + C[1] * d1 + C[2] * d2
    e1 = C[3] * d0 + C[4] * d1 + C[5] * d2
    e2 = C[6] * d0 + C[7] * d1 + C[8] * d2
    c0 = e1 * p2 - e2 * p1 + g1 * d2 - g2 * d1
    c1 = e2 * p0 - e0 * p2 + g2 * d0 - g0 * d2
    c2 = e0 * p1 - e1 * p0 + g0 * d1 - g1 * d0
    return (
        -e0 + C[12] * c0 + C[13] * c1 + C[14] * c2,
        -e1 + C[15] * c0 + C[16] * c1 + C[17] * c2,
        -e2 + C[18] * c0 + C[19] * c1 + C[20] * c2,
    )


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _dcayley(a0, a1, a2, v0, v1, v2, da0, da1, da2, dv0, dv1, dv2):
    """The derivative of (a, v) ↦ cay(a)v in the direction (δa, δv) (module docstring)."""
    f = 1.0 / (1.0 + 0.25 * (a0 * a0 + a1 * a1 + a2 * a2))
    df = -0.5 * f * f * (a0 * da0 + a1 * da1 + a2 * da2)
    c0, c1, c2 = _cross(a0, a1, a2, v0, v1, v2)          # a × v
    d0, d1, d2 = _cross(a0, a1, a2, c0, c1, c2)          # a × (a × v)
    e0, e1, e2 = _cross(da0, da1, da2, v0, v1, v2)       # δa × v
    k0, k1, k2 = _cross(da0, da1, da2, c0, c1, c2)       # δa × (a × v)
    l0, l1, l2 = _cross(a0, a1, a2, e0, e1, e2)          # a × (δa × v)
    q0, q1, q2 = _cross(a0, a1, a2, dv0, dv1, dv2)       # a × δv
    r0, r1, r2 = _cross(a0, a1, a2, q0, q1, q2)          # a × (a × δv)
    return (
        dv0 + f * (q0 + 0.5 * r0) + df * (c0 + 0.5 * d0) + f * (e0 + 0.5 * (k0 + l0)),
        dv1 + f * (q1 + 0.5 * r1) + df * (c1 + 0.5 * d1) + f * (e1 + 0.5 * (k1 + l1)),
        dv2 + f * (q2 + 0.5 * r2) + df * (c2 + 0.5 * d2) + f * (e2 + 0.5 * (k2 + l2)),
    )


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _drift_tangent(t, p0, p1, p2, o0, o1, o2, u0, u1, u2, C):
    """δ(cay(tω(Π))Π) for δΠ = u, ω = ω(Π) given."""
    w0, w1, w2 = _domega(p0, p1, p2, u0, u1, u2, C)
    return _dcayley(t * o0, t * o1, t * o2, p0, p1, p2, t * w0, t * w1, t * w2, u0, u1, u2)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _gram_schmidt(p0, p1, p2, u0, u1, u2, w0, w1, w2):
    """Project u, w on the plane ⟂ Π, then Gram–Schmidt: (u/r₁, w⊥/r₂, log r₁, log r₂)."""
    q = 1.0 / (p0 * p0 + p1 * p1 + p2 * p2)
    s = (u0 * p0 + u1 * p1 + u2 * p2) * q
    u0, u1, u2 = u0 - s * p0, u1 - s * p1, u2 - s * p2
    s = (w0 * p0 + w1 * p1 + w2 * p2) * q
    w0, w1, w2 = w0 - s * p0, w1 - s * p1, w2 - s * p2
    r1 = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    u0, u1, u2 = u0 / r1, u1 / r1, u2 / r1
    s = u0 * w0 + u1 * w1 + u2 * w2
    w0, w1, w2 = w0 - s * u0, w1 - s * u1, w2 - s * u2
    r2 = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    return u0, u1, u2, w0 / r2, w1 / r2, w2 / r2, math.log(r1), math.log(r2)


@njit(cache=True, fastmath=FASTMATH)
def so3_lie_trotter_tangent(P, T, logs, nsteps, step0, every, flush, dt, A, bvec, Km, sig, rng):
    """Lie–Trotter (:func:`fokker_planck.sde_kernels.so3_lie_trotter`) with its tangent map.

    P (n, 3) the states and T (n, 2, 3) their two tangent vectors u, w, updated in place; logs (n, 2): the
    accumulated log r₁, log r₂ of the re-orthonormalisations (module docstring)."""
    sq = math.sqrt(dt)
    k = sig.shape[0]
    C = _so3_coefficients(A, bvec, Km)
    for s in range(nsteps):
        ortho = (step0 + s + 1) % every == 0 or (flush and s == nsteps - 1)
        for i in range(P.shape[0]):
            p0, p1, p2 = P[i, 0], P[i, 1], P[i, 2]
            o0, o1, o2 = _omega(p0, p1, p2, C)
            u0, u1, u2 = _drift_tangent(dt, p0, p1, p2, o0, o1, o2, T[i, 0, 0], T[i, 0, 1], T[i, 0, 2], C)
            w0, w1, w2 = _drift_tangent(dt, p0, p1, p2, o0, o1, o2, T[i, 1, 0], T[i, 1, 1], T[i, 1, 2], C)
            p0, p1, p2 = _cayley(dt * o0, dt * o1, dt * o2, p0, p1, p2)
            x0 = 0.0
            x1 = 0.0
            x2 = 0.0
            for j in range(k):
                z = rng.standard_normal() * sq
                x0 += sig[j, 0] * z
                x1 += sig[j, 1] * z
                x2 += sig[j, 2] * z
            p0, p1, p2 = _rotate(-x0, -x1, -x2, p0, p1, p2)
            u0, u1, u2 = _rotate(-x0, -x1, -x2, u0, u1, u2)
            w0, w1, w2 = _rotate(-x0, -x1, -x2, w0, w1, w2)
            if ortho:
                u0, u1, u2, w0, w1, w2, l1, l2 = _gram_schmidt(p0, p1, p2, u0, u1, u2, w0, w1, w2)
                logs[i, 0] += l1
                logs[i, 1] += l2
            P[i, 0], P[i, 1], P[i, 2] = p0, p1, p2
            T[i, 0, 0], T[i, 0, 1], T[i, 0, 2] = u0, u1, u2
            T[i, 1, 0], T[i, 1, 1], T[i, 1, 2] = w0, w1, w2


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _midpoint_tangent(h, p0, p1, p2, o0, o1, o2, m0, m1, m2, q0, q1, q2, v0, v1, v2, C):
    """δ(cay(h ω(m))Π), m = cay(½h ω(Π))Π, for δΠ = v: δm first, then δa = h Dω(m) δm."""
    n0, n1, n2 = _drift_tangent(0.5 * h, p0, p1, p2, o0, o1, o2, v0, v1, v2, C)
    d0, d1, d2 = _domega(m0, m1, m2, n0, n1, n2, C)
    return _dcayley(h * q0, h * q1, h * q2, p0, p1, p2, h * d0, h * d1, h * d2, v0, v1, v2)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _so3_drift_tangent_pass(x0, x1, x2, u0, u1, u2, w0, w1, w2, m, h, C):
    """Strang's half drift h of a block (explicit midpoint, as :func:`sde_kernels._so3_drift_pass`)
    with its derivative for the tangent vectors u, w (structure of arrays, like the states)."""
    for i in range(m):
        p0, p1, p2 = x0[i], x1[i], x2[i]
        o0, o1, o2 = _omega(p0, p1, p2, C)
        m0, m1, m2 = _cayley(0.5 * h * o0, 0.5 * h * o1, 0.5 * h * o2, p0, p1, p2)
        q0, q1, q2 = _omega(m0, m1, m2, C)
        x0[i], x1[i], x2[i] = _cayley(h * q0, h * q1, h * q2, p0, p1, p2)
        u0[i], u1[i], u2[i] = _midpoint_tangent(h, p0, p1, p2, o0, o1, o2, m0, m1, m2, q0, q1, q2, u0[i], u1[i], u2[i], C)
        w0[i], w1[i], w2[i] = _midpoint_tangent(h, p0, p1, p2, o0, o1, o2, m0, m1, m2, q0, q1, q2, w0[i], w1[i], w2[i], C)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def so3_strang_tangent(P, T, logs, nsteps, step0, every, flush, dt, A, bvec, Km, sig, rng):
    """Strang (:func:`fokker_planck.sde_kernels.so3_strang`) with its tangent map; arguments as
    :func:`so3_lie_trotter_tangent`.  The noise passes of the states are the sampler's own; the
    same rotations are applied to the tangent vectors (they are linear)."""
    n = P.shape[0]
    k = sig.shape[0]
    if n == 0:
        return
    h = 0.5 * dt
    C = _so3_coefficients(A, bvec, Km)
    Ua, r = _unit_axes(sig, 1.0)
    S = np.empty((9, n))
    for i in range(n):
        for c in range(3):
            S[c, i], S[3 + c, i], S[6 + c, i] = P[i, c], T[i, 0, c], T[i, 1, c]
    B, fw, Z, SX, nbig = _draw_buffers(n, k)
    for s in range(nsteps):
        ortho = (step0 + s + 1) % every == 0 or (flush and s == nsteps - 1)
        for lo in range(0, n, B):
            m = min(B, n - lo)
            _draw_block(rng, m, k, -math.sqrt(dt), r, fw, Z, SX, nbig)
            x0, x1, x2 = S[0, lo:lo + m], S[1, lo:lo + m], S[2, lo:lo + m]
            u0, u1, u2 = S[3, lo:lo + m], S[4, lo:lo + m], S[5, lo:lo + m]
            w0, w1, w2 = S[6, lo:lo + m], S[7, lo:lo + m], S[8, lo:lo + m]
            _so3_drift_tangent_pass(x0, x1, x2, u0, u1, u2, w0, w1, w2, m, h, C)
            for jj in range(k):
                jb = k - 1 - jj
                a = (Ua[jj, 0], Ua[jj, 1], Ua[jj, 2], r[jj])
                b = (Ua[jb, 0], Ua[jb, 1], Ua[jb, 2], r[jb])
                big = nbig[jj] > 0
                _so3_noise_pass(x0, x1, x2, m, fw, Z[jj], SX[:, jj], a, b, big)
                _so3_noise_pass(u0, u1, u2, m, fw, Z[jj], SX[:, jj], a, b, big)
                _so3_noise_pass(w0, w1, w2, m, fw, Z[jj], SX[:, jj], a, b, big)
            _so3_drift_tangent_pass(x0, x1, x2, u0, u1, u2, w0, w1, w2, m, h, C)
            if ortho:
                for i in range(m):
                    u0[i], u1[i], u2[i], w0[i], w1[i], w2[i], l1, l2 = _gram_schmidt(
                        x0[i], x1[i], x2[i], u0[i], u1[i], u2[i], w0[i], w1[i], w2[i])
                    logs[lo + i, 0] += l1
                    logs[lo + i, 1] += l2
    for i in range(n):
        for c in range(3):
            P[i, c], T[i, 0, c], T[i, 1, c] = S[c, i], S[3 + c, i], S[6 + c, i]


@njit(cache=True, fastmath=FASTMATH)
def so3_step_jacobian(P, V, dt, A, bvec, Km, xi, scheme):
    """The tangent map of one step with a given noise increment, for tests: V (n, 3) ← DΦ V at
    P (n, 3), P ← Φ(P); xi (n, 3) the summed increments Σ_i σ_i ΔW_i of Lie–Trotter (scheme 0),
    or (scheme 1) one rotation vector applied between the Strang half drifts."""
    C = _so3_coefficients(A, bvec, Km)
    h = 0.5 * dt
    for i in range(P.shape[0]):
        p0, p1, p2 = P[i, 0], P[i, 1], P[i, 2]
        v0, v1, v2 = V[i, 0], V[i, 1], V[i, 2]
        x0, x1, x2 = xi[i, 0], xi[i, 1], xi[i, 2]
        if scheme == 0:
            o0, o1, o2 = _omega(p0, p1, p2, C)
            v0, v1, v2 = _drift_tangent(dt, p0, p1, p2, o0, o1, o2, v0, v1, v2, C)
            p0, p1, p2 = _cayley(dt * o0, dt * o1, dt * o2, p0, p1, p2)
            p0, p1, p2 = _rotate(-x0, -x1, -x2, p0, p1, p2)
            v0, v1, v2 = _rotate(-x0, -x1, -x2, v0, v1, v2)
        else:
            for half in range(2):
                o0, o1, o2 = _omega(p0, p1, p2, C)
                m0, m1, m2 = _cayley(0.5 * h * o0, 0.5 * h * o1, 0.5 * h * o2, p0, p1, p2)
                q0, q1, q2 = _omega(m0, m1, m2, C)
                v0, v1, v2 = _midpoint_tangent(h, p0, p1, p2, o0, o1, o2, m0, m1, m2, q0, q1, q2, v0, v1, v2, C)
                p0, p1, p2 = _cayley(h * q0, h * q1, h * q2, p0, p1, p2)
                if half == 0:
                    p0, p1, p2 = _rotate(-x0, -x1, -x2, p0, p1, p2)
                    v0, v1, v2 = _rotate(-x0, -x1, -x2, v0, v1, v2)
        P[i, 0], P[i, 1], P[i, 2] = p0, p1, p2
        V[i, 0], V[i, 1], V[i, 2] = v0, v1, v2
