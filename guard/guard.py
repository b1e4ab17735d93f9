"""The interval-analysis guard: ``IntervalGuard.step(state, reference) -> Command``."""
from __future__ import annotations

import enum
import functools
import math
import time
import warnings
from dataclasses import dataclass

import numpy as np

from . import layout as L
from .dynamics import coarse_error, forward, posture_grid, zoh_step
from .params import ArmParams, GuardParams, Limits
from .backup import backup_torque, recovered, recovery_torque
from .robust import fill_robust, model_deviation
from .tube import no_tube_reason
from .search import (MODE_FALLBACK, checked_step, computed_torque, fill_ref, guard_step,
                     inputs_ok, recovery_step)

#: Said when the declared uncertainty admits no tube (docs/design.md §11).
UNPROVEN = ("the declared uncertainty admits no tube at this dt (guard.tube): the guard runs on "
            "the worst-case rollout, whose safety is not proven and which has violated limits "
            "on randomized scenarios; declare a smaller box or noise, or a shorter dt")

#: What a certificate can rest on, in the order of the FMU's ``certificate`` output
#: (:attr:`IntervalGuard.certificate`): proven on the exact model, proven over the declared
#: uncertainty, not proven.
CERTIFICATES = ("exact", "tube", "worst-case rollout")

__all__ = ["CERTIFICATES", "Mode", "State", "Reference", "Command", "IntervalGuard", "default_margins",
           "max_acceleration", "validate_inputs", "classify_inputs", "safe_torque", "fill_reference"]


class Mode(enum.IntEnum):
    """What the guard did in a step (the FMU's ``mode`` output)."""

    NOMINAL = 0      #: nominal torque passed unchanged
    RESCHEDULED = 1  #: next velocity rescheduled (search or certified ray)
    FALLBACK = 2     #: no certified action: maximum braking
    BAD_INPUT = 3    #: inputs not finite or physically impossible: defined safe output
    RECOVERING = 4   #: measured beyond a limit (or v_max): driven back inside, uncertified


@dataclass(frozen=True)
class State:
    """Measured joint state: ``q`` [rad], ``dq`` [rad/s], shape (2,) each."""

    q: np.ndarray
    dq: np.ndarray


@dataclass(frozen=True)
class Reference:
    """Desired motion at time t: ``q`` [rad], ``dq`` [rad/s], ``ddq`` [rad/s²], shape (2,).

    ``q_next`` [rad] is the reference one step later (eq 30); ``None`` extrapolates it.
    ``tau_nom`` [N·m] replaces the guard's own computed-torque law when given.
    """

    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    q_next: np.ndarray | None = None
    tau_nom: np.ndarray | None = None


@dataclass(frozen=True)
class Command:
    """Torque to hold over the next step and how it was obtained.

    Attributes
    ----------
    tau : ndarray, shape (2,)
        Torque to apply [N·m], within the limits.
    mode : Mode
        See :class:`Mode`.
    boxes : int
        Boxes (and points) certified this step.
    tau_raw : ndarray, shape (2,)
        What the method asked for before clipping to the limits [N·m].
    note : str
        Why the input was rejected (mode 3), else empty.
    decide_us : float
        Time of the method's own decision [µs]: the compiled guard kernel, or a baseline's
        solver or law, without the shared input checks and record keeping (NaN if not timed).
    """

    tau: np.ndarray
    mode: int = Mode.NOMINAL
    boxes: int = 0
    tau_raw: np.ndarray | None = None
    note: str = ""
    decide_us: float = float("nan")


@functools.lru_cache(maxsize=64)
def max_acceleration(arm: ArmParams, limits: Limits, n: int = 73) -> float:
    """Largest joint acceleration [rad/s²] the torque limits allow, over q2 and |q̇| ≤ v_max.

    Sampled at ``n`` postures, then ×1.1: M⁻¹ varies slowly with q2 (within a few per cent
    between neighbouring samples of 5°), so the factor covers what sampling misses. Cached
    per arm and limits (it does not depend on δt): a host changing its step rebuilds the
    parameter vector without redoing it."""
    m = arm.model_vector()
    tmax = np.array(limits.tau_max)
    vmax = np.array(limits.v_max)
    best = 0.0
    for q2, M in posture_grid(m, n):
        Mi = np.abs(np.linalg.inv(M))
        cor = m[L.P_B] * abs(math.sin(q2)) * np.array([3 * vmax[0] * vmax[1] + vmax[1] ** 2, vmax[0] ** 2])
        grav = np.array([abs(m[L.P_G1]) + abs(m[L.P_G2]), abs(m[L.P_G2])])
        best = max(best, float(np.max(Mi @ (tmax + cor + grav))))
    return 1.1 * best


