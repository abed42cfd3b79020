"""Cooperative dual task space (paper §V) for the two Pandas, plain numpy.

Conventions (binding; see also docs/kinematics.md)
--------------------------------------------------------
* Joint vector ``q = [q_left(7), q_right(7)]``; robot 1 = left arm, robot 2 = right arm.  Every
  x14 Jacobian has its columns in this order.
* Poses are unit dual quaternions ``[P; D]`` (``[w,x,y,z]`` quaternions), ``x = r + eps t r / 2``,
  with the sign DQ Robotics' ``DQ_SerialManipulatorMDH.fkm`` gives (see panda_kinematics).
* Relative pose (38): ``x_r = x2* x1`` -- the left EE pose expressed in the right EE frame.
  Its translation ``t_r`` and angular velocity ``w_r`` are in right-EE (frame 2) axes.
* Absolute pose (39): ``x_a = x2 x_r^(1/2)`` with DQ Robotics' ``x^(1/2) = exp(log(x)/2)``.
  Hence ``p_a`` is exactly the midpoint of the two EE positions, and ``r_a = r2 sqrt(r_r)`` with
  ``sqrt([w, v]) = [c, v/(2c)]``, ``c = sqrt((1+w)/2)`` (undefined only at ``w_r = -1``).
* Geometric quantities (``p_a``, ``J_pa``, ``J_wa``, ``R_a``) are in **world** axes.
* Dual-quaternion Jacobians map ``qdot`` to ``d vec8(x)/dt`` (DQ Robotics' convention).

Jacobians provided by :class:`Cdts`
----------------------------------
* ``Jr`` (8x14) exact ``d vec8(x_r)/dq``; equals (41) ``[H+(x2*) J_x1, H-(x1) C8 J_x2]`` and DQ
  Robotics' ``relative_pose_jacobian``.
* ``Ja`` (8x14) the **exact** ``d vec8(x_a)/dq`` (matches finite differences).
* ``Ja_dqrobotics`` (8x14) the paper's (42) / DQ Robotics' ``absolute_pose_jacobian``.  (42) takes
  ``d sqrt(r_r) = 1/2 H-(sqrt(r_r)*) d r_r``, which is exact only while the relative rotation axis
  does not turn; it is equivalent to an absolute angular velocity ``(w1 + w2)/2``.  It equals
  ``Ja`` for every ``qdot`` that keeps the relative pose fixed (``Jr qdot = 0``).
* ``J_wa`` (3x14) exact absolute angular velocity (world):
  ``w_a = (w1 + w2)/2 - (u x (w1 - w2))/2`` with ``u = R2 vec3(s)/w(s)``, ``s = sqrt(r_r)``;
  ``J_wa_mean = [J_w1, J_w2]/2`` is the DQ Robotics-equivalent one.
* ``J_pa`` (3x14) = ``[J_v1, J_v2]/2``: world velocity of the absolute point.
* ``J_wr`` (3x14) relative angular velocity ``R2^T (w1 - w2)`` (frame 2 axes), ``J_tr`` (3x14)
  ``d t_r/dq`` (frame 2 axes).
* Translation Jacobians (43) as 4-row quaternion Jacobians: :func:`translation_jacobian`.

Tilt (paper §V-D and the authors' code, docs/authors-code.md)
-------------------------------------------------------------
* **Code variant** (what the authors' controller does, used by default): ``l = r_a* k r_a`` =
  ``R_a^T e_z``, the world vertical seen from the absolute frame, ``Cdts.tilt_l`` and
  ``Cdts.J_tilt_l`` = ``R_a^T [e_z]x J_wa`` (3x14).  Keeping ``l`` at its start value limits the tray
  tilt and leaves yaw about the world vertical free.
* **Paper variant** (46)-(47): ``l_z = r_a k r_a*`` = ``R_a e_z``, the absolute frame's z axis in
  world, with its Pluecker line ``l_z + eps (p_a x l_z)``; :meth:`Cdts.paper_tilt_line` returns
  ``(l_z, m_z, J_lz)`` with ``J_lz = -[l_z]x J_wa``.  For this grasp the absolute z axis is
  horizontal, so fixing it also fixes yaw.
* The authors' code builds its tilt Jacobian from DQ Robotics' absolute Jacobian, i.e. from
  ``J_wa_mean``: that version is ``Cdts.J_tilt_l_dqrobotics``.

Sign of the absolute frame: x_r and -x_r are the same relative pose but have different square
roots (absolute frames 180 deg apart about the relative axis).  We follow DQ Robotics (no sign
normalisation, continuous in q).  At the start joints w(x_r) = -0.1615, which gives a different
absolute orientation / tilt reference than the authors' numbers (docs/authors-code.md; those belong to
-x_r); the absolute position is the same.  See docs/kinematics.md.
* Error primitive (48): :func:`tilt_error` ``f = |l_d - l|^2``, ``J_f = -2 (l_d - l)^T J_l``.
"""
from __future__ import annotations

