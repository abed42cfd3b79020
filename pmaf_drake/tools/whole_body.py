"""Can the arms carry the tray along a route without anything touching an obstacle? A Drake check.

:mod:`pmaf_drake.tools.feasibility` finds routes for the carried load (the tray, the cup and the
hands) over a grid, with the reach map's best posture at each point. It ignores the arms' other links
and whether the arms can pass from one posture to the next. This module asks that of the whole robot,
with Drake's own kinematics and collision geometry (the model files the simulation uses):

* a continuous ``MultibodyPlant`` with both Pandas, the tray welded to the left hand at the start
  grasp and the cup welded on the tray (what the weld constraints and friction hold in the
  simulation), and the scene's obstacles as anchored spheres or ellipsoids;
* collisions among the robot, the tray, the cup and the table are filtered: only robot-obstacle pairs
  count;
* at each route point one inverse-kinematics problem (``InverseKinematics``, SNOPT): the right hand
  at the start grasp relative to the left (the relative pose), the tray's normal within ``tilt_deg``
  of vertical, the tray's centre at the point, every joint inside its limits, every robot-obstacle
  pair at least ``margin`` apart (``MinimumDistanceLowerBoundConstraint``), each joint within
  ``joint_step`` of the previous point's posture, and the least change of posture as the cost. The
  tray's turn about the vertical is held within ``yaw_deg`` of its start direction (``YAW_DEG``;
  None: free).

:func:`follow_route` continues the posture along the route from the start joints (or any posture) and
stops where no such posture exists; :func:`stop_reason` then says why: with the clearance constraint
dropped, either the inverse kinematics still fails (the joints' ranges: the binding joints are named)
or it succeeds with less than ``margin`` of clearance (the obstacles; the closest pair is named).
Like any local continuation it is a search, not a proof: a stop means that this posture cannot be
carried on along this route. :func:`random_postures` gives other postures at the start point to
try from.

Command line::

    python -m pmaf_drake.tools.whole_body --scenario_name dual_arm_static_1 --margin 0.01 [--restarts 20]
        [--explore 6000] [--save carry.json] [--follow]

It follows the carried-body route of :mod:`pmaf_drake.tools.feasibility` (``--body carried``;
``--route FILE``, that module's ``--route`` JSON, or ``--waypoints``), and with ``--explore`` grows
the tree of :func:`explore` as well.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

__all__ = ["CarryModel", "FollowResult", "ExploreResult", "build_carry_model", "densify", "follow_route",
           "stop_reason", "explore", "follow_with_controller", "random_postures", "main"]

TILT_DEG = 5.0
"""The controller's tilt bound (``controller.tilt_bound_deg`` default)."""

YAW_DEG = 3.0
"""How far the tray may turn about the vertical from its start direction. The controller's yaw task
(``controller.yaw_gain``) drives the turn back to zero; with the clearance guard the shipped scenes
turn by at most 1.1-3.3 deg (static 2 7.4, dyn 2 17.7, `metrics.json` ``max_yaw_deg``)."""

GRASP_TOLERANCE = (1e-4, 1e-3)
"""How exactly the right hand keeps its start pose in the left hand's frame: m per axis, rad."""


