"""SLAC wired into the full station: the controller's landing inputs, the station with a landing
section, and (slow) a full landing run through the runner."""
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from pmaf_drake.control.costp import CostpCore
from pmaf_drake.robot import START_Q
from pmaf_drake.control.kinematics import DualArmKinematics
from pmaf_drake.systems.controller import CostpController
from paper_settings import paper_controller

P0 = np.array([-0.75697312, 0.00630046, 0.61847404])
REF = np.r_[P0 + [0.02, 0.0, -0.01], np.zeros(3)]


def _fixed(c, tilt=None, adm=None):
    ctx = c.CreateDefaultContext()
    c.GetInputPort("left_state").FixValue(ctx, np.r_[START_Q[:7], np.zeros(7)])
    c.GetInputPort("right_state").FixValue(ctx, np.r_[START_Q[7:], np.zeros(7)])
    c.GetInputPort("reference").FixValue(ctx, REF)
    c.GetInputPort("d_min").FixValue(ctx, [1.0])
    if tilt is not None:
        c.GetInputPort("tilt_enabled").FixValue(ctx, [tilt])
    if adm is not None:
        c.GetInputPort("admittance_omega").FixValue(ctx, adm)
    return ctx


def _run(c, ctx, t):
    sim = Simulator(c, ctx)
    sim.Initialize()
    sim.AdvanceTo(t)
    return ctx.get_discrete_state(0).get_value().copy()


def test_unconnected_landing_inputs_behave_as_the_bare_core():
    """Unconnected tilt_enabled / admittance_omega = tilt on, no admittance: the system's state
    is bit-identical to stepping a CostpCore directly; tilt_enabled = 1 with an admittance
    velocity changes nothing either (the admittance acts only while the tilt task is off)."""
    c1 = CostpController(paper_controller())
    x_unconnected = _run(c1, _fixed(c1), 0.3)
    c2 = CostpController(paper_controller())
    x_tilt_on = _run(c2, _fixed(c2, tilt=1.0, adm=np.array([0.1, 0.2, 0.3])), 0.3)
    core = CostpCore(paper_controller())
    x = core.new_state()
    core.initialize(x, START_Q)
    for _ in range(300):  # updates at t = 0, 1 ms, ..., 0.299 s
        core.step(x, REF[:3], 1.0)
    np.testing.assert_array_equal(x_unconnected, x)
    np.testing.assert_array_equal(x_tilt_on, x)


def _abs_and_rel(q):
    kin = DualArmKinematics()
    kin.evaluate(q)
    p, R = kin.p.copy(), kin.R.copy()
    return 0.5 * (p[0] + p[1]), R[1].T @ (p[0] - p[1]), R[1].T @ R[0], R[0]


def _rot_vec(R):
    ang = np.arccos(np.clip(0.5 * (np.trace(R) - 1), -1, 1))
    w = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return w * (ang / np.sin(ang)) if ang > 1e-12 else w


def test_admittance_rotates_in_the_nullspace_of_relative_pose_and_absolute_position():
    """tilt_enabled = 0: after the 20 ms handover from the normal stack (its joint-limit centring
    still moves during the blend) the stack is [relative pose, absolute position] and nothing else
    moves the joints; then admittance_omega ω about world y turns both hands about y at |ω|
    (independent forward kinematics) while the relative pose and the absolute position stay."""
    omega = np.array([0.0, 0.1, 0.0])
    pa_start = _abs_and_rel(START_Q)[0]
    for with_admittance in (False, True):
        c = CostpController(paper_controller())
        ctx = _fixed(c, tilt=0.0, adm=np.zeros(3))
        c.GetInputPort("reference").FixValue(ctx, np.r_[pa_start, np.zeros(3)])
        sim = Simulator(c, ctx)
        sim.Initialize()
        sim.AdvanceTo(0.1)
        q1 = c.GetOutputPort("joint_positions").Eval(ctx).copy()
        pa0, prel0, Rrel0, Rl0 = _abs_and_rel(q1)
        if with_admittance:
            c.GetInputPort("admittance_omega").FixValue(ctx, omega)
        sim.AdvanceTo(0.6)
        pa, prel, Rrel, Rl = _abs_and_rel(c.GetOutputPort("joint_positions").Eval(ctx))
        np.testing.assert_allclose(pa, pa0, atol=5e-4)
        np.testing.assert_allclose(prel, prel0, atol=5e-4)
        np.testing.assert_allclose(Rrel, Rrel0, atol=2e-3)
        w = _rot_vec(Rl @ Rl0.T)
        if not with_admittance:
            assert np.linalg.norm(w) < 1e-4  # no tilt task, no centring: (almost) no self-motion
        else:
            np.testing.assert_allclose(w, omega * 0.5, atol=1e-3)  # |ω| t = 0.05 rad about y


