"""The robust certificate's tube (guard/tube.py, docs/design.md §11).

Every claim the tube makes is checked against the true plant, integrated on its own:

- β_r's torque is within the torque limits at every state within the limits, unclipped;
- the candidate step's enclosure holds the true next state of sampled plants of the box,
  true states in the noise box, and torques;
- the tube of a plan holds every sampled true path (plants of the box, corners included;
  uniform and extreme noise), with β_r acting on measurements, at once and one step late;
- the terminal sets map into themselves on sampled states;
- where the build cannot verify a terminal set, the tube certifies nothing (and the guard
  says which certificate it runs on).
"""
import itertools
from dataclasses import replace

import numpy as np
import pytest

from guard import PAPER_ARM, PAPER_HIGH, PAPER_LOW, GuardParams, IntervalGuard
from guard import layout as L
from guard import tube as T
from guard.dynamics import zoh_step
from guard.guard import param_vector

NAMES = ("m1", "m2", "lc1", "lc2", "I1", "I2")

CASES = [  # (limits, dt, declared): each verifies its terminal sets
    (PAPER_HIGH, 0.001, dict(noise_q=1e-4, noise_dq=1e-3)),
    (PAPER_LOW, 0.002, dict(noise_q=1e-4, noise_dq=1e-3)),
    (PAPER_HIGH, 0.001, dict(param_uncertainty=0.02)),
    (PAPER_HIGH, 0.002, dict(param_uncertainty=0.02, noise_q=5e-5, noise_dq=5e-4)),
    # the widest box the paper arm has a tube for: β_r's gentle brake, slow terminal sets
    (PAPER_HIGH, 0.001, dict(param_uncertainty=0.1)),
    # both at once: the mean in-step disturbance (beta_disturbance's chord) lets it verify
    (PAPER_HIGH, 0.001, dict(param_uncertainty=0.1, noise_q=1e-4, noise_dq=1e-3)),
    # the longest period: the in-step motion's share of the disturbance is largest
    (PAPER_HIGH, 0.005, dict(noise_q=1e-4, noise_dq=1e-3)),
]


def _plants(arm, u, rng, n):
    """Corners of the ±u box over NAMES (all when u > 0) and ``n`` plants inside it."""
    if u == 0.0:
        return [arm]
    out = [replace(arm, **{k: getattr(arm, k) * f for k, f in zip(NAMES, s)})
           for s in itertools.product((1 - u, 1 + u), repeat=len(NAMES))]
    for _ in range(n):
        out.append(replace(arm, **{k: getattr(arm, k) * (1 + rng.uniform(-u, u)) for k in NAMES}))
    return out


def _true_vectors(lim, dt, declared, rng, n=4):
    u = declared.get("param_uncertainty", 0.0)
    return [param_vector(a, lim, dt) for a in _plants(PAPER_ARM, u, rng, n)]


def _noise(P, rng, extreme):
    nq, nv = P[L.P_NQ], P[L.P_NDQ]
    if extreme:
        return (rng.choice((-1.0, 1.0), 2) * nq, rng.choice((-1.0, 1.0), 2) * nv)
    return rng.uniform(-nq, nq, 2), rng.uniform(-nv, nv, 2)


@pytest.fixture(params=range(len(CASES)), ids=lambda i: f"case{i}")
def case(request):
    lim, dt, declared = CASES[request.param]
    P = param_vector(PAPER_ARM, lim, dt, GuardParams(**declared))
    assert P[L.P_TOK] == 1.0, "this case's terminal sets should verify"
    return lim, dt, declared, P


