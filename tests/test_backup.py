"""Each link of the recursive-feasibility argument (docs/design.md §4), tested alone.

L1  the backup torque is within the torque limits;
L2  it brakes: no joint is accelerated when braking both is realizable, and it is the best
    such braking (the 2-D programme is solved exactly);
L3  tail: if the plan from x is safe, so is the plan from the state its first torque reaches
    (at once and one step late), also from a slightly perturbed state;
L4  grid margin: between the integration grid's points a joint goes at most a_max h²/8
    beyond them;
L5  closed loop: every torque the guard applies is certified (no mode 2) and the plant stays
    inside, on randomized scenarios under both master orderings with default parameters.
"""

import numpy as np
import pytest

from guard import PAPER_ARM, PAPER_HIGH, PAPER_LOW, Limits
from guard import layout as C
from guard.backup import backup_accel, backup_torque, fallback_torque, pick_accel, rollout
from guard.dynamics import bias, coarse_error, mass_matrix, zoh_step
from guard.guard import max_acceleration, param_vector
from guard.params import ArmParams

ARMS = [(PAPER_ARM, PAPER_HIGH), (PAPER_ARM, PAPER_LOW),
        (ArmParams.rods(1.0, 3.0, 0.4, 0.2, g=9.81), Limits((-1.5, -2.0), (1.0, 2.5), (2.0, 4.0), (30.0, 8.0))),
        (PAPER_ARM, Limits(tau_max=(0.097, 1.45)))]


def random_states(lim, rng, n, speed=1.0):
    q = rng.uniform(np.array(lim.q_min) + 1e-3, np.array(lim.q_max) - 1e-3, (n, 2))
    v = rng.uniform(-1, 1, (n, 2)) * np.array(lim.v_max) * speed
    rest = rng.random((n, 2)) < 0.2
    v[rest] = 0.0
    return q, v


@pytest.mark.parametrize("arm,lim", ARMS)
@pytest.mark.parametrize("dt", [1e-3, 1e-2])
def test_L1_L2_backup_torque_within_limits_and_braking(arm, lim, dt):
    P = param_vector(arm, lim, dt)
    rng = np.random.default_rng(1)
    q, v = random_states(lim, rng, 400)
    braking_possible = 0
    for (q1, q2), (v1, v2) in zip(q, v):
        t = np.array(backup_torque(P, q1, q2, v1, v2))
        assert np.all(np.abs(t) <= np.array(lim.tau_max)), (q1, q2, v1, v2, t)
        a = np.array(backup_accel(P, q1, q2, v1, v2))
        h = np.array(bias(P, q1, q2, v1, v2))
        if np.all(np.abs(h) <= np.array(lim.tau_max)):
            # a = 0 (torque h) is realizable, so A ∩ B is not empty: the result lies in B
            braking_possible += 1
            for i, vi in enumerate((v1, v2)):
                lo, hi = sorted((0.0, -0.25 * vi / dt))
                assert lo - 1e-9 * (1 + abs(lo)) <= a[i] <= hi + 1e-9 * (1 + abs(hi)), (i, a, vi)
    assert braking_possible > 100


