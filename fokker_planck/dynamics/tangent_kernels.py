"""Compiled (numba) kernels of the tangent dynamics of the sampler's schemes, so(3) and the heavy top (docs/maths.md §13).

Each kernel advances the states exactly as its scheme's kernel in :mod:`fokker_planck.sampling.kernels.rotations`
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

from fokker_planck.sampling.kernels.rotations import (
    FASTMATH,
    _act,
    _act_cayley,
    _cayley,
    _cross,
    _draw_block,
    _draw_buffers,
    _ht_coefficients,
    _ht_generator,
    _ht_noise_generator,
    _ht_noise_pass,
    _noise_angle,
    _noise_sum,
    _omega,
    _rodrigues,
    _rotate,
    _so3_coefficients,
    _unit_axes,
)

__all__ = ["so3_lie_trotter_tangent", "so3_strang_tangent", "heavy_top_lie_trotter_tangent", "heavy_top_strang_tangent"]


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
    """Lie–Trotter (:func:`fokker_planck.sampling.kernels.rotations.so3_lie_trotter`) with its tangent map.

    P (n, 3) the states and T (n, 2, 3) their two tangent vectors u, w, updated in place; logs (n, 2): the
    accumulated log r₁, log r₂ of the re-orthonormalisations (module docstring)."""
    sq = math.sqrt(dt)
    C = _so3_coefficients(A, bvec, Km)
    for s in range(nsteps):
        ortho = (step0 + s + 1) % every == 0 or (flush and s == nsteps - 1)
        for i in range(P.shape[0]):
            p0, p1, p2 = P[i, 0], P[i, 1], P[i, 2]
            o0, o1, o2 = _omega(p0, p1, p2, C)
            u0, u1, u2 = _drift_tangent(dt, p0, p1, p2, o0, o1, o2, T[i, 0, 0], T[i, 0, 1], T[i, 0, 2], C)
            w0, w1, w2 = _drift_tangent(dt, p0, p1, p2, o0, o1, o2, T[i, 1, 0], T[i, 1, 1], T[i, 1, 2], C)
            p0, p1, p2 = _cayley(dt * o0, dt * o1, dt * o2, p0, p1, p2)
            x0, x1, x2 = _noise_sum(rng, sig, sq)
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
def _so3_noise_tangent_pass(x0, x1, x2, u0, u1, u2, w0, w1, w2, m, fw, z, SX, a, b, exact):
    """:func:`sde_kernels._so3_noise_pass` on the states and, with the same rotation, on u and w."""
    if exact:
        for i in range(m):
            n0, n1, n2, th, t2, sr, cr = _noise_angle(fw[i], z[i], a, b)
            s, c = th * sr, t2 * cr
            if SX[4, i] != 0.0:
                s, c = SX[0, i], SX[1, i]
            x0[i], x1[i], x2[i] = _rodrigues(n0, n1, n2, s, c, x0[i], x1[i], x2[i])
            u0[i], u1[i], u2[i] = _rodrigues(n0, n1, n2, s, c, u0[i], u1[i], u2[i])
            w0[i], w1[i], w2[i] = _rodrigues(n0, n1, n2, s, c, w0[i], w1[i], w2[i])
    else:
        for i in range(m):
            n0, n1, n2, th, t2, sr, cr = _noise_angle(fw[i], z[i], a, b)
            s, c = th * sr, t2 * cr
            x0[i], x1[i], x2[i] = _rodrigues(n0, n1, n2, s, c, x0[i], x1[i], x2[i])
            u0[i], u1[i], u2[i] = _rodrigues(n0, n1, n2, s, c, u0[i], u1[i], u2[i])
            w0[i], w1[i], w2[i] = _rodrigues(n0, n1, n2, s, c, w0[i], w1[i], w2[i])


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def so3_strang_tangent(P, T, logs, nsteps, step0, every, flush, dt, A, bvec, Km, sig, rng):
    """Strang (:func:`fokker_planck.sampling.kernels.rotations.so3_strang`) with its tangent map; arguments as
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
                _so3_noise_tangent_pass(x0, x1, x2, u0, u1, u2, w0, w1, w2, m, fw, Z[jj], SX[:, jj], a, b, big)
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


