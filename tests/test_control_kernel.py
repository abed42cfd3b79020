"""The compiled (numba) control step against the numpy reference step (`CostpCore`, backend 'numpy'):
its linear algebra and kinematics on their own, then whole closed loops with task switches, blending
and blocked joints, compared state vector by state vector."""
import math

import numpy as np
import pytest

from pmaf_drake.control import kernel as kn
from pmaf_drake.control import tasks as tk
from pmaf_drake.control.config import ControllerConfig, authors_inactive_order
from pmaf_drake.control.costp import JL, TILT, CostpCore
from pmaf_drake.sim.kinematic_loop import straight_line_targets
from pmaf_drake.robot import Q_MAX, Q_MIN, START_Q
from pmaf_drake.control.kinematics import DualArmKinematics
from pmaf_drake.errors import ScenarioError
from paper_settings import paper_controller


GOAL = (0.5, 0.0, 0.7)
REDUCED = [0.12, 0.12, 0.12, 0.12, 0.12, 0.05, 0.12]


# ----------------------------------------------------------------------------------------------
# building blocks
# ----------------------------------------------------------------------------------------------

def test_inverse_eigen_and_projector_match_numpy():
    rng = np.random.default_rng(5)
    for n in (1, 2, 3, 6):
        A = rng.standard_normal((n, n))
        np.testing.assert_allclose(kn._inv(A), np.linalg.inv(A), rtol=1e-10, atol=1e-10)
    assert np.isnan(kn._inv(np.zeros((3, 3)))).all()  # singular: NaN like inv_small
    S = rng.standard_normal((5, 5))
    S = S + S.T
    w, V = kn._sym_eig(S)
    np.testing.assert_allclose(w, np.linalg.eigvalsh(S), atol=1e-12)
    np.testing.assert_allclose(V @ np.diag(w) @ V.T, S, atol=1e-12)
    np.testing.assert_allclose(V.T @ V, np.eye(5), atol=1e-12)
    J1 = rng.standard_normal((6, 14))
    P = tk.projector_from_rows(J1)
    for rows in (rng.standard_normal((1, 14)), rng.standard_normal((3, 14)), np.eye(14)[[5, 12]],
                 np.vstack([J1[:2], J1[0] + J1[1]]),  # in the row space of J1: nothing left
                 np.vstack([rng.standard_normal(14)] * 2)):  # two equal rows: rank 1
        np.testing.assert_allclose(kn._project_out_rows(P, rows, 1e-9), tk.project_out_rows(P, rows),
                                   atol=1e-11)
    np.testing.assert_allclose(kn._mm(J1, P), J1 @ P, atol=1e-12)
    np.testing.assert_allclose(kn._mmt(J1, J1), J1 @ J1.T, atol=1e-12)
    np.testing.assert_allclose(kn._mtm(J1, J1), J1.T @ J1, atol=1e-12)


def test_compiled_kinematics_matches_numpy():
    core = CostpCore(paper_controller(backend="numba"))
    M, D, bases = core._kargs[3:6]
    kin = DualArmKinematics()
    rng = np.random.default_rng(7)
    p, R, Jv, Jw = np.zeros((2, 3)), np.zeros((2, 3, 3)), np.zeros((3, 14)), np.zeros((3, 14))
    for _ in range(20):
        q = rng.uniform(np.tile(Q_MIN, 2), np.tile(Q_MAX, 2))
        kin.evaluate(q)
        kn.fk(q, M, D, bases, p, R, Jv, Jw)
        for a, b in ((p, kin.p), (R, kin.R), (Jv, kin.Jv), (Jw, kin.Jw)):
            np.testing.assert_allclose(a, b, atol=1e-13)
        pa, Ja = np.zeros(3), np.zeros(42)
        kn.absolute_outputs(q, M, D, bases, pa, Ja)
        np.testing.assert_allclose(pa, 0.5 * (kin.p[0] + kin.p[1]), atol=1e-13)
        np.testing.assert_allclose(Ja.reshape(3, 14), 0.5 * kin.Jv, atol=1e-13)


# ----------------------------------------------------------------------------------------------
# whole steps
# ----------------------------------------------------------------------------------------------

def _pair(q_max=None, **kw):
    a = CostpCore(paper_controller(backend="numpy", **kw), q_max=q_max)
    b = CostpCore(paper_controller(backend="numba", **kw), q_max=q_max)
    assert a.backend == "numpy" and b.backend == "numba"
    xa, xb = a.new_state(), b.new_state()
    a.initialize(xa, START_Q)
    b.initialize(xb, START_Q)
    np.testing.assert_array_equal(xa, xb)
    return a, b, xa, xb


def _tight_q_max():
    q_max = Q_MAX.copy()
    q_max[5] = START_Q[5] + 0.25  # joint 6 runs into it on the way to the goal
    return q_max


# name: (config, joint limits, steps, what the run must pass through). With the defaults the tray
# stays level on the straight line (no tilt switching); the authors' order of the satisfied tasks
# (the centring above the tilt) drags the tilt to its activation threshold again and again.
CLOSED_LOOPS = {
    "defaults": (dict(), None, 3000, ()),
    "authors_order": (authors_inactive_order(), None, 3000, ("tilt", "blend")),
    "fixed_order_exp2": (dict(switching=False, joint_limit_gain=2.0, tilt_gain=0.1), None, 3000, ()),
    "normalized_jl_no_blend": (dict(joint_limit_normalized=True, joint_limit_exponent=2, blend_time=0.0,
                                    clamp_joints=False, **authors_inactive_order()), None, 2500, ("tilt",)),
    "tight_joint_limit": (dict(joint_limit_gain=1.0), "tight", 3000, ("jl", "blend")),
    "tight_joint_limit_authors_order": (dict(joint_limit_gain=1.0, **authors_inactive_order()), "tight", 3000,
                                        ("jl", "tilt", "blend")),
    "yaw_task_off": (dict(yaw_gain=0.0, **authors_inactive_order()), None, 2000, ("tilt", "blend")),
    "yaw_above_centring": (dict(yaw_above_centring=True, joint_limit_gain=1.0), "tight", 3000, ("jl", "blend")),
}


