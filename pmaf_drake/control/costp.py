"""Cooperative set-based task priority (CoSTP) controller core: paper §V, §VI, §VIII in plain numpy.

`CostpCore.step(x, p_target, d_min)` advances the flat controller state ``x`` by one control period
(1 ms) in place. ``x`` layout: :class:`StateLayout` (documented field by field below); the Drake
system stores it as its discrete state, so nothing evolving lives on the object.

One step:
1. reference interpolation (Eqs. 54-55, `reference.py`) -> filtered goal p̂ and its velocity;
2. kinematics of the *commanded* joints (perfect low-level control, as paper and code);
3. task primitives: relative pose (equality, first, never disturbed), absolute funnel (Eq. 45,
   radius from d_min), tray tilt (Eqs. 46-48, set-based bound), joint limits (set-based per joint),
   optional σ_min; the tray yaw (an extension, `yaw_gain`) last, in the nullspace of all of them (or
   just above an inactive joint-limit centring, `yaw_above_centring`); below the absolute task the
   tilt is held as the 2-row line task (`tilt_line_below_absolute`), so the centring cannot tilt
   the tray;
4. set-based activation by conditions (i)-(iii) of §VI-A with hysteresis; active tasks keep their
   nominal order, deactivated ones drop below all active ones; or a fixed order (ablation);
5. prioritised resolution q̇ = u_1 + P_1 u_2 + P_{1:2} u_3 + ... with damped pseudo-inverses and
   exact projectors of the augmented Jacobians, linear blending Λ q̇_new + (1 − Λ) q̇_old over
   `blend_time` after each mode switch;
6. q <- q + q̇ T (clamped at the joint limits as a last resort).

This module is the numpy reference implementation: the test oracle of the same step compiled with
numba (`pmaf_drake/control/kernel.py`) and the real fallback for the configurations the compiled
step does not cover (resolution 'paper', the singular_value task). ``ControllerConfig.backend``
chooses by the rule of :func:`pmaf_drake.backend.choose`; ``CostpCore.backend`` says which one runs.
The same setting chooses the clearance guard's filter.
"""
from __future__ import annotations

import math

import numpy as np

from pmaf_drake.backend import choose
from pmaf_drake.control import tasks as tk
from pmaf_drake.control._fastlinalg import inv_small
from pmaf_drake.control.config import TASK_NAMES, ControllerConfig, canonical_task
from pmaf_drake.robot import Q_MAX, Q_MIN
from pmaf_drake.control.kinematics import DualArmKinematics
from pmaf_drake.control.reference import ReferenceLayout, reference_initialize, reference_step
from pmaf_drake.planning.config import PlannerConfig
from pmaf_drake.robot import QDD_MAX

REL, ABS, TILT, JL, SV = range(5)
N_TASKS = len(TASK_NAMES)

def _minus_rank_one(P: np.ndarray, a: np.ndarray, n2: float) -> np.ndarray:
    """P − a aᵀ / n2: the projector once the row a = P J (aᵀa = n2) is stacked (kernel: the same)."""
    return P - a[:, None] * (a * (1.0 / n2))


def wrap_pi(a: float) -> float:
    """a wrapped to [-π, π] (ties to even, as the compiled kernel's round)."""
    return a - 2.0 * math.pi * round(a / (2.0 * math.pi))


#: Layout of the `task_activations` logging vector (length ACTIVATION_SIZE), per TASK_NAMES order:
#: [activation Λ_i (5), priority rank (5; 0 = top, -1 = not scheduled), error (5), relative rotation
#: error deg, blend Λ, funnel radius m, v_act m/s].  Errors: relative position error m, funnel
#: distance d_CF m, tilt deg, max normalised joint offset |q - q_mid|/Δ, σ_min.
ACTIVATION_SIZE = 3 * N_TASKS + 4
ACT_SLICE = slice(0, N_TASKS)
RANK_SLICE = slice(N_TASKS, 2 * N_TASKS)
ERR_SLICE = slice(2 * N_TASKS, 3 * N_TASKS)
REL_ROT_IDX = 3 * N_TASKS
LAMBDA_IDX = 3 * N_TASKS + 1
RADIUS_IDX = 3 * N_TASKS + 2
VACT_IDX = 3 * N_TASKS + 3


class StateLayout:
    """Flat controller state. Every field is a slice or index into one float vector.

    q (14)             commanded joints, [left, right]
    qd (14)            last commanded joint velocity
    initialized (1)    1 once `initialize` ran
    p_rel0 (3), R_rel0 (9)   relative pose at the start (left EE in the right EE frame)
    H0 (9)             x_r^{1/2} rotation at the start (absolute frame = right EE * H0)
    l0 (3)             initial tilt line (world vertical seen from the absolute frame)
    active (5)         set-based activation flag per task (TASK_NAMES order)
    blocked (14)       joints whose limit row is stacked (set-based joint limits), current mode
    blocked_prev (14)  the same for the previous mode (during blending)
    order (5), order_prev (5)   task indices of the current / previous mode, -1 padded
    n_active (1), n_active_prev (1)   how many tasks of each order are active (the rest dropped)
    lam (1)            blending Λ from the previous mode (0) to the current one (1)
    tilt_prev, dcf_prev, sv_prev (1 each)   previous errors (their time evolution ė)
    errors (5), rel_rot_err (1), radius (1)   last task errors (for outputs/logging)
    since (5)          time since each task's activation flag last changed, s
    since_joint (14)   the same per joint (set-based joint limits)
    switches (1)       number of mode switches so far
    clamped (1)        number of steps in which the last-resort joint clamp acted
    p_abs (3), J_abs (42)   absolute position and its 3x14 Jacobian (row-major) of the commanded
                       joints q (outputs of the Drake system: stored so the ports are plain copies)
    v_abs_prev (3)     the absolute task's desired velocity of the last step (tray acceleration limit)
    yaw0 (1)           yaw of the hand line p_1 - p_2 at the start (target of the tray yaw task)
    qdd_peak, qdd_over (1 each)   the largest ratio so far of a commanded joint acceleration |Δq̇|/T
                       to the Panda's published limit (panda_kinematics.QDD_MAX), and the number of
                       steps above it (with ``command_limits`` after the shaping)
    qdd (14)           last commanded joint acceleration (command_limits: the jerk bound's start)
    reference (...)    see reference.ReferenceLayout
    """

    def __init__(self, buffer_size: int):
        o = 0

        def take(n):
            nonlocal o
            s = slice(o, o + n)
            o += n
            return s

        def one():
            nonlocal o
            o += 1
            return o - 1

        self.q = take(14)
        self.qd = take(14)
        self.initialized = one()
        self.p_rel0 = take(3)
        self.R_rel0 = take(9)
        self.H0 = take(9)
        self.l0 = take(3)
        self.active = take(N_TASKS)
        self.blocked = take(14)
        self.blocked_prev = take(14)
        self.order = take(N_TASKS)
        self.order_prev = take(N_TASKS)
        self.n_active = one()
        self.n_active_prev = one()
        self.lam = one()
        self.tilt_prev = one()
        self.dcf_prev = one()
        self.sv_prev = one()
        self.errors = take(N_TASKS)
        self.rel_rot_err = one()
        self.radius = one()
        self.since = take(N_TASKS)
        self.since_joint = take(14)
        self.switches = one()
        self.clamped = one()
        self.p_abs = take(3)
        self.J_abs = take(42)
        self.v_abs_prev = take(3)  # the absolute task's desired velocity of the last step
        self.yaw0 = one()  # yaw of the hand-to-hand line at the start (yaw task's target)
        self.qdd_peak = one()  # largest commanded joint acceleration so far / the Panda's limit
        self.qdd_over = one()  # steps whose commanded joint acceleration exceeded the Panda's limit
        self.qdd = take(14)  # last commanded joint acceleration (command_limits)
        self.ref = ReferenceLayout(o, buffer_size)
        self.size = self.ref.end


