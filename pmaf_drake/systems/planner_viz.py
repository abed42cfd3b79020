"""``PlannerVisualizer``: draws the planner's predicted paths and the executed path in Meshcat.

Inputs: ``predicted_paths`` (abstract, from MultiAgentPlanner), ``best_agent`` (1), ``reference`` (6).
Every agent's latest predicted path is drawn in the colour of its heuristic (legend below); the best
agent's path is drawn red and thicker; the executed path (the reference positions so far) black.
The executed path is kept in the Context (abstract state appended by a periodic update), drawing
happens in a periodic publish event (default 10 Hz).

Legend (heuristic -> colour): goal_vector blue, path_length green, obstacle_distance orange,
path_length_obstacle purple, velocity cyan, random grey; best agent red; executed path black;
the planner's route (``planner.route``, when given) yellow.
"""
from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Rgba
from pydrake.systems.framework import LeafSystem

HEURISTIC_RGBA = {
    "goal_vector": (0.15, 0.35, 0.9, 0.9),
    "path_length": (0.1, 0.7, 0.2, 0.9),
    "obstacle_distance": (1.0, 0.55, 0.0, 0.9),
    "path_length_obstacle": (0.6, 0.2, 0.8, 0.9),
    "velocity": (0.0, 0.75, 0.8, 0.9),
    "random": (0.55, 0.55, 0.55, 0.8),
}
BEST_RGBA = (0.9, 0.05, 0.05, 1.0)
EXECUTED_RGBA = (0.0, 0.0, 0.0, 1.0)
ROUTE_RGBA = (0.95, 0.8, 0.0, 0.9)


class PlannerVisualizer(LeafSystem):
    def __init__(self, meshcat, heuristics, period: float = 0.1, prefix: str = "planner",
                 max_points: int = 400, route=None):
        """``route``: the polyline (N, 3) the planner follows (start, ``planner.route``, goal), drawn
        once, as it does not change."""
        super().__init__()
        self._meshcat = meshcat
        self._heuristics = list(heuristics)
        self._prefix = prefix
        self._max_points = int(max_points)
        self._paths = self.DeclareAbstractInputPort("predicted_paths", AbstractValue.Make(tuple()))
        self._best = self.DeclareVectorInputPort("best_agent", 1)
        self._reference = self.DeclareVectorInputPort("reference", 6)
        self._executed = self.DeclareAbstractState(AbstractValue.Make(np.zeros((0, 3))))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._append)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._draw)
        if route is not None and len(route) >= 2:
            meshcat.SetLine(f"{prefix}/route", np.asarray(route, float).reshape(-1, 3).T.copy(), 3.0, Rgba(*ROUTE_RGBA))

    def _append(self, context, state):
        p = np.asarray(self._reference.Eval(context)[:3], float)
        old = context.get_abstract_state(self._executed).get_value()
        state.get_mutable_abstract_state(self._executed).set_value(np.vstack([old, p[None]]))

    def _decimate(self, path):
        n = path.shape[0]
        if n <= self._max_points:
            return path
        idx = np.unique(np.r_[np.linspace(0, n - 1, self._max_points).astype(int), n - 1])
        return path[idx]

    def _draw(self, context):
        paths = self._paths.Eval(context)
        best = int(round(self._best.Eval(context)[0]))
        for i, path in enumerate(paths):
            name = f"{self._prefix}/agent_{i:02d}_{self._heuristics[i] if i < len(self._heuristics) else 'agent'}"
            if path is None or len(path) < 2:
                self._meshcat.Delete(name)
                continue
            rgba = BEST_RGBA if i == best else HEURISTIC_RGBA.get(self._heuristics[i], HEURISTIC_RGBA["random"])
            self._meshcat.SetLine(name, self._decimate(np.asarray(path)).T.copy(), 4.0 if i == best else 1.5,
                                  Rgba(*rgba))
        executed = context.get_abstract_state(self._executed).get_value()
        if executed.shape[0] >= 2:
            self._meshcat.SetLine(f"{self._prefix}/executed", executed.T.copy(), 3.0, Rgba(*EXECUTED_RGBA))
