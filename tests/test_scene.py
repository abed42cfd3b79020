"""The scene builder and the gravity feed-forward: the tray is held by the weld constraints, the
cup stays on it, the arms hold still; the cup slides on a steep tray; releasing the welds drops the
tray; the feed-forward equals finite differences of the potential energy."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.tree import JointActuatorIndex, PdControllerGains
from pydrake.multibody.plant import (
    AddMultibodyPlantSceneGraph,
    DiscreteContactApproximation,
    MultibodyPlant,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from pmaf_drake import robot, scene
from pmaf_drake.systems.gravity import GravityFeedforward

G = 9.81


def build_hold_diagram():
    """Plant + scene graph + constant desired state at the start joints + gravity feed-forward."""
    builder = DiagramBuilder()
    plant, _ = scene.add_plant(builder)
    h = scene.add_dual_panda_scene(plant)
    ff = builder.AddNamedSystem("gravity", GravityFeedforward(plant, h))
    builder.Connect(plant.get_state_output_port(), ff.GetInputPort("plant_state"))
    x_left, x_right = scene.start_desired_state(h)
    for arm, x_d, side in ((h.left, x_left, "left"), (h.right, x_right, "right")):
        src = builder.AddSystem(ConstantVectorSource(x_d))
        builder.Connect(src.get_output_port(), plant.get_desired_state_input_port(arm))
        builder.Connect(ff.GetOutputPort(f"{side}_actuation"), plant.get_actuation_input_port(arm))
    return builder.Build(), plant, h


@pytest.fixture(scope="module")
def hold():
    return build_hold_diagram()


def _snapshot(plant, context, h):
    return dict(
        tray=h.tray_body.EvalPoseInWorld(context),
        cup=h.cup_body.EvalPoseInWorld(context),
        left=h.left_ee.CalcPoseInWorld(context),
        right=h.right_ee.CalcPoseInWorld(context),
    )


def _check_holding(plant, context, h, start):
    now = _snapshot(plant, context, h)
    for key in ("tray", "left", "right"):
        drift = np.linalg.norm(now[key].translation() - start[key].translation())
        assert drift < 1e-3, f"{key} drifted {drift * 1e3:.3f} mm"
    rel0 = start["tray"].inverse() @ start["cup"]
    rel = now["tray"].inverse() @ now["cup"]
    assert np.linalg.norm(rel.translation() - rel0.translation()) < 2e-3, "cup moved on the tray"
    # Both welds active and satisfied: the ee frame still coincides with its weld point on the tray.
    for cid, frame, X0 in ((h.left_weld, h.left_ee, start["left"]), (h.right_weld, h.right_ee, start["right"])):
        assert plant.GetConstraintActiveStatus(context, cid)
        X_tray_ee0 = start["tray"].inverse() @ X0
        X_err = (now["tray"] @ X_tray_ee0).inverse() @ frame.CalcPoseInWorld(context)
        assert np.linalg.norm(X_err.translation()) < 1e-4


def _simulate_hold(hold, duration):
    diagram, plant, h = hold
    simulator = Simulator(diagram)
    context = plant.GetMyContextFromRoot(simulator.get_mutable_context())
    start = _snapshot(plant, context, h)
    simulator.AdvanceTo(duration)
    _check_holding(plant, context, h, start)
    # The massless panda_ee body makes the reaction of panda_ee_joint the weld force exactly:
    # at rest the two hands carry the payload's weight between them (half each, as the
    # feed-forward splits it) and no moment.
    reactions = plant.get_reaction_forces_output_port().Eval(context)
    total = np.zeros(3)
    for arm in h.arms:
        joint = plant.GetJointByName("panda_ee_joint", arm)
        R_WJ = joint.frame_on_child().CalcPoseInWorld(context).rotation()
        force = R_WJ @ reactions[int(joint.index())].translational()
        torque = R_WJ @ reactions[int(joint.index())].rotational()
        np.testing.assert_allclose(force, [0, 0, h.payload_mass * G / 2], atol=0.05)
        np.testing.assert_allclose(torque, np.zeros(3), atol=0.01)
        total += force
    np.testing.assert_allclose(total, [0, 0, h.payload_mass * G], atol=1e-3)


def test_scene_handles_and_start_poses(hold):
    _, plant, h = hold
    context = plant.CreateDefaultContext()
    X_tray = h.tray_body.EvalPoseInWorld(context)
    p_l = h.left_ee.CalcPoseInWorld(context).translation()
    p_r = h.right_ee.CalcPoseInWorld(context).translation()
    np.testing.assert_allclose(X_tray.translation(), (p_l + p_r) / 2, atol=1e-12)
    R = X_tray.rotation().matrix()
    np.testing.assert_allclose(R[:, 2], [0, 0, 1], atol=1e-12)  # face level
    d = (p_r - p_l) / np.linalg.norm(p_r - p_l)
    assert R[:, 0] @ d == pytest.approx(1.0, abs=1e-9)  # long side along the hand line
    X_cup = h.cup_body.EvalPoseInWorld(context)
    np.testing.assert_allclose((X_tray.inverse() @ X_cup).translation(), [0, 0, scene.TRAY_THICKNESS / 2],
                               atol=1e-12)
    assert h.landing_surface is None
    # Every arm actuator is PD controlled (the GetJointActuatorIndices-before-Finalize pitfall).
    for arm in h.arms:
        indices = plant.GetJointActuatorIndices(arm)
        assert len(indices) == 7
        assert all(plant.get_joint_actuator(i).has_controller() for i in indices)
    assert plant.get_discrete_contact_approximation() == DiscreteContactApproximation.kSap
    assert plant.num_constraints() == 2


def test_holding_still_2s(hold):
    _simulate_hold(hold, 2.0)


@pytest.mark.slow
def test_holding_still_10s(hold):
    _simulate_hold(hold, 10.0)


def test_releasing_both_welds_drops_the_tray(hold):
    diagram, plant, h = hold
    simulator = Simulator(diagram)
    context = plant.GetMyContextFromRoot(simulator.get_mutable_context())
    simulator.AdvanceTo(0.05)
    z0 = h.tray_body.EvalPoseInWorld(context).translation()[2]
    for cid in h.welds:
        plant.SetConstraintActiveStatus(context, cid, False)
    simulator.AdvanceTo(0.35)
    z1 = h.tray_body.EvalPoseInWorld(context).translation()[2]
    # Free fall for 0.3 s is 0.44 m; require most of it.
    assert z0 - z1 > 0.3, (z0, z1)


def _tray_with_cup(cup_contact, X_P_tray, yaw_deg=0.0, carriage_axis=None):
    """Plant (not yet in a built diagram) with a tray welded at X_P_tray and the cup of
    ``cup_contact`` standing on its centre, turned by yaw_deg. P is the world, or with
    ``carriage_axis`` a 5 kg carriage on a PD-driven prismatic joint along that world axis (desired
    state through the tray instance's port). Returns (builder, plant, tray_body, cup_body)."""
    builder = DiagramBuilder()
    plant, _ = scene.add_plant(builder)
    parser = scene.configure_parser(Parser(plant))
    (tray,) = parser.AddModels(url="package://pmaf_drake_models/tray.sdf")
    (cup,) = parser.AddModels(url=scene.CUP_URLS[cup_contact])
    parent = plant.world_frame()
    if carriage_axis is not None:
        from pydrake.multibody.tree import PrismaticJoint, SpatialInertia, UnitInertia

        carriage = plant.AddRigidBody("carriage", tray, SpatialInertia(5.0, np.zeros(3), UnitInertia.SolidSphere(0.1)))
        joint = plant.AddJoint(PrismaticJoint("x", parent, carriage.body_frame(), carriage_axis))
        plant.AddJointActuator("x", joint).set_controller_gains(PdControllerGains(p=1e5, d=2e3))
        parent = carriage.body_frame()  # at the world origin while the joint is at 0
    plant.WeldFrames(parent, plant.GetFrameByName("tray", tray), X_P_tray)
    cup_body = plant.GetBodyByName("cup", cup)
    plant.SetDefaultFloatingBaseBodyPose(cup_body, X_P_tray @ RigidTransform(
        RotationMatrix.MakeZRotation(np.radians(yaw_deg)), [0, 0, scene.TRAY_THICKNESS / 2]))
    plant.Finalize()
    return builder, plant, plant.GetBodyByName("tray", tray), cup_body


def _cup_in_tray(context, tray_body, cup_body):
    """Pose of the cup's frame in the tray's frame."""
    return tray_body.EvalPoseInWorld(context).inverse() @ cup_body.EvalPoseInWorld(context)


def _cup_on_tilted_tray(tilt_deg, cup_contact="feet", duration=0.3, yaw_deg=0.0):
    """A tray welded to the world, tilted by tilt_deg about its y axis, cup on its centre (turned
    by yaw_deg about its own axis). Returns the cup's displacement along the tray's surface [m]
    and its pose in the tray frame."""
    X_W_tray = RigidTransform(RotationMatrix.MakeYRotation(np.radians(tilt_deg)), [0, 0, 0.5])
    builder, plant, tray, cup = _tray_with_cup(cup_contact, X_W_tray, yaw_deg)
    simulator = Simulator(builder.Build())
    context = plant.GetMyContextFromRoot(simulator.get_mutable_context())
    simulator.AdvanceTo(duration)
    X = _cup_in_tray(context, tray, cup)
    return np.linalg.norm(X.translation()[:2]), X


def _tipped(X):
    """Angle [rad] between the cup's axis and the tray's normal."""
    return np.arccos(np.clip(X.rotation().matrix()[2, 2], -1.0, 1.0))


@pytest.mark.parametrize("cup_contact", ["feet", "hydroelastic"])
def test_cup_slides_on_a_steep_tray_and_sticks_on_a_shallow_one(cup_contact):
    # mu = 0.5 against 0.5: sliding starts at atan(0.5) = 26.6 deg (the platform notes measured 28).
    for tilt in (15.0, 25.0):
        slid, X = _cup_on_tilted_tray(tilt, cup_contact)
        assert slid < 1e-3, (tilt, slid)
        assert _tipped(X) < np.radians(0.5), (tilt, np.degrees(_tipped(X)))
    # Sliding with a = g (sin θ - 0.5 cos θ): 0.3 m/s^2 at 28 deg (1.4 cm in 0.3 s), 1.6 m/s^2 at
    # 35 deg (7 cm; still on the tray: half length 0.18 m). It slides upright: it does not tip.
    for tilt, lo, hi in ((28.0, 0.005, 0.03), (35.0, 0.04, 0.1)):
        slid, X = _cup_on_tilted_tray(tilt, cup_contact)
        assert lo < slid < hi, (tilt, slid)
        assert _tipped(X) < np.radians(3), (tilt, np.degrees(_tipped(X)))


def test_cup_feet_slide_upright_in_their_weakest_direction():
    # Turned by 22.5 deg the downhill direction points between two feet, where the support ring is
    # narrowest (apothem 0.032 cos 22.5 = 0.0296 m): the cup still slides and does not tip, since
    # mu = 0.5 < 0.0296 / 0.045 (centre of mass height).
    slid, X = _cup_on_tilted_tray(35.0, "feet", yaw_deg=22.5)
    assert 0.04 < slid < 0.1
    assert _tipped(X) < np.radians(3)


def test_cup_feet_carry_the_cup_and_its_body_stays_clear_of_the_tray():
    """Standing on the tray, only the feet touch it (eight point contacts, each carrying an eighth of
    the weight), and the raised body cylinder stays clear."""
    builder, plant, tray, cup = _tray_with_cup("feet", RigidTransform([0, 0, 0.5]))
    simulator = Simulator(builder.Build())
    context = plant.GetMyContextFromRoot(simulator.get_mutable_context())
    simulator.AdvanceTo(0.5)
    results = plant.get_contact_results_output_port().Eval(context)
    assert results.num_hydroelastic_contacts() == 0
    assert results.num_point_pair_contacts() == 8
    normal = [results.point_pair_contact_info(i).contact_force()[2] for i in range(8)]
    np.testing.assert_allclose(np.abs(normal), cup.default_mass() * G / 8, rtol=0.05)
    assert abs(_cup_in_tray(context, tray, cup).translation()[2] - scene.TRAY_THICKNESS / 2) < 1e-4


def _cup_on_shaken_tray(cup_contact, acc_g, tilt_deg, duration=1.0, freq=2.0):
    """A tray (tilted by tilt_deg about y) on a carriage that a stiff PD drives along x as
    x = A (1 - cos ωt), peak acceleration acc_g · g; cup on its centre. Returns the cup's largest
    displacement on the tray [m]."""
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    X_C_tray = RigidTransform(RotationMatrix.MakeYRotation(np.radians(tilt_deg)), [0, 0, 0.5])
    builder, plant, tray, cup = _tray_with_cup(cup_contact, X_C_tray, carriage_axis=[1, 0, 0])
    w = 2 * np.pi * freq
    amplitude = acc_g * G / w ** 2
    t = np.linspace(0.0, duration, 1001)
    x = np.vstack([amplitude * (1 - np.cos(w * t)), amplitude * w * np.sin(w * t)])
    src = builder.AddSystem(TrajectorySource(PiecewisePolynomial.CubicShapePreserving(t, x, False)))
    builder.Connect(src.get_output_port(), plant.get_desired_state_input_port(tray.model_instance()))
    simulator = Simulator(builder.Build())
    context = plant.GetMyContextFromRoot(simulator.get_mutable_context())
    shift = 0.0
    for t_k in np.arange(0.01, duration + 1e-9, 0.01):
        simulator.AdvanceTo(t_k)
        shift = max(shift, float(np.linalg.norm(_cup_in_tray(context, tray, cup).translation()[:2])))
    return shift


@pytest.mark.parametrize("cup_contact", ["feet", "hydroelastic"])
def test_cup_on_a_shaken_tray_sticks_below_the_friction_limit_and_slides_above(cup_contact):
    # Level tray, 0.45 g back and forth: below mu g, the cup must not creep.
    assert _cup_on_shaken_tray(cup_contact, 0.45, 0.0) < 1e-4
    # Tilted by 5 deg the downhill push reaches g (0.45 cos 5 + sin 5) = 0.54 g > mu g (less the
    # normal-force change): it slides, by millimetres per half cycle.
    assert 2e-3 < _cup_on_shaken_tray(cup_contact, 0.45, 5.0) < 3e-2


def test_unknown_cup_contact_is_reported():
    with pytest.raises(ValueError, match="cup_contact"):
        scene.add_dual_panda_scene(MultibodyPlant(scene.TIME_STEP), cup_contact="spheres")


def test_landing_surface_welded_at_given_pose():
    plant = MultibodyPlant(scene.TIME_STEP)
    X = RigidTransform(RollPitchYaw(0.0, 0.0, 0.3), [0.5, 0.0, 0.3])
    h = scene.add_dual_panda_scene(plant, landing_surface_pose=X)
    body = plant.GetBodyByName("landing_surface", h.landing_surface)
    np.testing.assert_allclose(body.EvalPoseInWorld(plant.CreateDefaultContext()).GetAsMatrix4(),
                               X.GetAsMatrix4(), atol=1e-12)


def test_bad_arguments_are_reported():
    with pytest.raises(ValueError, match="discrete"):
        scene.add_dual_panda_scene(MultibodyPlant(0.0))
    q = robot.START_Q_LEFT.copy()
    q[3] = 0.5  # joint 4 must be in [-3.0718, -0.0698]
    with pytest.raises(ValueError, match=r"q_left\[3\]"):
        scene.add_dual_panda_scene(MultibodyPlant(scene.TIME_STEP), q_left=q)
    with pytest.raises(ValueError, match="q_right"):
        scene.add_dual_panda_scene(MultibodyPlant(scene.TIME_STEP), q_right=np.zeros(6))
    with pytest.raises(ValueError, match="pd_gains"):
        scene.add_dual_panda_scene(MultibodyPlant(scene.TIME_STEP), pd_gains=(600.0, -1.0))
    plant = MultibodyPlant(scene.TIME_STEP)
    plant.Finalize()
    with pytest.raises(ValueError, match="finalized"):
        scene.add_dual_panda_scene(plant)
    with pytest.raises(ValueError, match="landing_surface_pose"):
        scene.add_dual_panda_scene(MultibodyPlant(scene.TIME_STEP), landing_surface_pose=[0, 0, 0])


# --- GravityFeedforward in isolation -----------------------------------------------------------

@pytest.fixture(scope="module")
def finalized_scene():
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=scene.TIME_STEP)
    h = scene.add_dual_panda_scene(plant)
    return plant, h


