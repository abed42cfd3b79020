"""Real-time factor of the dual-arm scene holding still (joint PD + gravity feed-forward).

    python models/tools/bench_hold.py [sim_seconds=10] [repeats=3]

Prints the wall time and real-time factor of each run, their median, and the cost of one
GravityFeedforward evaluation.
"""

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))

import numpy as np  # noqa: E402
from pydrake.systems.analysis import Simulator  # noqa: E402

from test_scene import build_hold_diagram  # noqa: E402


def main():
    duration = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    diagram, plant, h = build_hold_diagram()
    rtfs = []
    for _ in range(repeats):
        simulator = Simulator(diagram)
        simulator.Initialize()
        t0 = time.perf_counter()
        simulator.AdvanceTo(duration)
        wall = time.perf_counter() - t0
        rtfs.append(duration / wall)
        print(f"simulated {duration:.1f} s in {wall:.2f} s: real-time factor {duration / wall:.2f}")
    print(f"median real-time factor {statistics.median(rtfs):.2f} over {repeats} runs")

    ff = diagram.GetSubsystemByName("gravity")
    context = ff.CreateDefaultContext()
    x = plant.GetPositionsAndVelocities(plant.CreateDefaultContext())
    port = ff.GetInputPort("plant_state")
    out = ff.GetOutputPort("left_actuation")
    times = []
    for i in range(2000):
        x[0] += 1e-9  # invalidate the cache
        port.FixValue(context, x)
        t0 = time.perf_counter()
        out.Eval(context)
        times.append(time.perf_counter() - t0)
    t = np.array(times) * 1e6
    print(f"GravityFeedforward evaluation: median {np.median(t):.1f} us, p99 {np.percentile(t, 99):.1f} us")


if __name__ == "__main__":
    main()
