"""Property tests over the parameter space: every accepted design passes every check, and, checked
here on their own: pass 1 leaves each layer of each sheet in one piece, every hinge folds to its
angle without its boards colliding, and every feature a BUILD.md step relies on is in the cut
files; every rejected design raises DesignError (never another exception)."""
import os

import pytest

from hypothesis import HealthCheck, Phase, assume, given, settings
from hypothesis import strategies as st

from chelonia.design import SECTIONS, CrawlerDesign
from chelonia.errors import DesignError
from chelonia.model.validate import validate
from chelonia.model.params import section_fields
from chelonia.fabricate.build_doc import laminate_steps
from chelonia.fabricate.prints import render_prints
from chelonia.fabricate.render import _render_sheets
from chelonia.model.morphology import design_mass, morphology_of
from fins import mount
from laminate.features import DUST_MM2
from laminate.fold import fold_collision
from laminate.geometry import polygons
from laminate.passes import plan_passes

FIELDS = ["body.length_mm", "body.width_mm", "body.apex_length_mm", "body.apex_upturn_deg", "body.tail_length_mm",
          "body.tail_width_ratio", "body.shoulder_x_mm", "body.shoulder_inset_mm", "arm.length_mm", "arm.width_mm",
          "arm.base_range_deg", "fin.span_ratio", "hinge.width_mm", "hinge.min_ligament_mm", "cut.kerf_mm",
          "cut.gap_mm", "stack.rigid_mm", "payload.bay_length_mm", "body.apex_chamfer_mm"]
META = {f"{s}.{n}": m for s, cls in SECTIONS.items() for n, m, _ in section_fields(cls)}


def value(name):
    m = META[name]
    return st.floats(m.lo if m.lo is not None else m.gt + 1e-3, m.hi, allow_nan=False).map(lambda v: round(v, 3))


designs = st.fixed_dictionaries({name: value(name) for name in FIELDS}).flatmap(
    lambda d: st.sampled_from(["caretta", "natator", "rectangle", "ellipse"]).map(lambda f: {**d, "fin.shape": f}))
near_default = st.fixed_dictionaries({
    "body.width_mm": st.floats(110, 200).map(lambda v: round(v, 2)),
    "body.length_mm": st.floats(200, 300).map(lambda v: round(v, 2)),
    "arm.length_mm": st.floats(60, 120).map(lambda v: round(v, 2)),
    "fin.span_ratio": st.floats(0.35, 0.8).map(lambda v: round(v, 3)),
    "hinge.width_mm": st.floats(1.1, 3.0).map(lambda v: round(v, 2)),
    "cut.kerf_mm": st.floats(0.0, 0.3).map(lambda v: round(v, 3)),
    "body.apex_length_mm": st.floats(10, 40).map(lambda v: round(v, 2)),
    "body.apex_upturn_deg": st.floats(0, 75).map(lambda v: round(v, 1)),
    "fin.shape": st.sampled_from(["caretta", "natator", "rectangle", "ellipse"]),
    "stock": st.sampled_from(["", "600x400", "300x200"]),
})


