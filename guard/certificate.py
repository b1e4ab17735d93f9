"""The stopping-path certificate F (paper eq 22–24, 34–40; docs/design.md §2–3).

From a next state ``(q', v')`` each joint stops toward the limit it moves to along the
critically damped ray of the phase plane: with ``e`` the distance to the stopping target
``T`` and ``λ = |v'|/e`` (``λ = k/2``),

    q = T − σ ρ e,    q̇ = ρ v',    q̈ = −ρ λ v',      ρ = exp(−λ t) ∈ (0, 1].

Both joints run on one clock, so ``ρ_slave = ρ_master^(λ_s/λ_m)``: the certificate
bisects the master's ρ into cells and encloses the slave's ρ by a sound power, which
is much tighter than independent ``ρ1, ρ2 ∈ [0, 1]`` (docs/design.md §3).

A state box is *certified* (returns 1) when the interval enclosure of the torque
``M(q) q̈ + C(q, q̇) q̇ + G(q)`` over every cell stays within ``±τ_max``; it is proven
*infeasible* (−1) when some cell's enclosure lies wholly outside, since every path from
the box passes through every ρ of that cell; otherwise it is undecided (0).

The guard's parameter vector ``P`` is laid out in :mod:`guard.layout`.
"""
from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from .interval import add, dn, icos, ipow01, isin, mul, scale, sqr, sub, up
from .layout import (P_A, P_B, P_D, P_DEPTH, P_G1, P_G2, P_MHARD, P_MSTOP, P_QMAX, P_QMAX1,
                     P_QMAX2, P_QMIN, P_QMIN1, P_QMIN2, P_SAMPLES, P_TMAX1, P_TMAX2, P_VMAX)

CERTIFIED, UNDECIDED, INFEASIBLE = 1, 0, -1

#: One joint's stopping-path data for the part of a state box moving toward one limit:
#: ``active`` 1.0 when that part exists, the stopping ``target`` [rad], the distance
#: ``e`` to it [rad], the speed ``v`` toward it [rad/s], the deceleration magnitude
#: ``amag = v²/e`` at ρ = 1 [rad/s²] and the rate ``lam = v/e`` [1/s], each as lo/hi bounds.
JointPath = namedtuple("JointPath", "active target e_lo e_hi v_lo v_hi amag_lo amag_hi "
                                    "lam_lo lam_hi")


