"""Generalized-momentum observer of the external joint torque (De Luca's residual, as a Franka's
``tau_ext_hat`` is estimated), plain numpy.

With Drake's sign convention ``M v̇ + C(q, v) v = τ_g(q) + τ + τ_ext`` (``τ_g`` the generalized
gravity force, ``τ`` the joint torques, viscous damping folded into ``τ``) the momentum ``p = M v``
changes as

    ṗ = Ṁ v + M v̇ = τ + τ_g + Cᵀ v + τ_ext          (Ṁ = C + Cᵀ, so Ṁ v − C v = Cᵀ v)

and the residual

    r(t) = K ( p(t) − p(0) − ∫₀ᵗ (τ + τ_g + Cᵀ v + r) ds )

obeys ṙ = K (τ_ext − r): a first-order low-pass of the external torque with time constant 1/K,
with no joint acceleration anywhere. (The paper's and Franka's form, with g = −τ_g, is
r = K(p − ∫(τ + Cᵀq̇ − g + r)dt).) The quasi-static estimate (``systems/wrench_estimator.py``)
drops M v̇ instead, which at a task switch (large joint accelerations) reads as hundreds of newtons.

Discretised at the sample period ``dt`` (the plant's step): the integral advances by
``dt · (β_k + r_{k−1})`` with ``β_k = τ + τ_g + Cᵀ v`` of sample k, then ``r_k = K(p_k − p_0 − I_k)``.
With τ and the state after each step of a discrete plant (its net actuation output and state), this
matches the plant's semi-implicit step to first order in dt; it is stable for ``K dt < 1``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def coriolis_transpose_term(M_dot_v: np.ndarray, C_v: np.ndarray) -> np.ndarray:
    """Cᵀ v from Ṁ v and the bias term C v (Ṁ = C + Cᵀ for the Christoffel C)."""
    return np.asarray(M_dot_v, float) - np.asarray(C_v, float)


def mass_matrix_rate_times_v(mass_matrix_at, q: np.ndarray, v: np.ndarray, eps: float = 1e-5) -> np.ndarray:
    """Ṁ(q, v) v by a central difference of ``mass_matrix_at(q)`` along v: Ṁ = ∂M/∂q · v."""
    q, v = np.asarray(q, float), np.asarray(v, float)
    speed = np.linalg.norm(v)
    if speed == 0.0:
        return np.zeros_like(v)
    h = eps / speed
    return (mass_matrix_at(q + h * v) - mass_matrix_at(q - h * v)) @ v / (2.0 * h)


@dataclass
class ObserverState:
    """The observer's memory: initial momentum p0, the integral I, the residual r, a started flag."""

    p0: np.ndarray
    integral: np.ndarray
    residual: np.ndarray
    started: bool = False

    @staticmethod
    def empty(n: int) -> "ObserverState":
        return ObserverState(np.zeros(n), np.zeros(n), np.zeros(n), False)

    @staticmethod
    def size(n: int) -> int:
        return 3 * n + 1

    def to_vector(self) -> np.ndarray:
        return np.r_[self.p0, self.integral, self.residual, float(self.started)]

    @staticmethod
    def from_vector(x: np.ndarray, n: int) -> "ObserverState":
        x = np.asarray(x, float)
        return ObserverState(x[:n].copy(), x[n:2 * n].copy(), x[2 * n:3 * n].copy(), bool(x[3 * n] > 0.5))


def observer_step(state: ObserverState, p: np.ndarray, beta: np.ndarray, gain, dt: float) -> ObserverState:
    """One sample: ``p`` = M v, ``beta`` = τ + τ_g + Cᵀ v (both of this sample), ``gain`` K (1/s,
    scalar or per joint). The first sample only records p0 (the residual starts at 0)."""
    p = np.asarray(p, float)
    if not state.started:
        n = p.size
        return ObserverState(p.copy(), np.zeros(n), np.zeros(n), True)
    integral = state.integral + dt * (np.asarray(beta, float) + state.residual)
    residual = np.asarray(gain, float) * (p - state.p0 - integral)
    return ObserverState(state.p0, integral, residual, True)


def ee_wrench_from_joint_torque(J: np.ndarray, tau_ext: np.ndarray, damping: float = 1e-3) -> np.ndarray:
    """[f, m] at the point of the spatial-velocity Jacobian ``J`` (rows [ω; v]) whose joint torque is
    ``tau_ext`` (τ = Jᵀ [m; f]), by damped least squares (J Jᵀ + λ² I)⁻¹ J τ."""
    A = J @ J.T
    A[np.diag_indices(6)] += damping ** 2
    mf = np.linalg.solve(A, J @ np.asarray(tau_ext, float))
    return np.r_[mf[3:], mf[:3]]
