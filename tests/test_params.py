"""The spec declarations: validation messages, ranges, --set parsing, TOML files."""
import dataclasses
import re

import pytest

from chelonia.design import SECTIONS, CrawlerDesign
from chelonia.model.parameter_docs import parameter_rows
from chelonia.errors import DesignError
from chelonia.model.params import section_fields

NUMERIC = [(s, n, m) for s, cls in SECTIONS.items() for n, m, d in section_fields(cls)
           if isinstance(d, float) and (m.lo is not None or m.hi is not None)]


@pytest.mark.parametrize("section,name,meta", NUMERIC, ids=[f"{s}.{n}" for s, n, _ in NUMERIC])
def test_out_of_range_names_field_value_and_range(section, name, meta):
    bad = (meta.lo - 1.0) if meta.lo is not None else (meta.hi + 1.0)
    with pytest.raises(DesignError) as e:
        CrawlerDesign().with_updates({f"{section}.{name}": str(bad)})
    msg = str(e.value)
    assert msg.startswith(f"{section}.{name} = {bad!r}"), msg
    assert meta.range_text() in msg and "\n" not in msg


def test_every_field_is_declared_with_unit_help_and_range():
    for section, cls in SECTIONS.items():
        declared = {n for n, _, _ in section_fields(cls)}
        assert declared == {f.name for f in dataclasses.fields(cls)}, section
        for name, meta, default in section_fields(cls):
            assert meta.unit and meta.help, f"{section}.{name}"
            if isinstance(default, float):
                assert meta.admits(default), f"default of {section}.{name} outside its own range"


def test_unknown_parameter_suggests_the_close_one():
    with pytest.raises(DesignError, match=r"did you mean body\.width_mm"):
        CrawlerDesign().with_updates({"body.widht_mm": "130"})
    with pytest.raises(DesignError, match="unknown section"):
        CrawlerDesign().with_updates({"bdy.width_mm": "130"})


def test_non_numeric_value_is_refused():
    with pytest.raises(DesignError, match=re.escape("body.width_mm = 'wide'")):
        CrawlerDesign().with_updates({"body.width_mm": "wide"})


def test_choice_field_lists_the_choices():
    with pytest.raises(DesignError, match="one of xl320, ax12a, sg90"):
        CrawlerDesign().with_updates({"servo.profile": "mg996r"})


def test_toml_file_round_trip(tmp_path):
    d = CrawlerDesign().with_updates({"body.width_mm": "140", "fin.shape": "natator"})
    lines = []
    for section, values in d.to_json()["spec"].items():
        lines.append(f"[{section}]")
        for k, v in values.items():
            lines.append(f"{k} = {v!r}".replace("'", '"').replace("(", "[").replace(")", "]"))
    path = tmp_path / "spec.toml"
    path.write_text("\n".join(lines) + "\n")
    assert CrawlerDesign.from_toml(path).tag == d.tag
    partial = tmp_path / "partial.toml"
    partial.write_text('label = "wide body"\n[body]\nwidth_mm = 140\n[fin]\nshape = "natator"\n')
    loaded = CrawlerDesign.from_toml(partial)
    assert loaded.tag == d.tag and loaded.label == "wide body"


def test_toml_errors_are_user_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[body\nwidth_mm = 1")
    with pytest.raises(DesignError, match="not a TOML design file"):
        CrawlerDesign.from_toml(bad)
    with pytest.raises(DesignError, match="no such file"):
        CrawlerDesign.from_toml(tmp_path / "missing.toml")
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("[body]\nwidth_mm = 40\n")
    with pytest.raises(DesignError, match=r"body\.width_mm = 40"):
        CrawlerDesign.from_toml(wrong)


def test_newer_schema_is_refused_with_the_version_needed():
    with pytest.raises(DesignError, match="schema 99"):
        CrawlerDesign.from_json({"schema": 99, "spec": {}})


@pytest.mark.parametrize("text", ["0.4,0.3,0.5,0.2,0.1,0.5", "0.4 0.3 0.5 0.2 0.1 0.5", "0.4, 0.3, 0.5, 0.2, 0.1, 0.5",
                                  "[0.4, 0.3, 0.5, 0.2, 0.1, 0.5]", " [0.4 0.3 0.5 0.2 0.1 0.5] "])
def test_a_list_is_read_with_commas_or_spaces_and_optional_brackets(text):
    d = CrawlerDesign().with_updates({"fin.shape": "family", "fin.family": text})
    assert d.fin.family == (0.4, 0.3, 0.5, 0.2, 0.1, 0.5)


@pytest.mark.parametrize("text", ["0.4;0.3;0.5;0.2;0.1;0.5", "0.4,,0.3,0.5,0.2,0.1", "(0.4, 0.3)", "wide"])
def test_a_list_that_cannot_be_read_is_refused_with_its_form_and_count(text):
    with pytest.raises(DesignError) as e:
        CrawlerDesign().with_updates({"fin.shape": "family", "fin.family": text})
    assert str(e.value) == (f"fin.family = {text!r}: must be 6 numbers separated by commas, each in its range "
                            "([0.25, 0.65], [0.15, 0.65], [0, 1], [0, 1], [-0.3, 0.6], [0.3, 0.7])")


def test_the_parameter_reference_gives_the_form_of_list_fields():
    ranges = {r["parameter"]: r["range"] for r in parameter_rows()}
    assert ranges["fin.family"].startswith("6 numbers separated by commas")
    assert ranges["fin.outline"] == "numbers separated by commas (at most 4000)"
    assert "any value" not in ranges.values()
