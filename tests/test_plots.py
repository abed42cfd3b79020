"""Every figure of a run: written, titled, its axes labelled with units, with a legend; Fig. 11
(agent costs, the best agent's spans shaded) in every mode with a planner; the pose errors' tilt
of the tray measured, the controller-frame curves stopped at the release; the path views readable
however narrow the path (a landing's side view was a sliver with its ticks overlapping)."""
from __future__ import annotations

import re
from types import SimpleNamespace

import numpy as np
import pytest

from pmaf_drake.control.config import ControllerConfig
from pmaf_drake.control.costp import ACTIVATION_SIZE, ERR_SLICE, RANK_SLICE
from pmaf_drake.plots import controller as C
from pmaf_drake.plots import full_run as F
from pmaf_drake.plots import planner as P
from pmaf_drake.plots.style import equal_view, new_figure
from pmaf_drake.scenario import load_scenario

# labels that carry no unit because their quantity has none
UNITLESS = ("priority level", "best agent", "cost (Eq. 37)")


def _has_unit(label: str) -> bool:
    return bool(re.search(r"\[[^\]]+\]", label)) or any(label.startswith(u) for u in UNITLESS)


def assert_labelled(fig):
    """A title (the figure's or every axes'), x labels with units on the bottom row, y labels with
    units on the first column (and on every right-hand twin axis), a legend on every axes with two
    or more labelled curves (the joints' grid: one legend for its 14 panels)."""
    suptitle = fig._suptitle.get_text() if fig._suptitle is not None else ""
    assert suptitle or all(ax.get_title() for ax in fig.axes)
    legends = 0
    for ax in fig.axes:
        spec = ax.get_subplotspec()
        twin = ax.yaxis.get_label_position() == "right"
        if spec.is_last_row() and not twin:
            assert _has_unit(ax.get_xlabel()), (ax.get_title(), ax.get_xlabel())
        if spec.is_first_col() or twin:
            assert _has_unit(ax.get_ylabel()), (ax.get_title(), ax.get_ylabel())
        labelled = [k for k in ax.get_legend_handles_labels()[1] if not k.startswith("_")]
        legends += ax.get_legend() is not None
        grid = spec.get_gridspec().ncols == 7
        if len(labelled) >= 2 and not grid:
            assert ax.get_legend() is not None, (ax.get_title(), labelled)
    assert legends >= 1


def _activations(n=300, release_at=None):
    t = np.linspace(0, 6, n)
    a = np.zeros((n, ACTIVATION_SIZE))
    a[:, RANK_SLICE] = [0, 1, 2, -1, -1]
    a[t > 3, RANK_SLICE.start + 2] = 1
    a[t > 3, RANK_SLICE.start + 1] = 2
    a[:, 0] = 1.0
    a[:, 2] = np.clip(t - 3, 0, 1)
    err = a[:, ERR_SLICE]
    err[:, 0] = 1e-4
    err[:, 1] = 2e-3 * np.sin(t) ** 2
    err[:, 2] = np.where(t < (release_at or 99), 2.0, 2.0 + 6.0 * (t - (release_at or 99)))  # controller frame
    a[:, ERR_SLICE] = err
    return t, a


def test_task_priorities_figure():
    t, a = _activations()
    assert_labelled(C.figure_task_priorities(t, a, contact_s=2.0, release_s=4.0))


