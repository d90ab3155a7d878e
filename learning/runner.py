"""The learning loop: ask -> rollout -> tell, one iteration at a time, for any learner and any Env.

Persistence goes through a small interface (`RunLog`), so learning does not know the ledger:
every trial is handed to the log the moment it has ended (on the robot, before the next trial
starts), and each finished iteration with the learner's state and the run's rng state. A run
resumes from its last finished iteration: on a deterministic environment (the simulator) the
interrupted iteration is run again, ends bit-identical, and only its trials not yet logged are
logged; on the robot the trials already logged are reused and only the missing ones run. The log
is append-only: attempt numbers of a trial continue across resumes, so no attempt is replaced.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol, cast

import numpy as np

from learning.algos import make_algorithm, policy_options
from learning import protocol
from learning.protocol import Env, TrialReport
from learning.policy import PeriodicPolicy


@dataclass(frozen=True)
class RolloutRecord:
    k: int  # iteration
    n: int  # rollout index; n == rollouts is the execution of the mean policy
    attempt: int  # retries of an invalid trial count up
    kind: str  # "sample" or "mean"
    theta: np.ndarray  # (D, J)
    q_digest: str  # sha256 of the joint targets, to match logged trials on resume
    reward: float | None
    valid: bool
    reason: str | None
    info: dict[str, Any]


@dataclass(frozen=True)
class IterationRecord:
    k: int
    mean_theta: np.ndarray
    mean_reward: float | None
    mean_valid: bool
    best_reward: float | None
    state: dict[str, Any]  # the learner after tell()
    rng: dict[str, Any]  # the run rng's bit generator state at the end of the iteration


class RunLog(Protocol):
    def rollout(self, rec: RolloutRecord) -> None: ...
    def iteration(self, rec: IterationRecord) -> None: ...
    def last_iteration(self) -> IterationRecord | None: ...
    def logged_rollouts(self, k: int) -> list[RolloutRecord]: ...




def rollout_each(env: Env, q: np.ndarray, rng: np.random.Generator, on_trial: TrialReport):
    """Run trajectories q (H, T, 4) on env and hand each trial to `on_trial` as soon as it has ended.

    An environment that runs its trials one at a time declares `trial_by_trial = True` and takes
    `rollout(q, rng, on_trial=...)`, calling it after every trial (the robot). A batch environment
    (the simulator) keeps `rollout(q, rng)`: all H trials end together and are reported here, one by
    one, right after the batch returns. Either way every trial is reported exactly once, in order."""
    told: set[int] = set()

    def tell(h: int, reward: float | None, valid: bool, info: dict) -> None:
        told.add(h)
        on_trial(h, reward, valid, info)

    out = (cast(protocol.TrialByTrialEnv, env).rollout(q, rng, on_trial=tell) if protocol.trial_by_trial(env)
           else env.rollout(q, rng))
    for h in range(len(out.rewards)):
        if h not in told:
            valid = bool(out.valid[h])
            on_trial(h, float(out.rewards[h]) if valid else None, valid, out.info[h] if out.info else {})
    return out


@dataclass
class MemoryLog:
    """A RunLog in memory, starting after `last`: what a remote worker fills and sends back."""

    last: IterationRecord | None = None
    rollouts: list[RolloutRecord] = field(default_factory=list)
    iterations: list[IterationRecord] = field(default_factory=list)

    def rollout(self, rec: RolloutRecord) -> None:
        self.rollouts.append(rec)

    def iteration(self, rec: IterationRecord) -> None:
        self.iterations.append(rec)

    def last_iteration(self) -> IterationRecord | None:
        return self.iterations[-1] if self.iterations else self.last

    def logged_rollouts(self, k: int) -> list[RolloutRecord]:
        return [r for r in self.rollouts if r.k == k]


@dataclass(frozen=True)
class RunSpec:
    algo: str = "groups"
    algo_config: dict[str, Any] = field(default_factory=dict)
    iterations: int = 10
    rollouts: int = 20
    seed: int = 0
    retries: int = 3  # extra attempts for an invalid trial

    def __post_init__(self) -> None:
        if self.iterations < 1 or self.rollouts < 1 or self.retries < 0:
            raise ValueError(f"run: iterations = {self.iterations}, rollouts = {self.rollouts}, "
                             f"retries = {self.retries}: need iterations >= 1, rollouts >= 1, retries >= 0")


def q_digest(q: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(q, dtype=np.float64).tobytes()).hexdigest()[:16]


def policy_of(morphology, config: dict[str, Any] | None = None) -> PeriodicPolicy:
    """The policy of a run config (its T, J and basis) on a morphology (its neutral pose and limits)."""
    m = morphology
    return PeriodicPolicy(**policy_options(config), neutral=tuple(m.neutral_rad), limits=tuple(m.limits_rad))


def policy_for(env: Env, config: dict[str, Any] | None = None) -> PeriodicPolicy:
    return policy_of(env.morphology, config)


class Runner:
    """Runs one learning session of `spec` on `env`, logging to `log`."""

    def __init__(self, spec: RunSpec, env: Env, log: RunLog, policy: PeriodicPolicy | None = None,
                 on_iteration: Callable[[IterationRecord], None] | None = None):
        self.spec = spec
        self.env = env
        self.log = log
        self.policy = policy or policy_for(env, spec.algo_config)
        self.on_iteration = on_iteration
        config = {"rollouts": spec.rollouts, **spec.algo_config}
        self.rng = np.random.default_rng(spec.seed)
        self.algo = make_algorithm(spec.algo, self.policy, self.rng, config)
        self.start = 0
        last = log.last_iteration()
        if last is not None:
            self.algo.load_state(last.state)
            self.rng.bit_generator.state = last.rng
            self.start = last.k + 1

    @property
    def deterministic(self) -> bool:
        return protocol.deterministic(self.env)

    def _evaluate(self, k: int, first_n: int, theta: np.ndarray, kind: str, env_rng: np.random.Generator
                  ) -> list[RolloutRecord]:
        """Run the trials theta (n, D, J), retrying invalid ones; log every attempt as it ends; the final
        record of each trial. What is already logged for iteration k is kept: on the robot a trial that
        has a valid attempt (or used up its retries) is not run again, and new attempts are numbered
        after the logged ones; the simulator reruns the batch, identically, and logs only what is new."""
        q = self.policy.trajectories(theta)
        digests = [q_digest(x) for x in q]
        ns = [first_n + i for i in range(len(theta))]
        history: dict[int, list[RolloutRecord]] = {}
        for rec in self.log.logged_rollouts(k):
            history.setdefault(rec.n, []).append(rec)
        next_attempt = {n: 1 + max((r.attempt for r in history.get(n, [])), default=-1) for n in ns}
        tries = {n: [r for r in history.get(n, []) if r.q_digest == digests[i]] for i, n in enumerate(ns)}
        final: dict[int, RolloutRecord] = {}
        if not self.deterministic:
            for n, same in tries.items():
                done = next((r for r in same if r.valid), None)
                if done is None and len(same) > self.spec.retries:
                    done = same[-1]
                if done is not None:
                    final[n] = done
        todo = [i for i, n in enumerate(ns) if n not in final]
        rerun = 0  # the simulator's attempt number is its pass over the batch
        while todo:
            retry: list[int] = []
            batch = list(todo)

            def on_trial(j: int, reward: float | None, valid: bool, info: dict) -> None:
                i = batch[j]
                n = ns[i]
                if self.deterministic:
                    attempt = rerun
                    again = not valid and rerun < self.spec.retries
                else:
                    attempt = next_attempt[n]
                    next_attempt[n] += 1
                    again = not valid and len(tries[n]) < self.spec.retries
                rec = RolloutRecord(k, n, attempt, kind, theta[i], digests[i], reward if valid else None, valid,
                                    None if valid else str(info.get("reason", "invalid trial")), info)
                if not any(r.attempt == attempt for r in history.get(n, [])):
                    self.log.rollout(rec)
                tries[n].append(rec)
                final[n] = rec
                if again:
                    retry.append(i)

            rollout_each(self.env, q[batch], env_rng, on_trial)
            todo = retry
            rerun += 1
        return [final[n] for n in ns]

    def _tell(self, recs: list[RolloutRecord]) -> None:
        """The one place the learner hears a population: every sample with its reward (nan where the
        trial is invalid) and the validity mask."""
        theta = np.stack([r.theta for r in recs])
        valid = np.array([r.valid for r in recs])
        rewards = np.array([r.reward if r.valid else np.nan for r in recs], dtype=float)
        self.algo.tell(theta, rewards, valid)  # each learner drops the invalid samples its way

    def run(self, limit: int | None = None) -> list[IterationRecord]:
        """Run the remaining iterations (at most `limit` of them)."""
        done = []
        N = self.spec.rollouts
        end = self.spec.iterations if limit is None else min(self.spec.iterations, self.start + limit)
        for k in range(self.start, end):
            theta = self.algo.ask(self.rng, N)
            env_rng = np.random.default_rng(self.rng.integers(2**63))
            recs = self._evaluate(k, 0, theta, "sample", env_rng)
            self._tell(recs)
            mean_theta = self.algo.mean()
            mean_rng = np.random.default_rng(self.rng.integers(2**63))
            (mean_rec,) = self._evaluate(k, N, mean_theta[None], "mean", mean_rng)
            best = [r.reward for r in recs if r.valid]
            rec = IterationRecord(k, mean_theta, mean_rec.reward, mean_rec.valid, max(best, default=None),
                                  self.algo.state(), dict(self.rng.bit_generator.state))
            self.log.iteration(rec)
            done.append(rec)
            if self.on_iteration is not None:
                self.on_iteration(rec)
        return done
