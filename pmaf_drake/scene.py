"""The dual-arm scene: two Pandas on a table holding a tray (SAP weld constraints) with a cup on it.

Plain functions, no state on objects. Typical use::

    builder = DiagramBuilder()
    plant, scene_graph = add_plant(builder)            # discrete, SAP, hydroelastic-with-fallback
    handles = add_dual_panda_scene(plant)              # loads models, welds the tray, Finalize()s
    ...
    builder.Connect(source.get_output_port(), plant.get_desired_state_input_port(handles.left))

All model files are loaded through Drake's PackageMap as ``package://pmaf_drake_models/...``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np
from pydrake.geometry import Box, Capsule, Cylinder, Ellipsoid, Sphere
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    MultibodyPlant,
    MultibodyPlantConfig,
    DiscreteContactApproximation,
    ContactModel,
)
from pydrake.multibody.tree import (
    Frame,
    JointActuatorIndex,
    ModelInstanceIndex,
    PdControllerGains,
    RigidBody,
)
from pydrake.systems.framework import DiagramBuilder

from pmaf_drake.control.clearance import BOX, CAPSULE, CYLINDER, SPHERE, Primitives
from pmaf_drake.control.kinematics import DualArmKinematics
from pmaf_drake.panda_kinematics import LEFT_BASE, RIGHT_BASE, panda_kinematics
from pmaf_drake.planning.reach import reach_map_for
from pmaf_drake.robot import LEFT_BASE_POSITION, LEFT_BASE_YAW, RIGHT_BASE_POSITION, RIGHT_BASE_YAW, START_Q_LEFT, START_Q_RIGHT
from pmaf_drake.systems.monitors import geometry_body_names, plant_proximity_geometries

PACKAGE_NAME = "pmaf_drake_models"
DIRECTIVES_URL = f"package://{PACKAGE_NAME}/dual_panda.dmd.yaml"
LANDING_SURFACE_URL = f"package://{PACKAGE_NAME}/landing_surface.sdf"
CUP_URLS = {
    "feet": f"package://{PACKAGE_NAME}/cup.sdf",
    "hydroelastic": f"package://{PACKAGE_NAME}/cup_hydroelastic.sdf",
}
"""Cup models by ``simulation.cup_contact``: eight point contacts under the bottom (default; the plant
step costs about 0.6x as much) or a compliant-hydroelastic cylinder (its contact surface with the tray
has ~40 faces; a rocked cup stays put on it where the feet walk, docs/models.md)."""

TIME_STEP = 1e-3
"""Plant step [s] (discrete plant; the weld constraints need one)."""

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
EE_FRAME = "panda_ee"
"""Control frame of each arm: flange + 0.1034 m along its z, no rotation (a massless body)."""

X_W_LEFT_BASE = RigidTransform(RotationMatrix.MakeZRotation(LEFT_BASE_YAW), LEFT_BASE_POSITION)
X_W_RIGHT_BASE = RigidTransform(RotationMatrix.MakeZRotation(RIGHT_BASE_YAW), RIGHT_BASE_POSITION)
"""Poses of ``panda_link0`` (:mod:`pmaf_drake.robot`; dual_panda.dmd.yaml carries the same)."""

TRAY_THICKNESS = 0.016
"""Thickness of the tray plate (tray.sdf); the cup stands on its upper face."""

DEFAULT_PD_GAINS = (600.0, 50.0)
"""Joint PD gains (p [N m/rad], d [N m s/rad]) of every arm actuator."""

GainsLike = Union[tuple[float, float], tuple[Sequence[float], Sequence[float]]]


@dataclass(frozen=True)
class SceneHandles:
    """What :func:`add_dual_panda_scene` added to the plant."""

    left: ModelInstanceIndex
    right: ModelInstanceIndex
    tray: ModelInstanceIndex
    cup: ModelInstanceIndex
    table: ModelInstanceIndex
    landing_surface: Optional[ModelInstanceIndex]
    left_ee: Frame
    """``panda_ee`` frame of the left arm (the body frame of the massless ``panda_ee`` body)."""
    right_ee: Frame
    tray_body: RigidBody
    cup_body: RigidBody
    left_weld: object
    """MultibodyConstraintId of the weld left ``panda_ee`` ↔ tray (see SetConstraintActiveStatus)."""
    right_weld: object
    q_left0: np.ndarray
    q_right0: np.ndarray
    X_W_left_ee0: RigidTransform
    """Start pose of the left ``panda_ee`` frame."""
    X_W_right_ee0: RigidTransform
    X_W_tray0: RigidTransform
    """Start pose of the tray (plate centre, x along the left→right hand line, z up)."""
    X_W_cup0: RigidTransform
    payload_mass: float
    """Default mass of tray + cup [kg] (what the two hands carry together)."""

    @property
    def arms(self) -> tuple[ModelInstanceIndex, ModelInstanceIndex]:
        return (self.left, self.right)

    @property
    def welds(self) -> tuple[object, object]:
        return (self.left_weld, self.right_weld)


def models_dir() -> Path:
    """Directory of the model files (holds ``package.xml`` of ``pmaf_drake_models``)."""
    here = Path(__file__).resolve().parent.parent / "models"
    if not (here / "package.xml").is_file():
        raise FileNotFoundError(f"pmaf_drake model files not found: {here / 'package.xml'} is missing")
    return here


def configure_parser(parser: Parser) -> Parser:
    """Registers the ``pmaf_drake_models`` package on ``parser``'s PackageMap (idempotent)."""
    package_map = parser.package_map()
    if not package_map.Contains(PACKAGE_NAME):
        package_map.AddPackageXml(str(models_dir() / "package.xml"))
    return parser


