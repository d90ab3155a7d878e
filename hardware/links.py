"""Where a printed horn meets a laminate link: one source for the hole positions in both.

The body's cut files (arm roots, fin-mount plates) and the horn STLs both read `link_pattern`,
so the rivet holes of a link always match the flange of its horn.
"""
from __future__ import annotations

from dataclasses import dataclass

from hardware.profiles import ServoProfile

Point = tuple[float, float]

RIVET_MM = 4.0  # OLLO-type plastic rivet, 4 mm body (ROBOTIS OLLO rivets; Luck et al., RSS 2017)
RIVET_HOLE_MM = 4.3  # clearance hole for it in laminate and in prints (ROBOTIS e-Manual, XL-320 horn)


@dataclass(frozen=True)
class LinkPattern:
    """Holes in the horn frame: origin on the shaft axis, x along the link, mm."""

    rivets: tuple[Point, ...]
    rivet_hole_mm: float
    index: Point  # index pin of a LEFT joint; a right joint's pattern is mirrored in y
    index_pin_mm: float
    index_hole_mm: float
    hub_radius_mm: float  # radius of the horn disc that covers the stock horn

    def handed(self, side: str) -> "LinkPattern":
        """The pattern for `side` ("left" or "right"): the right one is the mirror image in y."""
        if side == "left":
            return self
        if side != "right":
            raise ValueError(f"side {side!r}: must be 'left' or 'right'")
        return LinkPattern(
            rivets=tuple((x, -y) for x, y in self.rivets),
            rivet_hole_mm=self.rivet_hole_mm,
            index=(self.index[0], -self.index[1]),
            index_pin_mm=self.index_pin_mm,
            index_hole_mm=self.index_hole_mm,
            hub_radius_mm=self.hub_radius_mm,
        )


def link_pattern(servo: ServoProfile) -> LinkPattern:
    """The rivet pattern of the link riveted to a horn of this servo."""
    hub = servo.horn_diameter_mm / 2.0 + 2.0
    r1 = hub + RIVET_HOLE_MM / 2.0 + 1.5
    r2 = r1 + 10.0
    return LinkPattern(
        rivets=((r1, 0.0), (r2, 0.0)),
        rivet_hole_mm=RIVET_HOLE_MM,
        index=((r1 + r2) / 2.0, 6.0),
        index_pin_mm=3.0,
        index_hole_mm=3.4,
        hub_radius_mm=hub,
    )
