"""The predictive multi-agent planner (CFP, paper §IV-F/H) and its baselines as a pure function.

    consts = make_consts(config, goal, n_obstacles, seed)
    state = initial_state(consts, start_position)
    state, out = planner_step(consts, state, obstacles, jacobian=None, joints=None, measured=None)

``planner_step`` never mutates its input state: it returns a new :class:`PlannerState`. One call is
one planning cycle T_c: for ``cfp`` (every ``prediction_multiple``-th cycle) all agents are rolled out
from the real agent's state until they are near the goal or take ``max_pred_steps`` steps, the costs
(35)-(37) are evaluated, the best agent is chosen with hysteresis, and then the real agent takes one
step with the best agent's parameter set.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from pmaf_drake.interfaces import OBSTACLE_STRIDE
from pmaf_drake.planning import fields
from pmaf_drake.planning import heuristics as H
from pmaf_drake.planning.agents import AgentGroup, FieldParams, Obstacles, apf_step, obstacle_geometry, rollout
from pmaf_drake.planning.config import PlannerConfig
from pmaf_drake.planning.cost import CostWeights, agent_costs, workspace_limits
from pmaf_drake.planning.ellipsoid import closest_point, is_sphere

STATUS_OK = 0
STATUS_REACHED = 1
STATUS_ALL_AGENTS_FAIL = 2   # every predicted agent collides or leaves the workspace
STATUS_HOLD = 3              # planner kind 'none' (holds the start)
STATUS_IN_COLLISION = 4      # the executed control sphere touches an obstacle
STATUS_NAMES = {STATUS_OK: "ok", STATUS_REACHED: "reached", STATUS_ALL_AGENTS_FAIL: "all_agents_fail",
                STATUS_HOLD: "hold", STATUS_IN_COLLISION: "in_collision"}


@dataclass
class PlannerConsts:
    config: PlannerConfig
    kind: str
    goal: np.ndarray
    goal_tolerance: float
    n_obstacles: int
    heuristics: list
    group: AgentGroup
    fp: FieldParams
    weights: CostWeights
    q_min: Optional[np.ndarray]
    q_max: Optional[np.ndarray]
    singles: list = field(default_factory=list)   # one-agent groups, for the real agent

    @property
    def n_agents(self) -> int:
        return self.group.n


def _copy_unless_frozen(a: np.ndarray) -> np.ndarray:
    return a if not a.flags.writeable else a.copy()


def _frozen(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (``a`` itself is left as it is): see PlannerState.__deepcopy__."""
    v = a.view()
    v.flags.writeable = False
    return v


@dataclass
class PlannerState:
    initialized: bool
    p: np.ndarray                # real agent position (the reference), (3,)
    v: np.ndarray                # real agent velocity, (3,)
    p_start: np.ndarray          # plan start
    known: np.ndarray            # (O,) real agent's "obstacle known" flags
    b: np.ndarray                # (O, 3) real agent's field vectors
    b_pred: np.ndarray           # (A, O, 3) each predictive agent's field vectors
    committed: np.ndarray        # (A, O) b_pred fixed for obstacles the real agent knows
    best: int = 0
    costs: np.ndarray = None     # (A,) last evaluated costs
    step: int = 0
    path_length: float = 0.0
    switches: int = 0
    reached: bool = False
    status: int = STATUS_OK
    d_min: float = np.inf        # distance from the measured position to the nearest obstacle surface
    paths: tuple = ()            # predicted paths of the last prediction, one (k_i, 3) array per agent
    pred_steps: int = 0          # steps of the longest rollout of the last prediction
    all_fail: bool = False
    waited: int = 0              # consecutive cycles the executed agent has waited for the robot
    # planner.route (else None): the polyline start -> way points -> goal sampled every
    # ROUTE_SPACING (read-only, shared by the state's clones), its arc length, and the sample the
    # real agent has progressed to (it only advances)
    route: Optional[np.ndarray] = None
    route_arc: Optional[np.ndarray] = None
    route_index: int = 0

    def replace(self, **kw) -> "PlannerState":
        return dataclasses.replace(self, **kw)

    def __deepcopy__(self, memo) -> "PlannerState":
        # Drake clones the abstract state (twice per planner cycle); the generic deepcopy recursion
        # over ten predicted paths costs 110 µs per clone. Every field is a scalar, an array or the
        # tuple of path arrays, so copying the arrays is a complete deep copy; read-only arrays (the
        # predicted paths, frozen when a cycle makes them) cannot change, so the copy shares them.
        new = dataclasses.replace(self)
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                setattr(new, f.name, _copy_unless_frozen(v))
            elif isinstance(v, tuple):
                setattr(new, f.name, tuple(_copy_unless_frozen(a) if isinstance(a, np.ndarray) else a for a in v))
        return new