def add_plant(builder, time_step: float = TIME_STEP):
    """Adds a MultibodyPlant + SceneGraph configured for this project (discrete, SAP,
    hydroelastic with point-contact fallback). Returns ``(plant, scene_graph)``."""
    config = MultibodyPlantConfig(
        time_step=time_step,
        discrete_contact_approximation="sap",
        contact_model="hydroelastic_with_fallback",
    )
    return AddMultibodyPlant(config, builder)


def _check_joints(name: str, q, plant: MultibodyPlant, instance: ModelInstanceIndex) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.shape != (7,):
        raise ValueError(f"{name}: expected 7 joint positions, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{name}: joint positions must be finite, got {q}")
    for i, joint_name in enumerate(ARM_JOINTS):
        joint = plant.GetJointByName(joint_name, instance)
        lo, hi = joint.position_lower_limits()[0], joint.position_upper_limits()[0]
        if not lo <= q[i] <= hi:
            raise ValueError(f"{name}[{i}] = {q[i]:.4f} is outside the limits [{lo}, {hi}] of {joint_name}")
    return q


def _gains(pd_gains: GainsLike) -> tuple[np.ndarray, np.ndarray]:
    try:
        p, d = pd_gains
        p = np.broadcast_to(np.asarray(p, dtype=float), (7,)).copy()
        d = np.broadcast_to(np.asarray(d, dtype=float), (7,)).copy()
    except (TypeError, ValueError) as e:
        raise ValueError(f"pd_gains: expected (p, d) with scalars or 7-vectors, got {pd_gains!r}") from e
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(d)) and np.all(p >= 0) and np.all(d >= 0)):
        raise ValueError(f"pd_gains: gains must be finite and >= 0, got p={p}, d={d}")
    return p, d


def ee_poses_at(q_left, q_right) -> tuple[RigidTransform, RigidTransform]:
    """World poses of the two ``panda_ee`` frames at the given joints, from the model files
    (a throw-away continuous plant with just the two welded arms)."""
    plant = MultibodyPlant(0.0)
    parser = configure_parser(Parser(plant))
    url = f"package://{PACKAGE_NAME}/panda/panda.sdf"
    poses = []
    instances = []
    for name, X in (("left_panda", X_W_LEFT_BASE), ("right_panda", X_W_RIGHT_BASE)):
        parser.SetAutoRenaming(True)
        (instance,) = parser.AddModels(url=url)
        plant.RenameModelInstance(instance, name)
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("panda_link0", instance), X)
        instances.append(instance)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    for instance, q in zip(instances, (q_left, q_right)):
        plant.SetPositions(context, instance, np.asarray(q, dtype=float))
    for instance in instances:
        poses.append(plant.GetFrameByName(EE_FRAME, instance).CalcPoseInWorld(context))
    return poses[0], poses[1]