@dataclass
class CarryModel:
    """The diagram and the handles :func:`solve_posture` needs (built by :func:`build_carry_model`)."""
    diagram: object
    plant: object
    scene_graph: object
    left_ee: object
    right_ee: object
    tray_frame: object
    X_left_right: object          # RigidTransform: the right hand's pose in the left hand's frame
    q_start: np.ndarray           # (14,) the scenario's start joints, left then right
    joint_names: tuple
    tray_x0: np.ndarray           # (3,) the tray's long axis (left hand -> right hand) at the start
    yaw_deg: Optional[float] = None  # see solve_posture; set by build_carry_model
    tilt_deg: float = TILT_DEG
    context: object = field(default=None, repr=False)

    def __post_init__(self):
        self.context = self.diagram.CreateDefaultContext()

    @property
    def lower(self) -> np.ndarray:
        return self.plant.GetPositionLowerLimits()

    @property
    def upper(self) -> np.ndarray:
        return self.plant.GetPositionUpperLimits()

    def tray_position(self, q) -> np.ndarray:
        ctx = self.plant.GetMyMutableContextFromRoot(self.context)
        self.plant.SetPositions(ctx, np.asarray(q, float))
        return self.tray_frame.CalcPoseInWorld(ctx).translation().copy()

    def closest(self, q, cutoff: float = 0.5) -> tuple[float, str, str]:
        """(distance, robot geometry, obstacle) of the closest robot-obstacle pair within ``cutoff``
        (``(cutoff, "", "")`` if none)."""
        ctx = self.plant.GetMyMutableContextFromRoot(self.context)
        self.plant.SetPositions(ctx, np.asarray(q, float))
        query = self.scene_graph.get_query_output_port().Eval(self.scene_graph.GetMyContextFromRoot(self.context))
        inspector = query.inspector()
        best = (cutoff, "", "")
        for r in query.ComputeSignedDistancePairwiseClosestPoints(cutoff):
            if r.distance < best[0]:
                names = [self._name(inspector, g) for g in (r.id_A, r.id_B)]
                best = (float(r.distance), *sorted(names, key=lambda n: n.startswith("obstacle")))
        return best

    def _name(self, inspector, geometry_id) -> str:
        """``model/body`` of a robot geometry (as metrics.json names bodies), the obstacle's name else."""
        body = self.plant.GetBodyFromFrameId(inspector.GetFrameId(geometry_id))
        if body is None or body.index() == self.plant.world_body().index():
            return inspector.GetName(geometry_id)
        return f"{self.plant.GetModelInstanceName(body.model_instance())}/{body.name()}"


def _obstacle_shapes(scenario):
    from pydrake.geometry import Ellipsoid, Sphere

    from pmaf_drake.tools.feasibility import static_obstacles

    shapes = []
    for o in static_obstacles(scenario, "the whole-body check"):
        r = np.asarray(o.radii, float)
        shapes.append((np.asarray(o.center, float), Sphere(r[0]) if np.allclose(r, r[0]) else Ellipsoid(*r)))
    return shapes


def build_carry_model(scenario, yaw_deg: Optional[float] = YAW_DEG, tilt_deg: float = TILT_DEG) -> CarryModel:
    """The carrying robot and the static obstacles of ``scenario`` (see the module's text); every
    posture problem on it holds the tray's yaw within ``yaw_deg`` of the start (None: free) and its
    tilt within ``tilt_deg``."""
    if not 0.0 <= tilt_deg < 90.0:
        raise ValueError(f"tilt_deg must be in [0, 90), got {tilt_deg}")
    from pydrake.geometry import CollisionFilterDeclaration, GeometrySet, ProximityProperties
    from pydrake.math import RigidTransform
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from pmaf_drake import scene as S

    shapes = _obstacle_shapes(scenario)
    q_left = np.asarray(scenario.robot.q_left, float)
    q_right = np.asarray(scenario.robot.q_right, float)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    parser = S.configure_parser(Parser(plant))
    parser.AddModels(url=S.DIRECTIVES_URL)
    parser.AddModels(url=S.CUP_URLS["feet"])
    inst = plant.GetModelInstanceByName
    models = [inst(n) for n in ("left_panda", "right_panda", "tray", "cup", "table")]
    left, right = models[0], models[1]
    X_W_l, X_W_r = S.ee_poses_at(q_left, q_right)
    X_W_tray = S.tray_pose_between(X_W_l, X_W_r)
    left_ee, right_ee = plant.GetFrameByName(S.EE_FRAME, left), plant.GetFrameByName(S.EE_FRAME, right)
    tray = plant.GetBodyByName("tray", models[2])
    cup = plant.GetBodyByName("cup", models[3])
    plant.WeldFrames(left_ee, tray.body_frame(), X_W_l.inverse() @ X_W_tray)
    plant.WeldFrames(tray.body_frame(), cup.body_frame(), RigidTransform([0.0, 0.0, S.TRAY_THICKNESS / 2]))
    for i, (center, shape) in enumerate(shapes):
        plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(center), shape, f"obstacle_{i}",
                                        ProximityProperties())
    plant.Finalize()
    for arm, q in ((left, q_left), (right, q_right)):
        plant.SetDefaultPositions(arm, q)
    robot = GeometrySet()
    for m in models:
        for b in plant.GetBodyIndices(m):
            robot.Add(plant.GetBodyFrameIdOrThrow(b))
    # The model's filters (before Build) go into every context made from the diagram.
    scene_graph.collision_filter_manager().Apply(CollisionFilterDeclaration().ExcludeWithin(robot))
    diagram = builder.Build()
    names = tuple(f"{arm} joint {k}" for arm in ("left", "right") for k in range(1, 8))
    model = CarryModel(diagram, plant, scene_graph, left_ee, right_ee, tray.body_frame(), X_W_l.inverse() @ X_W_r,
                       np.concatenate([q_left, q_right]), names, X_W_tray.rotation().matrix()[:, 0].copy(), yaw_deg,
                       float(tilt_deg))
    return model