def default_margins(arm: ArmParams, limits: Limits, dt: float) -> tuple[float, float]:
    """Default ``(margin, stop_margin)`` [rad].

    ``margin`` covers the guard's own prediction error (RK4 on its model versus the
    plant's integration); ``stop_margin = a_max δt²/32`` absorbs stopping paths faster than
    one step, which a held torque cannot follow exactly (docs/design.md §3).
    """
    a_max = max_acceleration(arm, limits)
    return 1e-7, a_max * dt * dt / 32.0


#: A measured position this far beyond a limit [rad], or a speed this far (relative) beyond
#: v_max, is rejected as bad input by the baselines (mode 3); closer, it is taken as sensor
#: noise and clamped. The interval guard recovers instead (:func:`classify_inputs`).
POSITION_TOLERANCE = 1e-3
SPEED_TOLERANCE = 0.01
#: Beyond these the interval guard calls a measurement physically impossible (mode 3): a
#: position this far beyond a limit [rad], a speed this many times v_max.
IMPOSSIBLE_POSITION = 1.0
IMPOSSIBLE_SPEED = 3.0


def validate_inputs(q, dq, limits: Limits, tol: float = POSITION_TOLERANCE) -> str:
    """Empty string when the measured state is usable, else the reason."""
    vals = [*q, *dq]
    if not all(math.isfinite(v) for v in vals):
        return f"non-finite state q={list(q)} dq={list(dq)}"
    for i in range(2):
        if not (limits.q_min[i] - tol <= q[i] <= limits.q_max[i] + tol):
            return f"q{i + 1}={q[i]:.6g} rad beyond [{limits.q_min[i]:.6g}, {limits.q_max[i]:.6g}]"
        if abs(dq[i]) > limits.v_max[i] * (1 + SPEED_TOLERANCE):
            return f"dq{i + 1}={dq[i]:.6g} rad/s beyond ±{limits.v_max[i]:.6g}"
    return ""


def classify_inputs(q, dq, limits: Limits, noise_q: float = 0.0,
                    noise_dq: float = 0.0) -> tuple[str, str]:
    """``(kind, reason)`` of a measured state for the interval guard: ``"ok"``; ``"recover"``
    (mode 4) when a position is beyond a limit by more than the noise bound, so the true
    arm is outside, or a speed beyond ``v_max`` by more than its noise bound (and a 1 %
    tolerance: a certified true state may be measured that fast); ``"bad"`` (mode 3) when a
    value is not finite or physically impossible (:data:`IMPOSSIBLE_POSITION`,
    :data:`IMPOSSIBLE_SPEED`)."""
    vals = [*q, *dq]
    if not all(math.isfinite(v) for v in vals):
        return "bad", f"non-finite state q={list(q)} dq={list(dq)}"
    kind, why = "ok", ""
    for i in range(2):
        over = max(limits.q_min[i] - q[i], q[i] - limits.q_max[i])
        if over > IMPOSSIBLE_POSITION:
            return "bad", (f"q{i + 1}={q[i]:.6g} rad impossibly far beyond "
                           f"[{limits.q_min[i]:.6g}, {limits.q_max[i]:.6g}]")
        if abs(dq[i]) > IMPOSSIBLE_SPEED * limits.v_max[i]:
            return "bad", f"dq{i + 1}={dq[i]:.6g} rad/s impossibly beyond ±{limits.v_max[i]:.6g}"
        if over > noise_q and kind == "ok":
            kind, why = "recover", (f"q{i + 1}={q[i]:.6g} rad beyond "
                                    f"[{limits.q_min[i]:.6g}, {limits.q_max[i]:.6g}]")
        if abs(dq[i]) > limits.v_max[i] * (1 + SPEED_TOLERANCE) + noise_dq and kind == "ok":
            kind, why = "recover", f"dq{i + 1}={dq[i]:.6g} rad/s beyond ±{limits.v_max[i]:.6g}"
    return kind, why


