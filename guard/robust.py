"""Declared uncertainty: the parameter box, the noise box and the worst-case plant
(docs/design.md §11).

The guard is told bounds on the arm's inertial parameters (``GuardParams.param_uncertainty``
and per-parameter ``<name>_min`` / ``<name>_max``) and on the measurement error
(``noise_q``, ``noise_dq``). Its plans are then integrated on a *worst-case plant*: at every
step the model's acceleration is shifted, joint by joint, by a bound on how far any plant in
the box (and the braking policy's response to any measurement in the noise box) can move it,
toward the limit the joint moves to. For one joint braking alone that shift is the worst
disturbance sequence there is (the braked joint's position is monotone in the disturbance);
what the coupling of two joints adds is not proven (§11).

Everything here is a bound computed by interval reasoning on the lumped coefficients
``[a, b, d, g1, g2]``, each monotone increasing in every physical parameter, so the box of
the lumped coefficients is the image of the box's two corners.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numba import njit

from .dynamics import forward, mass_matrix, zoh_step, zoh_step_d
from .layout import (P_B, P_BUF, P_CBRAKE, P_DEVPAD, P_DG1, P_DG2, P_DT, P_G1, P_G2, P_GRAV,
                     P_KBUF, P_NDQ, P_NQ, P_NSUB, P_QMAX, P_QMIN, P_RI1, P_RI2, P_RL1, P_RLC1,
                     P_RLC2, P_RM1, P_RM2, P_ROBUST, P_VDRIFT, P_VREST, P_XL1, P_XLC1, P_XLC2, P_XM1,
                     P_XM2)
from .tube import fill_tube
from .params import BOUND_NAMES, RELATIVE_NAMES, ArmParams, GuardParams

__all__ = ["param_box", "fill_robust", "model_deviation", "noise_deviation", "toward",
           "worst_step", "strict_shift", "buffer_push", "noise_shift", "target_noise",
           "rest_deviation", "drift_speed", "KBUF", "DEVIATION_PAD", "ETA"]

#: Position feedback of the robust braking policy inside a buffer, κ_b δt: with the braking
#: cap c = 1/4 the buffer's closed loop has the real roots 0.93 and 0.82, so its response to
#: a disturbance never overshoots (§11).
KBUF = 0.05
#: The least braking efficiency ``1 − ρ`` with which a plan may end drifting: ``ρ`` is the
#: part of β's braking acceleration the worst-case plant's deviation takes back
#: (:func:`guard.backup.settled`). A drifting joint's speed tends to ``r δt / (c (1 − ρ))``
#: (``r`` the push at rest), so a plan may end when it is below twice ``r δt / (c η)`` and
#: ``ρ ≤ 1 − η``; the buffers are sized for a joint entering at that speed, braked at ``η c``.
#: Plans with less efficiency run on until they are at rest or fail (§11). The self term of
#: ρ reaches ~0.6 on the paper arm and on randomized arms under a ±10 % box, so 1/2 left the
#: paper arm with parameters and noise declared unable to end any plan (held still, 1.3 rad
#: excess); 1/5 ends them, at buffers ~4× deeper.
ETA = 0.2
#: The deviation is bounded at the start of each step and held over it; it changes little
#: over one step, and this factor covers that change (measured, not proven: §11).
DEVIATION_PAD = 1.1
#: The first-order deviation bound is multiplied by ``1 + DEVPAD · s`` (``s`` the box's largest
#: relative radius) for the terms of second and higher order in the parameters
#: (:func:`model_deviation`; checked against dense sampling of the box, §11).
DEVPAD = 5.0


def param_box(arm: ArmParams, params: GuardParams) -> tuple[ArmParams, ArmParams]:
    """``(lo, hi)``: the corners of the declared parameter box around the model ``arm``.

    ``param_uncertainty`` u gives ``[p (1 − u), p (1 + u)]`` for the masses, centres of mass
    and inertias; ``<name>_min`` / ``<name>_max`` replace either end; lengths are exact
    unless bounded. ``ValueError`` when a bound excludes the model's own value.
    """
    u = params.param_uncertainty
    lo, hi = {}, {}
    for n in BOUND_NAMES:
        p = getattr(arm, n)
        r = u if n in RELATIVE_NAMES else 0.0
        lo[n] = p * (1 - r) if getattr(params, f"{n}_min") is None else getattr(params, f"{n}_min")
        hi[n] = p * (1 + r) if getattr(params, f"{n}_max") is None else getattr(params, f"{n}_max")
        if not lo[n] <= p <= hi[n]:
            raise ValueError(f"GuardParams: the model's {n} = {p:g} lies outside the declared "
                             f"bounds [{lo[n]:g}, {hi[n]:g}]")
    return replace(arm, **lo), replace(arm, **hi)


def _buffer_depth(dr: float, dt: float, c: float, kb: float) -> float:
    """Deepest excursion [rad] into a buffer of the one-joint recurrence: a joint entering
    at the fastest speed a plan may end drifting with, ``2 dr δt / c`` (``c`` the braking
    cap times the least braking efficiency :data:`ETA` such a plan allows), the disturbance
    ``dr`` [rad/s²] pushing on, the braking toward ``−κ_b y`` pushing back; ×1.25 (§11)."""
    v = 2.0 * dr * dt / c
    y = deepest = 0.0
    for _ in range(200000):
        a = -c * (v + kb / dt * y) / dt + dr
        v_new = v + a * dt
        y += 0.5 * (v + v_new) * dt
        v = v_new
        deepest = max(deepest, y)
        if abs(v) < 1e-12 and a * dt < 1e-12:
            break
    return 1.25 * deepest


def fill_robust(P: np.ndarray, arm: ArmParams, params: GuardParams,
                tube_cells: bool = True) -> None:
    """Write the uncertainty fields of the kernels' vector ``P`` (:mod:`guard.layout`);
    leaves them zero for the exact-model guard. ``tube_cells``: as
    :func:`guard.tube.fill_tube`'s ``cells``."""
    if not params.robust:
        return
    blo, bhi = param_box(arm, params)
    lo, hi = blo.model_vector(), bhi.model_vector()
    nom = arm.model_vector()
    P[P_ROBUST] = 1.0
    # the gravity coefficients are increasing in every parameter: exact bounds
    P[P_DG1], P[P_DG2] = np.maximum(hi - nom, nom - lo)[[P_G1, P_G2]] * (1 + 1e-12)
    P[P_GRAV] = arm.g
    P[P_XM1], P[P_XM2], P[P_XL1], P[P_XLC1], P[P_XLC2] = arm.m1, arm.m2, arm.l1, arm.lc1, arm.lc2
    for f, n in ((P_RM1, "m1"), (P_RM2, "m2"), (P_RL1, "l1"), (P_RLC1, "lc1"), (P_RLC2, "lc2"),
                 (P_RI1, "I1"), (P_RI2, "I2")):
        P[f] = max(getattr(bhi, n) - getattr(arm, n), getattr(arm, n) - getattr(blo, n))
    rel = max(P[f] / getattr(arm, n) for f, n in ((P_RM1, "m1"), (P_RM2, "m2"), (P_RL1, "l1"),
                                                  (P_RLC1, "lc1"), (P_RLC2, "lc2"), (P_RI1, "I1"),
                                                  (P_RI2, "I2")))
    P[P_DEVPAD] = 1.0 + DEVPAD * rel
    P[P_NQ] = params.noise_q
    P[P_NDQ] = params.noise_dq
    P[P_KBUF] = KBUF
    dt = P[P_DT]
    for i in range(2):
        # the largest disturbance at rest: the gravity error and the braking policy's answer
        # to the noise, over every posture
        dr = max(rest_deviation(P, q1, q2)[i]
                 for q1 in np.linspace(-math.pi, math.pi, 25) for q2 in np.linspace(-math.pi, math.pi, 25))
        P[P_BUF[i]] = _buffer_depth(dr, dt, ETA * P[P_CBRAKE], KBUF)
        # settled()'s speed bound at the worst posture (the grid's, ×1.25 for the postures
        # between): above it no posture lets a plan end drifting, so the deviations need
        # not be evaluated there
        P[P_VDRIFT[i]] = 1.25 * drift_speed(P, dr)
    fill_tube(P, arm, blo, bhi, params.delay_steps, tube_cells)


