"""Reference interpolation of paper §VIII, Eqs. (54)-(55), as the authors' code does it (docs/authors-code.md).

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


def reference_step(x: np.ndarray, L: ReferenceLayout, p_target, T: float, T_p: float,
                   v_max: float, ramp: float, filt: float) -> None:
    """One control step of the interpolation. ``p_target`` is the planner's latest point.

    The 3-vectors are handled as Python floats (one read and one write of the contiguous block
    lg ... started): numpy's per-call overhead would dominate on 3-element arrays.
    """
    lo, hi = L.lg.start, L.started + 1
    v = x[lo:hi].tolist()
    # offsets inside v (see ReferenceLayout: lg, cg, dir, ng, ig, igf, igf_prev, last_input, scalars)
    tx, ty, tz = float(p_target[0]), float(p_target[1]), float(p_target[2])
    if tx != v[21] or ty != v[22] or tz != v[23]:
        v[21], v[22], v[23] = tx, ty, tz
        x[lo:hi] = v  # the queue functions read and write x directly
        _push(x, L, np.array((tx, ty, tz)))
        v = x[lo:hi].tolist()
    s, seg_len, v_goal, v_act = v[24], v[25], v[26], v[27]
    popped = False
    # Start the next segment when the current one is done.  The distance the nominal goal ran past
    # the end carries into the new segment (the code's circle-line restart: no jump, no stall).
    while s >= seg_len and x[L.count] > 0:
        over = s - seg_len
        cg = _pop(x, L).tolist()
        popped = True
        v[0], v[1], v[2] = v[3], v[4], v[5]  # lg <- cg
        v[3], v[4], v[5] = cg
        dx, dy, dz = cg[0] - v[0], cg[1] - v[1], cg[2] - v[2]
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        if length < 1e-9:
            v[6] = v[7] = v[8] = 0.0
            s, seg_len = 0.0, 0.0
            continue
        v[6], v[7], v[8] = dx / length, dy / length, dz / length
        seg_len = length
        s = min(over, length)
        v_goal = min(length / T_p, v_max)
        v[30] = 1.0
    # Speed ramp (Eq. 55 text): up by ramp*T per step until v_goal, down to v_goal at once.
    if v_act < v_goal:
        v_act = min(v_act + ramp * T, v_goal)
    else:
        v_act = v_goal
    step = v_act * T
    ngx, ngy, ngz = v[9], v[10], v[11]
    igx, igy, igz = v[12], v[13], v[14]
    dx, dy, dz = ngx - igx, ngy - igy, ngz - igz
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    # The nominal goal advances only while the instantaneous goal keeps up with it.
    if dist <= step + 1e-12 and s < seg_len:
        s = s + v_goal * T  # may run past the end (carried over to the next segment)
        a = min(s, seg_len)
        ngx, ngy, ngz = v[0] + a * v[6], v[1] + a * v[7], v[2] + a * v[8]
        dx, dy, dz = ngx - igx, ngy - igy, ngz - igz
        dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    # Eq. (54): p_i <- p_i + v_act T (p_d - p_i)/|p_d - p_i|, snapping when closer than a step.
    if dist <= step:
        igx, igy, igz = ngx, ngy, ngz
    else:
        k = step / dist
        igx, igy, igz = igx + k * dx, igy + k * dy, igz + k * dz
    b = 1.0 - filt
    v[18], v[19], v[20] = v[15], v[16], v[17]  # igf_prev <- igf
    v[15], v[16], v[17] = b * v[15] + filt * igx, b * v[16] + filt * igy, b * v[17] + filt * igz
    v[9], v[10], v[11] = ngx, ngy, ngz
    v[12], v[13], v[14] = igx, igy, igz
    v[24], v[25], v[26], v[27] = s, seg_len, v_goal, v_act
    if popped:  # the queue indices changed in x
        v[28], v[29] = float(x[L.head]), float(x[L.count])
    x[lo:hi] = v
