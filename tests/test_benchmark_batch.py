"""Batch runner: pool and serial runs give identical rows; crashing, hanging and dying runs are
recorded as failures and the batch completes; CSV round trip; progress bar; CLI."""
import io
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pmaf_drake.benchmark import batch
from pmaf_drake.benchmark.generator import generate_scenes
from pmaf_drake.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]


class FakeResult:
    def __init__(self, metrics, logs=None):
        self.metrics = metrics
        self.logs = logs or {}


def fake_run(scenario, mode="full", plots=True, **kwargs):
    """A stand-in for pmaf_drake.runner.run: metrics are a pure function of (scene, planner, seed)."""
    rng = np.random.default_rng([scenario.seed, len(scenario.planner.kind), int(1e4 * scenario.obstacles[0].center[0]) % 997])
    name = scenario.name
    if "crash" in name:
        raise RuntimeError("simulated crash in the planner")
    if "hang" in name:
        time.sleep(3600)
    if "die" in name:
        os._exit(7)
    n_a = 10 if scenario.planner.kind == "cfp" else 1
    return FakeResult(
        metrics={"scenario": name, "planner": scenario.planner.kind, "mode": mode,
                 "success": bool(rng.random() < 0.8), "paper_success": True, "reached_goal": True, "collision": None,
                 "path_length_m": float(1.3 + rng.random()), "tracking_error_mm": {"mean": None, "max": None},
                 "agent_switches": int(rng.integers(0, 3)), "control_point_clearance_m": float(rng.random()),
                 "initial_absolute_position": [-0.757, 0.0063, 0.6185], "duration_used": scenario.duration,
                 "joint_limit_margin_used": scenario.controller.joint_limit_margin,
                 "failure_reason": None,
                 "timing": {"wall_time_s": time.perf_counter(), "planner_cycle_us": {"median": rng.random()}}},
        logs={"t": np.arange(50) * 0.01, "agent_costs": rng.random((50, n_a)) + 1.0,
              "best_agent": np.zeros(50)})


def _named(scenes, names):
    out = []
    for s, n in zip(scenes, names):
        s.name = n
        out.append(s)
    return out


@pytest.fixture(scope="module")
def two_scenes():
    return generate_scenes(2, seed=11)


def test_pool_and_serial_rows_identical(two_scenes, tmp_path):
    tasks = batch.make_tasks(two_scenes, ["cfp", "apf"], "point_mass", run_fn=fake_run,
                             log_dir=str(tmp_path / "logs"), log_scenes=[two_scenes[0].name])
    serial = batch.run_tasks(tasks, workers=0)
    pool = batch.run_tasks(tasks, workers=2, timeout_s=120)
    assert [r["status"] for r in serial] == ["ok"] * 4, serial
    assert [batch.comparable(r) for r in serial] == [batch.comparable(r) for r in pool]
    # The CSVs match too (timing columns aside) and read back to the same values.
    a = batch.read_csv(batch.write_csv(serial, tmp_path / "a.csv"))
    b = batch.read_csv(batch.write_csv(pool, tmp_path / "b.csv"))
    assert [batch.comparable(r) for r in a] == [batch.comparable(r) for r in b]
    assert a[0]["scene"] == two_scenes[0].name and a[0]["planner"] == "cfp" and a[1]["planner"] == "apf"
    assert a[0]["initial_absolute_position.2"] == pytest.approx(0.6185)
    assert a[0]["seed"] == two_scenes[0].seed
    # Only the chosen scene's CFP run saved its cost log.
    assert sorted(p.name for p in (tmp_path / "logs").iterdir()) == [f"{two_scenes[0].name}__cfp__agent_costs.npz"]


def _real_serial_rows_equal_pool_rows(scenes, mode):
    """Runs the real runner on ``scenes`` (CFP, 1.5 s simulated) serially and in a pool, checks that
    the rows agree and returns the serial ones."""
    tasks = batch.make_tasks(scenes, ["cfp"], mode, overrides="{duration: 1.5}")
    serial = batch.run_tasks(tasks, workers=0)
    pool = batch.run_tasks(tasks, workers=2, timeout_s=300)
    assert [r["status"] for r in serial] == ["ok"] * len(scenes), [r.get("error") for r in serial]
    assert [batch.comparable(r) for r in serial] == [batch.comparable(r) for r in pool]
    return serial


def test_real_point_mass_is_deterministic_serial_vs_pool(two_scenes):
    """The real runner (point-mass mode, 1.5 s of simulated time): pool rows == serial rows."""
    for r in _real_serial_rows_equal_pool_rows(two_scenes, "point_mass"):
        # 1.5 s at v_max = 0.2 m/s: at most 0.3 m of path.
        assert 0.05 < r["path_length_m"] <= 1.5 * 0.2 + 1e-6
        assert r["reached_goal"] is False and r["success"] is False
        assert r["failure_reason"] == "timeout: goal not reached within duration"


