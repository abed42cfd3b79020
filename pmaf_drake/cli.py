"""Command line of ``run_scenario.py`` (also ``python -m pmaf_drake``)."""
from __future__ import annotations

import argparse
import json
import sys
import time
import traceback
from pathlib import Path

from pmaf_drake.errors import ScenarioError


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="run_scenario.py",
        description="Run one pmaf-drake scenario: two Pandas carry a tray with a cup through obstacles.")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--scenario_file", help="scenario YAML file")
    src.add_argument("--scenario_name", help="a shipped scenario (see --list); default dual_arm_static_1")
    p.add_argument("--scenario_text", help="YAML merged on top of the scenario, e.g. '{planner: {kind: cf}}'")
    p.add_argument("--options", metavar="NAME[,NAME]",
                   help="shipped option sets merged on the scenario before --scenario_text, e.g. five_options "
                        "(see --list)")
    p.add_argument("--output", default="output", help="output directory (default: ./output)")
    p.add_argument("--no-meshcat", dest="meshcat", action="store_false", help="run without Meshcat")
    p.add_argument("--no-serve", dest="serve", action="store_false",
                   help="with Meshcat: exit after the run instead of serving until Ctrl-C")
    p.add_argument("--graphviz", help="write the diagram's Graphviz source to this file")
    p.add_argument("--mode", choices=("full", "kinematic", "point_mass"), default="full",
                   help="full: planner + controller + plant (arms, tray and cup in contact); kinematic: planner + "
                        "controller on kinematic arms, the tray and cup carried rigidly (the paper's simulation "
                        "setting); point_mass: the planner alone on the control point")
    p.add_argument("--no-plots", dest="plots", action="store_false", help="skip the PNG plots")
    p.add_argument("--list", action="store_true", help="list the shipped scenarios and exit")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from pmaf_drake.scenario import load_scenario, overlay_text, shipped_options, shipped_scenarios

    if args.list:
        print("\n".join(shipped_scenarios()))
        print("option sets (--options): " + ", ".join(shipped_options()))
        return 0
    try:
        text = overlay_text(args.options, args.scenario_text)
        scenario = load_scenario(name=args.scenario_name, file=args.scenario_file, text=text)
    except ScenarioError as e:
        print(f"run_scenario.py: error: {e}", file=sys.stderr)
        return 2

    try:
        from pmaf_drake.runner import run

        out = Path(args.output)
        out.mkdir(parents=True, exist_ok=True)
        meshcat = None
        if args.meshcat:
            from pydrake.geometry import StartMeshcat

            meshcat = StartMeshcat()
            print(f"Meshcat: {meshcat.web_url()}", flush=True)
        result = run(scenario, mode=args.mode, meshcat=meshcat, output_dir=out,
                     graphviz_file=args.graphviz, plots=args.plots)
        metrics = result.metrics
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        print(json.dumps({k: metrics[k] for k in ("scenario", "planner", "success", "failure_reason",
                                                   "reached_goal", "tray_at_goal", "time_to_goal_s",
                                                   "collision", "min_clearance_body", "path_length_m")}))
        print(f"wrote {out / 'metrics.json'}")
        hidden = (metrics.get("perception") or {}).get("never_seen")
        if hidden:
            print(f"warning: perception never saw obstacle(s) {hidden} (their markers hidden or too small in the "
                  "image): the planner did not know of them (README, Perception)", file=sys.stderr)
        if meshcat is not None:
            print(f"wrote {out / 'replay.html'} (self-contained Meshcat replay)")
            if args.serve and sys.stdin is not None and sys.stdin.isatty():
                print(f"Meshcat still serving at {meshcat.web_url()} — press Ctrl-C to exit.", flush=True)
                try:
                    while True:
                        time.sleep(1.0)
                except KeyboardInterrupt:
                    pass
        return 0
    except ScenarioError as e:
        print(f"run_scenario.py: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("run_scenario.py: interrupted", file=sys.stderr)
        return 1
    except Exception:  # an internal error: say so, with the traceback for a bug report
        traceback.print_exc()
        print("run_scenario.py: internal error (please report it with the scenario)", file=sys.stderr)
        return 1
