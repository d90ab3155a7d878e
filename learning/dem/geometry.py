"""Intruders and their prescribed paths: triangle meshes (ASCII STL for LIGGGHTS) and rigid motions
made of segments that LIGGGHTS's `fix move/mesh` can replay exactly (a turn about a fixed axis or a
slide at constant velocity), so the DEM and the RFT reference follow one and the same path.
Units SI (m, s, rad)."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon


@dataclass(frozen=True)
class Turn:
    """Rotation by `angle` (rad, right-hand rule about `axis`) about the fixed line through `origin`."""

    origin: tuple[float, float, float]
    axis: tuple[float, float, float]
    angle: float
    duration: float


@dataclass(frozen=True)
class Slide:
    """Translation at constant `velocity` (m/s)."""

    velocity: tuple[float, float, float]
    duration: float


Segment = Turn | Slide


def rotation_matrix(axis, angle: float) -> np.ndarray:
    """Rodrigues' rotation matrix about a unit `axis` by `angle` (rad)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


@dataclass(frozen=True)
class Path:
    """Segments played one after the other from the intruder's initial pose."""

    segments: tuple[Segment, ...]

    @property
    def duration(self) -> float:
        return float(sum(s.duration for s in self.segments))

    def boundaries(self) -> np.ndarray:
        """Start times of the segments and the end time, (S + 1,)."""
        return np.concatenate([[0.0], np.cumsum([s.duration for s in self.segments])])

    def transform(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(R, d): a point p0 of the initial pose is at R p0 + d at time t (clamped to the path)."""
        R, d = np.eye(3), np.zeros(3)
        t = float(np.clip(t, 0.0, self.duration))
        for seg, t0 in zip(self.segments, self.boundaries()[:-1]):
            if t <= t0:
                break
            frac = min((t - t0) / seg.duration, 1.0) if seg.duration > 0 else 1.0
            if isinstance(seg, Turn):
                Q = rotation_matrix(seg.axis, seg.angle * frac)
                o = np.asarray(seg.origin, dtype=float)
                R, d = Q @ R, Q @ (d - o) + o
            else:
                d = d + np.asarray(seg.velocity, dtype=float) * seg.duration * frac
        return R, d

    def points(self, p0: np.ndarray, t: float) -> np.ndarray:
        """Positions (..., 3) at time t of points p0 (..., 3) of the initial pose."""
        R, d = self.transform(t)
        return np.asarray(p0, dtype=float) @ R.T + d

    def piece(self, t0: float, t1: float) -> "Path":
        """The motion from t0 to t1 as a path of its own, for points at their positions at t0: the
        segments' parts in that span (turns about the same fixed lines, slides at the same velocity)."""
        out = []
        for seg, a, b in zip(self.segments, self.boundaries()[:-1], self.boundaries()[1:]):
            lo, hi = max(a, t0), min(b, t1)
            if hi <= lo:
                continue
            part = dataclasses.replace(seg, duration=hi - lo)
            if isinstance(seg, Turn):
                part = dataclasses.replace(part, angle=seg.angle * (hi - lo) / seg.duration)
            out.append(part)
        return Path(tuple(out))

    def shifted(self, dz: float) -> "Path":
        """The same motion with every axis moved up by dz (for an intruder moved up by dz)."""
        return Path(tuple(Turn((s.origin[0], s.origin[1], s.origin[2] + dz), s.axis, s.angle, s.duration)
                          if isinstance(s, Turn) else s for s in self.segments))


@dataclass(frozen=True)
class Pose:
    """A rigid placement of an intruder's own frame: the world point of a local point l is
    rotation @ l + origin (for a fin: its frame of span x, chord y, normal z)."""

    rotation: np.ndarray  # (3, 3)
    origin: np.ndarray  # (3,)

    @classmethod
    def of(cls, place) -> "Pose":
        """From any rigid placement function of fin-frame points (N, 3) -> world points (N, 3)."""
        o = place(np.zeros((1, 3)))[0]
        return cls((place(np.eye(3)) - o).T, o)

    def world(self, triangles: np.ndarray) -> np.ndarray:
        return np.asarray(triangles) @ self.rotation.T + self.origin

    @property
    def normal(self) -> np.ndarray:
        """The local z axis in the world."""
        return self.rotation[:, 2]


def plate_box(length: float, width: float, thickness: float) -> np.ndarray:
    """Triangles (12, 3, 3) of a closed box centred at the origin: `length` along x, `width` along y,
    `thickness` along z (a plate lying flat, its faces' normals +-z)."""
    h = np.array([length, width, thickness]) / 2.0
    corner = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    quads = ((0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3))
    return np.array([corner[list(t)] for a, b, c, e in quads for t in ((a, b, c), (a, c, e))])


def sheet(outline: Polygon, max_edge: float) -> np.ndarray:
    """Triangles (T, 3, 3) of a flat sheet (z = 0) covering `outline`: a Delaunay triangulation of its
    boundary resampled evenly at about `max_edge` and a staggered grid of interior points, triangles
    kept where their centroid is inside, so no triangle is a sliver (LIGGGHTS rejects angles below
    0.018 deg). The area is the outline's to within the resampled boundary's chords."""
    ring = outline.exterior
    n = max(int(np.ceil(ring.length / max_edge)), 3)
    boundary = np.array([ring.interpolate(s).coords[0] for s in np.linspace(0.0, ring.length, n, endpoint=False)])
    outline = Polygon(boundary)
    x0, y0, x1, y1 = outline.bounds
    rows = np.arange(y0 + max_edge / 2, y1, max_edge * np.sqrt(3) / 2)
    grid = [(x + (max_edge / 2 if k % 2 else 0.0), y) for k, y in enumerate(rows)
            for x in np.arange(x0 + max_edge / 2, x1, max_edge)]
    inner = outline.buffer(-0.5 * max_edge)
    interior = [p for p in grid if inner.contains(shapely.Point(p))]
    points = shapely.MultiPoint(np.concatenate([boundary, np.reshape(interior, (-1, 2))]))
    # GEOS returns zero-area triangles along collinear hull points: drop them with the outside ones
    tiles = [np.asarray(t.exterior.coords)[:3] for t in shapely.delaunay_triangles(points).geoms
             if t.area > 1e-6 * max_edge**2 and outline.contains(t.centroid)]
    flat = np.array(tiles)
    return np.concatenate([flat, np.zeros(flat.shape[:2] + (1,))], axis=-1)


def write_stl(path, triangles: np.ndarray, name: str = "intruder") -> None:
    """ASCII STL (LIGGGHTS reads ASCII only)."""
    lines = [f"solid {name}"]
    for t in np.asarray(triangles, dtype=float):
        n = np.cross(t[1] - t[0], t[2] - t[0])
        n = n / max(np.linalg.norm(n), 1e-300)
        lines.append(f" facet normal {n[0]:.9e} {n[1]:.9e} {n[2]:.9e}")
        lines.append("  outer loop")
        lines.extend(f"   vertex {p[0]:.9e} {p[1]:.9e} {p[2]:.9e}" for p in t)
        lines.append("  endloop")
        lines.append(" endfacet")
    lines.append(f"endsolid {name}")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def min_angle_deg(triangles: np.ndarray) -> float:
    """The smallest interior angle over all triangles (mesh quality)."""
    t = np.asarray(triangles, dtype=float)
    worst = 180.0
    for i in range(3):
        a, b, c = t[:, i], t[:, (i + 1) % 3], t[:, (i + 2) % 3]
        u, v = b - a, c - a
        cos = np.einsum("ij,ij->i", u, v) / (np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1))
        worst = min(worst, float(np.degrees(np.arccos(np.clip(cos, -1, 1))).min()))
    return worst
