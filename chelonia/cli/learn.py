"""`chelonia learn` and `chelonia runs`: learning runs on a tagged design, new or resumed, and their progress."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import typer

from chelonia.cli.common import (
    home_to_write,
    CAMERA_OPT,
    JSON,
    PORT_OPT,
    RESET_OPT,
    ROBOT_FILE_OPT,
    compact_table,
    connected_robot,
    id_column,
    ledger,
    read_ledger,
)
from chelonia.cli.output import console, err_console, print_json
from chelonia.errors import UserError
from chelonia.store.ledger import Ledger


def learn_cmd(
    tag: Optional[str] = typer.Argument(None, help="design tag (or a unique prefix)"),
    env: str = typer.Option("sim:poppy", "--env", help="sim:poppy | sim:desert | hardware"),
    algo: str = typer.Option("groups", "--algo", help="groups | power | cma | random"),
    iterations: int = typer.Option(10, "--iterations", help="learning iterations per session"),
    rollouts: int = typer.Option(20, "--rollouts", help="rollouts per iteration (plus one of the mean policy)"),
    sessions: int = typer.Option(1, "--sessions", help="independent sessions, seeds seed .. seed+N-1"),
    seed: int = typer.Option(0, "--seed", help="seeds the learner and the simulator; sessions take seed .. seed+N-1"),
    workers: int = typer.Option(1, "--workers", help="local worker processes"),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler address (tcp://host:port)"),
    resume: Optional[str] = typer.Option(None, "--resume", help="continue an interrupted run"),
    mode: Optional[str] = typer.Option(None, "--mode", help="GrouPS mode: consistent | release"),
    robot: Optional[Path] = ROBOT_FILE_OPT,
    port: Optional[str] = PORT_OPT,
    camera: Optional[str] = CAMERA_OPT,
    reset: Optional[str] = RESET_OPT,
    algo_set: list[str] = typer.Option(
        [],
        "--algo-set",
        help="learner option key=value, repeatable (e.g. latent=3, init_std=0.2, basis=harmonics, J=8); see README",
    ),
    algo_config: Optional[Path] = typer.Option(
        None,
        "--algo-config",
        help="a TOML file of learner options (top-level keys; a \\[groups], \\[power], ... table for one algorithm)",
    ),
    dry_run: bool = typer.Option(
        False, "--dry-run", help="hardware: print the first trajectories and limits, move nothing"
    ),
    json_out: bool = JSON,
) -> None:
    """Learn a gait for a tagged design; every rollout is committed to the ledger as it happens."""
    from chelonia.cli.progress import run_progress
    from chelonia.jobs.cluster import connect as connect_cluster
    from chelonia.jobs.designs import load_design
    from chelonia.jobs.loop import check_count, create_runs, learn, resumable, validate_runs
    from chelonia.jobs.robot import cli_values
    from chelonia.store.owner import new_owner

    options = {} if resume else _algo_options(algo, rollouts, algo_set, algo_config, mode)
    if env == "hardware" and dry_run and not resume:
        return _dry_run(tag, algo, rollouts, seed, options, json_out)
    check_count("--workers", workers)
    given = cli_values(port=port, camera=camera, reset=reset)
    home = home_to_write()
    robot_env = None
    owner = new_owner()  # holds the new runs from their creation until they are learned, queued ones included
    with Ledger(home) as led:
        if resume:
            row = resumable(led, resume, bool(algo_set or algo_config or mode))
            run_ids = [row["id"]]
            if row["env"] == "hardware":
                robot_env, values = connected_robot(home, load_design(led, row["tag"]), robot, given, row["options"])
                led.set_options(row["id"], values)
        else:
            if not tag:
                raise UserError("learn: name a design TAG (see `chelonia design list`) or --resume RUN")
            validate_runs(led, tag, env, algo, seed, sessions, iterations, rollouts, options)
            if scheduler:  # the cluster answers before a run is recorded
                scheduler = connect_cluster(scheduler)
            values = None
            if env == "hardware":
                if workers > 1 or scheduler:
                    raise UserError(
                        "--env hardware: one robot runs one trial at a time, here; drop --workers and --scheduler"
                    )
                robot_env, values = connected_robot(home, load_design(led, tag), robot, given)
            try:
                run_ids = create_runs(
                    led, tag, env, algo, seed, sessions, iterations, rollouts, options, env_options=values, owner=owner
                )
            except BaseException:
                if robot_env is not None:
                    robot_env.close()
                raise
    if not json_out:
        for rid in run_ids:
            err_console.print(f"run {rid}", highlight=False, soft_wrap=True)
    display = run_progress(home, run_ids, json_out)
    try:
        if display is not None:
            with display:
                results = learn(home, run_ids, workers, scheduler, tick=display.tick, env=robot_env, owner=owner)
        else:
            results = learn(home, run_ids, workers, scheduler, env=robot_env, owner=owner)
    except KeyboardInterrupt as e:
        err_console.print(
            f"{str(e) or 'interrupted'}; resume with: chelonia learn --resume {run_ids[0]}"
            + (f" (and {len(run_ids) - 1} more, see `chelonia runs`)" if len(run_ids) > 1 else ""),
            highlight=False,
        )
        raise typer.Exit(getattr(e, "exit_code", 130))
    finally:
        if robot_env is not None:
            robot_env.close()
    if json_out:
        print_json(
            {
                "runs": [
                    {"id": r["id"], "seed": r["seed"], "status": r["status"], "mean_rewards": r["mean_rewards"]}
                    for r in results
                ]
            }
        )
        return
    t = compact_table(id_column("run", [r["id"] for r in results]), "seed", "status", "last mean cm", "best mean cm")
    for r in results:
        last = r["mean_rewards"][-1] if r["mean_rewards"] else None
        t.add_row(
            r["id"],
            str(r["seed"]),
            r["status"],
            f"{last:.2f}" if last is not None else "-",
            f"{r['best_mean_reward']:.2f}" if r["best_mean_reward"] is not None else "-",
        )
    console.print(t)


def _algo_options(
    algo: str, rollouts: int, sets: list[str], path: Optional[Path], mode: Optional[str]
) -> dict[str, Any]:
    """The learner options of --algo-config FILE, then --algo-set key=value over them; each checked,
    a bad one named in a UserError."""
    from chelonia.jobs.loop import check_count
    from learning.algos import ALGORITHMS, full_config, load_config_file, parse_sets
    from learning.groups import MODES

    if algo not in ALGORITHMS:
        raise UserError(f"--algo {algo}: must be one of {', '.join(ALGORITHMS)}")
    check_count("--rollouts", rollouts)
    if mode is not None and mode not in MODES:
        raise UserError(f"--mode {mode}: must be one of {', '.join(MODES)}")
    try:
        from_file = load_config_file(path, algo) if path else {}
        full_config(algo, {"rollouts": rollouts, **from_file})
    except ValueError as e:
        raise UserError(f"--algo-config {path}: {e}" if path else f"--algo {algo}: {e}") from None
    try:
        from_sets = parse_sets(sets)
    except ValueError as e:
        raise UserError(f"--algo-set {e}") from None
    if mode is not None:
        if algo != "groups":
            raise UserError(f"--mode {mode}: a GrouPS option (--algo groups)")
        from_sets.setdefault("mode", mode)
    values = {**from_file, **from_sets}
    if "rollouts" in values:
        raise UserError("--algo-set rollouts: the population size is --rollouts")
    try:
        full_config(algo, {"rollouts": rollouts, **values})
    except ValueError as e:
        raise UserError(f"--algo-set: {e}") from None
    return values


def _dry_run(tag: Optional[str], algo: str, rollouts: int, seed: int, options: dict[str, Any], json_out: bool) -> None:
    """The first iteration's trajectories in raw servo units and the limits; nothing moves."""
    import numpy as np

    from chelonia.jobs.designs import load_design
    from chelonia.model.morphology import morphology_of
    from hardware.profiles import profile
    from hardware.servo import JointMap
    from learning.algos import make_algorithm
    from learning.runner import policy_of
    from learning.protocol import JOINTS

    if not tag:
        raise UserError("learn --dry-run: name a design TAG")
    with ledger() as led:
        d = load_design(led, tag)
    m = morphology_of(d)
    policy = policy_of(m, options)
    rng = np.random.default_rng(seed)
    algo_obj = make_algorithm(algo, policy, rng, {"rollouts": rollouts, **options})
    q = policy.trajectories(algo_obj.ask(rng, rollouts))
    jm = JointMap(profile(d.servo.profile))
    loop = np.concatenate([q, q[:, :1]], axis=1)
    raw = jm.to_raw(loop)
    limits = jm.raw_limits(np.asarray(m.limits_rad))
    if json_out:
        print_json(
            {
                "design": d.tag,
                "profile": d.servo.profile,
                "joints": list(JOINTS),
                "limits_raw": limits.tolist(),
                "trajectories_raw": raw.tolist(),
            }
        )
        return
    for line in dry_run_lines(d.tag, d.servo.profile, list(JOINTS), limits.tolist(), raw.tolist()):
        console.print(line, highlight=False, soft_wrap=True)


