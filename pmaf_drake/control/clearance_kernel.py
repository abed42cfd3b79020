"""The clearance guard's filter (`clearance.ClearanceGuard.filter`) compiled with numba.

The same computation as the numpy reference, in explicit loops (numba's ``np.linalg`` needs SciPy,
which is not a dependency): the kinematics of `control.kernel.fk` extended to every link frame, the
closest points of `clearance.closest_points`, the rows nᵀ J(p), and the minimum-norm correction
in the nullspace of the held rows E. Where the numpy code uses an orthonormal basis N of E's
nullspace (SVD), this uses the projector P = I − Eᵀ(EEᵀ)⁻¹E = N Nᵀ; the minimum-norm problem and
so the result are the same (``tests/test_control_clearance.py`` compares the two).
``filter_kernel`` returns the number of bound pairs and fills the corrected q̇ and a small report.
"""
from __future__ import annotations

import math

import numpy as np

from pmaf_drake.backend import njit
from pmaf_drake.control.kernel import _frames, _inv, _mm, _mmt, _mtm, _mtv, _mv, ee_from_frames, relative_rows

SPHERE, CAPSULE, BOX, CYLINDER = range(4)


@njit
def _closest(kind, X, size, c, out_p, out_n):
    """Signed distance from the point c to one primitive (pose X (4,4) in world); writes the
    surface point and the unit normal from c towards it (as clearance.closest_points)."""
    loc = np.empty(3)
    for i in range(3):
        loc[i] = (X[0, i] * (c[0] - X[0, 3]) + X[1, i] * (c[1] - X[1, 3]) + X[2, i] * (c[2] - X[2, 3]))
    qv = np.zeros(3)
    r_surf = 0.0
    inside_d = 0.0
    idir = np.zeros(3)
    if kind == SPHERE:
        r_surf = size[0]
    elif kind == CAPSULE:
        qv[2] = min(max(loc[2], -size[1]), size[1])
        r_surf = size[0]
    elif kind == BOX:
        ins = True
        for i in range(3):
            qv[i] = min(max(loc[i], -size[i]), size[i])
            if not abs(loc[i]) < size[i]:
                ins = False
        if ins:
            ax = 0
            gap = size[0] - abs(loc[0])
            for i in range(1, 3):
                g = size[i] - abs(loc[i])
                if g < gap:
                    gap = g
                    ax = i
            inside_d = gap
            s = 1.0 if loc[ax] > 0 else (-1.0 if loc[ax] < 0 else 1.0)
            idir[ax] = s
            for i in range(3):
                qv[i] = loc[i]
    else:  # CYLINDER
        r = size[0]
        hz = size[1]
        rho = math.hypot(loc[0], loc[1])
        s = r / rho if rho > r else 1.0
        qv[0] = loc[0] * s
        qv[1] = loc[1] * s
        qv[2] = min(max(loc[2], -hz), hz)
        if rho < r and abs(loc[2]) < hz:
            gr = r - rho
            gz = hz - abs(loc[2])
            inside_d = min(gr, gz)
            if gr < gz:
                rr = max(rho, 1e-12)
                idir[0] = loc[0] / rr
                idir[1] = loc[1] / rr
            else:
                idir[2] = 1.0 if loc[2] > 0 else (-1.0 if loc[2] < 0 else 1.0)
            for i in range(3):
                qv[i] = loc[i]
    nl = np.empty(3)
    if inside_d > 0:
        for i in range(3):
            nl[i] = -idir[i]
        d = -inside_d
        qs0, qs1, qs2 = loc[0] - inside_d * nl[0], loc[1] - inside_d * nl[1], loc[2] - inside_d * nl[2]
    else:
        v0, v1, v2 = qv[0] - loc[0], qv[1] - loc[1], qv[2] - loc[2]
        dist = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        if dist > 1e-12:
            nl[0], nl[1], nl[2] = v0 / dist, v1 / dist, v2 / dist
        else:
            nl[0], nl[1], nl[2] = 1.0, 0.0, 0.0
        d = dist - r_surf
        qs0, qs1, qs2 = qv[0] - r_surf * nl[0], qv[1] - r_surf * nl[1], qv[2] - r_surf * nl[2]
    for r in range(3):
        out_p[r] = X[r, 3] + X[r, 0] * qs0 + X[r, 1] * qs1 + X[r, 2] * qs2
        out_n[r] = X[r, 0] * nl[0] + X[r, 1] * nl[1] + X[r, 2] * nl[2]
    return d


