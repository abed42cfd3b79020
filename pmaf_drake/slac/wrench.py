"""External wrench estimation and the bimanual combination (paper §VII-A, Eqs. 50-51). Plain numpy.

Conventions (see also :mod:`pmaf_drake.slac.config`):
- a wrench is ``[f(3), m(3)]`` in world axes: the force and moment the ENVIRONMENT exerts on the
  robot, the moment taken about the point the wrench is "at" (an end effector, the absolute point);
- a geometric Jacobian is Drake's order ``[ω(3); v(3)]`` rows (angular first), world axes, so that
  ``J.T @ [m; f]`` is the generalized force of the wrench applied at the Jacobian's point.
"""
import numpy as np

__all__ = [
    "external_joint_torque",
    "wrench_from_joint_torque",
    "combine_bimanual_wrench",
    "dead_zone",
    "wrench_dead_zone",
    "contact_detected",
]


def external_joint_torque(tau_actuation, tau_gravity, bias=None, damping_torque=None) -> np.ndarray:
    """Generalized external force on an arm, the way a torque-sensing arm estimates it.

    Equation of motion (Drake's signs): ``M v̇ + C(q, v) v = τ_g + τ_act + τ_ext`` with ``τ_g`` the
    generalized gravity force (``plant.CalcGravityGeneralizedForces``, NOT its negative) and
    ``τ_act`` the actuation the joints apply. Quasi-statically (v̇ ≈ 0):
    ``τ_ext = C v − τ_g − τ_act`` (``bias`` = C v, optional; ``damping_torque`` = the joints'
    viscous torque −d·v if the model has joint damping, optional).
    """
    tau = -np.asarray(tau_actuation, dtype=float) - np.asarray(tau_gravity, dtype=float)
    if bias is not None:
        tau = tau + bias
    if damping_torque is not None:
        tau = tau - damping_torque
    return tau


def wrench_from_joint_torque(J_ee, tau_ext, damping: float = 1e-3) -> np.ndarray:
    """Maps a generalized external force to the wrench at the Jacobian's point: ``F = (Jᵀ)⁺ τ``.

    ``J_ee`` is the 6×n geometric Jacobian ``[J_ω; J_v]`` of the end-effector point. The damped
    left inverse of Jᵀ is ``(J Jᵀ + λ² I)⁻¹ J``. Returns ``[f(3), m(3)]``.
    """
    J = np.asarray(J_ee, dtype=float)
    tau = np.asarray(tau_ext, dtype=float)
    if J.ndim != 2 or J.shape[0] != 6 or J.shape[1] != tau.shape[-1]:
        raise ValueError(f"J_ee must be 6 x {tau.shape[-1]}, got {J.shape}")
    A = J @ J.T
    A[np.diag_indices(6)] += damping * damping
    mf = np.linalg.solve(A, J @ tau)  # [m; f]
    return np.concatenate((mf[3:], mf[:3]))


def _cross(a, b) -> np.ndarray:
    """3-vector cross product (np.cross costs ~10 µs per call; this ~1 µs)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def combine_bimanual_wrench(w_left, w_right, p_left, p_right, p_abs=None) -> np.ndarray:
    """Eq. (50): the external wrench at the absolute (intermediate) frame.

    ``w_left``/``w_right`` are ``[f, m]`` at the left/right end-effector points ``p_left``/``p_right``.
    Forces add; moments are moved to ``p_abs`` (default: the midpoint, which is the CDTS absolute
    position) with each hand's own lever arm:
    ``m = m_l + m_r + (p_l − p_a) × f_l + (p_r − p_a) × f_r``; with the midpoint this is the paper's
    ``m_l + m_r − ½ v_lr × f_l + ½ v_lr × f_r``, ``v_lr = p_r − p_l``.

    A self-equilibrated (internal, squeeze) pair — ``f_r = −f_l`` and zero total moment about any
    point — therefore contributes exactly zero, whatever ``p_abs``.
    """
    wl = np.asarray(w_left, dtype=float)
    wr = np.asarray(w_right, dtype=float)
    pl = np.asarray(p_left, dtype=float)
    pr = np.asarray(p_right, dtype=float)
    pa = 0.5 * (pl + pr) if p_abs is None else np.asarray(p_abs, dtype=float)
    fl, ml, fr, mr = wl[:3], wl[3:], wr[:3], wr[3:]
    out = np.empty(6)
    out[:3] = fl + fr
    # Sum the moments about the world origin first, then shift: exact cancellation of an internal
    # pair does not depend on where p_abs is.
    out[3:] = ml + mr + _cross(pl - pa, fl) + _cross(pr - pa, fr)
    return out


def dead_zone(x, half_width) -> np.ndarray:
    """Eq. (51), element-wise: 0 inside [−f_o, f_o], shifted towards 0 by f_o outside."""
    x = np.asarray(x, dtype=float)
    f_o = np.asarray(half_width, dtype=float)
    if np.any(f_o < 0):
        raise ValueError(f"dead-zone half width must be >= 0, got {half_width}")
    return np.sign(x) * np.maximum(np.abs(x) - f_o, 0.0)


def wrench_dead_zone(wrench, force_half_width: float, moment_half_width: float) -> np.ndarray:
    """Dead zone of Eq. (51) on forces (f_o for forces) and moments (f_o for moments) of ``[f, m]``."""
    w = np.asarray(wrench, dtype=float)
    return np.concatenate((dead_zone(w[:3], force_half_width), dead_zone(w[3:], moment_half_width)))


def contact_detected(wrench, force_threshold: float, moment_threshold: float) -> bool:
    """Element-wise test of the combined wrench against ``±[f_th, f_th, f_th, m_th, m_th, m_th]``."""
    a = np.abs(np.asarray(wrench, dtype=float))
    return bool(a[:3].max() > force_threshold or a[3:].max() > moment_threshold)
