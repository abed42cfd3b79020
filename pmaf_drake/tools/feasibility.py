"""Is there a contact-free route for the carried tray at all? A check of a static scene.

The paper guards only the control point's 5 cm sphere (§III); issue #4 asks that nothing touch an
obstacle. This module answers the question that comes first: does the scene leave the carried load
(the tray and the cup, or the whole carried body with the hands) a route from the start to the goal
that is clear of every obstacle and that the arms can hold, as far as the reach map
(:mod:`pmaf_drake.planning.reach`) knows?

Model (an extension; plain numpy):

* The body translates with the absolute position p (the tray level, at its start yaw: what the
  controller's relative, tilt and yaw tasks hold). Shapes: axis-aligned boxes and vertical cylinders,
  as offsets from p (``pmaf_drake.scene.carried_body_shapes``).
* Obstacles are spheres (every static shipped scene); the distance from a sphere's centre to a box or
  a vertical cylinder is exact.
* p runs over a regular grid (step h, 1 cm by default). A grid point is **free** if the body placed
  there is clear of every sphere by ``margin`` (exact shapes); with ``optimistic`` the shapes are
  first shrunk by what a translation within the point's cell can move them (h/2 per box face,
  h/sqrt(2) of a cylinder's radius, h/2 of its ends), so that the free cells cover every clear
  position whatever the resolution. Its reach is the reach map's margin there.
* The route that needs the least of the arms is the widest path over free points (6-connected) from
  the start to the goal: it maximises the smallest reach margin along the way (the start and goal
  points' cells themselves not counted; the margins at the two positions are reported beside). Its value m* is the
  report: m* >= 0, the map holds the tray along some contact-free route with every joint inside its
  range; m* < 0, every contact-free route passes where the map finds no such posture (by -m*, in
  the map's units); no value, no contact-free route at all.

The tray's tilt and yaw are held fixed, and the reach map is that of a level tray at its start yaw
(the arms turn it a few degrees in practice, which can reach a little farther). A route found is
checked between its points at a finer spacing (:func:`route_clearance`).
"""
from __future__ import annotations

import heapq
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pmaf_drake.backend import njit

__all__ = ["Body", "Route", "sphere_distances", "grid_points", "free_cells", "widest_route", "posture_route", "route_clearance",
           "analyse", "check_scenario", "follow_route"]


@dataclass
class Body:
    """Shapes as offsets from the control point: boxes (B, 6) [lo(3), hi(3)] and vertical cylinders
    (C, 5) [cx, cy, radius, z_lo, z_hi]."""
    boxes: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    cylinders: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))

    def __post_init__(self):
        self.boxes = np.asarray(self.boxes, float).reshape(-1, 6)
        self.cylinders = np.asarray(self.cylinders, float).reshape(-1, 5)
        if not (np.all(np.isfinite(self.boxes)) and np.all(np.isfinite(self.cylinders))):
            raise ValueError("body shapes must be finite")
        if np.any(self.boxes[:, 3:] < self.boxes[:, :3]):
            raise ValueError(f"body boxes need hi >= lo, got {self.boxes.tolist()}")
        if np.any(self.cylinders[:, 2] < 0) or np.any(self.cylinders[:, 4] < self.cylinders[:, 3]):
            raise ValueError(f"body cylinders need radius >= 0 and z_hi >= z_lo, got {self.cylinders.tolist()}")

    def shrunk(self, h: float) -> "Body":
        """The shapes every translation of at most h/2 per axis still covers (empty ones dropped)."""
        b = self.boxes.copy()
        b[:, :3] += 0.5 * h
        b[:, 3:] -= 0.5 * h
        b = b[np.all(b[:, 3:] >= b[:, :3], axis=1)]
        c = self.cylinders.copy()
        c[:, 2] -= h / np.sqrt(2.0)
        c[:, 3] += 0.5 * h
        c[:, 4] -= 0.5 * h
        c = c[(c[:, 2] >= 0) & (c[:, 4] >= c[:, 3])]
        return Body(b, c)


