"""The route check of static scenes (tools/feasibility.py): distances, cells, the widest route."""
import collections

import numpy as np
import pytest

from pmaf_drake.tools import feasibility as F


def _surface_samples(body: F.Body, n=40):
    """Points filling each shape (a dense lattice), for a brute-force distance."""
    pts = []
    for lo, hi in zip(body.boxes[:, :3], body.boxes[:, 3:]):
        g = np.stack(np.meshgrid(*[np.linspace(lo[i], hi[i], n) for i in range(3)], indexing="ij"), -1)
        pts.append(g.reshape(-1, 3))
    for cx, cy, r, z0, z1 in body.cylinders:
        rr, th, zz = np.meshgrid(np.linspace(0, r, n // 2), np.linspace(0, 2 * np.pi, 2 * n), np.linspace(z0, z1, n),
                                 indexing="ij")
        pts.append(np.column_stack([cx + (rr * np.cos(th)).ravel(), cy + (rr * np.sin(th)).ravel(), zz.ravel()]))
    return np.concatenate(pts)


def test_sphere_distances_hand_worked_and_brute_force():
    body = F.Body(boxes=[[-0.1, -0.1, -0.1, 0.1, 0.1, 0.1]], cylinders=[[0.0, 0.0, 0.05, 0.1, 0.2]])
    # a sphere beside the box face: 0.5 - 0.1 - r
    np.testing.assert_allclose(F.sphere_distances([[0, 0, 0]], body, [[0.5, 0, 0]], [0.1]), [0.3], atol=1e-12)
    # beside the box edge: sqrt(0.3^2 + 0.3^2) - 0.1
    np.testing.assert_allclose(F.sphere_distances([[0, 0, 0]], body, [[0.4, 0.4, 0.0]], [0.1]),
                               [np.hypot(0.3, 0.3) - 0.1], atol=1e-12)
    # above and beside the cylinder (top z = 0.2, radius 0.05): hypot(0.3 - 0.05, 0.3 - 0.2) - 0.1
    np.testing.assert_allclose(F.sphere_distances([[0, 0, 0]], F.Body(cylinders=[[0, 0, 0.05, 0.1, 0.2]]),
                                                  [[0.0, 0.3, 0.3]], [0.1]), [np.hypot(0.25, 0.1) - 0.1], atol=1e-12)
    # penetration is negative; the body moves with the point
    assert F.sphere_distances([[0.45, 0, 0]], body, [[0.5, 0, 0]], [0.1])[0] < 0
    # against the distance to a dense filling of the shapes
    rng = np.random.default_rng(3)
    C = rng.uniform(-0.5, 0.5, (30, 3))
    r = rng.uniform(0.02, 0.1, 30)
    S = _surface_samples(body)
    brute = np.array([np.min(np.linalg.norm(S - c, axis=1)) - ri for c, ri in zip(C, r)])
    ours = np.array([F.sphere_distances([[0, 0, 0]], body, [c], [ri])[0] for c, ri in zip(C, r)])
    outside = brute > 0
    np.testing.assert_allclose(ours[outside], brute[outside], atol=6e-3)   # the lattice's spacing
    assert np.all(ours <= brute + 1e-12)


def test_shrunk_body_is_covered_by_every_translate_within_the_cell():
    body = F.Body(boxes=[[-0.13, -0.18, -0.008, 0.13, 0.18, 0.008]], cylinders=[[0.0, 0.0, 0.035, 0.012, 0.098]])
    h = 0.02
    small = body.shrunk(h)
    rng = np.random.default_rng(0)
    C = rng.uniform(-0.4, 0.4, (200, 3))
    r = rng.uniform(0.02, 0.1, 200)
    d_small = F.sphere_distances(np.zeros((1, 3)) + 0.0, small, C[:1], r[:1])  # shape check
    assert d_small.shape == (1,)
    for k in range(len(C)):
        offsets = rng.uniform(-h / 2, h / 2, (50, 3))
        d_any = F.sphere_distances(offsets, body, C[k:k + 1], r[k:k + 1]).max()
        assert F.sphere_distances([[0, 0, 0]], small, C[k:k + 1], r[k:k + 1])[0] >= d_any - 1e-12
    # a shape thinner than the cell disappears
    assert len(F.Body(boxes=[[0, 0, 0, 0.01, 0.1, 0.1]]).shrunk(0.02).boxes) == 0


def _maximin_by_threshold(free, value, s, g):
    """Independent answer: the largest threshold t such that the cells with value >= t connect s and g."""
    best = None
    for t in np.unique(value[free]):
        ok = free & (value >= t)
        if not (ok[s] and ok[g]):
            continue
        seen = np.zeros_like(ok)
        seen[s] = True
        q = collections.deque([s])
        while q:
            c = q.popleft()
            for d in np.vstack([np.eye(3, dtype=int), -np.eye(3, dtype=int)]):
                n = tuple(np.array(c) + d)
                if all(0 <= n[i] < ok.shape[i] for i in range(3)) and ok[n] and not seen[n]:
                    seen[n] = True
                    q.append(n)
        if seen[g]:
            best = t
    return best


def test_widest_route_equals_a_threshold_search_and_walks_free_neighbours():
    rng = np.random.default_rng(5)
    axes = [np.arange(n) * 0.1 for n in (7, 5, 4)]
    for trial in range(20):
        free = rng.uniform(size=(7, 5, 4)) < 0.7
        value = np.round(rng.uniform(-1, 1, (7, 5, 4)), 2)
        s, g = (0, 0, 0), (6, 4, 3)
        free[s] = free[g] = True
        v = value.copy()
        v[s] = v[g] = np.inf
        route = F.widest_route(free, v, s, g, axes)
        expect = _maximin_by_threshold(free, v, s, g)
        if expect is None:
            assert route.bottleneck is None
            continue
        assert route.bottleneck == pytest.approx(expect)
        cells = route.cells
        assert tuple(cells[0]) == s and tuple(cells[-1]) == g
        assert np.all(np.abs(np.diff(cells, axis=0)).sum(axis=1) == 1)       # 6-connected steps
        assert np.all(free[tuple(cells.T)])
        assert np.min(v[tuple(cells.T)]) == pytest.approx(route.bottleneck)
        np.testing.assert_allclose(route.points, np.column_stack([axes[d][cells[:, d]] for d in range(3)]))


def _slot_wall(gap):
    """A wall of spheres at x = 0 (radius 0.1) with a slot from z = 0.5 to 0.5 + gap, filling y in the box."""
    C, r = [], []
    for y in np.arange(-0.3, 0.31, 0.1):
        C += [[0.0, y, 0.4], [0.0, y, 0.5 + gap + 0.1]]
        r += [0.1, 0.1]
    return np.array(C), np.array(r)


def test_analyse_finds_the_slot_only_when_the_body_fits():
    body = F.Body(boxes=[[-0.05, -0.05, -0.03, 0.05, 0.05, 0.03]])        # 6 cm tall
    box = ((-0.4, -0.1, 0.35), (0.4, 0.1, 0.7))                              # no way around or over
    for gap, fits in ((0.08, True), (0.05, False)):
        C, r = _slot_wall(gap)
        res = F.analyse(body, C, r, start=[-0.3, 0, 0.5 + gap / 2], goal=[0.3, 0, 0.5 + gap / 2], lo=box[0],
                        hi=box[1], step=0.005)
        assert res["connected"] is fits, gap
        if fits:
            assert res["route_exact_clearance"] > 0
            assert np.all(np.abs(res["route"].points[:, 2] - (0.5 + gap / 2)) < gap / 2)
    # with a reach map that is negative at the wall, the route exists but its bottleneck is negative
    C, r = _slot_wall(0.08)
    res = F.analyse(body, C, r, [-0.3, 0, 0.54], [0.3, 0, 0.54], box[0], box[1], 0.01,
                    margin_fn=lambda P: np.abs(P[..., 0]) - 0.05)
    assert res["connected"] and res["bottleneck_margin"] == pytest.approx(-0.05, abs=1e-9)
    assert res["start_margin"] == pytest.approx(0.25) and res["goal_margin"] == pytest.approx(0.25)
    # a reach map that is lowest at the start does not set the bottleneck: the way between counts
    res = F.analyse(body, C, r, [-0.3, 0, 0.54], [0.3, 0, 0.54], box[0], box[1], 0.01,
                    margin_fn=lambda P: np.where(np.abs(P[..., 0] + 0.3) < 1e-6, -0.5, 0.2))
    assert res["bottleneck_margin"] == pytest.approx(0.2) and res["start_margin"] == pytest.approx(-0.5)


def test_bad_inputs_are_named():
    body = F.Body(boxes=[[-0.1, -0.1, -0.1, 0.1, 0.1, 0.1]])
    with pytest.raises(ValueError, match="radii"):
        F.analyse(body, [[0, 0, 0]], [0.0], [0, 0, 0], [1, 0, 0], [-1, -1, -1], [1, 1, 1], 0.1)
    with pytest.raises(ValueError, match="step"):
        F.analyse(body, [[0, 0, 0]], [0.1], [0, 0, 0], [1, 0, 0], [-1, -1, -1], [1, 1, 1], 0.0)
    with pytest.raises(ValueError, match="hi >= lo"):
        F.Body(boxes=[[0, 0, 0, -1, 1, 1]])


def test_static_1_scene_facts():
    """dual_arm_static_1 (the authors' narrow passage): the slot between the sphere rows of wall B is
    10 cm high (z 0.8 to 0.9) and the tray with the cup 10.6 cm, so the load fits nowhere on the
    slot's centre line; the start and the goal are clear."""
    from pmaf_drake.scenario import load_scenario

    sc = load_scenario(name="dual_arm_static_1")
    body = F.scenario_body(sc, "load")
    assert len(body.cylinders) == 1 and body.cylinders[0, 4] - body.boxes[:, 2].min() == pytest.approx(0.106, abs=1e-3)
    C, r = F.scenario_spheres(sc)
    z = np.linspace(0.75, 0.95, 201)
    slot = np.column_stack([np.full_like(z, 0.125), np.zeros_like(z), z])
    assert np.all(F.sphere_distances(slot, body, C, r) < 0)
    assert len(F.scenario_body(sc, "carried").boxes) > len(body.boxes)
    res = F.check_scenario(sc, "load", step=0.02, reach=False)
    assert res["start_free"] and res["goal_free"] and res["connected"]


def test_dynamic_and_ellipsoid_scenes_are_refused_with_the_field(capsys):
    from pmaf_drake.scenario import load_scenario

    sc = load_scenario(name="dual_arm_dyn_1")
    with pytest.raises(ValueError, match=r"obstacles\[\d+\]: moves"):
        F.scenario_spheres(sc)
    sc = load_scenario(name="dual_arm_static_1", text="{obstacles: [{center: [0, 0, 1], radii: [0.1, 0.2, 0.1]}]}")
    with pytest.raises(ValueError, match=r"obstacles\[0\]\.radii"):
        F.scenario_spheres(sc)
    assert F.main(["--scenario_name", "dual_arm_dyn_1"]) == 2
    assert "moves" in capsys.readouterr().err


def test_within_workspace_searches_inside_the_planner_limits():
    from pmaf_drake.scenario import load_scenario

    sc = load_scenario(name="dual_arm_static_2")                         # workspace y within +-0.1
    wide = F.check_scenario(sc, "load", step=0.02, reach=False)
    inside = F.check_scenario(sc, "load", step=0.02, reach=False, within_workspace=True)
    assert inside["cells"] < wide["cells"]
    lim = np.asarray(sc.planner.workspace_limits)
    assert inside["connected"]                                          # over the spheres, inside y +-0.1
    P = inside["route"].points
    assert np.all(P <= lim[0::2] + 1e-9) and np.all(P >= lim[1::2] - 1e-9)


def test_cli_writes_the_route_and_its_plot(tmp_path, capsys):
    import json

    route, png = tmp_path / "route.json", tmp_path / "route.png"
    assert F.main(["--scenario_name", "dual_arm_trap", "--step", "0.03", "--route", str(route), "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "a contact-free route exists" in out and "least reach margin" in out
    data = json.loads(route.read_text())
    P = np.array(data["points"])
    assert data["connected"] and P.shape[1] == 3 and len(P) > 10
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


def test_follow_route_runs_the_controller_along_a_route():
    from pmaf_drake.scenario import load_scenario, start_absolute_position

    sc = load_scenario(name="dual_arm_static_1", text="{obstacles: [{center: [0.0, 0.0, 2.5], radii: [0.1, 0.1, 0.1]}]}")
    p0, goal = start_absolute_position(sc), np.asarray(sc.goal.position, float)
    pts = p0 + np.linspace(0, 1, 60)[:, None] * (goal - p0)
    f = F.follow_route(sc, F.Route(0.0, np.zeros((60, 3), int), pts), settle_s=3.0)
    assert f["final_error_mm"] < 15.0                       # the tray ends where the route does
    assert f["tracking_error_mm"]["mean"] < 20.0
    assert f["carried_clearance_m"] > 1.0 and f["min_joint_margin"] > 0.0
    with pytest.raises(ValueError, match="two points"):
        F.follow_route(sc, F.Route(0.0, np.zeros((1, 3), int), pts[:1]))


def test_posture_route_carries_postures_that_hold_the_hands():
    from pmaf_drake.robot import START_Q_LEFT, START_Q_RIGHT
    from pmaf_drake.panda_kinematics import LEFT_BASE, RIGHT_BASE, panda_kinematics
    from pmaf_drake.planning.reach import hand_targets, joint_margin

    p0, _ = hand_targets(START_Q_LEFT, START_Q_RIGHT, np.zeros((1, 3)))
    axes = F._grid_axes(np.array([-0.8, -0.05, 0.6]), np.array([0.55, 0.05, 0.75]), 0.05)
    free = np.ones([len(a) for a in axes], bool)
    cell = lambda p: tuple(int(np.argmin(np.abs(axes[d] - p[d]))) for d in range(3))
    s, g = cell(p0), cell([0.5, 0.0, 0.7])
    route, q = F.posture_route(free, axes, START_Q_LEFT, START_Q_RIGHT, s, g, min_margin=0.0)
    assert route.bottleneck is not None and route.bottleneck >= 0.0
    assert tuple(route.cells[0]) == s and tuple(route.cells[-1]) == g
    assert np.all(np.abs(np.diff(route.cells, axis=0)).sum(axis=1) == 1)
    Q = q[tuple(route.cells[1:].T)]                                        # (L, 2, 7) carried postures
    _, arms = hand_targets(START_Q_LEFT, START_Q_RIGHT, route.points[1:])
    for a, (base, p_t, R_t) in enumerate(arms):                            # forward kinematics, independently
        k = panda_kinematics(Q[:, a], LEFT_BASE if a == 0 else RIGHT_BASE)
        np.testing.assert_allclose(k.p, p_t, atol=1e-3)
    assert np.min(np.minimum(joint_margin(Q[:, 0]), joint_margin(Q[:, 1]))) == pytest.approx(route.bottleneck)
    # neighbouring postures stay close (continuation, not jumps between branches)
    assert np.max(np.abs(np.diff(q[tuple(route.cells.T)], axis=0))) < 1.0
    # a wall across the box: no route
    free[s[0] + 5] = False
    assert F.posture_route(free, axes, START_Q_LEFT, START_Q_RIGHT, s, g)[0].bottleneck is None
