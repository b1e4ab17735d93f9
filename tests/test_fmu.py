"""The FMUs: conformity, equivalence with the Python runner, SSP under fmpy and libcosim,
a plain-C host, bad inputs, many instances, FMU state, clean exit."""
import math
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bench.runner import run
from bench.scenarios import get_scenario
from fmu_src.build import build_all
from fmu_src.ssp import run_ssp_fmpy
from fmu_src.check import fmutool_check, validate
from fmu_src.master import FMUInstance, run_fmus

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("fmu")
    build_all(d)
    return d


@pytest.mark.parametrize("name", ["ArmGuard", "TwoLinkArm", "Reference"])
def test_fmus_validate_and_carry_units_and_docs(fmu_dir, name):
    p = fmu_dir / f"{name}.fmu"
    assert validate(p) == []
    ft = fmutool_check(p)
    if ft is not None:
        assert ft == []
    from fmpy import read_model_description
    md = read_model_description(str(p))
    assert md.defaultExperiment.stopTime == "5.0" and float(md.defaultExperiment.stepSize) == 0.001
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real" and not v.name.startswith(("paper_", "sine_", "ramp_", "multisine_", "steps_")):
            assert v.unit, f"{name}.{v.name} has no unit"
        if v.causality == "output":
            assert v.initial == "exact"
    with zipfile.ZipFile(p) as z:
        names = z.namelist()
        assert "documentation/index.html" in names
        assert any(n.startswith("resources/guard/") for n in names)


def test_fmu_contract_variable_names(fmu_dir):
    from fmpy import read_model_description
    g = {v.name: v for v in read_model_description(str(fmu_dir / "ArmGuard.fmu")).modelVariables}
    for n in ("q1 q2 dq1 dq2 q1_ref q2_ref dq1_ref dq2_ref ddq1_ref ddq2_ref tau1_nom tau2_nom".split()):
        assert g[n].causality == "input"
    for n in ("tau1", "tau2", "mode", "boxes"):
        assert g[n].causality == "output"
    assert g["mode"].type == "Integer" and g["use_nominal_input"].type == "Boolean"
    for n in ("m1 m2 l1 l2 lc1 lc2 I1 I2 g q1_min q1_max q2_min q2_max tau1_max tau2_max v1_max v2_max "
              "kp kv eps margin delay_steps".split()):
        assert g[n].causality == "parameter", n
    a = {v.name: v for v in read_model_description(str(fmu_dir / "TwoLinkArm.fmu")).modelVariables}
    for n in ("q1", "q2", "dq1", "dq2", "x", "y", "violation"):
        assert a[n].causality == "output"
    for n in ("q1_0", "q2_0", "dq1_0", "dq2_0"):
        assert a[n].causality == "parameter"


@pytest.mark.parametrize("name,dt", [("paper-high", 1e-3), ("paper-low", 1e-3), ("paper-high", 5e-3)])
def test_fmpy_master_matches_python_runner(fmu_dir, name, dt):
    sc = get_scenario(name, dt)
    tf = run_fmus(sc, fmu_dir=fmu_dir)
    tp = run(sc, "interval").trace
    assert np.max(np.abs(tf.q - tp.q)) <= 1e-9
    assert np.max(np.abs(tf.tau[:-1] - tp.tau[:-1])) <= 1e-9
    assert tf.metrics().max_violation_rad == 0.0


def test_the_work_bound_reaches_the_guard_inside_the_fmu(fmu_dir):
    """``max_plan_steps`` as an FMU parameter: the same torques as the Python guard with the
    same bound, and not those of the unbounded one (300 binds on paper-low at 1 ms)."""
    sc = get_scenario("paper-low", 1e-3)
    bound = {"max_plan_steps": 300}
    tf = run_fmus(sc, bound, fmu_dir=fmu_dir)
    tp = run(sc, "interval", options=bound).trace
    assert np.max(np.abs(tf.tau[:-1] - tp.tau[:-1])) <= 1e-9
    assert np.max(np.abs(tp.tau[:-1] - run(sc, "interval").trace.tau[:-1])) > 1e-3
    assert tf.metrics().max_violation_rad == 0.0