# ---------------------------------------------------------------------------------
# heavy top: state X = (Π, Γ) (n, 6), four tangent vectors (n, 4, 6) on the orbit
# ---------------------------------------------------------------------------------
# The drift step is the Cayley group element of the frozen generator G(X) = (ξ, u)
# (sde_kernels._act_cayley): a = tξ, v = tu, Π' = cay(a)Π + (v + ½ a×v) × cay(a)Γ, Γ' = cay(a)Γ.
# Its derivative in the direction (δΠ, δΓ), with (δξ, δu) = DG(X)(δΠ, δΓ) and δa = tδξ, δv = tδu:
#   δRΠ = ∂cay(a)Π[δa, δΠ],  δRΓ = ∂cay(a)Γ[δa, δΓ],  δb = δv + ½(δa×v + a×δv),
#   δΠ' = δRΠ + δb × RΓ + b × δRΓ,  δΓ' = δRΓ.
# DG: δΩ = AδΠ; δξ = -δΩ - θ₂(δΠ×Ω + Π×δΩ + mg δΓ×χ); δu = -θ(δΓ×Ω + Γ×δΩ).
# The noise action is linear in (Π, Γ) for given increments: the tangent vectors get the same map.


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _ht_dgenerator(P0, P1, P2, G0, G1, G2, dP0, dP1, dP2, dG0, dG1, dG2, H):
    """DG(X)(δΠ, δΓ) of :func:`sde_kernels._ht_generator` (block comment above)."""
    O0 = H[0] * P0 + H[1] * P1 + H[2] * P2
    O1 = H[3] * P0 + H[4] * P1 + H[5] * P2
    O2 = H[6] * P0 + H[7] * P1 + H[8] * P2
    D0 = H[0] * dP0 + H[1] * dP1 + H[2] * dP2
    D1 = H[3] * dP0 + H[4] * dP1 + H[5] * dP2
    D2 = H[6] * dP0 + H[7] * dP1 + H[8] * dP2
    w0, w1, w2 = _cross(dG0, dG1, dG2, O0, O1, O2)
    v0, v1, v2 = _cross(G0, G1, G2, D0, D1, D2)
    a0, a1, a2 = _cross(dP0, dP1, dP2, O0, O1, O2)
    c0, c1, c2 = _cross(P0, P1, P2, D0, D1, D2)
    b0, b1, b2 = _cross(dG0, dG1, dG2, H[9], H[10], H[11])
    th, th2 = H[12], H[13]
    return (
        -D0 - th2 * (a0 + c0 + b0), -D1 - th2 * (a1 + c1 + b1), -D2 - th2 * (a2 + c2 + b2),
        -th * (w0 + v0), -th * (w1 + v1), -th * (w2 + v2),
    )


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _dact_cayley(x0, x1, x2, u0, u1, u2, dx0, dx1, dx2, du0, du1, du2, t, P0, P1, P2, G0, G1, G2, dP0, dP1, dP2, dG0, dG1, dG2):
    """The derivative of :func:`sde_kernels._act_cayley` in (ξ, u, Π, Γ) along (δξ, δu, δΠ, δΓ)."""
    a0, a1, a2 = t * x0, t * x1, t * x2
    v0, v1, v2 = t * u0, t * u1, t * u2
    da0, da1, da2 = t * dx0, t * dx1, t * dx2
    dv0, dv1, dv2 = t * du0, t * du1, t * du2
    RG0, RG1, RG2 = _cayley(a0, a1, a2, G0, G1, G2)
    dRP0, dRP1, dRP2 = _dcayley(a0, a1, a2, P0, P1, P2, da0, da1, da2, dP0, dP1, dP2)
    dRG0, dRG1, dRG2 = _dcayley(a0, a1, a2, G0, G1, G2, da0, da1, da2, dG0, dG1, dG2)
    e0, e1, e2 = _cross(a0, a1, a2, v0, v1, v2)
    b0, b1, b2 = v0 + 0.5 * e0, v1 + 0.5 * e1, v2 + 0.5 * e2
    k0, k1, k2 = _cross(da0, da1, da2, v0, v1, v2)
    l0, l1, l2 = _cross(a0, a1, a2, dv0, dv1, dv2)
    db0, db1, db2 = dv0 + 0.5 * (k0 + l0), dv1 + 0.5 * (k1 + l1), dv2 + 0.5 * (k2 + l2)
    q0, q1, q2 = _cross(db0, db1, db2, RG0, RG1, RG2)
    r0, r1, r2 = _cross(b0, b1, b2, dRG0, dRG1, dRG2)
    return dRP0 + q0 + r0, dRP1 + q1 + r1, dRP2 + q2 + r2, dRG0, dRG1, dRG2


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _ht_drift_tangent(t, x0, x1, x2, u0, u1, u2, P0, P1, P2, G0, G1, G2, d0, d1, d2, d3, d4, d5, H):
    """δ(act_cayley(G(X), t, X)) along δX = d, with G(X) = (ξ, u) given."""
    e0, e1, e2, e3, e4, e5 = _ht_dgenerator(P0, P1, P2, G0, G1, G2, d0, d1, d2, d3, d4, d5, H)
    return _dact_cayley(x0, x1, x2, u0, u1, u2, e0, e1, e2, e3, e4, e5, t, P0, P1, P2, G0, G1, G2, d0, d1, d2, d3, d4, d5)


