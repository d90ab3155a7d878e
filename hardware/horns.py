"""Printed horns: the adapter between a servo's stock horn and a laminate link, built with
manifold3d and written as binary STL (mm) with trimesh.

Each horn is a flange that rivets (or screws) to the stock horn and carries the link's rivet holes
and index pin from `hardware.links.link_pattern` — the same numbers the cut files use. Its underside
has a recess that centres it on the stock horn (or, for splined servos, a toothed socket).
Every solid is checked on generation; a parameter set that breaks a check is refused.
"""
from __future__ import annotations

import io
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh
from manifold3d import CrossSection, Error, Manifold, OpType
from shapely.geometry import Point, Polygon
from shapely.geometry.polygon import orient

from hardware.links import RIVET_MM, LinkPattern, link_pattern
from hardware.profiles import ServoProfile

SEGMENTS = 48  # facets per hole
MIN_WALL_MM = 1.2  # FDM practice (hardware.md)
RECESS_MM = 1.0  # depth of the locating recess for the stock horn
PLA_G_CM3 = 1.24
PRINT_RATE_MM3_S = 3.5  # deposited mm³/s incl. travel; matches PrusaSlicer 2.5 default-profile estimates of these parts
LAYER_S = 1.5  # per-layer overhead (layer change, retraction)
WARMUP_S = 90.0  # heat-up and homing, once per plate
LAYER_MM = 0.2
JOINTS = ("fin_left", "fin_right", "base_left", "base_right")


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


def horn_solid(spec: HornSpec, side: str) -> tuple[Manifold, Polygon, Holes]:
    """One horn for a joint on `side`, in its print orientation (flange face down, z up)."""
    link = link_pattern(spec.servo).handed(side)
    outline = flange_outline(spec, link)
    t = spec.plate_mm
    solid = _cross_section(outline).extrude(t)
    through: list[tuple[float, float, float]] = []
    s = spec.servo
    if s.horn_holes:
        d = s.horn_hole_mm + spec.hole_allowance_mm
        through += [(x, y, d) for x, y in s.horn_holes]
        recess_r = s.horn_diameter_mm / 2.0 + spec.clearance_mm
        blind = (0.0, 0.0, 2.0 * recess_r)
        solid = solid - Manifold.cylinder(RECESS_MM + 1.0, apothem_radius(recess_r, 96), -1.0, 96
                                          ).translate((0, 0, -1.0))
    else:
        # splined servo: a toothed socket from below and a screw hole through the top
        solid = solid - spline_socket(s, spec.clearance_mm, t - MIN_WALL_MM)
        blind = (0.0, 0.0, s.spline_socket_mm + 2.0 * spec.clearance_mm)
        through.append((0.0, 0.0, s.horn_hole_mm + spec.hole_allowance_mm))
    d_link = RIVET_MM + spec.hole_allowance_mm
    through += [(x, y, d_link) for x, y in link.rivets]
    cutters = [hole(x, y, d, t) for x, y, d in through]
    solid = Manifold.batch_boolean([solid, *cutters], OpType.Subtract)
    pin_h = max(spec.laminate_mm - 0.2, 0.5)
    ix, iy = link.index
    pin = Manifold.cylinder(pin_h + 0.01, link.index_pin_mm / 2.0, -1.0, SEGMENTS).translate((ix, iy, t - 0.01))
    return solid + pin, outline, Holes(tuple(through), (blind,))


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


def coupon_solid(spec: HornSpec) -> tuple[Manifold, int]:
    """A fit-test strip: rivet holes with stepped allowance and stock-horn recesses (or spline
    sockets) with stepped clearance, one notch per step on the edge to count them."""
    t = spec.plate_mm
    steps = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
    pitch = 9.0
    s = spec.servo
    recess_d = (s.horn_diameter_mm if s.horn_holes else s.spline_socket_mm) + 2 * 0.3
    fits = (0.1, 0.2, 0.3)
    length = pitch * (len(steps) + 1) + (recess_d + 5.0) * len(fits)
    width = max(recess_d + 2 * 3.0, 12.0)
    solid = Manifold.cube((length, width, t))
    cutters = []
    for i, a in enumerate(steps):
        x = pitch * (i + 1)
        cutters.append(hole(x, 3.0 + RIVET_MM / 2, RIVET_MM + a, t))
        for k in range(i + 1):
            cutters.append(Manifold.cube((0.6, 1.2, t + 2.0)).translate((x - 2.0 + k * 1.0, width - 1.0, -1.0)))
    x = pitch * (len(steps) + 1)
    for c in fits:
        x += (recess_d + 5.0) / 2.0
        if s.horn_holes:
            r = apothem_radius(s.horn_diameter_mm / 2.0 + c)
            cutters.append(Manifold.cylinder(RECESS_MM + 1.0, r, -1.0, 96).translate((x, width / 2.0, -1.0)))
        else:
            cutters.append(spline_socket(s, c, t - MIN_WALL_MM).translate((x, width / 2.0, 0.0)))
        x += (recess_d + 5.0) / 2.0
    return Manifold.batch_boolean([solid, *cutters], OpType.Subtract), len(steps)


