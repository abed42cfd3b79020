"""Markdown report, tables and plots of a batch (Table III and IV of the paper, Fig. 11-like costs).

Aggregation rules (stated in the report too):

* the headline is task success (``success`` = ``task_success``, docs/task-success.md) with every
  failure classified (:func:`failure_classes`); the tables that stand beside the paper's (Table III
  and IV, the time limits, the per-scene table) count the paper's criterion (``paper_success``);
* success rate = successful runs / all runs, a crashed or timed-out task counting as a failure;
* path length, tracking error and best-agent switches are mean ± std (population std, as the
  paper's "1.99 ± 0.00" for APF's single success implies) **over the successful runs**;
* whole-body collision rate (``collision``, anything of the robots, tray or cup touching an
  obstacle) is over all runs; it is not computed in point-mass mode (no robot).
"""
from __future__ import annotations

import datetime as _dt
import math
import re
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

PLANNER_ORDER = ("cfp", "cf", "mfi", "apf")
PLANNER_LABEL = {"cfp": "CFP", "cf": "CF", "mfi": "MFI", "apf": "APF", "none": "none"}

# Paper Table III (30 random dynamic scenes, dual arm): success %, path length m, tracking error mm,
# best-agent switches; (mean, std) pairs, None = "-".
PAPER_TABLE_III = {
    "cfp": {"runs": 30, "success": 96.67, "path": (1.39, 0.07), "track": (2.7, 1.2), "switches": (0.57, 0.60)},
    "cf": {"runs": 30, "success": 53.33, "path": (1.32, 0.03), "track": (2.2, 0.4), "switches": None},
    "mfi": {"runs": 30, "success": 23.33, "path": (1.96, 0.22), "track": (63.7, 40.3), "switches": None},
    "apf": {"runs": 30, "success": 3.33, "path": (1.99, 0.00), "track": (11.1, 0.0), "switches": None},
}
# Paper Table IV, dual-arm static scenes: (success, path m, tracking mm, switches).
PAPER_TABLE_IV = {
    "dual_arm_static_1": {"label": "Dual Arm Static 1", "cfp": (True, 1.37, 1.9, 1), "cf": (True, 1.37, 1.3, None),
                          "mfi": (False, None, None, None), "apf": (False, None, None, None)},
    "dual_arm_static_2": {"label": "Dual Arm Static 2", "cfp": (True, 1.66, 2.0, 0), "cf": (True, 1.66, 1.6, None),
                          "mfi": (False, None, None, None), "apf": (False, None, None, None)},
    "dual_arm_trap": {"label": "Dual Arm Static 3 (trap)", "cfp": (True, 1.51, 2.4, 1),
                      "cf": (True, 1.67, 2.2, None), "mfi": (True, 2.35, 0.9, None),
                      "apf": (False, None, None, None)},
}
# Straight-line start-goal distances (the authors' scenes, docs/authors-code.md), for reading path lengths.
STRAIGHT_LINE_M = {"static": 1.2596, "dynamic": 1.2700}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _num(v) -> Optional[float]:
    if v is None or isinstance(v, str):
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def mean_std(values) -> Optional[tuple[float, float, int]]:
    a = np.array([x for x in (_num(v) for v in values) if x is not None], dtype=float)
    if a.size == 0:
        return None
    return float(np.mean(a)), float(np.std(a)), int(a.size)


def _fmt_ms(ms, digits=2) -> str:
    if ms is None:
        return "–"
    return f"{ms[0]:.{digits}f} ± {ms[1]:.{digits}f}"


def _truthy(v) -> bool:
    return v is True or v == 1 or v == "True"


def _falsy(v) -> bool:
    """False as read back from results.csv ('False', 0); None / empty (not recorded) is not false."""
    return v is not None and v != "" and not _truthy(v)


def planner_order(rows) -> list[str]:
    present = []
    for r in rows:
        if r.get("planner") not in present:
            present.append(r.get("planner"))
    return [p for p in PLANNER_ORDER if p in present] + [p for p in present if p not in PLANNER_ORDER]


def _paper_ok(r: dict) -> bool:
    """The run meets the paper's criterion (``paper_success``; a crashed task does not)."""
    return r.get("status", "ok") == "ok" and _truthy(r.get("paper_success"))


# The failure classes of the task, in the order a run is given its primary class.
FAILURE_CLASSES = ("robot moved into an obstacle", "an obstacle struck a still or retreating part", "cup slid off",
                   "tray short of the goal", "limits exceeded", "crashed or timed out")
