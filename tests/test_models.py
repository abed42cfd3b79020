"""Model files: they parse, carry the published Panda numbers, and Drake's kinematics of the
``panda_ee`` frame equals an independent modified-DH computation (docs/authors-code.md, "Set-up").

The expected numbers below are typed from Franka's published `franka_description` values and
docs/authors-code.md, not read from our model files or code.
"""

import numpy as np
import pytest
from pydrake.geometry import Box, QueryObject
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import RevoluteJoint
from pydrake.systems.framework import DiagramBuilder

from pmaf_drake import robot, scene

# --- published facts (Franka's franka_description) -----------------------------------------
LOWER = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
UPPER = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
VELOCITY = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
EFFORT = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
# libfranka's command limits (franka/rate_limiting.h)
ACCELERATION = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
JERK = [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]
# link: mass, com, (ixx, iyy, izz, ixy, ixz, iyz)
LINKS = {
    "panda_link0": (0.629769, (-0.041018, -0.00014, 0.049974), (0.00315, 0.00388, 0.004285, 8.2904e-07, 0.00015, 8.2299e-06)),
    "panda_link1": (4.970684, (0.003875, 0.002081, -0.04762), (0.70337, 0.70661, 0.009117, -0.000139, 0.006772, 0.019169)),
    "panda_link2": (0.646926, (-0.003141, -0.02872, 0.003495), (0.007962, 0.02811, 0.025995, -0.003925, 0.010254, 0.000704)),
    "panda_link3": (3.228604, (0.027518, 0.039252, -0.066502), (0.037242, 0.036155, 0.01083, -0.004761, -0.011396, -0.012805)),
    "panda_link4": (3.587895, (-0.05317, 0.104419, 0.027454), (0.025853, 0.019552, 0.028323, 0.007796, -0.001332, 0.008641)),
    "panda_link5": (1.225946, (-0.011953, 0.041065, -0.038437), (0.035549, 0.029474, 0.008627, -0.002117, -0.004037, 0.000229)),
    "panda_link6": (1.666555, (0.060149, -0.014117, -0.010517), (0.001964, 0.004354, 0.005433, 0.000109, -0.001158, 0.000341)),
    "panda_link7": (0.735522, (0.010517, -0.004252, 0.061597), (0.012516, 0.010027, 0.004815, -0.000428, -0.001196, -0.000741)),
    "panda_hand": (0.73, (-0.01, 0.0, 0.03), (0.001, 0.0025, 0.0017, 0.0, 0.0, 0.0)),
}

# --- independent modified-DH model (docs/authors-code.md, "Set-up") -----------------------
DH_D = [0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.2104]
DH_A = [0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088]
DH_ALPHA = [0.0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2]


