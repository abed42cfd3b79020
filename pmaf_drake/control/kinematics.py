"""Fast numpy forward kinematics of the two-Panda system for the 1 kHz controller.

A small local helper of the controller (no Drake, no dual quaternions): both arms are evaluated
together with batched 4x4 products of the modified-DH chain of :mod:`pmaf_drake.robot`
(each link Rx(alpha) Tx(a) Rz(q) Tz(d); the last d puts the frame at `panda_ee`).

`DualArmKinematics.evaluate(q14)` fills preallocated arrays with, per arm k (0 = left, 1 = right):
``R[k]`` (3x3 end-effector rotation in world), ``p[k]`` (3), and the geometric Jacobian
``Jw[k]`` / ``Jv[k]`` (3x7 each, angular / linear velocity of the end-effector in world axes).
Nothing is allocated per call except numpy temporaries.
"""
from __future__ import annotations

import numpy as np

from pmaf_drake.robot import (DH_A, DH_ALPHA, DH_D, LEFT_BASE_POSITION, LEFT_BASE_YAW, RIGHT_BASE_POSITION,
                              RIGHT_BASE_YAW)


def base_transform(xyz, yaw) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = xyz
    return T


#: Base poses (`panda_link0` in world) of the left and right arm (docs/architecture.md).
LEFT_BASE = base_transform(LEFT_BASE_POSITION, LEFT_BASE_YAW)
RIGHT_BASE = base_transform(RIGHT_BASE_POSITION, RIGHT_BASE_YAW)


def _rx_tx(alpha, a) -> np.ndarray:
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[1.0, 0.0, 0.0, a], [0.0, c, -s, 0.0], [0.0, s, c, 0.0], [0.0, 0.0, 0.0, 1.0]])


class DualArmKinematics:
    """Forward kinematics and geometric Jacobians of both arms, evaluated together.

    Both arms are chained at once as 8x8 block-diagonal transforms (one 2-D product per link),
    which is the cheapest layout for numpy on tiny matrices.  After :meth:`evaluate` the public
    arrays hold (column index = 7 * arm + joint, arm 0 = left):
    ``p`` (2, 3) end-effector positions, ``R`` (2, 3, 3) rotations, ``Jv`` (3, 14) and ``Jw`` (3, 14)
    the linear / angular geometric Jacobian of each end-effector w.r.t. its own arm's joints
    (columns 0-6 belong to the left end-effector, 7-13 to the right one).
    """

    def __init__(self, left_base: np.ndarray = LEFT_BASE, right_base: np.ndarray = RIGHT_BASE):
        M = np.stack([_rx_tx(al, a) for al, a in zip(DH_ALPHA, DH_A)])  # (7,4,4)
        # Link transform B_i(q) = M_i Rz(q_i) Tz(d_i); only its first two columns depend on q:
        # col0 = c M[:,0] + s M[:,1], col1 = -s M[:,0] + c M[:,1], col2 = M[:,2],
        # col3 = d M[:,2] + M[:,3].
        B = np.zeros((7, 8, 8))
        for a in range(2):
            blk = slice(4 * a, 4 * a + 4)
            B[:, blk, 4 * a + 2] = M[:, :, 2]
            B[:, blk, 4 * a + 3] = DH_D[:, None] * M[:, :, 2] + M[:, :, 3]
        self._B = B
        self._Bflat = B.reshape(-1)
        # flat indices of the q-dependent columns, laid out (2 cols, 4 rows, 14 = arm*7+link)
        link = np.arange(7)
        idx = np.zeros((2, 4, 14), dtype=np.intp)
        for a in range(2):
            for col in range(2):
                for r in range(4):
                    idx[col, r, 7 * a + link] = np.ravel_multi_index(
                        (link, 4 * a + r, 4 * a + col), B.shape)
        self._idx_b = idx.reshape(-1)
        M0 = np.concatenate([M[:, :, 0].T, M[:, :, 0].T], axis=1)  # (4,14)
        M1 = np.concatenate([M[:, :, 1].T, M[:, :, 1].T], axis=1)
        self._Mc = np.concatenate([M0, M1])  # multiplies cos q: col0 <- M0, col1 <- M1
        self._Ms = np.concatenate([M1, -M0])  # multiplies sin q
        T = np.zeros((8, 8, 8))  # T[0] block-diag base, T[i+1] frames of joint i (both arms)
        T[0, :4, :4] = left_base
        T[0, 4:, 4:] = right_base
        self._T = T
        self._Tflat = T.reshape(-1)
        fr = np.zeros((3, 14), dtype=np.intp)
        orig = np.zeros((3, 14), dtype=np.intp)
        pe = np.zeros((3, 14), dtype=np.intp)
        rot = np.zeros((2, 3, 3), dtype=np.intp)
        for a in range(2):
            for r in range(3):
                fr[r, 7 * a + link] = np.ravel_multi_index((link + 1, 4 * a + r, 4 * a + 2), T.shape)
                orig[r, 7 * a + link] = np.ravel_multi_index((link + 1, 4 * a + r, 4 * a + 3), T.shape)
                pe[r, 7 * a:7 * a + 7] = np.ravel_multi_index((7, 4 * a + r, 4 * a + 3), T.shape)
                for cc in range(3):
                    rot[a, r, cc] = np.ravel_multi_index((7, 4 * a + r, 4 * a + cc), T.shape)
        self._idx_z = fr
        self._idx_o = orig
        self._idx_pe = pe
        self._idx_R = rot
        self._dcol = np.concatenate([DH_D, DH_D])[None, :]
        self._i1 = np.array([1, 2, 0])
        self._i2 = np.array([2, 0, 1])
        self.R = np.zeros((2, 3, 3))
        self.p = np.zeros((2, 3))
        self.Jw = np.zeros((3, 14))
        self.Jv = np.zeros((3, 14))

    def evaluate(self, q14: np.ndarray) -> None:
        c = np.cos(q14)
        s = np.sin(q14)
        self._Bflat.put(self._idx_b, c * self._Mc + s * self._Ms)
        T = self._T
        B = self._B
        dot = np.dot
        for i in range(7):
            dot(T[i], B[i], out=T[i + 1])
        Tf = self._Tflat
        z = Tf[self._idx_z]  # joint axes (3,14)
        pe = Tf[self._idx_pe]
        d = pe - Tf[self._idx_o] + self._dcol * z  # EE minus joint-axis point
        i1, i2 = self._i1, self._i2
        np.subtract(z.take(i1, 0) * d.take(i2, 0), z.take(i2, 0) * d.take(i1, 0), out=self.Jv)
        self.Jw[:] = z
        self.R[:] = Tf[self._idx_R]
        self.p[:] = pe[:, 6::7].T


def fk_points(q14: np.ndarray, kin: DualArmKinematics | None = None):
    """Convenience: (p_left, p_right, R_left, R_right) for a 14-vector (allocates)."""
    kin = kin or DualArmKinematics()
    kin.evaluate(np.asarray(q14, float))
    return kin.p[0].copy(), kin.p[1].copy(), kin.R[0].copy(), kin.R[1].copy()
