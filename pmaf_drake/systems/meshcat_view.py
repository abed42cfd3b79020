"""What every Meshcat view of a run shares: a camera that frames the scene, the goal marker, no
helper clutter, text labels, a heads-up panel fixed to the camera, and keyframes for the replay.

- :func:`frame_camera` / :func:`camera_framing`: a three-quarter view from in front of the arms,
  off to one side and above (Meshcat's own default looks along the line through both robot bases,
  so one arm hides the other), at the distance where every given point is in the picture, from
  the first of a few such views in which no obstacle hides the goal, the tray or the cup.
- :func:`hide_helpers`: the world axes (a blue line through the table) and the grid go.
- :func:`draw_goal`: a green sphere at the goal and a thin line down to the table.
- :func:`add_label`, :func:`add_panel`: a text label (a flat glTF rectangle with the text as its
  texture; Meshcat has no text geometry) and a coloured rectangle, both unlit.
- The heads-up panel (:data:`HUD`, :func:`hud_pose`): objects under the camera's own node move with
  the camera, so they stay where they are on screen however the view is turned. Its unit is half
  the picture's height at :data:`HUD_DISTANCE` in front of the camera (Meshcat's camera has a fixed
  75° vertical field of view): y from -1 (bottom) to 1 (top), x from -aspect to +aspect.
- :func:`record_visible`: a visibility keyframe in the recording only (the live view unchanged),
  for what must be hidden at the start of the replay but is already shown live.

Everything here is also in ``replay.html``: ``Meshcat.StaticHtml()`` keeps the camera, its
children and the recorded animation.
"""
from __future__ import annotations

import base64
import json
from typing import Iterable, Optional

import numpy as np
from pydrake.common import MemoryFile
from pydrake.geometry import InMemoryMesh, Mesh, Rgba, Sphere
from pydrake.math import RigidTransform

#: Meshcat's default perspective camera (meshcat.js): vertical field of view, degrees.
MESHCAT_FOV_DEG = 75.0
#: The aspect ratio the camera framing assumes (a 1280 x 800 window); wider windows show more.
FRAMING_ASPECT = 1.6
#: The share of the picture's width left of the scene for the heads-up panel.
HUD_RESERVE = 0.18
#: The heads-up panel: a node under the camera object (three.js camera frame: x right, y up, -z
#: forward).
HUD = "/Cameras/default/rotated/<object>/pmaf_hud"
#: Distance of the panel in front of the camera, m: close, so that no scene object comes between.
HUD_DISTANCE = 0.05
#: The panel's left edge in its units: visible in windows at least 1.45 times as wide as high.
HUD_LEFT = -1.45
GOAL_RGBA = (0.1, 0.75, 0.2, 1.0)


def hide_helpers(meshcat) -> None:
    """Hides Meshcat's world axes and grid (the axes draw a blue line up through the table)."""
    meshcat.SetProperty("/Axes", "visible", False)
    meshcat.SetProperty("/Grid", "visible", False)


def camera_framing(points, direction=None, fov_deg: float = MESHCAT_FOV_DEG,
                   aspect: float = FRAMING_ASPECT, margin: float = 0.08, left_reserve: float = HUD_RESERVE):
    """(camera position, target) in world coordinates: the camera looks from ``direction`` and
    stands as close as it can while every point stays inside the picture, ``margin`` (a fraction of
    the half-width / half-height) from its edges, and right of the left ``left_reserve`` fraction
    of the picture's width (where the heads-up panel is).

    In the camera's frame (forward f = -d, right r, up u) a point w relative to the target is at
    depth w·f + s when the camera stands at target + s d, and at lateral offsets w·r, w·u that do
    not depend on s. Centred (no reserve), it is in the picture when |w·r| ≤ tx (w·f + s) and
    |w·u| ≤ ty (w·f + s): the smallest s is the largest of |w·r| / tx - w·f and |w·u| / ty - w·f over
    the points. With a reserve the camera and its target move left by the reserve's share of the
    half-width at the target's depth, and s grows until every point fits the narrower window."""
    p = np.asarray(points, float).reshape(-1, 3)
    lo, hi = p.min(axis=0), p.max(axis=0)
    centre = 0.5 * (lo + hi)
    d = np.asarray(view_direction(*CANDIDATE_VIEWS[0]) if direction is None else direction, float)
    d = d / np.linalg.norm(d)
    f = -d
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    ty = np.tan(np.radians(fov_deg) / 2.0) * (1.0 - margin)
    tx = np.tan(np.radians(fov_deg) / 2.0) * aspect * (1.0 - margin)
    w = p - centre
    x, y, depth = w @ r, w @ u, w @ f
    half = tx * (1.0 - left_reserve)           # the usable window's half-width, in tan units
    s = np.max(np.maximum(np.abs(x) / half, np.abs(y) / ty) - depth)
    s = max(float(s), float(np.max(-depth)) + 0.1, 0.5)   # in front of every point, not inside the scene
    shift = tx * left_reserve                  # the usable window's centre, right of the picture's
    for _ in range(60):
        z = depth + s
        xs = x + shift * s                     # the camera moved left by shift * s
        if np.all(z > 0) and np.all(xs <= tx * z) and np.all(xs >= (-tx + 2 * shift) * z) and np.all(np.abs(y) <= ty * z):
            break
        s *= 1.03
    target = centre - shift * s * r
    return target + s * d, target


