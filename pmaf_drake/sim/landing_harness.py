"""A landing test harness: the dual-Panda scene, the wrench estimator, SLAC and a SMALL kinematic
dual-arm controller, without the planner and without the CoSTP controller.

It exists to test and measure SLAC on its own (the landing study of the paper, §X-C); the full
task wires SLAC into ``CostpController`` instead (see docs/landing.md). The harness
controller is a plain damped-least-squares resolved-rate controller of 12 stacked task rows on the
commanded joints (as the authors' kinematic controller integrates its own q):

  relative pose (6)        held at its start value (right hand seen from the left hand);
  absolute position (3)    ẋ = v_ref + k_p (p_ref − p_a) with SLAC's ``reference``;
  absolute rotation (3)    tilt task on: hold the start orientation (k_R log(R₀ Rᵀ));
                           tilt task off (SLAC in ALIGN): ω = SLAC's ``admittance_omega``.
"""
from dataclasses import dataclass, field
import numpy as np
from pydrake.geometry import AddCompliantHydroelasticProperties, AddContactMaterial, Box, ProximityProperties
from pydrake.math import RigidTransform
from pydrake.multibody.plant import CoulombFriction
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import VectorLogSink

from pmaf_drake.scene import surface_pose
from pmaf_drake.station import add_slac
from pmaf_drake.slac.config import LandingConfig

_LOG_PERIOD = 0.01


