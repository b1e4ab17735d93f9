"""Run ``armguard.ssp`` in libcosim (Open Simulation Platform, package ``libcosimpy``):
an independent C++ FMI engine that reads the SSP's system structure and parameter
bindings itself. Imported late: libcosimpy is an optional extra (``.[hosts]``).

libcosim, unlike fmpy's ``simulate_ssp``, initializes the connected inputs from the
connected outputs' start/initial values, so at t = 0 the guard sees the arm's true initial
state (and the reference at 0) instead of zeros: its first torque differs from fmpy's.
"""
from __future__ import annotations

import tempfile
import zipfile

import numpy as np

from .ssp import HostResult

__all__ = ["run_ssp_libcosim"]


WATCH = {"arm": ("q1", "q2", "dq1", "dq2", "violation"), "guard": ("tau1", "tau2")}


def run_ssp_libcosim(ssp_path, t_end: float = 5.0, dt: float = 1e-3) -> HostResult:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)

    with tempfile.TemporaryDirectory(prefix="armguard_cosim_") as tmp:
        with zipfile.ZipFile(ssp_path) as z:
            z.extractall(tmp)
        ex = CosimExecution.from_ssp_file(str(tmp), step_size=int(round(dt * 1e9)))
        obs = CosimObserver.create_last_value()
        ex.add_observer(obs)
        idx = {}
        vrs = {}
        for comp, names in WATCH.items():
            i = ex.slave_index_from_instance_name(comp)
            byname = {v.name.decode(): v.reference for v in ex.slave_variables(i)}
            idx[comp] = i
            vrs[comp] = [byname[n] for n in names]
        n = int(round(t_end / dt))
        cols = {f"{c}.{v}": [] for c, names in WATCH.items() for v in names}
        t = []
        for k in range(n):
            ex.step(1)
            t.append((k + 1) * dt)
            for comp, names in WATCH.items():
                vals = obs.last_real_values(idx[comp], vrs[comp])
                for name, v in zip(names, vals):
                    cols[f"{comp}.{name}"].append(v)
        ex.stop() if hasattr(ex, "stop") else None
        del obs, ex
    return HostResult("libcosim", np.asarray(t), {k: np.asarray(v) for k, v in cols.items()})