@njit(cache=True)
def _joint_path(ql, qh, vl, vh, t_lo, t_hi):
    """Per-joint stopping-path data for a state box, stopping at targets ``t_lo``/``t_hi``.

    Returns ``(status, up, dn)``: ``status`` is 1 when a path exists for every point,
    0/−1 as for F; ``up``/``dn`` are the :data:`JointPath` of the part of the box moving
    up/down (inactive when there is none). The velocity bounds are signed (``dn``'s are
    ≤ 0) and the deceleration and rate bounds are magnitudes.
    """
    z = JointPath(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    upd = z
    dnd = z
    status = 1
    if vh > 0.0:
        tgt = t_hi
        el = dn(tgt - qh)
        eh = up(tgt - ql)
        v0 = max(vl, 0.0)
        if el <= 0.0:
            if vl > 0.0 and eh <= 0.0:
                return -1, z, z
            status = 0
        else:
            al, _ = sqr(v0, v0)
            _, ah = sqr(vh, vh)
            upd = JointPath(1.0, tgt, el, eh, v0, vh, dn(al / eh), up(ah / el), dn(v0 / eh),
                            up(vh / el))
    if vl < 0.0:
        tgt = t_lo
        el = dn(ql - tgt)
        eh = up(qh - tgt)
        v1 = min(vh, 0.0)
        if el <= 0.0:
            if vh < 0.0 and eh <= 0.0:
                return -1, z, z
            status = 0
        else:
            al, _ = sqr(v1, v1)
            _, ah = sqr(vl, vl)
            dnd = JointPath(1.0, tgt, el, eh, vl, v1, dn(al / eh), up(ah / el), dn(-v1 / eh),
                            up(-vl / el))
    return status, upd, dnd


@njit(cache=True, inline="always")
def _rate_range(upd, dnd):
    """Bounds of a joint's stopping rate λ [1/s] over both directions (0 when at rest)."""
    lo = min(upd.lam_lo if upd.active > 0.0 else np.inf, dnd.lam_lo if dnd.active > 0.0 else np.inf)
    if lo == np.inf:
        lo = 0.0
    return lo, max(upd.lam_hi, dnd.lam_hi)


@njit(cache=True, inline="always")
def _cell_state(upd, dnd, ql, qh, rl, rh):
    """Enclosures of (q, q̇, q̈) of one joint for ρ ∈ [rl, rh]."""
    pl = np.inf
    ph = -np.inf
    vl_ = np.inf
    vh_ = -np.inf
    al_ = np.inf
    ah_ = -np.inf
    if upd.active > 0.0:
        tgt, el, eh, v0, v1, a0, a1 = (upd.target, upd.e_lo, upd.e_hi, upd.v_lo, upd.v_hi,
                                       upd.amag_lo, upd.amag_hi)
        pl = min(pl, dn(tgt - up(rh * eh)))
        ph = max(ph, up(tgt - dn(rl * el)))
        vl_ = min(vl_, dn(rl * v0))
        vh_ = max(vh_, up(rh * v1))
        al_ = min(al_, -up(rh * a1))
        ah_ = max(ah_, -dn(rl * a0))
    if dnd.active > 0.0:
        tgt, el, eh, v0, v1, a0, a1 = (dnd.target, dnd.e_lo, dnd.e_hi, dnd.v_lo, dnd.v_hi,
                                       dnd.amag_lo, dnd.amag_hi)
        pl = min(pl, dn(tgt + dn(rl * el)))
        ph = max(ph, up(tgt + up(rh * eh)))
        vl_ = min(vl_, dn(rh * v0))
        vh_ = max(vh_, up(rl * v1))
        al_ = min(al_, dn(rl * a0))
        ah_ = max(ah_, up(rh * a1))
    if upd.active == 0.0 and dnd.active == 0.0:
        # v' = 0 exactly: the joint holds its position.
        return ql, qh, 0.0, 0.0, 0.0, 0.0
    return pl, ph, vl_, vh_, al_, ah_


@njit(cache=True)
def path_torque(P, p1l, p1h, v1l, v1h, a1l, a1h, p2l, p2h, v2l, v2h, a2l, a2h):
    """Enclosure of ``τ = M(q) q̈ + C(q, q̇) q̇ + G(q)`` over boxes of (q, q̇, q̈)."""
    a = P[P_A]
    b = P[P_B]
    d = P[P_D]
    c2l, c2h = icos(p2l, p2h)
    s2l, s2h = isin(p2l, p2h)
    m11l, m11h = dn(a + dn(2.0 * b * c2l)), up(a + up(2.0 * b * c2h))
    m12l, m12h = dn(d + dn(b * c2l)), up(d + up(b * c2h))
    x1 = mul(m11l, m11h, a1l, a1h)
    x2 = mul(m12l, m12h, a2l, a2h)
    vv = mul(v1l, v1h, v2l, v2h)
    v22 = sqr(v2l, v2h)
    cor = add(2.0 * vv[0], 2.0 * vv[1], v22[0], v22[1])
    bs = scale(b, s2l, s2h)
    c1 = mul(bs[0], bs[1], cor[0], cor[1])
    x12 = add(x1[0], x1[1], x2[0], x2[1])
    t1 = sub(x12[0], x12[1], c1[0], c1[1])
    y1 = mul(m12l, m12h, a1l, a1h)
    y2 = scale(d, a2l, a2h)
    v11 = sqr(v1l, v1h)
    c2 = mul(bs[0], bs[1], v11[0], v11[1])
    y12 = add(y1[0], y1[1], y2[0], y2[1])
    t2 = add(y12[0], y12[1], c2[0], c2[1])
    if P[P_G1] != 0.0 or P[P_G2] != 0.0:
        cq1 = icos(p1l, p1h)
        s12 = add(p1l, p1h, p2l, p2h)
        cq12 = icos(s12[0], s12[1])
        g12 = scale(P[P_G2], cq12[0], cq12[1])
        g11 = scale(P[P_G1], cq1[0], cq1[1])
        g1 = add(g11[0], g11[1], g12[0], g12[1])
        t1 = add(t1[0], t1[1], g1[0], g1[1])
        t2 = add(t2[0], t2[1], g12[0], g12[1])
    return t1[0], t1[1], t2[0], t2[1]


@njit(cache=True, inline="always")
def _box_status(P, q1l, q1h, q2l, q2h, v1l, v1h, v2l, v2h):
    """Position (eq 32, less the hard margin) and speed constraints of a state box, both
    sides: −1 when no point meets them, 0 when some do not, 1 when all do."""
    status = 1
    for i in range(2):
        ql = q1l if i == 0 else q2l
        qh = q1h if i == 0 else q2h
        vl = v1l if i == 0 else v2l
        vh = v1h if i == 0 else v2h
        hlo = P[P_QMIN[i]] + P[P_MHARD]
        hhi = P[P_QMAX[i]] - P[P_MHARD]
        vmax = P[P_VMAX[i]]
        if ql > hhi or qh < hlo or vl > vmax or vh < -vmax:
            return -1
        if qh > hhi or ql < hlo or vh > vmax or vl < -vmax:
            status = 0
    return status


@njit(cache=True, inline="always")
def _one_clock(u1, d1, u2, d2):
    """The joint with the faster stop is the master; the slave's ρ is the master's to the
    power ``λ_s/λ_m``, whose range is returned: ``(master_is_joint1, pow_lo, pow_hi)``."""
    lam1l, lam1h = _rate_range(u1, d1)
    lam2l, lam2h = _rate_range(u2, d2)
    master1 = lam1h >= lam2h
    if master1:
        lml, lmh, lsl, lsh = lam1l, lam1h, lam2l, lam2h
    else:
        lml, lmh, lsl, lsh = lam2l, lam2h, lam1l, lam1h
    if lmh <= 0.0:
        return master1, 0.0, 0.0
    rl = max(dn(lsl / lmh), 0.0)
    rh = up(lsh / lml) if lml > 0.0 else np.inf
    return master1, rl, rh


@njit(cache=True)
def _cell_torque(P, u1, d1, u2, d2, q1l, q1h, q2l, q2h, r1l, r1h, r2l, r2h):
    """Enclosure ``(t1l, t1h, t2l, t2h)`` of the path torque over one cell of (ρ1, ρ2)."""
    p1l, p1h, w1l, w1h, a1l, a1h = _cell_state(u1, d1, q1l, q1h, r1l, r1h)
    p2l, p2h, w2l, w2h, a2l, a2h = _cell_state(u2, d2, q2l, q2h, r2l, r2h)
    return path_torque(P, p1l, p1h, w1l, w1h, a1l, a1h, p2l, p2h, w2l, w2h, a2l, a2h)


@njit(cache=True)
def certify_state(P, q1l, q1h, q2l, q2h, v1l, v1h, v2l, v2h):
    """F for a box of next states (positions [rad], velocities [rad/s]): 1, 0 or −1."""
    status = _box_status(P, q1l, q1h, q2l, q2h, v1l, v1h, v2l, v2h)
    if status != 1:
        return status
    if P[P_SAMPLES] > 0:
        return _certify_sampled(P, q1l, q1h, q2l, q2h, v1l, v1h, v2l, v2h)
    ms = P[P_MHARD] + P[P_MSTOP]
    s1, u1, d1 = _joint_path(q1l, q1h, v1l, v1h, P[P_QMIN1] + ms, P[P_QMAX1] - ms)
    if s1 == -1:
        return -1
    s2, u2, d2 = _joint_path(q2l, q2h, v2l, v2h, P[P_QMIN2] + ms, P[P_QMAX2] - ms)
    if s2 == -1:
        return -1
    if s1 == 0 or s2 == 0:
        return 0
    master1, rl, rh = _one_clock(u1, d1, u2, d2)
    t1max = P[P_TMAX1]
    t2max = P[P_TMAX2]
    # The path starts at ρ = 1 for every point of the box: if the torque there is out of
    # range everywhere, no point is valid. This is where infeasibility is provable, since
    # every cell reaching ρ = 0 contains the holding torque (docs/design.md §3).
    t1l, t1h, t2l, t2h = _cell_torque(P, u1, d1, u2, d2, q1l, q1h, q2l, q2h,
                                      1.0, 1.0, 1.0, 1.0)
    if t1l > t1max or t1h < -t1max or t2l > t2max or t2h < -t2max:
        return -1
    return _bisect_rho(P, u1, d1, u2, d2, q1l, q1h, q2l, q2h, master1, rl, rh)


@njit(cache=True, inline="always")
def _bisect_rho(P, u1, d1, u2, d2, q1l, q1h, q2l, q2h, master1, rl, rh):
    """Depth-first bisection of the master's ρ ∈ [0, 1], the high-ρ half first: the torque
    is largest near the start of the stop, so undecided cells are found early."""
    t1max = P[P_TMAX1]
    t2max = P[P_TMAX2]
    depth_max = int(P[P_DEPTH])
    st_lo = np.empty(depth_max + 2)
    st_hi = np.empty(depth_max + 2)
    st_d = np.empty(depth_max + 2, dtype=np.int64)
    st_lo[0] = 0.0
    st_hi[0] = 1.0
    st_d[0] = 0
    n = 1
    while n > 0:
        n -= 1
        ra = st_lo[n]
        rb = st_hi[n]
        dep = st_d[n]
        sl, sh = ipow01(ra, rb, rl, rh)
        if master1:
            r1l, r1h, r2l, r2h = ra, rb, sl, sh
        else:
            r1l, r1h, r2l, r2h = sl, sh, ra, rb
        t1l, t1h, t2l, t2h = _cell_torque(P, u1, d1, u2, d2, q1l, q1h, q2l, q2h,
                                          r1l, r1h, r2l, r2h)
        if t1l > t1max or t1h < -t1max or t2l > t2max or t2h < -t2max:
            return -1
        if t1l < -t1max or t1h > t1max or t2l < -t2max or t2h > t2max:
            if dep >= depth_max:
                # Undecided: stop here (a later −1 would only prune, and costs time).
                return 0
            mid = 0.5 * (ra + rb)
            st_lo[n] = ra
            st_hi[n] = mid
            st_d[n] = dep + 1
            st_lo[n + 1] = mid
            st_hi[n + 1] = rb
            st_d[n + 1] = dep + 1
            n += 2
    return 1


@njit(cache=True)
def sampled_point(P, q1, q2, v1, v2):
    """Torque check of one state's stopping path at ``N = P[P_SAMPLES]`` values of ρ only.

    This is what "checking some sampled points" means (paper Section III-B): cheap, and
    blind to a torque peak between samples. Returns True when every sample is within limits.
    """
    n = int(P[P_SAMPLES])
    ms = P[P_MHARD] + P[P_MSTOP]
    tg1 = P[P_QMAX1] - ms if v1 > 0 else P[P_QMIN1] + ms
    tg2 = P[P_QMAX2] - ms if v2 > 0 else P[P_QMIN2] + ms
    e1 = abs(tg1 - q1)
    e2 = abs(tg2 - q2)
    if (v1 != 0.0 and e1 <= 0.0) or (v2 != 0.0 and e2 <= 0.0):
        return False
    l1 = abs(v1) / e1 if v1 != 0.0 else 0.0
    l2 = abs(v2) / e2 if v2 != 0.0 else 0.0
    lm = max(l1, l2)
    for k in range(n):
        rm = 1.0 - k / (n - 1) if n > 1 else 1.0
        r1 = rm ** (l1 / lm) if lm > 0 else 1.0
        r2 = rm ** (l2 / lm) if lm > 0 else 1.0
        s1 = 1.0 if v1 > 0 else -1.0
        s2 = 1.0 if v2 > 0 else -1.0
        p1 = tg1 - s1 * r1 * e1 if v1 != 0.0 else q1
        p2 = tg2 - s2 * r2 * e2 if v2 != 0.0 else q2
        t1l, t1h, t2l, t2h = path_torque(P, p1, p1, r1 * v1, r1 * v1, -r1 * l1 * v1, -r1 * l1 * v1,
                                         p2, p2, r2 * v2, r2 * v2, -r2 * l2 * v2, -r2 * l2 * v2)
        t1 = 0.5 * (t1l + t1h)
        t2 = 0.5 * (t2l + t2h)
        if abs(t1) > P[P_TMAX1] or abs(t2) > P[P_TMAX2]:
            return False
    return True


@njit(cache=True)
def _certify_sampled(P, q1l, q1h, q2l, q2h, v1l, v1h, v2l, v2h):
    """F for the sampled foil: the box's centre and its low/high corners, sampled."""
    ok = 0
    for c in range(3):
        f = 0.5 if c == 0 else (0.0 if c == 1 else 1.0)
        q1 = q1l + f * (q1h - q1l)
        q2 = q2l + f * (q2h - q2l)
        v1 = v1l + f * (v1h - v1l)
        v2 = v2l + f * (v2h - v2l)
        if sampled_point(P, q1, q2, v1, v2):
            ok += 1
    if ok == 3:
        return 1
    if ok == 0:
        return -1
    return 0
