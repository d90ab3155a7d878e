"""What holds a design together, counted by fastener: every rivet joins a stack of holes, so a
rivet is counted once where it goes, never once per hole it passes through."""

from __future__ import annotations

import math
from dataclasses import dataclass

from chelonia.model import plan as planview
from chelonia.model.body import body_plan
from chelonia.model.spec import CrawlerDesign
from hardware.links import link_pattern

SPARE_FRACTION = 0.1  # plastic rivets get lost and break when a fin is swapped: buy a tenth more
RIVET = "OLLO rivet"
FIN_RIVETS = "fins to the fin-mount plates"


@dataclass(frozen=True)
class Fastening:
    kind: str  # the fastener
    where: str
    count: int


def bay_rivets(d: CrawlerDesign) -> int:
    """The rivets that hold the payload tray: the body plate's bay rivet holes."""
    return sum(1 for c in body_plan(d).circles if c.role == "bay rivet hole")


def fastenings(d: CrawlerDesign, fin_rivets: int) -> list[Fastening]:
    s = planview.servo_of(d)
    link = len(link_pattern(s).rivets)
    horn_kind = s.horn_fastener
    per_horn = len(s.horn_holes) or 1
    out = [
        Fastening(
            s.mount_fastener,
            "servo cases to the body plate and the arms' front walls (4 servos)",
            4 * len(s.mount_holes),
        ),
        Fastening(
            horn_kind,
            "printed horns to the stock horns (4 horns)"
            if s.horn_holes
            else "printed horns to the servo shafts (4 horns)",
            4 * per_horn,
        ),
        Fastening(RIVET, "arm roots to the base horns", 2 * link),
        Fastening(RIVET, "fin-mount plates to the fin horns", 2 * link),
        Fastening(RIVET, FIN_RIVETS, 2 * fin_rivets),
    ]
    n_bay = bay_rivets(d)
    if n_bay:
        out.append(Fastening(RIVET, "payload tray to the body plate", n_bay))
    return out


def to_buy(fs: list[Fastening]) -> dict[str, tuple[int, int]]:
    """Per fastener kind: (needed, to buy with SPARE_FRACTION spare)."""
    need: dict[str, int] = {}
    for f in fs:
        need[f.kind] = need.get(f.kind, 0) + f.count
    return {k: (n, math.ceil(n * (1 + SPARE_FRACTION))) for k, n in need.items()}