def solve_posture(model: CarryModel, point, q_guess, q_prev=None, joint_step: Optional[float] = 0.3,
                  margin: Optional[float] = 0.01, tilt_deg="model",
                  yaw_deg="model") -> tuple[bool, np.ndarray]:
    """One inverse-kinematics problem (module text): the tray's centre at ``point``, the posture
    nearest ``q_prev`` (``q_guess`` if None) within ``joint_step`` of it (None: unbounded), every
    robot-obstacle pair ``margin`` apart (None: no clearance constraint), and with ``yaw_deg`` the
    tray's long axis (the line between the hands) within ``yaw_deg`` of its start direction (as the
    controller's yaw task holds it; None: the turn about the vertical free; default: the model's
    ``yaw_deg``; ``tilt_deg`` likewise the model's by default). Returns (success, q)."""
    from pydrake.math import RotationMatrix
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.solvers import Solve

    diagram_ctx = model.diagram.CreateDefaultContext()
    ctx = model.plant.GetMyMutableContextFromRoot(diagram_ctx)
    ik = InverseKinematics(model.plant, ctx, with_joint_limits=True)
    q = ik.q()
    p_rel = model.X_left_right.translation()
    ik.AddPositionConstraint(model.right_ee, np.zeros(3), model.left_ee, p_rel - GRASP_TOLERANCE[0],
                             p_rel + GRASP_TOLERANCE[0])
    # An exact orientation (bound 0) is a degenerate maximum of trace(R) that SNOPT reports infeasible
    # at 1e-5 off; GRASP_TOLERANCE keeps the grasp within 0.06 deg and 0.1 mm.
    ik.AddOrientationConstraint(model.left_ee, model.X_left_right.rotation(), model.right_ee, RotationMatrix(),
                                GRASP_TOLERANCE[1])
    if isinstance(yaw_deg, str):
        yaw_deg = model.yaw_deg
    if isinstance(tilt_deg, str):
        tilt_deg = model.tilt_deg
    ik.AddAngleBetweenVectorsConstraint(model.plant.world_frame(), [0.0, 0.0, 1.0], model.tray_frame,
                                        [0.0, 0.0, 1.0], 0.0, np.radians(tilt_deg))
    if yaw_deg is not None:
        ik.AddAngleBetweenVectorsConstraint(model.plant.world_frame(), model.tray_x0, model.tray_frame,
                                            [1.0, 0.0, 0.0], 0.0, np.radians(yaw_deg))
    p = np.asarray(point, float)
    ik.AddPositionConstraint(model.tray_frame, np.zeros(3), model.plant.world_frame(), p, p)
    if margin is not None:
        ik.AddMinimumDistanceLowerBoundConstraint(margin, max(0.05, margin + 0.04))
    prog = ik.get_mutable_prog()
    ref = np.asarray(q_guess if q_prev is None else q_prev, float)
    prog.AddQuadraticErrorCost(np.eye(ref.size), ref, q)
    if joint_step is not None and q_prev is not None:
        prog.AddBoundingBoxConstraint(ref - joint_step, ref + joint_step, q)
    prog.SetInitialGuess(q, np.asarray(q_guess, float))
    result = Solve(prog)
    return bool(result.is_success()), result.GetSolution(q)


def _step(model: CarryModel, point, q, joint_step, margin):
    """The next posture, robust to the solver's local failures: with the clearance constraint, else
    without it and accepted if clear enough, else again with it from that posture."""
    ok, q1 = solve_posture(model, point, q, q, joint_step, margin)
    if ok:
        return True, q1
    ok, q2 = solve_posture(model, point, q, q, joint_step, None)
    if not ok:
        return False, q
    if model.closest(q2)[0] >= margin:
        return True, q2
    ok, q3 = solve_posture(model, point, q2, q, joint_step, margin)
    return ok, (q3 if ok else q)


