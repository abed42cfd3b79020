"""Controller plots (PNG, matplotlib Agg) from logged arrays.

- :func:`plot_task_priorities`: the task-priority timeline of paper Fig. 7 (priority level of every
  task over time, shaded by its activation Λ);
- :func:`plot_pose_errors`: absolute and relative pose errors and the tray tilt, like Fig. 15;
- :func:`plot_commanded_joints`: the commanded joints with their limits, like Fig. 16;
- :func:`write_controller_plots`: all three from the logs of a full run (``logs[name] = (t, data)``
  with data (N, size); uses ``task_activations``, ``tracking_error``, ``commanded_joints``).
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pmaf_drake.control.config import TASK_COLORS, TASK_LABELS, TASK_NAMES  # noqa: E402
from pmaf_drake.control.costp import (ACT_SLICE, ERR_SLICE, RADIUS_IDX, RANK_SLICE,  # noqa: E402
                                      REL_ROT_IDX)

def _check(t, a, cols, name):
    t = np.asarray(t, float).reshape(-1)
    a = np.asarray(a, float)
    if a.ndim != 2 or a.shape[0] != t.size or a.shape[1] < cols:
        raise ValueError(f"{name}: expected an array of shape ({t.size}, >= {cols}), got {a.shape}")
    return t, a


def plot_task_priorities(t, activations, path) -> Path:
    """Fig. 7: each scheduled task's priority level (1 = top) over time; opacity = activation Λ."""
    t, a = _check(t, activations, RANK_SLICE.stop, "task_activations")
    ranks = a[:, RANK_SLICE]
    acts = np.clip(a[:, ACT_SLICE], 0.0, 1.0)
    fig, ax = plt.subplots(figsize=(9, 3.2))
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2] if t.size > 1 else 0.01))
    n_levels = 1
    for k, name in enumerate(TASK_NAMES):
        r = ranks[:, k]
        if np.all(r < 0):
            continue
        n_levels = max(n_levels, int(r.max()) + 1)
        for level in np.unique(r[r >= 0]).astype(int):
            m = r == level
            # one bar per run of samples at this level; alpha from the mean activation of the run
            idx = np.flatnonzero(m)
            runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
            for run in runs:
                alpha = 0.25 + 0.75 * float(np.mean(acts[run, k]))
                ax.broken_barh([(t[run[0]], t[run[-1]] - t[run[0]] + dt[run[-1]])], (level + 0.6, 0.8),
                               facecolors=TASK_COLORS[name], alpha=alpha)
        ax.plot([], [], color=TASK_COLORS[name], lw=6, label=TASK_LABELS[name])
    ax.set_yticks(np.arange(1, n_levels + 1))
    ax.set_ylim(n_levels + 0.5, 0.5)
    ax.set_ylabel("priority level")
    ax.set_xlabel("t [s]")
    ax.set_title("CoSTP task priorities (pale: deactivated, acting in the self-motion)")
    ax.legend(fontsize=7, ncol=4, loc="lower right")
    ax.grid(alpha=0.3, axis="x")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_pose_errors(t, activations, tracking_error, path, tilt_bound_deg=None) -> Path:
    """Fig. 15: |absolute error| (mm), relative position (mm) / rotation (deg) error, tray tilt (deg)."""
    t, a = _check(t, activations, REL_ROT_IDX + 1, "task_activations")
    e = np.asarray(tracking_error, float)
    if e.ndim != 2 or e.shape[1] != 3:
        raise ValueError(f"tracking_error: expected an (N, 3) array, got {e.shape}")
    te = np.linspace(t[0], t[-1], e.shape[0]) if e.shape[0] != t.size else t
    err = a[:, ERR_SLICE]
    fig, axs = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
    axs[0].plot(te, 1e3 * np.linalg.norm(e, axis=1), lw=1, color=TASK_COLORS["absolute_funnel"],
                label="|p̂ − p_a| (measured)")
    axs[0].plot(t, 1e3 * err[:, TASK_NAMES.index("absolute_funnel")], lw=1, ls="--", color="k",
                label="d_CF (commanded)")
    if a.shape[1] > RADIUS_IDX:
        axs[0].plot(t, 1e3 * a[:, RADIUS_IDX], lw=1, color="gray", label="funnel radius")
    axs[0].set_ylabel("absolute error [mm]")
    axs[0].legend(fontsize=7)
    axs[1].plot(t, 1e3 * err[:, TASK_NAMES.index("relative_pose")], lw=1, color=TASK_COLORS["relative_pose"],
                label="position [mm]")
    axs[1].plot(t, a[:, REL_ROT_IDX], lw=1, color="tab:cyan", label="rotation [deg]")
    axs[1].set_ylabel("relative pose error")
    axs[1].legend(fontsize=7)
    axs[2].plot(t, err[:, TASK_NAMES.index("tilt")], lw=1, color=TASK_COLORS["tilt"], label="tray tilt")
    if tilt_bound_deg is not None:
        axs[2].axhline(tilt_bound_deg, color="r", lw=1, label="set bound")
    axs[2].set_ylabel("tilt [deg]")
    axs[2].set_xlabel("t [s]")
    axs[2].legend(fontsize=7)
    for ax in axs:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_commanded_joints(t, q_cmd, q_min, q_max, path) -> Path:
    """Fig. 16: the 14 commanded joints with their limits (left arm top row, right arm bottom)."""
    t, q = _check(t, q_cmd, 14, "commanded_joints")
    q_min = np.resize(np.asarray(q_min, float), 14)
    q_max = np.resize(np.asarray(q_max, float), 14)
    fig, axs = plt.subplots(2, 7, figsize=(15, 4.5), sharex=True)
    for i in range(14):
        ax = axs[i // 7, i % 7]
        ax.plot(t, q[:, i], lw=1)
        ax.axhline(q_min[i], color="r", lw=0.8)
        ax.axhline(q_max[i], color="r", lw=0.8)
        pad = 0.05 * (q_max[i] - q_min[i])
        ax.set_ylim(q_min[i] - pad, q_max[i] + pad)
        ax.set_title(f"{'left' if i < 7 else 'right'} q{i % 7 + 1}", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in axs[1]:
        ax.set_xlabel("t [s]", fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def write_controller_plots(scenario, logs, out) -> list:
    """The three controller figures from a full run's logs; returns the written paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    if "task_activations" in logs:
        t, a = logs["task_activations"]
        if len(t) > 1:
            written.append(plot_task_priorities(t, a, out / "task_priorities.png"))
            if "tracking_error" in logs:
                _, e = logs["tracking_error"]
                bound = getattr(getattr(scenario, "controller", None), "tilt_bound_deg", None)
                written.append(plot_pose_errors(t, a, e, out / "pose_errors.png", bound))
    if "commanded_joints" in logs:
        t, q = logs["commanded_joints"]
        if len(t) > 1:
            import dataclasses

            from pmaf_drake.control.costp import CostpCore

            cfg = getattr(scenario, "controller", None)
            if cfg is not None and cfg.clearance_guard:
                cfg = dataclasses.replace(cfg, clearance_guard=False)  # the limits only: no guard shapes needed
            core = CostpCore(cfg)  # effective limits (with a configured range reduction)
            written.append(plot_commanded_joints(t, q, core.q_min, core.q_max, out / "commanded_joints.png"))
    return written
