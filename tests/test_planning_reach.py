"""Reach map (planning/reach.py) and the reach-aware cost (extension)."""
import numpy as np
import pytest
from paper_settings import paper_planner

from pmaf_drake.robot import Q_MAX, Q_MIN, START_Q_LEFT, START_Q_RIGHT
from pmaf_drake.panda_kinematics import LEFT_BASE, RIGHT_BASE, panda_kinematics
from pmaf_drake.planning import reach as R
from pmaf_drake.planning.config import PlannerConfig
from pmaf_drake.planning.cost import reach_terms, reach_terms_numpy
from pmaf_drake.planning.planner import initial_state, make_consts, planner_step


def test_interpolation_is_exact_on_a_linear_function_and_clamped():
    origin, spacing = np.array([-1.0, -0.3, 0.2]), np.array([0.1, 0.1, 0.05])
    axes = [origin[i] + spacing[i] * np.arange(n) for i, n in enumerate((21, 7, 19))]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    f = lambda x, y, z: 0.3 * x - 2.0 * y + 1.5 * z + 0.1
    rmap = R.ReachMap(origin, spacing, f(X, Y, Z))
    rng = np.random.default_rng(1)
    P = np.column_stack([rng.uniform(-1, 1, 50), rng.uniform(-0.3, 0.3, 50), rng.uniform(0.2, 1.1, 50)])
    np.testing.assert_allclose(rmap.margin(P), f(*P.T), atol=1e-12)
    # outside the grid: the value at the nearest edge
    np.testing.assert_allclose(rmap.margin([[5.0, 0.0, 0.5]]), f(1.0, 0.0, 0.5), atol=1e-12)
    np.testing.assert_allclose(rmap.grid_points()[3, 2, 5], [origin[0] + 0.3, origin[1] + 0.2, origin[2] + 0.25])


def test_reach_map_rejects_bad_grids():
    with pytest.raises(ValueError, match="finite"):
        R.ReachMap(np.zeros(3), np.ones(3), np.full((2, 2, 2), np.nan))
    with pytest.raises(ValueError, match="grid"):
        R.ReachMap(np.zeros(3), np.ones(3), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="spacing"):
        R.ReachMap(np.zeros(3), np.array([0.1, 0.0, 0.1]), np.zeros((2, 2, 2)))


def test_best_postures_hold_the_hands_and_beat_the_start_posture():
    p0, arms = R.hand_targets(START_Q_LEFT, START_Q_RIGHT, np.zeros((1, 3)))
    pts = np.array([p0, p0 + [0.3, 0.0, 0.15], [3.0, 0.0, 0.8]])          # start, a reachable point, far away
    m, q = R.best_postures(START_Q_LEFT, START_Q_RIGHT, pts)
    # at the start the start joints are a seed: the best margin is at least theirs
    assert m[0, 0] >= R.joint_margin(START_Q_LEFT) - 1e-9 and m[0, 1] >= R.joint_margin(START_Q_RIGHT) - 1e-9
    assert np.all(m[1] > 0.2)
    np.testing.assert_array_equal(m[2], [-1.0, -1.0])                     # 3 m out: nothing reaches it
    _, arms = R.hand_targets(START_Q_LEFT, START_Q_RIGHT, pts[:2])
    for i, (base, p_t, R_t) in enumerate(arms):
        k = panda_kinematics(q[:2, i], base)
        np.testing.assert_allclose(k.p, p_t, atol=1e-3)
        np.testing.assert_allclose(k.R, np.broadcast_to(R_t, k.R.shape), atol=1e-2)
        assert np.all(q[:2, i] >= Q_MIN) and np.all(q[:2, i] <= Q_MAX)
        np.testing.assert_allclose(R.joint_margin(q[:2, i]), m[:2, i])


def test_shipped_map_matches_the_start_joints_and_its_postures():
    rmap = R.reach_map_for(START_Q_LEFT, START_Q_RIGHT)
    assert rmap.key == R._key(START_Q_LEFT, START_Q_RIGHT, R.DEFAULT_GRID)
    P = rmap.grid_points()
    assert rmap.postures.shape == P.shape[:3] + (2, 7)
    # every stored value is what its stored postures give: hands on target (FK), margin of the worse arm
    ok = rmap.values >= 0
    assert ok.mean() > 0.3
    idx = np.flatnonzero(ok.ravel())[::37]
    pts = P.reshape(-1, 3)[idx]
    qs = rmap.postures.reshape(-1, 2, 7)[idx]
    _, arms = R.hand_targets(START_Q_LEFT, START_Q_RIGHT, pts)
    for i, (base, p_t, R_t) in enumerate(arms):
        k = panda_kinematics(qs[:, i], base)
        np.testing.assert_allclose(k.p, p_t, atol=1e-3)
    np.testing.assert_allclose(np.minimum(R.joint_margin(qs[:, 0]), R.joint_margin(qs[:, 1])),
                               rmap.values.ravel()[idx], atol=1e-9)
    # near the start the arms are as far inside their ranges as the start posture (margin 0.26); the
    # start itself (x = -0.757) lies at the back edge of the reach
    assert rmap.margin([[-0.7, 0.0, 0.6]])[0] > R.joint_margin(START_Q_LEFT)
    # the region the failed benchmark runs dived into (in front of the bases, z < 0.45) is near the limits
    assert rmap.margin([[-0.1, 0.1, 0.4]])[0] < 0.1 < rmap.margin([[0.5, 0.0, 0.8]])[0]


