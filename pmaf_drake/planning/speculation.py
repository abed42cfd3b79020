"""Start the next planning cycle's prediction early, on the other core, without changing any result.

The authors' planner runs its agents' rollouts in threads between two cycles (docs/authors-code.md).
:class:`SpeculativePredictor` does the same, exactly: at the end of cycle k it starts, in a worker
thread, the rollout that cycle k+1 would run if its inputs (obstacles, guidance) were those of cycle
k; the planner state it starts from is already known. Cycle k+1 then asks for its rollout with the
inputs it really has. If they are equal to the guessed ones, element for element and bit for bit,
it gets the precomputed result (waiting for the thread if it has not finished); otherwise the guess
is dropped and the rollout runs there and then. Either way the answer is ``rollout(*args)`` for the
arguments of this cycle, so the planner's outputs are identical with and without speculation.

What is guessed is up to the caller. The planner system guesses the true obstacles' values at the
next update time when it knows them (ground truth: every cycle hits, moving obstacles too), and
otherwise this cycle's obstacles, started only when they did not change since the last cycle
(:meth:`SpeculativePredictor.launch` with ``inputs``): inputs that keep changing are not guessed, a
guess that misses would only take the other core from the simulation; estimates that change at the
camera rate (30 Hz) are guessed on the cycles between two frames.

The compiled rollout kernel releases the GIL (``nogil``), so the thread runs beside the simulation.
"""
from __future__ import annotations

import copy
import dataclasses
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from pmaf_drake.planning.agents import rollout


def same_args(a, b) -> bool:
    """True when ``a`` and ``b`` are equal argument structures: identical objects, arrays of the
    same shape and dtype with bitwise-equal values (NaN never equals), dataclasses with equal
    fields, tuples/lists elementwise, scalars by ``==``."""
    if a is b:
        return True
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape
                and a.dtype == b.dtype and bool(np.array_equal(a, b)))
    if isinstance(a, (tuple, list)):
        return type(a) is type(b) and len(a) == len(b) and all(same_args(x, y) for x, y in zip(a, b))
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        return type(a) is type(b) and all(same_args(getattr(a, f.name), getattr(b, f.name))
                                          for f in dataclasses.fields(a))
    if a is None or b is None:
        return False
    try:
        return bool(a == b)
    except (TypeError, ValueError):
        return False


class SpeculativePredictor:
    """A drop-in for :func:`rollout` (``planner_step(..., predict=SpeculativePredictor())``) that
    serves a rollout started earlier by :meth:`launch` when the arguments match.

    ``hits`` / ``misses`` count the calls served from a speculation / computed on the spot,
    ``launched`` the rollouts started in the worker.
    The worker thread is created on the first launch; the predictor holds no planner state (a guess
    is only a cache entry keyed by its full argument list), so one predictor may serve any context.
    """

    def __init__(self, function=rollout):
        self._function = function
        self._pool = None
        self._pending = None   # (args, future)
        self._last_inputs = None
        self.launched = 0
        self.hits = 0
        self.misses = 0

    def launch(self, args, inputs=None) -> None:
        """Start ``function(*args)`` in the worker (None: nothing to start). ``args`` may be a
        callable returning them (or None), called only once the guess is to be started.

        ``inputs``: the inputs the guess assumes will not change (the obstacle list, and the Jacobian
        and joints when guidance forces use them). When given, the
        rollout is only started if they equal those of the previous launch call: inputs that changed
        since the last cycle (a moving obstacle) will most likely change again, and a guess that
        misses only takes the other core from the simulation."""
        if inputs is not None:
            repeated = self._last_inputs is not None and same_args(self._last_inputs, inputs)
            self._last_inputs = copy.deepcopy(inputs)
            if not repeated:
                return
        if callable(args):
            args = args()
        if args is None:
            return
        if self._pending is not None:
            if same_args(self._pending[0], args):
                return               # that very rollout is already on its way
            self._pending[1].cancel()
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pmaf-prediction")
        self._pending = (args, self._pool.submit(self._function, *args))
        self.launched += 1

    def __call__(self, *args):
        pending, self._pending = self._pending, None
        if pending is not None:
            if same_args(pending[0], args):
                self.hits += 1
                return pending[1].result()
            pending[1].cancel()
        self.misses += 1
        return self._function(*args)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        self._pending = None
