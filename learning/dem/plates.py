"""Experiment 1: a flat plate at tilt beta plunged straight down, then moved along the direction gamma
(the experiment RFT was fitted from, Li, Zhang & Goldman 2013), in DEM beside the RFT table.

Protocol: the plate (Li's 3.81 x 2.54 x 0.64 cm) starts just above the surface, plunges at `speed`
to its centre depth `depth_turn` (the plunge is the gamma = 90 degree intrusion, read at several
depths), and from there moves `travel` along gamma; alpha = force / (area x centre depth) over the
last part of that travel. Motion is in the x-z plane with its horizontal part along +x, so RFT's
e (the horizontal unit vector along the velocity) is +x: alpha_x = -F_x / (A |z|), alpha_z = F_z / (A |z|).
beta > 0 raises the plate's +x end (the end leading the motion)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from learning.dem.deck import Box
from learning.dem.geometry import Path, Slide, plate_box, rotation_matrix
from learning.dem.simulation import Bed, Workspace, drive
from learning.sim.rft import alpha

CM = 100.0
LI_PLATE = (0.0254, 0.0381, 0.0064)  # m: length in the motion plane, width across it, thickness (Li et al. 2013)


@dataclass(frozen=True)
class PlateSetup:
    depth_turn: float = 0.025  # m: plate-centre depth where the plunge turns to gamma
    travel: float = 0.015  # m along gamma after the turn
    speed: float = 0.1  # m/s (quasi-static: rho v^2 ~ 5 Pa against ~ 2500 Pa per cm depth, docs/references.md#media-priors)
    sample: float = 0.001  # m of travel per force sample
    read_from: float = 0.4  # alpha from this fraction of the travel on (the force builds up over the first part)
    depths: tuple[float, ...] = (0.015, 0.025, 0.035)  # m: where the gamma = 90 intrusion is read
    depth_band: float = 0.005  # m: +- around each of those depths
    plunge_from: float = 0.4  # the plunge's alpha (and the DEM's zeta) from this fraction of depth_turn to it
    x_start: float = -0.01  # m: plate centre at the start
    margin: float = 0.03  # m: bed beyond the plate's reach on every side and below
    plate: tuple[float, float, float] = LI_PLATE

    @property
    def area(self) -> float:
        return self.plate[0] * self.plate[1]


def plate_bed_box(setup: PlateSetup) -> Box:
    """The container for every (beta, gamma) of the setup."""
    L, W, _ = setup.plate
    reach = 0.5 * np.hypot(L, setup.plate[2])
    deepest = max(max(setup.depths), setup.depth_turn + setup.travel) + reach
    return Box(setup.x_start - reach - setup.margin, setup.x_start + setup.travel + reach + setup.margin,
               -0.5 * W - setup.margin, 0.5 * W + setup.margin, deepest + setup.margin)


def plate_mesh(setup: PlateSetup, beta: float, centre: np.ndarray) -> np.ndarray:
    """The plate's triangles at tilt beta (rad) about y, centred at `centre`."""
    R = rotation_matrix((0.0, 1.0, 0.0), -beta)  # a rotation about +y by -beta raises the +x end
    return plate_box(*setup.plate) @ R.T + np.asarray(centre)


def half_height(setup: PlateSetup, beta: float) -> float:
    L, _, T = setup.plate
    return 0.5 * (L * abs(np.sin(beta)) + T * abs(np.cos(beta)))


@dataclass(frozen=True)
class PlateRun:
    beta: float
    gamma: float
    depth: np.ndarray  # (K,) m: plate-centre depth at each sample's midpoint
    alpha_x: np.ndarray  # (K,) N/cm^3
    alpha_z: np.ndarray
    travelled: np.ndarray  # (K,) m along the current direction (plunge: from the start)
    seconds: float


def _alphas(setup: PlateSetup, surface: float, start_z: float, gamma: float, windows, forces):
    """Per sample: centre depth, alpha_x, alpha_z (N/cm^3) and distance travelled."""
    mid = windows.mean(axis=1)
    dist = setup.speed * mid
    z = start_z - dist * np.sin(gamma)
    depth = surface - z
    area = setup.area * CM**2
    scale = np.where(depth > 0.002, 1.0 / (area * np.maximum(depth * CM, 1e-9)), np.nan)  # not read above 2 mm
    return depth, -forces[:, 0] * scale, forces[:, 2] * scale, dist


