"""Scenario loading and validation: every bad input names its field."""
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pmaf_drake.errors import ScenarioError
from pmaf_drake import scenario as scenario_module
from pmaf_drake.scenario import (DEFAULT_SCENARIO, load_scenario, overlay_text, scenario_to_yaml, shipped_options,
                                 shipped_scenarios, start_absolute_position)

REPO = Path(__file__).resolve().parents[1]
PAPER_SCENES = ["dual_arm_static_1", "dual_arm_static_2", "dual_arm_trap",
                "dual_arm_dyn_1", "dual_arm_dyn_2", "dual_arm_dyn_3"]


def test_paper_scenes_are_shipped_and_valid():
    names = shipped_scenarios()
    for n in PAPER_SCENES:
        assert n in names
        s = load_scenario(name=n)
        assert s.name == n
    assert DEFAULT_SCENARIO == "dual_arm_pick_and_place"


def test_static1_matches_the_reference_facts():
    s = load_scenario(name="dual_arm_static_1")
    centers = sorted(tuple(o.center) for o in s.obstacles)
    expected = sorted((x, y, z) for x, z in ((0.125, 1.0), (0.125, 0.7), (-0.35, 0.6))
                      for y in (0.0, 0.125, -0.125))
    assert centers == expected
    assert all(o.radii == [0.1, 0.1, 0.1] for o in s.obstacles)
    assert s.goal.position == [0.5, 0.0, 0.7]


def test_start_absolute_position_is_the_papers():
    s = load_scenario()
    np.testing.assert_allclose(start_absolute_position(s), [-0.7570, 0.0063, 0.6185], atol=1e-3)


def test_text_overrides_merge():
    s = load_scenario(name="dual_arm_dyn_1", text="{planner: {kind: apf}, duration: 12.5}")
    assert s.planner.kind == "apf"
    assert s.duration == 12.5
    assert len(s.obstacles) == 3  # untouched


def test_round_trip_through_yaml(tmp_path):
    s = load_scenario(name="dual_arm_trap")
    f = tmp_path / "s.yaml"
    f.write_text(scenario_to_yaml(s))
    s2 = load_scenario(file=f)
    assert s2 == s


@pytest.mark.parametrize("text, field, words", [
    ("{obstacles: [{centr: [0, 0, 1]}]}", "obstacles[0].centr", "unknown key"),
    ("{planet: {kind: cfp}}", "planet", "unknown key"),
    ("{duration: fast}", "duration", "number"),
    ("{duration: .nan}", "duration", "finite"),
    ("{goal: {position: [0.5, .inf, 0.7]}}", "goal.position[1]", "finite"),
    ("{goal: {position: [0.5, 0.7]}}", "goal.position", "3 numbers"),
    ("{obstacles: [{center: [0, 0, 1], radii: [0.1, 0.0, 0.1]}]}", "obstacles[0].radii", "> 0"),
    ("{obstacles: [{center: [0.5, 0.0, 0.75], radii: [0.1, 0.1, 0.1]}]}", "goal.position", "inside obstacle"),
    ("{obstacles: [{center: [-0.75, 0.0, 0.62], radii: [0.1, 0.1, 0.1]}]}", "obstacles[0].center", "start"),
    ("{goal: {position: [2.5, 0.0, 0.7]}}", "goal.position", "reach"),
    ("{robot: {q_left: [0, 0, 0, 0, 0, 0, 0]}}", "robot.q_left[3]", "range"),
    ("{duration: -1}", "duration", "> 0"),
    ("{simulation: {cup_contact: spheres}}", "simulation.cup_contact", "feet or hydroelastic"),
    ("{simulation: {contact_model: soft}}", "simulation.contact_model", "point"),
])
def test_bad_input_names_the_field(text, field, words):
    with pytest.raises(ScenarioError) as e:
        load_scenario(name="dual_arm_static_1", text=text)
    assert e.value.field == field, str(e.value)
    assert words in str(e.value)


