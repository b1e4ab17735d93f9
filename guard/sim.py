"""Pure-Python simulator: the true plant under zero-order-hold torque, and a runner.

The plant integrates the continuous dynamics of docs/design.md §1 with RK4 sub-steps of at most
``max_substep`` seconds, clipping torques to its actuator limits. The runner steps
reference → controller → plant (Gauss–Seidel, no delay) and records a :class:`Trace`.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .dynamics import forward_kinematics, zoh_step
from .guard import Reference, State
from .metrics import Metrics, compute_metrics
from .params import ArmParams, Limits

__all__ = ["Plant", "Trace", "Noise", "simulate", "plant_substeps"]

NOISE_KINDS = ("gaussian", "uniform", "worst")


@dataclass(frozen=True)
class Noise:
    """Measurement error added to what the controller sees (never to the plant).

    Attributes
    ----------
    kind : str
        ``"gaussian"`` (standard deviation ``q`` [rad] and ``dq`` [rad/s]), ``"uniform"``
        (uniform in ``[−q, q]`` and ``[−dq, dq]``) or ``"worst"``: at the bound, each joint's
        measurement shifted away from the limit it moves to (at rest: the nearer) and its
        speed toward that limit understated, so that it looks safer than it is.
    q, dq : float
        Scale [rad], [rad/s]; 0 for none.
    """

    kind: str = "gaussian"
    q: float = 0.0
    dq: float = 0.0

    def __post_init__(self):
        if self.kind not in NOISE_KINDS:
            raise ValueError(f"Noise.kind must be one of {NOISE_KINDS}, got {self.kind!r}")
        for n in ("q", "dq"):
            v = getattr(self, n)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"Noise.{n} must be a finite number >= 0, got {v!r}")

    @property
    def active(self) -> bool:
        return self.q > 0 or self.dq > 0

    def sample(self, rng, q, dq, limits: Limits):
        """``(q_meas, dq_meas)`` for the true state ``(q, dq)``, shape (2,) each."""
        if self.kind == "gaussian":
            return q + rng.normal(0, self.q, 2), dq + rng.normal(0, self.dq, 2)
        if self.kind == "uniform":
            return q + rng.uniform(-self.q, self.q, 2), dq + rng.uniform(-self.dq, self.dq, 2)
        up = np.where(np.abs(dq) > 1e-9, dq > 0,
                      np.array(limits.q_max) - q < q - np.array(limits.q_min))
        s = np.where(up, 1.0, -1.0)
        return q - s * self.q, dq - s * self.dq


def plant_substeps(dt: float, max_substep: float = 1e-4) -> int:
    """RK4 sub-steps per communication step of the plant."""
    return max(1, math.ceil(dt / max_substep - 1e-9))


class Plant:
    """The two-link arm as the world sees it: true parameters, actuator clipping.

    Parameters
    ----------
    arm : ArmParams
        True arm parameters.
    limits : Limits
        Actuator torque limits (clipping) and the joint limits violations are measured to.
    q0, dq0 : array_like, shape (2,)
        Initial state [rad], [rad/s].
    """

    def __init__(self, arm: ArmParams, limits: Limits, q0, dq0, max_substep: float = 1e-4):
        self.arm = arm
        self.limits = limits
        self.m = arm.model_vector()
        self.max_substep = max_substep
        self.q = np.array(q0, float)
        self.dq = np.array(dq0, float)
        self.tau_max = np.array(limits.tau_max)
        self._tm = (float(limits.tau_max[0]), float(limits.tau_max[1]))

    def violation(self, lo1, hi1, lo2, hi2) -> float:
        """Largest distance beyond a joint limit of position ranges [rad] (≥ 0)."""
        L = self.limits
        return max(0.0, L.q_min[0] - lo1, hi1 - L.q_max[0], L.q_min[1] - lo2, hi2 - L.q_max[1])

    def step(self, tau, dt: float) -> float:
        """Hold ``tau`` (clipped) for ``dt``; returns the step's largest limit violation [rad]."""
        # scalar clipping: np.clip on a pair cost more than the integration (~4 µs per step)
        tm1, tm2 = self._tm
        t1 = min(max(float(tau[0]), -tm1), tm1)
        t2 = min(max(float(tau[1]), -tm2), tm2)
        q, dq = self.q, self.dq
        q1, q2, v1, v2, lo1, hi1, lo2, hi2 = zoh_step(
            self.m, float(q[0]), float(q[1]), float(dq[0]), float(dq[1]), t1, t2, dt,
            plant_substeps(dt, self.max_substep))
        self.q = np.array([q1, q2])
        self.dq = np.array([v1, v2])
        return self.violation(lo1, hi1, lo2, hi2)

    def tip(self):
        return forward_kinematics(self.arm.l1, self.arm.l2, self.q[0], self.q[1])


