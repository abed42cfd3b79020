"""Landing plots in the style of the paper's Fig. 14 (matplotlib Agg, PNG)."""
from pathlib import Path

import numpy as np

from pmaf_drake.slac import landing as L
from pmaf_drake.scene import surface_pose
from pmaf_drake.slac.config import LandingConfig


def plot_landing(cfg: LandingConfig, plant, scene, logs: dict, path) -> Path:
    """Top: tared, low-passed combined external forces and moments (Eq. 50). Bottom: absolute position and the
    tray-normal angle φ to the surface normal. The contact instant is a vertical line, the landing
    (contact → release) is shaded. Sign: environment on the robot (the paper plots the opposite)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pmaf_drake.landing_metrics import _tray_and_cup, tilt_error_deg

    t_w, w = logs["combined_wrench"]
    _, ls = logs["slac_state"]
    t_x, x = logs["plant_state"]
    nq = plant.num_positions()
    wt = ls[:, L.W_FILT] - ls[:, L.TARE]  # what SLAC acts on: low-passed, tared
    X_T, _, _, _ = _tray_and_cup(plant, scene, x[:, :nq], x[:, nq:])
    n = surface_pose(cfg).rotation().matrix()[:, 2]
    phi = tilt_error_deg(X_T[:, :3, :3], n)
    p_a = np.empty((len(t_x), 3))
    ctx = plant.CreateDefaultContext()
    for k in range(len(t_x)):
        plant.SetPositions(ctx, x[k, :nq])
        p_a[k] = 0.5 * (scene.left_ee.CalcPoseInWorld(ctx).translation()
                        + scene.right_ee.CalcPoseInWorld(ctx).translation())
    t_c, t_r = ls[-1, L.T_CONTACT], ls[-1, L.T_RELEASE]

    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for i, c in enumerate("xyz"):
        ax[0].plot(t_w, wt[:, i], label=f"f_{c}")
        ax[1].plot(t_w, wt[:, 3 + i], label=f"m_{c}")
        ax[2].plot(t_x, p_a[:, i] - p_a[0, i], label=f"p_{c} − p_{c}(0)")
    ax[0].axhspan(-cfg.force_threshold_n, cfg.force_threshold_n, color="0.9", zorder=0)
    ax[1].axhspan(-cfg.moment_threshold_nm, cfg.moment_threshold_nm, color="0.9", zorder=0)
    ax[0].set_ylabel("force [N]")
    ax[1].set_ylabel("moment [N m]")
    ax[2].set_ylabel("position [m]")
    ax2 = ax[2].twinx()
    ax2.plot(t_x, phi, "k--", label="φ (tray vs surface normal)")
    ax2.set_ylabel("φ [deg]")
    for a in ax:
        if np.isfinite(t_c):
            a.axvline(t_c, color="r", lw=1)
            a.axvspan(t_c, t_r if np.isfinite(t_r) else t_x[-1], color="r", alpha=0.08)
        if np.isfinite(t_r):
            a.axvline(t_r, color="g", lw=1)
        a.legend(loc="upper left", fontsize=7)
        a.grid(alpha=0.3)
    ax2.legend(loc="upper right", fontsize=7)
    ax[2].set_xlabel("time [s]  (red: contact, green: release)")
    rpy = cfg.surface_rpy_deg
    fig.suptitle(f"SLAC landing, surface rpy = ({rpy[0]:g}, {rpy[1]:g}, {rpy[2]:g})° (unknown to the controller)")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