def test_planner_map_is_cut_from_the_wide_map():
    wide = R.reach_map_for(START_Q_LEFT, START_Q_RIGHT, R.WIDE_GRID)
    assert wide.key == R._key(START_Q_LEFT, START_Q_RIGHT, R.WIDE_GRID)
    cut = R.sub_map(wide, R.DEFAULT_GRID, START_Q_LEFT, START_Q_RIGHT)
    shipped = R.reach_map_for(START_Q_LEFT, START_Q_RIGHT)
    assert cut.key == shipped.key
    np.testing.assert_array_equal(cut.values, shipped.values)
    np.testing.assert_array_equal(cut.postures, shipped.postures)
    P = shipped.grid_points().reshape(-1, 3)[::53]
    np.testing.assert_allclose(wide.margin(P), shipped.margin(P), atol=1e-12)   # same values on its points
    with pytest.raises(ValueError, match="not part"):
        R.sub_map(wide, ((-1.0, 1.0, 0.03), (-0.3, 0.3, 0.1), (0.0, 1.1, 0.05)), START_Q_LEFT, START_Q_RIGHT)
    # below the workspace floor the map holds the arms' reach, not the floor's value copied down
    assert not np.allclose(shipped.values[:, :, 0], shipped.values[:, :, 4])


def _line_paths():
    # two agents, 11 points from x = -0.5 to 0.5; agent 0 starts at z = 0.9 and drops to 0.4, agent 1
    # stays at 0.9
    x = np.linspace(-0.5, 0.5, 11)
    paths = np.zeros((11, 2, 3))
    paths[:, 0, 0] = paths[:, 1, 0] = x
    paths[:, 0, 2], paths[:, 1, 2] = 0.4, 0.9
    paths[0, 0, 2] = 0.9
    return paths


def _z_map(threshold_z=0.6):
    """A map 0.3 above threshold_z, falling linearly to -0.1 at z = 0.2 below it."""
    origin, spacing = np.array([-1.0, -0.3, 0.2]), np.array([0.1, 0.1, 0.05])
    z = origin[2] + spacing[2] * np.arange(19)
    col = np.where(z >= threshold_z, 0.3, -0.1 + 0.4 * (z - 0.2) / (threshold_z - 0.2))
    return R.ReachMap(origin, spacing, np.broadcast_to(col, (21, 7, 19)).copy())


def test_reach_terms_hand_worked_and_compiled_equals_numpy():
    rmap = _z_map()
    paths = _line_paths()
    lengths = np.array([10, 4])
    m04 = -0.1 + 0.4 * (0.4 - 0.2) / (0.6 - 0.2)                      # 0.1 at z = 0.4
    np.testing.assert_allclose(rmap.margin([[0.0, 0.0, 0.4]]), m04)
    d2, low2 = reach_terms(paths, lengths, *rmap.arrays(), 0.15)
    np.testing.assert_allclose(d2, [10 * (0.15 - m04), 0.0], atol=1e-12)
    np.testing.assert_array_equal(low2, [True, False])
    dn, lown = reach_terms_numpy(paths, lengths, *rmap.arrays(), 0.15)
    np.testing.assert_allclose(dn, d2, atol=1e-12)
    np.testing.assert_array_equal(lown, low2)
    # only points 0..length count
    paths[6:, 1, 2] = 0.3
    d3, low3 = reach_terms(paths, np.array([10, 5]), *rmap.arrays(), 0.15)
    assert d3[1] == 0.0 and not low3[1]
    # a rollout that starts below the margin (z = 0.4, m = 0.1) pays only for going lower (z = 0.3)
    paths[:, 1, 2] = 0.4
    paths[6:, 1, 2] = 0.3
    m03 = -0.1 + 0.4 * (0.3 - 0.2) / (0.6 - 0.2)
    for fn in (reach_terms, reach_terms_numpy):
        d4, low4 = fn(paths, np.array([10, 10]), *rmap.arrays(), 0.15)
        np.testing.assert_allclose(d4[1], 5 * (m04 - m03), atol=1e-12)
        assert low4[1]
        d5, low5 = fn(paths, np.array([10, 5]), *rmap.arrays(), 0.15)
        assert d5[1] == 0.0 and not low5[1]


