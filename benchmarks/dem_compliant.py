"""Experiment 4 of the DEM reference: the default design's fin as a compliant laminate, in the DEM
(learning.dem.compliant: the staggered coupling with the simulator's fin model) and in the simulator's
RFT (learning.sim.prescribed: its own balance along the prescribed stroke), each beside the rigid fin
along the same stroke. benchmarks/dem.py runs it; docs/simulator-validity.md discusses it."""
from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass

import numpy as np
from shapely.affinity import scale as scaled

from chelonia.design import CrawlerDesign
from chelonia.model.morphology import morphology_of
from learning.dem.compliant import CompliantStroke, Coupling, FinBending, compliant_stroke
from learning.dem.simulation import drive
from learning.dem.strokes import Limb, StrokeSpec, joint_angles, place_stroke
from learning.sim.crawler import Crawler, SimConfig
from benchmarks.common import table
from learning.sim.fin import FinModel, Layer, bending_stiffness
from learning.sim.media import medium
from learning.sim.prescribed import prescribed_stroke

MM = 1e-3
CM = 100.0
# the stack as built, and the thinnest poster-board the design allows (StackSpec.rigid_mm >= 0.3 mm):
# D ~ t^3, 24x softer; the softest stack the design can be built with from its own materials
STACKS = {"as built": {}, "board 0.3 mm": {"stack.rigid_mm": 0.3}}
LOADS_PER_WINDOW = 10  # triangle loads read per force window
# a stretch's fixed point: the tip it ran with and the one its load gives agree within 10 % or 2 % of a
# grain diameter (about the contact overlap, 1.4 % of a diameter at 2.5 cm: less moves no contact's load)
COUPLING_FLOOR = 0.02
COUPLING_RELATIVE = 0.1


@dataclass(frozen=True)
class CompliantConfig:
    media: dict  # medium -> DEM grain diameter (mm) of its stroke bed
    stroke: StrokeSpec
    stretch_dt: float = 0.1  # s per stretch: 1 cm of the fastest fin point's travel at 10 cm/s
    iterations: int = 3  # at most, per stretch


def _note(text: str) -> None:
    print(f"dem: {text}", file=sys.stderr, flush=True)


def _impulses(windows: np.ndarray, force: np.ndarray, fins: float) -> tuple[float, float]:
    """(forward, lift) impulse (N s) of `fins` fins with the force (K, 3) on one over windows (K, 2)."""
    dt = windows[:, 1] - windows[:, 0]
    return float(fins * force[:, 0] @ dt), float(fins * force[:, 2] @ dt)


def _rel(a: float, b: float) -> float:
    return (a - b) / b if b else float("nan")


