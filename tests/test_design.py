"""Design spec, tags and the cross-field rules."""
import json

import pytest

from chelonia.design import CrawlerDesign
from chelonia.errors import DesignError
from chelonia.model.validate import validate
from chelonia.model.morphology import morphology_of

DEFAULT_TAG = "5254b11c39b6"  # the default design; changes only with the spec or its defaults


def test_default_tag_is_stable():
    assert CrawlerDesign().tag == DEFAULT_TAG


def test_tag_ignores_label_and_parent_and_float_noise():
    a = CrawlerDesign()
    b = CrawlerDesign().with_label("my turtle", "abcdef123456")
    c = CrawlerDesign().with_updates({"body.width_mm": "130.0000001"})
    assert a.tag == b.tag == c.tag
    assert CrawlerDesign().with_updates({"body.width_mm": "130.001"}).tag != a.tag


def test_canonical_form_is_sorted_json_without_label():
    d = CrawlerDesign().with_label("x")
    text = d.canonical()
    data = json.loads(text)
    assert list(data) == sorted(data) and "label" not in text and "parent" not in data
    assert json.dumps(data, sort_keys=True, separators=(",", ":")) == text


def test_json_round_trip_keeps_tag_label_parent():
    d = CrawlerDesign().with_updates({"fin.shape": "ellipse"}).with_label("e", "0123456789ab")
    back = CrawlerDesign.from_json(json.loads(json.dumps(d.to_json())))
    assert (back.tag, back.label, back.parent) == (d.tag, "e", "0123456789ab")


def test_only_fin_changes_keep_the_body_tag():
    a, b = CrawlerDesign(), CrawlerDesign().with_fin("rectangle")
    assert a.tag != b.tag and a.body_tag == b.body_tag
    assert CrawlerDesign().with_updates({"body.width_mm": "140"}).body_tag != a.body_tag


def test_diff_lists_changed_parameters():
    a = CrawlerDesign()
    b = a.with_updates({"body.width_mm": "140", "fin.shape": "natator"})
    assert a.diff(b) == [("body.width_mm", 130.0, 140.0), ("fin.shape", "caretta", "natator")]


@pytest.mark.parametrize("sets,field", [
    ({"hinge.width_mm": "0.2", "cut.kerf_mm": "0.1"}, "hinge.width_mm"),  # hinge narrower than 2 kerf
    ({"arm.length_mm": "30"}, "arm.length_mm"),  # the limb hits the body
    ({"body.width_mm": "82"}, "body.width_mm"),  # too small for two servos
    ({"fin.span_ratio": "0.25"}, "fin.span_ratio"),  # fin too short for its mount
    ({"stack.rigid_mm": "2.0", "hinge.width_mm": "3"}, "stack.rigid_mm"),  # too thick for the rivets
    ({"payload.bay_length_mm": "140"}, "payload.bay_length_mm"),  # bay does not fit
    ({"body.tail_length_mm": "150"}, "body.tail_length_mm"),  # no plate left
    ({"cut.margin_mm": "8", "cut.jig_hole_mm": "6"}, "cut.margin_mm"),  # no room for jig holes
])
def test_inconsistent_parameters_name_the_field(sets, field):
    with pytest.raises(DesignError) as e:
        validate(CrawlerDesign().with_updates(sets))
    assert str(e.value).startswith(field), str(e.value)
    assert "must be" in str(e.value) or "too small" in str(e.value)


@pytest.mark.parametrize("sets,field", [
    ({"hinge.width_mm": "0.2", "cut.kerf_mm": "0.1"}, "hinge.width_mm"),
    ({"fin.span_ratio": "0.25"}, "fin.span_ratio"),
    ({"stack.rigid_mm": "2.0", "hinge.width_mm": "3"}, "stack.rigid_mm"),
    ({"body.tail_length_mm": "150"}, "body.tail_length_mm"),
    ({"cut.margin_mm": "8", "cut.jig_hole_mm": "6"}, "cut.margin_mm"),
    ({"servo.supply_v": "12"}, "servo.supply_v"),
])
def test_rules_that_need_no_geometry_refuse_the_design_on_construction(sets, field):
    with pytest.raises(DesignError, match=f"^{field} = "):
        CrawlerDesign().with_updates(sets)


