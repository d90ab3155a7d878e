"""GrouPS — Group Factor Policy Search (Luck, Pajarinen, Berger, Kyrki & Ben Amor, AAAI 2016;
used for this crawler in Luck, Campbell, Jansen, Aukes & Ben Amor, RSS 2017).

Search distribution, per rollout n and joint group m (one latent Z_n shared by all groups):
    Theta_n^(m) = W^(m) Z_n + M^(m) + E_n^(m),   z_kj ~ N(0, 1),   e_ij ~ N(0, 1/tau_m)
Each step's latent z_nt = Z_n phi_t is inferred from the actions a_nt^(m) = Theta_n^(m) phi_t of the
best rollouts, weighted by reward (EM-style, as PoWER), with coordinate-ascent variational updates
of q(z), q(W), q(tau), q(alpha) and the mean M (AAAI 2016, Sec. 4); alpha is an ARD precision per
group and latent column. Every learner of this package starts from the same mean and the same
per-coefficient spread `init_std` (the first population's marginal std of every coefficient).

Two modes (docs/references.md#groups-readings):

"release" — the rules of the authors' MATLAB release GrouPS_v1.1.2 (2016), as its public Python port
  shows them: the elite's weights are normalised to sum to 1 over all its (rollout, step) pairs;
  Gamma priors tau ~ Gamma(1000, 1000) and alpha ~ Gamma(1, 1); sigma_M^2 = 100; passes of M, W, z,
  tau, alpha until the rows of M move by less than 0.01 in total or 20 passes; q(z) starts at the
  latents the rollouts were drawn with; the next sampler uses 1.5 W and tau / 1.5 ("anti-
  convergence"). One translation: the release's priors have mean 1 in its units; here their
  strengths (shapes 1000 and 1) are kept and both means are put at tau_0, the precision of the first
  population's noise, so that the release starts from the common spread. With weights summing to 1
  the data add D_m / 2 to tau's shape against the prior's 1000: tau stays at tau_0 and the release
  explores with a fixed noise; this is its rule, and benchmarks/learning.py shows what it costs.

"consistent" (the project's mode, the default) — what it changes, and why:
  * weights with mean 1 over the elite, spread over each rollout's steps so that a rollout counts
    as rank(Phi) observations: its T steps are Theta_n phi_t and span only rank(Phi) directions
    (2 for the paper's basis). Counting each step once (the first reading, docs/references.md#groups-readings) claims T/rank
    = 10 times the evidence the data hold, and ARD then keeps factors that sampling noise alone
    makes (tests/test_synergy.py shows both); tau's Gamma shape and the data terms agree either way;
  * the exploration model (z, W, tau, alpha) is fitted to the elite's offsets from the mean they
    were drawn around, as PoWER's variance update and CMA-ES's rank-mu update do. Fitted around
    the new mean (the release), the offsets lose the step the elite took together, and on an
    objective with a cross-joint synergy that step lies along the synergy;
  * W restarts every iteration from the weighted principal directions of those offsets (the closed
    form of probabilistic PCA, Tipping & Bishop 1999) and alpha from that W. A column that starts
    small sees only its posterior variance D_m [Sigma_W]_kk in alpha's update, each pass raises its
    alpha by about tau sum c, and it never grows again: carried over from the last iteration, this
    is how every column was pruned within two or three iterations (alpha 1e4-1e5) whatever the
    objective. ARD now decides afresh each iteration, on that iteration's evidence;
  * the mean is then the reward-weighted ridge regression of the elite's actions around the last
    mean (q(M) with the latent term out: it averages out of a weighted mean);
  * the inner loop runs until the variational bound changes by less than `tol` (relative);
  * no anti-convergence factor; the first population has no W part (it is PoWER's); an optional
    exploration floor; optional reuse of earlier rollouts with importance weights (the earlier
    sampler's density, the ratio capped at 1).

alpha: plain ARD with Gamma posteriors, or for rank R < min(G, K) - 1 a low-rank prior
log alpha = U V^T + row + column offsets (our reading of the RSS paper's "rank 1", after Bayesian
group factor analysis, Klami et al. 2015), point-estimated by block-coordinate Newton steps. With
row and column offsets, rank min(G, K) - 1 already represents every G x K matrix, so with the
crawler's two groups "rank 1" constrains nothing and GrouPS uses plain ARD.

`state()["summary"]` is the learned model in a stable JSON form for reports: W (D x K, as sampled),
tau (G,), alpha (G x K), groups, the share of the exploration variance that W carries, and the
exploration per joint (`learning.exploration`).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from learning.group_factors import Data, Layout, Posterior, Priors, alpha_mean, infer_joint, infer_offsets, tau_mean
from learning.exploration import coefficient_exploration, gaussian_logpdf, pack, unpack
from learning.policy import PeriodicPolicy
from learning.transforms import TRANSFORMS, elite, select_valid, weights

MODES = ("consistent", "release")
RENAMED = {"faithful": "'faithful' was renamed: 'release' follows the 2016 release's rules, "
                       "'consistent' is the project's mode"}
DEFAULTS = {  # per mode: the values a None option takes
    "release": {"a_tau": 1000.0, "a_alpha": 1.0, "anti_convergence": 1.5, "max_passes": 20, "init_share": 0.5},
    "consistent": {"a_tau": 1.0, "a_alpha": 1e-3, "anti_convergence": 1.0, "max_passes": 100, "init_share": 0.0},
}


@dataclass(frozen=True)
class GroupsConfig:
    groups: tuple[tuple[int, ...], ...] = ((0, 1), (2, 3))  # fin joints, base joints
    latent: int = 3
    rank: int = 1
    rollouts: int = 20
    best: int | None = None  # elite rollouts; None: half of them (the paper's 10 of 20)
    mode: str = "consistent"
    transform: str = "exp"
    exp_h: float = 10.0
    init_std: float = 0.15  # rad: the first population's std of every coefficient (all learners)
    init_share: float | None = None  # of that variance carried by W; None: 0 consistent, 0.5 release
    floor: float = 0.0  # rad: smallest noise std per coefficient the sampler keeps (0: none)
    sigma_m2: float = 100.0  # prior variance of M around the last mean (the release's trust region)
    a_tau: float | None = None  # Gamma prior of tau (its mean is tau_0); None: 1 consistent, 1000 release
    a_alpha: float | None = None  # Gamma prior of alpha: shape; None: 1e-3 consistent, 1 release
    b_alpha: float | None = None  # and rate; None: 1e-5 consistent, a_alpha / tau_0 release (mean tau_0)
    lam: float = 0.1  # L2 penalty of the low-rank factors U, V
    anti_convergence: float | None = None  # None: 1.5 release, 1.0 consistent
    reuse: int = 0  # best earlier rollouts added to the pool, importance-weighted (consistent mode)
    max_passes: int | None = None  # inner passes at most; None: 20 release, 100 consistent
    tol: float = 1e-3  # relative change of the bound that ends the inner loop (consistent)

    def __post_init__(self) -> None:
        if self.mode in RENAMED:
            raise ValueError(f"mode = {self.mode!r}: {RENAMED[self.mode]}")
        if self.mode not in MODES:
            raise ValueError(f"mode = {self.mode!r}: must be one of {', '.join(MODES)}")
        if self.transform not in TRANSFORMS:
            raise ValueError(f"transform = {self.transform!r}: must be one of {', '.join(TRANSFORMS)}")
        for name, value in DEFAULTS[self.mode].items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, value)
        if self.best is None:
            object.__setattr__(self, "best", max(1, self.rollouts // 2))
        if self.b_alpha is None:
            b = self.a_alpha / self.tau0 if self.mode == "release" else 1e-5
            object.__setattr__(self, "b_alpha", b)
        checks = [("rollouts", self.rollouts >= 1, ">= 1"), ("latent", self.latent >= 0, ">= 0"),
                  ("rank", self.rank >= 1, ">= 1"), ("best", 1 <= self.best <= self.rollouts + self.reuse,
                                                      f"in [1, rollouts + reuse = {self.rollouts + self.reuse}]"),
                  ("exp_h", self.exp_h > 0, "> 0"), ("init_std", self.init_std > 0, "> 0"),
                  ("init_share", 0 <= self.init_share < 1, "in [0, 1)"), ("floor", self.floor >= 0, ">= 0"),
                  ("sigma_m2", self.sigma_m2 > 0, "> 0"), ("a_tau", self.a_tau > 0, "> 0"),
                  ("a_alpha", self.a_alpha > 0, "> 0"), ("b_alpha", self.b_alpha > 0, "> 0"),
                  ("lam", self.lam >= 0, ">= 0"), ("anti_convergence", self.anti_convergence >= 1, ">= 1"),
                  ("reuse", self.reuse >= 0, ">= 0"), ("max_passes", self.max_passes >= 1, ">= 1"),
                  ("tol", self.tol >= 0, ">= 0")]
        for name, ok, allowed in checks:
            if not ok:
                raise ValueError(f"{name} = {getattr(self, name)}: must be {allowed}")
        if self.latent and self.init_share == 0 and self.mode == "release":
            raise ValueError("init_share = 0: the release's inner loop needs a non-zero W to start from")
        joints = sorted(j for g in self.groups for j in g)
        if joints != list(range(len(joints))) or any(len(g) == 0 for g in self.groups):
            raise ValueError(f"groups = {[list(g) for g in self.groups]}: every joint 0..D-1 exactly once, "
                             f"no empty group")
        if self.mode == "release" and self.reuse:
            raise ValueError(f"reuse = {self.reuse}: sample reuse is a consistent-mode option")

    @property
    def factor(self) -> float:
        """The anti-convergence factor: the sampler uses f W and tau / f after each update."""
        return float(self.anti_convergence)

    @property
    def tau0(self) -> float:
        """Noise precision of the first population: its variance init_std^2 minus W's share."""
        return 1.0 / ((1.0 - self.init_share) * self.init_std**2)

    @property
    def low_rank(self) -> bool:
        """Whether rank R constrains alpha: R < min(G, K) - 1 (offsets take the rest)."""
        return self.rank < min(len(self.groups), self.latent) - 1

    def priors(self) -> Priors:
        return Priors(self.sigma_m2, self.a_tau, self.tau0, self.a_alpha, self.b_alpha, self.low_rank, self.lam)




