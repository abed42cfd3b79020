"""Scenario format: dataclasses loaded from YAML with ``pydrake.common.yaml.yaml_load_typed``.

A scenario names the start joints, the goal of the absolute (tray) frame, the obstacles and the
settings of each part (planner, controller, perception, landing). Shipped scenes live in
``pmaf_drake/scenarios/NAME.yaml``; ``load_scenario`` loads one, a file, or either with YAML text
merged on top, and validates the result (:class:`pmaf_drake.errors.ScenarioError` names the field).
"""

import dataclasses
import difflib
import math
import re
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
# How a scenario runs (run_scenario.py --mode): the plant in the loop, kinematic arms (the paper's
# simulation setting), or the planner alone on the control point.
MODES = ("full", "kinematic", "point_mass")
DEFAULT_SCENARIO = "dual_arm_pick_and_place"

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
    # When to stop once the planner's point reached the goal. true (the default, what task success
    # needs): when the tray has been at the goal for 1 s (within the tolerance of tray_at_goal), or
    # has moved less than 1 cm in 2 s (it clearly will not arrive), or at `duration`; a tray that lags
    # the plan (held back by the clearance guard, say) gets to finish its path. false (the authors'
    # simulation): 1 s later, wherever the tray is.
    wait_for_tray: bool = True  # --options paper: false
    # Full mode: a momentum observer (docs/wrench.md) watches the arms' external wrench through the
    # whole run; metrics.json's `unexpected_contact` reports a contact before the landing (time, body,
    # peak force). Costs about three mass-matrix evaluations per arm and plant step.
    contact_observer: bool = False
    # false: the run lasts `duration` whatever the planner and the tray do (a robot holding its pose
    # while obstacles move about it, say); true: it ends by the rules above.
    stop_at_goal: bool = True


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
    """Names of the shipped option sets (``--options NAME``): YAML overlays in ``scenarios/options``.

    An option set is one concern (``reach_aware``, ``whole_body_guard``, ...) or a composite that
    lists others under ``include:`` (merged in that order, then its own sections on top). Its
    ``description:`` is the line ``--list`` prints; neither key reaches the scenario."""
    return sorted(p.stem for p in OPTIONS_DIR.glob("*.yaml"))


def _option_file(name: str) -> dict:
    """The raw mapping of the shipped option set ``name`` (unknown names refused, naming --options)."""
    if name not in shipped_options():  # a name, not a path
        raise ScenarioError("--options", f"no shipped option set '{_cut(name, 60)}'; shipped: "
                                         f"{', '.join(shipped_options())}")
    return _read_yaml_mapping((OPTIONS_DIR / f"{name}.yaml").read_text(), f"option set '{name}'")


def option_set(name: str, _chain: tuple = ()) -> dict:
    """The overlay of the shipped option set ``name``: its ``include:`` sets merged in order, then its
    own sections (checked against the scenario schema)."""
    if name in _chain:
        raise ScenarioError("--options", f"option set '{name}' includes itself ({' -> '.join(_chain + (name,))})")
    data = dict(_option_file(name))
    data.pop("description", None)
    include = data.pop("include", [])
    if not (isinstance(include, list) and all(isinstance(n, str) for n in include)):
        raise ScenarioError("--options", f"option set '{name}': include must be a list of option set names, "
                                         f"got {_short(include)}")
    merged: dict = {}
    for n in include:
        merged = deep_merge(merged, option_set(n, _chain + (name,)))
    return deep_merge(merged, _check_node(data, Scenario, ""))


def option_description(name: str) -> str:
    """The one-line ``description:`` of the shipped option set ``name``."""
    return str(_option_file(name).get("description", "")).strip()


def shipped_listing() -> str:
    """The shipped scenarios and option sets, one line each with its description (``--list``)."""
    scenes, options = shipped_scenarios(), shipped_options()
    width = max(map(len, scenes + options))
    lines = ["scenarios (--scenario_name NAME):"]
    lines += [f"  {n:<{width}s}  {scenario_description(n)}" for n in scenes]
    lines.append("option sets (--options NAME[,NAME], merged in that order):")
    lines += [f"  {n:<{width}s}  {option_description(n)}" for n in options]
    return "\n".join(lines)


