"""Compiled (numba) control step: the same computation as :meth:`CostpCore.step` (numpy reference)
as scalar loops on the flat state vector.

Used by :class:`pmaf_drake.control.costp.CostpCore` when ``ControllerConfig.backend`` is 'numba', or
'auto' with numba installed and a configuration the kernel covers (recursive resolution, no σ_min
task; see :func:`kernel_supports`). ``tests/test_control_kernel.py`` checks it against the numpy step
over closed loops with task switches. The numpy step is the test oracle of this kernel and the real
fallback for the configurations it does not cover (the rule: :func:`pmaf_drake.backend.choose`).

Linear algebra without LAPACK (numba's ``np.linalg`` needs SciPy, which is not a dependency): small
inverses by Gauss-Jordan elimination with partial pivoting, symmetric eigen-decompositions (the
rank-revealing projector paths) by cyclic Jacobi rotations. Where the numpy code tests a result for
finiteness or conditioning the kernel makes the same test, so both take the same branch.

Layout of the parameter arrays: :func:`pack_params` (built once by ``CostpCore``).
"""
from __future__ import annotations

import math

import numpy as np

from pmaf_drake.backend import njit
from pmaf_drake.control.tasks import line_basis


REL, ABS, TILT, JL, SV = 0, 1, 2, 3, 4

# float parameters (fp[...])
F_T, F_INVT, F_TP, F_VMAX, F_RAMP, F_FILT, F_KREL, F_LREL, F_LABS, F_LTILT, F_LJL = range(11)
(F_RMIN, F_RMAX, F_DNEAR, F_DFAR, F_INNER, F_GABS, F_MAXCORR, F_MAXRESC, F_GTILT, F_GJL,
 F_JLMAX, F_DWELL, F_DB, F_TBOUND, F_TON, F_TOFF, F_FHYST, F_JLON, F_JLOFF, F_BLEND, F_QDMAX,
 F_JLSCALE, F_AMAXT, F_ACAP, F_JLHOLD, F_GYAW, F_YAWMAX, F_LYAW, F_TLINE, F_YAWUP, F_PABS) = range(11, 42)
N_FP = 42
# integer parameters (ip[...])
I_FROWS, I_SWITCH, I_CLAMP, I_JLEXP, I_JLNORM, I_NPRIO, I_NINACT, I_NFIXED = range(8)
I_PRIO, I_INACT, I_FIXED = 8, 13, 18
N_IP = 23
# state offsets (off[...])
(O_Q, O_QD, O_PREL0, O_RREL0, O_H0, O_L0, O_ACT, O_BLK, O_BLKP, O_ORD, O_ORDP, O_NACT, O_NACTP, O_LAM,
 O_TPREV, O_DPREV, O_ERR, O_RELROT, O_RAD, O_SINCE, O_SINCEJ, O_SW, O_CL, O_PABS, O_JABS, O_REF,
 O_BUFSIZE, O_VABS, O_YAW0, O_QDDPK, O_QDDOV) = range(31)
N_OFF = 31


_njit = njit  # the name the control kernels have used; pmaf_drake.backend.njit is the one decorator


_line_basis = njit(line_basis)  # the numpy step's own function, compiled


# ----------------------------------------------------------------------------------------------
# small dense linear algebra (numba's `@` needs SciPy's BLAS: explicit loops)
# ----------------------------------------------------------------------------------------------

@njit
def _mm(A, B):
    m, k = A.shape
    n = B.shape[1]
    C = np.zeros((m, n))
    for i in range(m):
        for l in range(k):
            a = A[i, l]
            if a != 0.0:
                for j in range(n):
                    C[i, j] += a * B[l, j]
    return C


@njit
def _mmt(A, B):
    """A @ B.T"""
    m, k = A.shape
    n = B.shape[0]
    C = np.empty((m, n))
    for i in range(m):
        for j in range(n):
            s = 0.0
            for l in range(k):
                s += A[i, l] * B[j, l]
            C[i, j] = s
    return C


@njit
def _mtm(A, B):
    """A.T @ B"""
    k, m = A.shape
    n = B.shape[1]
    C = np.zeros((m, n))
    for l in range(k):
        for i in range(m):
            a = A[l, i]
            if a != 0.0:
                for j in range(n):
                    C[i, j] += a * B[l, j]
    return C


@njit
def _mv(A, v):
    m, k = A.shape
    out = np.empty(m)
    for i in range(m):
        s = 0.0
        for l in range(k):
            s += A[i, l] * v[l]
        out[i] = s
    return out


@njit
def _mtv(A, v):
    """A.T @ v"""
    k, m = A.shape
    out = np.zeros(m)
    for l in range(k):
        vl = v[l]
        for i in range(m):
            out[i] += A[l, i] * vl
    return out



@njit
def _axpy(y, a, x):
    """y += a * x (in place)."""
    for i in range(y.shape[0]):
        y[i] += a * x[i]


@njit
def _add(y, x):
    """y += x (in place)."""
    for i in range(y.shape[0]):
        y[i] += x[i]


@njit
def _msub(P, X):
    """P - X (new matrix)."""
    out = np.empty_like(P)
    for i in range(P.shape[0]):
        for j in range(P.shape[1]):
            out[i, j] = P[i, j] - X[i, j]
    return out


@njit
def _inv(A):
    """Inverse by Gauss-Jordan with partial pivoting; NaN-filled when a pivot is exactly 0."""
    n = A.shape[0]
    M = A.copy()
    X = np.eye(n)
    for c in range(n):
        p = c
        best = abs(M[c, c])
        for r in range(c + 1, n):
            if abs(M[r, c]) > best:
                best = abs(M[r, c])
                p = r
        if best == 0.0 or not math.isfinite(best):
            X[:, :] = np.nan
            return X
        if p != c:
            for j in range(n):
                t = M[c, j]
                M[c, j] = M[p, j]
                M[p, j] = t
                t = X[c, j]
                X[c, j] = X[p, j]
                X[p, j] = t
        piv = M[c, c]
        for j in range(n):
            M[c, j] /= piv
            X[c, j] /= piv
        for r in range(n):
            if r != c:
                f = M[r, c]
                if f != 0.0:
                    for j in range(n):
                        M[r, j] -= f * M[c, j]
                        X[r, j] -= f * X[c, j]
    return X


