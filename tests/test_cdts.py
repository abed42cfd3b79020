"""Cooperative dual task space (paper §V): poses, Jacobians and primitives, checked against the
literal dual-quaternion equations, central finite differences and DQ Robotics."""
import numpy as np
import pytest

from pmaf_drake import cdts
from pmaf_drake import dq
from pmaf_drake import panda_kinematics as pk
from pmaf_drake import robot


def _random_q(rng, n):
    return rng.uniform(cdts.Q_MIN14, cdts.Q_MAX14, size=(n, 14))


@pytest.fixture(scope="module")
def qs():
    rng = np.random.default_rng(7)
    out = [q for q in _random_q(rng, 40) if cdts.evaluate_cdts(q).xr[0] > -0.95]
    return out[:12]


def _fd(f, q, h=1e-6):
    cols = []
    for i in range(len(q)):
        e = np.zeros(len(q))
        e[i] = h
        cols.append((np.asarray(f(q + e)) - np.asarray(f(q - e))) / (2 * h))
    return np.stack(cols, axis=-1)


def _angular_fd(Rfun, q, h=1e-6):
    R = Rfun(q)
    cols = []
    for i in range(len(q)):
        e = np.zeros(len(q))
        e[i] = h
        W = (Rfun(q + e) - Rfun(q - e)) / (2 * h) @ R.T
        cols.append([W[2, 1], W[0, 2], W[1, 0]])
    return np.array(cols).T


def _arms(q):
    a = pk.panda_kinematics(q[:7], pk.LEFT_BASE)
    b = pk.panda_kinematics(q[7:], pk.RIGHT_BASE)
    return a, b


E = cdts.evaluate_cdts


def test_poses_match_literal_equations(qs):
    for q in qs:
        c = E(q)
        a, b = _arms(q)
        assert np.allclose(c.x1, a.x, atol=1e-14) and np.allclose(c.x2, b.x, atol=1e-14)
        assert np.allclose(c.xr, cdts.relative_pose(a.x, b.x), atol=1e-13)          # (38)
        assert np.allclose(c.xa, cdts.absolute_pose(a.x, b.x), atol=1e-13)          # (39)
        # relative translation in frame 2 and absolute position = midpoint (both in world)
        assert np.allclose(c.t_r, b.R.T @ (a.p - b.p), atol=1e-13)
        assert np.allclose(c.p_a, 0.5 * (a.p + b.p), atol=1e-13)
        assert np.allclose(dq.translation(c.xa), c.p_a, atol=1e-13)
        assert np.allclose(c.R_a, dq.rotmat_from_quat(c.xa[:4]), atol=1e-13)
        assert np.all(dq.is_unit(np.stack([c.xr, c.xa])))


def test_relative_jacobian_is_eq41_and_derivative(qs):
    for q in qs[:6]:
        c = E(q)
        a, b = _arms(q)
        assert np.allclose(c.Jr, cdts.relative_pose_jacobian(a.x, b.x, a.J_x, b.J_x), atol=1e-13)
        assert np.allclose(c.Jr, _fd(lambda qq: E(qq).xr, q), atol=1e-8)
        assert np.allclose(c.J_tr, _fd(lambda qq: E(qq).t_r, q), atol=1e-8)
        # (43) translation Jacobian from the DQ Jacobian, in quaternion form
        assert np.allclose(cdts.translation_jacobian(c.Jr, c.xr)[1:], c.J_tr, atol=1e-12)
        assert np.allclose(cdts.translation_jacobian(c.Jr, c.xr)[0], 0.0, atol=1e-12)
        # relative angular velocity (frame 2 axes)
        Rr = lambda qq: dq.rotmat_from_quat(E(qq).xr[:4])  # noqa: E731
        # d(R_r)/dq R_r^T gives w_r in frame-2 axes because R_r = R2^T R1
        assert np.allclose(c.J_wr, _angular_fd(Rr, q), atol=1e-8)


def test_absolute_jacobians_match_finite_differences(qs):
    for q in qs[:6]:
        c = E(q)
        assert np.allclose(c.Ja, _fd(lambda qq: E(qq).xa, q), atol=1e-8)
        assert np.allclose(c.J_pa, _fd(lambda qq: E(qq).p_a, q), atol=1e-8)
        assert np.allclose(c.J_wa, _angular_fd(lambda qq: E(qq).R_a, q), atol=1e-8)
        assert np.allclose(cdts.translation_jacobian(c.Ja, c.xa)[1:], c.J_pa, atol=1e-12)
        a, b = _arms(q)
        assert np.allclose(c.J_pa, 0.5 * np.hstack([a.J_v, b.J_v]), atol=1e-13)
        assert np.allclose(c.J_w, np.hstack([a.J_w, b.J_w]), atol=1e-13)
        assert np.allclose(c.J_v, np.hstack([a.J_v, b.J_v]), atol=1e-13)


