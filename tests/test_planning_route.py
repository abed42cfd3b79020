"""planner.route (an extension): the attractor's sub-goal runs a lookahead along the polyline
start -> way points -> goal, the progress only advances, and the plan is reached at the goal only."""
import numpy as np
import pytest
from paper_settings import paper_planner

from pmaf_drake.errors import ScenarioError
from pmaf_drake.planning.config import PlannerConfig
from pmaf_drake.planning.planner import (ROUTE_SPACING, STATUS_REACHED, initial_state, make_consts, planner_step,
                                         route_goal, route_samples)
from pmaf_drake.scenario import load_scenario

EMPTY = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, bool))


def _polyline_distance(p, vertices):
    """Distance from p to the polyline through ``vertices`` (segment by segment, by hand)."""
    best = np.inf
    for a, b in zip(vertices[:-1], vertices[1:]):
        t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
        best = min(best, float(np.linalg.norm(p - (a + t * (b - a)))))
    return best


def test_route_samples_lie_on_the_polyline_at_their_arc_length():
    R, s = route_samples([0, 0, 0], [[0.1, 0, 0], [0.1, 0, 0]], [0.1, 0.1, 0])   # a repeated point
    assert s[-1] == pytest.approx(0.2) and len(s) == 41
    np.testing.assert_allclose(np.diff(s), ROUTE_SPACING)
    np.testing.assert_allclose(R[0], [0, 0, 0])
    np.testing.assert_allclose(R[-1], [0.1, 0.1, 0])
    np.testing.assert_allclose(R[np.searchsorted(s, 0.15 - 1e-12)], [0.1, 0.05, 0], atol=1e-12)
    np.testing.assert_allclose(R[np.searchsorted(s, 0.05 - 1e-12)], [0.05, 0, 0], atol=1e-12)
    assert not R.flags.writeable and not s.flags.writeable        # shared by the state's clones


def test_route_goal_is_a_lookahead_beyond_the_progress_which_only_advances():
    cfg = paper_planner(kind="cf", route=[[0.1, 0.0, 0.0]], route_lookahead=0.05)
    consts = make_consts(cfg, [0.1, 0.1, 0.0], 0)
    s = initial_state(consts, [0.0, 0.0, 0.0])
    g, i = route_goal(consts, s)
    np.testing.assert_allclose(g, [0.05, 0, 0], atol=1e-12)
    assert i == 0
    g, i = route_goal(consts, s, np.array([0.1, 0.02, 0.001]))
    assert i == 20                                                  # searched only 2 x lookahead ahead
    g, i = route_goal(consts, s.replace(route_index=10), np.array([0.1, 0.02, 0.001]))
    np.testing.assert_allclose(g, [0.1, 0.07, 0], atol=1e-12)      # the closest sample is at arc 0.12
    assert i == 24
    s = s.replace(route_index=i)
    g, _ = route_goal(consts, s, np.array([0.0, 0.0, 0.0]))        # back at the start: no going back
    np.testing.assert_allclose(g, [0.1, 0.07, 0], atol=1e-12)
    g, _ = route_goal(consts, s.replace(route_index=35), np.array([0.1, 0.09, 0.0]))
    np.testing.assert_array_equal(g, consts.goal)                  # within the lookahead of the end
    no_route = make_consts(paper_planner(kind="cf"), [0.5, 0, 0.7], 0)
    s0 = initial_state(no_route, [0, 0, 0.7])
    assert s0.route is None and route_goal(no_route, s0)[0] is no_route.goal


def _run(cfg, start, goal, obstacles=EMPTY, n_o=0, steps=1500):
    consts = make_consts(cfg, goal, n_o)
    s = initial_state(consts, start)
    P = [s.p.copy()]
    reached_at = None
    for k in range(steps):
        s, out = planner_step(consts, s, obstacles)
        P.append(out.reference[:3].copy())
        if out.reached and reached_at is None:
            reached_at = k
            break
    return np.array(P), out, reached_at


def test_the_agent_follows_an_l_shaped_route_and_reaches_only_the_goal():
    start, corner, goal = np.array([-0.3, 0, 0.7]), np.array([0.0, 0, 0.7]), np.array([0.0, 0.3, 0.7])
    V = np.array([start, corner, goal])
    straight, out, _ = _run(paper_planner(kind="cf"), start, goal)
    assert out.reached
    assert max(_polyline_distance(p, V) for p in straight) > 0.1  # the diagonal, 0.21 m off at its middle
    P, out, k = _run(paper_planner(kind="cf", route=[corner.tolist()], route_lookahead=0.05), start, goal)
    assert out.reached and out.status == STATUS_REACHED
    assert max(_polyline_distance(p, V) for p in P) < 0.03         # it cuts the corner by less than the lookahead
    assert np.linalg.norm(P - corner, axis=1).min() < 0.03         # it passed the corner ...
    assert k * 0.01 > 0.6 / 0.2                                    # ... and took the 0.6 m at most at v_max


