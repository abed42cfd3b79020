"""Cost (Eqs. 35-37), best-agent choice, failure status, 'none' kind and config validation."""
import numpy as np
import pytest
from paper_settings import paper_planner

from pmaf_drake.errors import ScenarioError
from pmaf_drake.planning.config import PlannerConfig
from pmaf_drake.planning.cost import CostWeights, agent_costs, workspace_limits
from pmaf_drake.planning.planner import (STATUS_ALL_AGENTS_FAIL, STATUS_HOLD, STATUS_IN_COLLISION, STATUS_REACHED, initial_state,
                                         make_consts, planner_step)


def test_cost_hand_worked():
    # two agents, 3 points; agent 1 stops after 1 step (its tail repeats)
    paths = np.array([[[0, 0, 0], [0, 0, 0]],
                      [[0.1, 0, 0], [0, 0.5, 0]],
                      [[0.2, 0, 0], [0, 0.5, 0]]], dtype=float)
    up, lo = workspace_limits([1.0, -1.0, 0.3, -0.3, 1.0, -1.0])
    np.testing.assert_allclose(up, [1.0, 0.3, 1.0])
    w = CostWeights(10.0, 100.0, 0.001, 2.0, up, lo, 1e4, 0.25, "paper")
    total, t = agent_costs(paths, np.array([2, 1]), np.array([0.05, 0.35]), np.array([False, True]),
                           np.array([1.0, 0, 0]), w)
    np.testing.assert_allclose(t["path_length"], [10 * 0.2, 10 * 0.5])
    np.testing.assert_allclose(t["goal_dist"], [100 * 0.8, 100 * np.hypot(1.0, 0.5)])
    np.testing.assert_allclose(t["safe_dist"], [0.001 / 0.05, 0.001 / 0.35])
    np.testing.assert_allclose(t["workspace"], [0.0, 2.0 * 0.2 ** 2])  # one point 0.2 beyond y_max
    np.testing.assert_allclose(t["collision"], [0.0, 1e4])
    np.testing.assert_allclose(total, sum(t[k] for k in ("path_length", "goal_dist", "safe_dist", "workspace",
                                                         "collision")))
    w.variant = "code"
    _, t = agent_costs(paths, np.array([2, 1]), np.array([0.05, 0.35]), np.array([False, True]),
                       np.array([0.3, 0, 0]), w)
    np.testing.assert_allclose(t["workspace"], [0.0, (2.0 * 0.2) ** 2])
    assert t["goal_dist"][0] == 0.0                                     # within approach_dist


def _obs_wall():
    return (np.array([[0.0, 0.0, 0.7]]), np.array([[0.05, 2.0, 2.0]]), np.zeros((1, 3)), np.array([True]))


def test_status_says_when_every_agent_fails():
    # the whole plan lies below the workspace (z limits 0.9..1.1): every rollout leaves the workspace
    cfg = paper_planner(n_agents=3, max_pred_steps=300, backend="numpy", workspace_limits=[1, -1, 0.3, -0.3, 1.1, 0.9])
    consts = make_consts(cfg, [0.5, 0.0, 0.7], 1)
    s = initial_state(consts, [-0.5, 0.0, 0.7])
    s, out = planner_step(consts, s, _obs_wall())
    assert out.status == STATUS_ALL_AGENTS_FAIL
    assert len(out.predicted_paths) == 3 and out.agent_costs.shape == (3,)
    # every agent touching an obstacle (start on the inflated surface) fails too
    cfg = paper_planner(n_agents=3, max_pred_steps=50, backend="numpy", start_gate=False)
    consts = make_consts(cfg, [0.5, 0.0, 0.7], 1)
    s = initial_state(consts, [-0.1 + 1e-7, 0.0, 0.7])
    obs = (np.array([[0.0, 0.0, 0.7]]), np.full((1, 3), 0.05), np.zeros((1, 3)), np.array([True]))
    s, out = planner_step(consts, s, obs)
    assert s.all_fail and out.status in (STATUS_ALL_AGENTS_FAIL, STATUS_IN_COLLISION)


