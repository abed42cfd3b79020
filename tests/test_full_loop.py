"""End to end: planner + controller + plant on one static and one dynamic paper scene.

These run the whole diagram (about 10-15 s simulated each) and check the paper's success criteria,
plus the physical ones only a dynamic simulation can check (tray held, cup on the tray).
"""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pmaf_drake.runner import run
from pmaf_drake.control.config import ControllerConfig
from pmaf_drake.scenario import load_scenario, overlay_text

REPO = Path(__file__).resolve().parents[1]


def _check_paper_success(m):
    assert m["reached_goal"], m["failure_reason"]
    assert m["control_point_clearance_m"] >= 0.0          # the 5 cm control sphere never touched
    assert not m["joint_limit_violation"]
    assert m["tray_held"] and m["cup_on_tray"]
    assert m["paper_success"]
    assert m["final_goal_error_m"] < 0.02                 # the robot, not just the plan, got there
    assert m["tray_at_goal"] is True
    assert m["tracking_error_mm"]["mean"] < 5.0
    assert m["max_tilt_deg"] < ControllerConfig().tilt_bound_deg   # the tray's measured tilt within the 5° set


@pytest.mark.parametrize("name", ["dual_arm_dyn_1", "dual_arm_static_1"])
def test_full_loop_succeeds(name, tmp_path):
    """With the paper's settings (`--options paper`) the paper's criterion holds end to end."""
    m = run(load_scenario(name=name, text=overlay_text("paper")), mode="full", output_dir=tmp_path,
            plots=False).metrics
    _check_paper_success(m)
    assert m["planner"] == "cfp"
    # every 1 kHz controller step of the run was timed
    steps = m["timing"]["controller_step_us"]["n"]
    assert abs(steps - 1000.0 * m["timing"]["sim_time_s"]) <= 2
    # the commanded joint accelerations against the Panda's limits are reported (docs/controller.md):
    # the arms moved, and time over the limit only where the peak ratio passed 1, never past the run
    ratio, over = m["max_joint_acceleration_ratio"], m["joint_acceleration_over_limit_s"]
    assert ratio > 0.01
    assert 0.0 <= over <= m["timing"]["sim_time_s"]
    assert over == 0.0 or ratio > 1.0
    assert ratio <= 1.0 + 1e-6 or over > 0.0
    tm = m["timing"]
    assert 0 < tm["cpu_time_s"] <= tm["wall_time_s"] * 1.01  # one thread's CPU time, within the wall time
    assert tm["cpu_real_time_factor"] == pytest.approx(tm["sim_time_s"] / tm["cpu_time_s"])


def test_clearance_guard_keeps_the_whole_body_clear(tmp_path):
    """dual_arm_trap touches an obstacle with the defaults (the tray, docs/controller.md, the shipped scenes);
    with the clearance guard nothing does and the tray still reaches the goal with the cup."""
    sc = load_scenario(name="dual_arm_trap", text="{controller: {clearance_guard: true}}")
    m = run(sc, mode="full", output_dir=tmp_path, plots=False).metrics
    assert m["collision"] is False and m["contacts"] == {}
    assert m["min_clearance_m"] > 0.005                   # SceneGraph's distance, not the guard's own
    g = m["clearance_guard"]
    assert g["bound_s"] > 0.5                             # it did act
    assert g["min_distance_m"] == pytest.approx(m["min_clearance_m"], abs=0.005)
    assert m["paper_success"] and m["tray_at_goal"] and m["cup_on_tray"] and m["tray_held"]
    assert not m["joint_limit_violation"]


def test_static_2_along_its_whole_body_carry_touches_nothing(tmp_path):
    """dual_arm_static_2 touches an obstacle with the defaults and stops 56 cm short with the guard
    alone (docs/controller.md and docs/contact-free.md); along its whole-body carry (planner.route) with the
    guard the tray reaches the goal with the cup and nothing touches."""
    m = run(load_scenario(name="dual_arm_static_2_carry"), mode="full", output_dir=tmp_path, plots=False).metrics
    assert m["collision"] is False and m["contacts"] == {}
    assert m["min_clearance_m"] > 0.005                   # SceneGraph's distance
    assert m["control_point_clearance_m"] > 0.0
    assert m["paper_success"] and m["tray_at_goal"] and m["final_goal_error_m"] < 0.02
    assert m["cup_on_tray"] and m["tray_held"] and not m["joint_limit_violation"]
    assert m["max_tilt_deg"] < 5.0


