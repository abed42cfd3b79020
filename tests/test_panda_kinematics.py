"""Panda forward kinematics and Jacobians against independent computations."""
import numpy as np
import pytest

from pmaf_drake import dq
from pmaf_drake import panda_kinematics as pk
from pmaf_drake import robot

BASES = {"left": pk.LEFT_BASE, "right": pk.RIGHT_BASE}


def _random_q(rng, n):
    return rng.uniform(robot.Q_MIN, robot.Q_MAX, size=(n, 7))


def _dh_chain_inline(q, base_xyz, yaw):
    """Independent 4x4 modified-DH chain: X_WB * prod Rx(alpha) Tx(a) Rz(q) Tz(d)."""
    def rx(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])

    def rz(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])

    def tr(x, y, z):
        T = np.eye(4)
        T[:3, 3] = [x, y, z]
        return T

    d = [0.333, 0, 0.316, 0, 0.384, 0, 0.2104]
    a = [0, 0, 0, 0.0825, -0.0825, 0, 0.088]
    alpha = [0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2]
    T = tr(*base_xyz) @ rz(yaw)
    for i in range(7):
        T = T @ rx(alpha[i]) @ tr(a[i], 0, 0) @ rz(q[i]) @ tr(0, 0, d[i])
    return T


ARMS = [("left", (-0.035, -0.75, 0.07), np.pi / 2), ("right", (-0.035, 0.75, 0.07), -np.pi / 2)]


@pytest.mark.parametrize("arm, xyz, yaw", ARMS)
def test_fk_matches_inline_dh_chain(arm, xyz, yaw):
    rng = np.random.default_rng(1)
    Q = _random_q(rng, 40)
    res = pk.panda_kinematics(Q, BASES[arm])
    for q, x, T in zip(Q, res.x, res.T):
        T_ref = _dh_chain_inline(q, xyz, yaw)
        assert np.allclose(T, T_ref, atol=1e-12)
        assert np.allclose(dq.to_homogeneous(x), T_ref, atol=1e-12)
    assert np.all(dq.is_unit(res.x))
    assert np.allclose(res.R, res.T[:, :3, :3]) and np.allclose(res.p, res.T[:, :3, 3])


def _fd(f, q, h=1e-6):
    cols = []
    for i in range(len(q)):
        e = np.zeros(len(q))
        e[i] = h
        cols.append((f(q + e) - f(q - e)) / (2 * h))
    return np.stack(cols, axis=-1)


def _angular_fd(Rfun, q, h=1e-6):
    """Angular-velocity Jacobian by central differences: [w]x = dR/dq R^T."""
    R = Rfun(q)
    cols = []
    for i in range(len(q)):
        e = np.zeros(len(q))
        e[i] = h
        W = (Rfun(q + e) - Rfun(q - e)) / (2 * h) @ R.T
        cols.append([W[2, 1], W[0, 2], W[1, 0]])
    return np.array(cols).T


@pytest.mark.parametrize("arm", ["left", "right"])
def test_jacobians_match_finite_differences(arm):
    rng = np.random.default_rng(2)
    base = BASES[arm]
    for q in _random_q(rng, 10):
        res = pk.panda_kinematics(q, base)
        J_x = _fd(lambda qq: pk.panda_kinematics(qq, base).x, q)
        assert np.allclose(res.J_x, J_x, atol=1e-8)
        J_v = _fd(lambda qq: pk.panda_kinematics(qq, base).p, q)
        assert np.allclose(res.J_v, J_v, atol=1e-8)
        J_w = _angular_fd(lambda qq: pk.panda_kinematics(qq, base).R, q)
        assert np.allclose(res.J_w, J_w, atol=1e-8)
        assert np.allclose(res.J_geo, np.vstack([J_w, J_v]), atol=1e-8)
        assert res.J_x.shape == (8, 7) and res.J_geo.shape == (6, 7)


def test_batch_shapes_and_dual_chain_agree():
    rng = np.random.default_rng(3)
    Q = _random_q(rng, 6).reshape(3, 2, 7)
    res = pk.panda_kinematics(Q, pk.LEFT_BASE)
    assert res.x.shape == (3, 2, 8) and res.J_x.shape == (3, 2, 8, 7) and res.T.shape == (3, 2, 4, 4)
    single = pk.panda_kinematics(Q[1, 0], pk.LEFT_BASE)
    assert np.allclose(res.x[1, 0], single.x) and np.allclose(res.J_x[1, 0], single.J_x)
    # per-element bases broadcast
    both = pk.panda_kinematics(Q[0], np.stack([pk.LEFT_BASE, pk.RIGHT_BASE]))
    chain = pk.PandaChain([pk.LEFT_BASE, pk.RIGHT_BASE]).compute(Q[0])
    right = pk.panda_kinematics(Q[0, 1], pk.RIGHT_BASE)
    for field in ("x", "R", "p", "J_w", "J_v", "J_x", "T"):
        assert np.allclose(getattr(both, field), getattr(chain, field), atol=1e-14)
        assert np.allclose(getattr(chain, field)[1], getattr(right, field), atol=1e-14)
    assert np.allclose(pk.panda_fk(Q[0, 1], pk.RIGHT_BASE), right.x)
    assert np.allclose(pk.panda_pose_jacobian(Q[0, 1], pk.RIGHT_BASE), right.J_x)
    assert np.allclose(pk.panda_geometric_jacobian(Q[0, 1], pk.RIGHT_BASE), right.J_geo)
    assert np.allclose(pk.panda_transform(Q[0, 1], pk.RIGHT_BASE), right.T)


