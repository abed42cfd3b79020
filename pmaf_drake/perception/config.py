"""`PerceptionConfig`: the `perception:` section of a scenario (see docs/architecture.md)."""

import dataclasses
import math

from pmaf_drake.errors import ScenarioError

SOURCES = ("ground_truth", "noisy_ground_truth", "camera")


def _finite(v) -> bool:
    try:
        return math.isfinite(float(v))
    except (TypeError, ValueError):
        return False


MAX_CAMERAS = 8
#: Choices of ``PerceptionConfig.marker_faces``.
MARKER_FACES = ("first_camera", "each_camera")


@dataclasses.dataclass
class CameraConfig:
    """One calibrated camera of ``perception.cameras`` (the fields mean what the single-camera
    fields of :class:`PerceptionConfig` with the same names mean)."""

    camera_position: list[float] = dataclasses.field(default_factory=lambda: [2.3, 0.0, 0.65])
    camera_target: list[float] = dataclasses.field(default_factory=lambda: [0.2, 0.0, 0.55])
    image_width: int = 640
    image_height: int = 480
    fov_x_deg: float = 69.0
    rate_hz: float = 30.0


@dataclasses.dataclass
class PerceptionConfig:
    """Where the planner's obstacle list comes from, and how it is estimated.

    ``source``: ``ground_truth`` (the true list, default, fastest), ``noisy_ground_truth`` (true
    centres + Gaussian noise + dropout, through the same Kalman filter as the camera; no rendering),
    ``camera`` (rendered images, ArUco detection, Kalman filter).
    """

    source: str = "ground_truth"
    #: Camera frame rate and estimator update rate [Hz] (RealSense D435 colour: 30 Hz).
    rate_hz: float = 30.0

    # --- camera (calibrated: the estimator knows this pose and these intrinsics exactly) ---
    #: Camera position in world [m]. Default: in front of the workspace on the y = 0 plane, between
    #: the arms, looking back along -x at the region the obstacles move through.
    camera_position: list[float] = dataclasses.field(default_factory=lambda: [2.3, 0.0, 0.65])
    #: Point the optical axis passes through [m] (world +z is "up" in the image).
    camera_target: list[float] = dataclasses.field(default_factory=lambda: [0.2, 0.0, 0.55])
    image_width: int = 640
    image_height: int = 480
    #: Horizontal field of view [deg] (D435 colour: 69°).
    fov_x_deg: float = 69.0

    #: Several cameras (source = camera), each with its own pose, intrinsics and rate; their
    #: detections are fused per obstacle (perception/fusion.py). Empty (default): the one camera
    #: given by the fields above. Markers face the first camera (unless marker_facing is set).
    cameras: list[CameraConfig] = dataclasses.field(default_factory=list)

    # --- markers ---
    #: Side of the black marker square [m] (the plate adds the white quiet zone).
    marker_size: float = 0.16
    marker_dictionary: str = "DICT_4X4_50"
    #: White border around the marker on the plate, in marker cells.
    marker_quiet_zone_cells: int = 1
    #: Outward normal of every marker plate (world, unit not required). Empty: each marker faces
    #: the camera from its obstacle's initial centre.
    marker_facing: list[float] = dataclasses.field(default_factory=list)
    #: How many markers each obstacle carries: ``first_camera`` (default) one, facing the first
    #: camera (or ``marker_facing``); ``each_camera`` one per camera of ``cameras``, each facing its
    #: camera from the obstacle's scenario centre, with its own id (docs/perception.md, "Markers on
    #: several faces"). A face whose normal is closer to an earlier face's than its plate allows
    #: (the plates would cut each other) is left out, the earlier marker serving both cameras, and
    #: so is a face whose marker lies inside another obstacle (at the scenario centres).
    marker_faces: str = "first_camera"
    #: In-plane turn of each marker about its normal [deg] (edges off the pixel grid → sub-pixel
    #: corners; the renderer does no anti-aliasing).
    marker_roll_deg: float = 20.0
    #: Corner refinement of the ArUco detector: none | subpix | contour | apriltag.
    corner_refinement: str = "apriltag"
    #: ArUco detector parameter (OpenCV default 0.125 can lose the marker to the plate outline).
    min_marker_distance_rate: float = 0.05
    #: Use the rotation estimated by solvePnP to map marker → centre. False (default): obstacles
    #: only translate, so the marker's world orientation is known and only its position is
    #: estimated (from the 4 corners, least squares), which avoids IPPE's pose ambiguity.
    use_marker_rotation: bool = False
    #: A detection whose corners are farther than this [px] from the best fit of the known square
    #: is dropped (a partly occluded marker: its corners slide along the occluder).
    max_corner_residual_px: float = 0.4
    #: Assumed std of a detected corner [px]; sets the measurement covariance (depth error grows
    #: with the square of the distance, lateral error linearly).
    corner_noise_px: float = 0.2

    # --- tracking filter (constant velocity, one per obstacle) ---
    #: Std of the white-noise acceleration driving the constant-velocity model [m/s²·√s]. It sets
    #: how fast an unseen obstacle's uncertainty (and so its stale inflation) grows: after T s the
    #: position std is about process_noise_accel·√(T³/3). 0.002 matches the constant-velocity
    #: obstacles (and the planner's constant-velocity rollouts); 0.02 grew a 4 s occlusion in
    #: dual_arm_dyn_3 to 2σ ≈ 10 cm against an actual prediction error of 6 mm, which closed the
    #: gap the arm passes through. A real change of motion is caught by reinit_after_rejections.
    process_noise_accel: float = 0.002
    #: Velocity std at initialisation [m/s].
    initial_velocity_std: float = 0.3
    #: An obstacle not seen for this long is reported with valid = 0 [s].
    stale_after_s: float = 1.0
    #: What the planner gets for a stale obstacle: 'inflate' (default) keeps it at its predicted
    #: position with its radii grown by stale_inflation_sigma x its position std (capped at
    #: stale_max_inflation_m); 'drop' reports it as unknown (valid = 0). Dropping an obstacle that is
    #: only occluded lets the planner drive into it (measured on dual_arm_dyn_3).
    stale_policy: str = "inflate"
    stale_inflation_sigma: float = 2.0
    stale_max_inflation_m: float = 0.1
    #: Innovation gate (Mahalanobis distance); measurements farther out are rejected. 0: no gate.
    gate_sigma: float = 6.0
    #: This many gate rejections in a row re-initialise the track at the measurement with the
    #: velocity uncertainty reset to initial_velocity_std (the obstacle changed its motion; single
    #: outliers are still rejected). 0: never.
    reinit_after_rejections: int = 3

    # --- noisy ground truth (source = noisy_ground_truth) ---
    #: Std of the Gaussian noise added to each true centre coordinate [m].
    noise_std: float = 0.003
    #: Probability that an obstacle's measurement is dropped in a frame.
    dropout: float = 0.0
    seed: int = 0

    def camera_configs(self) -> list["PerceptionConfig"]:
        """One single-camera PerceptionConfig per camera (this one itself when ``cameras`` is
        empty): the camera fields taken from each ``cameras`` entry, everything else shared."""
        if not self.cameras:
            return [self]
        return [dataclasses.replace(self, cameras=[], camera_position=list(c.camera_position),
                                    camera_target=list(c.camera_target), image_width=c.image_width,
                                    image_height=c.image_height, fov_x_deg=c.fov_x_deg, rate_hz=c.rate_hz)
                for c in self.cameras]

    def validate(self, prefix: str = "perception") -> None:
        """Raise ScenarioError naming the first bad field."""
        if self.cameras:
            if len(self.cameras) > MAX_CAMERAS:
                raise ScenarioError(f"{prefix}.cameras", f"at most {MAX_CAMERAS} cameras, got {len(self.cameras)}")
            for k, cam in enumerate(self.camera_configs()):
                cam.validate(f"{prefix}.cameras[{k}]")
        from .markers import DICTIONARIES

        def bad(field, problem):
            raise ScenarioError(f"{prefix}.{field}", problem)

        if self.source not in SOURCES:
            bad("source", f"unknown source {self.source!r}; choose one of {', '.join(SOURCES)}")
        for name in ("rate_hz", "fov_x_deg", "marker_size", "min_marker_distance_rate",
                     "marker_roll_deg", "corner_noise_px", "max_corner_residual_px", "process_noise_accel", "initial_velocity_std",
                     "stale_after_s", "gate_sigma", "noise_std", "dropout"):
            if not _finite(getattr(self, name)):
                bad(name, f"must be a finite number, got {getattr(self, name)!r}")
        if not self.rate_hz > 0:
            bad("rate_hz", f"must be > 0, got {self.rate_hz}")
        if not 1.0 <= self.fov_x_deg <= 170.0:
            bad("fov_x_deg", f"must be in [1, 170] degrees, got {self.fov_x_deg}")
        for name in ("image_width", "image_height"):
            v = getattr(self, name)
            if not isinstance(v, int) or not 16 <= v <= 4096:
                bad(name, f"must be an integer in [16, 4096], got {v!r}")
        for name in ("camera_position", "camera_target"):
            v = getattr(self, name)
            if len(v) != 3 or not all(_finite(x) for x in v):
                bad(name, f"must be 3 finite numbers [m], got {v!r}")
        d = [b - a for a, b in zip(self.camera_position, self.camera_target)]
        n = math.sqrt(sum(x * x for x in d))
        if n < 1e-6:
            bad("camera_target", "coincides with camera_position")
        if abs(d[2]) / n > 0.999:
            bad("camera_target", "camera looks straight up or down; world +z cannot be image 'up'")
        if not self.marker_size > 0:
            bad("marker_size", f"must be > 0, got {self.marker_size}")
        if self.marker_dictionary not in DICTIONARIES:
            bad("marker_dictionary",
                f"unknown ArUco dictionary {self.marker_dictionary!r}; choose one of "
                f"{', '.join(sorted(DICTIONARIES))}")
        if not isinstance(self.marker_quiet_zone_cells, int) or not 0 <= self.marker_quiet_zone_cells <= 10:
            bad("marker_quiet_zone_cells", f"must be an integer in [0, 10], got {self.marker_quiet_zone_cells!r}")
        if self.marker_facing:
            if len(self.marker_facing) != 3 or not all(_finite(x) for x in self.marker_facing):
                bad("marker_facing", f"must be empty or 3 finite numbers, got {self.marker_facing!r}")
            if math.sqrt(sum(x * x for x in self.marker_facing)) < 1e-9:
                bad("marker_facing", "must not be the zero vector")
        if self.marker_faces not in MARKER_FACES:
            bad("marker_faces", f"unknown choice {self.marker_faces!r}; choose one of {', '.join(MARKER_FACES)}")
        from .aruco import CORNER_REFINEMENTS

        if self.corner_refinement not in CORNER_REFINEMENTS:
            bad("corner_refinement", f"unknown method {self.corner_refinement!r}; choose one of "
                f"{', '.join(CORNER_REFINEMENTS)}")
        if not 0.0 < self.min_marker_distance_rate < 1.0:
            bad("min_marker_distance_rate", f"must be in (0, 1), got {self.min_marker_distance_rate}")
        if self.stale_policy not in ("inflate", "drop"):
            raise ScenarioError(f"{prefix}.stale_policy", f"must be inflate or drop, got '{self.stale_policy}'")
        for name in ("stale_inflation_sigma", "stale_max_inflation_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ScenarioError(f"{prefix}.{name}", f"must be a finite number >= 0, got {v!r}")
        for name in ("corner_noise_px", "max_corner_residual_px", "process_noise_accel", "initial_velocity_std", "stale_after_s"):
            if not getattr(self, name) > 0:
                bad(name, f"must be > 0, got {getattr(self, name)}")
        if not isinstance(self.reinit_after_rejections, int) or isinstance(self.reinit_after_rejections, bool) \
                or self.reinit_after_rejections < 0:
            bad("reinit_after_rejections", f"must be an integer >= 0 (0: never), got {self.reinit_after_rejections!r}")
        if self.gate_sigma < 0:
            bad("gate_sigma", f"must be >= 0 (0 disables the gate), got {self.gate_sigma}")
        if self.noise_std < 0:
            bad("noise_std", f"must be >= 0, got {self.noise_std}")
        if not 0.0 <= self.dropout < 1.0:
            bad("dropout", f"must be in [0, 1), got {self.dropout}")
        if not isinstance(self.seed, int) or self.seed < 0:
            bad("seed", f"must be a non-negative integer, got {self.seed!r}")
