"""Printed horns: the adapter between a servo's stock horn and a laminate link, built with
manifold3d and written as binary STL (mm) with trimesh.

Each horn is a flange that rivets (or screws) to the stock horn and carries the link's rivet holes
and index pin from `hardware.links.link_pattern` — the same numbers the cut files use. Its underside
sits flat on the stock horn, located by the fasteners in the stock horn's holes (for splined servos:
a toothed socket); the heads of those fasteners sit in counterbores, flush with the link face. On a
ROBOTIS horn the flange and the stock horn then form the standard two-layer OLLO stack (2 x 3 mm).
Every solid is checked on generation; a parameter set that breaks a check is refused.
Everything here takes a servo profile and plain numbers (HornSpec), never a design.
"""
from __future__ import annotations

import io
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from manifold3d import CrossSection, Error, Manifold, OpType
from shapely.geometry import Point, Polygon
from shapely.geometry.polygon import orient

from hardware.links import RIVET_MM, LinkPattern, link_pattern

if TYPE_CHECKING:
    import trimesh
from hardware.profiles import ServoProfile
from learning.protocol import JOINTS

SEGMENTS = 48  # facets per hole
MIN_WALL_MM = 1.2  # FDM practice: three 0.4 mm perimeters (docs/references.md#hardware)
HEAD_CLEARANCE_MM = 0.0  # counterbores as deep as the head is high: the head ends flush with the link face
SPLINE_ENGAGEMENT_MM = 1.5  # least spline socket depth: half of a micro servo's ~3 mm output spline
PLA_G_CM3 = 1.24
# A link's holes are drawn on the laminate's face that meets the horn seen from the other side: a
# left joint takes the mirrored (right-hand) link pattern; the fold model checks every pin lands in
# its hole (tests/test_fold.py).
JOINT_HAND = {"fin_left": "right", "fin_right": "left", "base_left": "right", "base_right": "left"}


class HornError(ValueError):
    """A horn parameter set that breaks a check."""


@dataclass(frozen=True)
class HornSpec:
    servo: ServoProfile
    plate_mm: float  # flange thickness
    clearance_mm: float  # radial clearance of sockets and recesses
    hole_allowance_mm: float  # added to hole diameters
    laminate_mm: float  # the link's thickness (index pin height)


def apothem_radius(r: float, segments: int = SEGMENTS) -> float:
    """Radius of a `segments`-gon whose inscribed circle has radius r (so the hole is >= r)."""
    return r / math.cos(math.pi / segments)


def hole(x: float, y: float, d: float, height: float) -> Manifold:
    """A through-hole cutter of diameter d at (x, y), sticking out 1 mm past both faces."""
    return Manifold.cylinder(height + 2.0, apothem_radius(d / 2.0), -1.0, SEGMENTS).translate((x, y, -1.0))


def flange_outline(spec: HornSpec, link: LinkPattern) -> Polygon:
    """Plan of the flange: the hub disc and a bar along +x under the link's rivets."""
    end = max(x for x, _ in link.rivets)
    bar_r = RIVET_MM / 2.0 + spec.hole_allowance_mm / 2.0 + 3.0
    hub = Point(0.0, 0.0).buffer(link.hub_radius_mm, quad_segs=32)
    bar = Point(0.0, 0.0).buffer(bar_r, quad_segs=32).union(Point(end, 0.0).buffer(bar_r, quad_segs=32)).convex_hull
    ix, iy = link.index
    pin = Point(ix, iy).buffer(link.index_pin_mm / 2.0 + MIN_WALL_MM + 0.3, quad_segs=16)
    return hub.union(bar).union(pin.union(Point(ix, 0.0).buffer(0.1)).convex_hull)


def _cross_section(poly: Polygon) -> CrossSection:
    return CrossSection([np.asarray(orient(poly, sign=1.0).exterior.coords)[:-1]])


@dataclass(frozen=True)
class Holes:
    """The through-holes of a horn as (x, y, diameter), for the wall and apothem checks."""

    through: tuple[tuple[float, float, float], ...]
    blind: tuple[tuple[float, float, float], ...] = ()  # recesses and sockets: walls only


def counterbore_depth(spec: HornSpec) -> float:
    """How deep the link face is counterbored for the heads of the horn's fasteners (mm)."""
    return spec.servo.horn_head_mm[1] + HEAD_CLEARANCE_MM


