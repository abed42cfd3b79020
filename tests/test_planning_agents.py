"""The fused agent step against the separate force laws; numba kernel vs numpy; APF vs CF; determinism."""

import numpy as np
import pytest
from paper_settings import paper_planner

from pmaf_drake.planning import fields as F
from pmaf_drake.planning import heuristics as H
from pmaf_drake.planning.agents import AgentGroup, FieldParams, Obstacles, apf_step, field_step, rollout
from pmaf_drake.planning.config import PlannerConfig
from pmaf_drake.planning.planner import initial_state, make_consts, planner_step


def _fp(**kw):
    base = dict(k_attr=4.0, k_damp=4.0, k_repel=0.08, r_d=0.35, a_max=13.0, mass=1.0, dt=0.01, approach_dist=0.25,
                start_gate=False, v_min_factor=0.9, goal_vicinity=0.15, force_law="code", closeness="code",
                goal_switch="paper", sc_centers=np.zeros((0, 3)), sc_radii=np.zeros(0), backend="numpy")
    base.update(kw)
    return FieldParams(**base)


def _group(kinds, n_obs, seed=0):
    A = len(kinds)
    return AgentGroup(np.array(kinds), np.full(A, 0.015), np.full(A, 0.2), np.full(A, 0.05),
                      H.random_vectors(np.random.default_rng(seed), A, n_obs))


@pytest.mark.parametrize("law,closeness", [("code", "code"), ("paper", "paper")])
def test_fused_step_equals_the_separate_equations(law, closeness):
    p = np.array([-0.3, 0.02, 0.83])
    v = np.array([0.15, 0.0, 0.02])
    goal = np.array([0.6, 0.0, 0.8])
    C = np.array([[0.0, 0.0, 0.8]])
    obs = Obstacles(C, np.full((1, 3), 0.1), np.zeros((1, 3)), True)
    fp = _fp(force_law=law, closeness=closeness)
    group = _group([H.PATH_LENGTH], 1)
    Pn, Vn, known, B, clear = field_step(p[None], v[None], np.zeros((1, 1), bool), np.zeros((1, 1, 3)), obs, group,
                                         group.rnd, fp, goal, p - 10.0)
    # independent composition of Eqs. (2)-(8), (19)-(22)
    d_oc = C[0] - p
    n = d_oc / np.linalg.norm(d_oc)
    surf = np.linalg.norm(d_oc) - 0.1
    gap = surf - 0.05
    c = H.path_length_current((goal - p)[None], n[None])[0]
    if law == "code":
        fcf = F.cf_force_code(c, v, gap, 0.015)
    else:
        fcf = F.cf_force_paper(c, v, n * surf, 0.05, 0.015)
    Fg = F.attractor_force(p, v, goal, 4.0, 4.0, 0.2)
    kg = F.goal_scaling(v, Fg, goal - p, gap, n, 0.35, 0.18, 0.15, closeness)
    pe, ve = F.bounded_step(p, v, kg * Fg + fcf, 0.01, 0.2, 13.0)
    np.testing.assert_allclose(Pn[0], pe, atol=1e-14)
    np.testing.assert_allclose(Vn[0], ve, atol=1e-14)
    assert clear[0] == pytest.approx(gap)