def kin_bases(kin: DualArmKinematics):
    """(left base 4x4, right base 4x4) of a DualArmKinematics."""
    return kin._T[0, :4, :4].copy(), kin._T[0, 4:, 4:].copy()


def _parse_order(names) -> list[int]:
    return [TASK_NAMES.index(canonical_task(n)) for n in names]


class CostpCore:
    """The CoSTP controller of the paper (numerical core, no Drake).

    Parameters: a validated :class:`ControllerConfig`; optional per-arm joint limits (7 or 14) and a
    kinematics object (default: the two Pandas of :mod:`pmaf_drake.robot`); ``v_max``, the
    planner's speed limit, which caps the reference's segment speed unless ``config.v_max`` is set
    (the planner's default when not given); with ``config.clearance_guard`` the robots' collision
    ``primitives`` (:class:`pmaf_drake.control.clearance.Primitives`, e.g. from
    `pmaf_drake.scene.guard_primitives`), applied by :meth:`apply_guard`.
    """

    def __init__(self, config: ControllerConfig | None = None, q_min=None, q_max=None,
                 kinematics: DualArmKinematics | None = None, v_max: float = PlannerConfig.v_max,
                 primitives=None):
        cfg = config or ControllerConfig()
        cfg.validate("controller")
        self.cfg = cfg
        # segment speed cap: the config's, else the planner's v_max
        self.v_max = float(cfg.v_max if cfg.v_max is not None else v_max)
        self.kin = kinematics or DualArmKinematics()
        self.layout = StateLayout(cfg.target_buffer)
        qmin = np.resize(np.asarray(Q_MIN if q_min is None else q_min, float), 14)
        qmax = np.resize(np.asarray(Q_MAX if q_max is None else q_max, float), 14)
        if np.any(qmax <= qmin):
            raise ValueError("joint limits: every q_max must exceed q_min")
        red = np.zeros(14) if not cfg.joint_range_reduction else np.resize(
            np.asarray(cfg.joint_range_reduction, float), 14)
        mid = 0.5 * (qmin + qmax)
        half = 0.5 * (qmax - qmin) * (1.0 - red)
        self.q_min, self.q_max = mid - half, mid + half  # effective (possibly reduced) limits
        self.q_mid, self.half_range = mid, half
        # the Panda's accepted change of each joint velocity in one step (the report qdd_peak/_over)
        self.dqd_panda = np.r_[QDD_MAX, QDD_MAX] * cfg.control_period
        self.T = cfg.control_period
        # activation thresholds
        self.tilt_bound = math.radians(cfg.tilt_bound_deg)
        self.tilt_on = math.radians(cfg.tilt_bound_deg - cfg.tilt_activation_margin_deg)
        self.tilt_off = math.radians(cfg.tilt_bound_deg - cfg.tilt_activation_margin_deg
                                     - cfg.tilt_hysteresis_deg)
        self.jl_on = 1.0 - cfg.joint_limit_margin
        self.jl_off = 1.0 - cfg.joint_limit_margin - cfg.joint_limit_hysteresis
        prio = [t for t in _parse_order(cfg.priority_order) if t != REL]
        inact = [t for t in _parse_order(cfg.inactive_order) if t != REL]
        fixed = [t for t in _parse_order(cfg.fixed_order) if t != REL]
        for t in prio:  # every scheduled task needs a place among the inactive ones too
            if t not in inact:
                inact.append(t)
        inact = [t for t in inact if t in prio]
        if not cfg.singular_value_task:
            prio = [t for t in prio if t != SV]
            inact = [t for t in inact if t != SV]
            fixed = [t for t in fixed if t != SV]
        else:
            if SV not in prio:
                prio.append(SV)
            if SV not in inact:
                inact.append(SV)
        self.priority = prio
        self.inactive = inact
        self.fixed = fixed
        self.blend_step = 1.0 if cfg.blend_time <= 0 else self.T / cfg.blend_time
        # scratch (not state): reused every step
        self._Jrel = np.empty((6, 14))
        self._Jrp = np.empty((9, 14))
        self._rhs2 = np.zeros((9, 2))
        self._e6 = np.zeros(6)
        self._sk = np.zeros((3, 3))
        self._no_block = np.zeros(14, dtype=bool)
        self._vee_a = np.array([7, 2, 3])  # E[2,1], E[0,2], E[1,0]
        self._vee_b = np.array([5, 6, 1])  # E[1,2], E[2,0], E[0,1]
        self._I14 = np.eye(14)
        self._lam_rel = cfg.relative_damping * np.eye(6)
        self._lam_abs = cfg.absolute_damping * np.eye(3)
        self._invT = 1.0 / self.T
        self._k_rel = cfg.relative_gain / self.T
        self._sel = np.eye(14)
        self._kin_out = DualArmKinematics(kin_bases(self.kin)[0], kin_bases(self.kin)[1])
        self._last = {}  # last step's task quantities (scratch, not state; see `last`)
        self._snap = None
        # --- whole-body clearance guard (extension, control/clearance.py; applied after the step) ---
        self.guard = None
        if cfg.clearance_guard:
            if primitives is None:
                raise ValueError("controller.clearance_guard needs the robots' collision primitives "
                                 "(pmaf_drake.scene.robot_collision_primitives)")
            from pmaf_drake.control.clearance import ClearanceGuard

            self.guard = ClearanceGuard(primitives, cfg.clearance_distance, cfg.clearance_activation,
                                        cfg.clearance_gain, kinematics=DualArmKinematics(*kin_bases(self.kin)),
                                        max_speed=cfg.max_joint_speed, backend=cfg.backend)
        # --- the command stream shaped to the Panda's limits (control/command_limits.py) ---
        self.limits = None
        if cfg.command_limits:
            from pmaf_drake.control.command_limits import CommandLimits

            self.limits = CommandLimits.panda(self.q_min, self.q_max, self.T, cfg.command_limit_fraction)
            self._qd_shaped = np.zeros(14)
            self._a_shaped = np.zeros(14)
        # --- backend: the compiled step (control/kernel.py) or this module's numpy step ---
        from pmaf_drake.control import kernel as _kn
        self.backend = choose(cfg.backend, "controller backend", _kn.kernel_supports(cfg))
        self._i_init = self.layout.initialized
        self._size = self.layout.size
        self._kernel = None
        if self.backend == "numba":
            self._kernel = _kn.costp_step
            self._kargs = _kn.pack_params(self)
            self._snap = np.zeros(self.layout.ref.buffer.start)
            self._snap_dmin = math.nan
            self._snap_valid = False

    # ------------------------------------------------------------------------------------------
    def new_state(self) -> np.ndarray:
        return np.zeros(self.layout.size)

    def initialize(self, x: np.ndarray, q0: np.ndarray) -> None:
        """Start at the joints q0 (14): at rest, reference at the start absolute position."""
        q0 = np.asarray(q0, float).reshape(14)
        if not np.all(np.isfinite(q0)):
            raise ValueError(f"controller initial joints contain non-finite values: {q0}")
        S = self.layout
        x[:] = 0.0
        x[S.q] = q0
        self.kin.evaluate(q0)
        p, R = self.kin.p, self.kin.R
        p_rel, R_rel = tk.relative_pose(p, R)
        x[S.p_rel0] = p_rel
        x[S.R_rel0] = R_rel.reshape(-1)
        H0 = tk.rotation_sqrt(R_rel)
        x[S.H0] = H0.reshape(-1)
        x[S.l0] = tk.tilt_line(R[1] @ H0)
        order = [REL] + (self.fixed if not self.cfg.switching else self.inactive)
        x[S.order] = -1
        x[S.order.start:S.order.start + len(order)] = order
        x[S.order_prev] = x[S.order]
        n_act = len(order) if not self.cfg.switching else 1
        x[S.n_active] = n_act
        x[S.n_active_prev] = n_act
        # start blending from the relative-pose-only mode (at rest: zero velocity), so that the
        # commanded velocity rises continuously from 0 at t = 0
        x[S.order_prev] = -1
        x[S.order_prev.start] = REL
        x[S.n_active_prev] = 1
        x[S.lam] = 0.0
        reference_initialize(x, S.ref, 0.5 * (p[0] + p[1]))
        x[S.p_abs] = 0.5 * (p[0] + p[1])
        x[S.J_abs] = (0.5 * self.kin.Jv).reshape(-1)
        x[S.yaw0] = math.atan2(p[0][1] - p[1][1], p[0][0] - p[1][0])
        x[S.initialized] = 1.0

    # ------------------------------------------------------------------------------------------
    def _relative_block(self, x, p, R, Jv, Jw):
        """Relative pose task in world axes (same nullspace and same damped solution as the
        right-end-effector-frame form of tasks.relative_jacobian, since the two differ by an
        orthogonal row rotation). Returns (e6, J6, u_rel, P_rel)."""
        cfg, S = self.cfg, self.layout
        d12 = p[0] - p[1]
        J = self._Jrel
        J[:3] = Jv
        J[3:] = Jw
        d0, d1, d2 = d12.tolist()
        sk = self._sk
        sk[0, 1] = -d2
        sk[0, 2] = d1
        sk[1, 0] = d2
        sk[1, 2] = -d0
        sk[2, 0] = -d1
        sk[2, 1] = d0
        J[:3, 7:] = sk @ Jw[:, 7:] - Jv[:, 7:]
        J[3:, 7:] = -Jw[:, 7:]
        e = self._e6
        e[:3] = R[1] @ x[S.p_rel0] - d12
        E = (R[1] @ x[S.R_rel0].reshape(3, 3)) @ R[0].T  # rotation from current to desired R_1
        e[3:] = 0.5 * (E.take(self._vee_a) - E.take(self._vee_b))  # sin(angle) * axis
        G = J @ J.T
        Gi = inv_small(G)
        Gd = inv_small(G + self._lam_rel)
        if not (math.isfinite(Gi[0, 0]) and math.isfinite(Gd[0, 0])) or G.trace() * Gi.trace() > 1e12:
            V, w = tk.row_space_basis(J)  # rank-deficient: rank-revealing path
            A = V.T @ J
            u_rel = (A.T / (w + cfg.relative_damping)) @ (V.T @ (self._k_rel * e))
            P_rel = self._I14 - (A.T / w) @ A
        else:
            u_rel = J.T @ (Gd @ (self._k_rel * e))
            P_rel = self._I14 - J.T @ (Gi @ J)
        return e, J, u_rel, P_rel

    def _lower_task_quantities(self, x, q, qd_prev, d_min):
        """Errors, Jacobian rows and joint velocities of every task; updates activation flags.

        Kept in one piece, in the order of the compiled step (`control/kernel.py` ``costp_step``),
        which it is the test oracle of: the two are compared task by task."""
        cfg, S, T = self.cfg, self.layout, self.T
        kin = self.kin
        p, R, Jv, Jw = kin.p, kin.R, kin.Jv, kin.Jw
        L = {}
        # --- relative pose (equality task, first) ---
        e_rel, Jrel, u_rel, P_rel = self._relative_block(x, p, R, Jv, Jw)
        L["e_rel"], L["J_rel"], L["u_rel"], L["P_rel"] = e_rel, Jrel, u_rel, P_rel
        # --- absolute position funnel + feed-forward (Eqs. 45, 56, 57) ---
        ref = S.ref
        J_pa = 0.5 * Jv  # midpoint: ½[J_v,1  J_v,2]
        # 3-vectors as Python floats (numpy's call overhead dominates on 3 elements)
        (p1x, p1y, p1z), (p2x, p2y, p2z) = p.tolist()
        pax, pay, paz = 0.5 * (p1x + p2x), 0.5 * (p1y + p2y), 0.5 * (p1z + p2z)
        gx, gy, gz, gpx, gpy, gpz = x[ref.igf.start:ref.igf_prev.stop].tolist()  # igf, igf_prev
        ex, ey, ez = gpx - pax, gpy - pay, gpz - paz  # error before this step's reference advance
        iT = self._invT
        vfx, vfy, vfz = (gx - gpx) * iT, (gy - gpy) * iT, (gz - gpz) * iT
        d_cf = math.sqrt(ex * ex + ey * ey + ez * ez)
        rho = tk.funnel_radius(d_min, cfg.funnel_radius_min, cfg.funnel_radius_max,
                               cfg.funnel_dmin_near, cfg.funnel_dmin_far)
        r2 = d_cf / rho
        g = cfg.funnel_inner_gain + (1.0 - cfg.funnel_inner_gain) * min(1.0, r2 * r2)
        gain = cfg.absolute_gain * g * iT
        if gain * d_cf > cfg.max_correction_speed:
            gain = cfg.max_correction_speed / d_cf
        if cfg.max_tray_acceleration > 0 and gain * d_cf * gain > cfg.max_tray_acceleration:
            # with a bounded acceleration a dead-beat correction overshoots (and cycles): correct
            # no faster than the tray can brake over the error at half the limit, v = sqrt(a d)
            gain = math.sqrt(cfg.max_tray_acceleration / d_cf)
        v_abs = np.array((vfx + gain * ex, vfy + gain * ey, vfz + gain * ez))
        if cfg.max_tray_acceleration > 0:
            # Tray acceleration limit: the desired tray velocity moves from its value of the last
            # step by at most a_max T (a rate limit on the absolute task's reference; the tasks above
            # it are not slowed).
            v_prev = x[S.v_abs_prev]
            dv = v_abs - v_prev
            n_dv = math.sqrt(float(dv @ dv))
            dv_max = cfg.max_tray_acceleration * T
            if n_dv > dv_max:
                v_abs = v_prev + dv * (dv_max / n_dv)
        x[S.v_abs_prev] = v_abs
        L["v_abs"] = v_abs
        e_old = np.array((ex, ey, ez))
        p_a = (pax, pay, paz)
        if cfg.resolution == "paper":
            v_ff = np.array((vfx, vfy, vfz))
            v_c = gain * e_old
        if cfg.resolution == "paper":
            # Feed-forward (56) and correction (57) through the damped inverse of [J_xr; J_pa] (the
            # relative pose is respected), each rescaled so that its absolute-position speed is
            # exact (the damping only picks the direction), as Eqs. (56)-(57) and the code do.
            Jrp = self._Jrp
            Jrp[:6] = Jrel
            Jrp[6:] = J_pa
            rhs = self._rhs2
            rhs[6:, 0] = v_ff
            rhs[6:, 1] = v_c
            U = tk.damped_pinv_apply(Jrp, rhs, cfg.absolute_damping)  # (14, 2)
            JU = J_pa @ U
            n_want = np.sqrt(np.einsum("ij,ij->j", rhs[6:], rhs[6:]))
            n_have = np.sqrt(np.einsum("ij,ij->j", JU, JU))
            scale = np.minimum(n_want / np.maximum(n_have, 1e-12), cfg.max_rescale)
            L["u_abs"] = U @ scale
        if cfg.funnel_rows == 3 or d_cf < 1e-9:
            rows_abs = J_pa
        else:
            rows_abs = ((2.0 * e_old) @ J_pa)[None, :]
        L["p_a"], L["J_pa"], L["e_abs"], L["d_cf"], L["radius"] = p_a, J_pa, e_old, d_cf, rho
        L["rows_abs"] = rows_abs
        # --- tilt (Eqs. 46-48, the code's line variant l = r* k r) ---
        # l = R_aᵀ e_z (row 2 of R_a); dl/dt = R_aᵀ [e_z]× ω_a with ω_a = ½(ω_1 + ω_2) (exact while
        # the relative rotation is held); f = |l - l0|², J_f = 2 (l - l0)ᵀ R_aᵀ [e_z]× J_ω,a,
        # which with w = R_a (l - l0) is w_y J_ω,x - w_x J_ω,y (the ½ of ω_a cancels the 2).
        R_a = R[1] @ x[S.H0].reshape(3, 3)
        ra0, ra1, (lx, ly, lz) = R_a.tolist()
        l0x, l0y, l0z = x[S.l0].tolist()
        dx, dy, dz = lx - l0x, ly - l0y, lz - l0z
        f = dx * dx + dy * dy + dz * dz
        w0 = ra0[0] * dx + ra0[1] * dy + ra0[2] * dz
        w1 = ra1[0] * dx + ra1[1] * dy + ra1[2] * dz
        J_f = w1 * Jw[0] - w0 * Jw[1]
        c = lx * l0x + ly * l0y + lz * l0z
        # φ = atan2(|l × l0|, l·l0): acos(l·l0) loses half the digits near zero tilt
        cx, cy, cz = ly * l0z - lz * l0y, lz * l0x - lx * l0z, lx * l0y - ly * l0x
        phi = math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), c)
        nJ = float(J_f @ J_f)
        fdot = -cfg.tilt_gain * self._invT * f  # desired ḟ (drive the line back to its start)
        L["fdot"] = fdot
        # The tray's line as a 2-row task: the components e = Bᵀ l of l across l0 (B = [b1 b2], an
        # orthonormal basis of the plane across l0) and their Jacobian Bᵀ J_l (Eq. 53's J_lzerr),
        # well conditioned at zero tilt where the gradient of f vanishes.
        J_l = tk.tilt_line_jacobian(R_a, 0.5 * Jw)
        B = np.array(tk.line_basis(l0x, l0y, l0z)).reshape(2, 3)
        rows_line = B @ J_l
        e_line = B @ np.array((lx, ly, lz))
        rows_tilt = rows_line if nJ < 1e-16 else J_f[None, :]
        L["tilt"], L["f_tilt"], L["J_f"], L["rows_tilt"] = phi, f, J_f, rows_tilt
        L["rows_line"], L["e_line"] = rows_line, e_line
        L["nJ_f"] = nJ
        L["R_a"] = R_a
        if cfg.resolution == "paper":
            L["u_tilt"] = J_f * (fdot / (nJ + cfg.tilt_damping))
        # --- joint limits (set-based per joint; centring primitive s) ---
        s, J_s, n = tk.joint_limit_primitive(q, self.q_mid, self.half_range,
                                             cfg.joint_limit_exponent, cfg.joint_limit_normalized)
        nJs = float(J_s @ J_s)
        u_jl = J_s * ((-0.5 * cfg.joint_limit_gain * s) / (nJs + cfg.joint_limit_damping))
        m = max(u_jl.max(), -u_jl.min())
        if m > cfg.joint_limit_max_speed:
            u_jl *= cfg.joint_limit_max_speed / m
        L["s"], L["J_s"], L["n"], L["u_jl"] = s, J_s, n, u_jl
        # --- tray yaw (lowest priority, optional): yaw of d = p_1 - p_2, ψ = atan2(d_y, d_x);
        # ψ̇ = (d_x ḋ_y - d_y ḋ_x) / (d_x² + d_y²) with ḋ = [J_v,1  -J_v,2] q̇ ---
        if cfg.yaw_gain > 0:
            dxh, dyh = p1x - p2x, p1y - p2y
            h2 = dxh * dxh + dyh * dyh
            Jd = np.concatenate((Jv[:, :7], -Jv[:, 7:]), axis=1)
            L["J_yaw"] = (dxh * Jd[1] - dyh * Jd[0]) / max(h2, 1e-12)
            e_yaw = wrap_pi(x[S.yaw0] - math.atan2(dyh, dxh))
            L["e_yaw"] = e_yaw
            L["yaw_dot"] = max(-cfg.yaw_max_rate, min(cfg.yaw_max_rate, cfg.yaw_gain * e_yaw))
        # --- optional σ_min of the cooperative position Jacobian [J_rel; J_pa] ---
        if cfg.singular_value_task:
            sig, J_sig = self._sigma_gradient(q)
            nJ = float(J_sig @ J_sig)
            sdot = cfg.singular_value_gain * max(0.0, cfg.singular_value_min * 2.0 - sig)
            u_sv = J_sig * (sdot / (nJ + cfg.singular_value_damping))
            L["sigma"], L["J_sig"], L["u_sv"], L["sdot"] = sig, J_sig, u_sv, sdot
        # --- activation flags (conditions (i)-(iii), hysteresis), ė from the last step ---
        act = x[S.active]
        since = x[S.since]
        since += T
        dwell = cfg.min_dwell_time
        db = cfg.rate_deadband
        inf = math.inf
        act[REL] = 1.0
        old = act.copy()
        dphi = (phi - x[S.tilt_prev]) / T
        act[TILT] = tk.update_activation(bool(act[TILT]), phi, dphi, -inf, self.tilt_bound, -inf,
                                         self.tilt_on, -inf, self.tilt_off, db, since[TILT] >= dwell)
        dd = (d_cf - x[S.dcf_prev]) / T
        act[ABS] = tk.update_activation(bool(act[ABS]), d_cf, dd, -inf, rho, -inf, rho, -inf,
                                        (1.0 - cfg.funnel_hysteresis) * rho, db, since[ABS] >= dwell)
        # per joint, on the normalised offset n_i (set |n_i| < 1, activation at jl_on, release
        # below jl_off); the joint's own velocity is its ė
        an = np.abs(n)
        sj = x[S.since_joint]
        sj += T
        if an.max() < self.jl_on and not act[JL]:
            blocked = self._no_block  # fast path: far from every limit, nothing blocked
        else:
            blocked_old = x[S.blocked] > 0.5
            outward = np.sign(n) * qd_prev  # > 0: moving toward the nearer limit
            on = (an >= self.jl_on) & (outward > db)
            release = (an < self.jl_off) | ((an >= 1.0) & (outward < -db) & (sj >= dwell))
            blocked = (blocked_old & ~release) | (~blocked_old & on)
            sj[blocked != blocked_old] = 0.0
            act[JL] = 1.0 if blocked.any() else 0.0
        if cfg.singular_value_task:
            dsig = (L["sigma"] - x[S.sv_prev]) / T
            smin = cfg.singular_value_min
            act[SV] = tk.update_activation(bool(act[SV]), L["sigma"], dsig, smin, inf, smin, inf,
                                           1.2 * smin, inf, db, since[SV] >= dwell)
            x[S.sv_prev] = L["sigma"]
        since[act != old] = 0.0
        x[S.tilt_prev] = phi
        x[S.dcf_prev] = d_cf
        L["blocked"] = blocked
        # errors for logging
        err = x[S.errors]
        e0, e1, e2, e3, e4, e5 = e_rel.tolist()
        err[REL] = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        err[ABS] = d_cf
        err[TILT] = math.degrees(phi)
        err[JL] = float(an.max())
        err[SV] = L.get("sigma", 0.0)
        x[S.rel_rot_err] = math.degrees(math.sqrt(e3 * e3 + e4 * e4 + e5 * e5))
        x[S.radius] = rho
        return L

    def _sigma_gradient(self, q):
        """σ_min of [J_rel; J_pa] and its gradient by central differences (optional task, slow)."""
        kin = self.kin

        def sigma(qq):
            kin.evaluate(qq)
            J = np.vstack([tk.relative_jacobian(kin.p, kin.R, kin.Jv, kin.Jw), 0.5 * kin.Jv])
            return float(np.linalg.svd(J, compute_uv=False)[-1])

        h = 1e-6
        grad = np.empty(14)
        for i in range(14):
            dq = np.zeros(14)
            dq[i] = h
            grad[i] = (sigma(q + dq) - sigma(q - dq)) / (2 * h)
        s0 = sigma(q)  # leaves kin evaluated at q again
        return s0, grad

    # ------------------------------------------------------------------------------------------
    def _task_u_rows(self, L, t, blocked):
        if t == ABS:
            return L["u_abs"], L["rows_abs"]
        if t == TILT:
            return L["u_tilt"], L["rows_tilt"]
        if t == JL:
            # The set-based constraint is the blocked joints' rows; the centring gradient is not
            # stacked (it is a preference, and would cost the tasks below one more DOF).
            return L["u_jl"], self._sel[blocked] if blocked.any() else None
        return L["u_sv"], L["J_sig"][None, :]

    def mode_velocity(self, L, order, blocked) -> np.ndarray:
        """Joint velocity of one mode (task order + blocked joints)."""
        if self.cfg.resolution == "paper":
            us, rows = [], []
            for t in order:
                if t <= 0:
                    continue
                u, r = self._task_u_rows(L, t, blocked)
                us.append(u)
                rows.append(r)
            if self.cfg.yaw_gain > 0:
                J = L["J_yaw"]
                us.append(J * (L["yaw_dot"] / (float(J @ J) + self.cfg.yaw_damping)))
                rows.append(J[None, :])
            return tk.prioritized_velocity(L["u_rel"], L["P_rel"], us, rows)
        return self._recursive_velocity(L, order, blocked)

    def _recursive_velocity(self, L, order, blocked) -> np.ndarray:
        """Recursive resolution: each task adds (J_i P_{1:i-1})# (ẋ_i* − J_i q̇_{1:i-1}), i.e. it is
        executed exactly in the nullspace of the augmented Jacobian of all tasks above it,
        compensating what they already do (the damped inverse only picks the direction; the abs
        task is rescaled to its exact Cartesian speed like Eqs. 56-57).

        Below the absolute task, with `absolute_projector_damping` > 0, the tasks are resolved in
        coordinates z with q̇ += Q Δz, Q = P − Aᵀ C A (A = J_pa P, C of
        `tasks.damped_projector_root_weights`): Q² is the absolute task's projector with its weak
        directions removed only in part, and the tasks below keep an exact projector P in z
        (J_i Q in place of J_i), so they stay exactly prioritised among themselves and every task
        above the absolute one stays exact."""
        cfg = self.cfg
        qd = L["u_rel"].copy()
        P = L["P_rel"]
        Q = None  # set below the absolute task when its projector is damped
        n = len(order)
        hold = cfg.joint_limit_hold and cfg.switching
        yaw = cfg.yaw_gain > 0
        yaw_done = False
        abs_done = False
        for k in range(1, n):
            t = order[k]
            last = k == n - 1 and not yaw  # the yaw task, when on, comes after every task
            if t == ABS:
                abs_done = True
                J = L["J_pa"]
                A = J @ P
                G = A @ A.T
                Gd = inv_small(G + self._lam_abs)
                r = L["v_abs"] - J @ qd
                d = A.T @ (Gd @ r)
                Ad = A @ d
                nh = math.sqrt(float(Ad @ Ad))
                if nh > 1e-12:
                    nw = math.sqrt(float(r @ r))
                    d *= min(nw / nh, cfg.max_rescale)
                if math.isfinite(d[0]):
                    qd += d
                if not last:
                    eps2 = cfg.absolute_projector_damping
                    if L["rows_abs"] is J and eps2 > 0:
                        Q = P - A.T @ (tk.damped_projector_root_weights(G, eps2) @ A)
                        P = self._I14
                    elif L["rows_abs"] is J:
                        Gi = inv_small(G)
                        # an inverse Gram matrix beyond condition ~1e8 amplifies rounding into the
                        # tasks below (1e-7 between the backends at 1e10): the rank-revealing path
                        if math.isfinite(Gi[0, 0]) and G.trace() * Gi.trace() < 1e8:
                            P = P - A.T @ (Gi @ A)
                        else:
                            P = tk.project_out_rows(P, J)
                    else:
                        P = tk.project_out_rows(P, L["rows_abs"])
            elif t == TILT and abs_done and cfg.tilt_line_below_absolute:
                # below the absolute task (the tilt inside its set): hold the tray's line, both
                # tilt directions, so the tasks below (the joint-limit centring) cannot turn it
                Jl = L["rows_line"]
                Jz = Jl if Q is None else Jl @ Q
                A = Jz @ P
                r = -(cfg.tilt_gain * self._invT) * L["e_line"] - Jl @ qd
                dz = tk.damped_pinv_apply(A, r, cfg.tilt_damping)
                qd += dz if Q is None else Q @ dz
                if not last:
                    P = tk.project_out_rows(P, Jz)
            elif t == TILT:
                J = L["J_f"]
                Jz = J if Q is None else J @ Q
                a = Jz @ P
                n2 = float(a @ a)
                dz = a * ((L["fdot"] - float(J @ qd)) / (n2 + cfg.tilt_damping))
                qd += dz if Q is None else Q @ dz
                if not last:
                    if n2 > 1e-9 * L["nJ_f"] and L["rows_tilt"].shape[0] == 1:
                        P = _minus_rank_one(P, a, n2)
                    else:
                        P = tk.project_out_rows(P, L["rows_tilt"] if Q is None else L["rows_tilt"] @ Q)
            elif t == JL:
                if yaw and abs_done and cfg.yaw_above_centring:
                    # the tray yaw before the centring, which then moves only the arms' own
                    # self-motion
                    a, n2 = self._yaw_row(L, P, qd, Q)
                    if n2 > 1e-12:
                        P = _minus_rank_one(P, a, n2)
                    yaw_done = True
                if abs_done or not hold:
                    # centring in the remaining self-motion
                    qd += P @ L["u_jl"] if Q is None else Q @ (P @ (Q @ L["u_jl"]))
                elif cfg.joint_limit_hold_centring > 0:
                    qd += cfg.joint_limit_hold_centring * (P @ L["u_jl"])  # holding: slow centring
                if blocked.any():
                    Sb = self._sel[blocked]
                    Sz = Sb if Q is None else Q[blocked]  # Sb Q (Q symmetric)
                    A = Sz @ P
                    # blocked joints: cancel any outward velocity the tasks above command
                    qb = Sb @ qd
                    out = np.sign(L["n"][blocked])
                    r = -np.where(qb * out > 0.0, qb, 0.0)
                    if np.any(r != 0.0):
                        dz = tk.damped_pinv_apply(A, r, cfg.joint_limit_damping)
                        qd += dz if Q is None else Q @ dz
                    if not last:
                        P = tk.project_out_rows(P, Sz)
            elif t == SV:
                J = L["J_sig"]
                Jz = J if Q is None else J @ Q
                a = Jz @ P
                n2 = float(a @ a)
                dz = a * ((L["sdot"] - float(J @ qd)) / (n2 + cfg.singular_value_damping))
                qd += dz if Q is None else Q @ dz
                if not last:
                    P = tk.project_out_rows(P, Jz[None, :])
        if yaw and not yaw_done:
            self._yaw_row(L, P, qd, Q)
        return qd

    def _yaw_row(self, L, P, qd, Q=None):
        """The tray yaw as a one-row task in the nullspace P: q̇ += a (ψ̇* − J_ψ q̇)/(aᵀa + λ),
        a = P J_ψ (in place; with Q, a = P Q J_ψ in z and q̇ += Q Δz); returns (a, aᵀa) for the
        projector of what comes below."""
        J = L["J_yaw"]
        a = P @ J if Q is None else P @ (Q @ J)
        n2 = float(a @ a)
        dz = a * ((L["yaw_dot"] - float(J @ qd)) / (n2 + self.cfg.yaw_damping))
        qd += dz if Q is None else Q @ dz
        return a, n2

    def desired_mode(self, x):
        """(order, n_active): relative pose first, active set-based tasks in nominal order, then the
        deactivated ones (still executed, in the self-motion of all active ones)."""
        S = self.layout
        if not self.cfg.switching:
            order = [REL] + self.fixed
            return order, len(order)
        act = x[S.active].tolist()
        on = [t for t in self.priority if act[t] > 0.5]
        off = [t for t in self.inactive if act[t] <= 0.5]
        return [REL] + on + off, 1 + len(on)

    # ------------------------------------------------------------------------------------------
    def step(self, x: np.ndarray, p_target: np.ndarray, d_min: float) -> np.ndarray:
        """Advance the state by one control period; returns the commanded joint velocity (view)."""
        S, cfg, T = self.layout, self.cfg, self.T
        if x[S.initialized] < 0.5:
            raise ValueError("CostpCore.step: state not initialised (call initialize(x, q0) first)")
        p_target = np.asarray(p_target, float)
        if not (math.isfinite(p_target[0]) and math.isfinite(p_target[1]) and math.isfinite(p_target[2])):
            raise ValueError(f"controller reference position is not finite: {p_target}")
        if math.isnan(d_min):
            raise ValueError("controller input d_min is NaN")
        if self.backend == "numba":
            if x.shape != (S.size,) or x.dtype != np.float64:
                raise ValueError(f"CostpCore.step: state must be a float64 vector of size {S.size}, "
                                 f"got shape {x.shape}, dtype {x.dtype}")
            self._kernel(x, float(p_target[0]), float(p_target[1]), float(p_target[2]), float(d_min),
                         *self._kargs, self._snap)
            self._snap_dmin = float(d_min)
            self._snap_valid = True
            self._last = None
            return x[S.qd]
        return self._step_numpy(x, p_target, d_min)

    def step_xyz(self, x: np.ndarray, px: float, py: float, pz: float, d_min: float) -> None:
        """:meth:`step` with the reference position as three Python floats and no return value
        (the Drake system's 1 kHz entry point: no array conversions, same checks)."""
        if x[self._i_init] < 0.5:
            raise ValueError("CostpCore.step: state not initialised (call initialize(x, q0) first)")
        if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz)):
            raise ValueError(f"controller reference position is not finite: {(px, py, pz)}")
        if d_min != d_min:
            raise ValueError("controller input d_min is NaN")
        if self._kernel is not None:
            if x.shape[0] != self._size:  # the compiled step does not check bounds
                raise ValueError(f"CostpCore.step_xyz: state must have size {self._size}, got {x.shape}")
            self._kernel(x, px, py, pz, d_min, *self._kargs, self._snap)
            self._snap_dmin = d_min
            self._snap_valid = True
            self._last = None
        else:
            self._step_numpy(x, np.array((px, py, pz)), d_min)

    def _step_numpy(self, x: np.ndarray, p_target: np.ndarray, d_min: float) -> np.ndarray:
        """The numpy reference step (backend 'numpy')."""
        S, cfg, T = self.layout, self.cfg, self.T
        reference_step(x, S.ref, p_target, T, cfg.planner_period, self.v_max, cfg.speed_ramp,
                       cfg.goal_filter)
        q = x[S.q]
        self.kin.evaluate(q)
        qd_prev = x[S.qd].copy()
        L = self._lower_task_quantities(x, q, qd_prev, d_min)
        # --- mode switching with blending ---
        order_new, n_new = self.desired_mode(x)
        blocked_new = L["blocked"]
        cur = [int(t) for t in x[S.order].tolist() if t >= 0]
        blocked_cur = x[S.blocked] > 0.5
        lam = x[S.lam]
        # A mode is the order plus the stacked joint-limit rows; the activation count alone does
        # not change the velocity (e.g. the funnel leaving its set while already first inactive).
        same_cur = order_new == cur and not (blocked_new ^ blocked_cur).any()
        if same_cur:
            x[S.n_active] = n_new
        else:
            prev = [int(t) for t in x[S.order_prev] if t >= 0]
            same_prev = order_new == prev and not (blocked_new ^ (x[S.blocked_prev] > 0.5)).any()
            if lam >= 1.0 or same_prev:
                # start a blend from the current mode (or reverse the running one)
                x[S.order_prev] = x[S.order]
                x[S.n_active_prev] = x[S.n_active]
                x[S.blocked_prev] = x[S.blocked]
                x[S.order] = -1
                x[S.order.start:S.order.start + len(order_new)] = order_new
                x[S.n_active] = n_new
                x[S.blocked] = blocked_new
                lam = 0.0 if lam >= 1.0 else 1.0 - lam
                x[S.switches] += 1
            # else: a blend is running; the new request waits until it has finished
        lam = min(1.0, lam + self.blend_step)
        x[S.lam] = lam
        order = [int(t) for t in x[S.order].tolist() if t >= 0]
        qd = self.mode_velocity(L, order, x[S.blocked] > 0.5)
        if lam < 1.0:
            order_p = [int(t) for t in x[S.order_prev] if t >= 0]
            qd_p = self.mode_velocity(L, order_p, x[S.blocked_prev] > 0.5)
            qd = lam * qd + (1.0 - lam) * qd_p
        # --- speed cap (uniform scaling keeps every task's direction and the priorities) ---
        vmax = max(qd.max(), -qd.min())
        if vmax > cfg.max_joint_speed:
            qd = qd * (cfg.max_joint_speed / vmax)
        # --- tray acceleration cap: scales the change of q̇ below the relative pose ---
        if cfg.tray_acceleration_cap > 0:
            dqd = qd - qd_prev
            a_tray = float(np.linalg.norm(0.5 * (self.kin.Jv @ dqd))) * self._invT
            if a_tray > cfg.tray_acceleration_cap:
                # q̇ = u_rel + w, w in range(P_rel): keep the relative part new, move the nullspace
                # part from its previous value, b = u_rel + P_rel q̇_prev (speed cap factor included)
                k = 1.0 if vmax <= cfg.max_joint_speed else cfg.max_joint_speed / vmax
                b = k * L["u_rel"] + L["P_rel"] @ qd_prev
                qd = b + (cfg.tray_acceleration_cap / a_tray) * (qd - b)
        # --- integrate (perfect low-level control), last-resort clamp at the limits ---
        q_new = q + qd * T
        if cfg.clamp_joints:
            if (q_new > self.q_max).any() or (q_new < self.q_min).any():
                q_cl = np.minimum(np.maximum(q_new, self.q_min), self.q_max)
                x[S.clamped] += 1
                q_new = q_cl
                qd = (q_new - q) / T
        x[S.q] = q_new
        x[S.qd] = qd
        r = float(np.max(np.abs(qd - qd_prev) / self.dqd_panda))
        if r > x[S.qdd_peak]:
            x[S.qdd_peak] = r
        if r > 1.0 + 1e-6:
            x[S.qdd_over] += 1
        ko = self._kin_out
        ko.evaluate(q_new)
        x[S.p_abs] = 0.5 * (ko.p[0] + ko.p[1])
        x[S.J_abs] = (0.5 * ko.Jv).reshape(-1)
        self._last = L
        return x[S.qd]

    def apply_guard(self, x: np.ndarray, q_before: np.ndarray, obstacles) -> int:
        """The clearance guard after a :meth:`step` from joints ``q_before``: replaces the step's
        q̇ by the guard's and integrates again from ``q_before`` (clamped like the step). Returns the
        number of obstacle pairs whose condition bound (0: the state is unchanged)."""
        S = self.layout
        qd, n_bound = self.guard.filter(q_before, x[S.qd], obstacles, self.q_min, self.q_max, self.T)
        if n_bound == 0:
            return 0
        q_new = q_before + qd * self.T
        if self.cfg.clamp_joints:
            q_new = np.minimum(np.maximum(q_new, self.q_min), self.q_max)
        x[S.q] = q_new
        x[S.qd] = (q_new - q_before) * self._invT
        self._absolute_outputs(x, q_new)
        if self.cfg.guard_resets_tray_velocity:
            # the absolute task's rate limit (max_tray_acceleration) continues from the tray velocity
            # the guard let through, not from the one the task asked for: when the guard lets go,
            # the task's correction then ramps up instead of jumping to what it had accumulated
            x[S.v_abs_prev] = x[S.J_abs].reshape(3, 14) @ x[S.qd]  # ½ Jv q̇ at the new joints
        return n_bound

    def _absolute_outputs(self, x: np.ndarray, q: np.ndarray) -> None:
        """The state's absolute position and Jacobian (the system's output ports) at joints ``q``,
        after the guard or the command shaper changed them: compiled with the compiled step."""
        S = self.layout
        if self._kernel is not None:
            from pmaf_drake.control.kernel import absolute_outputs

            absolute_outputs(np.ascontiguousarray(q), *self._kargs[3:6], x[S.p_abs], x[S.J_abs])
            return
        ko = self._kin_out
        ko.evaluate(q)
        x[S.p_abs] = 0.5 * (ko.p[0] + ko.p[1])
        x[S.J_abs] = (0.5 * ko.Jv).reshape(-1)

    def limit_command(self, x: np.ndarray, q_before: np.ndarray, qd_before: np.ndarray,
                      record_before=None) -> float:
        """Shape the command of the step just taken from joints ``q_before`` (whose command before
        it was ``qd_before``) to the Panda's limits (control/command_limits.py) and integrate again
        from ``q_before``. ``record_before``: the state's (qdd_peak, qdd_over) before the step, so
        that the acceleration record counts the shaped command. Returns the uniform factor s (1:
        the step's acceleration kept). No-op (returns 1) without ``command_limits``."""
        if self.limits is None:
            return 1.0
        from pmaf_drake.control.command_limits import shape_joint_velocity

        S, L = self.layout, self.limits
        qd_target = (x[S.q] - q_before) * self._invT
        s = shape_joint_velocity(qd_target, q_before, qd_before, x[S.qdd], L.v, L.a, L.j, L.q_min, L.q_max,
                                 self.T, self._qd_shaped, self._a_shaped)
        qd = self._qd_shaped
        x[S.qdd] = self._a_shaped
        x[S.qd] = qd
        changed = not np.array_equal(qd, qd_target)
        if changed:
            q_new = q_before + qd * self.T
            x[S.q] = q_new
            self._absolute_outputs(x, q_new)
        r = float(np.max(np.abs(qd - qd_before) / self.dqd_panda))
        if record_before is not None:
            x[S.qdd_peak] = max(record_before[0], r)
            x[S.qdd_over] = record_before[1] + (1.0 if r > 1.0 + 1e-6 else 0.0)
        return s

    @property
    def last(self) -> dict:
        """The task quantities of the last step (errors, Jacobians, task velocities, ...; the dict of
        `_lower_task_quantities`). With the compiled backend they are recomputed on demand by the
        numpy code from a snapshot of the state the kernel saw (so reading them costs nothing in the
        1 kHz loop unless a caller asks)."""
        if self._last is None:
            self._last = {}
            if self._snap is not None and self._snap_valid:
                S = self.layout
                xt = np.zeros(S.size)
                xt[: self._snap.size] = self._snap
                q = xt[S.q].copy()
                self.kin.evaluate(q)
                self._last = self._lower_task_quantities(xt, q, xt[S.qd].copy(), self._snap_dmin)
        return self._last

    @last.setter
    def last(self, value: dict) -> None:
        self._last = value

    # ------------------------------------------------------------------------------------------
    # Read-outs for the Drake system's outputs and for logging
    # ------------------------------------------------------------------------------------------
    def activations(self, x: np.ndarray, out: np.ndarray) -> None:
        """Fill the `task_activations` vector (layout: ACTIVATION_SIZE, see module constants)."""
        S = self.layout
        lam = x[S.lam]
        out[:] = 0.0
        for which, weight in ((S.order, S.n_active), (S.order_prev, S.n_active_prev)):
            w = lam if which is S.order else 1.0 - lam
            order = x[which]
            n_act = int(x[weight])
            for rank, t in enumerate(order):
                if t < 0:
                    break
                if rank < n_act:
                    out[int(t)] += w
        out[REL] = 1.0
        out[RANK_SLICE] = -1.0
        for rank, t in enumerate(x[S.order]):
            if t < 0:
                break
            out[N_TASKS + int(t)] = rank
        out[ERR_SLICE] = x[S.errors]
        out[REL_ROT_IDX] = x[S.rel_rot_err]
        out[LAMBDA_IDX] = lam
        out[RADIUS_IDX] = x[S.radius]
        out[VACT_IDX] = x[S.ref.v_act]

    def task_stack(self, x: np.ndarray) -> list[dict]:
        """Ordered list of {name, error, activation, active} of the current mode."""
        S = self.layout
        acts = np.zeros(ACTIVATION_SIZE)
        self.activations(x, acts)
        out = []
        n_act = int(x[S.n_active])
        for rank, t in enumerate(x[S.order]):
            if t < 0:
                break
            t = int(t)
            out.append({"name": TASK_NAMES[t], "error": float(x[S.errors][t]),
                        "activation": float(acts[t]), "active": rank < n_act})
        if self.cfg.yaw_gain > 0:  # the tray yaw task, always last (error in degrees)
            out.append({"name": "tray_yaw", "error": math.degrees(abs(self.yaw_error(x))),
                        "activation": 1.0, "active": True})
        return out

    def yaw_error(self, x: np.ndarray) -> float:
        """Start yaw minus the yaw of the hand line p_1 - p_2 of the commanded joints, rad in [-π, π]."""
        kin = self._kin_out
        kin.evaluate(x[self.layout.q])
        d = kin.p[0] - kin.p[1]
        return wrap_pi(x[self.layout.yaw0] - math.atan2(d[1], d[0]))

    def absolute_position(self, q: np.ndarray) -> np.ndarray:
        self.kin.evaluate(q)
        return 0.5 * (self.kin.p[0] + self.kin.p[1])

    def filtered_goal(self, x: np.ndarray) -> np.ndarray:
        return x[self.layout.ref.igf]
