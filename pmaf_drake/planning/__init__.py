"""Predictive multi-agent planner (paper §IV) as plain numpy; see docs/paper-map-planner.md.

config (PlannerConfig), ellipsoid (closest points), fields (force laws), heuristics (currents),
agents (vectorised step and rollouts), kernel (the same step compiled with numba), cost
(Eqs. 35-37), planner (PlannerState, planner_step), speculation (the next cycle computed ahead),
reach (the arms' reach map). Planner-only runs: :mod:`pmaf_drake.sim.point_mass`; plots:
:mod:`pmaf_drake.plots.planner`.
"""
