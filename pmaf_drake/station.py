"""Scenario → Drake diagram.

``build_station(scenario)`` wires, in one ``DiagramBuilder``:

    ObstacleSource ──obstacles──▶ [ObstacleEstimator / noise] ──▶ MultiAgentPlanner (100 Hz)
          │ geometry_pose                                              │ reference, d_min
          ▼                                                            ▼
      SceneGraph ◀──── MultibodyPlant (SAP, 1 ms) ◀── desired state ── CostpController (1 kHz)
          │                    ▲       ▲ actuation                      ▲ arm states
          │                    │       └────────── GravityFeedforward ──┘
          └─ query ─▶ ClearanceMonitor (10 ms logs), ContactMonitor (every step);
             CommandLimitMonitor on the controller's commanded q (and Slac, RgbdSensor when configured)

as a short sequence of ``add_<part>(builder, station, section, ...)`` steps, in the manner of Drake's
``examples/hardware_sim`` (``run()``) and ``manipulation/station.py`` (``MakeHardwareStation``). Each
step builds its systems from the scenario section it is about and the explicit values the station
works out (the start position, the guard's shapes, the planner's speed limit for the controller), and
records them in the :class:`Station`. Loggers and visualisers attach from outside through
``prebuild_callback(builder, station)``, called just before the diagram is built:
:func:`add_loggers` (the signals the metrics read) and :func:`add_visualizers` (Meshcat);
:func:`loggers_and_visualizers` gives the runner's callback.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, SceneGraph
from pydrake.multibody.plant import AddMultibodyPlant, ContactModel, MultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, VectorLogSink
from pydrake.systems.rendering import MultibodyPositionToGeometryPose

from pmaf_drake.scenario import Scenario, start_absolute_position, validate_for_mode
from pmaf_drake.scene import (add_dual_panda_scene, guard_primitives, planner_body_boxes, planner_reach_map,
                              start_desired_state, surface_pose)
from pmaf_drake.slac.config import LandingConfig
from pmaf_drake.systems.controller import CostpController
from pmaf_drake.systems.gravity import GravityFeedforward
from pmaf_drake.systems.kinematic_robot import KinematicArms
from pmaf_drake.systems.marker_geometry import obstacle_marker_geometry
from pmaf_drake.systems.monitors import (ClearanceMonitor, CommandLimitMonitor, ContactMonitor, geometry_body_names,
                                         plant_proximity_geometries)
from pmaf_drake.systems.obstacles import ObstacleSource
from pmaf_drake.systems.perception import add_obstacle_estimation
from pmaf_drake.systems.planner import MultiAgentPlanner
from pmaf_drake.systems.planner_viz import PlannerVisualizer
from pmaf_drake.systems.sample_hold import SampleAndHold
from pmaf_drake.systems.slac import Slac
from pmaf_drake.systems.task_viz import TaskStackVisualizer
from pmaf_drake.systems.momentum_observer import MomentumObserverWrenchEstimator
from pmaf_drake.systems.wrench_estimator import WrenchEstimator

LOG_PERIOD = 0.01


@dataclass
class Station:
    diagram: object
    plant: object
    scene_graph: object
    scene: object  # pmaf_drake.scene.SceneHandles
    systems: dict = field(default_factory=dict)
    # Wall-clock durations (s) of every planner cycle / controller step: diagnostics, not state.
    timing: dict = field(default_factory=dict)
    loggers: dict = field(default_factory=dict)
    meshcat: Optional[object] = None
    visualizer: Optional[object] = None
    kinematic: bool = False  # kinematic mode: the plant is not simulated (KinematicArms)
    # Output ports the steps want logged (name -> port), in the order they were added.
    log_ports: dict = field(default_factory=dict)
    # The obstacle list the planner reads (the true one, or the estimate).
    obstacle_estimate_port: Optional[object] = None
    # What the perception step added besides the estimator: camera pose and info for the visualisers.
    perception: dict = field(default_factory=dict)


def add_slac(builder, plant, scene, cfg: LandingConfig, *, gravity=None, planner_reference=None,
             name_prefix: str = "") -> dict:
    """Adds ``WrenchEstimator`` and ``Slac`` to ``builder`` and wires them to the plant (arm states,
    net actuation), to ``gravity`` (a ``GravityFeedforward``: its ``payload_scale``) and to
    ``planner_reference`` (an output port, passed through while IDLE) when given.

    Returns ``{"estimator", "slac", "log_ports"}``; still to connect by the caller: ``slac``'s
    ``reference``, ``tilt_enabled``, ``admittance_omega`` / ``admittance_velocity`` to the
    controller, and the ``WeldRelease`` / ``advance_with_release`` run loop.
    """
    if cfg.wrench_estimate == "momentum_observer":
        est = builder.AddNamedSystem(name_prefix + "wrench_estimator", MomentumObserverWrenchEstimator(
            plant, {"left": scene.left, "right": scene.right}, period=plant.time_step()))
    else:
        est = builder.AddNamedSystem(name_prefix + "wrench_estimator",
                                     WrenchEstimator(plant, {"left": scene.left, "right": scene.right}))
    slac = builder.AddNamedSystem(name_prefix + "slac", Slac(plant, cfg, scene.left, scene.right))
    for name, arm in (("left", scene.left), ("right", scene.right)):
        builder.Connect(plant.get_state_output_port(arm), est.GetInputPort(f"{name}_state"))
        builder.Connect(plant.get_net_actuation_output_port(arm), est.GetInputPort(f"{name}_actuation"))
        builder.Connect(plant.get_state_output_port(arm), slac.GetInputPort(f"{name}_state"))
    builder.Connect(est.GetOutputPort("combined_wrench"), slac.GetInputPort("combined_wrench"))
    if gravity is not None:
        builder.Connect(slac.GetOutputPort("payload_scale"), gravity.GetInputPort("payload_scale"))
    if planner_reference is not None:
        builder.Connect(planner_reference, slac.GetInputPort("planner_reference"))
    return {"estimator": est, "slac": slac, "log_ports": landing_log_ports(plant, est, slac)}


def landing_log_ports(plant, estimator, slac) -> dict:
    """The signals :func:`pmaf_drake.landing_metrics.landing_metrics_from_logs` needs, by log name."""
    return {
        "plant_state": plant.get_state_output_port(),
        "combined_wrench": estimator.GetOutputPort("combined_wrench"),
        "left_wrench": estimator.GetOutputPort("left_wrench"),
        "right_wrench": estimator.GetOutputPort("right_wrench"),
        "slac_mode": slac.GetOutputPort("mode"),
        "slac_contact": slac.GetOutputPort("contact"),
        "slac_reference": slac.GetOutputPort("reference"),
        "slac_state": slac.GetOutputPort("landing_state"),
    }


def add_plant(builder, simulation, kinematic: bool):
    """The plant and the SceneGraph. In kinematic mode the plant only holds the models and poses
    their geometry; it is not part of the diagram."""
    if kinematic:
        scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
        plant = MultibodyPlant(simulation.time_step)
        plant.RegisterAsSourceForSceneGraph(scene_graph)
        return plant, scene_graph
    contact_model = ("hydroelastic_with_fallback" if simulation.contact_model == "hydroelastic_with_fallback"
                     else "point")
    config = MultibodyPlantConfig(time_step=simulation.time_step, discrete_contact_approximation="sap",
                                  contact_model=contact_model)
    return AddMultibodyPlant(config, builder)


def add_scene(plant, robot, simulation, landing: Optional[LandingConfig]):
    """The models (:func:`pmaf_drake.scene.add_dual_panda_scene`) at the robot section's start joints,
    the landing surface when there is a landing; finalises the plant."""
    scene = add_dual_panda_scene(plant, robot.q_left, robot.q_right,
                                 landing_surface_pose=surface_pose(landing) if landing is not None else None,
                                 cup_contact=simulation.cup_contact, finalize=False)
    if simulation.contact_model == "point":
        plant.set_contact_model(ContactModel.kPoint)
    plant.Finalize()
    return scene


def add_kinematic_arms(builder, station: Station, control_period: float):
    """Kinematic mode: :class:`KinematicArms` put the arms where the controller commands them and pose
    the plant's geometry."""
    plant, scene_graph = station.plant, station.scene_graph
    arms = builder.AddNamedSystem("kinematic_arms", KinematicArms(plant, station.scene, control_period))
    to_pose = builder.AddNamedSystem("plant_geometry_pose", MultibodyPositionToGeometryPose(plant))
    builder.Connect(arms.GetOutputPort("plant_positions"), to_pose.get_input_port())
    builder.Connect(to_pose.get_output_port(), scene_graph.get_source_pose_port(plant.get_source_id()))
    station.systems["kinematic_arms"] = arms
    return arms


