"""Random dynamic scenes like the paper's Table III set (§IX-B): three moving spheres, two of which
form a moving barrier between the start and the goal.

The authors published no generator (docs/authors-code.md, "What the public code lacks"); their three examples
(``dual_arm_dyn_1..3``, docs/authors-code.md) fix the pattern this one follows:

* **barrier**: two spheres stacked along z (radii around 0.2 / 0.225 m, surface gap around 0.175 m)
  sharing one constant velocity (0.04-0.05 m/s, vertical or along x). It is placed between start
  and goal so that the straight start→goal segment runs into it (crosses the barrier's vertical
  plane within its z extent, grown by the 5 cm control radius) both at t = 0 and when a point moving
  straight at ``v_max`` would meet it (see :func:`barrier_blocks`);
* **crosser**: a smaller sphere (r ≈ 0.1 m) that crosses the straight path at a random point and time
  with 0.05-0.15 m/s (dyn1 rises from under the table, dyn3 comes in from beyond the goal).

Obstacles move with constant velocity from t = 0, never reversing (docs/authors-code.md; our
``ObstacleSource`` starts them at simulation start). Everything else (robot, goal, planner and
controller gains, duration) is copied from a template scene, by default ``dual_arm_dyn_1`` whose
gains are the paper's common set.

A scene is rejected and re-drawn when it is infeasible from the start:

* the start is occupied: an obstacle within ``start_clearance`` of the start absolute position
  (tray size) or within ``arm_clearance`` of the arms' links at the start joints, during the first
  ``start_window_s`` seconds;
* the goal is occupied (the 5 cm control sphere at the goal touches an obstacle) at t = 0, or during
  the last ``goal_final_window_s`` seconds of the run (an obstacle ending up on the goal), or for
  longer than ``max_goal_blocked_s`` in one stretch (the goal kept occupied);
* the barrier does not block the straight path (see above);
* an obstacle's motion sweeps through an arm's base or link 1 before the run can end (the parts that
  cannot get out of the way): the obstacle's bounding sphere (its largest radius), moved along its
  straight path from its start time to ``duration``, comes within ``base_link_radius`` of the
  segment from a base (``robot.LEFT_BASE_POSITION`` / ``RIGHT_BASE_POSITION``) straight up to joint
  2's axis (``robot.SHOULDER_HEIGHT`` above it), i.e. it touches that capsule (see
  :func:`base_sweep_distances`; docs/task-success.md).

Each scene ``i`` of a batch with ``seed`` is drawn from ``numpy.random.default_rng([seed, i])``, so
scene ``i`` is the same whatever the batch size.
"""
from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from pmaf_drake.scenario import (
    CONTROL_POINT_RADIUS,
    ObstacleConfig,
    Scenario,
    load_scenario,
    scenario_to_yaml,
    start_absolute_position,
)

TEMPLATE_SCENARIO = "dual_arm_dyn_1"