def view_direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """The unit direction from the scene to the camera: ``azimuth_deg`` from the -x axis (in front
    of the arms) toward -y (the left arm's side), ``elevation_deg`` above the table."""
    a, e = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.array([-np.cos(a) * np.cos(e), -np.sin(a) * np.cos(e), np.sin(e)])


#: The views tried in turn (azimuth, elevation, degrees), the first with nothing hidden taken.
CANDIDATE_VIEWS = ((35, 50), (50, 50), (20, 50), (35, 62), (-35, 50), (-50, 50), (35, 72), (145, 50),
                   (-145, 50))


def segment_hits_ellipsoid(a, b, center, radii) -> bool:
    """Whether the segment a-b passes through the axis-aligned ellipsoid (center, semi-axes radii):
    scaled by the semi-axes the ellipsoid is the unit sphere, and the segment's closest point to
    its centre is inside it."""
    r = np.asarray(radii, float)
    pa, pb = (np.asarray(a, float) - center) / r, (np.asarray(b, float) - center) / r
    d = pb - pa
    t = np.clip(-(pa @ d) / max(d @ d, 1e-12), 0.0, 1.0)
    return bool(np.linalg.norm(pa + t * d) < 1.0)


def hidden_targets(camera, targets, obstacles, clearance: float = 0.06) -> list:
    """The indices of ``targets`` (points) that some obstacle ((center, radii) pairs), grown by
    ``clearance`` (so that a marker around the point is not half hidden), hides from ``camera``."""
    return [k for k, p in enumerate(np.asarray(targets, float).reshape(-1, 3))
            if any(segment_hits_ellipsoid(camera, p, c, np.asarray(r, float) + clearance) for c, r in obstacles)]


def choose_view(points, targets=(), obstacles=(), candidates=CANDIDATE_VIEWS, **kwargs):
    """(camera, target) of the first of ``candidates`` from which no obstacle hides any of
    ``targets`` (the goal, the tray, the cup), each framed by :func:`camera_framing`; the one hiding
    the fewest when every view hides some."""
    best = None
    for az, el in candidates:
        camera, target = camera_framing(points, direction=view_direction(az, el), **kwargs)
        n = len(hidden_targets(camera, targets, obstacles)) if len(targets) else 0
        if best is None or n < best[0]:
            best = (n, camera, target)
        if n == 0:
            break
    return best[1], best[2]


def frame_camera(meshcat, points, targets=(), obstacles=(), **kwargs):
    """Points Meshcat's camera at ``points`` from the first candidate view that hides none of
    ``targets`` behind ``obstacles`` (:func:`choose_view`); returns (camera, target)."""
    camera, target = choose_view(points, targets, obstacles, **kwargs)
    meshcat.SetCameraPose(camera, target)
    return camera, target


def obstacle_extent_points(obstacles, t_end: float, samples: int = 12) -> np.ndarray:
    """The ends of every obstacle's semi-axes from its start time until ``t_end`` (moving ones at
    ``samples`` times), as (N, 3): what the camera should see of the obstacles."""
    out = []
    for o in obstacles:
        c, r, v = (np.asarray(x, float) for x in (o.center, o.radii, o.velocity))
        t0 = max(float(o.start_time), 0.0)
        times = [t0] if not np.any(v) else np.linspace(t0, max(t0, t_end), samples)
        for t in times:
            ct = c + v * t
            out += [ct + s * r[k] * np.eye(3)[k] for k in range(3) for s in (-1.0, 1.0)]
    return np.asarray(out, float).reshape(-1, 3)


def obstacles_at_start(obstacles) -> list:
    """(center, radii) of every obstacle where it appears (at its start time)."""
    return [(np.asarray(o.center, float) + np.asarray(o.velocity, float) * max(float(o.start_time), 0.0),
             np.asarray(o.radii, float)) for o in obstacles]


