"""Landing logic of SLAC as a pure function over a flat state vector (kept in a Drake Context).

Modes (``Mode``):
  IDLE      landing not started; the planner's reference and the tilt task are in charge.
  APPROACH  the reference carries the absolute point to the approach point above the landing
            location, then descends vertically at the approach speed; contact detection is armed.
  ALIGN     contact was detected near the landing location: the tilt task is handed over to the
            rotational admittance (Eq. 52); the reference regulates the normal force to
            ``press_force_n`` and slides along ``slide_direction``; the relative pose stays held.
  RELEASE   settled (|ω| and wrench change small for ``settle_time_s``): release requested (the
            hand welds are switched off), everything holds still for ``release_hold_s``.
  RETREAT   the hands back away (the reference rises by ``retreat_distance_m``).
  DONE      finished.
  FAILED    no contact found down to ``max_overshoot_m`` below the rough height: holds, no release.
"""
import enum
import math

import numpy as np

from pmaf_drake.slac.admittance import admittance_step
from pmaf_drake.slac.config import LandingConfig
from pmaf_drake.slac.wrench import contact_detected


class Mode(enum.IntEnum):
    IDLE = 0
    APPROACH = 1
    ALIGN = 2
    RELEASE = 3
    RETREAT = 4
    DONE = 5
    FAILED = 6


# State vector layout.
MODE = 0
S = slice(1, 4)           # integral of Eq. (52) = commanded angular velocity, rad/s
T_MODE = 4                # time the current mode was entered
T_CONTACT = 5             # time of the landing contact (nan before)
T_WINDOW = 6              # start of the current settle window
TARE = slice(7, 13)       # wrench subtracted (payload weight, model errors)
W_WINDOW = slice(13, 19)  # wrench at the start of the settle window
P_REF = slice(19, 22)     # reference position of the absolute point
P_MODE0 = slice(22, 25)   # reference position when the current mode was entered
SETTLED = 25              # 1 when released because settled, 0 when released on the time limit
T_RELEASE = 26            # time of the release request (nan before)
PHASE = 27                # APPROACH: -1 = taring (holding still), 0 = carrying, 1 = descending
N_OVER = 28               # consecutive samples with the wrench above threshold
V_REF = slice(29, 32)     # reference velocity (acceleration-limited)
W_FILT = slice(32, 38)    # low-pass filtered combined wrench (what every decision uses)
STATE_SIZE = 38


def initial_state() -> np.ndarray:
    x = np.zeros(STATE_SIZE)
    x[MODE] = Mode.IDLE
    x[T_CONTACT] = np.nan
    x[T_RELEASE] = np.nan
    return x


def _enter(x: np.ndarray, mode: Mode, t: float) -> None:
    x[MODE] = mode
    x[T_MODE] = t
    x[P_MODE0] = x[P_REF]


def _move_towards(x, goal, speed: float, accel: float, dt: float) -> bool:
    """Moves the reference (``x[P_REF]``, ``x[V_REF]``) towards ``goal`` at up to ``speed`` with
    acceleration up to ``accel`` (so the arms' inertia does not show up as a wrench); True when
    it has arrived and stopped."""
    p = x[P_REF]
    v = x[V_REF]
    d = goal - p
    n = math.sqrt(d @ d)
    if n < 1e-6 and math.sqrt(v @ v) < accel * dt:
        x[P_REF] = goal
        x[V_REF] = 0.0
        return True
    # desired velocity: towards the goal, slowing down to stop on it
    v_des = d * (min(speed, math.sqrt(2.0 * accel * n), n / dt) / n) if n > 1e-12 else 0.0 * d
    dv = v_des - v
    dvn = math.sqrt(dv @ dv)
    if dvn > accel * dt:
        dv *= accel * dt / dvn
    v_new = v + dv
    x[V_REF] = v_new
    x[P_REF] = p + v_new * dt
    return False