def tray_pose_between(X_W_left_ee: RigidTransform, X_W_right_ee: RigidTransform) -> RigidTransform:
    """Tray pose held by two hands: centre at the midpoint of the two ee origins (the absolute
    position), x along the horizontal projection of left→right, z = world up (face level)."""
    p_l, p_r = X_W_left_ee.translation(), X_W_right_ee.translation()
    dx = p_r - p_l
    dx[2] = 0.0
    n = np.linalg.norm(dx)
    if n < 1e-6:
        raise ValueError("tray_pose_between: the two end effectors are vertically above each other")
    x = dx / n
    z = np.array([0.0, 0.0, 1.0])
    y = np.cross(z, x)
    return RigidTransform(RotationMatrix(np.column_stack([x, y, z])), (p_l + p_r) / 2)


def add_dual_panda_scene(
    plant: MultibodyPlant,
    q_left=START_Q_LEFT,
    q_right=START_Q_RIGHT,
    *,
    landing_surface_pose: Optional[RigidTransform] = None,
    pd_gains: GainsLike = DEFAULT_PD_GAINS,
    cup_contact: str = "feet",
    finalize: bool = True,
) -> SceneHandles:
    """Loads the dual-arm scene into ``plant`` and returns handles to it.

    ``plant`` must be discrete (``time_step > 0``; SAP weld constraints need it) and not finalized.
    This function sets the plant's contact approximation to SAP and its contact model to
    hydroelastic with fallback, loads ``dual_panda.dmd.yaml`` (table, ``left_panda``,
    ``right_panda``, ``tray`` and the collision filters) and the cup (``cup_contact``: ``"feet"``,
    ``cup.sdf``, or ``"hydroelastic"``, ``cup_hydroelastic.sdf``), sets the arms' default joints to
    ``q_left`` / ``q_right``, places the tray level between the two ``panda_ee`` frames (see
    :func:`tray_pose_between`) and the cup standing on its centre, adds one weld constraint per
    hand (``panda_ee`` body ↔ tray, satisfied exactly at the start), sets joint PD gains
    ``pd_gains = (p, d)`` (scalars or 7-vectors) on every arm actuator so that
    ``plant.get_desired_state_input_port(instance)`` drives the arm, and optionally welds the
    ``landing_surface`` model's top-face frame at ``landing_surface_pose``.

    With ``finalize=True`` (default) it calls ``plant.Finalize()``; pass ``False`` to add more
    models first (then call ``plant.Finalize()`` yourself). Gravity is not compensated by the PD:
    feed :class:`pmaf_drake.systems.gravity.GravityFeedforward` into the actuation input ports.
    """
    if plant.is_finalized():
        raise ValueError("add_dual_panda_scene: the plant is already finalized")
    if not plant.time_step() > 0.0:
        raise ValueError("add_dual_panda_scene: the plant must be discrete (time_step > 0); "
                         "weld constraints fail on a continuous plant")
    p_gain, d_gain = _gains(pd_gains)
    if cup_contact not in CUP_URLS:
        raise ValueError(f"cup_contact: expected one of {sorted(CUP_URLS)}, got {cup_contact!r}")

    plant.set_discrete_contact_approximation(DiscreteContactApproximation.kSap)
    plant.set_contact_model(ContactModel.kHydroelasticWithFallback)

    parser = configure_parser(Parser(plant))
    parser.AddModels(url=DIRECTIVES_URL)
    parser.AddModels(url=CUP_URLS[cup_contact])
    instance = plant.GetModelInstanceByName
    left, right = instance("left_panda"), instance("right_panda")
    tray, cup, table = instance("tray"), instance("cup"), instance("table")

    q_left = _check_joints("q_left", q_left, plant, left)
    q_right = _check_joints("q_right", q_right, plant, right)
    for arm, q in ((left, q_left), (right, q_right)):
        for joint_name, qi in zip(ARM_JOINTS, q):
            plant.GetJointByName(joint_name, arm).set_default_angle(qi)

    X_W_left_ee, X_W_right_ee = ee_poses_at(q_left, q_right)
    X_W_tray = tray_pose_between(X_W_left_ee, X_W_right_ee)
    X_W_cup = X_W_tray @ RigidTransform([0.0, 0.0, TRAY_THICKNESS / 2])
    tray_body = plant.GetBodyByName("tray", tray)
    cup_body = plant.GetBodyByName("cup", cup)
    plant.SetDefaultFloatingBaseBodyPose(tray_body, X_W_tray)
    plant.SetDefaultFloatingBaseBodyPose(cup_body, X_W_cup)

    welds = []
    for arm, X_W_ee in ((left, X_W_left_ee), (right, X_W_right_ee)):
        ee_body = plant.GetBodyByName(EE_FRAME, arm)
        X_tray_ee = X_W_tray.inverse() @ X_W_ee
        welds.append(plant.AddWeldConstraint(ee_body, RigidTransform(), tray_body, X_tray_ee))

    # PD gains. Filter actuators by model instance by hand: GetJointActuatorIndices(instance)
    # is empty before Finalize() (platform notes).
    for i in range(plant.num_actuators()):
        actuator = plant.get_joint_actuator(JointActuatorIndex(i))
        if actuator.model_instance() not in (left, right):
            continue
        k = ARM_JOINTS.index(actuator.joint().name())
        actuator.set_controller_gains(PdControllerGains(p=p_gain[k], d=d_gain[k]))

    landing = None
    if landing_surface_pose is not None:
        if not isinstance(landing_surface_pose, RigidTransform):
            raise ValueError("landing_surface_pose: expected a pydrake RigidTransform "
                             f"(pose of the surface's top-face centre), got {type(landing_surface_pose)}")
        (landing,) = parser.AddModels(url=LANDING_SURFACE_URL)
        plant.WeldFrames(plant.world_frame(),
                         plant.GetFrameByName("landing_surface", landing), landing_surface_pose)

    payload_mass = tray_body.default_mass() + cup_body.default_mass()
    if finalize:
        plant.Finalize()

    return SceneHandles(
        left=left, right=right, tray=tray, cup=cup, table=table, landing_surface=landing,
        left_ee=plant.GetFrameByName(EE_FRAME, left), right_ee=plant.GetFrameByName(EE_FRAME, right),
        tray_body=tray_body, cup_body=cup_body, left_weld=welds[0], right_weld=welds[1],
        q_left0=q_left.copy(), q_right0=q_right.copy(),
        X_W_left_ee0=X_W_left_ee, X_W_right_ee0=X_W_right_ee,
        X_W_tray0=X_W_tray, X_W_cup0=X_W_cup, payload_mass=payload_mass,
    )


