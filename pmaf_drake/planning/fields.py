"""Force laws of paper §IV-A..E as plain, broadcasting numpy functions (the reference formulas).

The vectorised agent step in :mod:`pmaf_drake.planning.agents` fuses these for speed; tests check
both against each other and against hand-worked cases. Conventions: vectors are (..., 3);
``d`` is the vector from the control point to the closest obstacle-surface point (paper Eq. 4);
``clearance`` is |d| - r_r, the gap between the control sphere and the obstacle.
"""
from __future__ import annotations

import numpy as np

EPS = 1e-12
CLEARANCE_FLOOR = 1e-5  # clearance is clamped here (contact); authors' code does the same


def dot(a, b):
    return np.einsum("...i,...i->...", a, b)


def norm(a):
    return np.sqrt(dot(a, a))


def unit(a, fallback=None):
    """a / |a|; rows with |a| < 1e-10 become ``fallback`` (default zero)."""
    a = np.asarray(a, dtype=float)
    n = norm(a)
    small = n < 1e-10
    out = a / np.where(small, 1.0, n)[..., None]
    if np.any(small):
        fb = np.zeros_like(a) if fallback is None else np.broadcast_to(fallback, a.shape)
        out = np.where(small[..., None], fb, out)
    return out


def cross(a, b):
    return np.cross(a, b)


def any_perpendicular(n):
    """A unit vector perpendicular to each n (n x e, e the world axis least aligned with n)."""
    n = np.asarray(n, dtype=float)
    e = np.zeros_like(n)
    k = np.argmin(np.abs(n), axis=-1)
    np.put_along_axis(e, k[..., None], 1.0, axis=-1)
    return unit(np.cross(n, e))


# -- Eqs. (2)-(3): velocity-limited attractor (Khatib [42]) --------------------------------------
def attractor_force(p, v, goal, k_a, k_d, v_max):
    """F_g = -k_d (v - nu * v_g), v_g = (k_a / k_d)(p_g - p), nu = min(1, v_max / |v_g|)."""
    v_g = (k_a / k_d) * (np.asarray(goal) - p)
    n = norm(v_g)
    nu = np.minimum(1.0, v_max / np.maximum(n, EPS))
    return -k_d * (v - nu[..., None] * v_g)


# -- Eqs. (4)-(5): circular-field force -----------------------------------------------------------
def cf_force_paper(c, v_rel, d, r_r, k_cf):
    """Paper: F = k_cf / (|d| - r_r) * v_hat x B, B = c x d; v_hat = unit(v_rel) (robot minus obstacle)."""
    vh = unit(v_rel)
    B = np.cross(c, d)
    clearance = np.maximum(norm(d) - r_r, CLEARANCE_FLOOR)
    return (k_cf / clearance)[..., None] * np.cross(vh, B)


def cf_force_code(c, v_rel, clearance, k_cf):
    """Authors' code: F = k_cf / clearance^2 * v_hat x (c x v_hat)."""
    vh = unit(v_rel)
    clearance = np.maximum(clearance, CLEARANCE_FLOOR)
    return (k_cf / clearance ** 2)[..., None] * np.cross(vh, np.cross(c, vh))


# -- Eqs. (6)-(8): goal scaling -------------------------------------------------------------------
def closeness_factor(clearance, r_d, variant="paper"):
    """Eq. (6): 1 - exp(-d / r_d); the code uses sqrt(d)."""
    d = np.asarray(clearance, dtype=float)
    if variant == "code":
        d = np.sqrt(np.maximum(d, 0.0))
    return 1.0 - np.exp(-d / r_d)


def occlusion_factor(g, d):
    """Eq. (7): (1 - cos angle(p_g - p_a, d))^2, in [0, 4]."""
    cos = dot(g, d) / np.maximum(norm(g) * norm(d), EPS)
    return (1.0 - cos) ** 2


def goal_scaling(v, F_g, g, clearance, d, r_d, v_min, xi, variant="paper"):
    """Eq. (8): 0 if the attractor would decelerate a slow agent far from the goal, else k_cl * k_oc."""
    off = (dot(v, F_g) <= 0.0) & (norm(v) <= v_min) & (norm(g) > xi)
    return np.where(off, 0.0, closeness_factor(clearance, r_d, variant) * occlusion_factor(g, d))


