"""Compiled (numba) kernels of the split-step schemes for the SO(4) rigid body on S²_{r₊} × S²_{r₋}.

State Y = (Π₊, Π₋), shape (n, 6) (:mod:`fokker_planck.systems.so4`).  Every term of the SDE

    dΠ_s = (ω_s(Y) dt - Σ_i σ_s^i ∘ dW_i) × Π_s,       s ∈ {+, -},

rotates its sphere, so every update here is a pair of rotations (one per sphere) and the
radii |Π₊|, |Π₋| hold to round-off.  The rotation rates, with Ω = (Ω₊, Ω₋) = G Y + g and
r = (Ω₊ × Π₊, Ω₋ × Π₋), are

    ω = -Ω + K r,     K = θ 𝟙₆ (casimir form),   K = ½ θ S (noise-matched, S = Σ_i σ^i σ^iᵀ),

(:func:`so4_kernel_args` builds (G, g, K, σ) from an :class:`~fokker_planck.systems.so4.SO4Model`;
``σ`` are the split noise vectors (σ₊^i, σ₋^i) as rows (k, 6)).

Schemes (the same as the so(3) kernels of :mod:`fokker_planck.sampling.kernels.rotations`, whose helpers
are reused):

* :func:`so4_lie_trotter`: Lie–Euler drift (each sphere rotated by the Cayley map of
  dt ω_s(Y), ω frozen at the state of the step's start), then the noise: on each sphere
  ξ_s = Σ_i σ_s^i ΔW_i is one axis for the step, and Π_s ← exp(-ξ̂_s) Π_s exactly, both
  spheres with the same ΔW_i.  Weak order 1.
* :func:`so4_strang`: half drift (explicit midpoint in the Lie algebra: ω at the Cayley
  half-way state of both spheres, then the Cayley map of h ω from the start), the noise
  by the Ninomiya–Victoir composition of the exact flows exp(-X_i ΔW_i) (each a rotation of
  Π₊ about σ₊^i and of Π₋ about σ₋^i by the same ΔW_i) in a random order (forward or
  backward with probability ½), half drift.  Weak order 2.  (The single summed rotation of
  Lie–Trotter is only weak order 1 when the noise fields do not commute: its fourth moment
  misses the Lévy-area terms, which even for isotropic noise rescale the diffusion by
  1 + O(dt).)

Random numbers are drawn from the ``numpy.random.Generator`` passed in, per particle in
step order: Lie–Trotter k normals ΔW_i/√dt per particle; Strang one uniform (the order:
forward when below ½) then the k normals, in the order they act.  Both kernels sweep
blocks of :data:`~fokker_planck.sampling.kernels.rotations.LANES` particles (a structure of arrays) in
vectorised loops after drawing the block's numbers; splitting the steps over several
calls changes no bit of the result.  The rotation angles use series (tan x / x for
Lie–Trotter's Cayley form, sin and versine for Strang's Rodrigues form) with the exact
functions for the rare angles beyond their range, decided when the numbers are drawn.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fokker_planck.errors import InvalidTypeError
from fokker_planck.sampling.kernels.rotations import (
    FASTMATH,
    LANES,
    SERIES_MAX_THETA2,
    TAN_SERIES,
    TAN_SERIES_MAX_X2,
    _cayley,
    _draw_buffers,
    _rodrigues,
    _sin_vers_series,
    _tan_ratio,
    _unit_axes,
)

__all__ = ["so4_kernel_args", "so4_lie_trotter", "so4_strang", "so4_omega"]


def so4_kernel_args(model) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(G, g, K, σ) of ``model`` (an :class:`~fokker_planck.systems.so4.SO4Model`), shapes (6, 6), (6,),
    (6, 6), (k, 6), C-contiguous writable float64 copies (a read-only array would be another
    numba type, compiled again): the arguments after ``dt`` (and before ``rng``) of
    :func:`so4_lie_trotter` and :func:`so4_strang` (module docstring for ω = -Ω + K r)."""
    from fokker_planck.systems.so4 import SO4Model

    if not isinstance(model, SO4Model):
        raise InvalidTypeError(f"model must be an SO4Model, got {model!r}")
    G, g = model.hamiltonian.split_form
    theta = model.dissipation.theta
    if model.dissipation.form == "casimir":
        K = theta * np.eye(6)
    else:
        K = 0.5 * theta * np.asarray(model.noise.split_covariance)
    return tuple(np.array(a, dtype=float, order="C", copy=True) for a in (G, g, K, model.noise.split_vectors))