def test_station_wires_slac_only_for_landing_scenes():
    from pmaf_drake.scenario import load_scenario
    from pmaf_drake.station import add_loggers, build_station

    st = build_station(load_scenario(name="dual_arm_landing"), prebuild_callback=add_loggers)
    assert "slac" in st.systems and "wrench_estimator" in st.systems
    for name in ("slac_mode", "combined_wrench", "slac_state", "plant_state"):
        assert name in st.loggers
    ctx = st.diagram.CreateDefaultContext()
    ctrl, slac = st.systems["controller"], st.systems["slac"]
    # the controller's reference is SLAC's, held at the planner period (IDLE: the planner's passed through)
    hold = st.diagram.GetSubsystemByName("slac_reference_hold")
    slac.GetOutputPort("reference")  # exists
    # before and at the first sample the hold gives the start point, never zeros
    from pydrake.systems.analysis import Simulator as _Sim

    sim = _Sim(st.diagram)
    sim.Initialize()
    ctx = sim.get_mutable_context()
    from pmaf_drake.scenario import start_absolute_position

    p_hold = hold.get_output_port().Eval(hold.GetMyContextFromRoot(ctx))
    np.testing.assert_allclose(p_hold[:3], start_absolute_position(load_scenario(name="dual_arm_landing")),
                               atol=1e-6)
    np.testing.assert_array_equal(
        ctrl.GetInputPort("reference").Eval(ctrl.GetMyContextFromRoot(ctx)),
        hold.get_output_port().Eval(hold.GetMyContextFromRoot(ctx)))
    assert ctrl.GetInputPort("tilt_enabled").HasValue(ctrl.GetMyContextFromRoot(ctx))
    assert ctrl.GetInputPort("tilt_enabled").Eval(ctrl.GetMyContextFromRoot(ctx))[0] == 1.0
    st0 = build_station(load_scenario(name="dual_arm_static_1"))
    assert "slac" not in st0.systems
    c0 = st0.systems["controller"]
    assert not c0.GetInputPort("tilt_enabled").HasValue(c0.GetMyContextFromRoot(st0.diagram.CreateDefaultContext()))


def _landing_metrics(name, text=None):
    from pmaf_drake.runner import run
    from pmaf_drake.scenario import load_scenario

    return run(load_scenario(name=name, text=text), mode="full").metrics


def _check_landed(m):
    lm = m["landing"]
    assert m["landed"], lm
    assert lm["final_mode"] == "DONE" and lm["released"] and lm["settled"]
    assert lm["final_tilt_error_deg"] < 1.0  # tray vs surface at the release
    assert lm["cup_upright"] and lm["cup_on_tray"] and m["cup_on_tray"]
    assert lm["peak_force_n"] < 60.0
    assert m["paper_success"], m["failure_reason"]


def test_flat_landing_through_the_runner():
    """The whole chain in the default suite: carry, contact, align, settle, release, retreat."""
    _check_landed(_landing_metrics("dual_arm_landing"))


@pytest.mark.slow
@pytest.mark.parametrize("tilt_deg", [5.0, 10.0, 15.0])
def test_landing_on_a_surface_of_unknown_tilt(tilt_deg):
    _check_landed(_landing_metrics("dual_arm_landing_tilted",
                                   f"{{landing: {{surface_rpy_deg: [0.0, {tilt_deg}, 0.0]}}}}"))


@pytest.mark.slow
def test_carry_through_static_1_then_land():
    """With the paper's settings the tray is carried through static 1 (its body touching, as the
    paper's planner guards only the control sphere) and lands; with the shipped defaults the guard
    finds no contact-free passage and the robot stops clear, saying so, instead of landing."""
    from pmaf_drake.scenario import overlay_text

    m = _landing_metrics("dual_arm_static_1_landing", overlay_text("paper"))
    _check_landed(m)
    assert m["reached_goal"] and m["control_point_clearance_m"] >= 0.0
    ours = _landing_metrics("dual_arm_static_1_landing")
    assert ours["collision"] is False and not ours["landed"]
    assert ours["failure_reason"].startswith("the tray was not landed: no contact-free passage"), ours["failures"]


def test_direct_reference_tracks_without_interpolation_and_holds_the_orientation():
    """direct_reference = 1, tilt task on (SLAC's approach): a reference step of 1 cm is reached at
    the 5 cm/s rate limit (0.2 s), far sooner than through the queue and speed ramp of Eqs. 54-55
    (0.05 m/s² ramp); the hands' orientation is held (independent forward kinematics): the
    handover's 20 ms blend from the normal stack (whose joint-limit centring still moves) turns the
    hands a little, the hold (5 1/s) brings them back."""
    pa0, prel0, _, Rl0 = _abs_and_rel(START_Q)
    target = pa0 + np.array([0.01, 0.0, -0.005])
    results = {}
    for direct in (False, True):
        c = CostpController(paper_controller())
        ctx = _fixed(c, tilt=1.0)
        c.GetInputPort("reference").FixValue(ctx, np.r_[target, np.zeros(3)])
        if direct:
            c.GetInputPort("direct_reference").FixValue(ctx, [1.0])
        sim = Simulator(c, ctx)
        sim.Initialize()
        sim.AdvanceTo(0.3)
        results[direct] = _abs_and_rel(c.GetOutputPort("joint_positions").Eval(ctx))
        if direct:
            sim.AdvanceTo(1.5)
            results["late"] = _abs_and_rel(c.GetOutputPort("joint_positions").Eval(ctx))
    pa, prel, _, Rl = results[True]
    np.testing.assert_allclose(pa, target, atol=3e-4)
    np.testing.assert_allclose(prel, prel0, atol=5e-4)
    assert np.degrees(np.linalg.norm(_rot_vec(Rl @ Rl0.T))) < 1.0
    pa, prel, _, Rl = results["late"]
    np.testing.assert_allclose(pa, target, atol=3e-4)
    np.testing.assert_allclose(prel, prel0, atol=5e-4)
    assert np.degrees(np.linalg.norm(_rot_vec(Rl @ Rl0.T))) < 0.05
    # through the interpolation the absolute point is still far from the target after 0.3 s
    assert np.linalg.norm(results[False][0] - target) > 3e-3
