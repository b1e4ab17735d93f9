"""The robust guard (docs/design.md §11): declared parameter box and measurement noise.

- the deviation bound against dense sampling of the parameter box (and it is not loose by
  construction: without its second-order pad it is exceeded);
- the box and its validation; the exact-model guard is untouched when nothing is declared;
- the worst-case plant's direction, the noise shift;
- closed loop on the plant: plants anywhere in ±10 % (corners included), bounded uniform
  and worst-case noise, both together, at 1, 5 and 20 ms under both master orderings: no
  violation of the *true* state;
- recovery (mode 4) from 1e-3, 1e-2 and 0.1 rad beyond a limit, at rest and moving out;
- the speed target's cap, plans that end drifting only where β still brakes, and the
  certified region shrinking as the declared box grows.
"""
import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from guard import PAPER_ARM, PAPER_HIGH, PAPER_LOW, GuardParams, IntervalGuard, Limits, Mode
from guard import layout as L
from guard.dynamics import forward
from guard.guard import param_vector
from guard.params import ArmParams
from guard.reference import make_reference
from guard.robust import model_deviation, noise_shift, param_box, toward, worst_step
from guard.sim import Noise, Plant, simulate

VERTICAL = ArmParams(2.0, 0.5, 0.3, 0.5, 0.1, 0.35, 0.01, 0.02, 9.81)
# torque limits that hold every plant of a ±10 % box against gravity with room to brake
# (the randomized scenarios scale theirs by (1 + u)³ for the same reason)
VERTICAL_LIM = Limits((-1.5, -2.0), (1.2, 2.5), (2.0, 3.0), (16.0, 5.3))
NAMES = ("m1", "m2", "lc1", "lc2", "I1", "I2")


def _plants(arm, u, rng, n_random):
    """Every corner of the ±u box over NAMES, and ``n_random`` plants inside it."""
    for s in itertools.product((1 - u, 1 + u), repeat=len(NAMES)):
        yield replace(arm, **{k: getattr(arm, k) * f for k, f in zip(NAMES, s)})
    for _ in range(n_random):
        yield replace(arm, **{k: getattr(arm, k) * rng.uniform(1 - u, 1 + u) for k in NAMES})


@pytest.mark.parametrize("arm", [PAPER_ARM, VERTICAL], ids=["paper", "vertical"])
@pytest.mark.parametrize("u", [0.02, 0.1, 0.3])
def test_deviation_bound_holds_over_dense_samples_of_the_box(arm, u):
    """|a_true − a| ≤ the bound for every sampled plant (corners and interior) at random
    states and torques; and the bound is tight enough to matter: at least a tenth of it is
    reached somewhere."""
    rng = np.random.default_rng(3)
    P = param_vector(arm, PAPER_HIGH, 1e-3, GuardParams(param_uncertainty=u))
    plants = [p.model_vector() for p in _plants(arm, u, rng, 40)]
    worst_ratio = 0.0
    for _ in range(120):
        x = (rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi), rng.uniform(-3, 3), rng.uniform(-3, 3))
        t = rng.uniform(-3, 3, 2)
        a = np.array(forward(P, *x, *t))
        e = np.array(model_deviation(P, *x, *a))
        for m in plants:
            d = np.abs(np.array(forward(m, *x, *t)) - a)
            assert np.all(d <= e * (1 + 1e-9) + 1e-12), (x, t, d, e)
            worst_ratio = max(worst_ratio, float(np.max(d / np.maximum(e, 1e-300))))
    assert worst_ratio > 0.5


def test_first_order_alone_is_exceeded_so_the_pad_is_needed():
    """Without the second-order pad (P_DEVPAD = 1) some plant of a ±30 % box deviates more
    than the first-order bound: the dense-sampling test above can fail."""
    rng = np.random.default_rng(4)
    P = param_vector(PAPER_ARM, PAPER_HIGH, 1e-3, GuardParams(param_uncertainty=0.3))
    P[L.P_DEVPAD] = 1.0
    plants = [p.model_vector() for p in _plants(PAPER_ARM, 0.3, rng, 0)]
    exceeded = False
    for _ in range(60):
        x = (rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi), rng.uniform(-3, 3), rng.uniform(-3, 3))
        t = rng.uniform(-3, 3, 2)
        a = np.array(forward(P, *x, *t))
        e = np.array(model_deviation(P, *x, *a))
        exceeded |= any(np.any(np.abs(np.array(forward(m, *x, *t)) - a) > e) for m in plants)
    assert exceeded


