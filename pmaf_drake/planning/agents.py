"""One step of n agents at once (the fused, vectorised form of Eqs. 1-11, 19-22) and rollouts.

Every array has the agents along axis 0 and (valid) obstacles along axis 1:
P, V (A, 3); known (A, O) bool; B (A, O, 3) unit field vectors; obstacle centres C (O, 3), semi-axes
R (O, 3), velocities W (O, 3). The formulas are those of :mod:`fields` and :mod:`heuristics`; the step
only fuses them to keep the number of numpy calls per step small.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pmaf_drake.backend import choose
from pmaf_drake.planning import heuristics as H
from pmaf_drake.planning.ellipsoid import closest_point
from pmaf_drake.planning.fields import CLEARANCE_FLOOR, any_perpendicular

_I1 = np.array([1, 2, 0])
_I2 = np.array([2, 0, 1])


def _cross(a, b):
    return a[..., _I1] * b[..., _I2] - a[..., _I2] * b[..., _I1]


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


@dataclass
class AgentGroup:
    """Constant per-agent data of a group stepped together."""

    kinds: np.ndarray      # (A,) heuristic ids
    k_circ: np.ndarray     # (A,)
    v_max: np.ndarray      # (A,)
    radius: np.ndarray     # (A,) control-point radius plus safety margin
    rnd: np.ndarray        # (A, O_all, 3) random unit vectors (per scenario obstacle)

    def __post_init__(self):
        self.kinds = np.asarray(self.kinds, dtype=int)
        self.n = len(self.kinds)
        self.fixed = np.isin(self.kinds, H.FIXED_KINDS)
        self.pl = self.kinds == H.PATH_LENGTH
        self.vel = self.kinds == H.VELOCITY
        self.any_fixed, self.any_pl, self.any_vel = bool(self.fixed.any()), bool(self.pl.any()), bool(self.vel.any())
        self.only = None
        for mask, name in ((self.fixed, "fixed"), (self.pl, "pl"), (self.vel, "vel")):
            if mask.all():
                self.only = name
        self.vmax_c = self.v_max[:, None]
        self.kc_c = self.k_circ[:, None]
        self.r_c = self.radius[:, None]

    def subset(self, idx):
        idx = np.atleast_1d(idx)
        return AgentGroup(self.kinds[idx], self.k_circ[idx], self.v_max[idx], self.radius[idx], self.rnd[idx])


@dataclass
class FieldParams:
    """Constant scalars of the field (shared by all agents)."""

    k_attr: float
    k_damp: float
    k_repel: float
    r_d: float
    a_max: float
    mass: float
    dt: float
    approach_dist: float
    start_gate: bool
    v_min_factor: float
    goal_vicinity: float
    force_law: str        # 'paper' | 'code'
    closeness: str        # 'paper' | 'code'
    goal_switch: str      # Eq. (8) test: 'paper' = v . F_g <= 0; 'code' = v . (p_g - p) <= 0
    sc_centers: np.ndarray  # (S, 3) self-collision spheres
    sc_radii: np.ndarray    # (S,)
    backend: str = "auto"   # 'auto' | 'numpy' | 'numba' (rollouts)
    # The agent's body: boxes (K, 6) = [lo(3), hi(3)] offset from its point, world axes; K = 0 is the
    # paper's point agent. With a body every obstacle acts on the body point closest to it.
    body_boxes: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    # The approach and start gates switch the circular fields of every obstacle off (True, the
    # authors' code) or only of static ones (False).
    gate_moving: bool = True
    # With gate_moving False: a moving obstacle keeps its fields within the gates only if, at its
    # closing speed on the agent (W . (p - c)/|p - c|), it would reach the agent within this time (s);
    # inf = always (gate 'static'), a finite value = gate 'approaching'.
    gate_time: float = math.inf
    # Roll the agents out on several threads (numba parallel build; identical results).
    parallel: bool = False


@dataclass
class Obstacles:
    """The valid obstacles at the step's time."""

    C: np.ndarray   # (O, 3)
    R: np.ndarray   # (O, 3)
    W: np.ndarray   # (O, 3)
    spheres: bool   # every one is a sphere (closed form)

    @property
    def n(self):
        return self.C.shape[0]


