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
from collections import namedtuple

import numpy as np
from numba import njit

from .backup import (accel_scales, backup_torque, fallback_torque, limit_weights, pick_accel,
                     recovery_margin, recovery_torque, recovery_torque_aimed,
                     rollout, step_inside)
from .certificate import certify_state
from .dynamics import bias, inverse, mass_matrix, solve2, zoh_step
from .interval import add, scale
from .tube import enclose_step, tube_accept, tube_torque
from .robust import DEVIATION_PAD, model_deviation, noise_shift, strict_shift, worst_step
from .layout import (P_BUDGET, P_CBRAKE, P_DT, P_EPS, P_HSTEPS, P_KP, P_KV, P_LSITER, P_MGRID, P_MHARD, P_PLANCAP,
                     P_MSLACK, P_NDQ, P_ROBUST, P_TOK,
                     P_MSTOP, P_NQ, P_NSUB, P_OBJ, P_QMAX, P_QMAX1, P_QMAX2, P_QMIN, P_QMIN1, P_QMIN2,
                     P_REFINE, P_ROLLOUT, P_TMAX, P_TMAX1, P_TMAX2, P_VMAX1, P_VMAX2, P_VREST,
                     R_DDQ1, R_DDQ2, R_DQ1, R_DQ2, R_Q1, R_Q2, R_QN1, R_QN2, R_SIZE)

#: A new action's tube plan starts this many noise bounds wider (:func:`guard.tube.tube_accept`).
TUBE_GROW = 2.0

MODE_NOMINAL, MODE_RESCHEDULED, MODE_FALLBACK, MODE_BAD_INPUT = 0, 1, 2, 3
#: One-step deviation bounds a new action's next state is moved toward the limits before
#: its plan is checked, under declared uncertainty (:func:`guard.robust.strict_shift`).
STRICT_SHIFT = 3.0

#: What every stage of one guard step shares: the measured state ``q`` [rad], ``dq``
#: [rad/s], the mass matrix ``M = [[m11, m12], [m12, m22]]`` and bias ``h = C q̇ + G``
#: [N·m] there, and ``base = h − M q̇/δt``, so that the step torque realizing the next
#: Euler velocity ``w`` is ``base + M w/δt`` (affine in ``w``). ``work``: the plan steps the
#: step's new actions and its backup's own check have spent (:func:`_accept_counted`).
Step = namedtuple("Step", "q1 q2 dq1 dq2 m11 m12 m22 h1 h2 base1 base2 work")


@njit(cache=True, inline="always")
def _clip(x, lo, hi):
    return min(max(x, lo), hi)


@njit(cache=True, inline="always")
def step_context(P, q1, q2, dq1, dq2, work):
    """The :data:`Step` of a measured state; ``work`` (shape (2,)) counts its plan steps."""
    idt = 1.0 / P[P_DT]
    m11, m12, m22 = mass_matrix(P, q2)
    h1, h2 = bias(P, q1, q2, dq1, dq2)
    return Step(q1, q2, dq1, dq2, m11, m12, m22, h1, h2,
                h1 - (m11 * dq1 + m12 * dq2) * idt, h2 - (m12 * dq1 + m22 * dq2) * idt, work)


@njit(cache=True, inline="always")
def _torque_for(P, s, w1, w2):
    """Step torque [N·m] realizing next Euler velocity ``w``, clipped to the limits."""
    idt = 1.0 / P[P_DT]
    return (_clip(s.base1 + (s.m11 * w1 + s.m12 * w2) * idt, -P[P_TMAX1], P[P_TMAX1]),
            _clip(s.base2 + (s.m12 * w1 + s.m22 * w2) * idt, -P[P_TMAX2], P[P_TMAX2]))


@njit(cache=True, inline="always")
def _velocity_of(P, s, t1, t2):
    """Next Euler velocity [rad/s] that torque ``t`` realizes in one step."""
    a1, a2 = solve2(s.m11, s.m12, s.m22, t1 - s.h1, t2 - s.h2)
    return s.dq1 + a1 * P[P_DT], s.dq2 + a2 * P[P_DT]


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
            or lo2 < P[P_QMIN2] + mh or hi2 > P[P_QMAX2] - mh):
        return -1
    return certify_state(P, n1, n1, n2, n2, v1, v1, v2, v2)


@njit(cache=True)
def computed_torque(P, q1, q2, dq1, dq2, qd1, qd2, dqd1, dqd2, ddqd1, ddqd2):
    """Nominal computed-torque law, eq 4, with the exact model (unclipped) [N·m]."""
    a1 = P[P_KP] * (qd1 - q1) + P[P_KV] * (dqd1 - dq1) + ddqd1
    a2 = P[P_KP] * (qd2 - q2) + P[P_KV] * (dqd2 - dq2) + ddqd2
    return inverse(P, q1, q2, dq1, dq2, a1, a2)


@njit(cache=True)
def certify_box(P, s, w1l, w1h, w2l, w2h, cq, cv):
    """F(Q) for a box of next Euler velocities ``[w1l, w1h] × [w2l, w2h]`` from step ``s``.

    Includes the current-step torque (affine in ``w``, so its range over the box is exact)
    and the stopping path from the enclosed next state: the trapezoidal step (eq 7–8) plus
    the enclosures ``cq``, ``cv`` (shape (2, 2): joint × lo/hi) of its difference to the
    exact ZOH step.
    """
    dt = P[P_DT]
    idt = 1.0 / dt
    for i in range(2):
        ma = (s.m11 if i == 0 else s.m12) * idt
        mb = (s.m12 if i == 0 else s.m22) * idt
        base = s.base1 if i == 0 else s.base2
        lo = base + min(ma * w1l, ma * w1h) + min(mb * w2l, mb * w2h)
        hi = base + max(ma * w1l, ma * w1h) + max(mb * w2l, mb * w2h)
        tm = P[P_TMAX[i]]
        if lo > tm or hi < -tm:
            return -1
        if lo < -tm or hi > tm:
            return 0
    half = 0.5 * dt
    s1 = add(s.dq1, s.dq1, w1l, w1h)
    s2 = add(s.dq2, s.dq2, w2l, w2h)
    x1 = scale(half, s1[0], s1[1])
    x2 = scale(half, s2[0], s2[1])
    y1 = add(s.q1, s.q1, x1[0], x1[1])
    y2 = add(s.q2, s.q2, x2[0], x2[1])
    p1 = add(y1[0], y1[1], cq[0, 0], cq[0, 1])
    p2 = add(y2[0], y2[1], cq[1, 0], cq[1, 1])
    vn1 = add(w1l, w1h, cv[0, 0], cv[0, 1])
    vn2 = add(w2l, w2h, cv[1, 0], cv[1, 1])
    return certify_state(P, p1[0], p1[1], p2[0], p2[1], vn1[0], vn1[1], vn2[0], vn2[1])


