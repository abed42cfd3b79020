"""The whole-body carry check (tools/whole_body.py): its model against hand-worked geometry of the
model files, its inverse kinematics against the forward kinematics of another plant, its route
following against an obstacle placed on the route, and its refusals."""
import numpy as np
import pytest

from pmaf_drake import scene as S
from pmaf_drake.tools import whole_body as wb
from pmaf_drake.scenario import load_scenario, overlay_text, start_absolute_position

CUP_TOP = S.TRAY_THICKNESS / 2 + 0.004 + 0.086   # tray centre -> cup top: half the plate, the cup body's base, its length
CUP_RADIUS = 0.035                               # models/cup.sdf


def _scenario(obstacles):
    text = "{obstacles: [" + ", ".join(
        f"{{center: {list(map(float, c))}, radii: [{r}, {r}, {r}]}}" for c, r in obstacles) + "]}"
    return load_scenario(name="dual_arm_static_1", text=overlay_text("paper", text))  # the paper's controller


def test_model_starts_at_the_start_and_measures_the_cup():
    p0 = start_absolute_position(load_scenario(name="dual_arm_static_1"))
    gap, r = 0.04, 0.05
    model = wb.build_carry_model(_scenario([(p0 + [0.0, 0.0, CUP_TOP + gap + r], r)]))
    # The tray's centre at the start joints is the absolute position of our own kinematics.
    np.testing.assert_allclose(model.tray_position(model.q_start), p0, atol=1e-6)
    d, body, obstacle = model.closest(model.q_start)
    assert obstacle == "obstacle_0" and body == "cup/cup"
    assert d == pytest.approx(gap, abs=1e-6)


def test_solve_posture_holds_the_grasp_tilt_and_target():
    model = wb.build_carry_model(_scenario([]))
    target = model.tray_position(model.q_start) + [0.01, 0.01, -0.01]
    ok, q = wb.solve_posture(model, target, model.q_start, model.q_start, joint_step=0.3, margin=0.01)
    assert ok
    X_l, X_r = S.ee_poses_at(q[:7], q[7:])                     # another plant's forward kinematics
    X_l0, X_r0 = S.ee_poses_at(model.q_start[:7], model.q_start[7:])
    rel, rel0 = X_l.inverse() @ X_r, X_l0.inverse() @ X_r0
    np.testing.assert_allclose(rel.translation(), rel0.translation(), atol=wb.GRASP_TOLERANCE[0] + 1e-7)
    assert (rel0.rotation().inverse() @ rel.rotation()).ToAngleAxis().angle() <= 1.01 * wb.GRASP_TOLERANCE[1]   # SNOPT feasibility tolerance
    # The tray's centre is the hands' midpoint and its normal is the start normal carried by the left hand.
    np.testing.assert_allclose((X_l.translation() + X_r.translation()) / 2, target, atol=1e-4)
    R_l_tray = X_l0.rotation().inverse() @ S.tray_pose_between(X_l0, X_r0).rotation()
    normal = (X_l.rotation() @ R_l_tray).matrix()[:, 2]
    assert np.degrees(np.arccos(min(1.0, normal[2]))) <= wb.TILT_DEG + 1e-4
    # The long axis (left hand -> right hand, horizontal) within the yaw bound of its start direction.
    axis, axis0 = X_r.translation() - X_l.translation(), X_r0.translation() - X_l0.translation()
    axis[2] = axis0[2] = 0.0
    cos = axis @ axis0 / np.linalg.norm(axis) / np.linalg.norm(axis0)
    assert np.degrees(np.arccos(min(1.0, cos))) <= wb.YAW_DEG + 1e-3
    assert np.abs(q - model.q_start).max() <= 0.3 + 1e-6
    assert np.all(q >= model.lower - 1e-9) and np.all(q <= model.upper + 1e-9)


def test_follow_route_stops_where_the_cup_would_come_too_close():
    p0 = start_absolute_position(load_scenario(name="dual_arm_static_1"))
    ahead, r, margin = 0.25, 0.04, 0.01
    # A ball at the cup's mid-height, 25 cm ahead: the plate passes 2.2 cm under it, the cup cannot.
    model = wb.build_carry_model(_scenario([(p0 + [ahead, 0.0, 0.07], r)]))
    route = wb.densify([p0, p0 + [0.3, 0.0, 0.0]], 0.02)
    res = wb.follow_route(model, route, margin=margin)
    assert not res.complete
    assert res.reason.startswith("clearance") and "cup/cup" in res.reason and "obstacle_0" in res.reason
    assert res.min_clearance >= margin - 1e-4
    # Hand-worked: the cup keeps the margin while ahead - x - radius - r >= margin, i.e. x <= 0.165;
    # the 5 deg tilt lets its upper half lean back by at most 0.07 sin(5 deg) = 6 mm.
    x_stop = res.points[res.reached][0] - p0[0]
    limit = ahead - CUP_RADIUS - r - margin
    assert limit - 0.02 - 1e-6 <= x_stop <= limit + 0.07 * np.sin(np.radians(5)) + 1e-6


