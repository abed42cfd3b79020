"""What a user sees in Meshcat, checked in a real browser (headless Chromium): the view every run
starts with shows both robots, the tray, the cup, the goal and every obstacle, none hidden behind
another or under the heads-up panel; the point-mass replay shows the obstacles.

How: the run's own view (station.add_visualizers, its camera and panel) is drawn, then each object
is given a colour of its own (the left arm red, the right arm blue, the tray green, the cup
yellow, the goal magenta, the obstacles cyan and opaque, the table grey, the panel black, the
planner's paths hidden), the page is screenshotted and its pixels are counted by hue. Where each
obstacle and the goal land in the picture is asked of the browser's own camera (three.js
``Vector3.project``), not computed here.

Slow (``--runslow``): a screenshot takes 10-40 s on a loaded 2-core machine. Skipped, saying so,
only when Chromium is missing (``apt-get install -y chromium``).
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from pmaf_drake.tools.browser import Chromium, find_chromium, seek_replay_js

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(find_chromium() is None,
                                 reason="headless Chromium is not installed (apt-get install -y chromium)")]

WIDTH, HEIGHT = 1280, 800
# identification colours (RGB 0-1) and the OpenCV hue (0-180) each is found at
# (dark enough that Meshcat's lights do not wash them out to pastel)
COLOURS = {"left_panda": ((0.6, 0, 0), 0), "right_panda": ((0, 0, 0.6), 120), "tray": ((0, 0.5, 0), 60),
           "cup": ((0.55, 0.55, 0), 30), "goal": ((0.6, 0, 0.6), 150), "obstacle": ((0, 0.5, 0.5), 90)}
# The least share of the picture each must cover: the arms and the tray are what the scene is about
# (Meshcat's own default view showed the tray as a few pixels and one arm behind the other).
MIN_SHARE = {"left_panda": 0.015, "right_panda": 0.015, "tray": 0.004, "cup": 0.0008, "goal": 0.00015}
# The least share of each obstacle's projected disc (and of the goal marker's) that must be seen.
MIN_DISC_SHARE = 0.10

PROJECT_JS = """(() => {
  const THREE = MeshCat.THREE;
  viewer.scene.updateMatrixWorld(true);
  viewer.camera.updateMatrixWorld(true);
  const px = (p) => {
    const v = viewer.scene.localToWorld(new THREE.Vector3(p[0], p[1], p[2])).project(viewer.camera);
    return [(v.x + 1) / 2 * %(w)d, (1 - v.y) / 2 * %(h)d, v.z];
  };
  return %(points)s.map((item) => {
    const c = px(item[0]);
    let r = 0;
    for (const q of item[1]) { const e = px(q); r = Math.max(r, Math.hypot(e[0] - c[0], e[1] - c[1])); }
    return [c[0], c[1], r, c[2]];
  });
})()"""


def _recolour_js(paths_colours, hide=(), black=()):
    lines = []
    for path, rgba in paths_colours:
        lines.append(f"viewer.scene_tree.find({json.dumps(path.strip('/').split('/'))}).set_property("
                     f"'color', {json.dumps(list(rgba))}, {json.dumps(path.strip('/').split('/'))});")
    for path in hide:
        lines.append(f"viewer.scene_tree.find({json.dumps(path.strip('/').split('/'))}).set_property("
                     f"'visible', false, {json.dumps(path.strip('/').split('/'))});")
    for path in black:
        lines.append(f"viewer.scene_tree.find({json.dumps(path.strip('/').split('/'))}).set_property("
                     f"'color', [0, 0, 0, 1], {json.dumps(path.strip('/').split('/'))});")
    return "\n".join(lines) + "\nviewer.set_dirty(); true"


def _hue_masks(png):
    import cv2

    img = cv2.imread(str(png))
    assert img.shape[:2] == (HEIGHT, WIDTH)
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    h, s, v = (hsv[:, :, k].astype(int) for k in range(3))
    saturated = (s > 90) & (v > 40)
    masks = {}
    for name, (_, hue) in COLOURS.items():
        d = np.minimum(np.abs(h - hue), 180 - np.abs(h - hue))
        masks[name] = saturated & (d <= 12)   # the lights shift a hue by up to 10 (the tray: 60 -> 50)
    return masks


def _disc_share(mask, x, y, r):
    yy, xx = np.mgrid[0:HEIGHT, 0:WIDTH]
    disc = (xx - x) ** 2 + (yy - y) ** 2 <= max(r, 3.0) ** 2
    return float(mask[disc].mean()) if disc.any() else 0.0


def _identify(browser, obstacle_paths, extra_hide=()):
    from pmaf_drake.systems import meshcat_view as mv

    colours = [("/drake/visualizer/left_panda", (*COLOURS["left_panda"][0], 1)),
               ("/drake/visualizer/right_panda", (*COLOURS["right_panda"][0], 1)),
               ("/drake/visualizer/tray", (*COLOURS["tray"][0], 1)),
               ("/drake/visualizer/cup", (*COLOURS["cup"][0], 1)),
               ("/drake/visualizer/table", (0.6, 0.6, 0.6, 1)),
               ("/drake/goal", (*COLOURS["goal"][0], 1))]
    colours += [(p, (*COLOURS["obstacle"][0], 1)) for p in obstacle_paths]
    browser.evaluate(_recolour_js(colours, hide=("/drake/planner", *extra_hide), black=(mv.HUD,)))


def _project(browser, items):
    return browser.evaluate(PROJECT_JS % {"w": WIDTH, "h": HEIGHT, "points": json.dumps(items)})


def _obstacle_items(obstacles, t=0.0):
    items = []
    for o in obstacles:
        c = np.asarray(o.center, float) + np.asarray(o.velocity, float) * t
        r = np.asarray(o.radii, float)
        items.append([c.tolist(), [(c + s * r[k] * np.eye(3)[k]).tolist() for k in range(3) for s in (-1, 1)]])
    return items


@pytest.mark.parametrize("name", ["dual_arm_static_1", "dual_arm_static_2"])
def test_the_start_view_shows_both_robots_the_tray_the_cup_the_goal_and_the_obstacles(name, tmp_path):
    from pydrake.geometry import Meshcat
    from pydrake.systems.analysis import Simulator

    from pmaf_drake.scenario import load_scenario
    from pmaf_drake.station import build_station, loggers_and_visualizers

    scenario = load_scenario(name)
    assert all(o.start_time <= 0 and not any(o.velocity) for o in scenario.obstacles)   # all there at t = 0
    meshcat = Meshcat()
    station = build_station(scenario, meshcat=meshcat, prebuild_callback=loggers_and_visualizers(scenario, meshcat))
    simulator = Simulator(station.diagram)
    simulator.AdvanceTo(0.25)                      # the planner's first predictions and the panel drawn
    for part in ("left_panda", "right_panda", "tray", "cup", "table"):
        assert meshcat.HasPath(f"/drake/visualizer/{part}")
    obstacle_paths = [f"/drake/visualizer/obstacle_{i}" for i in range(len(scenario.obstacles))]
    assert all(meshcat.HasPath(p) for p in obstacle_paths)
    png = tmp_path / f"{name}.png"
    with Chromium(WIDTH, HEIGHT) as browser:
        browser.open(meshcat.web_url())
        browser.wait_for_meshcat()
        _identify(browser, obstacle_paths)
        browser.render()
        browser.screenshot(png)
        goal = np.asarray(scenario.goal.position, float)
        marker = [[goal.tolist(), [(goal + s * 0.035 * np.eye(3)[k]).tolist() for k in range(3) for s in (-1, 1)]]]
        projected = _project(browser, marker + _obstacle_items(scenario.obstacles))
    masks = _hue_masks(png)
    shares = {k: float(m.mean()) for k, m in masks.items()}
    for part, least in MIN_SHARE.items():
        assert shares[part] >= least, (part, shares, str(png))
    (gx, gy, gr, _), obstacles = projected[0], projected[1:]
    assert 0 <= gx < WIDTH and 0 <= gy < HEIGHT
    assert _disc_share(masks["goal"], gx, gy, gr) >= MIN_DISC_SHARE, (gx, gy, gr)
    for i, (x, y, r, _) in enumerate(obstacles):
        assert 0 <= x < WIDTH and 0 <= y < HEIGHT, (i, x, y)
        assert _disc_share(masks["obstacle"], x, y, r) >= MIN_DISC_SHARE, (i, x, y, r, str(png))


def test_the_point_mass_replay_shows_the_moving_obstacles_and_the_goal(tmp_path):
    from pydrake.geometry import Meshcat

    from pmaf_drake.scenario import load_scenario
    from pmaf_drake.sim.point_mass import run_point_mass

    scenario = load_scenario("dual_arm_dyn_3")      # three obstacles moving in x (and z)
    meshcat = Meshcat()
    res = run_point_mass(scenario, meshcat=meshcat)
    replay = tmp_path / "replay.html"
    replay.write_text(meshcat.StaticHtml())
    t = 0.5 * float(res["timing"]["sim_time_s"])
    png = tmp_path / "point_mass.png"
    obstacle_paths = [f"/drake/visualizer/obstacle_{i}" for i in range(len(scenario.obstacles))]
    with Chromium(WIDTH, HEIGHT) as browser:
        browser.open(replay.as_uri())
        browser.wait_for_meshcat()
        browser.evaluate(seek_replay_js(t))
        _identify(browser, obstacle_paths)
        browser.render()
        browser.screenshot(png)
        goal = np.asarray(scenario.goal.position, float)
        marker = [[goal.tolist(), [(goal + s * 0.035 * np.eye(3)[k]).tolist() for k in range(3) for s in (-1, 1)]]]
        projected = _project(browser, marker + _obstacle_items(scenario.obstacles, t))
    masks = _hue_masks(png)
    (gx, gy, gr, _), obstacles = projected[0], projected[1:]
    assert _disc_share(masks["goal"], gx, gy, gr) >= MIN_DISC_SHARE
    seen = 0
    for x, y, r, _ in obstacles:
        if 0 <= x < WIDTH and 0 <= y < HEIGHT:   # where the obstacle is at t (moved by the replay)
            assert _disc_share(masks["obstacle"], x, y, r) >= MIN_DISC_SHARE, (x, y, r, str(png))
            seen += 1
    assert seen >= 2
