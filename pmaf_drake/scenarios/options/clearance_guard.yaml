# The whole-body clearance guard (docs/contact-free.md, "The whole-body clearance guard"):
# every collision shape of the arms, the tray and the cup, and the paper's control sphere, kept
# 1 cm clear of every obstacle by a barrier condition on the controller's joint velocity, in the
# nullspace of the relative pose and the tray's tilt.
#   run_scenario.py --options clearance_guard ...
#   python -m pmaf_drake.benchmark run --options clearance_guard ...
# Not the default: it is not the paper's method (which guards only the control sphere), and where
# the body cannot pass (dual_arm_static_1's 10 cm passage for 10.6 cm of tray and cup) the tray
# stops short of the goal instead of touching.
controller:
  clearance_guard: true
