"""A small stand-alone camera scene for perception tests and benchmarks (no plant).

``MovingMarkedObstacles`` is a minimal geometry source: one SceneGraph frame per obstacle with an
ellipsoid and its marker plate, moved at constant velocity (optionally appearing at ``start_time``;
before that it is parked far below the table). It mirrors what the project's ``ObstacleSource``
does, so the estimator can be exercised without the full station.
"""
from __future__ import annotations

import numpy as np

from pmaf_drake.interfaces import pack_obstacles

from pmaf_drake.perception.config import PerceptionConfig
from pmaf_drake.perception.markers import marker_placements
from pmaf_drake.systems.marker_geometry import placement_geometry_instances

PARKED = np.array([0.0, 0.0, -50.0])


def _make_source_class():
    from pydrake.common.value import AbstractValue
    from pydrake.geometry import (Ellipsoid, FramePoseVector, GeometryFrame, GeometryInstance,
                                  IllustrationProperties, PerceptionProperties, Rgba)
    from pydrake.math import RigidTransform
    from pydrake.systems.framework import LeafSystem

    class MovingMarkedObstacles(LeafSystem):
        """Geometry source: ellipsoids with marker plates moving at constant velocity.

        Output ports: ``geometry_pose`` (FramePoseVector → SceneGraph), ``obstacles`` (true list).
        """

        def __init__(self, scene_graph, config: PerceptionConfig, centers, radii, velocities=None,
                     start_times=None, marker_ids=None, color=(0.8, 0.35, 0.2, 1.0)):
            # marker_ids: None (obstacle i carries id i) or a list of ids, None where an obstacle
            # has no marker.
            super().__init__()
            self._c0 = np.asarray(centers, float).reshape(-1, 3)
            n = self._c0.shape[0]
            self._r = np.asarray(radii, float).reshape(n, 3)
            self._v = np.zeros((n, 3)) if velocities is None else np.asarray(velocities, float).reshape(n, 3)
            self._t0 = np.zeros(n) if start_times is None else np.asarray(start_times, float).reshape(n)
            self._source_id = scene_graph.RegisterSource("moving_marked_obstacles")
            self._frames = []
            placements = marker_placements(config, self._c0, self._r, marker_ids)
            for i in range(n):
                fid = scene_graph.RegisterFrame(self._source_id, GeometryFrame(f"obstacle_{i}"))
                self._frames.append(fid)
                inst = GeometryInstance(RigidTransform(), Ellipsoid(*self._r[i]), f"obstacle_{i}")
                perception = PerceptionProperties()
                perception.AddProperty("phong", "diffuse", Rgba(*color))
                inst.set_perception_properties(perception)
                illustration = IllustrationProperties()
                illustration.AddProperty("phong", "diffuse", Rgba(*color))
                inst.set_illustration_properties(illustration)
                scene_graph.RegisterGeometry(self._source_id, fid, inst)
                for _, plate in placement_geometry_instances(config, i, placements[i]):
                    scene_graph.RegisterGeometry(self._source_id, fid, plate)
            self.DeclareAbstractOutputPort("geometry_pose",
                                           lambda: AbstractValue.Make(FramePoseVector()),
                                           self._calc_poses,
                                           prerequisites_of_calc={self.time_ticket()})
            self.DeclareVectorOutputPort("obstacles", 10 * n, self._calc_list,
                                         prerequisites_of_calc={self.time_ticket()})

        def source_id(self):
            return self._source_id

        def true_state(self, t: float):
            """(centers, velocities, started) at time t."""
            started = t >= self._t0
            dt = np.maximum(t - self._t0, 0.0)
            c = self._c0 + self._v * dt[:, None]
            v = np.where(started[:, None], self._v, 0.0)
            c = np.where(started[:, None], c, PARKED)
            return c, v, started

        def _calc_poses(self, context, output):
            c, _, _ = self.true_state(context.get_time())
            poses = output.get_mutable_value()
            poses.clear()
            for fid, p in zip(self._frames, c):
                poses.set_value(fid, RigidTransform(p))

        def _calc_list(self, context, output):
            c, v, started = self.true_state(context.get_time())
            output.SetFromVector(pack_obstacles(c, self._r, v, started))

    return MovingMarkedObstacles