@dataclass
class GeneratorConfig:
    """Ranges of the random scene parameters (uniform draws) and the feasibility margins."""

    # Barrier: two spheres stacked along z with this surface gap between them.
    barrier_radius_range: tuple[float, float] = (0.15, 0.25)
    barrier_gap_range: tuple[float, float] = (0.15, 0.20)
    # Position of the barrier's axis along x (start x ≈ -0.757, goal x = 0.5) and y.
    barrier_x_range: tuple[float, float] = (-0.35, 0.25)
    barrier_y_range: tuple[float, float] = (-0.05, 0.05)
    # z of the gap centre at t = 0 relative to the straight start-goal line at the barrier's x.
    barrier_gap_offset_range: tuple[float, float] = (-0.45, 0.45)
    barrier_speed_range: tuple[float, float] = (0.02, 0.06)
    # Crosser: radius, speed, when and where (fraction of the start-goal segment) it crosses the line.
    crosser_radius_range: tuple[float, float] = (0.08, 0.15)
    crosser_speed_range: tuple[float, float] = (0.05, 0.15)
    crosser_cross_time_range: tuple[float, float] = (2.0, 15.0)
    crosser_cross_fraction_range: tuple[float, float] = (0.2, 0.95)
    # Largest |y| share of the crosser's direction (the rest lies in the x-z plane, like dyn1-3).
    crosser_max_y_share: float = 0.2
    # Feasibility margins.
    start_clearance: float = 0.25      # obstacle surface to the start absolute position (tray half-diagonal)
    arm_clearance: float = 0.10        # obstacle surface to the arms' link axes at the start joints
    start_window_s: float = 1.0
    goal_final_window_s: float = 5.0
    max_goal_blocked_s: float = 5.0
    # Radius of the capsule about each base's vertical axis, base to joint 2, that no obstacle may
    # sweep through (panda_link0 and panda_link1 lie within it).
    base_link_radius: float = 0.12
    check_dt: float = 0.05
    max_attempts: int = 1000

    def validate(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, tuple):
                if len(v) != 2 or not all(math.isfinite(x) for x in v) or v[0] > v[1]:
                    raise ValueError(f"GeneratorConfig.{f.name}: needs (low, high) with low <= high, got {v!r}")
            elif not math.isfinite(v):
                raise ValueError(f"GeneratorConfig.{f.name}: must be finite, got {v!r}")
        for name in ("barrier_radius_range", "barrier_gap_range", "crosser_radius_range"):
            if getattr(self, name)[0] <= 0:
                raise ValueError(f"GeneratorConfig.{name}: must be > 0, got {getattr(self, name)!r}")
        if self.check_dt <= 0 or self.max_attempts < 1:
            raise ValueError("GeneratorConfig: check_dt must be > 0 and max_attempts >= 1")


# ----------------------------------------------------------------------------------------------
# Geometry helpers
# ----------------------------------------------------------------------------------------------


def _dh(alpha: float, a: float, d: float, q: float) -> np.ndarray:
    """Modified (Craig) DH: Rx(alpha) Tx(a) Rz(q) Tz(d)."""
    ca, sa, cq, sq = math.cos(alpha), math.sin(alpha), math.cos(q), math.sin(q)
    return np.array([[cq, -sq, 0.0, a],
                     [sq * ca, cq * ca, -sa, -sa * d],
                     [sq * sa, cq * sa, ca, ca * d],
                     [0.0, 0.0, 0.0, 1.0]])


def arm_link_points(q: Sequence[float], base_position: Sequence[float], base_yaw: float,
                    samples_per_link: int = 5) -> np.ndarray:
    """Points along one Panda's link axes (base → control frame) at joints ``q``, world frame, (N, 3)."""
    from pmaf_drake.robot import DH_A, DH_ALPHA, DH_D

    c, s = math.cos(base_yaw), math.sin(base_yaw)
    T = np.array([[c, -s, 0.0, base_position[0]], [s, c, 0.0, base_position[1]],
                  [0.0, 0.0, 1.0, base_position[2]], [0.0, 0.0, 0.0, 1.0]])
    origins = [T[:3, 3].copy()]
    for j in range(7):
        # The joint origin, then the end of the link's d offset (the next joint's axis).
        T = T @ _dh(DH_ALPHA[j], DH_A[j], 0.0, q[j])
        origins.append(T[:3, 3].copy())
        T = T @ np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, DH_D[j]], [0, 0, 0, 1.0]])
        origins.append(T[:3, 3].copy())
    pts = []
    for a, b in zip(origins[:-1], origins[1:]):
        for lam in np.linspace(0.0, 1.0, samples_per_link, endpoint=False):
            pts.append(a + lam * (b - a))
    pts.append(origins[-1])
    return np.array(pts)


