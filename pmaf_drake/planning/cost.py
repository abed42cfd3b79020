"""Agent cost, paper §IV-H Eqs. (35)-(37), over whole rollouts (vectorised across agents)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pmaf_drake.backend import njit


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
    # the reach map (origin, spacing, values) of planning/reach.py, or None (the paper's cost)
    reach: tuple | None = None
    w_reach: float = 0.0
    reach_penalty: float = 0.0
    reach_margin: float = 0.1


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
    for one that left the workspace; with a reach map (extension) c_re = w_re sum_k max(0, m_0 - m(p_k))
    plus reach_penalty for a rollout with any point below m_0 = min(reach_margin, m(p_0)).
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
    terms = dict(path_length=c_pl, goal_dist=c_gd, safe_dist=c_od, workspace=c_ws, collision=c_col,
                 left_workspace=outside)
    if w.reach is not None:
        deficit, low = reach_terms(paths, lengths, *w.reach, w.reach_margin)
        c_re = w.w_reach * deficit + np.where(low, w.reach_penalty, 0.0)
        total = total + c_re
        terms.update(reach=c_re, low_reach=low)
    return total, terms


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


_path_terms_kernel = njit(_path_terms_loops)


def path_terms(paths, lengths, upper, lower):
    """:func:`path_terms_numpy` compiled (the cost of every cycle's rollouts); the numpy version is its
    test oracle."""
    A = paths.shape[1]
    pl, sq, out = np.empty(A), np.empty(A), np.empty(A, dtype=np.bool_)
    _path_terms_kernel(np.ascontiguousarray(paths, float), np.asarray(lengths, np.int64),
                       np.asarray(upper, float), np.asarray(lower, float), pl, sq, out)
    return pl, sq, out


def reach_terms_numpy(paths, lengths, origin, spacing, values, margin):
    """Per agent: sum over its points 0..length of max(0, m_0 - m(p)) on the reach map, and whether
    any point is below m_0, where m_0 = min(margin, m(first point)): a rollout that starts where the
    arms already are below the margin is charged only for going lower."""
    from pmaf_drake.planning.reach import interpolate

    m = interpolate(paths, origin, spacing, values)                  # (K+1, A)
    mask = (np.arange(paths.shape[0])[:, None] <= lengths[None, :])
    d = np.maximum(np.minimum(margin, m[0])[None, :] - m, 0.0) * mask
    return d.sum(axis=0), (d > 0.0).any(axis=0)


def _reach_terms_loops(paths, lengths, origin, spacing, values, margin, deficit, low):
    nx, ny, nz = values.shape
    for a in range(paths.shape[1]):
        acc = 0.0
        below = False
        thr = margin
        for k in range(lengths[a] + 1):
            u = (paths[k, a, 0] - origin[0]) / spacing[0]
            v = (paths[k, a, 1] - origin[1]) / spacing[1]
            w = (paths[k, a, 2] - origin[2]) / spacing[2]
            u = min(max(u, 0.0), nx - 1.0)
            v = min(max(v, 0.0), ny - 1.0)
            w = min(max(w, 0.0), nz - 1.0)
            i = min(int(u), nx - 2)
            j = min(int(v), ny - 2)
            l = min(int(w), nz - 2)
            fu = u - i
            fv = v - j
            fw = w - l
            c00 = values[i, j, l] * (1 - fu) + values[i + 1, j, l] * fu
            c01 = values[i, j, l + 1] * (1 - fu) + values[i + 1, j, l + 1] * fu
            c10 = values[i, j + 1, l] * (1 - fu) + values[i + 1, j + 1, l] * fu
            c11 = values[i, j + 1, l + 1] * (1 - fu) + values[i + 1, j + 1, l + 1] * fu
            m = (c00 * (1 - fv) + c10 * fv) * (1 - fw) + (c01 * (1 - fv) + c11 * fv) * fw
            if k == 0:
                thr = min(margin, m)
            elif m < thr:
                acc += thr - m
                below = True
        deficit[a] = acc
        low[a] = below


_reach_terms_kernel = njit(_reach_terms_loops)


def reach_terms(paths, lengths, origin, spacing, values, margin):
    """:func:`reach_terms_numpy` compiled; the numpy version is its test oracle."""
    A = paths.shape[1]
    deficit, low = np.empty(A), np.empty(A, dtype=np.bool_)
    _reach_terms_kernel(np.ascontiguousarray(paths, float), np.asarray(lengths, np.int64), origin, spacing,
                        values, float(margin), deficit, low)
    return deficit, low
