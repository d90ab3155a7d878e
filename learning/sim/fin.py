"""The compliant fin: a laminate plate clamped along its mount, bending along its span under the medium.

Bending stiffness from classical laminate theory (e.g. Jones, Mechanics of Composite Materials, 2nd ed.,
1999, ch. 4): per unit width, with Q = E / (1 - nu^2) of each layer along the span and z from the
stack's mid-plane, A = sum Q t, B = sum Q (z1^2 - z0^2) / 2, D = sum Q (z1^3 - z0^3) / 3; a plate
strip free to stretch bends with D - B^2 / A (= D for a symmetric stack).

Deflection: w(s) = sum_k a_k psi_k(s) along the fin's normal, s the distance beyond the clamp line.
With a mount plate (`Mount`) the clamp is the servo horn's edge and the plate riveted under the fin
bends with it: over the plate the strip's stiffness per unit length is D_fin c_fin(s) + D_mount
c_mount(s), the two plates bending each about its own mid-plane. Riveted plates slip between their
fasteners, so this is the no-interaction bound of a layered beam (Newmark, Siess & Viest, Proc. SESA
9(1), 1951), the stiffness of plates glued into one stack (the full-interaction bound) being several
times higher. Without a mount the fin is rigid up to its clamp. A Ritz model of an Euler-Bernoulli strip of varying chord
c(s): modal stiffness K_kl = int D c psi_k'' psi_l'' ds. Modes: first the static shape of a uniformly
loaded cantilever, exact for a uniform strip under uniform load (tip q L^4 / (8 E I)); then (s/L)^2
and (s/L)^3, so three modes span every quartic.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from shapely.geometry import LineString, Polygon

from learning.sim.kernel import MAX_MODES  # one count of modes: the compiled kernel sizes its arrays by it


@dataclass(frozen=True)
class Layer:
    thickness_mm: float
    modulus_mpa: float  # along the fin's span
    poisson: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.thickness_mm) and self.thickness_mm > 0):
            raise ValueError(f"fin layer: thickness_mm = {self.thickness_mm!r} must be > 0")
        if not (np.isfinite(self.modulus_mpa) and self.modulus_mpa > 0):
            raise ValueError(f"fin layer: modulus_mpa = {self.modulus_mpa!r} must be > 0 (MPa)")
        if not (np.isfinite(self.poisson) and -1.0 < self.poisson < 0.5):
            raise ValueError(f"fin layer: poisson = {self.poisson!r} must be in (-1, 0.5)")


def bending_stiffness(layers: tuple[Layer, ...]) -> float:
    """D (N mm, per mm of width) of the stack bottom to top, bending about the chord."""
    t = np.array([l.thickness_mm for l in layers])
    Q = np.array([l.modulus_mpa / (1.0 - l.poisson**2) for l in layers])
    z = np.concatenate([[0.0], np.cumsum(t)]) - t.sum() / 2.0
    A = float(np.sum(Q * t))
    B = float(np.sum(Q * (z[1:] ** 2 - z[:-1] ** 2)) / 2.0)
    D = float(np.sum(Q * (z[1:] ** 3 - z[:-1] ** 3)) / 3.0)
    return D - B * B / A


def mode_shapes(s: np.ndarray, L: float, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(psi, dpsi/ds, d2psi/ds2), each (len(s), m), of the first m modes at span distances s >= 0
    beyond the clamp (0 inside it), for a free length L."""
    s = np.clip(np.asarray(s, dtype=float), 0.0, None)
    x = s / L
    cols = [((6 * x**2 - 4 * x**3 + x**4) / 3.0, (12 * x - 12 * x**2 + 4 * x**3) / (3.0 * L),
             (12 - 24 * x + 12 * x**2) / (3.0 * L * L)),
            (x**2, 2 * x / L, np.full_like(x, 2.0 / L**2)),
            (x**3, 3 * x**2 / L, 6 * x / L**2)][:m]
    outside = s > 0
    return tuple(np.stack([c[i] * (outside if i else 1.0) for c in cols], axis=-1) if cols
                 else np.zeros((len(s), 0)) for i in range(3))


@dataclass(frozen=True)
class Mount:
    """The plate between the servo horn and the fin, riveted under the fin: its outline in the fin frame
    (cm), the span coordinate where the horn's disc stops holding it (cm), and its laminate."""

    outline_cm: Polygon
    horn_cm: float
    layers: tuple[Layer, ...]


def chord_at(poly: Polygon, x: np.ndarray) -> np.ndarray:
    """Length of the cut of poly along the chord (y) at each span coordinate x."""
    _, y0, _, y1 = poly.bounds
    return np.array([poly.intersection(LineString([(xi, y0 - 1), (xi, y1 + 1)])).length for xi in x])


@dataclass(frozen=True)
class FinModel:
    """The bending model of one fin (both are alike). Lengths cm, D in N cm per cm, K in N/cm."""

    clamp_cm: float
    length_cm: float  # free length beyond the clamp
    D: float
    modes: int
    K: np.ndarray  # (m, m) modal stiffness
    psi_tip: np.ndarray  # (m,) each mode at the tip

    @classmethod
    def build(cls, outline_cm: Polygon, clamp_cm: float, layers: tuple[Layer, ...], modes: int,
              quad_points: int = 64, mount: Mount | None = None) -> "FinModel":
        """The fin clamped at clamp_cm, or, with a mount, at the horn's edge with the mount plate bending."""
        if not 0 <= modes <= MAX_MODES:
            raise ValueError(f"fin modes = {modes}: must be in [0, {MAX_MODES}]")
        if mount is not None:
            clamp_cm = mount.horn_cm
        x0, y0, x1, y1 = outline_cm.bounds
        L = max(x1 - max(clamp_cm, x0), 1e-6)
        D = bending_stiffness(layers) / 10.0 if layers else np.inf  # N mm -> N cm
        if modes == 0 or not layers or x1 <= clamp_cm:  # a fin held whole by its mount does not bend
            return cls(clamp_cm, L, D, 0, np.zeros((0, 0)), np.zeros(0))
        g, w = np.polynomial.legendre.leggauss(quad_points)

        def modal(poly: Polygon, D_: float, span: float) -> np.ndarray:  # int_0^span D_ c psi_k'' psi_l'' ds
            s = (g + 1.0) * span / 2.0
            _, _, d2 = mode_shapes(s, L, modes)
            return np.einsum("q,qk,ql->kl", w * span / 2.0 * D_ * chord_at(poly, clamp_cm + s), d2, d2)

        K = modal(outline_cm, D, L)
        if mount is not None:  # over the plate's own span, so that its end is a node of the quadrature
            reach = min(L, mount.outline_cm.bounds[2] - clamp_cm)
            if reach > 0:
                K = K + modal(mount.outline_cm, bending_stiffness(mount.layers) / 10.0, reach)
        psi_tip = mode_shapes(np.array([L]), L, modes)[0][0]
        return cls(clamp_cm, L, D, modes, K, psi_tip)

    def at(self, span_cm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(psi, dpsi/ds) (E, m) at fin-frame span coordinates (cm)."""
        psi, dpsi, _ = mode_shapes(np.asarray(span_cm) - self.clamp_cm, self.length_cm, self.modes)
        return psi, dpsi
