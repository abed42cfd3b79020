"""WrenchEstimator against the oracle (ContactResults) on a small plant: one Panda (models/panda)
holding a welded payload box that it presses onto a table, statically and while sliding."""
import numpy as np
import pytest
from pydrake.geometry import AddContactMaterial, Box, ProximityProperties, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlantConfig
from pydrake.multibody.tree import PdControllerGains, SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from pmaf_drake.errors import SensorError
from pmaf_drake.scene import configure_parser
from pmaf_drake.systems.wrench_estimator import WrenchEstimator

Q0 = np.array([0, -np.pi / 4, 0, -3 * np.pi / 4, 0, np.pi / 2, np.pi / 4])  # ee points down
PAYLOAD_HALF = 0.01
FOOT_RADIUS = 0.02


class _GravityFF(LeafSystem):
    def __init__(self, plant, arm):
        super().__init__()
        self._plant, self._arm, self._ctx = plant, arm, plant.CreateDefaultContext()
        self._in = self.DeclareVectorInputPort("state", 14)
        self.DeclareVectorOutputPort("tau", 7, self._calc)

    def _calc(self, context, out):
        self._plant.SetPositions(self._ctx, self._arm, self._in.Eval(context)[:7])
        out.SetFromVector(-self._plant.GetVelocitiesFromArray(
            self._arm, self._plant.CalcGravityGeneralizedForces(self._ctx)))


