# The paper's whole task (§X): carry the tray past a static obstacle and one brought in midway, seen
# by a camera only, then land by touch on a surface tilted 12° (unknown to the controller) and release.
name: dual_arm_pick_and_place
description: 'The paper''s whole task (§X): carry past a static and a late moving obstacle seen by a camera, land
  on a surface tilted 12° (unknown to the controller) and release.'
duration: 40.0
goal:
  position: [0.40, 0.0, 0.578]
obstacles:
# static, on the table below the route
- center: [-0.30, 0.0, 0.40]
  radii: [0.1, 0.1, 0.1]
# brought in at 2 s above the route, lowered through it
- center: [0.0, 0.0, 1.15]
  radii: [0.08, 0.08, 0.08]
  velocity: [0.0, 0.0, -0.1]
  start_time: 2.0
landing:
  surface_position: [0.40, 0.0, 0.50]
  surface_rpy_deg: [0.0, -12.0, 0.0]
  target_xy: [0.40, 0.0]
  rough_height_m: 0.49
# The momentum observer watches the carry for unexpected contact (metrics.json unexpected_contact).
simulation:
  contact_observer: true
perception:
  source: camera
  camera_position: [1.3, 0.0, 1.9]
  camera_target: [-0.15, 0.0, 0.5]
  rate_hz: 15.0
