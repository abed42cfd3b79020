"""Which route can the scenario's own controller carry the tray along with nothing touching? A search.

:mod:`pmaf_drake.tools.whole_body` asks whether *some* postures of the arms hold the tray along a
route with everything clear (inverse kinematics at every point). The controller does not choose
those postures: CoSTP resolves the arms' redundancy its own way (the joint-limit centring in the
self-motion, the set-based tasks), so a carry the inverse kinematics finds can still make the
controller's arms touch (static 1: its whole-body carry, followed by the controller, puts the left
wrist 7 cm into a sphere). This module searches the route with the controller itself:

* the tray's centre moves over a grid of cells (``cell`` apart in x and z, ``y_values`` across);
* an edge from one cell to a neighbour (the six faces) is the scenario's controller
  (:class:`~pmaf_drake.control.costp.CostpCore`, the kinematic loop: the commanded joints are the
  robot, as in the authors' CoppeliaSim runs) given the neighbour's centre as its reference until
  the tray is within ``tolerance`` of it (at most ``edge_timeout`` s), the whole robot, tray and cup
  at least ``margin`` from every obstacle at each 50 ms and at the end (Drake's collision shapes,
  :class:`~pmaf_drake.tools.whole_body.CarryModel`), and the cell's centre at least
  ``control_sphere`` from every obstacle's surface (the paper's control sphere, 5 cm);
* a node is a cell with the controller's whole state on arrival there (its joints, filters and task
  activations; 26 kB, so 20000 nodes take about 0.5 GB), so the search follows the postures the
  controller really takes; a cell keeps at most ``per_cell`` nodes whose joints differ by 0.3 rad or
  more;
* best first, the node nearest the goal expanded first, until the goal's cell is reached or
  ``max_edges`` edges were tried.

The route found (the start, the cells' centres, the goal) is deterministic: :func:`replay` drives
the controller along it the same way and measures the clearance at every 10 ms. In the full loop the
planner follows it as ``planner.route`` with ``route_mode: waypoints`` (``--save-route``): each way
point is the plan until the measured tray is within ``route_tolerance`` of it, which is the motion
searched here (CFP's pursuit of the route cuts its cell steps, and the arms then end in other
postures). The route belongs to the controller settings it was searched with. Like any search on a
grid it is not complete: "not found" means not on this grid within ``max_edges``.

Command line::

    python -m pmaf_drake.tools.controller_route --scenario_name dual_arm_static_1 [--margin 0.01]
        [--save-route FILE] [--save FILE]
"""
from __future__ import annotations

import heapq
import sys
import time
from dataclasses import dataclass
from typing import Callable, Optional, Sequence

import numpy as np

__all__ = ["RouteSearchResult", "search_route", "replay", "route_overlay", "main"]

JOINT_DISTINCT = 0.3
"""rad: two nodes of one cell whose joints differ by less than this (in every joint) count as one."""


@dataclass
class RouteSearchResult:
    points: Optional[np.ndarray]   # (N, 3) start, cell centres, goal; None if not found
    found: bool
    edges: int                     # edges tried
    cells: int                     # cells reached
    nodes: int
    closest: float                 # m, the reached cell centre nearest the goal
    elapsed_s: float


def _grid(lo: float, hi: float, step: float) -> np.ndarray:
    return np.round(np.arange(lo, hi + 0.5 * step, step), 6)


