"""Marker textures, plate placement, and marker pose from a RENDERED image."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from pmaf_drake.perception import markers as M
from pmaf_drake.systems import marker_geometry as MG
from pmaf_drake.perception.aruco import (MarkerDetector, ObstacleMeasurer, marker_pose_ippe,
                                         marker_position_known_rotation)
from pmaf_drake.perception.config import PerceptionConfig


def test_texture_decodes_to_its_id_and_is_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("PMAF_DRAKE_CACHE", str(tmp_path))
    for mid in (0, 7, 49):
        path = M.marker_texture_path(mid)
        assert path.startswith(str(tmp_path))
        img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        # Quiet zone: 1 of 8 cells white on every side.
        q = img.shape[0] // 8
        assert img.shape[0] == img.shape[1] == 8 * q
        assert img[:q].min() == 255 and img[:, -q:].min() == 255
        # Decoded by a plain detector with OpenCV's defaults (independent of our detector settings).
        canvas = cv2.copyMakeBorder(img, 40, 40, 40, 40, cv2.BORDER_CONSTANT, value=255)
        det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))
        _, ids, _ = det.detectMarkers(canvas)
        assert ids is not None and list(np.ravel(ids)) == [mid]
    f = tmp_path / "markers" / "DICT_4X4_50_id7_q1.png"
    mtime = f.stat().st_mtime_ns
    assert M.marker_texture_path(7) == str(f)
    assert f.stat().st_mtime_ns == mtime  # cached, not rewritten


def test_bad_marker_id_and_dictionary():
    with pytest.raises(ValueError, match="outside dictionary"):
        M.marker_image(50, "DICT_4X4_50")
    with pytest.raises(ValueError, match="unknown ArUco dictionary"):
        M.get_dictionary("DICT_3X3_7")


def test_placement_on_sphere_and_ellipsoid():
    p = M.marker_placement(3, [0.2, 0.2, 0.2], 0.16, facing=[0, 0, 2.0], thickness=0.002, roll_deg=0)
    np.testing.assert_allclose(p.p_OM, [0, 0, 0.202], atol=1e-12)
    np.testing.assert_allclose(p.R_OM[:, 2], [0, 0, 1], atol=1e-12)
    # Ellipsoid: the touching point lies on the surface and the surface normal there is `facing`.
    r = np.array([0.3, 0.1, 0.2])
    n = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    p = M.marker_placement(1, r, 0.1, facing=n, thickness=0.0, roll_deg=35)
    assert np.sum((p.p_OM / r) ** 2) == pytest.approx(1.0, abs=1e-12)
    grad = p.p_OM / r**2
    np.testing.assert_allclose(grad / np.linalg.norm(grad), n, atol=1e-12)
    R = p.R_OM
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    # Corners: a square of side 0.1 in the plane normal to n.
    c = p.corners_O()
    np.testing.assert_allclose((c - p.p_OM) @ n, 0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(c[1] - c[0]), 0.1)
    np.testing.assert_allclose(p.R_OM @ p.p_MO + p.p_OM, 0, atol=1e-12)
    with pytest.raises(ValueError, match="facing"):
        M.marker_placement(1, r, 0.1, facing=[0, 0, 0])
    with pytest.raises(ValueError, match="radii"):
        M.marker_placement(1, [0.1, -1, 0.1], 0.1)


def test_geometry_instance_roles():
    from pydrake.geometry import Box

    [(X_OG, inst)] = MG.marker_geometry_instances(2, 5, [0.1, 0.1, 0.1], 0.16, facing=[1, 0, 0])
    assert inst.pose().IsExactlyEqualTo(X_OG)
    assert isinstance(inst.shape(), Box)
    assert inst.perception_properties().GetProperty("phong", "diffuse_map").endswith("_id5_q1.png")
    assert inst.illustration_properties().GetProperty("phong", "diffuse_map").endswith("_id5_q1.png")
    assert inst.proximity_properties() is None
    side = M.plate_side(0.16)
    assert inst.shape().width() == pytest.approx(side) and side == pytest.approx(0.16 * 8 / 6)
    # The plate's back face touches the sphere (centre at r + t/2 along the facing).
    np.testing.assert_allclose(X_OG.translation(), [0.1 + M.PLATE_THICKNESS / 2, 0, 0], atol=1e-12)


def test_scenario_helpers_match():
    from types import SimpleNamespace

    cfg = PerceptionConfig(source="camera")
    obs = [SimpleNamespace(center=[0.2, 0.0, 0.5], radii=[0.1] * 3, marker_id=-1),
           SimpleNamespace(center=[-0.2, 0.0, 0.9], radii=[0.2] * 3, marker_id=9)]
    pl = M.scenario_marker_placements(obs, cfg)
    assert [p.marker_id for p in pl] == [0, 9]
    geom = MG.obstacle_marker_geometry(obs, cfg)
    inst = geom(1)[0]
    X = inst.pose().GetAsMatrix4()
    # Marker face centre = box centre + half a thickness along the box z.
    np.testing.assert_allclose(X[:3, 3] + 0.5 * M.PLATE_THICKNESS * X[:3, 2], pl[1].p_OM, atol=1e-12)
    np.testing.assert_allclose(X[:3, :3], pl[1].R_OM, atol=1e-12)
    # Facing the camera.
    d = np.asarray(cfg.camera_position) - obs[1].center
    np.testing.assert_allclose(pl[1].R_OM[:, 2], d / np.linalg.norm(d), atol=1e-12)


def test_known_rotation_position_solver_exact():
    """Synthetic corners projected by hand: the position solver recovers p exactly."""
    K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
    angle = np.radians(25)
    R = np.array([[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]])
    R = R @ np.diag([1, -1, -1])  # marker facing the camera
    p = np.array([0.12, -0.08, 1.7])
    pts = M.marker_object_points(0.16) @ R.T + p
    uv = (pts[:, :2] / pts[:, 2:]) * 500.0 + [320, 240]
    np.testing.assert_allclose(marker_position_known_rotation(uv, 0.16, K, R), p, atol=1e-10)
    R_ippe, p_ippe = marker_pose_ippe(uv, 0.16, K)
    np.testing.assert_allclose(p_ippe, p, atol=1e-6)
    np.testing.assert_allclose(R_ippe, R, atol=1e-5)


# ------------------------------------------------------------------ rendered image
@pytest.fixture(scope="module")
def rendered():
    """One rendered frame of three marked obstacles (one carrying an id unknown to the estimator)."""
    from pmaf_drake.sim.camera_scene import build_camera_scene

    cfg = PerceptionConfig(source="camera")
    centers = [[-0.2, -0.35, 0.9], [0.25, 0.3, 0.45], [0.6, 0.0, 0.7]]
    radii = [[0.2] * 3, [0.1] * 3, [0.1] * 3]
    diagram, parts = build_camera_scene(cfg, centers, radii, marker_ids=[0, 1, 17],
                                        with_estimator=False)
    context = diagram.CreateDefaultContext()
    cam = parts["camera"]
    image = cam.GetOutputPort("color_image").Eval(cam.GetMyContextFromRoot(context))
    return dict(cfg=cfg, centers=np.array(centers), radii=np.array(radii), parts=parts,
                image=image, rgba=np.array(image.data, copy=True))


def _true_X_CM(parts, i, center):
    """Marker pose in the camera frame from Drake's own transforms (independent of the estimator)."""
    from pydrake.math import RigidTransform, RotationMatrix

    pl = parts["placements"][i]
    X_WM = RigidTransform(center) @ RigidTransform(RotationMatrix(pl.R_OM), pl.p_OM)
    return parts["X_WC"].inverse() @ X_WM


