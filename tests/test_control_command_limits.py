"""The command shaper (control/command_limits.py): every shaped stream's finite differences stay
inside the Panda's published limits (pmaf_drake.robot), a command already inside passes unchanged,
the task direction is kept, joints brake ahead of their range limits, and the controller with
``command_limits`` reaches its goal with a stream a Panda accepts (without it the same stream does
not: the check can fail)."""
import numpy as np
import pytest

from pmaf_drake.control.command_limits import CommandLimits, shape_joint_velocity
from pmaf_drake.control.config import ControllerConfig
from pmaf_drake.control.costp import CostpCore
from pmaf_drake.robot import Q_MAX, Q_MIN, QD_MAX, QDD_MAX, QDDD_MAX, START_Q
from pmaf_drake.sim.kinematic_loop import run_kinematic_loop, straight_line_targets

T = 0.001
V = np.r_[QD_MAX, QD_MAX]
A = np.r_[QDD_MAX, QDD_MAX]
J = np.r_[QDDD_MAX, QDDD_MAX]


def _shape_stream(targets, q0, limits, fn=shape_joint_velocity):
    """Run the shaper over a list of target velocities; returns the commanded positions (n+1, 14)."""
    q, qd, a = q0.astype(float).copy(), np.zeros(14), np.zeros(14)
    out_qd, out_a = np.zeros(14), np.zeros(14)
    qs = [q.copy()]
    for tgt in targets:
        fn(np.asarray(tgt, float), q, qd, a, limits.v, limits.a, limits.j, limits.q_min, limits.q_max, T,
           out_qd, out_a)
        qd, a = out_qd.copy(), out_a.copy()
        q = q + qd * T
        qs.append(q.copy())
    return np.array(qs)


def _ratios(qs):
    """Peak |finite difference| / published limit of velocity, acceleration and jerk (1 kHz)."""
    v = np.diff(qs, axis=0) / T
    a = np.diff(v, axis=0) / T
    j = np.diff(a, axis=0) / T
    return np.max(np.abs(v) / V), np.max(np.abs(a) / A), np.max(np.abs(j) / J)


def _limits(fraction=0.95):
    return CommandLimits.panda(Q_MIN, Q_MAX, T, fraction)


def test_a_step_of_the_target_velocity_is_shaped_inside_every_limit_and_then_reached():
    rng = np.random.default_rng(3)
    target = rng.uniform(-0.8, 0.8, 14)  # over 0.5 s no joint comes near its range limit
    qs = _shape_stream([target] * 500, START_Q, _limits())
    rv, ra, rj = _ratios(qs)
    assert rv <= 0.95 + 1e-9 and ra <= 0.95 + 1e-9 and rj <= 0.95 + 1e-9
    np.testing.assert_allclose(np.diff(qs[-3:], axis=0)[-1] / T, target, atol=1e-9)  # reached
    # the unshaped stream (a jump from rest) breaks the acceleration limit by far: the check can fail
    raw = np.vstack([START_Q, START_Q + np.cumsum(np.tile(target * T, (500, 1)), axis=0)])
    assert _ratios(np.vstack([START_Q, raw]))[1] > 10


def test_a_command_inside_the_limits_passes_unchanged():
    # a velocity ramp of 1 rad/s² (far inside 7.5 rad/s²) with a jerk of 0 after its first step
    slope = np.linspace(-1.0, 1.0, 14)
    L = _limits()
    targets = [slope * 1.0e-3 * k for k in range(1, 200)]
    # start already moving at the first target's acceleration (no jerk at the first step)
    q, qd, a = START_Q.copy(), np.zeros(14), slope * 1.0
    out_qd, out_a = np.zeros(14), np.zeros(14)
    for tgt in targets:
        s = shape_joint_velocity(tgt, q, qd, a, L.v, L.a, L.j, L.q_min, L.q_max, T, out_qd, out_a)
        np.testing.assert_array_equal(out_qd, tgt)
        assert s == 1.0
        qd, a = out_qd.copy(), out_a.copy()
        q = q + qd * T


