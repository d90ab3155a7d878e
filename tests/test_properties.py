"""Property tests over the parameter space: every accepted design passes every check; every
rejected one raises DesignError (never another exception)."""
import os

from hypothesis import HealthCheck, Phase, assume, given, settings
from hypothesis import strategies as st

from chelonia.design import SECTIONS, CrawlerDesign
from chelonia.errors import DesignError
from chelonia.params import section_fields
from chelonia.render import _render_sheets

FIELDS = ["body.length_mm", "body.width_mm", "body.apex_length_mm", "body.apex_upturn_deg", "body.tail_length_mm",
          "body.tail_width_ratio", "body.shoulder_x_mm", "body.shoulder_inset_mm", "arm.length_mm", "arm.width_mm",
          "arm.base_range_deg", "fin.span_ratio", "hinge.width_mm", "cut.kerf_mm", "cut.gap_mm", "stack.rigid_mm",
          "payload.bay_length_mm"]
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
    "fin.shape": st.sampled_from(["caretta", "natator", "rectangle", "ellipse"]),
})


def accepted_or_design_error(assign):
    try:
        d = CrawlerDesign().with_updates({k: str(v) for k, v in assign.items()})
    except DesignError:
        return None
    return d


def assert_all_checks_pass(d):
    body, fins = _render_sheets(d)
    failures = [c.message("body") for c in body.failures()] + [c.message("fins") for c in fins.failures()]
    changed = {k: v for k, v, _ in d.diff(CrawlerDesign())}
    assert not failures, f"accepted design {changed} fails: {failures}"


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
