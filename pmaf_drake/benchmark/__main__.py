"""``python -m pmaf_drake.benchmark {generate,run,report,perf,list}``.

    python -m pmaf_drake.benchmark generate --n 100 --seed 0 --out scenes/
    python -m pmaf_drake.benchmark run --planners cfp,cf,mfi,apf --mode point_mass --n 100 --seed 0 \\
        --workers 2 --static --out bench/
    python -m pmaf_drake.benchmark run ... --ray local            # or --ray ray://head:10001
    python -m pmaf_drake.benchmark report --out bench/            # remake report.md from results.csv
    python -m pmaf_drake.benchmark report --out joined/ --merge a/results.csv b/results.csv
    python -m pmaf_drake.benchmark perf --out perf.md
    python -m pmaf_drake.benchmark list                           # shipped scenes and option sets

Exit codes: 0 done (whatever the runs' success), 2 bad input, 1 internal error.
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

from pmaf_drake.errors import ScenarioError

PROG = "python -m pmaf_drake.benchmark"


def _planners(text: str) -> list[str]:
    from pmaf_drake.planning.config import PLANNER_KINDS

    out = [p.strip() for p in text.split(",") if p.strip()]
    if not out:
        raise argparse.ArgumentTypeError("give at least one planner, e.g. cfp,cf,mfi,apf")
    for p in out:
        if p not in PLANNER_KINDS:
            raise argparse.ArgumentTypeError(f"unknown planner '{p}' (choose from {', '.join(PLANNER_KINDS)})")
    return out


def _nonneg_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got '{text}'") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {v}")
    return v


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got '{text}'") from None
    if not v > 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text}")
    return v


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="pmaf-drake benchmark: random dynamic scenes, batch runs "
                                "(process pool or Ray), Table III/IV report, performance table.")
    sub = p.add_subparsers(dest="command", required=True)

    g = sub.add_parser("generate", help="write random dynamic scenes as scenario YAML files")
    g.add_argument("--n", type=_nonneg_int, default=100, help="number of scenes (default 100)")
    g.add_argument("--seed", type=_nonneg_int, default=0, help="generator seed (default 0)")
    g.add_argument("--out", required=True, help="directory for the YAML files")

    r = sub.add_parser("run", help="run scenes x planners and write results.csv, report.md and plots")
    r.add_argument("--planners", type=_planners, default=["cfp", "cf", "mfi", "apf"],
                   help="comma-separated planner kinds (default cfp,cf,mfi,apf)")
    r.add_argument("--mode", choices=("point_mass", "kinematic", "full"), default="point_mass",
                   help="point_mass: the planner alone; kinematic: planner + controller on kinematic arms (the "
                        "paper's simulation setting); full: planner + controller + plant, tray and cup (default point_mass)")
    r.add_argument("--n", type=_nonneg_int, default=100, help="generated dynamic scenes (default 100; 0 = none)")
    r.add_argument("--seed", type=_nonneg_int, default=0, help="generator seed (default 0)")
    r.add_argument("--static", action="store_true",
                   help="also run the static scenes of Table IV (dual_arm_static_1, dual_arm_static_2, dual_arm_trap)")
    r.add_argument("--scenes", nargs="+", default=[], metavar="PATH",
                   help="also run these scenario YAML files (or every *.yaml in these directories)")
    r.add_argument("--workers", type=_nonneg_int, default=2,
                   help="worker processes (default 2; 0 = serial in this process); with --ray: tasks in flight")
    r.add_argument("--ray", metavar="ADDRESS", help="run on Ray: an address (ray.init(address=...)) or 'local'")
    r.add_argument("--timeout", type=_positive_float, default=1800.0,
                   help="per-run wall-time limit in seconds (default 1800); a run past it is killed and recorded")
    r.add_argument("--scenario_text", help="YAML merged on top of every scene, e.g. '{duration: 20}'")
    r.add_argument("--options", metavar="NAME[,NAME]",
                   help="shipped option sets merged on every scene before --scenario_text, e.g. "
                        "best_paper_criterion (pmaf_drake/scenarios/options; 'list' names them)")
    r.add_argument("--run_fn", default="pmaf_drake.runner:run",
                   help="module:function that runs one scenario (default pmaf_drake.runner:run)")
    r.add_argument("--cost_scene", help="scene whose CFP per-agent costs are plotted (default: the first scene)")
    r.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    r.add_argument("--out", required=True, help="output directory")

    rep = sub.add_parser("report", help="remake report.md and the plots from an existing results.csv")
    rep.add_argument("--out", required=True, help="directory holding results.csv")
    rep.add_argument("--merge", nargs="+", default=[], metavar="CSV",
                     help="join these results.csv files (batches run separately; columns united) into "
                          "OUT/results.csv first")

    pf = sub.add_parser("perf", help="performance table from one full run plus the component benchmarks")
    pf.add_argument("--scenario_name", default=None, help="scene of the full run (default: dual_arm_static_1, benchmark.perf.PERF_SCENARIO)")
    pf.add_argument("--out", default="perf.md", help="markdown file to write (default perf.md)")
    pf.add_argument("--duration", type=_positive_float, default=None,
                    help="simulated seconds of the full run (default: the scene's, stopping 1 s after the goal)")
    pf.add_argument("--skip-full-run", dest="full_run", action="store_false",
                    help="only the component benchmarks (no full simulation)")
    sub.add_parser("list", help="the shipped scenes and option sets (for --scenes / --options), each with its "
                               "description")
    return p


def _collect_scene_files(paths) -> list[Path]:
    files = []
    for p in map(Path, paths):
        if p.is_dir():
            files += sorted(p.glob("*.yaml"))
        elif p.is_file():
            files.append(p)
        else:
            raise ScenarioError("--scenes", f"'{p}' is neither a file nor a directory")
    return files


def cmd_generate(args) -> int:
    from pmaf_drake.benchmark.generator import generate_scenes, write_scenes

    t0 = time.perf_counter()
    paths = write_scenes(generate_scenes(args.n, args.seed), args.out)
    print(f"wrote {len(paths)} scenes to {args.out} in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0


def cmd_run(args, argv) -> int:
    from pmaf_drake.benchmark import batch, report
    from pmaf_drake.benchmark.generator import generate_scenes, write_scenes
    from pmaf_drake.scenario import load_scenario, overlay_text, scenario_to_yaml

    args.scenario_text = overlay_text(args.options, args.scenario_text)  # bad names fail before any run
    if args.ray and args.workers == 0:
        args.workers = None  # Ray: as many in flight as the cluster has CPUs
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    scenes = []
    if args.n:
        generated = generate_scenes(args.n, args.seed)
        write_scenes(generated, out / "scenes")
        scenes += generated
    if args.static:
        scenes += [load_scenario(name=n) for n in batch.STATIC_SCENES]
    for f in _collect_scene_files(args.scenes):
        s = load_scenario(file=f)
        scenes.append(s)
    if not scenes:
        raise ScenarioError("--n", "no scenes to run: give --n > 0, --static or --scenes")
    cost_scene = args.cost_scene or scenes[0].name
    if cost_scene not in {s.name for s in scenes}:
        raise ScenarioError("--cost_scene", f"'{cost_scene}' is not one of this batch's scenes")
    if args.scenario_text:
        batch.merge_yaml(scenario_to_yaml(scenes[0]), args.scenario_text)  # fail early on bad YAML
        for s in scenes[:1]:  # and on a bad field
            load_scenario(text=batch.merge_yaml(scenario_to_yaml(s), args.scenario_text))
    tasks = batch.make_tasks(scenes, args.planners, args.mode, run_fn=args.run_fn, overrides=args.scenario_text,
                             log_dir=str(out / "logs"), log_scenes=[cost_scene])
    progress = batch.Progress(len(tasks), enabled=args.progress)
    jsonl = batch.JsonlWriter(out / "results.jsonl")
    t0 = time.perf_counter()
    try:
        rows = batch.run_tasks(tasks, workers=args.workers, timeout_s=args.timeout, ray_address=args.ray,
                               progress=progress, on_row=jsonl)
    finally:
        jsonl.close()
    wall = time.perf_counter() - t0
    batch.write_csv(rows, out / "results.csv")
    errors = [r for r in rows if r.get("traceback")]
    if errors:
        (out / "errors.log").write_text("\n\n".join(f"== {r['scene']} / {r['planner']}: {r['error']}\n{r['traceback']}"
                                                    for r in errors))
    command = f"{PROG} " + " ".join(shlex.quote(a) for a in argv)
    (out / "batch.json").write_text(json.dumps({"command": command, "wall_s": wall, "tasks": len(tasks),
                                                "finished_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())},
                                               indent=1) + "\n")
    path = report.write_report(rows, out, command=command, wall_s=wall)
    n_ok = sum(1 for r in rows if r.get("success") is True)
    n_paper = sum(1 for r in rows if r.get("paper_success") is True)
    print(f"{len(rows)} runs ({n_ok} task successes, {n_paper} by the paper's criterion) in {wall:.0f} s; wrote {out / 'results.csv'} and {path}",
          file=sys.stderr)
    return 0


def merge_results(paths, csv_path: Path) -> list[dict]:
    """Join the rows of several results.csv files into csv_path (which must not exist yet); a run
    (scene, planner, mode, seed) present twice is an error."""
    from pmaf_drake.benchmark import batch

    if csv_path.exists():
        raise ScenarioError("--out", f"'{csv_path}' exists already; --merge writes a new one (use another --out)")
    rows, seen = [], {}
    for p in paths:
        if not Path(p).is_file():
            raise ScenarioError("--merge", f"'{p}' is not a file")
        for r in batch.read_csv(p):
            key = (r.get("scene"), r.get("planner"), r.get("mode"), r.get("seed"))
            if key in seen:
                raise ScenarioError("--merge", f"run {key} (scene, planner, mode, seed) is in both '{seen[key]}' and '{p}'")
            seen[key] = p
            rows.append(r)
    csv_path.parent.mkdir(parents=True, exist_ok=True)
    batch.write_csv(rows, csv_path)
    return rows


def cmd_report(args) -> int:
    from pmaf_drake.benchmark import batch, report

    out = Path(args.out)
    csv_path = out / "results.csv"
    jsonl_path = out / "results.jsonl"
    if args.merge:
        merge_results(args.merge, csv_path)
    if csv_path.exists():
        rows = batch.read_csv(csv_path)
        note = ""
    elif jsonl_path.exists():  # an interrupted batch: the rows finished so far
        rows = batch.read_jsonl(jsonl_path)
        batch.write_csv(rows, csv_path.with_name("results.partial.csv"))
        note = (f"Partial batch: {len(rows)} finished runs read from results.jsonl (the batch did not finish); "
                "rows also written to results.partial.csv.")
    else:
        raise ScenarioError("--out", f"neither '{csv_path}' nor '{jsonl_path}' exists (run the batch first)")
    command, wall = f"{PROG} report --out {args.out}", None
    if args.merge:
        command += " --merge " + " ".join(args.merge)
    meta = out / "batch.json"
    if meta.exists():
        info = json.loads(meta.read_text())
        command = f"{info['command']}` (report remade with `{command}" if info.get("command") else command
        wall = info.get("wall_s")
    path = report.write_report(rows, out, command=command, wall_s=wall, notes=note)
    print(f"wrote {path}", file=sys.stderr)
    return 0


def cmd_perf(args, argv) -> int:
    from pmaf_drake.benchmark import perf

    command = f"{PROG} " + " ".join(shlex.quote(a) for a in argv)
    path = perf.write_perf(args.out, scenario_name=args.scenario_name, full_run=args.full_run, command=command,
                          duration=args.duration)
    print(f"wrote {path}", file=sys.stderr)
    return 0


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    try:
        if args.command == "generate":
            return cmd_generate(args)
        if args.command == "run":
            return cmd_run(args, argv)
        if args.command == "report":
            return cmd_report(args)
        if args.command == "perf":
            return cmd_perf(args, argv)
        if args.command == "list":
            from pmaf_drake.scenario import shipped_listing

            print(shipped_listing())
            return 0
    except (ScenarioError, ValueError) as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 1
    return 1


if __name__ == "__main__":
    sys.exit(main())