def _slide_dir(cfg: LandingConfig) -> np.ndarray:
    d = np.array(cfg.slide_direction, dtype=float)
    d[2] = 0.0  # the vertical is the force regulation's
    n = np.linalg.norm(d)
    return d / n if n > 1e-9 else np.zeros(3)


def landing_update(x, t: float, dt: float, wrench, p_abs, omega, cfg: LandingConfig):
    """Advances the landing state by one control period; returns ``(new_state, v_ref)``.

    ``wrench``: combined external wrench at the absolute point (Eq. 50, not tared, not dead-zoned);
    ``p_abs``: measured absolute position; ``omega``: measured absolute angular velocity.
    """
    x = np.array(x, dtype=float)
    w_raw = np.asarray(wrench, dtype=float)
    mode = int(round(x[MODE]))
    # First-order low-pass (a Franka also hands out a filtered estimate): the joint-torque
    # estimate carries step-to-step chatter of the implicit PD / contact solve.
    if cfg.wrench_filter_hz > 0 and mode != Mode.IDLE:
        alpha = 1.0 - math.exp(-2.0 * math.pi * cfg.wrench_filter_hz * dt)
        x[W_FILT] += alpha * (w_raw - x[W_FILT])
    else:
        x[W_FILT] = w_raw
    w = x[W_FILT].copy()
    p = np.asarray(p_abs, dtype=float)
    om = np.asarray(omega, dtype=float)
    wt = w - x[TARE]

    if mode == Mode.IDLE:
        x[P_REF] = p
        x[V_REF] = 0.0
        start = np.asarray(cfg.approach_point())
        if cfg.start_tolerance_m < 0 or np.linalg.norm(p - start) <= cfg.start_tolerance_m:
            x[TARE] = w if cfg.tare else 0.0
            x[PHASE] = -1.0 if cfg.tare and cfg.tare_time_s > 0 else 0.0
            x[N_OVER] = 0.0
            _enter(x, Mode.APPROACH, t)
        return x, x[V_REF].copy()

    if mode == Mode.APPROACH:
        if x[PHASE] < -0.5:
            # Taring: hold still, average the wrench (payload weight, model errors).
            # running mean over the second half of the window (the first half lets transients die)
            k = (t - x[T_MODE] - 0.5 * cfg.tare_time_s) / dt
            if k < 0.5:
                x[TARE] = w
            else:
                x[TARE] += (w - x[TARE]) / (round(k) + 1.0)
            _move_towards(x, x[P_MODE0], cfg.approach_speed_mps, cfg.approach_accel_mps2, dt)
            if t - x[T_MODE] >= cfg.tare_time_s:
                x[PHASE] = 0.0
            return x, x[V_REF].copy()
        touchdown = cfg.touchdown_height()
        near = (math.hypot(p[0] - cfg.target_xy[0], p[1] - cfg.target_xy[1]) <= cfg.contact_window_xy_m
                and abs(p[2] - touchdown) <= cfg.contact_window_z_m)
        over = contact_detected(wt, cfg.force_threshold_n, cfg.moment_threshold_nm)
        x[N_OVER] = x[N_OVER] + 1.0 if over else 0.0
        if near and x[N_OVER] >= cfg.detect_samples:
            x[S] = 0.0
            x[T_CONTACT] = t
            x[T_WINDOW] = t
            x[W_WINDOW] = w
            _enter(x, Mode.ALIGN, t)
            return x, x[V_REF].copy()
        if x[PHASE] < 0.5:
            goal = np.asarray(cfg.approach_point(), dtype=float)
            if _move_towards(x, goal, cfg.approach_speed_mps, cfg.approach_accel_mps2, dt):
                x[PHASE] = 1.0
        else:
            bottom = np.array([cfg.target_xy[0], cfg.target_xy[1], touchdown - cfg.max_overshoot_m])
            if _move_towards(x, bottom, cfg.approach_speed_mps, cfg.approach_accel_mps2, dt):
                _enter(x, Mode.FAILED, t)
        return x, x[V_REF].copy()

    if mode == Mode.ALIGN:
        m = wt[3:]
        m_star = np.sign(m) * np.maximum(np.abs(m) - cfg.moment_dead_zone_nm, 0.0)  # Eq. (51)
        om_damp = x[S] if cfg.omega_source == "commanded" else om
        x[S] = admittance_step(x[S], m_star, om_damp, cfg.k_omega, dt, cfg.moment_gain,
                               cfg.max_angular_speed)
        # Normal force regulation (environment pushes up: f_z > 0) and the slide.
        vz = min(max(cfg.press_gain_mps_per_n * (cfg.press_force_n - wt[2]), -cfg.approach_speed_mps),
                 cfg.approach_speed_mps)
        t_in = t - x[T_CONTACT]
        # Horizontal: slide to P_MODE0 + slide_distance * d (acceleration-limited); vertical: the
        # force regulation.
        z_new = x[P_REF.start + 2] - vz * dt
        goal = x[P_MODE0] + _slide_dir(cfg) * cfg.slide_distance_m
        goal[2] = 0.0
        x[P_REF.start + 2] = 0.0
        x[V_REF.start + 2] = 0.0
        sliding = not _move_towards(x, goal, cfg.slide_speed_mps, cfg.approach_accel_mps2, dt)
        x[P_REF.start + 2] = z_new
        x[V_REF.start + 2] = -vz
        # Settle detection.
        dw = np.abs(w - x[W_WINDOW])
        # Settled: the tray is still, the wrench steady, and the admittance has nothing left to do
        # (every moment inside its dead zone).
        quiet = (math.sqrt(om @ om) < cfg.settle_omega
                 and not m_star.any()
                 and dw[:3].max() < cfg.settle_force_change_n
                 and dw[3:].max() < cfg.settle_moment_change_nm)
        if sliding or t_in < cfg.min_align_time_s - cfg.settle_time_s or not quiet:
            x[T_WINDOW] = t
            x[W_WINDOW] = w
        elif t - x[T_WINDOW] >= cfg.settle_time_s and t_in >= cfg.min_align_time_s:
            x[SETTLED] = 1.0
            x[T_RELEASE] = t
            x[S] = 0.0
            x[V_REF] = 0.0
            _enter(x, Mode.RELEASE, t)
            return x, np.zeros(3)
        if t_in >= cfg.max_align_time_s:
            x[SETTLED] = 0.0
            x[T_RELEASE] = t
            x[S] = 0.0
            x[V_REF] = 0.0
            _enter(x, Mode.RELEASE, t)
            return x, np.zeros(3)
        return x, x[V_REF].copy()

    if mode == Mode.RELEASE:
        if t - x[T_MODE] >= cfg.release_hold_s:
            _enter(x, Mode.RETREAT, t)
        return x, x[V_REF].copy()

    if mode == Mode.RETREAT:
        goal = x[P_MODE0] + np.array([0.0, 0.0, cfg.retreat_distance_m])
        if _move_towards(x, goal, cfg.retreat_speed_mps, cfg.approach_accel_mps2, dt):
            _enter(x, Mode.DONE, t)
        return x, x[V_REF].copy()

    x[V_REF] = 0.0
    return x, x[V_REF].copy()  # DONE, FAILED: hold


def landing_contact(x, cfg: LandingConfig) -> bool:
    """The contact flag: the filtered, tared combined wrench outside the element-wise thresholds."""
    return contact_detected(x[W_FILT] - x[TARE], cfg.force_threshold_n, cfg.moment_threshold_nm)


def release_requested(x) -> bool:
    return int(round(x[MODE])) in (Mode.RELEASE, Mode.RETREAT, Mode.DONE)


def admittance_active(x) -> bool:
    """True while the tilt task must be replaced by the admittance (mode ALIGN)."""
    return int(round(x[MODE])) == Mode.ALIGN