def experiment(ws, cfg: CompliantConfig, bed_of, single: dict) -> dict:
    """Tables and traces of experiment 4. bed_of(medium, diameter_mm) gives the medium's stroke bed;
    single: medium -> (impulse, lift) of the same rigid stroke in one drive where experiment 2 ran it."""
    design = CrawlerDesign()
    m0 = morphology_of(design)
    limb = Limb.of(m0)
    outline = scaled(design.fin_outline().polygon, MM, MM, origin=(0, 0))
    spec = cfg.stroke
    layers = {label: morphology_of(design.with_updates(u)).fin_layers for label, u in STACKS.items()}
    bending_rows, impulse_rows, scatter_rows, traces = [], [], [], {}
    for name, diameter in cfg.media.items():
        bed = bed_of(name, diameter)
        placed = place_stroke(limb, outline, spec, bed.state.surface, 0.6 * diameter * MM)
        sim_medium = medium(name, moisture_pct=0.0, heterogeneity=False, memory=False)  # the DEM's dry, even bed
        coupling = Coupling(COUPLING_FLOOR * diameter / 10.0, COUPLING_RELATIVE, cfg.iterations)

        def dem(model: FinModel, label: str) -> CompliantStroke:
            _note(f"compliant fin, {name}, {label}")
            return compliant_stroke(ws, bed, FinBending(model, placed.sheet), placed.pose, placed.path, spec.sample_dt,
                                    cfg.stretch_dt, spec.sample_dt / LOADS_PER_WINDOW, coupling,
                                    name=f"compliant-{name}-{label.split()[0]}")

        rigid = dem(Crawler(m0, sim_medium, SimConfig(servo=False, compliance=False)).fin, "rigid")
        if name not in single:
            _note(f"compliant fin, {name}, rigid in one drive")
            one = drive(ws, bed, placed.mesh, placed.path, spec.sample_dt, name=f"compliant-{name}-one")
            single = {**single, name: _impulses(one.windows, one.forces, 2)}
        # the simulator along the same joint path (as played), body held at the stroke's height
        played = rigid.path
        edges = np.append(np.arange(0.0, played.duration, spec.sample_dt), played.duration)
        qa = joint_angles(placed.stroke, played, edges)
        q = np.column_stack([qa[:, 0], qa[:, 0], qa[:, 1], qa[:, 1]])
        rft_windows = np.column_stack([edges[:-1], edges[1:]])

        def rft(m, compliance: bool):
            return prescribed_stroke(Crawler(m, sim_medium, SimConfig(servo=False, compliance=compliance)), q,
                                     np.diff(edges), -CM * placed.stroke.surface)

        rft_rigid = rft(m0, False)
        dem_rigid_i, rft_rigid_i = _impulses(rigid.windows, rigid.forces, 2), _impulses(rft_windows, rft_rigid.force, 1)
        one_i = single[name]
        scatter_rows.append({"medium": name, "impulse, one drive N s": one_i[0], "impulse, stretched N s": dem_rigid_i[0],
                             "relative": _rel(dem_rigid_i[0], one_i[0]), "lift, one drive N s": one_i[1],
                             "lift, stretched N s": dem_rigid_i[1], "lift relative": _rel(dem_rigid_i[1], one_i[1])})
        traces[name] = {"rigid": _lists({"t": rigid.windows.mean(axis=1), "thrust": 2 * rigid.forces[:, 0]}),
                        "rft rigid": _lists({"t": rft_windows.mean(axis=1), "thrust": rft_rigid.force[:, 0]})}
        for label in STACKS:
            m = dataclasses.replace(m0, fin_layers=layers[label])
            crawler = Crawler(m, sim_medium, SimConfig(servo=False))
            bent = dem(crawler.fin, label)  # the simulator's own fin model: its D, modes and clamp line
            bent_rft = rft(m, True)
            dem_i, rft_i = _impulses(bent.windows, bent.forces, 2), _impulses(rft_windows, bent_rft.force, 1)
            tip_dem, tip_rft = _peak(bent.tip) * 10.0, _peak(bent_rft.tip[:, 0]) * 10.0
            last = [abs(s.tips[-1][1] - s.tips[-1][0]) * 10.0 for s in bent.stretches]
            bending_rows.append({
                "medium": name, "stack": label, "D N mm": bending_stiffness(tuple(Layer(*l) for l in m.fin_layers)),
                "K N/cm": float(crawler.fin.K[0, 0]), "tip RFT mm": tip_rft, "tip DEM mm": tip_dem,
                "DEM / RFT": tip_dem / tip_rft if tip_rft else None, "tip DEM / depth": abs(tip_dem) / (1000 * spec.depth),
                "tip DEM / grain": abs(tip_dem) / diameter, "stretches": len(bent.stretches),
                "runs": sum(len(s.tips) for s in bent.stretches),
                "unconverged": sum(not s.converged for s in bent.stretches), "last change max mm": max(last),
                "last change median mm": float(np.median(last)), "wall_s": bent.seconds})
            impulse_rows.append({
                "medium": name, "stack": label, "impulse DEM rigid": dem_rigid_i[0], "impulse DEM compliant": dem_i[0],
                "DEM rel": _rel(dem_i[0], dem_rigid_i[0]), "impulse RFT rigid": rft_rigid_i[0],
                "impulse RFT compliant": rft_i[0], "RFT rel": _rel(rft_i[0], rft_rigid_i[0]),
                "lift DEM rigid": dem_rigid_i[1], "lift DEM compliant": dem_i[1], "DEM lift rel": _rel(dem_i[1], dem_rigid_i[1]),
                "lift RFT rigid": rft_rigid_i[1], "lift RFT compliant": rft_i[1], "RFT lift rel": _rel(rft_i[1], rft_rigid_i[1])})
            traces[name][label] = _lists({"t": bent.windows.mean(axis=1), "thrust": 2 * bent.forces[:, 0], "tip": 10 * bent.tip,
                                   "rft t": rft_windows.mean(axis=1), "rft thrust": bent_rft.force[:, 0],
                                   "rft tip": 10 * bent_rft.tip[:, 0],
                                   "stretch t": [0.5 * (s.t0 + s.t1) for s in bent.stretches],
                                   "changes": [[10 * abs(b - a) for a, b in s.tips] for s in bent.stretches],
                                   "tolerance": [10 * max(coupling.floor_cm, coupling.relative * abs(s.tips[-1][1]))
                                                 for s in bent.stretches]})
    return {"bending": bending_rows, "impulses": impulse_rows, "scatter": scatter_rows, "traces": traces,
            "config": {"media": cfg.media, "stretch_s": cfg.stretch_dt, "iterations": cfg.iterations,
                       "floor_grains": COUPLING_FLOOR, "relative": COUPLING_RELATIVE, "stacks": STACKS}}