def test_real_kinematic_mode_is_deterministic_serial_vs_pool(two_scenes):
    """Kinematic mode through the batch runner (1.5 s simulated): pool rows == serial rows, and the
    rows carry the arms' metrics but no cup."""
    for r in _real_serial_rows_equal_pool_rows(two_scenes, "kinematic"):
        assert r["mode"] == "kinematic"
        assert r["cup_on_tray"] is None and r["tray_held"] is None
        assert r["tracking_error_mm.mean"] is not None and r["max_tilt_deg"] < 5.0 + 1e-6
        assert r["reached_goal"] is False and r["success"] is False
        assert r["failure_reason"].startswith("the tray ended ")
        assert r["failure_reason"].endswith(" m short of the goal (the plan did not reach the goal within the duration)")


def test_crash_hang_and_dying_worker_are_recorded(two_scenes):
    base = load_scenario(name="dual_arm_dyn_1")
    names = ["ok_a", "crash_b", "hang_c", "die_d", "ok_e"]
    scenes = _named([load_scenario(name="dual_arm_dyn_1") for _ in names], names)
    tasks = batch.make_tasks(scenes, ["cf"], "point_mass", run_fn=fake_run)
    t0 = time.monotonic()
    rows = batch.run_tasks(tasks, workers=2, timeout_s=8.0)
    assert time.monotonic() - t0 < 90
    by = {r["scene"]: r for r in rows}
    assert [r["scene"] for r in rows] == names
    assert by["ok_a"]["status"] == by["ok_e"]["status"] == "ok"
    assert by["crash_b"]["status"] == "error" and "simulated crash" in by["crash_b"]["error"]
    assert by["crash_b"]["success"] is False and "RuntimeError" in by["crash_b"]["failure_reason"]
    assert by["hang_c"]["status"] == "timeout" and by["hang_c"]["task_wall_s"] >= 8.0
    assert by["die_d"]["status"] == "crashed" and "exit code 7" in by["die_d"]["error"]
    assert base.name == "dual_arm_dyn_1"


def test_serial_timeout_and_error():
    names = ["crash_x", "hang_y", "ok_z"]
    scenes = _named([load_scenario(name="dual_arm_dyn_1") for _ in names], names)
    # 5 s: loading a scene takes well under 1 s on an idle machine, but over 1 s was seen with three
    # simulations running beside the test suite (the crash then counted as a timeout)
    rows = batch.run_tasks(batch.make_tasks(scenes, ["apf"], run_fn=fake_run), workers=0, timeout_s=5.0)
    assert [r["status"] for r in rows] == ["error", "timeout", "ok"]


def test_bad_scenario_is_an_error_row():
    s = load_scenario(name="dual_arm_dyn_1")
    tasks = batch.make_tasks([s], ["cfp"], run_fn=fake_run, overrides="{duration: -3}")
    row = batch.run_tasks(tasks, workers=0)[0]
    assert row["status"] == "error" and "duration" in row["error"]
    # Overrides merge field by field.
    tasks = batch.make_tasks([s], ["cfp"], run_fn=fake_run, overrides="{duration: 12.5, planner: {v_max: 0.1}}")
    row = batch.run_tasks(tasks, workers=0)[0]
    assert row["status"] == "ok" and row["duration_used"] == 12.5
    # a named option set with a --scenario_text on top (the benchmark's --options): the text wins
    from pmaf_drake.scenario import overlay_text
    tasks = batch.make_tasks([s], ["cfp"], run_fn=fake_run,
                             overrides=overlay_text("narrow_joint_band", "{duration: 11.5}"))
    row = batch.run_tasks(tasks, workers=0)[0]
    assert row["status"] == "ok" and row["duration_used"] == 11.5 and row["joint_limit_margin_used"] == 0.02


def test_make_tasks_validation():
    s = load_scenario(name="dual_arm_dyn_1")
    with pytest.raises(ValueError, match="unknown planner"):
        batch.make_tasks([s], ["rrt"], run_fn=fake_run)
    with pytest.raises(ValueError, match="mode"):
        batch.make_tasks([s], ["cf"], mode="fast", run_fn=fake_run)
    with pytest.raises(ValueError, match="unique"):
        batch.make_tasks([s, s], ["cf"], run_fn=fake_run)
    with pytest.raises(ValueError, match="top-level"):
        batch.make_tasks([s], ["cf"], run_fn=lambda sc, **k: None)
    assert batch.make_tasks([load_scenario(name="dual_arm_static_1")], ["cf"], run_fn=fake_run)[0].scene_set == "static"
    assert batch.make_tasks([s], ["cf"], run_fn=fake_run)[0].scene_set == "dynamic"
    with pytest.raises(ValueError, match="workers"):
        batch.run_pool([], workers=0)


def test_flatten_metrics():
    flat = batch.flatten_metrics({"a": 1, "b": {"c": 2.5, "d": {"e": None}}, "p": [1, 2, 3], "big": list(range(50)),
                                  "s": "x", "f": np.float64(0.5), "flag": np.bool_(True)})
    assert flat == {"a": 1, "b.c": 2.5, "b.d.e": None, "p.0": 1, "p.1": 2, "p.2": 3, "s": "x", "f": 0.5,
                    "flag": True}
    assert type(flat["flag"]) is bool and type(flat["f"]) is float


