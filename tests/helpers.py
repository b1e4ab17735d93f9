"""Shared test helpers: the true stopping path, sampled densely, and on the plant."""
import math

import numpy as np

from guard.certificate import P_MHARD, P_MSTOP, P_QMAX1, P_QMIN1
from guard.dynamics import TwoLinkArm, zoh_step


def targets(P):
    ms = P[P_MHARD] + P[P_MSTOP]
    lo = np.array([P[P_QMIN1] + ms, P[P_QMIN1 + 2] + ms])
    hi = np.array([P[P_QMAX1] - ms, P[P_QMAX1 + 2] - ms])
    return lo, hi


def path_params(P, q, v):
    """Per joint: target, distance e, rate λ of the critically damped stop."""
    lo, hi = targets(P)
    tgt = np.where(v > 0, hi, np.where(v < 0, lo, q))
    e = np.abs(tgt - q)
    lam = np.where(e > 0, np.abs(v) / np.where(e > 0, e, 1), 0.0)
    return tgt, e, lam


def sampled_path_torque(arm: TwoLinkArm, P, q, v, n=4000):
    """Max |τ_i| / τ_max_i along the one-clock stopping path, sampled densely in time."""
    tgt, e, lam = path_params(P, q, v)
    lmax = max(lam.max(), 1e-9)
    lmin = lam[lam > 0].min() if (lam > 0).any() else lmax
    ts = np.concatenate([np.linspace(0, 1 / lmax, n // 2), np.geomspace(1 / lmax, 40 / lmin, n // 2)])
    worst = np.zeros(2)
    sgn = np.sign(v)
    for t in ts:
        rho = np.exp(-lam * t)
        qq = tgt - sgn * rho * e
        vv = rho * v
        aa = -rho * lam * v
        worst = np.maximum(worst, np.abs(arm.inverse_dynamics(qq, vv, aa)))
    return worst


def plant_stop(arm: TwoLinkArm, P, q, v, tmax, t_end=None, h=1e-4):
    """Drive the plant along the stopping path with continuous-time set-point control
    (kp = λ², kv = 2λ per joint, exact model); returns (max |τ|/τmax, max overshoot)."""
    tgt, e, lam = path_params(P, q, v)
    t_end = t_end or min(3.0, 12.0 / max(lam[lam > 0].min() if (lam > 0).any() else 1.0, 1.0))
    q = np.array(q, float)
    v = np.array(v, float)
    worst_tau = 0.0
    over = 0.0
    for _ in range(int(t_end / h)):
        err = tgt - q
        acc = lam * lam * err - 2 * lam * v
        tau = arm.inverse_dynamics(q, v, acc)
        worst_tau = max(worst_tau, float(np.max(np.abs(tau) / tmax)))
        q1, q2, v1, v2, *_ = zoh_step(arm.m, q[0], q[1], v[0], v[1], tau[0], tau[1], h, 1)
        q, v = np.array([q1, q2]), np.array([v1, v2])
        over = max(over, float(np.max(np.where(np.sign(tgt - q) != np.sign(err) , np.abs(tgt - q), 0))))
    return worst_tau, over