def test_braking_torque_is_within_the_limits_unclipped(case):
    lim, dt, declared, P = case
    rng = np.random.default_rng(0)
    from guard.dynamics import bias, mass_matrix
    for _ in range(3000):
        q = rng.uniform(lim.q_min, lim.q_max)
        v = rng.uniform(-1, 1, 2) * np.array(lim.v_max)
        lam, _ = T.braking_scale(P, q[0], q[0], q[1], q[1], abs(v[0]), abs(v[1]))
        if lam <= 0:
            continue
        a1 = T.tube_accel(P, q[0], v[0], 0, lam)
        a2 = T.tube_accel(P, q[1], v[1], 1, lam)
        m11, m12, m22 = mass_matrix(P, q[1])
        h1, h2 = bias(P, q[0], q[1], v[0], v[1])
        assert abs(m11 * a1 + m12 * a2 + h1) <= lim.tau_max[0] * (1 + 1e-9)
        assert abs(m12 * a1 + m22 * a2 + h2) <= lim.tau_max[1] * (1 + 1e-9)


def test_step_enclosure_holds_the_true_next_state(case):
    lim, dt, declared, P = case
    rng = np.random.default_rng(1)
    nsub = int(P[L.P_NSUB])
    nq, nv = P[L.P_NQ], P[L.P_NDQ]
    plants = _true_vectors(lim, dt, declared, rng)
    worst = 0.0
    for _ in range(400):
        q = rng.uniform(np.array(lim.q_min) * 0.8, np.array(lim.q_max) * 0.8)
        v = rng.uniform(-0.9, 0.9, 2) * np.array(lim.v_max)
        t = rng.uniform(-1, 1, 2) * np.array(lim.tau_max)
        ok, n1, n2, w1, w2, R1, R2, S1, S2, lo1, hi1, lo2, hi2 = T.enclose_step(
            P, q[0], q[1], v[0], v[1], nq, nq, nv, nv, t[0], t[1])
        assert ok
        for Pt in plants:
            x = q + rng.uniform(-nq, nq, 2) if nq else q
            y = v + rng.uniform(-nv, nv, 2) if nv else v
            z = zoh_step(Pt, x[0], x[1], y[0], y[1], t[0], t[1], dt, 4 * nsub)
            r = max(abs(z[0] - n1) / R1, abs(z[1] - n2) / R2, abs(z[2] - w1) / S1, abs(z[3] - w2) / S2)
            worst = max(worst, r)
            assert lo1 <= z[4] and z[5] <= hi1 and lo2 <= z[6] and z[7] <= hi2
    assert worst <= 1.0, f"true next state {worst:.3f} radii from the centre"


def _beta_r_step(P, Pt, q, v, prev, lag, rng, extreme):
    """One held step of β_r on the true plant ``Pt`` from ``(q, v)``, its torque computed at
    a measurement of ``prev`` (one step late) or of ``(q, v)``: the next ``(q, v, prev)``."""
    src = prev if lag else (q, v)
    nq_, nv_ = _noise(P, rng, extreme)
    t = T.tube_torque(P, src[0][0] + nq_[0], src[0][1] + nq_[1], src[1][0] + nv_[0], src[1][1] + nv_[1])
    z = zoh_step(Pt, q[0], q[1], v[0], v[1], t[0], t[1], P[L.P_DT], int(P[L.P_NSUB]))
    return np.array(z[:2]), np.array(z[2:4]), (q, v)


def _in(b, q, v, P):
    kb = P[L.P_KBUF] / P[L.P_DT]
    s1 = v[0] + kb * T.depth(P, q[0], 0)
    s2 = v[1] + kb * T.depth(P, q[1], 1)
    tol = 1e-12
    return (b[0] - tol <= q[0] <= b[1] + tol and b[2] - tol <= s1 <= b[3] + tol
            and b[4] - tol <= q[1] <= b[5] + tol and b[6] - tol <= s2 <= b[7] + tol)


