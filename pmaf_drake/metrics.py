"""Run metrics (the keys of ``metrics.json``), computed from logged arrays.

The task's success and the paper's criterion (docs/task-success.md defines every key):
- ``task_success`` (and ``success``, the same value): the whole task was done. The tray's measured
  absolute position ended within ``goal.tolerance + TRAY_AT_GOAL_MARGIN`` of the goal and stayed
  there over the run's last TRAY_SETTLE_S (``tray_settled``); the tray stayed held and the cup on it
  (full mode); no collision shape of the arms, hands, fingers, tray or cup was ever at signed
  distance ≤ 0 to an obstacle at any 1 ms plant step (``collision``, ``first_contact``); no joint
  left its range; the commanded joint velocity, acceleration and jerk stayed inside the Panda's
  limits at every control step (``within_limits``, ``command_limits``). ``failures`` lists every
  failed condition as a sentence, in the order of TASK_CONDITIONS; ``failure_reason`` is the first.
  Point-mass mode has no body: the whole-body keys are null and ``task_success`` is the point's
  criterion (``paper_success``).
- ``paper_success``: the authors' criterion. The planner's executed point within ``goal.tolerance``
  within ``duration``; the 5 cm control sphere at the executed absolute position never enters an
  obstacle; no joint leaves its range; in full mode the tray stays held and the cup stays on it.
- ``collision``: anything of the robots, the tray or the cup touched an obstacle (whole body, at
  any 1 ms plant step, systems.monitors.ContactMonitor; the paper's planner guards only the control
  point). ``min_clearance_m`` and ``contacts`` come from the same per-step check.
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
    "scenario", "planner", "mode", "success", "task_success", "paper_success", "failure_reason", "failures",
    "tray_settled", "first_contact", "command_limits", "within_limits", "reached_goal", "time_to_goal_s", "final_goal_error_m", "tray_at_goal",
    "absolute_position_drift_m",
    "collision", "min_clearance_m", "min_clearance_body", "contacts", "control_point_clearance_m", "joint_limit_violation", "path_length_m",
    "workspace_violation_m", "left_workspace", "min_reach_margin", "tracking_error_mm", "plan_lag_mm", "agent_switches", "max_tilt_deg", "max_yaw_deg", "cup_on_tray", "max_cup_shift_mm", "tray_held", "landed", "landing",
    "max_joint_acceleration_ratio", "joint_acceleration_over_limit_s",
    "initial_absolute_position", "planner_status", "perception", "unexpected_contact", "timing",
)

# The conditions of task success, in the order ``failures`` lists them and ``failure_reason`` picks
# the first: where the tray ended, the tray in the hands, the cup, contact, joint range, commands.
TASK_CONDITIONS = ("tray_at_goal", "tray_held", "cup_on_tray", "no_contact", "joints_in_range", "within_limits")

# The tray has settled at the goal when it stayed within the goal radius over the run's last
# TRAY_SETTLE_S (the stop rule of simulation.wait_for_tray, runner.TrayWait, waits for that); a tray
# that moved less than TRAY_STALL_DISTANCE in 2 s has stalled (it will not arrive).
TRAY_SETTLE_S = 1.0
TRAY_STALL_DISTANCE = 0.01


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


def tray_settled(times, positions, goal, radius: float, settle_s: float = TRAY_SETTLE_S) -> bool:
    """Whether the (N, 3) positions stayed within ``radius`` of ``goal`` over the last ``settle_s``
    of the samples (the samples span at least that long)."""
    t = np.asarray(times, float).ravel()
    p = np.asarray(positions, float).reshape(len(t), 3)
    if t.size == 0 or t[-1] - t[0] < settle_s - 1e-9:
        return False
    last = t > t[-1] - settle_s + 1e-6
    return bool(np.all(np.linalg.norm(p[last] - np.asarray(goal, float), axis=1) <= radius))


def commands_within_limits(command_limits: Optional[dict]) -> Optional[bool]:
    """True when no commanded velocity, acceleration or jerk was ever over its limit."""
    if command_limits is None:
        return None
    return bool(all(v["over_s"] == 0.0 for v in command_limits.values()))


def _tray_failure(m: dict, stop_reason: Optional[str]) -> Optional[str]:
    if m.get("landing") is not None or m.get("landed") is not None:  # a landing scene: the goal is SLAC's
        if m.get("landed"):
            return None
        return f"the tray was not landed: {stop_reason}" if stop_reason else "the tray was not landed"
    if m.get("tray_at_goal") and m.get("tray_settled"):
        return None
    if stop_reason:
        return stop_reason
    err = m.get("final_goal_error_m")
    if m.get("tray_at_goal"):
        return "the tray had not settled at the goal when the run ended"
    short = f"the tray ended {err:.2f} m short of the goal" if err is not None else "the tray did not reach the goal"
    if not m.get("reached_goal"):
        return short + " (the plan did not reach the goal within the duration)"
    return short


def _contact_failure(m: dict) -> Optional[str]:
    if not m.get("collision"):
        return None
    first = m.get("first_contact") or {}
    contacts = m.get("contacts") or {}
    deepest = min(contacts.values()) if contacts else m.get("min_clearance_m")
    what = f"{first.get('body', m.get('min_clearance_body') or 'the robot')} touched obstacle {first.get('obstacle', '?')}"
    if first.get("time_s") is not None:
        what += f" at {first['time_s']:.2f} s"
    if deepest is not None:
        what += f" (deepest contact {100 * -deepest:.1f} cm)"
    return what


def _limit_failure(m: dict) -> Optional[str]:
    limits = m.get("command_limits")
    if limits is None or m.get("within_limits") is not False:
        return None
    over = [f"{name} {v['peak_ratio']:.2f} times its limit at the peak, {v['over_s']:.3f} s over"
            for name, v in limits.items() if v["over_s"] > 0.0]
    return "commanded joint " + "; ".join(over)


def task_failures(m: dict, stop_reason: Optional[str] = None) -> list:
    """Every failed task condition of the metrics ``m`` as a sentence, in TASK_CONDITIONS order.

    ``stop_reason`` (the controller's own account of why it stopped, e.g. no contact-free passage)
    explains a tray short of the goal. A condition whose key is null (not simulated in the mode) does
    not fail."""
    out = [_tray_failure(m, stop_reason)]
    if m.get("tray_held") is False:
        out.append("the tray slipped in the hands")
    if m.get("cup_on_tray") is False:
        shift = m.get("max_cup_shift_mm")
        out.append("the cup left the tray" + (f" (slid {shift:.0f} mm)" if shift is not None else ""))
    out.append(_contact_failure(m))
    if m.get("joint_limit_violation"):
        out.append("a joint left its range")
    out.append(_limit_failure(m))
    return [r for r in out if r]


def set_task_outcome(m: dict, stop_reason: Optional[str] = None) -> None:
    """Fills ``failures``, ``failure_reason``, ``task_success`` and ``success`` from the rest of ``m``."""
    m["failures"] = task_failures(m, stop_reason)
    m["failure_reason"] = m["failures"][0] if m["failures"] else None
    m["task_success"] = not m["failures"]
    m["success"] = m["task_success"]
