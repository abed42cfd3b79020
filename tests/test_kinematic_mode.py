"""Kinematic mode (the paper's simulation setting): ``KinematicArms`` in isolation and the loop end to end."""
import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant

from pmaf_drake import scene as S
from pmaf_drake.errors import ScenarioError, SensorError
from pmaf_drake.robot import START_Q_LEFT, START_Q_RIGHT
from pmaf_drake.runner import run
from pmaf_drake.scenario import load_scenario
from pmaf_drake.systems.kinematic_robot import KinematicArms


@pytest.fixture(scope="module")
def arms():
    plant = MultibodyPlant(S.TIME_STEP)
    handles = S.add_dual_panda_scene(plant)
    return plant, handles, KinematicArms(plant, handles, 0.001)


def _pose_close(X, Y, tol=1e-9):
    assert np.allclose(X.translation(), Y.translation(), atol=tol)
    assert np.allclose(X.rotation().matrix(), Y.rotation().matrix(), atol=tol)


def test_arms_start_at_the_start_joints_and_follow_the_command_one_period_later(arms):
    plant, h, sys_ = arms
    ctx = sys_.CreateDefaultContext()
    assert np.array_equal(sys_.GetOutputPort("left_state").Eval(ctx), np.r_[START_Q_LEFT, np.zeros(7)])
    assert np.array_equal(sys_.GetOutputPort("right_state").Eval(ctx), np.r_[START_Q_RIGHT, np.zeros(7)])
    xl = np.r_[START_Q_LEFT + 0.1, np.full(7, 0.3)]
    xr = np.r_[START_Q_RIGHT - 0.05, np.full(7, -0.2)]
    sys_.GetInputPort("left_desired_state").FixValue(ctx, xl)
    sys_.GetInputPort("right_desired_state").FixValue(ctx, xr)
    # no direct feedthrough: the output is still the state until the update
    assert np.array_equal(sys_.GetOutputPort("left_state").Eval(ctx)[:7], START_Q_LEFT)
    assert not sys_.HasDirectFeedthrough(0, 0)
    values = sys_.AllocateDiscreteVariables()
    sys_.CalcForcedDiscreteVariableUpdate(ctx, values)
    ctx.SetDiscreteState(values)
    assert np.array_equal(sys_.GetOutputPort("left_state").Eval(ctx), xl)
    assert np.array_equal(sys_.GetOutputPort("right_state").Eval(ctx), xr)


def test_plant_positions_put_the_hands_at_the_commanded_joints_and_carry_tray_and_cup(arms):
    plant, h, sys_ = arms
    ctx = sys_.CreateDefaultContext()
    ql, qr = START_Q_LEFT + np.array([0.2, -0.1, 0.1, 0.15, -0.2, 0.1, 0.3]), START_Q_RIGHT - 0.1
    x = np.r_[ql, np.zeros(7), qr, np.zeros(7)]
    ctx.SetDiscreteState(x)
    q = sys_.GetOutputPort("plant_positions").Eval(ctx)
    pc = plant.CreateDefaultContext()
    plant.SetPositions(pc, q)
    assert np.array_equal(plant.GetPositions(pc, h.left), ql)
    assert np.array_equal(plant.GetPositions(pc, h.right), qr)
    X_WL = h.left_ee.CalcPoseInWorld(pc)
    X_WR = h.right_ee.CalcPoseInWorld(pc)
    X_WT = plant.EvalBodyPoseInWorld(pc, h.tray_body)
    X_WC = plant.EvalBodyPoseInWorld(pc, h.cup_body)
    # the tray keeps the left hand's start grasp in orientation; its position is the mean of the two
    # hands' grasps (independently: the start poses of the scene)
    X_LT0 = h.X_W_left_ee0.inverse() @ h.X_W_tray0
    X_RT0 = h.X_W_right_ee0.inverse() @ h.X_W_tray0
    assert np.allclose((X_WL.inverse() @ X_WT).rotation().matrix(), X_LT0.rotation().matrix(), atol=1e-9)
    p_mean = 0.5 * ((X_WL @ X_LT0).translation() + (X_WR @ X_RT0).translation())
    assert np.allclose(X_WT.translation(), p_mean, atol=1e-9)
    _pose_close(X_WT.inverse() @ X_WC, h.X_W_tray0.inverse() @ h.X_W_cup0)
    # at the start joints everything is at the scene's start poses
    ctx.SetDiscreteState(np.r_[START_Q_LEFT, np.zeros(7), START_Q_RIGHT, np.zeros(7)])
    plant.SetPositions(pc, sys_.GetOutputPort("plant_positions").Eval(ctx))
    _pose_close(plant.EvalBodyPoseInWorld(pc, h.tray_body), h.X_W_tray0)
    _pose_close(plant.EvalBodyPoseInWorld(pc, h.cup_body), h.X_W_cup0)


