"""Monitors that turn SceneGraph and plant quantities into logged signals for the metrics."""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import QueryObject, Role
from pydrake.systems.framework import LeafSystem


def bounding_radius(shape) -> float:
    """Radius of a sphere about the geometry's own frame origin that encloses ``shape`` (inf when
    the shape kind is not known here: such a geometry is never pre-rejected)."""
    from pydrake.geometry import Box, Capsule, Cylinder, Ellipsoid, Sphere

    if isinstance(shape, Sphere):
        return float(shape.radius())
    if isinstance(shape, Ellipsoid):
        return float(max(shape.a(), shape.b(), shape.c()))
    if isinstance(shape, Capsule):
        return float(shape.radius() + 0.5 * shape.length())
    if isinstance(shape, Cylinder):
        return float(np.hypot(shape.radius(), 0.5 * shape.length()))
    if isinstance(shape, Box):
        return float(0.5 * np.linalg.norm([shape.width(), shape.depth(), shape.height()]))
    return math.inf


class ClearanceMonitor(LeafSystem):
    """Signed distance from every obstacle to the robots, the tray and the cup.

    Input ``query_object`` (from SceneGraph). Output ``clearance`` (n_obstacles): for obstacle i the
    smallest signed distance between its ellipsoid and any plant collision geometry in
    ``body_geometry_ids`` (negative = penetration). Obstacles that are absent (parked) come out large.
    Pair queries are used because contact between obstacles and the plant is filtered out.

    Cost: for each obstacle the geometries are visited in the order of a lower bound on their
    distance (centre distance minus both bounding-sphere radii, valid for penetration too) and the
    exact pair query stops once that bound reaches the best distance found: the same minimum as
    querying every pair, with a handful of pair queries instead of all of them. The output is only
    evaluated when something reads it (the 100 Hz logger).
    """

    def __init__(self, obstacle_geometry_ids: Sequence, body_geometry_ids: Sequence, max_distance: float = 10.0,
                 inspector=None):
        """``inspector`` (a SceneGraphInspector) gives the geometries' shapes for the pre-reject; the
        shapes are otherwise read from the query object's inspector at the first evaluation."""
        super().__init__()
        self._obstacles = list(obstacle_geometry_ids)
        self._bodies = list(body_geometry_ids)
        self._max = max_distance
        self._r_obs = self._r_bodies = None
        if inspector is not None:
            self._set_radii(inspector)
        self.DeclareAbstractInputPort("query_object", AbstractValue.Make(QueryObject()))
        self.DeclareVectorOutputPort("clearance", len(self._obstacles), self._calc)

    def _set_radii(self, inspector) -> None:
        self._r_obs = np.array([bounding_radius(inspector.GetShape(g)) for g in self._obstacles])
        self._r_bodies = np.array([bounding_radius(inspector.GetShape(g)) for g in self._bodies])

    def _calc(self, context, output):
        query = self.get_input_port(0).Eval(context)
        out = np.full(len(self._obstacles), self._max)
        if not self._obstacles:
            output.SetFromVector(out)
            return
        if self._r_obs is None:
            self._set_radii(query.inspector())
        p_bodies = np.array([query.GetPoseInWorld(g).translation() for g in self._bodies]).reshape(-1, 3)
        for i, g_obs in enumerate(self._obstacles):
            p_obs = query.GetPoseInWorld(g_obs).translation()
            if p_obs[2] < -50.0:  # parked: not in the scene yet
                continue
            lower = np.linalg.norm(p_bodies - p_obs, axis=1) - self._r_bodies - self._r_obs[i]
            best = self._max
            for k in np.argsort(lower, kind="stable"):
                if not lower[k] < best:  # every later pair is at least this far: none can be closer
                    break
                d = query.ComputeSignedDistancePairClosestPoints(g_obs, self._bodies[k]).distance
                if d < best:
                    best = d
            out[i] = best
        output.SetFromVector(out)


def plant_proximity_geometries(plant, scene_graph_inspector, model_instances) -> list:
    """Every proximity-role geometry of the given model instances' bodies."""
    ids = []
    for instance in model_instances:
        for body_index in plant.GetBodyIndices(instance):
            for g in plant.GetCollisionGeometriesForBody(plant.get_body(body_index)):
                if scene_graph_inspector.GetProximityProperties(g) is not None:
                    ids.append(g)
    return ids


def all_proximity_geometries(scene_graph_inspector, exclude: Sequence = ()) -> list:
    excluded = set(exclude)
    return [g for g in scene_graph_inspector.GetAllGeometryIds(Role.kProximity) if g not in excluded]
