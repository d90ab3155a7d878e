"""The crawler as DEM meshes, from the simulator's Morphology (mm -> m): the hull (belly plate, apex
flap, hull edges) in the body frame, both fins placed by their joint angles, the centre of mass, and
a first estimate of the ground's stiffness against each of the body's six coordinates.

Body frame as learning.sim.morphology: origin at the centre of the belly's underside, x forward, y
left, z up. The hull edges are the belly outline raised as walls to the base servos' height (the
servos and the payload stand on the plate, so a body sunk that deep meets grains along its sides);
the apex flap is the simulator's rectangle turned up about its hinge. The right limb mirrors the
left (y -> -y) at its own joint angles."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from shapely.geometry import Polygon

from learning.dem.geometry import sheet
from learning.dem.strokes import G, Limb
from learning.sim.crawler import raster
from learning.sim.morphology import Morphology

MM = 1e-3
MIRROR = np.diag([1.0, -1.0, 1.0])


def strip(a: np.ndarray, b: np.ndarray, height: float, max_edge: float) -> np.ndarray:
    """Triangles (T, 3, 3) of a vertical wall from z = 0 to `height` over the segment a -> b (2,),
    cut into panels no longer than max_edge."""
    n = max(int(np.ceil(np.linalg.norm(np.subtract(b, a)) / max_edge)), 1)
    s = np.linspace(0.0, 1.0, n + 1)
    xy = np.outer(1 - s, a) + np.outer(s, b)
    lo = np.column_stack([xy, np.zeros(n + 1)])
    hi = np.column_stack([xy, np.full(n + 1, height)])
    return np.concatenate([np.stack([lo[:-1], lo[1:], hi[1:]], axis=1), np.stack([lo[:-1], hi[1:], hi[:-1]], axis=1)])


@dataclass(frozen=True)
class BodyMesh:
    """The crawler's meshes and numbers (m, kg): hull triangles in the body frame, the fin's in its
    own frame, the limb, the centre of mass and the belly's area moments."""

    hull: np.ndarray  # (T, 3, 3) body frame
    fin: np.ndarray  # (F, 3, 3) fin frame (flat, z = 0)
    fin_outline: np.ndarray  # (P, 3) fin frame: the outline's points
    limb: Limb
    com: np.ndarray  # (3,) body frame
    mass_kg: float
    belly_area: float  # m^2
    belly_inertia: np.ndarray  # (3,) m^4: second moments of the belly about the centre of mass, x, y, polar
    limb_up: float = 0.0  # rad: the fin joint's upper limit (fins lifted out of the bed)
    belly: np.ndarray | None = None  # (P, 2) m: the belly's outline (default: the hull's footprint)

    def fin_pose(self, q_fin: float, q_base: float, side: str) -> tuple[np.ndarray, np.ndarray]:
        """(A, b): a fin-frame point p is at A p + b in the body frame, for side "left" or "right"."""
        place = lambda p: self.limb.place(p, q_fin, q_base)  # noqa: E731
        b = place(np.zeros((1, 3)))[0]
        A = (place(np.eye(3)) - b).T
        if side == "right":
            return MIRROR @ A, MIRROR @ b
        return A, b

    def fins_lowest(self, q: np.ndarray) -> float:
        """The lowest fin point (m, body frame) at joint angles q (4,) (learning.sim.morphology.JOINTS)."""
        lows = []
        for side, (qf, qb) in (("left", (q[0], q[2])), ("right", (q[1], q[3]))):
            A, b = self.fin_pose(qf, qb, side)
            lows.append(float((self.fin_outline @ A.T + b)[:, 2].min()))
        return min(lows)

    @property
    def weight(self) -> float:
        return self.mass_kg * G

    @property
    def length(self) -> float:
        """The moment rows' length scale: the belly's radius of gyration (m)."""
        return float(np.sqrt(self.belly_inertia[2] / self.belly_area))


def centre_of_mass(m: Morphology) -> np.ndarray:
    """Above the belly's area centroid at half the base servos' height (body frame, m): assumed, the
    mass budget (chelonia.morphology.mass_budget) being plate and payload on the plate and four
    servos at shoulder height, with no finer breakdown in the Morphology."""
    c = Polygon(np.asarray(m.belly_mm) * MM).centroid
    return np.array([c.x, c.y, 0.5 * m.shoulder_mm[2] * MM])