import math

import numpy as np

from . import dq as _dq
from .panda_kinematics import LEFT_BASE, RIGHT_BASE, ArmKinematics, PandaChain, panda_kinematics
from .robot import N_JOINTS, Q_MAX, Q_MIN

__all__ = [
    "Cdts", "CdtsEvaluator", "evaluate_cdts", "relative_pose", "absolute_pose",
    "relative_pose_jacobian", "absolute_pose_jacobian_dqrobotics", "translation_jacobian",
    "distance_jacobian", "paper_tilt_line_jacobian", "code_tilt_line_jacobian", "tilt_error",
    "tilt_angle", "joint_limit_primitive", "Q_MID14", "Q_MIN14", "Q_MAX14",
    "min_singular_value_primitive",
]

Q_MIN14 = np.concatenate([Q_MIN, Q_MIN])
Q_MAX14 = np.concatenate([Q_MAX, Q_MAX])
Q_MID14 = 0.5 * (Q_MIN14 + Q_MAX14)
_K = np.array([0.0, 0.0, 0.0, 1.0])                 # quaternion k

_SIGN14 = np.concatenate([np.ones(N_JOINTS), -np.ones(N_JOINTS)])
# 1/2 H-(x) restricted to the pure columns (1,2,3 | 5,6,7):  vec8(dx) = Hs @ [w; v0]
_HM8_IDX = np.zeros((8, 8), dtype=int)
_HM8_SGN = np.zeros((8, 8))
for _i in range(4):
    for _j in range(4):
        _HM8_IDX[_i, _j] = _dq._HP_IDX[_i, _j]
        _HM8_SGN[_i, _j] = _dq._HM_SGN[_i, _j]
        _HM8_IDX[4 + _i, 4 + _j] = _dq._HP_IDX[_i, _j]
        _HM8_SGN[4 + _i, 4 + _j] = _dq._HM_SGN[_i, _j]
        _HM8_IDX[4 + _i, _j] = 4 + _dq._HP_IDX[_i, _j]
        _HM8_SGN[4 + _i, _j] = _dq._HM_SGN[_i, _j]
_PURE_COLS = np.array([1, 2, 3, 5, 6, 7])
_HS_IDX = _HM8_IDX[:, _PURE_COLS]
_HS_SGN = 0.5 * _HM8_SGN[:, _PURE_COLS]


def _half_haminus8_pure(x):
    """(8, 6): 1/2 H-(x)[:, pure columns]; ``vec8(1/2 xi x) = this @ [w; v0]``."""
    return x[_HS_IDX] * _HS_SGN


