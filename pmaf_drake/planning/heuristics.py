"""Artificial-current heuristics of paper §IV-G, Eqs. (23)-(34), vectorised over (agents, obstacles).

Two kinds (the authors' code, docs/authors-code.md, "Heuristics"):
* per-step heuristics recompute the current c from the state at every step:
  (a) velocity (Eq. 23) and (b) path length (Eq. 24);
* fixed heuristics compute a magnetic-field vector b once, when the agent first enters the obstacle's
  detection shell, and use c = n x b afterwards, so c is always tangent to the obstacle surface:
  (c) goal vector (Eqs. 25-27), (d) obstacle distance (Eqs. 28-30), (e) path length - obstacle
  (Eqs. 31-33), (f) random (Eq. 34).

``n`` is the unit vector from the control point toward the closest surface point (the inward surface
normal); for spheres it is d_oc / |d_oc| as in the paper; for ellipsoids using the surface normal keeps
the current tangent to the surface, which the paper requires ("perpendicular to the obstacle surface
normal"). b is stored as a unit vector, so |c| = |n x b| = sin(angle(n, b)) as in the paper's
normalisation by |d_oc| |b| (Eqs. 27, 30, 33, 34).
"""
from __future__ import annotations

import numpy as np

from pmaf_drake.planning.fields import any_perpendicular, dot, unit

GOAL_VECTOR, PATH_LENGTH, OBSTACLE_DISTANCE, PATH_LENGTH_OBSTACLE, VELOCITY, RANDOM = range(6)
KIND_BY_NAME = {"goal_vector": GOAL_VECTOR, "path_length": PATH_LENGTH, "obstacle_distance": OBSTACLE_DISTANCE,
                "path_length_obstacle": PATH_LENGTH_OBSTACLE, "velocity": VELOCITY, "random": RANDOM}
NAME_BY_KIND = {v: k for k, v in KIND_BY_NAME.items()}
# Paper labels of §IV-G (a)-(f).
PAPER_LABEL = {VELOCITY: "(a) velocity", PATH_LENGTH: "(b) path length", GOAL_VECTOR: "(c) goal vector",
               OBSTACLE_DISTANCE: "(d) obstacle distance", PATH_LENGTH_OBSTACLE: "(e) path length-obstacle",
               RANDOM: "(f) random"}
FIXED_KINDS = (GOAL_VECTOR, OBSTACLE_DISTANCE, PATH_LENGTH_OBSTACLE, RANDOM)
PER_STEP_KINDS = (PATH_LENGTH, VELOCITY)


def neighbour_vectors(centers):
    """d_oo (O, 3): from each obstacle centre to the centre of its closest other obstacle (0 if alone)."""
    c = np.asarray(centers, dtype=float).reshape(-1, 3)
    n = c.shape[0]
    if n < 2:
        return np.zeros_like(c)
    diff = c[None, :, :] - c[:, None, :]
    dist = np.einsum("ijk,ijk->ij", diff, diff)
    np.fill_diagonal(dist, np.inf)
    j = np.argmin(dist, axis=1)
    return diff[np.arange(n), j]


def path_length_current(g, n):
    """Eq. (24), normalised: c_pl = unit(d_g - n (n . d_g)). g (A, 3) or broadcastable to n."""
    g = np.broadcast_to(g, n.shape)
    return unit(g - n * dot(n, g)[..., None], fallback=any_perpendicular(n))


def velocity_current(v_rel, n):
    """Eq. (23), normalised: c_vel = unit(v_rel - n (n . v_rel)), v_rel = robot minus obstacle velocity."""
    v_rel = np.broadcast_to(v_rel, n.shape)
    return unit(v_rel - n * dot(n, v_rel)[..., None], fallback=any_perpendicular(n))


def fixed_current(n, b):
    """Eqs. (27), (30), (33), (34): c = n x b (b unit, so |c| = sin angle(n, b))."""
    return np.cross(n, b)


def goal_vector_b(g, d_oc, n):
    """Eqs. (25)-(26): c0 = g_hat (g_hat . d_oc) - d_oc, b = c0 x n (n ~ d_oc / |d_oc|)."""
    gh = unit(np.broadcast_to(g, d_oc.shape))
    c0 = gh * dot(gh, d_oc)[..., None] - d_oc
    return np.cross(c0, n)


def obstacle_distance_c0(d_oo, n):
    """Eq. (28) with its typo corrected (the printed '- d_oc' gives c0 || d_oc and b = 0):
    c0 = n (n . d_oo) - d_oo, i.e. minus the part of d_oo perpendicular to n: away from the neighbour."""
    d_oo = np.broadcast_to(d_oo, n.shape)
    return n * dot(n, d_oo)[..., None] - d_oo


def entry_field_vectors(kinds, g, d_oc, n, d_oo, rnd, single_obstacle):
    """Unit b (A, O, 3) for every (agent, obstacle), by each agent's heuristic, at shell entry.

    kinds (A,), g (A, 3) goal vector, d_oc (A, O, 3) vector to the obstacle centre, n (A, O, 3) unit inward
    normal, d_oo (O, 3), rnd (A, O, 3) the agent's random unit vectors, single_obstacle: fewer than two
    obstacles are known, in which case (d) and the c_od part of (e) use the random current (paper §IV-G d, e).
    Per-step heuristics get b = (0, 0, 1) (unused).
    """
    kinds = np.asarray(kinds)
    A, O = n.shape[:2]
    g3 = np.broadcast_to(np.asarray(g, dtype=float)[:, None, :], n.shape)
    b = np.zeros((A, O, 3))
    b[..., 2] = 1.0
    present = set(int(k) for k in np.unique(kinds))
    if GOAL_VECTOR in present:
        b = np.where((kinds == GOAL_VECTOR)[:, None, None], goal_vector_b(g3, d_oc, n), b)
    if present & {OBSTACLE_DISTANCE, PATH_LENGTH_OBSTACLE}:
        if single_obstacle:
            b_od = np.array(rnd, dtype=float)
        else:
            b_od = np.cross(obstacle_distance_c0(d_oo[None], n), n)
            degenerate = np.sqrt(dot(b_od, b_od)) < 1e-9
            b_od = np.where(degenerate[..., None], rnd, b_od)
        if OBSTACLE_DISTANCE in present:
            b = np.where((kinds == OBSTACLE_DISTANCE)[:, None, None], b_od, b)
        if PATH_LENGTH_OBSTACLE in present:
            c_od = unit(np.cross(n, b_od))  # Eq. (30) at entry
            s = path_length_current(g3, n) + c_od  # Eq. (31) with both parts unit (see paper map)
            b = np.where((kinds == PATH_LENGTH_OBSTACLE)[:, None, None], np.cross(s, n), b)
    if RANDOM in present:
        b = np.where((kinds == RANDOM)[:, None, None], rnd, b)
    return unit(b, fallback=any_perpendicular(n))


def random_vectors(rng: np.random.Generator, n_agents: int, n_obstacles: int) -> np.ndarray:
    """b_ran of Eq. (34): one random unit vector per (agent, obstacle), uniform on the sphere."""
    v = rng.normal(size=(n_agents, n_obstacles, 3))
    return unit(v, fallback=np.array([0.0, 0.0, 1.0]))
