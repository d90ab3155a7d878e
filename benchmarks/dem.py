"""DEM reference: the RFT model checked against a particle simulation (LIGGGHTS), experiment by
experiment, with the same geometry and path in both.

    python benchmarks/run.py dem            # the full set (~4e9 particle-steps: 0.5-3 h on 2 shared cores)
    python benchmarks/run.py dem --quick    # a reduced set (a few thousand grains, one angle set)

1. plates: a Li-size plate at tilts beta moved along gamma -> alpha_x, alpha_z beside the RFT table;
   a stiffness check (the same plunge at a 5x stiffer modulus) and, in the full set, a coarse-graining
   check (the same plunge with 0.8x smaller grains);
2. strokes: one power stroke of each fin A-D at matched depth, body held -> force, impulse, the body's
   displacement (anchored-fin estimate, learning.dem.strokes.outcome), ranking;
3. re-entry: the same stroke again in the bed the first one disturbed;
4. a compliant fin: the default design's fin stroke with the stack as built and with the thinnest board,
   in the DEM (staggered coupling with the simulator's fin model) and in the simulator's RFT, each
   beside the rigid fin (benchmarks/dem_compliant.py).
Writes its own section of benchmarks/results.md (between markers) and the "dem" key of results.json."""
from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from shapely.affinity import scale as scaled

from benchmarks import dem_compliant
from benchmarks.common import markers, save, table, with_section, write_atomic
from chelonia.design import CrawlerDesign
from chelonia.model.morphology import morphology_of
from learning.dem import DemError
from learning.dem.bed import solid_fraction, surface_map
from learning.dem.deck import Box
from learning.dem.grains import MEDIA, CoarseGraining, overlap_fraction
from learning.dem.plates import (PlateSetup, alpha_at_depths, plate_bed_box, plate_experiment, plunge_alpha,
                                 rft_alpha, steady_alpha)
from learning.dem.reference import elements, path_forces
from learning.dem.simulation import Workspace, drive, pour
from learning.dem.strokes import G, Limb, StrokeSpec, immersed_backsweep, outcome, place_stroke, stroke_path

HERE = Path(__file__).resolve().parent
BEGIN, END = markers("dem")
FINS = {"A": "caretta", "B": "rectangle", "C": "natator", "D": "ellipse"}
DEG = np.pi / 180.0
MM = 1e-3


@dataclass(frozen=True)
class Config:
    plates: dict  # medium -> (betas, gammas) in degrees (gamma = 90: the plunge, continued past the turn)
    plate_setup: PlateSetup
    plate_diameter_mm: float
    stroke_media: dict  # medium -> DEM grain diameter (mm) of its stroke bed
    stroke: StrokeSpec
    stroke_margin: float  # m of bed around and below what the fins sweep
    reentry: dict  # medium -> fin letters
    compliant: dict  # medium -> DEM grain diameter (mm) of the compliant fin's stroke bed
    stiffness_factor: float = 5.0
    coarse_check: float | None = None  # a finer grain for the coarse-graining check (x the plate grain)
    coupling_iterations: int = 3  # per stretch of the compliant fin's coupling, at most


# quick: a smoke run of every experiment (grains only ~4x smaller than the plate, ~2 across the fin's depth)
QUICK = Config(plates={"poppy": ((0.0, 90.0), (0.0,))},
               plate_setup=PlateSetup(depth_turn=0.02, travel=0.01, margin=0.02, depths=(0.01, 0.02)),
               plate_diameter_mm=6.0, stroke_media={"poppy": 6.0},
               stroke=StrokeSpec(-22 * DEG, 5 * DEG, -5 * DEG, 0.012), stroke_margin=0.015, reentry={"poppy": ("A",)},
               compliant={"desert": 6.0}, coupling_iterations=2)
FULL = Config(plates={"poppy": ((-45.0, 0.0, 45.0, 90.0), (-45.0, 0.0, 45.0, 90.0)), "desert": ((0.0, 90.0), (0.0,))},
              plate_setup=PlateSetup(margin=0.025), plate_diameter_mm=5.0, stroke_media={"poppy": 5.0},
              stroke=StrokeSpec(-35 * DEG, 10 * DEG, -10 * DEG, 0.025), stroke_margin=0.025,
              reentry={"poppy": ("A",)}, compliant={"poppy": 5.0, "desert": 5.0}, coarse_check=0.8)