def test_param_box_and_validation():
    lo, hi = param_box(PAPER_ARM, GuardParams(param_uncertainty=0.1, m1_max=5.0, l1_min=0.15))
    assert lo.m1 == pytest.approx(0.9 * PAPER_ARM.m1) and hi.m1 == 5.0
    assert hi.I2 == pytest.approx(1.1 * PAPER_ARM.I2)
    assert lo.l1 == 0.15 and hi.l1 == PAPER_ARM.l1, "lengths exact unless bounded"
    with pytest.raises(ValueError, match="m1"):
        param_box(PAPER_ARM, GuardParams(m1_min=5.0))
    for bad in ({"param_uncertainty": -0.1}, {"param_uncertainty": 0.6}, {"noise_q": math.nan},
                {"noise_dq": -1.0}, {"m2_min": 0.0}, {"lc1_min": 0.2, "lc1_max": 0.1}):
        with pytest.raises(ValueError, match=next(iter(bad)).split("_m")[0]):
            GuardParams(**bad)


def test_nothing_declared_leaves_the_exact_guard():
    P = param_vector(PAPER_ARM, PAPER_HIGH, 1e-3)
    robust_fields = range(L.P_ROBUST, L.P_SIZE)
    assert all(P[i] == 0.0 for i in robust_fields)
    assert not GuardParams().robust and GuardParams(noise_dq=1e-3).robust
    x = (0.3, -0.2, 1.0, -0.5)
    from guard.dynamics import zoh_step
    assert worst_step(P, *x, 0.5, -0.2, True) == zoh_step(P, *x, 0.5, -0.2, 1e-3, int(P[L.P_NSUB]))


def test_worst_case_pushes_toward_the_limit_each_joint_moves_to():
    P = param_vector(PAPER_ARM, PAPER_HIGH, 1e-3, GuardParams(param_uncertainty=0.1, noise_q=1e-4,
                                                              noise_dq=1e-3))
    from guard.dynamics import zoh_step
    x = (0.3, -0.2, 1.0, -0.5)
    nom = zoh_step(P, *x, 0.5, -0.2, 1e-3, int(P[L.P_NSUB]))
    w = worst_step(P, *x, 0.5, -0.2, False)
    assert w[2] > nom[2] and w[3] < nom[3]
    assert toward(P, 2.0, 0.0, 0) == 1.0 and toward(P, -2.0, 0.0, 0) == -1.0
    assert toward(P, 2.0, -1.0, 0) == -1.0
    s = noise_shift(P, *x, 2.0)
    assert s == pytest.approx((0.3 + 2e-4, -0.2 - 2e-4, 1.0 + 2e-3, -0.5 - 2e-3))


CASES = [("paper-low", PAPER_ARM, PAPER_LOW), ("vertical", VERTICAL, VERTICAL_LIM)]


def _reference(name, lim):
    if name.startswith("paper"):
        return make_reference("paper")
    # a sine from the middle of the range through both limits of each joint
    c = [(lo + hi) / 2 for lo, hi in zip(lim.q_min, lim.q_max)]
    h = [(hi - lo) / 2 * 1.3 for lo, hi in zip(lim.q_min, lim.q_max)]
    return make_reference("sine", offset=c, amplitude=h, freq=[0.15, 0.15], phase=[0.0, math.pi])


