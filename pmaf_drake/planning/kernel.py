"""Compiled (numba) rollout kernel: the same step as :func:`agents.field_step`, as scalar loops.

Used by :func:`agents.rollout` when the planner's backend is 'auto' or 'numba' (the rule:
:func:`pmaf_drake.backend.choose`). The numpy step of ``agents.py`` covers the same configurations;
it is this kernel's test oracle (``tests/test_planning_agents.py``, ``tests/test_planning_body.py``)
and runs only when asked for (backend 'numpy'). Agents are independent given the predicted obstacle
motion, so each agent is rolled out on its own and stops at its own end condition.

The scalar parameters are packed by :func:`pack_params` into a float array (``F_*`` indices), an
integer array (``I_*``) and a (4, 3) array of vectors (``V_*``). The rollout loop stays one long
function: splitting it into calls per obstacle would cost the compiled loop its speed.
"""
from __future__ import annotations

import math
import types

import numpy as np

from pmaf_drake.backend import njit, njit_parallel, prange

# heuristic ids (keep in sync with heuristics.py)
_GV, _PL, _OD, _PLO, _VEL, _RAND = 0, 1, 2, 3, 4, 5

# float parameters (fpar[...])
(F_KATTR, F_KDAMP, F_KREPEL, F_RD, F_AMAX, F_MASS, F_DT, F_APPROACH, F_VMINF, F_XI, F_MLAM, F_GOALDIST,
 F_GATETIME) = range(13)
N_FP = 13
# integer parameters and flags (ipar[...])
I_STARTGATE, I_LAWCODE, I_CLOSCODE, I_GSCODE, I_GATEMOVING, I_MAXSTEPS = range(6)
N_IP = 6
# vectors (vec[...])
V_GOAL, V_PSTART, V_EXTRA, V_MW = range(4)
N_VEC = 4


def pack_params(fp, goal, p_start, extra, m_lam, m_w, max_steps, goal_dist):
    """(fpar, ipar, vec) of :func:`rollout_kernel` from the field's constants ``fp``
    (:class:`agents.FieldParams`) and one rollout's goal, start, extra force, manipulability push
    (λ, w) and end condition."""
    fpar = np.empty(N_FP)
    fpar[F_KATTR] = fp.k_attr
    fpar[F_KDAMP] = fp.k_damp
    fpar[F_KREPEL] = fp.k_repel
    fpar[F_RD] = fp.r_d
    fpar[F_AMAX] = fp.a_max
    fpar[F_MASS] = fp.mass
    fpar[F_DT] = fp.dt
    fpar[F_APPROACH] = fp.approach_dist
    fpar[F_VMINF] = fp.v_min_factor
    fpar[F_XI] = fp.goal_vicinity
    fpar[F_MLAM] = m_lam
    fpar[F_GOALDIST] = goal_dist
    fpar[F_GATETIME] = fp.gate_time
    ipar = np.empty(N_IP, dtype=np.int64)
    ipar[I_STARTGATE] = bool(fp.start_gate)
    ipar[I_LAWCODE] = fp.force_law == "code"
    ipar[I_CLOSCODE] = fp.closeness == "code"
    ipar[I_GSCODE] = fp.goal_switch == "code"
    ipar[I_GATEMOVING] = bool(fp.gate_moving)
    ipar[I_MAXSTEPS] = int(max_steps)
    vec = np.empty((N_VEC, 3))
    vec[V_GOAL] = goal
    vec[V_PSTART] = p_start
    vec[V_EXTRA] = extra
    vec[V_MW] = m_w
    return fpar, ipar, vec


@njit
def _perp(nx, ny, nz):
    ax, ay, az = abs(nx), abs(ny), abs(nz)
    if ax <= ay and ax <= az:
        ex, ey, ez = 1.0, 0.0, 0.0
    elif ay <= az:
        ex, ey, ez = 0.0, 1.0, 0.0
    else:
        ex, ey, ez = 0.0, 0.0, 1.0
    cx, cy, cz = ny * ez - nz * ey, nz * ex - nx * ez, nx * ey - ny * ex
    m = math.sqrt(cx * cx + cy * cy + cz * cz)
    if m < 1e-10:
        return 0.0, 0.0, 0.0
    return cx / m, cy / m, cz / m


