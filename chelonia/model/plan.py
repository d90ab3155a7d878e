"""Plan-view geometry and heights of the crawler, shared by validation, the cut files and the
simulator's morphology.

Body frame: origin at the centre of the body plate's underside, x forward, y left, z up, mm.
Each forelimb: a base servo on the plate (shaft vertical) swings the arm fore and aft; a fin servo
on the arm's front wall (shaft along the arm's forward direction) raises and lowers the fin, which
hangs as a vertical paddle in front of it. The right limb is the mirror image of the left.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from shapely import affinity
from shapely.geometry import LineString, Polygon, box

from chelonia.model.arm import arm_hinges, wall_mm
from chelonia.model.hinges import film_height_mm, folded_section
from fins import mount
from hardware.horns import HornSpec, link_face_mm
from hardware.profiles import ServoProfile, profile

if TYPE_CHECKING:
    from chelonia.model.spec import CrawlerDesign

CLEARANCE_MM = 3.0  # kept between moving parts and the body
EDGE_MM = 3.0  # servo footprints and the payload bay stay this far inside the plate


@dataclass(frozen=True)
class Plan:
    plate: Polygon  # the flat body plate, up to the apex hinge
    flap: Polygon  # the apex flap, flat (before it is folded up)
    hinge_x: float  # x of the apex hinge line
    shoulder: tuple[float, float]  # left base-servo shaft (x, y)
    servo_left: Polygon  # left base servo footprint
    servo_right: Polygon
    bay: Polygon  # payload bay (controller and battery)

    @property
    def outline(self) -> Polygon:
        return self.plate.union(self.flap)


@dataclass(frozen=True)
class Heights:
    laminate_mm: float
    arm_z_mm: float  # underside of the arm (top of the base horn stack)
    fin_axis_z_mm: float  # fin-joint axis height
    fin_axis_forward_mm: float  # fin plane ahead of the arm's centre line
    fin_servo_offset_mm: float  # fin servo body ahead of the arm's centre line (near face)


def servo_of(d: "CrawlerDesign") -> ServoProfile:
    return profile(d.servo.profile)


@functools.lru_cache(maxsize=64)
def plan(d: "CrawlerDesign") -> Plan:
    """The plate, flap, base servos and payload bay in plan view (cached per geometry: a Plan is immutable)."""
    b = d.body
    half, tail_half = b.width_mm / 2.0, b.width_mm * b.tail_width_ratio / 2.0
    x_tail, x_taper = -b.length_mm / 2.0, -b.length_mm / 2.0 + b.tail_length_mm
    x_hinge, x_nose = b.length_mm / 2.0 - b.apex_length_mm, b.length_mm / 2.0
    plate = Polygon(
        [
            (x_tail, -tail_half),
            (x_taper, -half),
            (x_hinge, -half),
            (x_hinge, half),
            (x_taper, half),
            (x_tail, tail_half),
        ]
    )
    c = min(b.apex_chamfer_mm, b.apex_length_mm - 1.0, half - 1.0)
    flap = Polygon(
        [
            (x_hinge, -half),
            (x_nose - c, -half),
            (x_nose, -half + c),
            (x_nose, half - c),
            (x_nose - c, half),
            (x_hinge, half),
        ]
    )
    s = servo_of(d)
    sx, sy = b.shoulder_x_mm, half - b.shoulder_inset_mm
    length, width, _ = s.case_mm
    # the case extends inward (-y) from the shaft; its width runs along x
    left = box(sx - width / 2.0, sy - s.case_x_mm[1], sx + width / 2.0, sy - s.case_x_mm[0])
    right = affinity.scale(left, 1.0, -1.0, origin=(0.0, 0.0))
    p = d.payload
    bay_front = sx - width / 2.0 - CLEARANCE_MM
    bay = box(bay_front - p.bay_length_mm, -p.bay_width_mm / 2.0, bay_front, p.bay_width_mm / 2.0)
    return Plan(plate, flap, x_hinge, (sx, sy), left, right, bay)


def horn_spec_of(d: "CrawlerDesign") -> HornSpec:
    """What `hardware.horns` needs of a design: its servo profile and plain numbers."""
    s = d.servo
    return HornSpec(servo_of(d), s.horn_plate_mm, s.print_clearance_mm, s.hole_allowance_mm, d.stack.thickness_mm)


def link_face(d: "CrawlerDesign") -> float:
    """The printed horn's link face above the laminate its servo is fastened to (mm)."""
    return link_face_mm(horn_spec_of(d))