def test_progress_bar_eta():
    now = [0.0]
    buf = io.StringIO()
    p = batch.Progress(4, stream=buf, every=0.0, clock=lambda: now[0])
    now[0] = 10.0
    p.update({"status": "ok"})
    assert p.eta() == pytest.approx(30.0)
    now[0] = 20.0
    p.update({"status": "error"})
    line = buf.getvalue().strip().splitlines()[-1]
    # tqdm's meter: done/total [elapsed<remaining, ...]; 2 runs in 20 s leave 2 more, 20 s
    assert "2/4" in line and "ok=1, fail=1" in line and "[00:20<00:20" in line


def test_cli_run_with_fake(tmp_path):
    out = tmp_path / "bench"
    r = subprocess.run([sys.executable, "-m", "pmaf_drake.benchmark", "run", "--planners", "cfp,cf", "--n", "2",
                        "--seed", "4", "--static", "--workers", "2", "--run_fn", "test_benchmark_batch:fake_run",
                        "--out", str(out)], cwd=REPO, capture_output=True, text=True, timeout=300,
                       env={**os.environ, "PYTHONPATH": os.pathsep.join(
                           [str(REPO / "tests")] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])})
    assert r.returncode == 0, r.stderr
    assert "10/10" in r.stderr and "<00:00" in r.stderr     # tqdm: done/total [elapsed<remaining]
    rows = batch.read_csv(out / "results.csv")
    assert len(rows) == 10 and {r["scene_set"] for r in rows} == {"dynamic", "static"}
    assert len(list((out / "scenes").glob("*.yaml"))) == 2
    text = (out / "report.md").read_text()
    assert "Table III" in text and "96.67" in text and "Dual Arm Static 1" in text
    assert (out / "success_rate.png").stat().st_size > 1000
    assert list(out.glob("agent_costs_*.png"))
    # Remake the report from the CSV.
    r2 = subprocess.run([sys.executable, "-m", "pmaf_drake.benchmark", "report", "--out", str(out)], cwd=REPO,
                        capture_output=True, text=True, timeout=120)
    assert r2.returncode == 0, r2.stderr
    # Join two batches run separately (split here by planner, with a column only one of them has).
    a_rows = [r for r in rows if r["planner"] == "cfp"]
    b_rows = [dict(r, extra_column=1.5) for r in rows if r["planner"] == "cf"]
    batch.write_csv(a_rows, tmp_path / "a.csv")
    batch.write_csv(b_rows, tmp_path / "b.csv")
    joined = tmp_path / "joined"
    merge = [sys.executable, "-m", "pmaf_drake.benchmark", "report", "--out", str(joined), "--merge",
             str(tmp_path / "a.csv"), str(tmp_path / "b.csv")]
    r3 = subprocess.run(merge, cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r3.returncode == 0, r3.stderr
    got = batch.read_csv(joined / "results.csv")
    assert all(r["extra_column"] is None for r in got[:len(a_rows)]) and got[-1]["extra_column"] == 1.5
    drop = lambda r: {k: v for k, v in batch.comparable(r).items() if k != "extra_column"}
    assert [drop(r) for r in got] == [drop(r) for r in a_rows + b_rows]
    table = lambda t: t[t.index("## Table III"):t.index("### Success rate")]
    assert table((joined / "report.md").read_text()) == table((out / "report.md").read_text())
    # the same run twice, or an existing results.csv: a clear error, nothing overwritten
    r4 = subprocess.run(merge, cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r4.returncode == 2 and "exists already" in r4.stderr
    r5 = subprocess.run(merge[:-1] + [str(tmp_path / "a.csv")] + ["--out", str(tmp_path / "j2")], cwd=REPO,
                        capture_output=True, text=True, timeout=120)
    assert r5.returncode == 2 and "is in both" in r5.stderr


def test_cli_bad_input(tmp_path):
    r = subprocess.run([sys.executable, "-m", "pmaf_drake.benchmark", "run", "--planners", "cfp,xyz", "--out",
                        str(tmp_path)], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "unknown planner 'xyz'" in r.stderr
    r = subprocess.run([sys.executable, "-m", "pmaf_drake.benchmark", "run", "--n", "0", "--out", str(tmp_path)],
                       cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "no scenes" in r.stderr


def test_merge_yaml_checks_the_overrides_like_a_scenario_text():
    from pmaf_drake.benchmark.batch import merge_yaml
    from pmaf_drake.errors import ScenarioError

    assert "w_reach: 1.0" in merge_yaml("name: x\nplanner: {kind: cfp}", "{planner: {w_reach: 1.0}}")
    with pytest.raises(ScenarioError, match="planner.k_attr"):
        merge_yaml("name: x", "{planner: {k_attr: abc}}")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        merge_yaml("name: x", "{planner: [1")
