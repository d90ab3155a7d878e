"""The arm's flat outline, its hinges and its fold lock.

Left arm, flat, in its own frame: x outward from the base-servo shaft, y forward, z up, mm. The
top face runs from the root disc to x_end; the front wall (carrying the fin servo) and the rear
wall hang from its long edges and fold down 90°. Beyond x_end, an end flap hinged to the top face
folds down 90° too and closes the channel's end. The lock: a tab at the outer end of each wall
reaches past the end flap, and the flap has a slot for each tab; folded, the tabs pass through the
slots, so neither wall can turn away from 90° (the slot holds the tab square) and the flap cannot
swing open past the tabs.

Where the folded parts lie is what the fold model (chelonia.model.hinges) says of the hinge records:
the film bends over the gap, so a folded wall's film plane lies `plane_mm` outside its hinge line,
a point at distance v from the hinge line, flat, lies v + `plane_mm` below the film, and the wall's
layers lie `down` inside and `up` outside of its film plane (the fold depths of the stack). The end
flap folds the same way about its own hinge line.

This module sits below chelonia.model.plan (which reads the front wall's hinge for the fin servo's place).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import shapely
from shapely.geometry import Point, Polygon, box

from chelonia.model.hinges import design_hinge, film_height_mm, folded_section, hinge_gap_mm
from hardware.links import link_pattern
from hardware.profiles import profile
from laminate.features import Hinge, fold_depth_mm

if TYPE_CHECKING:
    from chelonia.model.spec import CrawlerDesign

WALL_FOLD_DEG = 90.0  # the walls and the end flap fold down square to the top face
REAR_WALL_MM = 10.0  # the arm's rear wall: stiffness, and the lock's tab
TAB_MM = 4.0  # height of each wall's lock tab
TAB_PROUD_MM = 1.0  # how far a tab stands out of the end flap's outer face
SLOT_CLEARANCE_MM = 0.2  # around the tab, each side: room for the kerf's taper and the board's fuzz
NOTCH_MM = 1.0  # the cut between a tab and the end flap beside it, flat
EDGE_MM = 0.5  # added to the minimum ligament around the slots, so they are not cut at the limit


@dataclass(frozen=True)
class ArmGeometry:
    outline: Polygon  # flat, with the lock slots cut out
    x_wall: float  # where the walls begin
    x_end: float  # where the top face and the walls end
    wall_mm: float  # front wall height
    rear_wall_mm: float
    wall_gap_mm: float  # the 90° hinges' gap
    flap_crease_x: float  # the end flap's hinge line
    neck_half_mm: float  # the end flap joins the top face over |y| <= this
    flap_half_mm: float  # half width of the end flap below its neck
    tab_v: tuple[float, float]  # each tab spans this distance from its wall's hinge line
    tab_end_x: float  # where the tabs end (flat and folded)
    slots: tuple[Polygon, ...]  # front, rear
    up_mm: float  # fold depth of the outside of the folds (layers above the film)
    down_mm: float  # and of the inside
    plane_mm: float  # a folded wall's (and the flap's) film plane, outside its hinge line
    hinges: tuple[Hinge, Hinge, Hinge]  # front wall, rear wall, end flap


def wall_mm(d: "CrawlerDesign") -> float:
    """Height of the arm's folded front wall: the fin servo's case width, or more where its mount holes
    need a full ligament between them and the wall's hinge gap."""
    s = profile(d.servo.profile)
    reach = max(abs(y) for _, y in s.mount_holes) + s.mount_hole_mm / 2.0
    gap = hinge_gap_mm(d, WALL_FOLD_DEG)
    return max(s.case_mm[1], 2.0 * (reach + gap / 2.0 + d.hinge.min_ligament_mm))


def _ends(d: "CrawlerDesign") -> tuple[float, float]:
    """(x_wall, x_end): where the walls begin, past the link's hub, and where the arm's top face ends,
    past the fin servo's case and its outermost hole with a full ligament."""
    s = profile(d.servo.profile)
    L, lig = d.arm.length_mm, d.hinge.min_ligament_mm
    x_end = max(
        L - s.case_x_mm[0] + 3.0, L - min(hx for hx, _ in s.mount_holes) + s.mount_hole_mm / 2.0 + lig + EDGE_MM
    )
    return link_pattern(s).hub_radius_mm + 4.0, x_end


