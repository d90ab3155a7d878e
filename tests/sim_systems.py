"""One sub-step's force balance of a crawler at a given state, for the tests of its residual, Jacobian
and generalised forces (the kernel's march builds the same systems)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import learning.sim.kernel as K
from learning.sim.crawler import Crawler


@dataclass
class SubstepSystem:
    crawler: Crawler
    el: np.ndarray
    ne: int
    nu: int
    m: int
    par: np.ndarray
    scale: np.ndarray
    scale_r: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    cold: np.ndarray
    cmd_err: np.ndarray
    a0: np.ndarray
    belly: np.ndarray

    def residual(self, X, jac=True):
        r, J = np.zeros(self.nu), np.zeros((self.nu, self.nu))
        K.residual(np.asarray(X, float), self.nu, self.m, self.el, self.ne, self.belly, self.cmd_err, self.a0,
                   self.scale_r, self.par, 1.0, jac, r, J, np.empty(3), np.empty((3, 3)),
                   np.empty((3, K.DF_COLS)), np.zeros(self.nu + 20))
        return r, J

    def solve(self):
        X, work = np.zeros(self.nu), np.zeros((7, self.nu + 20))
        n, it = K.solve_substep(self.cold.copy(), self.cold, self.scale, self.lo, self.hi, self.nu, self.m, self.el,
                                self.ne, self.belly, self.cmd_err, self.a0, self.scale_r, self.par, 25, X, work,
                                np.empty((self.nu, self.nu)), np.empty((self.nu, self.nu)),
                                np.empty((self.nu, self.nu + 1)), np.empty((3, 3)), np.empty((3, K.DF_COLS)))
        return X, n, it

    def _displacement(self, i, X):
        nG = 2 + self.m
        side = int(self.el[i, K.C_SIDE])
        body = np.array(K._body_motion(np.asarray(X, float), *self.el[i, K.C_PM:K.C_PM + 3], self.par[K.P_COS_PITCH],
                                       self.par[K.P_SIN_PITCH], self.par[K.P_UH_LAST], self.par[K.P_BODY] > 0.5))
        own = np.zeros(3)
        if side >= 0:
            xs = [X[K.J0 + side], X[K.J0 + 2 + side]] + [X[K.M0 + side * self.m + k] for k in range(self.m)]
            for c, xc in enumerate(xs):
                own += np.array([self.el[i, K.C_G + r * nG + c] for r in range(3)]) * xc
        return body + own, own

    def element_forces(self, X):
        """(forces (n, 3), their row in `positions`) of the fin elements at X (joint increments given)."""
        forces, rows = [], []
        f, jac = np.empty(3), np.empty((3, 3))
        E = len(self.crawler.fin_pts)
        for i in range(self.ne):
            side = int(self.el[i, K.C_SIDE])
            if side < 0:
                continue
            d, own = self._displacement(i, X)
            dc = self.el[i, K.C_SURF] - (self.el[i, K.C_PM + 2] + 0.5 * (own[2] - self.el[i, K.C_DP + 2])) - X[3]
            if self.par[K.P_BODY] > 0.5:
                dc += -self.par[K.P_COS_PITCH] * self.el[i, K.C_PM + 1] * X[4] + self.el[i, K.C_PM] * X[5]
            k = self.el[i, K.C_KA] * K.immersed_depth(dc, self.el[i, K.C_HZ], self.el[i, K.C_HZ + 1])[0]
            K.element_force(*d, self.el[i, K.C_E2], self.el[i, K.C_E2 + 1], *self.el[i, K.C_AB:K.C_AB + 6],
                            self.par[K.P_ALPHA1], k, self.par[K.P_EPS], f, jac, False)
            forces.append(f.copy())
            rows.append(side * E + int(self.el[i, K.C_ELEM]))
        return np.array(forces), np.array(rows)

    def generalised_forces(self, X):
        """Q_j = sum_e F_e . G_e,j, from the kernel's analytic columns G."""
        forces, rows = self.element_forces(X)
        Q = np.zeros(4)
        nG = 2 + self.m
        fin = [i for i in range(self.ne) if self.el[i, K.C_SIDE] >= 0]
        for f, i in zip(forces, fin):
            side = int(self.el[i, K.C_SIDE])
            for c, j in ((0, side), (1, 2 + side)):
                Q[j] += sum(f[r] * self.el[i, K.C_G + r * nG + c] for r in range(3))
        return Q

    def positions(self, q):
        """Positions (2 E, 3) of every fin element at joint angles q (4), from the kinematic chain."""
        c = self.crawler
        E = len(c.fin_pts)
        out = np.empty((2 * E, 3))
        Fr, Rb, Rf, p, n, G = (np.empty(15), np.empty((3, 3)), np.empty((3, 3)), np.empty(3), np.empty(3),
                               np.empty((3, 2 + K.MAX_MODES)))
        a = np.zeros(K.MAX_MODES)
        for side in range(2):
            K.limb_frame(c.geo, q[side], q[2 + side], Fr, Rb, Rf)
            for e in range(E):
                K.limb(c.geo, Fr, side, np.ascontiguousarray(c.fin_pts[e]), a, 0, np.zeros(1), np.zeros(1), p, n, G)
                out[side * E + e] = p
        return out


