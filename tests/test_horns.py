"""Printed horns: every check on every horn of every servo profile, counterbores that sink the
fastener heads flush, STL round trip, mirror images, the coupon and the plate, the servo profiles
against their drawings and the template, a real slicer, bad input, and hardware's layering."""
import ast
import io
import re
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import trimesh
from manifold3d import Manifold

from chelonia.design import CrawlerDesign
from chelonia.errors import DesignError
from chelonia.model.plan import horn_spec_of
from chelonia.fabricate.prints import render_prints
from hardware.horns import (JOINT_HAND, JOINTS, SEGMENTS, HornError, Holes, HornSpec, apothem_shortfall, build_horns,
                            counterbore_depth, coupon_allowances, fastener_holes, horn_solid, min_plate_mm)
from hardware.links import link_pattern
from hardware.printing import BED_MM, ESTIMATE_TOLERANCE, SLICER_ARGS, plate, print_minutes
from hardware.profiles import PROFILES
from hardware.template import SCALE_BAR_MM, servo_template_svg
from tests.conftest import ROOT, require_tool, run_cli

SETTINGS = {"xl320": {"arm.length_mm": "60"}, "ax12a": {"arm.length_mm": "110"},
            "sg90": {"arm.length_mm": "60", "servo.horn_plate_mm": "4.3"}}


def design(profile):
    return CrawlerDesign().with_updates({"servo.profile": profile, **SETTINGS[profile]})


@pytest.fixture(scope="module", params=list(SETTINGS))
def horns(request):
    return request.param, build_horns(horn_spec_of(design(request.param)))


def test_every_check_passes_on_every_horn(horns):
    profile, hs = horns
    assert [p.file for p in hs.parts] == [f"horn-{j}.stl" for j in JOINTS] + ["coupon.stl"]
    for part in hs.parts:
        names = {n for n, ok, _ in part.checks}
        assert {"manifold", "one-body", "genus", "watertight", "volume"} <= names
        if part.joint != "coupon":
            assert {"walls", "apothem"} <= names
        assert all(ok for _, ok, _ in part.checks), (profile, part.file, part.checks)


def test_genus_counts_the_through_holes(horns):
    profile, hs = horns
    s = PROFILES[profile]
    for part in hs.horns:
        assert part.genus == (len(s.horn_holes) or 1) + len(link_pattern(s).rivets)


def test_fastener_heads_sit_flush_in_counterbores(horns):
    """Slice just under the link face: each fastener hole is as wide as its head; slice under the
    counterbore: as wide as the fastener. A head of the stated height then ends at the link face."""
    profile, hs = horns
    spec = horn_spec_of(design(profile))
    t, depth = spec.plate_mm, counterbore_depth(spec)
    assert depth == pytest.approx(spec.servo.horn_head_mm[1])
    head = spec.servo.horn_head_mm[0] + spec.hole_allowance_mm
    for part in hs.horns:
        for x, y, d in fastener_holes(spec):
            assert apothem_shortfall(part.solid, Holes(((x, y, head),)), t - depth / 2.0) <= 1e-6
            assert apothem_shortfall(part.solid, Holes(((x, y, head),)), t - depth - 0.2) > 0.3  # narrower below
            assert apothem_shortfall(part.solid, Holes(((x, y, d),)), t - depth - 0.2) <= 1e-6


def test_stl_reloads_with_the_same_volume(horns):
    _, hs = horns
    for part in hs.parts:
        mesh = trimesh.load(io.BytesIO(part.stl), file_type="stl")
        assert mesh.is_watertight and mesh.volume == pytest.approx(part.volume_mm3, rel=1e-5)
        assert part.stl[80:84] == np.uint32(len(mesh.faces)).tobytes()  # binary STL


def test_left_and_right_horns_are_mirror_images(horns):
    _, hs = horns
    by = {p.joint: trimesh.load(io.BytesIO(p.stl), file_type="stl") for p in hs.parts}
    for j in ("fin", "base"):
        left, right = by[f"{j}_left"], by[f"{j}_right"]
        mirrored = np.round(left.vertices * [1, -1, 1], 4)
        assert {tuple(v) for v in mirrored} == {tuple(v) for v in np.round(right.vertices, 4)}
        assert {tuple(v) for v in np.round(left.vertices, 4)} != {tuple(v) for v in np.round(right.vertices, 4)}


