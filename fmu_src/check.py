"""``armguard check``: validate each FMU (fmpy, and fmutool when installed) and smoke-run them."""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from .build import FMUS

__all__ = ["check_all", "validate", "fmutool_check"]


def validate(path: Path) -> list[str]:
    from fmpy.validation import validate_fmu
    return [f"{path.name}: {p}" for p in validate_fmu(str(path))]


def fmutool_check(path: Path) -> list[str] | None:
    """Problems reported by ``fmutool -check`` (fmu-manipulation-toolbox); None if absent."""
    import sys
    exe = shutil.which("fmutool") or shutil.which("fmutool", path=str(Path(sys.executable).parent))
    if exe is None:
        return None
    r = subprocess.run([exe, "-input", str(path), "-check"], capture_output=True, text=True, timeout=300)
    out = r.stdout + r.stderr
    ok = "seems to be compliant with FMI-2.0" in out and "No semantic error" in out
    return [] if (ok and r.returncode == 0) else [f"{path.name}: fmutool: {out.strip()[-400:]}"]


def check_all(dest: Path | None = None) -> list[str]:
    """Validate every FMU in ``dest`` (default :func:`fmu_src.fmu_dir`), then smoke-run them
    with their default parameters, as a host that sets none would."""
    from . import fmu_dir
    from .master import run_defaults

    dest = fmu_dir(dest)
    problems = []
    for name in FMUS:
        p = dest / f"{name}.fmu"
        if not p.exists():
            problems.append(f"{p}: missing (run `armguard build`)")
            continue
        problems += validate(p)
        ft = fmutool_check(p)
        if ft is None:
            print(f"note: fmutool not installed; {name}.fmu checked by fmpy only")
        else:
            problems += ft
    if problems:
        return problems
    tr = run_defaults(1.5, fmu_dir=dest)
    m = tr.metrics()
    if m.max_violation_rad > 0:
        problems.append(f"smoke run: violation {m.max_violation_rad:g} rad")
    if not ((tr.mode[:-1] >= 0) & (tr.mode[:-1] <= 2)).all():
        problems.append("smoke run: unexpected guard modes")
    print(f"smoke run, default parameters (paper-high), 1.5 s: max violation {m.max_violation_rad:g} rad, "
          f"interventions {m.interventions}, fallbacks {m.fallbacks}")
    return problems