def _lists(d: dict) -> dict:
    return {k: np.asarray(v).tolist() if isinstance(v, np.ndarray) else v for k, v in d.items()}


def _peak(tip: np.ndarray) -> float:
    """The signed value of the largest deflection."""
    tip = np.asarray(tip, dtype=float)
    return float(tip[np.argmax(np.abs(tip))]) if len(tip) else 0.0


def figure(result: dict, plt):
    """Per medium: the tip deflection, the thrust of both fins, and the coupling's changes per iteration."""
    media = list(result["traces"])
    fig, axes = plt.subplots(len(media), 3, figsize=(15, 3.4 * len(media)), squeeze=False)
    for i, name in enumerate(media):
        tr = result["traces"][name]
        tip_ax, thrust_ax, conv_ax = axes[i]
        thrust_ax.plot(tr["rigid"]["t"], tr["rigid"]["thrust"], color="C0", label="DEM rigid")
        thrust_ax.plot(tr["rft rigid"]["t"], tr["rft rigid"]["thrust"], color="C1", label="RFT rigid")
        for k, label in enumerate(STACKS):
            s = tr[label]
            ls = "-" if k else ":"
            tip_ax.step(s["t"], s["tip"], where="mid", color="C0", ls=ls, label=f"DEM, {label}")
            tip_ax.plot(s["rft t"], s["rft tip"], color="C1", ls=ls, label=f"RFT, {label}")
            if k:
                thrust_ax.plot(s["t"], s["thrust"], color="C2", label=f"DEM, {label}")
                thrust_ax.plot(s["rft t"], s["rft thrust"], color="C3", label=f"RFT, {label}")
                for it in range(max(len(c) for c in s["changes"])):
                    pts = [(t, max(c[it], 1e-4)) for t, c in zip(s["stretch t"], s["changes"]) if len(c) > it]
                    conv_ax.semilogy(*zip(*pts), "o", ms=4, label=f"iteration {it + 1}")
                conv_ax.semilogy(s["stretch t"], s["tolerance"], "k--", lw=1, label="tolerance")
        tip_ax.set_title(f"{name}: tip deflection along the normal (mm)")
        thrust_ax.set_title(f"{name}: thrust of two fins (N)")
        conv_ax.set_title(f"{name}, {list(STACKS)[-1]}: |tip out - tip in| (mm)")
        for ax in axes[i]:
            ax.set_xlabel("t (s)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6)
    return fig


def markdown(result: dict, sensitivity: dict | None) -> str:
    c = result["config"]
    pours = (f"; between two pours of the plate bed (poppy, experiment 1) alpha_z differs by "
             f"{sensitivity['replicate']:.3f}" if sensitivity else "")
    return "".join([
        "4. A compliant fin: the default design's fin, the stroke of 2, as the simulator's laminate plate clamped "
        "along its mount (learning.sim.fin: D of the stack, its Ritz modes, K), stack as built and with the "
        "thinnest board the design allows, beside the rigid fin. DEM: staggered coupling (learning.dem.compliant), "
        f"stretches of {c['stretch_s']:g} s, each iterated to a fixed point (|tip out - tip in| <= max("
        f"{c['floor_grains']:g} grain, {c['relative']:g} |tip|), at most {c['iterations']} runs). RFT: the "
        "simulator's balance along the same joint path, body held (learning.sim.prescribed). Tip: the largest "
        "deflection along the fin's normal (negative: forward, with the load), mm.\n", table(result["bending"]),
        "\nImpulse and lift impulse (two fins, N s), compliant vs rigid in each model:\n", table(result["impulses"]),
        "\nThe DEM's own scatter: the rigid fin in one drive vs in the coupling's stretches (a new mesh per stretch "
        f"starts its contacts afresh){pours}:\n", table(result["scatter"])])
