"""The compiled core of the simulator (numba): the RFT element law with its exact derivative, and the
march of every rollout through its sub-steps, rollouts in parallel.

All compiled code that calls other compiled code lives in this one file, so numba's on-disk cache,
which watches only the file a function is defined in, is never stale.

Each sub-step solves one force balance for the unknowns
    X = (dx, dy, dyaw, h, droll, dpitch | dq_fin_left, dq_fin_right, dq_base_left, dq_base_right
         | a_left (m), a_right (m)):
the body's planar increment, its height and the increments of its roll and pitch, the joint
increments the servos achieve, and the fins' bending amplitudes (m Ritz modes per fin). Equations:
the three forces and the three moments on the body about its origin (fins, apex, hull rim, belly
support and friction, the weight at the centre of mass); per joint, servo torque + the medium's
generalised force on the joint = 0 (a quasi-static joint); per mode, K a = the medium's generalised
force on the mode. The planar body (model 2) pins roll and pitch at zero and lumps the belly's support.
Newton with the exact Jacobian of these residuals. The element law follows Li, Zhang & Goldman
(Science 2013) with the sideways projection of Treers, Cao & Stuart (RA-L 2021), regularised by
|v| / sqrt(|v|^2 + v_eps^2). Units: cm, N, rad, s.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# the element law may reorder sums and use reciprocals, never assume away NaN or infinity
FAST = {"contract", "arcp", "reassoc", "nsz"}

# scalar parameters of a simulation, one array (`par`) -------------------------------------------
P_WEIGHT, P_LENGTH, P_SINK, P_DT, P_TAU, P_W0, P_MARGIN, P_BAND = 0, 1, 2, 3, 4, 5, 6, 7
P_ISTALL, P_VOLT, P_MU, P_EPS, P_ALPHA1, P_TOL, P_BELLY_K, P_BELLY_W = 8, 9, 10, 11, 12, 13, 14, 15
P_KAPPA, P_COH_KEEP, P_CELL, P_ORIGIN, P_MARGIN_Z, P_SMOOTH_Z, P_ZETA0, P_COHESION = 16, 17, 18, 19, 20, 21, 22, 23
P_FIELD_ORIGIN, P_FIELD_CELL, P_GRADE, P_BELLY_C = 24, 25, 26, 27
# the six-degree-of-freedom body: the centre of mass (body frame, 3), the body model (0 planar,
# 1 rigid6), a diagnostic scale of the medium's force on the fins alone
P_COM, P_BODY, P_FIN_SCALE = 28, 31, 32
# set per sub-step: the centre of mass in the level frame (at the last attitude, 3), cos and sin of the
# pitch, the height at the sub-step's start
P_COM_L, P_COS_PITCH, P_SIN_PITCH, P_UH_LAST = 33, 36, 37, 38
N_PAR = 39
# flags (`flags`, int64): servo model on, number of modes per fin, heterogeneous ground, granular memory,
# Newton iterations, sub-steps per control step, memory grid cells per side, pre-disturbed start steps
F_SERVO, F_MODES, F_HETERO, F_MEMORY, F_ITERS, F_SUB, F_NCELL, F_PRESTIR = 0, 1, 2, 3, 4, 5, 6, 7
N_FLAGS = 8
# element rows of one system: midpoint (3), predicted displacement (3), vertical half-extents (2), e2 (2),
# tilt terms (6), zeta area, cohesion area, surface, side (-1: apex, -2: hull rim), its index on its fin (or hull),
# then 3 x (2 + m) columns of d position / d (q_fin, q_base, a_1..a_m) of the element's own side
C_PM, C_DP, C_HZ, C_E2, C_AB, C_KA, C_KC, C_SURF, C_SIDE, C_ELEM, C_G = 0, 3, 6, 8, 10, 16, 17, 18, 19, 20, 21
MAX_MODES = 3
NB = 6  # body unknowns: dx, dy, dyaw, h, droll, dpitch
J0 = NB  # the four joints' unknowns start here
M0 = NB + 4  # the fins' modes start here
APEX, RIM = -1, -2  # the side of a hull element
# hull rows (body frame): point (3), area, two half-extent vectors in its plane (3 + 3), unit normal (3), kind
H_P, H_AREA, H_W1, H_W2, H_N, H_KIND = 0, 3, 4, 7, 10, 13
N_HULL = 14
# belly rows: x, y, share of the belly (planar); then, assembled per sub-step for the rigid body, the
# point's height, zeta area, cohesion area, surface, and the half-extents of its depth over its area
B_X, B_Y, B_SHARE, B_Z, B_KA, B_KC, B_SURF, B_W1, B_W2 = 0, 1, 2, 3, 4, 5, 6, 7, 8
N_BELLY = 9
JOINT_SCALE = 1e-2  # rad: the smallest unit of the joint increments (and their residuals)
CONTINUATION_ITERS = 8  # Newton iterations per stage of the regulariser continuation
RELAX_ITERS = 400  # pseudo-time steps of the overdamped relaxation where Newton found no balance
LM_ITERS = 200  # Levenberg-Marquardt iterations where Newton found no balance
LOAD_STAGES = 4  # stages of the continuation in the fins' load
MAX_STEP = 8.0  # a Newton step moves no unknown by more than this many units
# the rigid body's height and tilt change every element's depth at once: a shorter step stays nearer
# the balance's basin, and its line search interpolates the merit (Dennis & Schnabel, Numerical
# Methods for Unconstrained Optimization and Nonlinear Equations, 1983, sec. 6.3.2) instead of halving
MAX_STEP_RIGID = 2.4
LIFT_SHARE = 0.3  # the rigid body's height in units of this share of the fins' largest motion in the sub-step
N_STARTS = 4  # Newton's starts: the guess, the cold guess, the anchored one, the guess fallen level
SETTLE_PASSES = 6  # balances with the joints held that bring the rigid body to rest before it moves
MAX_TILT = 1.2  # rad: the body's roll and pitch are sought within +-69 deg
MAX_LOAD = 3.0  # a servo's load is sought within +-3 stall torques (beyond 1 it is back-driven)
N_COL = C_G + 3 * (2 + MAX_MODES)


# the element law ----------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def f23_exact(x):
    """Scaling of the in-plane force with |v23| (Treers et al. 2021): 0 at 0, 1 at 1."""
    x = min(max(x, 0.0), 1.0)
    return 1.9939 * (math.atanh(1.6115 * x - 0.9737) + math.atanh(0.9737)) / 5.8108


@njit(cache=True, error_model="numpy")
def f1_exact(x):
    """Scaling of the edgewise drag with |v1| (Treers et al. 2021): 0 at 0, 1 at 1."""
    x = min(max(x, 0.0), 1.0)
    return 0.4409 * (math.tanh(3.6226 * x - 1.6091) + math.tanh(1.6091)) / 0.8323


TABLE_N = 1024  # f23 and f1 tabulated on [0, 1]; linear interpolation is within 1e-4 of the fits
_GRID = np.linspace(0.0, 1.0, TABLE_N + 1)
F23_TABLE = np.array([f23_exact(x) for x in _GRID])
F1_TABLE = np.array([f1_exact(x) for x in _GRID])


@njit(cache=True, fastmath=FAST, error_model="numpy")
def _lookup(table, x):
    """(value, slope) of the piecewise-linear table at x in [0, 1] (clamped)."""
    x = min(max(x, 0.0), 1.0) * TABLE_N
    i = min(int(x), TABLE_N - 1)
    f = x - i
    return table[i] * (1.0 - f) + table[i + 1] * f, (table[i + 1] - table[i]) * TABLE_N


@njit(cache=True, fastmath=FAST, error_model="numpy")
def element_force(dx, dy, dz, e2x, e2y, a0, a1, a2, a3, a4, a5, alpha1, k, eps, out, jac, want_jac):
    """Force on one plate element displaced by d = (dx, dy, dz), into out (3,), z up:
        F = k reg [f23(|v23|) (-alpha_x e2 + alpha_z z) - f1(|v1|) alpha_1 sgn(v1) e1],
    k = zeta |z| area, reg = |d| / sqrt(|d|^2 + eps^2); e2 the horizontal projection of the normal
    flipped along the motion, e1 = e2 x z, v = d / |d| split into v1 (along e1) and v23 (Treers 2021).
    With want_jac, jac (3, 3) receives dF / dd, the exact derivative of this law (the tables' slopes
    included). A horizontal plate (e2 = 0) has e2 along the motion.

    At rest (d = 0) the law has a cone point: F grows as |d| / eps in every direction, differently
    per direction, and has no derivative. There jac is the central secant over a step far below
    eps, the stiffness a body starting from rest feels."""
    _element_law(dx, dy, dz, e2x, e2y, a0, a1, a2, a3, a4, a5, alpha1, k, eps, out, jac, want_jac)
    if want_jac and dx == 0.0 and dy == 0.0 and dz == 0.0 and k > 0.0:
        h = max(1e-6 * eps, 1e-12)
        for j in range(3):
            sx = h if j == 0 else 0.0
            sy = h if j == 1 else 0.0
            sz = h if j == 2 else 0.0
            _element_law(sx, sy, sz, e2x, e2y, a0, a1, a2, a3, a4, a5, alpha1, k, eps, out, jac, False)
            for r in range(3):
                jac[r, j] = out[r]
            _element_law(-sx, -sy, -sz, e2x, e2y, a0, a1, a2, a3, a4, a5, alpha1, k, eps, out, jac, False)
            for r in range(3):
                jac[r, j] = (jac[r, j] - out[r]) / (2.0 * h)
        for r in range(3):
            out[r] = 0.0


@njit(cache=True, fastmath=FAST, error_model="numpy")
def _element_law(dx, dy, dz, e2x, e2y, a0, a1, a2, a3, a4, a5, alpha1, k, eps, out, jac, want_jac):
    """element_force away from rest, where the law is differentiable."""
    for i in range(3):
        out[i] = 0.0
        if want_jac:
            for j in range(3):
                jac[i, j] = 0.0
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
            for j in range(3):
                vj = vx if j == 0 else (vy if j == 1 else vz)
                dvx = ((1.0 if j == 0 else 0.0) - vx * vj) / dn
                dvy = ((1.0 if j == 1 else 0.0) - vy * vj) / dn
                dvz = ((1.0 if j == 2 else 0.0) - vz * vj) / dn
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
    for j in range(3):
        vj = vx if j == 0 else (vy if j == 1 else vz)
        dvx = ((1.0 if j == 0 else 0.0) - vx * vj) / dn
        dvy = ((1.0 if j == 1 else 0.0) - vy * vj) / dn
        dvz = ((1.0 if j == 2 else 0.0) - vz * vj) / dn
        dvh = s * (e2x * dvx + e2y * dvy)
        dv1 = e2y * dvx - e2x * dvy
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


@njit(cache=True, error_model="numpy")
def plate_forces(d, e2, ab, alpha1, k, eps, out):
    """Forces (N, 3) into out of N plate elements displaced by d (N, 3) (rft.plate_force)."""
    f = np.empty(3)
    jac = np.empty((3, 3))
    for i in range(d.shape[0]):
        element_force(d[i, 0], d[i, 1], d[i, 2], e2[i, 0], e2[i, 1], ab[i, 0], ab[i, 1], ab[i, 2], ab[i, 3],
                      ab[i, 4], ab[i, 5], alpha1, k[i], eps, f, jac, False)
        out[i, 0] = f[0]
        out[i, 1] = f[1]
        out[i, 2] = f[2]


@njit(cache=True, error_model="numpy")
def tilt_terms(coef, nx, ny, nz, out):
    """(e2x, e2y) of a plate with unit normal n, and into out (6,) the terms with
    alpha_z = a0 + a1 sin g + a2 s cos g, alpha_x = a3 cos g + s (a4 sin g + a5) of the 9-term fit
    `coef` (rft.tilt_terms, rft.plate_angles): e2 is the horizontal projection of the normal (zero for
    a horizontal plate), beta the tilt in the (e2, z) plane with the end ahead raised."""
    nh = math.sqrt(nx * nx + ny * ny)
    e2x, e2y, n2 = 0.0, 0.0, 0.0
    if nh >= 1e-9:
        e2x, e2y, n2 = nx / nh, ny / nh, nh
    th, tz = nz, -n2
    if th < 0.0:
        th, tz = -th, -tz
    tl = max(math.sqrt(th * th + tz * tz), 1e-30)
    cb, sb = th / tl, tz / tl
    c2b, s2b = cb * cb - sb * sb, 2.0 * sb * cb
    out[0] = coef[0] + coef[1] * c2b
    out[1] = (coef[2] + coef[4]) * c2b + coef[3]
    out[2] = (coef[2] - coef[4]) * s2b
    out[3] = (coef[5] + coef[7]) * c2b + coef[6]
    out[4] = (coef[7] - coef[5]) * s2b
    out[5] = coef[8] * s2b
    return e2x, e2y


# immersion ----------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def _ramp(x, order):
    """max(0, x)^order / order! and its derivative."""
    if x <= 0.0:
        return 0.0, 0.0
    if order == 2:
        return 0.5 * x * x, x
    return x * x * x / 6.0, 0.5 * x * x


@njit(cache=True, fastmath=FAST, error_model="numpy")
def _box_of_ramps(d, w1, w2, order):
    """(mean of _ramp(d + u1 + u2, order) for u1, u2 uniform on [-w1, w1] x [-w2, w2], its derivative
    in d): the second difference of the next ramp over the box, divided by its area."""
    a, da = _ramp(d + w1 + w2, order)
    b, db = _ramp(d + w1 - w2, order)
    c, dc = _ramp(d - w1 + w2, order)
    e, de = _ramp(d - w1 - w2, order)
    n = 4.0 * w1 * w2
    return (a - b - c + e) / n, (da - db - dc + de) / n


@njit(cache=True, fastmath=FAST, error_model="numpy")
def immersed_depth(d, w1, w2):
    """(mean depth below the surface, its derivative in d) of a plate element whose depth varies
    linearly over it: d at the centre, +-w1 across one side and +-w2 across the other, i.e. the mean
    of max(0, d + u1 + u2) for independent uniform u1 on [-w1, w1] and u2 on [-w2, w2]."""
    if w1 < w2:
        w1, w2 = w2, w1
    if w2 <= 1e-3 * w1:  # one side dominates: the uniform spread over w1 alone
        if d >= w1:
            return d, 1.0
        if d <= -w1:
            return 0.0, 0.0
        return (d + w1) * (d + w1) / (4.0 * w1), (d + w1) / (2.0 * w1)
    if d >= w1 + w2:
        return d, 1.0
    if d <= -w1 - w2:
        return 0.0, 0.0
    return _box_of_ramps(d, w1, w2, 3)


@njit(cache=True, fastmath=FAST, error_model="numpy")
def immersed_fraction(d, w1, w2):
    """(share of the element's area below the surface, its derivative in d), same element as
    immersed_depth: the mean of the step H(d + u1 + u2)."""
    if w1 < w2:
        w1, w2 = w2, w1
    if w2 <= 1e-3 * w1:
        if d >= w1:
            return 1.0, 0.0
        if d <= -w1:
            return 0.0, 0.0
        return (d + w1) / (2.0 * w1), 1.0 / (2.0 * w1)
    if d >= w1 + w2:
        return 1.0, 0.0
    if d <= -w1 - w2:
        return 0.0, 0.0
    return _box_of_ramps(d, w1, w2, 2)


@njit(cache=True, error_model="numpy")
def smooth_positive(d, w):
    """(mean of max(0, x) for x uniform on [d - w, d + w], its derivative in d): max(0, d) with its
    kink rounded off."""
    if d >= w:
        return d, 1.0
    if d <= -w:
        return 0.0, 0.0
    return (d + w) * (d + w) / (4.0 * w), (d + w) / (2.0 * w)


# the servo ----------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def servo_increment(e0, L, h, w0, margin, band):
    """How far a servo turns in time h: the exact solution of its quasi-static joint,
        d theta / dt = w0 (u(e) - L),  e = command - theta,
    from error e0, under a constant load L (the torque the joint must supply over the stall torque),
    with the controller u(e) = clip((|e| - margin) / band, 0, 1) sgn(e) (`learning.sim.servo`).
    u is piecewise linear in five regions (saturated -, proportional -, dead band, proportional +,
    saturated +): the error drifts at a constant rate where u is constant and relaxes exponentially
    (time constant band / w0) where it is proportional, region after region until h is spent."""
    bounds = (-margin - band, -margin, margin, margin + band)
    e = e0
    t = h
    if e < bounds[0]:
        region = 0
    elif e < bounds[1]:
        region = 1
    elif e <= bounds[2]:
        region = 2
    elif e <= bounds[3]:
        region = 3
    else:
        region = 4
    for _ in range(12):
        if t <= 0.0:
            break
        if region == 1 or region == 3:
            sg = 1.0 if region == 3 else -1.0
            es = sg * margin + L * band  # where the proportional drive would balance the load
            lo, hi = bounds[region - 1], bounds[region]
            decay = math.exp(-w0 * t / band)
            if lo <= es <= hi or e == es:
                e = es + (e - es) * decay
                break
            edge = hi if es > e else lo
            tc = band / w0 * math.log((e - es) / (edge - es))
            if tc >= t:
                e = es + (e - es) * decay
                break
            e = edge
            t -= tc
            region += 1 if es > e or edge == hi else -1
            continue
        u = -1.0 if region == 0 else (1.0 if region == 4 else 0.0)
        rate = -w0 * (u - L)  # d e / dt
        if rate == 0.0:
            break
        if rate > 0.0:
            if region == 4:
                e += rate * t
                break
            edge = bounds[region]
        else:
            if region == 0:
                e += rate * t
                break
            edge = bounds[region - 1]
        tc = (edge - e) / rate
        if tc >= t:
            e += rate * t
            break
        e = edge
        t -= tc
        region += 1 if rate > 0.0 else -1
    return e0 - e


@njit(cache=True, error_model="numpy")
def servo_step(e0, L, h, w0, margin, band):
    """(increment, d increment / d L) of servo_increment; the derivative by a central difference."""
    d = servo_increment(e0, L, h, w0, margin, band)
    s = 1e-7
    dp = servo_increment(e0, L + s, h, w0, margin, band)
    dm = servo_increment(e0, L - s, h, w0, margin, band)
    return d, (dp - dm) / (2.0 * s)


# small linear algebra -----------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def solve_dense(A, b, x, n, M):
    """x[:n] = A[:n, :n]^-1 b[:n] by Gaussian elimination with partial pivoting, M (n, n + 1)
    scratch; False if singular."""
    for i in range(n):
        for j in range(n):
            M[i, j] = A[i, j]
        M[i, n] = b[i]
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(M[r, c]) > abs(M[p, c]):
                p = r
        if abs(M[p, c]) < 1e-300:
            return False
        if p != c:
            for j in range(n + 1):
                t = M[c, j]
                M[c, j] = M[p, j]
                M[p, j] = t
        for r in range(c + 1, n):
            f = M[r, c] / M[c, c]
            if f != 0.0:
                for j in range(c, n + 1):
                    M[r, j] -= f * M[c, j]
    for i in range(n - 1, -1, -1):
        s = M[i, n]
        for j in range(i + 1, n):
            s -= M[i, j] * x[j]
        x[i] = s / M[i, i]
    return True


@njit(cache=True, error_model="numpy")
def _rotation(ax, ay, az, theta, R):
    """R = I + sin(theta) K + (1 - cos(theta)) K^2 for the unit axis a (Rodrigues), into R (3, 3)."""
    s, c = math.sin(theta), 1.0 - math.cos(theta)
    R[0, 0] = 1.0 - c * (ay * ay + az * az)
    R[0, 1] = -s * az + c * ax * ay
    R[0, 2] = s * ay + c * ax * az
    R[1, 0] = s * az + c * ax * ay
    R[1, 1] = 1.0 - c * (ax * ax + az * az)
    R[1, 2] = -s * ax + c * ay * az
    R[2, 0] = -s * ay + c * ax * az
    R[2, 1] = s * ax + c * ay * az
    R[2, 2] = 1.0 - c * (ax * ax + ay * ay)


@njit(cache=True, error_model="numpy")
def bilinear(field, h, origin, cell, x, y):
    """Bilinear value of field[h] (n, n) at world (x, y); points off the grid take its edge value."""
    n = field.shape[1]
    gx = min(max((x - origin) / cell, 0.0), n - 1.000001)
    gy = min(max((y - origin) / cell, 0.0), n - 1.000001)
    i, j = int(gx), int(gy)
    fx, fy = gx - i, gy - j
    return (field[h, i, j] * (1 - fx) * (1 - fy) + field[h, i + 1, j] * fx * (1 - fy)
            + field[h, i, j + 1] * (1 - fx) * fy + field[h, i + 1, j + 1] * fx * fy)


# fin kinematics -----------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def limb_frame(geo, q_fin, q_base, F, Rb, Rf):
    """The limb's frame at joint angles (q_fin, q_base), into F (15,): the fin frame's axes in the body
    frame, columns span, chord, normal (Rb Rf frame, 9 values row-major), the fin joint's offset from
    the shoulder (Rb joint, 3) and the fin axis (Rb a_fin, 3), all of the left chain.
    geo: shoulder (3), fin-joint offset (3), base axis (3), fin axis (3), fin frame (3 x 3, row-major,
    columns = fin x, y, z). Rb, Rf (3, 3) are scratch."""
    _rotation(geo[6], geo[7], geo[8], q_base, Rb)
    _rotation(geo[9], geo[10], geo[11], q_fin, Rf)
    for i in range(3):
        for j in range(3):
            rr = 0.0
            for k in range(3):
                rr += (Rb[i, 0] * Rf[0, k] + Rb[i, 1] * Rf[1, k] + Rb[i, 2] * Rf[2, k]) * geo[12 + 3 * k + j]
            F[3 * i + j] = rr
        F[9 + i] = Rb[i, 0] * geo[3] + Rb[i, 1] * geo[4] + Rb[i, 2] * geo[5]
        F[12 + i] = Rb[i, 0] * geo[9] + Rb[i, 1] * geo[10] + Rb[i, 2] * geo[11]


@njit(cache=True, error_model="numpy")
def limb(geo, F, side, loc, a, m, psi, dpsi, p, n, G):
    """One fin element in its limb's frame F (limb_frame), bent by amplitudes a (m,): its position p
    (3), unit normal n (3) and the columns G (3, 2 + m) of dp / d(q_fin, q_base, a_1..m), in the body
    frame (the right side mirrors the left chain, y -> -y). loc (2) is the element in the fin frame,
    psi/dpsi (m) its mode shapes and their span slopes; the fin bends along its normal.
    p = shoulder + Rb joint + Rb Rf frame l; dp/dq_fin = (Rb a_fin) x (Rb Rf frame l);
    dp/dq_base = a_base x (p - shoulder); dp/da_k = psi_k (Rb Rf frame z)."""
    w = 0.0
    slope = 0.0
    for k in range(m):
        w += a[k] * psi[k]
        slope += a[k] * dpsi[k]
    inv = 1.0 / math.sqrt(1.0 + slope * slope)
    mirror = -1.0 if side == 1 else 1.0
    r0 = F[0] * loc[0] + F[1] * loc[1] + F[2] * w
    r1 = F[3] * loc[0] + F[4] * loc[1] + F[5] * w
    r2 = F[6] * loc[0] + F[7] * loc[1] + F[8] * w
    w0, w1, w2 = F[9] + r0, F[10] + r1, F[11] + r2  # p - shoulder
    p[0] = geo[0] + w0
    p[1] = mirror * (geo[1] + w1)
    p[2] = geo[2] + w2
    G[0, 0] = F[13] * r2 - F[14] * r1
    G[1, 0] = mirror * (F[14] * r0 - F[12] * r2)
    G[2, 0] = F[12] * r1 - F[13] * r0
    G[0, 1] = geo[7] * w2 - geo[8] * w1
    G[1, 1] = mirror * (geo[8] * w0 - geo[6] * w2)
    G[2, 1] = geo[6] * w1 - geo[7] * w0
    n[0] = (F[2] - F[0] * slope) * inv
    n[1] = mirror * (F[5] - F[3] * slope) * inv
    n[2] = (F[8] - F[6] * slope) * inv
    for k in range(m):
        G[0, 2 + k] = F[2] * psi[k]
        G[1, 2 + k] = mirror * F[5] * psi[k]
        G[2, 2 + k] = F[8] * psi[k]


# one system: residual and Jacobian ----------------------------------------------------------------
DF_COLS = NB + 2 + MAX_MODES  # dF's columns: the body's unknowns, then one side's joints and modes


@njit(cache=True, fastmath=FAST, error_model="numpy")
def _gate(ndot, eps):
    """(g, dg / d ndot) of the leading-surface rule, g = 1/2 (1 + ndot / sqrt(ndot^2 + eps^2)): a rim
    face resists only when it moves into the grains (outward normal . displacement > 0)."""
    q = math.sqrt(ndot * ndot + eps * eps)
    return 0.5 * (1.0 + ndot / q), 0.5 * eps * eps / (q * q * q)


@njit(cache=True, fastmath=FAST, error_model="numpy")
def _body_motion(X, rx, ry, rz, cp, sp, uh_last, rigid):
    """The displacement (dx, dy, dz) of a point r of the body over the sub-step: the planar increment
    and yaw; for the rigid body also its rise and its tilt, a small rotation about the body origin by
    droll about the pitched x axis (cos pitch, 0, -sin pitch) and dpitch about y."""
    dx = X[0] - X[2] * ry
    dy = X[1] + X[2] * rx
    if not rigid:
        return dx, dy, 0.0
    wx, wy, wz = X[4] * cp, X[5], -X[4] * sp
    return dx + wy * rz - wz * ry, dy + wz * rx - wx * rz, X[3] - uh_last + wx * ry - wy * rx


@njit(cache=True, fastmath=FAST, error_model="numpy")
def residual(X, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, soften, want_jac, r, J, f, jf, dF, cols):
    """Residual r (nu,) of the sub-step's balance at X and, with want_jac, its Jacobian J (nu, nu).

    X: body (dx, dy, dyaw, h, droll, dpitch), then per joint the torque it supplies over its stall
    torque (with the servo model: the joint turns by servo_increment under that load) or its increment
    (without), then the fins' bending increments. Rows: force x, y, yaw moment, force z, roll and pitch
    moments about the body origin, the joints', the modes'. el (ne, N_COL) the element rows, in the
    level frame (yawed with the body, at its last attitude); belly (P, N_BELLY) the belly's rows;
    cmd_err (4): the command minus the joint angles at the sub-step's start (with the servo model) or
    the prescribed increments (without); a0 (2 m) the bending amplitudes at the start; scale_r (nu)
    the residuals' units (weight, length x weight, stall torque); soften multiplies the regulariser
    (continuation). The rigid body moves every element with it: its planar increment, its rise
    h - h_last and its tilt, a small rotation about the body origin (`_body_motion`), so an element's
    depth is z + h + cos(pitch) y droll - x dpitch and its displacement through the grains the body's
    motion plus the joints'. The planar body (model 2) pins droll = dpitch = 0, lumps the belly's
    support, and its height is static: it changes depths but moves no element through the grains.
    f (3), jf (3, 3), dF (3, DF_COLS), cols (nu + 20) are scratch."""
    for i in range(nu):
        r[i] = 0.0
        if want_jac:
            for j in range(nu):
                J[i, j] = 0.0
    ux, uy, upsi, uh, uro, upi = X[0], X[1], X[2], X[3], X[4], X[5]
    rigid = par[P_BODY] > 0.5
    cp = par[P_COS_PITCH]
    eps = par[P_EPS] * soften
    alpha1 = par[P_ALPHA1]
    dt = par[P_DT]
    tau = par[P_TAU]
    nloc = NB + 2 + m
    jinc = NB + 2 + MAX_MODES  # cols[jinc + j]: joint j's increment, cols[jinc + 4 + j]: its derivative
    for j in range(4):
        if tau > 0.0:
            d, dl = servo_step(cmd_err[j], X[J0 + j], dt, par[P_W0], par[P_MARGIN], par[P_BAND])
        else:
            d, dl = X[J0 + j], 1.0
        cols[jinc + j] = d
        cols[jinc + 4 + j] = dl
    sp = par[P_SIN_PITCH]
    for i in range(ne):
        side = int(el[i, C_SIDE])
        rx = el[i, C_PM]
        ry = el[i, C_PM + 1]
        rz = el[i, C_PM + 2]
        dx, dy, dz = _body_motion(X, rx, ry, rz, cp, sp, par[P_UH_LAST], rigid)
        jz = 0.0  # the joints' and the bending's part of dz
        if side >= 0:
            cols[NB] = J0 + side  # q_fin of this side
            cols[NB + 1] = J0 + 2 + side  # q_base
            for k in range(m):
                cols[NB + 2 + k] = M0 + side * m + k
            for c in range(2 + m):
                xc = cols[jinc + side + 2 * c] if c < 2 else X[int(cols[NB + c])]
                dx += el[i, C_G + c] * xc
                dy += el[i, C_G + (2 + m) + c] * xc
                jz += el[i, C_G + 2 * (2 + m) + c] * xc
        dz += jz
        zmid = rz + 0.5 * (jz - el[i, C_DP + 2])
        dc = el[i, C_SURF] - zmid - uh
        if rigid:
            dc += -cp * ry * uro + rx * upi
        w1, w2 = el[i, C_HZ], el[i, C_HZ + 1]
        depth, slope = immersed_depth(dc, w1, w2)
        kc = el[i, C_KC]
        frac, dfrac = 0.0, 0.0
        if kc > 0.0:
            frac, dfrac = immersed_fraction(dc, w1, w2)
        k = el[i, C_KA] * depth + kc * frac
        if k <= 0.0:
            continue
        fs = par[P_FIN_SCALE] if side >= 0 else 1.0
        k *= fs
        if k <= 0.0:  # the fins unloaded (settling)
            continue
        element_force(dx, dy, dz, el[i, C_E2], el[i, C_E2 + 1], el[i, C_AB], el[i, C_AB + 1], el[i, C_AB + 2],
                      el[i, C_AB + 3], el[i, C_AB + 4], el[i, C_AB + 5], alpha1, k, eps, f, jf, want_jac)
        if side == RIM:  # the leading-surface rule on the hull's rim (e2 its outward normal)
            g, gp = _gate(el[i, C_E2] * dx + el[i, C_E2 + 1] * dy, eps)
            for row in range(3):
                if want_jac:
                    jf[row, 0] = g * jf[row, 0] + f[row] * gp * el[i, C_E2]
                    jf[row, 1] = g * jf[row, 1] + f[row] * gp * el[i, C_E2 + 1]
                    jf[row, 2] = g * jf[row, 2]
                f[row] *= g
        r[0] += f[0]
        r[1] += f[1]
        r[2] += rx * f[1] - ry * f[0]
        r[3] += f[2]
        if rigid:
            r[4] += ry * f[2] - rz * f[1]
            r[5] += rz * f[0] - rx * f[2]
        if side >= 0:
            for c in range(2 + m):
                g = el[i, C_G + c] * f[0] + el[i, C_G + (2 + m) + c] * f[1] + el[i, C_G + 2 * (2 + m) + c] * f[2]
                r[int(cols[NB + c])] += g
        if not want_jac:
            continue
        # dF / dX over the element's columns: body (ux, uy, upsi, uh, uroll, upitch), then its side's
        # joints and modes
        dkd = (el[i, C_KA] * slope + kc * dfrac) * fs / k  # d ln k / d depth
        for row in range(3):
            dF[row, 0] = jf[row, 0]
            dF[row, 1] = jf[row, 1]
            dF[row, 2] = -ry * jf[row, 0] + rx * jf[row, 1]
            dF[row, 3] = -f[row] * dkd
            dF[row, 4] = 0.0
            dF[row, 5] = 0.0
            if rigid:  # the body's height and tilt move the element, and change its depth
                dF[row, 3] += jf[row, 2]
                dF[row, 4] = (jf[row, 0] * sp * ry - jf[row, 1] * (sp * rx + cp * rz) + jf[row, 2] * cp * ry
                              - f[row] * dkd * cp * ry)
                dF[row, 5] = jf[row, 0] * rz - jf[row, 2] * rx + f[row] * dkd * rx
        if side >= 0:
            for c in range(2 + m):
                gx = el[i, C_G + c]
                gy = el[i, C_G + (2 + m) + c]
                gz = el[i, C_G + 2 * (2 + m) + c]
                chain = cols[jinc + 4 + side + 2 * c] if c < 2 else 1.0
                for row in range(3):
                    dF[row, NB + c] = (jf[row, 0] * gx + jf[row, 1] * gy + jf[row, 2] * gz
                                       - 0.5 * gz * f[row] * dkd) * chain
        ncol = NB if side < 0 else nloc
        for c in range(ncol):
            col = c if c < NB else int(cols[c])
            J[0, col] += dF[0, c]
            J[1, col] += dF[1, c]
            J[2, col] += rx * dF[1, c] - ry * dF[0, c]
            J[3, col] += dF[2, c]
            if rigid:
                J[4, col] += ry * dF[2, c] - rz * dF[1, c]
                J[5, col] += rz * dF[0, c] - rx * dF[2, c]
            if side >= 0:
                for cc in range(2 + m):
                    row = int(cols[NB + cc])
                    J[row, col] += (el[i, C_G + cc] * dF[0, c] + el[i, C_G + (2 + m) + cc] * dF[1, c]
                                    + el[i, C_G + 2 * (2 + m) + cc] * dF[2, c])
    if rigid:
        _rigid_belly(ux, uy, upsi, uh, uro, upi, cp, sp, belly, par, eps, want_jac, r, J)
        r[4] -= par[P_WEIGHT] * par[P_COM_L + 1]
        r[5] += par[P_WEIGHT] * par[P_COM_L]
    else:
        _planar_belly(ux, uy, upsi, uh, belly, par, eps, want_jac, r, J)
        for row in (4, 5):  # roll and pitch pinned at zero
            r[row] = X[row]
            if want_jac:
                J[row, row] = 1.0
    r[3] -= par[P_WEIGHT]
    # joints: the torque the servo supplies balances the medium's generalised force, tau L + Q = 0;
    # without the servo model the increment is prescribed
    for j in range(4):
        row = J0 + j
        if tau > 0.0:
            r[row] += tau * X[row]
            if want_jac:
                J[row, row] += tau
        else:
            r[row] = X[row] - cmd_err[j]
            if want_jac:
                for c in range(nu):
                    J[row, c] = 0.0
                J[row, row] = 1.0
    # modes: the medium's generalised force minus the elastic restoring force K a
    for s2 in range(2):
        for k in range(m):
            row = M0 + s2 * m + k
            for l2 in range(m):
                kv = par[N_PAR + k * m + l2]
                r[row] -= kv * (a0[s2 * m + l2] + X[M0 + s2 * m + l2])
                if want_jac:
                    J[row, M0 + s2 * m + l2] -= kv
    for i in range(nu):
        r[i] /= scale_r[i]
        if want_jac:
            for j in range(nu):
                J[i, j] /= scale_r[i]


@njit(cache=True, fastmath=FAST, error_model="numpy")
def _planar_belly(ux, uy, upsi, uh, belly, par, eps, want_jac, r, J):
    """The planar body's belly (model 2): support k_b max(0, -h) (plus the cohesion c_b where it
    touches) rounded off where it lifts, and regularised Coulomb friction shared over its points."""
    sp, dsp = smooth_positive(-uh, par[P_BELLY_W])
    N = par[P_BELLY_K] * sp
    dN = -par[P_BELLY_K] * dsp
    if par[P_BELLY_C] > 0.0:
        fr, dfr = immersed_fraction(-uh, par[P_BELLY_W], 0.0)
        N += par[P_BELLY_C] * fr
        dN -= par[P_BELLY_C] * dfr
    mu = par[P_MU]
    for p in range(belly.shape[0]):
        px = belly[p, B_X]
        py = belly[p, B_Y]
        bx = ux - upsi * py
        by = uy + upsi * px
        bn = math.sqrt(bx * bx + by * by + eps * eps)
        c = mu * belly[p, B_SHARE]
        s = c * N / bn
        r[0] -= s * bx
        r[1] -= s * by
        r[2] -= px * s * by - py * s * bx
        if want_jac:
            ixx = -s * (1.0 - bx * bx / (bn * bn))
            iyy = -s * (1.0 - by * by / (bn * bn))
            ixy = s * bx * by / (bn * bn)
            gx = -c * dN * bx / bn
            gy = -c * dN * by / bn
            fx0, fx1, fx2 = ixx, ixy, -py * ixx + px * ixy
            fy0, fy1, fy2 = ixy, iyy, -py * ixy + px * iyy
            J[0, 0] += fx0
            J[0, 1] += fx1
            J[0, 2] += fx2
            J[1, 0] += fy0
            J[1, 1] += fy1
            J[1, 2] += fy2
            J[2, 0] += px * fy0 - py * fx0
            J[2, 1] += px * fy1 - py * fx1
            J[2, 2] += px * fy2 - py * fx2
            J[0, 3] += gx
            J[1, 3] += gy
            J[2, 3] += px * gy - py * gx
    r[3] += N
    if want_jac:
        J[3, 3] += dN


@njit(cache=True, fastmath=FAST, error_model="numpy")
def _rigid_belly(ux, uy, upsi, uh, uro, upi, cp, sp, belly, par, eps, want_jac, r, J):
    """The rigid body's belly, element by element at its own depth: the bearing support of the
    grains under it (RFT's resistance to a horizontal plate pressed down, zeta |z| per area, plus the
    cohesion where it touches), and Coulomb friction mu_b on that support against its sliding."""
    mu = par[P_MU]
    for p in range(belly.shape[0]):
        px, py, pz = belly[p, B_X], belly[p, B_Y], belly[p, B_Z]
        dc = belly[p, B_SURF] - pz - uh - cp * py * uro + px * upi
        depth, slope = immersed_depth(dc, belly[p, B_W1], belly[p, B_W2])
        N = belly[p, B_KA] * depth
        dNd = belly[p, B_KA] * slope
        if belly[p, B_KC] > 0.0:
            fr, dfr = immersed_fraction(dc, belly[p, B_W1], belly[p, B_W2])
            N += belly[p, B_KC] * fr
            dNd += belly[p, B_KC] * dfr
        if N <= 0.0 and dNd <= 0.0:
            continue
        bx = ux - upsi * py + upi * pz + uro * sp * py  # the horizontal motion of the point (_body_motion)
        by = uy + upsi * px - uro * (sp * px + cp * pz)
        bn = math.sqrt(bx * bx + by * by + eps * eps)
        s = mu * N / bn
        fx, fy = -s * bx, -s * by
        r[0] += fx
        r[1] += fy
        r[2] += px * fy - py * fx
        r[3] += N
        r[4] += py * N - pz * fy
        r[5] += pz * fx - px * N
        if not want_jac:
            continue
        ixx = -s * (1.0 - bx * bx / (bn * bn))
        iyy = -s * (1.0 - by * by / (bn * bn))
        ixy = s * bx * by / (bn * bn)
        for c in range(6):
            # d (bx, by) / d X_c, and d depth / d (h, droll, dpitch) = -1, -cos(pitch) y, x
            ax = 1.0 if c == 0 else (-py if c == 2 else (sp * py if c == 4 else (pz if c == 5 else 0.0)))
            ay = 1.0 if c == 1 else (px if c == 2 else (-(sp * px + cp * pz) if c == 4 else 0.0))
            dN = 0.0 if c < 3 else dNd * (-1.0 if c == 3 else (-cp * py if c == 4 else px))
            dfx = ixx * ax + ixy * ay - mu * bx / bn * dN
            dfy = ixy * ax + iyy * ay - mu * by / bn * dN
            J[0, c] += dfx
            J[1, c] += dfy
            J[2, c] += px * dfy - py * dfx
            J[3, c] += dN
            J[4, c] += py * dN - pz * dfy
            J[5, c] += pz * dfx - px * dN


# the Newton solve of one sub-step ------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def _merit(r, nu):
    """Line-search merit: squares, the vertical balance weighted 100x, so that no step trades the
    horizontal imbalance for a body that has lost its footing."""
    s = 0.0
    for i in range(nu):
        s += r[i] * r[i]
    return s + 99.0 * r[3] * r[3]


@njit(cache=True, error_model="numpy")
def _norm(r, nu):
    m = 0.0
    for i in range(nu):
        if abs(r[i]) > m:
            m = abs(r[i])
    return m


@njit(cache=True, error_model="numpy")
def newton(x, scale, lo, hi, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, soften, iters, work, J, Jt, M, jf, dF):
    """Damped Newton on the scaled unknowns x (nu,), in place, with the exact Jacobian at every point
    it steps to; each unknown is clamped to [lo, hi] (scaled). A rejected trial is shortened by half
    (the planar body) or to the minimum of the merit's quadratic along the step, within a quarter and
    a half of it (the rigid body). Returns (max-norm of the residual, iterations).
    work (7, >= nu), J, Jt (nu, nu), M (nu, nu + 1), jf (3, 3), dF (3, DF_COLS) are scratch."""
    X, r, rt, step, f, cols = work[0], work[1], work[2], work[3], work[4], work[5]
    for j in range(nu):
        X[j] = x[j] * scale[j]
    residual(X, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, soften, True, r, J, f, jf, dF, cols)
    n0 = _norm(r, nu)
    m0 = _merit(r, nu)
    tol = par[P_TOL]
    rigid = par[P_BODY] > 0.5
    k = 0
    while k < iters and n0 > tol:
        k += 1
        for i in range(nu):
            rt[i] = -r[i]
            for j in range(nu):
                J[i, j] *= scale[j]
        if not solve_dense(J, rt, step, nu, M):
            break
        big = 0.0
        for i in range(nu):
            big = max(big, abs(step[i]))
        t = min(1.0, (MAX_STEP_RIGID if rigid else MAX_STEP) / big) if big > 0.0 else 1.0
        improved = False
        m1 = m0
        for trial in range(30):  # the Jacobian only where the step is taken (mostly the first trial)
            for i in range(nu):
                X[i] = min(max(x[i] + t * step[i], lo[i]), hi[i]) * scale[i]
            residual(X, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, soften, trial == 0, rt, Jt, f, jf, dF, cols)
            m1 = _merit(rt, nu)
            if m1 < m0:
                improved = True
                if trial > 0:
                    residual(X, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, soften, True, rt, Jt, f, jf, dF,
                             cols)
                break
            if rigid:  # merit(t) ~ m0 - 2 m0 t + c t^2 through the rejected trial (a Newton step's slope)
                t = min(max(m0 * t * t / (m1 - m0 + 2.0 * m0 * t), 0.25 * t), 0.5 * t)
                if t < 1e-9:
                    break
            else:
                t *= 0.5
        if not improved:
            break
        for i in range(nu):
            x[i] = X[i] / scale[i]
            r[i] = rt[i]
            for j in range(nu):
                J[i, j] = Jt[i, j]
        m0 = m1
        n0 = _norm(r, nu)
    return n0, k


@njit(cache=True, error_model="numpy")
def levenberg(x, scale, lo, hi, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, iters, work, J, M, jf, dF):
    """Levenberg-Marquardt on the scaled unknowns x (nu,), in place (Marquardt's diagonal scaling,
    Nocedal & Wright, Numerical Optimization, 2nd ed., 2006, sec. 10.3), each unknown clamped to
    [lo, hi]: slower than Newton but it descends where Newton's step leaves the basin (a body lifting
    onto its fins). Returns (max-norm of the residual, iterations). work (7, >= nu), J (nu, nu),
    M (nu, nu + 1), jf (3, 3), dF (3, DF_COLS) are scratch."""
    X, f, cols = work[0], work[4], work[5]
    r, rt, g, step, xt = np.empty(nu), np.empty(nu), np.empty(nu), np.empty(nu), np.empty(nu)
    A, Jd = np.empty((nu, nu)), np.empty((nu, nu))
    for j in range(nu):
        X[j] = x[j] * scale[j]
    residual(X, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, 1.0, True, r, J, f, jf, dF, cols)
    for i in range(nu):
        for j in range(nu):
            J[i, j] *= scale[j]
    cost = 0.0
    for i in range(nu):
        cost += r[i] * r[i]
    lam = 1e-3
    tol = par[P_TOL]
    k = 0
    while k < iters and _norm(r, nu) > tol:
        k += 1
        for i in range(nu):
            g[i] = 0.0
            for l in range(nu):
                g[i] -= J[l, i] * r[l]
            for j in range(nu):
                a = 0.0
                for l in range(nu):
                    a += J[l, i] * J[l, j]
                A[i, j] = a
        for i in range(nu):
            A[i, i] += lam * max(A[i, i], 1e-12)
        if not solve_dense(A, g, step, nu, M):
            break
        for i in range(nu):
            xt[i] = min(max(x[i] + step[i], lo[i]), hi[i])
            X[i] = xt[i] * scale[i]
        residual(X, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, 1.0, True, rt, Jd, f, jf, dF, cols)
        ct = 0.0
        for i in range(nu):
            ct += rt[i] * rt[i]
        if ct < cost:
            cost = ct
            for i in range(nu):
                x[i] = xt[i]
                r[i] = rt[i]
                for j in range(nu):
                    J[i, j] = Jd[i, j] * scale[j]
            lam = max(lam / 3.0, 1e-12)
        else:
            lam *= 4.0
            if lam > 1e12:
                break
    return _norm(r, nu), k


@njit(cache=True, error_model="numpy")
def relax(x, scale, lo, hi, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, iters, work, J, Jt, M, jf, dF):
    """Pseudo-transient continuation (Kelley & Keyes, SIAM J. Numer. Anal. 35, 1998) on the scaled
    unknowns x (nu,), in place: implicit steps of the overdamped motion in which every unknown moves
    along its own imbalance (the body and the fins' modes along the net force, the servos' loads
    against their torque excess), (J + S / dtau) dx = -r with S = -1 on those rows and +1 on the
    joints', dtau growing as the residual falls (switched evolution relaxation), so that far from a
    balance the body goes where the forces push it (a lifted body falls, a tipped one rolls back) and
    near it the steps become Newton's. Each unknown clamped to [lo, hi]. Returns (max-norm of the
    residual, iterations). work (7, >= nu), J, Jt (nu, nu), M (nu, nu + 1), jf, dF are scratch."""
    X, r, rt, step, f, cols = work[0], work[1], work[2], work[3], work[4], work[5]
    for j in range(nu):
        X[j] = x[j] * scale[j]
    residual(X, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, 1.0, True, r, J, f, jf, dF, cols)
    for i in range(nu):
        for j in range(nu):
            J[i, j] *= scale[j]
    n0 = _norm(r, nu)
    tol = par[P_TOL]
    shift = 0.0  # 1 / dtau: the first step as stiff as the stiffest unknown
    for i in range(nu):
        shift = max(shift, abs(J[i, i]))
    k = 0
    while k < iters and n0 > tol:
        k += 1
        for i in range(nu):
            rt[i] = -r[i]
            sgn = 1.0 if J0 <= i < M0 else -1.0
            Jt[i, i] = J[i, i]
            J[i, i] += sgn * shift
        ok = solve_dense(J, rt, step, nu, M)
        for i in range(nu):
            J[i, i] = Jt[i, i]
        if not ok:
            shift = 4.0 * shift + 1e-12
            continue
        big = 0.0
        for i in range(nu):
            big = max(big, abs(step[i]))
        t = min(1.0, MAX_STEP / big) if big > 0.0 else 1.0
        for i in range(nu):
            X[i] = min(max(x[i] + t * step[i], lo[i]), hi[i]) * scale[i]
        residual(X, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, 1.0, True, rt, Jt, f, jf, dF, cols)
        n1 = _norm(rt, nu)
        if not np.isfinite(n1) or n1 > 4.0 * n0:  # too bold: a smaller pseudo-time step
            shift = 4.0 * shift + 1e-12
            continue
        for i in range(nu):
            x[i] = X[i] / scale[i]
            r[i] = rt[i]
            for j in range(nu):
                J[i, j] = Jt[i, j] * scale[j]
        shift *= min(n1 / n0, 2.0)  # switched evolution relaxation: dtau ~ 1 / residual
        n0 = n1
    return n0, k


@njit(cache=True, error_model="numpy")
def anchored(el, ne, par, scale, out):
    """Into out[:3] (scaled): the body's planar increment that moves the immersed fin elements least
    through the ground (least squares weighted by their zeta area), as if the fins were anchored: where
    the medium is stiff the body moves nearly so, where it is soft it barely moves (the cold guess)."""
    A = np.zeros((3, 3))
    rhs = np.zeros(3)
    for i in range(ne):
        if el[i, C_SIDE] < 0 or el[i, C_SURF] - el[i, C_PM + 2] + par[P_SINK] + el[i, C_HZ] + el[i, C_HZ + 1] <= 0.0:
            continue
        w = el[i, C_KA] + el[i, C_KC]
        rx, ry = el[i, C_PM], el[i, C_PM + 1]
        # d_x = ux - upsi ry + dp_x, d_y = uy + upsi rx + dp_y
        A[0, 0] += w
        A[1, 1] += w
        A[0, 2] -= w * ry
        A[1, 2] += w * rx
        A[2, 2] += w * (rx * rx + ry * ry)
        rhs[0] -= w * el[i, C_DP]
        rhs[1] -= w * el[i, C_DP + 1]
        rhs[2] -= w * (rx * el[i, C_DP + 1] - ry * el[i, C_DP])
    A[2, 0] = A[0, 2]
    A[2, 1] = A[1, 2]
    M = np.empty((3, 4))
    x = np.zeros(3)
    if A[0, 0] <= 0.0 or not solve_dense(A, rhs, x, 3, M):
        for j in range(3):
            out[j] = 0.0
        return
    for j in range(3):
        out[j] = min(max(x[j] / scale[j], -3.0), 3.0)


@njit(cache=True, error_model="numpy")
def settle_height(x, lo3, hi3, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, scale, work, J, jf, dF):
    """x[3] (scaled) such that the vertical balance holds with the other unknowns of x fixed: the
    net upward force falls monotonically as the body rises (the elements leave the sand), so its root
    in [lo3, hi3] is found by the Illinois variant of regula falsi."""
    X, r, f, cols = work[0], work[1], work[4], work[5]
    for j in range(nu):
        X[j] = x[j] * scale[j]

    def vertical(h3):
        X[3] = h3 * scale[3]
        residual(X, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, 1.0, False, r, J, f, jf, dF, cols)
        return r[3]

    a, b = lo3, hi3
    fa, fb = vertical(a), vertical(b)
    if fa * fb > 0.0:
        x[3] = a if abs(fa) < abs(fb) else b
        return
    side = 0
    c = a
    for _ in range(40):
        c = (a * fb - b * fa) / (fb - fa)
        fc = vertical(c)
        if abs(fc) < 1e-10 or abs(b - a) < 1e-12 * max(1.0, abs(c)):
            break
        if fc * fb > 0.0:
            b, fb = c, fc
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            a, fa = c, fc
            if side == 1:
                fb *= 0.5
            side = 1
    x[3] = c


@njit(cache=True, error_model="numpy")
def _newton_from(starts, order, x, scale, lo, hi, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, iters, work,
                 J, Jt, M, jf, dF):
    """Newton from each start in turn (rows of starts, in `order`) until one converges."""
    n = np.inf
    total = 0
    for k in order:
        for j in range(nu):
            x[j] = starts[k, j]
        n, kk = newton(x, scale, lo, hi, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, 1.0, iters, work,
                       J, Jt, M, jf, dF)
        total += kk
        if n <= par[P_TOL]:
            break
    return n, total


@njit(cache=True, error_model="numpy")
def _rank(starts, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, scale, work, J, jf, dF, merit):
    """The starts ordered by their merit."""
    x, r = work[0], work[1]
    for k in range(starts.shape[0]):
        for j in range(nu):
            x[j] = starts[k, j] * scale[j]
        residual(x, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, 1.0, False, r, J, work[4], jf, dF, work[5])
        merit[k] = _merit(r, nu)
    return np.argsort(merit)


@njit(cache=True, error_model="numpy")
def solve_substep(guess, cold, scale, lo, hi, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, iters, X_out,
                  work, J, Jt, M, jf, dF):
    """The sub-step's unknowns into X_out (nu,) by Newton from four starts, best merit first: the
    guess, the cold guess, the anchored one (the body moving as if the fins were anchored) and the guess
    with the body fallen back level onto its belly (its planar motion and the servos' loads as
    guessed); if none
    converges, by continuation in the fins' load (from the body at rest, the fins' force raised in
    LOAD_STAGES stages); then by Levenberg-Marquardt from each start; then by Newton with the body's height first settled
    to the vertical balance (the fins can lift the body off its belly between two sub-steps); then by
    continuation from a softer regulariser (32, 16, ..., 1 times eps). Where no start balances exactly (a quasi-static balance need not exist
    when the fins lift the body), the closest iterate is returned with its residual norm; the caller
    decides what that means. Returns (residual norm, iterations)."""
    x = work[6]
    tol = par[P_TOL]
    starts = np.empty((N_STARTS, nu))
    merit = np.empty(N_STARTS)
    for j in range(nu):
        starts[0, j] = guess[j]
        starts[1, j] = cold[j]
        starts[2, j] = cold[j]
        starts[3, j] = cold[j] if 3 <= j < NB else guess[j]
    anchored(el, ne, par, scale, starts[2])
    rigid = par[P_BODY] > 0.5
    if not rigid:  # model 2 keeps its three starts
        starts = starts[:3]
        merit = merit[:3]
    for k in range(starts.shape[0]):
        for j in range(nu):
            starts[k, j] = min(max(starts[k, j], lo[j]), hi[j])
    order = _rank(starts, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, scale, work, J, jf, dF, merit)
    n, total = _newton_from(starts, order, x, scale, lo, hi, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, iters,
                            work, J, Jt, M, jf, dF)
    best_n = _keep(x, n, X_out, np.inf, nu)  # X_out holds the closest iterate (scaled) until the end
    for k in order:  # the overdamped motion toward the balance from each start in turn
        if n <= tol or not rigid:
            break
        for j in range(nu):
            x[j] = starts[k, j]
        n, kk = relax(x, scale, lo, hi, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, RELAX_ITERS, work, J, Jt,
                      M, jf, dF)
        total += kk
        best_n = _keep(x, n, X_out, best_n, nu)
    if n > tol:  # continuation in the fins' load: from the body resting on the ground, the fins' force
        # on it raised in stages, each stage's balance the next one's start
        full = par[P_FIN_SCALE]
        for j in range(nu):
            x[j] = cold[j]
        for stage in range(1, LOAD_STAGES + 1):
            par[P_FIN_SCALE] = full * stage / LOAD_STAGES
            n, kk = newton(x, scale, lo, hi, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, 1.0, iters, work,
                           J, Jt, M, jf, dF)
            total += kk
            if n > tol:
                n, kk = levenberg(x, scale, lo, hi, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, LM_ITERS, work,
                                  J, M, jf, dF)
                total += kk
                if n > tol:
                    break
        par[P_FIN_SCALE] = full
        best_n = _keep(x, n, X_out, best_n, nu)
    for k in order:  # Levenberg-Marquardt from each start in turn
        if n <= tol:
            break
        for j in range(nu):
            x[j] = starts[k, j]
        n, kk = levenberg(x, scale, lo, hi, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, LM_ITERS, work, J, M,
                          jf, dF)
        total += kk
        best_n = _keep(x, n, X_out, best_n, nu)
    if n > tol:  # the height settled first
        settle_height(starts[order[0]], lo[3], hi[3], nu, m, el, ne, belly, cmd_err, a0, scale_r, par, scale, work,
                      J, jf, dF)
        n, kk = _newton_from(starts, order[:1], x, scale, lo, hi, nu, m, el, ne, belly, cmd_err, a0, scale_r, par,
                             iters, work, J, Jt, M, jf, dF)
        total += kk
        best_n = _keep(x, n, X_out, best_n, nu)
    if n > tol:  # continuation from a softer regulariser
        for j in range(nu):
            x[j] = starts[order[0], j]
        soften = 32.0
        while soften >= 1.0:
            n, kk = newton(x, scale, lo, hi, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, soften,
                           CONTINUATION_ITERS, work, J, Jt, M, jf, dF)
            total += kk
            soften *= 0.5
        n, kk = newton(x, scale, lo, hi, nu, m, el, ne, belly, cmd_err, a0, scale_r, par, 1.0, iters, work,
                       J, Jt, M, jf, dF)
        total += kk
        best_n = _keep(x, n, X_out, best_n, nu)
    for j in range(nu):  # the closest (where none balanced exactly), unscaled
        X_out[j] *= scale[j]
    return best_n, total


@njit(cache=True, error_model="numpy")
def _keep(x, n, best, best_n, nu):
    """Remember x if its residual norm n is the smallest so far; returns that norm."""
    if n < best_n:
        for j in range(nu):
            best[j] = x[j]
        return n
    return best_n


# the march ----------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def _cell(x, origin, cell, n):
    i = int(math.floor((x - origin) / cell))
    return min(max(i, 0), n - 1)


@njit(cache=True, error_model="numpy")
def _mark(grid, x0, y0, x1, y1, depth, origin, cell, n):
    """Record `depth` in every memory cell along the segment (x0, y0) -> (x1, y1)."""
    L = math.sqrt((x1 - x0) ** 2 + (y1 - y0) ** 2)
    steps = int(L / (0.5 * cell)) + 1
    for t in range(steps + 1):
        f = t / steps
        i = _cell(x0 + f * (x1 - x0), origin, cell, n)
        j = _cell(y0 + f * (y1 - y0), origin, cell, n)
        if depth > grid[i, j]:
            grid[i, j] = depth


@njit(cache=True, error_model="numpy")
def attitude(roll, pitch, R):
    """R (3, 3) = R_y(pitch) R_x(roll): body-frame vectors into the level frame (yawed with the body,
    z up). Angles as in ROS REP 103 (x forward, y left, z up): roll > 0 lowers the right side, pitch > 0
    lowers the nose."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    R[0, 0], R[0, 1], R[0, 2] = cp, sp * sr, sp * cr
    R[1, 0], R[1, 1], R[1, 2] = 0.0, cr, -sr
    R[2, 0], R[2, 1], R[2, 2] = -sp, cp * sr, cp * cr


