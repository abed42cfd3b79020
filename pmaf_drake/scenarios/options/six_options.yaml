# The five options and a clearance guard on the paper's control sphere alone (docs/contact-free.md,
# "The whole-body clearance guard", clearance_shapes): the controller keeps the tray's 5 cm control
# sphere out of every obstacle even where the tray lags a plan the arms cannot follow, and leaves
# the rest of the body to the planner, as the paper does. Full mode, 100 generated scenes: 100 %
# success (seed 0), 98 % (seed 1), 99 % (seed 2); five_options 98 / 92 / 99 %, the defaults
# 79 / 66 / 72 % (docs/benchmark.md, "The control-sphere guard").
#   run_scenario.py --options six_options ...
#   python -m pmaf_drake.benchmark run --options six_options ...
# Not the default: none of it is the paper's method.
planner:
  reach_penalty: 1000.0
  w_reach: 100.0
  obstacle_lead_time: 0.15
  gate: approaching
controller:
  tray_acceleration_cap: 3.0
  joint_limit_margin: 0.02        # the joint-limit task activates within 2 % (default 5 %) of a limit
  clearance_guard: true
  clearance_shapes: control_sphere  # the guard's barrier on the control sphere only
