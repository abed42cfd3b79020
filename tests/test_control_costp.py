"""CoSTP prioritisation and switching (paper §VI, §VIII): nullspace projections, conditions
(i)-(iii), hysteresis, linear blending, fixed order, and kinematic closed loops (numpy FK only)."""
import math

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed

from pmaf_drake.control import tasks as tk
from pmaf_drake.control.config import ControllerConfig, authors_inactive_order
from pmaf_drake.control.costp import ABS, JL, REL, TILT, CostpCore
from pmaf_drake.robot import Q_MAX, Q_MIN, START_Q
from pmaf_drake.control.kinematics import DualArmKinematics
from pmaf_drake.errors import ScenarioError
from paper_settings import paper_controller

GOAL = np.array([0.5, 0.0, 0.7])


# ----------------------------------------------------------------------------------------------
# Prioritisation algebra on random matrices
# ----------------------------------------------------------------------------------------------

def test_projector_of_augmented_jacobian_is_exact():
    rng = np.random.default_rng(0)
    J1 = rng.standard_normal((6, 14))
    J2 = rng.standard_normal((3, 14))
    J3 = rng.standard_normal((1, 14))
    P1 = tk.projector_from_rows(J1)
    P12 = tk.project_out_rows(P1, J2)
    P123 = tk.project_out_rows(P12, J3)
    P_direct = tk.projector_from_rows(np.vstack([J1, J2, J3]))
    np.testing.assert_allclose(P123, P_direct, atol=1e-12)
    for P, rows in ((P1, J1), (P12, np.vstack([J1, J2])), (P123, np.vstack([J1, J2, J3]))):
        np.testing.assert_allclose(rows @ P, 0.0, atol=1e-12)
        np.testing.assert_allclose(P @ P, P, atol=1e-12)
        np.testing.assert_allclose(P, P.T, atol=1e-12)
    # dependent and rank-deficient rows are handled (8-row DQ-like Jacobian of rank 6)
    J8 = np.vstack([J1, J1[:2] + J1[2:4]])
    np.testing.assert_allclose(tk.projector_from_rows(J8), P1, atol=1e-10)
    np.testing.assert_allclose(tk.project_out_rows(P12, J2[:1] * 3.0), P12, atol=1e-12)


def test_prioritized_velocity_leaves_higher_tasks_unchanged():
    rng = np.random.default_rng(1)
    J1 = rng.standard_normal((6, 14))
    J2 = rng.standard_normal((3, 14))
    J3 = rng.standard_normal((1, 14))
    u1 = tk.damped_pinv_apply(J1, rng.standard_normal(6), 1e-3)
    u2, u3, u4 = (rng.standard_normal(14) for _ in range(3))
    P1 = tk.projector_from_rows(J1)
    qd_1 = tk.prioritized_velocity(u1, P1, [], [])
    qd_12 = tk.prioritized_velocity(u1, P1, [u2], [J2])
    qd_all = tk.prioritized_velocity(u1, P1, [u2, u3, u4], [J2, J3, None])
    np.testing.assert_allclose(J1 @ qd_all, J1 @ qd_1, atol=1e-12)
    np.testing.assert_allclose(J2 @ qd_all, J2 @ qd_12, atol=1e-12)
    qd_123 = tk.prioritized_velocity(u1, P1, [u2, u3], [J2, J3])
    np.testing.assert_allclose(J3 @ qd_all, J3 @ qd_123, atol=1e-12)


def test_damped_pinv_matches_formula():
    rng = np.random.default_rng(2)
    J = rng.standard_normal((3, 14))
    v = rng.standard_normal(3)
    lam = 0.01
    ref = J.T @ np.linalg.inv(J @ J.T + lam * np.eye(3)) @ v
    np.testing.assert_allclose(tk.damped_pinv_apply(J, v, lam), ref, atol=1e-12)


def _assert_absolute_kept(core, L, order, rows, full, upper) -> int:
    """The absolute task's velocity in `full` against `upper` (the same without the tasks below):
    equal where J_pa P (P: the tasks above it in `order`) has σ² ≥ `absolute_projector_damping`
    (everywhere with 0 or the 'paper' resolution); in a weaker direction the difference is at most
    σ times the joint-velocity difference. Returns the number of weak directions checked."""
    eps2 = core.cfg.absolute_projector_damping
    if eps2 == 0 or core.cfg.resolution != "recursive":
        np.testing.assert_allclose(L["J_pa"] @ full, L["J_pa"] @ upper, atol=1e-9)
        return 0
    P = L["P_rel"]
    for above in order[1:order.index(ABS)]:
        P = tk.project_out_rows(P, rows[above])
    U, sig, _ = np.linalg.svd(L["J_pa"] @ P)
    d = U.T @ (L["J_pa"] @ (full - upper))
    strong = sig ** 2 >= eps2
    np.testing.assert_allclose(d[strong], 0.0, atol=1e-9)
    assert np.all(np.abs(d[~strong]) <= sig[~strong] * np.linalg.norm(full - upper) + 1e-12)
    return int((~strong).sum())


@pytest.mark.parametrize("resolution,projector_damping", [("recursive", 0.0), ("recursive", 1e-3),
                                                          ("paper", 1e-3)])