@njit(cache=True, error_model="numpy")
def _turn(R, v, out):
    """out = R v for 3-vectors."""
    for i in range(3):
        out[i] = R[i, 0] * v[0] + R[i, 1] * v[1] + R[i, 2] * v[2]


@njit(cache=True, error_model="numpy")
def _ground(h, hetero, zeta_field, surf_field, par, x, y):
    """(surface height, zeta multiplier) of rollout h's ground at world (x, y)."""
    if not hetero:
        return 0.0, 1.0
    return (bilinear(surf_field, h, par[P_FIELD_ORIGIN], par[P_FIELD_CELL], x, y),
            bilinear(zeta_field, h, par[P_FIELD_ORIGIN], par[P_FIELD_CELL], x, y))


@njit(cache=True, error_model="numpy")
def assemble(h, qm, dq_pred, a, m, pose_mid, att, uh_last, par, geo, fin_loc, fin_area, fin_size, fin_psi, fin_dpsi,
             hull, belly0, bel, hetero, zeta_field, surf_field, memory, committed, stirred_at, step, el, scratch):
    """The element rows el of rollout h's sub-step, in the level frame at the body's last attitude
    att (roll, pitch): both fins at the predicted mid-sub-step joint angles qm (4) and bending a
    (2 MAX_MODES), the hull's apex and (rigid body) rim elements hull (n, N_HULL); each on the ground
    under it (the body at its predicted mid-sub-step pose (x, y, yaw)), weakened where granular memory
    says the ground was stirred (committed: how deep each cell was stirred, stirred_at: the control
    step it last was; a cell stirred in the step before this one is ground the element is still moving
    through, not ground it came back to). Elements far above the surface are left out. The rigid body's
    belly rows bel (P, N_BELLY) from the belly's points belly0 (P, 5: x, y, share, extent x, extent y).
    Returns (count, largest predicted element displacement, the most the elements could pull the body
    down, the height at which nothing touches).
    scratch: Fr (15), Rb, Rf (3, 3), p, n (3), G (3, 2 + MAX_MODES), ab (6), R (3, 3), v, w (3)."""
    Fr, Rb, Rf, p, nrm, G, ab, R, v, w = scratch
    rigid = par[P_BODY] > 0.5
    attitude(att[0], att[1], R)
    nc = committed.shape[0]
    zeta0 = par[P_ZETA0]
    coh0 = par[P_COHESION]
    xm, ym, yaw = pose_mid[0], pose_mid[1], pose_mid[2]
    cm_, sm_ = math.cos(yaw), math.sin(yaw)
    ne = 0
    dmax = 0.0
    pull = 0.0
    top_max = par[P_BELLY_W]
    nG = 2 + m
    coef = par[N_PAR + m * m:N_PAR + m * m + 9]
    for side in range(2):
        limb_frame(geo, qm[side], qm[2 + side], Fr, Rb, Rf)
        span_z = abs(R[2, 0] * Fr[0] + R[2, 1] * Fr[3] + R[2, 2] * Fr[6])
        chord_z = abs(R[2, 0] * Fr[1] + R[2, 1] * Fr[4] + R[2, 2] * Fr[7])
        for e in range(fin_loc.shape[0]):
            limb(geo, Fr, side, fin_loc[e], a[side * MAX_MODES:], m, fin_psi[e], fin_dpsi[e], v, w, G)
            _turn(R, v, p)
            _turn(R, w, nrm)
            for c in range(nG):
                for i in range(3):
                    v[i] = G[i, c]
                _turn(R, v, w)
                for i in range(3):
                    G[i, c] = w[i]
            hz0 = 0.5 * span_z * fin_size[e, 0]
            hz1 = 0.5 * chord_z * fin_size[e, 1]
            wx = xm + cm_ * p[0] - sm_ * p[1]
            wy = ym + sm_ * p[0] + cm_ * p[1]
            surf, zmul = _ground(h, hetero, zeta_field, surf_field, par, wx, wy)
            if p[2] - hz0 - hz1 > surf + par[P_MARGIN_Z]:
                continue  # far above the surface: out of the balance
            kA = zeta0 * zmul * fin_area[e]
            kC = coh0 * fin_area[e]
            if memory:  # ground stirred before, left and now re-entered
                ci, cj = _cell(wx, par[P_ORIGIN], par[P_CELL], nc), _cell(wy, par[P_ORIGIN], par[P_CELL], nc)
                cdep = committed[ci, cj]
                if cdep > 0.0 and step - stirred_at[ci, cj] >= 2 and surf - p[2] - uh_last <= cdep:
                    kA *= 1.0 - par[P_KAPPA]
                    kC *= par[P_COH_KEEP]
            e2x, e2y = tilt_terms(coef, nrm[0], nrm[1], nrm[2], ab)
            row = el[ne]
            dpx, dpy, dpz = 0.0, 0.0, 0.0
            for c in range(nG):
                xc = dq_pred[side] if c == 0 else (dq_pred[2 + side] if c == 1 else 0.0)
                dpx += G[0, c] * xc
                dpy += G[1, c] * xc
                dpz += G[2, c] * xc
                row[C_G + c] = G[0, c]
                row[C_G + nG + c] = G[1, c]
                row[C_G + 2 * nG + c] = G[2, c]
            row[C_PM] = p[0]
            row[C_PM + 1] = p[1]
            row[C_PM + 2] = p[2]
            row[C_DP] = dpx
            row[C_DP + 1] = dpy
            row[C_DP + 2] = dpz
            row[C_HZ] = max(hz0, par[P_SMOOTH_Z])
            row[C_HZ + 1] = hz1
            row[C_E2] = e2x
            row[C_E2 + 1] = e2y
            for c in range(6):
                row[C_AB + c] = ab[c]
            row[C_KA] = kA
            row[C_KC] = kC
            row[C_SURF] = surf
            row[C_SIDE] = side
            row[C_ELEM] = e
            dmax = max(dmax, math.sqrt(dpx * dpx + dpy * dpy + dpz * dpz))
            top = surf - p[2] + hz0 + hz1
            top_max = max(top_max, top)
            pull += kA * max(top, 0.0) + kC
            ne += 1
    for e in range(hull.shape[0]):
        kind = int(hull[e, H_KIND])
        if kind == RIM and not rigid:
            continue
        _turn(R, hull[e, H_P:H_P + 3], p)
        _turn(R, hull[e, H_N:H_N + 3], nrm)
        hz0 = abs(R[2, 0] * hull[e, H_W1] + R[2, 1] * hull[e, H_W1 + 1] + R[2, 2] * hull[e, H_W1 + 2])
        hz1 = abs(R[2, 0] * hull[e, H_W2] + R[2, 1] * hull[e, H_W2 + 1] + R[2, 2] * hull[e, H_W2 + 2])
        wx = xm + cm_ * p[0] - sm_ * p[1]
        wy = ym + sm_ * p[0] + cm_ * p[1]
        surf, zmul = _ground(h, hetero, zeta_field, surf_field, par, wx, wy)
        if p[2] - hz0 - hz1 > surf + par[P_MARGIN_Z]:
            continue
        e2x, e2y = tilt_terms(coef, nrm[0], nrm[1], nrm[2], ab)
        row = el[ne]
        for c in range(3):
            row[C_PM + c] = p[c]
            row[C_DP + c] = 0.0
        row[C_HZ] = max(hz0, par[P_SMOOTH_Z])
        row[C_HZ + 1] = hz1
        row[C_E2] = e2x
        row[C_E2 + 1] = e2y
        for c in range(6):
            row[C_AB + c] = ab[c]
        row[C_KA] = zeta0 * zmul * hull[e, H_AREA]
        row[C_KC] = coh0 * hull[e, H_AREA]
        row[C_SURF] = surf
        row[C_SIDE] = kind
        row[C_ELEM] = e
        top = surf - p[2] + hz0 + hz1
        top_max = max(top_max, top)
        pull += row[C_KA] * max(top, 0.0) + row[C_KC]
        ne += 1
    if rigid:
        for q in range(belly0.shape[0]):
            v[0], v[1], v[2] = belly0[q, 0], belly0[q, 1], 0.0
            _turn(R, v, p)
            wx = xm + cm_ * p[0] - sm_ * p[1]
            wy = ym + sm_ * p[0] + cm_ * p[1]
            surf, zmul = _ground(h, hetero, zeta_field, surf_field, par, wx, wy)
            w1 = max(0.5 * abs(R[2, 0]) * belly0[q, 3], par[P_BELLY_W])
            w2 = 0.5 * abs(R[2, 1]) * belly0[q, 4]
            bel[q, B_X] = p[0]
            bel[q, B_Y] = p[1]
            bel[q, B_SHARE] = belly0[q, 2]
            bel[q, B_Z] = p[2]
            bel[q, B_KA] = zmul * par[P_BELLY_K] * belly0[q, 2]
            bel[q, B_KC] = par[P_BELLY_C] * belly0[q, 2]
            bel[q, B_SURF] = surf
            bel[q, B_W1] = w1
            bel[q, B_W2] = w2
            top_max = max(top_max, surf - p[2] + w1 + w2)
    return ne, dmax, pull, top_max


