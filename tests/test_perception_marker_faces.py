"""Markers on several faces (``perception.marker_faces: each_camera``, docs/perception.md, "Markers on
several faces"): one marker per camera on every obstacle, each facing its camera with its own id,
the measurer mapping every id back to its obstacle and its own offset to the centre; and the trap's
camera set (dual_arm_trap_cameras), under which all 21 spheres are seen."""
import dataclasses

import numpy as np
import pytest

from pmaf_drake.errors import ScenarioError
from pmaf_drake.perception.aruco import ObstacleMeasurer
from pmaf_drake.perception.config import CameraConfig, PerceptionConfig
from pmaf_drake.perception.markers import marker_placements, placements_of

F = 600.0
K = np.array([[F, 0.0, 320.0], [0.0, F, 240.0], [0.0, 0.0, 1.0]])


def _camera_pose(position, target):
    """Camera looking from ``position`` at ``target`` (OpenCV axes: z forward, y down), built here
    from the definition, not from pmaf_drake.systems.camera."""
    z = np.asarray(target, float) - position
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    X = np.eye(4)
    X[:3, :3] = np.column_stack([x, y, z])
    X[:3, 3] = position
    return X


def _project(X_WC, points_W):
    p_C = (points_W - X_WC[:3, 3]) @ X_WC[:3, :3]
    return (p_C[:, :2] / p_C[:, 2:3]) * F + [320.0, 240.0]


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


CAM_A = np.array([2.0, 0.0, 0.5])
CAM_B = np.array([2.0 * np.cos(np.radians(60)), 2.0 * np.sin(np.radians(60)), 0.5])   # 60° from A


def _config(*cameras, **kw):
    return PerceptionConfig(source="camera", marker_size=0.08, marker_faces="each_camera",
                            cameras=[CameraConfig(camera_position=list(c), camera_target=[0.0, 0.0, 0.5])
                                     for c in cameras], **kw)


def test_each_camera_gives_one_marker_per_camera_facing_it_with_its_own_id():
    centers = np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 1.0]])
    radii = np.full((2, 3), 0.1)
    cfg = _config(CAM_A, CAM_B)
    cfg.validate()
    pls = marker_placements(cfg, centers, radii)
    # face k of obstacle i: id i + 2 k (2 = one more than the largest first-face id)
    assert [[pl.marker_id for pl in placements_of(e)] for e in pls] == [[0, 2], [1, 3]]
    for i, entry in enumerate(pls):
        for pl, cam in zip(entry, (CAM_A, CAM_B)):
            np.testing.assert_allclose(pl.R_OM[:, 2], _unit(cam - centers[i]), atol=1e-12)
            # the plate touches the sphere: marker face 2 mm outside the surface along its normal
            assert np.linalg.norm(pl.p_OM) == pytest.approx(0.1 + 0.002)
    # explicit first-face ids: the stride is one more than the largest of them
    pls = marker_placements(cfg, centers, radii, marker_ids=[5, 9])
    assert [[pl.marker_id for pl in e] for e in pls] == [[5, 15], [9, 19]]
    # the default (first_camera) keeps one marker per obstacle, facing the first camera
    one = marker_placements(dataclasses.replace(cfg, marker_faces="first_camera"), centers, radii)
    assert [pl.marker_id for pl in one] == [0, 1]
    np.testing.assert_allclose(one[0].R_OM[:, 2], _unit(CAM_A - centers[0]), atol=1e-12)


def test_faces_too_close_or_inside_a_neighbour_are_left_out():
    # Two cameras 20° apart: 8 cm markers' plates (10.7 cm) on a 10 cm sphere would cut each other
    # below 2 atan(0.0533 / 0.1) = 56°, so the second face is left out (the first serves both).
    near = np.array([2.0 * np.cos(np.radians(20)), 2.0 * np.sin(np.radians(20)), 0.5])
    [entry] = marker_placements(_config(CAM_A, near), [[0.0, 0.0, 0.5]], [[0.1, 0.1, 0.1]])
    assert [pl.marker_id for pl in entry] == [0]
    # Two overlapping spheres on the x axis, cameras in front and behind: the front face of the
    # rear sphere lies inside the front sphere and is left out; so is the rear face of the front one.
    pls = marker_placements(_config([2.0, 0.0, 0.5], [-2.0, 0.0, 0.5]), [[0.0, 0.0, 0.5], [0.15, 0.0, 0.5]],
                            np.full((2, 3), 0.1))
    assert [[pl.marker_id for pl in e] for e in pls] == [[2], [1]]


