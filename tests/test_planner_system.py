"""MultiAgentPlanner in isolation (fixed inputs, forced update) and a point-mass run of a shipped scene."""
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from paper_settings import paper_planner

from pmaf_drake.interfaces import pack_obstacles
from pmaf_drake.planning import fields as F
from pmaf_drake.planning.config import PlannerConfig
from pmaf_drake.planning.planner import STATUS_HOLD, STATUS_OK
from pmaf_drake.systems.planner import MultiAgentPlanner


def _planner(**kw):
    cfg = paper_planner(n_agents=4, max_pred_steps=200, **kw)
    return MultiAgentPlanner(cfg, [0.5, 0.0, 0.7], n_obstacles=2, seed=1, start_position=[-0.6, 0.0, 0.7])


def _fix(planner, context, centers, p=(-0.6, 0.0, 0.7), valid=(1, 1)):
    planner.GetInputPort("obstacles").FixValue(context, pack_obstacles(centers, np.full((2, 3), 0.1),
                                                                        np.zeros((2, 3)), valid))
    planner.GetInputPort("absolute_position").FixValue(context, np.asarray(p, float))


def _forced_update(planner, context):
    scratch = context.Clone()
    state = scratch.get_mutable_state()
    planner.CalcForcedUnrestrictedUpdate(context, state)
    context.SetAbstractState(0, state.get_abstract_state(0).get_value())


def test_forced_update_free_space_step_matches_the_attractor():
    planner = _planner()
    context = planner.CreateDefaultContext()
    # obstacles far away (outside every shell) -> one step of the bounded attractor dynamics
    _fix(planner, context, [[0.0, 2.0, 0.7], [0.0, -2.0, 0.7]])
    _forced_update(planner, context)
    p0, v0, goal = np.array([-0.6, 0.0, 0.7]), np.array([0.01, 0.0, 0.0]), np.array([0.5, 0.0, 0.7])
    pe, ve = F.bounded_step(p0, v0, F.attractor_force(p0, v0, goal, 4.0, 4.0, 0.2), 0.01, 0.2, 13.0)
    ref = planner.GetOutputPort("reference").Eval(context)
    np.testing.assert_allclose(ref, np.r_[pe, ve], atol=1e-12)
    d_min = planner.GetOutputPort("d_min").Eval(context)[0]
    assert d_min == pytest.approx(np.hypot(0.6, 2.0) - 0.1)
    assert planner.GetOutputPort("agent_costs").Eval(context).shape == (4,)
    paths = planner.GetOutputPort("predicted_paths").Eval(context)
    assert len(paths) == 4 and all(p.shape[1] == 3 and p.shape[0] > 10 for p in paths)
    assert planner.GetOutputPort("status").Eval(context)[0] == STATUS_OK
    assert planner.GetOutputPort("reached").Eval(context)[0] == 0.0


def test_no_direct_feedthrough_and_unconnected_guidance_inputs():
    planner = _planner()
    for i in range(planner.num_input_ports()):
        for j in range(planner.num_output_ports()):
            assert not planner.HasDirectFeedthrough(i, j)


def test_simulator_steps_at_100_hz_and_avoids_a_sphere():
    planner = _planner(max_lead=0.0)  # the measured position is fixed here: no lock-step
    context = planner.CreateDefaultContext()
    _fix(planner, context, [[-0.3, 0.0, 0.7], [0.0, 2.0, 0.7]], valid=(1, 0))
    sim = Simulator(planner, context)
    sim.AdvanceTo(0.995)
    s = planner.get_planner_state(context)
    assert s.step == 100
    assert s.known[0] or np.linalg.norm(s.p - [-0.3, 0, 0.7]) > 0.55   # entered (or never reached) the shell
    assert not s.known[1]                                                # the invalid obstacle is ignored
    assert planner.GetOutputPort("d_min").Eval(context)[0] > 0.0


def test_nan_obstacles_raise_a_clear_error():
    planner = _planner()
    context = planner.CreateDefaultContext()
    _fix(planner, context, [[np.nan, 0.0, 0.7], [0.0, 2.0, 0.7]])
    with pytest.raises(Exception, match="NaN"):
        _forced_update(planner, context)


def test_none_kind_holds():
    planner = _planner(kind="none")
    context = planner.CreateDefaultContext()
    _fix(planner, context, [[0.0, 2.0, 0.7], [0.0, -2.0, 0.7]])
    _forced_update(planner, context)
    np.testing.assert_array_equal(planner.GetOutputPort("reference").Eval(context), [-0.6, 0, 0.7, 0, 0, 0])
    assert planner.GetOutputPort("status").Eval(context)[0] == STATUS_HOLD


def test_point_mass_static_scene_succeeds():
    from pmaf_drake.sim.point_mass import run_point_mass
    from pmaf_drake.scenario import load_scenario, overlay_text

    m = run_point_mass(load_scenario("dual_arm_static_2", text=overlay_text("paper")))  # Table IV: the paper's settings
    assert m["success"] and m["reached_goal"] and not m["collision"]
    assert m["control_point_clearance_m"] > 0.0
    assert abs(m["path_length_m"] - 1.66) < 0.1 * 1.66        # paper Table IV: 1.66 m
    assert m["timing"]["planner_cycle_us"]["n"] > 100


