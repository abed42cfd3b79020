"""`ControllerConfig`: settings of the funnel / CoSTP controller (scenario section `controller`).

Defaults are the paper's and the authors' code's values (docs/authors-code.md) where those exist,
except the task-success settings that ``--options paper`` sets back (docs/task-success-control.md);
choices of this re-implementation are marked as such.  Units: s, m, rad unless a name says `_deg`.

Gain semantics (see docs/paper-map-control.md):
- ``relative_gain``, ``absolute_gain``, ``tilt_gain``: fraction of the error removed per control
  step, i.e. the desired task-error rate is gain * e / control_period (paper Eq. 57 has the 1/T;
  the code's correction speed is ‖e‖/T_c);
- ``joint_limit_gain``: 1/s, desired ṡ = -½ gain s as in the authors' code (u = κ J_q#(-½ s)).
"""

import math
from dataclasses import dataclass, field
from typing import Optional

from pmaf_drake.errors import ScenarioError

#: `ControllerConfig.clearance_shapes`: what the clearance guard keeps clear.
CLEARANCE_SHAPES = ("all", "control_sphere")

#: Task names, in the order used for every per-task array (activations, errors, logging).
TASK_NAMES = ("relative_pose", "absolute_funnel", "tilt", "joint_limits", "singular_value")
#: How the tasks are named and coloured in the plots and in Meshcat's task-stack panel (paper Fig. 7:
#: blue relative pose, orange absolute distance, yellow tilt, purple joint limits), the extra tasks
#: of the controller's ``task_stack`` output included.
TASK_LABELS = {"relative_pose": "relative pose", "absolute_funnel": "absolute distance (funnel)",
               "tilt": "tray tilt", "joint_limits": "joint limits", "singular_value": "sigma_min (singularity)",
               "clearance_guard": "clearance guard", "tray_yaw": "tray yaw"}
TASK_COLORS = {"relative_pose": "#1f77b4", "absolute_funnel": "#ff7f0e", "tilt": "#e6c619",
               "joint_limits": "#8c4fbf", "singular_value": "#2ca02c", "clearance_guard": "#d62728",
               "tray_yaw": "#17becf"}
#: Short aliases accepted in `priority_order` / `fixed_order`.
TASK_ALIASES = {
    "rel": "relative_pose", "relative": "relative_pose", "relative_pose": "relative_pose",
    "abs": "absolute_funnel", "absolute": "absolute_funnel", "absolute_position": "absolute_funnel",
    "absolute_funnel": "absolute_funnel", "funnel": "absolute_funnel",
    "tilt": "tilt", "ee_tilt": "tilt",
    "jl": "joint_limits", "joint_limits": "joint_limits", "joint_limit_avoidance": "joint_limits",
    "sv": "singular_value", "singular_value": "singular_value",
}


def authors_inactive_order() -> dict:
    """The satisfied tasks ordered as in the authors' code, [rel, abs, jl, tilt]: the tilt last, as
    the scalar row f, below the joint-limit centring (`ControllerConfig(**authors_inactive_order())`;
    a scenario writes the same two keys under `controller`). There the centring turns the tray to
    the tilt task's activation threshold again and again (a 2-3° saw-tooth at about 1 Hz)."""
    return {"inactive_order": ["absolute_funnel", "joint_limits", "tilt"], "tilt_line_below_absolute": False}


def canonical_task(name: str) -> str:
    return TASK_ALIASES.get(str(name).strip().lower(), "")


