"""The two laser passes of a sheet, following the foldable-robotics recipe (D. Aukes, PyPI foldable-robotics; docs/references.md):

keepout   = the parts' outlines
web       = sheet − (keepout ⊕ gap) − jig holes
supported = web ∪ parts ∪ supports                (per layer)
pass 1    = sheet − supported                      (per layer: what each sheet's first cut removes)
release   = (keepout ⊕ kerf) − keepout             (through the laminate: frees the parts)

Pass 1 is computed as ((keepout ⊕ gap) − parts − supports) ∪ jig holes, the same region without
building the large web union.
"""
from __future__ import annotations

from dataclasses import dataclass

import shapely
from shapely.geometry import MultiPolygon
from shapely.geometry.base import BaseGeometry

from laminate.features import Circle, release_cut, supports
from laminate.geometry import MITRE, clean, polygons
from laminate.sheet import Sheet


BRIDGE_OVERLAP_MM = 1e-6


@dataclass(frozen=True, eq=False)
class Passes:
    sheet: Sheet
    keepout: BaseGeometry
    web: BaseGeometry
    supports: BaseGeometry
    first: tuple[BaseGeometry, ...]  # per layer: regions the first pass removes (layers cut alike: one object)
    release: BaseGeometry  # the release ring


def layer_material(sheet: Sheet, layer: int) -> BaseGeometry:
    """All parts' material on one layer (parts never overlap, so no union is needed)."""
    return clean(MultiPolygon([g for p in sheet.parts for g in polygons(p.laminate.layers[layer])]))


def plan_passes(sheet: Sheet, kerf_mm: float) -> Passes:
    """The first-pass cut of every layer and the release ring of `sheet`."""
    keepout = sheet.keepout
    grown = MITRE.buffer(keepout, sheet.gap_mm)
    jig = shapely.union_all([c.polygon() for c in sheet.jig])
    web_pieces = sorted(polygons(sheet.outline.difference(grown).difference(jig)), key=lambda g: -g.area)
    frame = web_pieces[0]
    if len(web_pieces) > 1:
        # a pocket of web the grown parts enclose (a notch wider than two gaps) would fall out on its
        # own: the first pass takes it with the gap around it, as scrap
        grown = clean(shapely.union_all([grown, *web_pieces[1:]]))
    islands = tuple(piece for part in sheet.parts for i in sheet.stack.indices("rigid", "adhesive")
                    for piece in polygons(part.laminate.layers[i]))
    bridges = clean(supports(keepout, frame, sheet.gap_mm, sheet.support_width_mm, islands=islands)
                    .difference(keepout))
    # the bridges reach 1 µm into the parts: a part's material and the keep-out agree on its edge
    # only to rounding, and a sliver between a bridge and the part would cut the part loose
    gap_ring = clean(grown.difference(MITRE.buffer(bridges, BRIDGE_OVERLAP_MM)))
    cut: dict[tuple[bytes, ...], BaseGeometry] = {}
    first = []
    for i in range(len(sheet.stack)):
        key = tuple(p.laminate.layers[i].wkb for p in sheet.parts)  # the boards and adhesive are often cut alike
        if key not in cut:
            cut[key] = clean(gap_ring.difference(layer_material(sheet, i)).union(jig))
        first.append(cut[key])
    return Passes(sheet, keepout, frame, bridges, tuple(first), release_cut(keepout, kerf_mm))


def known_circle(poly: BaseGeometry, circles: tuple[Circle, ...]) -> Circle | None:
    """The round hole `poly` is, if it is exactly one of `circles` (same centre and area)."""
    if poly.geom_type != "Polygon" or len(poly.interiors):
        return None
    c = poly.centroid
    for circle in circles:
        if abs(c.x - circle.x) < 1e-6 and abs(c.y - circle.y) < 1e-6:
            if abs(poly.area - circle.polygon().area) <= 1e-6 * poly.area:
                return circle
    return None
