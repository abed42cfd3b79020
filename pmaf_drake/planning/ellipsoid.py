"""Closest point on an axis-aligned ellipsoid surface, vectorised (spheres are the special case).

For a point p and an ellipsoid with centre c and semi-axes a (along world x, y, z), let y = p - c.
The closest surface point is x_k = a_k^2 y_k / (a_k^2 + t) with the Lagrange multiplier t the root of

    F(t) = sum_k (a_k y_k / (a_k^2 + t))^2 = 1,    t > -min_k a_k^2,

(t > 0 outside, t < 0 inside). We run Newton on G(t) = F(t)^(-1/2) - 1, which is increasing and
concave (a power mean with exponent -2 of the affine terms a_k^2 + t), so Newton started from the
lower bound t0 = max_k (a_k |y_k| - a_k^2) (and t0 >= 0 outside) converges monotonically from the
left, and G is almost linear near the poles t = -a_k^2 that make Newton on F slow for inside points.
A point exactly on a symmetry plane of the smallest axis is nudged by 1e-9 of that axis.
"""
from __future__ import annotations

import numpy as np

_NEWTON_ITERS = 40
_TOL = 1e-13


def closest_point(points, centers, radii):
    """Closest surface points of ellipsoids, with broadcasting over leading dimensions.

    Args:
      points, centers, radii: arrays broadcastable to (..., 3); radii are the semi-axes (> 0).
    Returns:
      (x, signed_distance, normal): x (..., 3) the closest surface point; signed_distance (...) the
      distance |x - p|, negative when p is inside; normal (..., 3) the unit outward surface normal at x.
    """
    p = np.asarray(points, dtype=float)
    c = np.asarray(centers, dtype=float)
    a = np.asarray(radii, dtype=float)
    shape = np.broadcast_shapes(p.shape, c.shape, a.shape)
    y = np.broadcast_to(p - c, shape).copy()
    a = np.broadcast_to(a, shape)
    a2 = a * a
    kmin = np.argmin(a, axis=-1)[..., None]
    amin = np.take_along_axis(a, kmin, axis=-1)
    ymin = np.take_along_axis(y, kmin, axis=-1)
    tiny = 1e-9 * amin
    nudge = np.abs(ymin) < tiny
    if np.any(nudge):
        np.put_along_axis(y, kmin, np.where(nudge, tiny, ymin), axis=-1)
    ay = np.abs(a * y)
    outside = np.sum((y / a) ** 2, axis=-1) >= 1.0
    t = np.max(ay - a2, axis=-1)
    t = np.where(outside, np.maximum(t, 0.0), t)
    w = ay * ay  # (a_k y_k)^2
    for _ in range(_NEWTON_ITERS):
        u = a2 + t[..., None]
        inv = 1.0 / u
        f = np.sum(w * inv * inv, axis=-1)
        fp = np.sum(w * inv * inv * inv, axis=-1)  # = -F'/2
        g = f ** -0.5 - 1.0
        gp = f ** -1.5 * fp
        step = g / gp
        t = t - step
        if np.all(np.abs(step) <= _TOL * (1.0 + np.abs(t))):
            break
    x_local = a2 * y / (a2 + t[..., None])
    x = x_local + np.broadcast_to(c, shape)
    diff = x_local - y
    dist = np.sqrt(np.sum(diff * diff, axis=-1))
    signed = np.where(outside, dist, -dist)
    n = x_local / a2
    n = n / np.sqrt(np.sum(n * n, axis=-1))[..., None]
    return x, signed, n


def sphere_closest_point(points, centers, radius):
    """Closed form for spheres (radius broadcastable to (...)); same outputs as :func:`closest_point`."""
    p = np.asarray(points, dtype=float)
    c = np.asarray(centers, dtype=float)
    rel = p - c
    dc = np.sqrt(np.sum(rel * rel, axis=-1))
    safe = np.where(dc > 0.0, dc, 1.0)
    n = np.where((dc > 0.0)[..., None], rel / safe[..., None], np.array([0.0, 0.0, 1.0]))
    r = np.asarray(radius, dtype=float)
    x = c + n * r[..., None] if r.ndim else c + n * r
    return x, dc - r, n


def is_sphere(radii, rtol: float = 1e-12) -> np.ndarray:
    """True for each obstacle (rows of radii) whose three semi-axes are equal."""
    r = np.asarray(radii, dtype=float).reshape(-1, 3)
    return np.all(np.abs(r - r[:, :1]) <= rtol * r[:, :1], axis=1)
