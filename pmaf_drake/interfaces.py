"""Shared port layouts (see docs/architecture.md)."""
from __future__ import annotations

import numpy as np

OBSTACLE_STRIDE = 10
CENTER = slice(0, 3)
RADII = slice(3, 6)
VELOCITY = slice(6, 9)
VALID = 9

PARKED = np.array([0.0, 0.0, -100.0])
"""Where an obstacle that has not appeared yet is kept (far below the floor), with ``valid = 0``."""


def pack_obstacles(centers, radii, velocities, valid=None) -> np.ndarray:
    """Pack (n, 3) arrays into the flat obstacle-list vector of length 10 n."""
    centers = np.asarray(centers, dtype=float).reshape(-1, 3)
    n = centers.shape[0]
    radii = np.asarray(radii, dtype=float).reshape(n, 3)
    velocities = np.asarray(velocities, dtype=float).reshape(n, 3)
    valid = np.ones(n) if valid is None else np.asarray(valid, dtype=float).reshape(n)
    out = np.empty((n, OBSTACLE_STRIDE))
    out[:, CENTER] = centers
    out[:, RADII] = radii
    out[:, VELOCITY] = velocities
    out[:, VALID] = valid
    return out.reshape(-1)


def unpack_obstacles(vector):
    """Inverse of :func:`pack_obstacles`: returns (centers, radii, velocities, valid) arrays."""
    v = np.asarray(vector, dtype=float)
    if v.size % OBSTACLE_STRIDE:
        raise ValueError(f"obstacle vector length {v.size} is not a multiple of {OBSTACLE_STRIDE}")
    m = v.reshape(-1, OBSTACLE_STRIDE)
    return m[:, CENTER], m[:, RADII], m[:, VELOCITY], m[:, VALID] > 0.5


def obstacle_arrays(obstacles):
    """(centers, radii, velocities, start_times) arrays from a list of ObstacleConfig."""
    n = len(obstacles)
    c = np.array([o.center for o in obstacles], dtype=float).reshape(n, 3)
    r = np.array([o.radii for o in obstacles], dtype=float).reshape(n, 3)
    v = np.array([o.velocity for o in obstacles], dtype=float).reshape(n, 3)
    t0 = np.array([o.start_time for o in obstacles], dtype=float).reshape(n)
    return c, r, v, t0


def true_obstacles_at(t: float, centers, radii, velocities, start_times) -> np.ndarray:
    """The flat obstacle list (docs/architecture.md layout) at time t."""
    n = centers.shape[0]
    out = np.empty((n, OBSTACLE_STRIDE))
    active = start_times <= t
    out[:, 0:3] = np.where(active[:, None], centers + velocities * t, PARKED)
    out[:, 3:6] = radii
    out[:, 6:9] = np.where(active[:, None], velocities, 0.0)
    out[:, 9] = active
    return out.reshape(-1)
