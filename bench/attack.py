"""``armguard attack``: search for the scenarios that bring the guard closest to a limit.

The search space is the unit cube of :mod:`bench.randomized` (arm, limits, torque limits,
gravity, reference shape and timing, initial state, δt up to 20 ms, master ordering).
First a seeded uniform round, then the cross-entropy method: fit a Gaussian (per axis) to
the elite fraction of everything tried so far, sample a new population from it, repeat.
With declared uncertainty (``uncertainty``, ``noise``) six more axes place the true plant in
the parameter box (:data:`bench.randomized.PLANT_DIMS`; 0 and 1 are its faces), the guard
is told the box and the noise bounds, and the master adds the noise ("uniform" or
"worst"). The score of a scenario is the guard's smallest clearance to a limit over the run [rad]
(negative: a violation). The worst scenarios are written as a scenario file that
``armguard simulate --scenarios-file`` and ``armguard bench --scenarios-file`` replay.

``certificate="tube"`` aims the search at one claim: a scenario whose guard builds on another
certificate is recorded but not run, and neither scores nor steers the search, so the
population moves toward the arms that the proven tube covers and, among those, to the
smallest clearance. (Without it, under a declared box the search is drawn to the arms that
fall back on the unproven rollout, whose violations are already recorded.)
"""
from __future__ import annotations

import math
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .randomized import DIMS, DTS, PLANT_DIMS, entry_from_unit, uncertain, write_entries

__all__ = ["AttackResult", "Trial", "attack", "evaluate"]


@dataclass(frozen=True)
class Trial:
    """One scenario tried: its point of the unit cube, its table, and what the guard did."""

    x: tuple
    entry: dict
    clearance_rad: float
    fallbacks: int
    #: what the guard's certificates rested on (``IntervalGuard.certificate``)
    certificate: str = ""
    #: False: not run, its certificate is not the one the attack aims at
    on_target: bool = True

    @property
    def score(self) -> float:
        """Lower is worse for the guard: clearance, less 1 µrad per fallback step (+inf off
        target)."""
        return self.clearance_rad - 1e-6 * self.fallbacks if self.on_target else math.inf


@dataclass(frozen=True)
class AttackResult:
    """What the attack tried and found.

    Attributes
    ----------
    trials : list of Trial     every scenario tried, in order (off-target ones not run)
    seed : int
    rounds : int               cross-entropy rounds after the uniform one
    wall_s : float             wall time [s]
    best_per_round : list      smallest clearance on target after each round [rad]
    certificate : str or None  the certificate aimed at (None: every scenario is run)
    """

    trials: list
    seed: int
    rounds: int
    wall_s: float
    best_per_round: list = field(default_factory=list)
    certificate: str | None = None

    @property
    def run_trials(self) -> list:
        """The trials that were run (on target)."""
        return [t for t in self.trials if t.on_target]

    @property
    def worst(self) -> list:
        """The trials run, worst first."""
        return sorted(self.run_trials, key=lambda t: t.score)

    @property
    def min_clearance_rad(self) -> float:
        """Smallest clearance of the trials run [rad] (+inf if none was)."""
        return min((t.clearance_rad for t in self.run_trials), default=math.inf)

    def summary(self) -> str:
        ran = self.run_trials
        aim = (f" ({len(ran)} on the {self.certificate} certificate, the others not run)"
               if self.certificate else "")
        head = (f"attack (seed {self.seed}): {len(self.trials)} scenarios{aim} in "
                f"{self.wall_s:.0f} s (1 uniform + {self.rounds} cross-entropy rounds)")
        if not ran:
            return head + "; none was run"
        w = self.worst[0]
        viol = sum(t.clearance_rad < 0 for t in ran)
        fb = sum(t.fallbacks for t in ran)
        return (f"{head}; violations: {viol}; fallback steps: {fb}; smallest clearance "
                f"{self.min_clearance_rad:.3e} rad; worst by the score (clearance less 1 µrad "
                f"per fallback step): {w.clearance_rad:.3e} rad, {w.entry['description']}, "
                f"δt = {w.entry['dt'] * 1e3:g} ms")

    def write(self, path, k: int = 10) -> Path:
        """The ``k`` worst scenarios run as a replayable scenario file."""
        entries = {}
        for i, t in enumerate(self.worst[:k]):
            e = dict(t.entry)
            e["description"] = f"{e['description']}; attack clearance {t.clearance_rad:.3e} rad"
            entries[f"attack-{self.seed}-{i}"] = e
        return write_entries(path, entries, f"worst scenarios found by armguard attack "
                                            f"(seed {self.seed}, {len(self.trials)} tried)")


