"""The shipped defaults against the paper's settings on constructed scenes (kinematic mode: the
paper's simulation setting, the arms and the tray exactly where the controller commands them):

- the control point passes but a wrist would hit: the defaults route around it or stop, the paper's
  settings touch;
- an obstacle comes down on a standing arm: with the defaults the arm yields, with the paper's
  settings it is hit;
- no contact-free passage (dual_arm_static_1's 10 cm gap for 10.6 cm of tray and cup): the defaults
  stop and hold clear and say why, nothing touched;
- every command of the defaults inside the Panda's limits, the paper's not.
"""
from pathlib import Path

import pytest

from pmaf_drake.runner import run
from pmaf_drake.scenario import load_scenario, overlay_text

DATA = Path(__file__).parent / "data"


def _run(tmp_path, options=None, **where):
    sc = load_scenario(**where, text=overlay_text(options) if options else None)
    return run(sc, mode="kinematic", output_dir=tmp_path, plots=False).metrics


def test_a_wrist_that_would_hit_is_kept_clear_by_the_defaults_and_not_by_the_paper(tmp_path):
    f = DATA / "wrist_would_hit.yaml"
    paper = _run(tmp_path / "paper", "paper", file=f)
    assert paper["control_point_clearance_m"] > 0.05          # the control point itself passes clear
    assert paper["collision"] is True                          # ... and a wrist goes into the sphere
    assert any(b.startswith("left_panda/panda_") for b in paper["contacts"])
    ours = _run(tmp_path / "ours", file=f)
    assert ours["collision"] is False and ours["min_clearance_m"] > 0.0
    # routed around it: at the goal (or, were there no way, stopped clear with the reason)
    assert ours["tray_at_goal"] or ours["clearance_guard"]["stop"], ours["failure_reason"]


def test_an_obstacle_coming_down_on_a_standing_arm_makes_it_yield(tmp_path):
    f = DATA / "obstacle_comes_down_on_the_elbow.yaml"
    paper = _run(tmp_path / "paper", "paper", file=f)
    assert paper["collision"] is True and paper["min_clearance_m"] < -0.05   # the arm stays and is hit
    ours = _run(tmp_path / "ours", file=f)
    assert ours["collision"] is False, ours["contacts"]
    assert ours["min_clearance_m"] > 0.0
    assert ours["clearance_guard"]["bound_s"] > 1.0          # it yielded for as long as the sphere came


def test_where_no_contact_free_passage_exists_the_robot_stops_clear_and_says_why(tmp_path):
    m = _run(tmp_path, name="dual_arm_static_1")
    assert m["collision"] is False and m["min_clearance_m"] > 0.0
    assert m["tray_at_goal"] is False
    stop = m["clearance_guard"]["stop"]
    assert stop and stop.startswith("no contact-free passage: the clearance guard has held ")
    assert " mm from obstacle " in stop


@pytest.mark.parametrize("options", [None, "paper"])
def test_the_defaults_command_inside_the_panda_limits_and_the_paper_does_not(tmp_path, options):
    m = _run(tmp_path, options, name="dual_arm_dyn_1")
    if options is None:
        assert m["max_joint_acceleration_ratio"] <= 1.0 and m["joint_acceleration_over_limit_s"] == 0.0
    else:
        assert m["max_joint_acceleration_ratio"] > 1.0
