"""The one layout of the vectors the numba kernels share (docs/design.md §2–4).

Kernels take plain float64 arrays (a numba call with a record or a class costs more
than the work of a mode-0 step), so the fields are addressed by index. Each index is
defined here once, by name, in table order; per-joint fields also come as pairs
(``P_QMIN[i]``) so that no kernel computes an offset. ``tests/test_project.py`` checks
that the tables are complete and that no module indexes the vectors by number.

``P`` — the parameter vector built by :func:`guard.guard.param_vector`. It starts with the
model vector of :meth:`guard.params.ArmParams.model_vector`, so the dynamics kernels take
``P`` directly.

``r`` — the reference vector of :func:`guard.search.guard_step`.
"""
from __future__ import annotations

import numpy as np

#: ``(name, meaning)`` of each field of ``P``, in order; the index of ``name`` is ``P_<name>``.
PARAM_FIELDS = (
    ("A", "inertia coefficient a = I1 + I2 + m1 lc1² + m2 (l1² + lc2²) [kg·m²]"),
    ("B", "inertia coefficient b = m2 l1 lc2 [kg·m²]"),
    ("D", "inertia coefficient d = I2 + m2 lc2² [kg·m²]"),
    ("G1", "gravity coefficient g (m1 lc1 + m2 l1) [N·m]"),
    ("G2", "gravity coefficient g m2 lc2 [N·m]"),
    ("QMIN1", "lower position limit of joint 1 [rad]"),
    ("QMAX1", "upper position limit of joint 1 [rad]"),
    ("QMIN2", "lower position limit of joint 2 [rad]"),
    ("QMAX2", "upper position limit of joint 2 [rad]"),
    ("VMAX1", "speed limit of joint 1 [rad/s]"),
    ("VMAX2", "speed limit of joint 2 [rad/s]"),
    ("TMAX1", "torque limit of joint 1 [N·m]"),
    ("TMAX2", "torque limit of joint 2 [N·m]"),
    ("DT", "control period δt [s]"),
    ("EPS", "smallest box width of the branch-and-bound [rad/s]"),
    ("MHARD", "hard position margin [rad]"),
    ("MSTOP", "extra margin of the stopping target [rad]"),
    ("BUDGET", "box budget of one branch-and-bound call"),
    ("DEPTH", "bisection depth of ρ in one certificate"),
    ("NSUB", "RK4 sub-steps per control period"),
    ("KP", "proportional gain of the computed-torque law [1/s²]"),
    ("KV", "derivative gain of the computed-torque law [1/s]"),
    ("OBJ", "objective: 0 nearest the nominal velocity, 1 the paper's eq 30"),
    ("REFINE", "bisection steps refining the chosen velocity"),
    # > 0 replaces the interval enclosure by checks at that many sampled points of the
    # path: the paper's foil (baselines.sampled), sharing everything else with the guard.
    ("SAMPLES", "sampled points per stopping path (0: interval enclosure)"),
    ("MGRID", "position margin on the integration grid, margin + a_max h²/8 [rad]"),
    ("CBRAKE", "braking cap c of the backup plan (fraction of the speed per step)"),
    ("VREST", "speed the backup plan counts as rest [rad/s]"),
    ("HSTEPS", "horizon of the backup plan's rollout [steps]"),
    ("LSITER", "bisection steps of the line search from backup to goal torque"),
    # The decision's work bound (GuardParams.max_plan_steps): a candidate whose plan would
    # take the step past it is refused, which is always sound (docs/design.md §4.5).
    ("PLANCAP", "plan steps one decision may spend on candidates beyond the backup's own (0: no cap)"),
    # 0: accept on the stopping-path certificate of the next state alone (the paper's foil).
    ("ROLLOUT", "1: accept only when the backup plan from the next state is safe"),
    # Robustness of the chain to the plant integrating a little differently (§4.4).
    ("MSLACK", "extra margin a new action must clear beyond the backup's [rad]"),
    # The exact rollout integrates on a coarser grid and checks positions with a_max (§4.3).
    ("AMAX", "largest joint acceleration the torque limits allow, a_max [rad/s²]"),
    ("NCOARSE", "RK4 sub-steps of a step of the exact-model rollout"),
    ("MI11", "largest |M⁻¹|₁₁ of the model over every posture [1/(kg·m²)]"),
    ("MI12", "largest |M⁻¹|₁₂ [1/(kg·m²)]"),
    ("MI22", "largest |M⁻¹|₂₂ [1/(kg·m²)]"),
    # Declared uncertainty (docs/design.md §11); all zero for the exact-model guard.
    ("ROBUST", "1: certify every plant in the parameter box and every true state in the noise box"),
    ("DG1", "largest deviation of the true g1 over the parameter box [N·m]"),
    ("DG2", "largest deviation of the true g2 over the parameter box [N·m]"),
    ("GRAV", "gravity g of the model [m/s²]"),
    ("XM1", "model m1 [kg]"), ("XM2", "model m2 [kg]"), ("XL1", "model l1 [m]"),
    ("XLC1", "model lc1 [m]"), ("XLC2", "model lc2 [m]"),
    ("RM1", "radius of the box in m1 [kg]"), ("RM2", "radius in m2 [kg]"),
    ("RL1", "radius in l1 [m]"), ("RLC1", "radius in lc1 [m]"), ("RLC2", "radius in lc2 [m]"),
    ("RI1", "radius in I1 [kg·m²]"), ("RI2", "radius in I2 [kg·m²]"),
    ("DEVPAD", "factor on the first-order deviation bound for the second-order terms [-]"),
    ("NQ", "bound on the position measurement error [rad]"),
    ("NDQ", "bound on the speed measurement error [rad/s]"),
    ("KBUF", "position feedback of the robust braking policy inside a buffer, κ_b δt [-]"),
    ("BUF1", "depth of joint 1's buffer at each limit [rad]"),
    ("BUF2", "depth of joint 2's buffer at each limit [rad]"),
    ("VDRIFT1", "fastest speed joint 1 may end a plan drifting with, over every posture [rad/s]"),
    ("VDRIFT2", "fastest speed joint 2 may end a plan drifting with, over every posture [rad/s]"),
    # The robust certificate (guard/tube.py, docs/design.md §11): bounds uniform over every
    # posture within the limits, so that they hold along any path of the true arm.
    ("TOK", "1: the tube's terminal sets were verified invariant (else no robust action is certified)"),
    ("TACC1", "shape w1 of β_r's braking box: joint 1's reach at rest over every posture [rad/s²]"),
    ("TACC2", "shape w2 of β_r's braking box [rad/s²]"),
    ("TLUP", "largest scale λ of the braking box any state allows [-]"),
    ("TCB", "braking cap c of β_r, the build's choice (fraction of s per step) [-]"),
    ("TR11", "deviation of joint 1 per unit |a1| over the box [-]"),
    ("TR12", "deviation of joint 1 per unit |a2| [-]"),
    ("TR21", "deviation of joint 2 per unit |a1| [-]"),
    ("TR22", "deviation of joint 2 per unit |a2| [-]"),
    ("TC1", "deviation of joint 1 per V² (Coriolis) [1/rad]"),
    ("TC2", "deviation of joint 2 per V² [1/rad]"),
    ("TG1", "deviation of joint 1 from gravity, over every posture [rad/s²]"),
    ("TG2", "deviation of joint 2 from gravity [rad/s²]"),
    ("TMI11", "largest |M⁻¹|₁₁ over every posture [1/(kg·m²)]"),
    ("TMI12", "largest |M⁻¹|₁₂ [1/(kg·m²)]"),
    ("TMI22", "largest |M⁻¹|₂₂ [1/(kg·m²)]"),
    ("TFM", "factor from the model's |M⁻¹| to any plant's of the box [-]"),
    ("TS1", "terminal |s| bound of joint 1, Gauss–Seidel world [rad/s]"),
    ("TS2", "terminal |s| bound of joint 2, Gauss–Seidel world [rad/s]"),
    ("TSL1", "terminal |s| bound of joint 1, one-step-late world [rad/s]"),
    ("TSL2", "terminal |s| bound of joint 2, one-step-late world [rad/s]"),
    ("TMQ1", "terminal bound on joint 1's motion over a step, one-step-late world [rad]"),
    ("TMQ2", "terminal bound on joint 2's motion over a step [rad]"),
    ("TMV1", "terminal bound on joint 1's speed change over a step [rad/s]"),
    ("TMV2", "terminal bound on joint 2's speed change over a step [rad/s]"),
    ("NFUN1", "rungs of the tube's funnel, Gauss–Seidel world (rung 0: the terminal sets) [-]"),
    ("NFUN2", "rungs of the tube's funnel, one-step-late world [-]"),
)
#: Rungs of the tube's funnel per world (:func:`guard.tube.fill_tube`): rung ``k`` is the
#: terminal set with every speed and motion bound ×2^k and each joint's positions ``FM``
#: further inside the limits; only its margins are stored.
FUNNEL_RUNGS = 16
_NAMED = len(PARAM_FIELDS)
PARAM_FIELDS = PARAM_FIELDS + tuple(
    (f"FM{w + 1}_{k}_{i}", f"position margin [rad] of joint {i} in rung {k} of the tube's funnel, "
                           f"{world} world")
    for w, world in enumerate(("Gauss–Seidel", "one-step-late"))
    for k in range(FUNNEL_RUNGS) for i in (1, 2))
