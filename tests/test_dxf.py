"""The cut files are real DXF: ezdxf audits them clean, GDAL reads them, kerf is applied."""
import io
import subprocess

import pytest
from ezdxf import recover

from tests.conftest import require_tool
from laminate.dxf import LAYER_COLOURS

BODY = [f"body/pass1-L{i}-{m}.dxf" for i, m in enumerate(
    ["posterboard", "adhesive", "polyester", "adhesive", "posterboard"], start=1)] + ["body/pass2-release.dxf"]


def load(data: bytes):
    doc, auditor = recover.read(io.BytesIO(data))
    return doc, auditor


@pytest.mark.parametrize("name", BODY)
def test_body_files_audit_clean_and_follow_the_conventions(default_files, name):
    files, _ = default_files
    doc, auditor = load(files[name])
    assert not auditor.has_errors and not auditor.has_fixes, auditor.errors
    assert doc.dxfversion == "AC1024"  # R2010
    assert doc.header["$INSUNITS"] == 4
    for layer, colour in LAYER_COLOURS.items():
        assert doc.layers.get(layer).color == colour
    kinds = {e.dxftype() for e in doc.modelspace()}
    assert kinds <= {"LWPOLYLINE", "CIRCLE"}  # labels are strokes: laser programs drop TEXT
    for e in doc.modelspace().query("LWPOLYLINE[layer!='ETCH']"):
        assert e.closed and len(e) >= 3
    jig = sorted((round(c.dxf.center.x, 4), round(c.dxf.center.y, 4)) for c in doc.modelspace().query("CIRCLE[layer=='JIG']"))
    assert len(jig) == 5
    if "release" in name:
        assert len(doc.modelspace().query("LWPOLYLINE[layer=='RELEASE']")) == 5  # body, 2 arms, 2 plates
    else:
        assert len(doc.modelspace().query("CIRCLE[layer=='CUT']")) >= 30  # rivet and servo holes stay circles


def test_kerf_shrinks_holes_and_grows_the_release(default_design):
    from chelonia.fabricate.render import render_files

    files0, _ = render_files(default_design.with_updates({"cut.kerf_mm": "0"}))
    files1, _ = render_files(default_design.with_updates({"cut.kerf_mm": "0.2"}))

    def circles(data, layer):
        doc, _ = load(data)
        return sorted(c.dxf.radius for c in doc.modelspace().query(f"CIRCLE[layer=='{layer}']"))

    def release_extent(data):
        doc, _ = load(data)
        xs = [p[0] for e in doc.modelspace().query("LWPOLYLINE[layer=='RELEASE']") for p in e.get_points("xy")]
        return max(xs) - min(xs)

    r0, r1 = circles(files0[BODY[0]], "CUT"), circles(files1[BODY[0]], "CUT")
    assert [a - b for a, b in zip(r0, r1)] == pytest.approx([0.1] * len(r0))
    assert release_extent(files1[BODY[-1]]) - release_extent(files0[BODY[-1]]) == pytest.approx(0.2, abs=1e-3)


def test_gdal_reads_every_body_file_with_the_expected_layers(default_files, tmp_path):
    ogrinfo = require_tool("ogrinfo")
    files, _ = default_files
    for name in BODY:
        path = tmp_path / name.replace("/", "_")
        path.write_bytes(files[name])
        out = subprocess.run([ogrinfo, "-ro", "-al", "-q", str(path)], capture_output=True, text=True, check=True).stdout
        layers = {line.split("=", 1)[1].strip() for line in out.splitlines() if line.strip().startswith("Layer (String)")}
        expected = {"JIG", "RELEASE", "STOCK"} if "release" in name else {"JIG", "CUT", "STOCK"}
        if name.endswith("L5-posterboard.dxf"):
            expected |= {"ETCH"}
        assert layers == expected, (name, layers)
        geoms = [line for line in out.splitlines() if line.strip().startswith(("POLYGON", "LINESTRING", "POINT"))]
        assert len(geoms) > 5


@pytest.mark.parametrize("name", BODY + ["body/pin-plate.dxf", "fins/pass1-L5-posterboard.dxf", "fins/outline.dxf"])
def test_header_extents_and_limits_are_the_drawing_and_the_stock(default_files, name):
    files, summary = default_files
    doc, _ = load(files[name])
    msp = doc.modelspace()
    xs = [p[0] for e in msp.query("LWPOLYLINE") for p in e.get_points("xy")] + \
        [c.dxf.center.x + s * c.dxf.radius for c in msp.query("CIRCLE") for s in (-1, 1)]
    ys = [p[1] for e in msp.query("LWPOLYLINE") for p in e.get_points("xy")] + \
        [c.dxf.center.y + s * c.dxf.radius for c in msp.query("CIRCLE") for s in (-1, 1)]
    assert doc.header["$EXTMIN"][:2] == pytest.approx((min(xs), min(ys)), abs=1e-3)
    assert doc.header["$EXTMAX"][:2] == pytest.approx((max(xs), max(ys)), abs=1e-3)
    if name == "fins/outline.dxf":  # no stock: the limits are the drawing
        assert doc.header["$LIMMAX"] == pytest.approx((max(xs), max(ys)), abs=1e-3)
        return
    w, h = summary["sheets"][name.split("/")[0] + "_mm"]
    assert doc.header["$LIMMIN"] == (0.0, 0.0) and doc.header["$LIMMAX"] == pytest.approx((w, h))
    (stock,) = msp.query("LWPOLYLINE[layer=='STOCK']")
    corners = sorted(stock.get_points("xy"))
    assert stock.closed and [c for xy in corners for c in xy] == pytest.approx([0, 0, 0, h, w, 0, w, h])


def test_etching_comes_first_and_the_stock_outline_last(default_files):
    files, _ = default_files
    doc, _ = load(files["body/pass1-L5-posterboard.dxf"])
    layers = [e.dxf.layer for e in doc.modelspace()]
    order = ["ETCH", "JIG", "CUT", "STOCK"]
    assert [k for i, k in enumerate(layers) if i == 0 or layers[i - 1] != k] == order
    strokes = doc.modelspace().query("LWPOLYLINE[layer=='ETCH']")
    assert len(strokes) > 20 and not any(e.closed for e in strokes)  # single-stroke lettering, open lines
