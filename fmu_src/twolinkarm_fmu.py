"""TwoLinkArm.fmu: the plant — true rigid two-link dynamics under zero-order-hold torque."""
import math

import scipy.linalg  # noqa: F401  - loaded before numba does it lazily (host abort at exit)

from fmu_common import ArmguardSlave, arm_and_limits, declare_arm, numba_cache_dir

numba_cache_dir()


class TwoLinkArm(ArmguardSlave):
    description = ("Planar two-link revolute arm (true parameters): integrates the rigid-body "
                   "dynamics with RK4 sub-steps of at most 0.1 ms, torques clipped to the "
                   "actuator limits; reports distance beyond the joint limits (armguard).")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        declare_arm(self, "true plant")
        for name, start, unit, desc in (("q1_0", -0.5, "rad", "initial angle of joint 1"),
                                        ("q2_0", 0.4, "rad", "initial angle of joint 2"),
                                        ("dq1_0", 2.0, "rad/s", "initial speed of joint 1"),
                                        ("dq2_0", 1.4, "rad/s", "initial speed of joint 2")):
            self.declare("real", name, start, unit, desc)
        self.declare("real", "tau1", 0.0, "N.m", "torque applied to joint 1 (clipped)", "input")
        self.declare("real", "tau2", 0.0, "N.m", "torque applied to joint 2 (clipped)", "input")
        l1, l2 = 0.1605, 0.175
        q1, q2 = -0.5, 0.4
        for name, start, unit, desc in (
                ("q1", q1, "rad", "angle of joint 1"), ("q2", q2, "rad", "angle of joint 2 (relative to link 1)"),
                ("dq1", 2.0, "rad/s", "speed of joint 1"), ("dq2", 1.4, "rad/s", "speed of joint 2"),
                ("x", l1 * math.cos(q1) + l2 * math.cos(q1 + q2), "m", "end-effector x"),
                ("y", l1 * math.sin(q1) + l2 * math.sin(q1 + q2), "m", "end-effector y"),
                ("violation", 0.0, "rad", "largest distance beyond a joint limit over the last step (>= 0)")):
            self.declare("real", name, start, unit, desc, "output")
        self._plant = None

    def _publish(self, vio=0.0):
        p = self._plant
        self.q1, self.q2 = float(p.q[0]), float(p.q[1])
        self.dq1, self.dq2 = float(p.dq[0]), float(p.dq[1])
        self.x, self.y = (float(v) for v in p.tip())
        self.violation = float(vio)

    def exit_initialization_mode(self):
        from guard.sim import Plant
        try:
            arm, lim = arm_and_limits(self)
            for n in ("q1_0", "q2_0", "dq1_0", "dq2_0"):
                if not math.isfinite(getattr(self, n)):
                    raise ValueError(f"parameter {n} is not finite")
            self._plant = Plant(arm, lim, (self.q1_0, self.q2_0), (self.dq1_0, self.dq2_0))
            self._plant.step((0.0, 0.0), 1e-4)  # compile / load the integrator now
            self._plant = Plant(arm, lim, (self.q1_0, self.q2_0), (self.dq1_0, self.dq2_0))
            self._publish(self._plant.violation(self.q1_0, self.q1_0, self.q2_0, self.q2_0))
        except Exception as e:  # noqa: BLE001
            self.error(f"TwoLinkArm: bad parameters: {e}")
            raise
        return True

    def do_step(self, current_time, step_size):
        try:
            if self._plant is None:
                self.warn("TwoLinkArm not initialized; step ignored")
                return True
            t1, t2 = self.tau1, self.tau2
            if not (math.isfinite(t1) and math.isfinite(t2)):
                self.warn(f"TwoLinkArm at t={current_time:.6g}: non-finite torque ({t1}, {t2}); applying zero")
                t1 = t2 = 0.0
            if not (math.isfinite(step_size) and step_size > 0):
                self.warn(f"TwoLinkArm: bad communication step {step_size!r}; step ignored")
                return True
            self._publish(self._plant.step((t1, t2), step_size))
        except Exception as e:  # noqa: BLE001
            self.error(f"TwoLinkArm: {type(e).__name__}: {e}")
        return True

    # FMU state = variables + the integrator's state (the outputs are rounded copies of it).
    def _get_fmu_state(self):
        st = super()._get_fmu_state()
        if self._plant is not None:
            st["_q"] = [float(v) for v in self._plant.q]
            st["_dq"] = [float(v) for v in self._plant.dq]
        return st

    def _set_fmu_state(self, state):
        import numpy as np
        q, dq = state.pop("_q", None), state.pop("_dq", None)
        super()._set_fmu_state(state)
        if self._plant is not None and q is not None:
            self._plant.q = np.array(q)
            self._plant.dq = np.array(dq)
