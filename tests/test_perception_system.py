"""Perception systems in isolation (fixed inputs), config validation, metrics."""
from __future__ import annotations

import logging
import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from pmaf_drake.errors import ScenarioError, SensorError
from pmaf_drake.interfaces import pack_obstacles, unpack_obstacles
from pmaf_drake.perception.config import PerceptionConfig
from pmaf_drake.perception.metrics import perception_metrics, perception_metrics_from_logs
from pmaf_drake.scenario import ObstacleConfig
from pmaf_drake.systems.perception import (GroundTruthNoise, ObstacleEstimator,
                                           add_obstacle_estimation)

CENTERS = [[-0.2, -0.35, 0.9], [0.25, 0.3, 0.45], [0.6, 0.0, 0.7]]
RADII = [[0.2] * 3, [0.1] * 3, [0.1, 0.15, 0.1]]


@pytest.fixture(scope="module")
def frame():
    """One rendered frame; obstacle 2 carries marker 17, which no scenario obstacle owns."""
    from pmaf_drake.sim.camera_scene import build_camera_scene

    cfg = PerceptionConfig(source="camera")
    diagram, parts = build_camera_scene(cfg, CENTERS, RADII, marker_ids=[0, 1, 17],
                                        with_estimator=False)
    context = diagram.CreateDefaultContext()
    cam = parts["camera"]
    image = cam.GetOutputPort("color_image").Eval(cam.GetMyContextFromRoot(context))
    return cfg, parts, image


def test_estimator_with_fixed_image(frame, caplog):
    cfg, parts, image = frame
    obstacles = [ObstacleConfig(center=c, radii=r) for c, r in zip(CENTERS, RADII)]
    est = ObstacleEstimator(obstacles, cfg, parts["info"], parts["X_WC"])
    ctx = est.CreateDefaultContext()
    est.GetInputPort("color_image").FixValue(ctx, image)
    # Before the first update nothing is known.
    _, _, _, valid = unpack_obstacles(est.GetOutputPort("obstacles").Eval(ctx))
    assert not valid.any()
    assert np.all(np.isinf(est.GetOutputPort("age").Eval(ctx)))
    sim = Simulator(est, ctx)
    with caplog.at_level(logging.WARNING, logger="pmaf_drake.systems.perception"):
        sim.AdvanceTo(0.5)  # 16 updates at 30 Hz on the same image
    warnings = [r for r in caplog.records if "marker id 17" in r.getMessage()]
    assert len(warnings) == 1  # unknown id: warned once, ignored
    c, r, v, valid = unpack_obstacles(est.GetOutputPort("obstacles").Eval(ctx))
    assert valid.tolist() == [True, True, False]
    np.testing.assert_allclose(r, RADII)  # radii from the scenario
    err = np.linalg.norm(c[:2] - np.array(CENTERS[:2]), axis=1)
    assert np.all(err < 0.005), err
    assert np.all(np.linalg.norm(v[:2], axis=1) < 0.02)  # a still image → (nearly) zero velocity
    age = est.GetOutputPort("age").Eval(ctx)
    assert age[0] < 1.0 / 30 + 1e-9 and math.isinf(age[2])
    assert est.GetOutputPort("detected").Eval(ctx).tolist() == [1.0, 1.0, 0.0]
    std = est.GetOutputPort("position_std").Eval(ctx)
    assert 0 < std[0] < 0.01 and math.isinf(std[2])
    assert est.GetOutputPort("velocity_std").Eval(ctx)[0] < 0.1
    # The filter state lives in the context: a fresh context knows nothing.
    fresh = est.CreateDefaultContext()
    assert not unpack_obstacles(est.GetOutputPort("obstacles").Eval(fresh))[3].any()


def test_estimator_rejects_wrong_image_size(frame):
    from pydrake.systems.sensors import ImageRgba8U

    cfg, parts, _ = frame
    obstacles = [ObstacleConfig(center=c, radii=r) for c, r in zip(CENTERS, RADII)]
    est = ObstacleEstimator(obstacles, cfg, parts["info"], parts["X_WC"])
    ctx = est.CreateDefaultContext()
    est.GetInputPort("color_image").FixValue(ctx, ImageRgba8U(320, 240))
    with pytest.raises(SensorError, match="320x240"):
        Simulator(est, ctx).AdvanceTo(0.01)