@njit
def _sym_eig(A):
    """(w ascending, V) of a symmetric matrix by cyclic Jacobi rotations (columns of V = vectors)."""
    n = A.shape[0]
    a = A.copy()
    V = np.eye(n)
    for _sweep in range(60):
        off = 0.0
        tot = 0.0
        for i in range(n):
            for j in range(n):
                if i != j:
                    off += a[i, j] * a[i, j]
                tot += a[i, j] * a[i, j]
        if off <= 1e-32 * tot or off == 0.0:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):
                    akp = a[k, p]
                    akq = a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(n):
                    apk = a[p, k]
                    aqk = a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
                for k in range(n):
                    vkp = V[k, p]
                    vkq = V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    w = np.empty(n)
    Vs = np.empty((n, n))
    used = np.zeros(n, dtype=np.bool_)
    for k in range(n):  # ascending (selection; n <= 14)
        best = -1
        for i in range(n):
            if not used[i] and (best < 0 or a[i, i] < a[best, best]):
                best = i
        used[best] = True
        w[k] = a[best, best]
        for r in range(n):
            Vs[r, k] = V[r, best]
    return w, Vs


@njit
def _project_out_rows(P, rows, rtol):
    """tasks.project_out_rows: projector of [J_prev; rows] from P = P(J_prev)."""
    m = rows.shape[0]
    R = _mm(rows, P)
    if m == 1:
        n2 = 0.0
        ref = 0.0
        for j in range(14):
            n2 += R[0, j] * R[0, j]
            ref += rows[0, j] * rows[0, j]
        if n2 <= rtol * max(ref, 1e-300):
            return P
        out = P.copy()
        for i in range(14):
            ri = R[0, i]
            for j in range(14):
                out[i, j] -= ri * (R[0, j] / n2)
        return out
    w, V = _sym_eig(_mmt(R, R))
    ref = 0.0
    for i in range(m):
        for j in range(14):
            ref += rows[i, j] * rows[i, j]
    thr = rtol * max(ref, 1e-300)
    out = P.copy()
    any_kept = False
    for k in range(m):
        if w[k] > thr:
            any_kept = True
            a = np.zeros(14)
            for i in range(m):
                vik = V[i, k]
                for j in range(14):
                    a[j] += vik * R[i, j]
            for i in range(14):
                ai = a[i] / w[k]
                for j in range(14):
                    out[i, j] -= ai * a[j]
    if not any_kept:
        return P
    return out


# ----------------------------------------------------------------------------------------------
# kinematics (kinematics.DualArmKinematics)
# ----------------------------------------------------------------------------------------------

@njit
def _frames(q, M, D, bases, F, z, o):
    """F (16,4,4): frame 8*arm + k in world (k = 0 base, 1..7 after link k); z, o (14,3): joint
    axes and a point on each axis."""
    B = np.empty((4, 4))
    for arm in range(2):
        f0 = 8 * arm
        for r in range(4):
            for c in range(4):
                F[f0, r, c] = bases[arm, r, c]
        for i in range(7):
            qi = q[7 * arm + i]
            cq = math.cos(qi)
            sq = math.sin(qi)
            for r in range(4):
                m0 = M[i, r, 0]
                m1 = M[i, r, 1]
                m2 = M[i, r, 2]
                B[r, 0] = cq * m0 + sq * m1
                B[r, 1] = cq * m1 - sq * m0
                B[r, 2] = m2
                B[r, 3] = D[i] * m2 + M[i, r, 3]
            for r in range(4):
                for c in range(4):
                    F[f0 + i + 1, r, c] = (F[f0 + i, r, 0] * B[0, c] + F[f0 + i, r, 1] * B[1, c]
                                           + F[f0 + i, r, 2] * B[2, c] + F[f0 + i, r, 3] * B[3, c])
            for r in range(3):
                z[7 * arm + i, r] = F[f0 + i + 1, r, 2]
                o[7 * arm + i, r] = F[f0 + i + 1, r, 3]


@njit
def fk(q, M, D, bases, p, R, Jv, Jw):
    """Both arms: end-effector positions p (2,3), rotations R (2,3,3), geometric Jacobians Jv, Jw
    (3,14; arm 0 in columns 0-6). M (7,4,4) = Rx(alpha) Tx(a) per link, D (7) the d offsets."""
    F = np.empty((16, 4, 4))
    z = np.empty((14, 3))
    o = np.empty((14, 3))
    _frames(q, M, D, bases, F, z, o)
    ee_from_frames(F, z, o, D, p, R, Jv, Jw)


@njit
def ee_from_frames(F, z, o, D, p, R, Jv, Jw):
    """fk's outputs from the frames, joint axes and axis points of `_frames`."""
    for arm in range(2):
        f7 = 8 * arm + 7
        for r in range(3):
            p[arm, r] = F[f7, r, 3]
            for c in range(3):
                R[arm, r, c] = F[f7, r, c]
        for i in range(7):
            col = 7 * arm + i
            d0 = F[f7, 0, 3] - o[col, 0] + D[i] * z[col, 0]
            d1 = F[f7, 1, 3] - o[col, 1] + D[i] * z[col, 1]
            d2 = F[f7, 2, 3] - o[col, 2] + D[i] * z[col, 2]
            Jv[0, col] = z[col, 1] * d2 - z[col, 2] * d1
            Jv[1, col] = z[col, 2] * d0 - z[col, 0] * d2
            Jv[2, col] = z[col, 0] * d1 - z[col, 1] * d0
            Jw[0, col] = z[col, 0]
            Jw[1, col] = z[col, 1]
            Jw[2, col] = z[col, 2]


@njit
def relative_rows(p, Jv, Jw, J):
    """The relative pose's Jacobian in world axes (as CostpCore._relative_block) into J[:6]."""
    d0 = p[0, 0] - p[1, 0]
    d1 = p[0, 1] - p[1, 1]
    d2 = p[0, 2] - p[1, 2]
    for c in range(14):
        J[0, c] = Jv[0, c]
        J[1, c] = Jv[1, c]
        J[2, c] = Jv[2, c]
        J[3, c] = Jw[0, c]
        J[4, c] = Jw[1, c]
        J[5, c] = Jw[2, c]
    for c in range(7, 14):
        w0, w1, w2 = Jw[0, c], Jw[1, c], Jw[2, c]
        J[0, c] = (-d2 * w1 + d1 * w2) - Jv[0, c]
        J[1, c] = (d2 * w0 - d0 * w2) - Jv[1, c]
        J[2, c] = (-d1 * w0 + d0 * w1) - Jv[2, c]
        J[3, c] = -w0
        J[4, c] = -w1
        J[5, c] = -w2


@njit
def absolute_outputs(q, M, D, bases, out_p, out_J):
    """Absolute (midpoint) position (3) and its Jacobian ½Jv (3x14, flattened row-major to 42)."""
    p = np.empty((2, 3))
    R = np.empty((2, 3, 3))
    Jv = np.empty((3, 14))
    Jw = np.empty((3, 14))
    fk(q, M, D, bases, p, R, Jv, Jw)
    for r in range(3):
        out_p[r] = 0.5 * (p[0, r] + p[1, r])
        for c in range(14):
            out_J[14 * r + c] = 0.5 * Jv[r, c]


