"""Obstacle estimation systems (thin Drake wrappers around pmaf_drake.perception).

* :class:`ObstacleEstimator`: camera image → ArUco → obstacle centres → constant-velocity Kalman
  filters → estimated obstacle list. 30 Hz periodic discrete update; the filter state is the
  system's discrete state.
* :class:`GroundTruthNoise`: the true obstacle list + Gaussian noise + dropout (seeded,
  deterministic) through the same filters: tests the planner against estimation without rendering.
* :class:`EstimatedObstacleVisualizer`: draws the estimated obstacles in Meshcat.
* :func:`add_obstacle_estimation`: wires the right one for ``PerceptionConfig.source``.

Common output ports (n = number of scenario obstacles):
``obstacles`` (10 n, the layout of pmaf_drake.interfaces; centres extrapolated to the current time
with the estimated velocity; radii from the scenario; valid = 0 when never seen or stale),
``age`` (n, seconds since the last accepted measurement; inf when never seen),
``position_std`` / ``velocity_std`` (n, √ of the largest eigenvalue of the filter covariance, inf
when never seen), ``detected`` (n, 1 where the last processed frame measured the obstacle).
"""
from __future__ import annotations

import logging
from types import SimpleNamespace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from pmaf_drake.errors import SensorError
from pmaf_drake.interfaces import OBSTACLE_STRIDE, pack_obstacles, unpack_obstacles
from pmaf_drake.perception.aruco import ObstacleMeasurer
from pmaf_drake.perception.config import PerceptionConfig
from pmaf_drake.perception.fusion import fuse_measurements
from pmaf_drake.perception.kalman import ConstantVelocityTracker, TrackState
from pmaf_drake.perception.markers import obstacle_list, scenario_marker_placements
from pmaf_drake.systems.camera import add_camera, draw_camera_frustum

log = logging.getLogger(__name__)


def _as_matrix4(X) -> np.ndarray:
    if hasattr(X, "GetAsMatrix4"):
        return np.asarray(X.GetAsMatrix4())
    X = np.asarray(X, dtype=float)
    if X.shape != (4, 4):
        raise ValueError(f"camera pose must be a RigidTransform or a 4x4 matrix, got shape {X.shape}")
    return X