# --- experiment 1: plates --------------------------------------------------------------------------

def plates(ws: Workspace, cfg: Config) -> tuple[list[dict], list[dict], dict, dict]:
    """(steady alpha rows, alpha-at-depth rows, zeta_DEM per medium, checks)."""
    setup = cfg.plate_setup
    scale = CoarseGraining(cfg.plate_diameter_mm)
    rows, depth_rows, zeta, checks = [], [], {}, {"beds": []}
    for name, (betas, gammas) in cfg.plates.items():
        grains = MEDIA[name]
        bed = pour(ws, grains, scale, plate_bed_box(setup))
        checks["beds"].append(_bed_row(name, "plates", bed))
        for beta in betas:
            _note(f"plates, {name}, beta {beta:g}")
            # gamma = 90 is the plunge itself, continued past the turn for the deeper readings
            runs = plate_experiment(ws, bed, setup, beta * DEG, tuple(g * DEG for g in gammas))
            for z, ax, az, n in alpha_at_depths(setup, runs):
                rx, rz = rft_alpha(beta * DEG, 90 * DEG, grains.rft_zeta, grains.rft_coef)
                depth_rows.append({"medium": name, "beta": beta, "depth_cm": 100 * z, "alpha_z DEM": az,
                                   "alpha_z RFT": rz, "alpha_x DEM": ax, "alpha_x RFT": rx, "samples": n})
            ax, az, depth, _ = plunge_alpha(setup, runs)
            rows.append(_alpha_row(name, beta, 90.0, depth, ax, az, grains))
            if beta == 0.0:
                zeta[name] = az
            for run in runs[1:]:
                if not np.isclose(run.gamma, np.pi / 2):
                    ax, az, depth = steady_alpha(setup, run)
                    rows.append(_alpha_row(name, beta, run.gamma / DEG, depth, ax, az, grains))
            if name == "poppy" and beta == 0.0:
                checks["sensitivity"] = _sensitivity(ws, bed, setup, cfg, runs)
                checks["beds"] += checks["sensitivity"].pop("beds")
    for r in rows:
        z = zeta.get(r["medium"])
        r["alpha_x^ DEM"], r["alpha_z^ DEM"] = (r["alpha_x DEM"] / z, r["alpha_z DEM"] / z) if z else (None, None)
        r["d(alpha_x^)"] = r["alpha_x^ DEM"] - r["alpha_x^ RFT"] if z else None
        r["d(alpha_z^)"] = r["alpha_z^ DEM"] - r["alpha_z^ RFT"] if z else None
    return rows, depth_rows, zeta, checks


def _sensitivity(ws, bed, setup, cfg: Config, runs) -> dict:
    """The beta = 0 plunge's alpha_z in beds that differ from the reference in one thing each: the
    pour's random seed (the scatter between realisations), the modulus (stiffness insensitivity)
    and, in the full set, the grain size (coarse-graining)."""
    down = (np.pi / 2,) if any(np.isclose(r.gamma, np.pi / 2) for r in runs[1:]) else ()
    grains, scale = bed.grains, bed.scale
    cases = [("replicate (another pour)", grains, scale, 1),
             (f"modulus x{cfg.stiffness_factor:g}", grains.with_(youngs=grains.youngs * cfg.stiffness_factor), scale, 0)]
    if cfg.coarse_check:
        cases.append((f"grains x{cfg.coarse_check:g}", grains, CoarseGraining(scale.diameter_mm * cfg.coarse_check), 0))
    ref = plunge_alpha(setup, runs)[1]
    stress = grains.rft_zeta * 1e4 * 100 * setup.depth_turn  # Pa: RFT stress at the plunge's turn
    out = {"rows": [_sensitivity_row("reference", bed, setup, runs, ref, stress)], "beds": []}
    for label, g, sc, seed in cases:
        _note(f"plates, {grains.name}, {label}")
        other = pour(ws, g, sc, bed.box, seed=seed)
        out["beds"].append(_bed_row(grains.name, f"plates, {label}", other))
        out["rows"].append(_sensitivity_row(label, other, setup, plate_experiment(ws, other, setup, 0.0, down), ref, stress))
    by = {r["case"]: abs(r["relative to reference"]) for r in out["rows"]}
    out["replicate"] = by["replicate (another pour)"]
    out["stiffness"] = by[f"modulus x{cfg.stiffness_factor:g}"]
    out["coarse"] = by.get(f"grains x{cfg.coarse_check:g}") if cfg.coarse_check else None
    return out


