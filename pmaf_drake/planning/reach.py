"""Reach map of the carried tray: how far from their joint limits the arms can hold it at a point.

An extension (the paper's planner knows nothing of the arms; its guidance forces, Eqs. 12-17, act on
the real agent only). For a grid of absolute (tray) positions p, both hands are moved by
p - p_0 from their start poses with the start orientation kept (the relative pose is fixed, the tray
level and at its start yaw: what the controller's tasks hold), and each arm's inverse kinematics is
solved for the posture farthest from its joint limits. The map's value at p is

    m(p) = min over both arms of (1 - max_j |q_j - q_mid,j| / q_half,j),

1 at the middle of every joint range, 0 at a limit, and negative where no posture holds the hands
there (-min(1, 10 e_p + e_r) with e_p (m) and e_r (rad) the pose errors of the nearest posture found,
so the map is continuous across the boundary of the reach). The planner
reads it along every rollout (``planner.reach_penalty`` / ``planner.w_reach``) and so prefers agents
whose path the arms can follow.

Inverse kinematics: damped least squares on the 6-D hand pose error with a joint-centring gradient
in the arm's nullspace, clamped to the joint ranges, from the start joints and fixed pseudo-random
seeds, then passes that restart every point from its grid neighbours' solutions (continuation), which
fills most holes the random seeds leave. Plain numpy, batched over points and seeds.

The grid depends only on the bases (fixed in this package) and the start joints; the map for the
shipped start joints is stored in ``reach_map_default.npz``, cut from the wider map of the route
check, ``reach_map_wide.npz`` (``python -m pmaf_drake.tools.reach_map`` regenerates both), other
start joints are computed once on the default grid (minutes) and cached under
``$XDG_CACHE_HOME/pmaf_drake`` (default ``~/.cache/pmaf_drake``).
"""
from __future__ import annotations

import hashlib
import os
import pathlib
import sys
from dataclasses import dataclass

import numpy as np

from pmaf_drake.robot import Q_MAX, Q_MIN
from pmaf_drake.panda_kinematics import LEFT_BASE, RIGHT_BASE, panda_kinematics

__all__ = ["ReachMap", "hand_targets", "best_postures", "compute_reach_map", "reach_map_for",
           "joint_margin", "continue_ik", "sub_map", "DEFAULT_GRID", "WIDE_GRID"]

Q_MID = 0.5 * (Q_MIN + Q_MAX)
Q_HALF = 0.5 * (Q_MAX - Q_MIN)
# x (from, to, step), y, z of the planner's map: x and y the generated scenes' workspace limits, z
# from the table up to their upper limit. Beyond it the map reads its nearest edge point; at the
# sides (|y| > 0.3) that overstates the reach at the start yaw, which stands in for the few degrees
# the arms turn the tray there (docs/experiments.md, "The stuck trays"). Below
# the workspace floor (z < 0.2) the map holds the arms' own reach.
DEFAULT_GRID = ((-1.0, 1.0, 0.05), (-0.3, 0.3, 0.1), (0.0, 1.1, 0.05))
# The route check's grid (tools/feasibility.py); the planner's map is cut from it. Beyond the
# planner's grid in y and at the top the arms hold the tray nowhere at |y| >= 0.4 or z >= 1.15
# (start yaw).
WIDE_GRID = ((-1.1, 1.1, 0.05), (-0.5, 0.5, 0.1), (0.0, 1.3, 0.05))
DEFAULT_MAP_FILE = pathlib.Path(__file__).with_name("reach_map_default.npz")
WIDE_MAP_FILE = pathlib.Path(__file__).with_name("reach_map_wide.npz")
_POSE_TOL = (1e-3, 1e-2)   # position (m) and rotation (rad) error for a posture to count


def joint_margin(q) -> np.ndarray:
    """1 - max_j |normalised offset| of joint vectors q (..., 7): 1 mid-range, 0 at a limit."""
    return 1.0 - np.max(np.abs((np.asarray(q) - Q_MID) / Q_HALF), axis=-1)


def _rot_err(R, Rd):
    E = Rd @ np.swapaxes(R, -1, -2)
    return 0.5 * np.stack([E[..., 2, 1] - E[..., 1, 2], E[..., 0, 2] - E[..., 2, 0], E[..., 1, 0] - E[..., 0, 1]], -1)


