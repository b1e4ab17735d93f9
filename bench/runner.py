"""Run one method on one scenario, in Python or through the FMUs, and score it."""
from __future__ import annotations

from dataclasses import dataclass

from guard.metrics import Metrics
from guard.sim import Plant, Trace, simulate

from .methods import make_method
from .scenarios import Scenario

__all__ = ["RunResult", "WorkRecorder", "run", "build", "method_options"]


@dataclass(frozen=True)
class RunResult:
    scenario: Scenario
    method: str
    via: str
    trace: Trace
    metrics: Metrics
    #: what the method's certificates rested on (``IntervalGuard.certificate``; "" for
    #: methods without one, and through the FMUs)
    certificate: str = ""

    def record(self) -> dict:
        """A flat record for results.json/csv (docs/design.md §8 names plus keys)."""
        return {"scenario": self.scenario.name, "guard": self.method, "dt": self.scenario.dt,
                "via": self.via, **self.metrics.as_dict(), "certificate": self.certificate}


class WorkRecorder:
    """An interval guard whose every decision's plan steps are kept: ``work`` [steps], one
    ``(new, backup)`` pair per step (:attr:`guard.IntervalGuard.plan_steps`), the
    deterministic measure of a decision's work that wall time on a shared machine is not.
    Steps like the guard it wraps (``run(..., ctrl=WorkRecorder(g))``)."""

    def __init__(self, guard):
        self.guard, self.work = guard, []
        self.certificate = guard.certificate

    def warmup(self) -> None:
        self.guard.warmup()

    def step(self, state, ref):
        cmd = self.guard.step(state, ref)
        self.work.append(self.guard.plan_steps)
        return cmd


def method_options(scenario: Scenario, method: str, options: dict | None) -> dict:
    """What ``method`` is built with: the scenario's ``guard`` table (what the interval
    guard is told about the uncertainty) under the caller's ``options``."""
    base = scenario.guard_options if method == "interval" else {}
    return {**base, **(options or {})}


def build(scenario: Scenario, method: str, options: dict | None = None):
    """``method`` built for ``scenario`` as :func:`run` builds it (its ``certificate`` says
    what an interval guard's certificates will rest on)."""
    return make_method(method, scenario.model, scenario.limits, scenario.dt,
                       **method_options(scenario, method, options))


def run(scenario: Scenario, method: str, via: str = "python", options: dict | None = None,
        warmup: bool = True, fmu_dir=None, ctrl=None) -> RunResult:
    """Simulate ``method`` on ``scenario`` (``via='python'`` or ``'fmu'``, from ``fmu_dir``,
    default :func:`fmu_src.fmu_dir`); ``ctrl``, if given, is ``build(scenario, method,
    options)`` made by the caller, not yet stepped."""
    if via == "fmu":
        if method != "interval":
            raise ValueError("--via fmu runs the interval guard FMU; baselines run in Python")
        from fmu_src.master import run_fmus
        trace = run_fmus(scenario, options or {}, fmu_dir=fmu_dir)
        return RunResult(scenario, method, via, trace, trace.metrics())
    if via != "python":
        raise ValueError(f"via must be 'python' or 'fmu', got {via!r}")
    ctrl = ctrl if ctrl is not None else build(scenario, method, options)
    if warmup and hasattr(ctrl, "warmup"):
        ctrl.warmup()
    plant = Plant(scenario.arm, scenario.limits, scenario.q0, scenario.dq0)
    trace = simulate(ctrl, plant, scenario.reference, scenario.dt, scenario.t_end,
                     noise_std=scenario.noise_std, seed=scenario.seed,
                     delay_steps=1 if scenario.master == "jacobi" else 0, noise=scenario.noise)
    return RunResult(scenario, method, via, trace, trace.metrics(),
                     getattr(ctrl, "certificate", ""))