def _expected_feedforward(plant, h, x, scale):
    """tau = d/dq [V(q) + s (m g / 2) (z_ee_left + z_ee_right)] by central differences."""
    context = plant.CreateDefaultContext()
    nq = plant.num_positions()
    half_weight = scale * 0.5 * h.payload_mass * G

    def energy(q):
        plant.SetPositions(context, q)
        z = [f.CalcPoseInWorld(context).translation()[2] for f in (h.left_ee, h.right_ee)]
        return plant.CalcPotentialEnergy(context) + half_weight * sum(z)

    q0 = x[:nq].copy()
    out = []
    for arm in h.arms:
        tau = []
        for j in range(1, 8):
            k = plant.GetJointByName(f"panda_joint{j}", arm).position_start()
            step = 1e-6
            qp, qm = q0.copy(), q0.copy()
            qp[k] += step
            qm[k] -= step
            tau.append((energy(qp) - energy(qm)) / (2 * step))
        out.append(np.array(tau))
    return out


@pytest.mark.parametrize("scale", [None, 0.0, 0.5])
def test_gravity_feedforward_equals_potential_energy_gradient(finalized_scene, scale):
    plant, h = finalized_scene
    system = GravityFeedforward(plant, h)
    context = system.CreateDefaultContext()
    rng = np.random.default_rng(3)
    plant_context = plant.CreateDefaultContext()
    for arm in h.arms:
        lo = [plant.GetJointByName(f"panda_joint{j}", arm).position_lower_limits()[0] for j in range(1, 8)]
        hi = [plant.GetJointByName(f"panda_joint{j}", arm).position_upper_limits()[0] for j in range(1, 8)]
        plant.SetPositions(plant_context, arm, rng.uniform(lo, hi))
        plant.SetVelocities(plant_context, arm, rng.normal(size=7))  # velocities must not matter
    x = plant.GetPositionsAndVelocities(plant_context)
    system.GetInputPort("plant_state").FixValue(context, x)
    if scale is not None:
        system.GetInputPort("payload_scale").FixValue(context, [scale])
    left = system.GetOutputPort("left_actuation").Eval(context)
    right = system.GetOutputPort("right_actuation").Eval(context)
    exp_left, exp_right = _expected_feedforward(plant, h, x, 1.0 if scale is None else scale)
    np.testing.assert_allclose(left, exp_left, atol=2e-5)
    np.testing.assert_allclose(right, exp_right, atol=2e-5)
    # The payload share is not negligible where it is on.
    if scale != 0.0:
        no_payload = _expected_feedforward(plant, h, x, 0.0)[0]
        assert np.max(np.abs(left - no_payload)) > 0.1


