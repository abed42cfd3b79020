# Four options of this package (none is the paper's method; each is described in docs/):
# with them CFP succeeds in 98 / 90 / 97 % of the 100 generated scenes of seeds 0 / 1 / 2 in full
# mode (the defaults: 79 / 66 / 72 %).
#   run_scenario.py --options four_options ...
#   python -m pmaf_drake.benchmark run --options four_options ...
planner:
  reach_penalty: 1000.0       # reach-aware cost: a rollout the arms cannot follow pays this ...
  w_reach: 100.0              # ... plus this per unit of reach deficit (docs/planner.md, "Reach-aware cost")
  obstacle_lead_time: 0.15    # obstacles seen 0.15 s ahead: the tray lags the plan (Planner section)
  gate: approaching           # the goal gate keeps the fields of obstacles coming toward the agent
controller:
  tray_acceleration_cap: 3.0  # m/s², cap on the commanded tray acceleration (keeps the cup on)