def test_L2_pick_accel_is_optimal_against_a_dense_grid():
    """The enumerated optimum is never beaten by any realizable point of a fine grid."""
    rng = np.random.default_rng(2)
    P = param_vector(PAPER_ARM, PAPER_LOW, 1e-3)
    for _ in range(30):
        q2 = rng.uniform(-2, 2)
        v = rng.uniform(-3, 3, 2)
        m11, m12, m22 = mass_matrix(P, q2)
        h1, h2 = bias(P, 0.3, q2, v[0], v[1])
        tm = np.array(PAPER_LOW.tau_max)
        tgt = -0.25 * v / 1e-3
        blo, bhi = np.minimum(tgt, 0), np.maximum(tgt, 0)
        wlo, whi = rng.uniform(0.5, 2, 2), rng.uniform(0.5, 2, 2)
        ax, ay = pick_accel(m11, m12, m22, h1, h2, tm[0], tm[1], blo, bhi, wlo, whi, tgt)
        M = np.array([[m11, m12], [m12, m22]])

        def score(a):
            pen = sum(max(blo[i] - a[i], 0) * wlo[i] + max(a[i] - bhi[i], 0) * whi[i] for i in range(2))
            return pen, sum(a[i] / tgt[i] for i in range(2) if tgt[i] != 0)

        best = score((ax, ay))
        assert np.all(np.abs(M @ [ax, ay] + [h1, h2]) <= tm * (1 + 1e-9))
        # dense grid over the torque box = every realizable acceleration
        T = np.stack(np.meshgrid(np.linspace(-tm[0], tm[0], 121), np.linspace(-tm[1], tm[1], 121)), -1).reshape(-1, 2)
        A = np.linalg.solve(M, (T - [h1, h2]).T).T
        for a in A:
            p, r = score(a)
            assert p >= best[0] - 1e-9 * (1 + best[0])
            if p <= best[0] + 1e-12:
                assert r <= best[1] + 1e-6 * (1 + abs(best[1]))


@pytest.mark.parametrize("arm,lim", ARMS)
@pytest.mark.parametrize("dt", [1e-3, 5e-3, 2e-2])
def test_L3_tail_of_a_safe_plan_is_safe(arm, lim, dt):
    """Recursive feasibility by construction: the plan's next state has a safe plan, for
    the torque applied at once and one step late, and still after a 1e-12 perturbation
    (the plant integrates with another step than the guard's prediction)."""
    P = param_vector(arm, lim, dt)
    nsub = int(P[C.P_NSUB])
    rng = np.random.default_rng(3)
    q, v = random_states(lim, rng, 300, speed=0.5)
    safe = 0
    for (q1, q2), (v1, v2) in zip(q, v):
        if not rollout(P, q1, q2, v1, v2, 0, 0.0, 0.0)[0]:
            continue
        safe += 1
        t = backup_torque(P, q1, q2, v1, v2)
        n = zoh_step(P, q1, q2, v1, v2, t[0], t[1], dt, nsub)[:4]
        assert rollout(P, *n, 0, 0.0, 0.0)[0], (q1, q2, v1, v2)
        pert = np.array(n) + rng.uniform(-1e-12, 1e-12, 4)
        assert rollout(P, *pert, 0, 0.0, 0.0)[0]
    assert safe > 50
    # one step late: the plan is (pending p, then β of the state before each step)
    safe = 0
    for (q1, q2), (v1, v2) in zip(q, v):
        p = backup_torque(P, q1, q2, v1, v2)
        if not rollout(P, q1, q2, v1, v2, 1, p[0], p[1])[0]:
            continue
        safe += 1
        nxt = backup_torque(P, q1, q2, v1, v2)
        n = zoh_step(P, q1, q2, v1, v2, p[0], p[1], dt, nsub)[:4]
        assert rollout(P, *n, 1, nxt[0], nxt[1])[0]
    assert safe > 50


def test_L4_grid_margin_covers_turnarounds_between_grid_points():
    """A joint turning around at its limit peaks between grid points by ≤ a_max h²/8."""
    arm, lim = PAPER_ARM, PAPER_HIGH
    dt = 1e-2
    P = param_vector(arm, lim, dt)
    nsub = int(P[C.P_NSUB])
    h = dt / nsub
    bound = max_acceleration(arm, lim) * h * h / 8
    assert P[C.P_MGRID] >= P[C.P_MHARD] + bound
    rng = np.random.default_rng(4)
    worst = 0.0
    for _ in range(200):
        q = rng.uniform(-1, 1, 2)
        v = rng.uniform(-3, 3, 2)
        t = rng.uniform(-1, 1, 2) * np.array(lim.tau_max)
        coarse = zoh_step(P, q[0], q[1], v[0], v[1], t[0], t[1], dt, nsub)
        fine = [q.copy()]
        x = (q[0], q[1], v[0], v[1])
        for _ in range(nsub * 50):
            x = zoh_step(P, *x, t[0], t[1], h / 50, 1)[:4]
            fine.append(np.array(x[:2]))
        fine = np.array(fine)
        worst = max(worst, fine[:, 0].max() - coarse[5], fine[:, 1].max() - coarse[7],
                    coarse[4] - fine[:, 0].min(), coarse[6] - fine[:, 1].min())
    assert worst <= bound