@njit(cache=True, error_model="numpy")
def unknowns(nu, dmax, pull, top_max, dq_pred, servo, belly_k, uh_last, att, par, scale, scale_r, lo, hi, cold):
    """Units of the unknowns and residuals, bounds (scaled) and the cold guess of one sub-step: the
    body at rest, level at its static sinkage, the joints at their predicted increments, the fins as they were.
    The height's root is bracketed: above top_max nothing touches the sand; below the returned bound
    the belly carries more than the weight plus any downward pull of the elements. Roll and pitch stay
    within +-MAX_TILT. With the servo model the joints' unknowns are their loads, cold at zero (an
    unloaded servo)."""
    weight, sink = par[P_WEIGHT], par[P_SINK]
    rigid = par[P_BODY] > 0.5
    D = dmax + par[P_EPS]
    scale[0] = D
    scale[1] = D
    scale[2] = D / par[P_LENGTH]
    scale[3] = max(sink, abs(uh_last), 1e-3)  # where the fins lift the body, as high as it was
    if rigid:  # the fins lift the rigid body by up to as much as they move in the sub-step
        scale[3] = max(scale[3], LIFT_SHARE * D)
    # a tilt that moves the body's ends by as much as its height or its fins' motion
    tilt = 4.0 * max(scale[3], D) / par[P_LENGTH]
    scale[4] = tilt if rigid else 1.0
    scale[5] = tilt if rigid else 1.0
    for j in range(6):
        scale_r[j] = weight * par[P_LENGTH] if j in (2, 4, 5) else weight
    if not rigid:
        scale_r[4] = scale_r[5] = 1.0
    m = (nu - M0) // 2
    for j in range(4):
        if servo:  # the joint's load over its stall torque, a torque balance
            scale[J0 + j] = 1.0
            scale_r[J0 + j] = par[P_TAU]
        else:  # its increment, prescribed
            scale[J0 + j] = max(abs(dq_pred[j]), JOINT_SCALE)
            scale_r[J0 + j] = scale[J0 + j]
    for j in range(M0, nu):
        k = (j - M0) % m
        scale[j] = max(weight / par[N_PAR + k * (m + 1)], 1e-6)
        scale_r[j] = weight
    reach = 3.0 if not rigid else 3.0 + 2.0 * MAX_TILT * par[P_LENGTH] / D  # a tilting body carries its origin
    for j in range(nu):
        lo[j] = -reach if j < 3 else -1e30
        hi[j] = reach if j < 3 else 1e30
        if servo and J0 <= j < M0:
            lo[j], hi[j] = -MAX_LOAD, MAX_LOAD
        cold[j] = 0.0
    if rigid:
        for j in range(2):
            lo[4 + j] = (-MAX_TILT - att[j]) / scale[4 + j]
            hi[4 + j] = (MAX_TILT - att[j]) / scale[4 + j]
    lo[3] = -2.0 * (weight + pull) / belly_k - par[P_BELLY_W]
    if rigid:  # a tilted body may rest on one edge with its origin lower
        lo[3] -= (abs(att[0]) + abs(att[1])) * par[P_LENGTH]
    lo[3] /= scale[3]
    hi[3] = top_max / scale[3]
    cold[3] = -sink / scale[3]
    if rigid:  # at rest is level: a body lifted onto its fins or tipped onto an edge falls back onto its belly
        cold[4] = -att[0] / scale[4]
        cold[5] = -att[1] / scale[5]
    for j in range(4):
        cold[J0 + j] = 0.0 if servo else dq_pred[j] / scale[J0 + j]


