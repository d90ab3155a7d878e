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
    assert kinds <= {"LWPOLYLINE", "CIRCLE", "TEXT"}
    for e in doc.modelspace().query("LWPOLYLINE"):
        assert e.closed and len(e) >= 3
    jig = sorted((round(c.dxf.center.x, 4), round(c.dxf.center.y, 4)) for c in doc.modelspace().query("CIRCLE[layer=='JIG']"))
    assert len(jig) == 5
    if "release" in name:
        assert len(doc.modelspace().query("LWPOLYLINE[layer=='RELEASE']")) == 5  # body, 2 arms, 2 plates
    else:
        assert len(doc.modelspace().query("CIRCLE[layer=='CUT']")) >= 30  # rivet and servo holes stay circles


def test_kerf_shrinks_holes_and_grows_the_release(default_design):
    from chelonia.render import render_files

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
        expected = {"JIG", "RELEASE"} if "release" in name else {"JIG", "CUT"}
        if name.endswith("L5-posterboard.dxf"):
            expected |= {"ETCH"}
        assert layers == expected, (name, layers)
        geoms = [line for line in out.splitlines() if line.strip().startswith(("POLYGON", "LINESTRING", "POINT"))]
        assert len(geoms) > 5