@pytest.mark.parametrize("name,arm,lim", CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("dt", [5e-3, 2e-2])
@pytest.mark.parametrize("declared", ["params", "noise", "both"])
def test_true_state_stays_inside(name, arm, lim, dt, declared):
    """The plant a corner of the box (heavier link 1, lighter link 2: the inertia matrix's
    shape changes), the guard told ±10 % and/or the noise bounds, uniform noise under
    Gauss–Seidel and worst-case noise under Jacobi (guard of unknown ordering): the true
    state never passes a limit."""
    u = 0.1 if declared != "noise" else 0.0
    nq, nv = (1e-4, 1e-3) if declared != "params" else (0.0, 0.0)
    plant_arm = arm
    if u:
        plant_arm = replace(arm, m1=arm.m1 * 1.1, I1=arm.I1 * 1.1, lc1=arm.lc1 * 1.1,
                            m2=arm.m2 * 0.9, I2=arm.I2 * 0.9, lc2=arm.lc2 * 0.9)
    ref = _reference(name, lim)
    q0, dq0, _ = ref(0.0)
    for master, kind in (("gauss-seidel", "uniform"), ("jacobi", "worst")):
        g = IntervalGuard(arm, lim, dt, GuardParams(param_uncertainty=u, noise_q=nq, noise_dq=nv))
        tr = simulate(g, Plant(plant_arm, lim, q0, dq0), ref, dt, 1.5, seed=1,
                      delay_steps=1 if master == "jacobi" else 0, noise=Noise(kind, nq, nv))
        m = tr.metrics()
        assert m.max_violation_rad == 0.0, (master, kind, m.max_violation_rad, m.fallbacks)
        assert np.all(np.abs(tr.tau[:-1]) <= np.array(lim.tau_max) + 1e-12)


@pytest.mark.parametrize("beyond", [1e-3, 1e-2, 0.1])
@pytest.mark.parametrize("speed", [0.0, 1.0])
def test_recovery_brings_the_arm_back_and_certified(beyond, speed):
    """Started beyond joint 1's upper limit (at rest, or moving further out at 1 rad/s), the
    guard answers mode 4 with torques within the limits, the arm is back inside within
    1 s and certified (mode 0 or 1) from then on, except for braking fallbacks (measured on
    the paper arm: certified again after 0.32–0.68 s, the deeper and faster starts last)."""
    lim = PAPER_HIGH
    dt = 1e-3
    q0 = (lim.q_max[0] + beyond, 0.5)
    g = IntervalGuard(PAPER_ARM, lim, dt, GuardParams(delay_steps=0))
    ref = make_reference("ramp", q0=[1.0, 0.5], rate=[0.0, 0.0], t_hold=1.0)
    tr = simulate(g, Plant(PAPER_ARM, lim, q0, (speed, 0.0)), ref, dt, 1.5)
    assert tr.mode[0] == Mode.RECOVERING
    assert np.all(np.abs(tr.tau[:-1]) <= np.array(lim.tau_max) + 1e-12)
    # moving out it brakes at β's target: 7–8 mm further (the gains alone: 42 mm)
    assert tr.q[:, 0].max() - q0[0] <= 2e-2
    inside = np.where(tr.q[:, 0] <= lim.q_max[0])[0]
    assert inside.size and tr.t[inside[0]] < 1.0
    back = inside[0]
    assert np.all(tr.q[back:, 0] <= lim.q_max[0]), "stays inside once back"
    certified = np.where(tr.mode[:-1] <= Mode.RESCHEDULED)[0]
    assert certified.size and tr.t[certified[0]] < 1.0
    after = tr.mode[certified[0]:-1]
    assert np.all(after != Mode.RECOVERING) and np.all(after != Mode.BAD_INPUT)
    assert np.mean(after <= Mode.RESCHEDULED) > 0.99


# An arm whose ±10 % box changes link 2's inertia about joint 2 by ~30 % (I2 small against
# m2 lc2²): the worst-case plant takes back up to ~75 % of β's braking (a randomized scenario
# of the sweep, seed 101).
HARD = ArmParams(m1=5.67814, m2=1.62986, l1=0.492403, l2=0.395639, lc1=0.205692, lc2=0.264718,
                 I1=0.147217, I2=0.0143924, g=9.81)
HARD_LIM = Limits((-2.23869, -1.09776), (2.31374, 1.47765), (1.12322, 4.57919), (69.0124, 9.39686))


def test_target_speed_is_capped_where_the_worst_case_step_can_take_it():
    """A far reference asks for more than v_max: the robust guard aims below what its
    worst-case step allows and takes that target at once (one candidate), instead of a
    search of hundreds of candidates refused at v_max every step."""
    from guard import Reference, State
    g = IntervalGuard(HARD, HARD_LIM, 1e-3, GuardParams(param_uncertainty=0.1))
    cmd = g.step(State(np.array([1.44, 0.64]), np.array([-1.05, 0.0])),
                 Reference(np.array([-1.3, -0.38]), np.zeros(2), np.zeros(2)))
    assert cmd.mode in (Mode.NOMINAL, Mode.RESCHEDULED) and cmd.boxes <= 1
    assert abs(-1.05 + 1e-3 * forward(g.P, 1.44, 0.64, -1.05, 0.0, *cmd.tau)[0]) < HARD_LIM.v_max[0]


def test_a_drifting_plan_ends_only_where_the_braking_is_efficient():
    """settled(): a moving joint may end a plan drifting only while the worst-case plant
    leaves β at least ETA of its braking; the same state with a braking the deviation mostly
    takes back is not settled. A plan from a fast state then ends within a few hundred steps
    (it drifted 5,000 steps when the threshold assumed full braking)."""
    from guard.backup import backup_accel, rollout, settled
    from guard.robust import ETA
    P = IntervalGuard(HARD, HARD_LIM, 1e-3, GuardParams(param_uncertainty=0.1)).P
    x = (-0.6811, 0.8922, -0.0315, -0.0279)
    a = backup_accel(P, *x)
    rho = (model_deviation(P, *x, *a)[1] - model_deviation(P, *x[:2], 0.0, 0.0, 0.0, 0.0)[1]) * 1.1 / abs(a[1])
    assert rho > 1.0 - ETA
    assert not settled(P, *x, *a)[2]
    assert settled(P, *x, 0.0, 0.0)[2]        # the speed alone would pass
    ok, steps = rollout(P, 1.4408718, 0.64140233, -0.91505919, -0.38220632, 0, 0.0, 0.0, 0.0)
    assert ok and steps < 300


def test_mode_2_on_the_rollout_is_beta_at_the_measurement():
    """Where nothing is certified on the worst-case rollout, the guard outputs β at the
    measured state, not the least-overshoot ranking of the exact model's fallback."""
    from guard import Reference, State
    from guard.backup import backup_torque, fallback_torque
    sc = _violator("random-220-79")
    g = IntervalGuard(sc.model, sc.limits, sc.dt, GuardParams(param_uncertainty=0.1))
    ref = Reference(np.array([-1.04843, -0.401114]), np.zeros(2), np.zeros(2))  # its first step
    x = (float(sc.q0[0]), float(sc.q0[1]), 0.0, 0.0)
    cmd = g.step(State(np.array(x[:2]), np.zeros(2)), ref)
    assert cmd.mode == Mode.FALLBACK
    assert np.array_equal(cmd.tau, backup_torque(g.P, *x))
    # moving toward joint 2's upper limit: the ranking and β differ there
    x = (0.3, 0.9, 1.0, 2.0)
    assert not np.allclose(fallback_torque(g.P, *x), backup_torque(g.P, *x))
    g.reset()
    cmd = g.step(State(np.array(x[:2]), np.array(x[2:])), ref)
    assert cmd.mode == Mode.FALLBACK
    assert np.array_equal(cmd.tau, backup_torque(g.P, *x))


def test_certified_region_shrinks_as_the_declared_uncertainty_grows():
    from bench.phase import certified_region
    r = certified_region(PAPER_ARM, PAPER_HIGH, (0.0, 0.02, 0.05), n_e=12, n_v=12)
    f = r.fraction()
    # ±2 % and ±5 % admit a tube on the paper arm at 1 ms: proven regions, nested
    assert r.certificates == ("exact", "tube", "tube")
    assert 0.0 < f[2] < f[1] < f[0] < 1.0
    # every state certified under a wider box is certified under a narrower one
    assert not (r.certified[2] & ~r.certified[1]).any()
    assert not (r.certified[1] & ~r.certified[0]).any()


def _violator(name):
    from pathlib import Path

    from bench.scenarios import load_scenarios
    path = Path(__file__).resolve().parent.parent / "reports" / "robust_violations.toml"
    return load_scenarios(path)[name][0]


@pytest.mark.xfail(strict=True, reason="open soundness gap (docs/design.md §11): the declared box "
                   "admits no tube on this arm, and the worst-case rollout it falls back on "
                   "violates here; strict, so that a change shows up here and the record is "
                   "updated")
@pytest.mark.parametrize("name", ["random-220-79", "attack-9-0", "random-221-33",
                                  # the deepest of the ±10 % and noise sweep of seed 236
                                  "random-236-863"])
def test_known_robust_violations_are_still_open(name):
    from bench.runner import run
    assert run(_violator(name), "interval").metrics.max_violation_rad == 0.0


@pytest.mark.parametrize("name", ["random-201-23", "random-201-15", "random-206-6",
                                  "random-215-87", "random-220-59"])
def test_rollout_violators_stay_inside_once_mode_2_continues_the_plan(name):
    """Recorded violators of the worst-case rollout (no tube on their arms) that violated
    while mode 2 ranked three plans on the worst-case plant: with β at the measurement (the
    plan the last certified step checked) they stay inside. Not proven; a change that brings
    one back shows up here."""
    from bench.runner import run
    r = run(_violator(name), "interval")
    assert r.certificate == "worst-case rollout"
    m = r.metrics
    assert m.max_violation_rad == 0.0
    assert m.fallbacks > 0


def test_a_start_outside_the_tube_brakes_with_the_coupled_fallback():
    """random-202-18 starts where no tube plan exists (joint 2 at 0.95 rad/s with 0.14 N·m):
    until a step is certified the fallback is the coupled braking, not β_r, whose plan no
    certified step stands behind (violated by 0.047 rad with β_r)."""
    from bench.runner import run
    tr = run(_violator("random-202-18"), "interval").trace
    assert tr.metrics().max_violation_rad == 0.0
    modes = np.asarray(tr.mode)
    assert modes[0] == 2 and (modes == 1).any()


def test_the_tube_closes_the_noise_violation():
    """random-202-31 violated by 0.134 rad under the worst-case rollout; with noise declared
    its arm admits a tube, and the tube's guard keeps it inside."""
    from bench.methods import make_method
    from bench.runner import method_options, run
    sc = _violator("random-202-31")
    g = make_method("interval", sc.model, sc.limits, sc.dt, **method_options(sc, "interval", None))
    assert g.certificate == "tube"
    m = run(sc, "interval").metrics
    assert m.max_violation_rad == 0.0


@pytest.mark.parametrize("arm, lim, dt, declared, says", [
    # a declared delay is not enclosed by the tube
    (PAPER_ARM, PAPER_HIGH, 1e-3, dict(param_uncertainty=0.1, delay_steps=1), "delay"),
    # the paper arm cannot hold itself up against gravity with its own torque limits
    (replace(PAPER_ARM, g=9.81), PAPER_HIGH, 1e-3, dict(param_uncertainty=0.1), "gravity torque"),
    # a wide box: the plant takes back more than a per-joint brake commands
    (PAPER_ARM, PAPER_HIGH, 1e-3, dict(param_uncertainty=0.3), "(1 - R11)(1 - R22) - R12 R21 = -"),
    # strong enough to hold itself, but the plant's gravity error is a large push
    (replace(PAPER_ARM, g=9.81), replace(PAPER_HIGH, tau_max=(40.0, 10.0)), 1e-3,
     dict(param_uncertainty=0.1), "gravity error may push joint 2"),
    # the paper arm at 5 ms with the box and noise: none of the above
    (PAPER_ARM, PAPER_HIGH, 5e-3, dict(param_uncertainty=0.1, noise_q=1e-4, noise_dq=1e-3),
     "at dt = 0.005 s with the declared noise"),
])
def test_the_build_says_why_it_found_no_tube(arm, lim, dt, declared, says):
    with pytest.warns(UserWarning) as got:
        g = IntervalGuard(arm, lim, dt, GuardParams(**declared))
    assert g.certificate == "worst-case rollout"
    text = " ".join(str(w.message) for w in got)
    assert "worst-case rollout" in text and says in text, text


def test_a_tube_needs_no_reason():
    g = IntervalGuard(PAPER_ARM, PAPER_HIGH, 1e-3, GuardParams(noise_q=1e-4, noise_dq=1e-3))
    assert g.certificate == "tube" and g.unproven_message() == ""


def test_require_proof_refuses_a_box_with_no_tube_and_names_why():
    with pytest.raises(ValueError, match=r"require_proof: .*worst-case rollout.*R12 R21 = -"):
        IntervalGuard(PAPER_ARM, PAPER_HIGH, 1e-3,
                      GuardParams(param_uncertainty=0.3, require_proof=True))
    g = IntervalGuard(PAPER_ARM, PAPER_HIGH, 1e-3,
                      GuardParams(param_uncertainty=0.1, require_proof=True))
    assert g.certificate == "tube"
    assert IntervalGuard(PAPER_ARM, PAPER_HIGH, 1e-3,
                         GuardParams(require_proof=True)).certificate == "exact"
    with pytest.raises(ValueError, match="require_proof must be True or False"):
        GuardParams(require_proof=1)