def _fixed_truth_diagram(cfg, true_list):
    builder = DiagramBuilder()
    src = builder.AddSystem(ConstantVectorSource(true_list))
    noise = builder.AddSystem(GroundTruthNoise([ObstacleConfig(center=[0, 0, 0], radii=[0.1] * 3)] * 2, cfg))
    builder.Connect(src.get_output_port(), noise.GetInputPort("obstacles"))
    return builder.Build(), noise


def test_ground_truth_noise_statistics_and_determinism():
    cfg = PerceptionConfig(source="noisy_ground_truth", noise_std=0.01, dropout=0.3, seed=4)
    true_list = pack_obstacles([[0.1, 0.2, 0.8], [0.5, 0.0, 0.3]], [[0.1] * 3] * 2, np.zeros((2, 3)),
                               [1.0, 0.0])  # obstacle 1 not yet appeared
    runs = []
    for _ in range(2):
        d, noise = _fixed_truth_diagram(cfg, true_list)
        ctx = d.CreateDefaultContext()
        sim = Simulator(d, ctx)
        det = []
        nctx = noise.GetMyContextFromRoot(ctx)
        for k in range(1, 301):
            sim.AdvanceTo(k / 30.0)
            det.append(noise.GetOutputPort("detected").Eval(nctx).copy())
        runs.append((unpack_obstacles(noise.GetOutputPort("obstacles").Eval(nctx)), np.array(det)))
    (c, _, _, valid), det = runs[0]
    np.testing.assert_array_equal(runs[1][0][0], c)  # same seed → same result
    assert valid.tolist() == [True, False]
    rate = det[:, 0].mean()
    assert 0.6 < rate < 0.8  # dropout 0.3
    assert det[:, 1].sum() == 0
    # Filtered estimate of a still obstacle: well inside the noise of one sample (17 mm in 3-D).
    assert np.linalg.norm(c[0] - [0.1, 0.2, 0.8]) < 0.01
    cfg2 = PerceptionConfig(source="noisy_ground_truth", noise_std=0.01, dropout=0.3, seed=5)
    d, noise = _fixed_truth_diagram(cfg2, true_list)
    ctx = d.CreateDefaultContext()
    Simulator(d, ctx).AdvanceTo(1.0)
    c2 = unpack_obstacles(noise.GetOutputPort("obstacles").Eval(noise.GetMyContextFromRoot(ctx)))[0]
    assert not np.allclose(c2[0], c[0])


def test_ground_truth_noise_rejects_nan():
    cfg = PerceptionConfig(source="noisy_ground_truth")
    bad = pack_obstacles([[np.nan, 0, 0], [0, 0, 0]], [[0.1] * 3] * 2, np.zeros((2, 3)))
    d, _ = _fixed_truth_diagram(cfg, bad)
    with pytest.raises(SensorError, match="NaN"):
        Simulator(d, d.CreateDefaultContext()).AdvanceTo(0.01)


def test_add_obstacle_estimation_wiring():
    from pydrake.geometry import SceneGraph

    obstacles = [ObstacleConfig(center=[0.2, 0, 0.5], radii=[0.1] * 3)]
    for source in ("ground_truth", "noisy_ground_truth", "camera"):
        builder = DiagramBuilder()
        sg = builder.AddSystem(SceneGraph())
        truth = builder.AddSystem(ConstantVectorSource(pack_obstacles([[0.2, 0, 0.5]], [[0.1] * 3], [[0, 0, 0]])))
        port, parts = add_obstacle_estimation(builder, obstacles, PerceptionConfig(source=source),
                                              truth.get_output_port(), scene_graph=sg)
        assert port.size() == 10
        if source == "ground_truth":
            assert not parts
        else:
            assert "estimator" in parts
        if source == "camera":
            assert sg.HasRenderer("pmaf_vtk")


