"""SLAC numerical core: Eq. (50) combination, Eq. (51) dead zone, detection, Eq. (52) admittance,
and the landing logic on a kinematic tray pressed onto a plane of unknown tilt (corner springs)."""
import numpy as np
import pytest

from pmaf_drake.errors import ScenarioError
from pmaf_drake.slac import landing as L
from pmaf_drake.slac.admittance import admittance_joint_velocity, admittance_step
from pmaf_drake.slac.config import LandingConfig
from pmaf_drake.slac.wrench import (combine_bimanual_wrench, contact_detected, dead_zone,
                                    external_joint_torque, wrench_dead_zone, wrench_from_joint_torque)

RNG = np.random.default_rng(7)


def _skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


# ---------------------------------------------------------------- Eq. (50)
def test_internal_squeeze_cancels_exactly():
    p_l = np.array([-0.75, -0.21, 0.62])
    p_r = np.array([-0.76, 0.22, 0.62])
    # Pure squeeze along the line between the hands (the case of the paper's claim): bit-exact 0.
    v = p_r - p_l
    f = 18.0 * v / np.linalg.norm(v)
    w = combine_bimanual_wrench(np.r_[f, 0, 0, 0], np.r_[-f, 0, 0, 0], p_l, p_r)
    assert np.all(w == 0.0), w
    # Any self-equilibrated pair (forces opposite, zero net moment about the world origin).
    for _ in range(20):
        f_l, m_l = RNG.normal(size=3) * 20, RNG.normal(size=3) * 3
        f_r = -f_l
        m_r = -m_l - np.cross(p_l, f_l) - np.cross(p_r, f_r)
        for p_a in (None, 0.5 * (p_l + p_r), RNG.normal(size=3)):
            w = combine_bimanual_wrench(np.r_[f_l, m_l], np.r_[f_r, m_r], p_l, p_r, p_a)
            np.testing.assert_allclose(w, 0.0, atol=1e-12)
    # Single-arm wrenches of that squeeze are large: a per-arm threshold would fire.
    assert contact_detected(np.r_[f, 0, 0, 0], 10.0, 3.0)


def test_combination_matches_paper_form_and_a_hand_worked_case():
    for _ in range(20):
        p_l, p_r = RNG.normal(size=3), RNG.normal(size=3)
        wl, wr = RNG.normal(size=6), RNG.normal(size=6)
        v_lr = p_r - p_l
        paper = np.r_[wl[:3] + wr[:3],
                      wl[3:] + wr[3:] - 0.5 * np.cross(v_lr, wl[:3]) + 0.5 * np.cross(v_lr, wr[:3])]
        np.testing.assert_allclose(combine_bimanual_wrench(wl, wr, p_l, p_r), paper, atol=1e-12)
    # Hand-worked: hands at y = ±0.2, the table pushes the LEFT hand up by 10 N.
    w = combine_bimanual_wrench([0, 0, 10, 0, 0, 0], np.zeros(6), [0, -0.2, 0.5], [0, 0.2, 0.5])
    # moment about the midpoint: r × f = (0, -0.2, 0) × (0, 0, 10) = (-2, 0, 0)
    np.testing.assert_allclose(w, [0, 0, 10, -2, 0, 0], atol=1e-15)


# ---------------------------------------------------------------- Eq. (51) and detection
def test_dead_zone_on_constructed_inputs():
    x = np.array([-10.0, -6.0, -5.999, 0.0, 3.0, 6.0, 6.5, 10.0])
    np.testing.assert_allclose(dead_zone(x, 6.0), [-4.0, 0, 0, 0, 0, 0, 0.5, 4.0])
    w = wrench_dead_zone([7, -2, -8, 1.0, -1.6, 2.0], 6.0, 1.5)
    np.testing.assert_allclose(w, [1, 0, -2, 0, -0.1, 0.5], atol=1e-12)
    # Continuous and odd
    xs = np.linspace(-20, 20, 4001)
    y = dead_zone(xs, 6.0)
    assert np.max(np.abs(np.diff(y))) <= np.max(np.diff(xs)) + 1e-12
    np.testing.assert_allclose(y, -dead_zone(-xs, 6.0))
    with pytest.raises(ValueError, match="half width"):
        dead_zone(x, -1.0)


def test_element_wise_detection():
    assert not contact_detected([9.9, -9.9, 9.9, 2.9, -2.9, 2.9], 10.0, 3.0)
    for i in range(6):
        w = np.zeros(6)
        w[i] = (10.1 if i < 3 else 3.1) * (-1) ** i
        assert contact_detected(w, 10.0, 3.0), i
    # The norm may exceed the threshold without any element doing so: still no contact.
    assert not contact_detected([8, 8, 8, 0, 0, 0], 10.0, 3.0)


