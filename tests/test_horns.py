"""Printed horns: every check on every horn of every servo profile, STL round trip, mirror images,
a real slicer, and bad input."""
import io
import re
import subprocess

import numpy as np
import pytest
import trimesh
from manifold3d import Manifold

from chelonia.design import CrawlerDesign
from chelonia.errors import DesignError
from hardware.horns import (JOINTS, SEGMENTS, Holes, apothem_shortfall, build_horns, horn_spec_of, print_minutes,
                            render_horns)
from hardware.links import link_pattern
from tests.conftest import require_tool, run_cli

PROFILES = {"xl320": 60, "ax12a": 110, "sg90": 60}


def design(profile):
    return CrawlerDesign().with_updates({"servo.profile": profile, "arm.length_mm": str(PROFILES[profile])})


@pytest.fixture(scope="module", params=list(PROFILES))
def horns(request):
    return request.param, render_horns(design(request.param))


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
    s = design(profile)
    servo_holes = len(horn_spec_of(s).servo.horn_holes) or 1  # splined: one screw hole
    for part in hs.parts[:4]:
        assert part.genus == servo_holes + len(link_pattern(horn_spec_of(s).servo).rivets)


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


def test_index_pin_sits_where_the_link_has_its_index_hole():
    d = CrawlerDesign()
    spec = horn_spec_of(d)
    hs = build_horns(spec)
    mesh = trimesh.load(io.BytesIO(hs.parts[0].stl), file_type="stl")  # fin_left
    top = mesh.vertices[mesh.vertices[:, 2] > spec.plate_mm + 0.5]
    ix, iy = link_pattern(spec.servo).index
    assert np.allclose(top[:, :2].mean(axis=0), (ix, iy), atol=0.05)


def test_apothem_check_catches_a_hole_sized_by_its_corners():
    plate = Manifold.cube((20, 20, 3))
    naive = plate - Manifold.cylinder(5, 2.0, -1.0, SEGMENTS).translate((10, 10, -1))
    assert apothem_shortfall(naive, Holes(((10.0, 10.0, 4.0),)), 1.5) > 1e-3


def test_print_estimate_grows_with_volume():
    assert print_minutes(2000, 4.0) > print_minutes(1000, 4.0) > print_minutes(1000, 2.0) > 0


@pytest.mark.parametrize("sets,needle", [
    ({"servo.profile": "futaba"}, "servo.profile"),
    ({"servo.print_clearance_mm": "0.9"}, "servo.print_clearance_mm"),
    ({"stack.rigid_mm": "2.5", "hinge.width_mm": "3"}, "rivets"),
])
def test_bad_horn_input_is_refused(sets, needle):
    with pytest.raises(DesignError, match=needle):
        CrawlerDesign().with_updates(sets)


def test_bad_horn_input_on_the_cli_exits_2(home):
    out = run_cli("design", "new", "--set", "servo.print_clearance_mm=0.01", home=home)
    assert out.returncode == 2 and out.stderr.startswith("error: servo.print_clearance_mm = 0.01")


def test_prusa_slicer_slices_all_five_files(tmp_path, default_files):
    slicer = require_tool("prusa-slicer")
    files, _ = default_files
    for name in [f"horns/horn-{j}.stl" for j in JOINTS] + ["horns/coupon.stl"]:
        stl = tmp_path / name.split("/")[1]
        stl.write_bytes(files[name])
        gcode = stl.with_suffix(".gcode")
        proc = subprocess.run([slicer, "--export-gcode", "--output", str(gcode), str(stl)], capture_output=True,
                              text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr[-2000:]
        text = gcode.read_text()
        assert re.search(r"estimated printing time \(normal mode\) = ", text), name
        assert text.count("\nG1 ") > 100
