"""Monitors that turn SceneGraph and plant quantities into logged signals for the metrics."""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import QueryObject, Role
from pydrake.systems.framework import LeafSystem, ValueProducer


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
    Output ``closest_body`` (n_obstacles): the index into ``body_geometry_ids`` of that closest
    geometry (-1 for an absent obstacle); ``body_names`` names them for the metrics. Both outputs
    come from one cache entry (one evaluation per query object).
    Pair queries are used because contact between obstacles and the plant is filtered out.

    Cost: for each obstacle the geometries are visited in the order of a lower bound on their
    distance (centre distance minus both bounding-sphere radii, valid for penetration too) and the
    exact pair query stops once that bound reaches the best distance found: the same minimum as
    querying every pair, with a handful of pair queries instead of all of them. The output is only
    evaluated when something reads it (the 100 Hz logger).
    """

    def __init__(self, obstacle_geometry_ids: Sequence, body_geometry_ids: Sequence, max_distance: float = 10.0,
                 inspector=None, body_names: Sequence[str] | None = None):
        """``inspector`` (a SceneGraphInspector) gives the geometries' shapes for the pre-reject; the
        shapes are otherwise read from the query object's inspector at the first evaluation.
        ``body_names``: one name per body geometry (default ``geometry k``)."""
        super().__init__()
        self._obstacles = list(obstacle_geometry_ids)
        self._bodies = list(body_geometry_ids)
        if body_names is None:
            body_names = [f"geometry {k}" for k in range(len(self._bodies))]
        if len(body_names) != len(self._bodies):
            raise ValueError(f"ClearanceMonitor: {len(body_names)} body_names for {len(self._bodies)} geometries")
        self.body_names = list(body_names)
        self._max = max_distance
        self._r_obs = self._r_bodies = None
        if inspector is not None:
            self._set_radii(inspector)
        port = self.DeclareAbstractInputPort("query_object", AbstractValue.Make(QueryObject()))
        n = len(self._obstacles)
        self._cache = self.DeclareCacheEntry(
            "clearance_and_closest_body",
            ValueProducer(allocate=AbstractValue.Make(np.zeros((2, n))).Clone, calc=self._calc_cache),
            {port.ticket()})
        self.DeclareVectorOutputPort("clearance", n, self._calc_clearance,
                                     prerequisites_of_calc={self._cache.ticket()})
        self.DeclareVectorOutputPort("closest_body", n, self._calc_closest,
                                     prerequisites_of_calc={self._cache.ticket()})

    def _set_radii(self, inspector) -> None:
        self._r_obs = np.array([bounding_radius(inspector.GetShape(g)) for g in self._obstacles])
        self._r_bodies = np.array([bounding_radius(inspector.GetShape(g)) for g in self._bodies])

    def _calc_clearance(self, context, output):
        output.SetFromVector(self._cache.Eval(context)[0])

    def _calc_closest(self, context, output):
        output.SetFromVector(self._cache.Eval(context)[1])

    def _calc_cache(self, context, value):
        result = np.empty((2, len(self._obstacles)))
        result[0] = self._max
        result[1] = -1.0
        self._calc(context, result[0], result[1])
        value.set_value(result)

    def _calc(self, context, out, closest):
        query = self.get_input_port(0).Eval(context)
        if not self._obstacles:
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
                    closest[i] = k
            out[i] = best


def plant_proximity_geometries(plant, scene_graph_inspector, model_instances) -> list:
    """Every proximity-role geometry of the given model instances' bodies."""
    ids = []
    for instance in model_instances:
        for body_index in plant.GetBodyIndices(instance):
            for g in plant.GetCollisionGeometriesForBody(plant.get_body(body_index)):
                if scene_graph_inspector.GetProximityProperties(g) is not None:
                    ids.append(g)
    return ids


def geometry_body_names(plant, scene_graph_inspector, geometry_ids) -> list[str]:
    """``model/body`` of each geometry's plant body (e.g. ``left_panda/panda_link5``, ``tray/tray``)."""
    names = []
    for g in geometry_ids:
        body = plant.GetBodyFromFrameId(scene_graph_inspector.GetFrameId(g))
        names.append(f"{plant.GetModelInstanceName(body.model_instance())}/{body.name()}")
    return names


def all_proximity_geometries(scene_graph_inspector, exclude: Sequence = ()) -> list:
    excluded = set(exclude)
    return [g for g in scene_graph_inspector.GetAllGeometryIds(Role.kProximity) if g not in excluded]