def test_follow_route_reaches_the_end_in_free_space():
    model = wb.build_carry_model(_scenario([]))
    p0 = model.tray_position(model.q_start)
    res = wb.follow_route(model, wb.densify([p0, p0 + [0.1, 0.0, 0.05]], 0.02))
    assert res.complete and res.reason == ""
    np.testing.assert_allclose(model.tray_position(res.postures[-1]), p0 + [0.1, 0.0, 0.05], atol=1e-5)
    assert np.abs(np.diff(res.postures, axis=0)).max() <= 0.3 + 1e-6


def test_densify():
    P = wb.densify([[0, 0, 0], [0.001, 0, 0], [0.1, 0, 0], [0.1, 0.05, 0]], 0.02)
    np.testing.assert_allclose(P[0], 0)
    np.testing.assert_allclose(P[-1], [0.1, 0.05, 0])
    steps = np.linalg.norm(np.diff(P, axis=0), axis=1)
    assert steps.max() <= 0.02 + 1e-12 and steps.min() > 0.01     # the 1 mm point was dropped
    with pytest.raises(ValueError, match="spacing"):
        wb.densify([[0, 0, 0], [1, 0, 0]], 0.0)
    with pytest.raises(ValueError, match="finite"):
        wb.densify([[0, 0, 0], [np.nan, 0, 0]])


def test_refusals():
    with pytest.raises(ValueError, match=r"obstacles\[0\]: moves"):
        wb.build_carry_model(load_scenario(name="dual_arm_dyn_1"))
    model = wb.build_carry_model(_scenario([]))
    with pytest.raises(ValueError, match="the route starts at"):
        wb.follow_route(model, [[0.0, 0.0, 0.5], [0.1, 0.0, 0.5]])
    with pytest.raises(ValueError, match="margin"):
        wb.follow_route(model, [model.tray_position(model.q_start)], margin=-0.01)


def test_cli_refuses_a_negative_margin(capsys):
    assert wb.main(["--scenario_name", "dual_arm_static_1", "--margin", "-1"]) == 2
    assert "--margin must be >= 0" in capsys.readouterr().err


def test_cli_waypoints(capsys, tmp_path):
    assert wb.main(["--scenario_name", "dual_arm_static_1", "--waypoints", "[[1, 2]]"]) == 2
    assert "--waypoints: expected a list of [x, y, z] points" in capsys.readouterr().err
    # A route in free space (the scene's obstacles moved far away) that ends at the goal.
    text = "{obstacles: [{center: [0, 0, 3], radii: [0.1, 0.1, 0.1]}], goal: {position: [-0.7, 0.0, 0.6]}}"
    route_file = tmp_path / "route.yaml"
    assert wb.main(["--scenario_name", "dual_arm_static_1", "--scenario_text", text,
                    "--waypoints", "[[-0.74, 0.0, 0.61]]", "--save-route", str(route_file),
                    "--save", str(tmp_path / "carry.json")]) == 0
    out = capsys.readouterr().out
    assert "from the start joints: reaches the goal" in out and "a contact-free carry along the route was found" in out
    # --save-route: the carry's points after the start, as an overlay that run_scenario.py reads
    sc = load_scenario(name="dual_arm_static_1", text=text)
    routed = load_scenario(name="dual_arm_static_1", text=route_file.read_text())
    P = np.vstack([start_absolute_position(sc), routed.planner.route])
    np.testing.assert_allclose(P[0], start_absolute_position(sc), atol=1e-9)
    np.testing.assert_allclose(P[-1], sc.goal.position, atol=1e-5)
    assert len(P) == 1 + int(np.ceil(np.linalg.norm(np.subtract([-0.74, 0.0, 0.61], P[0])) / 0.02)) + int(
        np.ceil(np.linalg.norm(np.subtract(sc.goal.position, [-0.74, 0.0, 0.61])) / 0.02))
    # --carry checks a saved carry instead of searching: its postures hold its points
    assert wb.main(["--scenario_name", "dual_arm_static_1", "--scenario_text", text,
                    "--carry", str(tmp_path / "carry.json")]) == 0
    out = capsys.readouterr().out
    assert f"{len(P) - 1} steps, its postures hold the tray points within 0.0" in out and "route of" not in out
    import json

    bad = json.loads((tmp_path / "carry.json").read_text())
    bad["postures"] = bad["postures"][:-1]
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    assert wb.main(["--scenario_name", "dual_arm_static_1", "--carry", str(tmp_path / "bad.json")]) == 2
    assert "postures of 14 joints" in capsys.readouterr().err
    assert wb.main(["--scenario_name", "dual_arm_static_1", "--carry", str(tmp_path / "carry.json"),
                    "--explore", "10"]) == 2
    assert "--carry checks a saved carry" in capsys.readouterr().err


