"""The peers of GrouPS, with the same interface (ask(rng) -> theta (N, D, J), tell, mean), budget
and parametrisation (the policy's Theta), so runs compare side by side."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from learning.policy import PeriodicPolicy
from learning.transforms import TRANSFORMS, check_rewards, elite, weights


def _check(theta: np.ndarray, rewards: np.ndarray, D: int, J: int) -> tuple[np.ndarray, np.ndarray]:
    theta = np.asarray(theta, dtype=float)
    if theta.ndim != 3 or theta.shape[1:] != (D, J):
        raise ValueError(f"theta: shape {theta.shape}, expected (N, {D}, {J})")
    rewards = check_rewards(rewards)
    if rewards.shape != (theta.shape[0],):
        raise ValueError(f"rewards: shape {rewards.shape}, expected ({theta.shape[0]},)")
    return theta, rewards


def _arrays(d: dict[str, np.ndarray]) -> dict[str, Any]:
    return {k: {"shape": list(v.shape), "data": v.ravel().tolist()} for k, v in d.items()}


def _unarrays(d: dict[str, Any]) -> dict[str, np.ndarray]:
    return {k: np.array(v["data"], dtype=float).reshape(v["shape"]) for k, v in d.items()}


@dataclass(frozen=True)
class PowerConfig:
    rollouts: int = 20
    best: int | None = None  # rollouts (over all iterations) in each update; None: half of `rollouts`
    transform: str = "exp"
    exp_h: float = 10.0
    init_std: float = 0.15  # rad per coefficient, as GrouPS's initial exploration
    adapt_std: bool = True  # reward-weighted variance update (Kober & Peters' variance adaptation)
    min_std: float = 1e-3

    def __post_init__(self) -> None:
        if self.best is None:
            object.__setattr__(self, "best", max(1, self.rollouts // 2))
        if self.transform not in TRANSFORMS:
            raise ValueError(f"PoWER transform {self.transform!r}: must be one of {', '.join(TRANSFORMS)}")


@dataclass
class Power:
    """PoWER (Kober & Peters, NIPS 2008): theta <- theta + sum_i w_i (theta_i - theta) / sum_i w_i over
    the `best` rollouts of all iterations so far (importance sampling by keeping the best)."""

    policy: PeriodicPolicy
    config: PowerConfig = field(default_factory=PowerConfig)
    mean0: np.ndarray | None = None
    M: np.ndarray = field(init=False)
    std: np.ndarray = field(init=False)
    memory_theta: np.ndarray = field(init=False)
    memory_rewards: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        D, J = self.policy.D, self.policy.J
        self.M = np.zeros((D, J)) if self.mean0 is None else np.array(self.mean0, dtype=float).reshape(D, J)
        self.std = np.full((D, J), self.config.init_std)
        self.memory_theta = np.zeros((0, D, J))
        self.memory_rewards = np.zeros(0)

    def ask(self, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
        n = self.config.rollouts if n is None else n
        return self.M[None] + self.std[None] * rng.standard_normal((n,) + self.M.shape)

    def tell(self, theta: np.ndarray, rewards: np.ndarray) -> None:
        theta, rewards = _check(theta, rewards, self.policy.D, self.policy.J)
        weights(rewards, self.config.transform, self.config.exp_h)  # validates
        pool_t = np.concatenate([theta, self.memory_theta])
        pool_r = np.concatenate([rewards, self.memory_rewards])
        idx = elite(pool_r, self.config.best)
        w = weights(pool_r, self.config.transform, self.config.exp_h)[idx]
        if w.sum() <= 0:
            w = np.ones_like(w)
        eps = pool_t[idx] - self.M[None]
        self.M = self.M + np.einsum("n,ndj->dj", w, eps) / w.sum()
        if self.config.adapt_std:
            var = np.einsum("n,ndj->dj", w, eps**2) / w.sum()
            self.std = np.maximum(np.sqrt(var), self.config.min_std)
        self.memory_theta, self.memory_rewards = pool_t[idx], pool_r[idx]

    def mean(self) -> np.ndarray:
        return self.M.copy()

    def state(self) -> dict[str, Any]:
        return _arrays({"M": self.M, "std": self.std, "memory_theta": self.memory_theta,
                        "memory_rewards": self.memory_rewards})

    def load_state(self, state: dict[str, Any]) -> None:
        a = _unarrays(state)
        self.M, self.std, self.memory_theta, self.memory_rewards = a["M"], a["std"], a["memory_theta"], a["memory_rewards"]


@dataclass(frozen=True)
class SearchConfig:
    """A population size and the initial search spread (rad per coefficient, as GrouPS's)."""

    rollouts: int = 20
    init_std: float = 0.15


class CmaConfig(SearchConfig):
    pass


@dataclass
class Cma:
    """CMA-ES through the `cma` package (Hansen): ask/tell on negated rewards; the policy to evaluate
    is the distribution mean (es.result.xfavorite). Its samples come from a private generator seeded
    from the run's rng at construction, and its state is the list of told generations, replayed on
    load, so a resumed run continues with the very same samples."""

    policy: PeriodicPolicy
    config: CmaConfig = field(default_factory=CmaConfig)
    rng: np.random.Generator | None = None
    mean0: np.ndarray | None = None
    seed: int = field(init=False)
    told: list[tuple[list[float], list[float]]] = field(init=False, default_factory=list)

    def __post_init__(self) -> None:
        rng = self.rng if self.rng is not None else np.random.default_rng(0)
        self.seed = int(rng.integers(1, 2**31 - 1))
        self.rng = None
        self._start()

    def _start(self) -> None:
        import cma

        D, J = self.policy.D, self.policy.J
        x0 = np.zeros(D * J) if self.mean0 is None else np.asarray(self.mean0, dtype=float).ravel()
        self._draw = np.random.default_rng(self.seed)
        opts = {"popsize": self.config.rollouts, "seed": self.seed, "verbose": -9,
                "randn": lambda *shape: self._draw.standard_normal(shape)}
        self.es = cma.CMAEvolutionStrategy(x0, self.config.init_std, opts)
        self._pending: np.ndarray | None = None

    def ask(self, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
        if n not in (None, self.config.rollouts):
            raise ValueError(f"CMA-ES asks for its population of {self.config.rollouts}, not {n}")
        self._pending = np.array(self.es.ask())
        return self._pending.reshape(-1, self.policy.D, self.policy.J)

    def tell(self, theta: np.ndarray, rewards: np.ndarray) -> None:
        theta, rewards = _check(theta, rewards, self.policy.D, self.policy.J)
        flat = theta.reshape(len(theta), -1)
        if self._pending is None or flat.shape != self._pending.shape:
            self._pending = None
            raise ValueError("CMA-ES tell: theta must be the population of the last ask()")
        self.es.tell(list(flat), list(-rewards))
        self.told.append((flat.ravel().tolist(), (-rewards).tolist()))
        self._pending = None

    def mean(self) -> np.ndarray:
        return np.asarray(self.es.result.xfavorite, dtype=float).reshape(self.policy.D, self.policy.J)

    def state(self) -> dict[str, Any]:
        return {"seed": self.seed, "told": self.told}

    def load_state(self, state: dict[str, Any]) -> None:
        self.seed = int(state["seed"])
        self._start()
        self.told = []
        n = self.policy.D * self.policy.J
        for flat, f in state["told"]:
            self.es.ask()
            pop = np.array(flat, dtype=float).reshape(-1, n)
            self.es.tell(list(pop), list(f))
            self.told.append((flat, f))


class RandomConfig(SearchConfig):
    pass


@dataclass
class RandomSearch:
    """Pure random search: every iteration draws around the start; the policy to evaluate is the
    best rollout seen so far."""

    policy: PeriodicPolicy
    config: RandomConfig = field(default_factory=RandomConfig)
    mean0: np.ndarray | None = None
    best_theta: np.ndarray = field(init=False)
    best_reward: float = field(init=False, default=-np.inf)

    def __post_init__(self) -> None:
        D, J = self.policy.D, self.policy.J
        self.start = np.zeros((D, J)) if self.mean0 is None else np.array(self.mean0, dtype=float).reshape(D, J)
        self.best_theta = self.start.copy()

    def ask(self, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
        n = self.config.rollouts if n is None else n
        return self.start[None] + self.config.init_std * rng.standard_normal((n,) + self.start.shape)

    def tell(self, theta: np.ndarray, rewards: np.ndarray) -> None:
        theta, rewards = _check(theta, rewards, self.policy.D, self.policy.J)
        i = int(np.argmax(rewards))
        if rewards[i] > self.best_reward:
            self.best_reward, self.best_theta = float(rewards[i]), theta[i].copy()

    def mean(self) -> np.ndarray:
        return self.best_theta.copy()

    def state(self) -> dict[str, Any]:
        return {"best_reward": self.best_reward if np.isfinite(self.best_reward) else None,
                **_arrays({"best_theta": self.best_theta})}

    def load_state(self, state: dict[str, Any]) -> None:
        self.best_reward = -np.inf if state["best_reward"] is None else float(state["best_reward"])
        self.best_theta = _unarrays({"best_theta": state["best_theta"]})["best_theta"]