def densify(points, spacing: float = 0.02) -> np.ndarray:
    """The polyline through ``points`` (N, 3) resampled so that consecutive points are at most
    ``spacing`` apart: points closer than ``spacing`` to the last one kept are dropped (the first and
    the last always kept), then every segment is split evenly."""
    P = np.asarray(points, float).reshape(-1, 3)
    if not np.all(np.isfinite(P)):
        raise ValueError("route points must be finite")
    if not spacing > 0:
        raise ValueError(f"spacing must be > 0, got {spacing}")
    keep = [P[0]]
    for p in P[1:-1]:
        if np.linalg.norm(p - keep[-1]) >= spacing:
            keep.append(p)
    if len(P) > 1:
        keep.append(P[-1])
    P = np.array(keep)
    out = [P[0]]
    for a, b in zip(P[:-1], P[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing - 1e-9)))
        out.extend(a + (b - a) * (k + 1) / n for k in range(n))
    return np.array(out)


@dataclass
class FollowResult:
    points: np.ndarray            # (N, 3) the route followed
    postures: np.ndarray          # (M, 14) postures at points[0..M-1]
    min_clearance: float          # smallest robot-obstacle distance over the postures
    reason: str = ""              # why it stopped ("" when it reached the end)

    @property
    def reached(self) -> int:
        """Index of the last point reached."""
        return len(self.postures) - 1

    @property
    def complete(self) -> bool:
        return len(self.postures) == len(self.points)


def stop_reason(model: CarryModel, point, q, joint_step: float = 0.3, margin: float = 0.01) -> str:
    """Why no posture continues ``q`` to ``point`` (see the module's text)."""
    lo, hi = model.lower, model.upper

    def at_limits(x, tol=1e-3):
        tight = [model.joint_names[i] for i in np.flatnonzero(np.minimum(x - lo, hi - x) < tol)]
        return f"{', '.join(tight)} at {'its limit' if len(tight) == 1 else 'their limits'}" if tight else ""

    ok, q_free = solve_posture(model, point, q, q, joint_step, None)
    if not ok:
        ok, q_free = solve_posture(model, point, q, None, None, None)
        if not ok:
            return ("no posture found there even touching (within the joints' ranges, from the last one as "
                    "the initial guess): out of the arms' reach, or in another of their postures; in the last "
                    "posture " + (at_limits(q, 0.01) or "every joint is 0.01 rad inside its range"))
        return ("the joints' ranges: no posture near the last one holds the tray there, even touching "
                f"(one does, {np.abs(q_free - q).max():.2f} rad away)")
    d, a, b = model.closest(q_free)
    if d >= margin:
        return (f"the solver: a posture {d * 100:.1f} cm clear exists without the clearance constraint, "
                "but was not found with it")
    tight = at_limits(q_free)
    return (f"clearance: without it the nearest posture leaves {d * 100:.1f} cm between {a} and {b}"
            + (f" ({tight})" if tight else ""))


def follow_route(model: CarryModel, points, q0=None, joint_step: float = 0.3, margin: float = 0.01,
                 explain: bool = True) -> FollowResult:
    """Continue the posture ``q0`` (default: the start joints; the tray must be at ``points[0]``)
    along ``points`` (already dense: see :func:`densify`); stops at the first point without a
    posture (module text)."""
    P = np.asarray(points, float).reshape(-1, 3)
    if not margin >= 0:
        raise ValueError(f"margin must be >= 0, got {margin}")
    q = np.asarray(model.q_start if q0 is None else q0, float)
    if np.linalg.norm(model.tray_position(q) - P[0]) > 1e-3:
        raise ValueError(f"the route starts at {np.round(P[0], 4).tolist()}, the tray at "
                         f"{np.round(model.tray_position(q), 4).tolist()}")
    postures = [q]
    reason = ""
    for p in P[1:]:
        ok, qn = _step(model, p, q, joint_step, margin)
        if not ok:
            reason = stop_reason(model, p, q, joint_step, margin) if explain else "no posture"
            break
        q = qn
        postures.append(q)
    Q = np.array(postures)
    return FollowResult(P, Q, min(model.closest(x)[0] for x in Q), reason)


