"""What every baseline shares with the guard: the model, the nominal law, the interface."""
from __future__ import annotations

import math
import time

import numpy as np

from guard.dynamics import TwoLinkArm, posture_grid
from guard.guard import Command, Mode, Reference, State, param_vector, safe_torque, validate_inputs
from guard.layout import P_G1, P_G2
from guard.params import ArmParams, GuardParams, Limits
from guard.backup import backup_torque
from guard.search import computed_torque

__all__ = ["Baseline", "conservative_deceleration", "quiet_solve"]


def quiet_solve(solver, owner=None):
    """``solver.solve()`` with OSQP's C-level "Polishing not needed" line kept off stdout;
    the solve alone is timed into ``owner._solve_us`` [µs] (the decision time).

    OSQP prints it with ``printf`` even when ``verbose=False``; only the file descriptor can
    be silenced. Adaptive ρ is set to a fixed interval by the callers, so that a solve
    depends on its data only, not on timing (the default scales with setup time)."""
    import os
    import sys

    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        t0 = time.perf_counter_ns()
        res = solver.solve(raise_error=False)
        if owner is not None:
            owner._solve_us = (time.perf_counter_ns() - t0) * 1e-3
        return res
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def conservative_deceleration(arm: ArmParams, limits: Limits, n: int = 73) -> np.ndarray:
    """Deceleration [rad/s²] the torque limits provide in every posture, per joint.

    The largest ``a`` such that any joint accelerations with ``|a_j| ≤ a`` are realizable
    at rest: ``Σ_j |M_ij(q2)| a + |G_i| ≤ τ_max,i`` for all ``q2`` (gravity bounded by its
    maximum). Velocity-dependent torques are left out, as kinematic limiters do: at the
    paper's v_max the Coriolis torque alone can exceed τ_2,max, so no speed-independent
    bound would exist. The benchmark shows what this assumption costs.
    """
    m = arm.model_vector()
    tmax = np.array(limits.tau_max)
    grav = np.array([abs(m[P_G1]) + abs(m[P_G2]), abs(m[P_G2])])
    a = np.inf
    for _, M in posture_grid(m, n):
        a = min(a, float(np.min((tmax - grav) / np.abs(M).sum(axis=1))))
    if a <= 0:
        raise ValueError("the torque limits cannot hold the arm against gravity")
    return np.array([a, a])


class Baseline:
    """Base of the baselines: same constructor and ``step`` contract as the guard.

    Subclasses implement :meth:`control` returning the raw torque (and optionally a mode);
    clipping, bad-input handling and the :class:`Command` are done here once.
    """

    name = "baseline"
    #: Baselines are not protected by the guard's out-of-range rejection: only non-finite
    #: inputs are bad input for them, so a method that lets the arm overshoot is seen to.
    reject_out_of_range = False

    def __init__(self, arm: ArmParams, limits: Limits, dt: float, kp: float = 400.0,
                 kv: float | None = None):
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite number > 0, got {dt!r}")
        self.arm = arm
        self.limits = limits
        self.dt = float(dt)
        self.P = param_vector(arm, limits, self.dt, GuardParams(kp=kp, kv=kv))
        self.model = TwoLinkArm(arm)
        self.tau_max = np.array(limits.tau_max)

    def nominal(self, q, dq, ref: Reference) -> np.ndarray:
        """Computed-torque law (eq 4), the same as the guard's [N·m]."""
        if ref.tau_nom is not None:
            return np.asarray(ref.tau_nom, float)
        return np.array(computed_torque(self.P, q[0], q[1], dq[0], dq[1], ref.q[0], ref.q[1],
                                        ref.dq[0], ref.dq[1], ref.ddq[0], ref.ddq[1]))

    def nominal_acceleration(self, q, dq, ref: Reference) -> np.ndarray:
        return self.model.forward_dynamics(q, dq, self.nominal(q, dq, ref))

    def control(self, q, dq, ref: Reference):
        raise NotImplementedError

    def step(self, state: State, ref: Reference) -> Command:
        q = np.asarray(state.q, float)
        dq = np.asarray(state.dq, float)
        bad = validate_inputs(q, dq, self.limits) if self.reject_out_of_range else (
            "" if np.all(np.isfinite(np.concatenate([q, dq]))) else f"non-finite state q={q} dq={dq}")
        if not bad and not np.all(np.isfinite(np.concatenate([ref.q, ref.dq, ref.ddq]))):
            bad = "non-finite reference"
        if bad:
            tau = safe_torque(self.P, q, dq)
            return Command(tau, Mode.BAD_INPUT, 0, tau, bad)
        t0 = time.perf_counter_ns()
        out = self.control(q, dq, ref)
        decide = (time.perf_counter_ns() - t0) * 1e-3
        raw, mode = (out if isinstance(out, tuple) else (out, None))
        raw = np.asarray(raw, float)
        tau = np.clip(raw, -self.tau_max, self.tau_max)
        # Interventions are counted for every method alike from the recorded nominal torque
        # (guard.metrics), not from a mode each method derives in its own timed step; a
        # baseline reports only what it knows: a fallback (mode 2), else mode 0.
        return Command(tau, Mode.NOMINAL if mode is None else mode, 0, raw, "",
                       getattr(self, "_solve_us", decide))

    def warmup(self) -> None:
        """Compile (or load) every numba kernel the method may call, outside the timed steps:
        a first call in the loop would add a one-off ~0.3 s to the per-step maximum."""
        z = np.zeros(2)
        self.model.inverse_dynamics(z, z, z)
        self.model.forward_dynamics(z, z, z)
        backup_torque(self.P, 0.0, 0.0, 0.0, 0.0)
        self.step(State(z, z), Reference(z, z, z))
