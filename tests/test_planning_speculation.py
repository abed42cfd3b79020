"""Speculative predictions (planning/speculation.py): the next cycle's rollout starts early in a worker
thread and is used only when the cycle's real inputs equal the guessed ones, so every planner output is
identical with and without it."""
import dataclasses
import threading
from paper_settings import paper_planner

import numpy as np
import pytest

from pmaf_drake.interfaces import pack_obstacles
from pmaf_drake.planning.agents import Obstacles, rollout
from pmaf_drake.planning.config import PlannerConfig
from pmaf_drake.planning.planner import initial_state, make_consts, next_prediction_args, planner_step
from pmaf_drake.planning.speculation import SpeculativePredictor, same_args
from pmaf_drake.scenario import load_scenario, overlay_text
from pmaf_drake.systems.planner import MultiAgentPlanner


def _assert_states_equal(a, b):
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, tuple):
            assert len(x) == len(y), f.name
            for u, v in zip(x, y):
                np.testing.assert_array_equal(u, v, err_msg=f.name)
        else:
            np.testing.assert_array_equal(x, y, err_msg=f.name)


def test_same_args_is_exact():
    a = np.array([1.0, 2.0])
    assert same_args((a, 3, None, "x"), (a.copy(), 3, None, "x"))
    assert not same_args((a,), (a + np.array([0.0, 4.5e-16]),))          # one ulp
    assert not same_args((a,), (a.astype(np.float32),))          # dtype
    assert not same_args((a,), (a[None],))                       # shape
    assert not same_args((np.array([np.nan]),), (np.array([np.nan]),))  # NaN never equals
    assert not same_args((None,), (a,)) and not same_args((a,), (None,))
    o1 = Obstacles(np.zeros((1, 3)), np.full((1, 3), 0.1), np.zeros((1, 3)), True)
    o2 = Obstacles(np.zeros((1, 3)), np.full((1, 3), 0.1), np.zeros((1, 3)), True)
    assert same_args(o1, o2)
    o2.C[0, 2] = 1e-12
    assert not same_args(o1, o2)
    assert not same_args((1, 2), (1, 2, 3)) and not same_args((1, 2), [1, 2])


def test_hit_serves_the_launched_result_and_miss_recomputes():
    calls = []

    def f(*args):
        calls.append((threading.current_thread().name, args))
        return sum(args)

    sp = SpeculativePredictor(f)
    sp.launch((1, 2))
    assert sp(1, 2) == 3 and (sp.hits, sp.misses) == (1, 0)
    assert calls[0][0].startswith("pmaf-prediction")             # computed in the worker
    sp.launch((1, 2))
    assert sp(1, 5) == 6 and (sp.hits, sp.misses) == (1, 1)        # a guess that missed
    assert calls[-1][0] == threading.current_thread().name         # computed on the spot
    assert sp(1, 2) == 3 and sp.misses == 2                        # the guess is gone after use
    sp.launch(None)                                                # nothing to start
    assert sp(0, 0) == 0 and sp.misses == 3
    assert sp.launched == 2
    sp.close()


def test_nothing_is_guessed_while_the_inputs_keep_changing():
    sp = SpeculativePredictor(lambda *a: sum(a))
    sp.launch((1,), inputs=np.array([0.0]))      # first cycle: nothing to compare with
    sp.launch((1,), inputs=np.array([0.5]))      # changed since the last cycle
    assert sp.launched == 0
    sp.launch((1,), inputs=np.array([0.5]))      # repeated: guess that it stays
    assert sp.launched == 1 and sp(1) == 1 and sp.hits == 1
    sp.close()


def test_worker_exception_reaches_the_caller():
    def f(x):
        raise ValueError(f"bad {x}")

    sp = SpeculativePredictor(f)
    sp.launch((7,))
    with pytest.raises(ValueError, match="bad 7"):
        sp(7)
    sp.close()


def _run(consts, s, obstacles_at, n, predict=rollout, launch=None):
    states = []
    for k in range(n):
        obs = obstacles_at(k)
        s, _ = planner_step(consts, s, obs, predict=predict)
        if launch is not None:
            launch(next_prediction_args(consts, s, obs), inputs=obs)
        states.append(s)
    return states


@pytest.mark.parametrize("moving,route", [(False, False), (True, False), (False, True)])
def test_planner_cycles_are_identical_with_speculation(moving, route):
    # Static 1's walls (the default scene); in the moving case the first wall drifts at 0.1 m/s;
    # with a route (planner.route) the guessed prediction must aim at the same sub-goal
    sc = load_scenario(name="dual_arm_static_1", text=overlay_text("paper"))
    cfg = sc.planner
    cfg.max_pred_steps = 400
    if route:
        cfg.route, cfg.route_lookahead = [[-0.6, -0.25, 0.6], [-0.2, -0.3, 0.4]], 0.1
    C = np.array([o.center for o in sc.obstacles])
    R = np.array([o.radii for o in sc.obstacles])
    W = np.zeros_like(C)
    if moving:
        W[:6, 1] = 0.1
    n_o = len(C)

    def obstacles_at(k):
        return pack_obstacles(C + (0.01 * k) * W, R, W, np.ones(n_o))

    consts = make_consts(cfg, sc.goal.position, n_o, seed=sc.seed)
    s0 = initial_state(consts, [-0.75697, 0.00630, 0.61847])
    plain = _run(consts, s0, obstacles_at, 60)
    sp = SpeculativePredictor()
    spec = _run(consts, s0, obstacles_at, 60, predict=sp, launch=sp.launch)
    sp.close()
    for a, b in zip(plain, spec):
        _assert_states_equal(a, b)
    assert plain[-1].switches == spec[-1].switches
    if route:
        assert plain[-1].route_index > 0                              # it did progress along the route
    if moving:
        # moving obstacles change every cycle's inputs: nothing is guessed
        assert (sp.launched, sp.hits, sp.misses) == (0, 0, 60)
    else:
        # the inputs repeat from the second cycle on: every cycle from the third is served early
        assert (sp.launched, sp.hits, sp.misses) == (59, 58, 2)   # the last launch is never asked for


