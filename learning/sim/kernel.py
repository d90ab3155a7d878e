"""The compiled inner loop of the simulator: element forces, per-sub-step force balance and its
Newton solve, one sub-step system per iteration of a parallel loop (numba).

The element law is `rft.plate_force` (the same function, compiled for scalars); elements arrive
sorted by system with CSR offsets. Unknowns per system: u = (dx, dy, dyaw, h); residual: net
(Fx, Fy, Mz / length, Fz - weight) / weight.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from learning.sim.rft import element_force


@njit(cache=True)
def smooth_positive(d, w):
    """Mean of max(0, x) for x uniform on [d - w, d + w]: max(0, d) with its kink rounded off."""
    if d >= w:
        return d
    if d <= -w:
        return 0.0
    return (d + w) * (d + w) / (4.0 * w)


@njit(cache=True)
def system_residual(b, u, out, start, el, sys_f, belly, model, force, soften=1.0):
    """Residual of system b at u (4,) into out (4,). `force` (3,) is scratch space; `soften`
    multiplies the force regulariser (continuation).

    el (M, 17): rx ry rz dx dy dz hz e2x e2y a0 a1 a2 a3 a4 a5 kA surface, one row per element;
    sys_f (B, 3): eps, belly_k, belly_width; belly (P, 3): px, py, share;
    model (4,): mu, weight, length, alpha1."""
    ux, uy, upsi, uh = u[0], u[1], u[2], u[3]
    eps = sys_f[b, 0] * soften
    Fx = 0.0
    Fy = 0.0
    Fz = 0.0
    Mz = 0.0
    for i in range(start[b], start[b + 1]):
        rx = el[i, 0]
        ry = el[i, 1]
        dx = el[i, 3] + ux - upsi * ry
        dy = el[i, 4] + uy + upsi * rx
        depth = smooth_positive(el[i, 16] - el[i, 2] - uh, el[i, 6])
        element_force(dx, dy, el[i, 5], el[i, 7], el[i, 8], el[i, 9], el[i, 10], el[i, 11], el[i, 12],
                      el[i, 13], el[i, 14], model[3], el[i, 15] * depth, eps, force)
        Fx += force[0]
        Fy += force[1]
        Fz += force[2]
        Mz += rx * force[1] - ry * force[0]
    h_w = sys_f[b, 2]
    N = sys_f[b, 1] * smooth_positive(-uh, h_w)
    mu = model[0]
    for p in range(belly.shape[0]):
        px = belly[p, 0]
        py = belly[p, 1]
        bx = ux - upsi * py
        by = uy + upsi * px
        bn = math.sqrt(bx * bx + by * by + eps * eps)
        s = mu * N * belly[p, 2] / bn
        Fx -= s * bx
        Fy -= s * by
        Mz -= px * s * by - py * s * bx
    w = model[1]
    out[0] = Fx / w
    out[1] = Fy / w
    out[2] = Mz / model[2] / w
    out[3] = (Fz + N - w) / w


@njit(cache=True)
def solve4(A, b, x):
    """x = A^-1 b for a 4x4 system by Gaussian elimination with partial pivoting; False if singular."""
    M = np.empty((4, 5))
    for i in range(4):
        for j in range(4):
            M[i, j] = A[i, j]
        M[i, 4] = b[i]
    for c in range(4):
        p = c
        for r in range(c + 1, 4):
            if abs(M[r, c]) > abs(M[p, c]):
                p = r
        if abs(M[p, c]) < 1e-300:
            return False
        if p != c:
            for j in range(5):
                t = M[c, j]
                M[c, j] = M[p, j]
                M[p, j] = t
        for r in range(c + 1, 4):
            f = M[r, c] / M[c, c]
            for j in range(c, 5):
                M[r, j] -= f * M[c, j]
    for i in range(3, -1, -1):
        s = M[i, 4]
        for j in range(i + 1, 4):
            s -= M[i, j] * x[j]
        x[i] = s / M[i, i]
    return True


@njit(cache=True)
def _norm(r):
    m = 0.0
    for i in range(4):
        if abs(r[i]) > m:
            m = abs(r[i])
    return m


@njit(cache=True)
def _merit(r):
    """Line-search merit: squares, the vertical balance weighted 100x, so that no step trades the
    horizontal imbalance for a body that has lost its footing."""
    return r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + 100.0 * r[3] * r[3]


@njit(cache=True)
def newton(b, x, scale_b, lo3, hi3, start, el, sys_f, belly, model, tol, iters, fd, clamp, soften, work):
    """Damped chord-Newton on the scaled unknowns x (4,) of system b, in place; returns
    (max-norm of the residual, iterations)."""
    force, u, r, rt, step = work[0, :3], work[1], work[2], work[3], work[4]
    J = np.empty((4, 4))
    for j in range(4):
        u[j] = x[j] * scale_b[j]
    system_residual(b, u, r, start, el, sys_f, belly, model, force, soften)
    n0 = _norm(r)
    m0 = _merit(r)
    k = 0
    fresh = False  # the Jacobian was taken at the current point
    have_j = False
    while k < iters and n0 > tol:
        k += 1
        if not have_j:
            for j in range(4):
                for i in range(4):
                    u[i] = x[i] * scale_b[i]
                u[j] = (x[j] + fd) * scale_b[j]
                system_residual(b, u, rt, start, el, sys_f, belly, model, force, soften)
                for i in range(4):
                    J[i, j] = (rt[i] - r[i]) / fd
            have_j = True
            fresh = True
        for i in range(4):
            rt[i] = -r[i]
        if not solve4(J, rt, step):
            break
        t = 1.0
        improved = False
        m1 = m0
        for _ in range(12):
            for i in range(4):
                xi = x[i] + t * step[i]
                if i < 3:
                    xi = min(max(xi, -clamp), clamp)
                else:
                    xi = min(max(xi, lo3), hi3)
                u[i] = xi * scale_b[i]
            system_residual(b, u, rt, start, el, sys_f, belly, model, force, soften)
            m1 = _merit(rt)
            if m1 < m0:
                improved = True
                break
            t *= 0.5
        if not improved:
            if fresh:
                break
            have_j = False  # an old Jacobian led nowhere: take a new one here and retry
            continue
        for i in range(4):
            x[i] = u[i] / scale_b[i]
            r[i] = rt[i]
        # keep the Jacobian while it converges fast (chord Newton); refresh when it slows
        have_j = m1 < 0.0625 * m0
        fresh = False
        m0 = m1
        n0 = _norm(r)
    return n0, k


@njit(cache=True)
def solve_one(b, guess, start, el, sys_f, belly, model, scale, tol, iters, fd, clamp, u_out, norm_out, iters_out):
    """System b from the initial guess (4,); a system Newton cannot solve directly is solved by
    continuation from a softer regulariser (8, 4, 2 and 1 times eps), each stage from the last."""
    work = np.zeros((5, 4))
    x = np.empty(4)
    x0 = np.empty(4)
    # the height's root is bracketed: above h_hi nothing touches the sand; below h_lo the belly
    # carries more than the weight plus any downward pull of the fins (|alpha_z| <= 1 per depth)
    h_hi = sys_f[b, 2]
    pull = 0.0
    for i in range(start[b], start[b + 1]):
        top = el[i, 16] - el[i, 2] + el[i, 6]
        if top > h_hi:
            h_hi = top
        pull += el[i, 15] * max(top, 0.0)
    h_lo = -2.0 * (model[1] + pull) / sys_f[b, 1] - sys_f[b, 2]
    lo3 = h_lo / scale[b, 3]
    hi3 = h_hi / scale[b, 3]
    for j in range(4):
        x0[j] = guess[j] / scale[b, j]
        if j < 3:
            x0[j] = min(max(x0[j], -clamp), clamp)
    x0[3] = min(max(x0[3], lo3), hi3)
    for j in range(4):
        x[j] = x0[j]
    n, k = newton(b, x, scale[b], lo3, hi3, start, el, sys_f, belly, model, tol, iters, fd, clamp, 1.0, work)
    if n > tol:
        for j in range(4):
            x[j] = x0[j]
        soften = 8.0
        while soften >= 1.0:
            n, kk = newton(b, x, scale[b], lo3, hi3, start, el, sys_f, belly, model, tol, iters, fd, clamp,
                           soften, work)
            k += kk
            soften *= 0.5
    for j in range(4):
        u_out[b, j] = x[j] * scale[b, j]
    norm_out[b] = n
    iters_out[b] = k


@njit(parallel=True, cache=True)
def solve_systems(start, el, sys_f, belly, model, u0, scale, tol, iters, fd, clamp, u_out, norm_out, iters_out):
    """Solve every system from its initial guess u0, in parallel; each is independent, so the result
    does not depend on the number of threads."""
    for b in prange(start.shape[0] - 1):
        solve_one(b, u0[b], start, el, sys_f, belly, model, scale, tol, iters, fd, clamp, u_out, norm_out, iters_out)


@njit(parallel=True, cache=True)
def fin_forces(start, el, sys_f, model, is_fin, u, out):
    """Total force (B, 3) of the fin elements of each system at its solution u (B, 4)."""
    B = start.shape[0] - 1
    for b in prange(B):
        force = np.empty(3)
        out[b, 0] = 0.0
        out[b, 1] = 0.0
        out[b, 2] = 0.0
        for i in range(start[b], start[b + 1]):
            if not is_fin[i]:
                continue
            dx = el[i, 3] + u[b, 0] - u[b, 2] * el[i, 1]
            dy = el[i, 4] + u[b, 1] + u[b, 2] * el[i, 0]
            depth = smooth_positive(el[i, 16] - el[i, 2] - u[b, 3], el[i, 6])
            element_force(dx, dy, el[i, 5], el[i, 7], el[i, 8], el[i, 9], el[i, 10], el[i, 11], el[i, 12],
                          el[i, 13], el[i, 14], model[3], el[i, 15] * depth, sys_f[b, 0], force)
            out[b, 0] += force[0]
            out[b, 1] += force[1]
            out[b, 2] += force[2]


@njit(cache=True)
def assemble(mid, delta, hz, e2b, ab, fin_area, per_side, apex_pts, apex_hz, apex_e2, apex_ab, apex_area,
             zeta, surface, margin):
    """The element rows of every system (fins, then apex), keeping only elements whose lowest point
    is within `margin` of the surface: (start (B+1,), el (M, 17), is_fin (M,)).

    mid, delta (B, Ef, 3), hz (B, Ef), e2b (B, 2, 2) and ab (B, 2, 6) per fin; zeta and surface
    (B, Ef + na), broadcast views allowed."""
    B, Ef = hz.shape
    na = apex_pts.shape[0]
    count = np.zeros(B + 1, dtype=np.int64)
    for b in range(B):
        n = 0
        for e in range(Ef):
            if mid[b, e, 2] - hz[b, e] < surface[b, e] + margin:
                n += 1
        for a in range(na):
            if apex_pts[a, 2] - apex_hz[a] < surface[b, Ef + a] + margin:
                n += 1
        count[b + 1] = n
    start = np.cumsum(count)
    M = start[B]
    el = np.empty((M, 17))
    is_fin = np.empty(M, dtype=np.bool_)
    for b in range(B):
        i = start[b]
        for e in range(Ef):
            if mid[b, e, 2] - hz[b, e] < surface[b, e] + margin:
                side = e // per_side
                for k in range(3):
                    el[i, k] = mid[b, e, k]
                    el[i, 3 + k] = delta[b, e, k]
                el[i, 6] = hz[b, e]
                el[i, 7] = e2b[b, side, 0]
                el[i, 8] = e2b[b, side, 1]
                for k in range(6):
                    el[i, 9 + k] = ab[b, side, k]
                el[i, 15] = zeta[b, e] * fin_area[e]
                el[i, 16] = surface[b, e]
                is_fin[i] = True
                i += 1
        for a in range(na):
            if apex_pts[a, 2] - apex_hz[a] < surface[b, Ef + a] + margin:
                for k in range(3):
                    el[i, k] = apex_pts[a, k]
                    el[i, 3 + k] = 0.0
                el[i, 6] = apex_hz[a]
                el[i, 7] = apex_e2[0]
                el[i, 8] = apex_e2[1]
                for k in range(6):
                    el[i, 9 + k] = apex_ab[k]
                el[i, 15] = zeta[b, Ef + a] * apex_area[a]
                el[i, 16] = surface[b, Ef + a]
                is_fin[i] = False
                i += 1
    return start, el, is_fin


@njit(cache=True)
def _rotation(a, theta, R):
    """R = I + sin(theta) K + (1 - cos(theta)) K^2 for the unit axis a (Rodrigues), into R (3, 3)."""
    s, c = math.sin(theta), 1.0 - math.cos(theta)
    x, y, z = a[0], a[1], a[2]
    R[0, 0] = 1.0 - c * (y * y + z * z)
    R[0, 1] = -s * z + c * x * y
    R[0, 2] = s * y + c * x * z
    R[1, 0] = s * z + c * x * y
    R[1, 1] = 1.0 - c * (x * x + z * z)
    R[1, 2] = -s * x + c * y * z
    R[2, 0] = -s * y + c * x * z
    R[2, 1] = s * x + c * y * z
    R[2, 2] = 1.0 - c * (x * x + y * y)


@njit(parallel=True, cache=True)
def fin_kinematics(q, dq, shoulder, joint, base_axis, fin_axis, frame, pts, size, P, V, N, Hz):
    """Fin elements of both sides for joint angles q (H, S, 4) and joint increments dq (H, S, 4):
    positions P and displacements V (H, S, 2, E, 3), fin normals N (H, S, 2, 3), vertical
    half-extents Hz (H, S, 2, E). Chain: shoulder + Rb (joint + Rf frame local); the right side is
    the mirror image (y -> -y) of the left chain at its own angles. Displacement: the chain's
    derivative, Kb Rb (joint + Rf frame x) dqb + Rb Kf Rf frame x dqf."""
    H, S = q.shape[0], q.shape[1]
    E = pts.shape[0]
    for h in prange(H):
        Rb = np.empty((3, 3))
        Rf = np.empty((3, 3))
        R = np.empty((3, 3))
        arm = np.empty(3)
        loc = np.empty(3)
        rf = np.empty(3)
        w = np.empty(3)
        for s in range(S):
            for side in range(2):
                i_fin, i_base = side, 2 + side
                _rotation(base_axis, q[h, s, i_base], Rb)
                _rotation(fin_axis, q[h, s, i_fin], Rf)
                for i in range(3):
                    for j in range(3):
                        R[i, j] = Rb[i, 0] * Rf[0, j] + Rb[i, 1] * Rf[1, j] + Rb[i, 2] * Rf[2, j]
                    arm[i] = Rb[i, 0] * joint[0] + Rb[i, 1] * joint[1] + Rb[i, 2] * joint[2]
                mirror = -1.0 if side == 1 else 1.0
                for i in range(3):
                    n = R[i, 0] * frame[0, 2] + R[i, 1] * frame[1, 2] + R[i, 2] * frame[2, 2]
                    N[h, s, side, i] = n * mirror if i == 1 else n
                span_z = abs(R[2, 0] * frame[0, 0] + R[2, 1] * frame[1, 0] + R[2, 2] * frame[2, 0])
                chord_z = abs(R[2, 0] * frame[0, 1] + R[2, 1] * frame[1, 1] + R[2, 2] * frame[2, 1])
                dqb, dqf = dq[h, s, i_base], dq[h, s, i_fin]
                for e in range(E):
                    for i in range(3):
                        loc[i] = frame[i, 0] * pts[e, 0] + frame[i, 1] * pts[e, 1]
                    for i in range(3):
                        rf[i] = Rf[i, 0] * loc[0] + Rf[i, 1] * loc[1] + Rf[i, 2] * loc[2]
                    # p = shoulder + arm + Rb rf; v = (ab x (arm + Rb rf)) dqb + Rb (af x rf) dqf
                    for i in range(3):
                        w[i] = arm[i] + Rb[i, 0] * rf[0] + Rb[i, 1] * rf[1] + Rb[i, 2] * rf[2]
                    cx = fin_axis[1] * rf[2] - fin_axis[2] * rf[1]
                    cy = fin_axis[2] * rf[0] - fin_axis[0] * rf[2]
                    cz = fin_axis[0] * rf[1] - fin_axis[1] * rf[0]
                    vb0 = base_axis[1] * w[2] - base_axis[2] * w[1]
                    vb1 = base_axis[2] * w[0] - base_axis[0] * w[2]
                    vb2 = base_axis[0] * w[1] - base_axis[1] * w[0]
                    for i in range(3):
                        p = shoulder[i] + w[i]
                        v = (vb0, vb1, vb2)[i] * dqb + (Rb[i, 0] * cx + Rb[i, 1] * cy + Rb[i, 2] * cz) * dqf
                        if i == 1:
                            p *= mirror
                            v *= mirror
                        P[h, s, side, e, i] = p
                        V[h, s, side, e, i] = v
                    Hz[h, s, side, e] = 0.5 * (span_z * size[e, 0] + chord_z * size[e, 1])
