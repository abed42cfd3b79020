"""Landing study (paper §X-C) on the SLAC test harness: surfaces tilted by an amount the
controller does not know (the squeeze check is tests/test_slac_landing.py).

    python -m pmaf_drake.sim.landing_study --out results/landing [--tilts 0 5 10 15] [--axis pitch|roll]

Writes ``<out>/landing_<axis>_<tilt>.png`` (Fig. 14 style), ``<out>/landing_study.json``.
"""
import argparse
import json
from pathlib import Path

import numpy as np

from pmaf_drake.slac.config import LandingConfig

# Landing spot of the study: in front of the start pose (absolute point (-0.757, 0.006, 0.618)),
# surface 17 cm lower; the controller believes it 1 cm lower than it is.
STUDY_SURFACE = [-0.70, 0.0, 0.45]
STUDY_ROUGH_HEIGHT = 0.44


def study_config(tilt_deg: float, axis: str = "pitch", **overrides) -> LandingConfig:
    rpy = [tilt_deg, 0.0, 0.0] if axis == "roll" else [0.0, tilt_deg, 0.0]
    kw = dict(surface_position=list(STUDY_SURFACE), surface_rpy_deg=rpy, target_xy=STUDY_SURFACE[:2],
              rough_height_m=STUDY_ROUGH_HEIGHT, start_tolerance_m=-1.0)
    kw.update(overrides)
    return LandingConfig(**kw)


def main(argv=None):
    from pmaf_drake.sim.landing_harness import run_landing_harness
    from pmaf_drake.plots.landing import plot_landing

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/landing")
    ap.add_argument("--tilts", type=float, nargs="+", default=[0.0, 5.0, 10.0, 15.0])
    ap.add_argument("--axis", choices=["pitch", "roll"], default="pitch",
                    help="pitch: surface tilted about world y (the hands' axis); roll: about world x")
    ap.add_argument("--duration", type=float, default=30.0)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for tilt in args.tilts:
        cfg = study_config(tilt, args.axis)
        h, logs, m = run_landing_harness(cfg, duration=args.duration)
        plot_landing(cfg, h.plant, h.scene, logs, out / f"landing_{args.axis}_{tilt:g}.png")
        row = {"axis": args.axis, "tilt_deg": tilt, "landed": m["landed"], **m["landing"],
               "sim_time_s": m["sim_time_s"], "wall_time_s": m["wall_time_s"]}
        rows.append(row)
        print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()
                          if k != "tray_gap_m"}), flush=True)
    path = out / f"landing_study_{args.axis}.json"
    path.write_text(json.dumps(rows, indent=1))
    print("wrote", path)


if __name__ == "__main__":
    main()