def _log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R (world axes when R = R_des R_actᵀ)."""
    c = np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)
    th = np.arccos(c)
    w = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-9:
        return w
    return w * (th / np.sin(th))


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class HarnessController(LeafSystem):
    """Inputs: ``left_state``, ``right_state`` (14), ``reference`` (6), ``admittance_omega`` (3),
    ``tilt_enabled`` (1). Outputs: ``left_desired_state``, ``right_desired_state`` (14).
    Discrete state: commanded joints (14), commanded joint velocity (14), start left-ee rotation
    (9), start relative position (3) and rotation (9), all set at initialization from the arms."""

    _Q, _QD = slice(0, 14), slice(14, 28)
    _RL0, _PLR0, _RLR0 = slice(28, 37), slice(37, 40), slice(40, 49)

    def __init__(self, plant, left_instance, right_instance, *, period=1e-3, k_p=2.0, k_rot=2.0,
                 k_rel=5.0, damping=0.01, ee_frame_name="panda_ee"):
        super().__init__()
        self._plant, self._ctx = plant, plant.CreateDefaultContext()
        self._inst = (left_instance, right_instance)
        self._frames = [plant.GetFrameByName(ee_frame_name, i) for i in self._inst]
        self._v_idx = [np.array(sorted(plant.get_joint(j).velocity_start() for j in plant.GetJointIndices(i)
                                       if plant.get_joint(j).num_velocities() == 1))
                       for i in self._inst]
        self._world = plant.world_frame()
        self._dt, self._kp, self._kr, self._krel, self._lam = period, k_p, k_rot, k_rel, damping
        self._xl = self.DeclareVectorInputPort("left_state", 14)
        self._xr = self.DeclareVectorInputPort("right_state", 14)
        self._ref = self.DeclareVectorInputPort("reference", 6)
        self._om = self.DeclareVectorInputPort("admittance_omega", 3)
        self._tilt = self.DeclareVectorInputPort("tilt_enabled", 1)
        self._s = self.DeclareDiscreteState(49)
        self.DeclareInitializationDiscreteUpdateEvent(self._init)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        st = {self.discrete_state_ticket(self._s)}
        for k, name in enumerate(("left_desired_state", "right_desired_state")):
            self.DeclareVectorOutputPort(name, 14, self._make_out(k), prerequisites_of_calc=st)

    def _make_out(self, k):
        def calc(context, out: BasicVector):
            x = context.get_discrete_state(self._s).value()
            out.SetFromVector(np.r_[x[7 * k:7 * k + 7], x[14 + 7 * k:14 + 7 * k + 7]])
        return calc

    def _kin(self, q):
        plant, ctx = self._plant, self._ctx
        plant.SetPositions(ctx, self._inst[0], q[:7])
        plant.SetPositions(ctx, self._inst[1], q[7:])
        out = []
        for k in range(2):
            X = self._frames[k].CalcPoseInWorld(ctx)
            J = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, self._frames[k], np.zeros(3),
                                                  self._world, self._world)[:, self._v_idx[k]]
            out.append((X.translation(), X.rotation().matrix(), J))
        return out

    def _init(self, context, discrete_state):
        q = np.r_[self._xl.Eval(context)[:7], self._xr.Eval(context)[:7]]
        (pl, Rl, _), (pr, Rr, _) = self._kin(q)
        x = np.zeros(49)
        x[self._Q] = q
        x[self._RL0] = Rl.ravel()
        x[self._PLR0] = Rl.T @ (pr - pl)
        x[self._RLR0] = (Rl.T @ Rr).ravel()
        discrete_state.set_value(self._s, x)
        return EventStatus.Succeeded()

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._s).value().copy()
        q = x[self._Q]
        (pl, Rl, Jl), (pr, Rr, Jr) = self._kin(q)
        p_LR0 = x[self._PLR0]
        R_LR0 = x[self._RLR0].reshape(3, 3)
        ref = self._ref.Eval(context)
        # relative pose: right hand at R_l p_LR0 from the left hand, with rotation R_l R_LR0
        r = Rl @ p_LR0
        e_rel = np.r_[_log_so3(Rl @ R_LR0 @ Rr.T), pl + r - pr]
        Z = np.zeros((3, 7))
        J_rel = np.vstack([np.hstack([-Jl[:3], Jr[:3]]),
                           np.hstack([-Jl[3:] + _skew(r) @ Jl[:3], Jr[3:]])])
        J_pos = 0.5 * np.hstack([Jl[3:], Jr[3:]])
        J_rot = 0.5 * np.hstack([Jl[:3], Jr[:3]])
        p_a = 0.5 * (pl + pr)
        if self._tilt.Eval(context)[0] > 0.5:
            w_des = self._kr * _log_so3(x[self._RL0].reshape(3, 3) @ Rl.T)
        else:
            w_des = self._om.Eval(context)
        J = np.vstack([J_rel, J_pos, J_rot])
        xd = np.r_[self._krel * e_rel, ref[3:] + self._kp * (ref[:3] - p_a), w_des]
        A = J @ J.T
        A[np.diag_indices(12)] += self._lam ** 2
        qd = J.T @ np.linalg.solve(A, xd)
        x[self._QD] = qd
        x[self._Q] = q + qd * self._dt
        discrete_state.set_value(self._s, x)
        return EventStatus.Succeeded()


def add_narrow_surface(plant, cfg: LandingConfig, size=(0.5, 0.28, 0.04), modulus=1e7):
    """A landing surface narrower (along world y, the hands' axis) than the tray, so that the
    fingers beside the tray's ends do not touch it first. Registered on the world body; top face
    centre and normal from ``cfg`` (the truth the controller does not see)."""
    X_WS = surface_pose(cfg)
    props = ProximityProperties()
    AddCompliantHydroelasticProperties(0.02, modulus, props)
    AddContactMaterial(dissipation=5.0, friction=CoulombFriction(0.5, 0.5), properties=props)
    X_SB = RigidTransform([0.0, 0.0, -size[2] / 2])
    box = Box(*size)
    plant.RegisterCollisionGeometry(plant.world_body(), X_WS @ X_SB, box, "landing_surface", props)
    plant.RegisterVisualGeometry(plant.world_body(), X_WS @ X_SB, box, "landing_surface",
                                 np.array([0.35, 0.6, 0.35, 1.0]))
    return X_WS


@dataclass
class LandingHarness:
    diagram: object
    plant: object
    scene: object
    estimator: object
    slac: object
    controller: object
    cfg: LandingConfig
    loggers: dict = field(default_factory=dict)


def build_landing_harness(cfg: LandingConfig, meshcat=None, q_left=None, q_right=None) -> LandingHarness:
    from pmaf_drake.robot import START_Q_LEFT, START_Q_RIGHT
    from pmaf_drake.scene import add_dual_panda_scene, add_plant
    from pmaf_drake.systems.gravity import GravityFeedforward

    cfg.validate("landing")
    builder = DiagramBuilder()
    plant, scene_graph = add_plant(builder)
    scene = add_dual_panda_scene(plant, START_Q_LEFT if q_left is None else q_left,
                                 START_Q_RIGHT if q_right is None else q_right, finalize=False)
    add_narrow_surface(plant, cfg)
    plant.Finalize()
    gravity = builder.AddNamedSystem("gravity_feedforward", GravityFeedforward(plant, scene))
    builder.Connect(plant.get_state_output_port(), gravity.GetInputPort("plant_state"))
    builder.Connect(gravity.GetOutputPort("left_actuation"), plant.get_actuation_input_port(scene.left))
    builder.Connect(gravity.GetOutputPort("right_actuation"), plant.get_actuation_input_port(scene.right))
    added = add_slac(builder, plant, scene, cfg, gravity=gravity)
    est, slac = added["estimator"], added["slac"]
    ctrl = builder.AddNamedSystem("harness_controller", HarnessController(plant, scene.left, scene.right))
    for name, arm in (("left", scene.left), ("right", scene.right)):
        builder.Connect(plant.get_state_output_port(arm), ctrl.GetInputPort(f"{name}_state"))
        builder.Connect(ctrl.GetOutputPort(f"{name}_desired_state"), plant.get_desired_state_input_port(arm))
    for port in ("reference", "admittance_omega", "tilt_enabled"):
        builder.Connect(slac.GetOutputPort(port), ctrl.GetInputPort(port))
    loggers = {}
    for name, port in added["log_ports"].items():
        sink = builder.AddNamedSystem(f"log_{name}", VectorLogSink(port.size(), _LOG_PERIOD))
        builder.Connect(port, sink.get_input_port())
        loggers[name] = sink
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    diagram = builder.Build()
    return LandingHarness(diagram, plant, scene, est, slac, ctrl, cfg, loggers)


def run_landing_harness(cfg: LandingConfig, duration: float = 25.0, meshcat=None):
    """Builds and runs the harness until DONE/FAILED (+0.5 s) or ``duration``. Returns
    ``(harness, logs, metrics)``."""
    import time

    from pmaf_drake.slac import landing as L
    from pmaf_drake.landing_metrics import landing_metrics
    from pmaf_drake.systems.slac import WeldRelease, advance_with_release

    h = build_landing_harness(cfg, meshcat)
    sim = Simulator(h.diagram)
    root = sim.get_mutable_context()
    release = WeldRelease(h.plant, h.slac, h.scene.welds)
    mode_port = h.slac.GetOutputPort("mode")
    slac_ctx = h.slac.GetMyContextFromRoot(root)
    t_end = {"t": None}

    def stop_when_done(rc):
        m = mode_port.Eval(slac_ctx)[0]
        if m >= L.Mode.DONE - 0.5:
            if t_end["t"] is None:
                t_end["t"] = rc.get_time()
            elif rc.get_time() - t_end["t"] > 0.5:
                return EventStatus.ReachedTermination(h.slac, "landing finished")
        return None

    sim.Initialize()
    t0 = time.perf_counter()
    advance_with_release(sim, duration, release, stop_when_done)
    wall = time.perf_counter() - t0
    logs = {}
    for name, sink in h.loggers.items():
        log = sink.FindLog(root)
        logs[name] = (log.sample_times().copy(), log.data().T.copy())
    metrics = landing_metrics(cfg, h.plant, h.scene, logs,
                              welds_active=[h.plant.GetConstraintActiveStatus(
                                  h.plant.GetMyContextFromRoot(root), c) for c in h.scene.welds])
    metrics["wall_time_s"] = wall
    metrics["sim_time_s"] = root.get_time()
    return h, logs, metrics
