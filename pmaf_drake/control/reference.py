"""Reference interpolation of paper §VIII, Eqs. (54)-(55), as the authors' code does it (ref. facts §5.2).

Three layers turn the planner's 100 Hz targets into a smooth 1 kHz reference:
- the targets are queued (FIFO, so no planner point is skipped, like the code's lock-step);
- a *nominal goal* ``ng`` moves along the current segment [lg, cg] at the segment speed
  ``v_goal = min(|cg - lg| / T_p, v_max)`` (Eq. 55), but only while the instantaneous goal is
  within ``v_act T`` of it;
- the *instantaneous goal* ``ig`` moves ``v_act T`` toward ``ng`` each step (Eq. 54) and snaps onto
  it when closer; ``v_act`` ramps up by ``speed_ramp T`` per step until ``v_goal`` and drops to
  ``v_goal`` at once when the segment is slower;
- a filtered copy ``igf <- (1 - a) igf + a ig`` is what the funnel tracks (code; a = 1 disables it).

All state lives in a flat float vector (see :class:`ReferenceLayout`); :func:`reference_step`
updates it in place.
"""
from __future__ import annotations

import math

import numpy as np


class ReferenceLayout:
    """Slices of the reference part of the controller state (offsets relative to `base`)."""

    SCALARS = ("s", "seg_len", "v_goal", "v_act", "head", "count", "started")

    def __init__(self, base: int, buffer_size: int):
        o = base
        self.lg = slice(o, o + 3); o += 3
        self.cg = slice(o, o + 3); o += 3
        self.dir = slice(o, o + 3); o += 3
        self.ng = slice(o, o + 3); o += 3
        self.ig = slice(o, o + 3); o += 3
        self.igf = slice(o, o + 3); o += 3
        self.igf_prev = slice(o, o + 3); o += 3
        self.last_input = slice(o, o + 3); o += 3
        for name in self.SCALARS:
            setattr(self, name, o)
            o += 1
        self.buffer_size = buffer_size
        self.buffer = slice(o, o + 3 * buffer_size); o += 3 * buffer_size
        self.end = o


def reference_initialize(x: np.ndarray, L: ReferenceLayout, p0: np.ndarray) -> None:
    """At rest at p0 with an empty queue."""
    for sl in (L.lg, L.cg, L.ng, L.ig, L.igf, L.igf_prev, L.last_input):
        x[sl] = p0
    x[L.dir] = 0.0
    for name in L.SCALARS:
        x[getattr(L, name)] = 0.0


def _push(x, L, p):
    n = L.buffer_size
    count = int(x[L.count])
    head = int(x[L.head])
    buf = x[L.buffer].reshape(n, 3)  # view
    if count == n:  # full: the newest slot takes the newer point (path end stays right)
        buf[(head + count - 1) % n] = p
    else:
        buf[(head + count) % n] = p
        x[L.count] = count + 1


def _pop(x, L):
    n = L.buffer_size
    head = int(x[L.head])
    p = x[L.buffer][3 * head:3 * head + 3].copy()
    x[L.head] = (head + 1) % n
    x[L.count] -= 1
    return p


def reference_step(x: np.ndarray, L: ReferenceLayout, p_target: np.ndarray, T: float, T_p: float,
                   v_max: float, ramp: float, filt: float) -> None:
    """One control step of the interpolation. ``p_target`` is the planner's latest point."""
    # Queue a new planner point (a change of the input).
    li = x[L.last_input]
    if (p_target[0] != li[0]) or (p_target[1] != li[1]) or (p_target[2] != li[2]):
        x[L.last_input] = p_target
        _push(x, L, p_target)
    s = x[L.s]
    seg_len = x[L.seg_len]
    # Start the next segment when the current one is done.  The distance the nominal goal ran past
    # the end carries into the new segment (the code's circle-line restart: no jump, no stall).
    while s >= seg_len and x[L.count] > 0:
        over = s - seg_len
        x[L.lg] = x[L.cg]
        cg = _pop(x, L)
        d = cg - x[L.lg]
        length = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        x[L.cg] = cg
        if length < 1e-9:
            x[L.dir] = 0.0
            s, seg_len = 0.0, 0.0
            continue
        x[L.dir] = d / length
        seg_len = length
        s = min(over, length)
        x[L.v_goal] = min(length / T_p, v_max)
        x[L.started] = 1.0
    v_goal = x[L.v_goal]
    v_act = x[L.v_act]
    # Speed ramp (Eq. 55 text): up by ramp*T per step until v_goal, down to v_goal at once.
    if v_act < v_goal:
        v_act = min(v_act + ramp * T, v_goal)
    else:
        v_act = v_goal
    x[L.v_act] = v_act
    step = v_act * T
    ng = x[L.ng]
    ig = x[L.ig]
    d = ng - ig
    dist = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    # The nominal goal advances only while the instantaneous goal keeps up with it.
    if dist <= step + 1e-12 and s < seg_len:
        s = min(s + v_goal * T, seg_len + v_goal * T)  # may run past the end (carried over)
        ng = x[L.lg] + min(s, seg_len) * x[L.dir]
        x[L.ng] = ng
        d = ng - ig
        dist = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    x[L.s] = s
    x[L.seg_len] = seg_len
    # Eq. (54): p_i <- p_i + v_act T (p_d - p_i)/|p_d - p_i|, snapping when closer than a step.
    if dist <= step:
        x[L.ig] = ng
    else:
        x[L.ig] = ig + (step / dist) * d
    x[L.igf_prev] = x[L.igf]
    x[L.igf] = (1.0 - filt) * x[L.igf] + filt * x[L.ig]
