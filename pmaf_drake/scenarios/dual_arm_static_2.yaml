# Paper Fig. 9b (Dual Arm Static 2): two pairs of overlapping spheres.
# Obstacles and gains: the authors' task file (docs/authors-code.md, "Task files").
name: dual_arm_static_2
description: 'Paper Fig. 9b (Dual Arm Static 2): two pairs of overlapping spheres.'
duration: 40.0
goal:
  position: [0.5, 0.0, 0.7]
obstacles:
- center: [-0.25, 0, 0.7]
  radii: [0.16, 0.16, 0.16]
- center: [-0.25, 0, 0.5]
  radii: [0.16, 0.16, 0.16]
- center: [0.2, 0, 0.85]
  radii: [0.1, 0.1, 0.1]
- center: [0.2, 0, 0.98]
  radii: [0.1, 0.1, 0.1]
planner:
  kind: cfp
  k_attr: 4.0
  k_circ: 0.01
  k_repel: 0.08
  k_damp: 2.0
  detect_shell_radius: 0.25
  v_max: 0.2
  approach_dist: 0.25
  max_pred_steps: 1500
  w_goal_dist: 100.0
  w_path_len: 10.0
  w_safe_dist: 0.001
  w_workspace: 10.0
  workspace_limits: [1.0, -1.0, 0.1, -0.1, 1.4, 0.2]
# Where a camera sees all four markers (perception: {source: camera}; an addition of ours, the
# authors' scenes have no camera; docs/perception.md, "Static scenes"): the default place, 8 cm
# markers, 1280 x 960. Unused with the default ground truth.
perception:
  marker_size: 0.08
  image_width: 1280
  image_height: 960
