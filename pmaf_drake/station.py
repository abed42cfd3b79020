"""Scenario → Drake diagram.

``build_station(scenario)`` wires, in one ``DiagramBuilder``:

    ObstacleSource ──obstacles──▶ [ObstacleEstimator / noise] ──▶ MultiAgentPlanner (100 Hz)
          │ geometry_pose                                              │ reference, d_min
          ▼                                                            ▼
      SceneGraph ◀──── MultibodyPlant (SAP, 1 ms) ◀── desired state ── CostpController (1 kHz)
          │                    ▲       ▲ actuation                      ▲ arm states
          │                    │       └────────── GravityFeedforward ──┘
          └─ query ─▶ ClearanceMonitor          (and Slac, RgbdSensor when configured)

and the loggers the metrics are computed from.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from pmaf_drake.errors import ScenarioError
from pmaf_drake.scenario import Scenario
from pmaf_drake.slac.config import LandingConfig
from pmaf_drake.systems.slac import Slac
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


def _log(builder, port, name, loggers, period=LOG_PERIOD):
    sink = builder.AddNamedSystem(f"log_{name}", VectorLogSink(port.size(), period))
    builder.Connect(port, sink.get_input_port())
    loggers[name] = sink
    return sink


def add_slac(builder, plant, scene, cfg: LandingConfig, *, gravity=None, planner_reference=None,
             name_prefix: str = "") -> dict:
    """Adds ``WrenchEstimator`` and ``Slac`` to ``builder`` and wires them to the plant (arm states,
    net actuation), to ``gravity`` (a ``GravityFeedforward``: its ``payload_scale``) and to
    ``planner_reference`` (an output port, passed through while IDLE) when given.

    Returns ``{"estimator", "slac", "log_ports"}``; still to connect by the caller: ``slac``'s
    ``reference``, ``tilt_enabled``, ``admittance_omega`` / ``admittance_velocity`` to the
    controller, and the ``WeldRelease`` / ``advance_with_release`` run loop.
    """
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


def build_station(scenario: Scenario, meshcat=None, kinematic: bool = False) -> Station:
    """Builds the full-mode diagram (robots, tray, cup, obstacles, planner, controller).

    ``kinematic=True`` builds the paper's simulation setting instead (kinematic mode): the same
    planner, controller, obstacles and perception, but no dynamics: the plant is not simulated and
    :class:`pmaf_drake.systems.kinematic_robot.KinematicArms` puts the arms where the controller
    commands them, the tray and the cup carried rigidly (no gravity feed-forward, no landing)."""
    from pmaf_drake.scene import add_dual_panda_scene
    from pmaf_drake.systems.controller import CostpController
    from pmaf_drake.systems.gravity import GravityFeedforward
    from pmaf_drake.systems.monitors import ClearanceMonitor, geometry_body_names, plant_proximity_geometries
    from pmaf_drake.systems.obstacles import ObstacleSource
    from pmaf_drake.systems.planner import MultiAgentPlanner

    builder = DiagramBuilder()
    sim = scenario.simulation
    if kinematic:
        if scenario.landing is not None:
            raise ScenarioError("landing", "a landing needs the plant's contact forces: run it in full mode, "
                                           "not kinematic mode")
        if scenario.planner.kind == "none":
            raise ScenarioError("planner.kind", "'none' has no controller to drive the kinematic arms: "
                                                "run it in full mode")
        from pydrake.geometry import SceneGraph
        from pydrake.multibody.plant import MultibodyPlant

        # The plant only holds the models and poses their geometry; it is not part of the diagram.
        scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
        plant = MultibodyPlant(sim.time_step)
        plant.RegisterAsSourceForSceneGraph(scene_graph)
    else:
        plant_config = MultibodyPlantConfig(time_step=sim.time_step, discrete_contact_approximation="sap",
                                            contact_model=("hydroelastic_with_fallback"
                                                           if sim.contact_model == "hydroelastic_with_fallback"
                                                           else "point"))
        plant, scene_graph = AddMultibodyPlant(plant_config, builder)
    landing_pose = None
    if scenario.landing is not None:
        from pmaf_drake.scene import surface_pose

        landing_pose = surface_pose(scenario.landing)
    scene = add_dual_panda_scene(plant, scenario.robot.q_left, scenario.robot.q_right,
                                 landing_surface_pose=landing_pose,
                                 cup_contact=sim.cup_contact, finalize=False)
    if sim.contact_model == "point":
        from pydrake.multibody.plant import ContactModel

        plant.set_contact_model(ContactModel.kPoint)
    plant.Finalize()
    systems = {}
    loggers = {}
    arms = None
    if kinematic:
        from pydrake.systems.rendering import MultibodyPositionToGeometryPose

        from pmaf_drake.systems.kinematic_robot import KinematicArms

        arms = builder.AddNamedSystem("kinematic_arms", KinematicArms(plant, scene, scenario.controller.control_period))
        to_pose = builder.AddNamedSystem("plant_geometry_pose", MultibodyPositionToGeometryPose(plant))
        builder.Connect(arms.GetOutputPort("plant_positions"), to_pose.get_input_port())
        builder.Connect(to_pose.get_output_port(), scene_graph.get_source_pose_port(plant.get_source_id()))
        systems["kinematic_arms"] = arms

    # Obstacles (and their ArUco plates when the camera is on).
    marker_geometry = None
    perception = scenario.perception
    if perception.source == "camera":
        from pmaf_drake.systems.marker_geometry import obstacle_marker_geometry

        marker_geometry = obstacle_marker_geometry(scenario, perception)
    obstacles = builder.AddNamedSystem("obstacles", ObstacleSource(scenario.obstacles, scene_graph,
                                                                   marker_geometry=marker_geometry))
    builder.Connect(obstacles.GetOutputPort("geometry_pose"),
                    scene_graph.get_source_pose_port(obstacles.source_id))
    inspector = scene_graph.model_inspector()
    robot_instances = [scene.left, scene.right, scene.tray, scene.cup]
    body_geoms = plant_proximity_geometries(plant, inspector, robot_instances)
    all_plant_geoms = plant_proximity_geometries(
        plant, inspector, [ModelInstanceIndex(i) for i in range(plant.num_model_instances())])
    obstacles.exclude_contact_with(scene_graph, all_plant_geoms)
    systems["obstacles"] = obstacles

    # Perception: what the planner believes about the obstacles (ground truth, noisy, or camera).
    from pmaf_drake.systems.perception import add_obstacle_estimation

    obstacle_estimate_port, parts = add_obstacle_estimation(
        builder, scenario, perception, obstacles.GetOutputPort("obstacles"), scene_graph=scene_graph,
        meshcat=meshcat)
    for key in ("estimator", "camera"):
        if parts.get(key) is not None:
            systems[key] = parts[key]
    if parts.get("estimator") is not None and parts["estimator"].HasOutputPort("detected"):
        # Same period as the obstacle logs, so the metrics can pair the samples.
        _log(builder, parts["estimator"].GetOutputPort("detected"), "perception_detected", loggers)

    # Gravity feed-forward for both arms (the plant's dynamics only: none in kinematic mode).
    gravity = None
    if not kinematic:
        gravity = builder.AddNamedSystem("gravity_feedforward", GravityFeedforward(plant, scene))
        if sim.gravity_feedforward_rate_hz > 0:
            # Gravity changes slowly: a zero-order hold on the state makes Drake's cache recompute the
            # feed-forward only at this rate instead of every 1 ms plant step (the joint PD absorbs the rest).
            from pmaf_drake.systems.sample_hold import SampleAndHold

            x0 = plant.GetPositionsAndVelocities(plant.CreateDefaultContext())
            hold = builder.AddNamedSystem("gravity_state_hold",
                                          SampleAndHold(1.0 / sim.gravity_feedforward_rate_hz, x0))
            builder.Connect(plant.get_state_output_port(), hold.get_input_port())
            builder.Connect(hold.get_output_port(), gravity.GetInputPort("plant_state"))
        else:
            builder.Connect(plant.get_state_output_port(), gravity.GetInputPort("plant_state"))
        builder.Connect(gravity.GetOutputPort("left_actuation"), plant.get_actuation_input_port(scene.left))
        builder.Connect(gravity.GetOutputPort("right_actuation"), plant.get_actuation_input_port(scene.right))

    timing = {"planner": []}
    planner = controller = None
    if scenario.planner.kind == "none":
        # Hold the start pose: constant desired joint states, no planner and no controller.
        from pydrake.systems.primitives import ConstantVectorSource

        from pmaf_drake.scene import start_desired_state

        for arm, x_d in zip((scene.left, scene.right), start_desired_state(scene)):
            hold = builder.AddSystem(ConstantVectorSource(x_d))
            builder.Connect(hold.get_output_port(), plant.get_desired_state_input_port(arm))
    else:
        # Planner (100 Hz) and controller (1 kHz).
        from pmaf_drake.scenario import start_absolute_position
        from pmaf_drake.scene import planner_body_boxes, planner_reach_map

        planner = builder.AddNamedSystem("planner", MultiAgentPlanner(
            scenario.planner, scenario.goal.position, len(scenario.obstacles), seed=scenario.seed,
            goal_tolerance=scenario.goal.tolerance, start_position=start_absolute_position(scenario),
            timing_log=timing["planner"], body_boxes=planner_body_boxes(scenario), reach_map=planner_reach_map(scenario),
            # the planner reads the true obstacles: their next values are known ahead
            obstacle_forecast=obstacles.obstacles_at if perception.source == "ground_truth" else None))
        controller = builder.AddNamedSystem("controller", CostpController(scenario))
        builder.Connect(obstacle_estimate_port, planner.GetInputPort("obstacles"))
        if controller.HasInputPort("obstacles"):  # the clearance guard (controller.clearance_guard)
            builder.Connect(obstacle_estimate_port, controller.GetInputPort("obstacles"))
        for name in ("absolute_position", "absolute_jacobian", "joint_positions"):
            builder.Connect(controller.GetOutputPort(name), planner.GetInputPort(name))
        if scenario.landing is not None:
            # SLAC (paper §VII): passes the planner's reference through until the landing starts,
            # then takes over the reference and hands the tilt task over to its admittance.
            added = add_slac(builder, plant, scene, scenario.landing, gravity=gravity,
                             planner_reference=planner.GetOutputPort("reference"))
            slac = added["slac"]
            # The controller queues every new reference point and moves along each segment at
            # |Δp| / planner_period (Eq. 55), so it must see SLAC's 1 kHz reference at the planner's
            # rate: a zero-order hold at planner_period.
            from pmaf_drake.systems.sample_hold import SampleAndHold

            hold = builder.AddNamedSystem("slac_reference_hold", SampleAndHold(
                scenario.controller.planner_period, np.r_[start_absolute_position(scenario), np.zeros(3)]))
            builder.Connect(slac.GetOutputPort("reference"), hold.get_input_port())
            builder.Connect(hold.get_output_port(), controller.GetInputPort("reference"))
            builder.Connect(slac.GetOutputPort("tilt_enabled"), controller.GetInputPort("tilt_enabled"))
            builder.Connect(slac.GetOutputPort("mode"), controller.GetInputPort("direct_reference"))
            builder.Connect(slac.GetOutputPort("admittance_omega"),
                            controller.GetInputPort("admittance_omega"))
            systems["slac"] = slac
            systems["wrench_estimator"] = added["estimator"]
            for name, port in added["log_ports"].items():
                if name not in ("plant_state",):
                    _log(builder, port, name, loggers)
        else:
            builder.Connect(planner.GetOutputPort("reference"), controller.GetInputPort("reference"))
        builder.Connect(planner.GetOutputPort("d_min"), controller.GetInputPort("d_min"))
        for side, arm in (("left", scene.left), ("right", scene.right)):
            # the arm's measured state and its command: the plant's, or the kinematic arms'
            measured = (arms.GetOutputPort(f"{side}_state") if arms is not None
                        else plant.get_state_output_port(arm))
            command = (arms.GetInputPort(f"{side}_desired_state") if arms is not None
                       else plant.get_desired_state_input_port(arm))
            builder.Connect(measured, controller.GetInputPort(f"{side}_state"))
            builder.Connect(controller.GetOutputPort(f"{side}_desired_state"), command)
        systems["planner"] = planner
        systems["controller"] = controller

    # Monitors and logs.
    clearance = builder.AddNamedSystem("clearance_monitor",
                                       ClearanceMonitor(obstacles.geometry_ids, body_geoms,
                                                        body_names=geometry_body_names(plant, inspector,
                                                                                       body_geoms)))
    builder.Connect(scene_graph.get_query_output_port(), clearance.GetInputPort("query_object"))
    systems["clearance"] = clearance
    # kinematic mode: the plant's positions only (the metrics read nothing else of this log)
    _log(builder, arms.GetOutputPort("plant_positions") if arms is not None else plant.get_state_output_port(),
         "plant_state", loggers)
    _log(builder, obstacles.GetOutputPort("obstacles"), "obstacles_true", loggers)
    _log(builder, obstacle_estimate_port, "obstacles_estimated", loggers)
    if obstacles.n:
        _log(builder, clearance.GetOutputPort("clearance"), "clearance", loggers)
        _log(builder, clearance.GetOutputPort("closest_body"), "closest_body", loggers)
    if planner is not None:
        for name in ("reference", "best_agent", "agent_costs", "reached", "d_min"):
            _log(builder, planner.GetOutputPort(name), name, loggers)
        _log(builder, planner.GetOutputPort("status"), "planner_status", loggers)
        _log(builder, controller.GetOutputPort("tracking_error"), "tracking_error", loggers)
        _log(builder, controller.GetOutputPort("absolute_position"), "commanded_absolute_position", loggers)
        _log(builder, controller.GetOutputPort("task_activations"), "task_activations", loggers)
        _log(builder, controller.GetOutputPort("joint_positions"), "commanded_joints", loggers)

    visualizer = None
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams

        meshcat.Delete()
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(publish_period=scenario.simulation.publish_period))
    if meshcat is not None and planner is not None:
        from pmaf_drake.systems.planner_viz import PlannerVisualizer

        from pmaf_drake.scenario import start_absolute_position

        route = None
        if scenario.planner.route:
            route = np.vstack([start_absolute_position(scenario), scenario.planner.route, scenario.goal.position])
        viz = builder.AddNamedSystem("planner_visualizer", PlannerVisualizer(meshcat, planner.heuristics, route=route))
        builder.Connect(planner.GetOutputPort("predicted_paths"),
                        viz.GetInputPort("predicted_paths"))
        builder.Connect(planner.GetOutputPort("best_agent"), viz.GetInputPort("best_agent"))
        builder.Connect(planner.GetOutputPort("reference"), viz.GetInputPort("reference"))
        systems["planner_visualizer"] = viz
        from pmaf_drake.systems.task_viz import TaskStackVisualizer

        tviz = builder.AddNamedSystem("task_stack_visualizer", TaskStackVisualizer(meshcat))
        builder.Connect(controller.GetOutputPort("task_stack"), tviz.GetInputPort("task_stack"))

    diagram = builder.Build()
    diagram.set_name(f"pmaf_drake:{scenario.name}")
    return Station(diagram=diagram, plant=plant, scene_graph=scene_graph, scene=scene, systems=systems,
                   loggers=loggers, meshcat=meshcat, visualizer=visualizer, timing=timing,
                   kinematic=kinematic)