def sphere_distances(points, body: Body, centers, radii) -> np.ndarray:
    """(N,) smallest clearance between the body placed at each point (N, 3) and the spheres (centers
    (O, 3), radii (O,)): the distance from a sphere's centre to the nearest shape minus its radius.
    Negative where they overlap (then at least that deep; not the penetration depth when a sphere's
    centre lies inside a shape)."""
    P = np.asarray(points, float).reshape(-1, 3)
    C = np.asarray(centers, float).reshape(-1, 3)
    r = np.asarray(radii, float).reshape(-1)
    out = np.full(len(P), np.inf)
    if len(C) == 0:
        return out
    rel = C[None, :, :] - P[:, None, :]                                    # (N, O, 3) centre - p
    for lo, hi in zip(body.boxes[:, :3], body.boxes[:, 3:]):
        d = np.maximum(np.maximum(lo - rel, rel - hi), 0.0)
        out = np.minimum(out, (np.sqrt(np.einsum("noi,noi->no", d, d)) - r).min(axis=1))
    for cx, cy, rc, z_lo, z_hi in body.cylinders:
        rho = np.hypot(rel[..., 0] - cx, rel[..., 1] - cy)
        dz = np.maximum(np.maximum(z_lo - rel[..., 2], rel[..., 2] - z_hi), 0.0)
        out = np.minimum(out, (np.hypot(np.maximum(rho - rc, 0.0), dz) - r).min(axis=1))
    return out


def _grid_axes(lo, hi, h):
    return [lo[i] + h * np.arange(int(np.floor((hi[i] - lo[i]) / h + 1e-9)) + 1) for i in range(3)]


def grid_points(axes) -> np.ndarray:
    """(nx, ny, nz, 3) the points of the grid with these axes."""
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1)


def free_cells(axes, body: Body, centers, radii, margin: float = 0.0, optimistic: bool = False,
               chunk: int = 20000, points=None) -> np.ndarray:
    """Boolean grid (nx, ny, nz): the grid points at which the body is clear of every sphere by
    ``margin``; ``optimistic``: the cells (side h = the axes' step) in which some position may be.
    ``points``: :func:`grid_points` of the axes, if already built."""
    h = float(axes[0][1] - axes[0][0]) if len(axes[0]) > 1 else 0.0
    small = body.shrunk(h) if optimistic else body
    G = grid_points(axes) if points is None else points
    P = G.reshape(-1, 3)
    ok = np.empty(len(P), bool)
    for s in range(0, len(P), chunk):
        ok[s:s + chunk] = sphere_distances(P[s:s + chunk], small, centers, radii) > margin
    return ok.reshape(G.shape[:3])


@dataclass
class Route:
    """The widest route: its bottleneck reach margin m* (None: no contact-free route) and cells."""
    bottleneck: float | None
    cells: np.ndarray            # (L, 3) grid indices from the start cell to the goal cell
    points: np.ndarray           # (L, 3) their centres


def _widest_loops(free, value, shape, s, g, best, parent):
    """Dijkstra's order on max-min: best[v] = the largest smallest value over paths s -> v."""
    n0, n1, n2 = shape[0], shape[1], shape[2]
    st0, st1 = n1 * n2, n2
    done = np.zeros(free.size, np.bool_)
    best[s] = value[s]
    heap = [(-best[s], s)]
    while len(heap) > 0:
        negb, u = heapq.heappop(heap)
        if done[u]:
            continue
        done[u] = True
        if u == g:
            return True
        i = u // st0
        j = (u - i * st0) // st1
        k = u - i * st0 - j * st1
        for d in range(6):
            a, b, c = i, j, k
            if d == 0:
                a += 1
            elif d == 1:
                a -= 1
            elif d == 2:
                b += 1
            elif d == 3:
                b -= 1
            elif d == 4:
                c += 1
            else:
                c -= 1
            if 0 <= a < n0 and 0 <= b < n1 and 0 <= c < n2:
                v = a * st0 + b * st1 + c
                if free[v] and not done[v]:
                    w = min(-negb, value[v])
                    if w > best[v]:
                        best[v] = w
                        parent[v] = u
                        heapq.heappush(heap, (-w, v))
    return False


