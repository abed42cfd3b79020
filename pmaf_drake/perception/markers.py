"""ArUco marker textures and marker plates fixed to the obstacles.

Every obstacle carries one square ArUco marker (or, with ``marker_faces: each_camera``, one per
camera, each with its own id) on a thin plate that touches the obstacle's ellipsoid
surface at the point where the outward direction is ``facing`` (a unit vector in world; obstacles only
translate, so world and obstacle-frame directions coincide).

Frames
------
* ``O``: the obstacle frame (origin at the ellipsoid centre, axes parallel to world).
* ``G``: the plate geometry (a box, thin along its own z, its +z face is the marker face; the Drake
  geometry is built in :mod:`pmaf_drake.systems.marker_geometry`).
* ``M``: the marker frame in OpenCV's ArUco convention: origin at the centre of the marker face, +z out
  of the face (toward the camera), +x to the right and +y up as the marker is read. The four corners
  are ``(-s/2, s/2, 0), (s/2, s/2, 0), (s/2, -s/2, 0), (-s/2, -s/2, 0)`` (top-left first, clockwise),
  which is what ``solvePnP(..., SOLVEPNP_IPPE_SQUARE)`` expects.

``marker_size`` ``s`` is the side of the black square; the plate is larger by the white quiet zone.

The textures are generated at run time with ``cv2.aruco`` and cached in a user cache directory
(``$PMAF_DRAKE_CACHE`` or ``$XDG_CACHE_HOME/pmaf_drake`` or ``~/.cache/pmaf_drake``, falling back to
the system temp dir); nothing is committed.
"""
from __future__ import annotations

import dataclasses
import functools
import os
import tempfile
from pathlib import Path

import cv2
import numpy as np

#: ArUco dictionaries accepted in ``PerceptionConfig.marker_dictionary``.
DICTIONARIES = {
    name: getattr(cv2.aruco, name)
    for name in (
        "DICT_4X4_50", "DICT_4X4_100", "DICT_4X4_250", "DICT_4X4_1000",
        "DICT_5X5_50", "DICT_5X5_100", "DICT_5X5_250", "DICT_5X5_1000",
        "DICT_6X6_50", "DICT_6X6_100", "DICT_6X6_250", "DICT_6X6_1000",
        "DICT_ARUCO_ORIGINAL",
    )
    if hasattr(cv2.aruco, name)
}

def dictionary_size(name: str) -> int:
    """Number of marker ids (0 … n − 1) in the ArUco dictionary ``name``."""
    return int(cv2.aruco.getPredefinedDictionary(DICTIONARIES[name]).bytesList.shape[0])


#: Plate thickness [m]. Thin, so the squashed copies of the texture on the side faces are a few
#: pixels wide and never decode.
PLATE_THICKNESS = 0.002

#: Default in-plane turn of the marker [deg]. Edges aligned with the pixel rows give corners
#: quantised to whole pixels (the renderer has no anti-aliasing); a turned marker's edges cross many
#: pixel rows and the corner refinement recovers sub-pixel positions.
DEFAULT_ROLL_DEG = 20.0

# Rotation from the plate geometry frame G to the marker frame M (R_GM), for Drake's texture mapping
# on the +z face of a Box, measured in tests/test_perception_markers.py (render + detect): the image's
# "up" lies along +y of the box and "right" along +x, i.e. M = G.
R_GM = np.eye(3)


def get_dictionary(name: str):
    """The cv2.aruco predefined dictionary called ``name`` (e.g. ``"DICT_4X4_50"``)."""
    if name not in DICTIONARIES:
        raise ValueError(f"unknown ArUco dictionary {name!r}; choose one of {sorted(DICTIONARIES)}")
    return cv2.aruco.getPredefinedDictionary(DICTIONARIES[name])


def dictionary_size(name: str) -> int:
    """Number of marker ids in dictionary ``name``."""
    return int(get_dictionary(name).bytesList.shape[0])


def cache_dir() -> Path:
    """Directory for generated marker textures (created on demand)."""
    return _cache_dir(os.environ.get("PMAF_DRAKE_CACHE"), os.environ.get("XDG_CACHE_HOME"))