@pytest.mark.parametrize("sets", [{"arm.length_mm": "30"}, {"body.width_mm": "82"}, {"payload.bay_length_mm": "140"}])
def test_rules_that_need_geometry_are_checked_by_validate_not_by_the_constructor(sets):
    d = CrawlerDesign().with_updates(sets)  # cheap: no plan geometry
    with pytest.raises(DesignError):
        validate(d)
    with pytest.raises(DesignError):
        validate(d.with_label("relabelled"))  # the same geometry fails the same way


def test_validate_returns_the_design_it_was_given_with_its_own_label():
    a, b = CrawlerDesign(label="a"), CrawlerDesign(label="b")
    assert validate(a) is a and validate(b) is b


def test_a_wider_hinge_gap_gets_a_taller_front_wall_that_keeps_the_fin_servo_holes_whole():
    from shapely.geometry import Point

    from chelonia.model.arm import arm_geometry
    from chelonia.model.body import arm_plan

    walls = []
    for width in ("1.5", "5", "6"):
        d = CrawlerDesign().with_updates({"hinge.width_mm": width})
        plan, g = arm_plan(d, "left"), arm_geometry(d)
        front = next(h for h in plan.hinges if h.label == "front wall")
        for c in (c for c in plan.circles if c.role == "fin-servo hole"):
            assert front.strip().distance(Point(c.x, c.y)) >= c.d / 2.0 + d.hinge.min_ligament_mm - 1e-9
        walls.append(g.wall_mm)
    assert walls[0] == 24.0 < walls[1] < walls[2]  # the XL-320's case width, then what the holes need


def test_collision_message_gives_the_shortest_working_arm():
    with pytest.raises(DesignError) as e:
        validate(CrawlerDesign().with_updates({"arm.length_mm": "30"}))
    need = float(str(e.value).split(">= ")[1].split(" mm")[0])
    validate(CrawlerDesign().with_updates({"arm.length_mm": str(need)}))  # accepted
    with pytest.raises(DesignError):
        validate(CrawlerDesign().with_updates({"arm.length_mm": str(need - 1)}))


def test_every_servo_profile_gives_a_design():
    for profile, arm, plate in (("xl320", 60, 3), ("ax12a", 110, 3), ("sg90", 60, 4.3)):
        d = CrawlerDesign().with_updates(
            {"servo.profile": profile, "arm.length_mm": str(arm), "servo.horn_plate_mm": str(plate)}
        )
        m = morphology_of(d)  # weighed with its horns as printed, so the sg90's needs its thicker plate
        assert m.mass_kg > 0
    with pytest.raises(DesignError, match=r"^servo\.horn_plate_mm = 3: must be >= 4\.30 mm for the sg90"):
        morphology_of(CrawlerDesign().with_updates({"servo.profile": "sg90", "arm.length_mm": "60"}))


@pytest.mark.parametrize("rigid,flexible", [("1.68", "0.05"), ("1.6751", "0.05"), ("1.66", "0.1"), ("2.0", "0.0371")])
def test_the_rivet_grip_limit_shown_is_allowed_and_below_the_refused_value(rigid, flexible):
    with pytest.raises(DesignError, match=r"^stack\.rigid_mm = .*must be <= ") as e:
        CrawlerDesign().with_updates({"stack.flexible_mm": flexible, "stack.rigid_mm": rigid})
    shown = str(e.value).split("must be <= ")[1].split()[0]
    assert float(shown) < float(rigid), str(e.value)
    CrawlerDesign().with_updates({"stack.flexible_mm": flexible, "stack.rigid_mm": shown})  # the limit itself is allowed