class _Stepper:
    """The controller and the clearance model of one scenario (built once)."""

    def __init__(self, scenario, margin: float, tolerance: float, edge_timeout: float,
                 joint_band: float = 0.0):
        from pmaf_drake.control.costp import CostpCore
        from pmaf_drake.tools.whole_body import build_carry_model

        if scenario.controller.clearance_guard:
            raise ValueError("controller.clearance_guard: the route search runs the controller without the guard "
                             "(it searches where the controller alone keeps clear); turn it off for the search")
        from pmaf_drake.planning.planner import make_consts

        self.model = build_carry_model(scenario, None)
        # as the controller system builds it (the planner's v_max caps the reference's segment speed)
        self.core = CostpCore(scenario.controller, v_max=scenario.planner.v_max)
        obstacles = list(scenario.obstacles or [])
        self.C = np.array([o.center for o in obstacles], float).reshape(-1, 3)
        self.R = np.array([o.radii for o in obstacles], float).reshape(-1, 3)
        self.valid = np.ones(len(obstacles), bool)
        from pmaf_drake.scene import planner_body_boxes

        self.boxes = make_consts(scenario.planner, scenario.goal.position, len(obstacles),
                                 body_boxes=planner_body_boxes(scenario.planner, scenario.robot)).fp.body_boxes
        self.S = self.core.layout
        self.margin, self.tolerance = margin, tolerance
        self.joint_offset_max = 1.0 - joint_band     # |q - q_mid| / half range allowed
        period = scenario.controller.planner_period              # the planner's outputs change this often
        self.periods = max(1, int(round(edge_timeout / period)))
        self.every = max(1, int(round(period / self.core.T)))    # control steps per planner period

    def initial(self) -> np.ndarray:
        x = self.core.new_state()
        self.core.initialize(x, self.model.q_start)
        return x

    def d_min(self, x) -> float:
        """The planner's d_min output for the tray where it is (the funnel's radius depends on it)."""
        from pmaf_drake.planning.planner import distance_to_obstacles

        return distance_to_obstacles(self.core.absolute_position(x[self.S.q]), self.C, self.R, self.valid, self.boxes)

    def clearance(self, x) -> float:
        return self.model.closest(x[self.S.q])[0]

    def drive(self, x, target, check_every: int = 5, on_check: Optional[Callable] = None):
        """The controller from state ``x`` (copied) with ``target`` as its reference until the tray is
        within the tolerance of it; (state, least clearance) or (None, why) when it touches, the
        clearance falls below the margin, or the time runs out."""
        x = x.copy()
        core, S = self.core, self.S
        bx, by, bz = (float(v) for v in target)
        b = np.array((bx, by, bz))
        worst = np.inf
        for k in range(self.periods):
            # one planner period: the reference and d_min held, as the planner's outputs are
            d_min = self.d_min(x)
            for _ in range(self.every):
                core.step_xyz(x, bx, by, bz, d_min)
            arrived = np.linalg.norm(core.absolute_position(x[S.q]) - b) < self.tolerance
            if arrived or (k + 1) % check_every == 0:
                d = self.clearance(x)
                if on_check is not None:
                    on_check(x, d)
                worst = min(worst, d)
                if d < self.margin:
                    return None, f"clearance {d * 100:.1f} cm"
                if self.joint_offset_max < 1.0 and np.max(np.abs(x[S.q] - core.q_mid) / core.half_range) > \
                        self.joint_offset_max:
                    return None, "a joint in the band"
            if arrived:
                return x, worst
        return None, "the tray did not arrive"


def _control_point_ok(p, centers, radii, control_sphere) -> bool:
    """The point at least ``control_sphere`` from every obstacle's surface (the planner's distance)."""
    from pmaf_drake.planning.planner import distance_to_obstacles

    return distance_to_obstacles(np.asarray(p, float), centers, radii, np.ones(len(centers), bool)) >= control_sphere


