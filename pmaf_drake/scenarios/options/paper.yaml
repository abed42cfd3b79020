# The paper's settings of every field another option set changes, written out: the package's defaults
# follow the paper, so this set changes nothing on a scene that keeps them, and merged last it takes
# the paper's settings back from any other set (e.g. --options best_paper_criterion,paper).
description: The paper's settings of every field the other option sets change (the defaults, written out).
planner:
  reach_penalty: 0.0          # no reach-aware cost (reach_aware)
  w_reach: 0.0
  obstacle_lead_time: 0.0     # obstacles where they are predicted (obstacle_lead)
  gate: static                # the default gate (approaching_gate; docs/paper-map-planner.md)
controller:
  tray_acceleration_cap: 0.0  # no cap (tray_acceleration_cap)
  joint_limit_margin: 0.05    # the 5 % joint-limit band (narrow_joint_band)
  clearance_guard: false      # only the planner keeps the control sphere clear (control_sphere_guard, whole_body_guard)
  clearance_shapes: all
simulation:
  wait_for_tray: false        # the run ends 1 s after the plan reached the goal
