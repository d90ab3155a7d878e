"""Traced fin outlines from files written the way Inkscape, minifiers, CAD programs and spreadsheets write
them (tests/data/outlines/ and files generated here with ezdxf and string templates), the importer's limits,
and bad files refused with the reason."""
import json
import math
import shlex
from pathlib import Path

import ezdxf
import numpy as np
import pytest
from ezdxf import units
from shapely.geometry import LineString, Polygon

from chelonia.jobs.designs import parse_point
from chelonia.errors import UserError
from fins import mount
from fins.importer import OutlineError, import_outline
from fins.importer import drawing as limits
from fins.importer.placement import ROOT_TRIM_MM
from fins.library import library_fin
from laminate.dxf import dxf_bytes
from laminate.paths import CutPath
from tests.conftest import ROOT, run_cli

DATA = Path(__file__).parent / "data" / "outlines"
# the fin: a 55 x 22 mm blade with a semicircular tip of radius 11, span 66 mm
STADIUM_SPAN = 66.0
STADIUM_AREA = 55 * 22 + math.pi * 11**2 / 2


def write(tmp_path, name, content):
    p = tmp_path / name
    p.write_bytes(content) if isinstance(content, bytes) else p.write_text(content)
    return p


def refusal(path, **options):
    with pytest.raises(OutlineError) as e:
        import_outline(path, **options)
    return str(e.value)


def assert_stadium(fin, area=STADIUM_AREA):
    assert fin.span_mm == pytest.approx(STADIUM_SPAN, abs=0.01)
    assert fin.area_mm2 == pytest.approx(area, rel=0.004)
    assert fin.points[:, 0].min() == pytest.approx(mount.ROOT_X_MM, abs=1e-6)


# SVG -----------------------------------------------------------------------------------------------------
def test_inkscape_mm_document_with_px_viewbox_layers_and_arcs():
    # Inkscape 0.92: width=210mm over a 96-dpi px viewBox, the layer translated, the tip two chained arcs
    # (implicit repeat); a hidden sketch layer, an embedded photo with a clip-path rect and a text label
    # draw nothing. Before: arcs were chords (span 55 mm) and the px viewBox made it 3.78x (249 mm).
    assert_stadium(import_outline(DATA / "inkscape-092-px-viewbox.svg"))


def test_inkscape_layer_transform_is_applied():
    # the layer's matrix turns a vertical blade horizontal: span 66 (22 if ignored); its rounded corner is on
    # the trailing side as drawn (a wrong rotation sense would put it on the leading side)
    fin = import_outline(DATA / "inkscape-1x-rotated-layer.svg", tolerance_mm=0.01)
    assert fin.span_mm == pytest.approx(66.0, abs=0.01)
    assert fin.area_mm2 == pytest.approx(66 * 22 - 11**2 + math.pi * 11**2 / 4, rel=1e-3)
    x, y = fin.points[:, 0], fin.points[:, 1]
    assert x[y > y.max() - 0.01].max() == pytest.approx(mount.ROOT_X_MM + 66, abs=0.01)  # sharp leading corner
    assert x[y < y.min() + 0.01].max() == pytest.approx(mount.ROOT_X_MM + 55, abs=0.05)  # rounded trailing one


def test_minified_svg_with_compact_arc_flags():
    # svgo-style `a11 11 0 000-22`: flags written without separators (a traceback before)
    assert_stadium(import_outline(DATA / "minified.svg"))


