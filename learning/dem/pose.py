"""A free rigid body in quasi-static balance: its pose, rigid motions as screws, wrenches, and the
pose increment that balances a measured wrench (pure math, no LIGGGHTS). Units SI (m, N, rad).

Pose: a body-frame point l is at R l + o in the world (o the body frame's origin, the centre of
the belly's underside; x forward, y left, z up). A pose increment about the centre of mass c is
u = (dc (3,), w (3,)): c' = c + dc, R' = exp(w) R (w a rotation vector in world axes).

Balance (quasi-static, the six rows of Newton-Euler without inertia): the grains' force F and
moment M about c, plus the weight, plus any external wrench, vanish. The increment is found by a
fixed-point iteration preconditioned with a stiffness K (6, 6; N/m, N m/rad), u <- u + K^-1 r(u): a
residual r pushes the body the way r points, by r over how stiff the ground is; K is updated by a
BFGS secant (the wrench change per pose change of two runs from the same start), kept positive
definite and within a band around the first estimate, so a noisy secant cannot turn the iteration round."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from learning.dem.geometry import Slide, Turn, rotation_matrix


def rotvec(w: np.ndarray) -> np.ndarray:
    """exp of a rotation vector w (3,) rad: Rodrigues' matrix (3, 3)."""
    w = np.asarray(w, dtype=float)
    a = float(np.linalg.norm(w))
    return np.eye(3) if a < 1e-15 else rotation_matrix(w / a, a)


def log_rotation(R: np.ndarray) -> np.ndarray:
    """The rotation vector (3,) of a rotation matrix, angle in [0, pi]."""
    R = np.asarray(R, dtype=float)
    cos = np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)
    angle = float(np.arccos(cos))
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-9:
        return 0.5 * v
    if np.pi - angle < 1e-6:  # near a half turn: the axis from the symmetric part
        k = int(np.argmax(np.diag(R)))
        axis = (R[:, k] + np.eye(3)[k]) / np.sqrt(2.0 * (1.0 + R[k, k]))
        return angle * axis
    return angle * v / (2.0 * np.sin(angle))


def euler_zyx(R: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) rad of R = Rz(yaw) Ry(pitch) Rx(roll); pitch > 0 lowers the nose."""
    R = np.asarray(R, dtype=float)
    return np.array([np.arctan2(R[2, 1], R[2, 2]), -np.arcsin(np.clip(R[2, 0], -1, 1)), np.arctan2(R[1, 0], R[0, 0])])


@dataclass(frozen=True)
class Pose:
    R: np.ndarray  # (3, 3)
    o: np.ndarray  # (3,) m

    def world(self, pts: np.ndarray) -> np.ndarray:
        """Body-frame points (..., 3) in the world."""
        return np.asarray(pts, dtype=float) @ self.R.T + self.o

    def moved(self, u: np.ndarray, com: np.ndarray) -> "Pose":
        """The pose after the increment u (6,) about the body-frame centre of mass `com` (3,)."""
        u = np.asarray(u, dtype=float)
        c = self.world(com) + u[:3]
        R = rotvec(u[3:]) @ self.R
        return Pose(R, c - R @ np.asarray(com, dtype=float))

    def coordinates(self) -> np.ndarray:
        """(x, y, z, roll, pitch, yaw) of the body frame's origin."""
        return np.concatenate([self.o, euler_zyx(self.R)])


def level(z: float = 0.0) -> Pose:
    return Pose(np.eye(3), np.array([0.0, 0.0, float(z)]))


