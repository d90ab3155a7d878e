"""The crawler body as a laminate: the body plate, two arms and two fin-mount plates.

How it folds (also in BUILD.md):
- body plate: the apex flap folds up along the apex hinge to `body.apex_upturn_deg` and is held
  there by a cord through the tie holes, of the length BUILD.md gives;
- each arm: its front wall (which carries the fin servo) and its rear wall fold down 90° along
  their hinges, making a U channel; the end flap at the arm's outer end folds down over the tabs
  at the walls' ends, which pass through its slots and lock both walls at 90° (chelonia.model.arm);
  the arm's root rivets to the base servo's printed horn;
- each fin-mount plate rivets to the fin servo's printed horn; the fin rivets to the plate.

Every part is first planned (outline, holes, hinges, labels: cheap, no laminate) and then cut;
the design's validation reads the plans to refuse a design whose features would not be cut.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import shapely
from shapely.geometry import Point, Polygon

from chelonia.model import plan as planview
from chelonia.model.arm import arm_geometry
from chelonia.model.hinges import design_hinge
from fins import mount
from fins.sheet import fin_outline_pair, fin_pair_parts
from hardware.links import link_pattern
from laminate.features import Circle, Hinge, Label, mounting_holes, stadium
from laminate.sheet import Part, Sheet, SheetRules, layout, nest, pack

if TYPE_CHECKING:
    from chelonia.model.spec import CrawlerDesign

TIE_ARM_MM = 12.0  # tie holes this far either side of the apex hinge (nearer on a short flap)
TIE_HOLE_MM = 2.0
BAY_HOLE_INSET_MM = 4.0
CABLE_SLOT_MM = 4.0  # the cable slot's centre line this far beyond the base servo's case


@dataclass(frozen=True)
class PartPlan:
    """A part before it is cut: its outline (inner cut-outs removed), round holes, hinges, labels."""

    name: str
    outline: Polygon
    circles: tuple[Circle, ...]
    hinges: tuple[Hinge, ...]
    labels: tuple[Label, ...]

    def cut(self, d: "CrawlerDesign") -> Part:
        return Part.cut(self.name, d.stack_model(), self.outline, self.circles, self.hinges, self.labels)

    def mirrored(self, name: str) -> "PartPlan":
        """The mirror image across the x axis (y -> -y)."""
        outline = shapely.affinity.scale(self.outline, 1.0, -1.0, origin=(0.0, 0.0))
        return PartPlan(
            name,
            outline,
            tuple(c.mirrored() for c in self.circles),
            tuple(h.mirrored() for h in self.hinges),
            tuple(Label(t.x, -t.y, t.height_mm, t.text) for t in self.labels),
        )


def sheet_rules(d: "CrawlerDesign") -> SheetRules:
    c = d.cut
    return SheetRules(
        gap_mm=c.gap_mm,
        support_width_mm=c.support_width_mm,
        spacing_mm=c.spacing_mm,
        margin_mm=c.margin_mm,
        jig_hole_mm=c.jig_hole_mm,
        jig_inset_mm=c.jig_inset_mm,
        max_width_mm=c.bed_width_mm,
    )


def _bay_stations(a: float, b: float, d: "CrawlerDesign") -> tuple[float, ...]:
    """Where the bay's rivet holes go along one side: near both ends, or once in the middle when
    the side is too short for two holes with a full ligament between them."""
    i = BAY_HOLE_INSET_MM
    if (b - a) - 2 * i >= mount.RIVET_HOLE_MM + d.hinge.min_ligament_mm:
        return (a + i, b - i)
    return ((a + b) / 2.0,)


def tie_arm_mm(d: "CrawlerDesign") -> float:
    """How far the tie holes sit either side of the apex hinge: TIE_ARM_MM, or nearer on a flap
    too short for it (a full ligament to the nose)."""
    return min(TIE_ARM_MM, d.body.apex_length_mm - TIE_HOLE_MM / 2.0 - d.hinge.min_ligament_mm)


def tie_length_mm(upturn_deg: float, arm_mm: float = TIE_ARM_MM) -> float:
    """Cord length between the tie holes that holds the flap at `upturn_deg` (law of cosines)."""
    a = b = arm_mm
    return math.sqrt(a * a + b * b - 2 * a * b * math.cos(math.radians(180.0 - upturn_deg)))


def body_plan(d: "CrawlerDesign") -> PartPlan:
    p = planview.plan(d)
    s = planview.servo_of(d)
    half = d.body.width_mm / 2.0
    sx, sy = p.shoulder
    circles: list[Circle] = []
    for side in (1.0, -1.0):
        # servo frame x runs inward (-y on the left), servo frame y runs along +x
        pattern = tuple((hy, -hx) for hx, hy in s.mount_holes)
        circles += mounting_holes(pattern, s.mount_hole_mm, at=(sx, side * sy), mirror=side < 0, role="base-servo hole")
    x0, y0, x1, y1 = p.bay.bounds
    if x1 > x0 and y1 > y0:
        circles += [
            Circle(x, y, mount.RIVET_HOLE_MM, "bay rivet hole")
            for x in _bay_stations(x0, x1, d)
            for y in _bay_stations(y0, y1, d)
        ]
    arm = tie_arm_mm(d)
    for yy in (half / 2.0, -half / 2.0):
        circles += [
            Circle(p.hinge_x - arm, yy, TIE_HOLE_MM, "tie hole"),
            Circle(p.hinge_x + arm, yy, TIE_HOLE_MM, "tie hole"),
        ]
    outline = p.outline
    # cable slots beside each base servo, toward the middle: past its case and its farthest hole
    reach = max(
        s.case_x_mm[1] + CABLE_SLOT_MM,
        max(hx for hx, _ in s.mount_holes) + s.mount_hole_mm / 2.0 + d.hinge.min_ligament_mm + 2.0,
    )
    slots = []
    for side in (1.0, -1.0):
        ys = side * (sy - reach)
        slots.append(stadium((sx - 5.0, ys), (sx + 5.0, ys), 2.0))
    outline = outline.difference(shapely.union_all(slots))
    # the flap (x > hinge_x) is on the left of a -> b
    apex = design_hinge(d, (p.hinge_x, half + 1.0), (p.hinge_x, -half - 1.0), d.body.apex_upturn_deg, "apex", "up")
    label = Label(round((x0 + x1) / 2.0, 3), 0.0, 5.0, f"body {d.body_tag}")
    return PartPlan("body", outline, tuple(circles), (apex,), (label,))


def arm_plan(d: "CrawlerDesign", side: str) -> PartPlan:
    """An arm, flat, in its own frame (x outward from the base-servo shaft, y forward): link holes
    at its root, the fin servo on its front wall, the end flap and the wall tabs that lock it."""
    s = planview.servo_of(d)
    link = link_pattern(s).handed("left")
    g = arm_geometry(d)
    w, L = d.arm.width_mm, d.arm.length_mm
    circles = list(mounting_holes(link.rivets, link.rivet_hole_mm, role="link rivet hole"))
    circles.append(Circle(link.index[0], link.index[1], link.index_hole_mm, "link index hole"))
    # fin servo on the front wall: shaft at (L, wall/2 from the hinge), case toward the base
    pattern = tuple((-hx, hy) for hx, hy in s.mount_holes)
    circles += mounting_holes(pattern, s.mount_hole_mm, at=(L, w / 2.0 + g.wall_mm / 2.0), role="fin-servo hole")
    label = Label(round((link.hub_radius_mm + L) / 2.0 + 8.0, 3), 0.0, 4.0, f"arm {side[0].upper()}")
    plan = PartPlan(f"arm-{side}", g.outline, tuple(circles), g.hinges, (label,))
    return plan if side == "left" else plan.mirrored(f"arm-{side}")


def fin_mount_holes(d: "CrawlerDesign") -> tuple[Circle, ...]:
    """The fin-mount plate's holes in the fin frame: the horn's link pattern along -y (toward the
    trailing edge, clear of the fin rivets), its index hole, and the fin rivets."""
    link = link_pattern(planview.servo_of(d)).handed("left")
    horn = mounting_holes(link.rivets, link.rivet_hole_mm, angle_deg=-90.0, role="link rivet hole")
    index = mounting_holes((link.index,), link.index_hole_mm, angle_deg=-90.0, role="link index hole")
    return horn + index + tuple(Circle(x, y, mount.RIVET_HOLE_MM, "fin rivet hole") for x, y in mount.PLATE_RIVETS)


def fin_mount_outline(d: "CrawlerDesign"):
    link = link_pattern(planview.servo_of(d))
    discs = [Point(0.0, 0.0).buffer(link.hub_radius_mm + 1.0, quad_segs=16)]
    discs += [Point(c.x, c.y).buffer(c.d / 2.0 + 4.0, quad_segs=16) for c in fin_mount_holes(d)]
    return shapely.union_all(discs).convex_hull


def fin_mount_plan(d: "CrawlerDesign", side: str) -> PartPlan:
    """The plate between the fin servo's horn and the fin, in the fin frame (origin on the axis)."""
    plan = PartPlan(
        f"fin-mount-{side}", fin_mount_outline(d), fin_mount_holes(d), (), (Label(8.0, -8.0, 3.0, side[0].upper()),)
    )
    return plan if side == "left" else plan.mirrored(f"fin-mount-{side}")


