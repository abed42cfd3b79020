"""Release on the full dual-Panda scene: WeldRelease switches the welds off when Slac asks, and the
tray and cup come to rest on the landing surface."""
import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from pmaf_drake.robot import START_Q_LEFT, START_Q_RIGHT
from pmaf_drake.scene import (add_dual_panda_scene, add_plant, ee_poses_at,
                              start_desired_state, tray_pose_between)
from pmaf_drake.slac import landing as L
from pmaf_drake.slac.config import LandingConfig
from pmaf_drake.systems.gravity import GravityFeedforward
from pmaf_drake.systems.slac import Slac, WeldRelease, advance_with_release
from pmaf_drake.systems.wrench_estimator import WrenchEstimator


def build_held_tray(surface_gap=0.002):
    """Arms hold their start joints; a level landing surface sits surface_gap below the tray."""
    builder = DiagramBuilder()
    plant, _ = add_plant(builder)
    X_tray = tray_pose_between(*ee_poses_at(START_Q_LEFT, START_Q_RIGHT))
    top = X_tray.translation() - [0, 0, 0.008 + surface_gap]
    scene = add_dual_panda_scene(plant, landing_surface_pose=RigidTransform(top))
    gravity = builder.AddSystem(GravityFeedforward(plant, scene))
    builder.Connect(plant.get_state_output_port(), gravity.GetInputPort("plant_state"))
    builder.Connect(gravity.GetOutputPort("left_actuation"), plant.get_actuation_input_port(scene.left))
    builder.Connect(gravity.GetOutputPort("right_actuation"), plant.get_actuation_input_port(scene.right))
    for arm, xd in zip(scene.arms, start_desired_state(scene)):
        src = builder.AddSystem(ConstantVectorSource(xd))
        builder.Connect(src.get_output_port(), plant.get_desired_state_input_port(arm))
    est = builder.AddSystem(WrenchEstimator(plant, {"left": scene.left, "right": scene.right}))
    for name, arm in (("left", scene.left), ("right", scene.right)):
        builder.Connect(plant.get_state_output_port(arm), est.GetInputPort(f"{name}_state"))
        builder.Connect(plant.get_net_actuation_output_port(arm), est.GetInputPort(f"{name}_actuation"))
    slac = builder.AddSystem(Slac(plant, LandingConfig(), scene.left, scene.right))
    builder.Connect(est.GetOutputPort("combined_wrench"), slac.GetInputPort("combined_wrench"))
    builder.Connect(plant.get_state_output_port(scene.left), slac.GetInputPort("left_state"))
    builder.Connect(plant.get_state_output_port(scene.right), slac.GetInputPort("right_state"))
    builder.Connect(slac.GetOutputPort("payload_scale"), gravity.GetInputPort("payload_scale"))
    diagram = builder.Build()
    return diagram, plant, scene, est, slac, top


def test_release_leaves_tray_and_cup_at_rest_on_the_surface():
    diagram, plant, scene, est, slac, top = build_held_tray()
    sim = Simulator(diagram)
    root = sim.get_mutable_context()
    release = WeldRelease(plant, slac, scene.welds)
    advance_with_release(sim, 0.5, release)  # Slac stays IDLE (far from its landing point)
    pc = plant.GetMyContextFromRoot(root)
    assert all(plant.GetConstraintActiveStatus(pc, c) for c in scene.welds)
    assert not release.pending(root)
    # Force the landing logic into RELEASE (as after "settled").
    sc = slac.GetMyMutableContextFromRoot(root)
    x = sc.get_discrete_state(0).value().copy()
    x[L.MODE] = L.Mode.RELEASE
    x[L.T_MODE] = root.get_time()
    x[L.P_REF] = slac.absolute_kinematics(plant.GetPositionsAndVelocities(pc, scene.left),
                                          plant.GetPositionsAndVelocities(pc, scene.right))[0]
    sc.SetDiscreteState(0, x)
    status = advance_with_release(sim, 2.5, release)
    assert root.get_time() == pytest.approx(2.5)
    pc = plant.GetMyContextFromRoot(root)
    assert not any(plant.GetConstraintActiveStatus(pc, c) for c in scene.welds)
    # The tray rests on the surface: its bottom face at the surface top, level, still.
    X_WT = plant.EvalBodyPoseInWorld(pc, scene.tray_body)
    V_WT = plant.EvalBodySpatialVelocityInWorld(pc, scene.tray_body)
    assert X_WT.translation()[2] - 0.008 == pytest.approx(top[2], abs=1.5e-3)
    assert np.linalg.norm(V_WT.translational()) < 2e-3 and np.linalg.norm(V_WT.rotational()) < 2e-2
    assert X_WT.rotation().matrix()[2, 2] > np.cos(np.radians(1.0))
    # The cup stays upright on the tray and at rest.
    X_WC = plant.EvalBodyPoseInWorld(pc, scene.cup_body)
    V_WC = plant.EvalBodySpatialVelocityInWorld(pc, scene.cup_body)
    assert X_WC.rotation().matrix()[2, 2] > np.cos(np.radians(2.0))
    assert np.linalg.norm(V_WC.translational()) < 2e-3
    p_cup_in_tray = X_WT.inverse() @ X_WC.translation()
    assert np.linalg.norm(p_cup_in_tray[:2]) < 0.01