SVG = '<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="{vb}">{body}</svg>'
SHAPES = {  # (element, span mm, area mm^2), all in a 100 x 100 mm document
    "rect": ('<rect x="10" y="20" width="66" height="22"/>', 66.0, 66 * 22),
    "rounded rect": ('<rect x="10" y="20" width="66" height="22" rx="4"/>', 66.0, 66 * 22 - (4 - math.pi) * 16),
    "ellipse": ('<ellipse cx="50" cy="50" rx="33" ry="15"/>', 66.0, None),
    "circle": ('<circle cx="50" cy="50" r="24"/>', 48.0, None),
    "polygon": ('<polygon points="10,20 76,24 76,38 10,42"/>', 66.0, 66 * 18),
    "closed polyline": ('<polyline points="10,20 76,24 76,38 10,42 10,20"/>', 66.0, 66 * 18),
    "lines chained": ('<line x1="10" y1="20" x2="76" y2="24"/><line x1="76" y1="24" x2="76" y2="38"/>'
                      '<polyline points="10,42 76,38"/><path d="M10 20V42"/>', 66.0, 66 * 18),
    "use of a symbol": ('<defs><symbol id="f"><path d="M0 0h55a11 11 0 010 22H0z"/></symbol></defs>'
                        '<use href="#f" x="5" y="5"/>', 66.0, STADIUM_AREA),
}


@pytest.mark.parametrize("name", SHAPES)
def test_svg_basic_shapes(tmp_path, name):
    body, span, area = SHAPES[name]
    fin = import_outline(write(tmp_path, "f.svg", SVG.format(w="100mm", h="100mm", vb="0 0 100 100", body=body)))
    assert fin.span_mm == pytest.approx(span, abs=0.1)  # the default simplification tolerance
    if area is not None:
        assert fin.area_mm2 == pytest.approx(area, rel=0.005)


@pytest.mark.parametrize("w,h,vb", [("66mm", "22mm", "0 0 66 22"), ("6.6cm", "2.2cm", "0 0 66 22"),
                                    ("2.5984252in", "0.8661417in", "0 0 2.5984252 0.8661417"),
                                    ("249.4488189", "83.1496063", "0 0 66 22"),
                                    ("66mm", "22mm", "0 0 249.4488189 83.1496063")])
def test_svg_document_units(tmp_path, w, h, vb):
    # the same 66 x 22 mm blade in mm, cm, inches, unitless px (96 per inch) and an mm page over a px viewBox
    per_mm = float(vb.split()[2]) / 66
    body = f'<rect x="0" y="0" width="{66 * per_mm}" height="{22 * per_mm}"/>'
    fin = import_outline(write(tmp_path, "u.svg", SVG.format(w=w, h=h, vb=vb, body=body)))
    assert fin.span_mm == pytest.approx(66.0, abs=0.01) and fin.area_mm2 == pytest.approx(66 * 22, rel=1e-3)


def test_svg_without_a_size_is_in_px_as_inkscape_reads_it(tmp_path):
    p = write(tmp_path, "px.svg", '<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 300 100">'
                                  '<rect width="249.4488189" height="83.1496063"/></svg>')
    assert import_outline(p).span_mm == pytest.approx(66.0, abs=0.01)
    small = write(tmp_path, "small.svg", '<svg xmlns="http://www.w3.org/2000/svg"><rect width="66" height="22"/></svg>')
    assert "span 17.5 mm" in refusal(small) and "width/height units" in refusal(small)


def test_svg_doctype_is_fine_entities_are_refused(tmp_path):
    doctype = '<!DOCTYPE svg PUBLIC "-//W3C//DTD SVG 1.1//EN" "http://www.w3.org/Graphics/SVG/1.1/DTD/svg11.dtd">'
    body = SVG.format(w="66mm", h="22mm", vb="0 0 66 22", body='<rect width="66" height="22"/>')
    assert import_outline(write(tmp_path, "dt.svg", doctype + body)).span_mm == pytest.approx(66.0, abs=0.01)
    laughs = ('<?xml version="1.0"?><!DOCTYPE svg [<!ENTITY a "aaaaaaaaaa">'
              + "".join(f'<!ENTITY {c} "{("&" + p + ";") * 10}">' for p, c in zip("abcdefgh", "bcdefghi"))
              + ']><svg xmlns="http://www.w3.org/2000/svg"><text>&i;</text></svg>')
    assert "XML entity declarations, which are refused" in refusal(write(tmp_path, "bomb.svg", laughs))
    external = ('<?xml version="1.0"?><!DOCTYPE svg [<!ENTITY x SYSTEM "file:///etc/passwd">]>'
                '<svg xmlns="http://www.w3.org/2000/svg"><text>&x;</text></svg>')
    assert "refused" in refusal(write(tmp_path, "ext.svg", external))


