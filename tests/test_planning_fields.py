"""Force laws of paper §IV (Eqs. 2-22) against hand-worked cases and independent computations."""
import numpy as np
import pytest

from pmaf_drake.planning import fields as F
from pmaf_drake.planning.heuristics import velocity_current


def test_attractor_far_goal_is_velocity_limited():
    # goal 1 m ahead: v_g = (4/4) * 1 = 1 m/s > v_max = 0.2, nu = 0.2 -> F = -4 (v - 0.2 e_x)
    Fg = F.attractor_force(np.zeros(3), np.array([0.05, 0.0, 0.0]), np.array([1.0, 0, 0]), 4.0, 4.0, 0.2)
    np.testing.assert_allclose(Fg, [-4.0 * (0.05 - 0.2), 0.0, 0.0])


def test_attractor_near_goal_is_linear():
    # 0.1 m away, k_a = 2, k_d = 4: v_g = 0.05 < v_max, nu = 1 -> F = -4 (0 - 0.05) = 0.2
    Fg = F.attractor_force(np.zeros(3), np.zeros(3), np.array([0.0, 0.1, 0]), 2.0, 4.0, 0.2)
    np.testing.assert_allclose(Fg, [0.0, 0.2, 0.0])


@pytest.mark.parametrize("law", ["paper", "code"])
def test_circular_field_keeps_speed_and_never_pushes_toward_obstacle(law):
    rng = np.random.default_rng(0)
    for _ in range(200):
        n = F.unit(rng.normal(size=3))                     # toward the obstacle
        v = rng.normal(size=3)
        if v @ n < 0:
            v = -v                                         # approaching
        c = velocity_current(v, n)                         # tangent current, c . v >= 0
        dist = rng.uniform(0.06, 0.4)
        d = n * dist
        if law == "paper":
            f = F.cf_force_paper(c, v, d, 0.05, 0.015)
        else:
            f = F.cf_force_code(c, v, dist - 0.05, 0.015)
        assert abs(f @ v) < 1e-12 * max(1.0, np.linalg.norm(f))   # perpendicular: speed unchanged
        assert f @ n <= 1e-12                                      # never toward the obstacle


def test_circular_field_hand_worked_head_on():
    # moving +x straight at an obstacle 0.2 m ahead (surface), current +z; code law: k/d^2 * c
    f = F.cf_force_code(np.array([0, 0, 1.0]), np.array([0.2, 0, 0]), 0.15, 0.015)
    np.testing.assert_allclose(f, [0, 0, 0.015 / 0.15 ** 2])
    # paper law: k/(|d| - r) * v_hat x (c x d) = k/0.15 * (c (v.d) - d (v.c)) = k/0.15 * 0.2 * c
    f = F.cf_force_paper(np.array([0, 0, 1.0]), np.array([0.2, 0, 0]), np.array([0.2, 0, 0]), 0.05, 0.015)
    np.testing.assert_allclose(f, [0, 0, 0.015 / 0.15 * 0.2])


def test_goal_scaling_factors_hand_worked():
    assert F.closeness_factor(0.35, 0.35, "paper") == pytest.approx(1 - np.exp(-1))
    assert F.closeness_factor(0.09, 0.35, "code") == pytest.approx(1 - np.exp(-0.3 / 0.35))
    g = np.array([1.0, 0, 0])
    assert F.occlusion_factor(g, np.array([1.0, 0, 0])) == pytest.approx(0.0)   # obstacle straight ahead
    assert F.occlusion_factor(g, np.array([-1.0, 0, 0])) == pytest.approx(4.0)  # straight behind
    assert F.occlusion_factor(g, np.array([0, 2.0, 0])) == pytest.approx(1.0)   # beside
    # Eq. (8): slow, decelerating, far from the goal -> 0
    k = F.goal_scaling(np.array([0.05, 0, 0]), np.array([-1.0, 0, 0]), g, 0.1, np.array([0, 1.0, 0]), 0.35,
                       0.18, 0.15)
    assert k == 0.0
    k = F.goal_scaling(np.array([0.05, 0, 0]), np.array([1.0, 0, 0]), g, 0.1, np.array([0, 1.0, 0]), 0.35,
                       0.18, 0.15)
    assert k == pytest.approx((1 - np.exp(-0.1 / 0.35)) * 1.0)


def test_repulsion_pushes_away_with_khatib_magnitude():
    p = np.array([0.0, 0.0, 0.0])
    c = np.array([0.3, 0.0, 0.0])
    f = F.repulsive_force(p, c, 0.1, 0.08, 0.35)
    np.testing.assert_allclose(f, [-0.08 * (1 / 0.1 - 1 / 0.35) / 0.01, 0, 0])
    assert np.all(F.repulsive_force(p, c, 0.4, 0.08, 0.35) == 0.0)   # outside the shell


def test_bounded_step_respects_limits():
    p, v = np.zeros(3), np.array([0.19, 0, 0])
    pn, vn = F.bounded_step(p, v, np.array([100.0, 0, 0]), 0.01, 0.2, 13.0)
    assert np.linalg.norm(vn) == pytest.approx(0.2)
    np.testing.assert_allclose(pn, [0.19 * 0.01 + 0.5 * 13.0 * 1e-4, 0, 0])


def test_manipulability_force_uses_min_singular_direction():
    rng = np.random.default_rng(4)
    J = rng.normal(size=(3, 14))
    J[2] = 0.01 * J[2] + 0.001 * J[0]           # nearly singular in roughly the z direction
    w_eig, V = np.linalg.eigh(J @ J.T)          # independent: eigen-decomposition of J J^T
    sigma_ref, w_ref = np.sqrt(w_eig[0]), V[:, 0]
    sigma, w = F.manipulability_direction(J)
    assert sigma == pytest.approx(sigma_ref, rel=1e-9)
    assert abs(abs(w @ w_ref) - 1.0) < 1e-9
    eps = 2 * sigma
    assert F.manipulability_gain(sigma, 3.0, eps) == pytest.approx(1.5)
    Fn = w_ref * 2.0
    f = F.manipulability_force(J, Fn, 3.0, eps)
    assert f @ Fn < 0                            # opposes the nominal force along w_min
    assert np.linalg.norm(f) == pytest.approx(1.5)
    assert np.all(F.manipulability_force(J, Fn, 3.0, sigma / 2) == 0.0)


def test_joint_limit_guidance_dead_zone_and_direction():
    np.testing.assert_allclose(F.dead_zone([-0.8, -0.2, 0.1, 0.7], 0.5), [-0.3, 0.0, 0.0, 0.2])
    q_min, q_max = -np.ones(14), np.ones(14)
    J = np.zeros((3, 14))
    J[0, 3] = 2.0
    q = np.zeros(14)
    assert np.all(F.joint_limit_force(J, q, q_min, q_max, 1.0, 0.5) == 0.0)   # all joints central
    q[3] = 0.9                                   # 90 % of the half range: dz(0.9, 0.5) = 0.4 -> k = 0.8
    f = F.joint_limit_force(J, q, q_min, q_max, 1.0, 0.5)
    np.testing.assert_allclose(f, [-0.8, 0, 0])  # J (q_c - q) = 2 * (-0.9) along x, normalised
