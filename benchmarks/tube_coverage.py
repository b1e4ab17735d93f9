"""Which randomized arms get a tube under a declared parameter box, and why the others do not
(docs/design.md §11, *Where no tube verifies*).

    python benchmarks/tube_coverage.py [--n 40] [--seed 228] [--uncertainty 0.1]
                                       [--out reports/tube_coverage.json]

Per arm of the sweep's generator (``bench.randomized.random_entries``, the guard told the
box): whether the tube verifies (``P_TOK``); the tube's per-entry shares ``R`` (bounds over
every posture) and the margin of the condition under which a per-joint proportional brake
contracts at all, ``(1 − R11)(1 − R22) − R12 R21`` (a nonnegative 2 × 2 matrix's spectral
radius below 1); the range of the eigenvalues of ``M_p⁻¹ M`` over the box's 64 corners and
61 postures of joint 2's range (a brake contracts in the inertia's norm when ``c`` times the
largest is below 2); the gravity-error bound ``TG`` against the braking box's shape ``w``.
Sampled, for the coordinates a tube could be built in: the same per-entry condition on
``M^½ M_p⁻¹ M^½`` (the shares in the speeds ``M^½ v``), and the gravity error against the
torque slack (the push in torques, not accelerations), and the share of the slack a brake set
in ``M^½ s`` with one box of commands would need to hold it.
The tube is built without its per-cell bounds (``tube_cells=False``): whether a tube exists
is decided before they are searched.
"""
from __future__ import annotations

import argparse
import itertools
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

#: the parameters a declared relative box bounds (:data:`guard.params.RELATIVE_NAMES`)
_BOXED = ("m1", "m2", "lc1", "lc2", "I1", "I2")


def _inertia(a, q2):
    A, B, D = a.model_vector()[:3]
    c = np.cos(q2)
    return A + 2 * B * c, D + B * c, np.full_like(c, D)


def _gravity(a, q1, q2):
    g1, g2 = a.model_vector()[3:]
    c12 = np.cos(q1 + q2)
    return g1 * np.cos(q1) + g2 * c12, g2 * c12


def _root(m11, m12, m22):
    """The entries of ``M^½`` of the 2 × 2 SPD matrices ``M``: ``(M + √det I) / √(tr + 2 √det)``."""
    sq = np.sqrt(m11 * m22 - m12 * m12)
    t = np.sqrt(m11 + m22 + 2 * sq)
    return (m11 + sq) / t, m12 / t, (m22 + sq) / t


def _corners(arm, lo, hi):
    for corner in itertools.product((0, 1), repeat=len(_BOXED)):
        yield replace(arm, **{k: getattr(hi if c else lo, k) for k, c in zip(_BOXED, corner)})