def body_mesh(m: Morphology, max_edge: float, fin_edge: float | None = None) -> BodyMesh:
    """The crawler of morphology m meshed with triangle edges of about max_edge (hull) and fin_edge
    (fins; default max_edge), m."""
    belly = Polygon(np.asarray(m.belly_mm) * MM)
    flat = sheet(belly, max_edge)
    wall = m.shoulder_mm[2] * MM
    ring = np.asarray(belly.exterior.coords)
    edges = np.concatenate([strip(a, b, wall, max_edge) for a, b in zip(ring[:-1], ring[1:])])
    hinge, L, W, th = m.apex_hinge_x_mm * MM, m.apex_length_mm * MM, m.apex_width_mm * MM, np.radians(m.apex_upturn_deg)
    flap = sheet(Polygon([(0, -W / 2), (L, -W / 2), (L, W / 2), (0, W / 2)]), max_edge)
    u = flap[..., 0]
    flap = np.stack([hinge + u * np.cos(th), flap[..., 1], u * np.sin(th)], axis=-1)
    fin_poly = Polygon(np.asarray(m.fin_mm) * MM)
    fin = sheet(fin_poly, fin_edge or max_edge)
    outline = np.column_stack([np.asarray(fin_poly.exterior.coords)[:-1], np.zeros(len(fin_poly.exterior.coords) - 1)])
    com = centre_of_mass(m)
    xy = np.asarray(belly.exterior.coords)[:-1]
    inertia = area_moments(xy, com[:2])
    return BodyMesh(np.concatenate([flat, flap, edges]), fin, outline, Limb.of(m), com, m.mass_kg, belly.area, inertia,
                    float(m.limits_rad[0][1]), xy)


def area_moments(xy: np.ndarray, about: np.ndarray) -> np.ndarray:
    """(Ixx = int y^2, Iyy = int x^2, polar) m^4 of the polygon xy (P, 2) about the point `about`
    (Green's theorem)."""
    p = np.asarray(xy, dtype=float) - np.asarray(about, dtype=float)
    x0, y0 = p[:, 0], p[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    cross = x0 * y1 - x1 * y0
    ixx = abs(np.sum((y0 * y0 + y0 * y1 + y1 * y1) * cross) / 12.0)
    iyy = abs(np.sum((x0 * x0 + x0 * x1 + x1 * x1) * cross) / 12.0)
    return np.array([ixx, iyy, ixx + iyy])


def ground_stiffness(body: BodyMesh, zeta_n_cm3: float, friction: float, grain_m: float) -> np.ndarray:
    """A first estimate of the ground's stiffness (6, 6) against the centre of mass's increment
    u = (dc, w) (N/m, N, N m/rad): the belly's area elements on a Winkler ground of RFT's depth law
    sigma = zeta |z| (Li, Zhang & Goldman, Science 339:1408, 2013) and on Coulomb friction mu W built
    up over one grain diameter (the simulator's regulariser eps ~ a grain, learning.sim.crawler):
    K = sum_i a_i B_i^T diag(k_h, k_h, zeta) B_i, B_i = [I | -[r_i]x] the element's displacement per
    increment, r_i from the centre of mass, k_h = mu W / (d A). (A plate pressed one coarse grain
    into the DEM bed carries ~50 W, the same zeta A d: RFT's modulus is the DEM's too.)"""
    outline = body.belly if body.belly is not None else _footprint(body.hull)
    pts, areas, _ = raster(Polygon(outline), 12, 8)
    r = np.column_stack([pts, np.zeros(len(pts))]) - body.com
    k = np.array([friction * body.weight / (grain_m * areas.sum())] * 2 + [zeta_n_cm3 * 1e6])
    K = np.zeros((6, 6))
    for ri, ai in zip(r, areas):
        B = np.hstack([np.eye(3), -_cross(ri)])
        K += ai * B.T @ (k[:, None] * B)
    return K


def _cross(r: np.ndarray) -> np.ndarray:
    """[r]x: the matrix of r x ."""
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def _footprint(tri: np.ndarray) -> np.ndarray:
    lo, hi = tri[..., :2].reshape(-1, 2).min(0), tri[..., :2].reshape(-1, 2).max(0)
    return np.array([lo, (hi[0], lo[1]), hi, (lo[0], hi[1])])
