"""``PlannerVisualizer``: the planner's predicted paths, the executed path and the best agent in
Meshcat, live and in the replay.

Inputs: ``predicted_paths`` (abstract, from MultiAgentPlanner), ``best_agent`` (1), ``reference`` (6).
Every ``period`` (default 0.2 s) of simulated time it draws

- every agent's latest predicted path in the colour of its heuristic (legend below), the best
  agent's red and thicker, as one snapshot (``<prefix>/agents/<k>``) that replaces the previous
  one;
- the executed path (the planner's reference positions) grown by the segment since the last
  period (``<prefix>/executed/<k>``);
- on the heads-up panel, which agent is the best (left, under the task stack) and the colour
  legend (along the bottom).

A forced publish (:func:`finish_drawing`, at the end of a run) adds the moment since the last
period. Each snapshot and segment is also keyed into the Meshcat's recording (hidden at the start, shown
at its time; a snapshot hidden again when the next one comes), so ``replay.html`` shows the paths
as the planner predicted them at each moment and an executed path that grows with the animation.
Meshcat's recording cannot hold ``SetLine`` calls, only visibility and transforms: hence one object
per snapshot. The previous executed point is the system's discrete state.

Legend (heuristic -> colour): goal_vector blue, path_length green, obstacle_distance orange,
path_length_obstacle purple, velocity cyan, random grey; best agent red; executed path black;
the planner's route (``planner.route``, when given) yellow.
"""
from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Rgba
from pydrake.systems.framework import EventStatus, LeafSystem

from pmaf_drake.systems import meshcat_view as mv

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
# The heads-up panel's planner part, in its units (meshcat_view.hud_pose): the best agent under the
# task stack (7 rows), the legend along the bottom edge.
BEST_Y = 0.28
HUD_BOTTOM = -0.96
HUD_TEXT = 0.042
HUD_ROW = 0.055
LEGEND_RIGHT = 1.4


def heuristic_label(name: str) -> str:
    return name.replace("_", " ")