_widest_kernel = njit(_widest_loops)


def widest_route(free: np.ndarray, value: np.ndarray, start, goal, axes) -> Route:
    """Over the 6-connected free points, the route from grid index ``start`` to ``goal`` that
    maximises its smallest ``value`` (a maximin, or widest, path by Dijkstra's order)."""
    shape = free.shape
    start, goal = tuple(int(i) for i in start), tuple(int(i) for i in goal)
    empty = Route(None, np.zeros((0, 3), int), np.zeros((0, 3)))
    if not (free[start] and free[goal]):
        return empty
    flat_free = np.ascontiguousarray(free.ravel())
    flat_val = np.ascontiguousarray(np.where(flat_free, value.ravel(), -np.inf), float)
    best = np.full(flat_free.size, -np.inf)
    parent = np.full(flat_free.size, -1, np.int64)
    s = int(np.ravel_multi_index(start, shape))
    g = int(np.ravel_multi_index(goal, shape))
    if not _widest_kernel(flat_free, flat_val, np.array(shape, np.int64), s, g, best, parent):
        return empty
    path = [g]
    while path[-1] != s:
        path.append(int(parent[path[-1]]))
    idx = np.array(np.unravel_index(np.array(path[::-1]), shape)).T
    pts = np.column_stack([axes[d][idx[:, d]] for d in range(3)])
    return Route(float(best[g]), idx, pts)


def posture_route(free: np.ndarray, axes, q_left, q_right, start, goal, min_margin: float = 0.0,
                  iters: int = 25, points=None) -> tuple[Route, np.ndarray]:
    """A route over the free points along which the arms' posture is carried: breadth-first from the
    start point (its posture the start joints), every newly reached point's posture is the inverse
    kinematics of the hands moved there (:func:`pmaf_drake.planning.reach.hand_targets`), seeded with
    the posture of the point it was reached from (continuation). A point is kept when both hands are
    held (1 mm, 0.02 rad) with a joint margin >= ``min_margin``. Returns the route to the goal (its
    bottleneck the smallest joint margin after the start; None if the search dies out) and the
    postures (nx, ny, nz, 2, 7) (nan where none). A heuristic: each point keeps the first posture that
    reaches it, so "no route" is not a proof."""
    from pmaf_drake.planning.reach import continue_ik, hand_targets, joint_margin

    shape = free.shape
    n = free.size
    P = (grid_points(axes) if points is None else points).reshape(-1, 3)
    q = np.full((n, 2, 7), np.nan)
    m = np.full(n, -np.inf)
    parent = np.full(n, -1, np.int64)
    s = int(np.ravel_multi_index(tuple(start), shape))
    g = int(np.ravel_multi_index(tuple(goal), shape))
    empty = Route(None, np.zeros((0, 3), int), np.zeros((0, 3)))
    if not (free.ravel()[s] and free.ravel()[g]):
        return empty, q.reshape(shape + (2, 7))
    q[s] = [q_left, q_right]
    visited = np.zeros(n, bool)
    visited[s] = True
    flat_free = free.ravel()
    frontier = np.array([s])
    steps = np.vstack([np.eye(3, dtype=int), -np.eye(3, dtype=int)])
    while len(frontier) and not visited[g]:
        ijk = np.stack(np.unravel_index(frontier, shape), 1)
        nb, par = [], []
        for d in steps:
            c = ijk + d
            inside = np.all((c >= 0) & (c < shape), axis=1)
            nb.append(np.ravel_multi_index(c[inside].T, shape))
            par.append(frontier[inside])
        nb, par = np.concatenate(nb), np.concatenate(par)
        keep = flat_free[nb] & ~visited[nb]
        nb, first = np.unique(nb[keep], return_index=True)
        par = par[keep][first]
        if not len(nb):
            break
        visited[nb] = True
        _, arms = hand_targets(q_left, q_right, P[nb])
        qq = np.empty((len(nb), 2, 7))
        held = np.ones(len(nb), bool)
        for a, (base, p_t, R_t) in enumerate(arms):
            qq[:, a], ep, er = continue_ik(base, q[par, a], p_t, R_t, iters)
            held &= (ep < 1e-3) & (er < 2e-2)
        mm = np.minimum(joint_margin(qq[:, 0]), joint_margin(qq[:, 1]))
        good = held & (mm >= min_margin)
        q[nb[good]], m[nb[good]], parent[nb[good]] = qq[good], mm[good], par[good]
        frontier = nb[good]
    if not m[g] > -np.inf:
        return empty, q.reshape(shape + (2, 7))
    path = [g]
    while path[-1] != s:
        path.append(int(parent[path[-1]]))
    path = np.array(path[::-1])
    idx = np.array(np.unravel_index(path, shape)).T
    return Route(float(m[path[1:]].min()), idx, P[path]), q.reshape(shape + (2, 7))


