"""Task primitives of Table II on the cooperative dual task space, and the prioritisation algebra.

Everything here works on plain arrays: a task is an error and a Jacobian (rows x 14). The
prioritisation helpers (damped pseudo-inverse, nullspace projectors of augmented Jacobians) know
nothing of robots and are tested with random matrices.

Geometry (see docs/paper-map-control.md for the mapping to the paper's dual-quaternion form):
- relative pose: position of the left end-effector in the right end-effector frame and the relative
  rotation R_rel = R_2ᵀ R_1 (x_r = x_2* x_1, Eq. 38); a 6-row Jacobian with the same nullspace
  as the 8-row dual-quaternion Jacobian J_xr of Eq. (41);
- absolute position: the midpoint of the end-effectors (what x_a = x_2 x_r^{1/2} gives, Eq. 39);
- tilt: the code's Plücker-line variant l = R_aᵀ e_z (the world vertical seen from the absolute
  frame), primitive f = ‖l − l_0‖² (Eqs. 46-48), angle acos(l·l_0);
- joint limits: s = ½ Σ (q_i − q_mid,i)² (§V-E); the set test uses (q_i − q_mid,i)/Δ_i.
"""
from __future__ import annotations

import math

import numpy as np

EZ = np.array([0.0, 0.0, 1.0])
_SKEW_EZ = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
_I14 = np.eye(14)


# ----------------------------------------------------------------------------------------------
# Prioritisation algebra
# ----------------------------------------------------------------------------------------------

def damped_pinv_apply(J: np.ndarray, v: np.ndarray, lam: float) -> np.ndarray:
    """J# v with the robust pseudo-inverse J# = Jᵀ (J Jᵀ + λ I)⁻¹ (paper §VIII), via `solve`."""
    G = J @ J.T
    G.flat[:: G.shape[0] + 1] += lam
    return J.T @ np.linalg.solve(G, v)


def row_space_basis(J: np.ndarray, rtol: float = 1e-9):
    """(V, w): eigen-decomposition of J Jᵀ restricted to its non-negligible eigenvalues."""
    w, V = np.linalg.eigh(J @ J.T)
    keep = w > rtol * max(float(w[-1]), 1e-300)
    return V[:, keep], w[keep]


def projector_from_rows(J: np.ndarray, rtol: float = 1e-9) -> np.ndarray:
    """Exact nullspace projector P = I − J⁺J (undamped, rank-revealing: rank-deficient J is fine)."""
    V, w = row_space_basis(J, rtol)
    A = V.T @ J  # rows orthogonal, norms sqrt(w)
    return _I14[: J.shape[1], : J.shape[1]] - (A.T / w) @ A


def damped_projector_root_weights(G: np.ndarray, eps2: float) -> np.ndarray:
    """C = V diag(1 / max(σ_i², eps2)) Vᵀ for the Gram matrix G = A Aᵀ = V diag(σ_i²) Vᵀ of rows A = J P.

    Q = P − Aᵀ C A is symmetric, and Q² = P − Σ w_i v_i v_iᵀ (v_i the unit directions Aᵀ V_i / σ_i)
    with w_i = 1 where σ_i² ≥ eps2 (there Q = Q² is the exact projector of [J_prev; J]) and
    w_i = 1 − (1 − σ_i²/eps2)² below: a weak direction is removed only in part, continuously
    (with its slope) in σ and so smoothly in the joints near an algorithmic singularity, where the
    exact projector's weak direction turns by O(1/σ) per unit of joint motion. Everything
    subtracted lies in the row space of A ⊂ range(P): the rows above J stay exact. The tasks below
    are resolved in z with q̇ += Q Δz (CostpCore._recursive_velocity).
    """
    w, V = np.linalg.eigh(G)
    return (V / np.maximum(w, eps2)) @ V.T


def project_out_rows(P: np.ndarray, rows: np.ndarray, rtol: float = 1e-9) -> np.ndarray:
    """Projector of the augmented Jacobian [J_prev; rows] from P = P(J_prev) (P symmetric, P² = P).

    With R = rows P, P_aug = P − R⁺R (the residual rows R lie in range(P)). Dependent rows are
    dropped by the rank test, so the result stays an exact orthogonal projector.
    """
    R = rows @ P
    if R.shape[0] == 1:
        n2 = float(R[0] @ R[0])
        ref = float(rows[0] @ rows[0])
        if n2 <= rtol * max(ref, 1e-300):
            return P
        return P - np.outer(R[0], R[0] / n2)
    w, V = np.linalg.eigh(R @ R.T)
    ref = float(np.einsum("ij,ij->", rows, rows))
    keep = w > rtol * max(ref, 1e-300)
    if not keep.any():
        return P
    A = V[:, keep].T @ R
    return P - (A.T / w[keep]) @ A


