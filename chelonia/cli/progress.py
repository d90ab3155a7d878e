"""Progress of learning runs, followed through the ledger (so local, worker and Dask runs look alike):
a rich display on a terminal with sessions done, rollouts and the time left; nothing under --json or
when stderr is not a terminal."""

from __future__ import annotations

from pathlib import Path

from rich.console import Console
from rich.table import Column
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from chelonia.cli.output import err_console, interactive
from chelonia.store.ledger import Ledger

PER_RUN_ROWS = 4  # up to this many runs get a bar each under the total


def _time_column() -> Column:
    """A time column that is never cut: h:mm:ss whole at any terminal width (the bar gives way)."""
    return Column(no_wrap=True, min_width=len("0:00:00"))


class RunProgress:
    """A live display of runs: `tick()` reads the ledger and updates it; `phase()` adds a counted step."""

    def __init__(self, home: Path, run_ids: list[str], title: str = "learning", console: Console = err_console):
        self.run_ids = run_ids
        self.ledger = Ledger(home)
        runs = {rid: self.ledger.run(rid) for rid in run_ids}
        self.budget = {rid: r["iterations"] * (r["rollouts"] + 1) for rid, r in runs.items()}
        self.bar = Progress(
            TextColumn("{task.description}", table_column=Column(no_wrap=True)),
            BarColumn(bar_width=None, table_column=Column(ratio=1, min_width=4)),
            MofNCompleteColumn(table_column=Column(no_wrap=True)),
            TextColumn("{task.fields[status]}", table_column=Column(no_wrap=True)),
            TimeElapsedColumn(table_column=_time_column()),
            TextColumn("ETA"),
            TimeRemainingColumn(table_column=_time_column()),
            console=console,
            transient=False,
        )
        self.total = self.bar.add_task(
            f"{title}: rollouts", total=sum(self.budget.values()), status=f"sessions 0/{len(run_ids)}"
        )
        self.rows: dict[str, TaskID] = {}
        if len(run_ids) <= PER_RUN_ROWS:
            self.rows = {rid: self.bar.add_task(f"  {rid}", total=self.budget[rid], status="") for rid in run_ids}
        self.step: TaskID | None = None

    def __enter__(self) -> "RunProgress":
        self.bar.start()
        self.tick()
        return self

    def __exit__(self, *exc) -> None:
        self.tick()
        self.bar.stop()
        self.ledger.close()

    def tick(self) -> None:
        done = self.ledger.rollouts_done(self.run_ids)
        state = self.ledger.progress(self.run_ids)
        finished = sum(1 for _, _, status in state.values() if status == "finished")
        self.bar.update(self.total, completed=sum(done.values()), status=f"sessions {finished}/{len(self.run_ids)}")
        for rid, task in self.rows.items():
            iterations, last, status = state[rid]
            shown = f"mean {last:+.2f} cm" if last is not None else status
            self.bar.update(task, completed=done[rid], status=shown)

    def phase(self, description: str, total: int) -> None:
        """A further counted step after learning (e.g. the evaluations of the demo)."""
        self.step = self.bar.add_task(description, total=total, status="")

    def advance(self) -> None:
        if self.step is not None:
            self.bar.advance(self.step)


def run_progress(home: Path, run_ids: list[str], json_out: bool, title: str = "learning") -> RunProgress | None:
    """The display on a terminal; None for machines (--json) and pipes. On a terminal the simulator's
    kernels are made ready first, and their first compile (minutes on a fresh install) is announced
    rather than shown as a bar that does not move."""
    if not interactive(json_out):
        return None
    with Ledger(home) as ledger:
        simulated = any(str(ledger.run(rid)["env"]).startswith("sim:") for rid in run_ids)
    if simulated:
        from learning.sim.crawler import compile_kernels

        compile_kernels(notice=lambda text: err_console.print(text, highlight=False, soft_wrap=True))
    return RunProgress(home, run_ids, title)
