"""Run metrics (the keys of ``metrics.json``), computed from logged arrays.

Definitions follow the paper and reference facts §8:
- ``success``: the goal is reached (the planner's executed point within ``goal.tolerance``) within
  ``duration``; the 5 cm control sphere at the executed absolute position never enters an obstacle;
  no joint leaves its range; in full mode the tray stays held and the cup stays on it (kinematic
  mode carries them rigidly: `tray_held`, `cup_on_tray` and `max_cup_shift_mm` are null there).
- ``collision``: anything of the robots, the tray or the cup touched an obstacle (whole body; the
  paper's planner guards only the control point).
- ``path_length_m``: Σ‖Δp_a‖ of the executed absolute position until the goal is reached (or the end).
- ``tracking_error_mm``: time mean and max of ‖p_ref − p_a‖ between the controller's filtered
  reference and the measured absolute position (the controller's own absolute error).
- ``plan_lag_mm``: time mean and max of ‖p_plan − p_a‖ between the planner's executed point (its
  100 Hz reference, the point whose path the planner checked against the moving obstacles) and the
  measured absolute position at the same instant, until the goal is reached. The controller's
  interpolation trails the plan (the lock-step lets the plan lead by up to ``planner.max_lead``), so
  the tray passes each point of the plan that much later than the plan did.
- ``agent_switches``: cycles where the best agent differs from the one before (the first choice
  does not count).
"""
from __future__ import annotations

from typing import Optional

import numpy as np

METRIC_KEYS = (
    "scenario", "planner", "mode", "success", "reached_goal", "time_to_goal_s", "final_goal_error_m", "tray_at_goal",
    "absolute_position_drift_m",
    "collision", "min_clearance_m", "min_clearance_body", "contacts", "control_point_clearance_m", "joint_limit_violation", "path_length_m",
    "workspace_violation_m", "left_workspace", "min_reach_margin", "tracking_error_mm", "plan_lag_mm", "agent_switches", "max_tilt_deg", "max_yaw_deg", "cup_on_tray", "max_cup_shift_mm", "tray_held", "landed", "landing",
    "max_joint_acceleration_ratio", "joint_acceleration_over_limit_s",
    "initial_absolute_position", "planner_status", "perception", "unexpected_contact", "failure_reason", "timing",
)


# Full mode: the tray counts as at the goal when its final distance to it is within the goal
# tolerance plus this (the funnel's radius and the 1 s settle after the plan reached the goal).
TRAY_AT_GOAL_MARGIN = 0.01


def empty_metrics(scenario, mode: str) -> dict:
    """Every key present; a part that is not computed stays None (null), never a made-up value."""
    m = {k: None for k in METRIC_KEYS}
    m["scenario"] = scenario.name
    m["planner"] = scenario.planner.kind
    m["mode"] = mode
    m["timing"] = {"planner_cycle_us": None, "controller_step_us": None, "sim_time_s": None,
                   "wall_time_s": None, "real_time_factor": None, "cpu_time_s": None,
                   "cpu_real_time_factor": None, "process_cpu_time_s": None,
                   "planner_predictions_started_early": None}
    return m


def stats_us(samples_s) -> Optional[dict]:
    """{median, p99} in microseconds of a list of durations in seconds (None when empty)."""
    if samples_s is None or len(samples_s) == 0:
        return None
    a = np.asarray(samples_s, dtype=float) * 1e6
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "n": int(a.size)}


def path_length(positions: np.ndarray) -> float:
    """Σ‖Δp‖ of an (N, 3) polyline."""
    p = np.asarray(positions, dtype=float)
    if p.shape[0] < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def plan_lag(t_plan, p_plan, t_robot, p_robot, t_end=None) -> Optional[dict]:
    """{mean, max} in mm of ‖p_plan(t) − p_robot(t)‖ over the plan's samples t ≤ t_end, the robot's
    position taken at its last sample at or before t (both logs are periodic; None when empty)."""
    t_plan = np.asarray(t_plan, dtype=float).ravel()
    p_plan = np.asarray(p_plan, dtype=float).reshape(len(t_plan), -1)[:, :3]
    t_robot = np.asarray(t_robot, dtype=float).ravel()
    p_robot = np.asarray(p_robot, dtype=float).reshape(len(t_robot), 3)
    keep = t_plan <= (np.inf if t_end is None else t_end) + 1e-9
    if not np.any(keep) or t_robot.size == 0:
        return None
    idx = np.clip(np.searchsorted(t_robot, t_plan[keep] + 1e-9, side="right") - 1, 0, len(t_robot) - 1)
    e = 1e3 * np.linalg.norm(p_plan[keep] - p_robot[idx], axis=1)
    return {"mean": float(np.mean(e)), "max": float(np.max(e))}