# -- Eq. (10): repulsive potential field (Khatib), sign corrected ---------------------------------
def repulsive_force(p, obstacle_center, clearance, k_r, r_d):
    """F_r = k_r * u * (1/d - 1/r_d) / d^2 for d < r_d, u = unit(p - obstacle): pushes away.

    Eq. (10) as printed, k_r d (1/|d| - 1/r_d) / |d|^2 with d = p_o - p_a, points toward the obstacle
    and decays like 1/|d|; we use the classical form of [42] that the text cites (= authors' code).
    """
    u = unit(np.asarray(p) - obstacle_center)
    d = np.maximum(clearance, CLEARANCE_FLOOR)
    mag = np.where(d < r_d, k_r * (1.0 / d - 1.0 / r_d) / d ** 2, 0.0)
    return mag[..., None] * u


# -- Eqs. (12)-(14): manipulability guidance ------------------------------------------------------
def manipulability_direction(J):
    """(sigma_min, w_min) of the 3 x n position Jacobian (w_min: left singular vector of sigma_min)."""
    U, S, _ = np.linalg.svd(np.asarray(J, dtype=float).reshape(3, -1))
    return float(S[-1]), U[:, -1].copy()


def manipulability_gain(sigma_min, lam_max, eps_sigma):
    """Eq. (14): lambda = (1 - sigma_min/eps) lambda_max inside the singular region, else 0."""
    return (1.0 - sigma_min / eps_sigma) * lam_max if sigma_min < eps_sigma else 0.0


def manipulability_force(J, F_nominal, lam_max, eps_sigma):
    """Eq. (13): F_sigma = lambda w_min, with w_min's sign chosen opposite to F_cf + F_g (F_nominal)."""
    sigma, w = manipulability_direction(J)
    lam = manipulability_gain(sigma, lam_max, eps_sigma)
    F_nominal = np.asarray(F_nominal, dtype=float)
    s = np.where(dot(F_nominal, w) > 0.0, -1.0, 1.0)
    return lam * s[..., None] * w


# -- Eqs. (15)-(17): joint-limit guidance ---------------------------------------------------------
def dead_zone(a, b):
    """Eq. (17): a + b if a < -b, a - b if a > b, else 0."""
    a = np.asarray(a, dtype=float)
    return np.where(a > b, a - b, np.where(a < -b, a + b, 0.0))


def joint_limit_force(J, q, q_min, q_max, k_bar, q_r):
    """Eqs. (15)-(16): F_j = k_jg J (q_c - q) / |J (q_c - q)|.

    k_jg = k_bar / q_r * max_i dz(|q_c,i - q_i| / h_i, 1 - q_r), with h_i the half range, so the ratio
    is 1 at a limit and the force is 0 until a joint enters the outer q_r fraction of its half range
    (the paper's "q_r = 0.5: zero until a joint reaches the outer 50% of its range"), and k_bar at a limit.
    """
    q = np.asarray(q, dtype=float)
    q_min = np.asarray(q_min, dtype=float)
    q_max = np.asarray(q_max, dtype=float)
    q_c = 0.5 * (q_min + q_max)
    half = 0.5 * (q_max - q_min)
    k = k_bar / q_r * float(np.max(dead_zone(np.abs(q_c - q) / half, 1.0 - q_r)))
    dx = np.asarray(J, dtype=float).reshape(3, -1) @ (q_c - q)
    n = float(np.linalg.norm(dx))
    if k == 0.0 or n < 1e-12:
        return np.zeros(3)
    return k * dx / n


# -- Eqs. (19)-(22): bounded integration ----------------------------------------------------------
def bounded_step(p, v, a, dt, v_max, a_max):
    """a is scaled to |a| <= a_max (k_ab); p+ = p + v dt + k_ab a dt^2/2; v+ = v + k_ab a dt scaled to
    |v+| <= v_max (k_vb, applied to the updated velocity, as the authors' code does)."""
    na = norm(a)
    a = a * np.minimum(1.0, a_max / np.maximum(na, EPS))[..., None]
    p_new = p + v * dt + 0.5 * dt * dt * a
    v_new = v + a * dt
    nv = norm(v_new)
    v_new = v_new * np.minimum(1.0, v_max / np.maximum(nv, EPS))[..., None]
    return p_new, v_new