@functools.lru_cache(maxsize=8)
def _cache_dir(env, xdg) -> Path:
    if env:
        base = Path(env)
    else:
        base = Path(xdg) / "pmaf_drake" if xdg else Path.home() / ".cache" / "pmaf_drake"
    path = base / "markers"
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".probe{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError:
        path = Path(tempfile.gettempdir()) / "pmaf_drake_markers"
        path.mkdir(parents=True, exist_ok=True)
    return path


def marker_cells(dictionary: str) -> int:
    """Side of the marker in cells, the 1-cell black border included (4x4 → 6)."""
    return int(get_dictionary(dictionary).markerSize) + 2


def marker_image(marker_id: int, dictionary: str = "DICT_4X4_50", quiet_zone_cells: int = 1,
                 pixels_per_cell: int = 32) -> np.ndarray:
    """The marker as a grey uint8 image with a white quiet zone of ``quiet_zone_cells`` cells."""
    n_ids = dictionary_size(dictionary)
    if not 0 <= int(marker_id) < n_ids:
        raise ValueError(f"marker id {marker_id} is outside dictionary {dictionary} (0..{n_ids - 1})")
    if quiet_zone_cells < 0:
        raise ValueError(f"quiet_zone_cells must be >= 0, got {quiet_zone_cells}")
    cells = marker_cells(dictionary)
    img = cv2.aruco.generateImageMarker(get_dictionary(dictionary), int(marker_id),
                                        cells * pixels_per_cell, borderBits=1)
    pad = quiet_zone_cells * pixels_per_cell
    return cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)


def marker_texture_path(marker_id: int, dictionary: str = "DICT_4X4_50",
                        quiet_zone_cells: int = 1) -> str:
    """Path of a PNG texture of marker ``marker_id`` (generated once, then cached)."""
    path = cache_dir() / f"{dictionary}_id{int(marker_id)}_q{int(quiet_zone_cells)}.png"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        img = marker_image(marker_id, dictionary, quiet_zone_cells)
        # Drake's texture loader wants RGB(A); write atomically (parallel runs share the cache).
        rgb = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.png")
        if not cv2.imwrite(str(tmp), rgb):
            raise OSError(f"could not write marker texture {tmp}")
        os.replace(tmp, path)
    return str(path)


def plate_side(marker_size: float, dictionary: str = "DICT_4X4_50", quiet_zone_cells: int = 1) -> float:
    """Side of the square plate that carries a marker of black-square side ``marker_size``."""
    cells = marker_cells(dictionary)
    return marker_size * (cells + 2 * quiet_zone_cells) / cells


def _unit(v, name="facing") -> np.ndarray:
    v = np.asarray(v, dtype=float).reshape(3)
    n = np.linalg.norm(v)
    if not np.isfinite(n) or n < 1e-9:
        raise ValueError(f"{name} must be a finite non-zero 3-vector, got {v}")
    return v / n


def facing_toward(center, camera_position) -> np.ndarray:
    """Unit vector from an obstacle centre toward the camera (a good default marker normal)."""
    return _unit(np.asarray(camera_position, float) - np.asarray(center, float), "camera - center")


def _rotation_with_z(z, roll_deg: float = 0.0) -> np.ndarray:
    """A rotation whose third column is ``z``; its y axis ("up" on the marker) as close to world +z
    as possible (world +x when z is vertical), then turned by ``roll_deg`` about z."""
    z = _unit(z)
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.95 else np.array([1.0, 0.0, 0.0])
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    a = np.radians(roll_deg)
    ca, sa = np.cos(a), np.sin(a)
    return np.column_stack([ca * x + sa * y, -sa * x + ca * y, z])


