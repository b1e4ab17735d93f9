"""``armguard bench``: every guard × scenario (× control period), in parallel.

Tasks are plain, picklable tuples, so the same code runs in local worker processes
(``--jobs``, default: the core count) or on a Dask cluster (``--executor dask --scheduler
ADDRESS``; Dask is imported only then). Results: ``results.json`` (a list of records with
the metric names of docs/design.md §8 plus ``scenario``, ``guard``, ``dt``, ``variant``) and
``results.csv``; the traces of the 1 ms runs go to ``traces/`` for the report's figures.
With a ``checkpoint`` file (the sweeps of ``benchmarks/safety.py``) every finished run is
appended to it at once, and the runs it already holds are not run again: a sweep of an hour
that is stopped loses only the runs in flight.
"""
from __future__ import annotations

import csv
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .methods import METHODS
from .scenarios import load_scenarios

__all__ = ["Task", "make_tasks", "run_task", "run_bench", "write_results", "read_checkpoint",
           "DEFAULT_GUARDS", "QP_WEIGHTS"]

DEFAULT_GUARDS = ("interval", "none", "sampled", "qp", "qp-direct", "cbf", "braking", "viability")
#: Penalty weights of the QP sweep (all three penalties set alike).
QP_WEIGHTS = (1.0, 10.0, 100.0, 1e3, 1e4)
TRACE_EVERY = 5
#: cvxpy's canonicalization costs ~3.4 ms per step here: the cvxpy QP runs at each scenario's
#: first control period only; qp-direct (the same QP through OSQP) covers the δt sweeps.
SLOW = ("qp",)


@dataclass(frozen=True)
class Task:
    scenario: str
    dt: float
    guard: str
    variant: str = ""
    options: tuple = ()
    save_trace: bool = False
    scenarios_file: str | None = None


def make_tasks(scenarios=None, guards=None, scenarios_file=None, quick=False,
               weight_sweep=True) -> list[Task]:
    """Every guard on every scenario at each of its control periods (only the first with
    ``quick``), plus the QP weight sweep on the paper scenarios at 1 ms."""
    lib = load_scenarios(scenarios_file)
    names = list(lib) if not scenarios else list(scenarios)
    for n in names:
        if n not in lib:
            raise ValueError(f"--scenarios: unknown scenario {n!r}; choose from {sorted(lib)}")
    guards = list(guards or DEFAULT_GUARDS)
    for g in guards:
        if g not in METHODS:
            raise ValueError(f"--guards: unknown guard {g!r}; choose from {sorted(METHODS)}")
    tasks = []
    for n in names:
        dts = [s.dt for s in lib[n]][: 1 if quick else None]
        for dt in dts:
            for g in guards:
                if g in SLOW and dt != dts[0]:
                    continue
                tasks.append(Task(n, dt, g, save_trace=(dt == dts[0] and n.startswith("paper-")),
                                  scenarios_file=scenarios_file))
    if weight_sweep and not quick:
        for n in [x for x in names if x.startswith("paper-")]:
            for g in [x for x in ("qp-direct",) if x in guards]:
                for w in QP_WEIGHTS:
                    opts = (("w_pos", w), ("w_vel", w), ("w_stop", w))
                    tasks.append(Task(n, lib[n][0].dt, g, f"w={w:g}", opts, scenarios_file=scenarios_file))
    # Longest first keeps the workers busy to the end.
    cost = {"qp": 20}
    tasks.sort(key=lambda t: -cost.get(t.guard, 1) / t.dt)
    return tasks


_LIBS: dict = {}


def _scenario(name, dt, path):
    """One scenario, its file parsed once per worker process (a sweep file holds thousands)."""
    from .scenarios import load_scenarios
    key = (str(path), os.path.getmtime(path) if path else 0.0)
    if key not in _LIBS:
        _LIBS.clear()
        _LIBS[key] = load_scenarios(path)
    lib = _LIBS[key]
    if name not in lib:
        raise ValueError(f"unknown scenario {name!r}")
    return lib[name][0].at(dt)