def search_route(scenario, cell: float = 0.025, y_values: Optional[Sequence[float]] = None,
                 x_range=(-0.8, 0.55), z_range=(0.3, 1.15), margin: float = 0.01, control_sphere: float = 0.05,
                 tolerance: float = 0.005, edge_timeout: float = 3.0, per_cell: int = 2, max_edges: int = 60000,
                 progress: Optional[Callable[[str], None]] = None, joint_band: float = 0.0) -> RouteSearchResult:
    """The search of the module's text on ``scenario`` (static obstacles only)."""
    from pmaf_drake.tools.feasibility import static_obstacles
    from pmaf_drake.scenario import start_absolute_position

    obstacles = static_obstacles(scenario, "the controller route search")
    for name, v in (("cell", cell), ("tolerance", tolerance), ("edge_timeout", edge_timeout)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be > 0, got {v}")
    if not (np.isfinite(margin) and margin >= 0):
        raise ValueError(f"margin must be >= 0, got {margin}")
    if not (np.isfinite(control_sphere) and control_sphere >= 0):
        raise ValueError(f"control_sphere must be >= 0, got {control_sphere}")
    if per_cell < 1 or max_edges < 1:
        raise ValueError(f"per_cell and max_edges must be >= 1, got {per_cell}, {max_edges}")
    t0 = time.perf_counter()
    C = np.array([o.center for o in obstacles], float).reshape(-1, 3)
    R = np.array([o.radii for o in obstacles], float).reshape(-1, 3)
    xs, zs = _grid(*x_range, cell), _grid(*z_range, cell)
    ys = np.round(np.asarray(_grid(-0.3, 0.3, 2 * cell) if y_values is None else y_values, float), 6)
    start = start_absolute_position(scenario)
    goal = np.asarray(scenario.goal.position, float)
    if not _control_point_ok(goal, C, R, control_sphere):
        raise ValueError(f"goal.position {goal.tolist()} is within control_sphere ({control_sphere} m) of an obstacle")

    def centre(c):
        return np.array((xs[c[0]], ys[c[1]], zs[c[2]]))

    def nearest(p):
        return (int(np.argmin(abs(xs - p[0]))), int(np.argmin(abs(ys - p[1]))), int(np.argmin(abs(zs - p[2]))))

    if not 0.0 <= joint_band < 1.0:
        raise ValueError(f"joint_band must be in [0, 1), got {joint_band}")
    st = _Stepper(scenario, margin, tolerance, edge_timeout, joint_band)
    c0, cg = nearest(start), nearest(goal)
    half = 0.5 * np.array((cell, float(np.max(np.diff(ys))) if len(ys) > 1 else cell, cell))   # half spacings
    for name, p, c in (("the start tray position", start, c0), ("goal.position", goal, cg)):
        if np.any(np.abs(centre(c) - p) > half + 1e-9):
            raise ValueError(f"{name} {np.round(p, 4).tolist()} lies outside the grid (x {list(x_range)}, y "
                             f"{[float(ys[0]), float(ys[-1])]}, z {list(z_range)}): widen it")
    x1, why = st.drive(st.initial(), centre(c0))
    if x1 is None:
        raise ValueError(f"the controller cannot bring the tray from the start to the grid's nearest cell "
                         f"{centre(c0).tolist()}: {why}")
    nodes = [(c0, x1, -1)]
    by_cell = {c0: [0]}
    frontier = [(float(np.linalg.norm(centre(c0) - goal)), 0)]
    ok_cell = {}
    edges, found, report = 0, -1, 2000
    shape = (len(xs), len(ys), len(zs))
    while frontier and edges < max_edges and found < 0:
        _, ni = heapq.heappop(frontier)
        c, x, _ = nodes[ni]
        q = x[st.S.q]
        for d in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)):
            if edges >= max_edges:
                break
            n = (c[0] + d[0], c[1] + d[1], c[2] + d[2])
            if not all(0 <= n[i] < shape[i] for i in range(3)):
                continue
            if n not in ok_cell:
                ok_cell[n] = _control_point_ok(centre(n), C, R, control_sphere)
            have = by_cell.get(n, [])
            if not ok_cell[n] or len(have) >= per_cell or any(
                    np.abs(nodes[h][1][st.S.q] - q).max() < JOINT_DISTINCT for h in have):
                continue
            xn, _ = st.drive(x, centre(n))
            edges += 1
            if xn is None or any(np.abs(nodes[h][1][st.S.q] - xn[st.S.q]).max() < 0.5 * JOINT_DISTINCT for h in have):
                continue
            nodes.append((n, xn, ni))
            by_cell.setdefault(n, []).append(len(nodes) - 1)
            heapq.heappush(frontier, (float(np.linalg.norm(centre(n) - goal)), len(nodes) - 1))
            if n == cg:
                # the last step, from the goal's cell to the goal itself, checked like the others
                if st.drive(xn, goal)[0] is not None:
                    found = len(nodes) - 1
                    break
            if progress is not None and edges >= report:
                report += 2000
                best = min(np.linalg.norm(centre(cc) - goal) for cc in by_cell)
                progress(f"{edges} edges, {len(by_cell)} cells, closest {best * 100:.1f} cm from the goal, "
                         f"{time.perf_counter() - t0:.0f} s")
    closest = float(min(np.linalg.norm(centre(cc) - goal) for cc in by_cell))
    points = None
    if found >= 0:
        path, k = [], found
        while k >= 0:
            path.append(centre(nodes[k][0]))
            k = nodes[k][2]
        points = np.vstack([start] + path[::-1] + [goal])
    return RouteSearchResult(points, found >= 0, edges, len(by_cell), len(nodes), closest,
                             time.perf_counter() - t0)


