"""The momentum observer (slac/momentum_observer.py, systems/momentum_observer.py) against the plant:
one Panda (models/panda) with a welded payload, its joints on PD servos. The oracle is the plant's
own contact results (a press onto a table, at rest and sliding) or the force the test applies (a
constant push); a fast joint move in free space is the task switch."""
import numpy as np
import pytest
from pydrake.geometry import AddContactMaterial, Box, ProximityProperties, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (AddMultibodyPlant, CoulombFriction, ExternallyAppliedSpatialForce,
                                     MultibodyPlantConfig)
from pydrake.multibody.tree import PdControllerGains, SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import ConstantValueSource, TrajectorySource
from pydrake.common.value import AbstractValue
from pydrake.trajectories import PiecewisePolynomial

from pmaf_drake.scene import configure_parser
from pmaf_drake.slac.momentum_observer import (ObserverState, mass_matrix_rate_times_v, observer_step)
from pmaf_drake.systems.momentum_observer import MomentumObserverWrenchEstimator
from pmaf_drake.systems.wrench_estimator import WrenchEstimator

Q0 = np.array([0, -np.pi / 4, 0, -3 * np.pi / 4, 0, np.pi / 2, np.pi / 4])  # ee points down
PAYLOAD_HALF = 0.01
FOOT_RADIUS = 0.02
Z_PAYLOAD_BOTTOM = 0.4668820523  # at Q0


