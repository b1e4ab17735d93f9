"""A co-simulation master on fmpy's FMU2Slave: reference → guard → plant, Gauss–Seidel or Jacobi.

At each communication point t the guard reads the plant state and the reference at t and
sets the torque that the plant then holds over [t, t + δt] — no delay, the same timing as
:func:`guard.sim.simulate`, so the two traces can be compared value by value.
"""
from __future__ import annotations

import shutil
import time
from dataclasses import fields
from pathlib import Path

import numpy as np

from guard.sim import Trace

from . import fmu_dir as fmu_dir_default

__all__ = ["FMUInstance", "run_fmus", "run_defaults", "scenario_parameters", "FMUS"]


class FMUInstance:
    """One instantiated FMU with name-based get/set (a thin layer over fmpy)."""

    def __init__(self, path, instance_name: str, logger=None):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        self.path = str(path)
        self.md = read_model_description(self.path)
        self.unzipdir = extract(self.path)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        kw = {"loggingOn": logger is not None}
        if logger is not None:
            kw["callbacks"] = self._callbacks(logger)
        self.fmu.instantiate(**kw)

    def _callbacks(self, sink):
        """FMI callbacks whose logger appends ``(status, category, message)`` to ``sink``."""
        from ctypes import byref

        from fmpy import calloc, free
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
        from fmpy.logging import addLoggerProxy

        def log(env, name, status, category, message):
            dec = (lambda b: b.decode(errors="replace") if b else "")
            sink.append((int(status), dec(category), dec(message)))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(log)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(cb))
        self._keep = (cb, log)  # the C side holds raw pointers: keep them alive
        return cb

    def set(self, **values):
        for name, v in values.items():
            t = self.types[name]
            if t == "Real":
                self.fmu.setReal([self.vr[name]], [float(v)])
            elif t == "Integer":
                self.fmu.setInteger([self.vr[name]], [int(v)])
            elif t == "Boolean":
                self.fmu.setBoolean([self.vr[name]], [bool(v)])
            else:
                self.fmu.setString([self.vr[name]], [str(v)])

    def get(self, *names):
        out = []
        for n in names:
            t = self.types[n]
            f = {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger,
                 "Boolean": self.fmu.getBoolean, "String": self.fmu.getString}[t]
            out.append(f([self.vr[n]])[0])
        return out

    def reals(self, names):
        """Value references of Real variables, for the batched calls below."""
        return [self.vr[n] for n in names]

    def initialize(self, t0=0.0, t_end=None):
        self.fmu.setupExperiment(startTime=t0, stopTime=t_end)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def free(self):
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()
            shutil.rmtree(self.unzipdir, ignore_errors=True)


def scenario_parameters(scenario) -> dict:
    """FMU parameter values of a scenario: ``{"guard": {...}, "arm": {...}, "reference": {...}}``."""
    def arm_limits(arm, lim):
        d = {k: getattr(arm, k) for k in ("m1", "m2", "l1", "l2", "lc1", "lc2", "I1", "I2", "g")}
        d.update(q1_min=lim.q_min[0], q2_min=lim.q_min[1], q1_max=lim.q_max[0], q2_max=lim.q_max[1],
                 tau1_max=lim.tau_max[0], tau2_max=lim.tau_max[1], v1_max=lim.v_max[0], v2_max=lim.v_max[1])
        return d
    spec = dict(scenario.reference_spec)
    prof = spec.pop("profile")
    ref = {"profile": prof}
    refobj = scenario.reference
    for f in fields(refobj):
        v = getattr(refobj, f.name)
        if isinstance(v, tuple):
            for i, x in enumerate(v):
                ref[f"{prof}_{f.name}_{i + 1}"] = x
        else:
            ref[f"{prof}_{f.name}"] = v
    arm = arm_limits(scenario.arm, scenario.limits)
    arm.update(q1_0=scenario.q0[0], q2_0=scenario.q0[1], dq1_0=scenario.dq0[0], dq2_0=scenario.dq0[1])
    # the guard is told the step it will be driven at, so it is built for it at initialization
    guard = {**arm_limits(scenario.model, scenario.limits), "dt": scenario.dt}
    return {"guard": guard, "arm": arm, "reference": ref}


FMUS = ("Reference", "ArmGuard", "TwoLinkArm")
_SNAMES = ("q1", "q2", "dq1", "dq2")
_RNAMES = ("q1_ref", "q2_ref", "dq1_ref", "dq2_ref", "ddq1_ref", "ddq2_ref")


def _open(fmu_dir) -> tuple:
    """Instantiate ``(reference, guard, arm)`` from ``fmu_dir``."""
    fmu_dir = fmu_dir_default(fmu_dir)
    for n in FMUS:
        if not (fmu_dir / f"{n}.fmu").exists():
            raise FileNotFoundError(f"{fmu_dir / (n + '.fmu')} missing: run `armguard build` first")
    return tuple(FMUInstance(fmu_dir / f"{n}.fmu", inst)
                 for n, inst in zip(FMUS, ("reference", "guard", "arm")))


