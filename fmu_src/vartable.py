"""The FMUs' variable tables, read from their model descriptions (one source: the FMU
adapters' declarations), as Markdown for the README (``python -m fmu_src.vartable``)."""
from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["variable_table", "tables", "update_readme"]


def variable_table(fmu_path) -> str:
    """Markdown table ``| name | causality | unit | start | meaning |`` of one FMU."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu_path))
    rows = ["| name | causality | unit | start | meaning |", "|---|---|---|---|---|"]
    for v in md.modelVariables:
        start = "" if v.start is None else str(v.start)
        rows.append(f"| `{v.name}` | {v.causality} | {v.unit or ''} | {start} | {v.description or ''} |")
    return "\n".join(rows)


def tables(folder) -> str:
    """The README section: one table per FMU the host wires (guard and plant)."""
    return "\n".join(f"### {name}.fmu\n\n{variable_table(folder / f'{name}.fmu')}\n"
                     for name in ("ArmGuard", "TwoLinkArm"))


def update_readme(readme: Path, folder) -> None:
    """Replace the tables in ``readme`` (from "### ArmGuard.fmu" to the next "## " heading)."""
    text = readme.read_text()
    start = text.index("### ArmGuard.fmu")
    end = text.index("\n## ", start) + 1
    readme.write_text(text[:start] + tables(folder) + "\n" + text[end:])


def main(argv=None) -> int:
    """``python -m fmu_src.vartable [FMU_DIR] [--update README.md]``."""
    from . import fmu_dir
    args = list(sys.argv[1:] if argv is None else argv)
    readme = None
    if "--update" in args:
        i = args.index("--update")
        readme = Path(args[i + 1])
        del args[i:i + 2]
    folder = fmu_dir(args[0] if args else None)
    if readme is not None:
        update_readme(readme, folder)
    else:
        print(tables(folder))
    return 0


if __name__ == "__main__":
    sys.exit(main())
