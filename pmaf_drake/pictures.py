"""Makes the Meshcat pictures of the README and docs/running.md from real runs.

    python -m pmaf_drake.pictures [--out docs/img] [--only NAME[,NAME]]

Each picture is a run of a shipped scene through :func:`pmaf_drake.runner.run` (Meshcat on, plots
off) into a temporary folder, whose ``replay.html`` is opened in headless Chromium
(:mod:`pmaf_drake.tools.browser`), paused at the picture's time and screenshotted with the camera
every run starts with (1280 x 800). Needs the Debian package ``chromium``. About a minute per full
run on a 2-core machine.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

OUT = Path(__file__).resolve().parents[1] / "docs" / "img"


@dataclass(frozen=True)
class Picture:
    file: str
    scenario: str
    mode: str
    t: float          # the replay's time, s
    what: str


PICTURES = (
    Picture("full_run.png", "dual_arm_static_1", "full", 4.0,
            "a full run of the default scene 4 s in: every agent's predicted path, the best in red, the "
            "executed path in black, the task stack and the best agent on the panel"),
    Picture("replay_dyn_1.png", "dual_arm_dyn_1", "full", 6.0,
            "replay.html of dual_arm_dyn_1 at 6 s: the barrier of two spheres rising"),
    Picture("point_mass.png", "dual_arm_trap", "point_mass", 3.0,
            "replay.html of a point-mass run (the planner alone) of dual_arm_trap at 3 s"),
)


def make_picture(picture: Picture, out_dir: Path) -> Path:
    from pydrake.geometry import StartMeshcat

    from pmaf_drake.runner import run
    from pmaf_drake.scenario import load_scenario
    from pmaf_drake.tools.browser import screenshot_meshcat, seek_replay_js

    meshcat = StartMeshcat()
    with tempfile.TemporaryDirectory(prefix="pmaf_picture_") as tmp:
        run(load_scenario(picture.scenario), mode=picture.mode, meshcat=meshcat, output_dir=Path(tmp), plots=False)
        replay = Path(tmp) / "replay.html"
        return screenshot_meshcat(replay.as_uri(), out_dir / picture.file, before_js=seek_replay_js(picture.t))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pmaf_drake.pictures", description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(OUT), help=f"folder of the pictures (default {OUT})")
    ap.add_argument("--only", help="comma-separated file names, e.g. full_run.png")
    a = ap.parse_args(argv)
    wanted = set(a.only.split(",")) if a.only else None
    for picture in PICTURES:
        if wanted is None or picture.file in wanted:
            path = make_picture(picture, Path(a.out))
            print(f"wrote {path}: {picture.what}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
