"""The folded robot in 3-D: every laminate part folded along its hinge records, each by its own angle,
way and gap (chelonia.model.hinges): the apex flap, the arm walls with their lock tabs and the arms' end
flaps with the slots the tabs pass through. The servos placed by the holes the laminate has for
them, the printed horns on their outputs and the links and fins on the horns. Body frame, mm, base
angles 0, fin joints at 0; the left limb is built and the right one is its mirror image.

Nothing here reads the simulator's numbers except the fin's attitude (the morphology's fin_frame,
so a fin pitched on its mount follows): shoulder and fin joint come from the laminate's holes, the
hinge folds and the parts' own dimensions, which is what tests/test_fold.py holds the morphology to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
import trimesh
from manifold3d import CrossSection, Manifold, OpType
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from chelonia.model import plan as planview
from chelonia.model.body import arm_plan, body_plan, fin_mount_plate
from chelonia.model.spec import CrawlerDesign
from chelonia.model.hinges import film_arc, film_height_mm, fold_angle_deg, record_fold
from fins.sheet import fin_part
from hardware.horns import JOINT_HAND, JOINTS, HornSet, engagement_mm, flange_outline, mesh_of
from hardware.links import link_pattern
from laminate.features import Hinge
from laminate.sheet import Part

ARC_OVERLAP_MM = 0.3  # the film model reaches this far into the panels it joins
HORN_SEGMENTS = 48
MIRROR_Y = np.diag([1.0, -1.0, 1.0, 1.0])
PREVIEW_TOLERANCE_MM = 0.5


@dataclass(frozen=True)
class FoldedPart:
    name: str
    kind: str  # laminate, servo, horn, fin
    mesh: trimesh.Trimesh  # body frame, mm
    preview: trimesh.Trimesh | None = None  # a few faces for pictures: outlines without their holes

    def mirrored(self) -> "FoldedPart":
        """The right-hand twin of a left part."""
        flip = lambda m: None if m is None else m.copy().apply_transform(MIRROR_Y)
        return FoldedPart(self.name.replace("left", "right"), self.kind, flip(self.mesh), flip(self.preview))


@dataclass(frozen=True)
class LimbJoints:
    """The left limb's joints as the folded parts put them (body frame, mm)."""

    shoulder_mm: np.ndarray  # base servo shaft axis at the arm's underside
    base_axis: np.ndarray  # unit, along the base servo's shaft (out of the servo)
    fin_joint_mm: np.ndarray  # fin servo shaft axis in the fin's mid-plane
    fin_axis: np.ndarray  # unit, along the fin servo's shaft
    fin_frame: np.ndarray  # 3x3, columns: the fin's span, chord, normal


@dataclass(frozen=True)
class FoldModel:
    parts: tuple[FoldedPart, ...]
    joints: LimbJoints
    pins: dict[str, tuple[np.ndarray, np.ndarray]]  # joint -> (index pin tip centre, index hole centre)

    def scene(self) -> trimesh.Scene:
        return trimesh.Scene({p.name: p.mesh for p in self.parts})


def _affine(m: np.ndarray) -> np.ndarray:
    return np.asarray(m, dtype=float)[:3, :4]


def _apply(m: np.ndarray, p) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    return p @ m[:3, :3].T + m[:3, 3]


def slab(poly: Polygon, z0: float, thickness: float) -> Manifold:
    """A polygon with holes extruded from z0 up by thickness."""
    poly = orient(poly, sign=1.0)
    rings = [np.asarray(poly.exterior.coords)[:-1]] + [np.asarray(r.coords)[:-1] for r in poly.interiors]
    return CrossSection(rings).extrude(thickness).translate((0.0, 0.0, z0))


def panels(part: Part) -> list[Polygon]:
    """The rigid panels of a part: its bottom board, cut apart by the hinges."""
    geom = part.laminate.layers[0]
    return [g for g in getattr(geom, "geoms", [geom]) if isinstance(g, Polygon) and g.area > 1.0]


