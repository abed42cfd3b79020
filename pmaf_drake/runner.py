"""Runs a scenario (full, kinematic or point-mass mode) and computes its metrics.

MODES: ``full`` the planner, the controller and the plant (arms, tray, cup in contact);
``kinematic`` the planner and the controller on kinematic arms (the paper's simulation setting:
the arms are where the controller commands them, the tray and cup carried rigidly, no dynamics);
``point_mass`` the planner alone on the control point."""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from pmaf_drake import metrics as M
from pmaf_drake.scenario import CONTROL_POINT_RADIUS, MODES, Scenario, start_absolute_position, validate_for_mode
from pmaf_drake.sim.progress import with_progress

# After the planner reports the goal reached, keep simulating this long so the tray settles.
SETTLE_AFTER_GOAL_S = M.TRAY_SETTLE_S



class TrayWait:
    """The stop rule of ``simulation.wait_for_tray``, once the planner's point reached the goal:
    stop when the tray (its measured absolute position) has been within ``radius`` of the goal
    for SETTLE_AFTER_GOAL_S, or when it has moved less than ``stall_distance`` over ``stall_time``
    (stuck). ``update(t, p)`` returns the reason to stop, or '' to go on. The duration still ends
    every run."""

    def __init__(self, goal, radius: float, stall_distance: float = M.TRAY_STALL_DISTANCE, stall_time: float = 2.0):
        self.goal = np.asarray(goal, float)
        self.radius = float(radius)
        self.stall_distance = float(stall_distance)
        self.stall_time = float(stall_time)
        self.t_in = None
        self.anchor = None  # (t, p) where the tray was when it last moved stall_distance

    def update(self, t: float, p) -> str:
        p = np.asarray(p, float)
        if np.linalg.norm(p - self.goal) <= self.radius:
            if self.t_in is None:
                self.t_in = t
            if t - self.t_in >= SETTLE_AFTER_GOAL_S:
                return "goal reached, the tray at the goal and settled"
        else:
            self.t_in = None
        if self.anchor is None or np.linalg.norm(p - self.anchor[1]) > self.stall_distance:
            self.anchor = (t, p.copy())
        elif t - self.anchor[0] >= self.stall_time and self.t_in is None:
            return "goal reached, the tray stopped short"
        return ""


@dataclass
class RunResult:
    metrics: dict
    logs: dict = field(default_factory=dict)
    station: Optional[object] = None


