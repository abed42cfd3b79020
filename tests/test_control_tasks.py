"""Controller kinematics and task primitives (paper §V, Table II) against independent computations:
central finite differences, the reference start position (docs/authors-code.md) and the dual-
quaternion CDTS of pmaf_drake.cdts (Eqs. 38-48 written literally)."""
import math

import numpy as np
import pytest

from pmaf_drake import cdts
from pmaf_drake.control import tasks as tk
from pmaf_drake.control.config import ControllerConfig
from pmaf_drake.control.costp import CostpCore
from pmaf_drake.robot import Q_MAX, Q_MIN, START_Q
from pmaf_drake.control.kinematics import DualArmKinematics
from paper_settings import paper_controller


@pytest.fixture(scope="module")
def kin():
    return DualArmKinematics()


def _qs(n=6, seed=3):
    rng = np.random.default_rng(seed)
    lo, hi = np.tile(Q_MIN, 2), np.tile(Q_MAX, 2)
    return [START_Q] + list(rng.uniform(lo + 0.2, hi - 0.2, size=(n, 14)))


def _fd(f, q, h=1e-6):
    return np.stack([(np.asarray(f(q + h * e)) - np.asarray(f(q - h * e))) / (2 * h) for e in np.eye(len(q))],
                    axis=-1)


def test_start_absolute_position_matches_reference(kin):
    kin.evaluate(START_Q)
    p_a = 0.5 * (kin.p[0] + kin.p[1])
    # docs/authors-code.md, "Set-up" / Fig. 10: (-0.7570, 0.0063, 0.6185); hands 0.4275 m apart
    np.testing.assert_allclose(p_a, [-0.7570, 0.0063, 0.6185], atol=6e-5)
    assert abs(np.linalg.norm(kin.p[0] - kin.p[1]) - 0.4275) < 1e-4


@pytest.mark.parametrize("q", _qs())
def test_kinematics_match_cdts_and_finite_differences(kin, q):
    kin.evaluate(q)
    c = cdts.evaluate_cdts(q)
    np.testing.assert_allclose(0.5 * (kin.p[0] + kin.p[1]), c.p_a, atol=1e-12)
    np.testing.assert_allclose(0.5 * kin.Jv, c.J_pa, atol=1e-12)

    def pos(qq):
        kin.evaluate(qq)
        return kin.p.reshape(-1).copy()

    J = _fd(pos, q)  # (6, 14)
    kin.evaluate(q)
    np.testing.assert_allclose(J[:3, :7], kin.Jv[:, :7], atol=1e-8)
    np.testing.assert_allclose(J[3:, 7:], kin.Jv[:, 7:], atol=1e-8)
    assert np.abs(J[:3, 7:]).max() == 0 and np.abs(J[3:, :7]).max() == 0


@pytest.mark.parametrize("q", _qs())
def test_relative_jacobian_finite_differences_and_dq_nullspace(kin, q):
    def rel(qq):
        kin.evaluate(qq)
        p_rel, R_rel = tk.relative_pose(kin.p, kin.R)
        return p_rel, R_rel

    kin.evaluate(q)
    J = tk.relative_jacobian(kin.p, kin.R, kin.Jv, kin.Jw)
    p0, R0 = rel(q)
    Jfd = np.zeros((6, 14))
    h = 1e-6
    for i, e in enumerate(np.eye(14)):
        pp, Rp = rel(q + h * e)
        pm, Rm = rel(q - h * e)
        Jfd[:3, i] = (pp - pm) / (2 * h)
        W = ((Rp - Rm) / (2 * h)) @ R0.T  # [ω_rel]x in the right-EE frame
        Jfd[3:, i] = [W[2, 1], W[0, 2], W[1, 0]]
    np.testing.assert_allclose(J, Jfd, atol=1e-7)
    # same nullspace as the 8x14 dual-quaternion Jacobian J_xr of Eq. (41)
    c = cdts.evaluate_cdts(q)
    _, s, Vt = np.linalg.svd(c.Jr)
    N = Vt[np.sum(s > 1e-9):].T  # (14, 8)
    assert N.shape[1] == 8
    assert np.abs(J @ N).max() < 1e-9
    # the world-frame block used in the 1 kHz path has the same nullspace
    core = CostpCore(paper_controller())
    x = core.new_state()
    core.initialize(x, q)
    kin2 = core.kin
    kin2.evaluate(q)
    e, Jw, u, P = core._relative_block(x, kin2.p, kin2.R, kin2.Jv, kin2.Jw)
    assert np.abs(Jw @ N).max() < 1e-9
    np.testing.assert_allclose(J @ P, 0.0, atol=1e-9)
    np.testing.assert_allclose(e, 0.0, atol=1e-12)