@pytest.mark.parametrize("how", ["option", "environment"])
def test_cli_simulate_via_fmu_writes_the_same_trace(fmu_dir, tmp_path, monkeypatch, how):
    from bench.cli import main as cli
    out = tmp_path / "t.csv"
    args = ["simulate", "--scenario", "paper-low", "--via", "fmu", "--no-figures", "--out", str(out)]
    if how == "option":
        args += ["--fmu-dir", str(fmu_dir)]
    else:
        monkeypatch.setenv("ARMGUARD_FMU_DIR", str(fmu_dir))
    assert cli(args) == 0
    data = np.genfromtxt(out, delimiter=",", names=True)
    tp = run(get_scenario("paper-low", 1e-3), "interval").trace
    assert np.max(np.abs(data["q1"] - tp.q[:, 0])) <= 1e-9 and np.max(data["violation"]) == 0.0


def _ssp_fmpy(fmu_dir, t_end):
    return run_ssp_fmpy(fmu_dir / "armguard.ssp", t_end, 1e-3)


def test_ssp_under_fmpy_is_violation_free_with_delay_compensation(fmu_dir):
    r = _ssp_fmpy(fmu_dir, 2.0)
    assert r.max_violation_rad == 0.0
    assert r["arm.q1"].max() > 2.09, "the run must actually reach the limit"
    # fmpy starts every connector at 0.0: the guard's first torque is for q = dq = 0, ref = 0.
    assert r["guard.tau1"][0] == 0.0 and r["guard.tau2"][0] == 0.0


def test_libcosim_runs_the_ssp_and_differs_from_fmpy_only_by_initialization(fmu_dir):
    pytest.importorskip("libcosimpy", reason="libcosimpy (extra 'hosts') not installed")
    from fmu_src.cosim import run_ssp_libcosim
    from guard import GuardParams, IntervalGuard, Reference, State

    c = run_ssp_libcosim(fmu_dir / "armguard.ssp", 2.0, 1e-3)
    f = _ssp_fmpy(fmu_dir, 2.0)
    assert c.max_violation_rad == 0.0
    # libcosim initializes the guard's inputs from the connected outputs: its first torque
    # is the guard's answer for the arm's true initial state.
    sc = get_scenario("paper-high")
    g = IntervalGuard(sc.model, sc.limits, 1e-3, GuardParams(delay_steps=1))
    r0 = sc.reference(0.0)
    first = g.step(State(np.array(sc.q0), np.array(sc.dq0)), Reference(*r0)).tau
    assert np.allclose([c["guard.tau1"][0], c["guard.tau2"][0]], first, atol=1e-12)
    assert f["guard.tau1"][0] == 0.0 != c["guard.tau1"][0]
    n = len(c.t)
    d = np.abs(c["arm.q1"] - f["arm.q1"][:n])
    # identical until that first torque reaches the arm (step 2), then a small drift
    assert d[0] == 0.0 and 0.0 < d.max() < 1e-2


def test_ssp_as_is_under_fmpy_is_safe_with_default_parameters(fmu_dir):
    """``fmpy.ssp.simulate_ssp`` ignores the SSP's parameter binding: the guard then runs
    with its defaults (delay_steps = -1) under fmpy's Jacobi stepping, and must be safe."""
    r = run_ssp_fmpy(fmu_dir / "armguard.ssp", 2.0, 1e-3, with_parameter_set=False)
    assert r.max_violation_rad == 0.0
    assert r["arm.q1"].max() > 2.09, "the run must actually reach the limit"


