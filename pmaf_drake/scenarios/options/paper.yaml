# The paper's settings and the authors' simulation: the planner guards the 5 cm control sphere only, the controller's commands are not shaped to the Panda's limits, and a run ends 1 s after the planner's point arrives (Tables III and IV are reproduced with it; docs/task-success.md).
#   run_scenario.py --options paper ...
#   python -m pmaf_drake.benchmark run --options paper ...
planner:
  reach_penalty: 0.0          # no reach-aware cost
  w_reach: 0.0
  obstacle_lead_time: 0.0     # obstacles where they are, not 0.15 s ahead
  gate: static                # the goal gate keeps the fields of moving obstacles
controller:
  command_limits: false       # the command stream is not shaped to the Panda's limits
  clearance_guard: false      # no whole-body clearance guard
  yaw_gain: 2.0
  yaw_max_rate: 0.5
  tray_acceleration_cap: 0.0  # no cap on the commanded tray acceleration
  joint_limit_margin: 0.05
simulation:
  wait_for_tray: false        # the run ends 1 s after the planner's point reached the goal
