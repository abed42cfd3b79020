"""Time the whole-body clearance guard's filter (`control/clearance.py`), compiled and numpy.

    python -m pmaf_drake.benchmark.guard_speed [--calls 3000]

Two cases at the start joints, three obstacles each: ``far`` (none within the guard's activation
distance: the bounding test only) and ``near`` (a sphere falling onto the cup at 0.1 m/s, so the
barrier binds and the QP runs). The backends are interleaved call by call, so both see the same
load. Prints median / p99 in microseconds per call; ``bench()`` returns them as a dict.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from pmaf_drake.control.clearance import ClearanceGuard
from pmaf_drake.robot import Q_MAX, Q_MIN, START_Q
from pmaf_drake.control.kinematics import fk_points


def _obstacle(c, r, v=(0.0, 0.0, 0.0)):
    return np.r_[c, [r, r, r], v, 1.0]


def cases():
    pl, pr, _, _ = fk_points(START_Q)
    pa = 0.5 * (pl + pr)
    far = np.array([_obstacle((0.5, 0.0, 1.5), 0.1), _obstacle((-0.5, 0.0, 1.5), 0.1),
                    _obstacle((0.0, 0.3, 1.6), 0.1)])
    near = far.copy()
    near[0] = _obstacle(pa + np.array([0.0, 0.0, 0.17]), 0.1, (0.0, 0.0, -0.1))
    return {"far": far, "near": near}


def bench(calls: int = 3000) -> dict:
    from pmaf_drake.scene import robot_collision_primitives

    prim = robot_collision_primitives(START_Q[:7], START_Q[7:], control_sphere_radius=0.05)
    qmin, qmax = np.r_[Q_MIN, Q_MIN], np.r_[Q_MAX, Q_MAX]
    guards = {b: ClearanceGuard(prim, backend=b) for b in ("numba", "numpy")}
    qd = np.zeros(14)
    out = {}
    clock = time.perf_counter_ns
    for name, obs in cases().items():
        times = {b: np.empty(calls) for b in guards}
        bound = {}
        for b, g in guards.items():
            bound[b] = g.filter(START_Q, qd, obs, qmin, qmax, 0.001)[1]  # warm-up (compilation)
        for i in range(calls):
            for b, g in guards.items():
                t0 = clock()
                g.filter(START_Q, qd, obs, qmin, qmax, 0.001)
                times[b][i] = clock() - t0
        for b in guards:
            us = times[b] * 1e-3
            out[f"{name}/{b}"] = {"median": float(np.median(us)), "p99": float(np.percentile(us, 99)),
                                  "bound_pairs": int(bound[b])}
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=3000)
    args = ap.parse_args(argv)
    for key, v in bench(args.calls).items():
        print(f"{key:14s} median {v['median']:8.1f} us   p99 {v['p99']:8.1f} us   pairs bound {v['bound_pairs']}")


if __name__ == "__main__":
    main()