class Cdts:
    """Cooperative dual task space at one joint vector (result of :func:`evaluate_cdts`).

    Attributes computed every call (the 1 kHz path): ``xr`` (8), ``Jr`` (8x14), ``xa`` (8),
    ``R_a`` (3x3), ``p_a`` (3), ``J_pa`` (3x14), ``J_wa`` (3x14, exact), ``tilt_l`` (3) = R_a^T e_z
    and ``J_tilt_l`` (3x14) (code variant, see module doc), ``q`` (14, a copy).
    Cheap views (properties): ``r_r``, ``r_a`` (4), ``t_r`` (3, frame-2 axes), ``p1``, ``p2`` (3)
    EE positions, ``J_w`` = [J_w1, J_w2], ``J_v`` = [J_v1, J_v2] (3x14, each arm's own columns),
    ``J_wr`` (3x14, frame-2 axes).
    Lazy (computed on first access, cached): ``x1``, ``x2``, ``arms`` (:class:`ArmKinematics`,
    batch 2: per-arm pose Jacobians ``J_x`` and 4x4 transforms ``T``), ``Ja``, ``Ja_dqrobotics``,
    ``J_wa_mean``, ``J_g`` ([J_wa; J_pa]), ``J_tr``, ``J_absolute_distance``,
    ``J_relative_distance``, :meth:`paper_tilt_line`.
    The arrays are read-only (they share memory); copy before modifying.
    """

    __slots__ = ("q", "bases", "xr", "Jr", "xa", "R_a", "p_a", "J_pa", "J_wa", "tilt_l",
                 "J_tilt_l", "_V", "_J", "_cache")

    # -- cheap views of the value vector / Jacobian stack ------------------------------------
    @property
    def r_r(self) -> np.ndarray:
        return self._V[0:4]

    @property
    def r_a(self) -> np.ndarray:
        return self._V[8:12]

    @property
    def t_r(self) -> np.ndarray:
        return self._V[_V_TR]

    @property
    def p1(self) -> np.ndarray:
        return self._V[_V_P1]

    @property
    def p2(self) -> np.ndarray:
        return self._V[_V_P2]

    @property
    def J_w(self) -> np.ndarray:
        return self._J[0:3]

    @property
    def J_v(self) -> np.ndarray:
        return self._J[3:6]

    @property
    def J_wr(self) -> np.ndarray:
        return self._J[6:9]

    # -- lazy extras ---------------------------------------------------------------------------
    def _cached(self, key, fn):
        c = self._cache
        if key not in c:
            c[key] = fn()
        return c[key]

    @property
    def arms(self) -> ArmKinematics:
        """Per-arm kinematics (batch of 2: index 0 left, 1 right), recomputed on first access."""
        return self._cached("arms", lambda: panda_kinematics(self.q.reshape(2, N_JOINTS),
                                                             self.bases))

    @property
    def x1(self) -> np.ndarray:
        """Left EE pose (8)."""
        return self.arms.x[0]

    @property
    def x2(self) -> np.ndarray:
        """Right EE pose (8)."""
        return self.arms.x[1]

    @property
    def J_wa_mean(self) -> np.ndarray:
        """(J_w1 + J_w2)/2 as [J_w1, J_w2]/2 (3x14): DQ Robotics' / (42)'s angular velocity."""
        return 0.5 * self.J_w

    @property
    def Ja(self) -> np.ndarray:
        """Exact absolute pose Jacobian d vec8(x_a)/dq (8x14)."""
        return self._cached("Ja", lambda: _pose_jacobian_from_twist(self.xa, self.p_a, self.J_wa,
                                                                    self.J_pa))

    @property
    def Ja_dqrobotics(self) -> np.ndarray:
        """Paper (42) / DQ Robotics ``absolute_pose_jacobian`` (8x14)."""
        return self._cached("Ja_dqr", lambda: _pose_jacobian_from_twist(
            self.xa, self.p_a, self.J_wa_mean, self.J_pa))

    @property
    def J_tr(self) -> np.ndarray:
        """d t_r / dq (3x14), t_r = R2^T (p1 - p2) in frame-2 axes:
        R2^T [J_v1, -J_v2 + (p1 - p2) x J_w2]."""
        def f():
            lin = self.J_v * _SIGN14
            lin[:, N_JOINTS:] += _dq.skew(self.p1 - self.p2) @ self.J_w[:, N_JOINTS:]
            return self.arms.R[1].T @ lin
        return self._cached("J_tr", f)

    @property
    def J_tilt_l_dqrobotics(self) -> np.ndarray:
        """R_a^T [e_z]x J_wa_mean (3x14): the code's tilt Jacobian as built from DQ Robotics'
        absolute pose Jacobian (equals J_tilt_l while the relative pose is held)."""
        return self._cached("J_tilt_dqr", lambda: np.dot(self._V[_V_EZ].reshape(3, 3),
                                                         self.J_wa_mean))

    @property
    def J_g(self) -> np.ndarray:
        """(6x14) geometric Jacobian of the absolute frame: [J_wa; J_pa] (world axes)."""
        return np.vstack([self.J_wa, self.J_pa])

    @property
    def J_absolute_distance(self) -> np.ndarray:
        """(44) for the absolute position: d |p_a|^2 / dq = 2 p_a^T J_pa (14,)."""
        return 2.0 * self.p_a @ self.J_pa

    @property
    def J_relative_distance(self) -> np.ndarray:
        """(44) for the relative translation: d |t_r|^2 / dq = 2 t_r^T J_tr (14,)."""
        return 2.0 * self.t_r @ self.J_tr

    def paper_tilt_line(self):
        """Paper (46)-(47): ``(l_z, m_z, J_lz)``: absolute z axis ``R_a e_z`` in world, its moment
        ``p_a x l_z`` and ``J_lz = d l_z/dq = -[l_z]x J_wa`` (3x14)."""
        lz = self.R_a[:, 2].copy()
        return lz, _dq.skew(self.p_a) @ lz, -_dq.skew(lz) @ self.J_wa

    def __repr__(self):
        return (f"Cdts(p_a={self.p_a}, xr={self.xr}, xa={self.xa})")


