"""The backup plan: a braking policy executed with held torques, and its rollout certificate.

Recursive feasibility (docs/design.md §4) rests on one object: a deterministic braking
policy ``β(x)`` that the guard itself executes, one held torque per control period, when it
has nothing better. A state ``x`` is *safe* when the rollout of ``β`` from ``x`` -- the very
sequence of held torques the guard would apply, integrated on the guard's model -- comes to
rest inside the limits (less the hard margin) without exceeding a torque or speed limit.

If an action ``u`` at step k leads to a safe ``x_{k+1}``, then at step k+1 the action
``β(x_{k+1})`` leads to the rollout's next state, whose rollout is the tail of the one
already checked: a certified continuation exists at every step, by construction.

``β`` brakes every joint as hard as the *coupled* torque limits allow (a 2-D linear
programme over the parallelogram of realizable accelerations), never accelerates a joint,
and caps each joint's deceleration at ``c |q̇| / δt`` (``c = 1/4``): the stop then also
converges when the master applies every torque one step late (the lagged recurrence
``v⁺ = v − c v⁻`` has the double root 1/2), which the Jacobi rollout checks.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .dynamics import (bias, bias_sc, coarse_step_sc, local_accel_from, mass_matrix,
                       mass_matrix_c, solve2)
from .layout import (P_AMAX, P_B, P_BUF, P_CBRAKE, P_DG1, P_DG2, P_DT, P_G1, P_G2, P_HSTEPS,
                     P_KP, P_KV, P_MGRID, P_MSTOP, P_NCOARSE, P_NDQ, P_NQ, P_NSUB, P_QMAX,
                     P_QMAX1, P_QMAX2, P_QMIN, P_QMIN1, P_QMIN2, P_ROBUST, P_TMAX1, P_TMAX2,
                     P_VDRIFT1, P_VDRIFT2, P_VMAX1, P_VMAX2, P_VREST)
from .robust import (DEVIATION_PAD, ETA, buffer_push, drift_speed, model_deviation,
                     rest_deviation, target_noise, worst_push, worst_step)

__all__ = ["pick_accel", "limit_weights", "backup_accel", "backup_torque", "holds", "settled",
           "rollout", "tail_holds", "recovery_torque", "recovery_torque_aimed", "recovery_margin",
           "recovered", "step_inside", "emergency_torque", "plan_excursion", "fallback_torque"]


#: Steps a plan may rest (``settled``) without :func:`holds` before :func:`rollout` fails
#: it: at β's braking ratio ≤ 3/4 per step its speed is then below 10⁻⁸ v_rest.
REST_PATIENCE = 64


@njit(cache=True, inline="always")
def _penalty(a, lo, hi, w_lo, w_hi):
    if a < lo:
        return (lo - a) * w_lo
    if a > hi:
        return (a - hi) * w_hi
    return 0.0


@njit(cache=True)
def pick_accel(m11, m12, m22, h1, h2, tm1, tm2, blo, bhi, wlo, whi, tgt):
    """The realizable acceleration [rad/s²] nearest a box of wanted ones, most braking first.

    The realizable accelerations form the parallelogram ``A = {a : |M a + h| ≤ τ_max}``.
    Returns the point of ``A`` that minimizes ``Σ_i`` (distance of ``a_i`` below ``blo_i``
    × ``wlo_i`` + above ``bhi_i`` × ``whi_i``), and among those maximizes ``Σ a_i / tgt_i``
    (``tgt_i ≠ 0``). Exact: the optimum lies among the vertices of ``A``, the corners of the
    box and the crossings of ``A``'s edges with the box's lines, which are all enumerated.

    The pairs ``blo``, ``bhi``, ``wlo``, ``whi``, ``tgt`` are tuples: β calls this at every
    step of every rollout, where a heap array per argument cost as much as the programme.
    """
    det = m11 * m22 - m12 * m12
    i11 = m22 / det
    i12 = -m12 / det
    i22 = m11 / det
    # corners of the torque box in cyclic order, so that A's edges are (k, k+1)
    vx = (i11 * (-tm1 - h1) + i12 * (-tm2 - h2), i11 * (tm1 - h1) + i12 * (-tm2 - h2),
          i11 * (tm1 - h1) + i12 * (tm2 - h2), i11 * (-tm1 - h1) + i12 * (tm2 - h2))
    vy = (i12 * (-tm1 - h1) + i22 * (-tm2 - h2), i12 * (tm1 - h1) + i22 * (-tm2 - h2),
          i12 * (tm1 - h1) + i22 * (tm2 - h2), i12 * (-tm1 - h1) + i22 * (tm2 - h2))
    best_pen = np.inf
    best_rew = -np.inf
    bx = 0.0
    by = 0.0
    for n in range(4 + 4 + 16):
        ok = True
        if n < 4:
            ax, ay = vx[n], vy[n]
        elif n < 8:
            ax = blo[0] if (n - 4) & 1 else bhi[0]
            ay = blo[1] if (n - 4) & 2 else bhi[1]
            t1 = m11 * ax + m12 * ay + h1
            t2 = m12 * ax + m22 * ay + h2
            ok = abs(t1) <= tm1 * (1.0 + 1e-12) and abs(t2) <= tm2 * (1.0 + 1e-12)
        else:
            e = (n - 8) // 4
            ln = (n - 8) % 4
            x0, y0 = vx[e], vy[e]
            x1, y1 = vx[(e + 1) % 4], vy[(e + 1) % 4]
            j = ln // 2
            val = blo[j] if ln % 2 == 0 else bhi[j]
            p0 = x0 if j == 0 else y0
            p1 = x1 if j == 0 else y1
            ax = ay = 0.0
            if p1 == p0:
                ok = False
            else:
                s = (val - p0) / (p1 - p0)
                ok = 0.0 <= s <= 1.0
                ax = x0 + s * (x1 - x0)
                ay = y0 + s * (y1 - y0)
        if not ok:
            continue
        pen = (_penalty(ax, blo[0], bhi[0], wlo[0], whi[0])
               + _penalty(ay, blo[1], bhi[1], wlo[1], whi[1]))
        rew = 0.0
        if tgt[0] != 0.0:
            rew += ax / tgt[0]
        if tgt[1] != 0.0:
            rew += ay / tgt[1]
        tie = 1e-12 * (1.0 + best_pen)
        if pen < best_pen - tie or (pen <= best_pen + tie and rew > best_rew):
            best_pen = pen
            best_rew = rew
            bx = ax
            by = ay
    return bx, by


@njit(cache=True)
def limit_weights(P, q1, q2, v1, v2, scale1, scale2):
    """Penalty weights ``(wlo, whi)`` per joint: ×1000 on the side that pushes the joint
    toward the limit it moves to (at rest: the nearer one), each divided by ``scale_i``."""
    vrest = P[P_VREST]
    up1 = v1 > vrest or (abs(v1) <= vrest and P[P_QMAX1] - q1 < q1 - P[P_QMIN1])
    up2 = v2 > vrest or (abs(v2) <= vrest and P[P_QMAX2] - q2 < q2 - P[P_QMIN2])
    wlo = ((1.0 if up1 else 1e3) / scale1, (1.0 if up2 else 1e3) / scale2)
    whi = ((1e3 if up1 else 1.0) / scale1, (1e3 if up2 else 1.0) / scale2)
    return wlo, whi


@njit(cache=True, inline="always")
def accel_scales(m11, m12, m22, tm1, tm2):
    """Half-widths [rad/s²] of the acceleration range each joint can reach."""
    det = m11 * m22 - m12 * m12
    return ((abs(m22) * tm1 + abs(m12) * tm2) / det, (abs(m12) * tm1 + abs(m11) * tm2) / det)


@njit(cache=True)
def backup_accel(P, q1, q2, v1, v2):
    """Joint accelerations [rad/s²] of the braking policy ``β`` at state ``(q, v)``.

    The braking box ``B_i`` is ``[−c v_i/δt, 0]`` (sign-mirrored; ``{0}`` for a joint at
    rest). The result maximizes ``Σ u_i a_i / a*_i`` (each joint's fraction of its target
    deceleration ``a*_i = −c v_i/δt``, weighted by its urgency ``u_i``, :func:`_urgency`)
    over the realizable accelerations within ``B``; when
    there are none (the coupling or the Coriolis torque forbid braking both), it is the
    realizable one nearest ``B``, weighted ×1000 against pushing a joint toward a limit
    (:func:`pick_accel`, :func:`limit_weights`).
    """
    return _backup_accel_mh(P, q1, q2, v1, v2)[:2]


@njit(cache=True, inline="always")
def _backup_accel_mh(P, q1, q2, v1, v2):
    """:func:`backup_accel` and the inertia and bias it evaluated at the state: ``(a1, a2,
    m11, m12, m22, h1, h2)``, which the rollout's step reuses."""
    return _backup_accel_sc(P, q1, q2, v1, v2, math.sin(q1), math.cos(q1), math.sin(q2),
                            math.cos(q2))


