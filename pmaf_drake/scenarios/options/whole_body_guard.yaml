# Whole-body clearance guard: every collision shape of the arms, the tray and the cup kept clear of every obstacle.
# The controller adds the smallest joint-velocity change that keeps each pair at least
# clearance_distance (1 cm) apart by a barrier condition, in the nullspace of the relative pose and the
# tray's tilt (docs/contact-free.md, "The whole-body clearance guard"). Not the paper's method, which
# guards only the control sphere; where the body cannot pass (dual_arm_static_1's 10 cm passage for
# 10.6 cm of tray and cup) the tray stops short of the goal instead of touching.
description: Whole-body clearance guard (arms, tray and cup kept 1 cm clear of every obstacle).
controller:
  clearance_guard: true
  clearance_shapes: all
