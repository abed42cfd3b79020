"""Franka Panda forward kinematics and Jacobians (modified DH), plain numpy.

Kinematic model (the authors' DQ Robotics model; the numbers are in :mod:`pmaf_drake.robot`)
----------------------------------------------------------------------------------------
Each link ``i`` is ``Rx(alpha_i) Tx(a_i) Rz(q_i) Tz(d_i)`` (modified / Craig DH). The last ``d``
already contains the tool offset, so the chain ends in the control end-effector frame (URDF
``panda_link8`` moved +0.1034 m along its z, i.e. the model frame ``panda_ee``). The arm's base
(``panda_link0``) pose in world is ``X_WB`` (:data:`LEFT_BASE`, :data:`RIGHT_BASE`), so
``X_WE(q) = X_WB * L1(q1) * ... * L7(q7)``.

What :func:`panda_kinematics` returns (all in **world** axes)
-----------------------------------------------------------
* ``x``   unit dual quaternion of the EE pose, ``[r; (1/2) t r]``.  Its sign is the one of the
  product of the standard half-angle link quaternions ``(cos(a/2) + i sin(a/2))(cos(q/2) +
  k sin(q/2))`` times the base quaternion, i.e. exactly DQ Robotics' ``DQ_SerialManipulatorMDH.fkm``
  (this sign matters for the cooperative absolute pose, see :mod:`pmaf_drake.cdts`).
* ``J_x`` (8x7) the dual-quaternion pose Jacobian ``d vec8(x) / dq`` (DQ Robotics ``pose_jacobian``).
* ``J_w``, ``J_v`` (3x7): geometric Jacobian, angular velocity of the EE frame and linear velocity
  of the EE origin, both in world axes; ``J_geo`` = ``[J_w; J_v]`` (6x7, Drake's [w; v] order).
* ``T`` (4x4) homogeneous ``X_WE``; ``R`` (3x3), ``p`` (3).

Everything is vectorised over a leading batch axis ``q.shape == (..., 7)``.  The chain is computed
with 10x10 block matrices ``diag(Ad(X_i), H+(r_i))`` (twist adjoint and quaternion Hamilton
matrix), so a few batched ``matmul`` calls propagate the pose, the joint-axis twists (the spatial
Jacobian) and the quaternion with its sign together (see the implementation notes below).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import dq as _dq
from .robot import (DH_A, DH_ALPHA, DH_D, LEFT_BASE_POSITION, LEFT_BASE_YAW, N_JOINTS, RIGHT_BASE_POSITION,
                    RIGHT_BASE_YAW)

__all__ = [
    "LEFT_BASE", "RIGHT_BASE", "base_pose", "ArmKinematics", "PandaChain", "panda_kinematics", "panda_fk",
    "panda_pose_jacobian", "panda_geometric_jacobian", "panda_transform",
]


def base_pose(position, yaw) -> np.ndarray:
    """Unit dual quaternion of a base at ``position`` turned by ``yaw`` about world z.

    The rotation quaternion is ``(cos(yaw/2), 0, 0, sin(yaw/2))`` (the sign DQ Robotics is given).
    """
    r = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    return _dq.pose(r, np.asarray(position, dtype=float))


LEFT_BASE = base_pose(LEFT_BASE_POSITION, LEFT_BASE_YAW)
RIGHT_BASE = base_pose(RIGHT_BASE_POSITION, RIGHT_BASE_YAW)


class ArmKinematics(NamedTuple):
    """FK result for a batch of arm configurations (batch shape ``(...)``), world axes."""
    x: np.ndarray      # (..., 8) EE pose, unit dual quaternion
    R: np.ndarray      # (..., 3, 3) EE rotation matrix
    p: np.ndarray      # (..., 3) EE position
    J_w: np.ndarray    # (..., 3, 7) angular-velocity Jacobian
    J_v: np.ndarray    # (..., 3, 7) EE-origin linear-velocity Jacobian
    J_x: np.ndarray    # (..., 8, 7) dual-quaternion pose Jacobian
    T: np.ndarray      # (..., 4, 4) homogeneous transform X_WE

    @property
    def r(self) -> np.ndarray:
        return self.x[..., :4]

    @property
    def J_geo(self) -> np.ndarray:
        """(..., 6, 7) geometric Jacobian ``[J_w; J_v]``."""
        return np.concatenate([self.J_w, self.J_v], axis=-2)


# ------------------------------------------------------------------------------------------
# Implementation.  Each link i is represented by a 10x10 block diag(Ad(L_i), H+(r_i)): the 6x6
# twist adjoint Ad(X) = [[R, 0], [[p]x R, R]] and the 4x4 Hamilton matrix of the link quaternion.
# Both are products-preserving, so prefix products give, for the frame after joint i,
# diag(Ad(X_W,i), H+(r_W,i)).  Column 2 of Ad(X_W,i) is the joint axis as a twist at the world
# origin, (z_i; o_i x z_i): the columns of the spatial Jacobian, with no cross products.
# Every block entry is linear in K = (1, cos q, sin q, cos q/2, sin q/2), so all links are built
# by one matmul K @ BASIS, and the prefix products by a 3-step (Hillis-Steele) scan.
_NB = 10


def _skew3(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _link_basis() -> np.ndarray:
    """(7, 5, 10, 10) basis: block_i = sum_k K_k basis[i, k]."""
    B = np.zeros((N_JOINTS, 5, _NB, _NB))
    ca, sa = np.cos(DH_ALPHA), np.sin(DH_ALPHA)
    cha, sha = np.cos(DH_ALPHA / 2), np.sin(DH_ALPHA / 2)
    for i in range(N_JOINTS):
        # Rx(a) Rz(q) = R0 + cos q R1 + sin q R2;  position of L_i = (a, -sa d, ca d)
        R = np.zeros((3, 3, 3))
        R[0][:, 2] = [0.0, -sa[i], ca[i]]
        R[1][:, 0] = [1.0, 0.0, 0.0]
        R[1][:, 1] = [0.0, ca[i], sa[i]]
        R[2][:, 0] = [0.0, ca[i], sa[i]]
        R[2][:, 1] = [-1.0, 0.0, 0.0]
        P = _skew3([DH_A[i], -sa[i] * DH_D[i], ca[i] * DH_D[i]])
        for k in range(3):
            B[i, k, 0:3, 0:3] = R[k]
            B[i, k, 3:6, 3:6] = R[k]
            B[i, k, 3:6, 0:3] = P @ R[k]
        # link quaternion (cha + i sha)(cz + k sz) = cha cz + i sha cz - j sha sz + k cha sz
        B[i, 3, 6:, 6:] = _dq.hamiplus4(np.array([cha[i], sha[i], 0.0, 0.0]))
        B[i, 4, 6:, 6:] = _dq.hamiplus4(np.array([0.0, 0.0, -sha[i], cha[i]]))
    return B


_BASIS = _link_basis().reshape(N_JOINTS, 5, _NB * _NB)
_TRIG_SCALE = np.array([0.0, 1.0, 1.0, 0.5, 0.5])
_TRIG_SHIFT = np.array([0.0, 0.0, np.pi / 2, 0.0, np.pi / 2])
_HP_IDX = _dq._HP_IDX
_HM_SGN = _dq._HM_SGN


def _trig_matrix(n_arms: int):
    """(7 n_arms, 35 n_arms) map S and shift so that cos(q_flat @ S - shift) reshaped to
    (7, n_arms, 5) is K = (1, cos q, sin q, cos q/2, sin q/2) per (link, arm); q_flat is arm-major."""
    S = np.zeros((n_arms * N_JOINTS, N_JOINTS, n_arms, 5))
    for b in range(n_arms):
        for i in range(N_JOINTS):
            S[b * N_JOINTS + i, i, b, :] = _TRIG_SCALE
    shift = np.broadcast_to(_TRIG_SHIFT, (N_JOINTS, n_arms, 5)).reshape(-1).copy()
    return S.reshape(n_arms * N_JOINTS, -1), shift


def _base_block(base) -> np.ndarray:
    """diag(Ad(X_WB), H+(r_B)) (..., 10, 10) of base pose(s) given as unit dual quaternions."""
    base = np.asarray(base, dtype=float)
    if base.ndim == 0 or base.shape[-1] != 8 or not np.all(_dq.is_unit(base, 1e-9)):
        raise ValueError(f"base: expected unit dual quaternion(s) of shape (..., 8), got "
                         f"{base.shape}")
    R = _dq.rotmat_from_quat(base[..., :4])
    blk = np.zeros(base.shape[:-1] + (_NB, _NB))
    blk[..., 0:3, 0:3] = R
    blk[..., 3:6, 3:6] = R
    blk[..., 3:6, 0:3] = _dq.skew(_dq.translation(base)) @ R
    blk[..., 6:, 6:] = _dq.hamiplus4(base[..., :4])
    return blk


_BASE_CACHE: dict = {}


def _base_block_cached(base) -> np.ndarray:
    """_base_block with a small cache for single bases (the two fixed arm bases, mostly)."""
    base = np.asarray(base, dtype=float)
    if base.shape != (8,):
        return _base_block(base)
    key = base.tobytes()
    blk = _BASE_CACHE.get(key)
    if blk is None:
        blk = _base_block(base)
        blk.flags.writeable = False
        if len(_BASE_CACHE) < 64:
            _BASE_CACHE[key] = blk
    return blk


def _basis_with_bases(base_blocks) -> np.ndarray:
    """(7, B, 5, 100) basis with each arm's base folded into link 1 (block_1 = base @ L_1)."""
    B = base_blocks.shape[0]
    basis = np.empty((N_JOINTS, B, 5, _NB * _NB))
    basis[:] = _BASIS[:, None]
    lb = _BASIS[0].reshape(5, _NB, _NB)
    basis[0] = np.matmul(base_blocks[:, None], lb[None]).reshape(B, 5, _NB * _NB)
    return basis