def prioritized_velocity(u_first: np.ndarray, P_first: np.ndarray, task_u, task_rows) -> np.ndarray:
    """q̇ = u_1 + P_1 u_2 + P_{1:2} u_3 + ... (paper Eq. after (49); (53a)).

    ``task_u[k]`` is the joint velocity of the k-th lower task computed from that task alone,
    ``task_rows[k]`` its Jacobian rows stacked into the augmented Jacobian for the tasks below
    (None: nothing stacked).
    """
    qd = u_first.copy()
    P = P_first
    n = len(task_u)
    for k in range(n):
        qd += P @ task_u[k]
        if k + 1 < n and task_rows[k] is not None:
            P = project_out_rows(P, task_rows[k])
    return qd


# ----------------------------------------------------------------------------------------------
# Set-based activation (§VI-A conditions (i)-(iii)) with hysteresis
# ----------------------------------------------------------------------------------------------

def satisfied(e: float, e_dot: float, lo: float, hi: float, deadband: float = 0.0) -> bool:
    """True when any of the paper's deactivation conditions holds for a set (lo, hi):
    (i) e in (lo, hi); (ii) e >= hi and ė <= 0; (iii) e <= lo and ė >= 0 (the paper prints ē in
    (iii); the lower bound is meant). ``deadband``: |ė| below it counts as zero."""
    if lo < e < hi:
        return True
    if e >= hi and e_dot <= deadband:
        return True
    if e <= lo and e_dot >= -deadband:
        return True
    return False


def update_activation(active: bool, e: float, e_dot: float, lo: float, hi: float,
                      lo_on: float, hi_on: float, lo_off: float, hi_off: float,
                      deadband: float, dwell_done: bool = True) -> bool:
    """Hysteresis switching of a set-based task whose set is (lo, hi).

    Thresholds nest as ``lo <= lo_on <= lo_off`` and ``hi_off <= hi_on <= hi``.
    - An inactive task is activated when the conditions (i)-(iii) fail for the activation set
      (lo_on, hi_on): it reached the (slightly tightened) boundary and its evolution pushes outward.
    - An active task is released by (i) once it is back inside the tighter set (lo_off, hi_off),
      or by (ii)/(iii) when it sits outside the set itself and moves back inward faster than the
      dead band — the latter only after the minimum dwell time, so that (ii)/(iii) cannot chatter.
    """
    if not active:
        return not satisfied(e, e_dot, lo_on, hi_on, deadband)
    if lo_off < e < hi_off:
        return False
    if dwell_done and ((e >= hi and e_dot < -deadband) or (e <= lo and e_dot > deadband)):
        return False
    return True


# ----------------------------------------------------------------------------------------------
# Geometry of the cooperative primitives (from per-arm geometric Jacobians)
# ----------------------------------------------------------------------------------------------