def body_points(P, T, boxes):
    """Closest points of each agent's body to targets: P (A, 3), T (A, O, 3) -> (A, O, 3).

    The body is the union of the boxes [lo, hi] offset from the agent's point (first box wins ties).
    """
    d = T - P[:, None, :]
    c = np.clip(d[..., None, :], boxes[:, :3], boxes[:, 3:])      # (A, O, K, 3)
    e = d[..., None, :] - c
    k = np.argmin(_dot(e, e), axis=-1)
    ck = np.take_along_axis(c, k[..., None, None], axis=2)[..., 0, :]
    return P[:, None, :] + ck


def obstacle_geometry(P, obs: Obstacles, boxes):
    """(rel, surf, n): obstacle centre minus the agent's closest (body) point, the signed distance of
    that point to the surface, and the unit normal pointing into the obstacle; each (A, O, ...)."""
    A = P.shape[0]
    if boxes.shape[0]:
        Q = body_points(P, np.broadcast_to(obs.C[None], (A, obs.n, 3)), boxes)
    else:
        Q = P[:, None, :]
    rel = obs.C[None, :, :] - Q
    if obs.spheres:
        dc = np.sqrt(_dot(rel, rel))
        n = rel / np.maximum(dc, 1e-12)[..., None]
        return rel, dc - obs.R[None, :, 0], n
    _, surf, n_out = closest_point(Q, obs.C[None], obs.R[None])
    if boxes.shape[0]:
        for _ in range(3):  # alternating projections between the body and the ellipsoid
            Q = body_points(P, Q - n_out * surf[..., None], boxes)
            _, surf, n_out = closest_point(Q, obs.C[None], obs.R[None])
        rel = obs.C[None, :, :] - Q
    return rel, surf, -n_out


