"""The form-function loop: learning runs on tagged designs, recorded in the ledger; evaluations.

A run = (design tag, environment, algorithm, config, seed). Runs execute in this process, in local
worker processes, or on a Dask cluster. Each run has one owner at a time (chelonia.store.owner); here and
in local workers the owner writes the ledger itself, trial by trial; on a Dask cluster the client
owns the ledger and commits what the workers send back (chelonia.jobs.cluster). The ledger is also how
progress is followed.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from chelonia.jobs import cluster
from chelonia.model.spec import CrawlerDesign
from chelonia.jobs.designs import load_design
from chelonia.errors import UserError
from chelonia.store.ledger import LeaseLost, Ledger, busy_text, lease_live, recorded_version
from chelonia.store.owner import holding, new_owner, owning
from chelonia.jobs.pool import run_in_pool
from learning import protocol
from learning.algos import ALGORITHMS, full_config
from chelonia.jobs.envs import ENVIRONMENTS, make
from chelonia.model.morphology import morphology_of
from learning.sim.crawler import BODIES, SIM_VERSION, SimConfig, model_version as body_model
from learning.runner import IterationRecord, MemoryLog, RolloutRecord, Runner, RunSpec, policy_for

log = logging.getLogger(__name__)

LIMITS = {
    "--iterations": (1, 10_000),
    "--rollouts": (2, 10_000),
    "--sessions": (1, 1_000),
    "--seed": (0, 2**63 - 1),
    "--workers": (1, 256),
    "--repeats": (1, 1_000),
}


def check_count(option: str, value: int) -> None:
    """UserError unless `value` is an integer within the option's range."""
    lo, hi = LIMITS[option]
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise UserError(f"{option} = {value}: must be an integer in [{lo}, {hi}]")


class LedgerLog:
    """learning.runner.RunLog on the ledger: one short transaction per rollout and per iteration,
    each checking that `owner` still holds the run. `failed`, if given, says why the run must stop (a
    heartbeat that failed): nothing more is committed, LeaseLost instead — the stop of last resort, when
    the main thread cannot be interrupted (SIGINT ignored, as under nohup)."""

    def __init__(
        self, ledger: Ledger, run_id: str, owner: str | None = None, failed: Callable[[], str | None] | None = None
    ):
        self.ledger = ledger
        self.run_id = run_id
        self.owner = owner
        self.failed = failed

    def _check(self) -> None:
        why = self.failed() if self.failed is not None else None
        if why:
            raise LeaseLost(f"run {self.run_id} stopped: {why}; resume it with `chelonia learn --resume {self.run_id}`")

    def rollout(self, rec: RolloutRecord) -> None:
        self._check()
        self.ledger.add_rollout(
            self.run_id,
            rec.k,
            rec.n,
            rec.attempt,
            rec.kind,
            rec.theta.tolist(),
            rec.q_digest,
            rec.reward,
            rec.valid,
            rec.reason,
            plain_info(rec.info),
            owner=self.owner,
        )

    def iteration(self, rec: IterationRecord) -> None:
        self._check()
        self.ledger.add_iteration(
            self.run_id,
            rec.k,
            rec.mean_theta.tolist(),
            rec.mean_reward,
            rec.mean_valid,
            rec.best_reward,
            rec.state,
            rec.rng,
            owner=self.owner,
        )

    def last_iteration(self) -> IterationRecord | None:
        its = self.ledger.iterations(self.run_id)
        if not its:
            return None
        d = its[-1]
        return IterationRecord(
            d["k"],
            np.array(d["mean_theta"]),
            d["mean_reward"],
            bool(d["mean_valid"]),
            d["best_reward"],
            d["state"],
            d["rng"],
        )

    def logged_rollouts(self, k: int) -> list[RolloutRecord]:
        return [
            RolloutRecord(
                r["k"],
                r["n"],
                r["attempt"],
                r["kind"],
                np.array(r["theta"]),
                r["q_digest"],
                r["reward"],
                bool(r["valid"]),
                r["reason"],
                r["info"],
            )
            for r in self.ledger.rollouts(self.run_id, k)
        ]


def plain_info(info: dict[str, Any]) -> dict[str, Any]:
    """A trial's info with numpy scalars as plain JSON values."""
    out = {}
    for k, v in info.items():
        if isinstance(v, (np.floating, np.integer, np.bool_)):
            v = v.item()
        out[k] = v
    return out


def run_id_for(tag: str, env: str, algo: str, seed: int) -> str:
    salt = f"{tag}|{env}|{algo}|{seed}|{time.time_ns()}|{os.getpid()}"
    return f"{tag[:6]}-{algo}-{env.split(':')[-1]}-s{seed}-{hashlib.sha256(salt.encode()).hexdigest()[:6]}"