def test_none_kind_holds_the_start():
    cfg = paper_planner(kind="none")
    consts = make_consts(cfg, [0.5, 0.0, 0.7], 1)
    s = initial_state(consts, [-0.5, 0.0, 0.7])
    for _ in range(3):
        s, out = planner_step(consts, s, _obs_wall())
    np.testing.assert_array_equal(out.reference, [-0.5, 0.0, 0.7, 0, 0, 0])
    assert out.status == STATUS_HOLD and out.d_min == pytest.approx(0.45)


def test_reaches_goal_without_obstacles_and_latches():
    cfg = paper_planner(kind="cf")
    consts = make_consts(cfg, [0.0, 0.0, 0.7], 0)
    s = initial_state(consts, [-0.2, 0.0, 0.7])
    empty = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, bool))
    for k in range(400):
        s, out = planner_step(consts, s, empty)
        if out.reached:
            break
    assert out.reached and out.status == STATUS_REACHED
    p = out.reference[:3].copy()
    s, out = planner_step(consts, s, empty)
    np.testing.assert_array_equal(out.reference[:3], p)
    assert s.path_length == pytest.approx(0.2, abs=0.011)


def test_switching_hysteresis():
    """The best agent changes only to one whose cost is below switching_hysteresis times the current
    agent's. The current agent is made the most expensive one (cost c_cur); the cheapest costs
    c_min = r c_cur with r clearly below 1, and the factor is put 5 % either side of r: above it the
    planner switches to the cheapest agent, below it it keeps the current one."""
    import dataclasses

    obs = (np.array([[-0.2, 0.0, 0.65], [0.15, 0.0, 0.75]]), np.full((2, 3), 0.1), np.zeros((2, 3)),
           np.array([True, True]))

    def first_cycle(hyst, current):
        cfg = paper_planner(n_agents=6, max_pred_steps=400, backend="auto", switching_hysteresis=hyst)
        consts = make_consts(cfg, [0.5, 0.0, 0.7], 2)
        s = dataclasses.replace(initial_state(consts, [-0.6, -0.05, 0.7]), best=current)
        return planner_step(consts, s, obs)[1]

    probe = first_cycle(1e-9, 0)                       # never switches: only the costs are read
    assert probe.best_agent == 0
    costs = np.asarray(probe.agent_costs)
    current, cheapest = int(np.argmax(costs)), int(np.argmin(costs))
    r = costs[cheapest] / costs[current]
    assert r < 0.95, "the scene must separate the agents' costs by more than the 5 % margin"
    stay = first_cycle(r / 1.05, current)
    np.testing.assert_array_equal(stay.agent_costs, costs)   # the costs do not depend on the factor
    assert stay.best_agent == current
    assert first_cycle(min(1.0, r * 1.05), current).best_agent == cheapest


@pytest.mark.parametrize("field,value,msg", [
    ("kind", "rrt", "must be one of"), ("force_law", "x", "'paper' or 'code'"), ("v_max", -1.0, "> 0"),
    ("workspace_limits", [1, 2, 0.3, -0.3, 1.1, 0.2], "x_max"), ("k_circ", float("nan"), "finite"),
    ("heuristics", ["goal_vector", "nope"], "heuristics[1]"), ("agent_margin", [0.0], "one value per agent"),
    ("self_collision_spheres", [0, 0, 0], "4 numbers"), ("switching_hysteresis", 1.5, "(0, 1]"),
    ("obstacle_lead_time", -0.1, ">= 0"),
])
def test_config_validation_names_the_field(field, value, msg):
    cfg = paper_planner(**{field: value})
    with pytest.raises(ScenarioError) as e:
        cfg.validate("planner")
    assert f"planner.{field}" in str(e.value) and msg in str(e.value)


