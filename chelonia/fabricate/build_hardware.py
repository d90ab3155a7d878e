"""The hardware sections of BUILD.md: servos, fasteners (counted as fasteners, with what to buy),
the printed parts with their estimated print time, the load check, and the 3-D fold model."""

from __future__ import annotations

from chelonia.model import plan as planview
from chelonia.model.spec import CrawlerDesign
from chelonia.fabricate.fasteners import FIN_RIVETS, fastenings, to_buy
from chelonia.model.load_check import LoadReport
from chelonia.model.loads import ALPHA_EDGEWISE_N_CM3, ALPHA_SWEEP_N_CM3, RIVET_FORCE_N
from chelonia.fabricate.prints import PLATE_FILE, Prints

TEMPLATE_FILE = "servo-template.svg"


def servo_bom(d: CrawlerDesign) -> list[str]:
    s = planview.servo_of(d)
    name = s.model if "servo" in s.model.lower() else f"{s.model} servo"
    wiring = "IDs 1-4" if s.protocol is not None else "on PWM channels 1-4"
    return [
        f"- 4 x {name} ({s.mass_g:g} g each), {wiring} in joint order fin_left, fin_right, "
        f"base_left, base_right. Print `{TEMPLATE_FILE}` at 100 % (check its 50 mm scale bar) and hold "
        f"a servo on it before you cut",
        f"- printed: `{PLATE_FILE}` (the four horns on one bed) and `horns/coupon.stl`",
    ]


def fastener_bom(d: CrawlerDesign, report: LoadReport, fins_only: bool = False) -> list[str]:
    """Each fastening and what to buy; fins_only: the fins' rivets alone (a new fin pair)."""
    fs = fastenings(d, report.fin_rivets or 2)
    if fins_only:
        fs = [f for f in fs if f.where == FIN_RIVETS]
    lines = [f"- {f.count} x {f.kind}: {f.where}" for f in fs]
    lines += [f"- buy {buy} x {kind} ({need} needed and a tenth spare)" for kind, (need, buy) in to_buy(fs).items()]
    return lines


def print_section(prints: Prints) -> list[str]:
    rows = prints.table()
    lines = [
        "## Printed horns",
        "",
        "Print the coupon first: its three rivet holes (1, 2, 3 notches) are the design's hole allowance "
        "and 0.15 mm either side, the fourth is the horn fastener's hole and counterbore. Pick the "
        "allowance whose rivet goes in by hand and re-render with `--set servo.hole_allowance_mm=...` "
        "if it is not the middle one. Then print the plate.",
        "",
        "| file | what | volume | est. print time |",
        "|---|---|---:|---:|",
    ]
    for r in rows:
        lines.append(f"| `{r['file']}` | {r['what']} | {r['volume_mm3'] / 1000:.2f} cm³ | {r['print_min']:.0f} min |")
    plate, coupon = rows[0], next(r for r in rows if r["file"].endswith("coupon.stl"))
    lines += [
        f"| **coupon + plate** | | | **{plate['print_min'] + coupon['print_min']:.0f} min** |",
        "",
        prints.estimate_note(),
        "",
    ]
    return lines


def loads_section(d: CrawlerDesign, report: LoadReport) -> list[str]:
    s, L = planview.servo_of(d), report.loads
    n = report.fin_rivets or 2
    return [
        "## Load check",
        "",
        f"Load case: the robot resting on close-packed poppy seeds (the lab bed), each fin at its neutral "
        f"angle ({d.arm.fin_neutral_deg:g}°) and {L.depth_mm:.1f} mm deep at its lowest point, swept normal "
        f"to itself by the base servo (RFT, alpha = {ALPHA_SWEEP_N_CM3:.3f} N/cm³) and in its plane by the fin "
        f"servo (alpha = {ALPHA_EDGEWISE_N_CM3:.3f} N/cm³, plus its weight). Servos are loaded to at most 1/5 "
        f"of stall (ROBOTIS).",
        "",
        f"- base servo: {L.base_nm:.3f} N·m of {report.limit_nm:.3f} N·m ({s.name} stall "
        f"{s.stall_torque_nm:g} N·m / 5)",
        f"- fin servo: {L.fin_nm:.3f} N·m of {report.limit_nm:.3f} N·m",
        f"- fin drag {L.drag_n:.2f} N on {n} rivets: the most loaded pulls {L.rivet_n[n - 2]:.2f} N of "
        f"{RIVET_FORCE_N:.2f} N allowed (what ROBOTIS's XL-320 horn asks of each OLLO rivet at 1/5 of stall)",
        "- deeper strokes load the servos more: a gait that drives the fins to their down limit can stall them.",
        "",
    ]