@pytest.mark.parametrize("arm,lim", ARMS)
@pytest.mark.parametrize("dt", [1e-3, 2e-3, 1e-2])
def test_L4_coarse_rollout_step_is_accurate_and_bounds_the_dense_path(arm, lim, dt):
    """The rollout's coarse step (guard.dynamics.coarse_step): on states the build did not
    sample, its end state is the fine grid's to within P_MSLACK (a position error plus a
    speed error over one second of plan; the build asks a tenth of that on its own
    samples), and its position range, widened by the fine grid's a_max h²/8 that the plan
    margin carries, holds the densely integrated path to within the same error."""
    from guard.dynamics import coarse_step
    from guard.guard import COARSE_TOLERANCE
    P = param_vector(arm, lim, dt)
    nsub, nc = int(P[C.P_NSUB]), int(P[C.P_NCOARSE])
    amax = P[C.P_AMAX]
    hf = dt / nsub
    grid_pad = amax * hf * hf / 8
    assert P[C.P_MGRID] >= P[C.P_MHARD] + grid_pad
    if nc == nsub:
        # a stiff arm: the fine grid is the only one accurate enough, and the build says so
        first = max(1, round(dt / 1e-3))
        eq, ev = coarse_error(P, lim.q_min[0], lim.q_max[0], lim.q_min[1], lim.q_max[1],
                              *lim.v_max, *lim.tau_max, dt, first, nsub)
        assert eq + ev > COARSE_TOLERANCE
        return
    rng = np.random.default_rng(7)
    worst_q = worst_v = worst_pad = 0.0
    bare = 0
    for k in range(300):
        q = rng.uniform(np.array(lim.q_min), np.array(lim.q_max))
        # a third of the starts slow, where a joint may reverse within a sub-step
        v = rng.uniform(-1, 1, 2) * np.array(lim.v_max) * (0.02 if k % 3 == 0 else 1.0)
        t = rng.uniform(-1, 1, 2) * np.array(lim.tau_max)
        c = coarse_step(P, *q, *v, *t, dt, nc, nsub, amax)
        f = zoh_step(P, *q, *v, *t, dt, nsub)
        d = np.abs(np.array(c[:4]) - np.array(f[:4]))
        worst_q, worst_v = max(worst_q, d[0], d[1]), max(worst_v, d[2], d[3])
        x = (q[0], q[1], v[0], v[1])
        path = [q.copy()]
        for _ in range(nsub * 40):
            x = zoh_step(P, *x, t[0], t[1], hf / 40, 1)[:4]
            path.append(np.array(x[:2]))
        path = np.array(path)
        over = max(path[:, 0].max() - c[5], path[:, 1].max() - c[7],
                   c[4] - path[:, 0].min(), c[6] - path[:, 1].min())
        worst_pad = max(worst_pad, over - grid_pad)
        bare += not c[8]
    assert worst_q + worst_v * 1.0 <= P[C.P_MSLACK], (worst_q, worst_v)
    # the coarse points are off the true path by its integration error, worst_q at most
    assert worst_pad <= worst_q + 1e-12
    # most steps need no widening (no redo on the fine grid), the slow ones included
    assert bare > 200