@njit(cache=True, inline="always")
def drift_speed(P, e0):
    """Fastest speed [rad/s] a joint may end a plan drifting with under a push at rest
    ``e0`` [rad/s²] (unpadded; padded here as the worst-case plant pads it): twice the drift
    speed ``e0 δt / (c η)`` of β at the least efficiency :data:`ETA` (:func:`guard.backup.settled`)."""
    return 2.0 * P[P_DT] * e0 * DEVIATION_PAD / (P[P_CBRAKE] * ETA)


@njit(cache=True)
def rest_deviation(P, q1, q2):
    """The worst-case plant's push at rest at ``q`` [rad/s²], per joint: the gravity error
    and the braking policy's answer to the noise (unpadded; :func:`worst_step` pads it)."""
    m1, m2 = model_deviation(P, q1, q2, 0.0, 0.0, 0.0, 0.0)
    n1, n2 = noise_deviation(P, q1, q2, 0.0, 0.0)
    return m1 + n1, m2 + n2


@njit(cache=True, inline="always")
def _solve_abs(m11, m12, m22, u1, u2):
    """``|M⁻¹ u|`` per joint (the model's ``M``)."""
    det = m11 * m22 - m12 * m12
    return abs(m22 * u1 - m12 * u2) / det, abs(m11 * u2 - m12 * u1) / det


