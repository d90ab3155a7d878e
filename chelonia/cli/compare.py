"""`chelonia compare`: the comparison report of designs and runs."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Optional

import typer

from chelonia.cli.common import home_to_write, JSON
from chelonia.cli.output import console, print_json
from chelonia.store.ledger import Ledger


def compare_cmd(
    targets: list[str] = typer.Argument(..., help="design tags and/or run ids"),
    out: Optional[Path] = typer.Option(None, "--out", help="report path (default: HOME/reports/...)"),
    json_out: bool = JSON,
) -> None:
    """An HTML report comparing designs and their learning, and a summary here.

    The report's images sit in the folder beside it."""
    from chelonia.present.comparison import resolve
    from chelonia.present.report import default_out, group_rows, markdown, write_report

    home = home_to_write()
    with Ledger(home, read_only=True) as led:  # the report is written; the ledger only read
        comparison = resolve(led, targets)
    paths = write_report(comparison, (out or default_out(home, targets)).resolve())
    if json_out:
        print_json(
            {
                "report": str(paths["index.html"]),
                "files": {k: str(v) for k, v in paths.items()},
                "groups": group_rows(comparison),
                "notes": comparison.notes,
            }
        )
        return
    sys.stdout.write(markdown(comparison))
    console.print(f"report: {paths['index.html']}", highlight=False)