def _build(press_depth: float, slide_rate: float, duration: float, feedforward: bool = True):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=1e-3, discrete_contact_approximation="sap", contact_model="point"), builder)
    (arm,) = configure_parser(Parser(plant)).AddModels(url="package://pmaf_drake_models/panda/panda.sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("panda_link0", arm))
    ee = plant.GetFrameByName("panda_ee", arm)
    payload = plant.AddRigidBody("payload", plant.AddModelInstance("payload"),
                                 SpatialInertia.SolidBoxWithMass(0.3, 0.12, 0.12, 2 * PAYLOAD_HALF))
    plant.WeldFrames(ee, payload.body_frame(), RigidTransform([0, 0, PAYLOAD_HALF]))
    props = ProximityProperties()
    AddContactMaterial(dissipation=2.0, point_stiffness=2e4, friction=CoulombFriction(0.4, 0.4),
                       properties=props)
    # One well-defined contact point: a sphere foot whose bottom is the payload's bottom face.
    plant.RegisterCollisionGeometry(payload, RigidTransform([0, 0, PAYLOAD_HALF - FOOT_RADIUS]),
                                    Sphere(FOOT_RADIUS), "payload_foot", props)
    # The payload's bottom face at Q0 is at z = 0.46688 (ee points straight down); the table top
    # sits press_depth above it, so the joint PD presses the payload onto it.
    z_top = 0.4668820523 + press_depth
    plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform([0.42, 0, z_top - 0.05]),
                                    Box(0.4, 0.6, 0.1), "table", props)
    plant.Finalize()
    for a in plant.GetJointActuatorIndices(arm):
        plant.get_joint_actuator(a).set_controller_gains(PdControllerGains(p=600.0, d=50.0))
    # Desired: hold Q0, or turn joint 1 at slide_rate (the payload slides along a circle).
    qd = np.zeros(7)
    qd[0] = slide_rate
    t_end = max(duration, 1.0)
    times = [0.0, 0.5, t_end]
    q_path = np.column_stack([Q0, Q0, Q0 + qd * (t_end - 0.5)])
    v_path = np.column_stack([np.zeros(7), qd, qd])
    traj = PiecewisePolynomial.FirstOrderHold(times, np.vstack([q_path, v_path]))
    src = builder.AddSystem(TrajectorySource(traj))
    builder.Connect(src.get_output_port(), plant.get_desired_state_input_port(arm))
    if feedforward:
        ff = builder.AddSystem(_GravityFF(plant, arm))
        builder.Connect(plant.get_state_output_port(arm), ff.get_input_port())
        builder.Connect(ff.get_output_port(), plant.get_actuation_input_port(arm))
    est = builder.AddSystem(WrenchEstimator(plant, {"arm": arm}))
    builder.Connect(plant.get_state_output_port(arm), est.GetInputPort("arm_state"))
    builder.Connect(plant.get_net_actuation_output_port(arm), est.GetInputPort("arm_actuation"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(ctx), arm, Q0)
    if not feedforward:
        plant.get_actuation_input_port(arm).FixValue(plant.GetMyMutableContextFromRoot(ctx), np.zeros(7))
    return sim, diagram, plant, arm, est, payload, ee


def _oracle(plant, plant_ctx, payload, ee):
    """Wrench on the payload from ContactResults, [f, m] about the ee origin, world axes."""
    cr = plant.get_contact_results_output_port().Eval(plant_ctx)
    p_ee = ee.CalcPoseInWorld(plant_ctx).translation()
    f, m = np.zeros(3), np.zeros(3)
    for i in range(cr.num_point_pair_contacts()):
        info = cr.point_pair_contact_info(i)
        F = info.contact_force()  # on body B
        if info.bodyB_index() == payload.index():
            pass
        elif info.bodyA_index() == payload.index():
            F = -F
        else:
            continue
        f += F
        m += np.cross(info.contact_point() - p_ee, F)
    return np.r_[f, m]


def _record(sim, plant, est, payload, ee, t_end):
    """Per plant step (a Simulator monitor): time, oracle wrench(6), estimated wrench(6)."""
    rows = []

    def monitor(root):
        rows.append((root.get_time(), *_oracle(plant, plant.GetMyContextFromRoot(root), payload, ee),
                     *est.GetOutputPort("arm_wrench").Eval(est.GetMyContextFromRoot(root))))
        return EventStatus.Succeeded()

    sim.set_monitor(monitor)
    sim.AdvanceTo(t_end)
    sim.clear_monitor()
    return np.array(rows)


def _window_means(rows, t0, t1, width):
    edges = np.arange(t0, t1 + 1e-9, width)
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        sel = (rows[:, 0] > a) & (rows[:, 0] <= b)
        out.append(rows[sel, 1:].mean(axis=0))
    out = np.array(out)
    return out[:, :6], out[:, 6:]  # oracle, estimate


def test_static_press_matches_contact_results():
    sim, diagram, plant, arm, est, payload, ee = _build(press_depth=0.004, slide_rate=0.0, duration=2.0)
    rows = _record(sim, plant, est, payload, ee, 2.0)
    r, e = rows[-1, 1:7], rows[-1, 7:]
    assert r[2] > 5.0, f"the press is too weak to test anything: {r}"
    # Stated tolerance, settled, instantaneous: 0.1 N on forces, 0.01 N m on moments.
    np.testing.assert_allclose(e[:3], r[:3], atol=0.1)
    np.testing.assert_allclose(e[3:], r[3:], atol=0.01)
    # ee position output equals the plant's own kinematics
    root = sim.get_context()
    p = est.GetOutputPort("arm_ee_position").Eval(est.GetMyContextFromRoot(root))
    np.testing.assert_allclose(p, ee.CalcPoseInWorld(plant.GetMyContextFromRoot(root)).translation(),
                               atol=1e-12)


def test_sliding_press_matches_contact_results_within_stated_tolerance():
    sim, diagram, plant, arm, est, payload, ee = _build(press_depth=0.004, slide_rate=0.15, duration=2.5)
    rows = _record(sim, plant, est, payload, ee, 2.5)
    v = plant.GetVelocities(plant.GetMyContextFromRoot(sim.get_context()), arm)
    assert abs(v[0]) > 0.1, "not sliding"
    # While sliding, point contact chatters (the payload taps the table every few ms), so compare
    # 50 ms means: the estimate sees the force through the arm, the oracle per step.
    r, e = _window_means(rows, 1.0, 2.5, 0.05)
    assert np.linalg.norm(r[:, :2], axis=1).min() > 1.0, "no friction force: not sliding on the table"
    assert r[:, 2].min() > 5.0, "not pressing"
    err = np.abs(e - r)
    print("sliding: max |err| f", err[:, :3].max(0).round(3), "m", err[:, 3:].max(0).round(4),
          "normal", r[:, 2].mean().round(2))
    # Stated tolerance while sliding (quasi-static estimate + bias term, 50 ms means):
    # 1 N on forces, 0.1 N m on moments.
    assert err[:, :3].max() < 1.0
    assert err[:, 3:].max() < 0.1


def test_free_space_reads_zero_and_nan_is_reported():
    sim, diagram, plant, arm, est, payload, ee = _build(press_depth=-0.05, slide_rate=0.0, duration=1.0)
    rows = _record(sim, plant, est, payload, ee, 1.0)
    assert np.all(rows[-100:, 1:7] == 0.0)
    np.testing.assert_allclose(rows[-100:, 7:], 0.0, atol=0.05)
    # isolation: fixed inputs with a NaN
    ctx = est.CreateDefaultContext()
    est.GetInputPort("arm_state").FixValue(ctx, np.r_[Q0, np.zeros(7)])
    est.GetInputPort("arm_actuation").FixValue(ctx, np.full(7, np.nan))
    with pytest.raises(SensorError, match="NaN"):
        est.GetOutputPort("arm_wrench").Eval(ctx)


def test_isolated_estimator_inverts_a_known_wrench():
    """Fixed inputs: the actuation that balances gravity and a known ee wrench must read back as it."""
    sim, diagram, plant, arm, est, payload, ee = _build(press_depth=-0.05, slide_rate=0.0, duration=0.1)
    pctx = plant.CreateDefaultContext()
    q = Q0 + np.array([0.1, 0.2, -0.1, 0.3, 0.2, -0.2, 0.1])
    plant.SetPositions(pctx, arm, q)
    from pydrake.multibody.tree import JacobianWrtVariable
    J = plant.CalcJacobianSpatialVelocity(pctx, JacobianWrtVariable.kV, ee, np.zeros(3),
                                          plant.world_frame(), plant.world_frame())
    J = plant.GetVelocitiesFromArray(arm, J.T).T if J.shape[1] != 7 else J
    F = np.array([3.0, -2.0, 15.0, 0.4, -0.3, 0.2])  # [f, m] the environment applies at the ee
    tau_g = plant.GetVelocitiesFromArray(arm, plant.CalcGravityGeneralizedForces(pctx))
    tau_act = -tau_g - J.T @ np.r_[F[3:], F[:3]]
    ctx = est.CreateDefaultContext()
    est.GetInputPort("arm_state").FixValue(ctx, np.r_[q, np.zeros(7)])
    est.GetInputPort("arm_actuation").FixValue(ctx, tau_act)
    np.testing.assert_allclose(est.GetOutputPort("arm_wrench").Eval(ctx), F, atol=1e-3)  # λ = 1e-3 bias
