"""The quasi-static crawler: joint trajectories in, body motion out, batched over rollouts.

Model (granular-rft.md, "a fast quasi-static crawler model"):
- Kinematics: body pose . shoulder . R(base axis, q_base) . fin joint . R(fin axis, q_fin) . fin frame
  (kernel.fin_kinematics); each fin is rasterised into area elements that follow its outline; the
  right limb mirrors the left.
- Each joint segment q_t -> q_t+1 (the trajectory is closed: q_T-1 -> q_0) is split into sub-steps,
  each evaluated at its midpoint with the elements' displacement = chain derivative x joint increment.
  Per sub-step the body's planar increment (dx, dy, dyaw) and its height h solve
      sum of fin RFT forces + apex RFT + belly support k_b max(0, -h) + belly friction = weight,
  in x, y, yaw moment and z. Element forces use the element's displacement over the sub-step
  (rate independent) and are regularised by |d| / sqrt(|d|^2 + eps^2), with eps a fraction of the
  sub-step's largest fin displacement, so a finer sub-division of the same path converges and a
  held pose yields nothing. The body height is a static equilibrium variable: its change does not
  move the elements through the sand. An element's depth is its mean depth over its area (its
  depth varies linearly across its span and its chord extents), so it enters the sand smoothly.
- On homogeneous ground the sub-steps are independent; each rollout's are solved in order, each
  from its predecessor's solution, rollouts in parallel. Heterogeneous ground (desert) is solved
  by fixed-point passes over the body path.
Units inside: cm, N, rad.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from shapely.geometry import Polygon, box

from learning.sim.media import Fields, Medium, sample_fields
from learning.sim.morphology import JOINTS, Morphology
from learning.sim.kernel import assemble, disturbance, fin_forces, fin_kinematics, solve_systems, world_points
from learning.sim.rft import plate_angles, tilt_terms

G = 9.81  # m/s^2
SAND_MARGIN = 5.0  # elements higher than 5 static sinkages above the surface are left out of the balance
BELLY_SMOOTH = 0.2  # the belly's support is rounded over +-0.2 static sinkages where it lifts off
STEP_CLAMP = 3.0  # a sub-step moves the body at most 3x the largest fin displacement


@dataclass(frozen=True)
class SimConfig:
    substeps: int = 2  # sub-steps per joint segment
    quadrature: str = "midpoint"  # midpoint | gauss2 (two Gauss points per sub-step)
    fin_grid: tuple[int, int] = (6, 5)  # fin elements: strips along the span, bands across each strip
    belly_grid: tuple[int, int] = (3, 2)
    apex_grid: tuple[int, int] = (2, 3)  # along the flap, across it
    newton_iters: int = 25
    tol: float = 1e-8  # on the residual, in units of the weight
    picard_passes: int = 6  # heterogeneous ground: passes over the body path
    picard_tol_cm: float = 1e-4
    dtype: str = "float64"

    def __post_init__(self) -> None:
        if self.substeps < 1 or min(self.fin_grid) < 1 or min(self.belly_grid) < 1 or min(self.apex_grid) < 1:
            raise ValueError(f"SimConfig: substeps and grids must be >= 1 (got {self})")
        if self.quadrature not in ("midpoint", "gauss2"):
            raise ValueError(f"SimConfig.quadrature {self.quadrature!r}: midpoint or gauss2")
        if self.dtype not in ("float64", "float32"):
            raise ValueError(f"SimConfig.dtype {self.dtype!r}: float64 or float32")


def raster(poly: Polygon, nx: int, ny: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Area elements of a polygon: nx strips across x, each strip's piece of the polygon cut into ny
    bands across its own y extent (a grid that follows the outline). Returns centroids (E, 2),
    areas (E,) and the extents (E, 2) of each element (`equivalent_extent`), over which its depth
    below the sand is spread."""
    x0, _, x1, _ = poly.bounds
    xs = np.linspace(x0, x1, nx + 1)
    cents, areas, sizes = [], [], []
    for i in range(nx):
        strip = poly.intersection(box(xs[i], -1e9, xs[i + 1], 1e9))
        if strip.is_empty:
            continue
        _, y0, _, y1 = strip.bounds
        ys = np.linspace(y0, y1, ny + 1)
        for j in range(ny):
            piece = strip.intersection(box(xs[i], ys[j], xs[i + 1], ys[j + 1]))
            if piece.area > 1e-12 * poly.area:
                c = piece.centroid
                cents.append((c.x, c.y))
                areas.append(piece.area)
                sizes.append(equivalent_extent(piece))
    return np.array(cents), np.array(areas), np.array(sizes)


