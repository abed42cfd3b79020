"""Point-mass mode: the planner alone on the control point (no robots), as a small Drake diagram.

    ObstacleSource --obstacles--> MultiAgentPlanner --reference[0:3]--> (its own absolute_position)

The planner's reference position is fed back as the measured absolute position (perfect tracking),
so the control point is the planner's real agent. The run ends when the planner reports ``reached``
(within the scenario's goal tolerance) or at ``scenario.duration`` (then a failure).
"""
from __future__ import annotations

import time

import numpy as np

from pmaf_drake.metrics import min_reach_margin
from pmaf_drake.planning.ellipsoid import closest_point

CONTROL_POINT_RADIUS = 0.05
# The point-mass view (no arms to keep apart): from the side of the start-goal line, which runs
# along x in the shipped scenes, so that the path is not foreshortened.
POINT_MASS_VIEWS = ((70, 35), (-70, 35), (50, 50), (-50, 50), (70, 60))


def build_point_mass_diagram(scenario, meshcat=None, timing_log=None, start_position=None):
    """Returns (diagram, planner, obstacle_source, loggers dict, visualizer). With ``meshcat``: the
    obstacles on a SceneGraph drawn by a ``MeshcatVisualizer`` (``visualizer``; None without
    Meshcat, which records them for the replay), the start, the goal marker, the camera framing
    them, and the planner's paths (:func:`add_point_mass_view`)."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Demultiplexer, LogVectorOutput

    from pmaf_drake.scenario import start_absolute_position
    from pmaf_drake.scene import planner_body_boxes, planner_reach_map
    from pmaf_drake.systems.obstacles import ObstacleSource
    from pmaf_drake.systems.planner import MultiAgentPlanner

    p0 = start_absolute_position(scenario) if start_position is None else np.asarray(start_position, float)
    builder = DiagramBuilder()
    scene_graph = None
    if meshcat is not None:
        from pydrake.geometry import SceneGraph

        scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    source = builder.AddNamedSystem("obstacles", ObstacleSource(scenario.obstacles, scene_graph))
    if scene_graph is not None:
        builder.Connect(source.GetOutputPort("geometry_pose"), scene_graph.get_source_pose_port(source.source_id))
    planner = builder.AddNamedSystem("planner", MultiAgentPlanner(
        scenario.planner, scenario.goal.position, len(scenario.obstacles), seed=scenario.seed,
        goal_tolerance=scenario.goal.tolerance, start_position=p0, timing_log=timing_log,
        body_boxes=planner_body_boxes(scenario.planner, scenario.robot), reach_map=planner_reach_map(scenario.planner, scenario.robot), obstacle_forecast=source.obstacles_at))
    demux = builder.AddNamedSystem("reference_split", Demultiplexer([3, 3]))
    builder.Connect(source.GetOutputPort("obstacles"), planner.GetInputPort("obstacles"))
    builder.Connect(planner.GetOutputPort("reference"), demux.get_input_port(0))
    builder.Connect(demux.get_output_port(0), planner.GetInputPort("absolute_position"))
    period = planner.period
    loggers = {name: LogVectorOutput(planner.GetOutputPort(name), builder, publish_period=period)
               for name in ("reference", "best_agent", "agent_costs", "status", "d_min")}
    visualizer = None
    if meshcat is not None:
        visualizer = add_point_mass_view(builder, scenario, meshcat, scene_graph, planner, p0)
    return builder.Build(), planner, source, loggers, visualizer


def add_point_mass_view(builder, scenario, meshcat, scene_graph, planner, start):
    """Meshcat for the planner alone: the obstacles (MeshcatVisualizer on ``scene_graph``), the
    start (a black dot), the goal marker, the camera on the start, the goal and the obstacles, no
    axes or grid, and the planner's paths with the best agent and the legend on the heads-up panel.
    Returns the visualizer."""
    from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Rgba, Sphere
    from pydrake.math import RigidTransform

    from pmaf_drake.scenario import TABLE_TOP_Z
    from pmaf_drake.systems import meshcat_view as mv
    from pmaf_drake.systems.planner_viz import PlannerVisualizer

    meshcat.Delete()
    meshcat.Delete(mv.HUD)
    visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                                MeshcatVisualizerParams(publish_period=scenario.simulation.publish_period))
    mv.hide_helpers(meshcat)
    mv.draw_goal(meshcat, scenario.goal.position, TABLE_TOP_Z)
    meshcat.SetObject("start", Sphere(0.02), Rgba(0.1, 0.1, 0.1, 1.0))
    meshcat.SetTransform("start", RigidTransform(np.asarray(start, float)))
    core = np.vstack([start, scenario.goal.position])
    mv.frame_camera(meshcat, mv.framing_points(core, mv.obstacle_extent_points(scenario.obstacles, scenario.duration),
                                               pad=0.3),
                    targets=core, obstacles=mv.obstacles_at_start(scenario.obstacles), candidates=POINT_MASS_VIEWS)
    viz = builder.AddNamedSystem("planner_viz", PlannerVisualizer(meshcat, planner.heuristics))
    builder.Connect(planner.GetOutputPort("predicted_paths"), viz.GetInputPort("predicted_paths"))
    builder.Connect(planner.GetOutputPort("best_agent"), viz.GetInputPort("best_agent"))
    builder.Connect(planner.GetOutputPort("reference"), viz.GetInputPort("reference"))
    return visualizer


def clearance_along(times, positions, source) -> np.ndarray:
    """Distance from each logged position to the nearest true obstacle surface minus the 5 cm sphere."""
    out = np.full(len(times), np.inf)
    for k, (t, p) in enumerate(zip(times, positions)):
        flat = source.obstacles_at(float(t)).reshape(-1, 10)
        valid = flat[:, 9] > 0.5
        if valid.any():
            _, sd, _ = closest_point(p[None], flat[valid, 0:3], flat[valid, 3:6])
            out[k] = float(sd.min()) - CONTROL_POINT_RADIUS
    return out


def run_point_mass(scenario, meshcat=None, start_position=None, progress=None) -> dict:
    """Simulates the planner alone until it reaches the goal or ``scenario.duration``; returns metrics.
    ``progress(t, position, best_agent)``, when given, is called as the run goes (sim.progress.with_progress).

    Success = reached and no collision of the 5 cm control sphere. The largest excursion beyond the
    scenario's (soft) workspace limits is reported separately (``workspace_violation_m``,
    ``left_workspace`` beyond 1 mm). Keys: scenario, planner, mode, success, failure_reason,
    workspace_violation_m, left_workspace, reached_goal, time_to_goal_s, collision,
    control_point_clearance_m, path_length_m, agent_switches, status, timing {planner_cycle_us {median,
    p99, max, n}}, and ``trajectories`` (t, position, velocity, best_agent, agent_costs, clearance_m).
    """
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import EventStatus

    from pmaf_drake.planning.planner import STATUS_NAMES

    timing: list = []
    diagram, planner, source, loggers, visualizer = build_point_mass_diagram(scenario, meshcat, timing,
                                                                             start_position)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    planner_context = planner.GetMyContextFromRoot(context)
    reached_port = planner.GetOutputPort("reached")

    def monitor(root_context):
        if reached_port.Eval(planner.GetMyContextFromRoot(root_context))[0] > 0.5:
            return EventStatus.ReachedTermination(planner, "goal reached")
        return EventStatus.DidNothing()

    if progress is not None:
        from pmaf_drake.sim.progress import with_progress

        monitor = with_progress(monitor, progress, planner.GetOutputPort("reference"), planner_context,
                                planner.GetOutputPort("best_agent"), planner_context)
    simulator.set_monitor(monitor)
    if visualizer is not None:
        visualizer.StartRecording()
    wall0 = time.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(float(scenario.duration))
    wall = time.perf_counter() - wall0
    if visualizer is not None:
        from pmaf_drake.systems.planner_viz import finish_drawing

        finish_drawing(diagram, context, [diagram.GetSubsystemByName("planner_viz")])
        visualizer.StopRecording()
        visualizer.PublishRecording()
    state = planner.get_planner_state(planner_context)
    logs = {k: v.FindLog(context) for k, v in loggers.items()}
    t = logs["reference"].sample_times()
    ref = logs["reference"].data().T
    pos, vel = ref[:, :3], ref[:, 3:]
    clearance = clearance_along(t, pos, source)
    reached = bool(state.reached)
    if reached:
        k_goal = int(np.argmax(np.linalg.norm(pos - np.asarray(scenario.goal.position), axis=1)
                               < scenario.goal.tolerance))
        time_to_goal = float(t[k_goal]) if np.linalg.norm(pos[k_goal] - scenario.goal.position) < \
            scenario.goal.tolerance else float(context.get_time())
    else:
        k_goal = len(t) - 1
        time_to_goal = None
    seg = np.linalg.norm(np.diff(pos[: k_goal + 1], axis=0), axis=1)
    min_clear = float(np.min(clearance)) if clearance.size else float("inf")
    collision = bool(min_clear < 0.0)
    lim = np.asarray(scenario.planner.workspace_limits, float)
    upto = pos[: k_goal + 1]
    excess = np.maximum(upto - lim[0::2], 0.0) + np.maximum(lim[1::2] - upto, 0.0)
    ws_excess = float(excess.max()) if excess.size else 0.0
    left_ws = ws_excess > 1e-3
    reasons = []  # same wording as the full-mode runner
    if not reached:
        reasons.append("timeout: goal not reached within duration")
    if collision:
        reasons.append("control sphere entered an obstacle")
    failure = "; ".join(reasons) or None
    best = logs["best_agent"].data()[0]
    switches = int(np.count_nonzero(np.diff(best[: k_goal + 1]) != 0)) if best.size else 0
    cyc = np.asarray(timing) * 1e6
    timing_out = {"planner_cycle_us": {"median": float(np.median(cyc)) if cyc.size else None,
                                       "p99": float(np.percentile(cyc, 99)) if cyc.size else None,
                                       "max": float(cyc.max()) if cyc.size else None, "n": int(cyc.size)},
                  "wall_time_s": wall, "sim_time_s": float(context.get_time()),
                  "real_time_factor": float(context.get_time()) / wall if wall > 0 else None}
    return {
        "scenario": scenario.name,
        "planner": scenario.planner.kind,
        "mode": "point_mass",
        "success": bool(reached and not collision),
        "failure_reason": failure,
        "workspace_violation_m": ws_excess,
        "left_workspace": bool(left_ws),
        "min_reach_margin": min_reach_margin(upto, scenario),
        "reached_goal": reached,
        "time_to_goal_s": time_to_goal,
        "collision": collision,
        "control_point_clearance_m": min_clear if np.isfinite(min_clear) else None,
        "path_length_m": float(seg.sum()),
        "agent_switches": switches,
        "status": STATUS_NAMES.get(int(state.status), str(state.status)),
        "planner_status": int(np.max(logs["status"].data())) if logs["status"].data().size else None,
        "min_clearance_m": min_clear + CONTROL_POINT_RADIUS if np.isfinite(min_clear) else None,
        "heuristics": list(planner.heuristics),
        "best_agents_used": sorted({int(b) for b in best}),
        "timing": timing_out,
        "trajectories": {"t": t, "position": pos, "velocity": vel, "best_agent": best,
                         "agent_costs": logs["agent_costs"].data().T, "clearance_m": clearance},
    }


# Paper Table IV (Dual Arm Static 1-3) and the shipped dynamic examples of Table III's set.
PAPER_TABLE_IV = {
    "dual_arm_static_1": {"cfp": (True, 1.37, 1), "cf": (True, 1.37, None), "mfi": (False, None, None),
                          "apf": (False, None, None)},
    "dual_arm_static_2": {"cfp": (True, 1.66, 0), "cf": (True, 1.66, None), "mfi": (False, None, None),
                          "apf": (False, None, None)},
    "dual_arm_trap": {"cfp": (True, 1.51, 1), "cf": (True, 1.67, None), "mfi": (True, 2.35, None),
                      "apf": (False, None, None)},
}
SHIPPED = ("dual_arm_static_1", "dual_arm_static_2", "dual_arm_trap", "dual_arm_dyn_1", "dual_arm_dyn_2",
           "dual_arm_dyn_3")


def paper_table(scenes=SHIPPED, planners=("cfp", "cf", "mfi", "apf"), text: str = "") -> list[dict]:
    """Runs every (scene, planner) in point-mass mode; rows with our metrics and the paper's values."""
    from pmaf_drake.scenario import load_scenario

    rows = []
    for name in scenes:
        for kind in planners:
            merged = "{planner: {kind: %s}}" % kind if not text else text.replace("KIND", kind)
            sc = load_scenario(name, text=merged)
            m = run_point_mass(sc)
            paper = PAPER_TABLE_IV.get(name, {}).get(kind, (None, None, None))
            rows.append({"scene": name, "planner": kind, "success": m["success"], "reached": m["reached_goal"],
                         "collision": m["collision"], "clearance_m": m["control_point_clearance_m"],
                         "workspace_violation_m": m["workspace_violation_m"],
                         "path_length_m": m["path_length_m"] if m["reached_goal"] else None,
                         "time_to_goal_s": m["time_to_goal_s"], "switches": m["agent_switches"],
                         "cycle_median_us": m["timing"]["planner_cycle_us"]["median"],
                         "paper_success": paper[0], "paper_path_length_m": paper[1], "paper_switches": paper[2]})
            print(_row_text(rows[-1]), flush=True)
    return rows


