"""The stopping-path certificate: enclosures are sound; F = 1 is safe; F = −1 is infeasible."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from guard import PAPER_ARM, PAPER_HIGH, PAPER_LOW, ArmParams, IntervalGuard, Limits
from guard.certificate import certify_state, path_torque
from guard.dynamics import TwoLinkArm
from guard.layout import P_DEPTH, P_MHARD, P_QMAX, P_QMIN

from helpers import path_params, plant_stop, dense_path_torque

ARMS = {"horizontal": PAPER_ARM, "vertical": ArmParams.rods(4.185, 2.854, 0.1605, 0.175, g=9.81)}


def _P(arm, limits, dt=1e-3, depth=6):
    g = IntervalGuard(arm, limits, dt)
    P = g.P.copy()
    P[P_DEPTH] = depth
    return P


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(sorted(ARMS)), st.lists(st.floats(-3, 3), min_size=6, max_size=6),
       st.lists(st.floats(0, 0.5), min_size=6, max_size=6))
def test_path_torque_encloses_sampled_inverse_dynamics(armname, c, w):
    arm = TwoLinkArm(ARMS[armname])
    P = _P(ARMS[armname], PAPER_HIGH)
    box = [(c[i] - w[i], c[i] + w[i]) for i in range(6)]  # p1 v1 a1 p2 v2 a2
    t1l, t1h, t2l, t2h = path_torque(P, *box[0], *box[1], *box[2], *box[3], *box[4], *box[5])
    rng = np.random.default_rng(0)
    pts = rng.uniform([b[0] for b in box], [b[1] for b in box], (300, 6))
    pts = np.vstack([pts, [[b[k] for b in box] for k in (0, 1)]])
    for p in pts:
        tau = arm.inverse_dynamics(p[[0, 3]], p[[1, 4]], p[[2, 5]])
        assert t1l <= tau[0] <= t1h and t2l <= tau[1] <= t2h


def _random_states(P, n, seed):
    """States near the limits, moving toward them at assorted speeds."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        side = rng.choice([-1.0, 1.0], 2)
        e = 10 ** rng.uniform(-3.5, -0.3, 2)
        lim = np.where(side > 0, P[list(P_QMAX)], P[list(P_QMIN)])
        q = lim - side * e
        v = side * 3.0 * rng.uniform(0, 1, 2) ** 2 * (rng.uniform(0, 1, 2) < 0.9)
        out.append((q, v))
    return out


@pytest.mark.parametrize("limits", [PAPER_HIGH, PAPER_LOW], ids=["high", "low"])
@pytest.mark.parametrize("armname", sorted(ARMS))
def test_certified_states_stop_within_limits(limits, armname):
    arm_p = ARMS[armname]
    if armname == "vertical":
        limits = Limits(tau_max=(limits.tau_max[0] * 6, limits.tau_max[1] * 5))
    P = _P(arm_p, limits)
    arm = TwoLinkArm(arm_p)
    tmax = np.array(limits.tau_max)
    n_cert = n_plant = 0
    for q, v in _random_states(P, 400, seed=1):
        if certify_state(P, q[0], q[0], q[1], q[1], v[0], v[0], v[1], v[1]) != 1:
            continue
        n_cert += 1
        worst = dense_path_torque(arm, P, q, v, n=1500)
        assert np.all(worst <= tmax * (1 + 1e-9)), (q, v, worst)
        if n_plant < 6:
            n_plant += 1
            wt, over = plant_stop(arm, P, q, v, tmax)
            # The plant follows the path under a 0.1 ms zero-order hold: its torque may
            # exceed the continuous path's by the hold's O(h) error only.
            assert wt <= 1.0 + 5e-3, (q, v, wt)
            assert over <= 1e-6, (q, v, over)
    assert n_cert >= 20, "too few certified states to say anything"


@pytest.mark.parametrize("limits", [PAPER_HIGH, PAPER_LOW], ids=["high", "low"])
def test_infeasible_boxes_have_no_valid_point(limits):
    P = _P(PAPER_ARM, limits)
    arm = TwoLinkArm(PAPER_ARM)
    tmax = np.array(limits.tau_max)
    rng = np.random.default_rng(3)
    n_inf = 0
    for q, v in _random_states(P, 400, seed=2):
        w = rng.uniform(0, 0.02, 4)
        box = (q[0] - w[0], q[0] + w[0], q[1] - w[1], q[1] + w[1],
               v[0] - w[2], v[0] + w[2], v[1] - w[3], v[1] + w[3])
        if certify_state(P, *box) != -1:
            continue
        n_inf += 1
        if n_inf > 15:
            break
        for _ in range(6):
            qq = rng.uniform(box[0:4:2], box[1:4:2])
            vv = rng.uniform(box[4::2], box[5::2])
            tgt, e, lam = path_params(P, qq, vv)
            lo, hi = P[list(P_QMIN)] + P[P_MHARD], P[list(P_QMAX)] - P[P_MHARD]
            bad_pos = np.any(qq > hi) or np.any(qq < lo) or np.any(np.abs(vv) > np.array(limits.v_max))
            past_target = np.any((np.sign(vv) * (tgt - qq) < 0) & (vv != 0))
            if bad_pos or past_target:
                continue
            worst = dense_path_torque(arm, P, qq, vv, n=1500)
            assert np.any(worst > tmax), (qq, vv, worst)
    assert n_inf >= 10


def test_holding_at_rest_is_certified_and_overspeed_is_not():
    P = _P(PAPER_ARM, PAPER_HIGH)
    assert certify_state(P, 0.1, 0.1, 0.2, 0.2, 0.0, 0.0, 0.0, 0.0) == 1
    assert certify_state(P, 0.1, 0.1, 0.2, 0.2, 3.5, 3.6, 0.0, 0.0) == -1
    q = PAPER_HIGH.q_max[0] - 1e-4
    assert certify_state(P, q, q, 0.0, 0.0, 3.0, 3.0, 0.0, 0.0) == -1
