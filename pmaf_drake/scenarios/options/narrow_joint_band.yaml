# A narrower joint-limit band: the joint-limit task activates within 2 % of a limit (the paper's
# settings: 5 %, --options paper), which leaves the arms more of their range before the task takes
# over. The shipped defaults include it.
description: Joint-limit task activates within 2 % (the paper's settings 5 %) of each limit.
controller:
  joint_limit_margin: 0.02    # fraction of the half range inside each limit
