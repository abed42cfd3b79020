"""Drake geometry of the ArUco marker plates on the obstacles (the placements are
:mod:`pmaf_drake.perception.markers`'; the estimator reads the same ones).

A plate is a thin box whose +z face carries the marker texture, with perception and illustration
roles and no proximity role (it is not part of the obstacle's collision shape).
"""
from __future__ import annotations

from pydrake.geometry import Box, GeometryInstance, IllustrationProperties, PerceptionProperties, RenderLabel, Rgba
from pydrake.math import RigidTransform, RotationMatrix

from pmaf_drake.perception.markers import (DEFAULT_ROLL_DEG, PLATE_THICKNESS, R_GM, marker_facing, marker_placement,
                                           marker_texture_path, obstacle_list, plate_side, resolve_marker_ids)


def marker_geometry_instances(obstacle_index: int, marker_id: int, radii, marker_size: float,
                              facing=(1.0, 0.0, 0.0), dictionary: str = "DICT_4X4_50",
                              quiet_zone_cells: int = 1, thickness: float = PLATE_THICKNESS,
                              roll_deg: float = DEFAULT_ROLL_DEG):
    """The marker plate of obstacle ``obstacle_index`` as Drake geometry.

    Returns a list of ``(X_OG, GeometryInstance)``; each instance already carries ``X_OG`` as its
    pose and has perception and illustration properties (``("phong", "diffuse_map")`` = the marker
    texture). Register each on the obstacle's frame:
    ``scene_graph.RegisterGeometry(source_id, frame_id, instance)``. No proximity role: the plate is
    not part of the obstacle's collision shape.
    """
    placement = marker_placement(marker_id, radii, marker_size, facing, thickness, roll_deg)
    side = plate_side(marker_size, dictionary, quiet_zone_cells)
    R_OG = placement.R_OM @ R_GM.T
    # Box centre half a thickness behind the marker face.
    p_OG = placement.p_OM - 0.5 * thickness * placement.R_OM[:, 2]
    X_OG = RigidTransform(RotationMatrix(R_OG), p_OG)
    texture = marker_texture_path(marker_id, dictionary, quiet_zone_cells)
    instance = GeometryInstance(X_OG, Box(side, side, thickness),
                                f"obstacle_{int(obstacle_index)}_marker_{int(marker_id)}")
    perception = PerceptionProperties()
    perception.AddProperty("phong", "diffuse_map", texture)
    perception.AddProperty("phong", "diffuse", Rgba(1.0, 1.0, 1.0, 1.0))
    perception.AddProperty("label", "id", RenderLabel(1000 + int(marker_id)))
    instance.set_perception_properties(perception)
    illustration = IllustrationProperties()
    illustration.AddProperty("phong", "diffuse_map", texture)
    illustration.AddProperty("phong", "diffuse", Rgba(1.0, 1.0, 1.0, 1.0))
    instance.set_illustration_properties(illustration)
    return [(X_OG, instance)]


def obstacle_marker_instances(config, obstacle_index: int, center, radii, marker_id=None):
    """Marker plate geometry for obstacle ``obstacle_index`` under a PerceptionConfig (same
    placement as :func:`pmaf_drake.perception.markers.marker_placements`): list of ``(X_OG, GeometryInstance)`` to register on
    the obstacle's SceneGraph frame."""
    mid = obstacle_index if marker_id is None else marker_id
    return marker_geometry_instances(obstacle_index, mid, radii, config.marker_size,
                                     marker_facing(config, center), config.marker_dictionary,
                                     config.marker_quiet_zone_cells, roll_deg=config.marker_roll_deg)


def obstacle_marker_geometry(obstacles, config):
    """For ``ObstacleSource(marker_geometry=...)``: a callable ``i -> [GeometryInstance, ...]``
    giving obstacle i's marker plate (poses relative to the obstacle frame), matching
    :func:`scenario_marker_placements`."""
    obs = obstacle_list(obstacles)
    ids = resolve_marker_ids(obs)

    def geometry(i: int) -> list:
        o = obs[i]
        return [inst for _, inst in obstacle_marker_instances(config, i, o.center, o.radii, ids[i])]

    return geometry