@njit(cache=True)
def contract_torque(P, s, l1, h1, l2, h2):
    """Shrink a box of ``w`` to the hull of its part where the step torque is within limits.

    The step torque is affine in ``w`` (``τ_i = base_i + (M_i1 w1 + M_i2 w2)/δt``), so each
    row bounds each coordinate given the other's range (a forward–backward contractor).
    Returns ``(l1, h1, l2, h2, nonempty)``.
    """
    idt = 1.0 / P[P_DT]
    for _ in range(2):
        for i in range(2):
            a = (s.m11 if i == 0 else s.m12) * idt
            c = (s.m12 if i == 0 else s.m22) * idt
            base = s.base1 if i == 0 else s.base2
            tm = P[P_TMAX[i]]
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
def corrections(P, s, tn1, tn2, zn):
    """Enclosures ``cq``, ``cv`` (shape (2, 2): joint × lo/hi) of exact-ZOH minus
    trapezoidal next position [rad] and velocity [rad/s].

    Sampled at the nominal torque (whose integrated step ``zn`` the caller has already) and
    the four corners of the torque box, then inflated (the difference is nearly affine in the
    torque; the exact re-check catches the rest).
    """
    dt = P[P_DT]
    nsub = int(P[P_NSUB])
    lo = np.full((2, 2), np.inf)
    hi = np.full((2, 2), -np.inf)
    for k in range(5):
        if k == 4:
            t1, t2 = tn1, tn2
            n1, n2, v1, v2 = zn[:4]
        else:
            t1 = P[P_TMAX1] * (1.0 if (k & 1) else -1.0)
            t2 = P[P_TMAX2] * (1.0 if (k & 2) else -1.0)
            n1, n2, v1, v2, _, _, _, _ = zoh_step(P, s.q1, s.q2, s.dq1, s.dq2, t1, t2, dt, nsub)
        w1, w2 = _velocity_of(P, s, t1, t2)
        # row 0: position difference, row 1: velocity difference; column: joint
        d = ((n1 - (s.q1 + (s.dq1 + w1) * 0.5 * dt), n2 - (s.q2 + (s.dq2 + w2) * 0.5 * dt)),
             (v1 - w1, v2 - w2))
        for r in range(2):
            for j in range(2):
                lo[r, j] = min(lo[r, j], d[r][j])
                hi[r, j] = max(hi[r, j], d[r][j])
    cq = np.empty((2, 2))
    cv = np.empty((2, 2))
    for r in range(2):
        out = cq if r == 0 else cv
        for j in range(2):
            pad = 0.25 * (hi[r, j] - lo[r, j]) + 1e-12 + 1e-6 * max(abs(lo[r, j]), abs(hi[r, j]))
            out[j, 0] = lo[r, j] - pad
            out[j, 1] = hi[r, j] + pad
    return cq, cv


@njit(cache=True)
def _lb(wt1, wt2, l1, h1, l2, h2):
    e1 = _clip(wt1, l1, h1) - wt1
    e2 = _clip(wt2, l2, h2) - wt2
    return e1 * e1 + e2 * e2


@njit(cache=True)
def ray_candidate(P, s, cq, cv):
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
        q = s.q1 if i == 0 else s.q2
        v = s.dq1 if i == 0 else s.dq2
        cqm = 0.5 * (cq[i, 0] + cq[i, 1])
        cvm = 0.5 * (cv[i, 0] + cv[i, 1])
        e = 0.0
        if v > 0.0:
            e = P[P_QMAX[i]] - ms - q
            if e <= 0.0:
                in_buffer = True
                e = P[P_QMAX[i]] - mh - q
        elif v < 0.0:
            e = q - P[P_QMIN[i]] - ms
            if e <= 0.0:
                in_buffer = True
                e = q - P[P_QMIN[i]] - mh
        if e > 0.0:
            lam = abs(v) / e
            sg = 1.0 if v > 0.0 else -1.0
            # Solve v' = λ e' with e' = e − σ (v + w) δt/2 − σ c_q and v' = w + c_v.
            w[i] = (sg * lam * (e - sg * v * 0.5 * dt - sg * cqm) - cvm) / (1.0 + lam * 0.5 * dt)
        else:
            w[i] = -cvm
        # A joint resting at (or inside) a stopping target must keep moving away from it
        # for every correction in the enclosure, or the next state is uncertifiable.
        if q >= P[P_QMAX[i]] - ms and v <= 0.0:
            w[i] = min(w[i], -cv[i, 1] - 1e-12)
        if q <= P[P_QMIN[i]] + ms and v >= 0.0:
            w[i] = max(w[i], -cv[i, 0] + 1e-12)
    return w[0], w[1], in_buffer


@njit(cache=True)
def accept(P, q1, q2, dq1, dq2, t1, t2, xj, bj, timing, strict=1.0):
    """Is holding torque ``t`` over the next step certified? (docs/design.md §4)

    Guard (``P_ROLLOUT = 1``): the held step stays inside the limits and the backup plan
    from the state it reaches is safe (:func:`guard.backup.rollout`), when ``timing`` is 0
    (torque applied at once) or 1 (unknown); when the master applies ``t`` one step late
    (``timing`` 2 or 1): from ``xj`` (the state the pending torque leads to) the step under
    ``t`` stays inside and the lagged plan, starting with ``bj`` (the backup torque the
    guard outputs at ``xj``), is safe.
    Foil (``P_ROLLOUT = 0``): the exact step's end state has a certified stopping path.
    Returns ``(accepted, plan steps spent)``.

    A new action (``strict`` 1.0; the backup's own torque: 0.0) must clear the margins by
    ``P_MSLACK`` more than the backup plan's own next torque does: the plan re-planned from
    the measured state, which the plant integrated a little differently, then still passes
    (docs/design.md §4.4). (``strict`` is a float, not a bool: numba compiles a function
    once per literal argument, and this one holds the whole certificate.)
    """
    if P[P_ROLLOUT] == 0.0:
        return exact_check(P, q1, q2, dq1, dq2, t1, t2) == 1, 0
    new = strict != 0.0
    sl = P[P_MSLACK] if new else 0.0
    if _tube_on(P):
        # declared uncertainty with a verified tube: every path of every plant (§11)
        return tube_accept(P, q1, q2, dq1, dq2, t1, t2, xj, timing, sl, TUBE_GROW if new else 0.0)
    # With declared uncertainty (§11) the step starts from the worst true state; a new
    # action's plan starts two measurement errors and STRICT_SHIFT one-step deviation bounds
    # further still (strict_shift), so that the next step's re-planned backup (from a
    # measurement one error off a true state the worst-case step bounds) is a milder case.
    ks = STRICT_SHIFT if new else 0.0
    spent = 0
    # lag 0: the torque applied at once, from the worst true state; lag 1: one step late,
    # from xj, the plan starting with bj. (A loop, not two calls with the constants 0 and 1:
    # numba compiles a function once per literal argument, and the rollout is the largest.)
    for lag in range(2):
        if (lag == 0 and timing == 2) or (lag == 1 and timing == 0):
            continue
        if lag == 0:
            x1, x2, x3, x4 = noise_shift(P, q1, q2, dq1, dq2, 1.0)
            p1, p2 = 0.0, 0.0
        else:
            x1, x2, x3, x4 = xj[0], xj[1], xj[2], xj[3]
            p1, p2 = bj[0], bj[1]
        ok, n1, n2, w1, w2 = step_inside(P, x1, x2, x3, x4, t1, t2, sl)
        if not ok:
            return False, spent
        n1, n2, w1, w2 = strict_shift(P, x1, x2, x3, x4, t1, t2, n1, n2, w1, w2, ks)
        safe, n = rollout(P, n1, n2, w1, w2, lag, p1, p2, sl)
        spent += n
        if not safe:
            return False, spent
    return True, spent


