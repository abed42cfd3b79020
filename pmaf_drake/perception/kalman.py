"""Constant-velocity Kalman filters, one per obstacle, vectorised over obstacles (numpy only).

The filter state is a plain :class:`TrackState` (arrays); :class:`ConstantVelocityTracker` holds
only parameters and maps (state, measurements) → new state, so a Drake system can keep the state in
its Context (``TrackState.to_vector`` / ``from_vector``).

Model per obstacle: x = [p(3), v(3)], ṗ = v, v̇ = white noise with spectral density σ_a² I
(``process_noise_accel`` = σ_a); measurement z = p + noise with covariance R (3x3, per detection).

σ_a sets how fast the uncertainty of an unseen obstacle grows (position std ≈ σ_a √(T³/3) after T
seconds, plus the velocity uncertainty times T), and with it how much a stale obstacle is inflated
for the planner. It is kept small (the obstacles, like the planner's own rollouts, move at constant
velocity); a real change of velocity shows as a run of gated-out measurements, which re-initialises
the track (``reinit_after_rejections``).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np


@dataclasses.dataclass
class TrackState:
    """Filter state of n obstacles. ``t_state`` is the time x and P refer to (shared)."""

    x: np.ndarray            # (n, 6) [position, velocity]
    P: np.ndarray            # (n, 6, 6)
    t_seen: np.ndarray       # (n,) time of the last accepted measurement (-inf: never)
    initialized: np.ndarray  # (n,) bool
    t_state: float           # -inf before the first step
    #: (n,) consecutive measurements rejected by the gate since the last accepted one.
    rejections: np.ndarray = None

    def __post_init__(self):
        if self.rejections is None:
            self.rejections = np.zeros(self.x.shape[0], dtype=int)

    @staticmethod
    def empty(n: int) -> "TrackState":
        return TrackState(np.zeros((n, 6)), np.tile(np.eye(6), (n, 1, 1)), np.full(n, -np.inf),
                          np.zeros(n, dtype=bool), -np.inf, np.zeros(n, dtype=int))

    @property
    def n(self) -> int:
        return self.x.shape[0]

    @staticmethod
    def vector_size(n: int) -> int:
        return 45 * n + 1

    def to_vector(self) -> np.ndarray:
        """Flat float vector (for a Drake discrete state); infinities are stored as ±1e300."""
        v = np.concatenate([self.x.ravel(), self.P.ravel(), self.t_seen, self.initialized.astype(float),
                            self.rejections.astype(float), [self.t_state]])
        return np.clip(v, -1e300, 1e300)

    @staticmethod
    def from_vector(v: np.ndarray, n: int) -> "TrackState":
        v = np.asarray(v, dtype=float)
        if v.size != TrackState.vector_size(n):
            raise ValueError(f"track state vector has size {v.size}, expected {TrackState.vector_size(n)}")
        x = v[:6 * n].reshape(n, 6).copy()
        P = v[6 * n:42 * n].reshape(n, 6, 6).copy()
        t_seen = v[42 * n:43 * n].copy()
        t_seen[t_seen <= -1e299] = -np.inf
        init = v[43 * n:44 * n] > 0.5
        rejections = np.rint(v[44 * n:45 * n]).astype(int)
        t_state = float(v[-1])
        if t_state <= -1e299:
            t_state = -np.inf
        return TrackState(x, P, t_seen, init, t_state, rejections)


@dataclasses.dataclass
class StepReport:
    """What happened to each obstacle in one :meth:`ConstantVelocityTracker.step`."""

    initialized: np.ndarray  # (n,) bool: (re)initialised from this measurement
    updated: np.ndarray      # (n,) bool: ordinary Kalman update
    rejected: np.ndarray     # (n,) bool: measurement outside the gate
    #: (n,) bool: re-initialised because the gate had rejected ``reinit_after_rejections``
    #: measurements in a row (a change of velocity, not an outlier); also set in ``initialized``.
    manoeuvre: np.ndarray = None


def _transition(dt: float) -> np.ndarray:
    F = np.eye(6)
    F[:3, 3:] = dt * np.eye(3)
    return F


def _process_noise(dt: float, q: float) -> np.ndarray:
    I3 = np.eye(3)
    return q * np.block([[dt**3 / 3 * I3, dt**2 / 2 * I3], [dt**2 / 2 * I3, dt * I3]])


class ConstantVelocityTracker:
    """Parameters and update rules of the per-obstacle constant-velocity filters."""

    def __init__(self, process_noise_accel: float = 0.002, initial_velocity_std: float = 0.3,
                 stale_after_s: float = 1.0, gate_sigma: float = 6.0, reinit_after_rejections: int = 3):
        for name, val in (("process_noise_accel", process_noise_accel),
                          ("initial_velocity_std", initial_velocity_std),
                          ("stale_after_s", stale_after_s)):
            if not (math.isfinite(val) and val > 0):
                raise ValueError(f"{name} must be a positive finite number, got {val}")
        if not (math.isfinite(gate_sigma) and gate_sigma >= 0):
            raise ValueError(f"gate_sigma must be >= 0, got {gate_sigma}")
        self.q = float(process_noise_accel) ** 2
        self.v0_var = float(initial_velocity_std) ** 2
        self.stale_after_s = float(stale_after_s)
        if int(reinit_after_rejections) != reinit_after_rejections or reinit_after_rejections < 0:
            raise ValueError(f"reinit_after_rejections must be an integer >= 0, got {reinit_after_rejections}")
        self.gate2 = float(gate_sigma) ** 2
        self.reinit_after_rejections = int(reinit_after_rejections)

    @classmethod
    def from_config(cls, config) -> "ConstantVelocityTracker":
        return cls(config.process_noise_accel, config.initial_velocity_std, config.stale_after_s,
                   config.gate_sigma, config.reinit_after_rejections)

    # ---------------------------------------------------------------- prediction
    def predict(self, state: TrackState, t: float) -> TrackState:
        """The state predicted to time ``t`` (≥ ``state.t_state``); obstacles never seen unchanged."""
        if not math.isfinite(state.t_state):
            return dataclasses.replace(state, t_state=float(t))
        dt = float(t) - state.t_state
        if dt < -1e-12:
            raise ValueError(f"cannot predict backwards in time (from {state.t_state} to {t})")
        dt = max(dt, 0.0)
        x, P = state.x.copy(), state.P.copy()
        if dt > 0 and state.initialized.any():
            F = _transition(dt)
            Q = _process_noise(dt, self.q)
            m = state.initialized
            x[m] = x[m] @ F.T
            P[m] = F @ P[m] @ F.T + Q
        return TrackState(x, P, state.t_seen.copy(), state.initialized.copy(), float(t),
                          state.rejections.copy())

    def stale(self, state: TrackState, t: float) -> np.ndarray:
        """(n,) True where the obstacle was seen but not for more than ``stale_after_s``."""
        return state.initialized & (float(t) - state.t_seen > self.stale_after_s)

    def valid(self, state: TrackState, t: float) -> np.ndarray:
        return state.initialized & ~self.stale(state, t)

    # ---------------------------------------------------------------- measurement step
    def step(self, state: TrackState, t: float, seen: np.ndarray, z: np.ndarray, R: np.ndarray):
        """Predict to ``t`` and fuse the measurements ``z`` (n, 3) with covariances ``R`` (n, 3, 3)
        for the obstacles where ``seen``. Returns ``(new_state, StepReport)``.

        Never seen before → initialised at z with zero velocity. Stale (not seen for more than
        ``stale_after_s``) → position re-initialised at z, velocity kept. Otherwise a Kalman update,
        unless the innovation's Mahalanobis distance exceeds ``gate_sigma`` (rejected, counted as
        missed). The ``reinit_after_rejections``-th rejection in a row (0: never) is taken as a change
        of motion the small process noise cannot follow, not as an outlier: the position is
        re-initialised at z, the velocity kept with its covariance reset to
        ``initial_velocity_std``², so the next measurements re-estimate it.
        """
        n = state.n
        seen = np.asarray(seen, dtype=bool).reshape(n)
        z = np.asarray(z, dtype=float).reshape(n, 3)
        R = np.asarray(R, dtype=float).reshape(n, 3, 3)
        if np.any(~np.isfinite(z[seen])) or np.any(~np.isfinite(R[seen])):
            raise ValueError("measurement or covariance is not finite for a 'seen' obstacle")
        s = self.predict(state, t)
        t = s.t_state
        new = seen & ~s.initialized
        stale = seen & self.stale(s, t)
        upd = seen & s.initialized & ~stale
        rejected = np.zeros(n, dtype=bool)
        manoeuvre = np.zeros(n, dtype=bool)

        if new.any():
            s.x[new, :3] = z[new]
            s.x[new, 3:] = 0.0
            s.P[new] = 0.0
            s.P[new, :3, :3] = R[new]
            s.P[new, 3:, 3:] = self.v0_var * np.eye(3)
        if stale.any():
            s.x[stale, :3] = z[stale]
            s.P[stale, :3, :3] = R[stale]
            s.P[stale, :3, 3:] = 0.0
            s.P[stale, 3:, :3] = 0.0
        if upd.any():
            idx = np.flatnonzero(upd)
            P = s.P[idx]
            y = z[idx] - s.x[idx, :3]
            S = P[:, :3, :3] + R[idx]
            Sinv = np.linalg.inv(S)
            d2 = np.einsum("ni,nij,nj->n", y, Sinv, y)
            ok = np.ones(idx.size, dtype=bool) if self.gate2 == 0 else d2 <= self.gate2
            bad = idx[~ok]
            s.rejections[bad] += 1
            if self.reinit_after_rejections > 0:
                man = bad[s.rejections[bad] >= self.reinit_after_rejections]
                if man.size:
                    manoeuvre[man] = True
                    bad = bad[~manoeuvre[bad]]
                    s.x[man, :3] = z[man]
                    s.P[man] = 0.0
                    s.P[man, :3, :3] = R[man]
                    s.P[man, 3:, 3:] = self.v0_var * np.eye(3)
            rejected[bad] = True
            idx, P, y, Sinv = idx[ok], P[ok], y[ok], Sinv[ok]
            upd = np.zeros(n, dtype=bool)
            upd[idx] = True
            if idx.size:
                Kg = P[:, :, :3] @ Sinv                      # (m, 6, 3)
                s.x[idx] += np.einsum("nij,nj->ni", Kg, y)
                IKH = np.tile(np.eye(6), (idx.size, 1, 1))
                IKH[:, :, :3] -= Kg
                # Joseph form keeps P symmetric positive definite.
                P = IKH @ P @ IKH.transpose(0, 2, 1) + Kg @ R[idx] @ Kg.transpose(0, 2, 1)
                s.P[idx] = 0.5 * (P + P.transpose(0, 2, 1))
        accepted = new | stale | upd | manoeuvre
        s.t_seen[accepted] = t
        s.rejections[accepted] = 0
        s.initialized |= new
        return s, StepReport(new | stale | manoeuvre, upd, rejected, manoeuvre)

    # ---------------------------------------------------------------- outputs
    def outputs(self, state: TrackState, t: float):
        """At time ``t``: ``(positions (n,3), velocities (n,3), valid (n,), age (n,), pos_std (n,),
        vel_std (n,))``; extrapolated with the constant-velocity model; std = √ of the largest
        eigenvalue of the position / velocity covariance; never-seen obstacles have age = inf,
        std = inf and valid = False."""
        s = self.predict(state, max(float(t), state.t_state)) if math.isfinite(state.t_state) else state
        pos = s.x[:, :3].copy()
        vel = s.x[:, 3:].copy()
        valid = self.valid(s, t)
        age = np.where(s.initialized, float(t) - s.t_seen, np.inf)
        pos_std = np.sqrt(np.linalg.eigvalsh(s.P[:, :3, :3])[:, -1])
        vel_std = np.sqrt(np.linalg.eigvalsh(s.P[:, 3:, 3:])[:, -1])
        pos_std[~s.initialized] = np.inf
        vel_std[~s.initialized] = np.inf
        return pos, vel, valid, age, pos_std, vel_std
