"""The interval guard end to end on the plant, and its Python API."""
import dataclasses
import math

import numpy as np
import pytest

from bench.runner import WorkRecorder
from guard import (PAPER_ARM, PAPER_HIGH, PAPER_LOW, Command, GuardParams, IntervalGuard, Mode,
                   Reference, State)
from guard.reference import PaperReference
from guard.sim import Plant, simulate

LIMITS = {"paper-high": PAPER_HIGH, "paper-low": PAPER_LOW}


def run(name, dt, params=None, delay_steps=0, arm=PAPER_ARM):
    lim = LIMITS[name]
    ref = PaperReference()
    g = IntervalGuard(arm, lim, dt, params)
    q0, dq0, _ = ref(0.0)
    return simulate(g, Plant(arm, lim, q0, dq0), ref, dt, 5.0, delay_steps=delay_steps)


@pytest.fixture(scope="module")
def runs_1ms():
    return {n: run(n, 1e-3) for n in LIMITS}


# Thresholds: measured 1.6e-5 and 1.3e-4 rad; about 3x headroom.
@pytest.mark.parametrize("name,excess", [("paper-high", 5e-5), ("paper-low", 5e-4)])
def test_paper_scenarios_1ms_safe_and_tracking(runs_1ms, name, excess):
    tr = runs_1ms[name]
    m = tr.metrics()
    assert m.max_violation_rad == 0.0 and m.violation_steps == 0
    tau = tr.tau[:-1]
    assert np.all(np.abs(tau) <= np.array(LIMITS[name].tau_max) * (1 + 1e-12))
    assert m.excess_rms_rad <= excess
    assert m.fallbacks == 0, "every applied torque must be certified"
    assert m.interventions > 100, "the guard must actually have had to act"


@pytest.mark.parametrize("name", sorted(LIMITS))
def test_no_chattering_after_leaving_the_limit(runs_1ms, name):
    tr = runs_1ms[name]
    # the goal is at most 5 flips/s on the paper scenarios; measured 3.6 (paper-high) and
    # 1.6 (paper-low) since the search aims under the braking curve (5.6 and 1.6 before)
    assert tr.metrics().chatter <= 5.0
    late = tr.t >= 1.6
    # torque sign flips every step would show as alternating signs: count them directly
    tau = tr.tau[late][:-1, 0]
    big = np.abs(tau) > 0.05 * LIMITS[name].tau_max[0]
    alternations = np.sum((np.sign(tau[1:]) != np.sign(tau[:-1])) & big[1:] & big[:-1])
    assert alternations < 10


@pytest.mark.parametrize("dt", [2e-3, 5e-3, 1e-2, 2e-2])
@pytest.mark.parametrize("name", sorted(LIMITS))
def test_zero_violations_across_control_periods(name, dt):
    tr = run(name, dt)
    assert tr.metrics().max_violation_rad == 0.0
    assert np.all(np.abs(tr.tau[:-1]) <= np.array(LIMITS[name].tau_max) * (1 + 1e-12))


def test_delay_compensation_keeps_a_jacobi_loop_safe():
    m = run("paper-high", 1e-3, GuardParams(delay_steps=1), delay_steps=1).metrics()
    assert m.max_violation_rad == 0.0


@pytest.mark.parametrize("dt", [1e-3, 2e-3, 5e-3, 1e-2, 2e-2])
@pytest.mark.parametrize("name", sorted(LIMITS))
def test_default_parameters_are_safe_under_a_jacobi_master(name, dt):
    """delay_steps left at its default (unknown master), torque applied one step late."""
    m = run(name, dt, delay_steps=1).metrics()
    assert m.max_violation_rad == 0.0 and m.fallbacks == 0


@pytest.mark.parametrize("world,expected", [(0, 0), (1, 2)])
def test_master_ordering_is_identified_from_the_measurements(world, expected):
    lim = LIMITS["paper-high"]
    ref = PaperReference()
    g = IntervalGuard(PAPER_ARM, lim, 1e-3)
    assert g.timing == 1
    q0, dq0, _ = ref(0.0)
    simulate(g, Plant(PAPER_ARM, lim, q0, dq0), ref, 1e-3, 0.05, delay_steps=world)
    assert g.timing == expected
    g.reset()
    assert g.timing == 1