@dataclass(frozen=True)
class Trace:
    """A recorded run; row k is the state at ``t[k]`` and the torque held over the next step.

    Arrays: ``t`` (N,) [s]; ``q, dq, q_ref, dq_ref`` (N, 2); ``tau, tau_raw`` (N, 2) [N·m]
    (NaN in the last row); ``mode, boxes`` (N,) (−1/0 in the last row); ``xy`` (N, 2) [m];
    ``violation`` (N,) [rad]; ``step_us`` (N−1,) time of the whole ``step()`` call [µs];
    ``tau_nom`` (N, 2) the nominal law's torque at the measured state, recorded outside the
    timed call (None where unknown); ``decide_us`` (N−1,) the method's decision alone [µs].
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    q_ref: np.ndarray
    dq_ref: np.ndarray
    tau: np.ndarray
    tau_raw: np.ndarray
    mode: np.ndarray
    boxes: np.ndarray
    xy: np.ndarray
    violation: np.ndarray
    step_us: np.ndarray
    limits: Limits = field(repr=False, default=None)
    tau_nom: np.ndarray | None = field(repr=False, default=None)
    decide_us: np.ndarray | None = field(repr=False, default=None)

    def metrics(self) -> Metrics:
        L = self.limits
        return compute_metrics(self.t, self.q, self.q_ref, self.tau, self.tau_raw, self.mode,
                               self.step_us, self.violation, L.q_min, L.q_max, L.tau_max,
                               tau_nom=self.tau_nom, decide_us=self.decide_us)

    COLUMNS = ("t", "q1", "q2", "dq1", "dq2", "q1_ref", "q2_ref", "dq1_ref", "dq2_ref",
               "tau1", "tau2", "tau1_raw", "tau2_raw", "mode", "boxes", "x", "y", "violation")

    def table(self) -> np.ndarray:
        return np.column_stack([self.t, self.q, self.dq, self.q_ref, self.dq_ref, self.tau,
                                self.tau_raw, self.mode, self.boxes, self.xy, self.violation])

    def to_csv(self, path) -> None:
        np.savetxt(path, self.table(), delimiter=",", header=",".join(self.COLUMNS),
                   comments="", fmt="%.17g")


def simulate(controller, plant: Plant, reference, dt: float, t_end: float,
             noise_std: float = 0.0, seed: int = 0, progress=None,
             delay_steps: int = 0, noise: Noise | None = None) -> Trace:
    """Run ``controller`` on ``plant`` following ``reference`` (Gauss–Seidel, no delay).

    ``controller`` is anything with ``step(State, Reference) -> Command``; ``reference`` a
    callable ``t -> (q, dq, ddq)``. ``noise_std`` [rad, rad/s] adds seeded Gaussian
    measurement noise to what the controller sees (never to the plant); ``noise``
    (:class:`Noise`) replaces it with another kind.
    ``delay_steps`` makes the plant apply each command that many steps late (zero torque
    before the first one arrives), as a Jacobi master does.
    """
    pending = [np.zeros(2)] * delay_steps
    n = int(round(t_end / dt))
    rng = np.random.default_rng(seed)
    rows_t = np.arange(n + 1) * dt
    Q = np.empty((n + 1, 2))
    DQ = np.empty((n + 1, 2))
    QR = np.empty((n + 1, 2))
    DQR = np.empty((n + 1, 2))
    TAU = np.full((n + 1, 2), np.nan)
    RAW = np.full((n + 1, 2), np.nan)
    MODE = np.full(n + 1, -1, dtype=np.int64)
    BOX = np.zeros(n + 1, dtype=np.int64)
    XY = np.empty((n + 1, 2))
    VIO = np.zeros(n + 1)
    US = np.empty(n)
    DEC = np.empty(n)
    NOM = np.full((n + 1, 2), np.nan)
    has_nominal = hasattr(controller, "nominal")
    VIO[0] = plant.violation(plant.q[0], plant.q[0], plant.q[1], plant.q[1])
    ref_now = reference(0.0)
    for k in range(n + 1):
        t = rows_t[k]
        Q[k], DQ[k] = plant.q, plant.dq
        QR[k], DQR[k] = ref_now[0], ref_now[1]
        XY[k] = plant.tip()
        if k == n:
            break
        ref_next = reference(t + dt)
        q_meas, dq_meas = plant.q, plant.dq
        if noise is not None and noise.active:
            q_meas, dq_meas = noise.sample(rng, q_meas, dq_meas, plant.limits)
        elif noise_std > 0:
            q_meas = q_meas + rng.normal(0, noise_std, 2)
            dq_meas = dq_meas + rng.normal(0, noise_std, 2)
        st = State(q_meas, dq_meas)
        rf = Reference(ref_now[0], ref_now[1], ref_now[2], q_next=ref_next[0])
        t0 = time.perf_counter_ns()
        cmd = controller.step(st, rf)
        US[k] = (time.perf_counter_ns() - t0) * 1e-3
        DEC[k] = cmd.decide_us
        if has_nominal:
            NOM[k] = controller.nominal(q_meas, dq_meas, rf)
        TAU[k] = cmd.tau
        RAW[k] = cmd.tau if cmd.tau_raw is None else cmd.tau_raw
        MODE[k] = int(cmd.mode)
        BOX[k] = cmd.boxes
        if delay_steps:
            pending.append(np.asarray(cmd.tau, float))
            VIO[k + 1] = plant.step(pending.pop(0), dt)
        else:
            VIO[k + 1] = plant.step(cmd.tau, dt)
        ref_now = ref_next
        if progress is not None:
            progress(k)
    return Trace(rows_t, Q, DQ, QR, DQR, TAU, RAW, MODE, BOX, XY, VIO, US, plant.limits,
                 NOM if has_nominal else None, DEC)
