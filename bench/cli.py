"""``armguard`` command line: a thin layer over the library (docs/design.md §7)."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

__all__ = ["main"]


class CLIError(Exception):
    """A bad argument; the message names it."""


def _positive_float(name):
    def conv(s):
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {s!r}") from None
        if not (v > 0 and v < float("inf")):
            raise argparse.ArgumentTypeError(f"{name} must be > 0, got {s!r}")
        return v
    return conv


def _bounded_float(name, lo, hi, what):
    def conv(s):
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {s!r}") from None
        if not (lo <= v < hi):
            raise argparse.ArgumentTypeError(f"{name} must be {what}, got {s!r}")
        return v
    return conv


def _fraction(name):
    return _bounded_float(name, 0.0, 1.0, "in [0, 1)")


def _nonneg_float(name):
    return _bounded_float(name, 0.0, float("inf"), "a finite number >= 0")


def _positive_int(name):
    def conv(s):
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {s!r}") from None
        if v < 1:
            raise argparse.ArgumentTypeError(f"{name} must be >= 1, got {s!r}")
        return v
    return conv


def cmd_simulate(a) -> int:
    from .figures import fig_paper
    from .methods import METHODS
    from .runner import run
    from .scenarios import get_scenario

    if a.guard not in METHODS:
        raise CLIError(f"--guard: unknown guard {a.guard!r}; choose from {sorted(METHODS)}")
    sc = get_scenario(a.scenario, a.dt, a.scenarios_file)
    res = run(sc, a.guard, via=a.via, fmu_dir=a.fmu_dir)
    out = Path(a.out or f"out/{sc.name}_{a.guard}_{a.via}.csv")
    out.parent.mkdir(parents=True, exist_ok=True)
    res.trace.to_csv(out)
    figs = [] if a.no_figures else fig_paper({a.guard: res.trace}, sc, str(out.with_suffix("")))
    m = res.metrics.as_dict()
    print(f"{sc.key} guard={a.guard} via={a.via}")
    for k, v in m.items():
        print(f"  {k:24s} {v:.6g}" if isinstance(v, float) else f"  {k:24s} {v}")
    print(f"wrote {out}" + (f" and {len(figs)} figures" if figs else ""))
    return 0


def cmd_build(a) -> int:
    from fmu_src.build import build_all
    for p in build_all(a.dest):
        print(f"built {p}")
    return 0


def cmd_check(a) -> int:
    from fmu_src.check import check_all
    problems = check_all(a.dest)
    for p in problems:
        print(f"PROBLEM: {p}")
    print("check: ok" if not problems else f"check: {len(problems)} problem(s)")
    return 1 if problems else 0


def cmd_bench(a) -> int:
    from .bench import run_bench
    from .scenarios import write_random_scenarios
    sfile = a.scenarios_file
    if a.random is not None:
        if sfile:
            raise CLIError("--random: generates its own scenario file; drop --scenarios-file")
        masters = ("gauss-seidel", "jacobi") if a.master == "both" else (a.master,)
        sfile = str(write_random_scenarios(Path(a.out) / "random_scenarios.toml", a.random, a.seed,
                                           masters))
        print(f"wrote {a.random} randomized scenarios to {sfile}")
    recs = run_bench(scenarios=a.scenarios, guards=a.guards, jobs=a.jobs, out=Path(a.out),
                     executor=a.executor, scheduler=a.scheduler, scenarios_file=sfile,
                     quick=a.quick, checkpoint=Path(a.checkpoint) if a.checkpoint else None)
    print(f"wrote {len(recs)} records to {a.out}/results.json and results.csv")
    return 0


def cmd_attack(a) -> int:
    from .attack import attack
    from .randomized import noise_table
    masters = ("gauss-seidel", "jacobi") if a.master == "both" else (a.master,)
    noise = noise_table(a.noise_kind, a.noise_q, a.noise_dq)
    res = attack(n_random=a.random, rounds=a.rounds, population=a.population, elite=a.elite,
                 seed=a.seed, t_end=a.t_end, masters=masters, jobs=a.jobs,
                 uncertainty=a.uncertainty, noise=noise, certificate=a.certificate)
    path = res.write(Path(a.out), a.keep)
    print(res.summary())
    print(f"wrote the {min(a.keep, len(res.trials))} worst scenarios to {path} "
          f"(replay: armguard simulate --scenarios-file {path} --scenario attack-{a.seed}-0)")
    return 0


def cmd_report(a) -> int:
    from .report import build_report
    paths = build_report(Path(a.out))
    for p in paths:
        print(f"wrote {p}")
    return 0


def cmd_demo(a) -> int:
    from .demo import demo
    return demo(jobs=a.jobs, out=Path(a.out), quick=a.quick)


def build_parser() -> argparse.ArgumentParser:
    from importlib.metadata import PackageNotFoundError, version
    try:
        ver = version("armguard")
    except PackageNotFoundError:  # pragma: no cover - running from a bare checkout
        ver = "unknown"
    p = argparse.ArgumentParser(prog="armguard", description=__doc__)
    p.add_argument("--version", action="version", version=f"armguard {ver}")
    sub = p.add_subparsers(dest="cmd", required=True)
    for add in (_add_simulate, _add_build_check, _add_bench, _add_attack, _add_report_demo):
        add(sub)
    return p


def _add_simulate(sub) -> None:
    from .methods import METHODS

    s = sub.add_parser("simulate", help="run one guard on one scenario; CSV + figures")
    s.add_argument("--scenario", required=True, help="scenario name (see bench/scenarios.toml)")
    s.add_argument("--guard", default="interval", help=f"one of {sorted(METHODS)}")
    s.add_argument("--dt", type=_positive_float("--dt"), default=None, help="control period [s]")
    s.add_argument("--via", choices=["python", "fmu"], default="python",
                   help="run in Python (default) or through the three FMUs in fmpy")
    s.add_argument("--fmu-dir", default=None,
                   help="FMU folder of --via fmu (default as for build)")
    s.add_argument("--out", default=None, help="CSV path (figures beside it)")
    s.add_argument("--no-figures", action="store_true", help="write the CSV only")
    s.add_argument("--scenarios-file", default=None,
                   help="scenario file to read instead of the library (e.g. an attack's output)")
    s.set_defaults(func=cmd_simulate)


def _add_build_check(sub) -> None:
    for name, func, hlp in (("build", cmd_build, "build the FMUs and the SSP"),
                            ("check", cmd_check, "validate the FMUs and smoke-simulate them")):
        s = sub.add_parser(name, help=hlp)
        s.add_argument("--dest", default=None,
                       help="FMU folder (default $ARMGUARD_FMU_DIR, else dist/fmu in the project)")
        s.set_defaults(func=func)


def _add_bench(sub) -> None:
    from .methods import METHODS

    s = sub.add_parser("bench", help="every guard × scenario, in parallel")
    s.add_argument("--scenarios", nargs="+", default=None,
                   help="scenario names (default: every scenario of the file)")
    s.add_argument("--guards", nargs="+", default=None,
                   help=f"methods to run (default: all of {sorted(METHODS)})")
    s.add_argument("--jobs", type=_positive_int("--jobs"), default=os.cpu_count() or 1,
                   help="worker processes (default: the core count)")
    s.add_argument("--out", default="reports", help="output folder (default reports)")
    s.add_argument("--executor", choices=["local", "dask"], default="local",
                   help="local worker processes (default) or a Dask cluster")
    s.add_argument("--scheduler", default=None, help="Dask scheduler address")
    s.add_argument("--scenarios-file", default=None,
                   help="scenario file to read instead of the library")
    s.add_argument("--quick", action="store_true", help="1 ms runs only (skip δt sweeps)")
    s.add_argument("--checkpoint", default=None, metavar="FILE",
                   help="append every finished run to FILE (JSON lines) and skip the runs it "
                        "already holds: a stopped bench continues where it was")
    s.add_argument("--random", type=_positive_int("--random"), default=None, metavar="N",
                   help="run N seeded randomized scenarios (written as data) instead of the library")
    s.add_argument("--seed", type=int, default=0, help="seed of --random")
    s.add_argument("--master", choices=["gauss-seidel", "jacobi", "both"], default="gauss-seidel",
                   help="master ordering of the --random scenarios (both: drawn per scenario); "
                        "the guard runs with its default parameters either way")
    s.set_defaults(func=cmd_bench)


def _add_attack(sub) -> None:
    from guard.guard import CERTIFICATES

    s = sub.add_parser("attack", help="search for scenarios that bring the guard closest to a "
                                      "limit (random + cross-entropy); writes the worst as a "
                                      "replayable scenario file")
    s.add_argument("--random", type=_positive_int("--random"), default=64, metavar="N",
                   help="scenarios of the uniform round (default 64)")
    s.add_argument("--rounds", type=int, default=4, help="cross-entropy rounds (default 4)")
    s.add_argument("--population", type=_positive_int("--population"), default=32,
                   help="scenarios per cross-entropy round (default 32)")
    s.add_argument("--elite", type=float, default=0.2,
                   help="fraction of the trials each round's Gaussian is fitted to (default 0.2)")
    s.add_argument("--seed", type=int, default=0, help="seed of the search (default 0)")
    s.add_argument("--t-end", type=_positive_float("--t-end"), default=2.0,
                   help="horizon of each scenario [s] (default 2)")
    s.add_argument("--master", choices=["gauss-seidel", "jacobi", "both"], default="both",
                   help="master orderings searched over (default both)")
    s.add_argument("--jobs", type=_positive_int("--jobs"), default=os.cpu_count() or 1,
                   help="worker processes (default: the core count)")
    s.add_argument("--keep", type=_positive_int("--keep"), default=10,
                   help="how many of the worst scenarios to write (default 10)")
    s.add_argument("--uncertainty", type=_fraction("--uncertainty"), default=0.0,
                   help="search true plants within ±this of the model (m, lc, I); the guard "
                        "is told so (default 0)")
    s.add_argument("--noise-q", type=_nonneg_float("--noise-q"), default=0.0,
                   help="measurement error bound [rad] the master adds and the guard is told")
    s.add_argument("--noise-dq", type=_nonneg_float("--noise-dq"), default=0.0,
                   help="measurement error bound [rad/s]")
    s.add_argument("--noise-kind", choices=["uniform", "worst"], default="worst",
                   help="how the master draws the noise (default worst)")
    s.add_argument("--certificate", choices=CERTIFICATES, default=None,
                   help="run only the scenarios whose guard builds on this certificate, and "
                        "search among those (e.g. tube: attack the proof under a declared box)")
    s.add_argument("--out", default="reports/attack_scenarios.toml",
                   help="scenario file to write (default reports/attack_scenarios.toml)")
    s.set_defaults(func=cmd_attack)


def _add_report_demo(sub) -> None:
    s = sub.add_parser("report", help="HTML + Markdown report from reports/results.json")
    s.add_argument("--out", default="reports", help="folder with results.json (default reports)")
    s.set_defaults(func=cmd_report)
    s = sub.add_parser("demo", help="build FMUs, run through fmpy, bench, report")
    s.add_argument("--jobs", type=_positive_int("--jobs"), default=os.cpu_count() or 1,
                   help="worker processes (default: the core count)")
    s.add_argument("--out", default="reports", help="output folder (default reports)")
    s.add_argument("--quick", action="store_true", help="1 ms runs only (skip δt sweeps)")
    s.set_defaults(func=cmd_demo)


def main(argv=None) -> int:
    from .scenarios import ScenarioError

    p = build_parser()
    a = p.parse_args(argv)
    if getattr(a, "executor", None) == "dask" and not a.scheduler:
        p.error("--scheduler: required with --executor dask (address of a Dask scheduler)")
    try:
        return a.func(a)
    except (CLIError, ScenarioError, ValueError, FileNotFoundError) as e:
        # user errors (a bad name, value or path): one line, exit status 2, no traceback
        print(f"armguard: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