@dataclasses.dataclass(frozen=True)
class MarkerPlacement:
    """Where a marker sits on its obstacle (pure numpy; used by the scene and by the estimator)."""

    marker_id: int
    marker_size: float
    R_OM: np.ndarray  # (3, 3) marker orientation in the obstacle frame (= world orientation)
    p_OM: np.ndarray  # (3,) marker-face centre in the obstacle frame

    @property
    def p_MO(self) -> np.ndarray:
        """Obstacle centre expressed in the marker frame."""
        return -self.R_OM.T @ self.p_OM

    def corners_O(self) -> np.ndarray:
        """(4, 3) marker corners in the obstacle frame, ArUco order."""
        return (self.R_OM @ marker_object_points(self.marker_size).T).T + self.p_OM


def marker_object_points(marker_size: float) -> np.ndarray:
    """(4, 3) corners in the marker frame in ArUco / IPPE_SQUARE order."""
    h = 0.5 * marker_size
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def marker_placement(marker_id: int, radii, marker_size: float, facing=(1.0, 0.0, 0.0),
                     thickness: float = PLATE_THICKNESS, roll_deg: float = DEFAULT_ROLL_DEG
                     ) -> MarkerPlacement:
    """Placement of a plate touching the ellipsoid with semi-axes ``radii`` where its outward
    normal is ``facing``; the marker face is ``thickness`` outside the surface, turned by
    ``roll_deg`` about its normal (edges not aligned with the pixel grid give sub-pixel corners)."""
    radii = np.asarray(radii, dtype=float).reshape(3)
    if not np.all(np.isfinite(radii)) or np.any(radii <= 0):
        raise ValueError(f"radii must be positive and finite, got {radii}")
    if not (np.isfinite(marker_size) and marker_size > 0):
        raise ValueError(f"marker_size must be positive, got {marker_size}")
    n = _unit(facing)
    # Surface point whose outward normal is n: p = D² n / sqrt(nᵀ D² n), D = diag(radii).
    d2n = radii**2 * n
    p_surface = d2n / np.sqrt(n @ d2n)
    R_OM = _rotation_with_z(n, roll_deg)
    p_OM = p_surface + thickness * n
    return MarkerPlacement(int(marker_id), float(marker_size), R_OM, p_OM)


# ------------------------------------------------------------------ scenario-level helpers
def marker_facing(config, center) -> np.ndarray:
    """Marker normal for an obstacle whose initial centre is ``center`` under a PerceptionConfig:
    ``config.marker_facing`` if set, else toward the camera."""
    if config.marker_facing:
        return _unit(config.marker_facing, "marker_facing")
    cameras = getattr(config, "cameras", None)
    return facing_toward(center, cameras[0].camera_position if cameras else config.camera_position)


def obstacle_list(obstacles) -> list:
    """The obstacle configs (objects with ``center``, ``radii``, ``marker_id``) as a list (None: none)."""
    return list(obstacles or [])


def resolve_marker_ids(obstacles) -> list:
    """Marker id of each obstacle: its ``marker_id`` when >= 0, else its index."""
    ids = []
    for i, o in enumerate(obstacles):
        mid = getattr(o, "marker_id", -1)
        ids.append(int(mid) if mid is not None and mid >= 0 else i)
    return ids


def face_normals(config, center, radii) -> list:
    """Outward normals of an obstacle's marker faces under ``config.marker_faces``.

    ``first_camera``: one face, :func:`marker_facing`. ``each_camera``: face k toward camera k of
    ``config.cameras`` (the single camera when the list is empty) from ``center``; ``None`` for a
    face left out because its normal is within ``2 atan(plate half-side / smallest radius)`` of an
    earlier face's (two plates that close would cut each other; the earlier one serves camera k
    too). The list keeps one slot per camera, so face k always has the id of slot k."""
    if getattr(config, "marker_faces", "first_camera") != "each_camera":
        return [marker_facing(config, center)]
    cameras = getattr(config, "cameras", None) or [config]
    half = 0.5 * plate_side(config.marker_size, config.marker_dictionary, config.marker_quiet_zone_cells)
    min_angle = 2.0 * np.arctan(half / float(np.min(radii)))
    normals: list = []
    for cam in cameras:
        n = facing_toward(center, cam.camera_position)
        close = any(m is not None and np.arccos(np.clip(n @ m, -1.0, 1.0)) < min_angle for m in normals)
        normals.append(None if close else n)
    return normals