def _row_text(r) -> str:
    def f(v, fmt="{:.3f}"):
        return "-" if v is None else (fmt.format(v) if isinstance(v, float) else str(v))

    pp = r["paper_path_length_m"]
    dev = "" if (pp is None or r["path_length_m"] is None) else f" ({100 * (r['path_length_m'] / pp - 1):+.1f}%)"
    return (f"| {r['scene']} | {r['planner']} | {'yes' if r['success'] else 'no'} | {f(r['path_length_m'])}{dev} | "
            f"{f(r['clearance_m'], '{:.4f}')} | {f(r['workspace_violation_m'], '{:.3f}')} | "
            f"{f(r['time_to_goal_s'], '{:.2f}')} | {r['switches'] if r['planner'] == 'cfp' else '-'} | "
            f"{'-' if r['paper_success'] is None else ('yes' if r['paper_success'] else 'no')} | {f(pp, '{:.2f}')} | "
            f"{f(r['paper_switches'])} |")


TABLE_HEADER = ("| scene | planner | success | path length [m] (vs paper) | control-sphere clearance [m] | beyond workspace [m] | "
                "time to goal [s] | switches | paper success | paper path [m] | paper switches |\n"
                "|---|---|---|---|---|---|---|---|---|---|---|")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(prog="python -m pmaf_drake.sim.point_mass",
                                 description="Point-mass runs of the shipped scenes vs the paper's Table IV.")
    ap.add_argument("--scenes", default=",".join(SHIPPED))
    ap.add_argument("--planners", default="cfp,cf,mfi,apf")
    ap.add_argument("--scenario_text", default="",
                    help="YAML merged on every scene; the word KIND is replaced by the planner kind")
    a = ap.parse_args()
    print(TABLE_HEADER)
    paper_table(a.scenes.split(","), a.planners.split(","), a.scenario_text)
