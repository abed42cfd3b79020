# Obstacles seen ahead of time: the planner plans against every obstacle advanced by its velocity
# times 0.15 s, because the robot passes each point of the plan that much later than the plan did
# (the lock-step lead, planner.max_lead / planner.v_max; docs/planner.md). Full and kinematic mode
# only: in point-mass mode the plan is the robot.
description: Planner plans against the obstacles 0.15 s ahead (the robot lags the plan by that much).
planner:
  obstacle_lead_time: 0.15    # s