def test_eq42_equals_exact_jacobian_when_relative_pose_is_held(qs):
    rng = np.random.default_rng(8)
    for q in qs:
        c = E(q)
        a, b = _arms(q)
        J42 = cdts.absolute_pose_jacobian_dqrobotics(a.x, b.x, a.J_x, b.J_x)
        assert np.allclose(c.Ja_dqrobotics, J42, atol=1e-12)
        # (42) is the derivative only along motions with Jr qdot = 0 ...
        _, _, Vt = np.linalg.svd(c.Jr)
        N = Vt[np.linalg.matrix_rank(c.Jr):].T             # null space of Jr
        qd = N @ rng.normal(size=N.shape[1])
        assert np.allclose(J42 @ qd, c.Ja @ qd, atol=1e-12)
        assert np.allclose(c.J_wa_mean @ qd, c.J_wa @ qd, atol=1e-12)
        # ... and not in general (otherwise the exact form would be pointless)
        assert np.abs(J42 - c.Ja).max() > 1e-3


def test_tilt_lines_match_finite_differences_and_literal_forms(qs):
    for q in qs[:6]:
        c = E(q)
        # code variant: world vertical seen from the absolute frame
        assert np.allclose(c.tilt_l, c.R_a.T @ [0, 0, 1], atol=1e-14)
        assert np.allclose(c.J_tilt_l, _fd(lambda qq: E(qq).tilt_l, q), atol=1e-8)
        l4, J4 = cdts.code_tilt_line_jacobian(c.xa[:4], c.Ja[:4])
        assert np.allclose(l4[1:], c.tilt_l, atol=1e-13) and np.allclose(J4[1:], c.J_tilt_l,
                                                                            atol=1e-12)
        # the authors' form (docs/authors-code.md) on the first 4 rows of DQ Robotics' Ja
        _, J4d = cdts.code_tilt_line_jacobian(c.xa[:4], c.Ja_dqrobotics[:4])
        assert np.allclose(J4d[1:], c.J_tilt_l_dqrobotics, atol=1e-12)
        # paper (46)-(47): absolute z axis in world and its Pluecker moment
        lz, mz, Jlz = c.paper_tilt_line()
        assert np.allclose(Jlz, _fd(lambda qq: E(qq).paper_tilt_line()[0], q), atol=1e-8)
        assert np.allclose(np.concatenate([[0], lz, [0], mz]), dq.line_from_pose(c.xa), atol=1e-13)
        lz4, Jlz4 = cdts.paper_tilt_line_jacobian(c.xa[:4], c.Ja[:4])
        assert np.allclose(lz4[1:], lz) and np.allclose(Jlz4[1:], Jlz, atol=1e-12)
        assert np.allclose(J4[0], 0, atol=1e-12) and np.allclose(Jlz4[0], 0, atol=1e-12)


def test_scalar_primitives_match_finite_differences(qs):
    rng = np.random.default_rng(9)
    for q in qs[:4]:
        c = E(q)
        # (44) distances
        assert np.allclose(c.J_absolute_distance, _fd(lambda qq: E(qq).p_a @ E(qq).p_a, q),
                           atol=1e-8)
        assert np.allclose(c.J_relative_distance, _fd(lambda qq: E(qq).t_r @ E(qq).t_r, q),
                           atol=1e-8)
        p_ref = rng.normal(size=3)
        dist = lambda qq: np.sum((E(qq).p_a - p_ref) ** 2)  # noqa: E731
        assert np.allclose(cdts.distance_jacobian(c.p_a, c.J_pa, p_ref), _fd(dist, q), atol=1e-8)
        J4 = cdts.translation_jacobian(c.Ja, c.xa)
        assert np.allclose(cdts.distance_jacobian(c.p_a, J4, p_ref), _fd(dist, q), atol=1e-8)
        # (48) tilt error
        l_d = rng.normal(size=3)
        l_d /= np.linalg.norm(l_d)
        f, Jf = cdts.tilt_error(c.tilt_l, c.J_tilt_l, l_d)
        assert np.isclose(f, np.sum((l_d - c.tilt_l) ** 2))
        assert np.allclose(Jf, _fd(lambda qq: np.sum((l_d - E(qq).tilt_l) ** 2), q), atol=1e-8)
        # §V-E joint limits
        s, Jq = cdts.joint_limit_primitive(q)
        sfun = lambda qq: cdts.joint_limit_primitive(qq)[0]  # noqa: E731
        assert np.allclose(Jq, _fd(sfun, q), atol=1e-7)
        assert np.isclose(s, 0.5 * np.sum((q - cdts.Q_MID14) ** 2))