def test_every_mode_keeps_the_tasks_above_each_task_unchanged(resolution, projector_damping):
    """On the robot: in every mode the lower tasks do not change what the tasks above them get.

    With `absolute_projector_damping` > 0 (the default) the absolute task itself is kept exactly in
    the directions where J_pa P (P: the tasks above it) has σ² above the damping, and in its weak
    directions disturbed by at most σ times the lower tasks' joint speed; at this configuration
    one direction is weak (σ ≈ 0.016 < √1e-3), so both parts are exercised."""
    core = CostpCore(paper_controller(resolution=resolution, absolute_projector_damping=projector_damping))
    x = core.new_state()
    core.initialize(x, START_Q)
    p0 = core.absolute_position(START_Q)
    for i in range(200):
        core.step(x, p0 + np.array([0.02, 0.0, 0.01]), 1.0)
    L = core.last
    blocked = np.zeros(14, bool)
    blocked[[5, 12]] = True
    rows = {ABS: L["J_pa"], TILT: L["J_f"][None, :], JL: np.eye(14)[blocked]}
    n_weak = 0
    for order in ([REL, ABS, JL, TILT], [REL, TILT, ABS, JL], [REL, JL, ABS, TILT], [REL, TILT, JL, ABS]):
        full = core.mode_velocity(L, order, blocked)
        for k in range(1, len(order)):
            upper = core.mode_velocity(L, order[:k], blocked)
            np.testing.assert_allclose(L["J_rel"] @ full, L["J_rel"] @ upper, atol=1e-9)
            for t in order[1:k]:
                if t == JL:
                    np.testing.assert_allclose(full[blocked], upper[blocked], atol=1e-9)
                elif t == ABS:
                    n_weak += _assert_absolute_kept(core, L, order, rows, full, upper)
                else:
                    np.testing.assert_allclose(rows[t] @ full, rows[t] @ upper, atol=1e-9)
    if projector_damping > 0 and resolution == "recursive":
        assert n_weak > 0  # the weak-direction branch was checked


def test_damped_projector_root_is_exact_above_the_damping_and_continuous_below():
    """Q = P − Aᵀ C A: Q² removes the directions of A with σ² ≥ eps2 exactly and a weaker one with
    weight 1 − (1 − σ²/eps2)²; the rows above A (P's own) stay exactly satisfied; continuous through
    σ² = eps2; with every σ² above eps2, Q is the exact projector of [J_prev; J]."""
    rng = np.random.default_rng(7)
    eps2 = 1e-3
    J1 = rng.standard_normal((6, 14))
    P = tk.projector_from_rows(J1)
    J = rng.standard_normal((3, 14))
    A0 = J @ P
    Ua, _, Vt = np.linalg.svd(A0, full_matrices=False)  # Vt rows lie in range(P)

    def root(s2_weak):
        A = (Ua * np.sqrt([0.4, 0.1, s2_weak])) @ Vt
        return A, P - A.T @ tk.damped_projector_root_weights(A @ A.T, eps2) @ A

    for s2 in (4e-4, 1e-6, 0.0):
        A, Q = root(s2)
        np.testing.assert_allclose(Q, Q.T, atol=1e-12)
        Q2 = Q @ Q
        assert Vt[2] @ Q2 @ Vt[2] == pytest.approx((1.0 - s2 / eps2) ** 2, abs=1e-9)
        np.testing.assert_allclose(Vt[:2] @ Q2, 0.0, atol=1e-10)  # strong directions: removed
        np.testing.assert_allclose(J1 @ Q, 0.0, atol=1e-10)  # the rows above: untouched
    A, Q = root(0.01)  # every σ² above eps2: the exact projector of [J1; A]
    np.testing.assert_allclose(Q, tk.projector_from_rows(np.vstack([J1, A])), atol=1e-10)
    np.testing.assert_allclose(root(eps2 * (1 - 1e-9))[1], root(eps2 * (1 + 1e-9))[1], atol=1e-8)


def _recorded_state(core, x0):
    """A state recorded before the layout gained ``qdd`` (14 entries just before the reference
    buffer, the command shaper's last acceleration, unused here): the recorded entries around it."""
    S = core.layout
    if x0.size == S.size:
        return x0.copy()
    assert x0.size == S.size - 14 and S.qdd.stop == S.ref.lg.start, "unknown recorded layout"
    return np.concatenate([x0[:S.qdd.start], np.zeros(14), x0[S.qdd.start:]])


def test_the_absolute_projector_damping_ends_the_wrist_chatter_of_gen_s0_086():
    """The controller state at t = 4.995 s of gen_s0_086 (full mode, reach-aware cost + lead time +
    approaching gate + tray_acceleration_cap 3, code of d2382e3, exact projector), with the tilt task
    above the absolute one and J_pa P nearly singular (σ_min 0.0025), stepped 60 times on the
    recorded references: the exact projector keeps the commanded joint velocity alternating by
    about 2 rad/s every step (the tray shook and the cup slid off); the damped one settles within
    20 steps. Both backends where numba is installed."""
    from pathlib import Path

    from pmaf_drake.control import kernel as kn

    data = np.load(Path(__file__).parent / "data" / "costp_state_gen_s0_086_t4.995.npz")
    backends = ["numpy", "numba"]
    for backend in backends:
        jumps = {}
        for eps2 in (0.0, 1e-3):
            core = CostpCore(paper_controller(backend=backend, absolute_projector_damping=eps2,
                                              tray_acceleration_cap=float(data["tray_acceleration_cap"])),
                             v_max=float(data["v_max"]))
            x = _recorded_state(core, data["x0"])
            qd = np.array([core.step(x, r, dm).copy() for r, dm in zip(data["reference"], data["d_min"])])
            jumps[eps2] = np.abs(np.diff(qd, axis=0)).max(axis=1)[20:]  # rad/s per 1 ms step
        assert np.median(jumps[0.0]) > 1.0, backend
        assert jumps[1e-3].max() < 0.1, backend


