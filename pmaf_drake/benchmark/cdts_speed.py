"""Time the 1 kHz kinematics path: ``evaluate_cdts`` (and DQ Robotics' equivalent if installed).

    python -m pmaf_drake.benchmark.cdts_speed [--calls 5000] [--seed 0]

Each call gets a different random joint vector near the start configuration (so nothing is
cached).  The functions are interleaved (each input goes through all of them in turn), so they
all see the same load on a shared machine and their ratio is meaningful even when the absolute
numbers move.  Prints median / p99 / mean in microseconds per call.  ``bench()`` returns the same
as a dict (used by ``pmaf_drake.benchmark.perf``).  The DQ Robotics figure is the cost
of the calls the controller needs from it: relative pose, relative pose Jacobian, absolute pose
and absolute pose Jacobian (each re-runs the arms' FK inside DQ Robotics).
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

from pmaf_drake.cdts import CdtsEvaluator
from pmaf_drake.robot import DH_A, DH_ALPHA, DH_D, START_Q
from pmaf_drake.panda_kinematics import PandaChain, LEFT_BASE, RIGHT_BASE


def _time(fn, inputs):
    """Per-call wall times (us) of fn over inputs."""
    out = np.empty(len(inputs))
    clock = time.perf_counter_ns
    for i, q in enumerate(inputs):
        t0 = clock()
        fn(q)
        out[i] = clock() - t0
    return out * 1e-3


def _summary(us):
    return {"median": float(np.median(us)), "p99": float(np.percentile(us, 99)),
            "mean": float(np.mean(us)), "n": int(len(us))}


def _print(name, us):
    print(f"{name:<44s} median {np.median(us):7.1f} us   p99 {np.percentile(us, 99):7.1f} us"
          f"   mean {us.mean():7.1f} us")


def _dqrobotics_cdts():
    try:
        import dqrobotics as dqr
        from dqrobotics.robot_modeling import DQ_CooperativeDualTaskSpace, DQ_SerialManipulatorMDH
    except ImportError:
        return None

    def arm(y, yaw):
        robot = DQ_SerialManipulatorMDH(np.array([np.zeros(7), DH_D, DH_A, DH_ALPHA, np.zeros(7)]))
        r = dqr.DQ([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
        base = r + 0.5 * dqr.E_ * dqr.DQ([0, -0.035, y, 0.07]) * r
        robot.set_reference_frame(base)
        robot.set_base_frame(base)
        return robot

    # DQ_CooperativeDualTaskSpace does not keep its robots alive: hold them here (else segfault)
    robots = (arm(-0.75, np.pi / 2), arm(0.75, -np.pi / 2))
    coop = DQ_CooperativeDualTaskSpace(*robots)

    def f(q, _keep=robots):
        coop.relative_pose(q)
        coop.relative_pose_jacobian(q)
        coop.absolute_pose(q)
        coop.absolute_pose_jacobian(q)
    return f


DQR = "DQ Robotics xr, Jr, xa, Ja"
OURS = "evaluate_cdts (eager fields)"


def bench(calls: int = 5000, seed: int = 0) -> dict:
    """Interleaved timing: each input goes through every function in turn, so all of them see the
    same machine load (the machine is shared).  Returns per-function samples (us) and summaries."""
    rng = np.random.default_rng(seed)
    inputs = list(START_Q + rng.uniform(-0.3, 0.3, size=(calls, 14)))
    ev = CdtsEvaluator()

    def with_ja(q):
        return ev.evaluate(q).Ja

    chain = PandaChain([LEFT_BASE, RIGHT_BASE])
    fns = {OURS: ev.evaluate,
           "evaluate_cdts + exact Ja (8x14)": with_ja,
           "PandaChain.compute (both arms, FK + J_x)": chain.compute}
    dqr = _dqrobotics_cdts()
    if dqr is not None:
        fns[DQR] = dqr
    times = {name: np.empty(len(inputs)) for name in fns}
    clock = time.perf_counter_ns
    for q in inputs[:200]:
        for fn in fns.values():
            fn(q)
    for i, q in enumerate(inputs):
        for name, fn in fns.items():
            t0 = clock()
            fn(q)
            times[name][i] = (clock() - t0) * 1e-3
    out = {"samples_us": times, "load_average": os.getloadavg(),
           "cdts_us": _summary(times[OURS]),
           "functions": {name: _summary(us) for name, us in times.items()}}
    if dqr is None:
        out["todo_ratio"] = "dqrobotics not installed: no ratio"
    else:
        out["dqrobotics_us"] = _summary(times[DQR])
        out["ratio_median"] = float(np.median(times[DQR]) / np.median(times[OURS]))
        out["ratio_p99"] = float(np.percentile(times[DQR], 99) / np.percentile(times[OURS], 99))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--calls", type=int, default=5000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    load = os.getloadavg()
    res = bench(args.calls, args.seed)
    print(f"numpy {np.__version__}, {os.cpu_count()} CPUs, load average "
          f"{', '.join(f'{x:.2f}' for x in load)}, {args.calls} calls (interleaved)")
    for name, us in res["samples_us"].items():
        _print(name, us)
    if "ratio_median" in res:
        print(f"ratio DQ Robotics / evaluate_cdts (median): {res['ratio_median']:.2f}")
    else:
        print("dqrobotics not installed: no comparison")


if __name__ == "__main__":
    main()