def test_noise_keeps_both_timings_certified():
    """With measurement noise far above the gap between the two predictions, nothing is
    ruled out: the guard keeps certifying for both timings."""
    lim = LIMITS["paper-high"]
    ref = PaperReference()
    g = IntervalGuard(PAPER_ARM, lim, 1e-3)
    q0, dq0, _ = ref(0.0)
    simulate(g, Plant(PAPER_ARM, lim, q0, dq0), ref, 1e-3, 0.05, noise_std=1e-3, delay_steps=1)
    assert g.timing == 1


def test_guard_memory_round_trips_and_rejects_malformed_state():
    g = IntervalGuard(PAPER_ARM, PAPER_HIGH, 1e-3)
    ref = PaperReference()
    q0, dq0, _ = ref(0.0)
    simulate(g, Plant(PAPER_ARM, PAPER_HIGH, q0, dq0), ref, 1e-3, 0.02)
    mem = g.memory()
    h = IntervalGuard(PAPER_ARM, PAPER_HIGH, 1e-3)
    h.restore(mem)
    assert h.memory() == mem
    with pytest.raises(ValueError, match="timing"):
        h.restore({**mem, "timing": 7})
    with pytest.raises(ValueError, match="last"):
        h.restore({**mem, "last": [math.nan, 0.0]})


def test_bad_inputs_give_mode_3_and_defined_output():
    g = IntervalGuard(PAPER_ARM, PAPER_HIGH, 1e-3)
    ref = Reference(np.zeros(2), np.zeros(2), np.zeros(2))
    c = g.step(State(np.array([math.nan, 0.0]), np.zeros(2)), ref)
    assert c.mode == Mode.BAD_INPUT and np.all(c.tau == 0) and "non-finite" in c.note
    # beyond a limit but physically possible: recovery (mode 4), driven back inside
    c = g.step(State(np.array([3.0, 0.0]), np.array([1.0, 0.0])), ref)
    assert c.mode == Mode.RECOVERING and "q1" in c.note
    assert np.all(np.abs(c.tau) <= np.array(PAPER_HIGH.tau_max))
    assert c.tau[0] < 0, "brakes a joint moving up"
    c = g.step(State(np.zeros(2), np.array([0.0, 5.0])), ref)
    assert c.mode == Mode.RECOVERING and "dq2" in c.note
    # impossible: mode 3, braking toward rest
    c = g.step(State(np.array([2.0944 + 1.5, 0.0]), np.array([1.0, 0.0])), ref)
    assert c.mode == Mode.BAD_INPUT and "q1" in c.note and c.tau[0] < 0
    c = g.step(State(np.zeros(2), np.array([0.0, 10.0])), ref)
    assert c.mode == Mode.BAD_INPUT and "dq2" in c.note
    c = g.step(State(np.zeros(2), np.zeros(2)), Reference(np.array([math.inf, 0]), np.zeros(2), np.zeros(2)))
    assert c.mode == Mode.BAD_INPUT
    c = g.step(State(np.zeros(2), np.zeros(2)), ref)
    assert c.mode == Mode.NOMINAL


def test_deterministic_and_nominal_passes_far_from_limits():
    g = IntervalGuard(PAPER_ARM, PAPER_HIGH, 1e-3)
    st = State(np.array([0.1, 0.2]), np.array([0.5, -0.3]))
    ref = Reference(np.array([0.12, 0.18]), np.array([0.5, -0.3]), np.zeros(2))
    a, b = g.step(st, ref), g.step(st, ref)
    assert np.array_equal(a.tau, b.tau) and a.mode == b.mode == Mode.NOMINAL
    assert np.allclose(a.tau, g.nominal(st.q, st.dq, ref))


def test_external_nominal_torque_is_used():
    g = IntervalGuard(PAPER_ARM, PAPER_HIGH, 1e-3)
    st = State(np.array([0.1, 0.2]), np.zeros(2))
    c = g.step(st, Reference(st.q, np.zeros(2), np.zeros(2), tau_nom=np.array([0.3, -0.1])))
    assert np.allclose(c.tau, [0.3, -0.1]) and c.mode == Mode.NOMINAL