@njit(cache=True, fastmath=FASTMATH)
def _ht_gram_schmidt(X, V, logs):
    """Project the 4 rows of V (4, 6) on the tangent space of the orbit at X (6,) (normals (0, Γ) and
    (Γ, Π), the gradients of |Γ|² and Π·Γ), then modified Gram–Schmidt; adds log r_jj to logs (4,)."""
    n1 = np.zeros(6)
    n2 = np.empty(6)
    for c in range(3):
        n1[3 + c] = X[3 + c]
        n2[c], n2[3 + c] = X[3 + c], X[c]
    s = 0.0
    for c in range(6):
        s += n1[c] * n1[c]
    s = 1.0 / math.sqrt(s)
    for c in range(6):
        n1[c] *= s
    s = 0.0
    for c in range(6):
        s += n1[c] * n2[c]
    for c in range(6):
        n2[c] -= s * n1[c]
    s = 0.0
    for c in range(6):
        s += n2[c] * n2[c]
    s = 1.0 / math.sqrt(s)
    for c in range(6):
        n2[c] *= s
    for j in range(4):
        s1 = 0.0
        s2 = 0.0
        for c in range(6):
            s1 += n1[c] * V[j, c]
            s2 += n2[c] * V[j, c]
        for c in range(6):
            V[j, c] -= s1 * n1[c] + s2 * n2[c]
        for k in range(j):
            s = 0.0
            for c in range(6):
                s += V[k, c] * V[j, c]
            for c in range(6):
                V[j, c] -= s * V[k, c]
        s = 0.0
        for c in range(6):
            s += V[j, c] * V[j, c]
        r = math.sqrt(s)
        for c in range(6):
            V[j, c] /= r
        logs[j] += math.log(r)