def _scan(links):
    """Prefix products along axis 0: chain[i] = links[0] @ ... @ links[i] (new array)."""
    chain = np.empty_like(links)
    chain[0] = links[0]
    for i in range(1, links.shape[0]):
        np.matmul(chain[i - 1], links[i], out=chain[i])
    return chain


def _from_chain(chain) -> ArmKinematics:
    """ArmKinematics (batch B) from prefix-product blocks chain (7, B, 10, 10) in world."""
    n, B = chain.shape[0], chain.shape[1]
    last = chain[n - 1]
    T = np.zeros((B, 4, 4))
    T[:, :3, :3] = last[:, 0:3, 0:3]
    T[:, 3, 3] = 1.0
    R = T[:, :3, :3]
    Px = np.matmul(last[:, 3:6, 0:3], R.transpose(0, 2, 1))          # [p]x = (Ad lower-left) R^T
    T[:, :3, 3] = Px.reshape(B, 9)[:, [7, 2, 3]]
    p = T[:, :3, 3]
    x = np.empty((B, 8))
    x[:, :4] = last[:, 6:, 6]                                        # first column of H+(r)
    tw = chain[:, :, 0:6, 2].transpose(1, 2, 0)                      # (B, 6, 7): [z; o x z]
    J_w = tw[:, 0:3].copy()
    J_v = tw[:, 3:6] - np.matmul(_dq.skew(p), J_w)                   # v = v0 + w x p
    # d vec8(x)/dt = 1/2 H-(x) vec8(w + eps v0):  J_P = 1/2 H-(r)[:, 1:] Z,
    # J_D = 1/2 (H-(D)[:, 1:] Z + H-(r)[:, 1:] M);  D = 1/2 H-(r)[:, 1:] p
    Hr = x[:, _HP_IDX[:, 1:]] * (0.5 * _HM_SGN[:, 1:])                # (B, 4, 3)
    x[:, 4:] = np.matmul(Hr, p[:, :, None])[..., 0]
    Hd = x[:, 4 + _HP_IDX[:, 1:]] * _HM_SGN[:, 1:]
    J_x = np.empty((B, 8, n))
    np.matmul(Hr, J_w, out=J_x[:, :4])
    J_x[:, 4:] = np.matmul(0.5 * Hd, J_w) + np.matmul(Hr, tw[:, 3:6])
    return ArmKinematics(x=x, R=R, p=p, J_w=J_w, J_v=J_v, J_x=J_x, T=T)


