# A narrower joint-limit band (a shipped default): the joint-limit task activates within 2 % of a limit (the paper: 5 %),
# which leaves the arms more of their range before the task takes over.
description: Joint-limit task activates within 2 % of each limit (the paper's settings: 5 %).
controller:
  joint_limit_margin: 0.02    # fraction of the half range inside each limit
