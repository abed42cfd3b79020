# best_paper_criterion's planner and controller options with the whole-body guard in place of the
# control-sphere guard: no part of the arms, the tray or the cup may touch an obstacle
# (docs/contact-free.md).
description: The carrying options with the whole-body clearance guard (nothing may touch an obstacle).
include: [reach_aware, obstacle_lead, approaching_gate, tray_acceleration_cap, narrow_joint_band, whole_body_guard]
