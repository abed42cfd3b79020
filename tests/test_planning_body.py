"""The planner's carried body (planner.body: carried): closest body points, kernel vs numpy, the
planner keeping every box clear, and the boxes measured from the models."""

import numpy as np
import pytest
from paper_settings import paper_planner

from pmaf_drake.errors import ScenarioError
from pmaf_drake.planning import heuristics as H
from pmaf_drake.planning.agents import AgentGroup, FieldParams, Obstacles, body_points, obstacle_geometry, rollout
from pmaf_drake.planning.config import PlannerConfig
from pmaf_drake.planning.planner import agent_body, initial_state, make_consts, planner_step

BOXES = np.array([[-0.13, -0.18, -0.01, 0.13, 0.18, 0.01],     # a tray
                  [-0.035, -0.035, 0.01, 0.035, 0.035, 0.1]])   # a cup on it


def _fp(boxes, backend="numpy", **kw):
    base = dict(k_attr=4.0, k_damp=4.0, k_repel=0.08, r_d=0.35, a_max=13.0, mass=1.0, dt=0.01, approach_dist=0.25,
                start_gate=True, v_min_factor=0.9, goal_vicinity=0.15, force_law="code", closeness="code",
                goal_switch="paper", sc_centers=np.zeros((0, 3)), sc_radii=np.zeros(0), backend=backend,
                body_boxes=boxes)
    base.update(kw)
    return FieldParams(**base)


def _box_sphere_distance_brute(p, box, c, r, n=41):
    """Distance between a box (sampled densely on its surface and inside) and a sphere."""
    g = [np.linspace(p[i] + box[i], p[i] + box[i + 3], n) for i in range(3)]
    X = np.stack(np.meshgrid(*g, indexing="ij"), -1).reshape(-1, 3)
    return float(np.min(np.linalg.norm(X - c, axis=1)) - r)


def test_body_point_is_the_closest_point_of_the_union_of_boxes():
    rng = np.random.default_rng(0)
    p = np.array([0.1, -0.2, 0.7])
    for _ in range(20):
        c = p + rng.uniform(-0.5, 0.5, 3)
        q = body_points(p[None], c[None, None], BOXES)[0, 0]
        d = np.linalg.norm(c - q)
        brute = min(_box_sphere_distance_brute(p, b, c, 0.0, n=21) for b in BOXES)
        assert d == pytest.approx(max(brute, 0.0), abs=0.02)       # grid spacing 13 mm / 2
        assert d <= brute + 1e-12                                   # exact closest point is never farther
        assert any(np.all(q >= p + b[:3] - 1e-12) and np.all(q <= p + b[3:] + 1e-12) for b in BOXES)


def test_sphere_over_the_cup_is_seen_by_the_body_not_by_the_point():
    p = np.array([0.0, 0.0, 0.7])
    obs = Obstacles(np.array([[0.0, 0.0, 0.95]]), np.full((1, 3), 0.1), np.zeros((1, 3)), True)
    _, surf_point, _ = obstacle_geometry(p[None], obs, np.zeros((0, 6)))
    rel, surf_body, n = obstacle_geometry(p[None], obs, BOXES)
    assert surf_point[0, 0] == pytest.approx(0.15)
    assert surf_body[0, 0] == pytest.approx(0.95 - 0.1 - (0.7 + 0.1))      # cup top at 0.8
    np.testing.assert_allclose(n[0, 0], [0, 0, 1], atol=1e-12)


def test_ellipsoid_distance_of_the_body_by_alternating_projections():
    p = np.array([0.0, 0.0, 0.7])
    C = np.array([[0.3, 0.1, 0.75]])
    R = np.array([[0.08, 0.12, 0.05]])
    obs = Obstacles(C, R, np.zeros((1, 3)), False)
    _, surf, _ = obstacle_geometry(p[None], obs, BOXES)
    # brute force: points on the ellipsoid surface against the tray box
    u, v = np.meshgrid(np.linspace(0, np.pi, 200), np.linspace(0, 2 * np.pi, 400), indexing="ij")
    E = C[0] + R[0] * np.stack([np.sin(u) * np.cos(v), np.sin(u) * np.sin(v), np.cos(u)], -1).reshape(-1, 3)
    lo, hi = p + BOXES[:, :3], p + BOXES[:, 3:]
    d = min(np.min(np.linalg.norm(E - np.clip(E, lo[k], hi[k]), axis=1)) for k in range(2))
    assert surf[0, 0] == pytest.approx(d, abs=1e-3)


