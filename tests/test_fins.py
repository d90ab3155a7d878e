"""The fin library, the smooth family, traced outlines and fin sheets."""
import json

import numpy as np
import pytest
from shapely.geometry import Point

from chelonia.model.body import fin_mount_plate, sheet_rules
from chelonia.design import CrawlerDesign
from fins import family, mount
from fins.library import LIBRARY, SPECIES, family_fin, library_fin
from fins.outline import validate_outline
from fins.sheet import fin_sheet
from laminate.export import render_sheet
from tests.conftest import run_cli

D = CrawlerDesign()


def sheet_ok(outline):
    r = render_sheet(fin_sheet(outline, D.stack_model(), sheet_rules(D), "T"), 0.1, 1.5, (600, 400), "t", write=False)
    return [c.message("fins") for c in r.failures()]


@pytest.mark.parametrize("name", LIBRARY)
def test_library_fins_are_valid_fit_the_mount_and_pass_the_sheet_checks(name):
    fin = library_fin(name, D.fin_span_mm)
    assert validate_outline(fin.polygon) is None
    assert fin.polygon.exterior.is_ccw
    assert fin.span_mm == pytest.approx(D.fin_span_mm, abs=1e-6)
    assert fin.points[:, 0].min() == pytest.approx(mount.ROOT_X_MM)
    for x, y in mount.RIVETS:
        assert fin.polygon.contains(Point(x, y).buffer(mount.RIVET_HOLE_MM / 2 + 2.0))
    assert not sheet_ok(fin)


def test_random_family_members_are_valid_and_pass_the_sheet_checks():
    rng = np.random.default_rng(2026)
    spans = rng.uniform(40.0, 150.0, 200)
    for span in spans:
        params = family.random_params(rng)
        fin = family_fin(params, float(span))
        assert validate_outline(fin.polygon) is None, params
        assert fin.span_mm == pytest.approx(span, abs=1e-6)
        assert not sheet_ok(fin), params


def test_the_family_contains_the_rectangle_and_the_ellipse_exactly():
    from fins.library import ELLIPSE, RECTANGLE

    rect = family_fin(RECTANGLE, 65.0)
    assert rect.area_mm2 == pytest.approx(65.0 * 26.0)
    _, chords = rect.chord_distribution(16)
    assert np.allclose(chords, 26.0)
    from shapely import affinity

    ell = family.family_polygon(ELLIPSE, 65.0, n=400)
    exact = affinity.scale(Point(0, 0).buffer(1.0, quad_segs=256), 32.5, 16.25)
    exact = affinity.translate(exact, mount.ROOT_X_MM + 32.5, 0.0).union(mount.mount_pad())
    assert ell.symmetric_difference(exact).area < 1e-3 * exact.area


def test_species_outlines_keep_their_irregularities():
    for name, claws in (("caretta", 2), ("natator", 1)):
        sp = SPECIES[name]
        fin = library_fin(name, 65.0)
        hull = fin.polygon.convex_hull
        assert len(sp.claws) == claws
        concave = hull.difference(fin.polygon)
        # every scallop notch and every claw leaves a dent in the convex hull
        assert len(concave.geoms) >= sp.scales - 1 + claws
        assert fin.polygon.area != pytest.approx(family_fin(sp.base, 65.0).area_mm2, rel=1e-3)


def test_fin_numbers_for_the_simulator():
    fin = library_fin("rectangle", 65.0)
    assert fin.centroid_mm == pytest.approx((mount.ROOT_X_MM + 32.5, 0.0))
    assert fin.aspect_ratio == pytest.approx(65.0**2 / (65.0 * 26.0))
    assert set(fin.summary()) == {"area_mm2", "span_mm", "chord_mm", "aspect_ratio", "centroid_x_mm"}


def test_fins_scale_with_the_body_width():
    a = CrawlerDesign().fin_outline()
    b = CrawlerDesign().with_updates({"body.width_mm": "160"}).fin_outline()
    assert b.span_mm / a.span_mm == pytest.approx(160 / 130)


def test_fin_rivets_match_the_fin_mount_plate_exactly():
    plate = fin_mount_plate(D, "left")
    plate_holes = {(round(c.x, 6), round(c.y, 6), c.d) for c in plate.circles}
    sheet = fin_sheet(D.fin_outline(), D.stack_model(), sheet_rules(D), "A")
    raw = fin_sheet(D.fin_outline(), D.stack_model(), sheet_rules(D), "A").parts[0]
    from fins.sheet import rivet_holes

    fin_holes = {(round(c.x, 6), round(c.y, 6), c.d) for c in rivet_holes()}
    assert fin_holes <= plate_holes
    assert sheet.parts[1].circles and raw.circles


def test_traced_fin_is_stored_in_the_spec_and_reproduces_the_geometry(tmp_path):
    fin = library_fin("natator", 60.0)
    path = tmp_path / "t.csv"
    path.write_text("\n".join(f"{x},{y}" for x, y in fin.points))
    d = CrawlerDesign().with_fin(path, root=(mount.ROOT_X_MM, 0.0))
    again = CrawlerDesign.from_json(json.loads(json.dumps(d.to_json())))
    assert again.tag == d.tag
    assert again.fin_outline().polygon.symmetric_difference(fin.polygon).area < 0.005 * fin.area_mm2


# fin sheets --------------------------------------------------------------------------------------------
def test_fin_only_change_keeps_body_files_byte_identical(home):
    a = json.loads(run_cli("design", "new", "--json", home=home, check=True).stdout)
    b = json.loads(run_cli("design", "new", "--json", "--fin", "rectangle", "--parent", a["tag"], home=home,
                           check=True).stdout)
    assert a["tag"] != b["tag"] and b["body_unchanged_from"] == a["tag"]
    da, db = home / "designs" / a["tag"], home / "designs" / b["tag"]
    for f in sorted((da / "body").iterdir()):
        assert f.read_bytes() == (db / "body" / f.name).read_bytes(), f.name
    assert (da / "fins" / "pass1-L1-posterboard.dxf").read_bytes() != (db / "fins" / "pass1-L1-posterboard.dxf").read_bytes()
    assert "Only the fin sheet needs cutting" in (db / "BUILD.md").read_text()
    assert "Only the fin sheet" not in (da / "BUILD.md").read_text()


def test_fin_sheet_files_and_outline(default_files):
    files, summary = default_files
    for i, m in enumerate(["posterboard", "adhesive", "polyester", "adhesive", "posterboard"], start=1):
        assert f"fins/pass1-L{i}-{m}.dxf" in files
    assert all(c["ok"] for c in summary["checks"]["fins"])
    import io

    from ezdxf import recover

    doc, auditor = recover.read(io.BytesIO(files["fins/outline.dxf"]))
    assert not auditor.has_errors
    assert len(doc.modelspace().query("LWPOLYLINE")) == 2 and len(doc.modelspace().query("CIRCLE")) == 4
    assert {e.dxf.layer for e in doc.modelspace()} == {"CUT"}


def test_cli_fin_list(home):
    rows = json.loads(run_cli("fin", "list", "--json", home=home, check=True).stdout)
    assert [r["letter"] for r in rows] == ["A", "B", "C", "D"]
    for r in rows:
        assert r["span_mm"] == pytest.approx(65.0) and r["area_mm2"] > 1000 and r["aspect_ratio"] > 1
