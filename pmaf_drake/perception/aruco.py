"""ArUco detection, marker pose, and obstacle-centre measurement (numpy + OpenCV, no Drake).

Pipeline for one image: :class:`MarkerDetector` finds the markers (largest detection per id),
:func:`marker_pose_ippe` (general pose, ``SOLVEPNP_IPPE_SQUARE``) or
:func:`marker_position_known_rotation` (position only, the marker's orientation being known) gives
the marker in the camera frame, and :class:`ObstacleMeasurer` maps it to each obstacle's centre in
world with a covariance.
"""
from __future__ import annotations

import dataclasses
import logging

import cv2
import numpy as np

from .fusion import fuse_measurements, view_angle_scale
from .markers import MarkerPlacement, get_dictionary, marker_object_points, placements_of

log = logging.getLogger(__name__)

#: Depth-noise factor of the measurement model (see ObstacleMeasurer.measure_corners).
DEPTH_FACTOR = 0.25
#: Markers with a corner closer to the image border than BORDER_MARGIN_PX or
#: BORDER_MARGIN_SIDES marker sides (whichever is larger; the quiet zone must be in the image for the
#: corner refinement) are not used.
BORDER_MARGIN_PX = 4.0
BORDER_MARGIN_SIDES = 0.3


CORNER_REFINEMENTS = {
    "none": cv2.aruco.CORNER_REFINE_NONE,
    "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
    "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
    "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG,
}


class MarkerDetector:
    """``cv2.aruco.ArucoDetector`` with sub-pixel corners; keeps the largest detection per id."""

    def __init__(self, dictionary: str = "DICT_4X4_50", min_marker_distance_rate: float = 0.05,
                 corner_refinement: str = "apriltag"):
        if corner_refinement not in CORNER_REFINEMENTS:
            raise ValueError(f"unknown corner_refinement {corner_refinement!r}; choose one of "
                             f"{sorted(CORNER_REFINEMENTS)}")
        params = cv2.aruco.DetectorParameters()
        params.minMarkerDistanceRate = float(min_marker_distance_rate)
        params.cornerRefinementMethod = CORNER_REFINEMENTS[corner_refinement]
        params.cornerRefinementWinSize = 4
        params.cornerRefinementMinAccuracy = 0.01
        params.cornerRefinementMaxIterations = 50
        self._detector = cv2.aruco.ArucoDetector(get_dictionary(dictionary), params)

    def detect(self, image: np.ndarray) -> dict[int, np.ndarray]:
        """Markers in ``image`` (grey (h, w) or RGB(A) (h, w, 3|4) uint8): ``{id: corners (4, 2)}``
        in ArUco corner order (top-left first, clockwise), pixel coordinates."""
        gray = to_gray(image)
        corners, ids, _ = self._detector.detectMarkers(gray)
        found: dict[int, np.ndarray] = {}
        if ids is None or len(ids) == 0:
            return found
        best: dict[int, float] = {}
        for mid, c in zip(np.asarray(ids).ravel(), corners):
            c = np.asarray(c, dtype=float).reshape(4, 2)
            size = cv2.contourArea(c.astype(np.float32))
            mid = int(mid)
            if size > best.get(mid, -1.0):
                best[mid] = size
                found[mid] = c
        return found


def to_gray(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"image must be uint8, got {image.dtype}")
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_RGBA2GRAY)
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    raise ValueError(f"image must be (h, w), (h, w, 3) or (h, w, 4), got shape {image.shape}")