@dataclass(frozen=True)
class HornPart:
    joint: str  # a joint name, or "coupon"
    file: str
    stl: bytes
    volume_mm3: float
    height_mm: float
    genus: int
    checks: tuple[tuple[str, bool, str], ...]

    @property
    def mass_g(self) -> float:
        return self.volume_mm3 / 1000.0 * PLA_G_CM3


@dataclass(frozen=True)
class HornSet:
    parts: tuple[HornPart, ...]

    @property
    def mass_g(self) -> float:
        return sum(p.mass_g for p in self.parts if p.joint != "coupon")

    def table(self) -> list[dict[str, Any]]:
        note = (f"Print time is estimated as deposited volume / {PRINT_RATE_MM3_S:g} mm³/s + "
                f"{LAYER_S:g} s per {LAYER_MM:g} mm layer, plus {WARMUP_S / 60:.1f} min of heat-up per print "
                f"(PLA, 0.2 mm layers, solid parts); slice the STLs for your printer's own estimate.")
        return [{"file": f"horns/{p.file}", "volume_mm3": p.volume_mm3, "mass_g": p.mass_g,
                 "print_min": print_minutes(p.volume_mm3, p.height_mm), "estimate_note": note} for p in self.parts]

    def checks(self) -> list[dict[str, Any]]:
        return [{"name": f"{p.file}: {name}", "ok": ok, "detail": detail, "where": []}
                for p in self.parts for name, ok, detail in p.checks]


def print_minutes(volume_mm3: float, height_mm: float) -> float:
    """Estimated print time of one part: deposition, layer changes and heat-up."""
    return (volume_mm3 / PRINT_RATE_MM3_S + (height_mm / LAYER_MM) * LAYER_S + WARMUP_S) / 60.0


def mesh_of(solid: Manifold) -> trimesh.Trimesh:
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
    side = "left" if joint.endswith("left") else "right"
    solid, outline, holes = horn_solid(spec, side)
    checks = check_solid(solid, len(holes.through), outline, holes, spec.plate_mm - 0.5)
    bad = [f"{name}: {detail}" for name, ok, detail in checks if not ok]
    if bad:
        raise HornError(f"horn for {joint} fails check {bad[0]}")
    file = f"horn-{joint}.stl"
    mesh = mesh_of(solid)
    return HornPart(joint, file, stl_bytes(mesh), float(solid.volume()), spec.plate_mm + spec.laminate_mm,
                    solid.genus(), tuple(checks))


def build_coupon(spec: HornSpec) -> HornPart:
    solid, n = coupon_solid(spec)
    checks = check_solid(solid, n, None, None, spec.plate_mm / 2.0)
    bad = [f"{name}: {detail}" for name, ok, detail in checks if not ok]
    if bad:
        raise HornError(f"coupon fails check {bad[0]}")
    return HornPart("coupon", "coupon.stl", stl_bytes(mesh_of(solid)), float(solid.volume()), spec.plate_mm,
                    solid.genus(), tuple(checks))


def horn_spec_of(design) -> HornSpec:
    from chelonia.plan import servo_of

    return HornSpec(servo_of(design), design.servo.horn_plate_mm, design.servo.print_clearance_mm,
                    design.servo.hole_allowance_mm, design.stack.thickness_mm)


def build_horns(spec: HornSpec) -> HornSet:
    return HornSet(tuple(build_horn(spec, j) for j in JOINTS) + (build_coupon(spec),))


def render_horns(design) -> HornSet:
    """The four horns and the coupon of a design; DesignError if a check fails."""
    from chelonia.errors import DesignError

    try:
        return build_horns(horn_spec_of(design))
    except HornError as e:
        raise DesignError(f"servo: {e}") from None
