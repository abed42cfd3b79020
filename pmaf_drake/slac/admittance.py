"""Rotational admittance of the absolute frame (paper Eq. 52). Plain numpy.

    q̇_rot = J_rot⁺ ∫₀ᵗ (m*_ext(τ) − k_ω ω(τ)) dτ

``s = ∫(m* − k_ω ω)`` is the commanded angular velocity of the absolute frame (world axes; the
paper's implicit unit admittance "inertia" is kept as ``moment_gain``, rad/s² per N·m). The caller
owns ``s`` (in a Drake Context); these functions only advance and map it.
"""
import math

import numpy as np

__all__ = ["damped_pinv_apply", "admittance_step", "admittance_joint_velocity"]


def damped_pinv_apply(J, x, damping: float) -> np.ndarray:
    """``Jᵀ (J Jᵀ + λ² I)⁻¹ x`` — the damped (robust) right pseudo-inverse of J applied to x."""
    J = np.asarray(J, dtype=float)
    A = J @ J.T
    A[np.diag_indices(A.shape[0])] += damping * damping
    return J.T @ np.linalg.solve(A, np.asarray(x, dtype=float))


def admittance_step(s, m_star, omega, k_omega: float, dt: float, moment_gain: float = 1.0,
                    max_speed: float = np.inf) -> np.ndarray:
    """One explicit-Euler step of the integral of Eq. (52).

    ``m_star``: dead-zoned external moment at the absolute point (Eq. 51 applied), N·m;
    ``omega``: the absolute frame's angular velocity, rad/s. Returns the new ``s`` with its norm
    limited to ``max_speed`` (an anti-windup bound; the paper has none).
    """
    s_new = s + dt * (moment_gain * np.asarray(m_star, dtype=float) - k_omega * np.asarray(omega, dtype=float))
    n = math.sqrt(s_new @ s_new)
    if n > max_speed:
        s_new *= max_speed / n
    return s_new


def admittance_joint_velocity(J_rot, s, damping: float) -> np.ndarray:
    """``q̇_rot = J_rot⁺ s`` with the damped pseudo-inverse; ``J_rot`` is 3×n (ω = J_rot q̇)."""
    J = np.asarray(J_rot, dtype=float)
    if J.ndim != 2 or J.shape[0] != 3:
        raise ValueError(f"J_rot must be 3 x n, got {J.shape}")
    return damped_pinv_apply(J, s, damping)