_SKEW_IDX = np.array([0, 2, 1, 2, 0, 0, 1, 0, 0])
_SKEW_SGN = np.array([0.0, -1.0, 1.0, 1.0, 0.0, -1.0, -1.0, 1.0, 0.0])


def _pose_jacobian_from_twist(x, p, J_w, J_p):
    """d vec8(x)/dq for a unit DQ with translation p, given angular-velocity and point-velocity
    Jacobians (world): vec8(dx) = 1/2 H-(x) vec8(w + eps (pdot + p x w))."""
    tw = np.empty((6, J_w.shape[1]))
    tw[0:3] = J_w
    tw[3:6] = J_p
    tw[3:6] += np.matmul((p[_SKEW_IDX] * _SKEW_SGN).reshape(3, 3), J_w)
    return np.matmul(_half_haminus8_pure(x), tw)


# ---------------------------------------------------------------------------- fast path
# Value vector V (python floats -> one np.array per evaluation); slices:
_V_XR, _V_XA, _V_RA, _V_P1, _V_P2, _V_TR, _V_PA, _V_EZ = (
    slice(0, 8), slice(8, 16), slice(16, 25), slice(25, 28), slice(28, 31), slice(31, 34),
    slice(34, 37), slice(37, 46))
_V_TILT = slice(22, 25)            # last row of R_a = R_a^T e_z
_V_R2T, _V_R2TP2, _V_HU, _V_ONE = 46, 55, 64, 67
_NV = 68
# flat indices into the last chain block (2 arms x 100): r (4), R (9), [p]x R (9) per arm
_LAST_IDX = np.array([b * 100 + i for b in range(2) for i in
                      [66, 76, 86, 96, 0, 1, 2, 10, 11, 12, 20, 21, 22,
                       30, 31, 32, 40, 41, 42, 50, 51, 52]])
# skew: [v]x[i, j] = sign * v[index]
_SK = {(0, 1): (2, -1.0), (0, 2): (1, 1.0), (1, 0): (2, 1.0), (1, 2): (0, -1.0),
       (2, 0): (1, -1.0), (2, 1): (0, 1.0)}


def _coef_tables():
    """Coefficients (per arm, 18 x 6) mapping each joint's twist column [z; o x z] to the
    columns of J_w, J_v, w_r, v0_r, J_wa, J_pa (3 rows each): C[b] = V[IDX[b]] * SGN[b]."""
    idx = np.full((2, 18, 6), _V_ONE)
    sgn = np.zeros((2, 18, 6))
    for b, s in ((0, 1.0), (1, -1.0)):
        pb = 25 if b == 0 else 28
        for i in range(3):
            idx[b, i, i], sgn[b, i, i] = _V_ONE, 1.0                       # J_w = z
            idx[b, 3 + i, 3 + i], sgn[b, 3 + i, 3 + i] = _V_ONE, 1.0       # J_v = m - [p_b]x z
            idx[b, 15 + i, 3 + i], sgn[b, 15 + i, 3 + i] = _V_ONE, 0.5     # J_pa = J_v / 2
            idx[b, 12 + i, i], sgn[b, 12 + i, i] = _V_ONE, 0.5             # J_wa = z/2 - s[u/2]x z
            for j in range(3):
                idx[b, 6 + i, j], sgn[b, 6 + i, j] = _V_R2T + 3 * i + j, s           # w_r
                idx[b, 9 + i, j], sgn[b, 9 + i, j] = _V_R2TP2 + 3 * i + j, -s        # v0_r
                idx[b, 9 + i, 3 + j], sgn[b, 9 + i, 3 + j] = _V_R2T + 3 * i + j, s
                if (i, j) in _SK:
                    k, sg = _SK[(i, j)]
                    idx[b, 3 + i, j], sgn[b, 3 + i, j] = pb + k, -sg
                    idx[b, 15 + i, j], sgn[b, 15 + i, j] = pb + k, -0.5 * sg
                    idx[b, 12 + i, j], sgn[b, 12 + i, j] = _V_HU + k, -s * sg
    return idx, sgn


