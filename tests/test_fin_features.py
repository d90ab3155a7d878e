"""Claws and trailing-edge scallops on family fins: design fields (fin.claws, fin.scallops) drawn with
the loggerhead's anatomy, every value in the box a simple outline that passes the fin checks or is
refused naming a field; at 0 they leave every tag, outline and spec file as they were."""
import json
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString

from chelonia.model.body import fin_sheets
from chelonia.design import CrawlerDesign
from chelonia.errors import UserError
from chelonia.model.load_check import check_loads
from chelonia.model.morphology import morphology_of
from fins import family
from fins.library import FAMILY_CLAWS, MAX_SCALLOPS, SPECIES, family_fin, family_scallops
from fins.outline import validate_outline
from laminate.export import render_sheet
from tests.conftest import run_cli
from tests.inprocess import run_here

LOGGERHEAD_BASE = SPECIES["caretta"].base


def family_design(params=LOGGERHEAD_BASE, **fields) -> CrawlerDesign:
    return CrawlerDesign().with_updates({"fin.shape": "family", "fin.family": tuple(params),
                                         **{f"fin.{k}": v for k, v in fields.items()}})


def added_area_mm2(params, span_mm: float, claws: int, scallops: int) -> float:
    """What the anatomy adds, in closed form: each claw a triangle of its length by its base (plus the
    steep drop, 0.2 of the base), the scallops |sin| arcs of the loggerhead's depth over their stretch."""
    triangles = sum(0.5 * c.length * span_mm * 1.2 * c.base * span_mm for c in FAMILY_CLAWS[:claws])
    sc = family_scallops(scallops)
    arcs = sc.depth * params[0] * span_mm * (2 / np.pi) * (sc.stretch[1] - sc.stretch[0]) * span_mm if scallops else 0.0
    return triangles + arcs


def test_without_claws_and_scallops_tags_and_spec_files_are_those_of_before():
    # tags of designs made before the fields existed (the default and a family fin)
    assert CrawlerDesign().tag == "5254b11c39b6"
    plain = family_design()
    assert plain.tag == "128b9803ed28"
    assert family_design(claws=0, scallops=0).tag == plain.tag
    assert "claws" not in plain.to_json()["spec"]["fin"] and "scallops" not in plain.to_json()["spec"]["fin"]
    before = np.round(np.asarray(family.family_polygon(LOGGERHEAD_BASE, 65.0).exterior.coords)[:-1], 6)
    assert family_fin(LOGGERHEAD_BASE, 65.0).points.tobytes() == before.tobytes()  # the same outline, bit for bit
    clawed = family_design(claws=1)
    assert clawed.tag != plain.tag and clawed.to_json()["spec"]["fin"]["claws"] == 1
    assert CrawlerDesign.from_json(json.loads(json.dumps(clawed.to_json()))).tag == clawed.tag


def test_the_loggerhead_is_a_family_fin_with_its_own_claws_and_scallops():
    sp = SPECIES["caretta"]
    d = family_design(sp.base, claws=len(sp.claws), scallops=sp.scales)
    ours, theirs = d.fin_outline(), CrawlerDesign().fin_outline()
    assert ours.polygon.symmetric_difference(theirs.polygon).area < 1e-6 * theirs.area_mm2
    assert ours.name == "family with 2 claws and 5 scallops"


@pytest.mark.parametrize("claws, scallops", [(1, 0), (2, 0), (0, 1), (0, 5), (2, 8)])
def test_claws_and_scallops_add_the_area_of_their_anatomy(claws, scallops):
    rng = np.random.default_rng(claws * 10 + scallops)
    for _ in range(6):  # spans long enough that the rivet pad covers none of the features
        params, span = family.random_params(rng), float(rng.uniform(110.0, 300.0))
        plain, dressed = family_fin(params, span).polygon, family_fin(params, span, claws=claws, scallops=scallops).polygon
        expected = added_area_mm2(params, span, claws, scallops)
        assert dressed.area - plain.area == pytest.approx(expected, rel=0.03, abs=1e-3 * plain.area), params
        assert plain.difference(dressed).area < 1e-3 * plain.area  # only outward: nothing of the fin is cut away


