# Landing study (paper §X-C): land by touch on a flat surface whose height is known to about 1 cm.
# The planner's goal is SLAC's approach point: target_xy, rough_height_m + tray_offset_m +
# approach_distance_m (0.44 + 0.008 + 0.08); SLAC starts by itself within 3 cm of it.
name: dual_arm_landing
description: 'Landing study (paper §X-C): land by touch on a flat surface whose height is known to about 1 cm.'
duration: 40.0
goal:
  position: [-0.70, 0.0, 0.528]
obstacles: []
landing:
  surface_position: [-0.70, 0.0, 0.45]
  surface_rpy_deg: [0.0, 0.0, 0.0]
  target_xy: [-0.70, 0.0]
  rough_height_m: 0.44
