# A constructed scene: the path of the tray's control point is clear, but a small sphere stands in the
# way of the left wrist, below and outside the hand (the paper's planner guards only the control
# point's 5 cm sphere). tests/test_task_success_method.py.
name: wrist_would_hit
description: 'The control point passes, a wrist would hit.'
duration: 20.0
goal:
  position: [0.3, 0.0, 0.62]
obstacles:
- center: [-0.25, -0.30, 0.52]
  radii: [0.06, 0.06, 0.06]
  velocity: [0.0, 0.0, 0.0]
planner:
  kind: cfp
  workspace_limits: [1.0, -1.0, 0.3, -0.3, 1.1, 0.2]