@njit
def filter_kernel(q, qd, ob, q_min, q_max, T, M, D, bases, frame, kind, Xl, size, bound_r,
                  clearance, activation, gain, joint_row_speed, max_speed, out_qd, report):
    """The guard's filter; ``ob`` (M, 10) the obstacles (rows with valid <= 0.5 skipped; ``report[3]``
    indexes all rows). Returns the number of bound pairs;
    out_qd the corrected q̇; report [pairs, d_min, primitive, obstacle, correction, feasible].
    Long on purpose: one pass over the pairs and the active-set solve without calls that would move
    the rows between compiled functions."""
    P = frame.shape[0]
    nob = ob.shape[0]
    for j in range(14):
        out_qd[j] = qd[j]
    report[0] = 0.0
    report[1] = math.inf
    report[2] = -1.0
    report[3] = -1.0
    report[4] = 0.0
    report[5] = 1.0
    nvalid = 0
    for j in range(nob):
        if ob[j, 9] > 0.5:
            nvalid += 1
    if nvalid == 0:
        return 0
    F = np.empty((16, 4, 4))
    z = np.empty((14, 3))
    o = np.empty((14, 3))
    _frames(q, M, D, bases, F, z, o)
    XW = np.empty((P, 4, 4))
    for i in range(P):
        f = frame[i]
        for r in range(4):
            for c in range(4):
                XW[i, r, c] = (F[f, r, 0] * Xl[i, 0, c] + F[f, r, 1] * Xl[i, 1, c]
                               + F[f, r, 2] * Xl[i, 2, c] + F[f, r, 3] * Xl[i, 3, c])
    # pairs within the activation distance (bounding spheres first)
    maxp = P * nob
    pi = np.empty(maxp, np.int64)
    pd = np.empty(maxp)
    pp = np.empty((maxp, 3))
    pn = np.empty((maxp, 3))
    po = np.empty(maxp, np.int64)
    npair = 0
    wp = np.empty(3)
    wn = np.empty(3)
    c = np.empty(3)
    dmin = math.inf
    for j in range(nob):
        if not ob[j, 9] > 0.5:  # absent
            continue
        rad = max(ob[j, 3], max(ob[j, 4], ob[j, 5]))
        c[0], c[1], c[2] = ob[j, 0], ob[j, 1], ob[j, 2]
        for i in range(P):
            dx = XW[i, 0, 3] - c[0]
            dy = XW[i, 1, 3] - c[1]
            dz = XW[i, 2, 3] - c[2]
            if math.sqrt(dx * dx + dy * dy + dz * dz) - bound_r[i] - rad >= activation:
                continue
            d = _closest(kind[i], XW[i], size[i], c, wp, wn) - rad
            if d < dmin:
                dmin = d
                report[1] = d
                report[2] = i
                report[3] = j
            if d < activation:
                pi[npair] = i
                po[npair] = j
                pd[npair] = d
                for r in range(3):
                    pp[npair, r] = wp[r]
                    pn[npair, r] = wn[r]
                npair += 1
    report[0] = npair
    if npair == 0:
        return 0
    # rows nᵀ J(p) and the barrier bounds b
    A = np.zeros((npair + 28, 14))
    b = np.empty(npair + 28)
    any_viol = False
    for k in range(npair):
        i = pi[k]
        arm = frame[i] // 8
        kk = frame[i] % 8
        nx, ny, nz = pn[k, 0], pn[k, 1], pn[k, 2]
        for jj in range(kk):
            col = 7 * arm + jj
            rx = pp[k, 0] - o[col, 0]
            ry = pp[k, 1] - o[col, 1]
            rz = pp[k, 2] - o[col, 2]
            # z · (r × n)
            A[k, col] = (z[col, 0] * (ry * nz - rz * ny) + z[col, 1] * (rz * nx - rx * nz)
                         + z[col, 2] * (rx * ny - ry * nx))
        j = po[k]
        b[k] = nx * ob[j, 6] + ny * ob[j, 7] + nz * ob[j, 8] - gain * (pd[k] - clearance)
        s = 0.0
        for col in range(14):
            s += A[k, col] * qd[col]
        if b[k] - s > 1e-12:
            any_viol = True
    if not any_viol:
        return 0
    m = npair
    for col in range(14):
        lo = (q_min[col] - q[col]) / T
        hi = (q_max[col] - q[col]) / T
        if qd[col] - lo < joint_row_speed:
            A[m, col] = 1.0
            b[m] = lo
            m += 1
        if hi - qd[col] < joint_row_speed:
            A[m, col] = -1.0
            b[m] = -hi
            m += 1
    h = np.empty(m)
    for k in range(m):
        s = 0.0
        for col in range(14):
            s += A[k, col] * qd[col]
        h[k] = b[k] - s
    # held rows E (8, 14): relative pose (world axes) and the tray's tilt rates
    pe = np.empty((2, 3))
    Re = np.empty((2, 3, 3))
    Jv = np.empty((3, 14))
    Jw = np.empty((3, 14))
    ee_from_frames(F, z, o, D, pe, Re, Jv, Jw)  # the frames of this step, not computed again
    E = np.empty((8, 14))
    relative_rows(pe, Jv, Jw, E)
    for col in range(14):
        E[6, col] = 0.5 * Jw[0, col]
        E[7, col] = 0.5 * Jw[1, col]
    G8 = _mmt(E, E)
    for r in range(8):
        G8[r, r] += 1e-12
    Pm = -_mtm(E, _mm(_inv(G8), E))  # P = I - Eᵀ (EEᵀ)⁻¹ E
    for a in range(14):
        Pm[a, a] += 1.0
    Gt = _mm(A[:m], Pm)  # A P
    dq = np.zeros(14)
    ok = _min_norm(Gt, h, dq)
    # the speed cap
    mx = 0.0
    mq = 0.0
    for col in range(14):
        mx = max(mx, abs(qd[col] + dq[col]))
        mq = max(mq, abs(qd[col]))
    if mx > max_speed:
        cap = max(max_speed, mq)
        lo_s = 0.0
        hi_s = 1.0
        for _ in range(30):
            mid = 0.5 * (lo_s + hi_s)
            good = True
            for col in range(14):
                if abs(qd[col] + mid * dq[col]) > cap:
                    good = False
                    break
            if good:
                lo_s = mid
            else:
                hi_s = mid
        for col in range(14):
            dq[col] *= lo_s
        ok = False
    nb = 0
    for k in range(npair):
        if h[k] > 1e-12:
            nb += 1
    corr = 0.0
    for col in range(14):
        out_qd[col] = qd[col] + dq[col]
        corr = max(corr, abs(dq[col]))
    report[4] = corr
    report[5] = 1.0 if ok else 0.0
    return nb


