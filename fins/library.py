"""The four fins of the study, scaled to the body width.

Scaling rule: fin span (root of the outline to tip) = `fin.span_ratio` x body width.

A *Caretta caretta* and C *Natator depressus* are parametric approximations of the species'
fore-flipper silhouettes, not traced outlines. Each is a member of the smooth family (fins.family)
with the species' irregularities added: claws on the leading edge (loggerhead two, flatback one;
Wyneken, "The Anatomy of Sea Turtles", NOAA Tech. Memo. NMFS-SEFSC-470, 2001) and the scalloped
scales of the trailing edge. Proportions (chord/span, where the chord is widest, sweep, claw
stations) were estimated by this project from published dorsal photographs and drawings of adult
fore-flippers in that memo; treat them as plausible, not measured. B and D are a plain rectangle
and an ellipse with the same span.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from shapely.geometry import Polygon

from fins import family
from fins.outline import FinOutline


@dataclass(frozen=True)
class Claw:
    station: float  # span station of the claw tip
    length: float  # claw length / span (how far it stands off the leading edge)
    base: float  # width of its base along the span / span


@dataclass(frozen=True)
class Scallops:
    count: int  # convex arcs (scales) along the trailing edge
    depth: float  # scallop depth / largest chord
    stretch: tuple[float, float]  # span stations the scalloped edge covers


@dataclass(frozen=True)
class Species:
    """A turtle fore-flipper: a family base plus claws and trailing-edge scallops."""

    letter: str
    latin: str
    common: str
    base: tuple[float, ...]  # fins.family parameters
    claws: tuple[Claw, ...]
    scales: int  # scallops along the trailing edge
    scale_depth: float  # scallop depth / largest chord
    scale_span: tuple[float, float]  # span stations the scalloped edge covers

    @property
    def scallops(self) -> Scallops:
        return Scallops(self.scales, self.scale_depth, self.scale_span)


SPECIES = {
    "caretta": Species(
        letter="A", latin="Caretta caretta", common="loggerhead",
        # broad, short flipper: widest at ~35 % span, chord ~0.5 span, clearly swept
        base=(0.50, 0.35, 0.70, 0.12, 0.35, 0.58),
        claws=(Claw(0.30, 0.07, 0.08), Claw(0.42, 0.06, 0.07)),
        scales=5, scale_depth=0.05, scale_span=(0.30, 0.92),
    ),
    "natator": Species(
        letter="C", latin="Natator depressus", common="flatback",
        # slimmer, longer-looking flipper: widest at ~28 % span, chord ~0.42 span, less swept
        base=(0.42, 0.28, 0.75, 0.10, 0.22, 0.55),
        claws=(Claw(0.33, 0.06, 0.08),),
        scales=4, scale_depth=0.04, scale_span=(0.35, 0.92),
    ),
}

RECTANGLE = (0.40, 0.50, 1.0, 1.0, 0.0, 0.5)  # family member: a plain rectangle, chord 0.4 span
ELLIPSE = (0.50, 0.50, 0.0, 0.0, 0.0, 0.5)  # family member: an ellipse, minor axis 0.5 span

# What a family fin carries with fin.claws = n and fin.scallops = m: the first n of the loggerhead's claws
# (A has two, the most of the library's species; Wyneken 2001) and m scallops of the loggerhead's depth
# over its scalloped stretch of the trailing edge. Up to 8 scallops: the species have 4 and 5.
FAMILY_CLAWS = SPECIES["caretta"].claws
MAX_SCALLOPS = 8


def family_scallops(count: int) -> Scallops:
    return dataclasses.replace(SPECIES["caretta"].scallops, count=count)


LETTERS = {"caretta": "A", "rectangle": "B", "natator": "C", "ellipse": "D"}
LIBRARY = ("caretta", "rectangle", "natator", "ellipse")


def claw_offset(s: np.ndarray, claws: tuple[Claw, ...], span_mm: float) -> np.ndarray:
    """Outward offset of the leading edge from the claws: a slow rise, a sharp tip, a steep drop."""
    out = np.zeros_like(s)
    for c in claws:
        a, b = c.station - c.base, c.station + 0.2 * c.base
        rise = (s - a) / (c.station - a)
        drop = (b - s) / (b - c.station)
        bump = np.where(s <= c.station, rise, drop)
        out = np.maximum(out, c.length * span_mm * np.clip(bump, 0.0, 1.0))
    return out


def scallop_offset(s: np.ndarray, sc: Scallops, c_max: float) -> np.ndarray:
    """Outward offset of the trailing edge: one convex arc per scale, notches between them."""
    s0, s1 = sc.stretch
    u = np.clip((s - s0) / (s1 - s0), 0.0, 1.0)
    inside = (s >= s0) & (s <= s1)
    return np.where(inside, sc.depth * c_max * np.abs(np.sin(np.pi * sc.count * u)), 0.0)


def dressed_polygon(base: tuple[float, ...], claws: tuple[Claw, ...], sc: Scallops, span_mm: float,
                    n: int = 96) -> Polygon:
    """The family member `base` with claws on its leading edge and scallops on its trailing edge; without
    either, exactly `family.family_polygon(base, span_mm, n)`."""
    why = family.check_params(tuple(base))
    if why is not None:
        raise ValueError(f"fin.family: {why}")
    breaks = [c.station for c in claws] + [c.station - c.base for c in claws]
    breaks += [c.station + 0.2 * c.base for c in claws]
    if sc.count:
        s0, s1 = sc.stretch
        breaks += list(s0 + (s1 - s0) * np.arange(sc.count + 1) / sc.count)
    s = family.stations(n, tuple(breaks))
    x, y_le, y_te = family.edges(base, span_mm, s)
    if not claws and not sc.count:
        return family.polygon_from_edges(x, y_le, y_te)
    c_max = base[0] * span_mm
    return family.polygon_from_edges(x, y_le + claw_offset(s, claws, span_mm), y_te - scallop_offset(s, sc, c_max))


def species_polygon(sp: Species, span_mm: float) -> Polygon:
    return dressed_polygon(sp.base, sp.claws, sp.scallops, span_mm)


def library_fin(name: str, span_mm: float) -> FinOutline:
    """Fin `name` (caretta, rectangle, natator, ellipse) with the given span."""
    if name in SPECIES:
        poly = species_polygon(SPECIES[name], span_mm)
    elif name == "rectangle":
        poly = family.family_polygon(RECTANGLE, span_mm, n=8)
    elif name == "ellipse":
        poly = family.family_polygon(ELLIPSE, span_mm, n=96)
    else:
        raise ValueError(f"fin {name!r} unknown: choose one of {', '.join(LIBRARY)}")
    return outline_from_polygon(name, poly)


def family_fin(params: tuple[float, ...], span_mm: float, name: str = "family", claws: int = 0,
               scallops: int = 0) -> FinOutline:
    """The smooth-family member `params` with the first `claws` of FAMILY_CLAWS and `scallops` scallops."""
    if not (0 <= claws <= len(FAMILY_CLAWS) and 0 <= scallops <= MAX_SCALLOPS):
        raise ValueError(f"family fin: claws = {claws}, scallops = {scallops}: must be in [0, {len(FAMILY_CLAWS)}] "
                         f"and [0, {MAX_SCALLOPS}]")
    dressed = claws or scallops
    poly = dressed_polygon(params, FAMILY_CLAWS[:claws], family_scallops(scallops), span_mm, 96 if dressed else 48)
    return outline_from_polygon(features_name(name, claws, scallops), poly)


def features_name(name: str, claws: int, scallops: int) -> str:
    """`family` with its claws and scallops, as BUILD.md and the sheet preview name the fin."""
    parts = [f"{k} {what}{'s' if k > 1 else ''}" for k, what in ((claws, "claw"), (scallops, "scallop")) if k]
    return f"{name} with {' and '.join(parts)}" if parts else name


def outline_from_polygon(name: str, poly: Polygon) -> FinOutline:
    pts = np.asarray(poly.exterior.coords)[:-1]
    return FinOutline(name=name, points=np.round(pts, 6))


def describe(name: str) -> str:
    if name in SPECIES:
        sp = SPECIES[name]
        return f"{sp.letter}  {sp.latin} ({sp.common}), {len(sp.claws)} claw(s), {sp.scales} trailing-edge scales"
    return {"rectangle": "B  rectangle", "ellipse": "D  ellipse"}[name]
