"""Regenerates the shipped reach maps: ``python -m pmaf_drake.tools.reach_map [--out-dir DIR]``.

For the scenes' start joints it computes the wide map of the route check (``WIDE_GRID``) and cuts
the planner's map (``DEFAULT_GRID``) from it (:mod:`pmaf_drake.planning.reach`; about 6 minutes).
"""
from __future__ import annotations

import argparse
import pathlib

import numpy as np

from pmaf_drake.planning.reach import (DEFAULT_GRID, DEFAULT_MAP_FILE, WIDE_GRID, WIDE_MAP_FILE, compute_reach_map,
                                       save_reach_map, sub_map)
from pmaf_drake.robot import START_Q_LEFT, START_Q_RIGHT


def main(argv=None):
    ap = argparse.ArgumentParser(description="Regenerate the shipped reach maps (start joints of the scenes): the "
                                             "wide map of the route check and, cut from it, the planner's map.")
    ap.add_argument("--out-dir", default=str(DEFAULT_MAP_FILE.parent))
    args = ap.parse_args(argv)
    wide = compute_reach_map(START_Q_LEFT, START_Q_RIGHT, WIDE_GRID, progress=lambda s: print(s, flush=True))
    default = sub_map(wide, DEFAULT_GRID, START_Q_LEFT, START_Q_RIGHT)
    for rmap, name in ((wide, WIDE_MAP_FILE.name), (default, DEFAULT_MAP_FILE.name)):
        out = pathlib.Path(args.out_dir) / name
        save_reach_map(out, rmap)
        v = rmap.values
        print(f"wrote {out}: {v.shape} points, margin < 0.1 at {np.mean(v < 0.1):.0%}, out of reach at "
              f"{np.mean(v < 0):.0%}")


if __name__ == "__main__":
    main()