@njit(cache=True, inline="always")
def _tube_on(P):
    """Declared uncertainty, certified by the tube (:mod:`guard.tube`)."""
    return P[P_ROBUST] != 0.0 and P[P_TOK] != 0.0


@njit(cache=True, inline="always")
def _backup_at(P, q1, q2, v1, v2):
    """The backup policy's torque: β_r under a verified tube, else β."""
    if _tube_on(P):
        return tube_torque(P, q1, q2, v1, v2)
    return backup_torque(P, q1, q2, v1, v2)


@njit(cache=True, inline="always")
def _accept_at(P, s, t1, t2, xj, bj, timing, strict=1.0):
    return _accept_counted(P, s, t1, t2, xj, bj, timing, strict)


@njit(cache=True)
def _accept_counted(P, s, t1, t2, xj, bj, timing, strict):
    """:func:`accept` at the step's state, its plan steps counted: a new action's in
    ``s.work[0]``, the backup's own torque's (``strict`` 0) in ``s.work[1]``.

    With a work bound (``P_PLANCAP`` > 0) a new action is checked only within what the step
    has left: the plans' horizon is cut to it (to half of it when both master orderings are
    checked, one plan each), so a plan that would run past it is refused, and none is
    checked once it is spent; ``s.work[0]`` never exceeds the bound. Refusing is always
    sound, and a plan that ends within the cut horizon ends within the full one. The backup's
    own torque is checked in full, so a chained step still ends on it, certified, when the
    bound is spent (docs/design.md §4.5).
    """
    cap = P[P_PLANCAP]
    if cap <= 0.0 or strict == 0.0:
        ok, n = accept(P, s.q1, s.q2, s.dq1, s.dq2, t1, t2, xj, bj, timing, strict)
        s.work[0 if strict != 0.0 else 1] += n
        return ok
    left = cap - s.work[0]
    if timing == 1:
        left = 0.5 * left
    if left < 1.0:
        return False
    # The horizon is read by the plans deep inside accept: cut for this check, restored after
    # (IntervalGuard restores it too should a kernel raise in between; left cut, it would
    # only refuse more).
    h = P[P_HSTEPS]
    P[P_HSTEPS] = min(h, math.floor(left))
    ok, n = accept(P, s.q1, s.q2, s.dq1, s.dq2, t1, t2, xj, bj, timing, strict)
    P[P_HSTEPS] = h
    s.work[0] += n
    return ok


@njit(cache=True)
def jacobi_world(P, s, pu1, pu2, timing):
    """Where the pending torque ``pu`` takes the arm (``xj``: q1, q2, dq1, dq2) and what the
    backup would output there (``bj``, the first torque of the lagged plan): what a master
    applying every torque one step late makes of the next step. Zeros when not needed.
    Under a tube ``xj`` is the enclosure of that step, its centre then its radii (4–7;
    radius infinite when the enclosure did not close) and ``bj`` is unused."""
    xj = np.zeros(8)
    bj = np.zeros(2)
    if timing != 0 and _tube_on(P):
        # the box of true states the pending torque leads to, from the measured box
        nq = P[P_NQ]
        nv = P[P_NDQ]
        ok, xj[0], xj[1], xj[2], xj[3], xj[4], xj[5], xj[6], xj[7], _, _, _, _ = enclose_step(
            P, s.q1, s.q2, s.dq1, s.dq2, nq, nq, nv, nv, pu1, pu2)
        if not ok:
            xj[4] = np.inf
    elif timing != 0 and P[P_ROLLOUT] != 0.0:
        x1, x2, x3, x4 = noise_shift(P, s.q1, s.q2, s.dq1, s.dq2, 1.0)
        zj = worst_step(P, x1, x2, x3, x4, pu1, pu2, False)
        xj[0], xj[1], xj[2], xj[3] = zj[0], zj[1], zj[2], zj[3]
        bj[0], bj[1] = backup_torque(P, xj[0], xj[1], xj[2], xj[3])
    return xj, bj


@njit(cache=True)
def initial_box(P, s, cq, cv):
    """``Q0``: the hull of the next Euler velocities the torque parallelogram reaches
    (eq 13–14 done right), within the velocity limits and the position bounds (eq 32).

    A joint may end past its stopping target only while it moves away from it, so each
    coordinate gets one position bound per side. Returns ``(lo1, hi1, lo2, hi2, nonempty)``.
    """
    dt = P[P_DT]
    idt = 1.0 / dt
    an1, an2 = solve2(s.m11, s.m12, s.m22, -s.h1, -s.h2)
    det = s.m11 * s.m22 - s.m12 * s.m12
    r1 = dt * (abs(s.m22 / det) * P[P_TMAX1] + abs(-s.m12 / det) * P[P_TMAX2])
    r2 = dt * (abs(-s.m12 / det) * P[P_TMAX1] + abs(s.m11 / det) * P[P_TMAX2])
    lo = np.empty(2)
    hi = np.empty(2)
    lo[0] = max(s.dq1 + an1 * dt - r1, -P[P_VMAX1] - cv[0, 0])
    hi[0] = min(s.dq1 + an1 * dt + r1, P[P_VMAX1] - cv[0, 1])
    lo[1] = max(s.dq2 + an2 * dt - r2, -P[P_VMAX2] - cv[1, 0])
    hi[1] = min(s.dq2 + an2 * dt + r2, P[P_VMAX2] - cv[1, 1])
    mh = P[P_MHARD]
    ms = mh + P[P_MSTOP]
    for i in range(2):
        qi = s.q1 if i == 0 else s.q2
        vi = s.dq1 if i == 0 else s.dq2
        top = 2.0 * (P[P_QMAX[i]] - ms - qi - cq[i, 1]) * idt - vi
        top = max(top - 1e-12 * (1.0 + abs(top)), -cv[i, 1])
        top = min(top, 2.0 * (P[P_QMAX[i]] - mh - qi - cq[i, 1]) * idt - vi)
        bot = 2.0 * (P[P_QMIN[i]] + ms - qi - cq[i, 0]) * idt - vi
        bot = min(bot + 1e-12 * (1.0 + abs(bot)), -cv[i, 0])
        bot = max(bot, 2.0 * (P[P_QMIN[i]] + mh - qi - cq[i, 0]) * idt - vi)
        lo[i] = max(lo[i], bot)
        hi[i] = min(hi[i], top)
    if lo[0] > hi[0] or lo[1] > hi[1]:
        return lo[0], hi[0], lo[1], hi[1], False
    return contract_torque(P, s, lo[0], hi[0], lo[1], hi[1])


