"""The SSP in every SSP-reading host side by side: violation, wall time, the guard's first
torque, and how far the trajectories drift apart.

    python benchmarks/hosts.py [--t-end 5] [--dt 0.001] [--fmu-dir DIR]

fmpy (``simulate_ssp``, as is and with the SSP's parameter set), libcosim and ecos (extra
``hosts``; ecos needs the system library ``libtbb12``). Hosts that are not installed are
reported as such, not left out silently.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def _runs(ssp: Path, t_end: float, dt: float) -> dict:
    from fmu_src.ssp import run_ssp_fmpy

    def cosim():
        from fmu_src.cosim import run_ssp_libcosim
        return run_ssp_libcosim(ssp, t_end, dt)

    def ecos(parameter_set=None):
        from fmu_src.ecos import run_ssp_ecos
        return run_ssp_ecos(ssp, t_end, dt, parameter_set=parameter_set)

    hosts = {"fmpy (as is)": lambda: run_ssp_fmpy(ssp, t_end, dt, with_parameter_set=False),
             "fmpy (parameter set)": lambda: run_ssp_fmpy(ssp, t_end, dt),
             "libcosim": cosim, "ecos (init())": ecos,
             "ecos (init(parameter_set='guard'))": lambda: ecos("guard")}
    out = {}
    for name, fn in hosts.items():
        t0 = time.perf_counter()
        try:
            out[name] = (fn(), time.perf_counter() - t0)
        except (ImportError, OSError) as e:
            out[name] = (None, f"not available: {e}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=5.0, help="horizon [s] (default 5)")
    ap.add_argument("--dt", type=float, default=1e-3, help="communication step [s] (default 1 ms)")
    ap.add_argument("--fmu-dir", default=None, help="FMU folder (default as for armguard build)")
    a = ap.parse_args(argv)
    from fmu_src import fmu_dir
    runs = _runs(fmu_dir(a.fmu_dir) / "armguard.ssp", a.t_end, a.dt)
    ref, _ = runs["fmpy (as is)"]

    def col(r, var):
        return next(v for k, v in r.cols.items() if k.split(".")[-1].split("::")[-1] == var
                    and k.startswith(("arm" if var.startswith(("q", "v")) else "guard")))

    print(f"| host | max violation [rad] | wall [s] | first tau1 [N·m] | max abs q1 - fmpy (as is) [rad] |")
    print("|---|---|---|---|---|")
    for name, (r, wall) in runs.items():
        if r is None:
            print(f"| {name} | {wall} | | | |")
            continue
        n = min(len(r.t), len(ref.t))
        d = float(np.max(np.abs(col(r, "q1")[:n] - col(ref, "q1")[:n])))
        print(f"| {name} | {r.max_violation_rad:.3g} | {wall:.2f} | {col(r, 'tau1')[0]:.6f} | {d:.2e} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