# --fin-root / --fin-tip -----------------------------------------------------------------------------------
def test_root_and_tip_are_in_the_svg_files_own_coordinates(tmp_path):
    # minified.svg's root edge is x = 0, y 0..22 in viewBox units, y down; its tip is (66, 11)
    plain = import_outline(DATA / "minified.svg")
    placed = import_outline(DATA / "minified.svg", root=(0, 11), tip=(66, 11))
    assert placed.polygon.symmetric_difference(plain.polygon).area < 1e-6
    assert "outside the outline" in refusal(DATA / "minified.svg", root=(0, -11))  # y flipped: refused
    # the px viewBox of Inkscape 0.92: file coordinates are px, the fin's root edge middle at (75.59, 319.53)
    ink = import_outline(DATA / "inkscape-092-px-viewbox.svg", root=(75.590551, 319.527563), tip=(325.04, 319.527563))
    assert ink.polygon.symmetric_difference(plain.polygon).area < 0.01 * plain.area_mm2


def test_root_and_tip_in_dxf_drawing_units(tmp_path):
    doc = stadium_doc("R2010", units.IN, 1 / 25.4, origin=(4.0, 2.0))
    path = tmp_path / "in.dxf"
    doc.saveas(path)
    fin = import_outline(path, root=(4.0, 2.0), tip=(4.0 + 66 / 25.4, 2.0))
    assert_stadium(fin)
    assert "outside the outline" in refusal(path, root=(4.0 * 25.4, 2.0 * 25.4))  # mm given for an inch drawing


def readme_example():
    """The README's traced-fin command, as a list of arguments after `chelonia`."""
    line = next(l for l in (ROOT / "README.md").read_text().splitlines() if "--fin traced.svg" in l)
    return shlex.split(line.split("#")[0])[1:]


def test_readme_example_imports_its_straight_tilted_root_edge_trimmed(home):
    args = readme_example()
    root = parse_point(args[args.index("--fin-root") + 1], "--fin-root")
    tip = parse_point(args[args.index("--fin-tip") + 1], "--fin-tip")
    fin = import_outline(DATA / "traced.svg", root=root, tip=tip)
    # traced.svg's straight root edge is square to the page, 4.5 degrees off square to root-tip: its leading
    # half (12 mm) reaches 0.94 mm behind the root line (refused before) and is cut square at ROOT_X
    x, y = fin.points[:, 0], fin.points[:, 1]
    at_root = y[np.abs(x - mount.ROOT_X_MM) < 1e-6]
    assert x.min() >= mount.ROOT_X_MM - 1e-9 and at_root.max() > 11.5
    assert fin.span_mm == pytest.approx(math.hypot(76, 6), abs=0.5)
    run_cli("design", "new", home=home, check=True)  # the parent the README names: the default design
    args[args.index("traced.svg")] = str(DATA / "traced.svg")
    out = run_cli(*args, "--json", home=home, check=True)
    assert json.loads(out.stdout)["fin"] == "traced"


def test_root_trim_has_a_stated_tolerance(tmp_path):
    def tilted(back):  # a blade whose straight root edge leans `back` mm behind its middle at one end
        return "\n".join(f"{x},{y}" for x, y in [(back, -15), (70, -15), (70, 15), (-back, 15)])

    fin = import_outline(write(tmp_path, "ok.csv", tilted(ROOT_TRIM_MM - 0.1)), root=(0, 0), tip=(70, 0))
    assert fin.points[:, 0].min() == pytest.approx(mount.ROOT_X_MM)
    msg = refusal(write(tmp_path, "far.csv", tilted(ROOT_TRIM_MM + 0.5)), root=(0, 0), tip=(70, 0))
    assert f"reaches {ROOT_TRIM_MM + 0.5:.1f} mm behind" in msg and f"up to {ROOT_TRIM_MM:g} mm" in msg
    assert "at least 24 mm" in refusal(write(tmp_path, "t.csv", tilted(0)), root=(0, 0), tip=(10, 0))