@njit(cache=True, fastmath=FAST, error_model="numpy")
def solved_element(el, i, X, dq, m, par, eps, out, jf):
    """Element i at the sub-step's solution X with joint increments dq (4): its force into out (3) and
    (its displacement dx, dy, dz through the grains, that of the fins' own motion rx, ry, rz, its
    immersion k = zeta |z| area, its depth), as `residual` computes them. jf (3, 3) is scratch."""
    side = int(el[i, C_SIDE])
    uh = X[3]
    dx, dy, dz = _body_motion(X, el[i, C_PM], el[i, C_PM + 1], el[i, C_PM + 2], par[P_COS_PITCH], par[P_SIN_PITCH],
                              par[P_UH_LAST], par[P_BODY] > 0.5)
    ox, oy, oz = 0.0, 0.0, 0.0
    nG = 2 + m
    if side >= 0:
        for c in range(nG):
            xc = dq[side] if c == 0 else (dq[2 + side] if c == 1 else X[M0 + side * m + c - 2])
            ox += el[i, C_G + c] * xc
            oy += el[i, C_G + nG + c] * xc
            oz += el[i, C_G + 2 * nG + c] * xc
    dx += ox
    dy += oy
    dz += oz
    dc = el[i, C_SURF] - (el[i, C_PM + 2] + 0.5 * (oz - el[i, C_DP + 2])) - uh
    if par[P_BODY] > 0.5:
        dc += -par[P_COS_PITCH] * el[i, C_PM + 1] * X[4] + el[i, C_PM] * X[5]
    depth = immersed_depth(dc, el[i, C_HZ], el[i, C_HZ + 1])[0]
    frac = immersed_fraction(dc, el[i, C_HZ], el[i, C_HZ + 1])[0] if el[i, C_KC] > 0.0 else 0.0
    k = el[i, C_KA] * depth + el[i, C_KC] * frac
    if side >= 0:
        k *= par[P_FIN_SCALE]
    for r in range(3):
        out[r] = 0.0
    if k > 0.0:
        element_force(dx, dy, dz, el[i, C_E2], el[i, C_E2 + 1], el[i, C_AB], el[i, C_AB + 1], el[i, C_AB + 2],
                      el[i, C_AB + 3], el[i, C_AB + 4], el[i, C_AB + 5], par[P_ALPHA1], k, eps, out, jf, False)
        if side == RIM:
            g = _gate(el[i, C_E2] * dx + el[i, C_E2 + 1] * dy, eps)[0]
            for r in range(3):
                out[r] *= g
    return dx, dy, dz, ox, oy, oz, k, dc