def _loop(ref, grd, arm, dt: float, n: int, order: str, limits, noise=None, seed: int = 0,
          twin=None) -> Trace:
    """``n`` communication steps of ``dt`` through initialized FMUs, recorded as a Trace.

    Gauss–Seidel: reference and arm outputs at t → guard → its torque to the arm at once.
    Jacobi: the arm gets the torque the guard produced at the previous point. ``noise``
    (:class:`guard.sim.Noise`) is added to the state the master hands the guard.
    ``twin(meas, ref_outputs) -> decide_us``, called after each timed ``doStep`` with the
    guard's inputs, fills the trace's ``decide_us`` (a benchmark times the bare kernel on the
    same inputs in the same loop with it).
    """
    rng = np.random.default_rng(seed)
    noisy = noise is not None and noise.active
    t = np.arange(n + 1) * dt
    S = np.empty((n + 1, 7))      # q1 q2 dq1 dq2 x y violation, from the arm
    Rr = np.empty((n + 1, 6))     # the reference outputs
    TAU = np.full((n + 1, 2), np.nan)
    MB = np.zeros((n + 1, 2), dtype=np.int64)
    MB[n, 0] = -1
    US = np.empty(n)
    DEC = np.full(n, np.nan)
    # Batched value references: one FMI call per direction and FMU per step.
    vr_ref = ref.reals(_RNAMES)
    vr_arm = arm.reals(_SNAMES + ("x", "y", "violation"))
    vr_gin = grd.reals(_SNAMES + _RNAMES)
    vr_gout = grd.reals(("tau1", "tau2"))
    vr_gint = [grd.vr["mode"], grd.vr["boxes"]]
    vr_tau = arm.reals(("tau1", "tau2"))
    R, A, G = ref.fmu, arm.fmu, grd.fmu
    held = list(G.getReal(vr_gout))  # what a Jacobi master hands the arm first
    for k in range(n + 1):
        Rr[k] = r = R.getReal(vr_ref)
        S[k] = s = A.getReal(vr_arm)
        if k == n:
            break
        meas = list(s[:4])
        if noisy:
            qm, dqm = noise.sample(rng, np.array(s[0:2]), np.array(s[2:4]), limits)
            meas = [*qm, *dqm]
        G.setReal(vr_gin, meas + list(r))
        t0 = time.perf_counter_ns()
        G.doStep(currentCommunicationPoint=t[k], communicationStepSize=dt)
        US[k] = (time.perf_counter_ns() - t0) * 1e-3
        if twin is not None:
            DEC[k] = twin(meas, r)
        TAU[k] = tau = G.getReal(vr_gout)
        MB[k] = G.getInteger(vr_gint)
        if order == "jacobi":
            A.setReal(vr_tau, held)
            held = list(tau)
        else:
            A.setReal(vr_tau, tau)
        A.doStep(currentCommunicationPoint=t[k], communicationStepSize=dt)
        R.doStep(currentCommunicationPoint=t[k], communicationStepSize=dt)
    return Trace(t, S[:, 0:2], S[:, 2:4], Rr[:, 0:2], Rr[:, 2:4], TAU, TAU.copy(), MB[:, 0],
                 MB[:, 1], S[:, 4:6], S[:, 6], US, limits,
                 decide_us=DEC if twin is not None else None)


def _simulate(parameters: dict, dt: float, t_end: float, order: str, limits, fmu_dir,
              timing: dict | None, noise=None, seed: int = 0, twin=None) -> Trace:
    """Set ``parameters`` (``{"reference": {...}, "guard": {...}, "arm": {...}}``, each
    possibly empty), initialize, run the loop, free the FMUs."""
    if order not in ("gauss-seidel", "jacobi"):
        raise ValueError(f"order must be 'gauss-seidel' or 'jacobi', got {order!r}")
    t_inst = time.perf_counter()
    fmus = _open(fmu_dir)
    try:
        for f, key in zip(fmus, ("reference", "guard", "arm")):
            f.set(**parameters.get(key, {}))
        for f in fmus:
            f.initialize(0.0, t_end)
        t_loop = time.perf_counter()
        trace = _loop(*fmus, dt, int(round(t_end / dt)), order, limits, noise, seed, twin)
        if timing is not None:
            timing["instantiate_s"] = t_loop - t_inst
            timing["loop_s"] = time.perf_counter() - t_loop
    finally:
        for f in fmus:
            f.free()
    return trace


def run_fmus(scenario, options: dict | None = None, fmu_dir: Path | None = None,
             timing: dict | None = None, order: str | None = None, twin=None) -> Trace:
    """Simulate ``scenario`` through the three FMUs; returns the same :class:`Trace` as the
    Python runner. ``options`` are extra guard parameters (e.g. ``kp``); ``timing`` (a dict)
    receives instantiation and loop wall times [s]. ``order`` is ``"gauss-seidel"`` (the
    guard's torque reaches the arm in the same step) or ``"jacobi"`` (every FMU steps on the
    values of the previous communication point: the torque arrives one step late); the
    default is the scenario's ``master``; ``twin``: see :func:`_loop`."""
    if scenario.noise_std:
        raise ValueError("Gaussian noise_std is a Python-runner feature; give FMU runs a "
                         "bounded 'noise' table")
    pars = scenario_parameters(scenario)
    pars["guard"].update(getattr(scenario, "guard_options", {}))
    pars["guard"].update(options or {})
    return _simulate(pars, scenario.dt, scenario.t_end,
                     order or getattr(scenario, "master", "gauss-seidel"), scenario.limits,
                     fmu_dir, timing, getattr(scenario, "noise", None), scenario.seed, twin)


def run_defaults(t_end: float, dt: float = 1e-3, order: str = "gauss-seidel", fmu_dir=None,
                 timing: dict | None = None) -> Trace:
    """Run the three FMUs with every parameter at its default, as a host that sets none
    does (the defaults are the paper's arm, high limits and reference)."""
    from guard.params import PAPER_HIGH
    return _simulate({}, dt, t_end, order, PAPER_HIGH, fmu_dir, timing)