def _sensitivity_row(label, bed, setup, runs, ref, stress) -> dict:
    ax, az, depth, n = plunge_alpha(setup, runs)
    row = {"case": label, "d_mm": bed.scale.diameter_mm, "E_MPa": bed.grains.youngs / 1e6,
           "overlap/d at the turn": overlap_fraction(bed.grains, stress), "alpha_z plunge": az,
           "relative to reference": (az - ref) / ref}
    for z, _, a, _ in alpha_at_depths(setup, runs):
        row[f"alpha_z {100 * z:g} cm"] = a
    return row


def _note(text: str) -> None:
    print(f"dem: {text}", file=sys.stderr, flush=True)


def _alpha_row(name, beta, gamma, depth, ax, az, grains) -> dict:
    rx, rz = rft_alpha(beta * DEG, gamma * DEG, grains.rft_zeta, grains.rft_coef)
    return {"medium": name, "beta": beta, "gamma": gamma, "depth_cm": 100 * depth, "alpha_x DEM": ax,
            "alpha_x RFT": rx, "alpha_z DEM": az, "alpha_z RFT": rz,
            "alpha_x^ RFT": rx / grains.rft_zeta, "alpha_z^ RFT": rz / grains.rft_zeta}


def _bed_row(name: str, use: str, bed) -> dict:
    return {"medium": name, "bed": use, "grains": bed.state.count, "d_mm": bed.scale.diameter_mm,
            "coarse-graining": bed.scale.factor(bed.grains), "packing": bed.state.packing,
            "bulk density g/ml": bed.state.packing * bed.grains.density / 1000.0,
            "measured g/ml": bed.grains.bulk_density / 1000.0, "E_MPa": bed.grains.youngs / 1e6,
            "dt_us": bed.dt * 1e6, "pour_s": bed.seconds}


# --- experiments 2 and 3: fin strokes ---------------------------------------------------------------

def limb_and_fins():
    """The default design's left limb (m) and the four fins' outlines (fin frame, m)."""
    design = CrawlerDesign()
    m = morphology_of(design)
    fins = {letter: design.with_fin(name).fin_outline() for letter, name in FINS.items()}
    return Limb.of(m), fins, m.mass_kg


def _scaled_polygon(outline):
    return scaled(outline.polygon, MM, MM, origin=(0, 0))


def stroke_box(limb, fins, spec: StrokeSpec, margin: float = 0.025) -> Box:
    """A container holding everything any fin sweeps below the surface, plus `margin` around and below."""
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    for outline in fins.values():
        pts = np.column_stack([outline.points * MM, np.zeros(len(outline.points))])
        sp = stroke_path(limb, pts, spec)
        p0 = limb.place(pts, *sp.start)
        for t in np.linspace(0.0, sp.path.duration, 121):
            p = sp.path.points(p0, t)
            wet = p[p[:, 2] < sp.surface]
            if len(wet):
                lo, hi = np.minimum(lo, wet[:, :2].min(axis=0)), np.maximum(hi, wet[:, :2].max(axis=0))
    return Box(lo[0] - margin, hi[0] + margin, lo[1] - margin, hi[1] + margin, spec.depth + margin)


class StrokeBeds:
    """The stroke beds, one per medium and grain size, each poured once (seed 1) into the box that
    holds every fin's stroke; their rows for the bed table."""

    def __init__(self, ws: Workspace, cfg: Config):
        limb, fins, _ = limb_and_fins()
        self.ws, self.box = ws, stroke_box(limb, fins, cfg.stroke, cfg.stroke_margin)
        self.beds, self.rows = {}, []

    def __call__(self, name: str, diameter: float):
        if (name, diameter) not in self.beds:
            bed = pour(self.ws, MEDIA[name], CoarseGraining(diameter), self.box, seed=1)
            self.beds[name, diameter] = bed
            self.rows.append(_bed_row(name, "strokes", bed))
        return self.beds[name, diameter]


