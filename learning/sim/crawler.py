"""The quasi-static crawler: joint commands in, body motion out, batched over rollouts.

Model (quasi-static RFT after Li, Zhang & Goldman, Science 2013; docs/references.md), extended to the robot as built:
- Commands: the joint targets are clipped to the limits and rate-limited exactly as the robot does
  (`learning.protocol.command_path`); each is held for one control step of `morphology.step_s`.
- Servos: within a control step, each joint turns as far as its servo's torque (on the torque-speed
  line behind the position controller, `learning.sim.servo`) balances the medium's moment about its
  axis; without a servo model the joints follow their commands.
- Fins: laminate plates clamped along their mount, bending along the span under the medium
  (`learning.sim.fin`); their deflected shape sets the elements' position, orientation and depth.
- Kinematics: body pose . shoulder . R(base axis, q_base) . fin joint . R(fin axis, q_fin) . fin frame
  (deflection along the fin's normal); each fin is rasterised into area elements that follow its
  outline; the right limb mirrors the left.
- The body (`SimConfig.body`): "rigid6", a rigid body with six degrees of freedom resting in the
  ground — its planar increment (x, y, yaw) and its height, roll and pitch solve the three forces and
  three moments about its origin, the weight acting at the centre of mass; its belly is an array of
  area elements each at its own depth (bearing support and Coulomb friction), its rim and apex RFT
  elements at their own depth and attitude, so a pitched or sunk body plows. "planar" (model 2): x, y,
  yaw and height, no roll or pitch, the belly's support lumped.
- Each control step is split into sub-steps; per sub-step the body's unknowns, the four joint
  increments and the fins' bending solve one balance (`kernel.residual`), with element forces by RFT
  on each element's displacement over the sub-step, regularised by |d| / sqrt(|d|^2 + eps^2), eps a
  grain diameter per control step. The body's height and attitude are static equilibrium variables:
  their change does not move the elements through the sand (a body resting on the ground). An
  element's depth is its mean depth over its area, so it enters the sand smoothly.
- Every rollout marches through its sub-steps in order (ground fields, granular memory and the servo
  state all follow the body's own path); rollouts run in parallel.
Units inside: cm, N, rad, s.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from shapely.geometry import Polygon, box

from learning.sim import kernel as K
from learning.sim.fin import MAX_MODES, FinModel, Layer, Mount
from learning.sim.media import Medium, sample_fields
from learning.sim.morphology import JOINTS, Morphology
from learning.protocol import command_path

BODIES = ("rigid6", "planar")  # rigid6: six degrees of freedom (model 5); planar: model 2's body
VERSIONS = {"rigid6": "5", "planar": "2"}  # the model version each body gives (rigid6 settles since "4", "5": its line search)
MOUNTS = ("laminate", "rigid")  # the fin's mount plate bends with it (laminate) or holds it rigid up to its rivets
DEFAULT_MOUNT = {"rigid6": "laminate", "planar": "rigid"}  # each body's model as versioned
SIM_VERSION = VERSIONS["rigid6"]  # the default body's physics: a run records it, and versions are not mixed


def model_version(body: str, mount: str = "") -> str:
    """The model version of a body with a mount: the body's own, marked where the mount is not its default."""
    v = VERSIONS[body]
    return v if mount in ("", DEFAULT_MOUNT[body]) else f"{v}+mount={mount}"
G = 9.81  # m/s^2
SAND_MARGIN = 5.0  # elements higher than 5 static sinkages above the surface are left out of the balance
BELLY_SMOOTH = 0.2  # the belly's support is rounded over +-0.2 static sinkages where it lifts off
MEMORY_HALF_EXTENT_CM = 60.0  # the granular-memory grid covers +-60 cm around the start


