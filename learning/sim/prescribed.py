"""The simulator's fins along a prescribed path: the body held still at a given height, the joints
following given angles, and each fin bending as the simulator bends it.

Per window of the path this is the simulator's own sub-step balance (`kernel.assemble`,
`kernel.residual`) with the body's and the joints' unknowns fixed: what is left are the fins' bending
increments, K a = the medium's generalised force on each mode, with the elements' position,
orientation and depth from the deflected shape and the bending increment moving them through the
sand. A rigid fin (no modes) is the same march with nothing to solve. Units: cm, N, rad, s.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import learning.sim.kernel as K
from learning.sim.crawler import Crawler

NEWTON_ITERS = 40
NEWTON_TOL = 1e-10  # N: on the modal balance


@dataclass(frozen=True)
class PrescribedStroke:
    force: np.ndarray  # (S, 3) N: the medium's force on both fins over each window (body axes, z up)
    amplitudes: np.ndarray  # (S, 2, m) cm: bending amplitudes of each fin at the end of each window
    tip: np.ndarray  # (S, 2) cm: each fin's tip deflection along its normal
    residual: np.ndarray  # (S,) N: the modal balance left after the solve


def window_parameters(crawler: Crawler, dt: float) -> np.ndarray:
    """The kernel's parameters for one window of dt seconds with the body held: the regulariser
    scaled to the window as the march scales it to a sub-step; no weight, belly or servo, so that the
    body's rows hold the fins' force alone; no element left out for its height."""
    par, _ = crawler.parameters()
    par = par.copy()
    par[K.P_EPS] = par[K.P_EPS] * dt / par[K.P_DT]
    par[K.P_DT] = dt
    par[K.P_WEIGHT] = par[K.P_BELLY_K] = par[K.P_BELLY_C] = par[K.P_TAU] = 0.0
    par[K.P_BODY] = 0.0  # the body held level
    par[K.P_MARGIN_Z] = 1e30
    return par


def prescribed_stroke(crawler: Crawler, q: np.ndarray, durations: np.ndarray, height_cm: float) -> PrescribedStroke:
    """March the fins along joint angles q (S + 1, 4) (kernel order: fin left, fin right, base left,
    base right), window k taking durations[k] s from q[k] to q[k + 1], with the body still at height
    height_cm (the belly's underside above the surface; negative: the surface above it).

    Homogeneous ground without memory only (the ground fields and the memory grid follow a moving
    body's rollout, which this is not)."""
    med = crawler.medium
    if med.heterogeneous or med.memory_kappa > 0:
        raise ValueError(f"prescribed_stroke: medium {med.name} must be homogeneous and without memory "
                         f"(heterogeneity and memory switched off)")
    q = np.asarray(q, dtype=float)
    durations = np.asarray(durations, dtype=float)
    if q.ndim != 2 or q.shape[1] != 4 or len(durations) != len(q) - 1:
        raise ValueError(f"prescribed_stroke: q {q.shape} and durations {durations.shape} must be (S + 1, 4) and (S,)")
    m = crawler.fin.modes
    nu = K.M0 + 2 * m
    E = len(crawler.fin_pts)
    psi = np.ascontiguousarray(crawler.fin_psi if m else np.zeros((E, 1)))
    dpsi = np.ascontiguousarray(crawler.fin_dpsi if m else np.zeros((E, 1)))
    tip = crawler.fin.psi_tip if m else np.zeros(0)
    el = np.zeros((2 * E, K.N_COL))
    scratch = (np.empty(15), np.empty((3, 3)), np.empty((3, 3)), np.empty(3), np.empty(3),
               np.empty((3, 2 + K.MAX_MODES)), np.empty(6), np.empty((3, 3)), np.empty(3), np.empty(3))
    work = (np.empty(3), np.empty((3, 3)), np.empty((3, K.DF_COLS)), np.zeros(nu + 20))
    no_hull, no_belly, no_rows = np.zeros((0, K.N_HULL)), np.zeros((0, 5)), np.zeros((0, K.N_BELLY))
    no_field, no_grid = np.zeros((1, 2, 2)), (np.zeros((1, 1)), np.zeros((1, 1), dtype=np.int64))
    ones = np.ones(nu)
    a = np.zeros(2 * K.MAX_MODES)
    S = len(durations)
    force, amps, tips, left = np.zeros((S, 3)), np.zeros((S, 2, m)), np.zeros((S, 2)), np.zeros(S)
    r, J = np.zeros(nu), np.zeros((nu, nu))

    def balance(X, par, ne, a0):
        K.residual(X, nu, m, el, ne, no_rows, X[K.J0:K.M0].copy(), a0, ones, par, 1.0, True, r, J, *work)
        return r[K.M0:], J[K.M0:, K.M0:]

    for k in range(S):
        dq = q[k + 1] - q[k]
        par = window_parameters(crawler, durations[k])
        ne = K.assemble(0, q[k] + 0.5 * dq, dq, a, m, np.zeros(3), np.zeros(2), height_cm, par, crawler.geo,
                        np.ascontiguousarray(crawler.fin_pts), crawler.fin_area, np.ascontiguousarray(crawler.fin_size),
                        psi, dpsi, no_hull, no_belly, no_rows, False, no_field, no_field, False, *no_grid, 0, el,
                        scratch)[0]
        a0 = np.concatenate([a[:m], a[K.MAX_MODES:K.MAX_MODES + m]])
        X = np.concatenate([[0.0, 0.0, 0.0, height_cm, 0.0, 0.0], dq, np.zeros(2 * m)])
        res, jac = balance(X, par, ne, a0)
        for _ in range(NEWTON_ITERS if m else 0):
            if np.abs(res).max() <= NEWTON_TOL:
                break
            step = np.linalg.solve(jac, -res)
            t, base = 1.0, np.abs(res).max()
            while True:  # backtracking: the modal balance must improve
                trial = X.copy()
                trial[K.M0:] += t * step
                res, jac = balance(trial, par, ne, a0)
                if np.abs(res).max() < base or t < 1e-6:
                    X = trial
                    break
                t *= 0.5
        left[k] = np.abs(res).max() if m else 0.0
        force[k] = (r[0], r[1], r[3])  # the body's rows: the fins alone (no weight, belly or apex)
        for side in range(2):
            a[side * K.MAX_MODES:side * K.MAX_MODES + m] += X[K.M0 + side * m:K.M0 + (side + 1) * m]
            amps[k, side] = a[side * K.MAX_MODES:side * K.MAX_MODES + m]
            tips[k, side] = amps[k, side] @ tip if m else 0.0
    return PrescribedStroke(force, amps, tips, left)
