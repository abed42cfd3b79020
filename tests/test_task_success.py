"""Task success: the command-limit and contact monitors alone on constructed inputs, the generator's
base-sweep rule, the task's failure order and keys, and the benchmark's failure classes."""
from __future__ import annotations

import numpy as np
import pytest

from pmaf_drake import metrics as M
from pmaf_drake.robot import QD_MAX, QDD_MAX, QDDD_MAX

DT = 0.001


# ---------------------------------------------------------------------------------------------
# CommandLimitMonitor
# ---------------------------------------------------------------------------------------------

def test_the_limits_are_the_pandas_published_ones():
    # Franka's datasheet (docs/task-success.md): the numbers the issue quotes
    assert QD_MAX.tolist() == [2.175] * 4 + [2.61] * 3
    assert QDD_MAX.tolist() == [15, 7.5, 10, 12.5, 15, 20, 20]
    assert QDDD_MAX.tolist() == [7500, 3750, 5000, 6250, 7500, 10000, 10000]


def _limit_record(q_stream):
    """Feeds the rows of q_stream to a CommandLimitMonitor one step at a time (fixed input, forced
    discrete update) and returns its record."""
    from pmaf_drake.systems.monitors import CommandLimitMonitor

    sys_ = CommandLimitMonitor(DT, QD_MAX, QDD_MAX, QDDD_MAX)
    ctx = sys_.CreateDefaultContext()
    port = sys_.get_input_port(0)
    state = sys_.AllocateDiscreteVariables()
    for k, q in enumerate(q_stream):
        ctx.SetTime(k * DT)
        port.FixValue(ctx, np.asarray(q, float))
        sys_.CalcForcedDiscreteVariableUpdate(ctx, state)
        ctx.SetDiscreteState(state)
    return sys_.record(ctx)


def _stream_from_jerk(jerk, joint):
    """q samples (7 joints, only ``joint`` moves) whose backward third differences are ``jerk``:
    the acceleration, velocity and position sums of it (q_0 = q_1 = q_2 = 0)."""
    qdd = np.concatenate([[0.0], np.cumsum(jerk) * DT])
    qd = np.concatenate([[0.0], np.cumsum(qdd) * DT])
    q = np.concatenate([[0.0], np.cumsum(qd) * DT])
    out = np.zeros((q.size, 7))
    out[:, joint] = q
    return out


@pytest.mark.parametrize("factor, over", [(0.99, False), (1.01, True)])
def test_velocity_inside_and_just_over(factor, over):
    n = 50
    q = np.zeros((n, 7))
    q[:, 4] = factor * QD_MAX[4] * DT * np.arange(n)           # constant velocity on joint 5
    rec = _limit_record(q)
    assert rec["velocity"]["peak_ratio"] == pytest.approx(factor, rel=1e-9)
    assert rec["velocity"]["over_s"] == pytest.approx((n - 1) * DT if over else 0.0)
    assert rec["acceleration"]["over_s"] == 0.0 and rec["jerk"]["over_s"] == 0.0


@pytest.mark.parametrize("factor, over", [(0.99, False), (1.01, True)])
def test_acceleration_inside_and_just_over(factor, over):
    n = 40
    t = DT * np.arange(n)
    q = np.zeros((n, 7))
    q[:, 1] = 0.5 * factor * QDD_MAX[1] * t ** 2                 # constant acceleration on joint 2 (7.5 rad/s²)
    rec = _limit_record(q)
    assert rec["acceleration"]["peak_ratio"] == pytest.approx(factor, rel=1e-6)
    assert rec["acceleration"]["over_s"] == pytest.approx((n - 2) * DT if over else 0.0)
    assert rec["velocity"]["peak_ratio"] < 1.0


@pytest.mark.parametrize("factor, over", [(0.99, False), (1.01, True)])
def test_jerk_inside_and_just_over(factor, over):
    n = 30
    # jerk +J, -J, +J...: the acceleration stays between 0 and J dt (3.75 rad/s² on joint 2)
    jerk = factor * QDDD_MAX[1] * np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    rec = _limit_record(_stream_from_jerk(jerk, 1))
    assert rec["jerk"]["peak_ratio"] == pytest.approx(factor, rel=1e-6)
    assert rec["jerk"]["over_s"] == pytest.approx(n * DT if over else 0.0)
    assert rec["acceleration"]["over_s"] == 0.0 and rec["velocity"]["over_s"] == 0.0
    assert M.commands_within_limits(rec) is (not over)


