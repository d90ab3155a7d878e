"""compare groups runs by everything that makes them comparable, counts only complete evaluations,
once per run, and refuses only when nothing is comparable; evaluations are seeded from content."""
import html
import json
import re

import numpy as np
import pytest

import chelonia
from chelonia.present import outcomes
from chelonia.present.comparison import RunData, one_per_seed, resolve
from chelonia.errors import UserError
from chelonia.store.ledger import Ledger
from chelonia.jobs.evaluations import evaluate
from chelonia.present.report import markdown
from tests.conftest import run_cli

TINY = {"iterations": 2, "rollouts": 4}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """One design with runs of two budgets, two GrouPS modes and two seeds; an evaluated run."""
    home = tmp_path_factory.mktemp("study")
    d = chelonia.design(home=home)
    two = chelonia.learn(d, sessions=2, home=home, **TINY)
    three = chelonia.learn(d, iterations=3, rollouts=4, home=home)
    release = chelonia.learn(d, config={"mode": "release"}, home=home, **TINY)
    chelonia.evaluate([two[0], three[0]], env="sim:desert", home=home)  # runs of 2 and of 3 iterations
    return home, d, two, three, release


def test_runs_of_different_budgets_modes_are_different_groups_not_one_average(study):
    home, d, two, three, release = study
    report = chelonia.compare([d], out=home / "r" / "index.html", home=home)  # matplotlib crashed here before
    groups = {(g["iterations"], g["config"]["mode"]): g for g in report["groups"]}
    assert set(groups) == {(2, "consistent"), (3, "consistent"), (2, "release")}
    assert groups[(2, "consistent")]["sessions"] == 2 and groups[(2, "consistent")]["runs"] == [r["id"] for r in two]
    assert groups[(3, "consistent")]["sessions"] == 1 and groups[(2, "release")]["sessions"] == 1
    assert groups[(3, "consistent")]["transfer_sim:desert_n"] == 1 and groups[(2, "consistent")]["transfer_sim:desert_n"] == 1
    with Ledger(home) as ledger:
        c = resolve(ledger, [d.tag])
    labels = [c.label(g) for g in c.groups]
    assert len(set(labels)) == 3 and any("mode=release" in s for s in labels) and any("3 × 5 rollouts" in s for s in labels)


def test_only_complete_evaluations_count_once_per_run(study):
    home, d, two, three, _ = study
    rid = three[0]["id"]
    with Ledger(home) as ledger:
        complete = resolve(ledger, [rid]).groups[0].runs[0].transfer["sim:desert"]
        evaluate(ledger, rid, "sim:desert")  # evaluated twice: still one run
        ledger.add_evaluation("killed", rid, "sim:desert", 1)  # killed after one of three results
        ledger.add_eval_result("killed", 0, 0, 1000.0, True, None, {})
        c = resolve(ledger, [rid])
    (g,) = c.groups
    assert len(g.runs) == 1 and g.runs[0].transfer["sim:desert"] == complete
    assert g.transfer_matrix("sim:desert").shape == (1, 3)
    assert all(v is not None and v < 1000 for v in complete)


def test_a_run_named_twice_counts_once(study):
    home, d, two, *_ = study
    with Ledger(home) as ledger:
        c = resolve(ledger, [d.tag, two[0]["id"], two[0]["id"][:-2]])
    assert sum(len(g.runs) for g in c.groups) == 4  # two + three + consistent


def test_nothing_comparable_is_refused_with_one_line(tmp_path):
    home = tmp_path / "h"
    d = chelonia.design(home=home)
    out = run_cli("compare", d.tag, home=home)
    lines = [l for l in out.stderr.splitlines() if l.strip()]
    assert out.returncode == 2 and len(lines) == 1 and "nothing to compare" in lines[0], out.stderr
    assert not (home / "reports").exists()
    b = chelonia.design(fin="ellipse", home=home)  # two designs: their geometry is comparable
    shown = chelonia.compare([d, b], out=tmp_path / "r" / "index.html", home=home)
    assert shown["groups"] == [] and "geometry only" in shown["notes"][0]
    assert "fin sheet of " + b.tag in shown["report"].read_text()