def fill_reference(r, q1, q2, dq1, dq2, ddq1, ddq2, dt, qn1=None, qn2=None) -> None:
    """Write a reference into the kernels' vector ``r`` (:data:`guard.layout.REF_FIELDS`);
    without ``qn`` the position one step on is extrapolated with the acceleration
    (:func:`guard.search.fill_ref`, the kernels' own)."""
    fill_ref(r, float(q1), float(q2), float(dq1), float(dq2), float(ddq1), float(ddq2), float(dt))
    if qn1 is not None:
        r[L.R_QN1], r[L.R_QN2] = qn1, qn2


def safe_torque(P, q, dq) -> np.ndarray:
    """The defined output of mode 3 [N·m]: the backup plan's braking (each joint as hard as
    the coupled torque limits allow, :func:`guard.backup.backup_torque`) when the state is
    finite (speeds clipped to ±1e3 rad/s first), zero torque when it is not."""
    if not all(math.isfinite(v) for v in (*q, *dq)):
        return np.zeros(2)
    return np.array(backup_torque(P, float(q[0]), float(q[1]),
                                  float(np.clip(dq[0], -1e3, 1e3)), float(np.clip(dq[1], -1e3, 1e3))))


def param_vector(arm: ArmParams, limits: Limits, dt: float,
                 params: GuardParams | None = None, tube_cells: bool = True) -> np.ndarray:
    """The numba kernels' parameter vector (layout in :mod:`guard.layout`).

    Every tuning field comes from ``params`` (the :class:`GuardParams` defaults when
    ``None``); margins left ``None`` there follow :func:`default_margins`. Baselines build
    theirs here too, so all methods share one model and one nominal law. ``tube_cells``
    False skips the tube's bounds per cell of joint 2's range (:func:`guard.tube.fill_tube`;
    ~80 % of a robust build): for a caller that reads only the worst-case rollout's fields,
    which do not depend on them (the scenario generator's start check).
    """
    params = params or GuardParams()
    m_hard, m_stop = default_margins(arm, limits, dt)
    margin = m_hard if params.margin is None else params.margin
    P = np.zeros(L.P_SIZE)
    P[L.P_A], P[L.P_B], P[L.P_D], P[L.P_G1], P[L.P_G2] = arm.model_vector()
    P[L.P_QMIN1], P[L.P_QMIN2] = limits.q_min
    P[L.P_QMAX1], P[L.P_QMAX2] = limits.q_max
    P[L.P_VMAX1], P[L.P_VMAX2] = limits.v_max
    P[L.P_TMAX1], P[L.P_TMAX2] = limits.tau_max
    P[L.P_DT] = dt
    P[L.P_MHARD] = margin
    P[L.P_MSTOP] = m_stop if params.stop_margin is None else params.stop_margin
    P[L.P_NSUB] = max(2, math.ceil(dt / 2.5e-4 - 1e-9))
    P[L.P_KP] = params.kp
    P[L.P_KV] = params.kv_eff
    P[L.P_EPS] = params.eps
    P[L.P_BUDGET] = params.max_boxes
    P[L.P_DEPTH] = params.max_cell_depth
    P[L.P_OBJ] = 0.0 if params.objective == "nominal" else 1.0
    P[L.P_REFINE] = params.refine_iters
    nsub = P[L.P_NSUB]
    # Positions are checked on the integration grid: between two grid points a joint can
    # turn around and go further by at most a_max h²/8 (docs/design.md §4.3).
    h = dt / nsub
    a_max = max_acceleration(arm, limits)
    P[L.P_MGRID] = margin + a_max * h * h / 8.0
    P[L.P_AMAX] = a_max
    # |M⁻¹| over every posture, bounded in closed form: det M = a d − d² − b² cos² q2 is
    # least at cos² = 1, the numerators d, |d + b cos|, a + 2 b cos largest at |cos| = 1
    a, b, d = P[L.P_A], abs(P[L.P_B]), P[L.P_D]
    det = a * d - d * d - b * b
    if not det > 0:
        raise ValueError("the arm's inertia matrix is singular at some posture")
    P[L.P_MI11], P[L.P_MI12], P[L.P_MI22] = (x / det * (1 + 1e-12) for x in (d, d + b, a + 2 * b))
    P[L.P_NCOARSE] = rollout_substeps(P)
    # The backup plan's positions are bounded for this same grid's margin (a coarser check
    # grid broke the tail argument, docs/design.md §10); it integrates on P_NCOARSE.
    P[L.P_CBRAKE] = 0.25
    P[L.P_VREST] = 1e-6
    P[L.P_HSTEPS] = min(20000, math.ceil(10.0 / dt))
    P[L.P_LSITER] = 5
    P[L.P_PLANCAP] = params.max_plan_steps
    P[L.P_ROLLOUT] = 1.0
    P[L.P_MSLACK] = 1e-8
    fill_robust(P, arm, params, tube_cells)
    return P


