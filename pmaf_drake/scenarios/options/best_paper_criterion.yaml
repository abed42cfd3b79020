# The options that best meet the paper's success criterion in full mode (goal reached, cup kept, no
# obstacle inside the control sphere): the planner plans what the arms can follow, sees the obstacles
# ahead, keeps the fields of approaching ones, and the controller caps the tray's acceleration, uses a
# narrower joint-limit band and guards the control sphere (docs/benchmark.md, "The control-sphere guard").
# None of it is the paper's method.
description: All planner and controller options that best meet the paper's success criterion in full mode.
include: [reach_aware, obstacle_lead, approaching_gate, tray_acceleration_cap, narrow_joint_band, control_sphere_guard]