def inertia_ratios(arm, lo, hi, q2) -> dict:
    """Sampled over the corners of the box ``[lo, hi]`` (ArmParams) and the postures ``q2``
    [rad], ``M`` the model's inertia and ``M_p`` a corner plant's:

    - ``eig_min``, ``eig_max``: the least and largest eigenvalue of ``X = M_p⁻¹ M`` (a brake
      contracts in the inertia's norm when ``c`` times the largest is below 2);
    - ``sym_R``: the per-entry shares ``sup |Y − I|`` (R11, R12, R21, R22) of the same
      ratio in symmetric coordinates, ``Y = M^½ M_p⁻¹ M^½`` (similar to ``X``, so the same
      eigenvalues, but symmetric: its entries stay within their range), what the per-entry
      condition of :func:`guard.tube.share_condition` reads for a tube in the speeds
      ``M^½ v`` instead of ``v``.
    """
    m11, m12, m22 = _inertia(arm, q2)
    r11, r12, r22 = _root(m11, m12, m22)
    least, largest = np.inf, 0.0
    sym = np.zeros(4)
    for p in _corners(arm, lo, hi):
        p11, p12, p22 = _inertia(p, q2)
        det = p11 * p22 - p12 * p12
        i11, i12, i22 = p22 / det, -p12 / det, p11 / det
        # X = M_p⁻¹ M (2 × 2 per posture), its eigenvalues from trace and determinant
        x11 = i11 * m11 + i12 * m12
        x12 = i11 * m12 + i12 * m22
        x21 = i12 * m11 + i22 * m12
        x22 = i12 * m12 + i22 * m22
        tr = x11 + x22
        disc = np.sqrt(np.maximum(tr * tr / 4 - (x11 * x22 - x12 * x21), 0.0))
        least = min(least, float((tr / 2 - disc).min()))
        largest = max(largest, float((tr / 2 + disc).max()))
        # Y = M^½ M_p⁻¹ M^½
        y11 = r11 * (i11 * r11 + i12 * r12) + r12 * (i12 * r11 + i22 * r12)
        y12 = r11 * (i11 * r12 + i12 * r22) + r12 * (i12 * r12 + i22 * r22)
        y22 = r12 * (i11 * r12 + i12 * r22) + r22 * (i12 * r12 + i22 * r22)
        sym = np.maximum(sym, [np.abs(y11 - 1).max(), np.abs(y12).max(), np.abs(y12).max(),
                               np.abs(y22 - 1).max()])
    return {"eig_min": least, "eig_max": largest, "sym_R": [float(x) for x in sym]}


def torque_push(arm, lo, hi, lim, n: int = 41) -> dict:
    """The plant's gravity error against the braking authority, sampled over the corners of
    the box and an ``n × n`` grid of postures within the limits (``slack_i = τ_max,i −
    sup |G_i|``, the model's; ``inf`` where a joint has none):

    - ``torque_push``: per joint ``sup |G − G_p|_i / slack_i``, the push in torques (the same
      push seen in accelerations, through ``|M_p⁻¹|``, is what ``gravity_share`` compares with
      the braking box);
    - ``sigma_push``: the share of the slack a brake set in ``σ = M^½ s`` needs to hold it,
      ``τ = h + M^½ u`` with ``u`` in one box ``U`` for every posture (docs/design.md §11): ``U``
      the bounding box of the push ``M^-½ (G − G_p)`` over the postures and plants, the
      share ``max_i (|M^½| U)_i / slack_i`` at the worst posture; below 1, a box-saturated
      brake in those coordinates can hold every plant of the box with the rest to spare.
    """
    q1, q2 = (g.ravel() for g in np.meshgrid(np.linspace(lim.q_min[0], lim.q_max[0], n),
                                             np.linspace(lim.q_min[1], lim.q_max[1], n)))
    g = _gravity(arm, q1, q2)
    slack = np.array([lim.tau_max[i] - np.abs(g[i]).max() for i in range(2)])
    if np.any(slack <= 0):
        return {"torque_push": [float("inf")] * 2, "sigma_push": float("inf")}
    r11, r12, r22 = _root(*_inertia(arm, q2))                     # M^½
    det = r11 * r22 - r12 * r12
    j11, j12, j22 = r22 / det, -r12 / det, r11 / det              # M^-½
    err = np.zeros(2)
    push = np.zeros((2, len(q1)))
    for p in _corners(arm, lo, hi):
        gp = _gravity(p, q1, q2)
        d1, d2 = g[0] - gp[0], g[1] - gp[1]
        err = np.maximum(err, [np.abs(d1).max(), np.abs(d2).max()])
        push = np.maximum(push, np.abs([j11 * d1 + j12 * d2, j12 * d1 + j22 * d2]))
    U = push.max(axis=1)
    need = np.maximum((np.abs(r11) * U[0] + np.abs(r12) * U[1]) / slack[0],
                      (np.abs(r12) * U[0] + np.abs(r22) * U[1]) / slack[1])
    return {"torque_push": [float(x) for x in err / slack], "sigma_push": float(need.max())}


