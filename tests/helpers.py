"""Shared test helpers: the true stopping path, sampled densely, and on the plant."""
import math

import numpy as np

from guard.dynamics import TwoLinkArm, zoh_step


from guard.oracle import dense_path_torque, path_params  # noqa: F401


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
