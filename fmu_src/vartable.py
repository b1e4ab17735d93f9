"""The FMUs' variable tables, read from their model descriptions (one source: the FMU
adapters' declarations), as Markdown for the README (``python -m fmu_src.vartable``)."""
from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["variable_table"]


def variable_table(fmu_path) -> str:
    """Markdown table ``| name | causality | unit | start | meaning |`` of one FMU."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu_path))
    rows = ["| name | causality | unit | start | meaning |", "|---|---|---|---|---|"]
    for v in md.modelVariables:
        start = "" if v.start is None else str(v.start)
        rows.append(f"| `{v.name}` | {v.causality} | {v.unit or ''} | {start} | {v.description or ''} |")
    return "\n".join(rows)


def main(argv=None) -> int:
    folder = Path((argv or sys.argv[1:] or ["dist/fmu"])[0])
    for name in ("ArmGuard", "TwoLinkArm"):
        print(f"### {name}.fmu\n\n{variable_table(folder / f'{name}.fmu')}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
