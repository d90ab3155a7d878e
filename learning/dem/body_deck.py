"""A LIGGGHTS deck that drives several meshes at once (the hull and both fins), each along its own
chain of screws, and reads the grains' force on every triangle of each (LIGGGHTS-PUBLIC 3.8 syntax,
SI units). A screw is a `fix move/mesh rotate` about a fixed line superposed with a `linear` slide
along that line (learning.dem.pose.screw): the two commute, so the superposition is exact."""
from __future__ import annotations

import shutil
from dataclasses import dataclass

import numpy as np

from learning.dem import deck
from learning.dem.geometry import Slide, Turn, write_stl
from learning.dem.runner import DemError, read_mesh_stress, run_deck
from learning.dem.simulation import Bed, Workspace, _bed


@dataclass(frozen=True)
class Segment:
    """One piece of a stretch: `steps` time steps, and per mesh its screw (turn, slide), either None."""

    steps: int
    motions: dict[str, tuple[Turn | None, Slide | None]]


def _moves(name: str, index: int, turn: Turn | None, slide: Slide | None, steps: int, dt: float) -> list[str]:
    out = []
    if turn is not None:
        axis = np.asarray(turn.axis, dtype=float)
        axis = axis / np.linalg.norm(axis) * (1.0 if turn.angle >= 0 else -1.0)
        period = 2.0 * np.pi * steps * dt / max(abs(turn.angle), 1e-300)
        o = turn.origin
        out.append(f"fix t{index}{name} all move/mesh mesh {name} rotate origin {o[0]:.12g} {o[1]:.12g} {o[2]:.12g} "
                   f"axis {axis[0]:.12g} {axis[1]:.12g} {axis[2]:.12g} period {period:.12g}")
    if slide is not None:
        v = np.asarray(slide.velocity, dtype=float) * slide.duration / (steps * dt)
        out.append(f"fix s{index}{name} all move/mesh mesh {name} linear {v[0]:.12g} {v[1]:.12g} {v[2]:.12g}")
    return out


def bodies_deck(bed: Bed, names: list[str], segments: list[Segment], sample_steps: int) -> str:
    """Read in.restart, put in the meshes <name>.stl, play the segments, dump every mesh's triangle
    loads every sample_steps steps to <name><step>.vtk; end with after.restart / after.dump with the
    meshes removed (the next stretch puts them in afresh)."""
    # the clock restarts at 0 (just before the first run, as LIGGGHTS wants it), so the dumps (every sample_steps) fall on the segments' ends
    lines = deck._header() + ["read_restart in.restart"] + deck._physics(
        bed.grains, bed.scale, bed.box, bed.dt, bed.grains.youngs)
    lines += [f"fix {n} all mesh/surface/stress file {n}.stl type 2" for n in names]
    lines += [f"fix walls all wall/gran {deck.CONTACT} mesh n_meshes {len(names)} meshes {' '.join(names)}",
              "fix integrate all nve/sphere", "thermo_style custom step atoms ke", "thermo 1000",
              "thermo_modify lost warn norm no"]
    lines += [f"dump d{n} all mesh/vtk {sample_steps} {n}*.vtk stresscomponents {n}" for n in names]
    for i, seg in enumerate(segments):
        fixes = []
        for n in names:
            turn, slide = seg.motions.get(n, (None, None))
            fixes += _moves(n, i, turn, slide, seg.steps, bed.dt)
        lines += fixes + (["reset_timestep 0"] if i == 0 else []) + [f"run {seg.steps}"] + [f"unfix {f.split()[1]}" for f in reversed(fixes)]
    lines += [f"undump d{n}" for n in names] + ["unfix walls"] + [f"unfix {n}" for n in reversed(names)]
    lines += ["write_restart after.restart", "write_dump all custom after.dump id type x y z radius", ""]
    return "\n".join(lines)


@dataclass(frozen=True)
class Loads:
    times: np.ndarray  # (N,) s from the start of the stretch
    centroids: dict[str, np.ndarray]  # name -> (N, T, 3) m, where each triangle was
    forces: dict[str, np.ndarray]  # name -> (N, T, 3) N of the grains on each triangle
    after: Bed
    seconds: float


def play(ws: Workspace, bed: Bed, meshes: dict[str, np.ndarray], segments: list[Segment], sample_steps: int,
         name: str, expected_end: dict[str, np.ndarray] | None = None) -> Loads:
    """Play the meshes (name -> triangles (T, 3, 3) m, world, at the stretch's start) through `bed`.
    expected_end (name -> triangles) checks that LIGGGHTS left every mesh where the screws should."""
    d = ws.directory(name)
    shutil.copy(bed.restart, d / "in.restart")
    names = list(meshes)
    for n, tri in meshes.items():
        write_stl(d / f"{n}.stl", tri, n)
    run = run_deck(d, bodies_deck(bed, names, segments, sample_steps), ws.exe)
    start = 0
    times, cents, forces = None, {}, {}
    for n in names:
        files = sorted(((int(f.stem[len(n):]), f) for f in d.glob(f"{n}*.vtk") if f.stem[len(n):].isdigit()))
        t, c, f = [], [], []
        last = None
        for step, path in files:
            tri, stress = read_mesh_stress(path)
            path.unlink()
            last = tri
            if step <= start:
                continue
            area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
            t.append((step - start) * bed.dt)
            c.append(tri.mean(axis=1))
            f.append(stress * area[:, None])
        if expected_end is not None and last is not None and np.abs(last - expected_end[n]).max() > 1e-5:
            raise DemError(f"{d}: mesh {n} ended {np.abs(last - expected_end[n]).max():.2e} m from where its "
                           f"screws should have taken it")
        times = np.asarray(t)
        cents[n], forces[n] = np.asarray(c).reshape(-1, len(meshes[n]), 3), np.asarray(f).reshape(-1, len(meshes[n]), 3)
    after = _bed(bed.grains, bed.scale, bed.box, bed.dt, d / "after.restart", d / "after.dump", run.seconds)
    if not ws.keep:  # a stretch's directory is not needed once its bed is read (its restart is)
        for f in d.glob("*.stl"):
            f.unlink()
    return Loads(times, cents, forces, after, run.seconds)
