"""Sound bounds on the plant's deviation over a parameter box (guard/enclosure.py).

- every bound holds against dense sampling: the box's corners and interior plants, at
  postures over the whole range, with the true (numpy) inverse;
- the interval evaluation contains the exact value, computed in rational arithmetic
  (``fractions.Fraction``) at the same plant and posture: outward rounding is not skipped;
- the bounds are tight (within a few per cent of the sampled supremum), so the tube is not
  paying for slack;
- on the paper arm, the sound bounds let the tube verify where the padded first-order
  bound did not (±10 %, unknown ordering, 1 to 20 ms).
"""
import itertools
from dataclasses import replace
from fractions import Fraction

import numpy as np
import pytest

from guard import PAPER_ARM, PAPER_HIGH, GuardParams
from guard import enclosure as E
from guard import layout as L
from guard.dynamics import mass_matrix
from guard.guard import param_vector
from guard.params import ArmParams, Limits
from guard.robust import param_box

NAMES = ("m1", "m2", "lc1", "lc2", "I1", "I2")
GRAVITY_ARM = ArmParams(m1=2.3, m2=1.1, l1=0.32, l2=0.25, lc1=0.14, lc2=0.13, I1=0.021, I2=0.0065,
                        g=9.81)
GRAVITY_LIMITS = Limits(q_min=(-1.2, -2.4), q_max=(1.5, 1.9))


def _plants(arm, lo, hi, rng, n):
    names = NAMES + ("l1",)
    out = [replace(arm, **{k: (getattr(lo, k) if b else getattr(hi, k)) for k, b in zip(names, s)})
           for s in itertools.product((0, 1), repeat=len(names))]
    for _ in range(n):
        out.append(replace(arm, **{k: rng.uniform(getattr(lo, k), getattr(hi, k)) for k in names}))
    return out


def _M(p, q2):
    m11, m12, m22 = mass_matrix(p.model_vector(), q2)
    return np.array([[m11, m12], [m12, m22]])


def _sampled(arm, lim, lo, hi, rng, n_plants=60, n_q=25):
    """Sampled suprema of every quantity of E.KINDS."""
    sup = dict.fromkeys(E.KINDS, 0.0)
    plants = _plants(arm, lo, hi, rng, n_plants)
    _, b0, _, g10, g20 = arm.model_vector()
    for q2 in np.linspace(lim.q_min[1], lim.q_max[1], n_q):
        s = np.sin(q2)
        M = _M(arm, q2)
        Mi = np.linalg.inv(M)
        sup["MI11"] = max(sup["MI11"], abs(Mi[0, 0]))
        sup["MI12"] = max(sup["MI12"], abs(Mi[0, 1]))
        sup["MI22"] = max(sup["MI22"], abs(Mi[1, 1]))
        for p in plants:
            Mp = _M(p, q2)
            Pi = np.linalg.inv(Mp)
            R = Pi @ (M - Mp)
            for i, j in itertools.product(range(2), range(2)):
                sup[f"R{i + 1}{j + 1}"] = max(sup[f"R{i + 1}{j + 1}"], abs(R[i, j]))
            sup["PMI11"] = max(sup["PMI11"], abs(Pi[0, 0]))
            sup["PMI12"] = max(sup["PMI12"], abs(Pi[0, 1]))
            sup["PMI22"] = max(sup["PMI22"], abs(Pi[1, 1]))
            # Coriolis: the deviation per V² at the worst speeds of the unit box
            db = b0 - p.model_vector()[1]
            for v1, v2 in ((1, 1), (1, -1), (-1, 1), (0, 1), (1, 0)):
                dh = db * s * np.array([-(2 * v1 * v2 + v2 * v2), v1 * v1])
                dev = np.abs(Pi @ dh)
                sup["C1"] = max(sup["C1"], dev[0])
                sup["C2"] = max(sup["C2"], dev[1])
            if arm.g > 0:
                _, _, _, p1, p2 = p.model_vector()
                for q1 in np.linspace(lim.q_min[0], lim.q_max[0], 9):
                    dg = np.array([(g10 - p1) * np.cos(q1) + (g20 - p2) * np.cos(q1 + q2),
                                   (g20 - p2) * np.cos(q1 + q2)])
                    dev = np.abs(Pi @ dg)
                    sup["G1"] = max(sup["G1"], dev[0])
                    sup["G2"] = max(sup["G2"], dev[1])
    return sup


BOXES = [
    (PAPER_ARM, PAPER_HIGH, GuardParams(param_uncertainty=0.1)),
    (PAPER_ARM, PAPER_HIGH, GuardParams(param_uncertainty=0.02)),
    (GRAVITY_ARM, GRAVITY_LIMITS, GuardParams(param_uncertainty=0.05, l1_min=0.31, l1_max=0.335)),
    (GRAVITY_ARM, GRAVITY_LIMITS, GuardParams(m2_min=0.9, m2_max=1.6, I1_max=0.03)),
]