@njit(cache=True, error_model="numpy")
def belly_at(X, belly, par, out):
    """The belly's support and friction at the solution X into out (3): normal load, friction x, y."""
    for r in range(3):
        out[r] = 0.0
    ux, uy, up, uh = X[0], X[1], X[2], X[3]
    eps = par[P_EPS]
    if par[P_BODY] > 0.5:
        for p in range(belly.shape[0]):
            px, py = belly[p, B_X], belly[p, B_Y]
            dc = belly[p, B_SURF] - belly[p, B_Z] - uh - par[P_COS_PITCH] * py * X[4] + px * X[5]
            N = belly[p, B_KA] * immersed_depth(dc, belly[p, B_W1], belly[p, B_W2])[0]
            if belly[p, B_KC] > 0.0:
                N += belly[p, B_KC] * immersed_fraction(dc, belly[p, B_W1], belly[p, B_W2])[0]
            pz, cp, sp = belly[p, B_Z], par[P_COS_PITCH], par[P_SIN_PITCH]
            bx = ux - up * py + X[5] * pz + X[4] * sp * py
            by = uy + up * px - X[4] * (sp * px + cp * pz)
            bn = math.sqrt(bx * bx + by * by + eps * eps)
            out[0] += N
            out[1] -= par[P_MU] * N * bx / bn
            out[2] -= par[P_MU] * N * by / bn
        return
    N = par[P_BELLY_K] * smooth_positive(-uh, par[P_BELLY_W])[0] + \
        par[P_BELLY_C] * immersed_fraction(-uh, par[P_BELLY_W], 0.0)[0]
    out[0] = N
    for p in range(belly.shape[0]):
        px, py = belly[p, B_X], belly[p, B_Y]
        bx, by = ux - up * py, uy + up * px
        bn = math.sqrt(bx * bx + by * by + eps * eps)
        out[1] -= par[P_MU] * belly[p, B_SHARE] * N * bx / bn
        out[2] -= par[P_MU] * belly[p, B_SHARE] * N * by / bn


