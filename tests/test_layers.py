"""The package's layers import one way only (docs/architecture.md, "Layers").

Every import of every module is read from its source (``ast``), those inside functions included, and
checked against the table below: a module may import its own layer and the layers listed for it,
nothing above. The core may not import Drake or matplotlib at all. Between the packages (the
top-level names under ``pmaf_drake``) the imports form no circle.
"""
from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent / "pmaf_drake"

# layer -> (its packages / top-level modules under pmaf_drake, the lower layers it may import)
LAYERS = {
    "core": ({"__init__", "errors", "interfaces", "backend", "dq", "robot", "panda_kinematics", "cdts",
              "planning", "control", "perception", "slac"}, set()),
    "systems": ({"systems"}, {"core"}),
    "station": ({"scenario", "scene", "station"}, {"core", "systems"}),
    "results": ({"metrics", "landing_metrics", "contact_metrics", "plots"}, {"core", "systems", "station"}),
    "sim": ({"sim"}, {"core", "systems", "station", "results"}),
    "tools": ({"tools"}, {"core", "systems", "station", "results", "sim"}),
    "top": ({"runner", "cli", "output", "summary", "warm", "diagrams", "benchmark", "pictures"}, {"core", "systems", "station", "results", "sim", "tools"}),
}
CORE_FORBIDDEN = ("pydrake", "matplotlib")
LAYER_OF = {pkg: layer for layer, (pkgs, _) in LAYERS.items() for pkg in pkgs}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_module(dotted: str) -> bool:
    p = ROOT.parent.joinpath(*dotted.split("."))
    return p.with_suffix(".py").is_file() or (p / "__init__.py").is_file()


def imports_of(path: Path) -> list[tuple[str, int]]:
    """Every module ``path`` imports, anywhere in the file, as (dotted name, line)."""
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - (node.level - 1)]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module
            out.append((name, node.lineno))
            # ``from pmaf_drake import scene``: the submodule is what is imported
            out += [(f"{name}.{alias.name}", node.lineno) for alias in node.names
                    if name.startswith("pmaf_drake") and _is_module(f"{name}.{alias.name}")]
    return out


def _package(dotted: str) -> str:
    """The top-level name under pmaf_drake of a dotted module name."""
    parts = dotted.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


SOURCES = sorted(ROOT.rglob("*.py"))


def test_every_package_has_a_layer():
    unplaced = sorted({_package(_module_name(p)) for p in SOURCES} - set(LAYER_OF))
    assert not unplaced, f"place these in a layer of tests/test_layers.py and docs/architecture.md: {unplaced}"


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT.parent)))
def test_imports_run_down_the_layers(path):
    own_package = _package(_module_name(path))
    own_layer = LAYER_OF[own_package]
    allowed = {own_layer} | LAYERS[own_layer][1]
    wrong = []
    for name, line in imports_of(path):
        if name.startswith("pmaf_drake."):
            layer = LAYER_OF.get(_package(name))
            if layer not in allowed:
                wrong.append(f"line {line}: {name} ({layer} layer)")
        elif own_layer == "core" and name.split(".")[0] in CORE_FORBIDDEN:
            wrong.append(f"line {line}: {name} (the core knows nothing of Drake or matplotlib)")
    assert not wrong, f"{path.name} ({own_layer} layer) imports against the layers:\n  " + "\n  ".join(wrong)


def package_graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for path in SOURCES:
        src = _package(_module_name(path))
        for name, _ in imports_of(path):
            if name.startswith("pmaf_drake.") and _package(name) not in (src, "__init__"):
                graph.setdefault(src, set()).add(_package(name))
    return graph


def test_no_import_circle_between_packages():
    graph = package_graph()
    state: dict[str, int] = {}  # 1 on the current path, 2 done
    circles = []

    def visit(node, path):
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                circles.append(" -> ".join(path[path.index(nxt):] + [nxt]))
            elif nxt not in state:
                visit(nxt, path + [nxt])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert not circles, "import circles between packages:\n  " + "\n  ".join(circles)


def test_the_checker_sees_imports_inside_functions(tmp_path, monkeypatch):
    """The parser itself: an import inside a function body counts, and relative imports resolve."""
    pkg = tmp_path / "pmaf_drake" / "planning"
    pkg.mkdir(parents=True)
    (tmp_path / "pmaf_drake" / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "cost.py").write_text("")
    src = pkg / "mod.py"
    src.write_text("from .cost import x\n\ndef f():\n    from pmaf_drake.systems.planner import P\n"
                   "    import pydrake.systems.framework\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path / "pmaf_drake")
    names = [n for n, _ in imports_of(src)]
    assert "pmaf_drake.planning.cost" in names
    assert "pmaf_drake.systems.planner" in names
    assert "pydrake.systems.framework" in names
