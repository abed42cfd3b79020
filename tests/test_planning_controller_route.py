"""The controller route search (tools/controller_route.py): a grid search whose every edge is the
scenario's own controller (kinematic loop) moving the tray one cell with the robot kept clear."""
import numpy as np
import pytest

from pmaf_drake.metrics import ellipsoid_surface_distance
from pmaf_drake.tools.controller_route import main, replay, route_overlay, search_route
from pmaf_drake.scenario import load_scenario, overlay_text, start_absolute_position

# one sphere on the straight line from the start to the goal: the tray must go over or under it
BLOCKED = "{obstacles: [{center: [-0.2, 0.0, 0.68], radii: [0.1, 0.1, 0.1]}]}"


@pytest.fixture(scope="module")
def blocked():
    sc = load_scenario("dual_arm_static_1", text=overlay_text("paper", BLOCKED))
    return sc, search_route(sc, cell=0.05, y_values=[0.0], z_range=(0.35, 1.0), margin=0.01)


def test_the_route_goes_round_the_obstacle_cell_by_cell_with_the_control_sphere_clear(blocked):
    sc, r = blocked
    assert r.found and r.edges > 0
    P = r.points
    np.testing.assert_allclose(P[0], start_absolute_position(sc))
    np.testing.assert_allclose(P[-1], sc.goal.position)
    steps = np.abs(np.diff(P[1:-1], axis=0))
    # face neighbours on the grid: one coordinate changes, by one cell
    assert np.all(np.sort(steps, axis=1)[:, :2] < 1e-9) and np.allclose(steps.max(axis=1), 0.05)
    d = ellipsoid_surface_distance(P, np.array([[-0.2, 0.0, 0.68]]), np.array([[0.1, 0.1, 0.1]]))
    assert d[1:-1].min() >= 0.05 - 1e-9                            # the paper's control sphere
    # the straight line would pass through the sphere: the route leaves it above or below
    near = np.abs(P[:, 0] + 0.2) < 0.06
    assert np.all((P[near, 2] > 0.68 + 0.15) | (P[near, 2] < 0.68 - 0.15))


def test_replay_measured_every_10_ms_keeps_the_robot_clear_and_arrives(blocked):
    sc, r = blocked
    rp = replay(sc, r.points)
    assert rp["arrived"] and rp["final_error_m"] < 0.005
    # the search checks every 50 ms; in 40 ms at the controller's speeds the robot moves < 2 mm
    assert rp["min_clearance_m"] >= 0.01 - 0.002
    assert rp["closest"][1] == "obstacle_0"


def test_nothing_found_within_the_edge_budget_and_bad_input_named():
    sc = load_scenario("dual_arm_static_1", text=overlay_text("paper", BLOCKED))
    r = search_route(sc, cell=0.05, y_values=[0.0], z_range=(0.35, 1.0), max_edges=3)
    assert not r.found and r.points is None and r.edges == 3 and r.closest > 0.3
    with pytest.raises(ValueError, match=r"goal.position.*within control_sphere \(0.7 m\)"):
        search_route(sc, cell=0.05, control_sphere=0.7)              # the goal is 0.6 m from the sphere
    with pytest.raises(ValueError, match=r"goal.position \[0.5, 0.0, 0.7\] lies outside the grid.*widen it"):
        search_route(sc, cell=0.05, y_values=[0.0], x_range=(-0.8, 0.3))
    with pytest.raises(ValueError, match=r"from the start.*a joint in the band"):
        search_route(sc, cell=0.05, y_values=[0.0], joint_band=0.9)     # every joint within 10 % of its middle
    with pytest.raises(ValueError, match=r"joint_band must be in \[0, 1\)"):
        search_route(sc, cell=0.05, joint_band=1.0)
    with pytest.raises(ValueError, match="cell must be > 0"):
        search_route(sc, cell=0.0)
    with pytest.raises(ValueError, match="clearance_guard"):
        search_route(load_scenario("dual_arm_static_1", text="{controller: {clearance_guard: true}}"), cell=0.05)
    with pytest.raises(ValueError, match=r"obstacles\[0\].*static scenes"):
        search_route(load_scenario("dual_arm_dyn_1", text=overlay_text("paper")), cell=0.05)


def test_the_overlay_loads_as_a_waypoint_route(blocked, tmp_path):
    sc, r = blocked
    text = route_overlay(sc.name, r.points, 0.01, 0.005)
    s2 = load_scenario("dual_arm_static_1", text=BLOCKED.rstrip("}") + ", " + text.splitlines()[-1][1:])
    assert s2.planner.route_mode == "waypoints" and s2.planner.route_tolerance == 0.005
    np.testing.assert_allclose(s2.planner.route, r.points[1:-1], atol=1e-5)


def test_command_line_replays_a_saved_route(blocked, tmp_path, capsys):
    sc, r = blocked
    import json

    f = tmp_path / "route.json"
    f.write_text(json.dumps({"points": r.points.tolist()}))
    out = tmp_path / "overlay.yaml"
    assert main(["--scenario_name", "dual_arm_static_1", "--options", "paper", "--scenario_text", BLOCKED, "--route", str(f),
                 "--save-route", str(out)]) == 0
    text = capsys.readouterr().out
    assert "replayed: arrives" in text and out.exists()
    assert main(["--scenario_name", "dual_arm_static_1", "--route", str(tmp_path / "missing.json")]) == 2
    assert main(["--scenario_name", "dual_arm_static_1", "--x-range", "[0.5, 0.1]"]) == 2
    assert "--x-range: high must exceed low" in capsys.readouterr().err


@pytest.mark.slow
def test_the_shipped_static_1_route_is_what_the_search_finds():
    """dual_arm_static_1_carry's route is the output of the command its file names (about 2 min)."""
    sc = load_scenario("dual_arm_static_1", text=overlay_text("paper", "{controller: {joint_limit_margin: 0.02}}"))
    r = search_route(sc, tolerance=0.01, per_cell=4, control_sphere=0.055)
    assert r.found
    np.testing.assert_allclose(r.points[1:-1], load_scenario("dual_arm_static_1_carry").planner.route, atol=6e-6)