def folded_laminate(
    d: CrawlerDesign, part: Part, z0: float
) -> tuple[Manifold, dict[str, np.ndarray], list[tuple[Polygon, np.ndarray]]]:
    """The part folded about its hinges as their records say, in its own frame lifted to z0: each
    hinge turns the panels on its moving side (left of a -> b) by its own angle over its own gap; the
    panels on no hinge's moving side stay put. One solid (panels joined by the bent film), each
    hinge's transform of the panels it moves, by the hinge's label, and each panel with its transform."""
    lam = d.stack.thickness_mm
    z_f = z0 + film_height_mm(d)
    pieces = panels(part)
    turned: dict[int, np.ndarray] = {}
    moves: dict[str, np.ndarray] = {}
    films = []
    for h in part.hinges:
        strip = h.strip()
        moving = [p for p in pieces if p.distance(strip) < 1e-3 and _on_moving_side(h, p)]
        if not moving:
            continue
        m = record_fold(h, z_f)
        moves[h.label] = m
        for p in moving:
            if id(p) in turned:
                raise ValueError(f"{part.name}: a panel on the moving side of two hinges ({h.label})")
            turned[id(p)] = m
        films.append(film_solid(h, z_f, d, part.outline, moving))
    placed = [(p, turned.get(id(p), np.eye(4))) for p in pieces]
    solids = [slab(p, z0, lam).transform(_affine(m)) for p, m in placed] + films
    return Manifold.batch_boolean(solids, OpType.Add), moves, placed


def _on_moving_side(h: Hinge, panel: Polygon) -> bool:
    p = panel.representative_point()
    (ax, ay), (tx, ty) = h.a, h.axis
    return (p.x - ax) * -ty + (p.y - ay) * tx > 0.0


def preview(
    placed: list[tuple[Polygon, np.ndarray]], z0: float, thickness: float, m: np.ndarray | None = None
) -> trimesh.Trimesh:
    """Panels as plain slabs (outer outline, simplified, no holes), each at its transform (then m)."""
    meshes = []
    for poly, t in placed:
        slab_ = trimesh.creation.extrude_polygon(Polygon(poly.exterior).simplify(PREVIEW_TOLERANCE_MM), thickness)
        slab_.apply_translation((0.0, 0.0, z0)).apply_transform(t if m is None else m @ t)
        meshes.append(slab_)
    return trimesh.util.concatenate(meshes)


def film_solid(h: Hinge, z_f: float, d: CrawlerDesign, extent: Polygon, moving: list[Polygon]) -> Manifold:
    """The bent film of hinge h where it joins the part to the panels it moves, as a solid."""
    a = np.asarray(h.a, dtype=float)
    u = np.asarray(h.axis)
    n = np.array([-u[1], u[0]])  # toward the moving side
    strip = h.strip()
    joined = shapely.get_coordinates(extent.intersection(strip))
    edge = shapely.get_coordinates(shapely.union_all(moving).intersection(strip.buffer(1e-3)))
    t, t_edge = (joined - a) @ u, (edge - a) @ u
    # ends inside the panels' ends
    t0 = max(float(t.min()), float(t_edge.min())) + ARC_OVERLAP_MM
    t1 = min(float(t.max()), float(t_edge.max())) - ARC_OVERLAP_MM
    outline = orient(
        Polygon(film_arc(h.width_mm, z_f, fold_angle_deg(h), d.stack.flexible_mm, ARC_OVERLAP_MM)), sign=1.0
    )
    sheet = CrossSection([np.asarray(outline.exterior.coords)[:-1]]).extrude(t1 - t0)  # (s, z), along t
    place = np.eye(4)
    place[:3, 0] = (n[0], n[1], 0.0)
    place[:3, 1] = (0.0, 0.0, 1.0)
    place[:3, 2] = (u[0], u[1], 0.0)
    place[:3, 3] = (a[0] + u[0] * t0, a[1] + u[1] * t0, 0.0)
    return sheet.transform(_affine(place))


