"""The whole-body clearance guard (control/clearance.py): its distances against dense samplings of
the shapes, its primitives against Drake's geometry poses, its rows against finite differences,
its QP against the KKT conditions, and the guard in the controller system and the closed loop."""
import math
import time

import numpy as np
import pytest

from pmaf_drake.control import clearance as cl
from pmaf_drake.robot import Q_MAX, Q_MIN, START_Q

QMIN = np.r_[Q_MIN, Q_MIN]
QMAX = np.r_[Q_MAX, Q_MAX]


def _random_pose(rng):
    A = rng.normal(size=(3, 3))
    Q, R = np.linalg.qr(A)
    Q *= np.sign(np.diag(R))
    if np.linalg.det(Q) < 0:
        Q[:, 0] *= -1
    X = np.eye(4)
    X[:3, :3] = Q
    X[:3, 3] = rng.normal(scale=0.2, size=3)
    return X


def _solid_samples(kind, size, n=60):
    """Points filling the primitive (local axes), for a brute-force distance."""
    g = np.linspace(-1.0, 1.0, n)
    if kind == cl.BOX:
        h = size
        G = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
        return G * h
    if kind == cl.CYLINDER:
        r, hz = size[0], size[1]
        G = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
        G = G[np.hypot(G[:, 0], G[:, 1]) <= 1.0]
        return G * np.array([r, r, hz])
    raise AssertionError


def _brute_distance(kind, X, size, c):
    """Signed distance from c to the primitive by a dense filling (sphere, capsule: exact formulas of
    their definition as a ball about a point / a segment; box, cylinder: samples)."""
    loc = X[:3, :3].T @ (c - X[:3, 3])
    if kind == cl.SPHERE:
        return np.linalg.norm(loc) - size[0]
    if kind == cl.CAPSULE:
        z = np.linspace(-size[1], size[1], 20001)
        seg = np.column_stack([np.zeros_like(z), np.zeros_like(z), z])
        return np.min(np.linalg.norm(seg - loc, axis=1)) - size[0]
    S = _solid_samples(kind, size)
    if kind == cl.BOX:
        inside = np.all(np.abs(loc) <= size)
    else:
        inside = np.hypot(loc[0], loc[1]) <= size[0] and abs(loc[2]) <= size[1]
    if not inside:
        return np.min(np.linalg.norm(S - loc, axis=1))
    # inside: depth = distance to the nearest boundary point (samples on the surface)
    if kind == cl.BOX:
        return -np.min(size - np.abs(loc))
    return -min(size[0] - np.hypot(loc[0], loc[1]), size[1] - abs(loc[2]))


@pytest.mark.parametrize("kind", [cl.SPHERE, cl.CAPSULE, cl.BOX, cl.CYLINDER])
def test_closest_points_match_a_dense_filling(kind):
    rng = np.random.default_rng(kind)
    for _ in range(40):
        X = _random_pose(rng)
        size = {cl.SPHERE: (0.05, 0, 0), cl.CAPSULE: (0.04, 0.1, 0), cl.BOX: (0.12, 0.08, 0.01),
                cl.CYLINDER: (0.04, 0.045, 0)}[kind]
        size = np.array(size, float)
        c = X[:3, 3] + rng.normal(scale=0.12, size=3)
        d, p, n = cl.closest_points(np.array([kind]), X[None], size[None], c[None])
        tol = 2e-3 if kind in (cl.BOX, cl.CYLINDER) else 1e-5  # the filling's spacing
        assert d[0] == pytest.approx(_brute_distance(kind, X, size, c), abs=tol)
        assert np.linalg.norm(n[0]) == pytest.approx(1.0)
        # the witness point is on the surface at distance |d| from c, along n
        assert np.linalg.norm(p[0] - c) == pytest.approx(abs(d[0]), abs=1e-9)
        if d[0] > 1e-9:
            assert np.allclose((p[0] - c) / np.linalg.norm(p[0] - c), n[0])
        # moving the primitive along n increases the distance (first order)
        Xs = X.copy()
        Xs[:3, 3] += 1e-5 * n[0]
        d2, _, _ = cl.closest_points(np.array([kind]), Xs[None], size[None], c[None])
        assert d2[0] - d[0] == pytest.approx(1e-5, rel=1e-3)


