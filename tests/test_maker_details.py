"""What a maker meets between a design and a built robot: a refusal names the field that causes it and a
value that works; a traced fin's size follows the user's --set; a parameter's listed range is the range the
default design accepts; a background rectangle behind a traced fin is ignored; BUILD.md gives the pins'
length, the second pass's focus and each adhesive sheet's side up, from the design's own layers."""

import math
import re

import pytest

from chelonia.errors import DesignError
from chelonia.jobs.designs import build_design
from chelonia.model.load_check import check_loads
from chelonia.model.spec import CrawlerDesign
from chelonia.model.validate import validate
from fins.importer import OutlineError, import_outline
from tests.conftest import ROOT, run_cli

TRACED = ROOT / "tests" / "data" / "outlines" / "traced.svg"


def refusal(**updates) -> str:
    with pytest.raises(DesignError) as e:
        validate(CrawlerDesign().with_updates(updates))
    return str(e.value)


# a base servo too near the edge -----------------------------------------------------------------------
def test_a_small_shoulder_inset_is_refused_naming_the_inset_and_the_least_that_fits():
    text = refusal(**{"body.shoulder_inset_mm": 5})
    m = re.match(r"body\.shoulder_inset_mm = 5: .* must be >= ([0-9.]+) mm", text)
    assert m, text
    assert "body.width_mm" not in text
    least = float(m.group(1))
    validate(CrawlerDesign().with_updates({"body.shoulder_inset_mm": least}))  # the value it names works
    assert "body.shoulder_inset_mm" in refusal(**{"body.shoulder_inset_mm": least - 0.5})


def test_a_body_too_narrow_for_both_servos_is_still_named_as_the_width():
    text = refusal(**{"body.width_mm": 80})
    assert text.startswith("body.width_mm = 80: too small for two xl320 base servos")


# a traced fin and --set fin.span_ratio --------------------------------------------------------------
@pytest.fixture
def big_fin(tmp_path):
    """A traced ellipse 130 mm long: a span of the whole body width, far beyond the servos' load."""
    pts = [(130 * (0.5 - 0.5 * math.cos(t)), 40 * math.sin(t)) for t in (i * math.pi / 60 for i in range(120))]
    path = tmp_path / "big.csv"
    path.write_text("x,y\n" + "".join(f"{x:.3f},{y:.3f}\n" for x, y in pts))
    return path


def test_the_users_span_ratio_wins_over_the_traced_size(big_fin):
    d = build_design(fin=str(big_fin))
    with pytest.raises(DesignError) as e:
        check_loads(d)
    m = re.search(
        r"must be <= ([0-9.]+) \(or choose a stronger servo\.profile; --set fin\.span_ratio=\1 scales the traced fin down\)$",
        str(e.value),
    )
    assert m, str(e.value)
    smaller = build_design(sets=[f"fin.span_ratio={m.group(1)}"], fin=str(big_fin))
    assert smaller.fin.span_ratio == float(m.group(1)) and smaller.fin.shape == "traced"
    check_loads(smaller)
    # the outline is the same shape, scaled: only the size differs
    assert smaller.fin.outline == d.fin.outline
    assert smaller.fin_outline().span_mm == pytest.approx(float(m.group(1)) * d.body.width_mm, abs=0.01)


def test_set_and_fin_naming_the_shape_twice_is_refused_on_the_cli(home, big_fin):
    out = run_cli("design", "new", "--fin", str(big_fin), "--set", "fin.shape=caretta", home=home)
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "--set fin.shape" in out.stderr
    assert not (home / "designs").exists() or not any((home / "designs").iterdir())


# the listed range of cut.gap_mm --------------------------------------------------------------------
def test_the_listed_lower_bound_of_the_part_gap_is_one_the_default_design_accepts():
    from chelonia.fabricate.render import render_files
    from chelonia.model.params import section_fields
    from chelonia.model.spec import CutSpec

    meta = {n: m for n, m, _ in section_fields(CutSpec)}["gap_mm"]
    with pytest.raises(DesignError, match=rf"cut\.gap_mm = 0\.4: must be in \[{meta.lo:g}, 5\]"):
        CrawlerDesign().with_updates({"cut.gap_mm": "0.4"})
    files, summary = render_files(validate(CrawlerDesign().with_updates({"cut.gap_mm": meta.lo})))
    failed = [c for group in summary["checks"].values() for c in group if not c["ok"]]
    assert failed == []


# a background rectangle behind a traced fin ---------------------------------------------------------
def with_shapes(extra: str) -> bytes:
    return TRACED.read_bytes().replace(b'<g\n', extra.encode() + b"\n  <g\n", 1)


@pytest.mark.parametrize(
    "rect",
    [
        '<rect x="0" y="0" width="120" height="100" style="fill:#ffffff" />',  # the page
        '<rect x="10" y="30" width="95" height="50" style="fill:#eeeeee;stroke:none" />',  # around the fin
    ],
)
def test_a_background_rectangle_around_the_fin_is_ignored(tmp_path, rect):
    plain = import_outline(TRACED, root=(20, 60), tip=(96, 66))
    path = tmp_path / "with-background.svg"
    path.write_bytes(with_shapes(rect))
    framed = import_outline(path, root=(20, 60), tip=(96, 66))
    assert framed.points.tolist() == plain.points.tolist()


@pytest.mark.parametrize(
    "rect",
    [
        '<rect x="0" y="0" width="15" height="15" />',  # beside the fin
        '<rect x="30" y="55" width="10" height="5" />',  # inside it
    ],
)
def test_a_rectangle_that_does_not_enclose_the_fin_is_still_a_second_contour(tmp_path, rect):
    path = tmp_path / "two.svg"
    path.write_bytes(with_shapes(rect))
    with pytest.raises(OutlineError, match="2 closed contours"):
        import_outline(path, root=(20, 60), tip=(96, 66))


# BUILD.md: pins, focus, adhesive sides -------------------------------------------------------------
def test_build_sheet_gives_the_pin_length_the_refocus_and_each_adhesive_side_from_the_layers(default_files):
    files, _ = default_files
    text = files["BUILD.md"].decode()
    lam = CrawlerDesign().stack.thickness_mm  # 2 x 1 + 2 x 0.05 + 0.05 = 2.15 mm
    assert lam == pytest.approx(2.15)
    assert "5 mm long in a 3 mm plate, 8 mm in a 6 mm one" in text
    assert "dowel pins of 5 mm diameter, 2 mm longer than the plate is thick" in text
    assert "its top 5.15-8.15 mm above the bed" in text and "Re-focus first" in text
    assert "L2, glue side down (onto L1), backing paper up; L4, glue side up (toward L5), backing paper down" in text


def test_the_pins_and_focus_follow_thicker_boards():
    from chelonia.fabricate.build_steps import pin_height_mm, refocus_text

    thick = CrawlerDesign().with_updates({"stack.rigid_mm": 1.5}).stack  # laminate 3.15 mm
    assert pin_height_mm(thick) == 3.0
    assert "its top 6.15-9.15 mm above the bed" in refocus_text(thick)
    thin = CrawlerDesign().with_updates({"stack.rigid_mm": 0.3}).stack  # laminate 0.75 mm
    assert pin_height_mm(thin) == pytest.approx(0.7)  # 0.5 would leave the top board's pin hole empty