# ----------------------------------------------------------------------------------------------
# reference interpolation (reference.reference_step)
# ----------------------------------------------------------------------------------------------

@njit
def _reference_step(x, b, nbuf, buf0, tx, ty, tz, T, T_p, v_max, ramp, filt):
    # offsets from b: lg 0, cg 3, dir 6, ng 9, ig 12, igf 15, igf_prev 18, last_input 21,
    # s 24, seg_len 25, v_goal 26, v_act 27, head 28, count 29, started 30; buffer at buf0
    if tx != x[b + 21] or ty != x[b + 22] or tz != x[b + 23]:
        x[b + 21] = tx
        x[b + 22] = ty
        x[b + 23] = tz
        count = int(x[b + 29])
        head = int(x[b + 28])
        if count == nbuf:
            k = (head + count - 1) % nbuf
        else:
            k = (head + count) % nbuf
            x[b + 29] = count + 1
        x[buf0 + 3 * k] = tx
        x[buf0 + 3 * k + 1] = ty
        x[buf0 + 3 * k + 2] = tz
    s = x[b + 24]
    seg_len = x[b + 25]
    v_goal = x[b + 26]
    v_act = x[b + 27]
    while s >= seg_len and x[b + 29] > 0:
        over = s - seg_len
        head = int(x[b + 28])
        cx = x[buf0 + 3 * head]
        cy = x[buf0 + 3 * head + 1]
        cz = x[buf0 + 3 * head + 2]
        x[b + 28] = (head + 1) % nbuf
        x[b + 29] -= 1
        x[b + 0] = x[b + 3]
        x[b + 1] = x[b + 4]
        x[b + 2] = x[b + 5]
        x[b + 3] = cx
        x[b + 4] = cy
        x[b + 5] = cz
        dx = cx - x[b + 0]
        dy = cy - x[b + 1]
        dz = cz - x[b + 2]
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        if length < 1e-9:
            x[b + 6] = 0.0
            x[b + 7] = 0.0
            x[b + 8] = 0.0
            s = 0.0
            seg_len = 0.0
            continue
        x[b + 6] = dx / length
        x[b + 7] = dy / length
        x[b + 8] = dz / length
        seg_len = length
        s = min(over, length)
        v_goal = min(length / T_p, v_max)
        x[b + 30] = 1.0
    if v_act < v_goal:
        v_act = min(v_act + ramp * T, v_goal)
    else:
        v_act = v_goal
    step = v_act * T
    ngx, ngy, ngz = x[b + 9], x[b + 10], x[b + 11]
    igx, igy, igz = x[b + 12], x[b + 13], x[b + 14]
    dx, dy, dz = ngx - igx, ngy - igy, ngz - igz
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist <= step + 1e-12 and s < seg_len:
        s = s + v_goal * T
        a = min(s, seg_len)
        ngx, ngy, ngz = x[b + 0] + a * x[b + 6], x[b + 1] + a * x[b + 7], x[b + 2] + a * x[b + 8]
        dx, dy, dz = ngx - igx, ngy - igy, ngz - igz
        dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist <= step:
        igx, igy, igz = ngx, ngy, ngz
    else:
        k = step / dist
        igx, igy, igz = igx + k * dx, igy + k * dy, igz + k * dz
    bb = 1.0 - filt
    x[b + 18], x[b + 19], x[b + 20] = x[b + 15], x[b + 16], x[b + 17]
    x[b + 15] = bb * x[b + 15] + filt * igx
    x[b + 16] = bb * x[b + 16] + filt * igy
    x[b + 17] = bb * x[b + 17] + filt * igz
    x[b + 9], x[b + 10], x[b + 11] = ngx, ngy, ngz
    x[b + 12], x[b + 13], x[b + 14] = igx, igy, igz
    x[b + 24] = s
    x[b + 25] = seg_len
    x[b + 26] = v_goal
    x[b + 27] = v_act


# ----------------------------------------------------------------------------------------------
# activation (tasks.update_activation)
# ----------------------------------------------------------------------------------------------

@njit
def _satisfied(e, e_dot, lo, hi, deadband):
    if lo < e < hi:
        return True
    if e >= hi and e_dot <= deadband:
        return True
    if e <= lo and e_dot >= -deadband:
        return True
    return False


@njit
def _update_activation(active, e, e_dot, lo, hi, lo_on, hi_on, lo_off, hi_off, deadband, dwell_done):
    if not active:
        return not _satisfied(e, e_dot, lo_on, hi_on, deadband)
    if lo_off < e < hi_off:
        return False
    if dwell_done and ((e >= hi and e_dot < -deadband) or (e <= lo and e_dot > deadband)):
        return False
    return True


# ----------------------------------------------------------------------------------------------
# one mode's joint velocity (CostpCore._recursive_velocity)
# ----------------------------------------------------------------------------------------------

@njit
def _minus_rank_one(P, a, n2):
    """P − a aᵀ / n2: the projector once the row a = P J (aᵀa = n2) is stacked."""
    inv_n2 = 1.0 / n2
    Pn = P.copy()
    for i in range(14):
        for j in range(14):
            Pn[i, j] -= a[i] * (a[j] * inv_n2)
    return Pn


@njit
def _row_task(qd, P, J, target, damping):
    """One-row task in the nullspace P of the tasks above: q̇ += a (target − J q̇)/(aᵀa + λ), a = P J
    (P symmetric); returns (a, aᵀa) for the projector of the tasks below."""
    a = _mtv(P, J)
    n2 = 0.0
    jq = 0.0
    for j in range(14):
        n2 += a[j] * a[j]
        jq += J[j] * qd[j]
    _axpy(qd, (target - jq) / (n2 + damping), a)
    return a, n2


@njit
def _row_task_q(qd, P, Q, J, target, damping):
    """`_row_task` below a damped absolute projector: in z coordinates (J Q for J, q̇ += Q Δz)."""
    a = _mtv(P, _mv(Q, J))
    n2 = 0.0
    jq = 0.0
    for j in range(14):
        n2 += a[j] * a[j]
        jq += J[j] * qd[j]
    _add(qd, _mv(Q, a * ((target - jq) / (n2 + damping))))
    return a, n2


@njit
def _lift(qd, Q, use_q, dz):
    """q̇ += Q Δz (below a damped absolute projector) or q̇ += Δz."""
    if use_q:
        _add(qd, _mv(Q, dz))
    else:
        _add(qd, dz)


