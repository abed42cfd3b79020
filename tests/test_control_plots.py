"""Controller plots from a short kinematic run: the three PNG figures are written."""
import numpy as np

from pmaf_drake.control.config import ControllerConfig
from pmaf_drake.control.costp import CostpCore
from pmaf_drake.sim.kinematic_loop import run_kinematic_loop, straight_line_targets
from pmaf_drake.robot import START_Q
from pmaf_drake.plots.controller import write_controller_plots
from paper_settings import paper_controller


def test_controller_plots_written(tmp_path):
    core = CostpCore(paper_controller())
    p0 = core.absolute_position(START_Q)
    x, logs = run_kinematic_loop(core, START_Q, straight_line_targets(p0, [0.5, 0.0, 0.7]), 800)
    t, a = logs["task_activations"]
    assert t.shape[0] == 80 and np.all(np.isfinite(a))

    class Sc:
        controller = paper_controller()

    paths = write_controller_plots(Sc(), logs, tmp_path)
    assert sorted(p.name for p in paths) == ["commanded_joints.png", "pose_errors.png", "task_priorities.png"]
    for p in paths:
        assert p.stat().st_size > 10_000
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_controller_plots_with_the_clearance_guard(tmp_path):
    """The commanded-joints plot reads the limits of the scenario's controller; with the guard on
    that must not ask for the guard's collision shapes (it raised before)."""
    core = CostpCore(paper_controller())
    p0 = core.absolute_position(START_Q)
    _, logs = run_kinematic_loop(core, START_Q, straight_line_targets(p0, [0.5, 0.0, 0.7]), 200)

    class Sc:
        controller = paper_controller(clearance_guard=True)

    paths = write_controller_plots(Sc(), logs, tmp_path)
    assert "commanded_joints.png" in [p.name for p in paths]