#: Fraction of ``v_max`` the search aims at most.
VMAX_AIM = 0.999

#: Fraction of the one-joint deceleration :func:`braking_curve` aims with. The whole of it:
#: 0.5 and 0.8 began the stops too early (paper-low's excess 8x, paper-high's +17 %), and
#: the posture and Coriolis changes during a stop are the certificate's business.
CURVE_SHARE = 1.0
#: Speed factor of the braking curve a joint inside aims under while the other recovers
#: (mode 4, :func:`recovery_step`): √(1/2), half the deceleration.
RECOVERY_CURVE = math.sqrt(0.5)


@njit(cache=True, inline="always")
def _one_joint_decel(mii, mij, hi, hj, ti, tj, sign):
    """Deceleration [rad/s²] joint ``i`` gets, moving in direction ``sign``, with the other
    joint's acceleration held at zero (its torque ``mij a + hj`` within its limit)."""
    # a = −sign·D: the torque of joint i is mii a + hi, of joint j mij a + hj
    d = (ti + sign * hi) / mii
    if mij != 0.0:
        k = sign * mij
        d = min(d, (tj + hj) / k if k > 0.0 else (tj - hj) / -k)
    return d


@njit(cache=True, inline="always")
def _curve(dec, dist):
    """``√(2 D d)`` [rad/s] for deceleration ``dec`` (``inf`` if the joint cannot brake)."""
    if dec > 0.0:
        return math.sqrt(2.0 * CURVE_SHARE * dec * max(dist, 0.0))
    return np.inf


@njit(cache=True)
def braking_curve(P, s, ms):
    """Speeds [rad/s] up to which each joint may move toward each of its limits (``(up1,
    dn1, up2, dn2)``, magnitudes): ``√(2 D d)``, ``d`` the distance to the limit less
    ``ms``, ``D`` :data:`CURVE_SHARE` of the deceleration the joint gets alone at this state.

    Why: the certificate lets the nominal run until its plan is the last one that stops in
    time, and that plan may stop one joint only by sacrificing the other's motion (the
    coupling: random-2, joint 2 braked by 190 rad/s² for joint 1 to stop). Aiming under a
    one-joint braking curve starts the stop earlier, gently, with the other joint free. A
    joint that cannot brake alone here gets no curve (``inf``): the search then does as
    before. This is an aim only; what is applied is certified as ever.
    """
    tm1 = P[P_TMAX1]
    tm2 = P[P_TMAX2]
    # four scalars, no list: numba would allocate one on the heap at every step
    up1 = _curve(_one_joint_decel(s.m11, s.m12, s.h1, s.h2, tm1, tm2, 1.0),
                 P[P_QMAX1] - ms - s.q1)
    dn1 = _curve(_one_joint_decel(s.m11, s.m12, s.h1, s.h2, tm1, tm2, -1.0),
                 s.q1 - P[P_QMIN1] - ms)
    up2 = _curve(_one_joint_decel(s.m22, s.m12, s.h2, s.h1, tm2, tm1, 1.0),
                 P[P_QMAX2] - ms - s.q2)
    dn2 = _curve(_one_joint_decel(s.m22, s.m12, s.h2, s.h1, tm2, tm1, -1.0),
                 s.q2 - P[P_QMIN2] - ms)
    return up1, dn1, up2, dn2


@njit(cache=True, inline="always")
def _aim_margin(P):
    """The margin [rad] the search's target keeps to each limit (:func:`target_velocity`)."""
    ms = P[P_MHARD] + P[P_MSTOP]
    if P[P_ROLLOUT] != 0.0:
        # aim a little inside the margin a new action must clear, so that a joint resting
        # at it is drawn back in rather than held on the boundary
        ms = max(ms, P[P_MGRID] + 4.0 * P[P_MSLACK]) + 3.0 * P[P_NQ]
    return ms


@njit(cache=True)
def beyond_curve(P, s, w1, w2):
    """Whether the next velocity ``w`` [rad/s] passes :func:`braking_curve` for a joint."""
    up1, dn1, up2, dn2 = braking_curve(P, s, _aim_margin(P))
    return w1 > up1 or w1 < -dn1 or w2 > up2 or w2 < -dn2


@njit(cache=True)
def target_velocity(P, s, tn1, tn2, qn1, qn2):
    """The next Euler velocity [rad/s] the search aims at: the nominal torque's (or, with
    the paper's objective eq 30, the trapezoidal step closest to the reference ``qn`` at
    t + δt), capped by the soft approach.

    Soft approach: never aim faster toward a stopping target than κ·e. With the step
    e' = e − (v + w)δt/2 and w = κ e, the distance obeys e₊ = (1 − c) e − c e₋ with
    c = κδt/2, whose roots are real and positive for c < 3 − 2√2 ≈ 0.17: the joint settles
    onto its target monotonically instead of alternating ±v every step (the trapezoidal
    step's Nyquist mode, which eq 30 alone excites at a limit). κ = 0.2/δt also keeps the
    target stoppable by the backup plan (which, braking at c = 1/4 of the speed per step,
    travels 3.5 v δt), measured to the plan's own margin.
    """
    dt = P[P_DT]
    idt = 1.0 / dt
    if P[P_OBJ] == 0.0:
        e1, e2 = solve2(s.m11, s.m12, s.m22, tn1 - s.h1, tn2 - s.h2)
        wt1 = s.dq1 + dt * e1
        wt2 = s.dq2 + dt * e2
    else:
        wt1 = 2.0 * (qn1 - s.q1) * idt - s.dq1
        wt2 = 2.0 * (qn2 - s.q2) * idt - s.dq2
    kap = 0.2 * idt
    ms = _aim_margin(P)
    wt1 = max(min(wt1, kap * (P[P_QMAX1] - ms - s.q1)), -kap * (s.q1 - P[P_QMIN1] - ms))
    wt2 = max(min(wt2, kap * (P[P_QMAX2] - ms - s.q2)), -kap * (s.q2 - P[P_QMIN2] - ms))
    if P[P_ROLLOUT] != 0.0:
        up1, dn1, up2, dn2 = braking_curve(P, s, ms)
        # nor at v_max: a target there is refused at every step (the exact step ends a
        # little off the Euler velocity), and the searches then alternate between two
        # points of the certified set's edge, flipping the torque every step
        vm1 = VMAX_AIM * P[P_VMAX1]
        vm2 = VMAX_AIM * P[P_VMAX2]
        wt1 = _clip(wt1, -min(dn1, vm1), min(up1, vm1))
        wt2 = _clip(wt2, -min(dn2, vm2), min(up2, vm2))
    if P[P_ROBUST] != 0.0:
        # The worst-case step starts one speed error faster and ends a deviation bound
        # faster still, and must end within v_max less one more speed error (accept): a
        # target beyond that is refused every step, and the line search then pays for what
        # a cap gives at once. Twice the one-step deviation, for its change with the torque.
        e1, e2 = model_deviation(P, s.q1, s.q2, s.dq1, s.dq2, (wt1 - s.dq1) * idt,
                                 (wt2 - s.dq2) * idt)
        vm1 = max(P[P_VMAX1] - 2.0 * P[P_NDQ] - 2.0 * DEVIATION_PAD * e1 * dt, 0.0)
        vm2 = max(P[P_VMAX2] - 2.0 * P[P_NDQ] - 2.0 * DEVIATION_PAD * e2 * dt, 0.0)
        wt1 = _clip(wt1, -vm1, vm1)
        wt2 = _clip(wt2, -vm2, vm2)
    return wt1, wt2