def framing_points(core_points, obstacle_points, reach: float = 0.6, pad: float = 0.1) -> np.ndarray:
    """``core_points`` (robots, tray, start, goal: always framed), each grown to a cube of
    half-width ``pad`` (the bodies around their origins), and those ``obstacle_points`` within
    ``reach`` of the core's bounding box, clipped to that box grown by ``reach`` (an obstacle
    passing far away does not push the camera back)."""
    core = np.asarray(core_points, float).reshape(-1, 3)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float) * pad
    grown = (core[:, None, :] + corners[None]).reshape(-1, 3)
    lo, hi = core.min(axis=0) - reach, core.max(axis=0) + reach
    obs = np.asarray(obstacle_points, float).reshape(-1, 3)
    return np.vstack([grown, np.clip(obs, lo, hi)])


def draw_goal(meshcat, position, floor_z: float, path: str = "goal", radius: float = 0.035) -> None:
    """A green sphere at the goal and a thin green line straight down to ``floor_z`` (the table
    top), so that its height reads in any view."""
    p = np.asarray(position, float)
    meshcat.SetObject(f"{path}/marker", Sphere(radius), Rgba(*GOAL_RGBA))
    meshcat.SetTransform(f"{path}/marker", RigidTransform(p))
    if p[2] > floor_z:
        meshcat.SetLine(f"{path}/height", np.array([[p[0], p[0]], [p[1], p[1]], [floor_z, p[2]]]), 2.0,
                        Rgba(*GOAL_RGBA))


def hud_pose(x: float, y: float) -> RigidTransform:
    """The pose, relative to :data:`HUD`, of the point (x, y) of the heads-up panel's units."""
    h = HUD_DISTANCE * np.tan(np.radians(MESHCAT_FOV_DEG) / 2.0)
    return RigidTransform([x * h, y * h, -HUD_DISTANCE])


def hud_scale() -> float:
    """Metres per unit of the heads-up panel."""
    return HUD_DISTANCE * np.tan(np.radians(MESHCAT_FOV_DEG) / 2.0)


# -- flat, unlit panels and labels ----------------------------------------------------------------

LABEL_PIXELS = 48   # texture height of a label; shown at about 16-20 px it stays sharp


def _srgb_to_linear(c: float) -> float:
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def quad_mesh(width: float, height: float, rgba=(1.0, 1.0, 1.0, 1.0), png: Optional[bytes] = None,
              name: str = "quad") -> Mesh:
    """A flat rectangle ``width`` x ``height`` m as an in-memory glTF mesh: its left edge on the
    y axis of its frame, centred on the x axis, its face toward +z, in one colour (``rgba``, sRGB
    0-1) or showing the image ``png`` (PNG bytes). Its material is unlit (glTF's
    KHR_materials_unlit: three.js draws it in its own colours, whatever the lights and the view),
    which Drake's shapes with a ``diffuse_map`` are not: their text washes out or darkens as the
    camera turns. glTF is y-up, and Drake turns a glTF's y axis into z: the vertices are written so
    that the face ends up toward +z."""
    w, h = float(width), float(height)
    # (x, y, z) after Drake's y-up to z-up turn (x, y, z)_gltf -> (x, -z, y): gltf (x, 0, -y) lands at (x, y, 0)
    pos = np.array([[0, 0, h / 2], [w, 0, h / 2], [w, 0, -h / 2], [0, 0, -h / 2]], np.float32)
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)   # glTF's v runs down the image
    idx = np.array([0, 3, 2, 0, 2, 1, 0, 1, 2, 0, 2, 3], np.uint16)     # both faces
    blob = pos.tobytes() + uv.tobytes() + idx.tobytes()
    factor = [_srgb_to_linear(float(c)) for c in tuple(rgba)[:3]] + [float(tuple(rgba)[3])]
    material = {"pbrMetallicRoughness": {"baseColorFactor": factor, "metallicFactor": 0.0, "roughnessFactor": 1.0},
                "extensions": {"KHR_materials_unlit": {}}}
    if factor[3] < 1.0:
        material["alphaMode"] = "BLEND"
    gltf = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "extensionsUsed": ["KHR_materials_unlit"], "materials": [material],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "material": 0}]}],
        "buffers": [{"byteLength": len(blob),
                     "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48},
                        {"buffer": 0, "byteOffset": 48, "byteLength": 32},
                        {"buffer": 0, "byteOffset": 80, "byteLength": idx.nbytes}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                       "min": pos.min(axis=0).tolist(), "max": pos.max(axis=0).tolist()},
                      {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
                      {"bufferView": 2, "componentType": 5123, "count": int(idx.size), "type": "SCALAR"}],
    }
    if png is not None:
        gltf["images"] = [{"uri": "data:image/png;base64," + base64.b64encode(png).decode()}]
        gltf["samplers"] = [{"magFilter": 9729, "minFilter": 9987}]   # linear, mipmapped
        gltf["textures"] = [{"source": 0, "sampler": 0}]
        material["pbrMetallicRoughness"]["baseColorTexture"] = {"index": 0}
    return Mesh(InMemoryMesh(mesh_file=MemoryFile(json.dumps(gltf), ".gltf", name)))


