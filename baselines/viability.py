"""``viability``: joint position/velocity/acceleration bounds from viability.

Del Prete, "Joint Position and Velocity Bounds in Discrete-Time Acceleration/Torque Control
of Robot Manipulators", RA-L 2018: with a constant maximum deceleration ``a_max`` the
acceleration held over the next step is bounded so that the next position is within its
limits, the next velocity within ``±v_max``, and the next state *viable* (it can still stop
before the limit decelerating at ``a_max``). The nominal acceleration is clipped into those
bounds and mapped to torque through the model (then clipped to τ_max).
"""
from __future__ import annotations

import math

import numpy as np

from .base import Baseline, conservative_deceleration


def viable_upper(q, v, qmax, vmax, amax, dt):
    """Largest acceleration [rad/s²] keeping the next state within position, velocity and
    viability bounds of an upper limit ``qmax`` (Del Prete 2018, eq 13–19 in spirit)."""
    a_pos = 2 * (qmax - q - v * dt) / dt ** 2
    a_vel = (vmax - v) / dt
    # (v + a dt)² ≤ 2 amax (qmax − q − v dt − a dt²/2): the larger root in a.
    b = 2 * v * dt + amax * dt * dt
    c = v * v - 2 * amax * (qmax - q - v * dt)
    disc = b * b - 4 * dt * dt * c
    a_via = (-b + math.sqrt(disc)) / (2 * dt * dt) if disc >= 0 else -amax
    return min(a_pos, a_vel, a_via)


class ViabilityLimiter(Baseline):
    name = "viability"

    def __init__(self, arm, limits, dt, **kw):
        super().__init__(arm, limits, dt, **kw)
        self.a_max = conservative_deceleration(arm, limits)

    def bounds(self, q, dq):
        L = self.limits
        lo = np.empty(2)
        hi = np.empty(2)
        for i in range(2):
            hi[i] = viable_upper(q[i], dq[i], L.q_max[i], L.v_max[i], self.a_max[i], self.dt)
            lo[i] = -viable_upper(-q[i], -dq[i], -L.q_min[i], L.v_max[i], self.a_max[i], self.dt)
            if lo[i] > hi[i]:
                # Inconsistent bounds: keep braking toward the nearer limit.
                lo[i] = hi[i] = hi[i] if dq[i] > 0 else lo[i]
        return lo, hi

    def control(self, q, dq, ref):
        a_nom = self.nominal_acceleration(q, dq, ref)
        lo, hi = self.bounds(q, dq)
        a = np.clip(a_nom, lo, hi)
        if np.array_equal(a, a_nom):
            return self.nominal(q, dq, ref)
        return self.model.inverse_dynamics(q, dq, a)
