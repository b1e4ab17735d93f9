"""Scenarios as data, metrics with known answers, the benchmark (local and Dask), the report."""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bench.bench import make_tasks, run_bench
from bench.cli import main as cli
from bench.report import build_report, load_results
from bench.scenarios import ScenarioError, load_scenarios
from guard.layout import P_G1, P_G2
from guard.metrics import compute_metrics, torque_sign_flips

TINY = """
[defaults]
arm = { m1 = 4.185, m2 = 2.854, l1 = 0.1605, l2 = 0.175 }
limits = { tau_max = [2.5, 1.0], q_min = [-2.0943951023931953, -2.0943951023931953], q_max = [2.0943951023931953, 2.0943951023931953], v_max = [3.0, 3.0] }
t_end = 0.4

[scenario.paper-high]
description = "short paper-high"
reference = { profile = "paper", q0 = [1.3, 1.2] }
dt = [0.001, 0.005]

[scenario.lower]
description = "short lower-limit ramp"
reference = { profile = "ramp", q0 = [-1.7, -1.8], rate = [-2.0, -1.5], t_hold = 1.0 }
"""


def test_library_loads_and_covers_the_required_scenarios():
    lib = load_scenarios()
    for name in ("paper-high", "paper-low", "lower-limits", "both-fast", "sine", "random-1",
                 "vertical", "mismatch", "noise"):
        assert name in lib and lib[name][0].description
    assert [s.dt for s in lib["paper-high"]] == [0.001, 0.002, 0.005, 0.01, 0.02]
    assert lib["vertical"][0].arm.g == 9.81 and lib["paper-low"][0].limits.tau_max == (1.0, 0.3)
    assert lib["mismatch"][0].model.m1 != lib["mismatch"][0].arm.m1
    assert lib["noise"][0].noise_std > 0
    for name, scs in lib.items():      # start inside the limits, speeds within v_max
        sc = scs[0]
        assert np.all(np.array(sc.limits.q_min) < sc.q0) and np.all(np.array(sc.q0) < sc.limits.q_max), name
        v = np.array([sc.reference(t)[1] for t in np.arange(0, sc.t_end, 0.01)])
        assert np.all(np.abs(v) <= np.array(sc.limits.v_max)), name
    r1, r2 = lib["random-1"][0].reference, lib["random-2"][0].reference
    assert not np.allclose(r1(0.7)[0], r2(0.7)[0]), "seeds give different references"
    assert np.allclose(r1(0.7)[0], lib["random-1"][0].reference(0.7)[0]), "and are reproducible"


@pytest.mark.parametrize("patch,field", [
    ("reference = { profile = \"warp\" }", "reference"),
    ("reference = { profile = \"paper\", speed = 3 }", "speed"),
    ("reference = { profile = \"paper\" }\ndt = -0.001", "dt"),
    ("reference = { profile = \"paper\" }\nlimits = { tau_max = [2.5] }", "tau_max"),
    ("reference = { profile = \"paper\" }\nlimits = { tau_max = [2.5, -1.0] }", "tau_max"),
    ("reference = { profile = \"paper\" }\narm = { m1 = \"heavy\" }", "m1"),
    ("reference = { profile = \"paper\" }\nwobble = 1", "wobble"),
    ("reference = { profile = \"paper\" }\nseed = 1.5", "seed"),
    ("reference = { profile = \"paper\" }\nnoise_std = -1", "noise_std"),
    ("reference = { profile = \"paper\" }\nlimits = \"paper-medium\"", "preset"),
    ("reference = { profile = \"paper\" }\nplant_mass_factor = 0", "plant_mass_factor"),
])
def test_bad_scenario_files_name_the_field(tmp_path, patch, field):
    f = tmp_path / "s.toml"
    f.write_text(TINY.split("[scenario.paper-high]")[0] + "[scenario.x]\n" + patch + "\n")
    with pytest.raises(ScenarioError, match=field):
        load_scenarios(f)