def substep_system(c: Crawler, qm, dq, dt=0.05, uh=None, memory=None, att=(0.0, 0.0)) -> SubstepSystem:
    """The balance of a sub-step of duration dt whose joints are halfway through increments dq at qm;
    with the servo model its commands are 1.5 dq ahead of the joints at the sub-step's start. memory:
    (committed depths, steps stirred at, this step) of the granular-memory grid, or None; att: the
    body's roll and pitch at the sub-step's start (rad)."""
    par, flags = c.parameters()
    m = int(flags[K.F_MODES])
    nu = K.M0 + 2 * m
    servo = flags[K.F_SERVO] == 1
    par = par.copy()
    par[K.P_EPS] = par[K.P_EPS] * dt / par[K.P_DT]
    par[K.P_DT] = dt
    E = len(c.fin_pts)
    el = np.zeros((2 * E + len(c.hull), K.N_COL))
    scratch = (np.empty(15), np.empty((3, 3)), np.empty((3, 3)), np.empty(3), np.empty(3),
               np.empty((3, 2 + K.MAX_MODES)), np.empty(6), np.empty((3, 3)), np.empty(3), np.empty(3))
    att = np.asarray(att, float)
    R = np.empty((3, 3))
    K.attitude(att[0], att[1], R)
    par[K.P_COM_L:K.P_COM_L + 3] = R @ c.com
    par[K.P_COS_PITCH], par[K.P_SIN_PITCH] = np.cos(att[1]), np.sin(att[1])
    belly = np.zeros((len(c.belly_rows), K.N_BELLY))
    belly[:, :3] = c.belly_rows[:, :3]
    psi = np.ascontiguousarray(c.fin_psi if m else np.zeros((E, 1)))
    dpsi = np.ascontiguousarray(c.fin_dpsi if m else np.zeros((E, 1)))
    uh = -par[K.P_SINK] if uh is None else uh
    par[K.P_UH_LAST] = uh
    dq = np.asarray(dq, float)
    ne, dmax, pull, top = K.assemble(0, np.asarray(qm, float), dq, np.zeros(2 * K.MAX_MODES), m, np.zeros(3), att, uh,
                                     par, c.geo, np.ascontiguousarray(c.fin_pts), c.fin_area,
                                     np.ascontiguousarray(c.fin_size), psi, dpsi, c.hull, c.belly_rows, belly, False,
                                     np.zeros((1, 2, 2)), np.zeros((1, 2, 2)),
                                     memory is not None, *(memory or (np.zeros((1, 1)), np.zeros((1, 1), dtype=np.int64),
                                                                      0)), el, scratch)
    scale, scale_r, lo, hi, cold = np.ones(nu), np.ones(nu), np.empty(nu), np.empty(nu), np.empty(nu)
    K.unknowns(nu, dmax, pull, top, dq, servo, par[K.P_BELLY_K], uh, att, par, scale, scale_r, lo, hi, cold)
    cmd_err = 1.5 * dq if servo else dq
    return SubstepSystem(c, el, ne, nu, m, par, scale, scale_r, lo, hi, cold, cmd_err, np.zeros(2 * m), belly)
