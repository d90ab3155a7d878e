"""One declaration per parameter: unit, default, range and help live on the dataclass field.

The CLI (`--set key=value`), TOML design files, validation messages and the parameter reference
(`chelonia design params`) are all derived from these declarations.
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from dataclasses import dataclass, field
from typing import Any

from chelonia.errors import DesignError


@dataclass(frozen=True)
class Param:
    """Metadata of one spec field."""

    unit: str
    help: str
    lo: float | None = None
    hi: float | None = None
    gt: float | None = None  # exclusive lower bound
    choices: tuple[str, ...] | None = None
    max_len: int | None = None  # for tuple fields
    items: tuple[tuple[float, float], ...] | None = None  # a tuple field of fixed length: [lo, hi] of each
    listed: bool = False  # a tuple field (set by `param` from the default)

    def range_text(self) -> str:
        if self.listed:
            if self.items is not None:
                each = ", ".join(f"[{lo:g}, {hi:g}]" for lo, hi in self.items)
                return f"{len(self.items)} numbers separated by commas, each in its range ({each})"
            return "numbers separated by commas" + (f" (at most {self.max_len})" if self.max_len else "")
        if self.choices is not None:
            return "one of " + ", ".join(self.choices)
        lo = f"> {self.gt:g}" if self.gt is not None else None
        if self.lo is not None and self.hi is not None:
            return f"in [{self.lo:g}, {self.hi:g}]"
        if lo is not None and self.hi is not None:
            return f"in ({self.gt:g}, {self.hi:g}]"
        if self.lo is not None:
            return f">= {self.lo:g}"
        if self.hi is not None:
            return f"<= {self.hi:g}"
        return lo or "any value"

    def admits(self, value: float) -> bool:
        if self.gt is not None and not value > self.gt:
            return False
        if self.lo is not None and value < self.lo:
            return False
        if self.hi is not None and value > self.hi:
            return False
        return True


def param(default: Any, unit: str, help: str, **limits: Any) -> Any:
    """Declare a spec field: `width_mm: float = param(130.0, "mm", "body width", lo=80, hi=300)`."""
    meta = Param(unit=unit, help=help, listed=isinstance(default, tuple), **limits)
    return field(default=default, metadata={"param": meta})


def meta_of(f: dataclasses.Field) -> Param | None:
    return f.metadata.get("param")


def _base_type(tp: Any) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return _base_type(args[0])
    return origin or tp


def _fail(section: str, name: str, value: Any, meta: Param, why: str | None = None) -> DesignError:
    shown = value if not isinstance(value, tuple) or len(value) <= 6 else f"({len(value)} values)"
    unit = f" ({meta.unit})" if meta.unit and meta.unit != "-" else ""
    return DesignError(f"{section}.{name} = {shown!r}: {why or 'must be ' + meta.range_text()}{unit}")


def validate_section(obj: Any, section: str) -> None:
    """Check every declared field of a frozen spec section; raise DesignError naming the first bad one."""
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        meta = meta_of(f)
        if meta is None:
            continue
        value = getattr(obj, f.name)
        base = _base_type(hints[f.name])
        if base is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise _fail(section, f.name, value, meta, "must be a number")
            if not math.isfinite(value) or not meta.admits(float(value)):
                raise _fail(section, f.name, value, meta)
            object.__setattr__(obj, f.name, float(value))
        elif base is int:
            if isinstance(value, bool) or not isinstance(value, int):
                if isinstance(value, float) and value.is_integer():
                    object.__setattr__(obj, f.name, int(value))
                    value = int(value)
                else:
                    raise _fail(section, f.name, value, meta, "must be an integer")
            if not meta.admits(value):
                raise _fail(section, f.name, value, meta)
        elif base is bool:
            if not isinstance(value, bool):
                raise _fail(section, f.name, value, meta, "must be true or false")
        elif base is str:
            if not isinstance(value, str):
                raise _fail(section, f.name, value, meta, "must be text")
            if meta.choices is not None and value not in meta.choices:
                raise _fail(section, f.name, value, meta)
        elif base is tuple:
            if not isinstance(value, tuple):
                raise _fail(section, f.name, value, meta, "must be a list")
            if meta.max_len is not None and len(value) > meta.max_len:
                raise _fail(section, f.name, value, meta, f"at most {meta.max_len} values")
            bad = next(
                (v for v in value if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)),
                None,
            )
            if bad is not None:
                raise _fail(section, f.name, value, meta, f"every value must be a finite number (not {bad!r})")


def section_fields(cls: type) -> list[tuple[str, Param, Any]]:
    """(name, meta, default) of each declared field of a section class."""
    out = []
    for f in dataclasses.fields(cls):
        meta = meta_of(f)
        if meta is not None:
            out.append((f.name, meta, f.default))
    return out


def parse_value(text: str, tp: Any) -> Any:
    """Parse a `--set` value string into the field's type."""
    base = _base_type(tp)
    text = text.strip()
    if base is bool:
        low = text.lower()
        if low in ("1", "true", "yes", "on"):
            return True
        if low in ("0", "false", "no", "off"):
            return False
        raise ValueError("must be true or false")
    if base is int:
        return int(text)
    if base is float:
        return float(text)
    if base is tuple:  # "0.4,0.3", "0.4 0.3", "0.4, 0.3" or any of them in [ ]
        inner = text[1:-1].strip() if text[:1] + text[-1:] == "[]" else text
        if not inner:
            return ()
        return tuple(float(v) for v in re.split(r"\s*,\s*|\s+", inner))
    return text