def test_goal_and_obstacles_are_required(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("name: x\nobstacles: []\n")
    with pytest.raises(ScenarioError, match="goal"):
        load_scenario(file=f)
    f.write_text("name: x\ngoal: {position: [0.5, 0, 0.7]}\n")
    with pytest.raises(ScenarioError, match="obstacles"):
        load_scenario(file=f)


def test_malformed_yaml_is_reported(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("goal: {position: [0.5, 0, 0.7]\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(file=f)


def test_unknown_scenario_name():
    with pytest.raises(ScenarioError, match="no shipped scenario"):
        load_scenario(name="nope")


def test_cli_bad_input_exits_2_without_traceback():
    r = subprocess.run([sys.executable, str(REPO / "run_scenario.py"), "--no-meshcat",
                        "--scenario_text", "{obstacles: [{center: [0, 0, 1], radii: [-1, 1, 1]}]}"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "obstacles[0].radii" in r.stderr
    assert "Traceback" not in r.stderr


# --- named option sets (--options) ------------------------------------------------------------------

FIVE = ("{planner: {reach_penalty: 1000, w_reach: 100, obstacle_lead_time: 0.15, gate: approaching}, "
        "controller: {tray_acceleration_cap: 3.0, joint_limit_margin: 0.02}}")
FIVE_SETS = "reach_aware,obstacle_lead,approaching_gate,tray_acceleration_cap,narrow_joint_band"
CONCERNS = {  # each option set: the one concern it changes, as docs/running.md gives it
    "reach_aware": "{planner: {reach_penalty: 1000, w_reach: 100}}",
    "obstacle_lead": "{planner: {obstacle_lead_time: 0.15}}",
    "approaching_gate": "{planner: {gate: approaching}}",
    "tray_acceleration_cap": "{controller: {tray_acceleration_cap: 3.0}}",
    "narrow_joint_band": "{controller: {joint_limit_margin: 0.02}}",
    "control_sphere_guard": "{controller: {clearance_guard: true, clearance_shapes: control_sphere}}",
    "whole_body_guard": "{controller: {clearance_guard: true}}",
}


def test_each_option_set_is_its_one_concern():
    """Each set is its one concern: on the paper's settings it sets exactly its fields, and it
    changes something there (the shipped defaults already include most of them)."""
    paper = load_scenario(text=overlay_text("paper"))
    for name, text in CONCERNS.items():
        s = load_scenario(text=overlay_text(f"paper,{name}"))
        assert s == load_scenario(text=overlay_text("paper", text)), name
        assert s != paper, f"{name} changes nothing on the paper's settings"


def test_composites_are_their_parts():
    # docs/benchmark.md's full-mode rows were run with these --scenario_text values
    for name in PAPER_SCENES:
        assert load_scenario(name=name, text=overlay_text(FIVE_SETS)) == load_scenario(name=name, text=FIVE)
        six = FIVE.replace("joint_limit_margin: 0.02", "joint_limit_margin: 0.02, clearance_guard: true, "
                           "clearance_shapes: control_sphere")
        assert load_scenario(name=name, text=overlay_text("best_paper_criterion")) == load_scenario(name=name,
                                                                                                    text=six)
        assert load_scenario(name=name, text=overlay_text("nothing_touches")) == load_scenario(
            name=name, text=overlay_text(FIVE_SETS + ",whole_body_guard"))


def test_paper_takes_every_other_set_back():
    """Merged after any set, `paper` restores the paper's value of every field that set changed (so
    it names every field the other sets touch); tests/test_paper_option_set.py pins the values."""
    for scene in PAPER_SCENES:
        paper = load_scenario(name=scene, text=overlay_text("paper"))
        for name in shipped_options():
            assert load_scenario(name=scene, text=overlay_text(f"{name},paper")) == paper, (scene, name)


def test_option_sets_merge_in_order_and_scenario_text_wins():
    s = load_scenario(text=overlay_text("narrow_joint_band,best_paper_criterion,whole_body_guard",
                                        "{controller: {tray_acceleration_cap: 1.5}}"))
    assert s.controller.joint_limit_margin == 0.02
    assert s.controller.clearance_shapes == "all"           # whole_body_guard after control_sphere_guard
    assert s.controller.tray_acceleration_cap == 1.5        # --scenario_text last
    assert s.planner.gate == "approaching"
    assert overlay_text(None, None) is None and overlay_text("", "{duration: 3}") == "{duration: 3}"
    for name in shipped_options():                          # every set is valid on every shipped scene
        for scene in shipped_scenarios():
            load_scenario(name=scene, text=overlay_text(name))


def test_every_scene_and_option_set_has_a_one_line_description():
    from pmaf_drake.scenario import option_description, scenario_description, shipped_listing

    for name in shipped_options():
        text = option_description(name)
        assert text and "\n" not in text, name
        source = (scenario_module.OPTIONS_DIR / f"{name}.yaml").read_text()
        assert not re.search(r"\d+ ?/ ?\d+ ?/ ?\d+|\d+ ?% success", source), f"{name}: no success rates"
    for name in shipped_scenarios():
        assert scenario_description(name), name
    lines = shipped_listing().splitlines()
    assert len(lines) == 2 + len(shipped_options()) + len(shipped_scenarios())


def test_bad_option_sets_name_the_problem(tmp_path, monkeypatch):
    with pytest.raises(ScenarioError, match=r"--options.*no shipped option set 'nope'.*reach_aware"):
        overlay_text("reach_aware,nope")
    with pytest.raises(ScenarioError, match="no shipped option set '../dual_arm_dyn_1'"):
        overlay_text("../dual_arm_dyn_1")                   # a name, not a path
    with pytest.raises(ScenarioError, match="--scenario_text"):
        overlay_text("reach_aware", "{planner: [")
    monkeypatch.setattr(scenario_module, "OPTIONS_DIR", tmp_path)
    (tmp_path / "typo.yaml").write_text("planner: {reach_penalty: lots}\n")
    with pytest.raises(ScenarioError, match="planner.reach_penalty"):
        overlay_text("typo")
    (tmp_path / "loop.yaml").write_text("include: [loop2]\n")
    (tmp_path / "loop2.yaml").write_text("include: [loop]\n")
    with pytest.raises(ScenarioError, match="includes itself"):
        overlay_text("loop")
    (tmp_path / "badinc.yaml").write_text("include: reach_aware\n")
    with pytest.raises(ScenarioError, match="include must be a list"):
        overlay_text("badinc")


def test_cli_options(tmp_path):
    r = subprocess.run([sys.executable, str(REPO / "run_scenario.py"), "--no-meshcat", "--options", "nope"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "no shipped option set 'nope'" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run([sys.executable, str(REPO / "run_scenario.py"), "--list"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0 and "best_paper_criterion" in r.stdout and "dual_arm_dyn_1" in r.stdout
    r = subprocess.run([sys.executable, "-m", "pmaf_drake.benchmark", "run", "--options", "nope", "--out",
                        str(tmp_path)], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "no shipped option set 'nope'" in r.stderr


def test_static_2_carry_is_static_2_with_its_route_and_the_guard():
    """The shipped dual_arm_static_2_carry differs from dual_arm_static_2 only in its name, its
    description, planner.route (+ its lookahead) and the clearance guard (+ its tray-velocity reset);
    its route starts at the
    start tray position and ends at the goal in steps no longer than the carry check's 2 cm."""
    import dataclasses

    base, carry = load_scenario(name="dual_arm_static_2"), load_scenario(name="dual_arm_static_2_carry")
    assert carry.controller.clearance_guard and carry.controller.guard_resets_tray_velocity  # (the guard is a default too)
    route = np.asarray(carry.planner.route)
    assert len(route) > 50 and not base.planner.route
    same = dataclasses.replace(carry, name=base.name, description=base.description,
                               planner=dataclasses.replace(carry.planner, route=[], route_lookahead=base.planner.route_lookahead),
                               controller=dataclasses.replace(carry.controller,
                                                              clearance_guard=base.controller.clearance_guard,
                                                              guard_resets_tray_velocity=False))
    assert dataclasses.asdict(same) == dataclasses.asdict(base)
    P = np.vstack([start_absolute_position(carry), route])
    assert np.linalg.norm(np.diff(P, axis=0), axis=1).max() <= 0.0201
    assert np.linalg.norm(route[-1] - carry.goal.position) <= carry.goal.tolerance + 0.01


def test_static_1_carry_is_static_1_with_its_controller_route():
    """The shipped dual_arm_static_1_carry differs from dual_arm_static_1 only in its name, its
    description, its duration, the narrower joint-limit band (0.02) and planner.route followed way
    point by way point; the route starts
    one grid cell from the start tray position, moves cell by cell (one coordinate at a time: 2.5 cm
    in x and z, 5 cm in y, the search's grid) and ends at the goal, its points 5.5 cm or more from every sphere."""
    import dataclasses

    from pmaf_drake.metrics import ellipsoid_surface_distance

    base, carry = load_scenario(name="dual_arm_static_1"), load_scenario(name="dual_arm_static_1_carry")
    assert carry.planner.route_mode == "waypoints" and base.planner.route_mode == "pursuit"
    route = np.asarray(carry.planner.route)
    assert carry.controller.joint_limit_margin == 0.02  # (the shipped default too)
    same = dataclasses.replace(carry, name=base.name, description=base.description, duration=base.duration,
                               planner=dataclasses.replace(carry.planner, route=[], route_mode="pursuit",
                                                           route_tolerance=base.planner.route_tolerance),
                               controller=dataclasses.replace(carry.controller,
                                                              joint_limit_margin=base.controller.joint_limit_margin))
    assert dataclasses.asdict(same) == dataclasses.asdict(base)
    assert np.linalg.norm(route[0] - start_absolute_position(carry)) < 0.025
    steps = np.abs(np.diff(route, axis=0))
    assert np.all(np.sort(steps, axis=1)[:, :2] < 1e-9)
    axis = np.argmax(steps, axis=1)
    np.testing.assert_allclose(steps.max(axis=1), np.where(axis == 1, 0.05, 0.025))   # the grid: y every 5 cm
    np.testing.assert_allclose(route[-1], carry.goal.position)
    C = np.array([o.center for o in carry.obstacles]); R = np.array([o.radii for o in carry.obstacles])
    assert ellipsoid_surface_distance(route, C, R).min() >= 0.055 - 1e-9


def test_the_warm_up_runs_name_shipped_option_sets():
    from pmaf_drake.warm import WARM_RUNS

    for _, text, options in WARM_RUNS:
        load_scenario(text=overlay_text(options, text))


def test_trap_cameras_is_the_trap_seen_by_its_camera_set():
    """dual_arm_trap_cameras differs from dual_arm_trap only in its name, its description and its
    perception block (three cameras, a marker per camera on every sphere)."""
    import dataclasses

    base, cams = load_scenario(name="dual_arm_trap"), load_scenario(name="dual_arm_trap_cameras")
    assert cams.perception.source == "camera" and cams.perception.marker_faces == "each_camera"
    same = dataclasses.replace(cams, name=base.name, description=base.description, perception=base.perception)
    assert dataclasses.asdict(same) == dataclasses.asdict(base)
