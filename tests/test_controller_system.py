"""The CostpController Drake system in isolation: build it, fix its input ports, run its
initialization and discrete updates, check every output against an independent computation."""
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from pmaf_drake import cdts
from pmaf_drake.control.config import ControllerConfig
from pmaf_drake.control.costp import ACTIVATION_SIZE
from pmaf_drake.robot import START_Q
from pmaf_drake.errors import SensorError
from pmaf_drake.systems.controller import CostpController
from paper_settings import paper_controller

P0 = np.array([-0.75697312, 0.00630046, 0.61847404])


def _fixed(system, q=START_Q, ref=None, d_min=1.0):
    ctx = system.CreateDefaultContext()
    system.GetInputPort("left_state").FixValue(ctx, np.r_[q[:7], np.zeros(7)])
    system.GetInputPort("right_state").FixValue(ctx, np.r_[q[7:], np.zeros(7)])
    ref = np.r_[P0 + [0.02, 0.0, 0.0], np.zeros(3)] if ref is None else ref
    system.GetInputPort("reference").FixValue(ctx, ref)
    system.GetInputPort("d_min").FixValue(ctx, [d_min])
    return ctx


def test_ports_and_initialization():
    c = CostpController(paper_controller())
    names_in = [c.get_input_port(i).get_name() for i in range(c.num_input_ports())]
    names_out = [c.get_output_port(i).get_name() for i in range(c.num_output_ports())]
    assert names_in == ["left_state", "right_state", "reference", "d_min", "tilt_enabled",
                        "admittance_omega", "direct_reference"]  # the last three optional (SLAC)
    for n in ["left_desired_state", "right_desired_state", "absolute_position", "absolute_jacobian",
              "joint_positions", "task_stack", "tracking_error", "task_activations"]:
        assert n in names_out
    ctx = _fixed(c)
    sim = Simulator(c, ctx)
    sim.Initialize()  # the initialization event starts the commanded joints at the measured ones
    np.testing.assert_allclose(c.GetOutputPort("joint_positions").Eval(ctx), START_Q)
    np.testing.assert_allclose(c.GetOutputPort("left_desired_state").Eval(ctx), np.r_[START_Q[:7], np.zeros(7)])
    np.testing.assert_allclose(c.GetOutputPort("right_desired_state").Eval(ctx), np.r_[START_Q[7:], np.zeros(7)])
    cd = cdts.evaluate_cdts(START_Q)
    np.testing.assert_allclose(c.GetOutputPort("absolute_position").Eval(ctx), cd.p_a, atol=1e-12)
    np.testing.assert_allclose(c.GetOutputPort("absolute_jacobian").Eval(ctx).reshape(3, 14), cd.J_pa, atol=1e-12)
    np.testing.assert_allclose(c.GetOutputPort("tracking_error").Eval(ctx), 0.0, atol=1e-12)
    assert c.GetOutputPort("task_activations").size() == ACTIVATION_SIZE


def test_discrete_updates_move_toward_the_reference():
    c = CostpController(paper_controller())
    ctx = _fixed(c)
    sim = Simulator(c, ctx)
    sim.Initialize()
    sim.AdvanceTo(1.0)
    assert len(c.step_times) == 1000  # 1 kHz (updates at t = 0, 1 ms, ..., 0.999 s)
    q = c.GetOutputPort("joint_positions").Eval(ctx)
    left = c.GetOutputPort("left_desired_state").Eval(ctx)
    right = c.GetOutputPort("right_desired_state").Eval(ctx)
    np.testing.assert_allclose(left[:7], q[:7])
    np.testing.assert_allclose(right[:7], q[7:])
    # the commanded velocity is what the state integrates: one more update moves q by q̇ T
    qd = np.r_[left[7:], right[7:]]
    assert np.abs(qd).max() > 0
    p = c.GetOutputPort("absolute_position").Eval(ctx)
    np.testing.assert_allclose(p, cdts.evaluate_cdts(q).p_a, atol=1e-12)
    assert p[0] > P0[0] + 0.01  # moving toward the reference 2 cm ahead
    stack = c.GetOutputPort("task_stack").Eval(ctx)
    assert stack[0]["name"] == "relative_pose" and stack[0]["active"] and stack[0]["activation"] == 1.0
    assert {s["name"] for s in stack} == {"relative_pose", "absolute_funnel", "tilt", "joint_limits", "tray_yaw"}
    assert stack[-1]["name"] == "tray_yaw" and stack[-1]["error"] < 1.0  # degrees, lowest priority
    for s in stack:
        assert 0.0 <= s["activation"] <= 1.0
    # tracking error = filtered goal minus the *measured* position (here: the fixed start)
    err = c.GetOutputPort("tracking_error").Eval(ctx)
    goal = c.core.filtered_goal(ctx.get_discrete_state(0).get_value())
    np.testing.assert_allclose(err, goal - P0, atol=1e-8)