def surface_pose(landing) -> RigidTransform:
    """World pose of the landing surface's top-face frame (``models/landing_surface.sdf``) for a
    :class:`pmaf_drake.slac.config.LandingConfig` (``surface_position``, ``surface_rpy_deg``)."""
    return RigidTransform(RollPitchYaw(np.radians(landing.surface_rpy_deg)),
                          np.asarray(landing.surface_position, float))


def start_desired_state(handles: SceneHandles) -> tuple[np.ndarray, np.ndarray]:
    """Desired states ``[q(7), v(7)]`` holding each arm at its start joints."""
    return (np.concatenate([handles.q_left0, np.zeros(7)]),
            np.concatenate([handles.q_right0, np.zeros(7)]))


# Bodies of each arm that move rigidly (or nearly: link 6 turns with joint 7) with the grasped tray.
CARRIED_ARM_BODIES = ("panda_link6", "panda_link7", "panda_link8", "panda_hand", "panda_leftfinger",
                      "panda_rightfinger")


def _shape_half_extents(shape, R: np.ndarray) -> np.ndarray:
    """Half extents, in world axes, of the axis-aligned box around ``shape`` rotated by R."""
    A = np.abs(R)
    if isinstance(shape, Box):
        return A @ (0.5 * np.array([shape.width(), shape.depth(), shape.height()]))
    if isinstance(shape, Sphere):
        return np.full(3, shape.radius())
    if isinstance(shape, Ellipsoid):
        return A @ np.array([shape.a(), shape.b(), shape.c()])
    if isinstance(shape, (Cylinder, Capsule)):
        z = R[:, 2]
        half = 0.5 * shape.length()
        r = shape.radius()
        if isinstance(shape, Capsule):
            return half * np.abs(z) + r
        return half * np.abs(z) + r * np.sqrt(np.clip(1.0 - z * z, 0.0, 1.0))
    raise ValueError(f"carried body: unsupported collision shape {type(shape).__name__}")


def _start_scene(q_left, q_right):
    """(plant, handles, plant context, SceneGraph inspector, diagram) of the scene at the start
    joints: a throwaway diagram for reading the models' geometry (the caller keeps the diagram
    while it uses the context)."""
    builder = DiagramBuilder()
    plant, scene_graph = add_plant(builder)
    handles = add_dual_panda_scene(plant, q_left, q_right)
    diagram = builder.Build()
    plant_context = plant.GetMyContextFromRoot(diagram.CreateDefaultContext())
    return plant, handles, plant_context, scene_graph.model_inspector(), diagram