def skew(v) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def rotation_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle) of R (robust for angles up to pi)."""
    c = max(-1.0, min(1.0, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)))
    ang = math.acos(c)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if ang < 1e-7:
        return 0.5 * v
    if math.pi - ang < 1e-4:
        # near pi: axis from the symmetric part
        B = 0.5 * (R + R.T) - c * np.eye(3)
        k = int(np.argmax(np.diag(B)))
        axis = B[:, k] / math.sqrt(max(B[k, k], 1e-300))
        if axis @ v < 0:
            axis = -axis
        return ang * axis
    return (ang / (2.0 * math.sin(ang))) * v


def rotation_sqrt(R: np.ndarray) -> np.ndarray:
    """The rotation with half the angle about the same axis (x_r^{1/2} of Eq. 39)."""
    r = rotation_log(R) * 0.5
    ang = math.sqrt(float(r @ r))
    if ang < 1e-12:
        return np.eye(3)
    K = skew(r / ang)
    return np.eye(3) + math.sin(ang) * K + (1.0 - math.cos(ang)) * (K @ K)


def relative_pose(p: np.ndarray, R: np.ndarray):
    """(p_rel, R_rel): the left end-effector (arm 0) seen from the right one (arm 1), x_r = x₂* x₁."""
    R2t = R[1].T
    return R2t @ (p[0] - p[1]), R2t @ R[0]


def relative_jacobian(p: np.ndarray, R: np.ndarray, Jv: np.ndarray, Jw: np.ndarray,
                      out: np.ndarray | None = None) -> np.ndarray:
    """6x14 Jacobian of [p_rel; rotation of R_rel] in the right end-effector frame.

    Rows 0-2: d/dt R₂ᵀ(p₁ − p₂) = R₂ᵀ(v₁ − v₂) + R₂ᵀ[p₁ − p₂]× ω₂; rows 3-5: R₂ᵀ(ω₁ − ω₂).
    ``Jv``/``Jw`` are 3x14 with arm 0 in columns 0-6 and arm 1 in 7-13.
    """
    M = np.empty((6, 14)) if out is None else out
    M[:3] = Jv
    M[3:] = Jw
    M[:3, 7:] = skew(p[0] - p[1]) @ Jw[:, 7:] - Jv[:, 7:]
    M[3:, 7:] *= -1.0
    R2t = R[1].T
    M[:3] = R2t @ M[:3]
    M[3:] = R2t @ M[3:]
    return M


def relative_error(p_rel0: np.ndarray, R_rel0: np.ndarray, p_rel: np.ndarray, R_rel: np.ndarray) -> np.ndarray:
    """6-vector error toward the start relative pose (position, rotation vector; right EE frame)."""
    e = np.empty(6)
    e[:3] = p_rel0 - p_rel
    e[3:] = rotation_log(R_rel0 @ R_rel.T)
    return e


def tilt_line(R_a: np.ndarray) -> np.ndarray:
    """l = R_aᵀ e_z: the world vertical seen from the absolute frame (code's r*·k·r, §5.3)."""
    return R_a[2].copy()


def tilt_line_jacobian(R_a: np.ndarray, Jw_a: np.ndarray) -> np.ndarray:
    """3x14 Jacobian of l = R_aᵀ e_z given the absolute angular-velocity Jacobian: R_aᵀ [e_z]× J_ω."""
    return R_a.T @ (_SKEW_EZ @ Jw_a)


def line_basis(l0x: float, l0y: float, l0z: float):
    """(b1x, b1y, b1z, b2x, b2y, b2z): an orthonormal basis of the plane across the unit vector l0
    (b1 = l0 × e_i / |…| with e_i the axis least aligned with l0, b2 = l0 × b1). Scalars only, so
    the compiled step (`pmaf_drake.control.kernel`) uses the same function."""
    ax, ay, az = abs(l0x), abs(l0y), abs(l0z)
    if ax <= ay and ax <= az:  # l0 × e_x
        cx, cy, cz = 0.0, l0z, -l0y
    elif ay <= az:  # l0 × e_y
        cx, cy, cz = -l0z, 0.0, l0x
    else:  # l0 × e_z
        cx, cy, cz = l0y, -l0x, 0.0
    nc = math.sqrt(cx * cx + cy * cy + cz * cz)
    b1x, b1y, b1z = cx / nc, cy / nc, cz / nc
    dx, dy, dz = l0y * b1z - l0z * b1y, l0z * b1x - l0x * b1z, l0x * b1y - l0y * b1x
    nd = math.sqrt(dx * dx + dy * dy + dz * dz)
    return b1x, b1y, b1z, dx / nd, dy / nd, dz / nd


def tilt_angle(l: np.ndarray, l0: np.ndarray) -> float:
    return math.atan2(float(np.linalg.norm(np.cross(l, l0))), float(l @ l0))  # exact near 0


def joint_limit_primitive(q: np.ndarray, q_mid: np.ndarray, half_range: np.ndarray,
                          exponent: int = 1, normalized: bool = False):
    """(s, J_s, n): the centring primitive and its gradient, and the normalised offsets
    n_i = (q_i − q_mid,i)/Δ_i (±1 at the limits) used by the set-based test.

    exponent 1, not normalised: the paper's s = ½Σ(q_i − q_mid,i)², J_s = (q − q_mid)ᵀ (§V-E).
    normalised: s = Δ̄² /(2p) Σ n_i^{2p} (Δ̄ = mean half range keeps the paper's scale), a
    "harsher penalty" (§IX-C) that pushes hardest on the joints nearest their limits.
    """
    dq = q - q_mid
    n = dq / half_range
    if not normalized and exponent == 1:
        return 0.5 * float(dq @ dq), dq, n
    scale = float(np.mean(half_range)) ** 2
    n2p1 = n ** (2 * exponent - 1) if exponent > 1 else n
    s = scale / (2 * exponent) * float(np.sum(n2p1 * n))
    return s, scale * n2p1 / half_range, n


def funnel_radius(d_min: float, r_min: float, r_max: float, d_near: float, d_far: float) -> float:
    """Funnel radius tied to the closest-obstacle clearance d_min (d̄ <- d_min, §V-C)."""
    if not d_min < d_far:  # also +inf (no obstacle)
        return r_max
    if d_min <= d_near:
        return r_min
    return r_min + (r_max - r_min) * (d_min - d_near) / (d_far - d_near)