@pytest.mark.parametrize("arm,lim", ARMS)
@pytest.mark.parametrize("push", [(0.0, 0.0), (3.0, -2.0)], ids=["model", "pushed"])
def test_local_acceleration_bound_holds_along_the_dense_path(arm, lim, push):
    """guard.dynamics.local_accel bounds |q̈| over a held-torque sub-step, also with a
    constant push added (the worst-case plant's): checked on the densely integrated path of
    random (a third of them slow) starts, and it is far below a_max near rest, where the
    coarse rollout needs it."""
    from guard.dynamics import forward, local_accel, zoh_step_d
    dt = 1e-3
    P = param_vector(arm, lim, dt)
    d = np.array(push)
    amax = P[C.P_AMAX] + np.max(np.abs(d))
    rng = np.random.default_rng(11)
    ratio_slow = []
    for k in range(300):
        q = rng.uniform(np.array(lim.q_min), np.array(lim.q_max))
        slow = k % 3 == 0
        v = rng.uniform(-1, 1, 2) * np.array(lim.v_max) * (1e-3 if slow else 1.0)
        if slow:
            # a held torque near the rest state's: gravity and a small acceleration
            t = np.array(bias(P, *q, *v)) + rng.uniform(-0.02, 0.02, 2) * np.array(lim.tau_max)
            t = np.clip(t, -np.array(lim.tau_max), np.array(lim.tau_max))
        else:
            t = rng.uniform(-1, 1, 2) * np.array(lim.tau_max)
        A = np.array(local_accel(P, *q, *v, *t, dt, amax, *d))
        x = (q[0], q[1], v[0], v[1])
        worst = np.abs(np.array(forward(P, *x, *t)) + d)
        for _ in range(200):
            x = zoh_step_d(P, *x, t[0], t[1], dt / 200, 1, *d)[:4]
            worst = np.maximum(worst, np.abs(np.array(forward(P, *x, *t)) + d))
        assert np.all(worst <= A * (1 + 1e-9) + 1e-12), (q, v, t, worst, A)
        if slow:
            ratio_slow.append(float(np.max(A)) / amax)
    assert np.median(ratio_slow) < 0.2


@pytest.mark.parametrize("arm,lim", ARMS)
def test_L2_braking_fast_path_is_the_enumerations_answer(arm, lim):
    """β returns its target at once when the target is realizable: the same point the full
    enumeration of pick_accel returns (to its tie tolerance), on states that take the fast
    path and states that do not."""
    import guard.backup as B
    for dt in (1e-3, 1e-2):
        P = param_vector(arm, lim, dt)
        rng = np.random.default_rng(5)
        slow, quick = random_states(lim, rng, 200, speed=0.05), random_states(lim, rng, 200)
        q, v = np.concatenate([slow[0], quick[0]]), np.concatenate([slow[1], quick[1]])
        fast = 0
        for (q1, q2), (v1, v2) in zip(q, v):
            got = np.array(backup_accel(P, q1, q2, v1, v2))
            tgt = B._braking_target(P, q1, q2, v1, v2)
            blo = (min(tgt[0], 0.0), min(tgt[1], 0.0))
            bhi = (max(tgt[0], 0.0), max(tgt[1], 0.0))
            m11, m12, m22 = mass_matrix(P, q2)
            h1, h2 = bias(P, q1, q2, v1, v2)
            s1, s2 = B.accel_scales(m11, m12, m22, *lim.tau_max)
            wlo, whi = B.limit_weights(P, q1, q2, v1, v2, s1, s2)
            u1, u2 = B._urgency(P, q1, q2, v1, v2, s1, s2)
            full = np.array(pick_accel(m11, m12, m22, h1, h2, *lim.tau_max, blo, bhi, wlo, whi,
                                       (tgt[0] / u1, tgt[1] / u2)))
            fast += bool(np.all(got == np.array(tgt)))
            assert np.allclose(got, full, rtol=1e-9, atol=1e-9), (q1, q2, v1, v2, got, full)
        # both paths exercised
        assert 20 < fast < 380, fast


def test_backup_moves_a_resting_joint_only_away_from_its_limit():
    """Joint 2 at rest 1 µrad below its upper limit while joint 1 brakes hard: through the
    coupling the backup may have to move joint 2, but never toward the limit."""
    lim = Limits(tau_max=(2.5, 0.05))
    P = param_vector(PAPER_ARM, lim, 1e-3)
    for q2 in (lim.q_max[1] - 1e-6, lim.q_min[1] + 1e-6):
        for v1 in (-3.0, -1.0, 1.0, 3.0):
            a = backup_accel(P, 0.0, q2, v1, 0.0)
            toward = a[1] if q2 > 0 else -a[1]
            assert toward <= 1e-9, (q2, v1, a)


