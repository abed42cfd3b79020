"""The Meshcat view of a run: the camera framing, the goal marker, the helpers hidden, the heads-up
panel (task stack, best agent, legend), and what the replay (StaticHtml) carries over time: the
predicted paths as snapshots, an executed path that grows, the task stack's rows. The screenshot
in a real browser is tests/test_meshcat_screenshot.py (slow)."""
from __future__ import annotations

import json

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from meshcat_html import animation_tracks, commands, visible_at
from pmaf_drake.robot import LEFT_BASE_POSITION, RIGHT_BASE_POSITION
from pmaf_drake.systems import meshcat_view as mv
from pmaf_drake.systems.planner_viz import PlannerVisualizer, finish_drawing
from pmaf_drake.systems.task_viz import TaskStackVisualizer, row_y

FOV = np.radians(mv.MESHCAT_FOV_DEG)


def _project(camera, target, p, aspect=mv.FRAMING_ASPECT):
    """(x, y) of point p in the picture, -1..1 each way (a pinhole camera at ``camera`` looking at
    ``target`` with z up, Meshcat's 75° vertical field of view): computed here from the look-at
    construction, not from the framing's closed form."""
    f = (target - camera) / np.linalg.norm(target - camera)
    r = np.cross(f, [0, 0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    v = p - camera
    depth = v @ f
    return (v @ r) / depth / (np.tan(FOV / 2) * aspect), (v @ u) / depth / np.tan(FOV / 2), depth


def test_framing_puts_every_point_in_the_picture_right_of_the_panel():
    rng = np.random.default_rng(3)
    points = rng.uniform([-1.0, -0.9, 0.0], [0.8, 0.9, 1.3], size=(200, 3))
    for az, el in ((35, 50), (-50, 62), (145, 50)):
        camera, target = mv.camera_framing(points, direction=mv.view_direction(az, el), margin=0.08)
        xy = np.array([_project(camera, target, p)[:2] for p in points])
        depth = np.array([_project(camera, target, p)[2] for p in points])
        assert np.all(depth > 0)
        left_edge = -1.0 + 2.0 * mv.HUD_RESERVE           # the panel's strip is left of this
        assert xy[:, 0].min() >= left_edge - 1e-9 and xy[:, 0].max() <= 1.0 + 1e-9
        assert np.abs(xy[:, 1]).max() <= 1.0 + 1e-9
        # and not from afar: the points fill the usable width or the height to within the margin
        # (the closed form stops at the nearest distance; the reserve's shift grows it by 3 % steps)
        span_x = (xy[:, 0].max() - xy[:, 0].min()) / (1.0 - left_edge)
        span_y = (xy[:, 1].max() - xy[:, 1].min()) / 2.0
        assert max(span_x, span_y) > 0.75


def test_the_default_views_look_across_the_bases_not_along_them():
    bases = RIGHT_BASE_POSITION - LEFT_BASE_POSITION
    for az, el in mv.CANDIDATE_VIEWS:
        d = mv.view_direction(az, el)
        horizontal = d[:2] / np.linalg.norm(d[:2])
        angle = np.degrees(np.arccos(abs(horizontal @ (bases[:2] / np.linalg.norm(bases[:2])))))
        assert angle >= 30.0, (az, el)      # Meshcat's own default looks along the bases (0°)
        assert 0.0 < el < 90.0


def test_segment_hits_ellipsoid():
    c, r = np.array([0.0, 0.0, 0.0]), np.array([0.1, 0.2, 0.3])
    assert mv.segment_hits_ellipsoid([-1, 0, 0], [1, 0, 0], c, r)
    assert not mv.segment_hits_ellipsoid([-1, 0.21, 0], [1, 0.21, 0], c, r)      # beside it (y semi-axis 0.2)
    assert mv.segment_hits_ellipsoid([-1, 0.19, 0], [1, 0.19, 0], c, r)
    assert not mv.segment_hits_ellipsoid([-1, 0, 0], [-0.2, 0, 0], c, r)         # stops short
    assert not mv.segment_hits_ellipsoid([0, 0, 0.31], [0, 0, 1.0], c, r)


def test_a_view_is_chosen_that_shows_the_goal_past_the_obstacles():
    goal = np.array([0.5, 0.0, 0.7])
    wall = [(np.array([0.125, y, z]), np.full(3, 0.1)) for y in (-0.125, 0.0, 0.125) for z in (0.7, 1.0)]
    points = np.vstack([goal, [-0.8, -0.8, 0.0], [0.0, 0.8, 1.1]])
    camera, target = mv.choose_view(points, targets=[goal], obstacles=wall)
    assert mv.hidden_targets(camera, [goal], wall) == []
    # the first candidate is hidden by this wall, so another was taken
    first, _ = mv.camera_framing(points, direction=mv.view_direction(*mv.CANDIDATE_VIEWS[0]))
    assert mv.hidden_targets(first, [goal], wall) == [0]


def test_quad_mesh_is_a_flat_unlit_rectangle_facing_the_camera():
    mesh = mv.quad_mesh(0.3, 0.1, (0.2, 0.4, 0.6, 1.0))
    gltf = json.loads(mesh.source().in_memory().mesh_file.contents())
    lo, hi = np.array(gltf["accessors"][0]["min"]), np.array(gltf["accessors"][0]["max"])
    # Drake turns a glTF's y axis into z: (x, y, z)_gltf -> (x, -z, y)
    turn = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    corners = np.array([turn @ [x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    np.testing.assert_allclose(corners.min(axis=0), [0.0, -0.05, 0.0], atol=1e-7)
    np.testing.assert_allclose(corners.max(axis=0), [0.3, 0.05, 0.0], atol=1e-7)
    assert "KHR_materials_unlit" in gltf["materials"][0]["extensions"]
    # sRGB 0.4 -> linear 0.1329 (the glTF colour factor is linear)
    assert gltf["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"][1] == pytest.approx(0.1329, abs=1e-4)


def test_label_image_draws_the_text_in_its_colour():
    img = mv.label_image("tray tilt", color=(200, 0, 0), background=(255, 255, 255))
    assert img.shape[0] == mv.LABEL_PIXELS and img.shape[1] > 3 * img.shape[0]
    red = (img[:, :, 0] > 150) & (img[:, :, 1] < 80) & (img[:, :, 2] < 80)
    assert red.sum() > 50 and (img == 255).all(axis=2).mean() > 0.5


class _Stack(LeafSystem):
    """A task stack that changes at t = 0.5 s: the tilt task rises above the funnel, joint limits
    join."""

    def __init__(self):
        super().__init__()
        self.DeclareAbstractOutputPort("task_stack", lambda: AbstractValue.Make([]), self._calc)

    def _calc(self, context, output):
        if context.get_time() < 0.5:
            output.set_value([{"name": "relative_pose", "activation": 1.0},
                              {"name": "absolute_funnel", "activation": 0.8},
                              {"name": "tilt", "activation": 0.0}])
        else:
            output.set_value([{"name": "relative_pose", "activation": 1.0},
                              {"name": "tilt", "activation": 0.6},
                              {"name": "absolute_funnel", "activation": 0.25},
                              {"name": "joint_limits", "activation": 1.0}])


class _Planner(LeafSystem):
    """Two agents whose predicted paths and best agent change with time; the reference moves along x."""

    def __init__(self):
        super().__init__()
        self.DeclareAbstractOutputPort("predicted_paths", lambda: AbstractValue.Make(tuple()), self._paths)
        self.DeclareVectorOutputPort("best_agent", 1, lambda c, o: o.SetAtIndex(0, 0.0 if c.get_time() < 0.5 else 1.0))
        self.DeclareVectorOutputPort("reference", 6, lambda c, o: o.SetFromVector([c.get_time(), 0, 0.5, 0, 0, 0]))

    def _paths(self, context, output):
        t = context.get_time()
        s = np.linspace(0, 1, 50)[:, None]
        output.set_value((np.hstack([t + s, 0 * s, 0.5 + 0 * s]), np.hstack([t + s, s, 0.5 + 0 * s])))


@pytest.fixture(scope="module")
def replay():
    """1.1 s of a planner and a task stack drawn into a recording Meshcat; the StaticHtml."""
    meshcat = Meshcat()
    mv.hide_helpers(meshcat)
    mv.draw_goal(meshcat, [0.5, 0.0, 0.7], 0.07)
    builder = DiagramBuilder()
    planner = builder.AddSystem(_Planner())
    viz = builder.AddSystem(PlannerVisualizer(meshcat, ["goal_vector", "path_length"], period=0.2))
    for name in ("predicted_paths", "best_agent", "reference"):
        builder.Connect(planner.GetOutputPort(name), viz.GetInputPort(name))
    stack = builder.AddSystem(_Stack())
    tviz = builder.AddSystem(TaskStackVisualizer(meshcat, publish_period=0.1))
    builder.Connect(stack.get_output_port(), tviz.get_input_port())
    diagram = builder.Build()
    meshcat.StartRecording(50.0, True)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(1.1)
    finish_drawing(diagram, simulator.get_context(), [viz, tviz])   # the last 0.1 s, as the runner does
    meshcat.StopRecording()
    meshcat.PublishRecording()
    return meshcat, meshcat.StaticHtml()


def test_the_replay_shows_each_snapshot_of_the_predicted_paths_in_its_period_only(replay):
    meshcat, html = replay
    tracks = animation_tracks(html)
    fps = 50
    for k in range(1, 5):               # snapshots at 0.2 k s, each followed by the next
        track = tracks[(f"/drake/planner/agents/{k:06d}", "visible")]
        assert visible_at(track, 0) is False                        # not before its time
        assert visible_at(track, int(0.2 * k * fps)) is True
        assert visible_at(track, int(0.2 * k * fps) + 5) is True      # within its period
        assert visible_at(track, int(0.2 * (k + 1) * fps)) is False   # replaced by the next
    last = sorted(p for (p, prop) in tracks if p.startswith("/drake/planner/agents/"))[-1]
    assert visible_at(tracks[(last, "visible")], 10 * fps) is True      # the last one stays
    objects = {c["path"] for c in commands(html) if c.get("type") == "set_object"}
    assert "/drake/planner/agents/000003/00_goal_vector" in objects
    assert "/drake/planner/agents/000003/01_path_length" in objects


def test_the_replay_grows_the_executed_path_with_the_animation(replay):
    meshcat, html = replay
    tracks = animation_tracks(html)
    fps = 50
    segments = sorted(p for (p, prop) in tracks if p.startswith("/drake/planner/executed/") and prop == "visible")
    assert len(segments) == 6          # one per period from the second on (0.2 ... 1.0 s), and 1.0-1.1 s
    assert meshcat.HasPath("/drake/planner/executed/000006")             # the forced publish's
    for path in segments:
        k = int(path.rsplit("/", 1)[1])
        frame = round(min(0.2 * k, 1.1) * fps)           # drawn at its period, the last at the end
        assert visible_at(tracks[(path, "visible")], 0) is False
        assert visible_at(tracks[(path, "visible")], frame - 1) is False
        assert visible_at(tracks[(path, "visible")], frame) is True
        assert visible_at(tracks[(path, "visible")], 10 * fps) is True          # and stays
    # live, the whole executed path is there at the end: every segment exists
    for path in segments:
        assert meshcat.HasPath(path)


def test_the_replay_shows_the_best_agent_of_each_moment(replay):
    _, html = replay
    tracks = animation_tracks(html)
    best0 = tracks[(f"{mv.HUD}/planner/best/00", "visible")]
    best1 = tracks[(f"{mv.HUD}/planner/best/01", "visible")]
    assert visible_at(best0, 10) is True and visible_at(best1, 10) is False     # 0.2 s: agent 0
    assert visible_at(best0, 40) is False and visible_at(best1, 40) is True     # 0.8 s: agent 1


def test_the_replay_carries_the_task_stack_over_time(replay):
    meshcat, html = replay
    tracks = animation_tracks(html)
    hud = f"{mv.HUD}/task_stack"
    u = mv.hud_scale()

    def value(path, prop, frame):
        keys = tracks[(path, prop)]
        return [v for f, v in keys if f <= frame][-1]

    # before 0.5 s: funnel second at 0.8, tilt third at 0; after: tilt second at 0.6, funnel third at 0.25
    assert value(f"{hud}/absolute_funnel", "position", 10)[1] == pytest.approx(row_y(1) * u)
    assert value(f"{hud}/absolute_funnel/bar", "scale", 10)[0] == pytest.approx(0.8)
    assert value(f"{hud}/tilt", "position", 10)[1] == pytest.approx(row_y(2) * u)
    assert value(f"{hud}/tilt", "position", 40)[1] == pytest.approx(row_y(1) * u)
    assert value(f"{hud}/tilt/bar", "scale", 40)[0] == pytest.approx(0.6)
    assert value(f"{hud}/absolute_funnel/bar", "scale", 40)[0] == pytest.approx(0.25)
    assert visible_at(tracks[(f"{hud}/joint_limits", "visible")], 10) is False
    assert visible_at(tracks[(f"{hud}/joint_limits", "visible")], 40) is True
    assert visible_at(tracks[(f"{hud}/singular_value", "visible")], 40) is False
    # the panel is drawn, not Meshcat's sliders (cut off, hidden under "Open Controls")
    assert meshcat.GetSliderNames() == []
    objects = {c["path"] for c in commands(html) if c.get("type") == "set_object"}
    assert f"{hud}/tilt/name/text" in objects and f"{hud}/title/text" in objects


def test_goal_marker_and_no_axes_or_grid(replay):
    _, html = replay
    cmds = commands(html)
    objects = {c["path"] for c in cmds if c.get("type") == "set_object"}
    assert "/drake/goal/marker" in objects
    hidden = {c["path"] for c in cmds if c.get("type") == "set_property" and c.get("property") == "visible"
              and c.get("value") is False}
    assert {"/Axes", "/Grid"} <= hidden
