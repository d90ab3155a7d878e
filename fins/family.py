"""The smooth fin family: a planform from six numbers, simple for every value in its box.

A fin is described by its chord distribution c(s) along the normalised span s in [0, 1] and how the
chord sits about a swept mid line. Edges are x-monotonic and the leading edge stays above the
trailing edge (c > 0 inside the span), so every member is a simple polygon; the rivet pad is united
with it, so the mount region is always intact. The rectangle, the ellipse and the smooth bases of
the two turtle outlines are members of the family.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from fins import mount


@dataclass(frozen=True)
class Bound:
    name: str
    lo: float
    hi: float
    help: str


# The parameter box. Order is the order of `fin.family` in a design spec.
BOX: tuple[Bound, ...] = (
    Bound("chord_ratio", 0.25, 0.65, "largest chord / span"),
    Bound("chord_peak", 0.15, 0.65, "span station of the largest chord (0 root, 1 tip)"),
    Bound("root_chord", 0.0, 1.0, "chord at the root / largest chord"),
    Bound("tip_chord", 0.0, 1.0, "chord at the tip / largest chord (0 gives a rounded tip)"),
    Bound("sweep", -0.3, 0.6, "tip shift toward the trailing edge / largest chord"),
    Bound("leading_share", 0.3, 0.7, "share of the chord ahead of the mid line"),
)
NAMES = tuple(b.name for b in BOX)


def check_params(params: tuple[float, ...] | np.ndarray) -> str | None:
    """Why `params` are outside the box (None if inside)."""
    if len(params) != len(BOX):
        return f"needs {len(BOX)} values ({', '.join(NAMES)}), got {len(params)}"
    for value, b in zip(params, BOX):
        if not (b.lo <= value <= b.hi) or not np.isfinite(value):
            return f"{b.name} = {value:g} must be in [{b.lo:g}, {b.hi:g}]"
    return None


def chord_profile(s: np.ndarray, peak: float, root: float, tip: float) -> np.ndarray:
    """g(s) in [0, 1]: elliptic rise from `root` to 1 at `peak`, elliptic fall to `tip` at s = 1."""
    s = np.asarray(s, dtype=float)
    rise = root + (1.0 - root) * np.sqrt(np.clip(1.0 - (1.0 - s / peak) ** 2, 0.0, 1.0))
    u = (s - peak) / (1.0 - peak)
    fall = tip + (1.0 - tip) * np.sqrt(np.clip(1.0 - u**2, 0.0, 1.0))
    return np.where(s <= peak, rise, fall)


def stations(n: int, extra: tuple[float, ...] = ()) -> np.ndarray:
    """Span stations, cosine-spaced (dense at root and tip), plus `extra` breakpoints."""
    s = 0.5 - 0.5 * np.cos(np.linspace(0.0, np.pi, n))
    return np.unique(np.concatenate([s, np.asarray(extra, dtype=float)]))


def edges(params, span_mm: float, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, y_leading, y_trailing) at stations s for the family member `params`."""
    chord_ratio, peak, root, tip, sweep, lead = params
    c_max = chord_ratio * span_mm
    c = c_max * chord_profile(s, peak, root, tip)
    mid = -sweep * c_max * s**2
    x = mount.ROOT_X_MM + s * span_mm
    return x, mid + lead * c, mid - (1.0 - lead) * c


def polygon_from_edges(x: np.ndarray, y_le: np.ndarray, y_te: np.ndarray) -> Polygon:
    """The planform between the two edges, united with the rivet pad, CCW, duplicates removed."""
    top = np.column_stack([x, y_le])[::-1]  # tip to root along the leading edge
    bottom = np.column_stack([x, y_te])  # root to tip along the trailing edge
    pts = np.vstack([bottom, top])
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.any(np.abs(np.diff(pts, axis=0)) > 1e-9, axis=1)
    shape = Polygon(pts[keep]).buffer(0)
    shape = shape.union(mount.mount_pad())
    return orient(shape.simplify(1e-4), sign=1.0)


def family_polygon(params, span_mm: float, n: int = 48) -> Polygon:
    """The member of the smooth family with these parameters, `span_mm` long."""
    why = check_params(tuple(params))
    if why is not None:
        raise ValueError(f"fin.family: {why}")
    s = stations(n)
    return polygon_from_edges(*edges(params, span_mm, s))


def random_params(rng: np.random.Generator) -> tuple[float, ...]:
    """A uniform draw from the box."""
    return tuple(float(rng.uniform(b.lo, b.hi)) for b in BOX)
