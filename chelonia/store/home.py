"""Where chelonia keeps its ledger and artifacts: --home, else $CHELONIA_HOME, else ./outputs."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from chelonia.errors import UserError


def resolve_home(option: str | Path | None = None) -> Path:
    home = Path(option or os.environ.get("CHELONIA_HOME") or "outputs").expanduser()
    return home.resolve()


def writable_home(option: str | Path | None = None) -> Path:
    """The home folder, created if needed; UserError if it cannot be written."""
    home = resolve_home(option)
    try:
        home.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=home, prefix=".probe-"):
            pass
    except OSError as e:
        raise UserError(f"--home {home}: cannot write there ({e.strerror or e})") from None
    return home


def readable_home(option: str | Path | None = None) -> tuple[Path, bool]:
    """The home folder for a command that only reads, and whether it can be written (a read-only
    home still lists and shows what it holds)."""
    try:
        return writable_home(option), True
    except UserError:
        return resolve_home(option), False
