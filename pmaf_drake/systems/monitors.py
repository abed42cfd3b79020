"""Monitors that turn SceneGraph and plant quantities into logged signals for the metrics."""
from __future__ import annotations

from typing import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import QueryObject, Role
from pydrake.systems.framework import LeafSystem


class ClearanceMonitor(LeafSystem):
    """Signed distance from every obstacle to the robots, the tray and the cup.

    Input ``query_object`` (from SceneGraph). Output ``clearance`` (n_obstacles): for obstacle i the
    smallest signed distance between its ellipsoid and any plant collision geometry in
    ``body_geometry_ids`` (negative = penetration). Obstacles that are absent (parked) come out large.
    Pair queries are used because contact between obstacles and the plant is filtered out.
    """

    def __init__(self, obstacle_geometry_ids: Sequence, body_geometry_ids: Sequence, max_distance: float = 10.0):
        super().__init__()
        self._obstacles = list(obstacle_geometry_ids)
        self._bodies = list(body_geometry_ids)
        self._max = max_distance
        self.DeclareAbstractInputPort("query_object", AbstractValue.Make(QueryObject()))
        self.DeclareVectorOutputPort("clearance", len(self._obstacles), self._calc)

    def _calc(self, context, output):
        query = self.get_input_port(0).Eval(context)
        out = np.full(len(self._obstacles), self._max)
        inspector = query.inspector()
        for i, g_obs in enumerate(self._obstacles):
            X_WO = query.GetPoseInWorld(g_obs)
            if X_WO.translation()[2] < -50.0:  # parked: not in the scene yet
                continue
            best = self._max
            for g in self._bodies:
                # Cheap reject with bounding spheres would go here; the pair query itself is fast.
                r = query.ComputeSignedDistancePairClosestPoints(g_obs, g)
                if r.distance < best:
                    best = r.distance
            out[i] = best
        del inspector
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
