"""armguard's core: a provably safe joint-limit guard for a two-link arm.

Interval analysis over critically damped stopping paths (Wang et al., "Dynamic
Interference Avoidance of 2-DOF Robot Arms Using Interval Analysis"), made sound:
outward rounding, both limits and directions, current-step torque, exact ZOH prediction.
"""
import os as _os


def _numba_cache_per_source_version() -> None:
    """Point numba's cache at a folder keyed by a hash of this package's sources.

    numba invalidates a cached function when its own file changes, but not when a function
    it calls from another module does: a kernel compiled before ``certificate.py`` changed
    would keep the old certificate (seen here: the sampled foil silently ran the interval
    check for an hour of development). A folder per source version rules that out.

    The root is the user's own ``NUMBA_CACHE_DIR`` if set (else ``~/.cache/armguard/numba``);
    it is remembered in ``ARMGUARD_NUMBA_ROOT`` so that a child process (a Dask worker, an
    FMU host) that imports ``guard`` again lands in the same folder instead of nesting one.
    """
    from ._cache import install, source_hash

    h = source_hash()
    root = (_os.environ.get("ARMGUARD_NUMBA_ROOT") or _os.environ.get("NUMBA_CACHE_DIR")
            or _os.path.join(_os.environ.get("XDG_CACHE_HOME", _os.path.expanduser("~/.cache")),
                             "armguard", "numba"))
    _os.environ["ARMGUARD_NUMBA_ROOT"] = root
    _os.environ["NUMBA_CACHE_DIR"] = _os.path.join(root, h[:16])
    import numba.core.config as _cfg
    _cfg.reload_config()
    # keyed by content, not path: any copy of these sources (an FMU's) finds the same cache
    install(_os.environ["NUMBA_CACHE_DIR"], h)


_numba_cache_per_source_version()

from .guard import Command, IntervalGuard, Mode, Reference, State  # noqa: E402
from .params import PAPER_ARM, PAPER_HIGH, PAPER_LOW, ArmParams, GuardParams, Limits  # noqa: E402

__all__ = ["ArmParams", "Limits", "GuardParams", "IntervalGuard", "State", "Reference",
           "Command", "Mode", "PAPER_ARM", "PAPER_HIGH", "PAPER_LOW"]
__version__ = "0.2.0"
