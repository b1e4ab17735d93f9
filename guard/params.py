"""Frozen parameter records: the arm, its limits, and the guard's tuning.

All quantities are SI: kg, m, kg·m², rad, rad/s, N·m, s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .gains import critical_kv

__all__ = ["ArmParams", "Limits", "GuardParams", "PAPER_ARM", "PAPER_HIGH", "PAPER_LOW",
           "LIMIT_PRESETS", "BOUND_NAMES"]

#: Arm parameters the guard accepts bounds on (``<name>_min``, ``<name>_max``); the relative
#: ``param_uncertainty`` covers all but the lengths, which are usually known exactly.
BOUND_NAMES = ("m1", "m2", "l1", "l2", "lc1", "lc2", "I1", "I2")
RELATIVE_NAMES = ("m1", "m2", "lc1", "lc2", "I1", "I2")


def _f(default, unit, doc, **extra):
    """A dataclass field with its unit and meaning as metadata: the FMU variable tables and
    declarations are generated from them (``fmu_src/common.py``)."""
    return field(default=default, metadata={"unit": unit, "doc": doc, **extra})


def _check_positive(obj, names):
    for n in names:
        v = getattr(obj, n)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{type(obj).__name__}.{n} must be a finite number > 0, got {v!r}")


@dataclass(frozen=True)
class ArmParams:
    """Rigid planar two-link arm (docs/design.md §1).

    Parameters
    ----------
    m1, m2 : float
        Link masses [kg].
    l1, l2 : float
        Link lengths [m].
    lc1, lc2 : float
        Distance of each link's centre of mass from its joint [m].
    I1, I2 : float
        Link inertias about their centres of mass [kg·m²].
    g : float
        Gravity along −y [m/s²]; 0 for the paper's horizontal arm.
    """

    m1: float = _f(4.185, "kg", "mass of link 1")
    m2: float = _f(2.854, "kg", "mass of link 2")
    l1: float = _f(0.1605, "m", "length of link 1")
    l2: float = _f(0.175, "m", "length of link 2")
    lc1: float = _f(0.1605 / 2, "m", "centre of mass of link 1 from joint 1")
    lc2: float = _f(0.175 / 2, "m", "centre of mass of link 2 from joint 2")
    I1: float = _f(4.185 * 0.1605**2 / 12, "kg.m2", "inertia of link 1 about its centre of mass")
    I2: float = _f(2.854 * 0.175**2 / 12, "kg.m2", "inertia of link 2 about its centre of mass")
    g: float = _f(0.0, "m/s2", "gravity along -y (0: horizontal plane)")

    def __post_init__(self):
        _check_positive(self, ["m1", "m2", "l1", "l2", "lc1", "lc2", "I1", "I2"])
        if not (isinstance(self.g, (int, float)) and math.isfinite(self.g) and self.g >= 0):
            raise ValueError(f"ArmParams.g must be finite and >= 0, got {self.g!r}")

    @classmethod
    def rods(cls, m1: float, m2: float, l1: float, l2: float, g: float = 0.0) -> "ArmParams":
        """Uniform slender rods: lci = li/2, Ii = mi li²/12 (the default assumption)."""
        return cls(m1, m2, l1, l2, l1 / 2, l2 / 2, m1 * l1**2 / 12, m2 * l2**2 / 12, g)

    def model_vector(self) -> np.ndarray:
        """Lumped coefficients ``[a, b, d, g1, g2]`` used by the numba kernels.

        ``M = [[a + 2b cos q2, d + b cos q2], [d + b cos q2, d]]``,
        ``G = [g1 cos q1 + g2 cos(q1+q2), g2 cos(q1+q2)]``.
        """
        a = self.I1 + self.I2 + self.m1 * self.lc1**2 + self.m2 * (self.l1**2 + self.lc2**2)
        b = self.m2 * self.l1 * self.lc2
        d = self.I2 + self.m2 * self.lc2**2
        g1 = self.g * (self.m1 * self.lc1 + self.m2 * self.l1)
        g2 = self.g * self.m2 * self.lc2
        return np.array([a, b, d, g1, g2], dtype=np.float64)

    def scaled(self, mass_factor: float) -> "ArmParams":
        """Same geometry, masses and inertias scaled (for model-mismatch scenarios)."""
        return replace(self, m1=self.m1 * mass_factor, m2=self.m2 * mass_factor,
                       I1=self.I1 * mass_factor, I2=self.I2 * mass_factor)


@dataclass(frozen=True)
class Limits:
    """Joint position, velocity and torque limits, per joint (index 0 = joint 1).

    Parameters
    ----------
    q_min, q_max : tuple of float
        Position limits [rad], ``q_min < q_max``.
    v_max : tuple of float
        Velocity bound ``|dq_i| <= v_max_i`` [rad/s].
    tau_max : tuple of float
        Torque bound ``|tau_i| <= tau_max_i`` [N·m].
    """

    q_min: tuple = _f((-2 * math.pi / 3, -2 * math.pi / 3), "rad", "lower limit of joint {i}")
    q_max: tuple = _f((2 * math.pi / 3, 2 * math.pi / 3), "rad", "upper limit of joint {i}")
    v_max: tuple = _f((3.0, 3.0), "rad/s", "speed limit of joint {i}")
    tau_max: tuple = _f((2.5, 1.0), "N.m", "torque limit of joint {i}")

    def __post_init__(self):
        for n in ("q_min", "q_max", "v_max", "tau_max"):
            v = tuple(float(x) for x in getattr(self, n))
            if len(v) != 2 or not all(math.isfinite(x) for x in v):
                raise ValueError(f"Limits.{n} must be two finite numbers, got {getattr(self, n)!r}")
            object.__setattr__(self, n, v)
        for i in range(2):
            if not self.q_min[i] < self.q_max[i]:
                raise ValueError(f"Limits: q_min[{i}] must be < q_max[{i}]")
            if self.v_max[i] <= 0:
                raise ValueError(f"Limits.v_max[{i}] must be > 0")
            if self.tau_max[i] <= 0:
                raise ValueError(f"Limits.tau_max[{i}] must be > 0")


@dataclass(frozen=True)
class GuardParams:
    """Tuning of the interval guard.

    Parameters
    ----------
    kp : float
        Proportional gain of the computed-torque controller [1/s²].
    kv : float or None
        Derivative gain [1/s]; ``None`` gives the critically damped ``2*sqrt(kp)`` (eq 15).
    eps : float
        Smallest box width kept by the branch-and-bound [rad/s] (the paper's ε).
    margin : float or None
        Hard position margin [rad] absorbing the one-step prediction error;
        ``None`` derives it from δt (see :func:`guard.guard.default_margins`).
    stop_margin : float or None
        Extra margin of the stopping target [rad]; ``None`` gives ``a_max δt²/32``.
    delay_steps : int
        Steps of actuation delay the master adds, when known: 0 for a Gauss–Seidel master
        (guard stepped before the plant), 1 for a Jacobi master. The default, −1, is for an
        unknown master: every torque is certified both applied at once and one step late.
    max_boxes : int
        Box budget of one branch-and-bound call. Its search runs after the line search toward
        the goal and only has to beat it; measured on five library scenarios at 1 ms, a
        budget of 200 instead of 50 changed no excess RMS but sine-low's (7.87e-3 against
        8.06e-3 rad), for 3.4× the boxes at p99 (docs/design.md §4.5).
    max_cell_depth : int
        Bisection depth of the stopping-path parameter ρ inside one certificate.
    objective : str
        ``"nominal"`` (closest certified velocity to the nominal controller's) or
        ``"paper"`` (eq 30: closest next position to the reference).
    refine_iters : int
        Bisection steps refining the chosen velocity toward the target after the search.
    param_uncertainty : float
        Relative bound [-] on the true m1, m2, lc1, lc2, I1, I2 (0.1: each within ±10 % of
        the model's); the certificate then covers every plant of the box
        (docs/design.md §11).
    noise_q, noise_dq : float
        Bounds on the measurement error of positions [rad] and speeds [rad/s].
    require_proof : bool
        Refuse to build, with an error that gives the reason, when the declared uncertainty
        admits no tube at this δt (the guard would otherwise run on the worst-case rollout,
        which is not proven; docs/design.md §11).
    max_plan_steps : int
        Work bound of one decision [plan steps]: new actions whose plans would take it past
        this are refused (sound: refusing only), the backup's own torque is checked in full
        and ends the step when it is spent; 0 (default): no bound. Costs tracking once it is
        shorter than the plans the nominal torque needs (docs/design.md §4.5).
    m1_min, m1_max, m2_min, m2_max, l1_min, l1_max, l2_min, l2_max, lc1_min, lc1_max, \
    lc2_min, lc2_max, I1_min, I1_max, I2_min, I2_max : float or None
        Absolute bounds on one parameter [kg, m, kg·m²], replacing the relative one at that
        end; the lengths l1, l2 are exact unless bounded.
    """

    kp: float = _f(400.0, "1/s2", "proportional gain of the computed-torque law")
    kv: float | None = _f(None, "1/s", "derivative gain (default: critically damped, 2*sqrt(kp))")
    eps: float = _f(1e-3, "rad/s", "smallest box width of the branch-and-bound")
    margin: float | None = _f(None, "rad", "hard position margin for the prediction error "
                              "(default: guard.guard.default_margins)")
    stop_margin: float | None = _f(None, "rad", "extra margin of the stopping target "
                                   "(default: a_max dt^2/32)")
    delay_steps: int = _f(-1, None, "steps of actuation delay the master adds: 0 Gauss-Seidel "
                          "(guard before plant), 1 Jacobi; -1 (default) unknown: every torque "
                          "is certified for both")
    max_boxes: int = _f(50, None, "box budget of one branch-and-bound call")
    max_cell_depth: int = _f(4, None, "bisection depth of the stopping-path parameter")
    objective: str = _f("nominal", None, "'nominal' (closest to the nominal velocity) or "
                        "'paper' (eq 30)")
    refine_iters: int = _f(12, None, "bisection steps refining the chosen velocity")
    # Declared uncertainty (docs/design.md §11): the certificate then covers every plant in
    # the parameter box and every true state within the noise bounds of the measured one.
    param_uncertainty: float = _f(0.0, "1", "relative bound on m1, m2, lc1, lc2, I1, I2 "
                                  "(0.1: every true value within +-10 % of the model's)")
    noise_q: float = _f(0.0, "rad", "bound on the position measurement error |q_meas - q|")
    noise_dq: float = _f(0.0, "rad/s", "bound on the speed measurement error |dq_meas - dq|")
    m1_min: float | None = _f(None, "kg", "lower bound on the true m1 (default: from param_uncertainty; l1, l2: exact)")
    m1_max: float | None = _f(None, "kg", "upper bound on the true m1 (default: from param_uncertainty; l1, l2: exact)")
    m2_min: float | None = _f(None, "kg", "lower bound on the true m2 (default: from param_uncertainty; l1, l2: exact)")
    m2_max: float | None = _f(None, "kg", "upper bound on the true m2 (default: from param_uncertainty; l1, l2: exact)")
    l1_min: float | None = _f(None, "m", "lower bound on the true l1 (default: from param_uncertainty; l1, l2: exact)")
    l1_max: float | None = _f(None, "m", "upper bound on the true l1 (default: from param_uncertainty; l1, l2: exact)")
    l2_min: float | None = _f(None, "m", "lower bound on the true l2 (default: from param_uncertainty; l1, l2: exact)")
    l2_max: float | None = _f(None, "m", "upper bound on the true l2 (default: from param_uncertainty; l1, l2: exact)")
    lc1_min: float | None = _f(None, "m", "lower bound on the true lc1 (default: from param_uncertainty; l1, l2: exact)")
    lc1_max: float | None = _f(None, "m", "upper bound on the true lc1 (default: from param_uncertainty; l1, l2: exact)")
    lc2_min: float | None = _f(None, "m", "lower bound on the true lc2 (default: from param_uncertainty; l1, l2: exact)")
    lc2_max: float | None = _f(None, "m", "upper bound on the true lc2 (default: from param_uncertainty; l1, l2: exact)")
    I1_min: float | None = _f(None, "kg.m2", "lower bound on the true I1 (default: from param_uncertainty; l1, l2: exact)")
    I1_max: float | None = _f(None, "kg.m2", "upper bound on the true I1 (default: from param_uncertainty; l1, l2: exact)")
    I2_min: float | None = _f(None, "kg.m2", "lower bound on the true I2 (default: from param_uncertainty; l1, l2: exact)")
    I2_max: float | None = _f(None, "kg.m2", "upper bound on the true I2 (default: from param_uncertainty; l1, l2: exact)")
    # last, so that the FMU's earlier value references stay where they were
    require_proof: bool = _f(False, None, "1: refuse to build (an error naming the reason) "
                             "when the declared uncertainty admits no tube at this dt, instead "
                             "of running on the worst-case rollout, which is not proven")
    max_plan_steps: int = _f(0, None, "work bound of one decision: plan steps it may spend on "
                             "candidates beyond the backup's own check (a candidate whose plan "
                             "would pass it is refused, which is sound; 0: no bound)")

    def __post_init__(self):
        _check_positive(self, ["kp", "eps"])
        if self.kv is not None:
            _check_positive(self, ["kv"])
        for n in ("margin", "stop_margin"):
            v = getattr(self, n)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise ValueError(f"GuardParams.{n} must be >= 0 or None, got {v!r}")
        if not isinstance(self.delay_steps, (int, np.integer)) or not -1 <= self.delay_steps <= 100:
            raise ValueError(f"GuardParams.delay_steps must be an integer in -1..100, got {self.delay_steps!r}")
        for n in ("max_boxes", "max_cell_depth", "refine_iters", "max_plan_steps"):
            v = getattr(self, n)
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < 0:
                raise ValueError(f"GuardParams.{n} must be a non-negative integer, got {v!r}")
        if self.max_boxes < 1:
            raise ValueError("GuardParams.max_boxes must be >= 1")
        for n in ("param_uncertainty", "noise_q", "noise_dq"):
            v = getattr(self, n)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
                raise ValueError(f"GuardParams.{n} must be a finite number >= 0, got {v!r}")
        if self.param_uncertainty >= 0.5:
            raise ValueError(f"GuardParams.param_uncertainty must be < 0.5, got {self.param_uncertainty!r}")
        for n in BOUND_NAMES:
            lo, hi = getattr(self, f"{n}_min"), getattr(self, f"{n}_max")
            for side, v in (("min", lo), ("max", hi)):
                if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))
                                      or not (math.isfinite(v) and v > 0)):
                    raise ValueError(f"GuardParams.{n}_{side} must be a finite number > 0 or None, got {v!r}")
            if lo is not None and hi is not None and lo > hi:
                raise ValueError(f"GuardParams.{n}_min must be <= {n}_max, got {lo!r} > {hi!r}")
        if not isinstance(self.require_proof, (bool, np.bool_)):
            raise ValueError(f"GuardParams.require_proof must be True or False, got {self.require_proof!r}")
        if self.objective not in ("nominal", "paper"):
            raise ValueError(f"GuardParams.objective must be 'nominal' or 'paper', got {self.objective!r}")

    @property
    def kv_eff(self) -> float:
        return critical_kv(self.kp) if self.kv is None else float(self.kv)

    @property
    def robust(self) -> bool:
        """Does the guard cover anything beyond its exact model and an exact measurement?"""
        return (self.param_uncertainty > 0 or self.noise_q > 0 or self.noise_dq > 0
                or any(getattr(self, f"{n}_{s}") is not None for n in BOUND_NAMES
                       for s in ("min", "max")))


#: The paper's arm and its two torque-limit cases (Section V): the one place these numbers
#: are written (the defaults above are the paper's arm and high limits).
PAPER_ARM = ArmParams()
PAPER_HIGH = Limits()
PAPER_LOW = replace(PAPER_HIGH, tau_max=(1.0, 0.3))
#: Limits by name, as scenario files may give them.
LIMIT_PRESETS = {"paper-high": PAPER_HIGH, "paper-low": PAPER_LOW}
