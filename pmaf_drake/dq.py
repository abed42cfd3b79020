"""Dual quaternion algebra in plain numpy (no Drake), with DQ Robotics' conventions.

Layouts
-------
* quaternion: 4-vector ``[w, x, y, z]`` (Hamilton product, ``i j = k``).
* dual quaternion: 8-vector ``[P(4); D(4)]`` meaning ``P + eps D`` with ``eps^2 = 0``.
* unit dual quaternion pose with rotation ``r`` and translation ``t``: ``x = r + eps (1/2) t r``.
* pure quaternion of a 3-vector ``v``: ``[0, v]``.
* Pluecker line with unit direction ``l`` through point ``p``: ``l + eps m`` with moment ``m = p x l``
  (both pure).

Every function accepts a leading batch shape: quaternions ``(..., 4)``, dual quaternions ``(..., 8)``,
rotation matrices ``(..., 3, 3)``; the batch shapes broadcast.

Hamilton operators (as DQ Robotics defines them)::

    vec4(a b) = hamiplus4(a) @ vec4(b) = haminus4(b) @ vec4(a)
    vec8(x y) = hamiplus8(x) @ vec8(y) = haminus8(y) @ vec8(x)

``C4 = diag(1, -1, -1, -1)`` and ``C8 = diag(C4, C4)`` map ``vec(x)`` to ``vec(conj(x))``.

``log`` and ``pow`` follow DQ Robotics: for a unit dual quaternion with rotation ``r = cos(theta) +
n sin(theta)`` (``theta = acos(w)`` in ``[0, pi]``) and translation ``t``,
``log(x) = theta n + eps t/2`` (rotation and translation kept apart) and ``x^a = exp(a log x)``.
So ``sqrt(x)`` has half the rotation angle *of this particular sign of r* and exactly half the
translation (``x`` and ``-x`` are the same pose but have different square roots), and
``sqrt(x)^2 != x`` unless the translation is parallel to the rotation axis (as in DQ Robotics).
"""
from __future__ import annotations

import numpy as np

__all__ = [
    "C4", "C8", "quat_mul", "quat_conj", "hamiplus4", "haminus4", "dq_mul", "dq_conj", "dq_norm",
    "hamiplus8", "haminus8", "vec3", "vec4", "vec8", "primary", "dual", "pure",
    "quat_log", "quat_exp", "dq_log", "dq_exp", "dq_pow", "dq_sqrt", "quat_sqrt",
    "translation", "rotation", "rotation_angle", "rotation_axis", "pose", "quat_from_rotmat",
    "rotmat_from_quat", "to_homogeneous", "from_homogeneous", "plucker_line", "line_from_pose",
    "is_unit", "random_unit_dq", "random_unit_quat", "skew",
]

C4 = np.diag([1.0, -1.0, -1.0, -1.0])
C8 = np.diag([1.0, -1.0, -1.0, -1.0, 1.0, -1.0, -1.0, -1.0])
_CONJ4 = np.array([1.0, -1.0, -1.0, -1.0])
_CONJ8 = np.array([1.0, -1.0, -1.0, -1.0, 1.0, -1.0, -1.0, -1.0])

# hamiplus4(a)[i, j] = sign * a[index]; haminus4(b) likewise.
_HP_IDX = np.array([[0, 1, 2, 3], [1, 0, 3, 2], [2, 3, 0, 1], [3, 2, 1, 0]])
_HP_SGN = np.array([[1, -1, -1, -1], [1, 1, -1, 1], [1, 1, 1, -1], [1, -1, 1, 1]], dtype=float)
_HM_SGN = np.array([[1, -1, -1, -1], [1, 1, 1, -1], [1, -1, 1, 1], [1, 1, -1, 1]], dtype=float)


def _arr(a, last, name):
    a = np.asarray(a, dtype=float)
    if a.ndim == 0 or a.shape[-1] != last:
        raise ValueError(f"{name}: expected an array of shape (..., {last}), got shape {a.shape}")
    return a


# ----------------------------------------------------------------------------- quaternions
def quat_mul(a, b):
    """Hamilton product of quaternions ``(..., 4)``."""
    a = _arr(a, 4, "quat_mul a")
    b = _arr(b, 4, "quat_mul b")
    return np.matmul(a[..., _HP_IDX] * _HP_SGN, b[..., None])[..., 0]


def quat_conj(q):
    return _arr(q, 4, "quat_conj") * _CONJ4


def hamiplus4(q):
    """``H+(q)`` with ``vec4(q b) = H+(q) vec4(b)``; shape ``(..., 4, 4)``."""
    q = _arr(q, 4, "hamiplus4")
    return q[..., _HP_IDX] * _HP_SGN


def haminus4(q):
    """``H-(q)`` with ``vec4(a q) = H-(q) vec4(a)``; shape ``(..., 4, 4)``."""
    q = _arr(q, 4, "haminus4")
    return q[..., _HP_IDX] * _HM_SGN