@pytest.mark.parametrize("field, value, match", [
    ("source", "lidar", "unknown source"),
    ("rate_hz", 0.0, "> 0"),
    ("rate_hz", float("nan"), "finite"),
    ("marker_dictionary", "DICT_9X9", "unknown ArUco dictionary"),
    ("camera_position", [1.0, 2.0], "3 finite"),
    ("camera_target", [2.3, 0.0, 3.0], "straight up or down"),
    ("dropout", 1.0, r"\[0, 1\)"),
    ("corner_refinement", "magic", "unknown method"),
    ("image_width", 10, "integer in"),
    ("marker_facing", [0.0, 0.0, 0.0], "zero vector"),
    ("stale_after_s", -1.0, "> 0"),
    ("reinit_after_rejections", -1, "integer >= 0"),
    ("reinit_after_rejections", 2.5, "integer >= 0"),
])
def test_config_validation(field, value, match):
    PerceptionConfig().validate("perception")
    cfg = PerceptionConfig(**{field: value})
    with pytest.raises(ScenarioError, match=match) as e:
        cfg.validate("perception")
    assert e.value.field == f"perception.{field}"


def test_config_loads_with_yaml_load_typed():
    from pydrake.common.yaml import yaml_load_typed

    cfg = yaml_load_typed(schema=PerceptionConfig, data="source: camera\nrate_hz: 15.0\n"
                          "camera_position: [2.0, 0.1, 0.7]\nmarker_facing: [1, 0, 0]\n")
    assert cfg.source == "camera" and cfg.rate_hz == 15.0 and cfg.marker_facing == [1.0, 0.0, 0.0]
    cfg.validate("perception")


def test_metrics_hand_worked():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    tp = np.zeros((4, 1, 3))
    ep = np.zeros((4, 1, 3))
    ep[:, 0, 0] = [0.001, 0.002, 0.003, 0.010]  # 1, 2, 3, 10 mm
    tv = np.zeros((4, 1, 3))
    ev = np.zeros((4, 1, 3))
    ev[:, 0, 2] = [0.5, 0.5, 0.01, 0.03]  # settled (t >= first seen + 1 s) from t = 1
    seen = np.array([[True], [True], [False], [True]])
    est_valid = np.ones((4, 1), bool)
    m = perception_metrics(tp, tv, ep, ev, seen, t, None, est_valid, settle_s=1.0)
    assert m["position_error_mm"]["median"] == pytest.approx(2.5)
    assert m["position_error_mm"]["p95"] == pytest.approx(np.percentile([1, 2, 3, 10], 95))
    assert m["velocity_error_mps"]["median"] == pytest.approx(0.03)
    assert m["detection_rate"] == pytest.approx(0.75)
    # From logs (flat obstacle lists), the same numbers.
    true_rows = np.array([pack_obstacles(tp[k], [[0.1] * 3], tv[k]) for k in range(4)])
    est_rows = np.array([pack_obstacles(ep[k], [[0.1] * 3], ev[k]) for k in range(4)])
    logs = {"obstacles_true": (t, true_rows), "obstacles_estimated": (t, est_rows),
            "perception_detected": (t, seen.astype(float))}
    assert perception_metrics_from_logs(None, logs) == m
    assert m["never_seen"] == []


def test_metrics_name_the_obstacles_never_seen():
    # three obstacles: 0 seen once, 1 never seen while present, 2 never present (not yet appeared)
    T, t = 3, np.arange(3.0)
    z = np.zeros((T, 3, 3))
    seen = np.array([[False, False, False], [True, False, False], [False, False, False]])
    present = np.array([[True, True, False]] * T)
    m = perception_metrics(z, z, z, z, seen, t, present, None)
    assert m["never_seen"] == [1]
    assert m["detection_rate"] == pytest.approx(1 / 6)


