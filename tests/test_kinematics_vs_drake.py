"""Our dual-quaternion kinematics against Drake's own kinematics of the project's model files
(models/dual_panda.dmd.yaml: instances left_panda / right_panda, frame panda_ee)."""
import numpy as np
import pytest

from pmaf_drake import cdts
from pmaf_drake import dq
from pmaf_drake import panda_kinematics as pk
from pmaf_drake import robot

import pydrake  # noqa: E402,F401
from pydrake.multibody.parsing import (LoadModelDirectives, Parser,  # noqa: E402
                                       ProcessModelDirectives)
from pydrake.multibody.plant import MultibodyPlant  # noqa: E402
from pydrake.multibody.tree import JacobianWrtVariable  # noqa: E402

from pmaf_drake import scene  # noqa: E402

ARMS = (("left_panda", pk.LEFT_BASE), ("right_panda", pk.RIGHT_BASE))


@pytest.fixture(scope="module")
def drake_scene():
    plant = MultibodyPlant(0.0)
    parser = scene.configure_parser(Parser(plant))
    directives = LoadModelDirectives(str(scene.models_dir() / "dual_panda.dmd.yaml"))
    ProcessModelDirectives(directives, plant, parser)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    instances = [plant.GetModelInstanceByName(name) for name, _ in ARMS]
    frames = [plant.GetFrameByName("panda_ee", inst) for inst in instances]
    vidx = [np.array([plant.GetJointByName(f"panda_joint{i}", inst).velocity_start()
                      for i in range(1, 8)]) for inst in instances]
    return plant, context, instances, frames, vidx


def _set_arms(plant, context, instances, q14):
    for inst, q in zip(instances, (q14[:7], q14[7:])):
        plant.SetPositions(context, inst, q)


def _random_q(n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(cdts.Q_MIN14, cdts.Q_MAX14, size=(n, 14))


def test_ee_pose_equals_drake_frame_pose(drake_scene):
    plant, context, instances, frames, _ = drake_scene
    for q14 in [robot.START_Q] + list(_random_q(25, 11)):
        _set_arms(plant, context, instances, q14)
        for (name, base), frame, q in zip(ARMS, frames, (q14[:7], q14[7:])):
            X = frame.CalcPoseInWorld(context)
            ours = pk.panda_kinematics(q, base)
            assert np.allclose(ours.T, X.GetAsMatrix4(), atol=1e-9), name
            # the unit dual quaternion itself (either sign: Drake's quaternion sign is its own)
            xd = dq.pose(X.rotation().ToQuaternion().wxyz(), X.translation())
            assert np.allclose(ours.x, xd, atol=1e-9) or np.allclose(ours.x, -xd, atol=1e-9), name


def test_geometric_jacobians_equal_drake(drake_scene):
    plant, context, instances, frames, vidx = drake_scene
    world = plant.world_frame()
    for q14 in _random_q(10, 12):
        _set_arms(plant, context, instances, q14)
        c = cdts.evaluate_cdts(q14)
        for k, ((name, base), frame, idx) in enumerate(zip(ARMS, frames, vidx)):
            J = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, frame,
                                                  np.zeros(3), world, world)
            J_arm = J[:, idx]                                      # (6, 7) this arm's columns
            ours = pk.panda_kinematics(q14[7 * k:7 * k + 7], base)
            assert np.allclose(ours.J_geo, J_arm, atol=1e-9), name
            assert np.allclose(c.J_w[:, 7 * k:7 * k + 7], J_arm[:3], atol=1e-9)
            assert np.allclose(c.J_v[:, 7 * k:7 * k + 7], J_arm[3:], atol=1e-9)


def test_absolute_point_velocity_equals_drake_midpoint(drake_scene):
    # J_pa maps qdot to the world velocity of the midpoint of the two panda_ee origins
    plant, context, instances, frames, vidx = drake_scene
    world = plant.world_frame()
    for q14 in _random_q(5, 13):
        _set_arms(plant, context, instances, q14)
        c = cdts.evaluate_cdts(q14)
        Jv = []
        for frame, idx in zip(frames, vidx):
            J = plant.CalcJacobianTranslationalVelocity(context, JacobianWrtVariable.kV, frame,
                                                        np.zeros(3), world, world)
            Jv.append(J[:, idx])
        assert np.allclose(c.J_pa, 0.5 * np.hstack(Jv), atol=1e-9)
        p = [f.CalcPoseInWorld(context).translation() for f in frames]
        assert np.allclose(c.p_a, 0.5 * (p[0] + p[1]), atol=1e-9)