@dataclass
class ControllerConfig:
    # --- rates ---
    control_period: float = 0.001  # T_c, s (1 kHz)
    planner_period: float = 0.01  # T of Eq. 55 (segment speed = |Δp_d| / T), s

    # --- gains (authors' task files, docs/authors-code.md: rel 0.005, tilt 0.1, jl 3.0 (static1), abs 1.0) ---
    relative_gain: float = 0.005  # per step
    absolute_gain: float = 1.0  # per step (1 = dead-beat, as the code)
    tilt_gain: float = 0.02  # per step (20 1/s; the code file value 0.1 is per second, see docs)
    joint_limit_gain: float = 10.0  # 1/s (dyn1-3; static1 file: 3.0, paper text: 5.0)
    singular_value_gain: float = 1.0  # 1/s

    # --- damping λ of the robust pseudo-inverse M# = Mᵀ(MMᵀ + λI)⁻¹ per task (code §5.3) ---
    relative_damping: float = 0.001
    absolute_damping: float = 0.001  # code: 0.01 (with a larger rescale; see max_rescale)
    # The absolute task's nullspace projector for the tasks below it (recursive resolution; choice
    # of this re-implementation): the tasks below the absolute one are resolved in coordinates z
    # with q̇ += Q Δz, Q = P − Aᵀ V diag(1/max(σ², this)) Vᵀ A (A = J_pa P, the absolute rows in the
    # nullspace of the tasks above; `tasks.damped_projector_root_weights`), and an exact projector
    # in z. Q² is the exact projector where σ² ≥ this and removes a weaker direction only by
    # 1 − (1 − σ²/this)². Why: next to an algorithmic singularity (the tilt task above the absolute
    # one, σ_min 0.0025 on gen_s0_086) the exact projector turns by O(1) for a milliradian of joint
    # motion, and the centring and yaw tasks below it chattered at 500 Hz (±2 rad/s on the wrists;
    # the tray shook and the cup slid off). The tasks above are untouched either way, the tasks
    # below stay exactly prioritised among themselves, and the absolute task gives way only in a
    # weak direction, by at most σ‖Δq̇‖. 0 = the exact projector everywhere.
    absolute_projector_damping: float = 0.001
    tilt_damping: float = 0.1
    joint_limit_damping: float = 0.001
    singular_value_damping: float = 0.01

    # --- tilt (set-based, bound on the tray tilt against its start orientation) ---
    tilt_bound_deg: float = 5.0  # the set: tilt <= bound (code: 5°)
    tilt_activation_margin_deg: float = 2.0  # activate this far inside the bound
    tilt_hysteresis_deg: float = 1.0  # deactivate only this much below the activation threshold
    # Below the absolute task (with the default orders: while the tilt is inside its set) the tilt
    # task holds the tray's line l = R_aᵀ e_z as a 2-row task, ė = −(tilt_gain / T) e with e the
    # components of l across its start value, and both rows are projected out for the tasks below
    # (Eq. 53, whose joint-limit term acts in the nullspace of [J_rel; J_pa; J_lzerr]). The scalar
    # f = |l − l0|² (its one row, used above the absolute task, where the tilt may move along the
    # cone's boundary) has a vanishing gradient at zero tilt: as a lower task it lets the
    # joint-limit centring turn the tray in the other direction, 2-3° within a second and, at the
    # start of every run, at the 2 rad/s joint speed limit. False = the scalar row everywhere.
    tilt_line_below_absolute: bool = True

    # --- funnel around the planner reference (Eq. 45), radius tied to d_min ---
    funnel_radius_min: float = 0.001  # m, radius when d_min <= funnel_dmin_near
    funnel_radius_max: float = 0.005  # m, radius when d_min >= funnel_dmin_far
    funnel_dmin_near: float = 0.05  # m
    funnel_dmin_far: float = 0.35  # m (the planner's detection shell r_d)
    funnel_inner_gain: float = 0.2  # fraction of the correction applied at the funnel centre
    funnel_hysteresis: float = 0.3  # deactivate below (1 - this) * radius
    funnel_rows: int = 3  # rows stacked for lower tasks: 3 = J_p (code), 1 = J_d of Eq. 44 (paper)
    max_correction_speed: float = 0.5  # m/s cap on the funnel correction
    # Largest factor by which a damped feed-forward / correction velocity is rescaled to its exact
    # Cartesian speed (near singular configurations the damped inverse shrinks it).
    max_rescale: float = 2.0
    max_joint_speed: float = 2.0  # rad/s: q̇ is scaled down uniformly above this (inf-norm)
    # Tray acceleration limit (choice of this re-implementation; the paper's kinematic simulation has
    # no cup to lose): the absolute task's desired velocity (feed-forward + funnel correction, Eq. 57)
    # moves from its own value of the last step (state `v_abs_prev`) by at most this times T, and the
    # funnel correction speed is kept brakeable, <= sqrt(a d) at error d (a dead-beat correction
    # under an acceleration limit overshoots and cycles). The cup rests on the tray by friction
    # (μ 0.5: it slides above ≈ 4 m/s² at 5° tilt). The tasks above the absolute one are not slowed.
    # 0 switches the limit off.
    max_tray_acceleration: float = 2.0  # m/s²
    # Optional hard cap on the commanded tray acceleration ‖J_a,p Δq̇‖/T whatever its source (a task
    # above the absolute one switching): the change of q̇ below the relative pose is scaled down
    # (b = u_rel + P_rel q̇_prev, q̇ <- b + s (q̇ - b)), the relative task is never slowed. It keeps
    # the cup on where a task switch would jerk the tray; binding for long (a task chattering near a
    # joint limit) it would slow the tilt task past its bound, which `joint_limit_hold` prevents by
    # removing that chatter. 0 = off (the paper).
    tray_acceleration_cap: float = 3.0  # m/s²; the paper: 0 = off (--options paper)

    # --- joint limits (set-based per joint; centring primitive s = ½Σ(q - q_c)², ṡ* = -½ κ s) ---
    joint_limit_margin: float = 0.02  # activation band: fraction of the half range inside each limit (paper set: 0.05)
    joint_limit_hysteresis: float = 0.03  # fraction of the half range
    # Range reduction per joint (7 values, applied to both arms, or 14), fraction of the range.
    # Ablation of §IX-C: [0.12, 0.12, 0.12, 0.12, 0.12, 0.05, 0.12].
    joint_range_reduction: list[float] = field(default_factory=list)
    # Centring primitive: the paper's s = ½Σ(q - q_mid)² (normalized false, exponent 1), or the
    # range-normalised s ∝ Σ n^(2p) that pushes hardest on the joints nearest a limit.
    joint_limit_normalized: bool = False
    joint_limit_exponent: int = 1
    # rad/s cap on the centring velocity (inf-norm), applied before its projection into the
    # self-motion: near a limit it binds, so with the normalised centring a higher gain changes
    # little unless this is raised too (docs/experiments.md, "The stuck trays").
    joint_limit_max_speed: float = 5.0
    # While the joint-limit task is active (with switching: placed above the absolute task), hold the
    # blocked joints at their activation boundary instead of also centring every joint (the
    # authors' code centres, u = κ J_q#(-½ s)). Centring above the funnel pulls the tray off the
    # reference until the joints are back inside the release band, the funnel then drives them out
    # again: a limit cycle at ≈ 10 Hz near a joint limit that shakes the cup off (docs/controller.md). Holding
    # is the set-based view (the task kept at its boundary while active); the centring still acts
    # whenever the task is below the absolute one. Off with switching false (the fixed order).
    # With the paper's commands it kept the cup on in 24 more of 100 generated runs, but where the
    # arms cannot reach the goal the tray then stops short instead (tray_at_goal false). With the
    # command shaped to the Panda's limits (command_limits) the limit cycle is slowed to what the
    # joints accept, and holding is what leaves the tray 5 cm short of the goal with a wrist joint
    # held at its band (docs/task-success-control.md): off by default, on in `--options paper`.
    joint_limit_hold: bool = False
    # Fraction of the centring kept while holding: with none, a joint held at its boundary is frozen
    # for the tasks below (its row is stacked) and never released (measured: dyn 2 tracking 126 mm
    # mean, 12 mm with 0.03); a slow centring lets it back inside the release band without the jerk
    # of the full one (0.1 already loses the cup of gen_s0_001: 3 cm slide).
    joint_limit_hold_centring: float = 0.03
    # Last-resort clamp of the commanded joints at the (reduced) limits.
    clamp_joints: bool = True

    # --- tray yaw (choice of this re-implementation; 0 = the paper's task set) ---
    # The paper's tasks leave the tray's rotation about the vertical free (relative pose, absolute
    # position, tilt line): it is self-motion, and the joint-limit centring and the tasks' damped
    # inverses turn the tray about z during a detour (gen_s0_001: 91° -> 55°). A yawed tray moves
    # one hand away from its base, and after a detour the arms then cannot reach the goal. With
    # yaw_gain > 0 the yaw of the hand-to-hand line is driven back to its start value (desired rate
    # yaw_gain * error, capped at yaw_max_rate) in the nullspace of every task above it: just above
    # the joint-limit centring while that is inactive (`yaw_above_centring`), else the lowest
    # priority. 1/s; 0 = off.
    yaw_gain: float = 8.0  # --options paper: 2.0
    yaw_max_rate: float = 1.0  # rad/s; --options paper: 0.5
    # With the tilt line held below the absolute task (`tilt_line_below_absolute`), the joint-limit
    # centring below it turns the tray about the vertical instead (gen_s0_001: yaw 16° and the tray
    # 5 cm short of the goal). True: while the joint-limit task is below the absolute one, the yaw
    # task comes just before the centring (in the nullspace of the tasks above it, its row
    # projected out), so the centring moves only the arms' own self-motion and never the tray;
    # while the joint-limit task is active (above the absolute one) the yaw stays last. Not the
    # default: on the 100 generated scenes it succeeds in 74 runs against 72 but brings the tray to
    # the goal in 57 against 55 (within the scenes' spread), and it loses the cup of the shipped
    # `dual_arm_dyn_2` (31 mm slide; docs/controller.md). False: the yaw last.
    yaw_above_centring: bool = False
    yaw_damping: float = 0.01

    # --- whole-body clearance guard (extension, on by default; off = the paper, which guards only
    # the control point's 5 cm ball) --- control/clearance.py: after the task-priority step the smallest change
    # of q̇ that keeps the relative pose and the tray's tilt rates makes every pair of (collision
    # shape of the arms, tray or cup; obstacle) within `clearance_activation` of contact obey
    # ḋ >= -clearance_gain (d - clearance_distance), and keeps the joints inside their limits.
    # Needs the controller's `obstacles` input (the station connects the planner's obstacles).
    clearance_guard: bool = True  # the paper: false (--options paper)
    # also guard the paper's control sphere (the planner's agent_radius about the absolute
    # position), the ball of the authors' success criterion
    clearance_control_sphere: bool = True
    # which shapes the guard keeps clear: "all" (the arms, the tray, the cup and, with
    # clearance_control_sphere, the control sphere) or "control_sphere" (only the paper's control
    # sphere: the authors' success criterion made a constraint of the controller, so the executed
    # tray cannot carry its control point into an obstacle while it lags the plan)
    clearance_shapes: str = "all"
    clearance_distance: float = 0.01  # m, the clearance kept (d_s)
    # m, pairs closer than this are checked. A pair binds from d_s + v/γ on (v its approach speed),
    # so beyond that for the fastest approach: the tray's 0.2 m/s plus an obstacle's 0.15 m/s bind
    # from 0.185 m. At 0.12 a faster pair entered already binding and the escape jumped (generated
    # scenes, five options, seeds 0 / 1: success 92 / 91 -> 92 / 94 %, cups lost 6 / 7 -> 5 / 4).
    clearance_activation: float = 0.25
    # 1/s (γ): a pair may approach at γ (d - d_s). 5 1/s let an obstacle rising at 0.1 m/s
    # (dual_arm_dyn_2) bind 2 cm before the clearance and the sudden escape shook the cup off; 2 1/s
    # starts the escape 5 cm out.
    clearance_gain: float = 2.0
    # After a step the guard changed, the absolute task's tray-velocity rate limit
    # (max_tray_acceleration) continues from the tray velocity the guard let through, so that the
    # task's correction ramps up when the guard lets go instead of jumping to what it accumulated.
    # Off: on the shipped scenes it cuts the commanded joint accelerations from 85-227 to 6-10 times
    # the Panda's limits in five of six, but dyn 2 then ends short and dyn 3 loses its cup (docs/contact-free.md).
    guard_resets_tray_velocity: bool = False

    # --- the command stream a real Panda accepts (control/command_limits.py) ---
    # After the task step and the guard, the commanded q̇ is shaped to the Panda's published joint
    # velocity, acceleration and jerk limits (pmaf_drake.robot) and braked ahead of the joint range
    # limits: uniformly where it can (the task directions and priorities kept), per joint where a
    # joint must brake. False = the paper's controller, whose commands exceed the limits.
    command_limits: bool = True  # the paper: false (--options paper)
    # the shaper's limits as this fraction of the published ones (margin for rounding and the plant)
    command_limit_fraction: float = 0.95

    # --- prioritised resolution ---
    # "recursive": each task is resolved in the nullspace of the augmented Jacobian of the tasks
    # above and compensates what they already do (exact for feasible tasks);
    # "paper": the printed form q̇ = J1# e1 + P1 u2 + P12 u3 + ... with every u_i computed from its
    # own task alone and the feed-forward through [J_xr; J_pa]# (Eqs. 49, 53, 56; the code's form).
    resolution: str = "recursive"

    # --- switching (§VI-A) ---
    switching: bool = True
    # Nominal order among the *active* tasks (the yaml order of the authors' task files; the
    # relative pose is always first whatever is written here).
    priority_order: list[str] = field(
        default_factory=lambda: ["relative_pose", "tilt", "joint_limits", "absolute_funnel"])
    # Order of the *deactivated* tasks, which drop below all active ones and act in their
    # self-motion. The default is the paper's example order (Eq. 53: rel, abs, tilt, jl, the
    # joint-limit avoidance "in the augmented nullspace of the three main tasks", §VIII): all
    # satisfied -> [rel, abs, tilt, jl]; tilt active -> [rel, tilt, abs, jl]; joint limits active ->
    # [rel, jl, abs, tilt]; both -> [rel, tilt, jl, abs]. The authors' code has [rel, abs, jl, tilt]
    # when all are satisfied (docs/authors-code.md; `authors_inactive_order()`), the other three alike.
    inactive_order: list[str] = field(
        default_factory=lambda: ["absolute_funnel", "tilt", "joint_limits"])
    # Order used when switching is false (the ablation Exp. 2: rel, jl, abs, tilt).
    fixed_order: list[str] = field(
        default_factory=lambda: ["relative_pose", "joint_limits", "absolute_funnel", "tilt"])
    blend_time: float = 0.02  # s, duration of the linear blending Λ: 0 -> 1 between two modes
    rate_deadband: float = 1e-4  # |ė| below this counts as 0 in conditions (ii)/(iii)
    min_dwell_time: float = 0.1  # s a task stays active before (ii)/(iii) may release it
    singular_value_task: bool = False  # add the σ_min primitive (off in the paper's runs)
    singular_value_min: float = 0.05  # set: σ_min(J_a,p) >= this

    # --- reference interpolation (Eqs. 54-57) ---
    # m/s, segment speed cap; None = the planner's v_max (the code uses the task file's `velocity`
    # for both), or 0.2 when the controller is built without a scenario.
    v_max: Optional[float] = None
    speed_ramp: float = 0.05  # m/s² (code: 5e-5 m/s per 1 ms step)
    goal_filter: float = 0.1  # ig_f <- (1-a) ig_f + a ig; 1.0 = no filter (code: 0.1)
    # Planner targets queued (FIFO). The open-loop 100 Hz planner runs ahead of the slower speed ramp
    # (about 0.4 m at 0.05 m/s²); the queue keeps every point, so the executed path is the planned
    # one (the code runs planner and controller in lock-step, which has the same effect).
    target_buffer: int = 1024

    # --- implementation ---
    # The control step and the clearance guard's filter (rule: pmaf_drake.backend.choose).
    # 'auto': the compiled step (numba, pmaf_drake/control/kernel.py) when the configuration is
    # covered (resolution 'recursive', no singular_value task), else the numpy step;
    # 'numba': the compiled step or an error; 'numpy': the numpy reference step (slow, ~0.3 ms).
    backend: str = "auto"

    def validate(self, prefix: str) -> None:
        def err(name, problem):
            raise ScenarioError(f"{prefix}.{name}", problem)

        if self.v_max is not None and (isinstance(self.v_max, bool) or not isinstance(self.v_max, (int, float))
                                       or not math.isfinite(self.v_max) or self.v_max <= 0):
            err("v_max", f"must be a finite number > 0 (or null), got {self.v_max!r}")
        positive = ["control_period", "planner_period", "absolute_gain", "speed_ramp",
                    "funnel_radius_min", "funnel_radius_max", "max_correction_speed",
                    "max_rescale", "max_joint_speed", "joint_limit_max_speed"]
        if not (isinstance(self.joint_limit_hold_centring, (int, float))
                and not isinstance(self.joint_limit_hold_centring, bool)
                and 0.0 <= self.joint_limit_hold_centring <= 1.0):
            err("joint_limit_hold_centring", f"must be a fraction in [0, 1], got {self.joint_limit_hold_centring!r}")
        for name in ("clearance_guard", "clearance_control_sphere", "guard_resets_tray_velocity", "command_limits"):
            if not isinstance(getattr(self, name), bool):
                err(name, f"must be true or false, got {getattr(self, name)!r}")
        f = self.command_limit_fraction
        if isinstance(f, bool) or not isinstance(f, (int, float)) or not (0.0 < f <= 1.0):
            err("command_limit_fraction", f"must be a fraction in (0, 1], got {f!r}")
        if self.clearance_shapes not in CLEARANCE_SHAPES:
            err("clearance_shapes", f"must be one of {', '.join(CLEARANCE_SHAPES)}, got {self.clearance_shapes!r}")
        if self.clearance_shapes == "control_sphere" and not self.clearance_control_sphere:
            err("clearance_shapes", "'control_sphere' needs clearance_control_sphere: true (else nothing is guarded)")
        for name in ("clearance_distance", "clearance_activation", "clearance_gain"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                err(name, f"must be a finite number >= 0, got {v!r}")
        if self.clearance_gain <= 0:
            err("clearance_gain", f"must be > 0, got {self.clearance_gain}")
        if self.clearance_activation <= self.clearance_distance:
            err("clearance_activation", f"must exceed clearance_distance ({self.clearance_distance}), "
                f"got {self.clearance_activation}")
        for name in ("max_tray_acceleration", "tray_acceleration_cap"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                err(name, f"must be a finite number >= 0 (0 = no limit), got {v!r}")
        nonneg = ["relative_gain", "tilt_gain", "joint_limit_gain", "singular_value_gain",
                  "relative_damping", "absolute_damping", "absolute_projector_damping", "tilt_damping", "joint_limit_damping",
                  "singular_value_damping", "tilt_activation_margin_deg", "tilt_hysteresis_deg",
                  "funnel_dmin_near", "funnel_hysteresis", "joint_limit_margin",
                  "joint_limit_hysteresis", "blend_time", "rate_deadband", "min_dwell_time", "singular_value_min",
                  "funnel_inner_gain", "yaw_gain", "yaw_max_rate", "yaw_damping"]
        for name in positive + nonneg + ["tilt_bound_deg", "funnel_dmin_far", "goal_filter"]:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                err(name, f"must be a finite number, got {v!r}")
        for name in positive:
            if getattr(self, name) <= 0:
                err(name, f"must be > 0, got {getattr(self, name)}")
        for name in nonneg:
            if getattr(self, name) < 0:
                err(name, f"must be >= 0, got {getattr(self, name)}")
        if not 0 < self.tilt_bound_deg < 90:
            err("tilt_bound_deg", f"must be in (0, 90), got {self.tilt_bound_deg}")
        if self.tilt_activation_margin_deg + self.tilt_hysteresis_deg >= self.tilt_bound_deg:
            err("tilt_hysteresis_deg", "activation margin + hysteresis must be smaller than tilt_bound_deg")
        if self.absolute_gain > 1.0:
            err("absolute_gain", f"must be <= 1 (1 = dead-beat), got {self.absolute_gain}")
        if self.relative_gain > 1.0:
            err("relative_gain", f"must be <= 1 (fraction per step), got {self.relative_gain}")
        if self.funnel_radius_min > self.funnel_radius_max:
            err("funnel_radius_min", "must be <= funnel_radius_max")
        if self.funnel_dmin_far <= self.funnel_dmin_near:
            err("funnel_dmin_far", "must be > funnel_dmin_near")
        if not 0 <= self.funnel_inner_gain <= 1:
            err("funnel_inner_gain", "must be in [0, 1]")
        if not 0 <= self.funnel_hysteresis < 1:
            err("funnel_hysteresis", "must be in [0, 1)")
        if self.resolution not in ("recursive", "paper"):
            err("resolution", f"must be 'recursive' or 'paper', got {self.resolution!r}")
        if self.backend not in ("auto", "numpy", "numba"):
            err("backend", f"must be 'auto', 'numpy' or 'numba', got {self.backend!r}")
        if self.backend == "numba" and (self.resolution != "recursive" or self.singular_value_task):
            err("backend", "'numba' covers resolution 'recursive' without the singular_value task only "
                           "(use 'auto' or 'numpy')")
        if self.funnel_rows not in (1, 3):
            err("funnel_rows", f"must be 1 or 3, got {self.funnel_rows}")
        if not 0 < self.goal_filter <= 1:
            err("goal_filter", f"must be in (0, 1], got {self.goal_filter}")
        if self.joint_limit_margin + self.joint_limit_hysteresis >= 0.5:
            err("joint_limit_hysteresis", "joint_limit_margin + joint_limit_hysteresis must be < 0.5")
        if len(self.joint_range_reduction) not in (0, 7, 14):
            err("joint_range_reduction", f"needs 0, 7 or 14 values, got {len(self.joint_range_reduction)}")
        for i, r in enumerate(self.joint_range_reduction):
            if not isinstance(r, (int, float)) or not math.isfinite(r) or not 0 <= r < 0.9:
                err(f"joint_range_reduction[{i}]", f"must be a fraction in [0, 0.9), got {r!r}")
        if not isinstance(self.joint_limit_exponent, int) or not 1 <= self.joint_limit_exponent <= 4:
            err("joint_limit_exponent", f"must be an integer in [1, 4], got {self.joint_limit_exponent!r}")
        if not isinstance(self.target_buffer, int) or self.target_buffer < 2:
            err("target_buffer", f"must be an integer >= 2, got {self.target_buffer!r}")
        for name in ("priority_order", "inactive_order", "fixed_order"):
            order = getattr(self, name)
            seen = []
            for i, t in enumerate(order):
                c = canonical_task(t)
                if not c:
                    err(f"{name}[{i}]", f"unknown task {t!r}; known: {', '.join(TASK_NAMES)} "
                                        f"(aliases rel, abs, tilt, jl, sv)")
                if c in seen:
                    err(f"{name}[{i}]", f"task {t!r} listed twice")
                seen.append(c)
            if name == "fixed_order" and seen and seen[0] != "relative_pose":
                err(f"{name}[0]", "the relative pose must be first (it is never disturbed)")
