"""Rescheduling search (paper Section IV; docs/design.md §2, §4) in one numba call.

One guard step, from the measured state and the nominal torque:

1. *Predict, don't assume*: integrate the nominal torque (clipped) exactly over the step
   (zero-order hold, RK4); if that next state is certified, the nominal passes (mode 0).
2. Otherwise reschedule the next velocity ``w`` (the Euler velocity realized by the step
   torque ``τ = M (w − q̇)/δt + h``): best-first branch-and-bound over boxes of ``w``,
   ordered by the objective's exact lower bound on each box, starting from ``Q0`` (hull of
   the torque parallelogram ∩ velocity ∩ position limits). The next state of a box is the
   trapezoidal step (eq 7–8) plus an enclosure of its difference to the exact ZOH step,
   sampled at the corners of the torque box and inflated.
3. The first certified box popped is optimal; its best point is pushed toward the target by
   point bisection, then re-certified on the *exact* ZOH step before it is used (mode 1).
4. Line search between the backup plan's torque and the goal torque (mode 1): the backup
   torque is certified by the previous step's plan (docs/design.md §4), so a certified
   action exists at every step.
5. Else apply the backup torque anyway (mode 2, reported): position-aware braking, each
   joint as hard as the coupled limits allow.

"Certified" (:func:`accept`) means: the held step stays inside the limits and the backup
plan from the state it reaches is safe (:func:`guard.backup.rollout`), for every timing
the guard was told to cover.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .backup import accel_scales, backup_torque, fallback_torque, limit_weights, pick_accel, rollout, step_inside
from .certificate import (P_BUDGET, P_DT, P_EPS, P_KP, P_KV, P_MHARD, P_MSTOP, P_NSUB,
                          P_LSITER, P_MGRID, P_MSLACK, P_OBJ, P_QMAX1, P_QMIN1, P_REFINE, P_ROLLOUT,
                          P_TMAX1,
                          P_VMAX1, certify_state)
from .dynamics import bias, mass_matrix, solve2, zoh_step
from .interval import add, scale

MODE_NOMINAL, MODE_RESCHEDULED, MODE_FALLBACK, MODE_BAD_INPUT = 0, 1, 2, 3


@njit(cache=True, inline="always")
def _clip(x, lo, hi):
    return min(max(x, lo), hi)


@njit(cache=True)
def exact_check(P, q1, q2, dq1, dq2, t1, t2):
    """Certify the exact ZOH step under torque ``t`` (already within limits): 1, 0 or −1."""
    return check_step(P, zoh_step(P, q1, q2, dq1, dq2, t1, t2, P[P_DT], int(P[P_NSUB])))


@njit(cache=True)
def check_step(P, z):
    """:func:`exact_check` of an integrated step ``z`` (the tuple of :func:`zoh_step`)."""
    n1, n2, v1, v2, lo1, hi1, lo2, hi2 = z
    mh = P[P_MHARD]
    if (lo1 < P[P_QMIN1] + mh or hi1 > P[P_QMAX1] - mh
            or lo2 < P[P_QMIN1 + 2] + mh or hi2 > P[P_QMAX1 + 2] - mh):
        return -1
    return certify_state(P, n1, n1, n2, n2, v1, v1, v2, v2)


@njit(cache=True)
def computed_torque(P, q1, q2, dq1, dq2, qd1, qd2, dqd1, dqd2, ddqd1, ddqd2):
    """Nominal computed-torque law, eq 4, with the exact model (unclipped) [N·m]."""
    kp = P[P_KP]
    kv = P[P_KV]
    a1 = kp * (qd1 - q1) + kv * (dqd1 - dq1) + ddqd1
    a2 = kp * (qd2 - q2) + kv * (dqd2 - dq2) + ddqd2
    m11, m12, m22 = mass_matrix(P, q2)
    h1, h2 = bias(P, q1, q2, dq1, dq2)
    return m11 * a1 + m12 * a2 + h1, m12 * a1 + m22 * a2 + h2


@njit(cache=True)
def certify_box(P, q1, q2, dq1, dq2, m11, m12, m22, base1, base2,
                w1l, w1h, w2l, w2h, cq, cv):
    """F(Q) for a box of next Euler velocities ``[w1l, w1h] × [w2l, w2h]``.

    Includes the current-step torque (affine in ``w``, so its range over the box is exact)
    and the stopping path from the enclosed next state.
    """
    dt = P[P_DT]
    idt = 1.0 / dt
    for i in range(2):
        ma = (m11 if i == 0 else m12) * idt
        mb = (m12 if i == 0 else m22) * idt
        base = base1 if i == 0 else base2
        lo = base + min(ma * w1l, ma * w1h) + min(mb * w2l, mb * w2h)
        hi = base + max(ma * w1l, ma * w1h) + max(mb * w2l, mb * w2h)
        tm = P[P_TMAX1 + i]
        if lo > tm or hi < -tm:
            return -1
        if lo < -tm or hi > tm:
            return 0
    half = 0.5 * dt
    s1 = add(dq1, dq1, w1l, w1h)
    s2 = add(dq2, dq2, w2l, w2h)
    x1 = scale(half, s1[0], s1[1])
    x2 = scale(half, s2[0], s2[1])
    y1 = add(q1, q1, x1[0], x1[1])
    y2 = add(q2, q2, x2[0], x2[1])
    p1 = add(y1[0], y1[1], cq[0], cq[1])
    p2 = add(y2[0], y2[1], cq[2], cq[3])
    u1 = add(w1l, w1h, cv[0], cv[1])
    u2 = add(w2l, w2h, cv[2], cv[3])
    return certify_state(P, p1[0], p1[1], p2[0], p2[1], u1[0], u1[1], u2[0], u2[1])


@njit(cache=True)
def contract_torque(P, m11, m12, m22, base1, base2, l1, h1, l2, h2):
    """Shrink a box of ``w`` to the hull of its part where the step torque is within limits.

    The step torque is affine in ``w`` (``τ_i = base_i + (M_i1 w1 + M_i2 w2)/δt``), so each
    row bounds each coordinate given the other's range (a forward–backward contractor).
    Returns ``(l1, h1, l2, h2, nonempty)``.
    """
    idt = 1.0 / P[P_DT]
    for _ in range(2):
        for i in range(2):
            a = (m11 if i == 0 else m12) * idt
            c = (m12 if i == 0 else m22) * idt
            base = base1 if i == 0 else base2
            tm = P[P_TMAX1 + i]
            # a w1 ∈ [−tm, tm] − base − c [w2]
            if a != 0.0:
                rl = -tm - base - max(c * l2, c * h2)
                rh = tm - base - min(c * l2, c * h2)
                lo, hi = (rl / a, rh / a) if a > 0 else (rh / a, rl / a)
                l1 = max(l1, lo - 1e-15 * abs(lo))
                h1 = min(h1, hi + 1e-15 * abs(hi))
            if c != 0.0:
                rl = -tm - base - max(a * l1, a * h1)
                rh = tm - base - min(a * l1, a * h1)
                lo, hi = (rl / c, rh / c) if c > 0 else (rh / c, rl / c)
                l2 = max(l2, lo - 1e-15 * abs(lo))
                h2 = min(h2, hi + 1e-15 * abs(hi))
            if l1 > h1 or l2 > h2:
                return l1, h1, l2, h2, False
    return l1, h1, l2, h2, True


@njit(cache=True)
def _corrections(P, q1, q2, dq1, dq2, m11, m12, m22, h1, h2, tn1, tn2, zn):
    """Enclosure ``[cq1, cq2] × [cv1, cv2]`` of exact-ZOH minus trapezoidal next state.

    Sampled at the nominal torque (whose integrated step ``zn`` the caller has already) and
    the four corners of the torque box, then inflated (the difference is nearly affine in the
    torque; the exact re-check catches the rest).
    """
    dt = P[P_DT]
    nsub = int(P[P_NSUB])
    out = np.empty(8)
    out[0::2] = np.inf
    out[1::2] = -np.inf
    for k in range(5):
        if k == 4:
            t1, t2 = tn1, tn2
        else:
            t1 = P[P_TMAX1] * (1.0 if (k & 1) else -1.0)
            t2 = P[P_TMAX1 + 1] * (1.0 if (k & 2) else -1.0)
        a1, a2 = solve2(m11, m12, m22, t1 - h1, t2 - h2)
        w1 = dq1 + a1 * dt
        w2 = dq2 + a2 * dt
        if k == 4:
            n1, n2, v1, v2 = zn[0], zn[1], zn[2], zn[3]
        else:
            n1, n2, v1, v2, _, _, _, _ = zoh_step(P, q1, q2, dq1, dq2, t1, t2, dt, nsub)
        c = (n1 - (q1 + (dq1 + w1) * 0.5 * dt), n2 - (q2 + (dq2 + w2) * 0.5 * dt),
             v1 - w1, v2 - w2)
        for j in range(4):
            out[2 * j] = min(out[2 * j], c[j])
            out[2 * j + 1] = max(out[2 * j + 1], c[j])
    for j in range(4):
        lo = out[2 * j]
        hi = out[2 * j + 1]
        pad = 0.25 * (hi - lo) + 1e-12 + 1e-6 * max(abs(lo), abs(hi))
        out[2 * j] = lo - pad
        out[2 * j + 1] = hi + pad
    return out[0:4], out[4:8]


@njit(cache=True)
def _lb(wt1, wt2, l1, h1, l2, h2):
    e1 = _clip(wt1, l1, h1) - wt1
    e2 = _clip(wt2, l2, h2) - wt2
    return e1 * e1 + e2 * e2


@njit(cache=True)
def ray_candidate(P, q1, q2, dq1, dq2, cq, cv):
    """Next velocity keeping each joint on its current stopping ray (docs/design.md §3).

    The trapezoidal next state lands on the same phase-plane ray, so the rest of the stop
    is a sub-path of the one certified at the previous step. A joint already inside the
    stopping buffer (model error, noise) is aimed at the hard limit instead.
    Returns ``(w1, w2, in_buffer)``.
    """
    dt = P[P_DT]
    mh = P[P_MHARD]
    ms = mh + P[P_MSTOP]
    w = np.zeros(2)
    in_buffer = False
    for i in range(2):
        q = q1 if i == 0 else q2
        v = dq1 if i == 0 else dq2
        cqm = 0.5 * (cq[2 * i] + cq[2 * i + 1])
        cvm = 0.5 * (cv[2 * i] + cv[2 * i + 1])
        e = 0.0
        if v > 0.0:
            e = P[P_QMAX1 + 2 * i] - ms - q
            if e <= 0.0:
                in_buffer = True
                e = P[P_QMAX1 + 2 * i] - mh - q
        elif v < 0.0:
            e = q - P[P_QMIN1 + 2 * i] - ms
            if e <= 0.0:
                in_buffer = True
                e = q - P[P_QMIN1 + 2 * i] - mh
        if e > 0.0:
            lam = abs(v) / e
            s = 1.0 if v > 0.0 else -1.0
            # Solve v' = λ e' with e' = e − σ (v + w) δt/2 − σ c_q and v' = w + c_v.
            w[i] = (s * lam * (e - s * v * 0.5 * dt - s * cqm) - cvm) / (1.0 + lam * 0.5 * dt)
        else:
            w[i] = -cvm
        # A joint resting at (or inside) a stopping target must keep moving away from it
        # for every correction in the enclosure, or the next state is uncertifiable.
        if q >= P[P_QMAX1 + 2 * i] - ms and v <= 0.0:
            w[i] = min(w[i], -cv[2 * i + 1] - 1e-12)
        if q <= P[P_QMIN1 + 2 * i] + ms and v >= 0.0:
            w[i] = max(w[i], -cv[2 * i] + 1e-12)
    return w[0], w[1], in_buffer


@njit(cache=True)
def accept(P, q1, q2, dq1, dq2, t1, t2, xj, bj, timing, strict=True):
    """Is holding torque ``t`` over the next step certified? (docs/design.md §4)

    Guard (``P_ROLLOUT = 1``): the held step stays inside the limits and the backup plan
    from the state it reaches is safe (:func:`guard.backup.rollout`), when ``timing`` is 0
    (torque applied at once) or 1 (unknown); when the master applies ``t`` one step late
    (``timing`` 2 or 1): from ``xj`` (the state the pending torque leads to) the step under
    ``t`` stays inside and the lagged plan, starting with ``bj`` (the backup torque the
    guard outputs at ``xj``), is safe.
    Foil (``P_ROLLOUT = 0``): the exact step's end state has a certified stopping path.

    A new action (``strict``) must clear the margins by ``P_MSLACK`` more than the backup
    plan's own next torque does: the plan re-planned from the measured state, which the
    plant integrated a little differently, then still passes (docs/design.md §4.4).
    """
    if P[P_ROLLOUT] == 0.0:
        return exact_check(P, q1, q2, dq1, dq2, t1, t2) == 1
    sl = P[P_MSLACK] if strict else 0.0
    if timing != 2:
        ok, n1, n2, w1, w2 = step_inside(P, q1, q2, dq1, dq2, t1, t2, sl)
        if not ok:
            return False
        safe, _ = rollout(P, n1, n2, w1, w2, 0, 0.0, 0.0, sl)
        if not safe:
            return False
    if timing != 0:
        ok, n1, n2, w1, w2 = step_inside(P, xj[0], xj[1], xj[2], xj[3], t1, t2, sl)
        if not ok:
            return False
        safe, _ = rollout(P, n1, n2, w1, w2, 1, bj[0], bj[1], sl)
        if not safe:
            return False
    return True


@njit(cache=True)
def guard_kernel(P, q1, q2, dq1, dq2, tn1, tn2, qn1, qn2, pu1, pu2, timing):
    """One guard step. ``tn`` is the nominal torque [N·m] (unclipped), ``qn`` the reference
    position at ``t + δt`` [rad] (used by the paper's objective, eq 30), ``pu`` the torque
    the guard output at the previous step [N·m] (what a Jacobi master applies now),
    ``timing`` the master's ordering as far as known: 0 torque applied at once, 2 one step
    late, 1 unknown (certify both).

    Returns ``(tau1, tau2, mode, boxes, w1, w2)``.
    """
    dt = P[P_DT]
    idt = 1.0 / dt
    tm1 = P[P_TMAX1]
    tm2 = P[P_TMAX1 + 1]
    m11, m12, m22 = mass_matrix(P, q2)
    h1, h2 = bias(P, q1, q2, dq1, dq2)
    base1 = h1 - (m11 * dq1 + m12 * dq2) * idt
    base2 = h2 - (m12 * dq1 + m22 * dq2) * idt
    # The Jacobi world: where the pending torque takes the arm, and what the backup would
    # output there (the first torque of the lagged plan).
    xj = np.zeros(4)
    bj = np.zeros(2)
    if timing != 0 and P[P_ROLLOUT] != 0.0:
        zj = zoh_step(P, q1, q2, dq1, dq2, pu1, pu2, dt, int(P[P_NSUB]))
        xj[0], xj[1], xj[2], xj[3] = zj[0], zj[1], zj[2], zj[3]
        bj[0], bj[1] = backup_torque(P, xj[0], xj[1], xj[2], xj[3])

    tc1 = _clip(tn1, -tm1, tm1)
    tc2 = _clip(tn2, -tm2, tm2)
    a1, a2 = solve2(m11, m12, m22, tc1 - h1, tc2 - h2)
    if accept(P, q1, q2, dq1, dq2, tc1, tc2, xj, bj, timing):
        return tc1, tc2, MODE_NOMINAL, 0, dq1 + a1 * dt, dq2 + a2 * dt
    zn = zoh_step(P, q1, q2, dq1, dq2, tc1, tc2, dt, int(P[P_NSUB]))
    cq, cv = _corrections(P, q1, q2, dq1, dq2, m11, m12, m22, h1, h2, tc1, tc2, zn)

    # Q0: hull of the torque parallelogram (eq 13–14 done right), velocity and position limits.
    an1, an2 = solve2(m11, m12, m22, -h1, -h2)
    det = m11 * m22 - m12 * m12
    i11 = m22 / det
    i12 = -m12 / det
    i22 = m11 / det
    r1 = dt * (abs(i11) * tm1 + abs(i12) * tm2)
    r2 = dt * (abs(i12) * tm1 + abs(i22) * tm2)
    lo1 = dq1 + an1 * dt - r1
    hi1 = dq1 + an1 * dt + r1
    lo2 = dq2 + an2 * dt - r2
    hi2 = dq2 + an2 * dt + r2
    lo1 = max(lo1, -P[P_VMAX1] - cv[0])
    hi1 = min(hi1, P[P_VMAX1] - cv[1])
    lo2 = max(lo2, -P[P_VMAX1 + 1] - cv[2])
    hi2 = min(hi2, P[P_VMAX1 + 1] - cv[3])
    # Position (eq 32) and stopping target: a joint may end past its stopping target only
    # while it moves away from it, so each coordinate gets one bound per side.
    mh = P[P_MHARD]
    ms = mh + P[P_MSTOP]
    for i in range(2):
        qi = q1 if i == 0 else q2
        vi = dq1 if i == 0 else dq2
        top = 2.0 * (P[P_QMAX1 + 2 * i] - ms - qi - cq[2 * i + 1]) * idt - vi
        top = max(top - 1e-12 * (1.0 + abs(top)), -cv[2 * i + 1])
        top = min(top, 2.0 * (P[P_QMAX1 + 2 * i] - mh - qi - cq[2 * i + 1]) * idt - vi)
        bot = 2.0 * (P[P_QMIN1 + 2 * i] + ms - qi - cq[2 * i]) * idt - vi
        bot = min(bot + 1e-12 * (1.0 + abs(bot)), -cv[2 * i])
        bot = max(bot, 2.0 * (P[P_QMIN1 + 2 * i] + mh - qi - cq[2 * i]) * idt - vi)
        if i == 0:
            lo1 = max(lo1, bot)
            hi1 = min(hi1, top)
        else:
            lo2 = max(lo2, bot)
            hi2 = min(hi2, top)
    nonempty = False
    if lo1 <= hi1 and lo2 <= hi2:
        lo1, hi1, lo2, hi2, nonempty = contract_torque(P, m11, m12, m22, base1, base2,
                                                       lo1, hi1, lo2, hi2)

    if P[P_OBJ] == 0.0:
        e1, e2 = solve2(m11, m12, m22, tn1 - h1, tn2 - h2)
        wt1 = dq1 + dt * e1
        wt2 = dq2 + dt * e2
    else:
        # eq 30: the next trapezoidal position closest to the reference at t + δt.
        wt1 = 2.0 * (qn1 - q1) * idt - dq1
        wt2 = 2.0 * (qn2 - q2) * idt - dq2

    # Soft approach: never aim faster toward a stopping target than κ·e. With the step
    # e' = e − (v + w)δt/2 and w = κ e, the distance obeys e₊ = (1 − c) e − c e₋ with
    # c = κδt/2, whose roots are real and positive for c < 3 − 2√2 ≈ 0.17: the joint settles onto
    # its target monotonically instead of alternating ±v every step (the trapezoidal
    # step's Nyquist mode, which eq 30 alone excites at a limit).
    # κ = 0.2/δt also keeps the target stoppable by the backup plan (which, braking at
    # c = 1/4 of the speed per step, travels 3.5 v δt), measured to the plan's own margin.
    kap = 0.2 * idt
    if P[P_ROLLOUT] != 0.0:
        # aim a little inside the margin a new action must clear, so that a joint resting
        # at it is drawn back in rather than held on the boundary
        ms = max(ms, P[P_MGRID] + 4.0 * P[P_MSLACK])
    e_up1 = P[P_QMAX1] - ms - q1
    e_dn1 = q1 - P[P_QMIN1] - ms
    e_up2 = P[P_QMAX1 + 2] - ms - q2
    e_dn2 = q2 - P[P_QMIN1 + 2] - ms
    wt1 = max(min(wt1, kap * e_up1), -kap * e_dn1)
    wt2 = max(min(wt2, kap * e_up2), -kap * e_dn2)

    boxes = 0
    found = False
    b1 = 0.0
    b2 = 0.0
    best = np.inf
    yr1, yr2, in_buffer = ray_candidate(P, q1, q2, dq1, dq2, cq, cv)
    if nonempty and not in_buffer:
        # The ray point seeds the incumbent: the search then only has to beat it.
        boxes += 1
        if certify_box(P, q1, q2, dq1, dq2, m11, m12, m22, base1, base2,
                       yr1, yr1, yr2, yr2, cq, cv) == 1:
            found = True
            b1, b2 = yr1, yr2
            best = (yr1 - wt1) ** 2 + (yr2 - wt2) ** 2
    if nonempty:
        found, b1, b2, best, boxes = _branch_and_bound(
            P, q1, q2, dq1, dq2, m11, m12, m22, base1, base2, cq, cv,
            lo1, hi1, lo2, hi2, wt1, wt2, found, b1, b2, best, boxes)

    # The best action found so far (torque, next Euler velocity, objective).
    have = False
    bt1 = bt2 = bw1 = bw2 = 0.0
    bobj = np.inf
    if found:
        r1_, r2_, boxes = _refine(P, q1, q2, dq1, dq2, m11, m12, m22, base1, base2, cq, cv,
                                  _clip(wt1, lo1, hi1), _clip(wt2, lo2, hi2), b1, b2, boxes)
        for attempt in range(2):
            c1 = r1_ if attempt == 0 else b1
            c2 = r2_ if attempt == 0 else b2
            t1 = _clip(base1 + (m11 * c1 + m12 * c2) * idt, -tm1, tm1)
            t2 = _clip(base2 + (m12 * c1 + m22 * c2) * idt, -tm2, tm2)
            boxes += 1
            if accept(P, q1, q2, dq1, dq2, t1, t2, xj, bj, timing):
                have = True
                bt1, bt2, bw1, bw2 = t1, t2, c1, c2
                bobj = (c1 - wt1) ** 2 + (c2 - wt2) ** 2
                break
            if r1_ == b1 and r2_ == b2:
                break

    if P[P_ROLLOUT] == 0.0:
        # The foil: stay on the current stopping ray, certified as the paper would.
        if not have:
            t1 = _clip(base1 + (m11 * yr1 + m12 * yr2) * idt, -tm1, tm1)
            t2 = _clip(base2 + (m12 * yr1 + m22 * yr2) * idt, -tm2, tm2)
            Pr = P
            if in_buffer:
                Pr = P.copy()
                Pr[P_MSTOP] = 0.0
            if exact_check(Pr, q1, q2, dq1, dq2, t1, t2) == 1:
                return t1, t2, MODE_RESCHEDULED, boxes, yr1, yr2
    else:
        # Line search between the backup torque (certified through the previous step's
        # plan) and the goal torque: the most of the goal the plan allows.
        ub1, ub2 = backup_torque(P, q1, q2, dq1, dq2)
        boxes += 1
        if accept(P, q1, q2, dq1, dq2, ub1, ub2, xj, bj, timing, False):
            # The goal: the realizable acceleration nearest the target's, never pushing a
            # joint toward a limit to get another one closer (clipping each torque alone
            # would change the direction of the motion).
            ga = np.empty(2)
            ga[0] = (wt1 - dq1) * idt
            ga[1] = (wt2 - dq2) * idt
            sc1, sc2 = accel_scales(m11, m12, m22, tm1, tm2)
            wlo, whi = limit_weights(P, q1, q2, wt1, wt2, sc1, sc2)
            ga1, ga2 = pick_accel(m11, m12, m22, h1, h2, tm1, tm2, ga, ga, wlo, whi, np.zeros(2))
            g1 = _clip(m11 * ga1 + m12 * ga2 + h1, -tm1, tm1)
            g2 = _clip(m12 * ga1 + m22 * ga2 + h2, -tm2, tm2)
            slo = 0.0
            shi = 1.0
            for it in range(int(P[P_LSITER])):
                s = 1.0 if it == 0 else 0.5 * (slo + shi)
                boxes += 1
                if accept(P, q1, q2, dq1, dq2, ub1 + s * (g1 - ub1), ub2 + s * (g2 - ub2),
                          xj, bj, timing):
                    slo = s
                    if it == 0:
                        break
                else:
                    shi = s
            t1 = ub1 + slo * (g1 - ub1)
            t2 = ub2 + slo * (g2 - ub2)
            if slo < 1.0:
                # A joint blocked at its limit stops the line search for both: move each
                # joint's acceleration toward its goal alone, the other's kept.
                t1, t2, boxes = _coordinate_push(P, q1, q2, dq1, dq2, m11, m12, m22, h1, h2,
                                                 t1, t2, ga1, ga2, xj, bj, timing, boxes)
            e1, e2 = solve2(m11, m12, m22, t1 - h1, t2 - h2)
            c1 = dq1 + e1 * dt
            c2 = dq2 + e2 * dt
            obj = (c1 - wt1) ** 2 + (c2 - wt2) ** 2
            if obj < bobj:
                have = True
                bt1, bt2, bw1, bw2, bobj = t1, t2, c1, c2, obj
    if have:
        # within the limits by construction; the clip only removes a last-ulp rounding
        return _clip(bt1, -tm1, tm1), _clip(bt2, -tm2, tm2), MODE_RESCHEDULED, boxes, bw1, bw2

    # Fallback (mode 2): no torque is certified; the least overshoot the plans predict.
    t1, t2 = fallback_torque(P, q1, q2, dq1, dq2)
    return t1, t2, MODE_FALLBACK, boxes, 0.0, 0.0


@njit(cache=True)
def _coordinate_push(P, q1, q2, dq1, dq2, m11, m12, m22, h1, h2, t1, t2, ga1, ga2,
                     xj, bj, timing, boxes):
    """From a certified torque ``t``, bisect each joint's acceleration toward the goal's
    (``ga``), the other joint's acceleration held; only realizable, certified points are
    taken."""
    tm1 = P[P_TMAX1]
    tm2 = P[P_TMAX1 + 1]
    a1, a2 = solve2(m11, m12, m22, t1 - h1, t2 - h2)
    # the output is always a torque that was itself accepted (never re-derived from a1, a2)
    b1t, b2t = t1, t2
    for i in range(2):
        cur = a1 if i == 0 else a2
        goal = ga1 if i == 0 else ga2
        if cur == goal:
            continue
        lo = cur
        hi = goal
        for it in range(int(P[P_LSITER]) - 2):
            c = goal if it == 0 else 0.5 * (lo + hi)
            b1 = c if i == 0 else a1
            b2 = c if i == 1 else a2
            u1 = m11 * b1 + m12 * b2 + h1
            u2 = m12 * b1 + m22 * b2 + h2
            ok = abs(u1) <= tm1 and abs(u2) <= tm2
            boxes += 1
            if ok and accept(P, q1, q2, dq1, dq2, u1, u2, xj, bj, timing):
                lo = c
                b1t, b2t = u1, u2
                if it == 0:
                    break
            else:
                hi = c
        if i == 0:
            a1 = lo
        else:
            a2 = lo
        a1, a2 = solve2(m11, m12, m22, b1t - h1, b2t - h2)
    return b1t, b2t, boxes


@njit(cache=True)
def _branch_and_bound(P, q1, q2, dq1, dq2, m11, m12, m22, base1, base2, cq, cv,
                      lo1, hi1, lo2, hi2, wt1, wt2, found, b1, b2, best, boxes):
    """Best-first branch-and-bound over boxes of the next Euler velocity (paper §IV-B),
    ordered by the objective's exact lower bound; returns the incumbent."""
    budget = int(P[P_BUDGET])
    cap = 2 * budget + 2
    L1 = np.empty(cap)
    H1 = np.empty(cap)
    L2 = np.empty(cap)
    H2 = np.empty(cap)
    LB = np.empty(cap)
    L1[0], H1[0], L2[0], H2[0] = lo1, hi1, lo2, hi2
    LB[0] = _lb(wt1, wt2, lo1, hi1, lo2, hi2)
    n = 1
    eps = P[P_EPS]
    while n > 0 and boxes < budget:
        k = 0
        for j in range(1, n):
            if LB[j] < LB[k]:
                k = j
        lbk = LB[k]
        # No box left can beat the incumbent by more than ε (in velocity distance).
        if found and lbk >= (math.sqrt(best) - eps) ** 2:
            break
        l1, u1, l2, u2 = L1[k], H1[k], L2[k], H2[k]
        n -= 1
        L1[k], H1[k], L2[k], H2[k], LB[k] = L1[n], H1[n], L2[n], H2[n], LB[n]
        boxes += 1
        f = certify_box(P, q1, q2, dq1, dq2, m11, m12, m22, base1, base2,
                        l1, u1, l2, u2, cq, cv)
        c1 = _clip(wt1, l1, u1)
        c2 = _clip(wt2, l2, u2)
        if f == -1:
            continue
        if f == 0 and (l1 < u1 or l2 < u2):
            # The box's best point is the most it can offer: certify that point alone.
            boxes += 1
            if certify_box(P, q1, q2, dq1, dq2, m11, m12, m22, base1, base2,
                           c1, c1, c2, c2, cq, cv) == 1:
                f = 1
        if f == 1:
            if lbk < best:
                best = lbk
                b1, b2 = c1, c2
                found = True
            continue
        if max(u1 - l1, u2 - l2) < eps:
            continue
        for half in range(2):
            if u1 - l1 >= u2 - l2:
                m = 0.5 * (l1 + u1)
                c1l, c1h, c2l, c2h = (l1, m, l2, u2) if half == 0 else (m, u1, l2, u2)
            else:
                m = 0.5 * (l2 + u2)
                c1l, c1h, c2l, c2h = (l1, u1, l2, m) if half == 0 else (l1, u1, m, u2)
            c1l, c1h, c2l, c2h, ok = contract_torque(P, m11, m12, m22, base1, base2,
                                                     c1l, c1h, c2l, c2h)
            if ok:
                L1[n], H1[n], L2[n], H2[n] = c1l, c1h, c2l, c2h
                LB[n] = _lb(wt1, wt2, c1l, c1h, c2l, c2h)
                n += 1
    return found, b1, b2, best, boxes


@njit(cache=True)
def _refine(P, q1, q2, dq1, dq2, m11, m12, m22, base1, base2, cq, cv, g1, g2, b1, b2, boxes):
    """Push each coordinate of the incumbent toward its (Q0-clipped) target by point
    bisection: boxes explore the certified set at ε, but a point certificate is cheap and
    exact in w, and a deterministic end point keeps the torque from jittering."""
    r1_ = b1
    r2_ = b2
    for sweep in range(2):
        for i in range(2):
            cur = r1_ if i == 0 else r2_
            goal = g1 if i == 0 else g2
            if cur == goal:
                continue
            tlo = cur
            thi = goal
            for it in range(int(P[P_REFINE])):
                c = goal if it == 0 else 0.5 * (tlo + thi)
                c1 = c if i == 0 else r1_
                c2 = c if i == 1 else r2_
                boxes += 1
                if certify_box(P, q1, q2, dq1, dq2, m11, m12, m22, base1, base2,
                               c1, c1, c2, c2, cq, cv) == 1:
                    tlo = c
                    if it == 0:
                        break
                else:
                    thi = c
            if i == 0:
                r1_ = tlo
            else:
                r2_ = tlo
    return r1_, r2_, boxes


@njit(cache=True)
def guard_step(P, q1, q2, dq1, dq2, r, tn1, tn2, use_tn, shift, pu1, pu2, timing):
    """Clamp the measurement, form the nominal torque, run :func:`guard_kernel`.

    ``r`` holds the reference at t: ``[q1, q2, dq1, dq2, ddq1, ddq2, q1_next, q2_next]``;
    ``shift`` [s] extrapolates it when the state was predicted ahead (actuation delay).
    Returns ``(tau1, tau2, mode, boxes, tau1_raw, tau2_raw)``.
    """
    mh = P[P_MHARD]
    q1 = _clip(q1, P[P_QMIN1] + mh, P[P_QMAX1] - mh)
    q2 = _clip(q2, P[P_QMIN1 + 2] + mh, P[P_QMAX1 + 2] - mh)
    dq1 = _clip(dq1, -P[P_VMAX1], P[P_VMAX1])
    dq2 = _clip(dq2, -P[P_VMAX1 + 1], P[P_VMAX1 + 1])
    s = shift
    dt = P[P_DT]
    if s == 0.0:
        qn1, qn2 = r[6], r[7]
    else:
        sn = s + dt
        qn1 = r[0] + r[2] * sn + 0.5 * r[4] * sn * sn
        qn2 = r[1] + r[3] * sn + 0.5 * r[5] * sn * sn
    if not use_tn:
        tn1, tn2 = computed_torque(P, q1, q2, dq1, dq2,
                                   r[0] + r[2] * s + 0.5 * r[4] * s * s,
                                   r[1] + r[3] * s + 0.5 * r[5] * s * s,
                                   r[2] + r[4] * s, r[3] + r[5] * s, r[4], r[5])
    t1, t2, mode, boxes, _, _ = guard_kernel(P, q1, q2, dq1, dq2, tn1, tn2, qn1, qn2,
                                             pu1, pu2, timing)
    if mode == MODE_NOMINAL:
        return t1, t2, mode, boxes, tn1, tn2
    return t1, t2, mode, boxes, t1, t2
