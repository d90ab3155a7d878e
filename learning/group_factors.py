"""The variational group factor model of GrouPS (Luck et al., AAAI 2016, Sec. 4; docs/references.md#learning).

Notation as in Luck et al. (AAAI 2016): per group m the rows `rows[m]` of M (D x J) and W (D x K); for each elite
(rollout, step) pair the action a_nt, the basis phi_t, s_t = phi_t^T phi_t and a weight rho_nt with
c_nt = rho_nt / s_t. Every update needs the data only through weighted sums over those pairs, so
`Data` keeps the sufficient statistics (sum c a a^T, sum c a phi^T, sum c phi phi^T, ...) and a pass
costs a few D x D and J x J products whatever the number of rollouts.

q(z_nt) is linear in the residual: zbar_nt = B (a_nt - M_ref phi_t) with B = Lam^-1 [tau_m Omega^(m)T]_m
and Sigma_z,nt = s_t Lam^-1; `Latent` holds the sums over the data it enters the other updates by.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy import special


@dataclass
class Posterior:
    """The variational posterior; per group m the rows `rows[m]` of M and Omega belong to it."""

    M: np.ndarray  # (D, J) means of q(M)
    Sigma_M: np.ndarray  # (G, J, J), shared by the rows of a group
    Omega: np.ndarray  # (D, K) means of q(W)
    Sigma_W: np.ndarray  # (G, K, K)
    tau_shape: np.ndarray  # (G,)
    tau_rate: np.ndarray  # (G,)
    alpha_shape: np.ndarray  # (G, K) plain ARD
    alpha_rate: np.ndarray  # (G, K)
    U: np.ndarray  # (G, R) low-rank ARD
    V: np.ndarray  # (K, R)
    row: np.ndarray  # (G,)
    col: np.ndarray  # (K,)

    def copy(self) -> "Posterior":
        return Posterior(**{f.name: getattr(self, f.name).copy() for f in dataclasses.fields(self)})


@dataclass(frozen=True)
class Priors:
    """The model's hyper-parameters: q(M) around the last mean with variance sigma_m2; tau ~
    Gamma(a_tau, a_tau / tau0); alpha ~ Gamma(a_alpha, b_alpha), or the low-rank prior of rank
    `rank` (used when `low_rank`) with L2 penalty `lam` and exponential hyperprior b_alpha."""

    sigma_m2: float
    a_tau: float
    tau0: float
    a_alpha: float
    b_alpha: float
    low_rank: bool = False
    lam: float = 0.1


@dataclass
class Data:
    """Sufficient statistics of the weighted elite (a_nt, phi_t, rho_nt), and of the latents the
    rollouts were drawn with (z0_nt = Z_n phi_t), when given."""

    Saa: np.ndarray  # (D, D) sum c a a^T
    Sap: np.ndarray  # (D, J) sum c a phi^T
    Cphi: np.ndarray  # (J, J) sum c phi phi^T
    rho_sum: float  # sum rho (= sum c s)
    rho_log_s: float  # sum rho log s
    z0: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # sum c z0 z0^T, sum c a z0^T, sum c phi z0^T

    @classmethod
    def from_rollouts(cls, A: np.ndarray, rho: np.ndarray, phi: np.ndarray, Z0: np.ndarray | None = None) -> "Data":
        """A (N, D, T) actions, rho (N, T) weights, phi (J, T); Z0 (N, K, J) the drawn latents."""
        rho = np.asarray(rho, dtype=float)
        s = np.sum(phi**2, axis=0)  # (T,)
        c = rho / s[None, :]  # (N, T)
        cA = A * c[:, None, :]
        Saa = np.einsum("ndt,net->de", cA, A)
        Sap = np.einsum("ndt,jt->dj", cA, phi)
        Cphi = (phi * c.sum(axis=0)[None, :]) @ phi.T
        z0 = None
        if Z0 is not None:
            z = np.einsum("nkj,jt->nkt", Z0, phi)
            cz = z * c[:, None, :]
            z0 = (np.einsum("nkt,nlt->kl", cz, z), np.einsum("ndt,nkt->dk", A, cz), np.einsum("jt,nkt->jk", phi, cz))
        return cls(Saa, Sap, Cphi, float(rho.sum()), float(np.sum(rho * np.log(s)[None, :])), z0)

    def scatter(self, M: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For residuals r = a - M phi: (sum c r r^T, sum c a r^T, sum c phi r^T)."""
        MS = M @ self.Sap.T  # sum c (M phi) a^T
        Sar = self.Saa - MS.T
        Spr = self.Sap.T - self.Cphi @ M.T
        return Sar - MS + M @ self.Cphi @ M.T, Sar, Spr


