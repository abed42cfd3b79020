# The four options and a narrower joint-limit band: the best full-mode rows of the README
# (seed 0: 99 % success, seed 1: 92 %, seed 2: 98 %; the defaults: 79 / 66 / 72 %).
#   run_scenario.py --options five_options ...
#   python -m pmaf_drake.benchmark run --options five_options ...
# Not the default: with it dual_arm_dyn_2 loses its cup (README, "A narrower joint-limit band").
planner:
  reach_penalty: 1000.0
  w_reach: 100.0
  obstacle_lead_time: 0.15
  gate: approaching
controller:
  tray_acceleration_cap: 3.0
  joint_limit_margin: 0.02    # the joint-limit task activates within 2 % (default 5 %) of a limit
