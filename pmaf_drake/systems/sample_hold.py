"""A sample-and-hold with a given initial value (so its output is valid before the first sample)."""
from __future__ import annotations

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem


class SampleAndHold(LeafSystem):
    """Output = the input sampled every ``period`` s (and at initialization); ``x0`` before that.

    Drake's cache then recomputes anything downstream only when the held value changes.
    """

    def __init__(self, period: float, x0):
        super().__init__()
        x0 = np.asarray(x0, dtype=float).ravel()
        self._u = self.DeclareVectorInputPort("u", x0.size)
        state = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)
        self.DeclareStateOutputPort("y", state)

    def _sample(self, context, discrete_state):
        discrete_state.set_value(0, self._u.Eval(context))
        return EventStatus.Succeeded()
