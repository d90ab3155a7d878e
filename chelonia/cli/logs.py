"""Python logging for the command line: `-v` (INFO) or `-vv` (DEBUG) to stderr, `--log-file PATH` (DEBUG,
appended) — the loggers of chelonia and its libraries only (`chelonia`, `hardware`, `learning`, `fins`,
`laminate`), never the third-party ones. Without either option nothing is logged anywhere. What each
level carries: INFO a run's start, each iteration's mean-policy reward and its end, the servo bus opened,
closed and the torque off; WARNING a status packet asked again, a failed bus transaction; DEBUG every
servo-bus transaction (hardware.servo)."""

from __future__ import annotations

import logging
from pathlib import Path

LOGGERS = ("chelonia", "hardware", "learning", "fins", "laminate")
FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"
_installed: list[logging.Handler] = []


def configure(verbose: int, log_file: Path | None) -> None:
    """Install the handlers these options ask for (replacing any a previous command installed)."""
    reset()
    handlers: list[logging.Handler] = []
    if verbose > 0:
        shown = logging.StreamHandler()  # sys.stderr at the time of the call, as the error lines
        shown.setLevel(logging.INFO if verbose == 1 else logging.DEBUG)
        handlers.append(shown)
    if log_file is not None:
        kept = logging.FileHandler(Path(log_file), mode="a", encoding="utf-8")
        kept.setLevel(logging.DEBUG)
        handlers.append(kept)
    if not handlers:
        return
    for h in handlers:
        h.setFormatter(logging.Formatter(FORMAT))
    level = min(h.level for h in handlers)
    for name in LOGGERS:
        logger = logging.getLogger(name)
        logger.setLevel(level)
        for h in handlers:
            logger.addHandler(h)
    _installed.extend(handlers)


def reset() -> None:
    """Remove and close the handlers `configure` installed; the loggers back to their defaults."""
    for name in LOGGERS:
        logger = logging.getLogger(name)
        for h in _installed:
            logger.removeHandler(h)
        logger.setLevel(logging.NOTSET)
    for h in _installed:
        h.close()
    _installed.clear()
