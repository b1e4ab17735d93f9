"""Controller gains from the linearized closed loop (paper eq 6, 15–16), via python-control.

With the exact model, computed torque leaves ``ë + kv ė + kp e = 0`` per joint. This
module builds that loop as a state-space system and reads its damping back with
``control.damp``, so "critically damped" is checked, not assumed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ClosedLoop", "closed_loop", "critical_kv"]


def critical_kv(kp: float) -> float:
    """``kv = 2 √kp`` (eq 15) [1/s]."""
    if not (math.isfinite(kp) and kp > 0):
        raise ValueError(f"kp must be a finite number > 0, got {kp!r}")
    return 2.0 * math.sqrt(kp)


@dataclass(frozen=True)
class ClosedLoop:
    """The linearized error dynamics of one joint and its modal data.

    Attributes
    ----------
    sys : control.StateSpace
        ``x = (e, ė)``, ``ẋ = [[0, 1], [−kp, −kv]] x``.
    wn : ndarray
        Natural frequencies [rad/s] (``control.damp``).
    zeta : ndarray
        Damping ratios [-].
    poles : ndarray
        Closed-loop poles [1/s].
    """

    kp: float
    kv: float
    sys: object
    wn: np.ndarray
    zeta: np.ndarray
    poles: np.ndarray

    @property
    def damping_ratio(self) -> float:
        """ζ of the second-order loop, from its two poles: ``−(p1 + p2) / (2 √(p1 p2))``.

        ``control.damp`` gives ζ = 1 for *every* real pole, so an over-damped loop (two
        distinct real poles) would look critically damped pole by pole; the loop's own ζ
        is > 1 there, 1 for the double pole, < 1 for a complex pair."""
        p1, p2 = self.poles
        return float(-(p1 + p2).real / (2.0 * math.sqrt(abs(p1 * p2))))

    @property
    def critically_damped(self) -> bool:
        return abs(self.damping_ratio - 1.0) < 1e-6


def closed_loop(kp: float, kv: float | None = None) -> ClosedLoop:
    """Closed loop of eq 6 for gains ``kp`` [1/s²] and ``kv`` [1/s] (default eq 15)."""
    import control

    kv = critical_kv(kp) if kv is None else float(kv)
    A = np.array([[0.0, 1.0], [-kp, -kv]])
    sys = control.ss(A, np.array([[0.0], [1.0]]), np.eye(2), np.zeros((2, 1)))
    wn, zeta, poles = control.damp(sys, doprint=False)
    return ClosedLoop(float(kp), kv, sys, np.asarray(wn), np.asarray(zeta), np.asarray(poles))
