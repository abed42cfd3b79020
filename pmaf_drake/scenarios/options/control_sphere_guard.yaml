# Clearance guard on the paper's control sphere alone: the controller keeps the tray's 5 cm ball out
# of every obstacle even where the tray lags a plan the arms cannot follow, and leaves the rest of the
# body to the planner, as the paper does (docs/contact-free.md, "The whole-body clearance guard",
# clearance_shapes).
description: Clearance guard on the control sphere only (the paper's success criterion as a controller constraint).
controller:
  clearance_guard: true
  clearance_shapes: control_sphere
