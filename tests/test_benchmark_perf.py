"""Performance table: rows from measured numbers, TODO rows (never numbers) for what is missing."""
import time

import numpy as np
import pytest

from pmaf_drake.benchmark import perf


def test_render_rows_and_todos():
    res = {
        "full": {"scenario": "dual_arm_static_1", "sim_time_s": 12.0, "wall_time_s": 100.0,
                 "planner_cycle_us": {"median": 700.0, "p99": 1500.0, "n": 1200},
                 "controller_step_us": None,
                 "real_time_factor": {"median": 0.12, "p99": 0.05, "overall": 0.11, "n": 24,
                                      "cpu_overall": 0.25}},
        "cdts": {"cdts_us": {"median": 40.0, "p99": 90.0}, "dqrobotics_us": {"median": 80.0, "p99": 270.0},
                 "ratio_median": 2.0, "ratio_p99": 3.0},
        "costp": {"CoSTP controller step (standalone loop)": {"median": 300.0, "p99": 600.0},
                  "Drake DoDifferentialInverseKinematics QP (same task, same steps)": {"median": 900.0, "p99": 1200.0},
                  "_ratio": {"median": 3.0, "p99": 2.0}, "_duration": 4.0},
        "planner": {"cycle in a point-mass run": {"median": 650.0, "p99": 900.0}, "_info": "scene x"},
        "perception": {"render": {"median_ms": 80.0, "p99_ms": 120.0}, "_frames": 5},
    }
    md = perf.render(res, command="python -m pmaf_drake.benchmark perf")
    assert "| planner cycle (100 Hz update) | 700.0 | 1500.0 | µs |" in md
    assert "| controller step (1 kHz update) | TODO | TODO |" in md and "step_times" in md
    assert "| real-time factor" in md and "| 0.120 | 0.050 | × |" in md
    assert "overall 0.110, by the thread's CPU time 0.250" in md
    assert "| ratio DQ Robotics / CDTS | 2.00 | 3.00 | × |" in md
    assert "| CoSTP controller step (standalone loop) | 300.0 | 600.0 | µs |" in md
    assert "| ratio QP / CoSTP | 3.00 | 2.00 | × |" in md
    assert "| planner: cycle in a point-mass run | 650.0 | 900.0 | µs | planner_speed (scene x) |" in md
    assert "| perception: render | 80.0 | 120.0 | ms |" in md and "frames=5" in md
    assert "`python -m pmaf_drake.benchmark perf`" in md


def test_failed_full_run_is_todo_not_numbers():
    md = perf.render({"full": {"todo": "RuntimeError: boom"}, "cdts": {"todo": "x"}, "perception": {"todo": "y"},
                      "costp": {"todo": "z"}, "planner": {"todo": "w"}})
    assert md.count("| TODO | TODO |") >= 5 and "full run failed: RuntimeError: boom" in md


def test_missing_component_module():
    r = perf.component_perf("no_such_bench_module", ("bench",), "something")
    assert "does not exist" in r["todo"]


def test_cdts_ratio_is_measured():
    import dqrobotics  # noqa: F401  (a declared test dependency: fail, do not skip, when missing)
    t0 = time.perf_counter()
    r = perf.cdts_perf(calls=300)
    outer_us = 1e6 * (time.perf_counter() - t0)
    # 300 timed calls of each, all inside the call that timed them
    assert r["cdts_us"]["n"] == 300 and r["dqrobotics_us"]["n"] == 300
    assert 300 * (r["cdts_us"]["median"] + r["dqrobotics_us"]["median"]) <= outer_us
    assert 0 < r["cdts_us"]["median"] <= r["cdts_us"]["p99"]
    assert r["ratio_median"] == pytest.approx(r["dqrobotics_us"]["median"] / r["cdts_us"]["median"])


def test_stats():
    s = perf._stats(np.arange(1, 101, dtype=float))
    assert s["median"] == pytest.approx(50.5) and s["p99"] == pytest.approx(99.01) and s["n"] == 100
    assert perf._stats([]) is None


@pytest.mark.slow
def test_full_run_perf_short():
    r = perf.full_run_perf(None, duration=0.3, chunk_s=0.1)
    assert r["sim_time_s"] == pytest.approx(0.3)
    assert r["real_time_factor"]["n"] == 3 and r["real_time_factor"]["median"] > 0