# ---------------------------------------------------------------------------------------------
# ContactMonitor on a constructed plant: a 5 cm ball on a prismatic x joint, one 10 cm obstacle
# ---------------------------------------------------------------------------------------------

BALL_R, OBST_R = 0.05, 0.10


def _contact_run(gap, obstacle_velocity=0.0, ball_velocity=0.0, t_end=0.05):
    from pydrake.geometry import Sphere
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
    from pydrake.multibody.tree import PrismaticJoint, SpatialInertia
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from pmaf_drake.scenario import ObstacleConfig
    from pmaf_drake.systems.monitors import ContactMonitor, plant_proximity_geometries
    from pmaf_drake.systems.obstacles import ObstacleSource

    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, time_step=DT)
    body = plant.AddRigidBody("ball", SpatialInertia.SolidSphereWithMass(1.0, BALL_R))
    joint = plant.AddJoint(PrismaticJoint("x", plant.world_frame(), body.body_frame(), [1.0, 0.0, 0.0]))
    plant.RegisterCollisionGeometry(body, RigidTransform(), Sphere(BALL_R), "ball", CoulombFriction(0.5, 0.5))
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    plant.Finalize()
    # the obstacle's surface `gap` beyond the ball's along +x, moving along -x at obstacle_velocity
    source = builder.AddSystem(ObstacleSource(
        [ObstacleConfig(center=[BALL_R + OBST_R + gap, 0.0, 0.0], radii=[OBST_R] * 3,
                        velocity=[-obstacle_velocity, 0.0, 0.0])], sg))
    builder.Connect(source.GetOutputPort("geometry_pose"), sg.get_source_pose_port(source.source_id))
    bodies = plant_proximity_geometries(plant, sg.model_inspector(), [body.model_instance()])
    source.exclude_contact_with(sg, bodies)
    monitor = builder.AddSystem(ContactMonitor(plant, source.geometry_ids, bodies, DT,
                                               plant.num_multibody_states(), body_names=["ball"],
                                               inspector=sg.model_inspector()))
    builder.Connect(sg.get_query_output_port(), monitor.GetInputPort("query_object"))
    builder.Connect(source.GetOutputPort("obstacles"), monitor.GetInputPort("obstacles"))
    builder.Connect(plant.get_state_output_port(), monitor.GetInputPort("plant_state"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    pc = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    joint.set_translation_rate(pc, ball_velocity)
    sim.AdvanceTo(t_end)
    return monitor.record(monitor.GetMyContextFromRoot(sim.get_context()))


def test_a_ball_clear_of_a_still_obstacle_has_its_distance_and_no_contact():
    rec = _contact_run(0.02)
    assert rec["min_clearance_m"] == pytest.approx(0.02, abs=1e-6)
    assert rec["min_clearance_body"] == "ball"
    assert rec["first_contact"] is None and rec["contacts"] == {}


def test_a_ball_beyond_the_tracked_distance_has_no_minimum_of_its_own():
    """Below ContactMonitor.TRACK_DISTANCE the minimum is exact; a ball that never comes that close
    is not queried every step, and its record leaves the minimum to the 10 ms clearance log."""
    from pmaf_drake.systems.monitors import ContactMonitor

    near = _contact_run(ContactMonitor.TRACK_DISTANCE - 0.005)
    assert near["min_clearance_m"] == pytest.approx(ContactMonitor.TRACK_DISTANCE - 0.005, abs=1e-6)
    far = _contact_run(ContactMonitor.TRACK_DISTANCE + 0.03)
    assert far["min_clearance_m"] is None and far["contacts"] == {} and far["first_contact"] is None


def test_a_ball_one_millimetre_inside_is_in_contact_from_the_start():
    rec = _contact_run(-0.001)
    assert rec["min_clearance_m"] == pytest.approx(-0.001, abs=1e-6)
    assert rec["contacts"] == {"ball": pytest.approx(-0.001, abs=1e-6)}
    assert rec["first_contact"]["time_s"] == 0.0 and rec["first_contact"]["obstacle"] == 0


@pytest.mark.parametrize("gap, touching", [(-1e-6, True), (1e-6, False)])
def test_just_touching_counts_as_contact_and_just_apart_does_not(gap, touching):
    rec = _contact_run(gap, t_end=0.01)
    assert rec["min_clearance_m"] == pytest.approx(gap, abs=1e-7)
    assert (rec["first_contact"] is not None) is touching


def test_an_obstacle_striking_a_still_ball_is_caught_at_the_first_step_and_the_speeds_say_who_moved():
    v, gap = 0.1, 0.0105                      # contact at gap / v = 0.105 s, between two 1 ms steps
    rec = _contact_run(gap, obstacle_velocity=v, t_end=0.12)
    first = rec["first_contact"]
    assert gap / v - 1e-9 <= first["time_s"] <= gap / v + DT + 1e-9
    assert first["body"] == "ball"
    assert first["obstacle_speed_toward_body_mps"] == pytest.approx(v, rel=1e-6)
    assert abs(first["body_speed_toward_obstacle_mps"]) < 1e-6
    # the running minimum is the surface distance at the time it was reached
    assert rec["min_clearance_m"] == pytest.approx(gap - v * rec["min_clearance_time_s"], abs=1e-6)


def test_a_fast_obstacle_from_afar_is_not_missed_while_the_monitor_looks_away():
    # 0.3 m away at 2 m/s: the monitor skips the far obstacle for slack / MAX_SPEED at a time
    v, gap = 2.0, 0.3005
    rec = _contact_run(gap, obstacle_velocity=v, t_end=0.17)
    assert gap / v - 1e-9 <= rec["first_contact"]["time_s"] <= gap / v + DT + 1e-9


def test_a_ball_driven_into_a_still_obstacle_has_its_own_speed_at_first_contact():
    v, gap = 0.2, 0.0101
    rec = _contact_run(gap, ball_velocity=v, t_end=0.08)
    first = rec["first_contact"]
    # within one step of the touch (the discrete plant's state at t is the one its step at t gives)
    assert gap / v - DT - 1e-9 <= first["time_s"] <= gap / v + DT + 1e-9
    assert first["body_speed_toward_obstacle_mps"] == pytest.approx(v, rel=1e-3)
    assert first["obstacle_speed_toward_body_mps"] == pytest.approx(0.0, abs=1e-12)


# ---------------------------------------------------------------------------------------------
# The generator's base-sweep rule
# ---------------------------------------------------------------------------------------------

def _scene_with(obstacle, duration=20.0):
    from pmaf_drake.scenario import load_scenario

    s = load_scenario(name="dual_arm_dyn_1")
    s.obstacles = [obstacle]
    s.duration = duration
    return s


def test_segment_distance_against_hand_cases():
    from pmaf_drake.benchmark.generator import segment_distance

    assert segment_distance([0, 0, 0], [1, 0, 0], [0.5, 1, -1], [0.5, 1, 1]) == pytest.approx(1.0)  # skew, 1 apart
    assert segment_distance([0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]) == pytest.approx(1.0)       # collinear
    assert segment_distance([0, 0, 0], [0, 0, 0], [3, 4, 0], [3, 4, 0]) == pytest.approx(5.0)       # two points
    assert segment_distance([0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 1, 0]) == 0.0                       # crossing


def test_an_obstacle_sweeping_through_a_base_before_the_end_is_redrawn():
    from pmaf_drake.benchmark.generator import GeneratorConfig, scene_problems
    from pmaf_drake.robot import LEFT_BASE_POSITION, SHOULDER_HEIGHT
    from pmaf_drake.scenario import ObstacleConfig

    r, speed = 0.1, 0.1
    base_mid = LEFT_BASE_POSITION + [0.0, 0.0, 0.5 * SHOULDER_HEIGHT]
    margin = GeneratorConfig().base_link_radius
    # moving along +x, reaching the left base's axis after 10 s: within a 20 s run, not within 8 s
    start = base_mid - [10.0 * speed, 0.0, 0.0]
    crossing = ObstacleConfig(center=start.tolist(), radii=[r] * 3, velocity=[speed, 0.0, 0.0])
    problems = scene_problems(_scene_with(crossing, 20.0), barrier_pair=None)
    assert any("left arm's base or link 1" in p for p in problems)
    # reaches within base_link_radius of the axis only 0.5 s after the run's end
    early_end = 10.0 - (r + margin) / speed - 0.5
    assert not any("base or link 1" in p for p in scene_problems(_scene_with(crossing, early_end), barrier_pair=None))
    # passing beside the axis at just over base_link_radius from its surface: allowed
    beside = ObstacleConfig(center=(start + [0.0, r + margin + 0.005, 0.0]).tolist(), radii=[r] * 3,
                            velocity=[speed, 0.0, 0.0])
    assert not any("base or link 1" in p for p in scene_problems(_scene_with(beside), barrier_pair=None))
    over = ObstacleConfig(center=(start + [0.0, r + margin - 0.005, 0.0]).tolist(), radii=[r] * 3,
                          velocity=[speed, 0.0, 0.0])
    assert any("base or link 1" in p for p in scene_problems(_scene_with(over), barrier_pair=None))


def test_generated_scenes_keep_clear_of_the_bases():
    from pmaf_drake.benchmark.generator import GeneratorConfig, base_sweep_distances, generate_scene

    for i in range(5):
        assert base_sweep_distances(generate_scene(0, i)).min() >= GeneratorConfig().base_link_radius


# ---------------------------------------------------------------------------------------------
# The task's conditions, their order, the keys
# ---------------------------------------------------------------------------------------------

def _task_metrics(**kw):
    m = M.empty_metrics(type("S", (), {"name": "s", "planner": type("P", (), {"kind": "cfp"})()})(), "full")
    m.update(reached_goal=True, final_goal_error_m=0.004, tray_at_goal=True, tray_settled=True, tray_held=True,
             cup_on_tray=True, max_cup_shift_mm=0.5, collision=False, joint_limit_violation=False,
             command_limits={n: {"peak_ratio": 0.5, "over_s": 0.0} for n in ("velocity", "acceleration", "jerk")},
             within_limits=True)
    m.update(kw)
    return m


def test_every_condition_met_is_a_task_success():
    m = _task_metrics()
    M.set_task_outcome(m)
    assert m["task_success"] is True and m["success"] is True and m["failures"] == [] and m["failure_reason"] is None


def test_failures_come_in_the_fixed_order_and_the_reason_is_the_first():
    limits = {"velocity": {"peak_ratio": 0.5, "over_s": 0.0}, "acceleration": {"peak_ratio": 6.0, "over_s": 0.02},
              "jerk": {"peak_ratio": 0.9, "over_s": 0.0}}
    m = _task_metrics(final_goal_error_m=0.19, tray_at_goal=False, tray_settled=False, cup_on_tray=False,
                      max_cup_shift_mm=41.0, collision=True, min_clearance_m=-0.03,
                      contacts={"left_panda/panda_link7": -0.03},
                      first_contact={"time_s": 4.2, "body": "left_panda/panda_link7", "obstacle": 2},
                      joint_limit_violation=True, command_limits=limits, within_limits=False)
    M.set_task_outcome(m)
    assert m["failures"] == [
        "the tray ended 0.19 m short of the goal",
        "the cup left the tray (slid 41 mm)",
        "left_panda/panda_link7 touched obstacle 2 at 4.20 s (deepest contact 3.0 cm)",
        "a joint left its range",
        "commanded joint acceleration 6.00 times its limit at the peak, 0.020 s over"]
    assert m["failure_reason"] == m["failures"][0] and m["success"] is False and m["task_success"] is False
    assert len(M.TASK_CONDITIONS) == 6


def test_the_controllers_stop_reason_explains_a_tray_short_of_the_goal():
    m = _task_metrics(final_goal_error_m=0.3, tray_at_goal=False, tray_settled=False)
    M.set_task_outcome(m, "no contact-free passage: stopped and holding clear")
    assert m["failure_reason"] == "no contact-free passage: stopped and holding clear"


def test_a_tray_at_the_goal_that_had_not_settled_fails():
    m = _task_metrics(tray_settled=False)
    M.set_task_outcome(m)
    assert m["failure_reason"] == "the tray had not settled at the goal when the run ended"


def test_null_conditions_do_not_fail_in_kinematic_mode():
    m = _task_metrics(tray_held=None, cup_on_tray=None, max_cup_shift_mm=None)
    M.set_task_outcome(m)
    assert m["task_success"] is True


def test_tray_settled_needs_the_last_second_inside_the_radius():
    t = np.arange(0.0, 3.0001, 0.01)
    goal = np.array([0.5, 0.0, 0.6])
    p = np.tile(goal, (t.size, 1))
    p[:, 0] += np.where(t < 1.9, 0.2, 0.005)                    # arrives at 1.9 s, 1.1 s before the end
    assert M.tray_settled(t, p, goal, 0.015)
    p[t > 2.5, 0] = goal[0] + 0.02                               # leaves the radius at the end
    assert not M.tray_settled(t, p, goal, 0.015)
    p[:, 0] = goal[0] + np.where(t < 2.1, 0.2, 0.005)           # arrives only 0.9 s before the end
    assert not M.tray_settled(t, p, goal, 0.015)
    assert not M.tray_settled(t[:50], p[:50], goal, 1.0)         # shorter than the settling time


def test_runs_wait_for_the_tray_by_default():
    from pmaf_drake.scenario import load_scenario

    assert load_scenario(name="dual_arm_static_1").simulation.wait_for_tray is True


def test_the_metric_keys_hold_the_task_and_the_papers_criterion():
    for key in ("success", "task_success", "paper_success", "failure_reason", "failures", "tray_settled",
                "first_contact", "command_limits", "within_limits"):
        assert key in M.METRIC_KEYS
    from pmaf_drake.cli import JSON_LINE_KEYS

    assert {"success", "paper_success", "within_limits", "failure_reason"} <= set(JSON_LINE_KEYS)


# ---------------------------------------------------------------------------------------------
# The benchmark's failure classes
# ---------------------------------------------------------------------------------------------

def _row(**kw):
    r = {"status": "ok", "mode": "full", "planner": "cfp", "success": False, "paper_success": True,
         "collision": False, "cup_on_tray": True, "tray_at_goal": True, "tray_settled": True,
         "within_limits": True, "joint_limit_violation": False}
    r.update(kw)
    return r


def test_failure_classes_of_constructed_rows():
    from pmaf_drake.benchmark import report as R

    C = R.FAILURE_CLASSES
    assert R.failure_classes(_row(success=True)) == []
    assert R.failure_classes(_row(collision=True, **{"first_contact.body_speed_toward_obstacle_mps": 0.2})) == [C[0]]
    assert R.failure_classes(_row(collision=True, **{"first_contact.body_speed_toward_obstacle_mps": 0.0})) == [C[1]]
    assert R.failure_classes(_row(collision=True, **{"first_contact.body_speed_toward_obstacle_mps": -0.05})) == [C[1]]
    assert R.failure_classes(_row(cup_on_tray=False)) == [C[2]]
    assert R.failure_classes(_row(tray_at_goal=False, tray_settled=False)) == [C[3]]
    assert R.failure_classes(_row(within_limits=False)) == [C[4]]
    assert R.failure_classes(_row(joint_limit_violation=True)) == [C[4]]
    assert R.failure_classes(_row(status="timeout")) == [C[5]]
    both = R.failure_classes(_row(collision=True, cup_on_tray=False, within_limits=False,
                                  **{"first_contact.body_speed_toward_obstacle_mps": 0.3}))
    assert both == [C[0], C[2], C[4]]


def test_the_task_table_counts_the_classes_and_the_short_reasons():
    from pmaf_drake.benchmark import report as R

    rows = [_row(success=True),
            _row(collision=True, within_limits=False, **{"first_contact.body_speed_toward_obstacle_mps": 0.3}),
            _row(tray_at_goal=False, tray_settled=False, paper_success=False,
                 failure_reason="the tray ended 0.19 m short of the goal",
                 **{"failures.0": "the tray ended 0.19 m short of the goal"})]
    text = R.table_task_success(rows)
    line = [l for l in text.splitlines() if l.startswith("| full | CFP")][0]
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[2:6] == ["3", "33.3", "66.7", "66.7"]
    # moved into: 1 run, primary; struck: 0; cup: 0; short: 1, primary; limits: 1, not primary
    assert cells[6:11] == ["1; 1", "0; 0", "0; 0", "1; 1", "1; 0"]
    assert "tray short of the goal: the tray ended … m short of the goal (1)" in text
