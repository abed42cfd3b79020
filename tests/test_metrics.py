"""The metric definitions on hand-worked cases."""
import numpy as np

from pmaf_drake import metrics as M
from pmaf_drake.scenario import load_scenario


def test_every_key_exists_and_is_null_until_computed():
    m = M.empty_metrics(load_scenario(), "full")
    assert set(M.METRIC_KEYS) <= set(m)
    assert m["scenario"] == "dual_arm_pick_and_place" and m["planner"] == "cfp"
    assert all(m[k] is None for k in ("success", "collision", "path_length_m", "landed"))
    assert all(v is None for v in m["timing"].values())


def test_path_length_of_a_right_angle():
    assert M.path_length(np.array([[0, 0, 0], [3, 0, 0], [3, 4, 0]])) == 7.0
    assert M.path_length(np.zeros((1, 3))) == 0.0


def test_switches_ignore_the_first_choice_and_no_choice():
    assert M.count_switches([-1, -1, 0, 0, 3, 3, 0]) == 2
    assert M.count_switches([2, 2, 2]) == 0


def test_first_reached_time():
    assert M.first_reached_time([0.0, 0.1, 0.2, 0.3], [0, 0, 1, 1]) == 0.2
    assert M.first_reached_time([0.0, 0.1], [0, 0]) is None


def test_control_point_clearance_against_spheres_and_an_ellipsoid():
    p = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    centers = np.array([[[1.0, 0, 0]], [[1.0, 0, 0]]])
    radii = np.full((2, 1, 3), 0.2)
    valid = np.ones((2, 1), bool)
    # closest approach 0.5 - 0.2 - 0.05
    assert abs(M.control_point_clearance(p, centers, radii, valid) - 0.25) < 1e-12
    # an ellipsoid with semi-axis 0.4 along x: surface at x = 0.6
    radii_e = np.tile(np.array([0.4, 0.1, 0.1]), (2, 1, 1))
    assert abs(M.control_point_clearance(p, centers, radii_e, valid) - (0.1 - 0.05)) < 1e-9
    # an invalid (absent) obstacle does not count
    assert M.control_point_clearance(p, centers, radii, np.zeros((2, 1), bool)) is None


def test_tilt_of_a_rotation_about_x():
    a = np.radians(30.0)
    R = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    np.testing.assert_allclose(M.tilt_deg(np.stack([np.eye(3), R])), [0.0, 30.0], atol=1e-9)


def _rz(deg):
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


def test_yaw_deviation_about_world_z_wraps_and_ignores_tilt():
    tilt = np.array([[1, 0, 0], [0, np.cos(0.08), -np.sin(0.08)], [0, np.sin(0.08), np.cos(0.08)]])
    Rs = np.stack([_rz(170.0), _rz(-175.0), _rz(150.0), _rz(180.0) @ tilt])
    np.testing.assert_allclose(M.yaw_deviation_deg(Rs), [0.0, 15.0, -20.0, 10.0], atol=1e-9)


def test_joint_limits_and_workspace():
    lo, hi = np.zeros(2), np.ones(2)
    assert not M.joint_limit_violation(np.array([[0.5, 0.5]]), lo, hi)
    assert M.joint_limit_violation(np.array([[0.5, 1.01]]), lo, hi)
    limits = [1.0, -1.0, 0.3, -0.3, 1.1, 0.2]   # [x_max, x_min, y_max, y_min, z_max, z_min]
    assert M.workspace_violation(np.array([[0.0, 0.0, 0.5]]), limits) == 0.0
    assert abs(M.workspace_violation(np.array([[0.0, 0.45, 0.5], [0, 0, 0.1]]), limits) - 0.15) < 1e-12


def test_timing_stats():
    s = M.stats_us([1e-3, 2e-3, 3e-3])
    assert s["median"] == 2000.0 and s["n"] == 3
    assert M.stats_us([]) is None


def test_plan_lag_of_a_delayed_straight_line():
    # the plan moves along x at 0.2 m/s (100 Hz samples); the robot follows the same line 0.15 s
    # later (1 kHz samples): 0.2 t behind while it has not started, then 30 mm behind
    v, delay = 0.2, 0.15
    t_plan = np.arange(0, 201) * 0.01
    p_plan = np.c_[v * t_plan, np.zeros((201, 2))]
    t_rob = np.arange(0, 2001) * 0.001
    p_rob = np.c_[v * np.maximum(t_rob - delay, 0.0), np.zeros((2001, 2))]
    lag = M.plan_lag(t_plan, p_plan, t_rob, p_rob)
    e = 1e3 * v * np.minimum(t_plan, delay)
    assert np.isclose(lag["max"], 30.0) and np.isclose(lag["mean"], e.mean())
    # only up to t_end (the goal reached): the first 0.1 s lag 0.2 t, i.e. 0..20 mm
    early = M.plan_lag(t_plan, p_plan, t_rob, p_rob, t_end=0.1)
    assert np.isclose(early["max"], 20.0) and np.isclose(early["mean"], 10.0)
    # the plan's velocity columns are ignored; the robot sample taken is the last one not after t
    p6 = np.c_[p_plan, np.ones((201, 3))]
    assert M.plan_lag(t_plan, p6, t_rob, p_rob) == lag
    coarse = M.plan_lag(t_plan[:3], p_plan[:3], np.array([0.0, 0.015]), np.array([[0.0, 0, 0], [1.0, 0, 0]]))
    assert np.isclose(coarse["max"], 1e3 * (1.0 - 0.004))   # at t = 0.02 the robot sample of 0.015
    assert M.plan_lag(t_plan, p_plan, t_rob, p_rob, t_end=-1.0) is None