def test_follow_route_stops_at_the_arms_reach():
    model = wb.build_carry_model(_scenario([]))
    p0 = model.tray_position(model.q_start)
    # (From the start itself the tray cannot rise: it sits at the top of the reach there.)
    res = wb.follow_route(model, wb.densify([p0, p0 + [0.3, 0.0, 0.0], p0 + [0.3, 0.0, 1.0]], 0.02))
    assert not res.complete
    assert res.reason.startswith(("no posture found there even touching", "the joints' ranges"))
    # Hand-worked bound: a hand 0.57 m beside its shoulder (z 0.403) reaches at most
    # 0.316 + 0.384 + 0.088 + 0.107 + 0.1034 + the links' offsets (< 1.08 m) from it.
    z_stop = res.points[res.reached][2]
    assert res.reached > 15 and p0[2] < z_stop < 0.403 + np.sqrt(1.08 ** 2 - 0.57 ** 2)


def test_explore_goes_around_an_obstacle():
    # A ball on the straight line 20 cm ahead; the goal 35 cm ahead. The tree must leave the line.
    p0 = start_absolute_position(load_scenario(name="dual_arm_static_1"))
    ball = p0 + [0.2, 0.0, 0.05]
    goal = p0 + [0.35, 0.0, -0.05]
    model = wb.build_carry_model(_scenario([(ball, 0.06)]))
    straight = wb.follow_route(model, wb.densify([p0, goal], 0.02))
    assert not straight.complete and straight.reason.startswith("clearance")
    box = (p0 + [-0.05, -0.15, -0.25], p0 + [0.45, 0.15, 0.05])
    res = wb.explore(model, goal, box, attempts=600, seed=1, goal_tolerance=0.02)
    assert res.found
    P, Q = res.path()
    assert np.linalg.norm(P[0] - p0) < 1e-6 and np.linalg.norm(P[-1] - goal) <= 0.02
    assert np.all(np.linalg.norm(np.diff(P, axis=0), axis=1) <= 0.02 + 1e-9)
    assert np.abs(np.diff(Q, axis=0)).max() <= 0.3 + 1e-6
    for q, p in zip(Q, P):                               # every node's posture holds its point, clear
        np.testing.assert_allclose(model.tray_position(q), p, atol=1e-4)
        assert model.closest(q)[0] >= 0.01 - 1e-4


def test_follow_with_controller_on_a_free_line():
    # The controller along a 10 cm line in free space (forward and 5 cm down): it tracks it and ends at
    # its end. A ball 30 cm above the cup at the end is nearest at the start, where the cup's top rim
    # is 0.1 - 0.035 m behind and 0.3 m below its centre (hand-worked).
    p0 = start_absolute_position(load_scenario(name="dual_arm_static_1"))
    end = p0 + [0.1, 0.0, -0.05]
    sc = _scenario([(end + [0.0, 0.0, CUP_TOP + 0.3 + 0.05], 0.05)])
    model = wb.build_carry_model(sc)
    f = wb.follow_with_controller(model, sc, [p0, end], speed=0.1, settle_s=1.0)
    assert f["tracking_error_mm"]["max"] < 20.0 and f["final_error_mm"] < 2.0
    assert f["closest"] == ("cup/cup", "obstacle_0")
    assert f["min_clearance_m"] == pytest.approx(np.hypot(0.1 - CUP_RADIUS, 0.3) - 0.05, abs=0.003)
    np.testing.assert_allclose(f["closest_at"], p0, atol=0.005)


def test_follow_with_controller_and_the_clearance_guard():
    # A ball 2 mm above the cup's rim at the end of the same line: the controller alone passes the
    # rim into it (the tray's tilt lifts the rim: -1.9 cm); with the scenario's clearance guard the
    # cup keeps its 1 cm (the kinematic loop runs the guard as the controller system does).
    p0 = start_absolute_position(load_scenario(name="dual_arm_static_1"))
    end = p0 + [0.1, 0.0, -0.05]
    ball = (end + [0.0, 0.0, CUP_TOP + 0.002 + 0.05], 0.05)
    sc = _scenario([ball])
    model = wb.build_carry_model(sc)
    alone = wb.follow_with_controller(model, sc, [p0, end], speed=0.1, settle_s=1.0)
    assert alone["min_clearance_m"] < 0.005
    guarded = load_scenario(name="dual_arm_static_1", text="{controller: {clearance_guard: true}, obstacles: "
                            f"[{{center: {list(map(float, ball[0]))}, radii: [0.05, 0.05, 0.05]}}]}}")
    f = wb.follow_with_controller(model, guarded, [p0, end], speed=0.1, settle_s=1.0)
    assert f["min_clearance_m"] > 0.009 and f["closest"] == ("cup/cup", "obstacle_0")
    assert f["final_error_mm"] < 15.0                     # held off the end by about the 8 mm it lacks


