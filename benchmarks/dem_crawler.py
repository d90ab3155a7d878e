"""DEM crawler: the whole robot free in the particle bed (learning.dem.crawler) beside the simulator on
the very same joint paths.

    python benchmarks/run.py dem-crawler --quick   # every experiment, coarse grains, one gait cycle (< 15 min)
    python benchmarks/run.py dem-crawler           # the full run (hours; resumable)
    python -m benchmarks.dem_crawler [--quick] [--workers N] [--retry-failed] [--table]
        # the same; --retry-failed reruns the stored failures too; --table rebuilds the tables only

Experiments, poppy first, then desert sand in the full run: fins A-D as designed and depth-matched
(each fin's mount lowered by the stroke experiment's surface offset, so its deepest point reaches as
deep as the others'), each on a hand-made gait and on its own learned mean gait (GrouPS on sim:poppy,
the demo's budget). Each experiment's result goes to a file the moment it finishes, and a rerun skips
what is there: the full run's to benchmarks/stored/dem-crawler-full.json, which is tracked, so a run that
outlasts one sitting is committed part by part and resumed from any clone; the quick run's to the
untracked benchmarks/out/dem-crawler-quick.json. The learned gaits sit beside each (…-gaits.json). The tables are built from that file; the
simulator's side is recomputed from the stored joint paths by `simulator_side(..., **options)`, so
another body model is one more column without rerunning the DEM."""
from __future__ import annotations

import json
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from benchmarks.common import OUT, table, write_atomic
from benchmarks.dem import publish as write
from chelonia.design import CrawlerDesign
from chelonia.model.morphology import morphology_of
from learning.dem import DemError
from learning.dem.body_mesh import BodyMesh, body_mesh
from learning.dem.crawler import CrawlSetup, crawl
from learning.dem.deck import Box
from learning.dem.grains import MEDIA, CoarseGraining
from learning.dem.pose import Pose, rotvec
from learning.dem.simulation import Workspace, pour
from learning.envs import make
from learning.protocol import command_path
from learning.runner import MemoryLog, Runner, RunSpec, policy_of
from learning.sim.crawler import VERSIONS, Crawler, SimConfig
from learning.sim.media import medium as sim_medium
from learning.sim.morphology import Morphology

HERE = Path(__file__).resolve().parent
FINS = {"A": "caretta", "B": "rectangle", "C": "natator", "D": "ellipse"}
# mm: the stroke experiment's surface offsets (benchmarks/results.md, "DEM reference", table 2), read here as
# the fin mount lowered by that much, which puts each fin's deepest point where the surface offset put it
OFFSETS_MM = {"A": 3.7, "B": -8.7, "C": 2.8, "D": -2.3}
STEPS_PER_CYCLE = 10  # the periodic policy: T = 20 steps, two cycles (sin 720 deg t / T)


@dataclass(frozen=True)
class Config:
    media: tuple[str, ...]
    diameter_mm: dict  # medium -> DEM grain diameter
    cycles: int
    setup: CrawlSetup
    pours: dict  # fin letter -> pour seeds (the first is every other experiment's bed)
    margin: float  # m of bed beyond the reach of body and fins, and below the deepest fin (two grains or more: grains
    # crushed between a fin and the floor would jam)
    workers: int = 2


# quick: a smoke run of every experiment. 18 mm grains (one to three across the fins' depth), 1 m/s (rho v^2 ~
# 540 Pa, a tenth of the stress at the fins' 2-5 cm depth) and one run per stretch: its residual corrects the next
# stretch's first guess (the explicit staggered scheme), so the fixed point is approached along the path
QUICK = Config(("poppy",), {"poppy": 18.0}, 1, CrawlSetup(speed=1.0, iterations=1, settle_iterations=8, samples=6,
                                                          tol=0.2), {"A": (1,)}, 0.036)