@dataclass
class Latent:
    """q(z) through the sums it enters the updates by."""

    Sz: np.ndarray  # (K, K) sum c zbar zbar^T
    Saz: np.ndarray  # (D, K) sum c a zbar^T
    Spz: np.ndarray  # (J, K) sum c phi zbar^T
    Lam_inv: np.ndarray  # (K, K); Sigma_z of a pair is s_t Lam^-1
    logdet_Lam: float

    @classmethod
    def none(cls, D: int, J: int, K: int) -> "Latent":
        return cls(np.zeros((K, K)), np.zeros((D, K)), np.zeros((J, K)), np.zeros((K, K)), 0.0)

    @classmethod
    def drawn(cls, X: Data) -> "Latent":
        """q(z) at the latents the rollouts were drawn with (no posterior variance)."""
        Szz, Saz, Spz = X.z0
        K = Szz.shape[0]
        return cls(Szz, Saz, Spz, np.zeros((K, K)), 0.0)


@dataclass(frozen=True)
class Layout:
    """Which rows (joints) belong to which group: rows[m], the group of each row, D_m."""

    rows: tuple[np.ndarray, ...]
    row_group: np.ndarray  # (D,)
    indicator: np.ndarray  # (G, D): 1 where row d is in group m
    Dm: np.ndarray  # (G,)

    @classmethod
    def of(cls, groups) -> "Layout":
        rows = tuple(np.array(g, dtype=int) for g in groups)
        D = sum(len(r) for r in rows)
        ind = np.zeros((len(rows), D))
        for m, r in enumerate(rows):
            ind[m, r] = 1.0
        return cls(rows, np.argmax(ind, axis=0), ind, ind.sum(axis=1))


def tau_mean(P: Posterior) -> np.ndarray:
    return P.tau_shape / P.tau_rate


def alpha_mean(P: Posterior, pri: Priors) -> np.ndarray:
    if pri.low_rank:
        return np.exp(P.U @ P.V.T + P.row[:, None] + P.col[None, :])
    return P.alpha_shape / P.alpha_rate


def alpha_log(P: Posterior, pri: Priors) -> np.ndarray:
    if pri.low_rank:
        return P.U @ P.V.T + P.row[:, None] + P.col[None, :]
    return special.digamma(P.alpha_shape) - np.log(P.alpha_rate)


# coordinate-ascent steps, every group at once -------------------------------------------------------
def z_step(P: Posterior, X: Data, L: Layout, scatter: tuple[np.ndarray, ...] | None = None) -> Latent:
    """q(z_nt): Lam = I + sum_m tau_m (D_m Sigma_W + Omega^T Omega); Sigma_z = s_t Lam^-1;
    zbar = Lam^-1 sum_m tau_m Omega^(m)T (a - M phi). `scatter`: X.scatter(P.M), when M is held fixed."""
    D, K = P.Omega.shape
    if K == 0:
        return Latent.none(D, P.M.shape[1], 0)
    tau_row = tau_mean(P)[L.row_group]
    TW = tau_row[:, None] * P.Omega
    Lam = np.eye(K) + np.einsum("g,gkl->kl", tau_mean(P) * L.Dm, P.Sigma_W) + P.Omega.T @ TW
    Lam_inv = np.linalg.inv(Lam)
    B = Lam_inv @ TW.T  # (K, D)
    Srr, Sar, Spr = X.scatter(P.M) if scatter is None else scatter
    return Latent(B @ Srr @ B.T, Sar @ B.T, Spr @ B.T, Lam_inv, float(np.linalg.slogdet(Lam)[1]))


def m_step(P: Posterior, X: Data, Z: Latent, M_old: np.ndarray, pri: Priors, L: Layout) -> None:
    """q(M^(m)): Sigma_M = (tau sum c phi phi^T + I/sigma^2)^-1, mu_j = Sigma_M (tau sum c phi (a_j - w_j z) + m_old_j/sigma^2)."""
    tau = tau_mean(P)
    J = X.Cphi.shape[0]
    P.Sigma_M = np.linalg.inv(tau[:, None, None] * X.Cphi[None] + np.eye(J)[None] / pri.sigma_m2)
    rhs = tau[L.row_group, None] * (X.Sap - P.Omega @ Z.Spz.T) + M_old / pri.sigma_m2
    P.M = np.einsum("dj,djk->dk", rhs, P.Sigma_M[L.row_group])