@njit(cache=True)
def rescheduled(P, s, cq, cv, box, wt1, wt2, ray, xj, bj, timing, beat=np.inf):
    """The paper's rescheduling: the certified velocity nearest the target ``wt``, by
    branch-and-bound over ``box`` = Q0 (seeded with the ray point ``ray``), refined by point
    bisection, then accepted on the exact step (:func:`accept`). ``beat``: an objective a
    caller already has (:func:`_branch_and_bound`).

    Returns ``(have, t1, t2, w1, w2, objective, boxes)``.
    """
    lo1, hi1, lo2, hi2, nonempty = box
    yr1, yr2, in_buffer = ray
    boxes = 0
    found = False
    b1 = 0.0
    b2 = 0.0
    best = np.inf
    if nonempty and not in_buffer:
        # The ray point seeds the incumbent: the search then only has to beat it.
        boxes += 1
        if certify_box(P, s, yr1, yr1, yr2, yr2, cq, cv) == 1:
            found = True
            b1, b2 = yr1, yr2
            best = (yr1 - wt1) ** 2 + (yr2 - wt2) ** 2
    if nonempty:
        found, b1, b2, best, boxes = _branch_and_bound(
            P, s, cq, cv, lo1, hi1, lo2, hi2, wt1, wt2, found, b1, b2, best, boxes, beat)
    if not found:
        return False, 0.0, 0.0, 0.0, 0.0, np.inf, boxes
    r1, r2, boxes = _refine(P, s, cq, cv, _clip(wt1, lo1, hi1), _clip(wt2, lo2, hi2),
                            b1, b2, boxes)
    for attempt in range(2):
        c1 = r1 if attempt == 0 else b1
        c2 = r2 if attempt == 0 else b2
        t1, t2 = _torque_for(P, s, c1, c2)
        boxes += 1
        if _accept_at(P, s, t1, t2, xj, bj, timing):
            return True, t1, t2, c1, c2, (c1 - wt1) ** 2 + (c2 - wt2) ** 2, boxes
        if r1 == b1 and r2 == b2:
            break
    return False, 0.0, 0.0, 0.0, 0.0, np.inf, boxes


@njit(cache=True)
def goal_torque(P, s, wt1, wt2):
    """The torque [N·m] of the realizable acceleration nearest the target's, never pushing
    a joint toward a limit to get another one closer (clipping each torque alone would
    change the direction of the motion), and that acceleration [rad/s²]."""
    idt = 1.0 / P[P_DT]
    tm1 = P[P_TMAX1]
    tm2 = P[P_TMAX2]
    ga = ((wt1 - s.dq1) * idt, (wt2 - s.dq2) * idt)
    sc1, sc2 = accel_scales(s.m11, s.m12, s.m22, tm1, tm2)
    wlo, whi = limit_weights(P, s.q1, s.q2, wt1, wt2, sc1, sc2)
    ga1, ga2 = pick_accel(s.m11, s.m12, s.m22, s.h1, s.h2, tm1, tm2, ga, ga, wlo, whi,
                          (0.0, 0.0))
    g1 = _clip(s.m11 * ga1 + s.m12 * ga2 + s.h1, -tm1, tm1)
    g2 = _clip(s.m12 * ga1 + s.m22 * ga2 + s.h2, -tm2, tm2)
    return g1, g2, ga1, ga2


@njit(cache=True)
def toward_goal(P, s, wt1, wt2, goal, xj, bj, timing):
    """Line search between the backup torque (certified through the previous step's plan)
    and the goal torque: the most of the goal the plan allows, then each joint pushed on
    alone when one is blocked. ``goal`` is :func:`goal_torque`'s result, already tried and
    refused by the caller; the search tries the smallest step first, then bisects.

    Returns ``(have, t1, t2, w1, w2, objective, boxes)``; ``have`` is False only when the
    backup torque itself is not certified.
    """
    ub1, ub2 = _backup_at(P, s.q1, s.q2, s.dq1, s.dq2)
    boxes = 1
    if not _accept_at(P, s, ub1, ub2, xj, bj, timing, 0.0):
        return False, 0.0, 0.0, 0.0, 0.0, np.inf, boxes
    g1, g2, ga1, ga2 = goal
    n = int(P[P_LSITER])
    # The smallest step first: in most of these steps the plan from the backup's next state
    # is the last that stops in time, and every step toward the goal fails (paper-low at
    # 1 ms: 226 of 251 such steps). Found at once, those cost one candidate, not n - 1.
    x0 = 0.5 ** (n - 1)
    slo = 0.0
    shi = x0
    boxes += 1
    if _accept_at(P, s, ub1 + x0 * (g1 - ub1), ub2 + x0 * (g2 - ub2), xj, bj, timing):
        slo = x0
        shi = 1.0
        for _ in range(1, n):
            x = 0.5 * (slo + shi)
            boxes += 1
            if _accept_at(P, s, ub1 + x * (g1 - ub1), ub2 + x * (g2 - ub2), xj, bj, timing):
                slo = x
            else:
                shi = x
    t1 = ub1 + slo * (g1 - ub1)
    t2 = ub2 + slo * (g2 - ub2)
    if slo < 1.0:
        # A joint blocked at its limit stops the line search for both: move each
        # joint's acceleration toward its goal alone, the other's kept.
        t1, t2, nb = _coordinate_push(P, s, t1, t2, ga1, ga2, xj, bj, timing)
        boxes += nb
    c1, c2 = _velocity_of(P, s, t1, t2)
    return True, t1, t2, c1, c2, (c1 - wt1) ** 2 + (c2 - wt2) ** 2, boxes


@njit(cache=True)
def _foil_ray(P, s, ray):
    """The sampled foil's last resort: stay on the current stopping ray, certified as the
    paper would (on the exact step's end state, the stop margin dropped inside it)."""
    yr1, yr2, in_buffer = ray
    t1, t2 = _torque_for(P, s, yr1, yr2)
    Pr = P
    if in_buffer:
        Pr = P.copy()
        Pr[P_MSTOP] = 0.0
    return exact_check(Pr, s.q1, s.q2, s.dq1, s.dq2, t1, t2) == 1, t1, t2