def route_clearance(route: Route, body: Body, centers, radii, spacing: float = 0.002) -> float:
    """Smallest exact clearance of the body along the route, its segments sampled every ``spacing``
    (inf with no obstacles, nan for no route)."""
    if len(route.points) == 0:
        return float("nan")
    P = route.points
    seg = np.diff(P, axis=0)
    n = max(1, int(np.ceil(np.max(np.linalg.norm(seg, axis=1), initial=0.0) / spacing)))
    t = np.arange(n)[:, None, None] / n
    samples = np.concatenate([(P[:-1][None] + t * seg[None]).reshape(-1, 3), P[-1:]])
    return float(sphere_distances(samples, body, centers, radii).min())


def analyse(body: Body, centers, radii, start, goal, lo, hi, step: float = 0.01, margin_fn=None,
            margin: float = 0.0, optimistic: bool = False, posture=None) -> dict:
    """The whole check on the box [lo, hi] with cells of side ``step``: whether start and goal cells
    are free, whether any contact-free route joins them, and the widest route's bottleneck margin
    (reach map ``margin_fn``; without one every free cell counts 0 and only connectivity is asked).
    ``posture`` (q_left, q_right): the route of :func:`posture_route` instead, its bottleneck the
    smallest joint margin of the postures carried along it."""
    C = np.asarray(centers, float).reshape(-1, 3)
    r = np.asarray(radii, float).reshape(-1)
    if len(r) != len(C) or np.any(~np.isfinite(C)) or np.any(~(r > 0)):
        raise ValueError("obstacles need finite centres and radii > 0, one radius per centre")
    if not step > 0:
        raise ValueError(f"step must be > 0, got {step}")
    axes = _grid_axes(np.asarray(lo, float), np.asarray(hi, float), step)
    if min(len(a) for a in axes) < 2:
        raise ValueError(f"the box {lo}..{hi} holds fewer than two cells of {step} m along an axis")
    G = grid_points(axes)
    free = free_cells(axes, body, C, r, margin, optimistic, points=G)
    value = np.zeros(free.shape) if margin_fn is None else margin_fn(G)
    cell = lambda p: tuple(int(np.clip(np.rint((p[d] - axes[d][0]) / step), 0, len(axes[d]) - 1)) for d in range(3))
    s, g = cell(np.asarray(start, float)), cell(np.asarray(goal, float))
    ends = (None, None) if margin_fn is None else tuple(float(margin_fn(np.asarray(p, float)[None])[0])
                                                         for p in (start, goal))
    if posture is not None:               # (q_left, q_right): the arms' posture carried along
        route, _ = posture_route(free, axes, posture[0], posture[1], s, g, points=G)
        margin_fn = margin_fn or (lambda P: np.zeros(P.shape[:-1]))
    else:
        value[s] = value[g] = np.inf      # the bottleneck is the way between them, not the ends
        route = widest_route(free, value, s, g, axes)
    return {
        "cells": int(free.size), "free_fraction": float(free.mean()),
        "start_free": bool(free[s]), "goal_free": bool(free[g]),
        "connected": route.bottleneck is not None,
        "bottleneck_margin": route.bottleneck if margin_fn is not None else None,
        "start_margin": ends[0], "goal_margin": ends[1],
        "route": route,
        "route_exact_clearance": route_clearance(route, body, C, r) if route.bottleneck is not None else None,
        "route_margins": (margin_fn(route.points) if margin_fn is not None and len(route.points) else None),
    }


