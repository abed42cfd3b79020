# A hard cap on the commanded tray acceleration whatever its source (a task above the absolute one
# switching, say), so that the cup, held on the tray by friction, stays on it; the relative pose is
# never slowed (controller.tray_acceleration_cap in pmaf_drake/control/config.py).
description: Hard cap of 3 m/s² on the commanded tray acceleration (keeps the cup on the tray).
controller:
  tray_acceleration_cap: 3.0  # m/s²