@njit(cache=True, inline="always")
def _backup_accel_sc(P, q1, q2, v1, v2, s1, c1, s2, c2):
    """:func:`_backup_accel_mh` given the sines and cosines of the joint angles, which the
    rollout's step passes on to its integration (four library calls per plan step)."""
    tgt = _braking_target(P, q1, q2, v1, v2)
    blo = (min(tgt[0], 0.0), min(tgt[1], 0.0))
    bhi = (max(tgt[0], 0.0), max(tgt[1], 0.0))
    m11, m12, m22 = mass_matrix_c(P, c2)
    # Most plan steps brake both joints fully: when the target itself is realizable it is
    # the optimum (no penalty, and every point of B has a lesser reward), which the
    # enumeration below would also return (up to its 1e-12 tie tolerance), at a quarter of
    # its cost.
    b1 = blo[0] if tgt[0] <= 0.0 else bhi[0]
    b2 = blo[1] if tgt[1] <= 0.0 else bhi[1]
    h1, h2 = bias_sc(P, s1, c1, s2, c2, v1, v2)
    if (abs(m11 * b1 + m12 * b2 + h1) <= P[P_TMAX1] * (1.0 + 1e-12)
            and abs(m12 * b1 + m22 * b2 + h2) <= P[P_TMAX2] * (1.0 + 1e-12)):
        return b1, b2, m11, m12, m22, h1, h2
    s1, s2 = accel_scales(m11, m12, m22, P[P_TMAX1], P[P_TMAX2])
    wlo, whi = limit_weights(P, q1, q2, v1, v2, s1, s2)
    # Where the coupled limits cannot brake both joints fully, the joint whose stop needs
    # more of what it can do comes first: the reward is Σ u_i a_i/a*_i with the urgency
    # u_i = (v_i²/e_i)/s_i. Braking a joint that has room as hard as one that has none made
    # every plan from a state with the far joint moving fail, so the guard stopped that
    # joint first (docs/design.md §4.1, §10).
    u1, u2 = _urgency(P, q1, q2, v1, v2, s1, s2)
    a1, a2 = pick_accel(m11, m12, m22, h1, h2, P[P_TMAX1], P[P_TMAX2], blo, bhi, wlo, whi,
                        (tgt[0] / u1, tgt[1] / u2))
    return a1, a2, m11, m12, m22, h1, h2