@dataclass
class PlannerOutput:
    reference: np.ndarray        # (6,) [p, v]
    d_min: float
    best_agent: int
    agent_costs: np.ndarray
    predicted_paths: tuple
    status: int
    reached: bool


def agent_body(config: PlannerConfig, body_boxes=None) -> np.ndarray:
    """The boxes (K, 6) the planner keeps clear: none for the paper's point agent; for 'carried' the
    given boxes of the carried assembly plus the cube of half-size agent_radius around the control
    point, so the control-point sphere (the paper's success test) keeps body_margin of clearance too."""
    if config.body == "point":
        return np.zeros((0, 6))
    if body_boxes is None:
        raise ValueError("planner.body 'carried' needs the carried body's boxes "
                         "(pmaf_drake.scene.carried_body_boxes(q_left, q_right))")
    boxes = np.asarray(body_boxes, dtype=float).reshape(-1, 6)
    if not np.all(np.isfinite(boxes)) or np.any(boxes[:, 3:] < boxes[:, :3]):
        raise ValueError(f"carried body boxes must be finite with hi >= lo, got {boxes.tolist()}")
    a = config.agent_radius
    return np.vstack([np.r_[-a, -a, -a, a, a, a][None], boxes])


def make_consts(config: PlannerConfig, goal, n_obstacles: int, seed: int = 0, goal_tolerance: float = 0.01,
                q_min=None, q_max=None, body_boxes=None, reach_map=None) -> PlannerConsts:
    """Precomputes everything constant over a plan (agent parameter sets, random vectors from the seed).

    body_boxes: the carried assembly's boxes for ``config.body == 'carried'`` (see :func:`agent_body`).
    reach_map: the arms' :class:`pmaf_drake.planning.reach.ReachMap`, needed when the config's cost
    reads it (``w_reach`` or ``reach_penalty`` > 0), ignored otherwise.
    """
    config.validate("planner")
    boxes = agent_body(config, body_boxes)
    names = config.agent_heuristics()
    A = len(names)
    kinds = np.array([H.KIND_BY_NAME.get(nm, H.GOAL_VECTOR) for nm in names], dtype=int)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x504D4146]))
    rnd = H.random_vectors(rng, A, max(n_obstacles, 1))[:, :n_obstacles]

    def per_agent(values, default):
        return np.asarray(values, dtype=float) if values else np.full(A, default)

    k_circ = config.k_circ * per_agent(config.agent_k_circ_scale, 1.0)
    v_max = config.v_max * per_agent(config.agent_v_max_scale, 1.0)
    radius = (config.agent_radius if config.body == "point" else config.body_margin) + per_agent(config.agent_margin, 0.0)
    group = AgentGroup(kinds, k_circ, v_max, radius, rnd)
    sc = np.asarray(config.self_collision_spheres, dtype=float).reshape(-1, 4)
    fp = FieldParams(k_attr=config.k_attr, k_damp=config.k_damp, k_repel=config.k_repel,
                     r_d=config.detect_shell_radius, a_max=config.a_max, mass=config.mass, dt=1.0 / config.rate_hz,
                     approach_dist=config.approach_dist, start_gate=config.start_gate,
                     v_min_factor=config.v_min_factor, goal_vicinity=config.goal_vicinity,
                     force_law=config.force_law, closeness=config.closeness,
                     goal_switch=config.goal_switch, backend=config.backend,
                     sc_centers=sc[:, :3].copy(), sc_radii=sc[:, 3].copy(), body_boxes=boxes,
                     parallel=bool(config.parallel), gate_moving=config.gate == "all",
                     gate_time=config.gate_time if config.gate == "approaching" else math.inf)
    upper, lower = workspace_limits(config.workspace_limits)
    if config.uses_reach() and reach_map is None:
        raise ValueError("planner.w_reach / planner.reach_penalty need the arms' reach map "
                         "(pmaf_drake.planning.reach.reach_map_for(q_left, q_right))")
    weights = CostWeights(config.w_path_len, config.w_goal_dist, config.w_safe_dist, config.w_workspace,
                          upper, lower, config.collision_penalty, config.approach_dist, config.cost,
                          config.workspace_penalty,
                          reach=reach_map.arrays() if config.uses_reach() else None,
                          w_reach=config.w_reach, reach_penalty=config.reach_penalty,
                          reach_margin=config.reach_margin)
    goal = np.asarray(goal, dtype=float).reshape(3)
    if not np.all(np.isfinite(goal)):
        raise ValueError(f"planner goal must be finite, got {goal}")
    return PlannerConsts(config, config.kind, goal, float(goal_tolerance), int(n_obstacles), names, group, fp,
                         weights, None if q_min is None else np.asarray(q_min, float),
                         None if q_max is None else np.asarray(q_max, float),
                         [group.subset(a) for a in range(A)])


