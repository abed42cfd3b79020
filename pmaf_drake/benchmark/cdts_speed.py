"""Time the 1 kHz kinematics path: ``evaluate_cdts`` (and DQ Robotics' equivalent if installed).

    python -m pmaf_drake.benchmark.cdts_speed [--calls 5000] [--seed 0]

Each call gets a different random joint vector near the start configuration (so nothing is
cached).  Prints median / p99 / mean in microseconds per call.  The DQ Robotics figure is the cost
of the calls the controller needs from it: relative pose, relative pose Jacobian, absolute pose
and absolute pose Jacobian (each re-runs the arms' FK inside DQ Robotics).
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

from pmaf_drake.cdts import CdtsEvaluator
from pmaf_drake.panda_kinematics import DH_A, DH_ALPHA, DH_D, PandaChain, LEFT_BASE, RIGHT_BASE, START_Q


def _time(fn, inputs):
    out = np.empty(len(inputs))
    clock = time.perf_counter_ns
    for i, q in enumerate(inputs):
        t0 = clock()
        fn(q)
        out[i] = clock() - t0
    return out * 1e-3


def _stats(name, us):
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--calls", type=int, default=5000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    inputs = list(START_Q + rng.uniform(-0.3, 0.3, size=(args.calls, 14)))
    warm = inputs[:200]

    print(f"numpy {np.__version__}, {os.cpu_count()} CPUs, load average "
          f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}, {args.calls} calls")
    ev = CdtsEvaluator()
    _time(ev.evaluate, warm)
    t_cdts = _time(ev.evaluate, inputs)
    _stats("evaluate_cdts (eager fields)", t_cdts)

    def with_ja(q):
        ev.evaluate(q).Ja
    _time(with_ja, warm)
    _stats("evaluate_cdts + exact Ja (8x14)", _time(with_ja, inputs))

    chain = PandaChain([LEFT_BASE, RIGHT_BASE])
    _time(chain.compute, warm)
    _stats("PandaChain.compute (both arms, FK + J_x)", _time(chain.compute, inputs))

    dqr = _dqrobotics_cdts()
    if dqr is None:
        print("dqrobotics not installed: no comparison")
        return
    _time(dqr, warm)
    t_dqr = _time(dqr, inputs)
    _stats("DQ Robotics xr, Jr, xa, Ja", t_dqr)
    print(f"ratio DQ Robotics / evaluate_cdts (median): {np.median(t_dqr) / np.median(t_cdts):.2f}")


if __name__ == "__main__":
    main()
