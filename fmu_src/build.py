"""``armguard build``: the three FMUs (pythonfmu) and ``armguard.ssp`` into ``dist/fmu/``.

Each FMU ships its adapter script, the shared adapter base (as ``fmu_common``), the
``guard`` library itself under ``resources/`` and a ``documentation/index.html``; the two
that call compiled kernels also ship them, compiled for a generic x86-64 CPU
(``resources/numba``, :func:`precompile`). The host needs Python with numpy, numba and
scipy (see the README).
"""
from __future__ import annotations

import html
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path

HERE = Path(__file__).parent
ROOT = HERE.parent
FMUS = {"ArmGuard": "armguard_fmu.py", "TwoLinkArm": "twolinkarm_fmu.py", "Reference": "reference_fmu.py"}
OPTIONS = dict(canGetAndSetFMUstate=True, canSerializeFMUstate=True,
               canHandleVariableCommunicationStepSize=True)

__all__ = ["build_all", "build_fmu", "precompile", "write_ssp", "FMUS"]


def _stage(tmp: Path, script: str) -> Path:
    """A build folder with the script, fmu_common.py and a clean copy of guard/."""
    stage = tmp / Path(script).stem
    stage.mkdir()
    shutil.copy2(HERE / script, stage / script)
    shutil.copy2(HERE / "common.py", stage / "fmu_common.py")
    _copy_guard(stage)
    return stage


def _copy_guard(folder: Path) -> None:
    """A clean copy of ``guard/`` (sources only, no caches) into ``folder``."""
    shutil.copytree(ROOT / "guard", folder / "guard",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc"))


def _documentation(folder: Path, name: str, xml_vars, description: str) -> None:
    rows = "\n".join(
        f"<tr><td><code>{html.escape(v.get('name'))}</code></td><td>{v.get('causality', 'local')}</td>"
        f"<td>{html.escape(unit)}</td><td>{html.escape(start)}</td><td>{html.escape(v.get('description') or '')}</td></tr>"
        for v, unit, start in xml_vars)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "index.html").write_text(f"""<!DOCTYPE html><html><head><meta charset="utf-8">
<title>{name}</title><style>body{{font-family:sans-serif;max-width:60em;margin:2em auto}}
td,th{{border:1px solid #ccc;padding:2px 6px}}table{{border-collapse:collapse}}</style></head><body>
<h1>{name}.fmu</h1><p>{html.escape(description)}</p>
<h2>Assumptions</h2><ul>
<li>Planar rigid two-link arm, q2 relative to link 1, gravity along −y (g = 0: horizontal plane).
Defaults: the paper's arm as uniform slender rods (lc = l/2, I = m l²/12) with the paper-high limits.</li>
<li>FMI 2.0 co-simulation; the communication step is the control period δt. At communication
point t the guard reads state and reference at t and sets the torque held over [t, t+δt]; a
Jacobi master applies it one step late. The default <code>delay_steps=-1</code> certifies every
torque for both timings; a host that knows may set 0 (Gauss–Seidel) or 1 (Jacobi).</li>
<li>Runs in the host's Python (pythonfmu): numpy, numba and scipy must be installed there; a C
host must load libpython first. Bad inputs give a logged warning and mode 3 (zero torque if not
finite, braking otherwise); no exception reaches the host.</li></ul>
<h2>Variables</h2><table><tr><th>name</th><th>causality</th><th>unit</th><th>start</th><th>description</th></tr>
{rows}</table></body></html>""")


def _swap_wrapper(fmu: Path, name: str, lib: Path) -> None:
    """Replace the FMU's linux64 binary by the patched wrapper (see fmu_src/wrapper.py)."""
    target = f"binaries/linux64/{name}.so"
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename == target:
                zout.write(lib, target)
            else:
                zout.writestr(item, zin.read(item.filename))
    tmp.replace(fmu)