def test_no_prediction_args_when_the_cycle_does_not_predict():
    cfg = paper_planner(n_agents=3, max_pred_steps=50, prediction_multiple=2)
    consts = make_consts(cfg, [0.5, 0.0, 0.7], 1)
    s = initial_state(consts, [-0.5, 0.0, 0.7])
    obs = pack_obstacles([[0.0, 1.0, 0.7]], [[0.1] * 3], [[0.0] * 3], [1])
    assert next_prediction_args(consts, s, obs) is not None           # step 0 predicts
    assert next_prediction_args(consts, s.replace(step=1), obs) is None
    assert next_prediction_args(consts, s.replace(reached=True), obs) is None
    apf = make_consts(paper_planner(kind="apf"), [0.5, 0.0, 0.7], 1)
    assert next_prediction_args(apf, initial_state(apf, [-0.5, 0.0, 0.7]), obs) is None


def test_planner_system_with_and_without_speculation_in_a_simulation():
    from pydrake.systems.analysis import Simulator

    def run(speculate):
        cfg = paper_planner(n_agents=4, max_pred_steps=200, max_lead=0.0, speculate=speculate)
        planner = MultiAgentPlanner(cfg, [0.5, 0.0, 0.7], n_obstacles=2, seed=1, start_position=[-0.6, 0.0, 0.7])
        sim = Simulator(planner)
        ctx = sim.get_mutable_context()
        planner.GetInputPort("obstacles").FixValue(ctx, pack_obstacles([[-0.3, 0.0, 0.7], [0.0, 0.3, 0.7]],
                                                                        np.full((2, 3), 0.1), np.zeros((2, 3)), [1, 1]))
        planner.GetInputPort("absolute_position").FixValue(ctx, np.array([-0.6, 0.0, 0.7]))
        sim.AdvanceTo(0.5)
        return planner, planner.get_planner_state(ctx)

    p_on, s_on = run(True)
    p_off, s_off = run(False)
    _assert_states_equal(s_on, s_off)
    assert p_off.speculation is None
    assert p_on.speculation.hits >= 45 and p_on.speculation.misses <= 2


@pytest.mark.parametrize("lead_time", [0.0, 0.15])
def test_forecast_obstacles_are_guessed_exactly_in_a_simulation(lead_time):
    """Moving ground-truth obstacles: with the source's forecast the next update's input is known
    ahead, so the predictions are served early, and every planner state equals the plain run's
    (also when the planner plans against the obstacles advanced by ``obstacle_lead_time``)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from pmaf_drake.scenario import ObstacleConfig
    from pmaf_drake.systems.obstacles import ObstacleSource

    obstacles = [ObstacleConfig(center=[-0.3, -0.3, 0.7], radii=[0.1] * 3, velocity=[0.0, 0.15, 0.0]),
                 ObstacleConfig(center=[0.1, 0.4, 0.75], radii=[0.08] * 3, velocity=[0.0, -0.1, 0.0],
                                start_time=0.2)]

    def run(speculate, forecast):
        cfg = paper_planner(n_agents=4, max_pred_steps=200, max_lead=0.0, speculate=speculate,
                            obstacle_lead_time=lead_time)
        b = DiagramBuilder()
        src = b.AddSystem(ObstacleSource(obstacles))
        planner = b.AddSystem(MultiAgentPlanner(cfg, [0.5, 0.0, 0.7], n_obstacles=2, seed=1,
                                                start_position=[-0.6, 0.0, 0.7],
                                                obstacle_forecast=src.obstacles_at if forecast else None))
        b.Connect(src.GetOutputPort("obstacles"), planner.GetInputPort("obstacles"))
        diagram = b.Build()
        sim = Simulator(diagram)
        ctx = planner.GetMyContextFromRoot(sim.get_mutable_context())
        planner.GetInputPort("absolute_position").FixValue(ctx, np.array([-0.6, 0.0, 0.7]))
        sim.AdvanceTo(0.6)
        return planner, planner.get_planner_state(ctx)

    p_plain, s_plain = run(False, False)
    p_fc, s_fc = run(True, True)
    p_rep, s_rep = run(True, False)
    _assert_states_equal(s_fc, s_plain)
    _assert_states_equal(s_rep, s_plain)
    # every cycle but the first served from the forecast (the obstacle appearing at 0.2 s included)
    assert s_plain.step == 60
    assert (p_fc.speculation.hits, p_fc.speculation.misses) == (59, 1)
    # without the forecast the moving inputs are never guessed
    assert p_rep.speculation.launched == 0 and p_rep.speculation.hits == 0


def test_arguments_are_built_only_for_a_guess_that_is_started():
    built = []

    def args():
        built.append(1)
        return (2,)

    sp = SpeculativePredictor(lambda x: x)
    sp.launch(args, inputs=np.array([0.0]))      # first cycle: not started, not built
    sp.launch(args, inputs=np.array([1.0]))      # changed: not started, not built
    assert built == [] and sp.launched == 0
    sp.launch(args, inputs=np.array([1.0]))      # repeated: built and started
    assert built == [1] and sp.launched == 1 and sp(2) == 2 and sp.hits == 1
    sp.close()
