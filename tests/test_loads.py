"""The load check: servo torque against the fin it carries at 1/5 of stall, a fin rivet count that
follows the fin's load, and fasteners counted as fasteners."""
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from chelonia.model.body import body_plans
from chelonia.fabricate.build_hardware import fastener_bom
from chelonia.design import CrawlerDesign
from chelonia.errors import DesignError
from chelonia.fabricate.fasteners import FIN_RIVETS, fastenings, to_buy
from chelonia.model.load_check import check_loads, load_report
from chelonia.model.loads import (ALPHA_EDGEWISE_N_CM3, ALPHA_SWEEP_N_CM3, RIVET_FORCE_N, Loads, fin_rivets_needed,
                            prying_tension)
from fins import mount
from fins.sheet import fin_pair_parts


def test_rft_coefficients_are_the_poppy_close_packed_fit():
    # Li, Zhang & Goldman 2013 Table S2, poppy close-packed: C11 -0.039, C01 0.086, C-11 0.018, D10 0.046
    c11, c01, cm11, d10 = -0.039, 0.086, 0.018, 0.046
    b = math.radians(90.0)
    assert ALPHA_SWEEP_N_CM3 == pytest.approx(c11 * math.cos(2 * b) + c01 + cm11 * math.cos(-2 * b) + d10 * math.sin(2 * b))
    assert ALPHA_EDGEWISE_N_CM3 == pytest.approx(c11 + c01 + cm11)
    assert RIVET_FORCE_N == pytest.approx(0.39 / 5 / (4 * 0.006))


def test_default_design_passes_with_margin_and_says_so():
    r = load_report(CrawlerDesign())
    assert r.ok and r.fin_rivets == 2 and r.limit_nm == pytest.approx(0.39 / 5)
    assert 0 < r.loads.base_nm < r.limit_nm and 0 < r.loads.fin_nm < r.limit_nm
    assert [c["name"] for c in r.checks()] == ["base servo load", "fin servo load", "fin rivets",
                                               "fin reaches the ground"]
    assert r.loads.reach_mm > r.loads.depth_mm > 0  # the fin joint's lowest angle digs deeper than neutral


def test_loads_grow_with_the_fin_and_vanish_out_of_the_sand():
    small, big = (load_report(CrawlerDesign().with_updates({"fin.span_ratio": r})).loads for r in ("0.45", "0.6"))
    assert big.base_nm > small.base_nm and big.drag_n > small.drag_n and big.depth_mm > small.depth_mm
    lifted = load_report(CrawlerDesign().with_updates({"arm.fin_neutral_deg": "30", "arm.fin_up_deg": "40"})).loads
    assert lifted.depth_mm == 0 and lifted.drag_n == 0 and lifted.base_nm == 0
    assert lifted.fin_nm > 0  # the fin's weight is still on its servo


def test_a_fin_too_big_for_the_servo_is_refused_with_the_size_it_could_have():
    d = CrawlerDesign().with_updates({"fin.span_ratio": "0.8"})
    with pytest.raises(DesignError, match=r"^fin\.span_ratio = 0\.8: .* base servo, over 1/5 .*; must be <= ") as e:
        check_loads(d)
    bound = float(str(e.value).split("must be <= ")[1].split()[0])
    assert load_report(CrawlerDesign().with_updates({"fin.span_ratio": str(bound)})).ok
    assert not load_report(CrawlerDesign().with_updates({"fin.span_ratio": str(round(bound + 0.02, 3))})).ok
    # the AX-12A carries it
    assert load_report(d.with_updates({"servo.profile": "ax12a", "arm.length_mm": "110"})).ok


def test_a_fin_that_never_reaches_the_ground_is_refused():
    d = CrawlerDesign().with_updates({"fin.shape": "ellipse", "fin.span_ratio": "0.3", "arm.fin_down_deg": "5",
                                      "arm.fin_neutral_deg": "0", "arm.fin_up_deg": "5"})
    assert load_report(d).loads.reach_mm == 0 and not load_report(d).ok
    with pytest.raises(DesignError, match=r"^fin\.span_ratio = 0\.3: the fin does not reach the ground"):
        check_loads(d)
    assert load_report(d.with_updates({"arm.fin_down_deg": "55"})).ok


