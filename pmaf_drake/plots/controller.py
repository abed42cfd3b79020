"""Controller plots (PNG, matplotlib Agg) from logged arrays.

- :func:`figure_task_priorities`: the task-priority timeline of paper Fig. 7 (priority level of
  every task over time, shaded by its activation Λ);
- :func:`figure_pose_errors`: absolute and relative pose errors and the tray tilt, like Fig. 15;
- :func:`figure_commanded_joints`: the commanded joints with their limits, like Fig. 16;
- :func:`write_controller_plots`: all three from the logs of a full run (``logs[name] = (t, data)``
  with data (N, size); uses ``task_activations``, ``tracking_error``, ``commanded_joints``, and
  ``slac_state`` for a landing's contact and release) as PNG files.

Each ``figure_*`` returns the matplotlib figure (the tests read its labels back); each ``plot_*``
writes it to a file.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from pmaf_drake.control.config import TASK_COLORS, TASK_LABELS, TASK_NAMES
from pmaf_drake.control.costp import ACT_SLICE, ERR_SLICE, RADIUS_IDX, RANK_SLICE, REL_ROT_IDX
from pmaf_drake.plots.style import mark_landing, new_figure, save


def _check(t, a, cols, name):
    t = np.asarray(t, float).reshape(-1)
    a = np.asarray(a, float)
    if a.ndim != 2 or a.shape[0] != t.size or a.shape[1] < cols:
        raise ValueError(f"{name}: expected an array of shape ({t.size}, >= {cols}), got {a.shape}")
    return t, a


def figure_task_priorities(t, activations, contact_s=None, release_s=None):
    """Fig. 7: each scheduled task's priority level (1 = top) over time; opacity = activation Λ."""
    t, a = _check(t, activations, RANK_SLICE.stop, "task_activations")
    ranks = a[:, RANK_SLICE]
    acts = np.clip(a[:, ACT_SLICE], 0.0, 1.0)
    fig, ax = new_figure(figsize=(9, 3.4))
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2] if t.size > 1 else 0.01))
    n_levels = 1
    for k, name in enumerate(TASK_NAMES):
        r = ranks[:, k]
        if np.all(r < 0):
            continue
        n_levels = max(n_levels, int(r.max()) + 1)
        for level in np.unique(r[r >= 0]).astype(int):
            idx = np.flatnonzero(r == level)
            # one bar per run of samples at this level; alpha from the mean activation of the run
            for run in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1):
                alpha = 0.25 + 0.75 * float(np.mean(acts[run, k]))
                ax.broken_barh([(t[run[0]], t[run[-1]] - t[run[0]] + dt[run[-1]])], (level + 0.6, 0.8),
                               facecolors=TASK_COLORS[name], alpha=alpha)
        ax.plot([], [], color=TASK_COLORS[name], lw=6, label=TASK_LABELS[name])
    mark_landing(ax, contact_s, release_s)
    ax.set_yticks(np.arange(1, n_levels + 1))
    ax.set_ylim(n_levels + 0.5, 0.5)
    ax.set_ylabel("priority level (1 = top)")
    ax.set_xlabel("t [s]")
    ax.set_title("CoSTP task priorities (Fig. 7; pale: deactivated, acting in the self-motion)")
    ax.legend(fontsize=7, ncol=4, loc="lower right")
    ax.grid(alpha=0.3, axis="x")
    fig.tight_layout()
    return fig


def figure_pose_errors(t, activations, tracking_error, tilt_bound_deg=None, tray_tilt=None,
                       contact_s: Optional[float] = None, release_s: Optional[float] = None):
    """Fig. 15: |absolute error| and the funnel (mm), the relative position (mm) and rotation (deg)
    errors between the hands, the tray tilt (deg).

    ``tray_tilt``: (t, deg), the tray's measured tilt (its z axis against the world's, from the
    plant), drawn over the whole run. The controller's errors and its own tilt (of the frame
    between the hands) stop at ``release_s``: once the hands let go, that frame is no longer the
    tray's, and its tilt says nothing about the tray."""
    t, a = _check(t, activations, REL_ROT_IDX + 1, "task_activations")
    e = np.asarray(tracking_error, float)
    if e.ndim != 2 or e.shape[1] != 3:
        raise ValueError(f"tracking_error: expected an (N, 3) array, got {e.shape}")
    te = np.linspace(t[0], t[-1], e.shape[0]) if e.shape[0] != t.size else t
    held = t <= release_s if release_s is not None and np.isfinite(release_s) else np.ones(t.size, bool)
    held_e = te <= release_s if release_s is not None and np.isfinite(release_s) else np.ones(te.size, bool)
    err = a[:, ERR_SLICE]
    fig, axs = new_figure(3, 1, figsize=(8, 7.2), sharex=True)
    ax = axs[0]
    ax.plot(te[held_e], 1e3 * np.linalg.norm(e[held_e], axis=1), lw=1, color=TASK_COLORS["absolute_funnel"],
            label="|p̂ − p_a| (measured joints)")
    ax.plot(t[held], 1e3 * err[held, TASK_NAMES.index("absolute_funnel")], lw=1, ls="--", color="k",
            label="d_CF (commanded)")
    if a.shape[1] > RADIUS_IDX:
        ax.plot(t[held], 1e3 * a[held, RADIUS_IDX], lw=1, color="gray", label="funnel radius")
    ax.set_ylabel("error [mm]")
    ax.set_title("absolute position: the controller's filtered reference against the measured hands' midpoint")
    ax = axs[1]
    ax.plot(t[held], 1e3 * err[held, TASK_NAMES.index("relative_pose")], lw=1, color=TASK_COLORS["relative_pose"],
            label="position [mm]")
    ax.set_ylabel("position error [mm]")
    twin = ax.twinx()
    twin.plot(t[held], a[held, REL_ROT_IDX], lw=1, color="tab:cyan", label="rotation [deg] (right axis)")
    twin.set_ylabel("rotation error [deg]")
    twin.legend(fontsize=7, loc="upper right")
    ax.set_title("relative pose between the hands (the grasp)")
    ax = axs[2]
    if tray_tilt is not None:
        tt, tilt = (np.asarray(x, float).ravel() for x in tray_tilt)
        ax.plot(tt, tilt, lw=1.2, color=TASK_COLORS["tilt"], label="tray (measured)")
    ax.plot(t[held], err[held, TASK_NAMES.index("tilt")], lw=1, ls="--", color="k",
            label="controller's frame between the hands" + (" (until the release)" if not held.all() else ""))
    if tilt_bound_deg is not None:
        ax.axhline(tilt_bound_deg, color="r", lw=1, label="set bound")
    ax.set_ylabel("tilt [deg]")
    ax.set_xlabel("t [s]")
    ax.set_title("tray tilt: its z axis against the world's")
    mark_landing(axs, contact_s, release_s, t_end=t[-1])
    for ax in axs:
        ax.legend(fontsize=7, loc="upper left")
        ax.grid(alpha=0.3)
    fig.suptitle("pose errors (Fig. 15)")
    fig.tight_layout()
    return fig