# DXF -----------------------------------------------------------------------------------------------------
def stadium_doc(version, insunits, scale=1.0, origin=(0.0, 0.0), block=False):
    """The stadium fin as a CAD program writes it: separate LINE and ARC entities, some drawn backwards,
    in drawing units of `scale` per mm, `$INSUNITS` set as the program does (R12 has none)."""
    doc = ezdxf.new(version, units=insunits) if version != "R12" else ezdxf.new("R12")
    ox, oy = origin
    target = doc.blocks.new("FIN") if block else doc.modelspace()
    s = scale
    target.add_line((55 * s, -11 * s), (0, -11 * s))  # backwards
    target.add_arc((55 * s, 0), 11 * s, -90, 90)
    target.add_line((0, 11 * s), (55 * s, 11 * s))  # backwards too
    target.add_line((0, 11 * s), (0, -11 * s))
    if block:
        doc.modelspace().add_blockref("FIN", (ox, oy))
    else:
        for e in doc.modelspace():
            e.translate(ox, oy, 0)
    return doc


@pytest.mark.parametrize("version", ["R12", "R2000", "R2010"])
@pytest.mark.parametrize("block", [False, True])
def test_dxf_line_and_arc_loop(tmp_path, version, block):
    path = tmp_path / "fin.dxf"
    stadium_doc(version, units.MM, origin=(120.0, 40.0), block=block).saveas(path)
    assert_stadium(import_outline(path, tolerance_mm=0.01))


@pytest.mark.parametrize("code,scale", [(units.IN, 1 / 25.4), (units.CM, 0.1), (units.MM, 1.0), (units.M, 1e-3),
                                        (0, 1.0)])
def test_dxf_insunits(tmp_path, code, scale):
    path = tmp_path / "u.dxf"
    stadium_doc("R2010", code, scale).saveas(path)
    assert_stadium(import_outline(path))


def test_dxf_spline_edge_nested_rotated_blocks_and_mirrored_arc(tmp_path):
    doc = ezdxf.new("R2010", units=units.MM)
    inner = doc.blocks.new("EDGE")  # leading edge: a fit-point spline from (0, 11) to the tip (66, 0)
    inner.add_spline(fit_points=[(0, 11), (30, 12), (55, 9), (66, 0)])
    outer = doc.blocks.new("FIN")
    outer.add_blockref("EDGE", (0, 0))
    # trailing edge: an ARC mirrored in CAD (extrusion -z), centre (55, 0) in WCS, from the tip to (55, -11)
    arc = outer.add_arc((-55, 0), 11, 180, 270, dxfattribs={"extrusion": (0, 0, -1)})
    outer.add_line((55, -11), (0, -11))
    outer.add_line((0, -11), (0, 11))
    doc.modelspace().add_blockref("FIN", (50, 50), dxfattribs={"rotation": 90})  # turned a quarter
    doc.layers.add("CONSTRUCTION").off()
    doc.modelspace().add_lwpolyline([(0, 0), (200, 0), (200, 200), (0, 200)], close=True,
                                    dxfattribs={"layer": "CONSTRUCTION"})
    path = tmp_path / "s.dxf"
    doc.saveas(path)
    assert arc.dxf.extrusion.z == -1
    fin = import_outline(path, root=(50, 50), tip=(50, 116))
    assert fin.span_mm == pytest.approx(66.0, abs=0.05)
    y = fin.points[:, 1]
    assert y.max() > 11.5 and y.min() == pytest.approx(-11.0, abs=0.01)  # the spline bulges on the leading side


def test_committed_r12_entities_only_dxf():
    # a file as CAM exporters write it: ENTITIES only, no header, no layer table, CRLF, plus a TEXT label
    assert_stadium(import_outline(DATA / "entities-only-r12.dxf", tolerance_mm=0.01))