def _rot_x(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rot_z(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _trans(x, y, z):
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def dh_ee(q, base_xyz, base_yaw):
    """World pose (4x4) of the control frame: base · Π Rx(α)·Tx(a)·Rz(q)·Tz(d)."""
    T = _trans(*base_xyz) @ _rot_z(base_yaw)
    for i in range(7):
        T = T @ _rot_x(DH_ALPHA[i]) @ _trans(DH_A[i], 0, 0) @ _rot_z(q[i]) @ _trans(0, 0, DH_D[i])
    return T


LEFT_BASE = ((-0.035, -0.75, 0.07), np.pi / 2)
RIGHT_BASE = ((-0.035, 0.75, 0.07), -np.pi / 2)
Q_LEFT = [1.387537, 1.308997, -1.570796, -0.610865, 0.0, 2.530727, 1.308997]
Q_RIGHT = [-1.404990, 1.308997, 1.570796, -0.610865, 0.0, 2.530727, -1.308997]


@pytest.fixture(scope="module")
def single_panda():
    plant = MultibodyPlant(0.0)
    parser = scene.configure_parser(Parser(plant))
    (instance,) = parser.AddModels(url="package://pmaf_drake_models/panda/panda.sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("panda_link0", instance))
    plant.Finalize()
    return plant, instance


@pytest.fixture(scope="module")
def dual_scene():
    """The full scene (directives + welds), in a diagram so that geometry queries work."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=scene.TIME_STEP)
    handles = scene.add_dual_panda_scene(plant)
    diagram = builder.Build()
    return diagram, plant, scene_graph, handles


def test_models_dir_and_package():
    d = scene.models_dir()
    for f in ("package.xml", "panda/panda.sdf", "table.sdf", "tray.sdf", "cup.sdf", "cup_hydroelastic.sdf",
              "landing_surface.sdf", "dual_panda.dmd.yaml"):
        assert (d / f).is_file(), f
    parser = scene.configure_parser(Parser(MultibodyPlant(0.0)))
    scene.configure_parser(parser)  # idempotent
    assert parser.package_map().GetPath("pmaf_drake_models") == str(d)


@pytest.mark.parametrize("name", ["table", "tray", "cup", "landing_surface"])
def test_object_files_parse(name):
    plant = MultibodyPlant(0.001)
    parser = scene.configure_parser(Parser(plant))
    (instance,) = parser.AddModels(url=f"package://pmaf_drake_models/{name}.sdf")
    assert plant.GetModelInstanceName(instance) == name
    body = plant.GetBodyByName({"table": "table_top"}.get(name, name), instance)
    assert body.default_mass() > 0


def test_joints_limits_actuators(single_panda):
    plant, instance = single_panda
    assert plant.num_positions() == 7 and plant.num_actuators() == 7
    for i in range(7):
        joint = plant.GetJointByName(f"panda_joint{i + 1}", instance)
        assert isinstance(joint, RevoluteJoint)
        np.testing.assert_allclose(joint.revolute_axis(), [0, 0, 1])
        assert joint.position_lower_limits()[0] == pytest.approx(LOWER[i], abs=1e-12)
        assert joint.position_upper_limits()[0] == pytest.approx(UPPER[i], abs=1e-12)
        assert joint.velocity_upper_limits()[0] == pytest.approx(VELOCITY[i], abs=1e-12)
        assert joint.velocity_lower_limits()[0] == pytest.approx(-VELOCITY[i], abs=1e-12)
        actuator = plant.GetJointActuatorByName(f"panda_joint{i + 1}", instance)
        assert actuator.joint().index() == joint.index()
        assert actuator.effort_limit() == pytest.approx(EFFORT[i], abs=1e-12)


def test_masses_and_inertias(single_panda):
    plant, instance = single_panda
    total = 0.0
    for name, (mass, com, (ixx, iyy, izz, ixy, ixz, iyz)) in LINKS.items():
        body = plant.GetBodyByName(name, instance)
        M = body.default_spatial_inertia()
        assert M.get_mass() == pytest.approx(mass, abs=1e-12), name
        np.testing.assert_allclose(M.get_com(), com, atol=1e-12, err_msg=name)
        # Published inertia is about the COM, in the link frame: shift Drake's (about Bo) there.
        I_com = M.Shift(M.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
        expected = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        np.testing.assert_allclose(I_com, expected, atol=1e-9, err_msg=name)
        total += mass
    assert plant.CalcTotalMass(plant.CreateDefaultContext(), [instance]) == pytest.approx(total + 2 * 0.015)


def test_ee_frame_is_flange_plus_01034_without_rotation(single_panda):
    plant, instance = single_panda
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(1)
    plant.SetPositions(context, rng.uniform(LOWER, UPPER))
    X_flange = plant.GetFrameByName("panda_link8", instance).CalcPoseInWorld(context)
    X_ee = plant.GetFrameByName("panda_ee", instance).CalcPoseInWorld(context)
    X = X_flange.inverse() @ X_ee
    np.testing.assert_allclose(X.GetAsMatrix4(), _trans(0, 0, 0.1034), atol=1e-12)
    # The hand carries the real hand's -45 deg yaw about the flange z.
    X_hand = plant.GetFrameByName("panda_hand", instance).CalcPoseInWorld(context)
    np.testing.assert_allclose((X_flange.inverse() @ X_hand).GetAsMatrix4(), _rot_z(-np.pi / 4), atol=1e-12)
    # The flange sits 0.107 above link7.
    X_7 = plant.GetFrameByName("panda_link7", instance).CalcPoseInWorld(context)
    np.testing.assert_allclose((X_7.inverse() @ X_flange).GetAsMatrix4(), _trans(0, 0, 0.107), atol=1e-12)


def test_ee_pose_matches_modified_dh_for_both_arms(dual_scene):
    _, plant, _, h = dual_scene
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(7)
    for _ in range(20):
        qs = {}
        for arm in (h.left, h.right):
            qs[arm] = rng.uniform(LOWER, UPPER)
            plant.SetPositions(context, arm, qs[arm])
        for arm, frame, (xyz, yaw) in ((h.left, h.left_ee, LEFT_BASE), (h.right, h.right_ee, RIGHT_BASE)):
            X_drake = frame.CalcPoseInWorld(context).GetAsMatrix4()
            np.testing.assert_allclose(X_drake, dh_ee(qs[arm], xyz, yaw), atol=1e-9)


def test_start_configuration_matches_reference(dual_scene):
    _, plant, _, h = dual_scene
    context = plant.CreateDefaultContext()  # default joints = the start joints
    np.testing.assert_allclose(plant.GetPositions(context, h.left), Q_LEFT, atol=1e-12)
    np.testing.assert_allclose(plant.GetPositions(context, h.right), Q_RIGHT, atol=1e-12)
    p_l = h.left_ee.CalcPoseInWorld(context).translation()
    p_r = h.right_ee.CalcPoseInWorld(context).translation()
    np.testing.assert_allclose((p_l + p_r) / 2, [-0.7570, 0.0063, 0.6185], atol=1e-3)
    assert np.linalg.norm(p_l - p_r) == pytest.approx(0.4275, abs=1e-3)
    # Independent DH gives the same start poses.
    np.testing.assert_allclose(p_l, dh_ee(Q_LEFT, *LEFT_BASE)[:3, 3], atol=1e-9)
    np.testing.assert_allclose(p_r, dh_ee(Q_RIGHT, *RIGHT_BASE)[:3, 3], atol=1e-9)
    # Bases welded at the DQ base poses.
    for arm, (xyz, yaw) in ((h.left, LEFT_BASE), (h.right, RIGHT_BASE)):
        X = plant.GetFrameByName("panda_link0", arm).CalcPoseInWorld(context).GetAsMatrix4()
        np.testing.assert_allclose(X, _trans(*xyz) @ _rot_z(yaw), atol=1e-12)


def _box_faces_z(plant, scene_graph, body):
    """(min z, max z) over the body's collision boxes, in world, at the default context."""
    inspector = scene_graph.model_inspector()
    context = plant.CreateDefaultContext()
    X_WB = body.EvalPoseInWorld(context)
    zs = []
    for g in plant.GetCollisionGeometriesForBody(body):
        shape = inspector.GetShape(g)
        assert isinstance(shape, Box)
        X_WG = X_WB @ inspector.GetPoseInFrame(g)
        half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
        zs.extend((X_WG.rotation().matrix() @ corners.T).T[:, 2] + X_WG.translation()[2])
    return min(zs), max(zs)


def test_table_top_at_base_height_and_below_workspace(dual_scene):
    _, plant, scene_graph, h = dual_scene
    lo, hi = _box_faces_z(plant, scene_graph, plant.GetBodyByName("table_top", h.table))
    assert hi == pytest.approx(0.07, abs=1e-12)
    assert lo >= 0.0
    tray_lo, tray_hi = _box_faces_z(plant, scene_graph, h.tray_body)
    assert tray_hi - tray_lo == pytest.approx(scene.TRAY_THICKNESS, abs=1e-12)


def test_only_contact_at_start_is_cup_on_tray(dual_scene):
    """Collision filters: at the start the arms touch nothing (not the table, not the tray, not
    themselves); the cup stands on the tray."""
    diagram, plant, scene_graph, h = dual_scene
    context = diagram.CreateDefaultContext()
    sg_context = scene_graph.GetMyContextFromRoot(context)
    query: QueryObject = scene_graph.get_query_output_port().Eval(sg_context)
    inspector = query.inspector()

    def owner(g):
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(g))
        return plant.GetModelInstanceName(body.model_instance())

    pairs = set()
    for pp in query.ComputePointPairPenetration():
        pairs.add(frozenset((owner(pp.id_A), owner(pp.id_B))))
    for sp in query.ComputeSignedDistancePairwiseClosestPoints(max_distance=1e-4):
        pairs.add(frozenset((owner(sp.id_A), owner(sp.id_B))))
    assert pairs <= {frozenset(("cup", "tray"))}, pairs


def test_masses_of_objects(dual_scene):
    _, plant, _, h = dual_scene
    assert h.tray_body.default_mass() == pytest.approx(0.5)
    assert h.cup_body.default_mass() == pytest.approx(0.2)
    assert h.payload_mass == pytest.approx(0.7)


# --- the robot module (pmaf_drake.robot) is the one source: published facts in, model files agree --


def test_the_robot_module_holds_the_published_panda():
    np.testing.assert_array_equal(robot.Q_MIN, LOWER)
    np.testing.assert_array_equal(robot.Q_MAX, UPPER)
    np.testing.assert_array_equal(robot.QD_MAX, VELOCITY)
    np.testing.assert_array_equal(robot.QDD_MAX, ACCELERATION)
    np.testing.assert_array_equal(robot.QDDD_MAX, JERK)
    np.testing.assert_array_equal(robot.TAU_MAX, EFFORT)
    np.testing.assert_allclose(robot.DH_D, DH_D, atol=1e-15)
    np.testing.assert_array_equal(robot.DH_A, DH_A)
    np.testing.assert_array_equal(robot.DH_ALPHA, DH_ALPHA)
    for (xyz, yaw), p, y in ((LEFT_BASE, robot.LEFT_BASE_POSITION, robot.LEFT_BASE_YAW),
                             (RIGHT_BASE, robot.RIGHT_BASE_POSITION, robot.RIGHT_BASE_YAW)):
        np.testing.assert_array_equal(p, xyz)
        assert y == yaw
    np.testing.assert_array_equal(robot.START_Q_LEFT, Q_LEFT)
    np.testing.assert_array_equal(robot.START_Q_RIGHT, Q_RIGHT)
    np.testing.assert_array_equal(robot.START_Q, Q_LEFT + Q_RIGHT)


def test_the_derived_set_up_numbers_follow_from_the_robot_module():
    """The start hand separation (rounded to 0.1 mm) and the shoulder-to-hand reach, recomputed
    here from the DH chain of this file."""
    p_l = dh_ee(Q_LEFT, *LEFT_BASE)[:3, 3]
    p_r = dh_ee(Q_RIGHT, *RIGHT_BASE)[:3, 3]
    assert abs(np.linalg.norm(p_r - p_l) - robot.START_HAND_SEPARATION) <= 0.5e-4
    assert robot.SHOULDER_HEIGHT == DH_D[0]
    # the reach: the three links from joint 2 to the control frame stretched out in a line
    rng = np.random.default_rng(3)
    far = 0.0
    for q in rng.uniform(LOWER, UPPER, size=(5000, 7)):
        T = dh_ee(q, (0, 0, 0), 0.0)
        far = max(far, np.linalg.norm(T[:3, 3] - [0, 0, DH_D[0]]))
    assert far <= robot.REACH + 1e-12
    assert far > robot.REACH - 0.05  # sampled, so a little short of the bound


def test_panda_sdf_carries_the_robot_module(single_panda):
    plant, instance = single_panda
    for i in range(7):
        joint = plant.GetJointByName(f"panda_joint{i + 1}", instance)
        assert joint.position_lower_limits()[0] == robot.Q_MIN[i]
        assert joint.position_upper_limits()[0] == robot.Q_MAX[i]
        assert joint.velocity_upper_limits()[0] == robot.QD_MAX[i]
        assert joint.velocity_lower_limits()[0] == -robot.QD_MAX[i]
        actuator = plant.GetJointActuatorByName(f"panda_joint{i + 1}", instance)
        assert actuator.effort_limit() == robot.TAU_MAX[i]
    context = plant.CreateDefaultContext()
    X_8E = plant.CalcRelativeTransform(context, plant.GetFrameByName("panda_link8", instance),
                                       plant.GetFrameByName("panda_ee", instance))
    np.testing.assert_allclose(X_8E.translation(), [0, 0, robot.EE_OFFSET], atol=1e-15)
    X_78 = plant.CalcRelativeTransform(context, plant.GetFrameByName("panda_link7", instance),
                                       plant.GetFrameByName("panda_link8", instance))
    np.testing.assert_allclose(X_78.translation(), [0, 0, robot.FLANGE_D], atol=1e-15)


def _directives():
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_constructor("!Rpy", lambda loader, node: {"rpy_deg": loader.construct_mapping(node, deep=True)["deg"]})
    return yaml.load((scene.models_dir() / "dual_panda.dmd.yaml").read_text(), Loader=Loader)["directives"]


def test_dual_panda_directives_carry_the_robot_module():
    directives = _directives()
    models = {d["add_model"]["name"]: d["add_model"] for d in directives if "add_model" in d}
    welds = {d["add_weld"]["child"]: d["add_weld"] for d in directives if "add_weld" in d}
    for arm, q0, position, yaw in (("left_panda", robot.START_Q_LEFT, robot.LEFT_BASE_POSITION, robot.LEFT_BASE_YAW),
                                   ("right_panda", robot.START_Q_RIGHT, robot.RIGHT_BASE_POSITION,
                                    robot.RIGHT_BASE_YAW)):
        joints = models[arm]["default_joint_positions"]
        assert [joints[f"panda_joint{i + 1}"][0] for i in range(7)] == q0.tolist()
        X = welds[f"{arm}::panda_link0"]["X_PC"]
        assert X["translation"] == position.tolist()
        assert X["rotation"]["rpy_deg"] == [0.0, 0.0, np.degrees(yaw)]


def test_the_scene_welds_the_arms_at_the_robot_modules_bases(dual_scene):
    diagram, plant, _, handles = dual_scene
    context = plant.CreateDefaultContext()
    for arm, position, yaw, q0 in ((handles.left, robot.LEFT_BASE_POSITION, robot.LEFT_BASE_YAW, robot.START_Q_LEFT),
                                   (handles.right, robot.RIGHT_BASE_POSITION, robot.RIGHT_BASE_YAW,
                                    robot.START_Q_RIGHT)):
        X = plant.GetFrameByName("panda_link0", arm).CalcPoseInWorld(context)
        np.testing.assert_allclose(X.translation(), position, atol=1e-15)
        np.testing.assert_allclose(X.rotation().ToRollPitchYaw().vector(), [0, 0, yaw], atol=1e-15)
        np.testing.assert_array_equal(plant.GetPositions(context, arm), q0)
