"""Property tests of the dual quaternion algebra (pmaf_drake.dq) on random samples."""
import numpy as np
import pytest

from pmaf_drake import dq

N = 200


@pytest.fixture
def rng():
    return np.random.default_rng(20231)


def _rand(rng, n=N):
    return dq.random_unit_dq(rng, n, scale=0.7)


def _R(r):
    return dq.rotmat_from_quat(r)


def test_quaternion_units_multiply_like_hamilton():
    one, i, j, k = np.eye(4)
    assert np.allclose(dq.quat_mul(i, j), k)
    assert np.allclose(dq.quat_mul(j, k), i)
    assert np.allclose(dq.quat_mul(k, i), j)
    assert np.allclose(dq.quat_mul(j, i), -k)
    for u in (i, j, k):
        assert np.allclose(dq.quat_mul(u, u), -one)


def test_quaternion_product_composes_rotations(rng):
    # Independent check of the product formula: R(a b) = R(a) R(b) (matrices from a separate formula).
    a = dq.random_unit_quat(rng, N)
    b = dq.random_unit_quat(rng, N)
    assert np.allclose(_R(dq.quat_mul(a, b)), _R(a) @ _R(b), atol=1e-12)
    # and R(r) is the map v -> r v r*
    v = rng.normal(size=(N, 3))
    rot = dq.quat_mul(dq.quat_mul(a, dq.pure(v)), dq.quat_conj(a))
    assert np.allclose(rot[:, 0], 0.0, atol=1e-12)
    assert np.allclose(rot[:, 1:], np.einsum("nij,nj->ni", _R(a), v), atol=1e-12)


def test_dq_product_is_associative(rng):
    x, y, z = _rand(rng), _rand(rng), _rand(rng)
    assert np.allclose(dq.dq_mul(dq.dq_mul(x, y), z), dq.dq_mul(x, dq.dq_mul(y, z)), atol=1e-12)


def test_conjugate_of_product(rng):
    x, y = _rand(rng), _rand(rng)
    assert np.allclose(dq.dq_conj(dq.dq_mul(x, y)), dq.dq_mul(dq.dq_conj(y), dq.dq_conj(x)),
                       atol=1e-12)
    # unit DQ: x x* = 1
    one = np.zeros(8)
    one[0] = 1
    assert np.allclose(dq.dq_mul(x, dq.dq_conj(x)), one, atol=1e-12)
    assert np.allclose(dq.dq_norm(x), one, atol=1e-12)
    assert np.all(dq.is_unit(x))


def test_hamilton_operators_reproduce_product(rng):
    x, y = _rand(rng), _rand(rng)
    xy = dq.dq_mul(x, y)
    assert np.allclose(np.einsum("nij,nj->ni", dq.hamiplus8(x), y), xy, atol=1e-12)
    assert np.allclose(np.einsum("nij,nj->ni", dq.haminus8(y), x), xy, atol=1e-12)
    a, b = x[:, :4], y[:, 4:]
    ab = dq.quat_mul(a, b)
    assert np.allclose(np.einsum("nij,nj->ni", dq.hamiplus4(a), b), ab, atol=1e-12)
    assert np.allclose(np.einsum("nij,nj->ni", dq.haminus4(b), a), ab, atol=1e-12)
    # H+ and H- commute (associativity in matrix form)
    assert np.allclose(dq.hamiplus8(x) @ dq.haminus8(y), dq.haminus8(y) @ dq.hamiplus8(x),
                       atol=1e-12)


def test_conjugation_matrices(rng):
    x = _rand(rng)
    assert np.allclose(x @ dq.C8.T, dq.dq_conj(x))
    assert np.allclose(x[:, :4] @ dq.C4.T, dq.quat_conj(x[:, :4]))