def test_dxf_export_import_round_trip(tmp_path):
    fin = library_fin("natator", 70.0)
    path = tmp_path / "fin.dxf"
    path.write_bytes(dxf_bytes([CutPath("CUT", tuple(map(tuple, fin.points + [100.0, 40.0])))]))
    root = (100.0 + mount.ROOT_X_MM, 40.0)
    axis = LineString([root, (400.0, 40.0)]).intersection(Polygon(fin.points + [100.0, 40.0]))
    back = import_outline(path, root=root, tip=(axis.bounds[2], 40.0))  # where the span axis leaves the tip
    assert back.polygon.symmetric_difference(fin.polygon).area < 0.005 * fin.area_mm2
    assert back.polygon.hausdorff_distance(fin.polygon) < 0.2


# CSV -----------------------------------------------------------------------------------------------------
BLADE = [(0, -11), (55, -11), (66, 0), (55, 11), (0, 11)]


@pytest.mark.parametrize("text", [
    "x,y\n" + "\n".join(f"{x},{y}" for x, y in BLADE),
    "id,x,y\n" + "\n".join(f"{i + 1},{x},{y}" for i, (x, y) in enumerate(BLADE)),  # ids are not x
    "\ufeffX (mm);Y (mm)\n" + "\n".join(f"{x},5;{y},0" for x, y in BLADE),  # a spreadsheet in a comma locale
    "y_in,x_in,z_in\n" + "\n".join(f"{y / 25.4},{x / 25.4},0" for x, y in BLADE),
    "# digitised\n" + "\n".join(f"{x}, {y}" for x, y in BLADE),
    "\n".join(f"{x}\t{y}" for x, y in BLADE),
    "\n".join(f"  {x:.3f}   {y:.3f}" for x, y in BLADE),
])
def test_csv_with_and_without_headers(tmp_path, text):
    fin = import_outline(write(tmp_path, "p.csv", text))
    assert fin.span_mm == pytest.approx(66.0, abs=1e-6) and fin.area_mm2 == pytest.approx(55 * 22 + 11 * 22 / 2)


def test_csv_columns_that_cannot_be_a_fin_are_refused(tmp_path):
    assert "no x and y columns" in refusal(write(tmp_path, "a.csv", "a,b,c\n1,2,3\n4,5,6\n7,8,9\n"))
    assert "3 values and no header" in refusal(write(tmp_path, "b.csv", "1,0,-11\n2,55,-11\n3,66,0\n4,0,11\n"))
    assert "CSV line 3: x = 'nan' must be a finite number" in refusal(write(tmp_path, "n.csv", "x,y\n0,0\nnan,1\n1,1"))
    assert "y = '(missing)'" in refusal(write(tmp_path, "m.csv", "0,0\n60,0\n60\n0,30\n"))


# numbers, limits and bad files -----------------------------------------------------------------------------
@pytest.mark.parametrize("transform,d", [("", "M0 0 L nan 0 L 66 22 Z"), ("", "M0 0 L 1e309 0 L 66 22 Z"),
                                         ("scale(1e200)", "M0 0 L 1e200 0 L 1e200 22 Z")])
def test_svg_numbers_must_be_finite(tmp_path, transform, d):
    p = write(tmp_path, "n.svg", f'<svg xmlns="http://www.w3.org/2000/svg"><g transform="{transform}">'
                                 f'<path d="{d}"/></g></svg>')
    msg = refusal(p)
    assert ("path data" in msg) if "nan" in d else ("not a finite number" in msg)


def test_dxf_numbers_must_be_finite(tmp_path):
    path = tmp_path / "nan.dxf"
    stadium_doc("R2010", units.MM).saveas(path)
    text = path.read_text().replace("\n 10\n55.0\n", "\n 10\nnan\n", 1)
    assert "nan" in text
    assert "not a finite number" in refusal(write(tmp_path, "nan2.dxf", text))


@pytest.mark.parametrize("text", ["nan,0", "0,inf", "1e400,0", "0", "a,b", "1,2,3"])
def test_fin_root_and_tip_must_be_two_finite_numbers(text):
    with pytest.raises(UserError, match="two finite numbers"):
        parse_point(text, "--fin-root")
    assert parse_point("4,-6.5", "--fin-tip") == (4.0, -6.5)