@njit(cache=True, inline="always")
def _urgency(P, q1, q2, v1, v2, s1, s2):
    """Per joint ``(v²/e) / s`` [-]: the deceleration a stop at the limit the joint moves to
    needs (``e`` its distance, floored at 1e-9 rad), over the acceleration range ``s`` it
    can reach (:func:`accel_scales`); 1 for a joint at rest (whose target is 0 anyway)."""
    u1 = 1.0
    u2 = 1.0
    if v1 != 0.0:
        e = P[P_QMAX1] - q1 if v1 > 0.0 else q1 - P[P_QMIN1]
        u1 = max(v1 * v1 / max(e, 1e-9) / s1, 1e-300)
    if v2 != 0.0:
        e = P[P_QMAX2] - q2 if v2 > 0.0 else q2 - P[P_QMIN2]
        u2 = max(v2 * v2 / max(e, 1e-9) / s2, 1e-300)
    return u1, u2


@njit(cache=True, inline="always")
def _braking_target(P, q1, q2, v1, v2):
    """Each joint's target deceleration ``a*_i = −c v_i/δt`` [rad/s²]; with declared
    uncertainty ``−c (v_i − v*_i)/δt``, ``v*_i`` the buffer's push back from a limit
    (:func:`guard.robust.buffer_push`, docs/design.md §11)."""
    if P[P_ROBUST] == 0.0:
        return -P[P_CBRAKE] * v1 / P[P_DT], -P[P_CBRAKE] * v2 / P[P_DT]
    return (-P[P_CBRAKE] * (v1 - buffer_push(P, q1, 0)) / P[P_DT],
            -P[P_CBRAKE] * (v2 - buffer_push(P, q2, 1)) / P[P_DT])


@njit(cache=True, inline="always")
def _realizable(P, q1, q2, v1, v2, blo, bhi, wlo, whi, tgt):
    """:func:`pick_accel` at state ``(q, v)`` under the torque limits."""
    m11, m12, m22 = mass_matrix(P, q2)
    h1, h2 = bias(P, q1, q2, v1, v2)
    return pick_accel(m11, m12, m22, h1, h2, P[P_TMAX1], P[P_TMAX2], blo, bhi, wlo, whi, tgt)


@njit(cache=True, inline="always")
def _torque_of(P, q1, q2, v1, v2, a1, a2):
    """Torque [N·m] realizing accelerations ``a`` at ``(q, v)``, clipped against rounding
    (``a`` is realizable by construction)."""
    m11, m12, m22 = mass_matrix(P, q2)
    h1, h2 = bias(P, q1, q2, v1, v2)
    return _torque_mh(P, m11, m12, m22, h1, h2, a1, a2)