def test_tilt_and_yaw_bounds_of_the_model():
    with pytest.raises(ValueError, match="tilt_deg"):
        wb.build_carry_model(_scenario([]), tilt_deg=-1.0)
    model = wb.build_carry_model(_scenario([]), yaw_deg=0.5, tilt_deg=1.0)
    target = model.tray_position(model.q_start) + [0.01, 0.01, -0.01]
    ok, q = wb.solve_posture(model, target, model.q_start, model.q_start)
    assert ok
    X_l, X_r = S.ee_poses_at(q[:7], q[7:])
    X_l0, X_r0 = S.ee_poses_at(model.q_start[:7], model.q_start[7:])
    R_l_tray = X_l0.rotation().inverse() @ S.tray_pose_between(X_l0, X_r0).rotation()
    R = (X_l.rotation() @ R_l_tray).matrix()
    assert np.degrees(np.arccos(min(1.0, R[2, 2]))) <= 1.0 + 1e-3
    x0 = S.tray_pose_between(X_l0, X_r0).rotation().matrix()[:, 0]
    assert np.degrees(np.arccos(min(1.0, R[:, 0] @ x0))) <= 0.5 + 1e-3


def _yaw_deg(model, q) -> float:
    """The tray's long axis against its start direction, from our kinematics (not the model's)."""
    X_l, X_r = S.ee_poses_at(q[:7], q[7:])
    X_l0, X_r0 = S.ee_poses_at(model.q_start[:7], model.q_start[7:])
    R_l_tray = X_l0.rotation().inverse() @ S.tray_pose_between(X_l0, X_r0).rotation()
    x = (X_l.rotation() @ R_l_tray).matrix()[:, 0]
    x0 = S.tray_pose_between(X_l0, X_r0).rotation().matrix()[:, 0]
    return float(np.degrees(np.arccos(min(1.0, x @ x0))))


def test_the_yaw_bound_binds_where_the_free_solution_turns_the_tray():
    # From a perturbed initial guess (and nearest it) the free solution turns the tray by about 3°;
    # with the 0.5° bound the same problem keeps it within 0.5°: the bound is what holds it.
    free = wb.build_carry_model(_scenario([]), yaw_deg=None, tilt_deg=1.0)
    tight = wb.build_carry_model(_scenario([]), yaw_deg=0.5, tilt_deg=1.0)
    guess = free.q_start + np.random.default_rng(0).normal(0.0, 0.15, 14)
    target = free.tray_position(free.q_start) + [0.01, 0.01, -0.01]
    ok, q = wb.solve_posture(free, target, guess, None, None)
    assert ok and _yaw_deg(free, q) > 1.5
    ok, q = wb.solve_posture(tight, target, guess, None, None)
    assert ok and _yaw_deg(tight, q) <= 0.5 + 1e-3
    np.testing.assert_allclose(tight.tray_position(q), target, atol=1e-4)


def test_explore_self_motion_changes_the_posture_with_the_tray_held():
    # With self-motion attempts the tree gains nodes at their parent's point with another posture:
    # each holds that point (forward kinematics), keeps the clearance and moves no joint more than
    # the joint step; the tree still reaches a goal 6 cm ahead.
    p0 = start_absolute_position(load_scenario(name="dual_arm_static_1"))
    model = wb.build_carry_model(_scenario([(p0 + [0.0, 0.0, 0.5], 0.05)]))
    box = (p0 + [-0.05, -0.1, -0.1], p0 + [0.1, 0.1, 0.05])
    res = wb.explore(model, p0 + [0.06, 0.0, 0.0], box, attempts=60, seed=2, self_motion=0.5)
    moved = [i for i in range(1, len(res.points))
             if np.linalg.norm(res.points[i] - res.points[res.parent[i]]) < 1e-12]
    assert moved                                                 # some nodes are self-motion
    for i in moved:
        q, q_parent = res.postures[i], res.postures[res.parent[i]]
        assert 0.05 < np.abs(q - q_parent).max() <= 0.3 + 1e-6
        np.testing.assert_allclose(model.tray_position(q), res.points[i], atol=1e-4)
        assert model.closest(q)[0] >= 0.01 - 1e-4
    assert res.found
    with pytest.raises(ValueError, match="self_motion"):
        wb.explore(model, p0, box, attempts=1, self_motion=1.0)
