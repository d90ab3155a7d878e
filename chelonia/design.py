"""`chelonia.design`: the design spec by its public name, and the API's call that makes and registers a design.

    from chelonia.design import CrawlerDesign      # the spec (it lives in chelonia.model.spec)
    d = chelonia.design(fin="natator", label="x")  # chelonia.api.design: render and register

The name serves both, as it always has; the spec itself imports nothing above it. Calling the module loads
chelonia.api (numpy, the simulator, matplotlib) on first use only, so that reading the spec stays fast.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import Any

from chelonia.errors import DesignError
from chelonia.model.spec import (
    FIN_SHAPES,
    SECTIONS,
    SPEC_SCHEMA,
    Arm,
    Body,
    CrawlerDesign,
    CutSpec,
    Fin,
    HingeSpec,
    Payload,
    ServoSpec,
    StackSpec,
)
from chelonia.model.validate import validate

__all__ = [
    "Arm",
    "Body",
    "CrawlerDesign",
    "CutSpec",
    "DesignError",
    "FIN_SHAPES",
    "Fin",
    "HingeSpec",
    "Payload",
    "SECTIONS",
    "SPEC_SCHEMA",
    "ServoSpec",
    "StackSpec",
    "validate",
]


class _CallableModule(types.ModuleType):
    def __call__(self, *args: Any, **kwargs: Any) -> CrawlerDesign:
        """chelonia.api.design(...): a design generated, rendered and registered."""
        return importlib.import_module("chelonia.api").design(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