def test_meshcat_frustum_and_estimate_drawing():
    from pydrake.geometry import Meshcat

    from pmaf_drake.systems.camera import (camera_info, camera_pose, draw_camera_frustum,
                                              frustum_corners, intrinsics)
    from pmaf_drake.systems.perception import EstimatedObstacleVisualizer

    cfg = PerceptionConfig(source="camera")
    X_WC, info = camera_pose(cfg), camera_info(cfg)
    K = intrinsics(cfg)
    np.testing.assert_allclose(np.asarray(info.intrinsic_matrix()), K)
    # 69° horizontal field of view: the image's left/right edge rays are ±34.5° off the axis.
    c = frustum_corners(X_WC, K, cfg.image_width, cfg.image_height, 1.0)
    axis = X_WC.rotation().matrix()[:, 2]
    left = (c[0] + c[3]) / 2 - X_WC.translation()
    right = (c[1] + c[2]) / 2 - X_WC.translation()
    ang = np.degrees(np.arccos(left @ right / np.linalg.norm(left) / np.linalg.norm(right)))
    assert ang == pytest.approx(69.0, abs=0.2)
    assert (c.mean(axis=0) - X_WC.translation()) @ axis == pytest.approx(1.0)
    meshcat = Meshcat()
    draw_camera_frustum(meshcat, X_WC, info)
    assert meshcat.HasPath("/perception/camera")
    builder = DiagramBuilder()
    src = builder.AddSystem(ConstantVectorSource(pack_obstacles([[0.2, 0, 0.5], [0, 0, 0]], [[0.1] * 3] * 2,
                                                                np.zeros((2, 3)), [1.0, 0.0])))
    vis = builder.AddSystem(EstimatedObstacleVisualizer(meshcat, [[0.1] * 3] * 2))
    builder.Connect(src.get_output_port(), vis.get_input_port(0))
    d = builder.Build()
    Simulator(d).AdvanceTo(0.1)
    assert meshcat.HasPath("/perception/estimated/0") and meshcat.HasPath("/perception/estimated/1")


@pytest.mark.parametrize("discrete_camera", [True])
def test_estimator_in_the_loop_tracks_moving_obstacle(discrete_camera):  # with the ZOH
    """SceneGraph + moving marked obstacle + camera + estimator, simulated for 1 s."""
    from pmaf_drake.sim.camera_scene import build_camera_scene

    cfg = PerceptionConfig(source="camera")
    v = np.array([[-0.05, 0.0, 0.08]])
    diagram, parts = build_camera_scene(cfg, [[0.4, 0.1, 0.4]], [[0.12] * 3], v,
                                        discrete_camera=discrete_camera)
    ctx = diagram.CreateDefaultContext()
    Simulator(diagram, ctx).AdvanceTo(1.0)
    est = parts["estimator"]
    ectx = est.GetMyContextFromRoot(ctx)
    c, _, vel, valid = unpack_obstacles(est.GetOutputPort("obstacles").Eval(ectx))
    true_c, true_v, _ = parts["source"].true_state(1.0)
    assert valid[0]
    assert np.linalg.norm(c[0] - true_c[0]) < 0.006
    assert np.linalg.norm(vel[0] - true_v[0]) < 0.03


def test_with_project_obstacle_source():
    """The project's ObstacleSource carrying our plates, our camera and estimator (no plant)."""
    from pydrake.geometry import SceneGraph

    from pmaf_drake.systems.camera import add_camera
    from pmaf_drake.systems.marker_geometry import obstacle_marker_geometry
    from pmaf_drake.systems.obstacles import ObstacleSource

    cfg = PerceptionConfig(source="camera")
    obstacles = [ObstacleConfig(center=[-0.2, 0.0, 0.9], radii=[0.2] * 3, velocity=[0.0, 0.0, 0.04]),
                 ObstacleConfig(center=[0.3, 0.25, 0.5], radii=[0.1] * 3, velocity=[-0.05, 0, 0.05],
                                marker_id=7),
                 ObstacleConfig(center=[0.3, -0.3, 0.5], radii=[0.1] * 3, start_time=5.0)]
    builder = DiagramBuilder()
    sg = builder.AddSystem(SceneGraph())
    src = builder.AddSystem(ObstacleSource(obstacles, sg, marker_geometry=obstacle_marker_geometry(obstacles, cfg)))
    builder.Connect(src.GetOutputPort("geometry_pose"), sg.get_source_pose_port(src.source_id))
    camera, info, X_WC = add_camera(builder, sg, cfg)
    est = builder.AddSystem(ObstacleEstimator(obstacles, cfg, info, X_WC))
    builder.Connect(camera.GetOutputPort("color_image"), est.GetInputPort("color_image"))
    d = builder.Build()
    ctx = d.CreateDefaultContext()
    Simulator(d, ctx).AdvanceTo(1.0)
    ectx = est.GetMyContextFromRoot(ctx)
    c, _, v, valid = unpack_obstacles(est.GetOutputPort("obstacles").Eval(ectx))
    tc, _, tv, tvalid = unpack_obstacles(src.GetOutputPort("obstacles").Eval(src.GetMyContextFromRoot(ctx)))
    assert valid.tolist() == [True, True, False] and tvalid.tolist() == [True, True, False]
    assert np.all(np.linalg.norm(c[:2] - tc[:2], axis=1) < 0.006)
    assert np.all(np.linalg.norm(v[:2] - tv[:2], axis=1) < 0.03)


