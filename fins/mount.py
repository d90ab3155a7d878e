"""The fin mount: the rivet holes every fin shares with the fin-mount plate of the body.

Fin frame: origin on the fin-joint axis (the anatomical humeroradial joint), span along +x,
chord along y (+y is the leading edge), mm. The fin-mount plate of the body sheet and every fin
outline read these numbers, so a fin cut on its own sheet always matches the body it rivets to.

The plate carries MAX_RIVETS holes on the span line; a fin uses the first n of them, n growing with
the load the fin puts on its rivets (chelonia.model.loads decides n). The plate is the same for every fin,
so a new fin never needs a new body.
"""
from __future__ import annotations

from shapely.geometry import Polygon, box

RIVET_PITCH_MM = 12.0  # two OLLO pitches (6 mm) between fin rivets
FIRST_RIVET_X_MM = 18.0
MAX_RIVETS = 3
RIVET_HOLE_MM = 4.3  # 4 mm OLLO-type rivet with clearance (ROBOTIS e-Manual, XL-320 horn: Ø4.3 clearance)
ROOT_X_MM = 12.0  # where a fin's outline begins along the span
PAD_HALF_WIDTH_MM = 7.5  # the fin must be solid this far either side of the rivet line
EDGE_X_MM = 6.0  # solid fin beyond the last rivet along the span (edge distance >= 1.5 x hole)


def rivets(n: int = 2) -> tuple[tuple[float, float], ...]:
    """Fin-frame centres of the first n fin rivets, mm."""
    if not 2 <= n <= MAX_RIVETS:
        raise ValueError(f"fin rivets = {n}: must be 2 to {MAX_RIVETS}")
    return tuple((FIRST_RIVET_X_MM + k * RIVET_PITCH_MM, 0.0) for k in range(n))


RIVETS = rivets(2)  # the least a fin has
PLATE_RIVETS = rivets(MAX_RIVETS)  # what the fin-mount plate carries
PAD_END_X_MM = RIVETS[-1][0] + EDGE_X_MM


def mount_pad(n: int = 2) -> Polygon:
    """The region of a fin on n rivets that must be solid (edge distance >= 1.5 x hole)."""
    return box(ROOT_X_MM, -PAD_HALF_WIDTH_MM, rivets(n)[-1][0] + EDGE_X_MM, PAD_HALF_WIDTH_MM)
