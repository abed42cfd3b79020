# Paper Fig. 9a / 10 (Dual Arm Static 1): two walls of spheres, a 0.1 m passage between the rows of the second wall.
# Obstacles and gains: the authors' task file (docs/authors-code.md, "Task files").
name: dual_arm_static_1
description: 'Paper Fig. 9a / 10 (Dual Arm Static 1): two walls of spheres, a 0.1 m passage between the rows of
  the second wall.'
duration: 40.0
goal:
  position: [0.5, 0.0, 0.7]
obstacles:
- center: [0.125, 0.0, 1.0]
  radii: [0.1, 0.1, 0.1]
- center: [0.125, 0.125, 1.0]
  radii: [0.1, 0.1, 0.1]
- center: [0.125, -0.125, 1.0]
  radii: [0.1, 0.1, 0.1]
- center: [0.125, 0.0, 0.7]
  radii: [0.1, 0.1, 0.1]
- center: [0.125, 0.125, 0.7]
  radii: [0.1, 0.1, 0.1]
- center: [0.125, -0.125, 0.7]
  radii: [0.1, 0.1, 0.1]
- center: [-0.35, 0.0, 0.6]
  radii: [0.1, 0.1, 0.1]
- center: [-0.35, 0.125, 0.6]
  radii: [0.1, 0.1, 0.1]
- center: [-0.35, -0.125, 0.6]
  radii: [0.1, 0.1, 0.1]
planner:
  kind: cfp
  k_attr: 4.0
  k_circ: 0.025
  k_repel: 0.08
  k_damp: 3.0
  detect_shell_radius: 0.35
  v_max: 0.2
  approach_dist: 0.25
  max_pred_steps: 1500
  w_goal_dist: 100.0
  w_path_len: 10.0
  w_safe_dist: 0.001
  w_workspace: 1.0
  workspace_limits: [1.0, -1.0, 0.3, -0.3, 1.1, 0.2]
# Where a camera sees all nine markers (perception: {source: camera}; an addition of ours, the
# authors' scenes have no camera; docs/perception.md, "Static scenes"): behind the robots and
# above, 8 cm markers, 1280 x 960. Unused with the default ground truth.
perception:
  camera_position: [-2.2, 0.0, 1.6]
  camera_target: [-0.1, 0.0, 0.7]
  marker_size: 0.08
  image_width: 1280
  image_height: 960
