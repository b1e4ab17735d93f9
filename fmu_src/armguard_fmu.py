"""ArmGuard.fmu: the interval guard as an FMI 2.0 co-simulation slave (thin adapter; its
contract is docs/design.md §9)."""
import math

import scipy.linalg  # noqa: F401  - loaded before numba does it lazily (host abort at exit, docs/design.md §10)

from fmu_common import ArmguardSlave, arm_and_limits, declare_arm, guard_params, guard_variables, numba_cache_dir

numba_cache_dir()

from guard.guard import CERTIFICATES  # noqa: E402

#: Communication steps [s] the guard is also built for at initialization (the ones the
#: benchmarks and most hosts use).
PREBUILT_STEPS = (1e-3, 2e-3, 5e-3, 1e-2, 2e-2)

_INPUTS = (("q1", "rad", "measured angle of joint 1"), ("q2", "rad", "measured angle of joint 2"),
           ("dq1", "rad/s", "measured speed of joint 1"), ("dq2", "rad/s", "measured speed of joint 2"),
           ("q1_ref", "rad", "reference angle of joint 1"), ("q2_ref", "rad", "reference angle of joint 2"),
           ("dq1_ref", "rad/s", "reference speed of joint 1"), ("dq2_ref", "rad/s", "reference speed of joint 2"),
           ("ddq1_ref", "rad/s2", "reference acceleration of joint 1"),
           ("ddq2_ref", "rad/s2", "reference acceleration of joint 2"),
           ("tau1_nom", "N.m", "external nominal torque of joint 1 (if use_nominal_input)"),
           ("tau2_nom", "N.m", "external nominal torque of joint 2 (if use_nominal_input)"))


