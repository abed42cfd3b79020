"""Kinematic ellipsoid obstacles: the true obstacle list and their geometry on SceneGraph.

Obstacles are not plant bodies. Each one is a frame of this system's own SceneGraph source, moved
through a ``FramePoseVector``; its ellipsoid has illustration (Meshcat), perception (camera) and
proximity (distance queries) roles. Contact between obstacles and the plant is filtered out, so an
obstacle pushes through anything, as in the paper's simulations.

Motion: ``center + velocity * t`` for ``t >= start_time``; before ``start_time`` the obstacle is
absent (parked far below the floor, ``valid = 0`` in the list).

Cost: when every obstacle is static (zero velocity, present from ``t = 0`` on) both outputs are
constant, so they are declared without any prerequisite and Drake computes them once; otherwise they
depend on time only. SceneGraph pulls ``geometry_pose`` on every plant step, so this matters.
"""
from __future__ import annotations

from typing import Callable, Optional, Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    CollisionFilterDeclaration,
    Ellipsoid,
    FramePoseVector,
    GeometryFrame,
    GeometryInstance,
    GeometrySet,
    IllustrationProperties,
    PerceptionProperties,
    ProximityProperties,
    RenderLabel,
    Rgba,
)
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from pmaf_drake.interfaces import OBSTACLE_STRIDE, PARKED, obstacle_arrays, true_obstacles_at

OBSTACLE_RGBA = (0.85, 0.25, 0.2, 0.55)


class ObstacleSource(LeafSystem):
    """Outputs the true obstacle list and, when given a SceneGraph, poses its obstacle geometry.

    Output ports: ``obstacles`` (10 per obstacle), ``geometry_pose`` (only with a scene graph;
    connect it to ``scene_graph.get_source_pose_port(source.source_id)``).
    """

    def __init__(self, obstacles: Sequence, scene_graph=None,
                 marker_geometry: Optional[Callable[[int], list]] = None):
        super().__init__()
        self._c, self._r, self._v, self._t0 = obstacle_arrays(list(obstacles))
        n = self._c.shape[0]
        self.n = n
        # Static (no velocity, present from t = 0): the outputs never change, no prerequisite.
        self.static = bool(np.all(self._v == 0.0) and np.all(self._t0 <= 0.0))
        prereq = {self.nothing_ticket()} if self.static else {self.time_ticket()}
        self.DeclareVectorOutputPort("obstacles", OBSTACLE_STRIDE * n, self._calc_obstacles,
                                     prerequisites_of_calc=prereq)
        self.source_id = None
        self.frame_ids = []
        self.geometry_ids = []
        if scene_graph is not None:
            self.source_id = scene_graph.RegisterSource("obstacles")
            for i in range(n):
                frame_id = scene_graph.RegisterFrame(self.source_id, GeometryFrame(f"obstacle_{i}"))
                self.frame_ids.append(frame_id)
                instance = GeometryInstance(RigidTransform(), Ellipsoid(*self._r[i]), f"obstacle_{i}")
                illustration = IllustrationProperties()
                illustration.AddProperty("phong", "diffuse", Rgba(*OBSTACLE_RGBA))
                instance.set_illustration_properties(illustration)
                perception = PerceptionProperties()
                perception.AddProperty("phong", "diffuse", Rgba(0.85, 0.3, 0.25, 1.0))
                perception.AddProperty("label", "id", RenderLabel(100 + i))
                instance.set_perception_properties(perception)
                instance.set_proximity_properties(ProximityProperties())
                self.geometry_ids.append(scene_graph.RegisterGeometry(self.source_id, frame_id, instance))
                if marker_geometry is not None:
                    for extra in marker_geometry(i):
                        scene_graph.RegisterGeometry(self.source_id, frame_id, extra)
            self.DeclareAbstractOutputPort("geometry_pose", lambda: AbstractValue.Make(FramePoseVector()),
                                           self._calc_poses, prerequisites_of_calc=prereq)

    def exclude_contact_with(self, scene_graph, geometry_ids) -> None:
        """Filters contact between the obstacles and the given (plant) geometries, and among the
        obstacles themselves (overlapping obstacles are common: walls of spheres)."""
        if not self.geometry_ids:
            return
        obstacles = GeometrySet(self.geometry_ids)
        scene_graph.collision_filter_manager().Apply(
            CollisionFilterDeclaration().ExcludeWithin(obstacles).ExcludeBetween(
                obstacles, GeometrySet(list(geometry_ids))))

    def obstacles_at(self, t: float) -> np.ndarray:
        return true_obstacles_at(t, self._c, self._r, self._v, self._t0)

    def _time(self, context) -> float:
        # static: the value at any t >= 0 (the outputs are computed once, whatever the context's time)
        return max(context.get_time(), 0.0) if self.static else context.get_time()

    def _calc_obstacles(self, context, output):
        output.SetFromVector(self.obstacles_at(self._time(context)))

    def _calc_poses(self, context, output):
        t = self._time(context)
        poses = output.get_mutable_value()
        p = np.where((self._t0 <= t)[:, None], self._c + self._v * t, PARKED)
        for i, frame_id in enumerate(self.frame_ids):
            poses.set_value(frame_id, RigidTransform(p[i]))
