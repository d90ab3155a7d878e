"""Experiment 4: a compliant fin in the DEM, bent by the simulator's own fin model.

The model is `learning.sim.fin.FinModel` (the stack's D from classical laminate theory, its Ritz modes
psi_k clamped along the mount line, the modal stiffness K; cm and N), put on the DEM's fin mesh: the
fin deflects along its unbent normal n by w(s) = sum_k a_k psi_k(s), s the span coordinate.

Coupling (staggered: partitioned and quasi-static): the path is cut into stretches of whole force
windows. In each, the fin's mesh bent by amplitudes a_in is driven through the bed; the grains' force
on every triangle, read every few steps and averaged over the stretch, is projected on the modes,
Q_k = sum_triangles (F . n) psi_k(s), the generalised force the simulator's balance uses; K a = Q
gives the amplitudes a_out that load bends the fin to. A stretch is iterated to a fixed point: run
again from the same bed with a_in = a_out until the tip deflection it was run with and the one its
load gives differ by less than the tolerance; that run's bed starts the next stretch, whose first
a_in is the last a_out. Between stretches the mesh changes shape at once (a step of the deflection's
change over one stretch); within one it moves rigidly. Units SI except the model's (cm, N)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from learning.dem.deck import steps_of
from learning.dem.geometry import Path, Pose
from learning.dem.simulation import Bed, Workspace, as_played, drive
from learning.sim.fin import FinModel

CM = 100.0  # cm per m


@dataclass(frozen=True)
class FinBending:
    """The fin model on a DEM mesh: fin-frame triangles (T, 3, 3) m, flat (z = 0)."""

    model: FinModel
    triangles: np.ndarray

    def _psi(self, span_m: np.ndarray) -> np.ndarray:
        return self.model.at(np.asarray(span_m) * CM)[0]  # (..., m)

    def deflected(self, a: np.ndarray) -> np.ndarray:
        """The mesh bent by amplitudes a (m,) cm: every vertex moved along the fin's normal by w(s)."""
        out = np.array(self.triangles, dtype=float)
        if self.model.modes:
            out[..., 2] += self._psi(out[..., 0].ravel()).reshape(out.shape[:2] + (-1,)) @ np.asarray(a) / CM
        return out

    def modal_load(self, normal_force: np.ndarray) -> np.ndarray:
        """Q (m,) N: the generalised force of triangle forces along the unbent normal, (N, T) N at N
        instants, averaged over them (each triangle's force at its centroid)."""
        f = np.asarray(normal_force, dtype=float).reshape(-1, len(self.triangles))
        if not self.model.modes or len(f) == 0:
            return np.zeros(self.model.modes)
        psi = self._psi(self.triangles[..., 0].mean(axis=1))  # (T, m)
        return (f @ psi).mean(axis=0)

    def amplitudes(self, Q: np.ndarray) -> np.ndarray:
        """The static solution K a = Q (cm)."""
        return np.linalg.solve(self.model.K, Q) if self.model.modes else np.zeros(0)

    def tip(self, a: np.ndarray) -> float:
        """The tip deflection (cm) along the normal."""
        return float(self.model.psi_tip @ a) if self.model.modes else 0.0


@dataclass(frozen=True)
class Coupling:
    """When a stretch's fixed point counts as reached: |tip out - tip in| <= max(floor, relative |tip out|)."""

    floor_cm: float
    relative: float = 0.1
    max_iterations: int = 3

    def __post_init__(self) -> None:
        if not (self.floor_cm >= 0 and self.relative >= 0 and self.max_iterations >= 1):
            raise ValueError(f"coupling {self}: needs floor_cm >= 0, relative >= 0, max_iterations >= 1")

    def converged(self, tip_in: float, tip_out: float) -> bool:
        return abs(tip_out - tip_in) <= max(self.floor_cm, self.relative * abs(tip_out))


@dataclass(frozen=True)
class FixedPoint:
    """One stretch iterated to its fixed point: what the accepted run was bent by and returned."""

    a_in: np.ndarray  # cm: the amplitudes the accepted run's mesh was bent by
    a_out: np.ndarray  # cm: the amplitudes its load bends the fin to
    tips: tuple[tuple[float, float], ...]  # per iteration: (tip it ran with, tip its load gives), cm
    converged: bool
    result: object  # what the accepted run returned besides its load