def _build(press_depth=None, slide_rate=0.0, push=None, move=None, t_end=3.0):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=1e-3, discrete_contact_approximation="sap", contact_model="point"), builder)
    (arm,) = configure_parser(Parser(plant)).AddModels(url="package://pmaf_drake_models/panda/panda.sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("panda_link0", arm))
    ee = plant.GetFrameByName("panda_ee", arm)
    payload = plant.AddRigidBody("payload", plant.AddModelInstance("payload"),
                                 SpatialInertia.SolidBoxWithMass(0.3, 0.12, 0.12, 2 * PAYLOAD_HALF))
    plant.WeldFrames(ee, payload.body_frame(), RigidTransform([0, 0, PAYLOAD_HALF]))
    if press_depth is not None:
        props = ProximityProperties()
        AddContactMaterial(dissipation=2.0, point_stiffness=2e4, friction=CoulombFriction(0.4, 0.4),
                           properties=props)
        plant.RegisterCollisionGeometry(payload, RigidTransform([0, 0, PAYLOAD_HALF - FOOT_RADIUS]),
                                        Sphere(FOOT_RADIUS), "payload_foot", props)
        z_top = Z_PAYLOAD_BOTTOM + press_depth
        plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform([0.42, 0, z_top - 0.05]),
                                        Box(0.4, 0.6, 0.1), "table", props)
    plant.Finalize()
    for a in plant.GetJointActuatorIndices(arm):
        plant.get_joint_actuator(a).set_controller_gains(PdControllerGains(p=600.0, d=50.0))
    if move is not None:   # the task switch: joints 1, 2, 4 step to a new speed and back
        dq = np.array([0.8, -0.6, 0.0, 0.7, 0.0, 0.0, 0.0])
        times = [0.0, 0.5, 0.5 + move, 0.5 + 2 * move, t_end]
        q_path = [Q0, Q0, Q0 + 0.5 * move * dq, Q0 + move * dq, Q0 + move * dq]
        v_path = [np.zeros(7), np.zeros(7), dq, np.zeros(7), np.zeros(7)]
    else:
        qd = np.zeros(7)
        qd[0] = slide_rate
        times = [0.0, 0.5, t_end]
        q_path = [Q0, Q0, Q0 + qd * (t_end - 0.5)]
        v_path = [np.zeros(7), qd, qd]
    traj = PiecewisePolynomial.FirstOrderHold(times, np.vstack([np.column_stack(q_path), np.column_stack(v_path)]))
    src = builder.AddSystem(TrajectorySource(traj))
    builder.Connect(src.get_output_port(), plant.get_desired_state_input_port(arm))
    if push is not None:   # [f] applied to the payload at the ee origin, world axes, from t = 0
        F = ExternallyAppliedSpatialForce()
        F.body_index = payload.index()
        F.p_BoBq_B = np.array([0.0, 0.0, -PAYLOAD_HALF])     # the ee origin in the payload frame
        F.F_Bq_W = SpatialForce(np.zeros(3), np.asarray(push, float))
        push_src = builder.AddSystem(ConstantValueSource(AbstractValue.Make([F])))
        builder.Connect(push_src.get_output_port(), plant.get_applied_spatial_force_input_port())
    obs = builder.AddSystem(MomentumObserverWrenchEstimator(plant, {"arm": arm}, period=1e-3))
    qs = builder.AddSystem(WrenchEstimator(plant, {"arm": arm}))
    for est in (obs, qs):
        builder.Connect(plant.get_state_output_port(arm), est.GetInputPort("arm_state"))
        builder.Connect(plant.get_net_actuation_output_port(arm), est.GetInputPort("arm_actuation"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    pctx = plant.GetMyMutableContextFromRoot(ctx)
    plant.SetPositions(pctx, arm, Q0)
    plant.get_actuation_input_port(arm).FixValue(pctx, np.zeros(7))
    return sim, plant, arm, obs, qs, payload, ee


def _oracle(plant, plant_ctx, payload, ee):
    """Contact force and moment on the payload from ContactResults, about the ee origin."""
    cr = plant.get_contact_results_output_port().Eval(plant_ctx)
    p_ee = ee.CalcPoseInWorld(plant_ctx).translation()
    f, m = np.zeros(3), np.zeros(3)
    for i in range(cr.num_point_pair_contacts()):
        info = cr.point_pair_contact_info(i)
        F = info.contact_force()
        if info.bodyA_index() == payload.index():
            F = -F
        elif info.bodyB_index() != payload.index():
            continue
        f += F
        m += np.cross(info.contact_point() - p_ee, F)
    return np.r_[f, m]


def _record(sim, plant, obs, qs, payload, ee, t_end):
    rows = []

    def monitor(root):
        rows.append((root.get_time(), *_oracle(plant, plant.GetMyContextFromRoot(root), payload, ee),
                     *obs.GetOutputPort("arm_wrench").Eval(obs.GetMyContextFromRoot(root)),
                     *qs.GetOutputPort("arm_wrench").Eval(qs.GetMyContextFromRoot(root))))
        return EventStatus.Succeeded()

    sim.set_monitor(monitor)
    sim.AdvanceTo(t_end)
    sim.clear_monitor()
    return np.array(rows)  # t, oracle(6), observer(6), quasi-static(6)


def _means(rows, t0, t1, width=0.05):
    edges = np.arange(t0, t1 + 1e-9, width)
    return np.array([rows[(rows[:, 0] > a) & (rows[:, 0] <= b), 1:].mean(axis=0)
                     for a, b in zip(edges[:-1], edges[1:])])


def test_observer_step_is_a_first_order_lag_of_the_external_torque():
    """A 1-dof body, M = 2, no gravity or torque, an external torque of 3 from t = 0: p grows by
    3 dt per sample, and r follows 3 (1 − (1 − K dt)^k), the discrete first-order lag."""
    K, dt, m, tau_ext = 50.0, 1e-3, 2.0, 3.0
    s = observer_step(ObserverState.empty(1), np.array([0.0]), np.array([0.0]), K, dt)
    v = 0.0
    for k in range(1, 201):
        v += dt * tau_ext / m
        s = observer_step(s, np.array([m * v]), np.array([0.0]), K, dt)
        assert s.residual[0] == pytest.approx(tau_ext * (1 - (1 - K * dt) ** k), rel=1e-9)
    assert s.residual[0] == pytest.approx(tau_ext, abs=1e-3)


def test_mass_matrix_rate_against_an_analytic_two_link_arm():
    """Ṁ v of a planar two-link arm (unit masses at the tips, unit lengths): M12 = M21 = 1 + cos q2,
    M11 = 3 + 2 cos q2, M22 = 1, so Ṁ = −sin q2 q̇2 [[2, 1], [1, 0]]."""
    def M(q):
        c = np.cos(q[1])
        return np.array([[3 + 2 * c, 1 + c], [1 + c, 1.0]])
    q, v = np.array([0.3, 0.7]), np.array([-0.4, 1.3])
    expected = -np.sin(q[1]) * v[1] * np.array([[2.0, 1.0], [1.0, 0.0]]) @ v
    np.testing.assert_allclose(mass_matrix_rate_times_v(M, q, v), expected, rtol=1e-7)


def test_at_rest_on_the_table_within_1_n_of_the_contact_results():
    sim, plant, arm, obs, qs, payload, ee = _build(press_depth=0.004, t_end=2.0)
    rows = _record(sim, plant, obs, qs, payload, ee, 2.0)
    oracle, est = rows[-1, 1:7], rows[-1, 7:13]
    assert oracle[2] > 5.0, "not pressing"
    print(f"at rest: oracle {oracle[:3].round(2)} N, error {np.abs(est[:3] - oracle[:3]).max():.3f} N")
    assert np.abs(est[:3] - oracle[:3]).max() <= 1.0


def test_sliding_within_3_n_of_the_contact_results():
    sim, plant, arm, obs, qs, payload, ee = _build(press_depth=0.004, slide_rate=0.15, t_end=2.5)
    rows = _record(sim, plant, obs, qs, payload, ee, 2.5)
    w = _means(rows, 1.0, 2.5)
    oracle, est = w[:, 0:6], w[:, 6:12]
    assert np.linalg.norm(oracle[:, :2], axis=1).min() > 1.0, "no friction force: not sliding"
    assert oracle[:, 2].min() > 5.0, "not pressing"
    print(f"sliding: max error {np.abs(est[:, :3] - oracle[:, :3]).max():.3f} N (50 ms means)")
    assert np.abs(est[:, :3] - oracle[:, :3]).max() <= 3.0


def test_a_constant_push_is_read_back():
    push = np.array([4.0, -6.0, 8.0])
    sim, plant, arm, obs, qs, payload, ee = _build(push=push, t_end=1.0)
    rows = _record(sim, plant, obs, qs, payload, ee, 1.0)
    est = rows[-1, 7:13]
    print(f"push: error {np.abs(est[:3] - push).max():.3f} N")
    np.testing.assert_allclose(est[:3], push, atol=1.0)
    np.testing.assert_allclose(est[3:], 0.0, atol=0.2)


def test_quiet_at_a_task_switch_where_the_quasi_static_estimate_is_not():
    """Free space, the joints step to 0.6–0.8 rad/s and back within 0.15 s each: no contact, so the
    observer must stay at or under 5 N (the issue's bound for the carry); the quasi-static estimate,
    which drops M v̇, reads the arm's own acceleration as a force."""
    sim, plant, arm, obs, qs, payload, ee = _build(move=0.15, t_end=1.5)
    rows = _record(sim, plant, obs, qs, payload, ee, 1.5)
    assert np.all(rows[:, 1:7] == 0.0)                     # no contact at all
    q_end = plant.GetPositions(plant.GetMyContextFromRoot(sim.get_context()), arm)
    assert np.abs(q_end - Q0).max() > 0.08, "the arm did not move"
    observer_peak = np.linalg.norm(rows[:, 7:10], axis=1).max()
    quasi_static_peak = np.linalg.norm(rows[:, 13:16], axis=1).max()
    print(f"task switch: observer peak {observer_peak:.2f} N, quasi-static peak {quasi_static_peak:.1f} N")
    assert observer_peak <= 5.0
    assert quasi_static_peak > 2 * observer_peak and quasi_static_peak > 5.0


def test_bad_settings_are_refused():
    sim, plant, arm, obs, qs, payload, ee = _build(t_end=1.0)
    with pytest.raises(ValueError, match="gain"):
        MomentumObserverWrenchEstimator(plant, {"arm": arm}, period=1e-3, gain=2000.0)


def test_unexpected_contact_metric_on_hand_made_logs():
    """A constant payload (tared away), then a 15 N push on the tray from 2.0 to 2.5 s in the carry,
    and a larger one after the landing started (not counted)."""
    from pmaf_drake.contact_metrics import unexpected_contact_from_logs

    t = np.arange(0.0, 6.0, 0.01)
    payload = np.array([0.0, 0.0, 20.0, 0.1, 0.0, 0.0])
    wc = np.tile(payload, (t.size, 1))
    push = (t >= 2.0) & (t < 2.5)
    wc[push, 0] += 15.0
    wc[t >= 4.5, 2] += 40.0                      # the landing's contact
    half = wc * 0.5
    mode = (t >= 4.0).astype(float)[:, None]
    logs = {"observer_combined_wrench": (t, wc), "observer_left_wrench": (t, half),
            "observer_right_wrench": (t, half), "slac_mode": (t, mode)}
    c = unexpected_contact_from_logs(logs)
    assert c["detected"] and c["body"] == "tray"
    assert c["time_s"] == pytest.approx(2.0, abs=0.011)
    assert c["peak_force_n"] == pytest.approx(15.0)
    quiet = unexpected_contact_from_logs({**logs, "observer_combined_wrench": (t, np.tile(payload, (t.size, 1)))})
    assert not quiet["detected"] and quiet["max_carry_force_n"] == pytest.approx(0.0)
    assert quiet["max_carry_arm_force_n"] == pytest.approx(7.5)    # the push, seen on each arm's half
    assert unexpected_contact_from_logs({}) is None
    # a squeeze between the hands (equal and opposite, 30 N) is no contact; nor is the payload's
    # own inertia once its m·a is added back
    squeeze = np.zeros((t.size, 6))
    squeeze[push, 1] = 30.0
    shaken = np.tile(payload, (t.size, 1))
    m_a = np.zeros((t.size, 3))
    m_a[push, 0] = 15.0
    shaken[:, :3] -= m_a
    c = unexpected_contact_from_logs({"observer_combined_wrench": (t, shaken), "observer_left_wrench": (t, half + squeeze),
                                      "observer_right_wrench": (t, half - squeeze), "slac_mode": (t, mode)}, m_a)
    assert not c["detected"] and c["max_carry_force_n"] == pytest.approx(0.0)
    assert c["max_carry_arm_force_n"] > 30.0