@pytest.fixture(scope="module")
def primitives():
    from pmaf_drake.scene import robot_collision_primitives

    return robot_collision_primitives(START_Q[:7], START_Q[7:])


def test_primitives_follow_drakes_geometry_at_other_joints(primitives):
    """The primitives, attached to DualArmKinematics' frames at the start joints, sit where Drake
    puts each arm geometry at random joints (an independent kinematics: the plant's)."""
    from pydrake.systems.framework import DiagramBuilder

    from pmaf_drake.scene import add_dual_panda_scene, add_plant
    from pmaf_drake.systems.monitors import plant_proximity_geometries

    builder = DiagramBuilder()
    plant, sg = add_plant(builder)
    h = add_dual_panda_scene(plant, tuple(START_Q[:7]), tuple(START_Q[7:]))
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pc = plant.GetMyContextFromRoot(ctx)
    ins = sg.model_inspector()
    geoms = plant_proximity_geometries(plant, ins, [h.left, h.right, h.tray, h.cup])
    assert len(geoms) == len(primitives.names) == 36
    guard = cl.ClearanceGuard(primitives)
    rng = np.random.default_rng(3)
    arm_rows = [i for i, n in enumerate(primitives.names) if "panda" in n]
    assert len(arm_rows) == 26
    for _ in range(3):
        q = QMIN + rng.uniform(0.05, 0.95, 14) * (QMAX - QMIN)
        plant.SetPositions(pc, h.left, q[:7])
        plant.SetPositions(pc, h.right, q[7:])
        XW = guard.world_poses(q)
        for i in arm_rows:
            g = geoms[i]
            body = plant.GetBodyFromFrameId(ins.GetFrameId(g))
            X = (plant.EvalBodyPoseInWorld(pc, body) @ ins.GetPoseInFrame(g)).GetAsMatrix4()
            assert np.allclose(XW[i], X, atol=1e-9), primitives.names[i]
    # the tray and the cup at the start joints (held by the right hand)
    plant.SetPositions(pc, h.left, START_Q[:7])
    plant.SetPositions(pc, h.right, START_Q[7:])
    XW = guard.world_poses(START_Q)
    for i, name in enumerate(primitives.names):
        if name.startswith(("tray", "cup")):
            body = plant.GetBodyFromFrameId(ins.GetFrameId(geoms[i]))
            X = (plant.EvalBodyPoseInWorld(pc, body) @ ins.GetPoseInFrame(geoms[i])).GetAsMatrix4()
            assert np.allclose(XW[i], X, atol=1e-9), name


def test_rows_are_the_distance_gradient(primitives):
    """nᵀ J(p) of the closest point equals the finite-difference gradient of the pair's distance."""
    guard = cl.ClearanceGuard(primitives)
    XW = guard.world_poses(START_Q)
    names = primitives.names
    for target in ("left_panda/panda_link4", "right_panda/panda_link6", "tray/tray", "cup/cup"):
        i = names.index(target)
        c = XW[i, :3, 3] + np.array([0.0, 0.07, 0.12])
        r_obs = 0.03
        guard.world_poses(START_Q)
        d, p, n = cl.closest_points(primitives.kind[[i]], XW[[i]], primitives.size[[i]], c[None])
        row = guard.point_rows(np.array([i]), p, n)[0]
        h = 1e-6
        fd = np.empty(14)
        for j in range(14):
            dq = np.zeros(14)
            dq[j] = h
            fd[j] = (guard.distances(START_Q + dq, [c], [r_obs])[i, 0]
                     - guard.distances(START_Q - dq, [c], [r_obs])[i, 0]) / (2 * h)
        assert np.allclose(row, fd, atol=1e-5), target
        assert np.abs(row).max() > 1e-3  # the shape does move with the joints


def test_min_norm_inequality_satisfies_kkt():
    rng = np.random.default_rng(0)
    for _ in range(50):
        m, n = rng.integers(1, 6), 8
        G = rng.normal(size=(m, n))
        h = rng.normal(size=m)
        w, ok = cl.min_norm_inequality(G, h, damping=1e-12)
        assert ok
        assert np.all(G @ w >= h - 1e-6)
        # w = Gᵀλ with λ ≥ 0 and λ_i > 0 only on rows that hold with equality
        lam, *_ = np.linalg.lstsq(G.T, w, rcond=None)
        assert np.allclose(G.T @ lam, w, atol=1e-8)
        assert np.all(lam >= -1e-6)
        assert np.all((lam < 1e-6) | (np.abs(G @ w - h) < 1e-6))
        # and nothing shorter is feasible: random feasible points are no shorter
        for _ in range(20):
            z = w + rng.normal(scale=0.3, size=n)
            if np.all(G @ z >= h):
                assert z @ z >= w @ w - 1e-9
    w, ok = cl.min_norm_inequality(np.array([[1.0, 0.0]]), np.array([-1.0]))
    assert ok and not w.any()  # an inactive row: no change