def figure_commanded_joints(t, q_cmd, q_min, q_max, contact_s=None, release_s=None):
    """Fig. 16: the 14 commanded joints with their limits (left arm top row, right arm bottom)."""
    t, q = _check(t, q_cmd, 14, "commanded_joints")
    q_min = np.resize(np.asarray(q_min, float), 14)
    q_max = np.resize(np.asarray(q_max, float), 14)
    fig, axs = new_figure(2, 7, figsize=(15, 5), sharex=True)
    for i in range(14):
        ax = axs[i // 7, i % 7]
        ax.plot(t, q[:, i], lw=1, label="commanded")
        ax.axhline(q_min[i], color="r", lw=0.8, label="limits")
        ax.axhline(q_max[i], color="r", lw=0.8)
        pad = 0.05 * (q_max[i] - q_min[i])
        ax.set_ylim(q_min[i] - pad, q_max[i] + pad)
        ax.set_title(f"{'left' if i < 7 else 'right'} q{i % 7 + 1}", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    mark_landing(axs, contact_s, release_s)
    for ax in axs[:, 0]:
        ax.set_ylabel("q [rad]", fontsize=8)
    for ax in axs[1]:
        ax.set_xlabel("t [s]", fontsize=8)
    axs[0, 0].legend(fontsize=6, loc="lower left")
    fig.suptitle("commanded joints with their limits (Fig. 16; the controller's effective limits)")
    fig.tight_layout()
    return fig


def plot_task_priorities(t, activations, path, **kwargs) -> Path:
    return save(figure_task_priorities(t, activations, **kwargs), path)


def plot_pose_errors(t, activations, tracking_error, path, tilt_bound_deg=None, **kwargs) -> Path:
    return save(figure_pose_errors(t, activations, tracking_error, tilt_bound_deg, **kwargs), path)


def plot_commanded_joints(t, q_cmd, q_min, q_max, path, **kwargs) -> Path:
    return save(figure_commanded_joints(t, q_cmd, q_min, q_max, **kwargs), path, dpi=100)


def landing_times(logs) -> tuple:
    """(contact, release) times of a landing from its ``slac_state`` log, None each without one."""
    if "slac_state" not in logs:
        return None, None
    from pmaf_drake.slac import landing as L

    state = np.asarray(logs["slac_state"][1])
    if state.size == 0:
        return None, None
    contact, release = float(state[-1, L.T_CONTACT]), float(state[-1, L.T_RELEASE])
    return (contact if np.isfinite(contact) else None), (release if np.isfinite(release) else None)


def write_controller_plots(scenario, logs, out, tray_tilt=None) -> list:
    """The three controller figures from a full run's logs; returns the written paths.
    ``tray_tilt``: (t, deg) of the tray, measured (see :func:`figure_pose_errors`)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    contact, release = landing_times(logs)
    marks = {"contact_s": contact, "release_s": release}
    written = []
    if "task_activations" in logs:
        t, a = logs["task_activations"]
        if len(t) > 1:
            written.append(plot_task_priorities(t, a, out / "task_priorities.png", **marks))
            if "tracking_error" in logs:
                _, e = logs["tracking_error"]
                bound = getattr(getattr(scenario, "controller", None), "tilt_bound_deg", None)
                written.append(plot_pose_errors(t, a, e, out / "pose_errors.png", bound, tray_tilt=tray_tilt,
                                                **marks))
    if "commanded_joints" in logs:
        t, q = logs["commanded_joints"]
        if len(t) > 1:
            import dataclasses

            from pmaf_drake.control.costp import CostpCore

            cfg = getattr(scenario, "controller", None)
            if cfg is not None and cfg.clearance_guard:
                cfg = dataclasses.replace(cfg, clearance_guard=False)  # the limits only: no guard shapes needed
            core = CostpCore(cfg)  # effective limits (with a configured range reduction)
            written.append(plot_commanded_joints(t, q, core.q_min, core.q_max, out / "commanded_joints.png", **marks))
    return written
