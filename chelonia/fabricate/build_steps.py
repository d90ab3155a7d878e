"""The laminate steps of BUILD.md — fabrication and folding — each with the features it relies on,
so a check (and a property test) can tell that every feature a step names is in the cut files."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from chelonia.model import plan as planview
from chelonia.model.arm import arm_geometry
from chelonia.model.body import tie_arm_mm, tie_length_mm
from fins import mount
from hardware.links import link_pattern

if TYPE_CHECKING:
    from chelonia.model.spec import CrawlerDesign, StackSpec

SIDES = ("left", "right")
PLATE_MM = (3.0, 6.0)  # the pin plate's thickness: 3-6 mm plywood or MDF, as the bill of materials asks


def pin_height_mm(stack: "StackSpec") -> float:
    """How far a jig pin stands above the pin plate: no higher than the laminate (the heat press must lie
    flat on it), through at least half of the top board; the laminate's thickness rounded down to 0.5 mm
    where that is enough, else to 0.1 mm."""
    lam = stack.thickness_mm
    for step in (0.5, 0.1):
        h = math.floor(lam / step + 1e-9) * step
        if h >= lam - stack.rigid_mm / 2.0 and h > 0:
            return round(h, 3)
    return round(math.floor(lam / 0.01) * 0.01, 3)


def pin_lengths_text(stack: "StackSpec") -> str:
    """The dowel pins' length for the thinnest and thickest pin plate, as BUILD.md gives it."""
    h = pin_height_mm(stack)
    lo, hi = PLATE_MM
    return (
        f"{lo + h:g} mm long in a {lo:g} mm plate, {hi + h:g} mm in a {hi:g} mm one (plate + {h:g} mm: they stand "
        f"{h:g} mm above the plate, {stack.thickness_mm - h:.2f} mm below the top of the {stack.thickness_mm:.2f} mm "
        "laminate, so the heat press lies flat on it)"
    )


def refocus_text(stack: "StackSpec") -> str:
    """How far the second pass's focus moves: the laminate lies on the pin plate, not on the bed."""
    lam, board = stack.thickness_mm, stack.rigid_mm
    lo, hi = PLATE_MM
    return (
        f"Re-focus first: the laminate now lies on the pin plate, its top {lo + lam:.2f}-{hi + lam:.2f} mm above "
        f"the bed (the {lo:g}-{hi:g} mm plate + the {lam:.2f} mm laminate), where a first-pass sheet's top was at "
        f"most {board:g} mm above it; raise the focus (or lower the bed) by the plate's thickness + "
        f"{lam - board:.2f} mm, {lo + lam - board:.2f} mm on a {lo:g} mm plate."
    )


@dataclass(frozen=True)
class Need:
    """`count` holes of `role` (or, with `hinge`, that hinge folding to `fold_deg`) on part `part`
    of the sheets in `group` ("body" or "fins")."""

    group: str
    part: str
    role: str = ""
    count: int = 0
    hinge: str = ""
    fold_deg: float = 0.0


@dataclass(frozen=True)
class Step:
    text: str
    needs: tuple[Need, ...] = ()


def fabrication_steps(groups: dict[str, list[str]], stack: "StackSpec") -> list[Step]:
    """The laminate's fabrication in order, for the sheets in `groups` (group -> its folders), the pins'
    length and the second pass's focus from the layers' thicknesses in `stack`."""
    folders = [f for fs in groups.values() for f in fs]
    where = ", ".join(f"`{f}/`" for f in folders)
    plates = ", ".join(f"`{f}/pin-plate.dxf`" for f in folders)
    return [
        Step(
            f"Jig: cut the pin plate ({plates}, the same size as its sheet) from 3-6 mm plywood or MDF and press a "
            f"dowel pin of the jig holes' diameter into each of its holes, flush with its underside: {pin_lengths_text(stack)}. "
            "Lay it, like every sheet, against the "
            "laser bed's origin corner: its pins then stand where the files' `JIG` circles are."
        ),
        Step(
            f"First laser pass, one sheet at a time ({where}): cut each `pass1-L*.dxf` from its own material, "
            "the sheet against the bed's origin corner. Each file runs `ETCH` (labels, L5 only: engrave, do not "
            "cut through), then `JIG` (the alignment holes), then `CUT`. Do not cut the `STOCK` layer: it is the "
            "sheet's edge, drawn for placing the sheet. Each sheet comes off the bed in one piece: support "
            "bridges hold every panel until the release cut. Layer L1 is the bottom.",
            tuple(Need(g, "*", "jig hole", 5) for g in groups),
        ),
        Step(
            "Adhesive: L2 goes on top of L1, L4 goes under L5; every sheet keeps the side up that it was cut "
            "with, since the jig is keyed (the fifth hole, beside the lower-left pin) and takes no flipped sheet "
            "or pair. Which side up: L2, glue side down (onto L1), backing paper up; L4, glue side up (toward "
            "L5), backing paper down. (a) L1 on the pins, L2 on it with its backing paper up; heat-press "
            "(85-104 °C); peel the paper. (b) L4 on the empty pins first, backing paper down, then L5 on it; "
            "heat-press; lift the pair off the pins without turning it over and peel the paper from below."
        ),
        Step(
            "Laminate: L1+L2 on the pins, the polyester L3 on it, then the L4+L5 pair, adhesive down; "
            "heat-press the whole stack."
        ),
        Step(
            "Second laser pass: lay the pin plate in the laser again, the laminate on its pins. "
            + refocus_text(stack)
            + " Then cut the "
            "`RELEASE` layer of `pass2-release.dxf`: it cuts through the support bridges and frees the parts "
            "from the web. **Do not cut the `JIG` circles of this file with the pins in place**: they are only "
            "there to line the file up with the pins (the holes were cut in the first pass); cutting them burns "
            "the pins and the plate. Turn that layer off in the laser program."
        ),
    ]