def test_fin_root_nan_on_the_command_line(home):
    out = run_cli("design", "new", "--fin", str(DATA / "minified.svg"), "--fin-root", "nan,0", home=home)
    assert out.returncode == 2 and "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) == 1
    assert not (home / "chelonia.sqlite").exists() and not (home / "designs").exists()


def test_file_size_and_entity_counts_are_capped(tmp_path, monkeypatch):
    big = tmp_path / "big.csv"
    with open(big, "wb") as f:  # sparse: 200 MB on paper, refused before a byte is read
        f.truncate(200 * 2**20)
    assert refusal(big) == "the file is 200.0 MB; an outline file may be at most 16 MB"
    rows = tmp_path / "rows.csv"
    rows.write_text("x,y\n" + "1,2\n" * (limits.MAX_POINTS + 1))
    assert "more than 100,000 lines" in refusal(rows)
    many = write(tmp_path, "g.svg", '<svg xmlns="http://www.w3.org/2000/svg">' + "<g/>" * limits.MAX_ENTITIES + "</svg>")
    assert "more than 20,000 XML elements" in refusal(many)
    long_path = write(tmp_path, "d.svg", '<svg xmlns="http://www.w3.org/2000/svg"><path d="M0 0'
                      + " l1 1" * (limits.MAX_POINTS + 1) + '"/></svg>')
    assert "more than 100,000 path points" in refusal(long_path)
    monkeypatch.setattr("fins.importer.dxf.MAX_ENTITIES", 3)
    path = tmp_path / "four.dxf"
    stadium_doc("R2010", units.MM, block=True).saveas(path)
    assert "more than 3 entities once its blocks are decomposed" in refusal(path)


def test_bad_files_are_rejected_with_the_reason(tmp_path):
    square = [(0, 0), (60, 0), (60, 30), (0, 30)]
    doc = ezdxf.new("R2010", units=units.MM)
    doc.modelspace().add_lwpolyline(square, close=False)
    doc.saveas(tmp_path / "open.dxf")
    assert refusal(tmp_path / "open.dxf") == "open contour: its ends are 30.00 mm apart; close the outline"
    assert "crosses itself" in refusal(write(tmp_path, "bow.csv", "0,0\n60,30\n60,0\n0,30\n"))
    doc = ezdxf.new("R2010", units=units.MM)
    doc.modelspace().add_lwpolyline(square, close=True)
    doc.modelspace().add_lwpolyline([(x + 100, y) for x, y in square], close=True)
    doc.saveas(tmp_path / "two.dxf")
    assert "2 closed contours" in refusal(tmp_path / "two.dxf")
    assert "absurd size" in refusal(write(tmp_path, "huge.csv", "\n".join(f"{x * 100},{y * 100}" for x, y in square)))
    assert "not a DXF" in refusal(write(tmp_path, "text.dxf", "this is not a drawing\n"))
    assert "not an SVG" in refusal(write(tmp_path, "t.svg", "<html><body/></html>"))
    assert "not an SVG" in refusal(write(tmp_path, "x.svg", "<svg"))
    assert "unknown encoding" in refusal(write(tmp_path, "e.svg", '<?xml version="1.0" encoding="nanUTF-8"?><svg/>'))
    assert "unsupported file type" in refusal(write(tmp_path, "fin.png", b"\x89PNG"))
    assert "no such file" in refusal(tmp_path / "missing.svg")


def test_cli_fin_file_and_bad_file(home, tmp_path):
    fin = library_fin("ellipse", 60.0)
    good = write(tmp_path, "traced.csv", "\n".join(f"{x + 3},{y}" for x, y in fin.points))
    data = json.loads(run_cli("design", "new", "--fin", str(good), "--json", home=home, check=True).stdout)
    assert data["fin"] == "traced" and data["checks_ok"]
    out = run_cli("design", "new", "--fin", str(write(tmp_path, "broken.csv", "0,0\n60,30\n60,0\n0,30\n")), home=home)
    assert out.returncode == 2 and "crosses itself" in out.stderr and len(out.stderr.strip().splitlines()) == 1
