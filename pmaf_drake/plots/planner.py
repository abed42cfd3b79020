"""PNG plots of a point-mass run: executed path with obstacles, agent costs and best agent over time."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _finish_view(ax, i, j, name, goal, start=None):
    """Goal star, start dot, equal axes, title, labels and grid of one projected view (axes i, j)."""
    ax.plot(*np.asarray(goal, float)[[i, j]], "k*", ms=12, label="goal")
    if start is not None:
        ax.plot(start[i], start[j], "ko", label="start")
    ax.set_aspect("equal")
    ax.set_title(name)
    ax.set_xlabel("xyz"[i] + " [m]")
    ax.set_ylabel("xyz"[j] + " [m]")
    ax.grid(alpha=0.3)


def plot_point_mass(res: dict, scenario, output_dir) -> list:
    """Writes planner_path.png and planner_costs.png to output_dir; returns the file paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Ellipse

    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    tr = res["trajectories"]
    pos = np.asarray(tr["position"])
    t = np.asarray(tr["t"])
    files = []
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    for (i, j, name), ax in zip(((0, 2, "x-z (side)"), (0, 1, "x-y (top)")), axes):
        for o in scenario.obstacles:
            c, r, v = np.asarray(o.center), np.asarray(o.radii), np.asarray(o.velocity)
            ax.add_patch(Ellipse((c[i], c[j]), 2 * r[i], 2 * r[j], fill=False, color="tab:red"))
            if np.any(v != 0) and t.size:
                ce = c + v * t[-1]
                ax.add_patch(Ellipse((ce[i], ce[j]), 2 * r[i], 2 * r[j], fill=False, color="tab:red", ls="--"))
        ax.plot(pos[:, i], pos[:, j], "g-", lw=2, label=f"{scenario.planner.kind} executed")
        _finish_view(ax, i, j, name, scenario.goal.position, pos[0])
    axes[0].legend(loc="best", fontsize=8)
    fig.suptitle(f"{scenario.name} (point mass, {scenario.planner.kind}): path {res.get('path_length_m', 0):.3f} m, "
                 f"success {res.get('success')}")
    f = out / "planner_path.png"
    fig.savefig(f, dpi=110, bbox_inches="tight")
    plt.close(fig)
    files.append(f)
    costs = np.asarray(tr.get("agent_costs", np.zeros((0, 0))))
    if costs.ndim == 2 and costs.shape[1] > 1 and np.any(costs):
        heur = res.get("heuristics") or [f"agent {k}" for k in range(costs.shape[1])]
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
        for k in range(costs.shape[1]):
            a1.semilogy(t, np.maximum(costs[:, k], 1e-6), lw=1, label=f"{k}: {heur[k]}")
        a1.set_ylabel("agent cost (Eq. 37)")
        a1.legend(fontsize=7, ncol=2)
        a1.grid(alpha=0.3)
        a2.step(t, np.asarray(tr["best_agent"]).ravel(), where="post")
        a2.set_ylabel("best agent")
        a2.set_xlabel("t [s]")
        a2.grid(alpha=0.3)
        f = out / "planner_costs.png"
        fig.savefig(f, dpi=110, bbox_inches="tight")
        plt.close(fig)
        files.append(f)
    return files


def plot_route(res: dict, scenario, path) -> Path:
    """The route check's best route (tools/feasibility.py) in side (x-z) and top (x-y) view over the
    scene's spheres, coloured by the reach margin along it when one was read; writes ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    P = res["route"].points
    margins = res.get("route_margins")
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    for (i, j, name), ax in zip(((0, 2, "x-z (side)"), (0, 1, "x-y (top)")), axes):
        for o in scenario.obstacles:
            c = np.asarray(o.center, float)
            ax.add_patch(Circle((c[i], c[j]), float(o.radii[0]), fill=True, alpha=0.25, color="tab:red"))
        if len(P):
            if margins is not None:
                sc = ax.scatter(P[:, i], P[:, j], c=margins, cmap="viridis", s=6, vmin=min(0.0, float(np.min(margins))))
            else:
                ax.plot(P[:, i], P[:, j], "g-", lw=2)
        _finish_view(ax, i, j, name, scenario.goal.position, P[0] if len(P) else None)
    axes[0].legend(loc="best", fontsize=8)
    if len(P) and margins is not None:
        fig.colorbar(sc, ax=list(axes), shrink=0.8, label="reach margin (0 = a joint at its limit)")
    m = res.get("bottleneck_margin")
    status = ("no contact-free route" if not res["connected"] else
              f"least reach margin {m:+.3f}" if m is not None else "a contact-free route")
    fig.suptitle(f"{scenario.name}: route of the {res['body']} body, {res['margin'] * 100:g} cm clear: {status}")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