@njit(cache=True, inline="always")
def _coefficients(G, gvec, K):
    """(G, g, K) as one tuple of 78 numbers (row-major G, g, row-major K), kept in registers."""
    return (
        G[0, 0], G[0, 1], G[0, 2], G[0, 3], G[0, 4], G[0, 5],
        G[1, 0], G[1, 1], G[1, 2], G[1, 3], G[1, 4], G[1, 5],
        G[2, 0], G[2, 1], G[2, 2], G[2, 3], G[2, 4], G[2, 5],
        G[3, 0], G[3, 1], G[3, 2], G[3, 3], G[3, 4], G[3, 5],
        G[4, 0], G[4, 1], G[4, 2], G[4, 3], G[4, 4], G[4, 5],
        G[5, 0], G[5, 1], G[5, 2], G[5, 3], G[5, 4], G[5, 5],
        gvec[0], gvec[1], gvec[2], gvec[3], gvec[4], gvec[5],
        K[0, 0], K[0, 1], K[0, 2], K[0, 3], K[0, 4], K[0, 5],
        K[1, 0], K[1, 1], K[1, 2], K[1, 3], K[1, 4], K[1, 5],
        K[2, 0], K[2, 1], K[2, 2], K[2, 3], K[2, 4], K[2, 5],
        K[3, 0], K[3, 1], K[3, 2], K[3, 3], K[3, 4], K[3, 5],
        K[4, 0], K[4, 1], K[4, 2], K[4, 3], K[4, 4], K[4, 5],
        K[5, 0], K[5, 1], K[5, 2], K[5, 3], K[5, 4], K[5, 5],
    )


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _row(C, o, y0, y1, y2, y3, y4, y5):
    """Row of a 6 × 6 block of C starting at offset o, applied to y."""
    return C[o] * y0 + C[o + 1] * y1 + C[o + 2] * y2 + C[o + 3] * y3 + C[o + 4] * y4 + C[o + 5] * y5


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _omega(p0, p1, p2, q0, q1, q2, C):
    """(ω₊, ω₋) = -Ω + K r at Y = (p, q) (module docstring), C = :func:`_coefficients`."""
    O0 = _row(C, 0, p0, p1, p2, q0, q1, q2) + C[36]
    O1 = _row(C, 6, p0, p1, p2, q0, q1, q2) + C[37]
    O2 = _row(C, 12, p0, p1, p2, q0, q1, q2) + C[38]
    O3 = _row(C, 18, p0, p1, p2, q0, q1, q2) + C[39]
    O4 = _row(C, 24, p0, p1, p2, q0, q1, q2) + C[40]
    O5 = _row(C, 30, p0, p1, p2, q0, q1, q2) + C[41]
    r0 = O1 * p2 - O2 * p1
    r1 = O2 * p0 - O0 * p2
    r2 = O0 * p1 - O1 * p0
    r3 = O4 * q2 - O5 * q1
    r4 = O5 * q0 - O3 * q2
    r5 = O3 * q1 - O4 * q0
    return (
        -O0 + _row(C, 42, r0, r1, r2, r3, r4, r5),
        -O1 + _row(C, 48, r0, r1, r2, r3, r4, r5),
        -O2 + _row(C, 54, r0, r1, r2, r3, r4, r5),
        -O3 + _row(C, 60, r0, r1, r2, r3, r4, r5),
        -O4 + _row(C, 66, r0, r1, r2, r3, r4, r5),
        -O5 + _row(C, 72, r0, r1, r2, r3, r4, r5),
    )


@njit(cache=True, fastmath=FASTMATH)
def so4_omega(Y, G, gvec, K):
    """(ω₊, ω₋) at states Y (n, 6) as the kernels compute it, shape (n, 6) (for tests)."""
    C = _coefficients(G, gvec, K)
    out = np.empty_like(Y)
    for i in range(Y.shape[0]):
        w = _omega(Y[i, 0], Y[i, 1], Y[i, 2], Y[i, 3], Y[i, 4], Y[i, 5], C)
        for c in range(6):
            out[i, c] = w[c]
    return out


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _tan_ratio_series(x2):
    """tan(x)/x from x² by the series of :data:`~fokker_planck.sampling.kernels.rotations.TAN_SERIES`, for
    x² ≤ TAN_SERIES_MAX_X2 (Horner, no branch: the caller clips x²)."""
    t = TAN_SERIES[10]
    for q in range(9, -1, -1):
        t = t * x2 + TAN_SERIES[q]
    return t