def build_fmu(name: str, dest: Path, wrapper: Path | None = None,
              numba_cache: Path | None = None) -> Path:
    """One FMU into ``dest``; ``numba_cache``: a folder of compiled kernels
    (:func:`precompile`) shipped as ``resources/numba``."""
    from pythonfmu.builder import FmuBuilder

    script = FMUS[name]
    dest.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="armguard_build_") as t:
        tmp = Path(t)
        stage = _stage(tmp, script)
        files = [stage / "fmu_common.py", stage / "guard"]
        if numba_cache is not None and name in SHIP_KERNELS:
            keep = SHIP_KERNELS[name]
            shutil.copytree(numba_cache, stage / "numba", ignore=lambda d, names: [
                n for n in names if not n.startswith(keep)])
            files.append(stage / "numba")
        sys.path.insert(0, str(stage))
        try:
            # First pass without documentation to read the variable table back.
            fmu = FmuBuilder.build_FMU(stage / script, dest=tmp, project_files=files, **OPTIONS)
            from xml.etree import ElementTree as ET
            with zipfile.ZipFile(fmu) as z:
                root = ET.fromstring(z.read("modelDescription.xml"))
            xml_vars = []
            for sv in root.find("ModelVariables"):
                typ = sv[0]
                xml_vars.append((sv, typ.get("unit", ""), typ.get("start", "")))
            doc = tmp / "doc"
            _documentation(doc, name, xml_vars, root.get("description", ""))
            out = FmuBuilder.build_FMU(stage / script, dest=dest / f"{name}.fmu",
                                       project_files=files, documentation_folder=doc, **OPTIONS)
            if wrapper is not None:
                _swap_wrapper(Path(out), name, wrapper)
        finally:
            sys.path.remove(str(stage))
            for m in [m for m in sys.modules if m in ("fmu_common",) or m == Path(script).stem]:
                del sys.modules[m]
    return Path(out)


SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
  xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
  xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
  version="1.0" name="armguard">
  <ssd:System name="armguard">
    <ssd:Elements>
{components}
    </ssd:Elements>
    <ssd:Connections>
{connections}
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0.0" stopTime="5.0"/>
</ssd:SystemStructureDescription>
"""

_CONNECTORS = {
    "reference": [(f"{n}", "output") for n in ("q1_ref", "q2_ref", "dq1_ref", "dq2_ref", "ddq1_ref", "ddq2_ref")],
    "guard": [(n, "input") for n in ("q1", "q2", "dq1", "dq2", "q1_ref", "q2_ref", "dq1_ref", "dq2_ref",
                                     "ddq1_ref", "ddq2_ref")] + [("tau1", "output"), ("tau2", "output")],
    "arm": [("tau1", "input"), ("tau2", "input")] + [(n, "output") for n in ("q1", "q2", "dq1", "dq2", "violation")],
}
_SOURCES = {"reference": "Reference", "guard": "ArmGuard", "arm": "TwoLinkArm"}


def write_ssp(dest: Path, fmu_dir: Path, delay_steps: int = 1) -> Path:
    """``armguard.ssp``: Reference → ArmGuard → TwoLinkArm, with ``guard.delay_steps`` bound
    to 1 through an SSV parameter file (a Jacobi master delays the torque one step; the guard's
    default, -1, is safe for masters that ignore the binding)."""
    comps = []
    for comp, fmu in _SOURCES.items():
        conns = "\n".join(f'          <ssd:Connector name="{n}" kind="{k}"><ssc:Real/></ssd:Connector>'
                          for n, k in _CONNECTORS[comp])
        binding = ""
        if comp == "guard":
            binding = ('        <ssd:ParameterBindings><ssd:ParameterBinding source="resources/guard.ssv"/>'
                       '</ssd:ParameterBindings>\n')
        comps.append(f'      <ssd:Component name="{comp}" source="resources/{fmu}.fmu" '
                     f'type="application/x-fmu-sharedlibrary">\n        <ssd:Connectors>\n{conns}\n'
                     f'        </ssd:Connectors>\n{binding}      </ssd:Component>')
    links = [("reference", n, "guard", n) for n, _ in _CONNECTORS["reference"]]
    links += [("arm", n, "guard", n) for n in ("q1", "q2", "dq1", "dq2")]
    links += [("guard", n, "arm", n) for n in ("tau1", "tau2")]
    connections = "\n".join(f'      <ssd:Connection startElement="{a}" startConnector="{b}" '
                            f'endElement="{c}" endConnector="{d}"/>' for a, b, c, d in links)
    ssv = f"""<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="guard">
  <ssv:Parameters>
    <ssv:Parameter name="delay_steps"><ssv:Integer value="{int(delay_steps)}"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""
    path = dest / "armguard.ssp"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", SSD.format(components="\n".join(comps), connections=connections))
        z.writestr("resources/guard.ssv", ssv)
        for fmu in _SOURCES.values():
            z.write(fmu_dir / f"{fmu}.fmu", f"resources/{fmu}.fmu")
    return path


