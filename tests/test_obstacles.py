"""The kinematic obstacle source: motion, appearance, geometry and distance queries."""
import numpy as np
import pytest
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


def test_static_obstacles_are_computed_once():
    """Static obstacles (no velocity, present from t = 0): the outputs carry no time dependency, so
    SceneGraph does not call back into Python on every plant step."""
    static = [ObstacleConfig(center=[0.1, 0.2, 0.3], radii=[0.1, 0.1, 0.1])]
    calls = []

    class Counting(ObstacleSource):
        def _calc_poses(self, context, output):
            calls.append(context.get_time())
            super()._calc_poses(context, output)

    b = DiagramBuilder()
    sg = b.AddSystem(SceneGraph())
    src = b.AddSystem(Counting(static, sg))
    b.Connect(src.GetOutputPort("geometry_pose"), sg.get_source_pose_port(src.source_id))
    d = b.Build()
    assert src.static and not ObstacleSource(OBS).static
    ctx = d.CreateDefaultContext()
    sctx = src.GetMyContextFromRoot(ctx)
    port = src.GetOutputPort("geometry_pose")
    port.Eval(sctx)
    for t in (0.0, 0.5, 3.0):
        ctx.SetTime(t)
        c, _, _, valid = unpack_obstacles(src.GetOutputPort("obstacles").Eval(sctx))
        np.testing.assert_allclose(c[0], [0.1, 0.2, 0.3])
        assert valid.tolist() == [True]
        port.Eval(sctx)
        sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(ctx)).GetPoseInWorld(src.geometry_ids[0])
    assert len(calls) == 1  # computed once, not per time


def test_clearance_monitor_matches_every_pair_query():
    """The bounding-sphere pre-reject gives exactly the minimum over all pair queries."""
    from pydrake.math import RigidTransform
    from pydrake.geometry import Box, Capsule, Cylinder, Sphere
    from pydrake.multibody.plant import CoulombFriction
    from pydrake.multibody.tree import SpatialInertia

    from pmaf_drake.systems.monitors import ClearanceMonitor

    b = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(b, time_step=1e-3)
    geoms = []
    rng = np.random.default_rng(3)
    for k, shape in enumerate([Sphere(0.05), Box(0.1, 0.2, 0.05), Capsule(0.03, 0.3), Cylinder(0.04, 0.2)] * 3):
        body = plant.AddRigidBody(f"b{k}", SpatialInertia.SolidSphereWithMass(1.0, 0.05))
        plant.WeldFrames(plant.world_frame(), body.body_frame(),
                         RigidTransform(rng.uniform(-0.6, 0.6, 3)))
        geoms.append(plant.RegisterCollisionGeometry(body, RigidTransform(rng.uniform(-0.05, 0.05, 3)), shape,
                                                     f"g{k}", CoulombFriction(0.5, 0.5)))
    plant.Finalize()
    src = b.AddSystem(ObstacleSource(OBS, sg))
    b.Connect(src.GetOutputPort("geometry_pose"), sg.get_source_pose_port(src.source_id))
    src.exclude_contact_with(sg, geoms)
    mon = b.AddSystem(ClearanceMonitor(src.geometry_ids, geoms, body_names=[f"g{k}" for k in range(len(geoms))]))
    b.Connect(sg.get_query_output_port(), mon.get_input_port(0))
    d = b.Build()
    ctx = d.CreateDefaultContext()
    for t in (0.0, 1.0, 2.5, 6.0):
        ctx.SetTime(t)
        got = mon.GetOutputPort("clearance").Eval(mon.GetMyContextFromRoot(ctx))
        closest = mon.GetOutputPort("closest_body").Eval(mon.GetMyContextFromRoot(ctx))
        q = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(ctx))
        for i, go in enumerate(src.geometry_ids):
            if q.GetPoseInWorld(go).translation()[2] < -50.0:
                assert got[i] == 10.0 and closest[i] == -1
                continue
            dists = [q.ComputeSignedDistancePairClosestPoints(go, g).distance for g in geoms]
            assert got[i] == min(dists)
            assert dists[int(closest[i])] == min(dists)  # the index names the closest geometry


def test_clearance_monitor_rejects_a_wrong_number_of_names():
    with pytest.raises(ValueError, match="body_names"):
        from pmaf_drake.systems.monitors import ClearanceMonitor
        ClearanceMonitor([], [1, 2], body_names=["only one"])


def test_contact_summary_names_the_deepest_body_and_every_penetrating_one():
    from pmaf_drake.metrics import contact_summary

    names = ["left/link5", "tray/tray", "cup/cup"]
    # 3 samples x 2 obstacles; closest-body indices alongside
    clear = np.array([[0.10, 0.02], [-0.01, 0.03], [-0.04, -0.002]])
    closest = np.array([[0, 1], [1, 1], [2, 0]])
    at_min, contacts = contact_summary(clear, closest, names)
    assert at_min == "cup/cup"
    assert contacts == {"cup/cup": -0.04, "tray/tray": -0.01, "left/link5": -0.002}
    assert list(contacts) == ["cup/cup", "tray/tray", "left/link5"]  # deepest first
    assert contact_summary(np.array([[0.1]]), np.array([[0]]), names) == ("left/link5", {})
