"""The paper scenarios at every control period, both master orderings, default parameters:
in Python, through the FMUs (our fmpy master, Gauss–Seidel and Jacobi), and the shipped SSP
as is under fmpy's simulate_ssp and ecos. A script for the closing numbers, not a test.

    python benchmarks/paper_safety.py [--fmu-dir dist/fmu] [--json reports/paper_safety.json]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--fmu-dir", default=str(ROOT / "dist" / "fmu"))
    p.add_argument("--json", default=str(ROOT / "reports" / "paper_safety.json"))
    a = p.parse_args()
    from dataclasses import replace

    from bench.runner import run
    from bench.scenarios import get_scenario
    from fmu_src.master import run_fmus

    rows = []
    for name in ("paper-high", "paper-low"):
        for dt in (1e-3, 2e-3, 5e-3, 1e-2, 2e-2):
            for master in ("gauss-seidel", "jacobi"):
                sc = replace(get_scenario(name, dt), master=master)
                for via in ("python", "fmu"):
                    t0 = time.perf_counter()
                    if via == "python":
                        m = run(sc, "interval").metrics
                    else:
                        m = run_fmus(sc, fmu_dir=Path(a.fmu_dir), order=master).metrics()
                    rows.append({"scenario": name, "dt": dt, "master": master, "via": via,
                                 "max_violation_rad": m.max_violation_rad, "fallbacks": m.fallbacks,
                                 "excess_rms_rad": m.excess_rms_rad, "chatter": m.chatter,
                                 "step_us_p50": m.step_us_p50, "step_us_p99": m.step_us_p99,
                                 "step_us_max": m.step_us_max, "wall_s": time.perf_counter() - t0})
                    print(json.dumps(rows[-1]), flush=True)
    ssp = Path(a.fmu_dir) / "armguard.ssp"
    hosts = {}
    from fmu_src.ssp import run_ssp_fmpy
    t0 = time.perf_counter()
    r = run_ssp_fmpy(ssp, 5.0, 1e-3, with_parameter_set=False)
    hosts["fmpy simulate_ssp, no parameter set"] = {"max_violation_rad": r.max_violation_rad,
                                                    "wall_s": time.perf_counter() - t0}
    try:
        from fmu_src.ecos import run_ssp_ecos
        for ps in (None, "guard"):
            t0 = time.perf_counter()
            e = run_ssp_ecos(ssp, 5.0, 1e-3, parameter_set=ps)
            hosts[f"ecos init({'' if ps is None else 'parameter_set=guard'})"] = {
                "max_violation_rad": e.max_violation_rad, "delay_steps": e.delay_steps,
                "fallbacks": int((e["guard::mode"] == 2).sum()), "wall_s": time.perf_counter() - t0}
    except (ImportError, OSError) as ex:
        hosts["ecos"] = {"skipped": str(ex)}
    print(json.dumps(hosts, indent=1))
    Path(a.json).write_text(json.dumps({"runs": rows, "hosts": hosts}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