def test_relative_error_points_toward_start_pose(kin):
    core = CostpCore(paper_controller())
    x = core.new_state()
    core.initialize(x, START_Q)
    rng = np.random.default_rng(0)
    q = START_Q + 1e-3 * rng.standard_normal(14)
    kin2 = core.kin
    kin2.evaluate(q)
    e, J, u, P = (a.copy() for a in core._relative_block(x, kin2.p, kin2.R, kin2.Jv, kin2.Jw))
    # a small step along the damped least-squares solution reduces the error (first order)
    dq = np.linalg.lstsq(J, e, rcond=None)[0]
    kin2.evaluate(q + 0.5 * dq)
    e2, *_ = core._relative_block(x, kin2.p, kin2.R, kin2.Jv, kin2.Jw)
    assert np.linalg.norm(e2) < 0.55 * np.linalg.norm(e)


@pytest.mark.parametrize("q", _qs(4, seed=11))
def test_tilt_line_and_gradient(q):
    """The tray tilt angle (between l = R_aᵀ e_z now and at the start) equals the one from the
    dual-quaternion CDTS (pmaf_drake.cdts picks the other square root of x_r, an absolute frame
    turned by a constant rotation, which leaves the angle unchanged); J_f is the gradient of
    f = |l - l0|² with the exact x_r^{1/2} along every motion that keeps the relative pose."""
    core = CostpCore(paper_controller())
    x = core.new_state()
    core.initialize(x, q)
    c0 = cdts.evaluate_cdts(q)
    rng = np.random.default_rng(1)
    v = rng.standard_normal(14)
    q1 = q.copy()
    for _ in range(40):  # walk along the relative-pose nullspace (relative pose kept)
        core.kin.evaluate(q1)
        L0 = core._lower_task_quantities(x.copy(), q1, np.zeros(14), 1.0)
        q1 = q1 + 0.002 * (L0["P_rel"] @ v) + L0["u_rel"] * core.T / core.cfg.relative_gain
    core.kin.evaluate(q1)
    L = core._lower_task_quantities(x.copy(), q1, np.zeros(14), 1.0)
    c1 = cdts.evaluate_cdts(q1)
    angle_dq = math.acos(min(1.0, float(c1.tilt_l @ c0.tilt_l)))
    assert np.linalg.norm(L["e_rel"]) < 1e-5
    assert L["tilt"] == pytest.approx(angle_dq, abs=1e-5)
    assert L["tilt"] > 1e-3  # the motion did tilt the tray
    l0 = x[core.layout.l0]
    kin = DualArmKinematics()

    def f_exact(qq):
        kin.evaluate(qq)
        _, R_rel = tk.relative_pose(kin.p, kin.R)
        d = tk.tilt_line(kin.R[1] @ tk.rotation_sqrt(R_rel)) - l0
        return float(d @ d)

    assert L["f_tilt"] == pytest.approx(f_exact(q1), rel=1e-3, abs=1e-9)
    P = L["P_rel"]
    for _ in range(3):
        v = P @ rng.standard_normal(14)
        h = 1e-6
        fd = (f_exact(q1 + h * v) - f_exact(q1 - h * v)) / (2 * h)
        assert abs(L["J_f"] @ v - fd) < 1e-3 * np.linalg.norm(L["J_f"]) * np.linalg.norm(v) + 1e-7


def test_joint_limit_primitive_gradient():
    rng = np.random.default_rng(2)
    lo, hi = np.tile(Q_MIN, 2), np.tile(Q_MAX, 2)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    q = rng.uniform(lo, hi)
    for exponent, normalized in ((1, False), (1, True), (2, True)):
        s, J, n = tk.joint_limit_primitive(q, mid, half, exponent, normalized)
        fd = _fd(lambda qq: tk.joint_limit_primitive(qq, mid, half, exponent, normalized)[0], q)
        np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(n, (q - mid) / half)
    # the paper's form (§V-E): s = ½ Σ (q - q_mid)²
    s, J, _ = tk.joint_limit_primitive(q, mid, half)
    assert s == pytest.approx(0.5 * np.sum((q - mid) ** 2))


def test_funnel_radius_tied_to_dmin():
    c = paper_controller()
    f = lambda d: tk.funnel_radius(d, c.funnel_radius_min, c.funnel_radius_max, c.funnel_dmin_near,
                                   c.funnel_dmin_far)
    assert f(0.0) == c.funnel_radius_min
    assert f(math.inf) == c.funnel_radius_max
    mid = 0.5 * (c.funnel_dmin_near + c.funnel_dmin_far)
    assert f(mid) == pytest.approx(0.5 * (c.funnel_radius_min + c.funnel_radius_max))
    assert f(0.1) < f(0.2) < f(0.3)


def test_rotation_helpers():
    rng = np.random.default_rng(5)
    for _ in range(20):
        axis = rng.standard_normal(3)
        axis /= np.linalg.norm(axis)
        ang = rng.uniform(0.0, math.pi - 1e-3)
        K = tk.skew(axis)
        R = np.eye(3) + math.sin(ang) * K + (1 - math.cos(ang)) * K @ K
        np.testing.assert_allclose(tk.rotation_log(R), ang * axis, atol=1e-6)
        H = tk.rotation_sqrt(R)
        np.testing.assert_allclose(H @ H, R, atol=1e-9)