# ---------------------------------------------------------------- wrench from joint torques
def test_wrench_from_joint_torque_inverts_jacobian_transpose():
    J = RNG.normal(size=(6, 7))
    F = RNG.normal(size=6)  # [f, m]
    tau = J.T @ np.r_[F[3:], F[:3]]  # Drake's order [m; f] for the Jacobian [Jw; Jv]
    np.testing.assert_allclose(wrench_from_joint_torque(J, tau, damping=1e-6), F, atol=1e-8)
    # Quasi-static balance: actuation holds gravity and pushes back the external wrench.
    tau_g = RNG.normal(size=7)
    tau_act = -tau_g - tau
    np.testing.assert_allclose(external_joint_torque(tau_act, tau_g), tau, atol=1e-12)
    with pytest.raises(ValueError, match="6 x 7"):
        wrench_from_joint_torque(J[:5], tau)


# ---------------------------------------------------------------- Eq. (52)
def test_admittance_maps_integral_through_rotational_jacobian():
    J = RNG.normal(size=(3, 14))
    s = np.array([0.1, -0.05, 0.02])
    qd = admittance_joint_velocity(J, s, 1e-4)
    np.testing.assert_allclose(J @ qd, s, atol=1e-6)
    # minimum-norm solution: orthogonal to J's null space
    null = np.linalg.svd(J)[2][3:]
    np.testing.assert_allclose(null @ qd, 0.0, atol=1e-9)
    # integral: constant moment, no damping -> s = m t
    s = np.zeros(3)
    for _ in range(100):
        s = admittance_step(s, [1.0, 0, 0], [0, 0, 0], k_omega=0.5, dt=0.01)
    np.testing.assert_allclose(s, [1.0, 0, 0], atol=1e-12)
    # damping with omega = s gives the exponential approach to m / k
    s = np.zeros(3)
    for _ in range(20000):
        s = admittance_step(s, [1.0, 0, 0], s, k_omega=0.5, dt=0.001)
    np.testing.assert_allclose(s, [2.0, 0, 0], atol=1e-3)
    # anti-windup bound
    s = admittance_step(np.zeros(3), [100.0, 0, 0], np.zeros(3), 0.5, 1.0, max_speed=0.5)
    np.testing.assert_allclose(s, [0.5, 0, 0])


# ---------------------------------------------------------------- landing on a tilted plane
def _rot(axis, a):
    c, s = np.cos(a), np.sin(a)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _exp(w):
    th = np.linalg.norm(w)
    if th < 1e-15:
        return np.eye(3)
    K = _skew(w / th)
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K


def kinematic_landing(tilt_deg, axis="x", height_error=0.01, k_point=5e3, T=20.0, cfg=None):
    """A tray that follows the commanded pose exactly (position = the SLAC reference, orientation
    integrates the admittance's ω) above a plane the controller does not know; the plane pushes
    each of 3x3 points of the tray's bottom face with a stiff spring. Also carries a 0.8 kg payload
    weight the tare must remove."""
    cfg = cfg or LandingConfig()
    cfg.start_tolerance_m = -1.0
    n = _rot(axis, np.radians(tilt_deg))[:, 2]
    c_surf = np.array([cfg.target_xy[0], cfg.target_xy[1], cfg.rough_height_m + height_error])
    xs, ys = np.meshgrid([-0.125, 0, 0.125], [-0.18, 0, 0.18])
    pts = np.c_[xs.ravel(), ys.ravel(), np.full(9, -cfg.tray_offset_m)]
    p = np.array(cfg.approach_point()) + [0.02, -0.03, 0.03]
    R = np.eye(3)
    x = L.initial_state()
    dt = 1e-3
    omega = np.zeros(3)
    log = []
    for i in range(int(T / dt)):
        t = i * dt
        c = p + pts @ R.T
        f = np.outer(k_point * np.maximum(0.0, (c_surf - c) @ n), n)
        w = np.r_[f.sum(0) + [0, 0, -0.8 * 9.81], np.cross(c - p, f).sum(0)]
        x, _ = L.landing_update(x, t, dt, w, p, omega, cfg)
        omega = x[L.S].copy()
        R = _exp(omega * dt) @ R
        p = x[L.P_REF].copy()
        tilt_err = np.degrees(np.arccos(np.clip(R[:, 2] @ n, -1, 1)))
        log.append((t, x[L.MODE], tilt_err, f.sum(0)[2]))
        if x[L.MODE] >= L.Mode.RETREAT:
            break
    return x, np.array(log)


@pytest.mark.parametrize("tilt_deg,axis", [(0, "x"), (5, "x"), (10, "x"), (15, "x"), (10, "y")])
def test_landing_aligns_with_unknown_tilt(tilt_deg, axis):
    x, log = kinematic_landing(tilt_deg, axis)
    assert x[L.MODE] == L.Mode.RETREAT
    assert x[L.SETTLED] == 1.0, "released on the time limit, not settled"
    at_release = log[log[:, 1] >= L.Mode.RELEASE][0]
    assert at_release[2] < 1.0, f"tilt error at release {at_release[2]:.2f} deg"
    contact = log[log[:, 1] >= L.Mode.ALIGN][0]
    assert contact[2] == pytest.approx(tilt_deg, abs=0.5)  # it started level, the plane is tilted
    assert log[:, 3].max() < 60.0  # the force regulation bounds the press (target 30 N)


