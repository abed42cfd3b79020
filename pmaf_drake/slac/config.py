"""Scenario section ``landing:`` — the safe-landing admittance controller (SLAC, paper §VII-B, §X-C).

Only ``surface_position`` / ``surface_rpy_deg`` describe the truth (they place the landing surface in
the plant). The controller is told none of the inclination: it knows the landing location in x, y
and a rough height (``rough_height_m``), and finds the rest by touch.

Sign convention of every wrench in ``pmaf_drake.slac``: the wrench the ENVIRONMENT exerts on the
robot (on the held tray / hands), world axes, layout ``[f(3), m(3)]`` as in the paper's Eq. (50).
A tray pressed onto a table therefore reads f_z > 0. (A Franka's ``O_F_ext_hat_K`` reports the
opposite sign, which is why the paper's Fig. 14 shows about -40 N.)
"""
import math
from dataclasses import dataclass, field
from typing import Optional

from pmaf_drake.errors import ScenarioError


def _finite(value, path: str, lo: Optional[float] = None, hi: Optional[float] = None,
            lo_open: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(path, f"must be a finite number, got {value!r}")
    if lo is not None:
        if lo_open and value <= lo:
            raise ScenarioError(path, f"must be > {lo}, got {value!r}")
        if not lo_open and value < lo:
            raise ScenarioError(path, f"must be >= {lo}, got {value!r}")
    if hi is not None and value > hi:
        raise ScenarioError(path, f"must be <= {hi}, got {value!r}")


def _vec(values, n: int, path: str) -> None:
    if values is None or len(values) != n:
        raise ScenarioError(path, f"needs {n} numbers, got {values!r}")
    for i, v in enumerate(values):
        _finite(v, f"{path}[{i}]")


@dataclass
class LandingConfig:
    """Parameters of the landing (defaults: the paper's landing study, §X-C, where given)."""

    # --- truth (plant only; the controller never reads these two) -------------------------------
    # World position of the centre of the surface's upper face, m.
    surface_position: list[float] = field(default_factory=lambda: [-0.70, 0.0, 0.45])
    # Roll, pitch, yaw of the surface frame (z = surface normal), degrees.
    surface_rpy_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    # --- what the controller knows ---------------------------------------------------------------
    # Landing location (x, y) of the absolute point, world, m.
    target_xy: list[float] = field(default_factory=lambda: [-0.70, 0.0])
    # Rough height of the surface's upper face at the landing location, m (may be wrong by a few cm).
    rough_height_m: float = 0.45
    # Height of the absolute point above the tray's lowest face when the tray is level, m
    # (tray plate half-thickness, models/tray.sdf).
    tray_offset_m: float = 0.008
    # The approach starts this high above the rough touchdown height and descends vertically, m.
    approach_distance_m: float = 0.08
    # Speed of the carry to the approach point and of the descent, m/s.
    approach_speed_mps: float = 0.03
    # Acceleration limit of every reference motion (carry, descent, slide, retreat), m/s².
    # Keeps the arms' inertia (which the quasi-static wrench estimate reads as a contact) small.
    approach_accel_mps2: float = 0.05
    # Landing starts when the absolute point is within this distance of the approach point, m.
    # A negative value starts the landing at t = 0 from wherever the tray is.
    start_tolerance_m: float = 0.03
    # Contact counts as "the landing" only within this horizontal distance of target_xy and this
    # vertical distance of the rough touchdown height; elsewhere it is only reported, m.
    contact_window_xy_m: float = 0.05
    contact_window_z_m: float = 0.10
    # Give up (mode FAILED, no release) when no contact is found this far below the rough height, m.
    max_overshoot_m: float = 0.06

    # --- contact detection (Eq. 50 + element-wise thresholds) ------------------------------------
    # Paper / authors' code: ±10 N and ±3 N·m on the combined wrench.
    force_threshold_n: float = 10.0
    moment_threshold_nm: float = 3.0
    # Subtract the combined wrench measured at the start of the landing (a tare, as with a
    # force/torque sensor), so the payload's weight does not read as contact: the landing first
    # holds still for tare_time_s and averages the wrench.
    tare: bool = True
    tare_time_s: float = 0.3
    # A contact needs the threshold exceeded in this many consecutive 1 ms samples.
    detect_samples: int = 3
    # Cut-off of the first-order low-pass on the combined wrench every decision uses, Hz (0: off).
    wrench_filter_hz: float = 10.0

    # --- rotational admittance (Eqs. 51-52) -----------------------------------------------------
    # Dead-zone half widths f_o (landing study: 6 N for forces, 1.5 N·m for moments).
    force_dead_zone_n: float = 6.0
    moment_dead_zone_nm: float = 1.5
    # Damping gain k_ω (landing study: 0.5; see docs/landing.md for why our default differs).
    k_omega: float = 20.0
    # Which ω Eq. (52) damps: "commanded" (the absolute angular velocity the admittance commands,
    # i.e. the controller's kinematic model, as in the authors' kinematic CoSTP) or "measured"
    # (from the arms' joint velocities). With stiff position-controlled arms pressed flat the
    # measured ω is ~0, which leaves the integral undamped; "commanded" keeps it damped.
    omega_source: str = "commanded"
    # The wrench SLAC lands by: quasi_static (joint torques minus gravity and C v, M v̇ dropped) |
    # momentum_observer (the generalized-momentum residual, docs/wrench.md: no M v̇ dropped, so the
    # arms' own accelerations do not read as contact).
    wrench_estimate: str = "quasi_static"
    # Damping of the pseudo-inverse of the rotational Jacobian (J^T (J J^T + λ² I)^-1).
    jacobian_damping: float = 0.01
    # Limit on the commanded angular velocity (norm of the integral of Eq. 52), rad/s.
    max_angular_speed: float = 0.5
    # Moment admittance gain, rad/s² per N·m (the paper's Eq. 52 has 1).
    moment_gain: float = 1.0

    # --- pressing and sliding while aligning ----------------------------------------------------
    # Normal force the position reference regulates to after contact, N (surface pushing up).
    press_force_n: float = 30.0
    # Admittance of that force regulation: reference speed per N of force error, m/s/N.
    press_gain_mps_per_n: float = 0.002
    # Slide along this world direction after contact (paper: along world y), unit-normalised.
    slide_direction: list[float] = field(default_factory=lambda: [0.0, 1.0, 0.0])
    slide_distance_m: float = 0.04
    slide_speed_mps: float = 0.02

    # --- settled → release → retreat --------------------------------------------------------------
    # Settled when |ω| and the change of every wrench element stay below these for settle_time_s.
    settle_omega: float = 0.02
    settle_force_change_n: float = 2.0
    settle_moment_change_nm: float = 0.5
    settle_time_s: float = 0.5
    # Earliest release after contact, s.
    min_align_time_s: float = 1.0
    # Latest: if not settled this long after contact, release anyway (reported as not settled), s.
    max_align_time_s: float = 12.0
    # After the welds are switched off, hold still this long, then back away, s.
    release_hold_s: float = 0.3
    # Retreat: absolute point moves up this far at this speed.
    retreat_distance_m: float = 0.08
    retreat_speed_mps: float = 0.05

    def validate(self, prefix: str) -> None:
        """Raises :class:`ScenarioError` naming the first bad field (``{prefix}.field``)."""
        p = prefix + "."
        _vec(self.surface_position, 3, p + "surface_position")
        _vec(self.surface_rpy_deg, 3, p + "surface_rpy_deg")
        for i, a in enumerate(self.surface_rpy_deg[:2]):
            if abs(a) > 45.0:
                raise ScenarioError(f"{p}surface_rpy_deg[{i}]",
                                    f"inclination {a}° is beyond 45°; a tray cannot land there")
        _vec(self.target_xy, 2, p + "target_xy")
        _finite(self.rough_height_m, p + "rough_height_m")
        _finite(self.tray_offset_m, p + "tray_offset_m", lo=0.0)
        for name in ("approach_distance_m", "approach_speed_mps", "contact_window_xy_m",
                     "contact_window_z_m", "max_overshoot_m", "force_threshold_n",
                     "moment_threshold_nm", "k_omega", "jacobian_damping", "max_angular_speed",
                     "moment_gain", "press_force_n", "press_gain_mps_per_n", "slide_speed_mps",
                     "settle_omega", "settle_force_change_n", "settle_moment_change_nm",
                     "settle_time_s", "max_align_time_s", "retreat_speed_mps", "approach_accel_mps2"):
            _finite(getattr(self, name), p + name, lo=0.0, lo_open=True)
        for name in ("force_dead_zone_n", "moment_dead_zone_nm", "slide_distance_m",
                     "min_align_time_s", "release_hold_s", "retreat_distance_m", "tare_time_s",
                     "wrench_filter_hz"):
            _finite(getattr(self, name), p + name, lo=0.0)
        _finite(self.start_tolerance_m, p + "start_tolerance_m")
        if self.wrench_estimate not in ("quasi_static", "momentum_observer"):
            raise ScenarioError(p + "wrench_estimate",
                                f"must be 'quasi_static' or 'momentum_observer', got {self.wrench_estimate!r}")
        if self.omega_source not in ("commanded", "measured"):
            raise ScenarioError(p + "omega_source",
                                f"must be 'commanded' or 'measured', got {self.omega_source!r}")
        if isinstance(self.detect_samples, bool) or not isinstance(self.detect_samples, int) \
                or self.detect_samples < 1:
            raise ScenarioError(p + "detect_samples", f"must be an integer >= 1, got {self.detect_samples!r}")
        if not isinstance(self.tare, bool):
            raise ScenarioError(p + "tare", f"must be true or false, got {self.tare!r}")
        if self.force_dead_zone_n >= self.force_threshold_n:
            raise ScenarioError(p + "force_dead_zone_n",
                                f"{self.force_dead_zone_n} N must be below force_threshold_n "
                                f"({self.force_threshold_n} N)")
        if self.moment_dead_zone_nm >= self.moment_threshold_nm:
            raise ScenarioError(p + "moment_dead_zone_nm",
                                f"{self.moment_dead_zone_nm} N·m must be below moment_threshold_nm "
                                f"({self.moment_threshold_nm} N·m)")
        if self.press_force_n <= self.force_dead_zone_n:
            raise ScenarioError(p + "press_force_n",
                                f"{self.press_force_n} N must exceed force_dead_zone_n "
                                f"({self.force_dead_zone_n} N), or no force is ever felt")
        _vec(self.slide_direction, 3, p + "slide_direction")
        if math.sqrt(sum(v * v for v in self.slide_direction)) < 1e-9:
            raise ScenarioError(p + "slide_direction", "must not be the zero vector")
        if self.min_align_time_s > self.max_align_time_s:
            raise ScenarioError(p + "min_align_time_s",
                                f"{self.min_align_time_s} s exceeds max_align_time_s ({self.max_align_time_s} s)")

    # Derived quantities the controller uses --------------------------------------------------------
    def touchdown_height(self) -> float:
        """Rough height of the absolute point at touchdown (level tray on the roughly known surface)."""
        return self.rough_height_m + self.tray_offset_m

    def approach_point(self):
        """World point the landing starts from (above the landing location)."""
        return [self.target_xy[0], self.target_xy[1], self.touchdown_height() + self.approach_distance_m]
