"""FMI 2.0 co-simulation FMUs (pythonfmu) over the guard library, and an fmpy master."""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["fmu_dir"]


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
