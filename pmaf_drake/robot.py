"""The Franka Panda and the dual-arm set-up: every number about the robot, in one place.

Everything else reads these: the kinematics (:mod:`pmaf_drake.panda_kinematics`,
:mod:`pmaf_drake.control.kinematics`, the compiled control kernel), the controller's limits, the
scenario defaults and checks, the Drake scene. The model files in ``models/`` carry the same numbers
for Drake's parser; ``tests/test_models.py`` checks them against this module.

Kinematics: each link ``i`` is ``Rx(alpha_i) Tx(a_i) Rz(q_i) Tz(d_i)`` (modified / Craig DH, the
authors' DQ Robotics model, docs/authors-code.md). The last ``d`` is the flange (0.107 m) plus the
control frame's offset (0.1034 m along the flange's z, no rotation), so the chain ends in the control
frame ``panda_ee``.

Limits: Franka's published joint data (``franka_description``; the acceleration and jerk limits of
libfranka, ``franka/rate_limiting.h``, ``kMaxJointAcceleration`` / ``kMaxJointJerk``: the robot rejects
commands beyond them).

Set-up: the bases and start joints of the paper's dual-arm scenes (the authors' scene files,
docs/authors-code.md). Robot 1 is the left arm, robot 2 the right one; a 14-vector of joints is
``[q_left(7), q_right(7)]``.
"""
from __future__ import annotations

import math

import numpy as np

N_JOINTS = 7

# --- modified DH table (m, rad) ---------------------------------------------------------------
FLANGE_D = 0.107
"""Distance from joint 7's frame to the flange (``panda_link8``) along its z."""
EE_OFFSET = 0.1034
"""The control frame ``panda_ee``: the flange moved this far along its own z, no rotation."""
DH_D = np.array([0.333, 0.0, 0.316, 0.0, 0.384, 0.0, FLANGE_D + EE_OFFSET])
DH_A = np.array([0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088])
DH_ALPHA = np.array([0.0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2])

# --- joint limits, per joint 1..7 ------------------------------------------------------------
Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
"""Lower position limits [rad]."""
Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
"""Upper position limits [rad]."""
QD_MAX = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
"""Velocity limits [rad/s]."""
QDD_MAX = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
"""Acceleration limits [rad/s²]."""
QDDD_MAX = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])
"""Jerk limits [rad/s³]."""
TAU_MAX = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
"""Torque limits [N m]."""

# --- the dual-arm set-up ----------------------------------------------------------------------
LEFT_BASE_POSITION = np.array([-0.035, -0.75, 0.07])
RIGHT_BASE_POSITION = np.array([-0.035, 0.75, 0.07])
"""Positions of the bases (``panda_link0``) in world [m], on the table top."""
LEFT_BASE_YAW = np.pi / 2
RIGHT_BASE_YAW = -np.pi / 2
"""Turn of each base about world z [rad]: each base's x axis points toward the other arm."""

START_Q_LEFT = np.array([1.387537, 1.308997, -1.570796, -0.610865, 0.0, 2.530727, 1.308997])
START_Q_RIGHT = np.array([-1.404990, 1.308997, 1.570796, -0.610865, 0.0, 2.530727, -1.308997])
"""Start joints of the dual-arm scenes [rad]."""
START_Q = np.concatenate([START_Q_LEFT, START_Q_RIGHT])

START_HAND_SEPARATION = 0.4275
"""Distance between the two control frames at the start joints [m], rounded to 0.1 mm (the
scenario's reach check places the hands this far apart about the goal)."""

SHOULDER_HEIGHT = DH_D[0]
"""Height of joint 2's axis above the base [m]."""
REACH = math.hypot(DH_D[2], DH_A[3]) + math.hypot(DH_D[4], DH_A[4]) + math.hypot(DH_A[6], DH_D[6])
"""Largest distance from the shoulder (joint 2) to the control frame [m]."""