class PandaChain:
    """Panda kinematics for a fixed set of ``n_arms`` bases (bases folded into the link basis).

    ``PandaChain([LEFT_BASE, RIGHT_BASE]).compute(q)`` with ``q`` of shape ``(n_arms, 7)`` (or the
    flat arm-major ``n_arms*7`` vector) returns an :class:`ArmKinematics` of batch shape ``(n_arms,)``.
    """

    def __init__(self, bases):
        bases = np.asarray(bases, dtype=float).reshape(-1, 8)
        self.n_arms = bases.shape[0]
        self.bases = bases.copy()
        self._basis = _basis_with_bases(_base_block(bases))
        self._S, self._shift = _trig_matrix(self.n_arms)

    def chain(self, q) -> np.ndarray:
        """Validated joint vector -> new (7, n_arms, 10, 10) array of world prefix blocks."""
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape[0] != self.n_arms * N_JOINTS:
            raise ValueError(f"joint positions: expected {self.n_arms * N_JOINTS} values "
                             f"({self.n_arms} arms x 7), got {q.shape[0]}")
        if not math.isfinite(float(np.dot(q, q))):
            raise ValueError(f"joint positions contain NaN/inf: {q}")
        K = np.cos(np.dot(q, self._S) - self._shift).reshape(N_JOINTS, self.n_arms, 1, 5)
        chain = np.matmul(K, self._basis).reshape(N_JOINTS, self.n_arms, _NB, _NB)
        return _scan(chain)

    def compute(self, q) -> ArmKinematics:
        return _from_chain(self.chain(q))