@njit(cache=True, error_model="numpy")
def settle(h, q, a, m, nu, att, par, parh, geo, fin_loc, fin_area, fin_size, fin_psi, fin_dpsi, hull, belly0, bel,
           hetero, zeta_field, surf_field, committed, stirred_at, el, scratch, servo, iters, X, work, J, Jt, M, jf, dF,
           guess, cold, scale, scale_r, lo, hi, cmd_err, dq_pred, Ratt):
    """The rigid body placed at its static sinkage with its joints at their starting angles, come to
    rest on its belly and hull: on a rough surface its belly is first buried in some places and clear
    of it in others, and its weight acts off the belly's centroid. The fins are set down unloaded (in
    RFT a fin that has not moved carries nothing). Balances with the joints held are repeated from the
    last one's pose until the height and the attitude no longer change; the height's unit is the
    spread of the surface under the belly, the distance it may have to rise or fall. att (2) is
    updated in place; returns (height, residual norm)."""
    uh_last = -par[P_SINK]
    n = 0.0
    parh[P_FIN_SCALE] = 0.0
    for j in range(4):
        cmd_err[j] = 0.0
        dq_pred[j] = 0.0
    zero = np.zeros(3)
    for _ in range(SETTLE_PASSES):
        attitude(att[0], att[1], Ratt)
        for i in range(3):
            parh[P_COM_L + i] = Ratt[i, 0] * par[P_COM] + Ratt[i, 1] * par[P_COM + 1] + Ratt[i, 2] * par[P_COM + 2]
        parh[P_COS_PITCH] = math.cos(att[1])
        parh[P_SIN_PITCH] = math.sin(att[1])
        parh[P_UH_LAST] = uh_last
        ne, dmax, pull, top_max = assemble(h, q, dq_pred, a, m, zero, att, uh_last, parh, geo, fin_loc, fin_area,
                                           fin_size, fin_psi, fin_dpsi, hull, belly0, bel, hetero, zeta_field,
                                           surf_field, False, committed, stirred_at, 0, el, scratch)
        unknowns(nu, dmax, pull, top_max, dq_pred, servo, par[P_BELLY_K], uh_last, att, parh, scale, scale_r, lo, hi,
                 cold)
        top, bottom = -np.inf, np.inf
        for p in range(bel.shape[0]):
            top = max(top, bel[p, B_SURF])
            bottom = min(bottom, bel[p, B_SURF])
        spread = top - bottom
        if spread <= 0.0:  # a flat ground: the body rests where it was placed
            break
        if spread > scale[3]:
            f = scale[3] / spread
            lo[3] *= f
            hi[3] *= f
            cold[3] *= f
            scale[3] = spread
        for j in range(nu):
            guess[j] = cold[j]
        guess[3] = uh_last / scale[3]
        n, _ = solve_substep(guess, cold, scale, lo, hi, nu, m, el, ne, bel, cmd_err, np.zeros(2 * m), scale_r, parh,
                             iters, X, work, J, Jt, M, jf, dF)
        att[0] += X[4]
        att[1] += X[5]
        moved = abs(X[3] - uh_last) + (abs(X[4]) + abs(X[5])) * par[P_LENGTH]
        uh_last = X[3]
        if moved < 1e-6 * par[P_LENGTH]:
            break
    parh[P_FIN_SCALE] = par[P_FIN_SCALE]
    return uh_last, n