_COEF_IDX, _COEF_SGN = _coef_tables()


class CdtsEvaluator:
    """Evaluates the CDTS for the dual-arm set-up (bases fixed at construction).

    Holds scratch buffers (not state): one evaluator must not be used from two threads at once.
    The returned :class:`Cdts` owns its arrays (nothing aliases the scratch buffers).
    """

    def __init__(self, left_base=LEFT_BASE, right_base=RIGHT_BASE):
        pc = PandaChain([left_base, right_base])
        self.bases = pc.bases
        self._S, self._shift, self._basis = pc._S, pc._shift, pc._basis
        n = N_JOINTS
        self._k = np.empty(n * 2 * 5)
        self._K = self._k.reshape(n, 2, 1, 5)
        self._links_flat = np.empty((n, 2, 1, 100))
        links = self._links_flat.reshape(n, 2, 10, 10)
        self._chain = np.empty((n, 2, 10, 10))
        self._Mv = [links[i] for i in range(n)]
        self._Cv = [self._chain[i] for i in range(n)]
        self._last_flat = self._chain[n - 1].reshape(-1)
        self._tw = self._chain[:, :, 0:6, 2].transpose(1, 2, 0)       # (2, 6, 7) view

    def __call__(self, q) -> Cdts:
        return self.evaluate(q)

    def evaluate(self, q) -> Cdts:
        q = np.array(q, dtype=float)                 # own copy (kept in the result)
        if q.shape != (14,):
            raise ValueError(f"evaluate_cdts: q must have shape (14,) = [q_left(7), q_right(7)], "
                             f"got {q.shape}")
        if not math.isfinite(float(np.dot(q, q))):
            raise ValueError(f"evaluate_cdts: joint positions contain NaN/inf: {q}")
        # --- both arms: world prefix blocks diag(Ad(X_W,i), H+(r_W,i)) -----------------------
        k = self._k
        np.dot(q, self._S, out=k)
        np.subtract(k, self._shift, out=k)
        np.cos(k, out=k)
        np.matmul(self._K, self._basis, out=self._links_flat)
        # prefix products, sequential (fewer small products than a parallel scan)
        M, C = self._Mv, self._Cv
        np.copyto(C[0], M[0])           # the first prefix product is the first link (base folded)
        for i in range(1, N_JOINTS):
            np.matmul(C[i - 1], M[i], out=C[i])
        (a0, a1, a2, a3, e00, e01, e02, e10, e11, e12, e20, e21, e22,
         f00, f01, f02, f10, f11, f12, f20, f21, f22,
         b0, b1, b2, b3, m00, m01, m02, m10, m11, m12, m20, m21, m22,
         g00, g01, g02, g10, g11, g12, g20, g21, g22) = self._last_flat[_LAST_IDX].tolist()

        # --- scalar part (python floats) -----------------------------------------------------
        # EE positions from [p]x = (Ad lower-left) R^T
        p1x = f20 * e10 + f21 * e11 + f22 * e12
        p1y = f00 * e20 + f01 * e21 + f02 * e22
        p1z = f10 * e00 + f11 * e01 + f12 * e02
        p2x = g20 * m10 + g21 * m11 + g22 * m12
        p2y = g00 * m20 + g01 * m21 + g02 * m22
        p2z = g10 * m00 + g11 * m01 + g12 * m02
        # relative rotation r_r = r2* r1
        w = b0 * a0 + b1 * a1 + b2 * a2 + b3 * a3
        x = b0 * a1 - b1 * a0 - b2 * a3 + b3 * a2
        y = b0 * a2 + b1 * a3 - b2 * a0 - b3 * a1
        z = b0 * a3 - b1 * a2 + b2 * a1 - b3 * a0
        # relative translation t_r = R2^T (p1 - p2)
        dx, dy, dz = p1x - p2x, p1y - p2y, p1z - p2z
        tx = m00 * dx + m10 * dy + m20 * dz
        ty = m01 * dx + m11 * dy + m21 * dz
        tz = m02 * dx + m12 * dy + m22 * dz
        # sqrt(r_r) = [c, v / (2c)]
        c2 = 0.5 * (1.0 + w)
        if c2 <= 1e-12:
            raise ValueError("evaluate_cdts: relative rotation is 360 deg (w = -1): the absolute "
                             "pose x2 x_r^(1/2) is undefined")
        c = math.sqrt(c2)
        h = 0.5 / c
        s0, s1, s2, s3 = c, x * h, y * h, z * h
        # r_a = r2 s
        ra0 = b0 * s0 - b1 * s1 - b2 * s2 - b3 * s3
        ra1 = b0 * s1 + b1 * s0 + b2 * s3 - b3 * s2
        ra2 = b0 * s2 - b1 * s3 + b2 * s0 + b3 * s1
        ra3 = b0 * s3 + b1 * s2 - b2 * s1 + b3 * s0
        pax, pay, paz = 0.5 * (p1x + p2x), 0.5 * (p1y + p2y), 0.5 * (p1z + p2z)
        # R_a
        n00 = 1 - 2 * (ra2 * ra2 + ra3 * ra3)
        n01 = 2 * (ra1 * ra2 - ra0 * ra3)
        n02 = 2 * (ra1 * ra3 + ra0 * ra2)
        n10 = 2 * (ra1 * ra2 + ra0 * ra3)
        n11 = 1 - 2 * (ra1 * ra1 + ra3 * ra3)
        n12 = 2 * (ra2 * ra3 - ra0 * ra1)
        # u = R2 (vec3(s) / w(s)) in world; half of it enters w_a
        ux, uy, uz = s1 / s0, s2 / s0, s3 / s0
        V = np.fromiter([
            # xr = [r_r; 1/2 t_r r_r]
            w, x, y, z,
            0.5 * (-tx * x - ty * y - tz * z), 0.5 * (tx * w + ty * z - tz * y),
            0.5 * (-tx * z + ty * w + tz * x), 0.5 * (tx * y - ty * x + tz * w),
            # xa = [r_a; 1/2 p_a r_a]
            ra0, ra1, ra2, ra3,
            0.5 * (-pax * ra1 - pay * ra2 - paz * ra3), 0.5 * (pax * ra0 + pay * ra3 - paz * ra2),
            0.5 * (-pax * ra3 + pay * ra0 + paz * ra1), 0.5 * (pax * ra2 - pay * ra1 + paz * ra0),
            # R_a (last row = R_a^T e_z, the code's tilt line)
            n00, n01, n02, n10, n11, n12, 2 * (ra1 * ra3 - ra0 * ra2), 2 * (ra2 * ra3 + ra0 * ra1),
            1 - 2 * (ra1 * ra1 + ra2 * ra2),
            p1x, p1y, p1z, p2x, p2y, p2z, tx, ty, tz, pax, pay, paz,
            # R_a^T [e_z]x: row i = (R_a[1, i], -R_a[0, i], 0)
            n10, -n00, 0.0, n11, -n01, 0.0, n12, -n02, 0.0,
            # R2^T
            m00, m10, m20, m01, m11, m21, m02, m12, m22,
            # R2^T [p2]x
            m10 * p2z - m20 * p2y, -m00 * p2z + m20 * p2x, m00 * p2y - m10 * p2x,
            m11 * p2z - m21 * p2y, -m01 * p2z + m21 * p2x, m01 * p2y - m11 * p2x,
            m12 * p2z - m22 * p2y, -m02 * p2z + m22 * p2x, m02 * p2y - m12 * p2x,
            # u/2 (world)
            0.5 * (m00 * ux + m01 * uy + m02 * uz), 0.5 * (m10 * ux + m11 * uy + m12 * uz),
            0.5 * (m20 * ux + m21 * uy + m22 * uz),
            1.0], float, _NV)

        # --- Jacobians: one batched matmul maps each joint's twist [z; o x z] to all columns --
        #  rows: J_w | J_v | w_r = R2^T (w1 - w2) | v0_r = R2^T (v0_1 - v0_2 - p2 x (w1 - w2)) |
        #        J_wa = (w1 + w2)/2 - (u/2) x (w1 - w2) | J_pa = (v1 + v2)/2
        G = np.matmul(V[_COEF_IDX] * _COEF_SGN, self._tw)           # (2, 18, 7)
        J = G.transpose(1, 0, 2).reshape(18, 2 * N_JOINTS)
        rel = J[6:12]
        J_wa = J[12:15]

        Jr = np.dot(V[_HS_IDX] * _HS_SGN, rel)
        J_tilt = np.dot(V[_V_EZ].reshape(3, 3), J_wa)
        V.flags.writeable = False
        J.flags.writeable = False
        q.flags.writeable = False
        out = Cdts.__new__(Cdts)
        out.q = q
        out.bases = self.bases
        out._V = V
        out._J = J
        out.xr = V[_V_XR]
        out.Jr = Jr
        out.xa = V[_V_XA]
        out.R_a = V[_V_RA].reshape(3, 3)
        out.p_a = V[_V_PA]
        out.J_pa = J[15:18]
        out.J_wa = J_wa
        out.tilt_l = V[_V_TILT]
        out.J_tilt_l = J_tilt
        out._cache = {}
        return out