def test_api_hygiene_frozen_records_and_clear_errors():
    for cls in (Command, State, Reference, GuardParams):
        assert dataclasses.is_dataclass(cls) and cls.__dataclass_params__.frozen
        # dataclasses always get a generated docstring (the signature): require a real one
        assert cls.__doc__ and not cls.__doc__.startswith(cls.__name__ + "("), cls
    with pytest.raises(ValueError, match="kp"):
        GuardParams(kp=0.0)
    with pytest.raises(ValueError, match="objective"):
        GuardParams(objective="fast")
    with pytest.raises(ValueError, match="dt"):
        IntervalGuard(PAPER_ARM, PAPER_HIGH, -1.0)
    import guard
    for n in guard.__all__:
        obj = getattr(guard, n)
        if isinstance(obj, type):
            assert obj.__doc__ and not obj.__doc__.startswith(n + "("), n


def test_numba_cache_folder_is_shared_with_child_processes_not_nested():
    import os
    import subprocess
    import sys
    here = os.environ["NUMBA_CACHE_DIR"]
    out = subprocess.run([sys.executable, "-c", "import os, guard; print(os.environ['NUMBA_CACHE_DIR'])"],
                         capture_output=True, text=True, check=True).stdout.strip()
    assert out == here
    assert os.path.dirname(here) == os.environ["ARMGUARD_NUMBA_ROOT"]


def test_numba_cache_is_keyed_by_content_not_by_path(tmp_path):
    """A copy of ``guard`` at another path, its files newer, loads what the first compiled
    (``guard/_cache.py``): an FMU's extracted copy finds the cache it ships."""
    import os
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    import guard
    code = ("import sys, guard; from pathlib import Path; "
            "assert Path(guard.__file__).parent.parent == Path(sys.argv[1]), guard.__file__; "
            "from guard.dynamics import mass_matrix; import numpy as np; "
            "from guard.guard import param_vector; from guard import PAPER_ARM, PAPER_HIGH; "
            "mass_matrix(param_vector(PAPER_ARM, PAPER_HIGH, 1e-3), 0.3); "
            "print(sum(mass_matrix.stats.cache_misses.values()), "
            "sum(mass_matrix.stats.cache_hits.values()))")
    src = Path(guard.__file__).parent
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH")}
    env["ARMGUARD_NUMBA_ROOT"] = str(tmp_path / "cache")
    counts = []
    for name in ("a", "b"):
        shutil.copytree(src, tmp_path / name / "guard", ignore=shutil.ignore_patterns("__pycache__"))
        out = subprocess.run([sys.executable, "-c", code, str(tmp_path / name)], cwd=tmp_path / name,
                             env=env, capture_output=True, text=True, check=True).stdout.split()
        counts.append(tuple(map(int, out)))
    assert counts == [(1, 0), (0, 1)]


@pytest.mark.parametrize("limits", [PAPER_HIGH, PAPER_LOW])
def test_one_call_path_equals_step_raw(limits):
    """``step_inputs`` (the FMU's path: one compiled call when there is nothing to classify,
    remember or predict first) gives ``step_raw``'s torques, modes, boxes, notes and memory on
    a closed loop that identifies the ordering, meets a non-finite and a beyond-limit
    measurement, and recovers."""
    from guard.guard import fill_reference
    from guard.layout import R_SIZE
    a = IntervalGuard(PAPER_ARM, limits, 1e-3)
    b = IntervalGuard(PAPER_ARM, limits, 1e-3)
    ref = PaperReference()
    plant = Plant(PAPER_ARM, limits, ref(0.0)[0], ref(0.0)[1])
    r = np.zeros(R_SIZE)
    fast = modes = 0
    seen = set()
    for k in range(2500):
        q, dq, ddq = ref(1e-3 * k)
        x = (float(plant.q[0]), float(plant.q[1]), float(plant.dq[0]), float(plant.dq[1]))
        if k == 1200:
            x = (math.nan, x[1], x[2], x[3])
        if k == 1500:
            x = (limits.q_max[0] + 0.01, x[1], 0.5, x[3])
        fill_reference(r, *q, *dq, *ddq, 1e-3)
        ra = a.step_raw(*x, r)
        fast += not (b._recovering or b._pending or b.timing == 1)
        rb = b.step_inputs(*x, *map(float, (*q, *dq, *ddq)))
        assert ra[:6] == rb[:6] and ra[7] == rb[7], k
        assert a.memory() == b.memory(), k
        seen.add(ra[2])
        plant.step(ra[:2], 1e-3)
    assert fast > 2000 and {0, 1, 3, 4} <= seen, (fast, seen)