@njit(cache=True, fastmath=FASTMATH)
def heavy_top_lie_trotter_tangent(X, T, logs, nsteps, step0, every, flush, dt, A, mgchi, theta, casimir_kind, sig, eta, rng):
    """Lie–Trotter of the heavy top (:func:`fokker_planck.sampling.kernels.rotations.heavy_top_lie_trotter`) with its
    tangent map.  X (n, 6) the states, T (n, 4, 6) the tangent vectors, logs (n, 4); as
    :func:`so3_lie_trotter_tangent` otherwise."""
    sq = math.sqrt(dt)
    H = _ht_coefficients(A, mgchi, theta, casimir_kind)
    for s in range(nsteps):
        ortho = (step0 + s + 1) % every == 0 or (flush and s == nsteps - 1)
        for i in range(X.shape[0]):
            P0, P1, P2, G0, G1, G2 = X[i, 0], X[i, 1], X[i, 2], X[i, 3], X[i, 4], X[i, 5]
            x0, x1, x2, u0, u1, u2 = _ht_generator(P0, P1, P2, G0, G1, G2, H)
            for j in range(4):
                T[i, j, 0], T[i, j, 1], T[i, j, 2], T[i, j, 3], T[i, j, 4], T[i, j, 5] = _ht_drift_tangent(
                    dt, x0, x1, x2, u0, u1, u2, P0, P1, P2, G0, G1, G2, T[i, j, 0], T[i, j, 1], T[i, j, 2], T[i, j, 3], T[i, j, 4], T[i, j, 5], H)
            P0, P1, P2, G0, G1, G2 = _act_cayley(x0, x1, x2, u0, u1, u2, dt, P0, P1, P2, G0, G1, G2)
            x0, x1, x2, u0, u1, u2 = _ht_noise_generator(rng, sig, eta, sq)
            P0, P1, P2, G0, G1, G2 = _act(x0, x1, x2, u0, u1, u2, 1.0, P0, P1, P2, G0, G1, G2)
            for j in range(4):
                T[i, j, 0], T[i, j, 1], T[i, j, 2], T[i, j, 3], T[i, j, 4], T[i, j, 5] = _act(
                    x0, x1, x2, u0, u1, u2, 1.0, T[i, j, 0], T[i, j, 1], T[i, j, 2], T[i, j, 3], T[i, j, 4], T[i, j, 5])
            X[i, 0], X[i, 1], X[i, 2], X[i, 3], X[i, 4], X[i, 5] = P0, P1, P2, G0, G1, G2
            if ortho:
                _ht_gram_schmidt(X[i], T[i], logs[i])


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _ht_drift_tangent_pass(y0, y1, y2, y3, y4, y5, TT, m, h, H):
    """Strang's half drift of a block (as :func:`sde_kernels._ht_drift_pass`) with the chain rule through
    the midpoint for the tangent vectors TT (24, m): rows 6j … 6j + 5 are vector j."""
    for i in range(m):
        P0, P1, P2, G0, G1, G2 = y0[i], y1[i], y2[i], y3[i], y4[i], y5[i]
        x0, x1, x2, u0, u1, u2 = _ht_generator(P0, P1, P2, G0, G1, G2, H)
        M0, M1, M2, M3, M4, M5 = _act_cayley(x0, x1, x2, u0, u1, u2, 0.5 * h, P0, P1, P2, G0, G1, G2)
        X0, X1, X2, U0, U1, U2 = _ht_generator(M0, M1, M2, M3, M4, M5, H)
        y0[i], y1[i], y2[i], y3[i], y4[i], y5[i] = _act_cayley(X0, X1, X2, U0, U1, U2, h, P0, P1, P2, G0, G1, G2)
        for j in range(4):
            r = 6 * j
            d0, d1, d2, d3, d4, d5 = TT[r, i], TT[r + 1, i], TT[r + 2, i], TT[r + 3, i], TT[r + 4, i], TT[r + 5, i]
            e0, e1, e2, e3, e4, e5 = _ht_drift_tangent(0.5 * h, x0, x1, x2, u0, u1, u2, P0, P1, P2, G0, G1, G2, d0, d1, d2, d3, d4, d5, H)
            f0, f1, f2, f3, f4, f5 = _ht_dgenerator(M0, M1, M2, M3, M4, M5, e0, e1, e2, e3, e4, e5, H)
            TT[r, i], TT[r + 1, i], TT[r + 2, i], TT[r + 3, i], TT[r + 4, i], TT[r + 5, i] = _dact_cayley(
                X0, X1, X2, U0, U1, U2, f0, f1, f2, f3, f4, f5, h, P0, P1, P2, G0, G1, G2, d0, d1, d2, d3, d4, d5)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def heavy_top_strang_tangent(X, T, logs, nsteps, step0, every, flush, dt, A, mgchi, theta, casimir_kind, sig, eta, rng):
    """Strang of the heavy top (:func:`fokker_planck.sampling.kernels.rotations.heavy_top_strang`) with its tangent map;
    arguments as :func:`heavy_top_lie_trotter_tangent`."""
    n = X.shape[0]
    k = sig.shape[0]
    if n == 0:
        return
    h = 0.5 * dt
    H = _ht_coefficients(A, mgchi, theta, casimir_kind)
    U, r = _unit_axes(sig, -1.0)
    S = np.empty((6, n))
    TT = np.empty((24, n))
    for i in range(n):
        for c in range(6):
            S[c, i] = X[i, c]
            for j in range(4):
                TT[6 * j + c, i] = T[i, j, c]
    B, fw, Z, SX, nbig = _draw_buffers(n, k)
    V = np.empty((4, 6))
    Y = np.empty(6)
    for s in range(nsteps):
        ortho = (step0 + s + 1) % every == 0 or (flush and s == nsteps - 1)
        for lo in range(0, n, B):
            m = min(B, n - lo)
            _draw_block(rng, m, k, math.sqrt(dt), r, fw, Z, SX, nbig)
            y0, y1, y2 = S[0, lo:lo + m], S[1, lo:lo + m], S[2, lo:lo + m]
            y3, y4, y5 = S[3, lo:lo + m], S[4, lo:lo + m], S[5, lo:lo + m]
            tt = TT[:, lo:lo + m]
            _ht_drift_tangent_pass(y0, y1, y2, y3, y4, y5, tt, m, h, H)
            for jj in range(k):
                jb = k - 1 - jj
                a = (U[jj, 0], U[jj, 1], U[jj, 2], r[jj], -eta[jj, 0], -eta[jj, 1], -eta[jj, 2])
                b = (U[jb, 0], U[jb, 1], U[jb, 2], r[jb], -eta[jb, 0], -eta[jb, 1], -eta[jb, 2])
                big = nbig[jj] > 0
                _ht_noise_pass(y0, y1, y2, y3, y4, y5, m, fw, Z[jj], SX[:, jj], a, b, big)
                for j in range(4):
                    q = 6 * j
                    _ht_noise_pass(tt[q], tt[q + 1], tt[q + 2], tt[q + 3], tt[q + 4], tt[q + 5], m, fw, Z[jj], SX[:, jj], a, b, big)
            _ht_drift_tangent_pass(y0, y1, y2, y3, y4, y5, tt, m, h, H)
            if ortho:
                for i in range(m):
                    for c in range(6):
                        Y[c] = S[c, lo + i]
                        for j in range(4):
                            V[j, c] = tt[6 * j + c, i]
                    _ht_gram_schmidt(Y, V, logs[lo + i])
                    for c in range(6):
                        for j in range(4):
                            tt[6 * j + c, i] = V[j, c]
    for i in range(n):
        for c in range(6):
            X[i, c] = S[c, i]
            for j in range(4):
                T[i, j, c] = TT[6 * j + c, i]
