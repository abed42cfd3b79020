"""Performance table from ONE full run of a scenario plus the component benchmarks → perf.md.

    python -m pmaf_drake.benchmark perf [--scenario_name NAME] [--out perf.md] [--skip-full-run]

Rows (median and p99 each, measured on the machine that runs it; the table records the date, the
command and the load):

* planner cycle (100 Hz discrete update) and controller step (1 kHz), from the full run's own
  timers (``station.timing``, else ``cycle_times`` / ``step_times`` of the systems);
* real-time factor: the full run is advanced in ``chunk_s`` pieces of simulated time and each
  piece's wall time measured; the median RTF and the RTF of the p99 (slowest 1 %) piece;
* CDTS evaluation (``pmaf_drake.cdts``) against DQ Robotics on the same joint vectors, as a ratio
  (``pmaf_drake.benchmark.cdts_speed``);
* CoSTP step against Drake's differential-IK QP on the same task and steps, as a ratio
  (``pmaf_drake.benchmark.controller_speed.run``);
* the planner alone (``pmaf_drake.benchmark.planner_speed``: cycles of a point-mass run,
  worst-case cycles, one real-agent step) and camera render + ArUco detection
  (``pmaf_drake.benchmark.perception_speed.bench_speed``).

A component whose benchmark module or function is missing gets a TODO row naming what is missing,
never a made-up number.
"""
from __future__ import annotations

import datetime as _dt
import importlib
import os
import platform
import time
import traceback
from pathlib import Path
from typing import Optional

import numpy as np


def _stats(samples_us) -> Optional[dict]:
    if samples_us is None or len(samples_us) == 0:
        return None
    a = np.asarray(samples_us, dtype=float)
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "n": int(a.size)}


def _timer(station, key, system, attr):
    """Wall times (s) of a system's updates: the station's timing lists, else the system's attribute."""
    samples = (getattr(station, "timing", None) or {}).get(key)
    if samples:
        return samples
    return getattr(system, attr, None) or None


#: The scene the performance figures are measured on (docs/performance.md): the paper's static 1,
#: ground truth, no landing, so the loop's cost is not the camera's.
PERF_SCENARIO = "dual_arm_static_1"


def full_run_perf(scenario_name: Optional[str] = None, chunk_s: float = 0.5, settle_s: float = 1.0,
                  duration: Optional[float] = None) -> dict:
    """One full-mode run (no Meshcat): planner/controller timing and the real-time factor.

    Runs until the planner reports the goal reached (plus ``settle_s``) or the scenario's duration
    (``duration`` overrides it, e.g. for a quick check)."""
    from pydrake.systems.analysis import Simulator

    from pmaf_drake.scenario import load_scenario
    from pmaf_drake.station import build_station, loggers_and_visualizers

    scenario = load_scenario(name=scenario_name or PERF_SCENARIO)
    if duration is not None:
        if not duration > 0:
            raise ValueError(f"duration must be > 0 s, got {duration}")
        scenario.duration = float(duration)
    station = build_station(scenario, prebuild_callback=loggers_and_visualizers(scenario))
    simulator = Simulator(station.diagram)
    context = simulator.get_mutable_context()
    planner = station.systems["planner"]
    controller = station.systems["controller"]
    reached_port = planner.GetOutputPort("reached") if planner.HasOutputPort("reached") else None
    planner_context = planner.GetMyContextFromRoot(context)
    t_build = time.perf_counter()
    simulator.Initialize()
    walls = []
    cpu = 0.0  # CPU time of this (the simulating) thread: excludes time a shared VM lost to steal
    t_reached = None
    t = 0.0
    while t < scenario.duration - 1e-9:
        t_next = min(scenario.duration, t + chunk_s)
        w0, c0 = time.perf_counter(), time.thread_time()
        simulator.AdvanceTo(t_next)
        walls.append((t_next - t, time.perf_counter() - w0))
        cpu += time.thread_time() - c0
        t = t_next
        if reached_port is not None and t_reached is None and reached_port.Eval(planner_context)[0] > 0.5:
            t_reached = t
        if t_reached is not None and t - t_reached >= settle_s:
            break
    wall_total = time.perf_counter() - t_build
    sim_dt = np.array([w[0] for w in walls])
    wall = np.array([w[1] for w in walls])
    rtf = sim_dt / wall
    full_chunks = sim_dt > 0.999 * chunk_s
    p99_wall = float(np.percentile(wall[full_chunks], 99)) if full_chunks.any() else float(np.max(wall))
    to_us = lambda xs: None if xs is None else np.asarray(xs, dtype=float) * 1e6  # noqa: E731
    return {
        "scenario": scenario.name or PERF_SCENARIO,
        "sim_time_s": float(t),
        "wall_time_s": float(wall_total),
        "reached_goal_at_s": t_reached,
        "planner_cycle_us": _stats(to_us(_timer(station, "planner", planner, "cycle_times"))),
        "controller_step_us": _stats(to_us(_timer(station, "controller", controller, "step_times"))),
        "real_time_factor": {"median": float(np.median(rtf)), "p99": float(chunk_s / p99_wall),
                             "overall": float(t / wall.sum()), "n": int(rtf.size),
                             "cpu_overall": float(t / cpu) if cpu > 0 else None},
    }


