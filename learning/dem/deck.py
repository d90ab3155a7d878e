"""LIGGGHTS input decks, written as text: a bed poured into a box, and an intruder mesh driven along a
path through a bed read from a restart file (LIGGGHTS-PUBLIC 3.8 command syntax; SI units).

Atom types: 1 grains, 2 the intruder (plate or fin), 3 the container. The container's walls are
frictionless, so each acts as a mirror plane rather than a rough boundary that holds the bed up."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from learning.dem.geometry import Path, Turn
from learning.dem.grains import CoarseGraining, Grains

CONTACT = "model hertz tangential history rolling_friction epsd2"
GRAVITY = 9.81  # m/s^2
CLOUD = 2.0  # the poured cloud reaches this many fill heights (solid fraction ~0.29 at insertion)
SEEDS = (15485863, 15485867, 32452843, 32452867, 49979687, 49979693, 67867967, 67867979)  # primes > 10000


@dataclass(frozen=True)
class Box:
    """The container's inside (m): x0..x1, y0..y1, floor at z = 0, grains poured to about `fill` high;
    `room` (m) more of the simulation domain beyond each side wall, for a mesh that swings out over it."""

    x0: float
    x1: float
    y0: float
    y1: float
    fill: float
    room: float = 0.0

    @property
    def area(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    def __post_init__(self) -> None:
        if not (self.x1 > self.x0 and self.y1 > self.y0 and self.fill > 0 and self.room >= 0):
            raise ValueError(f"box {self}: needs x1 > x0, y1 > y0, fill > 0 and room >= 0")


def _materials(grains: Grains, youngs: float) -> list[str]:
    mu, mw, mr = grains.friction, grains.wall_friction, grains.rolling_friction
    e = grains.restitution
    # pair matrices over types (grain, intruder, container): the container is frictionless
    friction = (mu, mw, 0.0, mw, mw, 0.0, 0.0, 0.0, 0.0)
    rolling = (mr, mr, 0.0, mr, mr, 0.0, 0.0, 0.0, 0.0)
    def values(vs) -> str:
        return " ".join(f"{v:g}" for v in vs)

    return [
        f"fix m1 all property/global youngsModulus peratomtype {values([youngs] * 3)}",
        f"fix m2 all property/global poissonsRatio peratomtype {values([grains.poisson] * 3)}",
        f"fix m3 all property/global coefficientRestitution peratomtypepair 3 {values([e] * 9)}",
        f"fix m4 all property/global coefficientFriction peratomtypepair 3 {values(friction)}",
        f"fix m5 all property/global coefficientRollingFriction peratomtypepair 3 {values(rolling)}",
    ]


def _physics(grains: Grains, scale: CoarseGraining, box: Box, dt: float, youngs: float) -> list[str]:
    skin = 0.25e-3 * scale.diameter_mm  # a quarter diameter: fewer neighbour pairs, rebuilds still rare
    walls = [("xlo", "xplane", box.x0), ("xhi", "xplane", box.x1), ("ylo", "yplane", box.y0),
             ("yhi", "yplane", box.y1), ("floor", "zplane", 0.0)]
    return ([f"neighbor {skin:.6g} bin", "neigh_modify delay 0"] + _materials(grains, youngs)
            + [f"pair_style gran {CONTACT}", "pair_coeff * *", f"timestep {dt:.6g}",
               f"fix gravity all gravity {GRAVITY} vector 0.0 0.0 -1.0"]
            + [f"fix wall_{name} all wall/gran {CONTACT} primitive type 3 {plane} {pos:.6g}"
               for name, plane, pos in walls])


def _header() -> list[str]:
    return ["atom_style granular", "atom_modify map array", "boundary f f f", "newton off",
            "communicate single vel yes", "units si"]


def domain(box: Box, scale: CoarseGraining) -> tuple[float, ...]:
    """The simulation box around the container: two diameters and the box's `room` beside the walls
    and a tall headroom above the fill, so no grain or mesh ever leaves it."""
    pad = 2e-3 * scale.diameter_mm + box.room
    return (box.x0 - pad, box.x1 + pad, box.y0 - pad, box.y1 + pad, -pad, 3.0 * box.fill + 0.05)


def pour_deck(grains: Grains, scale: CoarseGraining, box: Box, dt: float, steps: int, count: int,
              seed: int = 0) -> str:
    """Pour `count` grains into the box from rest in a loose cloud and let them settle for `steps`;
    writes bed.restart and bed.dump (id type x y z radius)."""
    radii = scale.radii_m(grains)
    lo = domain(box, scale)
    margin = float(radii.max()) * 1.05
    seeds = [SEEDS[(seed + k) % len(SEEDS)] for k in range(len(radii) + 3)]
    templates = [f"fix pts{k} all particletemplate/sphere {seeds[k]} atom_type 1 density constant "
                 f"{grains.density:g} radius constant {r:.6g}" for k, r in enumerate(radii)]
    weights = " ".join(f"pts{k} {w:g}" for k, w in enumerate(grains.class_mass_fractions))
    cloud_top = CLOUD * box.fill
    return "\n".join(_header() + [
        f"region domain block {lo[0]:.6g} {lo[1]:.6g} {lo[2]:.6g} {lo[3]:.6g} {lo[4]:.6g} {lo[5]:.6g} units box",
        "create_box 3 domain"] + _physics(grains, scale, box, dt, grains.youngs) + templates + [
        f"fix pdd all particledistribution/discrete {seeds[-3]} {len(radii)} {weights}",
        f"region cloud block {box.x0 + margin:.6g} {box.x1 - margin:.6g} {box.y0 + margin:.6g} "
        f"{box.y1 - margin:.6g} {margin:.6g} {cloud_top:.6g} units box",
        f"fix insert all insert/pack seed {seeds[-2]} distributiontemplate pdd maxattempt 200 insert_every once "
        f"overlapcheck yes all_in yes vel constant 0 0 0 region cloud particles_in_region {count}",
        "fix integrate all nve/sphere",
        "thermo_style custom step atoms ke", f"thermo {max(steps // 10, 1)}", "thermo_modify lost warn norm no",
        "run 1", "unfix insert", f"run {steps}",
        "write_restart bed.restart", "write_dump all custom bed.dump id type x y z radius", ""])


def _move(seg, index: int, dt: float) -> tuple[str, int]:
    """The `fix move/mesh` of one segment and its step count: durations are whole steps and the
    rate is set so the step count covers exactly the segment's angle or distance."""
    steps = max(int(round(seg.duration / dt)), 1)
    if isinstance(seg, Turn):
        axis = np.asarray(seg.axis, dtype=float)
        axis = axis / np.linalg.norm(axis) * (1.0 if seg.angle >= 0 else -1.0)
        period = 2.0 * np.pi * steps * dt / max(abs(seg.angle), 1e-300)
        o = seg.origin
        return (f"fix move{index} all move/mesh mesh intruder rotate origin {o[0]:.9g} {o[1]:.9g} {o[2]:.9g} "
                f"axis {axis[0]:.9g} {axis[1]:.9g} {axis[2]:.9g} period {period:.9g}"), steps
    v = np.asarray(seg.velocity, dtype=float) * seg.duration / (steps * dt)
    return f"fix move{index} all move/mesh mesh intruder linear {v[0]:.9g} {v[1]:.9g} {v[2]:.9g}", steps