def strokes(ws: Workspace, cfg: Config, zeta_dem: dict, beds: StrokeBeds) -> tuple[list[dict], list[dict], dict]:
    """(stroke rows, re-entry rows, traces for the plots)."""
    limb, fins, mass = limb_and_fins()
    spec = cfg.stroke
    rows, again, traces = [], [], {}
    for name, diameter in cfg.stroke_media.items():
        grains = MEDIA[name]
        bed = beds(name, diameter)
        for letter, outline in fins.items():
            _note(f"stroke, {name}, fin {letter}")
            placed = place_stroke(limb, _scaled_polygon(outline), spec, bed.state.surface, 0.6 * diameter * MM)
            sp, path, mesh = placed.stroke, placed.path, placed.mesh
            cents, areas = elements(_scaled_polygon(outline), 24, 12)
            cents = limb.place(cents, *sp.start) + [0.0, 0.0, placed.dz]
            normal = limb.normal(*sp.start)
            first = drive(ws, bed, mesh, path, spec.sample_dt, name=f"stroke-{name}-{letter}")
            rft = path_forces(cents, normal, areas, first.path, first.windows, bed.state.surface, grains.rft_zeta,
                              grains.rft_coef)
            back = immersed_backsweep(cents, areas, first.path, first.windows, bed.state.surface)
            weight = mass * G
            dem_o = outcome(first.windows, first.forces, back, weight, grains.belly_friction)
            rft_o = outcome(first.windows, rft, back, weight, grains.belly_friction)
            k = zeta_dem.get(name, grains.rft_zeta) / grains.rft_zeta
            cal_o = outcome(first.windows, rft * k, back, weight, grains.belly_friction)
            rows.append({"medium": name, "fin": f"{letter} ({FINS[letter]})", "impulse DEM N s": dem_o.impulse,
                         "impulse RFT N s": rft_o.impulse, "relative": (rft_o.impulse - dem_o.impulse) / dem_o.impulse,
                         "impulse RFT@zeta_DEM": cal_o.impulse, "mean thrust DEM N": dem_o.mean_thrust,
                         "mean thrust RFT N": rft_o.mean_thrust, "lift impulse DEM": dem_o.lift_impulse,
                         "lift impulse RFT": rft_o.lift_impulse, "dx DEM cm": 100 * dem_o.displacement,
                         "dx RFT cm": 100 * rft_o.displacement, "dx RFT@zeta_DEM cm": 100 * cal_o.displacement,
                         "surface offset mm": 1000 * sp.surface, "wall_s": first.seconds})
            traces[(name, letter)] = {"t": first.windows.mean(axis=1), "dem": first.forces, "rft": rft}
            if letter in cfg.reentry.get(name, ()):
                again.append(_reentry(ws, bed, first, mesh, path, spec, cents, areas, dem_o, weight,
                                      grains, name, letter, traces))
    _rank(rows)
    return rows, again, traces


def _reentry(ws, bed, first, mesh, path, spec, cents, areas, dem_o, weight, grains, name, letter, traces):
    second = drive(ws, first.after, mesh, path, spec.sample_dt, settle=0.05, name=f"reentry-{name}-{letter}")
    back2 = immersed_backsweep(cents, areas, second.path, second.windows, bed.state.surface)
    o2 = outcome(second.windows, second.forces, back2, weight, grains.belly_friction)
    traces[(name, letter, "again")] = {"t": second.windows.mean(axis=1), "dem": second.forces}
    p = path.points(cents, 0.5 * path.duration)  # the fin's elements mid-sweep: where to measure the bed
    zone = (p[:, 0].min() - 0.01, p[:, 0].max() + 0.01, p[:, 1].min(), p[:, 1].max())
    top = bed.state.surface
    phi0 = solid_fraction(bed.xyz, bed.radius, zone, top - spec.depth, top - 0.005)
    phi1 = solid_fraction(first.after.xyz, first.after.radius, zone, top - spec.depth, top - 0.005)
    cell = 2e-3 * bed.scale.diameter_mm
    _, _, h0 = surface_map(bed.xyz, bed.radius, bed.column, cell)
    _, _, h1 = surface_map(first.after.xyz, first.after.radius, bed.column, cell)
    ratio = o2.impulse / dem_o.impulse
    return {"medium": name, "fin": letter, "impulse fresh N s": dem_o.impulse, "impulse re-entry N s": o2.impulse,
            "ratio": ratio, "kappa equivalent (1 - ratio)": 1.0 - ratio,
            "mean thrust fresh N": dem_o.mean_thrust, "mean thrust re-entry N": o2.mean_thrust,
            "dx fresh cm": 100 * dem_o.displacement, "dx re-entry cm": 100 * o2.displacement,
            "packing swept zone before": phi0, "packing swept zone after": phi1,
            "heap max mm": 1000 * float(np.nanmax(h1 - h0)), "trough mm": 1000 * float(np.nanmin(h1 - h0)),
            "RFT ratio": 1.0, "wall_s": second.seconds}


