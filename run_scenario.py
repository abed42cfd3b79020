#!/usr/bin/env python3
"""Runs one pmaf-drake scenario and writes metrics, plots and a Meshcat replay.

    python run_scenario.py                                  # default scene (dual_arm_pick_and_place)
    python run_scenario.py --scenario_name dual_arm_dyn_1 --no-meshcat
    python run_scenario.py --scenario_file my.yaml --scenario_text '{planner: {kind: cf}}'
    python run_scenario.py --mode point_mass --scenario_name dual_arm_trap

Exit codes: 0 the run completed (whatever its success), 2 bad input, 1 internal error.
"""
from __future__ import annotations

import sys

from pmaf_drake.cli import main

if __name__ == "__main__":
    sys.exit(main())
