"""Planner section of a scenario (``planner:``), loaded with ``yaml_load_typed``.

Defaults are the paper's common parameter set (§IX-A): n_a = 10, r_r = 0.05, r_d = 0.35,
k_cf = 0.015, k_a = k_d = 4, k_r = 0.08, v_max = 0.2 m/s, a_max = 13 m/s², w_pl = 10, w_gd = 100,
w_od = 0.001, w_ws = 1. Every paper/code choice is documented in docs/paper-map-planner.md.
"""

import math
from dataclasses import dataclass, field

from pmaf_drake.errors import ScenarioError

PLANNER_KINDS = ("cfp", "cf", "mfi", "apf", "none")
ROUTE_MODES = ("pursuit", "waypoints")
# Upper bounds on what sizes the rollouts (see PlannerConfig.validate).
MAX_AGENTS = 100
MAX_PRED_STEPS = 20_000
MAX_ROUTE_POINTS = 2_000
HEURISTIC_NAMES = ("goal_vector", "path_length", "obstacle_distance", "path_length_obstacle", "velocity",
                   "random")


@dataclass
class PlannerConfig:
    # cfp: predictive multi-agent circular fields (the paper); cf: one circular-field agent with the
    # goal-vector heuristic; mfi: one agent with the velocity current (Ataka et al. 2018); apf: Khatib's
    # attractor + repulsion; none: hold the start position.
    kind: str = "cfp"
    # Number of predictive agents n_a (cfp only). Agents are created in the authors' order:
    # goal_vector, path_length, obstacle_distance, path_length_obstacle, velocity, then random ones.
    n_agents: int = 10
    # Explicit agent heuristics (overrides n_agents' default composition when not empty).
    heuristics: list[str] = field(default_factory=list)
    # Heuristic of the single agent of the 'cf' baseline.
    cf_heuristic: str = "goal_vector"
    # Gains: attractor k_a (Eq. 3), circular field k_cf (Eq. 4), repulsion k_r (Eq. 10), damping k_d (Eq. 2).
    k_attr: float = 4.0
    k_circ: float = 0.015
    k_repel: float = 0.08
    k_damp: float = 4.0
    # Detection shell r_d, measured from the obstacle surface to the agent surface (m).
    detect_shell_radius: float = 0.35
    # Velocity and acceleration bounds (Eqs. 19-22).
    v_max: float = 0.2
    a_max: float = 13.0
    # Virtual mass m of Eq. (1).
    mass: float = 1.0
    # Control-point radius r_r (m).
    agent_radius: float = 0.05
    # What the planner keeps clear of obstacles. 'point': the control-point sphere of radius
    # agent_radius (the paper). 'carried': everything carried with the tray (tray, cup, each arm's hand,
    # fingers and links 6-7) as boxes measured from the models at the start joints, grown by
    # body_margin, together with the control-point sphere; every obstacle then acts on the body
    # point closest to it (docs/paper-map-planner.md, "Carried body").
    body: str = "point"
    body_margin: float = 0.02
    # Circular fields and goal scaling are off within this distance of the goal (authors' code).
    approach_dist: float = 0.25
    # Code gate: no circular field while slow (< 0.5 v_max) and within 0.2 m of the plan start.
    start_gate: bool = True
    # Which obstacles the approach and start gates switch off: 'all' (authors' code) or 'static'
    # (moving obstacles keep their fields: a sphere crossing the goal as the agent arrives is avoided
    # instead of hitting it; docs/paper-map-planner.md).
    gate: str = "approaching"  # the paper: "static" (--options paper)
    # 'approaching' (an extension): within the gates a moving obstacle keeps its fields only while,
    # at its closing speed on the agent, it would reach the agent within gate_time (s); one drifting
    # slowly past the goal then no longer holds the agent in orbit around it (gen_s0_070 times out
    # with 'static').
    gate_time: float = 10.0
    # Eq. (8): v_min = v_min_factor * v_max and vicinity xi (the paper gives no values; code: 0.9, 0.15 m).
    v_min_factor: float = 0.9
    goal_vicinity: float = 0.15
    # Initial velocity of every agent (authors' code: (0.01, 0, 0); the circular field needs a direction).
    initial_velocity: list[float] = field(default_factory=lambda: [0.01, 0.0, 0.0])
    # Rollouts stop within this distance of the goal or after max_pred_steps steps.
    prediction_goal_dist: float = 0.1
    max_pred_steps: int = 1500
    # Cost weights of Eqs. (35)-(37).
    w_goal_dist: float = 100.0
    w_path_len: float = 10.0
    w_safe_dist: float = 0.001
    w_workspace: float = 1.0
    # Workspace limits [x_max, x_min, y_max, y_min, z_max, z_min] (authors' order).
    workspace_limits: list[float] = field(default_factory=lambda: [1.0, -1.0, 0.3, -0.3, 1.1, 0.2])
    # Added to an agent's cost when its rollout touches an obstacle (code; 0 = paper's cost only).
    collision_penalty: float = 10000.0
    # Added to an agent's cost when its rollout leaves the workspace limits (0 = the paper's soft
    # workspace term only; the paper counts leaving the workspace as a failure, Fig. 2).
    workspace_penalty: float = 0.0
    # Reach-aware cost (extension; 0 = the paper): the arms' reach map (planning/reach.py: how far from
    # their joint limits the arms can hold the level tray at a point, 1 mid-range, 0 at a limit) read
    # along every rollout. w_reach * sum over the rollout's points of max(0, reach_margin - m(p)), plus
    # reach_penalty for a rollout with any point below reach_margin.
    w_reach: float = 100.0  # the paper: 0 (--options paper)
    reach_penalty: float = 1000.0  # the paper: 0
    reach_margin: float = 0.1
    # Planner rate 1/T_c (Hz) and prediction period T_p = prediction_multiple * T_c.
    rate_hz: float = 100.0
    prediction_multiple: int = 1
    # Lock-step with the controller (the authors ran planner and controller in lock-step: one planner
    # step per executed segment): the executed agent waits while it leads the measured absolute
    # position by more than this distance (m). 0 = never wait (open loop at the planner rate).
    max_lead: float = 0.03
    # ... but it waits at most this many cycles in a row (then moves on until the robot is close again).
    max_wait_cycles: int = 50
    # Obstacle lead time (s; extension, 0 = the paper): the planner plans against every obstacle
    # advanced by its velocity times this, because the robot passes each point of the plan that much
    # later than the plan did (the lock-step lead: max_lead / v_max = 0.15 s by default; metric
    # plan_lag_mm). d_min (the funnel's clearance) still uses the obstacles where they are. Point-mass
    # mode has no lag (the plan is the robot): leave it 0 there.
    obstacle_lead_time: float = 0.15  # the paper: 0 (--options paper)
    # Best-agent switching: off = always agent 0; hysteresis: switch only below factor * current cost.
    switching: bool = True
    switching_hysteresis: float = 0.9
    # Circular-field force law: 'code' = (k/d^2) v x (c x v); 'paper' = k/(|d|-r_r) v x (c x d), Eq. (4)-(5).
    force_law: str = "code"
    # Closeness factor of Eq. (6): 'paper' = 1 - exp(-d/r_d); 'code' = 1 - exp(-sqrt(d)/r_d).
    closeness: str = "code"
    # Attractor switch-off test of Eq. (8): 'paper' = the attractor decelerates (v . F_g <= 0);
    # 'code' = the velocity points away from the goal (v . (p_g - p) <= 0).
    goal_switch: str = "paper"
    # Cost details: 'paper' = Eqs. (35)-(37) as printed; 'code' = weight inside the workspace square and
    # the goal term only beyond approach_dist (the authors' code: docs/authors-code.md, "Cost").
    cost: str = "paper"
    # What the real agent takes over from the best agent: 'paper' = its whole parameter set, including
    # its field vectors b_i; 'code' = only its heuristic rule (the real agent keeps its own b_i).
    adopt: str = "paper"
    # Optional per-agent variations (the paper's parameter sets); empty = all agents alike (code).
    agent_k_circ_scale: list[float] = field(default_factory=list)
    agent_v_max_scale: list[float] = field(default_factory=list)
    agent_margin: list[float] = field(default_factory=list)
    # Guidance forces: manipulability (Eqs. 12-14) and joint limits (Eqs. 15-17); 0 = off (as in the code).
    k_manip: float = 0.0
    manip_sigma_eps: float = 0.05
    k_jl: float = 0.0
    jl_range_fraction: float = 0.5
    # Rollout implementation (rule: pmaf_drake.backend.choose): 'auto' or 'numba' = the compiled
    # kernel (planning/kernel.py), 'numpy' = the numpy step, its test oracle.
    backend: str = "auto"
    # numba backend: roll the n_a predictive agents out on all cores (identical results). Off by
    # default: on two cores the worker threads slow the rest of the loop more than they save
    # (docs/performance.md).
    parallel: bool = False
    # Start each cycle's prediction at the end of the cycle before, in a worker thread, guessing that
    # the obstacles do not change; a cycle whose inputs differ recomputes, so results are identical
    # either way (planning/speculation.py). Static obstacles hit every cycle, moving ones never.
    speculate: bool = True
    # Self-collision spheres for the repulsive field (Eq. 10), 4 numbers each: cx, cy, cz, r.
    self_collision_spheres: list[float] = field(default_factory=list)
    # A route (an extension, empty = the paper: the goal is the attractor): way points [x, y, z] of
    # the tray's centre between the start and the goal, e.g. a contact-free carry of the whole-body
    # check (python -m pmaf_drake.tools.whole_body --save-route). The agents are then attracted
    # to a sub-goal route_lookahead (m) along the polyline start -> way points -> goal beyond the
    # real agent's progress on it (the progress only advances); the plan is reached at the goal.
    route: list[list[float]] = field(default_factory=list)
    route_lookahead: float = 0.15
    # How the route is followed: "pursuit" (above); "waypoints": the plan is the way points
    # themselves, one after the other, each held until the measured tray is within route_tolerance
    # (m) of it, then the goal (an extension for static scenes: the fields and the agents' prediction
    # are not used; a route of python -m pmaf_drake.tools.controller_route, searched with the
    # controller driven exactly so, docs/contact-free.md, "Static 1 along a controller route").
    route_mode: str = "pursuit"
    route_tolerance: float = 0.005

    def validate(self, prefix: str = "planner") -> None:
        def err(name, problem):
            raise ScenarioError(f"{prefix}.{name}", problem)

        if self.kind not in PLANNER_KINDS:
            err("kind", f"must be one of {', '.join(PLANNER_KINDS)}, got '{self.kind}'")
        for name in ("force_law", "closeness", "goal_switch", "cost", "adopt"):
            if getattr(self, name) not in ("paper", "code"):
                err(name, f"must be 'paper' or 'code', got '{getattr(self, name)}'")
        if self.gate not in ("all", "static", "approaching"):
            err("gate", f"must be 'all', 'static' or 'approaching', got '{self.gate}'")
        if not (isinstance(self.gate_time, (int, float)) and not isinstance(self.gate_time, bool)
                and math.isfinite(self.gate_time) and self.gate_time > 0):
            err("gate_time", f"must be a finite time > 0 (s), got {self.gate_time!r}")
        if self.body not in ("point", "carried"):
            err("body", f"must be 'point' or 'carried', got '{self.body}'")
        if not (isinstance(self.body_margin, (int, float)) and math.isfinite(self.body_margin)
                and 0.0 <= self.body_margin <= self.agent_radius):
            err("body_margin", f"must be a finite distance in [0, agent_radius = {self.agent_radius}], "
                f"got {self.body_margin!r}")
        if self.backend not in ("auto", "numpy", "numba"):
            err("backend", f"must be auto, numpy or numba, got '{self.backend}'")
        # Bounds on what sizes the rollouts' memory and time, checked before anything is sized by
        # them: 100 agents x 20,000 steps is already some 100 times the 10 ms cycle's budget.
        for name, lo, hi in (("n_agents", 1, MAX_AGENTS), ("max_pred_steps", 1, MAX_PRED_STEPS),
                             ("prediction_multiple", 1, 1000), ("max_wait_cycles", 0, 1_000_000)):
            value = getattr(self, name)
            if not lo <= value <= hi:
                err(name, f"must be an integer in [{lo}, {hi}], got {value}")
        for name, hi in (("heuristics", MAX_AGENTS), ("route", MAX_ROUTE_POINTS),
                         ("self_collision_spheres", 4 * 100), ("agent_k_circ_scale", MAX_AGENTS),
                         ("agent_v_max_scale", MAX_AGENTS), ("agent_margin", MAX_AGENTS)):
            if len(getattr(self, name)) > hi:
                err(name, f"has {len(getattr(self, name))} entries; at most {hi}")
        if isinstance(self.rate_hz, (int, float)) and self.rate_hz > 1000.0:
            err("rate_hz", f"must be <= 1000 Hz (the controller's rate), got {self.rate_hz}")
        if self.cf_heuristic not in HEURISTIC_NAMES:
            err("cf_heuristic", f"must be one of {', '.join(HEURISTIC_NAMES)}, got '{self.cf_heuristic}'")
        for i, h in enumerate(self.heuristics):
            if h not in HEURISTIC_NAMES:
                err(f"heuristics[{i}]", f"must be one of {', '.join(HEURISTIC_NAMES)}, got '{h}'")
        floats = dict(k_attr=">=0", k_circ=">=0", k_repel=">=0", k_damp=">0", detect_shell_radius=">0",
                      v_max=">0", a_max=">0", mass=">0", agent_radius=">=0", approach_dist=">=0",
                      v_min_factor=">=0", goal_vicinity=">=0", prediction_goal_dist=">0",
                      w_goal_dist=">=0", w_path_len=">=0", w_safe_dist=">=0", w_workspace=">=0",
                      collision_penalty=">=0", workspace_penalty=">=0", w_reach=">=0", reach_penalty=">=0",
                      reach_margin="any", rate_hz=">0", switching_hysteresis=">0",
                      k_manip=">=0", manip_sigma_eps=">0", k_jl=">=0", jl_range_fraction=">0",
                      obstacle_lead_time=">=0")
        for name, rule in floats.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                err(name, f"must be a finite number, got {value!r}")
            if rule == ">0" and value <= 0:
                err(name, f"must be > 0, got {value!r}")
            if rule == ">=0" and value < 0:
                err(name, f"must be >= 0, got {value!r}")
        if not -1.0 <= self.reach_margin <= 1.0:
            err("reach_margin", f"must be a joint margin in [-1, 1], got {self.reach_margin}")
        if self.switching_hysteresis > 1.0:
            err("switching_hysteresis", f"must be in (0, 1], got {self.switching_hysteresis}")
        if self.jl_range_fraction > 1.0:
            err("jl_range_fraction", f"must be in (0, 1], got {self.jl_range_fraction}")
        if not (math.isfinite(self.max_lead) and self.max_lead >= 0.0):
            err("max_lead", f"must be a finite distance >= 0, got {self.max_lead}")
        self._vec("initial_velocity", 3, err)
        lim = self._vec("workspace_limits", 6, err)
        for k, axis in enumerate("xyz"):
            if lim[2 * k] <= lim[2 * k + 1]:
                err("workspace_limits", f"{axis}_max ({lim[2 * k]}) must be > {axis}_min ({lim[2 * k + 1]}); "
                    "order is [x_max, x_min, y_max, y_min, z_max, z_min]")
        n = self.agent_count()
        for name, positive in (("agent_k_circ_scale", False), ("agent_v_max_scale", True), ("agent_margin", False)):
            values = getattr(self, name)
            if values and len(values) != n:
                err(name, f"needs one value per agent ({n}), got {len(values)}")
            for i, v in enumerate(values):
                if not math.isfinite(v) or v < 0 or (positive and v == 0):
                    err(f"{name}[{i}]", f"must be a finite number {'> 0' if positive else '>= 0'}, got {v!r}")
        for i, point in enumerate(self.route):
            if len(point) != 3 or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                          and math.isfinite(v) for v in point):
                err(f"route[{i}]", f"must be a point [x, y, z] of finite numbers (m), got {point!r}")
        if self.route and not (math.isfinite(self.route_lookahead) and self.route_lookahead > 0.0):
            err("route_lookahead", f"must be a finite distance > 0 (m), got {self.route_lookahead!r}")
        if self.route_mode not in ROUTE_MODES:
            err("route_mode", f"must be one of {', '.join(ROUTE_MODES)}, got {self.route_mode!r}")
        if self.route_mode == "waypoints" and not self.route:
            err("route_mode", "'waypoints' follows planner.route, which is empty")
        if not (math.isfinite(self.route_tolerance) and self.route_tolerance > 0.0):
            err("route_tolerance", f"must be a finite distance > 0 (m), got {self.route_tolerance!r}")
        spheres = self.self_collision_spheres
        if len(spheres) % 4:
            err("self_collision_spheres", f"needs 4 numbers per sphere (cx, cy, cz, r), got {len(spheres)}")
        for i in range(len(spheres) // 4):
            s = spheres[4 * i: 4 * i + 4]
            if not all(math.isfinite(v) for v in s) or s[3] <= 0:
                err(f"self_collision_spheres[{i}]", f"needs finite centre and radius > 0, got {s}")

    def _vec(self, name, n, err):
        values = getattr(self, name)
        if len(values) != n:
            err(name, f"needs {n} numbers, got {values!r}")
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values):
            err(name, f"must be finite numbers, got {values!r}")
        return list(values)

    def agent_heuristics(self) -> list[str]:
        """Heuristic name of every agent the planner kind uses."""
        if self.kind == "cfp":
            if self.heuristics:
                return list(self.heuristics)
            order = list(HEURISTIC_NAMES[:5])
            return (order + ["random"] * self.n_agents)[: self.n_agents]
        if self.kind == "cf":
            return [self.cf_heuristic]
        if self.kind == "mfi":
            return ["velocity"]
        return ["none"]

    def uses_reach(self) -> bool:
        """Whether the cost reads the arms' reach map (w_reach or reach_penalty set)."""
        return self.w_reach > 0.0 or self.reach_penalty > 0.0

    def agent_count(self) -> int:
        return len(self.agent_heuristics())