def _start_absolute():
    from pmaf_drake.control.kinematics import fk_points

    pl, pr, _, _ = fk_points(START_Q)
    return 0.5 * (pl + pr)


def _obstacle(c, r, v=(0.0, 0.0, 0.0)):
    return np.r_[c, [r, r, r], v, 1.0]


def test_filter_keeps_the_barrier_the_held_rows_and_far_cases(primitives):
    guard = cl.ClearanceGuard(primitives, clearance=0.01, activation=0.12, gain=2.0)
    T = 0.001
    pa = _start_absolute()
    # far: nothing changes, bit for bit
    qd = np.linspace(-0.2, 0.2, 14)
    far = np.array([_obstacle(pa + [0.0, 0.0, 0.6], 0.1)])
    out, nb = guard.filter(START_Q, qd, far, QMIN, QMAX, T)
    assert nb == 0 and np.array_equal(out, qd)
    # a sphere falling onto the tray at 0.1 m/s, 3 cm above its clearance: the allowed approach is
    # 2 * 0.03 = 0.06 m/s, so the guard must lift the tray by at least 4 cm/s
    obs = np.array([_obstacle(pa + [0.0, 0.0, 0.25], 0.05, (0.0, 0.0, -0.1))])
    obs[0, 2] -= guard.distances(START_Q, obs[:, :3], obs[:, 3]).min() - 0.04  # 3 cm above d_s
    d0 = guard.distances(START_Q, obs[:, :3], obs[:, 3]).min()
    assert d0 == pytest.approx(0.04, abs=1e-3)
    out, nb = guard.filter(START_Q, np.zeros(14), obs, QMIN, QMAX, T)
    assert nb >= 1
    E = cl.held_rows(_kin_at(START_Q))
    assert np.allclose(E @ out, 0.0, atol=1e-9)  # relative pose and tilt rates untouched
    # the barrier holds for every pair to first order: ḋ from a small step along q̇'
    eps = 1e-6
    D0 = guard.distances(START_Q, obs[:, :3], obs[:, 3])
    D1 = guard.distances(START_Q + eps * out, obs[:, :3] + eps * obs[:, 6:9], obs[:, 3])
    ddot = (D1 - D0) / eps
    near = D0 < 0.12
    assert np.all(ddot[near] >= -2.0 * (D0[near] - 0.01) - 1e-4)
    # the smallest change: the nearest pair approaches exactly at the allowed rate (it would at the
    # obstacle's 0.1 m/s with the arms at rest)
    assert ddot[near].min() == pytest.approx(-2.0 * (d0 - 0.01), abs=1e-4)
    D1r = guard.distances(START_Q, obs[:, :3] + eps * obs[:, 6:9], obs[:, 3])
    assert ((D1r - D0) / eps)[near].min() == pytest.approx(-0.1, abs=1e-4)


def _kin_at(q):
    from pmaf_drake.control.kinematics import DualArmKinematics

    k = DualArmKinematics()
    k.evaluate(q)
    return k


def test_filter_respects_joint_limits_and_speed(primitives):
    guard = cl.ClearanceGuard(primitives, max_speed=2.0)
    pa = _start_absolute()
    obs = np.array([_obstacle(pa + [0.0, 0.0, 0.2], 0.05, (0.0, 0.0, -1.5))])  # far too fast to escape
    q = START_Q.copy()
    pa_obs = np.array([_obstacle(pa + [0.0, 0.0, 0.2], 0.05, (0.0, 0.0, -0.2))])
    free, nb = guard.filter(q, np.zeros(14), pa_obs, QMIN, QMAX, 0.001)
    assert nb >= 1 and guard.last["feasible"]
    # the joints that the free escape moves up, 0.1 mrad below an upper limit: they stay inside
    up = np.argsort(-free)[:2]
    assert free[up].min() > 0.01
    qmax = QMAX.copy()
    qmax[up] = q[up] + 1e-4
    out, nb = guard.filter(q, np.zeros(14), pa_obs, QMIN, qmax, 0.001)
    assert nb >= 1 and guard.last["feasible"]
    assert np.all(q + out * 0.001 <= qmax + 1e-6)  # within the damping residual
    assert not np.allclose(out, free)
    out, nb = guard.filter(q, np.zeros(14), obs, QMIN, QMAX, 0.001)
    assert np.max(np.abs(out)) <= 2.0 + 1e-9
    assert guard.last["feasible"] is False  # it could not fully serve the pair, and says so