def add_obstacles(builder, station: Station, obstacles, perception):
    """The obstacle source (and the obstacles' ArUco plates when the camera is on); contact between
    the obstacles and the plant is filtered out."""
    plant, scene_graph = station.plant, station.scene_graph
    marker_geometry = obstacle_marker_geometry(obstacles, perception) if perception.source == "camera" else None
    source = builder.AddNamedSystem("obstacles", ObstacleSource(obstacles, scene_graph,
                                                                marker_geometry=marker_geometry))
    builder.Connect(source.GetOutputPort("geometry_pose"), scene_graph.get_source_pose_port(source.source_id))
    all_plant_geoms = plant_proximity_geometries(
        plant, scene_graph.model_inspector(), [ModelInstanceIndex(i) for i in range(plant.num_model_instances())])
    source.exclude_contact_with(scene_graph, all_plant_geoms)
    station.systems["obstacles"] = source
    return source


def add_perception(builder, station: Station, perception, obstacles, scenario_seed: int, meshcat=None):
    """What the planner believes about the obstacles: the truth, the truth with noise, or the camera
    and the estimator. ``meshcat``: the estimate (and the camera's frustum) drawn there."""
    source = station.systems["obstacles"]
    port, parts = add_obstacle_estimation(builder, obstacles, perception, source.GetOutputPort("obstacles"),
                                          scene_graph=station.scene_graph, meshcat=meshcat,
                                          scenario_seed=scenario_seed)
    for key in ("estimator", "camera"):
        if parts.get(key) is not None:
            station.systems[key] = parts[key]
    station.perception = parts
    if parts.get("estimator") is not None and parts["estimator"].HasOutputPort("detected"):
        # Same period as the obstacle logs, so the metrics can pair the samples.
        station.log_ports["perception_detected"] = parts["estimator"].GetOutputPort("detected")
    station.obstacle_estimate_port = port
    return port