@dataclass
class ExploreResult:
    points: np.ndarray            # (N, 3) tray positions of the tree's nodes
    postures: np.ndarray          # (N, 14) their postures
    parent: np.ndarray            # (N,) index of each node's parent (-1 for the root)
    goal_node: int                # the node at the goal, -1 if none was reached
    attempts: int                 # extensions tried

    @property
    def found(self) -> bool:
        return self.goal_node >= 0

    def closest_to(self, goal) -> tuple[int, float]:
        d = np.linalg.norm(self.points - np.asarray(goal, float), axis=1)
        return int(np.argmin(d)), float(d.min())

    def path(self, node: Optional[int] = None) -> tuple[np.ndarray, np.ndarray]:
        """(points, postures) from the root to ``node`` (default: the goal node)."""
        k = self.goal_node if node is None else node
        if k < 0:
            raise ValueError("no goal node: the tree did not reach the goal")
        idx = []
        while k >= 0:
            idx.append(k)
            k = int(self.parent[k])
        idx = idx[::-1]
        return self.points[idx], self.postures[idx]


def explore(model: CarryModel, goal, box, attempts: int = 2000, seed: int = 0, step: float = 0.02,
            goal_bias: float = 0.2, joint_step: float = 0.3, margin: float = 0.01,
            goal_tolerance: float = 0.02, q0=None, self_motion: float = 0.0) -> ExploreResult:
    """A tree of tray positions, each with a posture carried from its parent's (RRT in the tray's
    position, the posture continued by :func:`solve_posture` as in :func:`follow_route`): each
    attempt draws a target (the goal with probability ``goal_bias``, else uniform in ``box`` = (lo,
    hi)), steps ``step`` from the nearest node toward it and keeps the new node if a posture holds
    the tray there with ``margin`` of clearance; it stops at the first node within ``goal_tolerance``
    of the goal (default 2 cm: ``tray_at_goal``'s goal tolerance + 1 cm). It explores routes where
    :func:`follow_route` follows one; a node keeps the first posture that reached it, so an empty
    result is not a proof. ``self_motion``: the share of attempts that instead move the arms with
    the tray held where it is: a random node's posture, perturbed, solved again at the node's point
    (the posture nearest the perturbed one); one within ``joint_step`` of the node's and more than
    0.05 rad from it in some joint becomes a new node at the same point, so the tree can change the
    arms' posture family (of the nodes nearest a target one is then drawn at random, and a point
    counts as covered only by a node of a posture within ``joint_step``)."""
    if not 0.0 <= self_motion < 1.0:
        raise ValueError(f"self_motion must be in [0, 1), got {self_motion}")
    rng = np.random.default_rng(seed)
    lo, hi = (np.asarray(b, float) for b in box)
    goal = np.asarray(goal, float)
    q = np.asarray(model.q_start if q0 is None else q0, float)
    P, Q, parent = [model.tray_position(q)], [q], [-1]
    goal_node = -1
    for _ in range(attempts):
        if self_motion and rng.random() < self_motion:
            k = int(rng.integers(len(P)))
            guess = np.clip(Q[k] + rng.normal(0.0, 0.5 * joint_step, len(Q[k])), model.lower, model.upper)
            ok, qn = solve_posture(model, P[k], guess, guess, None, margin)    # the posture nearest the guess
            if ok and 0.05 < np.abs(qn - Q[k]).max() <= joint_step:
                P.append(np.array(P[k]))
                Q.append(qn)
                parent.append(k)
            continue
        target = goal if rng.random() < goal_bias else rng.uniform(lo, hi)
        A = np.asarray(P)
        dist = np.linalg.norm(A - target, axis=1)
        near = np.flatnonzero(dist <= dist.min() + 1e-9)
        k = int(near[0] if len(near) == 1 else rng.choice(near))
        d = target - A[k]
        n = np.linalg.norm(d)
        if n < 1e-9:
            continue
        new = target if n <= step else A[k] + d * (step / n)
        if target is not goal:
            close = np.linalg.norm(A - new, axis=1) < 0.25 * step
            if self_motion and close.any():             # covered by the same posture family
                close &= np.abs(np.asarray(Q) - Q[k]).max(axis=1) < joint_step
            if close.any():
                continue                                # already covered
        ok, qn = _step(model, new, Q[k], joint_step, margin)
        if not ok:
            continue
        P.append(new)
        Q.append(qn)
        parent.append(k)
        if np.linalg.norm(new - goal) <= goal_tolerance:
            goal_node = len(P) - 1
            break
    return ExploreResult(np.asarray(P), np.asarray(Q), np.asarray(parent), goal_node, _ + 1 if attempts else 0)