@njit(cache=True, inline="always")
def _torque_mh(P, m11, m12, m22, h1, h2, a1, a2):
    """:func:`_torque_of` from the inertia and bias at the state."""
    return (min(max(m11 * a1 + m12 * a2 + h1, -P[P_TMAX1]), P[P_TMAX1]),
            min(max(m12 * a1 + m22 * a2 + h2, -P[P_TMAX2]), P[P_TMAX2]))


@njit(cache=True)
def backup_torque(P, q1, q2, v1, v2):
    """Torque [N·m] of the braking policy ``β`` (within the limits by construction, clipped
    against rounding)."""
    # the inertia and bias β evaluated: the torque is then the rollout's first, to the bit
    a1, a2, m11, m12, m22, h1, h2 = _backup_accel_mh(P, q1, q2, v1, v2)
    return _torque_mh(P, m11, m12, m22, h1, h2, a1, a2)


@njit(cache=True, inline="always")
def _inside(P, z, mg):
    """Positions of an integrated step (its sub-step grid) inside the limits less the grid
    margin ``mg``, and the end speeds within ``v_max``."""
    n1, n2, w1, w2, lo1, hi1, lo2, hi2 = z
    # the true state may lie a measurement error beyond the one integrated (§11)
    mg += P[P_NQ]
    return (lo1 >= P[P_QMIN1] + mg and hi1 <= P[P_QMAX1] - mg
            and lo2 >= P[P_QMIN2] + mg and hi2 <= P[P_QMAX2] - mg
            and abs(w1) <= P[P_VMAX1] - P[P_NDQ] and abs(w2) <= P[P_VMAX2] - P[P_NDQ])


@njit(cache=True)
def step_inside(P, q1, q2, v1, v2, t1, t2, slack=0.0):
    """Integrate one held-torque step; returns ``(inside, n1, n2, w1, w2)``; ``slack`` [rad]
    is added to the margin."""
    z = worst_step(P, q1, q2, v1, v2, t1, t2, False)
    n1, n2, w1, w2 = z[:4]
    return _inside(P, z, P[P_MGRID] + slack), n1, n2, w1, w2


@njit(cache=True)
def holds(P, q1, q2, drift1=False, drift2=False):
    """Can the plan end at rest here? (docs/design.md §4.2)

    From a state with ``|q̇| ≤ v_rest`` β brakes geometrically (ratio ≥ 3/4 per step) as long
    as the torque it needs fits: then the joints travel at most ``d = 8 v_rest δt`` more. That
    holds when every joint's torque slack ``τ_max − |G(q)|`` exceeds 0.1 % of ``τ_max`` plus
    the braking torque ``Σ_j |M_ij| c v_rest/δt`` (×2 for the posture change), the Coriolis
    torque at ``v_rest`` and the change of ``G`` over ``d`` (``(|g1| + 2|g2|) d``), and the
    positions have ``d`` to spare beyond the plan margin.

    With declared uncertainty (§11) the slack also covers twice the box's gravity error and
    the torque error of β's answer to the noise; a joint that ends *drifting*
    (``drift_i``: slower than twice the worst-case drift speed, outside its buffers, see
    :func:`settled`) may go anywhere up to its buffer, so its gravity is bounded over every
    posture.
    """
    dt = P[P_DT]
    vr = P[P_VREST]
    d = 8.0 * vr * dt
    m11, m12, m22 = mass_matrix(P, q2)
    g1, g2 = bias(P, q1, q2, 0.0, 0.0)
    brake = P[P_CBRAKE] * vr / dt
    cor = 3.0 * abs(P[P_B]) * vr * vr
    gch = (abs(P[P_G1]) + 2.0 * abs(P[P_G2])) * d
    need1 = 1e-3 * P[P_TMAX1] + 2.0 * (abs(m11) + abs(m12)) * brake + cor + gch
    need2 = 1e-3 * P[P_TMAX2] + 2.0 * (abs(m12) + abs(m22)) * brake + cor + gch
    if P[P_ROBUST] != 0.0:
        drift = drift1 or drift2
        if drift:
            g1 = abs(P[P_G1]) + abs(P[P_G2])
            g2 = abs(P[P_G2])
        # the plant's gravity may differ by the box's deviation, and β's answer to the noise
        # adds its target's error: twice both, as for the braking
        c1 = 1.0 if drift else abs(math.cos(q1))
        c12 = 1.0 if drift else abs(math.cos(q1 + q2))
        dn1 = target_noise(P, q1, 0)
        dn2 = target_noise(P, q2, 1)
        gq = (abs(P[P_G1]) + 2.0 * abs(P[P_G2])) * P[P_NQ]
        need1 += 2.0 * (P[P_DG1] * c1 + P[P_DG2] * c12 + abs(m11) * dn1 + abs(m12) * dn2 + gq)
        need2 += 2.0 * (P[P_DG2] * c12 + abs(m12) * dn1 + abs(m22) * dn2 + gq)
    mg = P[P_MGRID] + d + P[P_NQ]
    return (P[P_TMAX1] - abs(g1) >= need1 and P[P_TMAX2] - abs(g2) >= need2
            and P[P_QMIN1] + mg <= q1 <= P[P_QMAX1] - mg
            and P[P_QMIN2] + mg <= q2 <= P[P_QMAX2] - mg)


