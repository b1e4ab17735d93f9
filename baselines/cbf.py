"""``cbf``: control-barrier-function QP with hard constraints.

Barrier per joint and side from the braking distance under a conservative deceleration
``a_b`` (torque limits and inertia bounds): ``h = e − v²/(2 a_b)`` for a joint moving toward
a limit at distance ``e``. The QP keeps ``ḣ + α h ≥ 0`` (linear in the acceleration), the
torque limits and the next position within limits as *hard* constraints while tracking the
nominal acceleration. The continuous-time condition is applied with a zero-order hold, so it
is not a discrete-time guarantee. When the QP is infeasible the method brakes (mode 2,
reported as a fallback).
"""
from __future__ import annotations

import math

import numpy as np

from guard.guard import Mode
from guard.search import brake_torque

from .base import Baseline, conservative_deceleration


class CBFQP(Baseline):
    name = "cbf"

    def __init__(self, arm, limits, dt, alpha: float = 20.0, solver: str = "CLARABEL", **kw):
        super().__init__(arm, limits, dt, **kw)
        if not (math.isfinite(alpha) and alpha > 0):
            raise ValueError(f"alpha must be a finite number > 0, got {alpha!r}")
        import cvxpy as cp

        self.alpha = float(alpha)
        self.solver = solver
        self.a_brake = conservative_deceleration(arm, limits)
        a = cp.Variable(2, name="a")
        self.M = cp.Parameter((2, 2), name="M")
        self.h = cp.Parameter(2, name="h")
        self.a_nom = cp.Parameter(2, name="a_nom")
        self.G = cp.Parameter(4, name="G")   # barrier rows: G_k a_i <= g_k (k: joint × side)
        self.g = cp.Parameter(4, name="g")
        self.a_pos_lo = cp.Parameter(2)
        self.a_pos_hi = cp.Parameter(2)
        rows = [self.G[2 * i + s] * a[i] <= self.g[2 * i + s] for i in range(2) for s in range(2)]
        cons = rows + [self.M @ a + self.h <= self.tau_max, self.M @ a + self.h >= -self.tau_max,
                       a <= self.a_pos_hi, a >= self.a_pos_lo]
        self.prob = cp.Problem(cp.Minimize(cp.sum_squares(a - self.a_nom)), cons)
        assert self.prob.is_dcp(dpp=True)
        self.a = a

    def barrier_rows(self, q, dq):
        """(G, g) of ``ḣ + α h ≥ 0`` written as ``G a ≤ g`` per joint and side."""
        qmin, qmax = np.array(self.limits.q_min), np.array(self.limits.q_max)
        ab = self.a_brake
        G = np.zeros(4)
        g = np.ones(4)
        for i in range(2):
            v = dq[i]
            if v > 0:   # toward the upper limit: h = e − v²/2a_b, ḣ = −v − v a / a_b
                hval = (qmax[i] - q[i]) - v * v / (2 * ab[i])
                G[2 * i], g[2 * i] = v / ab[i], self.alpha * hval - v
            if v < 0:   # toward the lower limit: h = e − v²/2a_b, ḣ = v + |v| a / a_b
                hval = (q[i] - qmin[i]) - v * v / (2 * ab[i])
                G[2 * i + 1], g[2 * i + 1] = v / ab[i], self.alpha * hval + v
        return G, g

    def control(self, q, dq, ref):
        self.M.value = self.model.M(q)
        self.h.value = self.model.Cdq(q, dq) + self.model.G(q)
        self.a_nom.value = self.nominal_acceleration(q, dq, ref)
        G, g = self.barrier_rows(q, dq)
        self.G.value, self.g.value = G, g
        qmin, qmax = np.array(self.limits.q_min), np.array(self.limits.q_max)
        self.a_pos_lo.value = 2 * (qmin - q - dq * self.dt) / self.dt ** 2
        self.a_pos_hi.value = 2 * (qmax - q - dq * self.dt) / self.dt ** 2
        try:
            self.prob.solve(solver=self.solver, warm_start=True)
        except Exception:  # noqa: BLE001 - a solver failure is an infeasible step here
            self.a.value = None
        if self.a.value is None or self.prob.status not in ("optimal", "optimal_inaccurate"):
            return np.array(brake_torque(self.P, q[0], q[1], dq[0], dq[1])), Mode.FALLBACK
        return self.M.value @ self.a.value + self.h.value
