"""Phase-plane pictures in the spirit of the paper's Figs 1–3 (computing kept apart from
drawing: :func:`valid_zone` returns arrays, the report plots them)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from guard.certificate import certify_state, sampled_point
from guard.layout import P_SAMPLES
from guard.dynamics import TwoLinkArm
from guard.backup import rollout
from guard.guard import IntervalGuard
from guard.params import GuardParams
from guard.robust import noise_shift
from guard.tube import tube_plan
from guard.oracle import dense_path_torque

__all__ = ["ValidZone", "valid_zone", "CertifiedRegion", "certified_region"]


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


@dataclass(frozen=True)
class CertifiedRegion:
    """Where the guard can certify a state, per declared uncertainty.

    Joint-1 states at distance ``e`` [rad] (shape (n_e,)) below its upper limit moving
    toward it at ``v`` [rad/s] (shape (n_v,)), joint 2 at rest at ``q2``. ``certified[k]``
    (shape (n_v, n_e), bool) marks the states whose braking plan the guard built with
    ``param_uncertainty = uncertainties[k]`` (and the noise bounds) certifies: the set the
    guard keeps the arm in shrinks as the declared uncertainty grows. ``certificates[k]`` is
    the guard's :attr:`guard.IntervalGuard.certificate` there: where the declared box admits
    a tube the region is proven, where it does not it is the worst-case rollout's, which is
    not (docs/design.md §11).
    """

    e: np.ndarray
    v: np.ndarray
    uncertainties: tuple
    certified: np.ndarray
    noise_q: float
    noise_dq: float
    certificates: tuple = ()

    def fraction(self) -> np.ndarray:
        """Share of the grid certified, per uncertainty (shape (K,))."""
        return self.certified.reshape(len(self.uncertainties), -1).mean(axis=1)


def certified_region(arm, limits, uncertainties=(0.0, 0.05, 0.1, 0.2), q2=0.5, n_e=60,
                     n_v=60, e_max=0.6, v_max=None, dt=1e-3, noise_q=0.0,
                     noise_dq=0.0) -> CertifiedRegion:
    """:class:`CertifiedRegion` of ``arm`` under ``limits``: the guard's own test on a grid of
    joint-1 states, for each declared ``param_uncertainty``: the tube from the measured
    state's noise box (:func:`guard.tube.tube_plan`) where the build verified one, else
    :func:`guard.backup.rollout` from the worst true state of the measured one."""
    vm = float(limits.v_max[0]) if v_max is None else v_max
    es = np.linspace(e_max / n_e, e_max, n_e)
    vs = np.linspace(vm / n_v, vm, n_v)
    C = np.zeros((len(uncertainties), n_v, n_e), bool)
    kinds = []
    for k, u in enumerate(uncertainties):
        g = IntervalGuard(arm, limits, dt, GuardParams(param_uncertainty=u, noise_q=noise_q,
                                                       noise_dq=noise_dq))
        P = g.P
        kinds.append(g.certificate)
        for j, v in enumerate(vs):
            for i, e in enumerate(es):
                q1 = limits.q_max[0] - e
                if g.certificate == "tube":
                    C[k, j, i] = tube_plan(P, q1 - noise_q, q1 + noise_q, v - noise_dq, v + noise_dq,
                                           q2 - noise_q, q2 + noise_q, -noise_dq, noise_dq,
                                           False, 0.0, 0.0, 0.0, 0.0, 0.0)[0]
                else:
                    x = noise_shift(P, q1, q2, v, 0.0, 1.0)
                    C[k, j, i] = rollout(P, *x, 0, 0.0, 0.0, 0.0)[0]
    return CertifiedRegion(es, vs, tuple(float(u) for u in uncertainties), C, noise_q, noise_dq,
                           tuple(kinds))
