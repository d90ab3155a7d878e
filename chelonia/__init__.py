"""chelonia: design, fabricate and teach laminate crawling robots inspired by sea turtles.

The three jobs in a few lines (see chelonia.api):

    import chelonia
    d = chelonia.design(fin="natator", label="flatback")
    runs = chelonia.learn(d, env="sim:poppy", sessions=5)
    chelonia.compare([d], out="r.html")
"""

from __future__ import annotations

import importlib
import logging
from typing import Any

from chelonia.version import __version__

logging.getLogger(__name__).addHandler(
    logging.NullHandler()
)  # logs show only where the CLI (-v, --log-file) or the caller configures them

API = (
    "codesign",
    "compare",
    "evaluate",
    "learn",
    "relabel",
)  # and chelonia.design(...): the module chelonia.design is callable
__all__ = ["__version__", "codesign", "compare", "design", "evaluate", "learn", "relabel"]


def __getattr__(name: str) -> Any:
    """The API loads chelonia.api (numpy, the simulator, matplotlib) on first use, so that importing any
    chelonia module, and every command line start, stays fast."""
    if name in API:
        return getattr(importlib.import_module("chelonia.api"), name)
    if name == "design":
        return importlib.import_module("chelonia.design")
    raise AttributeError(f"module 'chelonia' has no attribute {name!r}")
