"""Latency benchmark (a script, not a timed test): every number measured side by side in one
run on this machine.

    python benchmarks/latency.py [--repeat 3] [--json reports/latency.json]

1. Start-up: a fresh process importing ``guard`` and running one step, with an empty numba
   cache (compile) and with the cache that run wrote; and a fresh process with an empty
   cache home instantiating ``ArmGuard.fmu`` (the FMUs must be built: its kernels ship).
2. Python API, paper-high and paper-low at 1 ms, closed loop: per method the whole
   ``step()`` call and the decision alone (guard kernel, QP solve call), p50/p99/max; the
   bare OSQP solve of the 2-variable QP timed beside them.
3. Through ``ArmGuard.fmu`` in the fmpy master at δt ∈ {1, 2, 5, 10, 20} ms: ``doStep``
   p50/p99/max and the first step; its overhead per step over a twin guard fed the same
   inputs in the same loop (the bare compiled decision); and the
   same with every parameter left at its default (the guard built for 1 ms meets the
   host's step in its first ``doStep``).
4. The 5 s paper co-simulation through the three FMUs: wall time of the loop.
5. The work bound (``GuardParams.max_plan_steps``), paper-high and paper-low at 1 ms, the
   exact model and ±10 % declared (plant = model): per bound the decision time, the plan
   steps a decision spent and what the bound costs in tracking (excess RMS, torque flips,
   fallback steps), the unbounded guard first. The Python API and the FMU rows above are
   the default guard (no bound) unless named ``interval (max_plan_steps=N)``.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def startup(cache_dir: str | None) -> float:
    """Seconds for a fresh process to import guard and run one step (compile or cache)."""
    code = ("import time;t=time.perf_counter();import numpy as np;from guard import *;"
            "g=IntervalGuard(PAPER_ARM,PAPER_HIGH,1e-3);g.warmup();print(time.perf_counter()-t)")
    env = dict(os.environ)
    env.pop("ARMGUARD_NUMBA_ROOT", None)
    if cache_dir:
        env["NUMBA_CACHE_DIR"] = cache_dir
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT)
    return float(r.stdout.strip().splitlines()[-1])


def fmu_startup(fmu: Path) -> float:
    """Seconds for a fresh process with an empty cache home to instantiate, initialize and
    step ``ArmGuard.fmu`` once (the kernels it ships are loaded, not compiled)."""
    import tempfile
    code = ("import time,sys;t=time.perf_counter();from fmpy import simulate_fmu;"
            "simulate_fmu(sys.argv[1],stop_time=0.001,step_size=0.001);print(time.perf_counter()-t)")
    from fmu_src import fresh_host_env
    with tempfile.TemporaryDirectory() as home:
        r = subprocess.run([sys.executable, "-c", code, str(fmu)], capture_output=True, text=True,
                           env=fresh_host_env(home), cwd=home)
    return float(r.stdout.strip().splitlines()[-1])


def pct(u) -> dict:
    u = np.asarray(u, float)
    u = u[np.isfinite(u)]
    return {"n": int(u.size), "p50": round(float(np.percentile(u, 50)), 1),
            "p99": round(float(np.percentile(u, 99)), 1), "max": round(float(u.max()), 1)}


def python_api(repeat: int) -> dict:
    from baselines.qp import WeightedQPDirect
    from bench.runner import run
    from bench.scenarios import get_scenario
    from guard.sim import Plant, simulate

    out = {}
    bound = {"max_plan_steps": BOUND}
    for label, method, opts in (("interval", "interval", None),
                                (f"interval (max_plan_steps={BOUND})", "interval", bound),
                                ("qp-direct", "qp-direct", None), ("qp", "qp", None),
                                ("none", "none", None)):
        step, dec = [], []
        for _ in range(repeat if method != "qp" else 1):
            for name in ("paper-high", "paper-low"):
                tr = run(get_scenario(name, 1e-3), method, options=opts).trace
                step.append(tr.step_us)
                dec.append(tr.decide_us)
        out[label] = {"step": pct(np.concatenate(step)), "decision": pct(np.concatenate(dec))}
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
    out["osqp bare solve"] = {"decision": pct(solve_us)}
    return out


#: The work bound the Python API and FMU rows name: on both paper scenarios at 1 ms it
#: leaves the tracking as it is (section 5 measures the trade-off).
BOUND = 600
#: Bounds of section 5, the unbounded guard (0) first.
BOUNDS = (0, 2000, 1000, 600, 300)
ROBUST_BOUNDS = (0, 2000, 1000)


def work_bound() -> dict:
    """Section 5: ``{"<scenario> <declared>": {bound: row}}``."""
    import warnings

    from bench.runner import WorkRecorder, build, run
    from bench.scenarios import get_scenario

    out = {}
    for declared, kw, bounds in (("exact", {}, BOUNDS),
                                 ("±10 %", {"param_uncertainty": 0.1}, ROBUST_BOUNDS)):
        for name in ("paper-high", "paper-low"):
            sc = get_scenario(name, 1e-3)
            rows = {}
            for cap in bounds:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")   # no tube: said by the certificate row
                    c = WorkRecorder(build(sc, "interval", {"max_plan_steps": cap, **kw}))
                tr = run(sc, "interval", ctrl=c).trace
                m = tr.metrics()
                w = np.array(c.work, float).sum(axis=1)
                rows[str(cap)] = {"certificate": c.certificate, "decision": pct(tr.decide_us),
                                  "plan_steps": pct(w),
                                  "excess_rms_rad": float(m.excess_rms_rad),
                                  "max_violation_rad": float(m.max_violation_rad),
                                  "fallbacks": int(m.fallbacks),
                                  "torque_flips_per_s": round(float(m.chatter), 1)}
                print(f"work bound {name} {declared} {cap}: {rows[str(cap)]}", file=sys.stderr)
            out[f"{name} {declared}"] = rows
    return out


def twin_kernel(sc):
    """A guard twin of the FMU's (same model, limits, δt, defaults) and the ``twin`` callback
    of :func:`fmu_src.master.run_fmus` that feeds it the FMU's inputs after each ``doStep``
    and returns its decision time [µs]; the torques it answered are kept in ``.tau`` (they
    must be the FMU's: the same decision was timed)."""
    from guard import IntervalGuard
    g = IntervalGuard(sc.model, sc.limits, sc.dt)
    g.warmup()
    taus = []

    def twin(meas, r):
        out = g.step_inputs(*map(float, meas), *map(float, r))
        taus.append(out[:2])
        return out[6]
    twin.tau = taus
    return twin


def through_fmu(repeat: int = 3) -> dict:
    """``ArmGuard.fmu`` in the fmpy master against the bare kernel, ``repeat`` runs of each
    per δt. The overhead is measured per step: after each ``doStep`` the master hands the
    same inputs to a twin guard in the same process and times its compiled decision, and
    ``p50_overhead_us`` is the median of the differences (the same decision, timed a few
    microseconds apart). ``kernel`` is the bare kernel's own closed-loop run, for scale."""
    from bench.runner import run
    from bench.scenarios import get_scenario
    from fmu_src.master import run_defaults, run_fmus

    out = {}
    for dt in (0.001, 0.002, 0.005, 0.01, 0.02):
        sc = get_scenario("paper-high", dt)
        fm, kn, df, ov, bd = [], [], [], [], []
        for _ in range(repeat):
            twin = twin_kernel(sc)
            tr = run_fmus(sc, twin=twin)
            if not np.array_equal(np.array(twin.tau), tr.tau[:-1]):
                raise AssertionError(f"δt = {dt}: the twin guard answered other torques")
            fm.append(tr.step_us)
            ov.append(tr.step_us - tr.decide_us)
            bd.append(run_fmus(sc, {"max_plan_steps": BOUND}).step_us)
            kn.append(run(sc, "interval").trace.decide_us)
            # a host that sets no parameter: the guard is built for the default 1 ms and
            # meets the step it is driven at in its first doStep
            df.append(run_defaults(sc.t_end, dt).step_us)
        out[f"{dt * 1e3:g} ms"] = {"doStep": pct(np.concatenate(fm)),
                                   "first_us": [round(float(u[0]), 1) for u in fm],
                                   "kernel": pct(np.concatenate(kn)),
                                   "overhead": pct(np.concatenate(ov)),
                                   "p50_overhead_us": [round(float(np.median(u)), 1) for u in ov],
                                   "defaults_doStep": pct(np.concatenate(df)),
                                   "defaults_first_us": [round(float(u[0]), 1) for u in df],
                                   f"max_plan_steps={BOUND} doStep": pct(np.concatenate(bd)),
                                   f"max_plan_steps={BOUND} first_us":
                                       [round(float(u[0]), 1) for u in bd]}
    for name in ("paper-high", "paper-low"):
        walls = []
        for _ in range(repeat):
            timing = {}
            run_fmus(get_scenario(name, 1e-3), timing=timing)
            walls.append(round(timing["loop_s"], 3))
        out[f"{name} 5 s co-simulation wall [s]"] = walls
    return out


def main() -> int:
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs per method and scenario")
    ap.add_argument("--json", default=None, help="write the results here too")
    a = ap.parse_args()
    from benchmarks.safety import _commit
    res = {"commit": _commit()}
    with tempfile.TemporaryDirectory() as d:
        res["startup_cold_s"] = round(startup(d), 3)      # empty cache: compile
        res["startup_cached_s"] = round(startup(d), 3)    # cache written by the run before
    from fmu_src import fmu_dir
    res["fmu_cold_start_s"] = round(fmu_startup(fmu_dir() / "ArmGuard.fmu"), 3)
    res["python_api_1ms"] = api = python_api(a.repeat)
    g = api["interval"]
    res["ratio_p99_over_interval_decision"] = {
        m: round(v["decision"]["p99"] / g["decision"]["p99"], 2) for m, v in api.items()}
    res["fmu_paper_high"] = through_fmu(a.repeat)
    res["work_bound_1ms"] = work_bound()
    print(json.dumps(res, indent=1))
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
