"""Agent cost, paper §IV-H Eqs. (35)-(37), over whole rollouts (vectorised across agents)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class CostWeights:
    w_path_len: float
    w_goal_dist: float
    w_safe_dist: float
    w_workspace: float
    upper: np.ndarray       # (3,) p_k^+
    lower: np.ndarray       # (3,) p_k^-
    collision_penalty: float
    approach_dist: float
    variant: str            # 'paper' | 'code'
    workspace_penalty: float = 0.0


def workspace_limits(limits):
    """[x_max, x_min, y_max, y_min, z_max, z_min] -> (upper (3,), lower (3,))."""
    lim = np.asarray(limits, dtype=float)
    return lim[0::2].copy(), lim[1::2].copy()


def agent_costs(paths, lengths, clear_min, collided, goal, w: CostWeights):
    """Costs (A,) and their terms.

    paths (K+1, A, 3) (rows past an agent's length repeat its last point, so they add no length),
    lengths (A,), clear_min (A,) smallest clearance along the rollout (capped at r_d), collided (A,).
    c_pl = w_pl sum |p(i) - p(i-1)|; c_gd = w_gd |p_g - p_last|; c_od = w_od / d_min;
    c_ws = w_ws sum_i sum_k (excess over the limits)^2 ('code': (w_ws excess)^2, goal term only beyond
    approach_dist); plus collision_penalty for a rollout that touched an obstacle and workspace_penalty
    for one that left the workspace.
    """
    pl, sq_sum, outside = path_terms(paths, lengths, w.upper, w.lower)
    c_pl = w.w_path_len * pl
    last = paths[-1]
    gd = np.linalg.norm(goal - last, axis=1)
    if w.variant == "code":
        c_gd = np.where(gd > w.approach_dist, w.w_goal_dist * gd, 0.0)
    else:
        c_gd = w.w_goal_dist * gd
    c_od = w.w_safe_dist / np.maximum(clear_min, 1e-5)
    if w.variant == "code":
        c_ws = (w.w_workspace ** 2) * sq_sum
    else:
        c_ws = w.w_workspace * sq_sum
    c_col = np.where(collided, w.collision_penalty, 0.0)
    c_ws = c_ws + np.where(outside, w.workspace_penalty, 0.0)
    total = c_pl + c_gd + c_od + c_ws + c_col
    return total, dict(path_length=c_pl, goal_dist=c_gd, safe_dist=c_od, workspace=c_ws, collision=c_col,
                       left_workspace=outside)


def path_terms_numpy(paths, lengths, upper, lower):
    """Per agent: path length, sum over its points 0..length of the squared workspace excess, and
    whether any point is outside (rows past an agent's length repeat its last point)."""
    seg = np.diff(paths, axis=0)
    pl = np.sqrt(np.einsum("kai,kai->ka", seg, seg)).sum(axis=0)
    excess = np.maximum(paths - upper, 0.0) + np.maximum(lower - paths, 0.0)   # (K+1, A, 3)
    mask = (np.arange(paths.shape[0])[:, None] <= lengths[None, :])
    sq = np.einsum("kai,kai->ka", excess, excess) * mask
    return pl, sq.sum(axis=0), (sq > 0.0).any(axis=0)


def _path_terms_loops(paths, lengths, upper, lower, pl, sq_sum, outside):
    A = paths.shape[1]
    for a in range(A):
        n = lengths[a]
        acc_l = 0.0
        acc_s = 0.0
        out = False
        for k in range(n + 1):
            e2 = 0.0
            for i in range(3):
                x = paths[k, a, i]
                e = max(x - upper[i], 0.0) + max(lower[i] - x, 0.0)
                e2 += e * e
            acc_s += e2
            if e2 > 0.0:
                out = True
            if k > 0:
                dx = paths[k, a, 0] - paths[k - 1, a, 0]
                dy = paths[k, a, 1] - paths[k - 1, a, 1]
                dz = paths[k, a, 2] - paths[k - 1, a, 2]
                acc_l += np.sqrt(dx * dx + dy * dy + dz * dz)
        pl[a] = acc_l
        sq_sum[a] = acc_s
        outside[a] = out


try:  # pragma: no cover - depends on the environment
    import numba

    _path_terms_kernel = numba.njit(cache=True)(_path_terms_loops)
except ImportError:  # pragma: no cover
    _path_terms_kernel = None


def path_terms(paths, lengths, upper, lower):
    """:func:`path_terms_numpy` compiled when numba is installed (the cost of every cycle's rollouts)."""
    if _path_terms_kernel is None:
        return path_terms_numpy(paths, lengths, upper, lower)
    A = paths.shape[1]
    pl, sq, out = np.empty(A), np.empty(A), np.empty(A, dtype=np.bool_)
    _path_terms_kernel(np.ascontiguousarray(paths, float), np.asarray(lengths, np.int64),
                       np.asarray(upper, float), np.asarray(lower, float), pl, sq, out)
    return pl, sq, out
