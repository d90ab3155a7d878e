"""Resistive force theory element laws, vectorised over any batch shape.

2D RFT (Li, Zhang & Goldman, Science 339:1408, 2013): the stress on a plate element at depth |z| is
zeta * alpha_hat(beta, gamma) * |z|, with the generic 9-term Fourier fit of the supplementary
Table S2. The sideways projection for plates moving partly edgewise follows Treers, Cao & Stuart
(IEEE RA-L 6(2), 2021). Angles in radians; coefficient tables normalised so A + B terms sum to 1.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

# A00, A10, B11, B01, B-11, C11, C01, C-11, D10  (Li et al. 2013, Table S2)
GENERIC = np.array([0.206, 0.169, 0.212, 0.358, 0.055, -0.124, 0.253, 0.007, 0.088])
POPPY_LP = np.array([0.051, 0.047, 0.053, 0.083, 0.020, -0.026, 0.057, 0.000, 0.025])  # N/cm^3
# the element law may reorder sums and use reciprocals, never assume away NaN or infinity
FAST = {"contract", "arcp", "reassoc", "nsz"}

POPPY_CP = np.array([0.094, 0.092, 0.092, 0.151, 0.035, -0.039, 0.086, 0.018, 0.046])  # N/cm^3


def normalised(table: np.ndarray) -> tuple[np.ndarray, float]:
    """(coefficients scaled so the A and B terms sum to 1, zeta = that sum)."""
    zeta = float(table[:5].sum())
    return table / zeta, zeta


def alpha_from_trig(coef: np.ndarray, c2b, s2b, cg, sg):
    """(alpha_x, alpha_z) from cos 2beta, sin 2beta, cos gamma, sin gamma (no trig calls)."""
    A00, A10, B11, B01, Bm11, C11, C01, Cm11, D10 = coef
    s_p = s2b * cg + c2b * sg  # sin(2beta + gamma)
    s_m = -s2b * cg + c2b * sg  # sin(-2beta + gamma)
    c_p = c2b * cg - s2b * sg  # cos(2beta + gamma)
    c_m = c2b * cg + s2b * sg  # cos(-2beta + gamma)
    az = A00 + A10 * c2b + B11 * s_p + B01 * sg + Bm11 * s_m
    ax = C11 * c_p + C01 * cg + Cm11 * c_m + D10 * s2b
    return ax, az


def alpha(beta, gamma, coef: np.ndarray = GENERIC):
    """(alpha_x, alpha_z) at plate tilt beta and velocity angle gamma (rad), any shapes.

    For |gamma| > 90° the mirror rule alpha_z(b, g) = alpha_z(-b, pi - g),
    alpha_x(b, g) = -alpha_x(-b, pi - g) applies."""
    beta = np.asarray(beta, dtype=float)
    gamma = np.asarray(gamma, dtype=float)
    gamma = np.arctan2(np.sin(gamma), np.cos(gamma))  # wrap to (-pi, pi]
    mirror = np.abs(gamma) > np.pi / 2
    b = np.where(mirror, -beta, beta)
    g = np.where(mirror, np.sign(gamma) * np.pi - gamma, gamma)
    ax, az = alpha_from_trig(coef, np.cos(2 * b), np.sin(2 * b), np.cos(g), np.sin(g))
    return np.where(mirror, -ax, ax), az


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


@njit(cache=True)
def f23(x):
    return _lookup(F23_TABLE, x)[0]


@njit(cache=True)
def f1(x):
    return _lookup(F1_TABLE, x)[0]


def plate_angles(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(e2b (..., 2), cos 2beta, sin 2beta) of plates with unit normals (..., 3), for motion along
    +e2b: e2b is the horizontal projection of the normal (zero for a horizontal plate, whose e2 then
    follows the motion) and beta the tilt in the (e2b, z) plane, positive with the end ahead raised."""
    normal = np.asarray(normal, dtype=float)
    nh = np.linalg.norm(normal[..., :2], axis=-1)
    flat = nh < 1e-9
    e2b = np.where(flat[..., None], 0.0, normal[..., :2] / np.maximum(nh, 1e-30)[..., None])
    n2, nz = np.where(flat, 0.0, nh), normal[..., 2]
    th, tz = nz, -n2
    neg = th < 0
    th, tz = np.where(neg, -th, th), np.where(neg, -tz, tz)
    tl = np.maximum(np.hypot(th, tz), 1e-30)
    cb, sb = th / tl, tz / tl
    return e2b, cb * cb - sb * sb, 2 * sb * cb