def test_static_1_along_its_controller_route_touches_nothing(tmp_path):
    """dual_arm_static_1 touches an obstacle with the paper's settings (the tray and cup cannot pass
    its 10 cm passage) and stops short with the guard (the defaults); along the route its own controller was searched
    on (planner.route, route_mode: waypoints) the tray reaches the goal with the cup, every joint
    inside its range, and nothing of the robot, tray or cup touches."""
    # the route was searched with the paper's controller (its commands beyond the Panda's limits)
    m = run(load_scenario(name="dual_arm_static_1_carry", text=overlay_text("paper", "{controller: {joint_limit_margin: 0.02}}")),
            mode="full", output_dir=tmp_path, plots=False).metrics
    assert m["collision"] is False and m["contacts"] == {}
    assert m["min_clearance_m"] > 0.005                   # SceneGraph's distance (the search kept 1 cm)
    assert m["control_point_clearance_m"] > 0.0
    assert m["paper_success"] and m["tray_at_goal"] and m["final_goal_error_m"] < 0.02
    assert m["cup_on_tray"] and m["tray_held"] and not m["joint_limit_violation"]


def test_hold_still_scene_is_stable(tmp_path):
    """Planner 'none': the arms hold the start pose; nothing drifts, the tray and cup stay put."""
    r = subprocess.run([sys.executable, str(REPO / "run_scenario.py"), "--no-meshcat", "--no-plots", "--json",
                        "--scenario_text", "{duration: 3.0, planner: {kind: none}}", "--output", str(tmp_path)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["tray_held"] and m["cup_on_tray"]
    assert m["absolute_position_drift_m"] < 1e-3
    assert m["max_tilt_deg"] < 0.5
    assert m["max_joint_acceleration_ratio"] is None  # no controller ran
    assert m["paper_success"] is False and m["success"] is False and m["reached_goal"] is False   # holding never reaches the goal
    assert m["tray_at_goal"] is False
    summary = json.loads(r.stdout.splitlines()[-1])                # the line --json prints
    assert summary["tray_at_goal"] is False and "min_clearance_body" in summary
    assert summary["failure_reason"] == m["failure_reason"]
    for key in ("planner_cycle_us", "controller_step_us"):
        assert m["timing"][key] is None                           # nothing ran: null, not made up


def test_point_mass_mode_through_the_cli(tmp_path):
    r = subprocess.run([sys.executable, str(REPO / "run_scenario.py"), "--no-meshcat", "--mode", "point_mass",
                        "--scenario_name", "dual_arm_trap", "--output", str(tmp_path)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["success"] and m["mode"] == "point_mass"
    assert m["tray_at_goal"] is None and m["contacts"] is None    # no tray, no body: null, not made up
    assert abs(m["path_length_m"] - 1.51) / 1.51 < 0.10       # paper Table IV, static 3 (trap)


def test_a_generated_scene_keeps_its_cup_with_the_damped_absolute_projector(tmp_path):
    """gen_s0_086 (generator seed 0, scene 86, the benchmark's run seed) in full mode with the four
    options of the best full-mode Table III row. With the exact absolute projector
    (`absolute_projector_damping: 0`) the tilt task went above the
    absolute one next to an algorithmic singularity at 4.2 s, the wrists chattered at 500 Hz and the
    cup slid 22 mm (lost); with the damped projector (the default) it stays within a few mm."""
    from pmaf_drake.benchmark.generator import generate_scene
    from pmaf_drake.scenario import scenario_to_yaml

    f = tmp_path / "gen_s0_086.yaml"
    f.write_text(scenario_to_yaml(generate_scene(0, 86)))
    sc = load_scenario(file=f, text=overlay_text("paper", "{seed: 1826001726, planner: {reach_penalty: 1000, "
                       "w_reach: 100, obstacle_lead_time: 0.15, gate: approaching}, "
                       "controller: {tray_acceleration_cap: 3.0}}"))
    m = run(sc, mode="full", plots=False).metrics
    assert m["cup_on_tray"] and m["max_cup_shift_mm"] < 5.0, m["max_cup_shift_mm"]
    assert m["paper_success"] and m["tray_at_goal"], m["failure_reason"]


def test_the_control_sphere_guard_keeps_a_lagging_tray_out_of_the_obstacle(tmp_path):
    """gen_s1_084 (generator seed 1, scene 84) in full mode with the carrying options without a guard
    (reach_aware, obstacle_lead, approaching_gate, tray_acceleration_cap, narrow_joint_band): the
    tray lags a plan the arms cannot follow and carries its control sphere deep into an obstacle
    (docs/benchmark.md, "The control-sphere guard": 17.5 cm). With `best_paper_criterion` (the same
    and the clearance guard on the control sphere alone) the executed sphere stays clear by the
    metrics' own distance, and the run succeeds."""
    from pmaf_drake.benchmark.generator import generate_scene
    from pmaf_drake.scenario import overlay_text, scenario_to_yaml

    f = tmp_path / "gen_s1_084.yaml"
    f.write_text(scenario_to_yaml(generate_scene(1, 84)))
    five = run(load_scenario(file=f, text=overlay_text(
        "paper,reach_aware,obstacle_lead,approaching_gate,tray_acceleration_cap,narrow_joint_band")),
        mode="full", plots=False).metrics
    assert five["control_point_clearance_m"] < -0.05 and not five["paper_success"]
    six = run(load_scenario(file=f, text=overlay_text("paper,best_paper_criterion")), mode="full", plots=False).metrics
    g = six["clearance_guard"]
    assert g["bound_s"] > 0.1                              # it acted
    assert six["control_point_clearance_m"] > 0.0          # the plant's tray, not the guard's model
    assert six["paper_success"] and six["cup_on_tray"], six["failure_reason"]


def test_tray_wait_stop_rule():
    """simulation.wait_for_tray's rule: stop 1 s after the tray arrived, or once it stalled 2 s."""
    from pmaf_drake.runner import TrayWait

    goal = np.array([0.5, 0.0, 0.8])
    w = TrayWait(goal, radius=0.02)
    t, p = 0.0, goal + [0.4, 0.0, 0.0]
    stops = []
    while t < 10.0 and not stops:  # moving towards the goal at 0.1 m/s: never stalls
        p = np.maximum(p - [1e-4, 0.0, 0.0], goal)
        t += 1e-3
        why = w.update(t, p)
        if why:
            stops.append((t, why))
    assert stops and "at the goal" in stops[0][1]
    assert stops[0][0] == pytest.approx((0.4 - 0.02) / 0.1 + 1.0, abs=0.01)
    w = TrayWait(goal, radius=0.02)
    p = goal + [0.3, 0.0, 0.0]
    out = [w.update(k * 1e-3, p + [0.0, 0.001 * np.sin(k * 1e-3), 0.0]) for k in range(1, 2500)]
    first = next(i for i, why in enumerate(out) if why)
    assert "stopped short" in out[first] and (first + 1) * 1e-3 == pytest.approx(2.0, abs=0.01)


def test_wait_for_tray_lets_a_held_back_tray_finish(tmp_path):
    """dual_arm_static_1 with the clearance guard: the tray is held in front of the passage it
    cannot pass, so with wait_for_tray the run stops when it stalls, not 1 s after the plan."""
    sc = load_scenario(name="dual_arm_static_1",
                       text="{controller: {clearance_guard: true}, simulation: {wait_for_tray: true}}")
    m = run(sc, mode="full", output_dir=tmp_path, plots=False).metrics
    assert m["reached_goal"] and not m["tray_at_goal"] and m["collision"] is False
    # not the task: the tray is short, and that is the reason given first
    assert m["success"] is False and m["task_success"] is False and m["failures"][0] == m["failure_reason"]
    assert "short of the goal" in m["failure_reason"] or "passage" in m["failure_reason"]
    assert set(m["command_limits"]) == {"velocity", "acceleration", "jerk"}
    # it waited for the stall (2 s), not the default 1 s settle
    assert m["timing"]["sim_time_s"] == pytest.approx(m["time_to_goal_s"] + 2.0, abs=0.05)