def test_joint_limit_primitive_is_zero_at_mid_range():
    s, J = cdts.joint_limit_primitive(cdts.Q_MID14)
    assert s == 0.0 and np.all(J == 0.0)
    assert np.allclose(cdts.Q_MID14[:7], [0, 0, 0, -1.5708, 0, 1.8675, 0], atol=1e-4)


def test_tilt_angle():
    assert np.isclose(cdts.tilt_angle([0, 0, 1], [0, np.sin(0.1), np.cos(0.1)]), 0.1)
    assert cdts.tilt_angle([0, 0, 1], [0, 0, 1.0 + 1e-15]) == 0.0


def test_min_singular_value_primitive(qs):
    sv = lambda qq: np.linalg.svd(E(qq).J_pa, compute_uv=False)[-1]  # noqa: E731
    for q in qs[:4]:
        s, g = cdts.min_singular_value_primitive(E(q))
        assert np.isclose(s, sv(q))
        assert np.allclose(g, _fd(sv, q), atol=1e-7)
    s2, g2 = cdts.min_singular_value_primitive(qs[0])
    assert np.isclose(s2, sv(qs[0]))


def test_start_configuration_matches_reference_facts():
    c = E(robot.START_Q)
    # the authors' start (docs/authors-code.md): absolute position (-0.7570, 0.0063, 0.6185), hands 0.4275 m apart
    assert np.allclose(c.p_a, [-0.7570, 0.0063, 0.6185], atol=1e-3)
    assert abs(np.linalg.norm(c.p1 - c.p2) - 0.4275) < 1e-3
    # left EE seen from the right EE frame (-0.0384, -0.0819, 0.4178)
    assert np.allclose(c.t_r, [-0.0384, -0.0819, 0.4178], atol=1e-3)
    # The authors' absolute orientation (0.7334, -0.0030, -0.6798, -0.0032), relative angle 161.4 deg
    # and tilt reference (0.9971, 0, 0.0758) belong to the other sign of x_r (w_r >= 0).  With the
    # DQ Robotics sign used here w_r < 0 (angle 198.6 deg = 360 - 161.4) and the absolute frame is
    # turned by 180 deg about the relative axis.  Check that relation explicitly:
    assert c.xr[0] < 0
    assert np.isclose(np.degrees(dq.rotation_angle(-c.xr[:4])), 161.4, atol=0.1)
    xa_other = dq.dq_mul(c.x2, dq.dq_sqrt(-c.xr))
    assert np.allclose(xa_other[:4], [0.7334, -0.0030, -0.6798, -0.0032], atol=1e-3)
    assert np.allclose(dq.rotmat_from_quat(xa_other[:4]).T @ [0, 0, 1], [0.9971, 0, 0.0758],
                       atol=1e-3)
    assert np.allclose(dq.translation(xa_other), c.p_a, atol=1e-12)   # same absolute point


def test_bad_input_is_reported():
    with pytest.raises(ValueError, match=r"shape \(14,\)"):
        E(np.zeros(7))
    q = robot.START_Q.copy()
    q[9] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        E(q)


def test_absolute_pose_undefined_at_w_minus_one():
    # right arm = left arm mirrored such that x_r = -1 exactly: use identical bases and joints
    ev = cdts.CdtsEvaluator(pk.LEFT_BASE, -pk.LEFT_BASE)
    with pytest.raises(ValueError, match="w = -1"):
        ev.evaluate(np.concatenate([robot.START_Q_LEFT, robot.START_Q_LEFT]))


