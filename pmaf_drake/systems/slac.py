"""SLAC — the safe-landing admittance controller (paper §VII-B) as a 1 kHz LeafSystem, and the
release of the hand welds.

``Slac`` is a thin wrapper: the logic is :func:`pmaf_drake.slac.landing.landing_update` and the
law of Eq. (52) is :mod:`pmaf_drake.slac.admittance`. All evolving state (mode, the integral of
Eq. (52), tare, reference, timers) is the system's discrete state; the plant is only used for
kinematics on a private scratch context.

Release: a LeafSystem cannot write the plant's context (the weld constraints' active status is a
plant Parameter). :class:`WeldRelease` therefore stops ``Simulator.AdvanceTo`` with a monitor when
``Slac`` requests the release, switches the welds off on the simulator's mutable context
(``plant.SetConstraintActiveStatus(context, id, False)``, the documented way of changing
parameters between ``AdvanceTo`` calls) and resumes. Use :func:`advance_with_release` in place of
``simulator.AdvanceTo``.
"""
from __future__ import annotations

from typing import Callable, Optional, Sequence

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import SimulatorStatus
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from pmaf_drake.errors import SensorError
from pmaf_drake.slac import landing as L
from pmaf_drake.slac.admittance import admittance_joint_velocity
from pmaf_drake.slac.config import LandingConfig

# Discrete state layout: landing state, v_ref(3), contact(1), admittance joint velocity(14).
_V_REF = slice(L.STATE_SIZE, L.STATE_SIZE + 3)
_CONTACT = L.STATE_SIZE + 3
_QDOT = slice(L.STATE_SIZE + 4, L.STATE_SIZE + 18)
_N = L.STATE_SIZE + 18


class Slac(LeafSystem):
    """Input ports:
      - ``combined_wrench`` (6): Eq. (50) wrench at the absolute point, ``[f, m]``, environment on
        the robot (``WrenchEstimator.combined_wrench``);
      - ``left_state``, ``right_state`` (14 each): ``[q; v]`` of each arm;
      - ``planner_reference`` (6, optional): passed through on ``reference`` while mode is IDLE.
    Output ports (all from the discrete state, updated at 1 kHz, except ``reference`` in IDLE):
      - ``admittance_velocity`` (14): ``q̇_rot = J_rot⁺ s`` of Eq. (52) while ALIGN, else 0;
      - ``admittance_omega`` (3): ``s``, the absolute angular velocity the admittance commands;
      - ``reference`` (6): ``[p_ref, v_ref]`` for the controller's absolute-position task;
      - ``mode`` (1): :class:`pmaf_drake.slac.landing.Mode` as a float;
      - ``tilt_enabled`` (1): 1 while the controller's tilt task stays on (mode < ALIGN), else 0;
      - ``contact`` (1): tared combined wrench outside the element-wise thresholds;
      - ``release`` (1): 1 once the welds must be off;
      - ``payload_scale`` (1): 1 before the release, 0 after (for ``GravityFeedforward``);
      - ``landing_state`` (``landing.STATE_SIZE``): the raw landing state (for logs).
    """

    def __init__(self, plant, cfg: LandingConfig, left_instance, right_instance, *,
                 ee_frame_name: str = "panda_ee", period: float = 1e-3):
        super().__init__()
        cfg.validate("landing")
        if not plant.is_finalized():
            raise ValueError("Slac: the plant must be finalized")
        if not period > 0:
            raise ValueError(f"Slac: period must be > 0, got {period}")
        self._cfg = cfg
        self._plant = plant
        self._ctx = plant.CreateDefaultContext()  # scratch for kinematics only
        self._world = plant.world_frame()
        self._period = float(period)
        self._instances = (left_instance, right_instance)
        self._frames = [plant.GetFrameByName(ee_frame_name, i) for i in self._instances]
        self._v_idx = []
        for inst in self._instances:
            idx = sorted(plant.get_joint(j).velocity_start() + k for j in plant.GetJointIndices(inst)
                         for k in range(plant.get_joint(j).num_velocities()))
            if len(idx) != 7:
                raise ValueError(f"Slac: arm {plant.GetModelInstanceName(inst)!r} must have 7 velocities")
            self._v_idx.append(np.array(idx))

        self._wrench = self.DeclareVectorInputPort("combined_wrench", 6)
        self._left = self.DeclareVectorInputPort("left_state", 14)
        self._right = self.DeclareVectorInputPort("right_state", 14)
        self._planner_ref = self.DeclareVectorInputPort("planner_reference", 6)

        x0 = np.zeros(_N)
        x0[:L.STATE_SIZE] = L.initial_state()
        self._state = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self.DeclareForcedDiscreteUpdateEvent(self._update)  # for tests / manual stepping

        st = {self.discrete_state_ticket(self._state)}

        def from_state(sl):
            def calc(context, out: BasicVector):
                out.SetFromVector(context.get_discrete_state(self._state).value()[sl])
            return calc

        self.DeclareVectorOutputPort("admittance_velocity", 14, from_state(_QDOT), prerequisites_of_calc=st)
        self.DeclareVectorOutputPort("admittance_omega", 3, from_state(L.S), prerequisites_of_calc=st)
        self.DeclareVectorOutputPort("reference", 6, self._calc_reference,
                                     prerequisites_of_calc=st | {self._planner_ref.ticket()})
        self.DeclareVectorOutputPort("mode", 1, from_state(slice(L.MODE, L.MODE + 1)), prerequisites_of_calc=st)
        self.DeclareVectorOutputPort("tilt_enabled", 1, self._calc_tilt, prerequisites_of_calc=st)
        self.DeclareVectorOutputPort("contact", 1, from_state(slice(_CONTACT, _CONTACT + 1)),
                                     prerequisites_of_calc=st)
        self.DeclareVectorOutputPort("release", 1, self._calc_release, prerequisites_of_calc=st)
        self.DeclareVectorOutputPort("payload_scale", 1, self._calc_payload, prerequisites_of_calc=st)
        self.DeclareVectorOutputPort("landing_state", L.STATE_SIZE, from_state(slice(0, L.STATE_SIZE)),
                                     prerequisites_of_calc=st)

    # -- outputs -----------------------------------------------------------------------------------
    def _x(self, context):
        return context.get_discrete_state(self._state).value()

    def _calc_reference(self, context, out: BasicVector):
        x = self._x(context)
        if int(round(x[L.MODE])) == L.Mode.IDLE and self._planner_ref.HasValue(context):
            out.SetFromVector(self._planner_ref.Eval(context))
            return
        out.SetFromVector(np.r_[x[L.P_REF], x[_V_REF]])

    def _calc_tilt(self, context, out: BasicVector):
        out.SetAtIndex(0, 1.0 if self._x(context)[L.MODE] < L.Mode.ALIGN - 0.5 else 0.0)

    def _calc_release(self, context, out: BasicVector):
        out.SetAtIndex(0, 1.0 if L.release_requested(self._x(context)) else 0.0)

    def _calc_payload(self, context, out: BasicVector):
        out.SetAtIndex(0, 0.0 if L.release_requested(self._x(context)) else 1.0)

    # -- 1 kHz update ------------------------------------------------------------------------------
    def absolute_kinematics(self, left_state, right_state):
        """``(p_abs, J_rot (3×14), ω)`` of the absolute frame: midpoint of the ee points and
        ½(J_ω,left, J_ω,right) (exact while the relative rotation is held)."""
        plant, ctx = self._plant, self._ctx
        plant.SetPositions(ctx, self._instances[0], left_state[:7])
        plant.SetPositions(ctx, self._instances[1], right_state[:7])
        J_rot = np.empty((3, 14))
        p = np.zeros(3)
        for k in range(2):
            J = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, self._frames[k],
                                                  np.zeros(3), self._world, self._world)
            J_rot[:, 7 * k:7 * k + 7] = 0.5 * J[:3, self._v_idx[k]]
            p += 0.5 * self._frames[k].CalcPoseInWorld(ctx).translation()
        omega = J_rot @ np.r_[left_state[7:], right_state[7:]]
        return p, J_rot, omega

    def _update(self, context, discrete_state):
        w = self._wrench.Eval(context)
        xl = self._left.Eval(context)
        xr = self._right.Eval(context)
        for name, v in (("combined_wrench", w), ("left_state", xl), ("right_state", xr)):
            if not np.all(np.isfinite(v)):
                raise SensorError(f"Slac: input '{name}' contains NaN/inf at t = {context.get_time():.3f} s")
        p, J_rot, omega = self.absolute_kinematics(xl, xr)
        x_all = self._x(context)
        x, v_ref = L.landing_update(x_all[:L.STATE_SIZE], context.get_time(), self._period, w, p, omega,
                                    self._cfg)
        out = np.empty(_N)
        out[:L.STATE_SIZE] = x
        out[_V_REF] = v_ref
        out[_CONTACT] = 1.0 if L.landing_contact(x, self._cfg) else 0.0
        if L.admittance_active(x):
            out[_QDOT] = admittance_joint_velocity(J_rot, x[L.S], self._cfg.jacobian_damping)
        else:
            out[_QDOT] = 0.0
        discrete_state.set_value(self._state, out)
        return EventStatus.Succeeded()