def test_prying_loads_the_rivet_farthest_from_the_edge():
    f, centre = 2.0, 80.0
    xs = [x for x, _ in mount.rivets(2)]
    edge = xs[-1] + mount.EDGE_X_MM
    arms = [edge - x for x in xs]
    assert prying_tension(f, centre, xs) == pytest.approx(f * (centre - edge) * max(arms) / sum(a * a for a in arms) + f / 2)
    assert prying_tension(f, centre, [x for x, _ in mount.rivets(3)]) < prying_tension(f, centre, xs)


def test_rivet_count_scales_with_the_load():
    def loads(*tensions):
        return Loads(10.0, 1.0, 0.01, 0.01, tensions, 20.0)

    assert fin_rivets_needed(loads(RIVET_FORCE_N * 0.9, 0.1)) == 2
    assert fin_rivets_needed(loads(RIVET_FORCE_N * 1.1, RIVET_FORCE_N * 0.9)) == 3
    assert fin_rivets_needed(loads(RIVET_FORCE_N * 3, RIVET_FORCE_N * 1.5)) is None
    # a 156 mm fin (span ratio 1.2) was once accepted on two collinear rivets: now its load is refused
    with pytest.raises(DesignError, match=r"^fin\.span_ratio = 1\.2"):
        check_loads(CrawlerDesign().with_updates({"fin.span_ratio": "1.2"}))


def test_fasteners_are_counted_once_each():
    d = CrawlerDesign()
    fs = fastenings(d, 2)
    need, buy = to_buy(fs)["OLLO rivet"]
    # 16 case rivets + 4 arm + 4 fin-mount + 4 fin + 4 tray = 32 in the laminate, 16 horn rivets (4 per horn)
    assert sum(f.count for f in fs if "stock horns" not in f.where) == 32
    assert next(f.count for f in fs if "stock horns" in f.where) == 16
    assert need == 48 and buy == math.ceil(48 * 1.1)
    assert sum(f.count for f in fastenings(d, 3)) == sum(f.count for f in fs) + 2
    assert "buy 53 x OLLO rivet" in fastener_bom(d, load_report(d))[-1]


# every kind of hole the laminate has, and the fastenings through it; a new kind (a rivet for a fold
# lock, say) fails here until it is counted. The index hole takes the horn's pin, the tie hole cord.
HOLE_FASTENINGS = {"base-servo hole": "servo cases", "fin-servo hole": "servo cases", "link rivet hole": "base and fin horns",
                   "bay rivet hole": "payload tray", "fin rivet hole": FIN_RIVETS, "link index hole": None,
                   "tie hole": None}


@pytest.mark.parametrize("sets,n", [({}, 2), ({"servo.profile": "ax12a", "arm.length_mm": "110"}, 3),
                                    ({"payload.bay_width_mm": "20"}, 2)])
def test_every_fastener_hole_of_the_laminate_is_counted(sets, n):
    d = CrawlerDesign().with_updates(sets)
    fs = fastenings(d, n)
    holes: dict[str, int] = {}
    for c in (c for p in body_plans(d) for c in p.circles):
        holes[c.role] = holes.get(c.role, 0) + 1
    assert set(holes) <= set(HOLE_FASTENINGS), set(holes) - set(HOLE_FASTENINGS)

    def counted(words: str) -> int:
        return sum(f.count for f in fs if words in f.where)

    assert holes["base-servo hole"] + holes["fin-servo hole"] == counted("servo cases")
    assert holes["link rivet hole"] == counted("to the base horns") + counted("to the fin horns")  # one a hole
    assert holes.get("bay rivet hole", 0) == counted("payload tray")
    fins = fin_pair_parts(d.fin_outline(), d.stack_model(), "A", n)
    assert sum(c.role == "fin rivet hole" for p in fins for c in p.circles) == counted(FIN_RIVETS) == 2 * n


@settings(max_examples=6, derandomize=True, deadline=None)
@given(span=st.floats(0.35, 0.65), shallow=st.floats(-30.0, 0.0), deeper_by=st.floats(2.0, 15.0))
def test_a_deeper_stroke_never_asks_less_of_the_servos(span, shallow, deeper_by):
    base = CrawlerDesign().with_updates({"fin.span_ratio": f"{span:.3f}"})
    a, b = (load_report(base.with_updates({"arm.fin_neutral_deg": f"{q:.2f}"})).loads
            for q in (shallow, shallow - deeper_by))
    assert b.depth_mm >= a.depth_mm and b.base_nm >= a.base_nm and b.drag_n >= a.drag_n