def _rank(rows: list[dict]) -> None:
    """Rank the fins per medium by each measure (1 = most; ties share the better rank)."""
    for name in {r["medium"] for r in rows}:
        mine = [r for r in rows if r["medium"] == name]
        for key in ("impulse DEM N s", "impulse RFT N s", "dx DEM cm", "dx RFT cm"):
            label = "rank " + " ".join(key.split()[:2])
            for r in mine:
                r[label] = 1 + sum(other[key] > r[key] for other in mine)


# --- presentation ---------------------------------------------------------------------------------

def plots(plate_rows, traces, compliant: dict | None = None, mode: str = "full") -> dict[str, bytes]:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from learning.sim.rft import alpha

    out = {}
    media = sorted({r["medium"] for r in plate_rows})
    if media:
        fig, axes = plt.subplots(len(media), 2, figsize=(10, 3.6 * len(media)), squeeze=False)
        g = np.linspace(-90, 90, 181)
        for i, name in enumerate(media):
            grains = MEDIA[name]
            mine = [r for r in plate_rows if r["medium"] == name and r["alpha_z^ DEM"] is not None]
            for j, comp in enumerate(("x", "z")):
                ax = axes[i, j]
                for k, beta in enumerate(sorted({r["beta"] for r in mine})):
                    colour = f"C{k}"
                    a = alpha(beta * DEG, g * DEG, np.asarray(grains.rft_coef))[j]
                    ax.plot(g, a, color=colour, lw=1, label=f"RFT beta={beta:g}")
                    pts = [(r["gamma"], r[f"alpha_{comp}^ DEM"]) for r in mine if r["beta"] == beta]
                    ax.plot(*zip(*pts), "o", color=colour, label=f"DEM beta={beta:g}")
                ax.set_xlabel("gamma (deg)")
                ax.set_ylabel(f"alpha_{comp} / zeta")
                ax.set_title(f"{name}: alpha_{comp} / zeta (each model's own)")
                ax.grid(alpha=0.3)
            axes[i, 1].legend(fontsize=6, ncol=2)
        out["dem-plates.png"] = _png(fig, plt, io)
    keys = [k for k in traces if len(k) == 2]
    if keys:
        media = sorted({k[0] for k in keys})
        fig, axes = plt.subplots(len(media), 4, figsize=(14, 3.2 * len(media)), squeeze=False, sharey="row")
        for i, name in enumerate(media):
            for j, letter in enumerate(FINS):
                ax = axes[i, j]
                tr = traces.get((name, letter))
                if tr is None:
                    continue
                ax.plot(tr["t"], 2 * tr["dem"][:, 0], label="DEM", color="C0")
                ax.plot(tr["t"], 2 * tr["rft"][:, 0], label="RFT", color="C1")
                again = traces.get((name, letter, "again"))
                if again is not None:
                    ax.plot(again["t"], 2 * again["dem"][:, 0], label="DEM re-entry", color="C2", ls="--")
                ax.set_title(f"{name}: fin {letter} ({FINS[letter]})")
                ax.set_xlabel("t (s)")
                ax.grid(alpha=0.3)
            axes[i, 0].set_ylabel("thrust of two fins (N)")
            axes[i, 0].legend(fontsize=7)
        out["dem-strokes.png"] = _png(fig, plt, io)
    if compliant and compliant["traces"]:
        out[f"dem-compliant-{mode}.png"] = _png(dem_compliant.figure(compliant, plt), plt, io)
    return out


def _png(fig, plt, io) -> bytes:
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