def test_a_non_finite_command_is_a_sensor_error(arms):
    _, _, sys_ = arms
    ctx = sys_.CreateDefaultContext()
    bad = np.r_[START_Q_LEFT, np.zeros(7)]
    bad[3] = np.nan
    sys_.GetInputPort("left_desired_state").FixValue(ctx, bad)
    sys_.GetInputPort("right_desired_state").FixValue(ctx, np.r_[START_Q_RIGHT, np.zeros(7)])
    with pytest.raises(SensorError, match="KinematicArms"):
        sys_.CalcForcedDiscreteVariableUpdate(ctx, sys_.AllocateDiscreteVariables())
    with pytest.raises(ValueError, match="period"):
        KinematicArms(arms[0], arms[1], 0.0)


def test_kinematic_mode_runs_the_paper_setting_end_to_end(tmp_path):
    from pmaf_drake.scenario import overlay_text

    sc = load_scenario(name="dual_arm_static_1", text=overlay_text("paper"))
    res = run(sc, mode="kinematic", output_dir=tmp_path, plots=False)
    m = res.metrics
    assert m["mode"] == "kinematic"
    assert m["paper_success"] and m["reached_goal"] and m["tray_at_goal"], m["failure_reason"]
    assert m["control_point_clearance_m"] >= 0.0 and not m["joint_limit_violation"]
    # nothing of the tray and cup is simulated: null, never a made-up value
    assert m["cup_on_tray"] is None and m["tray_held"] is None and m["max_cup_shift_mm"] is None
    assert m["max_tilt_deg"] < 5.0 + 1e-6        # the tilt task's set, seen on the carried tray
    assert m["tracking_error_mm"]["mean"] < 1.0
    # the lock-step keeps the planner's point within max_lead (3 cm) of the arms, plus the one
    # planner step (v_max T_c = 2 mm) it may take before it waits; 1 mm for the arms' 1 ms lag and
    # the 10 ms sampling of the lead check
    bound = 1e3 * (sc.planner.max_lead + sc.planner.v_max / sc.planner.rate_hz) + 1.0
    assert 0.0 < m["plan_lag_mm"]["mean"] <= m["plan_lag_mm"]["max"] <= bound
    # the logged arms are the controller's commanded joints one control period (1 ms) earlier
    t_c, qc = res.logs["commanded_joints"]
    t_p, qp = res.logs["plant_state"]
    st = res.station
    plant, h = st.plant, st.scene
    idx = [plant.GetJointByName(f"panda_joint{j + 1}", inst).position_start()
           for inst in (h.left, h.right) for j in range(7)]
    k = min(len(t_c), len(t_p))
    assert np.allclose(t_c[:k], t_p[:k])
    lag = np.abs(qp[:k, idx] - qc[:k])
    assert 0.0 < lag.max() <= 0.1 * np.abs(np.diff(qc[:k], axis=0)).max() * 1.5


# Generated scene 70 of seed 0: a barrier sphere drifting at 2 cm/s passes below the goal.
DRIFT_PAST_GOAL = """
name: drift_past_goal
duration: 20.0
seed: 1691649925
goal: {position: [0.5, 0.0, 0.8], tolerance: 0.01}
obstacles:
- {center: [-0.0845, -0.0473, 0.6024], radii: [0.2293, 0.2293, 0.2293], velocity: [0.0198, 0.0, -0.0056]}
- {center: [-0.0845, -0.0473, 0.007], radii: [0.1682, 0.1682, 0.1682], velocity: [0.0198, 0.0, -0.0056]}
- {center: [-0.1177, 0.0123, 0.5759], radii: [0.1063, 0.1063, 0.1063], velocity: [0.0412, -0.0045, 0.0685]}
planner: {workspace_limits: [1.0, -1.0, 0.3, -0.3, 1.1, 0.2], gate: GATE}
"""


def test_the_approaching_gate_lets_the_plan_reach_a_goal_a_slow_sphere_drifts_past():
    """With gate 'static' the drifting sphere's circular field stays on inside the approach gate and
    holds the plan circling the goal (it timed out at 40 s in every batch); 'approaching' switches
    it off there (about 20 s to contact, more than gate_time) and the tray reaches the goal."""
    res = {}
    for gate in ("static", "approaching"):
        sc = load_scenario(name="dual_arm_dyn_1", text=DRIFT_PAST_GOAL.replace("GATE", gate))
        res[gate] = run(sc, mode="kinematic", plots=False).metrics
    assert not res["static"]["reached_goal"]
    m = res["approaching"]
    assert m["paper_success"] and m["tray_at_goal"] and m["time_to_goal_s"] < 16.0, m["failure_reason"]


def test_kinematic_mode_refuses_what_needs_the_plant():
    with pytest.raises(ScenarioError, match="landing"):
        run(load_scenario(name="dual_arm_landing"), mode="kinematic", plots=False)
    with pytest.raises(ScenarioError, match="planner.kind"):
        run(load_scenario(name="dual_arm_static_1", text="{planner: {kind: none}}"), mode="kinematic", plots=False)
    with pytest.raises(ValueError, match="mode must be one of"):
        run(load_scenario(name="dual_arm_static_1"), mode="kinematics", plots=False)
    # point-mass mode refuses a landing as kinematic mode does (it used to drop it silently)
    with pytest.raises(ScenarioError, match="landing"):
        run(load_scenario(name="dual_arm_landing"), mode="point_mass", plots=False)
