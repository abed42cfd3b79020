# The four options and a narrower joint-limit band: the best full-mode rows of docs/benchmark.md
# (seed 0: 98 % success, seed 1: 92 %, seed 2: 99 %; the defaults: 79 / 66 / 72 %); all six shipped
# scenes end at the goal with the cup kept (docs/planner.md, "Reach-aware cost").
#   run_scenario.py --options five_options ...
#   python -m pmaf_drake.benchmark run --options five_options ...
# Not the default: none of it is the paper's method, and it is short of 97 % on seed 1.
planner:
  reach_penalty: 1000.0
  w_reach: 100.0
  obstacle_lead_time: 0.15
  gate: approaching
controller:
  tray_acceleration_cap: 3.0
  joint_limit_margin: 0.02    # the joint-limit task activates within 2 % (default 5 %) of a limit
