"""Current heuristics (paper Eqs. 23-34): tangency, entry-time fixing, directions."""
import numpy as np
import pytest

from pmaf_drake.planning import heuristics as H
from pmaf_drake.planning.agents import AgentGroup, FieldParams, Obstacles, field_step
from pmaf_drake.planning.ellipsoid import closest_point

KINDS = [H.GOAL_VECTOR, H.PATH_LENGTH, H.OBSTACLE_DISTANCE, H.PATH_LENGTH_OBSTACLE, H.VELOCITY, H.RANDOM]


def _fp(**kw):
    base = dict(k_attr=4.0, k_damp=4.0, k_repel=0.08, r_d=0.35, a_max=13.0, mass=1.0, dt=0.01, approach_dist=0.25,
                start_gate=False, v_min_factor=0.9, goal_vicinity=0.15, force_law="code", closeness="code",
                goal_switch="paper", sc_centers=np.zeros((0, 3)), sc_radii=np.zeros(0), backend="numpy")
    base.update(kw)
    return FieldParams(**base)


def _group(kinds, n_obs, seed=0):
    rnd = H.random_vectors(np.random.default_rng(seed), len(kinds), n_obs)
    A = len(kinds)
    return AgentGroup(np.array(kinds), np.full(A, 0.015), np.full(A, 0.2), np.full(A, 0.05), rnd)


def _currents(group, P, V, known, B, obs, goal):
    """The current each agent uses on each obstacle after one step (recomputed from the stored b)."""
    Pn, Vn, known, B, _ = field_step(P, V, known, B, obs, group, group.rnd, _fp(), goal, P[0] - 10.0)
    rel = obs.C[None] - P[:, None]
    _, _, n_out = closest_point(P[:, None], obs.C[None], obs.R[None])
    n = -n_out
    g = goal - P
    c = np.empty_like(B)
    for a, k in enumerate(group.kinds):
        if k == H.PATH_LENGTH:
            c[a] = H.path_length_current(g[a][None], n[a])
        elif k == H.VELOCITY:
            c[a] = H.velocity_current((V[a][None] - obs.W), n[a])
        else:
            c[a] = H.fixed_current(n[a], B[a])
    return c, n, known, B


@pytest.mark.parametrize("radii", [(0.1, 0.1, 0.1), (0.2, 0.08, 0.12)])
def test_every_heuristic_current_is_tangent_to_the_surface(radii):
    rng = np.random.default_rng(5)
    C = np.array([[0.0, 0.0, 0.8], [0.0, 0.25, 0.8]])
    R = np.array([radii, (0.1, 0.1, 0.1)])
    obs = Obstacles(C, R, np.zeros((2, 3)), spheres=radii[0] == radii[1] == radii[2])
    group = _group(KINDS, 2)
    goal = np.array([0.6, 0.0, 0.8])
    for _ in range(10):
        p = C[0] + F_unit(rng.normal(size=3)) * 0.35
        P = np.tile(p, (6, 1))
        V = np.tile(0.1 * F_unit(C[0] - p), (6, 1))
        c, n, known, _ = _currents(group, P, V, np.zeros((6, 2), bool), np.tile([0, 0, 1.0], (6, 2, 1)), obs, goal)
        dots = np.einsum("aoi,aoi->ao", c, n)
        assert np.all(np.abs(dots) < 1e-9), dots


def F_unit(v):
    return v / np.linalg.norm(v)


def test_fixed_heuristics_keep_their_field_vector_after_entry():
    C = np.array([[0.0, 0.0, 0.8], [0.0, 0.3, 0.8]])
    obs = Obstacles(C, np.full((2, 3), 0.1), np.zeros((2, 3)), True)
    group = _group(KINDS, 2)
    goal = np.array([0.6, 0.0, 0.8])
    P = np.tile([-0.45, 0.02, 0.81], (6, 1))
    V = np.tile([0.2, 0.0, 0.0], (6, 1))
    known = np.zeros((6, 2), bool)
    B = np.tile([0, 0, 1.0], (6, 2, 1))
    P, V, known, B1, _ = field_step(P, V, known, B, obs, group, group.rnd, _fp(), goal, P[0] - 10.0)
    assert known[:, 0].all()
    for _ in range(30):
        P, V, known, B, _ = field_step(P, V, known, B1 if _ == 0 else B, obs, group, group.rnd, _fp(), goal,
                                       P[0] - 10.0)
    np.testing.assert_array_equal(B[:, 0], B1[:, 0])  # obstacle 0 was entered in the first step


def test_goal_vector_avoids_on_the_side_of_the_goal_line():
    # obstacle centre slightly below the start-goal line: avoid upward (+z)
    C = np.array([[0.0, 0.0, 0.75]])
    p = np.array([-0.3, 0.0, 0.8])
    goal = np.array([0.6, 0.0, 0.8])
    n = F_unit(C[0] - p)[None, None]
    b = H.entry_field_vectors([H.GOAL_VECTOR], (goal - p)[None], (C[0] - p)[None, None], n, np.zeros((1, 3)),
                              np.zeros((1, 1, 3)), True)
    c = H.fixed_current(n, b)[0, 0]
    assert c[2] > 0.9 * np.linalg.norm(c)


def test_obstacle_distance_current_points_away_from_the_neighbour():
    C = np.array([[0.0, 0.0, 0.8], [0.0, 0.0, 1.0]])     # neighbour above
    p = np.array([-0.3, 0.0, 0.8])
    n = F_unit(C[0] - p)[None, None]
    d_oo = H.neighbour_vectors(C)
    np.testing.assert_allclose(d_oo, [[0, 0, 0.2], [0, 0, -0.2]])
    b = H.entry_field_vectors([H.OBSTACLE_DISTANCE], (np.array([0.6, 0, 0.8]) - p)[None], (C[0] - p)[None, None],
                              n, d_oo[:1], np.zeros((1, 1, 3)), False)
    c = H.fixed_current(n, b)[0, 0]
    np.testing.assert_allclose(c, [0, 0, -1.0], atol=1e-12)


def test_random_vectors_are_reproducible_from_the_seed():
    a = H.random_vectors(np.random.default_rng(7), 5, 3)
    b = H.random_vectors(np.random.default_rng(7), 5, 3)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(np.linalg.norm(a, axis=-1), 1.0)
    assert not np.allclose(a, H.random_vectors(np.random.default_rng(8), 5, 3))
