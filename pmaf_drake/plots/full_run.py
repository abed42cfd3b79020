"""PNG plots of a full-mode (or kinematic) run, written into the output directory.

- :func:`figure_path`: side (x–z) and top (x–y) views of the planned and commanded path with the
  obstacles, the goal and, in a landing scene, the landing surface;
- :func:`figure_clearance`: the whole-body clearance to each obstacle over time;
- :func:`write_full_plots`: these, the agent costs (Fig. 11, :mod:`pmaf_drake.plots.planner`) and
  the controller's figures (:mod:`pmaf_drake.plots.controller`).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from pmaf_drake.plots.style import equal_view, new_figure, save

VIEWS = ((0, 2, "side view (x–z)"), (0, 1, "top view (x–y)"))
# models/landing_surface.sdf: a 0.5 x 0.28 x 0.04 m box whose top face is at its pose
LANDING_SURFACE_SIZE = (0.5, 0.28)


def _surface_outline(landing, i, j):
    """The landing surface's top face seen in view (i, j): its corners, in order, closed."""
    from pmaf_drake.scene import surface_pose

    X = surface_pose(landing)
    hx, hy = LANDING_SURFACE_SIZE[0] / 2, LANDING_SURFACE_SIZE[1] / 2
    corners = np.array([X.multiply([sx * hx, sy * hy, 0.0]) for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1), (-1, -1))])
    return corners[:, i], corners[:, j]


def figure_path(scenario, logs):
    """Side view (x–z) and top view (x–y) of the executed and planned path with the obstacles."""
    from matplotlib.patches import Ellipse

    t_ref, ref = logs["reference"]
    _, cmd = logs["commanded_absolute_position"]
    fig, axes = new_figure(1, 2, figsize=(12, 5.2))
    goal = np.asarray(scenario.goal.position, float)
    for ax, (i, j, title) in zip(axes, VIEWS):
        xs, ys = [ref[:, i], cmd[:, i], [goal[i]]], [ref[:, j], cmd[:, j], [goal[j]]]
        for k, o in enumerate(scenario.obstacles):
            c, r = np.asarray(o.center, float), np.asarray(o.radii, float)
            ax.add_patch(Ellipse((c[i], c[j]), 2 * r[i], 2 * r[j], color="tab:red", alpha=0.25,
                                 label="obstacle at t = 0" if k == 0 else None))
            xs.append([c[i] - r[i], c[i] + r[i]])
            ys.append([c[j] - r[j], c[j] + r[j]])
            if any(o.velocity):
                end = c + np.asarray(o.velocity, float) * t_ref[-1]
                ax.annotate("", xy=(end[i], end[j]), xytext=(c[i], c[j]),
                            arrowprops=dict(arrowstyle="->", color="tab:red", alpha=0.6))
        if scenario.landing is not None:
            u, v = _surface_outline(scenario.landing, i, j)
            ax.plot(u, v, color="tab:green", lw=1.5, label="landing surface (top face)")
            xs.append(u)
            ys.append(v)
        ax.plot(ref[:, i], ref[:, j], "--", color="tab:blue", label="planner reference")
        ax.plot(cmd[:, i], cmd[:, j], color="k", lw=1.2, label="commanded absolute position")
        ax.plot(goal[i], goal[j], "g*", ms=14, label="goal")
        equal_view(ax, np.concatenate([np.ravel(x) for x in xs]), np.concatenate([np.ravel(y) for y in ys]))
        ax.set_xlabel("xyz"[i] + " [m]")
        ax.set_ylabel("xyz"[j] + " [m]")
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    moving = any(any(o.velocity) for o in scenario.obstacles)
    fig.suptitle(f"{scenario.name}: path of the tray's control point"
                 + (" (arrows: where the obstacles move by the end)" if moving else ""))
    fig.tight_layout()
    return fig


def figure_clearance(scenario, logs):
    """Whole-body clearance (SceneGraph signed distance, arms, tray and cup) to each obstacle."""
    t, c = logs["clearance"]
    fig, ax = new_figure(figsize=(8, 3.6))
    for i in range(c.shape[1]):
        ax.plot(t, np.minimum(c[:, i], 1.0), lw=1, label=f"obstacle {i}")
    ax.axhline(0.0, color="r", lw=1, label="contact")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("clearance [m] (shown up to 1 m)")
    ax.set_ylim(bottom=min(-0.02, float(np.min(c)) - 0.01), top=1.0)
    ax.set_title(f"{scenario.name}: whole-body clearance to each obstacle (arms, tray, cup)")
    ax.legend(fontsize=7, ncol=3)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def plot_path(scenario, logs, out: Path) -> Path:
    return save(figure_path(scenario, logs), Path(out) / "path.png")


def plot_clearance(scenario, logs, out: Path):
    if "clearance" not in logs:
        return None
    return save(figure_clearance(scenario, logs), Path(out) / "clearance.png")


def write_full_plots(scenario, logs, out: Path, tray_tilt=None) -> list:
    """Every figure of a full or kinematic run; returns the written paths. ``tray_tilt``: (t, deg)
    of the tray, measured on the plant (for the pose errors' tilt)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = [plot_clearance(scenario, logs, out)]
    if "reference" not in logs:  # planner 'none': nothing planned or controlled to plot
        return [w for w in written if w is not None]
    written.append(plot_path(scenario, logs, out))
    if "agent_costs" in logs and "best_agent" in logs:
        from pmaf_drake.plots.controller import landing_times
        from pmaf_drake.plots.planner import plot_agent_costs

        t, costs = logs["agent_costs"]
        _, best = logs["best_agent"]
        contact, release = landing_times(logs)
        written.append(plot_agent_costs(t, costs, best, scenario.planner.agent_heuristics(),
                                        out / "agent_costs.png", title=f"{scenario.name}: agent costs (Fig. 11)",
                                        contact_s=contact, release_s=release))
    from pmaf_drake.plots.controller import write_controller_plots

    written += list(write_controller_plots(scenario, logs, out, tray_tilt=tray_tilt) or [])
    return [w for w in written if w is not None]