def locate(circles, pattern, diameter: float) -> np.ndarray:
    """Where a hole pattern sits among a part's circles: the offset that puts every pattern hole on
    a circle of that diameter (ValueError if none does)."""
    pool = np.array([(c.x, c.y) for c in circles if abs(c.d - diameter) < 1e-6])
    pattern = np.asarray(pattern, dtype=float)
    for anchor in pool:
        shift = anchor - pattern[0]
        if all(np.min(np.linalg.norm(pool - (q + shift), axis=1)) < 1e-6 for q in pattern):
            return shift
    raise ValueError(f"no {len(pattern)}-hole pattern of Ø{diameter:g} among the part's holes")


def index_hole(part: Part, d_hole: float) -> np.ndarray:
    (c,) = [c for c in part.circles if abs(c.d - d_hole) < 1e-6]
    return np.array([c.x, c.y])


def servo_solid(d: CrawlerDesign) -> Manifold:
    """A servo in its own frame (shaft on the z axis, mounting face at z = 0, case along +x): the
    case box and, from its top (less a little, so they join) to the output face, the stock horn
    (or output boss)."""
    s = planview.servo_of(d)
    length, width, height = s.case_mm
    case = Manifold.cube((length, width, height)).translate((s.case_x_mm[0], -width / 2.0, 0.0))
    low = min(height, s.output_face_mm - s.horn_thickness_mm) - 0.1
    horn = Manifold.cylinder(s.output_face_mm - low, s.horn_diameter_mm / 2.0, -1.0, HORN_SEGMENTS).translate(
        (0, 0, low)
    )
    return case + horn


def frame(origin, x_axis, z_axis) -> np.ndarray:
    """4x4 placing a local frame: its x and z axes (unit) at origin; y = z x x."""
    x, z = np.asarray(x_axis, dtype=float), np.asarray(z_axis, dtype=float)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, np.cross(z, x), z, origin
    return m


def _mesh(solid: Manifold, m: np.ndarray | None = None) -> trimesh.Trimesh:
    return mesh_of(solid if m is None else solid.transform(_affine(m)))


