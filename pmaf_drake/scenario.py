"""Scenario format: dataclasses loaded from YAML with ``pydrake.common.yaml.yaml_load_typed``.

A scenario names the start joints, the goal of the absolute (tray) frame, the obstacles and the
settings of each part (planner, controller, perception, landing). Shipped scenes live in
``pmaf_drake/scenarios/NAME.yaml``; ``load_scenario`` loads one, a file, or either with YAML text
merged on top, and validates the result (:class:`pmaf_drake.errors.ScenarioError` names the field).
"""

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed

from pmaf_drake.control.config import ControllerConfig
from pmaf_drake.errors import ScenarioError
from pmaf_drake.perception.config import PerceptionConfig
from pmaf_drake.planning.config import PlannerConfig
from pmaf_drake.panda_kinematics import LEFT_BASE, RIGHT_BASE, panda_kinematics
from pmaf_drake.robot import (LEFT_BASE_POSITION, Q_MAX, Q_MIN, REACH, RIGHT_BASE_POSITION, SHOULDER_HEIGHT,
                              START_HAND_SEPARATION, START_Q_LEFT, START_Q_RIGHT)
from pmaf_drake.slac.config import LandingConfig

SCENARIO_DIR = Path(__file__).parent / "scenarios"
DEFAULT_SCENARIO = "dual_arm_static_1"

# The paper's 5 cm control sphere around the absolute position.
CONTROL_POINT_RADIUS = 0.05


@dataclass
class RobotConfig:
    """Start joints (rad) of the left (robot 1) and right (robot 2) arm."""

    q_left: list[float] = field(default_factory=lambda: START_Q_LEFT.tolist())
    q_right: list[float] = field(default_factory=lambda: START_Q_RIGHT.tolist())


@dataclass
class GoalConfig:
    """Goal of the absolute (tray) frame in world coordinates, m."""

    position: list[float] = field(default_factory=list)
    # Distance at which the goal counts as reached (the authors' `reached` end condition).
    tolerance: float = 0.01


@dataclass
class ObstacleConfig:
    """An ellipsoid obstacle; semi-axes along world x, y, z (a sphere when all equal)."""

    center: list[float] = field(default_factory=list)
    radii: list[float] = field(default_factory=lambda: [0.1, 0.1, 0.1])
    velocity: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    # The obstacle exists from this simulated time on (before it, it is absent and unseen).
    start_time: float = 0.0
    # ArUco id of the marker it carries; -1 = its index in the list.
    marker_id: int = -1


@dataclass
class SimulationConfig:
    time_step: float = 0.001
    # hydroelastic_with_fallback | point
    contact_model: str = "hydroelastic_with_fallback"
    # How the cup touches the tray: feet (eight point contacts under its bottom, models/cup.sdf) |
    # hydroelastic (a compliant-hydroelastic cylinder, models/cup_hydroelastic.sdf; the plant step
    # costs about 1.6x as much; a cup rocked by a shaking tray stays put on it, where the feet walk).
    cup_contact: str = "feet"
    # Meshcat publish period of the visualiser, s.
    publish_period: float = 0.02
    # Rate of the gravity feed-forward (a zero-order hold on the plant state); 0 = every plant step.
    gravity_feedforward_rate_hz: float = 100.0
    # When to stop once the planner's point reached the goal. false (the authors' simulation): 1 s
    # later, wherever the tray is. true (an extension): when the tray has been at the goal for 1 s
    # (within the tolerance of tray_at_goal), or has moved less than 1 cm in 2 s, or at `duration`.
    # A tray that lags the plan (held back by the clearance guard, say) then gets to finish its path.
    wait_for_tray: bool = False


@dataclass
class Scenario:
    name: str = "unnamed"
    description: str = ""
    # Simulated seconds; not at the goal by then = failure (timeout).
    duration: float = 40.0
    seed: int = 0
    robot: RobotConfig = field(default_factory=RobotConfig)
    # Required: goal and obstacles have no default.
    goal: Optional[GoalConfig] = None
    obstacles: Optional[list[ObstacleConfig]] = None
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    landing: Optional[LandingConfig] = None
    simulation: SimulationConfig = field(default_factory=SimulationConfig)