def replay(scenario, points, tolerance: float = 0.005, edge_timeout: float = 3.0) -> dict:
    """The controller driven along ``points`` as :func:`search_route` drives it (each point its
    reference until the tray is within ``tolerance``), the clearance measured every 10 ms. Returns
    arrived (every point reached), the final distance to the last point (m), the least clearance
    (m) with its pair, and the time taken (s)."""
    st = _Stepper(scenario, -np.inf, tolerance, edge_timeout)
    x = st.initial()
    worst = [np.inf, "", ""]
    periods = [0]

    def seen(xx, d):
        periods[0] += 1
        if d < worst[0]:
            worst[:] = list(st.model.closest(xx[st.S.q]))

    arrived = True
    for p in np.asarray(points, float).reshape(-1, 3)[1:]:
        xn, _ = st.drive(x, p, check_every=1, on_check=seen)
        if xn is None:
            arrived = False
            break
        x = xn
    p_end = st.core.absolute_position(x[st.S.q])
    return {"arrived": arrived, "final_error_m": float(np.linalg.norm(p_end - np.asarray(points, float)[-1])),
            "min_clearance_m": float(worst[0]), "closest": (worst[1], worst[2]),
            "time_s": st.core.cfg.planner_period * periods[0]}


def route_overlay(scenario_name: str, points, margin: float, tolerance: float = 0.005) -> str:
    """The route's way points (start and goal left out) as a scenario overlay setting ``planner.route``
    with ``route_mode: waypoints`` (followed as searched), for ``run_scenario.py --scenario_text``."""
    P = np.asarray(points, float).reshape(-1, 3)[1:-1]
    rows = ", ".join(f"[{x:.5f}, {y:.5f}, {z:.5f}]" for x, y, z in P)
    return (f"# the controller route of {scenario_name} ({len(P)} way points, the robot {margin} m clear in the\n"
            "# search; python -m pmaf_drake.tools.controller_route) as planner.route:\n"
            f"#   run_scenario.py --scenario_name {scenario_name} --scenario_text \"$(cat FILE)\"\n"
            f"{{planner: {{route_mode: waypoints, route_tolerance: {tolerance}, route: [{rows}]}}}}\n")


