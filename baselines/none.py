"""``none``: computed-torque tracking with the torque clipped to τ_max (the lower anchor)."""
from __future__ import annotations

from .base import Baseline


class ClippedComputedTorque(Baseline):
    """No guard at all: the nominal law (eq 4), clipped by the actuators."""

    name = "none"

    def control(self, q, dq, ref):
        return self.nominal(q, dq, ref)