def build_all(dest: Path | None = None, warm: bool = True) -> list[Path]:
    """Build the three FMUs and the SSP into ``dest`` (default :func:`fmu_src.fmu_dir`);
    ``warm``: compile the kernels first (:func:`precompile`) and ship them, so that a host's
    first instantiation loads them instead of compiling."""
    from . import fmu_dir
    from .wrapper import patched_wrapper

    dest = fmu_dir(dest)
    lib = patched_wrapper()
    with tempfile.TemporaryDirectory(prefix="armguard_kernels_") as t:
        cache = precompile(Path(t)) if warm else None
        out = [build_fmu(n, dest, lib, cache) for n in FMUS]
    out.append(write_ssp(dest, dest))
    return out


#: The FMUs whose adapters call compiled kernels (the reference is plain Python), and the
#: cache files each ships (by module: the plant calls only ``guard.dynamics``).
SHIP_KERNELS = {"ArmGuard": "", "TwoLinkArm": "dynamics."}

#: Run in a fresh process on a copy of ``guard``: every kernel an FMU can call, each with
#: the argument types the adapters pass (the guard's own warmup covers a step's kernels; a
#: declared noise builds a tube, declared parameters the worst-case rollout).
_PRECOMPILE = """
import guard, sys
from pathlib import Path
assert Path(guard.__file__).parent == Path(sys.argv[1]), guard.__file__
from guard import GuardParams, IntervalGuard, PAPER_ARM, PAPER_HIGH
from guard.sim import Plant
for gp in (GuardParams(), GuardParams(noise_q=1e-4, noise_dq=1e-3),
           GuardParams(param_uncertainty=0.05),
           GuardParams(param_uncertainty=0.05, noise_q=1e-4, noise_dq=1e-3)):
    IntervalGuard(PAPER_ARM, PAPER_HIGH, 1e-3, gp).warmup()
plant = Plant(PAPER_ARM, PAPER_HIGH, (0.0, 0.0), (0.0, 0.0))
plant.step((0.0, 0.0), 1e-4)
plant.tip()
"""


def precompile(work: Path) -> Path:
    """Compile the kernels of a copy of ``guard`` for a generic x86-64 CPU into
    ``work/cache`` and return the folder of its files (``guard/_cache.py``: keyed by
    content, so the copy an FMU ships finds them). Takes as long as a cold start."""
    import os
    import subprocess
    import time

    src = work / "src"
    _copy_guard(src)
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH")}
    env.update(NUMBA_CPU_NAME="generic", ARMGUARD_NUMBA_ROOT=str(work / "cache"))
    t0 = time.perf_counter()
    print("armguard build: compiling the kernels the FMUs ship (a cold start, 1-2 min) ...",
          file=sys.stderr, flush=True)
    r = subprocess.run([sys.executable, "-c", _PRECOMPILE, str(src / "guard")], cwd=src,
                       env=env, capture_output=True, text=True, timeout=1800)
    if r.returncode != 0:
        raise RuntimeError(f"compiling the kernels failed: {r.stderr[-2000:]}")
    found = sorted((work / "cache").glob("*/guard-generic"))
    if len(found) != 1:
        raise RuntimeError(f"expected one compiled kernel folder, found {found}")
    print(f"armguard build: kernels compiled in {time.perf_counter() - t0:.0f} s",
          file=sys.stderr, flush=True)
    return found[0]
