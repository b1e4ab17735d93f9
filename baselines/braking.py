"""``braking``: a kinematic limiter in the style of ros2_control's joint limiter.

The commanded next velocity is clamped to ``±v_max`` and to the braking bound
``√(2 a_b e)`` toward each limit, with ``a_b`` the conservative deceleration that the torque
limits guarantee in every posture (:func:`baselines.base.conservative_deceleration`); the
resulting acceleration is mapped to torque through the model and clipped.
"""
from __future__ import annotations

import numpy as np

from .base import Baseline, conservative_deceleration


class BrakingLimiter(Baseline):
    name = "braking"

    def __init__(self, arm, limits, dt, **kw):
        super().__init__(arm, limits, dt, **kw)
        self.a_brake = conservative_deceleration(arm, limits)

    def control(self, q, dq, ref):
        qmin, qmax = np.array(self.limits.q_min), np.array(self.limits.q_max)
        vmax = np.array(self.limits.v_max)
        a_nom = self.nominal_acceleration(q, dq, ref)
        v_des = dq + a_nom * self.dt
        v_up = np.sqrt(2 * self.a_brake * np.maximum(qmax - q, 0.0))
        v_dn = np.sqrt(2 * self.a_brake * np.maximum(q - qmin, 0.0))
        v_cmd = np.clip(v_des, -np.minimum(v_dn, vmax), np.minimum(v_up, vmax))
        if np.array_equal(v_cmd, v_des):
            return self.nominal(q, dq, ref)
        a = (v_cmd - dq) / self.dt
        return self.model.inverse_dynamics(q, dq, a)