def test_config_needs_the_map_and_checks_its_fields():
    cfg = paper_planner(reach_penalty=1000.0)
    assert cfg.uses_reach() and not paper_planner().uses_reach()
    with pytest.raises(ValueError, match="reach map"):
        make_consts(cfg, [0.5, 0.0, 0.7], 1)
    from pmaf_drake.errors import ScenarioError
    for bad in (dict(reach_margin=1.5), dict(w_reach=-1.0), dict(reach_penalty=float("nan"))):
        with pytest.raises(ScenarioError, match=next(iter(bad))):
            paper_planner(**bad).validate("planner")


def test_planner_picks_the_agent_the_arms_can_follow():
    # a sphere on the straight line: agents pass it on different sides. Mark the side the plain
    # planner's best agent takes as out of reach: the reach-aware planner then takes another side.
    obs = (np.array([[0.0, 0.0, 0.7]]), np.full((1, 3), 0.15), np.zeros((1, 3)), np.array([True]))
    start = [-0.5, 0.0, 0.7]

    def best_path(cfg, rmap=None):
        consts = make_consts(cfg, [0.5, 0.0, 0.7], 1, reach_map=rmap)
        s = initial_state(consts, start)
        for _ in range(3):
            s, out = planner_step(consts, s, obs)
        return out.predicted_paths[out.best_agent], out

    base = paper_planner(max_pred_steps=600, backend="numpy")
    path, _ = best_path(base)
    mid = path[np.argmin(np.abs(path[:, 0]))]                            # where it passes the sphere
    side = (mid - obs[0][0]) * [0.0, 1.0, 1.0]
    assert np.linalg.norm(side) > 0.1, "the plain best agent passes the sphere on one side"
    side /= np.linalg.norm(side)
    origin, spacing = np.array([-1.0, -0.3, 0.2]), np.array([0.1, 0.1, 0.05])
    rmap0 = R.ReachMap(origin, spacing, np.zeros((21, 7, 19)))
    offset = (rmap0.grid_points() - obs[0][0]) @ side
    rmap = R.ReachMap(origin, spacing, np.where(offset > 0.05, -0.5, 0.4))   # that side out of reach
    d_plain, _ = reach_terms(path[:, None], np.array([len(path) - 1]), *rmap.arrays(), 0.1)
    assert d_plain[0] > 0
    aware = paper_planner(max_pred_steps=600, backend="numpy", reach_penalty=1000.0, w_reach=100.0)
    path2, out = best_path(aware, rmap)
    d_aware, low = reach_terms(path2[:, None], np.array([len(path2) - 1]), *rmap.arrays(), 0.1)
    assert not low[0] and d_aware[0] == 0.0
    assert np.max((path2 - obs[0][0]) @ side) < 0.1


def test_min_reach_margin_metric(tmp_path, monkeypatch):
    from pmaf_drake import metrics as M
    from pmaf_drake.scenario import load_scenario

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    sc = load_scenario("dual_arm_static_1")
    path = np.array([[-0.7, 0.0, 0.6], [-0.1, 0.1, 0.4], [0.5, 0.0, 0.8]])
    rmap = R.reach_map_for(START_Q_LEFT, START_Q_RIGHT)
    assert M.min_reach_margin(path, sc) == pytest.approx(float(rmap.margin(path).min()))
    # other start joints and nothing cached: no value, and nothing computed for a metric
    sc.robot.q_left = list(np.asarray(sc.robot.q_left) + 0.01)
    assert M.min_reach_margin(path, sc) is None
    assert not list(tmp_path.rglob("reach_*.npz"))


def test_other_start_joints_are_computed_once_and_cached(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    grid = ((0.4, 0.5, 0.1), (-0.1, 0.0, 0.1), (0.7, 0.8, 0.1))             # 8 points: quick
    q_l = START_Q_LEFT + 0.01
    a = R.reach_map_for(q_l, START_Q_RIGHT, grid=grid)
    assert "computing the reach map" in capsys.readouterr().err
    files = list((tmp_path / "pmaf_drake").glob("reach_*.npz"))
    assert len(files) == 1
    b = R.reach_map_for(q_l, START_Q_RIGHT, grid=grid)                      # from the cache
    assert "computing" not in capsys.readouterr().err
    np.testing.assert_array_equal(a.values, b.values)
    # in front of the goal: the arms reach (the seeds may miss a posture at a grid corner)
    assert a.values.shape == (2, 2, 2) and np.mean(a.values > 0.2) >= 0.75