@pytest.mark.parametrize("name", list(CLOSED_LOOPS))
def test_closed_loop_matches_numpy_reference(name):
    """Kinematic closed loop (commanded joints = robot) on the straight line, d_min varying so the
    funnel radius moves: the compiled and the numpy step give the same state to 1e-9 at every step,
    through task activations, blends and (for the tight limit) blocked joints."""
    kw, qm, steps, expect = CLOSED_LOOPS[name]
    a, b, xa, xb = _pair(q_max=_tight_q_max() if qm == "tight" else None, **kw)
    S = a.layout
    tg = straight_line_targets(a.absolute_position(START_Q), GOAL)
    seen = dict(tilt=False, jl=False, blend=False)
    worst = 0.0
    for i in range(steps):
        d_min = 0.2 + 0.15 * math.sin(i * 0.003)  # radius between its near and far values
        qa = a.step(xa, tg(i), d_min)
        qb = b.step(xb, tg(i), d_min)
        worst = max(worst, float(np.max(np.abs(xa - xb))))
        assert worst < 1e-9, f"step {i}: states differ by {worst}"
        np.testing.assert_array_equal(qb, xb[S.qd])
        seen["tilt"] |= bool(xa[S.active][TILT])
        seen["jl"] |= bool(xa[S.active][JL])
        seen["blend"] |= bool(xa[S.lam] < 1.0) and i > 50
    assert xa[S.switches] == xb[S.switches]
    if "tilt" in expect:
        assert xa[S.switches] >= 3 and seen["tilt"]
    if "blend" in expect:
        assert seen["blend"]
    if "jl" in expect:
        assert seen["jl"] and xa[S.switches] >= 1
    if not expect:
        assert not seen["tilt"]


@pytest.mark.parametrize("kw,steps", [(dict(joint_range_reduction=REDUCED), 7000),
                                      (dict(funnel_rows=1), 800)])
def test_single_steps_match_along_a_reference_trajectory(kw, steps, monkeypatch):
    """Configurations whose closed loop amplifies rounding (the numpy step run against itself with a
    1e-13 joint perturbation diverges too: reduced ranges near t = 6 s, the 1-row funnel from the
    start): every step from the numpy trajectory's state is computed by both backends and compared
    (relative 1e-8), so each branch taken along the trajectory is checked."""
    a, b, xa, _ = _pair(**kw)
    rows_seen = set()
    orig = tk.project_out_rows

    def counting(P, rows, rtol=1e-9):
        rows_seen.add(rows.shape[0])
        return orig(P, rows, rtol)

    monkeypatch.setattr(tk, "project_out_rows", counting)
    tg = straight_line_targets(a.absolute_position(START_Q), GOAL)
    for i in range(steps):
        xb = xa.copy()
        a.step(xa, tg(i), 1.0)
        b.step(xb, tg(i), 1.0)
        rel = float(np.max(np.abs(xa - xb) / (1.0 + np.abs(xa))))
        assert rel < 1e-8, f"step {i}: relative difference {rel}"
    assert 1 in rows_seen  # single-row projector path
    if "joint_range_reduction" in kw:
        assert 2 in rows_seen  # two blocked joints: the eigen-decomposition path


def test_last_step_quantities_are_available_with_the_compiled_step():
    a, b, xa, xb = _pair()
    tg = straight_line_targets(a.absolute_position(START_Q), GOAL)
    for i in range(300):
        a.step(xa, tg(i), 0.2)
        b.step(xb, tg(i), 0.2)
    La, Lb = a.last, b.last
    for key in ("e_rel", "J_rel", "u_rel", "P_rel", "J_pa", "v_abs", "J_f", "u_jl", "n"):
        np.testing.assert_allclose(Lb[key], La[key], atol=1e-9, err_msg=key)
    for key in ("d_cf", "tilt", "radius", "fdot"):
        assert Lb[key] == pytest.approx(La[key], abs=1e-12)


def test_backend_selection_and_validation():
    assert CostpCore(paper_controller()).backend == "numba"  # auto, numba installed
    assert CostpCore(paper_controller(resolution="paper")).backend == "numpy"  # not covered: numpy
    assert CostpCore(paper_controller(backend="numpy")).backend == "numpy"
    for kwargs in (dict(backend="fortran"), dict(backend="numba", resolution="paper"),
                   dict(backend="numba", singular_value_task=True)):
        with pytest.raises(ScenarioError) as info:
            paper_controller(**kwargs).validate("controller")
        assert info.value.field == "controller.backend"


def test_compiled_step_rejects_a_state_of_the_wrong_size():
    core = CostpCore(paper_controller(backend="numba"))
    x = core.new_state()
    core.initialize(x, START_Q)
    with pytest.raises(ValueError, match="size"):
        core.step(x[:-1], np.zeros(3), 1.0)
    with pytest.raises(ValueError, match="size"):
        core.step_xyz(np.r_[x, 0.0], 0.0, 0.0, 0.0, 1.0)
