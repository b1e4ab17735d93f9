"""TwoLinkArm.fmu: the plant — true rigid two-link dynamics under zero-order-hold torque."""
import math

import scipy.linalg  # noqa: F401  - loaded before numba does it lazily (host abort at exit)

from fmu_common import ArmguardSlave, arm_and_limits, declare_arm, numba_cache_dir

numba_cache_dir()


class TwoLinkArm(ArmguardSlave):
    description = ("Planar two-link revolute arm (true parameters): integrates the rigid-body "
                   "dynamics with RK4 sub-steps of at most 0.1 ms, torques clipped to the "
                   "actuator limits; reports distance beyond the joint limits (armguard).")

    STATE_EXTRAS = ("_q", "_dq")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        from guard.dynamics import forward_kinematics
        from guard.params import PAPER_ARM
        from guard.reference import make_reference
        declare_arm(self, "true plant")
        # Default start: on the default reference (the paper's) at t = 0.
        (q1, q2), (dq1, dq2), _ = (tuple(float(x) for x in v) for v in make_reference("paper")(0.0))
        for name, start, unit, desc in (("q1_0", q1, "rad", "initial angle of joint 1"),
                                        ("q2_0", q2, "rad", "initial angle of joint 2"),
                                        ("dq1_0", dq1, "rad/s", "initial speed of joint 1"),
                                        ("dq2_0", dq2, "rad/s", "initial speed of joint 2")):
            self.declare("real", name, start, unit, desc)
        self.declare("real", "tau1", 0.0, "N.m", "torque applied to joint 1 (clipped)", "input")
        self.declare("real", "tau2", 0.0, "N.m", "torque applied to joint 2 (clipped)", "input")
        x, y = (float(v) for v in forward_kinematics(PAPER_ARM.l1, PAPER_ARM.l2, q1, q2))
        for name, start, unit, desc in (
                ("q1", q1, "rad", "angle of joint 1"), ("q2", q2, "rad", "angle of joint 2 (relative to link 1)"),
                ("dq1", dq1, "rad/s", "speed of joint 1"), ("dq2", dq2, "rad/s", "speed of joint 2"),
                ("x", x, "m", "end-effector x"), ("y", y, "m", "end-effector y"),
                ("violation", 0.0, "rad", "largest distance beyond a joint limit over the last step (>= 0)")):
            self.declare("real", name, start, unit, desc, "output")
        self._plant = None

    def initialized(self) -> bool:
        return self._plant is not None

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

    def _restore_extras(self, state):
        import numpy as np
        q, dq = state.get("_q"), state.get("_dq")
        if q is None and dq is None:
            return
        for name, v in (("_q", q), ("_dq", dq)):
            if not (isinstance(v, list) and len(v) == 2 and all(
                    isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)):
                raise ValueError(f"{name} = {v!r}: expected two finite numbers")
        if self._plant is None:
            raise ValueError("_q/_dq: the instance is not initialized")
        self._plant.q = np.array(q, float)
        self._plant.dq = np.array(dq, float)