def fastener_holes(spec: HornSpec) -> tuple[tuple[float, float, float], ...]:
    """(x, y, diameter) of the holes whose fastener heads sit on the link face: the stock horn's
    fastener holes, or the spline screw of a splined servo."""
    s = spec.servo
    d = s.horn_hole_mm + spec.hole_allowance_mm
    return tuple((x, y, d) for x, y in s.horn_holes) if s.horn_holes else ((0.0, 0.0, d),)


def engagement_mm(spec: HornSpec) -> float:
    """How far the output reaches into the horn's underside: nothing for a stock horn (the flange
    sits on it), for a splined servo the socket's depth, up to a floor of MIN_WALL_MM under the
    counterbored horn screw."""
    if spec.servo.horn_holes:
        return 0.0
    return spec.plate_mm - counterbore_depth(spec) - MIN_WALL_MM


def min_plate_mm(servo: ServoProfile) -> float:
    """The thinnest flange a horn for this servo can have (mm): a floor under the counterbores, and
    for a splined servo a socket of SPLINE_ENGAGEMENT_MM under the screw's floor."""
    depth = servo.horn_head_mm[1] + HEAD_CLEARANCE_MM
    return depth + MIN_WALL_MM + (0.0 if servo.horn_holes else SPLINE_ENGAGEMENT_MM)


def link_face_mm(spec: HornSpec) -> float:
    """Height of the horn's link face above the surface the servo is fastened to (mm)."""
    return spec.servo.output_face_mm - engagement_mm(spec) + spec.plate_mm


def horn_solid(spec: HornSpec, side: str) -> tuple[Manifold, Polygon, Holes]:
    """One horn for a joint on `side`, in its print orientation (flange face down, z up)."""
    need = min_plate_mm(spec.servo)
    if spec.plate_mm < need - 1e-9:
        raise HornError(f"horn_plate_mm = {spec.plate_mm:g}: must be >= {need:.2f} mm for the {spec.servo.name} "
                        f"(a {counterbore_depth(spec):g} mm counterbore for the {spec.servo.horn_fastener}'s head, "
                        f"{MIN_WALL_MM:g} mm under it" + ("" if spec.servo.horn_holes else
                                                           f", {SPLINE_ENGAGEMENT_MM:g} mm of spline socket") + ")")
    link = link_pattern(spec.servo).handed(side)
    outline = flange_outline(spec, link)
    t = spec.plate_mm
    solid = _cross_section(outline).extrude(t)
    s = spec.servo
    fasteners = fastener_holes(spec)
    through: list[tuple[float, float, float]] = list(fasteners)
    blind: list[tuple[float, float, float]] = []
    if not s.horn_holes:
        # splined servo: a toothed socket from below and the horn screw through the top
        solid = solid - spline_socket(s, spec.clearance_mm, engagement_mm(spec))
        blind.append((0.0, 0.0, s.spline_socket_mm + 2.0 * spec.clearance_mm))
    d_link = RIVET_MM + spec.hole_allowance_mm
    through += [(x, y, d_link) for x, y in link.rivets]
    cutters = [hole(x, y, d, t) for x, y, d in through]
    depth = counterbore_depth(spec)
    head_d = s.horn_head_mm[0] + spec.hole_allowance_mm
    for x, y, _ in fasteners:
        cutters.append(Manifold.cylinder(depth + 1.0, apothem_radius(head_d / 2.0), -1.0, SEGMENTS
                                         ).translate((x, y, t - depth)))
        blind.append((x, y, head_d))
    solid = Manifold.batch_boolean([solid, *cutters], OpType.Subtract)
    pin_h = max(spec.laminate_mm - 0.2, 0.5)
    ix, iy = link.index
    pin = Manifold.cylinder(pin_h + 0.01, link.index_pin_mm / 2.0, -1.0, SEGMENTS).translate((ix, iy, t - 0.01))
    return solid + pin, outline, Holes(tuple(through), tuple(blind))


def spline_socket(s: ServoProfile, clearance_mm: float, depth_mm: float) -> Manifold:
    """A socket for a splined shaft: `spline_teeth` triangular teeth, clearance added all round."""
    n = s.spline_teeth or 20
    r_out = s.spline_socket_mm / 2.0 + clearance_mm
    r_in = r_out - 0.25
    pts = []
    for k in range(2 * n):
        a = math.pi * k / n
        r = r_out if k % 2 == 0 else r_in
        pts.append((r * math.cos(a), r * math.sin(a)))
    return CrossSection([pts]).extrude(depth_mm + 1.0).translate((0, 0, -1.0))