def markdown(data: dict, images: list[str]) -> str:
    cols = ["medium", "beta", "gamma", "depth_cm", "alpha_x DEM", "alpha_x RFT", "alpha_z DEM", "alpha_z RFT",
            "alpha_x^ DEM", "alpha_x^ RFT", "alpha_z^ DEM", "alpha_z^ RFT", "d(alpha_x^)", "d(alpha_z^)"]
    sens = data["checks"].get("sensitivity")
    parts = [f"### DEM reference ({data['mode']} run, {data['wall_s']:.0f} s)\n",
             "LIGGGHTS 3.8 beside the project's RFT, same geometry and path (benchmarks/dem.py, "
             "docs/simulator-validity.md). alpha in N/cm^3; alpha^ = alpha / zeta of the same model "
             f"(DEM: its own alpha_z(0, 90) over the plunge, depths {data['config']['plunge_cm']} cm).\n",
             "Beds:\n", table(data["checks"]["beds"]),
             "\n1. Plate (3.81 x 2.54 x 0.64 cm) at tilt beta moved along gamma, steady alpha:\n",
             table(data["plates"], cols),
             "\nThe gamma = 90 intrusion at depths (RFT: alpha independent of depth):\n",
             table(data["depths"]),
             f"\nzeta: DEM {_fmt(data['zeta_dem'])}; RFT { {k: round(MEDIA[k].rft_zeta, 3) for k in data['zeta_dem']} }.\n"]
    if sens:
        parts += [f"\nSensitivity of the beta = 0 plunge's alpha_z (depths {data['config']['plunge_cm']}): scatter between "
                  f"two pours {sens['replicate']:.3f}, modulus x{data['config']['stiffness_factor']:g} "
                  f"{sens['stiffness']:.3f}"
                  + (f", grains x0.8 {sens['coarse']:.3f}" if sens.get("coarse") is not None else "") + ":\n",
                  table(sens["rows"])]
    if data["strokes"]:
        parts += ["\n2. One power stroke per fin, body held (two fins: thrust and lift doubled). dx: anchored-fin "
                  "estimate. RFT@zeta_DEM: the RFT with the DEM's zeta. Surface offset: the sand surface above the "
                  "belly's underside that puts every fin's deepest point at the same depth.\n", table(data["strokes"])]
        parts += [f"\nFin ranking ({m}) by impulse: DEM {_order(data['strokes'], m, 'impulse DEM N s')}, RFT "
                  f"{_order(data['strokes'], m, 'impulse RFT N s')}; by displacement: DEM "
                  f"{_order(data['strokes'], m, 'dx DEM cm')}, RFT {_order(data['strokes'], m, 'dx RFT cm')}.\n"
                  for m in dict.fromkeys(r["medium"] for r in data["strokes"])]
    if data["reentry"]:
        parts += ["\n3. Re-entry: the same stroke again in the disturbed bed (RFT has no memory: ratio 1).\n",
                  table(data["reentry"])]
    if data.get("compliant"):
        parts += ["\n", dem_compliant.markdown(data["compliant"], data["checks"].get("sensitivity"))]
    parts += [f"\n![{n}]({n})\n" for n in images]
    return "".join(parts)


def _order(rows: list[dict], medium: str, key: str) -> str:
    mine = sorted((r for r in rows if r["medium"] == medium), key=lambda r: -r[key])
    return " > ".join(r["fin"].split()[0] for r in mine)


def _fmt(d: dict) -> str:
    return ", ".join(f"{k} {v:.3f}" for k, v in d.items())


def _compliant(ws: Workspace, cfg: Config, beds: StrokeBeds, stroke_rows: list[dict]) -> dict:
    """Experiment 4, reusing experiment 2's drive of the same fin as its rigid fin in one drive."""
    fin = CrawlerDesign().fin.shape
    single = {r["medium"]: (r["impulse DEM N s"], r["lift impulse DEM"]) for r in stroke_rows
              if r["fin"].endswith(f"({fin})") and cfg.stroke_media.get(r["medium"]) == cfg.compliant.get(r["medium"])}
    return dem_compliant.experiment(ws, dem_compliant.CompliantConfig(cfg.compliant, cfg.stroke,
                                                                      iterations=cfg.coupling_iterations), beds, single)


