"""Randomized scenarios as points of the unit cube, and TOML files of them.

A scenario is a function of a vector ``x ∈ [0, 1]^D`` (:data:`DIMS` names each axis): the
randomized sweep draws ``x`` uniformly, the attack (:mod:`bench.attack`) moves it with an
optimizer. Every scenario drawn is *feasible*: the arm starts at rest inside its limits (or
on a reference that starts inside them below ``v_max``) and its torque limits hold it
against gravity everywhere with 50 % to spare, so a stop inside the limits always exists
and any violation is the guard's fault.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from guard.layout import P_A, P_B, P_D, P_G1, P_G2
from guard.params import ArmParams, Limits
from guard.reference import make_reference

__all__ = ["DIMS", "DTS", "PLANT_DIMS", "entry_from_unit", "random_entries", "uncertain", "noise_table",
           "write_entries", "toml_value"]

#: The axes of the unit cube, in order.
DIMS = ("m1", "m2", "l1", "l2", "lc1_frac", "lc2_frac", "I1_coef", "I2_coef", "gravity",
        "q1_min", "q1_max", "q2_min", "q2_max", "v1_max", "v2_max", "acc1", "acc2", "dt",
        "profile", "shape1", "shape2", "shape3", "shape4", "shape5", "shape6", "q0_1", "q0_2",
        "start", "master")
#: Control periods the sweep and the attack cover [s].
DTS = (0.001, 0.002, 0.005, 0.01, 0.02)
PROFILE_NAMES = ("sine", "multisine", "ramp", "paper", "steps")


def _lerp(u, lo, hi):
    return lo + (hi - lo) * float(u)


def _loglerp(u, lo, hi):
    return math.exp(_lerp(u, math.log(lo), math.log(hi)))


def _r(v, n=6):
    return float(f"{v:.{n}g}")


def entry_from_unit(x, t_end: float = 3.0, masters=("gauss-seidel",), dts=DTS) -> dict:
    """The scenario table (as written to TOML) of a point ``x`` of the unit cube.

    Ranges: masses 0.3–6 kg, lengths 0.1–0.6 m, centres of mass at 30–70 % of each link,
    inertias m l² × 0.02–0.12 about them, gravity 0 or 9.81 m/s², limits q_min ∈ [−2.8,
    −0.3], q_max ∈ [0.3, 2.8] rad, v_max 1–5 rad/s, torque limits from joint accelerations
    of 1–80 rad/s² (log-uniform) plus 1.5× the largest gravity torque; references: sine,
    multisine, ramp into a limit, the paper's ramp-in/ramp-out, or steps to targets up to
    0.6 rad beyond the limits; δt from ``dts``; master from ``masters``. The arm starts on
    the reference when that start is inside the limits, below ``v_max`` and
    :func:`stoppable`, else at rest inside the limits where braking stops the arm under the
    scenario's master (a Jacobi master's first step holds zero torque).
    """
    x = np.clip(np.asarray(x, float), 0.0, 1.0 - 1e-12)
    d = dict(zip(DIMS, x))
    arm = _arm(d)
    limits = _limits(d, arm)
    dt = dts[min(int(d["dt"] * len(dts)), len(dts) - 1)]
    master = masters[min(int(d["master"] * len(masters)), len(masters) - 1)]
    prof = PROFILE_NAMES[min(int(d["profile"] * len(PROFILE_NAMES)), len(PROFILE_NAMES) - 1)]
    ref = _PROFILES[prof]([d[f"shape{i}"] for i in range(1, 7)], limits, t_end)
    q0, dq0, ok = _start(d, arm, limits, dt, master, make_reference(**ref))
    if not ok:
        # no rest posture survives the Jacobi master's uncontrolled first step (a heavy
        # vertical arm at a long δt): the scenario keeps its arm under Gauss–Seidel
        master = "gauss-seidel"
        q0, dq0, _ = _start(d, arm, limits, dt, master, make_reference(**ref))
    return {"description": f"randomized: {prof}, g = {arm.g:g}, {master}",
            "arm": {k: getattr(arm, k) for k in ("m1", "m2", "l1", "l2", "lc1", "lc2", "I1", "I2", "g")},
            "limits": {"q_min": list(limits.q_min), "q_max": list(limits.q_max),
                       "v_max": list(limits.v_max), "tau_max": list(limits.tau_max)},
            "reference": ref, "dt": dt, "t_end": t_end, "q0": [_r(v, 12) for v in q0],
            "dq0": [_r(v, 12) for v in dq0], "master": master}


def _arm(d) -> ArmParams:
    m1, m2 = _lerp(d["m1"], 0.3, 6.0), _lerp(d["m2"], 0.3, 4.0)
    l1, l2 = _lerp(d["l1"], 0.1, 0.6), _lerp(d["l2"], 0.1, 0.6)
    lc1, lc2 = l1 * _lerp(d["lc1_frac"], 0.3, 0.7), l2 * _lerp(d["lc2_frac"], 0.3, 0.7)
    I1, I2 = m1 * l1 ** 2 * _lerp(d["I1_coef"], 0.02, 0.12), m2 * l2 ** 2 * _lerp(d["I2_coef"], 0.02, 0.12)
    g = 9.81 if d["gravity"] >= 0.5 else 0.0
    return ArmParams(_r(m1), _r(m2), _r(l1), _r(l2), _r(lc1), _r(lc2), _r(I1), _r(I2), g)


def _limits(d, arm: ArmParams) -> Limits:
    """Limits, with torque limits that reach the drawn accelerations plus 1.5× gravity."""
    mv = arm.model_vector()
    qmin = (_r(_lerp(d["q1_min"], -2.8, -0.3)), _r(_lerp(d["q2_min"], -2.8, -0.3)))
    qmax = (_r(_lerp(d["q1_max"], 0.3, 2.8)), _r(_lerp(d["q2_max"], 0.3, 2.8)))
    vmax = (_r(_lerp(d["v1_max"], 1.0, 5.0)), _r(_lerp(d["v2_max"], 1.0, 5.0)))
    acc = (_loglerp(d["acc1"], 1.0, 80.0), _loglerp(d["acc2"], 1.0, 80.0))
    m11_max = mv[P_A] + 2 * abs(mv[P_B])
    grav = (abs(mv[P_G1]) + abs(mv[P_G2]), abs(mv[P_G2]))
    tau = (_r(acc[0] * m11_max + 1.5 * grav[0], 4), _r(acc[1] * mv[P_D] + 1.5 * grav[1], 4))
    return Limits(qmin, qmax, vmax, tau)


def _centre_half(lim: Limits):
    return ([(lim.q_min[i] + lim.q_max[i]) / 2 for i in range(2)],
            [(lim.q_max[i] - lim.q_min[i]) / 2 for i in range(2)])


def _ref_sine(s, lim: Limits, t_end):
    c, half = _centre_half(lim)
    amp = [half[i] * _lerp(s[i], 0.6, 1.6) for i in range(2)]
    fmax = [0.95 * lim.v_max[i] / (2 * math.pi * amp[i]) for i in range(2)]
    return {"profile": "sine", "offset": [_r(v) for v in c], "amplitude": [_r(v) for v in amp],
            "freq": [_r(fmax[i] * _lerp(s[2 + i], 0.2, 1.0)) for i in range(2)],
            "phase": [_r(_lerp(s[4], 0, 2 * math.pi)), _r(_lerp(s[5], 0, 2 * math.pi))]}


def _ref_multisine(s, lim: Limits, t_end):
    amp = _lerp(s[0], 0.8, 1.5) * max(max(abs(v) for v in lim.q_min), max(abs(v) for v in lim.q_max))
    # the profile draws frequencies from [0.1, f_max] Hz: keep f_max >= 0.15 Hz
    amp = min(amp, 0.95 * min(lim.v_max) / (2 * math.pi * 0.15))
    return {"profile": "multisine", "seed": int(s[1] * 1e6), "amplitude": _r(amp),
            "f_max": _r(0.95 * min(lim.v_max) / (2 * math.pi * amp))}


def _ref_ramp(s, lim: Limits, t_end):
    _, half = _centre_half(lim)
    q0 = [_lerp(s[i], lim.q_min[i] + 0.1 * half[i], lim.q_max[i] - 0.1 * half[i]) for i in range(2)]
    rate = [(1 if s[2 + i] >= 0.5 else -1) * lim.v_max[i] * _lerp(abs(2 * s[2 + i] - 1), 0.2, 0.95)
            for i in range(2)]
    return {"profile": "ramp", "q0": [_r(v) for v in q0], "rate": [_r(v) for v in rate],
            "t_hold": _r(_lerp(s[4], 0.5, t_end))}


def _ref_paper(s, lim: Limits, t_end):
    c, half = _centre_half(lim)
    t_sw = _lerp(s[4], 0.4, 0.7 * t_end)
    q0 = [_lerp(s[i], lim.q_min[i] + 0.1 * half[i], c[i]) for i in range(2)]
    rate1 = [min(0.95 * lim.v_max[i], _lerp(s[2 + i], 1.0, 1.6) * (lim.q_max[i] - q0[i]) / t_sw)
             for i in range(2)]
    qsw = [q0[i] + rate1[i] * t_sw for i in range(2)]
    rate2 = [-lim.v_max[i] * _lerp(s[5], 0.05, 0.5) for i in range(2)]
    return {"profile": "paper", "q0": [_r(v) for v in q0], "rate1": [_r(v) for v in rate1],
            "q_switch": [_r(v) for v in qsw], "rate2": [_r(v) for v in rate2],
            "t_switch": _r(t_sw)}


def _ref_steps(s, lim: Limits, t_end):
    rng = np.random.default_rng(int(s[0] * 1e6))
    lv = [[_r(float(rng.uniform(lim.q_min[i] - 0.6, lim.q_max[i] + 0.6))) for _ in range(4)]
          for i in range(2)]
    return {"profile": "steps", "levels1": lv[0], "levels2": lv[1],
            "period": _r(_lerp(s[1], 0.2, 1.0))}


#: Reference table of each profile from the six shape coordinates, the limits and t_end.
_PROFILES = {"sine": _ref_sine, "multisine": _ref_multisine, "ramp": _ref_ramp,
             "paper": _ref_paper, "steps": _ref_steps}


def _start(d, arm, lim: Limits, dt, master, refobj):
    """Initial state: on the reference when that is inside, slow and stoppable, else at rest."""
    r0 = refobj(0.0)
    on_ref = (d["start"] < 0.5
              and all(lim.q_min[i] + 0.01 < r0[0][i] < lim.q_max[i] - 0.01 for i in range(2))
              and all(abs(r0[1][i]) < 0.95 * lim.v_max[i] for i in range(2))
              and stoppable(arm, lim, dt, r0[0], r0[1]))
    if on_ref:
        return [float(v) for v in r0[0]], [float(v) for v in r0[1]], True
    # At rest. Under a Jacobi master the plant holds its start torque (0) over the first
    # step, which no guard controls: a vertical arm at 20 ms can fall too far in it. Such
    # a start is infeasible for any guard, so another rest posture is drawn (seeded by x),
    # then a grid of them tried, nearest the first draw first; ``ok`` False when none is
    # (sweep seed 232 drew one such arm: the 50 draws had fallen through to an infeasible
    # start, and the guard was charged with the violation the first step made).
    lag = 1 if master == "jacobi" else 0
    u = [d["q0_1"], d["q0_2"]]
    rng = np.random.default_rng(int(d["q0_1"] * 1e9) + int(d["q0_2"] * 1e6))
    draws = [u] + [list(rng.random(2)) for _ in range(49)]
    grid = sorted(((a, b) for a in np.linspace(0, 1, 17) for b in np.linspace(0, 1, 17)),
                  key=lambda g: (g[0] - u[0]) ** 2 + (g[1] - u[1]) ** 2)
    for w in draws + grid:
        q0 = [_lerp(w[i], lim.q_min[i] + 0.01, lim.q_max[i] - 0.01) for i in range(2)]
        if stoppable(arm, lim, dt, q0, (0.0, 0.0), lags=(lag,)):
            return q0, [0.0, 0.0], True
    return q0, [0.0, 0.0], False


def stoppable(arm, limits, dt, q, dq, lags=(0, 1)) -> bool:
    """Does a stop inside the limits exist from ``(q, dq)``? Witnessed by braking: the
    braking policy of :mod:`guard.backup` applied at once (lag 0) and/or one step late
    (lag 1: zero torque first, as a Jacobi master starts) comes to rest inside. A moving
    start that fails is replaced by a start at rest."""
    from guard.backup import rollout
    from guard.guard import param_vector
    P = param_vector(arm, limits, dt)
    q1, q2, v1, v2 = float(q[0]), float(q[1]), float(dq[0]), float(dq[1])
    return all(bool(rollout(P, q1, q2, v1, v2, lag, 0.0, 0.0)[0]) for lag in lags)


#: The plant parameters an uncertain scenario draws within the declared box.
PLANT_DIMS = ("m1", "m2", "lc1", "lc2", "I1", "I2")


def noise_table(kind: str, q: float, dq: float) -> dict | None:
    """The ``noise`` table (``kind``, ``q`` [rad], ``dq`` [rad/s]) :func:`uncertain` takes,
    or None when both bounds are zero."""
    return {"kind": kind, "q": q, "dq": dq} if q > 0 or dq > 0 else None


def uncertain(entry: dict, y, uncertainty: float = 0.0, noise: dict | None = None) -> dict:
    """``entry`` with a true plant off its model and the guard told the bounds.

    ``y ∈ [0, 1]^6`` places each of :data:`PLANT_DIMS` in ``[p (1 − u), p (1 + u)]`` (0 and
    1 are the box's corners); ``noise`` is a ``noise`` table (``kind``, ``q`` [rad], ``dq``
    [rad/s]) the master adds to the measurement, and the guard is told its bounds.
    """
    e = dict(entry)
    guard = {}
    if uncertainty > 0:
        arm = e["arm"]
        e["plant"] = {k: _r(arm[k] * (1 + uncertainty * (2 * float(y[j]) - 1)), 9)
                      for j, k in enumerate(PLANT_DIMS)}
        guard["param_uncertainty"] = float(uncertainty)
    if noise and (noise.get("q", 0) > 0 or noise.get("dq", 0) > 0):
        e["noise"] = dict(noise)
        guard.update(noise_q=float(noise.get("q", 0.0)), noise_dq=float(noise.get("dq", 0.0)))
    if guard:
        e["guard"] = guard
        e["description"] += f", plant within ±{uncertainty:g}, noise {noise or 'none'}"
        _feasible_for_the_box(e, uncertainty)
    return e


def _feasible_for_the_box(e: dict, u: float) -> None:
    """Keep an uncertain scenario feasible for every plant the guard is told about, as
    :func:`entry_from_unit` keeps a certain one feasible for its arm: the torque limits grow
    by ``(1 + u)³`` (what ``m lc²`` and ``m lc`` can grow by), so every plant of the box can
    do what the model can, and a moving start whose stop the worst-case plan cannot
    witness starts at rest instead."""
    from guard.backup import rollout
    from guard.guard import param_vector
    from guard.params import GuardParams
    lim = e["limits"]
    lim = {**lim, "tau_max": [_r(t * (1 + u) ** 3, 6) for t in lim["tau_max"]]}
    e["limits"] = lim
    arm = ArmParams(**e["arm"])
    # the rollout reads none of the tube's bounds per cell: not searched (~80 % of a build)
    P = param_vector(arm, Limits(**{k: tuple(v) for k, v in lim.items()}), e["dt"],
                     GuardParams(**e["guard"]), tube_cells=False)
    lags = (0, 1) if e["master"] == "jacobi" else (0,)
    q, dq = e["q0"], e["dq0"]
    if any(dq) and not all(rollout(P, *q, *dq, lag, 0.0, 0.0)[0] for lag in lags):
        e["dq0"] = [0.0, 0.0]


def random_entries(n: int, seed: int = 0, uncertainty: float = 0.0, noise: dict | None = None,
                   jobs: int | None = 1, progress: bool = False, **kw) -> dict[str, dict]:
    """``n`` seeded scenario tables, the control periods cycling through :data:`DTS`.

    With ``uncertainty`` or ``noise`` each gets a true plant drawn in the box (half of them
    at a corner, where the deviations are largest) and the guard is told the bounds
    (:func:`uncertain`); the drawing uses its own seeded stream, so the scenarios are
    otherwise those of the same seed without. ``jobs`` worker processes (None: every core)
    build the tables: an uncertain one checks its start on a guard built for the box
    (~2 s). The random numbers are all drawn first, in order, so the tables do not depend
    on ``jobs``.
    """
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"the number of scenarios must be an integer >= 1, got {n!r}")
    rng = np.random.default_rng(seed)
    prng = np.random.default_rng([seed, 9])
    draws = []
    for i in range(n):
        x = rng.random(len(DIMS))
        x[DIMS.index("dt")] = (i % len(DTS) + 0.5) / len(DTS)
        y = None
        if uncertainty > 0 or noise:
            y = prng.random(len(PLANT_DIMS))
            if i % 2:
                y = np.round(y)
        draws.append((x, y, uncertainty, noise, kw))
    names = [f"random-{seed}-{i}" for i in range(n)]
    jobs = (os.cpu_count() or 1) if jobs is None else jobs
    if jobs <= 1 or n < 4 or not (uncertainty > 0 or noise):
        tables = [_entry(d) for d in _progress(draws, progress)]
    else:
        from concurrent.futures import ProcessPoolExecutor
        with ProcessPoolExecutor(max_workers=jobs) as ex:
            tables = list(_progress(ex.map(_entry, draws, chunksize=4), progress, total=n))
    return dict(zip(names, tables))


def _entry(draw) -> dict:
    x, y, uncertainty, noise, kw = draw
    e = entry_from_unit(x, **kw)
    return e if y is None else uncertain(e, y, uncertainty, noise)


def _progress(it, on: bool, total: int | None = None):
    if not on:
        return it
    from tqdm import tqdm
    return tqdm(it, total=total, desc="drawing scenarios", unit="scenario")


def toml_value(v) -> str:
    """A TOML literal of a number, string, list or (inline) table."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"no TOML literal for {v!r}")


def write_entries(path, entries: dict[str, dict], header: str = "") -> Path:
    """Write scenario tables to a file :func:`bench.scenarios.load_scenarios` reads."""
    lines = [f"# {line}" for line in header.splitlines()] if header else []
    for name, e in entries.items():
        lines.append(f"[scenario.{name}]")
        lines += [f"{k} = {toml_value(v)}" for k, v in e.items()]
        lines.append("")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))
    return path