def test_fast_path_equals_the_record_api():
    """``step_raw`` (the FMU's path) and ``step`` give the same torques, modes and memory."""
    from guard.guard import fill_reference
    from guard.layout import R_SIZE
    a = IntervalGuard(PAPER_ARM, PAPER_LOW, 1e-3)
    b = IntervalGuard(PAPER_ARM, PAPER_LOW, 1e-3)
    ref = PaperReference()
    r = np.zeros(R_SIZE)
    rng = np.random.default_rng(3)
    for k in range(40):
        q, dq, ddq = ref(0.03 * k)
        q = np.clip(q + rng.normal(0, 0.01, 2), -2.09, 2.09)
        c = a.step(State(q, dq), Reference(q, dq, ddq))
        fill_reference(r, *q, *dq, *ddq, 1e-3)
        t1, t2, mode, boxes, *_ = b.step_raw(float(q[0]), float(q[1]), float(dq[0]), float(dq[1]), r)
        assert (t1, t2, mode, boxes) == (c.tau[0], c.tau[1], int(c.mode), c.boxes)
    assert a.memory() == b.memory()
    t1, t2, mode, *_, note = b.step_raw(math.nan, 0.0, 0.0, 0.0, r)
    assert mode == 3 and "non-finite" in note and (t1, t2) == (0.0, 0.0)


@pytest.mark.parametrize("params", [None, GuardParams(noise_q=1e-4, noise_dq=1e-3),
                                    GuardParams(param_uncertainty=0.05)],
                         ids=["exact", "noise", "params"])
def test_warmup_covers_every_specialization(params):
    """After ``warmup()`` no step meets a numba signature it has not loaded: a new one costs
    a cache load (~50 ms) or a compile inside a step (a real-time host misses its deadline)."""
    import importlib
    import warnings

    from numba.core.registry import CPUDispatcher

    mods = [importlib.import_module(f"guard.{m}")
            for m in ("search", "backup", "robust", "tube", "dynamics", "certificate", "guard")]

    def signatures():
        return {(m.__name__, k): len(v.signatures) for m in mods for k, v in vars(m).items()
                if isinstance(v, CPUDispatcher)}

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        g = IntervalGuard(PAPER_ARM, PAPER_HIGH, 2e-3, params)
    g.warmup()
    ref = PaperReference()
    q0, dq0, _ = ref(0.0)
    # the guard alone: the plant's own kernels are not the guard's business
    plant = Plant(PAPER_ARM, PAPER_HIGH, q0, dq0)
    plant.tip()
    before = signatures()
    simulate(g, plant, ref, 2e-3, 0.6, delay_steps=1)
    new = {k: (before.get(k, 0), n) for k, n in signatures().items() if n != before.get(k, 0)}
    assert not new, f"specializations met after warmup: {new}"


@pytest.mark.parametrize("params", [GuardParams(), GuardParams(noise_q=1e-4, noise_dq=1e-3)],
                         ids=["exact", "noise"])
def test_kernel_input_check_agrees_with_classify_inputs(params):
    """The step's compiled input check says "ok" exactly where classify_inputs does (the
    guard words a reason only for the others), on states around every threshold."""
    import warnings

    from guard import layout as L
    from guard.guard import (IMPOSSIBLE_POSITION, IMPOSSIBLE_SPEED, SPEED_TOLERANCE,
                             classify_inputs)
    from guard.search import inputs_ok
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        g = IntervalGuard(PAPER_ARM, PAPER_HIGH, 1e-3, params)
    lim = PAPER_HIGH
    rng = np.random.default_rng(3)
    r = np.zeros(L.R_SIZE)
    edges_q = [lim.q_max[0] + x for x in (0.0, 0.5 * params.noise_q, params.noise_q, 2e-4,
                                         IMPOSSIBLE_POSITION, 2.0)] + [np.nan, np.inf]
    edges_v = [lim.v_max[0] * (1 + SPEED_TOLERANCE) + params.noise_dq + x
               for x in (-1e-9, 0.0, 1e-9)] + [IMPOSSIBLE_SPEED * lim.v_max[0] * 1.01, -np.inf]
    kinds = set()
    for k in range(600):
        q = rng.uniform(np.array(lim.q_min) - 0.01, np.array(lim.q_max) + 0.01)
        v = rng.uniform(-1.02, 1.02, 2) * np.array(lim.v_max)
        if k % 3 == 0:
            q[0] = edges_q[k % len(edges_q)]
        if k % 5 == 0:
            v[0] = edges_v[k % len(edges_v)]
        kind, _ = classify_inputs(q, v, lim, params.noise_q, params.noise_dq)
        kinds.add(kind)
        fast = inputs_ok(g.P, q[0], q[1], v[0], v[1], r, 0.0, 0.0, IMPOSSIBLE_POSITION,
                         IMPOSSIBLE_SPEED, SPEED_TOLERANCE)
        assert fast == (kind == "ok"), (q, v, kind)
    assert kinds == {"ok", "recover", "bad"}
    r[L.R_DQ1] = np.nan
    assert not inputs_ok(g.P, 0.0, 0.0, 0.0, 0.0, r, 0.0, 0.0, IMPOSSIBLE_POSITION,
                         IMPOSSIBLE_SPEED, SPEED_TOLERANCE)