def run(scenario: Scenario, mode: str = "full", meshcat=None, output_dir: Optional[Path] = None,
        graphviz_file: Optional[str] = None, plots: bool = True, progress=None) -> RunResult:
    """Runs ``scenario`` in ``mode``; writes plots and the Meshcat replay into ``output_dir`` (when
    given) and the diagram's Graphviz source to ``graphviz_file``. ``progress(t, position,
    best_agent)``, when given, is called every PROGRESS_PERIOD_S of simulated time."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    validate_for_mode(scenario, mode)  # e.g. a landing in point-mass mode: refused, never dropped
    if output_dir is not None:
        Path(output_dir).mkdir(parents=True, exist_ok=True)
    if mode == "point_mass":
        return _run_point_mass(scenario, meshcat, output_dir, plots, progress)
    return _run_full(scenario, meshcat, output_dir, graphviz_file, plots, kinematic=(mode == "kinematic"),
                     progress=progress)


def _run_point_mass(scenario, meshcat, output_dir, plots, progress=None) -> RunResult:
    from pmaf_drake.sim.point_mass import run_point_mass

    m = M.empty_metrics(scenario, "point_mass")
    t0 = time.perf_counter()
    res = run_point_mass(scenario, meshcat=meshcat, progress=progress)
    wall = time.perf_counter() - t0
    pm = dict(res["metrics"] if "metrics" in res else res)
    timing = pm.pop("timing", {}) or {}
    for k, v in pm.items():
        if k in m and k != "timing":
            m[k] = v
    m["timing"].update({k: v for k, v in timing.items() if k in m["timing"]})
    m["timing"]["wall_time_s"] = m["timing"]["wall_time_s"] or wall
    m["initial_absolute_position"] = start_absolute_position(scenario).tolist()
    # no body: the task is the point's (the paper's criterion); the whole-body keys stay null
    m["paper_success"] = m["task_success"] = m["success"] = bool(m["success"])
    m["failures"] = [m["failure_reason"]] if m.get("failure_reason") else []
    if output_dir is not None and meshcat is not None:
        _save_replay(meshcat, output_dir)
    if plots and output_dir is not None:
        try:
            from pmaf_drake.plots.planner import plot_point_mass

            plot_point_mass(res, scenario, Path(output_dir))
        except ImportError:
            pass
    return RunResult(metrics=m, logs=res)


def _save_replay(meshcat, output_dir) -> None:
    html = meshcat.StaticHtml()
    Path(output_dir, "replay.html").write_text(html)


def _run_full(scenario, meshcat, output_dir, graphviz_file, plots, kinematic: bool = False,
              progress=None) -> RunResult:
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import EventStatus

    from pmaf_drake.station import build_station, loggers_and_visualizers

    station = build_station(scenario, meshcat=meshcat, kinematic=kinematic,
                            prebuild_callback=loggers_and_visualizers(scenario, meshcat))
    diagram = station.diagram
    if graphviz_file:
        Path(graphviz_file).write_text(diagram.GetGraphvizString(max_depth=1))
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    planner = station.systems.get("planner")
    state = {"t_reached": None}
    if planner is not None:
        planner_context = planner.GetMyContextFromRoot(context)
        reached_port = planner.GetOutputPort("reached")

    wait_for_tray = bool(scenario.simulation.wait_for_tray) and planner is not None
    if wait_for_tray:
        tray_position = _measured_tray_position(station, context)
        tray_wait = TrayWait(scenario.goal.position, scenario.goal.tolerance + M.TRAY_AT_GOAL_MARGIN)

    slac = station.systems.get("slac")
    if slac is not None:
        from pmaf_drake.slac import landing as L

        slac_context = slac.GetMyContextFromRoot(context)
        mode_port = slac.GetOutputPort("mode")
        state["t_done"] = None

    def monitor(root_context):
        if planner is None or not scenario.simulation.stop_at_goal:
            return EventStatus.Succeeded()
        t = root_context.get_time()
        if slac is not None:
            # landing scenes: the goal is only SLAC's approach point; stop once the landing is
            # DONE or FAILED (+0.5 s)
            if mode_port.Eval(slac_context)[0] >= L.Mode.DONE - 0.5:
                if state["t_done"] is None:
                    state["t_done"] = t
                elif t - state["t_done"] >= 0.5:
                    return EventStatus.ReachedTermination(diagram, "landing finished")
            return EventStatus.Succeeded()
        if state["t_reached"] is None:
            if reached_port.Eval(planner_context)[0] > 0.5:
                state["t_reached"] = t
        elif wait_for_tray:
            why = tray_wait.update(t, tray_position())
            if why:
                return EventStatus.ReachedTermination(diagram, why)
        elif t - state["t_reached"] >= SETTLE_AFTER_GOAL_S:
            return EventStatus.ReachedTermination(diagram, "goal reached and settled")
        return EventStatus.Succeeded()

    if progress is not None and "controller" in station.systems:
        ctrl = station.systems["controller"]
        monitor = with_progress(monitor, progress, ctrl.GetOutputPort("absolute_position"),
                                ctrl.GetMyContextFromRoot(context),
                                planner.GetOutputPort("best_agent") if planner is not None else None,
                                planner_context if planner is not None else None)
    if slac is None:
        simulator.set_monitor(monitor)
    if station.visualizer is not None:
        station.visualizer.StartRecording()
    simulator.Initialize()
    t0, c0, pc0 = time.perf_counter(), time.thread_time(), time.process_time()
    if slac is None:
        simulator.AdvanceTo(scenario.duration)
    else:
        from pmaf_drake.systems.slac import WeldRelease, advance_with_release

        advance_with_release(simulator, scenario.duration, WeldRelease(station.plant, slac, station.scene.welds),
                             monitor=monitor)
    wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
    process_cpu = time.process_time() - pc0
    if station.visualizer is not None:
        from pmaf_drake.systems.planner_viz import finish_drawing

        finish_drawing(diagram, context, [station.systems.get("planner_visualizer"),
                                          station.systems.get("task_stack_visualizer")])
        station.visualizer.StopRecording()
        station.visualizer.PublishRecording()
        if output_dir is not None:
            _save_replay(station.meshcat, output_dir)
    logs = extract_logs(station, context)
    m = full_metrics(scenario, station, context, logs, wall, cpu)
    m["timing"]["process_cpu_time_s"] = float(process_cpu)
    if plots and output_dir is not None:
        from pmaf_drake.plots.full_run import write_full_plots

        write_full_plots(scenario, logs, Path(output_dir), tray_tilt=measured_tray_tilt(station, logs))
        if scenario.landing is not None and "slac" in station.systems:
            from pmaf_drake.plots.landing import plot_landing

            # Like Fig. 14: wrench, position and surface-normal angle, contact instant marked.
            plot_landing(scenario.landing, station.plant, station.scene, logs, Path(output_dir) / "landing.png")
    return RunResult(metrics=m, logs=logs, station=station)


def _measured_tray_position(station, context):
    """A function giving the tray's measured absolute position now (the midpoint of the hands on the
    plant, what the metrics' tray_at_goal and tray_settled read); kinematic mode: the controller's
    absolute position (the arms are where it commands them)."""
    controller = station.systems["controller"]
    if station.kinematic:
        controller_context = controller.GetMyContextFromRoot(context)
        port = controller.GetOutputPort("absolute_position")
        return lambda: port.Eval(controller_context)
    plant_context = station.plant.GetMyContextFromRoot(context)
    ee_l, ee_r = station.scene.left_ee, station.scene.right_ee
    return lambda: 0.5 * (ee_l.CalcPoseInWorld(plant_context).translation()
                          + ee_r.CalcPoseInWorld(plant_context).translation())


def extract_logs(station, context) -> dict:
    logs = {}
    for name, sink in station.loggers.items():
        log = sink.FindLog(context)
        logs[name] = (log.sample_times().copy(), log.data().T.copy())
    return logs


def measured_tray_tilt(station, logs):
    """(t, deg): the tray's tilt (its z axis against the world's) at every logged plant state."""
    t, x = logs["plant_state"]
    _, R_tray, _, _, _ = _kinematics_from_plant_log(station, x[:, :station.plant.num_positions()])
    return t, M.tilt_deg(R_tray)


def _kinematics_from_plant_log(station, plant_q):
    """Per sample: measured absolute position, tray pose, cup pose in the tray frame, hands."""
    plant = station.plant
    scene = station.scene
    ctx = plant.CreateDefaultContext()
    tray = plant.GetBodyByName("tray", scene.tray)
    cup = plant.GetBodyByName("cup", scene.cup)
    ee_l, ee_r = scene.left_ee, scene.right_ee
    n = plant_q.shape[0]
    p_a = np.empty((n, 3))
    R_tray = np.empty((n, 3, 3))
    p_cup_T = np.empty((n, 3))
    R_cup = np.empty((n, 3, 3))
    X_tray_hands = np.empty((n, 2, 3))
    for k in range(n):
        plant.SetPositions(ctx, plant_q[k])
        X_WL = ee_l.CalcPoseInWorld(ctx)
        X_WR = ee_r.CalcPoseInWorld(ctx)
        p_a[k] = 0.5 * (X_WL.translation() + X_WR.translation())
        X_WT = plant.EvalBodyPoseInWorld(ctx, tray)
        X_WC = plant.EvalBodyPoseInWorld(ctx, cup)
        R_tray[k] = X_WT.rotation().matrix()
        p_cup_T[k] = X_WT.inverse().multiply(X_WC.translation())
        R_cup[k] = X_WC.rotation().matrix()
        X_tray_hands[k, 0] = X_WT.inverse().multiply(X_WL.translation())
        X_tray_hands[k, 1] = X_WT.inverse().multiply(X_WR.translation())
    return p_a, R_tray, p_cup_T, R_cup, X_tray_hands


def _paper_success(m: dict, kinematic: bool) -> list[str]:
    """Sets ``m["paper_success"]`` by the authors' criterion (the planned point at the goal, its
    sphere clear, joints inside their limits, and with a plant the tray held and the cup kept);
    returns the reasons it failed (the landing adds its own)."""
    m["paper_success"] = bool(m["reached_goal"] and (m["control_point_clearance_m"] is None
                                               or m["control_point_clearance_m"] >= 0.0)
                        and not m["joint_limit_violation"]
                        and (kinematic or (m["tray_held"] and m["cup_on_tray"])))
    reasons = []
    if not m["reached_goal"]:
        reasons.append("timeout: goal not reached within duration")
    if m["control_point_clearance_m"] is not None and m["control_point_clearance_m"] < 0:
        reasons.append("control sphere entered an obstacle")
    if m["joint_limit_violation"]:
        reasons.append("joint limit violated")
    if not kinematic and not m["tray_held"]:
        reasons.append("tray not held")
    if not kinematic and not m["cup_on_tray"]:
        reasons.append("cup left the tray")
    return reasons


def _timing(m: dict, station, context, wall_time, cpu_time) -> None:
    """The run's timers into ``m["timing"]``: planner cycle, controller step, simulated and wall time."""
    m["timing"]["planner_cycle_us"] = M.stats_us(station.timing.get("planner"))
    m["timing"]["controller_step_us"] = M.stats_us(getattr(station.systems.get("controller"), "step_times", None))
    speculation = getattr(station.systems.get("planner"), "speculation", None)
    if speculation is not None:
        m["timing"]["planner_predictions_started_early"] = {"hits": speculation.hits, "misses": speculation.misses}
    sim_time = float(context.get_time())
    m["timing"]["sim_time_s"] = sim_time
    m["timing"]["wall_time_s"] = float(wall_time)
    m["timing"]["real_time_factor"] = sim_time / wall_time if wall_time > 0 else None
    # CPU time of the simulating thread: on a shared VM the wall time also counts the time the
    # hypervisor gave the CPU to others (steal), which says nothing about the loop's cost
    if cpu_time is not None and cpu_time > 0:
        m["timing"]["cpu_time_s"] = float(cpu_time)
        m["timing"]["cpu_real_time_factor"] = sim_time / cpu_time


