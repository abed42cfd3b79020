"""What ``run_scenario.py`` prints on a terminal: the progress line while a run goes, and a short
human summary of its ``metrics.json`` at the end (``--json`` prints the machine line instead)."""
from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np


def _f(value, fmt: str, unit: str = "", none: str = "n/a") -> str:
    return none if value is None else f"{value:{fmt}}{unit}"


class RunProgress:
    """The updating progress line of a run (tqdm): simulated time out of the duration, the
    real-time factor, the distance of the tray (point-mass mode: the control point) to the goal and
    the planner's best agent. Call it as the runner's ``progress(t, position, best_agent)``."""

    def __init__(self, scenario, mode: str, stream):
        from tqdm import tqdm

        self.goal = np.asarray(scenario.goal.position, float)
        self.names = scenario.planner.agent_heuristics() if scenario.planner.kind != "none" else []
        self.what = "point" if mode == "point_mass" else "tray"
        # a terminal that reports no size (0 x 0) gets 100 x 20: tqdm would draw nothing at all
        size = shutil.get_terminal_size((100, 20))
        self.bar = tqdm(total=float(scenario.duration), file=stream, leave=False, ncols=size.columns or 100,
                        nrows=size.lines or 20,
                        bar_format="|{bar:12}| {desc}", desc=scenario.name, mininterval=0.2)
        self.name = scenario.name
        self.wall0 = None

    def __call__(self, t: float, position, best_agent) -> None:
        now = time.perf_counter()
        if self.wall0 is None:
            self.wall0 = now - 1e-9
        rtf = t / (now - self.wall0) if t > 0 else 0.0
        parts = [f"{self.name} {t:.1f}/{self.bar.total:.0f} s", f"x{rtf:.2f} real time",
                 f"{self.what} {np.linalg.norm(np.asarray(position) - self.goal):.2f} m from goal"]
        if best_agent is not None and best_agent >= 0:
            name = self.names[best_agent] if best_agent < len(self.names) else ""
            parts.append(f"agent {best_agent}" + (f" {name}" if name else ""))
        self.bar.set_description_str(", ".join(parts), refresh=False)
        self.bar.update(max(0.0, min(t, self.bar.total) - self.bar.n))

    def close(self) -> None:
        self.bar.close()


def _result_line(m: dict) -> str:
    """The task's result (``success`` = ``task_success``), the first failed condition and how many
    more, and the paper's criterion beside it."""
    why = m.get("failure_reason")
    ok = m.get("task_success", m.get("success"))
    line = f"{'success' if ok else 'failed'} (the whole task)"
    if not ok and why:
        line += f": {why}"
        more = len(m.get("failures") or []) - 1
        if more > 0:
            line += f" (and {more} more failed condition{'s' if more > 1 else ''})"
    if m.get("paper_success") is not None:
        line += f"; paper criterion: {'success' if m['paper_success'] else 'failed'}"
    return line


def _limits_line(limits: dict) -> str:
    """Peak |commanded| / limit of velocity, acceleration and jerk, with the time over each."""
    parts = []
    for name, v in limits.items():
        part = f"{name} {v['peak_ratio']:.2f}"
        if v["over_s"] > 0:
            part += f" ({v['over_s']:.3f} s over)"
        parts.append(part)
    return "peak commanded " + ", ".join(parts) + " times the Panda's limits"