def initial_state(consts: PlannerConsts, start_position) -> PlannerState:
    p = np.asarray(start_position, dtype=float).reshape(3)
    if not np.all(np.isfinite(p)):
        raise ValueError(f"planner start position must be finite, got {p}")
    O, A = consts.n_obstacles, consts.n_agents
    b0 = np.zeros((O, 3))
    b0[:, 2] = 1.0
    # the pursuit's samples; route_mode 'waypoints' indexes planner.route itself (route_index)
    pursuit = bool(consts.config.route) and consts.config.route_mode == "pursuit"
    route, arc = route_samples(p, consts.config.route, consts.goal) if pursuit else (None, None)
    return PlannerState(initialized=True, p=p.copy(), v=np.asarray(consts.config.initial_velocity, float).copy(),
                        p_start=p.copy(), known=np.zeros(O, bool), b=b0, b_pred=np.broadcast_to(b0, (A, O, 3)).copy(),
                        committed=np.zeros((A, O), bool), best=0, costs=np.zeros(A),
                        status=STATUS_HOLD if consts.kind == "none" else STATUS_OK, route=route, route_arc=arc)


ROUTE_SPACING = 0.005   # m between the samples of planner.route's polyline


def route_samples(start, waypoints, goal, spacing: float = ROUTE_SPACING):
    """The polyline start -> ``waypoints`` -> goal sampled every ``spacing`` (its ends included):
    (points (N, 3), arc length (N,)), both read-only. Repeated points are dropped."""
    P = np.vstack([np.reshape(start, (1, 3)), np.reshape(np.asarray(waypoints, float), (-1, 3)),
                   np.reshape(goal, (1, 3))])
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    keep = np.r_[True, seg > 1e-9]
    P, seg = P[keep], seg[seg > 1e-9]
    arc = np.r_[0.0, np.cumsum(seg)]
    s = np.r_[np.arange(0.0, arc[-1], spacing), arc[-1]] if arc[-1] > 0.0 else np.zeros(1)
    R = np.column_stack([np.interp(s, arc, P[:, d]) for d in range(3)])
    return _frozen(R), _frozen(s)


def route_goal(consts: PlannerConsts, state: PlannerState, p=None):
    """The attractor's goal this cycle and the route progress: the goal itself without a route;
    with one, the sample ``route_lookahead`` along the route beyond the sample closest to ``p``
    (default: the real agent) among the next 2 x lookahead of route from the progress so far (the
    goal once that passes the route's end)."""
    if state.route is None:
        return consts.goal, 0
    R, s = state.route, state.route_arc
    p = state.p if p is None else p
    look = consts.config.route_lookahead
    i0 = state.route_index
    window = R[i0: i0 + int(math.ceil(2.0 * look / ROUTE_SPACING)) + 1]
    d = window - p
    j = i0 + int(np.argmin(np.einsum("ij,ij->i", d, d)))
    k = int(np.searchsorted(s, s[j] + look - 1e-9))   # the first sample at least the lookahead on
    return (consts.goal if k >= len(s) - 1 else R[k]), j


