"""The chelonia command line: `main` is the console script, `run(args)` the same on a list of arguments."""

from chelonia.cli.app import app, main, run
from chelonia.cli.output import console

__all__ = ["app", "console", "main", "run"]
