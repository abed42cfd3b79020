# Authors' example 3 of the random dynamic set (Table III): a moving two-sphere barrier and a third sphere.
# Obstacles and gains: the authors' task file (docs/authors-code.md, "Task files").
name: dual_arm_dyn_3
description: 'Authors'' example 3 of the random dynamic set (Table III): a moving two-sphere barrier and a third
  sphere.'
duration: 40.0
goal:
  position: [0.5, 0.0, 0.8]
obstacles:
- center: [0.2, 0.0, 1.2]
  radii: [0.2, 0.2, 0.2]
  velocity: [-0.05, 0.0, 0.0]
- center: [0.2, 0.0, 0.6]
  radii: [0.225, 0.225, 0.225]
  velocity: [-0.05, 0.0, 0.0]
- center: [1.1, 0.0, 0.1]
  radii: [0.1, 0.1, 0.1]
  velocity: [-0.1, 0.0, 0.08]
planner:
  kind: cfp
  k_attr: 4.0
  k_circ: 0.015
  k_repel: 0.08
  k_damp: 4.0
  detect_shell_radius: 0.35
  v_max: 0.2
  approach_dist: 0.25
  max_pred_steps: 1500
  w_goal_dist: 100.0
  w_path_len: 10.0
  w_safe_dist: 0.001
  w_workspace: 1.0
  workspace_limits: [1.0, -1.0, 0.3, -0.3, 1.1, 0.2]