_CLASS = None


def MovingMarkedObstacles(*args, **kwargs):  # noqa: N802 (factory keeps pydrake import lazy)
    global _CLASS
    if _CLASS is None:
        _CLASS = _make_source_class()
    return _CLASS(*args, **kwargs)


def build_camera_scene(config: PerceptionConfig, centers, radii, velocities=None, start_times=None,
                       marker_ids=None, with_estimator=True, discrete_camera=False,
                       estimator_ids=None, table=True, image_delay_frames: int = 0):
    """Diagram: SceneGraph + MovingMarkedObstacles (+ the project's table slab) + camera
    (+ ObstacleEstimator expecting ids ``estimator_ids``, default 0..n-1).

    ``discrete_camera``: an ``RgbdSensorDiscrete`` instead of a plain ``RgbdSensor``; either way
    the estimator sees the image of its update instant. ``image_delay_frames``: that many
    zero-order holds at the camera period between a discrete camera and the estimator, each
    delaying the image by one frame (a real transport latency); the estimator is told
    ``image_delay_s = image_delay_frames / rate_hz``.

    Returns ``(diagram, parts)`` where ``parts`` is a dict with ``source``, ``camera``,
    ``estimator`` (or None), ``scene_graph``, ``X_WC``, ``info``, ``placements``.
    """
    from pydrake.geometry import SceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from pmaf_drake.systems.camera import add_camera, ensure_renderer

    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    ensure_renderer(scene_graph)
    source = builder.AddSystem(MovingMarkedObstacles(scene_graph, config, centers, radii, velocities,
                                                     start_times, marker_ids))
    builder.Connect(source.get_output_port(0), scene_graph.get_source_pose_port(source.source_id()))
    camera, info, X_WC = add_camera(builder, scene_graph, config, discrete=discrete_camera)
    image_port = camera.GetOutputPort("color_image")
    if image_delay_frames:
        if not discrete_camera:
            raise ValueError("image_delay_frames needs discrete_camera=True")
        from pydrake.common.value import AbstractValue
        from pydrake.systems.primitives import ZeroOrderHold
        from pydrake.systems.sensors import ImageRgba8U

        for _ in range(int(image_delay_frames)):
            hold = builder.AddSystem(ZeroOrderHold(1.0 / config.rate_hz, AbstractValue.Make(ImageRgba8U())))
            builder.Connect(image_port, hold.get_input_port())
            image_port = hold.get_output_port()
    if table:
        _add_table(scene_graph)
    placements = marker_placements(config, centers, radii, estimator_ids)
    estimator = None
    if with_estimator:
        from pmaf_drake.systems.perception import ObstacleEstimator

        delay = int(image_delay_frames) / config.rate_hz
        estimator = builder.AddSystem(ObstacleEstimator.from_placements(config, radii, placements,
                                                                        X_WC, info, delay))
        builder.Connect(image_port, estimator.GetInputPort("color_image"))
    diagram = builder.Build()
    return diagram, dict(source=source, camera=camera, estimator=estimator, scene_graph=scene_graph,
                         X_WC=X_WC, info=info, placements=placements)


def _add_table(scene_graph):
    """The table slab of models/table.sdf (2.4 x 2.0 x 0.03 m, top at z = 0.07), perception and
    illustration roles only, welded to the world."""
    from pydrake.geometry import Box, GeometryInstance, IllustrationProperties, PerceptionProperties, Rgba
    from pydrake.math import RigidTransform

    sid = scene_graph.RegisterSource("table")
    inst = GeometryInstance(RigidTransform([0.0, 0.0, 0.055]), Box(2.4, 2.0, 0.03), "table")
    perception = PerceptionProperties()
    perception.AddProperty("phong", "diffuse", Rgba(0.72, 0.6, 0.45, 1.0))
    inst.set_perception_properties(perception)
    illustration = IllustrationProperties()
    illustration.AddProperty("phong", "diffuse", Rgba(0.72, 0.6, 0.45, 1.0))
    inst.set_illustration_properties(illustration)
    scene_graph.RegisterAnchoredGeometry(sid, inst)