def test_gravity_feedforward_explicit_instances_and_errors(finalized_scene):
    plant, h = finalized_scene
    system = GravityFeedforward(plant, h.left, h.right)  # payload 0 by default
    context = system.CreateDefaultContext()
    x = plant.GetPositionsAndVelocities(plant.CreateDefaultContext())
    system.GetInputPort("plant_state").FixValue(context, x)
    expected = _expected_feedforward(plant, h, x, 0.0)
    np.testing.assert_allclose(system.GetOutputPort("left_actuation").Eval(context), expected[0],
                               atol=2e-5)
    x_bad = x.copy()
    x_bad[0] = np.nan
    system.GetInputPort("plant_state").FixValue(context, x_bad)
    with pytest.raises(RuntimeError, match="NaN"):
        system.GetOutputPort("left_actuation").Eval(context)
    with pytest.raises(ValueError, match="payload_mass"):
        GravityFeedforward(plant, h, payload_mass=-1.0)
    with pytest.raises(ValueError, match="7 actuated"):
        GravityFeedforward(plant, h.left, h.tray)
    unfinalized = MultibodyPlant(scene.TIME_STEP)
    with pytest.raises(ValueError, match="finalized"):
        GravityFeedforward(unfinalized, h)


def test_joint_limits_are_enforced_by_the_plant():
    """Commanding joint 4 past its upper limit (-0.0698) stops the joint at the limit."""
    builder = DiagramBuilder()
    plant, _ = scene.add_plant(builder)
    parser = scene.configure_parser(Parser(plant))
    (arm,) = parser.AddModels(url="package://pmaf_drake_models/panda/panda.sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("panda_link0", arm))
    for i in range(plant.num_actuators()):
        plant.get_joint_actuator(JointActuatorIndex(i)).set_controller_gains(PdControllerGains(p=600.0, d=50.0))
    plant.mutable_gravity_field().set_gravity_vector([0, 0, 0])
    plant.Finalize()
    q_d = np.array([0.0, 0.0, 0.0, -0.5, 0.0, 1.5, 0.0])
    q_d_past = q_d.copy()
    q_d_past[3] = 0.4
    builder.Connect(builder.AddSystem(ConstantVectorSource(np.r_[q_d_past, np.zeros(7)])).get_output_port(),
                    plant.get_desired_state_input_port(arm))
    builder.Connect(builder.AddSystem(ConstantVectorSource(np.zeros(7))).get_output_port(),
                    plant.get_actuation_input_port(arm))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = plant.GetMyContextFromRoot(simulator.get_mutable_context())
    plant.SetPositions(context, arm, q_d)
    simulator.AdvanceTo(1.0)
    q4 = plant.GetPositions(context, arm)[3]
    assert -0.0698 - 0.01 < q4 < -0.0698 + 2e-3, q4
