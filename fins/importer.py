"""Import a traced fin outline: DXF (closed polyline or spline), SVG path, or CSV of points, in mm.

The outline is cleaned (closed, simple, counter-clockwise, simplified to a tolerance) and placed on
the mount: the `root` reference point goes to the start of the fin's span on the joint's axis line,
and, if a `tip` point is given, the fin is turned so the root-to-tip line runs along +x. Without
reference points the file's own axes are kept (x along the span) and the root is the middle of the
outline's innermost edge. Where the traced root is narrower than the rivet pad, the pad is added.
"""
from __future__ import annotations

import csv
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from shapely import affinity
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient
from shapely.validation import explain_validity

from fins import mount
from fins.outline import FinOutline, validate_outline

SPAN_RANGE_MM = (36.0, 400.0)
CLOSE_TOL_MM = 0.05


class OutlineError(ValueError):
    """A file that cannot be a fin outline; the message says why."""


# reading -------------------------------------------------------------------------------------------
def read_dxf(path: Path) -> list[np.ndarray]:
    import ezdxf
    from ezdxf import path as dxfpath

    try:
        doc = ezdxf.readfile(path)
    except (OSError, ezdxf.DXFStructureError, UnicodeDecodeError) as e:
        raise OutlineError(f"not a DXF file ({type(e).__name__})") from None
    contours, open_gaps = [], []
    for e in doc.modelspace():
        kind = e.dxftype()
        if kind not in ("LWPOLYLINE", "POLYLINE", "SPLINE", "CIRCLE", "ELLIPSE"):
            continue
        pts = np.array([(v.x, v.y) for v in dxfpath.make_path(e).flattening(0.02)], dtype=float)
        if len(pts) < 3:
            continue
        closed = bool(getattr(e, "closed", False)) or kind in ("CIRCLE",) or \
            (kind == "SPLINE" and e.closed) or np.hypot(*(pts[0] - pts[-1])) <= CLOSE_TOL_MM
        if kind == "ELLIPSE":
            closed = closed or abs((e.dxf.end_param - e.dxf.start_param) - 2 * math.pi) < 1e-9
        if not closed:
            open_gaps.append(float(np.hypot(*(pts[0] - pts[-1]))))
            continue
        contours.append(pts)
    if not contours and open_gaps:
        raise OutlineError(f"open contour: its ends are {min(open_gaps):.2f} mm apart; close the outline")
    if not contours:
        raise OutlineError("no closed polyline or spline in the DXF")
    return contours