@pytest.mark.parametrize("discrete_camera, delay_frames", [(False, 0), (True, 0), (True, 1), (True, 2)])
def test_estimate_between_frames_is_of_the_current_time(discrete_camera, delay_frames):
    """Latency compensation in the loop: queried between two camera frames, with a plain or a
    discrete camera and with images that arrive one or two frames late, the estimate of a
    constant-velocity obstacle is its true position at the query time, not at the capture time."""
    from pmaf_drake.sim.camera_scene import build_camera_scene

    cfg = PerceptionConfig(source="camera")
    v = np.array([[-0.2, 0.0, 0.15]])
    diagram, parts = build_camera_scene(cfg, [[0.5, 0.1, 0.35]], [[0.12] * 3], v,
                                        discrete_camera=discrete_camera, image_delay_frames=delay_frames)
    ctx = diagram.CreateDefaultContext()
    t_query = 1.0 + 0.6 / cfg.rate_hz  # 20 ms after the frame at t = 1.0
    Simulator(diagram, ctx).AdvanceTo(t_query)
    est = parts["estimator"]
    c, _, _, valid = unpack_obstacles(est.GetOutputPort("obstacles").Eval(est.GetMyContextFromRoot(ctx)))
    t_capture = 1.0 - delay_frames / cfg.rate_hz
    now = parts["source"].true_state(t_query)[0][0]
    then = parts["source"].true_state(t_capture)[0][0]
    assert valid[0]
    assert np.linalg.norm(c[0] - now) < 0.004, np.linalg.norm(c[0] - now)
    assert np.linalg.norm(c[0] - now) < 0.6 * np.linalg.norm(now - then)


def test_static_scenes_hidden_markers_are_named_and_the_scenes_cameras_see_them_all():
    """dual_arm_static_2's spheres overlap in pairs on the camera's line of sight: with the default
    camera (16 cm markers, 640 x 480) the plates of some of them are cut by their neighbours and
    never decode, and the run says so (``never_seen``; the planner and the guard did not know of
    them). The static scenes' own camera settings (8 cm markers at 1280 x 960; static 1's camera
    behind the robots and above) see every marker (docs/perception.md, "Static scenes")."""
    from pmaf_drake.runner import run
    from pmaf_drake.scenario import load_scenario

    default_camera = ("camera_position: [2.3, 0.0, 0.65], camera_target: [0.2, 0.0, 0.55], marker_size: 0.16, "
                      "image_width: 640, image_height: 480")
    text = "{perception: {source: camera, %s}, duration: 0.3}"
    m = run(load_scenario(name="dual_arm_static_2", text=text % default_camera), mode="kinematic", plots=False)
    hidden = m.metrics["perception"]["never_seen"]
    assert hidden                                                   # some are never seen ...
    t, est = m.logs["obstacles_estimated"]
    valid = est.reshape(len(t), -1, 10)[:, :, 9] > 0.5
    assert not valid[:, hidden].any() and valid[-1].sum() == 4 - len(hidden)   # ... and never known
    for name in ("dual_arm_static_2", "dual_arm_static_1"):
        m = run(load_scenario(name=name, text="{perception: {source: camera}, duration: 0.3}"), mode="kinematic",
                plots=False)
        assert m.metrics["perception"]["never_seen"] == [], name