def test_controller_system_guard_port_and_errors():
    from pmaf_drake.errors import ScenarioError, SensorError
    from pmaf_drake.scenario import load_scenario
    from pmaf_drake.systems.controller import CostpController

    with pytest.raises(ScenarioError, match="clearance_activation"):
        load_scenario(name="dual_arm_dyn_1", text="{controller: {clearance_guard: true, clearance_activation: 0.005}}")
    with pytest.raises(ScenarioError, match="clearance_gain"):
        load_scenario(name="dual_arm_dyn_1", text="{controller: {clearance_gain: 0}}")
    from pmaf_drake.control.config import ControllerConfig

    from pmaf_drake.scene import guard_primitives

    with pytest.raises(ValueError, match="guard_primitives"):  # no shapes to guard
        CostpController(ControllerConfig(clearance_guard=True))
    plain = CostpController(load_scenario(name="dual_arm_dyn_1", text="{controller: {clearance_guard: false}}").controller)
    assert not plain.HasInputPort("obstacles")
    sc = load_scenario(name="dual_arm_dyn_1", text="{controller: {clearance_guard: true}}")
    ctrl = CostpController(sc.controller, v_max=sc.planner.v_max,
                           guard_primitives=guard_primitives(sc.robot, sc.controller, sc.planner.agent_radius),
                           n_obstacles=len(sc.obstacles))
    assert ctrl.landing_core.guard is ctrl.core.guard
    port = ctrl.GetInputPort("obstacles")
    assert port.size() == 10 * len(sc.obstacles)
    ctx = ctrl.CreateDefaultContext()
    x0 = np.r_[START_Q[:7], np.zeros(7)], np.r_[START_Q[7:], np.zeros(7)]
    ctrl.GetInputPort("left_state").FixValue(ctx, x0[0])
    ctrl.GetInputPort("right_state").FixValue(ctx, x0[1])
    pa = _start_absolute()
    ctrl.GetInputPort("reference").FixValue(ctx, np.r_[pa, np.zeros(3)])
    ctrl.GetInputPort("d_min").FixValue(ctx, [0.05])
    obs = np.zeros((len(sc.obstacles), 10))
    obs[0] = _obstacle(pa + [0.0, 0.0, 0.2], 0.05, (0.0, 0.0, -0.2))
    port.FixValue(ctx, obs.reshape(-1))
    ctrl.initialize_context(ctx)
    ctx.SetDiscreteState(ctrl.EvalUniquePeriodicDiscreteUpdate(ctx))  # one 1 ms step
    rec = ctrl.guard_record(ctx)
    assert rec["bound_steps"] == 1 and 0.0 < rec["min_distance_m"] < 0.12
    stack = ctrl.GetOutputPort("task_stack").Eval(ctx)
    assert stack[0]["name"] == "relative_pose"
    assert stack[1] == {"name": "clearance_guard", "error": pytest.approx(rec["min_distance_m"]),
                        "activation": 1.0, "active": True}
    q_cmd = ctrl.GetOutputPort("joint_positions").Eval(ctx)
    assert np.linalg.norm(q_cmd - START_Q) > 0  # the guard moved the arms away
    obs[0, 0] = math.nan
    port.FixValue(ctx, obs.reshape(-1))
    with pytest.raises(SensorError, match="obstacles input"):
        ctrl.EvalUniquePeriodicDiscreteUpdate(ctx)