def folding_steps(d: "CrawlerDesign", fin_rivets: int) -> list[Step]:
    """How the body's parts fold and what mounts on them, each fin on fin_rivets rivets."""
    s = planview.servo_of(d)
    g = arm_geometry(d)
    arm, upturn = tie_arm_mm(d), d.body.apex_upturn_deg
    servo_holes = len(s.mount_holes)
    link = link_pattern(s)
    arms = [f"arm-{side}" for side in SIDES]
    plates = [f"fin-mount-{side}" for side in SIDES]
    fins = [f"fin-{side}" for side in SIDES]
    return [
        Step(
            f"Body: fold the apex flap up along the apex hinge to {upturn:g}° and tie it with cord through "
            f"each pair of tie holes ({tie_length_mm(upturn, arm):.1f} mm between holes {2 * arm:g} mm apart "
            f"when flat).",
            (Need("body", "body", "tie hole", 4), Need("body", "body", hinge="apex", fold_deg=upturn)),
        ),
        Step(
            f"Base servos: fasten each {s.model} onto the body plate through its {servo_holes} holes "
            f"({s.mount_fastener}, one per hole), cable "
            "through the slot beside it.",
            (Need("body", "body", "base-servo hole", 2 * servo_holes),),
        ),
        Step(
            f"Arms: fold the front wall ({g.wall_mm:g} mm, carries the fin servo) and the rear wall "
            f"({g.rear_wall_mm:g} mm) down 90° along their hinges: a U channel, open side down. Then fold the "
            "end flap down over the ends of the walls: the tab at each wall's end goes through its slot in the "
            "flap, which locks both walls at 90° and the flap closed. The fin servo fastens to the outside of the "
            "front wall, shaft pointing forward.",
            tuple(
                Need("body", a, hinge=h, fold_deg=90.0) for a in arms for h in ("front wall", "rear wall", "end flap")
            )
            + tuple(Need("body", a, "fin-servo hole", servo_holes) for a in arms),
        ),
        Step(
            "Links: each arm's root rivets to its base servo's printed horn, each fin-mount plate to its fin "
            "servo's printed horn; index pins on the horns go through the small index holes, so a left part "
            "cannot be fitted on the right.",
            tuple(Need("body", p, "link rivet hole", len(link.rivets)) for p in arms + plates)
            + tuple(Need("body", p, "link index hole", 1) for p in arms + plates),
        ),
        Step(
            f"Fin-mount plates stay flat; each fin rivets to the front of its plate with {fin_rivets} rivets, "
            f"through the plate's first {fin_rivets} fin rivet holes from the horn (the plate has "
            f"{len(mount.PLATE_RIVETS)}, for fins that need more).",
            tuple(Need("body", p, "fin rivet hole", len(mount.PLATE_RIVETS)) for p in plates)
            + tuple(Need("fins", f, "fin rivet hole", fin_rivets) for f in fins),
        ),
    ]


def fin_swap_steps(fin_rivets: int) -> list[Step]:
    """A new fin pair, each fin on fin_rivets rivets, on a robot already built."""
    return [
        Step(
            f"Unrivet the old fins from the fin-mount plates and rivet the new ones in their place, "
            f"{fin_rivets} rivets each through the plate's first {fin_rivets} fin rivet holes from the horn.",
            tuple(Need("fins", f"fin-{side}", "fin rivet hole", fin_rivets) for side in SIDES),
        )
    ]