@njit(cache=True)
def model_deviation(P, q1, q2, v1, v2, a1, a2):
    """Bound ``(e1, e2)`` [rad/s²] on ``|a_true − a|`` when a torque that gives the model the
    acceleration ``a`` at ``(q, v)`` acts on a plant of the box.

    ``a_true − a = −M_p⁻¹ ((M_p − M) a + h_p − h)``. To first order in the physical
    parameters ``p`` this is ``−Σ_k M⁻¹ (∂M/∂p_k a + ∂h/∂p_k) δp_k``; each parameter's term is
    bounded by its radius, through the *physical* parameters because the lumped coefficients
    move together (bounding ``a``, ``b``, ``d`` independently admits near-singular inertia
    matrices no plant of the box has, and deviations 30× the true ones). The result is
    multiplied by ``P_DEVPAD`` for the second-order terms: a bound checked against dense
    sampling of the box (``tests/test_robust.py``), not proven (docs/design.md §11).
    """
    c2 = math.cos(q2)
    s2 = math.sin(q2)
    c1 = math.cos(q1)
    c12 = math.cos(q1 + q2)
    m11, m12, m22 = mass_matrix(P, q2)
    g = P[P_GRAV]
    m1, m2, l1, lc1, lc2 = P[P_XM1], P[P_XM2], P[P_XL1], P[P_XLC1], P[P_XLC2]
    # torque per unit change of each lumped coefficient: ∂(M a + h)/∂(a, b, d, g1, g2)
    ua1 = a1
    ub1 = 2.0 * c2 * a1 + c2 * a2 - s2 * (2.0 * v1 * v2 + v2 * v2)
    ub2 = c2 * a1 + s2 * v1 * v1
    ud1 = a2
    ud2 = a1 + a2
    e1 = 0.0
    e2 = 0.0
    for k in range(7):
        # ∂(a, b, d, g1 / g, g2 / g)/∂p_k times the box's radius in p_k
        if k == 0:    # m1
            r, da, db, dd, dg1, dg2 = P[P_RM1], lc1 * lc1, 0.0, 0.0, lc1, 0.0
        elif k == 1:  # m2
            r, da, db, dd, dg1, dg2 = P[P_RM2], l1 * l1 + lc2 * lc2, l1 * lc2, lc2 * lc2, l1, lc2
        elif k == 2:  # l1
            r, da, db, dd, dg1, dg2 = P[P_RL1], 2.0 * m2 * l1, m2 * lc2, 0.0, m2, 0.0
        elif k == 3:  # lc1
            r, da, db, dd, dg1, dg2 = P[P_RLC1], 2.0 * m1 * lc1, 0.0, 0.0, m1, 0.0
        elif k == 4:  # lc2
            r, da, db, dd, dg1, dg2 = P[P_RLC2], 2.0 * m2 * lc2, m2 * l1, 2.0 * m2 * lc2, 0.0, m2
        elif k == 5:  # I1
            r, da, db, dd, dg1, dg2 = P[P_RI1], 1.0, 0.0, 0.0, 0.0, 0.0
        else:         # I2
            r, da, db, dd, dg1, dg2 = P[P_RI2], 1.0, 0.0, 1.0, 0.0, 0.0
        if r == 0.0:
            continue
        w1 = da * ua1 + db * ub1 + dd * ud1 + g * (dg1 * c1 + dg2 * c12)
        w2 = db * ub2 + dd * ud2 + g * dg2 * c12
        x1, x2 = _solve_abs(m11, m12, m22, w1, w2)
        e1 += r * x1
        e2 += r * x2
    return e1 * P[P_DEVPAD], e2 * P[P_DEVPAD]


