"""Reference trajectories ``t -> (q, dq, ddq)`` (rad, rad/s, rad/s²), as small frozen records.

Each profile is data (its numbers), so a scenario file, the Reference FMU and the Python
runner build the same one with :func:`make_reference`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PaperReference", "SineReference", "RampReference", "MultiSineReference",
           "StepReference", "make_reference", "PROFILES"]


@dataclass(frozen=True)
class PaperReference:
    """The paper's eq 41–42: ramps into the upper limits, then back out after ``t_switch``."""

    q0: tuple = (-0.5, 0.4)
    rate1: tuple = (2.0, 1.4)
    q_switch: tuple = (2.7, 2.64)
    rate2: tuple = (-0.5, -1.0 / 3.0)
    t_switch: float = 1.6

    def __call__(self, t: float):
        if t < self.t_switch:
            q = np.array(self.q0) + np.array(self.rate1) * t
            return q, np.array(self.rate1, float), np.zeros(2)
        q = np.array(self.q_switch) + np.array(self.rate2) * (t - self.t_switch)
        return q, np.array(self.rate2, float), np.zeros(2)


@dataclass(frozen=True)
class SineReference:
    """``q = offset + amplitude sin(2π f t + phase)`` per joint."""

    offset: tuple = (0.0, 0.0)
    amplitude: tuple = (2.5, 2.5)
    freq: tuple = (0.4, 0.55)
    phase: tuple = (0.0, 0.0)

    def __call__(self, t: float):
        o, a, f, p = (np.array(x, float) for x in (self.offset, self.amplitude, self.freq, self.phase))
        w = 2 * math.pi * f
        s = np.sin(w * t + p)
        c = np.cos(w * t + p)
        return o + a * s, a * w * c, -a * w * w * s


@dataclass(frozen=True)
class RampReference:
    """Constant-velocity ramp from ``q0`` at ``rate``, held after ``t_hold`` (C⁰ at the kink)."""

    q0: tuple = (0.0, 0.0)
    rate: tuple = (-2.0, -2.0)
    t_hold: float = 2.0

    def __call__(self, t: float):
        tt = min(t, self.t_hold)
        q = np.array(self.q0) + np.array(self.rate) * tt
        dq = np.array(self.rate, float) if t < self.t_hold else np.zeros(2)
        return q, dq, np.zeros(2)


@dataclass(frozen=True)
class MultiSineReference:
    """Seeded random sum of sines per joint (smooth, leaves the workspace at times)."""

    seed: int = 0
    n_terms: int = 3
    amplitude: float = 2.4
    f_max: float = 0.8

    def _coef(self):
        rng = np.random.default_rng(self.seed)
        amp = rng.uniform(0.3, 1.0, (2, self.n_terms))
        amp *= self.amplitude / amp.sum(axis=1, keepdims=True)
        f = rng.uniform(0.1, self.f_max, (2, self.n_terms))
        ph = rng.uniform(0, 2 * math.pi, (2, self.n_terms))
        return amp, 2 * math.pi * f, ph

    def __call__(self, t: float):
        amp, w, ph = self._coef()
        s = np.sin(w * t + ph)
        c = np.cos(w * t + ph)
        return ((amp * s).sum(1), (amp * w * c).sum(1), (-amp * w * w * s).sum(1))


@dataclass(frozen=True)
class StepReference:
    """Piecewise-constant positions: joint i holds ``levels_i[k]`` over ``[k T, (k+1) T)``
    (the last level after that). Zero speed and acceleration: the nominal law sees a jump,
    often to a target beyond a limit."""

    levels1: tuple = (1.0, 3.0, -3.0, 0.0)
    levels2: tuple = (-1.0, 3.0, 0.5, -3.0)
    period: float = 0.75

    def __call__(self, t: float):
        k = int(max(t, 0.0) // self.period)
        q = np.array([self.levels1[min(k, len(self.levels1) - 1)],
                      self.levels2[min(k, len(self.levels2) - 1)]], float)
        return q, np.zeros(2), np.zeros(2)


PROFILES = {"paper": PaperReference, "sine": SineReference, "ramp": RampReference,
            "multisine": MultiSineReference, "steps": StepReference}


def make_reference(profile: str = "paper", **numbers):
    """Build a reference profile by name with its numbers (lists become tuples)."""
    if profile not in PROFILES:
        raise ValueError(f"unknown reference profile {profile!r}; choose from {sorted(PROFILES)}")
    cls = PROFILES[profile]
    known = set(cls.__dataclass_fields__)
    bad = set(numbers) - known
    if bad:
        raise ValueError(f"reference profile {profile!r} has no field(s) {sorted(bad)}; "
                         f"known: {sorted(known)}")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in numbers.items()})