def test_start_configuration_matches_reference_facts():
    # the authors' start (docs/authors-code.md): left EE (-0.7523, -0.2074, 0.6185), right EE (-0.7617, 0.2200, 0.6185)
    res = pk.PandaChain([pk.LEFT_BASE, pk.RIGHT_BASE]).compute(robot.START_Q)
    assert np.allclose(res.p[0], [-0.7523, -0.2074, 0.6185], atol=1e-3)
    assert np.allclose(res.p[1], [-0.7617, 0.2200, 0.6185], atol=1e-3)
    assert abs(np.linalg.norm(res.p[0] - res.p[1]) - 0.4275) < 1e-3
    # EE z axes point roughly at each other (left ~ +y, right ~ -y), ~5 deg out of the horizontal
    # (the authors' numbers call it "downward"; the inline DH chain and DQ Robotics both give +z components)
    zl, zr = res.R[0][:, 2], res.R[1][:, 2]
    assert zl[1] > 0.98 and zr[1] < -0.98
    assert np.allclose(np.degrees(np.arcsin(np.abs([zl[2], zr[2]]))), 5.0, atol=0.5)


def test_base_poses_and_limits_constants():
    assert np.allclose(pk.LEFT_BASE[:4], [np.sqrt(0.5), 0, 0, np.sqrt(0.5)])
    assert np.allclose(pk.RIGHT_BASE[:4], [np.sqrt(0.5), 0, 0, -np.sqrt(0.5)])
    assert np.allclose(dq.translation(pk.LEFT_BASE), [-0.035, -0.75, 0.07])
    assert np.allclose(dq.translation(pk.RIGHT_BASE), [-0.035, 0.75, 0.07])
    assert np.allclose((0.5 * (robot.Q_MIN + robot.Q_MAX)), [0, 0, 0, -1.5708, 0, 1.8675, 0], atol=1e-4)
    assert np.all(robot.Q_MIN < robot.Q_MAX)


def test_bad_input_is_reported():
    with pytest.raises(ValueError, match="shape"):
        pk.panda_kinematics(np.zeros(6))
    with pytest.raises(ValueError, match="NaN"):
        pk.panda_kinematics(np.full(7, np.nan))
    chain = pk.PandaChain([pk.LEFT_BASE, pk.RIGHT_BASE])
    with pytest.raises(ValueError, match="14 values"):
        chain.compute(np.zeros(13))
    q = robot.START_Q.copy()
    q[3] = np.inf
    with pytest.raises(ValueError, match="NaN/inf"):
        chain.compute(q)
    with pytest.raises(ValueError, match="unit dual quaternion"):
        pk.panda_kinematics(np.zeros(7), base=np.ones(8))


def _dqr_arm(arm):
    import dqrobotics as dqr  # declared test dependency
    from dqrobotics.robot_modeling import DQ_SerialManipulatorMDH
    M = np.array([np.zeros(7), robot.DH_D, robot.DH_A, robot.DH_ALPHA, np.zeros(7)])
    arm_model = DQ_SerialManipulatorMDH(M)
    yaw = np.pi / 2 if arm == "left" else -np.pi / 2
    y = -0.75 if arm == "left" else 0.75
    r = dqr.DQ([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
    base = r + 0.5 * dqr.E_ * dqr.DQ([0, -0.035, y, 0.07]) * r
    arm_model.set_reference_frame(base)
    arm_model.set_base_frame(base)
    return dqr, arm_model


@pytest.mark.parametrize("arm", ["left", "right"])
def test_pose_and_pose_jacobian_match_dqrobotics(arm):
    dqr, arm_model = _dqr_arm(arm)
    rng = np.random.default_rng(4)
    for q in _random_q(rng, 20):
        res = pk.panda_kinematics(q, BASES[arm])
        assert np.allclose(res.x, np.asarray(dqr.vec8(arm_model.fkm(q))), atol=1e-12)   # same sign
        assert np.allclose(res.J_x, np.asarray(arm_model.pose_jacobian(q)), atol=1e-12)