def panda_kinematics(q, base=LEFT_BASE) -> ArmKinematics:
    """FK + Jacobians for joint positions ``q`` of shape ``(..., 7)`` and base pose(s) ``base``
    (unit dual quaternion(s) ``(..., 8)``, broadcast against ``q``'s batch shape)."""
    q = np.asarray(q, dtype=float)
    if q.ndim == 0 or q.shape[-1] != N_JOINTS:
        raise ValueError(f"joint positions: expected shape (..., 7), got {q.shape}")
    if not np.isfinite(q).all():
        raise ValueError("joint positions contain NaN/inf")
    batch = q.shape[:-1]
    bb = _base_block_cached(base)
    bb = np.broadcast_to(bb, batch + (_NB, _NB)).reshape(-1, _NB, _NB)
    qf = q.reshape(-1, N_JOINTS)
    n = qf.shape[0]
    K = np.cos(qf.T[..., None] * _TRIG_SCALE - _TRIG_SHIFT)           # (7, n, 5)
    chain = _scan(np.matmul(K, _BASIS).reshape(N_JOINTS, n, _NB, _NB))
    chain = np.matmul(bb, chain)                                      # into world
    res = _from_chain(chain)
    return ArmKinematics(*(a.reshape(batch + a.shape[1:]) for a in res))


def panda_fk(q, base=LEFT_BASE) -> np.ndarray:
    """EE pose (unit dual quaternion, (..., 8))."""
    return panda_kinematics(q, base).x


def panda_pose_jacobian(q, base=LEFT_BASE) -> np.ndarray:
    """Dual-quaternion pose Jacobian (..., 8, 7) = DQ Robotics ``pose_jacobian``."""
    return panda_kinematics(q, base).J_x


def panda_geometric_jacobian(q, base=LEFT_BASE) -> np.ndarray:
    """Geometric Jacobian (..., 6, 7): rows 0-2 angular, rows 3-5 linear velocity (world axes)."""
    return panda_kinematics(q, base).J_geo


def panda_transform(q, base=LEFT_BASE) -> np.ndarray:
    """Homogeneous EE transform ``X_WE`` (..., 4, 4)."""
    return panda_kinematics(q, base).T
