"""A Simulator monitor that reports a run's progress (the runner's and the point-mass driver's)."""
from __future__ import annotations

import numpy as np

# How often (simulated seconds) a run reports its progress to the ``progress`` callback.
PROGRESS_PERIOD_S = 0.1


def with_progress(monitor, progress, position_port, position_context, agent_port=None, agent_context=None):
    """``monitor`` (a Simulator monitor) that also calls ``progress(t, position, best_agent)`` every
    PROGRESS_PERIOD_S of simulated time: ``position`` the tray's (the absolute point's) position from
    ``position_port``, ``best_agent`` the planner's best agent (or None without a planner)."""
    from pydrake.systems.framework import EventStatus

    state = {"next": 0.0}

    def report(root_context):
        status = monitor(root_context) if monitor is not None else EventStatus.Succeeded()
        t = root_context.get_time()
        if t >= state["next"]:
            state["next"] = t + PROGRESS_PERIOD_S
            agent = int(agent_port.Eval(agent_context)[0]) if agent_port is not None else None
            progress(t, np.array(position_port.Eval(position_context))[:3], agent)
        return status

    return report
