"""Dynamics identities and the critically damped gains (python-control)."""
import math

import numpy as np
import pytest

from guard import PAPER_ARM, ArmParams
from guard.dynamics import TwoLinkArm, zoh_step
from guard.gains import closed_loop, critical_kv


@pytest.fixture(params=[0.0, 9.81])
def arm(request):
    return TwoLinkArm(ArmParams.rods(4.185, 2.854, 0.1605, 0.175, g=request.param))


def test_mass_matrix_symmetric_positive_definite(arm):
    for q2 in np.linspace(-math.pi, math.pi, 37):
        M = arm.M([0.3, q2])
        assert np.allclose(M, M.T)
        assert np.all(np.linalg.eigvalsh(M) > 0)


def test_inverse_forward_dynamics_roundtrip(arm):
    rng = np.random.default_rng(0)
    for _ in range(50):
        q, dq, tau = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2), rng.uniform(-5, 5, 2)
        a = arm.forward_dynamics(q, dq, tau)
        assert np.allclose(arm.inverse_dynamics(q, dq, a), tau, atol=1e-10)
        assert np.allclose(arm.M(q) @ a + arm.Cdq(q, dq) + arm.G(q), tau, atol=1e-10)


def test_coriolis_is_power_free_energy_conserved():
    """With g = 0 and τ = 0 kinetic energy is conserved; RK4 at 0.1 ms keeps it to 1e-9."""
    arm = TwoLinkArm(PAPER_ARM)
    q, dq = np.array([0.2, 1.0]), np.array([2.0, -1.5])
    E0 = 0.5 * dq @ arm.M(q) @ dq
    for _ in range(100):
        q1, q2, v1, v2, *_ = zoh_step(arm.m, *q, *dq, 0.0, 0.0, 1e-2, 100)
        q, dq = np.array([q1, q2]), np.array([v1, v2])
    assert abs(0.5 * dq @ arm.M(q) @ dq - E0) < 1e-9 * E0


def test_forward_kinematics_reach():
    arm = TwoLinkArm(PAPER_ARM)
    assert np.allclose(arm.fk([0, 0]), [0.1605 + 0.175, 0])
    assert np.allclose(arm.fk([math.pi / 2, 0]), [0, 0.3355])


def test_rod_defaults_match_stated_assumption():
    a = ArmParams()
    assert a.lc1 == a.l1 / 2 and math.isclose(a.I2, a.m2 * a.l2 ** 2 / 12)
    with pytest.raises(ValueError, match="m1"):
        ArmParams(m1=-1.0)


@pytest.mark.parametrize("kp", [25.0, 400.0, 2500.0])
def test_critical_damping_checked_with_control_damp(kp):
    cl = closed_loop(kp)
    assert cl.kv == critical_kv(kp)
    assert cl.critically_damped
    assert np.allclose(cl.wn, math.sqrt(kp))
    assert np.allclose(cl.poles.real, -math.sqrt(kp), rtol=1e-5)


def test_under_and_over_damping_detected():
    under, over = closed_loop(400.0, 30.0), closed_loop(400.0, 60.0)
    assert not under.critically_damped and np.all(under.zeta < 1) and under.damping_ratio < 1
    # over-damped: control.damp says ζ = 1 for each real pole; the loop's ζ is 1.5
    assert np.allclose(over.zeta, 1.0) and np.all(over.poles.imag == 0)
    assert not over.critically_damped and math.isclose(over.damping_ratio, 1.5, rel_tol=1e-9)
    with pytest.raises(ValueError, match="kp"):
        critical_kv(-1.0)


def test_turned_sines_match_fifty_digit_values():
    """An RK4 stage takes its sines and cosines from the sub-step's start by the angle
    addition and a series (``guard.dynamics._turn``): within a few roundings of the values
    at 50 digits, for steps up to and past the series' range."""
    import mpmath
    from guard.dynamics import _TURN_MAX, _turn
    mpmath.mp.dps = 50
    rng = np.random.default_rng(3)
    for x, e in zip(rng.uniform(-7.0, 7.0, 400),
                    np.concatenate([rng.uniform(-_TURN_MAX, _TURN_MAX, 300),
                                    rng.uniform(-0.5, 0.5, 100)])):
        s, c = _turn(float(x), math.sin(x), math.cos(x), float(e))
        xe = mpmath.mpf(float(x)) + mpmath.mpf(float(e))
        assert abs(s - float(mpmath.sin(xe))) <= 4 * np.spacing(1.0)
        assert abs(c - float(mpmath.cos(xe))) <= 4 * np.spacing(1.0)


def test_integration_from_shared_sines_is_the_direct_one():
    """The held step integrated with the stages' sines turned from the start
    (``zoh_step``) differs from RK4 evaluating every stage directly by roundings only."""
    from guard.dynamics import forward
    arm = ArmParams(m1=2.0, m2=1.5, l1=0.5, l2=0.4, g=9.81)
    m = arm.model_vector()
    rng = np.random.default_rng(4)
    for _ in range(200):
        q = rng.uniform(-3, 3, 2)
        v = rng.uniform(-4, 4, 2)
        t = rng.uniform(-30, 30, 2)
        h = float(rng.choice([1e-4, 2.5e-4, 1e-3, 5e-3]))
        y = np.array([*q, *v])

        def f(y):
            return np.array([y[2], y[3], *forward(m, *y, *t)])
        k1 = f(y)
        k2 = f(y + 0.5 * h * k1)
        k3 = f(y + 0.5 * h * k2)
        k4 = f(y + h * k3)
        direct = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        got = np.array(zoh_step(m, *q, *v, *t, h, 1)[:4])
        assert np.allclose(got, direct, rtol=0.0, atol=1e-13 * (1.0 + np.abs(direct).max()))
