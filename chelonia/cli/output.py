"""Terminal output: rich tables for people, JSON for machines, progress bars only on a TTY.

Both consoles print text as it is: rich markup is off, so a label such as `[/]` or a hint such as
`pip install 'chelonia[hardware]'` reaches the terminal unchanged. Styles are given as arguments.
"""

from __future__ import annotations

import json
import sys
from contextlib import contextmanager
from typing import Any, Iterator

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
)

console = Console(emoji=False, markup=False)
err_console = Console(stderr=True, emoji=False, markup=False, soft_wrap=True)  # a line is never broken


def print_json(obj: Any) -> None:
    sys.stdout.write(json.dumps(obj, indent=2, sort_keys=True, default=str) + "\n")


def error_line(message: object) -> None:
    """A user error as one line on stderr, exactly as written."""
    text = " ".join(str(message).split("\n"))
    err_console.print(f"error: {text}", highlight=False, soft_wrap=True)


def interactive(json_mode: bool) -> bool:
    return not json_mode and sys.stderr.isatty()


@contextmanager
def progress(json_mode: bool) -> Iterator[Progress | None]:
    """A rich progress display on stderr, or None when output is for machines or not a terminal."""
    if not interactive(json_mode):
        yield None
        return
    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[status]}"),
        TimeElapsedColumn(),
        console=err_console,
        transient=False,
    ) as bar:
        yield bar
