"""Renders the dual-arm scene in Meshcat and screenshots it with headless Chromium.

    python models/tools/render_scene.py [out.png] [--landing] [--close] [--collision]

Needs the Debian package ``chromium``. Default output: docs/img/scene.png.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role, StartMeshcat  # noqa: E402
from pydrake.math import RigidTransform  # noqa: E402
from pydrake.systems.framework import DiagramBuilder  # noqa: E402

from pmaf_drake import scene  # noqa: E402


VIEWS = {
    False: (np.array([0.8, -0.45, 1.2]), np.array([-0.6, 0.0, 0.45])),   # overview from -x
    True: (np.array([-1.25, -0.25, 0.85]), np.array([-0.757, 0.0, 0.6])),  # close-up of the grasp
}


def main(argv: list[str]) -> None:
    args = [a for a in argv if not a.startswith("--")]
    out = Path(args[0]) if args else Path(__file__).resolve().parents[2] / "docs" / "img" / "scene.png"
    role = Role.kProximity if "--collision" in argv else Role.kIllustration
    landing = RigidTransform([0.5, 0.0, 0.35]) if "--landing" in argv else None
    meshcat = StartMeshcat()
    builder = DiagramBuilder()
    plant, scene_graph = scene.add_plant(builder)
    scene.add_dual_panda_scene(plant, landing_surface_pose=landing)
    MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, MeshcatVisualizerParams(role=role))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)
    camera, target = VIEWS["--close" in argv]
    meshcat.SetCameraPose(camera, target)
    diagram.ForcedPublish(context)
    time.sleep(0.5)
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        raise SystemExit("chromium not found (apt-get install chromium)")
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as profile:
        subprocess.run(
            [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--no-first-run", f"--user-data-dir={profile}", "--virtual-time-budget=10000",
             f"--screenshot={out}", "--window-size=1280,800", meshcat.web_url()],
            check=True, capture_output=True, timeout=120)
    print(f"wrote {out}")


if __name__ == "__main__":
    main(sys.argv[1:])
