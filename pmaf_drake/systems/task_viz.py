"""Shows the controller's active task stack in the Meshcat control panel.

Each task gets a read-only slider "P<k> <name>" whose value is its activation Λ ∈ [0, 1], listed in
priority order; the sliders are rebuilt when the order changes.
"""
from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem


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


class TaskStackVisualizer(LeafSystem):
    def __init__(self, meshcat, publish_period: float = 0.1):
        super().__init__()
        self._meshcat = meshcat
        self._names = []  # slider names currently shown: a view cache, not simulation state
        self.DeclareAbstractInputPort("task_stack", AbstractValue.Make([]))
        self.DeclarePeriodicPublishEvent(publish_period, 0.0, self._publish)

    def _publish(self, context):
        entries = _entries(self.get_input_port(0).Eval(context))
        names = [f"P{k + 1} {name}" for k, (name, _) in enumerate(entries)]
        if names != self._names:
            for n in self._names:
                self._meshcat.DeleteSlider(n)
            for n in names:
                self._meshcat.AddSlider(n, 0.0, 1.0, 0.01, 0.0)
            self._names = names
        for n, (_, activation) in zip(names, entries):
            self._meshcat.SetSliderValue(n, max(0.0, min(1.0, activation)))