@dataclass(frozen=True)
class SimConfig:
    substeps: int = 2  # sub-steps per control step
    grade: float = 2.0  # sub-step k ends at step_s (k / substeps)^grade: > 1 packs them where the servos move
    fin_grid: tuple[int, int] = (6, 5)  # fin elements: strips along the span, bands across each strip
    belly_grid: tuple[int, int] = (3, 2)  # the planar body's friction points
    hull_grid: tuple[int, int] = (4, 3)  # the rigid body's belly elements (depth linear over each, integrated exactly)
    apex_grid: tuple[int, int] = (2, 3)  # along the flap, across it
    rim_cm: float = 6.0  # the rigid body's rim is cut into elements at most this long (its edges are straight)
    body: str = "rigid6"  # rigid6 (six degrees of freedom, model 5) | planar (model 2)
    fin_force_scale: float = 1.0  # a diagnostic: the medium's force on the fins alone times this
    mount: str = ""  # laminate | rigid ("": the body's own, DEFAULT_MOUNT)
    modes: int = 1  # bending modes per fin (0: rigid fins)
    servo: bool = True  # the servo model (False: joints follow their commands)
    compliance: bool = True  # fins bend (False: rigid)
    newton_iters: int = 25
    tol: float = 1e-8  # on the residuals, in units of the weight and the stall torque

    def __post_init__(self) -> None:
        if self.substeps < 1 or min(self.fin_grid) < 1 or min(self.belly_grid) < 1 or min(self.apex_grid) < 1 \
                or min(self.hull_grid) < 1:
            raise ValueError(f"SimConfig: substeps and grids must be >= 1 (got {self})")
        if self.body not in BODIES:
            raise ValueError(f"body = {self.body!r}: must be one of {', '.join(BODIES)}")
        if self.mount not in ("", *MOUNTS):
            raise ValueError(f"mount = {self.mount!r}: must be one of {', '.join(MOUNTS)}")
        for name, lo, hi in (("rim_cm", 0.1, 100.0), ("fin_force_scale", 1e-3, 1e3)):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and np.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{name} = {v!r}: must be a number in [{lo:g}, {hi:g}]")
        if not 0 <= self.modes <= MAX_MODES:
            raise ValueError(f"SimConfig.modes = {self.modes}: must be in [0, {MAX_MODES}]")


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


def rim_rows(belly: Polygon, hinge_x: float, thickness: float, piece: float) -> np.ndarray:
    """(n, N_HULL) hull rows of the belly's rim: its outline (cm) but the edge on the apex's hinge line
    (x = hinge_x, where the apex flap continues the plate), cut into pieces at most `piece` long, each
    a vertical face as tall as the plate (`thickness`) with its outward normal. None if thickness is 0."""
    if thickness <= 0:
        return np.zeros((0, K.N_HULL))
    ring = np.asarray(belly.exterior.coords)
    if not belly.exterior.is_ccw:
        ring = ring[::-1]
    rows = []
    for p0, p1 in zip(ring[:-1], ring[1:]):
        if abs(p0[0] - hinge_x) < 1e-9 and abs(p1[0] - hinge_x) < 1e-9:
            continue
        edge = p1 - p0
        length = float(np.hypot(*edge))
        n = max(1, int(np.ceil(length / piece - 1e-9)))
        t = edge / length
        for k in range(n):
            mid = p0 + edge * (k + 0.5) / n
            row = np.zeros(K.N_HULL)
            row[K.H_P:K.H_P + 3] = (mid[0], mid[1], 0.5 * thickness)
            row[K.H_AREA] = length / n * thickness
            row[K.H_W1:K.H_W1 + 3] = (0.0, 0.0, 0.5 * thickness)
            row[K.H_W2:K.H_W2 + 3] = (0.5 * length / n * t[0], 0.5 * length / n * t[1], 0.0)
            row[K.H_N:K.H_N + 3] = (t[1], -t[0], 0.0)  # outward for a counter-clockwise ring
            row[K.H_KIND] = K.RIM
            rows.append(row)
    return np.array(rows).reshape(-1, K.N_HULL)