def label_image(text: str, color=(0, 0, 0), background=(255, 255, 255), pixels: int = LABEL_PIXELS,
                swatch=None) -> np.ndarray:
    """The label as an RGB image ``pixels`` high (OpenCV's Hershey duplex font); ``swatch``: an RGB
    colour drawn as a short thick line before the text (a legend entry). Colours RGB 0-255."""
    import cv2

    scale = pixels / 40.0
    thickness = max(1, int(round(pixels / 30)))
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_DUPLEX, scale, thickness)
    pad = int(0.25 * pixels)
    sw = int(1.2 * pixels) if swatch is not None else 0
    img = np.empty((pixels, w + 2 * pad + sw, 3), np.uint8)
    img[:] = background
    if swatch is not None:
        cv2.line(img, (pad, pixels // 2), (pad + sw - pad // 2, pixels // 2),
                 tuple(int(c) for c in swatch), max(2, pixels // 7), cv2.LINE_AA)
    y = (pixels + h) // 2 - max(0, base // 3)
    cv2.putText(img, text, (pad + sw, y), cv2.FONT_HERSHEY_DUPLEX, scale, tuple(int(c) for c in color),
                thickness, cv2.LINE_AA)
    return img


def add_label(meshcat, path: str, text: str, height: float, color=(0, 0, 0), background=(255, 255, 255),
              swatch=None) -> float:
    """Sets ``path`` to a text label ``height`` m high whose left edge is at the path's origin (the
    text on its +z face, reading along +x); returns its width, m. RGB colours 0-255."""
    import cv2

    img = label_image(text, color, background, swatch=swatch)
    ok, png = cv2.imencode(".png", np.ascontiguousarray(img[:, :, ::-1]))   # OpenCV writes BGR
    width = height * img.shape[1] / img.shape[0]
    meshcat.SetObject(f"{path}/text", quad_mesh(width, height, png=png.tobytes(), name=text[:40]))
    return width


def add_panel(meshcat, path: str, width: float, height: float, color, alpha: float = 1.0) -> None:
    """Sets ``path`` to a flat, unlit rectangle in one colour ('#rrggbb' or RGB 0-1), left edge at
    the path's origin."""
    r, g, b = rgb255(color)
    meshcat.SetObject(f"{path}/panel", quad_mesh(width, height, (r / 255, g / 255, b / 255, alpha)))


def rgb255(rgba) -> tuple:
    """(r, g, b) 0-255 from an RGBA or RGB tuple of floats 0-1 or a '#rrggbb' string."""
    if isinstance(rgba, str):
        s = rgba.lstrip("#")
        return tuple(int(s[i:i + 2], 16) for i in (0, 2, 4))
    return tuple(int(round(255 * float(c))) for c in tuple(rgba)[:3])


def rgba01(color, alpha: float = 1.0) -> Rgba:
    """A pydrake Rgba from '#rrggbb' or a float tuple."""
    r, g, b = rgb255(color)
    return Rgba(r / 255.0, g / 255.0, b / 255.0, alpha)


# -- replay keyframes ---------------------------------------------------------------------------

def recording_frame(meshcat, t: float) -> int:
    """The frame of the Meshcat's recording at time ``t`` (rounded, where ``MeshcatAnimation.frame``
    floors: an event at 0.3 s computed as 0.29999... s stays in frame 15 at 50 fps)."""
    rec = meshcat.get_mutable_recording()
    return max(0, int(round((t - rec.start_time()) * rec.frames_per_second())))


def record_visible(meshcat, path: str, visible: bool, t: float) -> None:
    """A visibility keyframe at time ``t`` in the recording only: the live view is unchanged."""
    meshcat.get_mutable_recording().SetProperty(recording_frame(meshcat, t), path, "visible", bool(visible))


def set_visible(meshcat, path: str, visible: bool, t: Optional[float] = None) -> None:
    """Shows or hides ``path`` live and, with ``t``, in the recording at ``t``."""
    meshcat.SetProperty(path, "visible", bool(visible))
    if t is not None:
        record_visible(meshcat, path, visible, t)


def record_property(meshcat, path: str, prop: str, value, t: float) -> None:
    """Sets a vector or number property live and as a keyframe of the recording at ``t``."""
    value = [float(v) for v in value] if isinstance(value, Iterable) else float(value)
    meshcat.SetProperty(path, prop, value)
    meshcat.get_mutable_recording().SetProperty(recording_frame(meshcat, t), path, prop, value)
