"""Registry of methods (the guard and every baseline), all ``step(state, ref) -> Command``."""
from __future__ import annotations

from guard import GuardParams, IntervalGuard

__all__ = ["METHODS", "make_method"]


def _interval(model, limits, dt, **kw):
    return IntervalGuard(model, limits, dt, GuardParams(**kw))


def _lazy(module, cls):
    def make(model, limits, dt, **kw):
        import importlib
        return getattr(importlib.import_module(module), cls)(model, limits, dt, **kw)
    return make


METHODS = {
    "interval": _interval,
    "none": _lazy("baselines.none", "ClippedComputedTorque"),
    "sampled": _lazy("baselines.sampled", "SampledGuard"),
    "qp": _lazy("baselines.qp", "WeightedQP"),
    "qp-direct": _lazy("baselines.qp", "WeightedQPDirect"),
    "cbf": _lazy("baselines.cbf", "CBFQP"),
    "braking": _lazy("baselines.braking", "BrakingLimiter"),
    "viability": _lazy("baselines.viability", "ViabilityLimiter"),
}


def make_method(name: str, model, limits, dt: float, **options):
    """Build method ``name`` for an arm model, limits and control period [s]."""
    if name not in METHODS:
        raise ValueError(f"unknown guard {name!r}; choose from {sorted(METHODS)}")
    return METHODS[name](model, limits, dt, **options)
