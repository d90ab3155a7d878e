"""GrouPS — Group Factor Policy Search (Luck, Pajarinen, Berger, Kyrki & Ben Amor, AAAI 2016;
used for this crawler in Luck, Campbell, Jansen, Aukes & Ben Amor, RSS 2017).

Search distribution, per rollout n and joint group m (one latent Z_n shared by all groups):
    Theta_n^(m) = W^(m) Z_n + M^(m) + E_n^(m),   z_kj ~ N(0, 1),   e_ij ~ N(0, 1/tau_m)
Each step's latent z_nt = Z_n phi_t is inferred from the actions a_nt^(m) = Theta_n^(m) phi_t of the
best rollouts, weighted by reward (EM-style, as PoWER), with coordinate-ascent variational updates
of q(z), q(M), q(W), q(tau) and q(alpha) (AAAI 2016, Sec. 4). Rank R < min(G, K) puts a low-rank
ARD prior on the G x K matrix of alpha: log alpha = U V^T + row + column offsets, point-estimated
by block-coordinate Newton steps (our reading of the RSS paper's "rank 1", after Bayesian group factor analysis,
Klami et al. 2015); R >= min(G, K) is plain ARD with Gamma posteriors.

Modes:
- "faithful": the MATLAB release's choices — elite weights normalised over the rollouts at each
  time step (sum_n rho_nt = 1), an inner loop
  that stops when M changes by less than 0.01 or after 20 passes, and the "anti-convergence" factor
  1.5 (sampling W multiplied, tau divided by it).
- "consistent": weights scaled so each elite step counts once (sum = N_best T), so the
  Gamma shape of tau and the data terms agree; the inner loop runs until the variational bound
  converges; optional reuse of the best earlier rollouts. alpha, tau and W carry over between
  iterations in both modes.
The default is "faithful": in benchmarks/learning.py it learns faster than "consistent" on every
objective (the consistent posterior trusts 200 weighted steps and shrinks exploration early).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import special

from learning.policy import PeriodicPolicy
from learning.transforms import TRANSFORMS, elite, weights

MODES = ("consistent", "faithful")


@dataclass(frozen=True)
class GroupsConfig:
    groups: tuple[tuple[int, ...], ...] = ((0, 1), (2, 3))  # fin joints, base joints
    latent: int = 3
    rank: int = 1
    rollouts: int = 20
    best: int | None = None  # elite rollouts; None: half of them (the paper's 10 of 20)
    mode: str = "faithful"  # the benchmarks' winner (benchmarks/results.md); "consistent" is the other
    transform: str = "exp"
    exp_h: float = 10.0
    init_std: float = 0.15  # initial exploration: std of each coefficient, rad (tau_0 = 1/init_std^2)
    init_w: float = 0.05  # std of the initial W entries, rad
    sigma_m2: float = 100.0  # prior variance of M around the last mean (the release's trust region)
    a_tau: float = 1.0  # Gamma prior of tau: shape; its mean is tau_0
    a_alpha: float = 1e-3
    b_alpha: float = 1e-5  # alpha stays below about D_m / (2 b_alpha): W columns pruned to ~1e-3 rad
    lam: float = 0.1  # L2 penalty of the low-rank factors U, V
    anti_convergence: float | None = None  # None: 1.5 in faithful mode, 1.0 in consistent mode
    reuse: int = 0  # best earlier rollouts added to the pool (consistent mode)
    max_passes: int | None = None  # None: 20 faithful, 200 consistent
    tol: float = 1e-5  # relative change of the bound that ends the inner loop (consistent)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"GrouPS mode {self.mode!r}: must be one of {', '.join(MODES)}")
        if self.transform not in TRANSFORMS:
            raise ValueError(f"GrouPS transform {self.transform!r}: must be one of {', '.join(TRANSFORMS)}")
        if self.best is None:
            object.__setattr__(self, "best", max(1, self.rollouts // 2))
        if self.latent < 0 or self.rank < 1 or not (1 <= self.best <= self.rollouts + self.reuse):
            raise ValueError(f"GrouPS: latent = {self.latent}, rank = {self.rank}, best = {self.best}, "
                             f"rollouts = {self.rollouts}: need latent >= 0, rank >= 1, 1 <= best <= rollouts")
        joints = sorted(j for g in self.groups for j in g)
        if joints != list(range(len(joints))) or any(len(g) == 0 for g in self.groups):
            raise ValueError(f"GrouPS groups {self.groups}: every joint 0..D-1 exactly once, no empty group")
        if self.mode == "faithful" and self.reuse:
            raise ValueError("GrouPS: sample reuse is a consistent-mode option")

    @property
    def factor(self) -> float:
        if self.anti_convergence is not None:
            return self.anti_convergence
        return 1.5 if self.mode == "faithful" else 1.0

    @property
    def passes(self) -> int:
        if self.max_passes is not None:
            return self.max_passes
        return 20 if self.mode == "faithful" else 200

    @property
    def low_rank(self) -> bool:
        return self.rank < min(len(self.groups), self.latent)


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


@dataclass
class Data:
    """Elite actions and their weights, every (rollout, step) pair a column."""

    A: np.ndarray  # (D, NT) actions a_nt
    rho: np.ndarray  # (NT,) weights rho_nt
    Phi: np.ndarray  # (J, NT) phi_t of each column
    s: np.ndarray  # (NT,) s_t = phi_t^T phi_t

    def __post_init__(self) -> None:
        self.c = self.rho / self.s
        self.Cphi = (self.Phi * self.c[None, :]) @ self.Phi.T  # sum c phi phi^T, fixed during inference
        self.cs = float(np.sum(self.c * self.s))
        self.rho_sum = float(self.rho.sum())
        self.rho_log_s = float(np.sum(self.rho * np.log(self.s)))

    @classmethod
    def from_rollouts(cls, A: np.ndarray, rho: np.ndarray, phi: np.ndarray) -> "Data":
        """A (N, D, T) actions, rho (N, T) weights, phi (J, T)."""
        N, D, T = A.shape
        return cls(A=A.transpose(1, 0, 2).reshape(D, N * T), rho=np.asarray(rho, dtype=float).reshape(N * T),
                   Phi=np.tile(phi, (1, N)), s=np.tile(np.sum(phi**2, axis=0), N))


@dataclass
class Latent:
    zbar: np.ndarray  # (K, NT)
    Lam_inv: np.ndarray  # (K, K); Sigma_z of column i is s_i Lam_inv
    logdet_Lam: float


def tau_mean(P: Posterior) -> np.ndarray:
    return P.tau_shape / P.tau_rate


def alpha_mean(P: Posterior, cfg: GroupsConfig) -> np.ndarray:
    if cfg.low_rank:
        return np.exp(P.U @ P.V.T + P.row[:, None] + P.col[None, :])
    return P.alpha_shape / P.alpha_rate


def alpha_log(P: Posterior, cfg: GroupsConfig) -> np.ndarray:
    if cfg.low_rank:
        return P.U @ P.V.T + P.row[:, None] + P.col[None, :]
    return special.digamma(P.alpha_shape) - np.log(P.alpha_rate)


def wtw(P: Posterior, m: int, rows: np.ndarray) -> np.ndarray:
    """<W^T W> of group m: D_m Sigma_W + Omega^T Omega."""
    Om = P.Omega[rows]
    return len(rows) * P.Sigma_W[m] + Om.T @ Om


# coordinate-ascent steps ---------------------------------------------------------------------------
def z_step(P: Posterior, X: Data, cfg: GroupsConfig, groups: list[np.ndarray]) -> Latent:
    """q(z_nt): Lam = I + sum_m tau_m <W^T W>; Sigma_z = s_t Lam^-1; zbar = Lam^-1 sum tau Omega^T (a - M phi)."""
    K = P.Omega.shape[1]
    if K == 0:
        return Latent(np.zeros((0, X.A.shape[1])), np.zeros((0, 0)), 0.0)
    tau = tau_mean(P)
    Lam = np.eye(K)
    rhs = np.zeros((K, X.A.shape[1]))
    for m, rows in enumerate(groups):
        Lam += tau[m] * wtw(P, m, rows)
        rhs += tau[m] * P.Omega[rows].T @ (X.A[rows] - P.M[rows] @ X.Phi)
    Lam_inv = np.linalg.inv(Lam)
    return Latent(Lam_inv @ rhs, Lam_inv, float(np.linalg.slogdet(Lam)[1]))


def m_step(P: Posterior, X: Data, Z: Latent, M_old: np.ndarray, cfg: GroupsConfig, m: int, rows: np.ndarray) -> None:
    """q(M^(m)): Sigma_M = (tau sum c phi phi^T + I/sigma^2)^-1, mu_j = Sigma_M (tau sum c phi (a_j - w_j z) + m_old_j/sigma^2)."""
    tau = tau_mean(P)[m]
    J = X.Phi.shape[0]
    Sigma = np.linalg.inv(tau * X.Cphi + np.eye(J) / cfg.sigma_m2)
    resid = X.A[rows] - P.Omega[rows] @ Z.zbar
    rhs = tau * (resid * X.c[None, :]) @ X.Phi.T + M_old[rows] / cfg.sigma_m2
    P.M[rows] = rhs @ Sigma
    P.Sigma_M[m] = Sigma


def w_step(P: Posterior, X: Data, Z: Latent, cfg: GroupsConfig, m: int, rows: np.ndarray,
           alpha: np.ndarray) -> None:
    """q(W^(m)): Sigma_W = (tau sum c (z z^T + Sigma_z) + diag(alpha))^-1, omega_j = Sigma_W tau sum c (a_j - mu_j phi) z."""
    if P.Omega.shape[1] == 0:
        return
    tau = tau_mean(P)[m]
    cz = Z.zbar * X.c[None, :]
    Szz = cz @ Z.zbar.T + X.cs * Z.Lam_inv
    Sigma = np.linalg.inv(tau * Szz + np.diag(alpha[m]))
    resid = X.A[rows] - P.M[rows] @ X.Phi
    P.Omega[rows] = tau * (resid @ cz.T) @ Sigma
    P.Sigma_W[m] = Sigma


def expected_sq_error(P: Posterior, X: Data, Z: Latent, m: int, rows: np.ndarray) -> np.ndarray:
    """E||a_nt - W z_nt - M phi_t||^2 for group m, one value per column (NT,)."""
    Dm = len(rows)
    Om = P.Omega[rows]
    mean = X.A[rows] - P.M[rows] @ X.Phi - Om @ Z.zbar
    err = np.sum(mean**2, axis=0)
    if Om.shape[1]:
        err = err + Dm * np.sum(Z.zbar * (P.Sigma_W[m] @ Z.zbar), axis=0)
        err = err + X.s * float(np.sum(wtw(P, m, rows) * Z.Lam_inv))
    return err + Dm * np.sum(X.Phi * (P.Sigma_M[m] @ X.Phi), axis=0)


def tau_step(P: Posterior, X: Data, cfg: GroupsConfig, tau0: float, m: int, rows: np.ndarray,
             err: np.ndarray) -> None:
    """q(tau_m) = Gamma(a + D_m/2 sum rho, b + 1/2 sum c E||.||^2), err = E||.||^2 (N, T)."""
    b_tau = cfg.a_tau / tau0
    P.tau_shape[m] = cfg.a_tau + 0.5 * len(rows) * X.rho_sum
    P.tau_rate[m] = b_tau + 0.5 * float(X.c @ err)


def column_energy(P: Posterior, groups: list[np.ndarray]) -> np.ndarray:
    """E||w_k^(m)||^2 = ||omega_:k||^2 + D_m [Sigma_W]_kk: (G, K)."""
    return np.array([np.sum(P.Omega[rows] ** 2, axis=0) + len(rows) * np.diag(P.Sigma_W[m])
                     for m, rows in enumerate(groups)])


def alpha_step(P: Posterior, cfg: GroupsConfig, groups: list[np.ndarray]) -> None:
    K = P.Omega.shape[1]
    if K == 0:
        return
    E = column_energy(P, groups)
    Dm = np.array([len(r) for r in groups], dtype=float)[:, None]
    if not cfg.low_rank:
        P.alpha_shape[:] = cfg.a_alpha + 0.5 * Dm
        P.alpha_rate[:] = cfg.b_alpha + 0.5 * E
        return
    # the low-rank objective of groups.md, 1/2 sum (D_m log alpha - alpha E||w||^2) - lam (|U|^2 + |V|^2),
    # plus an exponential hyperprior -b_alpha sum alpha that keeps pruned columns at alpha <= D_m / (2 b_alpha)
    A = np.broadcast_to(0.5 * Dm, E.shape)
    B = 0.5 * E + cfg.b_alpha
    for _ in range(1):  # one block-coordinate Newton sweep per pass: rows (U, row offsets), then columns
        P.U, P.row = _newton_block(P.U, P.row, P.V, P.col, A, B, cfg.lam)
        P.V, P.col = _newton_block(P.V, P.col, P.U, P.row, A.T, B.T, cfg.lam)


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


def bound(P: Posterior, X: Data, Z: Latent, M_old: np.ndarray, cfg: GroupsConfig, tau0: float,
          groups: list[np.ndarray], errs: list[np.ndarray] | None = None) -> float:
    """The reward-weighted variational lower bound that the coordinate steps maximise (constants
    dropped). `errs`: E||a - Wz - M phi||^2 per group, if already computed for this P and Z."""
    K = P.Omega.shape[1]
    J = X.Phi.shape[0]
    tau = tau_mean(P)
    elog_tau = special.digamma(P.tau_shape) - np.log(P.tau_rate)
    rho_log_s, rho_sum = X.rho_log_s, X.rho_sum
    a_log, a_mean = (alpha_log(P, cfg), alpha_mean(P, cfg)) if K else (None, None)
    total = _gamma_terms(cfg.a_tau, cfg.a_tau / tau0, P.tau_shape, P.tau_rate)
    for m, rows in enumerate(groups):
        Dm = len(rows)
        err = errs[m] if errs is not None else expected_sq_error(P, X, Z, m, rows)
        total += 0.5 * Dm * (elog_tau[m] * rho_sum - rho_log_s) - 0.5 * tau[m] * float(X.c @ err)
        dev = np.sum((P.M[rows] - M_old[rows]) ** 2) + Dm * np.trace(P.Sigma_M[m])
        total += -dev / (2 * cfg.sigma_m2) + Dm * (0.5 * np.linalg.slogdet(P.Sigma_M[m])[1]
                                                   - 0.5 * J * np.log(cfg.sigma_m2) + 0.5 * J)
        if K:
            Ew2 = np.sum(P.Omega[rows] ** 2, axis=0) + Dm * np.diag(P.Sigma_W[m])
            total += 0.5 * float(Dm * np.sum(a_log[m]) - np.sum(a_mean[m] * Ew2)) \
                + Dm * (0.5 * np.linalg.slogdet(P.Sigma_W[m])[1] + 0.5 * K)
    if K:
        zz = np.sum(Z.zbar**2, axis=0) / X.s
        total += -0.5 * float(X.rho @ zz) + rho_sum * (-0.5 * np.trace(Z.Lam_inv) + 0.5 * K
                                                                - 0.5 * Z.logdet_Lam)
        if cfg.low_rank:
            total += -cfg.b_alpha * float(np.sum(a_mean)) - cfg.lam * (np.sum(P.U**2) + np.sum(P.V**2))
        else:
            total += _gamma_terms(cfg.a_alpha, cfg.b_alpha, P.alpha_shape, P.alpha_rate)
    return total


def infer(P: Posterior, X: Data, cfg: GroupsConfig, tau0: float, groups: list[np.ndarray]
          ) -> tuple[Posterior, list[float]]:
    """Coordinate ascent from P: passes of z, M, W, tau, alpha until the stopping rule of the mode.
    Returns the new posterior and the bound after each pass."""
    P = P.copy()
    M_old = P.M.copy()
    trace: list[float] = []
    for k in range(cfg.passes):
        M_before = P.M.copy()
        Z = z_step(P, X, cfg, groups)
        for m, rows in enumerate(groups):
            m_step(P, X, Z, M_old, cfg, m, rows)
        alpha = alpha_mean(P, cfg)
        for m, rows in enumerate(groups):
            w_step(P, X, Z, cfg, m, rows, alpha)
        errs = [expected_sq_error(P, X, Z, m, rows) for m, rows in enumerate(groups)]
        for m, rows in enumerate(groups):
            tau_step(P, X, cfg, tau0, m, rows, errs[m])
        # alpha moves slowly and is the dearest step: update it every other pass (still coordinate
        # ascent) and only stop on a pass that updated it
        with_alpha = k % 2 == 0
        if with_alpha:
            alpha_step(P, cfg, groups)
        trace.append(bound(P, X, Z, M_old, cfg, tau0, groups, errs))
        if cfg.mode == "faithful":
            if np.max(np.abs(P.M - M_before)) < 0.01:
                break
        elif with_alpha and len(trace) > 1 and abs(trace[-1] - trace[-2]) <= cfg.tol * max(1.0, abs(trace[-1])):
            break
    return P, trace


# the learner --------------------------------------------------------------------------------------
@dataclass
class GrouPS:
    """ask(rng) -> theta (N, D, J); tell(theta, rewards); mean() -> (D, J)."""

    policy: PeriodicPolicy
    config: GroupsConfig = field(default_factory=GroupsConfig)
    rng: dataclasses.InitVar[np.random.Generator | None] = None
    mean0: dataclasses.InitVar[np.ndarray | None] = None
    post: Posterior = field(init=False)
    memory_theta: np.ndarray = field(init=False)
    memory_rewards: np.ndarray = field(init=False)
    last_trace: list[float] = field(init=False, default_factory=list)

    def __post_init__(self, rng, mean0) -> None:
        cfg = self.config
        D, J, K = self.policy.D, self.policy.J, cfg.latent
        if sorted(j for g in cfg.groups for j in g) != list(range(D)):
            raise ValueError(f"GrouPS groups {cfg.groups} do not cover the policy's {D} joints")
        G, R = len(cfg.groups), cfg.rank
        rng = rng if rng is not None else np.random.default_rng(0)
        M = np.zeros((D, J)) if mean0 is None else np.array(mean0, dtype=float).reshape(D, J)
        tau0 = self.tau0
        self.post = Posterior(
            M=M, Sigma_M=np.tile(np.eye(J) * 0.0, (G, 1, 1)),
            Omega=cfg.init_w * rng.standard_normal((D, K)), Sigma_W=np.zeros((G, K, K)),
            tau_shape=np.full(G, cfg.a_tau), tau_rate=np.full(G, cfg.a_tau / tau0),
            alpha_shape=np.full((G, K), 1.0), alpha_rate=np.full((G, K), cfg.init_w**2),
            U=0.1 * rng.standard_normal((G, R)), V=0.1 * rng.standard_normal((K, R)),
            row=np.full(G, np.log(1.0 / cfg.init_w**2)), col=np.zeros(K),
        )
        self.memory_theta = np.zeros((0, D, J))
        self.memory_rewards = np.zeros(0)

    @property
    def tau0(self) -> float:
        return 1.0 / self.config.init_std**2

    @property
    def groups(self) -> list[np.ndarray]:
        return [np.array(g, dtype=int) for g in self.config.groups]

    def _row_group(self) -> np.ndarray:
        out = np.zeros(self.policy.D, dtype=int)
        for m, g in enumerate(self.config.groups):
            out[list(g)] = m
        return out

    def sampling(self) -> tuple[np.ndarray, np.ndarray]:
        """The W (D, K) and per-joint noise std (D,) the next rollouts are drawn with."""
        f = self.config.factor
        tau = tau_mean(self.post) / f
        return f * self.post.Omega, 1.0 / np.sqrt(tau[self._row_group()])

    def ask(self, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
        n = self.config.rollouts if n is None else n
        D, J, K = self.policy.D, self.policy.J, self.config.latent
        W, std = self.sampling()
        Z = rng.standard_normal((n, K, J))
        E = rng.standard_normal((n, D, J)) * std[None, :, None]
        return np.einsum("dk,nkj->ndj", W, Z) + self.post.M[None] + E

    def mean(self) -> np.ndarray:
        return self.post.M.copy()

    def data(self, theta: np.ndarray, rewards: np.ndarray) -> Data:
        """Elite actions and their weights from a pool of rollouts."""
        cfg = self.config
        w = weights(rewards, cfg.transform, cfg.exp_h)
        idx = elite(rewards, cfg.best)
        w = w[idx]
        if w.sum() <= 0:
            w = np.ones_like(w)
        per = w / w.sum() if cfg.mode == "faithful" else w / w.mean()
        A = np.einsum("ndj,jt->ndt", theta[idx], self.policy.phi)
        return Data.from_rollouts(A, np.repeat(per[:, None], self.policy.T, axis=1), self.policy.phi)

    def tell(self, theta: np.ndarray, rewards: np.ndarray) -> None:
        theta = np.asarray(theta, dtype=float)
        rewards = np.asarray(rewards, dtype=float)
        D, J = self.policy.D, self.policy.J
        if theta.ndim != 3 or theta.shape[1:] != (D, J):
            raise ValueError(f"theta: shape {theta.shape}, expected (N, {D}, {J})")
        if rewards.shape != (theta.shape[0],):
            raise ValueError(f"rewards: shape {rewards.shape}, expected ({theta.shape[0]},)")
        weights(rewards, self.config.transform, self.config.exp_h)  # validates NaN / negative
        pool_t, pool_r = theta, rewards
        if self.config.reuse and len(self.memory_rewards):
            pool_t = np.concatenate([theta, self.memory_theta])
            pool_r = np.concatenate([rewards, self.memory_rewards])
        X = self.data(pool_t, pool_r)
        self.post, self.last_trace = infer(self.post, X, self.config, self.tau0, self.groups)
        if self.config.reuse:
            keep = elite(pool_r, self.config.reuse)
            self.memory_theta, self.memory_rewards = pool_t[keep], pool_r[keep]

    # state --------------------------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        """Everything needed to continue, as plain lists with their shapes (JSON-able)."""
        arrays = {f.name: getattr(self.post, f.name) for f in dataclasses.fields(Posterior)}
        arrays["memory_theta"] = self.memory_theta
        arrays["memory_rewards"] = self.memory_rewards
        return {name: {"shape": list(a.shape), "data": a.ravel().tolist()} for name, a in arrays.items()}

    def load_state(self, state: dict[str, Any]) -> None:
        arrays = {name: np.array(v["data"], dtype=float).reshape(v["shape"]) for name, v in state.items()}
        self.memory_theta = arrays.pop("memory_theta")
        self.memory_rewards = arrays.pop("memory_rewards")
        self.post = Posterior(**arrays)
