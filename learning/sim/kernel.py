"""The compiled inner loop of the simulator: element forces, per-sub-step force balance and its
Newton solve, in parallel over rollouts (numba).

The element law is `element_force` (behind `rft.plate_force`), with its exact derivative; all
compiled code of the simulator that calls other compiled code lives in this one file, so numba's
on-disk cache, which watches only the file a function is defined in, is never stale. Elements
arrive sorted by system with CSR offsets. Unknowns per system:
u = (dx, dy, dyaw, h); residual: net (Fx, Fy, Mz / length, Fz - weight) / weight, and its exact
Jacobian, so each Newton step costs one pass over the elements. An element's immersion is the mean
depth over its area (`immersed_depth`), so it enters the sand smoothly and a coarse raster of the
fin stays close to a fine one.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# the element law may reorder sums and use reciprocals, never assume away NaN or infinity
FAST = {"contract", "arcp", "reassoc", "nsz"}


# the element law ----------------------------------------------------------------------------------
@njit(cache=True)
def f23_exact(x):
    """Scaling of the in-plane force with |v23| (Treers et al. 2021): 0 at 0, 1 at 1."""
    x = min(max(x, 0.0), 1.0)
    return 1.9939 * (math.atanh(1.6115 * x - 0.9737) + math.atanh(0.9737)) / 5.8108


@njit(cache=True)
def f1_exact(x):
    """Scaling of the edgewise drag with |v1| (Treers et al. 2021): 0 at 0, 1 at 1."""
    x = min(max(x, 0.0), 1.0)
    return 0.4409 * (math.tanh(3.6226 * x - 1.6091) + math.tanh(1.6091)) / 0.8323


TABLE_N = 1024  # f23 and f1 tabulated on [0, 1]; linear interpolation is within 1e-4 of the fits
_GRID = np.linspace(0.0, 1.0, TABLE_N + 1)
F23_TABLE = np.array([f23_exact(x) for x in _GRID])
F1_TABLE = np.array([f1_exact(x) for x in _GRID])


@njit(cache=True, fastmath=FAST)
def _lookup(table, x):
    """(value, slope) of the piecewise-linear table at x in [0, 1] (clamped)."""
    x = min(max(x, 0.0), 1.0) * TABLE_N
    i = min(int(x), TABLE_N - 1)
    f = x - i
    return table[i] * (1.0 - f) + table[i + 1] * f, (table[i + 1] - table[i]) * TABLE_N


@njit(cache=True, fastmath=FAST)
def element_force(dx, dy, dz, e2x, e2y, a0, a1, a2, a3, a4, a5, alpha1, k, eps, out, jac, want_jac):
    """Force on one plate element displaced by (dx, dy, dz), into out (3,), z up:
        F = k reg [f23(|v23|) (-alpha_x e2 + alpha_z z) - f1(|v1|) alpha_1 sgn(v1) e1],
    k = zeta |z| area, reg = |d| / sqrt(|d|^2 + eps^2); e2 the horizontal projection of the normal
    flipped along the motion, e1 = e2 x z, v = d / |d| split into v1 (along e1) and v23 (Treers 2021).
    With want_jac, jac (3, 2) receives dF / d(dx, dy), the exact derivative of this law (the
    tables' slopes included). A horizontal plate (e2 = 0) has e2 along the motion.

    At rest (d = 0) the law has a cone point: F grows as |d| / eps in every direction, differently
    per direction, and has no derivative. There jac is the central secant over a step far below
    eps, the stiffness a body starting from rest feels."""
    _element_law(dx, dy, dz, e2x, e2y, a0, a1, a2, a3, a4, a5, alpha1, k, eps, out, jac, want_jac)
    if want_jac and dx == 0.0 and dy == 0.0 and dz == 0.0 and k > 0.0:
        _secant_at_rest(e2x, e2y, a0, a1, a2, a3, a4, a5, alpha1, k, eps, jac)


@njit(cache=True)
def _secant_at_rest(e2x, e2y, a0, a1, a2, a3, a4, a5, alpha1, k, eps, jac):
    """The central secant of the element law at d = 0 over a step far below eps, into jac (3, 2)."""
    h = max(1e-6 * eps, 1e-12)
    fp, fm, unused = np.empty(3), np.empty(3), np.empty((3, 2))
    for j in range(2):
        sx, sy = (h, 0.0) if j == 0 else (0.0, h)
        _element_law(sx, sy, 0.0, e2x, e2y, a0, a1, a2, a3, a4, a5, alpha1, k, eps, fp, unused, False)
        _element_law(-sx, -sy, 0.0, e2x, e2y, a0, a1, a2, a3, a4, a5, alpha1, k, eps, fm, unused, False)
        for r in range(3):
            jac[r, j] = (fp[r] - fm[r]) / (2.0 * h)


@njit(cache=True, fastmath=FAST)
def _element_law(dx, dy, dz, e2x, e2y, a0, a1, a2, a3, a4, a5, alpha1, k, eps, out, jac, want_jac):
    """element_force away from rest, where the law is differentiable."""
    for i in range(3):
        out[i] = 0.0
        if want_jac:
            jac[i, 0] = 0.0
            jac[i, 1] = 0.0
    dn2 = dx * dx + dy * dy + dz * dz
    if dn2 <= 0.0 or k <= 0.0:
        return
    dn = math.sqrt(dn2)
    vx, vy, vz = dx / dn, dy / dn, dz / dn
    q2 = dn2 + eps * eps
    kk = k * dn / math.sqrt(q2)
    kr = k * eps * eps / (q2 * math.sqrt(q2))  # d kk / d |d|
    if e2x == 0.0 and e2y == 0.0:
        # horizontal plate (a2 = a4 = a5 = 0): v23 = 1, cos g e2 = v_h, sin g = -vz
        f = _lookup(F23_TABLE, 1.0)[0]
        g0, g1, g2 = -a3 * vx, -a3 * vy, a0 - a1 * vz
        out[0] = kk * f * g0
        out[1] = kk * f * g1
        out[2] = kk * f * g2
        if want_jac:
            for j in range(2):
                vj = vx if j == 0 else vy
                dvx = ((1.0 if j == 0 else 0.0) - vx * vj) / dn
                dvy = ((1.0 if j == 1 else 0.0) - vy * vj) / dn
                dvz = -vz * vj / dn
                dkk = kr * vj
                jac[0, j] = f * (dkk * g0 - kk * a3 * dvx)
                jac[1, j] = f * (dkk * g1 - kk * a3 * dvy)
                jac[2, j] = f * (dkk * g2 - kk * a1 * dvz)
        return
    vh = vx * e2x + vy * e2y
    s = 1.0
    if vh < 0.0:
        s = -1.0
        vh = -vh
    v1 = vx * e2y - vy * e2x  # along e1 of the unflipped e2 (the lateral term does not depend on s)
    v23 = math.sqrt(vh * vh + vz * vz)
    cg, sg = 1.0, 0.0
    if v23 > 0.0:
        cg, sg = vh / v23, -vz / v23
    az = a0 + a1 * sg + a2 * s * cg
    ax = a3 * cg + s * (a4 * sg + a5)
    f23v, f23d = _lookup(F23_TABLE, v23)
    f1v, f1d = _lookup(F1_TABLE, abs(v1))
    sgn = -1.0 if v1 < 0.0 else 1.0
    k23 = kk * f23v
    k1 = kk * f1v * alpha1 * sgn
    ex, ey = s * e2x, s * e2y
    out[0] = -k23 * ax * ex - k1 * e2y
    out[1] = -k23 * ax * ey + k1 * e2x
    out[2] = k23 * az
    if not want_jac:
        return
    for j in range(2):
        vj = vx if j == 0 else vy
        e2j = e2x if j == 0 else e2y
        e1j = e2y if j == 0 else -e2x
        dvh = (s * e2j - vh * vj) / dn
        dvz = -vz * vj / dn
        dv1 = (e1j - v1 * vj) / dn
        dkk = kr * vj
        dcg, dsg, dv23 = 0.0, 0.0, 0.0
        if v23 > 0.0:
            dv23 = (vh * dvh + vz * dvz) / v23
            dcg = (dvh - cg * dv23) / v23
            dsg = (-dvz - sg * dv23) / v23
        daz = a1 * dsg + a2 * s * dcg
        dax = a3 * dcg + s * a4 * dsg
        dk23 = dkk * f23v + kk * f23d * dv23
        dk1 = alpha1 * (dkk * f1v * sgn + kk * f1d * dv1)
        t = dk23 * ax + k23 * dax
        jac[0, j] = -ex * t - e2y * dk1
        jac[1, j] = -ey * t + e2x * dk1
        jac[2, j] = dk23 * az + k23 * daz


@njit(cache=True)
def plate_forces(d, e2, ab, alpha1, k, eps, out):
    """Forces (N, 3) into out of N plate elements displaced by d (N, 3) (rft.plate_force)."""
    f = np.empty(3)
    jac = np.empty((3, 2))
    for i in range(d.shape[0]):
        element_force(d[i, 0], d[i, 1], d[i, 2], e2[i, 0], e2[i, 1], ab[i, 0], ab[i, 1], ab[i, 2], ab[i, 3],
                      ab[i, 4], ab[i, 5], alpha1, k[i], eps, f, jac, False)
        out[i, 0] = f[0]
        out[i, 1] = f[1]
        out[i, 2] = f[2]


# the per-sub-step force balance -------------------------------------------------------------------
@njit(cache=True)
def smooth_positive(d, w):
    """(mean of max(0, x) for x uniform on [d - w, d + w], its derivative in d): max(0, d) with its
    kink rounded off."""
    if d >= w:
        return d, 1.0
    if d <= -w:
        return 0.0, 0.0
    return (d + w) * (d + w) / (4.0 * w), (d + w) / (2.0 * w)


@njit(cache=True)
def _ramp3(x):
    """(max(0, x)^3 / 6, max(0, x)^2 / 2): the ramp integrated twice and once."""
    if x <= 0.0:
        return 0.0, 0.0
    return x * x * x / 6.0, x * x / 2.0


@njit(cache=True, fastmath=FAST)
def immersed_depth(d, w1, w2):
    """(mean depth below the surface, its derivative in d) of a plate element whose depth varies
    linearly over it: d at the centre, +-w1 across one side and +-w2 across the other, i.e. the mean
    of max(0, d + u1 + u2) for independent uniform u1 on [-w1, w1] and u2 on [-w2, w2]."""
    if w1 < w2:
        w1, w2 = w2, w1
    if w2 <= 1e-3 * w1:  # one side dominates: the uniform spread over w1 is within 1e-6 relative of the exact one
        return smooth_positive(d, w1)
    if d >= w1 + w2:
        return d, 1.0
    if d <= -w1 - w2:
        return 0.0, 0.0
    a, da = _ramp3(d + w1 + w2)
    b, db = _ramp3(d + w1 - w2)
    c, dc = _ramp3(d - w1 + w2)
    e, de = _ramp3(d - w1 - w2)
    n = 4.0 * w1 * w2
    return (a - b - c + e) / n, (da - db - dc + de) / n


@njit(cache=True, fastmath=FAST)
def system_residual(b, u, out, J, want_jac, start, el, sys_f, belly, model, force, fjac, soften=1.0):
    """Residual of system b at u (4,) into out (4,) and, with want_jac, its Jacobian d out / d u
    into J (4, 4). `force` (3,) and `fjac` (3, 2) are scratch space; `soften` multiplies the force
    regulariser (continuation).

    el (M, 18): rx ry rz dx dy dz w1 w2 e2x e2y a0 a1 a2 a3 a4 a5 kA surface, one row per element
    (w1, w2: half the vertical extent of the element across its span and across its chord);
    sys_f (B, 3): eps, belly_k, belly_width; belly (P, 3): px, py, share;
    model (4,): mu, weight, length, alpha1."""
    ux, uy, upsi, uh = u[0], u[1], u[2], u[3]
    eps = sys_f[b, 0] * soften
    for i in range(4):
        out[i] = 0.0
        for j in range(4):
            J[i, j] = 0.0
    for i in range(start[b], start[b + 1]):
        depth, slope = immersed_depth(el[i, 17] - el[i, 2] - uh, el[i, 6], el[i, 7])
        if depth <= 0.0:
            continue
        rx = el[i, 0]
        ry = el[i, 1]
        dx = el[i, 3] + ux - upsi * ry
        dy = el[i, 4] + uy + upsi * rx
        k = el[i, 16] * depth
        element_force(dx, dy, el[i, 5], el[i, 8], el[i, 9], el[i, 10], el[i, 11], el[i, 12], el[i, 13],
                      el[i, 14], el[i, 15], model[3], k, eps, force, fjac, want_jac)
        out[0] += force[0]
        out[1] += force[1]
        out[2] += rx * force[1] - ry * force[0]
        out[3] += force[2]
        if want_jac:
            dk = -slope / depth  # d F / d uh = F d ln k / d uh
            for r in range(3):
                row = r if r < 2 else 3
                J[row, 0] += fjac[r, 0]
                J[row, 1] += fjac[r, 1]
                J[row, 2] += rx * fjac[r, 1] - ry * fjac[r, 0]
                J[row, 3] += force[r] * dk
            for c in range(2):
                J[2, c] += rx * fjac[1, c] - ry * fjac[0, c]
            J[2, 2] += rx * (rx * fjac[1, 1] - ry * fjac[1, 0]) - ry * (rx * fjac[0, 1] - ry * fjac[0, 0])
            J[2, 3] += (rx * force[1] - ry * force[0]) * dk
    h_w = sys_f[b, 2]
    sp, dsp = smooth_positive(-uh, h_w)
    N = sys_f[b, 1] * sp
    dN = -sys_f[b, 1] * dsp
    mu = model[0]
    for p in range(belly.shape[0]):
        px = belly[p, 0]
        py = belly[p, 1]
        bx = ux - upsi * py
        by = uy + upsi * px
        bn = math.sqrt(bx * bx + by * by + eps * eps)
        c = mu * belly[p, 2]
        s = c * N / bn
        out[0] -= s * bx
        out[1] -= s * by
        out[2] -= px * s * by - py * s * bx
        if want_jac:
            # F = -s b: dF/db = -s (I - b b^T / bn^2), dF/duh = -c dN b / bn
            ixx = -s * (1.0 - bx * bx / (bn * bn))
            iyy = -s * (1.0 - by * by / (bn * bn))
            ixy = s * bx * by / (bn * bn)
            gx = -c * dN * bx / bn
            gy = -c * dN * by / bn
            # columns: ux -> b (1, 0), uy -> b (0, 1), upsi -> b (-py, px)
            fx = (ixx, ixy, -py * ixx + px * ixy)
            fy = (ixy, iyy, -py * ixy + px * iyy)
            for col in range(3):
                J[0, col] += fx[col]
                J[1, col] += fy[col]
                J[2, col] += px * fy[col] - py * fx[col]
            J[0, 3] += gx
            J[1, 3] += gy
            J[2, 3] += px * gy - py * gx
    out[3] += N
    w = model[1]
    L = model[2]
    out[0] /= w
    out[1] /= w
    out[2] /= L * w
    out[3] = (out[3] - w) / w
    if want_jac:
        J[3, 3] += dN
        for j in range(4):
            J[0, j] /= w
            J[1, j] /= w
            J[2, j] /= L * w
            J[3, j] /= w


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
def newton(b, x, scale_b, lo3, hi3, start, el, sys_f, belly, model, tol, iters, clamp, soften, work):
    """Damped Newton on the scaled unknowns x (4,) of system b, in place, with the exact Jacobian
    taken at every trial point (so an accepted step brings its own); returns (max-norm of the
    residual, iterations)."""
    force, u, r, rt, step = work[0, :3], work[1], work[2], work[3], work[4]
    fjac = np.empty((3, 2))
    J = np.empty((4, 4))
    Jt = np.empty((4, 4))
    for j in range(4):
        u[j] = x[j] * scale_b[j]
    system_residual(b, u, r, J, True, start, el, sys_f, belly, model, force, fjac, soften)
    n0 = _norm(r)
    m0 = _merit(r)
    k = 0
    while k < iters and n0 > tol:
        k += 1
        for i in range(4):
            rt[i] = -r[i]
            for j in range(4):
                J[i, j] *= scale_b[j]
        if not solve4(J, rt, step):
            break
        t = 1.0
        improved = False
        m1 = m0
        for _ in range(30):
            for i in range(4):
                xi = x[i] + t * step[i]
                if i < 3:
                    xi = min(max(xi, -clamp), clamp)
                else:
                    xi = min(max(xi, lo3), hi3)
                u[i] = xi * scale_b[i]
            system_residual(b, u, rt, Jt, True, start, el, sys_f, belly, model, force, fjac, soften)
            m1 = _merit(rt)
            if m1 < m0:
                improved = True
                break
            t *= 0.5
        if not improved:
            break
        for i in range(4):
            x[i] = u[i] / scale_b[i]
            r[i] = rt[i]
            for j in range(4):
                J[i, j] = Jt[i, j]
        m0 = m1
        n0 = _norm(r)
    return n0, k


@njit(cache=True)
def solve_one(b, guess, cold, start, el, sys_f, belly, model, scale, tol, iters, clamp, u_out, norm_out, iters_out):
    """System b from the initial guess (4,); if Newton cannot solve it from there (a guess can sit
    where the Jacobian is singular, e.g. a body lifted off the sand), from the cold guess (4,); if not
    from there either, by continuation from a softer regulariser (8, 4, 2 and 1 times eps) starting
    at the cold guess, each stage from the last."""
    work = np.zeros((5, 4))
    x = np.empty(4)
    x0 = np.empty(4)
    # the height's root is bracketed: above h_hi nothing touches the sand; below h_lo the belly
    # carries more than the weight plus any downward pull of the fins (|alpha_z| <= 1 per depth)
    h_hi = sys_f[b, 2]
    pull = 0.0
    for i in range(start[b], start[b + 1]):
        top = el[i, 17] - el[i, 2] + el[i, 6] + el[i, 7]
        if top > h_hi:
            h_hi = top
        pull += el[i, 16] * max(top, 0.0)
    h_lo = -2.0 * (model[1] + pull) / sys_f[b, 1] - sys_f[b, 2]
    lo3 = h_lo / scale[b, 3]
    hi3 = h_hi / scale[b, 3]
    k = 0
    n = np.inf
    for attempt in range(3):
        start_from = guess if attempt == 0 else cold
        if attempt == 1 and np.all(guess == cold):
            continue
        for j in range(4):
            x0[j] = start_from[j] / scale[b, j]
            if j < 3:
                x0[j] = min(max(x0[j], -clamp), clamp)
        x0[3] = min(max(x0[3], lo3), hi3)
        for j in range(4):
            x[j] = x0[j]
        if attempt < 2:
            n, kk = newton(b, x, scale[b], lo3, hi3, start, el, sys_f, belly, model, tol, iters, clamp, 1.0, work)
            k += kk
        else:
            soften = 8.0
            while soften >= 1.0:
                n, kk = newton(b, x, scale[b], lo3, hi3, start, el, sys_f, belly, model, tol, iters, clamp,
                               soften, work)
                k += kk
                soften *= 0.5
        if n <= tol:
            break
    for j in range(4):
        u_out[b, j] = x[j] * scale[b, j]
    norm_out[b] = n
    iters_out[b] = k


@njit(parallel=True, cache=True)
def solve_systems(start, el, sys_f, belly, model, u0, cold, scale, tol, iters, clamp, chain, u_out, norm_out,
                  iters_out):
    """Solve every system, in parallel over chains of `chain` consecutive systems (one rollout's
    sub-steps). chain = 1: each system from its guess u0; chain > 1: the first of a chain from u0,
    each later one from its predecessor's solution in scaled units (the body moves smoothly along
    a rollout). `cold` (B, 4) is the fallback guess. Chains are independent, so the result does not
    depend on the number of threads."""
    B = start.shape[0] - 1
    guess = np.empty((B, 4))
    for c in prange(B // chain):
        for b in range(c * chain, (c + 1) * chain):
            if b == c * chain:
                for j in range(4):
                    guess[b, j] = u0[b, j]
            else:
                for j in range(4):
                    guess[b, j] = u_out[b - 1, j] / scale[b - 1, j] * scale[b, j]
            solve_one(b, guess[b], cold[b], start, el, sys_f, belly, model, scale, tol, iters, clamp, u_out,
                      norm_out, iters_out)


@njit(parallel=True, cache=True)
def fin_forces(start, el, sys_f, model, is_fin, u, out):
    """Total force (B, 3) of the fin elements of each system at its solution u (B, 4)."""
    B = start.shape[0] - 1
    for b in prange(B):
        force = np.empty(3)
        fjac = np.empty((3, 2))
        out[b, 0] = 0.0
        out[b, 1] = 0.0
        out[b, 2] = 0.0
        for i in range(start[b], start[b + 1]):
            if not is_fin[i]:
                continue
            dx = el[i, 3] + u[b, 0] - u[b, 2] * el[i, 1]
            dy = el[i, 4] + u[b, 1] + u[b, 2] * el[i, 0]
            depth = immersed_depth(el[i, 17] - el[i, 2] - u[b, 3], el[i, 6], el[i, 7])[0]
            element_force(dx, dy, el[i, 5], el[i, 8], el[i, 9], el[i, 10], el[i, 11], el[i, 12], el[i, 13],
                          el[i, 14], el[i, 15], model[3], el[i, 16] * depth, sys_f[b, 0], force, fjac, False)
            out[b, 0] += force[0]
            out[b, 1] += force[1]
            out[b, 2] += force[2]


@njit(cache=True)
def assemble(mid, delta, hz, e2b, ab, fin_area, per_side, apex_pts, apex_hz, apex_e2, apex_ab, apex_area,
             zeta, surface, margin):
    """The element rows of every system (fins, then apex), keeping only elements whose lowest point
    is within `margin` of the surface: (start (B+1,), el (M, 18), is_fin (M,)).

    mid, delta (B, Ef, 3), hz (B, Ef, 2), e2b (B, 2, 2) and ab (B, 2, 6) per fin; apex_hz (na,);
    zeta and surface (B, Ef + na), broadcast views allowed."""
    B, Ef = hz.shape[0], hz.shape[1]
    na = apex_pts.shape[0]
    count = np.zeros(B + 1, dtype=np.int64)
    for b in prange(B):
        n = 0
        for e in range(Ef):
            if mid[b, e, 2] - hz[b, e, 0] - hz[b, e, 1] < surface[b, e] + margin:
                n += 1
        for a in range(na):
            if apex_pts[a, 2] - apex_hz[a] < surface[b, Ef + a] + margin:
                n += 1
        count[b + 1] = n
    start = np.cumsum(count)
    M = start[B]
    el = np.empty((M, 18))
    is_fin = np.empty(M, dtype=np.bool_)
    for b in prange(B):
        i = start[b]
        for e in range(Ef):
            if mid[b, e, 2] - hz[b, e, 0] - hz[b, e, 1] < surface[b, e] + margin:
                side = e // per_side
                for k in range(3):
                    el[i, k] = mid[b, e, k]
                    el[i, 3 + k] = delta[b, e, k]
                el[i, 6] = hz[b, e, 0]
                el[i, 7] = hz[b, e, 1]
                el[i, 8] = e2b[b, side, 0]
                el[i, 9] = e2b[b, side, 1]
                for k in range(6):
                    el[i, 10 + k] = ab[b, side, k]
                el[i, 16] = zeta[b, e] * fin_area[e]
                el[i, 17] = surface[b, e]
                is_fin[i] = True
                i += 1
        for a in range(na):
            if apex_pts[a, 2] - apex_hz[a] < surface[b, Ef + a] + margin:
                for k in range(3):
                    el[i, k] = apex_pts[a, k]
                    el[i, 3 + k] = 0.0
                el[i, 6] = apex_hz[a]
                el[i, 7] = 0.0
                el[i, 8] = apex_e2[0]
                el[i, 9] = apex_e2[1]
                for k in range(6):
                    el[i, 10 + k] = apex_ab[k]
                el[i, 16] = zeta[b, Ef + a] * apex_area[a]
                el[i, 17] = surface[b, Ef + a]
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
    half-extents Hz (H, S, 2, E, 2) of each element across its span and across its chord.
    Chain: shoulder + Rb (joint + Rf frame local); the right side is the mirror image (y -> -y) of
    the left chain at its own angles. Displacement: the chain's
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
                    Hz[h, s, side, e, 0] = 0.5 * span_z * size[e, 0]
                    Hz[h, s, side, e, 1] = 0.5 * chord_z * size[e, 1]


@njit(cache=True)
def disturbance(xy, depth, segment, cell, out):
    """out (H, S, E) = 1 where an element is in ground stirred in an earlier joint segment, else 0.
    xy (H, S, E, 2) world positions, depth (H, S, E) below the surface, segment (S,) the joint
    segment of each sub-step; each rollout's path is rasterised on square cells of side `cell`,
    each cell keeping the first segment in which an element was in the sand there."""
    H, S, E = depth.shape
    never = np.iinfo(np.int64).max
    for h in prange(H):
        i_lo, i_hi, j_lo, j_hi = np.inf, -np.inf, np.inf, -np.inf
        for s in range(S):
            for e in range(E):
                i = math.floor(xy[h, s, e, 0] / cell)
                j = math.floor(xy[h, s, e, 1] / cell)
                i_lo, i_hi, j_lo, j_hi = min(i_lo, i), max(i_hi, i), min(j_lo, j), max(j_hi, j)
        ni, nj = int(i_hi - i_lo) + 1, int(j_hi - j_lo) + 1
        first = np.full((ni, nj), never, dtype=np.int64)
        for s in range(S):
            for e in range(E):
                if depth[h, s, e] > 0.0:
                    i = int(math.floor(xy[h, s, e, 0] / cell) - i_lo)
                    j = int(math.floor(xy[h, s, e, 1] / cell) - j_lo)
                    first[i, j] = min(first[i, j], segment[s])
        for s in range(S):
            for e in range(E):
                i = int(math.floor(xy[h, s, e, 0] / cell) - i_lo)
                j = int(math.floor(xy[h, s, e, 1] / cell) - j_lo)
                out[h, s, e] = 1.0 if first[i, j] < segment[s] else 0.0


@njit(cache=True)
def world_points(pose, mid, apex, out):
    """World (x, y) of every element along the body path into out (H, S, Ef + na, 2): fin elements
    mid (H * S, Ef, 3) then the apex points (na, 3), in the body frame at the pose halfway through
    each sub-step (pose (H, S + 1, 3): x, y, yaw after each sub-step)."""
    H, S = pose.shape[0], pose.shape[1] - 1
    Ef, na = mid.shape[1], apex.shape[0]
    for h in prange(H):
        for s in range(S):
            x = 0.5 * (pose[h, s, 0] + pose[h, s + 1, 0])
            y = 0.5 * (pose[h, s, 1] + pose[h, s + 1, 1])
            yaw = 0.5 * (pose[h, s, 2] + pose[h, s + 1, 2])
            c, sn = math.cos(yaw), math.sin(yaw)
            b = h * S + s
            for e in range(Ef + na):
                px = mid[b, e, 0] if e < Ef else apex[e - Ef, 0]
                py = mid[b, e, 1] if e < Ef else apex[e - Ef, 1]
                out[h, s, e, 0] = x + c * px - sn * py
                out[h, s, e, 1] = y + sn * px + c * py
