"""The fin mount: the rivet holes every fin shares with the fin-mount plate of the body.

Fin frame: origin on the fin-joint axis (the anatomical humeroradial joint), span along +x,
chord along y (+y is the leading edge), mm. The fin-mount plate of the body sheet and every fin
outline read these numbers, so a fin cut on its own sheet always matches the body it rivets to.
"""
from __future__ import annotations

from shapely.geometry import Polygon, box

RIVETS = ((18.0, 0.0), (30.0, 0.0))  # fin-frame rivet centres, mm
RIVET_HOLE_MM = 4.3  # 4 mm OLLO-type rivet with clearance (laminate.md)
ROOT_X_MM = 12.0  # where a fin's outline begins along the span
PAD_HALF_WIDTH_MM = 7.5  # the fin must be solid this far either side of the rivet line
PAD_END_X_MM = 36.0


def mount_pad() -> Polygon:
    """The region of the fin that must be solid for the rivets (edge distance >= 1.5 x hole)."""
    return box(ROOT_X_MM, -PAD_HALF_WIDTH_MM, PAD_END_X_MM, PAD_HALF_WIDTH_MM)