@njit(cache=True)
def _lt_draw_block(rng, m, k, sq, sig, XI, GX, nbig):
    """The noise of one Lie–Trotter block, particle by particle: k normals z_j, the axes
    -ξ_s = -Σ_j σ_s^j z_j √dt to XI[:, i]; where |ξ_s|²/4 is beyond the tan series, the exact
    tan(x)/x of that sphere goes to GX[s, i] and GX[2, i] = 1 marks the particle (nbig[0]
    counts them): the pass follows this decision, not its own x²."""
    nbig[0] = 0
    for i in range(m):
        x0 = x1 = x2 = x3 = x4 = x5 = 0.0
        for j in range(k):
            z = rng.standard_normal() * sq
            x0 -= sig[j, 0] * z
            x1 -= sig[j, 1] * z
            x2 -= sig[j, 2] * z
            x3 -= sig[j, 3] * z
            x4 -= sig[j, 4] * z
            x5 -= sig[j, 5] * z
        XI[0, i], XI[1, i], XI[2, i], XI[3, i], XI[4, i], XI[5, i] = x0, x1, x2, x3, x4, x5
        up = 0.25 * (x0 * x0 + x1 * x1 + x2 * x2)
        um = 0.25 * (x3 * x3 + x4 * x4 + x5 * x5)
        big = up > TAN_SERIES_MAX_X2 or um > TAN_SERIES_MAX_X2
        GX[2, i] = 1.0 if big else 0.0
        if big:
            GX[0, i] = _tan_ratio(up)
            GX[1, i] = _tan_ratio(um)
            nbig[0] += 1


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _lt_lane(p0, p1, p2, q0, q1, q2, a0, a1, a2, b0, b1, b2, gp, gm, dt, C):
    """One particle's Lie–Trotter step: Cayley drift rotations by dt ω_s, then the rotations
    exp(â), exp(b̂) written as the Cayley maps of g a, g b with g = tan(x)/x (gp, gm)."""
    w0, w1, w2, w3, w4, w5 = _omega(p0, p1, p2, q0, q1, q2, C)
    p0, p1, p2 = _cayley(dt * w0, dt * w1, dt * w2, p0, p1, p2)
    q0, q1, q2 = _cayley(dt * w3, dt * w4, dt * w5, q0, q1, q2)
    p0, p1, p2 = _cayley(gp * a0, gp * a1, gp * a2, p0, p1, p2)
    q0, q1, q2 = _cayley(gm * b0, gm * b1, gm * b2, q0, q1, q2)
    return p0, p1, p2, q0, q1, q2


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _lt_pass(y0, y1, y2, y3, y4, y5, m, dt, C, XI, GX, exact):
    """The Lie–Trotter step of a block (:func:`_lt_lane`), the tan ratios by the series or,
    where GX[2] marks it (``exact``: some particle of the block), from GX."""
    if exact:
        for i in range(m):
            a0, a1, a2, b0, b1, b2 = XI[0, i], XI[1, i], XI[2, i], XI[3, i], XI[4, i], XI[5, i]
            gp = _tan_ratio_series(min(0.25 * (a0 * a0 + a1 * a1 + a2 * a2), TAN_SERIES_MAX_X2))
            gm = _tan_ratio_series(min(0.25 * (b0 * b0 + b1 * b1 + b2 * b2), TAN_SERIES_MAX_X2))
            if GX[2, i] != 0.0:
                gp, gm = GX[0, i], GX[1, i]
            y0[i], y1[i], y2[i], y3[i], y4[i], y5[i] = _lt_lane(y0[i], y1[i], y2[i], y3[i], y4[i], y5[i],
                                                                 a0, a1, a2, b0, b1, b2, gp, gm, dt, C)
    else:
        for i in range(m):
            a0, a1, a2, b0, b1, b2 = XI[0, i], XI[1, i], XI[2, i], XI[3, i], XI[4, i], XI[5, i]
            gp = _tan_ratio_series(min(0.25 * (a0 * a0 + a1 * a1 + a2 * a2), TAN_SERIES_MAX_X2))
            gm = _tan_ratio_series(min(0.25 * (b0 * b0 + b1 * b1 + b2 * b2), TAN_SERIES_MAX_X2))
            y0[i], y1[i], y2[i], y3[i], y4[i], y5[i] = _lt_lane(y0[i], y1[i], y2[i], y3[i], y4[i], y5[i],
                                                                 a0, a1, a2, b0, b1, b2, gp, gm, dt, C)


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def so4_lie_trotter(Y, nsteps, dt, G, gvec, K, sig, rng):
    """Lie–Euler drift (Cayley rotation of each sphere by dt ω_s(Y)), then the exact rotations
    exp(-ξ̂_s), ξ_s = Σ_i σ_s^i ΔW_i, of both spheres with the same ΔW_i.  Weak order 1.

    Y (n, 6) = (Π₊, Π₋), updated in place; G (6, 6), gvec (6,), K (6, 6), sig (k, 6) from
    :func:`so4_kernel_args`; rng a numpy Generator (k normals per particle and step).
    Blocks of LANES particles: their normals drawn first (per particle, in step order), then
    one vectorised sweep."""
    n = Y.shape[0]
    k = sig.shape[0]
    if n == 0:
        return
    sq = math.sqrt(dt)
    C = _coefficients(G, gvec, K)
    S = np.empty((6, n))
    for i in range(n):
        for c in range(6):
            S[c, i] = Y[i, c]
    B = min(LANES, n)
    XI = np.zeros((6, B))
    GX = np.zeros((3, B))
    nbig = np.zeros(1, dtype=np.int64)
    for _ in range(nsteps):
        for lo in range(0, n, B):
            m = min(B, n - lo)
            _lt_draw_block(rng, m, k, sq, sig, XI, GX, nbig)
            _lt_pass(S[0, lo:lo + m], S[1, lo:lo + m], S[2, lo:lo + m], S[3, lo:lo + m], S[4, lo:lo + m], S[5, lo:lo + m],
                     m, dt, C, XI, GX, nbig[0] > 0)
    for i in range(n):
        for c in range(6):
            Y[i, c] = S[c, i]