def field_step(P, V, known, B, obs: Obstacles, group: AgentGroup, rnd_valid, fp: FieldParams,
               goal, p_start, extra_force=None, manip=None, run=None):
    """Advances all agents by one step dt. Returns (P, V, known, B, clearance_min (A,)).

    rnd_valid: (A, O, 3) random vectors of the valid obstacles. extra_force: (3,) constant force
    (joint-limit guidance). manip: (lambda, w_min) of Eqs. (13)-(14) or None.
    """
    A = P.shape[0]
    O = obs.n
    g = goal - P                                  # (A, 3)
    gn = np.sqrt(_dot(g, g))                      # (A,)
    vmax = group.v_max
    # ---- attractor, Eqs. (2)-(3)
    vg = (fp.k_attr / fp.k_damp) * g
    vgn = (fp.k_attr / fp.k_damp) * gn
    nu = np.minimum(1.0, vmax / np.maximum(vgn, 1e-12))
    Fg = fp.k_damp * (nu[:, None] * vg - V)
    kg = np.ones(A)
    F = np.zeros((A, 3))
    clear_min = np.full(A, np.inf)
    if O:
        rel, surf, n = obstacle_geometry(P, obs, fp.body_boxes)   # d_oc (A, O, 3), inward normal
        clear = surf - group.r_c                  # (A, O) gap to the control sphere
        np.maximum(clear, CLEARANCE_FLOOR, out=clear)
        clear_min = clear.min(axis=1)
        vrel = V[:, None, :] - obs.W[None, :, :]  # robot relative to obstacle
        # skip rule: obstacle behind (w.r.t. the goal) and moving away
        skip = (_dot(n, g[:, None, :]) < -0.01 * gn[:, None]) & (_dot(rel, vrel) < -0.01)
        active = (clear < fp.r_d) & ~skip
        gated = gn < fp.approach_dist
        start_gated = np.zeros(A, dtype=bool)
        if fp.start_gate:
            ps = P - p_start
            start_gated = (_dot(V, V) < (0.5 * vmax) ** 2) & (_dot(ps, ps) < 0.04)
        if gated.any() or start_gated.any():
            if fp.gate_moving:
                active &= ~(gated | start_gated)[:, None]
            else:  # moving obstacles keep their fields near the goal (gate 'approaching': if they close in)
                off = np.broadcast_to(np.all(obs.W == 0.0, axis=1)[None, :], active.shape)
                if fp.gate_time < math.inf:
                    closing = -_dot(rel, obs.W[None, :, :]) / np.maximum(np.sqrt(_dot(rel, rel)), 1e-12)
                    off = off | (closing * fp.gate_time <= clear)
                active &= ~((gated[:, None] & off) | start_gated[:, None])
        if active.any():
            new = active & ~known
            if run is not None:
                new &= run[:, None]
            if new.any():
                ent = H.entry_field_vectors(group.kinds, g, rel, n, H.neighbour_vectors(obs.C), rnd_valid,
                                            single_obstacle=O < 2)
                B = np.where(new[..., None], ent, B)
                known = known | new
            # ---- currents
            vrn = np.sqrt(_dot(vrel, vrel))
            vh = vrel / np.maximum(vrn, 1e-12)[..., None]
            c = None
            if group.any_fixed:
                c = _cross(n, B)
            if group.any_pl:
                t = g[:, None, :] - n * _dot(n, g[:, None, :])[..., None]
                c_pl = _unit_fb(t, n)
                c = c_pl if group.only == "pl" else np.where(group.pl[:, None, None], c_pl, c)
            if group.any_vel:
                t = vh - n * _dot(n, vh)[..., None]
                c_v = _unit_fb(t, n)
                c = c_v if group.only == "vel" else np.where(group.vel[:, None, None], c_v, c)
            # ---- circular-field force, Eqs. (4)-(5)
            act = active * (vrn > 0.0)
            if fp.force_law == "code":
                cv = _dot(c, vh)
                w = act * group.kc_c / (clear * clear)
                Fc = c - cv[..., None] * vh
            else:
                d = n * surf[..., None]             # to the closest surface point
                w = act * group.kc_c / clear
                Fc = c * _dot(vh, d)[..., None] - d * _dot(vh, c)[..., None]
            F += np.einsum("ao,aoi->ai", w, Fc)
            # ---- goal scaling, Eqs. (6)-(8), closest active obstacle only
            ca = np.where(active, clear, np.inf)
            j = np.argmin(ca, axis=1)
            ar = np.arange(A)
            dm = ca[ar, j]
            has = np.isfinite(dm)
            dm = np.where(has, dm, 1.0)
            if fp.closeness == "code":
                dm = np.sqrt(dm)
            kcl = 1.0 - np.exp(-dm / fp.r_d)
            cos = _dot(g, n[ar, j]) / np.maximum(gn, 1e-12)
            koc = (1.0 - cos) ** 2
            vn2 = _dot(V, V)
            ahead = _dot(V, Fg) if fp.goal_switch == "paper" else _dot(V, g)
            off = (ahead <= 0.0) & (vn2 <= (fp.v_min_factor * vmax) ** 2) & (gn > fp.goal_vicinity)
            kg = np.where(has, np.where(off, 0.0, kcl * koc), 1.0)
    # ---- self-collision repulsion, Eq. (10)
    if fp.sc_radii.size:
        u = P[:, None, :] - fp.sc_centers[None]
        du = np.sqrt(_dot(u, u))
        dd = np.maximum(du - fp.sc_radii[None] - group.r_c, CLEARANCE_FLOOR)
        mag = np.where(dd < fp.r_d, fp.k_repel * (1.0 / dd - 1.0 / fp.r_d) / (dd * dd), 0.0)
        F += np.einsum("as,asi->ai", mag / np.maximum(du, 1e-12), u)
    F += kg[:, None] * Fg
    if extra_force is not None:
        F += extra_force
    if manip is not None and manip[0] != 0.0:
        lam, wv = manip
        s = np.where(F @ wv > 0.0, -1.0, 1.0)
        F += (lam * s)[:, None] * wv
    return (*_integrate(P, V, F / fp.mass, fp.dt, group.v_max, fp.a_max), known, B, clear_min)