def scenario_description(name: str) -> str:
    """The ``description:`` of the shipped scenario ``name``."""
    data = _read_yaml_mapping(scenario_path(name).read_text(), f"scenario '{name}'")
    return " ".join(str(data.get("description", "")).split())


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
    for n in names:
        merged = deep_merge(merged, option_set(n))
    if text:
        merged = deep_merge(merged, _parse_yaml(text, "--scenario_text"))
    return yaml.safe_dump(merged, sort_keys=False, default_flow_style=True, width=1 << 20).strip()


def scenario_path(name: str) -> Path:
    path = SCENARIO_DIR / f"{name}.yaml"
    if not path.exists():
        close = difflib.get_close_matches(str(name), shipped_scenarios(), n=3)
        hint = f"did you mean {', '.join(close)}?" if close else "--list names them"
        raise ScenarioError("--scenario_name", f"no shipped scenario '{_cut(name, 60)}'; {hint}")
    return path


def _type_name(tp) -> str:
    return getattr(tp, "__name__", str(tp))


# ----------------------------------------------------------------------------------------------
# Reading YAML safely: sizes are bounded before anything is built from the text
# ----------------------------------------------------------------------------------------------

# A scenario is a few kilobytes (the largest shipped one, a 169-point route, is 8 kB): these bounds
# are far above any real scene and far below what costs a user a noticeable time to refuse.
MAX_SCENARIO_BYTES = 1 << 20       # 1 MiB of text
MAX_YAML_DEPTH = 32                # nested mappings / sequences (a scenario needs 4)
MAX_YAML_NODES = 100_000           # nodes after alias expansion (a 2,000-point route is 8,000)
MAX_YAML_ALIASES = 1_000           # alias uses (`*name`)
# Entries of any one list (Drake's yaml_load_typed reads about 2,000 route points a second here).
MAX_LIST_ITEMS = 2_000
# Upper bounds on values that size memory or time (the planner's and perception's own bounds are
# in their config's validate()).
MAX_DURATION_S = 3600.0
MAX_OBSTACLES = 100
MAX_SEED = 2 ** 32 - 1             # numpy's and Drake's generators take 32-bit seeds
MIN_TIME_STEP_S, MAX_TIME_STEP_S = 1e-4, 1e-2
# The table top (models/table.sdf: the bases' height); the tray's centre must stay this far above it.
TABLE_TOP_Z = 0.07


def _short(value, n: int = 60) -> str:
    """``repr(value)`` cut to ``n`` characters, so that an error message stays one short line."""
    text = repr(value)
    return text if len(text) <= n else text[: n - 3] + "..."


def _cut(text: str, n: int = 80) -> str:
    """``text`` cut to ``n`` characters."""
    text = str(text)
    return text if len(text) <= n else text[: n - 3] + "..."


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


# YAML 1.1 (PyYAML) reads 1e3 and 1e-2 as strings; YAML 1.2's core schema, yaml-cpp and every
# other tool read them as numbers. This loader resolves them as floats.
_FLOAT_12 = re.compile(r"""^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$""")


# libyaml's parser and emitter when PyYAML has them (a 1 MiB file in a fraction of a second), else
# PyYAML's own.
_BaseLoader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_Dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


class _ScenarioLoader(_BaseLoader):
    """SafeLoader that reads YAML 1.2 exponent floats and refuses duplicate keys."""


_ScenarioLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_12, list("-+0123456789."))


def _construct_mapping(loader, node, deep=False):
    loader.flatten_mapping(node)
    seen = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(None, None, f"unhashable key {_short(key)}",
                                                    key_node.start_mark) from None
        mark = key_node.start_mark
        if key in seen:
            raise _DuplicateKey(key, f"line {mark.line + 1}, column {mark.column + 1}", seen[key])
        seen[key] = f"line {mark.line + 1}, column {mark.column + 1}"
    return dict(loader.construct_pairs(node, deep=deep))