# ----------------------------------------------------------------------------------------------
# A scenario's check (the command line)
# ----------------------------------------------------------------------------------------------
BODIES = ("load", "carried")
#: the box the routes are searched in: the wide reach map's grid (planning/reach.py WIDE_GRID) above
#: the table (top at z = 0.07 m)
DEFAULT_BOX = ((-1.1, -0.5, 0.1), (1.1, 0.5, 1.3))


def scenario_body(scenario, body: str = "load") -> Body:
    """'load': the tray and the cup; 'carried': also both hands, fingers, links 7 and 6 (the shapes of
    ``pmaf_drake.scene.carried_body_shapes`` at the scenario's start joints)."""
    if body not in BODIES:
        raise ValueError(f"body must be one of {', '.join(BODIES)}, got {body!r}")
    from pmaf_drake.scene import carried_body_shapes

    shapes = [s for s in carried_body_shapes(scenario.robot.q_left, scenario.robot.q_right)
              if body == "carried" or s[0] in ("tray", "cup")]
    return Body([v for _, k, v in shapes if k == "box"], [v for _, k, v in shapes if k == "cylinder"])


def static_obstacles(scenario, check: str = "the route check") -> list:
    """The scenario's obstacles, refused with the field named if one moves or appears later."""
    obstacles = list(scenario.obstacles or [])
    for i, o in enumerate(obstacles):
        if np.any(np.asarray(o.velocity, float) != 0.0) or o.start_time > 0.0:
            raise ValueError(f"obstacles[{i}]: moves or appears later (velocity {o.velocity}, start_time "
                             f"{o.start_time}); {check} is for static scenes")
    return obstacles


def add_scenario_arguments(ap) -> None:
    """The scene options the static-scene checks share (``--scenario_file`` / ``--scenario_name``,
    ``--options``, ``--scenario_text``); :func:`scenario_from_arguments` loads it."""
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--scenario_file")
    g.add_argument("--scenario_name", default="dual_arm_static_1")
    ap.add_argument("--options", metavar="NAME[,NAME]",
                    help="shipped option sets merged on the scenario before --scenario_text (as run_scenario.py)")
    ap.add_argument("--scenario_text", help="YAML merged on top of the scenario")


def scenario_from_arguments(args):
    from pmaf_drake.scenario import load_scenario, overlay_text

    return load_scenario(name=None if args.scenario_file else args.scenario_name, file=args.scenario_file,
                         text=overlay_text(args.options, args.scenario_text))


def scenario_spheres(scenario):
    """(centers (O, 3), radii (O,)) of a static scene's obstacles; a clear error for anything else."""
    C, r = [], []
    for i, o in enumerate(static_obstacles(scenario)):
        rad = np.asarray(o.radii, float)
        if not np.allclose(rad, rad[0], rtol=1e-9, atol=0.0):
            raise ValueError(f"obstacles[{i}].radii: {o.radii} is not a sphere; the route check handles spheres")
        C.append(o.center)
        r.append(float(rad[0]))
    return np.asarray(C, float).reshape(-1, 3), np.asarray(r, float)


