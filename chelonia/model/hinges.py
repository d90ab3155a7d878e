"""How a flexure hinge folds: the rigid transform that carries a panel from the flat sheet to its
folded place, read from the hinge's record (laminate.features.Hinge: its line, gap, angle and way).

The polyester film is the laminate's neutral layer and does not stretch: across the hinge's gap it
bends on a circular arc of the gap's length, tangent to the panels on both sides. A point of the
moving panel keeps its distance along the film from the gap's edge and its offset from the film.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from laminate.features import Hinge, fold_depth_mm, fold_gap_mm, fold_hinge

if TYPE_CHECKING:
    from chelonia.model.spec import CrawlerDesign


def hinge_gap_mm(d: "CrawlerDesign", fold_deg: float, folds: str = "down") -> float:
    """The gap a design's hinge of that fold gets: what the fold needs, at least hinge.width_mm."""
    return max(d.hinge.width_mm, fold_gap_mm(d.stack_model(), fold_deg, folds))


def design_hinge(d: "CrawlerDesign", a, b, fold_deg: float, label: str, folds: str = "down") -> Hinge:
    """A hinge record of the design (moving side on the left of a -> b), its gap from hinge_gap_mm."""
    return fold_hinge(d.stack_model(), a, b, fold_deg, d.hinge.width_mm, label, folds)


def fold_angle_deg(h: Hinge) -> float:
    """The record's fold as the fold model turns it: + folds the moving panel up, - down."""
    return h.fold_deg if h.folds == "up" else -h.fold_deg


def film_height_mm(d: "CrawlerDesign") -> float:
    """The film's mid-plane above the laminate's underside (the down fold's depth, laminate.features)."""
    return fold_depth_mm(d.stack_model(), "down")


def hinge_fold(a, b, toward, gap_mm: float, film_z_mm: float, angle_deg: float) -> np.ndarray:
    """4x4 transform of the panel on the `toward` side of the hinge line a-b (plan points, mm) when
    the hinge folds by angle_deg about it (+ up, - down); film_z_mm is the film's height in the flat
    sheet. Flat points are (x, y, z) with z the height."""
    a, b, toward = (np.asarray(p, dtype=float)[:2] for p in (a, b, toward))
    u = (b - a) / np.linalg.norm(b - a)
    n = np.array([-u[1], u[0]])
    if np.dot(toward - a, n) < 0:
        n = -n
    th = math.radians(angle_deg)
    g = gap_mm
    r_sin, r_cos = (g * math.sin(th) / th, g * (1.0 - math.cos(th)) / th) if abs(th) > 1e-12 else (g, 0.0)
    e_s, e_z = -g / 2.0 + r_sin, film_z_mm + r_cos  # where the arc ends, in (s, z)
    c, s = math.cos(th), math.sin(th)
    # flat (t, s, z) -> folded: t kept; (s, z) -> E + R(th) (s - g/2, z - z_f)
    basis = np.eye(4)
    basis[:2, 0], basis[:2, 1], basis[:2, 3] = u, n, a  # (t, s, z, 1) -> (x, y, z, 1)
    local = np.array(
        [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, c, -s, e_s - c * g / 2.0 + s * film_z_mm],
            [0.0, s, c, e_z - s * g / 2.0 - c * film_z_mm],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    return basis @ local @ np.linalg.inv(basis)


def moving_side(h: Hinge) -> tuple[float, float]:
    """A plan point on the record's moving side: one mm to the left of a."""
    (ax, ay), (tx, ty) = h.a, h.axis
    return (ax - ty, ay + tx)


def record_fold(h: Hinge, film_z_mm: float) -> np.ndarray:
    """4x4 transform of a hinge record's moving side, folded by its own angle over its own gap."""
    return hinge_fold(h.a, h.b, moving_side(h), h.width_mm, film_z_mm, fold_angle_deg(h))


def folded_section(h: Hinge, film_z_mm: float, s_mm: float, z_mm: float) -> tuple[float, float]:
    """Where a point of a hinge's moving panel goes, in the section across the hinge: s_mm from the
    hinge line into the panel and z_mm above the laminate's underside, flat -> folded (the distance
    from the hinge line along the moving side's normal, and the height)."""
    m = hinge_fold((0.0, 0.0), (1.0, 0.0), (0.0, 1.0), h.width_mm, film_z_mm, fold_angle_deg(h))
    p = m @ np.array([0.0, s_mm, z_mm, 1.0])
    return float(p[1]), float(p[2])


def film_arc(
    gap_mm: float, film_z_mm: float, angle_deg: float, thickness_mm: float, overlap_mm: float, segments: int = 12
) -> np.ndarray:
    """The bent film across the gap as a closed (s, z) outline (K, 2): the arc of the gap's length and
    overlap_mm straight into each panel, thickness_mm thick (segments >= 2)."""
    th = math.radians(angle_deg)
    g = gap_mm
    pts = []
    for k in range(segments + 1):
        f = k / segments * th
        if abs(th) > 1e-12:
            s, z = -g / 2.0 + g * math.sin(f) / th, film_z_mm + g * (1.0 - math.cos(f)) / th
        else:
            s, z = -g / 2.0 + g * k / segments, film_z_mm
        pts.append((s, z, f))
    start = (-g / 2.0 - overlap_mm, film_z_mm, 0.0)
    end_s, end_z, _ = pts[-1]
    end = (end_s + overlap_mm * math.cos(th), end_z + overlap_mm * math.sin(th), th)
    line = [start, *pts[1:-1], end]  # no vertex on the panels' faces, where booleans would leave slivers
    h = thickness_mm / 2.0
    upper = [(s - h * math.sin(f), z + h * math.cos(f)) for s, z, f in line]
    lower = [(s + h * math.sin(f), z - h * math.cos(f)) for s, z, f in line]
    return np.array(upper + lower[::-1])
