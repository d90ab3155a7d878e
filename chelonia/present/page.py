"""What the HTML pages are made of: the jinja2 templates beside this module (autoescaped), tables with
labelled columns, and the images a page shows, written as files beside it (PNGs reduced to a palette,
SVGs with their numbers at the precision a screen shows) so the page itself stays small."""

from __future__ import annotations

import io
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from jinja2 import Environment, PackageLoader, StrictUndefined, select_autoescape

PNG_COLOURS = 256


@dataclass(frozen=True)
class Column:
    label: str  # as a reader reads it, with its unit
    kind: str = ""  # css class of its cells: "num" right-aligned, "wrap" long text that breaks anywhere


@dataclass
class Table:
    columns: list[Column]
    rows: list[list[Any]] = field(default_factory=list)

    def add(self, *cells: Any) -> None:
        if len(cells) != len(self.columns):
            raise ValueError(f"{len(cells)} cells for {len(self.columns)} columns")
        self.rows.append(["" if v is None else v for v in cells])

    @property
    def labels(self) -> list[str]:
        return [c.label for c in self.columns]


def table(*columns: str | tuple[str, str]) -> Table:
    """A table of columns given as labels or (label, kind)."""
    return Table([Column(c) if isinstance(c, str) else Column(*c) for c in columns])


@dataclass(frozen=True)
class Image:
    name: str  # its file, relative to the page
    alt: str
    width: int
    height: int
    css: str = "plot"
    swatches: tuple[tuple[str, str], ...] = ()  # (name, colour) of a legend shown under it

    @property
    def src(self) -> str:
        return self.name


def environment() -> Environment:
    return Environment(
        loader=PackageLoader("chelonia.present", "templates"),
        autoescape=select_autoescape(["html"]),
        undefined=StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )


def render(template: str, **values: Any) -> str:
    return environment().get_template(template).render(**values)


def write_atomic(path: Path, data: bytes) -> None:
    """Write a file atomically (a temporary file beside it, renamed into place)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def compact_png(data: bytes, max_width: int | None = None) -> tuple[bytes, int, int]:
    """The PNG reduced to a palette of PNG_COLOURS (plots and renders have few colours; the page shows no
    difference), scaled down to `max_width` pixels when wider; (bytes, width, height)."""
    from PIL import Image as PILImage

    im = PILImage.open(io.BytesIO(data))
    im.load()
    if max_width is not None and im.width > max_width:
        im = im.resize((max_width, round(im.height * max_width / im.width)), PILImage.Resampling.LANCZOS)
    rgba = im.convert("RGBA")
    if rgba.getextrema()[3][0] == 255:  # opaque: a plain palette
        small = rgba.convert("RGB").quantize(
            PNG_COLOURS, method=PILImage.Quantize.MEDIANCUT, dither=PILImage.Dither.NONE
        )
    else:
        small = rgba.quantize(PNG_COLOURS, method=PILImage.Quantize.FASTOCTREE, dither=PILImage.Dither.NONE)
    buf = io.BytesIO()
    small.save(buf, format="PNG", optimize=True)
    out = buf.getvalue()
    if len(out) >= len(data) and max_width is None:
        return data, im.width, im.height
    return out, small.width, small.height


NUMBER = re.compile(r"(-?\d+\.\d)\d+")


def compact_svg(text: str) -> str:
    """The SVG with every decimal number cut to one decimal (a tenth of a millimetre on a cut sheet, a
    millimetre in a crawl drawn in cm: below a pixel at the size a page shows them)."""
    return NUMBER.sub(r"\1", text)


def svg_size(text: str) -> tuple[int, int]:
    """The pixel size a page gives an SVG: its width and height attributes (mm read at 96 dpi), else its
    view box."""

    def attr(name: str) -> float | None:
        m = re.search(rf'<svg[^>]*\b{name}="([\d.]+)(mm|px)?"', text)
        if not m:
            return None
        return float(m.group(1)) * (96 / 25.4 if m.group(2) == "mm" else 1.0)

    w, h = attr("width"), attr("height")
    if w is None or h is None:
        m = re.search(r'viewBox="[-\d.]+ [-\d.]+ ([\d.]+) ([\d.]+)"', text)
        w, h = (float(m.group(1)), float(m.group(2))) if m else (640.0, 480.0)
    return round(w), round(h)
