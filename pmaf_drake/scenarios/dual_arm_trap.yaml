# Paper Fig. 9c (Dual Arm Static 3, trap): a cup of spheres opening toward the start.
# Obstacles and gains: the authors' task file (docs/authors-code.md, "Task files").
name: dual_arm_trap
description: 'Paper Fig. 9c (Dual Arm Static 3, trap): a cup of spheres opening toward the start.'
duration: 40.0
goal:
  position: [0.5, 0.0, 0.7]
obstacles:
- center: [0.0, 0.0, 0.7]
  radii: [0.1, 0.1, 0.1]
- center: [0.0, 0.15, 0.7]
  radii: [0.1, 0.1, 0.1]
- center: [0.0, -0.15, 0.7]
  radii: [0.1, 0.1, 0.1]
- center: [0.0, 0.0, 0.55]
  radii: [0.1, 0.1, 0.1]
- center: [0.0, 0.15, 0.55]
  radii: [0.1, 0.1, 0.1]
- center: [0.0, -0.15, 0.55]
  radii: [0.1, 0.1, 0.1]
- center: [0.0, 0.0, 0.4]
  radii: [0.1, 0.1, 0.1]
- center: [0.0, 0.15, 0.4]
  radii: [0.1, 0.1, 0.1]
- center: [0.0, -0.15, 0.4]
  radii: [0.1, 0.1, 0.1]
- center: [-0.1, 0.0, 0.35]
  radii: [0.1, 0.1, 0.1]
- center: [-0.1, 0.15, 0.35]
  radii: [0.1, 0.1, 0.1]
- center: [-0.1, -0.15, 0.35]
  radii: [0.1, 0.1, 0.1]
- center: [-0.2, 0.0, 0.3]
  radii: [0.1, 0.1, 0.1]
- center: [-0.2, 0.15, 0.3]
  radii: [0.1, 0.1, 0.1]
- center: [-0.2, -0.15, 0.3]
  radii: [0.1, 0.1, 0.1]
- center: [-0.1, 0.0, 0.75]
  radii: [0.1, 0.1, 0.1]
- center: [-0.1, 0.15, 0.75]
  radii: [0.1, 0.1, 0.1]
- center: [-0.1, -0.15, 0.75]
  radii: [0.1, 0.1, 0.1]
- center: [-0.2, 0.0, 0.8]
  radii: [0.1, 0.1, 0.1]
- center: [-0.2, 0.15, 0.8]
  radii: [0.1, 0.1, 0.1]
- center: [-0.2, -0.15, 0.8]
  radii: [0.1, 0.1, 0.1]
planner:
  kind: cfp
  k_attr: 4.0
  k_circ: 0.00125
  k_repel: 0.08
  k_damp: 2.0
  detect_shell_radius: 0.35
  v_max: 0.2
  approach_dist: 0.25
  max_pred_steps: 1500
  w_goal_dist: 100.0
  w_path_len: 10.0
  w_safe_dist: 0.1
  w_workspace: 10.0
  workspace_limits: [1.3, -1.3, 0.15, -0.15, 1.4, 0.1]