def _unit_fb(t, n):
    tn = np.sqrt(_dot(t, t))
    small = tn < 1e-10
    out = t / np.where(small, 1.0, tn)[..., None]
    if small.any():
        out = np.where(small[..., None], any_perpendicular(n), out)
    return out


def _integrate(P, V, a, dt, vmax, a_max):
    """Eqs. (19)-(22) (velocity bound applied to the updated velocity)."""
    an = np.sqrt(_dot(a, a))
    a = a * np.minimum(1.0, a_max / np.maximum(an, 1e-12))[:, None]
    Pn = P + dt * V + (0.5 * dt * dt) * a
    Vn = V + dt * a
    vn = np.sqrt(_dot(Vn, Vn))
    Vn *= np.minimum(1.0, vmax / np.maximum(vn, 1e-12))[:, None]
    return Pn, Vn


def apf_step(P, V, obs: Obstacles, group: AgentGroup, fp: FieldParams, goal):
    """Khatib's APF baseline: attractor (2)-(3) plus the repulsion (10) of every obstacle in its shell."""
    g = goal - P
    gn = np.sqrt(_dot(g, g))
    vg = (fp.k_attr / fp.k_damp) * g
    nu = np.minimum(1.0, group.v_max / np.maximum((fp.k_attr / fp.k_damp) * gn, 1e-12))
    F = fp.k_damp * (nu[:, None] * vg - V)
    clear_min = np.full(P.shape[0], np.inf)
    if obs.n:
        _, surf, n = obstacle_geometry(P, obs, fp.body_boxes)
        u = -n
        clear = np.maximum(surf - group.r_c, CLEARANCE_FLOOR)
        clear_min = clear.min(axis=1)
        mag = np.where(clear < fp.r_d, fp.k_repel * (1.0 / clear - 1.0 / fp.r_d) / (clear * clear), 0.0)
        F = F + np.einsum("ao,aoi->ai", mag, u)
    Pn, Vn = _integrate(P, V, F / fp.mass, fp.dt, group.v_max, fp.a_max)
    return Pn, Vn, clear_min


@dataclass
class Rollout:
    P: np.ndarray            # (A, 3) final positions
    V: np.ndarray            # (A, 3) final velocities
    paths: np.ndarray        # (K+1, A, 3), rows past an agent's length repeat its last point
    lengths: np.ndarray      # (A,) number of steps taken by each agent
    clear_min: np.ndarray    # (A,) smallest clearance along the rollout (capped at r_d)
    known: np.ndarray        # (A, O)
    B: np.ndarray            # (A, O, 3)
    reached: np.ndarray      # (A,) within the goal distance at the end
    collided: np.ndarray     # (A,)
    steps: int               # steps of the longest agent