@pytest.fixture(scope="module", params=range(len(BOXES)), ids=lambda i: f"box{i}")
def box(request):
    arm, lim, gp = BOXES[request.param]
    lo, hi = param_box(arm, gp)
    bounds = E.deviation_bounds(arm, lo, hi, lim.q_min, lim.q_max)
    sampled = _sampled(arm, lim, lo, hi, np.random.default_rng(request.param))
    return arm, lim, lo, hi, bounds, sampled


def test_every_bound_holds_against_dense_sampling(box):
    *_, bounds, sampled = box
    for k in E.KINDS:
        assert sampled[k] <= bounds[k], f"{k}: sampled {sampled[k]:.6g} above the bound {bounds[k]:.6g}"


def test_the_bounds_are_tight(box):
    # the shares R and the Coriolis terms the tube's contraction rests on within 5 % (plus a
    # hair for quantities that vanish) of what sampling finds; |M⁻¹| (it scales only the
    # small torque-error term) within 10 %, the search's budget runs out first there;
    # gravity within 30 % (its coefficient m1 lc1 is bounded apart from J1 = I1 + m1 lc1²: a
    # superset of the box). The sampled value is itself a little below the supremum, so
    # this checks quality, not soundness
    arm, *_, bounds, sampled = box
    for k in E.KINDS:
        if k in ("G1", "G2") and arm.g == 0:
            assert bounds[k] == 0.0
            continue
        f = 1.3 if k[0] == "G" else 1.1 if "MI" in k else 1.05
        assert bounds[k] <= f * sampled[k] + 1e-9 * max(bounds.values()), (
            f"{k}: bound {bounds[k]:.6g} against sampled {sampled[k]:.6g}")


def _exact_R(arm, p, c):
    """``M_p⁻¹ (M − M_p)`` in rational arithmetic at the rational ``c``."""
    def M(x):
        F = Fraction
        a = F(x.I1) + F(x.I2) + F(x.m1) * F(x.lc1) ** 2 + F(x.m2) * (F(x.l1) ** 2 + F(x.lc2) ** 2)
        b = F(x.m2) * F(x.l1) * F(x.lc2)
        d = F(x.I2) + F(x.m2) * F(x.lc2) ** 2
        return [[a + 2 * b * c, d + b * c], [d + b * c, d]]
    # the kernels' model is the floats of model_vector(): use exactly those
    a0, b0, d0, _, _ = (Fraction(float(v)) for v in arm.model_vector())
    Mm = [[a0 + 2 * b0 * c, d0 + b0 * c], [d0 + b0 * c, d0]]
    Mp = M(p)
    det = Mp[0][0] * Mp[1][1] - Mp[0][1] * Mp[1][0]
    inv = [[Mp[1][1] / det, -Mp[0][1] / det], [-Mp[1][0] / det, Mp[0][0] / det]]
    D = [[Mm[i][j] - Mp[i][j] for j in range(2)] for i in range(2)]
    return [[inv[i][0] * D[0][j] + inv[i][1] * D[1][j] for j in range(2)] for i in range(2)]


def test_the_interval_evaluation_contains_the_exact_value():
    # a box one part in 10¹² around a plant and a posture: the enclosure must hold the
    # rational value there, so no rounding went the wrong way
    arm = PAPER_ARM
    rng = np.random.default_rng(7)
    a0, b0, d0, g10, g20 = arm.model_vector()
    for _ in range(200):
        p = replace(arm, **{k: getattr(arm, k) * rng.uniform(0.9, 1.1) for k in NAMES})
        q2 = rng.uniform(-2.0, 2.0)
        eps = 1e-12
        J1 = p.I1 + p.m1 * p.lc1 ** 2
        X = np.array([J1 * (1 - eps), J1 * (1 + eps), p.m2 * (1 - eps), p.m2 * (1 + eps),
                      p.l1 * (1 - eps), p.l1 * (1 + eps), p.lc2 * (1 - eps), p.lc2 * (1 + eps),
                      p.I2 * (1 - eps), p.I2 * (1 + eps), 0.0, 0.0, q2 - eps, q2 + eps, 0.0, 0.0])
        C = np.array([E.dn(a0 - d0), E.up(a0 - d0), b0, d0, 0.0, 0.0, 0.0, 0.0, 0.0])
        out = np.empty((len(E.KINDS), 2))
        E._evaluate(X, C, out, -1)
        # the plant as the box's centre sees it: J1 carried by I1 with m1 lc1² as given
        R = _exact_R(arm, p, Fraction(float(np.cos(q2))))
        for k, (i, j) in enumerate(itertools.product(range(2), range(2))):
            lo, hi = out[k]
            assert Fraction(lo) <= R[i][j] <= Fraction(hi), f"R{i + 1}{j + 1}"
            # and the enclosure is narrow at a point
            assert hi - lo <= 1e-9 * (1 + abs(float(R[i][j])))