@pytest.mark.parametrize("lag", [False, True], ids=["at-once", "one-step-late"])
def test_the_tube_holds_every_sampled_true_path(case, lag):
    lim, dt, declared, P = case
    rng = np.random.default_rng(2 + lag)
    kb = P[L.P_KBUF] / dt
    plants = _true_vectors(lim, dt, declared, rng, n=2)
    checked = 0
    for trial in range(36):
        if trial >= 12 and checked > 1000:  # long periods make short plans: more of them
            break
        # a start box, moving toward a limit, that the tube certifies
        q0 = rng.uniform(np.array(lim.q_min) * 0.5, np.array(lim.q_max) * 0.5)
        v0 = rng.uniform(-0.5, 0.5, 2) * np.array(lim.v_max)
        rq, rv = 2 * P[L.P_NQ] + 1e-5, 2 * P[L.P_NDQ] + 1e-4
        mq, mv = abs(v0) * dt + 1e-5, np.full(2, 0.05)
        ok, steps = T.tube_plan(P, q0[0] - rq, q0[0] + rq, v0[0] - rv, v0[0] + rv,
                                q0[1] - rq, q0[1] + rq, v0[1] - rv, v0[1] + rv,
                                lag, mq[0], mq[1], mv[0], mv[1], 0.0)
        if not ok:
            continue
        # the plan ends in a rung of the funnel (test_every_path_from_a_rung_of_the_funnel_...);
        # its boxes are followed on to the terminal sets, which every path then stays in
        P0 = P.copy()
        P0[L.P_NFUN1] = P0[L.P_NFUN2] = 1.0
        boxes = []
        b = np.array([q0[0] - rq, q0[0] + rq, v0[0] - rv, v0[0] + rv,
                      q0[1] - rq, q0[1] + rq, v0[1] - rv, v0[1] + rv])
        b[2] += kb * T.depth(P, b[0], 0)
        b[3] += kb * T.depth(P, b[1], 0)
        b[6] += kb * T.depth(P, b[4], 1)
        b[7] += kb * T.depth(P, b[5], 1)
        m = list(mq) + list(mv)
        reached = False
        for j in range(int(P[L.P_HSTEPS])):
            boxes.append(b.copy())
            if T._terminal(P0, b, lag, *m, P[L.P_MGRID]):
                reached = True
                break
            good, *m = T.plan_step(P, b, lag, *m, P[L.P_MGRID])
            assert good or j >= steps, "a box of the plan the tube accepted left the limits"
            if not good:  # beyond the plan's end only the funnel's own boxes answer for it
                break
        S = [P[L.P_TSL1], P[L.P_TSL2]] if lag else [P[L.P_TS1], P[L.P_TS2]]
        for Pt in plants:
            for extreme in (False, True):
                q = q0 + rng.uniform(-rq, rq, 2)
                v = v0 + rng.uniform(-rv, rv, 2)
                # one step late: the first torque was computed a step's motion earlier
                prev = (q - rng.uniform(-1, 1, 2) * (mq - 1e-5) * 0.5, v - rng.uniform(-1, 1, 2) * mv * 0.5)
                for j in range(len(boxes) + 200):
                    if j < len(boxes):
                        assert _in(boxes[j], q, v, P), f"trial {trial} step {j}: outside the tube"
                        checked += 1
                    elif reached:  # in the terminal set for ever
                        box = [lim.q_min[0] + P[L.P_MGRID], lim.q_max[0] - P[L.P_MGRID], -S[0], S[0],
                               lim.q_min[1] + P[L.P_MGRID], lim.q_max[1] - P[L.P_MGRID], -S[1], S[1]]
                        assert _in(box, q, v, P), f"trial {trial} step {j}: left the terminal set"
                    else:
                        break
                    q, v, prev = _beta_r_step(P, Pt, q, v, prev, lag, rng, extreme)
    assert checked > 1000, "too few paths were checked"


def test_terminal_sets_map_into_themselves_on_samples(case):
    lim, dt, declared, P = case
    rng = np.random.default_rng(4)
    nsub = int(P[L.P_NSUB])
    kb = P[L.P_KBUF] / dt
    mg = P[L.P_MGRID]
    plants = _true_vectors(lim, dt, declared, rng, n=2)
    S = np.array([P[L.P_TS1], P[L.P_TS2]])
    for _ in range(3000):
        q = rng.uniform(np.array(lim.q_min) + mg, np.array(lim.q_max) - mg)
        s = rng.uniform(-S, S)
        v = s - kb * np.array([T.depth(P, q[0], 0), T.depth(P, q[1], 1)])
        nq_, nv_ = _noise(P, rng, rng.random() < 0.5)
        t = T.tube_torque(P, q[0] + nq_[0], q[1] + nq_[1], v[0] + nv_[0], v[1] + nv_[1])
        Pt = plants[rng.integers(len(plants))]
        z = zoh_step(Pt, q[0], q[1], v[0], v[1], t[0], t[1], dt, nsub)
        box = [lim.q_min[0] + mg, lim.q_max[0] - mg, -S[0], S[0], lim.q_min[1] + mg, lim.q_max[1] - mg, -S[1], S[1]]
        assert _in(box, z[:2], z[2:4], P)