@njit(cache=True)
def _nominal_passes(P, s, tn1, tn2, tc1, tc2, xj, bj, timing):
    """Whether the nominal torque ``tn`` (clipped: ``tc``) is applied as it is (mode 0)."""
    if P[P_ROLLOUT] == 0.0:
        # the sampled foil: the paper's clipped nominal, wherever it is certified
        return _accept_at(P, s, tc1, tc2, xj, bj, timing)
    # A nominal torque beyond the limits is not passed clipped: clipping each joint alone
    # changes the direction of the motion (the goal keeps it). Passed clipped, it drove a
    # joint to its speed limit in mode 0 while mode 1 aimed the other way, and the torque
    # flipped every 3-4 steps (sine-low: 69 flips/s, excess 2.3e-2 rad; aimed at the goal:
    # 17 flips/s, 7.9e-3 rad). Nor one that runs a joint past its braking curve (the aim of
    # target_velocity): certified, it can still corner the next step's plan.
    if tc1 != tn1 or tc2 != tn2:
        return False
    w1, w2 = _velocity_of(P, s, tc1, tc2)
    return not beyond_curve(P, s, w1, w2) and _accept_at(P, s, tc1, tc2, xj, bj, timing)


@njit(cache=True)
def guard_kernel(P, q1, q2, dq1, dq2, tn1, tn2, qn1, qn2, pu1, pu2, timing, chained, work):
    """One guard step. ``tn`` is the nominal torque [N·m] (unclipped), ``qn`` the reference
    position at ``t + δt`` [rad] (used by the paper's objective, eq 30), ``pu`` the torque
    the guard output at the previous step [N·m] (what a Jacobi master applies now),
    ``timing`` the master's ordering as far as known: 0 torque applied at once, 2 one step
    late, 1 unknown (certify both); ``chained``: the last step was certified, or continued a
    certified plan (under a tube the fallback then continues it); ``work`` (shape (2,)): set
    to the plan steps spent on new actions (``P_PLANCAP`` bounds them) and on the backup.
    Returns ``(tau1, tau2, mode, boxes, w1, w2)``.
    """
    work[:] = 0.0
    s = step_context(P, q1, q2, dq1, dq2, work)
    xj, bj = jacobi_world(P, s, pu1, pu2, timing)
    tc1 = _clip(tn1, -P[P_TMAX1], P[P_TMAX1])
    tc2 = _clip(tn2, -P[P_TMAX2], P[P_TMAX2])
    if _nominal_passes(P, s, tn1, tn2, tc1, tc2, xj, bj, timing):
        w1, w2 = _velocity_of(P, s, tc1, tc2)
        return tc1, tc2, MODE_NOMINAL, 0, w1, w2
    wt1, wt2 = target_velocity(P, s, tn1, tn2, qn1, qn2)
    boxes = 0
    goal = (0.0, 0.0, 0.0, 0.0)
    if P[P_ROLLOUT] != 0.0:
        # The goal (the realizable acceleration nearest the target, in pick_accel's weighted
        # sense) is what the searches below work toward: when it is accepted it is taken
        # without them (the branch-and-bound, whose objective is the plain distance in w,
        # could have returned a point slightly nearer; measured: no loss of tracking).
        goal = goal_torque(P, s, wt1, wt2)
        g1, g2 = goal[0], goal[1]
        boxes += 1
        if _accept_at(P, s, g1, g2, xj, bj, timing):
            w1, w2 = _velocity_of(P, s, g1, g2)
            return g1, g2, MODE_RESCHEDULED, boxes, w1, w2
    zn = zoh_step(P, q1, q2, dq1, dq2, tc1, tc2, P[P_DT], int(P[P_NSUB]))
    cq, cv = corrections(P, s, tc1, tc2, zn)
    box = initial_box(P, s, cq, cv)
    ray = ray_candidate(P, s, cq, cv)
    if P[P_ROLLOUT] == 0.0:
        have, bt1, bt2, bw1, bw2, bobj, nb = rescheduled(P, s, cq, cv, box, wt1, wt2, ray,
                                                         xj, bj, timing, np.inf)
        boxes += nb
        if not have:
            ok, t1, t2 = _foil_ray(P, s, ray)
            if ok:
                return t1, t2, MODE_RESCHEDULED, boxes, ray[0], ray[1]
    else:
        ok, t1, t2, c1, c2, obj, nb = toward_goal(P, s, wt1, wt2, goal, xj, bj, timing)
        boxes += nb
        have, bt1, bt2, bw1, bw2, bobj, nb = rescheduled(P, s, cq, cv, box, wt1, wt2, ray,
                                                         xj, bj, timing, obj if ok else np.inf)
        boxes += nb
        if ok and obj < bobj:
            have = True
            bt1, bt2, bw1, bw2 = t1, t2, c1, c2
    if have:
        # within the limits by construction; the clip only removes a last-ulp rounding
        return (_clip(bt1, -P[P_TMAX1], P[P_TMAX1]), _clip(bt2, -P[P_TMAX2], P[P_TMAX2]),
                MODE_RESCHEDULED, boxes, bw1, bw2)
    # Fallback (mode 2): no torque is certified now. With a verified tube β_r continues the
    # plan the last certified step covered. Otherwise, with something declared, β at the
    # measurement: the plan the last certified step checked from its worst-case next state.
    # Ranking three plans on the worst-case plant (the exact model's fallback, below) picked
    # torques that pushed a joint on toward its limit: with it 10 of 19 recorded violators
    # and 8 of 100 arms of a fresh sweep violated, with β 2 and 4 (docs/design.md §11).
    if _tube_on(P) and chained:
        t1, t2 = tube_torque(P, q1, q2, dq1, dq2)
    elif P[P_ROBUST] != 0.0:
        t1, t2 = backup_torque(P, q1, q2, dq1, dq2)
    else:
        t1, t2 = fallback_torque(P, q1, q2, dq1, dq2)
    return t1, t2, MODE_FALLBACK, boxes, 0.0, 0.0