_DEFAULT_EVALUATOR: CdtsEvaluator | None = None


def evaluate_cdts(q, evaluator: CdtsEvaluator | None = None) -> Cdts:
    """CDTS of the default dual-arm set-up (the authors' bases, docs/authors-code.md) at ``q`` (14,)."""
    global _DEFAULT_EVALUATOR
    if evaluator is None:
        if _DEFAULT_EVALUATOR is None:
            _DEFAULT_EVALUATOR = CdtsEvaluator()
        evaluator = _DEFAULT_EVALUATOR
    return evaluator.evaluate(q)


# ------------------------------------------------------------------------------------------
# Literal (Hamilton-operator) forms of the paper's equations.  Slower; for tests and off-line use.
def relative_pose(x1, x2):
    """(38) x_r = x2* x1."""
    return _dq.dq_mul(_dq.dq_conj(x2), x1)


def absolute_pose(x1, x2):
    """(39) x_a = x2 x_r^(1/2)."""
    return _dq.dq_mul(x2, _dq.dq_sqrt(relative_pose(x1, x2)))


def relative_pose_jacobian(x1, x2, J1, J2):
    """(41) J_r = [H+(x2*) J1, H-(x1) C8 J2] (8 x (n1+n2))."""
    return np.hstack([_dq.hamiplus8(_dq.dq_conj(x2)) @ J1, _dq.haminus8(x1) @ _dq.C8 @ J2])