def unit(axis) -> np.ndarray:
    a = np.asarray(axis, dtype=float)
    return a / np.linalg.norm(a)


HOLD_SLIP = 0.5  # a fin holds while its immersed area moves through the grains less than half its stroke
STROKE_SHARE = 0.01  # a fin strokes while it pushes the body forward by more than 1 % of the weight


@dataclass
class SimResult:
    reward: np.ndarray  # (H,) forward displacement, cm
    pose: np.ndarray  # (H, S+1, 6) body x, y (cm), height (cm; negative: sunk), roll, pitch, yaw (rad)
    fin_force: np.ndarray  # (H, S, 3) total fin force on the body, N
    belly_load: np.ndarray  # (H, S) belly support, N
    commanded: np.ndarray  # (H, T+1, 4) joint commands, rad ([:, 0] the starting pose)
    joints: np.ndarray  # (H, S+1, 4) joint angles the servos reached, rad
    torque: np.ndarray  # (H, S, 4) joint torque, N m
    speed: np.ndarray  # (H, S, 4) joint speed, rad/s
    deflection: np.ndarray  # (H, S, 2) fin-tip deflection along its normal, cm
    energy: np.ndarray  # (H,) electrical energy of the four servos, J (0 without a servo model)
    residual: np.ndarray  # (H, S) residual norm of each sub-step's balance
    converged: np.ndarray  # (H,) every sub-step solved to tolerance
    fin_thrust: np.ndarray  # (H, S, 2) each fin's forward force on the body, N
    fin_travel: np.ndarray  # (H, S, 2, 2) each fin's immersion-weighted motion through the grains, and its stroke's
    hull_force: np.ndarray  # (H, S, 3) the apex's and the rim's force on the body, N
    belly_friction: np.ndarray  # (H, S, 2) the belly's friction on the body, N
    iterations: np.ndarray  # (H, S) Newton iterations of each sub-step
    durations: np.ndarray  # (S,) seconds of each sub-step
    weight: float = 0.0  # N
    substeps: int = 1

    @property
    def path(self) -> np.ndarray:
        """(H, S+1, 3) the body's planar path: x, y (cm), yaw (rad)."""
        return self.pose[..., [0, 1, 5]]

    @property
    def sinkage(self) -> np.ndarray:
        """(H, S) body height after each sub-step, cm (negative: sunk)."""
        return self.pose[:, 1:, 2]

    def at_steps(self, a: np.ndarray) -> np.ndarray:
        """Per-sub-step values (H, S + 1, ...) at the end of each control step (H, T + 1, ...)."""
        return a[:, :: self.substeps]

    def stroking(self) -> np.ndarray:
        """(H, S, 2) where each fin pushes the body forward by more than STROKE_SHARE of the weight."""
        return self.fin_thrust > STROKE_SHARE * self.weight

    def slip(self) -> np.ndarray:
        """(H, S, 2) each fin's motion through the grains over its stroke's (0: anchored, 1: the body
        does not move); NaN where the fin is not immersed."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.fin_travel[..., 1] > 0, self.fin_travel[..., 0] / self.fin_travel[..., 1], np.nan)

    def hold_share(self) -> np.ndarray:
        """(H,) the share of stroke time (both fins) in which the stroking fin holds (slip < HOLD_SLIP)."""
        w = self.stroking() * self.durations[None, :, None]
        hold = w * (np.nan_to_num(self.slip(), nan=1.0) < HOLD_SLIP)
        total = w.sum(axis=(1, 2))
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(total > 0, hold.sum(axis=(1, 2)) / total, np.nan)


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
        layers = tuple(Layer(*l) for l in m.fin_layers) if (cfg.compliance and cfg.modes > 0) else ()
        mount = None
        if (cfg.mount or DEFAULT_MOUNT[cfg.body]) == "laminate" and m.fin_mount_mm and layers:
            mount = Mount(Polygon(np.asarray(m.fin_mount_mm) * cm), m.fin_horn_mm * cm, layers)
        self.fin = FinModel.build(fin, m.fin_clamp_mm * cm, layers, cfg.modes if layers else 0, mount=mount)
        self.fin_psi, self.fin_dpsi = self.fin.at(self.fin_pts[:, 0])
        belly = Polygon(np.asarray(m.belly_mm) * cm)
        self.belly_area = belly.area
        rigid = cfg.body == "rigid6"
        pts, areas, sizes = raster(belly, *(cfg.hull_grid if rigid else cfg.belly_grid))
        self.belly_pts, self.belly_share = pts, areas / areas.sum()
        self.belly_rows = np.column_stack([pts, self.belly_share, sizes])  # (P, 5): x, y, share, extents
        # apex flap: the upturned plate ahead of its hinge
        na, nw = cfg.apex_grid
        L, Wd, th = m.apex_length_mm * cm, m.apex_width_mm * cm, np.radians(m.apex_upturn_deg)
        u = (np.arange(na) + 0.5) / na * L
        v = (np.arange(nw) + 0.5) / nw * Wd - Wd / 2
        U, V = np.meshgrid(u, v, indexing="ij")
        self.apex_pts = np.stack([m.apex_hinge_x_mm * cm + U.ravel() * np.cos(th), V.ravel(),
                                  U.ravel() * np.sin(th)], axis=-1)
        apex = np.zeros((len(self.apex_pts), K.N_HULL))
        apex[:, K.H_P:K.H_P + 3] = self.apex_pts
        apex[:, K.H_AREA] = L * Wd / (na * nw)
        apex[:, K.H_W1:K.H_W1 + 3] = 0.5 * L / na * np.array([np.cos(th), 0.0, np.sin(th)])
        apex[:, K.H_W2:K.H_W2 + 3] = 0.5 * Wd / nw * np.array([0.0, 1.0, 0.0])
        apex[:, K.H_N:K.H_N + 3] = np.array([-np.sin(th), 0.0, np.cos(th)])
        apex[:, K.H_KIND] = K.APEX
        self.thickness_cm = (m.belly_thickness_mm or sum(layer[0] for layer in m.fin_layers)) * cm
        rim = rim_rows(belly, m.apex_hinge_x_mm * cm, self.thickness_cm, cfg.rim_cm) if rigid else np.zeros((0, K.N_HULL))
        self.hull = np.ascontiguousarray(np.vstack([apex, rim]))
        c = belly.centroid
        self.com = np.asarray(m.com_mm, dtype=float) * cm if m.com_mm else np.array([c.x, c.y, 0.0])
        self.weight = m.mass_kg * G
        self.limits = np.asarray(m.limits_rad, dtype=float)
        self.length_cm = float(np.ptp(np.asarray(m.belly_mm)[:, 0]) * cm)
        frame = np.asarray(m.fin_frame, dtype=float).T  # columns -> matrix
        self.geo = np.concatenate([np.asarray(m.shoulder_mm) * cm, np.asarray(m.fin_joint_mm) * cm, unit(m.base_axis),
                                   unit(m.fin_axis), frame.ravel()])
        self.servo = m.servo if cfg.servo else None

    # commands -------------------------------------------------------------------------------------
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

    def commands(self, q: np.ndarray) -> np.ndarray:
        return command_path(self.check(q), self.limits, self.morphology.max_step_rad)

    # the rollout ----------------------------------------------------------------------------------
    def substep_durations(self, T: int | None = None) -> np.ndarray:
        """(S,) seconds of every sub-step of a T-step trajectory (the kernel's grading)."""
        n, g = self.config.substeps, self.config.grade
        one = self.morphology.step_s * np.diff((np.arange(n + 1) / n) ** g)
        return np.tile(one, T if T is not None else self._T)

    def parameters(self) -> tuple[np.ndarray, np.ndarray]:
        """(par, flags) of the kernel for this crawler, medium and configuration."""
        med, cfg, s = self.medium, self.config, self.servo
        zeta0 = med.zeta
        sink = self.weight / (zeta0 * self.belly_area)  # static sinkage of the belly alone
        mcount = self.fin.modes
        par = np.zeros(K.N_PAR + mcount * mcount + 9)
        par[K.P_WEIGHT] = self.weight
        par[K.P_LENGTH] = self.length_cm
        par[K.P_SINK] = sink
        par[K.P_DT] = self.morphology.step_s
        par[K.P_GRADE] = cfg.grade
        if s is not None:
            par[K.P_TAU] = s.stall_torque * 100.0  # N m -> N cm
            par[K.P_W0] = s.no_load_speed
            par[K.P_MARGIN] = s.margin_rad
            par[K.P_BAND] = s.band_rad
            par[K.P_ISTALL] = s.stall_current
            par[K.P_VOLT] = s.supply_v
        par[K.P_MU] = med.belly_mu
        par[K.P_EPS] = med.eps_cm
        par[K.P_ALPHA1] = float(np.sum(med.coef[5:8]))
        par[K.P_TOL] = cfg.tol
        par[K.P_BELLY_K] = zeta0 * self.belly_area
        par[K.P_BELLY_C] = med.cohesion_stress * self.belly_area
        par[K.P_BELLY_W] = max(BELLY_SMOOTH * sink, 0.5 * med.grain_mm * 0.1)  # the surface is rough on the scale of a grain
        par[K.P_KAPPA] = med.memory_kappa
        par[K.P_COH_KEEP] = 0.0  # stirred moist sand has lost its capillary bridges
        par[K.P_CELL] = max(float(np.sqrt(self.fin_area.mean())), 0.1)
        half_cells = int(np.ceil(MEMORY_HALF_EXTENT_CM / par[K.P_CELL]))
        par[K.P_ORIGIN] = -half_cells * par[K.P_CELL]  # a cell edge on the body's axis: the grid is mirror-symmetric
        par[K.P_MARGIN_Z] = SAND_MARGIN * sink
        par[K.P_SMOOTH_Z] = 0.5 * med.grain_mm * 0.1  # the surface is rough on the scale of a grain
        par[K.P_ZETA0] = zeta0
        par[K.P_COHESION] = med.cohesion_stress
        par[K.P_COM:K.P_COM + 3] = self.com
        par[K.P_BODY] = float(cfg.body == "rigid6")
        par[K.P_FIN_SCALE] = cfg.fin_force_scale
        par[K.P_COM_L:K.P_COM_L + 3] = self.com
        par[K.P_COS_PITCH] = 1.0
        par[K.N_PAR:K.N_PAR + mcount * mcount] = self.fin.K.ravel()
        par[K.N_PAR + mcount * mcount:] = med.coef
        flags = np.zeros(K.N_FLAGS, dtype=np.int64)
        flags[K.F_SERVO] = int(s is not None)
        flags[K.F_MODES] = mcount
        flags[K.F_HETERO] = int(med.heterogeneous)
        flags[K.F_MEMORY] = int(med.memory_kappa > 0)
        flags[K.F_ITERS] = cfg.newton_iters
        flags[K.F_SUB] = cfg.substeps
        flags[K.F_NCELL] = 2 * half_cells
        return par, flags

    def simulate(self, q: np.ndarray, rng: np.random.Generator | None = None) -> SimResult:
        """Run H trajectories q (H, T, 4) rad; rng draws the ground of heterogeneous media."""
        cmd = self.commands(q)
        H, T = cmd.shape[0], cmd.shape[1] - 1
        self._T = T
        cfg = self.config
        S = T * cfg.substeps
        par, flags = self.parameters()
        if self.medium.memory_kappa > 0 and self.medium.reset == "as_left":
            flags[K.F_PRESTIR] = T // 2  # the ground the first gait cycle's strokes reach was loosened before
        fields = sample_fields(self.medium, rng if rng is not None else np.random.default_rng(0), H)
        if fields is None:
            zf = sf = np.zeros((1, 2, 2))
        else:
            zf, sf = fields.zeta, fields.surface
            par[K.P_FIELD_ORIGIN], par[K.P_FIELD_CELL] = fields.origin_cm, fields.cell_cm
        pose = np.zeros((H, S + 1, 6))
        joints, torque, speed = np.zeros((H, S + 1, 4)), np.zeros((H, S, 4)), np.zeros((H, S, 4))
        defl, force, sides = np.zeros((H, S, 2)), np.zeros((H, S, 3)), np.zeros((H, S, 2, 3))
        hull, belly = np.zeros((H, S, 5)), np.zeros((H, S))
        norm, iters = np.zeros((H, S)), np.zeros((H, S), dtype=np.int64)
        m = self.fin.modes
        psi = np.ascontiguousarray(self.fin_psi if m else np.zeros((len(self.fin_pts), 1)))
        dpsi = np.ascontiguousarray(self.fin_dpsi if m else np.zeros((len(self.fin_pts), 1)))
        tip = self.fin.psi_tip if m else np.zeros(1)
        K.march(np.ascontiguousarray(cmd), flags, par, self.geo, np.ascontiguousarray(self.fin_pts), self.fin_area,
                np.ascontiguousarray(self.fin_size), psi, dpsi, tip, self.hull, np.ascontiguousarray(self.belly_rows),
                zf, sf, pose, joints, torque, speed, defl, force, sides, hull, belly, norm, iters)
        torque_nm = torque / 100.0
        energy = np.zeros(H)
        if self.servo is not None:
            energy = (self.servo.power(torque_nm, speed) * self.substep_durations()[None, :, None]).sum(axis=(1, 2))
        return SimResult(reward=pose[:, -1, 0] - pose[:, 0, 0], pose=pose, fin_force=force, belly_load=belly,
                         commanded=cmd, joints=joints, torque=torque_nm, speed=speed, deflection=defl, energy=energy,
                         residual=norm, converged=(norm <= 10 * cfg.tol).all(axis=1), fin_thrust=sides[..., 0],
                         fin_travel=sides[..., 1:], hull_force=hull[..., :3], belly_friction=hull[..., 3:],
                         iterations=iters, durations=self.substep_durations(T), weight=self.weight,
                         substeps=cfg.substeps)


COMPILE_NOTICE = ("compiling the simulator for this CPU, once (1-3 minutes on a 2-core machine; "
                  "later runs load it in a second)")


def compile_kernels(notice=None, after_s: float = 3.0) -> None:
    """Compile every simulator kernel once (or load it from numba's on-disk cache), so that worker
    processes started afterwards load the compiled code instead of each compiling its own.
    notice(COMPILE_NOTICE) is called if this takes longer than after_s (loading from the cache takes
    a fraction of a second), then notice(f"compiled in N s") when it is done."""
    import threading
    import time

    from learning.sim.media import medium
    from learning.sim.morphology import default_morphology

    said = threading.Event()

    def announce() -> None:
        said.set()
        notice(COMPILE_NOTICE)

    timer = threading.Timer(after_s, announce) if notice is not None else None
    if timer is not None:
        timer.daemon = True
        timer.start()
    t0 = time.monotonic()
    try:
        m = default_morphology()
        q = np.tile(np.asarray(m.neutral_rad, dtype=float), (1, 2, 1))
        for name in ("poppy", "desert"):  # desert: heterogeneous ground, every kernel
            Crawler(m, medium(name)).simulate(q, np.random.default_rng(0))
    finally:
        if timer is not None:
            timer.cancel()
    if said.is_set():
        notice(f"compiled in {time.monotonic() - t0:.0f} s")