@pytest.mark.parametrize("ellipsoids", [False, True])
def test_numba_kernel_matches_numpy_with_a_body(ellipsoids):
    rng = np.random.default_rng(5)
    C = np.array([[-0.3, 0.0, 0.95], [0.1, 0.05, 0.6], [0.2, -0.3, 0.85]])
    R = np.array([[0.1, 0.1, 0.1], [0.12, 0.08, 0.1], [0.1, 0.1, 0.15]]) if ellipsoids else np.full((3, 3), 0.1)
    W = np.array([[0.0, 0.0, -0.02], [0.0, 0.0, 0.0], [-0.03, 0.0, 0.0]])
    obs = Obstacles(C, R, W, not ellipsoids)
    kinds = [H.GOAL_VECTOR, H.PATH_LENGTH, H.OBSTACLE_DISTANCE, H.PATH_LENGTH_OBSTACLE, H.VELOCITY, H.RANDOM]
    A = len(kinds)
    group = AgentGroup(np.array(kinds), np.full(A, 0.015), np.full(A, 0.2), np.full(A, 0.02),
                       H.random_vectors(np.random.default_rng(1), A, 3))
    goal = np.array([0.5, 0.0, 0.7])
    p0 = np.array([-0.75, 0.006, 0.62])
    P = np.tile(p0, (A, 1)) + rng.normal(scale=1e-3, size=(A, 3))
    V = np.tile([0.05, 0, 0.0], (A, 1))
    out = {}
    for be in ("numpy", "numba"):
        out[be] = rollout(P, V, np.zeros((A, 3), bool), np.tile([0, 0, 1.0], (A, 3, 1)), obs, group, group.rnd,
                          _fp(BOXES, be), goal, p0, 300, 0.1)
    a, b = out["numpy"], out["numba"]
    np.testing.assert_array_equal(a.lengths, b.lengths)
    np.testing.assert_allclose(a.paths, b.paths, atol=1e-9)
    np.testing.assert_allclose(a.clear_min, b.clear_min, atol=1e-9)
    np.testing.assert_array_equal(a.known, b.known)
    # the body changes the motion: the point agent's rollout differs
    c = rollout(P, V, np.zeros((A, 3), bool), np.tile([0, 0, 1.0], (A, 3, 1)), obs, group, group.rnd,
                _fp(np.zeros((0, 6)), "numpy"), goal, p0, 300, 0.1)
    assert np.max(np.abs(c.paths[:50] - a.paths[:50])) > 1e-3


def test_carried_planner_keeps_the_cup_clear_where_the_point_planner_passes_under():
    """Two spheres leave a 14 cm gap on the straight line: the point agent (10 cm sphere) goes through
    and the tray with the cup (11 cm tall) would be hit; the carried body goes around, every box clear."""
    goal = np.array([0.5, 0.0, 0.7])
    C = np.array([[0.0, 0.0, 0.53], [0.0, 0.0, 0.87]])
    obs = (C, np.full((2, 3), 0.1), np.zeros((2, 3)), np.array([True, True]))
    ws = [2, -2, 2, -2, 2, -2]
    physical = Obstacles(C, np.full((2, 3), 0.1), np.zeros((2, 3)), True)
    results = {}
    for body in ("point", "carried"):
        cfg = paper_planner(kind="cfp", body=body, workspace_limits=ws)
        consts = make_consts(cfg, goal, 2, seed=0, body_boxes=BOXES if body == "carried" else None)
        st = initial_state(consts, [-0.6, 0.0, 0.7])
        worst = np.inf   # clearance of the physical tray and cup (BOXES) along the executed path
        for _ in range(2500):
            st, out = planner_step(consts, st, obs)
            worst = min(worst, float(obstacle_geometry(st.p[None], physical, BOXES)[1].min()))
            if out.reached:
                break
        results[body] = (bool(out.reached), worst)
    assert results["point"][0] and results["point"][1] < 0.0           # the cup would be hit
    assert results["carried"][0] and results["carried"][1] > 0.0         # every box stays clear


def test_carried_body_needs_its_boxes_and_a_valid_margin():
    from pmaf_drake.errors import ScenarioError

    with pytest.raises(ValueError, match="carried body's boxes"):
        make_consts(paper_planner(body="carried"), [0.5, 0, 0.7], 1)
    with pytest.raises(ScenarioError, match="planner.body_margin"):
        paper_planner(body="carried", body_margin=0.2).validate()
    with pytest.raises(ScenarioError, match="planner.body"):
        paper_planner(body="whole").validate()
    # the control-point sphere lies inside the control cube
    boxes = agent_body(paper_planner(body="carried", agent_radius=0.05, body_margin=0.02), BOXES)
    np.testing.assert_allclose(boxes[0], [-0.05, -0.05, -0.05, 0.05, 0.05, 0.05])