def uninitialized_state(consts: PlannerConsts) -> PlannerState:
    s = initial_state(consts, np.zeros(3))
    return s.replace(initialized=False)


def split_obstacles(obstacles, n_obstacles: int):
    """(C, R, W, valid) from the flat obstacle list (docs/architecture.md) or pass a 4-tuple through."""
    if isinstance(obstacles, tuple):
        C, R, W, valid = obstacles
        return (np.asarray(C, float).reshape(-1, 3), np.asarray(R, float).reshape(-1, 3),
                np.asarray(W, float).reshape(-1, 3), np.asarray(valid, bool).reshape(-1))
    v = np.asarray(obstacles, dtype=float).reshape(-1)
    if v.size != OBSTACLE_STRIDE * n_obstacles:
        raise ValueError(f"obstacle list has {v.size} numbers, expected {OBSTACLE_STRIDE} x {n_obstacles}")
    m = v.reshape(n_obstacles, OBSTACLE_STRIDE)
    return m[:, 0:3], m[:, 3:6], m[:, 6:9], m[:, 9] > 0.5


def distance_to_obstacles(p, C, R, valid, boxes=None) -> float:
    """Distance from p (or from the body ``boxes`` offset from p) to the nearest valid obstacle
    surface (negative inside), inf with none."""
    idx = np.flatnonzero(valid)
    if idx.size == 0:
        return float("inf")
    p = np.asarray(p, float)
    if boxes is not None and len(boxes):
        Rv = R[idx]
        obs = Obstacles(C[idx], Rv, np.zeros_like(Rv), bool(np.all(is_sphere(Rv))))
        _, surf, _ = obstacle_geometry(p[None], obs, np.asarray(boxes, float))
        return float(surf.min())
    Rv = R[idx]
    sph = is_sphere(Rv)
    best = np.inf
    if sph.any():
        d = np.linalg.norm(C[idx][sph] - p, axis=1) - Rv[sph, 0]
        best = float(d.min())
    if not sph.all():
        _, sd, _ = closest_point(p[None], C[idx][~sph], Rv[~sph])
        best = min(best, float(sd.min()))
    return best


def outputs(state: PlannerState, consts: PlannerConsts) -> PlannerOutput:
    v = np.zeros(3) if (state.reached or consts.kind == "none") else state.v
    return PlannerOutput(np.concatenate([state.p, v]), state.d_min, state.best,
                         state.costs, state.paths, state.status, state.reached)


def _guidance(consts: PlannerConsts, jacobian, joints):
    cfg = consts.config
    extra, manip = None, None
    if jacobian is None or (cfg.k_manip == 0.0 and cfg.k_jl == 0.0):
        return extra, manip
    J = np.asarray(jacobian, dtype=float).reshape(3, -1)
    if not np.all(np.isfinite(J)):
        raise ValueError("planner guidance: absolute_jacobian contains NaN or inf")
    if joints is not None and not np.all(np.isfinite(joints)):
        raise ValueError("planner guidance: joint_positions contain NaN or inf")
    if cfg.k_manip > 0.0:
        sigma, w = fields.manipulability_direction(J)
        manip = (fields.manipulability_gain(sigma, cfg.k_manip, cfg.manip_sigma_eps), w)
    if cfg.k_jl > 0.0 and joints is not None and consts.q_min is not None:
        extra = fields.joint_limit_force(J, joints, consts.q_min, consts.q_max, cfg.k_jl, cfg.jl_range_fraction)
    return extra, manip


def _checked_obstacles(consts: PlannerConsts, obstacles):
    C, R, W, valid = split_obstacles(obstacles, consts.n_obstacles)
    if not (np.all(np.isfinite(C[valid])) and np.all(np.isfinite(R[valid])) and np.all(np.isfinite(W[valid]))):
        raise ValueError("obstacle input contains NaN or inf for a valid obstacle")
    if np.any(R[valid] <= 0.0):
        raise ValueError(f"obstacle semi-axes must be > 0, got {R[valid].tolist()}")
    return C, R, W, valid


def _valid_obstacles(C, R, W, valid):
    idx = np.flatnonzero(valid)
    return idx, Obstacles(C[idx].copy(), R[idx].copy(), W[idx].copy(),
                          bool(np.all(is_sphere(R[idx]))) if idx.size else True)


