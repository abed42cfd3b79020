"""A small stand-alone camera scene for perception tests and benchmarks (no plant).

``MovingMarkedObstacles`` is a minimal geometry source: one SceneGraph frame per obstacle with an
ellipsoid and its marker plate, moved at constant velocity (optionally appearing at ``start_time``;
before that it is parked far below the table). It mirrors what the project's ``ObstacleSource``
does, so the estimator can be exercised without the full station.
"""
from __future__ import annotations

import numpy as np

from pmaf_drake.interfaces import pack_obstacles

from .config import PerceptionConfig
from .markers import facing_toward, marker_geometry_instances, marker_placement

PARKED = np.array([0.0, 0.0, -50.0])


def marker_placements(config: PerceptionConfig, centers, radii):
    """The MarkerPlacement of every obstacle per ``config`` (facing rule included)."""
    centers = np.asarray(centers, float).reshape(-1, 3)
    radii = np.asarray(radii, float).reshape(-1, 3)
    out = []
    for i, (c, r) in enumerate(zip(centers, radii)):
        facing = config.marker_facing or facing_toward(c, config.camera_position)
        out.append(marker_placement(config.marker_id(i), r, config.marker_size, facing))
    return out


def marker_facings(config: PerceptionConfig, centers) -> list:
    centers = np.asarray(centers, float).reshape(-1, 3)
    return [np.asarray(config.marker_facing, float) if config.marker_facing
            else facing_toward(c, config.camera_position) for c in centers]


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
            super().__init__()
            self._c0 = np.asarray(centers, float).reshape(-1, 3)
            n = self._c0.shape[0]
            self._r = np.asarray(radii, float).reshape(n, 3)
            self._v = np.zeros((n, 3)) if velocities is None else np.asarray(velocities, float).reshape(n, 3)
            self._t0 = np.zeros(n) if start_times is None else np.asarray(start_times, float).reshape(n)
            ids = [config.marker_id(i) for i in range(n)] if marker_ids is None else list(marker_ids)
            self._source_id = scene_graph.RegisterSource("moving_marked_obstacles")
            self._frames = []
            facings = marker_facings(config, self._c0)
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
                if ids[i] is None:
                    continue
                for _, plate in marker_geometry_instances(
                        i, ids[i], self._r[i], config.marker_size, facings[i],
                        config.marker_dictionary, config.marker_quiet_zone_cells):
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
                       marker_ids=None, with_estimator=True, discrete_camera=True):
    """Diagram: SceneGraph + MovingMarkedObstacles + camera (+ ObstacleEstimator).

    Returns ``(diagram, parts)`` where ``parts`` is a dict with ``source``, ``camera``,
    ``estimator`` (or None), ``scene_graph``, ``X_WC``, ``info``, ``placements``.
    """
    from pydrake.geometry import SceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from .camera import add_camera, ensure_renderer, make_rgbd_sensor

    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    ensure_renderer(scene_graph)
    source = builder.AddSystem(MovingMarkedObstacles(scene_graph, config, centers, radii, velocities,
                                                     start_times, marker_ids))
    builder.Connect(source.get_output_port(0), scene_graph.get_source_pose_port(source.source_id()))
    if discrete_camera:
        camera, info, X_WC = add_camera(builder, scene_graph, config)
    else:
        sensor, info, X_WC = make_rgbd_sensor(scene_graph, config)
        camera = builder.AddSystem(sensor)
        builder.Connect(scene_graph.get_query_output_port(), camera.query_object_input_port())
    placements = marker_placements(config, centers, radii)
    estimator = None
    if with_estimator:
        from pmaf_drake.systems.perception import ObstacleEstimator

        estimator = builder.AddSystem(ObstacleEstimator(config, radii, placements, X_WC, info))
        builder.Connect(camera.GetOutputPort("color_image"), estimator.GetInputPort("color_image"))
        if discrete_camera:
            builder.Connect(camera.GetOutputPort("image_time"), estimator.GetInputPort("image_time"))
    diagram = builder.Build()
    return diagram, dict(source=source, camera=camera, estimator=estimator, scene_graph=scene_graph,
                         X_WC=X_WC, info=info, placements=placements)