@njit
def _unit_fb(tx, ty, tz, nx, ny, nz):
    m = math.sqrt(tx * tx + ty * ty + tz * tz)
    if m < 1e-10:
        return _perp(nx, ny, nz)
    return tx / m, ty / m, tz / m


@njit
def _ellipsoid(px, py, pz, cx, cy, cz, a0, a1, a2):
    """Signed distance and unit outward normal at the closest point (see ellipsoid.py), scalars only."""
    y0, y1, y2 = px - cx, py - cy, pz - cz
    if a0 <= a1 and a0 <= a2:
        if abs(y0) < 1e-9 * a0:
            y0 = 1e-9 * a0
    elif a1 <= a2:
        if abs(y1) < 1e-9 * a1:
            y1 = 1e-9 * a1
    else:
        if abs(y2) < 1e-9 * a2:
            y2 = 1e-9 * a2
    s0, s1, s2 = a0 * a0, a1 * a1, a2 * a2
    w0, w1, w2 = (a0 * y0) ** 2, (a1 * y1) ** 2, (a2 * y2) ** 2
    outside = (y0 / a0) ** 2 + (y1 / a1) ** 2 + (y2 / a2) ** 2 >= 1.0
    t = max(abs(a0 * y0) - s0, max(abs(a1 * y1) - s1, abs(a2 * y2) - s2))
    if outside and t < 0.0:
        t = 0.0
    for _ in range(40):
        i0, i1, i2 = 1.0 / (s0 + t), 1.0 / (s1 + t), 1.0 / (s2 + t)
        f = w0 * i0 * i0 + w1 * i1 * i1 + w2 * i2 * i2
        fp = w0 * i0 * i0 * i0 + w1 * i1 * i1 * i1 + w2 * i2 * i2 * i2
        step = (f ** -0.5 - 1.0) / (f ** -1.5 * fp)
        t -= step
        if abs(step) <= 1e-13 * (1.0 + abs(t)):
            break
    x0, x1, x2 = s0 * y0 / (s0 + t), s1 * y1 / (s1 + t), s2 * y2 / (s2 + t)
    d = math.sqrt((x0 - y0) ** 2 + (x1 - y1) ** 2 + (x2 - y2) ** 2)
    n0, n1, n2 = x0 / s0, x1 / s1, x2 / s2
    nn = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    if not outside:
        d = -d
    return d, n0 / nn, n1 / nn, n2 / nn


@njit
def _body_point(px, py, pz, tx, ty, tz, boxes):
    """The point of the body (union of boxes offset from p) closest to the target point t."""
    best = 1e300
    qx, qy, qz = px, py, pz
    dx, dy, dz = tx - px, ty - py, tz - pz
    for k in range(boxes.shape[0]):
        cx = min(max(dx, boxes[k, 0]), boxes[k, 3])
        cy = min(max(dy, boxes[k, 1]), boxes[k, 4])
        cz = min(max(dz, boxes[k, 2]), boxes[k, 5])
        ex, ey, ez = dx - cx, dy - cy, dz - cz
        d2 = ex * ex + ey * ey + ez * ez
        if d2 < best:
            best = d2
            qx, qy, qz = px + cx, py + cy, pz + cz
    return qx, qy, qz