class _DuplicateKey(Exception):
    def __init__(self, key, line, first_line):
        super().__init__(key)
        self.key, self.line, self.first_line = key, line, first_line


_ScenarioLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def _check_yaml_size(text: str, source: str) -> None:
    """Refuses text whose size, nesting depth, list lengths or alias expansion is out of bounds,
    before any object is built from it: the event stream is walked once, counting every alias at
    the size of the node it names (a 9-level 'billion laughs' is refused after its first lines)."""
    if len(text) > MAX_SCENARIO_BYTES:
        raise ScenarioError("<yaml>", f"{source} is {len(text)} characters; a scenario may have at most "
                                      f"{MAX_SCENARIO_BYTES}")
    sizes = {}          # anchor -> expanded node count
    stack = []          # per open collection: _Open
    total = aliases = 0

    def child_path() -> str:
        """The field path of the node that starts now (for messages)."""
        if not stack:
            return ""
        top = stack[-1]
        if top.is_map:
            return f"{top.path}.{top.key}" if top.path else str(top.key)
        return f"{top.path}[{top.items}]"

    def add(n, count_in_total=True):
        nonlocal total
        if count_in_total:
            total += n
        if stack:
            top = stack[-1]
            top.count += n
            top.items += 1
            if not top.is_map and top.items > MAX_LIST_ITEMS:
                raise ScenarioError(_cut(top.path or "<root>"), f"has more than {MAX_LIST_ITEMS} entries; a "
                                                                "list may have at most that many")
        if total > MAX_YAML_NODES:
            raise ScenarioError("<yaml>", f"{source} expands to more than {MAX_YAML_NODES} nodes (aliases "
                                          "counted at their size); a scenario needs far fewer")

    def key_or_value(event) -> bool:
        """In a mapping, every other node is a key: remember a scalar key; True if this was one."""
        if stack and stack[-1].is_map and stack[-1].items % 2 == 0:
            stack[-1].key = _cut(getattr(event, "value", "?"), 60)
            return True
        return False

    try:
        for event in yaml.parse(text, Loader=_BaseLoader):
            if isinstance(event, yaml.AliasEvent):
                aliases += 1
                if aliases > MAX_YAML_ALIASES:
                    raise ScenarioError("<yaml>", f"{source} uses more than {MAX_YAML_ALIASES} aliases")
                key_or_value(event)
                add(sizes.get(event.anchor, 1))
            elif isinstance(event, yaml.ScalarEvent):
                key_or_value(event)
                add(1)
                if event.anchor is not None:
                    sizes[event.anchor] = 1
            elif isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
                if len(stack) >= MAX_YAML_DEPTH:
                    raise ScenarioError("<yaml>", f"{source} nests deeper than {MAX_YAML_DEPTH} levels "
                                                  f"(line {event.start_mark.line + 1})")
                path = child_path()
                key_or_value(event)
                add(1)
                stack.append(_Open(isinstance(event, yaml.MappingStartEvent), path, event.anchor))
            elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
                done = stack.pop()
                if done.anchor is not None:
                    sizes[done.anchor] = done.count
                if stack:  # its nodes are in the total already; only its parent's size grows
                    stack[-1].count += done.count - 1
    except yaml.YAMLError as e:
        raise ScenarioError("<yaml>", f"{source} is not valid YAML: {_yaml_problem(e)}") from None


@dataclasses.dataclass
class _Open:
    """An open mapping or sequence of the event walk in _check_yaml_size."""

    is_map: bool
    path: str
    anchor: Optional[str]
    count: int = 1       # expanded nodes in it so far, itself included
    items: int = 0       # nodes directly in it (a mapping: keys and values)
    key: str = "?"