def one(name: str, e: dict) -> dict:
    from guard import layout as L
    from guard.guard import param_vector
    from guard.params import ArmParams, GuardParams, Limits
    from guard.robust import param_box
    from guard.tube import contraction_margin, gravity_shares, share_condition
    arm = ArmParams(**e["arm"])
    lim = Limits(**{k: tuple(v) for k, v in e["limits"].items()})
    gp = GuardParams(**e["guard"])
    P = param_vector(arm, lim, e["dt"], gp, tube_cells=False)
    R = [float(P[f]) for f in (L.P_TR11, L.P_TR12, L.P_TR21, L.P_TR22)]
    lo, hi = param_box(arm, gp)
    ratios = inertia_ratios(arm, lo, hi, np.linspace(lim.q_min[1], lim.q_max[1], 61))
    margin, contracts = contraction_margin(P)
    sym_margin, sym_contracts = share_condition(*ratios["sym_R"])
    return {"name": name, "dt": e["dt"], "master": e["master"], "g": arm.g,
            "tube": bool(P[L.P_TOK]), "R": R, "contraction_margin": margin,
            "contracts": contracts, **ratios, "sym_margin": sym_margin,
            "sym_contracts": sym_contracts, "gravity_share": list(gravity_shares(P)),
            **torque_push(arm, lo, hi, lim)}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, default=40)
    p.add_argument("--seed", type=int, default=228)
    p.add_argument("--uncertainty", type=float, default=0.1)
    p.add_argument("--out", default=str(ROOT / "reports" / "tube_coverage.json"))
    args = p.parse_args()
    if not 0 < args.uncertainty < 1:
        p.error(f"--uncertainty must be in (0, 1), got {args.uncertainty}")
    from tqdm import tqdm

    from bench.randomized import random_entries
    from benchmarks.safety import _commit
    entries = random_entries(args.n, args.seed, uncertainty=args.uncertainty,
                             masters=("gauss-seidel", "jacobi"))
    rows = [one(n, e) for n, e in tqdm(entries.items(), desc="arms")]
    no = [r for r in rows if not r["tube"]]
    shares = [r for r in no if not r["contracts"]]
    vertical = [r for r in no if r["contracts"] and r["g"] > 0]
    upright = [r for r in rows if r["g"] > 0]
    summary = {"arms": len(rows), "tube": len(rows) - len(no),
               "no_tube_shares": len(shares), "no_tube_vertical": len(vertical),
               "no_tube_other": len(no) - len(shares) - len(vertical),
               "tube_despite_shares": sum(r["tube"] and not r["contracts"] for r in rows),
               "eig_min": min(r["eig_min"] for r in rows),
               "eig_max": max(r["eig_max"] for r in rows),
               # sampled: the per-entry condition in symmetric coordinates, and the gravity
               # error over the torque slack (docs/design.md §11, the coordinates of a tube)
               "sym_contracts": sum(r["sym_contracts"] for r in rows),
               "sym_margin_min": min(r["sym_margin"] for r in rows),
               "torque_push_max": max((max(r["torque_push"]) for r in upright), default=0.0),
               "sigma_push_max": max((r["sigma_push"] for r in upright), default=0.0),
               "gravity_share_max": max((max(x for x in r["gravity_share"] if x is not None)
                                         for r in upright), default=0.0)}
    out = {"commit": _commit(), "seed": args.seed, "uncertainty": args.uncertainty,
           "summary": summary, "rows": rows}
    Path(args.out).write_text(json.dumps(out, indent=1))
    for r in rows:
        print(f"{r['name']:16s} tube {'yes' if r['tube'] else 'no ':3s} g {r['g']:4.1f} "
              f"R {'/'.join(f'{x:.2f}' for x in r['R'])} margin {r['contraction_margin']:+.2f} "
              f"eig [{r['eig_min']:.2f}, {r['eig_max']:.2f}] symmetric margin "
              f"{r['sym_margin']:+.2f} torque push {max(r['torque_push']):.2f}")
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