#: What the rollout's coarse sub-steps may be off the fine grid's [rad]: a position error
#: plus a speed error over one second of plan, within a tenth of P_MSLACK (a plan re-made
#: from the state the plant reached must still pass, docs/design.md §4.4).
COARSE_TOLERANCE = 1e-9


def rollout_substeps(P) -> int:
    """:func:`_rollout_substeps`, kept per model, limits and δt (a host changing its step
    back and forth, or a benchmark building many guards, measures each once)."""
    return _rollout_substeps(tuple(float(P[f]) for f in (
        L.P_A, L.P_B, L.P_D, L.P_G1, L.P_G2, L.P_QMIN1, L.P_QMAX1, L.P_QMIN2, L.P_QMAX2,
        L.P_VMAX1, L.P_VMAX2, L.P_TMAX1, L.P_TMAX2, L.P_DT, L.P_NSUB)))


@functools.lru_cache(maxsize=256)
def _rollout_substeps(key) -> int:
    """RK4 sub-steps of a rollout step: the fewest, of sub-steps of at most 1 ms down to the
    fine grid's, whose measured difference to the fine grid (:func:`guard.dynamics.coarse_error`)
    is within :data:`COARSE_TOLERANCE` (the fine grid's count when none is), tried in steps
    of a quarter (RK4's error falls like the fourth power of the count, so a quarter more
    divides it by 2.4; doubling overshot: 20 sub-steps at 10 ms where 13 pass). The fine grid
    still bounds the positions (:func:`guard.dynamics.coarse_step`, docs/design.md §4.3)."""
    m = np.array(key[:5])
    qlo1, qhi1, qlo2, qhi2, vm1, vm2, tm1, tm2, dt, nsub = key[5:]
    nsub = int(nsub)
    nc = max(1, math.ceil(dt / 1e-3 - 1e-9))
    while nc < nsub:
        eq, ev = coarse_error(m, qlo1, qhi1, qlo2, qhi2, vm1, vm2, tm1, tm2, dt, nc, nsub)
        if eq + ev * 1.0 <= COARSE_TOLERANCE:   # 1.0: one second of plan [s]
            return nc
        nc = max(nc + 1, math.ceil(1.25 * nc))
    return nsub


