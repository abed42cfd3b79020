"""Reference interpolation of paper §VIII (Eqs. 54-55) and the feed-forward / control velocity
(Eqs. 56-57), checked against hand-worked numbers."""
import numpy as np
import pytest

from pmaf_drake.control.config import ControllerConfig
from pmaf_drake.control.costp import CostpCore
from pmaf_drake.robot import START_Q
from pmaf_drake.control.reference import ReferenceLayout, reference_initialize, reference_step
from paper_settings import paper_controller

T, TP, VMAX, RAMP = 0.001, 0.01, 0.2, 0.05


def _fresh(n_buf=8):
    L = ReferenceLayout(0, n_buf)
    x = np.zeros(L.end)
    reference_initialize(x, L, np.zeros(3))
    return x, L


def test_speed_ramp_and_instantaneous_goal_hand_worked():
    """One segment of 10 mm (v_goal = min(0.01 / 0.01, 0.2) = 0.2 m/s). v_act rises by
    ramp*T = 5e-5 m/s per step, so after n steps ig has moved Σ_k k*5e-5*T = 2.5e-8 n(n+1) m
    (Eq. 54) as long as it has not caught up with the nominal goal (which stops 2e-4 m ahead)."""
    x, L = _fresh()
    target = np.array([0.01, 0.0, 0.0])
    for n in range(1, 51):
        reference_step(x, L, target, T, TP, VMAX, RAMP, 1.0)
        assert x[L.v_act] == pytest.approx(n * 5e-5)
        assert x[L.v_goal] == pytest.approx(0.2)
        np.testing.assert_allclose(x[L.ig], [2.5e-8 * n * (n + 1), 0, 0], atol=1e-15)
    # nominal goal: advanced once by v_goal*T = 2e-4 at the first step, then waits for ig
    np.testing.assert_allclose(x[L.ng], [2e-4, 0, 0], atol=1e-15)


def test_goal_filter():
    x, L = _fresh()
    reference_step(x, L, np.array([0.01, 0, 0]), T, TP, VMAX, RAMP, 0.1)
    ig = x[L.ig][0]
    assert x[L.igf][0] == pytest.approx(0.1 * ig)
    reference_step(x, L, np.array([0.01, 0, 0]), T, TP, VMAX, RAMP, 0.1)
    assert x[L.igf][0] == pytest.approx(0.9 * 0.1 * ig + 0.1 * x[L.ig][0])
    np.testing.assert_allclose(x[L.igf_prev], [0.1 * ig, 0, 0])


def test_segment_speed_cap_and_drop():
    """v_goal = min(|Δp|/T_p, v_max) (Eq. 55), and v_act drops to a slower segment at once."""
    x, L = _fresh()
    x[L.v_act] = 0.2  # already at speed
    reference_step(x, L, np.array([0.001, 0, 0]), T, TP, VMAX, RAMP, 1.0)  # 1 mm in 10 ms: 0.1 m/s
    assert x[L.v_goal] == pytest.approx(0.1)
    assert x[L.v_act] == pytest.approx(0.1)
    x2, L2 = _fresh()
    reference_step(x2, L2, np.array([0.5, 0, 0]), T, TP, VMAX, RAMP, 1.0)
    assert x2[L2.v_goal] == pytest.approx(VMAX)


def test_queue_keeps_every_planner_point_and_reaches_the_last():
    """Targets that arrive faster than they are executed are queued, not skipped: the nominal goal
    visits each corner of a zig-zag in order, and the instantaneous goal ends on the last point."""
    x, L = _fresh(n_buf=16)
    pts = [np.array([0.002 * (k + 1), 0.002 * (k % 2), 0.0]) for k in range(6)]
    visited = []
    for i in range(3000):
        target = pts[min(i, len(pts) - 1)]  # a new point every step: 10x faster than the planner
        reference_step(x, L, target, T, TP, VMAX, RAMP, 1.0)
        ng = x[L.ng].copy()
        for k, p in enumerate(pts):
            if np.linalg.norm(ng - p) < 1e-12 and (not visited or visited[-1] != k):
                visited.append(k)
    assert visited == list(range(len(pts)))
    np.testing.assert_allclose(x[L.ig], pts[-1], atol=1e-12)


def test_feed_forward_moves_the_absolute_point_at_the_reference_velocity():
    """Eqs. (56)-(57): after a step, the commanded joint velocity moves the absolute position by
    exactly the reference increment plus the correction (1st order), and leaves the relative pose
    alone apart from its own correction."""
    # (tiny damping: the start pose is close to a cooperative singularity, σ ≈ 0.02, where the
    # default λ = 0.01 bends the direction and the feedback has to correct it)
    core = CostpCore(paper_controller(switching=False, fixed_order=["rel", "abs"], absolute_damping=1e-8))
    x = core.new_state()
    core.initialize(x, START_Q)
    p0 = core.absolute_position(START_Q)
    for i in range(400):
        qd = core.step(x, p0 + np.array([0.05, 0.0, 0.02]), 1.0).copy()
    L = core.last
    np.testing.assert_allclose(L["J_pa"] @ qd, L["v_abs"], atol=1e-4 * np.linalg.norm(L["v_abs"]))
    np.testing.assert_allclose(L["J_rel"] @ qd, L["J_rel"] @ L["u_rel"], atol=1e-9)
    # v_abs = v_ff + κ g e/T with the feed-forward being the filtered goal's increment
    S = core.layout.ref
    v_ff = (x[S.igf] - x[S.igf_prev]) / core.T
    assert np.linalg.norm(v_ff) > 0.01
    assert np.linalg.norm(L["v_abs"] - v_ff) < 0.5 * np.linalg.norm(v_ff)
