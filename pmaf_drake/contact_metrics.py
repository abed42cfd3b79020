"""Unexpected contact during the carry (``metrics.json``: ``unexpected_contact``), from the momentum
observer's logged wrenches (``simulation.contact_observer``; docs/wrench.md).

The observer reads the payload (tray and cup, held by the hands) as an external wrench, so each
signal is tared, as a force/torque sensor is, by its mean over ``TARE_WINDOW_S`` (the observer has
converged by then; the arms hold still at the start). The carry is the run before SLAC leaves IDLE
(the whole run without a landing). A contact is ``CONTACT_FORCE_N`` or more of tared force for
``CONTACT_SAMPLES`` log samples in a row on the combined wrench (Eq. 50), with the payload's
inertial force m·a added back (:func:`payload_inertial_force`; the hands feel a shaken tray as
force). Each arm's own wrench also carries the squeeze between the hands through the tray (equal and
opposite, it cancels in the combined wrench), so it is only reported (``max_carry_arm_force_n``),
not used to detect. A contact on an arm's links also shows in the combined wrench, mapped to the
hands; it is reported as ``tray`` (telling the two apart needs the joint residual itself).
"""
from __future__ import annotations

from typing import Optional

import numpy as np

TARE_WINDOW_S = (0.1, 0.3)
#: The landing's own contact threshold (paper, authors' code: 10 N).
CONTACT_FORCE_N = 10.0
CONTACT_SAMPLES = 2


def _tared_force(t, w) -> np.ndarray:
    w = np.asarray(w, float)
    sel = (t >= TARE_WINDOW_S[0]) & (t <= TARE_WINDOW_S[1])
    tare = w[sel].mean(axis=0) if sel.any() else w[0]
    return np.linalg.norm(w[:, :3] - tare[:3], axis=1)


def _first_run(mask: np.ndarray, length: int) -> Optional[int]:
    count = 0
    for k, m in enumerate(mask):
        count = count + 1 if m else 0
        if count >= length:
            return k - length + 1
    return None


def payload_inertial_force(plant, instances, t, plant_state, gain: float) -> np.ndarray:
    """(T, 3) m·a of the payload's centre of mass (``instances``: the tray and the cup), from the
    logged plant state by second differences, passed through the observer's own first-order lag
    (gain K): what the hands feel of the payload's acceleration, to subtract from the combined
    wrench (the weight is tared away)."""
    t = np.asarray(t, float)
    x = np.asarray(plant_state, float)
    ctx = plant.CreateDefaultContext()
    nq = plant.num_positions()
    mass = sum(plant.CalcTotalMass(ctx, [i]) for i in instances)
    com = np.empty((t.size, 3))
    for k in range(t.size):
        plant.SetPositions(ctx, x[k, :nq])
        com[k] = plant.CalcCenterOfMassPositionInWorld(ctx, list(instances))
    if t.size < 3:
        return np.zeros((t.size, 3))
    acc = np.gradient(np.gradient(com, t, axis=0), t, axis=0)
    out = np.zeros_like(acc)
    for k in range(1, t.size):
        alpha = 1.0 - np.exp(-gain * (t[k] - t[k - 1]))
        out[k] = out[k - 1] + alpha * (mass * acc[k] - out[k - 1])
    return out


def unexpected_contact_from_logs(logs: dict, payload_force=None) -> Optional[dict]:
    """``None`` without the observer's logs; else ``detected``, the contact's ``time_s``, ``body``
    (``tray``) and ``peak_force_n`` (tared, over the carry), and ``max_carry_force_n`` /
    ``max_carry_arm_force_n``: the largest tared combined and single-arm forces of the carry (how
    quiet the observer stayed). ``payload_force``: (T, 3) m·a of the payload at the log times."""
    if "observer_combined_wrench" not in logs:
        return None
    t, wc = (np.asarray(a) for a in logs["observer_combined_wrench"])
    if t.size == 0:
        return None
    carry = np.ones(t.size, bool)
    if "slac_mode" in logs:
        tm, mode = (np.asarray(a) for a in logs["slac_mode"])
        started = tm[np.asarray(mode).reshape(-1) > 0.5]
        if started.size:
            carry = t < started[0]
    carry &= t >= TARE_WINDOW_S[1]
    wc = np.array(wc, float)
    if payload_force is not None:
        # the payload pulls on the hands with −m·a (environment on robot): add m·a back
        wc[:, :3] += np.asarray(payload_force, float)[:t.size]
    signals = {"tray": _tared_force(t, wc)}
    arm_forces = {}
    for side in ("left", "right"):
        ts, ws = (np.asarray(a) for a in logs[f"observer_{side}_wrench"])
        arm_forces[f"{side} arm"] = _tared_force(ts, ws)[:t.size]
    out = {"detected": False, "time_s": None, "body": None, "peak_force_n": None,
           "max_carry_force_n": float(signals["tray"][carry].max()) if carry.any() else None,
           "max_carry_arm_force_n": (float(max(arm_forces["left arm"][carry].max(), arm_forces["right arm"][carry].max()))
                                     if carry.any() else None)}
    first = None
    for body, f in signals.items():
        k = _first_run((f >= CONTACT_FORCE_N) & carry, CONTACT_SAMPLES)
        if k is not None and (first is None or k < first[0]):
            first = (k, body)
    if first is not None:
        k, body = first
        out.update(detected=True, time_s=float(t[k]), body=body,
                   peak_force_n=float(signals[body][carry].max()))
    return out
