"""``CostpController``: the funnel / CoSTP controller (paper §V, §VI, §VIII) as a 1 kHz Drake system.

A thin wrapper around :class:`pmaf_drake.control.costp.CostpCore`. The whole controller state
(commanded joints, reference interpolation, task activations, blending, …; layout in
:class:`pmaf_drake.control.costp.StateLayout`) is one discrete state vector, advanced by a periodic
discrete update every ``control_period``. Like the paper and the authors' code the controller
integrates its own commanded joints ("assuming perfect low-level control"); the arms' PD actuators
track the commanded state.

Initialisation: an initialization discrete-update event reads the measured arm states and starts
the commanded joints there (``Simulator.Initialize()`` runs it). A context that was never initialised
(e.g. a bare ``CreateDefaultContext``) can be set with :meth:`CostpController.initialize_context`.

Input ports
  left_state (14), right_state (14)  measured [q, v] of each arm (initialisation, tracking error)
  reference (6)                      the planner's [p_ref, v_ref]; only p_ref is used (Eqs. 54-55)
  d_min (1)                          clearance to the closest obstacle: the funnel radius (§V-C)
  tilt_enabled (1), optional         SLAC (landing): 1 = as without it; 0 = the tilt task is handed
                                     over to the admittance (see below). Unconnected = 1.
  admittance_omega (3), optional     SLAC's s (Eq. 52), the absolute angular velocity the
                                     admittance commands (world axes); used only while
                                     tilt_enabled = 0. Unconnected = 0.
  direct_reference (1), optional     nonzero: track ``reference`` directly, without the
                                     interpolation of Eqs. 54-55 (rate-limited to 5 cm/s); the
                                     station connects SLAC's ``mode`` (nonzero once the landing
                                     started). Unconnected = 0. While direct the stack is
                                     the landing one below ([relative pose, absolute position]:
                                     no self-motion, so the arms hold still for SLAC's tare and
                                     its wrench estimate) plus, while the tilt task is on, a hold
                                     of the hands' orientation at the start of the direct mode
                                     (ω = 5 log(R_hold R_leftᵀ) in the same nullspace as the
                                     admittance; second discrete state group).

Landing (tilt_enabled = 0): the step runs in a second core built from the same configuration
with the tilt task (and the joint-limit centring and the tray yaw task, which would act on the same
self-motion) taken out of every order, so the stack is [relative pose, absolute position]; both cores share the state
layout, so they switch on the same discrete state (with the usual blending). The admittance is then
added at the tilt task's place: q̇ += (J_ω N)# s, N = I − J⁺J, J = [J_rel; J_abs] of the commanded
joints, J_ω = ½[J_ω,left, J_ω,right] (damped inverse, λ = 0.01; numpy, only while landing), so
the relative pose stays first, the absolute position second, and the hands turn at s. While
landing the reference interpolation (Eqs. 54-55) is bypassed: it restarts at the reference every
step (input ``direct_reference``, from SLAC's approach on), so the funnel tracks SLAC's slow,
acceleration-limited reference without the queue's lag.
Output ports (all from the state only, except ``tracking_error``)
  left_desired_state (14), right_desired_state (14)  [q_cmd, q̇_cmd] per arm for the PD actuators
  absolute_position (3)       absolute (midpoint) position of the commanded joints
  absolute_jacobian (42)      its 3x14 Jacobian, row-major
  joint_positions (14)        commanded joints [left, right]
  task_stack (abstract)       list of {"name", "error", "activation", "active"} in priority order
                              (with the clearance guard: "clearance_guard" second)
  tracking_error (3)          filtered reference minus the *measured* absolute position
  task_activations (19)       logging vector, layout `pmaf_drake.control.costp.ACTIVATION_SIZE`
"""
from __future__ import annotations

import dataclasses
import math
import time
from typing import Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from pmaf_drake.control.config import ControllerConfig
from pmaf_drake.control.costp import ACTIVATION_SIZE, CostpCore
from pmaf_drake.control.kinematics import DualArmKinematics
from pmaf_drake.control.reference import reference_initialize
from pmaf_drake.errors import SensorError
from pmaf_drake.planning.config import PlannerConfig