def test_carried_boxes_measured_from_the_models_contain_the_tray_and_cup():
    from pmaf_drake.scenario import load_scenario
    from pmaf_drake.scene import carried_body_boxes

    sc = load_scenario(name="dual_arm_static_1")
    boxes = carried_body_boxes(sc.robot.q_left, sc.robot.q_right)
    lo, hi = boxes[:, :3].min(0), boxes[:, 3:].max(0)
    # tray 0.36 x 0.25 x 0.016 centred on the absolute position, long side between the hands (y)
    assert hi[1] - lo[1] > 0.36 and hi[0] - lo[0] > 0.25
    assert hi[2] >= 0.008 + 0.09 - 1e-3        # the cup (9 cm) stands on the tray
    # each hand box lies on its own arm's side
    assert np.sum(boxes[:, 4] < -0.15) >= 3 and np.sum(boxes[:, 1] > 0.15) >= 3
    # the first box is the tray plate (the tray's only geometry), centred on the absolute position
    np.testing.assert_allclose(0.5 * (boxes[0, :3] + boxes[0, 3:]), 0.0, atol=0.01)


def test_parallel_kernel_gives_the_serial_kernel_results():
    C = np.array([[-0.3, 0.0, 0.65], [0.1, 0.05, 0.8], [0.1, -0.2, 0.95]])
    obs = Obstacles(C, np.full((3, 3), 0.1), np.array([[0.0, 0.0, 0.02], [0, 0, 0], [-0.03, 0, 0]]), True)
    kinds = [H.GOAL_VECTOR, H.PATH_LENGTH, H.OBSTACLE_DISTANCE, H.PATH_LENGTH_OBSTACLE, H.VELOCITY] + [H.RANDOM] * 5
    A = len(kinds)
    group = AgentGroup(np.array(kinds), np.full(A, 0.015), np.full(A, 0.2), np.full(A, 0.05),
                       H.random_vectors(np.random.default_rng(2), A, 3))
    p0 = np.array([-0.75, 0.006, 0.62])
    args = (np.tile(p0, (A, 1)), np.tile([0.01, 0, 0.0], (A, 1)), np.zeros((A, 3), bool),
            np.tile([0, 0, 1.0], (A, 3, 1)), obs, group, group.rnd)
    out = [rollout(*args, _fp(np.zeros((0, 6)), "numba", parallel=par), np.array([0.5, 0, 0.7]), p0, 1500, 0.1)
           for par in (False, True)]
    np.testing.assert_array_equal(out[0].lengths, out[1].lengths)
    np.testing.assert_array_equal(out[0].paths, out[1].paths)
    np.testing.assert_array_equal(out[0].clear_min, out[1].clear_min)
    np.testing.assert_array_equal(out[0].B, out[1].B)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_static_gate_keeps_the_fields_of_moving_obstacles(backend):
    """Inside the approach gate only static obstacles lose their circular field ('static'); with the
    authors' gate ('all') a moving one loses it too."""
    goal = np.array([0.5, 0.0, 0.7])
    p0 = np.array([[0.4, 0.0, 0.7]])                       # 0.1 m from the goal: gated
    C = np.array([[0.4, 0.0, 0.87], [0.4, 0.0, 0.53]])
    W = np.array([[0.0, 0.0, -0.05], [0.0, 0.0, 0.0]])     # the upper sphere comes down
    obs = Obstacles(C, np.full((2, 3), 0.1), W, True)
    group = AgentGroup(np.array([H.GOAL_VECTOR]), np.full(1, 0.015), np.full(1, 0.2), np.full(1, 0.05),
                       H.random_vectors(np.random.default_rng(0), 1, 2))
    out = {}
    for gate_moving in (True, False):
        fp = _fp(np.zeros((0, 6)), backend, start_gate=False, gate_moving=gate_moving)
        out[gate_moving] = rollout(p0, np.array([[0.05, 0.0, 0.0]]), np.zeros((1, 2), bool),
                                   np.tile([0, 1.0, 0], (1, 2, 1)), obs, group, group.rnd, fp, goal, p0[0] - 5, 1, 0.0)
    assert not out[True].known.any()                      # gated: no field at all
    np.testing.assert_array_equal(out[False].known, [[True, False]])   # only the moving sphere's field


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_approaching_gate_keeps_only_the_fields_of_obstacles_closing_in(backend):
    """gate 'approaching': inside the approach gate a moving obstacle keeps its circular field only
    if, at its closing speed on the agent (W . (p - c)/|p - c|), it would reach the agent within
    gate_time. The upper sphere, straight above the agent with 2 cm clearance, closes at 0.05 m/s
    coming down (0.4 s to contact) and recedes going up."""
    goal = np.array([0.5, 0.0, 0.7])
    p0 = np.array([[0.4, 0.0, 0.7]])
    C = np.array([[0.4, 0.0, 0.87], [0.4, 0.0, 0.53]])
    group = AgentGroup(np.array([H.GOAL_VECTOR]), np.full(1, 0.015), np.full(1, 0.2), np.full(1, 0.05),
                       H.random_vectors(np.random.default_rng(0), 1, 2))
    for w_z, gate_time, field_on in ((-0.05, 1.0, True), (-0.05, 0.2, False), (0.05, 1.0, False),
                                     (0.05, 100.0, False), (0.05, np.inf, True)):
        obs = Obstacles(C, np.full((2, 3), 0.1), np.array([[0.0, 0.0, w_z], [0.0, 0.0, 0.0]]), True)
        fp = _fp(np.zeros((0, 6)), backend, start_gate=False, gate_moving=False, gate_time=gate_time)
        out = rollout(p0, np.array([[0.05, 0.0, 0.0]]), np.zeros((1, 2), bool), np.tile([0, 1.0, 0], (1, 2, 1)),
                      obs, group, group.rnd, fp, goal, p0[0] - 5, 1, 0.0)
        np.testing.assert_array_equal(out.known, [[field_on, False]], err_msg=f"w_z {w_z}, gate_time {gate_time}")