# ---------------------------------------------------------------------------------
# Strang: passes over blocks of LANES particles (as sde_kernels.so3_strang)
# ---------------------------------------------------------------------------------


@njit(cache=True)
def _draw_block(rng, m, k, scale, rp, rm, fw, Z, SX, nbig):
    """The random numbers of one block, particle by particle: the order (forward when a uniform
    is below ½), then the k increments z = scale·N(0, 1) in the order they act.  When either
    angle θ± = z·r± (r± = |σ±^j| of the noise vector j acting) is beyond the series' range,
    the exact (sin θ₊, 1 - cos θ₊, sin θ₋, 1 - cos θ₋) go to SX[:4, jj, i] and SX[4, jj, i] = 1
    marks them (counted in nbig[jj]); the passes follow this decision, not their own θ²."""
    nbig[:] = 0
    for i in range(m):
        f = rng.random() < 0.5
        fw[i] = f
        for jj in range(k):
            z = rng.standard_normal() * scale
            Z[jj, i] = z
            j = jj if f else k - 1 - jj
            tp = z * rp[j]
            tm = z * rm[j]
            big = tp * tp > SERIES_MAX_THETA2 or tm * tm > SERIES_MAX_THETA2
            SX[4, jj, i] = 1.0 if big else 0.0
            if big:
                hp = math.sin(0.5 * tp)
                hm = math.sin(0.5 * tm)
                SX[0, jj, i], SX[1, jj, i] = math.sin(tp), 2.0 * hp * hp
                SX[2, jj, i], SX[3, jj, i] = math.sin(tm), 2.0 * hm * hm
                nbig[jj] += 1


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _drift_pass(y0, y1, y2, y3, y4, y5, m, h, C):
    """Drift step h of a block: ω at the Cayley half-way state (explicit midpoint), then the
    Cayley rotation of each sphere by h ω_s from the start."""
    for i in range(m):
        p0, p1, p2, q0, q1, q2 = y0[i], y1[i], y2[i], y3[i], y4[i], y5[i]
        w0, w1, w2, w3, w4, w5 = _omega(p0, p1, p2, q0, q1, q2, C)
        a0, a1, a2 = _cayley(0.5 * h * w0, 0.5 * h * w1, 0.5 * h * w2, p0, p1, p2)
        b0, b1, b2 = _cayley(0.5 * h * w3, 0.5 * h * w4, 0.5 * h * w5, q0, q1, q2)
        w0, w1, w2, w3, w4, w5 = _omega(a0, a1, a2, b0, b1, b2, C)
        y0[i], y1[i], y2[i] = _cayley(h * w0, h * w1, h * w2, p0, p1, p2)
        y3[i], y4[i], y5[i] = _cayley(h * w3, h * w4, h * w5, q0, q1, q2)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _angles(zi, r):
    """θ = zi·r, and (sin θ, 1 - cos θ) by the series (valid for θ² ≤ SERIES_MAX_THETA2)."""
    th = zi * r
    t2 = th * th
    sr, cr = _sin_vers_series(min(t2, SERIES_MAX_THETA2))
    return th * sr, t2 * cr


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _noise_pass(y0, y1, y2, y3, y4, y5, m, fw, z, SX, a, b, exact):
    """exp(-X_j ΔW_j) on each particle of a block: Π₊ rotated by θ₊ = z·r₊ about n₊ and Π₋ by
    θ₋ = z·r₋ about n₋, with (n₊, r₊, n₋, r₋) = a (forward order) or b (backward), each
    (n₊₀, n₊₁, n₊₂, r₊, n₋₀, n₋₁, n₋₂, r₋).  ``exact``: some angle of the block is beyond the
    series, whose sines and versines are then taken from SX (a slower loop)."""
    if exact:
        for i in range(m):
            f, zi = fw[i], z[i]
            u0, u1, u2, ru, v0, v1, v2, rv = a if f else b
            sp, cp = _angles(zi, ru)
            sm, cm = _angles(zi, rv)
            if SX[4, i] != 0.0:
                sp, cp, sm, cm = SX[0, i], SX[1, i], SX[2, i], SX[3, i]
            y0[i], y1[i], y2[i] = _rodrigues(u0, u1, u2, sp, cp, y0[i], y1[i], y2[i])
            y3[i], y4[i], y5[i] = _rodrigues(v0, v1, v2, sm, cm, y3[i], y4[i], y5[i])
    else:
        for i in range(m):
            f, zi = fw[i], z[i]
            u0, u1, u2, ru, v0, v1, v2, rv = a if f else b
            sp, cp = _angles(zi, ru)
            sm, cm = _angles(zi, rv)
            y0[i], y1[i], y2[i] = _rodrigues(u0, u1, u2, sp, cp, y0[i], y1[i], y2[i])
            y3[i], y4[i], y5[i] = _rodrigues(v0, v1, v2, sm, cm, y3[i], y4[i], y5[i])


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def so4_strang(Y, nsteps, dt, G, gvec, K, sig, rng):
    """Half drift (midpoint), the Ninomiya–Victoir composition of the exact flows exp(-X_i ΔW_i)
    (both spheres, the same ΔW_i) in a random order, half drift.  Weak order 2.

    Arguments as :func:`so4_lie_trotter`; per particle and step one uniform, then k normals."""
    n = Y.shape[0]
    k = sig.shape[0]
    if n == 0:
        return
    h = 0.5 * dt
    C = _coefficients(G, gvec, K)
    Up, rp = _unit_axes(sig[:, :3], 1.0)
    Um, rm = _unit_axes(sig[:, 3:], 1.0)
    S = np.empty((6, n))
    for i in range(n):
        for c in range(6):
            S[c, i] = Y[i, c]
    B, fw, Z, SX, nbig = _draw_buffers(n, k)
    for _ in range(nsteps):
        for lo in range(0, n, B):
            m = min(B, n - lo)
            _draw_block(rng, m, k, -math.sqrt(dt), rp, rm, fw, Z, SX, nbig)
            y0, y1, y2 = S[0, lo:lo + m], S[1, lo:lo + m], S[2, lo:lo + m]
            y3, y4, y5 = S[3, lo:lo + m], S[4, lo:lo + m], S[5, lo:lo + m]
            _drift_pass(y0, y1, y2, y3, y4, y5, m, h, C)
            for jj in range(k):
                jb = k - 1 - jj
                _noise_pass(y0, y1, y2, y3, y4, y5, m, fw, Z[jj], SX[:, jj],
                            (Up[jj, 0], Up[jj, 1], Up[jj, 2], rp[jj], Um[jj, 0], Um[jj, 1], Um[jj, 2], rm[jj]),
                            (Up[jb, 0], Up[jb, 1], Up[jb, 2], rp[jb], Um[jb, 0], Um[jb, 1], Um[jb, 2], rm[jb]), nbig[jj] > 0)
            _drift_pass(y0, y1, y2, y3, y4, y5, m, h, C)
    for i in range(n):
        for c in range(6):
            Y[i, c] = S[c, i]