@njit(cache=True)
def _coordinate_push(P, s, t1, t2, ga1, ga2, xj, bj, timing):
    """From a certified torque ``t``, move each joint's acceleration toward the goal's
    (``ga``), the other joint's acceleration held: a quarter of the way first (a joint that
    cannot is left), then the goal, then bisection; only realizable, certified points are
    taken. Returns ``(t1, t2, candidates tried)``."""
    boxes = 0
    tm1 = P[P_TMAX1]
    tm2 = P[P_TMAX2]
    a1, a2 = solve2(s.m11, s.m12, s.m22, t1 - s.h1, t2 - s.h2)
    # the output is always a torque that was itself accepted (never re-derived from a1, a2)
    b1t, b2t = t1, t2
    for i in range(2):
        cur = a1 if i == 0 else a2
        goal = ga1 if i == 0 else ga2
        if cur == goal:
            continue
        lo = cur
        hi = goal
        # the nearest step first (as in toward_goal): a joint that cannot move a quarter
        # of the way toward its goal is left where it is after one candidate
        for it in range(int(P[P_LSITER]) - 1):
            if it == 0:
                c = cur + 0.25 * (goal - cur)
            elif it == 1:
                c = goal
            else:
                c = 0.5 * (lo + hi)
            b1 = c if i == 0 else a1
            b2 = c if i == 1 else a2
            u1 = s.m11 * b1 + s.m12 * b2 + s.h1
            u2 = s.m12 * b1 + s.m22 * b2 + s.h2
            ok = abs(u1) <= tm1 and abs(u2) <= tm2
            boxes += 1
            if ok and _accept_at(P, s, u1, u2, xj, bj, timing):
                lo = c
                b1t, b2t = u1, u2
                if it == 1:
                    break
            else:
                if it == 0:
                    break
                hi = c
        a1, a2 = solve2(s.m11, s.m12, s.m22, b1t - s.h1, b2t - s.h2)
    return b1t, b2t, boxes


@njit(cache=True)
def _branch_and_bound(P, s, cq, cv, lo1, hi1, lo2, hi2, wt1, wt2, found, b1, b2, best, boxes,
                      beat=np.inf):
    """Best-first branch-and-bound over boxes of the next Euler velocity (paper §IV-B),
    ordered by the objective's exact lower bound; returns the incumbent. ``beat``: an
    objective already attained elsewhere (the line search's); boxes that cannot improve on
    it by more than ε are not explored (docs/design.md §4.5: run first, the branch-and-bound
    spent its whole budget on steps the line search then won)."""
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
        if (found or beat < np.inf) and lbk >= (math.sqrt(min(best, beat)) - eps) ** 2:
            break
        l1, u1, l2, u2 = L1[k], H1[k], L2[k], H2[k]
        n -= 1
        L1[k], H1[k], L2[k], H2[k], LB[k] = L1[n], H1[n], L2[n], H2[n], LB[n]
        boxes += 1
        f = certify_box(P, s, l1, u1, l2, u2, cq, cv)
        c1 = _clip(wt1, l1, u1)
        c2 = _clip(wt2, l2, u2)
        if f == -1:
            continue
        if f == 0 and (l1 < u1 or l2 < u2):
            # The box's best point is the most it can offer: certify that point alone.
            boxes += 1
            if certify_box(P, s, c1, c1, c2, c2, cq, cv) == 1:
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
            c1l, c1h, c2l, c2h, ok = contract_torque(P, s, c1l, c1h, c2l, c2h)
            if ok:
                L1[n], H1[n], L2[n], H2[n] = c1l, c1h, c2l, c2h
                LB[n] = _lb(wt1, wt2, c1l, c1h, c2l, c2h)
                n += 1
    return found, b1, b2, best, boxes


@njit(cache=True)
def _refine(P, s, cq, cv, g1, g2, b1, b2, boxes):
    """Push each coordinate of the incumbent toward its (Q0-clipped) target by point
    bisection: boxes explore the certified set at ε, but a point certificate is cheap and
    exact in w, and a deterministic end point keeps the torque from jittering."""
    r1 = b1
    r2 = b2
    for sweep in range(2):
        for i in range(2):
            cur = r1 if i == 0 else r2
            goal = g1 if i == 0 else g2
            if cur == goal:
                continue
            tlo = cur
            thi = goal
            for it in range(int(P[P_REFINE])):
                c = goal if it == 0 else 0.5 * (tlo + thi)
                c1 = c if i == 0 else r1
                c2 = c if i == 1 else r2
                boxes += 1
                if certify_box(P, s, c1, c1, c2, c2, cq, cv) == 1:
                    tlo = c
                    if it == 0:
                        break
                else:
                    thi = c
            if i == 0:
                r1 = tlo
            else:
                r2 = tlo
    return r1, r2, boxes


@njit(cache=True)
def inputs_ok(P, q1, q2, dq1, dq2, r, tn1, tn2, imp_q, imp_v, v_tol):
    """True when a step's inputs need no classification: every value finite, each position
    within the noise bound of its limits and each speed within ``v_max (1 + v_tol)`` plus
    its noise bound (and within the impossible bounds ``imp_q`` [rad], ``imp_v`` × v_max).
    Exactly the states :func:`guard.guard.classify_inputs` calls ``"ok"``; the guard calls
    that (to word the reason) only when this is False."""
    if not (math.isfinite(q1) and math.isfinite(q2) and math.isfinite(dq1)
            and math.isfinite(dq2) and math.isfinite(tn1) and math.isfinite(tn2)):
        return False
    for k in range(r.size):
        if not math.isfinite(r[k]):
            return False
    for i in range(2):
        q = q1 if i == 0 else q2
        v = dq1 if i == 0 else dq2
        over = max(P[P_QMIN[i]] - q, q - P[P_QMAX[i]])
        vm = P[P_VMAX1] if i == 0 else P[P_VMAX2]
        if over > imp_q or abs(v) > imp_v * vm or over > P[P_NQ]:
            return False
        if abs(v) > vm * (1 + v_tol) + P[P_NDQ]:
            return False
    return True


@njit(cache=True, inline="always")
def _clamped_nominal(P, q1, q2, dq1, dq2, r, tn1, tn2, use_tn, shift):
    """The measurement clamped into the limits (less the hard margin) and ``v_max``, the
    nominal torque there (``tn`` itself when ``use_tn``) and the reference position at
    ``t + δt`` [rad], the reference extrapolated by ``shift`` [s]: ``(q1, q2, dq1, dq2, tn1,
    tn2, qn1, qn2)``."""
    mh = P[P_MHARD]
    q1 = _clip(q1, P[P_QMIN1] + mh, P[P_QMAX1] - mh)
    q2 = _clip(q2, P[P_QMIN2] + mh, P[P_QMAX2] - mh)
    dq1 = _clip(dq1, -P[P_VMAX1], P[P_VMAX1])
    dq2 = _clip(dq2, -P[P_VMAX2], P[P_VMAX2])
    s = shift
    sn = s + P[P_DT]
    if s == 0.0:
        qn1, qn2 = r[R_QN1], r[R_QN2]
    else:
        qn1 = r[R_Q1] + r[R_DQ1] * sn + 0.5 * r[R_DDQ1] * sn * sn
        qn2 = r[R_Q2] + r[R_DQ2] * sn + 0.5 * r[R_DDQ2] * sn * sn
    if not use_tn:
        tn1, tn2 = computed_torque(P, q1, q2, dq1, dq2,
                                   r[R_Q1] + r[R_DQ1] * s + 0.5 * r[R_DDQ1] * s * s,
                                   r[R_Q2] + r[R_DQ2] * s + 0.5 * r[R_DDQ2] * s * s,
                                   r[R_DQ1] + r[R_DDQ1] * s, r[R_DQ2] + r[R_DDQ2] * s,
                                   r[R_DDQ1], r[R_DDQ2])
    return q1, q2, dq1, dq2, tn1, tn2, qn1, qn2


