# The paper's settings and the authors' simulation, for every field the shipped defaults change:
# the planner guards the control point's 5 cm sphere only, the controller's commands are not shaped
# to the Panda's limits, nothing guards the whole body, and a run ends 1 s after the planner's point
# arrived. Merged last it takes the paper's settings back from any other set
# (e.g. --options best_paper_criterion,paper); merged first, the other sets add to the paper
# (--options paper,best_paper_criterion: the old best rows). docs/task-success-control.md.
description: The paper's settings (Tables III and IV are reproduced with them); the shipped defaults add the task-success extensions.
planner:
  reach_penalty: 0.0          # no reach-aware cost (reach_aware)
  w_reach: 0.0
  obstacle_lead_time: 0.0     # obstacles where they are predicted (obstacle_lead)
  gate: static                # the goal gate keeps the fields of moving obstacles (approaching_gate)
controller:
  command_limits: false       # the command stream not shaped to the Panda's limits
  clearance_guard: false      # only the planner keeps the control sphere clear (control_sphere_guard, whole_body_guard)
  clearance_shapes: all
  yaw_gain: 2.0               # the tray's yaw held gently
  yaw_max_rate: 0.5
  tray_acceleration_cap: 0.0  # no cap (tray_acceleration_cap)
  joint_limit_margin: 0.05    # the 5 % joint-limit band (narrow_joint_band)
  joint_limit_hold: true      # joints held at their band while the joint-limit task is active
simulation:
  wait_for_tray: false        # the run ends 1 s after the plan reached the goal