def test_compiled_filter_equals_numpy(primitives):
    """The compiled filter (clearance_kernel.py) against the numpy reference on random joints and
    obstacles about the robot, approaching and receding, some at joint limits."""
    ref = cl.ClearanceGuard(primitives, backend="numpy")
    fast = cl.ClearanceGuard(primitives, backend="numba")
    assert fast.backend == "numba"
    rng = np.random.default_rng(7)
    bound = 0
    for trial in range(60):
        q = START_Q + rng.normal(scale=0.15, size=14)
        q = np.clip(q, QMIN + 1e-3, QMAX - 1e-3)
        qd = rng.normal(scale=0.3, size=14)
        XW = ref.world_poses(q)
        obs = []
        for _ in range(rng.integers(1, 4)):
            i = rng.integers(len(primitives.names))
            c = XW[i, :3, 3] + rng.normal(scale=0.12, size=3)
            obs.append(_obstacle(c, rng.uniform(0.03, 0.12), rng.normal(scale=0.1, size=3)))
        obs.append(np.r_[np.zeros(9), 0.0])  # an absent obstacle
        qmax = QMAX.copy()
        if trial % 3 == 0:
            j = rng.integers(14)
            qmax[j] = q[j] + 1e-4  # a joint 0.1 mrad below its upper limit
        a, na = ref.filter(q, qd, np.array(obs), QMIN, qmax, 0.001)
        b, nb = fast.filter(q, qd, np.array(obs), QMIN, qmax, 0.001)
        assert na == nb
        assert np.allclose(a, b, atol=1e-7, rtol=0), (trial, np.abs(a - b).max())
        for key in ("pairs", "primitive", "obstacle"):
            assert ref.last[key] == fast.last[key]
        assert ref.last["d_min"] == pytest.approx(fast.last["d_min"], abs=1e-12)
        bound += na > 0
    assert bound >= 15  # the comparison covers the corrected case, not only the far one


@pytest.mark.parametrize("reset", [False, True])
def test_apply_guard_integrates_again_and_optionally_resets_the_tray_velocity(primitives, reset):
    from pmaf_drake.control.config import ControllerConfig
    from pmaf_drake.control.costp import CostpCore

    cfg = ControllerConfig(clearance_guard=True, guard_resets_tray_velocity=reset)
    core = CostpCore(cfg, primitives=primitives)
    x = core.new_state()
    core.initialize(x, START_Q)
    S = core.layout
    pa = _start_absolute()
    for _ in range(50):  # let the reference pull the tray upwards at speed
        core.step(x, pa + np.array([0.0, 0.0, 0.3]), 0.05)
    q_before = x[S.q].copy()
    core.step(x, pa + np.array([0.0, 0.0, 0.3]), 0.05)
    v_task = x[S.v_abs_prev].copy()
    qd_stack = x[S.qd].copy()
    # an obstacle above the cup falling at 5 cm/s, 2 cm beyond the clearance (allowed approach
    # 4 cm/s): the guard must move the tray down, against the reference
    guard = core.guard
    top = np.array([_obstacle(pa + [0.0, 0.0, 0.3], 0.05, (0.0, 0.0, -0.05))])
    top[0, 2] -= guard.distances(q_before, top[:, :3], top[:, 3]).min() - 0.03
    n = core.apply_guard(x, q_before, top)
    assert n >= 1
    assert not np.allclose(x[S.qd], qd_stack)
    assert np.allclose(x[S.q], q_before + x[S.qd] * core.T)   # integrated again from q_before
    from pmaf_drake.control.kinematics import DualArmKinematics

    k = DualArmKinematics()
    k.evaluate(x[S.q])
    assert np.allclose(x[S.p_abs], 0.5 * (k.p[0] + k.p[1]))   # outputs follow the new joints
    v_real = 0.5 * (k.Jv @ x[S.qd])
    if reset:
        assert np.allclose(x[S.v_abs_prev], v_real)
    else:
        assert np.array_equal(x[S.v_abs_prev], v_task)
    assert v_real[2] < min(v_task[2], 0.0)  # the guard moved the tray down, away from the obstacle


def test_guard_speed_benchmark_runs_its_two_cases():
    """The benchmark's cases are what it says: nothing bound far away, the barrier bound near."""
    from pmaf_drake.benchmark.guard_speed import bench

    t0 = time.perf_counter()
    out = bench(calls=3)
    outer_us = 1e6 * (time.perf_counter() - t0)
    assert out["far/numpy"]["bound_pairs"] == 0 and out["near/numpy"]["bound_pairs"] >= 1
    assert set(out) == {"far/numpy", "far/numba", "near/numpy", "near/numba"}
    # three timed calls of every case fit inside the call that timed them
    assert sum(3 * v["median"] for v in out.values()) <= outer_us
    assert all(0 < v["median"] <= v["p99"] for v in out.values())