def run_task(task: Task) -> dict:
    """Run one task; returns its record (and the downsampled trace when asked)."""
    import scipy.linalg  # noqa: F401 - see fmu_src/armguard_fmu.py

    from .runner import run
    sc = _scenario(task.scenario, task.dt, task.scenarios_file)
    t0 = time.perf_counter()
    res = run(sc, task.guard, options=dict(task.options))
    rec = res.record()
    rec["variant"] = task.variant
    rec["wall_s"] = time.perf_counter() - t0
    out = {"record": rec}
    if task.save_trace:
        tr = res.trace
        k = slice(None, None, TRACE_EVERY)
        out["trace"] = {"t": tr.t[k], "q": tr.q[k], "dq": tr.dq[k], "q_ref": tr.q_ref[k],
                        "dq_ref": tr.dq_ref[k], "tau": tr.tau[k], "xy": tr.xy[k],
                        "mode": tr.mode[k], "step_us": tr.step_us.astype(np.float32),
                        "decide_us": (tr.decide_us if tr.decide_us is not None
                                      else np.full_like(tr.step_us, np.nan)).astype(np.float32)}
    return out


def _progress(total):
    try:
        from tqdm import tqdm
        return tqdm(total=total, desc="bench", unit="run", smoothing=0.1)
    except ImportError:  # pragma: no cover
        return None


def _execute_local(tasks, jobs, done=lambda t, r: None):
    bar = _progress(len(tasks))
    results = []
    if jobs == 1:
        for t in tasks:
            results.append(run_task(t))
            done(t, results[-1])
            bar and bar.update()
    else:
        with ProcessPoolExecutor(max_workers=jobs) as ex:
            futs = {ex.submit(run_task, t): t for t in tasks}
            for f in as_completed(futs):
                results.append(f.result())
                done(futs[f], results[-1])
                bar and bar.update()
    bar and bar.close()
    return results


def _execute_dask(tasks, scheduler, done=lambda t, r: None):
    from dask.distributed import Client, as_completed as dask_completed

    bar = _progress(len(tasks))
    results = []
    with Client(scheduler) as client:
        futs = client.map(run_task, tasks, pure=False)
        task_of = {f.key: t for f, t in zip(futs, tasks)}
        for f in dask_completed(futs):
            results.append(f.result())
            done(task_of[f.key], results[-1])
            bar and bar.update()
    bar and bar.close()
    return results


def _task_key(t: Task) -> str:
    """A task's key in a checkpoint file (the JSON of what identifies its run)."""
    return json.dumps([t.scenario, t.dt, t.guard, t.variant, t.scenarios_file or ""])


def read_checkpoint(path: Path) -> dict:
    """The records a checkpoint file holds, by task key. A last line cut short by a stop in
    mid-write is ignored (that run is done again)."""
    done = {}
    if not path.exists():
        return done
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        done[row["key"]] = row["record"]
    return done


def write_results(records: list[dict], out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    records = sorted(records, key=lambda r: (r["scenario"], r["dt"], r["guard"], r.get("variant", "")))
    (out / "results.json").write_text(json.dumps(records, indent=1))
    keys = list(records[0]) if records else []
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(records)


def run_bench(scenarios=None, guards=None, jobs=None, out=Path("reports"), executor="local",
              scheduler=None, scenarios_file=None, quick=False,
              checkpoint: Path | None = None) -> list[dict]:
    """Run every task and write ``results.json``, ``results.csv`` and ``traces/`` into ``out``;
    returns the records. ``checkpoint``: a JSON-lines file each finished run is appended to;
    the runs it already holds (the same scenario, period, guard, variant and scenario file)
    are taken from it instead of being run (their traces, if any, are already in ``out``)."""
    tasks = make_tasks(scenarios, guards, scenarios_file, quick)
    jobs = jobs or os.cpu_count() or 1
    out = Path(out)
    tdir = out / "traces"
    tdir.mkdir(parents=True, exist_ok=True)
    kept = read_checkpoint(Path(checkpoint)) if checkpoint else {}
    records = [kept[_task_key(t)] for t in tasks if _task_key(t) in kept]
    todo = [t for t in tasks if _task_key(t) not in kept]
    log = open(checkpoint, "a") if checkpoint else None
    if log and log.tell() and not Path(checkpoint).read_text().endswith("\n"):
        log.write("\n")     # after a line cut short: the next record starts a line of its own

    def done(task, r):
        # the trace first: a record in the checkpoint means its run is complete
        if "trace" in r:
            rec = r["record"]
            np.savez_compressed(tdir / f"{rec['scenario']}__{rec['guard']}.npz", **r["trace"])
        if log:
            log.write(json.dumps({"key": _task_key(task), "record": r["record"]}) + "\n")
            log.flush()

    try:
        if executor == "dask":
            if not scheduler:
                raise ValueError("--scheduler: a Dask scheduler address is required with --executor dask")
            results = _execute_dask(todo, scheduler, done)
        else:
            results = _execute_local(todo, jobs, done)
    finally:
        if log:
            log.close()
    records += [r["record"] for r in results]
    write_results(records, out)
    return records