def arm_hinges(d: "CrawlerDesign") -> tuple[Hinge, Hinge, Hinge]:
    """The left arm's hinge records, flat in its frame (cheap: no outline): the front wall, the rear
    wall and the end flap, each moving side on the left of its a -> b."""
    w = d.arm.width_mm
    gap = hinge_gap_mm(d, WALL_FOLD_DEG)
    x_wall, x_end = _ends(d)
    crease, neck = x_end + gap / 2.0, w / 2.0 - gap / 2.0  # the flap's neck stays inside the wall hinges' gaps
    return (
        design_hinge(d, (x_wall - gap, w / 2.0), (x_end + 1.0, w / 2.0), WALL_FOLD_DEG, "front wall"),
        design_hinge(d, (x_end + 1.0, -w / 2.0), (x_wall - gap, -w / 2.0), WALL_FOLD_DEG, "rear wall"),
        design_hinge(d, (crease, neck + 1.0), (crease, -neck - 1.0), WALL_FOLD_DEG, "end flap"),
    )


def arm_geometry(d: "CrawlerDesign") -> ArmGeometry:
    stack = d.stack_model()
    w = d.arm.width_mm
    lig = d.hinge.min_ligament_mm
    wall = wall_mm(d)
    hinges = arm_hinges(d)
    front, _, flap_hinge = hinges
    gap = front.width_mm
    x_wall, x_end = _ends(d)
    down, up = fold_depth_mm(stack, "down"), fold_depth_mm(stack, "up")
    z_film = film_height_mm(d)
    plane, _ = folded_section(front, z_film, 0.0, z_film)  # the folded film plane, from the hinge line
    c = SLOT_CLEARANCE_MM
    crease, neck = flap_hinge.a[0], w / 2.0 - gap / 2.0
    flap_half = w / 2.0 + plane + up + c + lig + EDGE_MM  # wide enough to close the slots with a full ligament
    v0 = max(flap_half - w / 2.0 + NOTCH_MM, gap / 2.0 + lig + EDGE_MM + c)  # a tab clears the flap, flat
    v1 = v0 + TAB_MM
    rear = max(REAR_WALL_MM, v1)
    flap_end = crease + v1 + c + lig + EDGE_MM
    tab_end = crease + plane + up + TAB_PROUD_MM  # past the folded flap's outer face

    top = box(0.0, -w / 2.0, x_end, w / 2.0).union(Point(0.0, 0.0).buffer(w / 2.0, quad_segs=16))
    front_wall = box(x_wall, w / 2.0, x_end, w / 2.0 + wall)
    rear_wall = box(x_wall, -w / 2.0 - rear, x_end, -w / 2.0)
    tabs = [box(x_end, w / 2.0 + v0, tab_end, w / 2.0 + v1), box(x_end, -w / 2.0 - v1, tab_end, -w / 2.0 - v0)]
    flap = box(x_end, -neck, x_end + gap, neck).union(box(x_end + gap, -flap_half, flap_end, flap_half))
    # folded, a wall lies from `down` inside to `up` outside of its film plane; its tab lies v0 + plane to
    # v1 + plane below the film, which is where the folded flap has its points v0..v1 from its hinge line
    # (the flap's hinge has the walls' gap and angle, so the same offset)
    y_in, y_out = w / 2.0 + plane - down - c, w / 2.0 + plane + up + c
    slots = (box(crease + v0 - c, y_in, crease + v1 + c, y_out), box(crease + v0 - c, -y_out, crease + v1 + c, -y_in))
    outline = shapely.union_all([top, front_wall, rear_wall, flap, *tabs]).difference(shapely.union_all(slots))
    return ArmGeometry(
        outline,
        x_wall,
        x_end,
        wall,
        rear,
        gap,
        crease,
        neck,
        flap_half,
        (v0, v1),
        tab_end,
        slots,
        up,
        down,
        plane,
        hinges,
    )
