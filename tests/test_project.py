"""The project's own hygiene: it stands alone, its kernel layout is defined once by name,
its stages stay small, its layers import downward, its parameters carry units."""
import ast
import re
import subprocess
from dataclasses import fields
from pathlib import Path

import pytest

from guard import layout
from guard.params import ArmParams, GuardParams, Limits

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("guard", "baselines", "bench", "fmu_src", "benchmarks")


def _tracked(*suffixes):
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True).stdout.split()
    files = [ROOT / f for f in out if f.endswith(suffixes)]
    return files or [p for s in suffixes for p in ROOT.rglob(f"*{s}")
                     if ".venv" not in p.parts and "dist" not in p.parts]


def _sources():
    return [p for pkg in PACKAGES for p in sorted((ROOT / pkg).glob("*.py"))]


def test_nothing_points_outside_the_repository():
    for p in _tracked(".py", ".md", ".toml", ".cfg", ".txt"):
        text = p.read_text(errors="replace")
        if p.name == "test_project.py":
            continue
        assert "../shared" not in text and "DESIGN" not in text, p


def test_every_cited_design_section_exists():
    heads = set(re.findall(r"^#+ (\d+(?:\.\d+)?)[ .]", (ROOT / "docs" / "design.md").read_text(), re.M))
    cited = set()
    for p in _tracked(".py", ".md", ".toml"):
        for m in re.finditer(r"design\.md[^§\n]{0,12}§((?:\d+(?:\.\d+)?)(?:[–,-] ?§?\d+(?:\.\d+)?)*)",
                             p.read_text(errors="replace")):
            for s in re.findall(r"\d+(?:\.\d+)?", m.group(1)):
                cited.add((s, p.name))
    assert cited, "the code cites the design document"
    missing = sorted((s, f) for s, f in cited if s not in heads)
    assert not missing, missing


@pytest.mark.parametrize("fields_, prefix, size", [(layout.PARAM_FIELDS, "P_", layout.P_SIZE),
                                                   (layout.REF_FIELDS, "R_", layout.R_SIZE)])
def test_kernel_layout_is_one_table_of_unique_names(fields_, prefix, size):
    names = [n for n, _ in fields_]
    assert len(set(names)) == len(names) == size
    assert [getattr(layout, prefix + n) for n in names] == list(range(size))
    assert all(doc for _, doc in fields_)
    assert layout.P_QMIN == (layout.P_QMIN1, layout.P_QMIN2)


# P[5], P_QMIN1 + 2, r[6], u1[9]: a vector addressed by number instead of by name
_OFFSET = re.compile(r"\bP\[\d|\bP_[A-Z0-9]+ *[+\-] *\d|\br\[\d|\b[ud][12]\[\d|\bm\[\d")


