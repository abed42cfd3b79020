# A constructed scene: the tray stays where it is (the goal is its start) while a sphere comes down
# at 3 cm/s onto the left arm's elbow (links 4 and 5) and on past it; the run lasts its duration.
# tests/test_task_success_method.py.
name: obstacle_comes_down_on_the_elbow
description: 'An obstacle comes down on a standing arm.'
duration: 12.0
simulation:
  stop_at_goal: false
goal:
  position: [-0.757, 0.006, 0.618]
obstacles:
- center: [-0.40, -0.60, 0.80]
  radii: [0.08, 0.08, 0.08]
  velocity: [0.0, 0.0, -0.03]
planner:
  kind: cfp
  workspace_limits: [1.0, -1.0, 0.3, -0.3, 1.1, 0.2]
