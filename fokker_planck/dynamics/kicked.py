"""The periodically kicked damped rigid body (paper §5.5) and a common-noise driver (paper §5.3).

**The kicked map.**  The noise of the SDE (docs/maths.md §3, dΠ = (ω dt - σ ∘ dW) × Π) is
replaced by kicks, dW → Σ_n δ(t - nT): between kicks the deterministic damped rigid body

    dΠ/dt = f(Π) = Π × Ω + θ Π × (Π × Ω),    Ω = I⁻¹Π                              (K.1)

(energy-decreasing Casimir bracket, dh/dt = -θ|Π × Ω|²), and at t = nT the kick

    Π ← R Π,    R = exp(-σ̂)  (σ̂ v = σ × v),                                        (K.2)

(``flow_sign = -1`` replaces f by -f: the paper's (RB-diss) as printed, energy-increasing, the
package's SDE with h → -h, docs/maths.md §13.5; its stable equilibria are the maximum-energy poles).
The paper's own kick, from dΠ + Π × σ ∘ dW = 0, is the inverse rotation exp(σ̂) (``sign=-1`` in
:meth:`KickedRigidBody.paper`); with it A⁻ lies around -(1, 1, 1), where the paper puts it.

the SDE's exact noise rotation with ΔW = 1: the rotation by the angle ‖σ‖ about -σ/‖σ‖.
So ‖σ‖ is the rotation angle when σ = ‖σ‖ u with u a *unit* vector, u = (1, 1, 1)/√3 for the
paper's direction (the paper's "σ = ‖σ‖(1, 1, 1)" has norm √3‖σ‖; :meth:`KickedRigidBody.paper`
uses the unit direction).  The stroboscopic map is F = R ∘ Φ_T, Φ_T the flow of (K.1) over one
period, computed by ``substeps`` classical RK4 steps (error O(h⁴), h = T/substeps) followed by
the projection Π ← cΠ/|Π| back onto the sphere S²_c (which keeps the order and makes every
state exactly an orbit point; the kick is an exact rotation, the Rodrigues matrix).

**Exponents.**  Tangent vectors V (two per body, tangent to S²_c) follow the exact derivative of
the discrete map: RK4 of the variational equation dV/dt = Df(Π) V alongside (K.1) (the RK4 map's
own Jacobian, since RK4 commutes with linearisation), the projection's derivative
(c/|Π|)(𝟙 - n nᵀ), and R V for the kick; after each period V is re-orthonormalised
(Gram–Schmidt) and log of the diagonal of R accumulated.  After ``transient`` kicks the
per-body exponents are λ_j = Σ log R_jj / (kicks · T) (per unit time; per kick for T = 1).  The
window is cut into ``blocks`` time blocks; error bars come from the spread of the block means
(batch means) and of the bodies on the same attractor, whichever is larger.

**Attractors.**  After the transient the bodies' last ``window`` positions are clustered:
bodies whose points come within ``cluster_tol`` (cells of that size, neighbours joined) belong to
the same attractor.  Each body's period p is the least p ≤ ``max_period`` with
|F^p(Π) - Π| < ``period_tol`` over the window.  A⁺ is the attractor continued from the stable
equilibrium (the minimum-energy pole ±c e_k, k = argmax I) where the flow and the kick rotate in
the same sense about the outward normal, A⁻ the one continued from the other pole (paper §5.5):
two seed bodies start at the poles.

**Common noise.**  :func:`common_noise_lie_trotter` advances many bodies by the sampler's
Lie–Trotter step (:func:`fokker_planck.sampling.kernels.rotations.so3_lie_trotter`: Cayley drift rotation by
dt·ω(Π), then the exact rotation exp(-ξ̂), ξ = Σ_i σ_i ΔW_i) with the *same* increments ΔW for
every body: one realisation of the random dynamical system, whose pullback image of a set is
the random attractor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from fokker_planck.checks import integer, real
from fokker_planck.errors import InvalidParameterError, InvalidTypeError, SolverError
from fokker_planck.systems.model import HeavyTop, Model
from fokker_planck.sampling.kernels.rotations import _act, _act_cayley, _cayley, _ht_coefficients, _ht_generator, _omega, _rotate, _so3_coefficients

__all__ = [
    "KickedRigidBody",
    "kick_rotation",
    "KickedOrbit",
    "kicked_map",
    "KickedLyapunovResult",
    "kicked_lyapunov",
    "Attractor",
    "KickedAttractors",
    "kicked_attractors",
    "CommonNoiseResult",
    "common_noise_lie_trotter",
    "common_noise_heavy_top",
]


def kick_rotation(kick) -> np.ndarray:
    """R = exp(-σ̂) (3, 3) for the kick vector σ (3,): the rotation by ‖σ‖ about -σ/‖σ‖ (Rodrigues)."""
    s = np.asarray(kick, dtype=float)
    if s.shape != (3,) or not np.all(np.isfinite(s)):
        raise InvalidParameterError(f"kick must be a finite vector of shape (3,), got {kick!r}")
    a = -s
    phi = float(np.linalg.norm(a))
    if not math.isfinite(phi):
        raise InvalidParameterError(f"kick must have a finite angle |kick|, got |kick| = {phi} for {kick!r}")
    if phi == 0.0:
        return np.eye(3)
    n = a / phi
    N = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
    return np.eye(3) + math.sin(phi) * N + (1.0 - math.cos(phi)) * (N @ N)


@dataclass(frozen=True)
class KickedRigidBody:
    """The kicked damped rigid body (module docstring): ``inertia`` (3,) > 0, ``theta`` ≥ 0,
    ``kick`` σ (3,), ``period`` T > 0, ``radius`` c > 0, ``substeps`` RK4 steps per period;
    ``flow_sign`` +1 (the flow (K.1)) or -1 (its reversal -f: the paper's printed sign)."""

    inertia: np.ndarray
    theta: float
    kick: np.ndarray
    period: float = 1.0
    radius: float = 1.0
    substeps: int = 100
    flow_sign: float = 1.0

    def __post_init__(self) -> None:
        I = np.asarray(self.inertia, dtype=float)
        if I.shape != (3,) or not np.all(np.isfinite(I)) or np.any(I <= 0):
            raise InvalidParameterError(f"inertia must be three positive finite moments, got {self.inertia!r}")
        k = np.asarray(self.kick, dtype=float)
        if k.shape != (3,) or not np.all(np.isfinite(k)):
            raise InvalidParameterError(f"kick must be a finite vector of shape (3,), got {self.kick!r}")
        for name, v in (("inertia", I), ("kick", k)):
            v = v.copy()
            v.setflags(write=False)
            object.__setattr__(self, name, v)
        object.__setattr__(self, "theta", real("theta", self.theta, minimum=0.0))
        object.__setattr__(self, "period", real("period", self.period, minimum=0.0, strict=True))
        object.__setattr__(self, "radius", real("radius", self.radius, minimum=0.0, strict=True))
        object.__setattr__(self, "substeps", integer("substeps", self.substeps, minimum=1))
        if isinstance(self.flow_sign, bool) or self.flow_sign not in (1, -1):
            raise InvalidParameterError(f"flow_sign must be +1 or -1, got {self.flow_sign!r}")
        object.__setattr__(self, "flow_sign", float(self.flow_sign))

    @classmethod
    def paper(cls, kick_norm: float, *, sign: float = 1.0, substeps: int = 100, flow_sign: float = 1.0) -> "KickedRigidBody":
        """Paper §5.5: I = (1, 2, 3), θ = 0.2, T = 1, c = 1, σ = sign·‖σ‖(1, 1, 1)/√3 (‖σ‖ = rotation angle);
        ``flow_sign = -1, sign = -1`` is the paper's equation taken literally (printed dissipation sign, kick
        Π ← exp(σ̂)Π from dΠ + Π × σ ∘ dW = 0)."""
        kick_norm = real("kick_norm", kick_norm, minimum=0.0)
        if sign not in (1.0, -1.0):
            raise InvalidParameterError(f"sign must be +1 or -1, got {sign!r}")
        return cls(inertia=np.array([1.0, 2.0, 3.0]), theta=0.2, kick=sign * kick_norm * np.ones(3) / math.sqrt(3.0),
                   period=1.0, radius=1.0, substeps=substeps, flow_sign=flow_sign)

    @property
    def rotation(self) -> np.ndarray:
        """The kick's rotation matrix R = exp(-σ̂) (3, 3)."""
        return kick_rotation(self.kick)

    def drift(self, P: np.ndarray) -> np.ndarray:
        """f(Π) of (K.1) at states P (..., 3)."""
        P = np.asarray(P, dtype=float)
        W = self.flow_sign * P / self.inertia
        c = np.cross(P, W)
        return c + self.theta * np.cross(P, c)

    def poles(self) -> tuple[np.ndarray, np.ndarray]:
        """(A⁺ pole, A⁻ pole): the stable equilibria ±c e_k (the minimum-energy axis k = argmax I; with
        ``flow_sign = -1`` the maximum-energy axis k = argmin I), the first where the flow's linearisation
        and the kick rotate in the same sense about the outward normal."""
        k = int(np.argmax(self.inertia) if self.flow_sign > 0 else np.argmin(self.inertia))
        e = np.zeros(3)
        e[k] = self.radius
        # the flow's rotation sense about the outward normal n at n: n·(u × Df u) + n·(w × Df w)
        n = e / self.radius
        u = np.roll(n, 1)
        w = np.cross(n, u)
        eps = 1e-6
        s = 0.0
        for v in (u, w):
            Jv = (self.drift(e + eps * v) - self.drift(e - eps * v)) / (2 * eps)
            s += float(n @ np.cross(v, Jv))
        kick_sense = -float(self.kick @ n)  # the kick rotates about -σ
        same_at_plus = s * kick_sense > 0
        return (e.copy(), -e) if same_at_plus else (-e, e.copy())


# ---------------------------------------------------------------------------------------------
# compiled kernels
# ---------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _f(p0, p1, p2, a0, a1, a2, th):
    """f(Π) = c + θ Π × c, c = Π × AΠ."""
    w0, w1, w2 = a0 * p0, a1 * p1, a2 * p2
    c0, c1, c2 = p1 * w2 - p2 * w1, p2 * w0 - p0 * w2, p0 * w1 - p1 * w0
    return (c0 + th * (p1 * c2 - p2 * c1), c1 + th * (p2 * c0 - p0 * c2), c2 + th * (p0 * c1 - p1 * c0))


@njit(cache=True, inline="always")
def _df(p0, p1, p2, v0, v1, v2, a0, a1, a2, th):
    """Df(Π) v = d + θ (v × c + Π × d), c = Π × AΠ, d = v × AΠ + Π × Av."""
    w0, w1, w2 = a0 * p0, a1 * p1, a2 * p2
    c0, c1, c2 = p1 * w2 - p2 * w1, p2 * w0 - p0 * w2, p0 * w1 - p1 * w0
    u0, u1, u2 = a0 * v0, a1 * v1, a2 * v2
    d0 = v1 * w2 - v2 * w1 + p1 * u2 - p2 * u1
    d1 = v2 * w0 - v0 * w2 + p2 * u0 - p0 * u2
    d2 = v0 * w1 - v1 * w0 + p0 * u1 - p1 * u0
    e0 = v1 * c2 - v2 * c1 + p1 * d2 - p2 * d1
    e1 = v2 * c0 - v0 * c2 + p2 * d0 - p0 * d2
    e2 = v0 * c1 - v1 * c0 + p0 * d1 - p1 * d0
    return d0 + th * e0, d1 + th * e1, d2 + th * e2


@njit(cache=True)
def _periods(P, V, logs, nkicks, nsub, h, a, th, R, radius, tangent):
    """``nkicks`` periods of F = R ∘ Proj ∘ RK4^nsub for every body of P (n, 3), in place; with
    ``tangent`` also V (n, 2, 3) by the exact derivative, Gram–Schmidt after each period, the logs
    of its diagonal added to logs (n, 2)."""
    a0, a1, a2 = a[0], a[1], a[2]
    for i in range(P.shape[0]):
        p = np.empty(3)
        p[0], p[1], p[2] = P[i, 0], P[i, 1], P[i, 2]
        v = np.empty((2, 3))
        if tangent:
            for j in range(2):
                for c in range(3):
                    v[j, c] = V[i, j, c]
        for _ in range(nkicks):
            for _s in range(nsub):
                p0, p1, p2 = p[0], p[1], p[2]
                k10, k11, k12 = _f(p0, p1, p2, a0, a1, a2, th)
                q0, q1, q2 = p0 + 0.5 * h * k10, p1 + 0.5 * h * k11, p2 + 0.5 * h * k12
                k20, k21, k22 = _f(q0, q1, q2, a0, a1, a2, th)
                r0, r1, r2 = p0 + 0.5 * h * k20, p1 + 0.5 * h * k21, p2 + 0.5 * h * k22
                k30, k31, k32 = _f(r0, r1, r2, a0, a1, a2, th)
                s0, s1, s2 = p0 + h * k30, p1 + h * k31, p2 + h * k32
                k40, k41, k42 = _f(s0, s1, s2, a0, a1, a2, th)
                if tangent:
                    for j in range(2):
                        v0, v1, v2 = v[j, 0], v[j, 1], v[j, 2]
                        l10, l11, l12 = _df(p0, p1, p2, v0, v1, v2, a0, a1, a2, th)
                        l20, l21, l22 = _df(q0, q1, q2, v0 + 0.5 * h * l10, v1 + 0.5 * h * l11, v2 + 0.5 * h * l12, a0, a1, a2, th)
                        l30, l31, l32 = _df(r0, r1, r2, v0 + 0.5 * h * l20, v1 + 0.5 * h * l21, v2 + 0.5 * h * l22, a0, a1, a2, th)
                        l40, l41, l42 = _df(s0, s1, s2, v0 + h * l30, v1 + h * l31, v2 + h * l32, a0, a1, a2, th)
                        v[j, 0] = v0 + h / 6.0 * (l10 + 2.0 * l20 + 2.0 * l30 + l40)
                        v[j, 1] = v1 + h / 6.0 * (l11 + 2.0 * l21 + 2.0 * l31 + l41)
                        v[j, 2] = v2 + h / 6.0 * (l12 + 2.0 * l22 + 2.0 * l32 + l42)
                p[0] = p0 + h / 6.0 * (k10 + 2.0 * k20 + 2.0 * k30 + k40)
                p[1] = p1 + h / 6.0 * (k11 + 2.0 * k21 + 2.0 * k31 + k41)
                p[2] = p2 + h / 6.0 * (k12 + 2.0 * k22 + 2.0 * k32 + k42)
            # projection onto S²_c and its derivative (c/|p|)(1 - n nᵀ)
            nr = math.sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
            n0, n1, n2 = p[0] / nr, p[1] / nr, p[2] / nr
            if tangent:
                g = radius / nr
                for j in range(2):
                    dd = n0 * v[j, 0] + n1 * v[j, 1] + n2 * v[j, 2]
                    v[j, 0] = g * (v[j, 0] - dd * n0)
                    v[j, 1] = g * (v[j, 1] - dd * n1)
                    v[j, 2] = g * (v[j, 2] - dd * n2)
            p0, p1, p2 = radius * n0, radius * n1, radius * n2
            # the kick
            p[0] = R[0, 0] * p0 + R[0, 1] * p1 + R[0, 2] * p2
            p[1] = R[1, 0] * p0 + R[1, 1] * p1 + R[1, 2] * p2
            p[2] = R[2, 0] * p0 + R[2, 1] * p1 + R[2, 2] * p2
            if tangent:
                for j in range(2):
                    v0, v1, v2 = v[j, 0], v[j, 1], v[j, 2]
                    v[j, 0] = R[0, 0] * v0 + R[0, 1] * v1 + R[0, 2] * v2
                    v[j, 1] = R[1, 0] * v0 + R[1, 1] * v1 + R[1, 2] * v2
                    v[j, 2] = R[2, 0] * v0 + R[2, 1] * v1 + R[2, 2] * v2
                # Gram–Schmidt
                r11 = math.sqrt(v[0, 0] ** 2 + v[0, 1] ** 2 + v[0, 2] ** 2)
                for c in range(3):
                    v[0, c] /= r11
                dd = v[0, 0] * v[1, 0] + v[0, 1] * v[1, 1] + v[0, 2] * v[1, 2]
                for c in range(3):
                    v[1, c] -= dd * v[0, c]
                r22 = math.sqrt(v[1, 0] ** 2 + v[1, 1] ** 2 + v[1, 2] ** 2)
                for c in range(3):
                    v[1, c] /= r22
                logs[i, 0] += math.log(r11)
                logs[i, 1] += math.log(r22)
        P[i, 0], P[i, 1], P[i, 2] = p[0], p[1], p[2]
        if tangent:
            for j in range(2):
                for c in range(3):
                    V[i, j, c] = v[j, c]


@njit(cache=True)
def _common_noise_lt(P, xi, dt, A, bvec, Km):
    """Lie–Trotter steps with common rotation vectors xi (nsteps, 3) = Σ_i σ_i ΔW_i: for every body
    Π ← cay(dt ω(Π)) Π, then Π ← exp(-ξ̂) Π (the operations of so3_lie_trotter)."""
    C = _so3_coefficients(A, bvec, Km)
    for s in range(xi.shape[0]):
        x0, x1, x2 = xi[s, 0], xi[s, 1], xi[s, 2]
        for i in range(P.shape[0]):
            p0, p1, p2 = P[i, 0], P[i, 1], P[i, 2]
            o0, o1, o2 = _omega(p0, p1, p2, C)
            p0, p1, p2 = _cayley(dt * o0, dt * o1, dt * o2, p0, p1, p2)
            p0, p1, p2 = _rotate(-x0, -x1, -x2, p0, p1, p2)
            P[i, 0], P[i, 1], P[i, 2] = p0, p1, p2


@njit(cache=True)
def _common_noise_ht(X, xi, dt, A, mgchi, theta, casimir_kind):
    """Heavy-top Lie–Trotter steps with common generators xi (nsteps, 6) = (Σ σ_i ΔW_i, Σ η_i ΔW_i):
    the Cayley drift action, then the exact action of -xi (the operations of heavy_top_lie_trotter)."""
    H = _ht_coefficients(A, mgchi, theta, casimir_kind)
    for s in range(xi.shape[0]):
        for i in range(X.shape[0]):
            P0, P1, P2, G0, G1, G2 = X[i, 0], X[i, 1], X[i, 2], X[i, 3], X[i, 4], X[i, 5]
            x0, x1, x2, u0, u1, u2 = _ht_generator(P0, P1, P2, G0, G1, G2, H)
            P0, P1, P2, G0, G1, G2 = _act_cayley(x0, x1, x2, u0, u1, u2, dt, P0, P1, P2, G0, G1, G2)
            P0, P1, P2, G0, G1, G2 = _act(-xi[s, 0], -xi[s, 1], -xi[s, 2], -xi[s, 3], -xi[s, 4], -xi[s, 5], 1.0, P0, P1, P2, G0, G1, G2)
            X[i, 0], X[i, 1], X[i, 2], X[i, 3], X[i, 4], X[i, 5] = P0, P1, P2, G0, G1, G2


# ---------------------------------------------------------------------------------------------
# the kicked map
# ---------------------------------------------------------------------------------------------
def _check_system(system) -> KickedRigidBody:
    if not isinstance(system, KickedRigidBody):
        raise InvalidTypeError(f"system must be a KickedRigidBody, got {type(system).__name__}")
    return system


def _initial_states(system: KickedRigidBody, initial, bodies, seed) -> np.ndarray:
    """(N, 3) states on S²_c: an array (checked on the sphere to 1e-9 relative) or 'uniform' (``bodies``, ``seed``)."""
    if isinstance(initial, str):
        if initial != "uniform":
            raise InvalidParameterError(f"initial must be 'uniform' or an array (N, 3), got {initial!r}")
        bodies = integer("bodies", bodies, minimum=1)
        seed = integer("seed", seed, minimum=0)
        rng = np.random.default_rng(seed)
        X = rng.standard_normal((bodies, 3))
        return system.radius * X / np.linalg.norm(X, axis=1, keepdims=True)
    X = np.array(initial, dtype=float, ndmin=2)
    if X.ndim != 2 or X.shape[1] != 3 or X.shape[0] < 1 or not np.all(np.isfinite(X)):
        raise InvalidParameterError(f"initial must be a finite array of shape (N, 3), got shape {X.shape}")
    r = np.linalg.norm(X, axis=1)
    bad = np.abs(r - system.radius) > 1e-9 * system.radius
    if np.any(bad):
        raise InvalidParameterError(f"initial states must lie on the sphere |Π| = {system.radius:g}; state {int(np.argmax(bad))} has |Π| = {r[bad][0]:.12g}")
    return np.ascontiguousarray(X)


def _advance(system: KickedRigidBody, P, V, logs, kicks, tangent):
    h = system.period / system.substeps
    a = np.ascontiguousarray(system.flow_sign / system.inertia)  # f is linear in A = I⁻¹: -f is A → -A
    _periods(P, V, logs, kicks, system.substeps, h, a, float(system.theta), np.ascontiguousarray(system.rotation), float(system.radius), tangent)
    finite = np.isfinite(P).all() and (not tangent or (np.isfinite(V).all() and np.isfinite(logs).all()))
    if not finite:
        c, amax = system.radius, float(np.max(np.abs(a)))
        rate = c * amax * (1.0 + system.theta * c)  # |Df| ~ |Ω| (1 + θ|Π|) on S²_c
        raise SolverError(f"the kicked map produced non-finite states: RK4 with h = period / substeps = "
                          f"{system.period:g} / {system.substeps} = {h:.3g} does not resolve the flow (its rate "
                          f"is about c·max(1/I)·(1 + θc) = {rate:.3g}, h·rate = {h * rate:.3g}; RK4 needs it "
                          "below about 2.8); raise substeps or lower period or theta")


@dataclass(frozen=True)
class KickedOrbit:
    """The outcome of :func:`kicked_map`: ``final`` (N, 3) after ``kicks`` periods; ``snapshots``
    (m, N, 3) at the kicks ``snapshot_kicks`` (m,) (states just after the kick, t = nT)."""

    final: np.ndarray = field(repr=False)
    snapshots: np.ndarray = field(repr=False)
    snapshot_kicks: np.ndarray
    kicks: int


def kicked_map(system: KickedRigidBody, initial, *, kicks: int, snapshot_every: int = 0, bodies: int | None = None,
               seed: int = 0) -> KickedOrbit:
    """Iterate the stroboscopic map F (module docstring) ``kicks`` times on the bodies ``initial``
    ((N, 3) on S²_c, or "uniform" with ``bodies`` and ``seed``); every ``snapshot_every`` kicks
    (0: none) the states are kept."""
    system = _check_system(system)
    kicks = integer("kicks", kicks, minimum=0)
    every = integer("snapshot_every", snapshot_every, minimum=0)
    P = _initial_states(system, initial, bodies, seed).copy()
    dummyV, dummyL = np.zeros((1, 2, 3)), np.zeros((1, 2))
    snaps, at = [], []
    done = 0
    while done < kicks:
        step = kicks - done if every == 0 else min(every, kicks - done)
        _advance(system, P, dummyV, dummyL, step, False)
        done += step
        if every and done % every == 0:
            snaps.append(P.copy())
            at.append(done)
    S = np.array(snaps) if snaps else np.zeros((0,) + P.shape)
    return KickedOrbit(final=P, snapshots=S, snapshot_kicks=np.array(at, dtype=int), kicks=kicks)


# ---------------------------------------------------------------------------------------------
# exponents
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class KickedLyapunovResult:
    """The outcome of :func:`kicked_lyapunov`: ``per_body`` (N, 2) exponents per unit time (λ₁, λ₂
    in Gram–Schmidt order) over the window of ``kicks`` periods after ``transient``; ``block_means``
    (N, blocks, 2) the same over each of ``blocks`` equal time blocks; ``final`` (N, 3) the states at
    the end, ``window`` (W, N, 3) the states after each of the last W kicks."""

    per_body: np.ndarray = field(repr=False)
    block_means: np.ndarray = field(repr=False)
    final: np.ndarray = field(repr=False)
    window: np.ndarray = field(repr=False)
    transient: int
    kicks: int
    blocks: int
    period: float

    def summary(self, index=None) -> tuple[np.ndarray, np.ndarray]:
        """(mean (2,), standard error (2,)) of the exponents over the bodies ``index`` (default all):
        the larger of the CLT error over bodies and the batch-means error of the bodies' mean over the blocks."""
        idx = slice(None) if index is None else np.asarray(index)
        lam = self.per_body[idx]
        B = self.block_means[idx].mean(axis=0)  # (blocks, 2)
        n = lam.shape[0]
        se_bodies = lam.std(axis=0, ddof=1) / math.sqrt(n) if n > 1 else np.zeros(2)
        se_blocks = B.std(axis=0, ddof=1) / math.sqrt(B.shape[0]) if B.shape[0] > 1 else np.zeros(2)
        return lam.mean(axis=0), np.maximum(se_bodies, se_blocks)


def kicked_lyapunov(system: KickedRigidBody, initial="uniform", *, transient: int, kicks: int, blocks: int = 10,
                    window: int = 0, bodies: int | None = None, seed: int = 0) -> KickedLyapunovResult:
    """Both exponents of the stroboscopic map per body (module docstring); ``kicks`` must be a
    multiple of ``blocks``; the last ``window`` (≤ kicks) states are kept."""
    system = _check_system(system)
    transient = integer("transient", transient, minimum=0)
    kicks = integer("kicks", kicks, minimum=1)
    blocks = integer("blocks", blocks, minimum=1)
    window = integer("window", window, minimum=0)
    if kicks % blocks:
        raise InvalidParameterError(f"kicks = {kicks} must be a multiple of blocks = {blocks}")
    if window > kicks:
        raise InvalidParameterError(f"window = {window} must not exceed kicks = {kicks}")
    from fokker_planck.dynamics.lyapunov import tangent_basis

    P = _initial_states(system, initial, bodies, seed).copy()
    V = tangent_basis(P)
    logs = np.zeros((P.shape[0], 2))
    if transient:
        _advance(system, P, V, logs, transient, True)
    per = kicks // blocks
    BM = np.zeros((P.shape[0], blocks, 2))
    W = []
    w0 = kicks - window  # the window's first kick (counted in the accumulation)
    for b in range(blocks):
        logs[:] = 0.0
        pre = max(0, min(per, w0 - b * per))
        if pre:
            _advance(system, P, V, logs, pre, True)
        for _ in range(per - pre):
            _advance(system, P, V, logs, 1, True)
            W.append(P.copy())
        BM[:, b] = logs / (per * system.period)
    return KickedLyapunovResult(per_body=BM.mean(axis=1), block_means=BM, final=P,
                                window=np.array(W) if W else np.zeros((0,) + P.shape),
                                transient=transient, kicks=kicks, blocks=blocks, period=system.period)


# ---------------------------------------------------------------------------------------------
# attractors
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Attractor:
    """One cluster of bodies after the transient: ``bodies`` their indices; ``kind`` one of
    "fixed point", "period p", "invariant circle" (top exponent within 2 standard errors + ``zero_tol``
    of 0), "chaotic" (top exponent above that), "not settled" (aperiodic with a negative exponent);
    ``period`` p (0 when aperiodic); ``points`` (p, 3) the cycle for periodic kinds; ``centroid`` (3,);
    ``exponents`` (2,) and ``standard_errors`` (2,) (:meth:`KickedLyapunovResult.summary`);
    ``label`` "A+", "A-", "A+=A-" or "other"."""

    bodies: np.ndarray = field(repr=False)
    kind: str
    period: int
    points: np.ndarray
    centroid: np.ndarray
    exponents: np.ndarray
    standard_errors: np.ndarray
    label: str

    @property
    def top(self) -> float:
        return float(self.exponents[0])


@dataclass(frozen=True)
class KickedAttractors:
    """The outcome of :func:`kicked_attractors`: ``attractors`` (largest first); ``labels`` (N,) the
    attractor index of each body (the first two bodies are the A⁺ and A⁻ pole seeds, the rest the
    initial conditions ``initial``); ``initial`` (N, 3); ``basin_fractions`` {label: fraction of the
    non-seed bodies}; ``lyapunov`` the run."""

    attractors: tuple
    labels: np.ndarray = field(repr=False)
    initial: np.ndarray = field(repr=False)
    basin_fractions: dict
    lyapunov: KickedLyapunovResult = field(repr=False)
    message: str

    def by_label(self, label: str) -> Attractor | None:
        for a in self.attractors:
            if a.label == label or (label in ("A+", "A-") and a.label == "A+=A-"):
                return a
        return None


class _UnionFind:
    def __init__(self, n):
        self.p = list(range(n))

    def find(self, i):
        while self.p[i] != i:
            self.p[i] = self.p[self.p[i]]
            i = self.p[i]
        return i

    def union(self, i, j):
        ri, rj = self.find(i), self.find(j)
        if ri != rj:
            self.p[max(ri, rj)] = min(ri, rj)


def _cluster(W: np.ndarray, tol: float) -> np.ndarray:
    """Labels (N,) of bodies whose window points (Wn, N, 3) share a cell of size tol or neighbouring cells."""
    Wn, N, _ = W.shape
    uf = _UnionFind(N)
    cells = np.floor(W / tol).astype(np.int64).reshape(-1, 3)
    owner = np.tile(np.arange(N), Wn)
    first: dict = {}
    for key, b in zip(map(tuple, cells), owner):
        f = first.setdefault(key, b)
        if f != b:
            uf.union(f, b)
    offs = [(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1) if (i, j, k) > (0, 0, 0)]
    for key, b in list(first.items()):
        for o in offs:
            nb = first.get((key[0] + o[0], key[1] + o[1], key[2] + o[2]))
            if nb is not None:
                uf.union(b, nb)
    roots = np.array([uf.find(i) for i in range(N)])
    _, lab = np.unique(roots, return_inverse=True)
    return lab


def _body_periods(W: np.ndarray, max_period: int, tol: float) -> np.ndarray:
    """The least period p ≤ max_period of each body over the window (Wn, N, 3) (0: none)."""
    Wn, N, _ = W.shape
    out = np.zeros(N, dtype=int)
    for p in range(1, min(max_period, Wn - 1) + 1):
        d = np.max(np.linalg.norm(W[p:] - W[:-p], axis=2), axis=0)
        hit = (out == 0) & (d < tol)
        out[hit] = p
    return out


def kicked_attractors(system: KickedRigidBody, initial="uniform", *, bodies: int | None = 200, seed: int = 0,
                      transient: int = 1000, kicks: int = 500, blocks: int = 10, window: int = 60,
                      max_period: int = 12, period_tol: float = 1e-6, cluster_tol: float = 0.05,
                      zero_tol: float = 2e-3) -> KickedAttractors:
    """The attractors of the stroboscopic map reached from ``initial`` (plus the two pole seeds),
    their kinds, top exponents with error bars, A⁺/A⁻ labels and basins (module docstring)."""
    system = _check_system(system)
    X0 = _initial_states(system, initial, bodies, seed)
    plus, minus = system.poles()
    X = np.vstack([plus, minus, X0])
    res = kicked_lyapunov(system, X, transient=transient, kicks=kicks, blocks=blocks, window=window)
    lab = _cluster(res.window, real("cluster_tol", cluster_tol, minimum=0.0, strict=True))
    per = _body_periods(res.window, integer("max_period", max_period, minimum=1), real("period_tol", period_tol, minimum=0.0, strict=True))
    order = np.argsort(-np.bincount(lab), kind="stable")
    new = np.empty_like(order)
    new[order] = np.arange(order.size)
    lab = new[lab]
    atts = []
    for k in range(order.size):
        idx = np.flatnonzero(lab == k)
        lam, se = res.summary(idx)
        ps = per[idx]
        if np.all(ps == ps[0]) and ps[0] > 0:
            p = int(ps[0])
            kind = "fixed point" if p == 1 else f"period {p}"
            pts = res.window[-p:, idx[0]].copy()
        else:
            p = 0
            pts = np.zeros((0, 3))
            if lam[0] > 2 * se[0] + zero_tol:
                kind = "chaotic"
            elif abs(lam[0]) <= 2 * se[0] + zero_tol:
                kind = "invariant circle"
            else:
                kind = "not settled"
        has_p, has_m = 0 in idx, 1 in idx
        label = "A+=A-" if has_p and has_m else "A+" if has_p else "A-" if has_m else "other"
        atts.append(Attractor(bodies=idx, kind=kind, period=p, points=pts, centroid=res.window[:, idx].reshape(-1, 3).mean(axis=0),
                              exponents=lam, standard_errors=se, label=label))
    rest = lab[2:]
    fr = {}
    for a_i, a in enumerate(atts):
        fr[a.label if a.label != "other" else f"other{a_i}"] = float(np.mean(rest == a_i))
    msg = (f"{X.shape[0]} bodies ({X0.shape[0]} + 2 pole seeds), transient {transient} kicks, exponents over {kicks} kicks in {blocks} blocks, "
           f"clusters of the last {window} states at tolerance {cluster_tol:g}: " +
           "; ".join(f"{a.label}: {a.kind}, λ1 = {a.top:.4f} ± {a.standard_errors[0]:.1e}, {a.bodies.size} bodies" for a in atts))
    return KickedAttractors(attractors=tuple(atts), labels=lab, initial=X, basin_fractions=fr, lyapunov=res, message=msg)


# ---------------------------------------------------------------------------------------------
# common noise
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CommonNoiseResult:
    """The outcome of :func:`common_noise_lie_trotter`: ``final`` (N, 3); ``snapshots`` {step: (N, 3)};
    ``increments`` (steps, k) the Brownian increments ΔW used (the same for every body)."""

    final: np.ndarray = field(repr=False)
    snapshots: dict = field(repr=False)
    increments: np.ndarray = field(repr=False)
    dt: float


def common_noise_lie_trotter(model: Model, initial: np.ndarray, *, dt: float, steps: int, seed: int | None = None,
                             increments: np.ndarray | None = None, snapshot_steps=()) -> CommonNoiseResult:
    """Advance the bodies ``initial`` (N, 3) by ``steps`` Lie–Trotter steps of ``model``'s SDE, all
    driven by ONE noise path: ``increments`` (steps, k) ΔW_i (k = the model's noise rank), or drawn
    from ``numpy.random.default_rng(seed)`` as N(0, dt).  States are kept after the steps in
    ``snapshot_steps``."""
    if not isinstance(model, Model):
        raise InvalidTypeError(f"model must be a Model (so(3)), got {type(model).__name__}")
    coeffs = model.omega_coefficients()
    if coeffs is None:
        raise InvalidParameterError("the common-noise driver needs a quadratic Hamiltonian (omega_coefficients)")
    dt = real("dt", dt, minimum=0.0, strict=True)
    steps = integer("steps", steps, minimum=0)
    sig = np.ascontiguousarray(model.noise.vectors, dtype=float)
    k = sig.shape[0]
    if increments is None:
        if seed is None:
            raise InvalidParameterError("give either increments (steps, k) or a seed")
        dW = np.random.default_rng(integer("seed", seed, minimum=0)).standard_normal((steps, k)) * math.sqrt(dt)
    else:
        dW = np.array(increments, dtype=float)
        if dW.shape != (steps, k) or not np.all(np.isfinite(dW)):
            raise InvalidParameterError(f"increments must be finite of shape (steps, k) = ({steps}, {k}), got {dW.shape}")
    P = np.array(initial, dtype=float, order="C", copy=True)
    if P.ndim != 2 or P.shape[1] != 3:
        raise InvalidParameterError(f"initial must have shape (N, 3), got {P.shape}")
    xi = np.ascontiguousarray(dW @ sig)  # (steps, 3)
    A, b, K = (np.ascontiguousarray(c, dtype=float) for c in coeffs)
    marks = sorted({integer("snapshot step", s, minimum=0) for s in snapshot_steps})
    if marks and marks[-1] > steps:
        raise InvalidParameterError(f"snapshot steps must be ≤ steps = {steps}, got {marks[-1]}")
    snaps = {}
    done = 0
    for m in marks + [steps]:
        if m > done:
            _common_noise_lt(P, xi[done:m], dt, A, b, K)
            done = m
        if m in marks:
            snaps[m] = P.copy()
    return CommonNoiseResult(final=P, snapshots=snaps, increments=dW, dt=dt)


def common_noise_heavy_top(model: HeavyTop, initial: np.ndarray, *, dt: float, steps: int, seed: int,
                           snapshot_steps=()) -> CommonNoiseResult:
    """The heavy top's Lie–Trotter step (:func:`fokker_planck.sampling.kernels.rotations.heavy_top_lie_trotter`) for the
    bodies ``initial`` (N, 6) = (Π, Γ), all driven by one noise path ΔW ~ N(0, dt) from ``default_rng(seed)``."""
    if not isinstance(model, HeavyTop):
        raise InvalidTypeError(f"model must be a HeavyTop, got {type(model).__name__}")
    dt = real("dt", dt, minimum=0.0, strict=True)
    steps = integer("steps", steps, minimum=0)
    k = model.sigma.shape[0]
    dW = np.random.default_rng(integer("seed", seed, minimum=0)).standard_normal((steps, k)) * math.sqrt(dt)
    xi = np.ascontiguousarray(np.hstack([dW @ model.sigma, dW @ model.eta])) if k else np.zeros((steps, 6))
    X = np.array(initial, dtype=float, order="C", copy=True)
    if X.ndim != 2 or X.shape[1] != 6:
        raise InvalidParameterError(f"initial must have shape (N, 6), got {X.shape}")
    marks = sorted({integer("snapshot step", s, minimum=0) for s in snapshot_steps})
    snaps, done = {}, 0
    args = (np.ascontiguousarray(model.inverse_inertia), np.ascontiguousarray(model.mg * model.chi), float(model.theta),
            0 if model.casimir == "Pi.Gamma" else 1)
    for m in marks + [steps]:
        if m > done:
            _common_noise_ht(X, xi[done:m], dt, *args)
            done = m
        if m in marks:
            snaps[m] = X.copy()
    return CommonNoiseResult(final=X, snapshots=snaps, increments=dW, dt=dt)