def heights(d: "CrawlerDesign") -> Heights:
    """The arm on the base horn's link face; the fin servo on the folded front wall's outer face,
    its shaft where the wall's holes put it (half the wall from the hinge, flat), the wall folded as
    its hinge record says (chelonia.model.arm)."""
    lam = d.stack.thickness_mm
    stack = link_face(d)
    arm_z = lam + stack
    front = arm_hinges(d)[0]
    out, down = folded_section(front, film_height_mm(d), wall_mm(d) / 2.0, lam)
    near = d.arm.width_mm / 2.0 + out
    fin_axis_z = arm_z + down
    forward = near + stack + 1.5 * lam
    return Heights(lam, arm_z, fin_axis_z, forward, near)


def limb_footprints(d: "CrawlerDesign", base_deg: float, arm_length_mm: float | None = None) -> list[Polygon]:
    """Plan view of the left fin servo and fin at base angle `base_deg` (+ forward)."""
    s = servo_of(d)
    h = heights(d)
    L = d.arm.length_mm if arm_length_mm is None else arm_length_mm
    span = d.fin.span_ratio * d.body.width_mm
    # limb coordinates: (forward offset, outward distance) from the shoulder
    servo = box(h.fin_servo_offset_mm, L - s.case_x_mm[1], h.fin_servo_offset_mm + s.output_face_mm, L - s.case_x_mm[0])
    fin = LineString(
        [(h.fin_axis_forward_mm, L + mount.ROOT_X_MM), (h.fin_axis_forward_mm, L + mount.ROOT_X_MM + span)]
    ).buffer(1.0)
    sx, sy = plan(d).shoulder
    q = math.radians(base_deg)
    return [_limb_to_body(shape, q, sx, sy) for shape in (servo, fin)]


def _limb_to_body(shape: Polygon, q: float, sx: float, sy: float) -> Polygon:
    """(f, r) limb coordinates to body (x, y): r is +y at q = 0 and swings toward +x for q > 0."""
    c, s = math.cos(q), math.sin(q)
    # x = sx + f cos q + r sin q ; y = sy - f sin q + r cos q
    return affinity.affine_transform(shape, [c, s, -s, c, sx, sy])


def collision_angle(d: "CrawlerDesign", arm_length_mm: float | None = None) -> float | None:
    """The first base angle (deg, sampled over the range) at which the left limb hits the body.

    The fin reaches the ground, so it must clear the whole outline in plan view. The fin servo
    hangs above the plate, so it must clear only what rises above the plate: the folded apex
    flap and the base servo (and the plate itself if it hangs lower than the clearance)."""
    p = plan(d)
    h = heights(d)
    low = p.outline.buffer(CLEARANCE_MM)
    high = p.flap.union(p.servo_left)
    if h.arm_z_mm - wall_mm(d) < h.laminate_mm + CLEARANCE_MM:
        high = high.union(p.plate)
    high = high.buffer(CLEARANCE_MM)
    r = d.arm.base_range_deg
    for deg in np.linspace(-r, r, 17):
        servo, fin = limb_footprints(d, float(deg), arm_length_mm)
        if fin.intersects(low) or servo.intersects(high):
            return float(deg)
    return None


def min_arm_length(d: "CrawlerDesign") -> float:
    """The shortest arm (1 mm steps) whose limb clears the body over the whole base range."""
    L = d.arm.length_mm
    while collision_angle(d, L) is not None and L < 400:
        L += 1.0
    return L
