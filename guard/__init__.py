"""armguard's core: a provably safe joint-limit guard for a two-link arm.

Interval analysis over critically damped stopping paths (Wang et al., "Dynamic
Interference Avoidance of 2-DOF Robot Arms Using Interval Analysis"), made sound:
outward rounding, both limits and directions, current-step torque, exact ZOH prediction.
"""
from .guard import Command, IntervalGuard, Mode, Reference, State
from .params import PAPER_ARM, PAPER_HIGH, PAPER_LOW, ArmParams, GuardParams, Limits

__all__ = ["ArmParams", "Limits", "GuardParams", "IntervalGuard", "State", "Reference",
           "Command", "Mode", "PAPER_ARM", "PAPER_HIGH", "PAPER_LOW"]
__version__ = "0.1.0"
