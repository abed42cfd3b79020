"""Perception accuracy metrics (the ``perception`` entry of metrics.json)."""
from __future__ import annotations

import numpy as np

from pmaf_drake.interfaces import unpack_obstacles


def _stat(x, q=None):
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return None
    return float(np.median(x)) if q is None else float(np.percentile(x, q))


def perception_metrics(true_positions, true_velocities, est_positions, est_velocities, seen_mask, t,
                       true_valid=None, est_valid=None, settle_s: float = 1.0) -> dict:
    """Estimation accuracy over a run.

    Arrays are (T, n, 3) positions/velocities and (T, n) masks sampled at times ``t`` (T,).
    ``seen_mask``: the obstacle was measured in the frame (or, lacking that, the estimate was
    valid). ``true_valid``: the obstacle exists (default: all). ``est_valid``: the estimate is
    valid (default: ``seen_mask``).

    * ``position_error_mm``: median and p95 of ‖estimate − truth‖ over samples where the obstacle
      exists and its estimate is valid;
    * ``position_error_mm_by_obstacle``: that median for each obstacle (None where it has none);
    * ``velocity_error_mps``: median of the velocity error over the same samples, once the filter
      has had ``settle_s`` since the obstacle was first seen;
    * ``detection_rate``: fraction of samples with the obstacle present in which it was seen;
    * ``never_seen``: the indices of the obstacles present at some sample but seen at none (the
      planner, and the clearance guard, never knew of them).
    Values are None when there is no sample to compute them from.
    """
    tp = np.asarray(true_positions, float)
    T, n = tp.shape[:2]
    tv = np.asarray(true_velocities, float).reshape(T, n, 3)
    ep = np.asarray(est_positions, float).reshape(T, n, 3)
    ev = np.asarray(est_velocities, float).reshape(T, n, 3)
    seen = np.asarray(seen_mask, bool).reshape(T, n)
    t = np.asarray(t, float).reshape(T)
    present = np.ones((T, n), bool) if true_valid is None else np.asarray(true_valid, bool).reshape(T, n)
    valid = seen if est_valid is None else np.asarray(est_valid, bool).reshape(T, n)
    use = present & valid
    err_mm = np.linalg.norm(ep - tp, axis=2) * 1000.0
    pos_err = err_mm[use]
    by_obstacle = [_stat(err_mm[use[:, i], i]) for i in range(n)]
    # First time each obstacle was seen.
    first = np.where(seen.any(axis=0), t[np.argmax(seen, axis=0)], np.inf)
    settled = use & (t[:, None] >= first[None, :] + settle_s)
    vel_err = np.linalg.norm(ev - tv, axis=2)[settled]
    n_present = int(present.sum())
    return {
        "position_error_mm": {"median": _stat(pos_err), "p95": _stat(pos_err, 95)},
        "position_error_mm_by_obstacle": by_obstacle,
        "velocity_error_mps": {"median": _stat(vel_err)},
        "detection_rate": float((seen & present).sum() / n_present) if n_present else None,
        "never_seen": [int(i) for i in np.flatnonzero(present.any(axis=0) & ~(seen & present).any(axis=0))],
    }


def perception_metrics_from_logs(scenario, logs, settle_s: float = 1.0) -> dict:
    """:func:`perception_metrics` from the station's logs: ``obstacles_true`` and
    ``obstacles_estimated`` (``(times, data (T, 10 n))``), and, if logged, ``perception_detected``
    ((T, n); the estimator's ``detected`` port). Without it, "seen" is the estimate's ``valid``."""
    t, true = logs["obstacles_true"]
    t2, est = logs["obstacles_estimated"]
    T = min(len(t), len(t2))
    t, true, est = np.asarray(t)[:T], np.asarray(true)[:T], np.asarray(est)[:T]
    if T == 0 or true.shape[1] == 0:
        return {"position_error_mm": {"median": None, "p95": None}, "position_error_mm_by_obstacle": [],
                "velocity_error_mps": {"median": None}, "detection_rate": None, "never_seen": []}
    tc, tvl, tvalid = [], [], []
    ec, evl, evalid = [], [], []
    for row_t, row_e in zip(true, est):
        c, _, v, ok = unpack_obstacles(row_t)
        tc.append(c), tvl.append(v), tvalid.append(ok)
        c, _, v, ok = unpack_obstacles(row_e)
        ec.append(c), evl.append(v), evalid.append(ok)
    evalid = np.array(evalid)
    seen = evalid
    if "perception_detected" in logs:
        _, det = logs["perception_detected"]
        det = np.asarray(det)[:T] > 0.5
        if det.shape == evalid.shape:
            seen = det
    return perception_metrics(np.array(tc), np.array(tvl), np.array(ec), np.array(evl), seen, t,
                              np.array(tvalid), evalid, settle_s)
