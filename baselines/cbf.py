"""``cbf``: control-barrier-function QP with hard constraints.

Barrier per joint and side from the braking distance under a conservative deceleration
``a_b`` (torque limits and inertia bounds): ``h = e − v²/(2 a_b)`` for a joint moving toward
a limit at distance ``e``. The QP keeps ``ḣ + α h ≥ 0`` (linear in the acceleration), the
torque limits and the next position within limits as *hard* constraints while tracking the
nominal acceleration (a QP over the acceleration, solved with OSQP's own API). The continuous-time condition is applied with a zero-order hold, so it
is not a discrete-time guarantee. When the QP is infeasible the method brakes (mode 2,
reported as a fallback).
"""
from __future__ import annotations

import math

import numpy as np

from guard.guard import Mode
from guard.backup import backup_torque

from .base import Baseline, conservative_deceleration, quiet_solve


class CBFQP(Baseline):
    """CBF-QP over the held acceleration ``a`` (τ = M a + h), solved with OSQP directly:
    every constraint is a per-joint bound on ``a`` or a torque row ``M a``."""

    name = "cbf"

    def __init__(self, arm, limits, dt, alpha: float = 20.0, **kw):
        super().__init__(arm, limits, dt, **kw)
        if not (math.isfinite(alpha) and alpha > 0):
            raise ValueError(f"alpha must be a finite number > 0, got {alpha!r}")
        import osqp
        import scipy.sparse as sp

        self.alpha = float(alpha)
        self.a_brake = conservative_deceleration(arm, limits)
        A = np.vstack([np.ones((2, 2)), np.eye(2)])     # torque rows (pattern), bound rows
        self._A = A
        Acsc = sp.csc_matrix(A)
        self._rows = Acsc.indices.copy()
        self._cols = np.repeat(np.arange(2), np.diff(Acsc.indptr))
        self.solver = osqp.OSQP()
        self.solver.setup(P=sp.diags([2.0, 2.0], format="csc"), q=np.zeros(2), A=Acsc,
                          l=-np.ones(4), u=np.ones(4), verbose=False, eps_abs=1e-9, eps_rel=1e-9,
                          polishing=True, adaptive_rho_interval=25, max_iter=20000)

    def barrier_bounds(self, q, dq):
        """Per-joint bounds ``(lo, hi)`` on ``a`` from ``ḣ + α h ≥ 0`` and the next position."""
        qmin, qmax = np.array(self.limits.q_min), np.array(self.limits.q_max)
        ab = self.a_brake
        lo = 2 * (qmin - q - dq * self.dt) / self.dt ** 2
        hi = 2 * (qmax - q - dq * self.dt) / self.dt ** 2
        for i in range(2):
            v = dq[i]
            if v > 1e-9:   # toward the upper limit: h = e − v²/2a_b, ḣ = −v − v a / a_b
                h = (qmax[i] - q[i]) - v * v / (2 * ab[i])
                hi[i] = min(hi[i], (self.alpha * h - v) * ab[i] / v)
            elif v < -1e-9:  # toward the lower limit: ḣ = v − v a / a_b (v < 0)
                h = (q[i] - qmin[i]) - v * v / (2 * ab[i])
                lo[i] = max(lo[i], (self.alpha * h + v) * ab[i] / v)
        return lo, hi

    def control(self, q, dq, ref):
        M = self.model.M(q)
        h = self.model.Cdq(q, dq) + self.model.G(q)
        lo, hi = self.barrier_bounds(q, dq)
        if np.any(lo > hi):
            return np.array(backup_torque(self.P, q[0], q[1], dq[0], dq[1])), Mode.FALLBACK
        self._A[0:2, 0:2] = M
        l = np.concatenate([-self.tau_max - h, lo])
        u = np.concatenate([self.tau_max - h, hi])
        a_nom = self.nominal_acceleration(q, dq, ref)
        self.solver.update(q=-2.0 * a_nom, l=l, u=u, Ax=self._A[self._rows, self._cols])
        res = quiet_solve(self.solver, self)
        if res.info.status_val not in (1, 2):  # infeasible or failed: reported fallback
            return np.array(backup_torque(self.P, q[0], q[1], dq[0], dq[1])), Mode.FALLBACK
        return M @ res.x + h
