"""Scenario library: named, seeded scenarios loaded from TOML data (``scenarios.toml``)."""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path


from guard.params import LIMIT_PRESETS, PAPER_ARM, PAPER_HIGH, ArmParams, GuardParams, Limits
from guard.reference import make_reference
from guard.sim import Noise

__all__ = ["Scenario", "ScenarioError", "load_scenarios", "get_scenario", "write_random_scenarios",
           "scenario_from_entry", "DEFAULT_FILE", "MASTERS"]

DEFAULT_FILE = Path(__file__).with_name("scenarios.toml")
_TOP = {"description", "reference", "limits", "arm", "model_mass_factor", "plant_mass_factor",
        "dt", "t_end", "noise_std", "seed", "q0", "dq0", "master", "plant", "noise", "guard"}
_NOISE = {"kind", "q", "dq"}
#: How the master orders the FMUs: the torque reaches the plant at once, or one step late.
MASTERS = ("gauss-seidel", "jacobi")
_ARM = {"m1", "m2", "l1", "l2", "lc1", "lc2", "I1", "I2", "g"}
_LIM = {"tau_max", "q_min", "q_max", "v_max"}
#: What a file leaves out: the paper's arm (as rods: lc and I follow m and l) and high limits.
_PAPER = {"arm": {k: getattr(PAPER_ARM, k) for k in ("m1", "m2", "l1", "l2", "g")},
          "limits": {k: list(getattr(PAPER_HIGH, k)) for k in _LIM}}


def _limits_table(v, where) -> dict:
    """A ``limits`` value: a table, or the name of a preset (:data:`guard.params.LIMIT_PRESETS`)."""
    if isinstance(v, str):
        if v not in LIMIT_PRESETS:
            raise ScenarioError(f"{where}: unknown preset {v!r}; choose from {sorted(LIMIT_PRESETS)}")
        return {k: list(getattr(LIMIT_PRESETS[v], k)) for k in _LIM}
    if not isinstance(v, dict):
        raise ScenarioError(f"{where}: expected a table or a preset name, got {v!r}")
    return v


class ScenarioError(ValueError):
    """A scenario file or entry is invalid; the message names the field."""


@dataclass(frozen=True)
class Scenario:
    """One scenario at one control period.

    Attributes
    ----------
    name : str
    description : str
    arm : ArmParams        the plant's true parameters
    model : ArmParams      the guard's / baselines' model
    limits : Limits
    reference_spec : dict  profile name and numbers (see :mod:`guard.reference`)
    dt : float             control period [s]
    t_end : float          horizon [s]
    noise_std : float      measurement noise std [rad, rad/s]
    seed : int
    q0, dq0 : tuple        initial state [rad], [rad/s]
    master : str           "gauss-seidel" (torque applied at once) or "jacobi" (one step
                           late); the guard runs with its defaults, which cover both
    noise : Noise or None  bounded or worst-case measurement error (replaces noise_std)
    guard_options : dict   GuardParams fields the interval guard is built with (what it is
                           told: ``param_uncertainty``, ``noise_q``, ...); other methods
                           ignore them
    """

    name: str
    description: str
    arm: ArmParams
    model: ArmParams
    limits: Limits
    reference_spec: dict
    dt: float
    t_end: float
    noise_std: float = 0.0
    seed: int = 0
    q0: tuple = ()
    dq0: tuple = ()
    master: str = "gauss-seidel"
    noise: Noise | None = None
    guard_options: dict = field(default_factory=dict)

    @property
    def reference(self):
        return make_reference(**self.reference_spec)

    @property
    def key(self) -> str:
        return f"{self.name}@{self.dt * 1e3:g}ms"

    def at(self, dt: float) -> "Scenario":
        return replace(self, dt=float(dt))


def _num(v, where):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ScenarioError(f"{where}: expected a finite number, got {v!r}")
    return float(v)


def _pair(v, where):
    if not isinstance(v, list) or len(v) != 2:
        raise ScenarioError(f"{where}: expected a list of two numbers, got {v!r}")
    return tuple(_num(x, f"{where}[{i}]") for i, x in enumerate(v))