def test_randomized_scenarios_are_data_seeded_feasible_and_cover_the_space(tmp_path):
    from bench.randomized import DTS
    from bench.scenarios import write_random_scenarios
    from guard.backup import rollout
    from guard.guard import param_vector
    a = load_scenarios(write_random_scenarios(tmp_path / "a.toml", 40, seed=3))
    b = load_scenarios(write_random_scenarios(tmp_path / "b.toml", 40, seed=3))
    c = load_scenarios(write_random_scenarios(tmp_path / "c.toml", 40, seed=4,
                                              masters=("gauss-seidel", "jacobi")))
    assert len(a) == 40 and (tmp_path / "a.toml").read_text() == (tmp_path / "b.toml").read_text()
    assert (tmp_path / "a.toml").read_text() != (tmp_path / "c.toml").read_text()
    scs = [v[0] for v in a.values()]
    assert {s.dt for s in scs} == set(DTS)
    assert {s.arm.g for s in scs} == {0.0, 9.81}
    assert {s.reference_spec["profile"] for s in scs} == {"sine", "multisine", "ramp", "paper", "steps"}
    assert {s[0].master for s in c.values()} == {"gauss-seidel", "jacobi"}
    for sc in scs:
        lim = sc.limits
        assert np.all(np.array(lim.q_min) < sc.q0) and np.all(np.array(sc.q0) < lim.q_max)
        # the torque limits hold the arm against gravity anywhere, with 50 % to spare
        m = sc.arm.model_vector()
        g1, g2 = abs(m[P_G1]), abs(m[P_G2])
        assert lim.tau_max[0] >= 1.5 * (g1 + g2) and lim.tau_max[1] >= 1.5 * g2
        v = np.array([sc.reference(t)[1] for t in np.arange(0, sc.t_end, 0.01)])
        assert np.all(np.abs(v) <= np.array(lim.v_max))
        # a stop inside the limits exists from the start (witnessed by braking)
        P = param_vector(sc.arm, lim, sc.dt)
        assert rollout(P, *sc.q0, *sc.dq0, 0, 0.0, 0.0)[0]
    for sc in (v[0] for v in c.values() if v[0].master == "jacobi"):
        # ... also when the master holds the plant's start torque (0) over the first step
        P = param_vector(sc.arm, sc.limits, sc.dt)
        assert rollout(P, *sc.q0, *sc.dq0, 1, 0.0, 0.0)[0]
    assert any(np.any((np.array([s.reference(t)[0] for t in np.arange(0, 3, 0.05)]) > s.limits.q_max)
                      | (np.array([s.reference(t)[0] for t in np.arange(0, 3, 0.05)]) < s.limits.q_min))
               for s in scs), "some leave the workspace"
    with pytest.raises(ScenarioError, match="--random"):
        write_random_scenarios(tmp_path / "d.toml", 0)


def test_not_toml_is_a_clear_error(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("[scenario.x\n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenarios(f)


def test_metrics_on_a_hand_made_trace():
    t = np.arange(5) * 0.25                      # 1 s
    q = np.array([[0.0, 0.0], [1.0, 0.0], [2.2, 0.0], [2.0, -2.5], [1.0, 0.0]])
    qd = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [3.0, -3.0], [1.0, 0.0]])
    tau = np.array([[1.0, 0.1], [-1.0, 0.1], [1.0, -0.1], [0.005, 0.1], [np.nan, np.nan]])
    raw = np.array([[3.0, 0.1], [-1.0, 0.1], [1.0, -0.1], [0.005, 0.1], [np.nan, np.nan]])
    mode = np.array([0, 1, 2, 0, -1])
    vio = np.array([0.0, 0.0, 0.2, 0.4, 0.0])
    m = compute_metrics(t, q, qd, tau, raw, mode, np.array([1.0, 2.0, 3.0, 100.0]), vio,
                        (-2.0, -2.0), (2.0, 2.0), (2.5, 1.0))
    assert m.max_violation_rad == 0.4 and m.violation_steps == 2
    assert m.min_clearance_rad == pytest.approx(-0.5)
    err = qd - q
    assert m.rms_error_rad == pytest.approx(np.sqrt(np.mean(err ** 2)))
    floor = np.sqrt(np.mean((qd - np.clip(qd, -2, 2)) ** 2))
    assert m.floor_rms_rad == pytest.approx(floor) and m.excess_rms_rad == pytest.approx(m.rms_error_rad - floor)
    assert m.torque_saturated_steps == 1 and m.interventions == 2 and m.fallbacks == 1
    # joint 1 flips +,-,+ (0.005 is below 1 % of 2.5 and ignored): 2; joint 2: +,+,-,+: 2
    assert torque_sign_flips(tau, (2.5, 1.0)) == 4 and m.chatter == pytest.approx(4.0)
    assert m.step_us_max == 100.0 and m.step_us_p50 == pytest.approx(2.5)