def check_scenario(scenario, body: str = "load", step: float = 0.01, margin: float = 0.0,
                   optimistic: bool = False, box=DEFAULT_BOX, reach: bool = True,
                   within_workspace: bool = False, posture: bool = False) -> dict:
    """:func:`analyse` for a scenario, from its start absolute position to its goal; with
    ``within_workspace`` only inside the planner's workspace limits (``planner.workspace_limits``,
    which the paper's cost penalises leaving)."""
    from pmaf_drake.scenario import start_absolute_position

    lo, hi = np.array(box[0], float), np.array(box[1], float)
    if within_workspace:
        lim = np.asarray(scenario.planner.workspace_limits, float)
        lo, hi = np.maximum(lo, lim[1::2]), np.minimum(hi, lim[0::2])

    C, r = scenario_spheres(scenario)
    margin_fn = None
    if reach:
        from pmaf_drake.planning.reach import WIDE_GRID, reach_map_for

        margin_fn = reach_map_for(scenario.robot.q_left, scenario.robot.q_right, WIDE_GRID).margin
    res = analyse(scenario_body(scenario, body), C, r, start_absolute_position(scenario),
                  scenario.goal.position, lo, hi, step, margin_fn, margin, optimistic,
                  (scenario.robot.q_left, scenario.robot.q_right) if posture else None)
    res.update(scenario=scenario.name, body=body, step=step, margin=margin, optimistic=optimistic,
               within_workspace=within_workspace, posture=posture)
    return res