def test_index_pin_stands_where_the_horn_says():
    spec = horn_spec_of(CrawlerDesign())
    hs = build_horns(spec)
    for part in hs.horns:
        mesh = trimesh.load(io.BytesIO(part.stl), file_type="stl")
        top = mesh.vertices[mesh.vertices[:, 2] > spec.plate_mm + 0.5]
        assert np.allclose(top[:, :2].mean(axis=0), part.index_mm, atol=0.05)
        assert part.index_mm == link_pattern(spec.servo).handed(JOINT_HAND[part.joint]).index


def test_apothem_check_catches_a_hole_sized_by_its_corners():
    plate_ = Manifold.cube((20, 20, 3))
    naive = plate_ - Manifold.cylinder(5, 2.0, -1.0, SEGMENTS).translate((10, 10, -1))
    assert apothem_shortfall(naive, Holes(((10.0, 10.0, 4.0),)), 1.5) > 1e-3


def test_coupon_tries_the_design_allowance_and_a_step_either_side(horns):
    profile, hs = horns
    spec = horn_spec_of(design(profile))
    steps = coupon_allowances(spec)
    assert len(steps) == 3 and steps[1] == spec.hole_allowance_mm and steps[0] < steps[1] < steps[2]
    coupon = hs.parts[-1]
    assert coupon.genus == len(steps) + 1
    # a few minutes of printing, under half the four horns' time (it once took longer than all four)
    assert print_minutes(coupon.volume_mm3) < min(15.0, 0.5 * print_minutes(sum(h.volume_mm3 for h in hs.horns)))


# servo profiles, against the manufacturers' drawings -------------------------------------------------
def test_xl320_holes_are_on_the_ollo_grid():
    s = PROFILES["xl320"]
    assert s.mount_holes == ((0.0, -6.0), (0.0, 6.0), (24.0, -6.0), (24.0, 6.0))  # drawing: 0, +-6; 33 - 9
    assert all(v % 6.0 == 0.0 for xy in s.mount_holes + s.horn_holes for v in xy)
    assert s.case_mm[:2] == (36.0, 24.0) and s.case_x_mm == (-9.0, 27.0) and s.output_face_mm == 27.0
    assert s.horn_diameter_mm == 17.8 and sorted(np.hypot(*np.array(s.horn_holes).T)) == [6.0] * 4


def test_ax12a_and_sg90_follow_their_drawings():
    ax = PROFILES["ax12a"]
    assert {abs(y) for _, y in ax.mount_holes} == {13.5} and {x for x, _ in ax.mount_holes} == {6.5, 30.5}
    assert ax.case_x_mm == (-11.5, 38.5) and ax.output_face_mm == 40.0 and ax.horn_diameter_mm == 22.0
    sg = PROFILES["sg90"]
    (x0, _), (x1, _) = sg.mount_holes
    assert x1 - x0 == pytest.approx(27.5) and sg.case_x_mm[1] - sg.case_x_mm[0] == pytest.approx(22.2)
    assert (x0 + x1) / 2 == pytest.approx(sum(sg.case_x_mm) / 2)  # tabs symmetric about the case


@pytest.mark.parametrize("name", list(PROFILES))
def test_template_is_true_scale_with_the_holes_where_the_laminate_has_them(name):
    s = PROFILES[name]
    root = ET.fromstring(servo_template_svg(s))
    w_mm, h_mm = (float(root.get(k).removesuffix("mm")) for k in ("width", "height"))
    assert root.get("viewBox").split()[2:] == [f"{w_mm:.3f}", f"{h_mm:.3f}"]  # one user unit is one mm
    ns = "{http://www.w3.org/2000/svg}"
    paths = [p.get("d") for p in root.iter(f"{ns}path")]
    assert any(f"h{SCALE_BAR_MM:g}" in d for d in paths)
    circles = [(float(c.get("cx")), float(c.get("cy")), 2 * float(c.get("r"))) for c in root.iter(f"{ns}circle")]
    holes = [c for c in circles if abs(c[2] - s.mount_hole_mm) < 1e-3]
    assert len(holes) >= len(s.mount_holes)
    xs, ys = np.array([c[0] for c in holes[:len(s.mount_holes)]]), np.array([c[1] for c in holes[:len(s.mount_holes)]])
    px, py = np.array(s.mount_holes).T
    assert np.allclose(np.sort(xs - xs.min()), np.sort(px - px.min()), atol=1e-3)
    assert np.allclose(np.sort(ys - ys.min()), np.sort(py - py.min()), atol=1e-3)


