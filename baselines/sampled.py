"""``sampled``: the paper's foil — the same guard, the stopping-path torque checked at N
sampled points instead of an interval enclosure (paper Section III-B).

Everything else (search, prediction, ray, fallback) is the guard's own code; the path
check is swapped, and actions are accepted on it alone, as the paper does (without the
backup-plan rollout that makes the guard's chain of certificates unbreakable), through the
shared parameter vector.
"""
from __future__ import annotations

from guard.layout import P_ROLLOUT, P_SAMPLES
from guard.guard import IntervalGuard
from guard.params import GuardParams


class SampledGuard(IntervalGuard):
    """Interval guard whose path check samples ``n_samples`` points of ρ ∈ [0, 1]."""

    name = "sampled"

    def __init__(self, arm, limits, dt, n_samples: int = 5, **params):
        if not isinstance(n_samples, int) or n_samples < 1:
            raise ValueError(f"n_samples must be an integer >= 1, got {n_samples!r}")
        # the paper's search is the branch-and-bound alone: it keeps the larger budget
        super().__init__(arm, limits, dt, GuardParams(**{"max_boxes": 200, **params}))
        self.n_samples = n_samples
        self.P[P_SAMPLES] = n_samples
        # The paper's acceptance: the sampled path check alone, without the backup plan.
        self.P[P_ROLLOUT] = 0.0
