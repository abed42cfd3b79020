"""``KinematicArms``: the arms as perfect joint servos (kinematic mode, the paper's simulation setting).

The paper's simulations (§IX) ran the CoSTP controller on kinematic robot models (DQ Robotics; the
authors' CoppeliaSim scenes with "perfect low-level control"): the robot is where the controller
commanded it, and there is no tray dynamics and no cup. This system stands in for the
``MultibodyPlant`` in that mode: its discrete state is both arms' [q, q̇], set every ``period`` to
the controller's desired states (perfect joint servos one control period behind the command: the
controller integrates its own commanded joints and reads the measured ones only at its start and
for the tracking error), starting at the scene's start joints, and it poses the plant's bodies for
SceneGraph (obstacle clearance, Meshcat) with the tray and the cup carried rigidly by the hands.

Input ports
  left_desired_state (14), right_desired_state (14)   [q, q̇] commanded per arm
Output ports
  left_state (14), right_state (14)   the arms' [q, q̇] (state outputs)
  plant_positions (nq)                the plant's generalized positions: the arms' joints, the tray
                                      at the pose the hands hold it in (as grasped at the start),
                                      the cup at its start pose on the tray
"""
from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import EventStatus, LeafSystem

from pmaf_drake.errors import SensorError


class KinematicArms(LeafSystem):
    def __init__(self, plant, scene, period: float):
        """``plant``: a finalized plant holding the scene (``pmaf_drake.scene.add_dual_panda_scene``),
        used for its kinematics only (a private context: scratch, not state); ``scene``: its
        :class:`pmaf_drake.scene.SceneHandles`; ``period``: the control period (s)."""
        super().__init__()
        if not period > 0.0:
            raise ValueError(f"KinematicArms: period must be > 0, got {period}")
        self._plant = plant
        self._scene = scene
        self._ctx = plant.CreateDefaultContext()  # scratch for the kinematics of plant_positions
        self._q_default = plant.GetPositions(self._ctx).copy()
        x0 = np.concatenate([scene.q_left0, np.zeros(7), scene.q_right0, np.zeros(7)])
        self._in_l = self.DeclareVectorInputPort("left_desired_state", 14)
        self._in_r = self.DeclareVectorInputPort("right_desired_state", 14)
        self._state = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareForcedDiscreteUpdateEvent(self._update)  # the same step on demand (tests)
        self.DeclareVectorOutputPort("left_state", 14, lambda c, o: o.SetFromVector(self._x(c)[:14]),
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("right_state", 14, lambda c, o: o.SetFromVector(self._x(c)[14:]),
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("plant_positions", plant.num_positions(), self._calc_positions,
                                     prerequisites_of_calc={self.xd_ticket()})
        # The carried bodies' poses in the hands' frames, as grasped at the start.
        X_T = scene.X_W_tray0
        self._X_L_T = scene.X_W_left_ee0.inverse() @ X_T
        self._X_R_T = scene.X_W_right_ee0.inverse() @ X_T
        self._X_T_C = X_T.inverse() @ scene.X_W_cup0

    def _x(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state).get_value()

    def _update(self, context, discrete_state):
        ql, qr = self._in_l.Eval(context), self._in_r.Eval(context)
        x = discrete_state.get_mutable_vector(self._state).get_mutable_value()
        x[:14] = ql
        x[14:] = qr
        if not np.all(np.isfinite(x)):
            raise SensorError(f"KinematicArms: desired arm state is not finite at t={context.get_time():.3f}")
        return EventStatus.Succeeded()

    def carried_poses(self, q_left, q_right) -> tuple[RigidTransform, RigidTransform]:
        """World poses of the tray and the cup held by hands at joints ``q_left``, ``q_right``: the
        tray's position the mean of where each hand puts it, its orientation the left hand's (the
        relative-pose task keeps the two in agreement), the cup fixed on it."""
        plant, sc, ctx = self._plant, self._scene, self._ctx
        plant.SetPositions(ctx, sc.left, np.asarray(q_left, float))
        plant.SetPositions(ctx, sc.right, np.asarray(q_right, float))
        X_WT_l = sc.left_ee.CalcPoseInWorld(ctx) @ self._X_L_T
        X_WT_r = sc.right_ee.CalcPoseInWorld(ctx) @ self._X_R_T
        X_WT = RigidTransform(X_WT_l.rotation(), 0.5 * (X_WT_l.translation() + X_WT_r.translation()))
        return X_WT, X_WT @ self._X_T_C

    def _calc_positions(self, context, output):
        x = self._x(context)
        plant, sc, ctx = self._plant, self._scene, self._ctx
        plant.SetPositions(ctx, self._q_default)
        X_WT, X_WC = self.carried_poses(x[:7], x[14:21])
        plant.SetFreeBodyPose(ctx, sc.tray_body, X_WT)
        plant.SetFreeBodyPose(ctx, sc.cup_body, X_WC)
        output.SetFromVector(plant.GetPositions(ctx))