def test_ecos_runs_the_ssp_with_a_plain_init_and_stays_safe(fmu_dir):
    """ecos (a fourth host) applies guard.ssv only when asked: a plain init() runs the
    guard's defaults, a Jacobi master. Both must be violation-free. Like libcosim and
    unlike fmpy, ecos hands the guard the arm's true initial state at t = 0."""
    pytest.importorskip("ecospy", reason="ecospy (extra 'hosts') not installed")
    try:
        from fmu_src.ecos import run_ssp_ecos
        plain = run_ssp_ecos(fmu_dir / "armguard.ssp", 2.0, 1e-3)
    except OSError as e:  # the engine's shared library needs libtbb12
        pytest.skip(f"ecos cannot load here (apt-get install libtbb12): {e}")
    assert plain.delay_steps == -1 and plain.max_violation_rad == 0.0
    assert plain["arm::q1"].max() > 2.09
    from guard import IntervalGuard, Reference, State
    sc = get_scenario("paper-high")
    first = IntervalGuard(sc.model, sc.limits, 1e-3).step(
        State(np.array(sc.q0), np.array(sc.dq0)), Reference(*sc.reference(0.0))).tau
    assert np.allclose([plain["guard::tau1"][0], plain["guard::tau2"][0]], first, atol=1e-12)
    assert _ssp_fmpy(fmu_dir, 0.01)["guard.tau1"][0] == 0.0 != plain["guard::tau1"][0]
    bound = run_ssp_ecos(fmu_dir / "armguard.ssp", 2.0, 1e-3, parameter_set="guard")
    assert bound.delay_steps == 1 and bound.max_violation_rad == 0.0


@pytest.mark.parametrize("dt", [1e-3, 1e-2, 2e-2])
@pytest.mark.parametrize("name", ["paper-high", "paper-low"])
def test_fmu_default_parameters_are_safe_under_a_jacobi_master(fmu_dir, name, dt):
    """The FMU as shipped (no delay_steps set), torque applied one step late."""
    from fmu_src.master import run_fmus
    tr = run_fmus(get_scenario(name, dt), fmu_dir=fmu_dir, order="jacobi")
    m = tr.metrics()
    assert m.max_violation_rad == 0.0 and m.fallbacks == 0


def test_readme_variable_tables_match_the_built_fmus(fmu_dir):
    from fmu_src.vartable import variable_table
    readme = (ROOT / "README.md").read_text()
    for name in ("ArmGuard", "TwoLinkArm"):
        assert variable_table(fmu_dir / f"{name}.fmu") in readme, f"README table of {name} is stale"


def _c_host(tmp_path):
    cc = shutil.which("cc") or shutil.which("gcc")
    cfg = Path(sysconfig.get_config_var("BINDIR") or "") / "python3-config"
    libdir = sysconfig.get_config_var("LIBDIR")
    if not cc or not cfg.exists() or not libdir or not list(Path(libdir).glob("libpython3*.so*")):
        pytest.skip("no C compiler or no shared libpython here")
    src = ROOT / "tools" / "c_host"
    exe = tmp_path / "host"
    r = subprocess.run(["make", "-C", str(src), f"PYCONFIG={cfg}", "host"], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"could not build the C host: {r.stderr[-300:]}")
    shutil.move(str(src / "host"), exe)
    return exe


