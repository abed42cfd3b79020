"""Perception benchmark: time per image, and estimation accuracy on the dyn1–dyn3 obstacle tracks.

    python -m pmaf_drake.benchmark.perception_speed speed [--frames 60]
    python -m pmaf_drake.benchmark.perception_speed accuracy [--scene dyn1] [--duration 20]

``speed``: renders the dyn1 obstacles (moving) with the default camera and times, per image, the
render alone (RgbdSensor colour output) and detection + pose + centre mapping; prints median/p99.
``accuracy``: simulates the obstacles of a dyn scene (the authors' tracks, docs/authors-code.md;
table slab included, no robots) with the camera and the ObstacleEstimator in the loop at 30 Hz and
prints the perception metrics (position error median/p95, velocity error after 1 s of tracking,
detection rate) and the real-time factor.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from pmaf_drake.perception.config import PerceptionConfig

# Authors' dynamic scenes (docs/authors-code.md): (centre, radius, velocity) of O1, O2, O3.
DYN_SCENES = {
    "dyn1": [((-0.2, 0, 0.9), 0.2, (0, 0, 0.04)), ((-0.2, 0, 0.3), 0.225, (0, 0, 0.04)),
             ((0.2, 0, -0.25), 0.1, (0, 0, 0.10))],
    "dyn2": [((-0.2, 0, 1.4), 0.2, (0, 0, -0.04)), ((-0.2, 0, 0.8), 0.225, (0, 0, -0.04)),
             ((0.2, 0, -0.4), 0.1, (0, 0, 0.10))],
    "dyn3": [((0.2, 0, 1.2), 0.2, (-0.05, 0, 0)), ((0.2, 0, 0.6), 0.225, (-0.05, 0, 0)),
             ((1.1, 0, 0.1), 0.1, (-0.10, 0, 0.08))],
}


def _scene_arrays(scene: str):
    obs = DYN_SCENES[scene]
    centers = np.array([o[0] for o in obs], float)
    radii = np.array([[o[1]] * 3 for o in obs], float)
    vel = np.array([o[2] for o in obs], float)
    return centers, radii, vel


def bench_speed(frames: int = 60, config: PerceptionConfig | None = None) -> dict:
    from pmaf_drake.perception.aruco import ObstacleMeasurer
    from pmaf_drake.sim.camera_scene import build_camera_scene

    config = config or PerceptionConfig(source="camera")
    centers, radii, vel = _scene_arrays("dyn1")
    diagram, parts = build_camera_scene(config, centers, radii, vel, with_estimator=False)
    context = diagram.CreateDefaultContext()
    cam = parts["camera"]
    cam_context = cam.GetMyContextFromRoot(context)
    port = cam.GetOutputPort("color_image")
    measurer = ObstacleMeasurer.from_config(parts["placements"], parts["X_WC"].GetAsMatrix4(),
                                            np.asarray(parts["info"].intrinsic_matrix()), config)
    port.Eval(cam_context)  # first render initialises VTK
    render, detect = [], []
    for k in range(frames):
        context.SetTime(5.0 + k / config.rate_hz)
        t0 = time.perf_counter()
        img = port.Eval(cam_context)
        t1 = time.perf_counter()
        measurer.measure(np.asarray(img.data))
        t2 = time.perf_counter()
        render.append(t1 - t0)
        detect.append(t2 - t1)
    r, d = np.array(render) * 1e3, np.array(detect) * 1e3
    tot = r + d
    return {name: {"median_ms": float(np.median(x)), "p99_ms": float(np.percentile(x, 99))}
            for name, x in (("render", r), ("detection_pose", d), ("render_plus_detection", tot))}


def bench_accuracy(scene: str = "dyn1", duration: float = 20.0,
                   config: PerceptionConfig | None = None, series: dict | None = None) -> dict:
    """Run the accuracy benchmark; if ``series`` is a dict it receives the sampled time series."""
    from pydrake.systems.analysis import Simulator

    from pmaf_drake.interfaces import unpack_obstacles
    from pmaf_drake.perception.metrics import perception_metrics
    from pmaf_drake.sim.camera_scene import build_camera_scene

    config = config or PerceptionConfig(source="camera")
    centers, radii, vel = _scene_arrays(scene)
    diagram, parts = build_camera_scene(config, centers, radii, vel, with_estimator=True)
    est = parts["estimator"]
    src = parts["source"]
    context = diagram.CreateDefaultContext()
    sim = Simulator(diagram, context)
    est_ctx = est.GetMyContextFromRoot(context)
    period = 1.0 / config.rate_hz
    rows = []
    sim.Initialize()
    t_wall = time.perf_counter()
    k = 0
    while k * period <= duration + 1e-9:
        sim.AdvanceTo(k * period)
        t = context.get_time()
        c_est, _, v_est, valid = unpack_obstacles(est.GetOutputPort("obstacles").Eval(est_ctx))
        detected = est.GetOutputPort("detected").Eval(est_ctx) > 0.5
        c_true, v_true, started = src.true_state(t)
        rows.append((t, c_true, v_true, started, c_est.copy(), v_est.copy(), valid.copy(), detected))
        k += 1
    wall = time.perf_counter() - t_wall
    t = np.array([r[0] for r in rows])
    # Present = started and the whole marker above the table top (z = 0.07): below it the table
    # hides the marker, which must not count against the detection rate.
    tc = np.array([r[1] for r in rows])
    present = np.array([r[3] for r in rows]) & (tc[:, :, 2] > 0.07 + 0.5 * config.marker_size)
    m = perception_metrics(tc, np.array([r[2] for r in rows]), np.array([r[4] for r in rows]),
                           np.array([r[5] for r in rows]), np.array([r[7] for r in rows]), t,
                           present, np.array([r[6] for r in rows]))
    if series is not None:
        series.update(t=t, true_c=tc, true_v=np.array([r[2] for r in rows]), present=present,
                      est_c=np.array([r[4] for r in rows]), est_v=np.array([r[5] for r in rows]),
                      est_valid=np.array([r[6] for r in rows]), detected=np.array([r[7] for r in rows]))
    m["real_time_factor"] = duration / wall
    m["scene"] = scene
    m["duration_s"] = duration
    return m


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("speed")
    s.add_argument("--frames", type=int, default=60)
    a = sub.add_parser("accuracy")
    a.add_argument("--scene", choices=sorted(DYN_SCENES), default="dyn1")
    a.add_argument("--duration", type=float, default=20.0)
    args = ap.parse_args(argv)
    if args.cmd == "speed":
        print(json.dumps(bench_speed(args.frames), indent=2))
    else:
        print(json.dumps(bench_accuracy(args.scene, args.duration), indent=2))


if __name__ == "__main__":
    main()
