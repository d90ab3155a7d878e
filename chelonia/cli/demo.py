"""`chelonia demo`: the whole study in the simulator, end to end, with a report (chelonia.cli.demo_study)."""

from __future__ import annotations

import sys

import typer

from chelonia.cli.common import home_to_write, JSON
from chelonia.cli.output import console, err_console, print_json


def demo_cmd(workers: int = typer.Option(2, "--workers", help="local worker processes"), json_out: bool = JSON) -> None:
    """The whole study in the simulator: four fins, lab learning, desert transfer, the report."""
    from chelonia.cli.demo_study import run_demo
    from chelonia.cli.progress import run_progress

    home = home_to_write()
    say = (lambda m: None) if json_out else (lambda m: err_console.print(m, highlight=False, markup=False))
    res = run_demo(
        home, workers=workers, say=say, watch=lambda run_ids: run_progress(home, run_ids, json_out, title="demo")
    )
    if json_out:
        print_json(res)
        return
    sys.stdout.write(res["summary"])
    console.print(f"report: {res['report']}  ({res['timings']['total_s']:.0f} s)", highlight=False)