def test_claws_stand_off_the_leading_edge_and_scallops_off_the_trailing_edge():
    span, params = 200.0, LOGGERHEAD_BASE
    plain = family_fin(params, span).polygon
    clawed = family_fin(params, span, claws=2).polygon
    scalloped = family_fin(params, span, scallops=4).polygon
    assert clawed.difference(plain).centroid.y > plain.centroid.y  # above the mid line: the leading edge
    assert scalloped.difference(plain).centroid.y < plain.centroid.y  # below: the trailing edge
    for claw in FAMILY_CLAWS:  # each claw's tip stands its length off the smooth leading edge at its station
        x, edge, _ = family.edges(params, span, np.array([claw.station]))
        top = max(y for _, y in clawed.intersection(LineString([(x[0], -500), (x[0], 500)])).coords)
        assert top - edge[0] == pytest.approx(claw.length * span, rel=1e-6)


@settings(max_examples=40, derandomize=True, deadline=None, database=None)
@given(params=st.tuples(*(st.floats(b.lo, b.hi) for b in family.BOX)), claws=st.integers(0, len(FAMILY_CLAWS)),
       scallops=st.integers(0, MAX_SCALLOPS), span_ratio=st.floats(0.2, 1.2))
def test_every_value_in_the_box_is_a_simple_fin_that_passes_the_checks_or_is_refused_naming_a_field(
        params, claws, scallops, span_ratio):
    try:
        d = family_design(params, claws=claws, scallops=scallops, span_ratio=span_ratio)
        loads = check_loads(d, morphology_of(d))
    except UserError as e:
        assert re.match(r"^[a-z]+\.[a-z_]+ = ", str(e)), str(e)  # the field, its value, then why
        return
    fin = d.fin_outline()
    assert validate_outline(fin.polygon) is None and fin.polygon.exterior.is_simple and fin.polygon.exterior.is_ccw
    plain = family_fin(params, d.fin_span_mm).polygon
    assert plain.difference(fin.polygon).area < 1e-3 * plain.area
    assert fin.area_mm2 - plain.area <= added_area_mm2(params, d.fin_span_mm, claws, scallops) * 1.03 + 1e-3 * plain.area
    for sheet in fin_sheets(d, "X", loads.fin_rivets):
        r = render_sheet(sheet, d.cut.kerf_mm, d.hinge.min_ligament_mm, (d.cut.bed_width_mm, d.cut.bed_height_mm),
                         "t", write=False)
        assert not r.failures(), [c.message("fins") for c in r.failures()]


@pytest.mark.parametrize("sets, words", [
    (["fin.claws=1"], ["fin.claws = 1", "only allowed with fin.shape = family"]),
    (["fin.shape=family", "fin.family=0.5,0.35,0.7,0.12,0.35,0.58", "fin.claws=3"], ["fin.claws = 3", "[0, 2]"]),
    (["fin.shape=family", "fin.family=0.5,0.35,0.7,0.12,0.35,0.58", "fin.scallops=-1"], ["fin.scallops = -1", "[0, 8]"]),
    (["fin.shape=family", "fin.family=0.5,0.35,0.7,0.12,0.35,0.58", "fin.scallops=2.5"],
     ["fin.scallops = '2.5'", "integer"]),
])
def test_bad_claws_and_scallops_are_one_line_and_nothing_is_written(home, sets, words):
    code, out, err = run_here("design", "new", *[a for s in sets for a in ("--set", s)], home=home)
    lines = err.strip().splitlines()
    assert code == 2 and out == "" and len(lines) == 1 and all(w in lines[0] for w in words), err
    assert not (home / "designs").exists() or not any((home / "designs").iterdir())


def test_a_clawed_scalloped_fin_is_cut_and_described_like_any_fin(home):
    proc = run_cli("design", "new", "--set", "fin.shape=family", "--set", "fin.family=0.5,0.35,0.7,0.12,0.35,0.58",
                   "--set", "fin.claws=2", "--set", "fin.scallops=3", "--json", home=home, check=True)
    folder = home / "designs" / json.loads(proc.stdout)["tag"]
    assert "family with 2 claws and 3 scallops: span 65.0 mm" in (folder / "BUILD.md").read_text()
    assert "chelonia fins family with 2 claws and 3 scallops" in (folder / "fins" / "preview.svg").read_text()
    meta = json.loads((folder / "design.json").read_text())
    assert (meta["spec"]["fin"]["claws"], meta["spec"]["fin"]["scallops"]) == (2, 3)
    assert all(c["ok"] for c in meta["checks"]["fins"])