@functools.lru_cache(maxsize=16)
def _carried_body_shapes(q_left: tuple, q_right: tuple) -> tuple:
    plant, handles, plant_context, inspector, _diagram = _start_scene(q_left, q_right)
    p_a = 0.5 * (panda_kinematics(np.asarray(q_left), LEFT_BASE).p + panda_kinematics(np.asarray(q_right), RIGHT_BASE).p)
    bodies = [("tray", plant.get_body(b)) for b in plant.GetBodyIndices(handles.tray)]
    bodies += [("cup", plant.get_body(b)) for b in plant.GetBodyIndices(handles.cup)]
    for side, inst in (("left", handles.left), ("right", handles.right)):
        bodies += [(f"{side}_{name}", plant.GetBodyByName(name, inst)) for name in CARRIED_ARM_BODIES
                   if plant.HasBodyNamed(name, inst)]
    shapes = []
    for part, body in bodies:
        X_WB = plant.EvalBodyPoseInWorld(plant_context, body)
        for g in plant.GetCollisionGeometriesForBody(body):
            X_WG = X_WB @ inspector.GetPoseInFrame(g)
            shape, R = inspector.GetShape(g), X_WG.rotation().matrix()
            c = X_WG.translation() - p_a
            if isinstance(shape, Cylinder) and abs(R[2, 2]) > 1.0 - 1e-9:
                half = 0.5 * shape.length()
                shapes.append((part, "cylinder", (c[0], c[1], shape.radius(), c[2] - half, c[2] + half)))
            else:
                h = _shape_half_extents(shape, R)
                shapes.append((part, "box", tuple(np.concatenate([c - h, c + h]))))
    return tuple(shapes)


def carried_body_shapes(q_left, q_right) -> list:
    """The carried body's collision geometries at the start joints, as offsets from the absolute
    position in world axes: a list of (part, kind, params) with part 'tray', 'cup' or
    '<left|right>_<link>', kind 'cylinder' (a vertical cylinder, params (cx, cy, radius, z_lo, z_hi))
    or 'box' (the axis-aligned box around any other shape, params (lo(3), hi(3)))."""
    return [(p, k, np.array(v, float)) for p, k, v in
            _carried_body_shapes(tuple(float(v) for v in q_left), tuple(float(v) for v in q_right))]


def carried_body_boxes(q_left, q_right) -> np.ndarray:
    """Axis-aligned boxes (K, 6) = [lo(3), hi(3)] around every collision geometry that is carried with the
    tray: the tray, the cup, and each arm's hand, fingers, link 7 and link 6, at the start joints, as
    offsets from the absolute position (the planner's control point) in world axes.

    The planner's ``body: carried`` keeps these boxes (grown by ``body_margin``) clear of obstacles,
    assuming the carried assembly translates with the control point (the relative pose is held and
    the tray's tilt stays within its few-degree set).
    """
    boxes = []
    for _, kind, v in carried_body_shapes(q_left, q_right):
        if kind == "cylinder":
            cx, cy, r, z_lo, z_hi = v
            v = np.array([cx - r, cy - r, z_lo, cx + r, cy + r, z_hi])
        boxes.append(v)
    return np.array(boxes)


def planner_reach_map(planner, robot):
    """The arms' reach map for a planner section whose cost reads it (at the robot section's start
    joints), else None."""
    if not planner.uses_reach():
        return None
    return reach_map_for(robot.q_left, robot.q_right)


def planner_body_boxes(planner, robot) -> Optional[np.ndarray]:
    """The carried body's boxes (at the robot section's start joints) for a planner section that
    guards the carried body, else None."""
    if planner.body != "carried":
        return None
    return carried_body_boxes(robot.q_left, robot.q_right)


#: Kinematic frame (of `control.kinematics.DualArmKinematics`) that each arm body is rigid with:
#: k = 0 the base, 1..6 link k, 7 the end-effector frame (link 7 and everything beyond it).
_ARM_BODY_FRAME = {"panda_link0": 0, "panda_link1": 1, "panda_link2": 2, "panda_link3": 3,
                   "panda_link4": 4, "panda_link5": 5, "panda_link6": 6}


