"""`--options paper` restores the paper's settings field by field: with it every scenario section
equals the defaults this package shipped as the paper's (the values below, from the paper and the
authors' code: docs/task-success.md), and the shipped defaults differ from it exactly in the fields
that make the task succeed."""
import dataclasses

from pmaf_drake.control.config import ControllerConfig
from pmaf_drake.planning.config import PlannerConfig
from pmaf_drake.scenario import SimulationConfig, load_scenario, overlay_text

#: the fields the shipped defaults change, with the paper's value of each
PAPER = {
    "planner": {"reach_penalty": 0.0, "w_reach": 0.0, "obstacle_lead_time": 0.0, "gate": "static"},
    "controller": {"command_limits": False, "clearance_guard": False, "yaw_gain": 2.0, "yaw_max_rate": 0.5,
                   "tray_acceleration_cap": 0.0, "joint_limit_margin": 0.05, "joint_limit_hold": True},
    "simulation": {"wait_for_tray": False},
}
SECTIONS = {"planner": PlannerConfig, "controller": ControllerConfig, "simulation": SimulationConfig}


def test_the_defaults_differ_from_the_paper_exactly_in_the_listed_fields():
    for section, fields in PAPER.items():
        default = SECTIONS[section]()
        for name, paper_value in fields.items():
            assert getattr(default, name) != paper_value, f"{section}.{name} is already the paper's"


def test_options_paper_gives_the_paper_settings_field_by_field():
    s = load_scenario("dual_arm_dyn_1", text=overlay_text("paper"))
    base = load_scenario("dual_arm_dyn_1")
    for section, cls in SECTIONS.items():
        got, ref = getattr(s, section), getattr(base, section)
        for f in dataclasses.fields(cls):
            want = PAPER[section].get(f.name, getattr(ref, f.name))
            assert getattr(got, f.name) == want, f"{section}.{f.name}: {getattr(got, f.name)!r} != {want!r}"
