"""Render a design to its artifacts under $CHELONIA_HOME/designs/<tag>/, atomically.

Everything is written into a temporary folder beside the target and renamed into place; a failed
render (a check that fails, a bad parameter, an exception) leaves nothing behind.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from chelonia.version import __version__
from chelonia.model.body import body_sheets, fin_sheets
from chelonia.fabricate.build_doc import build_md
from chelonia.fabricate.build_hardware import TEMPLATE_FILE
from chelonia.model.spec import CrawlerDesign
from chelonia.errors import CheckError
from chelonia.store.folders import replace_folder
from chelonia.fabricate.fold_files import fold_files
from chelonia.model.load_check import check_loads
from chelonia.model.morphology import design_mass, morphology_of
from chelonia.model.plan import servo_of
from chelonia.fabricate.prints import PLATE_FILE, render_prints
from fins import mount
from fins.library import LETTERS
from hardware.template import servo_template_svg
from laminate.dxf import dxf_bytes
from laminate.export import SheetRender, render_sheet, sheet_folders
from laminate.paths import outline_paths
from laminate.sheet import Part


@dataclass(frozen=True)
class Rendered:
    tag: str
    folder: Path
    artifacts: dict[str, str]  # relative path -> sha256
    checks: dict[str, list[dict[str, Any]]]
    mass: dict[str, float]
    cut_time_s: float  # BUILD.md's estimated laser time of every sheet of the design


def fin_letter(d: CrawlerDesign) -> str:
    return LETTERS.get(d.fin.shape, "X")


def _render_sheets(
    d: CrawlerDesign, fin_rivets: int = len(mount.RIVETS), write: bool = True
) -> tuple[list[SheetRender], list[SheetRender]]:
    """The body's sheets and the fin pair's, each fin on fin_rivets rivets (one sheet each unless nested
    on stock too small for one); without `write`, their paths and checks but not the files' bytes."""
    bed = (d.cut.bed_width_mm, d.cut.bed_height_mm)
    fin = d.fin_outline()

    def render_all(sheets, title):
        return [
            render_sheet(
                s,
                d.cut.kerf_mm,
                d.hinge.min_ligament_mm,
                bed,
                f"{title}{'' if len(sheets) == 1 else ', sheet ' + str(i + 1)} — all layers",
                write,
            )
            for i, s in enumerate(sheets)
        ]

    return (
        render_all(body_sheets(d), f"chelonia body {d.body_tag}"),
        render_all(fin_sheets(d, fin_letter(d), fin_rivets), f"chelonia fins {fin.name} ({d.tag})"),
    )


def outline_dxf(parts: list[Part], kerf_mm: float) -> bytes:
    """fins/outline.dxf: both fins' outlines and rivet holes on one layer, for other stock."""
    shapes = [p.outline for p in parts]
    circles = tuple(c for p in parts for c in p.circles)
    return dxf_bytes(outline_paths(shapes, circles, kerf_mm))


def _checks(render: SheetRender) -> list[dict[str, Any]]:
    return [
        {"name": c.name, "ok": c.ok, "detail": c.detail, "where": [list(w) for w in c.where]} for c in render.checks
    ]


def mount_checks(d: CrawlerDesign) -> list[dict[str, Any]]:
    """What the cut files can build of the fin's attitude: the fin-mount plate holds the fin flat."""
    ok = d.fin.pitch_deg == 0
    detail = (
        "the fin rivets flat to its mount plate (0 deg)"
        if ok
        else f"fin.pitch_deg = {d.fin.pitch_deg:g}: the cut files hold the fin flat on its mount plate (0 deg) and "
        f"no pitched mount is generated, so this fin cannot be built as simulated"
    )
    return [{"name": "fin pitch", "ok": ok, "detail": detail, "where": []}]


def render_files(
    d: CrawlerDesign, force: bool = False, body_unchanged_from: str | None = None
) -> tuple[dict[str, bytes], dict[str, Any]]:
    """Every artifact of a design as bytes, and the summary that goes into design.json."""
    morphology = morphology_of(d)
    loads = check_loads(d, morphology)
    body, fins = _render_sheets(d, loads.fin_rivets)
    placed = sheet_folders("body", body) + sheet_folders("fins", fins)
    failures = [c.message(folder) for folder, r in placed for c in r.failures()]
    mount = mount_checks(d)
    failures += [c["detail"] for c in mount if not c["ok"]]
    if failures and not force:
        raise CheckError(
            failures[0]
            + (f" (and {len(failures) - 1} more)" if len(failures) > 1 else "")
            + "; use --force to write the files anyway"
        )
    files: dict[str, bytes] = {}
    for folder, r in placed:
        for name, data in r.files.items():
            files[f"{folder}/{name}"] = data
    fin_parts = [p for r in fins for p in r.sheet.parts]
    files["fins/outline.dxf"] = outline_dxf(fin_parts, d.cut.kerf_mm)
    prints = render_prints(d)
    horns = prints.horns
    for h in horns.parts:
        files[f"horns/{h.file}"] = h.stl
    files[PLATE_FILE] = prints.plate_stl
    files[TEMPLATE_FILE] = servo_template_svg(servo_of(d)).encode("utf-8")
    files.update(fold_files(d, horns, morphology))
    mass = design_mass(d)
    files["BUILD.md"] = build_md(d, body, fins, prints, loads, mass, body_unchanged_from).encode("utf-8")
    summary = {
        "checks": {
            **{folder.replace("/sheet-", "-"): _checks(r) for folder, r in placed},
            "horns": horns.checks(),
            "loads": loads.checks(),
            "mount": mount,
        },
        "mass": mass,
        "cut_time_s": round(sum(e.seconds for _, r in placed for e in r.effort), 1),
        "fin": d.fin_outline().summary(),
        "sheets": {
            f"{folder.replace('/sheet-', '-')}_mm": [round(v, 3) for v in r.sheet.size_mm] for folder, r in placed
        },
    }
    return files, summary


def render(d: CrawlerDesign, home: Path, force: bool = False, body_unchanged_from: str | None = None) -> Rendered:
    """Write the design's artifacts to home/designs/<tag>/ (replacing an earlier render of the tag)."""
    files, summary = render_files(d, force, body_unchanged_from)
    artifacts = {name: hashlib.sha256(data).hexdigest() for name, data in sorted(files.items())}
    meta = {
        "schema": 1,
        "tag": d.tag,
        "body_tag": d.body_tag,
        "label": d.label,
        "parent": d.parent,
        "generator": f"chelonia {__version__}",
        "spec": d.to_json()["spec"],
        "artifacts": artifacts,
        **summary,
    }
    files["design.json"] = (json.dumps(meta, indent=2, sort_keys=True) + "\n").encode("utf-8")
    target = home / "designs" / d.tag
    replace_folder(target, files)
    artifacts["design.json"] = hashlib.sha256(files["design.json"]).hexdigest()
    return Rendered(d.tag, target, artifacts, summary["checks"], summary["mass"], summary["cut_time_s"])