def test_the_uniform_stage_keeps_the_direction_of_the_velocity_change():
    L = _limits()
    target = np.linspace(0.2, 1.4, 14) * np.where(np.arange(14) % 2, 1, -1)
    out_qd, out_a = np.zeros(14), np.zeros(14)
    s = shape_joint_velocity(target, START_Q.copy(), np.zeros(14), np.zeros(14), L.v, L.a, L.j, L.q_min,
                             L.q_max, T, out_qd, out_a)
    assert 0.0 < s < 1.0
    # parallel to the target: every joint got the same fraction of its target velocity
    np.testing.assert_allclose(out_qd / target, s, rtol=1e-9)


def test_a_joint_running_to_its_range_limit_brakes_and_stops_before_it_while_the_others_go_on():
    L = _limits()
    q0 = START_Q.copy()
    q0[3] = Q_MAX[3] - 0.35  # joint 4 of the left arm, 0.35 rad below its upper limit
    target = np.zeros(14)
    target[3] = 2.0  # drives it into the limit
    target[8] = 0.1  # another joint moves as asked
    qs = _shape_stream([target] * 3000, q0, L)
    assert qs[:, 3].max() < Q_MAX[3]
    assert qs[-1, 3] > Q_MAX[3] - 0.01  # it got there (stopped at the limit, not far before)
    rv, ra, rj = _ratios(qs)
    assert ra <= 0.95 + 1e-9 and rj <= 0.95 + 1e-9
    np.testing.assert_allclose(np.diff(qs[-2:], axis=0)[0, 8] / T, 0.1, atol=1e-9)


def test_the_compiled_shaper_equals_the_uncompiled_code():
    fn = getattr(shape_joint_velocity, "py_func", None)
    if fn is None:
        pytest.skip("numba not installed: only the uncompiled code runs")
    rng = np.random.default_rng(7)
    targets = [rng.uniform(-3, 3, 14) for _ in range(400)]
    q0 = START_Q.copy()
    np.testing.assert_allclose(_shape_stream(targets, q0, _limits(), fn),
                               _shape_stream(targets, q0, _limits()), rtol=0, atol=1e-12)


@pytest.mark.parametrize("limits_on", [True, False])
def test_the_controller_with_command_limits_reaches_its_goal_with_a_stream_a_panda_accepts(limits_on):
    core = CostpCore(ControllerConfig(command_limits=limits_on, clearance_guard=False))
    p0 = core.absolute_position(START_Q)
    goal = p0 + np.array([0.3, 0.2, -0.2])
    x, logs = run_kinematic_loop(core, START_Q, straight_line_targets(p0, goal), 6000, log_every=1)
    qs = logs["commanded_joints"][1]
    rv, ra, rj = _ratios(qs)
    if limits_on:
        assert max(rv, ra, rj) <= 1.0
        assert np.linalg.norm(core.absolute_position(x[core.layout.q]) - goal) < 1e-3
        assert x[core.layout.qdd_peak] <= 1.0
    else:  # the paper's controller: its start already exceeds the acceleration limit
        assert ra > 1.0


def test_the_fraction_is_checked():
    with pytest.raises(ValueError, match="fraction"):
        CommandLimits.panda(Q_MIN, Q_MAX, T, 1.5)


def test_the_shaped_state_is_the_same_with_the_compiled_and_the_numpy_step():
    """The compiled step and the numpy reference give the same shaped command and the same absolute
    position and Jacobian outputs (recomputed after the shaper changed the command)."""
    states = []
    for backend in ("numba", "numpy"):
        core = CostpCore(ControllerConfig(command_limits=True, clearance_guard=False, backend=backend))
        p0 = core.absolute_position(START_Q)
        x, _ = run_kinematic_loop(core, START_Q, straight_line_targets(p0, p0 + np.array([0.2, 0.1, -0.1])),
                                  300, log_every=1)
        S = core.layout
        np.testing.assert_allclose(x[S.p_abs], core.absolute_position(x[S.q]), atol=1e-12)
        states.append(np.r_[x[S.q], x[S.qd], x[S.qdd], x[S.p_abs], x[S.J_abs]])
    np.testing.assert_allclose(states[0], states[1], atol=1e-9)