def _module(name: str):
    try:
        return importlib.import_module(f"pmaf_drake.benchmark.{name}")
    except ImportError:
        return None


def cdts_perf(calls: int = 3000, seed: int = 0) -> dict:
    """CDTS evaluation vs DQ Robotics (relative/absolute pose and Jacobians) on the same inputs."""
    mod = _module("cdts_speed")
    if mod is None:
        return {"todo": "pmaf_drake/benchmark/cdts_speed.py does not exist"}
    if hasattr(mod, "bench"):
        return mod.bench(calls=calls, seed=seed)
    # The module exposes only main(); use its timing pieces (same inputs as its command).
    from pmaf_drake.cdts import CdtsEvaluator
    from pmaf_drake.robot import START_Q

    rng = np.random.default_rng(seed)
    inputs = list(START_Q + rng.uniform(-0.3, 0.3, size=(calls, 14)))
    ev = CdtsEvaluator()
    mod._time(ev.evaluate, inputs[:200])
    ours = mod._time(ev.evaluate, inputs)
    out = {"cdts_us": _stats(ours)}
    dq = mod._dqrobotics_cdts()
    if dq is None:
        out["todo_ratio"] = "dqrobotics not installed: no ratio"
        return out
    mod._time(dq, inputs[:200])
    theirs = mod._time(dq, inputs)
    out["dqrobotics_us"] = _stats(theirs)
    out["ratio_median"] = float(np.median(theirs) / np.median(ours))
    out["ratio_p99"] = float(np.percentile(theirs, 99) / np.percentile(ours, 99))
    return out


def _call_first(mod, names, **kwargs):
    for n in names:
        fn = getattr(mod, n, None)
        if callable(fn):
            return fn(**kwargs)
    return None


def component_perf(name: str, function_names, what: str, **kwargs) -> dict:
    mod = _module(name)
    if mod is None:
        return {"todo": f"pmaf_drake/benchmark/{name}.py does not exist yet ({what})"}
    try:
        res = _call_first(mod, function_names, **kwargs)
    except Exception as e:  # noqa: BLE001 - one component failing must not lose the others
        return {"todo": f"{name}: {type(e).__name__}: {e}", "traceback": traceback.format_exc(limit=-3)}
    if res is None:
        return {"todo": f"pmaf_drake/benchmark/{name}.py has no function {' / '.join(function_names)} returning numbers "
                        f"({what}); only its command line"}
    return res