def test_cfp_passes_an_obstacle_on_the_side_the_route_says():
    """A sphere on the straight line: without a route CFP goes around it somehow; a route over the
    top or under it decides the side, and the control sphere stays clear either way."""
    start, goal = [-0.4, 0.0, 0.7], [0.4, 0.0, 0.7]
    C, R = np.array([[0.0, 0.0, 0.7]]), np.full((1, 3), 0.1)
    obs = (C, R, np.zeros((1, 3)), np.ones(1, bool))
    P, out, _ = _run(paper_planner(kind="cfp", n_agents=6, max_pred_steps=300), start, goal, obs, 1)
    assert out.reached and np.abs(P[:, 1]).max() > 0.15          # no route: round the side ...
    assert np.abs(P[:, 2] - 0.7).max() < 0.05                     # ... at the sphere's height
    for via, side in (([0.0, 0.0, 0.95], 1.0), ([0.0, 0.0, 0.45], -1.0)):
        cfg = paper_planner(kind="cfp", n_agents=6, max_pred_steps=300, route=[via])
        P, out, _ = _run(cfg, start, goal, obs, 1)
        assert out.reached
        beyond = (P[:, 2].max() - 0.7) if side > 0 else (0.7 - P[:, 2].min())
        assert beyond > 0.15                                       # over the top, or under it
        assert (np.linalg.norm(P - C[0], axis=1) - 0.1).min() > cfg.agent_radius


def test_route_validation_names_the_field():
    with pytest.raises(ScenarioError, match=r"planner.route\[1\].*\[x, y, z\]"):
        paper_planner(route=[[0, 0, 0.5], [0, 0]]).validate("planner")
    with pytest.raises(ScenarioError, match=r"planner.route_lookahead.*> 0"):
        paper_planner(route=[[0, 0, 0.5]], route_lookahead=0.0).validate("planner")
    with pytest.raises(ScenarioError, match=r"planner.route\[0\].*inside static obstacle 0"):
        load_scenario(name="dual_arm_static_2", text="{planner: {route: [[-0.25, 0.05, 0.7]]}}")
    # a moving obstacle is not there all the time: a route may cross where it starts
    load_scenario(name="dual_arm_dyn_1", text="{planner: {route: [%s]}}"
                  % load_scenario(name="dual_arm_dyn_1").obstacles[0].center)


# --- route_mode: waypoints (the plan is the way points, each held until the tray is there) ---

def test_waypoint_mode_holds_each_way_point_until_the_measured_tray_is_within_the_tolerance():
    cfg = paper_planner(kind="cfp", route=[[0.1, 0.0, 0.0], [0.1, 0.1, 0.0]], route_mode="waypoints",
                        route_tolerance=0.01)
    consts = make_consts(cfg, [0.2, 0.1, 0.0], 0)
    s = initial_state(consts, [0.0, 0.0, 0.0])
    costs0 = np.array(s.costs, copy=True)
    seq = []
    for measured in ([0.0, 0, 0], [0.05, 0, 0], [0.095, 0.0, 0.0], [0.1, 0.02, 0.0], [0.1, 0.095, 0.0],
                     [0.15, 0.1, 0.0]):
        s, out = planner_step(consts, s, EMPTY, measured=np.array(measured))
        seq.append((out.reference[:3].tolist(), s.route_index, bool(out.reached)))
    # 0.095 is 5 mm from the first way point (< 1 cm): the second one is planned the same cycle
    assert seq == [([0.1, 0, 0], 0, False), ([0.1, 0, 0], 0, False), ([0.1, 0.1, 0], 1, False),
                   ([0.1, 0.1, 0], 1, False), ([0.2, 0.1, 0], 2, True), ([0.2, 0.1, 0], 2, True)]
    np.testing.assert_array_equal(s.costs, costs0)                 # no prediction ran
    assert s.path_length == pytest.approx(0.1 + 0.1 + 0.1)
    np.testing.assert_array_equal(out.reference[3:], 0.0)


def test_waypoint_mode_never_skips_a_way_point_the_tray_has_not_reached():
    cfg = paper_planner(kind="cfp", route=[[0.1, 0.0, 0.0], [0.1, 0.1, 0.0]], route_mode="waypoints")
    consts = make_consts(cfg, [0.2, 0.1, 0.0], 0)
    s = initial_state(consts, [0.0, 0.0, 0.0])
    s, out = planner_step(consts, s, EMPTY, measured=np.array([0.1, 0.1, 0.0]))   # at the second, not the first
    assert s.route_index == 0 and out.reference[:3].tolist() == [0.1, 0.0, 0.0]


def test_waypoint_mode_is_refused_without_a_route_in_moving_scenes_and_for_an_unknown_mode():
    with pytest.raises(ScenarioError, match=r"planner.route_mode.*empty"):
        load_scenario("dual_arm_static_1", text="{planner: {route_mode: waypoints}}")
    with pytest.raises(ScenarioError, match=r"planner.route_mode.*pursuit, waypoints.*'exact'"):
        load_scenario("dual_arm_static_1", text="{planner: {route_mode: exact}}")
    with pytest.raises(ScenarioError, match=r"planner.route_tolerance"):
        load_scenario("dual_arm_static_1", text="{planner: {route: [[0, 0, 0.4]], route_mode: waypoints, "
                                                "route_tolerance: 0}}")
    with pytest.raises(ScenarioError, match=r"planner.route_mode.*static scenes.*\[0"):
        load_scenario("dual_arm_dyn_1", text="{planner: {route: [[0, 0, 0.4]], route_mode: waypoints}}")
