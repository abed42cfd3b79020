"""Cost of the SLAC systems per 1 kHz tick (isolated: fixed inputs, no simulation around them).

    python -m pmaf_drake.sim.landing_bench [--n 2000]

Prints median / p99 in µs for: WrenchEstimator (both arms + Eq. 50, one output evaluation),
Slac discrete update in IDLE and in ALIGN (admittance active). Numbers inside a running simulation
are typically a few times higher (platform notes).
"""
import argparse
import time

import numpy as np


def _stats(ts):
    ts = np.asarray(ts) * 1e6
    return f"median {np.median(ts):7.1f} µs   p99 {np.percentile(ts, 99):7.1f} µs"


def main(argv=None):
    from pydrake.systems.framework import DiagramBuilder

    from pmaf_drake.robot import START_Q_LEFT, START_Q_RIGHT
    from pmaf_drake.scene import add_dual_panda_scene, add_plant
    from pmaf_drake.slac import landing as L
    from pmaf_drake.slac.config import LandingConfig
    from pmaf_drake.systems.slac import Slac
    from pmaf_drake.systems.wrench_estimator import WrenchEstimator

    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=2000)
    n = ap.parse_args(argv).n
    builder = DiagramBuilder()
    plant, _ = add_plant(builder)
    scene = add_dual_panda_scene(plant)
    rng = np.random.default_rng(0)

    est = WrenchEstimator(plant, {"left": scene.left, "right": scene.right})
    ec = est.CreateDefaultContext()
    port = est.GetOutputPort("combined_wrench")
    ts = []
    for _ in range(n):
        est.GetInputPort("left_state").FixValue(ec, np.r_[START_Q_LEFT, rng.normal(scale=0.01, size=7)])
        est.GetInputPort("right_state").FixValue(ec, np.r_[START_Q_RIGHT, rng.normal(scale=0.01, size=7)])
        est.GetInputPort("left_actuation").FixValue(ec, rng.normal(size=7))
        est.GetInputPort("right_actuation").FixValue(ec, rng.normal(size=7))
        t0 = time.perf_counter()
        port.Eval(ec)
        ts.append(time.perf_counter() - t0)
    print("WrenchEstimator (2 arms + Eq. 50):", _stats(ts))

    for mode in (L.Mode.IDLE, L.Mode.ALIGN):
        slac = Slac(plant, LandingConfig(), scene.left, scene.right)
        sc = slac.CreateDefaultContext()
        slac.GetInputPort("combined_wrench").FixValue(sc, np.r_[0, 0, 20.0, 2.0, 0, 0])
        slac.GetInputPort("left_state").FixValue(sc, np.r_[START_Q_LEFT, np.zeros(7)])
        slac.GetInputPort("right_state").FixValue(sc, np.r_[START_Q_RIGHT, np.zeros(7)])
        ts = []
        for k in range(n):
            x = sc.get_discrete_state(0).value().copy()
            x[L.MODE] = mode
            x[L.T_CONTACT] = 0.0
            sc.SetDiscreteState(0, x)
            sc.SetTime(k * 1e-3)
            state = slac.AllocateDiscreteVariables()
            t0 = time.perf_counter()
            slac.CalcForcedDiscreteVariableUpdate(sc, state)
            ts.append(time.perf_counter() - t0)
        print(f"Slac update, mode {mode.name:9s}:", _stats(ts))


if __name__ == "__main__":
    main()