@njit(parallel=True, cache=True, error_model="numpy")
def march(cmd, flags, par, geo, fin_loc, fin_area, fin_size, fin_psi, fin_dpsi, psi_tip, hull, belly0,
          zeta_field, surf_field, pose_out, q_out, torque_out, speed_out, defl_out, force_out, side_out,
          hull_out, belly_out, norm_out, iters_out):
    """Every rollout through its sub-steps, in order, rollouts in parallel.

    cmd (H, T + 1, 4): the joint commands, cmd[:, 0] the starting pose, cmd[:, k + 1] held during
    control step k; hull (n, N_HULL): the apex's and the rim's elements (body frame); belly0 (P, 5):
    the belly's points x, y, share of its area, extents x, y; zeta_field, surf_field (H, n, n): the
    heterogeneous ground's zeta multiplier and surface height (read only when flagged). Outputs per
    sub-step b (S = T x sub-steps): pose_out (H, S + 1, 6) x, y, height, roll, pitch, yaw after it
    (pose_out[:, 0] the start); q_out (H, S + 1, 4) joint angles; torque_out (H, S, 4) joint torque
    (N cm); speed_out (H, S, 4) joint speed (rad/s); defl_out (H, S, 2) fin-tip deflection (cm);
    force_out (H, S, 3) fin force on the body; side_out (H, S, 2, 3) per fin: its forward force on the
    body, its immersion-weighted motion through the grains and that of its own stroke (cm);
    hull_out (H, S, 5) the apex's and rim's force (3) and the belly's friction (2); belly_out (H, S)
    belly support; norm_out, iters_out (H, S) residual norm and Newton iterations."""
    H, T = cmd.shape[0], cmd.shape[1] - 1
    m = flags[F_MODES]
    nu = M0 + 2 * m
    nsub = flags[F_SUB]
    E = fin_loc.shape[0]
    nmax = 2 * E + hull.shape[0]
    P = belly0.shape[0]
    servo = flags[F_SERVO] == 1
    memory = flags[F_MEMORY] == 1
    hetero = flags[F_HETERO] == 1
    rigid = par[P_BODY] > 0.5
    nc = flags[F_NCELL] if memory else 1
    dt_ctrl = par[P_DT]
    sink = par[P_SINK]
    for h in prange(H):
        el = np.zeros((nmax, N_COL))
        bel = np.zeros((P, N_BELLY))
        for q_ in range(P):
            for c in range(3):
                bel[q_, c] = belly0[q_, c]
        work = np.zeros((7, nu + 20))
        scratch = (np.empty(15), np.empty((3, 3)), np.empty((3, 3)), np.empty(3), np.empty(3),
                   np.empty((3, 2 + MAX_MODES)), np.empty(6), np.empty((3, 3)), np.empty(3), np.empty(3))
        Ratt = np.empty((3, 3))
        jf = np.empty((3, 3))
        dF = np.empty((3, DF_COLS))
        fv = np.empty(3)
        bv = np.empty(3)
        parh = par.copy()
        J = np.empty((nu, nu))
        Jt = np.empty((nu, nu))
        M = np.empty((nu, nu + 1))
        X = np.zeros(nu)
        guess = np.zeros(nu)
        cold = np.zeros(nu)
        scale = np.ones(nu)
        scale_last = np.ones(NB)
        scale_r = np.ones(nu)
        lo = np.empty(nu)
        hi = np.empty(nu)
        cmd_err = np.zeros(4)
        dq_pred = np.zeros(4)
        dq = np.zeros(4)
        q = np.empty(4)
        qm = np.empty(4)
        a = np.zeros(2 * MAX_MODES)
        a0 = np.zeros(2 * MAX_MODES)
        Qj = np.zeros(4)
        pose_mid = np.zeros(3)
        att = np.zeros(2)
        committed = np.zeros((nc, nc))
        pending = np.zeros((nc, nc))
        stirred_at = np.full((nc, nc), -(1 << 30), dtype=np.int64)
        Fr, Rb, Rf, p, nrm, G = scratch[0], scratch[1], scratch[2], scratch[3], scratch[4], scratch[5]
        for j in range(4):
            q[j] = cmd[h, 0, j]
            q_out[h, 0, j] = q[j]
        x, y, psi = 0.0, 0.0, 0.0
        ux_last, uy_last, up_last = 0.0, 0.0, 0.0
        uh_last = -sink
        if rigid:  # placed on the ground, the body comes to rest before its first command
            uh_last, _ = settle(h, q, a, m, nu, att, par, parh, geo, fin_loc, fin_area, fin_size, fin_psi, fin_dpsi,
                                hull, belly0, bel, hetero, zeta_field, surf_field, committed, stirred_at, el, scratch,
                                servo, flags[F_ITERS], X, work, J, Jt, M, jf, dF, guess, cold, scale, scale_r, lo, hi,
                                cmd_err, dq_pred, Ratt)
            for j in range(nu):
                X[j] = 0.0
            pose_out[h, 0, 3] = att[0]
            pose_out[h, 0, 4] = att[1]
        pose_out[h, 0, 2] = uh_last
        # a hand reset leaves the ground the previous strokes loosened: stir it along the first steps'
        # commanded path with the body at rest at its static sinkage
        if memory and flags[F_PRESTIR] > 0:
            for k in range(min(flags[F_PRESTIR], T)):
                for s in range(nsub):
                    fr = (s + 0.5) / nsub
                    for side in range(2):
                        limb_frame(geo, cmd[h, k, side] * (1 - fr) + cmd[h, k + 1, side] * fr,
                                   cmd[h, k, 2 + side] * (1 - fr) + cmd[h, k + 1, 2 + side] * fr, Fr, Rb, Rf)
                        for e in range(E):
                            limb(geo, Fr, side, fin_loc[e], a[side * MAX_MODES:], 0, fin_psi[e], fin_dpsi[e], p, nrm, G)
                            surf = 0.0
                            if hetero:
                                surf = bilinear(surf_field, h, par[P_FIELD_ORIGIN], par[P_FIELD_CELL], p[0], p[1])
                            if surf - p[2] + sink > 0.0:
                                _mark(committed, p[0], p[1], p[0], p[1], surf - p[2] + sink, par[P_ORIGIN],
                                      par[P_CELL], nc)
                                stirred_at[_cell(p[0], par[P_ORIGIN], par[P_CELL], nc),
                                           _cell(p[1], par[P_ORIGIN], par[P_CELL], nc)] = -2
        b = 0
        for k in range(T):
            for s in range(nsub):
                # sub-step s of the control step, graded toward its start, where the servos move most
                dt = dt_ctrl * (((s + 1.0) / nsub) ** par[P_GRADE] - (s / nsub) ** par[P_GRADE])
                parh[P_DT] = dt
                parh[P_EPS] = par[P_EPS] * dt / dt_ctrl
                # predicted joint increments: an unloaded servo's; without the servo model, the path's
                for j in range(4):
                    if servo:
                        cmd_err[j] = cmd[h, k + 1, j] - q[j]
                        dq_pred[j] = servo_increment(cmd_err[j], 0.0, dt, par[P_W0], par[P_MARGIN], par[P_BAND])
                    else:
                        cmd_err[j] = (cmd[h, k + 1, j] - cmd[h, k, j]) * dt / dt_ctrl
                        dq_pred[j] = cmd_err[j]
                    qm[j] = q[j] + 0.5 * dq_pred[j]
                # the pose halfway through the sub-step, predicted from the last one's motion
                pose_mid[0] = x + 0.5 * (math.cos(psi) * ux_last - math.sin(psi) * uy_last)
                pose_mid[1] = y + 0.5 * (math.sin(psi) * ux_last + math.cos(psi) * uy_last)
                pose_mid[2] = psi + 0.5 * up_last
                if rigid:  # the centre of mass and the pitch's cosine at the last attitude
                    attitude(att[0], att[1], Ratt)
                    for i in range(3):
                        parh[P_COM_L + i] = (Ratt[i, 0] * par[P_COM] + Ratt[i, 1] * par[P_COM + 1]
                                             + Ratt[i, 2] * par[P_COM + 2])
                    parh[P_COS_PITCH] = math.cos(att[1])
                    parh[P_SIN_PITCH] = math.sin(att[1])
                    parh[P_UH_LAST] = uh_last
                ne, dmax, pull, top_max = assemble(h, qm, dq_pred, a, m, pose_mid, att, uh_last, parh, geo, fin_loc,
                                                   fin_area, fin_size, fin_psi, fin_dpsi, hull, belly0, bel, hetero,
                                                   zeta_field, surf_field, memory, committed, stirred_at, k, el,
                                                   scratch)
                belly_k = par[P_BELLY_K]
                if hetero and not rigid:
                    belly_k *= bilinear(zeta_field, h, par[P_FIELD_ORIGIN], par[P_FIELD_CELL], pose_mid[0],
                                        pose_mid[1])
                parh[P_BELLY_K] = belly_k
                unknowns(nu, dmax, pull, top_max, dq_pred, servo, belly_k, uh_last, att, parh, scale, scale_r, lo, hi,
                         cold)
                if b == 0:  # at rest where it was placed (or settled)
                    for j in range(nu):
                        guess[j] = cold[j]
                    guess[3] = uh_last / scale[3]
                else:  # the body relative to the fins' motion as in the last sub-step, the servos' loads
                    # as they were, the rest as predicted
                    for j in range(3):
                        guess[j] = X[j] / scale_last[j]
                    guess[3] = uh_last / scale[3]  # the height as it was
                    for j in range(4, NB):  # the attitude turning on as it did
                        guess[j] = min(max(X[j] / scale[j], lo[j]), hi[j]) if rigid else 0.0
                    for j in range(J0, nu):
                        guess[j] = X[j] if (servo and j < M0) else cold[j]
                for s2 in range(2):
                    for kk in range(m):
                        a0[s2 * m + kk] = a[s2 * MAX_MODES + kk]
                nrm_b, its = solve_substep(guess, cold, scale, lo, hi, nu, m, el, ne, bel, cmd_err, a0, scale_r,
                                           parh, flags[F_ITERS], X, work, J, Jt, M, jf, dF)
                norm_out[h, b] = nrm_b
                iters_out[h, b] = its
                for j in range(4):  # the joints' increments
                    dq[j] = servo_increment(cmd_err[j], X[J0 + j], dt, par[P_W0], par[P_MARGIN], par[P_BAND]) \
                        if servo else X[J0 + j]
                # the forces at the solution: the fins' on the body and on the joints, the hull's
                ux, uy, up, uh = X[0], X[1], X[2], X[3]
                for j in range(4):
                    Qj[j] = 0.0
                for c in range(3):
                    force_out[h, b, c] = 0.0
                for c in range(5):
                    hull_out[h, b, c] = 0.0
                for s2 in range(2):
                    for c in range(3):
                        side_out[h, b, s2, c] = 0.0
                nG = 2 + m
                c0 = math.cos(psi + 0.5 * up)
                s0 = math.sin(psi + 0.5 * up)
                for i in range(ne):
                    side = int(el[i, C_SIDE])
                    dx, dy, dz, ox, oy, oz, kval, dc = solved_element(el, i, X, dq, m, parh, parh[P_EPS], fv, jf)
                    if kval <= 0.0:
                        continue
                    if side < 0:
                        for c in range(3):
                            hull_out[h, b, c] += fv[c]
                        continue
                    for c in range(3):
                        force_out[h, b, c] += fv[c]
                    side_out[h, b, side, 0] += fv[0]
                    side_out[h, b, side, 1] += kval * math.sqrt(dx * dx + dy * dy + dz * dz)
                    side_out[h, b, side, 2] += kval * math.sqrt(ox * ox + oy * oy + oz * oz)
                    Qj[side] += fv[0] * el[i, C_G] + fv[1] * el[i, C_G + nG] + fv[2] * el[i, C_G + 2 * nG]
                    Qj[2 + side] += fv[0] * el[i, C_G + 1] + fv[1] * el[i, C_G + nG + 1] + fv[2] * el[i, C_G + 2 * nG + 1]
                    if memory:  # the ground this element moved through is loosened down to its lowest point
                        px0, py0 = el[i, C_PM] - 0.5 * dx, el[i, C_PM + 1] - 0.5 * dy
                        px1, py1 = el[i, C_PM] + 0.5 * dx, el[i, C_PM + 1] + 0.5 * dy
                        _mark(pending, x + c0 * px0 - s0 * py0, y + s0 * px0 + c0 * py0, x + c0 * px1 - s0 * py1,
                              y + s0 * px1 + c0 * py1, dc + el[i, C_HZ] + el[i, C_HZ + 1], par[P_ORIGIN],
                              par[P_CELL], nc)
                belly_at(X, bel, parh, bv)
                belly_out[h, b] = bv[0]
                hull_out[h, b, 3] = bv[1]
                hull_out[h, b, 4] = bv[2]
                for j in range(4):  # the torque each joint supplies: minus the medium's generalised force
                    speed_out[h, b, j] = dq[j] / dt
                    torque_out[h, b, j] = -Qj[j]
                # the new state
                x += c0 * ux - s0 * uy
                y += s0 * ux + c0 * uy
                psi += up
                if rigid:
                    att[0] += X[4]
                    att[1] += X[5]
                pose_out[h, b + 1, 0] = x
                pose_out[h, b + 1, 1] = y
                pose_out[h, b + 1, 2] = uh
                pose_out[h, b + 1, 3] = att[0]
                pose_out[h, b + 1, 4] = att[1]
                pose_out[h, b + 1, 5] = psi
                for j in range(4):
                    q[j] += dq[j]
                    q_out[h, b + 1, j] = q[j]
                for s2 in range(2):
                    tip = 0.0
                    for kk in range(m):
                        a[s2 * MAX_MODES + kk] += X[M0 + s2 * m + kk]
                        tip += a[s2 * MAX_MODES + kk] * psi_tip[kk]
                    defl_out[h, b, s2] = tip
                ux_last, uy_last, up_last, uh_last = ux, uy, up, uh
                for j in range(NB):
                    scale_last[j] = scale[j]
                b += 1
            if memory:  # what this control step stirred counts from the next one on
                for i in range(nc):
                    for j in range(nc):
                        if pending[i, j] > 0.0:
                            committed[i, j] = max(committed[i, j], pending[i, j])
                            stirred_at[i, j] = k
                            pending[i, j] = 0.0