def status_of(row: dict[str, Any]) -> str:
    """running | finished | interrupted | queued | created: a 'running' run without a live owner was
    interrupted; a 'created' one held by a live command waits for a worker of it (queued)."""
    status = row["status"]
    live = lease_live(row.get("lease"))
    if status == "running" and not live:
        return "interrupted"
    if status == "created" and live:
        return "queued"
    return status


def environment(name: str, design: CrawlerDesign, options: dict[str, Any]):
    """The environment `name` for a design's morphology; bad options are the user's error."""
    try:
        return make(name, morphology_of(design), **options)
    except ValueError as e:
        raise UserError(f"--env {name}: {e}") from None


def check_env(env: str) -> None:
    if env not in ENVIRONMENTS:
        raise UserError(f"--env {env}: must be one of {', '.join(ENVIRONMENTS)}")


def validate_runs(
    ledger: Ledger,
    tag: str,
    env: str,
    algo: str,
    seed: int,
    sessions: int,
    iterations: int,
    rollouts: int,
    algo_config: dict[str, Any] | None = None,
) -> tuple[str, dict[str, Any]]:
    """The design's tag and the algorithm's full config of runs that may be created; UserError if not."""
    row = ledger.design(tag)
    check_env(env)
    if algo not in ALGORITHMS:
        raise UserError(f"--algo {algo}: must be one of {', '.join(ALGORITHMS)}")
    for name, value in (
        ("--iterations", iterations),
        ("--rollouts", rollouts),
        ("--sessions", sessions),
        ("--seed", seed),
    ):
        check_count(name, value)
    check_count("--seed", seed + sessions - 1)
    try:
        cfg = full_config(algo, {"rollouts": rollouts, **(algo_config or {})})
        RunSpec(algo, cfg, iterations, rollouts, seed)
    except ValueError as e:
        raise UserError(f"--algo {algo}: {e}") from None
    return row.tag, cfg


def model_version(env: str, options: dict[str, Any] | None = None) -> str | None:
    """The simulator model an environment runs with its options (None for the robot): the body's."""
    if not env.startswith("sim:"):
        return None
    body = str((options or {}).get("body", SimConfig.body))
    if body not in BODIES:
        return SIM_VERSION
    return body_model(body, str((options or {}).get("mount", "")))


def check_same_model(row: dict[str, Any], doing: str) -> None:
    """UserError when a simulated run was recorded with another simulator model than this one runs:
    its rewards and new ones would mix two physics."""
    have, now = recorded_version(row), model_version(row["env"], row.get("options"))
    if have != now:
        raise UserError(
            f"run {row['id']} was learned with simulator model {have}; this chelonia simulates model "
            f"{now}, so {doing} would mix two physics: start a new run with `chelonia learn {row['tag']}`"
        )


def resumable(ledger: Ledger, run_id: str, new_options: bool = False) -> dict[str, Any]:
    """The run `run_id` if it can be resumed (`learn --resume`, chelonia.api.learn(resume=...)): UserError when
    new learner options are given, the run is finished or held by a live owner, or it was learned under another
    simulator model."""
    if new_options:
        raise UserError(
            "--resume continues with the run's own options; --algo-set, --algo-config and --mode start new runs"
        )
    row = ledger.run(run_id)
    if row["status"] == "finished":
        raise UserError(f"run {row['id']} is already finished; start a new one with `chelonia learn {row['tag']}`")
    check_same_model(row, "resuming it")
    if lease_live(row["lease"]):  # running, or queued by the live command that created it
        raise UserError(busy_text(row["id"], row["lease"], running=row["status"] == "running"))
    return row


def create_runs(
    ledger: Ledger,
    tag: str,
    env: str,
    algo: str,
    seed: int,
    sessions: int,
    iterations: int,
    rollouts: int,
    algo_config: dict[str, Any] | None = None,
    env_options: dict[str, Any] | None = None,
    owner: str | None = None,
) -> list[str]:
    """Register `sessions` runs (seeds seed .. seed + sessions - 1) of one design; `env_options` (the
    robot's settings) are stored with each run; `owner`, the command that will execute them (pass it to
    `learn`), holds each one's lease from the moment it exists."""
    tag, cfg = validate_runs(ledger, tag, env, algo, seed, sessions, iterations, rollouts, algo_config)
    ids = []
    for s in range(seed, seed + sessions):
        rid = run_id_for(tag, env, algo, s)
        ledger.add_run(
            rid,
            tag,
            env,
            algo,
            cfg,
            s,
            iterations,
            rollouts,
            options=env_options,
            sim_version=model_version(env, env_options),
            owner=owner,
        )
        ids.append(rid)
    return ids