def test_control_sphere_only_guard_keeps_the_ball_and_ignores_the_body():
    """`clearance_shapes: control_sphere`: the guard's one shape is the paper's control sphere (the
    planner's agent_radius about the hands' midpoint); a sphere falling on it is held off at the
    barrier's rate, one approaching an elbow is left alone (the whole-body guard binds on it)."""
    from pmaf_drake.errors import ScenarioError
    from pmaf_drake.scenario import load_scenario
    from pmaf_drake.scene import guard_primitives

    text = "{controller: {clearance_guard: true, clearance_shapes: control_sphere}}"
    sc = load_scenario(name="dual_arm_dyn_1", text=text)
    prim = guard_primitives(sc.robot, sc.controller, sc.planner.agent_radius)
    assert prim.names == ["control_sphere"] and prim.kind.tolist() == [cl.SPHERE]
    assert prim.size[0, 0] == sc.planner.agent_radius
    sc_full = load_scenario(name="dual_arm_dyn_1", text="{controller: {clearance_guard: true}}")
    full = guard_primitives(sc_full.robot, sc_full.controller, sc_full.planner.agent_radius)
    assert len(full.names) > 10 and "control_sphere" in full.names
    one = cl.ClearanceGuard(prim, clearance=0.01, activation=0.25, gain=2.0)
    whole = cl.ClearanceGuard(full, clearance=0.01, activation=0.25, gain=2.0)
    pa = _start_absolute()
    # the ball's centre is the hands' midpoint: a point obstacle 0.2 m above it is 0.15 m from the ball
    up = np.array([_obstacle(pa + [0.0, 0.0, 0.2 + 1e-9], 1e-9)])
    assert one.distances(START_Q, up[:, :3], up[:, 3])[0] == pytest.approx(0.2 - sc.planner.agent_radius, abs=1e-6)
    # falling at 0.5 m/s, 4 cm above the clearance: allowed 0.08 m/s, so the guard lifts the ball
    fall = np.array([_obstacle(pa + [0.0, 0.0, 0.05 + 0.05 + 0.05], 0.05, (0.0, 0.0, -0.5))])
    out, nb = one.filter(START_Q, np.zeros(14), fall, QMIN, QMAX, 0.001)
    assert nb == 1
    eps = 1e-6
    D0 = one.distances(START_Q, fall[:, :3], fall[:, 3])
    D1 = one.distances(START_Q + eps * out, fall[:, :3] + eps * fall[:, 6:9], fall[:, 3])
    # at the allowed rate (not the obstacle's 0.5 m/s), within the QP's damping (1e-4 on a row of
    # small norm: one row through the ball's 3 translational directions only)
    assert (D1 - D0)[0] / eps == pytest.approx(-2.0 * (D0[0] - 0.01), rel=0.01)
    # an obstacle coming at the left elbow (link 4), far from the ball: only the whole body binds
    i4 = full.names.index(next(n for n in full.names if n.startswith("left_panda") and n.endswith("link4")))
    c4 = whole.world_poses(START_Q)[i4][:3, 3]
    elbow = np.array([_obstacle(c4 + [0.0, 0.0, 0.2], 0.05, (0.0, 0.0, -0.5))])
    assert one.distances(START_Q, elbow[:, :3], elbow[:, 3])[0] > 0.25
    out1, nb1 = one.filter(START_Q, np.zeros(14), elbow, QMIN, QMAX, 0.001)
    assert nb1 == 0 and np.array_equal(out1, np.zeros(14))
    _, nbw = whole.filter(START_Q, np.zeros(14), elbow, QMIN, QMAX, 0.001)
    assert nbw >= 1
    with pytest.raises(ScenarioError, match="clearance_shapes"):
        load_scenario(name="dual_arm_dyn_1", text="{controller: {clearance_shapes: hands}}")
    with pytest.raises(ScenarioError, match="clearance_shapes.*clearance_control_sphere"):
        load_scenario(name="dual_arm_dyn_1",
                      text="{controller: {clearance_shapes: control_sphere, clearance_control_sphere: false}}")
