"""Beds and drives: pour a bed once, then drive intruders through copies of it, each LIGGGHTS run in
its own directory of a temporary workspace that is removed afterwards."""
from __future__ import annotations

import dataclasses
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path as FilePath

import numpy as np

from learning.dem import deck
from learning.dem.bed import BedState, bed_state
from learning.dem.deck import Box
from learning.dem.geometry import Path, Slide, Turn, write_stl
from learning.dem.grains import CoarseGraining, Grains, timestep
from learning.dem.runner import DemError, read_averages, read_dump, read_mesh_stress, run_deck

SETTLE_S = 0.1  # s of settling after the grains have fallen (kinetic energy per grain then ~1e-4 m g d)
CLOUD_PACKING = 0.58  # expected poured packing, to size the grain count for a fill height


class Workspace:
    """A temporary directory for LIGGGHTS runs (removed on close) and the executable to use."""

    def __init__(self, exe: str | None = None, keep: bool = False):
        self.exe = exe
        self.keep = keep
        self.root = FilePath(tempfile.mkdtemp(prefix="chelonia-dem-"))
        self._count = 0

    def directory(self, name: str) -> FilePath:
        self._count += 1
        d = self.root / f"{self._count:03d}-{name}"
        d.mkdir()
        return d

    def close(self) -> None:
        if not self.keep:
            shutil.rmtree(self.root, ignore_errors=True)

    def __enter__(self) -> "Workspace":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass(frozen=True)
class Bed:
    """A settled (or driven-through) bed: its restart file and state."""

    grains: Grains
    scale: CoarseGraining
    box: Box
    dt: float
    restart: FilePath
    state: BedState
    xyz: np.ndarray  # (N, 3) m grain centres
    radius: np.ndarray  # (N,) m
    seconds: float  # LIGGGHTS wall time that made it
    mesh: np.ndarray | None = None  # the intruder mesh the restart still holds (a drive continues it)
    step: int = 0  # the time step the restart was written at

    @property
    def column(self) -> tuple[float, float, float, float]:
        """The container's inside less three diameters along every wall: where the bed is measured."""
        m = 3e-3 * self.scale.diameter_mm
        b = self.box
        return (b.x0 + m, b.x1 - m, b.y0 + m, b.y1 - m)


def grain_count(grains: Grains, scale: CoarseGraining, box: Box) -> int:
    """Grains that fill the box to `box.fill` at the expected poured packing."""
    r = scale.radii_m(grains)
    mass = np.asarray(grains.class_mass_fractions)
    number = mass / r**3  # number fractions from mass fractions
    mean_volume = float(np.sum(number / number.sum() * 4.0 / 3.0 * np.pi * r**3))
    return int(round(CLOUD_PACKING * box.area * box.fill / mean_volume))


def pour(ws: Workspace, grains: Grains, scale: CoarseGraining, box: Box, seed: int = 0) -> Bed:
    """Pour and settle a bed (grains fall from a loose cloud up to deck.CLOUD fill heights)."""
    dt = timestep(grains, scale)
    fall = np.sqrt(2.0 * deck.CLOUD * box.fill / deck.GRAVITY)
    steps = int(round((fall + SETTLE_S) / dt))
    count = grain_count(grains, scale, box)
    d = ws.directory(f"pour-{grains.name}")
    run = run_deck(d, deck.pour_deck(grains, scale, box, dt, steps, count, seed), ws.exe)
    return _bed(grains, scale, box, dt, d / "bed.restart", d / "bed.dump", run.seconds)


def _bed(grains, scale, box, dt, restart, dump, seconds, mesh=None) -> Bed:
    atoms = read_dump(dump)
    xyz = np.column_stack([atoms["x"], atoms["y"], atoms["z"]])
    radius = atoms["radius"]
    m = 3e-3 * scale.diameter_mm
    state = bed_state(xyz, radius, (box.x0 + m, box.x1 - m, box.y0 + m, box.y1 - m))
    return Bed(grains, scale, box, dt, restart, state, xyz, radius, seconds, mesh, int(atoms["step"]))


