"""What the commands share: the global options' state, the --json and hardware options, the ledger of
the home, tables that show ids whole."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import typer
from rich import box
from rich.table import Column, Table

from chelonia.store.home import readable_home, writable_home
from chelonia.store.ledger import Ledger

STATE: dict[str, Any] = {"home": None, "init": False}
JSON = typer.Option(False, "--json", help="machine-readable output")


def id_column(header: str, ids: list[str]) -> Column:
    """A table column that shows ids whole (they are what other commands take), whatever the width."""
    return Column(header, no_wrap=True, overflow="fold", min_width=max([len(header), *map(len, ids)]))


class WholeWordTable(Table):
    """A table that wraps text between words: each column but the last (free text, which may fold) is at
    least as wide as its longest word, where the terminal is wide enough for that."""

    def __rich_console__(self, console, options):
        before = [c.min_width for c in self.columns]
        for c in self.columns[:-1]:
            words = [w for cell in (c.header, *c.cells) if isinstance(cell, str) for w in cell.split()]
            c.min_width = max([c.min_width or 0, *map(len, words)])
        if self.__rich_measure__(console, options).minimum > options.max_width:
            for c, w in zip(self.columns, before):
                c.min_width = w
        yield from super().__rich_console__(console, options)


def compact_table(*columns: Column | str) -> Table:
    """A table for narrow terminals and pipes: light borders; text that does not fit wraps between
    words, never cut."""
    t = WholeWordTable(box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True)
    for c in columns:
        if isinstance(c, str):
            t.add_column(c, overflow="fold")
        else:
            t.columns.append(c)
    return t


def home_to_write() -> Path:
    """The home folder of a command that writes: created if its parent exists (or with --init); UserError
    naming the option if not, or if it cannot be written."""
    return writable_home(STATE["home"], init=STATE["init"])


def ledger() -> Ledger:
    """The ledger for a command that writes: an older schema is migrated (said on stderr, a copy kept)."""
    return Ledger(home_to_write())


def read_ledger() -> Ledger:
    """The ledger for a command that only reads: always opened read-only, so it never writes to the home
    and never migrates an older ledger (chelonia.store.ledger); a home that does not exist reads as empty."""
    return Ledger(readable_home(STATE["home"], init=STATE["init"]), read_only=True)


ROBOT_FILE_OPT = typer.Option(
    None, "--robot", help="hardware: the robot file (default HOME/robot.toml, written by `chelonia hardware check`)"
)
PORT_OPT = typer.Option(None, "--port", help="hardware: servo bus device, e.g. /dev/ttyUSB0")
CAMERA_OPT = typer.Option(None, "--camera", help="hardware: camera index, video/image file or stream URL")
RESET_OPT = typer.Option(
    None,
    "--reset",
    help="hardware: manual | manual:SECONDS | ur:ADDRESS (default: the robot file's, else manual; a resumed run keeps its own)",
)


def connected_robot(home: Path, design, robot: Optional[Path], given: dict, stored: Optional[dict] = None):
    """The connected robot and the settings it uses, before anything is recorded."""
    from chelonia.jobs.robot import connect_robot, robot_values

    values = robot_values(home, robot, given, stored=stored, design=design)
    return connect_robot(design, values), values