def _planning_obstacles(consts: PlannerConsts, C, R, W, valid):
    """The valid obstacles the agents plan against: each advanced by its velocity times
    ``config.obstacle_lead_time`` (0: where they are)."""
    lead = consts.config.obstacle_lead_time
    return _valid_obstacles(C + lead * W if lead > 0.0 else C, R, W, valid)


def _prediction_args(consts: PlannerConsts, state: PlannerState, idx, obs, extra, manip, goal) -> tuple:
    """The arguments of :func:`rollout` for the prediction of a cycle that starts in ``state``
    (``goal``: the cycle's attractor goal, :func:`route_goal`)."""
    group, cfg = consts.group, consts.config
    A = group.n
    known0 = state.known[idx][None, :] & state.committed[:, idx]
    return (np.broadcast_to(state.p, (A, 3)), np.broadcast_to(state.v, (A, 3)), known0, state.b_pred[:, idx],
            obs, group, group.rnd[:, idx], consts.fp, goal, state.p_start, cfg.max_pred_steps,
            cfg.prediction_goal_dist, extra, manip)


def _waypoint_step(consts: PlannerConsts, state: PlannerState, p_meas, d_min, C, R, valid, boxes):
    """``route_mode: waypoints``: the plan is the route's way point ``route_index`` (then the goal),
    held until the measured position is within ``route_tolerance`` of it; no fields, no prediction."""
    cfg = consts.config
    W = cfg.route
    i = state.route_index
    target = consts.goal if i >= len(W) else np.asarray(W[i], float)
    if i < len(W) and float(np.linalg.norm(p_meas - target)) < cfg.route_tolerance:
        i += 1
        target = consts.goal if i >= len(W) else np.asarray(W[i], float)
    p_new = np.array(target, dtype=float)
    reached = bool(np.linalg.norm(consts.goal - p_new) < consts.goal_tolerance)
    status = STATUS_REACHED if reached else STATUS_OK
    radius = float(consts.group.radius.min())
    if not reached and np.any(valid) and distance_to_obstacles(p_new, C, R, valid, boxes) <= radius:
        status = STATUS_IN_COLLISION
    new = state.replace(p=p_new, v=np.zeros(3), step=state.step + 1,
                        path_length=state.path_length + float(np.linalg.norm(p_new - state.p)),
                        reached=reached, status=status, d_min=d_min, route_index=i)
    return new, outputs(new, consts)


def next_prediction_args(consts: PlannerConsts, state: PlannerState, obstacles, jacobian=None, joints=None):
    """The :func:`rollout` arguments of the prediction that ``planner_step(consts, state, obstacles,
    jacobian, joints)`` would run, or None when that cycle predicts nothing (not ``cfp``, reached, or
    not a ``prediction_multiple``-th cycle). Used to start the next cycle's prediction early
    (:class:`pmaf_drake.planning.speculation.SpeculativePredictor`), guessing that the inputs do not change."""
    if (consts.kind != "cfp" or consts.config.route_mode == "waypoints" or not state.initialized or state.reached
            or state.step % consts.config.prediction_multiple != 0):
        return None
    idx, obs = _planning_obstacles(consts, *_checked_obstacles(consts, obstacles))
    extra, manip = _guidance(consts, jacobian, joints)
    return _prediction_args(consts, state, idx, obs, extra, manip, route_goal(consts, state)[0])


