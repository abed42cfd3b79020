"""Kinematic-only closed loop of the controller (numpy, no Drake plant): the commanded joints are
the robot ("perfect low-level control", as in the authors' CoppeliaSim runs).

`run_kinematic_loop` steps a :class:`CostpCore` against a reference function and returns logs in
the layout of the Drake loggers (``logs[name] = (t, data)``), so the plots and metrics code can be
used on it: ``task_activations``, ``tracking_error`` (filtered goal − absolute position),
``commanded_joints``, ``absolute_position``.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
from typing import Callable

import numpy as np
from pydrake.common.yaml import yaml_load_typed

from pmaf_drake.control.costp import ACTIVATION_SIZE, REL, CostpCore
from pmaf_drake.control.config import ControllerConfig
from pmaf_drake.interfaces import obstacle_arrays, true_obstacles_at
from pmaf_drake.robot import START_Q
from pmaf_drake.scene import guard_primitives


def straight_line_targets(p0, goal, speed: float = 0.2, planner_period: float = 0.01,
                          control_period: float = 0.001) -> Callable[[int], np.ndarray]:
    """Planner-like targets on the line p0 -> goal: a new point every planner period, `speed` apart."""
    p0, goal = np.asarray(p0, float), np.asarray(goal, float)
    n = int(np.linalg.norm(goal - p0) / (speed * planner_period)) + 1
    pts = p0 + (goal - p0) * np.minimum(1.0, (np.arange(n) + 1) / n)[:, None]
    every = max(1, int(round(planner_period / control_period)))
    return lambda i: pts[min(i // every, n - 1)]


def run_kinematic_loop(core: CostpCore, q0, targets: Callable[[int], np.ndarray], steps: int,
                       d_min: float | Callable[[int], float] = 1.0, log_every: int = 10, guard_obstacles=None):
    """``guard_obstacles``: the obstacle list (10 per obstacle) of a core built with the clearance
    guard's primitives; the guard then filters every step (:meth:`CostpCore.apply_guard`), as the
    controller system does; with ``command_limits`` the command is shaped last, as there."""
    x = core.new_state()
    core.initialize(x, q0)
    S = core.layout
    n_log = steps // log_every + 1
    t = np.zeros(n_log)
    act = np.zeros((n_log, ACTIVATION_SIZE))
    err = np.zeros((n_log, 3))
    qlog = np.zeros((n_log, 14))
    plog = np.zeros((n_log, 3))
    k = 0
    for i in range(steps):
        if i % log_every == 0:
            t[k] = i * core.T
            core.activations(x, act[k])
            p = core.absolute_position(x[S.q])
            err[k] = core.filtered_goal(x) - p
            qlog[k] = x[S.q]
            plog[k] = p
            k += 1
        dm = d_min(i) if callable(d_min) else d_min
        q_before, qd_before = x[S.q].copy(), x[S.qd].copy()
        record = (float(x[S.qdd_peak]), float(x[S.qdd_over]))
        core.step(x, targets(i), dm)
        if guard_obstacles is not None:
            core.apply_guard(x, q_before, guard_obstacles)
        core.limit_command(x, q_before, qd_before, record)  # no-op without controller.command_limits
    logs = {"task_activations": (t[:k], act[:k]), "tracking_error": (t[:k], err[:k]),
            "commanded_joints": (t[:k], qlog[:k]), "absolute_position": (t[:k], plog[:k])}
    return x, logs


def run_along_path(config, q0, points, speed: float = 0.2, settle_s: float = 5.0, scenario=None):
    """A :class:`CostpCore` of ``config`` from joints ``q0`` fed the polyline ``points`` (N, 3) as
    planner references: resampled every ``speed`` x 10 ms (one planner period), then held
    ``settle_s`` at its end. With ``config.clearance_guard`` the guard filters every step against
    ``scenario``'s obstacles at t = 0 (the shapes read from its start joints, as in the station).
    Returns (the references (M, 3), the logs of :func:`run_kinematic_loop`)."""
    P = np.asarray(points, float).reshape(-1, 3)
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))]
    s = np.r_[np.arange(0.0, arc[-1], speed * 0.01), arc[-1]]
    ref = np.column_stack([np.interp(s, arc, P[:, d]) for d in range(3)])
    obstacles = primitives = None
    if config.clearance_guard:
        if scenario is None:
            raise ValueError("run_along_path: controller.clearance_guard needs the scenario (its obstacles and "
                             "start joints)")
        primitives = guard_primitives(scenario.robot, config, scenario.planner.agent_radius)
        obstacles = true_obstacles_at(0.0, *obstacle_arrays(list(scenario.obstacles or [])))
    core = CostpCore(config, primitives=primitives)
    every = max(1, int(round(0.01 / core.T)))
    steps = len(ref) * every + int(round(settle_s / core.T))
    _, logs = run_kinematic_loop(core, np.asarray(q0, float), lambda i: ref[min(i // every, len(ref) - 1)], steps,
                                 d_min=0.1, guard_obstacles=obstacles)
    return ref, logs


def straight_line_metrics(config=None, goal=(0.5, 0.0, 0.7), duration: float = 9.5) -> dict:
    """Worst-case numbers of the kinematic loop on the straight line from the start pose (no
    obstacles: the clearance guard, if ``config`` has it, has nothing to guard and is left out)."""
    core = CostpCore(dataclasses.replace(config or ControllerConfig(), clearance_guard=False))
    x = core.new_state()
    core.initialize(x, START_Q)
    S = core.layout
    target = straight_line_targets(core.absolute_position(START_Q), goal)
    w = {"max_tracking_error_mm": 0.0, "max_rel_position_error_mm": 0.0, "max_rel_rotation_error_deg": 0.0,
         "max_tilt_deg": 0.0, "max_joint_offset_normalised": 0.0}
    errs = []
    for i in range(int(round(duration / core.T))):
        core.step(x, target(i), 1.0)
        L = core.last
        errs.append(L["d_cf"])
        w["max_tracking_error_mm"] = max(w["max_tracking_error_mm"], 1e3 * L["d_cf"])
        w["max_rel_position_error_mm"] = max(w["max_rel_position_error_mm"], 1e3 * x[S.errors][REL])
        w["max_rel_rotation_error_deg"] = max(w["max_rel_rotation_error_deg"], x[S.rel_rot_err])
        w["max_tilt_deg"] = max(w["max_tilt_deg"], math.degrees(L["tilt"]))
        w["max_joint_offset_normalised"] = max(w["max_joint_offset_normalised"], float(np.abs(L["n"]).max()))
    p = core.absolute_position(x[S.q])
    w["mean_tracking_error_mm"] = 1e3 * float(np.mean(errs))
    w["final_goal_error_mm"] = 1e3 * float(np.linalg.norm(p - np.asarray(goal)))
    w["mode_switches"] = int(x[S.switches])
    w["clamped_steps"] = int(x[S.clamped])
    return w


def _main(argv=None):
    ap = argparse.ArgumentParser(description="Kinematic closed loop of the CoSTP controller on the straight "
                                             "line from the start pose to a goal (numpy only).")
    ap.add_argument("--config", default="{}", help="ControllerConfig fields as YAML/JSON flow text, e.g. "
                                                   "'{switching: false, joint_limit_gain: 2.0}'")
    ap.add_argument("--goal", default="0.5,0,0.7")
    ap.add_argument("--duration", type=float, default=9.5)
    a = ap.parse_args(argv)
    cfg = yaml_load_typed(schema=ControllerConfig, data=a.config)
    cfg.validate("controller")
    goal = tuple(float(v) for v in a.goal.split(","))
    print(json.dumps(straight_line_metrics(cfg, goal, a.duration), indent=1))


if __name__ == "__main__":
    _main()