def w_step(P: Posterior, X: Data, Z: Latent, L: Layout, alpha: np.ndarray) -> None:
    """q(W^(m)): Sigma_W = (tau sum c (z z^T + Sigma_z) + diag(alpha))^-1, omega_j = Sigma_W tau sum c (a_j - mu_j phi) z."""
    K = P.Omega.shape[1]
    if K == 0:
        return
    tau = tau_mean(P)
    Szz = Z.Sz + X.rho_sum * Z.Lam_inv
    P.Sigma_W = np.linalg.inv(tau[:, None, None] * Szz[None] + alpha[:, :, None] * np.eye(K)[None])
    Srz = Z.Saz - P.M @ Z.Spz
    P.Omega = tau[L.row_group, None] * np.einsum("dk,dkl->dl", Srz, P.Sigma_W[L.row_group])


def weighted_sq_error(P: Posterior, X: Data, Z: Latent, L: Layout) -> np.ndarray:
    """sum c E||a_nt - W z_nt - M phi_t||^2 over the pairs, per group (G,)."""
    M, Om = P.M, P.Omega
    rows = np.diagonal(X.Saa) - 2.0 * np.sum(M * X.Sap, axis=1) + np.sum((M @ X.Cphi) * M, axis=1)
    per_group = np.einsum("gjk,jk->g", P.Sigma_M, X.Cphi)
    if Om.shape[1]:
        Szz = Z.Sz + X.rho_sum * Z.Lam_inv
        rows = rows - 2.0 * np.sum(Om * (Z.Saz - M @ Z.Spz), axis=1) + np.sum((Om @ Szz) * Om, axis=1)
        per_group = per_group + np.einsum("gkl,kl->g", P.Sigma_W, Szz)
    return L.indicator @ rows + L.Dm * per_group


def tau_step(P: Posterior, X: Data, pri: Priors, L: Layout, err: np.ndarray) -> None:
    """q(tau_m) = Gamma(a + D_m/2 sum rho, a / tau_0 + 1/2 sum c E||.||^2), err from weighted_sq_error."""
    P.tau_shape = pri.a_tau + 0.5 * L.Dm * X.rho_sum
    P.tau_rate = pri.a_tau / pri.tau0 + 0.5 * err


def column_energy(P: Posterior, L: Layout) -> np.ndarray:
    """E||w_k^(m)||^2 = ||omega_:k||^2 + D_m [Sigma_W]_kk: (G, K)."""
    return L.indicator @ P.Omega**2 + L.Dm[:, None] * np.diagonal(P.Sigma_W, axis1=1, axis2=2)


def alpha_step(P: Posterior, pri: Priors, L: Layout) -> None:
    """q(alpha_mk) = Gamma(a + D_m/2, b + E||w_k^(m)||^2 / 2), or the low-rank point estimate."""
    if P.Omega.shape[1] == 0:
        return
    E = column_energy(P, L)
    Dm = L.Dm[:, None]
    if not pri.low_rank:
        P.alpha_shape = np.broadcast_to(pri.a_alpha + 0.5 * Dm, E.shape).copy()
        P.alpha_rate = pri.b_alpha + 0.5 * E
        return
    # the low-rank objective (docs/references.md#groups-readings), 1/2 sum (D_m log alpha - alpha E||w||^2) - lam (|U|^2 + |V|^2),
    # plus an exponential hyperprior -b_alpha sum alpha that keeps pruned columns at alpha <= D_m / (2 b_alpha);
    # one block-coordinate Newton sweep per pass: rows (U, row offsets), then columns (V, column offsets)
    A = np.broadcast_to(0.5 * Dm, E.shape)
    B = 0.5 * E + pri.b_alpha
    P.U, P.row = _newton_block(P.U, P.row, P.V, P.col, A, B, pri.lam)
    P.V, P.col = _newton_block(P.V, P.col, P.U, P.row, A.T, B.T, pri.lam)


def low_rank_objective(P: Posterior, pri: Priors, L: Layout) -> float:
    """The objective the low-rank alpha steps ascend."""
    E = column_energy(P, L)
    Dm = L.Dm[:, None]
    ell = alpha_log(P, pri)
    return float(np.sum(0.5 * Dm * ell - (0.5 * E + pri.b_alpha) * np.exp(ell))
                 - pri.lam * (np.sum(P.U**2) + np.sum(P.V**2)))