def tilt_terms(coef: np.ndarray, c2b: np.ndarray, s2b: np.ndarray) -> np.ndarray:
    """(..., 6) terms with alpha_z = a0 + a1 sin g + a2 s cos g and alpha_x = a3 cos g + s (a4 sin g + a5),
    s = +1 for motion along +e2b and -1 against it (beta changes sign): the fit's sin(2b +- g) and
    cos(2b +- g) expanded in sin/cos of 2b and g, so no trigonometry is left per evaluation."""
    A00, A10, B11, B01, Bm11, C11, C01, Cm11, D10 = coef
    return np.stack([A00 + A10 * c2b, (B11 + Bm11) * c2b + B01, (B11 - Bm11) * s2b,
                     (C11 + Cm11) * c2b + C01, (Cm11 - C11) * s2b, D10 * s2b], axis=-1)


@njit(cache=True, fastmath=FAST)
def element_force(dx, dy, dz, e2x, e2y, a0, a1, a2, a3, a4, a5, alpha1, k, eps, out, jac, want_jac):
    """Force on one plate element displaced by (dx, dy, dz), into out (3,), z up:
        F = k reg [f23(|v23|) (-alpha_x e2 + alpha_z z) - f1(|v1|) alpha_1 sgn(v1) e1],
    k = zeta |z| area, reg = |d| / sqrt(|d|^2 + eps^2); e2 the horizontal projection of the normal
    flipped along the motion, e1 = e2 x z, v = d / |d| split into v1 (along e1) and v23 (Treers 2021).
    With want_jac, jac (3, 2) receives dF / d(dx, dy), the exact derivative of this law (the
    tables' slopes included). A horizontal plate (e2 = 0) has e2 along the motion."""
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
def _plate_forces(d, e2, ab, alpha1, k, eps, out):
    f = np.empty(3)
    jac = np.empty((3, 2))
    for i in range(d.shape[0]):
        element_force(d[i, 0], d[i, 1], d[i, 2], e2[i, 0], e2[i, 1], ab[i, 0], ab[i, 1], ab[i, 2], ab[i, 3],
                      ab[i, 4], ab[i, 5], alpha1, k[i], eps, f, jac, False)
        out[i, 0] = f[0]
        out[i, 1] = f[1]
        out[i, 2] = f[2]


def plate_force(normal, velocity, depth, area, zeta, coef: np.ndarray = GENERIC, reg=None) -> np.ndarray:
    """Force on thin plate elements, batched over any leading shape (the simulator's element law).

    normal (..., 3) unit plate normals; velocity (..., 3) displacements or velocities, any length;
    depth (...) >= 0 below the surface; area, zeta (...) broadcastable; reg (...) an optional factor
    in [0, 1] on the magnitude. Returns (..., 3), z up."""
    v = np.asarray(velocity, dtype=float)
    shape = v.shape[:-1]
    n = np.broadcast_to(np.asarray(normal, dtype=float), shape + (3,)).reshape(-1, 3)
    e2b, c2b, s2b = plate_angles(n)
    ab = tilt_terms(np.asarray(coef, dtype=float), c2b, s2b)
    k = np.broadcast_to(np.asarray(zeta, dtype=float) * np.asarray(depth, dtype=float) * np.asarray(area, dtype=float)
                        * (1.0 if reg is None else np.asarray(reg, dtype=float)), shape).reshape(-1)
    out = np.empty((k.size, 3))
    coef = np.asarray(coef, dtype=float)
    _plate_forces(np.ascontiguousarray(v.reshape(-1, 3)), np.ascontiguousarray(e2b), np.ascontiguousarray(ab),
                  float(coef[5] + coef[6] + coef[7]), np.ascontiguousarray(k), 0.0, out)
    return out.reshape(shape + (3,))