def follow_with_controller(model: CarryModel, scenario, points, speed: float = 0.1, settle_s: float = 3.0) -> dict:
    """The scenario's CoSTP controller in the kinematic loop (:mod:`pmaf_drake.sim.kinematic_loop`,
    the commanded joints are the robot; with the scenario's clearance guard when it is on) fed
    ``points`` as its reference at ``speed`` m/s, then
    ``settle_s`` at the last point; the executed postures measured with this model. Returns tracking
    error (mean / max, mm), the final distance to the last point (mm) and the closest robot-obstacle
    pair over the run (every 50 ms)."""
    from pmaf_drake.sim.kinematic_loop import run_along_path

    P = np.asarray(points, float).reshape(-1, 3)
    _, logs = run_along_path(scenario.controller, model.q_start, P, speed, settle_s, scenario)
    p, q = logs["absolute_position"][1], logs["commanded_joints"][1]
    e = np.linalg.norm(logs["tracking_error"][1], axis=1)
    near = [(*model.closest(x), i) for i, x in enumerate(q) if i % 5 == 0]
    d, a, b, i = min(near)
    return {"tracking_error_mm": {"mean": 1e3 * float(e.mean()), "max": 1e3 * float(e.max())},
            "final_error_mm": 1e3 * float(np.linalg.norm(p[-1] - P[-1])),
            "min_clearance_m": d, "closest": (a, b), "closest_at": p[i].tolist()}


def route_overlay(scenario_name: str, points, margin: float) -> str:
    """A carry's tray points (the first, the start, left out) as a scenario overlay setting
    ``planner.route``, for ``run_scenario.py --scenario_text "$(cat FILE)"``."""
    P = np.asarray(points, float).reshape(-1, 3)[1:]
    rows = ", ".join(f"[{x:.5f}, {y:.5f}, {z:.5f}]" for x, y, z in P)
    return (f"# the whole-body carry of {scenario_name} ({len(P)} way points, {margin} m clear with the carry's\n"
            "# postures) as planner.route; run it with the clearance guard:\n"
            f"#   run_scenario.py --scenario_name {scenario_name} --options whole_body_guard --scenario_text \"$(cat FILE)\"\n"
            f"{{planner: {{route: [{rows}]}}}}\n")


def random_postures(model: CarryModel, point, n: int, seed: int = 0, margin: float = 0.01) -> list:
    """Postures holding the tray at ``point`` from ``n`` uniform random initial guesses (the ones the
    solver found, duplicates within 0.05 rad dropped)."""
    rng = np.random.default_rng(seed)
    found = []
    for _ in range(n):
        ok, q = solve_posture(model, point, rng.uniform(model.lower, model.upper), None, None, margin)
        if ok and all(np.abs(q - f).max() > 0.05 for f in found):
            found.append(q)
    return found