def test_pose_errors_plot_the_measured_tray_tilt_and_stop_the_controller_frame_at_the_release():
    release = 4.0
    t, a = _activations(release_at=release)
    e = np.tile([1e-3, 0, 0], (t.size, 1))
    tray = (t, np.where(t < release, 2.0, 0.3))              # the tray rests on the surface after
    fig = C.figure_pose_errors(t, a, e, 5.0, tray_tilt=tray, contact_s=3.0, release_s=release)
    assert_labelled(fig)
    tilt_ax = fig.axes[2]
    assert "tilt" in tilt_ax.get_title() and tilt_ax.get_ylabel() == "tilt [deg]"
    lines = {ln.get_label(): ln for ln in tilt_ax.get_lines()}
    measured = lines["tray (measured)"]
    controller = next(ln for k, ln in lines.items() if k.startswith("controller's frame"))
    assert measured.get_xdata()[-1] == pytest.approx(t[-1])                 # the whole run
    assert np.max(controller.get_xdata()) <= release                        # until the release only
    assert np.max(controller.get_ydata()) == pytest.approx(2.0)             # never the 8° climb after it
    for ax in fig.axes[:2]:                                                 # errors of the grasp: until then
        for ln in ax.get_lines():
            if not ln.get_label().startswith("_") and len(ln.get_xdata()) > 2:
                assert np.max(ln.get_xdata()) <= release
    # without a landing every curve runs to the end
    fig = C.figure_pose_errors(t, a, e, 5.0, tray_tilt=(t, np.full(t.size, 2.0)))
    assert max(np.max(ln.get_xdata()) for ln in fig.axes[2].get_lines() if len(ln.get_xdata()) > 2) == t[-1]


def test_commanded_joints_in_rad_with_their_limits():
    t = np.linspace(0, 5, 100)
    q = np.tile(np.linspace(-1, 1, 14), (t.size, 1))
    fig = C.figure_commanded_joints(t, q, -2 * np.ones(14), 2 * np.ones(14))
    assert_labelled(fig)
    assert [ax.get_ylabel() for ax in fig.axes if ax.get_subplotspec().is_first_col()] == ["q [rad]", "q [rad]"]
    assert {ax.get_title() for ax in fig.axes} >= {"left q1", "right q7"}


def test_agent_costs_figure_shades_the_best_agents_spans():
    t = np.linspace(0, 10, 1001)
    costs = np.column_stack([10 + t, 30 - 2 * t, np.full(t.size, 15.0), np.full(t.size, np.inf)])
    best = np.where(t < 5, 2, 1).astype(float)
    best[t > 8] = 0
    fig = P.figure_agent_costs(t, costs, best, ["goal_vector", "path_length", "random", "random"])
    assert_labelled(fig)
    top = fig.axes[0]
    assert top.get_yscale() == "log"
    spans = [p for p in top.patches]
    assert len(spans) == 3                                               # agent 2, then 1, then 0
    x0 = sorted(p.get_x() for p in spans)
    assert x0 == pytest.approx([0.0, 5.0, 8.0], abs=0.011)            # the first sample of each span
    labels = top.get_legend_handles_labels()[1]
    assert {"best: agent 2", "best: agent 1", "best: agent 0"} <= set(labels)
    assert "agent 3: random" in labels and "agent 1: path length" in labels
    spans = P.best_spans(t, best)
    assert [s[0] for s in spans] == [2, 1, 0]
    assert np.array([s[1:] for s in spans]) == pytest.approx(np.array([[0.0, 5.0], [5.0, 8.01], [8.01, 10.01]]),
                                                             abs=1e-9)


def test_path_views_stay_readable_when_the_path_is_narrow():
    fig, ax = new_figure()
    equal_view(ax, [-0.757, -0.70, -0.70], [0.62, 0.528, 0.445])     # a landing's side view: 6 cm x 18 cm
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    assert (x1 - x0) >= 0.4 * (y1 - y0) - 1e-9                          # not a sliver
    assert x0 <= -0.757 and x1 >= -0.70 and y0 <= 0.445 and y1 >= 0.62
    fig.canvas.draw()
    assert len(ax.get_xticks()) <= 7                                     # no overlapping ticks


def _logs(scenario, n=200, landing=False):
    t = np.linspace(0, 4, n)
    path = np.column_stack([np.linspace(-0.757, -0.70, n), np.zeros(n), np.linspace(0.62, 0.45, n)])
    t_a, a = _activations(n, release_at=3.0 if landing else None)
    logs = {"reference": (t, np.hstack([path, np.zeros((n, 3))])),
            "commanded_absolute_position": (t, path),
            "clearance": (t, np.column_stack([0.3 - 0.05 * t, 0.5 + 0 * t])),
            "agent_costs": (t, np.column_stack([10 + t, 12 - t])),
            "best_agent": (t, np.where(t < 2, 0.0, 1.0)[:, None]),
            "task_activations": (t, a), "tracking_error": (t, np.tile([1e-3, 0, 0], (n, 1))),
            "commanded_joints": (t, np.zeros((n, 14)))}
    return logs


