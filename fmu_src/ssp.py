"""Run ``armguard.ssp`` with fmpy's SSP master (Jacobi: every FMU steps on the values of
the previous communication point, so the torque reaches the arm one step late).

What fmpy does, stated (and tested) rather than assumed:

- every connector starts at 0.0, so at t = 0 the guard sees q = dq = 0 and a zero
  reference, not the arm's initial state; its first torque is computed for that state;
- outputs are read after each ``doStep``, so a result row stamped ``t`` holds the values
  at ``t + δt``;
- parameter bindings of the SSD are not applied by ``simulate_ssp``: run as is, the guard
  has its default ``delay_steps = -1`` (unknown master: every torque certified for both
  timings); the SSP's own ``resources/guard.ssv`` (``delay_steps = 1``) is applied only
  when passed explicitly (``with_parameter_set=True``).
"""
from __future__ import annotations

from dataclasses import dataclass


import numpy as np

__all__ = ["guard_parameter_set", "run_ssp_fmpy", "HostResult"]


def guard_parameter_set(ssp_path):
    """The SSP's guard.ssv as an fmpy ParameterSet, names prefixed with the component."""
    from fmpy.ssp.ssd import read_ssv
    ps = read_ssv(str(ssp_path), resource="resources/guard.ssv")
    for p in ps.parameters:
        if not p.name.startswith("guard."):
            p.name = "guard." + p.name
    return ps


@dataclass(frozen=True)
class HostResult:
    """What an FMI host recorded: the time of each row [s] (the values' own time) and
    columns named ``comp.var`` (or ``comp::var`` for ecos), shape (N,) each."""

    host: str
    t: np.ndarray
    cols: dict
    #: The guard's ``delay_steps`` as the host initialized it, when read back.
    delay_steps: int | None = None

    def __getitem__(self, name):
        return self.cols[name]

    @property
    def max_violation_rad(self) -> float:
        key = next(k for k in self.cols if k.endswith("violation") and k.startswith("arm"))
        return float(np.max(self.cols[key]))


def run_ssp_fmpy(ssp_path, t_end: float = 5.0, dt: float = 1e-3,
                 with_parameter_set: bool = True) -> HostResult:
    from fmpy.ssp.simulation import simulate_ssp

    kw = {"parameter_set": guard_parameter_set(ssp_path)} if with_parameter_set else {}
    rows = simulate_ssp(str(ssp_path), start_time=0.0, stop_time=t_end, step_size=dt, **kw)
    # fmpy stamps a row with the time the step started, its values are the step's end
    return HostResult("fmpy", rows["time"] + dt, {n: rows[n] for n in rows.dtype.names})