def build_parser():
    """The command line of ``python -m pmaf_drake.tools.whole_body``."""
    import argparse

    from pmaf_drake.tools.feasibility import add_scenario_arguments

    ap = argparse.ArgumentParser(description="Can the arms carry the tray along the carried-body route of a static "
                                             "scene with nothing of the robot, tray or cup touching an obstacle?")
    add_scenario_arguments(ap)
    ap.add_argument("--margin", type=float, default=0.01, help="clearance required in m (default 0.01)")
    ap.add_argument("--route", help="the route (JSON with 'points', as feasibility --route writes); default: "
                                    "found by feasibility with --body carried at the same margin")
    ap.add_argument("--waypoints", help="the route as a YAML list of points between the start and the goal, "
                                        "e.g. '[[-0.6, 0, 0.385], [-0.35, 0, 0.385]]' (instead of --route)")
    ap.add_argument("--spacing", type=float, default=0.02, help="route resampling in m (default 0.02)")
    ap.add_argument("--yaw-deg", type=float, default=YAW_DEG,
                    help=f"how far the tray may turn about the vertical from its start (default {YAW_DEG}; "
                         "negative: free)")
    ap.add_argument("--tilt-deg", type=float, default=TILT_DEG,
                    help=f"how far the tray may tilt (default {TILT_DEG}, the controller's bound)")
    ap.add_argument("--joint-step", type=float, default=0.3, help="largest joint change between points, rad")
    ap.add_argument("--restarts", type=int, default=0, help="also follow from N random postures at the start")
    ap.add_argument("--explore", type=int, default=0, metavar="N",
                    help="also grow a tree of tray positions with carried postures from the start joints "
                         "(N extension attempts; explore())")
    ap.add_argument("--self-motion", type=float, default=0.0, metavar="P",
                    help="the share of the tree's attempts that move the arms with the tray held where it is "
                         "(another posture at a node's point; default 0)")
    ap.add_argument("--box", default="[[-1.0, -0.4, 0.15], [0.8, 0.4, 1.2]]",
                    help="the tree's sampling box [[x, y, z] low, [x, y, z] high] in m")
    ap.add_argument("--carry", metavar="FILE",
                    help="check a carry written by --save (its postures: the tray points held, the clearance) "
                         "instead of searching one; --follow and --save-route then use it")
    ap.add_argument("--save", help="write the carry found (tray points and postures, JSON) to this file")
    ap.add_argument("--save-route", metavar="FILE",
                    help="write the carry found's tray points as a scenario overlay (planner.route, YAML) for "
                         "run_scenario.py --scenario_text \"$(cat FILE)\"")
    ap.add_argument("--follow", action="store_true",
                    help="run the scenario's controller (kinematic loop, 0.1 m/s) along the carry found and "
                         "measure the robot's clearance")
    ap.add_argument("--seed", type=int, default=0)
    return ap