def test_a_dictionary_too_small_for_all_faces_is_named():
    centers = np.column_stack([np.zeros(30), 0.3 * np.arange(30.0), np.full(30, 0.5)])
    with pytest.raises(ScenarioError, match="perception.marker_dictionary"):
        marker_placements(_config(CAM_A, CAM_B), centers, np.full((30, 3), 0.1))       # 60 ids > 50
    pls = marker_placements(_config(CAM_A, CAM_B, marker_dictionary="DICT_4X4_100"), centers, np.full((30, 3), 0.1))
    ids = [pl.marker_id for e in pls for pl in e]
    assert len(set(ids)) == len(ids) and [e[0].marker_id for e in pls] == list(range(30))
    assert max(ids) < 60 and 30 in ids        # obstacle 0's second face: 0 + 30


def test_every_id_maps_to_its_obstacle_and_offset_and_an_obstacles_markers_are_fused():
    """A constructed case: two spheres with a marker toward camera A and one toward camera B each,
    seen by camera A (B's markers at 60°). The corners are the exact projections, so each marker
    alone gives its obstacle's centre exactly, through its own offset."""
    centers = np.array([[0.0, 0.0, 0.5], [0.0, 0.3, 0.5]])
    pls = marker_placements(_config(CAM_A, CAM_B), centers, np.full((2, 3), 0.1))
    X_WC = _camera_pose(CAM_A, [0.0, 0.15, 0.5])
    measurer = ObstacleMeasurer(pls, X_WC, K, view_angle_weighting=True)
    corners = {pl.marker_id: _project(X_WC, centers[i] + pl.corners_O()) for i, e in enumerate(pls) for pl in e}
    assert sorted(corners) == [0, 1, 2, 3]
    for mid, (i, k) in {0: (0, 0), 2: (0, 1), 1: (1, 0), 3: (1, 1)}.items():
        assert measurer.obstacle_of(mid) == i
        assert measurer.placement_of(mid) is pls[i][k]
    assert measurer.obstacle_of(4) is None and measurer.placement_of(4) is None
    single = {}
    for mid in corners:                      # one marker at a time: the centre through its own offset
        m = measurer.measure_corners({mid: corners[mid]})
        i = measurer.obstacle_of(mid)
        assert m.seen.tolist() == [i == 0, i == 1]
        np.testing.assert_allclose(m.centers[i], centers[i], atol=1e-7)
        single[mid] = m.covariances[i]
    m = measurer.measure_corners({**corners, 7: corners[0]})          # all four, and an unknown id
    assert m.seen.all() and m.unknown_ids == [7]
    np.testing.assert_allclose(m.centers, centers, atol=1e-7)
    for i, (a, b) in enumerate(((0, 2), (1, 3))):
        # information form: R = (R_a⁻¹ + R_b⁻¹)⁻¹, computed here independently
        np.testing.assert_allclose(m.covariances[i], np.linalg.inv(np.linalg.inv(single[a]) + np.linalg.inv(single[b])),
                                   rtol=1e-9)
        # the oblique marker (60°) counts for less: its covariance is scaled by 1/cos²
        assert np.trace(single[b]) > np.trace(single[a])
    with pytest.raises(ValueError, match="marker id 2 is used by obstacles 0 and 1"):
        ObstacleMeasurer([pls[0], [pls[0][1]]], X_WC, K)


def test_marker_faces_is_validated():
    with pytest.raises(ScenarioError, match="perception.marker_faces"):
        PerceptionConfig(marker_faces="all").validate()


def test_the_trap_camera_set_sees_all_21_spheres():
    """dual_arm_trap_cameras at its start (kinematic station: arms, tray and cup in the images):
    every one of the 21 spheres is measured by at least one of the three cameras, and no one camera
    sees them all; the fused centre of each is within 5 mm of the truth (the issue's accuracy for
    the default scene's obstacles)."""
    from pmaf_drake.perception.fusion import fuse_measurements
    from pmaf_drake.scenario import load_scenario
    from pmaf_drake.station import build_station

    s = load_scenario(name="dual_arm_trap_cameras")
    assert s.perception.source == "camera" and len(s.perception.cameras) == 3 and len(s.obstacles) == 21
    station = build_station(s, kinematic=True)
    context = station.diagram.CreateDefaultContext()
    est = station.diagram.GetSubsystemByName("obstacle_estimator")
    ctx = est.GetMyContextFromRoot(context)
    ms = [est.measure_camera(ctx, k) for k in range(est.num_cameras)]
    seen = np.array([m.seen for m in ms])
    assert all(row.sum() < 21 for row in seen)
    assert seen.any(axis=0).all(), np.flatnonzero(~seen.any(axis=0))
    any_seen, z, _ = fuse_measurements(seen, np.array([np.where(m.seen[:, None], m.centers, 0.0) for m in ms]),
                                       np.array([m.covariances for m in ms]))
    err = np.linalg.norm(z - np.array([o.center for o in s.obstacles]), axis=1)
    assert err.max() < 0.005, err.round(4)
