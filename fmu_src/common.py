"""Shared by the FMU adapters: units in the model description, declarative variables,
a numba cache that survives the FMU's fresh extraction folder, and safe logging."""
from __future__ import annotations

import os
import traceback
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

UNITS = ("rad", "rad/s", "rad/s2", "N.m", "kg", "m", "kg.m2", "s", "m/s2", "1/s", "1/s2")
_SI = {"rad": {}, "rad/s": {"s": -1}, "rad/s2": {"s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2},
       "kg": {"kg": 1}, "m": {"m": 1}, "kg.m2": {"kg": 1, "m": 2}, "s": {"s": 1},
       "m/s2": {"m": 1, "s": -2}, "1/s": {"s": -1}, "1/s2": {"s": -2}}


def _cache_root() -> str:
    return os.path.join(os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "armguard")


def numba_cache_dir() -> str:
    """Make the shipped ``guard`` library importable from a stable place, with a persistent
    numba cache.

    Each instantiation extracts the FMU to a fresh folder, and numba keys its cache by the
    source path: imported from there, the kernels would recompile (~15 s) every time
    (docs/design.md §10). So the shipped copy (``resources/guard``) is copied once to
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
    shipped = os.path.join(os.path.dirname(os.path.abspath(__file__)), "guard")
    if os.path.isdir(shipped):
        h = hashlib.sha256()
        for name in sorted(os.listdir(shipped)):
            if name.endswith(".py"):
                with open(os.path.join(shipped, name), "rb") as f:
                    h.update(name.encode() + f.read())
        lib = os.path.join(root, "lib", h.hexdigest()[:16])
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


ARM_PARAMS = (
    ("m1", 4.185, "kg", "mass of link 1"),
    ("m2", 2.854, "kg", "mass of link 2"),
    ("l1", 0.1605, "m", "length of link 1"),
    ("l2", 0.175, "m", "length of link 2"),
    ("lc1", 0.1605 / 2, "m", "centre of mass of link 1 from joint 1"),
    ("lc2", 0.175 / 2, "m", "centre of mass of link 2 from joint 2"),
    ("I1", 4.185 * 0.1605 ** 2 / 12, "kg.m2", "inertia of link 1 about its centre of mass"),
    ("I2", 2.854 * 0.175 ** 2 / 12, "kg.m2", "inertia of link 2 about its centre of mass"),
    ("g", 0.0, "m/s2", "gravity along -y (0: horizontal plane)"),
)
LIMIT_PARAMS = (
    ("q1_min", -2.0943951023931953, "rad", "lower limit of joint 1"),
    ("q1_max", 2.0943951023931953, "rad", "upper limit of joint 1"),
    ("q2_min", -2.0943951023931953, "rad", "lower limit of joint 2"),
    ("q2_max", 2.0943951023931953, "rad", "upper limit of joint 2"),
    ("tau1_max", 2.5, "N.m", "torque limit of joint 1"),
    ("tau2_max", 1.0, "N.m", "torque limit of joint 2"),
    ("v1_max", 3.0, "rad/s", "speed limit of joint 1"),
    ("v2_max", 3.0, "rad/s", "speed limit of joint 2"),
)


def declare_arm(slave: ArmguardSlave, role: str) -> None:
    for name, start, unit, desc in ARM_PARAMS + LIMIT_PARAMS:
        slave.declare("real", name, start, unit, f"{desc} ({role})")


def arm_and_limits(slave):
    """Build the library records from the parameters; ValueError names the bad one."""
    from guard.params import ArmParams, Limits
    for name, *_ in ARM_PARAMS + LIMIT_PARAMS:
        v = getattr(slave, name)
        if not isinstance(v, (int, float)) or v != v or v in (float("inf"), float("-inf")):
            raise ValueError(f"parameter {name} = {v!r} is not a finite number")
    arm = ArmParams(slave.m1, slave.m2, slave.l1, slave.l2, slave.lc1, slave.lc2, slave.I1,
                    slave.I2, slave.g)
    lim = Limits((slave.q1_min, slave.q2_min), (slave.q1_max, slave.q2_max),
                 (slave.v1_max, slave.v2_max), (slave.tau1_max, slave.tau2_max))
    return arm, lim