def follow_route(scenario, route: Route, smooth: int = 7, speed: float = 0.2, settle_s: float = 5.0) -> dict:
    """Whether the controller follows the route: the scenario's CoSTP controller in the kinematic loop
    (:mod:`pmaf_drake.sim.kinematic_loop`, commanded joints = robot) fed the route as planner
    references (its staircase smoothed by a moving average over ``smooth`` points, resampled every
    ``speed`` x 10 ms), then ``settle_s`` at the goal. The route check's reach is per point (the best
    posture there); whether the arms can pass from one posture to the next along it is what this
    answers. Returns tracking error (mean / max, mm), the final distance to the route's end (mm), the
    carried body's smallest clearance along the executed positions (m) and the smallest joint margin."""
    from pmaf_drake.sim.kinematic_loop import run_along_path
    from pmaf_drake.planning.reach import joint_margin

    P = np.asarray(route.points, float)
    if len(P) < 2:
        raise ValueError("follow_route needs a route of at least two points")
    if smooth > 1:
        pad = np.vstack([np.repeat(P[:1], smooth // 2, 0), P, np.repeat(P[-1:], smooth // 2, 0)])
        P = np.column_stack([np.convolve(pad[:, d], np.ones(smooth) / smooth, mode="valid") for d in range(3)])
    ref, logs = run_along_path(scenario.controller, np.r_[scenario.robot.q_left, scenario.robot.q_right], P, speed,
                               settle_s, scenario)
    p = logs["absolute_position"][1]
    q = logs["commanded_joints"][1]
    e = np.linalg.norm(logs["tracking_error"][1], axis=1)
    C, r = scenario_spheres(scenario)
    return {"tracking_error_mm": {"mean": 1e3 * float(e.mean()), "max": 1e3 * float(e.max())},
            "final_error_mm": 1e3 * float(np.linalg.norm(p[-1] - ref[-1])),
            "carried_clearance_m": float(sphere_distances(p, scenario_body(scenario, "carried"), C, r).min()),
            "min_joint_margin": float(min(joint_margin(q[:, :7]).min(), joint_margin(q[:, 7:]).min())),
            "smoothed_route_clearance_m": float(sphere_distances(ref, scenario_body(scenario, "carried"), C, r).min())}


def _summary(res: dict) -> str:
    head = (f"{res['scenario']}: body {res['body']}, step {res['step'] * 100:g} cm, clearance > "
            f"{res['margin'] * 100:g} cm{' (optimistic cells)' if res['optimistic'] else ''}"
            f"{', inside the workspace limits' if res.get('within_workspace') else ''}: "
            f"{res['free_fraction']:.0%} of {res['cells']} points free")
    if not res["start_free"] or not res["goal_free"]:
        return head + f"; the {'start' if not res['start_free'] else 'goal'} itself is not clear"
    if not res["connected"]:
        return head + ("; the posture carried from the start reaches the goal on no contact-free route"
                       if res.get("posture") else "; NO contact-free route from the start to the goal")
    line = head + ("; a contact-free route with the posture carried along" if res.get("posture")
                   else "; a contact-free route exists")
    if res["bottleneck_margin"] is not None:
        m = res["bottleneck_margin"]
        line += (f"; its least {'joint' if res.get('posture') else 'reach'} margin {m:+.3f} ("
                 + ("the arms hold it within their joint ranges" if m >= 0 else "out of the arms' reach there")
                 + f"; start {res['start_margin']:+.3f}, goal {res['goal_margin']:+.3f})")
    line += f"; exact clearance along it {res['route_exact_clearance'] * 100:+.1f} cm"
    return line


def main(argv=None) -> int:
    import argparse
    import json

    from pmaf_drake.errors import ScenarioError

    ap = argparse.ArgumentParser(description="Is there a contact-free route for the carried tray in a static "
                                             "scene, and can the arms hold it along the way?")
    add_scenario_arguments(ap)
    ap.add_argument("--body", choices=BODIES, default="load",
                    help="load: tray and cup (default); carried: also the hands and wrists")
    ap.add_argument("--step", type=float, default=0.01, help="grid step in m (default 0.01)")
    ap.add_argument("--margin", type=float, default=0.0, help="clearance required in m (default 0)")
    ap.add_argument("--optimistic", action="store_true",
                    help="count a cell free if some position in it may be clear (shapes shrunk by the cell)")
    ap.add_argument("--no-reach", action="store_true", help="only ask for a contact-free route")
    ap.add_argument("--within-workspace", action="store_true",
                    help="search only inside the scenario's planner.workspace_limits")
    ap.add_argument("--route", help="write the route's points (JSON) to this file")
    ap.add_argument("--plot", help="draw the route over the scene (PNG) to this file")
    ap.add_argument("--posture", action="store_true",
                    help="carry the arms' posture along the search (inverse kinematics continued from the start "
                         "joints) instead of the reach map's best posture at each point")
    ap.add_argument("--follow", action="store_true",
                    help="run the scenario's controller (kinematic loop) along the route and report how it follows")
    args = ap.parse_args(argv)
    try:
        scenario = scenario_from_arguments(args)
        res = check_scenario(scenario, args.body, args.step, args.margin, args.optimistic, reach=not args.no_reach,
                             within_workspace=args.within_workspace, posture=args.posture)
    except (ScenarioError, ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(_summary(res))
    if args.route:
        route = res["route"]
        keep = {k: v for k, v in res.items() if k not in ("route", "route_margins")}
        Path(args.route).write_text(json.dumps(keep | {"points": route.points.round(4).tolist()}, indent=1))
    if args.plot:
        from pmaf_drake.plots.planner import plot_route

        print(f"wrote {plot_route(res, scenario, args.plot)}")
    if args.follow and res["connected"]:
        f = follow_route(scenario, res["route"])
        te = f["tracking_error_mm"]
        print(f"followed by the controller (kinematic loop): tracking error {te['mean']:.1f} mean / "
              f"{te['max']:.1f} max mm, {f['final_error_mm']:.1f} mm from the route's end, carried body "
              f"clearance {f['carried_clearance_m'] * 100:+.1f} cm (smoothed route "
              f"{f['smoothed_route_clearance_m'] * 100:+.1f}), least joint margin {f['min_joint_margin']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