def evaluate(args) -> Trial:
    """Run the interval guard (default parameters, told any declared uncertainty) on the
    scenario of one point, unless its certificate is not the one aimed at."""
    import scipy.linalg  # noqa: F401 - loaded before numba (see fmu_src/armguard_fmu.py)

    from .runner import build, run
    from .scenarios import scenario_from_entry

    x, t_end, masters, dts, u, noise, target = args
    x = tuple(float(v) for v in x)
    entry = entry_from_unit(x[:len(DIMS)], t_end=t_end, masters=masters, dts=dts)
    if u > 0 or noise:
        entry = uncertain(entry, x[len(DIMS):], u, noise)
    sc = scenario_from_entry("attack", entry)
    ctrl = build(sc, "interval")
    if target is not None and ctrl.certificate != target:
        return Trial(x, entry, math.inf, 0, ctrl.certificate, on_target=False)
    r = run(sc, "interval", ctrl=ctrl)
    m = r.metrics
    clearance = m.min_clearance_rad if m.max_violation_rad == 0 else -m.max_violation_rad
    return Trial(x, entry, float(clearance), int(m.fallbacks), r.certificate)


def attack(n_random: int = 64, rounds: int = 4, population: int = 32, elite: float = 0.2,
           seed: int = 0, t_end: float = 2.0, masters=("gauss-seidel", "jacobi"), dts=DTS,
           jobs: int = 1, progress: bool = True, uncertainty: float = 0.0,
           noise: dict | None = None, certificate: str | None = None) -> AttackResult:
    """Seeded random search then cross-entropy rounds; see the module docstring.

    Parameters
    ----------
    n_random : int       scenarios of the uniform round
    rounds : int         cross-entropy rounds
    population : int     scenarios per round
    elite : float        fraction of all trials the next Gaussian is fitted to
    t_end : float        horizon of each scenario [s]
    jobs : int           worker processes
    uncertainty : float  relative parameter box the true plant is searched in (0: exact)
    noise : dict         ``{"kind", "q" [rad], "dq" [rad/s]}`` measurement noise, or None
    certificate : str    run only the scenarios whose guard builds on this certificate
                         (one of ``guard.guard.CERTIFICATES``); None: all
    """
    for name, v in (("n_random", n_random), ("population", population)):
        if not isinstance(v, int) or v < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
    if not isinstance(rounds, int) or rounds < 0:
        raise ValueError(f"rounds must be an integer >= 0, got {rounds!r}")
    if not 0 < elite <= 1:
        raise ValueError(f"elite must be in (0, 1], got {elite!r}")
    if not (math.isfinite(uncertainty) and 0 <= uncertainty < 1):
        raise ValueError(f"uncertainty must be in [0, 1), got {uncertainty!r}")
    from guard.guard import CERTIFICATES
    if certificate is not None and certificate not in CERTIFICATES:
        raise ValueError(f"certificate must be one of {CERTIFICATES} or None, got {certificate!r}")
    dims = len(DIMS) + (len(PLANT_DIMS) if uncertainty > 0 or noise else 0)
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    trials: list[Trial] = []
    best = []
    bar = None
    if progress:
        try:
            from tqdm import tqdm
            bar = tqdm(total=n_random + rounds * population, desc="attack", unit="scenario")
        except ImportError:  # pragma: no cover
            bar = None
    ex = ProcessPoolExecutor(jobs) if jobs > 1 else None
    try:
        def run_batch(X):
            args = [(x, t_end, tuple(masters), tuple(dts), uncertainty, noise, certificate)
                    for x in X]
            it = ex.map(evaluate, args) if ex else map(evaluate, args)
            for t in it:
                trials.append(t)
                bar and bar.update()
            best.append(min((t.clearance_rad for t in trials if t.on_target), default=math.inf))

        run_batch(rng.random((n_random, dims)))
        for _ in range(rounds):
            # fitted to the trials run (all of them while none is)
            pool = [t for t in trials if t.on_target] or trials
            n_el = max(2, int(math.ceil(elite * len(pool))))
            E = np.array([t.x for t in sorted(pool, key=lambda t: t.score)[:n_el]])
            mu = E.mean(axis=0)
            sd = np.maximum(E.std(axis=0), 0.02)
            run_batch(np.clip(rng.normal(mu, sd, (population, dims)), 0.0, 1.0 - 1e-9))
    finally:
        if ex:
            ex.shutdown()
        bar and bar.close()
    return AttackResult(trials, seed, rounds, time.perf_counter() - t0, best, certificate)
