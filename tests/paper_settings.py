"""The paper's settings (the shipped option set `paper`, pmaf_drake/scenarios/options/paper.yaml) as
config objects: the tests of the paper's own equations and behaviour build the paper's controller
and planner with them, whatever the shipped defaults are."""
import yaml

from pmaf_drake.control.config import ControllerConfig
from pmaf_drake.planning.config import PlannerConfig
from pmaf_drake.scenario import OPTIONS_DIR

PAPER = yaml.safe_load((OPTIONS_DIR / "paper.yaml").read_text())


def paper_controller(**overrides) -> ControllerConfig:
    """ControllerConfig with the paper's settings, then ``overrides``."""
    return ControllerConfig(**{**PAPER["controller"], **overrides})


def paper_planner(**overrides) -> PlannerConfig:
    """PlannerConfig with the paper's settings, then ``overrides``."""
    return PlannerConfig(**{**PAPER["planner"], **overrides})