@st.composite
def wide(draw):
    """Designs from the whole box, drawn inside the rules that tie fields together (each rule has
    its own test), so that most are accepted: the tail and flap leave 60 mm of plate, the base servos
    fit inside the plate, the fin can carry its mount, the laminate fits the rivets' grip."""
    r = lambda lo, hi, nd=2: draw(st.floats(lo, hi)).__round__(nd)  # noqa: E731
    length, width = r(120, 400), r(80, 300)
    tail = r(0, min(200.0, length - 71.0))
    apex, bay = r(10, min(80.0, length - 60.0 - tail)), r(0, 60)
    # the base servos (24 mm along x) and the bay behind them on the full-width part of the plate
    lo, hi = -length / 2 + tail + 18.0 + bay, length / 2 - apex - 18.0
    out = {
        "body.length_mm": length, "body.width_mm": width, "body.tail_length_mm": tail,
        "body.apex_length_mm": apex, "body.apex_upturn_deg": r(0, 75, 1),
        "body.apex_chamfer_mm": r(0, 40), "body.tail_width_ratio": r(0.2, 1.0, 3),
        "body.shoulder_x_mm": r(lo, hi) if lo < hi else round((lo + hi) / 2, 2),
        "body.shoulder_inset_mm": r(13.5, max(13.51, min(40.0, width / 2 - 32.0))), "payload.bay_length_mm": bay,
        "arm.length_mm": r(60, 200), "arm.width_mm": r(24, 60), "arm.base_range_deg": r(5, 45, 1),
        "fin.span_ratio": r(40.0 / width, 1.2, 3), "hinge.width_mm": r(0.3, 3.5),
        "hinge.min_ligament_mm": r(0.5, 2.5), "cut.kerf_mm": r(0, 0.14, 3), "cut.gap_mm": r(0.8, 5),
        "cut.support_width_mm": r(0.5, 3), "stack.rigid_mm": r(0.3, 1.6),
        "fin.shape": draw(st.sampled_from(["caretta", "natator", "rectangle", "ellipse"])),
    }
    return out


def accepted_or_design_error(assign):
    assign = dict(assign)
    stock = assign.pop("stock", "")
    if stock:
        w, h = stock.split("x")
        assign |= {"cut.stock_width_mm": w, "cut.stock_height_mm": h}
    try:
        d = validate(CrawlerDesign().with_updates({k: str(v) for k, v in assign.items()}))
    except DesignError:
        return None
    return d


def assert_all_checks_pass(d, fin_rivets=len(mount.RIVETS)):
    body, fins = _render_sheets(d, fin_rivets, write=False)
    failures = [c.message("body") for r in body for c in r.failures()] + \
        [c.message("fins") for r in fins for c in r.failures()]
    changed = {k: v for k, v, _ in d.diff(CrawlerDesign())}
    assert not failures, f"accepted design {changed} fails: {failures}"
    for r in body + fins:
        assert_layers_whole_after_pass_one(r, d, changed)
        assert_hinges_fold(r, d, changed)
    assert_build_steps_have_their_features(d, body, fins, changed, fin_rivets)


def assert_layers_whole_after_pass_one(render, d, changed):
    passes = plan_passes(render.sheet, d.cut.kerf_mm)
    for i, removed in enumerate(passes.first):
        pieces = [g for g in polygons(render.sheet.outline.difference(removed)) if g.area >= DUST_MM2]
        assert len(pieces) == 1, f"{changed}: pass 1 leaves L{i + 1} of {render.sheet.name} in {len(pieces)} pieces"


ANGLES = {"apex": None, "front wall": 90.0, "rear wall": 90.0, "end flap": 90.0}


def assert_hinges_fold(render, d, changed):
    for part in render.sheet.parts:
        for hinge in part.hinges:
            want = d.body.apex_upturn_deg if hinge.label == "apex" else ANGLES[hinge.label]
            assert hinge.fold_deg == want
            assert fold_collision(part.laminate.layers, render.sheet.stack, hinge) is None, (changed, hinge)


def assert_build_steps_have_their_features(d, body, fins, changed, fin_rivets):
    """Count, in every first-pass file, the CIRCLEs cut for each hole a step needs: a hole cut whole
    is written as a true circle, one that is lost or broken is not."""
    groups = {"body": body, "fins": fins}
    for fin_only in (False, True):
        fabrication, folding = laminate_steps(d, body, fins, fin_only, fin_rivets)
        for step in fabrication + folding:
            for need in step.needs:
                renders = groups[need.group]
                if need.part == "*":
                    for r in renders:
                        for name, paths in r.paths.items():
                            assert sum(p.kind == "JIG" for p in paths) == need.count, (changed, name)
                    continue
                (render, part), = [(r, p) for r in renders for p in r.sheet.parts if p.name == need.part]
                if need.hinge:
                    (hinge,) = [h for h in part.hinges if h.label == need.hinge]
                    assert hinge.fold_deg == need.fold_deg
                    continue
                holes = [c for c in part.circles if c.role == need.role]
                assert len(holes) == need.count, (changed, step.text[:40], need)
                for name, paths in render.paths.items():
                    if not name.startswith("pass1-"):
                        continue
                    cut = {(p.circle.x, p.circle.y) for p in paths if p.circle is not None and p.kind == "CUT"}
                    found = sum((round(c.x, 4), round(c.y, 4)) in cut for c in holes)
                    assert found == need.count, (changed, name, need, found)