def _ik(base, q0, p_t, R_t, iters: int, centring: float = 0.5, damping: float = 1e-2, step: float = 0.2):
    """Batched DLS IK (..., 7) -> (q, position error, rotation error)."""
    q = np.array(q0, dtype=float)
    eye7 = np.eye(7)
    lam2 = damping ** 2 * np.eye(6)
    for _ in range(iters):
        k = panda_kinematics(q, base)
        e = np.concatenate([_rot_err(k.R, R_t), p_t - k.p], -1)
        J = k.J_geo
        Jt = np.swapaxes(J, -1, -2)
        Jp = Jt @ np.linalg.inv(J @ Jt + lam2)
        n = (q - Q_MID) / Q_HALF
        grad = -(n ** 3) / Q_HALF                    # pulls hardest on the joint nearest its limit
        dq = (Jp @ e[..., None])[..., 0] + centring * ((eye7 - Jp @ J) @ grad[..., None])[..., 0]
        q = np.clip(q + np.clip(dq, -step, step), Q_MIN + 1e-4, Q_MAX - 1e-4)
    k = panda_kinematics(q, base)
    return q, np.linalg.norm(p_t - k.p, axis=-1), np.linalg.norm(_rot_err(k.R, R_t), axis=-1)


def continue_ik(base, q_seed, p_t, R_t, iters: int = 25):
    """Inverse kinematics from given seeds (N, 7) to hand poses p_t (N, 3), R_t (3, 3) or (N, 3, 3):
    the map's damped least squares with joint centring, for continuation from a neighbouring posture.
    Returns (q (N, 7), position error (N,), rotation error (N,))."""
    q_seed = np.asarray(q_seed, float)
    return _ik(base, q_seed, np.asarray(p_t, float), np.broadcast_to(R_t, q_seed.shape[:-1] + (3, 3)), iters)


def score(q, pos_err, rot_err):
    """The map's value of a posture: its joint margin where it holds the hands (errors within 1 mm
    and 0.01 rad), else -min(1, 10 pos_err + rot_err) (how far the nearest posture falls short), so
    the map stays continuous across the boundary of the reach."""
    ok = (pos_err < _POSE_TOL[0]) & (rot_err < _POSE_TOL[1])
    return np.where(ok, joint_margin(q), -np.minimum(1.0, 10.0 * pos_err + rot_err))


def hand_targets(q_left, q_right, points):
    """Start hand poses and their targets at absolute positions ``points`` (N, 3): each hand moved by
    p - p_0 (p_0 the start midpoint of the hands) with its start orientation."""
    kl = panda_kinematics(np.asarray(q_left, float), LEFT_BASE)
    kr = panda_kinematics(np.asarray(q_right, float), RIGHT_BASE)
    p0 = 0.5 * (kl.p + kr.p)
    P = np.asarray(points, float).reshape(-1, 3)
    return p0, [(LEFT_BASE, kl.p + (P - p0), kl.R), (RIGHT_BASE, kr.p + (P - p0), kr.R)]


def _solve(base, p_t, R_t, seeds, iters):
    """seeds (N, S, 7) -> per point the best (score, q) over the seeds (:func:`score`)."""
    N, S = seeds.shape[:2]
    q, ep, er = _ik(base, seeds, np.repeat(p_t[:, None], S, 1), np.broadcast_to(R_t, (N, S, 3, 3)), iters)
    m = score(q, ep, er)
    b = np.argmax(m, axis=1)
    return m[np.arange(N), b], q[np.arange(N), b]


def best_postures(q_left, q_right, points, n_random: int = 5, iters: int = 150, seed: int = 0):
    """Per point and arm the posture farthest from the joint limits that holds the hands there.

    Returns (margin (N, 2), q (N, 2, 7)). Seeds: the start joints and ``n_random`` fixed pseudo-random
    postures (the same for every point, so a point's result does not depend on the batch)."""
    p0, arms = hand_targets(q_left, q_right, points)
    N = len(arms[0][1])
    rng = np.random.default_rng(seed)
    rnd = Q_MID + Q_HALF * rng.uniform(-0.7, 0.7, (n_random, 7))
    margins, qs = np.empty((N, 2)), np.empty((N, 2, 7))
    for i, (base, p_t, R_t) in enumerate(arms):
        q_start = np.asarray(q_left if i == 0 else q_right, float)
        seeds = np.broadcast_to(np.vstack([q_start[None], rnd])[None], (N, n_random + 1, 7)).copy()
        margins[:, i], qs[:, i] = _solve(base, p_t, R_t, seeds, iters)
    return margins, qs