@njit
def _min_norm(G, h, w):
    """clearance.min_norm_inequality (damping 1e-4) into w; returns whether every row holds."""
    m = G.shape[0]
    n = G.shape[1]
    tol = 1e-9
    damping = 1e-4
    active = np.zeros(m, np.bool_)
    hmax = -math.inf
    jmax = 0
    for i in range(m):
        if h[i] > hmax:
            hmax = h[i]
            jmax = i
    if hmax > tol:
        active[jmax] = True
    for i in range(n):
        w[i] = 0.0
    for _ in range(30):
        na = 0
        for i in range(m):
            if active[i]:
                na += 1
        if na == 0:
            break
        idx = np.empty(na, np.int64)
        t = 0
        for i in range(m):
            if active[i]:
                idx[t] = i
                t += 1
        Ga = np.empty((na, n))
        for a in range(na):
            Ga[a] = G[idx[a]]
        Gm = _mmt(Ga, Ga)
        for a in range(na):
            Gm[a, a] += damping
        Gi = _inv(Gm)
        ha = np.empty(na)
        for a in range(na):
            ha[a] = h[idx[a]]
        lam = _mv(Gi, ha)
        amin = int(np.argmin(lam))
        lmin = lam[amin]
        if lmin < -tol and na > 1:
            active[idx[amin]] = False
            continue
        wn = _mtv(Ga, np.maximum(lam, 0.0))
        for col in range(n):
            w[col] = wn[col]
        vmax = -math.inf
        jv = -1
        for i in range(m):
            if active[i]:
                continue
            acc = 0.0
            for col in range(n):
                acc += G[i, col] * w[col]
            v = h[i] - acc
            if v > vmax:
                vmax = v
                jv = i
        if jv < 0 or vmax <= tol:
            break
        active[jv] = True
    hm = 0.0
    for i in range(m):
        hm = max(hm, h[i])
    lim = 1e-6 + 1e-2 * hm
    for i in range(m):
        acc = 0.0
        for col in range(n):
            acc += G[i, col] * w[col]
        if h[i] - acc > lim:
            return False
    return True