# derandomized, so CI sees the same examples every run; no shrinking: each example renders two
# sheets, and a failure prints its full parameter set. CHELONIA_EXPLORE=N draws N fresh examples.
EXPLORE = int(os.environ.get("CHELONIA_EXPLORE", "0"))


@settings(max_examples=EXPLORE or 40, deadline=None, suppress_health_check=[HealthCheck.too_slow],
          phases=(Phase.explicit, Phase.reuse, Phase.generate), derandomize=not EXPLORE)
@given(designs)
def test_anywhere_in_the_box_a_design_is_refused_cleanly_or_passes(assign):
    d = accepted_or_design_error(assign)
    if d is not None:
        assert_all_checks_pass(d)


@settings(max_examples=max(12, EXPLORE // 4), deadline=None, suppress_health_check=[HealthCheck.too_slow],
          phases=(Phase.explicit, Phase.reuse, Phase.generate), derandomize=not EXPLORE)
@given(near_default)
def test_designs_near_the_default_are_accepted_and_pass(assign):
    d = accepted_or_design_error(assign)
    assume(d is not None)
    assert_all_checks_pass(d)


@settings(max_examples=max(16, EXPLORE // 4), deadline=None, suppress_health_check=[HealthCheck.too_slow],
          phases=(Phase.explicit, Phase.reuse, Phase.generate), derandomize=not EXPLORE)
@given(wide())
def test_designs_across_the_whole_box_that_are_accepted_pass(assign):
    d = accepted_or_design_error(assign)
    assume(d is not None)
    assert_all_checks_pass(d)


def test_the_reported_defects_are_fixed():
    """The designs issue 13 found broken: the arms' top faces fell free in pass 1 (arm.length_mm = 70,
    arm.width_mm = 40), the default hinges folded 70° of 90°, a 10 mm flap lost 2 of its 4 tie holes."""
    for assign in ({"arm.length_mm": 70}, {"arm.length_mm": 150}, {"arm.width_mm": 40, "arm.length_mm": 70},
                   {"body.apex_length_mm": 10}):
        d = accepted_or_design_error(assign)
        assert d is not None, assign
        assert_all_checks_pass(d)


def test_a_fin_on_more_rivets_has_them_in_its_files_and_the_plate_has_room_for_them():
    """A fin whose load needs the most rivets (chelonia.model.load_check): its steps' holes are all cut."""
    assert_all_checks_pass(CrawlerDesign().with_fin("rectangle"), mount.MAX_RIVETS)


@settings(max_examples=max(6, EXPLORE // 8), deadline=None, suppress_health_check=[HealthCheck.too_slow],
          phases=(Phase.explicit, Phase.reuse, Phase.generate), derandomize=not EXPLORE)
@given(near_default)
def test_the_simulator_weighs_what_design_json_reports_and_what_is_cut(assign):
    d = accepted_or_design_error(assign)
    assume(d is not None)
    mass = design_mass(d)  # design.json's "mass"
    assert morphology_of(d).mass_kg * 1000.0 == pytest.approx(mass["total_g"], abs=1e-6)
    body, fins = _render_sheets(d, len(mount.RIVETS), write=False)
    cut = sum(p.laminate.mass_g() for r in body + fins for p in r.sheet.parts)
    assert cut == pytest.approx(mass["laminate_g"], abs=0.006)
    assert render_prints(d).horns.mass_g == pytest.approx(mass["horns_g"], abs=0.006)