# full: 14 mm grains (the stroke experiment's 5 mm would take ~60x longer), 0.4 m/s (rho v^2 ~ 90 Pa, < 2 % of
# the stress at 2 cm), up to three runs per stretch, two cycles, two pours of fin A's bed
FULL = Config(("poppy", "desert"), {"poppy": 14.0, "desert": 14.0}, 2,
              CrawlSetup(speed=0.4, iterations=3, settle_iterations=10), {"A": (1, 2)}, 0.03)


def design_of(letter: str, matched: bool) -> Morphology:
    """Fin `letter`'s morphology, as designed or with its mount lowered by OFFSETS_MM (depth-matched)."""
    m = morphology_of(CrawlerDesign().with_fin(FINS[letter]))
    if not matched:
        return m
    d = m.to_json()
    d["shoulder_mm"] = [d["shoulder_mm"][0], d["shoulder_mm"][1], d["shoulder_mm"][2] - OFFSETS_MM[letter]]
    return Morphology.from_json(d)


def hand_gait(m: Morphology, T: int = 20) -> np.ndarray:
    """A hand-made gait, targets (1, T, 4) rad: the base joints sweep +-20 deg (cos, forward first), the
    fins 30 deg below neutral mid-sweep back (power stroke) and 30 deg above it mid-sweep forward."""
    phi = 4.0 * np.pi * np.arange(T) / T
    base, fin = np.radians(20.0) * np.cos(phi), -np.radians(30.0) * np.sin(phi)
    n = np.asarray(m.neutral_rad)
    q = np.column_stack([n[0] + fin, n[1] + fin, n[2] + base, n[3] + base])
    lim = np.asarray(m.limits_rad)
    return np.clip(q, lim[:, 0], lim[:, 1])[None]


def learned_gait(m: Morphology, seed: int = 0) -> np.ndarray:
    """The mean gait (1, T, 4) of one GrouPS session on sim:poppy with the demo's budget (10 iterations x
    20 rollouts)."""
    env = make("sim:poppy", m)
    runner = Runner(RunSpec("groups", {}, 10, 20, seed), env, MemoryLog())
    last = runner.run()[-1]
    return policy_of(m).trajectories(np.asarray(last.mean_theta)[None])


def experiments(cfg: Config) -> list[dict]:
    """Every experiment's key, in the order they run (the most telling first)."""
    out = []
    for med in cfg.media:
        for gait in ("hand", "learned"):
            for matched in (False, True):
                for letter in FINS:
                    for seed in cfg.pours.get(letter, (1,)) if (gait, matched) == ("hand", False) else (1,):
                        out.append({"medium": med, "fin": letter, "depth": "matched" if matched else "designed",
                                    "gait": gait, "pour": seed})
    return out


def key(e: dict) -> str:
    return f"{e['medium']}/{e['fin']}/{e['depth']}/{e['gait']}/pour{e['pour']}"


def gait_paths(cfg: Config, gaits_file: Path) -> dict:
    """fin letter -> {"hand": q, "learned": q} (1, T, 4), learned once and kept in gaits_file."""
    stored = json.loads(gaits_file.read_text()) if gaits_file.exists() else {}
    for letter in FINS:
        if letter not in stored:
            m = design_of(letter, False)
            stored[letter] = {"hand": hand_gait(m).tolist(), "learned": learned_gait(m).tolist()}
            write_atomic(gaits_file, json.dumps(stored) + "\n")
    return {k: {g: np.asarray(v) for g, v in d.items()} for k, d in stored.items()}


