"""The rules a design must meet that need its geometry: its servos and payload on the plate, its sheets on
the laser bed or the stock, its arm clear of the body, every hole cut whole. `validate(design)` raises
DesignError naming the parameter, its value and the bound, as the spec's own checks do (chelonia.model.spec);
the geometry it reads (chelonia.model.plan.plan, chelonia.model.body.body_plans) is cached per design, so the
files rendered next reuse it."""

from __future__ import annotations

import functools
import math

from shapely.geometry import box

from chelonia.errors import DesignError
from chelonia.model import body
from chelonia.model import plan as planview
from chelonia.model.arm import WALL_FOLD_DEG
from chelonia.model.body import body_plans, missing_features, part_bounds, sheet_sizes
from chelonia.model.hinges import hinge_gap_mm
from chelonia.model.params import section_fields
from chelonia.model.spec import CrawlerDesign
from hardware.links import link_pattern


def validate(d: CrawlerDesign) -> CrawlerDesign:
    """`d` itself if it meets every rule that needs its geometry; DesignError naming the first it breaks."""
    _check_geometry(d)
    return d


@functools.lru_cache(maxsize=64)
def _check_geometry(d: CrawlerDesign) -> None:
    """Once per geometry: designs equal but for label and parent pass or fail alike."""
    b, a, c, h = d.body, d.arm, d.cut, d.hinge
    wall_gap = hinge_gap_mm(d, WALL_FOLD_DEG)
    p = planview.plan(d)
    inner = p.plate.buffer(-planview.EDGE_MM)
    servo = planview.servo_of(d)
    if p.servo_left.distance(p.servo_right) < planview.CLEARANCE_MM:
        need_w = 2 * (servo.case_x_mm[1] + b.shoulder_inset_mm) + planview.CLEARANCE_MM
        raise DesignError(
            f"body.width_mm = {b.width_mm:g}: too small for two {servo.name} base servos "
            f"{b.shoulder_inset_mm:g} mm inside the edges at x = {b.shoulder_x_mm:g} mm; "
            f"must be >= {math.ceil(need_w):.0f} mm (or reduce body.shoulder_inset_mm)"
        )
    if not inner.contains(p.servo_left):
        raise DesignError(_servo_off_plate(d, servo.name))
    if d.payload.bay_length_mm > 0 and not inner.contains(p.bay):
        x0, y0, x1, y1 = p.bay.bounds
        fits = [L for L in range(0, int(d.payload.bay_length_mm)) if inner.contains(box(x1 - L, y0, x1, y1))]
        most = f"must be <= {fits[-1]} mm" if fits else "does not fit at any length"
        raise DesignError(
            f"payload.bay_length_mm = {d.payload.bay_length_mm:g}: {most} to fit on the plate "
            f"behind the base servos (or widen body.width_mm, move body.shoulder_x_mm forward)"
        )
    if p.bay.intersects(p.servo_left) or p.bay.intersects(p.servo_right):
        raise DesignError(f"payload.bay_width_mm = {d.payload.bay_width_mm:g}: the bay overlaps the base servos")
    link = link_pattern(servo)
    need_w = 2 * (abs(link.index[1]) + link.index_hole_mm / 2.0 + wall_gap / 2.0 + h.min_ligament_mm)
    if a.width_mm < need_w - 1e-9:
        raise DesignError(
            f"arm.width_mm = {a.width_mm:g}: the link's index hole would reach the wall hinges; "
            f"must be >= {math.ceil(need_w * 10) / 10:g} mm"
        )
    plans = body_plans(d)
    if c.stock_mm is None:
        for sheet, (w, hgt) in sheet_sizes(d, plans).items():
            bed_w, bed_h = c.bed_width_mm, c.bed_height_mm
            if not ((w <= bed_w and hgt <= bed_h) or (hgt <= bed_w and w <= bed_h)):
                raise DesignError(
                    f"cut.bed_height_mm = {bed_h:g}: the {sheet} sheet is {w:.0f} x {hgt:.0f} mm; "
                    f"must be >= {hgt:.0f} mm for a {bed_w:g} mm wide bed (or make the design smaller)"
                )
    else:
        _check_stock(d, plans)
    hit = planview.collision_angle(d)
    if hit is not None:
        raise DesignError(
            f"arm.length_mm = {a.length_mm:g}: at base angle {hit:+.0f}° the fin servo or fin "
            f"hits the body; must be >= {planview.min_arm_length(d):.0f} mm "
            f"(or reduce arm.base_range_deg)"
        )
    missing = missing_features(plans, h.min_ligament_mm)
    if missing:
        part, hole, other = missing[0]
        name = FEATURE_FIELDS.get(hole.role, "body.width_mm")
        section, _, key = name.partition(".")
        value = getattr(getattr(d, section), key)
        shown = f"{value:g}" if isinstance(value, float) else value
        where = f"the {part}'s {hole.role} at ({hole.x:.1f}, {hole.y:.1f}) mm"
        if other is not None:
            raise DesignError(
                f"{name} = {shown}: {where} would run into its {other.role} at ({other.x:.1f}, "
                f"{other.y:.1f}) mm; they need {h.min_ligament_mm:g} mm of material between them "
                f"(move one of them)"
            )
        hint = ""
        if hole.role == "tie hole":
            apex_gap = hinge_gap_mm(d, b.apex_upturn_deg, "up")
            hint = f"; must be >= {apex_gap / 2 + body.TIE_HOLE_MM + 2 * h.min_ligament_mm:.1f} mm"
        raise DesignError(
            f"{name} = {shown}: {where} would not be cut whole (it needs "
            f"{h.min_ligament_mm:g} mm of material around it){hint}"
        )


