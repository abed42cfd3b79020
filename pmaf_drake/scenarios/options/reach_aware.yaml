# Reach-aware cost: a rollout whose points the arms cannot reach pays a penalty, so the best agent is
# one the controller can follow (docs/planner.md, "Reach-aware cost").
description: Reach-aware planner cost (rollouts the arms cannot follow pay reach_penalty plus w_reach per unit of deficit).
planner:
  reach_penalty: 1000.0       # paid by a rollout with any point below the reach margin
  w_reach: 100.0              # per unit of reach deficit summed along the rollout