def _arm(d, where) -> ArmParams:
    bad = set(d) - _ARM
    if bad:
        raise ScenarioError(f"{where}: unknown field(s) {sorted(bad)}; known: {sorted(_ARM)}")
    vals = {k: _num(v, f"{where}.{k}") for k, v in d.items()}
    for k in ("m1", "m2", "l1", "l2"):
        if k not in vals:
            raise ScenarioError(f"{where}.{k}: missing")
    base = ArmParams.rods(vals["m1"], vals["m2"], vals["l1"], vals["l2"], vals.get("g", 0.0))
    try:
        return replace(base, **{k: v for k, v in vals.items()
                                if k in ("lc1", "lc2", "I1", "I2")})
    except ValueError as e:
        raise ScenarioError(f"{where}: {e}") from None


def _limits(d, where) -> Limits:
    bad = set(d) - _LIM
    if bad:
        raise ScenarioError(f"{where}: unknown field(s) {sorted(bad)}; known: {sorted(_LIM)}")
    try:
        return Limits(**{k: _pair(v, f"{where}.{k}") for k, v in d.items()})
    except ValueError as e:
        raise ScenarioError(f"{where}: {e}") from None


def _scaled(arm: ArmParams, entry: dict, where: str) -> ArmParams:
    f = _num(entry.get(where.rsplit(".", 1)[1], 1.0), where)
    if f <= 0:
        raise ScenarioError(f"{where}: must be > 0")
    return arm if f == 1.0 else arm.scaled(f)


def _build(name, entry, defaults) -> list[Scenario]:
    where = f"scenario.{name}"
    if not isinstance(entry, dict):
        raise ScenarioError(f"{where}: expected a table")
    bad = set(entry) - _TOP
    if bad:
        raise ScenarioError(f"{where}: unknown field(s) {sorted(bad)}; known: {sorted(_TOP)}")
    arm_d = {**_PAPER["arm"], **defaults.get("arm", {}), **entry.get("arm", {})}
    lim_d = {**_PAPER["limits"], **_limits_table(defaults.get("limits", {}), "defaults.limits"),
             **_limits_table(entry.get("limits", {}), f"{where}.limits")}
    nominal = _arm(arm_d, f"{where}.arm")
    limits = _limits(lim_d, f"{where}.limits")
    arm, model = (_scaled(nominal, entry, f"{where}.{k}") for k in ("plant_mass_factor",
                                                                    "model_mass_factor"))
    arm = _plant(arm, entry.get("plant", {}), f"{where}.plant")
    noise_obj = _noise(entry.get("noise"), f"{where}.noise")
    gopts = _guard_options(entry.get("guard", {}), f"{where}.guard")
    ref = entry.get("reference")
    if not isinstance(ref, dict) or "profile" not in ref:
        raise ScenarioError(f"{where}.reference: expected a table with a 'profile'")
    try:
        refobj = make_reference(**ref)
        refobj(0.0)
    except (ValueError, TypeError) as e:
        raise ScenarioError(f"{where}.reference: {e}") from None
    dts = entry.get("dt", defaults.get("dt", 0.001))
    dts = dts if isinstance(dts, list) else [dts]
    dts = [_num(x, f"{where}.dt") for x in dts]
    if not dts or any(x <= 0 or x > 0.1 for x in dts):
        raise ScenarioError(f"{where}.dt: every control period must be in (0, 0.1] s, got {dts}")
    t_end = _num(entry.get("t_end", defaults.get("t_end", 5.0)), f"{where}.t_end")
    if t_end <= 0:
        raise ScenarioError(f"{where}.t_end: must be > 0")
    noise = _num(entry.get("noise_std", 0.0), f"{where}.noise_std")
    if noise < 0:
        raise ScenarioError(f"{where}.noise_std: must be >= 0")
    seed = entry.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise ScenarioError(f"{where}.seed: expected an integer, got {seed!r}")
    r0 = refobj(0.0)
    q0 = _pair(entry["q0"], f"{where}.q0") if "q0" in entry else tuple(map(float, r0[0]))
    dq0 = _pair(entry["dq0"], f"{where}.dq0") if "dq0" in entry else tuple(map(float, r0[1]))
    master = entry.get("master", defaults.get("master", "gauss-seidel"))
    if master not in MASTERS:
        raise ScenarioError(f"{where}.master: expected one of {list(MASTERS)}, got {master!r}")
    desc = entry.get("description", "")
    if not isinstance(desc, str):
        raise ScenarioError(f"{where}.description: expected a string")
    return [Scenario(name, desc, arm, model, limits, dict(ref), dt, t_end, noise, seed, q0, dq0,
                     master, noise_obj, gopts) for dt in dts]