def test_log_exp_round_trip(rng):
    x = _rand(rng)
    y = dq.dq_log(x)
    assert np.allclose(y[:, [0, 4]], 0.0)               # pure parts
    assert np.allclose(dq.dq_exp(y), x, atol=1e-12)
    # log(exp(y)) = y for rotation parts with |y_P| < pi
    y = np.zeros((N, 8))
    y[:, 1:4] = rng.uniform(-1.5, 1.5, size=(N, 3))
    y[:, 5:8] = rng.normal(size=(N, 3))
    assert np.allclose(dq.dq_log(dq.dq_exp(y)), y, atol=1e-12)
    # log keeps rotation and translation apart: dual part of log is t/2
    assert np.allclose(dq.dq_log(x)[:, 5:], 0.5 * dq.translation(x), atol=1e-12)


def test_log_at_identity_and_small_angles():
    x = dq.pose(np.array([1.0, 0, 0, 0]), np.array([0.1, -0.2, 0.3]))
    assert np.allclose(dq.dq_log(x), [0, 0, 0, 0, 0, 0.05, -0.1, 0.15])
    r = dq.quat_exp(np.array([0.0, 1e-9, 0, 0]))
    assert np.allclose(dq.quat_log(r), [0, 1e-9, 0, 0], atol=1e-20)


def test_sqrt_halves_rotation_and_translation(rng):
    x = _rand(rng)
    x = x[x[:, 0] > -0.99]                               # sqrt undefined at w = -1
    s = dq.dq_sqrt(x)
    assert np.all(dq.is_unit(s))
    # the rotation part squared is the original rotation, the translation is halved
    assert np.allclose(dq.quat_mul(s[:, :4], s[:, :4]), x[:, :4], atol=1e-12)
    assert np.allclose(dq.translation(s), 0.5 * dq.translation(x), atol=1e-12)
    assert np.allclose(dq.rotation_angle(s[:, :4]), 0.5 * dq.rotation_angle(x[:, :4]))
    assert np.allclose(dq.dq_pow(x, 0.5), s, atol=1e-12)
    assert np.allclose(dq.quat_sqrt(x[:, :4]), s[:, :4], atol=1e-12)


def test_sqrt_squared_is_original_for_screw_along_axis(rng):
    # DQ Robotics' exp(log(x)/2) squares back to x exactly when t is parallel to the rotation axis
    r = dq.random_unit_quat(rng, N)
    r = r[r[:, 0] > -0.99]
    axis = dq.rotation_axis(r)
    t = rng.normal(size=(len(r), 1)) * axis
    x = dq.pose(r, t)
    s = dq.dq_sqrt(x)
    assert np.allclose(dq.dq_mul(s, s), x, atol=1e-12)
    # ... and in general it does not (documented behaviour, same as DQ Robotics)
    x = dq.pose(r, t + np.cross(axis, rng.normal(size=t.shape)))
    s = dq.dq_sqrt(x)
    assert not np.allclose(dq.dq_mul(s, s), x, atol=1e-6)
    assert np.allclose(dq.dq_mul(s, s)[:, :4], x[:, :4], atol=1e-12)


def test_sqrt_matches_dqrobotics(rng):
    import dqrobotics as dqr  # declared test dependency
    for x in _rand(rng, 20):
        s = np.asarray(dqr.vec8(dqr.pow(dqr.DQ(x), 0.5)))
        assert np.allclose(dq.dq_sqrt(x), s, atol=1e-12)
        assert np.allclose(dq.dq_log(x), np.asarray(dqr.vec8(dqr.log(dqr.DQ(x)))), atol=1e-12)
        y = _rand(rng, 1)[0]
        assert np.allclose(dq.dq_mul(x, y), np.asarray(dqr.vec8(dqr.DQ(x) * dqr.DQ(y))), atol=1e-12)
        assert np.allclose(dq.hamiplus8(x), np.asarray(dqr.hamiplus8(dqr.DQ(x))), atol=1e-12)
        assert np.allclose(dq.haminus8(x), np.asarray(dqr.haminus8(dqr.DQ(x))), atol=1e-12)
        assert np.allclose(dq.translation(x), np.asarray(dqr.vec3(dqr.translation(dqr.DQ(x)))),
                           atol=1e-12)