def start_body_points(scenario: Scenario) -> np.ndarray:
    """Points along both arms' links at the scenario's start joints."""
    from pmaf_drake.robot import LEFT_BASE_POSITION, LEFT_BASE_YAW, RIGHT_BASE_POSITION, RIGHT_BASE_YAW

    return np.vstack([arm_link_points(scenario.robot.q_left, LEFT_BASE_POSITION, LEFT_BASE_YAW),
                      arm_link_points(scenario.robot.q_right, RIGHT_BASE_POSITION, RIGHT_BASE_YAW)])


def segment_distance(p0, p1, q0, q1) -> float:
    """Smallest distance between the segments p0-p1 and q0-q1 (either may be a point)."""
    p0, p1, q0, q1 = (np.asarray(a, dtype=float) for a in (p0, p1, q0, q1))
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = d1 @ d1, d2 @ d2, d2 @ r
    eps = 1e-15
    if a <= eps and e <= eps:
        return float(np.linalg.norm(r))
    if a <= eps:
        s_, t_ = 0.0, float(np.clip(f / e, 0.0, 1.0))
    else:
        c = d1 @ r
        if e <= eps:
            s_, t_ = float(np.clip(-c / a, 0.0, 1.0)), 0.0
        else:
            b = d1 @ d2
            denom = a * e - b * b
            s_ = float(np.clip((b * f - c * e) / denom, 0.0, 1.0)) if denom > eps else 0.0
            t_ = (b * s_ + f) / e
            if t_ < 0.0:
                s_, t_ = float(np.clip(-c / a, 0.0, 1.0)), 0.0
            elif t_ > 1.0:
                s_, t_ = float(np.clip((b - c) / a, 0.0, 1.0)), 1.0
    return float(np.linalg.norm((p0 + s_ * d1) - (q0 + t_ * d2)))


def base_link_segments() -> dict:
    """{arm: (bottom, top)}: each arm's base-to-joint-2 axis segment in world (robot.py's bases)."""
    from pmaf_drake.robot import LEFT_BASE_POSITION, RIGHT_BASE_POSITION, SHOULDER_HEIGHT

    return {arm: (np.asarray(p, float), np.asarray(p, float) + [0.0, 0.0, SHOULDER_HEIGHT])
            for arm, p in (("left", LEFT_BASE_POSITION), ("right", RIGHT_BASE_POSITION))}


def base_sweep_distances(scenario: Scenario) -> np.ndarray:
    """(n_obstacles, 2): for each obstacle and arm (left, right) the smallest distance between the
    obstacle's bounding sphere, swept along its path from its start time to ``duration``, and the
    arm's base-to-joint-2 axis (surface to axis: negative when the sphere covers the axis)."""
    c, r, v, t0 = _sphere_arrays(scenario.obstacles)
    segments = list(base_link_segments().values())
    out = np.empty((len(scenario.obstacles), 2))
    for i in range(len(scenario.obstacles)):
        t_a = max(float(t0[i]), 0.0)
        t_b = max(float(scenario.duration), t_a)
        a, b = c[i] + t_a * v[i], c[i] + t_b * v[i]
        for j, (lo, hi) in enumerate(segments):
            out[i, j] = segment_distance(a, b, lo, hi) - r[i]
    return out


def _sphere_arrays(obstacles: Sequence[ObstacleConfig]):
    c = np.array([o.center for o in obstacles], dtype=float).reshape(-1, 3)
    r = np.array([max(o.radii) for o in obstacles], dtype=float)
    v = np.array([o.velocity for o in obstacles], dtype=float).reshape(-1, 3)
    t0 = np.array([o.start_time for o in obstacles], dtype=float)
    return c, r, v, t0


# ----------------------------------------------------------------------------------------------
# Constraint checks (used for rejection; the tests check them independently)
# ----------------------------------------------------------------------------------------------