class _TrackingSystem(LeafSystem):
    """Shared part: the filter state, the periodic update, and the outputs."""

    def __init__(self, config: PerceptionConfig, radii, rates=None):
        super().__init__()
        config.validate("perception")
        self._config = config
        self._stale_cfg = config
        self._radii = np.asarray(radii, dtype=float).reshape(-1, 3)
        if np.any(~np.isfinite(self._radii)) or np.any(self._radii <= 0):
            raise ValueError("obstacle radii must be positive and finite")
        self._n = n = self._radii.shape[0]
        self._tracker = ConstantVelocityTracker.from_config(config)
        self._period = 1.0 / config.rate_hz
        self._state_index = self.DeclareDiscreteState(TrackState.empty(n).to_vector())
        # One periodic update per rate (``rates``: one per camera group; default the config's).
        for group, rate in enumerate(rates or [config.rate_hz]):
            self.DeclarePeriodicDiscreteUpdateEvent(
                1.0 / rate, 0.0, lambda context, ds, group=group: self._update(context, ds, group))
        deps = {self.time_ticket(), self.xd_ticket()}
        self.DeclareVectorOutputPort("obstacles", OBSTACLE_STRIDE * n, self._calc_obstacles,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("age", n, self._calc_age, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("position_std", n, self._calc_pos_std, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("velocity_std", n, self._calc_vel_std, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("detected", n, self._calc_detected,
                                     prerequisites_of_calc={self.xd_ticket()})

    @property
    def num_obstacles(self) -> int:
        return self._n

    @property
    def tracker(self) -> ConstantVelocityTracker:
        return self._tracker

    def track_state(self, context) -> TrackState:
        """The filter state stored in ``context`` (this system's context)."""
        return TrackState.from_vector(context.get_discrete_state(self._state_index).value(), self._n)

    def _measure(self, context, group: int = 0):
        """Return ``(t_measurement, seen, z, R)`` or None when there is nothing new (``group``: the
        periodic update's index, one per rate)."""
        raise NotImplementedError

    def _update(self, context, discrete_state, group: int = 0):
        meas = self._measure(context, group)
        if meas is None:
            return
        t_meas, seen, z, R = meas
        state = self.track_state(context)
        if t_meas <= state.t_state:
            return
        new_state, _ = self._tracker.step(state, t_meas, seen, z, R)
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(new_state.to_vector())

    # ------------------------------------------------------------------ outputs
    def _calc_obstacles(self, context, output):
        s = self.track_state(context)
        t = context.get_time()
        dt = max(t - s.t_state, 0.0) if np.isfinite(s.t_state) else 0.0
        pos = s.x[:, :3] + dt * s.x[:, 3:]
        valid = self._tracker.valid(s, t)
        radii = self._radii
        cfg = self._stale_cfg
        if cfg is not None and cfg.stale_policy == "inflate":
            stale = s.initialized & ~valid
            if np.any(stale):
                pos_std = self._tracker.outputs(s, t)[4]
                grow = np.minimum(cfg.stale_inflation_sigma * np.nan_to_num(pos_std, posinf=np.inf),
                                  cfg.stale_max_inflation_m)
                radii = radii + np.where(stale, grow, 0.0)[:, None]
                valid = valid | stale
        output.SetFromVector(pack_obstacles(pos, radii, s.x[:, 3:], valid))

    def _outputs(self, context):
        return self._tracker.outputs(self.track_state(context), context.get_time())

    def _calc_age(self, context, output):
        output.SetFromVector(self._outputs(context)[3])

    def _calc_pos_std(self, context, output):
        output.SetFromVector(self._outputs(context)[4])

    def _calc_vel_std(self, context, output):
        output.SetFromVector(self._outputs(context)[5])

    def _calc_detected(self, context, output):
        s = self.track_state(context)
        output.SetFromVector((s.initialized & (s.t_seen == s.t_state)).astype(float))


def _radii_of(obstacles) -> np.ndarray:
    return np.array([o.radii for o in obstacles], dtype=float).reshape(len(obstacles), 3)


class ObstacleEstimator(_TrackingSystem):
    """Camera-based obstacle estimation at ``perception.rate_hz``.

    ``ObstacleEstimator(obstacles, perception, camera_info, X_WC)``: ``obstacles`` is the
    scenario's list of ObstacleConfig (``center``, ``radii``, ``marker_id``): radii and marker
    placements come from it (:func:`~pmaf_drake.perception.markers.scenario_marker_placements`, the same rule the
    obstacle source's plates follow). ``X_WC`` is the calibrated camera pose, ``camera_info`` its
    CameraInfo. ``image_delay_s``: age of the image the input delivers at an update (0 for a plain
    RgbdSensor, which renders when evaluated, and for an RgbdSensorDiscrete at the same period,
    whose hold, an unrestricted update, runs before this discrete update; one period per further
    zero-order hold in between). The measurement is time-stamped ``t - image_delay_s`` and the
    ``obstacles`` output is extrapolated from there to the current time.

    Input ``color_image`` (ImageRgba8U). Outputs: see the module docstring.
    """

    def __init__(self, obstacles, perception: PerceptionConfig, camera_info, X_WC,
                 image_delay_s: float = 0.0, placements=None, rates=None):
        obstacles = obstacle_list(obstacles)
        infos = list(camera_info) if isinstance(camera_info, (list, tuple)) else [camera_info]
        poses = list(X_WC) if isinstance(X_WC, (list, tuple)) else [X_WC]
        if len(infos) != len(poses):
            raise ValueError(f"got {len(infos)} camera infos for {len(poses)} camera poses")
        if rates is None:
            rates = [c.rate_hz for c in perception.camera_configs()] if len(infos) > 1 else [perception.rate_hz]
        if len(rates) != len(infos):
            raise ValueError(f"got {len(rates)} camera rates for {len(infos)} cameras")
        # cameras of equal rate share one update (their detections of an instant are fused)
        distinct = sorted(set(float(r) for r in rates))
        super().__init__(perception, _radii_of(obstacles), rates=distinct)
        self._groups = [[k for k, r in enumerate(rates) if float(r) == rate] for rate in distinct]
        config = perception
        if placements is None:
            placements = scenario_marker_placements(obstacles, config)
        if len(placements) != self._n:
            raise ValueError(f"got {len(placements)} marker placements for {self._n} obstacles")
        self._placements = list(placements)
        self._image_sizes = [(info.width(), info.height()) for info in infos]
        self._image_size = self._image_sizes[0]
        # Covariances scaled by the viewing angle where measurements are fused: several cameras,
        # or several markers per obstacle (one camera keeps the single-marker code path).
        several_markers = any(isinstance(p, (list, tuple)) and len(p) > 1 for p in placements)
        weighting = len(infos) > 1 or several_markers
        self._measurers = [ObstacleMeasurer.from_config(placements, _as_matrix4(X), np.asarray(info.intrinsic_matrix()),
                                                        config, weighting) for info, X in zip(infos, poses)]
        self._measurer = self._measurers[0]
        self._image_delay = float(image_delay_s)
        if not (np.isfinite(self._image_delay) and self._image_delay >= 0):
            raise ValueError(f"image_delay_s must be >= 0, got {image_delay_s}")
        # Warn once per unknown id (logging de-duplication only; not system state).
        self._warned_ids: set[int] = set()
        self._image_ports = [self.DeclareAbstractInputPort("color_image" if k == 0 else f"color_image_{k}",
                                                           AbstractValue.Make(ImageRgba8U()))
                             for k in range(len(infos))]

    @classmethod
    def from_placements(cls, perception: PerceptionConfig, radii, placements, X_WC, camera_info,
                        image_delay_s: float = 0.0) -> "ObstacleEstimator":
        """Explicit form: obstacle radii (n, 3) and per obstacle a MarkerPlacement, a list of them
        (markers on several faces) or None."""
        radii = np.asarray(radii, dtype=float).reshape(-1, 3)
        obstacles = [SimpleNamespace(center=[0.0, 0.0, 0.0], radii=r.tolist(), marker_id=-1)
                     for r in radii]
        return cls(obstacles, perception, camera_info, X_WC, image_delay_s, placements=list(placements))

    @property
    def measurer(self) -> ObstacleMeasurer:
        return self._measurer

    @property
    def num_cameras(self) -> int:
        return len(self._measurers)

    def measure_camera(self, context, k: int):
        """Camera k's measurement (:class:`~pmaf_drake.perception.aruco.Measurement`) of its
        current image, covariances scaled by each marker's viewing angle."""
        port = self._image_ports[k]
        if not port.HasValue(context):
            raise SensorError(f"ObstacleEstimator: input port '{port.get_name()}' is not connected")
        image = port.Eval(context)
        w, h = image.width(), image.height()
        if (w, h) != tuple(self._image_sizes[k]):
            raise SensorError(f"ObstacleEstimator: {port.get_name()} is {w}x{h}, the calibrated camera "
                              f"is {self._image_sizes[k][0]}x{self._image_sizes[k][1]}")
        measurer = self._measurers[k]
        m = measurer.measure(np.asarray(image.data))
        for mid in m.unknown_ids:
            if mid not in self._warned_ids:
                self._warned_ids.add(mid)
                log.warning("ObstacleEstimator: marker id %d belongs to no scenario obstacle; ignored",
                            mid)
        return m

    def _measure(self, context, group: int = 0):
        t = context.get_time() - self._image_delay
        if t < -1e-12:
            return None
        ms = [self.measure_camera(context, k) for k in self._groups[group]]
        if len(ms) == 1:
            m = ms[0]
            return t, m.seen, np.where(m.seen[:, None], m.centers, 0.0), m.covariances
        seen, z, R = fuse_measurements(np.array([m.seen for m in ms]),
                                       np.array([np.where(m.seen[:, None], m.centers, 0.0) for m in ms]),
                                       np.array([m.covariances for m in ms]))
        return t, seen, z, R


class GroundTruthNoise(_TrackingSystem):
    """True obstacle list + Gaussian noise (``perception.noise_std`` per axis) + dropout
    (``perception.dropout`` per obstacle and frame), through the same constant-velocity filters as
    the camera path: the planner sees estimation effects without rendering.

    ``GroundTruthNoise(obstacles, perception, scenario_seed)`` (the scenario's obstacle list and
    seed); input ``obstacles`` (the true list, 10 n), outputs as ObstacleEstimator. Deterministic:
    the noise of frame k comes from ``numpy.random.default_rng([perception.seed, scenario_seed,
    k])``; no random state is kept.
    Obstacles whose true ``valid`` is 0 (not yet appeared) are not measured.
    """

    def __init__(self, obstacles, perception: PerceptionConfig, scenario_seed: int = 0):
        obstacles = obstacle_list(obstacles)
        super().__init__(perception, _radii_of(obstacles))
        self._seed = [int(perception.seed), int(scenario_seed)]
        self.DeclareVectorInputPort("obstacles", OBSTACLE_STRIDE * self._n)
        self._std = max(perception.noise_std, 1e-4)

    def _measure(self, context, group: int = 0):
        v = self.get_input_port(0).Eval(context)
        if not np.all(np.isfinite(v)):
            raise SensorError("GroundTruthNoise: input 'obstacles' contains NaN or inf")
        centers, _, _, valid = unpack_obstacles(v)
        t = context.get_time()
        k = int(round(t * self._config.rate_hz))
        rng = np.random.default_rng(self._seed + [k])
        noise = rng.standard_normal((self._n, 3)) * self._config.noise_std
        keep = rng.random(self._n) >= self._config.dropout
        seen = valid & keep
        R = np.tile(self._std**2 * np.eye(3), (self._n, 1, 1))
        return t, seen, centers + noise, R


class EstimatedObstacleVisualizer(LeafSystem):
    """Draws the estimated obstacles as translucent ellipsoids under ``path`` in Meshcat (hidden
    while not valid). Input ``obstacles`` (10 n). Publishes at ``rate_hz``; while the Meshcat is
    recording, the poses also go into the recording."""

    def __init__(self, meshcat, radii, path: str = "/perception/estimated", rate_hz: float = 30.0,
                 rgba=None):
        super().__init__()
        from pydrake.geometry import Ellipsoid, Rgba

        self._meshcat = meshcat
        self._path = path
        self._radii = np.asarray(radii, float).reshape(-1, 3)
        n = self._radii.shape[0]
        rgba = rgba or Rgba(0.1, 0.6, 1.0, 0.35)
        for i, r in enumerate(self._radii):
            meshcat.SetObject(f"{path}/{i}", Ellipsoid(*r), rgba)
            meshcat.SetProperty(f"{path}/{i}", "visible", False)
        self.DeclareVectorInputPort("obstacles", OBSTACLE_STRIDE * n)
        self.DeclarePeriodicPublishEvent(1.0 / rate_hz, 0.0, self._publish)

    def _publish(self, context):
        from pydrake.math import RigidTransform

        centers, _, _, valid = unpack_obstacles(self.get_input_port(0).Eval(context))
        t = context.get_time()  # used only while the Meshcat is recording
        for i, (c, ok) in enumerate(zip(centers, valid)):
            p = f"{self._path}/{i}"
            self._meshcat.SetProperty(p, "visible", bool(ok), t)
            if ok:
                self._meshcat.SetTransform(p, RigidTransform(c), t)


def add_obstacle_estimation(builder, obstacles, perception: PerceptionConfig, true_obstacles_port,
                            scene_graph=None, meshcat=None, scenario_seed: int = 0):
    """Add what ``perception.source`` asks for; return ``(obstacles_output_port, parts)``.

    * ``ground_truth``: ``true_obstacles_port`` itself.
    * ``noisy_ground_truth``: a GroundTruthNoise fed by ``true_obstacles_port``.
    * ``camera``: the camera (:func:`pmaf_drake.systems.camera.add_camera`, a plain RgbdSensor
      rendering at the estimator's updates) and an ObstacleEstimator; needs ``scene_graph``. The
      obstacle source must carry the plates of
      :func:`~pmaf_drake.systems.marker_geometry.obstacle_marker_geometry` (same obstacles).

    ``obstacles`` is the scenario's obstacle list, ``scenario_seed`` its seed (the noise's).

    With ``meshcat``: estimated obstacles drawn (and the camera frustum for ``camera``).
    ``parts`` holds the added systems (``estimator``, ``camera``, ``X_WC``, ``camera_info``).
    """
    perception.validate("perception")
    radii = _radii_of(obstacle_list(obstacles))
    parts = {}
    if perception.source == "ground_truth":
        return true_obstacles_port, parts
    if perception.source == "noisy_ground_truth":
        est = builder.AddSystem(GroundTruthNoise(obstacles, perception, scenario_seed))
        est.set_name("obstacle_noise")
        builder.Connect(true_obstacles_port, est.GetInputPort("obstacles"))
    else:
        if scene_graph is None:
            raise ValueError("perception.source 'camera' needs the scene_graph")
        configs = perception.camera_configs()
        added = [add_camera(builder, scene_graph, c, name="camera" if k == 0 else f"camera_{k}")
                 for k, c in enumerate(configs)]
        cameras, infos, poses = zip(*added)
        if len(configs) == 1:
            est = builder.AddSystem(ObstacleEstimator(obstacles, perception, infos[0], poses[0]))
        else:
            est = builder.AddSystem(ObstacleEstimator(obstacles, perception, list(infos), list(poses),
                                                      rates=[c.rate_hz for c in configs]))
        est.set_name("obstacle_estimator")
        for k, camera in enumerate(cameras):
            builder.Connect(camera.GetOutputPort("color_image"),
                            est.GetInputPort("color_image" if k == 0 else f"color_image_{k}"))
        parts.update(camera=cameras[0], X_WC=poses[0], camera_info=infos[0], cameras=list(cameras),
                     camera_poses=list(poses), camera_infos=list(infos))
        if meshcat is not None:
            for k, (X, info) in enumerate(zip(poses, infos)):
                draw_camera_frustum(meshcat, X, info, path="/perception/camera" if k == 0 else f"/perception/camera_{k}")
    parts["estimator"] = est
    if meshcat is not None:
        vis = builder.AddSystem(EstimatedObstacleVisualizer(meshcat, radii, rate_hz=perception.rate_hz))
        builder.Connect(est.GetOutputPort("obstacles"), vis.get_input_port(0))
        parts["visualizer"] = vis
    return est.GetOutputPort("obstacles"), parts