def test_sqrt_undefined_raises():
    with pytest.raises(ValueError, match="w = -1"):
        dq.quat_sqrt(np.array([-1.0, 0, 0, 0]))


def test_pose_translation_rotation_round_trip(rng):
    r = dq.random_unit_quat(rng, N)
    t = rng.normal(size=(N, 3))
    x = dq.pose(r, t)
    assert np.all(dq.is_unit(x))
    assert np.allclose(dq.translation(x), t, atol=1e-12)
    assert np.allclose(dq.rotation(x), r)
    # from a rotation matrix (sign of w normalised to >= 0)
    x2 = dq.pose(_R(r), t)
    sign = np.where(r[:, :1] < 0, -1.0, 1.0)
    assert np.allclose(x2, sign * x, atol=1e-12)


def test_homogeneous_round_trip_and_composition(rng):
    x, y = _rand(rng), _rand(rng)
    Tx, Ty = dq.to_homogeneous(x), dq.to_homogeneous(y)
    assert np.allclose(dq.to_homogeneous(dq.dq_mul(x, y)), Tx @ Ty, atol=1e-12)
    back = dq.from_homogeneous(Tx)
    sign = np.where(x[:, :1] < 0, -1.0, 1.0)
    assert np.allclose(back, sign * x, atol=1e-12)
    # a point transforms as x p x* = R p + t  (with p as 1 + eps p)
    p = rng.normal(size=(N, 3))
    pdq = np.zeros((N, 8))
    pdq[:, 0] = 1.0
    pdq[:, 5:] = p
    moved = dq.dq_mul(dq.dq_mul(x, pdq), dq.dq_conj(x) * [1, 1, 1, 1, -1, -1, -1, -1])
    expect = np.einsum("nij,nj->ni", Tx[:, :3, :3], p) + Tx[:, :3, 3]
    assert np.allclose(moved[:, 5:], expect, atol=1e-12)


def test_quat_from_rotmat_near_pi(rng):
    # rotations of ~180 deg exercise the non-w branches
    n = rng.normal(size=(N, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    ang = np.pi - rng.uniform(0, 1e-3, N)
    r = np.concatenate([np.cos(ang / 2)[:, None], np.sin(ang / 2)[:, None] * n], axis=1)
    assert np.allclose(dq.quat_from_rotmat(_R(r)), r, atol=1e-9)


def test_plucker_line_transforms_with_pose(rng):
    x = _rand(rng, 50)
    l = rng.normal(size=(50, 3))
    l /= np.linalg.norm(l, axis=1, keepdims=True)
    p = rng.normal(size=(50, 3))
    line = dq.plucker_line(l, p)
    assert np.allclose(line[:, 5:], np.cross(p, l))
    # moving the line with x (x l x*) equals the line through the moved point along the turned axis
    moved = dq.dq_mul(dq.dq_mul(x, line), dq.dq_conj(x))
    T = dq.to_homogeneous(x)
    l2 = np.einsum("nij,nj->ni", T[:, :3, :3], l)
    p2 = np.einsum("nij,nj->ni", T[:, :3, :3], p) + T[:, :3, 3]
    assert np.allclose(moved, dq.plucker_line(l2, p2), atol=1e-12)
    # line_from_pose: z axis of the frame
    lz = dq.line_from_pose(x)
    assert np.allclose(lz[:, 1:4], T[:, :3, 2])
    assert np.allclose(lz[:, 5:], np.cross(T[:, :3, 3], T[:, :3, 2]))


def test_bad_shapes_raise_clear_errors():
    with pytest.raises(ValueError, match=r"dq_mul x.*\(\.\.\., 8\)"):
        dq.dq_mul(np.zeros(7), np.zeros(8))
    with pytest.raises(ValueError, match="not unit"):
        dq.pose(np.array([2.0, 0, 0, 0]), np.zeros(3))
    with pytest.raises(ValueError, match="unit vector"):
        dq.plucker_line(np.array([0.0, 0, 2]), np.zeros(3))