def _run_options(home: Path, row: dict[str, Any], given: dict[str, Any] | None) -> dict[str, Any]:
    """The environment options of a run: those stored with it, then those given now."""
    options = {**row.get("options", {}), **(given or {})}
    if row["env"] == "hardware":
        options.setdefault("log_dir", str(Path(home) / "hardware" / row["id"]))
    return options


def execute_run(
    home: str | Path,
    run_id: str,
    env_options: dict[str, Any] | None = None,
    on_iteration: Callable[[IterationRecord], None] | None = None,
    threads: int | None = None,
    env=None,
    owner: str | None = None,
) -> dict[str, Any]:
    """Run (or resume) one run to the end as its one owner (`owner`: the command that holds it; a new
    owner otherwise). Safe to call in a worker process; `threads` caps the simulator's threads (one per
    worker when workers share the cores); `env`, if given, is an environment already built (the connected
    robot), which stays open. A heartbeat that fails turns the robot's torque off at once and stops the
    run (LeaseLost, the run interrupted)."""
    if threads is not None:
        import numba

        numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    home = Path(home)
    with Ledger(home) as ledger:
        row = ledger.run(run_id)
        if row["status"] == "finished":
            raise UserError(f"run {run_id} is already finished; start a new one with `chelonia learn {row['tag']}`")
        check_same_model(row, "resuming it")
        built = env is None
        halt: list[Callable[[], None]] = []  # what a failed heartbeat does first: the robot's torque off
        with owning(ledger, [run_id], owner, on_fail=halt) as own:
            ledger.set_durable(row["env"] == "hardware")  # a committed robot trial survives a power cut
            design = load_design(ledger, row["tag"])
            if built:
                env = environment(row["env"], design, _run_options(home, row, env_options))
            elif row["env"] == "hardware":
                protocol.set_log_dir(env, _run_options(home, row, None)["log_dir"])
            halt.append(lambda: _torque_off(env))
            try:
                spec = RunSpec(row["algo"], dict(row["config"]), row["iterations"], row["rollouts"], row["seed"])
                done = len(ledger.iterations(run_id))
                log.info(
                    "run %s: %s on %s, %d of %d iterations done",
                    run_id,
                    row["algo"],
                    row["env"],
                    done,
                    row["iterations"],
                )

                def logged(rec: IterationRecord) -> None:
                    shown = f"{rec.mean_reward:.2f} cm" if rec.mean_reward is not None else "invalid"
                    log.info("run %s: iteration %d done, mean policy %s", run_id, rec.k, shown)
                    if on_iteration is not None:
                        on_iteration(rec)

                beat = own.heartbeat
                trials = LedgerLog(ledger, run_id, own.owner, failed=lambda: beat.failed if beat is not None else None)
                Runner(spec, env, trials, policy_for(env, dict(row["config"])), logged).run()
                own.finished(run_id)
                log.info("run %s: finished", run_id)
            except KeyboardInterrupt:
                failed = own.heartbeat.failed if own.heartbeat is not None else None
                if failed:
                    raise LeaseLost(
                        f"run {run_id} stopped: {failed}; resume it with `chelonia learn --resume {run_id}`"
                    ) from None
                raise
            finally:
                if built:
                    protocol.close(env)
        return summary(ledger, run_id)


def _torque_off(env) -> None:
    """The robot's servos limp at once (a failed heartbeat, from its thread); nothing for a simulator."""
    bus = getattr(env, "bus", None)
    if bus is not None:
        bus.torque_off_quietly()


def summary(ledger: Ledger, run_id: str) -> dict[str, Any]:
    row = ledger.run(run_id)
    its = ledger.iterations(run_id)
    means = [i["mean_reward"] for i in its]
    valid = [m for m in means if m is not None]
    return {
        "id": run_id,
        "tag": row["tag"],
        "env": row["env"],
        "algo": row["algo"],
        "seed": row["seed"],
        "status": status_of(row),
        "iterations_done": len(its),
        "iterations": row["iterations"],
        "mean_rewards": means,
        "best_mean_reward": max(valid) if valid else None,
        "sim_version": recorded_version(row),
    }


def learn(
    home: Path,
    run_ids: list[str],
    workers: int = 1,
    scheduler: str | None = None,
    env_options: dict[str, Any] | None = None,
    tick: Callable[[], None] | None = None,
    env=None,
    owner: str | None = None,
) -> list[dict[str, Any]]:
    """Execute runs: here, in `workers` local processes, or on the Dask scheduler at `scheduler` (an
    address, or a client already connected). `tick` is called while waiting (to refresh a progress display
    from the ledger); `env` is an environment already built (the connected robot) that runs them here, one
    after another. `owner` (the one the runs were created with, else a new one) holds every run until it
    has been executed, queued ones included; each is executed under that same owner."""
    check_count("--workers", workers)
    owner = owner or new_owner()
    with holding(home, run_ids, owner):
        _execute(home, run_ids, workers, scheduler, env_options, tick, env, owner)
    with Ledger(home) as ledger:
        return [summary(ledger, rid) for rid in run_ids]