@njit(cache=True)
def guard_step(P, q1, q2, dq1, dq2, r, tn1, tn2, use_tn, shift, pu1, pu2, timing, chained, work):
    """Clamp the measurement, form the nominal torque, run :func:`guard_kernel`.

    ``r`` holds the reference at t (fields :data:`guard.layout.REF_FIELDS`);
    ``shift`` [s] extrapolates it when the state was predicted ahead (actuation delay);
    ``work`` as in :func:`guard_kernel`.
    Returns ``(tau1, tau2, mode, boxes, tau1_raw, tau2_raw)``.
    """
    q1, q2, dq1, dq2, tn1, tn2, qn1, qn2 = _clamped_nominal(P, q1, q2, dq1, dq2, r, tn1, tn2,
                                                           use_tn, shift)
    t1, t2, mode, boxes, _, _ = guard_kernel(P, q1, q2, dq1, dq2, tn1, tn2, qn1, qn2,
                                             pu1, pu2, timing, chained, work)
    if mode == MODE_NOMINAL:
        return t1, t2, mode, boxes, tn1, tn2
    return t1, t2, mode, boxes, t1, t2


@njit(cache=True)
def recovery_step(P, q1, q2, dq1, dq2, r, tn1, tn2, use_tn, work):
    """Mode 4's torque (:func:`guard.backup.recovery_torque_aimed`): a joint beyond its limit
    is brought back, a joint inside aims where the search would (:func:`target_velocity`
    of the nominal torque at the clamped measurement, approached at β's rate). Braking the
    inside joint instead froze it wherever noise the guard was not told of read the other
    joint beyond its limit: on paper-high with σ = 1e-4 rad, 38 % of the steps were mode 4,
    joint 1 stood 2.7e-2 rad short of its target, and the torque flipped at 37 /s between
    the two modes (docs/design.md §11). ``work``: as in :func:`guard_kernel`, set to zero
    (no plan is checked here)."""
    work[:] = 0.0
    c1, c2, w1, w2, tn1, tn2, qn1, qn2 = _clamped_nominal(P, q1, q2, dq1, dq2, r, tn1, tn2,
                                                         use_tn, 0.0)
    r1 = recovery_margin(P, 0)
    r2 = recovery_margin(P, 1)
    if 4.0 * r1 > P[P_QMAX1] - P[P_QMIN1] or 4.0 * r2 > P[P_QMAX2] - P[P_QMIN2]:
        # Recovery cannot end where its margin (with declared uncertainty, the buffer) does
        # not fit the range: aimed, the arm would then track uncertified for ever (on a
        # randomized ±10 % arm whose buffer was 6.2 rad, until it passed a limit by 0.29
        # rad). The joints inside brake.
        return recovery_torque(P, q1, q2, dq1, dq2)
    s = step_context(P, c1, c2, w1, w2, work)
    wt1, wt2 = target_velocity(P, s, tn1, tn2, qn1, qn2)
    # A joint inside aims under its one-joint braking curve. One already faster than that
    # toward a limit can stop only with the other joint's help, which β's plan (the one
    # the last certified step covered) gives and a recovering joint does not: β then. On
    # paper-high with σ = 1e-4 rad undeclared, joint 1 entering recovery at 0.87 rad/s
    # 13.5 mm from its limit went 2 mm past it braking alone.
    up1, dn1, up2, dn2 = braking_curve(P, s, _aim_margin(P))
    in1 = P[P_QMIN1] < q1 < P[P_QMAX1]
    in2 = P[P_QMIN2] < q2 < P[P_QMAX2]
    vr = P[P_VREST]   # a joint at rest on its margin is not "too fast"
    if (in1 and not -dn1 - vr <= w1 <= up1 + vr) or (in2 and not -dn2 - vr <= w2 <= up2 + vr):
        return _backup_at(P, c1, c2, w1, w2)
    # It aims under half the deceleration (the whole of it, whose posture and Coriolis
    # changes are no certificate's business here, left joint 1 there 2 mm past its limit),
    # and stops where recovery ends: aimed at the search's margin, the joints of paper-high
    # followed the reference to their limits in mode 4 and never came back to certified
    # operation.
    # It closes the gap at β's rate, c per step, not in one: a master applying the torque
    # one step late makes a one-step (deadbeat) aim oscillate (the lagged recurrence
    # v⁺ = v + (w − v⁻) has roots on the unit circle; at c the double root 1/2, §4.1): on
    # randomized arms at 10 and 20 ms it swung ±1.5 rad/s in mode 4 until a joint passed
    # its limit by 0.6 rad.
    k = RECOVERY_CURVE
    ms = 2.0 * max(r1, r2)
    up1, dn1, up2, dn2 = braking_curve(P, s, ms)
    g = P[P_CBRAKE] / P[P_DT]
    return recovery_torque_aimed(P, q1, q2, dq1, dq2,
                                 (_clip(wt1, -k * dn1, k * up1) - w1) * g,
                                 (_clip(wt2, -k * dn2, k * up2) - w2) * g)


@njit(cache=True)
def fill_ref(r, q1, q2, dq1, dq2, ddq1, ddq2, dt):
    """Write a reference at t into ``r`` (:data:`guard.layout.REF_FIELDS`), the position one
    step on extrapolated with the acceleration."""
    r[R_Q1] = q1
    r[R_Q2] = q2
    r[R_DQ1] = dq1
    r[R_DQ2] = dq2
    r[R_DDQ1] = ddq1
    r[R_DDQ2] = ddq2
    r[R_QN1] = q1 + dt * dq1 + 0.5 * dt * dt * ddq1
    r[R_QN2] = q2 + dt * dq2 + 0.5 * dt * dt * ddq2


@njit(cache=True)
def checked_step(P, q1, q2, dq1, dq2, qr1, qr2, dqr1, dqr2, ddqr1, ddqr2, tn1, tn2, use_tn,
                 pu1, pu2, timing, chained, imp_q, imp_v, v_tol, work):
    """:func:`inputs_ok`, then :func:`guard_step` with no extrapolation, in one call: the
    reference comes as numbers (at t), so a host calling at every period crosses into
    compiled code once. Returns :func:`guard_step`'s tuple, or mode −1 (and nothing done)
    when the inputs need :func:`guard.guard.classify_inputs`."""
    r = np.empty(R_SIZE)
    fill_ref(r, qr1, qr2, dqr1, dqr2, ddqr1, ddqr2, P[P_DT])
    if not inputs_ok(P, q1, q2, dq1, dq2, r, tn1, tn2, imp_q, imp_v, v_tol):
        return 0.0, 0.0, -1, 0, 0.0, 0.0
    return guard_step(P, q1, q2, dq1, dq2, r, tn1, tn2, use_tn, 0.0, pu1, pu2, timing, chained,
                      work)