def planner_step(consts: PlannerConsts, state: PlannerState, obstacles, jacobian=None, joints=None,
                 measured=None, predict=rollout):
    """One planning cycle. Returns (new_state, PlannerOutput).

    ``predict``: called as ``predict(*args)`` with :func:`rollout`'s arguments for the agents'
    prediction; it must return what ``rollout(*args)`` returns (a cache of precomputed rollouts can
    stand in for it)."""
    if not state.initialized:
        raise ValueError("planner state is not initialized (call initial_state with the start position)")
    C, R, W, valid = _checked_obstacles(consts, obstacles)
    p_meas = state.p if measured is None else np.asarray(measured, dtype=float).reshape(3)
    boxes = consts.fp.body_boxes
    d_min = distance_to_obstacles(p_meas, C, R, valid, boxes)
    kind = consts.kind
    if kind == "none" or state.reached:
        new = state.replace(d_min=d_min, step=state.step + 1,
                            status=STATUS_HOLD if kind == "none" else STATUS_REACHED)
        return new, outputs(new, consts)
    if consts.config.route_mode == "waypoints":
        return _waypoint_step(consts, state, p_meas, d_min, C, R, valid, boxes)
    lead = consts.config.max_lead
    waited = 0
    if measured is not None and lead > 0.0 and float(np.linalg.norm(state.p - p_meas)) > lead:
        # Lock-step: the executed agent waits for the robot (nothing else changes this cycle), but
        # never longer than max_wait: a robot that cannot follow (a joint limit, say) must not
        # deadlock the plan; the agent then moves on until the robot is close again.
        waited = state.waited
        if waited < consts.config.max_wait_cycles:
            new = state.replace(d_min=d_min, waited=waited + 1)
            return new, outputs(new, consts)

    idx, obs = _planning_obstacles(consts, C, R, W, valid)
    fp, group, cfg = consts.fp, consts.group, consts.config
    goal, route_index = route_goal(consts, state)
    extra, manip = _guidance(consts, jacobian, joints)
    known, b = state.known.copy(), state.b.copy()
    b_pred, committed = state.b_pred, state.committed
    best, costs, paths, pred_steps, switches = state.best, state.costs, state.paths, state.pred_steps, state.switches
    all_fail = state.all_fail
    entered = None

    if kind == "apf":
        Pn, Vn, _ = apf_step(state.p[None], state.v[None], obs, group, fp, goal)
    else:
        if kind == "cfp" and state.step % cfg.prediction_multiple == 0:
            A = group.n
            ro = predict(*_prediction_args(consts, state, idx, obs, extra, manip, goal))
            costs, terms = agent_costs(ro.paths, ro.lengths, ro.clear_min, ro.collided, goal, consts.weights)
            b_pred = b_pred.copy()
            b_pred[:, idx] = ro.B
            entered = np.zeros_like(committed)
            entered[:, idx] = ro.known
            all_fail = bool(np.all(ro.collided | terms["left_workspace"]))
            if cfg.switching:
                j = int(np.argmin(costs))
                if j != best and costs[j] < cfg.switching_hysteresis * costs[best]:
                    best = j
                    switches += 1
            # read-only views of this rollout's own result (no copy; the state's clones share them)
            paths = tuple(_frozen(ro.paths[: ro.lengths[a] + 1, a]) for a in range(A))
            pred_steps = ro.steps
        real = consts.singles[best]
        B_use = b[idx]
        if cfg.adopt == "paper" and kind == "cfp":
            use_pred = committed[best, idx]
            B_use = np.where(use_pred[:, None], b_pred[best, idx], B_use)
        one = rollout(state.p[None], state.v[None], known[idx][None], B_use[None], obs, real, real.rnd[:, idx], fp,
                      goal, state.p_start, 1, 0.0, extra, manip)
        Pn, Vn, kn, Bn = one.P, one.V, one.known, one.B
        newly = kn[0] & ~known[idx]
        b_sub = b[idx]
        b_sub[newly] = Bn[0][newly]
        b[idx] = b_sub
        known[idx] = kn[0]
    p_new, v_new = Pn[0], Vn[0]
    if entered is not None:
        committed = committed | (known[None, :] & entered)
    reached = bool(np.linalg.norm(consts.goal - p_new) < consts.goal_tolerance)
    status = STATUS_OK
    if all_fail and kind == "cfp":
        status = STATUS_ALL_AGENTS_FAIL
    if idx.size and distance_to_obstacles(p_new, C, R, valid, boxes) <= float(group.radius.min()):
        status = STATUS_IN_COLLISION
    if reached:
        status = STATUS_REACHED
    new = PlannerState(True, p_new, v_new, state.p_start, known, b, b_pred, committed, best, costs,
                       state.step + 1, state.path_length + float(np.linalg.norm(p_new - state.p)), switches,
                       reached, status, d_min, paths, pred_steps, all_fail, waited,
                       state.route, state.route_arc, route_index)
    return new, outputs(new, consts)