def steps_of(path: Path, dt: float) -> list[int]:
    """Whole steps per segment, as the deck plays them."""
    return [_move(seg, i, dt)[1] for i, seg in enumerate(path.segments)]


def drive_deck(grains: Grains, scale: CoarseGraining, box: Box, dt: float, path: Path, sample_steps: int,
               youngs: float, restart_in: str, settle_steps: int = 0, keep_mesh: bool = False,
               mesh_file: str = "intruder.stl", load_steps: int = 0) -> str:
    """Read `restart_in`, put the intruder mesh in, drive it along `path` and write forces.txt: the
    force of the grains on the intruder (N, world axes) averaged over every `sample_steps` steps.
    Prints DRIVE_START <step> where the path begins. With load_steps, every load_steps steps of the
    drive the mesh and the grains' force per area on each of its triangles go to load<step>.vtk.
    Ends with after.restart and after.dump; with keep_mesh the restart holds the moved mesh (a later
    deck that loads the same mesh file continues from where it stopped), otherwise the mesh is
    removed first so the next deck starts afresh."""
    moves = [_move(seg, i, dt) for i, seg in enumerate(path.segments)]
    lines = _header() + [f"read_restart {restart_in}"] + _physics(grains, scale, box, dt, youngs) + [
        f"fix intruder all mesh/surface/stress file {mesh_file} type 2",
        f"fix intruder_wall all wall/gran {CONTACT} mesh n_meshes 1 meshes intruder",
        "fix integrate all nve/sphere",
        "thermo_style custom step atoms ke", "thermo 1000", "thermo_modify lost warn norm no"]
    if settle_steps:
        lines.append(f"run {settle_steps}")
    lines += ["variable start equal step", 'print "DRIVE_START ${start}"',
              f"fix forces all ave/time 1 {sample_steps} {sample_steps} f_intruder[1] f_intruder[2] "
              f"f_intruder[3] file forces.txt"]
    if load_steps:
        lines.append(f"dump loads all mesh/vtk {load_steps} load*.vtk stresscomponents intruder")
    for i, (move, steps) in enumerate(moves):
        lines += [move, f"run {steps}", f"unfix move{i}"]
    lines.append("unfix forces")
    if load_steps:
        lines.append("undump loads")
    if not keep_mesh:
        lines += ["unfix intruder_wall", "unfix intruder"]
    lines += ["write_restart after.restart", "write_dump all custom after.dump id type x y z radius", ""]
    return "\n".join(lines)