class WeldRelease:
    """Switches the hand welds off when ``Slac`` asks for it (see the module docstring).

    Holds no state: whether the welds are still on is read from the plant's context.
    """

    def __init__(self, plant, slac: Slac, constraint_ids: Sequence):
        self._plant = plant
        self._slac = slac
        self._ids = list(constraint_ids)
        self._release_port = slac.GetOutputPort("release")

    def pending(self, root_context) -> bool:
        """True when the release is requested and some weld is still active."""
        if self._release_port.Eval(self._slac.GetMyContextFromRoot(root_context))[0] < 0.5:
            return False
        pc = self._plant.GetMyContextFromRoot(root_context)
        return any(self._plant.GetConstraintActiveStatus(pc, cid) for cid in self._ids)

    def apply(self, mutable_root_context) -> None:
        pc = self._plant.GetMyMutableContextFromRoot(mutable_root_context)
        for cid in self._ids:
            self._plant.SetConstraintActiveStatus(pc, cid, False)

    def monitor(self, other: Optional[Callable] = None) -> Callable:
        """A Simulator monitor that stops AdvanceTo when a release is pending (then ``other``)."""
        def mon(root_context):
            if self.pending(root_context):
                return EventStatus.ReachedTermination(self._slac, "slac: release the welds")
            if other is not None:
                status = other(root_context)
                if status is not None:
                    return status
            return EventStatus.Succeeded()
        return mon


def advance_with_release(simulator, t_final: float, release: WeldRelease,
                         monitor: Optional[Callable] = None):
    """``simulator.AdvanceTo(t_final)`` that releases the welds when SLAC asks, then continues.

    ``monitor`` (optional) is the caller's own monitor; when it terminates the run, this returns
    its status early. Returns the last ``SimulatorStatus``.
    """
    simulator.set_monitor(release.monitor(monitor))
    while True:
        status = simulator.AdvanceTo(t_final)
        ctx = simulator.get_mutable_context()
        if (status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition
                and release.pending(ctx)):
            release.apply(ctx)
            if ctx.get_time() < t_final:
                continue
        return status