def fold_model(d: CrawlerDesign, horns: HornSet, fin_frame) -> FoldModel:
    """The folded robot; fin_frame (3x3 columns, the morphology's) sets the fin's attitude."""
    s = planview.servo_of(d)
    spec = planview.horn_spec_of(d)
    lam = d.stack.thickness_mm
    link = link_pattern(s)
    servo = servo_solid(d)
    out: list[FoldedPart] = []
    # body plate, apex flap folded up; base servo where the plate's holes put it
    plate = body_plan(d).cut(d)
    body, _, placed = folded_laminate(d, plate, 0.0)
    out.append(FoldedPart("body", "laminate", _mesh(body), preview(placed, 0.0, lam)))
    sx, sy = locate([c for c in plate.circles if c.y > 0], [(hy, -hx) for hx, hy in s.mount_holes], s.mount_hole_mm)
    base = frame((sx, sy, lam), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0))
    horn_z = lam + s.output_face_mm - engagement_mm(spec)
    base_horn = frame((sx, sy, horn_z), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    z_link = horn_z + spec.plate_mm
    # arm: its frame (x outward, y forward) laid on the base horn's link face
    arm_part = arm_plan(d, "left").cut(d)
    arm_solid, moves, arm_placed = folded_laminate(d, arm_part, 0.0)
    to_body = np.array([[0.0, 1.0, 0.0, sx], [1.0, 0.0, 0.0, sy], [0.0, 0.0, 1.0, z_link], [0.0, 0.0, 0.0, 1.0]])
    out.append(FoldedPart("arm-left", "laminate", _mesh(arm_solid, to_body), preview(arm_placed, 0.0, lam, to_body)))
    # fin servo on the front wall's outer face, where the wall's holes put it
    w = d.arm.width_mm
    wall = moves["front wall"]
    wx, wy = locate(
        [c for c in arm_part.circles if c.y > w / 2.0], [(-hx, hy) for hx, hy in s.mount_holes], s.mount_hole_mm
    )
    m = to_body @ wall
    fin_origin = _apply(m, (wx, wy, lam))
    fin_axis = m[:3, :3] @ np.array([0.0, 0.0, 1.0])
    fin_servo = frame(fin_origin, m[:3, :3] @ np.array([-1.0, 0.0, 0.0]), fin_axis)
    joint = fin_origin + fin_axis * (s.output_face_mm - engagement_mm(spec) + spec.plate_mm + 1.5 * lam)
    # the fin's attitude from the morphology; the mount plate lies on the horn, its span the fin's
    F = np.asarray(fin_frame, dtype=float)
    span = F[:, 0] - np.dot(F[:, 0], fin_axis) * fin_axis
    plate_frame = frame(joint, span / np.linalg.norm(span), -fin_axis)
    mount = fin_mount_plate(d, "left")
    mount_panels = panels(mount)
    out.append(
        FoldedPart(
            "fin-mount-left",
            "laminate",
            _mesh(Manifold.batch_boolean([slab(p, lam / 2.0, lam) for p in mount_panels], OpType.Add), plate_frame),
            preview([(p, plate_frame) for p in mount_panels], lam / 2.0, lam),
        )
    )
    fin_place = np.eye(4)
    fin_place[:3, :3], fin_place[:3, 3] = F, joint
    fin_panels = panels(fin_part(d.fin_outline(), d.stack_model(), "fin-left", ""))
    out.append(
        FoldedPart(
            "fin-left",
            "fin",
            _mesh(Manifold.batch_boolean([slab(p, -lam / 2.0, lam) for p in fin_panels], OpType.Add), fin_place),
            preview([(p, fin_place) for p in fin_panels], -lam / 2.0, lam),
        )
    )
    link_dir = plate_frame[:3, :3] @ np.array([0.0, -1.0, 0.0])  # the plate's link runs along its -y (body.py)
    fin_horn = frame(joint - fin_axis * (spec.plate_mm + 1.5 * lam), link_dir, fin_axis)
    # servos and horns
    solids = {h.joint: h.solid for h in horns.parts if h.joint in JOINTS}
    flange = {j: [(flange_outline(spec, link.handed(JOINT_HAND[j])), np.eye(4))] for j in ("base_left", "fin_left")}
    out += [
        FoldedPart("servo-base_left", "servo", _mesh(servo, base)),
        FoldedPart("servo-fin_left", "servo", _mesh(servo, fin_servo)),
        FoldedPart(
            "horn-base_left",
            "horn",
            _mesh(solids["base_left"], base_horn),
            preview(flange["base_left"], 0.0, spec.plate_mm, base_horn),
        ),
        FoldedPart(
            "horn-fin_left",
            "horn",
            _mesh(solids["fin_left"], fin_horn),
            preview(flange["fin_left"], 0.0, spec.plate_mm, fin_horn),
        ),
    ]
    pins = {
        "base_left": (
            _pin(horns, "base_left", base_horn, spec.plate_mm),
            _apply(to_body, (*index_hole(arm_part, link.index_hole_mm), 0.0)),
        ),
        "fin_left": (
            _pin(horns, "fin_left", fin_horn, spec.plate_mm),
            _apply(plate_frame, (*index_hole(mount, link.index_hole_mm), 1.5 * lam)),
        ),
    }
    right = [p.mirrored() for p in out if "left" in p.name]
    joints = LimbJoints(np.array([sx, sy, z_link]), np.array([0.0, 0.0, 1.0]), joint, fin_axis, F)
    return FoldModel(tuple(out + right), joints, pins)


def _pin(horns: HornSet, joint: str, place: np.ndarray, plate_mm: float) -> np.ndarray:
    """Where a horn's index pin stands on its link face, in the body frame."""
    part = next(h for h in horns.parts if h.joint == joint)
    return _apply(place, (*part.index_mm, plate_mm))
