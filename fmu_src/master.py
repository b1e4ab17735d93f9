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

__all__ = ["FMUInstance", "run_fmus", "scenario_parameters", "DEFAULT_DIR"]

DEFAULT_DIR = Path(__file__).resolve().parent.parent / "dist" / "fmu"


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
    return {"guard": arm_limits(scenario.model, scenario.limits), "arm": arm, "reference": ref}


def run_fmus(scenario, options: dict | None = None, fmu_dir: Path | None = None,
             timing: dict | None = None, order: str | None = None) -> Trace:
    """Simulate ``scenario`` through the three FMUs; returns the same :class:`Trace` as the
    Python runner. ``options`` are extra guard parameters (e.g. ``kp``); ``timing`` (a dict)
    receives instantiation and loop wall times [s]. ``order`` is ``"gauss-seidel"`` (the
    guard's torque reaches the arm in the same step) or ``"jacobi"`` (every FMU steps on the
    values of the previous communication point: the torque arrives one step late); the
    default is the scenario's ``master``."""
    order = order or getattr(scenario, "master", "gauss-seidel")
    if order not in ("gauss-seidel", "jacobi"):
        raise ValueError(f"order must be 'gauss-seidel' or 'jacobi', got {order!r}")
    fmu_dir = Path(fmu_dir or DEFAULT_DIR)
    for n in ("ArmGuard", "TwoLinkArm", "Reference"):
        if not (fmu_dir / f"{n}.fmu").exists():
            raise FileNotFoundError(f"{fmu_dir / (n + '.fmu')} missing: run `armguard build` first")
    if scenario.noise_std:
        raise ValueError("measurement noise is a Python-runner feature; FMU runs are noise-free")
    pars = scenario_parameters(scenario)
    t_inst = time.perf_counter()
    ref = FMUInstance(fmu_dir / "Reference.fmu", "reference")
    grd = FMUInstance(fmu_dir / "ArmGuard.fmu", "guard")
    arm = FMUInstance(fmu_dir / "TwoLinkArm.fmu", "arm")
    try:
        ref.set(**pars["reference"])
        grd.set(**pars["guard"], **(options or {}))
        arm.set(**pars["arm"])
        for f in (ref, grd, arm):
            f.initialize(0.0, scenario.t_end)
        t_loop = time.perf_counter()
        dt = scenario.dt
        n = int(round(scenario.t_end / dt))
        rows_t = np.arange(n + 1) * dt
        Q = np.empty((n + 1, 2)); DQ = np.empty((n + 1, 2)); QR = np.empty((n + 1, 2)); DQR = np.empty((n + 1, 2))
        TAU = np.full((n + 1, 2), np.nan); MODE = np.full(n + 1, -1, dtype=np.int64)
        BOX = np.zeros(n + 1, dtype=np.int64); XY = np.empty((n + 1, 2)); VIO = np.zeros(n + 1)
        US = np.empty(n)
        rnames = ("q1_ref", "q2_ref", "dq1_ref", "dq2_ref", "ddq1_ref", "ddq2_ref")
        snames = ("q1", "q2", "dq1", "dq2")
        VIO[0] = arm.get("violation")[0]
        # Batched value references: one FMI call per direction and FMU per step.
        vr_ref = ref.reals(rnames)
        vr_arm = arm.reals(snames + ("x", "y", "violation"))
        vr_gin = grd.reals(snames + rnames)
        vr_gout = grd.reals(("tau1", "tau2"))
        vr_gint = [grd.vr["mode"], grd.vr["boxes"]]
        vr_tau = arm.reals(("tau1", "tau2"))
        R, A, G = ref.fmu, arm.fmu, grd.fmu
        held = list(G.getReal(vr_gout))  # what a Jacobi master hands the arm first
        for k in range(n + 1):
            t = rows_t[k]
            r = R.getReal(vr_ref)
            s = A.getReal(vr_arm)
            Q[k], DQ[k] = s[0:2], s[2:4]
            QR[k], DQR[k] = r[0:2], r[2:4]
            XY[k] = s[4:6]
            if k > 0:
                VIO[k] = s[6]
            if k == n:
                break
            G.setReal(vr_gin, list(s[0:4]) + list(r))
            t0 = time.perf_counter_ns()
            G.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
            US[k] = (time.perf_counter_ns() - t0) * 1e-3
            tau = G.getReal(vr_gout)
            TAU[k] = tau
            MODE[k], BOX[k] = G.getInteger(vr_gint)
            if order == "jacobi":
                A.setReal(vr_tau, held)
                held = list(tau)
            else:
                A.setReal(vr_tau, tau)
            A.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
            R.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
        if timing is not None:
            timing["instantiate_s"] = t_loop - t_inst
            timing["loop_s"] = time.perf_counter() - t_loop
    finally:
        for f in (ref, grd, arm):
            f.free()
    return Trace(rows_t, Q, DQ, QR, DQR, TAU, TAU.copy(), MODE, BOX, XY, VIO, US, scenario.limits)