def add_gravity_feedforward(builder, station: Station, simulation):
    """Gravity feed-forward for both arms, computed from the plant state held at
    ``simulation.gravity_feedforward_rate_hz`` (0: every plant step)."""
    plant, scene = station.plant, station.scene
    gravity = builder.AddNamedSystem("gravity_feedforward", GravityFeedforward(plant, scene))
    if simulation.gravity_feedforward_rate_hz > 0:
        # Gravity changes slowly: a zero-order hold on the state makes Drake's cache recompute the
        # feed-forward only at this rate instead of every 1 ms plant step (the joint PD absorbs the rest).
        x0 = plant.GetPositionsAndVelocities(plant.CreateDefaultContext())
        hold = builder.AddNamedSystem("gravity_state_hold",
                                      SampleAndHold(1.0 / simulation.gravity_feedforward_rate_hz, x0))
        builder.Connect(plant.get_state_output_port(), hold.get_input_port())
        builder.Connect(hold.get_output_port(), gravity.GetInputPort("plant_state"))
    else:
        builder.Connect(plant.get_state_output_port(), gravity.GetInputPort("plant_state"))
    builder.Connect(gravity.GetOutputPort("left_actuation"), plant.get_actuation_input_port(scene.left))
    builder.Connect(gravity.GetOutputPort("right_actuation"), plant.get_actuation_input_port(scene.right))
    return gravity


def add_start_hold(builder, station: Station) -> None:
    """``planner.kind: none``: constant desired joint states at the start, no planner, no controller."""
    plant, scene = station.plant, station.scene
    for arm, x_d in zip((scene.left, scene.right), start_desired_state(scene)):
        hold = builder.AddSystem(ConstantVectorSource(x_d))
        builder.Connect(hold.get_output_port(), plant.get_desired_state_input_port(arm))