#: Speed [rad/s] below which :func:`rollout` tries to end a plan on :func:`tail_holds`.
TAIL_VMAX = 0.1
#: The contraction :func:`tail_holds` must prove per step (β's own is 1 − c = 3/4).
TAIL_RHO = 0.9


@njit(cache=True)
def tail_holds(P, q1, q2, V):
    """The tail lemma (docs/design.md §4.2): from *every* state at posture ``q`` with
    ``|q̇_i| ≤ V`` [rad/s], on the exact model with each torque applied at once, the plan
    is safe. Proven, not simulated; False when the bounds below do not close (the plan then
    goes on step by step).

    Over a step β holds ``τ = M(q) a* + h(q, q̇)``, ``a* = −c q̇/δt``. Within it
    ``|q̈(t) − a*| ≤ e``: :func:`guard.dynamics.local_accel_from`'s bound with
    ``|q̈| ≤ c V/δt + e``, which a doubling search makes self-consistent (the deviation is 0
    at the start and cannot reach an ``e`` whose bound is below ``e``). Then
    ``|q̇⁺_i| ≤ (1 − c)|q̇_i| + e δt ≤ ρ V`` with ``ρ = 1 − c + e δt/V``, and ``e/V`` does
    not grow as ``V`` shrinks, so every later step contracts by ``ρ`` (required ≤
    :data:`TAIL_RHO`) and the joints travel at most ``D = V δt (1 + e δt/V)/(1 − ρ)``.
    Over that travel the torque β needs stays within the limits: ``|G(q)|`` plus its
    change over ``D``, the inertia rows (plus their change over ``D``) times ``c V/δt``, the
    Coriolis torque at ``V`` and 0.1 % of ``τ_max``. So β brakes at its target at every
    step (its torque realizable, :func:`backup_accel` returns the target), and the arm
    stays within ``D`` of ``q``, which must lie inside the plan margins. Unlike
    :func:`holds` at ``v_rest`` this covers the gravity gradient over the held step
    (``e`` holds it), at the speeds where plans used to spend half their steps.
    """
    dt = P[P_DT]
    c = P[P_CBRAKE]
    V = max(V, P[P_VREST])
    ab = c * V / dt
    # Cheap refusals first (a plan calls this at every step below TAIL_VMAX until it
    # holds): the travel is at least V δt / c (ρ ≥ 1 − c), with no deviation at all.
    if not _tail_fits(P, q1, q2, V, ab, V * dt / c):
        return False
    # e: if F(e') < e' (F the bound for |q̈| ≤ a* + e'), the deviation never reaches e'
    # and F(e') bounds it
    ep = ab
    e = np.inf
    for _ in range(8):
        A1, A2 = local_accel_from(P, q1, q2, V, V, dt, ab + ep, 0.0, 0.0, ab, ab)
        f = max(A1, A2) - ab
        if f < ep and max(A1, A2) < ab + ep:
            e = f
            break
        ep *= 4.0
    if not e < np.inf:
        return False
    rho = 1.0 - c + e * dt / V
    if not rho <= TAIL_RHO:
        return False
    return _tail_fits(P, q1, q2, V, ab, V * dt * (1.0 + e * dt / V) / (1.0 - rho))


@njit(cache=True, inline="always")
def _tail_fits(P, q1, q2, V, ab, D):
    """:func:`tail_holds`' room and torque: within ``D`` [rad] of ``q`` the plan margins
    hold and β's braking at ``ab`` [rad/s²] with speeds ``≤ V`` is realizable."""
    mg = P[P_MGRID] + D
    if not (P[P_QMIN1] + mg <= q1 <= P[P_QMAX1] - mg and P[P_QMIN2] + mg <= q2 <= P[P_QMAX2] - mg):
        return False
    b = abs(P[P_B])
    m11, m12, m22 = mass_matrix(P, q2)
    g1, g2 = bias(P, q1, q2, 0.0, 0.0)
    cor = 3.0 * b * V * V
    need1 = (1e-3 * P[P_TMAX1] + abs(g1) + (abs(P[P_G1]) + 2.0 * abs(P[P_G2])) * D
             + (abs(m11) + abs(m12) + 3.0 * b * D) * ab + cor)
    need2 = (1e-3 * P[P_TMAX2] + abs(g2) + 2.0 * abs(P[P_G2]) * D
             + (abs(m12) + abs(m22) + b * D) * ab + cor)
    return need1 <= P[P_TMAX1] and need2 <= P[P_TMAX2]