def _newton_block(X: np.ndarray, o: np.ndarray, Y: np.ndarray, q: np.ndarray, A: np.ndarray, B: np.ndarray,
                  lam: float) -> tuple[np.ndarray, np.ndarray]:
    """One guarded Newton step per row i of max sum_k A_ik l_ik - B_ik exp(l_ik) - lam ||X_i||^2 over
    (X_i, o_i), with l = X Y^T + o 1^T + 1 q^T. Each row's objective never decreases."""
    n, R = X.shape
    F = np.hstack([Y, np.ones((Y.shape[0], 1))])  # (p, R+1) features of every column

    def objective(Xn, on):
        ell = Xn @ Y.T + on[:, None] + q[None, :]
        return np.sum(A * ell - B * np.exp(ell), axis=1) - lam * np.sum(Xn**2, axis=1), ell

    f0, ell = objective(X, o)
    theta = np.hstack([X, o[:, None]])
    ea = B * np.exp(ell)
    pen = np.concatenate([np.full(R, 2.0 * lam), [0.0]])
    grad = (A - ea) @ F - pen[None, :] * np.hstack([X, np.zeros((n, 1))])
    H = np.einsum("ik,ka,kb->iab", ea, F, F) + np.diag(pen)[None]
    step = np.linalg.solve(H, grad[:, :, None])[:, :, 0]
    t = np.ones(n)
    for _ in range(30):
        cand = theta + t[:, None] * step
        f1, _ = objective(cand[:, :R], cand[:, R])
        bad = ~(f1 >= f0)
        if not bad.any():
            break
        t = np.where(bad, t * 0.5, t)
    else:
        cand = np.where(bad[:, None], theta, cand)
    return cand[:, :R], cand[:, R]


# the bound ----------------------------------------------------------------------------------------
def _gamma_terms(a0: float, b0: float, shape: np.ndarray, rate: np.ndarray) -> float:
    """E_q log Gamma(x; a0, b0) + H(q) for q = Gamma(shape, rate)."""
    elog = special.digamma(shape) - np.log(rate)
    mean = shape / rate
    prior = a0 * np.log(b0) - special.gammaln(a0) + (a0 - 1.0) * elog - b0 * mean
    entropy = shape - np.log(rate) + special.gammaln(shape) + (1.0 - shape) * special.digamma(shape)
    return float(np.sum(prior + entropy))


def bound(P: Posterior, X: Data, Z: Latent, M_old: np.ndarray, pri: Priors, L: Layout,
          err: np.ndarray | None = None, with_m: bool = True) -> float:
    """The reward-weighted variational lower bound that the coordinate steps maximise (constants
    dropped). `err`: weighted_sq_error, if already computed for this P and Z; `with_m=False`: M is
    held fixed (the consistent mode's exploration fit), its terms drop out."""
    K = P.Omega.shape[1]
    J = X.Cphi.shape[0]
    Dm = L.Dm
    err = weighted_sq_error(P, X, Z, L) if err is None else err
    elog_tau = special.digamma(P.tau_shape) - np.log(P.tau_rate)
    total = _gamma_terms(pri.a_tau, pri.a_tau / pri.tau0, P.tau_shape, P.tau_rate)
    total += float(np.sum(0.5 * Dm * (elog_tau * X.rho_sum - X.rho_log_s) - 0.5 * tau_mean(P) * err))
    if with_m:
        dev = np.sum(L.indicator @ (P.M - M_old) ** 2, axis=1) + Dm * np.trace(P.Sigma_M, axis1=1, axis2=2)
        total += float(np.sum(-dev / (2 * pri.sigma_m2) + Dm * (0.5 * np.linalg.slogdet(P.Sigma_M)[1]
                                                                - 0.5 * J * np.log(pri.sigma_m2) + 0.5 * J)))
    if K:
        a_log, a_mean = alpha_log(P, pri), alpha_mean(P, pri)
        total += float(np.sum(0.5 * (Dm[:, None] * a_log - a_mean * column_energy(P, L)))
                       + np.sum(Dm * (0.5 * np.linalg.slogdet(P.Sigma_W)[1] + 0.5 * K)))
        total += -0.5 * float(np.trace(Z.Sz)) + X.rho_sum * (-0.5 * np.trace(Z.Lam_inv) + 0.5 * K - 0.5 * Z.logdet_Lam)
        if pri.low_rank:
            total += -pri.b_alpha * float(np.sum(a_mean)) - pri.lam * (np.sum(P.U**2) + np.sum(P.V**2))
        else:
            total += _gamma_terms(pri.a_alpha, pri.b_alpha, P.alpha_shape, P.alpha_rate)
    return total


