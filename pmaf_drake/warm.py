"""Compiles the numba kernels into their on-disk caches, so that the first run after an install is
as fast as the later ones (``install.sh`` runs this; ``python -m pmaf_drake.warm``).

A kernel is compiled the first time it is called with given argument types, and numba keeps the
machine code next to its source (``__pycache__/*.nbi``, ``*.nbc``). Short runs of the default scene
call every kernel a run uses: the planner's rollouts and cost (with and without the reach-aware
cost), the controller's step (with and without the clearance guard, on the plant and on kinematic
arms) and the point-mass loop.
"""
from __future__ import annotations

import sys
import time

# A scene that runs in every mode (the default scene lands, which needs full mode).
WARM_SCENARIO = "dual_arm_static_1"
# (mode, --scenario_text, --options) of the short runs; 0.3 s simulated calls every kernel once.
WARM_RUNS = (
    ("full", "{duration: 0.3}", None),
    ("full", "{duration: 0.3}", "best_paper_criterion"),
    ("kinematic", "{duration: 0.3}", "whole_body_guard"),
    ("point_mass", "{duration: 0.3}", None),
)


def main() -> int:
    from pmaf_drake.runner import run
    from pmaf_drake.scenario import load_scenario, overlay_text

    t0 = time.perf_counter()
    for mode, text, options in WARM_RUNS:
        run(load_scenario(name=WARM_SCENARIO, text=overlay_text(options, text)), mode=mode, plots=False)
    print(f"compiled the kernels in {time.perf_counter() - t0:.0f} s (cached for every later run)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
