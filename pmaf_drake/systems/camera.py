"""The simulated, calibrated camera (Drake ``RgbdSensor`` rendered by ``RenderEngineVtk``).

The camera looks from ``camera_position`` at ``camera_target`` with world +z as "up". Its frame C is
Drake's (and OpenCV's) camera convention: +z forward, +x right, +y down, so a ``solvePnP`` pose is
``X_CM`` directly and ``X_WM = X_WC @ X_CM``.
"""
from __future__ import annotations

import math

import numpy as np

from pmaf_drake.perception.config import PerceptionConfig

RENDERER_NAME = "pmaf_vtk"


def look_at_rotation(position, target) -> np.ndarray:
    """R_WC (3x3) of a camera at ``position`` looking at ``target`` (+z forward, +y down)."""
    position = np.asarray(position, dtype=float).reshape(3)
    forward = np.asarray(target, dtype=float).reshape(3) - position
    if np.linalg.norm(forward) < 1e-9:
        raise ValueError("camera target coincides with the camera position")
    z = forward / np.linalg.norm(forward)
    up = np.array([0.0, 0.0, 1.0])
    if abs(z @ up) > 0.999:
        raise ValueError("camera looks straight up or down; world +z cannot be 'up' in the image")
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def camera_pose(config: PerceptionConfig):
    """World pose X_WC (a pydrake ``RigidTransform``) of the camera in ``config``."""
    from pydrake.math import RigidTransform, RotationMatrix

    R = look_at_rotation(config.camera_position, config.camera_target)
    return RigidTransform(RotationMatrix(R), np.asarray(config.camera_position, dtype=float))


def intrinsics(config: PerceptionConfig) -> np.ndarray:
    """The 3x3 intrinsic matrix K (pixels) of the camera in ``config``."""
    w, h = config.image_width, config.image_height
    f = 0.5 * w / math.tan(0.5 * math.radians(config.fov_x_deg))
    return np.array([[f, 0.0, 0.5 * w - 0.5], [0.0, f, 0.5 * h - 0.5], [0.0, 0.0, 1.0]])


def camera_info(config: PerceptionConfig):
    """Drake ``CameraInfo`` matching :func:`intrinsics`."""
    from pydrake.systems.sensors import CameraInfo

    K = intrinsics(config)
    return CameraInfo(width=config.image_width, height=config.image_height, focal_x=K[0, 0],
                      focal_y=K[1, 1], center_x=K[0, 2], center_y=K[1, 2])


def ensure_renderer(scene_graph, name: str = RENDERER_NAME) -> str:
    """Add a RenderEngineVtk (EGL backend: headless, CPU) called ``name`` unless present."""
    from pydrake.geometry import MakeRenderEngineVtk, RenderEngineVtkParams

    if not scene_graph.HasRenderer(name):
        params = RenderEngineVtkParams(backend="EGL")
        params.default_clear_color = [0.85, 0.87, 0.9]
        scene_graph.AddRenderer(name, MakeRenderEngineVtk(params))
    return name


def make_rgbd_sensor(scene_graph, config: PerceptionConfig, renderer_name: str = RENDERER_NAME):
    """A continuous ``RgbdSensor`` (renders whenever its output is evaluated) at the config's pose."""
    from pydrake.geometry import (ClippingRange, ColorRenderCamera, DepthRange, DepthRenderCamera,
                                  RenderCameraCore)
    from pydrake.math import RigidTransform
    from pydrake.systems.sensors import RgbdSensor

    info = camera_info(config)
    core = RenderCameraCore(renderer_name, info, ClippingRange(0.05, 20.0), RigidTransform())
    color = ColorRenderCamera(core, False)
    depth = DepthRenderCamera(core, DepthRange(0.06, 19.0))
    X_WC = camera_pose(config)
    sensor = RgbdSensor(scene_graph.world_frame_id(), X_WC, color, depth)
    return sensor, info, X_WC


def add_camera(builder, scene_graph, config: PerceptionConfig, name: str = "camera",
               discrete: bool = False):
    """Add the calibrated camera to ``builder``, connected to ``scene_graph``'s query port.

    Adds the VTK renderer to ``scene_graph`` if needed. ``discrete=False`` (default): a plain
    ``RgbdSensor``, which renders when its ``color_image`` output is evaluated; the estimator
    evaluates it once per update, so images are taken at ``config.rate_hz`` with no latency.
    ``discrete=True``: an ``RgbdSensorDiscrete`` (zero-order hold at ``1 / rate_hz``). Its hold is an
    unrestricted update, which Drake applies before the discrete updates of the same instant, so an
    estimator updating at the same instants sees the image of that instant: ``image_delay_s = 0``
    (measured: the measurement matches the true position at the update, not one frame earlier).
    Each further zero-order hold at the same period adds one frame of delay. (The sensor's
    ``image_time`` port is not usable in drake 1.58: it returns the camera pose.)

    Returns ``(camera_system, CameraInfo, X_WC)``; the system's ``color_image`` output port is an
    ImageRgba8U.
    """
    config.validate("perception")
    renderer = ensure_renderer(scene_graph)
    sensor, info, X_WC = make_rgbd_sensor(scene_graph, config, renderer)
    if discrete:
        from pydrake.systems.sensors import RgbdSensorDiscrete

        camera = builder.AddSystem(RgbdSensorDiscrete(sensor, 1.0 / config.rate_hz, False))
    else:
        camera = builder.AddSystem(sensor)
    camera.set_name(name)
    builder.Connect(scene_graph.get_query_output_port(), camera.query_object_input_port())
    return camera, info, X_WC


def frustum_corners(X_WC, K: np.ndarray, width: int, height: int, depth: float) -> np.ndarray:
    """(4, 3) world points of the image corners at distance ``depth`` along the optical axis."""
    uv = np.array([[-0.5, -0.5], [width - 0.5, -0.5], [width - 0.5, height - 0.5], [-0.5, height - 0.5]])
    rays = np.column_stack([(uv[:, 0] - K[0, 2]) / K[0, 0], (uv[:, 1] - K[1, 2]) / K[1, 1],
                            np.ones(4)]) * depth
    X = X_WC.GetAsMatrix4()
    return rays @ X[:3, :3].T + X[:3, 3]


def draw_camera_frustum(meshcat, X_WC, info, path: str = "/perception/camera", depth: float = 2.5,
                        rgba=None) -> None:
    """Draw the camera frustum (apex at the camera, rectangle at ``depth``) as lines in Meshcat."""
    from pydrake.geometry import Rgba

    rgba = rgba or Rgba(0.1, 0.3, 0.9, 1.0)
    K = np.asarray(info.intrinsic_matrix())
    corners = frustum_corners(X_WC, K, info.width(), info.height(), depth)
    apex = X_WC.translation()
    start = np.vstack([np.tile(apex, (4, 1)), corners]).T
    end = np.vstack([corners, np.roll(corners, -1, axis=0)]).T
    meshcat.SetLineSegments(path, start, end, 2.0, rgba)
