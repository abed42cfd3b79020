# The goal and start gates keep the circular fields of obstacles coming toward the agent (those that
# would reach it within planner.gate_time), instead of switching off the fields of every moving one.
description: Goal and start gates keep the fields of obstacles approaching the agent.
planner:
  gate: approaching