# A part counts as still or moving away when its speed toward the obstacle at first contact is at
# most this (m/s): a robot standing still or retreating at 1 cm/s cannot have driven into it.
STILL_SPEED_MPS = 0.01


def failure_classes(r: dict) -> list:
    """Every failure class of a (flattened) result row, in FAILURE_CLASSES order; [] for a success.

    Contact: by the contacting body's speed toward the obstacle at first contact
    (``first_contact.body_speed_toward_obstacle_mps``): above STILL_SPEED_MPS the robot moved into
    the obstacle, otherwise the obstacle struck a part that was still or moving away. Limits: a
    commanded velocity, acceleration or jerk over its limit, or a joint out of its range."""
    if r.get("status", "ok") != "ok":
        return [FAILURE_CLASSES[5]]
    if _truthy(r.get("success")):
        return []
    out = []
    if _truthy(r.get("collision")):
        v = _num(r.get("first_contact.body_speed_toward_obstacle_mps"))
        out.append(FAILURE_CLASSES[1] if v is not None and v <= STILL_SPEED_MPS else FAILURE_CLASSES[0])
    if _falsy(r.get("cup_on_tray")):
        out.append(FAILURE_CLASSES[2])
    settled = r.get("tray_settled")
    if _falsy(r.get("tray_at_goal")) or _falsy(settled) or _falsy(r.get("landed")):
        out.append(FAILURE_CLASSES[3])
    if _falsy(r.get("within_limits")) or _truthy(r.get("joint_limit_violation")):
        out.append(FAILURE_CLASSES[4])
    return out


def _short_reasons(rows: Sequence[dict]) -> dict:
    """{reason: runs} of the runs whose tray ended short, the reason their failure_reason gives."""
    out = {}
    for r in rows:
        if FAILURE_CLASSES[3] in failure_classes(r):
            failures = [r.get(f"failures.{k}") for k in range(16) if r.get(f"failures.{k}")]
            why = next((f for f in failures if "tray" in str(f) or "passage" in str(f)), r.get("failure_reason"))
            # the numbers vary run to run: group by the words around them
            key = re.sub(r"\d+(\.\d+)?", "…", str(why)) if why else "no reason given"
            out[key] = out.get(key, 0) + 1
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


def table_task_success(rows: Sequence[dict]) -> str:
    """Per mode and planner: task success, the paper's criterion, commands inside the Panda's limits,
    and the failure classes (runs in each class, a run in every class it fails; primary = the first
    class of FAILURE_CLASSES it falls in)."""
    lines = ["| mode | planner | runs | task success [%] | paper criterion [%] | inside the Panda's limits [%] | "
             + " | ".join(f"{c} (runs; primary)" for c in FAILURE_CLASSES) + " |",
             "|---|---|---|---|---|---|" + "---|" * len(FAILURE_CLASSES)]
    modes = [m for m in ("point_mass", "kinematic", "full") if any(r.get("mode") == m for r in rows)]
    notes = []
    for mode, p in [(m, p) for m in modes for p in planner_order(rows)]:
        rs = [r for r in rows if r.get("planner") == p and r.get("mode") == mode]
        if not rs:
            continue
        n = len(rs)
        task = sum(1 for r in rs if r.get("status", "ok") == "ok" and _truthy(r.get("success")))
        paper = sum(1 for r in rs if _paper_ok(r))
        has_limits = any(r.get("within_limits") not in (None, "") for r in rs)
        within = (f"{100.0 * sum(1 for r in rs if _truthy(r.get('within_limits'))) / n:.1f}" if has_limits else "–")
        classes = [failure_classes(r) for r in rs]
        cells = [f"{sum(c in cl for cl in classes)}; {sum(bool(cl) and cl[0] == c for cl in classes)}"
                 for c in FAILURE_CLASSES]
        lines.append(f"| {mode} | {PLANNER_LABEL.get(p, p)} | {n} | {100.0 * task / n:.1f} | {100.0 * paper / n:.1f} "
                     f"| {within} | " + " | ".join(cells) + " |")
        short = _short_reasons(rs)
        if short:
            notes.append(f"- {mode}, {PLANNER_LABEL.get(p, p)}, tray short of the goal: "
                         + "; ".join(f"{why} ({k})" for why, k in short.items()))
    return "\n".join(lines + ([""] + notes if notes else [])) + "\n"


