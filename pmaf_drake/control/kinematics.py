"""Fast numpy forward kinematics of the two-Panda system for the 1 kHz controller.

A small local helper of the controller (no Drake, no dual quaternions): both arms are evaluated
together with batched 4x4 products of the modified-DH chain of docs/architecture.md
(each link Rx(alpha) Tx(a) Rz(q) Tz(d); the last d = 0.2104 puts the frame at `panda_ee`).

`DualArmKinematics.evaluate(q14)` fills preallocated arrays with, per arm k (0 = left, 1 = right):
``R[k]`` (3x3 end-effector rotation in world), ``p[k]`` (3), and the geometric Jacobian
``Jw[k]`` / ``Jv[k]`` (3x7 each, angular / linear velocity of the end-effector in world axes).
Nothing is allocated per call except numpy temporaries.
"""
from __future__ import annotations

import numpy as np

DH_D = np.array([0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.2104])
DH_A = np.array([0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088])
DH_ALPHA = np.array([0.0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2])

#: Hardware joint limits of one Panda (reference facts §1.3).
PANDA_Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
PANDA_Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])

#: Start joints of the dual-arm scenes (reference facts §1.4), [left(7), right(7)].
Q_START = np.array([1.387537, 1.308997, -1.570796, -0.610865, 0.0, 2.530727, 1.308997,
                    -1.404990, 1.308997, 1.570796, -0.610865, 0.0, 2.530727, -1.308997])


def base_transform(xyz, yaw) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = xyz
    return T


#: Base poses (`panda_link0` in world) of the left and right arm (docs/architecture.md).
LEFT_BASE = base_transform((-0.035, -0.75, 0.07), np.pi / 2)
RIGHT_BASE = base_transform((-0.035, 0.75, 0.07), -np.pi / 2)


def _rx_tx(alpha, a) -> np.ndarray:
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[1.0, 0.0, 0.0, a], [0.0, c, -s, 0.0], [0.0, s, c, 0.0], [0.0, 0.0, 0.0, 1.0]])


class DualArmKinematics:
    """Forward kinematics and geometric Jacobians of both arms, evaluated together.

    After :meth:`evaluate` the public arrays hold (column index = 7 * arm + joint, arm 0 = left):
    ``p`` (2, 3) end-effector positions, ``R`` (2, 3, 3) rotations, ``Jv`` (3, 14) and ``Jw`` (3, 14)
    the linear / angular geometric Jacobian of each end-effector w.r.t. its own arm's joints
    (block-diagonal: columns 0-6 belong to the left end-effector, 7-13 to the right one).
    """

    def __init__(self, left_base: np.ndarray = LEFT_BASE, right_base: np.ndarray = RIGHT_BASE):
        bases = np.stack([np.asarray(left_base, float), np.asarray(right_base, float)])
        M = np.stack([_rx_tx(al, a) for al, a in zip(DH_ALPHA, DH_A)])  # (7,4,4)
        # Link transform B_i(q) = M_i Rz(q_i) Tz(d_i); only its first two columns depend on q:
        # col0 = c M[:,0] + s M[:,1], col1 = -s M[:,0] + c M[:,1], col2 = M[:,2],
        # col3 = d M[:,2] + M[:,3].  Layout (7 links, 2 arms, 4, 4), links first (contiguous).
        self._M0 = np.broadcast_to(M[:, None, :, 0], (7, 2, 4)).copy()
        self._M1 = np.broadcast_to(M[:, None, :, 1], (7, 2, 4)).copy()
        self._B = np.zeros((7, 2, 4, 4))
        self._B[:, :, :, 2] = M[:, None, :, 2]
        self._B[:, :, :, 3] = (DH_D[:, None] * M[:, :, 2] + M[:, :, 3])[:, None, :]
        self._T = np.zeros((8, 2, 4, 4))  # T[0] base, T[i+1] frame i after Rz(q_i) Tz(d_i)
        self._T[0] = bases
        self._d = np.broadcast_to(DH_D[:, None, None], (7, 2, 1)).copy()
        self._i1 = np.array([1, 2, 0])
        self._i2 = np.array([2, 0, 1])
        self.R = np.zeros((2, 3, 3))
        self.p = np.zeros((2, 3))
        self.Jw = np.zeros((3, 14))
        self.Jv = np.zeros((3, 14))
        self._Jw3 = self.Jw.reshape(3, 2, 7)
        self._Jv3 = self.Jv.reshape(3, 2, 7)

    def evaluate(self, q14: np.ndarray) -> None:
        qt = np.reshape(q14, (2, 7)).T[:, :, None]  # (7,2,1)
        c = np.cos(qt)
        s = np.sin(qt)
        B = self._B
        B[:, :, :, 0] = c * self._M0 + s * self._M1
        B[:, :, :, 1] = c * self._M1 - s * self._M0
        T = self._T
        mm = np.matmul
        for i in range(7):
            mm(T[i], B[i], out=T[i + 1])
        z = T[1:, :, :3, 2]  # joint axes (7,2,3)
        pe = T[7, :, :3, 3]
        d = pe - (T[1:, :, :3, 3] - self._d * z)  # end-effector minus joint-axis point (7,2,3)
        cr = z[:, :, self._i1] * d[:, :, self._i2] - z[:, :, self._i2] * d[:, :, self._i1]
        self._Jw3[:] = z.transpose(2, 1, 0)
        self._Jv3[:] = cr.transpose(2, 1, 0)
        self.R[:] = T[7, :, :3, :3]
        self.p[:] = pe


def fk_points(q14: np.ndarray, kin: DualArmKinematics | None = None):
    """Convenience: (p_left, p_right, R_left, R_right) for a 14-vector (allocates)."""
    kin = kin or DualArmKinematics()
    kin.evaluate(np.asarray(q14, float))
    return kin.p[0].copy(), kin.p[1].copy(), kin.R[0].copy(), kin.R[1].copy()
