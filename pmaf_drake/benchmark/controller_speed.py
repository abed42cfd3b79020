"""Speed of the CoSTP controller inside a running Drake simulation, and of Drake's own
differential-IK QP on the same two-arm task.

The diagram: the dual-Panda scene (SAP plant, 1 ms, PD-actuated arms, tray welded to both hands,
cup), gravity feed-forward, the 1 kHz ``CostpController`` and a 100 Hz straight-line reference from
the start absolute position to the goal (what the planner outputs when no obstacle is near).
Reported: the controller's update time (median, p99), the whole loop's real-time factor, and — in
the same run, on the same data every control step — the time of
``pydrake.multibody.inverse_kinematics.DoDifferentialInverseKinematics`` for the task "relative
pose held, absolute position tracked" (J = [J_xr; J_pa], V = [relative correction; absolute
velocity], joint position / velocity limits), and the ratio of the two.

Run:  .venv/bin/python -m pmaf_drake.benchmark.controller_speed [--duration 8] [--no-qp] [--json]
      [--backend auto|numpy|numba]   (ControllerConfig.backend: compiled step or numpy reference)
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from pmaf_drake.control.config import ControllerConfig
from pmaf_drake.robot import Q_MAX, Q_MIN, START_Q
from pmaf_drake.systems.controller import CostpController

GOAL = (0.5, 0.0, 0.7)


class StraightLineReference(LeafSystem):
    """100 Hz reference [p, v] moving from p0 to the goal at `speed` (a planner stand-in).

    Like the planner it is a periodic discrete system whose outputs are its state (state output
    ports), so evaluating them inside the controller's update costs a copy, not a computation
    (the controller's update time must not include the stand-in's work)."""

    def __init__(self, p0, goal, speed=0.2, period=0.01):
        super().__init__()
        self._p0 = np.asarray(p0, float)
        self._goal = np.asarray(goal, float)
        self._speed = speed
        self._period = period
        self._d = float(np.linalg.norm(self._goal - self._p0))
        ref = self.DeclareDiscreteState(self._value(0.0))
        dmin = self.DeclareDiscreteState(np.ones(1))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("reference", ref)
        self.DeclareStateOutputPort("d_min", dmin)

    def _value(self, t):
        k = np.floor(t / self._period + 1e-9) + 1.0
        s = min(1.0, k * self._period * self._speed / self._d) if self._d > 0 else 1.0
        v = np.zeros(3) if s >= 1.0 else (self._goal - self._p0) / self._d * self._speed
        return np.r_[self._p0 + s * (self._goal - self._p0), v]

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector(0).SetFromVector(self._value(context.get_time()))


class QpShadowController(CostpController):
    """The CoSTP controller that also solves Drake's differential-IK QP on the same task every step
    (result unused) and records its wall time in ``qp_times``."""

    def __init__(self, config, **kw):
        super().__init__(config, **kw)
        from pydrake.multibody.inverse_kinematics import (DifferentialInverseKinematicsParameters,
                                                           DoDifferentialInverseKinematics)

        self._do_diff_ik = DoDifferentialInverseKinematics
        p = DifferentialInverseKinematicsParameters(14, 14)
        p.set_time_step(self.period)
        p.set_joint_position_limits((np.tile(Q_MIN, 2), np.tile(Q_MAX, 2)))
        p.set_joint_velocity_limits((-np.full(14, 2.0), np.full(14, 2.0)))
        self._qp_params = p
        self.qp_times = []
        self.qp_status = []

    def _update(self, context, discrete_state):
        super()._update(context, discrete_state)
        L = self.core.last
        S = self.core.layout
        x = discrete_state.get_vector(self._state_index).get_value()
        t0 = time.perf_counter()
        J = np.asfortranarray(np.vstack([L["J_rel"], L["J_pa"]]))
        V = np.r_[self.core._k_rel * L["e_rel"], L["v_abs"]]
        res = self._do_diff_ik(x[S.q] - x[S.qd] * self.period, np.zeros(14), V, J, self._qp_params)
        self.qp_times.append(time.perf_counter() - t0)
        self.qp_status.append(str(res.status).split(".")[-1])


def build(duration_hint=None, qp=True, config: ControllerConfig | None = None):
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig

    from pmaf_drake.scene import add_dual_panda_scene
    from pmaf_drake.systems.gravity import GravityFeedforward

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.001,
                                                                discrete_contact_approximation="sap"), builder)
    scene = add_dual_panda_scene(plant, START_Q[:7], START_Q[7:])
    if not plant.is_finalized():
        plant.Finalize()
    gravity = builder.AddNamedSystem("gravity", GravityFeedforward(plant, scene))
    builder.Connect(plant.get_state_output_port(), gravity.GetInputPort("plant_state"))
    builder.Connect(gravity.GetOutputPort("left_actuation"), plant.get_actuation_input_port(scene.left))
    builder.Connect(gravity.GetOutputPort("right_actuation"), plant.get_actuation_input_port(scene.right))
    cfg = config or ControllerConfig()
    ctrl_cls = QpShadowController if qp else CostpController
    guard = {}
    if cfg.clearance_guard:
        from pmaf_drake.planning.config import PlannerConfig
        from pmaf_drake.scenario import RobotConfig
        from pmaf_drake.scene import guard_primitives

        guard = {"guard_primitives": guard_primitives(RobotConfig(), cfg, PlannerConfig().agent_radius),
                 "n_obstacles": 1}
    controller = builder.AddNamedSystem("controller", ctrl_cls(cfg, **guard))
    p0 = controller.core.absolute_position(START_Q)
    if guard:
        # one obstacle beside the path, inside the guard's activation distance of the tray and the
        # arms for most of the way: the guard computes its pairs every step, as in a scene
        from pydrake.systems.primitives import ConstantVectorSource

        from pmaf_drake.interfaces import pack_obstacles

        centre = 0.5 * (p0 + np.asarray(GOAL)) + np.array([0.0, 0.0, 0.35])
        obstacles = builder.AddNamedSystem("obstacles", ConstantVectorSource(
            pack_obstacles([centre], [[0.1, 0.1, 0.1]], [np.zeros(3)])))
        builder.Connect(obstacles.get_output_port(), controller.GetInputPort("obstacles"))
    ref = builder.AddNamedSystem("reference", StraightLineReference(p0, GOAL))
    builder.Connect(ref.GetOutputPort("reference"), controller.GetInputPort("reference"))
    builder.Connect(ref.GetOutputPort("d_min"), controller.GetInputPort("d_min"))
    builder.Connect(plant.get_state_output_port(scene.left), controller.GetInputPort("left_state"))
    builder.Connect(plant.get_state_output_port(scene.right), controller.GetInputPort("right_state"))
    builder.Connect(controller.GetOutputPort("left_desired_state"), plant.get_desired_state_input_port(scene.left))
    builder.Connect(controller.GetOutputPort("right_desired_state"),
                    plant.get_desired_state_input_port(scene.right))
    return builder.Build(), controller, plant, scene


def _stats(samples):
    a = np.asarray(samples, float) * 1e6
    return {"median_us": float(np.median(a)), "p99_us": float(np.percentile(a, 99)), "n": int(a.size)}


def run(duration: float = 8.0, qp: bool = True, backend: str = "auto") -> dict:
    from pydrake.systems.analysis import Simulator

    t_build = time.perf_counter()
    diagram, controller, plant, scene = build(qp=qp, config=ControllerConfig(backend=backend))
    build_s = time.perf_counter() - t_build
    sim = Simulator(diagram)
    sim.Initialize()
    t1 = time.perf_counter()
    sim.AdvanceTo(0.0005)  # the first update (loads / compiles the numba kernel on first use)
    first_update = time.perf_counter() - t1
    controller.step_times.clear()
    if qp:
        controller.qp_times.clear()
        controller.qp_status.clear()
    t0 = time.perf_counter()
    sim.AdvanceTo(duration)
    wall = time.perf_counter() - t0
    out = {"backend": controller.core.backend, "build_s": build_s, "first_update_s": first_update,
           "duration_s": duration, "wall_s": wall, "real_time_factor": duration / wall,
           "controller_step": _stats(controller.step_times)}
    if qp:
        # the QP runs inside the controller's update here: subtract it from the step time
        steps = np.asarray(controller.step_times)
        qps = np.asarray(controller.qp_times)
        out["drake_diff_ik_qp"] = _stats(qps)
        out["qp_status_counts"] = {str(s): int(n) for s, n in zip(*np.unique(controller.qp_status,
                                                                                return_counts=True))}
        out["ratio_qp_over_costp_median"] = float(np.median(qps) / np.median(steps))
        out["note"] = "real-time factor includes the shadow QP; rerun with --no-qp for the loop alone"
    ctx = sim.get_context()
    pc = plant.GetMyContextFromRoot(ctx)
    out["tracking_error_mm_final"] = float(1e3 * np.linalg.norm(
        controller.GetOutputPort("tracking_error").Eval(controller.GetMyContextFromRoot(ctx))))
    out["plant_q_final"] = np.r_[plant.GetPositions(pc, scene.left), plant.GetPositions(pc, scene.right)].tolist()
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=8.0, help="simulated seconds (default 8)")
    ap.add_argument("--no-qp", action="store_true", help="do not time Drake's differential-IK QP")
    ap.add_argument("--json", action="store_true", help="print the result as JSON only")
    ap.add_argument("--backend", default="auto", choices=("auto", "numpy", "numba"),
                    help="controller step implementation (ControllerConfig.backend)")
    args = ap.parse_args(argv)
    res = run(args.duration, qp=not args.no_qp, backend=args.backend)
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    cs = res["controller_step"]
    print(f"backend {res['backend']}; build {res['build_s']:.2f} s, first update {res['first_update_s']:.2f} s")
    print(f"controller step: median {cs['median_us']:.1f} us, p99 {cs['p99_us']:.1f} us (n={cs['n']})")
    print(f"real-time factor: {res['real_time_factor']:.2f} ({res['duration_s']:.1f} s simulated in "
          f"{res['wall_s']:.1f} s)")
    if "drake_diff_ik_qp" in res:
        q = res["drake_diff_ik_qp"]
        print(f"Drake DoDifferentialInverseKinematics QP: median {q['median_us']:.1f} us, "
              f"p99 {q['p99_us']:.1f} us; ratio QP / CoSTP (median) {res['ratio_qp_over_costp_median']:.2f}")
        print(f"  QP status counts: {res['qp_status_counts']}; {res['note']}")
    print(f"final tracking error (filtered goal - measured): {res['tracking_error_mm_final']:.2f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