@njit
def _entry_b(kind, gx, gy, gz, rx, ry, rz, nx, ny, nz, o, Cx, rb, O):
    """Unit field vector b at shell entry (heuristics.entry_field_vectors for one pair)."""
    bx, by, bz = 0.0, 0.0, 1.0
    if kind == _GV:
        gn = max(math.sqrt(gx * gx + gy * gy + gz * gz), 1e-12)
        hx, hy, hz = gx / gn, gy / gn, gz / gn
        pr = hx * rx + hy * ry + hz * rz
        c0x, c0y, c0z = hx * pr - rx, hy * pr - ry, hz * pr - rz
        bx, by, bz = c0y * nz - c0z * ny, c0z * nx - c0x * nz, c0x * ny - c0y * nx
    elif kind == _OD or kind == _PLO:
        ox, oy, oz = rb[0], rb[1], rb[2]
        if O >= 2:
            best = 1e300
            j = -1
            for i in range(O):
                if i != o:
                    dx, dy, dz = Cx[i, 0] - Cx[o, 0], Cx[i, 1] - Cx[o, 1], Cx[i, 2] - Cx[o, 2]
                    dist = dx * dx + dy * dy + dz * dz
                    if dist < best:
                        best = dist
                        j = i
            dx, dy, dz = Cx[j, 0] - Cx[o, 0], Cx[j, 1] - Cx[o, 1], Cx[j, 2] - Cx[o, 2]
            pr = nx * dx + ny * dy + nz * dz
            c0x, c0y, c0z = nx * pr - dx, ny * pr - dy, nz * pr - dz
            tx, ty, tz = c0y * nz - c0z * ny, c0z * nx - c0x * nz, c0x * ny - c0y * nx
            if math.sqrt(tx * tx + ty * ty + tz * tz) >= 1e-9:
                ox, oy, oz = tx, ty, tz
        if kind == _OD:
            bx, by, bz = ox, oy, oz
        else:
            cx, cy, cz = ny * oz - nz * oy, nz * ox - nx * oz, nx * oy - ny * ox
            m = math.sqrt(cx * cx + cy * cy + cz * cz)
            if m < 1e-10:
                cx, cy, cz = 0.0, 0.0, 0.0
            else:
                cx, cy, cz = cx / m, cy / m, cz / m
            pr = nx * gx + ny * gy + nz * gz
            px, py, pz = _unit_fb(gx - nx * pr, gy - ny * pr, gz - nz * pr, nx, ny, nz)
            sx, sy, sz = px + cx, py + cy, pz + cz
            bx, by, bz = sy * nz - sz * ny, sz * nx - sx * nz, sx * ny - sy * nx
    elif kind == _RAND:
        bx, by, bz = rb[0], rb[1], rb[2]
    return _unit_fb(bx, by, bz, nx, ny, nz)


