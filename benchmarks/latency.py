"""Latency benchmark of the interval guard (a script, not a timed test).

Per-step guard time p50/p99/max over both paper scenarios at 1 ms, start-up cost (import,
numba compile or cache load), and the same for the QP baselines side by side in this run.

    python benchmarks/latency.py [--repeat 3] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def startup(cache_dir: str | None) -> float:
    """Seconds for a fresh process to import guard and run one step (compile or cache)."""
    code = ("import time;t=time.perf_counter();import numpy as np;from guard import *;"
            "g=IntervalGuard(PAPER_ARM,PAPER_HIGH,1e-3);g.warmup();print(time.perf_counter()-t)")
    env = dict(os.environ)
    if cache_dir:
        env["NUMBA_CACHE_DIR"] = cache_dir
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT)
    return float(r.stdout.strip().splitlines()[-1])


def main() -> int:
    import tempfile

    import numpy as np

    from bench.runner import run
    from bench.scenarios import get_scenario

    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    res = {}
    with tempfile.TemporaryDirectory() as d:
        res["startup_cold_s"] = round(startup(d), 3)      # empty cache: compile
        res["startup_cached_s"] = round(startup(d), 3)    # cache written by the run before
    per = {}
    for method in ("interval", "qp-direct", "qp"):
        us = []
        for _ in range(a.repeat if method != "qp" else 1):
            for name in ("paper-high", "paper-low"):
                us.append(run(get_scenario(name, 1e-3), method).trace.step_us)
        u = np.concatenate(us)
        per[method] = {"n": int(u.size), "p50": float(np.percentile(u, 50)),
                       "p99": float(np.percentile(u, 99)), "max": float(u.max())}
    res["per_step_us"] = per
    # qp-direct's step is mostly numpy glue around OSQP: time the solver call alone too.
    from baselines.qp import WeightedQPDirect
    from guard.sim import Plant, simulate
    solve_us = []
    for name in ("paper-high", "paper-low"):
        sc = get_scenario(name, 1e-3)
        c = WeightedQPDirect(sc.model, sc.limits, sc.dt)
        inner = c.solver.solve

        def timed(*args, _inner=inner, **kw):
            t0 = time.perf_counter_ns()
            r = _inner(*args, **kw)
            solve_us.append((time.perf_counter_ns() - t0) * 1e-3)
            return r
        c.solver.solve = timed
        simulate(c, Plant(sc.arm, sc.limits, sc.q0, sc.dq0), sc.reference, sc.dt, sc.t_end)
    u = np.array(solve_us)
    per["osqp-solve-only"] = {"n": int(u.size), "p50": float(np.percentile(u, 50)),
                              "p99": float(np.percentile(u, 99)), "max": float(u.max())}
    g = per["interval"]
    res["ratio_p50_qp_over_interval"] = round(per["qp"]["p50"] / g["p50"], 1)
    res["ratio_p99_qp_over_interval"] = round(per["qp"]["p99"] / g["p99"], 1)
    res["ratio_p99_qpdirect_over_interval"] = round(per["qp-direct"]["p99"] / g["p99"], 2)
    res["ratio_p99_osqp_solve_over_interval_step"] = round(per["osqp-solve-only"]["p99"] / g["p99"], 2)
    print(json.dumps(res, indent=1))
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
