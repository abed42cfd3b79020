"""Time the planner: full 10-agent prediction cycles and single real-agent steps.

    python -m pmaf_drake.benchmark.planner_speed [--scenario dual_arm_static_1] [--backend auto]
                                                 [--worst-cycles 30] [--numpy-cycles 2] [--json out.json]

Reports, as median / p99 in microseconds:
* ``in_simulation``: the wall time of every MultiAgentPlanner update (one 100 Hz cycle = the 10
  rollouts until 0.1 m from the goal or 1500 steps, the cost, the choice and one real-agent step)
  during a point-mass Drake simulation of the scene until the goal is reached (``speculate`` off:
  each cycle computes its own prediction);
* ``worst_case_cycle``: cycles whose rollouts all run the full 1500 steps (goal distance set to 0),
  from states along the executed path;
* ``real_step``: one real-agent step alone (the ``cf`` planner kind's cycle);
* ``numpy``: the same worst-case cycle with the numpy backend (a few cycles only: it is slow).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np


def _summary(us):
    us = np.asarray(us, float)
    return {"median": float(np.median(us)), "p99": float(np.percentile(us, 99)), "mean": float(us.mean()),
            "n": int(us.size)}


def _fmt(name, s):
    return f"{name:<34s} median {s['median']:10.1f} us   p99 {s['p99']:10.1f} us   n {s['n']}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pmaf_drake.benchmark.planner_speed", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="dual_arm_static_1")
    ap.add_argument("--scenario_text", default=None,
                    help="YAML merged over the scenario, e.g. '{planner: {reach_penalty: 1000, w_reach: 100}}'")
    ap.add_argument("--backend", default="auto", choices=("auto", "numpy", "numba"))
    ap.add_argument("--worst-cycles", type=int, default=30)
    ap.add_argument("--numpy-cycles", type=int, default=2)
    ap.add_argument("--json", help="also write the numbers to this file")
    args = ap.parse_args(argv)

    from pmaf_drake.planning.planner import initial_state, make_consts, planner_step
    from pmaf_drake.sim.point_mass import run_point_mass
    from pmaf_drake.scenario import load_scenario, start_absolute_position
    from pmaf_drake.systems.obstacles import ObstacleSource

    from pmaf_drake.scene import planner_body_boxes, planner_reach_map

    sc = load_scenario(args.scenario, text=args.scenario_text)
    sc.planner.backend = args.backend
    # Time whole cycles: with speculation the cycle would mostly be served by the worker thread.
    sc.planner.speculate = False
    body = planner_body_boxes(sc.planner, sc.robot)
    reach = planner_reach_map(sc.planner, sc.robot)
    # warm up (numba loads its compiled kernel on the first call)
    consts = make_consts(sc.planner, sc.goal.position, len(sc.obstacles), sc.seed, body_boxes=body, reach_map=reach)
    src = ObstacleSource(sc.obstacles)
    s0 = initial_state(consts, start_absolute_position(sc))
    planner_step(consts, s0, src.obstacles_at(0.0))

    m = run_point_mass(sc)
    out = {"scenario": sc.name, "backend": args.backend,
           "n_agents": consts.n_agents, "max_pred_steps": sc.planner.max_pred_steps}
    out["in_simulation"] = {k: m["timing"]["planner_cycle_us"][k] for k in ("median", "p99", "max", "n")}
    out["in_simulation"]["reached_goal"] = m["reached_goal"]
    print(f"scenario {sc.name}, {consts.n_agents} agents, backend {args.backend}")
    print(f"{'in_simulation (full cycles)':<34s} median {out['in_simulation']['median']:10.1f} us   "
          f"p99 {out['in_simulation']['p99']:10.1f} us   n {out['in_simulation']['n']}")

    # worst case: rollouts never stop early
    traj = m["trajectories"]
    ks = np.linspace(0, len(traj["t"]) - 1, args.worst_cycles).astype(int)
    worst_cfg = dataclasses.replace(sc.planner, prediction_goal_dist=1e-9)
    wc = make_consts(worst_cfg, sc.goal.position, len(sc.obstacles), sc.seed, body_boxes=body, reach_map=reach)
    real_cfg = dataclasses.replace(sc.planner, kind="cf")
    rc = make_consts(real_cfg, sc.goal.position, len(sc.obstacles), sc.seed, body_boxes=body, reach_map=reach)
    worst, real, steps = [], [], []
    for k in ks:
        t = float(traj["t"][k])
        st = initial_state(wc, traj["position"][k]).replace(v=np.asarray(traj["velocity"][k], float))
        obs = src.obstacles_at(t)
        t0 = time.perf_counter()
        ns, _ = planner_step(wc, st, obs)
        worst.append((time.perf_counter() - t0) * 1e6)
        steps.append(ns.pred_steps)
        st = initial_state(rc, traj["position"][k]).replace(v=np.asarray(traj["velocity"][k], float))
        for _ in range(20):
            t0 = time.perf_counter()
            st, _ = planner_step(rc, st, obs)
            real.append((time.perf_counter() - t0) * 1e6)
    out["worst_case_cycle"] = _summary(worst)
    out["worst_case_cycle"]["rollout_steps"] = int(np.max(steps))
    out["real_step"] = _summary(real)
    print(_fmt(f"worst_case_cycle ({int(np.max(steps))} steps)", out["worst_case_cycle"]))
    print(_fmt("real_step (one agent, one step)", out["real_step"]))
    if args.numpy_cycles > 0:
        npc = make_consts(dataclasses.replace(worst_cfg, backend="numpy"), sc.goal.position, len(sc.obstacles),
                          sc.seed, body_boxes=body, reach_map=reach)
        nt = []
        for k in ks[: args.numpy_cycles]:
            st = initial_state(npc, traj["position"][k]).replace(v=np.asarray(traj["velocity"][k], float))
            t0 = time.perf_counter()
            planner_step(npc, st, src.obstacles_at(float(traj["t"][k])))
            nt.append((time.perf_counter() - t0) * 1e6)
        out["numpy_worst_case_cycle"] = _summary(nt)
        print(_fmt("numpy backend, worst_case_cycle", out["numpy_worst_case_cycle"]))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
