"""BUILD.md: bill of materials, fabrication steps in order, and the cut and print effort."""

from __future__ import annotations

from chelonia.model.body import tie_arm_mm, tie_length_mm
from chelonia.fabricate.build_hardware import fastener_bom, loads_section, print_section, servo_bom
from chelonia.fabricate.build_steps import Step, fabrication_steps, fin_swap_steps, folding_steps, pin_height_mm
from chelonia.model.spec import CrawlerDesign, StackSpec
from chelonia.fabricate.fold_files import PNG_FILE
from chelonia.model.load_check import LoadReport
from chelonia.model.plan import servo_of
from chelonia.markdown_text import escape as md_escape
from chelonia.fabricate.prints import Prints
from laminate.export import SheetRender, sheet_folders


def _effort_table(render: SheetRender) -> list[str]:
    rows = ["| file | contours | cut length | speed | est. time |", "|---|---:|---:|---:|---:|"]
    total = 0.0
    for e in render.effort:
        total += e.seconds
        rows.append(
            f"| `{e.file}` | {e.contours} | {e.length_mm / 1000:.2f} m | {e.speed_mm_s:g} mm/s | "
            f"{e.seconds / 60:.1f} min |"
        )
    rows.append(f"| **total** | | | | **{total / 60:.1f} min** |")
    return rows


def _sheet_bom(renders: list[SheetRender], what: str, stack_spec: StackSpec) -> list[str]:
    w, h = renders[0].sheet.size_mm
    stack = renders[0].sheet.stack
    counts: dict[str, int] = {}
    for m in stack.layers:
        counts[m.name] = counts.get(m.name, 0) + len(renders)
    thick = {m.name: m.thickness_mm for m in stack.layers}
    sheets = f"{len(renders)} {what} sheets" if len(renders) > 1 else f"{what} sheet"
    return [
        f"- {sheets}, {w:.0f} x {h:.0f} mm, of each layer: "
        + ", ".join(f"{n} x {k} ({thick[k]:g} mm)" for k, n in counts.items()),
        f"- jig: a {w:.0f} x {h:.0f} mm plate of 3-6 mm plywood or MDF and {len(renders[0].sheet.jig)} dowel "
        f"pins of {renders[0].sheet.jig[0].d:g} mm diameter, {pin_height_mm(stack_spec):g} mm longer than the plate "
        "is thick",
    ]


def _numbered(steps: list[Step]) -> list[str]:
    return [f"{i}. {s.text}" for i, s in enumerate(steps, start=1)]


def _effort_tables(placed: list[tuple[str, SheetRender]]) -> list[str]:
    out = []
    for folder, r in placed:
        out += [f"`{folder}/`:", "", *_effort_table(r), ""]
    return out


def laminate_steps(
    d: CrawlerDesign, body: list[SheetRender], fins: list[SheetRender], fin_only: bool, fin_rivets: int
) -> tuple[list[Step], list[Step]]:
    """(fabrication steps, folding and fitting steps) of the laminate parts BUILD.md lists, each fin
    on fin_rivets rivets."""
    groups = {"fins": [f for f, _ in sheet_folders("fins", fins)]}
    if not fin_only:
        groups = {"body": [f for f, _ in sheet_folders("body", body)], **groups}
    return fabrication_steps(groups, d.stack), fin_swap_steps(fin_rivets) if fin_only else folding_steps(d, fin_rivets)


def build_md(
    d: CrawlerDesign,
    body: list[SheetRender],
    fins: list[SheetRender],
    prints: Prints,
    loads: LoadReport,
    mass: dict[str, float],
    body_unchanged_from: str | None,
) -> str:
    fin = d.fin_outline()
    fin_only = body_unchanged_from is not None
    fabrication, folding = laminate_steps(d, body, fins, fin_only, loads.fin_rivets)
    lines = [f"# Build sheet — design `{d.tag}`", ""]
    if d.label:
        lines += [f"Label: {md_escape(d.label)}", ""]
    if d.parent:
        lines += [f"Parent design: `{d.parent}`", ""]
    if body_unchanged_from:
        lines += [
            f"**Only the fin sheet needs cutting**: the body files are byte-identical to those of "
            f"`{body_unchanged_from}`. Cut `fins/`, unrivet the old fins and rivet the new ones.",
            "",
        ]
    lines += ["## Bill of materials", ""]
    if fin_only:
        lines += _sheet_bom(fins, "fin", d.stack) + fastener_bom(d, loads, fins_only=True) + [""]
    else:
        tie = tie_length_mm(d.body.apex_upturn_deg, tie_arm_mm(d))
        lines += _sheet_bom(body, "body", d.stack) + _sheet_bom(fins, "fin", d.stack)
        lines += [
            *servo_bom(d),
            *fastener_bom(d, loads),
            f"- cord for the apex tie, 2 x {tie + 30:.0f} mm (knotted to {tie:.1f} mm between the holes)",
            f"- controller board ({d.payload.controller_mass_g:g} g) and battery ({d.payload.battery_mass_g:g} g) "
            f"in the {d.payload.bay_length_mm:g} x {d.payload.bay_width_mm:g} mm bay",
            "",
            f"Estimated mass: {mass['total_g']:.0f} g (laminate {mass['laminate_g']:.0f} g, servos "
            f"{mass['servos_g']:.0f} g, horns {mass['horns_g']:.0f} g, payload {mass['payload_g']:.0f} g).",
            "",
        ]
    lines += ["## Fabrication, in order", "", *_numbered(fabrication)]
    if not fin_only:
        onto = "stock horns" if servo_of(d).horn_holes else "servos' shafts"
        lines.append(
            f"{len(fabrication) + 1}. Fold (see below), mount the servos, fasten the printed horns to the "
            f"{onto} ({servo_of(d).horn_fastener}), rivet the links to the printed horns and the fins to "
            "the fin-mount plates."
        )
        lines += [
            "",
            "## Folding and fitting",
            "",
            f"The folded robot, joints at 0: `{PNG_FILE}`, and one STL per part in `fold/` (mm).",
            "",
        ]
    else:
        lines += ["", "## Fitting", ""]
    lines += [f"- {st.text}" for st in folding]
    placed = (sheet_folders("body", body) if not fin_only else []) + sheet_folders("fins", fins)
    lines += [
        "",
        "## Cut effort",
        "",
        "Estimate: cut length / cutting speed of the material + "
        f"{fins[0].sheet.stack.pierce_s:g} s per contour (travel and pierce). Speeds are starting points "
        "for a 40 W CO2 laser; tune them with a burn test.",
        "",
        *_effort_tables(placed),
        "## Fin",
        "",
        f"{fin.name}: span {fin.span_mm:.1f} mm, largest chord {fin.chord_mm:.1f} mm, area "
        f"{fin.area_mm2 / 100:.1f} cm², aspect ratio {fin.aspect_ratio:.2f}.",
        "",
    ]
    if not fin_only:
        lines += print_section(prints)
    lines += loads_section(d, loads)
    lines += ["## Checks", ""]
    for name, r in placed:
        for c in r.checks:
            lines.append(f"- {name}: {c.name}: {'ok' if c.ok else 'FAILED'} — {c.detail}")
    lines.append("")
    return "\n".join(lines)