# inner loops ---------------------------------------------------------------------------------------
def infer_joint(P: Posterior, X: Data, pri: Priors, L: Layout, passes: int, m_tol: float
                ) -> tuple[Posterior, list[float]]:
    """The release's inner loop: passes of M, W, z, tau, alpha (M and W first, from q(z) at the drawn
    latents when the data carry them) until the rows of M move by less than `m_tol` in total, at
    most `passes`. Returns the posterior and the bound after each pass."""
    P = P.copy()
    M_old = P.M.copy()
    Z = Latent.drawn(X) if X.z0 is not None else z_step(P, X, L)
    trace: list[float] = []
    for _ in range(passes):
        M_before = P.M
        m_step(P, X, Z, M_old, pri, L)
        w_step(P, X, Z, L, alpha_mean(P, pri))
        Z = z_step(P, X, L)
        err = weighted_sq_error(P, X, Z, L)
        tau_step(P, X, pri, L, err)
        alpha_step(P, pri, L)
        trace.append(bound(P, X, Z, M_old, pri, L, err))
        if np.sum(np.linalg.norm(P.M - M_before, axis=1)) < m_tol:
            break
    return P, trace


def restart_latent(P: Posterior, X: Data, pri: Priors, L: Layout) -> None:
    """W from the weighted principal directions of the offsets a - M phi, whitened by each group's
    tau (probabilistic PCA: w_k = u_k sqrt(lambda_k - lambda_min)), and alpha from that W."""
    K = P.Omega.shape[1]
    if K == 0:
        return
    scale = np.sqrt(tau_mean(P))[L.row_group]
    S = X.scatter(P.M)[0] * np.outer(scale, scale) / X.rho_sum
    lam, U = np.linalg.eigh(S)
    lam, U = lam[::-1], U[:, ::-1]
    k = min(K, len(lam))
    Om = np.zeros_like(P.Omega)
    Om[:, :k] = U[:, :k] * np.sqrt(np.maximum(lam[:k] - lam[-1], 0.0))[None, :] / scale[:, None]
    P.Omega = Om
    P.Sigma_W = np.zeros_like(P.Sigma_W)
    P.alpha_shape = np.broadcast_to(pri.a_alpha + 0.5 * L.Dm[:, None], P.alpha_shape.shape).copy()
    P.alpha_rate = pri.b_alpha + 0.5 * column_energy(P, L)
    if pri.low_rank:  # the low-rank prior starts at the same alpha's row and column means
        ell = np.log(P.alpha_shape / P.alpha_rate)
        P.U = np.zeros_like(P.U)
        P.V = np.zeros_like(P.V)
        P.col = ell.mean(axis=0) - ell.mean()
        P.row = ell.mean(axis=1)


def infer_offsets(P: Posterior, X: Data, pri: Priors, L: Layout, passes: int, tol: float
                  ) -> tuple[Posterior, list[float]]:
    """The consistent mode's inner loop: the exploration model (z, W, tau, alpha) fitted to the
    offsets from the last mean until the bound changes by less than `tol` (relative), then the mean
    by the weighted ridge regression of the actions around the last mean."""
    P = P.copy()
    M_old = P.M.copy()
    P.Sigma_M = np.zeros_like(P.Sigma_M)
    restart_latent(P, X, pri, L)
    scatter = X.scatter(M_old)
    trace: list[float] = []
    for _ in range(passes):
        Z = z_step(P, X, L, scatter)
        w_step(P, X, Z, L, alpha_mean(P, pri))
        err = weighted_sq_error(P, X, Z, L)
        tau_step(P, X, pri, L, err)
        alpha_step(P, pri, L)
        trace.append(bound(P, X, Z, M_old, pri, L, err, with_m=False))
        if len(trace) > 1 and abs(trace[-1] - trace[-2]) <= tol * max(1.0, abs(trace[-1])):
            break
    (D, K), J = P.Omega.shape, P.M.shape[1]
    m_step(P, X, Latent.none(D, J, K), M_old, pri, L)
    return P, trace