def add_planner(builder, station: Station, planner, goal, n_obstacles: int, seed: int, start_position,
                body_boxes=None, reach_map=None, obstacle_forecast=None):
    """The multi-agent planner (100 Hz) on the obstacle estimate."""
    system = builder.AddNamedSystem("planner", MultiAgentPlanner(
        planner, goal.position, n_obstacles, seed=seed, goal_tolerance=goal.tolerance,
        start_position=start_position, timing_log=station.timing["planner"], body_boxes=body_boxes,
        reach_map=reach_map, obstacle_forecast=obstacle_forecast))
    builder.Connect(station.obstacle_estimate_port, system.GetInputPort("obstacles"))
    station.systems["planner"] = system
    return system


def add_controller(builder, station: Station, controller, v_max: float, guard_primitives=None,
                   n_obstacles: int = 0):
    """The CoSTP controller (1 kHz); with the clearance guard it reads the obstacle estimate too."""
    system = builder.AddNamedSystem("controller", CostpController(
        controller, v_max=v_max, guard_primitives=guard_primitives, n_obstacles=n_obstacles))
    if system.HasInputPort("obstacles"):  # the clearance guard (controller.clearance_guard)
        builder.Connect(station.obstacle_estimate_port, system.GetInputPort("obstacles"))
    station.systems["controller"] = system
    return system


def connect_planner_and_controller(builder, station: Station) -> None:
    """The controller's absolute position, Jacobian and joints to the planner, the planner's d_min
    to the controller, and the controller to the arms (the plant's, or the kinematic arms')."""
    planner, controller = station.systems["planner"], station.systems["controller"]
    arms = station.systems.get("kinematic_arms")
    for name in ("absolute_position", "absolute_jacobian", "joint_positions"):
        builder.Connect(controller.GetOutputPort(name), planner.GetInputPort(name))
    builder.Connect(planner.GetOutputPort("d_min"), controller.GetInputPort("d_min"))
    for side, arm in (("left", station.scene.left), ("right", station.scene.right)):
        measured = (arms.GetOutputPort(f"{side}_state") if arms is not None
                    else station.plant.get_state_output_port(arm))
        command = (arms.GetInputPort(f"{side}_desired_state") if arms is not None
                   else station.plant.get_desired_state_input_port(arm))
        builder.Connect(measured, controller.GetInputPort(f"{side}_state"))
        builder.Connect(controller.GetOutputPort(f"{side}_desired_state"), command)


def add_landing(builder, station: Station, landing: LandingConfig, planner_period: float, start_position,
                gravity=None) -> None:
    """SLAC (paper §VII): passes the planner's reference through until the landing starts, then takes
    over the controller's reference and hands the tilt task over to its admittance."""
    planner, controller = station.systems["planner"], station.systems["controller"]
    added = add_slac(builder, station.plant, station.scene, landing, gravity=gravity,
                     planner_reference=planner.GetOutputPort("reference"))
    slac = added["slac"]
    # The controller queues every new reference point and moves along each segment at
    # |Δp| / planner_period (Eq. 55), so it must see SLAC's 1 kHz reference at the planner's
    # rate: a zero-order hold at planner_period.
    hold = builder.AddNamedSystem("slac_reference_hold", SampleAndHold(
        planner_period, np.r_[start_position, np.zeros(3)]))
    builder.Connect(slac.GetOutputPort("reference"), hold.get_input_port())
    builder.Connect(hold.get_output_port(), controller.GetInputPort("reference"))
    builder.Connect(slac.GetOutputPort("tilt_enabled"), controller.GetInputPort("tilt_enabled"))
    builder.Connect(slac.GetOutputPort("mode"), controller.GetInputPort("direct_reference"))
    builder.Connect(slac.GetOutputPort("admittance_omega"), controller.GetInputPort("admittance_omega"))
    station.systems["slac"] = slac
    station.systems["wrench_estimator"] = added["estimator"]
    for name, port in added["log_ports"].items():
        if name != "plant_state":
            station.log_ports[name] = port


def add_contact_observer(builder, station: Station) -> None:
    """The momentum observer on both arms for the whole run (``simulation.contact_observer``): its
    per-arm and combined wrenches are logged for :mod:`pmaf_drake.contact_metrics`. A landing whose
    SLAC already lands by the observer shares it."""
    est = station.systems.get("wrench_estimator")
    if not isinstance(est, MomentumObserverWrenchEstimator):
        plant, scene = station.plant, station.scene
        est = builder.AddNamedSystem("contact_observer", MomentumObserverWrenchEstimator(
            plant, {"left": scene.left, "right": scene.right}, period=plant.time_step()))
        for name, arm in (("left", scene.left), ("right", scene.right)):
            builder.Connect(plant.get_state_output_port(arm), est.GetInputPort(f"{name}_state"))
            builder.Connect(plant.get_net_actuation_output_port(arm), est.GetInputPort(f"{name}_actuation"))
    station.systems["contact_observer"] = est
    for name in ("left_wrench", "right_wrench", "combined_wrench"):
        station.log_ports["observer_" + name] = est.GetOutputPort(name)


