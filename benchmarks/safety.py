"""Safety benchmark: large randomized sweeps and the long attack, summarized for the report.

    python benchmarks/safety.py sweep --n 2000 --seed 11 --master gauss-seidel
    python benchmarks/safety.py sweep --n 2000 --seed 12 --master jacobi
    python benchmarks/safety.py attack --random 96 --rounds 6 --population 32 --seed 1
    python benchmarks/safety.py summarize DIR --label "..."   (an existing bench --random run)

A sweep appends every finished run to ``DIR/runs.jsonl``; ``sweep ... --resume`` with the
same arguments continues a stopped one from there, and ``summarize DIR`` counts what a stopped
one ran. Each command adds an entry to ``reports/safety.json`` (``--out``), which ``armguard
report`` shows in its "Safety sweeps and attack" section. Sweeps run the interval guard with its
default parameters (unknown master ordering) through ``armguard bench --random``.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def summarize(folder: Path, label: str, wall_s: float | None = None) -> dict:
    """Counts of a ``bench --random`` folder: per control period, violations, fallback steps,
    the smallest clearance and the slowest step. A sweep stopped before its end has no
    ``results.json``: the runs its ``runs.jsonl`` holds are summarized, and the label says
    how many of the scenarios they are."""
    from bench.bench import read_checkpoint
    from bench.runner import build
    from bench.scenarios import load_scenarios

    lib = load_scenarios(folder / "random_scenarios.toml")
    if (folder / "results.json").exists():
        recs = json.loads((folder / "results.json").read_text())
    else:
        recs = list(read_checkpoint(folder / "runs.jsonl").values())
        if not recs:
            raise SystemExit(f"summarize: {folder} has neither results.json nor a run in runs.jsonl")
        label += f" (stopped after {len(recs)} of {len(lib)} scenarios)"
    recs = [r for r in recs if r["guard"] == "interval"]
    masters = sorted({lib[r["scenario"]][0].master for r in recs})
    by_cert = {}
    for r in recs:
        # recorded by the run; a folder written before it was: the guard rebuilt (~5 s each)
        cert = r.get("certificate") or build(lib[r["scenario"]][0], "interval").certificate
        d = by_cert.setdefault(cert,
                               {"n": 0, "violations": 0, "fallback_steps": 0})
        d["n"] += 1
        d["violations"] += r["max_violation_rad"] > 0
        d["fallback_steps"] += r["fallbacks"]
    per_dt = {}
    for r in recs:
        d = per_dt.setdefault(f"{r['dt'] * 1e3:g} ms", {"n": 0, "violations": 0, "fallback_steps": 0,
                                                       "min_clearance_rad": float("inf")})
        d["n"] += 1
        d["violations"] += r["max_violation_rad"] > 0
        d["fallback_steps"] += r["fallbacks"]
        d["min_clearance_rad"] = min(d["min_clearance_rad"], r["min_clearance_rad"])
    return {"kind": "sweep", "label": label, "folder": str(folder), "masters": masters,
            "n": len(recs), "violations": sum(r["max_violation_rad"] > 0 for r in recs),
            "max_violation_rad": max(r["max_violation_rad"] for r in recs),
            "fallback_steps": sum(r["fallbacks"] for r in recs),
            "runs_with_fallback": sum(r["fallbacks"] > 0 for r in recs),
            "min_clearance_rad": min(r["min_clearance_rad"] for r in recs),
            "step_us_p50_median": sorted(r["step_us_p50"] for r in recs)[len(recs) // 2],
            "step_us_max": max(r["step_us_max"] for r in recs),
            "per_dt": per_dt, "per_certificate": by_cert, "wall_s": wall_s}


def _commit() -> str:
    """The commit the guard ran at (``+dirty`` when the tree had changes): a summary is only
    evidence for the code it was measured on."""
    import subprocess
    git = ["git", "-C", str(ROOT)]
    head = subprocess.run(git + ["rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(git + ["status", "--porcelain", "--", "guard"], capture_output=True,
                           text=True).stdout.strip()
    return head + ("+dirty" if dirty else "")


def _store(out: Path, entry: dict) -> None:
    entry["commit"] = _commit()
    out.parent.mkdir(parents=True, exist_ok=True)
    data = json.loads(out.read_text()) if out.exists() else []
    data = [d for d in data if d.get("label") != entry["label"]] + [entry]
    out.write_text(json.dumps(data, indent=1))
    print(json.dumps(entry, indent=1))


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=str(ROOT / "reports" / "safety.json"), help="summary file")
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("sweep", help="run a randomized sweep and summarize it")
    s.add_argument("--n", type=int, default=2000, help="scenarios")
    s.add_argument("--seed", type=int, default=11, help="seed")
    s.add_argument("--master", choices=["gauss-seidel", "jacobi", "both"], default="gauss-seidel")
    s.add_argument("--jobs", type=int, default=None, help="worker processes")
    s.add_argument("--dir", default=None, help="bench output folder (default /tmp/armguard_sweep_<seed>)")
    s.add_argument("--resume", action="store_true",
                   help="continue a stopped sweep in --dir: keep its scenarios and the runs its "
                        "runs.jsonl holds (the arguments must be those it was started with)")
    a = sub.add_parser("attack", help="run the long attack and summarize it")
    a.add_argument("--random", type=int, default=96)
    a.add_argument("--rounds", type=int, default=6)
    a.add_argument("--population", type=int, default=32)
    a.add_argument("--seed", type=int, default=1)
    a.add_argument("--t-end", type=float, default=2.0)
    a.add_argument("--jobs", type=int, default=None)
    a.add_argument("--scenarios-out", default=str(ROOT / "reports" / "attack_scenarios.toml"))
    a.add_argument("--certificate", default=None,
                   help="aim at one of guard.guard.CERTIFICATES (e.g. tube); the others are not run")
    for x, kind in ((s, "uniform"), (a, "worst")):
        x.add_argument("--uncertainty", type=float, default=0.0,
                       help="true plants within ±this of the model (m, lc, I), guard told so")
        x.add_argument("--noise-q", type=float, default=0.0, help="measurement error bound [rad]")
        x.add_argument("--noise-dq", type=float, default=0.0, help="measurement error bound [rad/s]")
        x.add_argument("--noise-kind", choices=["uniform", "worst"], default=kind)
    m = sub.add_parser("summarize", help="summarize an existing bench --random folder")
    m.add_argument("dir")
    m.add_argument("--label", required=True)
    return p


def _declared(args) -> tuple[dict | None, str]:
    """The noise table of the arguments (None without noise) and the label's suffix."""
    from bench.randomized import noise_table
    noise = noise_table(args.noise_kind, args.noise_q, args.noise_dq)
    label = f" --uncertainty {args.uncertainty:g}" if args.uncertainty > 0 else ""
    if noise:
        label += f" --noise {args.noise_kind} {args.noise_q:g} rad {args.noise_dq:g} rad/s"
    return noise, label


