"""Compares two batches' ``results.csv`` row by row, all columns but the clock's.

    python -m pmaf_drake.benchmark.compare BEFORE/results.csv AFTER/results.csv
    python -m pmaf_drake.benchmark.compare BEFORE/results.csv AFTER/results.csv --common --ignore task

Rows are matched by (scene, scene_set, planner, mode); every other column is compared as text (the
CSV holds what the runs wrote, so equal runs give equal text), except the ones that measure the
machine rather than the run: wall and CPU times, real-time factors and the per-cycle / per-step
durations (``task_wall_s`` and ``timing.*`` but the simulated time and the counts). Prints each
difference and a summary; exit 0 when the batches agree, 1 when they differ, 2 on bad input.
``--common`` compares only the rows both batches ran (a batch of the first scenes of a larger one;
the summary counts the rows left out), ``--ignore`` leaves named columns out (``task``, the run's
index in its batch, differs between batches of different sizes).
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

KEY = ("scene", "scene_set", "planner", "mode")
# timing.* columns that describe the run itself, not the machine: compared
RUN_TIMING = ("timing.sim_time_s", "timing.planner_predictions_started_early")


def is_clock_column(name: str) -> bool:
    """True for a column that measures the machine (wall/CPU time, speed), not the run."""
    if name == "task_wall_s":
        return True
    if not name.startswith("timing."):
        return False
    return name not in RUN_TIMING and not name.endswith(".n")


def read_rows(path: Path) -> tuple[list[str], dict[tuple, dict]]:
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        columns = list(reader.fieldnames or [])
        missing = [k for k in KEY if k not in columns]
        if missing:
            raise ValueError(f"{path}: no column(s) {', '.join(missing)}: not a batch's results.csv")
        rows = {}
        for row in reader:
            key = tuple(row[k] for k in KEY)
            if key in rows:
                raise ValueError(f"{path}: two rows for {dict(zip(KEY, key))}")
            rows[key] = row
    return columns, rows


def compare(before: Path, after: Path, common: bool = False, ignore=()) -> tuple[list[str], dict]:
    """(difference lines, summary) of two results.csv files; ``common``: only the rows in both,
    ``ignore``: columns left out."""
    cols_a, rows_a = read_rows(before)
    cols_b, rows_b = read_rows(after)
    left_out = 0
    if common:
        shared = set(rows_a) & set(rows_b)
        left_out = len(set(rows_a) | set(rows_b)) - len(shared)
        rows_a = {k: v for k, v in rows_a.items() if k in shared}
        rows_b = {k: v for k, v in rows_b.items() if k in shared}
    diffs = []
    for c in cols_a:
        if c not in cols_b:
            diffs.append(f"column {c}: only in {before}")
    for c in cols_b:
        if c not in cols_a:
            diffs.append(f"column {c}: only in {after}")
    compared = [c for c in cols_a if c in cols_b and c not in KEY and not is_clock_column(c) and c not in ignore]
    for key in sorted(set(rows_a) | set(rows_b)):
        name = "/".join(k for k in key if k)
        if key not in rows_b:
            diffs.append(f"{name}: only in {before}")
            continue
        if key not in rows_a:
            diffs.append(f"{name}: only in {after}")
            continue
        a, b = rows_a[key], rows_b[key]
        for c in compared:
            if a[c] != b[c]:
                diffs.append(f"{name}: {c}: {a[c]!r} -> {b[c]!r}")
    summary = {"rows": len(set(rows_a) & set(rows_b)), "columns_compared": len(compared),
               "columns_ignored": sorted(c for c in cols_a if is_clock_column(c)), "differences": len(diffs),
               "rows_left_out": left_out, "columns_left_out": sorted(set(ignore) & set(cols_a))}
    return diffs, summary


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pmaf_drake.benchmark.compare",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path)
    ap.add_argument("--common", action="store_true", help="compare only the rows both batches ran")
    ap.add_argument("--ignore", nargs="+", default=[], metavar="COLUMN", help="columns to leave out")
    args = ap.parse_args(argv)
    try:
        diffs, summary = compare(args.before, args.after, args.common, tuple(args.ignore))
    except (OSError, ValueError) as exc:
        print(f"compare: {exc}", file=sys.stderr)
        return 2
    for line in diffs:
        print(line)
    print(f"{summary['rows']} rows matched, {summary['columns_compared']} columns compared "
          f"(ignored, the clock's: {', '.join(summary['columns_ignored'])}): "
          f"{summary['differences']} difference(s)"
          + (f"; left out: {summary['rows_left_out']} rows not in both" if args.common else "")
          + (f", columns {', '.join(summary['columns_left_out'])}" if args.ignore else ""))
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
