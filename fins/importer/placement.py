"""From a drawing's closed contour to a fin on the mount: cleaned, turned and placed in the fin frame.

The root point goes to the start of the fin's span on the joint's axis line (x = mount.ROOT_X_MM, y = 0)
and, with a tip point, the fin is turned so the root-to-tip line runs along +x. Both points are given in
the file's own coordinates and must lie on or inside the outline, within POINT_TOL_MM. The fin's root is
cut square on the line through the root point across the span: a root edge that is not square to the
root-to-tip line may reach up to ROOT_TRIM_MM behind that line, and that sliver is trimmed off; an outline
reaching further back has its root point elsewhere and is refused. Without a root point the file's axes
are kept (x along the span) and the root is the middle of the outline's innermost edge.

A file may hold, besides the outline, background or page frames: axis-aligned rectangles that enclose
every other contour (an SVG's filled background <rect>, a border). They are dropped, outermost first,
while a contour is left inside them; any other second contour is refused.
"""
from __future__ import annotations

import math

import numpy as np
from shapely import affinity
from shapely.geometry import Point, Polygon, box
from shapely.geometry.polygon import orient
from shapely.validation import explain_validity

from fins import mount
from fins.importer.drawing import CLOSE_TOL_MM, Drawing, OutlineError, require_finite

POINT_TOL_MM = 1.0  # a root or tip point may lie this far outside the outline (picked by eye on a drawing)
ROOT_TRIM_MM = 3.0  # a root edge up to this far behind the root line is trimmed square (about 6 degrees
# off square on a 30 mm root chord); further back the root point is not on the root edge
INNER_EDGE_MM = 2.0  # without a root point: the innermost edge is the outline within this of its min x


def is_frame(loop: np.ndarray, others: list[np.ndarray]) -> bool:
    """A background or page frame: an axis-aligned rectangle (four corners, within CLOSE_TOL_MM) that
    encloses every other contour."""
    x0, y0 = loop.min(axis=0)
    x1, y1 = loop.max(axis=0)
    on_edge = np.minimum(np.minimum(abs(loop[:, 0] - x0), abs(loop[:, 0] - x1)),
                         np.minimum(abs(loop[:, 1] - y0), abs(loop[:, 1] - y1)))
    rect = box(x0, y0, x1, y1)
    return (bool(np.all(on_edge <= CLOSE_TOL_MM)) and Polygon(loop).is_valid
            and abs(Polygon(loop).area - rect.area) <= CLOSE_TOL_MM * rect.length
            and all(rect.contains(Polygon(o)) for o in others))


def fin_loops(drawing: Drawing) -> list[np.ndarray]:
    """The drawing's closed contours without background or page frames (`is_frame`), when a contour is
    left inside them: a traced outline is often drawn over a filled <rect> or inside a border."""
    loops = list(drawing.loops)
    while len(loops) > 1:
        frames = [i for i, loop in enumerate(loops) if is_frame(loop, loops[:i] + loops[i + 1:])]
        if not frames:
            break
        loops.pop(frames[0])
    return loops


def outline_polygon(drawing: Drawing, tolerance_mm: float) -> Polygon:
    """The drawing's one closed contour as a simple counter-clockwise polygon, simplified to `tolerance_mm`;
    a rectangle enclosing the other contours (a background or page frame) is not counted."""
    if not drawing.loops:
        raise OutlineError(drawing.leftover or "no closed outline in the file")
    loops = fin_loops(drawing)
    if len(loops) != 1:
        raise OutlineError(f"{len(loops)} closed contours; the file must hold the fin outline alone (a rectangle "
                           f"around all the others, a background or page frame, is ignored)")
    pts = loops[0]
    keep = np.r_[True, np.hypot(*np.diff(pts, axis=0).T) > 1e-9]
    pts = pts[keep]
    if len(pts) > 1 and np.hypot(*(pts[0] - pts[-1])) <= CLOSE_TOL_MM:
        pts = pts[:-1]
    if len(pts) < 3:
        raise OutlineError("the outline has fewer than 3 points")
    poly = Polygon(pts)
    if not poly.is_valid:
        raise OutlineError(f"the outline crosses itself ({explain_validity(poly).lower()})")
    if poly.area <= 0:
        raise OutlineError("the outline encloses no area")
    return orient(poly.simplify(tolerance_mm, preserve_topology=True), sign=1.0)


def reference_point(drawing: Drawing, poly: Polygon, point: tuple[float, float], option: str) -> np.ndarray:
    """`point` (file coordinates) in the drawing frame; refused unless on or inside the outline."""
    p = require_finite(drawing.point_mm(point), option)
    off = poly.distance(Point(p))
    if off > POINT_TOL_MM:
        raise OutlineError(f"{option} {point[0]:g},{point[1]:g} is {off:.1f} mm outside the outline (allowed "
                           f"{POINT_TOL_MM:g} mm); give it in the file's own coordinates (SVG: viewBox units, "
                           f"y down; DXF: drawing units)")
    return p


def innermost_middle(poly: Polygon) -> np.ndarray:
    pts = np.asarray(poly.exterior.coords)
    x0 = pts[:, 0].min()
    near = pts[pts[:, 0] <= x0 + INNER_EDGE_MM]
    return np.array([x0, (near[:, 1].min() + near[:, 1].max()) / 2.0])


def place(drawing: Drawing, poly: Polygon, root: tuple[float, float] | None,
          tip: tuple[float, float] | None) -> Polygon:
    """`poly` (drawing frame) in the fin frame: root point at (ROOT_X_MM, 0), root-to-tip along +x, the root
    cut square."""
    r = innermost_middle(poly) if root is None else reference_point(drawing, poly, root, "--fin-root")
    moved = affinity.translate(poly, -r[0], -r[1])
    if tip is not None:
        t = reference_point(drawing, poly, tip, "--fin-tip") - r
        if math.hypot(*t) < mount.PAD_END_X_MM - mount.ROOT_X_MM:
            raise OutlineError(f"--fin-tip is {math.hypot(*t):.1f} mm from --fin-root; the tip must be at least "
                               f"{mount.PAD_END_X_MM - mount.ROOT_X_MM:g} mm along the span")
        moved = affinity.rotate(moved, -math.degrees(math.atan2(t[1], t[0])), origin=(0.0, 0.0))
    behind = -moved.bounds[0]
    if behind > ROOT_TRIM_MM:
        raise OutlineError(f"the outline reaches {behind:.1f} mm behind its root point (up to {ROOT_TRIM_MM:g} mm "
                           f"is trimmed square); choose a root point on the innermost edge")
    if behind > 0:
        x0, y0, x1, y1 = moved.bounds
        moved = moved.intersection(box(0.0, y0 - 1.0, x1 + 1.0, y1 + 1.0))
        if moved.geom_type != "Polygon":
            raise OutlineError("trimming the root square cuts the outline in pieces; choose a root point on the "
                               "innermost edge")
    return affinity.translate(moved, mount.ROOT_X_MM, 0.0)