@pytest.mark.parametrize("name", ["dual_arm_static_1", "dual_arm_landing"])
def test_every_figure_of_a_full_run_is_written_and_labelled(name, tmp_path, monkeypatch):
    scenario = load_scenario(name)
    figures = []
    from pmaf_drake.plots import style

    real_save = style.save

    def keep(fig, path, dpi=style.DPI):
        figures.append((path.name, fig))
        assert_labelled(fig)                    # read back before it is closed
        return real_save(fig, path, dpi)

    for module in (C, F, P, style):
        monkeypatch.setattr(module, "save", keep, raising=False)
    written = F.write_full_plots(scenario, _logs(scenario, landing=scenario.landing is not None), tmp_path,
                                 tray_tilt=(np.linspace(0, 4, 200), np.ones(200)))
    names = sorted(p.name for p in written)
    assert names == ["agent_costs.png", "clearance.png", "commanded_joints.png", "path.png", "pose_errors.png",
                     "task_priorities.png"]
    for p in written:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    path_fig = dict(figures)["path.png"]
    assert [ax.get_title() for ax in path_fig.axes] == ["side view (x–z)", "top view (x–y)"]
    if scenario.landing is not None:
        labels = path_fig.axes[0].get_legend_handles_labels()[1]
        assert "landing surface (top face)" in labels
        side = path_fig.axes[0]
        (x0, x1), (y0, y1) = side.get_xlim(), side.get_ylim()
        assert min(x1 - x0, y1 - y0) >= 0.4 * max(x1 - x0, y1 - y0) - 1e-9


def test_point_mass_plots_include_fig_11(tmp_path):
    scenario = load_scenario("dual_arm_static_2")
    t = np.linspace(0, 3, 100)
    res = {"trajectories": {"t": t, "position": np.column_stack([np.linspace(-0.75, 0.5, 100), 0 * t, 0.7 + 0 * t]),
                            "best_agent": np.where(t < 1, 0.0, 3.0),
                            "agent_costs": np.column_stack([10 + t + k for k in range(6)])},
           "heuristics": scenario.planner.agent_heuristics(), "path_length_m": 1.25, "success": True}
    files = P.plot_point_mass(res, scenario, tmp_path)
    assert sorted(f.name for f in files) == ["agent_costs.png", "planner_path.png"]
    assert_labelled(P.figure_point_mass_path(res, scenario))
    assert_labelled(P.figure_agent_costs(t, res["trajectories"]["agent_costs"], res["trajectories"]["best_agent"],
                                         res["heuristics"]))


def test_the_controller_plots_of_a_kinematic_loop_are_labelled(tmp_path):
    """Real logs of the controller (the core's own kinematic loop), not made-up arrays."""
    from pmaf_drake.control.costp import CostpCore
    from pmaf_drake.robot import START_Q
    from pmaf_drake.sim.kinematic_loop import run_kinematic_loop, straight_line_targets

    core = CostpCore(ControllerConfig(clearance_guard=False))  # no obstacles: nothing to guard
    p0 = core.absolute_position(START_Q)
    _, logs = run_kinematic_loop(core, START_Q, straight_line_targets(p0, [0.5, 0.0, 0.7]), 400)
    t, a = logs["task_activations"]
    _, e = logs["tracking_error"]
    assert_labelled(C.figure_task_priorities(t, a))
    assert_labelled(C.figure_pose_errors(t, a, e, 5.0))
    _, q = logs["commanded_joints"]
    assert_labelled(C.figure_commanded_joints(t, q, core.q_min, core.q_max))
    assert sorted(p.name for p in C.write_controller_plots(SimpleNamespace(controller=ControllerConfig()), logs,
                                                           tmp_path)) == \
        ["commanded_joints.png", "pose_errors.png", "task_priorities.png"]
