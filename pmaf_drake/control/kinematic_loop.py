"""Kinematic-only closed loop of the controller (numpy, no Drake plant): the commanded joints are
the robot ("perfect low-level control", as in the authors' CoppeliaSim runs).

`run_kinematic_loop` steps a :class:`CostpCore` against a reference function and returns logs in
the layout of the Drake loggers (``logs[name] = (t, data)``), so the plots and metrics code can be
used on it: ``task_activations``, ``tracking_error`` (filtered goal − absolute position),
``commanded_joints``, ``absolute_position``.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from pmaf_drake.control.costp import ACTIVATION_SIZE, CostpCore


def straight_line_targets(p0, goal, speed: float = 0.2, planner_period: float = 0.01,
                          control_period: float = 0.001) -> Callable[[int], np.ndarray]:
    """Planner-like targets on the line p0 -> goal: a new point every planner period, `speed` apart."""
    p0, goal = np.asarray(p0, float), np.asarray(goal, float)
    n = int(np.linalg.norm(goal - p0) / (speed * planner_period)) + 1
    pts = p0 + (goal - p0) * np.minimum(1.0, (np.arange(n) + 1) / n)[:, None]
    every = max(1, int(round(planner_period / control_period)))
    return lambda i: pts[min(i // every, n - 1)]


def run_kinematic_loop(core: CostpCore, q0, targets: Callable[[int], np.ndarray], steps: int,
                       d_min: float | Callable[[int], float] = 1.0, log_every: int = 10):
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
        core.step(x, targets(i), dm)
    logs = {"task_activations": (t[:k], act[:k]), "tracking_error": (t[:k], err[:k]),
            "commanded_joints": (t[:k], qlog[:k]), "absolute_position": (t[:k], plog[:k])}
    return x, logs
