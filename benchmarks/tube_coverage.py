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


def eigen_range(arm, lo, hi, q2) -> tuple[float, float]:
    """Least and largest eigenvalue of ``M_p⁻¹ M`` over the corners of the box ``[lo, hi]``
    (ArmParams) and the postures ``q2`` [rad], ``M`` the model's inertia."""
    def inertia(a):
        A, B, D = a.model_vector()[:3]
        c = np.cos(q2)
        return A + 2 * B * c, D + B * c, np.full_like(c, D)
    m11, m12, m22 = inertia(arm)
    least, largest = np.inf, 0.0
    for corner in itertools.product((0, 1), repeat=len(_BOXED)):
        p = replace(arm, **{k: getattr(hi if c else lo, k) for k, c in zip(_BOXED, corner)})
        p11, p12, p22 = inertia(p)
        det = p11 * p22 - p12 * p12
        # X = M_p⁻¹ M (2 × 2 per posture), its eigenvalues from trace and determinant
        x11 = (p22 * m11 - p12 * m12) / det
        x12 = (p22 * m12 - p12 * m22) / det
        x21 = (p11 * m12 - p12 * m11) / det
        x22 = (p11 * m22 - p12 * m12) / det
        tr = x11 + x22
        disc = np.sqrt(np.maximum(tr * tr / 4 - (x11 * x22 - x12 * x21), 0.0))
        least = min(least, float((tr / 2 - disc).min()))
        largest = max(largest, float((tr / 2 + disc).max()))
    return least, largest


def one(name: str, e: dict) -> dict:
    from guard import layout as L
    from guard.guard import param_vector
    from guard.params import ArmParams, GuardParams, Limits
    from guard.robust import param_box
    from guard.tube import contraction_margin, gravity_shares
    arm = ArmParams(**e["arm"])
    lim = Limits(**{k: tuple(v) for k, v in e["limits"].items()})
    gp = GuardParams(**e["guard"])
    P = param_vector(arm, lim, e["dt"], gp, tube_cells=False)
    R = [float(P[f]) for f in (L.P_TR11, L.P_TR12, L.P_TR21, L.P_TR22)]
    lo, hi = param_box(arm, gp)
    least, largest = eigen_range(arm, lo, hi, np.linspace(lim.q_min[1], lim.q_max[1], 61))
    margin, contracts = contraction_margin(P)
    return {"name": name, "dt": e["dt"], "master": e["master"], "g": arm.g,
            "tube": bool(P[L.P_TOK]), "R": R, "contraction_margin": margin,
            "contracts": contracts, "eig_min": least, "eig_max": largest,
            "gravity_share": list(gravity_shares(P))}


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
    summary = {"arms": len(rows), "tube": len(rows) - len(no),
               "no_tube_shares": len(shares), "no_tube_vertical": len(vertical),
               "no_tube_other": len(no) - len(shares) - len(vertical),
               "tube_despite_shares": sum(r["tube"] and not r["contracts"] for r in rows),
               "eig_min": min(r["eig_min"] for r in rows),
               "eig_max": max(r["eig_max"] for r in rows)}
    out = {"commit": _commit(), "seed": args.seed, "uncertainty": args.uncertainty,
           "summary": summary, "rows": rows}
    Path(args.out).write_text(json.dumps(out, indent=1))
    for r in rows:
        print(f"{r['name']:16s} tube {'yes' if r['tube'] else 'no ':3s} g {r['g']:4.1f} "
              f"R {'/'.join(f'{x:.2f}' for x in r['R'])} margin {r['contraction_margin']:+.2f} "
              f"eig [{r['eig_min']:.2f}, {r['eig_max']:.2f}]")
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