def _servo_off_plate(d: CrawlerDesign, servo: str) -> str:
    """Why a base servo does not lie on the plate (planview.EDGE_MM inside its edge), naming the field that
    puts it there: body.shoulder_inset_mm when the case reaches over the side edge at this shoulder, else
    body.shoulder_x_mm (the servo runs into the tail's taper or the apex hinge)."""
    b = d.body

    def fits(inset: float) -> bool:
        moved = d.with_updates({"body.shoulder_inset_mm": inset})
        p = planview.plan(moved)
        inner = p.plate.buffer(-planview.EDGE_MM)
        return inner.contains(p.servo_left) and p.servo_left.distance(p.servo_right) >= planview.CLEARANCE_MM

    hi = {n: m for n, m, _ in section_fields(type(b))}["shoulder_inset_mm"].hi
    # the smallest inset, in 0.5 mm steps, that puts the case on the plate
    least = next((v / 2 for v in range(math.ceil(2 * b.shoulder_inset_mm), int(2 * hi) + 1) if fits(v / 2)), None)
    if least is not None:
        return (
            f"body.shoulder_inset_mm = {b.shoulder_inset_mm:g}: the {servo} base servo's case would reach "
            f"within {planview.EDGE_MM:g} mm of the plate's side edge at x = {b.shoulder_x_mm:g} mm; "
            f"must be >= {least:g} mm (or move body.shoulder_x_mm)"
        )
    return (
        f"body.shoulder_x_mm = {b.shoulder_x_mm:g}: the {servo} base servos do not fit on the plate there "
        f"(they run into the tail's taper or the apex hinge); move them along the body"
    )


# the parameter that places each kind of hole, named when a hole would not be cut whole
FEATURE_FIELDS = {
    "tie hole": "body.apex_length_mm",
    "base-servo hole": "body.shoulder_inset_mm",
    "bay rivet hole": "payload.bay_width_mm",
    "fin-servo hole": "arm.length_mm",
    "link rivet hole": "arm.width_mm",
    "link index hole": "arm.width_mm",
    "fin rivet hole": "servo.profile",
}


def _check_stock(d: CrawlerDesign, plans: list) -> None:
    """The stock sheet fits the laser bed, and every part fits on it inside the margin."""
    c = d.cut
    (w, h), (bed_w, bed_h) = c.stock_mm, (c.bed_width_mm, c.bed_height_mm)
    if not (w <= bed_w and h <= bed_h):
        side, value, most = ("cut.stock_width_mm", w, bed_w) if w > bed_w else ("cut.stock_height_mm", h, bed_h)
        raise DesignError(
            f"{side} = {value:g}: the stock must fit the {bed_w:g} x {bed_h:g} mm laser bed; must be <= {most:g} mm"
        )
    pad = 2 * (c.margin_mm + c.gap_mm + c.spacing_mm / 2.0)
    for name, (x0, y0, x1, y1) in (b for parts in part_bounds(d, plans).values() for b in parts):
        if x1 - x0 + pad > w:
            raise DesignError(
                f"cut.stock_width_mm = {w:g}: the {name} ({x1 - x0:.0f} mm wide) does not fit on the "
                f"stock inside its margin; must be >= {math.ceil(x1 - x0 + pad):g} mm"
            )
        if y1 - y0 + pad > h:
            raise DesignError(
                f"cut.stock_height_mm = {h:g}: the {name} ({y1 - y0:.0f} mm tall) does not fit on the "
                f"stock inside its margin; must be >= {math.ceil(y1 - y0 + pad):g} mm"
            )