def add_clearance_monitor(builder, station: Station):
    """Signed distances between the obstacles and every robot, tray and cup geometry."""
    plant, scene_graph, scene = station.plant, station.scene_graph, station.scene
    inspector = scene_graph.model_inspector()
    body_geoms = plant_proximity_geometries(plant, inspector, [scene.left, scene.right, scene.tray, scene.cup])
    monitor = builder.AddNamedSystem("clearance_monitor", ClearanceMonitor(
        station.systems["obstacles"].geometry_ids, body_geoms,
        body_names=geometry_body_names(plant, inspector, body_geoms)))
    builder.Connect(scene_graph.get_query_output_port(), monitor.GetInputPort("query_object"))
    station.systems["clearance"] = monitor
    return monitor


def add_contact_monitor(builder, station: Station, period: float):
    """Whole-body contact with the obstacles at every plant step (``period``): the running minimum
    clearance, each body's deepest penetration and the first contact (:class:`ContactMonitor`)."""
    plant, scene_graph, scene = station.plant, station.scene_graph, station.scene
    inspector = scene_graph.model_inspector()
    body_geoms = plant_proximity_geometries(plant, inspector, [scene.left, scene.right, scene.tray, scene.cup])
    arms = station.systems.get("kinematic_arms")
    state_port = (arms.GetOutputPort("plant_positions") if arms is not None else plant.get_state_output_port())
    source = station.systems["obstacles"]
    monitor = builder.AddNamedSystem("contact_monitor", ContactMonitor(
        plant, source.geometry_ids, body_geoms, period, state_port.size(),
        body_names=geometry_body_names(plant, inspector, body_geoms), inspector=inspector))
    builder.Connect(scene_graph.get_query_output_port(), monitor.GetInputPort("query_object"))
    builder.Connect(source.GetOutputPort("obstacles"), monitor.GetInputPort("obstacles"))
    builder.Connect(state_port, monitor.GetInputPort("plant_state"))
    station.systems["contact_monitor"] = monitor
    return monitor


def add_command_limit_monitor(builder, station: Station, period: float):
    """The controller's commanded joint positions (what reaches the arms' desired-state inputs)
    against the Panda's velocity, acceleration and jerk limits at every control step
    (:class:`CommandLimitMonitor`, limits from :mod:`pmaf_drake.robot`)."""
    from pmaf_drake.robot import QD_MAX, QDD_MAX, QDDD_MAX

    controller = station.systems["controller"]
    monitor = builder.AddNamedSystem("command_limit_monitor", CommandLimitMonitor(
        period, np.tile(QD_MAX, 2), np.tile(QDD_MAX, 2), np.tile(QDDD_MAX, 2)))
    builder.Connect(controller.GetOutputPort("joint_positions"), monitor.GetInputPort("commanded_positions"))
    station.systems["command_limits"] = monitor
    return monitor


def metric_log_ports(station: Station) -> dict:
    """Every signal the metrics read, by log name: what the steps recorded, then the plant (its
    positions only in kinematic mode), the obstacles, the clearances, the planner and the controller."""
    s = station.systems
    arms = s.get("kinematic_arms")
    ports = dict(station.log_ports)
    ports["plant_state"] = (arms.GetOutputPort("plant_positions") if arms is not None
                            else station.plant.get_state_output_port())
    ports["obstacles_true"] = s["obstacles"].GetOutputPort("obstacles")
    ports["obstacles_estimated"] = station.obstacle_estimate_port
    if s["obstacles"].n:
        ports["clearance"] = s["clearance"].GetOutputPort("clearance")
        ports["closest_body"] = s["clearance"].GetOutputPort("closest_body")
    planner, controller = s.get("planner"), s.get("controller")
    if planner is not None:
        for name in ("reference", "best_agent", "agent_costs", "reached", "d_min"):
            ports[name] = planner.GetOutputPort(name)
        ports["planner_status"] = planner.GetOutputPort("status")
        ports["tracking_error"] = controller.GetOutputPort("tracking_error")
        ports["commanded_absolute_position"] = controller.GetOutputPort("absolute_position")
        ports["task_activations"] = controller.GetOutputPort("task_activations")
        ports["commanded_joints"] = controller.GetOutputPort("joint_positions")
    return ports


