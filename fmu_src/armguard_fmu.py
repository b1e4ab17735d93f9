"""ArmGuard.fmu: the interval guard as an FMI 2.0 co-simulation slave (thin adapter)."""
import math

import scipy.linalg  # noqa: F401  - loaded before numba does it lazily (host abort at exit, docs/design.md §10)

from fmu_common import ArmguardSlave, arm_and_limits, declare_arm, numba_cache_dir

numba_cache_dir()


class ArmGuard(ArmguardSlave):
    description = ("Provably safe joint-limit guard for a planar two-link arm: passes the "
                   "nominal computed torque when its stopping path is certified by interval "
                   "analysis, otherwise reschedules the next velocity (armguard).")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        declare_arm(self, "guard model")
        for name, start, unit, desc in (
                ("kp", 400.0, "1/s2", "proportional gain of the computed-torque law"),
                ("kv", 40.0, "1/s", "derivative gain (critically damped: 2*sqrt(kp))"),
                ("eps", 1e-3, "rad/s", "smallest box width of the branch-and-bound"),
                ("margin", 1e-7, "rad", "hard position margin for the prediction error")):
            self.declare("real", name, start, unit, desc)
        self.declare("int", "delay_steps", -1, None,
                     "steps of actuation delay the master adds: 0 Gauss-Seidel (guard before plant), "
                     "1 Jacobi; -1 (default) unknown: every torque is certified for both")
        self.declare("bool", "use_nominal_input", False, None,
                     "1: use inputs tau1_nom, tau2_nom as the nominal torque instead of the built-in law")
        for name, unit, desc in (("q1", "rad", "measured angle of joint 1"), ("q2", "rad", "measured angle of joint 2"),
                                 ("dq1", "rad/s", "measured speed of joint 1"), ("dq2", "rad/s", "measured speed of joint 2"),
                                 ("q1_ref", "rad", "reference angle of joint 1"), ("q2_ref", "rad", "reference angle of joint 2"),
                                 ("dq1_ref", "rad/s", "reference speed of joint 1"), ("dq2_ref", "rad/s", "reference speed of joint 2"),
                                 ("ddq1_ref", "rad/s2", "reference acceleration of joint 1"),
                                 ("ddq2_ref", "rad/s2", "reference acceleration of joint 2"),
                                 ("tau1_nom", "N.m", "external nominal torque of joint 1 (if use_nominal_input)"),
                                 ("tau2_nom", "N.m", "external nominal torque of joint 2 (if use_nominal_input)")):
            self.declare("real", name, 0.0, unit, desc, "input")
        self.declare("real", "tau1", 0.0, "N.m", "torque to hold on joint 1 over the next step", "output")
        self.declare("real", "tau2", 0.0, "N.m", "torque to hold on joint 2 over the next step", "output")
        self.declare("int", "mode", 0, None, "0 nominal passed, 1 rescheduled, 2 fallback, 3 bad input", "output")
        self.declare("int", "boxes", 0, None, "boxes and points certified this step", "output")
        self._guard = None
        self._setup = None

    def _build(self, dt: float):
        from guard import GuardParams, IntervalGuard
        arm, lim = arm_and_limits(self)
        for n in ("kp", "kv", "eps", "margin"):
            v = getattr(self, n)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and (v > 0 or (n == "margin" and v >= 0))):
                raise ValueError(f"parameter {n} = {v!r} must be a finite number > 0")
        if int(self.delay_steps) < -1 or int(self.delay_steps) > 100:
            raise ValueError(f"parameter delay_steps = {self.delay_steps!r} must be in -1..100")
        gp = GuardParams(kp=self.kp, kv=self.kv, eps=self.eps, margin=self.margin,
                         delay_steps=int(self.delay_steps))
        return IntervalGuard(arm, lim, dt, gp)

    def exit_initialization_mode(self):
        # Validate parameters and compile (or load) the kernels here, never in do_step.
        try:
            self._guard = self._build(0.001)
            self._guard.warmup()
        except Exception as e:  # noqa: BLE001
            self.error(f"ArmGuard: bad parameters: {e}")
            raise
        return True

    def _set_safe(self, why):
        self.tau1 = 0.0
        self.tau2 = 0.0
        self.mode = 3
        self.boxes = 0
        self.warn(f"ArmGuard at bad input: {why}; output: zero torque, mode 3")

    def do_step(self, current_time, step_size):
        try:
            import numpy as np
            from guard import Reference, State
            if self._guard is None:
                self._set_safe("not initialized (bad parameters)")
                return True
            if not (isinstance(step_size, float) and math.isfinite(step_size) and step_size > 0):
                self._set_safe(f"communication step {step_size!r}")
                return True
            if abs(step_size - self._guard.dt) > 1e-12 * max(1.0, step_size):
                self._guard = self._build(step_size)
            ref = Reference(np.array([self.q1_ref, self.q2_ref]), np.array([self.dq1_ref, self.dq2_ref]),
                            np.array([self.ddq1_ref, self.ddq2_ref]),
                            tau_nom=np.array([self.tau1_nom, self.tau2_nom]) if self.use_nominal_input else None)
            cmd = self._guard.step(State(np.array([self.q1, self.q2]), np.array([self.dq1, self.dq2])), ref)
            self.tau1, self.tau2 = float(cmd.tau[0]), float(cmd.tau[1])
            self.mode = int(cmd.mode)
            self.boxes = int(cmd.boxes)
            if cmd.mode == 3:
                self.warn(f"ArmGuard at t={current_time:.6g}: bad input: {cmd.note}; safe output (mode 3)")
        except Exception as e:  # noqa: BLE001 - never let an exception reach the host
            self._set_safe(f"internal error {type(e).__name__}: {e}")
        return True

    def reset(self):
        if self._guard is not None:
            self._guard.reset()

    # FMU state = variables + what the guard remembers between steps (torques a delaying
    # master has not applied yet, its last outputs, the master ordering identified so far).
    def _get_fmu_state(self):
        st = super()._get_fmu_state()
        st["_memory"] = self._guard.memory() if self._guard else None
        return st

    def _set_fmu_state(self, state):
        mem = state.pop("_memory", None)
        super()._set_fmu_state(state)
        if self._guard is not None and mem is not None:
            self._guard.restore(mem)