def main() -> int:
    args = _parser().parse_args()
    out = Path(args.out)
    if args.cmd == "summarize":
        _store(out, summarize(Path(args.dir), args.label))
    elif args.cmd == "sweep":
        from bench.bench import run_bench
        from bench.scenarios import random_scenarios_header, write_random_scenarios
        d = Path(args.dir or f"/tmp/armguard_sweep_{args.seed}")
        masters = ("gauss-seidel", "jacobi") if args.master == "both" else (args.master,)
        noise, suffix = _declared(args)
        f = d / "random_scenarios.toml"
        runs = d / "runs.jsonl"
        if args.resume:
            header = "# " + random_scenarios_header(args.n, args.seed, masters, args.uncertainty, noise)
            first = f.read_text().split("\n", 1)[0] if f.exists() else ""
            if first != header:
                raise SystemExit(f"--resume: {f} was not drawn by these arguments "
                                 f"(its first line: {first!r}); run without --resume")
        else:
            runs.unlink(missing_ok=True)
            write_random_scenarios(f, args.n, args.seed, masters, args.uncertainty, noise,
                                   jobs=args.jobs, progress=True)
        t0 = time.perf_counter()
        run_bench(guards=["interval"], jobs=args.jobs, out=d, scenarios_file=str(f), checkpoint=runs)
        label = f"bench --random {args.n} --seed {args.seed} --master {args.master}" + suffix
        # a resumed sweep's wall time counts only its last part
        _store(out, summarize(d, label, None if args.resume else time.perf_counter() - t0))
    else:
        import os

        from bench.attack import attack
        noise, suffix = _declared(args)
        res = attack(n_random=args.random, rounds=args.rounds, population=args.population,
                     seed=args.seed, t_end=args.t_end, jobs=args.jobs or os.cpu_count() or 1,
                     uncertainty=args.uncertainty, noise=noise, certificate=args.certificate)
        path = res.write(Path(args.scenarios_out))
        ran = res.run_trials
        if not ran:
            raise SystemExit(f"attack: no scenario of {len(res.trials)} had the "
                             f"{args.certificate} certificate")
        w = res.worst[0]
        label = (f"attack --random {args.random} --rounds {args.rounds} "
                 f"--population {args.population} --seed {args.seed}") + suffix
        if args.certificate:
            label += f" --certificate {args.certificate}"
        _store(out, {"kind": "attack", "label": label,
                     "tried": len(res.trials), "run": len(ran), "wall_s": res.wall_s,
                     "violations": sum(t.clearance_rad < 0 for t in ran),
                     "fallback_steps": sum(t.fallbacks for t in ran),
                     # the smallest clearance of all run; "worst" is the worst by the
                     # search's score, which also charges fallback steps
                     "min_clearance_rad": res.min_clearance_rad, "worst": w.entry,
                     "best_per_round": res.best_per_round, "t_end_s": args.t_end,
                     "scenarios_file": str(path)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
