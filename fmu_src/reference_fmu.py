"""Reference.fmu: a reference trajectory q_d(t), its speed and acceleration."""
import math
from dataclasses import fields

from fmu_common import ArmguardSlave, numba_cache_dir

numba_cache_dir()

from guard.reference import PROFILES, make_reference  # noqa: E402


def _numbers():
    """Flattened numeric fields of every profile: (profile, field, index, default)."""
    out = []
    for prof, cls in PROFILES.items():
        for f in fields(cls):
            d = f.default
            if isinstance(d, tuple):
                out += [(prof, f.name, i, float(v)) for i, v in enumerate(d)]
            else:
                out.append((prof, f.name, None, float(d)))
    return out


def _vname(prof, field, i):
    return f"{prof}_{field}" + ("" if i is None else f"_{i + 1}")


class Reference(ArmguardSlave):
    description = ("Reference trajectory for the two-link arm; profile 'paper' is the paper's "
                   "eq 41-42 (ramps into the upper limits, back out after 1.6 s) (armguard).")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.declare("str", "profile", "paper", None, f"profile: one of {', '.join(PROFILES)}")
        for prof, field, i, d in _numbers():
            self.declare("real", _vname(prof, field, i), d, None, f"{prof} profile: {field}")
        r = make_reference("paper")(0.0)
        for j, (nm, unit, desc) in enumerate((("q{}_ref", "rad", "reference angle"),
                                              ("dq{}_ref", "rad/s", "reference speed"),
                                              ("ddq{}_ref", "rad/s2", "reference acceleration"))):
            for k in range(2):
                self.declare("real", nm.format(k + 1), float(r[j][k]), unit, f"{desc} of joint {k + 1}", "output")
        self._ref = None

    def initialized(self) -> bool:
        return self._ref is not None

    def _publish(self, t):
        q, dq, ddq = self._ref(t)
        self.q1_ref, self.q2_ref = float(q[0]), float(q[1])
        self.dq1_ref, self.dq2_ref = float(dq[0]), float(dq[1])
        self.ddq1_ref, self.ddq2_ref = float(ddq[0]), float(ddq[1])

    def exit_initialization_mode(self):
        try:
            if self.profile not in PROFILES:
                raise ValueError(f"parameter profile = {self.profile!r}; choose from {list(PROFILES)}")
            nums = {}
            for prof, field, i, _ in _numbers():
                if prof != self.profile:
                    continue
                v = getattr(self, _vname(prof, field, i))
                if not math.isfinite(v):
                    raise ValueError(f"parameter {_vname(prof, field, i)} is not finite")
                if i is None:
                    nums[field] = int(v) if field in ("seed", "n_terms") else v
                else:
                    nums.setdefault(field, []).append(v)
            self._ref = make_reference(self.profile, **nums)
            self._publish(getattr(self, "_t0", 0.0))
        except Exception as e:  # noqa: BLE001
            self.error(f"Reference: bad parameters: {e}")
            raise
        return True

    def do_step(self, current_time, step_size):
        try:
            if self._ref is not None:
                self._publish(current_time + step_size)
        except Exception as e:  # noqa: BLE001
            self.error(f"Reference: {type(e).__name__}: {e}")
        return True
