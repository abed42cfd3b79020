"""The metric definitions on hand-worked cases."""
import numpy as np

from pmaf_drake import metrics as M
from pmaf_drake.scenario import load_scenario


def test_every_key_exists_and_is_null_until_computed():
    m = M.empty_metrics(load_scenario(), "full")
    assert set(M.METRIC_KEYS) <= set(m)
    assert m["scenario"] == "dual_arm_static_1" and m["planner"] == "cfp"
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