@njit
def _mode_velocity(order, n, blocked, u_rel, P_rel, J_pa, v_abs, rows_abs, abs_rows_is_J, J_f, fdot,
                   nJ_f, rows_tilt, rows_line, edot_line, u_jl, nvec, fp, J_yaw, yaw_dot):
    qd = u_rel.copy()
    P = P_rel
    Q = P_rel  # the z coordinates below a damped absolute projector (CostpCore._recursive_velocity)
    use_q = False
    abs_done = False
    yaw = fp[F_GYAW] > 0.0
    yaw_done = False
    for k in range(1, n):
        t = order[k]
        last = k == n - 1 and not yaw  # the yaw task, when on, comes after every task
        if t == ABS:
            abs_done = True
            J = J_pa
            A = _mm(J, P)
            G = _mmt(A, A)
            Gl = G.copy()
            for i in range(3):
                Gl[i, i] += fp[F_LABS]
            Gd = _inv(Gl)
            r = _mv(J, qd)
            for i in range(3):
                r[i] = v_abs[i] - r[i]
            d = _mtv(A, _mv(Gd, r))
            Ad = _mv(A, d)
            nh = math.sqrt(Ad[0] * Ad[0] + Ad[1] * Ad[1] + Ad[2] * Ad[2])
            if nh > 1e-12:
                nw = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
                sc = min(nw / nh, fp[F_MAXRESC])
                for i in range(14):
                    d[i] *= sc
            if math.isfinite(d[0]):
                _add(qd, d)
            if not last:
                if abs_rows_is_J and fp[F_PABS] > 0.0:
                    # weak directions removed in part: Q = P − Aᵀ C A (tasks.damped_projector_root_weights)
                    eps2 = fp[F_PABS]
                    w, V = _sym_eig(G)
                    C = np.zeros((3, 3))
                    for k2 in range(3):
                        ck = 1.0 / max(w[k2], eps2)
                        for i in range(3):
                            for j in range(3):
                                C[i, j] += V[i, k2] * ck * V[j, k2]
                    Q = _msub(P, _mtm(A, _mm(C, A)))
                    P = np.eye(14)
                    use_q = True
                elif abs_rows_is_J:
                    Gi = _inv(G)
                    trG = G[0, 0] + G[1, 1] + G[2, 2]
                    trGi = Gi[0, 0] + Gi[1, 1] + Gi[2, 2]
                    if math.isfinite(Gi[0, 0]) and trG * trGi < 1e8:  # CostpCore: condition
                        P = _msub(P, _mtm(A, _mm(Gi, A)))
                    else:
                        P = _project_out_rows(P, J, 1e-9)
                else:
                    P = _project_out_rows(P, rows_abs, 1e-9)
        elif t == TILT and abs_done and fp[F_TLINE] > 0.0:
            # below the absolute task: the tray's line held as a 2-row task (CostpCore)
            Jz = _mm(rows_line, Q) if use_q else rows_line
            A = _mm(Jz, P)
            r = _mv(rows_line, qd)
            for i in range(2):
                r[i] = edot_line[i] - r[i]
            G = _mmt(A, A)
            for i in range(2):
                G[i, i] += fp[F_LTILT]
            _lift(qd, Q, use_q, _mtv(A, _mv(_inv(G), r)))
            if not last:
                P = _project_out_rows(P, Jz, 1e-9)
        elif t == TILT:
            if use_q:
                a, n2 = _row_task_q(qd, P, Q, J_f, fdot, fp[F_LTILT])
            else:
                a, n2 = _row_task(qd, P, J_f, fdot, fp[F_LTILT])
            if not last:
                if n2 > 1e-9 * nJ_f and rows_tilt.shape[0] == 1:
                    P = _minus_rank_one(P, a, n2)
                else:
                    P = _project_out_rows(P, _mm(rows_tilt, Q) if use_q else rows_tilt, 1e-9)
        elif t == JL:
            if yaw and abs_done and fp[F_YAWUP] > 0.0:
                # the tray yaw before the centring (CostpCore._recursive_velocity)
                if use_q:
                    a, n2 = _row_task_q(qd, P, Q, J_yaw, yaw_dot, fp[F_LYAW])
                else:
                    a, n2 = _row_task(qd, P, J_yaw, yaw_dot, fp[F_LYAW])
                if n2 > 1e-12:
                    P = _minus_rank_one(P, a, n2)
                yaw_done = True
            if abs_done and use_q:
                _add(qd, _mv(Q, _mv(P, _mv(Q, u_jl))))
            elif abs_done:
                _add(qd, _mv(P, u_jl))
            elif fp[F_JLHOLD] > 0.0:  # 1 = full centring (no hold), else the holding fraction
                _axpy(qd, fp[F_JLHOLD], _mv(P, u_jl))
            nb = 0
            for j in range(14):
                if blocked[j]:
                    nb += 1
            if nb > 0:
                Sb = np.zeros((nb, 14))
                A = np.empty((nb, 14))
                r = np.zeros(nb)
                k2 = 0
                nonzero = False
                for j in range(14):
                    if blocked[j]:
                        if use_q:  # rows Sb Q (Q symmetric) and A = Sb Q P
                            Sb[k2, :] = Q[j, :]
                            A[k2, :] = _mtv(P, Q[j, :])
                        else:
                            Sb[k2, j] = 1.0
                            A[k2, :] = P[j, :]
                        qb = qd[j]
                        nj = nvec[j]
                        sg = 1.0 if nj > 0 else (-1.0 if nj < 0 else 0.0)
                        if qb * sg > 0.0:
                            r[k2] = -qb
                            nonzero = True
                        k2 += 1
                if nonzero:
                    G = _mmt(A, A)
                    for i in range(nb):
                        G[i, i] += fp[F_LJL]
                    _lift(qd, Q, use_q, _mtv(A, _mv(_inv(G), r)))
                if not last:
                    P = _project_out_rows(P, Sb, 1e-9)
    if yaw and not yaw_done:  # tray yaw, lowest priority (CostpCore._recursive_velocity)
        if use_q:
            _row_task_q(qd, P, Q, J_yaw, yaw_dot, fp[F_LYAW])
        else:
            _row_task(qd, P, J_yaw, yaw_dot, fp[F_LYAW])
    return qd


# ----------------------------------------------------------------------------------------------
# the step
# ----------------------------------------------------------------------------------------------

