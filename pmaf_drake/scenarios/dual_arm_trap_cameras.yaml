# The trap (dual_arm_trap: paper Fig. 9c, the same obstacles, goal and gains) with its obstacles seen
# by three cameras instead of given (an addition of ours; docs/perception.md, "The trap's camera
# set"). The 21 spheres overlap in a 3 x 7 cup, so no one side shows them all: the front camera sees
# the wall's nine, the one above and in front the upper row's and the wall top's, the one above and
# behind (off the y = 0 plane, past the upper row) the lower row's. Every sphere carries one 8 cm
# marker per camera, facing it (marker_faces: each_camera; 21 x 3 ids from DICT_4X4_100).
name: dual_arm_trap_cameras
description: 'The trap (paper Fig. 9c) with its obstacles seen by three cameras (perception.cameras, a marker per camera on every sphere).'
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
perception:
  source: camera
  marker_size: 0.08
  marker_faces: each_camera
  marker_dictionary: DICT_4X4_100
  cameras:
  - {camera_position: [2.0, 0.0, 0.55], camera_target: [0.0, 0.0, 0.55], fov_x_deg: 30.0, rate_hz: 10.0}
  - {camera_position: [0.8, 0.0, 2.5], camera_target: [-0.1, 0.0, 0.75], fov_x_deg: 30.0, rate_hz: 10.0}
  - {camera_position: [-1.5, 0.4, 2.4], camera_target: [-0.15, 0.0, 0.35], fov_x_deg: 30.0, rate_hz: 10.0}