def body_plans(d: "CrawlerDesign") -> list[PartPlan]:
    """The body sheet's five parts as plans (outline, holes, hinges), computed once per geometry."""
    return list(_body_plans(d))


@functools.lru_cache(maxsize=64)
def _body_plans(d: "CrawlerDesign") -> tuple[PartPlan, ...]:
    return (
        body_plan(d),
        arm_plan(d, "left"),
        arm_plan(d, "right"),
        fin_mount_plan(d, "left"),
        fin_mount_plan(d, "right"),
    )


def body_parts(d: "CrawlerDesign") -> list[Part]:
    """The body sheet's parts, each flat in its own frame, with its hinges (line, fold angle, side)."""
    return [p.cut(d) for p in body_plans(d)]


def fin_mount_plate(d: "CrawlerDesign", side: str) -> Part:
    return fin_mount_plan(d, side).cut(d)


def body_sheet(d: "CrawlerDesign") -> Sheet:
    """The body's parts on one sheet cut to fit them."""
    return layout("body", d.stack_model(), body_parts(d), sheet_rules(d))


def body_sheets(d: "CrawlerDesign") -> list[Sheet]:
    """The body's sheets: nested on stock sheets of cut.stock_*_mm, or one sheet cut to fit."""
    return place("body", d, body_parts(d))


