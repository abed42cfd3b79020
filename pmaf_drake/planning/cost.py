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
    seg = np.diff(paths, axis=0)
    c_pl = w.w_path_len * np.sqrt(np.einsum("kai,kai->ka", seg, seg)).sum(axis=0)
    last = paths[-1]
    gd = np.linalg.norm(goal - last, axis=1)
    if w.variant == "code":
        c_gd = np.where(gd > w.approach_dist, w.w_goal_dist * gd, 0.0)
    else:
        c_gd = w.w_goal_dist * gd
    c_od = w.w_safe_dist / np.maximum(clear_min, 1e-5)
    excess = np.maximum(paths - w.upper, 0.0) + np.maximum(w.lower - paths, 0.0)   # (K+1, A, 3)
    # each agent's points 0..length (repeated tail points excluded)
    K1 = paths.shape[0]
    mask = (np.arange(K1)[:, None] <= lengths[None, :])
    sq = np.einsum("kai,kai->ka", excess, excess) * mask
    if w.variant == "code":
        c_ws = (w.w_workspace ** 2) * sq.sum(axis=0)
    else:
        c_ws = w.w_workspace * sq.sum(axis=0)
    outside = (sq > 0.0).any(axis=0)
    c_col = np.where(collided, w.collision_penalty, 0.0)
    c_ws = c_ws + np.where(outside, w.workspace_penalty, 0.0)
    total = c_pl + c_gd + c_od + c_ws + c_col
    return total, dict(path_length=c_pl, goal_dist=c_gd, safe_dist=c_od, workspace=c_ws, collision=c_col,
                       left_workspace=outside)