def test_rendered_marker_pose_matches_truth(rendered):
    parts, cfg = rendered["parts"], rendered["cfg"]
    K = np.asarray(parts["info"].intrinsic_matrix())
    found = MarkerDetector(cfg.marker_dictionary, cfg.min_marker_distance_rate,
                           cfg.corner_refinement).detect(rendered["rgba"])
    assert set(found) == {0, 1, 17}
    for i in (0, 1):
        X_CM = _true_X_CM(parts, i, rendered["centers"][i])
        R_true, p_true = X_CM.rotation().matrix(), X_CM.translation()
        # General pose (IPPE square).
        R, p = marker_pose_ippe(found[i], cfg.marker_size, K)
        assert np.linalg.norm(p - p_true) < 0.015, (i, p, p_true)
        normal_err = np.degrees(np.arccos(np.clip(R[:, 2] @ R_true[:, 2], -1, 1)))
        assert normal_err < 5.0
        # Known orientation: position only, much tighter.
        p2 = marker_position_known_rotation(found[i], cfg.marker_size, K, R_true)
        assert np.linalg.norm(p2 - p_true) < 0.005, (i, p2, p_true)
        # Detected corners vs the true corners projected with K.
        pts = M.marker_object_points(cfg.marker_size) @ R_true.T + p_true
        uv = (pts @ K.T)[:, :2] / pts[:, 2:]
        assert np.abs(found[i] - uv).max() < 1.0


