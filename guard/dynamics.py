"""Two-link rigid-arm dynamics (docs/design.md §1), shared by the guard, baselines, plant and FMUs.

The numba kernels take the lumped model vector ``[a, b, d, g1, g2]`` of
:meth:`guard.params.ArmParams.model_vector` and plain floats, so the guard's whole
search can run inside one compiled call. :class:`TwoLinkArm` is the numpy API over them.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .layout import P_A, P_B, P_D, P_G1, P_G2, P_MI11, P_MI12, P_MI22
from .params import ArmParams

__all__ = ["TwoLinkArm", "mass_matrix", "bias", "forward", "inverse", "zoh_step", "zoh_step_d",
           "coarse_step", "coarse_step_sc", "coarse_error", "local_accel", "forward_kinematics",
           "posture_grid"]


@njit(cache=True, inline="always")
def mass_matrix(m, q2):
    """Inertia matrix entries ``(M11, M12, M22)`` at joint-2 angle ``q2``."""
    return mass_matrix_c(m, math.cos(q2))


@njit(cache=True, inline="always")
def mass_matrix_c(m, c2):
    """:func:`mass_matrix` from ``c2 = cos q2``."""
    return m[P_A] + 2.0 * m[P_B] * c2, m[P_D] + m[P_B] * c2, m[P_D]


@njit(cache=True, inline="always")
def bias(m, q1, q2, dq1, dq2):
    """``h = C(q, dq) dq + G(q)`` [N·m]."""
    s = math.sin(q2)
    c12 = math.cos(q1 + q2)
    h1 = -m[P_B] * s * (2.0 * dq1 * dq2 + dq2 * dq2) + m[P_G1] * math.cos(q1) + m[P_G2] * c12
    h2 = m[P_B] * s * dq1 * dq1 + m[P_G2] * c12
    return h1, h2


@njit(cache=True, inline="always")
def bias_sc(m, s1, c1, s2, c2, dq1, dq2):
    """:func:`bias` from the sines and cosines of the joint angles."""
    c12 = c1 * c2 - s1 * s2
    h1 = -m[P_B] * s2 * (2.0 * dq1 * dq2 + dq2 * dq2) + m[P_G1] * c1 + m[P_G2] * c12
    h2 = m[P_B] * s2 * dq1 * dq1 + m[P_G2] * c12
    return h1, h2


@njit(cache=True, inline="always")
def solve2(m11, m12, m22, r1, r2):
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


@njit(cache=True)
def forward(m, q1, q2, dq1, dq2, t1, t2):
    """Joint accelerations ``M⁻¹ (τ − h)`` [rad/s²]."""
    m11, m12, m22 = mass_matrix(m, q2)
    h1, h2 = bias(m, q1, q2, dq1, dq2)
    return solve2(m11, m12, m22, t1 - h1, t2 - h2)


@njit(cache=True)
def inverse(m, q1, q2, dq1, dq2, a1, a2):
    """Torques ``M a + h`` [N·m] realizing accelerations ``a``."""
    m11, m12, m22 = mass_matrix(m, q2)
    h1, h2 = bias(m, q1, q2, dq1, dq2)
    return m11 * a1 + m12 * a2 + h1, m12 * a1 + m22 * a2 + h2


@njit(cache=True)
def zoh_step(m, q1, q2, dq1, dq2, t1, t2, dt, nsub):
    """Integrate the continuous dynamics over ``dt`` under a held torque (RK4, ``nsub`` sub-steps).

    Returns ``(q1, q2, dq1, dq2, q1_lo, q1_hi, q2_lo, q2_hi)``: the end state and the range of
    each joint position over the sub-step grid (to catch a mid-step excursion).
    """
    return zoh_step_d(m, q1, q2, dq1, dq2, t1, t2, dt, nsub, 0.0, 0.0)


@njit(cache=True, inline="always")
def _rk4(m, q1, q2, dq1, dq2, t1, t2, h, d1, d2):
    """One RK4 sub-step of length ``h`` under the held torque, ``d`` added to the
    acceleration; returns the new ``(q1, q2, dq1, dq2)``."""
    s1 = math.sin(q1)
    c1 = math.cos(q1)
    s2 = math.sin(q2)
    c2 = math.cos(q2)
    a1, a2 = _forward_sc(m, s1, c1, s2, c2, dq1, dq2, t1, t2)
    return _rk4_sc(m, q1, q2, dq1, dq2, t1, t2, h, d1, d2, a1, a2, s1, c1, s2, c2)


#: Largest angle step [rad] whose sine and cosine :func:`_turn` takes from its series.
_TURN_MAX = 0.03


@njit(cache=True, inline="always")
def _turn(x, s, c, e):
    """``(sin, cos)`` of ``x + e`` from ``s = sin x``, ``c = cos x``.

    An RK4 stage sits a fraction of a sub-step from its start, so ``|e|`` is a few mrad:
    the angle-addition formula with the series of ``sin e`` and ``cos e`` to the terms of
    order 7 and 8 is exact to far below a rounding of ``s`` or ``c`` (the first term left
    out is ``< 0.03⁹/9! < 1e-19``), at a fraction of the cost of two library calls. Larger
    steps call the library."""
    if abs(e) > _TURN_MAX:
        return math.sin(x + e), math.cos(x + e)
    e2 = e * e
    se = e * (1.0 - e2 / 6.0 * (1.0 - e2 / 20.0 * (1.0 - e2 / 42.0)))
    ce = 1.0 - e2 / 2.0 * (1.0 - e2 / 12.0 * (1.0 - e2 / 30.0 * (1.0 - e2 / 56.0)))
    return s * ce + c * se, c * ce - s * se


@njit(cache=True, inline="always")
def _forward_sc(m, s1, c1, s2, c2, dq1, dq2, t1, t2):
    """:func:`forward` from the sines and cosines of the joint angles."""
    m11, m12, m22 = mass_matrix_c(m, c2)
    h1, h2 = bias_sc(m, s1, c1, s2, c2, dq1, dq2)
    return solve2(m11, m12, m22, t1 - h1, t2 - h2)


@njit(cache=True, inline="always")
def _stage(m, q1, q2, s1, c1, s2, c2, e1, e2, v1, v2, t1, t2, d1, d2):
    """The acceleration (``d`` added) at the stage ``(q + e, v)`` of an RK4 sub-step."""
    u1, w1 = _turn(q1, s1, c1, e1)
    u2, w2 = _turn(q2, s2, c2, e2)
    a1, a2 = _forward_sc(m, u1, w1, u2, w2, v1, v2, t1, t2)
    return a1 + d1, a2 + d2


@njit(cache=True, inline="always")
def _rk4_sc(m, q1, q2, dq1, dq2, t1, t2, h, d1, d2, a1, a2, s1, c1, s2, c2):
    """:func:`_rk4` given the model's acceleration ``a`` (without ``d``) and the sines and
    cosines at the start, which a caller that has them (the rollout's step, from β) passes
    on; the three later stages take theirs from them (:func:`_turn`): four library calls per
    sub-step, where each stage's own evaluation of the dynamics made four."""
    a1 += d1
    a2 += d2
    k1q1, k1q2, k1v1, k1v2 = dq1, dq2, a1, a2
    a1, a2 = _stage(m, q1, q2, s1, c1, s2, c2, 0.5 * h * k1q1, 0.5 * h * k1q2,
                    dq1 + 0.5 * h * k1v1, dq2 + 0.5 * h * k1v2, t1, t2, d1, d2)
    k2q1, k2q2, k2v1, k2v2 = dq1 + 0.5 * h * k1v1, dq2 + 0.5 * h * k1v2, a1, a2
    a1, a2 = _stage(m, q1, q2, s1, c1, s2, c2, 0.5 * h * k2q1, 0.5 * h * k2q2,
                    dq1 + 0.5 * h * k2v1, dq2 + 0.5 * h * k2v2, t1, t2, d1, d2)
    k3q1, k3q2, k3v1, k3v2 = dq1 + 0.5 * h * k2v1, dq2 + 0.5 * h * k2v2, a1, a2
    a1, a2 = _stage(m, q1, q2, s1, c1, s2, c2, h * k3q1, h * k3q2, dq1 + h * k3v1,
                    dq2 + h * k3v2, t1, t2, d1, d2)
    k4q1, k4q2, k4v1, k4v2 = dq1 + h * k3v1, dq2 + h * k3v2, a1, a2
    return (q1 + h / 6.0 * (k1q1 + 2 * k2q1 + 2 * k3q1 + k4q1),
            q2 + h / 6.0 * (k1q2 + 2 * k2q2 + 2 * k3q2 + k4q2),
            dq1 + h / 6.0 * (k1v1 + 2 * k2v1 + 2 * k3v1 + k4v1),
            dq2 + h / 6.0 * (k1v2 + 2 * k2v2 + 2 * k3v2 + k4v2))


@njit(cache=True)
def zoh_step_d(m, q1, q2, dq1, dq2, t1, t2, dt, nsub, d1, d2):
    """:func:`zoh_step` with a constant acceleration ``d`` [rad/s²] added to the dynamics'
    (the robust guard's worst-case plant, docs/design.md §11)."""
    h = dt / nsub
    lo1 = hi1 = q1
    lo2 = hi2 = q2
    for _ in range(nsub):
        q1, q2, dq1, dq2 = _rk4(m, q1, q2, dq1, dq2, t1, t2, h, d1, d2)
        lo1 = min(lo1, q1)
        hi1 = max(hi1, q1)
        lo2 = min(lo2, q2)
        hi2 = max(hi2, q2)
    return q1, q2, dq1, dq2, lo1, hi1, lo2, hi2


@njit(cache=True, inline="always")
def _monotone(v0, v1, ah):
    """A joint whose speed is ``v0`` and ``v1`` at the ends of a sub-step, with
    ``|q̈| ≤ a`` within it and ``ah = a H``, cannot reverse within it when both have one
    sign and ``|v0| + |v1| > a H`` (a reversal and back takes ``(|v0| + |v1|)/a``): its
    position is then monotone over the sub-step."""
    return (v0 > 0.0 and v1 > 0.0 and v0 + v1 > ah) or (v0 < 0.0 and v1 < 0.0 and v0 + v1 < -ah)


@njit(cache=True, inline="always")
def local_accel(m, q1, q2, v1, v2, t1, t2, H, amax, d1=0.0, d2=0.0):
    """Bounds ``(A1, A2)`` [rad/s²] on ``|q̈_i|`` over a held-torque sub-step of ``H`` from
    ``(q, v)``, each at most ``amax``.

    With ``τ = M a₀ + h`` held, ``a(t) − a₀ = M(t)⁻¹ ((M₀ − M(t)) a₀ + h₀ − h(t))``; over
    the sub-step ``|Δq_i| ≤ |v_i| H + a_max H²/2`` and ``|Δv_i| ≤ a_max H``, which bound the
    changes of ``M`` (``|∂M₁₁/∂q₂| ≤ 2|b|``, ``|∂M₁₂/∂q₂| ≤ |b|``), of gravity and of the
    Coriolis torque; ``|M⁻¹|`` is bounded by its largest entries over every posture
    (``P_MI*``). Near rest this is a few per cent of ``a_max``, where the reversal bound
    matters (:func:`coarse_step`). A constant ``d`` added to the acceleration (the
    worst-case plant's) is added to the bound; ``amax`` must then bound ``|q̈ + d|``.
    """
    a1, a2 = forward(m, q1, q2, v1, v2, t1, t2)
    return local_accel_from(m, q1, q2, v1, v2, H, amax, d1, d2, a1, a2)


@njit(cache=True, inline="always")
def local_accel_from(m, q1, q2, v1, v2, H, amax, d1, d2, a1, a2):
    """:func:`local_accel` given the model's acceleration ``a`` [rad/s²] under the held
    torque at ``(q, v)``."""
    b = abs(m[P_B])
    g1 = abs(m[P_G1])
    g2 = abs(m[P_G2])
    dv = amax * H
    # how far each joint moves over the sub-step [rad], and its fastest speed [rad/s]
    x1 = abs(v1) * H + 0.5 * dv * H
    x2 = abs(v2) * H + 0.5 * dv * H
    V1 = abs(v1) + dv
    V2 = abs(v2) + dv
    # torque change, per joint: (M0 − M(t)) a0, gravity, Coriolis
    u1 = (b * x2 * (2.0 * abs(a1) + abs(a2)) + g1 * x1 + g2 * (x1 + x2)
          + b * (x2 * (2.0 * V1 * V2 + V2 * V2)
                 + 2.0 * (dv * V2 + abs(v1) * dv) + dv * (V2 + abs(v2))))
    u2 = (b * x2 * abs(a1) + g2 * (x1 + x2) + b * (x2 * V1 * V1 + dv * (V1 + abs(v1))))
    A1 = abs(a1 + d1) + m[P_MI11] * u1 + m[P_MI12] * u2
    A2 = abs(a2 + d2) + m[P_MI12] * u1 + m[P_MI22] * u2
    return min(A1, amax), min(A2, amax)


@njit(cache=True)
def coarse_step(m, q1, q2, dq1, dq2, t1, t2, dt, ncoarse, nsub, amax, d1=0.0, d2=0.0):
    """:func:`zoh_step_d` on ``ncoarse`` RK4 sub-steps, its position range valid on the grid
    of ``nsub``: returns ``(q1, q2, dq1, dq2, q1_lo, q1_hi, q2_lo, q2_hi, padded)``.

    A plan margin holds ``a_max h²/8`` for ``h = dt/nsub``, the most a joint goes beyond
    the grid's points by reversing between them (docs/design.md §4.3). Over a coarse
    sub-step ``H`` a joint that cannot reverse (:func:`_monotone`, with the sub-step's own
    acceleration bound :func:`local_accel`) stays within its end points; one that may
    reverses by at most ``A H²/8``, of which the margin holds ``a_max h²/8``: the range is
    widened by the rest, and ``padded`` says so, so that a check it fails can be redone on
    the fine grid.
    """
    s1 = math.sin(q1)
    c1 = math.cos(q1)
    s2 = math.sin(q2)
    c2 = math.cos(q2)
    a1, a2 = _forward_sc(m, s1, c1, s2, c2, dq1, dq2, t1, t2)
    return coarse_step_sc(m, q1, q2, dq1, dq2, t1, t2, dt, ncoarse, nsub, amax, d1, d2, a1, a2,
                          s1, c1, s2, c2)


@njit(cache=True)
def coarse_step_sc(m, q1, q2, dq1, dq2, t1, t2, dt, ncoarse, nsub, amax, d1, d2, a1, a2,
                   s1, c1, s2, c2):
    """:func:`coarse_step` given the model's acceleration ``a`` [rad/s²] under ``t`` and the
    sines and cosines at the start (the rollout's step has them from β): each sub-step's one
    evaluation at its start serves both the position bound and RK4's first stage."""
    H = dt / ncoarse
    hf = dt / nsub
    # what the plan margin holds (the fine grid's reversal bound); |q̈ + d| ≤ amax + |d|
    base = amax * hf * hf / 8.0
    amax = amax + max(abs(d1), abs(d2))
    lo1 = hi1 = q1
    lo2 = hi2 = q2
    pad1 = 0.0
    pad2 = 0.0
    for k in range(ncoarse):
        if k > 0:
            s1 = math.sin(q1)
            c1 = math.cos(q1)
            s2 = math.sin(q2)
            c2 = math.cos(q2)
            a1, a2 = _forward_sc(m, s1, c1, s2, c2, dq1, dq2, t1, t2)
        A1, A2 = local_accel_from(m, q1, q2, dq1, dq2, H, amax, d1, d2, a1, a2)
        n1, n2, w1, w2 = _rk4_sc(m, q1, q2, dq1, dq2, t1, t2, H, d1, d2, a1, a2, s1, c1, s2, c2)
        if not _monotone(dq1, w1, A1 * H):
            pad1 = max(pad1, A1 * H * H / 8.0 - base)
        if not _monotone(dq2, w2, A2 * H):
            pad2 = max(pad2, A2 * H * H / 8.0 - base)
        q1, q2, dq1, dq2 = n1, n2, w1, w2
        lo1 = min(lo1, q1)
        hi1 = max(hi1, q1)
        lo2 = min(lo2, q2)
        hi2 = max(hi2, q2)
    return (q1, q2, dq1, dq2, lo1 - pad1, hi1 + pad1, lo2 - pad2, hi2 + pad2,
            pad1 > 0.0 or pad2 > 0.0)


#: Irrational steps of the Weyl sequence :func:`coarse_error` samples states with.
_WEYL = (0.7548776662466927, 0.5698402909980532, 0.4301597090019468, 0.6180339887498949,
         0.4142135623730950, 0.7320508075688772)


@njit(cache=True)
def coarse_error(m, qlo1, qhi1, qlo2, qhi2, vmax1, vmax2, tmax1, tmax2, dt, ncoarse, nsub,
                 n=32):
    """Largest difference ``(|Δq|, |Δv|)`` between :func:`zoh_step` on ``ncoarse`` and on
    ``nsub`` RK4 sub-steps, over ``n`` states and torques of a Weyl sequence filling the
    limits (a measured accuracy: the build picks the rollout's sub-steps with it)."""
    eq = 0.0
    ev = 0.0
    for k in range(1, n + 1):
        u = np.empty(6)
        for j in range(6):
            u[j] = (k * _WEYL[j]) % 1.0
        q1 = qlo1 + (qhi1 - qlo1) * u[0]
        q2 = qlo2 + (qhi2 - qlo2) * u[1]
        v1 = vmax1 * (2.0 * u[2] - 1.0)
        v2 = vmax2 * (2.0 * u[3] - 1.0)
        t1 = tmax1 * (2.0 * u[4] - 1.0)
        t2 = tmax2 * (2.0 * u[5] - 1.0)
        a = zoh_step(m, q1, q2, v1, v2, t1, t2, dt, ncoarse)
        b = zoh_step(m, q1, q2, v1, v2, t1, t2, dt, nsub)
        eq = max(eq, abs(a[0] - b[0]), abs(a[1] - b[1]))
        ev = max(ev, abs(a[2] - b[2]), abs(a[3] - b[3]))
    return eq, ev


@njit(cache=True, inline="always")
def forward_kinematics(l1, l2, q1, q2):
    """End-effector ``(x, y)`` [m]."""
    return (l1 * math.cos(q1) + l2 * math.cos(q1 + q2),
            l1 * math.sin(q1) + l2 * math.sin(q1 + q2))


def posture_grid(m, n: int = 73):
    """``(q2, M(q2))`` over ``n`` values of q2 in [−π, π]: M depends on q2 only, so bounds over
    all postures (the guard's default margins, the baselines' deceleration) scan this grid."""
    for q2 in np.linspace(-math.pi, math.pi, n):
        m11, m12, m22 = mass_matrix(m, q2)
        yield float(q2), np.array([[m11, m12], [m12, m22]])


class TwoLinkArm:
    """Numpy view of the dynamics of one :class:`ArmParams`.

    All methods take joint vectors of shape ``(2,)`` and return arrays of shape ``(2,)``
    or ``(2, 2)``.
    """

    def __init__(self, params: ArmParams):
        self.params = params
        self.m = params.model_vector()

    def M(self, q) -> np.ndarray:
        """Inertia matrix [kg·m²], shape (2, 2)."""
        m11, m12, m22 = mass_matrix(self.m, float(q[1]))
        return np.array([[m11, m12], [m12, m22]])

    def Cdq(self, q, dq) -> np.ndarray:
        """Coriolis/centrifugal torque ``C(q, dq) dq`` [N·m]."""
        s = math.sin(q[1])
        b = self.m[P_B]
        return np.array([-b * s * (2 * dq[0] * dq[1] + dq[1] ** 2), b * s * dq[0] ** 2])

    def G(self, q) -> np.ndarray:
        """Gravity torque [N·m]."""
        c12 = math.cos(q[0] + q[1])
        return np.array([self.m[P_G1] * math.cos(q[0]) + self.m[P_G2] * c12, self.m[P_G2] * c12])

    def forward_dynamics(self, q, dq, tau) -> np.ndarray:
        """Joint accelerations [rad/s²] under torque ``tau``."""
        return np.array(forward(self.m, float(q[0]), float(q[1]), float(dq[0]), float(dq[1]),
                                float(tau[0]), float(tau[1])))

    def inverse_dynamics(self, q, dq, ddq) -> np.ndarray:
        """Torque [N·m] giving accelerations ``ddq``."""
        return np.array(inverse(self.m, float(q[0]), float(q[1]), float(dq[0]), float(dq[1]),
                                float(ddq[0]), float(ddq[1])))

    def fk(self, q) -> np.ndarray:
        """End-effector position ``(x, y)`` [m]."""
        return np.array(forward_kinematics(self.params.l1, self.params.l2, float(q[0]), float(q[1])))