# ------------------------------------------------------------------ DQ Robotics as an oracle
@pytest.fixture(scope="module")
def dqr_cdts():
    import dqrobotics as dqr  # declared test dependency
    from dqrobotics.robot_modeling import DQ_CooperativeDualTaskSpace, DQ_SerialManipulatorMDH

    def arm(y, yaw):
        M = np.array([np.zeros(7), robot.DH_D, robot.DH_A, robot.DH_ALPHA, np.zeros(7)])
        arm_model = DQ_SerialManipulatorMDH(M)
        r = dqr.DQ([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
        base = r + 0.5 * dqr.E_ * dqr.DQ([0, -0.035, y, 0.07]) * r
        arm_model.set_reference_frame(base)
        arm_model.set_base_frame(base)
        return arm_model

    r1, r2 = arm(-0.75, np.pi / 2), arm(0.75, -np.pi / 2)
    return dqr, DQ_CooperativeDualTaskSpace(r1, r2), (r1, r2)


def test_cdts_matches_dqrobotics(dqr_cdts):
    dqr, coop, _ = dqr_cdts
    rng = np.random.default_rng(10)
    qs = [robot.START_Q] + list(_random_q(rng, 30))
    for q in qs:
        c = E(q)
        assert np.allclose(c.xr, np.asarray(dqr.vec8(coop.relative_pose(q))), atol=1e-9)
        assert np.allclose(c.Jr, np.asarray(coop.relative_pose_jacobian(q)), atol=1e-9)
        if c.xr[0] > -0.999:
            assert np.allclose(c.xa, np.asarray(dqr.vec8(coop.absolute_pose(q))), atol=1e-9)
            assert np.allclose(c.Ja_dqrobotics, np.asarray(coop.absolute_pose_jacobian(q)),
                               atol=1e-9)


def test_start_absolute_position_with_dqrobotics(dqr_cdts):
    dqr, coop, (r1, r2) = dqr_cdts
    xa = coop.absolute_pose(robot.START_Q)
    assert np.allclose(np.asarray(dqr.vec3(dqr.translation(xa))), [-0.75697, 0.00630, 0.61847],
                       atol=1e-5)
    t1 = np.asarray(dqr.vec3(dqr.translation(r1.fkm(robot.START_Q_LEFT))))
    t2 = np.asarray(dqr.vec3(dqr.translation(r2.fkm(robot.START_Q_RIGHT))))
    assert np.isclose(np.linalg.norm(t1 - t2), 0.4275, atol=1e-4)


def test_primitive_jacobians_match_dqrobotics(dqr_cdts):
    dqr, coop, _ = dqr_cdts
    from dqrobotics.robot_modeling import DQ_Kinematics
    rng = np.random.default_rng(14)
    for q in _random_q(rng, 8):
        c = E(q)
        if c.xr[0] < -0.999:
            continue
        xa, xr = dqr.DQ(c.xa), dqr.DQ(c.xr)
        # (43) translation Jacobians
        assert np.allclose(cdts.translation_jacobian(c.Jr, c.xr),
                           np.asarray(DQ_Kinematics.translation_jacobian(c.Jr, xr)), atol=1e-9)
        assert np.allclose(cdts.translation_jacobian(c.Ja, c.xa),
                           np.asarray(DQ_Kinematics.translation_jacobian(c.Ja, xa)), atol=1e-9)
        # (44) squared distance to a point
        p = rng.normal(size=3)
        Jd = DQ_Kinematics.point_to_point_distance_jacobian(
            DQ_Kinematics.translation_jacobian(c.Ja, xa), dqr.translation(xa), dqr.DQ(p))
        assert np.allclose(cdts.distance_jacobian(c.p_a, c.J_pa, p), np.asarray(Jd).ravel(),
                           atol=1e-9)
        # (46)-(47) direction part of the absolute z line (DQ Robotics line_jacobian rows 0-3)
        Jl = np.asarray(DQ_Kinematics.line_jacobian(c.Ja, xa, dqr.k_))
        lz, mz, Jlz = c.paper_tilt_line()
        assert np.allclose(Jl[1:4], Jlz, atol=1e-9)
        # the moment rows: d(p_a x l_z)/dq
        assert np.allclose(Jl[5:8], _fd(lambda qq: E(qq).paper_tilt_line()[1], q), atol=1e-7)


def test_results_do_not_alias_scratch_buffers():
    ev = cdts.CdtsEvaluator()
    rng = np.random.default_rng(15)
    q1, q2 = _random_q(rng, 2)
    c1 = ev.evaluate(q1)
    snap = {k: np.array(getattr(c1, k)) for k in ("xr", "Jr", "xa", "p_a", "J_pa", "J_wa",
                                                 "tilt_l", "J_tilt_l", "J_w", "J_v", "t_r")}
    ev.evaluate(q2)
    for k, v in snap.items():
        assert np.array_equal(getattr(c1, k), v), k
    # lazy extras of an old result still describe its own q
    assert np.allclose(c1.Ja, cdts.CdtsEvaluator().evaluate(q1).Ja)
    with pytest.raises(ValueError):
        c1.J_pa[0, 0] = 1.0                                # read-only
