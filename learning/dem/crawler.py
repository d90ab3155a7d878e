"""Experiment 5: the whole crawler free in the particle bed, its fins on the simulator's joint paths.

Coupling (staggered, quasi-static, as experiment 4's fin but for the body's six coordinates): the
joint path (`learning.protocol.command_path`, one command per control step) is cut into stretches.
In each, the hull and both fins are driven through the bed together: the fins by their joints, the
whole body along a predicted increment u of its pose (centre of mass and attitude, learning.dem.pose),
each mesh's motion a chain of screws (learning.dem.body_deck). The grains' force on every triangle
gives the wrench about the centre of mass over the stretch's last part (`read_from`); with the weight
it is the residual of the six balances. The stretch is rerun from the same bed with u corrected by
the residual over the ground's stiffness (learning.dem.pose.solve) until it balances or the
iterations run out; the accepted run's bed and pose start the next stretch, whose first guess is the
last one's residual correction. Before the gait the body is put down on the bed with its fins lifted (settling),
then the fins are lowered to the gait's first pose (entry). Units SI."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from learning.dem import deck
from learning.dem.body_deck import Segment, play
from learning.dem.body_mesh import BodyMesh, ground_stiffness
from learning.dem.pose import Balance, Pose, level, relative, screw, solve, step, weight_wrench, wrench
from learning.dem.runner import DemError
from learning.dem.simulation import Bed, Workspace



@dataclass(frozen=True)
class CrawlSetup:
    speed: float = 0.2  # m/s of the fastest point near the grains (quasi-static: the bulk density's rho v^2 ~ 22 Pa
    # against RFT's zeta |z| ~ 2500 Pa per cm of depth in poppy, learning.dem.grains.POPPY)
    max_segment_deg: float = 5.0  # a stretch's joint motion is cut into screws of at most this turn
    samples: int = 12  # load samples per stretch, at least
    read_from: float = 0.7  # the balance is read over the stretch's last 30 % (where the pose is nearly its end's)
    iterations: int = 3  # runs per stretch, at most
    settle_iterations: int = 6
    tol: float = 0.1  # of the weight on every balance row
    min_steps: int = 20  # per segment
    gap: float = 0.2  # grain diameters between the grains' tops and the belly where the body is put down
    per_step: int = 1  # stretches per control step

    def __post_init__(self) -> None:
        checks = (("speed", self.speed, 1e-3, 2.0), ("max_segment_deg", self.max_segment_deg, 0.5, 45.0),
                  ("samples", self.samples, 1, 1000), ("read_from", self.read_from, 0.0, 0.95),
                  ("iterations", self.iterations, 1, 20), ("settle_iterations", self.settle_iterations, 1, 50),
                  ("tol", self.tol, 1e-4, 10.0), ("per_step", self.per_step, 1, 20))
        for name, v, lo, hi in checks:
            if not lo <= v <= hi:
                raise ValueError(f"crawl setup: {name} = {v!r} must be in [{lo:g}, {hi:g}]")


@dataclass(frozen=True)
class Stretch:
    phase: str  # "settle", "entry" or "gait"
    step: int  # control step of the gait (-1 before it)
    q0: np.ndarray  # (4,) rad joints at the start ...
    q1: np.ndarray  # ... and at the end
    pose0: np.ndarray  # (6,) x y z roll pitch yaw of the body frame at the start (m, rad) ...
    pose1: np.ndarray  # ... and at the end
    u: np.ndarray  # (6,) the accepted increment about the centre of mass
    residual: np.ndarray  # (6,) its scaled residual (force / W, moment / (W L))
    iterations: int
    converged: bool
    hull_force: np.ndarray  # (3,) N, world, the stretch's mean
    fin_force: np.ndarray  # (3,) N, both fins, world, the stretch's mean
    seconds: float  # LIGGGHTS wall time, every run
    dem_time: float  # s of the accepted run


@dataclass
class Crawl:
    stretches: list[Stretch] = field(default_factory=list)
    bed: Bed | None = None

    @property
    def gait(self) -> list[Stretch]:
        return [s for s in self.stretches if s.phase == "gait"]


def _placements(body: BodyMesh, pose: Pose, q: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """(R, d) of each mesh's own frame in the world: the hull's body frame, each fin's fin frame."""
    out = {"hull": (pose.R, pose.o)}
    if len(body.fin):
        for name, side, (qf, qb) in (("finl", "left", (q[0], q[2])), ("finr", "right", (q[1], q[3]))):
            A, b = body.fin_pose(qf, qb, side)
            out[name] = (pose.R @ A, pose.R @ b + pose.o)
    return out


def _local(body: BodyMesh, name: str) -> np.ndarray:
    return body.hull if name == "hull" else body.fin