@njit(cache=True)
def settled(P, q1, q2, v1, v2, a1=0.0, a2=0.0):
    """May the plan end here? Returns ``(settled, drift1, drift2)``; ``a`` [rad/s²] is β's
    acceleration at the state (:func:`backup_accel`), needed only under declared uncertainty.

    Every joint at rest (``|q̇_i| ≤ v_rest``) or, with declared uncertainty, *drifting*:
    outside both its buffers, braked by β with an efficiency ``1 − ρ_i`` of at least
    :data:`guard.robust.ETA` on the worst-case plant (``ρ_i``: the part of ``|a_i|`` the
    deviation bound takes back), and no faster than twice the drift speed
    ``r_i δt / (c η)`` that efficiency allows (``r_i`` the push at rest), for which the
    buffers were sized (docs/design.md §11). A drifting joint never comes to rest on the
    worst-case plant (a velocity-only brake cannot hold against a persistent disturbance);
    the buffer's position feedback catches it.
    """
    vr = P[P_VREST]
    r1 = abs(v1) <= vr
    r2 = abs(v2) <= vr
    if P[P_ROBUST] == 0.0 or (r1 and r2):
        return r1 and r2, False, False
    if (not r1 and abs(v1) > P[P_VDRIFT1]) or (not r2 and abs(v2) > P[P_VDRIFT2]):
        return False, False, False
    e1, e2 = rest_deviation(P, q1, q2)
    f1, f2 = model_deviation(P, q1, q2, v1, v2, a1, a2)
    d1 = (not r1) and _drifting(P, q1, v1, a1, e1, f1, 0)
    d2 = (not r2) and _drifting(P, q2, v2, a2, e2, f2, 1)
    return (r1 or d1) and (r2 or d2), d1, d2


@njit(cache=True, inline="always")
def _drifting(P, q, v, a, e0, ea, i):
    """:func:`settled`'s test of one moving joint: push at rest ``e0``, deviation at β's
    acceleration ``ea`` (both unpadded; padded here as the worst-case plant pads them)."""
    if buffer_push(P, q, i) != 0.0:
        return False
    # β brakes (a opposes v), the deviation takes back at most ea − e0 of it
    if a * v < 0.0 and (ea - e0) * DEVIATION_PAD > (1.0 - ETA) * abs(a):
        return False
    return abs(v) <= max(P[P_VREST], drift_speed(P, e0))