COUPON_STEP_MM = 0.15  # the coupon's rivet holes: the design's hole allowance and this much either side
COUPON_PITCH_MM = 8.0
COUPON_WIDTH_MM = 10.0


def coupon_allowances(spec: HornSpec) -> tuple[float, ...]:
    """The hole allowances the coupon tries: the design's and one step either side (never below 0)."""
    a = spec.hole_allowance_mm
    return tuple(sorted({max(a - COUPON_STEP_MM, 0.0), a, a + COUPON_STEP_MM}))


def coupon_solid(spec: HornSpec) -> tuple[Manifold, int]:
    """A fit-test strip that prints in minutes: link-rivet holes at the design's allowance and one
    step either side (1, 2, 3 notches on the edge count them), then the horn fastener's hole with its
    counterbore (for a splined servo: the spline socket and screw hole) exactly as on the horns.
    Returns the solid and its number of through-holes."""
    t = spec.plate_mm
    s = spec.servo
    steps = coupon_allowances(spec)
    length = COUPON_PITCH_MM * (len(steps) + 2)
    width = COUPON_WIDTH_MM
    solid = Manifold.cube((length, width, t))
    cutters = []
    y = width / 2.0 - 1.0
    for i, a in enumerate(steps):
        x = COUPON_PITCH_MM * (i + 1)
        cutters.append(hole(x, y, RIVET_MM + a, t))
        for k in range(i + 1):
            cutters.append(Manifold.cube((0.6, 1.0, t + 2.0)).translate((x - 1.3 + k * 1.0, width - 0.8, -1.0)))
    x = COUPON_PITCH_MM * (len(steps) + 1)
    (fx, fy, fd), = fastener_holes(spec)[:1]
    cutters.append(hole(x, y, fd, t))
    depth = counterbore_depth(spec)
    head_r = apothem_radius((s.horn_head_mm[0] + spec.hole_allowance_mm) / 2.0)
    cutters.append(Manifold.cylinder(depth + 1.0, head_r, -1.0, SEGMENTS).translate((x, y, t - depth)))
    if not s.horn_holes:
        cutters.append(spline_socket(s, spec.clearance_mm, engagement_mm(spec)).translate((x, y, 0.0)))
    return Manifold.batch_boolean([solid, *cutters], OpType.Subtract), len(steps) + 1


@dataclass(frozen=True)
class HornPart:
    joint: str  # a joint name, or "coupon"
    file: str
    stl: bytes
    volume_mm3: float
    height_mm: float
    genus: int
    checks: tuple[tuple[str, bool, str], ...]
    solid: Manifold = field(compare=False, repr=False)  # print orientation, as in the STL
    index_mm: tuple[float, float] = (0.0, 0.0)  # the index pin's centre (horns only)

    @property
    def mass_g(self) -> float:
        return self.volume_mm3 / 1000.0 * PLA_G_CM3


@dataclass(frozen=True)
class HornSet:
    parts: tuple[HornPart, ...]

    @property
    def mass_g(self) -> float:
        return sum(p.mass_g for p in self.parts if p.joint != "coupon")

    @property
    def horns(self) -> tuple[HornPart, ...]:
        return tuple(p for p in self.parts if p.joint != "coupon")

    def checks(self) -> list[dict[str, Any]]:
        return [{"name": f"{p.file}: {name}", "ok": ok, "detail": detail, "where": []}
                for p in self.parts for name, ok, detail in p.checks]


def mesh_of(solid: Manifold) -> trimesh.Trimesh:
    import trimesh  # half a second to import: only where a mesh is made

    m = solid.to_mesh()
    return trimesh.Trimesh(vertices=np.asarray(m.vert_properties)[:, :3], faces=np.asarray(m.tri_verts),
                           process=False)


def stl_bytes(mesh: trimesh.Trimesh) -> bytes:
    buf = io.BytesIO()
    mesh.export(buf, file_type="stl")
    return buf.getvalue()


