"""Experiments 2 and 3: one power stroke of a fin, with the body held still, in DEM and in RFT along
the same joint path; then the same stroke again in the bed the first one disturbed.

The limb is the simulator's (learning.sim.morphology conventions, given here as plain numbers): the
base joint turns about `base_axis` through the shoulder, the fin joint sits at `joint` from the
shoulder in the base-rotated frame and turns about `fin_axis`; `frame` maps fin-frame vectors (span x,
chord y, normal z) into the base-rotated frame. A stroke: plunge (the fin joint lowers the fin from
where it touches the surface to `fin_down`), sweep (the base joint from `base_from` to `base_to`), lift
(back to touching). Every segment is one turn about a fixed axis, as LIGGGHTS plays it. Units m, rad."""
from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
from shapely.geometry import Polygon

from learning.dem.geometry import Path, Pose, Turn, sheet
from learning.sim.kinematics import LimbFrames, limb_frames
from learning.sim.morphology import Morphology

G = 9.81  # m/s^2


@dataclass(frozen=True)
class Limb:
    shoulder: tuple[float, float, float]
    base_axis: tuple[float, float, float]
    joint: tuple[float, float, float]
    fin_axis: tuple[float, float, float]
    frame: tuple[tuple[float, float, float], ...]  # fin x, y, z directions in the base-rotated frame (columns)

    @classmethod
    def of(cls, m: Morphology) -> "Limb":
        """The left limb of a simulator morphology (mm -> m)."""
        return cls(tuple(np.asarray(m.shoulder_mm) * 1e-3), tuple(m.base_axis), tuple(np.asarray(m.fin_joint_mm) * 1e-3),
                   tuple(m.fin_axis), tuple(tuple(c) for c in m.fin_frame))

    def _frames(self, q_fin: float, q_base: float) -> LimbFrames:
        """The simulator's own chain (learning.sim.kinematics, kernel.limb_frame) at these angles, in mm."""
        chain = SimpleNamespace(shoulder_mm=tuple(np.asarray(self.shoulder) * 1e3), base_axis=self.base_axis,
                                fin_joint_mm=tuple(np.asarray(self.joint) * 1e3), fin_axis=self.fin_axis,
                                fin_frame=self.frame)
        return limb_frames(chain, q_fin, q_base)

    def place(self, pts: np.ndarray, q_fin: float, q_base: float) -> np.ndarray:
        """Fin-frame points (N, 3) in the body frame: shoulder + Rb (joint + Rf frame p)."""
        fr = self._frames(q_fin, q_base)
        return np.asarray(self.shoulder) + fr.joint_mm[0] * 1e-3 + np.asarray(pts, dtype=float) @ fr.rotation[0].T

    def normal(self, q_fin: float, q_base: float) -> np.ndarray:
        return self._frames(q_fin, q_base).rotation[0][:, 2]

    def joint_at(self, q_base: float) -> np.ndarray:
        return np.asarray(self.shoulder) + self._frames(0.0, q_base).joint_mm[0] * 1e-3

    def fin_axis_at(self, q_base: float) -> np.ndarray:
        return self._frames(0.0, q_base).fin_axis[0]


@dataclass(frozen=True)
class StrokeSpec:
    fin_down: float  # rad: fin joint angle during the sweep
    base_from: float  # rad: the sweep runs from here (positive swings the fin forward) ...
    base_to: float  # ... to here
    depth: float  # m: the fin's deepest point below the surface during the sweep (the same for every fin)
    speed: float = 0.1  # m/s of the fastest fin point in every segment
    sample: float = 0.001  # m of that point's travel per force sample
    fin_up_limit: float = np.radians(35.0)  # rad: search for the touching angle below this

    @property
    def sample_dt(self) -> float:
        return self.sample / self.speed


def _distance_to_axis(pts: np.ndarray, origin: np.ndarray, axis: np.ndarray) -> float:
    a = axis / np.linalg.norm(axis)
    rel = pts - origin
    return float(np.linalg.norm(rel - np.outer(rel @ a, a), axis=1).max())


@dataclass(frozen=True)
class StrokePath:
    path: Path  # body-frame path of the fin from its touching pose
    surface: float  # m: the sand surface's height in the body frame
    fin_touch: float  # rad: fin joint angle where the fin's lowest point touches the surface
    start: tuple[float, float]  # (q_fin, q_base) of the path's start pose


def stroke_path(limb: Limb, outline: np.ndarray, spec: StrokeSpec) -> StrokePath:
    """The stroke of a fin with outline points (N, 3) in the fin frame (z = 0)."""
    bottom = limb.place(outline, spec.fin_down, spec.base_from)[:, 2].min()
    surface = float(bottom + spec.depth)
    lo, hi = spec.fin_down, spec.fin_up_limit
    if limb.place(outline, hi, spec.base_from)[:, 2].min() < surface:
        raise ValueError(f"stroke: the fin is still in the sand at fin angle {np.degrees(hi):.1f} deg")
    for _ in range(60):  # bisection: lowest point at the surface
        mid = 0.5 * (lo + hi)
        if limb.place(outline, mid, spec.base_from)[:, 2].min() < surface:
            lo = mid
        else:
            hi = mid
    touch = hi
    pose_down = limb.place(outline, spec.fin_down, spec.base_from)
    shoulder, base_axis = tuple(map(float, limb.shoulder)), tuple(map(float, limb.base_axis))
    r_fin = _distance_to_axis(pose_down, limb.joint_at(spec.base_from), limb.fin_axis_at(spec.base_from))
    r_base = _distance_to_axis(pose_down, np.asarray(shoulder), np.asarray(base_axis))
    dive, sweep = spec.fin_down - touch, spec.base_to - spec.base_from

    def fin_turn(q_base: float, angle: float) -> Turn:
        duration = abs(angle) * r_fin / spec.speed
        return Turn(tuple(limb.joint_at(q_base)), tuple(limb.fin_axis_at(q_base)), angle, duration)

    segments = (fin_turn(spec.base_from, dive), Turn(shoulder, base_axis, sweep, abs(sweep) * r_base / spec.speed),
                fin_turn(spec.base_to, -dive))
    return StrokePath(Path(segments), surface, touch, (touch, spec.base_from))