def relative(a_R: np.ndarray, a_d: np.ndarray, b_R: np.ndarray, b_d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The world motion (Q, t), p -> Q p + t, that takes a part placed by (a_R, a_d) to (b_R, b_d)."""
    Q = np.asarray(b_R) @ np.asarray(a_R).T
    return Q, np.asarray(b_d) - Q @ np.asarray(a_d)


def screw(Q: np.ndarray, t: np.ndarray, duration: float) -> tuple[Turn | None, Slide | None]:
    """Chasles: the rigid motion p -> Q p + t as a turn about a fixed line and a slide along that
    line, played together over `duration` s (the two commute, so either order of superposition in
    LIGGGHTS gives the same path). A motion without rotation is a slide alone; parts below 1e-12
    are left out (None)."""
    w = log_rotation(Q)
    angle = float(np.linalg.norm(w))
    t = np.asarray(t, dtype=float)
    if angle < 1e-9:
        return None, (Slide(tuple(t / duration), duration) if np.linalg.norm(t) > 1e-12 else None)
    axis = w / angle
    along = float(t @ axis)
    across = t - along * axis
    # the line's point c solves (I - Q) c = across in the plane normal to the axis (minimum norm)
    c = np.linalg.lstsq(np.eye(3) - Q, across, rcond=None)[0]
    c = c - (c @ axis) * axis
    turn = Turn(tuple(c), tuple(axis), angle, duration)
    slide = Slide(tuple(along * axis / duration), duration) if abs(along) > 1e-12 else None
    return turn, slide


def apply_screw(turn: Turn | None, slide: Slide | None, p: np.ndarray) -> np.ndarray:
    """Points p (..., 3) after a screw of `screw` (the check of the decomposition)."""
    p = np.asarray(p, dtype=float)
    if turn is not None:
        o = np.asarray(turn.origin)
        p = (p - o) @ rotation_matrix(turn.axis, turn.angle).T + o
    if slide is not None:
        p = p + np.asarray(slide.velocity) * slide.duration
    return p


def wrench(points: np.ndarray, forces: np.ndarray, about: np.ndarray) -> np.ndarray:
    """(F (3,), M (3,)) of forces (N, 3) N acting at points (N, 3) m, moment about `about` (3,):
    M = sum (p - about) x f."""
    f = np.asarray(forces, dtype=float).reshape(-1, 3)
    r = np.asarray(points, dtype=float).reshape(-1, 3) - np.asarray(about, dtype=float)
    return np.concatenate([f.sum(axis=0), np.cross(r, f).sum(axis=0)])


def weight_wrench(mass_kg: float, g: float = 9.81) -> np.ndarray:
    """The weight as a wrench about the centre of mass: (0, 0, -m g, 0, 0, 0)."""
    return np.array([0.0, 0.0, -mass_kg * g, 0.0, 0.0, 0.0])


@dataclass(frozen=True)
class Balance:
    """When a wrench counts as balanced and how far one iteration may move the body."""

    weight: float  # N: the scale of the force rows
    length: float  # m: the scale of the moment rows (moment / length compares with the force)
    tol: float = 0.1  # of the weight, on every row (moments over `length`)
    max_shift: float = 0.01  # m: largest change of the centre of mass per iteration
    max_turn: float = 0.1  # rad: largest change of attitude per iteration
    band: float = 30.0  # a secant stiffness is kept within a factor `band` of the first estimate (norms)
    soften: float = 4.0  # where the grains did not resist a step, the next one is this much longer

    def scaled(self, r: np.ndarray) -> np.ndarray:
        r = np.asarray(r, dtype=float)
        return np.concatenate([r[:3], r[3:] / self.length]) / self.weight

    def balanced(self, r: np.ndarray) -> bool:
        return bool(np.abs(self.scaled(r)).max() <= self.tol)


def step(u: np.ndarray, r: np.ndarray, K: np.ndarray, balance: Balance) -> np.ndarray:
    """The next increment u + K^-1 r (K (6, 6) the ground's stiffness about the centre of mass, N/m
    and N m/rad), its translation cut back to at most max_shift and its rotation to max_turn (each on
    its own, so a noisy moment cannot hold back the centre of mass)."""
    du = np.linalg.solve(np.asarray(K, dtype=float), np.asarray(r, dtype=float))
    du[:3] /= max(np.linalg.norm(du[:3]) / balance.max_shift, 1.0)
    du[3:] /= max(np.linalg.norm(du[3:]) / balance.max_turn, 1.0)
    return np.asarray(u, dtype=float) + du


def secant(K: np.ndarray, K0: np.ndarray, u0: np.ndarray, r0: np.ndarray, u1: np.ndarray, r1: np.ndarray,
           balance: Balance) -> np.ndarray:
    """The BFGS update of the stiffness from two runs (u0, r0), (u1, r1) from the same start, so that
    K (u1 - u0) = -(r1 - r0) and K stays symmetric positive definite (Nocedal & Wright, Numerical
    Optimization, 2006, eq. 6.19). Where the wrench did not resist the change (y.s <= 0: no contact,
    or noise) the ground is taken `soften` times softer, so the next step goes that much farther;
    an update that would take K more than `band` times from K0 is not made."""
    s, y = np.asarray(u1) - np.asarray(u0), -(np.asarray(r1) - np.asarray(r0))
    K = np.asarray(K, dtype=float)
    Ks = K @ s
    if y @ s <= 1e-12 * np.linalg.norm(y) * np.linalg.norm(s) or s @ Ks <= 0:
        soft = K / balance.soften
        return soft if np.linalg.norm(soft) >= np.linalg.norm(K0) / balance.band else K
    new = K + np.outer(y, y) / (y @ s) - np.outer(Ks, Ks) / (s @ Ks)
    ratio = np.linalg.norm(new) / np.linalg.norm(K0)
    return new if 1.0 / balance.band <= ratio <= balance.band else K


@dataclass(frozen=True)
class Solve:
    u: np.ndarray  # (6,) the accepted increment
    residual: np.ndarray  # (6,) its wrench
    k: np.ndarray  # (6, 6) the stiffness after the last secant
    iterations: int
    converged: bool
    result: object  # what the accepted run returned besides its wrench
    history: tuple[tuple[np.ndarray, np.ndarray], ...]  # (u, r) of every run


def solve(run, u0: np.ndarray, k0: np.ndarray, balance: Balance, max_iterations: int, k_start=None) -> Solve:
    """Iterate a stretch to its balance: run(u) plays the stretch with the body moved by u and
    returns (the residual wrench (6,) about the centre of mass, anything else). The accepted run is
    the last one, or the first balanced one."""
    k = np.array(k0 if k_start is None else k_start, dtype=float)
    u = np.asarray(u0, dtype=float)
    history = []
    for it in range(max_iterations):
        r, result = run(u)
        r = np.asarray(r, dtype=float)
        history.append((u, r))
        if balance.balanced(r) or it + 1 == max_iterations:
            return Solve(u, r, k, it + 1, balance.balanced(r), result, tuple(history))
        if len(history) >= 2:
            k = secant(k, k0, *history[-2], *history[-1], balance)
        u = step(u, r, k, balance)
    raise AssertionError("unreachable: max_iterations >= 1")