def main(argv: Optional[Sequence[str]] = None) -> int:
    import argparse
    import json
    from pathlib import Path

    from pmaf_drake.errors import ScenarioError
    from pmaf_drake.tools.feasibility import add_scenario_arguments, scenario_from_arguments

    ap = argparse.ArgumentParser(description="Search a route of the tray along which the scenario's own controller "
                                             "(kinematic loop) keeps the robot, tray and cup clear of every obstacle.")
    add_scenario_arguments(ap)
    ap.add_argument("--margin", type=float, default=0.01, help="clearance of the whole robot in m (default 0.01)")
    ap.add_argument("--control-sphere", type=float, default=0.05,
                    help="least distance of the tray's centre from the obstacles in m (default 0.05, the paper's)")
    ap.add_argument("--cell", type=float, default=0.025, help="grid spacing in x and z in m (default 0.025)")
    ap.add_argument("--y", default=None, help="the grid's y values as a YAML list (default -0.3 .. 0.3 every 2 cells)")
    ap.add_argument("--x-range", default="[-0.8, 0.55]", help="the grid's x range in m (default [-0.8, 0.55])")
    ap.add_argument("--z-range", default="[0.3, 1.15]", help="the grid's z range in m (default [0.3, 1.15])")
    ap.add_argument("--per-cell", type=int, default=2, help="postures kept per cell (default 2)")
    ap.add_argument("--max-edges", type=int, default=60000)
    ap.add_argument("--joint-band", type=float, default=0.0,
                    help="keep every joint this fraction of its half range inside its limits (default 0: the "
                         "limits themselves; the controller's joint-limit task activates at 0.05)")
    ap.add_argument("--tolerance", type=float, default=0.005, help="arrival tolerance at a cell in m (default 0.005)")
    ap.add_argument("--route", metavar="FILE", help="replay a route written by --save instead of searching")
    ap.add_argument("--save", metavar="FILE", help="write the route found (JSON: points)")
    ap.add_argument("--save-route", metavar="FILE",
                    help="write the route as a scenario overlay (planner.route, route_lookahead) for run_scenario.py")
    args = ap.parse_args(argv)
    try:
        scenario = scenario_from_arguments(args)
        ys = None
        from pydrake.common.yaml import yaml_load

        if args.y is not None:
            try:
                ys = [float(v) for v in yaml_load(data=args.y)]
            except (RuntimeError, TypeError, ValueError) as exc:
                raise ValueError(f"--y: expected a list of numbers, got {args.y!r}") from exc
        ranges = []
        for flag, text in (("--x-range", args.x_range), ("--z-range", args.z_range)):
            try:
                lo, hi = (float(v) for v in yaml_load(data=text))
            except (RuntimeError, TypeError, ValueError) as exc:
                raise ValueError(f"{flag}: expected [low, high], got {text!r}") from exc
            if not hi > lo:
                raise ValueError(f"{flag}: high must exceed low, got {text!r}")
            ranges.append((lo, hi))
        if args.route:
            try:
                points = np.asarray(json.loads(Path(args.route).read_text())["points"], float).reshape(-1, 3)
            except (OSError, ValueError, KeyError, TypeError) as exc:
                raise ValueError(f"--route {args.route}: {exc}") from exc
            found = True
        else:
            r = search_route(scenario, args.cell, ys, ranges[0], ranges[1], margin=args.margin,
                             control_sphere=args.control_sphere,
                             tolerance=args.tolerance, per_cell=args.per_cell, max_edges=args.max_edges,
                             progress=lambda s: print(s, flush=True), joint_band=args.joint_band)
            found, points = r.found, r.points
            if found:
                verdict = (f"a route of {len(points) - 1} steps, "
                           f"{np.linalg.norm(np.diff(points, axis=0), axis=1).sum():.2f} m")
            else:
                verdict = f"no route on this grid; the closest cell {r.closest * 100:.1f} cm from the goal"
            print(f"{scenario.name}: {verdict} ({r.edges} edges, {r.cells} cells, {r.elapsed_s:.0f} s)", flush=True)
    except (ScenarioError, ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not found:
        return 1
    rp = replay(scenario, points, args.tolerance)
    print(f"replayed: {'arrives' if rp['arrived'] else 'does not arrive'}, {rp['final_error_m'] * 1e3:.1f} mm from the "
          f"goal after {rp['time_s']:.1f} s; least clearance {rp['min_clearance_m'] * 100:+.2f} cm "
          f"({rp['closest'][0]} and {rp['closest'][1]})")
    if args.save:
        Path(args.save).write_text(json.dumps({"scenario": scenario.name, "margin": args.margin,
                                               "points": np.round(points, 5).tolist()}))
        print(f"wrote {args.save}")
    if args.save_route:
        Path(args.save_route).write_text(route_overlay(scenario.name, points, args.margin, args.tolerance))
        print(f"wrote {args.save_route}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
