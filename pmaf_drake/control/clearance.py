"""Whole-body clearance guard (an extension; on by default, off with --options paper): no part of
the robots, the tray or the cup may come closer to an obstacle than a set clearance.

The paper guards only the control point's 5 cm ball (§III). In the full loop the arms, the tray and
the cup then pass through obstacles (docs/contact-free.md). This guard is a set-based task of the
controller's kind, d_i ≥ d_s for every pair i of (robot primitive, obstacle), placed just below the
relative pose and the tray's tilt: after the task-priority step has produced q̇, the smallest
change Δq̇ is added that

* leaves the relative pose and the tray's tilt rates unchanged (Δq̇ in the nullspace of
  E = [J_rel; the horizontal rows of the tray's angular velocity]), and
* makes every pair within ``activation`` of contact satisfy the barrier condition
  ḋ_i = n_iᵀ (v_i − v_obs) ≥ −γ (d_i − d_s)  (n_i from the obstacle to the robot's closest point,
  v_i that point's velocity, v_obs the obstacle's),
* and keeps each joint's next commanded position inside its limits.

That is the quadratic programme min ½‖w‖² s.t. (A N) w ≥ b − A q̇ with Δq̇ = N w (N an orthonormal
basis of E's nullspace), solved by a small active-set method. The condition binds only as a
pair approaches its clearance (a pair at distance d may approach at γ (d − d_s)), so the correction
grows continuously from zero and no activation threshold switches the commanded velocity.

Geometry: the models' own collision shapes (capsules of the links and hands, the tray's box, the
cup's cylinder and feet), each rigidly attached to a frame of `DualArmKinematics` (link k's frame,
or the end-effector frame for link 7, the hand and fingers; the tray and cup to the right
end-effector, which holds them while the relative pose is kept). `pmaf_drake.scene.robot_collision_primitives`
reads them from the Drake model; this module knows nothing of Drake. Obstacles are spheres (an
ellipsoid by its largest semi-axis: conservative).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pmaf_drake.backend import choose
from pmaf_drake.control.kinematics import DualArmKinematics

#: Primitive kinds.
SPHERE, CAPSULE, BOX, CYLINDER = range(4)
KIND_NAMES = ("sphere", "capsule", "box", "cylinder")


@dataclass
class Primitives:
    """Collision primitives in the frames of `DualArmKinematics`.

    frame (P,) int: 8 * arm + k, k = 0 the base, 1..6 link k, 7 the end-effector frame.
    kind (P,) int: SPHERE, CAPSULE, BOX, CYLINDER.
    X (P, 4, 4): the primitive's pose in its frame (its own axes: a capsule and a cylinder along z).
    size (P, 3): sphere (r, 0, 0); capsule (r, half length, 0); box (half extents); cylinder
    (r, half length, 0).
    names (P,): for reports, e.g. ``left_panda/panda_link5``.
    """

    frame: np.ndarray
    kind: np.ndarray
    X: np.ndarray
    size: np.ndarray
    names: list

    def __post_init__(self):
        self.frame = np.asarray(self.frame, dtype=np.intp).reshape(-1)
        self.kind = np.asarray(self.kind, dtype=np.intp).reshape(-1)
        self.X = np.asarray(self.X, float).reshape(-1, 4, 4)
        self.size = np.asarray(self.size, float).reshape(-1, 3)
        n = self.frame.size
        if not (self.kind.size == n and self.X.shape[0] == n and self.size.shape[0] == n and len(self.names) == n):
            raise ValueError("Primitives: frame, kind, X, size and names must have one entry per primitive")
        if np.any((self.frame < 0) | (self.frame > 15)):
            raise ValueError("Primitives: frame must be 8 * arm + k with arm 0/1 and k 0..7")
        if np.any((self.kind < 0) | (self.kind > 3)):
            raise ValueError("Primitives: unknown kind")

    @property
    def bounding_radius(self) -> np.ndarray:
        """Radius of a sphere about each primitive's origin that encloses it."""
        r = np.empty(self.kind.size)
        s = self.size
        for kind in range(4):
            m = self.kind == kind
            if kind == SPHERE:
                r[m] = s[m, 0]
            elif kind == CAPSULE:
                r[m] = s[m, 0] + s[m, 1]
            elif kind == BOX:
                r[m] = np.linalg.norm(s[m], axis=1)
            else:
                r[m] = np.hypot(s[m, 0], s[m, 1])
        return r