def bed_box(cfg: Config, bodies: list[tuple[BodyMesh, np.ndarray]], travel: float, behind: float = 0.03) -> Box:
    """A container for every body and path: the hull's footprint and every fin point below the belly
    over the path, `travel` m of advance ahead and `behind` m of retreat, `margin` around and below
    the deepest fin; the domain's room beyond the walls holds every fin point above the grains too
    (a lifted fin swings out over the walls), with `margin` to spare."""
    lo, hi, deepest = np.array([np.inf, np.inf]), np.array([-np.inf, -np.inf]), 0.0
    reach_lo, reach_hi = lo.copy(), hi.copy()
    for body, cmd in bodies:
        lo, hi = np.minimum(lo, body.hull[..., :2].reshape(-1, 2).min(0)), np.maximum(hi, body.hull[..., :2].reshape(-1, 2).max(0))
        for q in cmd:
            for side, (qf, qb) in (("left", (q[0], q[2])), ("right", (q[1], q[3]))):
                A, b = body.fin_pose(qf, qb, side)
                p = body.fin_outline @ A.T + b
                reach_lo, reach_hi = np.minimum(reach_lo, p[:, :2].min(0)), np.maximum(reach_hi, p[:, :2].max(0))
                wet = p[p[:, 2] < 0.0]
                if len(wet):
                    lo, hi = np.minimum(lo, wet[:, :2].min(0)), np.maximum(hi, wet[:, :2].max(0))
                    deepest = min(deepest, float(wet[:, 2].min()))
    m = cfg.margin
    room = max(0.0, float(np.max(np.concatenate([lo - reach_lo, reach_hi - hi])))) + m
    return Box(lo[0] - m - behind, hi[0] + travel + m, lo[1] - m, hi[1] + m, -deepest + m, room)


def medium_box(cfg: Config, med: str, gaits: dict) -> Box:
    """One container for every experiment of a medium: every fin, both depths, both gaits, and room
    ahead for 1.3 times the farthest the simulator takes any of them (at least 3 cm)."""
    d = cfg.diameter_mm[med] * 1e-3
    bodies, travel = [], 0.03
    for letter in FINS:
        for matched in (False, True):
            m = design_of(letter, matched)
            for q in gaits[letter].values():
                cmd = commands(m, q, cfg.cycles)
                bodies.append((body_mesh(m, 2.5 * d), cmd))
                sim = simulator_side({"fin": letter, "depth": "matched" if matched else "designed", "medium": med,
                                      "q": cmd.tolist()}, body="planar")  # the box every pour of the run has had
                travel = max(travel, 1.3 * sim["dx per cycle cm"] * cfg.cycles / 100.0)
    return bed_box(cfg, bodies, travel)


def commands(m: Morphology, q: np.ndarray, cycles: int) -> np.ndarray:
    """The executed commands (S + 1, 4) of `cycles` gait cycles (learning.protocol.command_path)."""
    q = np.asarray(q, dtype=float)
    return command_path(q.reshape((1,) + q.shape[-2:]), np.asarray(m.limits_rad), m.max_step_rad)[0][
        : cycles * STEPS_PER_CYCLE + 1]


# --- one experiment -------------------------------------------------------------------------------

def immersed_sweep(body: BodyMesh, qa, qb, pose_a: Pose, pose_b: Pose, surface: float) -> tuple[float, float, float]:
    """(immersion weight m^3, backward sweep of the fins relative to the body, backward displacement in
    the world) between two instants, both m along the body's heading at the start: the fins' outline
    points weighted by depth below `surface` (where RFT puts the load). A fin holds when its world
    displacement is less than half its sweep (the body advanced by more than half of it)."""
    head = pose_a.R[:, 0] * np.array([1.0, 1.0, 0.0])
    head = head / np.linalg.norm(head)
    w_sum = rel = world = 0.0
    for side, (i, j) in (("left", (0, 2)), ("right", (1, 3))):
        A0, b0 = body.fin_pose(qa[i], qa[j], side)
        A1, b1 = body.fin_pose(qb[i], qb[j], side)
        p0, p1 = body.fin_outline @ A0.T + b0, body.fin_outline @ A1.T + b1
        w0, w1 = pose_a.world(p0), pose_b.world(p1)
        w = np.maximum(surface - 0.5 * (w0[:, 2] + w1[:, 2]), 0.0)
        w_sum += w.sum()
        rel += float(w @ ((p0 - p1) @ pose_a.R.T @ head))
        world += float(w @ ((w0 - w1) @ head))
    if w_sum <= 0:
        return 0.0, 0.0, 0.0
    return float(w_sum), rel / w_sum, world / w_sum