def count_switches(best_agent) -> int:
    """Number of changes of the best-agent id (negative ids = no choice yet, ignored)."""
    a = np.asarray(best_agent, dtype=float).ravel()
    a = a[a >= 0]
    if a.size < 2:
        return 0
    return int(np.count_nonzero(np.diff(a) != 0))


def first_reached_time(times, reached) -> Optional[float]:
    idx = np.flatnonzero(np.asarray(reached).ravel() > 0.5)
    return float(np.asarray(times)[idx[0]]) if idx.size else None


def ellipsoid_surface_distance(points: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Euclidean distance (negative inside) from each point (T, 3) to each ellipsoid (T, n, 3).

    Exact closest point by the planner's ellipsoid routine; returns (T, n).
    """
    from pmaf_drake.planning.ellipsoid import closest_point

    _, d, _ = closest_point(np.asarray(points)[:, None, :], centers, radii)
    return np.asarray(d)


def control_point_clearance(absolute_positions, obstacle_centers, obstacle_radii, obstacle_valid,
                            control_radius: float = 0.05) -> Optional[float]:
    """min over time and valid obstacles of (distance to the ellipsoid surface − control radius)."""
    if obstacle_centers.shape[1] == 0:
        return None
    d = ellipsoid_surface_distance(absolute_positions, obstacle_centers, obstacle_radii) - control_radius
    d = np.where(obstacle_valid, d, np.inf)
    v = float(np.min(d))
    return v if np.isfinite(v) else None


def contact_summary(clearance: np.ndarray, closest_body: np.ndarray, body_names) -> tuple:
    """From the logged (samples, n_obstacles) clearance and closest-body index: the name of the body
    at the smallest clearance, and {body name: its deepest penetration (m, negative)} for every body
    that was ever the closest one to an obstacle while penetrating it (empty when nothing touched)."""
    clearance = np.asarray(clearance, float)
    closest = np.asarray(closest_body).astype(int)
    if clearance.size == 0:
        return None, {}
    k = np.unravel_index(int(np.argmin(clearance)), clearance.shape)
    at_min = body_names[closest[k]] if closest[k] >= 0 else None
    contacts = {}
    for d, b in zip(clearance[clearance < 0.0], closest[clearance < 0.0]):
        if b >= 0:
            name = body_names[b]
            contacts[name] = min(contacts.get(name, 0.0), float(d))
    return at_min, dict(sorted(contacts.items(), key=lambda kv: kv[1]))


def tilt_deg(R_WT: np.ndarray) -> np.ndarray:
    """Angle between the tray's z axis and world z, degrees; R_WT is (T, 3, 3)."""
    z = np.asarray(R_WT)[:, :, 2]
    return np.degrees(np.arccos(np.clip(z[:, 2], -1.0, 1.0)))


def yaw_deviation_deg(R_WT: np.ndarray) -> np.ndarray:
    """Turn of the tray about world z against the first sample, degrees in (-180, 180]: the heading
    of the tray's x axis (its long side, hand to hand) projected on the horizontal plane."""
    R = np.asarray(R_WT)
    psi = np.arctan2(R[:, 1, 0], R[:, 0, 0])
    d = psi - psi[0]
    return np.degrees(np.arctan2(np.sin(d), np.cos(d)))


def workspace_violation(positions, limits) -> float:
    """Largest excursion (m) of an (N, 3) path beyond [x_max, x_min, y_max, y_min, z_max, z_min]."""
    lim = np.asarray(limits, dtype=float)
    p = np.asarray(positions, dtype=float)
    if p.size == 0:
        return 0.0
    excess = np.maximum(p - lim[0::2], 0.0) + np.maximum(lim[1::2] - p, 0.0)
    return float(excess.max())


def min_reach_margin(positions, scenario) -> Optional[float]:
    """Smallest value of the arms' reach map (planning/reach.py: 1 mid-range, 0 at a joint limit,
    negative out of reach) along an (N, 3) path of the absolute position; None when no map exists for
    the scenario's start joints without computing one."""
    from pmaf_drake.planning.reach import reach_map_for

    rmap = reach_map_for(scenario.robot.q_left, scenario.robot.q_right, compute=False)
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    if rmap is None or p.size == 0:
        return None
    return float(np.min(rmap.margin(p)))


def joint_limit_violation(q: np.ndarray, q_min: np.ndarray, q_max: np.ndarray, tol: float = 1e-3) -> bool:
    q = np.asarray(q)
    return bool(np.any(q < q_min - tol) or np.any(q > q_max + tol))
