"""The joint acceleration limit of the commanded joints (`controller.joint_acceleration_limit`): the
scale of one share against its bounds (hand-worked), the per-task limiting in closed loops against
an independent per-step check of the commanded velocities, both backends, and the report of the
commanded accelerations against the Panda's published limits."""
import math

import numpy as np
import pytest

from pmaf_drake.control import tasks as tk
from pmaf_drake.control.config import ControllerConfig, authors_inactive_order
from pmaf_drake.control.costp import REL, CostpCore
from pmaf_drake.control.kinematics import Q_START
from pmaf_drake.errors import ScenarioError
from pmaf_drake.panda_kinematics import QDD_MAX

GOAL = np.array([0.5, 0.0, 0.7])
PANDA = [float(a) for a in QDD_MAX]


def test_rate_limit_scale_hand_worked():
    lo, hi = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    z = np.zeros(2)
    assert tk.rate_limit_scale(np.array([0.5, -0.5]), z, lo, hi) == 1.0  # inside: whole
    assert tk.rate_limit_scale(np.array([2.0, 0.0]), z, lo, hi) == 0.5  # 0 + s 2 reaches 1
    assert tk.rate_limit_scale(np.array([2.0, -4.0]), z, lo, hi) == 0.25  # the tighter joint
    b = np.array([1.5, 0.0])  # b already beyond hi in joint 0
    assert tk.rate_limit_scale(np.array([2.0, 0.0]), b, lo, hi) == 0.0  # may not go further out
    assert tk.rate_limit_scale(np.array([0.0, 0.0]), b, lo, hi) == 1.0  # back inward: whole
    assert tk.rate_limit_scale(np.array([-3.5, 0.0]), b, lo, hi) == pytest.approx(0.5)  # not past lo
    # a rounding-size change does not decide the scale
    assert tk.rate_limit_scale(np.array([1.0 + 1e-12, 0.5]), np.array([1.0, 0.0]), lo, hi) == 1.0


def test_rate_bounds_clip_to_the_speed_limit():
    lo, hi = np.empty(3), np.empty(3)
    tk.rate_bounds(np.array([0.0, 1.99, -2.0]), np.array([0.01, 0.02, 0.0]), 2.0, lo, hi)
    np.testing.assert_allclose(lo, [-0.01, 1.97, -2.0])
    np.testing.assert_allclose(hi, [0.01, 2.0, 2.0])  # speed-clipped; bound 0 = speed only


def _line(p0, goal, speed=0.2):
    n = int(np.linalg.norm(goal - p0) / (speed * 0.01)) + 1
    pts = [p0 + (goal - p0) * min(1.0, (k + 1) / n) for k in range(n)]
    return lambda i: pts[min(i // 10, n - 1)]


def _drive(backend, steps=3000, order=None, record_tilt=False, **kw):
    """The authors' order of the satisfied tasks on the straight line (unless ``order`` is given):
    the centring's self-motion and the tilt's switches ask for the largest joint accelerations of
    the kinematic tests."""
    core = CostpCore(ControllerConfig(backend=backend, **(order or authors_inactive_order()), **kw))
    S = core.layout
    x = core.new_state()
    core.initialize(x, Q_START)
    target = _line(core.absolute_position(Q_START), GOAL)
    qd, rel = [x[S.qd].copy()], []
    for i in range(steps):
        core.step(x, target(i), 1.0)
        qd.append(x[S.qd].copy())
        rel.append(x[S.errors][REL])
        if record_tilt:
            core.max_tilt = max(getattr(core, "max_tilt", 0.0), core.last["tilt"])
    return core, x, np.array(qd), max(rel)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_commanded_joint_accelerations_stay_within_the_limit(backend):
    bound = np.r_[QDD_MAX, QDD_MAX] * 1e-3  # per 1 ms step
    core, x, qd, rel = _drive(backend, joint_acceleration_limit=PANDA)
    S = core.layout
    ratio = np.abs(np.diff(qd, axis=0)) / bound
    assert ratio.max() <= 1.0 + 1e-6  # every step, every joint (the relative pose's own change
    # never needed more here)
    assert np.max(np.abs(qd)) <= core.cfg.max_joint_speed + 1e-12
    # the state's report equals the check above
    assert x[S.qdd_peak] == pytest.approx(ratio.max(), rel=1e-9)
    assert x[S.qdd_over] == 0
    # without the limit the same drive asks for several times the Panda's accelerations
    core0, x0, qd0, rel0 = _drive(backend, joint_acceleration_limit=[])
    ratio0 = np.abs(np.diff(qd0, axis=0)) / bound
    assert ratio0.max() > 5.0
    assert x0[core0.layout.qdd_peak] == pytest.approx(ratio0.max(), rel=1e-9)
    assert x0[core0.layout.qdd_over] == np.sum(ratio0.max(axis=1) > 1.0 + 1e-6) > 0
    # the relative pose holds as without the limit (its error 0.1 mm at the start either way; the
    # last shares are projected into its nullspace whole every step)
    assert rel0 < 1e-4 and rel < rel0 + 5e-5


def test_backends_agree_with_the_limit_on():
    """Kernel = numpy step by step (1e-9) through the authors' order's switches and blends with the
    limit binding."""
    a = CostpCore(ControllerConfig(backend="numpy", joint_acceleration_limit=PANDA, **authors_inactive_order()))
    b = CostpCore(ControllerConfig(backend="numba", joint_acceleration_limit=PANDA, **authors_inactive_order()))
    xa, xb = a.new_state(), b.new_state()
    a.initialize(xa, Q_START)
    b.initialize(xb, Q_START)
    S = a.layout
    target = _line(a.absolute_position(Q_START), GOAL)
    blends = 0
    for i in range(2500):
        d_min = 0.2 + 0.15 * math.sin(i * 0.003)
        a.step(xa, target(i), d_min)
        b.step(xb, target(i), d_min)
        assert float(np.max(np.abs(xa - xb))) < 1e-9, i
        blends += xa[S.lam] < 1.0
    assert xa[S.switches] >= 3 and blends > 0
    assert xa[S.qdd_peak] == pytest.approx(1.0, abs=1e-6)  # the limit was reached


def test_the_default_line_keeps_within_the_limit_and_the_tray_level():
    order = dict(inactive_order=["absolute_funnel", "tilt", "joint_limits"], tilt_line_below_absolute=True)
    core, x, qd, rel = _drive("auto", order=order, joint_acceleration_limit=PANDA, record_tilt=True)
    assert np.max(np.abs(np.diff(qd, axis=0)) / (np.r_[QDD_MAX, QDD_MAX] * 1e-3)) <= 1.0 + 1e-6
    assert core.max_tilt < math.radians(0.5) and rel < 2e-4


@pytest.mark.parametrize("value, field", [([15.0] * 6, "joint_acceleration_limit"),
                                          ([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, -1.0],
                                           "joint_acceleration_limit[6]"),
                                          ([15.0, 7.5, float("nan"), 12.5, 15.0, 20.0, 20.0],
                                           "joint_acceleration_limit[2]")])
def test_bad_limits_name_the_field(value, field):
    with pytest.raises(ScenarioError) as info:
        ControllerConfig(joint_acceleration_limit=value).validate("controller")
    assert field in str(info.value)