def _yaml_problem(e: yaml.YAMLError) -> str:
    """One short line from a PyYAML error: its problem and where, without the quoted context."""
    problem = getattr(e, "problem", None) or getattr(e, "context", None) or str(e).splitlines()[0]
    mark = getattr(e, "problem_mark", None) or getattr(e, "context_mark", None)
    where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
    return _cut(problem, 120) + where


def _check_node(node, tp, path: str):
    """Walks plain YAML data against the dataclass schema, so errors name the full field path.
    Returns the data normalised for ``yaml_load_typed``: an integral number given for an ``int``
    field (``1e3``) as an int, any number given for a ``float`` field as a float."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if node is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _check_node(node, inner[0], path)
    where = path or "<root>"
    if node is None:
        if dataclasses.is_dataclass(tp):
            leave = "" if where.endswith("]") else ", or leave the section out for its defaults"
            raise ScenarioError(where, f"is null; give a mapping of {_type_name(tp)} fields{leave}")
        raise ScenarioError(where, "is null; give a value or leave the key out for its default")
    if dataclasses.is_dataclass(tp):
        if not isinstance(node, dict):
            raise ScenarioError(where, f"expected a mapping of {_type_name(tp)} fields, got {_short(node)}")
        hints = typing.get_type_hints(tp)
        out = {}
        for key, value in node.items():
            sub = f"{path}.{key}" if path else str(key)
            if key not in hints:
                close = difflib.get_close_matches(str(key), list(hints), n=3)
                hint = f"did you mean {', '.join(close)}?" if close else \
                    f"{_type_name(tp)} has {len(hints)} keys, e.g. {', '.join(list(hints)[:5])}"
                raise ScenarioError(_cut(sub), f"unknown key; {hint}")
            out[key] = _check_node(value, hints[key], sub)
        return out
    if origin is list:
        if not isinstance(node, list):
            raise ScenarioError(path, f"expected a list, got {_short(node)}")
        if len(node) > MAX_LIST_ITEMS:
            raise ScenarioError(path, f"has {len(node)} entries; a list may have at most {MAX_LIST_ITEMS}")
        return [_check_node(item, args[0], f"{path}[{i}]") for i, item in enumerate(node)]
    if tp is float:
        if not _is_number(node):
            raise ScenarioError(path, f"expected a number, got {_short(node)}")
        if not math.isfinite(float(node)):
            raise ScenarioError(path, f"must be a finite number, got {_short(node)}")
        return float(node)
    if tp is int:
        if isinstance(node, float) and math.isfinite(node) and node.is_integer() and abs(node) <= 2 ** 53:
            return int(node)
        if isinstance(node, bool) or not isinstance(node, int):
            raise ScenarioError(path, f"expected an integer, got {_short(node)}")
        return node
    if tp is bool:
        if not isinstance(node, bool):
            raise ScenarioError(path, f"expected true or false, got {_short(node)}")
        return node
    if tp is str:
        if not isinstance(node, str):
            raise ScenarioError(path, f"expected a string, got {_short(node)}")
        return node
    return node


def _parse_yaml(text: str, source: str):
    """Reads scenario YAML text into plain data checked against the schema (see _check_node)."""
    return _check_node(_read_yaml_mapping(text, source), Scenario, "")


def _read_yaml_mapping(text: str, source: str) -> dict:
    """YAML text read safely (bounded, duplicate keys refused) into a mapping, not yet checked."""
    _check_yaml_size(text, source)
    try:
        data = yaml.load(text, Loader=_ScenarioLoader)
    except _DuplicateKey as e:
        raise ScenarioError(_cut(e.key, 60), f"{source} gives this key twice ({e.first_line} "
                                                    f"and {e.line}); give it once") from None
    except yaml.YAMLError as e:
        raise ScenarioError("<yaml>", f"{source} is not valid YAML: {_yaml_problem(e)}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ScenarioError("<root>", f"{source} must be a mapping of scenario fields, got {_short(data)}")
    return data


def _load_typed(text: str, source: str, defaults: Optional[Scenario]) -> Scenario:
    data = _parse_yaml(text, source)
    normalised = yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=True, width=1 << 20)
    try:
        if defaults is None:
            return yaml_load_typed(schema=Scenario, data=normalised)
        return yaml_load_typed(schema=Scenario, data=normalised, defaults=defaults)
    except (RuntimeError, ValueError, TypeError) as e:  # anything the pre-check did not catch
        raise ScenarioError("<yaml>", f"{source}: {_cut(e, 160)}") from None


def read_scenario_file(file: str | Path) -> str:
    """The text of a scenario file, refused (naming ``--scenario_file``) when it is missing, not a
    regular file, too large, binary, not UTF-8 or empty."""
    path = Path(file)
    arg = "--scenario_file"
    if not path.exists():
        raise ScenarioError(arg, f"'{_cut(path, 120)}' does not exist")
    if path.is_dir():
        raise ScenarioError(arg, f"'{_cut(path, 120)}' is a directory, not a scenario file")
    if not path.is_file():
        raise ScenarioError(arg, f"'{_cut(path, 120)}' is not a regular file")
    try:
        size = path.stat().st_size
        if size > MAX_SCENARIO_BYTES:
            raise ScenarioError(arg, f"'{_cut(path, 120)}' is {size} bytes; a scenario may have at "
                                     f"most {MAX_SCENARIO_BYTES}")
        raw = path.read_bytes()
    except OSError as e:
        raise ScenarioError(arg, f"cannot read '{_cut(path, 120)}': {e.strerror}") from None
    if b"\0" in raw:
        raise ScenarioError(arg, f"'{_cut(path, 120)}' is a binary file, not scenario YAML")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ScenarioError(arg, f"'{_cut(path, 120)}' is not UTF-8 text (byte {e.start})") from None
    if not text.strip():
        raise ScenarioError(arg, f"'{_cut(path, 120)}' is empty; a scenario needs at least a goal "
                                 "and obstacles")
    return text


def load_scenario(name: Optional[str] = None, file: Optional[str | Path] = None,
                  text: Optional[str] = None, validate: bool = True) -> Scenario:
    """Loads a shipped scenario (``name``), a file, or the default one, with ``text`` merged on top.

    Dictionaries merge field by field; lists (obstacles, joints) are replaced as a whole.
    """
    if name is not None and file is not None:
        raise ScenarioError("<arguments>", "give a scenario name or a file, not both")
    if file is not None:
        base_text, source = read_scenario_file(file), str(file)
    else:
        path = scenario_path(name or DEFAULT_SCENARIO)
        base_text, source = path.read_text(), f"scenario '{name or DEFAULT_SCENARIO}'"
    scenario = _load_typed(base_text, source, None)
    if text:
        scenario = _load_typed(text, "--scenario_text", scenario)
    if validate:
        validate_scenario(scenario)
    return scenario


def validate_for_mode(s: Scenario, mode: str) -> None:
    """Raises :class:`ScenarioError` when the scenario cannot run in ``mode`` (full, kinematic,
    point_mass): a landing needs the plant's contact forces, so full mode only; planner 'none'
    drives nothing in kinematic or point-mass mode."""
    if mode not in MODES:
        raise ScenarioError("--mode", f"must be one of {', '.join(MODES)}, got {_short(mode)}")
    if s.landing is not None and mode != "full":
        raise ScenarioError("landing", f"a landing needs the plant's contact forces: run it in full mode, "
                                       f"not {mode.replace('_', '-')} mode")
    if s.planner.kind == "none" and mode != "full":
        raise ScenarioError("planner.kind", f"'none' plans nothing to run in {mode.replace('_', '-')} mode: "
                                            "run it in full mode")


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
    if s.duration > MAX_DURATION_S:
        raise ScenarioError("duration", f"{s.duration} s is more than the {MAX_DURATION_S:.0f} s a run may simulate")
    if not 0 <= s.seed <= MAX_SEED:
        raise ScenarioError("seed", f"must be an integer in [0, 2**32 - 1], got {s.seed}")
    _finite(s.simulation.time_step, "simulation.time_step", positive=True)
    if not MIN_TIME_STEP_S <= s.simulation.time_step <= MAX_TIME_STEP_S:
        raise ScenarioError("simulation.time_step", f"must be in [{MIN_TIME_STEP_S}, {MAX_TIME_STEP_S}] s "
                                                    f"(the plant's step), got {s.simulation.time_step}")
    _finite(s.simulation.publish_period, "simulation.publish_period", positive=True)
    if s.simulation.publish_period < 1e-3:
        raise ScenarioError("simulation.publish_period", f"must be >= 0.001 s, got {s.simulation.publish_period}")
    if s.simulation.gravity_feedforward_rate_hz > 1e4:
        raise ScenarioError("simulation.gravity_feedforward_rate_hz",
                            f"must be <= 10000 Hz (0 = every plant step), got {s.simulation.gravity_feedforward_rate_hz}")
    _finite(s.simulation.gravity_feedforward_rate_hz, "simulation.gravity_feedforward_rate_hz", nonnegative=True)
    if s.simulation.contact_model not in ("hydroelastic_with_fallback", "point"):
        raise ScenarioError("simulation.contact_model",
                            f"must be hydroelastic_with_fallback or point, got '{s.simulation.contact_model}'")
    if not isinstance(s.simulation.stop_at_goal, bool):
        raise ScenarioError("simulation.stop_at_goal", f"must be true or false, got {s.simulation.stop_at_goal!r}")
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
    if goal[2] < TABLE_TOP_Z + CONTROL_POINT_RADIUS:
        raise ScenarioError("goal.position", f"z = {goal[2]:g} m puts the tray at or under the table (its top at "
                                             f"z = {TABLE_TOP_Z} m); the goal needs z >= "
                                             f"{TABLE_TOP_Z + CONTROL_POINT_RADIUS:g} m")
    if s.obstacles is None:
        raise ScenarioError("obstacles", "is required (an empty list [] means no obstacles)")
    if len(s.obstacles) > MAX_OBSTACLES:
        raise ScenarioError("obstacles", f"{len(s.obstacles)} obstacles; a scenario may have at most {MAX_OBSTACLES}")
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
    for i, o in enumerate(s.obstacles):
        if o.marker_id < -1:
            raise ScenarioError(f"obstacles[{i}].marker_id", f"must be an ArUco id >= 0 (or -1: the obstacle's "
                                                            f"index), got {o.marker_id}")
    ids = [o.marker_id if o.marker_id >= 0 else i for i, o in enumerate(s.obstacles)]
    if len(set(ids)) != len(ids):
        raise ScenarioError("obstacles", f"marker ids must be unique, got {_short(ids)}")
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
    lim = s.planner.workspace_limits
    for k, axis in enumerate("xyz"):
        if not lim[2 * k + 1] <= goal[k] <= lim[2 * k]:
            raise ScenarioError("goal.position", f"{axis} = {goal[k]:g} m is outside the workspace "
                                                 f"({axis} in [{lim[2 * k + 1]:g}, {lim[2 * k]:g}], "
                                                 "planner.workspace_limits)")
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
    if s.perception.source == "camera":
        from pmaf_drake.perception.markers import dictionary_size

        n_ids = dictionary_size(s.perception.marker_dictionary)
        for i, marker in enumerate(ids):
            if marker >= n_ids:
                field_name = f"obstacles[{i}].marker_id" if s.obstacles[i].marker_id >= 0 else "obstacles"
                raise ScenarioError(field_name, f"marker id {marker} (obstacle {i}) is not in "
                                                f"{s.perception.marker_dictionary}, which has ids 0-{n_ids - 1}")
        if s.perception.marker_faces == "each_camera":
            from pmaf_drake.perception.markers import scenario_marker_placements

            scenario_marker_placements(s.obstacles, s.perception)   # names the dictionary if too small
    if s.landing is not None:
        s.landing.validate("landing")