def translation_jacobian(J_x, x):
    """(43) 4-row Jacobian of the translation quaternion t = 2 D P*:
    J_t = 2 H-(P*) J_D + 2 H+(D) C4 J_P (row 0 is zero)."""
    J_x = np.asarray(J_x, dtype=float)
    x = np.asarray(x, dtype=float)
    return 2.0 * _dq.haminus4(_dq.quat_conj(x[:4])) @ J_x[4:] + \
        2.0 * _dq.hamiplus4(x[4:]) @ _dq.C4 @ J_x[:4]


def absolute_pose_jacobian_dqrobotics(x1, x2, J1, J2):
    """(42) literally, as DQ Robotics' ``absolute_pose_jacobian`` computes it:
    J_a = H-(x_r^(1/2)) [0, J2] + H+(x2) J_{x_r/2} with
    J_{x_r/2} = [1/2 H-(s*) J_P(x_r); 1/4 (H-(s) J_t_r + H+(t_r) J_P(x_r/2))], s = P(x_r^(1/2))."""
    xr = relative_pose(x1, x2)
    Jr = relative_pose_jacobian(x1, x2, J1, J2)
    xs = _dq.dq_sqrt(xr)
    s = xs[:4]
    tr = _dq.pure(_dq.translation(xr))
    Jt = translation_jacobian(Jr, xr)
    Js = 0.5 * _dq.haminus4(_dq.quat_conj(s)) @ Jr[:4]
    Jsd = 0.25 * (_dq.haminus4(s) @ Jt + _dq.hamiplus4(tr) @ Js)
    n1 = np.shape(J1)[1]
    J2ext = np.hstack([np.zeros((8, n1)), J2])
    return _dq.haminus8(xs) @ J2ext + _dq.hamiplus8(x2) @ np.vstack([Js, Jsd])


def distance_jacobian(p, J_p, p_ref=None):
    """(44) gradient of the squared distance |p - p_ref|^2: 2 (p - p_ref)^T J_p.

    ``J_p`` is 3xn (or the 4-row quaternion form with a zero first row, then ``p`` may be 4)."""
    p = np.asarray(p, dtype=float)
    J_p = np.asarray(J_p, dtype=float)
    if J_p.shape[0] == 4 and p.shape[0] == 3:
        J_p = J_p[1:]
    e = p if p_ref is None else p - np.asarray(p_ref, dtype=float)
    return 2.0 * e @ J_p


