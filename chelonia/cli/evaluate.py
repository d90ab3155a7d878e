"""`chelonia eval`, `chelonia play` and `chelonia policy export`: learned policies executed, recorded and
written as files."""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional

import typer
from rich.table import Table

from chelonia.cli.common import (
    home_to_write,
    CAMERA_OPT,
    JSON,
    PORT_OPT,
    RESET_OPT,
    ROBOT_FILE_OPT,
    connected_robot,
    read_ledger,
)
from chelonia.cli.output import console, err_console, print_json
from chelonia.errors import UserError
from chelonia.store.ledger import Ledger


def eval_cmd(
    run: str = typer.Argument(..., help="run id (or a unique prefix)"),
    env: str = typer.Option(..., "--env", help="environment to execute the mean policies in"),
    repeats: int = typer.Option(1, "--repeats", help="trials of each policy (their rewards are averaged)"),
    robot: Optional[Path] = ROBOT_FILE_OPT,
    port: Optional[str] = PORT_OPT,
    camera: Optional[str] = CAMERA_OPT,
    reset: Optional[str] = RESET_OPT,
    json_out: bool = JSON,
) -> None:
    """Execute each iteration's mean policy of RUN in ENV (the lab -> desert transfer) and store it."""
    from chelonia.jobs.evaluations import evaluate
    from chelonia.jobs.loop import check_count, check_env

    check_env(env)
    check_count("--repeats", repeats)
    home = home_to_write()
    with Ledger(home) as led:
        row = led.run(run)
        if not led.iterations(row["id"]):
            raise UserError(f"run {row['id']} has no finished iteration to evaluate")
        robot = Robot(robot, port, camera, reset)
        res = recorded(
            home,
            led,
            row["tag"],
            env,
            robot,
            lambda values, robot_env: evaluate(led, row["id"], env, repeats, env_options=values, env=robot_env),
        )
    if json_out:
        print_json(res)
        return
    console.print(f"evaluation {res['eval']}", highlight=False, soft_wrap=True)
    loaded = any(row.get("overload_share") is not None for row in res["iterations"])
    t = Table("iteration", "learned (cm)", f"{env} (cm)", *(["time above 1/5 stall"] if loaded else []))
    for row in res["iterations"]:
        vals = [v for v in row["rewards"] if v is not None]
        lab = row["lab_reward"]
        share = row.get("overload_share")
        t.add_row(
            str(row["k"]),
            f"{lab:.2f}" if lab is not None else "-",
            f"{sum(vals) / len(vals):.2f}" if vals else "invalid",
            *([f"{100 * share:.0f} %" if share is not None else "-"] if loaded else []),
        )
    console.print(t)
    for row in res["iterations"]:
        if row["invalid_reasons"]:
            why = "; ".join(dict.fromkeys(row["invalid_reasons"]))
            console.print(
                textwrap.shorten(
                    f"iteration {row['k']}: {len(row['invalid_reasons'])} invalid: {why}",
                    console.width,
                    placeholder=" …",
                ),
                highlight=False,
                soft_wrap=True,
            )


def policy_export(
    run: str = typer.Argument(..., help="run id (or a unique prefix)"),
    iteration: Optional[int] = typer.Option(None, "--iteration", help="iteration K (default: the last)"),
    best: bool = typer.Option(False, "--best", help="the iteration whose mean policy scored best"),
    out: Optional[Path] = typer.Option(
        None, "--out", help="FILE[.json]: writes FILE.json and FILE.csv (default HOME/policies/RUN-kK)"
    ),
    json_out: bool = JSON,
) -> None:
    """A learned gait as JSON and CSV: joint targets per step in rad and in the servo's raw units."""
    from chelonia.jobs.policies import export_paths, policy_document, write_policy

    with read_ledger() as led:
        doc = policy_document(led, led.run(run)["id"], iteration, best)
        paths = export_paths(led.home, doc, out)
    write_policy(doc, paths)
    if json_out:
        print_json(
            {
                "run": doc["run"],
                "iteration": doc["iteration"],
                "mean_reward": doc["mean_reward"],
                "json": str(paths[0]),
                "csv": str(paths[1]),
            }
        )
        return
    reward = f"{doc['mean_reward']:.2f} cm" if doc["mean_reward"] is not None else "invalid"
    console.print(
        f"{doc['run']} iteration {doc['iteration']} (mean policy {reward} in {doc['env']}): {paths[0]} {paths[1]}",
        highlight=False,
    )


def play_cmd(
    source: str = typer.Argument(..., help="a run id, or a policy file from `chelonia policy export`"),
    env: str = typer.Option(..., "--env", help="sim:poppy | sim:desert | hardware"),
    repeats: int = typer.Option(1, "--repeats", help="trials of the policy, each recorded"),
    iteration: Optional[int] = typer.Option(None, "--iteration", help="of a run: iteration K (default: the last)"),
    best: bool = typer.Option(False, "--best", help="of a run: the iteration whose mean policy scored best"),
    robot: Optional[Path] = ROBOT_FILE_OPT,
    port: Optional[str] = PORT_OPT,
    camera: Optional[str] = CAMERA_OPT,
    reset: Optional[str] = RESET_OPT,
    json_out: bool = JSON,
) -> None:
    """Execute one policy N times in ENV; the trials are recorded in the ledger as an evaluation."""
    from chelonia.jobs.loop import check_env
    from chelonia.jobs.policies import play, policy_source

    check_env(env)
    home = home_to_write()
    with Ledger(home) as led:
        tag = policy_source(led, source, iteration, best)["design"] if env == "hardware" else None
        res = recorded(
            home,
            led,
            tag,
            env,
            Robot(robot, port, camera, reset),
            lambda values, robot_env: play(
                led, source, env, repeats, iteration, best, env_options=values, env=robot_env
            ),
        )
    if json_out:
        print_json(res)
        return
    t = Table("repeat", f"{env} (cm)", title=f"{res['eval']}: {res['run']} iteration {res['iteration']}")
    for r, v in enumerate(res["rewards"]):
        t.add_row(str(r), f"{v:.4f}" if v is not None else "invalid")
    console.print(t)
    if res["recorded_reward"] is not None:
        console.print(f"recorded in {res['recorded_env']}: {res['recorded_reward']:.4f} cm", highlight=False)


@dataclass(frozen=True)
class Robot:
    """The robot options of a command that executes policies: the robot file and what overrides it."""

    file: Optional[Path]
    port: Optional[str]
    camera: Optional[str]
    reset: Optional[str]


def recorded(
    home: Path, led: Ledger, tag: Optional[str], env: str, robot: Robot, execute: Callable[[Optional[dict], Any], dict]
) -> dict:
    """`execute(env_options, robot_env)`, with design `tag`'s robot connected for --env hardware (its settings from
    the robot file, as `learn` takes them) and closed after; an interrupt keeps the trials recorded so far."""
    from chelonia.jobs.designs import load_design
    from chelonia.jobs.robot import cli_values

    robot_env, values = None, None
    if env == "hardware":
        given = cli_values(port=robot.port, camera=robot.camera, reset=robot.reset)
        robot_env, values = connected_robot(home, load_design(led, tag), robot.file, given)
    try:
        return execute(values, robot_env)
    except KeyboardInterrupt as e:
        err_console.print(
            f"{str(e) or 'interrupted'}; the results so far are kept (evaluation interrupted)", highlight=False
        )
        raise typer.Exit(getattr(e, "exit_code", 130)) from None
    finally:
        if robot_env is not None:
            robot_env.close()