def marker_pose_ippe(corners: np.ndarray, marker_size: float, K: np.ndarray):
    """Pose of a square marker from its 4 corners: ``(R_CM (3, 3), p_CM (3,))`` or None."""
    ok, rvec, tvec = cv2.solvePnP(marker_object_points(marker_size), np.asarray(corners, float),
                                  K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
    if not ok:
        return None
    R, _ = cv2.Rodrigues(rvec)
    return R, tvec.reshape(3)


def marker_position_known_rotation(corners: np.ndarray, marker_size: float, K: np.ndarray,
                                   R_CM: np.ndarray, iterations: int = 3,
                                   return_residual: bool = False):
    """Marker position p_CM when its orientation R_CM is known.

    Linear least squares on the projection equations (two per corner), then a few Gauss-Newton
    steps on the reprojection error, which is linear-fractional in p. With ``return_residual``
    also returns the largest corner reprojection error [px] of the fit: a partly occluded marker
    whose quad is no longer the known square shows up here.
    """
    obj = marker_object_points(marker_size) @ np.asarray(R_CM).T  # (4, 3) corners relative to p
    uv = np.asarray(corners, float).reshape(4, 2)
    # Normalised image coordinates.
    xn = (uv[:, 0] - K[0, 2]) / K[0, 0]
    yn = (uv[:, 1] - K[1, 2]) / K[1, 1]
    # (o + p)_x - xn (o + p)_z = 0  →  p_x - xn p_z = xn o_z - o_x
    A = np.zeros((8, 3))
    b = np.zeros(8)
    A[0::2, 0] = 1.0
    A[0::2, 2] = -xn
    b[0::2] = xn * obj[:, 2] - obj[:, 0]
    A[1::2, 1] = 1.0
    A[1::2, 2] = -yn
    b[1::2] = yn * obj[:, 2] - obj[:, 1]
    p = np.linalg.lstsq(A, b, rcond=None)[0]
    meas = np.column_stack([xn, yn]).reshape(-1)
    for _ in range(iterations):
        q = obj + p
        z = q[:, 2]
        pred = (q[:, :2] / z[:, None]).reshape(-1)
        J = np.zeros((8, 3))
        J[0::2, 0] = 1.0 / z
        J[0::2, 2] = -q[:, 0] / z**2
        J[1::2, 1] = 1.0 / z
        J[1::2, 2] = -q[:, 1] / z**2
        p = p + np.linalg.lstsq(J, meas - pred, rcond=None)[0]
    if not return_residual:
        return p
    q = obj + p
    uv_fit = q[:, :2] / q[:, 2:3] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    return p, float(np.max(np.linalg.norm(uv_fit - uv, axis=1)))


def reprojection_error(corners, marker_size: float, K: np.ndarray, R_CM, p_CM) -> float:
    """Largest distance [px] between the detected corners and the corners of the marker at pose
    (R_CM, p_CM) projected with K."""
    q = marker_object_points(marker_size) @ np.asarray(R_CM).T + np.asarray(p_CM)
    uv = q[:, :2] / q[:, 2:3] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    return float(np.max(np.linalg.norm(uv - np.asarray(corners, float).reshape(4, 2), axis=1)))


@dataclasses.dataclass
class Measurement:
    """Obstacle-centre measurements from one image (arrays over the n obstacles)."""

    seen: np.ndarray        # (n,) bool
    centers: np.ndarray     # (n, 3) world [m] (NaN where not seen)
    covariances: np.ndarray  # (n, 3, 3) world [m²]
    unknown_ids: list       # marker ids found in the image that belong to no obstacle
    distorted_ids: list = dataclasses.field(default_factory=list)  # rejected: corner residual too big


class ObstacleMeasurer:
    """Maps detected markers to obstacle centres in world coordinates.

    ``placements[i]`` is where obstacle i's marker sits: a :class:`MarkerPlacement`, a list of
    them (markers on several faces, each with its own id) or ``None`` (no marker). Every id maps
    back to its obstacle and its own offset to the centre; markers of one obstacle seen in the same
    image are fused (information form, :func:`~pmaf_drake.perception.fusion.fuse_measurements`).
    ``X_WC`` is the calibrated camera pose as a 4x4 matrix, ``K`` the 3x3 intrinsics.
    ``view_angle_weighting``: each marker's covariance scaled by 1 / cos² of its viewing angle
    (:func:`~pmaf_drake.perception.fusion.view_angle_scale`; used when measurements of several
    markers or cameras are fused).
    """

    def __init__(self, placements, X_WC: np.ndarray, K: np.ndarray, dictionary: str = "DICT_4X4_50",
                 min_marker_distance_rate: float = 0.05, use_marker_rotation: bool = False,
                 corner_noise_px: float = 0.2, corner_refinement: str = "apriltag",
                 max_corner_residual_px: float = 0.4, view_angle_weighting: bool = False):
        X_WC = np.asarray(X_WC, dtype=float)
        if X_WC.shape != (4, 4):
            raise ValueError(f"X_WC must be a 4x4 matrix, got shape {X_WC.shape}")
        self.R_WC = X_WC[:3, :3].copy()
        self.p_WC = X_WC[:3, 3].copy()
        self.K = np.asarray(K, dtype=float).reshape(3, 3)
        self.placements: list[MarkerPlacement | None] = list(placements)
        self.n = len(self.placements)
        self._index: dict[int, tuple[int, MarkerPlacement]] = {}
        for i, entry in enumerate(self.placements):
            for pl in placements_of(entry):
                if pl.marker_id in self._index:
                    raise ValueError(f"marker id {pl.marker_id} is used by obstacles "
                                     f"{self._index[pl.marker_id][0]} and {i}")
                self._index[pl.marker_id] = (i, pl)
        self.view_angle_weighting = bool(view_angle_weighting)
        self.detector = MarkerDetector(dictionary, min_marker_distance_rate, corner_refinement)
        self.use_marker_rotation = bool(use_marker_rotation)
        self.corner_noise_px = float(corner_noise_px)
        self.max_corner_residual_px = float(max_corner_residual_px)

    @classmethod
    def from_config(cls, placements, X_WC: np.ndarray, K: np.ndarray, config,
                    view_angle_weighting: bool = False) -> "ObstacleMeasurer":
        """Detector and measurement settings from a PerceptionConfig."""
        return cls(placements, X_WC, K, config.marker_dictionary, config.min_marker_distance_rate,
                   config.use_marker_rotation, config.corner_noise_px, config.corner_refinement,
                   config.max_corner_residual_px, view_angle_weighting)

    def obstacle_of(self, marker_id: int):
        """Index of the obstacle carrying marker ``marker_id`` (None: no obstacle)."""
        hit = self._index.get(int(marker_id))
        return None if hit is None else hit[0]

    def placement_of(self, marker_id: int):
        """The :class:`MarkerPlacement` of marker ``marker_id`` (None: no obstacle carries it)."""
        hit = self._index.get(int(marker_id))
        return None if hit is None else hit[1]

    def measure_corners(self, detections: dict[int, np.ndarray], image_size=None) -> Measurement:
        """Obstacle centres from already detected corners ``{id: (4, 2)}``. With ``image_size``
        (width, height), markers with a corner within ``BORDER_MARGIN_PX`` of the image border are
        dropped (cut by the border, their corners are biased)."""
        n = self.n
        seen = np.zeros(n, dtype=bool)
        centers = np.full((n, 3), np.nan)
        covs = np.tile(np.eye(3), (n, 1, 1))
        unknown = []
        distorted = []
        f = 0.5 * (self.K[0, 0] + self.K[1, 1])
        several: dict[int, list] = {}  # obstacle -> [(centre, covariance)] of each of its markers
        for mid, corners in detections.items():
            hit = self._index.get(int(mid))
            if hit is None:
                unknown.append(int(mid))
                continue
            i, pl = hit
            if image_size is not None:
                c = np.asarray(corners)
                side = np.sqrt(max(cv2.contourArea(c.astype(np.float32)), 0.0))
                margin = max(BORDER_MARGIN_PX, BORDER_MARGIN_SIDES * side)
                if (c.min() < margin or np.any(c[:, 0] > image_size[0] - 1 - margin)
                        or np.any(c[:, 1] > image_size[1] - 1 - margin)):
                    distorted.append(int(mid))
                    continue
            R_CM_known = self.R_WC.T @ pl.R_OM
            if self.use_marker_rotation:
                pose = marker_pose_ippe(corners, pl.marker_size, self.K)
                if pose is None:
                    continue
                R_CM, p_CM = pose
                residual = reprojection_error(corners, pl.marker_size, self.K, R_CM, p_CM)
            else:
                R_CM = R_CM_known
                p_CM, residual = marker_position_known_rotation(corners, pl.marker_size, self.K, R_CM,
                                                                return_residual=True)
            if not np.all(np.isfinite(p_CM)) or p_CM[2] <= 0:
                continue
            if residual > self.max_corner_residual_px:
                # Not the known square: typically partly occluded (a corner sits on the occluder's
                # silhouette) and biased by centimetres. Drop it; the filter predicts instead.
                distorted.append(int(mid))
                continue
            p_CO = p_CM + R_CM @ pl.p_MO
            center = self.R_WC @ p_CO + self.p_WC
            # Corner noise σ px → lateral σ ≈ Z σ / (2 f) (mean of 4 corners); depth from the
            # apparent size, σ ≈ k Z² σ / (f s), with k = 0.25 measured on rendered frames (the
            # refined corners' errors are strongly correlated, so the size is better than the
            # single corners). Both in camera axes, then rotated to world.
            Z = p_CM[2]
            s_lat = Z * self.corner_noise_px / (2.0 * f)
            s_dep = DEPTH_FACTOR * Z * Z * self.corner_noise_px / (f * pl.marker_size)
            if self.use_marker_rotation:
                s_lat *= 3.0  # rotation error times the marker→centre lever arm
                s_dep *= 4.0
            Rc = np.diag([s_lat**2, s_lat**2, s_dep**2])
            cov = self.R_WC @ Rc @ self.R_WC.T
            if self.view_angle_weighting:
                cov = cov * view_angle_scale(self.p_WC, center + pl.p_OM, pl.R_OM[:, 2])
            several.setdefault(i, []).append((center, cov))
        for i, found in several.items():
            seen[i] = True
            if len(found) == 1:
                centers[i], covs[i] = found[0]
                continue
            _, z, R = fuse_measurements(np.ones((len(found), 1), bool), np.array([[c] for c, _ in found]),
                                        np.array([[R] for _, R in found]))
            centers[i], covs[i] = z[0], R[0]
        return Measurement(seen, centers, covs, unknown, distorted)

    def measure(self, image: np.ndarray) -> Measurement:
        """Detect markers in ``image`` and measure the obstacle centres."""
        image = np.asarray(image)
        return self.measure_corners(self.detector.detect(image), (image.shape[1], image.shape[0]))