# printing ---------------------------------------------------------------------------------------------
def test_plate_lays_four_horns_on_the_bed():
    prints = render_prints(CrawlerDesign())
    mesh = trimesh.load(io.BytesIO(prints.plate_stl), file_type="stl")
    lo, hi = mesh.bounds
    assert lo[2] == pytest.approx(0.0) and lo[0] >= 0 and lo[1] >= 0 and hi[0] <= BED_MM[0] and hi[1] <= BED_MM[1]
    assert len(mesh.split()) == 4 and mesh.volume == pytest.approx(sum(h.volume_mm3 for h in prints.horns.horns))
    with pytest.raises(ValueError, match="print bed 60 x 60"):
        plate([mesh.copy() for _ in range(2)], (60.0, 60.0))


def _slicer_minutes(slicer: str, stl: Path) -> float:
    gcode = stl.with_suffix(".gcode")
    proc = subprocess.run([slicer, "--export-gcode", *SLICER_ARGS, "--output", str(gcode), str(stl)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    text = gcode.read_text()
    m = re.search(r"estimated printing time \(normal mode\) = (?:(\d+)h )?(?:(\d+)m )?(\d+)s", text)
    assert m and text.count("\nG1 ") > 100
    h, mi, s = (int(g) if g else 0 for g in m.groups())
    return h * 60 + mi + s / 60


def test_prusa_slicer_agrees_with_the_stated_estimate(tmp_path, default_files):
    """At the settings BUILD.md states, PrusaSlicer's own estimate of the plate and the coupon is
    within ESTIMATE_TOLERANCE of ours."""
    slicer = require_tool("prusa-slicer")
    files, _ = default_files
    for name in ("horns/plate.stl", "horns/coupon.stl"):
        stl = tmp_path / name.split("/")[1]
        stl.write_bytes(files[name])
        ours = print_minutes(trimesh.load(stl).volume)
        theirs = _slicer_minutes(slicer, stl)
        assert abs(ours / theirs - 1.0) <= ESTIMATE_TOLERANCE, (name, ours, theirs)
    assert "0.2 mm layers and 100 % rectilinear infill" in files["BUILD.md"].decode()


# bad input and layering -------------------------------------------------------------------------------
@pytest.mark.parametrize("sets,needle", [
    ({"servo.profile": "futaba"}, "servo.profile"),
    ({"servo.print_clearance_mm": "0.9"}, "servo.print_clearance_mm"),
    ({"stack.rigid_mm": "2.5", "hinge.width_mm": "3"}, "rivets"),
])
def test_bad_horn_input_is_refused(sets, needle):
    with pytest.raises(DesignError, match=needle):
        CrawlerDesign().with_updates(sets)


def test_a_flange_too_thin_for_its_counterbores_is_refused():
    s = PROFILES["sg90"]
    with pytest.raises(HornError, match=r"horn_plate_mm = 3: must be >= 4.30 mm for the sg90"):
        horn_solid(HornSpec(s, 3.0, 0.2, 0.35, 2.15), "left")
    assert min_plate_mm(PROFILES["xl320"]) <= 3.0  # the default flange takes the XL-320's rivet heads
    with pytest.raises(DesignError, match=r"^servo\.horn_plate_mm = 3: must be >= 4\.30"):
        render_prints(CrawlerDesign().with_updates({"servo.profile": "sg90"}))


def test_bad_horn_input_on_the_cli_exits_2(home):
    out = run_cli("design", "new", "--set", "servo.print_clearance_mm=0.01", home=home)
    assert out.returncode == 2 and out.stderr.startswith("error: servo.print_clearance_mm = 0.01")
    out = run_cli("design", "new", "--set", "servo.profile=sg90", home=home)
    assert out.returncode == 2 and out.stderr.startswith("error: servo.horn_plate_mm = 3: must be >= 4.30")
    assert "Traceback" not in out.stderr and not any((home / "designs").glob("*/design.json"))


def test_hardware_imports_nothing_of_the_application():
    for path in (ROOT / "hardware").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            assert not any(n.split(".")[0] == "chelonia" for n in names), path.name