@njit
def costp_step(x, tx, ty, tz, d_min, fp, ip, off, M, D, bases, lims, snap):
    """Advance the state x by one control period (CostpCore.step, recursive resolution).

    One long function on purpose: it follows the numpy step section by section (tasks, activation,
    resolution, caps, integration) so the two can be read side by side, and calls between numba
    functions with many array arguments would cost the 1 kHz step time."""
    T = fp[F_T]
    iT = fp[F_INVT]
    b = off[O_REF]
    nbuf = off[O_BUFSIZE]
    buf0 = b + 31
    _reference_step(x, b, nbuf, buf0, tx, ty, tz, T, fp[F_TP], fp[F_VMAX], fp[F_RAMP], fp[F_FILT])
    for i in range(buf0):
        snap[i] = x[i]
    oq = off[O_Q]
    q = x[oq:oq + 14].copy()
    qd_prev = x[off[O_QD]:off[O_QD] + 14].copy()
    p = np.empty((2, 3))
    R = np.empty((2, 3, 3))
    Jv = np.empty((3, 14))
    Jw = np.empty((3, 14))
    fk(q, M, D, bases, p, R, Jv, Jw)
    # --- relative pose block (world axes) ---
    J = np.empty((6, 14))
    relative_rows(p, Jv, Jw, J)
    d0 = p[0, 0] - p[1, 0]
    d1 = p[0, 1] - p[1, 1]
    d2 = p[0, 2] - p[1, 2]
    e = np.empty(6)
    opr = off[O_PREL0]
    orr = off[O_RREL0]
    for r in range(3):
        e[r] = (R[1, r, 0] * x[opr] + R[1, r, 1] * x[opr + 1] + R[1, r, 2] * x[opr + 2]) - (p[0, r] - p[1, r])
    R1Rr = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            R1Rr[r, c] = R[1, r, 0] * x[orr + c] + R[1, r, 1] * x[orr + 3 + c] + R[1, r, 2] * x[orr + 6 + c]
    E = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            E[r, c] = R1Rr[r, 0] * R[0, c, 0] + R1Rr[r, 1] * R[0, c, 1] + R1Rr[r, 2] * R[0, c, 2]
    e[3] = 0.5 * (E[2, 1] - E[1, 2])
    e[4] = 0.5 * (E[0, 2] - E[2, 0])
    e[5] = 0.5 * (E[1, 0] - E[0, 1])
    G = _mmt(J, J)
    Gi = _inv(G)
    Gl = G.copy()
    for i in range(6):
        Gl[i, i] += fp[F_LREL]
    Gd = _inv(Gl)
    trG = 0.0
    trGi = 0.0
    for i in range(6):
        trG += G[i, i]
        trGi += Gi[i, i]
    ke = np.empty(6)
    for i in range(6):
        ke[i] = fp[F_KREL] * e[i]
    if not (math.isfinite(Gi[0, 0]) and math.isfinite(Gd[0, 0])) or trG * trGi > 1e12:
        w, V = _sym_eig(G)
        wmax = max(w[5], 1e-300)
        u_rel = np.zeros(14)
        P_rel = np.eye(14)
        for k in range(6):
            if w[k] > 1e-9 * wmax:
                a = _mtv(J, V[:, k].copy())
                vk = 0.0
                for i in range(6):
                    vk += V[i, k] * ke[i]
                _axpy(u_rel, vk / (w[k] + fp[F_LREL]), a)
                for i in range(14):
                    ai = a[i] / w[k]
                    for j in range(14):
                        P_rel[i, j] -= ai * a[j]
    else:
        u_rel = _mtv(J, _mv(Gd, ke))
        P_rel = _msub(np.eye(14), _mtm(J, _mm(Gi, J)))
    # --- absolute funnel + feed-forward ---
    J_pa = np.empty((3, 14))
    for r in range(3):
        for c in range(14):
            J_pa[r, c] = 0.5 * Jv[r, c]
    pax = 0.5 * (p[0, 0] + p[1, 0])
    pay = 0.5 * (p[0, 1] + p[1, 1])
    paz = 0.5 * (p[0, 2] + p[1, 2])
    gx, gy, gz = x[b + 15], x[b + 16], x[b + 17]
    gpx, gpy, gpz = x[b + 18], x[b + 19], x[b + 20]
    ex, ey, ez = gpx - pax, gpy - pay, gpz - paz
    vfx, vfy, vfz = (gx - gpx) * iT, (gy - gpy) * iT, (gz - gpz) * iT
    d_cf = math.sqrt(ex * ex + ey * ey + ez * ez)
    if not d_min < fp[F_DFAR]:
        rho = fp[F_RMAX]
    elif d_min <= fp[F_DNEAR]:
        rho = fp[F_RMIN]
    else:
        rho = fp[F_RMIN] + (fp[F_RMAX] - fp[F_RMIN]) * (d_min - fp[F_DNEAR]) / (fp[F_DFAR] - fp[F_DNEAR])
    r2 = d_cf / rho
    g = fp[F_INNER] + (1.0 - fp[F_INNER]) * min(1.0, r2 * r2)
    gain = fp[F_GABS] * g * iT
    if gain * d_cf > fp[F_MAXCORR]:
        gain = fp[F_MAXCORR] / d_cf
    if fp[F_AMAXT] > 0.0 and gain * d_cf * gain > fp[F_AMAXT]:  # brakeable correction speed
        gain = math.sqrt(fp[F_AMAXT] / d_cf)
    v_abs = np.empty(3)
    v_abs[0] = vfx + gain * ex
    v_abs[1] = vfy + gain * ey
    v_abs[2] = vfz + gain * ez
    ova = off[O_VABS]
    if fp[F_AMAXT] > 0.0:  # tray acceleration limit (CostpCore._lower_task_quantities)
        d0 = v_abs[0] - x[ova]
        d1 = v_abs[1] - x[ova + 1]
        d2 = v_abs[2] - x[ova + 2]
        n_dv = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        dv_max = fp[F_AMAXT] * T
        if n_dv > dv_max:
            f = dv_max / n_dv
            v_abs[0] = x[ova] + d0 * f
            v_abs[1] = x[ova + 1] + d1 * f
            v_abs[2] = x[ova + 2] + d2 * f
    x[ova] = v_abs[0]
    x[ova + 1] = v_abs[1]
    x[ova + 2] = v_abs[2]
    abs_rows_is_J = ip[I_FROWS] == 3 or d_cf < 1e-9
    if abs_rows_is_J:
        rows_abs = J_pa
    else:
        rows_abs = np.empty((1, 14))
        for c in range(14):
            rows_abs[0, c] = (2.0 * ex) * J_pa[0, c] + (2.0 * ey) * J_pa[1, c] + (2.0 * ez) * J_pa[2, c]
    # --- tilt ---
    oh = off[O_H0]
    R_a = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            R_a[r, c] = R[1, r, 0] * x[oh + c] + R[1, r, 1] * x[oh + 3 + c] + R[1, r, 2] * x[oh + 6 + c]
    ol = off[O_L0]
    lx, ly, lz = R_a[2, 0], R_a[2, 1], R_a[2, 2]
    l0x, l0y, l0z = x[ol], x[ol + 1], x[ol + 2]
    dx, dy, dz = lx - l0x, ly - l0y, lz - l0z
    f = dx * dx + dy * dy + dz * dz
    w0 = R_a[0, 0] * dx + R_a[0, 1] * dy + R_a[0, 2] * dz
    w1 = R_a[1, 0] * dx + R_a[1, 1] * dy + R_a[1, 2] * dz
    J_f = np.empty(14)
    nJ = 0.0
    for c in range(14):
        J_f[c] = w1 * Jw[0, c] - w0 * Jw[1, c]
        nJ += J_f[c] * J_f[c]
    cc = lx * l0x + ly * l0y + lz * l0z
    c1, c2, c3 = ly * l0z - lz * l0y, lz * l0x - lx * l0z, lx * l0y - ly * l0x
    phi = math.atan2(math.sqrt(c1 * c1 + c2 * c2 + c3 * c3), cc)
    fdot = -fp[F_GTILT] * iT * f
    # the line task: J_l = R_aᵀ [e_z]× (½ Jw), rows Bᵀ J_l, error Bᵀ l, desired rate −(g/T) Bᵀ l
    SJ = np.zeros((3, 14))
    for c in range(14):
        SJ[0, c] = -0.5 * Jw[1, c]
        SJ[1, c] = 0.5 * Jw[0, c]
    J_l = _mtm(R_a, SJ)
    b1x, b1y, b1z, b2x, b2y, b2z = _line_basis(l0x, l0y, l0z)
    rows_line = np.empty((2, 14))
    for c in range(14):
        rows_line[0, c] = b1x * J_l[0, c] + b1y * J_l[1, c] + b1z * J_l[2, c]
        rows_line[1, c] = b2x * J_l[0, c] + b2y * J_l[1, c] + b2z * J_l[2, c]
    edot_line = np.empty(2)
    edot_line[0] = -fp[F_GTILT] * iT * (b1x * lx + b1y * ly + b1z * lz)
    edot_line[1] = -fp[F_GTILT] * iT * (b2x * lx + b2y * ly + b2z * lz)
    if nJ < 1e-16:
        rows_tilt = rows_line
    else:
        rows_tilt = np.empty((1, 14))
        for c in range(14):
            rows_tilt[0, c] = J_f[c]
    # --- joint limits ---
    nvec = np.empty(14)
    J_s = np.empty(14)
    expo = ip[I_JLEXP]
    if ip[I_JLNORM] == 0 and expo == 1:
        s = 0.0
        for j in range(14):
            dqj = q[j] - lims[2, j]
            J_s[j] = dqj
            nvec[j] = dqj / lims[3, j]
            s += dqj * dqj
        s = 0.5 * s
    else:
        scale = fp[F_JLSCALE]
        acc = 0.0
        for j in range(14):
            nj = (q[j] - lims[2, j]) / lims[3, j]
            nvec[j] = nj
            n2p1 = nj ** (2 * expo - 1) if expo > 1 else nj
            acc += n2p1 * nj
            J_s[j] = scale * n2p1 / lims[3, j]
        s = scale / (2 * expo) * acc
    nJs = 0.0
    for j in range(14):
        nJs += J_s[j] * J_s[j]
    kjl = (-0.5 * fp[F_GJL] * s) / (nJs + fp[F_LJL])
    u_jl = np.empty(14)
    m = -math.inf
    for j in range(14):
        u_jl[j] = J_s[j] * kjl
        m = max(m, abs(u_jl[j]))
    if m > fp[F_JLMAX]:
        sc = fp[F_JLMAX] / m
        for j in range(14):
            u_jl[j] *= sc
    # --- tray yaw of d = p_1 - p_2 (CostpCore._lower_task_quantities) ---
    J_yaw = np.zeros(14)
    yaw_dot = 0.0
    if fp[F_GYAW] > 0.0:
        dxh = p[0, 0] - p[1, 0]
        dyh = p[0, 1] - p[1, 1]
        ih2 = 1.0 / max(dxh * dxh + dyh * dyh, 1e-12)
        for c in range(7):
            J_yaw[c] = (dxh * Jv[1, c] - dyh * Jv[0, c]) * ih2
        for c in range(7, 14):
            J_yaw[c] = -(dxh * Jv[1, c] - dyh * Jv[0, c]) * ih2
        e_yaw = x[off[O_YAW0]] - math.atan2(dyh, dxh)
        e_yaw -= 2.0 * math.pi * round(e_yaw / (2.0 * math.pi))  # wrap to [-π, π]
        yaw_dot = max(-fp[F_YAWMAX], min(fp[F_YAWMAX], fp[F_GYAW] * e_yaw))
    # --- activation flags ---
    oa = off[O_ACT]
    osn = off[O_SINCE]
    for i in range(5):
        x[osn + i] += T
    dwell = fp[F_DWELL]
    db = fp[F_DB]
    inf = math.inf
    x[oa + REL] = 1.0
    old = x[oa:oa + 5].copy()
    dphi = (phi - x[off[O_TPREV]]) / T
    x[oa + TILT] = 1.0 if _update_activation(x[oa + TILT] != 0.0, phi, dphi, -inf, fp[F_TBOUND], -inf,
                                             fp[F_TON], -inf, fp[F_TOFF], db,
                                             x[osn + TILT] >= dwell) else 0.0
    dd = (d_cf - x[off[O_DPREV]]) / T
    x[oa + ABS] = 1.0 if _update_activation(x[oa + ABS] != 0.0, d_cf, dd, -inf, rho, -inf, rho, -inf,
                                            (1.0 - fp[F_FHYST]) * rho, db, x[osn + ABS] >= dwell) else 0.0
    osj = off[O_SINCEJ]
    obk = off[O_BLK]
    anmax = 0.0
    for j in range(14):
        x[osj + j] += T
        anmax = max(anmax, abs(nvec[j]))
    blocked = np.zeros(14, dtype=np.bool_)
    if not (anmax < fp[F_JLON] and not x[oa + JL] != 0.0):
        anyb = False
        for j in range(14):
            bo = x[obk + j] > 0.5
            an = abs(nvec[j])
            nj = nvec[j]
            sg = 1.0 if nj > 0 else (-1.0 if nj < 0 else 0.0)
            outward = sg * qd_prev[j]
            on = an >= fp[F_JLON] and outward > db
            release = an < fp[F_JLOFF] or (an >= 1.0 and outward < -db and x[osj + j] >= dwell)
            bj = (bo and not release) or (not bo and on)
            blocked[j] = bj
            if bj != bo:
                x[osj + j] = 0.0
            anyb = anyb or bj
        x[oa + JL] = 1.0 if anyb else 0.0
    for i in range(5):
        if x[oa + i] != old[i]:
            x[osn + i] = 0.0
    x[off[O_TPREV]] = phi
    x[off[O_DPREV]] = d_cf
    oe = off[O_ERR]
    x[oe + REL] = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    x[oe + ABS] = d_cf
    x[oe + TILT] = math.degrees(phi)
    x[oe + JL] = anmax
    x[oe + SV] = 0.0
    x[off[O_RELROT]] = math.degrees(math.sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5]))
    x[off[O_RAD]] = rho
    # --- desired mode ---
    order_new = np.full(5, -1, dtype=np.int64)
    order_new[0] = REL
    nn = 1
    if ip[I_SWITCH] == 0:
        for k in range(ip[I_NFIXED]):
            order_new[nn] = ip[I_FIXED + k]
            nn += 1
        n_new = nn
    else:
        for k in range(ip[I_NPRIO]):
            t = ip[I_PRIO + k]
            if x[oa + t] > 0.5:
                order_new[nn] = t
                nn += 1
        n_new = nn
        for k in range(ip[I_NINACT]):
            t = ip[I_INACT + k]
            if x[oa + t] <= 0.5:
                order_new[nn] = t
                nn += 1
    oo = off[O_ORD]
    oop = off[O_ORDP]
    obp = off[O_BLKP]
    same_cur = True
    for k in range(5):
        cur = int(x[oo + k]) if x[oo + k] >= 0 else -1
        if cur != order_new[k]:
            same_cur = False
    if same_cur:
        for j in range(14):
            if blocked[j] != (x[obk + j] > 0.5):
                same_cur = False
    lam = x[off[O_LAM]]
    if same_cur:
        x[off[O_NACT]] = n_new
    else:
        same_prev = True
        for k in range(5):
            pv = int(x[oop + k]) if x[oop + k] >= 0 else -1
            if pv != order_new[k]:
                same_prev = False
        if same_prev:
            for j in range(14):
                if blocked[j] != (x[obp + j] > 0.5):
                    same_prev = False
        if lam >= 1.0 or same_prev:
            for k in range(5):
                x[oop + k] = x[oo + k]
            x[off[O_NACTP]] = x[off[O_NACT]]
            for j in range(14):
                x[obp + j] = x[obk + j]
            for k in range(5):
                x[oo + k] = order_new[k]
            x[off[O_NACT]] = n_new
            for j in range(14):
                x[obk + j] = 1.0 if blocked[j] else 0.0
            lam = 0.0 if lam >= 1.0 else 1.0 - lam
            x[off[O_SW]] += 1
    lam = min(1.0, lam + fp[F_BLEND])
    x[off[O_LAM]] = lam
    order = np.empty(5, dtype=np.int64)
    n = 0
    for k in range(5):
        if x[oo + k] >= 0:
            order[n] = int(x[oo + k])
            n += 1
    bcur = np.empty(14, dtype=np.bool_)
    for j in range(14):
        bcur[j] = x[obk + j] > 0.5
    qd = _mode_velocity(order, n, bcur, u_rel, P_rel, J_pa, v_abs, rows_abs, abs_rows_is_J, J_f, fdot,
                        nJ, rows_tilt, rows_line, edot_line, u_jl, nvec, fp, J_yaw, yaw_dot)
    if lam < 1.0:
        n = 0
        for k in range(5):
            if x[oop + k] >= 0:
                order[n] = int(x[oop + k])
                n += 1
        for j in range(14):
            bcur[j] = x[obp + j] > 0.5
        qd_p = _mode_velocity(order, n, bcur, u_rel, P_rel, J_pa, v_abs, rows_abs, abs_rows_is_J, J_f,
                              fdot, nJ, rows_tilt, rows_line, edot_line, u_jl, nvec, fp, J_yaw, yaw_dot)
        for j in range(14):
            qd[j] = lam * qd[j] + (1.0 - lam) * qd_p[j]
    vmax = -math.inf
    for j in range(14):
        vmax = max(vmax, abs(qd[j]))
    k_cap = 1.0
    if vmax > fp[F_QDMAX]:
        k_cap = fp[F_QDMAX] / vmax
        for j in range(14):
            qd[j] = qd[j] * k_cap
    if fp[F_ACAP] > 0.0:  # tray acceleration cap (CostpCore._step_numpy)
        at0 = 0.0
        at1 = 0.0
        at2 = 0.0
        for j in range(14):
            dj = qd[j] - qd_prev[j]
            at0 += Jv[0, j] * dj
            at1 += Jv[1, j] * dj
            at2 += Jv[2, j] * dj
        a_t = 0.5 * math.sqrt(at0 * at0 + at1 * at1 + at2 * at2) * iT
        if a_t > fp[F_ACAP]:
            sc = fp[F_ACAP] / a_t
            bq = np.empty(14)
            for i in range(14):
                acc = k_cap * u_rel[i]
                for j in range(14):
                    acc += P_rel[i, j] * qd_prev[j]
                bq[i] = acc
            for j in range(14):
                qd[j] = bq[j] + sc * (qd[j] - bq[j])
    q_new = np.empty(14)
    for j in range(14):
        q_new[j] = q[j] + qd[j] * T
    if ip[I_CLAMP] != 0:
        out = False
        for j in range(14):
            if q_new[j] > lims[1, j] or q_new[j] < lims[0, j]:
                out = True
        if out:
            for j in range(14):
                q_new[j] = min(max(q_new[j], lims[0, j]), lims[1, j])
            x[off[O_CL]] += 1
            for j in range(14):
                qd[j] = (q_new[j] - q[j]) / T
    oqd = off[O_QD]
    r = 0.0
    for j in range(14):
        x[oq + j] = q_new[j]
        x[oqd + j] = qd[j]
        r = max(r, abs(qd[j] - qd_prev[j]) / lims[4, j])
    if r > x[off[O_QDDPK]]:  # the commanded joint acceleration against the Panda's (CostpCore)
        x[off[O_QDDPK]] = r
    if r > 1.0 + 1e-6:
        x[off[O_QDDOV]] += 1.0
    # outputs of the new state: absolute position and Jacobian of the commanded joints
    opa = off[O_PABS]
    oja = off[O_JABS]
    absolute_outputs(q_new, M, D, bases, x[opa:opa + 3], x[oja:oja + 42])


