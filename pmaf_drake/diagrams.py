"""Regenerates ``diagrams/``: the Graphviz source (and, with Graphviz installed, a PNG) of the
default scenario's diagram.

    python -m pmaf_drake.diagrams            # rewrite diagrams/DEFAULT_SCENARIO.dot (+ .png, .svg)
    python -m pmaf_drake.diagrams --check    # exit 1 when the committed file is out of date

Drake names subgraphs by global system ids, which depend on how many systems a process has built
before, and lists the edges in the order of a pointer-keyed map; the ids are renumbered in order of
appearance and each run of edges is sorted, so the file is reproducible.
"""
from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
from pathlib import Path

from pmaf_drake.scenario import DEFAULT_SCENARIO, load_scenario

DIAGRAM_DIR = Path(__file__).resolve().parents[1] / "diagrams"


def normalize_graphviz(text: str) -> str:
    ids: dict[str, str] = {}

    def sub(m):
        return ids.setdefault(m.group(0), f"s{len(ids)}")

    text = re.sub(r"\b_\d+\b", "_diagram", text, count=1)  # the digraph's own id
    text = re.sub(r"\bcluster\d+(diagram|subsystems)\b", r"cluster_\1", text)
    text = re.sub(r"\bs\d+\b", sub, text)
    # Drake emits the edges in the order of a pointer-keyed map: sort each run of edge lines.
    out, run = [], []
    for line in text.splitlines():
        if "->" in line:
            run.append(line)
            continue
        out.extend(sorted(run))
        run = []
        out.append(line)
    out.extend(sorted(run))
    return "\n".join(out) + ("\n" if text.endswith("\n") else "")


def default_diagram_graphviz(max_depth: int = 1) -> str:
    from pmaf_drake.station import build_station, loggers_and_visualizers

    scenario = load_scenario(name=DEFAULT_SCENARIO)
    station = build_station(scenario, prebuild_callback=loggers_and_visualizers(scenario))
    return normalize_graphviz(station.diagram.GetGraphvizString(max_depth=max_depth))


def dot_path() -> Path:
    return DIAGRAM_DIR / f"{DEFAULT_SCENARIO}.dot"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--check", action="store_true", help="only check that the committed file is current")
    args = p.parse_args(argv)
    text = default_diagram_graphviz()
    if args.check:
        current = dot_path().read_text() if dot_path().exists() else ""
        if current != text:
            print(f"{dot_path()} is out of date: run python -m pmaf_drake.diagrams", file=sys.stderr)
            return 1
        print(f"{dot_path()} is up to date")
        return 0
    DIAGRAM_DIR.mkdir(exist_ok=True)
    dot_path().write_text(text)
    print(f"wrote {dot_path()}")
    dot = shutil.which("dot")
    if dot:
        for fmt in ("png", "svg"):
            out = dot_path().with_suffix(f".{fmt}")
            subprocess.run([dot, f"-T{fmt}", "-Gdpi=80" if fmt == "png" else "-Gdpi=72", str(dot_path()),
                            "-o", str(out)], check=True)
            print(f"wrote {out}")
    else:
        print("Graphviz 'dot' not found: install it (apt-get install graphviz) to render PNG/SVG")
    return 0


if __name__ == "__main__":
    sys.exit(main())