@njit(cache=True)
def noise_deviation(P, q1, q2, a1, a2):
    """Bound ``(e1, e2)`` [rad/s²] on the acceleration error of the braking policy evaluated
    at a measurement within the noise box instead of the true state.

    Its target acceleration moves by ``c (n_dq + κ_b n_q)/δt`` per joint, which the torque
    ``M Δa*`` realizes on the plant up to the box's deviation (``M_p⁻¹ M ≈ I``); the model's
    ``M`` and ``G`` at a posture ``n_q`` off add a torque of at most ``2|b| n_q |a|`` and
    ``(|g1| + 2|g2|) n_q``, whose sign is unknown, through ``|M⁻¹|``.
    """
    nq = P[P_NQ]
    nv = P[P_NDQ]
    if nq == 0.0 and nv == 0.0:
        return 0.0, 0.0
    f = 1.0 + P[P_DEVPAD] * _rel_spread(P)
    da1 = f * target_noise(P, q1, 0)
    da2 = f * target_noise(P, q2, 1)
    m11, m12, m22 = mass_matrix(P, q2)
    gq = (abs(P[P_G1]) + 2.0 * abs(P[P_G2])) * nq
    t1 = 2.0 * abs(P[P_B]) * nq * (abs(a1) + abs(a2)) + gq
    t2 = 2.0 * abs(P[P_B]) * nq * abs(a1) + gq
    w11, w21 = _solve_abs(m11, m12, m22, 1.0, 0.0)
    w12, w22 = _solve_abs(m11, m12, m22, 0.0, 1.0)
    return da1 + f * (w11 * t1 + w12 * t2), da2 + f * (w21 * t1 + w22 * t2)


@njit(cache=True, inline="always")
def target_noise(P, q, i):
    """How far [rad/s²] a measurement error moves joint ``i``'s braking target
    ``−c (v − v*)/δt``: by ``c n_dq/δt``, and where the buffer's push ``v*`` acts (within
    ``n_q`` of it) by ``c κ_b n_q/δt²`` more."""
    dt = P[P_DT]
    nq = P[P_NQ]
    b = P[P_BUF[i]]
    near = q + nq > P[P_QMAX[i]] - b or q - nq < P[P_QMIN[i]] + b
    return P[P_CBRAKE] * (P[P_NDQ] + (P[P_KBUF] / dt * nq if near else 0.0)) / dt


@njit(cache=True, inline="always")
def _rel_spread(P):
    """Largest relative radius of the box's masses and inertias (sizes the plant's ``M⁻¹``
    against the model's for the small noise term)."""
    return max(P[P_RM1] / P[P_XM1], P[P_RM2] / P[P_XM2], P[P_RLC1] / P[P_XLC1],
               P[P_RLC2] / P[P_XLC2], P[P_RL1] / P[P_XL1]) * 3.0


@njit(cache=True, inline="always")
def toward(P, q, v, i, slow=0.0):
    """+1 or −1: the direction of joint ``i``'s limit that it moves to; at rest, or slower
    than ``slow`` [rad/s] (a speed the disturbance can reverse soon), the nearer one."""
    vt = max(P[P_VREST], slow)
    if v > vt:
        return 1.0
    if v < -vt:
        return -1.0
    return 1.0 if P[P_QMAX[i]] - q < q - P[P_QMIN[i]] else -1.0


