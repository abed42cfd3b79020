"""Fusing the obstacle measurements of several calibrated cameras (docs/perception.md, "Several
cameras"), plain numpy.

Each camera's :class:`~pmaf_drake.perception.aruco.ObstacleMeasurer` gives, per obstacle, a centre
and a covariance that already grows with range (lateral σ ∝ Z, depth σ ∝ Z²). A marker seen
obliquely is foreshortened: its apparent size, which sets the depth, shrinks with the cosine of the
angle between its normal and the line of sight, and its corners crowd together. So each
camera's covariance is scaled by 1 / cos²θ (θ capped at ``MAX_VIEW_ANGLE_DEG``). The measurements
of one instant are then fused per obstacle in information form,

    R = (Σ_k R_k⁻¹)⁻¹,    z = R Σ_k R_k⁻¹ z_k,

which is exactly what sequential Kalman updates with the independent measurements z_k would give,
so one constant-velocity track per obstacle takes one update per instant whatever the number of
cameras. An obstacle hidden from one camera (occluded, out of view, its marker rejected) is
measured by the others alone.
"""
from __future__ import annotations

import math

import numpy as np

#: Beyond this angle between marker normal and line of sight the scale stops growing (the
#: detector rejects such markers anyway).
MAX_VIEW_ANGLE_DEG = 75.0


def view_angle_scale(camera_position, marker_position, marker_normal) -> float:
    """1 / cos²θ, θ the angle between the marker's normal and the line from it to the camera."""
    ray = np.asarray(camera_position, float) - np.asarray(marker_position, float)
    n = np.asarray(marker_normal, float)
    cos = abs(float(ray @ n)) / (np.linalg.norm(ray) * np.linalg.norm(n))
    cos = max(cos, math.cos(math.radians(MAX_VIEW_ANGLE_DEG)))
    return 1.0 / (cos * cos)


def fuse_measurements(seen: np.ndarray, centers: np.ndarray, covariances: np.ndarray):
    """Fuse per obstacle the measurements of K cameras.

    ``seen`` (K, n) bool, ``centers`` (K, n, 3), ``covariances`` (K, n, 3, 3). Returns ``(seen (n,),
    z (n, 3), R (n, 3, 3))``; where no camera saw an obstacle, z = 0 and R = I (unused)."""
    seen = np.asarray(seen, bool)
    K, n = seen.shape
    z = np.zeros((n, 3))
    R = np.tile(np.eye(3), (n, 1, 1))
    any_seen = seen.any(axis=0)
    for i in np.flatnonzero(any_seen):
        info = np.zeros((3, 3))
        vec = np.zeros(3)
        for k in np.flatnonzero(seen[:, i]):
            W = np.linalg.inv(covariances[k, i])
            info += W
            vec += W @ centers[k, i]
        R[i] = np.linalg.inv(info)
        R[i] = 0.5 * (R[i] + R[i].T)
        z[i] = R[i] @ vec
    return any_seen, z, R
