"""Predictive multi-agent planner (paper §IV) as plain numpy; see docs/paper-map-planner.md.

config (PlannerConfig), ellipsoid (closest points), fields (force laws), heuristics (currents),
agents (vectorised step and rollouts), kernel (the same step compiled with numba, optional),
cost (Eqs. 35-37), planner (PlannerState, planner_step), point_mass (planner-only runs), plots.
"""