def paper_tilt_line_jacobian(r, J_P):
    """(47) literally: l_z = r k r*, J_lz = H-(k r*) J_P + H+(r k) C4 J_P (4 rows).
    ``J_P`` are the first 4 rows of the pose Jacobian whose rotation is ``r``."""
    r = np.asarray(r, dtype=float)
    lz = _dq.quat_mul(_dq.quat_mul(r, _K), _dq.quat_conj(r))
    J = _dq.haminus4(_dq.quat_mul(_K, _dq.quat_conj(r))) @ J_P + \
        _dq.hamiplus4(_dq.quat_mul(r, _K)) @ _dq.C4 @ J_P
    return lz, J


def code_tilt_line_jacobian(r, J_P):
    """The authors' code (docs/authors-code.md, "Tasks and tilt"): l = r* k r,
    J_l = H-(k r) C4 J_P + H+(r* k) J_P (4 rows)."""
    r = np.asarray(r, dtype=float)
    l = _dq.quat_mul(_dq.quat_mul(_dq.quat_conj(r), _K), r)
    J = _dq.haminus4(_dq.quat_mul(_K, r)) @ _dq.C4 @ J_P + \
        _dq.hamiplus4(_dq.quat_mul(_dq.quat_conj(r), _K)) @ J_P
    return l, J


def tilt_error(l, J_l, l_desired):
    """(48): f = |l_d - l|^2 and J_f = -2 (l_d - l)^T J_l (works for 3- or 4-row forms)."""
    e = np.asarray(l_desired, dtype=float) - np.asarray(l, dtype=float)
    return float(e @ e), -2.0 * e @ np.asarray(J_l, dtype=float)


def tilt_angle(l, l_desired) -> float:
    """Angle (rad) between the unit lines' directions: acos(<l, l_d>) (clipped)."""
    c = float(np.dot(l, l_desired))
    return math.acos(min(1.0, max(-1.0, c)))


def joint_limit_primitive(q, q_min=Q_MIN14, q_max=Q_MAX14):
    """§V-E: s = 1/2 sum (q_i - q_mid,i)^2 and J_q = ds/dq = (q - q_mid)^T."""
    q = np.asarray(q, dtype=float)
    e = q - 0.5 * (np.asarray(q_min) + np.asarray(q_max))
    return 0.5 * float(e @ e), e


_TRIU7 = np.triu(np.ones((N_JOINTS, N_JOINTS)))          # [k, i]: k <= i
_STRICT_TRIU7 = np.triu(np.ones((N_JOINTS, N_JOINTS)), 1)  # [i, k]: i < k


def min_singular_value_primitive(c):
    """Table II singular-value primitive for the absolute position: ``sigma_min(J_pa)`` and its
    gradient ``d sigma_min / dq`` (14,), analytic.

    ``c`` is a :class:`Cdts` (or a joint vector, evaluated with the default evaluator).  Uses
    d sigma = u^T dJ v (u, v the singular vectors of sigma_min, assumed simple) and the serial-chain
    Hessian of the EE point velocity: dJ_v[:, i]/dq_k = z_k x J_v[:, i] for k <= i, else
    z_i x J_v[:, k] (same arm; zero across arms).  About 50 us; not needed every tick."""
    if not isinstance(c, Cdts):
        c = evaluate_cdts(c)
    U, S, Vt = np.linalg.svd(c.J_pa, full_matrices=False)
    u, v = U[:, -1], Vt[-1]
    # u . (z_k x Jv_i) = z_k . (Jv_i x u) = M[k, i] with W = Jv x u = -[u]x Jv
    W = -np.matmul(_dq.skew(u), c.J_v).reshape(3, 2, N_JOINTS).transpose(1, 0, 2)   # (2, 3, 7)
    Z = c.J_w.reshape(3, 2, N_JOINTS).transpose(1, 2, 0)                           # (2, 7, 3)
    M = np.matmul(Z, W)                                                             # (2, 7, 7)
    vb = v.reshape(2, N_JOINTS, 1)
    grad = np.matmul(M * _TRIU7, vb) + np.matmul((M * _STRICT_TRIU7).transpose(0, 2, 1), vb)
    return float(S[-1]), 0.5 * grad.reshape(-1)