def test_bad_obstacle_input_is_reported():
    consts = make_consts(paper_planner(kind="cf"), [0.5, 0, 0.7], 1)
    s = initial_state(consts, [0, 0, 0.7])
    with pytest.raises(ValueError, match="NaN"):
        planner_step(consts, s, (np.array([[np.nan, 0, 0]]), np.ones((1, 3)), np.zeros((1, 3)), np.array([True])))
    with pytest.raises(ValueError, match="expected 10 x 1"):
        planner_step(consts, s, np.zeros(7))


def test_real_agent_executes_the_winning_rollouts_first_step():
    # adopt: paper -> the real agent takes the best agent's whole parameter set, so its step is the
    # first step of that agent's rollout (computed in the same cycle from the same state)
    obs = (np.array([[-0.45, 0.0, 0.62], [0.15, 0.0, 0.75]]), np.full((2, 3), 0.1), np.zeros((2, 3)),
           np.array([True, True]))
    cfg = paper_planner(n_agents=10, max_pred_steps=300, start_gate=False)
    consts = make_consts(cfg, [0.5, 0.0, 0.7], 2, seed=2)
    s = initial_state(consts, [-0.757, 0.0063, 0.6185])
    for _ in range(25):
        s, out = planner_step(consts, s, obs)
        np.testing.assert_allclose(out.reference[:3], out.predicted_paths[out.best_agent][1], atol=1e-12)
    assert s.known[0]                                    # the first obstacle's shell was entered


def test_prediction_multiple_refreshes_predictions_every_n_p_cycles():
    obs = (np.array([[-0.2, 0.0, 0.65]]), np.full((1, 3), 0.1), np.zeros((1, 3)), np.array([True]))
    cfg = paper_planner(n_agents=3, max_pred_steps=100, prediction_multiple=3)
    consts = make_consts(cfg, [0.5, 0.0, 0.7], 1)
    s = initial_state(consts, [-0.6, 0.0, 0.62])
    fresh = []
    for _ in range(7):
        old = s.paths
        s, out = planner_step(consts, s, obs)
        fresh.append(out.predicted_paths is not old)
    assert fresh == [True, False, False, True, False, False, True]


def test_workspace_penalty_is_added_once_to_a_rollout_that_leaves_the_workspace():
    from pmaf_drake.planning.cost import CostWeights, agent_costs, workspace_limits

    upper, lower = workspace_limits([1.0, -1.0, 0.3, -0.3, 1.1, 0.2])
    t = np.linspace(0.0, 1.0, 11)
    inside = np.stack([t * 0.5, 0 * t, 0.7 + 0 * t], -1)
    outside = np.stack([t * 0.5, 0 * t, 0.7 + 0.5 * t], -1)          # ends at z = 1.2 > 1.1
    paths = np.stack([inside, outside], axis=1)
    lengths = np.array([10, 10])
    args = (paths, lengths, np.full(2, 0.3), np.zeros(2, bool), np.array([0.5, 0.0, 0.7]))
    base = CostWeights(10.0, 100.0, 0.001, 1.0, upper, lower, 1e4, 0.25, "paper")
    pen = CostWeights(10.0, 100.0, 0.001, 1.0, upper, lower, 1e4, 0.25, "paper", workspace_penalty=500.0)
    c0, t0 = agent_costs(*args, base)
    c1, t1 = agent_costs(*args, pen)
    assert list(t0["left_workspace"]) == [False, True]
    assert c1[0] == pytest.approx(c0[0])
    assert c1[1] == pytest.approx(c0[1] + 500.0)


def test_compiled_path_terms_equal_the_numpy_terms():
    from pmaf_drake.planning.cost import path_terms, path_terms_numpy, workspace_limits

    rng = np.random.default_rng(4)
    upper, lower = workspace_limits([0.5, -0.5, 0.2, -0.2, 1.0, 0.4])
    paths = np.cumsum(rng.normal(scale=0.02, size=(301, 7, 3)), axis=0) + np.array([0.0, 0.0, 0.7])
    lengths = rng.integers(0, 300, size=7)
    for a, n in enumerate(lengths):            # rows past an agent's length repeat its last point
        paths[n + 1:, a] = paths[n, a]
    got, want = path_terms(paths, lengths, upper, lower), path_terms_numpy(paths, lengths, upper, lower)
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-15)
    assert want[2].any() and not want[2].all()