class IntervalGuard:
    """The paper's guard, made correct (docs/design.md §2–4).

    Parameters
    ----------
    arm : ArmParams
        The guard's model of the arm.
    limits : Limits
        Joint limits to enforce.
    dt : float
        Control period δt [s].
    params : GuardParams, optional
        Tuning; defaults are sensible for any arm and δt.
    """

    name = "interval"

    def __init__(self, arm: ArmParams, limits: Limits, dt: float,
                 params: GuardParams | None = None):
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite number > 0, got {dt!r}")
        self.arm = arm
        self.limits = limits
        self.dt = float(dt)
        self.params = params = params or GuardParams()
        self.P = P = param_vector(arm, limits, self.dt, params)
        if self.certificate == "worst-case rollout":
            if params.require_proof:
                raise ValueError(f"require_proof: {self.unproven_message()}")
            warnings.warn(self.unproven_message(), stacklevel=2)
        # the plans' horizon, which a work bound cuts inside a check (guard.search)
        self._horizon = float(P[L.P_HSTEPS])
        self.margin = float(P[L.P_MHARD])
        self.stop_margin = float(P[L.P_MSTOP])
        self.reset()

    def unproven_message(self) -> str:
        """:data:`UNPROVEN` with the reason the build found no tube
        (:func:`guard.tube.no_tube_reason`); '' when the certificate is proven."""
        if self.certificate != "worst-case rollout":
            return ""
        why = no_tube_reason(self.P, self.params.delay_steps)
        return f"{UNPROVEN} (why: {why})" if why else UNPROVEN

    @property
    def certificate(self) -> str:
        """What the guard's certificates rest on (docs/design.md §11): ``"exact"`` (no
        uncertainty declared), ``"tube"`` (declared uncertainty, every path of every plant
        enclosed: proven up to the sampled bounds of the tube's build), or ``"worst-case
        rollout"`` (declared uncertainty too large for a tube: the worst-case plant's plan
        from one start, which is *not* proven and has violated on randomized scenarios)."""
        if self.P[L.P_ROBUST] == 0.0:
            return "exact"
        return "tube" if self.P[L.P_TOK] != 0.0 else "worst-case rollout"

    def reset(self) -> None:
        """Forget the torque history (delay compensation)."""
        self._pending = [(0.0, 0.0)] * max(0, self.params.delay_steps)
        # Torques output at the last two steps and the state measured at the last one: a
        # master of unknown ordering is identified from them (:meth:`_identify`).
        self._last = (0.0, 0.0)
        self._last2 = (0.0, 0.0)
        self._x_prev = None
        self.timing = 1 if self.params.delay_steps < 0 else 0
        self._recovering = False
        # the last step was certified, or continued a certified plan (guard_kernel)
        self._chained = False
        self._r = np.zeros(L.R_SIZE)
        # plan steps the last decision spent (guard.search.guard_kernel)
        self._work = np.zeros(2)

    @property
    def plan_steps(self) -> tuple:
        """``(new, backup)``: plan steps (rollout or tube steps) the last decision spent
        checking new actions, which ``GuardParams.max_plan_steps`` bounds, and checking the
        backup's own torque, which it does not (0, 0 for a step the search did not make: bad
        input, recovery). The rest of a decision's work (the branch-and-bound's interval
        boxes, a fallback's ranking of plans) is not counted."""
        return int(self._work[0]), int(self._work[1])

    def warmup(self) -> None:
        """Compile (or load from cache) the numba kernels; no state is changed."""
        q = np.array(self.limits.q_min) * 0.5 + np.array(self.limits.q_max) * 0.5
        r = np.zeros(L.R_SIZE)
        r[L.R_Q1], r[L.R_Q2] = r[L.R_QN1], r[L.R_QN2] = q
        # Every argument is passed with the type :meth:`step_raw` passes (an omitted default
        # is a signature of its own): a specialization first met in the loop costs a ~50 ms
        # load from the cache, or a compile, inside a step.
        P = self.P
        for timing in (0, 1, 2):
            for chained in (False, True):
                guard_step(P, q[0], q[1], 0.0, 0.0, r, 0.0, 0.0, False, 0.0, 0.0, 0.0, timing,
                           chained, self._work)
                guard_step(P, self.limits.q_max[0] - 1e-3, q[1], 0.5, 0.0, r, 1e3, 0.0, True,
                           0.0, 0.0, 0.0, timing, chained, self._work)
                checked_step(P, q[0], q[1], 0.0, 0.0, q[0], q[1], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                             False, 0.0, 0.0, timing, chained, IMPOSSIBLE_POSITION,
                             IMPOSSIBLE_SPEED, SPEED_TOLERANCE, self._work)
        self._work[:] = 0.0
        fill_ref(r, q[0], q[1], 0.0, 0.0, 0.0, 0.0, self.dt)
        backup_torque(P, q[0], q[1], 0.0, 0.0)
        recovered(P, q[0], q[1])
        recovery_torque(P, q[0], q[1], 0.0, 0.0)
        recovery_step(P, q[0], q[1], 0.0, 0.0, r, 0.0, 0.0, False, self._work)
        recovery_step(P, q[0], q[1], 0.0, 0.0, r, 0.0, 0.0, True, self._work)
        zoh_step(P, q[0], q[1], 0.0, 0.0, 0.0, 0.0, self.dt, int(P[L.P_NSUB]))
        a = forward(P, q[0], q[1], 0.0, 0.0, 0.0, 0.0)
        model_deviation(P, q[0], q[1], 0.0, 0.0, *a)
        computed_torque(P, q[0], q[1], 0.0, 0.0, q[0], q[1], 0.0, 0.0, 0.0, 0.0)
        inputs_ok(P, q[0], q[1], 0.0, 0.0, r, 0.0, 0.0, IMPOSSIBLE_POSITION, IMPOSSIBLE_SPEED,
                  SPEED_TOLERANCE)

    def nominal(self, q, dq, ref: Reference) -> tuple[float, float]:
        """Computed-torque law (eq 4) on the guard's model [N·m]."""
        return computed_torque(self.P, q[0], q[1], dq[0], dq[1], ref.q[0], ref.q[1],
                               ref.dq[0], ref.dq[1], ref.ddq[0], ref.ddq[1])

    def step(self, state: State, ref: Reference) -> Command:
        """Torque to hold over ``[t, t + δt]`` given the state and reference at ``t``."""
        q1, q2 = float(state.q[0]), float(state.q[1])
        v1, v2 = float(state.dq[0]), float(state.dq[1])
        tn = None if ref.tau_nom is None else (float(ref.tau_nom[0]), float(ref.tau_nom[1]))
        if ref.q_next is None:
            t1, t2, mode, boxes, raw1, raw2, decide, note = self.step_inputs(
                q1, q2, v1, v2, float(ref.q[0]), float(ref.q[1]), float(ref.dq[0]),
                float(ref.dq[1]), float(ref.ddq[0]), float(ref.ddq[1]), tn)
        else:
            r = self._r
            fill_reference(r, ref.q[0], ref.q[1], ref.dq[0], ref.dq[1], ref.ddq[0], ref.ddq[1],
                           self.dt, ref.q_next[0], ref.q_next[1])
            t1, t2, mode, boxes, raw1, raw2, decide, note = self.step_raw(q1, q2, v1, v2, r, tn)
        return Command(np.array((t1, t2)), _MODES[mode], boxes, np.array((raw1, raw2)), note,
                       decide)

    def step_inputs(self, q1: float, q2: float, v1: float, v2: float, qr1: float, qr2: float,
                    dqr1: float, dqr2: float, ddqr1: float, ddqr2: float,
                    tau_nom: tuple | None = None) -> tuple:
        """:meth:`step_raw` with the reference at t as numbers (``q_ref`` [rad], ``dq_ref``
        [rad/s], ``ddq_ref`` [rad/s²]; the position one step on extrapolated): the FMU's
        path. A step with nothing to classify, remember or predict first (inputs ok, not
        recovering, master ordering known, no pending torque) is one compiled call
        (:func:`guard.search.checked_step`, ~1 µs of glue); every other step goes through
        :meth:`step_raw`, with the same answer."""
        use_tn = tau_nom is not None
        if not (self._recovering or self._pending or self.timing == 1):
            tn1, tn2 = tau_nom if use_tn else (0.0, 0.0)
            t0 = time.perf_counter_ns()
            try:
                t1, t2, mode, boxes, raw1, raw2 = checked_step(
                    self.P, q1, q2, v1, v2, qr1, qr2, dqr1, dqr2, ddqr1, ddqr2, float(tn1),
                    float(tn2), use_tn, *self._last, self.timing, self._chained,
                    IMPOSSIBLE_POSITION, IMPOSSIBLE_SPEED, SPEED_TOLERANCE, self._work)
            except BaseException:
                self.P[L.P_HSTEPS] = self._horizon   # a check cut short by the raise
                raise
            if mode >= 0:
                decide = (time.perf_counter_ns() - t0) * 1e-3
                self._chained = mode != MODE_FALLBACK or self._chained
                self._remember(q1, q2, v1, v2, t1, t2)
                return t1, t2, mode, boxes, raw1, raw2, decide, ""
        r = self._r
        fill_reference(r, qr1, qr2, dqr1, dqr2, ddqr1, ddqr2, self.dt)
        return self.step_raw(q1, q2, v1, v2, r, tau_nom)

    def step_raw(self, q1: float, q2: float, v1: float, v2: float, r: np.ndarray,
                 tau_nom: tuple | None = None) -> tuple:
        """:meth:`step` on plain floats, for hosts that call it at every period (the FMU).

        ``r`` is the reference vector (fields :data:`guard.layout.REF_FIELDS`, shape
        ``(R_SIZE,)``), ``tau_nom`` an external nominal torque or None. Returns ``(tau1, tau2,
        mode, boxes, tau1_raw, tau2_raw, decide_us, note)``; nothing is allocated on the way
        but the tuple.
        """
        use_tn = tau_nom is not None
        tn1, tn2 = tau_nom if use_tn else (0.0, 0.0)
        kind, why = "ok", ""
        # the common case in the kernel; the reason is worded only for the others
        if not inputs_ok(self.P, q1, q2, v1, v2, r, float(tn1), float(tn2),
                         IMPOSSIBLE_POSITION, IMPOSSIBLE_SPEED, SPEED_TOLERANCE):
            kind, why = classify_inputs((q1, q2), (v1, v2), self.limits, self.params.noise_q,
                                        self.params.noise_dq)
            if kind != "bad" and not (math.isfinite(tn1) and math.isfinite(tn2)
                                      and all(map(math.isfinite, r))):
                kind, why = "bad", "non-finite reference or nominal torque"
        if kind == "bad":
            self._chained = False
            self._work[:] = 0.0   # no search, no plan step (the kernels set it otherwise)
            t1, t2 = self._safe_output((q1, q2), (v1, v2))
            return t1, t2, int(Mode.BAD_INPUT), 0, t1, t2, float("nan"), why
        if kind == "ok" and self._recovering and not recovered(self.P, q1, q2):
            kind, why = "recover", "recovering: not yet back inside the recovery margin"
        self._recovering = kind == "recover"
        if kind == "recover":
            self._chained = False
            t0 = time.perf_counter_ns()
            t1, t2 = recovery_step(self.P, q1, q2, v1, v2, r, float(tn1), float(tn2), use_tn,
                                   self._work)
            decide = (time.perf_counter_ns() - t0) * 1e-3
            self._remember(q1, q2, v1, v2, t1, t2)
            if self._pending:
                self._pending = self._pending[1:] + [(t1, t2)]
            return t1, t2, int(Mode.RECOVERING), 0, t1, t2, decide, why
        if self.timing == 1:
            self._identify(q1, q2, v1, v2)
        shift = 0.0
        if self._pending:
            P = self.P
            for t1, t2 in self._pending:
                # Torques already committed by a delaying master act before ours does.
                q1, q2, v1, v2, *_ = zoh_step(P, q1, q2, v1, v2, t1, t2, self.dt,
                                              int(P[L.P_NSUB]))
                shift += self.dt
        t0 = time.perf_counter_ns()
        try:
            t1, t2, mode, boxes, raw1, raw2 = guard_step(self.P, q1, q2, v1, v2, r, tn1, tn2,
                                                         use_tn, shift, *self._last,
                                                         self.timing, self._chained, self._work)
        except BaseException:
            self.P[L.P_HSTEPS] = self._horizon   # a check cut short by the raise
            raise
        decide = (time.perf_counter_ns() - t0) * 1e-3
        self._chained = mode != MODE_FALLBACK or self._chained
        self._remember(q1, q2, v1, v2, t1, t2)
        if self._pending:
            self._pending = self._pending[1:] + [(t1, t2)]
        return t1, t2, int(mode), int(boxes), raw1, raw2, decide, ""

    def memory(self) -> dict:
        """What the guard remembers between steps (for FMU state save/restore), as plain data."""
        return {"pending": [list(p) for p in self._pending], "last": list(self._last),
                "last2": list(self._last2),
                "x_prev": None if self._x_prev is None else list(self._x_prev),
                "timing": int(self.timing), "recovering": bool(self._recovering),
                "chained": bool(self._chained)}

    def restore(self, mem: dict) -> None:
        """Inverse of :meth:`memory`; ``ValueError`` names what is malformed."""
        def floats(v, n, what):
            if not (isinstance(v, (list, tuple)) and len(v) == n
                    and all(isinstance(x, (int, float)) and math.isfinite(x) for x in v)):
                raise ValueError(f"guard memory: {what} must be {n} finite numbers, got {v!r}")
            return tuple(float(x) for x in v)
        if not isinstance(mem, dict):
            raise ValueError(f"guard memory: expected a mapping, got {type(mem).__name__}")
        unknown = set(mem) - {"pending", "last", "last2", "x_prev", "timing", "recovering", "chained"}
        if unknown:
            raise ValueError(f"guard memory: unknown field(s) {sorted(unknown)}")
        pending = mem.get("pending", [])
        if not isinstance(pending, list) or len(pending) != len(self._pending):
            raise ValueError(f"guard memory: pending must hold {len(self._pending)} torques")
        timing = mem.get("timing", self.timing)
        allowed = (0, 1, 2) if self.params.delay_steps < 0 else (0,)
        if isinstance(timing, bool) or timing not in allowed:
            raise ValueError(f"guard memory: timing must be one of {allowed}, got {timing!r}")
        # all of it checked before any of it is applied: a bad memory changes nothing
        new_pending = [floats(p, 2, "pending torque") for p in pending]
        last = floats(mem.get("last", (0.0, 0.0)), 2, "last")
        last2 = floats(mem.get("last2", (0.0, 0.0)), 2, "last2")
        xp = mem.get("x_prev")
        x_prev = None if xp is None else floats(xp, 4, "x_prev")
        rec = mem.get("recovering", False)
        if not isinstance(rec, bool):
            raise ValueError(f"guard memory: recovering must be true or false, got {rec!r}")
        chained = mem.get("chained", False)
        if not isinstance(chained, bool):
            raise ValueError(f"guard memory: chained must be true or false, got {chained!r}")
        self._pending, self._last, self._last2 = new_pending, last, last2
        self._x_prev, self.timing, self._recovering = x_prev, int(timing), rec
        self._chained = chained

    def _remember(self, q1, q2, v1, v2, t1, t2) -> None:
        self._last2 = self._last
        self._last = (t1, t2)
        self._x_prev = (q1, q2, v1, v2)

    #: Identification of the master's ordering: the measured state must match one timing's
    #: prediction to within this fraction of the gap between the two predictions, and miss
    #: the other's by at least half the gap; the gap must exceed ``_ID_GAP`` [rad, rad/s].
    _ID_MATCH = 1e-3
    _ID_GAP = 1e-9

    def _identify(self, q1, q2, v1, v2) -> None:
        """Lock the timing (0 at once, 2 one step late) once the measurement tells them apart.

        The state now was produced by the torque the guard output last (Gauss–Seidel) or the
        one before (Jacobi). When the two predictions differ clearly and the measurement
        matches one and misses the other, the other timing is ruled out for the rest of the
        run (until :meth:`reset`). With noise or model error above the gap nothing is ruled
        out and both timings stay certified.
        """
        if self._x_prev is None or not all(map(math.isfinite, self._x_prev)):
            return
        P = self.P
        nsub = int(P[L.P_NSUB])
        x = np.array((q1, q2, v1, v2))
        gs = np.array(zoh_step(P, *self._x_prev, *self._last, self.dt, nsub)[:4])
        jac = np.array(zoh_step(P, *self._x_prev, *self._last2, self.dt, nsub)[:4])
        if P[L.P_ROBUST] != 0.0:
            self._identify_robust(x, gs, jac)
            return
        gap = float(np.max(np.abs(gs - jac)))
        if gap <= self._ID_GAP:
            return
        e_gs = float(np.max(np.abs(x - gs)))
        e_j = float(np.max(np.abs(x - jac)))
        if e_gs <= self._ID_MATCH * gap and e_j >= 0.5 * gap:
            self.timing = 0
        elif e_j <= self._ID_MATCH * gap and e_gs >= 0.5 * gap:
            self.timing = 2

    def _identify_robust(self, x, gs, jac) -> None:
        """:meth:`_identify` under declared uncertainty: a prediction *matches* when the
        measurement lies within what the parameter and noise boxes allow around it (twice
        the one-step deviation bound, the noise of both measurements), and the timing is
        locked only when one matches and the other is out of reach of that bound."""
        P = self.P
        dt = self.dt
        tol = np.empty(4)
        worst = np.zeros(2)
        for tau in (self._last, self._last2):
            a = forward(P, *self._x_prev, *tau)
            worst = np.maximum(worst, model_deviation(P, *self._x_prev, *a))
        nq, nv = self.params.noise_q, self.params.noise_dq
        tol[:2] = 2 * nq + nv * dt + worst * dt * dt
        tol[2:] = 2 * nv + 2 * worst * dt
        fit_gs = bool(np.all(np.abs(x - gs) <= tol))
        fit_j = bool(np.all(np.abs(x - jac) <= tol))
        if fit_gs and np.any(np.abs(x - jac) > 2 * tol):
            self.timing = 0
        elif fit_j and np.any(np.abs(x - gs) > 2 * tol):
            self.timing = 2

    def _safe_output(self, q, dq) -> tuple[float, float]:
        """Mode 3: brake toward rest if the state is finite, else zero torque [N·m]."""
        t1, t2 = (float(x) for x in safe_torque(self.P, q, dq))
        self._remember(*q, *dq, t1, t2)
        if self._pending:
            self._pending = self._pending[1:] + [(t1, t2)]
        return t1, t2


_MODES = tuple(Mode)