# ----------------------------------------------------------------------------------------------
# Loading
# ----------------------------------------------------------------------------------------------


def shipped_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


OPTIONS_DIR = SCENARIO_DIR / "options"


def shipped_options() -> list[str]:
    """Names of the shipped option sets (``--options NAME``): YAML overlays in ``scenarios/options``."""
    return sorted(p.stem for p in OPTIONS_DIR.glob("*.yaml"))


def deep_merge(base, top):
    """``top`` merged on ``base`` as scenario overlays merge: mappings key by key, anything else replaced."""
    if isinstance(base, dict) and isinstance(top, dict):
        return {**base, **{k: deep_merge(base.get(k), v) for k, v in top.items()}}
    return top


def overlay_text(options: Optional[str] = None, text: Optional[str] = None) -> Optional[str]:
    """One YAML overlay from the named option sets ``options`` ("a,b": merged in that order) and
    ``text`` (a ``--scenario_text``, merged last, so it wins); None when both are empty. Unknown
    names and malformed YAML raise :class:`ScenarioError` naming ``--options`` / ``--scenario_text``."""
    names = [n.strip() for n in (options or "").split(",") if n.strip()]
    if not names:
        return text or None
    merged: dict = {}
    shipped = shipped_options()
    for n in names:
        if n not in shipped:  # a name, not a path
            raise ScenarioError("--options", f"no shipped option set '{n}'; shipped: {', '.join(shipped)}")
        path = OPTIONS_DIR / f"{n}.yaml"
        merged = deep_merge(merged, _parse_yaml(path.read_text(), f"option set '{n}'"))
    if text:
        merged = deep_merge(merged, _parse_yaml(text, "--scenario_text"))
    return yaml.safe_dump(merged, sort_keys=False, default_flow_style=True, width=1 << 20).strip()


def scenario_path(name: str) -> Path:
    path = SCENARIO_DIR / f"{name}.yaml"
    if not path.exists():
        raise ScenarioError("name", f"no shipped scenario '{name}'; shipped: {', '.join(shipped_scenarios())}")
    return path


def _type_name(tp) -> str:
    return getattr(tp, "__name__", str(tp))