def _prop_brake(P, q1, q2, v1, v2, dt):
    """The 0.1 fallback, for comparison: one fraction s of a one-step stop for both joints."""
    m11, m12, m22 = mass_matrix(P, q2)
    h1, h2 = bias(P, q1, q2, v1, v2)
    d = -np.array([m11 * v1 + m12 * v2, m12 * v1 + m22 * v2]) / dt
    h = np.array([h1, h2])
    tm = P[[C.P_TMAX1, C.P_TMAX2]]
    s = 1.0
    for i in range(2):
        if d[i] > 0:
            s = min(s, (tm[i] - h[i]) / d[i])
        elif d[i] < 0:
            s = min(s, (-tm[i] - h[i]) / d[i])
    return np.clip(h + max(s, 0.0) * d, -tm, tm)


def _overshoot(P, x, policy, dt, steps=3000):
    nsub = int(P[C.P_NSUB])
    over = 0.0
    for _ in range(steps):
        t = policy(*x)
        z = zoh_step(P, *x, t[0], t[1], dt, nsub)
        x = z[:4]
        over = max(over, z[5] - P[C.P_QMAX1], z[7] - P[C.P_QMAX2],
                   P[C.P_QMIN1] - z[4], P[C.P_QMIN2] - z[6])
        if abs(x[2]) < 1e-9 and abs(x[3]) < 1e-9:
            break
    return over


def best_overshoot_bound(P, lim, v, e, i, reach=0.5):
    """Lower bound on any stop's overshoot [rad] of joint 2 (``i = 1``) moving at ``v`` > 0
    toward its upper limit ``e`` away: no torque within the limits decelerates it faster
    than ``D = max (|M⁻¹₂₁| τ1 + |M⁻¹₂₂| τ2 + |(M⁻¹ h)₂|)`` over the postures it can pass
    (``q2`` from ``e`` below the limit to ``reach`` beyond) and speeds ``|q̇1| ≤ v1_max``,
    ``0 ≤ q̇2 ≤ v``; so it travels at least ``v²/2D``."""
    assert i == 1
    tm = np.array(lim.tau_max)
    dmax = 0.0
    for q2 in np.linspace(lim.q_max[1] - e, lim.q_max[1] + reach, 41):
        m11, m12, m22 = mass_matrix(P, q2)
        Mi = np.linalg.inv([[m11, m12], [m12, m22]])
        for v1 in np.linspace(-lim.v_max[0], lim.v_max[0], 21):
            for v2 in np.linspace(0, v, 11):
                h = np.array(bias(P, 0.0, q2, v1, v2))
                dmax = max(dmax, float(np.abs(Mi[1]) @ tm + abs(Mi[1] @ h)))
    return max(0.0, v * v / (2 * dmax) - e)


def test_no_certificate_start_overshoot_is_bounded_and_beats_proportional_braking():
    """Weak joint 1 (0.097 N·m), strong joint 2 heading for its limit too fast to stop: the
    fallback brakes joint 2 as hard as the coupled limits allow, joint 1 yielding. Its
    overshoot is within 60 % of a (loose: Coriolis at its worst) lower bound on what any controller could do, and below
    both the braking policy's (joint 1 held) and proportional braking's (the 0.1 fallback)."""
    lim = Limits(tau_max=(0.097, 1.45))
    dt = 1e-3
    P = param_vector(PAPER_ARM, lim, dt)
    e = 0.02
    for v1, v2 in ((0.5, 3.0), (-0.5, 3.0), (0.0, 2.5)):
        x = (0.0, lim.q_max[1] - e, v1, v2)
        assert not rollout(P, *x, 0, 0.0, 0.0)[0]
        ours = _overshoot(P, x, lambda *s: fallback_torque(P, *s), dt)
        held = _overshoot(P, x, lambda *s: backup_torque(P, *s), dt)
        prop = _overshoot(P, x, lambda *s: _prop_brake(P, *s, dt), dt)
        bound = best_overshoot_bound(P, lim, v2, e, 1)
        assert ours < prop
        assert bound > 0
        assert ours <= held and ours <= 1.6 * bound, (ours, held, prop, bound)