def main(argv: Optional[Sequence[str]] = None) -> int:
    import json

    from pmaf_drake.errors import ScenarioError
    from pmaf_drake.tools.feasibility import check_scenario, scenario_from_arguments, static_obstacles
    from pmaf_drake.scenario import start_absolute_position

    args = build_parser().parse_args(argv)
    try:
        scenario = scenario_from_arguments(args)
        static_obstacles(scenario, "the whole-body check")
        if not args.margin >= 0:
            raise ValueError(f"--margin must be >= 0, got {args.margin}")
        if not 0.0 <= args.self_motion < 1.0:
            raise ValueError(f"--self-motion must be in [0, 1), got {args.self_motion}")
        if sum(bool(a) for a in (args.route, args.waypoints, args.carry)) > 1:
            raise ValueError("--route, --waypoints and --carry: give one of them")
        pts = None
        if args.carry:
            if args.restarts or args.explore:
                raise ValueError("--carry checks a saved carry; --restarts and --explore search one: give either")
        elif args.waypoints:
            from pydrake.common.yaml import yaml_load

            try:
                way = np.asarray(yaml_load(data=args.waypoints), float).reshape(-1, 3)
            except (RuntimeError, TypeError, ValueError) as exc:
                raise ValueError(f"--waypoints: expected a list of [x, y, z] points, got {args.waypoints!r}") from exc
            pts = np.vstack([start_absolute_position(scenario), way, scenario.goal.position])
        elif args.route:
            pts = np.asarray(json.loads(open(args.route).read())["points"], float)
        else:
            res = check_scenario(scenario, "carried", 0.01, args.margin)
            if not res["connected"]:
                print(f"{scenario.name}: no contact-free route for the carried body at {args.margin} m")
                return 0
            pts = res["route"].points
        if pts is not None:
            pts = densify(np.vstack([start_absolute_position(scenario), pts[1:-1], scenario.goal.position]),
                          args.spacing)
        from pydrake.common.yaml import yaml_load

        try:
            box = np.asarray(yaml_load(data=args.box), float).reshape(2, 3)
        except (RuntimeError, TypeError, ValueError) as exc:
            raise ValueError(f"--box: expected [[x, y, z], [x, y, z]], got {args.box!r}") from exc
        if not np.all(box[1] > box[0]):
            raise ValueError(f"--box: the high corner must exceed the low one, got {box.tolist()}")
        model = build_carry_model(scenario, None if args.yaw_deg < 0 else args.yaw_deg, args.tilt_deg)
    except (ScenarioError, ValueError, FileNotFoundError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    def report(label, r):
        end = np.round(r.points[r.reached], 3).tolist()
        verdict = ("reaches the goal" if r.complete else
                   f"stops after {r.reached} of {len(r.points) - 1} steps at {end} "
                   f"(next {np.round(r.points[r.reached + 1], 3).tolist()}): {r.reason}")
        print(f"{label}: {verdict}; least clearance {r.min_clearance * 100:.1f} cm", flush=True)
        return r.complete

    carry = None
    if args.carry:
        try:
            saved = json.loads(Path(args.carry).read_text())
            P, Q = np.asarray(saved["points"], float).reshape(-1, 3), np.asarray(saved["postures"], float)
            if Q.shape != (len(P), len(model.q_start)):
                raise ValueError(f"{len(P)} points need {len(P)} postures of {len(model.q_start)} joints, "
                                 f"got shape {Q.shape}")
        except (OSError, ValueError, KeyError, TypeError) as exc:
            print(f"error: --carry {args.carry}: {exc}", file=sys.stderr)
            return 2
        held = max(float(np.linalg.norm(model.tray_position(q) - p)) for p, q in zip(P, Q))
        d, a, b = min(model.closest(q) for q in Q)
        print(f"{scenario.name}: the carry of {args.carry}: {len(P) - 1} steps, its postures hold the tray points within "
              f"{held * 1e3:.2f} mm, least clearance {d * 100:.2f} cm ({a} and {b}), "
              f"{np.linalg.norm(P[-1] - scenario.goal.position) * 100:.1f} cm from the goal")
        carry = (P, Q)
    yaw = "free" if model.yaw_deg is None else f"<= {model.yaw_deg:g} deg"
    if carry is None:
        print(f"{scenario.name}: route of {len(pts) - 1} steps of <= {args.spacing} m, clearance >= {args.margin} m, "
              f"tilt <= {model.tilt_deg:g} deg, yaw {yaw}, joint steps <= {args.joint_step} rad", flush=True)
        r = follow_route(model, pts, None, args.joint_step, args.margin)
        if report("from the start joints", r):
            carry = (r.points, r.postures)
    if args.restarts:
        starts = random_postures(model, pts[0], args.restarts, args.seed, args.margin)
        print(f"{len(starts)} other postures hold the tray at the start ({args.restarts} random guesses)")
        for k, q in enumerate(starts):
            r = follow_route(model, pts, q, args.joint_step, args.margin)
            if report(f"posture {k}", r) and carry is None:
                carry = (r.points, r.postures)
    if not args.carry:
        print("a contact-free carry along the route was found" if carry else "no contact-free carry along the route found")
    if args.explore:
        tol = scenario.goal.tolerance + 0.01
        t = explore(model, scenario.goal.position, box, args.explore, args.seed, args.spacing, joint_step=args.joint_step,
                    margin=args.margin, goal_tolerance=tol, self_motion=args.self_motion)
        k, d = t.closest_to(scenario.goal.position)
        print(f"tree from the start joints ({t.attempts} attempts, {len(t.points)} nodes, box {box.tolist()}): "
              + (f"reaches the goal (within {tol * 100:.0f} cm) after {len(t.path()[0]) - 1} steps" if t.found else
                 f"does not reach the goal; its closest node {np.round(t.points[k], 3).tolist()} is {d * 100:.1f} cm "
                 "from it"), flush=True)
        if t.found and carry is None:
            carry = t.path()
    if args.follow and carry is not None:
        f = follow_with_controller(model, scenario, np.vstack([carry[0], scenario.goal.position]))
        te = f["tracking_error_mm"]
        print(f"followed by the controller (kinematic loop): tracking error {te['mean']:.1f} mean / {te['max']:.1f} max "
              f"mm, {f['final_error_mm']:.1f} mm from the goal; least clearance {f['min_clearance_m'] * 100:+.1f} cm "
              f"({f['closest'][0]} and {f['closest'][1]} at {np.round(f['closest_at'], 3).tolist()})")
    if args.save and carry is not None:
        Path(args.save).write_text(json.dumps({"scenario": scenario.name, "margin": args.margin,
                                               "points": np.round(carry[0], 5).tolist(),
                                               "postures": np.round(carry[1], 6).tolist()}))
        print(f"wrote {args.save}")
    if args.save_route and carry is not None:
        Path(args.save_route).write_text(route_overlay(scenario.name, carry[0], args.margin))
        print(f"wrote {args.save_route}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
