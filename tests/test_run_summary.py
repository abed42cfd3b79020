"""What run_scenario.py says: the progress line while a run goes, the summary at the end."""
from __future__ import annotations

import io

import numpy as np
import pytest

from pmaf_drake.scenario import load_scenario
from pmaf_drake.summary import RunProgress, human_summary


def _metrics(**kw):
    m = {"scenario": "dual_arm_static_1", "mode": "full", "planner": "cfp", "success": True,
         "task_success": True, "paper_success": True, "failure_reason": None, "failures": [], "time_to_goal_s": 11.2, "path_length_m": 1.5019, "final_goal_error_m": 0.0098,
         "tray_at_goal": True, "min_clearance_m": -0.049, "min_clearance_body": "cup/cup",
         "contacts": {"cup/cup": -0.049, "tray/tray": -0.013}, "control_point_clearance_m": 0.002,
         "cup_on_tray": True, "max_cup_shift_mm": 1.4, "max_tilt_deg": 0.7, "tray_held": True,
         "landed": None, "landing": None, "perception": None,
         "timing": {"sim_time_s": 12.2, "wall_time_s": 9.4, "real_time_factor": 1.298}}
    m.update(kw)
    return m


def test_the_summary_says_what_happened():
    text = human_summary(_metrics(), "output", ["metrics.json", "path.png"])
    lines = text.splitlines()
    assert lines[0] == "dual_arm_static_1: full mode, planner cfp"
    assert lines[1].split(None, 1)[1] == "success (the whole task); paper criterion: success"
    assert "11.2 s" in text and "12.2 s simulated in 9.4 s (real-time factor 1.30)" in text
    assert "1.50 m" in text and "1.0 cm from the goal (at the goal)" in text
    assert "cup/cup 4.9 cm into an obstacle" in text and "tray/tray (1.3 cm)" in text
    assert "on the tray, slid 1.4 mm" in text and "0.7°" in text
    assert "in output/: metrics.json, path.png" in text
    assert max(len(line) for line in lines) < 160


def test_the_summary_of_a_failure_says_why():
    reasons = ["the tray ended 0.31 m short of the goal", "the cup left the tray (slid 40 mm)"]
    text = human_summary(_metrics(success=False, task_success=False, paper_success=False,
                                  failure_reason=reasons[0], failures=reasons, time_to_goal_s=None,
                                  tray_at_goal=False, final_goal_error_m=0.31, cup_on_tray=False))
    assert ("failed (the whole task): the tray ended 0.31 m short of the goal (and 1 more failed condition); "
            "paper criterion: failed") in text
    assert "the plan did not reach the goal" in text and "31.0 cm from the goal (short of it)" in text
    assert "lost" in text


def test_the_summary_of_the_whole_task_and_of_a_landing_and_a_camera():
    text = human_summary(_metrics(success=False, task_success=False, paper_success=True,
                                  failure_reason="an obstacle touched", failures=["an obstacle touched"],
                                  landed=True, landing={"peak_force_n": 34.4, "final_tilt_error_deg": 0.013,
                                           "surface_tilt_deg": 12.0, "released": True, "cup_upright": True},
                                  perception={"position_error_mm": {"median": 1.7, "p95": 3.6},
                                              "position_error_mm_by_obstacle": [1.2, 2.5, None],
                                              "detection_rate": 0.82, "never_seen": [1, 2]}))
    assert "failed (the whole task): an obstacle touched; paper criterion: success" in text
    assert ("landed: peak force 34.4 N, tilt error 0.013° at release on a surface tilted 12.0°, released, "
            "the cup upright") in text
    assert "median by obstacle 1.2, 2.5, n/a mm" in text
    quiet = human_summary(_metrics(unexpected_contact={"detected": False, "max_carry_force_n": 4.06,
                                                       "max_carry_arm_force_n": 3.28}))
    assert "none in the carry (momentum observer: at most 4.1 N on the tray, 3.3 N on an arm)" in quiet
    hit = human_summary(_metrics(unexpected_contact={"detected": True, "time_s": 6.123, "body": "left arm",
                                                     "peak_force_n": 23.4}))
    assert "unexpected contact in the carry at 6.12 s on the left arm, peak 23.4 N" in hit
    assert "from the goal" not in text                   # the goal was only the landing's approach point
    assert "position error 1.7 mm median (p95 3.6 mm), detection rate 0.82" in text
    assert "never seen: obstacle(s) [1, 2]" in text


def test_the_summary_of_point_mass_and_kinematic_runs():
    pm = human_summary(_metrics(mode="point_mass", final_goal_error_m=None, tray_at_goal=None, contacts=None,
                                min_clearance_body=None, cup_on_tray=None))
    assert "point-mass mode" in pm and "closest" not in pm and "control sphere" in pm and "cup" not in pm
    kin = human_summary(_metrics(mode="kinematic", cup_on_tray=None))
    assert "carried rigidly" in kin


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_the_progress_line_shows_time_speed_distance_and_agent(monkeypatch):
    monkeypatch.setenv("COLUMNS", "160")                               # a wide terminal: nothing cut
    scenario = load_scenario(name="dual_arm_trap")
    stream = _Tty()
    p = RunProgress(scenario, "full", stream)
    goal = np.asarray(scenario.goal.position)
    p(0.0, goal + [0.5, 0.0, 0.0], 0)
    p(2.0, goal + [0.25, 0.0, 0.0], 1)
    p.bar.refresh()
    line = stream.getvalue().split("\r")[-1]
    assert "dual_arm_trap 2.0/40 s" in line and "real time" in line
    assert "tray 0.25 m from goal" in line and "agent 1 path_length" in line
    p.close()
    assert "\n" not in stream.getvalue().strip("\n")                 # one line, redrawn in place


def test_a_run_reports_its_progress_every_tenth_of_a_second():
    from pmaf_drake.runner import run
    from pmaf_drake.sim.progress import PROGRESS_PERIOD_S

    calls = []
    scenario = load_scenario(name="dual_arm_trap", text="{duration: 2.0}")
    run(scenario, mode="point_mass", progress=lambda t, p, a: calls.append((t, np.array(p), a)))
    times = np.array([c[0] for c in calls])
    assert times[0] == 0.0 and np.all(np.diff(times) >= PROGRESS_PERIOD_S - 1e-9)
    assert times[-1] == pytest.approx(2.0, abs=PROGRESS_PERIOD_S + 1e-6)
    assert all(c[1].shape == (3,) and c[2] is not None for c in calls)
    # the point moves toward the goal
    goal = np.asarray(scenario.goal.position)
    assert np.linalg.norm(calls[-1][1] - goal) < np.linalg.norm(calls[0][1] - goal)


def test_the_summary_gives_the_command_limits_and_the_first_contact():
    limits = {"velocity": {"peak_ratio": 0.61, "over_s": 0.0}, "acceleration": {"peak_ratio": 5.95, "over_s": 0.023},
              "jerk": {"peak_ratio": 11.59, "over_s": 0.012}}
    text = human_summary(_metrics(command_limits=limits, within_limits=False,
                                  first_contact={"time_s": 4.25, "body": "cup/cup", "obstacle": 1}))
    assert ("peak commanded velocity 0.61, acceleration 5.95 (0.023 s over), jerk 11.59 (0.012 s over) times "
            "the Panda's limits") in text
    assert "first contact at 4.25 s (cup/cup)" in text