def human_summary(m: dict, output_dir: Path | None = None, files=()) -> str:
    """A few lines a person reads after a run: the result and why not, times and path, the
    closest approach and what made it, the cup, the landing, perception, the files written."""
    timing = m.get("timing") or {}
    head = f"{m.get('scenario')}: {m.get('mode', '').replace('_', '-')} mode, planner {m.get('planner')}"
    rows = [("result", _result_line(m))]

    t_goal = m.get("time_to_goal_s")
    sim, wall, rtf = timing.get("sim_time_s"), timing.get("wall_time_s"), timing.get("real_time_factor")
    when = f"the plan reached the goal at {t_goal:.1f} s" if t_goal is not None else "the plan did not reach the goal"
    if sim is not None and wall:
        when += f"; {sim:.1f} s simulated in {wall:.1f} s (real-time factor {rtf or sim / wall:.2f})"
    rows.append(("time", when))

    path = f"{_f(m.get('path_length_m'), '.2f', ' m')} long"
    err = m.get("final_goal_error_m")
    if err is not None and not m.get("landing"):  # a landing scene's goal is only SLAC's approach point
        at = m.get("tray_at_goal")
        path += f"; the tray ended {100 * err:.1f} cm from the goal" + (" (at the goal)" if at else
                                                                        " (short of it)" if at is False else "")
    rows.append(("path", path))

    clear = m.get("min_clearance_m")
    if clear is not None and m.get("mode") != "point_mass":  # point mass: no body, the control sphere below
        body = m.get("min_clearance_body") or "the robot"
        line = (f"{body} {100 * -clear:.1f} cm into an obstacle" if clear < 0
                else f"{body}, {100 * clear:.1f} cm from an obstacle")
        contacts = m.get("contacts") or {}
        if contacts:
            touched = ", ".join(f"{b} ({100 * -d:.1f} cm)" for b, d in list(contacts.items())[:4])
            line += f"; touched: {touched}" + (f" and {len(contacts) - 4} more" if len(contacts) > 4 else "")
        first = m.get("first_contact")
        if first:
            line += f"; first contact at {first['time_s']:.2f} s ({first['body']})"
        rows.append(("closest", line))
    cp = m.get("control_point_clearance_m")
    if cp is not None:
        rows.append(("control sphere", f"{100 * cp:.1f} cm clear" if cp >= 0 else f"{100 * -cp:.1f} cm into an obstacle"))

    if m.get("command_limits"):
        rows.append(("limits", _limits_line(m["command_limits"])))

    if m.get("cup_on_tray") is not None:
        cup = "on the tray" if m["cup_on_tray"] else "lost (slid or tipped)"
        cup += f", slid {_f(m.get('max_cup_shift_mm'), '.1f', ' mm')}"
        if m.get("max_tilt_deg") is not None:
            cup += f"; the tray tilted {m['max_tilt_deg']:.1f}° at most"
        if m.get("tray_held") is False:
            cup += "; the tray was not held"
        rows.append(("cup", cup))
    elif m.get("mode") == "kinematic":
        rows.append(("cup", "carried rigidly (kinematic mode simulates no tray or cup)"))

    landing = m.get("landing")
    if landing:
        rows.append(("landing", f"{'landed' if m.get('landed') else 'not landed'}: peak force "
                                f"{_f(landing.get('peak_force_n'), '.1f', ' N')}, tilt error "
                                f"{_f(landing.get('final_tilt_error_deg'), '.3f', '°')} at release"
                                + (f" on a surface tilted {landing['surface_tilt_deg']:.1f}°"
                                   if landing.get("surface_tilt_deg") is not None else "")
                                + ("" if landing.get("released") is None else
                                   ", released" if landing.get("released") else ", not released")
                                + ("" if landing.get("cup_upright") is None else
                                   ", the cup upright" if landing.get("cup_upright") else ", the cup not upright")))

    contact = m.get("unexpected_contact")
    if contact:
        if contact.get("detected"):
            rows.append(("contact", f"unexpected contact in the carry at {_f(contact.get('time_s'), '.2f', ' s')} on "
                                    f"the {contact.get('body')}, peak {_f(contact.get('peak_force_n'), '.1f', ' N')}"))
        else:
            rows.append(("contact", f"none in the carry (momentum observer: at most "
                                    f"{_f(contact.get('max_carry_force_n'), '.1f', ' N')} on the tray, "
                                    f"{_f(contact.get('max_carry_arm_force_n'), '.1f', ' N')} on an arm)"))

    perception = m.get("perception")
    if perception:
        pos = perception.get("position_error_mm") or {}
        line = (f"position error {_f(pos.get('median'), '.1f', ' mm')} median (p95 {_f(pos.get('p95'), '.1f', ' mm')}), "
                f"detection rate {_f(perception.get('detection_rate'), '.2f')}")
        by_obstacle = perception.get("position_error_mm_by_obstacle") or []
        if len(by_obstacle) > 1:
            line += "; median by obstacle " + ", ".join(_f(v, '.1f', '') for v in by_obstacle) + " mm"
        if perception.get("never_seen"):
            line += f"; never seen: obstacle(s) {perception['never_seen']} (the planner did not know of them)"
        rows.append(("perception", line))

    if files:
        where = f"in {output_dir}/: " if output_dir is not None else ""
        rows.append(("wrote", where + ", ".join(files)))
    width = max(len(k) for k, _ in rows)
    return "\n".join([head] + [f"  {k:<{width}}  {v}" for k, v in rows])