@njit(cache=True)
def rollout(P, q1, q2, v1, v2, lag, p1, p2, slack=0.0):
    """Is the state safe under the braking plan? Returns ``(safe, steps)``.

    ``lag = 0``: from ``x`` the guard applies ``β(x_j)`` over step j (Gauss–Seidel, or a
    Jacobi master whose delay the guard compensates). ``lag = 1``: the master applies every
    torque one step late: first the pending torque ``p``, then ``β(x_{j-1})`` over step j.
    Safe means: every step stays inside (:func:`step_inside`), and the plan reaches rest
    (``|q̇| ≤ v_rest``; one step late: at two consecutive points, so that the pending torque
    is a rest state's) where it provably :func:`holds`, within ``P_HSTEPS`` steps.
    ``slack`` [rad] is added to the margin. With declared uncertainty every step is the
    worst-case plant's (:func:`guard.robust.worst_step`) and the plan may also end
    :func:`settled` by drift.
    """
    mg = P[P_MGRID] + slack
    hmax = int(P[P_HSTEPS])
    rest_prev = False
    resting = 0
    tail = lag == 0 and P[P_ROBUST] == 0.0
    # the lemma contracts the largest speed, not each: a joint at rest may gain up to e δt
    # while the other brakes, so the largest must be within every joint's v_max (review
    # found a plan with v_max2 = 2e-3 rad/s called safe at step 0, past it at step 1)
    vtail = min(TAIL_VMAX, P[P_VMAX1], P[P_VMAX2])
    for j in range(hmax):
        if tail:
            vm = max(abs(v1), abs(v2))
            if vm <= vtail and tail_holds(P, q1, q2, vm):
                return True, j
        s1 = math.sin(q1)
        c1 = math.cos(q1)
        s2 = math.sin(q2)
        c2 = math.cos(q2)
        a1, a2, m11, m12, m22, h1, h2 = _backup_accel_sc(P, q1, q2, v1, v2, s1, c1, s2, c2)
        rest, d1, d2 = settled(P, q1, q2, v1, v2, a1, a2)
        if rest and (lag == 0 or rest_prev) and holds(P, q1, q2, d1, d2):
            return True, j
        # A plan resting where holding is not proven (too near a limit for `holds`'
        # margin, say) stays there: it used to run on to P_HSTEPS (5 000 steps, 65 ms at
        # 2 ms) before failing. Failing it after REST_PATIENCE resting steps is the same
        # answer sooner, or a conservative one.
        resting = resting + 1 if rest else 0
        if resting > REST_PATIENCE:
            return False, j + 1
        rest_prev = rest
        if lag == 0:
            t1, t2 = _torque_mh(P, m11, m12, m22, h1, h2, a1, a2)
        else:
            t1, t2 = p1, p2
            p1, p2 = _torque_mh(P, m11, m12, m22, h1, h2, a1, a2)
        # coarse sub-steps, positions bounded for the fine grid's margin; a check that
        # fails only for the widening is redone on the fine grid (docs/design.md §4.3)
        d1 = d2 = 0.0
        if P[P_ROBUST] != 0.0:
            d1, d2 = worst_push(P, q1, q2, v1, v2, t1, t2, True)
        # the model's acceleration under t, as forward() computes it (same M and h)
        f1, f2 = solve2(m11, m12, m22, t1 - h1, t2 - h2)
        c = coarse_step_sc(P, q1, q2, v1, v2, t1, t2, P[P_DT], int(P[P_NCOARSE]),
                           int(P[P_NSUB]), P[P_AMAX], d1, d2, f1, f2, s1, c1, s2, c2)
        z = c[:8]
        if c[8] and not _inside(P, z, mg):
            z = worst_step(P, q1, q2, v1, v2, t1, t2, True)
        if not _inside(P, z, mg):
            return False, j + 1
        q1, q2, v1, v2 = z[:4]
    return False, hmax


@njit(cache=True)
def emergency_torque(P, q1, q2, v1, v2, i):
    """Torque [N·m] braking joint ``i`` as hard as the limits allow, the other joint free.

    For a state with no safe plan (a joint too fast for its limit): the coupling makes the
    other joint absorb whatever joint ``i``'s hardest braking requires, instead of being held
    (which, when its torque limit is weak, throttles joint ``i``'s braking)."""
    ti = _braking_target(P, q1, q2, v1, v2)[i]
    tgt = (ti, 0.0) if i == 0 else (0.0, ti)
    lo = min(ti, 0.0)
    hi = max(ti, 0.0)
    blo = (lo, -np.inf) if i == 0 else (-np.inf, lo)
    bhi = (hi, np.inf) if i == 0 else (np.inf, hi)
    a1, a2 = _realizable(P, q1, q2, v1, v2, blo, bhi, (1.0, 1.0), (1.0, 1.0), tgt)
    return _torque_of(P, q1, q2, v1, v2, a1, a2)


@njit(cache=True)
def plan_excursion(P, q1, q2, v1, v2, t1, t2):
    """Largest excursion beyond a limit [rad] (≤ 0: the smallest clearance, negated) of the
    plan "hold ``t`` for one step, then the braking policy", on the guard's model."""
    worst = -np.inf
    for j in range(int(P[P_HSTEPS])):
        q1, q2, v1, v2, lo1, hi1, lo2, hi2 = worst_step(P, q1, q2, v1, v2, t1, t2, j > 0)
        worst = max(worst, hi1 - P[P_QMAX1], hi2 - P[P_QMAX2],
                    P[P_QMIN1] - lo1, P[P_QMIN2] - lo2)
        a1, a2 = backup_accel(P, q1, q2, v1, v2)
        if settled(P, q1, q2, v1, v2, a1, a2)[0]:
            break
        t1, t2 = _torque_of(P, q1, q2, v1, v2, a1, a2)
    return worst


@njit(cache=True)
def fallback_torque(P, q1, q2, v1, v2):
    """Mode 2 (docs/design.md §6): of the braking policy and the two emergency brakings
    (each followed by the braking policy), the torque whose plan goes least far beyond a
    limit."""
    bt1, bt2 = backup_torque(P, q1, q2, v1, v2)
    best = plan_excursion(P, q1, q2, v1, v2, bt1, bt2)
    if best <= 0.0:
        return bt1, bt2
    for i in range(2):
        t1, t2 = emergency_torque(P, q1, q2, v1, v2, i)
        ex = plan_excursion(P, q1, q2, v1, v2, t1, t2)
        if ex < best:
            best = ex
            bt1, bt2 = t1, t2
    return bt1, bt2


