"""The robust guard on the paper scenarios (docs/design.md §11): safety at every δt and what
each declaration costs.

    python benchmarks/robust.py [--out reports/robust.json] [--jobs 2]

Safety: paper-high and paper-low at 1, 2, 5, 10 and 20 ms, the plant a corner of the ±10 %
box (link 1 heavier, link 2 lighter: the inertia matrix changes shape, not only scale) when
parameters are declared, noise |n_q| ≤ 1e-4 rad, |n_dq| ≤ 1e-3 rad/s when noise is; uniform
noise under Gauss–Seidel, worst-case noise under Jacobi; the guard of unknown ordering.
Cost: the same at 1 ms under Gauss–Seidel, against the exact-model guard on the exact plant,
and with a ±5 % box (``params5``, the plant that box's corner): excess RMS and per-step time
percentiles, measured in one run.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

DECLARED = {"exact": (0.0, 0.0, 0.0), "params": (0.1, 0.0, 0.0), "noise": (0.0, 1e-4, 1e-3),
            "both": (0.1, 1e-4, 1e-3),
            # a box the tube can still track with (the cost table only)
            "params5": (0.05, 0.0, 0.0)}


def _corner(arm, u):
    return replace(arm, m1=arm.m1 * (1 + u), I1=arm.I1 * (1 + u), lc1=arm.lc1 * (1 + u),
                   m2=arm.m2 * (1 - u), I2=arm.I2 * (1 - u), lc2=arm.lc2 * (1 - u))


def one(task):
    import numpy as np

    from bench.scenarios import get_scenario
    from guard import GuardParams, IntervalGuard
    from guard.sim import Noise, Plant, simulate
    name, dt, declared, master, t_end = task
    u, nq, nv = DECLARED[declared]
    sc = get_scenario(name, dt)
    g = IntervalGuard(sc.model, sc.limits, dt, GuardParams(param_uncertainty=u, noise_q=nq, noise_dq=nv))
    g.warmup()
    kind = "uniform" if master == "gauss-seidel" else "worst"
    t0 = time.perf_counter()
    tr = simulate(g, Plant(_corner(sc.arm, u), sc.limits, sc.q0, sc.dq0), sc.reference, dt,
                  t_end or sc.t_end, seed=1, delay_steps=1 if master == "jacobi" else 0,
                  noise=Noise(kind, nq, nv))
    m = tr.metrics()
    return {"scenario": name, "dt": dt, "declared": declared, "master": master, "noise": kind,
            "certificate": g.certificate,
            "max_violation_rad": m.max_violation_rad, "min_clearance_rad": m.min_clearance_rad,
            "fallbacks": m.fallbacks, "steps": len(tr.step_us), "excess_rms_rad": m.excess_rms_rad,
            "step_us_p50": float(np.percentile(tr.step_us, 50)),
            "step_us_p99": float(np.percentile(tr.step_us, 99)),
            "step_us_max": float(np.max(tr.step_us)), "wall_s": time.perf_counter() - t0}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=str(ROOT / "reports" / "robust.json"))
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--t-end", type=float, default=None, help="horizon [s] (default: the scenario's)")
    p.add_argument("--dts", default="0.001,0.002,0.005,0.01,0.02", help="control periods [s]")
    args = p.parse_args()
    dts = [float(x) for x in args.dts.split(",")]
    tasks = [(n, dts[0], d, "gauss-seidel", args.t_end) for n in ("paper-high", "paper-low")
             for d in DECLARED]
    tasks += [(n, dt, d, m, args.t_end) for n in ("paper-high", "paper-low") for dt in dts
              for d in ("params", "noise", "both") for m in ("gauss-seidel", "jacobi")
              if not (dt == dts[0] and m == "gauss-seidel")]
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from tqdm import tqdm

    from benchmarks.safety import _commit
    rows = []
    out = {"commit": _commit(), "t_end_s": args.t_end, "rows": rows}
    with ProcessPoolExecutor(args.jobs) as ex:
        for f in tqdm(as_completed([ex.submit(one, t) for t in tasks]), total=len(tasks),
                      desc="robust runs"):
            rows.append(f.result())
            # written as the runs finish, so that an interrupted run keeps what it measured
            out.update(violations=sum(r["max_violation_rad"] > 0 for r in rows),
                       fallback_steps=sum(r["fallbacks"] for r in rows), runs=len(rows))
            Path(args.out).write_text(json.dumps(out, indent=1))
    rows.sort(key=lambda r: (r["dt"], r["scenario"], r["declared"], r["master"]))
    Path(args.out).write_text(json.dumps(out, indent=1))
    for r in rows:
        print(f"{r['scenario']:10s} {r['dt'] * 1e3:4g} ms {r['declared']:6s} {r['master']:12s} "
              f"viol {r['max_violation_rad']:.1e} clear {r['min_clearance_rad']:.1e} "
              f"fb {r['fallbacks']:4d} excess {r['excess_rms_rad']:.2e} p50 {r['step_us_p50']:.0f} "
              f"p99 {r['step_us_p99']:.0f} µs")
    print(f"{out['runs']} runs, {out['violations']} with a violation, {out['fallback_steps']} mode-2 steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
