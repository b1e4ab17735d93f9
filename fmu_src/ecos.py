"""Run ``armguard.ssp`` in ecos (package ``ecospy``, the Vico project's C++ co-simulation
engine), a fourth independent FMI host. Imported late: ``ecospy`` is an optional extra
(``.[hosts]``) and needs the system library ``libtbb12``.

ecos reads the SSP itself but applies a parameter set (``resources/guard.ssv``) only when
asked, ``init(parameter_set="guard")``; a plain ``init()`` runs the FMUs with their default
parameters, which is what most users will do, so the guard's defaults must be safe.
ecos steps every FMU on the values of the previous communication point (Jacobi). Like
libcosim and unlike fmpy (whose connectors all start at 0), it propagates the connected
outputs during initialization, so the guard's first torque answers the arm's true initial
state (tested in ``tests/test_fmu.py``).
"""
from __future__ import annotations

import numpy as np

from .ssp import HostResult

__all__ = ["run_ssp_ecos"]

WATCH = ("arm::q1", "arm::q2", "arm::dq1", "arm::dq2", "arm::violation", "guard::tau1",
         "guard::tau2", "guard::mode")


def run_ssp_ecos(ssp_path, t_end: float = 5.0, dt: float = 1e-3,
                 parameter_set: str | None = None) -> HostResult:
    """Simulate the SSP for ``t_end`` [s] at step ``dt`` [s]; ``parameter_set`` (e.g.
    ``"guard"``) is passed to ``init``, ``None`` runs the FMUs' defaults."""
    from ecospy import EcosSimulation

    cols = {k: [] for k in WATCH}
    t = []
    with EcosSimulation(ssp_path=str(ssp_path), step_size=dt) as sim:
        if parameter_set is None:
            sim.init()
        else:
            sim.init(parameter_set=parameter_set)
        delay = int(sim.get_integer("guard::delay_steps"))
        for k in range(int(round(t_end / dt))):
            sim.step(1)
            t.append((k + 1) * dt)
            for name in WATCH:
                cols[name].append(sim.get_integer(name) if name.endswith("mode") else sim.get_real(name))
        sim.terminate()
    return HostResult("ecos", np.asarray(t), {k: np.asarray(v) for k, v in cols.items()}, delay)