def full_metrics(scenario, station, context, logs, wall_time, cpu_time=None) -> dict:
    from pmaf_drake.robot import Q_MAX, Q_MIN

    kinematic = station.kinematic
    m = M.empty_metrics(scenario, "kinematic" if kinematic else "full")
    plant = station.plant
    scene = station.scene
    t, x = logs["plant_state"]
    nq = plant.num_positions()
    plant_q = x[:, :nq]
    p_a, R_tray, p_cup_T, R_cup, tray_hands = _kinematics_from_plant_log(station, plant_q)
    m["initial_absolute_position"] = p_a[0].tolist()

    # Goal and path.
    if "reached" in logs:
        t_reach, reached = logs["reached"]
        t_goal = M.first_reached_time(t_reach, reached)
    else:  # planner 'none': the arms hold their start pose
        t_goal = None
    m["reached_goal"] = t_goal is not None
    m["time_to_goal_s"] = t_goal
    goal = np.asarray(scenario.goal.position)
    m["final_goal_error_m"] = float(np.linalg.norm(p_a[-1] - goal))
    # The authors' success counts the *planned* point reaching the goal; whether the tray followed
    # it there is reported beside (a joint held at its limit can stop the tray centimetres short).
    goal_radius = scenario.goal.tolerance + M.TRAY_AT_GOAL_MARGIN
    m["tray_at_goal"] = bool(m["final_goal_error_m"] <= goal_radius)
    m["tray_settled"] = M.tray_settled(t, p_a, goal, goal_radius)
    upto = t <= (t_goal if t_goal is not None else np.inf)
    m["path_length_m"] = M.path_length(p_a[upto])
    m["absolute_position_drift_m"] = float(np.max(np.linalg.norm(p_a - p_a[0], axis=1)))
    m["workspace_violation_m"] = M.workspace_violation(p_a[upto], scenario.planner.workspace_limits)
    m["left_workspace"] = m["workspace_violation_m"] > 1e-3
    m["min_reach_margin"] = M.min_reach_margin(p_a[upto], scenario)

    # Obstacles: control point and whole body.
    t_obs, obs = logs["obstacles_true"]
    n_o = len(scenario.obstacles)
    if n_o:
        o = obs.reshape(obs.shape[0], n_o, 10)
        k = min(o.shape[0], p_a.shape[0])
        m["control_point_clearance_m"] = M.control_point_clearance(
            p_a[:k], o[:k, :, 0:3], o[:k, :, 3:6], o[:k, :, 9] > 0.5, CONTROL_POINT_RADIUS)
        _, clear = logs["clearance"]
        m["min_clearance_m"] = float(np.min(clear))
        m["collision"] = bool(np.min(clear) < 0.0)
        if "closest_body" in logs:
            names = station.systems["clearance"].body_names
            m["min_clearance_body"], m["contacts"] = M.contact_summary(clear, logs["closest_body"][1], names)
        contact = station.systems.get("contact_monitor")
        if contact is not None:  # every plant step, not only the 10 ms log samples
            rec = contact.record(contact.GetMyContextFromRoot(context))
            if rec["min_clearance_m"] is not None:
                m["min_clearance_m"] = rec["min_clearance_m"]
                m["min_clearance_body"] = rec["min_clearance_body"]
                m["collision"] = bool(rec["min_clearance_m"] <= 0.0)
            m["contacts"] = rec["contacts"]
            m["first_contact"] = rec["first_contact"]
    else:
        m["collision"] = False

    # Joints.
    arm_q = np.hstack([plant_q[:, plant.GetJointByName(f"panda_joint{j + 1}", inst).position_start()][:, None]
                       for inst in (scene.left, scene.right) for j in range(7)])
    q_min = np.r_[Q_MIN, Q_MIN]
    q_max = np.r_[Q_MAX, Q_MAX]
    m["joint_limit_violation"] = M.joint_limit_violation(arm_q, q_min, q_max)

    # Tray and cup.
    m["max_tilt_deg"] = float(np.max(M.tilt_deg(R_tray)))
    m["max_yaw_deg"] = float(np.max(np.abs(M.yaw_deviation_deg(R_tray))))
    released = False
    if not kinematic:  # kinematic mode: the tray and the cup are carried rigidly (null: not simulated)
        hands_drift = np.max(np.linalg.norm(tray_hands - tray_hands[0], axis=2))
        welds_active = all(plant.GetConstraintActiveStatus(plant.GetMyContextFromRoot(context), cid)
                           for cid in scene.welds)
        released = scenario.landing is not None and not welds_active
        m["tray_held"] = bool(hands_drift < 0.005 and (welds_active or released))
        cup_shift = np.linalg.norm(p_cup_T[:, :2] - p_cup_T[0, :2], axis=1)
        cup_upright = R_cup[:, 2, 2] > np.cos(np.radians(20.0))
        m["max_cup_shift_mm"] = 1000.0 * float(np.max(cup_shift))   # how far the cup slid on the tray
        m["cup_on_tray"] = bool(np.max(cup_shift) < 0.02 and np.all(cup_upright)
                                and np.max(np.abs(p_cup_T[:, 2] - p_cup_T[0, 2])) < 0.01)

    # Planner and controller.
    if "best_agent" in logs:
        _, best = logs["best_agent"]
        m["agent_switches"] = M.count_switches(best)
        _, status = logs["planner_status"]
        m["planner_status"] = int(np.max(status)) if status.size else None
        _, terr = logs["tracking_error"]
        e = np.linalg.norm(terr, axis=1) * 1e3
        m["tracking_error_mm"] = {"mean": float(np.mean(e)), "max": float(np.max(e))}
        t_ref, ref = logs["reference"]
        m["plan_lag_mm"] = M.plan_lag(t_ref, ref, t, p_a, t_goal)

    # Commanded joint accelerations against the Panda's published limits (controller state; a real
    # robot's interface rejects a command beyond them; nothing here limits them)
    ctrl = station.systems.get("controller")
    if ctrl is not None:
        xc = ctrl.core_state(ctrl.GetMyContextFromRoot(context))
        S = ctrl.core.layout
        m["max_joint_acceleration_ratio"] = float(xc[S.qdd_peak])
        m["joint_acceleration_over_limit_s"] = float(xc[S.qdd_over]) * ctrl.period
        guard = ctrl.guard_record(ctrl.GetMyContextFromRoot(context))
        if guard is not None:
            guard["stop"] = ctrl.stop_record(ctrl.GetMyContextFromRoot(context))
            m["clearance_guard"] = guard
    limits = station.systems.get("command_limits")
    if limits is not None:
        m["command_limits"] = limits.record(limits.GetMyContextFromRoot(context))
        m["within_limits"] = M.commands_within_limits(m["command_limits"])

    reasons = _paper_success(m, kinematic)
    _timing(m, station, context, wall_time, cpu_time)

    if scenario.perception.source != "ground_truth" and "estimator" in station.systems:
        from pmaf_drake.perception.metrics import perception_metrics_from_logs

        m["perception"] = perception_metrics_from_logs(scenario, logs)
    if "contact_observer" in station.systems:
        from pmaf_drake.contact_metrics import payload_inertial_force, unexpected_contact_from_logs

        payload = None
        if "plant_state" in logs and "observer_combined_wrench" in logs:
            t_obs = np.asarray(logs["observer_combined_wrench"][0])
            t_x, x = (np.asarray(a) for a in logs["plant_state"])
            n = min(t_obs.size, t_x.size)
            payload = payload_inertial_force(station.plant, [station.scene.tray, station.scene.cup], t_x[:n], x[:n],
                                             station.systems["contact_observer"].gain)
        m["unexpected_contact"] = unexpected_contact_from_logs(logs, payload)
    if scenario.landing is not None and "slac" in station.systems:
        from pmaf_drake.landing_metrics import landing_metrics_from_logs

        lm = landing_metrics_from_logs(scenario, station, logs)
        m["landed"] = lm["landed"]
        m["landing"] = lm["landing"]
        # the hands let go of the tray at the release: "held" counts until then
        t_rel = lm["landing"].get("release_time_s")
        if t_rel is not None and released:
            pre = t < t_rel
            drift = np.max(np.linalg.norm(tray_hands[pre] - tray_hands[0], axis=2)) if pre.any() else 0.0
            m["tray_held"] = bool(drift < 0.005)
        reasons = [r for r in reasons if r != "tray not held"]
        if not m["tray_held"]:
            reasons.append("tray not held")
        if not m["landed"]:
            reasons.append("not landed")
        m["paper_success"] = not reasons
    stop = None
    if ctrl is not None and hasattr(ctrl, "stop_record") and not (m["tray_at_goal"] and m["tray_settled"]):
        stop = ctrl.stop_record(ctrl.GetMyContextFromRoot(context))  # e.g. no contact-free passage
    M.set_task_outcome(m, stop)
    return m
