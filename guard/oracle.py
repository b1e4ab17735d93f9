"""A non-rigorous reference for the stopping path: dense sampling of the true torque.

Tests compare certificates against it, and the report draws the valid zone with it. It is
*not* a certificate (it can miss a peak between samples); it is only the ground truth the
interval enclosure must never contradict.
"""
from __future__ import annotations

import numpy as np

from .dynamics import TwoLinkArm
from .layout import P_A, P_B, P_D, P_G1, P_G2, P_MHARD, P_MSTOP, P_QMAX1, P_QMAX2, P_QMIN1, P_QMIN2

__all__ = ["path_params", "dense_path_torque"]


def path_params(P, q, v):
    """Per joint: stopping target [rad], distance e [rad] and rate λ = |v|/e [1/s]."""
    q = np.asarray(q, float)
    v = np.asarray(v, float)
    ms = P[P_MHARD] + P[P_MSTOP]
    lo = np.array([P[P_QMIN1] + ms, P[P_QMIN2] + ms])
    hi = np.array([P[P_QMAX1] - ms, P[P_QMAX2] - ms])
    tgt = np.where(v > 0, hi, np.where(v < 0, lo, q))
    e = np.abs(tgt - q)
    lam = np.where(e > 0, np.abs(v) / np.where(e > 0, e, 1), 0.0)
    return tgt, e, lam


def dense_path_torque(arm: TwoLinkArm, P, q, v, n: int = 4000) -> np.ndarray:
    """Max ``|τ_i|`` [N·m] along the one-clock stopping path from ``(q, v)``, sampled densely
    in time (half linearly over the fastest joint's first time constant, half geometrically
    over 40 of the slowest's)."""
    tgt, e, lam = path_params(P, q, v)
    lmax = max(lam.max(), 1e-9)
    lmin = lam[lam > 0].min() if (lam > 0).any() else lmax
    ts = np.concatenate([np.linspace(0, 1 / lmax, n // 2), np.geomspace(1 / lmax, 40 / lmin, n // 2)])
    rho = np.exp(-np.outer(ts, lam))                       # (n, 2)
    sgn = np.sign(v)
    qq = tgt - sgn * rho * e
    vv = rho * v
    aa = -rho * lam * v
    m = arm.m
    c2 = np.cos(qq[:, 1])
    s2 = np.sin(qq[:, 1])
    m11 = m[P_A] + 2 * m[P_B] * c2
    m12 = m[P_D] + m[P_B] * c2
    c12 = np.cos(qq[:, 0] + qq[:, 1])
    t1 = (m11 * aa[:, 0] + m12 * aa[:, 1] - m[P_B] * s2 * (2 * vv[:, 0] * vv[:, 1] + vv[:, 1] ** 2)
          + m[P_G1] * np.cos(qq[:, 0]) + m[P_G2] * c12)
    t2 = m12 * aa[:, 0] + m[P_D] * aa[:, 1] + m[P_B] * s2 * vv[:, 0] ** 2 + m[P_G2] * c12
    return np.array([np.max(np.abs(t1)), np.max(np.abs(t2))])
