"""The kinematic obstacle source: motion, appearance, geometry and distance queries."""
import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from pmaf_drake.interfaces import unpack_obstacles
from pmaf_drake.scenario import ObstacleConfig
from pmaf_drake.systems.obstacles import ObstacleSource

OBS = [ObstacleConfig(center=[0.1, 0.2, 0.3], radii=[0.1, 0.2, 0.3], velocity=[0.0, 0.0, 0.04]),
       ObstacleConfig(center=[1.0, 0.0, 0.5], radii=[0.1, 0.1, 0.1], velocity=[-0.1, 0.0, 0.0], start_time=2.0)]


def test_constant_velocity_motion_and_start_time():
    src = ObstacleSource(OBS)
    ctx = src.CreateDefaultContext()
    ctx.SetTime(1.5)
    c, r, v, valid = unpack_obstacles(src.get_output_port(0).Eval(ctx))
    np.testing.assert_allclose(c[0], [0.1, 0.2, 0.3 + 0.04 * 1.5])
    np.testing.assert_allclose(r[0], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(v[0], [0, 0, 0.04])
    assert valid.tolist() == [True, False]
    ctx.SetTime(3.0)
    c, r, v, valid = unpack_obstacles(src.get_output_port(0).Eval(ctx))
    assert valid.tolist() == [True, True]
    np.testing.assert_allclose(c[1], [1.0 - 0.3, 0.0, 0.5])


def test_geometry_is_posed_and_queryable():
    from pydrake.math import RigidTransform
    from pydrake.geometry import Sphere
    from pydrake.multibody.plant import CoulombFriction
    from pydrake.multibody.tree import SpatialInertia

    b = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(b, time_step=1e-3)
    body = plant.AddRigidBody("ball", SpatialInertia.SolidSphereWithMass(1.0, 0.05))
    g = plant.RegisterCollisionGeometry(body, RigidTransform(), Sphere(0.05), "ball", CoulombFriction(0.5, 0.5))
    plant.Finalize()
    src = b.AddSystem(ObstacleSource(OBS, sg))
    b.Connect(src.GetOutputPort("geometry_pose"), sg.get_source_pose_port(src.source_id))
    src.exclude_contact_with(sg, [g])
    d = b.Build()
    ctx = d.CreateDefaultContext()
    plant.SetFreeBodyPose(plant.GetMyMutableContextFromRoot(ctx), body, RigidTransform([0.1, 0.2, 1.0]))
    ctx.SetTime(1.0)
    q = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(ctx))
    # Contact is filtered: no pairs at all ...
    assert len(q.ComputeSignedDistancePairwiseClosestPoints(10.0)) == 0
    # ... but the pair query still answers: ellipsoid top at z = 0.34 + 0.3, ball bottom at 0.95.
    r = q.ComputeSignedDistancePairClosestPoints(src.geometry_ids[0], g)
    assert abs(r.distance - (0.95 - 0.64)) < 1e-6
    np.testing.assert_allclose(q.GetPoseInWorld(src.geometry_ids[0]).translation(), [0.1, 0.2, 0.34])