def test_forced_update_matches_the_core_step():
    c = CostpController(paper_controller())
    ctx = _fixed(c)
    c.initialize_context(ctx)
    x0 = ctx.get_discrete_state(0).get_value().copy()
    xn = c.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0).get_value().copy()
    ref = np.r_[P0 + [0.02, 0.0, 0.0]]
    x_core = x0.copy()
    c.core.step(x_core, ref, 1.0)
    np.testing.assert_allclose(xn, x_core)


def test_bad_inputs_are_reported():
    c = CostpController(paper_controller())
    ctx = _fixed(c, ref=np.r_[np.nan, 0.0, 0.0, np.zeros(3)])
    c.initialize_context(ctx)
    with pytest.raises(SensorError, match="reference"):
        c.EvalUniquePeriodicDiscreteUpdate(ctx)
    ctx = _fixed(c, d_min=np.nan)
    c.initialize_context(ctx)
    with pytest.raises(SensorError, match="d_min"):
        c.EvalUniquePeriodicDiscreteUpdate(ctx)
    ctx = _fixed(c, q=np.full(14, np.nan))
    with pytest.raises(SensorError, match="measured joint"):
        Simulator(c, ctx).Initialize()


def test_built_from_a_scenario_uses_its_settings():
    from pmaf_drake.scenario import load_scenario
    from pmaf_drake.scene import guard_primitives

    sc = load_scenario("dual_arm_static_1", text="{planner: {v_max: 0.15}}")
    sc.controller.tilt_bound_deg = 4.0
    c = CostpController(sc.controller, v_max=sc.planner.v_max,
                        guard_primitives=guard_primitives(sc.robot, sc.controller, sc.planner.agent_radius),
                        n_obstacles=len(sc.obstacles))
    assert c.core.guard is not None and c.core.limits is not None  # the shipped defaults
    assert c.core.cfg.tilt_bound_deg == 4.0
    assert c.core.v_max == pytest.approx(sc.planner.v_max)


def test_drake_closed_loop_with_plant_follows_the_reference():
    """Plant (SAP, PD-actuated arms holding the tray) + gravity feed-forward + controller + a
    straight-line reference: after 1.5 s the measured absolute position tracks the filtered goal
    within a few mm and the measured joints follow the commanded ones."""
    from pydrake.systems.analysis import Simulator

    from pmaf_drake.benchmark.controller_speed import build

    diagram, controller, plant, scene = build(qp=False)
    sim = Simulator(diagram)
    sim.Initialize()
    sim.AdvanceTo(1.5)
    ctx = sim.get_context()
    cctx = controller.GetMyContextFromRoot(ctx)
    err = controller.GetOutputPort("tracking_error").Eval(cctx)
    assert np.linalg.norm(err) < 5e-3
    q_cmd = controller.GetOutputPort("joint_positions").Eval(cctx)
    pc = plant.GetMyContextFromRoot(ctx)
    q_meas = np.r_[plant.GetPositions(pc, scene.left), plant.GetPositions(pc, scene.right)]
    assert np.abs(q_cmd - q_meas).max() < 0.02
    p = controller.GetOutputPort("absolute_position").Eval(cctx)
    assert p[0] > P0[0] + 0.02  # it moved along the line (speed ramp 0.05 m/s²: ~5.6 cm in 1.5 s)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_outputs_after_updates_against_independent_kinematics(backend):
    """After 300 updates (both step implementations) the stored absolute position / Jacobian outputs
    equal the dual-quaternion CDTS of the commanded joints, and the two backends agree."""
    outs = {}
    for be in ("numpy", backend):
        c = CostpController(paper_controller(backend=be))
        assert c.core.backend == be
        ctx = _fixed(c)
        sim = Simulator(c, ctx)
        sim.Initialize()
        sim.AdvanceTo(0.3)
        q = c.GetOutputPort("joint_positions").Eval(ctx)
        cd = cdts.evaluate_cdts(q)
        p = c.GetOutputPort("absolute_position").Eval(ctx)
        J = c.GetOutputPort("absolute_jacobian").Eval(ctx).reshape(3, 14)
        np.testing.assert_allclose(p, cd.p_a, atol=1e-12)
        np.testing.assert_allclose(J, cd.J_pa, atol=1e-12)
        err = c.GetOutputPort("tracking_error").Eval(ctx)
        goal = c.core.filtered_goal(ctx.get_discrete_state(0).get_value())
        np.testing.assert_allclose(err, goal - P0, atol=1e-8)
        outs[be] = np.r_[q, c.GetOutputPort("left_desired_state").Eval(ctx),
                         c.GetOutputPort("right_desired_state").Eval(ctx), err,
                         c.GetOutputPort("task_activations").Eval(ctx)]
    np.testing.assert_allclose(outs[backend], outs["numpy"], atol=1e-9)
