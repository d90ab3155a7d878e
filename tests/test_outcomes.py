"""The study's outcome tables (chelonia/present/outcomes.py) on comparisons whose numbers are known, and the
simulator's model version recorded with every run: a run of another model is neither resumed nor
evaluated, and compare keeps it apart."""
import json
import sqlite3

import numpy as np
import pytest
from scipy import stats

from chelonia.present import outcomes
from chelonia.present.comparison import Comparison, Group, RunData, resolve
from chelonia.design import CrawlerDesign
from chelonia.store.ledger import Ledger
from learning.sim.crawler import SIM_VERSION
from tests.conftest import run_cli


def _run(i, last, transfer=None):
    return RunData({"id": f"r{i}", "seed": i, "status": "finished"}, [last - 1.0, last], [np.zeros((4, 10))] * 2,
                   [{}, {}], np.full((2, 4), 0.1), transfer or {})


def study() -> tuple[Comparison, str, str]:
    """Fin A: poppy sessions ending at 1, 2, 3 (each executed in the desert at 0.1 x), desert sessions at 0.4
    and 0.6 (on poppy at 1.5); fin B: poppy only, at 9, 10, 11."""
    a, b = CrawlerDesign(), CrawlerDesign().with_fin("natator")
    poppy_a = Group(a.tag, "sim:poppy", "groups", {}, 2, 20, SIM_VERSION,
                    [_run(i, v, {"sim:desert": [None, 0.1 * v]}) for i, v in enumerate([1.0, 2.0, 3.0])])
    desert_a = Group(a.tag, "sim:desert", "groups", {}, 2, 20, SIM_VERSION,
                     [_run(10 + i, v, {"sim:poppy": [None, 1.5]}) for i, v in enumerate([0.4, 0.6])])
    poppy_b = Group(b.tag, "sim:poppy", "groups", {}, 2, 20, SIM_VERSION,
                    [_run(20 + i, v) for i, v in enumerate([9.0, 10.0, 11.0])])
    return Comparison({a.tag: a, b.tag: b}, [desert_a, poppy_a, poppy_b], []), a.tag, b.tag


def test_fins_are_ranked_per_medium_with_student_t_intervals():
    c, a, b = study()
    ranked = outcomes.ranking(c)
    assert list(ranked) == ["sim:desert", "sim:poppy"]
    poppy = ranked["sim:poppy"]
    assert [r["design"] for r in poppy] == [b, a] and [r["rank"] for r in poppy] == [1, 2]
    half = stats.t.ppf(0.975, 2) * 1.0 / np.sqrt(3)  # sd 1 over 3 sessions
    assert poppy[0]["cell"].mean == pytest.approx(10.0) and poppy[0]["cell"].ci == pytest.approx(half)
    assert poppy[1]["cell"].mean == pytest.approx(2.0) and poppy[1]["cell"].n == 3
    assert poppy[0]["overlaps_next"] is False  # 10 - 2.48 > 2 + 2.48
    assert [r["design"] for r in ranked["sim:desert"]] == [a]


def test_overlapping_intervals_are_flagged():
    c, a, b = study()
    c.groups[2].runs = [_run(20 + i, v) for i, v in enumerate([1.5, 3.0, 4.5])]  # mean 3, overlaps 2 +- 2.48
    assert outcomes.ranking(c)["sim:poppy"][0]["overlaps_next"] is True


def test_the_transfer_matrix_has_learned_on_rows_and_executed_on_columns():
    c, a, b = study()
    envs, rows = outcomes.transfer(c)
    assert envs == ["sim:desert", "sim:poppy"]
    assert [(r["design"], r["learned_on"]) for r in rows] == [(a, "sim:desert"), (a, "sim:poppy")]  # B: one medium
    desert, poppy = rows
    assert desert["cells"]["sim:desert"].mean == pytest.approx(0.5) and desert["cells"]["sim:poppy"].mean == 1.5
    assert poppy["cells"]["sim:poppy"].mean == pytest.approx(2.0)
    assert poppy["cells"]["sim:desert"].mean == pytest.approx(0.2) and poppy["cells"]["sim:desert"].n == 3
    text = outcomes.markdown(c)
    assert "**Fins ranked on sim:poppy**" in text and "**Transfer matrix**" in text
    assert f"`{b}` | 10.00 ± {stats.t.ppf(0.975, 2) / np.sqrt(3):.2f} (n=3)" in text
    data = outcomes.as_dict(c)
    assert data["transfer"]["rows"][1]["cells"]["sim:desert"] == {"mean": 0.2, "ci95": pytest.approx(0.248, abs=1e-3),
                                                                  "n": 3}