def _rung_box(P, lag, k):
    """Rung ``k`` of the funnel as a box ``(ql1, qh1, sl1, sh1, ql2, qh2, sl2, sh2)``."""
    f = 2.0 ** k
    mg = P[L.P_MGRID]
    S = [(P[L.P_TSL[i]] if lag else P[L.P_TS[i]]) * f for i in range(2)]
    mk = [P[L.P_FM[int(lag), k, i]] for i in range(2)]
    return np.array([P[L.P_QMIN1] + mg + mk[0], P[L.P_QMAX1] - mg - mk[0], -S[0], S[0],
                     P[L.P_QMIN2] + mg + mk[1], P[L.P_QMAX2] - mg - mk[1], -S[1], S[1]])


@pytest.mark.parametrize("lag", [False, True], ids=["at-once", "one-step-late"])
def test_every_path_from_a_rung_of_the_funnel_stays_inside_and_ends_in_the_terminal_sets(case, lag):
    """The funnel's claim (``T._funnel``): every path from rung ``k`` stays inside the limits
    and enters a lower rung, so every path from any rung ends in the terminal sets. Checked
    on the true plant from the rungs' edges (at the rung's top speed toward the limit) and
    interiors, β_r acting on measurements (uniform and extreme noise), at once and one step
    late: inside the build's boxes over the first leg, inside the limits after it, in the
    terminal sets at the end."""
    lim, dt, declared, P = case
    w = int(lag)
    n = int(P[L.P_NFUN[w]])
    assert n >= 3, "the funnel has rungs above the terminal sets"
    rng = np.random.default_rng(7 + lag)
    plants = _true_vectors(lim, dt, declared, rng, n=2)
    mg = P[L.P_MGRID]
    kb = P[L.P_KBUF] / dt
    S0 = np.array([P[L.P_TSL1], P[L.P_TSL2]] if lag else [P[L.P_TS1], P[L.P_TS2]])
    lo, hi = np.array(lim.q_min) + mg, np.array(lim.q_max) - mg
    for k in sorted({1, n // 2, n - 1}):
        b = _rung_box(P, lag, k)
        f = 2.0 ** k
        m = [P[L.P_TMQ1] * f, P[L.P_TMQ2] * f, P[L.P_TMV1] * f, P[L.P_TMV2] * f] if lag else [0.0] * 4
        m0 = np.array(m)
        Pk = P.copy()
        Pk[L.P_NFUN[w]] = k  # the rungs below k, as the build checked rung k against
        boxes = [b.copy()]
        while True:
            good, *m = T.plan_step(P, b, lag, *m, mg)
            assert good and len(boxes) < 4000, f"rung {k}: a box of the first leg left the limits"
            boxes.append(b.copy())
            if T._terminal(Pk, b, lag, *m, mg):
                break
        b0 = boxes[0]
        for path in range(8):
            Pt = plants[rng.integers(len(plants))]
            extreme = path % 2 == 1
            q, s = np.empty(2), np.empty(2)
            for i in range(2):
                top = rng.random() < 0.5
                if rng.random() < 0.6:  # at an edge, at the rung's top speed toward the limit
                    q[i] = b0[4 * i + 1] if top else b0[4 * i]
                    s[i] = b0[4 * i + 3] if top else b0[4 * i + 2]
                else:
                    q[i] = rng.uniform(b0[4 * i], b0[4 * i + 1])
                    s[i] = rng.uniform(b0[4 * i + 2], b0[4 * i + 3])
            v = s - kb * np.array([T.depth(P, q[0], 0), T.depth(P, q[1], 1)])
            prev = (q - rng.uniform(-1, 1, 2) * m0[:2], v - rng.uniform(-1, 1, 2) * m0[2:])
            for j in range(len(boxes) + 1500):
                if j < len(boxes):
                    assert _in(boxes[j], q, v, P), f"rung {k}, path {path}, step {j}: outside the box"
                else:
                    assert np.all(q >= lo) and np.all(q <= hi), f"rung {k}, path {path}, step {j}: outside"
                q, v, prev = _beta_r_step(P, Pt, q, v, prev, lag, rng, extreme)
            box = [lo[0], hi[0], -S0[0], S0[0], lo[1], hi[1], -S0[1], S0[1]]
            assert _in(box, q, v, P), f"rung {k}, path {path}: not in the terminal sets at the end"


def test_the_funnel_keeps_the_least_margins_that_verify(case):
    """Each rung's margins are the first of the build's doubling sequence that verifies: the
    stored ones do, the one before does not (and no rung is kept above one that fails)."""
    lim, dt, declared, P = case
    for lag in (False, True):
        w = int(lag)
        n = int(P[L.P_NFUN[w]])
        S = np.array([P[L.P_TSL1], P[L.P_TSL2]] if lag else [P[L.P_TS1], P[L.P_TS2]])
        for k in range(1, n):
            Pk = P.copy()
            Pk[L.P_NFUN[w]] = k
            mk = np.array([P[L.P_FM[w, k, i]] for i in range(2)])
            prev = np.array([P[L.P_FM[w, k - 1, i]] for i in range(2)])
            assert T._reach(Pk, lag, k, mk[0], mk[1], 4000)
            step = S * 2.0 ** k * dt
            j = int(round(np.log2((mk[0] - prev[0]) / step[0])))
            assert np.allclose(mk, prev + step * 2.0 ** j)
            if j > 0:
                less = prev + step * 2.0 ** (j - 1)
                assert not T._reach(Pk, lag, k, less[0], less[1], 4000)


def test_terminal_sets_are_the_widest_that_verify(case):
    """The build keeps the widest set of the doubling family that its proof accepts
    (``_widest_terminal_set``): the stored one verifies, twice it does not."""
    lim, dt, declared, P = case
    S1, S2 = P[L.P_TS1], P[L.P_TS2]
    assert T._verify(P, False, S1, S2, 0.0, 0.0, 0.0, 0.0)[0]
    wider = T._verify(P, False, 2 * S1, 2 * S2, 0.0, 0.0, 0.0, 0.0)[0]
    assert not wider or 2 * S1 > lim.v_max[0] or 2 * S2 > lim.v_max[1]


def test_too_large_a_box_certifies_nothing_and_says_so():
    # ±20 % and noise on the paper arm: no brake of TUBE_CAPS has terminal sets that verify
    declared = GuardParams(param_uncertainty=0.2, noise_q=1e-4, noise_dq=1e-3)
    P = param_vector(PAPER_ARM, PAPER_HIGH, 0.001, declared)
    assert P[L.P_TOK] == 0.0
    assert not T.tube_plan(P, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False, 0, 0, 0, 0, 0.0)[0]
    g = IntervalGuard(PAPER_ARM, PAPER_HIGH, 0.001, declared)
    assert g.certificate == "worst-case rollout"
    g = IntervalGuard(PAPER_ARM, PAPER_HIGH, 0.001, GuardParams(noise_q=1e-4, noise_dq=1e-3))
    assert g.certificate == "tube"
    assert IntervalGuard(PAPER_ARM, PAPER_HIGH, 0.001).certificate == "exact"


def test_a_speed_measured_within_the_noise_of_the_limit_is_not_recovery():
    # a certified true speed at v_max may be measured noise_dq faster: β_r, not recovery
    from guard.guard import classify_inputs
    lim = PAPER_HIGH
    v = lim.v_max[0] * 1.01 + 0.03
    assert classify_inputs((0.0, 0.0), (v, 0.0), lim, 1e-4, 0.04)[0] == "ok"
    assert classify_inputs((0.0, 0.0), (v + 0.02, 0.0), lim, 1e-4, 0.04)[0] == "recover"


def test_inertia_bounds_widen_the_plant_factor():
    # declared on I2 alone, a plant's |M⁻¹| exceeds the model's: the factor must see it
    P = param_vector(PAPER_ARM, PAPER_HIGH, 0.001, GuardParams(noise_q=1e-4, noise_dq=1e-3,
                                                               I2_min=PAPER_ARM.I2 * 0.8,
                                                               I2_max=PAPER_ARM.I2 * 1.2))
    assert P[L.P_TFM] > 1.0


def _map_escapes(P, share, rng, boxes=200, paths=100):
    """Paths of one joint's box under β_r, each with its own measurement error, braking scale
    and a disturbance as large as the map allows at its own command, that leave the box
    :func:`guard.tube.tube_map` gives them (its own-share argument taken with ``share`` × R)."""
    dt, c, kb, mg = P[L.P_DT], P[L.P_TCB], P[L.P_KBUF] / P[L.P_DT], P[L.P_MGRID]
    qmin, qmax = (P[L.P_QMIN1], P[L.P_QMIN2]), (P[L.P_QMAX1], P[L.P_QMAX2])
    buf = (P[L.P_BUF1], P[L.P_BUF2])
    escapes = 0
    for trial in range(boxes):
        lag, i = bool(trial % 2), trial // 2 % 2
        b = np.zeros(8)
        for j in range(2):   # boxes at the upper buffer (most of them) or anywhere
            w = 10 ** rng.uniform(-8, -4.5)
            qc = (rng.uniform(qmax[j] - 1.5 * buf[j], qmax[j] - mg - w) if rng.random() < 0.6
                  else rng.uniform(0.9 * qmin[j], 0.9 * qmax[j]))
            sw, sc = 10 ** rng.uniform(-6, -1), rng.uniform(-1, 1) * 10 ** rng.uniform(-5, 0)
            b[4 * j:4 * j + 4] = qc - w, qc + w, sc - sw, sc + sw
        mq, mv = 10 ** rng.uniform(-8, -4, 2), 10 ** rng.uniform(-6, -2, 2)
        # what plan_step hands tube_map: input error, braking box, largest command, bound
        ok, *x = T.map_inputs(P, b, lag, *mq, *mv)
        if not ok:
            continue
        ns, A, al, E, R = x[0:2], (x[2:4], x[4:6]), x[6:8], x[8:10], x[10:12]
        okm, nql, nqh, nsl, nsh, _, _ = T.tube_map(P, i, *b[4 * i:4 * i + 4], ns[i], E[i], *A[i], mg,
                                                   share * R[i], al[i])
        ts = np.linspace(0.0, dt, 41)
        for _ in range(paths):
            q = b[4 * i + rng.integers(2)] if rng.random() < 0.3 else rng.uniform(*b[4 * i:4 * i + 2])
            s = b[4 * i + 2 + rng.integers(2)] if rng.random() < 0.3 else rng.uniform(*b[4 * i + 2:4 * i + 4])
            meas = s + rng.choice([-1.0, 1.0, rng.uniform(-1, 1)]) * ns[i]
            Ai = rng.choice([A[i][0], A[i][1], rng.uniform(*A[i])])
            a = min(max(-c * meas / dt, -Ai), Ai)
            d = rng.choice([-1.0, 1.0]) * (E[i] - R[i] * max(al[i] - abs(a), 0.0))
            v = s - kb * T.depth(P, q, i)
            qt = q + v * ts + 0.5 * (a + d) * ts ** 2
            s1 = v + (a + d) * dt + kb * T.depth(P, qt[-1], i)
            tol = 1e-12
            escapes += not (nql - tol <= qt[-1] <= nqh + tol and nsl - tol <= s1 <= nsh + tol)
            escapes += okm and (qt.max() > qmax[i] - mg + tol or qt.min() < qmin[i] + mg - tol)
    return escapes


def test_the_map_holds_every_path_charged_at_its_own_command():
    # the whole claim of tube_map's own-share pairing, on its own outputs: every path whose
    # disturbance is the paired bound at its own command stays in the image box (and inside
    # the limits where the map says so); charged at twice the share, paths escape
    P = param_vector(PAPER_ARM, PAPER_HIGH, 0.001, GuardParams(param_uncertainty=0.1))
    assert P[L.P_TOK] == 1.0
    assert _map_escapes(P, 1.0, np.random.default_rng(5)) == 0
    assert _map_escapes(P, 2.0, np.random.default_rng(5)) > 0


def _disturbance_draws(P, C, lim, dt, rng, n):
    """Random inputs of :func:`guard.tube.beta_disturbance` (braking commands, speed, input
    errors) where it has a bound on the postures of ``C``: ``(al, V, nq, nv, E, x)``, ``x``
    the pointwise bound its chord rests on."""
    for _ in range(n):
        al = rng.uniform(0, 1, 2) * np.array([P[L.P_TACC1], P[L.P_TACC2]])
        V = rng.uniform(0, 1) * max(lim.v_max)
        nq = P[L.P_NQ] + rng.uniform(0, 1, 2) * V * dt
        nv = P[L.P_NDQ] + rng.uniform(0, 0.2, 2) * al * dt
        ok, E1, E2 = T.beta_disturbance(P, C, al[0], al[1], V, nq[0], nq[1], nv[0], nv[1])
        if ok:
            _, x1, x2, _, _ = T.pointwise_disturbance(P, C, al[0], al[1], V, *nq, *nv)
            yield al, V, nq, nv, np.array([E1, E2]), np.array([x1, x2])


@pytest.mark.parametrize("k", [2, 4, 5])
def test_the_own_share_paired_with_a_smaller_command_still_bounds_it(k):
    # tube_map charges a corner commanded |a| ≤ al the box's bound less R (al − |a|): the
    # bound at |a| (on the same pointwise x, valid there since it only grows with |a|) must
    # be below that, and the pairing must be where the tightening comes from: with twice
    # the own share taken off, it is not a bound
    lim, dt, declared = CASES[k]
    P = param_vector(PAPER_ARM, lim, dt, GuardParams(**declared))
    rng = np.random.default_rng(11)
    checked = over = 0
    # over every posture and over one cell of joint 2's range (as map_inputs takes them)
    for C in (T.all_postures(P), T.postures(P, 0.3, 0.45)):
        R = np.array([C[0], C[3]])
        assert np.all(R > 0)
        for al, V, nq, nv, E, (x1, x2) in _disturbance_draws(P, C, lim, dt, rng, 150):
            for i in range(2):
                a = al.copy()
                a[i] = rng.uniform(0, 1) * al[i]
                args = (P, C, a[0], a[1], V, nq[0], nq[1], nv[0], nv[1], x1, x2)
                at_a = 0.5 * (np.array(T._beta_bound(*args, 0.0)) + np.array(T._beta_bound(*args, dt)))
                assert at_a[i] <= E[i] - R[i] * (al[i] - a[i]) + 1e-12 * E[i]
                over += at_a[i] > E[i] - 2.0 * R[i] * (al[i] - a[i]) + 1e-12 * E[i]
                checked += 1
    assert checked >= 200 and over > checked // 2


@pytest.mark.parametrize("k", [0, 5, 6])
def test_the_mean_in_step_disturbance_bounds_every_instant(k):
    # beta_disturbance returns (F(0) + F(δt))/2 for a convex nondecreasing F(t): that must
    # bound the mean of F over [0, t] and its (t − τ)-weighted mean, for every t ≤ δt
    # (integrated here by the trapezoid rule, which overestimates a convex integrand)
    lim, dt, declared = CASES[k]
    P = param_vector(PAPER_ARM, lim, dt, GuardParams(**declared))
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, dt, 401)
    checked = 0
    C = T.all_postures(P)
    for al, V, nq, nv, E, x in _disturbance_draws(P, C, lim, dt, rng, 150):
        F = np.array([T._beta_bound(P, C, al[0], al[1], V, nq[0], nq[1], nv[0], nv[1], *x, ti)
                      for ti in t])
        assert np.all(np.diff(F, axis=0) >= -1e-12 * F.max())          # nondecreasing
        assert np.all(np.diff(F, 2, axis=0) >= -1e-9 * F.max())        # convex
        assert np.all(F[-1] <= x + 1e-15)                               # the bootstrap's x
        for j in range(1, len(t)):
            seg = F[: j + 1]
            mean = np.trapezoid(seg, t[: j + 1], axis=0) / t[j]
            wmean = np.trapezoid(seg * (t[j] - t[: j + 1])[:, None], t[: j + 1], axis=0) / (0.5 * t[j] ** 2)
            assert np.all(mean <= E * (1 + 1e-12)) and np.all(wmean <= E * (1 + 1e-12))
        checked += 1
    assert checked >= 50


def test_a_build_without_the_cells_differs_only_in_the_tubes_fields():
    # The scenario generator's start check builds its vector without the per-cell bounds
    # (80 % of a robust build) and runs only the worst-case rollout on it: every field that
    # rollout reads must be the full build's, and its verdicts the same.
    from guard.backup import rollout
    tube_only = ("TQ", "TS", "TSL", "TMQ", "TMV", "FM", "NFUN")
    names = [f[0] for f in L.PARAM_FIELDS]
    rng = np.random.default_rng(3)
    for lim, declared in ((PAPER_HIGH, GuardParams(param_uncertainty=0.1)),
                          (PAPER_LOW, GuardParams(noise_q=1e-4, noise_dq=1e-3))):
        full = param_vector(PAPER_ARM, lim, 2e-3, declared)
        bare = param_vector(PAPER_ARM, lim, 2e-3, declared, tube_cells=False)
        assert full[L.P_TOK] == 1.0 and bare[L.P_TOK] == 1.0
        differ = {names[i] for i in np.nonzero(full != bare)[0]}
        assert differ and all(n.startswith(tube_only) for n in differ), differ
        for _ in range(20):
            q = rng.uniform(lim.q_min, lim.q_max) * 0.9
            v = rng.uniform(-1, 1, 2) * np.array(lim.v_max) * 0.3
            for lag in (0, 1):
                assert rollout(full, *q, *v, lag, 0.0, 0.0) == rollout(bare, *q, *v, lag, 0.0, 0.0)


def test_the_bounds_over_an_interval_of_q2_are_the_largest_of_the_cells_it_meets():
    # guard.tube.postures against the cells' table read directly (its kernel keeps twelve
    # scalars, laid out by the index arithmetic of P_TQ)
    rng = np.random.default_rng(7)
    P = param_vector(PAPER_ARM, PAPER_HIGH, 1e-3, GuardParams(param_uncertainty=0.1))
    table = P[L.P_TQ]                                   # (cells, fields)
    assert len(set(map(tuple, table))) > 1              # the cells differ
    lo, hi = P[L.P_QMIN2], P[L.P_QMAX2]
    edges = np.linspace(lo, hi, L.TUBE_CELLS + 1)
    for _ in range(200):
        a = rng.uniform(lo - 0.2, hi - 0.01)
        b = rng.uniform(max(a, lo + 0.01), hi + 0.2)
        got = np.array(T.postures(P, a, b))
        # at least the largest over the cells the interval overlaps, at most the largest over
        # those it comes within 1e-6 rad of (postures pads against the division's rounding)
        overlaps = (edges[1:] > a) & (edges[:-1] < b)
        near = (edges[1:] >= a - 1e-6) & (edges[:-1] <= b + 1e-6)
        assert np.all(got >= table[overlaps].max(axis=0))
        assert np.all(got <= table[near].max(axis=0))
    assert np.array_equal(np.array(T.postures(P, np.nan, 0.0)), table.max(axis=0))