def outcomes(body: BodyMesh, q: np.ndarray, poses: list[Pose], surface: float, cycles: int) -> dict:
    """The per-fin measures from joint commands (S + 1, 4) and the body's poses after each control
    step (S + 1), the same for the DEM and the simulator."""
    x = np.array([p.o[0] for p in poses])
    per = [x[(c + 1) * STEPS_PER_CYCLE] - x[c * STEPS_PER_CYCLE] for c in range(cycles)]
    stroke = held = 0
    for k in range(len(q) - 1):
        w, rel, world = immersed_sweep(body, q[k], q[k + 1], poses[k], poses[k + 1], surface)
        if w > 0 and rel > 1e-4:  # a power stroke: fins in the bed sweeping back by more than 0.1 mm
            stroke += 1
            held += int(world < 0.5 * rel)
    att = np.array([p.coordinates()[3:] for p in poses])
    return {"dx per cycle cm": 100 * float(np.mean(per)), "dx cycles cm": [100 * float(v) for v in per],
            "hold share": held / stroke if stroke else float("nan"), "stroke steps": stroke,
            "pitch range deg": float(np.degrees(np.ptp(att[:, 1]))), "roll range deg": float(np.degrees(np.ptp(att[:, 0])))}


def run_one(cfg_name: str, e: dict, q: list, bed) -> dict:
    """One DEM experiment in its own workspace (a worker process) from the poured `bed` (the body
    starts at the world origin): crawl, measure."""
    cfg = QUICK if cfg_name == "quick" else FULL
    t0 = time.perf_counter()
    m = design_of(e["fin"], e["depth"] == "matched")
    d = cfg.diameter_mm[e["medium"]]
    body = body_mesh(m, 2.5 * d * 1e-3, 0.8 * d * 1e-3)
    cmd = commands(m, np.asarray(q), cfg.cycles)
    box = bed.box
    try:
        with Workspace() as ws:
            run = crawl(ws, bed, body, cmd, cfg.setup, name="crawl", on_stretch=lambda s: print(
                f"dem-crawler: {key(e)} {s.phase} {s.step}: {s.iterations} run(s), residual "
                f"{np.abs(s.residual).max():.2f}, x {100 * s.pose1[0]:.2f} cm", file=sys.stderr, flush=True))
    except DemError as err:  # recorded with its reason, never as a distance
        return {**e, "failed": str(err), "q": cmd.tolist(), "box": {k: float(v) for k, v in asdict(box).items()},
                "grains": bed.state.count, "d_mm": d, "wall_s": time.perf_counter() - t0}
    gait = run.gait
    poses = [_pose(gait[0].pose0)] + [_pose(s.pose1) for s in gait[cfg.setup.per_step - 1::cfg.setup.per_step]]
    meas = outcomes(body, cmd, poses, bed.state.surface, cfg.cycles)
    f_hull = np.array([s.hull_force for s in gait])
    f_fin = np.array([s.fin_force for s in gait])
    settle = run.stretches[0]
    return {**e, **meas, "hull drag N": float(-f_hull[:, 0].mean()), "hull lift N": float(f_hull[:, 2].mean()),
            "fin thrust N": float(f_fin[:, 0].mean()), "fin lift N": float(f_fin[:, 2].mean()),
            "sinkage mm": 1000 * float(bed.state.surface - settle.pose1[2]),
            "unbalanced": sum(not s.converged for s in gait), "runs": sum(s.iterations for s in run.stretches),
            "max residual": float(max(np.abs(s.residual).max() for s in gait)),
            "grains": bed.state.count, "d_mm": d, "surface_m": bed.state.surface,
            "path": [s.pose1.tolist() for s in gait], "start": gait[0].pose0.tolist(), "q": cmd.tolist(),
            "box": {k: float(v) for k, v in asdict(box).items()}, "pour_s": bed.seconds,
            "liggghts_s": float(sum(s.seconds for s in run.stretches)),
            "wall_s": time.perf_counter() - t0}


