"""Landing metrics (``metrics.json``: ``landed`` and ``landing``) from logged signals.

Logs are ``{name: (times (n,), data (n, size))}`` as the runner extracts them from VectorLogSinks.
Needed: ``plant_state`` and the SLAC signals named in
:func:`pmaf_drake.station.landing_log_ports` (``combined_wrench``, ``slac_mode``,
``slac_state``).
"""
from typing import Optional, Sequence

import numpy as np

from pmaf_drake.slac import landing as L
from pmaf_drake.scene import surface_pose
from pmaf_drake.slac.config import LandingConfig

TRAY_HALF = np.array([0.18, 0.125, 0.008])  # models/tray.sdf plate half extents


def _tray_and_cup(plant, scene, q_rows, v_rows):
    ctx = plant.CreateDefaultContext()
    n = q_rows.shape[0]
    X_T = np.empty((n, 4, 4))
    X_C = np.empty((n, 4, 4))
    speed_T = np.empty(n)
    speed_C = np.empty(n)
    for k in range(n):
        plant.SetPositions(ctx, q_rows[k])
        plant.SetVelocities(ctx, v_rows[k])
        X_T[k] = plant.EvalBodyPoseInWorld(ctx, scene.tray_body).GetAsMatrix4()
        X_C[k] = plant.EvalBodyPoseInWorld(ctx, scene.cup_body).GetAsMatrix4()
        V = plant.EvalBodySpatialVelocityInWorld(ctx, scene.tray_body)
        speed_T[k] = np.linalg.norm(V.translational())
        speed_C[k] = np.linalg.norm(plant.EvalBodySpatialVelocityInWorld(ctx, scene.cup_body).translational())
    return X_T, X_C, speed_T, speed_C


def tilt_error_deg(R_tray: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Angle between the tray's normal (its z axis) and the surface normal, degrees; (n, 3, 3)."""
    c = np.clip(np.asarray(R_tray)[..., :, 2] @ normal, -1.0, 1.0)
    return np.degrees(np.arccos(c))


def landing_metrics(cfg: LandingConfig, plant, scene, logs: dict,
                    welds_active: Optional[Sequence[bool]] = None) -> dict:
    t_x, x = logs["plant_state"]
    nq = plant.num_positions()
    t_m, mode = logs["slac_mode"]
    _, lstate = logs["slac_state"]
    t_w, w = logs["combined_wrench"]
    mode = mode[:, 0]
    X_WS = surface_pose(cfg)
    n = X_WS.rotation().matrix()[:, 2]
    p_s = X_WS.translation()
    X_T, X_C, speed_T, speed_C = _tray_and_cup(plant, scene, x[:, :nq], x[:, nq:])
    tilt = tilt_error_deg(X_T[:, :3, :3], n)

    last = lstate[-1]
    t_contact = float(last[L.T_CONTACT])
    t_release = float(last[L.T_RELEASE])
    contact = np.isfinite(t_contact)
    released_req = np.isfinite(t_release)
    released = (not any(welds_active)) if welds_active is not None else released_req

    # Peak force: tared combined force norm from the landing's start on.
    # Peak force: tared combined force norm (the low-passed signal SLAC acts on, and the raw
    # estimate) from the end of the taring on.
    tare = lstate[:, L.TARE]
    active = (mode >= L.Mode.APPROACH - 0.5) & (lstate[:, L.PHASE] > -0.5)
    wf = lstate[:, L.W_FILT] - tare
    f = np.linalg.norm(wf[:, :3], axis=1)
    m = np.linalg.norm(wf[:, 3:], axis=1)
    f_raw = np.linalg.norm((w - tare)[:, :3], axis=1)
    peak_f = float(np.max(f[active])) if np.any(active) else None
    peak_m = float(np.max(m[active])) if np.any(active) else None
    peak_f_raw = float(np.max(f_raw[active])) if np.any(active) else None

    def at(t):
        return int(np.clip(np.searchsorted(t_x, t), 0, len(t_x) - 1))

    tilt_at_release = float(tilt[at(t_release) - 1]) if released_req else None

    # End state: tray resting flat on the surface, cup upright on the tray.
    R_T, p_T = X_T[-1, :3, :3], X_T[-1, :3, 3]
    corners = np.array([[sx, sy, -1.0] for sx in (-1, 1) for sy in (-1, 1)]) * TRAY_HALF
    gaps = (p_T + corners @ R_T.T - p_s) @ n
    on_surface = bool(np.all(np.abs(gaps) < 0.004))
    R_C, p_C = X_C[-1, :3, :3], X_C[-1, :3, 3]
    p_C_T = R_T.T @ (p_C - p_T)
    cup_upright = bool(R_C[:, 2] @ R_T[:, 2] > np.cos(np.radians(10.0)))
    cup_on_tray = bool(abs(p_C_T[0]) < TRAY_HALF[0] and abs(p_C_T[1]) < TRAY_HALF[1]
                       and -0.005 < p_C_T[2] - TRAY_HALF[2] < 0.02)
    at_rest = bool(speed_T[-1] < 0.005 and speed_C[-1] < 0.005)
    landed = bool(released and contact and on_surface and cup_upright and cup_on_tray and at_rest)

    return {
        "landed": landed,
        "landing": {
            "peak_force_n": peak_f,
            "peak_moment_nm": peak_m,
            "peak_force_raw_n": peak_f_raw,
            "final_tilt_error_deg": tilt_at_release,
            "tilt_error_at_end_deg": float(tilt[-1]),
            "settle_time_s": (t_release - t_contact) if (contact and released_req) else None,
            "settled": bool(last[L.SETTLED] > 0.5) if released_req else False,
            "contact_time_s": t_contact if contact else None,
            "release_time_s": t_release if released_req else None,
            "final_mode": L.Mode(int(round(mode[-1]))).name,
            "released": bool(released),
            "tray_on_surface": on_surface,
            "tray_gap_m": [float(g) for g in gaps],
            "cup_upright": cup_upright,
            "cup_on_tray": cup_on_tray,
            "at_rest": at_rest,
            "surface_tilt_deg": float(np.degrees(np.arccos(np.clip(n[2], -1, 1)))),
        },
    }


def landing_metrics_from_logs(scenario, station, logs) -> dict:
    """Runner entry point: ``station`` has ``plant`` and ``scene``; welds read from the logs."""
    return landing_metrics(scenario.landing, station.plant, station.scene, logs)