def _plant(arm: ArmParams, d, where) -> ArmParams:
    """The true plant: the arm with a ``plant`` table's values (any of m1 … I2) replaced."""
    if not isinstance(d, dict):
        raise ScenarioError(f"{where}: expected a table")
    bad = set(d) - (_ARM - {"g"})
    if bad:
        raise ScenarioError(f"{where}: unknown field(s) {sorted(bad)}; known: {sorted(_ARM - {'g'})}")
    try:
        return replace(arm, **{k: _num(v, f"{where}.{k}") for k, v in d.items()})
    except ValueError as e:
        raise ScenarioError(f"{where}: {e}") from None


def _noise(d, where):
    if d is None:
        return None
    if not isinstance(d, dict) or set(d) - _NOISE:
        raise ScenarioError(f"{where}: expected a table with fields {sorted(_NOISE)}, got {d!r}")
    try:
        return Noise(d.get("kind", "uniform"), _num(d.get("q", 0.0), f"{where}.q"),
                     _num(d.get("dq", 0.0), f"{where}.dq"))
    except ValueError as e:
        raise ScenarioError(f"{where}: {e}") from None


def _guard_options(d, where) -> dict:
    """A ``guard`` table: GuardParams fields, checked by building them."""
    if not isinstance(d, dict):
        raise ScenarioError(f"{where}: expected a table")
    known = {f.name for f in fields(GuardParams)}
    bad = set(d) - known
    if bad:
        raise ScenarioError(f"{where}: unknown field(s) {sorted(bad)}; known: {sorted(known)}")
    try:
        GuardParams(**d)
    except (ValueError, TypeError) as e:
        raise ScenarioError(f"{where}: {e}") from None
    return dict(d)


def scenario_from_entry(name: str, entry: dict, defaults: dict | None = None) -> Scenario:
    """The scenario of one table (as in a scenario file), at its first control period."""
    return _build(name, entry, defaults or {})[0]


def load_scenarios(path=None) -> dict[str, list[Scenario]]:
    """Load a scenario file: name → one :class:`Scenario` per control period."""
    path = Path(path) if path else DEFAULT_FILE
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: not valid TOML: {e}") from None
    bad = set(data) - {"defaults", "scenario"}
    if bad:
        raise ScenarioError(f"{path}: unknown top-level table(s) {sorted(bad)}")
    defaults = data.get("defaults", {})
    entries = data.get("scenario", {})
    if not entries:
        raise ScenarioError(f"{path}: no [scenario.NAME] tables")
    return {name: _build(name, e, defaults) for name, e in entries.items()}


def get_scenario(name: str, dt: float | None = None, path=None) -> Scenario:
    """One scenario by name; ``dt`` picks (or overrides) the control period."""
    lib = load_scenarios(path)
    if name not in lib:
        raise ScenarioError(f"unknown scenario {name!r}; choose from {sorted(lib)}")
    sc = lib[name][0]
    return sc if dt is None else sc.at(dt)


def random_scenarios_header(n: int, seed: int, masters, uncertainty: float,
                            noise: dict | None) -> str:
    """The first line of :func:`write_random_scenarios`' file (without its ``# ``): what drew
    it, so that a resumed sweep can tell the file is the one its arguments would draw."""
    return (f"randomized scenarios written by armguard (bench --random {n} --seed {seed}, "
            f"masters {', '.join(masters)}, uncertainty {uncertainty:g}, noise {noise})")


def write_random_scenarios(path, n: int, seed: int = 0, masters=("gauss-seidel",),
                           uncertainty: float = 0.0, noise: dict | None = None,
                           jobs: int | None = 1, progress: bool = False) -> Path:
    """Write ``n`` seeded randomized scenarios (as data, :mod:`bench.randomized`) to the TOML
    file ``path``; ``masters`` are the master orderings drawn from; ``uncertainty`` and
    ``noise`` draw true plants and measurement errors the guard is told the bounds of
    (:func:`bench.randomized.uncertain`); ``jobs`` processes draw them (None: every core),
    the same tables for any count. The file loads with :func:`load_scenarios` like
    the library itself."""
    from .randomized import random_entries, write_entries
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ScenarioError(f"--random: the number of scenarios must be an integer >= 1, got {n!r}")
    header = random_scenarios_header(n, seed, masters, uncertainty, noise)
    return write_entries(path, random_entries(n, seed, masters=tuple(masters),
                                              uncertainty=uncertainty, noise=noise, jobs=jobs,
                                              progress=progress), header)