class PlannerVisualizer(LeafSystem):
    def __init__(self, meshcat, heuristics, period: float = 0.2, prefix: str = "planner",
                 max_points: int = 60, route=None, hud: bool = True):
        """``route``: the polyline (N, 3) the planner follows (start, ``planner.route``, goal), drawn
        once, as it does not change. ``max_points``: each drawn predicted path is thinned to this
        many points (the replay holds one snapshot per period). ``hud``: the best-agent line and
        the legend on the heads-up panel."""
        super().__init__()
        self._meshcat = meshcat
        self._heuristics = list(heuristics)
        self._prefix = prefix
        self._period = float(period)
        self._max_points = int(max_points)
        self._hud = f"{mv.HUD}/{prefix}" if hud else None
        self._paths = self.DeclareAbstractInputPort("predicted_paths", AbstractValue.Make(tuple()))
        self._best = self.DeclareVectorInputPort("best_agent", 1)
        self._reference = self.DeclareVectorInputPort("reference", 6)
        # [1 once a point is stored, x, y, z]: the executed point of the previous period
        self._previous = self.DeclareDiscreteState(np.array([0.0, np.nan, np.nan, np.nan]))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._store)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._draw)
        self.DeclareForcedPublishEvent(self._draw_forced)
        meshcat.Delete(prefix)
        if route is not None and len(route) >= 2:
            meshcat.SetLine(f"{prefix}/route", np.asarray(route, float).reshape(-1, 3).T.copy(), 3.0, Rgba(*ROUTE_RGBA))
        if self._hud is not None:
            self._draw_hud(route is not None and len(route) >= 2)

    def _rgba(self, i: int, best: int):
        if i == best:
            return BEST_RGBA
        h = self._heuristics[i] if i < len(self._heuristics) else "random"
        return HEURISTIC_RGBA.get(h, HEURISTIC_RGBA["random"])

    def _draw_hud(self, with_route: bool) -> None:
        """The legend along the bottom edge (static) and one 'best agent' line per agent under the
        task stack, shown while that agent is the best."""
        m, u, hud = self._meshcat, mv.hud_scale(), self._hud
        m.Delete(hud)
        entries = [(heuristic_label(h), HEURISTIC_RGBA.get(h, HEURISTIC_RGBA["random"]))
                   for h in dict.fromkeys(self._heuristics)]
        entries += [("best agent", BEST_RGBA), ("executed path", EXECUTED_RGBA), ("goal", mv.GOAL_RGBA)]
        if with_route:
            entries.append(("route", ROUTE_RGBA))
        x, y = mv.HUD_LEFT, HUD_BOTTOM + HUD_TEXT / 2
        p = f"{hud}/legend/title"
        x += mv.add_label(m, p, "paths:", HUD_TEXT * u, color=(40, 40, 40), background=(235, 235, 235)) / u + 0.01
        m.SetTransform(p, mv.hud_pose(mv.HUD_LEFT, y))
        for k, (text, rgba) in enumerate(entries):
            p = f"{hud}/legend/{k:02d}"
            width = mv.add_label(m, p, text, HUD_TEXT * u, color=(20, 20, 20), background=(250, 250, 250),
                                 swatch=mv.rgb255(rgba)) / u
            if x + width > LEGEND_RIGHT:   # next line up
                x, y = mv.HUD_LEFT, y + HUD_ROW
            m.SetTransform(p, mv.hud_pose(x, y))
            x += width + 0.01
        for i, h in enumerate(self._heuristics):
            p = f"{hud}/best/{i:02d}"
            mv.add_label(m, p, f"best agent: {i} ({heuristic_label(h)})", HUD_TEXT * 1.15 * u,
                         color=(20, 20, 20), background=(255, 235, 235), swatch=mv.rgb255(BEST_RGBA))
            m.SetTransform(p, mv.hud_pose(mv.HUD_LEFT, BEST_Y))
            m.SetProperty(p, "visible", False)

    def _store(self, context, state):
        p = np.asarray(self._reference.Eval(context)[:3], float)
        state.get_mutable_vector(self._previous).SetFromVector(np.r_[1.0, p])
        return EventStatus.Succeeded()

    def _decimate(self, path):
        n = path.shape[0]
        if n <= self._max_points:
            return path
        idx = np.unique(np.r_[np.linspace(0, n - 1, self._max_points).astype(int), n - 1])
        return path[idx]

    def _draw_forced(self, context):
        """A forced publish (e.g. at the end of a run, between two periods) draws the moment as the
        next period's snapshot and segment."""
        self._draw(context, forced=True)
        return EventStatus.Succeeded()

    def _draw(self, context, forced: bool = False):
        m, t = self._meshcat, context.get_time()
        k = int(np.ceil(t / self._period - 1e-9)) if forced else int(round(t / self._period))
        paths = self._paths.Eval(context)
        best = int(round(self._best.Eval(context)[0]))
        snapshot = f"{self._prefix}/agents/{k:06d}"
        drawn = False
        for i, path in enumerate(paths):
            if path is None or len(path) < 2:
                continue
            h = self._heuristics[i] if i < len(self._heuristics) else "agent"
            m.SetLine(f"{snapshot}/{i:02d}_{h}", self._decimate(np.asarray(path, float)).T.copy(),
                      4.0 if i == best else 1.5, Rgba(*self._rgba(i, best)))
            drawn = True
        if drawn:
            mv.record_visible(m, snapshot, False, 0.0)        # the replay: hidden until its time
            mv.record_visible(m, snapshot, True, t)
        if k > 0:
            mv.set_visible(m, f"{self._prefix}/agents/{k - 1:06d}", False, t)   # the previous one goes
        previous = context.get_discrete_state(self._previous).get_value()
        here = np.asarray(self._reference.Eval(context)[:3], float)
        if previous[0] > 0.5:
            segment = f"{self._prefix}/executed/{k:06d}"
            m.SetLine(segment, np.column_stack([previous[1:], here]), 3.0, Rgba(*EXECUTED_RGBA))
            mv.record_visible(m, segment, False, 0.0)
            mv.record_visible(m, segment, True, t)
        if self._hud is not None:
            for i in range(len(self._heuristics)):
                mv.set_visible(m, f"{self._hud}/best/{i:02d}", i == best, t)


def finish_drawing(diagram, root_context, systems) -> None:
    """Forced publishes of the visualisers among ``systems`` (e.g. at the end of a run, so that the
    executed path reaches the final point): only theirs, not the whole diagram's."""
    for system in systems:
        if system is not None:
            system.ForcedPublish(system.GetMyContextFromRoot(root_context))
