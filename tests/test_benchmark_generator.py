"""Random dynamic-scene generator: its scenes meet the constraints it promises (checked here by
brute-force time stepping, not by the generator's own check functions), they round-trip through
YAML, and the authors' dyn1-3 scenes pass the same checks."""
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pmaf_drake.benchmark import generator as G
from pmaf_drake.scenario import (CONTROL_POINT_RADIUS, load_scenario, scenario_to_yaml, start_absolute_position,
                                 validate_scenario)

N_SEEDS = 50
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def scenes():
    tpl = load_scenario(name="dual_arm_dyn_1")
    return [G.generate_scene(seed, 0, template=tpl) for seed in range(N_SEEDS)]


def _spheres_at(scene, t):
    """(centers (n, 3), radii (n,)) at time t, straight from the YAML fields."""
    c = np.array([np.add(o.center, np.multiply(o.velocity, t)) for o in scene.obstacles])
    r = np.array([o.radii[0] for o in scene.obstacles])
    return c, r


def _straight_walk(scene, dt=0.001):
    """Times and positions of a point moving from the start to the goal at v_max, from t = 0."""
    s = start_absolute_position(scene)
    g = np.array(scene.goal.position)
    L = np.linalg.norm(g - s)
    t = np.arange(0.0, L / scene.planner.v_max, dt)
    return t, s + np.outer(t * scene.planner.v_max / L, g - s)


def _barrier_blocks_brute(scene):
    """At t = 0 and when the walking point first passes the barrier's x, it is inside the barrier's
    z extent (grown by the control radius) — found by stepping time, not by solving for it."""
    s = start_absolute_position(scene)
    g = np.array(scene.goal.position)
    top, bottom = scene.obstacles[0], scene.obstacles[1]
    # t = 0: where the segment crosses the barrier's x.
    xb = 0.5 * (top.center[0] + bottom.center[0])
    lam = np.linspace(0, 1, 200001)
    seg = s + np.outer(lam, g - s)
    k = np.argmin(np.abs(seg[:, 0] - xb))
    lo, hi = bottom.center[2] - bottom.radii[0], top.center[2] + top.radii[0]
    at_start = lo - CONTROL_POINT_RADIUS <= seg[k, 2] <= hi + CONTROL_POINT_RADIUS
    t, p = _straight_walk(scene)
    xb_t = xb + top.velocity[0] * t
    passed = np.flatnonzero(p[:, 0] >= xb_t)
    if not passed.size:
        return at_start, False
    i = passed[0]
    lo_t = lo + top.velocity[2] * t[i]
    hi_t = hi + top.velocity[2] * t[i]
    return at_start, bool(lo_t - CONTROL_POINT_RADIUS - 1e-3 <= p[i, 2] <= hi_t + CONTROL_POINT_RADIUS + 1e-3)


def test_three_spheres_two_form_a_barrier(scenes):
    cfg = G.GeneratorConfig()
    for s in scenes:
        assert len(s.obstacles) == 3
        top, bottom, crosser = s.obstacles
        for o in s.obstacles:
            assert o.radii[0] == o.radii[1] == o.radii[2]  # spheres
            assert o.start_time == 0.0
        # Stacked along z with one velocity, gap in range.
        assert top.velocity == bottom.velocity
        assert top.center[:2] == bottom.center[:2]
        gap = (top.center[2] - top.radii[0]) - (bottom.center[2] + bottom.radii[0])
        assert cfg.barrier_gap_range[0] - 1e-3 <= gap <= cfg.barrier_gap_range[1] + 1e-3
        speed = np.linalg.norm(top.velocity)
        assert cfg.barrier_speed_range[0] - 1e-3 <= speed <= cfg.barrier_speed_range[1] + 1e-3
        assert np.linalg.norm(crosser.velocity) > 0
        # Between start and goal along x.
        start = start_absolute_position(s)
        assert start[0] < top.center[0] < s.goal.position[0]
        at_start, when_met = _barrier_blocks_brute(s)
        assert at_start and when_met, s.name


def test_start_and_goal_free(scenes):
    cfg = G.GeneratorConfig()
    dt = 0.02
    for s in scenes:
        start = start_absolute_position(s)
        goal = np.array(s.goal.position)
        t = np.arange(0.0, s.duration + 1e-9, dt)
        c = np.array([[np.add(o.center, np.multiply(o.velocity, tk)) for o in s.obstacles] for tk in t])
        r = np.array([o.radii[0] for o in s.obstacles])
        early = t <= cfg.start_window_s
        assert np.all(np.linalg.norm(c[early] - start, axis=2) - r >= cfg.start_clearance - 1e-9), s.name
        occupied = np.any(np.linalg.norm(c - goal, axis=2) - r < CONTROL_POINT_RADIUS, axis=1)
        assert not occupied[0], s.name
        assert not occupied[t >= s.duration - cfg.goal_final_window_s].any(), s.name
        longest = run = 0
        for o in occupied:
            run = run + 1 if o else 0
            longest = max(longest, run)
        assert longest * dt <= cfg.max_goal_blocked_s + 0.1, s.name