def barrier_blocks(scenario: Scenario, pair: tuple[int, int] = (0, 1), v_max: Optional[float] = None) -> dict:
    """Whether obstacles ``pair`` (stacked along z, one velocity) block the straight start→goal path.

    The barrier is the wall between the lowest point of its lower sphere and the highest point of
    its upper sphere, in the vertical plane through their centres (x = the pair's mean centre x).
    Returns ``{"at_start": bool, "when_met": bool, "t_met": float | None, "z_met": float | None}``:

    * ``at_start`` — the straight segment at t = 0 crosses that plane within the wall's z extent
      grown by the control radius (5 cm);
    * ``when_met`` — a point leaving the start at t = 0 along the segment at ``v_max`` (default: the
      planner's) reaches the moving plane (time ``t_met``, height ``z_met``) before the goal, within the
      wall's z extent at that time grown by the control radius.
    """
    start = start_absolute_position(scenario)
    goal = np.asarray(scenario.goal.position, dtype=float)
    c, r, v, _ = _sphere_arrays([scenario.obstacles[pair[0]], scenario.obstacles[pair[1]]])
    v_max = float(v_max if v_max is not None else scenario.planner.v_max)
    vb = v[0]
    x0 = float(np.mean(c[:, 0]))
    lo0 = float(np.min(c[:, 2] - r))
    hi0 = float(np.max(c[:, 2] + r))
    seg = goal - start
    length = float(np.linalg.norm(seg))
    u = seg / length

    def crossing(x_plane):
        if abs(seg[0]) < 1e-12:
            return None
        lam = (x_plane - start[0]) / seg[0]
        return start + lam * seg if 0.0 <= lam <= 1.0 else None

    p0 = crossing(x0)
    at_start = bool(p0 is not None and lo0 - CONTROL_POINT_RADIUS <= p0[2] <= hi0 + CONTROL_POINT_RADIUS)
    # Meeting: start_x + u_x v_max t = x0 + vb_x t.
    rel = u[0] * v_max - vb[0]
    t_met = z_met = None
    when_met = False
    if rel > 1e-12:
        t = (x0 - start[0]) / rel
        if 0.0 <= t <= length / v_max:
            p = start + u * v_max * t
            t_met, z_met = float(t), float(p[2])
            when_met = bool(lo0 + vb[2] * t - CONTROL_POINT_RADIUS <= p[2] <= hi0 + vb[2] * t + CONTROL_POINT_RADIUS)
    return {"at_start": at_start, "when_met": when_met, "t_met": t_met, "z_met": z_met}