def _success_within_workspace(r: dict) -> bool:
    """Successful and never outside the scene's workspace limits (the paper's Fig. 2 counts leaving
    them as failure; ``paper_success`` itself follows the authors' criterion and reports them beside)."""
    if r.get("status", "ok") != "ok" or not _paper_ok(r):
        return False
    return not _truthy(r.get("left_workspace")) and not (_num(r.get("workspace_violation_m")) or 0.0) > 1e-3


def _contact_parts(r: dict):
    """{'carried', 'arm'} subset touched in a run, from the flattened ``contacts.<model>/<body>``
    columns (tray and cup models = carried, anything else = arm/hand); None when the run predates
    the ``contacts`` metric (no ``min_clearance_body`` column)."""
    if r.get("min_clearance_body") in (None, ""):
        return None
    out = set()
    for k, v in r.items():
        if k.startswith("contacts.") and _num(v) is not None and _num(v) < 0:
            model = k[len("contacts."):].split("/", 1)[0]
            out.add("carried" if model in ("tray", "cup") else "arm")
    return out


def summarize(rows: Sequence[dict]) -> dict:
    """Per (mode, planner) over the given rows: counts, rates and mean ± std over successes."""
    out = {}
    for mode in sorted({r.get("mode") for r in rows}):
        for p in planner_order(rows):
            rs = [r for r in rows if r.get("mode") == mode and r.get("planner") == p]
            if not rs:
                continue
            ok = [r for r in rs if _paper_ok(r)]
            # Point-mass mode has no body: its `collision` is the control sphere's (counted apart).
            coll = [r.get("collision") for r in rs if r.get("mode") != "point_mass"]
            known = [c for c in coll if c is not None and c != ""]
            cp_hit = [r for r in rs if (_num(r.get("control_point_clearance_m")) is not None
                                        and _num(r.get("control_point_clearance_m")) < 0)]
            ok_ws = [r for r in rs if _success_within_workspace(r)]
            # full mode: successes whose tray also ended at the goal (None: column absent)
            at_goal = [r for r in ok if _truthy(r.get("tray_at_goal"))]
            has_at_goal = any(r.get("tray_at_goal") not in (None, "") for r in rs)
            parts = [_contact_parts(r) for r in rs if r.get("mode") != "point_mass"]
            parts = [c for c in parts if c is not None]
            out[(mode, p)] = {
                "runs": len(rs),
                "successes": len(ok),
                "success_rate": 100.0 * len(ok) / len(rs),
                "success_rate_within_workspace": 100.0 * len(ok_ws) / len(rs),
                "success_rate_tray_at_goal": (100.0 * len(at_goal) / len(rs)) if has_at_goal else None,
                "path": mean_std(r.get("path_length_m") for r in ok),
                "track": mean_std(r.get("tracking_error_mm.mean") for r in ok),
                "switches": mean_std(r.get("agent_switches") for r in ok),
                "collision_rate": (100.0 * sum(_truthy(c) for c in known) / len(known)) if known else None,
                "control_sphere_hits": len(cp_hit),
                # of the runs whose `contacts` were recorded: share with the carried tray or cup /
                # an arm or hand in an obstacle
                "carried_contact_rate": (100.0 * sum("carried" in c for c in parts) / len(parts)) if parts else None,
                "arm_contact_rate": (100.0 * sum("arm" in c for c in parts) / len(parts)) if parts else None,
                "not_reached": sum(1 for r in rs if r.get("status") == "ok" and not _truthy(r.get("reached_goal"))),
                "task_failures": sum(1 for r in rs if r.get("status") != "ok"),
                "joint_limit": sum(1 for r in rs if _truthy(r.get("joint_limit_violation"))),
                "workspace": sum(1 for r in rs if "workspace" in str(r.get("failure_reason") or "")
                                 or (_num(r.get("workspace_violation_m")) or 0.0) > 1e-3),
            }
    return out