def _check_node(node, tp, path: str) -> None:
    """Walks plain YAML data against the dataclass schema, so errors name the full field path."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if node is None and type(None) in args:
            return
        inner = [a for a in args if a is not type(None)]
        _check_node(node, inner[0], path)
        return
    if dataclasses.is_dataclass(tp):
        if node is None:
            return
        if not isinstance(node, dict):
            raise ScenarioError(path or "<root>", f"expected a mapping of {_type_name(tp)} fields, got {node!r}")
        hints = typing.get_type_hints(tp)
        for key, value in node.items():
            sub = f"{path}.{key}" if path else str(key)
            if key not in hints:
                known = ", ".join(hints)
                raise ScenarioError(sub, f"unknown key (known keys here: {known})")
            _check_node(value, hints[key], sub)
        return
    if origin is list:
        if not isinstance(node, list):
            raise ScenarioError(path, f"expected a list, got {node!r}")
        for i, item in enumerate(node):
            _check_node(item, args[0], f"{path}[{i}]")
        return
    if tp is float:
        if isinstance(node, bool) or not isinstance(node, (int, float)):
            raise ScenarioError(path, f"expected a number, got {node!r}")
        if not math.isfinite(float(node)):
            raise ScenarioError(path, f"must be a finite number, got {node!r}")
        return
    if tp is int:
        if isinstance(node, bool) or not isinstance(node, int):
            raise ScenarioError(path, f"expected an integer, got {node!r}")
        return
    if tp is bool:
        if not isinstance(node, bool):
            raise ScenarioError(path, f"expected true or false, got {node!r}")
        return
    if tp is str:
        if not isinstance(node, str):
            raise ScenarioError(path, f"expected a string, got {node!r}")
        return


def _parse_yaml(text: str, source: str):
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ScenarioError("<yaml>", f"{source} is not valid YAML: {e}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ScenarioError("<root>", f"{source} must be a mapping of scenario fields")
    _check_node(data, Scenario, "")
    return data


def _load_typed(text: str, source: str, defaults: Optional[Scenario]) -> Scenario:
    _parse_yaml(text, source)
    try:
        if defaults is None:
            return yaml_load_typed(schema=Scenario, data=text)
        return yaml_load_typed(schema=Scenario, data=text, defaults=defaults)
    except (RuntimeError, ValueError, TypeError) as e:  # anything the pre-check did not catch
        raise ScenarioError("<yaml>", f"{source}: {e}") from None


def load_scenario(name: Optional[str] = None, file: Optional[str | Path] = None,
                  text: Optional[str] = None, validate: bool = True) -> Scenario:
    """Loads a shipped scenario (``name``), a file, or the default one, with ``text`` merged on top.

    Dictionaries merge field by field; lists (obstacles, joints) are replaced as a whole.
    """
    if name is not None and file is not None:
        raise ScenarioError("<arguments>", "give a scenario name or a file, not both")
    if file is not None:
        path = Path(file)
        if not path.exists():
            raise ScenarioError("<file>", f"scenario file '{path}' does not exist")
        base_text, source = path.read_text(), str(path)
    else:
        path = scenario_path(name or DEFAULT_SCENARIO)
        base_text, source = path.read_text(), f"scenario '{name or DEFAULT_SCENARIO}'"
    scenario = _load_typed(base_text, source, None)
    if text:
        scenario = _load_typed(text, "--scenario_text", scenario)
    if validate:
        validate_scenario(scenario)
    return scenario


def scenario_to_yaml(scenario: Scenario) -> str:
    """Serialises a scenario (e.g. a generated one) to YAML that ``load_scenario`` reads back."""
    return yaml.safe_dump(dataclasses.asdict(scenario), sort_keys=False, default_flow_style=None)


# ----------------------------------------------------------------------------------------------
# Validation
# ----------------------------------------------------------------------------------------------


def _vector(values, n: int, path: str) -> np.ndarray:
    if values is None or len(values) != n:
        raise ScenarioError(path, f"needs {n} numbers, got {values!r}")
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ScenarioError(path, f"must be finite numbers, got {values!r}")
    return arr


def _finite(value: float, path: str, positive: bool = False, nonnegative: bool = False) -> None:
    if not math.isfinite(value):
        raise ScenarioError(path, f"must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ScenarioError(path, f"must be > 0, got {value!r}")
    if nonnegative and value < 0:
        raise ScenarioError(path, f"must be >= 0, got {value!r}")


def obstacle_contains(center, radii, point, margin: float = 0.0) -> bool:
    """True when ``point`` lies inside the ellipsoid grown by ``margin`` along each semi-axis."""
    d = (np.asarray(point) - np.asarray(center)) / (np.asarray(radii) + margin)
    return float(d @ d) < 1.0


def start_absolute_position(scenario: Scenario) -> np.ndarray:
    """Absolute position (midpoint of the two control frames) at the scenario's start joints."""
    p_left = panda_kinematics(np.asarray(scenario.robot.q_left, dtype=float), LEFT_BASE).p
    p_right = panda_kinematics(np.asarray(scenario.robot.q_right, dtype=float), RIGHT_BASE).p
    return 0.5 * (p_left + p_right)