def test_planner_state_deepcopy_is_complete_and_independent():
    """Drake clones the abstract planner state with copy.deepcopy; the fast __deepcopy__ must copy
    every writeable array and keep every scalar; the predicted paths are read-only and shared."""
    import copy
    import dataclasses

    cfg = paper_planner(n_agents=3, max_pred_steps=200, backend="numpy")
    consts = make_consts(cfg, [0.5, 0.0, 0.7], 1)
    s = initial_state(consts, [-0.5, 0.0, 0.7])
    s, _ = planner_step(consts, s, _obs_wall())
    assert len(s.paths) == 3
    c = copy.deepcopy(s)
    for f in dataclasses.fields(s):
        a, b = getattr(s, f.name), getattr(c, f.name)
        if isinstance(a, np.ndarray):
            assert b is not a and np.array_equal(a, b), f.name
        elif isinstance(a, tuple):
            assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b)), f.name
        else:
            assert a == b or (a != a and b != b), f.name
    c.p[0] += 1.0
    assert c.p[0] != s.p[0]
    # the paths cannot be changed through either state (so sharing them is a complete copy)
    for state in (s, c):
        with pytest.raises(ValueError, match="read-only"):
            state.paths[0][0, 0] += 1.0
    # the copy steps exactly like the original
    s2, o2 = planner_step(consts, s, _obs_wall())
    c2, oc = planner_step(consts, copy.deepcopy(s), _obs_wall())
    np.testing.assert_array_equal(o2.reference, oc.reference)


def test_obstacle_lead_time_plans_against_the_advanced_obstacles():
    # planning with lead time tau against moving obstacles is planning with tau = 0 against the same
    # obstacles moved on by w tau; d_min (the funnel's clearance) still measures the obstacles where
    # they are
    C = np.array([[-0.3, 0.05, 0.62], [0.1, -0.1, 0.7]])
    R = np.array([[0.1, 0.1, 0.1], [0.08, 0.08, 0.08]])
    W = np.array([[0.0, -0.2, 0.0], [0.1, 0.05, -0.05]])
    valid = np.array([True, True])
    tau = 0.15
    lead = make_consts(paper_planner(n_agents=6, max_pred_steps=200, obstacle_lead_time=tau), [0.5, 0.0, 0.7], 2, seed=3)
    plain = make_consts(paper_planner(n_agents=6, max_pred_steps=200), [0.5, 0.0, 0.7], 2, seed=3)
    s_lead = initial_state(lead, [-0.757, 0.0063, 0.6185])
    s_plain = initial_state(plain, [-0.757, 0.0063, 0.6185])
    moved = False
    for k in range(30):
        Ck = C + W * 0.01 * k
        p_before = s_lead.p.copy()      # d_min is measured where the cycle starts (no measured input)
        s_lead, o_lead = planner_step(lead, s_lead, (Ck, R, W, valid))
        s_plain, o_plain = planner_step(plain, s_plain, (Ck + W * tau, R, W, valid))
        np.testing.assert_allclose(o_lead.reference, o_plain.reference, atol=1e-12)
        np.testing.assert_allclose(o_lead.agent_costs, o_plain.agent_costs, rtol=1e-12)
        p = o_lead.reference[:3]
        d_here = np.min(np.linalg.norm(Ck - p_before, axis=1) - R[:, 0])
        d_there = np.min(np.linalg.norm(Ck + W * tau - p_before, axis=1) - R[:, 0])
        assert np.isclose(s_lead.d_min, d_here) and np.isclose(s_plain.d_min, d_there)
        moved |= not np.allclose(p, [-0.757, 0.0063, 0.6185])
    assert moved
