"""Design loads: what the fin and arm ask of their servos and of the fin's rivets.

The load case (stated in BUILD.md): the robot resting on the lab bed's surface (sinkage left out),
each fin at its neutral angle, swept through the bed. The medium is close-packed poppy seeds, the
stiffer state of the study's lab bed, with resistive force theory's measured coefficients (Li, Zhang
& Goldman, Science 2013, Table S2, as learning.sim.rft.POPPY_CP holds them):
- base joint: the fin plate moved normal to itself, a vertical plate swept horizontally,
  alpha_x(beta = 90°, gamma = 0) = C11 cos 180° + C01 + C-11 cos(-180°) = 0.107 N/cm³;
- fin joint: the plate moved in its own plane (the fin joint turns it in its plane), the edgewise
  coefficient of Treers, Cao & Stuart (RA-L 2021), alpha_x(0, 0) = C11 + C01 + C-11 = 0.065 N/cm³,
  plus the fin's weight on its lever.
Stress on an element at depth |z|: alpha |z| (RFT). A servo passes when the load is at most 1/5 of
its stall torque (ROBOTIS e-manual, XL-320 and AX-12A: "stable motions are possible with robots
designed for loads with 1/5 or less of the stall torque").

Fin rivets: the fin's drag presses it on the fin-mount plate, which it pries about the plate's outer
edge; the rivets carry the prying moment in tension, the one farthest from the edge most. The
allowed force per rivet is what ROBOTIS's own XL-320 horn joint asks of each of its four OLLO rivets
at the design torque: 0.39 N·m / 5 over 4 rivets at r = 6 mm (XL-320 drawing) = 3.25 N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon

from fins import mount
from learning.sim import rft
from learning.sim.kinematics import fin_points, limb_frames
from learning.sim.morphology import Morphology

ALPHA_SWEEP_N_CM3 = float(rft.alpha(math.pi / 2, 0.0, rft.POPPY_CP)[0])  # poppy CP, alpha_x(90°, 0°)
ALPHA_EDGEWISE_N_CM3 = float(rft.alpha(0.0, 0.0, rft.POPPY_CP)[0])  # poppy CP, alpha_x(0°, 0°)
DESIGN_FRACTION = 0.2  # ROBOTIS: design loads at <= 1/5 of stall torque
RIVET_FORCE_N = 0.39 / 5.0 / (4 * 0.006)  # XL-320 horn rivet at the design torque
G = 9.81
CELL_MM = 1.0  # fin raster for the load integrals


@dataclass(frozen=True)
class Loads:
    depth_mm: float  # deepest fin point below the surface in the load case
    drag_n: float  # the fin's drag when swept normal to itself
    base_nm: float  # torque the base servo needs
    fin_nm: float  # torque the fin servo needs (edgewise drag and weight)
    rivet_n: tuple[float, ...]  # the most loaded fin rivet's tension, for 2..MAX_RIVETS rivets
    reach_mm: float  # deepest fin point below the surface anywhere in the fin joint's range, the body resting


def _fin_only(q_fin) -> np.ndarray:
    """Joint angles (F, 4) with the left fin joint at q_fin (F,) and the base joints at 0 (the load case)."""
    q = np.zeros((len(q_fin), 4))
    q[:, 0] = q_fin
    return q


def fin_elements(fin_mm) -> tuple[np.ndarray, np.ndarray]:
    """Centres (E, 2) and areas (E,) of the CELL_MM grid cells whose centre is inside the fin (fin frame, mm)."""
    fin = Polygon(fin_mm)
    x0, y0, x1, y1 = fin.bounds
    gx, gy = np.meshgrid(np.arange(x0 + CELL_MM / 2, x1, CELL_MM), np.arange(y0 + CELL_MM / 2, y1, CELL_MM))
    inside = shapely.contains_xy(fin, gx, gy)
    pts = np.column_stack([gx[inside], gy[inside]])
    return pts, np.full(len(pts), CELL_MM * CELL_MM)


def prying_tension(force_n: float, centre_x_mm: float, rivet_x: list[float]) -> float:
    """The most loaded rivet's tension when a plate pushed by force_n at centre_x_mm pries about the
    mount's outer edge (EDGE_X_MM past the last rivet) and its rivets resist in proportion to their
    distance from that edge."""
    edge = rivet_x[-1] + mount.EDGE_X_MM
    lever = max(centre_x_mm - edge, 0.0)
    arms = np.array([edge - x for x in rivet_x])
    return force_n * lever * arms.max() / float(np.sum(arms**2)) + force_n / len(rivet_x)


def design_loads(m: Morphology, fin_areal_g_mm2: float) -> Loads:
    """The left limb's loads in the load case above (the right one mirrors it)."""
    pts, area = fin_elements(m.fin_mm)
    lo, hi = m.limits_rad[0]
    reach = float(-fin_points(m, _fin_only(np.linspace(lo, hi, 9)), pts)[..., 2].min())
    p = fin_points(m, _fin_only([m.neutral_rad[0]]), pts)[0]  # the fin at its neutral angle, body frame, mm
    frame = limb_frames(m, m.neutral_rad[0], 0.0)
    local = p - np.asarray(m.shoulder_mm) - frame.joint_mm[0]  # fin points about the fin joint, mm
    depth_cm = np.clip(-p[:, 2], 0.0, None) / 10.0
    area_cm2 = area / 100.0
    sweep = ALPHA_SWEEP_N_CM3 * depth_cm * area_cm2  # N per element, normal to the plate
    base = float(np.sum(sweep * np.abs(p[:, 1] - m.shoulder_mm[1]))) / 1000.0
    rho = np.linalg.norm(np.cross(local, frame.fin_axis[0]), axis=1)
    edge = float(np.sum(ALPHA_EDGEWISE_N_CM3 * depth_cm * area_cm2 * rho)) / 1000.0
    weight = fin_areal_g_mm2 * float(area.sum()) / 1000.0 * G  # N
    horizontal = np.hypot(local[:, 0], local[:, 1])  # lever of the weight about the (horizontal) fin axis
    lever = float(np.sum(area * horizontal) / area.sum()) / 1000.0
    drag = float(sweep.sum())
    centre = float(np.sum(sweep * pts[:, 0]) / drag) if drag > 0 else 0.0
    rivets = tuple(
        prying_tension(drag, centre, [x for x, _ in mount.rivets(n)]) for n in range(2, mount.MAX_RIVETS + 1)
    )
    return Loads(float(depth_cm.max() * 10.0), drag, base, edge + weight * lever, rivets, max(reach, 0.0))


def fin_rivets_needed(loads: Loads) -> int | None:
    """The fewest fin rivets whose most loaded one stays within RIVET_FORCE_N (None if no count does)."""
    for n, t in zip(range(2, mount.MAX_RIVETS + 1), loads.rivet_n):
        if t <= RIVET_FORCE_N:
            return n
    return None
