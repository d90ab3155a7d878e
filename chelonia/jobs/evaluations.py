"""Evaluations: a run's policies executed in an environment and recorded trial by trial — the one recorder behind
`chelonia eval` (every iteration's mean policy, the lab -> desert transfer) and `chelonia play` (one policy, N times).

Every evaluation stores the simulator model it ran (a simulated run learned under another model is refused rather
than mixed with this one), takes the robot's settings from the robot file like `learn` does, commits each robot
trial durably the moment it ends and logs the robot's trials in a folder of its own."""

from __future__ import annotations

import hashlib
import time
from pathlib import Path
from typing import Any

import numpy as np

from chelonia.errors import UserError
from chelonia.jobs.designs import load_design
from chelonia.jobs.loop import (
    check_count,
    check_env,
    check_same_model,
    environment,
    evaluation_seed,
    model_version,
    plain_info,
)
from chelonia.store.ledger import Ledger
from learning import protocol
from learning.runner import policy_for, rollout_each


def record(
    ledger: Ledger,
    run: dict[str, Any],
    env_name: str,
    q: np.ndarray,
    ks: list[int],
    repeats: int,
    seed: int,
    kind: str = "",
    env_options: dict[str, Any] | None = None,
    env=None,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Execute trajectories q (n, T, 4) rad — trajectory i is iteration ks[i] of `run` — `repeats` times in
    `env_name`, each trial added to the ledger as it ends (with `extra` in its info). `env`, if given, is the
    environment already built (the connected robot), which stays open. Returns the evaluation's id and, per
    iteration, the rewards (None for an invalid trial) and the reasons of the invalid ones."""
    check_env(env_name)
    check_count("--repeats", repeats)
    check_same_model(run, "evaluating it")
    built = env is None
    if built:
        env = environment(env_name, load_design(ledger, run["tag"]), env_options or {})
    stamp = hashlib.sha256(f"{run['id']}{env_name}{kind}{time.time_ns()}".encode()).hexdigest()[:6]
    eval_id = f"{run['id']}@{env_name.split(':')[-1]}{'-' + kind if kind else ''}-{stamp}"
    ledger.add_evaluation(
        eval_id, run["id"], env_name, repeats, options=env_options, sim_version=model_version(env_name, env_options)
    )
    if env_name == "hardware":
        ledger.set_durable(True)  # a committed robot trial survives a power cut
        protocol.set_log_dir(env, Path(ledger.home) / "hardware" / eval_id)
    rng = np.random.default_rng(seed)
    per_k: dict[int, list[float | None]] = {k: [] for k in ks}
    reasons: dict[int, list[str]] = {k: [] for k in ks}  # why each invalid trial is not a measurement
    overload: dict[int, list[float]] = {k: [] for k in ks}  # time above the servos' continuous-duty torque
    status = "interrupted"
    try:
        for r in range(repeats):

            def trial(h: int, reward: float | None, valid: bool, info: dict, r: int = r) -> None:
                k = ks[h]
                reason = None if valid else str(info.get("reason", "invalid trial"))
                ledger.add_eval_result(eval_id, k, r, reward, valid, reason, plain_info({**info, **(extra or {})}))
                per_k[k].append(reward)
                if "overload_share" in info:
                    overload[k].append(float(info["overload_share"]))
                if reason is not None:
                    reasons[k].append(reason)

            rollout_each(env, q, np.random.default_rng(rng.integers(2**63)), trial)
        status = "finished"
    finally:
        ledger.finish_evaluation(eval_id, status)
        if built:
            protocol.close(env)
    return {"eval": eval_id, "rewards": per_k, "invalid_reasons": reasons, "overload": overload}


def mean_or_none(values: list[float]) -> float | None:
    return sum(values) / len(values) if values else None


def evaluate(
    ledger: Ledger, run_id: str, env_name: str, repeats: int = 1, env_options: dict[str, Any] | None = None, env=None
) -> dict[str, Any]:
    """Execute each iteration's mean policy of a run in another environment and record it (`chelonia eval`)."""
    row = ledger.run(run_id)
    check_env(env_name)
    its = ledger.iterations(run_id)
    if not its:
        raise UserError(f"run {run_id} has no finished iteration to evaluate")
    check_same_model(row, "evaluating it")
    built = env is None
    if built:
        env = environment(env_name, load_design(ledger, row["tag"]), env_options or {})
    try:
        q = policy_for(env, row["config"]).trajectories(np.array([it["mean_theta"] for it in its]))
        res = record(
            ledger,
            row,
            env_name,
            q,
            [it["k"] for it in its],
            repeats,
            evaluation_seed(row, env_name),
            env_options=env_options,
            env=env,
        )
    finally:
        if built:
            protocol.close(env)
    return {
        "eval": res["eval"],
        "run": run_id,
        "env": env_name,
        "repeats": repeats,
        "iterations": [
            {
                "k": it["k"],
                "lab_reward": it["mean_reward"],
                "rewards": res["rewards"][it["k"]],
                "invalid_reasons": res["invalid_reasons"][it["k"]],
                "overload_share": mean_or_none(res["overload"][it["k"]]),
            }
            for it in its
        ],
    }