def test_plan_ends_at_rest_only_where_holding_is_proven():
    """A state at rest where gravity needs (almost) all of τ1_max is not a safe end: the
    arm would drift into postures it cannot hold (found by review: such a start, called
    safe by a bare |q̇| test, ended 0.65 rad past a limit)."""
    from guard.backup import holds
    arm = ArmParams.rods(1.0, 2.0, 0.3, 0.3, g=9.81)
    lim = Limits((0.5, -1.5), (1.2, 1.5), (3.0, 3.0), (8.0, 2.4))
    dt = 5e-3
    P = param_vector(arm, lim, dt)
    lo, hi = 0.0, 1.2          # q1 where the gravity torque on joint 1 is exactly 8 N·m
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if bias(P, mid, 0.0, 0.0, 0.0)[0] > 8.0 else (lo, mid)
    x = (hi + 1e-9, 0.0, -0.9e-6, 0.0)
    assert not holds(P, x[0], x[1])
    assert not rollout(P, *x, 0, 0.0, 0.0)[0]
    assert not rollout(P, *x, 1, 0.0, 0.0)[0]
    assert holds(P, 1.1, 0.0)           # a comfortable posture: 8 N·m hold it with room
    assert rollout(P, 1.1, 0.0, 0.0, 0.0, 0, 0.0, 0.0)[0]



@pytest.mark.parametrize("arm,lim", ARMS)
@pytest.mark.parametrize("lag", [0, 1])
def test_rest_patience_fails_a_plan_resting_where_holding_is_unproven(arm, lim, lag):
    """A plan at rest just outside `holds`' margin (inside the step check's) never moves
    again: the rollout fails it within REST_PATIENCE steps, as the whole 10 s would, and a
    plan resting where holding is proven still passes at once."""
    from guard.backup import REST_PATIENCE, holds
    dt = 2e-3
    P = param_vector(arm, lim, dt)
    d = 8.0 * P[C.P_VREST] * dt
    q1 = 0.5 * (lim.q_min[0] + lim.q_max[0])
    q2 = lim.q_max[1] - P[C.P_MGRID] - 0.5 * d
    assert not holds(P, q1, q2)
    safe, steps = rollout(P, q1, q2, 0.0, 0.0, lag, 0.0, 0.0)
    assert not safe and steps <= REST_PATIENCE + 2
    # the answer the uncapped rollout gives is the same: β keeps it where it rests
    x = (q1, q2, 0.0, 0.0)
    for _ in range(1000):
        x = zoh_step(P, *x, *backup_torque(P, *x), dt, int(P[C.P_NSUB]))[:4]
        assert not holds(P, x[0], x[1]), "the resting plan moved to where holding is proven"
    qm = 0.5 * (lim.q_min[1] + lim.q_max[1])
    if holds(P, q1, qm):
        assert rollout(P, q1, qm, 0.0, 0.0, lag, 0.0, 0.0)[0]


TAIL_ARMS = ARMS + [(ArmParams.rods(1.0, 3.0, 0.4, 0.2, g=9.81),
                     Limits((-1.5, -2.0), (1.0, 2.5), (2.0, 4.0), (12.0, 4.0)))]