def test_evaluations_are_seeded_from_content_not_from_the_run_id(tmp_path):
    """Two runs with the same design, env, algorithm, config, budget and seed have different ids and
    identical evaluations (the desert draws its ground from the seed)."""
    home = tmp_path / "h"
    d = chelonia.design(home=home)
    a, b = (chelonia.learn(d, env="sim:poppy", seed=3, home=home, **TINY)[0] for _ in range(2))
    assert a["id"] != b["id"] and a["mean_rewards"] == b["mean_rewards"]
    ea, eb = chelonia.evaluate([a, b], env="sim:desert", home=home)
    assert [i["rewards"] for i in ea["iterations"]] == [i["rewards"] for i in eb["iterations"]]
    other = chelonia.learn(d, env="sim:poppy", seed=4, home=home, **TINY)[0]
    (eo,) = chelonia.evaluate(other, env="sim:desert", home=home)
    assert [i["rewards"] for i in eo["iterations"]] != [i["rewards"] for i in ea["iterations"]]


def test_compare_json_names_the_groups_configuration(study):
    home, d, *_ = study
    out = json.loads(run_cli("compare", d.tag, "--out", str(home / "c" / "index.html"), "--json", home=home,
                             check=True).stdout)
    assert len(out["groups"]) == 3 and all("config" in g and "rollouts" in g for g in out["groups"])
    with Ledger(home) as ledger:
        md = markdown(resolve(ledger, [d.tag]))
    assert "mode=consistent" in md and "2 × 5 rollouts" in md and "3 × 5 rollouts" in md


def test_ambiguous_or_unknown_prefix_is_one_line(study):
    home, *_ = study
    with Ledger(home) as ledger:
        with pytest.raises(UserError, match="neither"):
            resolve(ledger, ["zzzz%"])


def test_a_label_with_markup_math_and_table_pipes_is_shown_as_written(tmp_path):
    """compare draws the label as text (matplotlib's mathtext raised on `$\\undefined$`), and the markdown
    summary and BUILD.md escape it, so it adds no emphasis, table column, math or HTML."""
    home = tmp_path / "h"
    label = r"[/] fin *A* | $\undefined$ <b>_x"
    d = chelonia.design(fin="rectangle", label=label, home=home)
    chelonia.learn(d, home=home, **TINY)
    shown = chelonia.compare([d], out=tmp_path / "r" / "index.html", home=home)
    assert html.escape(label) in shown["report"].read_text()
    escaped = r"\[/\] fin \*A\* \| \$\\undefined\$ \<b\>\_x"
    with Ledger(home) as ledger:
        row = markdown(resolve(ledger, [d.tag])).splitlines()[2]
    assert row.startswith(f"| {escaped} (B) `{d.tag}` |")
    assert len(re.findall(r"(?<!\\)\|", row)) == 10  # the nine columns' borders, none from the label
    build = (home / "designs" / d.tag / "BUILD.md").read_text()
    assert f"Label: {escaped}\n" in build


def test_a_repeated_seed_counts_once_and_the_repeat_is_named(tmp_path):
    """Two runs of seed 0 are one experiment: the group has two sessions (seeds 0 and 1), not three, and
    the ranking's interval is over those two; compare says which run it left out."""
    home = tmp_path / "h"
    d = chelonia.design(home=home)
    first, again = (chelonia.learn(d, home=home, **TINY)[0] for _ in range(2))
    other = chelonia.learn(d, seed=1, home=home, **TINY)[0]
    shown = json.loads(run_cli("compare", d.tag, "--json", home=home, check=True).stdout)
    (g,) = shown["groups"]
    assert g["sessions"] == 2 and g["runs"] == [first["id"], other["id"]] and g["repeats_left_out"] == [again["id"]]
    assert any(n.startswith("1 run left out") and again["id"] in n for n in shown["notes"])
    with Ledger(home) as ledger:
        c = resolve(ledger, [d.tag, again["id"]])
    (cell,) = [r["cell"] for r in outcomes.ranking(c)["sim:poppy"]]
    assert cell.n == 2 and cell.ci is not None
    assert "1 run left out" in markdown(c)


def test_of_a_repeated_seed_the_first_finished_run_is_kept():
    def run(rid, seed, status):
        return RunData({"id": rid, "seed": seed, "status": status}, [1.0], [[]], [{}], np.zeros((1, 4)))
    runs = [run("a", 0, "interrupted"), run("b", 1, "finished"), run("c", 0, "finished"), run("d", 0, "finished"),
            run("e", 2, "interrupted"), run("f", 2, "interrupted")]
    kept, left_out = one_per_seed(runs)
    assert [r.id for r in kept] == ["b", "c", "e"] and [r.id for r in left_out] == ["a", "d", "f"]