@dataclass(frozen=True)
class ReachMap:
    """Margins on a regular grid; :meth:`margin` interpolates trilinearly (clamped at the edges)."""
    origin: np.ndarray      # (3,) grid point [0, 0, 0]
    spacing: np.ndarray     # (3,)
    values: np.ndarray      # (nx, ny, nz) min over the arms of the joint margin
    key: str = ""
    postures: np.ndarray | None = None   # (nx, ny, nz, 2, 7) the postures found (left, right)

    def __post_init__(self):
        v = np.asarray(self.values, float)
        if v.ndim != 3 or min(v.shape) < 2 or not np.all(np.isfinite(v)):
            raise ValueError(f"reach map values must be a finite (nx, ny, nz) grid with every n >= 2, "
                             f"got shape {v.shape}")
        if np.any(np.asarray(self.spacing) <= 0):
            raise ValueError(f"reach map spacing must be positive, got {self.spacing}")

    def margin(self, points) -> np.ndarray:
        """Interpolated margin at points (..., 3)."""
        return interpolate(np.asarray(points, float), self.origin, self.spacing, self.values)

    def grid_points(self) -> np.ndarray:
        """(nx, ny, nz, 3) positions of the grid points."""
        axes = [self.origin[i] + self.spacing[i] * np.arange(self.values.shape[i]) for i in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), -1)

    def arrays(self):
        """(origin, spacing, values) as contiguous float arrays, for the compiled cost."""
        return (np.ascontiguousarray(self.origin, float), np.ascontiguousarray(self.spacing, float),
                np.ascontiguousarray(self.values, float))


def interpolate(points, origin, spacing, values):
    shape = np.asarray(values.shape)
    u = np.clip((points - origin) / spacing, 0.0, shape - 1)
    i0 = np.minimum(np.floor(u).astype(int), shape - 2)
    f = u - i0
    out = np.zeros(points.shape[:-1])
    for dx in (0, 1):
        wx = f[..., 0] if dx else 1.0 - f[..., 0]
        for dy in (0, 1):
            wy = f[..., 1] if dy else 1.0 - f[..., 1]
            for dz in (0, 1):
                wz = f[..., 2] if dz else 1.0 - f[..., 2]
                out = out + wx * wy * wz * values[i0[..., 0] + dx, i0[..., 1] + dy, i0[..., 2] + dz]
    return out


def _axes(grid):
    return [np.round(np.arange(a, b + 0.5 * s, s), 10) for a, b, s in grid]


def compute_reach_map(q_left, q_right, grid=DEFAULT_GRID, n_random: int = 5, iters: int = 150,
                      passes: int = 2, pass_iters: int = 60, progress=None) -> ReachMap:
    """The map on ``grid`` ((from, to, step) per axis): random seeds, then ``passes`` continuation
    passes seeding every point with its six neighbours' postures (kept where they do better)."""
    xs, ys, zs = _axes(grid)
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    shape = X.shape
    P = np.stack([X, Y, Z], -1).reshape(-1, 3)
    m = np.empty((len(P), 2))
    q = np.empty((len(P), 2, 7))
    chunk = 256
    for s in range(0, len(P), chunk):
        m[s:s + chunk], q[s:s + chunk] = best_postures(q_left, q_right, P[s:s + chunk], n_random, iters)
        if progress:
            progress(f"reach map: {min(s + chunk, len(P))}/{len(P)} points")
    _, arms = hand_targets(q_left, q_right, P)
    idx = np.arange(len(P)).reshape(shape)
    nbrs = []                                                        # the six grid neighbours (N, 6)
    for axis in range(3):
        for d in (-1, 1):
            nb = np.roll(idx, d, axis=axis)
            edge = [slice(None)] * 3
            edge[axis] = 0 if d == 1 else -1
            nb[tuple(edge)] = idx[tuple(edge)]                       # no wrap-around at the edges
            nbrs.append(nb.reshape(-1))
    nbrs = np.stack(nbrs, 1)
    for it in range(passes):
        for i, (base, p_t, R_t) in enumerate(arms):
            seeds = q[nbrs, i]                                       # (N, 6, 7)
            for s in range(0, len(P), chunk):
                sl = slice(s, s + chunk)
                mm, qq = _solve(base, p_t[sl], R_t, seeds[sl], pass_iters)
                better = mm > m[sl, i]
                m[sl, i] = np.where(better, mm, m[sl, i])
                q[sl, i] = np.where(better[:, None], qq, q[sl, i])
        if progress:
            progress(f"reach map: continuation pass {it + 1}/{passes}")
    values = m.min(axis=1).reshape(shape)
    return ReachMap(np.array([xs[0], ys[0], zs[0]]), np.array([g[2] for g in grid], float), values,
                    _key(q_left, q_right, grid), q.reshape(shape + (2, 7)))