def plate_experiment(ws: Workspace, bed: Bed, setup: PlateSetup, beta: float, gammas: tuple[float, ...]
                     ) -> list[PlateRun]:
    """One plunge at tilt beta and, from its end, one run per gamma (rad). The first result is the
    plunge itself (gamma = 90 degrees from the surface to depth_turn)."""
    surface = bed.state.surface
    z0 = surface + half_height(setup, beta) + 0.5e-3 * bed.scale.diameter_mm
    z_turn = surface - setup.depth_turn
    plunge = Path((Slide((0.0, 0.0, -setup.speed), (z0 - z_turn) / setup.speed),))
    mesh = plate_mesh(setup, beta, np.array([setup.x_start, 0.0, z0]))
    dt_sample = setup.sample / setup.speed
    first = drive(ws, bed, mesh, plunge, dt_sample, keep_mesh=True, name=f"plunge-b{np.degrees(beta):+.0f}")
    d, ax, az, s = _alphas(setup, surface, z0, np.pi / 2, first.windows, first.forces)
    runs = [PlateRun(beta, np.pi / 2, d, ax, az, s, first.seconds)]
    z_start = z0 - setup.speed * first.path.duration
    for gamma in gammas:
        v = setup.speed * np.array([np.cos(gamma), 0.0, -np.sin(gamma)])
        path = Path((Slide(tuple(v), setup.travel / setup.speed),))
        run = drive(ws, first.after, None, path, dt_sample,
                    name=f"b{np.degrees(beta):+.0f}-g{np.degrees(gamma):+.0f}")
        d, ax, az, s = _alphas(setup, surface, z_start, gamma, run.windows, run.forces)
        runs.append(PlateRun(beta, gamma, d, ax, az, s, run.seconds))
    return runs


def steady_alpha(setup: PlateSetup, run: PlateRun) -> tuple[float, float, float]:
    """(alpha_x, alpha_z, mean depth) over the part of a travel past `read_from`."""
    keep = run.travelled >= setup.read_from * setup.travel
    return float(run.alpha_x[keep].mean()), float(run.alpha_z[keep].mean()), float(run.depth[keep].mean())


def _depth_weighted(runs: list[PlateRun], lo: float, hi: float) -> tuple[float, float, float, int]:
    """(alpha_x, alpha_z, mean depth, samples) of the gamma = 90 runs over centre depths lo..hi."""
    down = [r for r in runs if np.isclose(r.gamma, np.pi / 2)]
    depth = np.concatenate([r.depth for r in down])
    fx = np.concatenate([r.alpha_x * r.depth for r in down])  # force / area per cm of depth, x depth
    fz = np.concatenate([r.alpha_z * r.depth for r in down])
    band = (depth >= lo) & (depth <= hi) & np.isfinite(fz)
    if not band.any():
        return float("nan"), float("nan"), float("nan"), 0
    total = depth[band].sum()
    return float(fx[band].sum() / total), float(fz[band].sum() / total), float(depth[band].mean()), int(band.sum())


def plunge_alpha(setup: PlateSetup, runs: list[PlateRun]) -> tuple[float, float, float, int]:
    """The gamma = 90 alpha over the plunge from plunge_from x depth_turn to depth_turn (at least
    a centimetre of travel, so the force's stick-slip cycles of a few grain diameters average out)."""
    return _depth_weighted(runs, setup.plunge_from * setup.depth_turn, setup.depth_turn)


def alpha_at_depths(setup: PlateSetup, runs: list[PlateRun]) -> list[tuple[float, float, float, int]]:
    """The gamma = 90 degree intrusion (the plunge and its continuation) read in bands around each
    of setup.depths: (depth, alpha_x, alpha_z, samples) per depth that was reached, alpha as the
    ratio of the summed force to area x summed depth (a fit of F = alpha A |z| through the origin
    weighted by depth, less noisy than averaging the ratios)."""
    out = []
    for z in setup.depths:
        ax, az, _, n = _depth_weighted(runs, z - setup.depth_band, z + setup.depth_band)
        if n:
            out.append((z, ax, az, n))
    return out


def rft_alpha(beta: float, gamma: float, zeta: float, coef) -> tuple[float, float]:
    """The RFT table's (alpha_x, alpha_z) in N/cm^3."""
    ax, az = alpha(beta, gamma, np.asarray(coef))
    return float(ax) * zeta, float(az) * zeta