def equivalent_extent(piece) -> tuple[float, float]:
    """Side lengths (x, y) of the rectangle with the piece's second moments about its centroid:
    sqrt(12 var) per axis, the piece's bounding box for a rectangle, less for a sliver."""
    total = np.zeros(5)  # area, Sx, Sy, Sxx, Syy (Green's theorem over every ring; holes count negative)
    polygons = [g for g in getattr(piece, "geoms", [piece]) if g.geom_type == "Polygon"]
    for g in polygons:
        for k, ring in enumerate([g.exterior, *g.interiors]):
            xy = np.asarray(ring.coords)
            x0, y0, x1, y1 = xy[:-1, 0], xy[:-1, 1], xy[1:, 0], xy[1:, 1]
            cross = x0 * y1 - x1 * y0
            sign = 1.0 if ring.is_ccw == (k == 0) else -1.0
            total += sign * np.array([cross.sum() / 2, ((x0 + x1) * cross).sum() / 6, ((y0 + y1) * cross).sum() / 6,
                                      ((x0 * x0 + x0 * x1 + x1 * x1) * cross).sum() / 12,
                                      ((y0 * y0 + y0 * y1 + y1 * y1) * cross).sum() / 12])
    a, sx, sy, sxx, syy = total
    vx, vy = max(sxx / a - (sx / a) ** 2, 0.0), max(syy / a - (sy / a) ** 2, 0.0)
    return float(np.sqrt(12 * vx)), float(np.sqrt(12 * vy))


def unit(axis) -> np.ndarray:
    a = np.asarray(axis, dtype=float)
    return a / np.linalg.norm(a)


@dataclass
class SimResult:
    reward: np.ndarray  # (H,) forward displacement, cm
    path: np.ndarray  # (H, S+1, 3) body x, y (cm), yaw (rad) after each sub-step
    sinkage: np.ndarray  # (H, S) body height h, cm (negative: sunk)
    fin_force: np.ndarray  # (H, S, 3) total fin force on the body, N
    belly_load: np.ndarray  # (H, S) belly support, N
    converged: np.ndarray  # (H,) every sub-step solved to tolerance


class QVError(ValueError):
    """Joint targets that are not finite or outside the joint limits."""