def test_branch_and_bound_returns_only_certified_points_that_beat_its_bound(runs_1ms):
    # The line search's objective bounds the branch-and-bound (guard_kernel): what it then
    # returns must be certified and better, and it must not search more than unbounded.
    from guard.dynamics import zoh_step
    from guard.layout import P_NSUB, P_DT
    from guard.search import _branch_and_bound, certify_box, corrections, initial_box, step_context
    g = IntervalGuard(PAPER_ARM, PAPER_HIGH, 1e-3)
    P = g.P
    tr = runs_1ms["paper-high"]
    n = len(tr.mode)
    steps = [k for k in range(n) if tr.mode[k] == Mode.RESCHEDULED][::40]
    assert len(steps) >= 20
    tried = improved = 0
    for k in steps:
        q1, q2, v1, v2 = tr.q[k][0], tr.q[k][1], tr.dq[k][0], tr.dq[k][1]
        s = step_context(P, q1, q2, v1, v2, np.zeros(2))
        zn = zoh_step(P, q1, q2, v1, v2, tr.tau[k][0], tr.tau[k][1], P[P_DT], int(P[P_NSUB]))
        cq, cv = corrections(P, s, tr.tau[k][0], tr.tau[k][1], zn)
        lo1, hi1, lo2, hi2, nonempty = initial_box(P, s, cq, cv)
        if not nonempty:
            continue
        for wt1, wt2 in ((hi1 + 0.1, hi2 + 0.1), (lo1 - 0.1, hi2 + 0.1), (hi1 + 0.1, lo2 - 0.1)):
            found, b1, b2, best, nb = _branch_and_bound(P, s, cq, cv, lo1, hi1, lo2, hi2, wt1, wt2,
                                                        False, 0.0, 0.0, np.inf, 0)
            if not found:
                continue
            tried += 1
            assert certify_box(P, s, b1, b1, b2, b2, cq, cv) == 1
            # bounded by a worse objective than its own answer: it must still find one better
            # than the bound, certified; bounded by its own, anything it returns is better
            for beat in (4.0 * best + 1e-6, best):
                f2, c1, c2, best2, nb2 = _branch_and_bound(P, s, cq, cv, lo1, hi1, lo2, hi2,
                                                           wt1, wt2, False, 0.0, 0.0, np.inf, 0, beat)
                assert nb2 <= nb
                if f2:
                    assert best2 < beat and certify_box(P, s, c1, c1, c2, c2, cq, cv) == 1
                    improved += beat > best
    assert tried >= 20 and improved >= 1


