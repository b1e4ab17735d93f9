"""Metrics of docs/design.md §8, computed from a recorded trace (plain arrays in, a record out)."""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["Metrics", "compute_metrics", "torque_sign_flips", "interventions", "INTERVENTION_TOL"]


@dataclass(frozen=True)
class Metrics:
    max_violation_rad: float
    violation_steps: int
    min_clearance_rad: float
    rms_error_rad: float
    floor_rms_rad: float
    excess_rms_rad: float
    torque_saturated_steps: int
    interventions: int
    fallbacks: int
    chatter: float
    step_us_p50: float
    step_us_p99: float
    step_us_max: float
    decide_us_p50: float = float("nan")
    decide_us_p99: float = float("nan")
    decide_us_max: float = float("nan")

    def as_dict(self) -> dict:
        return asdict(self)


def torque_sign_flips(tau: np.ndarray, tau_max, threshold: float = 0.01) -> int:
    """Sign changes of each joint torque, summed over joints.

    A torque counts as signed only beyond ``threshold·τ_max`` (hysteresis), so numerical
    noise around zero is not chattering; a flip from +τ to −τ through a few near-zero
    steps still counts once.
    """
    flips = 0
    for j in range(tau.shape[1]):
        thr = threshold * tau_max[j]
        last = 0
        for v in tau[:, j]:
            if not np.isfinite(v) or abs(v) <= thr:
                continue
            s = 1 if v > 0 else -1
            if last and s != last:
                flips += 1
            last = s
    return flips


#: An applied torque differing from the (clipped) nominal one by more than this fraction of
#: τ_max on a joint is an intervention; the same test for every method.
INTERVENTION_TOL = 1e-6


def interventions(tau, tau_nom, tau_max) -> int:
    """Steps where the applied torque is not the nominal law's (clipped to the limits)."""
    tau = np.asarray(tau, float)
    nom = np.clip(np.asarray(tau_nom, float), -np.asarray(tau_max), np.asarray(tau_max))
    ok = np.isfinite(tau).all(axis=1) & np.isfinite(nom).all(axis=1)
    return int(np.sum(np.any(np.abs(tau[ok] - nom[ok]) > INTERVENTION_TOL * np.asarray(tau_max),
                             axis=1)))


def compute_metrics(t, q, qd, tau, tau_raw, mode, step_us, violation, q_min, q_max,
                    tau_max, tau_nom=None, decide_us=None) -> Metrics:
    """Metrics of one run.

    Parameters
    ----------
    t : (N,) times [s]; q, qd : (N, 2) plant and reference positions [rad];
    tau, tau_raw : (N, 2) applied and requested torques [N·m] (NaN where none);
    mode : (N,) guard modes (−1 where none); step_us : (K,) per-step compute times [µs];
    violation : (N,) largest distance beyond a limit over each step [rad], ≥ 0;
    q_min, q_max, tau_max : per-joint limits; tau_nom : (N, 2) the nominal law's torque
    (interventions are counted from it when given, else from the modes); decide_us : (K,)
    the methods' decision times [µs].
    """
    q = np.asarray(q, float)
    qd = np.asarray(qd, float)
    q_min = np.asarray(q_min, float)
    q_max = np.asarray(q_max, float)
    tau_max = np.asarray(tau_max, float)
    err = qd - q
    rms = float(np.sqrt(np.mean(err ** 2)))
    floor = float(np.sqrt(np.mean((qd - np.clip(qd, q_min, q_max)) ** 2)))
    clearance = np.minimum(q - q_min, q_max - q)
    valid = np.isfinite(tau_raw).all(axis=1)
    sat = int(np.sum(np.any(np.abs(tau_raw[valid]) > tau_max * (1 + 1e-9), axis=1)))
    mode = np.asarray(mode)
    duration = float(t[-1] - t[0]) if len(t) > 1 else 1.0
    us = np.asarray(step_us, float)
    pct = np.percentile(us, [50, 99]) if us.size else [np.nan, np.nan]
    violation = np.asarray(violation, float)
    dec = np.asarray(decide_us, float) if decide_us is not None else np.array([])
    dec = dec[np.isfinite(dec)]
    dpct = np.percentile(dec, [50, 99]) if dec.size else [np.nan, np.nan]
    n_int = int(np.sum(mode > 0)) if tau_nom is None else interventions(tau, tau_nom, tau_max)
    return Metrics(
        max_violation_rad=float(np.max(violation)) if violation.size else 0.0,
        violation_steps=int(np.sum(violation > 0)),
        min_clearance_rad=float(np.min(clearance)),
        rms_error_rad=rms,
        floor_rms_rad=floor,
        excess_rms_rad=rms - floor,
        torque_saturated_steps=sat,
        interventions=n_int,
        fallbacks=int(np.sum(mode == 2)),
        chatter=torque_sign_flips(np.asarray(tau, float), tau_max) / duration,
        step_us_p50=float(pct[0]),
        step_us_p99=float(pct[1]),
        step_us_max=float(us.max()) if us.size else float("nan"),
        decide_us_p50=float(dpct[0]),
        decide_us_p99=float(dpct[1]),
        decide_us_max=float(dec.max()) if dec.size else float("nan"),
    )