# ----------------------------------------------------------------------------------------------
# Set-based activation: conditions (i)-(iii) and hysteresis
# ----------------------------------------------------------------------------------------------

def test_deactivation_conditions_i_to_iii():
    lo, hi = -1.0, 1.0
    assert tk.satisfied(0.0, 5.0, lo, hi)  # (i) inside, whatever the rate
    assert tk.satisfied(1.5, -0.1, lo, hi)  # (ii) above and moving back
    assert tk.satisfied(1.0, 0.0, lo, hi)  # (ii) on the boundary at rest
    assert not tk.satisfied(1.5, 0.1, lo, hi)  # above and moving away: active
    assert tk.satisfied(-1.5, 0.1, lo, hi)  # (iii) below and moving back
    assert not tk.satisfied(-1.0, -0.1, lo, hi)  # on the lower boundary moving out
    assert tk.satisfied(1.5, 0.05, lo, hi, deadband=0.1)  # slower than the dead band counts as 0


def test_activation_hysteresis():
    # set (−inf, 5), activation at 3.5, release below 2.5 or by (ii) beyond 5 after the dwell
    args = dict(lo=-math.inf, hi=5.0, lo_on=-math.inf, hi_on=3.5, lo_off=-math.inf, hi_off=2.5, deadband=0.0)
    up = tk.update_activation
    assert not up(False, 3.0, 1.0, **args)  # inside the activation set
    assert not up(False, 3.6, -1.0, **args)  # beyond, but moving inward: (ii) keeps it off
    assert up(False, 3.6, 1.0, **args)  # beyond and moving out: active
    assert up(True, 3.0, -1.0, **args)  # hysteresis band: stays active while returning
    assert not up(True, 2.4, -1.0, **args)  # (i) well inside: released
    assert up(True, 5.5, -1.0, dwell_done=False, **args)  # (ii) but within the dwell time
    assert not up(True, 5.5, -1.0, dwell_done=True, **args)  # (ii) after the dwell


def _drive(core, x, steps, target_fn, d_min=1.0, record=None):
    for i in range(steps):
        qd = core.step(x, target_fn(i), d_min)
        if record is not None:
            record.append((qd.copy(), core.last["tilt"], x[core.layout.active].copy(),
                           x[core.layout.lam], x[core.layout.order].copy()))


