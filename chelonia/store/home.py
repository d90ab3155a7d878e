"""Where chelonia keeps its ledger and artifacts: --home, else $CHELONIA_HOME, else ./outputs.

A home is created by the first command that writes to it — if its parent folder exists (a typo such as
`--home /tmp/tpyo/x` is refused with one line, nothing created) or when asked to (`--init`). A command that
only reads never creates it: a home that does not exist reads as an empty one."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from chelonia.errors import UserError


def resolve_home(option: str | Path | None = None) -> Path:
    home = Path(option or os.environ.get("CHELONIA_HOME") or "outputs").expanduser()
    return home.resolve()


def home_field(option: str | Path | None = None) -> str:
    """Where the home was given: the option, the environment variable, or the default."""
    return "--home" if option else "CHELONIA_HOME" if os.environ.get("CHELONIA_HOME") else "home"


def checked_home(option: str | Path | None = None, init: bool = False) -> Path:
    """The home folder, if it exists or its parent folder does (or `init`); UserError naming the field,
    the value and why otherwise. Creates nothing."""
    home = resolve_home(option)
    blocker = next((p for p in home.parents if p.exists() and not p.is_dir()), None)
    if blocker is not None:
        raise UserError(f"{home_field(option)} {home}: cannot write there ({blocker} is a file, not a folder)")
    if not init and not home.exists() and not home.parent.is_dir():
        raise UserError(
            f"{home_field(option)} {home}: its parent folder {home.parent} does not exist; check the path, or "
            f"create the home with its parents by adding --init"
        )
    if home.exists() and not home.is_dir():
        raise UserError(f"{home_field(option)} {home}: is a file, not a folder")
    return home


def writable_home(option: str | Path | None = None, init: bool = True) -> Path:
    """The home folder, created if needed (with its parents only with `init`; else the parent must
    exist, see `checked_home`); UserError if it cannot be written."""
    home = checked_home(option, init)
    try:
        home.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=home, prefix=".probe-"):
            pass
    except OSError as e:
        raise UserError(f"--home {home}: cannot write there ({e.strerror or e})") from None
    return home


def readable_home(option: str | Path | None = None, init: bool = True) -> Path:
    """The home folder for a command that only reads: checked as `checked_home`, never created (a
    read-only home, or one that does not exist yet, still lists and shows what it holds)."""
    return checked_home(option, init)
