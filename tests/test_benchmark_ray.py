"""The Ray path: a two-scene batch on a local Ray (``ray.init()`` with no address) gives the same rows
as a serial run; a hanging task is cancelled at its timeout (slow)."""
import time

import pytest

import ray  # in the test extra, so the Ray path is tested (issue 7)

from pmaf_drake.benchmark import batch  # noqa: E402
from pmaf_drake.benchmark.generator import generate_scenes  # noqa: E402
from pmaf_drake.scenario import load_scenario  # noqa: E402
from test_benchmark_batch import fake_run  # noqa: E402


def test_ray_local_two_scene_batch_matches_serial():
    """Real point-mass runs (1 s simulated) on a local Ray == the same runs serially."""
    tasks = batch.make_tasks(generate_scenes(2, seed=5), ["cfp"], "point_mass", overrides="{duration: 1.0}")
    rows = batch.run_tasks(tasks, workers=2, timeout_s=240.0, ray_address="local")
    assert not ray.is_initialized()  # shut down again
    serial = batch.run_tasks(tasks, workers=0)
    assert [r["status"] for r in rows] == ["ok", "ok"], [r.get("error") for r in rows]
    assert [batch.comparable(r) for r in rows] == [batch.comparable(r) for r in serial]
    assert rows[0]["scene"] == "gen_s5_000" and rows[0]["path_length_m"] > 0.05


@pytest.mark.slow
def test_ray_cancels_a_hanging_task():
    hang = load_scenario(name="dual_arm_dyn_1")
    hang.name = "hang_on_ray"
    tasks = batch.make_tasks(generate_scenes(1, seed=5) + [hang], ["cf"], "point_mass", run_fn=fake_run)
    t0 = time.monotonic()
    rows = batch.run_tasks(tasks, workers=1, timeout_s=60.0, ray_address="local")
    assert time.monotonic() - t0 < 240
    assert [r["status"] for r in rows] == ["ok", "timeout"]
    assert "Ray task cancelled" in rows[1]["error"]
