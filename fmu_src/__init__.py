"""FMI 2.0 co-simulation FMUs (pythonfmu) over the guard library, and an fmpy master."""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["fmu_dir", "fresh_host_env"]


def fmu_dir(override=None) -> Path:
    """The one FMU folder that ``armguard build``, ``check``, ``demo`` and ``--via fmu`` use.

    ``override`` (a command-line ``--dest``/``--fmu-dir``) if given, else the environment
    variable ``ARMGUARD_FMU_DIR``, else ``dist/fmu`` in the project folder (never relative
    to the working directory, so every command finds what ``build`` wrote).
    """
    if override:
        return Path(override).resolve()
    env = os.environ.get("ARMGUARD_FMU_DIR")
    if env:
        return Path(env).resolve()
    return Path(__file__).resolve().parent.parent / "dist" / "fmu"


def fresh_host_env(home) -> dict:
    """This process's environment as a host on a fresh machine would have it: ``home`` as
    its (empty) home and cache home, and none of the numba/armguard cache settings or the
    ``PYTHONPATH`` this process may carry (the FMUs' cold start, docs/design.md §9)."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", "ARMGUARD_NUMBA_ROOT", "NUMBA_CPU_NAME", "PYTHONPATH")}
    env.update(HOME=str(home), XDG_CACHE_HOME=os.path.join(str(home), "cache"))
    return env
