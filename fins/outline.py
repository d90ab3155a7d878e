"""A fin outline in the fin frame and the numbers derived from it."""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from shapely.geometry import LineString, Polygon
from shapely.geometry.polygon import orient

from fins import mount


@dataclass(frozen=True, eq=False)
class FinOutline:
    """A fin: a simple polygon in the fin frame (root at the joint, span along +x, mm), CCW."""

    name: str
    points: np.ndarray  # (N, 2) mm, not repeating the first point

    @cached_property
    def polygon(self) -> Polygon:
        return orient(Polygon(self.points), sign=1.0)

    @property
    def area_mm2(self) -> float:
        return float(self.polygon.area)

    @property
    def centroid_mm(self) -> tuple[float, float]:
        c = self.polygon.centroid
        return (float(c.x), float(c.y))

    @property
    def span_mm(self) -> float:
        """Extent along the span, from the outline's root to its tip."""
        return float(self.points[:, 0].max() - mount.ROOT_X_MM)

    @property
    def chord_mm(self) -> float:
        """The largest chord (extent along y at one span station)."""
        x, c = self.chord_distribution(64)
        return float(c.max())

    @property
    def aspect_ratio(self) -> float:
        """span^2 / area, the usual planform aspect ratio."""
        return self.span_mm**2 / self.area_mm2

    def chord_distribution(self, n: int = 32) -> tuple[np.ndarray, np.ndarray]:
        """Chord at n stations along the span: (x (n,), chord (n,)), mm."""
        x0, x1 = mount.ROOT_X_MM, float(self.points[:, 0].max())
        xs = np.linspace(x0, x1, n + 2)[1:-1]
        lo, hi = self.polygon.bounds[1] - 1.0, self.polygon.bounds[3] + 1.0
        chords = np.array([self.polygon.intersection(LineString([(x, lo), (x, hi)])).length for x in xs])
        return xs, chords

    def summary(self) -> dict[str, float]:
        return {
            "area_mm2": round(self.area_mm2, 3),
            "span_mm": round(self.span_mm, 3),
            "chord_mm": round(self.chord_mm, 3),
            "aspect_ratio": round(self.aspect_ratio, 4),
            "centroid_x_mm": round(self.centroid_mm[0], 3),
        }


def validate_outline(poly: Polygon) -> str | None:
    """Why `poly` cannot be a fin (None if it can): simple, one piece, mount pad inside."""
    if poly.is_empty or not poly.is_valid:
        return "the outline is not a simple polygon"
    if len(poly.interiors) > 0:
        return "the outline has holes"
    if not poly.buffer(1e-6).contains(mount.mount_pad()):
        return "the mount region (rivet pad) is not inside the outline"
    return None


def traced_polygon(values: tuple[float, ...], span_mm: float) -> Polygon:
    """A stored traced outline (x, y pairs in spans, x from the root) at `span_mm`, with the rivet pad."""
    pts = np.asarray(values, dtype=float).reshape(-1, 2) * span_mm
    pts[:, 0] += mount.ROOT_X_MM
    shape = Polygon(pts).buffer(0).union(mount.mount_pad())
    return orient(shape.simplify(1e-4), sign=1.0)