def goal_occupied(scenario: Scenario, dt: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """(times, occupied) over [0, duration]: the control sphere at the goal touches an active obstacle."""
    goal = np.asarray(scenario.goal.position, dtype=float)
    c, r, v, t0 = _sphere_arrays(scenario.obstacles)
    times = np.arange(0.0, scenario.duration + 0.5 * dt, dt)
    centers = c[None] + times[:, None, None] * v[None]
    d = np.linalg.norm(centers - goal, axis=-1) - r[None] - CONTROL_POINT_RADIUS
    active = times[:, None] >= t0[None]
    return times, np.any((d < 0.0) & active, axis=1)


def _longest_run(mask: np.ndarray) -> int:
    best = cur = 0
    for m in mask:
        cur = cur + 1 if m else 0
        best = max(best, cur)
    return best


def scene_problems(scenario: Scenario, config: Optional[GeneratorConfig] = None,
                   barrier_pair: Optional[tuple[int, int]] = (0, 1)) -> list[str]:
    """Everything that makes a scene infeasible from the start (empty list = feasible).

    ``barrier_pair=None`` skips the barrier requirement (for scenes without one).
    """
    cfg = config or GeneratorConfig()
    problems = []
    if not scenario.obstacles:
        return problems
    start = start_absolute_position(scenario)
    body = start_body_points(scenario)
    c, r, v, t0 = _sphere_arrays(scenario.obstacles)
    # Start: the tray region and the arms, during the first start_window_s seconds.
    ts = np.arange(0.0, cfg.start_window_s + 0.5 * cfg.check_dt, cfg.check_dt)
    for i in range(len(scenario.obstacles)):
        centers = c[i] + ts[:, None] * v[i]
        active = ts >= t0[i]
        if not active.any():
            continue
        d_start = np.linalg.norm(centers[active] - start, axis=1) - r[i]
        if d_start.min() < cfg.start_clearance:
            problems.append(f"obstacle {i} comes within {d_start.min():.3f} m of the start absolute position "
                            f"(needs {cfg.start_clearance} m) in the first {cfg.start_window_s} s")
        d_body = np.linalg.norm(centers[active][:, None, :] - body[None], axis=-1) - r[i]
        if d_body.min() < cfg.arm_clearance:
            problems.append(f"obstacle {i} comes within {d_body.min():.3f} m of an arm at the start "
                            f"(needs {cfg.arm_clearance} m) in the first {cfg.start_window_s} s")
    # Goal.
    times, occ = goal_occupied(scenario, cfg.check_dt)
    if occ[0]:
        problems.append("the goal is occupied at t = 0")
    final = times >= scenario.duration - cfg.goal_final_window_s
    if occ[final].any():
        problems.append(f"the goal is occupied in the last {cfg.goal_final_window_s} s (an obstacle ends up on it)")
    blocked_s = _longest_run(occ) * cfg.check_dt
    if blocked_s > cfg.max_goal_blocked_s:
        problems.append(f"the goal stays occupied for {blocked_s:.2f} s in one stretch "
                        f"(at most {cfg.max_goal_blocked_s} s)")
    # The bases and links 1, which cannot get out of the way, over the whole run.
    for i, row in enumerate(base_sweep_distances(scenario)):
        for arm, d in zip(("left", "right"), row):
            if d < cfg.base_link_radius:
                problems.append(f"obstacle {i} sweeps through the {arm} arm's base or link 1 before the run ends "
                                f"(its surface {d:.3f} m from the base axis, needs {cfg.base_link_radius} m)")
    # Barrier.
    if barrier_pair is not None:
        b = barrier_blocks(scenario, barrier_pair)
        if not b["at_start"]:
            problems.append("the barrier does not block the straight start-goal segment at t = 0")
        if not b["when_met"]:
            problems.append("the barrier has moved out of the way before a straight motion at v_max meets it")
    return problems


# ----------------------------------------------------------------------------------------------
# Generation
# ----------------------------------------------------------------------------------------------


def _uniform(rng: np.random.Generator, lohi) -> float:
    return float(rng.uniform(lohi[0], lohi[1]))


def _unit_xz(rng: np.random.Generator, max_y_share: float = 0.0) -> np.ndarray:
    theta = rng.uniform(0.0, 2.0 * math.pi)
    y = rng.uniform(-max_y_share, max_y_share) if max_y_share > 0 else 0.0
    d = np.array([math.cos(theta), y, math.sin(theta)])
    return d / np.linalg.norm(d)


def _draw_obstacles(rng: np.random.Generator, start: np.ndarray, goal: np.ndarray, v_max: float,
                    cfg: GeneratorConfig) -> tuple[list[ObstacleConfig], dict]:
    # Barrier.
    r_top = _uniform(rng, cfg.barrier_radius_range)
    r_bottom = _uniform(rng, cfg.barrier_radius_range)
    gap = _uniform(rng, cfg.barrier_gap_range)
    xb = _uniform(rng, cfg.barrier_x_range)
    yb = _uniform(rng, cfg.barrier_y_range)
    frac = (xb - start[0]) / (goal[0] - start[0])
    z_line = start[2] + frac * (goal[2] - start[2])
    z_gap = z_line + _uniform(rng, cfg.barrier_gap_offset_range)
    vb = _unit_xz(rng) * _uniform(rng, cfg.barrier_speed_range)
    top = ObstacleConfig(center=[xb, yb, z_gap + 0.5 * gap + r_top], radii=[r_top] * 3, velocity=vb.tolist())
    bottom = ObstacleConfig(center=[xb, yb, z_gap - 0.5 * gap - r_bottom], radii=[r_bottom] * 3,
                            velocity=vb.tolist())
    # Crosser: crosses the straight line at fraction lam at time t_c.
    rc = _uniform(rng, cfg.crosser_radius_range)
    lam = _uniform(rng, cfg.crosser_cross_fraction_range)
    t_c = _uniform(rng, cfg.crosser_cross_time_range)
    vc = _unit_xz(rng, cfg.crosser_max_y_share) * _uniform(rng, cfg.crosser_speed_range)
    target = start + lam * (goal - start)
    crosser = ObstacleConfig(center=(target - vc * t_c).tolist(), radii=[rc] * 3, velocity=vc.tolist())
    params = dict(barrier_gap=gap, barrier_x=xb, crosser_cross_fraction=lam, crosser_cross_time=t_c)
    return [top, bottom, crosser], params


def _round(values, nd=4) -> list[float]:
    return [round(float(x), nd) + 0.0 for x in values]


def generate_scene(seed: int, index: int, config: Optional[GeneratorConfig] = None,
                   template: Optional[Scenario] = None) -> Scenario:
    """Scene ``index`` of the batch with ``seed``: a template copy with three random moving spheres."""
    cfg = config or GeneratorConfig()
    cfg.validate()
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or index < 0:
        raise ValueError(f"index must be a non-negative integer, got {index!r}")
    base = copy.deepcopy(template if template is not None else load_scenario(name=TEMPLATE_SCENARIO))
    rng = np.random.default_rng([int(seed), int(index)])
    start = start_absolute_position(base)
    goal = np.asarray(base.goal.position, dtype=float)
    for attempt in range(1, cfg.max_attempts + 1):
        obstacles, params = _draw_obstacles(rng, start, goal, base.planner.v_max, cfg)
        for o in obstacles:  # short, exact numbers in the YAML
            o.center, o.radii, o.velocity = _round(o.center), _round(o.radii), _round(o.velocity)
        scene = copy.deepcopy(base)
        scene.obstacles = obstacles
        if not scene_problems(scene, cfg):
            scene.name = f"gen_s{int(seed)}_{int(index):03d}"
            scene.seed = int(rng.integers(0, 2**31 - 1))
            scene.description = (
                f"Random dynamic scene {index} of seed {seed} (pmaf_drake.benchmark.generator, attempt {attempt}): "
                f"a two-sphere barrier at x = {params['barrier_x']:.3f} with a {params['barrier_gap']:.3f} m gap "
                f"and a crosser meeting the straight path at {params['crosser_cross_fraction']:.2f} of it "
                f"after {params['crosser_cross_time']:.1f} s.")
            return scene
    raise RuntimeError(f"no feasible scene after {cfg.max_attempts} attempts (seed {seed}, index {index}); "
                       "widen the GeneratorConfig ranges")


def generate_scenes(n: int, seed: int = 0, config: Optional[GeneratorConfig] = None,
                    template: Optional[Scenario] = None) -> list[Scenario]:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"n must be a non-negative integer, got {n!r}")
    tpl = template if template is not None else load_scenario(name=TEMPLATE_SCENARIO)
    return [generate_scene(seed, i, config, tpl) for i in range(n)]


def write_scenes(scenes: Sequence[Scenario], out_dir: str | Path) -> list[Path]:
    """Writes each scene to ``out_dir/NAME.yaml`` (a file ``run_scenario.py --scenario_file`` replays)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for s in scenes:
        p = out / f"{s.name}.yaml"
        p.write_text(f"# {s.description}\n# Replay: python run_scenario.py --scenario_file {p}\n"
                     + scenario_to_yaml(s))
        paths.append(p)
    return paths
