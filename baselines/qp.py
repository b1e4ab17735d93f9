"""``qp`` / ``qp-direct``: the paper's "extended cost-function approach".

A weighted-cost QP over the next step: track the nominal acceleration, and penalize (soft,
weighted) violations of the position limits, the velocity limits and a stopping-distance
velocity bound ``v ≤ √(2 a_b e)`` — each written as a bound on the joint acceleration held
over the step (so all slacks are in rad/s² and the weights are comparable). Torques are
hard-bounded. ``qp`` builds it once in cvxpy with Parameters (DPP) and solves with Clarabel;
``qp-direct`` is the same QP through OSQP's own API, so the report can separate the
method's cost from cvxpy's overhead.
"""
from __future__ import annotations

import math
import time

import numpy as np

from .base import Baseline, conservative_deceleration, quiet_solve

__all__ = ["WeightedQP", "WeightedQPDirect", "acceleration_bounds"]


def acceleration_bounds(q, dq, limits, dt, a_brake):
    """Bounds ``(lo, hi)`` on the held acceleration for each penalized constraint.

    Returns a dict ``{"pos": (lo, hi), "vel": ..., "stop": ...}`` of (2,)-arrays [rad/s²]:
    position after the step within limits, velocity after the step within ``±v_max``,
    velocity after the step within the braking bound ``√(2 a_b e)`` of the position it
    reaches (with ``e`` measured from the constant-velocity prediction).
    """
    qmin, qmax = np.array(limits.q_min), np.array(limits.q_max)
    vmax = np.array(limits.v_max)
    pos = (2 * (qmin - q - dq * dt) / dt ** 2, 2 * (qmax - q - dq * dt) / dt ** 2)
    vel = ((-vmax - dq) / dt, (vmax - dq) / dt)
    e_up = np.maximum(qmax - q - dq * dt, 0.0)
    e_dn = np.maximum(q + dq * dt - qmin, 0.0)
    stop = ((-np.sqrt(2 * a_brake * e_dn) - dq) / dt, (np.sqrt(2 * a_brake * e_up) - dq) / dt)
    return {"pos": pos, "vel": vel, "stop": stop}


class _QPBase(Baseline):
    def __init__(self, arm, limits, dt, w_pos: float = 100.0, w_vel: float = 100.0,
                 w_stop: float = 100.0, **kw):
        super().__init__(arm, limits, dt, **kw)
        for n, w in (("w_pos", w_pos), ("w_vel", w_vel), ("w_stop", w_stop)):
            if not (math.isfinite(w) and w >= 0):
                raise ValueError(f"{n} must be a finite number >= 0, got {w!r}")
        self.weights = {"pos": float(w_pos), "vel": float(w_vel), "stop": float(w_stop)}
        self.a_brake = conservative_deceleration(arm, limits)


class WeightedQP(_QPBase):
    """Weighted-cost QP in cvxpy over the next torque ``τ`` (Clarabel)."""

    name = "qp"

    def __init__(self, arm, limits, dt, solver: str = "CLARABEL", **kw):
        super().__init__(arm, limits, dt, **kw)
        import cvxpy as cp

        self.solver = solver
        # Few, packed Parameters: cvxpy's per-solve cost grows with their number.
        tau = cp.Variable(2, name="tau")
        s = cp.Variable(6, nonneg=True, name="s")          # [pos1 pos2 vel1 vel2 stop1 stop2]
        self.Minv = cp.Parameter((2, 2), name="Minv")
        self.ca = cp.Parameter(2, name="ca")
        self.a_nom = cp.Parameter(2, name="a_nom")
        self.lo = cp.Parameter(6, name="lo")
        self.hi = cp.Parameter(6, name="hi")
        self.sqrt_w = cp.Parameter(6, nonneg=True, name="sqrt_w")
        self.set_weights(**{f"w_{k}": v for k, v in self.weights.items()})
        a = self.Minv @ tau + self.ca
        a3 = cp.hstack([a, a, a])
        cost = cp.sum_squares(a - self.a_nom) + cp.sum_squares(cp.multiply(self.sqrt_w, s))
        cons = [tau <= self.tau_max, tau >= -self.tau_max, a3 <= self.hi + s, a3 >= self.lo - s]
        self.prob = cp.Problem(cp.Minimize(cost), cons)
        assert self.prob.is_dcp(dpp=True)
        self.tau = tau
        self.s = s

    def set_weights(self, **w):
        """Change weights (``w_pos``, ``w_vel``, ``w_stop``) without rebuilding the problem."""
        for k, v in w.items():
            self.weights[k.removeprefix("w_")] = float(v)
        self.sqrt_w.value = np.sqrt(np.repeat([self.weights[k] for k in ("pos", "vel", "stop")], 2))

    def control(self, q, dq, ref):
        M = self.model.M(q)
        h = self.model.Cdq(q, dq) + self.model.G(q)
        Minv = np.linalg.inv(M)
        self.Minv.value = Minv
        self.ca.value = -Minv @ h
        self.a_nom.value = self.nominal_acceleration(q, dq, ref)
        b = acceleration_bounds(q, dq, self.limits, self.dt, self.a_brake)
        self.lo.value = np.concatenate([b[k][0] for k in ("pos", "vel", "stop")])
        self.hi.value = np.concatenate([b[k][1] for k in ("pos", "vel", "stop")])
        t0 = time.perf_counter_ns()
        self.prob.solve(solver=self.solver, warm_start=True)
        # the decision: the solve call (cvxpy's parametrized reduction and Clarabel)
        self._solve_us = (time.perf_counter_ns() - t0) * 1e-3
        if self.tau.value is None:
            from guard.guard import Mode
            from guard.backup import backup_torque
            return np.array(backup_torque(self.P, q[0], q[1], dq[0], dq[1])), Mode.FALLBACK
        return np.asarray(self.tau.value, float)