def test_the_braking_curve_deceleration_is_the_largest_one_joint_alone_realizes():
    # braking_curve aims each joint under sqrt(2 D d), D from _one_joint_decel: the joint
    # braking at D with the other's acceleration held at zero must be within both torque
    # limits, and 1 % more must not be (else the curve is not the one-joint curve).
    from guard.dynamics import bias, mass_matrix
    from guard.search import _one_joint_decel
    P = IntervalGuard(PAPER_ARM, PAPER_LOW, 1e-3).P
    tm = np.array(PAPER_LOW.tau_max)
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(400):
        q = rng.uniform(-2.0, 2.0, 2)
        v = rng.uniform(-3.0, 3.0, 2)
        m11, m12, m22 = mass_matrix(P, q[1])
        M = np.array([[m11, m12], [m12, m22]])
        h = np.array(bias(P, q[0], q[1], v[0], v[1]))
        for i in range(2):
            j = 1 - i
            for sign in (1.0, -1.0):
                d = _one_joint_decel(M[i, i], M[i, j], h[i], h[j], tm[i], tm[j], sign)
                a = np.zeros(2)
                if d <= 0.0:
                    # cannot brake alone: no curve; then no deceleration at all is realizable
                    a[i] = -sign * 1e-3
                    assert np.any(np.abs(M @ a + h) > tm * (1 + 1e-9)) or d > -1e-9
                    continue
                a[i] = -sign * d
                assert np.all(np.abs(M @ a + h) <= tm * (1 + 1e-9))
                a[i] = -sign * d * 1.01
                assert np.any(np.abs(M @ a + h) > tm)
                checked += 1
    assert checked > 1000


def test_a_coupled_stop_does_not_sacrifice_the_other_joint():
    # random-2, 1 ms: joint 1 stops at its lower limit while joint 2 moves at 1.08 rad/s.
    # Aimed without the braking curve, the guard ran nominal until only torques braking
    # joint 2 by ~190 rad/s² were certified: joint 2 fell 2.5e-2 rad behind, excess 1.96e-4
    # rad (5.7x the QP's 3.45e-5). Measured with the curve: 3.8e-5 rad.
    from bench.scenarios import load_scenarios
    sc = next(s for s in load_scenarios()["random-2"] if s.dt == 1e-3)
    ref = sc.reference
    g = IntervalGuard(sc.model, sc.limits, sc.dt)
    tr = simulate(g, Plant(sc.arm, sc.limits, sc.q0, sc.dq0), ref, sc.dt, sc.t_end)
    m = tr.metrics()
    assert m.max_violation_rad == 0.0 and m.fallbacks == 0
    assert m.excess_rms_rad <= 1e-4
    # joint 2 is never more than 5 mrad off its reference (it fell 2.5e-2 rad behind before)
    err2 = np.abs(tr.q[:, 1] - tr.q_ref[:, 1])
    assert err2.max() < 5e-3


def _accel(g, q, dq, tau):
    from guard.dynamics import forward
    return np.array(forward(g.P, q[0], q[1], dq[0], dq[1], tau[0], tau[1]))


def test_recovery_moves_the_joint_inside_and_brakes_one_past_its_curve():
    """Mode 4 (docs/design.md §11): joint 2 measured just beyond its limit is brought back
    while joint 1, far inside and at rest, moves toward its reference (it used to be braked
    to rest); joint 1 already too fast to stop alone gets β's coordinated braking; joint 2
    moving out fast brakes at least at β's target (the gains alone: 8 rad/s² at 0.2 rad/s)."""
    from guard import layout as L
    from guard.backup import backup_torque
    lim = PAPER_HIGH
    g = IntervalGuard(PAPER_ARM, lim, 1e-3)
    up = Reference(np.array(lim.q_max) + 1.0, np.zeros(2), np.zeros(2))
    q = np.array([0.0, lim.q_max[1] + 2e-4])
    c = g.step(State(q, np.zeros(2)), up)
    a = _accel(g, q, np.zeros(2), c.tau)
    assert c.mode == Mode.RECOVERING and a[0] > 1.0 and a[1] < 0.0, a
    # joint 1 at 2 rad/s 5 mm from its limit: no joint stops alone from there
    g.reset()
    q = np.array([lim.q_max[0] - 5e-3, lim.q_max[1] + 2e-4])
    dq = np.array([2.0, 0.0])
    c = g.step(State(q, dq), up)
    assert c.mode == Mode.RECOVERING
    assert np.allclose(c.tau, backup_torque(g.P, q[0], lim.q_max[1] - g.P[L.P_MHARD], *dq))
    g.reset()
    q = np.array([0.0, lim.q_max[1] + 2e-4])
    dq = np.array([0.0, 0.2])
    c = g.step(State(q, dq), up)
    a = _accel(g, q, dq, c.tau)
    # β's target −c v/δt = −50 rad/s², or as near as the torque limits allow
    hardest = min(_accel(g, q, dq, (s1 * lim.tau_max[0], s2 * lim.tau_max[1]))[1]
                  for s1 in (-1, 1) for s2 in (-1, 1))
    assert c.mode == Mode.RECOVERING and a[1] <= max(-50.0, hardest) * (1 - 1e-9), (a, hardest)