def closest_points(kind, X_W, size, c):
    """Signed distance from the points c (n, 3) to primitives (n of them, poses X_W (n, 4, 4) in
    world), with the closest point on each primitive's surface and the unit normal from c towards it
    (for a point inside: the direction out of the primitive, reversed, so that moving the
    primitive along n still increases the distance). Returns (d (n,), p (n, 3), n (n, 3))."""
    kind = np.asarray(kind)
    R = X_W[:, :3, :3]
    o = X_W[:, :3, 3]
    loc = np.einsum("nji,nj->ni", R, c - o)  # c in the primitive's axes
    q = np.zeros_like(loc)  # closest point on the core (segment / solid) in local axes
    r_surf = np.zeros(kind.size)  # the core's radius (sphere, capsule)
    inside_d = np.zeros(kind.size)  # depth when c is inside a solid core (box, cylinder)
    inside_dir = np.zeros_like(loc)
    sph = kind == SPHERE
    r_surf[sph] = size[sph, 0]
    cap = kind == CAPSULE
    if cap.any():
        q[cap, 2] = np.clip(loc[cap, 2], -size[cap, 1], size[cap, 1])
        r_surf[cap] = size[cap, 0]
    box = kind == BOX
    if box.any():
        h = size[box]
        lb = loc[box]
        qb = np.clip(lb, -h, h)
        q[box] = qb
        ins = np.all(np.abs(lb) < h, axis=1)
        if ins.any():
            gap = h[ins] - np.abs(lb[ins])  # distance to each face pair
            ax = np.argmin(gap, axis=1)
            idx = np.flatnonzero(box)[ins]
            inside_d[idx] = gap[np.arange(ax.size), ax]
            dirs = np.zeros((ax.size, 3))
            dirs[np.arange(ax.size), ax] = np.sign(lb[ins][np.arange(ax.size), ax]) + (lb[ins][np.arange(ax.size), ax] == 0)
            inside_dir[idx] = dirs
            q[idx] = lb[ins]
    cyl = kind == CYLINDER
    if cyl.any():
        r = size[cyl, 0]
        hz = size[cyl, 1]
        lc = loc[cyl]
        rho = np.hypot(lc[:, 0], lc[:, 1])
        s = np.where(rho > r, r / np.maximum(rho, 1e-300), 1.0)
        qc = np.column_stack([lc[:, 0] * s, lc[:, 1] * s, np.clip(lc[:, 2], -hz, hz)])
        q[cyl] = qc
        ins = (rho < r) & (np.abs(lc[:, 2]) < hz)
        if ins.any():
            idx = np.flatnonzero(cyl)[ins]
            gr = r[ins] - rho[ins]
            gz = hz[ins] - np.abs(lc[ins, 2])
            radial = gr < gz
            inside_d[idx] = np.minimum(gr, gz)
            rr = np.maximum(rho[ins], 1e-12)
            dr = np.column_stack([lc[ins, 0] / rr, lc[ins, 1] / rr, np.zeros(idx.size)])
            dz = np.zeros((idx.size, 3))
            dz[:, 2] = np.sign(lc[ins, 2]) + (lc[ins, 2] == 0)
            inside_dir[idx] = np.where(radial[:, None], dr, dz)
            q[idx] = lc[ins]
    v = q - loc  # from c to the core's closest point, local axes
    dist = np.linalg.norm(v, axis=1)
    inside = inside_d > 0
    nl = np.where(dist[:, None] > 1e-12, v / np.maximum(dist, 1e-300)[:, None], 0.0)
    # c at the core itself (a segment or a sphere's centre): any direction; take the local x axis
    deg = (dist <= 1e-12) & ~inside
    nl[deg] = (1.0, 0.0, 0.0)
    # inside a solid: the nearest face is at depth inside_d along inside_dir; moving the primitive
    # along -inside_dir (n = -dir) pushes it off c
    nl[inside] = -inside_dir[inside]
    d = np.where(inside, -inside_d, dist - r_surf)
    q_surf = np.where(inside[:, None], loc - inside_d[:, None] * nl, q - r_surf[:, None] * nl)
    p = o + np.einsum("nij,nj->ni", R, q_surf)
    n = np.einsum("nij,nj->ni", R, nl)
    return d, p, n