def test_arms_free_at_start(scenes):
    """No obstacle near the arms at the start joints (link axes sampled by the generator's own DH)."""
    s0 = scenes[0]
    body = G.start_body_points(s0)
    for s in scenes:
        c, r = _spheres_at(s, 0.0)
        d = np.linalg.norm(c[:, None, :] - body[None], axis=-1) - r[:, None]
        assert d.min() >= G.GeneratorConfig().arm_clearance - 1e-9


def test_arm_points_follow_the_kinematics():
    """The sampled arm axis starts at the base and ends at the control frame of panda_kinematics."""
    from pmaf_drake.robot import LEFT_BASE_POSITION, LEFT_BASE_YAW, START_Q_LEFT
    from pmaf_drake.panda_kinematics import LEFT_BASE, panda_kinematics

    pts = G.arm_link_points(START_Q_LEFT, LEFT_BASE_POSITION, LEFT_BASE_YAW)
    np.testing.assert_allclose(pts[0], LEFT_BASE_POSITION, atol=1e-12)
    np.testing.assert_allclose(pts[-1], panda_kinematics(START_Q_LEFT, LEFT_BASE).p, atol=1e-9)
    # Shoulder (joint 2) 0.333 m above the base.
    assert np.any(np.linalg.norm(pts - (LEFT_BASE_POSITION + [0, 0, 0.333]), axis=1) < 1e-9)


def test_authors_dynamic_scenes_pass_the_checks():
    for name in ("dual_arm_dyn_1", "dual_arm_dyn_2", "dual_arm_dyn_3"):
        s = load_scenario(name=name)
        assert G.scene_problems(s) == [], name
        assert _barrier_blocks_brute(s) == (True, True)


def test_checks_reject_infeasible_scenes():
    s = load_scenario(name="dual_arm_dyn_1")
    goal = s.goal.position
    # An obstacle arriving at the goal and staying (slowly drifting) there.
    s.obstacles[2].center = [goal[0] - 0.5, goal[1], goal[2]]
    s.obstacles[2].velocity = [0.5 / 30.0, 0.0, 0.0]
    s.obstacles[2].radii = [0.15] * 3
    problems = G.scene_problems(s)
    assert any("last" in p for p in problems) and any("stays occupied" in p for p in problems)
    # Barrier moved away from the straight line.
    s = load_scenario(name="dual_arm_dyn_1")
    for o in s.obstacles[:2]:
        o.center = [o.center[0], o.center[1], o.center[2] + 2.0]
    assert any("barrier" in p for p in G.scene_problems(s))
    # An obstacle on the start.
    s = load_scenario(name="dual_arm_dyn_1")
    s.obstacles[2].center = list(start_absolute_position(s) + [0.0, 0.0, 0.3])
    assert any("start absolute position" in p for p in G.scene_problems(s))


def test_seeded_and_independent_of_batch_size():
    a = G.generate_scenes(3, seed=7)
    b = G.generate_scenes(5, seed=7)
    c = G.generate_scenes(3, seed=8)
    assert [scenario_to_yaml(x) for x in a] == [scenario_to_yaml(x) for x in b[:3]]
    assert scenario_to_yaml(a[0]) != scenario_to_yaml(c[0])
    assert len({x.name for x in b}) == 5


def test_yaml_round_trip_and_replay_file(tmp_path):
    scenes = G.generate_scenes(2, seed=3)
    paths = G.write_scenes(scenes, tmp_path)
    for s, p in zip(scenes, paths):
        back = load_scenario(file=p)
        validate_scenario(back)
        assert scenario_to_yaml(back) == scenario_to_yaml(s)


def test_cli_generate(tmp_path):
    r = subprocess.run([sys.executable, "-m", "pmaf_drake.benchmark", "generate", "--n", "3", "--seed", "1",
                        "--out", str(tmp_path)], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    files = sorted(tmp_path.glob("*.yaml"))
    assert [f.name for f in files] == ["gen_s1_000.yaml", "gen_s1_001.yaml", "gen_s1_002.yaml"]
    assert scenario_to_yaml(load_scenario(file=files[1])) == scenario_to_yaml(G.generate_scene(1, 1))


def test_bad_arguments():
    with pytest.raises(ValueError, match="seed"):
        G.generate_scene(-1, 0)
    with pytest.raises(ValueError, match="n must be"):
        G.generate_scenes(-2)
    with pytest.raises(ValueError, match="barrier_gap_range"):
        G.generate_scene(0, 0, G.GeneratorConfig(barrier_gap_range=(0.3, 0.1)))
    with pytest.raises(ValueError, match="barrier_radius_range"):
        G.generate_scene(0, 0, G.GeneratorConfig(barrier_radius_range=(float("nan"), 0.2)))
