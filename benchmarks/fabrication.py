"""Fabrication: time to render the default design's body (all files) and fins, to run the checks,
to build the four horns and the coupon, the fold model and its picture; the body + fins + horns +
fold model sum against its 1.5 s goal; our print-time estimate beside PrusaSlicer's at the stated
settings."""
from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.common import best_cpu_of, best_of, save, table


def run(quick: bool = False) -> dict:
    from chelonia.model.body import body_sheet, sheet_rules
    from chelonia.design import CrawlerDesign
    from chelonia.fabricate.render import _render_sheets
    from fins.sheet import fin_sheet
    from chelonia.fabricate.fold_model import fold_model
    from chelonia.fabricate.fold_picture import fold_png
    from chelonia.model.morphology import morphology_of
    from chelonia.model.plan import horn_spec_of
    from hardware.horns import build_horns, mesh_of, stl_bytes
    from hardware.printing import SETTINGS_TEXT, SLICER_ARGS, plate, print_minutes
    from laminate.export import render_sheet

    d = CrawlerDesign()
    bed = (d.cut.bed_width_mm, d.cut.bed_height_mm)
    reps = 2 if quick else 5
    render_body = best_of(lambda: render_sheet(body_sheet(d), d.cut.kerf_mm, d.hinge.min_ligament_mm, bed, "b"), reps)
    geometry_body = best_of(lambda: render_sheet(body_sheet(d), d.cut.kerf_mm, d.hinge.min_ligament_mm, bed, "b",
                                                 write=False), reps)
    sheet = body_sheet(d)
    r = render_sheet(sheet, d.cut.kerf_mm, d.hinge.min_ligament_mm, bed, "b", write=False)
    from laminate.checks import run_checks
    from laminate.passes import plan_passes

    passes = plan_passes(sheet, d.cut.kerf_mm)
    checks = best_of(lambda: run_checks(passes, r.paths, d.hinge.min_ligament_mm, bed), reps)
    fins = best_of(lambda: render_sheet(fin_sheet(d.fin_outline(), d.stack_model(), sheet_rules(d), "A"),
                                        d.cut.kerf_mm, d.hinge.min_ligament_mm, bed, "f"), reps)
    spec = horn_spec_of(d)
    horns = best_of(lambda: build_horns(spec), reps)
    both = best_of(lambda: _render_sheets(d), reps)
    hs = build_horns(spec)
    frame = np.asarray(morphology_of(d).fin_frame, dtype=float).T
    fold = best_of(lambda: fold_model(d, hs, frame), reps)
    model = fold_model(d, hs, frame)
    picture = best_of(lambda: fold_png(model, "bench"), reps)
    total = both + horns + fold
    cpu = best_cpu_of(lambda: (_render_sheets(d), build_horns(spec), fold_model(d, hs, frame)), reps)
    rows = [
        {"what": "body + fin sheets: geometry, DXF, SVG, pin plates, checks", "seconds": both, "goal": ""},
        {"what": "body sheet: geometry, 6 DXF + SVG + pin plate, checks", "seconds": render_body, "goal": "< 1 s"},
        {"what": "body sheet without writing files", "seconds": geometry_body, "goal": ""},
        {"what": "body checks alone", "seconds": checks, "goal": ""},
        {"what": "fin sheet: 6 DXF + SVG, checks", "seconds": fins, "goal": ""},
        {"what": "4 horns + coupon (manifold3d, checks, STL)", "seconds": horns, "goal": ""},
        {"what": "fold model (folded laminate, servos, horns; 16 solids)", "seconds": fold, "goal": ""},
        {"what": "body + fins (as rendered) + horns + fold model", "seconds": total, "goal": "< 1.5 s"},
        {"what": "the same, process CPU time (a quiet machine's wall time, near enough)", "seconds": cpu,
         "goal": "< 1.5 s"},
        {"what": "fold picture (matplotlib, Agg)", "seconds": picture, "goal": ""},
    ]
    slicer_rows = []
    slicer = shutil.which("prusa-slicer")
    if slicer:
        plated = plate([mesh_of(h.solid) for h in hs.horns])
        with tempfile.TemporaryDirectory() as tmp:
            named = [(p.file, p.stl, p.volume_mm3) for p in hs.parts[:1] + hs.parts[-1:]]
            named.append(("plate.stl", stl_bytes(plated), float(plated.volume)))
            for file, data, volume in named:
                stl = Path(tmp) / file
                stl.write_bytes(data)
                gcode = stl.with_suffix(".gcode")
                subprocess.run([slicer, "--export-gcode", *SLICER_ARGS, "--output", str(gcode), str(stl)],
                               capture_output=True, check=True, timeout=300)
                m = re.search(r"estimated printing time \(normal mode\) = (?:(\d+)h )?(?:(\d+)m )?(\d+)s",
                              gcode.read_text())
                h, mi, s = (int(g) if g else 0 for g in m.groups())
                theirs = h * 60 + mi + s / 60
                ours = print_minutes(volume)
                slicer_rows.append({"part": file, "ours_min": ours, "prusa_slicer_min": theirs,
                                    "ratio_ours_to_slicer": ours / theirs})
    md = "### Fabrication\n\n" + table(rows) + "\n"
    md += f"Body render / 1 s goal: {render_body:.2f}; file writing is {1 - geometry_body / render_body:.0%} of it.\n\n"
    if slicer_rows:
        md += f"Print-time estimate beside PrusaSlicer's, both at {SETTINGS_TEXT}:\n\n" + table(slicer_rows) + "\n"
    data = {"rows": rows, "slicer": slicer_rows}
    save("fabrication", data)
    return {"markdown": md, **data}


if __name__ == "__main__":
    print(run()["markdown"])