def _rotation_vector(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle) of a rotation matrix (angle < π)."""
    w = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    sn = math.sqrt(float(w @ w))
    if sn < 1e-12:
        return w
    return w * (math.atan2(sn, 0.5 * (np.trace(R) - 1.0)) / sn)


#: the guard counts as holding the robot back (`CostpController.stop_record`) after binding for this
#: long, with gaps of at most HOLD_GAP_S
HELD_BACK_S = 0.5
HOLD_GAP_S = 0.1


class CostpController(LeafSystem):
    """Parameters: the controller section ``config`` (a :class:`ControllerConfig`, default one);
    ``v_max``, the planner's speed limit (m/s), which caps the reference's segment speed unless
    ``config.v_max`` is set (the planner's default when not given); with ``config.clearance_guard``
    the guard's shapes ``guard_primitives`` (:func:`pmaf_drake.scene.guard_primitives`) and the
    number of obstacles ``n_obstacles`` (the size of the ``obstacles`` input); optional joint limits
    (7 or 14 values). ``record_step_times``: append the wall time of every update to
    ``self.step_times`` (s; diagnostics for the benchmark, not simulation state)."""

    def __init__(self, config: Optional[ControllerConfig] = None, *, v_max: float = PlannerConfig.v_max,
                 guard_primitives=None, n_obstacles: int = 0, q_min=None, q_max=None,
                 record_step_times: bool = True):
        super().__init__()
        cfg = config if config is not None else ControllerConfig()
        if cfg.clearance_guard and guard_primitives is None:
            raise ValueError("CostpController: controller.clearance_guard needs the guard's shapes "
                             "(guard_primitives, see pmaf_drake.scene.guard_primitives)")
        primitives = guard_primitives if cfg.clearance_guard else None
        self.core = CostpCore(cfg, q_min=q_min, q_max=q_max, v_max=v_max, primitives=primitives)
        # the landing variant: same state layout, no tilt task, no joint-limit centring and no yaw
        # task (the admittance, or the orientation hold of the direct mode, owns all three rotations
        # in the nullspace of [J_rel; J_abs])
        landing_cfg = dataclasses.replace(
            cfg, priority_order=["relative_pose", "absolute_funnel"], inactive_order=["absolute_funnel"],
            fixed_order=["relative_pose", "absolute_funnel"], yaw_gain=0.0)
        self.landing_core = CostpCore(dataclasses.replace(landing_cfg, clearance_guard=False),
                                      q_min=q_min, q_max=q_max, v_max=v_max)
        self.landing_core.guard = self.core.guard  # one guard (scratch only) for both cores
        assert self.landing_core.layout.size == self.core.layout.size
        self.config = cfg
        self.period = cfg.control_period
        self._kin_meas = DualArmKinematics()
        self._fk_abs = None
        if self.core.backend == "numba":
            from pmaf_drake.control.kernel import absolute_outputs

            self._fk_abs = absolute_outputs
            self._fk_args = self.core._kargs[3:6]  # M, D, bases
            self._pa_meas = np.zeros(3)  # scratch
            self._Ja_meas = np.zeros(42)
        self.step_times: Optional[list] = [] if record_step_times else None
        S = self.core.layout
        self._S = S
        self._i_init = S.initialized
        self._state_index = self.DeclareDiscreteState(self.core.new_state())
        self._left = self.DeclareVectorInputPort("left_state", 14)
        self._right = self.DeclareVectorInputPort("right_state", 14)
        self._reference = self.DeclareVectorInputPort("reference", 6)
        self._dmin = self.DeclareVectorInputPort("d_min", 1)
        self._tilt = self.DeclareVectorInputPort("tilt_enabled", 1)
        self._adm = self.DeclareVectorInputPort("admittance_omega", 3)
        self._direct = self.DeclareVectorInputPort("direct_reference", 1)
        self.direct_reference_speed = 0.05  # m/s, rate limit of the reference while direct
        self.hold_orientation_gain = 5.0  # 1/s, orientation hold while direct with the tilt task on
        # second state group: [left-hand rotation held while direct (9), 1 once set]
        self._hold_index = self.DeclareDiscreteState(np.zeros(10))
        self._obstacles = None
        if cfg.clearance_guard:
            # the clearance guard's obstacles (10 per obstacle, the planner's format) and its record:
            # [steps in which it bound, smallest guarded distance seen (m), 1 if it bound in the
            # last step, the smallest guarded distance of the last step (m), start of the current
            # hold (s; -1 none), last time it bound (s), the held pair's primitive and obstacle
            # indices and its distance (m)] -- a hold is binding with gaps of at most HOLD_GAP_S
            self._obstacles = self.DeclareVectorInputPort("obstacles", 10 * n_obstacles)
            self._guard_index = self.DeclareDiscreteState(
                np.array([0.0, 10.0, 0.0, 10.0, -1.0, -1.0, -1.0, -1.0, 10.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        ticket = {self.xd_ticket()}
        self.DeclareVectorOutputPort("left_desired_state", 14, self._calc_left, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("right_desired_state", 14, self._calc_right, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("absolute_position", 3, self._calc_abs_pos, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("absolute_jacobian", 42, self._calc_abs_jac, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("joint_positions", 14, self._calc_q, prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort("task_stack", lambda: AbstractValue.Make([]), self._calc_stack,
                                       prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "tracking_error", 3, self._calc_tracking_error,
            prerequisites_of_calc={self.xd_ticket(), self._left.ticket(), self._right.ticket()})
        self.DeclareVectorOutputPort("task_activations", ACTIVATION_SIZE, self._calc_activations,
                                     prerequisites_of_calc=ticket)

    # ------------------------------------------------------------------------------------------
    def _x(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state_index).get_value()

    def core_state(self, context) -> np.ndarray:
        """The CoSTP state vector (``self.core.layout``) in this system's ``context`` (read only)."""
        return self._x(context)

    def _measured_q(self, context) -> np.ndarray:
        ql = self._left.Eval(context)[:7]
        qr = self._right.Eval(context)[:7]
        q = np.concatenate([ql, qr])
        if not np.all(np.isfinite(q)):
            raise SensorError(f"CostpController: measured joint positions are not finite at "
                              f"t={context.get_time():.3f}: {q}")
        return q

    def initialize_context(self, context, q0=None) -> None:
        """Set the state of ``context`` to the start at joints q0 (default: the measured joints)."""
        q0 = self._measured_q(context) if q0 is None else np.asarray(q0, float).reshape(14)
        x = self.core.new_state()
        self.core.initialize(x, q0)
        context.SetDiscreteState(self._state_index, x)

    def _initialize(self, context, discrete_state):
        x = discrete_state.get_mutable_vector(self._state_index).get_mutable_value()
        self.core.initialize(x, self._measured_q(context))

    def _update(self, context, discrete_state):
        t0 = time.perf_counter()
        xn = discrete_state.get_mutable_vector(self._state_index).get_mutable_value()
        xn[:] = context.get_discrete_state(self._state_index).get_value()
        if xn[self._i_init] < 0.5:  # never initialised (no initialization event ran)
            self.core.initialize(xn, self._measured_q(context))
        rx, ry, rz = self._reference.Eval(context)[:3].tolist()
        d_min = float(self._dmin.Eval(context)[0])
        if not (math.isfinite(rx) and math.isfinite(ry) and math.isfinite(rz)):
            raise SensorError(f"CostpController: reference input is not finite at t={context.get_time():.3f}: "
                              f"{self._reference.Eval(context)}")
        if d_min != d_min:
            raise SensorError(f"CostpController: d_min input is NaN at t={context.get_time():.3f}")
        direct = self._direct.HasValue(context) and self._direct.Eval(context)[0] > 0.5
        limits = self.core.limits is not None
        q_before = xn[self._S.q].copy() if (self._obstacles is not None or limits) else None
        if limits:
            qd_before = xn[self._S.qd].copy()
            record_before = (float(xn[self._S.qdd_peak]), float(xn[self._S.qdd_over]))
        if direct:
            # landing: SLAC's reference is tracked as it is (its motions are slow and
            # acceleration-limited; the queue and speed ramp of Eqs. 54-55 would add lag to its
            # force regulation): the interpolation restarts every step at the reference, moved
            # towards it at most direct_reference_speed (only acts at the handover)
            rs = self._S.ref
            p = xn[rs.igf]
            d = np.array((rx, ry, rz)) - p
            n = float(np.sqrt(d @ d))
            step = self.direct_reference_speed * self.period
            if n > step:
                d *= step / n
            reference_initialize(xn, rs, p + d)
            rx, ry, rz = xn[rs.igf].tolist()
        tilt_off = self._tilt.HasValue(context) and self._tilt.Eval(context)[0] < 0.5
        hold = discrete_state.get_mutable_vector(self._hold_index).get_mutable_value()
        hold[:] = context.get_discrete_state(self._hold_index).get_value()
        if direct or tilt_off:
            self.landing_core.step_xyz(xn, rx, ry, rz, d_min)
            if tilt_off:
                if self._adm.HasValue(context):
                    self._add_admittance(xn, self._adm.Eval(context))
            else:
                # direct, tilt task on (SLAC's approach): hold the hands' orientation of the moment
                # the direct mode began (the minimum-norm motion of [J_rel; J_abs] alone would turn
                # the tray while the absolute point moves)
                kin = self.landing_core.kin
                kin.evaluate(xn[self._S.q])
                if hold[9] < 0.5:
                    hold[:9] = kin.R[0].reshape(-1)
                    hold[9] = 1.0
                self._add_admittance(xn, self.hold_orientation_gain
                                     * _rotation_vector(hold[:9].reshape(3, 3) @ kin.R[0].T))
        else:
            hold[9] = 0.0
            self.core.step_xyz(xn, rx, ry, rz, d_min)
        core = self.landing_core if (direct or tilt_off) else self.core
        if self._obstacles is not None:
            self._guard(context, discrete_state, xn, q_before, core)
        if limits:
            # last: whatever the tasks, the guard and the admittance asked for, the command a Panda accepts
            core.limit_command(xn, q_before, qd_before, record_before)
        if self.step_times is not None:
            self.step_times.append(time.perf_counter() - t0)

    def _guard(self, context, discrete_state, xn, q_before, core) -> None:
        m = self._obstacles.Eval(context).reshape(-1, 10)
        if not math.isfinite(float(m.sum())) and not np.all(np.isfinite(m[m[:, 9] > 0.5])):
            valid = m[:, 9] > 0.5
            raise SensorError(f"CostpController: obstacles input has NaN/inf for valid obstacle(s) "
                              f"{np.flatnonzero(valid & ~np.all(np.isfinite(m), axis=1)).tolist()} "
                              f"at t={context.get_time():.3f}")
        rec = discrete_state.get_mutable_vector(self._guard_index).get_mutable_value()
        rec[:] = context.get_discrete_state(self._guard_index).get_value()
        bound = core.apply_guard(xn, q_before, m) > 0
        rec[0] += bound
        rec[2] = float(bound)
        d = core.guard.last_d_min
        rec[3] = min(d, 10.0)
        if d < rec[1]:
            rec[1] = d
        if bound:
            t = context.get_time()
            if rec[4] < 0.0 or t - rec[5] > HOLD_GAP_S:
                rec[4] = t
            rec[5] = t
            last = core.guard.last
            rec[6], rec[7], rec[8] = last["primitive"], last["obstacle"], min(d, 10.0)

    def guard_record(self, context) -> Optional[dict]:
        """The clearance guard's record in ``context`` (None when the guard is off): steps in which
        it bound and the smallest distance between a guarded shape and an obstacle it saw (m; 10 =
        none came within its activation distance's bounding test)."""
        if self._obstacles is None:
            return None
        rec = context.get_discrete_state(self._guard_index).get_value()
        return {"bound_steps": int(rec[0]), "bound_s": float(rec[0]) * self.period,
                "min_distance_m": float(rec[1])}

    def stop_record(self, context) -> Optional[str]:
        """Why the tray stopped, when it stopped because no contact-free way was left: the clearance
        guard is holding a part of the robot, the tray or the cup clear of an obstacle, and has
        been for at least HELD_BACK_S at the time of ``context`` (None otherwise, and without the
        guard). The robot then holds clear instead of pushing through; this names the part, the
        obstacle and the distance kept."""
        if self._obstacles is None:
            return None
        rec = context.get_discrete_state(self._guard_index).get_value()
        t = context.get_time()
        if rec[4] < 0.0 or t - rec[5] > HOLD_GAP_S or t - rec[4] < HELD_BACK_S:
            return None
        names = self.core.guard.prim.names
        i = int(rec[6])
        part = names[i] if 0 <= i < len(names) else ("the control sphere" if i >= len(names) else "a part")
        return (f"no contact-free passage: the clearance guard has held {part} {1000 * rec[8]:.0f} mm "
                f"from obstacle {int(rec[7])} for {t - rec[4]:.1f} s")

    def admittance_joint_velocity(self, x, omega) -> np.ndarray:
        """q̇ = (J_ω N)# ω: the absolute angular velocity ω (3, world) in the nullspace N of
        [J_rel (6); J_abs (3)] at the commanded joints of state ``x`` (damped, λ = 0.01)."""
        core = self.landing_core
        core.kin.evaluate(x[self._S.q])
        kin = core.kin
        _, J_rel, _, _ = core._relative_block(x, kin.p, kin.R, kin.Jv, kin.Jw)
        J = np.vstack([J_rel, 0.5 * kin.Jv])
        N = np.eye(14) - np.linalg.pinv(J, rcond=1e-6) @ J
        A = 0.5 * kin.Jw @ N
        return A.T @ np.linalg.solve(A @ A.T + 1e-4 * np.eye(3), np.asarray(omega, float))

    def _add_admittance(self, x, omega) -> None:
        omega = np.asarray(omega, float)
        if not np.all(np.isfinite(omega)):
            raise SensorError(f"CostpController: admittance_omega input is not finite: {omega}")
        if not omega.any():
            return
        S = self._S
        dq = self.admittance_joint_velocity(x, omega)
        q = x[S.q] + dq * self.period
        if self.config.clamp_joints:
            q = np.clip(q, self.landing_core.q_min, self.landing_core.q_max)
        x[S.q] = q
        x[S.qd] = x[S.qd] + dq

    # ------------------------------------------------------------------------------------------
    def _calc_left(self, context, output):
        x = self._x(context)
        S = self._S
        v = output.get_mutable_value()
        v[:7] = x[S.q.start:S.q.start + 7]
        v[7:] = x[S.qd.start:S.qd.start + 7]

    def _calc_right(self, context, output):
        x = self._x(context)
        S = self._S
        v = output.get_mutable_value()
        v[:7] = x[S.q.start + 7:S.q.stop]
        v[7:] = x[S.qd.start + 7:S.qd.stop]

    # absolute position / Jacobian of the commanded joints: the step stores them in the state
    # (StateLayout.p_abs / J_abs), so these ports are copies (no kinematics per port and tick)
    def _calc_abs_pos(self, context, output):
        output.get_mutable_value()[:] = self._x(context)[self._S.p_abs]

    def _calc_abs_jac(self, context, output):
        output.get_mutable_value()[:] = self._x(context)[self._S.J_abs]

    def _calc_q(self, context, output):
        output.SetFromVector(self._x(context)[self._S.q])

    def _calc_stack(self, context, output):
        stack = self.core.task_stack(self._x(context))
        if self._obstacles is not None:
            # the clearance guard, below the relative pose and the tilt (error: the smallest
            # guarded distance of the last step, m; active while it changed the command)
            rec = context.get_discrete_state(self._guard_index).get_value()
            stack.insert(1, {"name": "clearance_guard", "error": float(rec[3]), "activation": float(rec[2]),
                             "active": bool(rec[2] > 0.5)})
        output.set_value(stack)

    def _calc_tracking_error(self, context, output):
        x = self._x(context)
        q = self._measured_q(context)
        if self._fk_abs is not None:  # compiled kinematics (numba backend)
            self._fk_abs(q, *self._fk_args, self._pa_meas, self._Ja_meas)
            pa = self._pa_meas
        else:
            self._kin_meas.evaluate(q)
            p = self._kin_meas.p
            pa = 0.5 * (p[0] + p[1])
        output.SetFromVector(self.core.filtered_goal(x) - pa)

    def _calc_activations(self, context, output):
        self.core.activations(self._x(context), output.get_mutable_value())