_NUM = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
_TOKEN = re.compile(r"[MmLlHhVvCcSsQqTtZzAa]|[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def _bezier(p: list[np.ndarray], n: int = 16) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n + 1)[1:, None]
    if len(p) == 3:
        return (1 - t) ** 2 * p[0] + 2 * (1 - t) * t * p[1] + t**2 * p[2]
    return (1 - t) ** 3 * p[0] + 3 * (1 - t) ** 2 * t * p[1] + 3 * (1 - t) * t**2 * p[2] + t**3 * p[3]


def parse_svg_path(d: str) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(closed subpaths, open subpaths) of an SVG path's `d`, curves flattened, absolute coords."""
    tokens = _TOKEN.findall(d)
    closed, opened = [], []
    cur = np.zeros(2)
    start = np.zeros(2)
    pts: list[np.ndarray] = []
    last_ctrl = None
    cmd = None
    i = 0

    def nums(k: int) -> list[float]:
        nonlocal i
        vals = [float(v) for v in tokens[i:i + k]]
        if len(vals) < k or any(_NUM.fullmatch(v) is None for v in tokens[i:i + k]):
            raise OutlineError("SVG path data is malformed")
        i += k
        return vals

    while i < len(tokens):
        if re.fullmatch(r"[A-Za-z]", tokens[i]):
            cmd = tokens[i]
            i += 1
        if cmd is None:
            raise OutlineError("SVG path data is malformed")
        rel = cmd.islower()
        c = cmd.upper()
        base = cur if rel else np.zeros(2)
        if c == "Z":
            if pts:
                closed.append(np.array(pts))
            pts, cur, last_ctrl = [], start.copy(), None
            cmd = None
            continue
        if c == "M":
            if pts:
                opened.append(np.array(pts))
            cur = base + nums(2)
            start = cur.copy()
            pts = [cur.copy()]
            cmd = "l" if rel else "L"
            last_ctrl = None
            continue
        if c == "L":
            cur = base + nums(2)
            pts.append(cur.copy())
        elif c == "H":
            x = nums(1)[0]
            cur = np.array([cur[0] + x if rel else x, cur[1]])
            pts.append(cur.copy())
        elif c == "V":
            y = nums(1)[0]
            cur = np.array([cur[0], cur[1] + y if rel else y])
            pts.append(cur.copy())
        elif c in "CS":
            if c == "C":
                v = nums(6)
                c1, c2, end = base + v[0:2], base + v[2:4], base + v[4:6]
            else:
                v = nums(4)
                c1 = 2 * cur - last_ctrl if last_ctrl is not None else cur.copy()
                c2, end = base + v[0:2], base + v[2:4]
            pts.extend(_bezier([cur, c1, c2, end]))
            last_ctrl, cur = c2, end
            continue
        elif c in "QT":
            if c == "Q":
                v = nums(4)
                c1, end = base + v[0:2], base + v[2:4]
            else:
                c1 = 2 * cur - last_ctrl if last_ctrl is not None else cur.copy()
                end = base + nums(2)
            pts.extend(_bezier([cur, c1, end]))
            last_ctrl, cur = c1, end
            continue
        elif c == "A":
            v = nums(7)
            cur = base + v[5:7]  # arcs are replaced by their chord
            pts.append(cur.copy())
        last_ctrl = None
    if pts and len(pts) > 1:
        opened.append(np.array(pts))
    return closed, opened


def read_svg(path: Path) -> list[np.ndarray]:
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as e:
        raise OutlineError(f"not an SVG file ({type(e).__name__})") from None
    closed, opened = [], []
    for el in root.iter():
        tag = el.tag.rsplit("}", 1)[-1]
        if tag == "path" and el.get("d"):
            c, o = parse_svg_path(el.get("d"))
            closed += c
            opened += o
        elif tag in ("polygon", "polyline") and el.get("points"):
            vals = [float(v) for v in _NUM.findall(el.get("points"))]
            pts = np.array(vals[: len(vals) // 2 * 2]).reshape(-1, 2)
            (closed if tag == "polygon" else opened).append(pts)
    for o in opened:
        if len(o) > 2 and np.hypot(*(o[0] - o[-1])) <= CLOSE_TOL_MM:
            closed.append(o)
        elif len(o) > 1 and not closed:
            raise OutlineError(f"open contour: its ends are {np.hypot(*(o[0] - o[-1])):.2f} mm apart; "
                               f"close the path with Z")
    if not closed:
        raise OutlineError("no closed path in the SVG")
    return [np.column_stack([c[:, 0], -c[:, 1]]) for c in closed]  # SVG's y axis points down


def read_csv(path: Path) -> list[np.ndarray]:
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise OutlineError(f"cannot read CSV ({type(e).__name__})") from None
    pts = []
    for row in csv.reader(text.splitlines()):
        if not row or row[0].strip().startswith("#"):
            continue
        try:
            pts.append((float(row[0]), float(row[1])))
        except (ValueError, IndexError):
            if pts:
                raise OutlineError(f"CSV row {row!r} is not two numbers x, y") from None
    if len(pts) < 3:
        raise OutlineError("CSV needs at least 3 points x, y (mm)")
    return [np.array(pts)]


READERS = {".dxf": read_dxf, ".svg": read_svg, ".csv": read_csv}


def read_contours(path: Path) -> list[np.ndarray]:
    if not path.exists():
        raise OutlineError("no such file")
    reader = READERS.get(path.suffix.lower())
    if reader is None:
        raise OutlineError(f"unsupported file type {path.suffix or '(none)'}: use .dxf, .svg or .csv")
    return reader(path)


# cleaning and placing ------------------------------------------------------------------------------
def clean_contour(contours: list[np.ndarray], tolerance_mm: float) -> Polygon:
    if len(contours) != 1:
        raise OutlineError(f"{len(contours)} closed contours; the file must hold the fin outline alone")
    pts = contours[0]
    if np.hypot(*(pts[0] - pts[-1])) <= CLOSE_TOL_MM:
        pts = pts[:-1]
    if len(pts) < 3:
        raise OutlineError("the outline has fewer than 3 points")
    poly = Polygon(pts)
    if not poly.is_valid:
        why = explain_validity(poly)
        raise OutlineError(f"the outline crosses itself ({why.lower()})")
    if poly.area <= 0:
        raise OutlineError("the outline encloses no area")
    return orient(poly.simplify(tolerance_mm, preserve_topology=True), sign=1.0)


def place(poly: Polygon, root: tuple[float, float] | None, tip: tuple[float, float] | None) -> Polygon:
    pts = np.asarray(poly.exterior.coords)
    if root is None:
        x0 = pts[:, 0].min()
        near = pts[pts[:, 0] <= x0 + 2.0]
        root = (float(x0), float((near[:, 1].min() + near[:, 1].max()) / 2.0))
    moved = affinity.translate(poly, -root[0], -root[1])
    if tip is not None:
        angle = math.degrees(math.atan2(tip[1] - root[1], tip[0] - root[0]))
        moved = affinity.rotate(moved, -angle, origin=(0.0, 0.0))
    return affinity.translate(moved, mount.ROOT_X_MM, 0.0)


def import_outline(path: Path, root: tuple[float, float] | None = None, tip: tuple[float, float] | None = None,
                   tolerance_mm: float = 0.1) -> FinOutline:
    """Read, clean and place a traced fin; OutlineError says why a file cannot be one."""
    poly = place(clean_contour(read_contours(Path(path)), tolerance_mm), root, tip)
    x0, _, x1, _ = poly.bounds
    span = x1 - mount.ROOT_X_MM
    if x0 < mount.ROOT_X_MM - 1e-6:
        raise OutlineError(f"the outline reaches {mount.ROOT_X_MM - x0:.1f} mm behind its root point; "
                           f"choose a root point on the innermost edge")
    if not SPAN_RANGE_MM[0] <= span <= SPAN_RANGE_MM[1]:
        raise OutlineError(f"absurd size: span {span:.1f} mm, allowed {SPAN_RANGE_MM[0]:g}-{SPAN_RANGE_MM[1]:g} mm "
                           f"(is the file in mm?)")
    shape = orient(poly.union(mount.mount_pad()), sign=1.0)
    if shape.geom_type != "Polygon":
        raise OutlineError("the outline does not reach the rivet pad at its root")
    why = validate_outline(shape)
    if why:
        raise OutlineError(why)
    return FinOutline("traced", np.round(np.asarray(shape.exterior.coords)[:-1], 6))