def costp_perf(duration: float = 4.0) -> dict:
    """CoSTP step vs Drake's DoDifferentialInverseKinematics QP on the same task (controller_speed.run)."""
    mod = _module("controller_speed")
    if mod is None or not hasattr(mod, "run"):
        return {"todo": "pmaf_drake/benchmark/controller_speed.py (with run(duration, qp)) does not exist yet"}
    res = mod.run(duration=duration, qp=True)

    def conv(st):
        return {"median": st["median_us"], "p99": st["p99_us"], "n": st.get("n")}

    out = {"CoSTP controller step (standalone loop)": conv(res["controller_step"]),
           "_duration": duration, "_rtf_with_qp": res.get("real_time_factor")}
    if "drake_diff_ik_qp" in res:
        q = conv(res["drake_diff_ik_qp"])
        out["Drake DoDifferentialInverseKinematics QP (same task, same steps)"] = q
        c = out["CoSTP controller step (standalone loop)"]
        out["_ratio"] = {"median": q["median"] / c["median"], "p99": q["p99"] / c["p99"]}
    return out


def planner_perf(scenario_name: Optional[str] = None, worst_cycles: int = 10) -> dict:
    """The planner benchmark (planner_speed: cycles in a point-mass run, worst-case cycles, real step)."""
    import json
    import tempfile

    mod = _module("planner_speed")
    if mod is None or not hasattr(mod, "main"):
        return {"todo": "pmaf_drake/benchmark/planner_speed.py does not exist yet"}
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "planner.json"
        argv = ["--worst-cycles", str(worst_cycles), "--numpy-cycles", "0", "--json", str(path)]
        if scenario_name:
            argv = ["--scenario", scenario_name] + argv
        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()):
            mod.main(argv)
        res = json.loads(path.read_text())
    out = {}
    for key, label in (("in_simulation", "cycle in a point-mass run"),
                       ("worst_case_cycle", "worst-case cycle (all rollouts 1500 steps)"),
                       ("real_step", "one real-agent step")):
        if key in res:
            out[label] = {"median": res[key]["median"], "p99": res[key]["p99"], "n": res[key].get("n")}
    out["_info"] = f"scene {res.get('scenario')}, {res.get('n_agents')} agents, backend {res.get('backend')}"
    return out


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def _row(label, st, unit="µs", source="", scale=1.0, digits=1) -> str:
    if not st:
        return f"| {label} | – | – | {unit} | {source} |"
    return (f"| {label} | {st['median'] * scale:.{digits}f} | {st['p99'] * scale:.{digits}f} | {unit} | {source} |")


def _todo(label, msg) -> str:
    return f"| {label} | TODO | TODO | | {msg} |"


def gather(scenario_name: Optional[str] = None, full_run: bool = True, duration: Optional[float] = None,
           cdts_calls: int = 3000, perception_frames: int = 60) -> dict:
    res = {}
    steps = [("cdts", lambda: cdts_perf(calls=cdts_calls)),
             ("costp", lambda: costp_perf()),
             ("planner", lambda: planner_perf(scenario_name)),
             ("perception", lambda: component_perf("perception_speed", ("bench_speed",),
                                                   "camera render + ArUco detection", frames=perception_frames))]
    if full_run:
        steps.insert(0, ("full", lambda: full_run_perf(scenario_name, duration=duration)))
    for key, fn in steps:
        t0 = time.perf_counter()
        try:
            res[key] = fn()
        except Exception as e:  # noqa: BLE001
            res[key] = {"todo": f"{type(e).__name__}: {e}", "traceback": traceback.format_exc(limit=-4)}
        res[key]["_seconds"] = time.perf_counter() - t0
    res["perception"]["_frames"] = perception_frames
    return res


