"""PNG plots of a full-mode run, written into the output directory."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_path(scenario, logs, out: Path) -> Path:
    """Side view (x–z) and top view (x–y) of the executed and planned path with the obstacles."""
    plt = _plt()
    t_ref, ref = logs["reference"]
    t_cmd, cmd = logs["commanded_absolute_position"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    for ax, (i, j, label) in zip(axes, ((0, 2, "z"), (0, 1, "y"))):
        for o in scenario.obstacles:
            from matplotlib.patches import Ellipse

            ax.add_patch(Ellipse((o.center[i], o.center[j]), 2 * o.radii[i], 2 * o.radii[j],
                                 color="tab:red", alpha=0.25))
            if any(o.velocity):
                end = np.add(o.center, np.multiply(o.velocity, t_ref[-1]))
                ax.annotate("", xy=(end[i], end[j]), xytext=(o.center[i], o.center[j]),
                            arrowprops=dict(arrowstyle="->", color="tab:red", alpha=0.6))
        ax.plot(ref[:, i], ref[:, j], "--", color="tab:blue", label="planner reference")
        ax.plot(cmd[:, i], cmd[:, j], color="k", lw=1.2, label="commanded absolute position")
        ax.plot(*np.asarray(scenario.goal.position)[[i, j]], "g*", ms=14, label="goal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel(f"{label} [m]")
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    fig.suptitle(f"{scenario.name}: path (obstacles at t = 0; arrows: their motion)")
    path = out / "path.png"
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_clearance(scenario, logs, out: Path):
    if "clearance" not in logs:
        return None
    plt = _plt()
    t, c = logs["clearance"]
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for i in range(c.shape[1]):
        ax.plot(t, np.minimum(c[:, i], 1.0), lw=1, label=f"obstacle {i}")
    ax.axhline(0.0, color="r", lw=1)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("whole-body clearance [m]")
    ax.set_ylim(bottom=min(-0.02, float(np.min(c)) - 0.01), top=1.0)
    ax.legend(fontsize=7, ncol=3)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = out / "clearance.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_full_plots(scenario, logs, out: Path) -> list:
    out.mkdir(parents=True, exist_ok=True)
    written = [plot_clearance(scenario, logs, out)]
    if "reference" not in logs:  # planner 'none': nothing planned or controlled to plot
        return [w for w in written if w is not None]
    written.append(plot_path(scenario, logs, out))
    try:
        from pmaf_drake.plots.controller import write_controller_plots
    except ImportError:
        write_controller_plots = None
    if write_controller_plots is not None:
        written += list(write_controller_plots(scenario, logs, out) or [])
    return [w for w in written if w is not None]