@njit(cache=True)
def recovery_torque(P, q1, q2, v1, v2):
    """Mode 4 with every joint inside braking: :func:`recovery_torque_aimed` at β's
    targets."""
    return recovery_torque_aimed(P, q1, q2, v1, v2, np.nan, np.nan)


@njit(cache=True)
def recovery_torque_aimed(P, q1, q2, v1, v2, aim1, aim2):
    """Mode 4 (docs/design.md §11): bring a joint measured beyond a limit back inside.

    A joint outside is driven by the computed-torque law (gains ``kp``, ``kv``) toward the
    nearest point a stopping target inside (its buffer, the stop margin and the noise
    bound), and while it still moves outward it brakes at least at β's target. A joint
    inside wants ``aim_i`` [rad/s²] (the guard passes its search's aim,
    :func:`guard.search.recovery_step`), or β's braking target where ``aim_i`` is NaN. A
    state inside the limits but too fast is β's own braking. The torque is the realizable
    acceleration nearest that wish, weighted against pushing any joint toward the limit it
    moves to (:func:`pick_accel`): within the torque limits by construction.
    """
    if recovered(P, q1, q2):
        # only too fast: β brakes as hard as the coupled limits allow
        return backup_torque(P, q1, q2, v1, v2)
    tgt = _braking_target(P, q1, q2, v1, v2)
    m11, m12, m22 = mass_matrix(P, q2)
    s1, s2 = accel_scales(m11, m12, m22, P[P_TMAX1], P[P_TMAX2])
    want = [aim1, aim2]
    # a joint being brought back comes first: its weights ×1000 over a joint inside's
    lift = [1.0, 1.0]
    for i in range(2):
        q = q1 if i == 0 else q2
        v = v1 if i == 0 else v2
        if math.isnan(want[i]):
            want[i] = tgt[i]
        # aim twice as deep as recovery ends (:func:`recovery_margin`), so that the
        # critically damped approach crosses that line at a finite time
        r_in = 2.0 * recovery_margin(P, i)
        lo = P[P_QMIN[i]] + r_in
        hi = P[P_QMAX[i]] - r_in
        if lo > hi:
            lo = hi = 0.5 * (P[P_QMIN[i]] + P[P_QMAX[i]])
        if not lo - r_in / 2.0 <= q <= hi + r_in / 2.0:
            qt = min(max(q, lo), hi)
            want[i] = P[P_KP] * (qt - q) - P[P_KV] * v
            # Moving on outward faster than the joint stops within the recovery band, the
            # gains alone brake weakly (kv v: 8 rad/s² at 0.2 rad/s on the paper arm,
            # against β's 50): the arm went 5.5 mm past a limit so. Slower, β's stiff
            # target would only echo the speed's noise (54 torque flips/s on paper-high
            # with σ = 1e-4 undeclared, against 22).
            fast = v * v > 2.0 * (s1 if i == 0 else s2) * r_in
            if fast and q > hi and v > 0.0:
                want[i] = min(want[i], tgt[i])
            elif fast and q < lo and v < 0.0:
                want[i] = max(want[i], tgt[i])
            lift[i] = 1e3
    wlo, whi = limit_weights(P, q1, q2, v1, v2, s1, s2)
    w = (want[0], want[1])
    a1, a2 = _realizable(P, q1, q2, v1, v2, w, w, (wlo[0] * lift[0], wlo[1] * lift[1]),
                         (whi[0] * lift[0], whi[1] * lift[1]), (0.0, 0.0))
    return _torque_of(P, q1, q2, v1, v2, a1, a2)


@njit(cache=True, inline="always")
def recovery_margin(P, i):
    """How far inside joint ``i``'s limits [rad] a recovery ends: past the plan's grid margin,
    its rest travel, the stop margin, the buffer and the noise, so that the plan from a state
    at rest there can be certified."""
    return (P[P_MGRID] + 8.0 * P[P_VREST] * P[P_DT] + P[P_MSTOP] + P[P_BUF[i]]
            + 3.0 * P[P_NQ] + 1e-6)


@njit(cache=True)
def recovered(P, q1, q2):
    """Are both joints at least :func:`recovery_margin` inside their limits?"""
    r1 = recovery_margin(P, 0)
    r2 = recovery_margin(P, 1)
    return (P[P_QMIN1] + r1 <= q1 <= P[P_QMAX1] - r1) and (P[P_QMIN2] + r2 <= q2 <= P[P_QMAX2] - r2)
