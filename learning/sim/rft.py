"""Resistive force theory element laws, vectorised over any batch shape (the compiled law itself,
`element_force`, lives with the rest of the compiled code in `kernel`).

2D RFT (Li, Zhang & Goldman, Science 339:1408, 2013): the stress on a plate element at depth |z| is
zeta * alpha_hat(beta, gamma) * |z|, with the generic 9-term Fourier fit of the supplementary
Table S2. The sideways projection for plates moving partly edgewise follows Treers, Cao & Stuart
(IEEE RA-L 6(2), 2021). Angles in radians; coefficient tables normalised so A + B terms sum to 1.
"""
from __future__ import annotations

import numpy as np

from learning.sim.kernel import plate_forces

# A00, A10, B11, B01, B-11, C11, C01, C-11, D10  (Li et al. 2013, Table S2)
GENERIC = np.array([0.206, 0.169, 0.212, 0.358, 0.055, -0.124, 0.253, 0.007, 0.088])
POPPY_LP = np.array([0.051, 0.047, 0.053, 0.083, 0.020, -0.026, 0.057, 0.000, 0.025])  # N/cm^3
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
    plate_forces(np.ascontiguousarray(v.reshape(-1, 3)), np.ascontiguousarray(e2b), np.ascontiguousarray(ab),
                  float(coef[5] + coef[6] + coef[7]), np.ascontiguousarray(k), 0.0, out)
    return out.reshape(shape + (3,))