class ArmGuard(ArmguardSlave):
    description = ("Provably safe joint-limit guard for a planar two-link arm: passes the "
                   "nominal computed torque when its stopping path is certified by interval "
                   "analysis, otherwise reschedules the next velocity (armguard).")
    STATE_EXTRAS = ("_memory",)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        declare_arm(self, "guard model")
        for kind, name, start, unit, desc in guard_variables():
            self.declare(kind, name, start, unit, desc)
        self.declare("real", "dt", self.default_experiment.step_size, "s",
                     "communication step the guard is built for at initialization (set it to "
                     "the host's step; the guard for 1, 2, 5, 10 and 20 ms is built there "
                     "too); a host stepping by any other size makes the guard rebuild its "
                     "parameter vector at the first such step (no compilation, no posture "
                     "scan: ~0.3 ms for the exact model, 7-25 ms with declared uncertainty), "
                     "kept for later steps of that size")
        self.declare("bool", "use_nominal_input", False, None,
                     "1: use inputs tau1_nom, tau2_nom as the nominal torque instead of the built-in law")
        for name, unit, desc in _INPUTS:
            self.declare("real", name, 0.0, unit, desc, "input")
        self.declare("real", "tau1", 0.0, "N.m", "torque to hold on joint 1 over the next step", "output")
        self.declare("real", "tau2", 0.0, "N.m", "torque to hold on joint 2 over the next step", "output")
        self.declare("int", "mode", 0, None, "0 nominal passed, 1 rescheduled, 2 fallback, 3 bad input, 4 recovering", "output")
        self.declare("int", "boxes", 0, None, "boxes and points certified this step", "output")
        self.declare("int", "certificate", -1, None,
                     "what the certificates rest on: 0 the exact model (proven), 1 a tube over "
                     "the declared uncertainty (proven), 2 the worst-case rollout (declared "
                     "uncertainty too large for a tube: not proven), -1 not initialized",
                     "output")
        self._guard = None
        self._built = {}   # step size [s] -> guard built for it (a host may alternate)
        self._last_mode = 0

    def initialized(self) -> bool:
        return self._guard is not None

    def _build(self, dt: float):
        from guard import IntervalGuard
        arm, lim = arm_and_limits(self)
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"parameter dt = {dt!r} must be a finite number > 0")
        return IntervalGuard(arm, lim, float(dt), guard_params(self))

    def exit_initialization_mode(self):
        # Validate parameters and compile (or load) the kernels here, never in do_step.
        try:
            self._guard = self._build(self.dt)
            self._guard.warmup()
            self._built = {self._guard.dt: self._guard}
            # A host that ignores the dt parameter (most pass their own step and leave
            # parameters at their defaults) would otherwise meet the rebuild in its first
            # do_step: 0.4-0.75 ms at 2-20 ms against a 1 ms default
            for h in PREBUILT_STEPS:
                if abs(h - self._guard.dt) > 1e-12 * h:
                    try:
                        self._built[h] = self._build(h)
                    except Exception:  # noqa: BLE001 - only the parameter dt must build
                        pass
            self.certificate = CERTIFICATES.index(self._guard.certificate)
            if self._guard.certificate == "worst-case rollout":
                self.warn(self._guard.unproven_message())
        except Exception as e:  # noqa: BLE001
            self._guard = None
            self.error(f"ArmGuard: bad parameters: {e}")
            raise
        return True

    def _set_safe(self, why):
        self.tau1 = 0.0
        self.tau2 = 0.0
        self.mode = 3
        self.boxes = 0
        self.warn(f"ArmGuard at bad input: {why}; output: zero torque, mode 3")

    def _rebuild(self, step_size):
        """The host steps by another size than the guard's: the guard for that size (built
        at the first such step, kernels already compiled, the posture scan cached), keeping
        what the guard remembers."""
        mem = self._guard.memory()
        g = next((b for h, b in self._built.items()
                  if abs(h - step_size) <= 1e-12 * max(1.0, step_size)), None)
        if g is None:
            g = self._build(step_size)
            if len(self._built) < 16:
                self._built[step_size] = g
            self.log(f"ArmGuard: communication step {step_size:g} s differs from parameter "
                     f"dt = {self.dt:g} s; guard built for it (set dt to the host's step to "
                     "build it at initialization)")
        g.restore(mem)
        if g.certificate == "worst-case rollout" and self._guard.certificate != g.certificate:
            self.warn(g.unproven_message())
        self._guard = g
        self.certificate = CERTIFICATES.index(g.certificate)

    def do_step(self, current_time, step_size):
        try:
            if self._guard is None:
                self._set_safe("not initialized (bad parameters)")
                return True
            if step_size != self._guard.dt:   # the common case is exact equality: one test
                if not (isinstance(step_size, float) and math.isfinite(step_size)
                        and step_size > 0):
                    self._set_safe(f"communication step {step_size!r}")
                    return True
                if abs(step_size - self._guard.dt) > 1e-12 * max(1.0, step_size):
                    try:
                        self._rebuild(step_size)
                    except ValueError as e:
                        # require_proof at a step with no tube, or a guard that does not build
                        self._set_safe(f"communication step {step_size:g} s: {e}")
                        return True
            tn = (self.tau1_nom, self.tau2_nom) if self.use_nominal_input else None
            # one compiled call for a step with nothing to classify (guard.step_inputs);
            # float(): an int here would be a numba signature of its own (a compile)
            t1, t2, mode, boxes, _, _, _, note = self._guard.step_inputs(
                float(self.q1), float(self.q2), float(self.dq1), float(self.dq2),
                float(self.q1_ref), float(self.q2_ref), float(self.dq1_ref),
                float(self.dq2_ref), float(self.ddq1_ref), float(self.ddq2_ref), tn)
            self.tau1, self.tau2, self.mode, self.boxes = t1, t2, mode, boxes
            if mode == 3:
                self.warn(f"ArmGuard at t={current_time:.6g}: bad input: {note}; safe output (mode 3)")
            elif mode == 4 and self._last_mode != 4:
                # once per recovery, not every step of it
                self.warn(f"ArmGuard at t={current_time:.6g}: {note}; recovering (mode 4)")
            self._last_mode = mode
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

    def _restore_extras(self, state):
        mem = state.get("_memory")
        if mem is not None and self._guard is None:
            raise ValueError("_memory: the instance is not initialized")
        if mem is not None:
            self._guard.restore(mem)
