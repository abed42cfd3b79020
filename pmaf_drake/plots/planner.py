"""PNG plots of the planner: a point-mass run's path with the obstacles, every agent's cost with the
best agent's spans shaded (the paper's Fig. 11, in every mode with a planner), routes.

- :func:`figure_agent_costs` / :func:`plot_agent_costs`: Fig. 11;
- :func:`plot_point_mass`: ``planner_path.png`` and ``agent_costs.png`` of a point-mass run;
- :func:`plot_route`: the route check's best route (tools/feasibility.py).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from pmaf_drake.plots.style import equal_view, mark_landing, new_figure, save


def _finish_view(ax, i, j, name, goal, start=None):
    """Goal star, start dot, title, labels and grid of one projected view (axes i, j)."""
    ax.plot(*np.asarray(goal, float)[[i, j]], "k*", ms=12, label="goal")
    if start is not None:
        ax.plot(start[i], start[j], "ko", label="start")
    ax.set_title(name)
    ax.set_xlabel("xyz"[i] + " [m]")
    ax.set_ylabel("xyz"[j] + " [m]")
    ax.grid(alpha=0.3)


def _agent_style(heuristics):
    """(colour, line style) of each agent: its heuristic's colour as in Meshcat
    (systems.planner_viz), a second agent of the same heuristic dashed, a third dotted."""
    from pmaf_drake.systems.planner_viz import HEURISTIC_RGBA

    seen, out = {}, []
    for h in heuristics:
        n = seen.get(h, 0)
        seen[h] = n + 1
        rgba = HEURISTIC_RGBA.get(h, HEURISTIC_RGBA["random"])
        out.append((tuple(rgba[:3]), ("-", "--", ":", "-.")[n % 4]))
    return out


def best_spans(t, best):
    """[(agent, t_start, t_end), ...]: the runs of samples with the same best agent."""
    t = np.asarray(t, float).ravel()
    b = np.rint(np.asarray(best, float).ravel()).astype(int)
    if t.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(b) != 0) + 1
    starts, ends = np.r_[0, cuts], np.r_[cuts, t.size]
    dt = t[-1] - t[-2] if t.size > 1 else 0.0
    return [(int(b[s]), float(t[s]), float(t[e]) if e < t.size else float(t[-1] + dt)) for s, e in zip(starts, ends)]


def figure_agent_costs(t, costs, best, heuristics, title: str = "agent costs (Fig. 11)", contact_s=None,
                       release_s=None):
    """The paper's Fig. 11: every agent's cost (Eq. 37) over time, log scale, the time each agent
    was the best shaded in its colour; below, the best agent's index. The paper smooths the costs
    over 10 samples; these are as the planner computed them."""
    t = np.asarray(t, float).ravel()
    c = np.asarray(costs, float).reshape(t.size, -1)
    best = np.asarray(best, float).ravel()
    heuristics = list(heuristics) + ["random"] * max(0, c.shape[1] - len(heuristics))
    style = _agent_style(heuristics[: c.shape[1]])
    fig, (a1, a2) = new_figure(2, 1, figsize=(10, 6.2), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    shaded = set()
    for agent, t0, t1 in best_spans(t, best):
        if 0 <= agent < c.shape[1]:
            colour = style[agent][0]
            for ax in (a1, a2):
                ax.axvspan(t0, t1, color=colour, alpha=0.15, lw=0,
                           label=None if (ax is a2 or agent in shaded) else f"best: agent {agent}")
            shaded.add(agent)
    positive = np.where(np.isfinite(c) & (c > 0), c, np.nan)
    for k in range(c.shape[1]):
        colour, ls = style[k]
        a1.plot(t, positive[:, k], lw=1, color=colour, ls=ls, label=f"agent {k}: {heuristics[k].replace('_', ' ')}")
    if np.any(np.isfinite(positive)):
        a1.set_yscale("log")
    a1.set_ylabel("cost (Eq. 37)")
    fig.suptitle(title + "; shaded: the best agent's spans")
    mark_landing((a1, a2), contact_s, release_s)
    a1.legend(fontsize=7, ncol=3, loc="upper right")
    a1.grid(alpha=0.3)
    a2.step(t, best, where="post", color="k", lw=1, label="best agent")
    a2.set_yticks(range(c.shape[1]) if c.shape[1] <= 12 else np.linspace(0, c.shape[1] - 1, 6).astype(int))
    a2.set_ylabel("best agent")
    a2.set_xlabel("t [s]")
    a2.legend(fontsize=7, loc="upper right")
    a2.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def plot_agent_costs(t, costs, best, heuristics, path, **kwargs) -> Path:
    return save(figure_agent_costs(t, costs, best, heuristics, **kwargs), path)


def figure_point_mass_path(res: dict, scenario):
    """Side and top view of a point-mass run's executed path with the obstacles (dashed: where a
    moving one is at the end)."""
    from matplotlib.patches import Ellipse

    tr = res["trajectories"]
    pos = np.asarray(tr["position"])
    t = np.asarray(tr["t"])
    fig, axes = new_figure(1, 2, figsize=(12, 5.2))
    for (i, j, name), ax in zip(((0, 2, "side view (x–z)"), (0, 1, "top view (x–y)")), axes):
        xs, ys = [pos[:, i], [scenario.goal.position[i]]], [pos[:, j], [scenario.goal.position[j]]]
        for k, o in enumerate(scenario.obstacles):
            c, r, v = np.asarray(o.center), np.asarray(o.radii), np.asarray(o.velocity)
            ax.add_patch(Ellipse((c[i], c[j]), 2 * r[i], 2 * r[j], fill=False, color="tab:red",
                                 label="obstacle at t = 0" if k == 0 else None))
            xs.append([c[i] - r[i], c[i] + r[i]])
            ys.append([c[j] - r[j], c[j] + r[j]])
            if np.any(v != 0) and t.size:
                ce = c + v * t[-1]
                ax.add_patch(Ellipse((ce[i], ce[j]), 2 * r[i], 2 * r[j], fill=False, color="tab:red", ls="--"))
        ax.plot(pos[:, i], pos[:, j], "g-", lw=2, label=f"{scenario.planner.kind} executed")
        _finish_view(ax, i, j, name, scenario.goal.position, pos[0])
        equal_view(ax, np.concatenate([np.ravel(x) for x in xs]), np.concatenate([np.ravel(y) for y in ys]))
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(f"{scenario.name} (point mass, {scenario.planner.kind}): path {res.get('path_length_m', 0):.3f} m, "
                 f"success {res.get('success')}")
    fig.tight_layout()
    return fig


def plot_point_mass(res: dict, scenario, output_dir) -> list:
    """Writes planner_path.png and agent_costs.png (Fig. 11) to output_dir; returns the file paths."""
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    tr = res["trajectories"]
    files = [save(figure_point_mass_path(res, scenario), out / "planner_path.png")]
    costs = np.asarray(tr.get("agent_costs", np.zeros((0, 0))))
    if costs.ndim == 2 and costs.shape[0] > 1:
        heuristics = res.get("heuristics") or scenario.planner.agent_heuristics()
        files.append(plot_agent_costs(tr["t"], costs, tr["best_agent"], heuristics, out / "agent_costs.png",
                                      title=f"{scenario.name} (point mass): agent costs (Fig. 11)"))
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
        ax.set_aspect("equal")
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