def table_iii(rows: Sequence[dict]) -> str:
    """Markdown Table III (ours next to the paper's) for the dynamic rows, one block per mode."""
    dyn = [r for r in rows if r.get("scene_set", "dynamic") == "dynamic"]
    if not dyn:
        return "_No dynamic scenes in this batch._\n"
    s = summarize(dyn)
    lines = ["| mode | planner | runs | paper criterion [%] (paper) | paper criterion within workspace limits [%] "
             "| paper criterion with the tray at the goal [%] "
             "| path length [m] (paper) | tracking error [mm] (paper) "
             "| best-agent switches (paper) | whole-body collision [%] | control-sphere hits | goal not reached "
             "| left workspace | joint limits | crashed/timeout |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for (mode, p), v in s.items():
        pp = PAPER_TABLE_III.get(p)
        paper = (lambda key, d=2: f" ({_fmt_ms(pp[key], d)})" if pp and pp[key] else " (–)")
        sw = _fmt_ms(v["switches"]) if p == "cfp" else "–"
        psucc = f" ({pp['success']:.2f})" if pp else ""
        coll = "n/a (point mass)" if v["collision_rate"] is None and mode == "point_mass" else (
            "–" if v["collision_rate"] is None else f"{v['collision_rate']:.1f}")
        if v["carried_contact_rate"] is not None:
            coll += f" (tray/cup {v['carried_contact_rate']:.0f}, arms {v['arm_contact_rate']:.0f})"
        lines.append(
            f"| {mode} | {PLANNER_LABEL.get(p, p)} | {v['runs']} | {v['success_rate']:.2f}"
            f"{psucc} | {v['success_rate_within_workspace']:.2f} "
            f"| {'–' if v['success_rate_tray_at_goal'] is None else format(v['success_rate_tray_at_goal'], '.2f')} "
            f"| {_fmt_ms(v['path'])}{paper('path')} | {_fmt_ms(v['track'], 1)}{paper('track', 1)} "
            f"| {sw}{paper('switches')} | {coll} | {v['control_sphere_hits']} | {v['not_reached']} "
            f"| {v['workspace']} | {v['joint_limit']} | {v['task_failures']} |")
    return "\n".join(lines) + "\n"


ROBOT_MODES = ("full", "kinematic")   # the modes with arms (and a tray) in the loop


def table_carried(rows: Sequence[dict]) -> str:
    """Full and kinematic mode: what happened to the carried tray and cup, per mode and planner (all
    rows of the batch; kinematic mode carries them rigidly, so it loses no cup: "–").

    Columns, each over all runs of the planner: success with the tray at the goal; the planned point
    at the goal with the control sphere never in an obstacle (the planner's part done, whatever the
    arms did); success with nothing touching an obstacle (``collision`` false); runs that lost the
    cup; successes whose tray ended short of the goal (``tray_at_goal`` false)."""
    full = [r for r in rows if r.get("mode") in ROBOT_MODES]
    if not full:
        return "_No full-mode or kinematic-mode runs in this batch._\n"
    lines = ["| mode | planner | runs | paper criterion with the tray at the goal [%] | goal reached, control sphere clear [%] "
             "| paper criterion without any contact [%] | cup lost (runs) | paper successes with the tray short of the goal (runs) |",
             "|---|---|---|---|---|---|---|---|"]
    for mode, p in [(m, p) for m in ROBOT_MODES for p in planner_order(full)]:
        rs = [r for r in full if r.get("planner") == p and r.get("mode") == mode]
        if not rs:
            continue
        ok = [r for r in rs if r.get("status", "ok") == "ok" and _paper_ok(r)]

        def pct(runs, pred):
            return 100.0 * sum(1 for r in runs if pred(r)) / len(rs)

        def clear(r):
            c = _num(r.get("control_point_clearance_m"))
            return c is not None and c >= 0.0

        reached_clear = pct(rs, lambda r: r.get("status", "ok") == "ok" and _truthy(r.get("reached_goal")) and clear(r))
        lines.append(
            f"| {mode} | {PLANNER_LABEL.get(p, p)} | {len(rs)} | {pct(ok, lambda r: _truthy(r.get('tray_at_goal'))):.0f} "
            f"| {reached_clear:.0f} | {pct(ok, lambda r: _falsy(r.get('collision'))):.0f} "
            f"| {sum(_falsy(r.get('cup_on_tray')) for r in rs) if mode == 'full' else '–'} "
            f"| {sum(not _truthy(r.get('tray_at_goal')) for r in ok)} |")
    return "\n".join(lines) + "\n"


def table_iv(rows: Sequence[dict]) -> str:
    """Markdown Table IV: per static scene and planner, ours | paper."""
    st = [r for r in rows if r.get("scene_set") == "static"]
    if not st:
        return "_No static scenes in this batch (add --static)._\n"
    lines = ["| scene | mode | planner | paper criterion (paper) | within workspace limits | tray at the goal "
             "| path length [m] (paper) | tracking error [mm] (paper) | best-agent switches (paper) | failure reason |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    scenes = []
    for r in st:
        if r["scene"] not in scenes:
            scenes.append(r["scene"])
    for scene in scenes:
        paper = PAPER_TABLE_IV.get(scene, {})
        label = paper.get("label", scene)
        for r in sorted((r for r in st if r["scene"] == scene),
                        key=lambda r: (r.get("mode"), list(PLANNER_ORDER + (r.get("planner"),)).index(r.get("planner")))):
            p = r.get("planner")
            pp = paper.get(p)
            ok = _paper_ok(r)

            def cell(v, d):
                return "–" if v is None else f"{v:.{d}f}"

            ours_path = cell(_num(r.get("path_length_m")), 2) if ok else "–"
            ours_track = cell(_num(r.get("tracking_error_mm.mean")), 1) if ok else "–"
            sw = _num(r.get("agent_switches"))
            ours_sw = (f"{int(sw)}" if sw is not None else "–") if (ok and p == "cfp") else "–"
            if pp:
                p_succ = "Yes" if pp[0] else "No"
                p_path, p_track = cell(pp[1], 2), cell(pp[2], 1)
                p_sw = "–" if pp[3] is None else str(pp[3])
            else:
                p_succ = p_path = p_track = p_sw = "–"
            reason = "" if ok else str(r.get("failure_reason") or "")
            # The paper counts leaving the workspace as failure (Fig. 2); `success` follows the
            # authors' code, so a success outside the limits says by how much.
            if not ok:
                ws = "–"
            elif _success_within_workspace(r):
                ws = "Yes"
            else:
                v = _num(r.get("workspace_violation_m"))
                ws = "No" + (f" ({v:.2f} m out)" if v is not None and v > 1e-3 else "")
            tray = ("Yes" if _truthy(r.get("tray_at_goal")) else "No") if (ok and r.get("mode") in ROBOT_MODES) else "–"
            lines.append(f"| {label} | {r.get('mode')} | {PLANNER_LABEL.get(p, p)} | {'Yes' if ok else 'No'} ({p_succ}) "
                         f"| {ws} | {tray} | {ours_path} ({p_path}) | {ours_track} ({p_track}) | {ours_sw} ({p_sw}) "
                         f"| {reason} |")
    return "\n".join(lines) + "\n"


def _solved(r: dict) -> bool:
    """A run that did the whole job: success, and in full or kinematic mode the tray at the goal."""
    if r.get("status", "ok") != "ok" or not _paper_ok(r):
        return False
    return r.get("mode") not in ROBOT_MODES or _truthy(r.get("tray_at_goal"))


def table_per_scene(rows: Sequence[dict]) -> str:
    """Per planner and mode, over the dynamic scenes every planner of the batch ran: the scenes it
    solves (success; full mode: with the tray at the goal) that no other planner solves, and the scenes
    it does not solve that some other planner does."""
    dyn = [r for r in rows if r.get("scene_set", "dynamic") == "dynamic"]
    out = ["| mode | planner | scenes | solved | solved by it alone | solved by another, not by it |",
           "|---|---|---|---|---|---|"]
    n_lines = 0
    for mode in sorted({str(r.get("mode")) for r in dyn}):
        by_scene: dict = {}
        for r in dyn:
            if str(r.get("mode")) == mode:
                by_scene.setdefault(r.get("scene"), {})[r.get("planner")] = _solved(r)
        planners = planner_order([r for r in dyn if str(r.get("mode")) == mode])
        if len(planners) < 2:
            continue
        common = [v for v in by_scene.values() if all(p in v for p in planners)]
        for p in planners:
            alone = sum(v[p] and not any(v[q] for q in planners if q != p) for v in common)
            missed = sum((not v[p]) and any(v[q] for q in planners if q != p) for v in common)
            out.append(f"| {mode} | {PLANNER_LABEL.get(p, p)} | {len(common)} | {sum(v[p] for v in common)} "
                       f"| {alone} | {missed} |")
            n_lines += 1
    if not n_lines:
        return "_Needs at least two planners on the same dynamic scenes._\n"
    return "\n".join(out) + "\n"


def success_vs_time_limit(rows: Sequence[dict], limits=(10.0, 15.0, 20.0, 30.0, 40.0)) -> str:
    """Success rate [%] if the run had to reach the goal within T s (from the same runs' time_to_goal_s).

    The paper does not give its time limit; a planner that waits for a moving barrier to leave
    (APF) succeeds late, so its success rate depends strongly on it.
    """
    dyn = [r for r in rows if r.get("scene_set", "dynamic") == "dynamic"]
    if not dyn:
        return "_No dynamic scenes._\n"
    lines = ["| mode | planner | " + " | ".join(f"≤ {T:g} s" for T in limits) + " |",
             "|---|---|" + "---|" * len(limits)]
    for mode in sorted({r.get("mode") for r in dyn}):
        for p in planner_order(dyn):
            rs = [r for r in dyn if r.get("mode") == mode and r.get("planner") == p]
            if not rs:
                continue
            cells = []
            for T in limits:
                ok = sum(1 for r in rs if _paper_ok(r) and _num(r.get("time_to_goal_s")) is not None
                         and _num(r.get("time_to_goal_s")) <= T)
                cells.append(f"{100.0 * ok / len(rs):.1f}")
            lines.append(f"| {mode} | {PLANNER_LABEL.get(p, p)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def failure_breakdown(rows: Sequence[dict], limit: int = 20) -> str:
    from collections import Counter

    c = Counter((r.get("planner"), str(r.get("failure_reason") or "(no reason recorded)"))
                for r in rows if not _paper_ok(r))
    if not c:
        return "_No failures._\n"
    lines = ["| planner | failure reason | runs |", "|---|---|---|"]
    for (p, reason), n in sorted(c.items(), key=lambda kv: (-kv[1], kv[0]))[:limit]:
        lines.append(f"| {PLANNER_LABEL.get(p, p)} | {reason} | {n} |")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------------------------
# Plots
# ----------------------------------------------------------------------------------------------


def plot_success(rows: Sequence[dict], path: str | Path) -> Path:
    """Bar chart: success rate per planner on the dynamic scenes (per mode) next to the paper's."""
    plt = _plt()
    dyn = [r for r in rows if r.get("scene_set", "dynamic") == "dynamic"]
    s = summarize(dyn)
    planners = planner_order(dyn)
    modes = sorted({m for m, _ in s})
    series = [(f"ours ({m})", [s.get((m, p), {}).get("success_rate", np.nan) for p in planners]) for m in modes]
    series.append(("paper (30 scenes)", [PAPER_TABLE_III.get(p, {}).get("success", np.nan) for p in planners]))
    fig, ax = plt.subplots(figsize=(7, 4))
    w = 0.8 / len(series)
    x = np.arange(len(planners))
    for k, (label, vals) in enumerate(series):
        bars = ax.bar(x + (k - (len(series) - 1) / 2) * w, vals, w, label=label)
        for b, v in zip(bars, vals):
            if np.isfinite(v):
                ax.text(b.get_x() + b.get_width() / 2, v + 1, f"{v:.0f}", ha="center", fontsize=8)
    n = {p: s.get((modes[0], p), {}).get("runs", 0) for p in planners} if modes else {}
    ax.set_xticks(x, [f"{PLANNER_LABEL.get(p, p)}\n(n={n.get(p, 0)})" for p in planners])
    ax.set_ylabel("paper criterion met [%]")
    ax.set_ylim(0, 110)
    ax.set_title("Random dynamic scenes: the paper's criterion per planner")
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def extract_agent_costs(logs) -> Optional[tuple[np.ndarray, np.ndarray, Optional[np.ndarray]]]:
    """(t (N,), costs (N, n_a), best (N,) or None) from a run's logs, or None when there are none.

    Understands the full-mode logger layout (``logs['agent_costs'] = (t, data)``) and dict/array
    layouts of the point-mass logs (``agent_costs``/``costs`` with ``t``/``time``/``times``).
    """
    if not isinstance(logs, dict):
        return None

    def as_pair(v):
        if isinstance(v, tuple) and len(v) == 2:
            return np.asarray(v[0], dtype=float).ravel(), np.asarray(v[1], dtype=float)
        return None, np.asarray(v, dtype=float)

    src = logs
    for nested in ("trajectories", "logs"):  # point-mass mode keeps its arrays under "trajectories"
        if isinstance(logs.get(nested), dict) and not any(k in logs for k in ("agent_costs", "costs")):
            src = logs[nested]
            break
    for key in ("agent_costs", "costs", "cost"):
        if key in src and src[key] is not None:
            t, c = as_pair(src[key])
            break
    else:
        return None
    if c.ndim == 1:
        c = c[:, None]
    if t is None:
        for tk in ("t", "time", "times", "planner_t", "cycle_t"):
            if tk in src and np.size(src[tk]) == c.shape[0]:
                t = np.asarray(src[tk], dtype=float).ravel()
                break
        else:
            t = np.arange(c.shape[0], dtype=float)
    best = None
    for bk in ("best_agent", "best"):
        if bk in src and src[bk] is not None:
            _, b = as_pair(src[bk])
            b = np.asarray(b, dtype=float).ravel()
            if b.size == c.shape[0]:
                best = b
            break
    if c.size == 0:
        return None
    return t, c, best


def _smooth(y: np.ndarray, window: int = 10) -> np.ndarray:
    """Gaussian-weighted moving average (as Fig. 11: window 10), NaN-aware, along axis 0."""
    if window <= 1 or y.shape[0] < 2:
        return y
    k = np.arange(window) - (window - 1) / 2
    w = np.exp(-0.5 * (k / (window / 5.0)) ** 2)  # MATLAB smoothdata 'gaussian' uses sigma = window / 5
    out = np.empty_like(y, dtype=float)
    yy = np.where(np.isfinite(y), y, 0.0)
    mm = np.isfinite(y).astype(float)
    for j in range(y.shape[1]):
        num = np.convolve(yy[:, j], w, mode="same")
        den = np.convolve(mm[:, j], w, mode="same")
        out[:, j] = np.where(den > 1e-12, num / np.maximum(den, 1e-12), np.nan)
    return out


def plot_agent_costs(t, costs, best, path: str | Path, title: str = "", names: Optional[Sequence[str]] = None) -> Path:
    """Cost of every agent per planning cycle (smoothed as Fig. 11), best-agent stretches shaded."""
    plt = _plt()
    costs = np.asarray(costs, dtype=float)
    t = np.asarray(t, dtype=float)
    fig, ax = plt.subplots(figsize=(9, 4.5))
    sm = _smooth(costs, 10)
    cmap = plt.get_cmap("tab10")
    n_a = costs.shape[1]
    for j in range(n_a):
        label = names[j] if names is not None and j < len(names) else f"agent {j}"
        ax.plot(t, sm[:, j], lw=1.2, color=cmap(j % 10), label=label)
    if best is not None and np.size(best) == t.size:
        b = np.asarray(best, dtype=float)
        start = 0
        for k in range(1, b.size + 1):
            if k == b.size or b[k] != b[start]:
                if b[start] >= 0:
                    ax.axvspan(t[start], t[min(k, b.size - 1)], color=cmap(int(b[start]) % 10), alpha=0.12, lw=0)
                start = k
    finite = sm[np.isfinite(sm)]
    if finite.size and finite.max() / max(finite[finite > 0].min() if (finite > 0).any() else 1, 1e-9) > 1e3:
        ax.set_yscale("log")
    ax.set_xlabel("time [s]" if t.size and t[-1] != t.size - 1 else "planning cycle")
    ax.set_ylabel("agent cost (Eqs. 35-37)")
    ax.set_title(title or "Cost of every agent over time (Gaussian moving average, window 10); "
                 "shading = best agent")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# ----------------------------------------------------------------------------------------------
# The report
# ----------------------------------------------------------------------------------------------


def write_report(rows: Sequence[dict], out_dir: str | Path, command: str = "", wall_s: Optional[float] = None,
                 notes: str = "") -> Path:
    """Writes report.md and the PNG plots into ``out_dir``; returns the report's path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plots = []
    if any(r.get("scene_set", "dynamic") == "dynamic" for r in rows):
        plots.append(plot_success(rows, out / "success_rate.png"))
    for npz in sorted((out / "logs").glob("*__agent_costs.npz")) if (out / "logs").is_dir() else []:
        d = np.load(npz)
        scene, planner = npz.name.split("__")[:2]
        best = d["best"] if d["best"].size else None
        names = [f"{j}: {n}" for j, n in enumerate(d["names"])] if "names" in d and d["names"].size else None
        plots.append(plot_agent_costs(d["t"], d["costs"], best, out / f"agent_costs_{scene}_{planner}.png",
                                      names=names,
                                      title=f"{scene} ({PLANNER_LABEL.get(planner, planner)}): cost per agent "
                                            "(smoothed, window 10); shading = best agent"))
    n_scenes = len({r.get("scene") for r in rows})
    modes = sorted({str(r.get("mode")) for r in rows})
    text = [
        "# pmaf-drake benchmark report",
        "",
        f"- date: {_dt.datetime.now(_dt.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}",
        f"- command: `{command}`" if command else "- command: (library call)",
        f"- runs: {len(rows)} ({n_scenes} scenes × {len(planner_order(rows))} planners, mode {', '.join(modes)})",
    ]
    if wall_s is not None:
        text.append(f"- wall time: {wall_s:.0f} s")
    text += [
        "",
        "## Task success",
        "",
        "Task success (`success`): the tray at the goal and settled, the cup on it, nothing of the arms, hands, tray"
        " or cup ever touching an obstacle (checked at every 1 ms plant step), the joints in range and every command"
        " inside the Panda's velocity, acceleration and jerk limits; beside it the paper's criterion and every"
        " failure by class (docs/task-success.md).",
        "",
        table_task_success(rows),
        "## Table III — random dynamic scenes",
        "",
        "The paper's criterion (`paper_success`) throughout this table, for comparison with the paper. Ours next to the paper's (in parentheses: 30 scenes, the authors' simulator). Success rate over all runs;"
        " path length, tracking error and switches are mean ± std over the successful runs; whole-body collision"
        " rate over all runs (the paper's planners guard only the 5 cm control sphere). Straight-line start-goal"
        f" distance of the generated scenes: {STRAIGHT_LINE_M['dynamic']} m.",
        "",
        table_iii(rows),
        "### Success rate vs time limit",
        "",
        "The same runs, counting a success only if the goal was reached within T seconds (the paper does not"
        " state its limit; our scenes run for their `duration`).",
        "",
        success_vs_time_limit(rows),
        "### Full and kinematic mode: the carried tray and cup",
        "",
        "Over all runs of each mode and planner: the tray ending at the goal, the planner's part alone (goal reached with"
        " the control sphere clear), success with nothing of the robots, tray or cup touching an obstacle, runs"
        " that lost the cup (full mode; kinematic mode carries it rigidly), and successes (the authors' criterion)"
        " whose tray ended short of the goal.",
        "",
        table_carried(rows),
        "### Per scene: what each planner solves that the others do not",
        "",
        "Over the dynamic scenes every planner of the batch ran; a scene counts as solved by a run with success"
        " (full and kinematic mode: and the tray at the goal).",
        "",
        table_per_scene(rows),
        "## Table IV — static scenes",
        "",
        "Ours (paper in parentheses). Dual Arm Static 3 is the trap scene (`dual_arm_trap`). Straight-line"
        f" distance {STRAIGHT_LINE_M['static']} m.",
        "",
        table_iv(rows),
        "## Failures",
        "",
        failure_breakdown(rows),
        "## Definitions",
        "",
        "- task success (`success`): every condition of docs/task-success.md; the failure classes: the robot moved"
        " into an obstacle (the contacting part moved toward it faster than 1 cm/s at first contact), an obstacle"
        " struck a part that was still or moving away, the cup slid off, the tray ended short of the goal (the"
        " reasons listed below the table), limits exceeded (a command over the Panda's limits or a joint out of"
        " range), a crashed or timed-out task.",
        "- paper criterion (`paper_success`, the tables beside the paper's): goal reached within the scene's"
        " duration, the control sphere never inside an obstacle, no joint"
        " outside its range (full mode also: tray held, cup on the tray; kinematic mode carries them rigidly)"
        " — `pmaf_drake/metrics.py`;"
        " a crashed or timed-out task is a failure (the authors' criterion). \"success within"
        " workspace limits\" also requires the control point never to leave the scene's workspace limits by more"
        " than 1 mm, as the paper's Fig. 2 counts it.",
        "- tracking error: time mean of ‖p_ref − p_a‖ (the controller's absolute error); point-mass mode has no"
        " controller, so it is empty there.",
        "- best-agent switches: changes of the best agent id (the first choice does not count); CFP only.",
        "- the failure columns count runs (a run can fail for several reasons): control sphere inside an obstacle,"
        " goal not reached within the duration, the control point outside the scene's workspace limits (the"
        " paper counts that as a failure, Fig. 2), a joint outside its range, a crashed or timed-out task.",
        "",
    ]
    if notes:
        text += ["## Notes", "", notes, ""]
    if plots:
        text += ["## Plots", ""] + [f"![{p.stem}]({p.name})" for p in plots] + [""]
    path = out / "report.md"
    path.write_text("\n".join(text))
    return path
