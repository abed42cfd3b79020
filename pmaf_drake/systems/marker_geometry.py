"""Drake geometry of the ArUco marker plates on the obstacles (the placements are
:mod:`pmaf_drake.perception.markers`'; the estimator reads the same ones).

A plate is a thin box whose +z face carries the marker texture, with perception and illustration
roles and no proximity role (it is not part of the obstacle's collision shape).
"""
from __future__ import annotations

from pydrake.geometry import Box, GeometryInstance, IllustrationProperties, PerceptionProperties, RenderLabel, Rgba
from pydrake.math import RigidTransform, RotationMatrix

from pmaf_drake.perception.markers import (DEFAULT_ROLL_DEG, PLATE_THICKNESS, R_GM, marker_facing, marker_placement,
                                           marker_texture_path, placements_of, plate_side,
                                           scenario_marker_placements)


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
    return [placement_geometry_instance(obstacle_index, placement, dictionary, quiet_zone_cells, thickness)]


def placement_geometry_instance(obstacle_index: int, placement, dictionary: str = "DICT_4X4_50",
                                quiet_zone_cells: int = 1, thickness: float = PLATE_THICKNESS):
    """``(X_OG, GeometryInstance)``: the plate carrying the marker of ``placement`` (a
    :class:`~pmaf_drake.perception.markers.MarkerPlacement`) on obstacle ``obstacle_index``."""
    side = plate_side(placement.marker_size, dictionary, quiet_zone_cells)
    marker_id = placement.marker_id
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
    return X_OG, instance


def placement_geometry_instances(config, obstacle_index: int, entry):
    """Plates for one obstacle's entry of :func:`~pmaf_drake.perception.markers.marker_placements`
    (a placement, a list of them, or None) under a PerceptionConfig: list of
    ``(X_OG, GeometryInstance)`` to register on the obstacle's SceneGraph frame."""
    return [placement_geometry_instance(obstacle_index, pl, config.marker_dictionary, config.marker_quiet_zone_cells)
            for pl in placements_of(entry)]


def obstacle_marker_instances(config, obstacle_index: int, center, radii, marker_id=None):
    """Marker plate geometry for obstacle ``obstacle_index`` under a PerceptionConfig with one
    marker per obstacle (``marker_faces: first_camera``; same placement as
    :func:`pmaf_drake.perception.markers.marker_placements`): list of ``(X_OG, GeometryInstance)`` to
    register on the obstacle's SceneGraph frame."""
    mid = obstacle_index if marker_id is None else marker_id
    return marker_geometry_instances(obstacle_index, mid, radii, config.marker_size,
                                     marker_facing(config, center), config.marker_dictionary,
                                     config.marker_quiet_zone_cells, roll_deg=config.marker_roll_deg)


def obstacle_marker_geometry(obstacles, config):
    """For ``ObstacleSource(marker_geometry=...)``: a callable ``i -> [GeometryInstance, ...]``
    giving obstacle i's marker plates (poses relative to the obstacle frame), matching
    :func:`scenario_marker_placements` (one plate, or one per face with ``marker_faces: each_camera``)."""
    placements = scenario_marker_placements(obstacles, config)

    def geometry(i: int) -> list:
        return [inst for _, inst in placement_geometry_instances(config, i, placements[i])]

    return geometry
