"""Several cameras (perception/fusion.py, ObstacleEstimator with a camera list): the fusion against
sequential Kalman updates, the viewing-angle scale, and a constructed scene in which an obstacle is
seen by one camera only and then by two."""
import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from pmaf_drake.errors import ScenarioError
from pmaf_drake.perception.config import CameraConfig, PerceptionConfig
from pmaf_drake.perception.fusion import fuse_measurements, view_angle_scale
from pmaf_drake.scenario import ObstacleConfig


def _kalman_update(x, P, z, R):
    S = P + R
    K = P @ np.linalg.inv(S)
    return x + K @ (z - x), (np.eye(3) - K) @ P


def test_fusion_equals_sequential_kalman_updates_and_one_camera_passes_through():
    rng = np.random.default_rng(3)
    A = rng.standard_normal((3, 3))
    B = rng.standard_normal((3, 3))
    RA = A @ A.T + 0.1 * np.eye(3)
    RB = B @ B.T + 0.1 * np.eye(3)
    zA, zB = rng.standard_normal(3), rng.standard_normal(3)
    seen = np.array([[True, True], [False, True]])             # obstacle 0: camera A only; 1: both
    centers = np.array([[zA, zA], [np.zeros(3), zB]])
    covs = np.array([[RA, RA], [np.eye(3), RB]])
    any_seen, z, R = fuse_measurements(seen, centers, covs)
    assert any_seen.tolist() == [True, True]
    np.testing.assert_allclose(z[0], zA)
    np.testing.assert_allclose(R[0], RA)
    # A prior, then A's and B's measurement one after the other == one update with the fused pair.
    x0, P0 = rng.standard_normal(3), 2.0 * np.eye(3)
    x_seq, P_seq = _kalman_update(*_kalman_update(x0, P0, zA, RA), zB, RB)
    x_fused, P_fused = _kalman_update(x0, P0, z[1], R[1])
    np.testing.assert_allclose(x_fused, x_seq, atol=1e-10)
    np.testing.assert_allclose(P_fused, P_seq, atol=1e-10)
    none_seen, _, _ = fuse_measurements(np.zeros((2, 1), bool), np.zeros((2, 1, 3)), np.tile(np.eye(3), (2, 1, 1, 1)))
    assert not none_seen[0]


def test_view_angle_scale():
    assert view_angle_scale([0, 0, 2], [0, 0, 0], [0, 0, 1]) == pytest.approx(1.0)
    assert view_angle_scale([2, 0, 2], [0, 0, 0], [0, 0, 1]) == pytest.approx(2.0)      # 45°: 1/cos²
    assert view_angle_scale([1, 0, 0], [0, 0, 0], [0, 0, 1]) == pytest.approx(1 / math.cos(math.radians(75)) ** 2)


def test_cameras_config_and_its_errors():
    p = PerceptionConfig(source="camera", cameras=[CameraConfig(camera_position=[1.0, 2.0, 1.0], rate_hz=15.0),
                                                   CameraConfig()])
    p.validate()
    c0, c1 = p.camera_configs()
    assert c0.camera_position == [1.0, 2.0, 1.0] and c0.rate_hz == 15.0 and c0.cameras == []
    assert c1.camera_position == CameraConfig().camera_position
    assert PerceptionConfig().camera_configs()[0] == PerceptionConfig()
    bad = PerceptionConfig(cameras=[CameraConfig(), CameraConfig(image_width=3)])
    with pytest.raises(ScenarioError, match=r"perception\.cameras\[1\]\.image_width"):
        bad.validate()


def _two_camera_run(cameras, t_samples):
    from pydrake.geometry import SceneGraph

    from pmaf_drake.interfaces import unpack_obstacles
    from pmaf_drake.systems.marker_geometry import obstacle_marker_geometry
    from pmaf_drake.systems.obstacles import ObstacleSource
    from pmaf_drake.systems.perception import add_obstacle_estimation

    cfg = PerceptionConfig(source="camera", cameras=cameras)
    # obstacle 0 in front of both cameras; obstacle 1 enters camera A's narrow view from the side
    obstacles = [ObstacleConfig(center=[0.3, 0.0, 0.45], radii=[0.1] * 3),
                 ObstacleConfig(center=[0.3, 0.95, 0.85], radii=[0.1] * 3, velocity=[0.0, -0.4, 0.0])]
    builder = DiagramBuilder()
    sg = builder.AddSystem(SceneGraph())
    src = builder.AddSystem(ObstacleSource(obstacles, sg, marker_geometry=obstacle_marker_geometry(obstacles, cfg)))
    builder.Connect(src.GetOutputPort("geometry_pose"), sg.get_source_pose_port(src.source_id))
    port, parts = add_obstacle_estimation(builder, obstacles, cfg, src.GetOutputPort("obstacles"), scene_graph=sg)
    est = parts["estimator"]
    d = builder.Build()
    ctx = d.CreateDefaultContext()
    sim = Simulator(d, ctx)
    ectx = est.GetMyContextFromRoot(ctx)
    rows = []
    for t in t_samples:
        sim.AdvanceTo(t)
        c, _, _, valid = unpack_obstacles(est.GetOutputPort("obstacles").Eval(ectx))
        true_c = src.obstacles_at(t).reshape(-1, 10)[:, :3]
        rows.append((valid.copy(), np.linalg.norm(c - true_c, axis=1),
                     est.GetOutputPort("position_std").Eval(ectx).copy(),
                     est.GetOutputPort("detected").Eval(ectx).copy()))
    return est, rows


CAM_A = CameraConfig(camera_position=[2.3, 0.0, 0.65], camera_target=[0.3, 0.0, 0.65], fov_x_deg=30.0)
CAM_B = CameraConfig(camera_position=[2.2, 0.9, 0.8], camera_target=[0.3, 0.5, 0.65])


def test_an_obstacle_seen_by_one_camera_then_by_two():
    """Camera A's narrow view (30°) sees obstacle 0 only; camera B from the side also sees obstacle 1,
    which moves into A's view after about 1.3 s. With A alone obstacle 1 is unknown at first; with
    both it is tracked from the start (by B alone), and once A sees it too its uncertainty drops."""
    t = [0.2, 0.6, 1.0, 1.9, 2.2]
    est_a, rows_a = _two_camera_run([CAM_A], t)
    assert est_a.num_cameras == 1
    assert rows_a[0][0].tolist() == [True, False]            # A alone: obstacle 1 not yet in view
    est_ab, rows_ab = _two_camera_run([CAM_A, CAM_B], t)
    assert est_ab.num_cameras == 2
    assert rows_ab[0][0].all()                               # B sees obstacle 1 from the start
    valid, err, std, det = rows_ab[1]
    assert valid.all() and err.max() < 0.01                  # (its velocity learnt by t = 0.6)
    std_one = rows_ab[2][2][1]                               # t = 1.0: obstacle 1 seen by B only
    valid, err, std, det = rows_ab[-1]                       # t = 2.2: seen by both
    assert valid.all() and det.all() and err.max() < 0.01
    assert rows_a[-1][3][1] == 1.0                           # A alone sees it by then
    assert std[1] < std_one
    # obstacle 0, in both views throughout: two cameras know it better than A alone
    assert rows_ab[-1][2][0] < rows_a[-1][2][0]