@dataclass
class Crawler:
    morphology: Morphology
    medium: Medium
    config: SimConfig = field(default_factory=SimConfig)

    def __post_init__(self) -> None:
        m, cfg = self.morphology, self.config
        cm = 0.1
        fin = Polygon(np.asarray(m.fin_mm) * cm)
        self.fin_pts, self.fin_area, self.fin_size = raster(fin, *cfg.fin_grid)  # fin frame, cm
        belly = Polygon(np.asarray(m.belly_mm) * cm)
        self.belly_area = belly.area
        pts, areas, _ = raster(belly, *cfg.belly_grid)
        self.belly_pts, self.belly_share = pts, areas / areas.sum()
        # apex flap: the upturned plate ahead of its hinge
        na, nw = cfg.apex_grid
        L, Wd, th = m.apex_length_mm * cm, m.apex_width_mm * cm, np.radians(m.apex_upturn_deg)
        u = (np.arange(na) + 0.5) / na * L
        v = (np.arange(nw) + 0.5) / nw * Wd - Wd / 2
        U, V = np.meshgrid(u, v, indexing="ij")
        self.apex_pts = np.stack([m.apex_hinge_x_mm * cm + U.ravel() * np.cos(th), V.ravel(),
                                  U.ravel() * np.sin(th)], axis=-1)
        self.apex_area = np.full(len(self.apex_pts), L * Wd / (na * nw))
        self.apex_normal = np.array([-np.sin(th), 0.0, np.cos(th)])
        self.apex_half_height = np.full(len(self.apex_pts), 0.5 * L / na * np.sin(th))
        self.weight = m.mass_kg * G
        self.shoulder = np.asarray(m.shoulder_mm) * cm
        self.joint = np.asarray(m.fin_joint_mm) * cm
        self.frame = np.asarray(m.fin_frame, dtype=float).T  # columns -> matrix
        self.limits = np.asarray(m.limits_rad, dtype=float)
        self.length_cm = float(np.ptp(np.asarray(m.belly_mm)[:, 0]) * cm)

    # kinematics -------------------------------------------------------------------------------------
    def check(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.ndim != 3 or q.shape[2] != 4:
            raise QVError(f"q: shape {q.shape}, expected (H, T, 4) joint angles in {JOINTS}")
        if q.shape[1] < 2:
            raise QVError(f"q: {q.shape[1]} time steps; need at least 2")
        if not np.all(np.isfinite(q)):
            h, t, j = np.argwhere(~np.isfinite(q))[0]
            raise QVError(f"q[{h}, {t}, {j}] = {q[h, t, j]}: joint targets must be finite ({JOINTS[j]})")
        lo, hi = self.limits[:, 0] - 1e-9, self.limits[:, 1] + 1e-9
        bad = (q < lo) | (q > hi)
        if bad.any():
            h, t, j = np.argwhere(bad)[0]
            raise QVError(f"q[{h}, {t}, {j}] = {q[h, t, j]:.4f} rad: outside the {JOINTS[j]} limits "
                          f"[{self.limits[j, 0]:.4f}, {self.limits[j, 1]:.4f}] rad")
        return q

    def stations(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Quadrature along the closed joint path: the joint angles (H, S, 4) and joint increments
        (H, S, 4) of every sub-step, and the segment each belongs to (S,). Each joint segment
        q_t -> q_t+1 is cut into `substeps` equal parts, evaluated at their midpoints or at two
        Gauss points each (quadrature = gauss2)."""
        loop = np.concatenate([q, q[:, :1]], axis=1)
        n = self.config.substeps
        if self.config.quadrature == "gauss2":
            g = 0.5 / np.sqrt(3.0)
            f = np.concatenate([[(j + 0.5 - g) / n, (j + 0.5 + g) / n] for j in range(n)])
            w = np.full(2 * n, 0.5 / n)
        else:
            f = (np.arange(n) + 0.5) / n
            w = np.full(n, 1.0 / n)
        a, b = loop[:, :-1, None, :], loop[:, 1:, None, :]
        H, T = q.shape[0], q.shape[1]
        at = (a * (1 - f[None, None, :, None]) + b * f[None, None, :, None]).reshape(H, -1, 4)
        dq = ((b - a) * w[None, None, :, None]).reshape(H, -1, 4)
        return at, dq, np.repeat(np.arange(T), len(f))

    # the rollout ----------------------------------------------------------------------------------
    def simulate(self, q: np.ndarray, rng: np.random.Generator | None = None) -> SimResult:
        """Run H trajectories q (H, T, 4) rad; rng draws the ground of heterogeneous media."""
        q = self.check(q)
        cfg = self.config
        H = q.shape[0]
        at, dq, segment = self.stations(q)  # (H, S, 4)
        S = at.shape[1]
        B = H * S
        E = len(self.fin_pts)
        P, V = np.empty((H, S, 2, E, 3)), np.empty((H, S, 2, E, 3))
        Nrm, Hz = np.empty((H, S, 2, 3)), np.empty((H, S, 2, E, 2))
        m = self.morphology
        fin_kinematics(at, dq, self.shoulder, self.joint, unit(m.base_axis), unit(m.fin_axis), self.frame,
                       self.fin_pts, self.fin_size, P, V, Nrm, Hz)
        mid = P.reshape(B, 2 * E, 3)
        delta = V.reshape(B, 2 * E, 3)
        hz = Hz.reshape(B, 2 * E, 2)
        e2b, c2b, s2b = plate_angles(Nrm.reshape(B, 2, 3))  # per fin and sub-step
        coef = np.asarray(self.medium.coef)
        ab = tilt_terms(coef, c2b, s2b)  # (B, 2, 6)
        ae2, ac2, as2 = plate_angles(self.apex_normal[None])
        apex_ab = tilt_terms(coef, ac2, as2)[0]
        D = np.max(np.linalg.norm(delta, axis=-1), axis=-1)  # (B,) largest fin displacement
        eps = self.medium.eps_rel * D + self.medium.eps_floor_cm
        fields = sample_fields(self.medium, rng if rng is not None else np.random.default_rng(0), H)
        zeta0 = self.medium.zeta * self.medium.day_factor
        sink = self.weight / (zeta0 * self.belly_area)  # static sinkage of the belly alone
        Dn = D + self.medium.eps_floor_cm
        scale = np.stack([Dn, Dn, Dn / self.length_cm, np.full(B, max(sink, 1e-3))], axis=1)
        cold = np.zeros((B, 4))  # at rest, the belly at its static sinkage
        cold[:, 3] = -sink
        u = cold
        pose = np.zeros((H, S + 1, 3))
        model = np.array([self.medium.belly_mu, self.weight, self.length_cm, float(np.sum(coef[5:8]))])
        belly = np.column_stack([self.belly_pts, self.belly_share])
        na = len(self.apex_pts)
        margin = SAND_MARGIN * sink
        fin_area = np.tile(self.fin_area, 2)
        passes = cfg.picard_passes if (fields is not None or self.medium.kappa > 0) else 1
        disturbed = None
        xy = self._world(pose, mid) if fields is not None else None  # elements along the current path
        for k_pass in range(passes):
            zeta, belly_zeta, surface = self._ground(fields, pose, xy, zeta0, disturbed)
            zeta = np.broadcast_to(np.asarray(zeta, dtype=float), (B, 2 * E + na))
            surface = np.broadcast_to(np.asarray(surface, dtype=float), (B, 2 * E + na))
            sys_f = np.column_stack([eps, np.broadcast_to(belly_zeta * self.belly_area, (B,)),
                                     np.full(B, BELLY_SMOOTH * sink)])
            # the first pass starts each sub-step from the one before it; later ones from the last pass
            chain = S if k_pass == 0 else 1
            while True:
                start, el, is_fin = assemble(mid, delta, hz, e2b, ab, fin_area, E, self.apex_pts, self.apex_half_height,
                                             ae2[0], apex_ab, self.apex_area, zeta, surface, margin)
                u, norm = self._solve(start, el, sys_f, belly, model, u, cold, scale, chain)
                deepest = -float(np.min(u[:, 3]))
                if deepest <= 0.5 * margin:
                    break
                # sank toward the cut-off: keep every element the body could reach and solve again
                margin, chain = 4.0 * deepest, 1
            new_pose = self._integrate(u.reshape(H, S, 4))
            change = np.max(np.abs(new_pose[..., :2] - pose[..., :2])) if passes > 1 else 0.0
            pose = new_pose
            if passes > 1:
                xy = self._world(pose, mid)
            if self.medium.kappa > 0:
                depth_now = surface.reshape(H, S, -1) - np.concatenate(
                    [mid[..., 2], np.broadcast_to(self.apex_pts[:, 2], (B, na))], axis=1).reshape(H, S, -1) \
                    - u[:, 3].reshape(H, S, 1)
                previous, disturbed = disturbed, self._disturbance(xy, depth_now, segment)
                if previous is not None and np.array_equal(previous, disturbed) and change < cfg.picard_tol_cm:
                    break
            elif change < cfg.picard_tol_cm:
                break
        F = np.empty((B, 3))
        fin_forces(start, el, sys_f, model, is_fin, u, F)
        h = u[:, 3].reshape(H, S)
        N = (sys_f[:, 1] * np.maximum(-u[:, 3], 0.0)).reshape(H, S)
        return SimResult(reward=pose[:, -1, 0] - pose[:, 0, 0], path=pose, sinkage=h, fin_force=F.reshape(H, S, 3),
                         belly_load=N, converged=(norm.reshape(H, S) <= 10 * self.config.tol).all(axis=1))

    def _solve(self, start, el, sys_f, belly, model, u0, cold, scale, chain=1):
        cfg = self.config
        dt = np.float64 if cfg.dtype == "float64" else np.float32
        B = start.shape[0] - 1
        u = np.empty((B, 4))
        norm = np.full(B, np.inf)
        iters = np.empty(B, dtype=np.int64)
        solve_systems(start, np.asarray(el, dtype=dt), np.asarray(sys_f, dtype=dt), np.asarray(belly, dtype=dt), model,
                      u0, cold, scale, cfg.tol, cfg.newton_iters, STEP_CLAMP, chain, u, norm, iters)
        return u, norm

    def _world(self, pose: np.ndarray, mid: np.ndarray) -> np.ndarray:
        """World (x, y) of every element (H, S, E', 2), fins then apex, along the body path."""
        H, S = pose.shape[0], pose.shape[1] - 1
        out = np.empty((H, S, mid.shape[1] + len(self.apex_pts), 2))
        world_points(np.ascontiguousarray(pose), np.ascontiguousarray(mid), self.apex_pts, out)
        return out

    def _ground(self, fields: Fields | None, pose: np.ndarray, xy: np.ndarray | None, zeta0: float,
                disturbed: np.ndarray | None = None):
        """(zeta per element (B, E'), belly zeta (B,), surface height (B, E')) along the current
        body path, whose elements are at xy (H, S, E', 2); fin elements first, then the apex. Scalars
        on homogeneous, undisturbed ground. `disturbed` (H, S, E') in {0, 1} weakens zeta by
        (1 - kappa D)."""
        H, S = pose.shape[0], pose.shape[1] - 1
        B = H * S
        weaken = 1.0 if disturbed is None else (1.0 - self.medium.kappa * disturbed).reshape(B, -1)
        if fields is None:
            return (np.asarray(zeta0) if disturbed is None else zeta0 * weaken), np.asarray(zeta0), np.asarray(0.0)
        z_mult, surf = fields.sample(xy)
        b_mult, _ = fields.sample(0.5 * (pose[:, 1:, None, :2] + pose[:, :-1, None, :2]))
        return (zeta0 * z_mult).reshape(B, -1) * weaken, (zeta0 * b_mult[..., 0]).reshape(B), surf.reshape(B, -1)

    def _disturbance(self, xy: np.ndarray, depth: np.ndarray, segment: np.ndarray) -> np.ndarray:
        """D (H, S, E') = 1 where an element at xy (H, S, E', 2) is in ground stirred in an earlier
        joint segment (kernel.disturbance), on cells of one fin element's size."""
        cell = max(float(np.sqrt(self.fin_area.mean())), 1e-6)
        out = np.empty(depth.shape)
        disturbance(xy, np.ascontiguousarray(depth), segment.astype(np.int64), cell, out)
        return out

    @staticmethod
    def _integrate(u: np.ndarray) -> np.ndarray:
        """World pose after each sub-step from body-frame increments (midpoint heading)."""
        H, S, _ = u.shape
        yaw = np.concatenate([np.zeros((H, 1)), np.cumsum(u[..., 2], axis=1)], axis=1)
        mid_yaw = yaw[:, :-1] + 0.5 * u[..., 2]
        c, s = np.cos(mid_yaw), np.sin(mid_yaw)
        wx = c * u[..., 0] - s * u[..., 1]
        wy = s * u[..., 0] + c * u[..., 1]
        x = np.concatenate([np.zeros((H, 1)), np.cumsum(wx, axis=1)], axis=1)
        y = np.concatenate([np.zeros((H, 1)), np.cumsum(wy, axis=1)], axis=1)
        return np.stack([x, y, yaw], axis=-1)


def compile_kernels() -> None:
    """Compile every simulator kernel once (or load it from numba's on-disk cache), so that worker
    processes started afterwards load the compiled code instead of each compiling its own."""
    from learning.sim.media import medium
    from learning.sim.morphology import default_morphology

    m = default_morphology()
    q = np.tile(np.asarray(m.neutral_rad, dtype=float), (1, 2, 1))
    for name in ("poppy", "desert"):  # desert: heterogeneous and disturbed ground, every kernel
        Crawler(m, medium(name)).simulate(q, np.random.default_rng(0))
