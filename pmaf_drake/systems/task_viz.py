"""``TaskStackVisualizer``: the controller's task stack as a panel fixed on the Meshcat screen.

Input ``task_stack`` (abstract, the controller's list of {"name", "activation", ...} in priority
order). One row per scheduled task, top row priority 1, as the paper's Fig. 7: the priority number,
a bar as long as the task's activation (0 to 1, in the task's Fig. 7 colour: blue relative pose,
orange absolute distance, yellow tilt, purple joint limits) and the task's name. A task that leaves
the stack is hidden; a task that changes priority moves to its row.

The panel hangs under the camera (``meshcat_view.HUD``), so it stays in the top-left corner however
the view is turned, and it is recorded: every publish (10 Hz) also writes the rows' positions,
bar lengths and visibility into the Meshcat's recording, so ``replay.html`` shows the stack as it
was at each moment. Meshcat's own sliders would be cut off in its narrow control panel and hidden
under "Open Controls" (closed by default, and left out of the replay).
"""
from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from pmaf_drake.control.config import TASK_COLORS, TASK_LABELS
from pmaf_drake.systems import meshcat_view as mv

# Layout, in the panel's units (meshcat_view.hud_pose: half the picture's height).
TOP = 0.85
TITLE_HEIGHT = 0.05
ROW = 0.062
TEXT_HEIGHT = 0.044
BAR_WIDTH = 0.32
BAR_HEIGHT = 0.034
NUMBER_WIDTH = 0.06
MIN_SCALE = 1e-3   # a zero scale makes a singular transform in three.js


def _entries(stack):
    """Normalises the controller's task_stack value to [(name, activation), ...] in priority order."""
    out = []
    for item in stack or []:
        if isinstance(item, dict):
            out.append((str(item.get("name")), float(item.get("activation", 1.0))))
        elif hasattr(item, "name"):
            out.append((str(item.name), float(getattr(item, "activation", 1.0))))
        else:
            out.append((str(item[0]), float(item[-1])))
    return out


def row_y(rank: int) -> float:
    """The panel's y of the row of priority ``rank`` (0 = top)."""
    return TOP - TITLE_HEIGHT - 0.02 - (rank + 0.5) * ROW


class TaskStackVisualizer(LeafSystem):
    def __init__(self, meshcat, publish_period: float = 0.1, path: str = mv.HUD + "/task_stack",
                 names=tuple(TASK_LABELS)):
        """``names``: the tasks whose rows are drawn at once (any other name the stack brings gets its
        row when it first appears)."""
        super().__init__()
        self._meshcat = meshcat
        self._path = path
        self._u = mv.hud_scale()
        # The names whose objects exist in Meshcat: a record of what was drawn, not simulation state.
        self._drawn: set = set()
        self._max_rank = 0
        meshcat.Delete(path)
        x0 = mv.HUD_LEFT
        mv.add_label(meshcat, f"{path}/title", "controller task stack (1 = top priority; bar: activation)",
                     TITLE_HEIGHT * self._u, color=(40, 40, 40), background=(235, 235, 235))
        meshcat.SetTransform(f"{path}/title", mv.hud_pose(x0, TOP - TITLE_HEIGHT / 2))
        for name in names:
            self._add_row(name)
        self.DeclareAbstractInputPort("task_stack", AbstractValue.Make([]))
        self.DeclarePeriodicPublishEvent(publish_period, 0.0, self._publish)
        self.DeclareForcedPublishEvent(self._publish)

    def _number(self, rank: int) -> None:
        """The priority number of a row, drawn once per row."""
        while self._max_rank <= rank:
            k = self._max_rank
            p = f"{self._path}/priority_{k + 1}"
            mv.add_label(self._meshcat, p, str(k + 1), TEXT_HEIGHT * self._u, color=(40, 40, 40),
                         background=(235, 235, 235))
            self._meshcat.SetTransform(p, mv.hud_pose(mv.HUD_LEFT, row_y(k)))
            self._max_rank += 1

    def _add_row(self, name: str) -> None:
        u, p, m = self._u, f"{self._path}/{name}", self._meshcat
        mv.add_panel(m, f"{p}/track", BAR_WIDTH * u, BAR_HEIGHT * u, (0.8, 0.8, 0.8))
        mv.add_panel(m, f"{p}/bar", BAR_WIDTH * u, BAR_HEIGHT * u, TASK_COLORS.get(name, "#7f7f7f"))
        m.SetTransform(f"{p}/bar", RigidTransform([0.0, 0.0, 1e-3 * u]))   # in front of the track
        mv.add_label(m, f"{p}/name", TASK_LABELS.get(name, name.replace("_", " ")), TEXT_HEIGHT * u,
                     color=(20, 20, 20), background=(250, 250, 250))
        m.SetTransform(f"{p}/name", RigidTransform([(BAR_WIDTH + 0.02) * u, 0.0, 0.0]))
        m.SetProperty(p, "visible", False)
        self._drawn.add(name)

    def _publish(self, context):
        t = context.get_time()
        entries = _entries(self.get_input_port(0).Eval(context))
        shown = {}
        for rank, (name, activation) in enumerate(entries):
            if name not in self._drawn:
                self._add_row(name)
                mv.record_visible(self._meshcat, f"{self._path}/{name}", False, 0.0)
            shown[name] = (rank, activation)
            self._number(rank)
        for name in sorted(self._drawn):
            p = f"{self._path}/{name}"
            if name in shown:
                rank, activation = shown[name]
                xyz = mv.hud_pose(mv.HUD_LEFT + NUMBER_WIDTH, row_y(rank)).translation()
                mv.record_property(self._meshcat, p, "position", xyz, t)
                mv.record_property(self._meshcat, f"{p}/bar", "scale",
                                   [max(MIN_SCALE, min(1.0, activation)), 1.0, 1.0], t)
            mv.set_visible(self._meshcat, p, name in shown, t)
        for k in range(self._max_rank):
            mv.set_visible(self._meshcat, f"{self._path}/priority_{k + 1}", k < len(entries), t)
