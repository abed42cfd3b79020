"""A command stream a real Panda accepts: the commanded joint velocity shaped to the published
velocity, acceleration and jerk limits and to the joint ranges, at every control step.

libfranka refuses (and the robot stops with a reflex error on) a joint command whose finite
differences exceed the limits of `pmaf_drake.robot` (QD_MAX, QDD_MAX, QDDD_MAX) or that leaves the
joint range. The task-priority step (CoSTP) knows none of this: its dead-beat corrections, its task
switches and its last-resort clamp at the joint limits change q̇ by far more than the 15 mm/s per
millisecond a Panda joint accepts. :func:`shape_joint_velocity` turns the step's q̇ into the nearest
command that a Panda accepts, in two stages:

1. **Uniform stage** (keeps the direction and so the task priorities): the target q̇* is scaled down
   uniformly into the velocity limits, its change from the last command uniformly into the
   acceleration limits (a*), and the commanded acceleration then moves along the segment from last
   step's acceleration a₋ toward a*, a = a₋ + s (a* − a₋), with the largest s ∈ [0, 1] for which
   every joint keeps its jerk |a − a₋| ≤ J T. Both ends of the segment lie in the acceleration box
   and are accelerations toward velocities of the same task stack, so the shaped command slows the
   tasks without tearing the tray from the hands.
2. **Per-joint stage** (safety): a joint whose velocity would run past its box, counting the
   velocity a²/(2J) gained while its acceleration ramps down, gets its acceleration clipped on its
   own (as libfranka's own rate limiter does), inside its jerk and acceleration bounds.

Braking speed toward a range limit: a joint at distance g from its limit may move toward it at
most sqrt(2 b (g − r)), b = BRAKE_SHARE·A, where r = 2 |v| A / J covers the distance run while the
acceleration ramps to −b, so that it stops at the limit instead of at a clamp (a clamp is an
infinite acceleration). All limits are applied at ``fraction`` of their published value, so that
rounding and the plant's discretisation stay inside them.

The compiled function is the one every run uses; the same code runs uncompiled (numba missing or
disabled) with identical results, and the tests check it against hand-worked cases.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pmaf_drake.backend import njit
from pmaf_drake.robot import QD_MAX, QDD_MAX, QDDD_MAX

#: share of the acceleration limit a joint brakes with toward its range limit (the rest is kept for
#: the tasks and for the ramp of the jerk limit)
BRAKE_SHARE = 0.8
#: rad kept between a braked joint's stop and its range limit
STOP_MARGIN = 0.002


@dataclass(frozen=True)
class CommandLimits:
    """Per-joint limits (14 values each, [left, right]) at ``fraction`` of the Panda's published
    ones, and the range the joints must stay in."""

    v: np.ndarray
    a: np.ndarray
    j: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    T: float

    @classmethod
    def panda(cls, q_min, q_max, T: float, fraction: float = 0.95) -> "CommandLimits":
        if not 0.0 < fraction <= 1.0:
            raise ValueError(f"command limit fraction must be in (0, 1], got {fraction}")
        two = lambda x: np.r_[x, x].astype(float) * fraction  # noqa: E731
        return cls(two(QD_MAX), two(QDD_MAX), two(QDDD_MAX), np.resize(np.asarray(q_min, float), 14),
                   np.resize(np.asarray(q_max, float), 14), float(T))


@njit
def shape_joint_velocity(qd_target, q, qd_prev, a_prev, v_lim, a_lim, j_lim, q_min, q_max, T,
                         out_qd, out_a):
    """Shape the target joint velocity ``qd_target`` (from joints ``q`` whose last command was
    ``qd_prev`` reached with acceleration ``a_prev``) into ``out_qd`` and its acceleration
    ``out_a`` (see the module docstring). Returns the uniform stage's overall factor on the
    acceleration's move (1: the target reached in this step; the per-joint stage may still have
    acted on a braking joint)."""
    n = qd_target.shape[0]
    # --- the velocity box: the limit and the braking speed toward each range limit ---
    lo = np.empty(n)
    hi = np.empty(n)
    brake = np.zeros(n, dtype=np.bool_)
    k = 1.0
    for i in range(n):
        b = BRAKE_SHARE * a_lim[i]
        r = 2.0 * abs(qd_prev[i]) * a_lim[i] / j_lim[i]
        g_hi = q_max[i] - STOP_MARGIN - q[i] - r
        g_lo = q[i] - q_min[i] - STOP_MARGIN - r
        cap_hi = math.sqrt(2.0 * b * g_hi) if g_hi > 0.0 else 0.0
        cap_lo = math.sqrt(2.0 * b * g_lo) if g_lo > 0.0 else 0.0
        hi[i] = min(v_lim[i], cap_hi)
        lo[i] = -min(v_lim[i], cap_lo)
        v = qd_target[i]
        # a joint braking toward its range limit is shaped on its own (it must not stop the rest)
        if (cap_hi < v_lim[i] and (v > cap_hi or qd_prev[i] > cap_hi)) or \
                (cap_lo < v_lim[i] and (v < -cap_lo or qd_prev[i] < -cap_lo)):
            brake[i] = True
        elif v > v_lim[i]:
            k = min(k, v_lim[i] / v)
        elif v < -v_lim[i]:
            k = min(k, -v_lim[i] / v)
    # --- uniform stage: the velocity change scaled into the acceleration box, then the
    # acceleration moved from a_prev toward it, a = a_prev + s (a* - a_prev), within the jerk bound
    a_t = np.empty(n)
    m = 1.0
    for i in range(n):
        a_t[i] = (k * qd_target[i] - qd_prev[i]) / T
        if not brake[i]:
            m = max(m, abs(a_t[i]) / a_lim[i])
    s = 1.0
    for i in range(n):
        if brake[i]:
            continue
        a_t[i] /= m
        d = abs(a_t[i] - a_prev[i])
        jt = j_lim[i] * T
        if d > jt:
            s = min(s, jt / d)
    # --- per-joint stage: velocity kept brakeable inside the box ---
    for i in range(n):
        v0 = qd_prev[i]
        if brake[i]:
            a = (min(max(k * qd_target[i], lo[i]), hi[i]) - v0) / T
        else:
            a = a_prev[i] + s * (a_t[i] - a_prev[i])
        jt = j_lim[i] * T
        a_lo = max(-a_lim[i], a_prev[i] - jt)
        a_hi = min(a_lim[i], a_prev[i] + jt)
        J = j_lim[i]
        # largest a with v0 + a T + a²/(2J) <= hi (a > 0), smallest with v0 + a T - a²/(2J) >= lo
        room = hi[i] - v0
        if room >= 0.0:
            av_hi = J * (-T + math.sqrt(T * T + 2.0 * room / J))
        else:
            av_hi = room / T
        room = v0 - lo[i]
        if room >= 0.0:
            av_lo = -J * (-T + math.sqrt(T * T + 2.0 * room / J))
        else:
            av_lo = -room / T
        if a > av_hi:
            a = av_hi
        if a < av_lo:
            a = av_lo
        # the hardware's jerk and acceleration bounds come first
        if a > a_hi:
            a = a_hi
        if a < a_lo:
            a = a_lo
        out_a[i] = a
        out_qd[i] = v0 + a * T
    return s / m