def test_rendered_obstacle_centres_and_unknown_id(rendered):
    parts, cfg = rendered["parts"], rendered["cfg"]
    m = ObstacleMeasurer.from_config(parts["placements"], parts["X_WC"].GetAsMatrix4(),
                                     np.asarray(parts["info"].intrinsic_matrix()), cfg)
    meas = m.measure(rendered["rgba"])
    # Obstacle 2 carries id 17, but the estimator expects id 2: not seen, id 17 reported unknown.
    assert meas.seen.tolist() == [True, True, False]
    assert meas.unknown_ids == [17]
    err = np.linalg.norm(meas.centers[:2] - rendered["centers"][:2], axis=1)
    assert np.all(err < 0.005), err
    # The covariance is larger along the optical axis (depth) than across it.
    z_cam = parts["X_WC"].rotation().matrix()[:, 2]
    x_cam = parts["X_WC"].rotation().matrix()[:, 0]
    for C in meas.covariances[:2]:
        assert z_cam @ C @ z_cam > 4 * (x_cam @ C @ x_cam)


def test_distorted_quad_is_rejected():
    """A marker whose corner slid along an occluder (no longer the known square) is dropped."""
    K = np.array([[466.0, 0, 319.5], [0, 466.0, 239.5], [0, 0, 1]])
    X_WC = np.eye(4)
    X_WC[:3, :3] = [[0, 0, -1], [1, 0, 0], [0, -1, 0]]  # looking along world -x... any rotation
    X_WC[:3, :3] = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]]).T
    X_WC[:3, 3] = [2.0, 0.0, 0.5]
    pl = M.marker_placement(4, [0.1] * 3, 0.16, facing=[1, 0, 0])
    center = np.array([0.0, 0.05, 0.55])
    corners_W = pl.corners_O() + center
    Rc, pc = X_WC[:3, :3], X_WC[:3, 3]
    q = (corners_W - pc) @ Rc  # camera frame
    uv = q[:, :2] / q[:, 2:] * 466.0 + [319.5, 239.5]
    m = ObstacleMeasurer([pl], X_WC, K)
    good = m.measure_corners({4: uv})
    assert good.seen[0] and np.linalg.norm(good.centers[0] - center) < 1e-6
    bad = uv.copy()
    bad[2] += [-1.5, -1.0]  # one corner pulled inwards
    meas = m.measure_corners({4: bad})
    assert not meas.seen[0] and meas.distorted_ids == [4]
