"""The robust certificate: a tube of boxes that holds every path of every plant of the box
(docs/design.md §11).

Under declared uncertainty the guard does not know the arm's next state, only a box that
holds it. Its backup plan must therefore be safe from *every* state of that box, for every
plant of the parameter box and every measurement in the noise box -- not only from one
worst-looking corner: a plan re-made one step later from the real state is then a plan the
certificate has already covered, and the recursion holds by construction.

Three choices make that checkable in a few microseconds:

* **A decoupled braking policy** ``β_r``: each joint brakes on its own state only,
  ``a_i = sat(−c s_i/δt, A_i)`` with ``s_i = v_i + κ y_i(q_i)`` (``y_i`` the signed depth
  into a buffer at either limit, the position feedback that holds a joint against a
  persistent push). ``A`` is a box of accelerations that the torque limits realize at
  *every* posture within the limits and every speed up to ``v_max`` (:func:`fill_tube`), so
  the two joints never compete for torque and neither waits on the other.
* **Uniform disturbance bounds**: how far the true acceleration can be from the commanded
  one, by a plant of the box, by evaluating the torque at a measurement instead of the true
  state, and by the state moving under a held torque within the step, bounded over every
  posture (``P_TR*``, ``P_TC*``, ``P_TG*``, ``P_TMI*``) and per cell of joint 2's range
  (``P_TQ``, :func:`postures`: a step takes the cells its paths can reach). The bound then
  holds along any path, not only along the path it was evaluated on.
* **A box map that is exact on its corners**: per joint, in coordinates ``(q, s)``, the next
  position and ``s`` are monotone in the start (:func:`tube_map`), so the image of a box is
  bounded by images of its corners; the only cross term, the buffer's ``κ Δy``, is bounded
  by the box's position increments. A plan ends when both joints' boxes lie in a terminal
  set ``T`` verified, at build time, to map into itself (:func:`fill_tube`): then every
  path stays inside for ever.

The master may apply every torque one step late (Jacobi): β's input is then a measurement
one step old, which the map takes as a larger input error (the noise plus one step's
motion, ``lag``); the candidate's own step starts from the box the pending torque leads to.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .dynamics import bias, forward, mass_matrix, zoh_step
from .enclosure import deviation_bounds
from .interval import icos, isin
from .layout import (CELL_FIELDS, FUNNEL_RUNGS, P_FM, P_NFUN, P_TQ, TUBE_CELLS, P_A, P_B, P_BUF, P_D, P_TLUP, P_TCB, P_DT, P_G1, P_G2, P_HSTEPS, P_KBUF, P_MGRID, P_NDQ,
                     P_NQ, P_NSUB, P_QMAX, P_QMAX1, P_QMAX2, P_QMIN, P_QMIN1, P_QMIN2, P_TACC, P_TACC1, P_TACC2, P_TC1, P_TC2,
                     P_TFM, P_TG1, P_TG2, P_TMI11, P_TMI12, P_ROBUST,
                     P_TMI22, P_TMQ, P_TMV, P_TOK, P_TR11, P_TR12, P_TR21, P_TR22, P_TS,
                     P_TSL, P_TMAX1, P_TMAX2, P_VMAX, P_VMAX1, P_VMAX2)

__all__ = ["depth", "braking_scale", "tube_accel", "tube_torque", "tube_map", "map_inputs", "plan_step",
           "tube_plan",
           "enclose_step", "tube_accept", "fill_tube", "no_tube_reason",
           "share_condition", "contraction_margin", "gravity_shares", "KAPPAS"]

#: Candidate values of the buffer's position feedback κ δt, strongest first; the build takes
#: the one with the shallowest buffers whose terminal sets verify (:func:`fill_tube`).
KAPPAS = (0.05, 0.03, 0.02, 0.012, 0.007, 0.004, 0.0025, 0.0015, 0.001, 0.0006)
#: Candidate braking caps c of β_r, strongest first. One step late, β_r's input is off by
#: the last step's motion, which grows with c: the terminal sets contract only while about
#: ``c (1 + ρ)² < 1 − ρ`` (``ρ`` the share of the command a plant takes back), so a wide
#: parameter box needs a gentle brake (the paper arm at ±10 %: c = 0.04). The build takes
#: the strongest whose buffers are shallow (:data:`SHALLOW`), else the shallowest buffers.
TUBE_CAPS = (0.25, 0.15, 0.1, 0.06, 0.04, 0.025)
#: Buffers at most this share of a joint's range count as shallow.
SHALLOW = 0.02


#: ``P_TQ`` is laid out cell by cell, its fields in the order of :data:`CELL_FIELDS`.
_TQ0 = int(P_TQ[0, 0])
_NCF = len(CELL_FIELDS)
assert _NCF == 12 and (P_TQ == _TQ0 + np.arange(P_TQ.size).reshape(P_TQ.shape)).all()


@njit(cache=True, inline="always")
def _sat(x, a):
    return min(max(x, -a), a)


@njit(cache=True, inline="always")
def depth(P, q, i):
    """Signed depth [rad] of position ``q`` into joint ``i``'s buffers: > 0 in the upper,
    < 0 in the lower, 0 between; nondecreasing and 1-Lipschitz in ``q``."""
    b = P[P_BUF[i]]
    return max(0.0, q - (P[P_QMAX[i]] - b)) - max(0.0, (P[P_QMIN[i]] + b) - q)


@njit(cache=True)
def braking_scale(P, q1l, q1h, q2l, q2h, V1, V2):
    """``(λ_lo, λ_hi)``: bounds over the box of postures ``q ∈ [ql, qh]`` and speeds
    ``|v_i| ≤ V_i`` of the largest ``λ`` for which every acceleration of the box
    ``|a_i| ≤ λ w_i`` (``w = P_TACC``, the braking box's shape) is realizable:
    ``λ = min_i (τ_i − |h_i|) / (|M_i1| w_1 + |M_i2| w_2)``. A point is a box of width 0."""
    b = abs(P[P_B])
    w1 = P[P_TACC1]
    w2 = P[P_TACC2]
    c2l, c2h = icos(q2l, q2h)
    s2l, s2h = isin(q2l, q2h)
    s2 = max(abs(s2l), abs(s2h))
    c1l, c1h = icos(q1l, q1h)
    cl, ch = icos(q1l + q2l, q1h + q2h)
    g1 = P[P_G1]
    g2 = P[P_G2]
    G1 = max(abs(g1 * c1l), abs(g1 * c1h)) + max(abs(g2 * cl), abs(g2 * ch))
    G2 = max(abs(g2 * cl), abs(g2 * ch))
    H1 = G1 + b * s2 * (2.0 * V1 * V2 + V2 * V2)
    H2 = G2 + b * s2 * V1 * V1
    m11a = abs(P[P_A] + 2.0 * P[P_B] * c2l)
    m11b = abs(P[P_A] + 2.0 * P[P_B] * c2h)
    m12a = P[P_D] + P[P_B] * c2l
    m12b = P[P_D] + P[P_B] * c2h
    m22 = abs(P[P_D])
    M11 = max(m11a, m11b)
    M12 = max(abs(m12a), abs(m12b))
    n11 = min(m11a, m11b)
    n12 = 0.0 if m12a * m12b <= 0.0 else min(abs(m12a), abs(m12b))
    lo = min((P[P_TMAX1] - H1) / (M11 * w1 + M12 * w2), (P[P_TMAX2] - H2) / (M12 * w1 + m22 * w2))
    hi = min(P[P_TMAX1] / (n11 * w1 + n12 * w2), P[P_TMAX2] / (n12 * w1 + m22 * w2))
    return lo * (1.0 - 1e-9), hi


@njit(cache=True, inline="always")
def tube_accel(P, q, v, i, lam):
    """β_r's commanded acceleration [rad/s²] of joint ``i`` at measured ``(q, v)``, its
    braking box scaled by ``lam`` (:func:`braking_scale` at the measured state)."""
    dt = P[P_DT]
    s = v + P[P_KBUF] / dt * depth(P, q, i)
    return _sat(-P[P_TCB] * s / dt, max(lam, 0.0) * P[P_TACC[i]])


@njit(cache=True)
def tube_torque(P, q1, q2, v1, v2):
    """Torque [N·m] of the robust braking policy β_r at a measured state: within the torque
    limits by construction (where the box cannot be realized at all, ``λ ≤ 0``, it is
    only gravity's and the Coriolis torque, clipped)."""
    lam, _ = braking_scale(P, q1, q1, q2, q2, abs(v1), abs(v2))
    a1 = tube_accel(P, q1, v1, 0, lam)
    a2 = tube_accel(P, q2, v2, 1, lam)
    m11, m12, m22 = mass_matrix(P, q2)
    h1, h2 = bias(P, q1, q2, v1, v2)
    return (_sat(m11 * a1 + m12 * a2 + h1, P[P_TMAX1]), _sat(m12 * a1 + m22 * a2 + h2, P[P_TMAX2]))


@njit(cache=True, inline="always")
def _smax(x, lo, hi):
    """``max`` of ``sat(x, A)`` over ``A ∈ [lo, hi]``."""
    return min(x, hi) if x >= 0.0 else max(x, -lo)


@njit(cache=True, inline="always")
def _smin(x, lo, hi):
    """``min`` of ``sat(x, A)`` over ``A ∈ [lo, hi]``."""
    return min(x, lo) if x >= 0.0 else max(x, -hi)


@njit(cache=True, inline="always")
def _torque_error(P, eq1, eq2, ev1, ev2, al1, al2, V):
    """Bound [N·m] on ``|M(q̃) a + h(q̃, ṽ) − M(q) a − h(q, v)|`` per joint, for states within
    ``eq`` [rad], ``ev`` [rad/s] of each other, ``|a_i| ≤ al_i``, speeds ``≤ V``."""
    b = abs(P[P_B])
    g1 = abs(P[P_G1])
    g2 = abs(P[P_G2])
    w = V + max(ev1, ev2)
    d1 = (b * eq2 * (2.0 * al1 + al2) + g1 * eq1 + g2 * (eq1 + eq2)
          + b * (3.0 * w * w * eq2 + 2.0 * (w * ev2 + w * ev1 + ev1 * ev2) + 2.0 * w * ev2 + ev2 * ev2))
    d2 = b * eq2 * al1 + g2 * (eq1 + eq2) + b * (w * w * eq2 + 2.0 * w * ev1 + ev1 * ev1)
    return d1, d2


@njit(cache=True, inline="always")
def all_postures(P):
    """The deviation and ``|M⁻¹|`` bounds over every posture (a tuple in the order of
    :data:`guard.layout.CELL_FIELDS`): what a box spanning the whole range uses."""
    return (P[P_TR11], P[P_TR12], P[P_TR21], P[P_TR22], P[P_TC1], P[P_TC2], P[P_TG1], P[P_TG2],
            P[P_TMI11], P[P_TMI12], P[P_TMI22], P[P_TFM])


@njit(cache=True, inline="always")
def postures(P, q2l, q2h):
    """The same bounds over the postures with ``q2 ∈ [q2l, q2h]`` (any ``q1``): the largest
    over the cells of ``P_TQ`` the interval meets (each cell's bound is an upper bound over
    it, so their largest is one over their union). The cell indices are padded by 1e-9 of a
    cell each way against the rounding of the division; an interval that is not finite
    takes every cell."""
    K = TUBE_CELLS
    lo = P[P_QMIN2]
    w = (P[P_QMAX2] - lo) / K
    f0 = (q2l - lo) / w - 1e-9
    f1 = (q2h - lo) / w + 1e-9
    i0 = 0
    i1 = K - 1
    if f0 > 0.0:
        i0 = int(min(f0, K - 1.0))
    if f1 < K - 1.0:
        i1 = int(max(f1, 0.0))
    if not (f0 == f0 and f1 == f1):
        i0 = 0
        i1 = K - 1
    # twelve scalars, not an array: this runs at every plan step, and an array there is a
    # heap allocation each time (the time it cost was within the machine's noise, measured)
    r11 = r12 = r21 = r22 = c1 = c2 = g1 = g2 = n11 = n12 = n22 = fm = 0.0
    for c in range(i0, i1 + 1):
        k = _TQ0 + c * _NCF
        r11 = max(r11, P[k])
        r12 = max(r12, P[k + 1])
        r21 = max(r21, P[k + 2])
        r22 = max(r22, P[k + 3])
        c1 = max(c1, P[k + 4])
        c2 = max(c2, P[k + 5])
        g1 = max(g1, P[k + 6])
        g2 = max(g2, P[k + 7])
        n11 = max(n11, P[k + 8])
        n12 = max(n12, P[k + 9])
        n22 = max(n22, P[k + 10])
        fm = max(fm, P[k + 11])
    return r11, r12, r21, r22, c1, c2, g1, g2, n11, n12, n22, fm


@njit(cache=True, inline="always")
def _accel_error(C, d1, d2, f):
    """``f |M⁻¹|`` (its largest entries over the postures of ``C``, :func:`postures`) times a
    torque bound."""
    return (f * (C[8] * d1 + C[9] * d2), f * (C[9] * d1 + C[10] * d2))


@njit(cache=True, inline="always")
def _dev(C, al1, al2, V):
    """Bound [rad/s²] on the acceleration any plant of the box adds to the model's, when the
    model's is within ``al`` and speeds within ``V``, over the postures of ``C``."""
    return (C[0] * al1 + C[1] * al2 + C[4] * V * V + C[6],
            C[2] * al1 + C[3] * al2 + C[5] * V * V + C[7])


@njit(cache=True, inline="always")
def _beta_bound(P, C, al1, al2, V, nq1, nq2, nv1, nv2, x1, x2, t):
    """Per joint, a bound [rad/s²] on true acceleration − β_r's command at the instant ``t``
    [s] of a step, assuming it is at most ``x`` throughout: a plant of the box, and the torque
    computed at a point ``n`` off the true state at the step's start and the motion up to
    ``t`` off it (speeds ≤ ``V`` at its start). As a function of ``t`` it is convex and
    nondecreasing (sums and products of nonnegative nondecreasing convex terms). ``C``: the
    bounds over the postures the step's paths stay in (:func:`postures`)."""
    dt = P[P_DT]
    em1 = al1 + x1
    em2 = al2 + x2
    W = V + max(em1, em2) * dt
    d1, d2 = _torque_error(P, nq1 + W * t + 0.5 * em1 * t * t, nq2 + W * t + 0.5 * em2 * t * t,
                           nv1 + em1 * t, nv2 + em2 * t, al1, al2, W)
    g1, g2 = _accel_error(C, d1, d2, C[11])
    e1, e2 = _dev(C, al1, al2, W)
    return e1 + g1, e2 + g2


@njit(cache=True)
def beta_disturbance(P, C, al1, al2, V, nq1, nq2, nv1, nv2):
    """``(ok, E1, E2)``: a bound on the true acceleration − β_r's command *averaged* over a
    step, enough for the step's end state and for every instant's position and speed change.

    First a pointwise bound ``x`` with ``bound(x) ≤ x`` at the step's end
    (:func:`pointwise_disturbance`); ``ok`` False when there is none. Then, the error
    ``F(t)`` being convex and nondecreasing in ``t``, its mean over ``[0, t]`` is at most ``(F(0) + F(t))/2 ≤ (F(0) + F(δt))/2``, and so is its
    mean under the weight ``(t − τ)`` the position integrates it with: that chord value is
    returned. (Charging ``F(δt)`` from the step's start counted the within-step motion
    twice over: the paper arm with ±10 % and noise had no tube at 1 ms because of it.)"""
    ok, x1, x2, f1, f2 = pointwise_disturbance(P, C, al1, al2, V, nq1, nq2, nv1, nv2)
    if not ok:
        return False, x1, x2
    z1, z2 = _beta_bound(P, C, al1, al2, V, nq1, nq2, nv1, nv2, x1, x2, 0.0)
    return True, 0.5 * (z1 + f1), 0.5 * (z2 + f2)


@njit(cache=True)
def pointwise_disturbance(P, C, al1, al2, V, nq1, nq2, nv1, nv2):
    """``(ok, x1, x2, f1, f2)``: the pointwise bound ``x`` :func:`beta_disturbance` rests on,
    with ``F(δt) = f ≤ x`` (the disturbance the within-step motion assumed), found by
    doubling a first guess; ``ok`` False when four doublings do not reach one."""
    dt = P[P_DT]
    x1, x2 = _beta_bound(P, C, al1, al2, V, nq1, nq2, nv1, nv2, 0.0, 0.0, dt)
    for _ in range(4):
        x1 = 2.0 * x1 + 1e-12
        x2 = 2.0 * x2 + 1e-12
        f1, f2 = _beta_bound(P, C, al1, al2, V, nq1, nq2, nv1, nv2, x1, x2, dt)
        if f1 <= x1 and f2 <= x2:
            return True, x1, x2, f1, f2
    return False, x1, x2, x1, x2


@njit(cache=True, inline="always")
def _peak(v, b, dt):
    """``max`` over ``t ∈ [0, δt]`` of ``v t + b t²/2``."""
    if v > 0.0 and b < 0.0 and v < -b * dt:
        return v * v / (-2.0 * b)
    return max(0.0, v * dt + 0.5 * b * dt * dt)


@njit(cache=True, inline="always")
def _in_buffers(P, i, lo, hi, d):
    """An upper bound on ``|y(q + Δ) − y(q)|`` for ``q, q + Δ ∈ [lo, hi]``, ``|Δ| ≤ d``: the
    length of ``[lo, hi]`` inside joint ``i``'s buffers, at most ``d``."""
    b = P[P_BUF[i]]
    up = max(0.0, hi - max(lo, P[P_QMAX[i]] - b))
    dn = max(0.0, min(hi, P[P_QMIN[i]] + b) - lo)
    return min(d, up + dn)


@njit(cache=True)
def tube_map(P, i, ql, qh, sl, sh, ns, E, Alo, Ahi, mg, R, al):
    """One held step of every path of joint ``i`` from the box ``q ∈ [ql, qh]``,
    ``s ∈ [sl, sh]`` under β_r, its input off by at most ``ns`` in ``s``, its braking box
    ``A ∈ [Alo, Ahi]``, the acceleration off its command by at most ``E``, a bound taken at
    the box's largest command ``|a| ≤ al`` of which ``R`` per unit of ``|a|`` is the joint's
    own share (:func:`beta_disturbance`).

    Returns ``(ok, ql, qh, sl, sh, mq, mv)``: ``ok`` when every path stays ``mg`` inside the
    position limits over the step and within ``v_max`` at its end; the next box; the largest
    ``|Δq|`` [rad] and ``|Δv|`` [rad/s] over the step.

    Exact on the corners because, with ``c ≤ 1`` and ``κ δt < 1``, the next ``q`` increases
    with ``q``, ``s`` and the disturbance, and ``s + a δt`` increases with ``s``; the buffer
    term ``κ (y(q⁺) − y(q))`` is at most ``κ`` times the part of ``[q, q⁺]`` inside a buffer
    (``y`` has slope 1 there and 0 between), :func:`_in_buffers`.

    The own share is paired with each corner's own command: the bound minus ``R |a|`` does
    not decrease with ``|a|`` (the rest of :func:`_beta_bound` only grows with it), so at a
    command ``a`` the true acceleration is within ``a ± (E − R (al − |a|))``, and with
    ``R < 1`` the largest ``a + R |a|`` is at the largest command: the top corner's least
    braking ``aup`` (likewise ``alo`` below). The corner argument above holds with it, since
    ``s + (a + R |a|) δt`` still rises with ``s`` (``c (1 + R) < 1``). With ``R ≥ 1`` the box's
    bound ``E`` is used at both corners, as before. (Taken at the largest command, the own
    share cost joint 2 of a randomized arm 7 rad/s² of a braking it could count on of 11.5,
    docs/design.md §11.)
    """
    dt = P[P_DT]
    c = P[P_TCB]
    kb = P[P_KBUF] / dt
    aup = _smax(-c * (sh - ns) / dt, Alo, Ahi)    # the top corner's least braking
    alo = _smin(-c * (sl + ns) / dt, Alo, Ahi)
    eu = E
    el = E
    if R < 1.0 and c * (1.0 + R) < 1.0:
        eu = E - R * max(al - abs(aup), 0.0)
        el = E - R * max(al - abs(alo), 0.0)
    bup = aup + eu
    blo = alo - el
    vt = sh - kb * depth(P, qh, i)
    vb = sl - kb * depth(P, ql, i)
    ok = (qh + _peak(vt, bup, dt) <= P[P_QMAX[i]] - mg
          and ql - _peak(-vb, -blo, dt) >= P[P_QMIN[i]] + mg)
    nqh = qh + vt * dt + 0.5 * bup * dt * dt
    nql = ql + vb * dt + 0.5 * blo * dt * dt
    dh = (sh - kb * depth(P, ql, i)) * dt + 0.5 * bup * dt * dt
    dl = (sl - kb * depth(P, qh, i)) * dt + 0.5 * blo * dt * dt
    nsh = sh + bup * dt + kb * _in_buffers(P, i, ql, qh + max(dh, 0.0), max(dh, 0.0))
    nsl = sl + blo * dt - kb * _in_buffers(P, i, ql + min(dl, 0.0), qh, -min(dl, 0.0))
    vmax = P[P_VMAX[i]]
    ok = ok and sh + bup * dt - kb * depth(P, ql, i) <= vmax and sl + blo * dt - kb * depth(P, qh, i) >= -vmax
    amax = _smax(-c * (sl - ns) / dt, Alo, Ahi)
    amin = _smin(-c * (sh + ns) / dt, Alo, Ahi)
    mv = max(abs(amax + E), abs(amin - E)) * dt
    return ok, nql, nqh, nsl, nsh, max(abs(dh), abs(dl)), mv


@njit(cache=True, inline="always")
def _speed(P, ql, qh, sl, sh, i):
    kb = P[P_KBUF] / P[P_DT]
    return max(abs(sh - kb * depth(P, ql, i)), abs(sl - kb * depth(P, qh, i)))


@njit(cache=True, inline="always")
def map_inputs(P, b, lag, mq1, mq2, mv1, mv2):
    """What :func:`tube_map` takes for each joint of the boxes ``b`` (as in
    :func:`plan_step`): ``(ok, ns1, ns2, A1l, A1h, A2l, A2h, al1, al2, E1, E2)``, β_r's input
    error in ``s``, its braking box, the largest command in the box and the disturbance
    bound there, and the own shares ``R11``, ``R22`` it used; ``ok`` False when the box
    cannot brake or the bound does not close.

    The bound is taken over the postures the step's paths can reach (:func:`postures`):
    first over every posture, whose pointwise bound ``x`` bounds every path's acceleration
    by ``al + x`` and so its motion over the step; then over the box's ``q2`` widened by the
    noise and that motion."""
    dt = P[P_DT]
    c = P[P_TCB]
    kb = P[P_KBUF] / dt
    nq1 = P[P_NQ] + (mq1 if lag else 0.0)
    nq2 = P[P_NQ] + (mq2 if lag else 0.0)
    nv1 = P[P_NDQ] + (mv1 if lag else 0.0)
    nv2 = P[P_NDQ] + (mv2 if lag else 0.0)
    ns1 = nv1 + kb * nq1
    ns2 = nv2 + kb * nq2
    # β_r's braking box over every measurement the input error allows
    V1 = _speed(P, b[0], b[1], b[2], b[3], 0) + nv1
    V2 = _speed(P, b[4], b[5], b[6], b[7], 1) + nv2
    llo, lhi = braking_scale(P, b[0] - nq1, b[1] + nq1, b[4] - nq2, b[5] + nq2, V1, V2)
    lhi = min(lhi, P[P_TLUP])
    A1l, A1h = llo * P[P_TACC1], lhi * P[P_TACC1]
    A2l, A2h = llo * P[P_TACC2], lhi * P[P_TACC2]
    al1 = max(abs(_smax(-c * (b[2] - ns1) / dt, A1l, A1h)), abs(_smin(-c * (b[3] + ns1) / dt, A1l, A1h)))
    al2 = max(abs(_smax(-c * (b[6] - ns2) / dt, A2l, A2h)), abs(_smin(-c * (b[7] + ns2) / dt, A2l, A2h)))
    dok = False
    E1 = E2 = 0.0
    C = all_postures(P)
    if llo > 0.0:
        V = max(V1, V2)
        dok, x1, x2, _, _ = pointwise_disturbance(P, C, al1, al2, V, nq1, nq2, nv1, nv2)
        if dok:
            reach = V2 * dt + 0.5 * (al2 + x2) * dt * dt
            C = postures(P, b[4] - nq2 - reach, b[5] + nq2 + reach)
            dok, E1, E2 = beta_disturbance(P, C, al1, al2, V, nq1, nq2, nv1, nv2)
    return dok, ns1, ns2, A1l, A1h, A2l, A2h, al1, al2, E1, E2, C[0], C[3]


@njit(cache=True)
def plan_step(P, b, lag, mq1, mq2, mv1, mv2, mg):
    """One step of both joints' boxes ``b`` (``ql1, qh1, sl1, sh1, ql2, qh2, sl2, sh2``,
    updated in place). ``lag``: β_r's input is a measurement one step old, off the true state
    by the noise plus the last step's motion ``(mq, mv)``. Returns ``(ok, mq1, mq2, mv1, mv2)``,
    the motion over this step."""
    dok, ns1, ns2, A1l, A1h, A2l, A2h, al1, al2, E1, E2, R11, R22 = map_inputs(P, b, lag, mq1, mq2,
                                                                              mv1, mv2)
    if not dok:
        return False, 0.0, 0.0, 0.0, 0.0
    # a loop over the joints, not two calls with the constants 0 and 1 (numba compiles a
    # function once per literal argument)
    ok = True
    m1 = m2 = w1 = w2 = 0.0
    for i in range(2):
        k = 4 * i
        ns, E, Al, Ah, R, al = ((ns1, E1, A1l, A1h, R11, al1) if i == 0
                                else (ns2, E2, A2l, A2h, R22, al2))
        oki, b[k], b[k + 1], b[k + 2], b[k + 3], m, w = tube_map(
            P, i, b[k], b[k + 1], b[k + 2], b[k + 3], ns, E, Al, Ah, mg, R, al)
        ok = ok and oki
        if i == 0:
            m1, w1 = m, w
        else:
            m2, w2 = m, w
    return ok, m1, m2, w1, w2


@njit(cache=True, inline="always")
def _terminal(P, b, lag, mq1, mq2, mv1, mv2, mg):
    """Do both joints' boxes lie in a rung of the funnel (and, one step late, their last
    motion within its bounds)? Rung 0 is the terminal sets; rung ``k`` has every speed and
    motion bound 2^k times theirs and each joint ``P_FM[w, k]`` further inside the limits,
    and every path from it was shown, at build time, to enter a lower rung
    (:func:`_funnel`). The rung checked is the lowest whose speeds hold the box's: the
    margins only grow up the funnel."""
    w = 1 if lag else 0
    n = int(P[P_NFUN[w]])
    S1 = P[P_TSL[0]] if lag else P[P_TS[0]]
    S2 = P[P_TSL[1]] if lag else P[P_TS[1]]
    e1 = max(-b[2], b[3])
    e2 = max(-b[6], b[7])
    k = 0
    f = 1.0
    while e1 > S1 * f or e2 > S2 * f:
        k += 1
        f *= 2.0
        if k >= n:
            return False
    for i in range(2):
        m = mg + P[P_FM[w, k, i]]
        if not (b[4 * i] >= P[P_QMIN[i]] + m and b[4 * i + 1] <= P[P_QMAX[i]] - m):
            return False
    if lag:
        return (mq1 <= P[P_TMQ[0]] * f and mq2 <= P[P_TMQ[1]] * f
                and mv1 <= P[P_TMV[0]] * f and mv2 <= P[P_TMV[1]] * f)
    return True


@njit(cache=True)
def tube_plan(P, ql1, qh1, vl1, vh1, ql2, qh2, vl2, vh2, lag, mq1, mq2, mv1, mv2, slack):
    """Is every path from the box of true states ``q ∈ [ql, qh]``, ``v ∈ [vl, vh]`` safe under
    β_r, for every plant of the box and every measurement? Returns ``(safe, steps)``.

    ``lag``: the master applies every torque one step late, ``(mq, mv)`` the largest motion
    over the step that led to the box. Safe: every step stays inside (``slack`` [rad] more
    than the grid margin) and both boxes reach their terminal sets within ``P_HSTEPS``.
    """
    if P[P_TOK] == 0.0:
        return False, 0
    kb = P[P_KBUF] / P[P_DT]
    mg0 = P[P_MGRID]
    mg = mg0 + slack
    b = np.empty(8)
    b[0], b[1] = ql1, qh1
    b[2], b[3] = vl1 + kb * depth(P, ql1, 0), vh1 + kb * depth(P, qh1, 0)
    b[4], b[5] = ql2, qh2
    b[6], b[7] = vl2 + kb * depth(P, ql2, 1), vh2 + kb * depth(P, qh2, 1)
    for j in range(int(P[P_HSTEPS])):
        if _terminal(P, b, lag, mq1, mq2, mv1, mv2, mg0):
            return True, j
        ok, mq1, mq2, mv1, mv2 = plan_step(P, b, lag, mq1, mq2, mv1, mv2, mg)
        if not ok:
            return False, j + 1
    return False, int(P[P_HSTEPS])


@njit(cache=True, inline="always")
def _path_bound(P, C, a1, a2, V, rq1, rq2, rv1, rv2, x1, x2):
    """:func:`enclose_step`'s bound on the true path's acceleration minus the model path's,
    assuming it is at most ``x`` over the step (model accelerations ``|a|`` at the start)."""
    dt = P[P_DT]
    # the model's acceleration along either path stays within s of its start; s enters the
    # path's own motion, so it is made self-consistent like x (two passes from s = x)
    s1 = x1
    s2 = x2
    for _ in range(2):
        W = V + (max(a1 + s1, a2 + s2) + max(x1, x2)) * dt
        d1, d2 = _torque_error(P, W * dt + rq1, W * dt + rq2, (a1 + s1 + x1) * dt + rv1,
                               (a2 + s2 + x2) * dt + rv2, a1, a2, W)
        s1, s2 = _accel_error(C, d1, d2, 1.0)
    e1, e2 = _dev(C, a1 + s1, a2 + s2, W)
    d1, d2 = _torque_error(P, rq1 + rv1 * dt + 0.5 * x1 * dt * dt, rq2 + rv2 * dt + 0.5 * x2 * dt * dt,
                           rv1 + x1 * dt, rv2 + x2 * dt, a1 + s1, a2 + s2, W)
    g1, g2 = _accel_error(C, d1, d2, 1.0)
    return e1 + g1, e2 + g2


@njit(cache=True)
def enclose_step(P, q1, q2, v1, v2, rq1, rq2, rv1, rv2, t1, t2):
    """The box of true states one held step of torque ``t`` leads to, from any true state
    within ``(rq, rv)`` of ``(q, v)``, on any plant of the box.

    Returns ``(ok, n1, n2, w1, w2, RQ1, RQ2, RV1, RV2, lo1, hi1, lo2, hi2)``: the model's end
    state from the centre, the radii around it, and each joint's position range over the
    step widened by its radius. ``ok`` is False when the bootstrap of the path error fails
    (a disturbance too large for a step).
    """
    dt = P[P_DT]
    n1, n2, w1, w2, lo1, hi1, lo2, hi2 = zoh_step(P, q1, q2, v1, v2, t1, t2, dt, int(P[P_NSUB]))
    a1, a2 = forward(P, q1, q2, v1, v2, t1, t2)
    a1 = abs(a1)
    a2 = abs(a2)
    V = max(abs(v1) + rv1, abs(v2) + rv2)
    # the true path against the model's from the centre: accelerations differ by the plant's
    # deviation plus the model's sensitivity to the path error (the model's own acceleration
    # moving over the step is followed by the integration); a bound x with F(x) ≤ x (F:
    # that sum for a path error grown at x) bounds it over the whole step. First over every
    # posture; the true path then stays within that bound's radius of the model path's q2
    # range, over which the bound is taken again (guard.tube.postures)
    C = all_postures(P)
    ok = False
    for rnd in range(2):
        x1, x2 = _path_bound(P, C, a1, a2, V, rq1, rq2, rv1, rv2, 0.0, 0.0)
        ok = False
        for _ in range(4):
            x1 = 2.0 * x1 + 1e-12
            x2 = 2.0 * x2 + 1e-12
            f1, f2 = _path_bound(P, C, a1, a2, V, rq1, rq2, rv1, rv2, x1, x2)
            if f1 <= x1 and f2 <= x2:
                ok = True
                break
        if not ok:
            break
        if rnd == 0:
            # (the model path's range is taken on the integration grid, between whose
            # points it reaches at most the grid margin further)
            r2 = rq2 + rv2 * dt + 0.5 * x2 * dt * dt + P[P_MGRID]
            C = postures(P, lo2 - r2, hi2 + r2)
    RQ1 = rq1 + rv1 * dt + 0.5 * x1 * dt * dt
    RQ2 = rq2 + rv2 * dt + 0.5 * x2 * dt * dt
    RV1 = rv1 + x1 * dt
    RV2 = rv2 + x2 * dt
    return ok, n1, n2, w1, w2, RQ1, RQ2, RV1, RV2, lo1 - RQ1, hi1 + RQ1, lo2 - RQ2, hi2 + RQ2


@njit(cache=True)
def _step_then_plan(P, q1, q2, v1, v2, rq1, rq2, rv1, rv2, t1, t2, lag, slack, grow):
    """The held step of ``t`` from the box around ``(q, v)``, inside the limits, then the
    tube plan from the box it leads to, grown by ``grow`` noise bounds (a new action's
    margin: the next step's measured box then lies in the box certified, so the plan re-made
    there, with the torque β_r gives at the measurement, tends to pass too).
    Returns ``(safe, plan steps)``."""
    mg = P[P_MGRID] + slack
    ok, n1, n2, w1, w2, R1, R2, S1, S2, lo1, hi1, lo2, hi2 = enclose_step(
        P, q1, q2, v1, v2, rq1, rq2, rv1, rv2, t1, t2)
    if not (ok and lo1 >= P[P_QMIN[0]] + mg and hi1 <= P[P_QMAX[0]] - mg
            and lo2 >= P[P_QMIN[1]] + mg and hi2 <= P[P_QMAX[1]] - mg
            and abs(w1) + S1 <= P[P_VMAX1] and abs(w2) + S2 <= P[P_VMAX2]):
        return False, 0
    # the largest motion over the step, for β_r's one-step-old input after it
    mq1 = abs(n1 - q1) + R1 + rq1
    mq2 = abs(n2 - q2) + R2 + rq2
    mv1 = abs(w1 - v1) + S1 + rv1
    mv2 = abs(w2 - v2) + S2 + rv2
    R1 += grow * P[P_NQ]
    R2 += grow * P[P_NQ]
    S1 += grow * P[P_NDQ]
    S2 += grow * P[P_NDQ]
    return tube_plan(P, n1 - R1, n1 + R1, w1 - S1, w1 + S1, n2 - R2, n2 + R2, w2 - S2, w2 + S2,
                     lag, mq1, mq2, mv1, mv2, slack)


@njit(cache=True)
def tube_accept(P, q1, q2, v1, v2, t1, t2, xj, timing, slack, grow):
    """Is holding ``t`` certified for every plant of the box and every true state within the
    noise of the measured ``(q, v)``? ``timing`` as in :func:`guard.search.accept`; ``xj``
    holds the centre (0–3) and radii (4–7) of the box the pending torque leads to; ``grow``
    as in :func:`_step_then_plan`. Returns ``(certified, plan steps)``."""
    nq = P[P_NQ]
    nv = P[P_NDQ]
    spent = 0
    # a loop over the two worlds, not two calls with the constants False and True: numba
    # compiles a function once per literal argument, and the plan is the largest
    for k in range(2):
        lag = k == 1
        if (not lag and timing == 2) or (lag and timing == 0):
            continue
        if not lag:
            ok, n = _step_then_plan(P, q1, q2, v1, v2, nq, nq, nv, nv, t1, t2, lag, slack, grow)
        elif not math.isfinite(xj[4]):
            # a pending step whose enclosure did not close (xj's radii infinite) certifies
            # nothing
            ok, n = False, 0
        else:
            ok, n = _step_then_plan(P, xj[0], xj[1], xj[2], xj[3], xj[4], xj[5], xj[6], xj[7],
                                    t1, t2, lag, slack, grow)
        spent += n
        if not ok:
            return False, spent
    return True, spent


# ----------------------------------------------------------------------------- build time


#: Fields of ``P`` that :func:`_coefficients` reads (the model and the position limits).
_COEFF_FIELDS = (P_A, P_B, P_D, P_G1, P_G2, P_QMIN1, P_QMAX1, P_QMIN2, P_QMAX2)


def _coefficients(P, arm, lo, hi) -> dict:
    """The uniform deviation coefficients of :func:`_dev` (sup over every posture).

    They do not depend on δt: kept per model, limits and box, so that a guard rebuilt for
    another step (an FMU whose host steps by another size) does not search again."""
    return dict(_cached(("whole", P, arm, lo, hi), lambda: _scan_coefficients(P, arm, lo, hi)))


_COEFF_CACHE: dict = {}


def _cached(what, scan):
    """``scan()``, kept per ``what`` = (kind, ``P``, model, box corners): the fields of ``P``
    it reads (:data:`_COEFF_FIELDS`), not δt; the oldest of 64 entries makes room."""
    kind, P, arm, lo, hi = what
    key = (kind, tuple(float(P[f]) for f in _COEFF_FIELDS), arm, lo, hi)
    hit = _COEFF_CACHE.get(key)
    if hit is None:
        if len(_COEFF_CACHE) >= 64:
            _COEFF_CACHE.pop(next(iter(_COEFF_CACHE)))
        hit = _COEFF_CACHE[key] = scan()
    return hit


def _cell_coefficients(P, arm, lo, hi, whole) -> tuple:
    """The same bounds per cell of joint 2's range (rows of :data:`CELL_FIELDS`), cached
    like :func:`_coefficients`; ``whole`` the bounds over every posture
    (:func:`guard.enclosure.deviation_bounds`' keys)."""
    return _cached(("cells", P, arm, lo, hi), lambda: _scan_cells(P, arm, lo, hi, whole))


def _scan_cells(P, arm, lo, hi, whole) -> tuple:
    qmin = (P[P_QMIN1], P[P_QMIN2])
    qmax = (P[P_QMAX1], P[P_QMAX2])
    # the same per cell of joint 2's range (any q1): each an upper bound over its cell, and
    # so is the bound over every posture, so the smaller of the two is kept; the search per
    # cell stops at 2 % (its budget runs out first near the worst cell, where the global
    # bound is the tighter)
    edges = np.linspace(qmin[1], qmax[1], TUBE_CELLS + 1)
    cells = []
    for a, b in zip(edges[:-1], edges[1:]):
        c = deviation_bounds(arm, lo, hi, (qmin[0], a), (qmax[0], b), tol=0.02, budget=10_000)
        c = {k: min(v, whole[k]) for k, v in c.items()}
        fm = max(1.0, c["PMI11"] / c["MI11"], c["PMI12"] / c["MI12"],
                 c["PMI22"] / c["MI22"]) * (1 + 2.0 ** -50)
        cells.append(tuple(fm if k == "FM" else c[k] for k in CELL_FIELDS))
    return tuple(cells)


def _scan_coefficients(P, arm, lo, hi) -> dict:
    qmin = (P[P_QMIN1], P[P_QMIN2])
    qmax = (P[P_QMAX1], P[P_QMAX2])
    # the deviations and |M⁻¹| bounds: sound (interval branch and bound, guard.enclosure)
    en = deviation_bounds(arm, lo, hi, qmin, qmax)
    out = {"whole": en, "a1_0": en["R11"], "a2_0": en["R12"], "a1_1": en["R21"], "a2_1": en["R22"],
           "cor_0": en["C1"], "cor_1": en["C2"], "g_0": en["G1"], "g_1": en["G2"],
           "minv": (en["MI11"], en["MI12"], en["MI22"]),
           # a plant's |M⁻¹| entries against the model's: the largest ratio of the bounds,
           # an ulp up so that fm · MI is not below PMI after the division's rounding
           "fm": max(1.0, en["PMI11"] / en["MI11"], en["PMI12"] / en["MI12"],
                     en["PMI22"] / en["MI22"]) * (1 + 2.0 ** -50)}
    # the shape of the braking box (its realizability is checked, in interval arithmetic,
    # wherever it is used: braking_scale): the largest |M| entries and gravity torques over
    # every posture, sampled
    q2 = np.linspace(P[P_QMIN2], P[P_QMAX2], 1441)
    q1 = np.linspace(P[P_QMIN1], P[P_QMAX1], 181)
    c2 = np.cos(q2)
    C1 = np.cos(q1)[:, None]
    C12 = np.cos(q1[:, None] + q2[None, :])
    out["m11"] = float(np.abs(P[P_A] + 2 * P[P_B] * c2).max())
    out["m12"] = float(np.abs(P[P_D] + P[P_B] * c2).max())
    cell = q1[1] - q1[0] + q2[1] - q2[0]
    out["G1"] = float(np.abs(P[P_G1] * C1 + P[P_G2] * C12).max() + (abs(P[P_G1]) + 2 * abs(P[P_G2])) * cell)
    out["G2"] = float(np.abs(P[P_G2] * C12).max() + 2 * abs(P[P_G2]) * cell)
    return out


@njit(cache=True)
def _verify(P, lag, S1, S2, mq1, mq2, mv1, mv2):
    """One :func:`plan_step` of the whole terminal set ``|s_i| ≤ S_i`` (every position the
    plan margin allows); returns ``(inside, S1', S2', mq1', mq2', mv1', mv2')``: True when
    it maps into itself, and the image's speed bounds and motion."""
    mg = P[P_MGRID]
    b = np.array([P[P_QMIN1] + mg, P[P_QMAX1] - mg, -S1, S1,
                  P[P_QMIN2] + mg, P[P_QMAX2] - mg, -S2, S2])
    ok, m1, m2, w1, w2 = plan_step(P, b, lag, mq1, mq2, mv1, mv2, mg)
    inside = (ok and b[2] >= -S1 and b[3] <= S1 and b[6] >= -S2 and b[7] <= S2
              and b[0] >= P[P_QMIN1] + mg and b[1] <= P[P_QMAX1] - mg
              and b[4] >= P[P_QMIN2] + mg and b[5] <= P[P_QMAX2] - mg)
    if lag:
        inside = inside and m1 <= mq1 and m2 <= mq2 and w1 <= mv1 and w2 <= mv2
    return (inside, max(abs(b[2]), abs(b[3])), max(abs(b[6]), abs(b[7])), m1, m2, w1, w2)


@njit(cache=True)
def _terminal_set(P, lag):
    """The least ``S`` (and motion bounds) whose terminal set maps into itself, by iterating
    the map on the set. Returns ``(ok, S1, S2, mq1, mq2, mv1, mv2)``; ``ok`` False when it
    does not settle or the proof fails. (A kernel: the build searches ~10⁴ of them.) The
    iteration may contract slowly (one step late under a ±10 % box, by ~0.995 per step at
    the gentle brake that box needs): it runs up to 20 000 steps, ~1 ms."""
    S1 = S2 = 1e-9
    mq1 = mq2 = mv1 = mv2 = 0.0
    for _ in range(20000):
        _, n1, n2, a1, a2, b1, b2 = _verify(P, lag, S1, S2, mq1, mq2, mv1, mv2)
        if not (math.isfinite(n1) and math.isfinite(n2)) or n1 > P[P_VMAX1] or n2 > P[P_VMAX2]:
            return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        if n1 <= S1 and n2 <= S2 and (not lag or (a1 <= mq1 and a2 <= mq2
                                                  and b1 <= mv1 and b2 <= mv2)):
            break
        S1, S2 = max(S1, n1), max(S2, n2)
        mq1, mq2, mv1, mv2 = max(mq1, a1), max(mq2, a2), max(mv1, b1), max(mv2, b2)
    # a margin over the fixed point, then the proof: one step of the whole set
    S1, S2 = S1 * 1.02 + 1e-12, S2 * 1.02 + 1e-12
    mq1, mq2 = mq1 * 1.02 + 1e-15, mq2 * 1.02 + 1e-15
    mv1, mv2 = mv1 * 1.02 + 1e-15, mv2 * 1.02 + 1e-15
    ok = _verify(P, lag, S1, S2, mq1, mq2, mv1, mv2)[0]
    return ok, S1, S2, mq1, mq2, mv1, mv2


@njit(cache=True)
def _widest_terminal_set(P, lag, S1, S2, mq1, mq2, mv1, mv2):
    """The widest terminal set, of the least one (:func:`_terminal_set`'s
    ``S1, S2, mq1, mq2, mv1, mv2``) scaled by powers of two, that still maps into itself
    (the same proof, :func:`_verify`): a plan may end as soon as its boxes enter it. The
    least set's speeds are of the order of the noise (micro-radians per second without any),
    which a plan braking at β_r's gentle cap takes hundreds of steps more to reach. Returns
    the same tuple as :func:`_terminal_set`."""
    best = (True, S1, S2, mq1, mq2, mv1, mv2)
    f = 1.0
    for _ in range(40):
        f *= 2.0
        T1, T2 = S1 * f, S2 * f
        if T1 > P[P_VMAX1] or T2 > P[P_VMAX2]:
            break
        a1, a2, b1, b2 = mq1 * f, mq2 * f, mv1 * f, mv2 * f
        ok = False
        for _ in range(200):
            inside, n1, n2, m1, m2, w1, w2 = _verify(P, lag, T1, T2, a1, a2, b1, b2)
            if inside:
                ok = True
                break
            if not lag or not (n1 <= T1 and n2 <= T2):
                break
            # one step late: the motion the set is verified for must bound its image's
            a1 = max(a1, m1 * 1.02 + 1e-15)
            a2 = max(a2, m2 * 1.02 + 1e-15)
            b1 = max(b1, w1 * 1.02 + 1e-15)
            b2 = max(b2, w2 * 1.02 + 1e-15)
        if not ok:
            break
        best = (True, T1, T2, a1, a2, b1, b2)
    return best


@njit(cache=True)
def _reach(P, lag, k, m1, m2, nmax):
    """Does every path from rung ``k``'s box (speeds and motions 2^k times the terminal
    sets', positions ``m`` inside the plan margin) stay inside and enter a lower rung (those
    ``P_NFUN`` counts) within ``nmax`` steps? The same map as a plan's."""
    mg = P[P_MGRID]
    f = 2.0 ** k
    S1 = (P[P_TSL[0]] if lag else P[P_TS[0]]) * f
    S2 = (P[P_TSL[1]] if lag else P[P_TS[1]]) * f
    b = np.array([P[P_QMIN1] + mg + m1, P[P_QMAX1] - mg - m1, -S1, S1,
                  P[P_QMIN2] + mg + m2, P[P_QMAX2] - mg - m2, -S2, S2])
    if b[0] > b[1] or b[4] > b[5]:
        return False
    mq1 = mq2 = mv1 = mv2 = 0.0
    if lag:
        mq1, mq2 = P[P_TMQ[0]] * f, P[P_TMQ[1]] * f
        mv1, mv2 = P[P_TMV[0]] * f, P[P_TMV[1]] * f
    for _ in range(nmax):
        ok, mq1, mq2, mv1, mv2 = plan_step(P, b, lag, mq1, mq2, mv1, mv2, mg)
        if not ok:
            return False
        if _terminal(P, b, lag, mq1, mq2, mv1, mv2, mg):
            return True
    return False


def _funnel(P, lag) -> None:
    """Build the funnel's rungs above the terminal sets (``P_NFUN``, ``P_FM``) for one
    world: rung ``k`` doubles rung ``k − 1``'s speeds and motions and is kept, with the
    least margins (each joint's grown from the rung below by doublings of ``2^k S δt``), when
    every path from it provably enters a lower rung (:func:`_reach`); the first rung that
    does not ends the funnel. A plan may end as soon as its boxes enter any rung: without
    it a plan braked at β_r's gentle cap spent most of its steps creeping from ~0.05 rad/s
    down to the terminal sets' ~1e-4."""
    w = int(lag)
    P[P_NFUN[w]] = 1.0
    P[P_FM[w, 0, 0]] = P[P_FM[w, 0, 1]] = 0.0
    dt = P[P_DT]
    S = np.array([P[P_TSL[i]] if lag else P[P_TS[i]] for i in range(2)])
    span = np.array([P[P_QMAX1] - P[P_QMIN1], P[P_QMAX2] - P[P_QMIN2]]) - 2 * P[P_MGRID]
    for k in range(1, FUNNEL_RUNGS):
        if S[0] * 2.0 ** k > P[P_VMAX1] or S[1] * 2.0 ** k > P[P_VMAX2]:
            return
        prev = np.array([P[P_FM[w, k - 1, 0]], P[P_FM[w, k - 1, 1]]])
        for j in range(20):
            marg = prev + S * 2.0 ** k * dt * 2.0 ** j
            if np.any(2 * marg >= span):
                return
            if _reach(P, lag, k, marg[0], marg[1], 4000):
                break
        else:
            return
        P[P_FM[w, k, 0]], P[P_FM[w, k, 1]] = marg
        P[P_NFUN[w]] = k + 1.0


def _brake_and_buffers(P, lag):
    """``(score, c, κ δt, Y, gs, lg)``: over the caps of :data:`TUBE_CAPS`, the strongest
    brake whose best buffers (:func:`_buffers`) are shallow, else the one with the shallowest
    buffers; None when no cap has terminal sets that verify."""
    best = None
    for c in TUBE_CAPS:
        P[P_TCB] = c
        got = _buffers(P, lag)
        if got is None:
            continue
        if best is None or got[0] < best[0]:
            best = (got[0], c) + got[1:]
        if got[0] <= SHALLOW:
            break
    P[P_TCB] = TUBE_CAPS[0] if best is None else best[1]
    return best


def _buffers(P, lag):
    """``(score, κ δt, Y, gs, lag)``: the buffer depths ``Y`` (and feedback) of the shallowest
    buffers whose terminal sets verify in both worlds (only at once unless ``lag``), with
    those sets, for β_r's present cap ``P_TCB``; None (and the worst-case rollout's own
    buffers kept) when none does."""
    dt = P[P_DT]
    kept = P[P_KBUF], P[P_BUF[0]], P[P_BUF[1]]
    mg = P[P_MGRID]
    span = np.array([P[P_QMAX1] - P[P_QMIN1], P[P_QMAX2] - P[P_QMIN2]]) - 2 * mg
    best = None
    for kd in KAPPAS:
        P[P_KBUF] = kd
        # depths from a micro-radian-scale start up to 40 % of the range, doubling
        base = (P[P_TCB] * (P[P_NDQ] + kd / dt * P[P_NQ]) * dt + 1e-7) / kd * np.ones(2)
        for k in range(40):
            Y = base * 2.0 ** k
            if np.any(2.5 * Y > span):
                break
            P[P_BUF[0]], P[P_BUF[1]] = mg + Y
            gs = _terminal_set(P, False)
            if not gs[0]:
                continue
            lg = _terminal_set(P, True) if lag else gs
            if not lg[0]:
                continue
            score = float(np.max(Y / span))
            if best is None or score < best[0]:
                best = (score, kd, Y, gs, lg)
            break
    if best is None:
        P[P_KBUF], P[P_BUF[0]], P[P_BUF[1]] = kept
    return best


def _write_cells(P, rows) -> None:
    for c, row in enumerate(rows):
        for j, v in enumerate(row):
            P[P_TQ[c, j]] = v


def share_condition(r11, r12, r21, r22) -> tuple[float, bool]:
    """``((1 − R11)(1 − R22) − R12 R21, holds)`` for per-entry shares ``R``: whether a
    per-joint proportional brake can be shown to contract at all under them (a nonnegative
    2 × 2 matrix's spectral radius below 1: both own shares below 1 and the margin
    positive), whatever its gains or cap."""
    margin = float((1.0 - r11) * (1.0 - r22) - r12 * r21)
    return margin, bool(r11 < 1.0 and r22 < 1.0 and margin > 0.0)


def contraction_margin(P: np.ndarray) -> tuple[float, bool]:
    """:func:`share_condition` of the tube's per-entry shares in ``P``."""
    return share_condition(P[P_TR11], P[P_TR12], P[P_TR21], P[P_TR22])


def gravity_shares(P: np.ndarray) -> tuple:
    """Per joint, the bound on the plant's gravity error over the braking box's shape
    (``P_TG_i / P_TACC_i``); None for a joint with no braking box."""
    return tuple(float(P[g] / P[a]) if P[a] else None
                 for g, a in ((P_TG1, P_TACC1), (P_TG2, P_TACC2)))


def no_tube_reason(P: np.ndarray, delay_steps: int = -1) -> str:
    """Why :func:`fill_tube` found no tube for ``P``, in words, from the fields its build
    wrote ('' when it found one, or nothing is declared). The two causes measured on
    randomized arms (docs/design.md §11, *Where no tube verifies*) are named with their
    numbers: the per-entry shares of the plant's deviation, under which a per-joint brake
    cannot be shown to contract, and the bound on the plant's gravity error."""
    if P[P_TOK] != 0.0 or P[P_ROBUST] == 0.0:
        return ""
    if delay_steps > 0:
        return "a declared delay (delay_steps >= 1) has no tube: set delay_steps to -1 or 0"
    if P[P_TACC1] == 0.0 or P[P_TACC2] == 0.0:
        return ("the torque limits do not exceed the model's gravity torque at every posture "
                "within the limits, so no braking box is realizable everywhere")
    margin, contracts = contraction_margin(P)
    why = []
    if not contracts:
        why.append(f"a plant of the box can take back more than a per-joint brake commands "
                   f"(the deviation's shares R11 {P[P_TR11]:.2f}, R12 {P[P_TR12]:.2f}, "
                   f"R21 {P[P_TR21]:.2f}, R22 {P[P_TR22]:.2f}: "
                   f"(1 - R11)(1 - R22) - R12 R21 = {margin:+.2f} <= 0)")
    shares = gravity_shares(P)
    if max(shares) > 0.0:
        i = int(shares[1] > shares[0])
        why.append(f"the plant's gravity error may push joint {i + 1} at up to "
                   f"{shares[i]:.2f} of its braking box ({P[(P_TG1, P_TG2)[i]]:.3g} rad/s^2)")
    if not why:
        noise = " with the declared noise" if P[P_NQ] > 0.0 or P[P_NDQ] > 0.0 else ""
        why.append(f"no braking cap, buffer feedback or depth gives terminal sets that map "
                   f"into themselves at dt = {P[P_DT]:g} s{noise}")
    return "; ".join(why)


def fill_tube(P: np.ndarray, arm, lo, hi, delay_steps: int = -1, cells: bool = True) -> None:
    """Write the robust certificate's fields of ``P`` (``P_T*``, ``P_KBUF``, ``P_BUF*``).

    ``arm`` the model, ``lo`` and ``hi`` the corners of the parameter box
    (:func:`guard.robust.param_box`); ``delay_steps`` the guard's
    (:class:`guard.params.GuardParams`): the one-step-late world is verified only when the
    ordering is unknown (−1), and a declared delay (≥ 1), whose prediction the tube does not
    enclose, gets no tube.
    Leaves ``P_TOK = 0`` (no robust action certified) when the torque limits cannot brake at
    every posture, or no buffer depth gives terminal sets that verify. ``cells`` False keeps
    every cell at the bounds over every posture (a valid, looser tube, ~5× quicker to build):
    the buffers, which the worst-case rollout reads too, are chosen before the cells and
    are the same.
    """
    P[P_TOK] = 0.0
    if delay_steps > 0:
        return
    co = _coefficients(P, arm, lo, hi)
    P[P_TR11], P[P_TR12] = co["a1_0"], co["a2_0"]
    P[P_TR21], P[P_TR22] = co["a1_1"], co["a2_1"]
    P[P_TC1], P[P_TC2] = co["cor_0"], co["cor_1"]
    P[P_TG1], P[P_TG2] = co["g_0"], co["g_1"]
    P[P_TMI11], P[P_TMI12], P[P_TMI22] = co["minv"]
    P[P_TFM] = co["fm"]
    # every cell at the bound over every posture while the tube is searched for; once one
    # verifies, the bounds per cell (~5 s of interval search; none is spent on a box that
    # has no tube). The terminal sets stay proven: the map only shrinks with the bounds
    _write_cells(P, [tuple(all_postures(P))] * TUBE_CELLS)
    # the shape of β_r's braking box: each joint's reach at rest over every posture
    slack1 = P[P_TMAX1] - co["G1"]
    slack2 = P[P_TMAX2] - co["G2"]
    if slack1 <= 0 or slack2 <= 0:
        return
    P[P_TACC1], P[P_TACC2] = slack1 / co["m11"], slack2 / abs(P[P_D])
    # the largest scale any state allows (the rest posture of least inertia): the upper
    # bound over cells that cover the range (braking_scale's bound over a box of postures)
    q2 = np.linspace(P[P_QMIN2], P[P_QMAX2], 361)
    P[P_TLUP] = max(braking_scale(P, 0.0, 0.0, a, b, 0.0, 0.0)[1] for a, b in zip(q2[:-1], q2[1:]))
    best = _brake_and_buffers(P, delay_steps < 0)
    if best is None:
        return
    _, P[P_TCB], kd, Y, gs, lg = best
    if cells:
        _write_cells(P, _cell_coefficients(P, arm, lo, hi, co["whole"]))
    P[P_KBUF] = kd
    P[P_BUF[0]], P[P_BUF[1]] = P[P_MGRID] + Y
    gs = _widest_terminal_set(P, False, *gs[1:])
    lg = _widest_terminal_set(P, True, *lg[1:]) if delay_steps < 0 else gs
    P[P_TS[0]], P[P_TS[1]] = gs[1:3]
    P[P_TSL[0]], P[P_TSL[1]] = lg[1:3]
    P[P_TMQ[0]], P[P_TMQ[1]] = lg[3:5]
    P[P_TMV[0]], P[P_TMV[1]] = lg[5:7]
    _funnel(P, False)
    if delay_steps < 0:
        _funnel(P, True)
    else:
        P[P_NFUN[1]] = 1.0
    P[P_TOK] = 1.0