class WeightedQPDirect(_QPBase):
    """The same QP through OSQP's API, over the held acceleration ``a`` (τ = M a + h).

    Variables ``x = [a, s_pos, s_vel, s_stop]``; P is constant, only the torque rows of A
    (``M``) and the bounds change, so OSQP keeps its factorization pattern.
    """

    name = "qp-direct"

    def __init__(self, arm, limits, dt, **kw):
        super().__init__(arm, limits, dt, **kw)
        import osqp
        import scipy.sparse as sp

        w = self.weights
        self._Pdiag = np.array([2.0, 2.0, 2 * w["pos"], 2 * w["pos"], 2 * w["vel"], 2 * w["vel"],
                                2 * w["stop"], 2 * w["stop"]])
        A = np.zeros((2 + 6 + 6 + 6, 8))
        A[0:2, 0:2] = 1.0                      # torque rows: M a (pattern filled each step)
        r = 2
        for j, k in enumerate(("pos", "vel", "stop")):
            for i in range(2):
                A[r, i], A[r, 2 + 2 * j + i] = 1.0, -1.0      # a - s <= hi
                A[r + 1, i], A[r + 1, 2 + 2 * j + i] = 1.0, 1.0  # a + s >= lo
                r += 2
        A[r:r + 6, 2:8] = np.eye(6)             # s >= 0
        self._A = A
        Acsc = sp.csc_matrix(A)
        self._rows, self._cols = self._csc_positions(Acsc)
        self.solver = osqp.OSQP()
        self.solver.setup(P=sp.diags(self._Pdiag, format="csc"), q=np.zeros(8), A=Acsc,
                          l=-np.ones(20), u=np.ones(20), verbose=False, eps_abs=1e-9,
                          eps_rel=1e-9, polishing=True, adaptive_rho_interval=25, max_iter=20000)

    @staticmethod
    def _csc_positions(A):
        rows = A.indices.copy()
        cols = np.repeat(np.arange(A.shape[1]), np.diff(A.indptr))
        return rows, cols

    def control(self, q, dq, ref):
        M = self.model.M(q)
        h = self.model.Cdq(q, dq) + self.model.G(q)
        a_nom = self.nominal_acceleration(q, dq, ref)
        A = self._A
        A[0:2, 0:2] = M
        l = np.empty(20)
        u = np.empty(20)
        l[0:2] = -self.tau_max - h
        u[0:2] = self.tau_max - h
        r = 2
        for k, (lo, hi) in acceleration_bounds(q, dq, self.limits, self.dt, self.a_brake).items():
            for i in range(2):
                l[r], u[r] = -np.inf, hi[i]
                l[r + 1], u[r + 1] = lo[i], np.inf
                r += 2
        l[r:] = 0.0
        u[r:] = np.inf
        qv = np.zeros(8)
        qv[0:2] = -2.0 * a_nom
        self.solver.update(q=qv, l=l, u=u, Ax=A[self._rows, self._cols])
        res = quiet_solve(self.solver, self)
        if res.info.status_val not in (1, 2):  # solved, solved inaccurate
            from guard.guard import Mode
            from guard.backup import backup_torque
            return np.array(backup_torque(self.P, q[0], q[1], dq[0], dq[1])), Mode.FALLBACK
        return M @ res.x[0:2] + h