def check_solid(solid: Manifold, expected_genus: int, outline: Polygon | None, holes: Holes | None,
                z_mid: float) -> list[tuple[str, bool, str]]:
    """The checks every horn passes: manifold, one body, genus, watertight volume, walls, apothem."""
    out = []
    status = solid.status()
    out.append(("manifold", status == Error.NoError, f"status {status.name}"))
    bodies = len(solid.decompose())
    out.append(("one-body", bodies == 1, f"{bodies} bodies"))
    genus = solid.genus()
    out.append(("genus", genus == expected_genus, f"genus {genus}, {expected_genus} through-holes"))
    mesh = mesh_of(solid)
    out.append(("watertight", bool(mesh.is_watertight and mesh.is_volume), "watertight volume"
                if mesh.is_watertight and mesh.is_volume else "mesh is not a closed volume"))
    out.append(("volume", solid.volume() > 0, f"{solid.volume():.1f} mm³"))
    if outline is not None and holes is not None:
        worst = wall_thickness(outline, holes)
        out.append(("walls", worst >= MIN_WALL_MM - 1e-9, f"thinnest wall {worst:.2f} mm (>= {MIN_WALL_MM:g})"))
        short = apothem_shortfall(solid, holes, z_mid)
        out.append(("apothem", short <= 1e-6, f"holes are at least their nominal size (short by {short:.4f} mm)"))
    return out


def wall_thickness(outline: Polygon, holes: Holes) -> float:
    """The thinnest material between a hole and the edge or between two holes (mm)."""
    worst = math.inf
    edge = outline.exterior
    for i, (x, y, d) in enumerate(holes.through):
        worst = min(worst, Point(x, y).distance(edge) - d / 2.0)
        for x2, y2, d2 in holes.through[i + 1:]:
            worst = min(worst, math.hypot(x - x2, y - y2) - d / 2.0 - d2 / 2.0)
    for x, y, d in holes.blind:
        worst = min(worst, Point(x, y).distance(edge) - d / 2.0)
        for x2, y2, d2 in holes.through:
            if math.hypot(x - x2, y - y2) > 1e-6:  # a counterbore beside another hole, not around its own
                worst = min(worst, math.hypot(x - x2, y - y2) - d / 2.0 - d2 / 2.0)
    return worst


def apothem_shortfall(solid: Manifold, holes: Holes, z: float) -> float:
    """How much the smallest hole, measured in a slice of the solid, falls short of its nominal radius."""
    rings = [np.asarray(r) for r in solid.slice(z).to_polygons()]
    worst = 0.0
    for x, y, d in holes.through:
        best = math.inf
        for ring in rings:
            dist = np.hypot(ring[:, 0] - x, ring[:, 1] - y)
            if dist.max() < d:  # this ring is the hole around (x, y)
                a, b = ring, np.roll(ring, -1, axis=0)
                mids = (a + b) / 2.0
                best = min(best, float(np.hypot(mids[:, 0] - x, mids[:, 1] - y).min()))
        if best is math.inf:
            return math.inf
        worst = max(worst, d / 2.0 - best)
    return worst


def build_horn(spec: HornSpec, joint: str) -> HornPart:
    side = JOINT_HAND[joint]
    solid, outline, holes = horn_solid(spec, side)
    floor_mid = (engagement_mm(spec) + spec.plate_mm - counterbore_depth(spec)) / 2.0  # below the counterbores
    checks = check_solid(solid, len(holes.through), outline, holes, floor_mid)
    bad = [f"{name}: {detail}" for name, ok, detail in checks if not ok]
    if bad:
        raise HornError(f"horn for {joint} fails check {bad[0]}")
    file = f"horn-{joint}.stl"
    mesh = mesh_of(solid)
    return HornPart(joint, file, stl_bytes(mesh), float(solid.volume()), spec.plate_mm + spec.laminate_mm,
                    solid.genus(), tuple(checks), solid, link_pattern(spec.servo).handed(side).index)


def build_coupon(spec: HornSpec) -> HornPart:
    solid, n = coupon_solid(spec)
    checks = check_solid(solid, n, None, None, spec.plate_mm / 2.0)
    bad = [f"{name}: {detail}" for name, ok, detail in checks if not ok]
    if bad:
        raise HornError(f"coupon fails check {bad[0]}")
    return HornPart("coupon", "coupon.stl", stl_bytes(mesh_of(solid)), float(solid.volume()), spec.plate_mm,
                    solid.genus(), tuple(checks), solid)


def build_horns(spec: HornSpec) -> HornSet:
    return HornSet(tuple(build_horn(spec, j) for j in JOINTS) + (build_coupon(spec),))
