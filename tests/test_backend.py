"""The one rule that chooses a compiled kernel or its numpy reference (pmaf_drake/backend.py), and
that every kernel's configuration goes through it."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

from pmaf_drake.backend import choose

ROOT = Path(__file__).resolve().parent.parent / "pmaf_drake"


@pytest.mark.parametrize("requested,unsupported,expected", [
    ("auto", "", "numba"), ("auto", "not covered", "numpy"), ("numba", "", "numba"),
    ("numpy", "", "numpy"), ("numpy", "not covered", "numpy")])
def test_the_rule(requested, unsupported, expected):
    assert choose(requested, "x.backend", unsupported) == expected


def test_the_rule_refuses_an_unknown_name_and_an_uncovered_numba():
    with pytest.raises(ValueError, match="x.backend: must be"):
        choose("fortran", "x.backend")
    with pytest.raises(ValueError, match="x.backend 'numba': not covered"):
        choose("numba", "x.backend", "not covered")


def test_only_the_backend_module_imports_numba():
    """One place compiles: every other module takes njit / prange from pmaf_drake.backend."""
    others = []
    for path in sorted(ROOT.rglob("*.py")):
        if path.name == "backend.py" and path.parent == ROOT:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if any(n.split(".")[0] == "numba" for n in names):
                others.append(f"{path.relative_to(ROOT.parent)}:{node.lineno}")
    assert not others, others


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_the_controller_backend_reaches_the_clearance_guard(backend):
    from pmaf_drake.control.config import ControllerConfig
    from pmaf_drake.control.costp import CostpCore
    from pmaf_drake.robot import START_Q_LEFT, START_Q_RIGHT
    from pmaf_drake.scene import robot_collision_primitives

    core = CostpCore(ControllerConfig(backend=backend, clearance_guard=True),
                     primitives=robot_collision_primitives(START_Q_LEFT, START_Q_RIGHT))
    assert core.backend == backend
    assert core.guard.backend == backend


def test_the_planner_backend_chooses_the_rollout():
    from pmaf_drake.planning.agents import use_kernel

    class Fp:
        backend = "numpy"
    assert not use_kernel(Fp)
    Fp.backend = "auto"
    assert use_kernel(Fp)
    Fp.backend = "fortran"
    with pytest.raises(ValueError, match="planner backend"):
        use_kernel(Fp)