def test_approaching_gate_in_the_planner_config():
    cfg = paper_planner(gate="approaching", gate_time=2.0)
    assert make_consts(cfg, np.array([0.5, 0.0, 0.8]), 3).fp.gate_time == 2.0
    for gate in ("static", "all"):
        assert make_consts(paper_planner(gate=gate, gate_time=2.0), np.array([0.5, 0.0, 0.8]),
                           3).fp.gate_time == np.inf
    for bad in (float("nan"), 0.0, -1.0):
        with pytest.raises(ScenarioError, match="gate_time"):
            paper_planner(gate="approaching", gate_time=bad).validate("planner")
    with pytest.raises(ScenarioError, match="'approaching'"):
        paper_planner(gate="sometimes").validate("planner")


def test_static_gate_avoids_a_sphere_crossing_the_goal_on_arrival():
    """Generated scene 49 (seed 0): a sphere crosses the goal as the agent arrives. The authors' gate
    (circular fields off within approach_dist of the goal) lets it hit the agent there."""
    from pmaf_drake.sim.point_mass import run_point_mass
    from pmaf_drake.scenario import load_scenario

    text = """
name: crossing_goal
duration: 30.0
goal: {position: [0.5, 0.0, 0.8], tolerance: 0.01}
obstacles:
- {center: [-0.1291, 0.0392, 0.8627], radii: [0.1972, 0.1972, 0.1972], velocity: [0.0047, 0.0, 0.0198]}
- {center: [-0.1291, 0.0392, 0.2576], radii: [0.2116, 0.2116, 0.2116], velocity: [0.0047, 0.0, 0.0198]}
- {center: [0.0761, 0.0246, 1.506], radii: [0.1476, 0.1476, 0.1476], velocity: [0.0338, -0.0028, -0.0864]}
planner: {workspace_limits: [1.0, -1.0, 0.3, -0.3, 1.1, 0.2]}
"""
    res = {}
    for gate in ("all", "static", "approaching"):
        sc = load_scenario(name="dual_arm_dyn_1", text=text.replace("planner: {", f"planner: {{gate: {gate}, "))
        res[gate] = run_point_mass(sc)
    assert res["all"]["reached_goal"] and res["all"]["control_point_clearance_m"] < 0.0
    assert res["static"]["success"] and res["static"]["control_point_clearance_m"] > 0.0
    # the crosser would reach the agent within gate_time: 'approaching' keeps its field too
    assert res["approaching"]["success"] and res["approaching"]["control_point_clearance_m"] > 0.0