def stretch_plan(body: BodyMesh, pose: Pose, q0, q1, u, setup: CrawlSetup, dt: float, near_z: float
                 ) -> tuple[dict, list[Segment], int, dict, np.ndarray]:
    """The meshes at the start (name -> (T, 3, 3) world), the segments, the sample interval (steps),
    the meshes at the end, and the times (s) of the segment boundaries. A segment lasts as long as
    its fastest point below near_z (m) takes at `speed`, at least min_steps, in whole samples."""
    q0, q1, u = np.asarray(q0, float), np.asarray(q1, float), np.asarray(u, float)
    n = max(int(np.ceil(np.abs(q1 - q0).max() / np.radians(setup.max_segment_deg))), 1)
    frames = [_placements(body, pose.moved(s * u, body.com), q0 + s * (q1 - q0)) for s in np.linspace(0, 1, n + 1)]
    world = [{k: _local(body, k) @ R.T + d for k, (R, d) in f.items()} for f in frames]
    raw = []
    for j in range(n):
        far = 0.0
        for k in world[j]:
            a, b = world[j][k], world[j + 1][k]
            near = (a[..., 2] < near_z) | (b[..., 2] < near_z)
            if near.any():
                far = max(far, float(np.linalg.norm(b - a, axis=-1)[near].max()))
        raw.append(max(int(np.ceil(far / setup.speed / dt)), setup.min_steps))
    sample = max(min(sum(raw) // setup.samples, setup.min_steps), 1)  # every segment whole samples, none much longer
    steps = [int(np.ceil(r / sample)) * sample for r in raw]
    segments = []
    for j, st in enumerate(steps):
        motions = {k: screw(*relative(*frames[j][k], *frames[j + 1][k]), st * dt) for k in frames[j]}
        segments.append(Segment(st, motions))
    return world[0], segments, sample, world[-1], np.concatenate([[0.0], np.cumsum(steps)]) * dt


def measured(body: BodyMesh, loads, com0: np.ndarray, dcom: np.ndarray, duration: float, read_from: float
             ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(the grains' mean wrench (6,) about the moving centre of mass over the samples past
    read_from x duration, each mesh's mean force (3,) over the whole stretch)."""
    t = loads.times
    keep = t >= read_from * duration - 1e-12
    if not keep.any():
        keep = t >= t.max()
    total = np.zeros(6)
    for i in np.nonzero(keep)[0]:
        c = com0 + dcom * min(t[i] / duration, 1.0)
        for k in loads.forces:
            total += wrench(loads.centroids[k][i], loads.forces[k][i], c)
    mean = {k: f.sum(axis=1).mean(axis=0) if len(f) else np.zeros(3) for k, f in loads.forces.items()}
    return total / keep.sum(), mean


def crawl(ws: Workspace, bed: Bed, body: BodyMesh, q: np.ndarray, setup: CrawlSetup, external=None,
          name: str = "crawl", on_stretch=None) -> Crawl:
    """The body put down on `bed` and driven along the joint commands q (S + 1, 4) rad (command_path's
    rows; q[0] the gait's first pose). external (6,): a constant wrench on the body (N, N m about the
    centre of mass, world) during the gait. on_stretch(Stretch) is called as each stretch is accepted."""
    q = np.asarray(q, dtype=float)
    grains, d = bed.grains, bed.scale.diameter_mm * 1e-3
    k0 = ground_stiffness(body, grains.rft_zeta, grains.wall_friction, d)
    ext = np.zeros(6) if external is None else np.asarray(external, dtype=float)
    base = Balance(body.weight, body.length, tol=setup.tol, max_shift=max(0.5 * d, 0.01), max_turn=0.02)
    top = _grain_top(bed, body)
    lift = np.array([body.limb_up, body.limb_up, q[0, 2], q[0, 3]]) if len(body.fin) else q[0]
    z0 = top + setup.gap * d
    if len(body.fin) and z0 + body.fins_lowest(lift) < top + setup.gap * d:
        z0 = top + setup.gap * d - body.fins_lowest(lift)
    state = {"pose": level(z0), "bed": bed}
    out = Crawl()
    near_z = top + d

    def one(phase: str, index: int, qa, qb, u0, iterations: int, balance: Balance) -> np.ndarray:
        pose, current = state["pose"], state["bed"]
        com0 = pose.world(body.com)
        runs = []

        def run(u):
            meshes, segments, sample, end, bounds = stretch_plan(body, pose, qa, qb, u, setup, current.dt, near_z)
            _check_in_domain(meshes, end, current, phase, index)
            loads = play(ws, current, meshes, segments, sample, f"{name}-{len(out.stretches):03d}-{len(runs)}",
                         expected_end=end)
            runs.append(loads.seconds)
            w, forces = measured(body, loads, com0, np.asarray(u[:3]), bounds[-1], setup.read_from)
            return w + weight_wrench(body.mass_kg) + (ext if phase == "gait" else 0.0), (loads, forces, bounds[-1])

        fit = solve(run, u0, k0, balance, iterations)
        loads, forces, duration = fit.result
        new = pose.moved(fit.u, body.com)
        fins = sum((forces[k] for k in forces if k != "hull"), np.zeros(3))
        s = Stretch(phase, index, np.asarray(qa, float), np.asarray(qb, float), pose.coordinates(), new.coordinates(),
                    fit.u, balance.scaled(fit.residual), fit.iterations, fit.converged, forces["hull"], fins,
                    float(sum(runs)), float(duration))
        out.stretches.append(s)
        state.update(pose=new, bed=loads.after)
        _check_on_bed(body, new, bed.box, phase, index)
        if on_stretch is not None:
            on_stretch(s)
        # the next stretch's first guess: the body at rest (quasi-static: no motion without a cause) moved by
        # what this stretch left unbalanced (one step of the iteration); over a ground that did not carry the
        # hull the step is `soften` times longer (it has yet to reach the grains)
        airborne = forces["hull"][2] < 0.1 * body.weight
        return step(np.zeros(6), fit.residual, k0 / balance.soften if airborne else k0, balance)

    settle = dataclasses.replace(base, max_shift=max(setup.gap * d + 0.25 * d, 1e-4))
    settle_u = np.array([0, 0, -(setup.gap * d + body.weight / k0[2, 2]), 0, 0, 0])
    one("settle", -1, lift, lift, settle_u, setup.settle_iterations, settle)
    u = np.zeros(6)
    if len(body.fin):
        u = one("entry", -1, lift, q[0], u, setup.iterations, base)
    for k in range(len(q) - 1):
        for j in range(setup.per_step):
            qa = q[k] + (q[k + 1] - q[k]) * j / setup.per_step
            qb = q[k] + (q[k + 1] - q[k]) * (j + 1) / setup.per_step
            sweep = _sweep_bound(body, qa, qb)
            bal = dataclasses.replace(base, max_shift=max(base.max_shift, 0.6 * sweep))
            u = one("gait", k, qa, qb, u, setup.iterations, bal)
    out.bed = state["bed"]
    return out


def _check_on_bed(body: BodyMesh, pose: Pose, box, phase: str, index: int) -> None:
    """DemError when the hull's footprint has left the container (the experiment cannot go on)."""
    xy = pose.world(body.hull.reshape(-1, 3))[:, :2]
    if xy[:, 0].min() < box.x0 or xy[:, 0].max() > box.x1 or xy[:, 1].min() < box.y0 or xy[:, 1].max() > box.y1:
        raise DemError(f"the body left the bed in the {phase} at step {index} (frame at x = {100 * pose.o[0]:.1f}, "
                       f"y = {100 * pose.o[1]:.1f} cm)")


def _check_in_domain(start: dict, end: dict, bed: Bed, phase: str, index: int) -> None:
    """DemError naming the mesh when a stretch would take it through the container's floor or out of
    the simulation domain (LIGGGHTS would stop with "mesh elements have been lost")."""
    lo = deck.domain(bed.box, bed.scale)
    for name in start:
        p = np.concatenate([start[name].reshape(-1, 3), end[name].reshape(-1, 3)])
        if p[:, 2].min() < 0.0:
            raise DemError(f"{name} would reach {100 * p[:, 2].min():.1f} cm below the container's floor in the "
                           f"{phase} at step {index} (the bed is too shallow for this pose)")
        out = [(ax, v) for ax, v in (("x", p[:, 0].min() - lo[0]), ("x", lo[1] - p[:, 0].max()),
                                     ("y", p[:, 1].min() - lo[2]), ("y", lo[3] - p[:, 1].max())) if v < 0]
        if out:
            raise DemError(f"{name} would leave the simulation domain along {out[0][0]} by {-100 * out[0][1]:.1f} cm "
                           f"in the {phase} at step {index}")


def _grain_top(bed: Bed, body: BodyMesh) -> float:
    """The highest grain top (m) under the hull's footprint (the body is put down on it)."""
    x0, y0 = body.hull[..., 0].min(), body.hull[..., 1].min()
    x1, y1 = body.hull[..., 0].max(), body.hull[..., 1].max()
    under = (bed.xyz[:, 0] > x0) & (bed.xyz[:, 0] < x1) & (bed.xyz[:, 1] > y0) & (bed.xyz[:, 1] < y1)
    tops = bed.xyz[under, 2] + bed.radius[under]
    return float(tops.max()) if len(tops) else float(bed.state.surface)


def _sweep_bound(body: BodyMesh, qa, qb) -> float:
    """The largest displacement (m) of a fin point relative to the body between joints qa and qb."""
    if not len(body.fin):
        return 0.0
    pts = body.fin_outline
    far = 0.0
    for side, i, j in (("left", 0, 2), ("right", 1, 3)):
        A0, b0 = body.fin_pose(qa[i], qa[j], side)
        A1, b1 = body.fin_pose(qb[i], qb[j], side)
        far = max(far, float(np.linalg.norm(pts @ A1.T + b1 - pts @ A0.T - b0, axis=1).max()))
    return far
