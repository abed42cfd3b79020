"""Slac LeafSystem in isolation (fixed inputs, forced updates) on the dual-Panda plant."""
import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from pmaf_drake.errors import SensorError
from pmaf_drake.panda_kinematics import LEFT_BASE, RIGHT_BASE, panda_kinematics
from pmaf_drake.robot import START_Q_LEFT, START_Q_RIGHT
from pmaf_drake.scene import add_dual_panda_scene, add_plant
from pmaf_drake.slac import landing as L
from pmaf_drake.slac.config import LandingConfig
from pmaf_drake.systems.slac import Slac


@pytest.fixture(scope="module")
def plant_and_scene():
    builder = DiagramBuilder()
    plant, _ = add_plant(builder)
    scene = add_dual_panda_scene(plant)
    return plant, scene


def _slac(plant_and_scene, **kw):
    plant, scene = plant_and_scene
    cfg = LandingConfig(**kw)
    slac = Slac(plant, cfg, scene.left, scene.right)
    ctx = slac.CreateDefaultContext()
    return slac, ctx, cfg


def _fix(slac, ctx, wrench, ql=START_Q_LEFT, qr=START_Q_RIGHT, vl=np.zeros(7), vr=np.zeros(7)):
    slac.GetInputPort("combined_wrench").FixValue(ctx, np.asarray(wrench, float))
    slac.GetInputPort("left_state").FixValue(ctx, np.r_[ql, vl])
    slac.GetInputPort("right_state").FixValue(ctx, np.r_[qr, vr])


def _step(slac, ctx, n=1):
    for _ in range(n):
        state = slac.AllocateDiscreteVariables()
        slac.CalcForcedDiscreteVariableUpdate(ctx, state)
        ctx.SetDiscreteState(state)
        ctx.SetTime(ctx.get_time() + 1e-3)


def _out(slac, ctx, name):
    return slac.GetOutputPort(name).Eval(ctx)


def test_absolute_kinematics_match_numpy_dh_model(plant_and_scene):
    slac, ctx, _ = _slac(plant_and_scene)
    rng = np.random.default_rng(3)
    ql = START_Q_LEFT + rng.normal(scale=0.1, size=7)
    qr = START_Q_RIGHT + rng.normal(scale=0.1, size=7)
    v = rng.normal(size=14)
    p, J, w = slac.absolute_kinematics(np.r_[ql, v[:7]], np.r_[qr, v[7:]])
    kl, kr = panda_kinematics(ql, LEFT_BASE), panda_kinematics(qr, RIGHT_BASE)
    np.testing.assert_allclose(p, 0.5 * (kl.p + kr.p), atol=1e-9)
    np.testing.assert_allclose(J, 0.5 * np.hstack([kl.J_w, kr.J_w]), atol=1e-9)
    np.testing.assert_allclose(w, J @ v, atol=1e-12)
    p0, _, _ = slac.absolute_kinematics(np.r_[START_Q_LEFT, np.zeros(7)], np.r_[START_Q_RIGHT, np.zeros(7)])
    np.testing.assert_allclose(p0, [-0.75697, 0.00630, 0.61847], atol=1e-4)  # docs/authors-code.md