def validate_scenario(s: Scenario) -> None:
    """Raises :class:`ScenarioError` naming the first bad field."""
    _finite(s.duration, "duration", positive=True)
    _finite(s.simulation.time_step, "simulation.time_step", positive=True)
    _finite(s.simulation.publish_period, "simulation.publish_period", positive=True)
    _finite(s.simulation.gravity_feedforward_rate_hz, "simulation.gravity_feedforward_rate_hz", nonnegative=True)
    if s.simulation.contact_model not in ("hydroelastic_with_fallback", "point"):
        raise ScenarioError("simulation.contact_model",
                            f"must be hydroelastic_with_fallback or point, got '{s.simulation.contact_model}'")
    if not isinstance(s.simulation.wait_for_tray, bool):
        raise ScenarioError("simulation.wait_for_tray", f"must be true or false, got {s.simulation.wait_for_tray!r}")
    if s.simulation.cup_contact not in ("feet", "hydroelastic"):
        raise ScenarioError("simulation.cup_contact",
                            f"must be feet or hydroelastic, got '{s.simulation.cup_contact}'")
    for arm, q in (("q_left", s.robot.q_left), ("q_right", s.robot.q_right)):
        qa = _vector(q, 7, f"robot.{arm}")
        for j in range(7):
            if not Q_MIN[j] <= qa[j] <= Q_MAX[j]:
                raise ScenarioError(f"robot.{arm}[{j}]",
                                    f"{qa[j]:.4f} rad is outside joint {j + 1}'s range [{Q_MIN[j]}, {Q_MAX[j]}]")
    if s.goal is None:
        raise ScenarioError("goal", "is required (goal: {position: [x, y, z]})")
    goal = _vector(s.goal.position, 3, "goal.position")
    _finite(s.goal.tolerance, "goal.tolerance", positive=True)
    if s.obstacles is None:
        raise ScenarioError("obstacles", "is required (an empty list [] means no obstacles)")
    start = start_absolute_position(s)
    for i, o in enumerate(s.obstacles):
        p = f"obstacles[{i}]"
        c = _vector(o.center, 3, f"{p}.center")
        r = _vector(o.radii, 3, f"{p}.radii")
        _vector(o.velocity, 3, f"{p}.velocity")
        if np.any(r <= 0):
            raise ScenarioError(f"{p}.radii", f"semi-axes must be > 0, got {o.radii}")
        _finite(o.start_time, f"{p}.start_time", nonnegative=True)
        if obstacle_contains(c, r, goal, CONTROL_POINT_RADIUS):
            raise ScenarioError("goal.position",
                                f"{goal.tolist()} lies inside obstacle {i} (center {o.center}, radii {o.radii}, "
                                f"grown by the {CONTROL_POINT_RADIUS} m control sphere)")
        if o.start_time <= 0.0 and obstacle_contains(c, r, start, CONTROL_POINT_RADIUS):
            raise ScenarioError(f"{p}.center",
                                f"obstacle {i} contains the start absolute position {np.round(start, 4).tolist()}")
    ids = [o.marker_id if o.marker_id >= 0 else i for i, o in enumerate(s.obstacles)]
    if len(set(ids)) != len(ids):
        raise ScenarioError("obstacles", f"marker ids must be unique, got {ids}")
    # Reach: each hand must be able to reach the goal with the start hand separation.
    half = 0.5 * START_HAND_SEPARATION
    for arm, (base, sign) in zip(("left", "right"), ((LEFT_BASE_POSITION, -1.0), (RIGHT_BASE_POSITION, 1.0))):
        shoulder = np.asarray(base) + np.array([0.0, 0.0, SHOULDER_HEIGHT])
        hand = goal + np.array([0.0, sign * half, 0.0])
        if np.linalg.norm(hand - shoulder) > REACH:
            raise ScenarioError("goal.position",
                                f"{goal.tolist()} is out of the {arm} arm's reach "
                                f"({np.linalg.norm(hand - shoulder):.3f} m from its shoulder, reach {REACH:.3f} m)")
    s.planner.validate("planner")
    if s.planner.route_mode == "waypoints":
        moving = [i for i, o in enumerate(s.obstacles) if o.start_time > 0.0 or any(o.velocity)]
        if moving:
            raise ScenarioError("planner.route_mode",
                                f"'waypoints' executes a fixed route, for static scenes; obstacle(s) {moving} move "
                                "or appear later")
    for k, point in enumerate(s.planner.route):
        for i, o in enumerate(s.obstacles):
            if (o.start_time <= 0.0 and not any(o.velocity)
                    and obstacle_contains(np.asarray(o.center, float), np.asarray(o.radii, float),
                                          np.asarray(point, float), 0.0)):
                # the obstacle itself: a carry's route may pass within the control sphere's 5 cm,
                # which the planner's agent and the clearance guard keep clear
                raise ScenarioError(f"planner.route[{k}]",
                                    f"{list(point)} lies inside static obstacle {i} (center {o.center}, radii "
                                    f"{o.radii})")
    s.controller.validate("controller")
    s.perception.validate("perception")
    if s.landing is not None:
        s.landing.validate("landing")