def test_no_module_addresses_the_kernel_vectors_by_number():
    bad = []
    for p in _sources() + sorted((ROOT / "tests").glob("*.py")):
        if p.name == "test_project.py":
            continue
        for i, line in enumerate(p.read_text().splitlines(), 1):
            code = line.split("#", 1)[0]
            if _OFFSET.search(code):
                bad.append(f"{p.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not bad, "\n".join(bad)


def test_offset_check_can_fail():
    assert _OFFSET.search("x = P[P_QMIN1 + 2 * i]") and _OFFSET.search("lam = u1[9]")
    assert not _OFFSET.search("x = P[P_QMIN[i]]")


def _functions():
    for p in _sources():
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                yield f"{p.relative_to(ROOT)}:{node.name}", node.end_lineno - node.lineno + 1


def test_functions_stay_small_enough_to_read():
    """Stages are functions of their own (the guard step was 214 lines once)."""
    long = sorted((n, f) for f, n in _functions() if n > 70)
    assert not long, long


def test_layers_import_downward():
    """guard imports nothing of ours; baselines only guard; fmu_src only guard."""
    allowed = {"guard": {"guard"}, "baselines": {"guard", "baselines"},
               "fmu_src": {"guard", "fmu_src", "fmu_common"}}
    ours = set(PACKAGES) | {"fmu_common"}
    for pkg, ok in allowed.items():
        for p in sorted((ROOT / pkg).glob("*.py")):
            for node in ast.walk(ast.parse(p.read_text())):
                mods = []
                if isinstance(node, ast.Import):
                    mods = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    mods = [node.module]
                for m in mods:
                    top = m.split(".")[0]
                    assert top not in ours or top in ok, f"{p.relative_to(ROOT)} imports {m}"


@pytest.mark.parametrize("cls", [ArmParams, Limits, GuardParams])
def test_parameter_fields_carry_unit_and_meaning(cls):
    """The FMU variable declarations and tables are generated from these."""
    for f in fields(cls):
        assert "unit" in f.metadata and f.metadata.get("doc"), (cls.__name__, f.name)
        assert f.name in (cls.__doc__ or ""), f"{cls.__name__}.{f.name} is not documented"


def test_fmu_folder_precedence(monkeypatch, tmp_path):
    from fmu_src import fmu_dir
    monkeypatch.delenv("ARMGUARD_FMU_DIR", raising=False)
    assert fmu_dir() == ROOT / "dist" / "fmu"
    monkeypatch.setenv("ARMGUARD_FMU_DIR", str(tmp_path / "env"))
    assert fmu_dir() == tmp_path / "env"
    assert fmu_dir(tmp_path / "opt") == tmp_path / "opt"


def test_paper_numbers_are_written_once():
    """The paper's arm and limits appear as numbers in guard/params.py only."""
    pat = re.compile(r"4\.185|2\.854|0\.1605|\b2\.0943951")
    hits = [p.relative_to(ROOT) for p in _sources() + [ROOT / "bench" / "scenarios.toml"]
            if pat.search(p.read_text())]
    assert hits == [Path("guard/params.py")], hits


#: The kernels whose compile takes seconds (docs/design.md §10): numba compiles a function
#: once per literal argument and once per omitted default, so their callers inside ``guard``
#: pass every argument, and none as an int or bool literal.
_HEAVY_KERNELS = ("rollout", "accept", "_accept_at", "_accept_counted", "tube_accept", "_step_then_plan",
                  "tube_plan", "plan_step", "tube_map", "rescheduled", "_coordinate_push")


def _literal_calls(tree, params):
    """``(line, callee, why)`` of every call of a heavy kernel in ``tree`` that would compile
    a specialization of its own."""
    bad = []
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id in params):
            continue
        name = node.func.id
        for a in list(node.args) + [k.value for k in node.keywords]:
            if isinstance(a, ast.Constant) and isinstance(a.value, (bool, int)):
                bad.append((node.lineno, name, f"literal {a.value!r}"))
        if params[name] is not None and len(node.args) + len(node.keywords) < params[name]:
            bad.append((node.lineno, name, "a default omitted"))
    return bad


def _inlined(fn: ast.FunctionDef) -> bool:
    """``@njit(..., inline="always")``: numba inlines the body, defaults and all, into each
    caller, so an omitted default is no specialization of its own (a literal still is)."""
    return any(isinstance(d, ast.Call) and any(k.arg == "inline" for k in d.keywords)
               for d in fn.decorator_list)


def test_heavy_kernels_compile_once():
    trees = {p: ast.parse(p.read_text()) for p in sorted((ROOT / "guard").glob("*.py"))}
    params = {n.name: None if _inlined(n) else len(n.args.args) for t in trees.values()
              for n in ast.walk(t) if isinstance(n, ast.FunctionDef) and n.name in _HEAVY_KERNELS}
    assert set(params) == set(_HEAVY_KERNELS)
    bad = [f"{p.relative_to(ROOT)}:{line}: {name}: {why}" for p, t in trees.items()
           for line, name, why in _literal_calls(t, params)]
    assert not bad, "\n".join(bad)


def test_heavy_kernel_check_can_fail():
    tree = ast.parse("rollout(P, q1, q2, v1, v2, 0, 0.0, 0.0, sl)\naccept(P, a, b)")
    got = _literal_calls(tree, {"rollout": 9, "accept": 11})
    assert (1, "rollout", "literal 0") in got and (2, "accept", "a default omitted") in got