def test_tasks_cover_guards_by_scenarios_and_sweeps(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(TINY)
    tasks = make_tasks(scenarios_file=str(f))
    keys = {(t.scenario, t.dt, t.guard) for t in tasks if not t.variant}
    assert ("paper-high", 0.005, "interval") in keys and ("lower", 0.001, "cbf") in keys
    assert ("paper-high", 0.005, "qp") not in keys, "cvxpy QP runs at the first δt only"
    assert sum(1 for t in tasks if t.variant.startswith("w=")) == 5
    with pytest.raises(ValueError, match="--guards"):
        make_tasks(guards=["magic"], scenarios_file=str(f))


@pytest.fixture(scope="module")
def small_results(tmp_path_factory):
    d = tmp_path_factory.mktemp("bench")
    f = d / "s.toml"
    f.write_text(TINY)
    recs = run_bench(guards=["interval", "none", "qp-direct", "braking"], jobs=2, out=d / "out",
                     scenarios_file=str(f))
    return d, f, recs


def test_bench_writes_records_with_the_contract_names(small_results):
    d, _, recs = small_results
    data = json.loads((d / "out" / "results.json").read_text())
    assert len(data) == len(recs) == 4 * 3 + 5
    need = {"scenario", "guard", "dt", "max_violation_rad", "violation_steps", "min_clearance_rad",
            "rms_error_rad", "floor_rms_rad", "excess_rms_rad", "torque_saturated_steps",
            "interventions", "fallbacks", "chatter", "step_us_p50", "step_us_p99", "step_us_max"}
    assert need <= set(data[0])
    assert (d / "out" / "results.csv").read_text().splitlines()[0].startswith("scenario,guard,dt")
    by = {(r["scenario"], r["guard"], r["dt"]): r for r in data if not r["variant"]}
    assert by[("lower", "interval", 0.001)]["max_violation_rad"] == 0.0
    assert by[("lower", "none", 0.001)]["max_violation_rad"] > 0.0
    # what the certificates rested on is recorded, so a sweep's summary need not rebuild
    # every guard to say it (benchmarks/safety.py)
    assert by[("lower", "interval", 0.001)]["certificate"] == "exact"
    assert by[("lower", "none", 0.001)]["certificate"] == ""


def test_report_builds_from_a_small_results_file(small_results):
    d, _, _ = small_results
    paths = build_report(d / "out", valid_zone=False)
    page = (d / "out" / "index.html").read_text()
    md = (d / "out" / "README.md").read_text()
    assert "Headline: paper-high" in page and page.count("data:image/png;base64,") >= 5
    assert "src='figures/" not in page, "self-contained: figures embedded"
    assert "| interval |" in md and "## Assumptions" in md
    for p in paths[2:]:
        assert p.exists() and p.stat().st_size > 5000


def test_report_refuses_a_malformed_results_file(tmp_path):
    (tmp_path / "results.json").write_text(json.dumps([{"scenario": "x", "guard": "y"}]))
    with pytest.raises(ValueError, match="lacks"):
        load_results(tmp_path)


def test_dask_executor_on_a_local_cluster(tmp_path):
    distributed = pytest.importorskip("distributed", reason="dask[distributed] (extra 'dask') not installed")
    f = tmp_path / "s.toml"
    f.write_text(TINY)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        recs = run_bench(scenarios=["lower"], guards=["interval", "braking"], out=tmp_path / "o",
                         executor="dask", scheduler=cluster.scheduler_address, scenarios_file=str(f))
    assert {r["guard"] for r in recs} == {"interval", "braking"}
    local = run_bench(scenarios=["lower"], guards=["interval", "braking"], jobs=1, out=tmp_path / "l",
                      scenarios_file=str(f))
    key = lambda r: r["guard"]  # noqa: E731
    for a, b in zip(sorted(recs, key=key), sorted(local, key=key)):
        assert a["max_violation_rad"] == b["max_violation_rad"] and a["rms_error_rad"] == b["rms_error_rad"]


def test_a_checkpointed_bench_resumes_with_the_runs_it_holds(tmp_path, monkeypatch):
    # a stopped sweep: its checkpoint holds some runs (the last line cut short in mid-write)
    import bench.bench as bb
    f = tmp_path / "s.toml"
    f.write_text(TINY)
    kw = dict(scenarios=["lower", "paper-high"], guards=["none", "braking"], jobs=1,
              scenarios_file=str(f), quick=True)
    ck = tmp_path / "runs.jsonl"
    full = run_bench(out=tmp_path / "a", checkpoint=ck, **kw)
    lines = ck.read_text().splitlines()
    assert len(lines) == len(full) == 4
    ck.write_text("\n".join(lines[:2]) + "\n" + lines[2][:40])
    ran = []
    real = bb.run_task
    monkeypatch.setattr(bb, "run_task", lambda t: ran.append(t) or real(t))
    again = run_bench(out=tmp_path / "b", checkpoint=ck, **kw)
    assert len(ran) == 2
    kept = {json.loads(x)["key"] for x in lines[:2]}
    assert all(bb._task_key(t) not in kept for t in ran)
    key = lambda r: (r["scenario"], r["guard"])  # noqa: E731
    drop = ("wall_s", "step_us_p50", "step_us_p99", "step_us_max", "decide_us_p50",
            "decide_us_p99", "decide_us_max")
    strip = lambda r: {k: v for k, v in r.items() if k not in drop and "_us" not in k}  # noqa: E731
    assert [strip(r) for r in sorted(again, key=key)] == [strip(r) for r in sorted(full, key=key)]
    assert len(ck.read_text().splitlines()) == 5     # two kept, the cut line, two new
    assert len(json.loads((tmp_path / "b" / "results.json").read_text())) == 4


def test_a_stopped_sweep_is_summarized_from_its_checkpoint(tmp_path):
    from benchmarks.safety import summarize
    d = tmp_path / "sweep"
    d.mkdir()
    (d / "random_scenarios.toml").write_text(TINY)
    run_bench(scenarios=["lower"], guards=["interval"], jobs=1, out=tmp_path / "x",
              scenarios_file=str(d / "random_scenarios.toml"), quick=True,
              checkpoint=d / "runs.jsonl")
    e = summarize(d, "a sweep")
    assert e["n"] == 1 and e["label"] == "a sweep (stopped after 1 of 2 scenarios)"
    with pytest.raises(SystemExit, match="neither results.json"):
        (d / "runs.jsonl").write_text("")
        summarize(d, "a sweep")


def test_a_sweep_resumes_only_the_scenarios_its_arguments_draw(tmp_path, monkeypatch):
    import sys

    from bench.scenarios import random_scenarios_header
    from benchmarks import safety
    d = tmp_path / "sweep"
    d.mkdir()
    argv = ["safety.py", "--out", str(tmp_path / "s.json"), "sweep", "--n", "3", "--seed", "5",
            "--dir", str(d), "--resume"]
    monkeypatch.setattr(sys, "argv", argv)
    with pytest.raises(SystemExit, match="--resume: .* not drawn by these arguments"):
        safety.main()
    (d / "random_scenarios.toml").write_text(
        "# " + random_scenarios_header(3, 6, ("gauss-seidel",), 0.0, None) + "\n")
    with pytest.raises(SystemExit, match="seed 6"):
        safety.main()


@pytest.mark.parametrize("argv,msg", [
    (["simulate", "--scenario", "paper-high", "--guard", "magic"], "--guard"),
    (["simulate", "--scenario", "nowhere"], "unknown scenario"),
    (["bench", "--guards", "nosuch"], "--guards"),
    (["simulate", "--scenario", "paper-high", "--via", "fmu", "--guard", "none"], "interval guard FMU"),
    (["attack", "--elite", "2"], "elite"),
])
def test_cli_names_the_bad_argument_in_one_line(capsys, argv, msg):
    assert cli(argv) == 2
    err = capsys.readouterr().err
    assert msg in err and err.count("\n") == 1 and "Traceback" not in err


def test_cli_version(capsys):
    with pytest.raises(SystemExit) as e:
        cli(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.startswith("armguard ")


@pytest.mark.parametrize("argv,msg", [
    (["simulate", "--scenario", "paper-high", "--dt", "-1"], "--dt"),
    (["bench", "--jobs", "0"], "--jobs"),
    (["bench", "--executor", "dask"], "--scheduler"),
    (["bench", "--random", "0"], "--random"),
    (["demo", "--jobs", "x"], "--jobs"),
    (["attack", "--population", "0"], "--population"),
    (["attack", "--uncertainty", "1.5"], "--uncertainty"),
    (["attack", "--noise-q", "-1e-4"], "--noise-q"),
])
def test_cli_rejects_bad_values_before_running(capsys, argv, msg):
    with pytest.raises(SystemExit) as e:
        cli(argv)
    assert e.value.code == 2 and msg in capsys.readouterr().err


def _chromium():
    for n in ("chromium", "chromium-browser", "google-chrome"):
        p = shutil.which(n)
        if p:
            return p
    return None


def test_report_page_renders_in_headless_chromium(small_results, tmp_path):
    exe = _chromium()
    if exe is None:
        pytest.skip("no Chromium here (apt-get install chromium); page render not checked")
    d, _, _ = small_results
    if not (d / "out" / "index.html").exists():
        # run alone (pytest -k), the page is not yet there
        build_report(d / "out", valid_zone=False)
    png = tmp_path / "page.png"
    r = subprocess.run([exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                        "--no-first-run", "--disable-background-networking", "--disable-component-update",
                        "--disable-sync", f"--user-data-dir={tmp_path / 'ud'}", "--window-size=1200,2400",
                        f"--screenshot={png}", (d / "out" / "index.html").as_uri()],
                       capture_output=True, timeout=120)
    assert png.exists() and png.stat().st_size > 20000, r.stderr[-500:]
    from matplotlib.image import imread
    img = imread(png)
    assert img.shape[0] >= 2000 and img[..., :3].std() > 0.05, "a real page, not a blank one"


def test_library_takes_the_paper_numbers_from_the_library_records():
    from guard.params import PAPER_ARM, PAPER_HIGH, PAPER_LOW
    lib = load_scenarios()
    assert lib["paper-high"][0].arm == PAPER_ARM and lib["paper-high"][0].limits == PAPER_HIGH
    assert lib["paper-low"][0].limits == PAPER_LOW and lib["sine-low"][0].limits == PAPER_LOW
    mm = lib["mismatch"][0]
    assert mm.model == PAPER_ARM and mm.arm == PAPER_ARM.scaled(1.05)


def test_interventions_are_counted_alike_for_every_method():
    """qp (cvxpy) and qp-direct (OSQP) solve one QP: the same torques, so the same count,
    whatever each method would call an intervention itself; and the count is the steps whose
    torque differs from the clipped nominal."""
    from dataclasses import replace as _replace

    from bench.runner import run
    from bench.scenarios import get_scenario
    from guard.metrics import interventions
    sc = _replace(get_scenario("paper-high"), t_end=1.5)
    a, b = run(sc, "qp").trace, run(sc, "qp-direct").trace
    na, nb = a.metrics().interventions, b.metrics().interventions
    assert na > 50 and abs(na - nb) <= 0.01 * na, (na, nb)
    tm = np.array(sc.limits.tau_max)
    nom = np.array([[0.5, 0.1], [9.0, 0.0], [0.2, 0.2]])
    tau = np.array([[0.5, 0.1], [2.5, 0.0], [0.2, 0.3]])
    assert interventions(tau, nom, tm) == 1          # saturation of the nominal is not one
    n = run(sc, "none").trace
    assert n.metrics().interventions == 0 and np.all(np.isfinite(n.decide_us))


def test_every_recorded_sweep_and_attack_renders_in_the_report():
    # armguard report reads reports/safety.json as committed; an entry written by hand
    # without its scenario file once made the report (and so armguard demo) fail
    import json
    from pathlib import Path

    from bench.report import _safety_line
    path = Path(__file__).resolve().parent.parent / "reports" / "safety.json"
    entries = json.loads(path.read_text())
    assert entries
    for e in entries:
        line = _safety_line(e)
        assert e["label"] in line and str(e["violations"]) in line
    e = dict(next(x for x in entries if x["kind"] == "attack"))
    e.pop("scenarios_file", None)
    assert "worst scenarios in" not in _safety_line(e)


def test_uncertain_scenarios_put_the_plant_in_the_declared_box_whatever_the_worker_count():
    from bench.randomized import PLANT_DIMS, random_entries
    noise = {"kind": "uniform", "q": 1e-4, "dq": 1e-3}
    serial = random_entries(4, seed=5, uncertainty=0.1, noise=noise, jobs=1)
    assert random_entries(4, seed=5, uncertainty=0.1, noise=noise, jobs=2) == serial
    exact = random_entries(4, seed=5)
    corners = 0
    for name, e in serial.items():
        assert e["guard"] == {"param_uncertainty": 0.1, "noise_q": 1e-4, "noise_dq": 1e-3}
        assert e["noise"] == noise
        rel = [e["plant"][k] / e["arm"][k] - 1 for k in PLANT_DIMS]
        assert all(abs(r) <= 0.1 * (1 + 1e-8) for r in rel)
        corners += all(abs(abs(r) - 0.1) < 1e-6 for r in rel)
        # the same scenario as without the box, its torque limits grown by (1 + u)^3
        assert e["arm"] == exact[name]["arm"] and e["reference"] == exact[name]["reference"]
        assert np.allclose(e["limits"]["tau_max"], np.array(exact[name]["limits"]["tau_max"]) * 1.1 ** 3,
                           rtol=1e-5)
    assert corners == 2


def test_a_start_no_guard_can_save_is_never_drawn():
    # sweep seed 232, scenario 784: a heavy vertical arm at 20 ms under Jacobi, whose 50
    # drawn rest postures all fell too fast over the master's uncontrolled first step; the
    # last of them was kept and the guard charged with a 0.043 rad violation. Every start
    # drawn now survives that step (a grid of postures is tried, then Gauss–Seidel)
    from bench.randomized import random_entries, stoppable
    from guard.params import ArmParams, Limits
    e = random_entries(785, seed=232, masters=("gauss-seidel", "jacobi"))["random-232-784"]
    arm = ArmParams(**e["arm"])
    lim = Limits(**{k: tuple(v) for k, v in e["limits"].items()})
    lags = (1,) if e["master"] == "jacobi" else (0,)
    assert stoppable(arm, lim, e["dt"], e["q0"], e["dq0"], lags=lags)


def test_the_tube_coverage_renders_in_the_report(small_results, tmp_path):
    # the committed record of benchmarks/tube_coverage.py, beside a copy of a small results
    # file (the fixture's folder is shared with other tests)
    d, _, _ = small_results
    out = tmp_path / "out"
    shutil.copytree(d / "out", out)
    src = Path(__file__).resolve().parent.parent / "reports" / "tube_coverage.json"
    cov = json.loads(src.read_text())
    (out / "tube_coverage.json").write_text(json.dumps(cov))
    build_report(out, valid_zone=False)
    md = (out / "README.md").read_text()
    s = cov["summary"]
    assert "Where the tube exists" in md
    assert f"a tube on {s['tube']}" in md and f"{s['no_tube_vertical']} vertical arms" in md
    assert s["tube"] + s["no_tube_shares"] + s["no_tube_vertical"] + s["no_tube_other"] == s["arms"]
    assert f"holds on {s['sym_contracts']} of {s['arms']} arms" in md


def test_the_coverage_shares_in_symmetric_coordinates_are_those_of_the_square_root():
    # benchmarks/tube_coverage.py's sampled Y = M^½ M_p⁻¹ M^½ against numpy's eigh-built root
    from benchmarks.tube_coverage import _corners, _inertia, inertia_ratios
    from guard.tube import share_condition
    from guard import PAPER_ARM, GuardParams
    from guard.robust import param_box
    lo, hi = param_box(PAPER_ARM, GuardParams(param_uncertainty=0.1))
    q2 = np.linspace(-2.0, 2.0, 9)
    got = inertia_ratios(PAPER_ARM, lo, hi, q2)
    sym, eig = np.zeros(4), []
    for p in _corners(PAPER_ARM, lo, hi):
        for k, c in enumerate(q2):
            e11, e12, e22 = np.array(_inertia(PAPER_ARM, np.array([c])))[:, 0]
            p11, p12, p22 = np.array(_inertia(p, np.array([c])))[:, 0]
            M = np.array([[e11, e12], [e12, e22]])
            Mp = np.array([[p11, p12], [p12, p22]])
            w, V = np.linalg.eigh(M)
            root = V @ np.diag(np.sqrt(w)) @ V.T
            Y = root @ np.linalg.inv(Mp) @ root
            sym = np.maximum(sym, np.abs(Y - np.eye(2)).ravel())
            eig += list(np.linalg.eigvals(np.linalg.solve(Mp, M)).real)
    assert np.allclose(got["sym_R"], sym, rtol=1e-9)
    assert np.isclose(got["eig_min"], min(eig)) and np.isclose(got["eig_max"], max(eig))
    # a symmetric matrix's diagonal lies within its eigenvalues' range
    assert max(sym[0], sym[3]) <= max(1 - min(eig), max(eig) - 1) + 1e-12
    assert share_condition(*got["sym_R"])[1] and not share_condition(1.2, 0.0, 0.0, 0.1)[1]


def test_the_coverage_push_needs_at_least_the_torque_error_itself():
    # sigma_push bounds |M^½| U, U the box of every push M^-½ ΔG: at least |ΔG| itself
    from dataclasses import replace as _replace

    from benchmarks.tube_coverage import torque_push
    from guard import PAPER_ARM, PAPER_HIGH, GuardParams
    from guard.robust import param_box
    arm = _replace(PAPER_ARM, g=9.81)
    lim = _replace(PAPER_HIGH, tau_max=(40.0, 10.0))
    lo, hi = param_box(arm, GuardParams(param_uncertainty=0.1))
    got = torque_push(arm, lo, hi, lim, n=21)
    assert 0 < max(got["torque_push"]) <= got["sigma_push"] < 1
    flat = torque_push(PAPER_ARM, *param_box(PAPER_ARM, GuardParams(param_uncertainty=0.1)),
                       PAPER_HIGH, n=11)
    assert flat == {"torque_push": [0.0, 0.0], "sigma_push": 0.0}
    weak = torque_push(arm, lo, hi, PAPER_HIGH, n=11)       # cannot hold itself up
    assert weak["sigma_push"] == float("inf")