#: The robust tube's deviation and ``|M⁻¹|`` bounds per cell of joint 2's range (``q2`` from
#: ``q_min2`` to ``q_max2`` in equal cells, any ``q1``; :func:`guard.tube.fill_tube`): the
#: inertia's coupling varies with ``q2`` by a factor of 5 on the paper arm, and a bound
#: over the whole range charges every posture with the worst one's.
TUBE_CELLS = 16
CELL_FIELDS = ("R11", "R12", "R21", "R22", "C1", "C2", "G1", "G2", "MI11", "MI12", "MI22", "FM")
_CELLS = len(PARAM_FIELDS)
PARAM_FIELDS = PARAM_FIELDS + tuple(
    (f"TQ{c}_{name}", f"{name} of the tube's bounds over cell {c} of joint 2's range (as T{name})")
    for c in range(TUBE_CELLS) for name in CELL_FIELDS)
P_SIZE = len(PARAM_FIELDS)
(P_A, P_B, P_D, P_G1, P_G2,
 P_QMIN1, P_QMAX1, P_QMIN2, P_QMAX2,
 P_VMAX1, P_VMAX2, P_TMAX1, P_TMAX2,
 P_DT, P_EPS, P_MHARD, P_MSTOP,
 P_BUDGET, P_DEPTH, P_NSUB,
 P_KP, P_KV, P_OBJ, P_REFINE,
 P_SAMPLES,
 P_MGRID, P_CBRAKE, P_VREST, P_HSTEPS,
 P_LSITER, P_PLANCAP, P_ROLLOUT, P_MSLACK, P_AMAX, P_NCOARSE, P_MI11, P_MI12, P_MI22,
 P_ROBUST, P_DG1, P_DG2, P_GRAV, P_XM1, P_XM2, P_XL1, P_XLC1, P_XLC2,
 P_RM1, P_RM2, P_RL1, P_RLC1, P_RLC2, P_RI1, P_RI2, P_DEVPAD,
 P_NQ, P_NDQ, P_KBUF, P_BUF1, P_BUF2, P_VDRIFT1, P_VDRIFT2,
 P_TOK, P_TACC1, P_TACC2, P_TLUP, P_TCB, P_TR11, P_TR12, P_TR21, P_TR22, P_TC1, P_TC2, P_TG1, P_TG2,
 P_TMI11, P_TMI12, P_TMI22, P_TFM,
 P_TS1, P_TS2, P_TSL1, P_TSL2, P_TMQ1, P_TMQ2, P_TMV1, P_TMV2, P_NFUN1, P_NFUN2) = range(_NAMED)