@functools.lru_cache(maxsize=16)
def _robot_collision_primitives(q_left: tuple, q_right: tuple):
    plant, handles, plant_context, inspector, _diagram = _start_scene(q_left, q_right)
    kin = DualArmKinematics()
    kin.evaluate(np.concatenate([q_left, q_right]))
    Tk = kin._T
    frames_W = [Tk[k][4 * a:4 * a + 4, 4 * a:4 * a + 4].copy() for a in range(2) for k in range(8)]
    geoms = plant_proximity_geometries(plant, inspector, [handles.left, handles.right, handles.tray, handles.cup])
    names = geometry_body_names(plant, inspector, geoms)
    arm_of = {int(handles.left): 0, int(handles.right): 1}
    frame, kind, X, size = [], [], [], []
    for g, name in zip(geoms, names):
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(g))
        inst = int(body.model_instance())
        if inst in arm_of:
            f = 8 * arm_of[inst] + _ARM_BODY_FRAME.get(body.name(), 7)
        else:  # tray, cup: held by the right hand
            f = 8 + 7
        X_WG = (plant.EvalBodyPoseInWorld(plant_context, body) @ inspector.GetPoseInFrame(g)).GetAsMatrix4()
        X.append(np.linalg.solve(frames_W[f], X_WG))
        shape = inspector.GetShape(g)
        if isinstance(shape, Sphere):
            kind.append(SPHERE)
            size.append((shape.radius(), 0.0, 0.0))
        elif isinstance(shape, Capsule):
            kind.append(CAPSULE)
            size.append((shape.radius(), 0.5 * shape.length(), 0.0))
        elif isinstance(shape, Cylinder):
            kind.append(CYLINDER)
            size.append((shape.radius(), 0.5 * shape.length(), 0.0))
        elif isinstance(shape, Box):
            kind.append(BOX)
            size.append((0.5 * shape.width(), 0.5 * shape.depth(), 0.5 * shape.height()))
        else:
            raise ValueError(f"clearance guard: collision shape {type(shape).__name__} of {name} is not supported")
        frame.append(f)
    return np.array(frame), np.array(kind), np.array(X), np.array(size), tuple(names)


def robot_collision_primitives(q_left, q_right, control_sphere_radius: Optional[float] = None):
    """Every collision geometry of both arms, the tray and the cup as
    :class:`pmaf_drake.control.clearance.Primitives` in the frames of `DualArmKinematics` (read from
    the model at the start joints; the tray and the cup attached to the right end-effector). With
    ``control_sphere_radius`` also the paper's control sphere B_r (§III), a ball about the absolute
    position (the hands' midpoint), named ``control_sphere``."""

    frame, kind, X, size, names = _robot_collision_primitives(
        tuple(float(v) for v in q_left), tuple(float(v) for v in q_right))
    frame, kind, X, size, names = frame.copy(), kind.copy(), X.copy(), size.copy(), list(names)
    if control_sphere_radius is not None:
        kin = DualArmKinematics()
        kin.evaluate(np.concatenate([np.asarray(q_left, float), np.asarray(q_right, float)]))
        F = kin._T[7][4:, 4:]  # the right end-effector frame
        Xc = np.eye(4)
        Xc[:3, 3] = 0.5 * (kin.p[0] + kin.p[1])
        frame = np.r_[frame, 15]
        kind = np.r_[kind, SPHERE]
        X = np.concatenate([X, np.linalg.solve(F, Xc)[None]])
        size = np.vstack([size, [float(control_sphere_radius), 0.0, 0.0]])
        names.append("control_sphere")
    return Primitives(frame, kind, X, size, names)


def guard_primitives(robot, controller, control_sphere_radius: float):
    """The clearance guard's shapes: :func:`robot_collision_primitives` at the robot section's start
    joints, with the control sphere of radius ``control_sphere_radius`` (the planner's agent radius)
    when ``controller.clearance_control_sphere``; only that sphere with
    ``controller.clearance_shapes: control_sphere``. The controller system and the kinematic loop
    use them."""
    r_c = control_sphere_radius if controller.clearance_control_sphere else None
    prim = robot_collision_primitives(robot.q_left, robot.q_right, control_sphere_radius=r_c)
    if controller.clearance_shapes == "control_sphere":  # validated: the sphere is there
        i = prim.names.index("control_sphere")
        prim = Primitives(prim.frame[i:i + 1], prim.kind[i:i + 1], prim.X[i:i + 1], prim.size[i:i + 1], ["control_sphere"])
    return prim
