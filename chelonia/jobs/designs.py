"""The design job: build a design from options, render it, register it."""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from chelonia.model.spec import CrawlerDesign
from chelonia.model.validate import validate
from chelonia.errors import UserError
from chelonia.store.ledger import Ledger

if TYPE_CHECKING:
    from chelonia.fabricate.render import Rendered

log = logging.getLogger(__name__)


def parse_assignments(items: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise UserError(f"--set {item!r}: expected section.name=value, e.g. body.width_mm=140")
        out[key.strip()] = value
    return out


def parse_point(text: str | None, option: str) -> tuple[float, float] | None:
    if text is None:
        return None
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        x = y = math.nan
    if not (math.isfinite(x) and math.isfinite(y)):
        raise UserError(
            f"{option} {text!r}: expected X,Y, two finite numbers in the file's own coordinates, e.g. 0,12.5"
        )
    return (x, y)


def stock_sets(text: str | None) -> list[str]:
    """`--stock 600x400` as the two `--set` assignments it stands for."""
    if text is None:
        return []
    w, sep, h = text.lower().partition("x")
    try:
        sizes = (float(w), float(h)) if sep else ()
    except ValueError:
        sizes = ()
    if not sizes:
        raise UserError(f"--stock {text!r}: expected WxH in mm, e.g. 600x400")
    return [f"cut.stock_width_mm={sizes[0]:g}", f"cut.stock_height_mm={sizes[1]:g}"]


def build_design(
    base: Path | None = None,
    sets: list[str] | None = None,
    fin: str | None = None,
    parent: str | None = None,
    label: str | None = None,
    fin_root: tuple[float, float] | None = None,
    fin_tip: tuple[float, float] | None = None,
) -> CrawlerDesign:
    d = CrawlerDesign.from_toml(base) if base else CrawlerDesign()
    d = d.with_fin_and_updates(fin or None, parse_assignments(sets or []), root=fin_root, tip=fin_tip)
    return validate(d.with_label(label, parent))


@dataclass(frozen=True)
class NewDesign:
    design: CrawlerDesign
    rendered: Rendered
    body_unchanged_from: str | None
    lineage_kept: bool = False  # the tag existed with another label or parent, which it keeps

    def summary(self) -> dict[str, Any]:
        r = self.rendered
        return {
            "tag": r.tag,
            "label": self.design.label,
            "parent": self.design.parent,
            "folder": str(r.folder),
            "files": {p: str(r.folder / p) for p in r.artifacts},
            "body_unchanged_from": self.body_unchanged_from,
            "checks_ok": all(c["ok"] for group in r.checks.values() for c in group),
            "mass_g": r.mass["total_g"],
            "fin": self.design.fin.shape,
            "lineage_kept": self.lineage_kept,
        }


def new_design(ledger: Ledger, d: CrawlerDesign, force: bool = False) -> NewDesign:
    """Render `d` into the ledger's home and register it. A design registered before keeps its first
    label and parent (see `set_lineage`); DesignError if `d` breaks a rule of chelonia.model.validate."""
    validate(d)
    known = ledger.find_design(d.tag)
    kept = False
    if known is not None:
        kept = (d.label, d.parent) != (known.label, known.parent) and (bool(d.label) or d.parent is not None)
        d = dataclasses.replace(d, label=known.label, parent=known.parent)
    if d.parent:
        parent = ledger.design(d.parent)
        d = d.with_label(parent=parent.tag)
        same = parent.tag if parent.body_tag == d.body_tag else None
    else:
        same = None
    same = same or ledger.same_body(d.body_tag, d.tag)
    from chelonia.fabricate.render import render  # the whole cut-file toolchain: only when a design is made

    rendered = render(d, ledger.home, force=force, body_unchanged_from=same)
    log.info("design %s (%s fin) rendered to %s", d.tag, d.fin.shape, rendered.folder)
    ledger.add_design(
        d.tag, d.body_tag, d.label, d.parent, d.to_json()["spec"], d.fin.shape, str(rendered.folder), rendered.artifacts
    )
    return NewDesign(d, rendered, same, kept)


def set_lineage(ledger: Ledger, tag: str, label: str | None = None, parent: str | None = None) -> CrawlerDesign:
    """Change a design's label and/or parent in the ledger and in its design.json; parent "" clears it."""
    row = ledger.design(tag)
    if label is None and parent is None:
        raise UserError("design label: give --label TEXT and/or --parent TAG")
    if parent:
        parent = ledger.design(parent).tag
        if parent == row.tag or row.tag in ledger.ancestors(parent):
            raise UserError(f"--parent {parent}: would make {row.tag} its own ancestor")
    updated = ledger.set_lineage(row.tag, label, parent)
    meta_path = Path(updated.folder) / "design.json"
    if meta_path.exists():
        meta = json.loads(meta_path.read_text())
        meta.update(label=updated.label, parent=updated.parent)
        tmp = meta_path.with_name(".design.json.tmp")
        tmp.write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
        os.replace(tmp, meta_path)
    return load_design(ledger, updated.tag)


def load_design(ledger: Ledger, tag: str) -> CrawlerDesign:
    row = ledger.design(tag)
    return CrawlerDesign.from_spec(row.spec, label=row.label, parent=row.parent)