for _j, (_name, _) in enumerate(PARAM_FIELDS[_NAMED:]):
    globals()["P_" + _name] = _NAMED + _j
#: ``P_FM[w, k, i]``: the index of joint ``i``'s margin in rung ``k`` of world ``w`` (0 at
#: once, 1 one step late).
P_FM = np.arange(_NAMED, _CELLS).reshape(2, FUNNEL_RUNGS, 2)
#: ``P_TQ[c, j]``: the index of :data:`CELL_FIELDS` ``[j]`` of cell ``c``.
P_TQ = np.arange(_CELLS, P_SIZE).reshape(TUBE_CELLS, len(CELL_FIELDS))

#: Per-joint fields as pairs, indexed by joint (0 or 1).
P_QMIN = (P_QMIN1, P_QMIN2)
P_QMAX = (P_QMAX1, P_QMAX2)
P_VMAX = (P_VMAX1, P_VMAX2)
P_TMAX = (P_TMAX1, P_TMAX2)
P_BUF = (P_BUF1, P_BUF2)
P_VDRIFT = (P_VDRIFT1, P_VDRIFT2)
P_TACC = (P_TACC1, P_TACC2)
P_TS = (P_TS1, P_TS2)
P_TSL = (P_TSL1, P_TSL2)
P_TMQ = (P_TMQ1, P_TMQ2)
P_TMV = (P_TMV1, P_TMV2)
P_NFUN = (P_NFUN1, P_NFUN2)

#: ``(name, meaning)`` of each field of ``r``, the reference at time t.
REF_FIELDS = (
    ("Q1", "reference angle of joint 1 [rad]"),
    ("Q2", "reference angle of joint 2 [rad]"),
    ("DQ1", "reference speed of joint 1 [rad/s]"),
    ("DQ2", "reference speed of joint 2 [rad/s]"),
    ("DDQ1", "reference acceleration of joint 1 [rad/s²]"),
    ("DDQ2", "reference acceleration of joint 2 [rad/s²]"),
    ("QN1", "reference angle of joint 1 at t + δt [rad] (the paper's eq 30)"),
    ("QN2", "reference angle of joint 2 at t + δt [rad]"),
)
R_SIZE = len(REF_FIELDS)
R_Q1, R_Q2, R_DQ1, R_DQ2, R_DDQ1, R_DDQ2, R_QN1, R_QN2 = range(R_SIZE)