def add_loggers(builder, station: Station, period: float = LOG_PERIOD) -> None:
    """A ``VectorLogSink`` (``log_<name>``) on every port of :func:`metric_log_ports`; the sinks go
    into ``station.loggers``."""
    for name, port in metric_log_ports(station).items():
        sink = builder.AddNamedSystem(f"log_{name}", VectorLogSink(port.size(), period))
        builder.Connect(port, sink.get_input_port())
        station.loggers[name] = sink


def scene_view_points(plant, instances) -> np.ndarray:
    """Where the bodies of ``instances`` are at the plant's default state (the start): what the
    camera must frame."""
    context = plant.CreateDefaultContext()
    return np.array([plant.EvalBodyPoseInWorld(context, plant.get_body(i)).translation()
                     for inst in instances for i in plant.GetBodyIndices(inst)])


def add_visualizers(builder, station: Station, meshcat, publish_period: float, route=None, goal=None,
                    obstacles=(), t_end: float = 0.0) -> None:
    """Meshcat: the scene (MeshcatVisualizer), the camera framing the robots, the tray, the cup, the
    goal and the obstacles until ``t_end`` (a three-quarter view), the goal marker (``goal``, the
    scenario's goal section), no axes or grid, every agent's predicted path (``route``, an (N, 3)
    polyline, drawn too) and the task-stack panel. Everything but the camera is also recorded for
    the replay (:mod:`pmaf_drake.systems.meshcat_view`)."""
    from pmaf_drake.scenario import TABLE_TOP_Z
    from pmaf_drake.systems import meshcat_view as mv

    meshcat.Delete()
    meshcat.Delete(mv.HUD)
    station.meshcat = meshcat
    station.visualizer = MeshcatVisualizer.AddToBuilder(
        builder, station.scene_graph, meshcat, MeshcatVisualizerParams(publish_period=publish_period))
    mv.hide_helpers(meshcat)
    scene = station.scene
    instances = [scene.left, scene.right, scene.tray, scene.cup] + (
        [scene.landing_surface] if scene.landing_surface is not None else [])
    core = [scene_view_points(station.plant, instances)]
    context = station.plant.CreateDefaultContext()
    targets = [station.plant.EvalBodyPoseInWorld(context, body).translation()
               for body in (scene.tray_body, scene.cup_body)]
    if goal is not None:
        mv.draw_goal(meshcat, goal.position, TABLE_TOP_Z)
        core.append(np.asarray(goal.position, float)[None])
        targets.append(np.asarray(goal.position, float))
    if route is not None:
        core.append(np.asarray(route, float).reshape(-1, 3))
    mv.frame_camera(meshcat, mv.framing_points(np.vstack(core), mv.obstacle_extent_points(obstacles, t_end)),
                    targets=targets, obstacles=mv.obstacles_at_start(obstacles))
    planner, controller = station.systems.get("planner"), station.systems.get("controller")
    if planner is None:
        return
    viz = builder.AddNamedSystem("planner_visualizer", PlannerVisualizer(meshcat, planner.heuristics, route=route))
    builder.Connect(planner.GetOutputPort("predicted_paths"), viz.GetInputPort("predicted_paths"))
    builder.Connect(planner.GetOutputPort("best_agent"), viz.GetInputPort("best_agent"))
    builder.Connect(planner.GetOutputPort("reference"), viz.GetInputPort("reference"))
    station.systems["planner_visualizer"] = viz
    tviz = builder.AddNamedSystem("task_stack_visualizer", TaskStackVisualizer(meshcat))
    builder.Connect(controller.GetOutputPort("task_stack"), tviz.GetInputPort("task_stack"))
    station.systems["task_stack_visualizer"] = tviz