def face_marker_id(base_id: int, face: int, id_stride: int) -> int:
    """Id of face ``face`` of the obstacle whose first marker has id ``base_id``: face k carries
    ``base_id + k * id_stride``, ``id_stride`` being one more than the largest first-face id, so
    the ids of all faces of all obstacles differ."""
    return int(base_id) + int(face) * int(id_stride)


def marker_placements(config, centers, radii, marker_ids=None) -> list:
    """The markers of every obstacle: a :class:`MarkerPlacement` per obstacle (id
    ``marker_ids[i]``, default i) when ``config.marker_faces`` is ``first_camera``, a list of them
    (one per face, ids :func:`face_marker_id`) when it is ``each_camera``; there a face whose
    marker (its centre or a corner) lies inside another obstacle at the scenario centres is left out:
    it could never be read whole, and its plate's edges, sticking out of the neighbour, would cut
    the markers around it. ``marker_ids[i]`` None:
    obstacle i carries no marker (its entry is None).

    ``centers`` are the obstacles' scenario centres (they fix which way each marker faces). The
    estimator needs exactly these placements; :func:`pmaf_drake.systems.marker_geometry.placement_geometry_instances`
    builds the matching geometry.
    """
    centers = np.asarray(centers, float).reshape(-1, 3)
    n = centers.shape[0]
    radii = np.asarray(radii, float).reshape(n, 3)
    ids = list(range(n)) if marker_ids is None else list(marker_ids)
    if getattr(config, "marker_faces", "first_camera") != "each_camera":
        return [None if ids[i] is None else
                marker_placement(ids[i], radii[i], config.marker_size, marker_facing(config, centers[i]),
                                 roll_deg=config.marker_roll_deg)
                for i in range(n)]
    stride = max([int(m) for m in ids if m is not None], default=-1) + 1
    faces = [face_normals(config, centers[i], radii[i]) for i in range(n)]
    n_faces = max((len(f) for f in faces), default=0)
    size = dictionary_size(config.marker_dictionary)
    if n and face_marker_id(stride - 1, n_faces - 1, stride) >= size:
        from pmaf_drake.errors import ScenarioError

        raise ScenarioError("perception.marker_dictionary",
                            f"marker_faces each_camera needs ids up to {face_marker_id(stride - 1, n_faces - 1, stride)}"
                            f" ({stride} first-face ids x {n_faces} cameras); {config.marker_dictionary} has "
                            f"{size}: choose a larger dictionary (e.g. DICT_4X4_250)")
    out = []
    for i in range(n):
        if ids[i] is None:
            out.append(None)
            continue
        placed = [marker_placement(face_marker_id(ids[i], k, stride), radii[i], config.marker_size, normal,
                                   roll_deg=config.marker_roll_deg)
                  for k, normal in enumerate(faces[i]) if normal is not None]
        others = [j for j in range(n) if j != i]
        out.append([pl for pl in placed
                    if not _inside_any(centers[i] + np.vstack([pl.p_OM, pl.corners_O()]), centers[others], radii[others])])
    return out


def _inside_any(points, centers, radii) -> bool:
    """Whether any of ``points`` (m, 3) lies inside any of the ellipsoids (centres, semi-axes)."""
    if len(centers) == 0:
        return False
    q = (np.asarray(points)[:, None, :] - centers[None]) / radii[None]
    return bool(np.any(np.sum(q * q, axis=2) < 1.0))


def placements_of(entry) -> list:
    """The markers of one obstacle's entry of :func:`marker_placements` as a list (None: none)."""
    if entry is None:
        return []
    return list(entry) if isinstance(entry, (list, tuple)) else [entry]


def scenario_marker_placements(obstacles, config) -> list:
    """:func:`marker_placements` for the scenario's list of ObstacleConfig."""
    obs = obstacle_list(obstacles)
    return marker_placements(config, [o.center for o in obs], [o.radii for o in obs],
                             resolve_marker_ids(obs))
