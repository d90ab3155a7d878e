"""A folder written whole: nothing half-written is ever seen where the folder belongs."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path


def replace_folder(target: Path, files: dict[str, bytes]) -> None:
    """Write `files` (relative path -> bytes) as the folder `target`: into a temporary folder beside it,
    which then takes its place (an earlier folder is moved aside first, then removed). A failure leaves
    the earlier folder as it was and no temporary folder behind."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}-", dir=target.parent))
    try:
        for name, data in files.items():
            path = tmp / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
        if target.exists():
            aside = Path(tempfile.mkdtemp(prefix=f".{target.name}-old-", dir=target.parent))
            os.replace(target, aside / "x")
            os.replace(tmp, target)
            shutil.rmtree(aside, ignore_errors=True)
        else:
            os.replace(tmp, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
