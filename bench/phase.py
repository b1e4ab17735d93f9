"""Phase-plane pictures in the spirit of the paper's Figs 1–3 (computing kept apart from
drawing: :func:`valid_zone` returns arrays, the report plots them)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from guard.certificate import certify_state, sampled_point
from guard.layout import P_SAMPLES
from guard.dynamics import TwoLinkArm
from guard.guard import IntervalGuard
from guard.oracle import dense_path_torque

__all__ = ["ValidZone", "valid_zone"]


@dataclass(frozen=True)
class ValidZone:
    """Classification of joint-1 states (distance ``e`` to its upper target, speed ``v``
    toward it) with joint 2 held at ``q2``, at rest.

    ``interval``: certified by the interval enclosure; ``sampled``: accepted by N-point
    sampling; ``truth``: the densely sampled path stays within τ_max (reference, not proof).
    """

    e: np.ndarray
    v: np.ndarray
    interval: np.ndarray
    sampled: np.ndarray
    truth: np.ndarray
    n_samples: int


def valid_zone(arm, limits, q2=0.9, v2=0.0, n_e=50, n_v=50, e_max=1.2, v_max=3.0,
               n_samples=5, dt=1e-3) -> ValidZone:
    g = IntervalGuard(arm, limits, dt)
    P = g.P
    Ps = P.copy()
    Ps[P_SAMPLES] = n_samples
    A = TwoLinkArm(arm)
    tmax = np.array(limits.tau_max)
    T = limits.q_max[0] - g.margin - g.stop_margin
    es = np.linspace(e_max / n_e, e_max, n_e)
    vs = np.linspace(v_max / n_v, v_max, n_v)
    I = np.zeros((n_v, n_e), bool)
    S = np.zeros((n_v, n_e), bool)
    R = np.zeros((n_v, n_e), bool)
    for j, v in enumerate(vs):
        for i, e in enumerate(es):
            q1 = T - e
            I[j, i] = certify_state(P, q1, q1, q2, q2, v, v, v2, v2) == 1
            S[j, i] = sampled_point(Ps, q1, q2, v, v2)
            R[j, i] = bool(np.all(dense_path_torque(A, P, (q1, q2), (v, v2), n=600) <= tmax))
    return ValidZone(es, vs, I, S, R, n_samples)