def rollout(P0, V0, known0, B0, obs: Obstacles, group: AgentGroup, rnd_valid, fp: FieldParams, goal, p_start,
            max_steps: int, goal_dist: float, extra_force=None, manip=None, buffer=None) -> Rollout:
    """Rolls every agent out from its initial state with constant-velocity obstacle prediction until it
    is within ``goal_dist`` of the goal, touches an obstacle (clearance at the floor) or takes
    ``max_steps`` steps; finished agents are frozen, the loop stops when all are finished."""
    if use_kernel(fp):
        return _rollout_kernel(P0, V0, known0, B0, obs, group, rnd_valid, fp, goal, p_start, max_steps, goal_dist,
                               extra_force, manip)
    A = P0.shape[0]
    P, V, known, B = P0.copy(), V0.copy(), known0.copy(), B0.copy()
    if buffer is None or buffer.shape[0] < max_steps + 1 or buffer.shape[1] != A:
        buffer = np.empty((max_steps + 1, A, 3))
    paths = buffer
    paths[0] = P
    done = np.sqrt(_dot(goal - P, goal - P)) < goal_dist
    lengths = np.zeros(A, dtype=int)
    cmin = np.full(A, fp.r_d)
    collided = np.zeros(A, dtype=bool)
    C0, W = obs.C, obs.W
    moving = bool(np.any(W != 0.0))
    step_obs = Obstacles(C0, obs.R, W, obs.spheres)
    k = 0
    while k < max_steps and not done.all():
        if moving:
            step_obs.C = C0 + (k * fp.dt) * W
        run = ~done
        Pn, Vn, known, B, cl = field_step(P, V, known, B, step_obs, group, rnd_valid, fp, goal, p_start,
                                          extra_force, manip, run)
        np.copyto(Pn, P, where=done[:, None])
        np.copyto(Vn, V, where=done[:, None])
        P, V = Pn, Vn
        k += 1
        paths[k] = P
        lengths += run
        np.minimum(cmin, np.where(run, cl, np.inf), out=cmin)
        hit = run & (cl <= 2.0 * CLEARANCE_FLOOR)
        collided |= hit
        gd = goal - P
        done = done | hit | (_dot(gd, gd) < goal_dist * goal_dist)
    gd = goal - P
    reached = np.sqrt(_dot(gd, gd)) < goal_dist * (1.0 + 1e-9)
    return Rollout(P, V, paths[: k + 1], lengths, cmin, known, B, reached, collided, k)


def use_kernel(fp: FieldParams) -> bool:
    """Whether the rollouts run compiled (planning/kernel.py) or in this module's numpy step, its
    test oracle (the rule: :func:`pmaf_drake.backend.choose`)."""
    return choose(fp.backend, "planner backend") == "numba"


_ZERO3 = np.zeros(3)


def _rollout_kernel(P0, V0, known0, B0, obs, group, rnd_valid, fp, goal, p_start, max_steps, goal_dist,
                    extra_force, manip):
    from pmaf_drake.planning.kernel import pack_params, rollout_kernel, rollout_kernel_parallel

    A = P0.shape[0]
    kernel = rollout_kernel_parallel if (A > 1 and fp.parallel) else rollout_kernel
    P = np.array(P0, dtype=float)
    V = np.array(V0, dtype=float)
    known = np.array(known0, dtype=np.bool_)
    B = np.array(B0, dtype=float)
    paths = np.empty((max_steps + 1, A, 3))
    lengths = np.zeros(A, dtype=np.int64)
    cmin = np.empty(A)
    collided = np.zeros(A, dtype=np.bool_)
    sphere = np.all(np.abs(obs.R - obs.R[:, :1]) <= 1e-12 * obs.R[:, :1], axis=1) if obs.n else np.zeros(0, bool)
    sc = np.concatenate([fp.sc_centers, fp.sc_radii[:, None]], axis=1) if fp.sc_radii.size else np.zeros((0, 4))
    lam, w = (0.0, _ZERO3) if manip is None else (float(manip[0]), np.asarray(manip[1], float))
    extra = _ZERO3 if extra_force is None else np.asarray(extra_force, float)
    fpar, ipar, vec = pack_params(fp, goal, p_start, extra, lam, w, max_steps, goal_dist)
    k = kernel(P, V, known, B, np.ascontiguousarray(obs.C, float), np.ascontiguousarray(obs.R, float),
               np.ascontiguousarray(obs.W, float), sphere, group.kinds.astype(np.int64), group.k_circ,
               group.v_max, group.radius, np.ascontiguousarray(rnd_valid, float), sc,
               np.ascontiguousarray(fp.body_boxes, float).reshape(-1, 6), fpar, ipar, vec,
               paths, lengths, cmin, collided)
    gd = np.linalg.norm(goal - P, axis=1)
    reached = gd < goal_dist * (1.0 + 1e-9)
    return Rollout(P, V, paths[: k + 1], lengths, cmin, known, B, reached, collided, k)