@dataclass(frozen=True)
class Drive:
    windows: np.ndarray  # (K, 2) s: start and end of each force sample, from the start of the path
    forces: np.ndarray  # (K, 3) N: mean force of the grains on the intruder over each window
    path: Path  # the path as played (whole time steps)
    after: Bed  # the bed when the path ended
    seconds: float
    load_times: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (N,) s from the start of the path
    loads: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))  # (N, T, 3) N per triangle then


def as_played(path: Path, dt: float) -> Path:
    """The path with each segment's duration rounded to whole steps, as the deck plays it."""
    steps = deck.steps_of(path, dt)
    return Path(tuple(dataclasses.replace(seg, duration=n * dt) if isinstance(seg, (Turn, Slide)) else seg
                      for seg, n in zip(path.segments, steps)))


def drive(ws: Workspace, bed: Bed, triangles: np.ndarray | None, path: Path, sample_dt: float,
          settle: float = 0.0, keep_mesh: bool = False, name: str = "drive", settle_steps: int | None = None,
          load_dt: float = 0.0) -> Drive:
    """Drive an intruder (triangles (T, 3, 3) m, world pose at the path's start) through `bed`.
    triangles None continues the mesh the bed's restart holds (a bed from a keep_mesh drive).
    settle_steps (if given) replaces `settle`; with load_dt the force of the grains on every
    triangle is read every load_dt seconds of the drive (Drive.loads)."""
    mesh = bed.mesh if triangles is None else np.asarray(triangles, dtype=float)
    if mesh is None:
        raise ValueError("drive: no intruder given and the bed holds none")
    if triangles is not None and bed.mesh is not None:
        raise ValueError("drive: the bed's restart holds an intruder; continue it (triangles=None)")
    d = ws.directory(name)
    shutil.copy(bed.restart, d / "in.restart")
    write_stl(d / "intruder.stl", mesh)
    sample = max(int(round(sample_dt / bed.dt)), 1)
    if settle_steps is None:
        settle_steps = int(round(settle / bed.dt))
    load_steps = max(int(round(load_dt / bed.dt)), 1) if load_dt > 0 else 0
    text = deck.drive_deck(bed.grains, bed.scale, bed.box, bed.dt, path, sample, bed.grains.youngs, "in.restart",
                           settle_steps=settle_steps, keep_mesh=keep_mesh, load_steps=load_steps)
    run = run_deck(d, text, ws.exe)
    start = _drive_start((d / "screen.txt").read_text(errors="replace"))
    steps, values = read_averages(d / "forces.txt")
    if len(steps) == 0:
        raise DemError(f"LIGGGHTS wrote no forces in {d}")
    windows = np.column_stack([steps - sample - start, steps - start]) * bed.dt
    after = _bed(bed.grains, bed.scale, bed.box, bed.dt, d / "after.restart", d / "after.dump", run.seconds,
                 mesh if keep_mesh else None)
    played = as_played(path, bed.dt)
    times, loads = _triangle_loads(d, start, mesh, played, bed.dt) if load_steps else (np.zeros(0),
                                                                                       np.zeros((0, len(mesh), 3)))
    return Drive(windows, values[:, :3], played, after, run.seconds, times, loads)


def _triangle_loads(d: FilePath, start: int, mesh: np.ndarray, played: Path, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(times after the start (N,) s, force on each triangle (N, T, 3)) from the drive's load dumps,
    each removed once read (a stroke writes thousands); every dumped triangle is checked to be where
    the path put the mesh's triangle of that index."""
    files = sorted(((int(f.stem[len("load"):]), f) for f in d.glob("load*.vtk")), key=lambda sf: sf[0])
    times, loads = [], []
    for step, f in files:
        tri, stress = read_mesh_stress(f)
        f.unlink()
        if step <= start:
            continue
        t = (step - start) * dt
        if tri.shape != mesh.shape or np.abs(tri - played.points(mesh, t)).max() > 1e-5:
            raise DemError(f"{f}: its triangles are not the intruder's where the path put it at {t:.4f} s")
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        times.append(t)
        loads.append(stress * area[:, None])
    return np.asarray(times, dtype=float), np.asarray(loads).reshape(-1, len(mesh), 3)


def _drive_start(screen: str) -> int:
    for line in screen.splitlines():
        if line.startswith("DRIVE_START"):
            return int(line.split()[1])
    raise DemError("LIGGGHTS output lacks the drive's start step")