def run(quick: bool = False) -> dict:
    cfg = QUICK if quick else FULL
    t0 = time.perf_counter()
    try:
        with Workspace() as ws:
            plate_rows, depth_rows, zeta, checks = plates(ws, cfg)
            t_plates = time.perf_counter() - t0
            beds = StrokeBeds(ws, cfg)
            stroke_rows, reentry_rows, traces = strokes(ws, cfg, zeta, beds)
            t_strokes = time.perf_counter() - t0 - t_plates
            compliant = _compliant(ws, cfg, beds, stroke_rows)
    except DemError as e:
        print(f"dem: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    checks["beds"] += beds.rows
    data = {"mode": "quick" if quick else "full", "wall_s": time.perf_counter() - t0, "plates_wall_s": t_plates,
            "strokes_wall_s": t_strokes, "compliant_wall_s": time.perf_counter() - t0 - t_plates - t_strokes,
            "config": {"plates": cfg.plates, "depth_turn_cm": 100 * cfg.plate_setup.depth_turn,
                       "plunge_cm": [round(100 * cfg.plate_setup.plunge_from * cfg.plate_setup.depth_turn, 2),
                                     100 * cfg.plate_setup.depth_turn], "plate_diameter_mm": cfg.plate_diameter_mm,
                       "stroke_media": cfg.stroke_media, "stiffness_factor": cfg.stiffness_factor,
                       "stroke": {"fin_down_deg": cfg.stroke.fin_down / DEG, "base_from_deg": cfg.stroke.base_from / DEG,
                                  "base_to_deg": cfg.stroke.base_to / DEG, "depth_cm": 100 * cfg.stroke.depth,
                                  "speed_m_s": cfg.stroke.speed}},
            "zeta_dem": zeta, "plates": plate_rows, "depths": depth_rows, "checks": checks,
            "strokes": stroke_rows, "reentry": reentry_rows,
            "compliant": {k: v for k, v in compliant.items() if k != "traces"}}
    images = plots(plate_rows, traces, compliant, data["mode"])
    data = json.loads(json.dumps(data, default=float))
    # the force histories go to benchmarks/out only (results.json keeps the tables)
    save("dem", {**data, "traces": {" ".join(k): {n: np.asarray(v).tolist() for n, v in tr.items()}
                                    for k, tr in traces.items()}, "compliant traces": compliant["traces"]})
    return {"markdown": markdown(data, list(images)), "images": images, **data}


def publish(section: str, images: dict[str, bytes], result: dict, md_path: Path, json_path: Path,
            name: str = "dem") -> None:
    """Write the section `name` into results.md and its key into results.json, keeping the rest;
    every file is written whole (temporary file, then rename)."""
    for image, png in images.items():
        write_atomic(md_path.parent / image, png)
    md = md_path.read_text() if md_path.exists() else "# chelonia benchmarks\n"
    write_atomic(md_path, with_section(md, section, name))
    data = json.loads(json_path.read_text()) if json_path.exists() else {}
    data[name] = result
    write_atomic(json_path, json.dumps(data, indent=2, default=float) + "\n")


def compliant_only(quick: bool = False) -> dict:
    """Experiment 4 alone: the same beds and decks as in the whole set, so the same numbers."""
    cfg = QUICK if quick else FULL
    t0 = time.perf_counter()
    try:
        with Workspace() as ws:
            result = _compliant(ws, cfg, StrokeBeds(ws, cfg), [])
    except DemError as e:
        print(f"dem: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    return {"mode": "quick" if quick else "full", "wall_s": time.perf_counter() - t0, **result}


def publish_compliant(result: dict, md_path: Path = HERE / "results.md", json_path: Path = HERE / "results.json") -> str:
    """Experiment 4 alone into its own section ("dem-compliant") of results.md and key of results.json,
    its traces into benchmarks/out; returns the section."""
    save("dem-compliant", result)
    images = plots([], {}, result, result["mode"])
    section = (f"### DEM reference, experiment 4 alone ({result['mode']} run, {result['wall_s']:.0f} s)\n"
               "`python -m benchmarks.dem` (full) or `--quick`; the same decks as in `python benchmarks/run.py dem`.\n"
               + dem_compliant.markdown(result, None) + "".join(f"\n![{n}]({n})\n" for n in images))
    publish(section, images, {k: v for k, v in result.items() if k != "traces"}, md_path, json_path, "dem-compliant")
    return section


if __name__ == "__main__":  # python -m benchmarks.dem [--quick]: experiment 4 alone
    print(publish_compliant(compliant_only("--quick" in sys.argv[1:])))