def test_the_transfer_of_a_session_is_its_last_iterations_policy():
    c, a, b = study()
    c.groups[1].runs[0].transfer["sim:desert"] = [9.0, None]  # only the first iteration executed: not counted
    _, rows = outcomes.transfer(c)
    assert rows[1]["cells"]["sim:desert"].n == 2


@pytest.fixture(scope="module")
def model_home(tmp_path_factory):
    """A ledger with one finished run whose row is then marked as learned by simulator model 1."""
    home = tmp_path_factory.mktemp("model")
    tag = json.loads(run_cli("design", "new", "--json", home=home, check=True).stdout)["tag"]
    runs = json.loads(run_cli("learn", tag, "--iterations", "2", "--rollouts", "4", "--json", home=home,
                              check=True).stdout)["runs"]
    unfinished = json.loads(run_cli("learn", tag, "--iterations", "1", "--rollouts", "4", "--seed", "5", "--json",
                                    home=home, check=True).stdout)["runs"]
    return home, tag, runs[0]["id"], unfinished[0]["id"]


def test_every_run_records_its_simulator_model(model_home):
    home, tag, rid, _ = model_home
    with Ledger(home) as ledger:
        assert ledger.run(rid)["sim_version"] == SIM_VERSION
        listed = json.loads(run_cli("runs", "--json", home=home, check=True).stdout)
        assert {r["sim_version"] for r in listed} == {SIM_VERSION}
        ev = run_cli("eval", rid, "--env", "sim:desert", "--json", home=home, check=True)
        assert json.loads(ev.stdout)["eval"] and ledger.evaluations(rid)[-1]["sim_version"] == SIM_VERSION


def test_a_run_of_another_model_is_not_resumed_or_evaluated_and_compare_keeps_it_apart(model_home):
    home, tag, rid, other = model_home
    db = sqlite3.connect(home / "chelonia.sqlite")
    with db:
        db.execute("UPDATE runs SET sim_version=NULL, status='interrupted' WHERE id=?", (other,))  # as an old ledger
    db.close()
    before = sqlite3.connect(home / "chelonia.sqlite").execute("SELECT COUNT(*) FROM evaluations").fetchone()[0]
    for args, doing in ((["eval", other, "--env", "sim:desert"], "evaluating it"),
                        (["learn", "--resume", other], "resuming it")):
        out = run_cli(*args, home=home)
        assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr
        assert f"simulator model 1; this chelonia simulates model {SIM_VERSION}, so {doing}" in out.stderr
    assert sqlite3.connect(home / "chelonia.sqlite").execute("SELECT COUNT(*) FROM evaluations").fetchone()[0] == before
    with Ledger(home) as ledger:
        c = resolve(ledger, [tag])
    assert sorted(g.sim_version for g in c.groups) == ["1", SIM_VERSION]
    assert any("sim=1" in c.label(g) for g in c.groups)


def test_the_learner_is_named_only_when_groups_differ_by_more_than_the_medium():
    c, a, b = study()
    assert "| learner |" not in outcomes.markdown(c) and "with groups" not in outcomes.markdown(c)
    c.groups[2].algo = "power"
    text = outcomes.markdown(c)
    assert "**Fins ranked on sim:poppy with power**" in text and "**Fins ranked on sim:poppy with groups**" in text
    power = text.split("with power**")[1].split("**")[0]
    assert f"| 1 | natator (C) `{b}` | 10.00" in power


def test_two_budgets_of_one_fin_are_two_rankings_not_two_places_in_one():
    c, a, b = study()
    longer = Group(a, "sim:poppy", "groups", {}, 4, 20, SIM_VERSION, [_run(30 + i, v) for i, v in enumerate([5.0, 6.0])])
    c.groups.append(longer)
    poppy = outcomes.ranking(c)["sim:poppy"]
    by_learner = {}
    for r in poppy:
        by_learner.setdefault(r["learner"], []).append(r)
    assert set(by_learner) == {"budget=2 × 21 rollouts", "budget=4 × 21 rollouts"}
    assert [(r["design"], r["rank"]) for r in by_learner["budget=2 × 21 rollouts"]] == [(b, 1), (a, 2)]
    assert [(r["design"], r["rank"]) for r in by_learner["budget=4 × 21 rollouts"]] == [(a, 1)]
    titles = [title for title, _, _ in outcomes.tables(c)]
    assert "Fins ranked on sim:poppy with budget=2 × 21 rollouts" in titles
    assert "Fins ranked on sim:poppy with budget=4 × 21 rollouts" in titles