@njit(cache=True, inline="always")
def buffer_push(P, q, i):
    """The robust braking policy's target speed [rad/s] of joint ``i`` at position ``q``:
    ``−κ_b/δt`` times its depth into the buffer at either limit (0 outside both)."""
    b = P[P_BUF[i]]
    up = max(0.0, q - (P[P_QMAX[i]] - b))
    lo = max(0.0, (P[P_QMIN[i]] + b) - q)
    return -P[P_KBUF] / P[P_DT] * (up - lo)


@njit(cache=True)
def worst_step(P, q1, q2, v1, v2, t1, t2, beta):
    """One held-torque step on the worst-case plant (:func:`zoh_step`'s tuple): the model's
    acceleration shifted by the deviation bound toward the limit each joint moves to;
    ``beta`` adds the braking policy's response to the noise. The exact model's step when
    no uncertainty is declared."""
    dt = P[P_DT]
    nsub = int(P[P_NSUB])
    if P[P_ROBUST] == 0.0:
        return zoh_step(P, q1, q2, v1, v2, t1, t2, dt, nsub)
    d1, d2 = worst_push(P, q1, q2, v1, v2, t1, t2, beta)
    return zoh_step_d(P, q1, q2, v1, v2, t1, t2, dt, nsub, d1, d2)


@njit(cache=True, inline="always")
def worst_push(P, q1, q2, v1, v2, t1, t2, beta):
    """The constant acceleration [rad/s²] :func:`worst_step` adds to the model's."""
    dt = P[P_DT]
    a1, a2 = forward(P, q1, q2, v1, v2, t1, t2)
    e1, e2 = model_deviation(P, q1, q2, v1, v2, a1, a2)
    if beta:
        n1, n2 = noise_deviation(P, q1, q2, a1, a2)
        e1 += n1
        e2 += n2
    # a joint slower than ten steps of the disturbance may yet be turned toward its nearer
    # limit: that is where it is pushed
    d1 = toward(P, q1, v1, 0, 10.0 * e1 * dt) * e1 * DEVIATION_PAD
    d2 = toward(P, q2, v2, 1, 10.0 * e2 * dt) * e2 * DEVIATION_PAD
    return d1, d2


@njit(cache=True)
def strict_shift(P, q1, q2, v1, v2, t1, t2, n1, n2, w1, w2, k):
    """The next state ``(n, w)`` of a step from ``(q, v)`` under ``t``, moved ``k`` more
    one-step deviation bounds (and two measurement errors) toward the limits: the margin a
    new action keeps so that the plan re-made from the state the plant really reaches,
    which is milder but not always by a plan that is itself milder, still passes (§11)."""
    if P[P_ROBUST] == 0.0 or k == 0.0:
        return n1, n2, w1, w2
    dt = P[P_DT]
    a1, a2 = forward(P, q1, q2, v1, v2, t1, t2)
    e1, e2 = model_deviation(P, q1, q2, v1, v2, a1, a2)
    s1 = toward(P, n1, w1, 0, 10.0 * e1 * dt)
    s2 = toward(P, n2, w2, 1, 10.0 * e2 * dt)
    nq = 2.0 * P[P_NQ]
    nv = 2.0 * P[P_NDQ]
    return (n1 + s1 * (nq + k * e1 * dt * dt), n2 + s2 * (nq + k * e2 * dt * dt),
            w1 + s1 * (nv + k * e1 * dt), w2 + s2 * (nv + k * e2 * dt))


@njit(cache=True, inline="always")
def noise_shift(P, q1, q2, v1, v2, k):
    """The state ``k`` measurement errors further toward the limit each joint moves to (at
    rest: the nearer): the worst true state of a measured one (``k = 1``), or of the next
    measurement after a predicted state (``k = 2``: the true state's error, then the next
    measurement's)."""
    nq = P[P_NQ] * k
    nv = P[P_NDQ] * k
    if nq == 0.0 and nv == 0.0:
        return q1, q2, v1, v2
    s1 = toward(P, q1, v1, 0)
    s2 = toward(P, q2, v2, 1)
    return q1 + s1 * nq, q2 + s2 * nq, v1 + s1 * nv, v2 + s2 * nv
