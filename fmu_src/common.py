"""Shared by the FMU adapters: units in the model description, declarative variables,
a numba cache that survives the FMU's fresh extraction folder, and safe logging."""
from __future__ import annotations

import os
import traceback
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

UNITS = ("rad", "rad/s", "rad/s2", "N.m", "kg", "m", "kg.m2", "s", "m/s2", "1/s", "1/s2", "1")
_SI = {"rad": {}, "rad/s": {"s": -1}, "rad/s2": {"s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2},
       "kg": {"kg": 1}, "m": {"m": 1}, "kg.m2": {"kg": 1, "m": 2}, "s": {"s": 1},
       "m/s2": {"m": 1, "s": -2}, "1/s": {"s": -1}, "1/s2": {"s": -2}, "1": {}}


def _cache_root() -> str:
    return os.path.join(os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "armguard")


def numba_cache_dir() -> str:
    """Make the shipped ``guard`` library importable from a stable place, with a persistent
    numba cache seeded from the one the FMU ships.

    ``armguard build`` compiles every kernel for a generic x86-64 CPU and ships that cache
    (``resources/numba``, docs/design.md §9). A host process that has not loaded numba yet is
    set to compile for that CPU (``NUMBA_CPU_NAME=generic``, unless the host chose one) and
    the shipped files are copied into ``~/.cache/armguard``, where ``guard``'s content-keyed
    cache (``guard/_cache.py``) finds them: the first instantiation loads instead of
    compiling for a minute or two. The shipped library (``resources/guard``) is copied once to
    ``~/.cache/armguard/lib/<content hash>/guard`` and imported from there. A ``guard``
    already imported by the host process (our own fmpy master) is left as it is.
    """
    import hashlib
    import shutil
    import sys

    root = _cache_root()
    d = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(root, "numba")
    os.makedirs(d, exist_ok=True)
    os.environ["NUMBA_CACHE_DIR"] = d
    if "guard" in sys.modules:
        return d
    here = os.path.dirname(os.path.abspath(__file__))
    shipped = os.path.join(here, "guard")
    if not os.path.isdir(shipped):
        return d
    h = hashlib.sha256()   # guard._cache.source_hash, which cannot be imported before this
    for name in sorted(os.listdir(shipped)):
        if name.endswith(".py"):
            with open(os.path.join(shipped, name), "rb") as f:
                h.update(name.encode() + f.read())
    key = h.hexdigest()[:16]
    if "numba" not in sys.modules and "NUMBA_CPU_NAME" not in os.environ:
        os.environ["NUMBA_CPU_NAME"] = "generic"
    prebuilt = os.path.join(here, "numba")
    if os.environ.get("NUMBA_CPU_NAME") == "generic" and os.path.isdir(prebuilt):
        vroot = os.environ.get("ARMGUARD_NUMBA_ROOT") or d
        target = os.path.join(vroot, key, "guard-generic")
        try:
            os.makedirs(target, exist_ok=True)
            for name in os.listdir(prebuilt):
                dst = os.path.join(target, name)
                if not os.path.exists(dst):
                    tmp = f"{dst}.tmp{os.getpid()}"
                    shutil.copyfile(os.path.join(prebuilt, name), tmp)
                    os.replace(tmp, dst)
        except OSError:
            pass   # not writable: the kernels compile, as without a shipped cache
    lib = os.path.join(root, "lib", key)
    if not os.path.isdir(os.path.join(lib, "guard")):
        tmp = lib + f".tmp{os.getpid()}"
        shutil.copytree(shipped, os.path.join(tmp, "guard"),
                        ignore=shutil.ignore_patterns("__pycache__"))
        try:
            os.rename(tmp, lib)
        except OSError:  # another process got there first
            shutil.rmtree(tmp, ignore_errors=True)
    sys.path.insert(0, lib)
    return d


class ArmguardSlave(Fmi2Slave):
    """Base adapter: declares variables from a table and adds units to the XML."""

    author = "armguard"
    license = "MIT"
    version = "0.2.0"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._units = {}
        from pythonfmu.default_experiment import DefaultExperiment
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=5.0, step_size=0.001)

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._t0 = start_time

    def declare(self, kind, name, start, unit=None, description="", causality="parameter"):
        """Register one variable; ``kind`` is 'real', 'int' or 'str'."""
        setattr(self, name, start)
        caus = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
                "output": Fmi2Causality.output}[causality]
        kw = dict(causality=caus, description=description)
        if causality == "parameter":
            kw.update(variability=Fmi2Variability.fixed, initial=Fmi2Initial.exact)
        elif causality == "output":
            kw.update(initial=Fmi2Initial.exact,
                      variability=Fmi2Variability.discrete if kind != "real" else Fmi2Variability.continuous)
        else:
            kw.update(variability=Fmi2Variability.continuous if kind == "real" else Fmi2Variability.discrete)
        from pythonfmu import Boolean
        cls = {"real": Real, "int": Integer, "str": String, "bool": Boolean}[kind]
        self.register_variable(cls(name, start=start, **kw))
        if unit:
            assert unit in UNITS, unit
            self._units[name] = unit

    # --- FMU state (docs/design.md §9) ------------------------------------------------------
    # A state is a JSON mapping of variable values plus the adapter's own extras (keys
    # starting with "_", listed in STATE_EXTRAS). Restoring one checks all of it before
    # applying any of it; a bad state is logged and answered with fmi2Error (the patched
    # wrapper, fmu_src/wrapper.py), the instance unchanged.
    STATE_EXTRAS: tuple = ()

    def initialized(self) -> bool:
        """Has exit_initialization_mode built the library object? (parameters are fixed)"""
        return False

    @staticmethod
    def _fmu_state_from_bytes(state: bytes):
        import json
        try:
            return json.loads(bytes(state).decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as e:
            raise ValueError(f"FMU state bytes are not a serialized armguard state ({e})") from None

    def _check_state(self, state) -> dict:
        """``{name: (variable, value)}`` of ``state``, checked; ``ValueError`` names what is wrong."""
        if not isinstance(state, dict):
            raise ValueError(f"expected a mapping of variable values, got {type(state).__name__}")
        by_name = {v.name: v for v in self.vars.values()}
        unknown = sorted(k for k in state if k not in by_name and k not in self.STATE_EXTRAS)
        if unknown:
            raise ValueError(f"unknown key(s) {unknown[:5]}")
        kinds = {Real: (int, float), Integer: (int,), String: (str,)}
        out = {}
        for name, value in state.items():
            if name in self.STATE_EXTRAS:
                continue
            var = by_name[name]
            ok = next((t for c, t in kinds.items() if isinstance(var, c)), (bool,))
            if isinstance(value, bool) != (ok == (bool,)) or not isinstance(value, ok):
                raise ValueError(f"{name} = {value!r}: wrong type for a {type(var).__name__}")
            if var.causality == Fmi2Causality.parameter and self.initialized():
                cur = getattr(self, name)
                same = value == cur or (value != value and cur != cur)
                if not same:
                    raise ValueError(f"parameter {name} = {value!r} differs from the initialized "
                                     f"instance's {cur!r}: a state cannot change parameters")
            if var.setter is not None:
                out[name] = (var, value)
        return out

    def _set_fmu_state(self, state):
        try:
            values = self._check_state(state)
            self._restore_extras(state)
        except ValueError as e:
            self.error(f"{type(self).__name__}: bad FMU state, not restored: {e}")
            raise
        for var, value in values.values():
            var.setter(value)

    def _restore_extras(self, state: dict) -> None:
        """Check and apply the adapter's extras (all checked before anything is applied)."""

    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        used = sorted(set(self._units.values()))
        if used:
            ud = Element("UnitDefinitions")
            for u in used:
                e = SubElement(ud, "Unit", {"name": u})
                if _SI[u]:
                    SubElement(e, "BaseUnit", {k: str(v) for k, v in _SI[u].items()})
            # FMI 2.0 order: CoSimulation, UnitDefinitions, TypeDefinitions, LogCategories, ...
            idx = [i for i, c in enumerate(root) if c.tag == "CoSimulation"][0] + 1
            root.insert(idx, ud)
        mv = root.find("ModelVariables")
        for sv in mv:
            real = sv.find("Real")
            if real is not None and sv.get("name") in self._units:
                real.set("unit", self._units[sv.get("name")])
        return root

    def warn(self, msg: str) -> None:
        self.log(msg, Fmi2Status.warning)

    def error(self, msg: str) -> None:
        self.log(msg, Fmi2Status.error)

    def guarded(self, what: str, fn) -> bool:
        """Run ``fn``; an exception is logged, never propagated to the host."""
        try:
            fn()
            return True
        except Exception as e:  # noqa: BLE001 - the host must never see a Python exception
            self.error(f"{what}: {type(e).__name__}: {e}\n{traceback.format_exc(limit=3)}")
            return False


def _joint_name(name: str, i: int) -> str:
    """FMU name of joint ``i`` (0-based) of a per-joint field: ``q_min`` → ``q1_min``."""
    head, _, tail = name.partition("_")
    return f"{head}{i + 1}_{tail}"


def arm_variables():
    """``(name, start, unit, meaning)`` of the arm and limit parameters, generated from
    :class:`guard.params.ArmParams` and :class:`~guard.params.Limits` (paper defaults)."""
    from dataclasses import fields

    from guard.params import PAPER_ARM, PAPER_HIGH, ArmParams, Limits
    out = [(f.name, float(getattr(PAPER_ARM, f.name)), f.metadata["unit"], f.metadata["doc"])
           for f in fields(ArmParams)]
    for f in fields(Limits):
        out += [(_joint_name(f.name, i), float(getattr(PAPER_HIGH, f.name)[i]), f.metadata["unit"],
                 f.metadata["doc"].format(i=i + 1)) for i in range(2)]
    return out


#: FMU value of a GuardParams field whose Python default is None ("derive it").
DERIVED = -1.0


def guard_variables():
    """``(kind, name, start, unit, meaning)`` of the guard's tuning, generated from
    :class:`guard.params.GuardParams`; a field defaulting to None becomes a Real whose
    start, −1, means "derived" (:data:`DERIVED`)."""
    from dataclasses import fields

    from guard.params import GuardParams
    gp = GuardParams()
    out = []
    for f in fields(GuardParams):
        v = getattr(gp, f.name)
        doc = f.metadata["doc"]
        if v is None:
            out.append(("real", f.name, DERIVED, f.metadata["unit"], f"{doc}; -1 selects that default"))
        else:
            kind = {bool: "bool", int: "int", float: "real", str: "str"}[type(v)]
            out.append((kind, f.name, v, f.metadata["unit"], doc))
    return out


def declare_arm(slave: ArmguardSlave, role: str) -> None:
    for name, start, unit, desc in arm_variables():
        slave.declare("real", name, start, unit, f"{desc} ({role})")


def _finite(slave, names):
    for name in names:
        v = getattr(slave, name)
        if not isinstance(v, (int, float)) or v != v or v in (float("inf"), float("-inf")):
            raise ValueError(f"parameter {name} = {v!r} is not a finite number")


def arm_and_limits(slave):
    """Build the library records from the parameters; ValueError names the bad one."""
    from dataclasses import fields

    from guard.params import ArmParams, Limits
    _finite(slave, [n for n, *_ in arm_variables()])
    arm = ArmParams(**{f.name: getattr(slave, f.name) for f in fields(ArmParams)})
    lim = Limits(**{f.name: tuple(getattr(slave, _joint_name(f.name, i)) for i in range(2))
                    for f in fields(Limits)})
    return arm, lim


def guard_params(slave):
    """:class:`guard.params.GuardParams` from the parameters (validated there; the error
    names the field, which is the FMU variable's name)."""
    from guard.params import GuardParams
    defaults = GuardParams()
    kw = {}
    for kind, name, *_ in guard_variables():
        v = getattr(slave, name)
        if getattr(defaults, name) is None and isinstance(v, (int, float)) and v == DERIVED:
            v = None
        kw[name] = v
    return GuardParams(**kw)