# ----------------------------------------------------------------------------------------------
# packing (Python side, once per controller)
# ----------------------------------------------------------------------------------------------

def kernel_supports(cfg) -> str:
    """'' when the compiled step covers the configuration, else the reason it does not."""
    if cfg.resolution != "recursive":
        return "resolution 'paper' is computed by the numpy step only"
    if cfg.singular_value_task:
        return "the singular_value task is computed by the numpy step only"
    return ""


def pack_params(core):
    """(fp, ip, off, M, D, bases, lims) of a CostpCore for :func:`costp_step`."""

    cfg, S = core.cfg, core.layout
    fp = np.zeros(N_FP)
    fp[F_T] = core.T
    fp[F_INVT] = core._invT
    fp[F_TP] = cfg.planner_period
    fp[F_VMAX] = core.v_max
    fp[F_RAMP] = cfg.speed_ramp
    fp[F_FILT] = cfg.goal_filter
    fp[F_KREL] = core._k_rel
    fp[F_LREL] = cfg.relative_damping
    fp[F_LABS] = cfg.absolute_damping
    fp[F_PABS] = cfg.absolute_projector_damping  # 0: the exact projector
    fp[F_LTILT] = cfg.tilt_damping
    fp[F_LJL] = cfg.joint_limit_damping
    fp[F_RMIN] = cfg.funnel_radius_min
    fp[F_RMAX] = cfg.funnel_radius_max
    fp[F_DNEAR] = cfg.funnel_dmin_near
    fp[F_DFAR] = cfg.funnel_dmin_far
    fp[F_INNER] = cfg.funnel_inner_gain
    fp[F_GABS] = cfg.absolute_gain
    fp[F_MAXCORR] = cfg.max_correction_speed
    fp[F_MAXRESC] = cfg.max_rescale
    fp[F_GTILT] = cfg.tilt_gain
    fp[F_GJL] = cfg.joint_limit_gain
    fp[F_JLMAX] = cfg.joint_limit_max_speed
    fp[F_DWELL] = cfg.min_dwell_time
    fp[F_DB] = cfg.rate_deadband
    fp[F_TBOUND] = core.tilt_bound
    fp[F_TON] = core.tilt_on
    fp[F_TOFF] = core.tilt_off
    fp[F_FHYST] = cfg.funnel_hysteresis
    fp[F_JLON] = core.jl_on
    fp[F_JLOFF] = core.jl_off
    fp[F_BLEND] = core.blend_step
    fp[F_QDMAX] = cfg.max_joint_speed
    fp[F_JLSCALE] = float(np.mean(core.half_range)) ** 2
    fp[F_AMAXT] = cfg.max_tray_acceleration  # 0: off
    fp[F_ACAP] = cfg.tray_acceleration_cap  # 0: off
    fp[F_GYAW] = cfg.yaw_gain  # 0: off
    fp[F_YAWMAX] = cfg.yaw_max_rate
    fp[F_LYAW] = cfg.yaw_damping
    fp[F_TLINE] = 1.0 if cfg.tilt_line_below_absolute else 0.0
    fp[F_YAWUP] = 1.0 if cfg.yaw_above_centring else 0.0
    fp[F_JLHOLD] = cfg.joint_limit_hold_centring if (cfg.joint_limit_hold and cfg.switching) else 1.0
    ip = np.full(N_IP, -1, dtype=np.int64)
    ip[I_FROWS] = cfg.funnel_rows
    ip[I_SWITCH] = 1 if cfg.switching else 0
    ip[I_CLAMP] = 1 if cfg.clamp_joints else 0
    ip[I_JLEXP] = cfg.joint_limit_exponent
    ip[I_JLNORM] = 1 if cfg.joint_limit_normalized else 0
    for base, cnt, lst in ((I_PRIO, I_NPRIO, core.priority), (I_INACT, I_NINACT, core.inactive),
                           (I_FIXED, I_NFIXED, core.fixed)):
        ip[cnt] = len(lst)
        ip[base:base + len(lst)] = lst
    off = np.zeros(N_OFF, dtype=np.int64)
    for k, sl in ((O_Q, S.q), (O_QD, S.qd), (O_PREL0, S.p_rel0), (O_RREL0, S.R_rel0), (O_H0, S.H0),
                  (O_L0, S.l0), (O_ACT, S.active), (O_BLK, S.blocked), (O_BLKP, S.blocked_prev),
                  (O_ORD, S.order), (O_ORDP, S.order_prev), (O_ERR, S.errors), (O_SINCE, S.since),
                  (O_SINCEJ, S.since_joint), (O_PABS, S.p_abs), (O_JABS, S.J_abs)):
        off[k] = sl.start
    for k, i in ((O_NACT, S.n_active), (O_NACTP, S.n_active_prev), (O_LAM, S.lam), (O_TPREV, S.tilt_prev),
                 (O_DPREV, S.dcf_prev), (O_RELROT, S.rel_rot_err), (O_RAD, S.radius), (O_SW, S.switches),
                 (O_CL, S.clamped)):
        off[k] = i
    off[O_REF] = S.ref.lg.start
    off[O_BUFSIZE] = S.ref.buffer_size
    off[O_VABS] = S.v_abs_prev.start
    off[O_YAW0] = S.yaw0
    off[O_QDDPK] = S.qdd_peak
    off[O_QDDOV] = S.qdd_over
    assert S.ref.buffer.start == S.ref.lg.start + 31 and S.ref.started == S.ref.lg.start + 30
    kin = core.kin
    M, D, bases = chain_params(kin)
    lims = np.stack([core.q_min, core.q_max, core.q_mid, core.half_range, core.dqd_panda]).astype(float)
    return fp, ip, off, M, D, bases, np.ascontiguousarray(lims)


def chain_params(kin):
    """(M (7,4,4) = Rx(alpha) Tx(a) per link, D (7) the d offsets, bases (2,4,4)) of a
    DualArmKinematics, for the compiled kinematics (`fk`, `_frames`)."""
    from pmaf_drake.robot import DH_A, DH_ALPHA, DH_D

    M = np.stack([np.array([[1.0, 0.0, 0.0, a], [0.0, math.cos(al), -math.sin(al), 0.0],
                            [0.0, math.sin(al), math.cos(al), 0.0], [0.0, 0.0, 0.0, 1.0]])
                  for al, a in zip(DH_ALPHA, DH_A)])
    bases = np.stack([kin._T[0, :4, :4], kin._T[0, 4:, 4:]]).copy()
    return M, np.array(DH_D, float), bases