def _execute(home, run_ids, workers, scheduler, env_options, tick, env, owner: str) -> None:
    if scheduler:
        _learn_dask(home, run_ids, scheduler, tick, owner)
    elif workers == 1 or len(run_ids) == 1 or env is not None:
        for rid in run_ids:
            execute_run(
                home, rid, env_options, on_iteration=(lambda rec: tick()) if tick else None, env=env, owner=owner
            )
    else:
        with Ledger(home) as ledger:
            envs = {ledger.run(rid)["env"] for rid in run_ids}
        if any(e.startswith("sim:") for e in envs):
            from learning.sim.crawler import compile_kernels

            compile_kernels()  # once here, not once per worker on a first run
        threads = max(1, (os.cpu_count() or 1) // workers)  # workers times threads stays within the cores
        calls = [(str(home), rid, env_options, None, threads, None, owner) for rid in run_ids]
        run_in_pool(execute_run, calls, workers, threads, tick)


# on a Dask cluster: the client owns the ledger ------------------------------------------------------
@dataclass(frozen=True)
class IterationJob:
    """Everything a worker needs to run one iteration of a run, and nothing of the client's disk."""

    run_id: str
    env: str
    spec: dict[str, Any]  # the design's spec
    options: dict[str, Any]
    run_spec: RunSpec


_worker_envs: dict[tuple, Any] = {}  # in a worker process: one environment per (design, env, options)


def run_iteration(job: IterationJob, last: IterationRecord | None) -> MemoryLog:
    """One iteration of a run after `last`, in memory: what a worker sends back to the client."""
    key = (json_key(job.spec), job.env, json_key(job.options))
    if key not in _worker_envs:
        _worker_envs[key] = make(job.env, morphology_of(CrawlerDesign.from_spec(job.spec)), **job.options)
    env = _worker_envs[key]
    log = MemoryLog(last)
    Runner(job.run_spec, env, log).run(limit=1)  # the policy from the run's own config
    return log


def json_key(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, default=str)


def _last_iteration(ledger: Ledger, run_id: str) -> IterationRecord | None:
    return LedgerLog(ledger, run_id).last_iteration()


def _learn_dask(home: Path, run_ids: list[str], scheduler, tick, owner: str | None = None) -> None:
    client = cluster.connect(scheduler) if isinstance(scheduler, str) else scheduler
    with client, Ledger(home) as ledger:
        rows = {rid: ledger.run(rid) for rid in run_ids}
        if any(r["env"] == "hardware" for r in rows.values()):
            raise UserError("--scheduler: a robot run executes where the robot is attached; run it without --scheduler")
        for rid, r in rows.items():
            if r["status"] == "finished":
                raise UserError(f"run {rid} is already finished")
            check_same_model(r, "resuming it")
        with owning(ledger, run_ids, owner) as own:
            starts = {}
            for rid, r in rows.items():
                spec = RunSpec(r["algo"], dict(r["config"]), r["iterations"], r["rollouts"], r["seed"])
                job = IterationJob(rid, r["env"], ledger.design(r["tag"]).spec, dict(r.get("options", {})), spec)
                last = _last_iteration(ledger, rid)
                if last is not None and last.k + 1 >= r["iterations"]:
                    own.finished(rid)
                else:
                    starts[rid] = (job, last)

            def commit(rid: str, log: MemoryLog):
                writer = LedgerLog(ledger, rid, own.owner)
                k = log.iterations[-1].k
                have = {(r.n, r.attempt) for r in writer.logged_rollouts(k)}
                for rec in log.rollouts:
                    if (rec.n, rec.attempt) not in have:
                        writer.rollout(rec)
                writer.iteration(log.iterations[-1])
                if k + 1 >= rows[rid]["iterations"]:
                    own.finished(rid)
                    return cluster.DONE
                return _last_iteration(ledger, rid)  # the state as stored: exactly what a resume would load

            cluster.drive(client, starts, run_iteration, commit, tick)


# evaluation ---------------------------------------------------------------------------------------
def evaluation_seed(run: dict[str, Any], env_name: str) -> int:
    """The seed of an evaluation, from content only (never the run id, which is unique per run): two runs
    of the same design, environment, algorithm, config, budget and session seed evaluate identically."""
    content = [
        run["tag"],
        run["env"],
        run["algo"],
        run["config"],
        run["seed"],
        run["iterations"],
        run["rollouts"],
        env_name,
    ]
    return int(hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:15], 16)
