"""The default scene, dual_arm_pick_and_place (docs/pick-and-place.md): the late obstacle is picked
up by the camera as soon as it appears, and the whole task ends landed, released and clear."""
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from pmaf_drake.scenario import DEFAULT_SCENARIO, load_scenario

NAME = "dual_arm_pick_and_place"


def test_it_is_the_default_and_uses_all_four_systems():
    s = load_scenario()
    assert DEFAULT_SCENARIO == NAME and s.name == NAME
    assert s.perception.source == "camera" and s.landing is not None
    static, late = s.obstacles
    assert not any(static.velocity) and static.start_time == 0.0
    assert any(late.velocity) and late.start_time > 0.0
    tilt = np.hypot(*s.landing.surface_rpy_deg[:2])
    assert 10.0 <= tilt <= 15.0


def test_late_obstacle_detected_within_0p2_s_of_appearing():
    """The scene's obstacle source, marker plates, camera and estimator (no robot): the obstacle
    brought in at start_time is unknown before it and tracked within 0.2 s after."""
    from pydrake.geometry import SceneGraph

    from pmaf_drake.interfaces import unpack_obstacles
    from pmaf_drake.systems.camera import add_camera
    from pmaf_drake.systems.marker_geometry import obstacle_marker_geometry
    from pmaf_drake.systems.obstacles import ObstacleSource
    from pmaf_drake.systems.perception import ObstacleEstimator

    s = load_scenario(name=NAME)
    cfg = s.perception
    builder = DiagramBuilder()
    sg = builder.AddSystem(SceneGraph())
    src = builder.AddSystem(ObstacleSource(s.obstacles, sg,
                                           marker_geometry=obstacle_marker_geometry(s.obstacles, cfg)))
    builder.Connect(src.GetOutputPort("geometry_pose"), sg.get_source_pose_port(src.source_id))
    camera, info, X_WC = add_camera(builder, sg, cfg)
    est = builder.AddSystem(ObstacleEstimator(s.obstacles, cfg, info, X_WC))
    builder.Connect(camera.GetOutputPort("color_image"), est.GetInputPort("color_image"))
    d = builder.Build()
    ctx = d.CreateDefaultContext()
    sim = Simulator(d, ctx)
    ectx = est.GetMyContextFromRoot(ctx)
    t_appear = s.obstacles[1].start_time
    sim.AdvanceTo(t_appear - 1e-3)
    _, _, _, valid = unpack_obstacles(est.GetOutputPort("obstacles").Eval(ectx))
    assert valid[0] and not valid[1]           # the static one is known, the late one not yet
    t_first = None
    for t in np.arange(t_appear, t_appear + 0.3, 0.01):
        sim.AdvanceTo(t)
        c, _, _, valid = unpack_obstacles(est.GetOutputPort("obstacles").Eval(ectx))
        if valid[1]:
            t_first = t
            break
    assert t_first is not None and t_first - t_appear <= 0.2
    true_c = src.obstacles_at(t_first).reshape(-1, 10)[1, :3]
    assert np.linalg.norm(c[1] - true_c) < 0.01


@pytest.mark.slow
def test_the_whole_task_end_to_end(tmp_path):
    """Full mode, camera only: landed and released on the tilted surface within 1°, the cup upright
    on the tray, nothing touching an obstacle, no contact in the carry by the momentum observer
    (at most 5 N), both obstacles estimated to a 5 mm median."""
    from pmaf_drake.runner import run

    m = run(load_scenario(name=NAME), output_dir=tmp_path, plots=False).metrics
    landing = m["landing"]
    assert m["landed"] and landing["released"] and landing["tray_on_surface"]
    assert landing["final_tilt_error_deg"] <= 1.0
    assert landing["cup_upright"] and landing["cup_on_tray"]
    assert m["collision"] is False and m["min_clearance_m"] > 0.0
    contact = m["unexpected_contact"]
    assert not contact["detected"] and contact["max_carry_force_n"] <= 5.0
    per = m["perception"]
    assert per["never_seen"] == []
    for i, median in enumerate(per["position_error_mm_by_obstacle"]):
        assert median <= 5.0, f"obstacle {i}: median position error {median} mm"
