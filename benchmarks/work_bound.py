"""The work bound (``GuardParams.max_plan_steps``) on randomized scenarios: what it costs in
tracking and what it saves in the slowest decision, each scenario run with and without it
(a script, not a timed test; docs/design.md §4.5).

    python benchmarks/work_bound.py [--n 200 --seed 250 --bound 600 --jobs 2] [--uncertainty 0.1]

Every scenario of ``bench.randomized`` (δt 1-20 ms, both master orderings; the exact model,
or with ``--uncertainty`` the true plant drawn in that box and the guard told it) runs
twice, the guard unbounded and bounded. Written to ``reports/work_bound.json``: per run
the violations and mode-2 steps of each, the excess RMS of each, the decision's p99 and max
[µs] and the most plan steps a decision spent (on new actions, and in all); and a summary
(violations, runs whose bounded excess is more than 1.1× and 2× the unbounded one, the
largest ratio, the slowest decisions). The plan steps are the deterministic measure of a
decision's work; the wall times include whatever else the machine ran.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _one(args) -> dict:
    """Both runs of one scenario table."""
    import warnings

    import scipy.linalg  # noqa: F401 - loaded before numba (see fmu_src/armguard_fmu.py)

    from bench.runner import WorkRecorder, build, run
    from bench.scenarios import scenario_from_entry
    name, entry, bound = args
    sc = scenario_from_entry(name, entry)
    row = {"scenario": name, "dt": sc.dt, "master": sc.master}
    for label, opts in (("free", None), ("bounded", {"max_plan_steps": bound})):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")   # no tube: the row's certificate says so
            rec = WorkRecorder(build(sc, "interval", opts))
        row["certificate"] = rec.certificate
        tr = run(sc, "interval", ctrl=rec).trace
        m = tr.metrics()
        d = tr.decide_us[np.isfinite(tr.decide_us)]
        w = np.array(rec.work)
        row[label] = {"max_violation_rad": float(m.max_violation_rad),
                      "fallbacks": int(m.fallbacks), "excess_rms_rad": float(m.excess_rms_rad),
                      "decision_p99_us": float(np.percentile(d, 99)),
                      "decision_max_us": float(d.max()),
                      "new_plan_steps_max": int(w[:, 0].max()),
                      "plan_steps_max": int(w.sum(axis=1).max())}
    return row


def summarize(rows: list, bound: int) -> dict:
    """Counts over the runs (excess ratios only where the unbounded excess is above 1e-7 rad,
    below which both track to the integration's noise)."""
    def ratio(r):
        f, b = r["free"]["excess_rms_rad"], r["bounded"]["excess_rms_rad"]
        return b / f if f > 1e-7 else (1.0 if b <= 1e-7 else np.inf)
    ratios = np.array([ratio(r) for r in rows])
    return {"bound": bound, "runs": len(rows),
            "certificates": {c: sum(r.get("certificate") == c for r in rows)
                             for c in sorted({r.get("certificate", "") for r in rows})},
            "violations_by_certificate": {
                c: {k: sum(r[k]["max_violation_rad"] > 0 for r in rows
                           if r.get("certificate") == c) for k in ("free", "bounded")}
                for c in sorted({r.get("certificate", "") for r in rows})},
            "violations": {k: sum(r[k]["max_violation_rad"] > 0 for r in rows)
                           for k in ("free", "bounded")},
            "fallback_steps": {k: sum(r[k]["fallbacks"] for r in rows) for k in ("free", "bounded")},
            "excess_ratio_over_1.1": int(np.sum(ratios > 1.1)),
            "excess_ratio_over_2": int(np.sum(ratios > 2.0)),
            "excess_ratio_max": float(ratios.max()),
            "decision_max_us": {k: max(r[k]["decision_max_us"] for r in rows)
                                for k in ("free", "bounded")},
            # deterministic, unlike the wall times on a shared machine
            "new_plan_steps_max": {k: max(r[k]["new_plan_steps_max"] for r in rows)
                                   for k in ("free", "bounded")},
            "plan_steps_max": {k: max(r[k]["plan_steps_max"] for r in rows)
                               for k in ("free", "bounded")},
            "decision_p99_us_median": {k: float(np.median([r[k]["decision_p99_us"] for r in rows]))
                                       for k in ("free", "bounded")}}


def dumps(out: dict) -> str:
    """The record as JSON: the summary indented, one line per run."""
    head = json.dumps({k: v for k, v in out.items() if k != "runs"}, indent=1)
    runs = ",\n  ".join(json.dumps(r) for r in out["runs"])
    return head[:-2] + f',\n "runs": [\n  {runs}\n ]\n}}\n'


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="scenarios")
    ap.add_argument("--seed", type=int, default=250)
    ap.add_argument("--bound", type=int, default=600, help="max_plan_steps of the bounded runs")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--uncertainty", type=float, default=0.0,
                    help="true plants within ±this of the model, guard told so (default 0)")
    ap.add_argument("--out", default=str(ROOT / "reports" / "work_bound.json"))
    a = ap.parse_args()
    if a.n < 1 or a.bound < 1 or a.jobs < 1:
        ap.error("--n, --bound and --jobs must be >= 1")
    if not 0 <= a.uncertainty < 0.5:
        ap.error("--uncertainty must be in [0, 0.5)")
    from tqdm import tqdm

    from bench.randomized import random_entries
    from benchmarks.safety import _commit
    entries = random_entries(a.n, a.seed, masters=("gauss-seidel", "jacobi"),
                             uncertainty=a.uncertainty, jobs=a.jobs, progress=True)
    tasks = [(k, e, a.bound) for k, e in entries.items()]
    with ProcessPoolExecutor(a.jobs) as ex:
        rows = list(tqdm(ex.map(_one, tasks), total=len(tasks), desc="work bound", unit="scenario"))
    out = {"commit": _commit(), "seed": a.seed, "uncertainty": a.uncertainty,
           "summary": summarize(rows, a.bound), "runs": rows}
    Path(a.out).write_text(dumps(out))
    print(json.dumps(out["summary"], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