def test_undeclared_noise_recovery_keeps_tracking_without_chatter():
    """paper-high with Gaussian noise σ = 1e-4 rad the guard is not told of (the library's
    ``noise`` scenario): the arm hugs the limits and is read beyond them 38 % of the time.
    Braking the joint inside during recovery froze joint 1 2.7e-2 rad short of its target
    (excess 7.6e-3 rad) and flipped the torque at 37 /s between modes 1 and 4; measured
    now: excess -7.9e-5 rad, 22.8 flips/s, violation 7.1e-4 rad (it was 1.2e-3: a violation
    is expected here, the noise is not declared)."""
    from bench.runner import run as bench_run
    from bench.scenarios import get_scenario
    m = bench_run(get_scenario("noise", 1e-3), "interval").trace.metrics()
    assert m.excess_rms_rad <= 1e-3
    assert m.chatter <= 30.0
    assert m.max_violation_rad <= 1.2e-3


@pytest.mark.parametrize("world", ["exact", "tube"])
def test_a_work_bound_caps_every_decision_and_every_step_stays_certified(world):
    """``GuardParams.max_plan_steps``: no decision spends more plan steps on new actions than
    the bound, the bound binds (the same loop unbounded spends more), and every step is still
    certified (no mode 2: a chained step ends on the backup's own torque, checked in full)
    and inside the limits. Paper-low at 1 ms, whose plans run to hundreds of steps."""
    extra = {} if world == "exact" else {"param_uncertainty": 0.05}
    ref = PaperReference()
    q0, dq0, _ = ref(0.0)
    runs = {}
    for cap in (0, 150):
        g = IntervalGuard(PAPER_ARM, PAPER_LOW, 1e-3, GuardParams(max_plan_steps=cap, **extra))
        assert g.certificate == world
        rec = WorkRecorder(g)
        tr = simulate(rec, Plant(PAPER_ARM, PAPER_LOW, q0, dq0), ref, 1e-3, 2.5)
        runs[cap] = (np.array(rec.work), tr.metrics(), tr)
    free, bounded = runs[0][0], runs[150][0]
    assert free[:, 0].max() > 150, "the bound must bind somewhere for the test to mean anything"
    assert bounded[:, 0].max() <= 150
    m, tr = runs[150][1], runs[150][2]
    assert m.max_violation_rad == 0.0 and m.violation_steps == 0
    assert np.all(np.abs(tr.tau[:-1]) <= np.array(PAPER_LOW.tau_max) * (1 + 1e-12))
    if world == "exact":
        assert m.fallbacks == 0, "every applied torque must be certified"
    # (under a tube a mode-2 step is β_r continuing the plan the last certified step
    # covered, which the bound leaves as it is)


@pytest.mark.parametrize("delay", [0, 1])
def test_a_work_bound_that_never_binds_changes_nothing_and_leaves_the_parameters(delay):
    """The counting and the horizon cut are transparent: a bound no decision reaches gives
    the unbounded guard's torques and modes to the bit, under either master ordering, and
    the parameter vector is the same after the run as before (the cut is restored); a bound
    that binds leaves it the same too."""
    ref = PaperReference()
    q0, dq0, _ = ref(0.0)
    out = {}
    for cap in (0, 10**9, 150):
        g = IntervalGuard(PAPER_ARM, PAPER_LOW, 1e-3, GuardParams(max_plan_steps=cap))
        before = g.P.copy()
        tr = simulate(g, Plant(PAPER_ARM, PAPER_LOW, q0, dq0), ref, 1e-3, 2.0, delay_steps=delay)
        assert np.array_equal(g.P, before)
        assert tr.metrics().max_violation_rad == 0.0
        out[cap] = tr
    assert np.array_equal(out[0].tau, out[10**9].tau, equal_nan=True)
    assert np.array_equal(out[0].mode, out[10**9].mode)
    assert not np.array_equal(out[0].tau, out[150].tau, equal_nan=True)


def test_a_work_bound_is_checked():
    for bad in (-1, 1.5, "10", True):
        with pytest.raises(ValueError, match="max_plan_steps"):
            GuardParams(max_plan_steps=bad)