def fin_sheets(d: "CrawlerDesign", letter: str, n_rivets: int = len(mount.RIVETS)) -> list[Sheet]:
    """The fin pair's sheets, each fin on n_rivets rivets, placed as the body's are."""
    return place("fins", d, fin_pair_parts(d.fin_outline(), d.stack_model(), letter, n_rivets))


def place(name: str, d: "CrawlerDesign", parts: list[Part]) -> list[Sheet]:
    stock = d.cut.stock_mm
    if stock is None:
        return [layout(name, d.stack_model(), parts, sheet_rules(d))]
    return nest(name, d.stack_model(), parts, sheet_rules(d), stock)


def missing_features(plans: list[PartPlan], min_ligament_mm: float) -> list[tuple[str, Circle, Circle | None]]:
    """(part, hole, other) for every hole that would not be cut whole: off the part, across its edge
    or a hinge gap (other None), or into another hole (other), with less than `min_ligament_mm` of
    material between."""
    out: list[tuple[str, Circle, Circle | None]] = []
    for p in plans:
        solid = p.outline
        for h in p.hinges:
            solid = solid.difference(h.strip())
        edge = solid.boundary
        for k, c in enumerate(p.circles):
            centre = Point(c.x, c.y)
            if not solid.contains(centre) or edge.distance(centre) < c.d / 2.0 + min_ligament_mm - 1e-6:
                out.append((p.name, c, None))
                continue
            for o in p.circles[:k]:
                if math.hypot(c.x - o.x, c.y - o.y) < (c.d + o.d) / 2.0 + min_ligament_mm - 1e-6:
                    out.append((p.name, c, o))
                    break
    return out


def part_bounds(
    d: "CrawlerDesign", plans: list[PartPlan] | None = None
) -> dict[str, list[tuple[str, tuple[float, float, float, float]]]]:
    """(name, bounds) of every part of the body (from `plans`, default the design's) and of the fin
    sheet, from the outlines alone (cheap)."""
    fins = fin_outline_pair(d.fin_outline())
    return {
        "body": [(p.name, p.outline.bounds) for p in plans or body_plans(d)],
        "fins": [(f"fin-{side}", o.polygon.bounds) for side, o in zip(("left", "right"), fins)],
    }


def sheet_sizes(d: "CrawlerDesign", plans: list[PartPlan] | None = None) -> dict[str, tuple[float, float]]:
    """The sizes of the body and fin sheets cut to fit their parts (cheap: no laminates)."""
    rules = sheet_rules(d)
    return {sheet: pack([b for _, b in parts], rules)[1] for sheet, parts in part_bounds(d, plans).items()}