def test_visualizer_draws_every_agent_and_the_executed_path():
    from pydrake.geometry import Meshcat
    from pydrake.systems.framework import DiagramBuilder

    from pmaf_drake.systems.planner_viz import PlannerVisualizer

    meshcat = Meshcat()
    builder = DiagramBuilder()
    planner = builder.AddSystem(_planner())
    route = np.array([[-0.6, 0.0, 0.7], [-0.3, 0.3, 0.7], [0.5, 0.0, 0.7]])
    viz = builder.AddSystem(PlannerVisualizer(meshcat, planner.heuristics, period=0.05, route=route))
    assert meshcat.HasPath("planner/route")                       # drawn once, at construction
    for name in ("predicted_paths", "best_agent", "reference"):
        builder.Connect(planner.GetOutputPort(name), viz.GetInputPort(name))
    builder.ExportInput(planner.GetInputPort("obstacles"), "obstacles")
    builder.ExportInput(planner.GetInputPort("absolute_position"), "absolute_position")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    diagram.GetInputPort("obstacles").FixValue(context, pack_obstacles([[-0.3, 0, 0.7], [0, 2, 0.7]],
                                                                        np.full((2, 3), 0.1), np.zeros((2, 3))))
    diagram.GetInputPort("absolute_position").FixValue(context, [-0.6, 0.0, 0.7])
    Simulator(diagram, context).AdvanceTo(0.2)
    # one snapshot per 0.05 s period (agents/<k>/<agent>_<heuristic>), one executed segment per period
    for i, h in enumerate(planner.heuristics):
        assert meshcat.HasPath(f"planner/agents/000004/{i:02d}_{h}")
    assert meshcat.HasPath("planner/executed/000004")


def test_joint_limit_guidance_through_the_input_ports():
    cfg = paper_planner(kind="cf", k_jl=2.0, jl_range_fraction=0.5)
    q_min, q_max = -np.ones(14), np.ones(14)
    planner = MultiAgentPlanner(cfg, [0.5, 0.0, 0.7], n_obstacles=2, start_position=[-0.6, 0.0, 0.7],
                                q_min=q_min, q_max=q_max)
    context = planner.CreateDefaultContext()
    _fix(planner, context, [[0.0, 2.0, 0.7], [0.0, -2.0, 0.7]])
    J = np.zeros((3, 14))
    J[2, 5] = 0.5                       # joint 6 moves the absolute position along z
    q = np.zeros(14)
    q[5] = -0.8                         # 80 % of its half range: dz(0.8, 0.5) = 0.3 -> k = 2 / 0.5 * 0.3 = 1.2
    planner.GetInputPort("absolute_jacobian").FixValue(context, J.ravel())
    planner.GetInputPort("joint_positions").FixValue(context, q)
    _forced_update(planner, context)
    p0, v0, goal = np.array([-0.6, 0.0, 0.7]), np.array([0.01, 0.0, 0.0]), np.array([0.5, 0.0, 0.7])
    a = F.attractor_force(p0, v0, goal, 4.0, 4.0, 0.2) + np.array([0.0, 0.0, 1.2])   # F_j toward +z
    pe, ve = F.bounded_step(p0, v0, a, 0.01, 0.2, 13.0)
    np.testing.assert_allclose(planner.GetOutputPort("reference").Eval(context), np.r_[pe, ve], atol=1e-12)


def test_nan_in_an_absent_obstacle_is_ignored():
    planner = _planner()
    context = planner.CreateDefaultContext()
    _fix(planner, context, [[np.nan, 0.0, 0.7], [0.0, 2.0, 0.7]], valid=(0, 1))
    _forced_update(planner, context)
    assert np.all(np.isfinite(planner.GetOutputPort("reference").Eval(context)))


def test_lock_step_waits_for_the_robot():
    """The executed agent stops advancing once it leads the measured position by max_lead."""
    planner = _planner(max_lead=0.02, max_wait_cycles=1000)
    context = planner.CreateDefaultContext()
    _fix(planner, context, [[0.0, 2.0, 0.7], [0.0, -2.0, 0.7]])  # measured stays at the start
    sim = Simulator(planner, context)
    sim.AdvanceTo(3.0)
    s = planner.get_planner_state(context)
    lead = np.linalg.norm(s.p - [-0.6, 0.0, 0.7])
    assert 0.02 < lead < 0.02 + 0.2 * 0.01 + 1e-9   # at most one step past the bound
    ref0 = planner.GetOutputPort("reference").Eval(context)[:3].copy()
    sim.AdvanceTo(4.0)
    np.testing.assert_array_equal(planner.GetOutputPort("reference").Eval(context)[:3], ref0)
    # The robot catches up: the agent moves on.
    planner.GetInputPort("absolute_position").FixValue(context, ref0)
    sim.AdvanceTo(4.5)
    assert np.linalg.norm(planner.GetOutputPort("reference").Eval(context)[:3] - ref0) > 0.01


def test_lock_step_never_deadlocks():
    """A robot stuck short of the plan (e.g. at a joint limit) makes the agent wait max_wait_cycles only."""
    planner = _planner(max_lead=0.02, max_wait_cycles=20)
    context = planner.CreateDefaultContext()
    _fix(planner, context, [[0.0, 2.0, 0.7], [0.0, -2.0, 0.7]])  # measured stays at the start
    sim = Simulator(planner, context)
    sim.AdvanceTo(1.0)
    s = planner.get_planner_state(context)
    # 100 cycles: about 10 to lead by 2 cm, 20 waiting, the rest moving on again.
    assert np.linalg.norm(s.p - [-0.6, 0.0, 0.7]) > 0.02 + 0.05
    assert s.waited == 20