def settle_stretch(run, bending: FinBending, a_start: np.ndarray, coupling: Coupling) -> FixedPoint:
    """Iterate a stretch: run(mesh) drives the fin-frame mesh bent by a_in and returns (the force
    along the unbent normal on each triangle at N instants (N, T), anything else); a_in starts at
    a_start and becomes the a_out of its load until the two tips agree (`coupling`)."""
    a_in, tips = np.asarray(a_start, dtype=float), []
    for it in range(coupling.max_iterations):
        normal_force, result = run(bending.deflected(a_in))
        a_out = bending.amplitudes(bending.modal_load(normal_force))
        tips.append((bending.tip(a_in), bending.tip(a_out)))
        done = coupling.converged(*tips[-1])
        if done or it + 1 == coupling.max_iterations:
            return FixedPoint(a_in, a_out, tuple(tips), done, result)
        a_in = a_out
    raise AssertionError("unreachable: max_iterations >= 1")


@dataclass(frozen=True)
class Stretch:
    t0: float  # s: from the start of the path
    t1: float
    tips: tuple[tuple[float, float], ...]  # per iteration: (tip it ran with, tip its load bends the fin to), cm
    amplitudes: tuple[float, ...]  # cm: what the accepted run's mesh was bent by
    converged: bool
    sampled_force: tuple[float, float, float]  # N: the triangle loads' mean over the stretch ...
    mean_force: tuple[float, float, float]  # ... and the force windows' (the check of the sampling)
    seconds: float  # LIGGGHTS wall time, every iteration


@dataclass(frozen=True)
class CompliantStroke:
    windows: np.ndarray  # (K, 2) s from the start of the path
    forces: np.ndarray  # (K, 3) N on the fin
    tip: np.ndarray  # (K,) cm: the tip deflection the fin had in each window
    stretches: tuple[Stretch, ...]
    path: Path  # as played
    after: Bed
    seconds: float


def stretch_bounds(total_steps: int, window_steps: int, stretch_windows: int) -> list[tuple[int, int]]:
    """Stretches (first step, end step) of `stretch_windows` force windows each, the last one shorter."""
    per = max(int(stretch_windows), 1) * window_steps
    edges = list(range(0, total_steps, per)) + [total_steps]
    return list(zip(edges[:-1], edges[1:]))


def compliant_stroke(ws: Workspace, bed: Bed, bending: FinBending, pose: Pose, path: Path, sample_dt: float,
                     stretch_dt: float, load_dt: float, coupling: Coupling, name: str = "compliant") -> CompliantStroke:
    """Drive the fin (bending.triangles placed by `pose` at the path's start) along `path` through
    `bed`, bending it stretch by stretch as the module docstring says. A fin without modes is the
    rigid fin driven through the same stretches."""
    played = as_played(path, bed.dt)
    window = max(int(round(sample_dt / bed.dt)), 1)
    bounds = stretch_bounds(sum(steps_of(played, bed.dt)), window, int(round(stretch_dt / (window * bed.dt))))
    align = (-bed.step) % window  # force windows fall on multiples of their length: start the first on one
    a = np.zeros(bending.model.modes)
    current, windows, forces, tips, logs = bed, [], [], [], []
    for j, (s0, s1) in enumerate(bounds):
        t0, t1 = s0 * bed.dt, s1 * bed.dt
        R, d = played.transform(t0)
        piece = played.piece(t0, t1)
        runs = []

        def run(fin_mesh):
            out = drive(ws, current, pose.world(fin_mesh) @ R.T + d, piece, sample_dt, settle_steps=align if j == 0 else 0,
                        load_dt=load_dt, name=f"{name}-{j:02d}-{len(runs)}")
            runs.append(out.seconds)
            normals = np.array([played.transform(t0 + t)[0] @ pose.normal for t in out.load_times]).reshape(-1, 3)
            return np.einsum("ntk,nk->nt", out.loads, normals), out

        fixed = settle_stretch(run, bending, a, coupling)
        out = fixed.result
        dt = out.windows[:, 1] - out.windows[:, 0]
        mean = out.forces.T @ dt / dt.sum() if len(dt) else np.zeros(3)
        sampled = out.loads.sum(axis=1).mean(axis=0) if len(out.loads) else np.zeros(3)
        logs.append(Stretch(t0, t1, fixed.tips, tuple(map(float, fixed.a_in)), fixed.converged,
                            tuple(map(float, sampled)), tuple(map(float, mean)), float(sum(runs))))
        windows.append(out.windows + t0)
        forces.append(out.forces)
        tips.append(np.full(len(out.windows), bending.tip(fixed.a_in)))
        current, a = out.after, fixed.a_out
    return CompliantStroke(np.concatenate(windows), np.concatenate(forces), np.concatenate(tips), tuple(logs), played,
                           current, float(sum(s.seconds for s in logs)))