def test_no_surface_fails_without_release():
    cfg = LandingConfig()
    x, log = kinematic_landing(0, height_error=-0.2, cfg=cfg, T=15.0)  # surface far below
    assert x[L.MODE] == L.Mode.FAILED
    assert not L.release_requested(x)


def test_tare_averages_then_detection_needs_consecutive_samples():
    cfg = LandingConfig(start_tolerance_m=-1.0, tare_time_s=0.1, detect_samples=3, wrench_filter_hz=0.0)
    near = np.array([cfg.target_xy[0], cfg.target_xy[1], cfg.touchdown_height() + 0.01])
    x = L.initial_state()
    rng = np.random.default_rng(0)
    ws = [np.r_[0, 0, -7.0, 0, 0.2, 0] + rng.normal(scale=0.5, size=6) for _ in range(101)]
    t = 0.0
    for w in ws:
        x, v = L.landing_update(x, t, 1e-3, w, near, np.zeros(3), cfg)
        np.testing.assert_array_equal(v, 0.0)  # holds still while taring
        t += 1e-3
    assert x[L.PHASE] == 0.0
    # the mean over the second half of the taring window
    np.testing.assert_allclose(x[L.TARE], np.mean(ws[50:101], axis=0), atol=1e-12)
    hit = x[L.TARE] + [0, 0, 11.0, 0, 0, 0]
    for k in range(3):
        assert x[L.MODE] == L.Mode.APPROACH
        x, _ = L.landing_update(x, t, 1e-3, hit if k != 1 else x[L.TARE], near, np.zeros(3), cfg)
        t += 1e-3
    assert x[L.MODE] == L.Mode.APPROACH  # the run of samples was interrupted
    for _ in range(3):
        x, _ = L.landing_update(x, t, 1e-3, hit, near, np.zeros(3), cfg)
        t += 1e-3
    assert x[L.MODE] == L.Mode.ALIGN


def test_contact_outside_window_is_not_a_landing():
    cfg = LandingConfig(start_tolerance_m=-1.0, tare_time_s=0.0, detect_samples=1, wrench_filter_hz=0.0)
    x = L.initial_state()
    x, _ = L.landing_update(x, 0.0, 1e-3, np.zeros(6), [0.3, 0.3, 0.9], np.zeros(3), cfg)
    assert x[L.MODE] == L.Mode.APPROACH
    hit = np.array([0, 0, 50.0, 0, 0, 0])
    x2, _ = L.landing_update(x, 1e-3, 1e-3, hit, [0.3, 0.3, 0.9], np.zeros(3), cfg)
    assert x2[L.MODE] == L.Mode.APPROACH and L.landing_contact(x2, cfg)
    near = [cfg.target_xy[0], cfg.target_xy[1], cfg.touchdown_height()]
    x3, _ = L.landing_update(x, 1e-3, 1e-3, hit, near, np.zeros(3), cfg)
    assert x3[L.MODE] == L.Mode.ALIGN and x3[L.T_CONTACT] == 1e-3


def test_wrench_filter_is_first_order():
    cfg = LandingConfig(start_tolerance_m=-1.0, tare=False, wrench_filter_hz=10.0)
    far = [0.3, 0.3, 0.9]
    x, _ = L.landing_update(L.initial_state(), 0.0, 1e-3, np.zeros(6), far, np.zeros(3), cfg)
    step = np.r_[0, 0, 1.0, 0, 0, 0]
    for k in range(1, 101):
        x, _ = L.landing_update(x, k * 1e-3, 1e-3, step, far, np.zeros(3), cfg)
    # discrete first order: 1 - (1 - a)^n, a = 1 - exp(-2 pi f dt)  -> 1 - exp(-2 pi f t)
    np.testing.assert_allclose(x[L.W_FILT][2], 1 - np.exp(-2 * np.pi * 10 * 0.1), rtol=1e-12)


# ---------------------------------------------------------------- config
def test_config_validation_names_the_field():
    LandingConfig().validate("landing")
    for kw, field in [(dict(k_omega=-1.0), "landing.k_omega"),
                      (dict(surface_position=[0, 0]), "landing.surface_position"),
                      (dict(force_dead_zone_n=12.0), "landing.force_dead_zone_n"),
                      (dict(omega_source="both"), "landing.omega_source"),
                      (dict(slide_direction=[0, 0, 0]), "landing.slide_direction"),
                      (dict(rough_height_m=float("nan")), "landing.rough_height_m"),
                      (dict(surface_rpy_deg=[60, 0, 0]), "landing.surface_rpy_deg[0]")]:
        with pytest.raises(ScenarioError) as e:
            LandingConfig(**kw).validate("landing")
        assert e.value.field == field, (kw, e.value.field)


def test_config_loads_with_yaml_load_typed():
    from pydrake.common.yaml import yaml_load_typed
    c = yaml_load_typed(schema=LandingConfig, data="k_omega: 0.5\nsurface_rpy_deg: [10, 0, 0]\n")
    assert c.k_omega == 0.5 and c.surface_rpy_deg == [10.0, 0.0, 0.0] and c.force_threshold_n == 10.0