def _pose(c) -> Pose:
    c = np.asarray(c, dtype=float)
    roll, pitch, yaw = c[3:]
    R = rotvec([0, 0, yaw]) @ rotvec([0, pitch, 0]) @ rotvec([roll, 0, 0])
    return Pose(R, c[:3])


# --- the simulator on the same paths --------------------------------------------------------------

def simulator_side(result: dict, **options) -> dict:
    """The simulator's measures on the DEM experiment's joint commands: learning.sim.crawler.Crawler
    with SimConfig(**options) on the simulator's medium of the same name (the six-degree-of-freedom body,
    or the planar one with body="planar"). The commands are fed as targets of one control step each."""
    m = design_of(result["fin"], result["depth"] == "matched")
    cmd = np.asarray(result["q"])
    sim = Crawler(m, sim_medium(result["medium"]), SimConfig(**options))
    out = sim.simulate(cmd[None])  # these commands as targets are executed as they are (then closed back)
    pose = out.at_steps(out.pose)[0]  # x, y, height (cm), roll, pitch, yaw (rad) at each control step
    ends = out.sinkage[0, out.substeps - 1::out.substeps]
    h = np.concatenate([ends[:1], ends])
    body = body_mesh(m, 0.02)
    poses = [Pose(rotvec([0, 0, p[5]]) @ rotvec([0, p[4], 0]) @ rotvec([p[3], 0, 0]),
                  np.array([p[0] / 100, p[1] / 100, hh / 100])) for p, hh in zip(pose, h)]
    n = len(cmd)
    meas = outcomes(body, np.asarray(out.commanded[0])[:n], poses[:n], 0.0, (n - 1) // STEPS_PER_CYCLE)
    return {**meas, "converged": bool(out.converged[0])}


# --- the run, the file, the tables ---------------------------------------------------------------

STORED = Path(__file__).resolve().parent / "stored"  # tracked: the full run spans sittings and clones


def results_file(mode: str) -> Path:
    return (STORED if mode == "full" else OUT) / f"dem-crawler-{mode}.json"


def gaits_file(mode: str) -> Path:
    return results_file(mode).with_name("dem-crawler-gaits.json")


def run(quick: bool = False, workers: int | None = None, retry_failed: bool = False) -> dict:
    cfg = QUICK if quick else FULL
    mode = "quick" if quick else "full"
    path = results_file(mode)
    path.parent.mkdir(exist_ok=True)
    t0 = time.perf_counter()
    gaits = gait_paths(cfg, gaits_file(mode))
    done = json.loads(path.read_text()) if path.exists() else {}
    todo = [e for e in experiments(cfg) if key(e) not in done or (retry_failed and "failed" in done[key(e)])]
    todo.sort(key=lambda e: key(e) not in done)  # a retried failure first (stable: otherwise in order)
    print(f"dem-crawler: {len(todo)} of {len(experiments(cfg))} experiments to run", file=sys.stderr, flush=True)
    lock = threading.Lock()

    def store(e: dict, fut) -> None:  # as each experiment finishes, in whatever order
        res = fut.result()
        with lock:
            done = json.loads(path.read_text()) if path.exists() else {}
            done[key(e)] = res
            write_atomic(path, json.dumps(done, default=float) + "\n")
        print(f"dem-crawler: {key(e)} " + (f"failed: {res['failed']}" if "failed" in res else
              f"{res['dx per cycle cm']:.2f} cm/cycle, hold {res['hold share']:.2f}") + f", {res['wall_s']:.0f} s",
              file=sys.stderr, flush=True)

    try:
        with Workspace() as beds_ws, ProcessPoolExecutor(max_workers=workers or cfg.workers) as pool:
            futures = []
            # each medium's beds poured once (deterministic for their seeds) just before its experiments are
            # handed out in order, so the workers start on one medium while the next one's beds are poured
            for med in dict.fromkeys(e["medium"] for e in todo):
                box = medium_box(cfg, med, gaits)
                beds = {seed: pour(beds_ws, MEDIA[med], CoarseGraining(cfg.diameter_mm[med]), box, seed=seed)
                        for seed in dict.fromkeys(e["pour"] for e in todo if e["medium"] == med)}
                for e in (e for e in todo if e["medium"] == med):
                    fut = pool.submit(run_one, mode, e, gaits[e["fin"]][e["gait"]][0].tolist(), beds[e["pour"]])
                    fut.add_done_callback(lambda f, e=e: store(e, f))
                    futures.append(fut)
            for fut in futures:
                fut.result()
    except DemError as err:
        print(f"dem-crawler: {err}", file=sys.stderr)
        raise SystemExit(2) from None
    return report(mode, time.perf_counter() - t0)


# column -> SimConfig options. "simulator": the planar body (model 2) whose joints follow their commands, as the
# DEM's do (the same paths); "sim+servo": the planar body with its servos (they lag under load); "sim rigid6": the
# six-degree-of-freedom body (the simulator's default) on the same paths
SIM_COLUMNS = {"simulator": {"servo": False, "body": "planar"}, "sim+servo": {"body": "planar"},
               "sim rigid6": {"servo": False, "body": "rigid6"}}


def rows(mode: str, columns: dict | None = None) -> list[dict]:
    """One row per DEM experiment with each simulator column beside it, from the stored results."""
    path = results_file(mode)
    done = json.loads(path.read_text()) if path.exists() else {}
    out = []
    for k, r in done.items():
        if "failed" in r:
            nan = float("nan")
            r = {**r, "dx per cycle cm": nan, "hold share": nan, "pitch range deg": nan, "roll range deg": nan,
                 "hull drag N": nan, "fin lift N": nan, "hull lift N": nan, "sinkage mm": nan, "unbalanced": None,
                 "runs": None}
        row = {"medium": r["medium"], "fin": r["fin"], "depth": r["depth"], "gait": r["gait"], "pour": r["pour"],
               "dx/cycle DEM cm": r["dx per cycle cm"], "hold DEM": r["hold share"], "pitch DEM deg": r["pitch range deg"],
               "roll DEM deg": r["roll range deg"], "hull drag DEM N": r["hull drag N"], "fin lift DEM N": r["fin lift N"],
               "hull lift DEM N": r["hull lift N"], "sinkage DEM mm": r["sinkage mm"]}
        for name, options in (columns or SIM_COLUMNS).items():
            s = simulator_side(r, **options)
            row[f"dx/cycle {name} cm"] = s["dx per cycle cm"]
            row[f"hold {name}"] = s["hold share"]
            row[f"pitch {name} deg"] = s["pitch range deg"]
        row.update({"unbalanced": r["unbalanced"], "runs": r["runs"], "wall_s": r["wall_s"],
                    "failed": r.get("failed", "")})
        out.append(row)
    return out


def summary(table_rows: list[dict], columns: dict | None = None) -> list[dict]:
    """Per medium, fin, depth and gait: the DEM's mean over pours with its scatter (half the range of
    the pours, where there are two) beside each simulator column."""
    groups: dict = {}
    for r in table_rows:
        groups.setdefault((r["medium"], r["gait"], r["depth"], r["fin"]), []).append(r)
    out = []
    for (med, gait, depth, fin), rs in sorted(groups.items()):
        rs = [r for r in rs if not r["failed"]] or rs
        dx = np.array([r["dx/cycle DEM cm"] for r in rs])
        row = {"medium": med, "gait": gait, "depth": depth, "fin": f"{fin} ({FINS[fin]})", "pours": len(rs),
               "dx/cycle DEM cm": float(dx.mean()), "scatter cm": float(np.ptp(dx) / 2) if len(rs) > 1 else None,
               "hold DEM": float(np.mean([r["hold DEM"] for r in rs])),
               "pitch DEM deg": float(np.mean([r["pitch DEM deg"] for r in rs]))}
        for name in (columns or SIM_COLUMNS):
            row[f"dx/cycle {name} cm"] = rs[0][f"dx/cycle {name} cm"]
            row[f"hold {name}"] = rs[0][f"hold {name}"]
            row[f"pitch {name} deg"] = rs[0][f"pitch {name} deg"]
        out.append(row)
    return out


def ranking(summary_rows: list[dict], column: str) -> dict:
    """(medium, gait, depth) -> fins in order of `column`, best first."""
    out = {}
    for r in summary_rows:
        out.setdefault((r["medium"], r["gait"], r["depth"]), []).append((r[column], r["fin"].split()[0]))
    def order(v):
        ok = sorted(((x, f) for x, f in v if np.isfinite(x)), reverse=True)
        return " > ".join(f for _, f in ok) + "".join(f" ({f} failed)" for x, f in v if not np.isfinite(x))

    return {k: order(v) for k, v in out.items()}


def figure(mode: str):
    """Per fin: the bed seen from above with the belly's outline where the body started and ended and
    the body frame's path of each experiment (top row), and the body's pitch along its advance (bottom)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = [r for r in json.loads(results_file(mode).read_text()).values() if "failed" not in r]
    fig, axes = plt.subplots(2, len(FINS), figsize=(4 * len(FINS), 7), squeeze=False)
    for j, letter in enumerate(FINS):
        top, side = axes[0, j], axes[1, j]
        mine = [r for r in done if r["fin"] == letter and r["medium"] == done[0]["medium"]]
        if mine:
            b = mine[0]["box"]
            top.add_patch(plt.Rectangle((100 * b["x0"], 100 * b["y0"]), 100 * (b["x1"] - b["x0"]),
                                        100 * (b["y1"] - b["y0"]), color="tan", alpha=0.35,
                                        label=f"bed, {mine[0]['grains']} grains of {mine[0]['d_mm']:g} mm"))
            belly = np.column_stack([np.asarray(design_of(letter, False).belly_mm) / 1000.0,
                                     np.zeros(len(design_of(letter, False).belly_mm))])
        for k, r in enumerate(mine):
            p = np.array([r["start"]] + r["path"])
            style = ("-" if r["depth"] == "designed" else "--")
            colour = f"C{k}"
            label = f"{r['depth']}, {r['gait']} gait, pour {r['pour']}"
            top.plot(100 * p[:, 0], 100 * p[:, 1], style, color=colour, marker=".", ms=3, lw=1, label=label)
            for c in (p[0], p[-1]):
                ring = _pose(c).world(belly)
                top.fill(100 * ring[:, 0], 100 * ring[:, 1], color=colour, alpha=0.12)
            side.plot(100 * (p[:, 0] - p[0, 0]), np.degrees(p[:, 4]), style, color=colour, marker=".", ms=3, lw=1)
        top.set_title(f"fin {letter} ({FINS[letter]}): bed, belly and path")
        top.set_xlabel("x (cm)")
        top.set_ylabel("y (cm)")
        top.set_aspect("equal")
        if mine:
            top.legend(fontsize=6, loc="lower right")
        side.set_xlabel("advance (cm)")
        side.set_ylabel("pitch (deg, + nose down)")
        for ax in (top, side):
            ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig, plt


def report(mode: str, wall_s: float) -> dict:
    """The section and the images of a run from the stored results."""
    import io

    table_rows = rows(mode)
    summ = summary(table_rows)
    title = "DEM crawler, quick" if mode == "quick" else "DEM crawler"
    cfg = QUICK if mode == "quick" else FULL
    ranks_dem, ranks_sim = ranking(summ, "dx/cycle DEM cm"), ranking(summ, "dx/cycle simulator cm")
    total = len(experiments(cfg))
    when = f"{wall_s:.0f} s this run" if wall_s > 0 else "a run in progress, tables from what it has stored"
    parts = [f"### {title} ({len(table_rows)} of {total} experiments, {when})\n",
             "The whole robot free in a LIGGGHTS bed (learning.dem.crawler: staggered quasi-static coupling, six "
             "balances about the centre of mass per stretch) beside the simulator (learning.sim.crawler: "
             "\"simulator\": the planar body of model 2 with joints that follow their commands as the DEM's do, "
             "\"sim+servo\": the same with its servos, \"sim rigid6\": the six-degree-of-freedom body of model "
             f"{VERSIONS['rigid6']}, the simulator's default) on the very same joint commands. Grains "
             f"{', '.join(f'{k} {v:g} mm' for k, v in cfg.diameter_mm.items())}; {cfg.cycles} gait cycle(s); fastest "
             f"point near the grains at {cfg.setup.speed:g} m/s; at most {cfg.setup.iterations} runs per stretch "
             f"(balanced: every row within {cfg.setup.tol:g} W). Hold: the share of power-stroke steps in which the "
             "fins' immersed points moved back in the world by less than half their sweep relative to the body. "
             "Depth matched: each fin's mount lowered by the stroke experiment's surface offset (A +3.7, B -8.7, C "
             "+2.8, D -2.3 mm). Scatter: half the range of two pours.\n",
             table(summ),
             "\nFin ranking by distance per cycle (DEM | simulator):\n"]
    parts += [f"- {med}, {gait} gait, {depth}: {ranks_dem[(med, gait, depth)]} | {ranks_sim[(med, gait, depth)]}\n"
              for (med, gait, depth) in ranks_dem]
    parts += ["\nPer experiment (hull drag: the hull's mean backward force from the grains; lifts: mean upward "
              "forces; sinkage: the settled belly below the bed's surface):\n", table(table_rows)]
    images = {}
    if table_rows:
        fig, plt = figure(mode)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=90)
        plt.close(fig)
        images[f"dem-crawler-{mode}.png"] = buf.getvalue()
        parts.append(f"\n![dem-crawler-{mode}.png](dem-crawler-{mode}.png)\n")
    section = "".join(parts)
    return {"markdown": section, "images": images, "mode": mode, "wall_s": wall_s, "summary": summ}


def publish(result: dict, md_path: Path = HERE / "results.md", json_path: Path = HERE / "results.json") -> str:
    name = "dem-crawler-quick" if result["mode"] == "quick" else "dem-crawler"
    section = result.pop("markdown")
    write(section, result.pop("images"), result, md_path, json_path, name)
    return section


def refuse(message: str) -> None:
    """Bad input: one line, exit 2."""
    print(message, file=sys.stderr)
    raise SystemExit(2)


def check_options(argv: list[str], allowed: tuple[str, ...] = ("--quick",)) -> None:
    """Refuse an option dem-crawler does not know (a misspelt --quick must not start the full run)."""
    for a in argv:
        if a.startswith("--") and a not in allowed:
            refuse(f"{a}: unknown option of dem-crawler; allowed: {', '.join(allowed)}")


def main(argv: list[str]) -> None:
    quick = "--quick" in argv
    workers = None
    if "--workers" in argv:
        i = argv.index("--workers")
        text = argv[i + 1] if i + 1 < len(argv) else ""
        if not text.isdigit() or not 1 <= int(text) <= 8:
            refuse(f"--workers = {text!r}: must be an integer in [1, 8]")
        workers = int(text)
    check_options(argv, ("--quick", "--workers", "--retry-failed", "--table"))
    mode = "quick" if quick else "full"
    if "--table" in argv:  # the tables again from what is stored, under the last run's wall time
        stored = json.loads((HERE / "results.json").read_text()).get(
            "dem-crawler-quick" if quick else "dem-crawler", {}) if (HERE / "results.json").exists() else {}
        result = report(mode, float(stored.get("wall_s", 0.0)))
    else:
        result = run(quick, workers, "--retry-failed" in argv)
    print(publish(result))


if __name__ == "__main__":
    main(sys.argv[1:])
