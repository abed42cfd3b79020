"""Constant-velocity Kalman filter (pure numpy), checked against an independent 1-D filter."""
from __future__ import annotations

import numpy as np
import pytest

from pmaf_drake.perception.kalman import ConstantVelocityTracker, TrackState

DT = 1.0 / 30.0


def _run(tracker, times, truth, sigma, seen=None, seed=0):
    """Feed noisy measurements of ``truth(t)`` (n, 3); returns states after each step."""
    rng = np.random.default_rng(seed)
    n = truth(0.0).shape[0]
    s = TrackState.empty(n)
    R = np.tile(sigma**2 * np.eye(3), (n, 1, 1))
    out = []
    for k, t in enumerate(times):
        z = truth(t) + sigma * rng.standard_normal((n, 3))
        mask = np.ones(n, bool) if seen is None else seen(t)
        s, _ = tracker.step(s, t, mask, z, R)
        out.append(s)
    return out


def test_one_step_matches_textbook_1d_filter():
    """Per axis with isotropic R, the 6-D filter equals three independent 2-state filters."""
    q, v0, r = 0.2**2, 0.3, 0.004
    tr = ConstantVelocityTracker(process_noise_accel=0.2, initial_velocity_std=v0, stale_after_s=5,
                                 gate_sigma=0)
    zs = [np.array([[0.1, -0.2, 0.5]]), np.array([[0.104, -0.199, 0.507]]),
          np.array([[0.109, -0.197, 0.513]])]
    ts = [0.0, 0.05, 0.12]
    s = TrackState.empty(1)
    for t, z in zip(ts, zs):
        s, _ = tr.step(s, t, [True], z, (r**2 * np.eye(3))[None])
    # Independent scalar-by-scalar implementation (textbook formulas).
    for axis in range(3):
        x = np.array([zs[0][0, axis], 0.0])
        P = np.diag([r**2, v0**2])
        for k in (1, 2):
            dt = ts[k] - ts[k - 1]
            F = np.array([[1, dt], [0, 1]])
            Q = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
            x = F @ x
            P = F @ P @ F.T + Q
            S = P[0, 0] + r**2
            Kg = P[:, 0] / S
            x = x + Kg * (zs[k][0, axis] - x[0])
            P = P - np.outer(Kg, P[0, :])
        np.testing.assert_allclose(s.x[0, [axis, 3 + axis]], x, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(s.P[0][np.ix_([axis, 3 + axis], [axis, 3 + axis])], P,
                                   rtol=1e-8, atol=1e-14)


def test_velocity_on_constant_velocity_track():
    v = np.array([[0.0, 0.0, 0.04], [-0.1, 0.0, 0.08]])
    c0 = np.array([[-0.2, 0.0, 0.9], [1.1, 0.0, 0.1]])
    tr = ConstantVelocityTracker(process_noise_accel=0.02, stale_after_s=1.0)
    times = np.arange(0, 6.0, DT)
    states = _run(tr, times, lambda t: c0 + v * t, sigma=0.002)
    late = [s for s, t in zip(states, times) if t > 2.0]
    verr = np.array([np.linalg.norm(s.x[:, 3:] - v, axis=1) for s in late])
    perr = np.array([np.linalg.norm(s.x[:, :3] - (c0 + v * s.t_state), axis=1) for s in late])
    assert np.median(verr) < 0.01, np.median(verr)
    assert np.median(perr) < 0.002  # better than a single 2 mm-per-axis measurement (3.5 mm)
    # Extrapolated output between frames follows the line.
    pos, vel, valid, age, pstd, vstd = tr.outputs(states[-1], states[-1].t_state + 0.02)
    np.testing.assert_allclose(pos, c0 + v * (states[-1].t_state + 0.02), atol=0.005)
    assert valid.all() and np.allclose(age, 0.02)
    assert np.all(pstd < 0.004) and np.all(vstd < 0.02)


def test_dropout_of_half_a_second_is_bridged_without_jump():
    v = np.array([[0.05, 0.0, 0.1]])
    c0 = np.array([[0.0, 0.0, 0.4]])
    truth = lambda t: c0 + v * t  # noqa: E731
    tr = ConstantVelocityTracker(process_noise_accel=0.02, stale_after_s=1.0)
    gap = (3.0, 3.5)
    s = TrackState.empty(1)
    rng = np.random.default_rng(3)
    R = (0.002**2 * np.eye(3))[None]
    outputs, stds = [], []
    for t in np.arange(0, 5.0, DT):
        if not gap[0] <= t < gap[1]:
            s, _ = tr.step(s, t, [True], truth(t) + 0.002 * rng.standard_normal((1, 3)), R)
        pos, _, valid, age, pstd, _ = tr.outputs(s, t)
        outputs.append((t, pos[0].copy(), bool(valid[0]), age[0]))
        stds.append(pstd[0])
    t_arr = np.array([o[0] for o in outputs])
    pos = np.array([o[1] for o in outputs])
    err = np.linalg.norm(pos - (c0 + v * t_arr[:, None]), axis=1)
    in_gap = (t_arr >= gap[0]) & (t_arr < gap[1])
    assert all(o[2] for o in outputs[30:])  # valid throughout (0.5 s < stale_after_s)
    # Holding the last position would be off by |v| 0.5 s = 56 mm at the end of the gap.
    assert err[in_gap].max() < 0.01, err[in_gap].max()
    # No jump when the marker comes back: the step of the output is the motion of one frame.
    k = np.flatnonzero(t_arr >= gap[1])[0]
    step = np.linalg.norm(pos[k] - pos[k - 1])
    assert step < np.linalg.norm(v) * DT + 0.003, step
    # Uncertainty grew during the gap and shrank after.
    stds = np.array(stds)
    assert stds[k - 1] > 1.5 * stds[np.flatnonzero(in_gap)[0] - 1]
    assert stds[k + 5] < stds[k - 1]
    # Last frame before the gap at 3.0 - DT, last output in the gap at 3.5 - DT.
    assert max(o[3] for o in outputs) == pytest.approx(0.5, abs=1e-6)


def test_stale_then_reacquired_and_late_appearance():
    tr = ConstantVelocityTracker(process_noise_accel=0.05, stale_after_s=0.5)
    s = TrackState.empty(2)
    R = np.tile(1e-6 * np.eye(3), (2, 1, 1))
    z = np.array([[0.0, 0.0, 0.5], [1.0, 0.0, 0.5]])
    # Obstacle 1 is not there yet.
    s, rep = tr.step(s, 0.0, [True, False], z, R)
    assert rep.initialized.tolist() == [True, False]
    pos, vel, valid, age, pstd, vstd = tr.outputs(s, 0.0)
    assert valid.tolist() == [True, False] and np.isinf(age[1]) and np.isinf(pstd[1])
    np.testing.assert_allclose(vel[0], 0.0)  # initialised at rest
    # Not seen for 0.6 s → stale (valid 0), but still predicted.
    for t in np.arange(DT, 0.6, DT):
        s, _ = tr.step(s, t, [False, False], z, R)
    assert tr.outputs(s, 0.6)[2].tolist() == [False, False]
    # Both seen at 0.7 s: 0 re-initialised (stale), 1 initialised for the first time.
    z2 = np.array([[0.3, 0.0, 0.5], [1.0, 0.1, 0.5]])
    s, rep = tr.step(s, 0.7, [True, True], z2, R)
    assert rep.initialized.tolist() == [True, True]
    pos, _, valid, age, _, _ = tr.outputs(s, 0.7)
    np.testing.assert_allclose(pos, z2, atol=1e-12)
    assert valid.all() and np.allclose(age, 0.0)


def test_gate_rejects_outlier():
    tr = ConstantVelocityTracker(process_noise_accel=0.05, stale_after_s=1.0, gate_sigma=6.0)
    s = TrackState.empty(1)
    R = (0.002**2 * np.eye(3))[None]
    for t in np.arange(0, 1.0, DT):
        s, _ = tr.step(s, t, [True], np.array([[0.0, 0.0, 0.5]]), R)
    before = s.x.copy()
    s2, rep = tr.step(s, 1.0, [True], np.array([[0.0, 0.3, 0.5]]), R)
    assert rep.rejected.tolist() == [True] and not rep.updated[0]
    np.testing.assert_allclose(s2.x, before, atol=1e-6)
    assert s2.t_seen[0] == s.t_seen[0]


def test_state_vector_round_trip_and_errors():
    tr = ConstantVelocityTracker()
    s = TrackState.empty(3)
    s, _ = tr.step(s, 0.1, [True, False, True], np.ones((3, 3)), np.tile(np.eye(3) * 1e-6, (3, 1, 1)))
    v = s.to_vector()
    assert v.size == TrackState.vector_size(3) and np.all(np.isfinite(v))
    s2 = TrackState.from_vector(v, 3)
    np.testing.assert_array_equal(s2.x, s.x)
    np.testing.assert_array_equal(s2.P, s.P)
    np.testing.assert_array_equal(s2.t_seen, s.t_seen)  # -inf survives the round trip
    assert s2.initialized.tolist() == [True, False, True] and s2.t_state == s.t_state
    assert np.isinf(TrackState.from_vector(TrackState.empty(2).to_vector(), 2).t_state)
    with pytest.raises(ValueError, match="not finite"):
        tr.step(s, 0.2, [True, False, False], np.full((3, 3), np.nan), np.tile(np.eye(3), (3, 1, 1)))
    with pytest.raises(ValueError, match="backwards"):
        tr.predict(s, 0.0)
    with pytest.raises(ValueError, match="process_noise_accel"):
        ConstantVelocityTracker(process_noise_accel=-1)


def test_stale_obstacle_is_kept_inflated_by_default():
    """An occluded (stale) obstacle stays in the planner's list, grown by its uncertainty; 'drop' removes it."""
    from pmaf_drake.interfaces import unpack_obstacles
    from pmaf_drake.perception.config import PerceptionConfig
    from pmaf_drake.perception.kalman import TrackState
    from pmaf_drake.systems.perception import GroundTruthNoise
    from pmaf_drake.scenario import load_scenario

    scenario = load_scenario(name="dual_arm_dyn_1")
    outs = {}
    for policy in ("inflate", "drop"):
        cfg = PerceptionConfig(source="noisy_ground_truth", noise_std=0.0, dropout=0.0, stale_after_s=0.5,
                               stale_policy=policy, stale_inflation_sigma=2.0, stale_max_inflation_m=0.1)
        system = GroundTruthNoise(scenario.obstacles, cfg, scenario.seed)
        ctx = system.CreateDefaultContext()
        # A filter that saw every obstacle once at t = 0 and never again.
        tracker = system._tracker
        s = TrackState.empty(3)
        z = np.array([o.center for o in scenario.obstacles], float)
        s, _ = tracker.step(s, 0.0, np.ones(3, bool), z, np.tile(np.eye(3) * 1e-6, (3, 1, 1)))
        ctx.get_mutable_discrete_state(0).SetFromVector(s.to_vector())
        ctx.SetTime(2.0)  # long past stale_after_s
        outs[policy] = unpack_obstacles(system.GetOutputPort("obstacles").Eval(ctx))
    _, r_inf, _, valid_inf = outs["inflate"]
    _, r_drop, _, valid_drop = outs["drop"]
    assert valid_inf.all() and not valid_drop.any()
    radii = np.array([o.radii for o in scenario.obstacles])
    grown = r_inf - radii
    assert np.all(grown > 0.0) and np.all(grown <= 0.1 + 1e-12)
    np.testing.assert_allclose(r_drop, radii)


def test_output_is_extrapolated_to_the_query_time_not_the_capture_time():
    """Latency: between frames (and with a camera that delivers the previous frame) the output is
    the estimate at the query time, predicted with the estimated velocity."""
    v = np.array([[0.2, -0.1, 0.15]])
    c0 = np.array([[0.3, 0.1, 0.6]])
    tr = ConstantVelocityTracker()
    s = TrackState.empty(1)
    R = (1e-4**2 * np.eye(3))[None]
    for t in np.arange(0.0, 2.0, DT):
        s, _ = tr.step(s, t, [True], c0 + v * t, R)
    t_capture = s.t_state
    for delay in (0.01, 0.02, DT):  # within a frame, and a whole frame late
        t = t_capture + delay
        pos, vel = tr.outputs(s, t)[:2]
        np.testing.assert_allclose(vel, v, atol=1e-3)
        assert np.linalg.norm(pos - (c0 + v * t)) < 2e-4
        assert np.linalg.norm(pos - (c0 + v * t_capture)) > 0.5 * np.linalg.norm(v) * delay


def _camera_like_R():
    """Measurement covariance of a marker 2 m in front of the default camera (looking along -x):
    depth (x) 3 mm, lateral 0.5 mm."""
    return np.diag([0.003, 0.0005, 0.0005]) ** 2


def test_default_occlusion_inflation_matches_the_prediction_error():
    """With the default process noise, the 2-sigma inflation of an obstacle occluded for 4 s covers
    its actual prediction error yet stays a few cm: with 0.02 (the old default) it reached 19 cm
    after 4 s while the obstacle was 6 mm off (measured on dual_arm_dyn_3), closing a 7.5 cm gap."""
    from pmaf_drake.perception.config import PerceptionConfig

    v = np.array([[-0.05, 0.0, 0.0]])
    c0 = np.array([[0.2, 0.0, 0.6]])
    cfg = PerceptionConfig()
    tr = ConstantVelocityTracker.from_config(cfg)
    R = _camera_like_R()
    L = np.linalg.cholesky(R)
    covered, two_sigma_end = [], []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        s = TrackState.empty(1)
        for t in np.arange(0.0, 3.0, DT):
            s, _ = tr.step(s, t, [True], c0 + v * t + (L @ rng.standard_normal(3))[None], R[None])
        t_lost = s.t_state
        for t in np.arange(t_lost + DT, t_lost + 4.0 + 1e-9, DT):
            s, _ = tr.step(s, t, [False], np.zeros((1, 3)), R[None])
            pos, _, _, _, pstd, _ = tr.outputs(s, t)
            covered.append(np.linalg.norm(pos[0] - (c0[0] + v[0] * t)) <= cfg.stale_inflation_sigma * pstd[0])
        two_sigma_end.append(cfg.stale_inflation_sigma * pstd[0])
    assert np.mean(covered) > 0.95
    assert max(two_sigma_end) < 0.03, max(two_sigma_end)
    old = ConstantVelocityTracker(process_noise_accel=0.02)
    s_old = TrackState.empty(1)
    for t in np.arange(0.0, 3.0, DT):
        s_old, _ = old.step(s_old, t, [True], c0 + v * t, R[None])
    assert 2 * old.outputs(s_old, s_old.t_state + 4.0)[4][0] > 0.15


def test_change_of_velocity_reinitialises_after_consecutive_rejections():
    """The small process noise cannot follow an abrupt change of velocity: the gate rejects the
    measurements, and the third rejection in a row re-initialises the track (velocity covariance
    reset), so the estimate recovers within a few frames instead of going stale."""
    v1, v2 = np.array([0.05, 0.0, 0.0]), np.array([-0.25, 0.0, 0.1])
    c0 = np.array([0.0, 0.0, 0.6])
    t_turn = 2.0

    def truth(t):
        return c0 + v1 * t if t < t_turn else c0 + v1 * t_turn + v2 * (t - t_turn)

    R = _camera_like_R()
    L = np.linalg.cholesky(R)
    results = {}
    for reinit in (3, 0):
        tr = ConstantVelocityTracker(reinit_after_rejections=reinit)
        rng = np.random.default_rng(1)
        s = TrackState.empty(1)
        n_man, n_rej, errs = 0, 0, []
        for t in np.arange(0.0, 3.5, DT):
            s, rep = tr.step(s, t, [True], (truth(t) + L @ rng.standard_normal(3))[None], R[None])
            n_man += int(rep.manoeuvre[0])
            n_rej += int(rep.rejected[0])
            if t > t_turn + 0.5:
                pos, vel, valid = tr.outputs(s, t)[:3]
                errs.append((np.linalg.norm(pos[0] - truth(t)), np.linalg.norm(vel[0] - v2), valid[0]))
        results[reinit] = (n_man, n_rej, np.array(errs))
    n_man, n_rej, errs = results[3]
    assert n_man >= 1 and n_rej <= 2 * n_man + 2
    assert errs[:, 2].all()
    assert errs[:, 0].max() < 0.01 and np.median(errs[:, 1]) < 0.02
    # Without the rule the filter keeps rejecting the obstacle until it goes stale.
    assert results[0][1] > 20


def test_single_outliers_are_still_rejected_with_reinit():
    tr = ConstantVelocityTracker()
    s = TrackState.empty(1)
    R = (0.002**2 * np.eye(3))[None]
    for k, t in enumerate(np.arange(0, 2.0, DT)):
        z = np.array([[0.0, 0.3, 0.5]]) if k in (40, 41) else np.array([[0.0, 0.0, 0.5]])
        s, rep = tr.step(s, t, [True], z, R)
        assert not rep.manoeuvre[0]
        if k in (40, 41):
            assert rep.rejected[0] and s.rejections[0] == k - 39
    assert s.rejections[0] == 0
    np.testing.assert_allclose(s.x[0, :3], [0.0, 0.0, 0.5], atol=1e-3)
    v = s.to_vector()
    s.rejections[0] = 2
    assert TrackState.from_vector(s.to_vector(), 1).rejections.tolist() == [2]
    assert v.size == TrackState.vector_size(1)
    with pytest.raises(ValueError, match="reinit_after_rejections"):
        ConstantVelocityTracker(reinit_after_rejections=-1)