# the learner --------------------------------------------------------------------------------------
@dataclass
class GrouPS:
    """ask(rng) -> theta (N, D, J); tell(theta, rewards, valid=None); mean() -> (D, J).

    Invalid trials (valid[n] False, their reward ignored) are dropped: the elite and its weights
    come from the valid ones; with none valid, tell() changes nothing but the iteration count."""

    policy: PeriodicPolicy
    config: GroupsConfig = field(default_factory=GroupsConfig)
    rng: dataclasses.InitVar[np.random.Generator | None] = None
    mean0: dataclasses.InitVar[np.ndarray | None] = None
    post: Posterior = field(init=False)
    told: int = field(init=False, default=0)
    memory_theta: np.ndarray = field(init=False)
    memory_rewards: np.ndarray = field(init=False)
    memory_logp: np.ndarray = field(init=False)
    last_trace: list[float] = field(init=False, default_factory=list)

    def __post_init__(self, rng, mean0) -> None:
        cfg = self.config
        D, J, K = self.policy.D, self.policy.J, cfg.latent
        if sorted(j for g in cfg.groups for j in g) != list(range(D)):
            raise ValueError(f"groups = {[list(g) for g in cfg.groups]} do not cover the policy's {D} joints")
        G, R = len(cfg.groups), cfg.rank
        rng = rng if rng is not None else np.random.default_rng(0)
        M = np.zeros((D, J)) if mean0 is None else np.array(mean0, dtype=float).reshape(D, J)
        Omega = np.zeros((D, K))
        if K and cfg.init_share > 0:  # random directions, every joint's share exactly init_share
            Omega = rng.standard_normal((D, K))
            Omega *= np.sqrt(cfg.init_share) * cfg.init_std / np.linalg.norm(Omega, axis=1, keepdims=True)
        w2 = max(cfg.init_share * cfg.init_std**2, 1e-12)
        self.post = Posterior(
            M=M, Sigma_M=np.zeros((G, J, J)), Omega=Omega, Sigma_W=np.zeros((G, K, K)),
            tau_shape=np.full(G, cfg.a_tau), tau_rate=np.full(G, cfg.a_tau / cfg.tau0),
            alpha_shape=np.full((G, K), 1.0), alpha_rate=np.full((G, K), w2),
            U=np.zeros((G, R)), V=np.zeros((K, R)), row=np.full(G, -np.log(w2)), col=np.zeros(K),
        )
        self.memory_theta = np.zeros((0, D, J))
        self.memory_rewards = np.zeros(0)
        self.memory_logp = np.zeros(0)
        self._asked: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def layout(self) -> Layout:
        return Layout.of(self.config.groups)

    def sampling(self) -> tuple[np.ndarray, np.ndarray]:
        """The W (D, K) and per-joint noise std (D,) the next rollouts are drawn with: the posterior's
        W times the anti-convergence factor f and its tau divided by f (after the first update), the
        noise std never below `floor`."""
        f = self.config.factor if self.told else 1.0
        std = np.sqrt(f / tau_mean(self.post))[self.layout.row_group]
        return f * self.post.Omega, np.maximum(std, self.config.floor)

    def sampler_logpdf(self, theta: np.ndarray) -> np.ndarray:
        """log density of theta (N, D, J) under the sampler: columns j iid N(M_j, W W^T + diag(std^2))."""
        W, std = self.sampling()
        return gaussian_logpdf(theta, self.post.M, W @ W.T + np.diag(std**2))

    def ask(self, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
        n = self.config.rollouts if n is None else n
        D, J, K = self.policy.D, self.policy.J, self.config.latent
        W, std = self.sampling()
        Z = rng.standard_normal((n, K, J))
        E = rng.standard_normal((n, D, J)) * std[None, :, None]
        theta = np.einsum("dk,nkj->ndj", W, Z) + self.post.M[None] + E
        self._asked = (theta, Z)
        return theta

    def mean(self) -> np.ndarray:
        return self.post.M.copy()

    def data(self, theta: np.ndarray, rewards: np.ndarray, ratio: np.ndarray | None = None,
             Z0: np.ndarray | None = None) -> Data:
        """The elite's statistics from a pool of rollouts: release, weights summing to 1;
        consistent, each elite rollout counts as rank(Phi) observations. `ratio`: importance ratios of the pool (1 for
        fresh rollouts); Z0 (N, K, J): the latents the pool was drawn with."""
        cfg = self.config
        idx = elite(rewards, cfg.best)
        w = weights(rewards, cfg.transform, cfg.exp_h)[idx]
        if ratio is not None:
            w = w * ratio[idx]
        if w.sum() <= 0:
            w = np.ones_like(w)
        T = self.policy.T
        per = w / (w.sum() * T) if cfg.mode == "release" else w / w.mean() * self.policy.rank / T
        A = np.einsum("ndj,jt->ndt", theta[idx], self.policy.phi)
        return Data.from_rollouts(A, np.repeat(per[:, None], T, axis=1), self.policy.phi,
                                  None if Z0 is None else Z0[idx])

    def tell(self, theta: np.ndarray, rewards: np.ndarray, valid: np.ndarray | None = None) -> None:
        theta, rewards, keep = select_valid(theta, rewards, valid, self.policy.D, self.policy.J)
        asked, self._asked = self._asked, None
        self.told += 1
        if len(rewards) == 0:
            return
        weights(rewards, self.config.transform, self.config.exp_h)  # refuse negative rewards for 'none'
        cfg = self.config
        if cfg.mode == "release":
            Z0 = None  # q(z) starts at the drawn latents when theta is the population of the last ask()
            if asked is not None and asked[0].shape[0] > keep.max() and np.array_equal(asked[0][keep], theta):
                Z0 = asked[1][keep]
            X = self.data(theta, rewards, Z0=Z0)
            self.post, self.last_trace = infer_joint(self.post, X, cfg.priors(), self.layout, cfg.max_passes, 0.01)
            return
        logp = self.sampler_logpdf(theta)
        pool_t, pool_r, pool_logp, ratio = theta, rewards, logp, np.ones(len(rewards))
        if cfg.reuse and len(self.memory_rewards):
            pool_t = np.concatenate([theta, self.memory_theta])
            pool_r = np.concatenate([rewards, self.memory_rewards])
            pool_logp = np.concatenate([logp, self.memory_logp])
            ratio = np.concatenate([ratio, np.minimum(1.0, np.exp(self.sampler_logpdf(self.memory_theta)
                                                                   - self.memory_logp))])
        X = self.data(pool_t, pool_r, ratio)
        self.post, self.last_trace = infer_offsets(self.post, X, cfg.priors(), self.layout, cfg.max_passes, cfg.tol)
        if cfg.reuse:
            best = elite(pool_r, cfg.reuse)
            self.memory_theta, self.memory_rewards, self.memory_logp = pool_t[best], pool_r[best], pool_logp[best]

    # what reports read ----------------------------------------------------------------------------
    def exploration(self) -> dict[str, Any]:
        W, std = self.sampling()
        var = np.sum(W**2, axis=1) + std**2  # per coefficient of each joint
        share = float(np.sum(W**2) / np.sum(var)) if var.sum() > 0 else 0.0
        blocks = var[:, None, None] * np.eye(self.policy.J)[None]
        return {**coefficient_exploration(blocks, self.policy.phi), "latent_share": share}

    def summary(self) -> dict[str, Any]:
        W, std = self.sampling()
        tau = (1.0 / std**2)[[g[0] for g in self.config.groups]]
        return {"W": W.tolist(), "tau": tau.tolist(), "alpha": alpha_mean(self.post, self.config.priors()).tolist(),
                "groups": [list(g) for g in self.config.groups], "exploration": self.exploration(),
                "inner_passes": len(self.last_trace)}

    # state --------------------------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        """Everything needed to continue, as plain lists with their shapes (JSON-able), and the
        summary (derived, ignored by load_state)."""
        arrays = {f.name: getattr(self.post, f.name) for f in dataclasses.fields(Posterior)}
        arrays.update(memory_theta=self.memory_theta, memory_rewards=self.memory_rewards, memory_logp=self.memory_logp)
        return {**pack(arrays), "told": self.told, "summary": self.summary()}

    def load_state(self, state: dict[str, Any]) -> None:
        arrays = unpack(state)
        self.memory_theta = arrays.pop("memory_theta")
        self.memory_rewards = arrays.pop("memory_rewards")
        self.memory_logp = arrays.pop("memory_logp", np.zeros(len(self.memory_rewards)))
        self.told = int(state.get("told", 1))
        self.post = Posterior(**arrays)
        self._asked = None