def render(res: dict, command: str = "") -> str:
    from importlib import metadata

    try:
        drake_version = metadata.version("drake")
    except metadata.PackageNotFoundError:
        drake_version = "?"
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    lines = [
        "# pmaf-drake performance",
        "",
        f"- date: {_dt.datetime.now(_dt.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}",
        f"- command: `{command}`" if command else "- command: (library call)",
        f"- machine: {os.cpu_count()} CPUs ({_cpu_model()}), load average at the end {load} "
        "(shared machine: other jobs were running)",
        f"- Python {platform.python_version()}, numpy {np.__version__}, drake {drake_version}",
        "",
        "| quantity | median | p99 | unit | source |",
        "|---|---|---|---|---|",
    ]
    full = res.get("full")
    if full is not None and "todo" not in full:
        src = f"one full run of `{full['scenario']}` ({full['sim_time_s']:.1f} s simulated, {full['wall_time_s']:.0f} s wall)"
        lines.append(_row("planner cycle (100 Hz update)", full["planner_cycle_us"], "µs", src)
                     if full["planner_cycle_us"] else _todo("planner cycle (100 Hz update)",
                                                            "the planner system keeps no `cycle_times`"))
        lines.append(_row("controller step (1 kHz update)", full["controller_step_us"], "µs", src)
                     if full["controller_step_us"] else _todo("controller step (1 kHz update)",
                                                              "the controller system keeps no `step_times`"))
        r = full["real_time_factor"]
        lines.append(f"| real-time factor (sim s / wall s, 0.5 s pieces; p99 = slowest 1 %) | {r['median']:.3f} | "
                     f"{r['p99']:.3f} | × | {src}; overall {r['overall']:.3f}"
                     + (f", by the thread's CPU time {r['cpu_overall']:.3f}" if r.get("cpu_overall") else "")
                     + " |")
    elif full is not None:
        for label in ("planner cycle (100 Hz update)", "controller step (1 kHz update)", "real-time factor"):
            lines.append(_todo(label, f"full run failed: {full['todo']}"))
    cd = res.get("cdts", {})
    if "cdts_us" in cd:
        lines.append(_row("CDTS evaluation (pmaf_drake.cdts)", cd["cdts_us"], "µs", "cdts_speed inputs"))
        if "dqrobotics_us" in cd:
            lines.append(_row("DQ Robotics xr, Jr, xa, Ja (same inputs)", cd["dqrobotics_us"], "µs", "cdts_speed"))
            lines.append(f"| ratio DQ Robotics / CDTS | {cd['ratio_median']:.2f} | {cd['ratio_p99']:.2f} | × | "
                         "> 1 = ours faster |")
        else:
            lines.append(_todo("ratio DQ Robotics / CDTS", cd.get("todo_ratio", "")))
    else:
        lines.append(_todo("CDTS evaluation vs DQ Robotics", cd.get("todo", "")))
    c = res.get("costp", {})
    if "todo" in c:
        lines.append(_todo("CoSTP vs Drake differential-IK QP", c["todo"]))
    else:
        src = f"controller_speed.run(duration={c.get('_duration')}), planner stand-in reference"
        for name, st in c.items():
            if not name.startswith("_") and isinstance(st, dict):
                lines.append(_row(name, st, "µs", src))
        if "_ratio" in c:
            lines.append(f"| ratio QP / CoSTP | {c['_ratio']['median']:.2f} | {c['_ratio']['p99']:.2f} | × | "
                         "> 1 = CoSTP faster |")
        else:
            lines.append(_todo("ratio QP / CoSTP", "controller_speed gave no QP timing"))
    c = res.get("planner", {})
    if "todo" in c:
        lines.append(_todo("planner cycle alone", c["todo"]))
    else:
        for name, st in c.items():
            if not name.startswith("_") and isinstance(st, dict):
                lines.append(_row(f"planner: {name}", st, "µs", f"planner_speed ({c.get('_info', '')})"))
    pc = res.get("perception", {})
    if "todo" in pc:
        lines.append(_todo("camera render + ArUco detection", pc["todo"]))
    else:
        for name, st in pc.items():
            if isinstance(st, dict) and "median_ms" in st:
                lines.append(_row(f"perception: {name}", {"median": st["median_ms"], "p99": st["p99_ms"]}, "ms",
                                  f"perception_speed.bench_speed(frames={pc.get('_frames', '?')}), 30 Hz camera"))
    lines += ["", "Paper (i9-9880H laptop, C++): planner step 695 µs mean; controller step 642 ± 396 µs.", ""]
    return "\n".join(lines)


def write_perf(out: str | Path = "perf.md", scenario_name: Optional[str] = None, full_run: bool = True,
               command: str = "", duration: Optional[float] = None, **kwargs) -> Path:
    res = gather(scenario_name, full_run, duration, **kwargs)
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render(res, command))
    return path