# ------------------------------------------------------------------------ dual quaternions
def primary(x):
    return _arr(x, 8, "primary")[..., :4]


def dual(x):
    return _arr(x, 8, "dual")[..., 4:]


def dq_mul(x, y):
    """Product of dual quaternions ``(..., 8)``: ``(Px Py) + eps (Px Dy + Dx Py)``."""
    x = _arr(x, 8, "dq_mul x")
    y = _arr(y, 8, "dq_mul y")
    p = quat_mul(x[..., :4], y[..., :4])
    d = quat_mul(x[..., :4], y[..., 4:]) + quat_mul(x[..., 4:], y[..., :4])
    return np.concatenate([p, d], axis=-1)


def dq_conj(x):
    """Conjugate ``P* + eps D*`` (the inverse of a unit dual quaternion)."""
    return _arr(x, 8, "dq_conj") * _CONJ8


def dq_norm(x):
    """Dual-number norm ``||x|| = sqrt(x* x)`` returned as a dual quaternion ``[a,0,0,0,b,0,0,0]``.

    With ``|P| = a``: ``||x|| = a + eps (P . D) / a``.  A unit dual quaternion has norm ``[1,0,...]``.
    """
    x = _arr(x, 8, "dq_norm")
    a = np.linalg.norm(x[..., :4], axis=-1)
    if np.any(a == 0.0):
        raise ValueError("dq_norm: primary part is zero")
    b = np.sum(x[..., :4] * x[..., 4:], axis=-1) / a
    out = np.zeros(x.shape)
    out[..., 0] = a
    out[..., 4] = b
    return out


def hamiplus8(x):
    """``H+(x)`` (8x8) with ``vec8(x y) = H+(x) vec8(y)``."""
    x = _arr(x, 8, "hamiplus8")
    hp = hamiplus4(x[..., :4])
    hd = hamiplus4(x[..., 4:])
    out = np.zeros(x.shape[:-1] + (8, 8))
    out[..., :4, :4] = hp
    out[..., 4:, 4:] = hp
    out[..., 4:, :4] = hd
    return out


def haminus8(x):
    """``H-(x)`` (8x8) with ``vec8(y x) = H-(x) vec8(y)``."""
    x = _arr(x, 8, "haminus8")
    hp = haminus4(x[..., :4])
    hd = haminus4(x[..., 4:])
    out = np.zeros(x.shape[:-1] + (8, 8))
    out[..., :4, :4] = hp
    out[..., 4:, 4:] = hp
    out[..., 4:, :4] = hd
    return out


def vec3(q):
    """Imaginary part of a quaternion as a 3-vector."""
    return _arr(q, 4, "vec3")[..., 1:]


def vec4(q):
    return _arr(q, 4, "vec4").copy()


def vec8(x):
    return _arr(x, 8, "vec8").copy()


def pure(v):
    """Pure quaternion ``[0, v]`` of a 3-vector ``(..., 3)``."""
    v = _arr(v, 3, "pure")
    return np.concatenate([np.zeros(v.shape[:-1] + (1,)), v], axis=-1)


_SKEW_IDX = np.array([0, 2, 1, 2, 0, 0, 1, 0, 0])
_SKEW_SGN = np.array([0.0, -1.0, 1.0, 1.0, 0.0, -1.0, -1.0, 1.0, 0.0])


def skew(v):
    """Cross-product matrix ``[v]x`` with ``[v]x u = v x u``; ``(..., 3) -> (..., 3, 3)``."""
    v = _arr(v, 3, "skew")
    return (v[..., _SKEW_IDX] * _SKEW_SGN).reshape(v.shape[:-1] + (3, 3))


# ------------------------------------------------------------------------------ log / exp
def _rot_half_angle_and_sinc(r):
    """theta = atan2(|v|, w) (= acos(w) for unit r) and theta / sin(theta) (-> 1 at 0)."""
    s = np.linalg.norm(r[..., 1:], axis=-1)
    theta = np.arctan2(s, r[..., 0])
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.where(s > 1e-12, theta / np.where(s > 1e-12, s, 1.0), 1.0 + theta * theta / 6.0)
    return theta, f


def quat_log(r):
    """Log of a unit quaternion: pure ``[0, theta n]`` with ``theta = acos(w)`` in ``[0, pi]``.

    At ``w = -1`` (theta = pi) the axis is undefined and the result has a zero imaginary part.
    """
    r = _arr(r, 4, "quat_log")
    _, f = _rot_half_angle_and_sinc(r)
    out = np.zeros(r.shape)
    out[..., 1:] = f[..., None] * r[..., 1:]
    return out