def _line(p0, goal, speed=0.2):
    n = int(np.linalg.norm(goal - p0) / (speed * 0.01)) + 1
    pts = [p0 + (goal - p0) * min(1.0, (k + 1) / n) for k in range(n)]
    return lambda i: pts[min(i // 10, n - 1)]


def test_tilt_activates_and_moves_above_tracking_then_returns_below():
    # the authors' order of the satisfied tasks: the joint-limit centring above the tilt drags the
    # tray to the tilt's activation threshold, again and again (with the defaults it stays level,
    # next test)
    core = CostpCore(paper_controller(**authors_inactive_order()))
    x = core.new_state()
    core.initialize(x, START_Q)
    rec = []
    _drive(core, x, 1500, _line(core.absolute_position(START_Q), GOAL), record=rec)
    active_tilt = np.array([r[2][TILT] for r in rec])
    assert active_tilt.any() and not active_tilt.all()  # it switched (both ways)
    for qd, tilt, act, lam, order in rec:
        order = [int(t) for t in order if t >= 0]
        if act[TILT] and lam >= 1.0:
            assert order.index(TILT) < order.index(ABS)  # active tilt above tracking
        if not act[TILT] and lam >= 1.0:
            # deactivated: dropped below every active task (rel always, the others when active)
            above = [t for t in order if t == REL or (t != TILT and act[t] > 0.5)]
            assert all(order.index(t) < order.index(TILT) for t in above), (order, act)
    assert max(r[1] for r in rec) < math.radians(core.cfg.tilt_bound_deg)


def test_tray_stays_level_with_the_tilt_line_above_the_centring():
    """The default order of the satisfied tasks, [rel, abs, tilt, jl] (Eq. 53), with the tilt held as
    the 2-row line task below the absolute one: along the straight line the tray stays level and the
    tilt task never activates; with the authors' [rel, abs, jl, tilt] (or the scalar row in the
    default order) the centring turns it to the activation threshold (3°) and the tasks switch."""
    def run(**kw):
        core = CostpCore(paper_controller(**kw))
        x = core.new_state()
        core.initialize(x, START_Q)
        rec = []
        _drive(core, x, 3000, _line(core.absolute_position(START_Q), GOAL), record=rec)
        order = [int(t) for t in x[core.layout.order] if t >= 0]
        return (max(math.degrees(r[1]) for r in rec), any(r[2][TILT] for r in rec),
                x[core.layout.switches], order, float(x[core.layout.errors][REL]))  # rel error at the end

    tilt, activated, switches, order, rel = run()
    assert tilt < 0.5 and not activated and switches == 0
    assert order == [REL, ABS, TILT, JL] and rel < 1e-4
    for kw in (authors_inactive_order(), dict(tilt_line_below_absolute=False)):
        tilt, activated, switches, order, rel = run(**kw)
        assert tilt > 2.9 and activated and switches >= 3, kw
        assert tilt < 5.0 and rel < 1e-4


def test_tilt_line_task_jacobian_against_finite_differences():
    """The line task's rows B^T J_l (B across l0) against central differences of its error B^T l
    along random joint directions that hold the relative pose, away from the start so the line is
    tilted."""
    core = CostpCore(paper_controller())
    x = core.new_state()
    core.initialize(x, START_Q)
    rng = np.random.default_rng(3)
    x[core.layout.q] += 0.1 * rng.standard_normal(14)  # a tilted tray (relative pose aside)
    q = x[core.layout.q].copy()

    def quantities(qq):
        core.kin.evaluate(qq)
        return core._lower_task_quantities(x, qq, np.zeros(14), 1.0)

    L = quantities(q)
    assert math.degrees(L["tilt"]) > 1.0
    rows, e, P_rel = L["rows_line"].copy(), L["e_line"].copy(), L["P_rel"].copy()
    B = np.array(tk.line_basis(*x[core.layout.l0])).reshape(2, 3)
    np.testing.assert_allclose(B @ B.T, np.eye(2), atol=1e-14)
    np.testing.assert_allclose(B @ x[core.layout.l0], 0.0, atol=1e-14)
    # |e| = sin(tilt): the components of the unit line across l0
    assert np.linalg.norm(e) == pytest.approx(math.sin(L["tilt"]), rel=1e-9)
    h = 1e-6
    for _ in range(5):
        # l's Jacobian uses ω_a = ½(ω_1 + ω_2), exact while the relative rotation is held: directions
        # in the relative task's nullspace
        v = P_rel @ rng.standard_normal(14)
        fd = (quantities(q + h * v)["e_line"] - quantities(q - h * v)["e_line"]) / (2 * h)
        np.testing.assert_allclose(rows @ v, fd, rtol=1e-6, atol=1e-9)


def test_tilt_stays_inside_its_set_while_dragged_outward():
    """The centring self-motion drags the tray tilt outward (without a tilt task it leaves the
    5° set within a second); with the set-based tilt task it stays inside."""
    cfg_off = paper_controller(switching=False, fixed_order=["rel", "abs", "jl"])
    core = CostpCore(cfg_off)
    x = core.new_state()
    core.initialize(x, START_Q)
    rec = []
    target = _line(core.absolute_position(START_Q), GOAL)
    _drive(core, x, 1000, target, record=rec)
    assert max(r[1] for r in rec) > math.radians(8.0)
    core = CostpCore(paper_controller())
    x = core.new_state()
    core.initialize(x, START_Q)
    rec = []
    _drive(core, x, 1000, target, record=rec)
    assert max(r[1] for r in rec) < math.radians(5.0)


def test_blended_velocity_is_continuous_across_switches():
    def max_jump(blend_time, defaults=False):
        # the tray acceleration limit and cap off: the blending alone (with the defaults below)
        kw = {} if defaults else dict(max_tray_acceleration=0.0, tray_acceleration_cap=0.0)
        # the authors' order of the satisfied tasks, whose centring drags the tilt to its
        # activation threshold: switches on the straight line
        core = CostpCore(paper_controller(blend_time=blend_time, **kw, **authors_inactive_order()))
        x = core.new_state()
        core.initialize(x, START_Q)
        rec = []
        _drive(core, x, 1500, _line(core.absolute_position(START_Q), GOAL), record=rec)
        qd = np.array([r[0] for r in rec])
        jumps = np.abs(np.diff(qd, axis=0)).max(axis=1)
        return jumps.max(), x[core.layout.switches]

    blended, n_blend = max_jump(0.02)
    instant, n_inst = max_jump(0.0)
    assert n_blend > 2 and n_inst > 2
    # with Λ ramping over 20 steps the largest per-step change is a fraction of a hard switch
    # (the two modes' velocities differ by up to ~6 rad/s here: the strong centring self-motion is
    # projected differently; 1/20 of that per step)
    assert blended < 0.2 * instant
    assert blended < 0.5  # rad/s per 1 ms step
    # the defaults (tray acceleration limit on the absolute task's reference) keep that bound
    limited, n_lim = max_jump(0.02, defaults=True)
    assert n_lim > 2 and limited < 0.2 * instant and limited < 0.5


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_tray_acceleration_limit(backend):
    """The absolute task's desired tray velocity changes by at most a_max·T per step; the commanded
    tray acceleration ‖J_a,p Δq̇‖/T (J_a,p recomputed here from the integrated joints) stays near the
    limit outside mode switches (tasks above the absolute one are not slowed); with the cap, the
    change below the relative pose is capped (the relative task's own change never is) and every
    step stays under the cup's slip threshold, while without either the same drive asks for more
    than μg; relative pose and tilt stay as without them."""
    kin = DualArmKinematics()

    def drive(a_max, cap):
        # the authors' order of the satisfied tasks: tilt switches on the straight line
        core = CostpCore(paper_controller(backend=backend, max_tray_acceleration=a_max,
                                          tray_acceleration_cap=cap, **authors_inactive_order()))
        S = core.layout
        x = core.new_state()
        core.initialize(x, START_Q)
        target = _line(core.absolute_position(START_Q), GOAL)
        qd_prev, v_prev, mode_prev = np.zeros(14), np.zeros(3), None
        a_tray, dv, steady, tilt, rel = [], [], [], [], []
        for i in range(3000):
            kin.evaluate(x[S.q])
            J_p = 0.5 * kin.Jv
            core.step(x, target(i), 1.0)
            qd = x[S.qd].copy()
            a_tray.append(np.linalg.norm(J_p @ (qd - qd_prev)) / core.T)
            dv.append(np.linalg.norm(x[S.v_abs_prev] - v_prev))
            mode = (tuple(x[S.order]), tuple(x[S.blocked]))
            steady.append(x[S.lam] >= 1.0 and mode == mode_prev)
            tilt.append(core.last["tilt"])
            rel.append(x[S.errors][REL])
            qd_prev, v_prev, mode_prev = qd, x[S.v_abs_prev].copy(), mode
        return np.array(a_tray), np.array(dv), np.array(steady), max(tilt), max(rel)

    a_free, _, _, tilt_free, rel_free = drive(0.0, 0.0)
    assert a_free.max() > 5.0
    # the reference limit alone
    a_lim, dv, steady, tilt_lim, rel_lim = drive(2.0, 0.0)
    assert dv.max() <= 2.0 * 1e-3 * (1 + 1e-9)
    assert steady.sum() > 2000 and a_lim[steady].max() < 2.0 * 1.1
    assert a_lim.max() > 3.0  # a switch of a task above the absolute one still jerks the tray
    assert tilt_lim <= tilt_free + 1e-3 and rel_lim <= rel_free + 1e-5
    # with the optional cap every step's tray acceleration is the capped part plus the relative
    # task's own change, which the cap never slows: it is not bounded by the cap itself, so the test
    # is the cap's purpose, the cup kept. The cup (μ 0.5 on the tray, docs/controller.md) slides
    # where the tray's acceleration exceeds μ g cos θ - g sin θ at the tilt bound θ = 5°: every step
    # stays under that, and under what the reference limit alone let through at a task switch.
    a_cap, dv, steady, tilt_cap, rel_cap = drive(2.0, 2.0)
    theta = math.radians(5.0)
    slip = 9.81 * (0.5 * math.cos(theta) - math.sin(theta))      # 4.03 m/s²
    assert a_cap.max() < slip and a_cap.max() < a_lim.max()
    assert tilt_cap < math.radians(5.0) and rel_cap <= rel_free + 1e-5


def test_fixed_order_never_switches():
    cfg = paper_controller(switching=False, fixed_order=["rel", "jl", "abs", "tilt"])
    core = CostpCore(cfg)
    x = core.new_state()
    core.initialize(x, START_Q)
    _drive(core, x, 600, _line(core.absolute_position(START_Q), GOAL))
    order = [int(t) for t in x[core.layout.order] if t >= 0]
    assert order == [REL, JL, ABS, TILT]
    assert x[core.layout.switches] == 0


def test_joint_limits_are_set_based_and_respected():
    """With joint 6 of both arms limited just above its start value, the motion that would push it
    out activates the joint-limit task (blocking the joint for the tasks below) and the joint stays
    inside its (reduced) limit."""
    q_max = Q_MAX.copy()
    q_max[5] = START_Q[5] + 0.25
    core = CostpCore(paper_controller(joint_limit_gain=1.0), q_min=Q_MIN, q_max=q_max)
    x = core.new_state()
    core.initialize(x, START_Q)
    jl_active = []
    q_hist = []
    target = _line(core.absolute_position(START_Q), GOAL)
    for i in range(3000):
        core.step(x, target(i), 1.0)
        jl_active.append(x[core.layout.active][JL])
        q_hist.append(x[core.layout.q].copy())
    q_hist = np.array(q_hist)
    assert np.any(jl_active)
    assert q_hist[:, 5].max() <= q_max[5] + 1e-12
    assert q_hist[:, 12].max() <= q_max[5] + 1e-12


def test_joint_limit_band_sets_where_the_task_activates():
    """joint_limit_margin is the activation band: the joint-limit task comes on at the first step
    where a joint moving outward has reached |n| = 1 - margin of its half range (n the normalised
    offset from mid-range), not before, and the joint stays inside its limit. A narrower band lets
    the joints go that much farther (what the fifth option uses, docs/running.md)."""
    reach = {}
    for margin in (0.05, 0.02):
        q_max = Q_MAX.copy()
        q_max[5] = START_Q[5] + 0.25
        core = CostpCore(paper_controller(joint_limit_gain=1.0, joint_limit_margin=margin),
                         q_min=Q_MIN, q_max=q_max)
        x = core.new_state()
        core.initialize(x, START_Q)
        target = _line(core.absolute_position(START_Q), GOAL)
        n_max, activated_at = 0.0, None
        for i in range(3000):
            n = np.abs((x[core.layout.q] - core.q_mid) / core.half_range)
            core.step(x, target(i), 1.0)
            if activated_at is None:
                if x[core.layout.active][JL]:
                    activated_at = n.max()
                else:
                    assert n.max() < 1.0 - margin + 1e-3   # never past the band while inactive
            n_max = max(n_max, n.max())
        assert activated_at is not None and activated_at >= 1.0 - margin
        assert activated_at < 1.0 - margin + 1e-3          # on the step the band is reached
        assert n_max < 1.0
        reach[margin] = n_max
    assert reach[0.02] > 1.0 - 0.05 + 0.02                   # well past the default band


@pytest.mark.parametrize("hold", [True, False])
def test_joint_limit_hold_slows_the_centring_only_while_above_the_funnel(hold):
    """joint_limit_hold: while the joint-limit task is active (above the absolute task) the mode's
    velocity is exactly the one with the centring scaled by joint_limit_hold_centring (the blocked
    joints held, a slow centring); below the absolute task the full centring acts as before; without
    hold (the authors' code) it acts fully in both."""
    q_max = Q_MAX.copy()
    q_max[5] = START_Q[5] + 0.25
    core = CostpCore(paper_controller(joint_limit_gain=1.0, joint_limit_hold=hold), q_min=Q_MIN,
                     q_max=q_max)
    x = core.new_state()
    core.initialize(x, START_Q)
    target = _line(core.absolute_position(START_Q), GOAL)
    S = core.layout
    for i in range(3000):
        core.step(x, target(i), 1.0)
        if x[S.active][JL] and x[S.lam] >= 1.0:
            break
    assert x[S.active][JL], "the joint-limit task never activated"
    L = dict(core.last)
    blocked = x[S.blocked] > 0.5
    assert blocked.any() and np.abs(L["u_jl"]).max() > 1e-6
    no_centring = dict(L, u_jl=np.zeros(14))
    f = core.cfg.joint_limit_hold_centring
    assert 0.0 < f < 0.5
    slow = dict(L, u_jl=f * L["u_jl"])
    above = [REL, TILT, JL, ABS]  # active: above the funnel
    below = [REL, ABS, JL, TILT]  # inactive: below it
    qd_above = core.mode_velocity(L, above, blocked)
    if hold:
        centring = CostpCore(paper_controller(joint_limit_gain=1.0, joint_limit_hold=False),
                             q_min=Q_MIN, q_max=q_max)  # the authors' full centring
        np.testing.assert_allclose(qd_above, centring.mode_velocity(slow, above, blocked), atol=1e-12)
        assert np.abs(qd_above - core.mode_velocity(no_centring, above, blocked)).max() > 1e-9
    else:
        assert np.abs(qd_above - core.mode_velocity(no_centring, above, blocked)).max() > 1e-6
    assert np.abs(core.mode_velocity(L, below, blocked)
                  - core.mode_velocity(no_centring, below, blocked)).max() > 1e-6
    # the blocked joints are not driven outward either way
    out = np.sign(L["n"][blocked]) * qd_above[blocked]
    assert np.all(out <= 1e-9)


def test_reduced_joint_ranges():
    core = CostpCore(paper_controller(joint_range_reduction=[0.12, 0.12, 0.12, 0.12, 0.12, 0.05, 0.12]))
    mid = 0.5 * (Q_MIN + Q_MAX)
    half = 0.5 * (Q_MAX - Q_MIN)
    np.testing.assert_allclose(core.q_max[:7] - mid, half * [0.88, 0.88, 0.88, 0.88, 0.88, 0.95, 0.88])
    np.testing.assert_allclose(core.q_min[7:], mid - half * [0.88, 0.88, 0.88, 0.88, 0.88, 0.95, 0.88])


# ----------------------------------------------------------------------------------------------
# The fast proof: a kinematic closed loop along the straight line start -> goal
# ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("a_max", [2.0, 0.0])
def test_kinematic_closed_loop_straight_line(a_max):
    """Defaults (tray acceleration limit 2 m/s²) and the limit off (the paper's controller)."""
    core = CostpCore(paper_controller(max_tray_acceleration=a_max))
    x = core.new_state()
    core.initialize(x, START_Q)
    p0 = core.absolute_position(START_Q)
    np.testing.assert_allclose(p0, [-0.7570, 0.0063, 0.6185], atol=1e-4)
    target = _line(p0, GOAL)
    S = core.layout
    worst = dict(track=0.0, rel_p=0.0, rel_r=0.0, tilt=0.0, joint=-np.inf, stop=0.0)
    for i in range(9500):
        core.step(x, target(i), 1.0)
        L = core.last
        # the line's reference stops dead at the goal (0.2 m/s to 0 in one planner step): with the
        # tray acceleration limit the tray needs v²/2a to stop, so that overshoot is checked apart
        moving = np.linalg.norm(target(i) - GOAL) > 1e-9
        key = "track" if moving or a_max == 0.0 else "stop"
        worst[key] = max(worst[key], L["d_cf"])
        worst["rel_p"] = max(worst["rel_p"], x[S.errors][REL])
        worst["rel_r"] = max(worst["rel_r"], x[S.rel_rot_err])
        worst["tilt"] = max(worst["tilt"], math.degrees(L["tilt"]))
        q = x[S.q]
        worst["joint"] = max(worst["joint"], float(np.max(np.r_[q - core.q_max, core.q_min - q])))
    assert worst["rel_p"] < 1e-3 and worst["rel_r"] < 0.1
    assert worst["tilt"] < core.cfg.tilt_bound_deg
    assert worst["joint"] < 0.0
    # the funnel (radius ≤ 5 mm) holds without the limits; with them the tray returns more slowly
    # after a task switch above the absolute task displaced it (7.5 mm at the worst step here)
    assert worst["track"] < (1e-2 if a_max > 0 else 5e-3)
    if a_max > 0:
        v = 0.2  # the line's speed
        assert worst["stop"] < v * v / (2 * a_max) + 1e-3
    assert x[S.clamped] == 0
    np.testing.assert_allclose(core.absolute_position(x[S.q]), GOAL, atol=1e-3)


# ----------------------------------------------------------------------------------------------
# Tray yaw task (extension: lowest priority, in the nullspace of every task)
# ----------------------------------------------------------------------------------------------

def _hand_line_yaw(kin, q):
    kin.evaluate(q)
    d = kin.p[0] - kin.p[1]
    return math.atan2(d[1], d[0])


def test_yaw_jacobian_matches_finite_differences():
    core = CostpCore(paper_controller(backend="numpy"))
    x = core.new_state()
    core.initialize(x, START_Q)
    p0 = core.absolute_position(START_Q)
    for _ in range(300):
        core.step(x, p0 + np.array([0.05, 0.03, 0.02]), 1.0)
    q = x[core.layout.q].copy()
    core.step(x, p0 + np.array([0.05, 0.03, 0.02]), 1.0)
    J = core.last["J_yaw"]  # of the joints the step started from
    kin = DualArmKinematics()
    h = 1e-6
    fd = np.array([(_hand_line_yaw(kin, q + h * e) - _hand_line_yaw(kin, q - h * e)) / (2 * h)
                   for e in np.eye(14)])
    np.testing.assert_allclose(J, fd, atol=1e-7)
    assert np.abs(J).max() > 0.1


@pytest.mark.parametrize("resolution,yaw_up", [("recursive", False), ("recursive", True), ("paper", False)])
def test_yaw_task_leaves_every_task_above_unchanged(resolution, yaw_up):
    on = CostpCore(paper_controller(resolution=resolution, backend="numpy", yaw_above_centring=yaw_up))
    off = CostpCore(paper_controller(resolution=resolution, backend="numpy", yaw_gain=0.0))
    x = on.new_state()
    on.initialize(x, START_Q)
    p0 = on.absolute_position(START_Q)
    for _ in range(200):
        on.step(x, p0 + np.array([0.02, 0.0, 0.01]), 1.0)
    x[on.layout.yaw0] += 0.3  # a yaw error the task has to act on
    on.step(x, p0 + np.array([0.02, 0.0, 0.01]), 1.0)
    L = on.last
    blocked = np.zeros(14, bool)
    blocked[[5, 12]] = True
    for order in ([REL, ABS, TILT, JL], [REL, ABS, JL, TILT], [REL, TILT, ABS, JL], [REL, JL, ABS, TILT],
                  [REL, TILT, JL, ABS]):
        # the tilt's rows: the 2-row line below the absolute task (recursive resolution), else the
        # scalar row f (the other tilt direction is free there)
        line = resolution == "recursive" and order.index(TILT) > order.index(ABS)
        task_rows = {REL: L["J_rel"], ABS: L["J_pa"], TILT: L["rows_line"] if line else L["J_f"][None, :],
                     JL: np.eye(14)[blocked]}
        # the tasks above the yaw: all, or (yaw_above_centring) those before the centring when that
        # is below the absolute task
        jl_low = yaw_up and order.index(JL) > order.index(ABS)
        above = order[:order.index(JL)] if jl_low else order
        with_yaw = on.mode_velocity(L, order, blocked)
        without = off.mode_velocity(L, order, blocked)
        assert np.linalg.norm(with_yaw - without) > 1e-3  # it does act
        for t in above:
            if t == ABS:  # exact in its strong directions (absolute_projector_damping)
                _assert_absolute_kept(on, L, order, task_rows, with_yaw, without)
            else:
                np.testing.assert_allclose(task_rows[t] @ with_yaw, task_rows[t] @ without, atol=1e-9)
        # and it turns the tray toward its start yaw
        assert L["J_yaw"] @ with_yaw > L["J_yaw"] @ without


def test_yaw_task_keeps_the_tray_yaw_through_a_detour():
    """Kinematic closed loop on a detour (up, sideways, over, down to the goal): without the yaw task
    the tray turns by about 30° and the arms end short of the goal; with it the yaw stays within 4°
    with the defaults (3.3° measured; the authors' order 2.6°) and within 2.5° with the yaw above
    the centring (1.8°), and the goal is reached."""
    result = {}
    for gain, up in ((0.0, False), (2.0, False), (2.0, True)):
        core = CostpCore(paper_controller(yaw_gain=gain, yaw_above_centring=up))
        x = core.new_state()
        core.initialize(x, START_Q)
        p0 = core.absolute_position(START_Q)
        wps = [p0, p0 + np.array([0.4, 0.2, 0.25]), np.array([0.2, -0.15, 0.95]), GOAL]
        pts = []
        for a, b in zip(wps[:-1], wps[1:]):
            n = int(np.linalg.norm(b - a) / 0.002) + 1
            pts += [a + (b - a) * (k + 1) / n for k in range(n)]
        kin = DualArmKinematics()
        y0 = _hand_line_yaw(kin, START_Q)
        worst = 0.0
        for i in range(len(pts) * 10 + 3000):
            core.step(x, pts[min(i // 10, len(pts) - 1)], 1.0)
            if i % 50 == 0:
                worst = max(worst, abs(math.degrees(_hand_line_yaw(kin, x[core.layout.q]) - y0)))
        result[gain, up] = (worst, np.linalg.norm(core.absolute_position(x[core.layout.q]) - GOAL))
    assert result[0.0, False][0] > 20.0 and result[0.0, False][1] > 5e-3
    assert result[2.0, False][0] < 4.0 and result[2.0, False][1] < 1e-3
    assert result[2.0, True][0] < 2.5 and result[2.0, True][1] < 1e-3


# ----------------------------------------------------------------------------------------------
# Configuration
# ----------------------------------------------------------------------------------------------

def test_config_yaml_round_trip_and_validation():
    cfg = yaml_load_typed(schema=ControllerConfig, data="""
joint_limit_gain: 3.0
switching: false
fixed_order: [rel, jl, abs, tilt]
joint_range_reduction: [0.12, 0.12, 0.12, 0.12, 0.12, 0.05, 0.12]
v_max: 0.3
""")
    cfg.validate("controller")
    assert cfg.joint_limit_gain == 3.0 and cfg.fixed_order[1] == "jl" and cfg.v_max == 0.3
    bad = [
        (dict(tilt_bound_deg=-1.0), "controller.tilt_bound_deg"),
        (dict(relative_damping=float("nan")), "controller.relative_damping"),
        (dict(fixed_order=["abs", "rel"]), "controller.fixed_order[0]"),
        (dict(priority_order=["rel", "wobble"]), "controller.priority_order[1]"),
        (dict(joint_range_reduction=[0.1, 0.2]), "controller.joint_range_reduction"),
        (dict(resolution="qp"), "controller.resolution"),
        (dict(v_max=0.0), "controller.v_max"),
        (dict(funnel_radius_min=0.01, funnel_radius_max=0.005), "controller.funnel_radius_min"),
        (dict(max_tray_acceleration=-1.0), "controller.max_tray_acceleration"),
        (dict(max_tray_acceleration=float("inf")), "controller.max_tray_acceleration"),
        (dict(tray_acceleration_cap=-0.5), "controller.tray_acceleration_cap"),
        (dict(joint_limit_hold_centring=1.5), "controller.joint_limit_hold_centring"),
        (dict(yaw_gain=-1.0), "controller.yaw_gain"),
        (dict(yaw_max_rate=float("nan")), "controller.yaw_max_rate"),
        (dict(absolute_projector_damping=-1e-3), "controller.absolute_projector_damping"),
        (dict(absolute_projector_damping=float("inf")), "controller.absolute_projector_damping"),
    ]
    for kwargs, field in bad:
        with pytest.raises(ScenarioError) as info:
            paper_controller(**kwargs).validate("controller")
        assert info.value.field == field


def test_step_rejects_bad_inputs():
    core = CostpCore(paper_controller())
    x = core.new_state()
    with pytest.raises(ValueError, match="not initialised"):
        core.step(x, np.zeros(3), 1.0)
    core.initialize(x, START_Q)
    with pytest.raises(ValueError, match="reference"):
        core.step(x, np.array([np.nan, 0.0, 0.0]), 1.0)
    with pytest.raises(ValueError, match="d_min"):
        core.step(x, np.zeros(3), float("nan"))
    with pytest.raises(ValueError, match="non-finite"):
        core.initialize(x, np.full(14, np.nan))


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_commanded_joint_accelerations_are_reported_against_the_panda_limits(backend):
    """State qdd_peak / qdd_over against an independent count over the recorded q̇: the largest
    |Δq̇_j| / (a_j T) with a_j the Panda's published limits (libfranka), and the steps above 1. The
    authors' order of the satisfied tasks asks for several times the limits on the straight line
    (the centring's self-motion and the tilt switches); the defaults stay far lower there."""
    from pmaf_drake.robot import QDD_MAX

    bound = np.r_[QDD_MAX, QDD_MAX] * 1e-3
    peaks = {}
    for name, kw in (("authors", authors_inactive_order()), ("defaults", {})):
        core = CostpCore(paper_controller(backend=backend, **kw))
        S = core.layout
        x = core.new_state()
        core.initialize(x, START_Q)
        target = _line(core.absolute_position(START_Q), GOAL)
        qd = [x[S.qd].copy()]
        for i in range(3000):
            core.step(x, target(i), 1.0)
            qd.append(x[S.qd].copy())
        ratio = (np.abs(np.diff(np.array(qd), axis=0)) / bound).max(axis=1)
        assert x[S.qdd_peak] == pytest.approx(ratio.max(), rel=1e-9)
        assert x[S.qdd_over] == np.sum(ratio > 1.0 + 1e-6)
        peaks[name] = ratio.max()
    assert peaks["authors"] > 5.0 and peaks["defaults"] < peaks["authors"]