@dataclass(frozen=True)
class PlacedStroke:
    """A fin's stroke in a bed: the stroke moved up by dz so the bed's surface is where the stroke
    wants it, the fin's flat mesh in its own frame and where it starts."""

    stroke: StrokePath
    path: Path  # the stroke's path, moved up by dz
    dz: float  # m
    sheet: np.ndarray  # (T, 3, 3) m, fin frame
    mesh: np.ndarray  # (T, 3, 3) m, at the path's start
    pose: Pose  # the fin frame at the path's start


def place_stroke(limb: Limb, outline: Polygon, spec: StrokeSpec, surface: float, max_edge: float) -> PlacedStroke:
    """The stroke of a fin `outline` (fin frame, m) in a bed whose surface is at `surface` (m),
    meshed with triangle edges of about max_edge (m)."""
    pts = np.column_stack([np.asarray(outline.exterior.coords)[:-1], np.zeros(len(outline.exterior.coords) - 1)])
    sp = stroke_path(limb, pts, spec)
    dz = surface - sp.surface
    flat = sheet(outline, max_edge)
    mesh = limb.place(flat.reshape(-1, 3), *sp.start).reshape(-1, 3, 3) + [0.0, 0.0, dz]
    pose = Pose.of(lambda p: limb.place(p, *sp.start) + [0.0, 0.0, dz])
    return PlacedStroke(sp, sp.path.shifted(dz), dz, flat, mesh, pose)


def joint_angles(sp: StrokePath, path: Path, times: np.ndarray) -> np.ndarray:
    """(q_fin, q_base) (T, 2) rad of the limb at `times` (s) along the stroke `path` (sp.path or its
    played form): the plunge and the lift turn the fin joint, the sweep the base joint, each at a
    constant rate."""
    t = np.asarray(times, dtype=float)
    b = path.boundaries()
    plunge, sweep, lift = path.segments
    frac = [np.clip((t - b[i]) / max(b[i + 1] - b[i], 1e-300), 0.0, 1.0) for i in range(3)]
    return np.column_stack([sp.start[0] + plunge.angle * frac[0] + lift.angle * frac[2],
                            sp.start[1] + sweep.angle * frac[1]])


def immersed_backsweep(points: np.ndarray, areas: np.ndarray, path: Path, windows: np.ndarray,
                       surface: float) -> np.ndarray:
    """Backward (-x) displacement over each window of the fin's immersed area, weighted by depth x area
    (where RFT puts the load): (K,) m; NaN for a window with nothing below the surface."""
    out = np.full(len(windows), np.nan)
    for k, (t0, t1) in enumerate(np.asarray(windows, dtype=float)):
        p0, p1 = path.points(points, t0), path.points(points, t1)
        w = np.maximum(surface - 0.5 * (p0[:, 2] + p1[:, 2]), 0.0) * areas
        if w.sum() > 0:
            out[k] = float(np.sum(w * (p0[:, 0] - p1[:, 0])) / w.sum())
    return out


@dataclass(frozen=True)
class StrokeOutcome:
    impulse: float  # N s: forward impulse of both fins over the stroke
    lift_impulse: float  # N s: upward impulse of both fins
    peak_thrust: float  # N: both fins
    mean_thrust: float  # N: both fins, over the windows with part of the fin in the sand (touch to touch)
    displacement: float  # m: the anchored-fin estimate below


def outcome(windows: np.ndarray, force: np.ndarray, backsweep: np.ndarray, weight: float,
            belly_mu: float) -> StrokeOutcome:
    """What a stroke does for the body, from the force (K, 3) on one fin (the other mirrors it:
    thrust and lift double, sideways forces cancel).

    Displacement, anchored-fin estimate (the rigid-plastic limit of the simulator's quasi-static
    balance): in a window where the fins' thrust exceeds the belly's friction capacity
    mu_b max(W - lift, 0), the sand holds the fins and the body advances by the fins' immersed
    backward sweep; otherwise the fins slip and the body stays."""
    dt = windows[:, 1] - windows[:, 0]
    thrust, lift = 2.0 * force[:, 0], 2.0 * force[:, 2]
    holds = thrust > belly_mu * np.maximum(weight - lift, 0.0)
    wet = np.isfinite(backsweep)
    return StrokeOutcome(
        impulse=float(np.sum(thrust * dt)),
        lift_impulse=float(np.sum(lift * dt)),
        peak_thrust=float(thrust.max()) if len(thrust) else 0.0,
        mean_thrust=float(thrust[wet].mean()) if wet.any() else 0.0,
        displacement=float(np.sum(np.where(holds & wet, np.maximum(np.nan_to_num(backsweep), 0.0), 0.0))),
    )
