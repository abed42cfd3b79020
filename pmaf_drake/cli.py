"""Command line of ``run_scenario.py`` (also ``python -m pmaf_drake``).

Every input is checked before anything is built or written (the scenario, the mode, ``--output``,
``--graphviz``): bad input gets one line naming the field and exit code 2, and changes nothing on
disk. A run then owns its output folder (``pmaf_drake.output``); on a terminal it shows one
updating progress line and ends with a short summary (``--json``: the machine line instead).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import traceback
from pathlib import Path

from pmaf_drake.errors import ScenarioError

PROG = "run_scenario.py"
# The longest error line printed (the message itself is bounded where it is made; this is the net).
MAX_ERROR_CHARS = 300
# The machine line of --json: these keys of metrics.json.
JSON_LINE_KEYS = ("scenario", "planner", "success", "failure_reason", "paper_success", "within_limits",
                  "reached_goal", "tray_at_goal", "time_to_goal_s", "collision", "min_clearance_body",
                  "path_length_m")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (argparse's own prints the whole usage first)
        _refuse(f"{message} (see {PROG} --help)")


def _refuse(message: str):
    line = f"{PROG}: error: {message}".replace("\n", " ")
    if len(line) >= MAX_ERROR_CHARS:
        line = line[: MAX_ERROR_CHARS - 4] + "..."
    print(line, file=sys.stderr)
    raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    from pmaf_drake.scenario import DEFAULT_SCENARIO, MODES

    p = _Parser(
        prog=PROG,
        description="Run one pmaf-drake scenario: two Pandas carry a tray with a cup through obstacles.")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--scenario_file", help="scenario YAML file")
    src.add_argument("--scenario_name", help=f"a shipped scenario (see --list); default {DEFAULT_SCENARIO}")
    p.add_argument("--scenario_text", help="YAML merged on top of the scenario, e.g. '{planner: {kind: cf}}'")
    p.add_argument("--options", metavar="NAME[,NAME]",
                   help="shipped option sets merged on the scenario before --scenario_text, e.g. "
                        "best_paper_criterion or reach_aware,obstacle_lead (see --list)")
    p.add_argument("--output", default="output",
                   help="output folder (default: ./output); the run replaces the files an earlier run wrote there")
    p.add_argument("--no-meshcat", dest="meshcat", action="store_false", help="run without Meshcat")
    p.add_argument("--no-serve", dest="serve", action="store_false",
                   help="with Meshcat: exit after the run instead of serving until Ctrl-C")
    p.add_argument("--graphviz", help="write the diagram's Graphviz source to this file")
    p.add_argument("--mode", choices=MODES, default="full",
                   help="full: planner + controller + plant (arms, tray and cup in contact); kinematic: planner + "
                        "controller on kinematic arms, the tray and cup carried rigidly (the paper's simulation "
                        "setting); point_mass: the planner alone on the control point")
    p.add_argument("--no-plots", dest="plots", action="store_false", help="skip the PNG plots")
    p.add_argument("--json", action="store_true",
                   help="print one machine-readable JSON line of the main metrics instead of the summary")
    p.add_argument("--list", action="store_true", help="list the shipped scenarios and option sets, each with its description, and exit")
    return p


def _check_inputs(args):
    """Everything a run needs that can be wrong, checked without building or writing anything."""
    from pmaf_drake.output import check_new_file, check_output_folder
    from pmaf_drake.scenario import load_scenario, overlay_text, validate_for_mode

    text = overlay_text(args.options, args.scenario_text)
    scenario = load_scenario(name=args.scenario_name, file=args.scenario_file, text=text)
    validate_for_mode(scenario, args.mode)
    folder = check_output_folder(args.output)
    if args.graphviz:
        check_new_file(args.graphviz, "--graphviz")
        if args.mode == "point_mass":
            raise ScenarioError("--graphviz", "point-mass mode builds no station diagram; run full or kinematic mode")
    return scenario, folder


def _failure_metrics(scenario, mode: str, reason: str) -> dict:
    from pmaf_drake import metrics as M

    m = M.empty_metrics(scenario, mode)
    m["success"] = m["task_success"] = False
    m["failure_reason"] = reason
    m["failures"] = [reason]
    return m


def main(argv=None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0)
    from pmaf_drake.scenario import shipped_listing

    if args.list:
        print(shipped_listing())
        return 0
    try:
        scenario, folder = _check_inputs(args)
    except ScenarioError as e:
        try:
            _refuse(str(e))
        except SystemExit as exit_:
            return int(exit_.code)
    except RecursionError:  # a structure the bounded reader let through and something recursed on
        try:
            _refuse("scenario: the input nests too deeply to read")
        except SystemExit as exit_:
            return int(exit_.code)

    info = sys.stderr if args.json else sys.stdout  # --json: stdout carries the machine line only
    progress = None
    out = folder.path
    metrics = None
    try:
        from pmaf_drake.runner import run

        folder.claim()
        meshcat = None
        if args.meshcat:
            from pydrake.geometry import StartMeshcat

            meshcat = StartMeshcat()
            print(f"Meshcat: {meshcat.web_url()}", file=info, flush=True)
        if sys.stdout.isatty():
            from pmaf_drake.summary import RunProgress

            progress = RunProgress(scenario, args.mode, sys.stdout)
        result = run(scenario, mode=args.mode, meshcat=meshcat, output_dir=out,
                     graphviz_file=args.graphviz, plots=args.plots, progress=progress)
        if progress is not None:
            progress.close()
            progress = None
        metrics = result.metrics
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        files = folder.finish()
        if args.json:
            print(json.dumps({k: metrics.get(k) for k in JSON_LINE_KEYS}))
            hidden = (metrics.get("perception") or {}).get("never_seen")
            if hidden:
                print(f"warning: perception never saw obstacle(s) {hidden} (their markers hidden or too small "
                      "in the image): the planner did not know of them (docs/perception.md)", file=sys.stderr)
        else:
            from pmaf_drake.summary import human_summary

            print(human_summary(metrics, out, files))
        if meshcat is not None and args.serve and sys.stdin is not None and sys.stdin.isatty():
            print(f"Meshcat still serving at {meshcat.web_url()} (press Ctrl-C to exit)", file=info, flush=True)
            try:
                while True:
                    time.sleep(1.0)
            except KeyboardInterrupt:
                pass
        return 0
    except ScenarioError as e:  # refused by a part of the build: say so in the folder too
        _write_failure(folder, scenario, args.mode, f"refused: {e}", metrics)
        print(f"{PROG}: error: {e}"[:MAX_ERROR_CHARS - 1], file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        _write_failure(folder, scenario, args.mode, "interrupted", metrics)
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 1
    except Exception as e:  # an internal error: say so, with the traceback for a bug report
        traceback.print_exc()
        _write_failure(folder, scenario, args.mode, f"internal error: {type(e).__name__}: {e}"[:300], metrics)
        print(f"{PROG}: internal error (please report it with the scenario); {out / 'metrics.json'} records it",
              file=sys.stderr)
        return 1
    finally:
        if progress is not None:
            progress.close()


def _write_failure(folder, scenario, mode: str, reason: str, metrics=None) -> None:
    """metrics.json of a run that did not finish: every key null but success and task_success (false) and the reason."""
    try:
        m = _failure_metrics(scenario, mode, reason)
        folder.path.mkdir(parents=True, exist_ok=True)
        (folder.path / "metrics.json").write_text(json.dumps(m, indent=2) + "\n")
        folder.finish()
    except Exception:  # the folder itself failed: nothing more to record
        pass