def _key(q_left, q_right, grid) -> str:
    data = np.concatenate([np.asarray(q_left, float), np.asarray(q_right, float), np.ravel(grid)])
    return hashlib.sha1(np.round(data, 6).tobytes()).hexdigest()[:16]


def save_reach_map(path, rmap: ReachMap):
    np.savez_compressed(path, origin=rmap.origin, spacing=rmap.spacing, values=rmap.values, key=rmap.key,
                        postures=rmap.postures)


def _load(path) -> ReachMap:
    with np.load(path) as f:
        return ReachMap(f["origin"], f["spacing"], f["values"], str(f["key"]), f["postures"])


def _cache_dir() -> pathlib.Path:
    return pathlib.Path(os.environ.get("XDG_CACHE_HOME", pathlib.Path.home() / ".cache")) / "pmaf_drake"


def reach_map_for(q_left, q_right, grid=DEFAULT_GRID, progress=None, compute: bool = True):
    """The reach map for these start joints: the shipped one, a cached one, or (``compute``) computed
    and cached; None if there is none and ``compute`` is false."""
    key = _key(q_left, q_right, grid)
    for path in (DEFAULT_MAP_FILE, WIDE_MAP_FILE, _cache_dir() / f"reach_{key}.npz"):
        if path.exists():
            rmap = _load(path)
            if rmap.key == key:
                return rmap
    if not compute:
        return None
    print(f"pmaf_drake: computing the reach map for start joints {np.round(q_left, 4).tolist()} / "
          f"{np.round(q_right, 4).tolist()} (once, a few minutes; cached in {_cache_dir()})", file=sys.stderr)
    rmap = compute_reach_map(q_left, q_right, grid, progress=progress)
    try:
        _cache_dir().mkdir(parents=True, exist_ok=True)
        save_reach_map(_cache_dir() / f"reach_{key}.npz", rmap)
    except OSError as exc:  # pragma: no cover - read-only home
        print(f"pmaf_drake: could not cache the reach map: {exc}", file=sys.stderr)
    return rmap


def sub_map(rmap: ReachMap, grid, q_left, q_right) -> ReachMap:
    """The part of ``rmap`` on ``grid`` (whose points must be points of rmap's grid), keyed for it."""
    axes = _axes(grid)
    lo = [int(round((axes[d][0] - rmap.origin[d]) / rmap.spacing[d])) for d in range(3)]
    ok = all(abs(grid[d][2] - rmap.spacing[d]) < 1e-12 and lo[d] >= 0 and lo[d] + len(axes[d]) <= rmap.values.shape[d]
             and abs(rmap.origin[d] + lo[d] * rmap.spacing[d] - axes[d][0]) < 1e-9 for d in range(3))
    if not ok:
        raise ValueError(f"grid {grid} is not part of the map's grid (origin {rmap.origin}, spacing {rmap.spacing})")
    sl = tuple(slice(lo[d], lo[d] + len(axes[d])) for d in range(3))
    return ReachMap(np.array([a[0] for a in axes]), rmap.spacing.copy(), rmap.values[sl].copy(),
                    _key(q_left, q_right, grid), None if rmap.postures is None else rmap.postures[sl].copy())
