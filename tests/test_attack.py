"""The adversary: a quick `armguard attack`, replay of what it writes, and the pinned
regression set of the worst scenarios found so far (docs/design.md §7)."""
import math
from pathlib import Path

import pytest

from bench.attack import attack
from bench.randomized import DIMS, PLANT_DIMS
from bench.runner import run
from bench.scenarios import load_scenarios

REGRESSION = Path(__file__).with_name("data") / "regression_scenarios.toml"


@pytest.fixture(scope="module")
def quick_attack():
    return attack(n_random=6, rounds=1, population=4, seed=5, t_end=1.0, jobs=1, progress=False)


def test_quick_attack_finds_no_violation_and_no_fallback(quick_attack):
    res = quick_attack
    assert len(res.trials) == 10 and len(res.best_per_round) == 2
    # the cross-entropy round searches near the worst: the best-so-far never increases
    assert res.best_per_round[1] <= res.best_per_round[0]
    assert res.min_clearance_rad >= 0.0, res.summary()
    assert all(t.fallbacks == 0 for t in res.trials), res.summary()
    assert {t.entry["master"] for t in res.trials} <= {"gauss-seidel", "jacobi"}


def test_attack_is_seeded_and_its_worst_cases_replay(quick_attack, tmp_path):
    again = attack(n_random=6, rounds=0, population=1, seed=5, t_end=1.0, jobs=1, progress=False)
    assert [t.x for t in again.trials] == [t.x for t in quick_attack.trials[:6]]
    path = quick_attack.write(tmp_path / "worst.toml", k=2)
    lib = load_scenarios(path)
    assert len(lib) == 2
    worst = quick_attack.worst[0]
    m = run(lib["attack-5-0"][0], "interval").metrics
    assert m.min_clearance_rad == pytest.approx(worst.clearance_rad, abs=1e-12)


def test_attack_rejects_bad_arguments():
    with pytest.raises(ValueError, match="population"):
        attack(population=0)
    with pytest.raises(ValueError, match="elite"):
        attack(elite=1.5)


@pytest.mark.parametrize("name", sorted(load_scenarios(REGRESSION)))
def test_pinned_regression_scenarios_stay_safe(name):
    sc = load_scenarios(REGRESSION)[name][0]
    m = run(sc, "interval").metrics
    assert m.max_violation_rad == 0.0 and m.violation_steps == 0
    assert m.fallbacks == 0


def test_attack_searches_the_plant_inside_the_declared_box():
    """With declared uncertainty six more axes place the true plant in the box; the guard is
    told the box and the noise, and the master adds worst-case noise."""
    noise = {"kind": "worst", "q": 1e-4, "dq": 1e-3}
    res = attack(n_random=2, rounds=1, population=2, seed=7, t_end=0.5, jobs=1, progress=False,
                 uncertainty=0.1, noise=noise)
    assert len(res.trials) == 4
    for t in res.trials:
        assert len(t.x) == len(DIMS) + len(PLANT_DIMS)
        e = t.entry
        assert e["guard"] == {"param_uncertainty": 0.1, "noise_q": 1e-4, "noise_dq": 1e-3}
        assert e["noise"] == noise
        for j, k in enumerate(PLANT_DIMS):
            lo, hi = sorted((e["arm"][k] * 0.9, e["arm"][k] * 1.1))
            assert lo * (1 - 1e-8) <= e["plant"][k] <= hi * (1 + 1e-8)
    assert res.worst[0].clearance_rad >= 0.0, res.summary()
    with pytest.raises(ValueError, match="uncertainty"):
        attack(uncertainty=1.0)


def test_attack_aimed_at_the_tube_runs_only_tube_scenarios_and_searches_among_them():
    """``certificate="tube"``: a scenario whose guard falls back on the rollout is recorded,
    not run, and neither scores nor steers; every scenario run was on the tube."""
    from bench.runner import build
    from bench.scenarios import scenario_from_entry

    res = attack(n_random=6, rounds=1, population=3, seed=3, t_end=0.3, jobs=1, progress=False,
                 uncertainty=0.1, certificate="tube")
    assert len(res.trials) == 9 and res.certificate == "tube"
    ran, skipped = res.run_trials, [t for t in res.trials if not t.on_target]
    assert ran and skipped, res.summary()   # the seed draws both kinds of arm
    for t in ran:
        assert t.certificate == "tube" and math.isfinite(t.clearance_rad)
    for t in skipped:
        assert t.certificate == "worst-case rollout" and t.score == math.inf
        assert t.fallbacks == 0 and t.clearance_rad == math.inf
    # the claim is the guard's own: rebuilt from the recorded table, the same certificate
    for t in ran[:1] + skipped[:1]:
        assert build(scenario_from_entry("x", t.entry), "interval").certificate == t.certificate
    assert res.worst == sorted(ran, key=lambda t: t.score)
    assert res.min_clearance_rad == min(t.clearance_rad for t in ran)
    assert res.best_per_round[-1] == res.min_clearance_rad
    assert f"{len(ran)} on the tube certificate" in res.summary()
    assert res.min_clearance_rad >= 0.0, res.summary()
    with pytest.raises(ValueError, match="certificate"):
        attack(certificate="proof")