def test_idle_passes_planner_reference_and_approach_moves_at_speed(plant_and_scene):
    slac, ctx, cfg = _slac(plant_and_scene)  # start_tolerance 3 cm: stays IDLE far away
    _fix(slac, ctx, np.zeros(6))
    slac.GetInputPort("planner_reference").FixValue(ctx, np.arange(6.0))
    _step(slac, ctx, 3)
    assert _out(slac, ctx, "mode")[0] == L.Mode.IDLE
    np.testing.assert_array_equal(_out(slac, ctx, "reference"), np.arange(6.0))
    assert _out(slac, ctx, "tilt_enabled")[0] == 1.0

    slac2, ctx2, cfg2 = _slac(plant_and_scene, start_tolerance_m=-1.0, tare_time_s=0.3)
    _fix(slac2, ctx2, [0, 0, -7.0, 0, 0, 0])  # payload weight: tared away at the start
    p0 = slac2.absolute_kinematics(np.r_[START_Q_LEFT, np.zeros(7)], np.r_[START_Q_RIGHT, np.zeros(7)])[0]
    _step(slac2, ctx2, 1)
    assert _out(slac2, ctx2, "mode")[0] == L.Mode.APPROACH
    _step(slac2, ctx2, 300)  # taring: holds still
    np.testing.assert_allclose(_out(slac2, ctx2, "reference"), np.r_[p0, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(_out(slac2, ctx2, "landing_state")[L.TARE], [0, 0, -7.0, 0, 0, 0])
    n = 100
    _step(slac2, ctx2, n)  # accelerating towards the approach point at approach_accel_mps2
    ref = _out(slac2, ctx2, "reference")
    goal = np.array(cfg2.approach_point())
    u = (goal - p0) / np.linalg.norm(goal - p0)
    a, dt = cfg2.approach_accel_mps2, 1e-3
    np.testing.assert_allclose(ref[3:], a * n * dt * u, atol=1e-12)
    np.testing.assert_allclose(ref[:3], p0 + a * dt * dt * n * (n + 1) / 2 * u, atol=1e-12)
    _step(slac2, ctx2, 1000)
    np.testing.assert_allclose(_out(slac2, ctx2, "reference")[3:], cfg2.approach_speed_mps * u, atol=1e-12)
    assert _out(slac2, ctx2, "contact")[0] == 0.0  # the tare removed the payload weight


def test_contact_hands_over_to_admittance(plant_and_scene):
    """At the landing location a wrench above threshold switches to ALIGN; a constant moment then
    integrates as s_n = (g m*/k)(1 - (1 - k dt)^n) (commanded-ω damping), mapped through J_rot⁺."""
    plant, scene = plant_and_scene
    slac, ctx, cfg = _slac(plant_and_scene, start_tolerance_m=-1.0, tare_time_s=0.0, detect_samples=1,
                           wrench_filter_hz=0.0)
    p0 = slac.absolute_kinematics(np.r_[START_Q_LEFT, np.zeros(7)], np.r_[START_Q_RIGHT, np.zeros(7)])[0]
    cfg.target_xy = [float(p0[0]), float(p0[1])]      # pretend the start is above the landing spot
    cfg.rough_height_m = float(p0[2]) - cfg.tray_offset_m
    _fix(slac, ctx, np.zeros(6))
    _step(slac, ctx, 1)  # IDLE -> APPROACH (tare = 0)
    m = np.array([0.0, 2.5, 0.0])  # 1.0 N m above the 1.5 N m dead zone
    _fix(slac, ctx, np.r_[0, 0, 15.0, m])
    _step(slac, ctx, 1)
    assert _out(slac, ctx, "mode")[0] == L.Mode.ALIGN
    assert _out(slac, ctx, "contact")[0] == 1.0 and _out(slac, ctx, "tilt_enabled")[0] == 0.0
    n = 200
    _step(slac, ctx, n)
    g, k, dt = cfg.moment_gain, cfg.k_omega, 1e-3
    s_expected = g * (m - [0, 1.5, 0]) / k * (1 - (1 - k * dt) ** n)
    np.testing.assert_allclose(_out(slac, ctx, "admittance_omega"), s_expected, rtol=1e-9)
    qd = _out(slac, ctx, "admittance_velocity")
    _, J, _ = slac.absolute_kinematics(np.r_[START_Q_LEFT, np.zeros(7)], np.r_[START_Q_RIGHT, np.zeros(7)])
    np.testing.assert_allclose(J @ qd, s_expected, atol=1e-4 * np.linalg.norm(s_expected) + 1e-9)
    # the force regulation lowers the reference while the press is below press_force_n
    ref = _out(slac, ctx, "reference")
    assert ref[5] < 0.0
    assert _out(slac, ctx, "release")[0] == 0.0 and _out(slac, ctx, "payload_scale")[0] == 1.0


def test_release_outputs_and_nan_inputs(plant_and_scene):
    slac, ctx, cfg = _slac(plant_and_scene)
    x = ctx.get_discrete_state(0).value().copy()
    x[L.MODE] = L.Mode.RELEASE
    ctx.SetDiscreteState(0, x)
    assert _out(slac, ctx, "release")[0] == 1.0 and _out(slac, ctx, "payload_scale")[0] == 0.0
    assert np.all(_out(slac, ctx, "admittance_velocity") == 0.0)
    _fix(slac, ctx, [0, 0, np.nan, 0, 0, 0])
    with pytest.raises(SensorError, match="combined_wrench"):
        _step(slac, ctx, 1)


def test_bad_config_is_a_scenario_error(plant_and_scene):
    from pmaf_drake.errors import ScenarioError
    with pytest.raises(ScenarioError, match="landing.k_omega"):
        _slac(plant_and_scene, k_omega=0.0)