@pytest.mark.parametrize("arm,lim", TAIL_ARMS)
@pytest.mark.parametrize("dt", [1e-3, 5e-3, 2e-2])
def test_tail_lemma_holds_on_the_dense_plant(arm, lim, dt):
    """Where :func:`tail_holds` proves a plan's tail (docs/design.md §4.2), β's plan from
    every state at that posture with |q̇_i| ≤ V, integrated on a dense grid (50 RK4
    sub-steps per step), brakes at its target at every step (its torque realizable: β
    returns exactly −c q̇/δt), contracts the speed by TAIL_RHO per step, and stays inside
    the plan margins until it is at rest. The states are the box's corners and random
    points, at the largest V proven at each posture."""
    from guard.backup import TAIL_RHO, tail_holds
    P = param_vector(arm, lim, dt)
    c = P[C.P_CBRAKE]
    mg = P[C.P_MGRID]
    rng = np.random.default_rng(7)
    grid = [0.1 * 0.5 ** k for k in range(20)]
    proven = vmax = 0
    for q1, q2 in rng.uniform(lim.q_min, lim.q_max, (40, 2)):
        V = next((V for V in grid if tail_holds(P, q1, q2, V)), None)
        if V is None:
            continue
        proven += 1
        vmax = max(vmax, V)
        starts = [(s1 * V, s2 * V) for s1 in (-1, 1) for s2 in (-1, 1)]
        starts += [tuple(x) for x in rng.uniform(-V, V, (4, 2))]
        for v1, v2 in starts:
            x = (q1, q2, v1, v2)
            for _ in range(3000):
                vm = max(abs(x[2]), abs(x[3]))
                if vm < 1e-6 * V:
                    # below that, rounding in τ − h (not the lemma) sets the speed
                    break
                a1, a2 = backup_accel(P, *x)
                assert a1 == -c * x[2] / dt and a2 == -c * x[3] / dt
                t = backup_torque(P, *x)
                assert abs(t[0]) <= lim.tau_max[0] and abs(t[1]) <= lim.tau_max[1]
                z = zoh_step(P, *x, *t, dt, 50)
                assert lim.q_min[0] + mg <= z[4] and z[5] <= lim.q_max[0] - mg
                assert lim.q_min[1] + mg <= z[6] and z[7] <= lim.q_max[1] - mg
                assert max(abs(z[2]), abs(z[3])) <= TAIL_RHO * vm * (1 + 1e-9)
                x = z[:4]
            else:
                raise AssertionError("no rest after 3000 steps")
    # not vacuous: at 1 and 5 ms, and on arms without gravity at 20 ms, every arm has
    # proven tails at speeds that matter (measured: 20-40 of 40 postures, V up to 0.003-0.1
    # rad/s); a vertical arm at 20 ms has none (test_tail_lemma_refuses_where_its_bound_...)
    if dt < 2e-2 or arm.g == 0:
        assert proven >= 10 and vmax >= 1e-3, (proven, vmax)


def test_tail_lemma_refuses_where_its_bound_does_not_close():
    """A light vertical arm held upright at 20 ms: with gravity's gradient over a held step,
    the lemma's bound proves a contraction of the speed by only ρ = 0.95 per step, above
    TAIL_RHO (measured on the dense plant: 0.76), so no speed is proven there and its plans
    still run to v_rest; at 1 ms the same posture's tail is proven."""
    from guard.backup import tail_holds
    arm = ArmParams.rods(0.3, 0.2, 0.5, 0.5, g=9.81)
    lim = Limits((-3.0, -3.0), (3.0, 3.0), (3.0, 3.0), (20.0, 10.0))
    P = param_vector(arm, lim, 2e-2)
    assert not any(tail_holds(P, np.pi / 2, 0.0, 0.1 * 0.5 ** k) for k in range(20))
    P1 = param_vector(arm, lim, 1e-3)
    assert tail_holds(P1, np.pi / 2, 0.0, 1e-3)


def test_tail_lemma_keeps_each_joint_within_its_speed_limit():
    """The lemma contracts the largest speed; a joint at rest may gain up to e δt while the
    other brakes. Where a v_max is below that (review's case: v_max2 = 2e-3 rad/s, joint 1
    at 0.1 rad/s), the plan may not end on the lemma: it was called safe at step 0 and
    passed v_max2 at step 1 on the dense plant."""
    arm = ArmParams.rods(3.7096693974065373, 0.025766453440125753, 0.09148595554220608,
                         0.531786187310703, g=9.81)
    lim = Limits((-3.1, -3.1), (3.1, 3.1), (1.0, 2e-3), (7.787124693166878, 0.2312993684373852))
    dt = 0.02
    P = param_vector(arm, lim, dt)
    x = (1.2786729926053795, -0.9345480902568859, 0.1, 0.0)
    t = backup_torque(P, *x)
    z = zoh_step(P, *x, *t, dt, 100)
    assert abs(z[3]) > lim.v_max[1], "the case: β's first step passes v_max2"
    assert not rollout(P, *x, 0, 0.0, 0.0)[0]