def dry_run_lines(
    tag: str, servo: str, joints: list[str], limits: list, trajectories: list, shown: int = 3
) -> list[str]:
    """The dry run as text: each joint's limits, then the first `shown` trajectories, a line per joint with
    its targets step by step (raw servo units)."""
    width = max(map(len, joints))
    steps = len(trajectories[0]) if trajectories else 0
    lines = [
        f"dry run of design {tag} ({servo} servos), in raw servo units; nothing was moved",
        "joint limits (raw, low to high):",
        *(f"  {j:<{width}}  {lo} to {hi}" for j, (lo, hi) in zip(joints, limits)),
    ]
    for i, traj in enumerate(trajectories[:shown]):
        lines.append(f"trajectory {i + 1} of {len(trajectories)}, targets at each of its {steps} steps:")
        lines += [f"  {j:<{width}}  " + " ".join(str(step[k]) for step in traj) for k, j in enumerate(joints)]
    return lines


def runs_cmd(
    tag: Optional[str] = typer.Argument(None, help="only the runs of this design (tag or unique prefix)"),
    json_out: bool = JSON,
) -> None:
    """Runs in the ledger with status (running, finished, interrupted) and progress."""
    from chelonia.jobs.loop import summary
    from learning.algos import changed_options

    with read_ledger() as led:
        wanted = led.design(tag).tag if tag else None
        rows = [{**summary(led, r["id"]), "config": r["config"]} for r in led.runs(wanted)]
    if json_out:
        print_json(rows)
        return
    # the id already names the design (its tag's first characters), the algorithm, environment and seed
    # (`chelonia runs --json` has each field)
    t = compact_table(id_column("run", [r["id"] for r in rows]), "status", "done", "best mean cm", "options")
    for r in rows:
        t.add_row(
            r["id"],
            r["status"],
            f"{r['iterations_done']}/{r['iterations']}",
            f"{r['best_mean_reward']:.2f}" if r["best_mean_reward"] is not None else "-",
            " ".join(f"{k}={v}" for k, v in changed_options(r["algo"], r["config"]).items()) or "defaults",
        )
    console.print(t)