def test_plain_c_host_matches_the_fmpy_master_and_exits_cleanly(fmu_dir, tmp_path):
    exe = _c_host(tmp_path)
    dirs = {}
    for n in ("ArmGuard", "TwoLinkArm"):
        dirs[n] = tmp_path / n
        with zipfile.ZipFile(fmu_dir / f"{n}.fmu") as z:
            z.extractall(dirs[n])
    out = tmp_path / "host.csv"
    env = dict(os.environ, PYTHONEXECUTABLE=sys.executable)
    r = subprocess.run([str(exe), str(dirs["ArmGuard"]), str(dirs["TwoLinkArm"]), str(out), "5", "0.001"],
                       env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    data = np.genfromtxt(out, delimiter=",", names=True)
    tr = run_fmus(get_scenario("paper-high", 1e-3), fmu_dir=fmu_dir)
    assert len(data) == len(tr.t)
    assert np.max(np.abs(np.column_stack([data["q1"], data["q2"]]) - tr.q)) <= 1e-9
    assert np.max(data["violation"]) == 0.0


def _guard(fmu_dir, name="g", log=None, **pars):
    g = FMUInstance(fmu_dir / "ArmGuard.fmu", name, logger=log)
    g.set(**pars)
    g.initialize(0.0, 1.0)
    return g


@pytest.mark.parametrize("pars,code", [
    ({}, 0), ({"noise_q": 1e-4, "noise_dq": 1e-3}, 1),
    ({"param_uncertainty": 0.2, "noise_q": 1e-4, "noise_dq": 1e-3}, 2)])
def test_the_certificate_output_says_what_the_guarantee_rests_on(fmu_dir, pars, code):
    # a host can see, not only read in a log, that a declared box is too large for a proof
    log = []
    g = _guard(fmu_dir, log=log, **pars)
    try:
        assert g.get("certificate")[0] == code
        warned = any(st == 1 and "not proven" in msg for st, _, msg in log)
        assert warned == (code == 2), log
        g.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
        assert g.get("certificate")[0] == code
    finally:
        g.free()


@pytest.mark.parametrize("inputs,why,mode", [
    ({"q1": math.nan}, "non-finite", 3), ({"dq2": math.inf}, "non-finite", 3),
    ({"q2": -math.inf}, "non-finite", 3), ({"q1_ref": math.nan}, "non-finite", 3),
    ({"q1": 3.5}, "q1=", 3), ({"dq1": 10.0}, "dq1=", 3),
    # beyond a limit or v_max but physically possible: recovery (docs/design.md §11)
    ({"q1": 2.5}, "q1=", 4), ({"q2": -2.6}, "q2=", 4), ({"dq1": 3.5}, "dq1=", 4),
])
def test_bad_inputs_log_a_warning_and_give_mode_3(fmu_dir, inputs, why, mode):
    log = []
    g = _guard(fmu_dir, log=log)
    try:
        g.set(**inputs)
        g.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
        tau1, tau2 = g.get("tau1", "tau2")
        assert g.get("mode")[0] == mode
        assert math.isfinite(tau1) and math.isfinite(tau2) and abs(tau1) <= 2.5 and abs(tau2) <= 1.0
        assert any(st == 1 and why in msg for st, _, msg in log), log
        g.set(q1=0.0, q2=0.0, dq1=0.0, dq2=0.0, q1_ref=0.0)      # recovers on good input
        g.fmu.doStep(currentCommunicationPoint=1e-3, communicationStepSize=1e-3)
        assert g.get("mode")[0] == 0
    finally:
        g.free()


@pytest.mark.parametrize("pars", [{"m1": -1.0}, {"l2": 0.0}, {"tau1_max": 0.0}, {"kp": -5.0},
                                  {"eps": 0.0}, {"I1": math.nan}, {"q1_min": 3.0},
                                  {"max_plan_steps": -1},
                                  # a box with no tube, and a proof required
                                  {"param_uncertainty": 0.3, "require_proof": True}])
def test_bad_parameters_fail_initialization_with_an_error_status(fmu_dir, pars):
    from fmpy.fmi1 import FMICallException
    log = []
    g = FMUInstance(fmu_dir / "ArmGuard.fmu", "bad", logger=log)
    try:
        g.set(**pars)
        with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
            g.initialize(0.0, 1.0)
        assert any(st == 3 and "bad parameters" in msg for st, _, msg in log), log
    finally:
        g.fmu.freeInstance()
        shutil.rmtree(g.unzipdir, ignore_errors=True)


def test_bad_step_size_and_non_finite_torque_do_not_raise(fmu_dir):
    log = []
    a = FMUInstance(fmu_dir / "TwoLinkArm.fmu", "a", logger=log)
    a.initialize(0.0, 1.0)
    try:
        a.set(tau1=math.nan)
        a.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
        assert all(math.isfinite(v) for v in a.get("q1", "q2", "dq1", "dq2"))
        assert any("non-finite torque" in m for _, _, m in log)
    finally:
        a.free()


def test_many_instances_reset_and_reinstantiate(fmu_dir):
    gs = [_guard(fmu_dir, f"g{i}") for i in range(6)]
    try:
        for i, g in enumerate(gs):
            g.set(q1=0.1 * i, q1_ref=0.1 * i + 0.001 * (i + 1))
            g.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
        taus = [g.get("tau1")[0] for g in gs]
        assert len(set(taus)) == len(gs), "each instance answers its own inputs"
        gs[0].set(q1_ref=1.0)
        gs[0].fmu.doStep(currentCommunicationPoint=1e-3, communicationStepSize=1e-3)
        assert gs[1].get("tau1")[0] == taus[1]
        gs[2].fmu.reset()
        gs[2].initialize(0.0, 1.0)
        gs[2].fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
        assert gs[2].get("mode")[0] in (0, 1)
    finally:
        for g in gs:
            g.free()
    g = _guard(fmu_dir, "again")
    g.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
    assert g.get("mode")[0] == 0
    g.free()


def test_get_set_and_serialize_fmu_state_of_the_plant(fmu_dir):
    a = FMUInstance(fmu_dir / "TwoLinkArm.fmu", "a")
    a.initialize(0.0, 1.0)
    try:
        a.set(tau1=0.3, tau2=-0.1)
        for k in range(50):
            a.fmu.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
        st = a.fmu.getFMUstate()
        blob = a.fmu.serializeFMUstate(st)
        for k in range(50, 80):
            a.fmu.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
        ref = a.get("q1", "q2", "dq1", "dq2")
        for restore in (st, a.fmu.deSerializeFMUstate(blob)):
            a.fmu.setFMUstate(restore)
            for k in range(50, 80):
                a.fmu.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
            assert a.get("q1", "q2", "dq1", "dq2") == ref
        a.fmu.freeFMUstate(st)
    finally:
        a.free()


PROBE = """
from fmpy import simulate_fmu
r = simulate_fmu({guard!r}, stop_time=0.02, step_size=1e-3, start_values={{"q1": float("nan")}})
assert r["mode"][-1] == 3
simulate_fmu({arm!r}, stop_time=0.02, step_size=1e-3)
"""


def test_host_processes_exit_cleanly(fmu_dir, tmp_path):
    """pythonfmu's stock wrapper aborts ~30% of host processes at exit (issue #228); ours
    must not: repeated plain-fmpy processes (no armguard import) all exit with status 0."""
    script = tmp_path / "probe.py"
    script.write_text(PROBE.format(guard=str(fmu_dir / "ArmGuard.fmu"), arm=str(fmu_dir / "TwoLinkArm.fmu")))
    codes = [subprocess.run([sys.executable, str(script)], capture_output=True, timeout=300,
                            cwd=tmp_path).returncode for _ in range(12)]
    assert codes == [0] * 12, codes


def _steps(f, k0, n, dt=1e-3):
    for k in range(k0, k0 + n):
        f.fmu.doStep(currentCommunicationPoint=k * dt, communicationStepSize=dt)


def test_guard_state_round_trip_includes_its_memory(fmu_dir):
    """Restoring a guard state (directly and through bytes) replays the same outputs: the
    state carries the identified master ordering and the last torques, not only variables."""
    g = _guard(fmu_dir, "s")
    try:
        g.set(q1=1.9, dq1=0.8, q1_ref=2.5, dq1_ref=1.0)
        _steps(g, 0, 5)
        st = g.fmu.getFMUstate()
        blob = g.fmu.serializeFMUstate(st)
        outs = []
        for k in range(5, 15):
            g.set(q1=1.9 + 0.0005 * k)
            _steps(g, k, 1)
            outs.append(tuple(g.get("tau1", "tau2", "mode")))
        for restore in (st, g.fmu.deSerializeFMUstate(blob)):
            g.fmu.setFMUstate(restore)
            again = []
            for k in range(5, 15):
                g.set(q1=1.9 + 0.0005 * k)
                _steps(g, k, 1)
                again.append(tuple(g.get("tau1", "tau2", "mode")))
            assert again == outs
        g.fmu.freeFMUstate(st)
    finally:
        g.free()


def _edited_state(f, edit):
    import json
    st = f.fmu.getFMUstate()
    data = json.loads(bytes(f.fmu.serializeFMUstate(st)).decode())
    f.fmu.freeFMUstate(st)
    edit(data)
    return json.dumps(data).encode()


@pytest.mark.parametrize("edit,reason", [
    (lambda d: d.update(_guard="x"), "unknown key"),
    (lambda d: d.update(tau1_max=1e9), "cannot change parameters"),
    (lambda d: d.update(kp=1.0), "cannot change parameters"),
    (lambda d: d.update(q1="abc"), "wrong type"),
    (lambda d: d.update(mode=1.5), "wrong type"),
    (lambda d: d.update(use_nominal_input=1), "wrong type"),
    (lambda d: d.update(_memory="junk"), "expected a mapping"),
    (lambda d: d["_memory"].update(timing=7), "timing"),
    (lambda d: d["_memory"].update(last=[float("nan"), 0.0]), "last"),
    (lambda d: d["_memory"].update(extra=1), "unknown field"),
])
def test_hostile_guard_states_are_refused_with_an_error_and_change_nothing(fmu_dir, edit, reason):
    from fmpy.fmi1 import FMICallException
    log = []
    g = _guard(fmu_dir, "h", log=log)
    try:
        g.set(q1=1.0, q1_ref=1.2)
        _steps(g, 0, 3)
        bad = g.fmu.deSerializeFMUstate(_edited_state(g, edit))
        before = g.get("tau1", "tau2", "mode", "tau1_max", "kp", "q1")
        with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
            g.fmu.setFMUstate(bad)
        assert any(st == 3 and "bad FMU state" in m and reason in m for st, _, m in log), log
        assert g.get("tau1", "tau2", "mode", "tau1_max", "kp", "q1") == before
        _steps(g, 3, 1)                 # the instance still works
        assert g.get("mode")[0] in (0, 1)
    finally:
        g.free()


@pytest.mark.parametrize("blob", [b"\xff\xfe{", b"not json", b"[1, 2"])
def test_malformed_state_bytes_give_an_error_not_a_crash(fmu_dir, blob):
    from fmpy.fmi1 import FMICallException
    log = []
    g = _guard(fmu_dir, "m", log=log)
    try:
        with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
            g.fmu.deSerializeFMUstate(blob)
        assert any("not a serialized armguard state" in m for _, _, m in log), log
        _steps(g, 0, 1)
        assert g.get("mode")[0] == 0
    finally:
        g.free()


def test_guard_is_built_for_parameter_dt_and_rebuilt_without_compiling_for_another(fmu_dir):
    log = []
    g = _guard(fmu_dir, "dt", log=log, dt=0.005)
    try:
        g.set(q1=0.3, q1_ref=0.35)
        built = lambda: sum("guard built for it" in m for _, _, m in log)  # noqa: E731
        _steps(g, 0, 3, dt=0.005)
        assert built() == 0
        # the common steps were built at initialization: a host at 2 ms rebuilds nothing
        _steps(g, 3, 2, dt=0.002)
        assert built() == 0
        _steps(g, 5, 2, dt=0.003)
        assert built() == 1
        assert g.get("mode")[0] in (0, 1)
        # a host alternating step sizes meets each build once: kept, not rebuilt
        _steps(g, 7, 2, dt=0.005)
        _steps(g, 9, 2, dt=0.003)
        assert built() == 1
        assert g.get("mode")[0] in (0, 1)
    finally:
        g.free()


@pytest.mark.parametrize("name", ["ArmGuard", "TwoLinkArm"])
def test_first_instantiation_on_a_fresh_machine_loads_the_shipped_kernels(fmu_dir, tmp_path, name):
    """``armguard build`` ships the kernels compiled for a generic CPU: a host process with
    an empty cache home instantiates and steps each FMU that calls kernels, alone, without
    one compilation (before: 1-2 min of it)."""
    from fmu_src import fresh_host_env
    code = ("import sys; from fmpy import simulate_fmu\n"
            "for f in sys.argv[1:]: simulate_fmu(f, stop_time=0.005, step_size=0.001)\n"
            "from numba.core.registry import CPUDispatcher\n"
            "miss = hit = 0\n"
            "for m in [m for n, m in sys.modules.items() if n.startswith('guard.')]:\n"
            "    for f in vars(m).values():\n"
            "        if isinstance(f, CPUDispatcher) and f.__module__ == m.__name__:\n"
            "            miss += sum(f.stats.cache_misses.values())\n"
            "            hit += sum(f.stats.cache_hits.values())\n"
            "print(miss, hit)")
    out = subprocess.run([sys.executable, "-c", code, str(fmu_dir / f"{name}.fmu")],
                         cwd=tmp_path, env=fresh_host_env(tmp_path), capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    miss, hit = map(int, out.stdout.split()[-2:])
    assert miss == 0 and hit > 0