@pytest.mark.parametrize("ellipsoids", [False, True])
def test_numba_kernel_matches_numpy_rollout(ellipsoids):
    rng = np.random.default_rng(3)
    C = np.array([[-0.3, 0.0, 0.65], [0.1, 0.05, 0.8], [0.1, -0.2, 0.95]])
    R = np.array([[0.1, 0.1, 0.1], [0.12, 0.08, 0.1], [0.1, 0.1, 0.15]]) if ellipsoids else np.full((3, 3), 0.1)
    W = np.array([[0.0, 0.0, 0.02], [0.0, 0.0, 0.0], [-0.03, 0.0, 0.0]])
    obs = Obstacles(C, R, W, not ellipsoids)
    kinds = [H.GOAL_VECTOR, H.PATH_LENGTH, H.OBSTACLE_DISTANCE, H.PATH_LENGTH_OBSTACLE, H.VELOCITY, H.RANDOM]
    group = _group(kinds, 3)
    goal = np.array([0.5, 0.0, 0.7])
    p0 = np.array([-0.75, 0.006, 0.62])
    A = len(kinds)
    P = np.tile(p0, (A, 1)) + rng.normal(scale=1e-3, size=(A, 3))
    V = np.tile([0.05, 0, 0.0], (A, 1))
    args = (P, V, np.zeros((A, 3), bool), np.tile([0, 0, 1.0], (A, 3, 1)), obs, group, group.rnd)
    for law in ("code", "paper"):
        out = {}
        for be in ("numpy", "numba"):
            fp = _fp(backend=be, force_law=law, start_gate=True,
                     sc_centers=np.array([[0.0, 0.5, 0.5]]), sc_radii=np.array([0.2]))
            out[be] = rollout(*args, fp, goal, p0, 250, 0.1, extra_force=np.array([0.0, 0.02, 0.05]),
                              manip=(0.3, np.array([0.0, 0.6, 0.8])))
        a, b = out["numpy"], out["numba"]
        np.testing.assert_array_equal(a.lengths, b.lengths)
        np.testing.assert_allclose(a.paths, b.paths, atol=1e-9)
        np.testing.assert_allclose(a.clear_min, b.clear_min, atol=1e-9)
        np.testing.assert_array_equal(a.known, b.known)
        np.testing.assert_allclose(a.B, b.B, atol=1e-9)
        np.testing.assert_allclose(a.V, b.V, atol=1e-9)


def _single_sphere_run(kind, steps=3000):
    """Start, sphere centre and goal on one line: the potential field has a minimum in front of it."""
    cfg = paper_planner(kind=kind, k_circ=0.015, k_damp=4.0, workspace_limits=[2, -2, 2, -2, 2, -2])
    goal = np.array([0.6, 0.0, 0.7])
    consts = make_consts(cfg, goal, 1, seed=0)
    state = initial_state(consts, [-0.6, 0.0, 0.7])
    obs = (np.array([[0.0, 0.0, 0.7]]), np.full((1, 3), 0.15), np.zeros((1, 3)), np.array([True]))
    dmin = np.inf
    for _ in range(steps):
        state, out = planner_step(consts, state, obs)
        dmin = min(dmin, out.d_min)
        if out.reached:
            break
    return state, dmin


def test_potential_field_gets_stuck_where_circular_field_passes():
    apf, apf_d = _single_sphere_run("apf")
    cf, cf_d = _single_sphere_run("cf")
    assert not apf.reached
    assert np.linalg.norm(apf.v) < 1e-3 and apf.p[0] < -0.1          # stopped in front of the sphere
    assert cf.reached
    assert cf_d > 0.05                                                # control sphere never touched


def test_same_seed_same_path_and_seed_changes_random_agents():
    cfg = paper_planner(n_agents=7, max_pred_steps=120)
    obs = (np.array([[-0.2, 0.0, 0.65], [0.15, 0.0, 0.75]]), np.full((2, 3), 0.1), np.zeros((2, 3)),
           np.array([True, True]))

    def run(seed):
        consts = make_consts(cfg, [0.5, 0.0, 0.7], 2, seed=seed)
        s = initial_state(consts, [-0.6, 0.0063, 0.62])
        ps = []
        for _ in range(40):
            s, out = planner_step(consts, s, obs)
            ps.append(out.reference[:3])
        return np.array(ps), s, consts

    a, sa, ca = run(3)
    b, sb, _ = run(3)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(sa.costs, sb.costs)
    _, _, cc = run(4)
    assert not np.allclose(ca.group.rnd, cc.group.rnd)


def test_apf_step_repels_every_obstacle_in_its_shell():
    group = _group([H.GOAL_VECTOR], 2)
    obs = Obstacles(np.array([[0.2, 0.0, 0.0], [0.0, 0.2, 0.0]]), np.full((2, 3), 0.05), np.zeros((2, 3)), True)
    fp = _fp(k_attr=0.0)
    Pn, Vn, _ = apf_step(np.zeros((1, 3)), np.zeros((1, 3)), obs, group, fp, np.zeros(3))
    d = 0.2 - 0.05 - 0.05
    mag = 0.08 * (1 / d - 1 / 0.35) / d ** 2
    a = np.array([-mag, -mag, 0.0])
    a *= min(1.0, 13.0 / np.linalg.norm(a))
    np.testing.assert_allclose(Vn[0], a * 0.01, atol=1e-12)