def held_rows(kin: DualArmKinematics) -> np.ndarray:
    """Rows (8, 14) whose rates the guard keeps: the relative pose's six (world axes, as
    `CostpCore._relative_block`) and the horizontal components of the tray's angular velocity
    ½(ω_1 + ω_2) (its tilt rates). ``kin`` must be evaluated at the joints."""
    p, Jv, Jw = kin.p, kin.Jv, kin.Jw
    d0, d1, d2 = (p[0] - p[1]).tolist()
    sk = np.array([[0.0, -d2, d1], [d2, 0.0, -d0], [-d1, d0, 0.0]])
    E = np.empty((8, 14))
    E[:3] = Jv
    E[3:6] = Jw
    E[:3, 7:] = sk @ Jw[:, 7:] - Jv[:, 7:]
    E[3:6, 7:] = -Jw[:, 7:]
    E[6:] = 0.5 * Jw[:2]
    return E


class ClearanceGuard:
    """The guard of the module docstring for a fixed set of primitives.

    ``filter(q, qd, obstacles, q_min, q_max, T)`` returns the corrected q̇ (a new array) and the
    number of pairs whose condition bound; ``last`` holds the last call's closest pair for reports.
    """

    def __init__(self, primitives: Primitives, clearance: float = 0.01, activation: float = 0.25,
                 gain: float = 2.0, kinematics: DualArmKinematics | None = None, joint_row_speed: float = 2.0,
                 max_speed: float = 2.0, backend: str = "auto"):
        if not (clearance >= 0 and activation > clearance and gain > 0):
            raise ValueError("ClearanceGuard: need 0 <= clearance < activation and gain > 0")
        self.prim = primitives
        self.clearance = float(clearance)
        self.activation = float(activation)
        self.gain = float(gain)
        # joints within this speed (rad/s) of the velocity that reaches a limit in one step get a row
        self.joint_row_speed = float(joint_row_speed)
        self.max_speed = float(max_speed)  # rad/s, the controller's max_joint_speed
        self.kin = kinematics or DualArmKinematics()
        self._bound_r = primitives.bounding_radius
        arm = primitives.frame // 8
        k = primitives.frame % 8
        # column mask per primitive: joints 1..k of its own arm move it
        cols = np.arange(14)
        self._mask = ((cols[None, :] // 7) == arm[:, None]) & ((cols[None, :] % 7) < k[:, None])
        self._frame_blocks = np.zeros((16, 4, 4))
        # backend (the controller's): the compiled filter (clearance_kernel.py) or this module's numpy
        # filter, its test oracle; the rule is pmaf_drake.backend.choose
        from pmaf_drake.control import kernel as _kn

        self.backend = choose(backend, "ClearanceGuard backend")
        if self.backend == "numba":
            self._M, self._D, self._bases = _kn.chain_params(self.kin)
            self._out = np.empty(14)
            self._report = np.empty(6)
            self._frame_i = np.ascontiguousarray(primitives.frame.astype(np.int64))
            self._kind_i = np.ascontiguousarray(primitives.kind.astype(np.int64))
            self._Xl = np.ascontiguousarray(primitives.X)
            self._size = np.ascontiguousarray(primitives.size)
        self.last = {"pairs": 0, "bound": 0, "d_min": math.inf, "primitive": -1, "obstacle": -1,
                     "correction": 0.0}

    # --------------------------------------------------------------------------------------
    def frames(self, q: np.ndarray) -> np.ndarray:
        """World poses (16, 4, 4) of the frames 8 * arm + k at joints q (also leaves self.kin at q)."""
        kin = self.kin
        kin.evaluate(q)
        T = kin._T
        F = self._frame_blocks
        F[:8] = T[:, :4, :4]
        F[8:] = T[:, 4:, 4:]
        return F

    def world_poses(self, q: np.ndarray) -> np.ndarray:
        """The primitives' world poses (P, 4, 4) at joints q."""
        F = self.frames(q)
        return F[self.prim.frame] @ self.prim.X

    def distances(self, q, centres, radii):
        """Signed distance (P, M) from every primitive to every obstacle sphere (exact, all pairs)."""
        XW = self.world_poses(q)
        P, M = XW.shape[0], len(centres)
        ii, jj = np.meshgrid(np.arange(P), np.arange(M), indexing="ij")
        d, _, _ = closest_points(self.prim.kind[ii.ravel()], XW[ii.ravel()], self.prim.size[ii.ravel()],
                                 np.asarray(centres, float)[jj.ravel()])
        return (d - np.asarray(radii, float)[jj.ravel()]).reshape(P, M)

    def point_rows(self, prim_idx, points, normals):
        """Rows nᵀ J(p) (n, 14): the rate of change of the distance along n of the point p rigidly
        attached to each primitive's frame, per joint velocity (self.kin must be at the joints)."""
        kin = self.kin
        T = kin._T
        # joint j (0..6) of arm a: axis z = T[j+1] column 2, a point on it = T[j+1] origin
        z = np.empty((14, 3))
        o = np.empty((14, 3))
        for a in range(2):
            blk = slice(4 * a, 4 * a + 3)
            z[7 * a:7 * a + 7] = T[1:, blk, 4 * a + 2]
            o[7 * a:7 * a + 7] = T[1:, blk, 4 * a + 3]
        r = points[:, None, :] - o[None, :, :]  # (n, 14, 3)
        rows = np.einsum("njk,njk->nj", np.cross(r, normals[:, None, :]), np.broadcast_to(z, r.shape))
        # n · (z × r) = z · (r × n)
        return rows * self._mask[prim_idx]

    def _filter_compiled(self, q, qd, ob, q_min, q_max, T):
        from pmaf_drake.control.clearance_kernel import filter_kernel

        rep = self._report
        c = np.ascontiguousarray
        nb = filter_kernel(c(q, float), c(qd), c(ob), c(q_min, float), c(q_max, float), float(T),
                           self._M, self._D, self._bases, self._frame_i, self._kind_i, self._Xl, self._size,
                           self._bound_r, self.clearance, self.activation, self.gain, self.joint_row_speed,
                           self.max_speed, self._out, rep)
        self._last = None  # built from the report when read (see `last`)
        self._last_nb = nb
        return self._out.copy(), int(nb)

    @property
    def last(self) -> dict:
        """The last call's report: pairs checked, pairs bound, the smallest distance seen, its
        primitive and obstacle (indices), the largest joint-velocity correction and (when any pair
        bound) whether every condition could be met."""
        if self._last is None:
            rep, nb = self._report, self._last_nb
            self._last = {"pairs": int(rep[0]), "bound": int(nb), "d_min": float(rep[1]),
                          "primitive": int(rep[2]), "obstacle": int(rep[3]), "correction": float(rep[4])}
            if nb:
                self._last["feasible"] = bool(rep[5] > 0.5)
        return self._last

    @last.setter
    def last(self, value: dict) -> None:
        self._last = value

    @property
    def last_d_min(self) -> float:
        """``last["d_min"]`` without building the report (the 1 kHz record reads it every step)."""
        if self._last is None:
            return float(self._report[1])
        return self._last["d_min"]

    # --------------------------------------------------------------------------------------
    def filter(self, q, qd, obstacles, q_min, q_max, T, equality_rows="held"):
        """Corrected joint velocity for commanded joints q (14) and the stack's q̇ (14).

        ``obstacles``: (M, 10) rows [centre(3), radii(3), velocity(3), valid]; ``equality_rows``:
        rows E (m, 14) whose rates must not change, or 'held' (default) for :func:`held_rows` (the
        relative pose and the tray tilt), or None for none. Returns (q̇', n_bound)."""
        qd = np.asarray(qd, float)
        ob = np.asarray(obstacles, float).reshape(-1, 10)
        if self.backend == "numba" and isinstance(equality_rows, str):
            return self._filter_compiled(q, qd, ob, q_min, q_max, T)
        keep = np.flatnonzero(ob[:, 9] > 0.5)
        ob = ob[keep]
        self.last = {"pairs": 0, "bound": 0, "d_min": math.inf, "primitive": -1, "obstacle": -1,
                     "correction": 0.0}
        if ob.shape[0] == 0:
            return qd.copy(), 0
        C, rad, V = ob[:, :3], ob[:, 3:6].max(axis=1), ob[:, 6:9]
        XW = self.world_poses(q)
        centres = XW[:, :3, 3]
        lower = (np.linalg.norm(centres[:, None, :] - C[None, :, :], axis=2)
                 - self._bound_r[:, None] - rad[None, :])
        pi, oj = np.nonzero(lower < self.activation)
        if pi.size == 0:
            return qd.copy(), 0
        d, p, n = closest_points(self.prim.kind[pi], XW[pi], self.prim.size[pi], C[oj])
        d = d - rad[oj]
        k = int(np.argmin(d))
        self.last.update(d_min=float(d[k]), primitive=int(pi[k]), obstacle=int(keep[oj[k]]))
        near = d < self.activation
        if not near.any():
            return qd.copy(), 0
        pi, oj, d, p, n = pi[near], oj[near], d[near], p[near], n[near]
        A = self.point_rows(pi, p, n)
        b = np.einsum("ij,ij->i", n, V[oj]) - self.gain * (d - self.clearance)
        npair = pi.size
        self.last["pairs"] = int(npair)
        if not np.any(b - A @ qd > 1e-12):
            return qd.copy(), 0
        # joint limits: T (q̇ + Δ) stays within [q_min - q, q_max - q] (the rows of joints whose
        # correction could take them past a limit within this step: within max_step of one)
        lo = (np.asarray(q_min) - q) / T
        hi = (np.asarray(q_max) - q) / T
        near_lo = np.flatnonzero(qd - lo < self.joint_row_speed)
        near_hi = np.flatnonzero(hi - qd < self.joint_row_speed)
        I = np.eye(14)
        A = np.vstack([A, I[near_lo], -I[near_hi]])
        b = np.concatenate([b, lo[near_lo], -hi[near_hi]])
        h = b - A @ qd
        if isinstance(equality_rows, str):
            equality_rows = held_rows(self.kin)  # self.kin is at q (world_poses)
        if equality_rows is not None and len(equality_rows):
            _, s, Vt = np.linalg.svd(np.asarray(equality_rows, float))
            rank = int(np.sum(s > 1e-9 * max(s[0], 1e-300)))
            N = Vt[rank:].T  # (14, 14 - rank)
        else:
            N = np.eye(14)
        G = A @ N
        w, ok = min_norm_inequality(G, h)
        dq = N @ w
        # the joints' speed limit: the correction is shortened so that no joint exceeds max_speed
        # (the guard cannot ask for more than the arms can do; the pair is then not fully served)
        m = float(np.max(np.abs(qd + dq)))
        if m > self.max_speed:
            lo_s, hi_s = 0.0, 1.0  # largest s in [0, 1] with |q̇ + s Δ|_inf <= max(max_speed, |q̇|_inf)
            cap = max(self.max_speed, float(np.max(np.abs(qd))))
            for _ in range(30):
                mid = 0.5 * (lo_s + hi_s)
                if np.max(np.abs(qd + mid * dq)) <= cap:
                    lo_s = mid
                else:
                    hi_s = mid
            dq = lo_s * dq
            ok = False
        self.last["bound"] = int(np.sum(h[:npair] > 1e-12))
        self.last["correction"] = float(np.max(np.abs(dq)))
        self.last["feasible"] = ok
        return qd + dq, self.last["bound"]


def min_norm_inequality(G: np.ndarray, h: np.ndarray, max_iter: int = 30, tol: float = 1e-9,
                        damping: float = 1e-4):
    """min ½‖w‖² s.t. G w ≥ h by a primal active-set method (the active rows solved as equalities,
    w = G_aᵀ λ, a row with λ < 0 dropped, the most violated row added). Returns (w, satisfied):
    ``satisfied`` whether every row holds (within 1 % of the largest demand h). The active rows' Gram matrix is damped
    (G_a G_aᵀ + damping I), so nearly dependent rows (two obstacles pressing from opposite sides)
    give a bounded compromise instead of an unbounded w."""
    m = G.shape[0]
    active = np.zeros(m, dtype=bool)
    active[np.argmax(h)] = h.max() > tol
    w = np.zeros(G.shape[1])
    for _ in range(max_iter):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        Ga = G[idx]
        lam = np.linalg.solve(Ga @ Ga.T + damping * np.eye(idx.size), h[idx])
        if lam.min() < -tol and idx.size > 1:
            active[idx[np.argmin(lam)]] = False
            continue
        w = Ga.T @ np.maximum(lam, 0.0)
        viol = h - G @ w
        viol[active] = -np.inf
        j = int(np.argmax(viol))
        if viol[j] <= tol:
            break
        active[j] = True
    # the damping leaves a row short by about damping / |g|² of its demand
    return w, bool(np.all(h - G @ w <= 1e-6 + 1e-2 * max(0.0, float(h.max()))))
