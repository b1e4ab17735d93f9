"""``armguard demo``: the main job end to end — build the FMUs, run the paper scenarios
through fmpy (checked against the Python runner), benchmark every guard against every
baseline, write the report. Prints the wall time and the headline table."""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

__all__ = ["demo", "fmu_section"]


def fmu_section(fmu_dir: Path) -> dict:
    """Paper scenarios through the three FMUs in fmpy: metrics, equivalence, wall times."""
    from fmu_src.master import run_fmus

    from .runner import run
    from .scenarios import get_scenario

    from guard import PAPER_ARM, PAPER_HIGH, IntervalGuard

    out = {}
    # The FMUs run in this process and use its guard: its kernels are compiled (the first
    # run after a change of guard/) or loaded here, so that the instantiation below is the
    # FMUs' own (in a fresh host process they load the kernels the FMUs ship, §9).
    t = time.perf_counter()
    IntervalGuard(PAPER_ARM, PAPER_HIGH, 1e-3).warmup()
    out["kernels compiled or loaded in this process first [s]"] = round(time.perf_counter() - t, 3)
    for name in ("paper-high", "paper-low"):
        sc = get_scenario(name, 1e-3)
        timing = {}
        tf = run_fmus(sc, fmu_dir=fmu_dir, timing=timing)
        tp = run(sc, "interval").trace
        m = tf.metrics()
        out[f"{name}: max violation [rad]"] = m.max_violation_rad
        out[f"{name}: max |Δq| FMU vs Python runner [rad]"] = float(np.max(np.abs(tf.q - tp.q)))
        out[f"{name}: wall time of the 5 s run through 3 FMUs [s]"] = round(timing["loop_s"], 3)
        out[f"{name}: instantiation of the 3 FMUs [s]"] = round(timing["instantiate_s"], 3)
    return out


def demo(jobs=None, out=Path("reports"), quick=False) -> int:
    from fmu_src.build import build_all

    from .bench import run_bench
    from .report import build_report, headline_rows

    t0 = time.perf_counter()
    from fmu_src import fmu_dir as default_fmu_dir
    fmu_dir = default_fmu_dir()
    print("[1/4] building FMUs and the SSP ...", flush=True)
    for p in build_all(fmu_dir):
        print(f"      {p}")
    print("[2/4] paper scenarios through the FMUs (fmpy) ...", flush=True)
    sec = fmu_section(fmu_dir)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "fmu.json").write_text(json.dumps(sec, indent=1))
    for k, v in sec.items():
        print(f"      {k}: {v}")
    print("[3/4] benchmark (every guard × scenario) ...", flush=True)
    recs = run_bench(jobs=jobs, out=out, quick=quick)
    print("[4/4] report ...", flush=True)
    for p in build_report(out)[:2]:
        print(f"      wrote {p}")
    wall = time.perf_counter() - t0
    print(f"\ndemo wall time: {wall:.1f} s\n")
    for sc in ("paper-high", "paper-low"):
        print(f"{sc} at 1 ms:")
        print(f"  {'guard':10s} {'max viol':>10s} {'excess':>10s} {'fallbk':>6s} {'flips/s':>7s} {'p50 µs':>8s} {'p99 µs':>8s}")
        for r in headline_rows(recs, sc):
            print(f"  {r['guard']:10s} {r['max_violation_rad']:10.3g} {r['excess_rms_rad']:10.3g} "
                  f"{r['fallbacks']:6d} {r['chatter']:7.1f} {r['step_us_p50']:8.1f} {r['step_us_p99']:8.1f}")
    return 0