def _rollout_impl(P0, V0, known, B, C0, R, W, sphere, kinds, kcirc, vmax_a, rad, rnd, sc, boxes,
                  fpar, ipar, vec, paths, lengths, cmin, collided):
    """Rolls out every agent (in place: P0, V0, known, B, paths, lengths, cmin, collided). Returns
    the largest number of steps.

    Per agent a: P0, V0 (A, 3) its state, kinds/kcirc/vmax_a/rad its heuristic, circular gain, speed
    limit and radius, rnd (A, O, 3) its random field vectors, known/B (A, O)/(A, O, 3) its field
    vectors so far. Per obstacle o: C0, W (O, 3) centre and velocity (constant-velocity prediction),
    R (O, 3) semi-axes, sphere (O,) whether R is round. sc (S, 4) self-collision spheres [c, r].
    boxes (K, 6): the agent's body as boxes [lo, hi] offset from its point (K = 0: a point, the paper).
    With a body, every obstacle acts on the body point closest to it (:func:`_body_point`).
    fpar, ipar, vec: the scalars and vectors of :func:`pack_params`.
    """
    k_attr, k_damp, k_repel, r_d = fpar[F_KATTR], fpar[F_KDAMP], fpar[F_KREPEL], fpar[F_RD]
    a_max, mass, dt, approach = fpar[F_AMAX], fpar[F_MASS], fpar[F_DT], fpar[F_APPROACH]
    vmin_f, xi, m_lam, goal_dist = fpar[F_VMINF], fpar[F_XI], fpar[F_MLAM], fpar[F_GOALDIST]
    gate_time = fpar[F_GATETIME]
    start_gate = ipar[I_STARTGATE] != 0
    law_code = ipar[I_LAWCODE] != 0
    clos_code = ipar[I_CLOSCODE] != 0
    gs_code = ipar[I_GSCODE] != 0
    gate_moving = ipar[I_GATEMOVING] != 0
    max_steps = ipar[I_MAXSTEPS]
    goal, pstart, extra, m_w = vec[V_GOAL], vec[V_PSTART], vec[V_EXTRA], vec[V_MW]
    A = P0.shape[0]
    O = C0.shape[0]
    S = sc.shape[0]
    K = boxes.shape[0]
    s_att = k_attr / k_damp
    gd2 = goal_dist * goal_dist
    for a in prange(A):  # agents are independent: parallel over agents in the parallel build
        Ct = np.empty((O, 3))
        px, py, pz = P0[a, 0], P0[a, 1], P0[a, 2]
        vx, vy, vz = V0[a, 0], V0[a, 1], V0[a, 2]
        paths[0, a, 0], paths[0, a, 1], paths[0, a, 2] = px, py, pz
        kind = kinds[a]
        vmax = vmax_a[a]
        kc = kcirc[a]
        ra = rad[a]
        cm = r_d
        hit = False
        k = 0
        gx, gy, gz = goal[0] - px, goal[1] - py, goal[2] - pz
        done = gx * gx + gy * gy + gz * gz < gd2
        while k < max_steps and not done:
            t = k * dt
            for o in range(O):
                Ct[o, 0] = C0[o, 0] + t * W[o, 0]
                Ct[o, 1] = C0[o, 1] + t * W[o, 1]
                Ct[o, 2] = C0[o, 2] + t * W[o, 2]
            gx, gy, gz = goal[0] - px, goal[1] - py, goal[2] - pz
            gn = math.sqrt(gx * gx + gy * gy + gz * gz)
            nu = min(1.0, vmax / max(s_att * gn, 1e-12))
            fgx = k_damp * (nu * s_att * gx - vx)
            fgy = k_damp * (nu * s_att * gy - vy)
            fgz = k_damp * (nu * s_att * gz - vz)
            vv = vx * vx + vy * vy + vz * vz
            gated = gn < approach
            start_gated = False
            if start_gate:
                dx, dy, dz = px - pstart[0], py - pstart[1], pz - pstart[2]
                if vv < (0.5 * vmax) ** 2 and dx * dx + dy * dy + dz * dz < 0.04:
                    start_gated = True
            Fx, Fy, Fz = 0.0, 0.0, 0.0
            clmin = 1e300
            best = 1e300
            bnx, bny, bnz = 0.0, 0.0, 0.0
            for o in range(O):
                qx, qy, qz = px, py, pz
                if K > 0:
                    qx, qy, qz = _body_point(px, py, pz, Ct[o, 0], Ct[o, 1], Ct[o, 2], boxes)
                rx, ry, rz = Ct[o, 0] - qx, Ct[o, 1] - qy, Ct[o, 2] - qz
                if sphere[o]:
                    dc = math.sqrt(rx * rx + ry * ry + rz * rz)
                    if dc < 1e-12:
                        nx, ny, nz = 0.0, 0.0, 1.0
                    else:
                        nx, ny, nz = rx / dc, ry / dc, rz / dc
                    surf = dc - R[o, 0]
                else:
                    # bounding-sphere early out: a lower bound of the clearance beyond the shell changes
                    # nothing (inactive; the rollout minimum is capped at r_d)
                    lb = math.sqrt(rx * rx + ry * ry + rz * rz) - max(R[o, 0], max(R[o, 1], R[o, 2])) - ra
                    if lb >= r_d:
                        if lb < clmin:
                            clmin = lb
                        continue
                    surf, nx, ny, nz = _ellipsoid(qx, qy, qz, Ct[o, 0], Ct[o, 1], Ct[o, 2], R[o, 0], R[o, 1], R[o, 2])
                    if K > 0:
                        # alternating projections between the body and the ellipsoid (convex sets)
                        for _ in range(3):
                            ex, ey, ez = qx - nx * surf, qy - ny * surf, qz - nz * surf
                            qx, qy, qz = _body_point(px, py, pz, ex, ey, ez, boxes)
                            surf, nx, ny, nz = _ellipsoid(qx, qy, qz, Ct[o, 0], Ct[o, 1], Ct[o, 2],
                                                          R[o, 0], R[o, 1], R[o, 2])
                        rx, ry, rz = Ct[o, 0] - qx, Ct[o, 1] - qy, Ct[o, 2] - qz
                    nx, ny, nz = -nx, -ny, -nz
                cl = max(surf - ra, 1e-5)
                if cl < clmin:
                    clmin = cl
                wx, wy, wz = vx - W[o, 0], vy - W[o, 1], vz - W[o, 2]
                if (nx * gx + ny * gy + nz * gz < -0.01 * gn) and (rx * wx + ry * wy + rz * wz < -0.01):
                    continue
                if cl >= r_d:
                    continue
                if start_gated:
                    continue
                if gated:
                    if gate_moving or (W[o, 0] == 0.0 and W[o, 1] == 0.0 and W[o, 2] == 0.0):
                        continue
                    if gate_time < 1e300:  # 'approaching': gated unless it reaches the agent within gate_time
                        closing = -(rx * W[o, 0] + ry * W[o, 1] + rz * W[o, 2]) / max(
                            math.sqrt(rx * rx + ry * ry + rz * rz), 1e-12)
                        if closing * gate_time <= cl:
                            continue
                if not known[a, o]:
                    B[a, o, 0], B[a, o, 1], B[a, o, 2] = _entry_b(kind, gx, gy, gz, rx, ry, rz, nx, ny, nz, o, Ct,
                                                                  rnd[a, o], O)
                    known[a, o] = True
                vrn = math.sqrt(wx * wx + wy * wy + wz * wz)
                if vrn > 0.0:
                    hx, hy, hz = wx / vrn, wy / vrn, wz / vrn
                    if kind == _PL:
                        pr = nx * gx + ny * gy + nz * gz
                        cx, cy, cz = _unit_fb(gx - nx * pr, gy - ny * pr, gz - nz * pr, nx, ny, nz)
                    elif kind == _VEL:
                        pr = nx * hx + ny * hy + nz * hz
                        cx, cy, cz = _unit_fb(hx - nx * pr, hy - ny * pr, hz - nz * pr, nx, ny, nz)
                    else:
                        b0, b1, b2 = B[a, o, 0], B[a, o, 1], B[a, o, 2]
                        cx, cy, cz = ny * b2 - nz * b1, nz * b0 - nx * b2, nx * b1 - ny * b0
                    if law_code:
                        w = kc / (cl * cl)
                        cv = cx * hx + cy * hy + cz * hz
                        Fx += w * (cx - cv * hx)
                        Fy += w * (cy - cv * hy)
                        Fz += w * (cz - cv * hz)
                    else:
                        w = kc / cl
                        ddx, ddy, ddz = nx * surf, ny * surf, nz * surf
                        vd = hx * ddx + hy * ddy + hz * ddz
                        vc = hx * cx + hy * cy + hz * cz
                        Fx += w * (cx * vd - ddx * vc)
                        Fy += w * (cy * vd - ddy * vc)
                        Fz += w * (cz * vd - ddz * vc)
                if cl < best:
                    best = cl
                    bnx, bny, bnz = nx, ny, nz
            kg = 1.0
            if best < 1e300:
                dm = math.sqrt(best) if clos_code else best
                kcl = 1.0 - math.exp(-dm / r_d)
                cos = (gx * bnx + gy * bny + gz * bnz) / max(gn, 1e-12)
                koc = (1.0 - cos) ** 2
                if gs_code:
                    ahead = vx * gx + vy * gy + vz * gz
                else:
                    ahead = vx * fgx + vy * fgy + vz * fgz
                if ahead <= 0.0 and vv <= (vmin_f * vmax) ** 2 and gn > xi:
                    kg = 0.0
                else:
                    kg = kcl * koc
            for s in range(S):
                ux, uy, uz = px - sc[s, 0], py - sc[s, 1], pz - sc[s, 2]
                du = math.sqrt(ux * ux + uy * uy + uz * uz)
                dd = max(du - sc[s, 3] - ra, 1e-5)
                if dd < r_d:
                    m = k_repel * (1.0 / dd - 1.0 / r_d) / (dd * dd) / max(du, 1e-12)
                    Fx += m * ux
                    Fy += m * uy
                    Fz += m * uz
            Fx += kg * fgx + extra[0]
            Fy += kg * fgy + extra[1]
            Fz += kg * fgz + extra[2]
            if m_lam != 0.0:
                sg = -1.0 if Fx * m_w[0] + Fy * m_w[1] + Fz * m_w[2] > 0.0 else 1.0
                Fx += m_lam * sg * m_w[0]
                Fy += m_lam * sg * m_w[1]
                Fz += m_lam * sg * m_w[2]
            ax, ay, az = Fx / mass, Fy / mass, Fz / mass
            an = math.sqrt(ax * ax + ay * ay + az * az)
            sa = min(1.0, a_max / max(an, 1e-12))
            ax, ay, az = ax * sa, ay * sa, az * sa
            px += dt * vx + 0.5 * dt * dt * ax
            py += dt * vy + 0.5 * dt * dt * ay
            pz += dt * vz + 0.5 * dt * dt * az
            vx += dt * ax
            vy += dt * ay
            vz += dt * az
            vn = math.sqrt(vx * vx + vy * vy + vz * vz)
            sv = min(1.0, vmax / max(vn, 1e-12))
            vx, vy, vz = vx * sv, vy * sv, vz * sv
            k += 1
            paths[k, a, 0], paths[k, a, 1], paths[k, a, 2] = px, py, pz
            if clmin < cm:
                cm = clmin
            if clmin <= 2e-5:
                hit = True
                done = True
            gx, gy, gz = goal[0] - px, goal[1] - py, goal[2] - pz
            if gx * gx + gy * gy + gz * gz < gd2:
                done = True
        lengths[a] = k
        cmin[a] = cm
        collided[a] = hit
        P0[a, 0], P0[a, 1], P0[a, 2] = px, py, pz
        V0[a, 0], V0[a, 1], V0[a, 2] = vx, vy, vz
    kmax = 0
    for a in range(A):
        if lengths[a] > kmax:
            kmax = lengths[a]
    for a in range(A):
        for k in range(lengths[a] + 1, kmax + 1):
            paths[k, a, 0] = paths[lengths[a], a, 0]
            paths[k, a, 1] = paths[lengths[a], a, 1]
            paths[k, a, 2] = paths[lengths[a], a, 2]
    return kmax


# Serial build (one agent: the real agent's step every cycle, where threads cost more than they save)
# and parallel build (the n_a predictive rollouts, spread over the machine's cores). Each agent's
# arithmetic is the same in both, so the results are identical.
rollout_kernel = njit(_rollout_impl)
# A copy under its own name: numba's on-disk cache is keyed by the function's name and signature,
# not by the parallel flag, so the same function object would load the serial build.
_rollout_impl_parallel = types.FunctionType(_rollout_impl.__code__, _rollout_impl.__globals__,
                                            "_rollout_impl_parallel")
_rollout_impl_parallel.__qualname__ = "_rollout_impl_parallel"
rollout_kernel_parallel = njit_parallel(_rollout_impl_parallel)