def planned_route(scenario: Scenario):
    """The scenario's fixed route (``planner.route``) from the start to the goal, or None."""
    if not scenario.planner.route:
        return None
    return np.vstack([start_absolute_position(scenario), scenario.planner.route, scenario.goal.position])


def loggers_and_visualizers(scenario: Scenario, meshcat=None) -> Callable:
    """The runner's ``prebuild_callback``: the metric loggers and, with ``meshcat``, the visualisers."""
    def attach(builder, station: Station) -> None:
        add_loggers(builder, station)
        if meshcat is not None:
            add_visualizers(builder, station, meshcat, scenario.simulation.publish_period,
                            route=planned_route(scenario), goal=scenario.goal, obstacles=scenario.obstacles,
                            t_end=scenario.duration)
    return attach


def _check_mode(scenario: Scenario, kinematic: bool) -> None:
    """The scenario's refusals for the mode (scenario.validate_for_mode, the one place they live)."""
    validate_for_mode(scenario, "kinematic" if kinematic else "full")


def build_station(scenario: Scenario, meshcat=None, kinematic: bool = False,
                  prebuild_callback: Optional[Callable[[DiagramBuilder, Station], None]] = None) -> Station:
    """Builds the full-mode diagram (robots, tray, cup, obstacles, planner, controller).

    ``kinematic=True`` builds the paper's simulation setting instead (kinematic mode): the same
    planner, controller, obstacles and perception, but no dynamics: the plant is not simulated and
    :class:`pmaf_drake.systems.kinematic_robot.KinematicArms` puts the arms where the controller
    commands them, the tray and the cup carried rigidly (no gravity feed-forward, no landing).
    ``meshcat``: where the perception step draws the estimated obstacles and the camera. The scene's
    loggers and visualisers attach through ``prebuild_callback(builder, station)`` (e.g.
    :func:`loggers_and_visualizers`), called just before ``builder.Build()``."""
    _check_mode(scenario, kinematic)
    builder = DiagramBuilder()
    plant, scene_graph = add_plant(builder, scenario.simulation, kinematic)
    scene = add_scene(plant, scenario.robot, scenario.simulation, scenario.landing)
    station = Station(diagram=None, plant=plant, scene_graph=scene_graph, scene=scene, timing={"planner": []},
                      kinematic=kinematic)
    if kinematic:
        add_kinematic_arms(builder, station, scenario.controller.control_period)
    obstacles = add_obstacles(builder, station, scenario.obstacles, scenario.perception)
    add_perception(builder, station, scenario.perception, scenario.obstacles, scenario.seed, meshcat)
    gravity = None if kinematic else add_gravity_feedforward(builder, station, scenario.simulation)
    if scenario.planner.kind == "none":
        add_start_hold(builder, station)
    else:
        start = start_absolute_position(scenario)
        planner = add_planner(
            builder, station, scenario.planner, scenario.goal, len(scenario.obstacles), scenario.seed, start,
            body_boxes=planner_body_boxes(scenario.planner, scenario.robot),
            reach_map=planner_reach_map(scenario.planner, scenario.robot),
            # the planner reads the true obstacles: their next values are known ahead
            obstacle_forecast=obstacles.obstacles_at if scenario.perception.source == "ground_truth" else None)
        guard = (guard_primitives(scenario.robot, scenario.controller, scenario.planner.agent_radius)
                 if scenario.controller.clearance_guard else None)
        controller = add_controller(builder, station, scenario.controller, v_max=scenario.planner.v_max,
                                    guard_primitives=guard, n_obstacles=len(scenario.obstacles))
        if scenario.landing is not None:
            add_landing(builder, station, scenario.landing, scenario.controller.planner_period, start, gravity)
        else:
            builder.Connect(planner.GetOutputPort("reference"), controller.GetInputPort("reference"))
        connect_planner_and_controller(builder, station)
        add_command_limit_monitor(builder, station, scenario.controller.control_period)
    if scenario.simulation.contact_observer and not kinematic:
        add_contact_observer(builder, station)
    add_clearance_monitor(builder, station)
    if scenario.obstacles:
        add_contact_monitor(builder, station, scenario.simulation.time_step)
    if prebuild_callback is not None:
        prebuild_callback(builder, station)
    station.diagram = builder.Build()
    station.diagram.set_name(f"pmaf_drake:{scenario.name}")
    return station