def test_sound_bounds_let_the_tube_verify_at_ten_percent():
    # the padded first-order bound (×1.5 at ±10 %) left the paper arm without a tube; the
    # sound bounds (the supremum within ~1 %) and a gentler β_r give one at every δt, in
    # both orderings
    for dt in (0.001, 0.005, 0.02):
        P = param_vector(PAPER_ARM, PAPER_HIGH, dt, GuardParams(param_uncertainty=0.1))
        assert P[L.P_TOK] == 1.0, dt
        assert P[L.P_TCB] < 0.25, "one step late at ±10 % needs a gentler brake"
    # and the bounds written are the enclosure's
    lo, hi = param_box(PAPER_ARM, GuardParams(param_uncertainty=0.1))
    en = E.deviation_bounds(PAPER_ARM, lo, hi, PAPER_HIGH.q_min, PAPER_HIGH.q_max)
    assert P[L.P_TR21] == en["R21"] and P[L.P_TC2] == en["C2"]


@pytest.mark.parametrize("k", [0, 2])
def test_the_tube_bounds_per_cell_of_joint_2_hold_against_dense_sampling(k):
    """The tube's bounds per cell of joint 2's range (``P_TQ``, :func:`guard.tube.postures`)
    hold against sampling over that cell (corners and interior plants, q1 over its whole
    range), its plant factor times the model's ``|M⁻¹|`` bounds the plants' and, being
    local, they are below the bound over every posture where the inertia couples least.
    A guard with a tube carries them (one without keeps the bound over every posture)."""
    from guard import tube as T
    arm, lim, gp = BOXES[k]
    P = param_vector(arm, lim, 0.001, gp)
    lo, hi = param_box(arm, gp)
    whole = dict(T._coefficients(P, arm, lo, hi)["whole"])  # a copy: the cache keeps its own
    cells = T._cell_coefficients(P, arm, lo, hi, whole)
    whole["FM"] = P[L.P_TFM]
    stored = [[P[L.P_TQ[c, j]] for j in range(len(L.CELL_FIELDS))] for c in range(L.TUBE_CELLS)]
    if P[L.P_TOK]:
        assert np.array_equal(stored, cells)
    else:
        assert all(row == [whole[n] for n in L.CELL_FIELDS] for row in stored)
    edges = np.linspace(lim.q_min[1], lim.q_max[1], L.TUBE_CELLS + 1)
    rng = np.random.default_rng(3)
    below = 0
    for c in (0, 3, L.TUBE_CELLS // 2, L.TUBE_CELLS - 1):
        cell = Limits(q_min=(lim.q_min[0], edges[c]), q_max=(lim.q_max[0], edges[c + 1]))
        sampled = _sampled(arm, cell, lo, hi, rng, n_plants=20, n_q=9)
        got = dict(zip(L.CELL_FIELDS, cells[c]))
        for name in L.CELL_FIELDS[:-1]:
            assert sampled[name] <= got[name] <= whole[name], (c, name, sampled[name], got[name])
        for j in ("11", "12", "22"):
            assert sampled["PMI" + j] <= got["FM"] * got["MI" + j], (c, j)
        below += got["R21"] < 0.5 * whole["R21"]
    assert below >= 1


def test_a_deviation_that_is_zero_is_bounded_at_once(monkeypatch):
    # Noise declared, no parameter box: every deviation is zero and its bound is rounding.
    # The relative stopping test alone never met it, and each search spent its whole budget.
    evaluated = []
    real = E._evaluate_all

    def counting(boxes, C, k, hi, lo):
        evaluated.append(len(boxes))
        return real(boxes, C, k, hi, lo)

    monkeypatch.setattr(E, "_evaluate_all", counting)
    qmin, qmax = PAPER_HIGH.q_min, PAPER_HIGH.q_max
    got = E.deviation_bounds(PAPER_ARM, PAPER_ARM, PAPER_ARM, qmin, qmax, tol=0.02, budget=10_000)
    for name in ("R11", "R12", "R21", "R22", "C1", "C2"):
        assert 0.0 <= got[name] <= E.ABS_TOL
    quick = sum(evaluated)
    evaluated.clear()
    monkeypatch.setattr(E, "ABS_TOL", 0.0)
    E.deviation_bounds(PAPER_ARM, PAPER_ARM, PAPER_ARM, qmin, qmax, tol=0.02, budget=10_000)
    assert sum(evaluated) > 10 * quick    # each zero quantity spent the budget
    monkeypatch.undo()
    # and with a box the bounds are those of the relative test: the slack is far below them
    box = param_box(PAPER_ARM, GuardParams(param_uncertainty=0.1))
    with_slack = E.deviation_bounds(PAPER_ARM, *box, qmin, qmax, tol=0.02, budget=10_000)
    monkeypatch.setattr(E, "ABS_TOL", 0.0)
    monkeypatch.setattr(E, "_evaluate_all", real)
    without = E.deviation_bounds(PAPER_ARM, *box, qmin, qmax, tol=0.02, budget=10_000)
    assert all(abs(with_slack[k] - without[k]) <= 1e-9 * max(1.0, without[k]) for k in without)