def quat_exp(p):
    """Exp of a pure quaternion ``[0, phi]``: ``cos|phi| + sin|phi| phi/|phi|``."""
    p = _arr(p, 4, "quat_exp")
    if np.any(np.abs(p[..., 0]) > 1e-12):
        raise ValueError("quat_exp: argument must be a pure quaternion (real part 0)")
    phi = np.linalg.norm(p[..., 1:], axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        sinc = np.where(phi > 1e-12, np.sin(phi) / np.where(phi > 1e-12, phi, 1.0),
                        1.0 - phi * phi / 6.0)
    out = np.empty(p.shape)
    out[..., 0] = np.cos(phi)
    out[..., 1:] = sinc[..., None] * p[..., 1:]
    return out


def dq_log(x):
    """DQ Robotics log of a unit dual quaternion: ``theta n + eps t/2`` (8-vector, pure parts)."""
    x = _arr(x, 8, "dq_log")
    out = np.zeros(x.shape)
    out[..., :4] = quat_log(x[..., :4])
    out[..., 5:] = 0.5 * translation(x)
    return out


def dq_exp(y):
    """Inverse of :func:`dq_log`: ``exp(p + eps d) = r + eps d r`` with ``r = exp(p)``."""
    y = _arr(y, 8, "dq_exp")
    if np.any(np.abs(y[..., 4]) > 1e-12):
        raise ValueError("dq_exp: dual part must be a pure quaternion (real part 0)")
    r = quat_exp(y[..., :4])
    return np.concatenate([r, quat_mul(y[..., 4:], r)], axis=-1)


def dq_pow(x, a):
    """``x^a = exp(a log x)`` (DQ Robotics ``pow``)."""
    return dq_exp(a * dq_log(x))


def quat_sqrt(r):
    """``exp(log(r)/2)`` in closed form: ``[c, v/(2c)]`` with ``c = sqrt((1+w)/2)`` (unit ``r``).

    Undefined at ``w = -1``; raises ValueError there.
    """
    r = _arr(r, 4, "quat_sqrt")
    c2 = 0.5 * (1.0 + r[..., 0])
    if np.any(c2 <= 1e-15):
        raise ValueError("quat_sqrt: rotation part has w = -1 (square root undefined)")
    c = np.sqrt(c2)
    out = np.empty(r.shape)
    out[..., 0] = c
    out[..., 1:] = r[..., 1:] / (2.0 * c[..., None])
    return out


def dq_sqrt(x):
    """``x^(1/2) = exp(log(x)/2)``: rotation ``quat_sqrt(P(x))``, translation ``t/2``.

    Because DQ Robotics' log keeps rotation and translation apart, ``sqrt(x) sqrt(x)`` equals ``x``
    only when the translation is parallel to the rotation axis (or either is zero); in general the
    square has rotation ``P(x)`` but a different translation.  This is the definition the paper's
    (39) uses (through DQ Robotics): it puts the absolute position at the midpoint of the hands.
    """
    x = _arr(x, 8, "dq_sqrt")
    s = quat_sqrt(x[..., :4])
    t = translation(x)
    return np.concatenate([s, 0.25 * quat_mul(pure(t), s)], axis=-1)


# ------------------------------------------------------------------- poses and conversions
def translation(x):
    """Translation 3-vector of a unit dual quaternion: ``vec3(2 D P*)``."""
    x = _arr(x, 8, "translation")
    return 2.0 * quat_mul(x[..., 4:], quat_conj(x[..., :4]))[..., 1:]


def rotation(x):
    """Rotation (unit quaternion) of a unit dual quaternion: ``P(x)``."""
    return _arr(x, 8, "rotation")[..., :4].copy()


def rotation_angle(r):
    """Rotation angle ``2 acos(w)`` in ``[0, 2 pi]`` of a unit quaternion (DQ Robotics)."""
    r = _arr(r, 4, "rotation_angle")
    return 2.0 * np.arctan2(np.linalg.norm(r[..., 1:], axis=-1), r[..., 0])


def rotation_axis(r):
    """Unit rotation axis (3-vector) of a unit quaternion; ``(0, 0, 1)`` for the identity."""
    r = _arr(r, 4, "rotation_axis")
    s = np.linalg.norm(r[..., 1:], axis=-1, keepdims=True)
    ok = s > 1e-12
    return np.where(ok, r[..., 1:] / np.where(ok, s, 1.0), np.array([0.0, 0.0, 1.0]))


def quat_from_rotmat(R):
    """Unit quaternion ``[w,x,y,z]`` (with ``w >= 0``) of rotation matrices ``(..., 3, 3)``."""
    R = np.asarray(R, dtype=float)
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"quat_from_rotmat: expected (..., 3, 3), got {R.shape}")
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    # Four candidate (unnormalised) quaternions; pick the best-conditioned one per element.
    cands = np.stack([
        np.stack([1 + m00 + m11 + m22, R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                  R[..., 1, 0] - R[..., 0, 1]], -1),
        np.stack([R[..., 2, 1] - R[..., 1, 2], 1 + m00 - m11 - m22, R[..., 0, 1] + R[..., 1, 0],
                  R[..., 0, 2] + R[..., 2, 0]], -1),
        np.stack([R[..., 0, 2] - R[..., 2, 0], R[..., 0, 1] + R[..., 1, 0], 1 - m00 + m11 - m22,
                  R[..., 1, 2] + R[..., 2, 1]], -1),
        np.stack([R[..., 1, 0] - R[..., 0, 1], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1],
                  1 - m00 - m11 + m22], -1),
    ], -2)
    diag = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22,
                     1 - m00 - m11 + m22], -1)
    k = np.argmax(diag, axis=-1)
    q = np.take_along_axis(cands, k[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def rotmat_from_quat(r):
    """Rotation matrix ``(..., 3, 3)`` of a unit quaternion."""
    r = _arr(r, 4, "rotmat_from_quat")
    w, x, y, z = r[..., 0], r[..., 1], r[..., 2], r[..., 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def pose(rot, t):
    """Unit dual quaternion ``r + eps t r / 2`` from a rotation (quaternion ``(..., 4)`` or matrix
    ``(..., 3, 3)``) and a translation ``(..., 3)``."""
    rot = np.asarray(rot, dtype=float)
    if rot.ndim >= 2 and rot.shape[-2:] == (3, 3):
        r = quat_from_rotmat(rot)
    else:
        r = _arr(rot, 4, "pose rotation")
        n = np.linalg.norm(r, axis=-1)
        if np.any(np.abs(n - 1.0) > 1e-6):
            raise ValueError(f"pose: rotation quaternion is not unit (norm {n})")
    t = _arr(t, 3, "pose translation")
    batch = np.broadcast_shapes(r.shape[:-1], t.shape[:-1])
    r = np.broadcast_to(r, batch + (4,))
    t = np.broadcast_to(t, batch + (3,))
    return np.concatenate([r, 0.5 * quat_mul(pure(t), r)], axis=-1)


def to_homogeneous(x):
    """4x4 homogeneous transform(s) of unit dual quaternion(s)."""
    x = _arr(x, 8, "to_homogeneous")
    out = np.zeros(x.shape[:-1] + (4, 4))
    out[..., :3, :3] = rotmat_from_quat(x[..., :4])
    out[..., :3, 3] = translation(x)
    out[..., 3, 3] = 1.0
    return out


def from_homogeneous(T):
    """Unit dual quaternion (``w >= 0``) of 4x4 homogeneous transform(s)."""
    T = np.asarray(T, dtype=float)
    if T.shape[-2:] != (4, 4):
        raise ValueError(f"from_homogeneous: expected (..., 4, 4), got {T.shape}")
    return pose(T[..., :3, :3], T[..., :3, 3])


def plucker_line(direction, point):
    """Pluecker line ``l + eps (p x l)`` (8-vector) through ``point`` along unit ``direction``."""
    l = _arr(direction, 3, "plucker_line direction")
    p = _arr(point, 3, "plucker_line point")
    n = np.linalg.norm(l, axis=-1)
    if np.any(np.abs(n - 1.0) > 1e-9):
        raise ValueError(f"plucker_line: direction must be a unit vector (norm {n})")
    return np.concatenate([pure(l), pure(np.cross(p, l))], axis=-1)


def line_from_pose(x, axis=2):
    """Pluecker line of the frame axis ``axis`` (0=x, 1=y, 2=z) of pose ``x``, in the reference
    frame of ``x``: direction ``r e_axis r*``, through the frame origin."""
    x = _arr(x, 8, "line_from_pose")
    R = rotmat_from_quat(x[..., :4])
    return plucker_line(R[..., :, axis], translation(x))


def is_unit(x, tol=1e-9):
    """True where ``x`` (``(..., 8)``) is a unit dual quaternion: ``|P| = 1`` and ``P . D = 0``."""
    x = _arr(x, 8, "is_unit")
    return (np.abs(np.linalg.norm(x[..., :4], axis=-1) - 1.0) < tol) & (
        np.abs(np.sum(x[..., :4] * x[..., 4:], axis=-1)) < tol)


def random_unit_quat(rng, size=()):
    """Uniformly random unit quaternions (either sign of w)."""
    shape = (size,) if isinstance(size, (int, np.integer)) else tuple(size)
    q = rng.normal(size=shape + (4,))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def random_unit_dq(rng, size=(), scale=1.0):
    """Random unit dual quaternions with translation components ~ N(0, scale)."""
    r = random_unit_quat(rng, size)
    t = scale * rng.normal(size=r.shape[:-1] + (3,))
    return np.concatenate([r, 0.5 * quat_mul(pure(t), r)], axis=-1)
