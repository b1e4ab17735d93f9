"""Every method behind the same interface; the sampled foil's counterexample; QP optimality."""
import math

import numpy as np
import pytest

from bench.methods import METHODS, make_method
from guard import PAPER_ARM, PAPER_HIGH, Command, Limits, Mode, Reference, State
from guard.certificate import certify_state, sampled_point
from guard.layout import P_SAMPLES
from guard.dynamics import TwoLinkArm, zoh_step

from helpers import path_params, dense_path_torque

ALL = sorted(METHODS)


@pytest.fixture(scope="module")
def methods():
    out = {}
    for name in ALL:
        m = make_method(name, PAPER_ARM, PAPER_HIGH, 1e-3)
        m.warmup()
        out[name] = m
    return out


def _states(n=25, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = rng.uniform(-2.0, 2.0, 2)
        dq = rng.uniform(-2.5, 2.5, 2)
        ref = Reference(q + rng.uniform(-0.5, 0.5, 2), rng.uniform(-2, 2, 2), np.zeros(2))
        yield State(q, dq), ref


@pytest.mark.parametrize("name", ALL)
def test_interface_torque_limits_and_determinism(methods, name):
    m = methods[name]
    for st, ref in _states():
        c1 = m.step(st, ref)
        c2 = m.step(st, ref)
        assert isinstance(c1, Command)
        assert c1.tau.shape == (2,) and np.all(np.isfinite(c1.tau))
        assert np.all(np.abs(c1.tau) <= np.array(PAPER_HIGH.tau_max) * (1 + 1e-12))
        assert np.allclose(c1.tau, c2.tau, rtol=0, atol=1e-9), "same input, same output"
        assert int(c1.mode) in (0, 1, 2)


@pytest.mark.parametrize("name", ALL)
def test_non_finite_input_is_mode_3(methods, name):
    c = methods[name].step(State(np.array([math.nan, 0.0]), np.zeros(2)),
                           Reference(np.zeros(2), np.zeros(2), np.zeros(2)))
    assert c.mode == Mode.BAD_INPUT and np.all(c.tau == 0.0)


@pytest.mark.parametrize("name", ALL)
def test_far_from_limits_every_method_passes_the_nominal(methods, name):
    m = methods[name]
    st = State(np.array([0.1, -0.2]), np.array([0.3, 0.1]))
    ref = Reference(np.array([0.11, -0.19]), np.array([0.3, 0.1]), np.zeros(2))
    nominal = methods["none"].step(st, ref).tau
    assert np.allclose(m.step(st, ref).tau, nominal, atol=2e-4), name


# A state found by search (tests keep it pinned): with a weak joint 2 the torque needed
# along the stop peaks between the sampled points.
CEX_LIMITS = Limits(tau_max=(2.5, 0.08))
CEX_Q = np.array([0.857, 0.9346])
CEX_V = np.array([2.254, -0.351])


def test_sampled_foil_certifies_a_state_whose_stop_needs_more_than_tau_max():
    g = make_method("sampled", PAPER_ARM, CEX_LIMITS, 1e-3)
    i = make_method("interval", PAPER_ARM, CEX_LIMITS, 1e-3)
    q, v = CEX_Q, CEX_V
    assert g.P[P_SAMPLES] == 5
    assert sampled_point(g.P, q[0], q[1], v[0], v[1])                 # 5 samples: "valid"
    worst = dense_path_torque(TwoLinkArm(PAPER_ARM), g.P, q, v, n=6000)
    assert worst[1] > CEX_LIMITS.tau_max[1] * 1.02                     # truly needs > τ_max
    assert certify_state(i.P, q[0], q[0], q[1], q[1], v[0], v[0], v[1], v[1]) != 1  # refused


def test_on_the_plant_the_sampled_stop_cannot_be_followed():
    """Drive the plant along the stop the foil accepted, torques clipped to τ_max: it needs
    more than the actuator has, saturates, and leaves its certified path."""
    arm = TwoLinkArm(PAPER_ARM)
    g = make_method("sampled", PAPER_ARM, CEX_LIMITS, 1e-3)
    tgt, e, lam = path_params(g.P, CEX_Q, CEX_V)
    tmax = np.array(CEX_LIMITS.tau_max)
    q, v = CEX_Q.copy(), CEX_V.copy()
    h = 1e-4
    sat = 0
    dev = 0.0
    for k in range(int(2.0 / h)):
        t = k * h
        rho = np.exp(-lam * t)
        q_path = tgt - np.sign(CEX_V) * rho * e
        tau = arm.inverse_dynamics(q, v, lam * lam * (tgt - q) - 2 * lam * v)
        sat += int(np.any(np.abs(tau) > tmax))
        tau = np.clip(tau, -tmax, tmax)
        q1, q2, v1, v2, *_ = zoh_step(arm.m, *q, *v, *tau, h, 1)
        q, v = np.array([q1, q2]), np.array([v1, v2])
        dev = max(dev, float(np.max(np.abs(q - tgt + np.sign(CEX_V) * np.exp(-lam * (t + h)) * e))))
    assert sat > 100, "the stop demands more torque than the actuator has"
    assert dev > 1e-3, "so the plant leaves the path the foil certified"


def _kkt_residuals(qp):
    """KKT residuals of the cvxpy QP at its reported optimum, from its data and duals.

    Problem: min ‖a(τ) − a_nom‖² + ‖√w ∘ s‖², a = M⁻¹τ + c, s ≥ 0 (a variable attribute,
    so its multiplier μ is not reported and is recovered from stationarity in s), s.t.
    τ ≤ τ_max (λ0), τ ≥ −τ_max (λ1), [a, a, a] ≤ hi + s (λ2), [a, a, a] ≥ lo − s (λ3).
    Returns (stationarity in τ, least μ, largest complementarity product, least dual).
    """
    tau, s = qp.tau.value, qp.s.value
    Minv, w = qp.Minv.value, qp.sqrt_w.value ** 2
    lam = [np.asarray(c.dual_value, float) for c in qp.prob.constraints]
    a = Minv @ tau + qp.ca.value
    a3 = np.concatenate([a, a, a])
    g_tau = 2 * Minv.T @ (a - qp.a_nom.value) + lam[0] - lam[1]
    g_tau = g_tau + sum(Minv.T @ (lam[2][2 * k:2 * k + 2] - lam[3][2 * k:2 * k + 2]) for k in range(3))
    mu = 2 * w * s - lam[2] - lam[3]
    tmax = qp.tau_max
    comp = [lam[0] * (tmax - tau), lam[1] * (tau + tmax), lam[2] * (qp.hi.value + s - a3),
            lam[3] * (a3 - qp.lo.value + s), mu * s]
    scale = 1.0 + np.max(np.abs(2 * Minv.T @ (a - qp.a_nom.value)))
    return (float(np.max(np.abs(g_tau))) / scale, float(np.min(mu)) / scale,
            max(float(np.max(np.abs(c))) for c in comp) / scale, min(float(np.min(x)) for x in lam))


def test_qp_matches_direct_solver_and_satisfies_kkt():
    """cvxpy (Clarabel) and OSQP solve the same QP: same torque; and the cvxpy optimum
    satisfies the KKT conditions with the reported duals: stationarity, primal and dual
    feasibility, complementary slackness."""
    cv = make_method("qp", PAPER_ARM, PAPER_HIGH, 1e-3)
    dr = make_method("qp-direct", PAPER_ARM, PAPER_HIGH, 1e-3)
    n_active = 0
    n_bound = 0
    for st, ref in _states(40, seed=5):
        a = cv.step(st, ref)
        b = dr.step(st, ref)
        assert np.allclose(a.tau, b.tau, atol=2e-4), (a.tau, b.tau)
        assert cv.prob.status == "optimal"
        for c in cv.prob.constraints:
            assert np.all(np.asarray(c.violation()) <= 1e-6)
        assert np.all(cv.s.value >= -1e-9)
        stat, mu_min, comp, dual_min = _kkt_residuals(cv)
        assert stat < 1e-5, stat
        assert mu_min > -1e-5 and dual_min > -1e-7, (mu_min, dual_min)
        assert comp < 1e-5, comp
        n_active += int(np.any(np.abs(cv.s.value) > 1e-6))
        n_bound += int(np.any(np.abs(a.tau) > np.array(PAPER_HIGH.tau_max) * (1 - 1e-6)))
    assert n_active > 0, "some test states must make the penalties active"
    assert n_bound > 0, "some test states must put the torque on its bound"


def test_kkt_residuals_detect_a_wrong_point():
    """The check above can fail: perturb the optimum and stationarity breaks."""
    cv = make_method("qp", PAPER_ARM, PAPER_HIGH, 1e-3)
    st, ref = next(iter(_states(1, seed=5)))
    cv.step(st, ref)
    assert _kkt_residuals(cv)[0] < 1e-5
    cv.tau.value = cv.tau.value + np.array([1e-2, -1e-2])
    assert _kkt_residuals(cv)[0] > 1e-4


def test_qp_weights_trade_safety_against_tracking():
    """Larger penalty weights shrink the slack the optimum accepts."""
    cv = make_method("qp", PAPER_ARM, PAPER_HIGH, 1e-3)
    # The nominal would exceed the braking bound; full braking would not: a real trade-off.
    st = State(np.array([1.9, 0.0]), np.array([1.6, 0.0]))
    ref = Reference(np.array([2.6, 0.0]), np.array([2.0, 0.0]), np.zeros(2))
    slack = []
    for w in (1.0, 10.0, 1000.0):
        cv.set_weights(w_pos=w, w_vel=w, w_stop=w)
        cv.step(st, ref)
        assert cv.prob.status == "optimal"
        slack.append(float(np.sum(cv.s.value ** 2)))
    assert slack[0] > slack[1] > slack[2]


def test_cbf_reports_fallback_when_infeasible():
    m = make_method("cbf", PAPER_ARM, PAPER_HIGH, 1e-3)
    # Just below the limit at full speed: the barrier and the position row cannot both hold.
    c = m.step(State(np.array([PAPER_HIGH.q_max[0] - 1e-4, 0.0]), np.array([3.0, 0.0])),
               Reference(np.array([2.5, 0.0]), np.zeros(2), np.zeros(2)))
    assert c.mode == Mode.FALLBACK
    assert np.all(np.abs(c.tau) <= np.array(PAPER_HIGH.tau_max))


def test_sampled_foil_violates_on_the_plant_where_the_interval_guard_does_not():
    """paper-low in closed loop: the foil lets the arm past its limit, whatever N: what it
    lacks is the enclosure over each velocity box (it samples 3 points of it) and the backup
    plan. (Its overshoot is small since its fallback, shared with the guard, minimizes it.)"""
    from bench.runner import run
    from bench.scenarios import get_scenario
    sc = get_scenario("paper-low", 1e-3)
    guard = run(sc, "interval").metrics
    assert guard.max_violation_rad == 0.0
    for n in (3, 5, 25):
        m = run(sc, "sampled", options={"n_samples": n}).metrics
        assert m.max_violation_rad > 0.0 and m.violation_steps > 0, n
