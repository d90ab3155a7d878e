"""Co-design end to end: a small study through the command line, its candidates real designs (claws and
scallops among the choices) with real runs and their secondary objectives; kill -9 mid-study and --resume
ends bit-identical to an uninterrupted study; infeasible candidates recorded with the check's message
and no runs; the report with fins A-D and the winner on fresh seeds; bad input refused with one line and
nothing written."""
import io
import json
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from optuna.distributions import IntDistribution

from chelonia.jobs import codesign
from chelonia.store import studies
from chelonia.errors import CheckError
from chelonia.store.ledger import SCHEMA, Ledger
from chelonia.jobs.secondaries import pareto_front
from chelonia.store.studies import Candidate
from tests.conftest import ROOT, run_cli
from tests.inprocess import run_here

# seed 6 proposes a fin asking too much of the base servo (the load check), then two feasible ones with
# claws and scallops, the last by TPE from the scores before it
SMALL = ["--budget", "3", "--sessions", "1", "--iterations", "4", "--rollouts", "4", "--seed", "6",
         "--vary", "fin.span_ratio=0.4:0.9", "--pareto", "mass,laser,torque"]
ROLLOUTS_PER_CANDIDATE = 4 * (4 + 1)


@pytest.fixture
def start(design_home, tmp_path):
    """A fresh copy of the home holding the default design, and the design's tag."""
    source, tag = design_home

    def copy(name: str = "home"):
        target = tmp_path / name
        shutil.copytree(source, target)
        return target

    return copy, tag


def here_json(home, *args):
    code, out, err = run_here(*args, "--json", home=home)
    assert code == 0, err
    return json.loads(out)


def rows(home, table: str) -> int:
    with sqlite3.connect(home / "chelonia.sqlite") as db:
        return db.execute(f"SELECT count(*) FROM {table}").fetchone()[0]


def essence(study: dict) -> list[tuple]:
    """What must be the same in two studies with the same seed (ids and times aside)."""
    return [(c["n"], c["params"], c["tag"], c["parent"], c["score"], c["stderr"], c["reason"], c["scores"],
             c["secondary"]) for c in study["candidates"]]


def final_stall_share(home, run_id: str) -> float:
    """The peak joint torque over the stall torque of the run's last mean-policy trial, from the ledger."""
    with sqlite3.connect(home / "chelonia.sqlite") as db:
        (info,) = db.execute("SELECT info FROM rollouts WHERE run=? AND kind='mean' AND valid=1 "
                             "ORDER BY k DESC, attempt DESC LIMIT 1", (run_id,)).fetchone()
    return json.loads(info)["stall_share"]


def non_dominated(cands: list[dict]) -> list[int]:
    """The candidates no other is at least as good as in the score (higher) and the three secondaries
    (lower) and better in one: the Pareto front by its definition."""
    def key(c):
        return (-c["score"], c["secondary"]["mass"], c["secondary"]["laser"], c["secondary"]["torque"])

    return [c["n"] for c in cands if not any(
        all(a <= b for a, b in zip(key(o), key(c))) and key(o) != key(c) for o in cands)]


def rollout_count(home) -> int:
    try:
        with sqlite3.connect(home / "chelonia.sqlite", timeout=5) as db:
            return db.execute("SELECT count(*) FROM rollouts").fetchone()[0]
    except sqlite3.OperationalError:
        return 0


def test_a_small_study_end_to_end_kill_9_and_resume_is_bit_identical(start):
    copy, tag = start
    fresh_home = copy("fresh")
    proc = run_cli("codesign", tag, *SMALL, "--json", home=fresh_home, check=True)
    assert proc.stderr == ""
    fresh = json.loads(proc.stdout)
    assert fresh["status"] == "finished" and len(fresh["candidates"]) == 3
    feasible = [c for c in fresh["candidates"] if c["score"] is not None]
    infeasible = [c for c in fresh["candidates"] if c["score"] is None]
    assert [c["n"] for c in infeasible] == [0]
    assert "stall torque" in infeasible[0]["reason"] and infeasible[0]["runs"] == [] and infeasible[0]["tag"] is None
    assert infeasible[0]["secondary"] == {}
    designs = {d["tag"]: d for d in here_json(fresh_home, "design", "list")}
    runs = {r["id"]: r for r in here_json(fresh_home, "runs")}
    searched = {rid for c in fresh["candidates"] for rid in c["runs"]}
    assert len(searched) == 2  # one session of each feasible candidate; none of the infeasible one
    # every study ends with the winner learned again on a fresh seed (the score it prints) and fins A-D
    assert fresh["fresh"]["seeds"] == [7] and fresh["fresh"]["n"] == fresh["best"]["n"]
    (again_rid,) = fresh["fresh"]["runs"]
    assert runs[again_rid]["seed"] == 7 and fresh["fresh"]["fresh"] == runs[again_rid]["mean_rewards"][-1]
    assert [b["fin"][0] for b in fresh["baseline"]] == ["A", "B", "C", "D"] and "fresh seeds" in fresh["verdict"]
    assert set(runs) == searched | {again_rid} | {rid for b in fresh["baseline"] for rid in b["runs"]}
    for c in feasible:
        assert designs[c["tag"]]["parent"] == c["parent"] and c["parent"] in designs
        (rid,) = c["runs"]
        assert runs[rid]["tag"] == c["tag"] and runs[rid]["status"] == "finished"
        assert c["score"] == runs[rid]["mean_rewards"][-1] and c["stderr"] is None  # one session: no error
        shown = here_json(fresh_home, "design", "show", c["tag"])
        fin = shown["spec"]["fin"]
        # the counts reach the design (a 0 is left out of the spec, as for designs made before the fields)
        assert (fin.get("claws", 0), fin.get("scallops", 0)) == (c["params"]["fin.claws"], c["params"]["fin.scallops"])
        meta = json.loads((fresh_home / "designs" / c["tag"] / "design.json").read_text())
        assert c["secondary"]["mass"] == shown["mass"]["total_g"]
        assert c["secondary"]["laser"] == pytest.approx(meta["cut_time_s"] / 60, abs=1e-3)
        assert c["secondary"]["torque"] == final_stall_share(fresh_home, rid)
    assert any(c["params"]["fin.claws"] or c["params"]["fin.scallops"] for c in feasible)
    assert feasible[0]["parent"] == tag and feasible[1]["parent"] == feasible[0]["tag"]  # the best before it
    assert fresh["best"]["n"] == max(feasible, key=lambda c: c["score"])["n"]
    assert fresh["pareto"] == {"objectives": ["score", "mass", "laser", "torque"], "front": non_dominated(feasible)}

    home = copy("killed")
    proc = subprocess.Popen([sys.executable, "-m", "chelonia", "--home", str(home), "codesign", tag, *SMALL, "--json"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while rollout_count(home) < ROLLOUTS_PER_CANDIDATE + 3 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    (listed,) = here_json(home, "studies")
    assert listed["status"] == "interrupted" and listed["done"] == 2  # the third was learning
    resumed = here_json(home, "codesign", "--resume", listed["study"])
    assert essence(resumed) == essence(fresh)
    assert here_json(home, "studies", listed["study"])["status"] == "finished"
    again = here_json(home, "codesign", "--resume", listed["study"])  # nothing left to do
    assert essence(again) == essence(fresh)
    # the Optuna mirror of the killed and resumed study holds what the uninterrupted one's holds
    assert mirrored(home, listed["study"]) == mirrored(fresh_home, fresh["study"])
    assert again["storage"] == codesign.default_storage(home)


def mirrored(home, study_id, storage=None) -> list[tuple]:
    """The study as `optuna.load_study` gives it: per trial its number, state, value, params and tag."""
    import optuna

    st = optuna.load_study(study_name=study_id, storage=storage or codesign.default_storage(home))
    return [(t.number, t.state.name, t.value, t.params, t.user_attrs["tag"]) for t in st.trials]


def test_a_candidate_whose_design_fails_a_check_is_recorded_with_the_message_and_learns_nothing(start, monkeypatch):
    copy, tag = start
    home = copy()
    made = []

    def failing_second(ledger, design, **kw):
        made.append(design)
        if len(made) == 2:
            raise CheckError("cut: a ligament of 0.2 mm is narrower than hinge.min_ligament_mm 1.5")
        return real(ledger, design, **kw)

    real = codesign.new_design
    monkeypatch.setattr(codesign, "new_design", failing_second)
    code, out, err = run_here("codesign", tag, "--budget", "2", "--sessions", "1", "--iterations", "2",
                              "--rollouts", "4", "--seed", "3", "--json", home=home)
    assert code == 0, err
    study = json.loads(out)
    first, second = study["candidates"]
    assert first["score"] is not None and len(first["runs"]) == 1
    assert second == {**second, "score": None, "stderr": None, "tag": None, "runs": [], "scores": {},
                      "reason": "cut: a ligament of 0.2 mm is narrower than hinge.min_ligament_mm 1.5"}
    code, out, _ = run_here("runs", "--json", home=home)
    references = {rid for b in study["baseline"] for rid in b["runs"]} | set(study["fresh"]["runs"])
    assert [r["tag"] for r in json.loads(out) if r["id"] not in references] == [first["tag"]]


@pytest.mark.parametrize("args, words", [
    (["--vary", "fin.chord_mm=0.1:0.2"], ["fin.chord_mm", "span_ratio"]),
    (["--vary", "fin.span_ratio=0.1:0.9"], ["fin.span_ratio=0.1:0.9", "[0.2, 1.2]"]),
    (["--vary", "fin.span_ratio=0.9:0.5"], ["LO < HI"]),
    (["--vary", "fin.shape=1:2"], ["fin.shape", "not a number field"]),
    (["--budget", "0"], ["--budget", "0", "[1, 10000]"]),
    (["--env", "sim:mars"], ["--env sim:mars", "sim:poppy"]),
    (["--env", "hardware"], ["--env hardware", "sim:"]),
    (["--objective", "best"], ["--objective best", "mean, worst"]),
    (["--sessions", "0"], ["--sessions", "[1, 1000]"]),
    (["--pareto", "mass,speed"], ["--pareto mass,speed", "'speed'", "mass, laser, torque"]),
    (["--pareto", "mass,mass"], ["--pareto mass,mass", "twice"]),
    (["--pareto", ""], ["--pareto", "''", "mass, laser, torque"]),
    (["--vary", "fin.claws=0:3"], ["fin.claws=0:3", "[0, 2]"]),
    (["--vary", "fin.scallops=0.5:2"], ["fin.scallops=0.5:2", "two integers"]),
    (["--vary", "fin.claws=0:1", "--vary", "fin.claws=1:2"], ["fin.claws", "each field once"]),
    (["--scheduler", "nowhere"], ["--scheduler 'nowhere'", "tcp://"]),
    (["--workers", "0"], ["--workers"]),
])
def test_bad_input_is_one_line_exit_2_and_no_study(start, args, words):
    copy, tag = start
    home = copy()
    code, out, err = run_here("codesign", tag, *args, home=home)
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert all(w in err for w in words), err
    assert (rows(home, "studies"), rows(home, "candidates"), rows(home, "runs"), rows(home, "designs")) == (0, 0, 0, 1)


def test_resume_of_an_unknown_study_and_resume_with_settings_are_refused(start):
    copy, tag = start
    home = copy()
    code, _, err = run_here("codesign", "--resume", "cd-nope", home=home)
    assert code == 2 and "study 'cd-nope' not found" in err
    code, _, err = run_here("codesign", tag, "--resume", "cd-nope", home=home)
    assert code == 2 and "--resume continues a study with its own settings" in err
    code, _, err = run_here("codesign", "--resume", "cd-nope", "--pareto", "mass", home=home)
    assert code == 2 and "--pareto" in err
    code, _, err = run_here("studies", "cd-nope", "--out", str(home / "r"), home=home)
    assert code == 2 and "study 'cd-nope' not found" in err and not (home / "r").exists()
    code, _, err = run_here("studies", "cd-nope", "--out", str(home / "r"), "--workers", "0", home=home)
    assert code == 2 and "--workers" in err and len(err.strip().splitlines()) == 1 and not (home / "r").exists()


def test_score_is_the_mean_over_sessions_with_its_standard_error_and_the_worst_medium():
    per_env = {"sim:poppy": [1.0, 3.0, 2.0], "sim:desert": [0.0, 0.5, 1.0]}
    mean, err = codesign.score_of(per_env, "mean")
    assert mean == pytest.approx((2.0 + 0.5) / 2)
    assert err == pytest.approx(((1.0 / 3**0.5) ** 2 + (0.5 / 3**0.5) ** 2) ** 0.5 / 2)
    assert codesign.score_of(per_env, "worst") == pytest.approx((0.5, 0.5 / 3**0.5))


def test_a_standard_error_needs_three_sessions_and_is_never_printed_as_zero():
    from chelonia.present.study_report import score_text

    assert codesign.score_of({"sim:poppy": [1.0, 3.0]}, "mean") == (2.0, None)
    assert codesign.score_of({"sim:poppy": [2.0]}, "worst") == (2.0, None)
    assert codesign.score_of({"sim:poppy": [1.0, 3.0, 2.0], "sim:desert": [1.0]}, "mean")[1] is None
    assert score_text(2.0, None) == "2.00" and score_text(2.0, 0.5) == "2.00 ± 0.50" and score_text(None, None) == "-"


def test_the_python_api_runs_a_study_and_a_finished_study_resumes_to_itself(start):
    import chelonia

    copy, tag = start
    home = copy()
    study = chelonia.codesign(tag, budget=2, sessions=1, iterations=2, rollouts=4, seed=2, home=home)
    assert study["status"] == "finished" and [c["n"] for c in study["candidates"]] == [0, 1]
    assert chelonia.codesign(resume=study["study"], home=home)["candidates"] == study["candidates"]
    code, _, err = run_here("studies", "--out", str(home / "other"), home=home)
    assert code == 2 and "--out: name the STUDY" in err and not (home / "other").exists()


def test_a_finished_study_loads_in_optuna_with_every_candidate_and_its_score(start, tmp_path):
    import optuna

    import chelonia

    copy, tag = start
    home = copy()
    url = f"sqlite:///{tmp_path / 'elsewhere.db'}"
    study = chelonia.codesign(tag, budget=3, sessions=1, iterations=2, rollouts=4, seed=6, home=home,
                              vary=["fin.span_ratio=0.4:0.9"], storage=url)
    assert study["storage"] == url
    loaded = optuna.load_study(study_name=study["study"], storage=url)
    assert loaded.direction == optuna.study.StudyDirection.MAXIMIZE
    cands = study["candidates"]
    assert [t.number for t in loaded.trials] == [c["n"] for c in cands] == [0, 1, 2]
    for t, c in zip(loaded.trials, cands):
        assert t.params == c["params"] and t.user_attrs["tag"] == c["tag"] and t.user_attrs["reason"] == c["reason"]
        if c["score"] is None:
            assert t.state == optuna.trial.TrialState.FAIL and t.value is None
        else:
            assert t.state == optuna.trial.TrialState.COMPLETE and t.value == c["score"]
            assert t.user_attrs["stderr"] == c["stderr"] and t.user_attrs["scores"] == c["scores"]
    assert any(c["score"] is None for c in cands) and any(c["score"] is not None for c in cands)
    assert loaded.user_attrs["chelonia_spec"]["budget"] == 3
    frame = loaded.trials_dataframe()
    assert len(frame) == 3 and "params_fin.span_ratio" in frame.columns
    # a resume rebuilds the mirror from the ledger: a stale trial left in it is gone
    loaded.ask()
    chelonia.codesign(resume=study["study"], home=home, storage=url)
    assert mirrored(home, study["study"], url) == [
        (c["n"], "COMPLETE" if c["score"] is not None else "FAIL", c["score"], c["params"], c["tag"]) for c in cands
    ]
    # and the default storage lives in the home's studies folder
    assert not (home / "studies" / "optuna.sqlite").exists()


def test_a_storage_that_does_not_open_is_one_line_and_no_study(start):
    copy, tag = start
    home = copy()
    code, _, err = run_here("codesign", tag, "--budget", "1", "--storage", "nosuchdb://x", home=home)
    assert code == 2 and err.startswith("error: --storage nosuchdb://x") and len(err.strip().splitlines()) == 1
    assert rows(home, "studies") == 0


def test_the_report_has_fins_a_d_and_the_winner_on_fresh_seeds_learned_once_and_its_files(start, monkeypatch):
    import chelonia

    copy, tag = start
    home = copy()
    study = chelonia.codesign(tag, budget=2, sessions=1, iterations=2, rollouts=4, seed=2, pareto="mass,torque",
                              home=home)
    report = home / "report"
    code, out, err = run_here("studies", study["study"], "--out", str(report), "--json", home=home)
    assert code == 0, err
    first = json.loads(out)
    runs = {r["id"]: r for r in here_json(home, "runs")}
    won = first["best"]
    # fins A-D: ordinary runs of the library fins on the start design, the study's budget and seeds
    assert [b["fin"] for b in first["baseline"]] == ["A caretta", "B rectangle", "C natator", "D ellipse"]
    for b in first["baseline"]:
        (rid,) = b["runs"]
        r = runs[rid]
        assert (r["tag"], r["seed"], r["iterations"], r["config"]["rollouts"], r["status"]) == (b["tag"], 2, 2, 4, "finished")
        assert b["score"] == r["mean_rewards"][-1]
    assert first["baseline"][0]["tag"] == tag  # the start design carries fin A
    # the winner again on a seed the search did not use
    fresh = first["fresh"]
    assert (fresh["n"], fresh["tag"], fresh["search"], fresh["seeds"]) == (won["n"], won["tag"], won["score"], [3])
    (rid,) = fresh["runs"]
    assert runs[rid]["seed"] == 3 and runs[rid]["tag"] == won["tag"] and fresh["fresh"] == runs[rid]["mean_rewards"][-1]
    assert rid not in won["runs"]
    written = sorted(p.name for p in report.iterdir())
    assert written == ["best_fins.png", "index.html", "pareto.png", "scores.png", "study.json", "study.md", "winner"]
    assert all((report / p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in written if p.endswith(".png"))
    assert json.loads((report / "study.json").read_text())["candidates"] == study["candidates"]
    md = (report / "study.md").read_text()
    assert all(c["tag"] in md for c in study["candidates"]) and "fresh-seed score" in md and "| D ellipse |" in md
    # the winner's files as rendered: every artifact the ledger lists, byte for byte
    source = home / "designs" / won["tag"]
    shown = here_json(home, "design", "show", won["tag"])
    copied = {str(p.relative_to(report / "winner")) for p in (report / "winner").rglob("*") if p.is_file()}
    assert copied == set(shown["files"]) and {"BUILD.md", "fins/pass2-release.dxf", "body/pass2-release.dxf"} <= copied
    assert all((report / "winner" / f).read_bytes() == (source / f).read_bytes() for f in copied)

    # a second report learns nothing new and says the same; a damaged design folder is rendered again
    (source / "fins" / "pass2-release.dxf").unlink()
    code, out, err = run_here("studies", study["study"], "--out", str(report), "--json", home=home)
    assert code == 0, err
    second = json.loads(out)
    assert len(here_json(home, "runs")) == len(runs)
    assert (second["baseline"], second["fresh"]) == (first["baseline"], first["fresh"])
    assert (report / "winner" / "fins" / "pass2-release.dxf").read_bytes() == (source / "fins" / "pass2-release.dxf").read_bytes()

    # a report whose disk fills while it is written leaves the one before as it was, and no temporary files
    before = {p: p.read_bytes() for p in report.rglob("*") if p.is_file()}
    real_write, written_now = Path.write_bytes, []

    def fill_up(path, data):
        written_now.append(path)
        if len(written_now) == 4:
            raise OSError(28, "No space left on device")
        return real_write(path, data)

    monkeypatch.setattr(Path, "write_bytes", fill_up)
    code, _, err = run_here("studies", study["study"], "--out", str(report), home=home)
    monkeypatch.undo()
    assert code == 2 and "No space left" in err and len(written_now) == 4
    assert {p: p.read_bytes() for p in report.rglob("*") if p.is_file()} == before
    assert [p.name for p in home.iterdir() if p.name.startswith(".report")] == []
    # a folder that holds something else is not taken
    (home / "mine").mkdir()
    (home / "mine" / "notes.txt").write_text("mine")
    code, _, err = run_here("studies", study["study"], "--out", str(home / "mine"), home=home)
    assert code == 2 and "--out" in err and "not a study report" in err
    assert [p.name for p in (home / "mine").iterdir()] == ["notes.txt"]


def test_pareto_front_is_the_non_dominated_set_of_the_scored_candidates():
    def cand(n, score, mass, torque=0.1):
        return Candidate(n, {}, f"t{n}", None, score, 0.0, None, [], {}, {"mass": mass, "laser": 1.0, "torque": torque})

    cands = [cand(0, 5.0, 200.0), cand(1, 4.0, 190.0), cand(2, 3.0, 195.0),  # 2: 1 is lighter and better
             cand(3, 5.0, 200.0),  # the same as 0: neither beats the other
             cand(4, 6.0, 210.0, torque=None),  # the best score but no torque: left out when torque is named
             Candidate(5, {}, None, None, None, None, "cut: too thin", [], {}, {}),
             cand(6, 4.0, 195.0)]  # 1 is as good in the score and lighter
    assert [c.n for c in pareto_front(cands, ["mass"])] == [0, 1, 3, 4]
    assert [c.n for c in pareto_front(cands, ["mass", "torque"])] == [0, 1, 3]
    assert [c.n for c in pareto_front(cands, [])] == [4]  # the score alone: the best
    assert pareto_front([], ["mass"]) == []


def test_claws_and_scallops_are_integer_choices_and_a_vary_narrows_them(start):
    copy, tag = start
    home = copy()
    with Ledger(home) as led:
        spec = codesign.study_spec(led, tag, ["sim:poppy"], "groups", "mean", 3, 1, 2, 4, 0,
                                     ["fin.scallops=1:3"], None)
    assert spec["discrete"] == [["fin.claws", 0, 2], ["fin.scallops", 1, 3]] and spec["vary"] == []
    dists = codesign.distributions(codesign.dimensions(spec))
    assert dists["fin.claws"] == IntDistribution(0, 2) and dists["fin.scallops"] == IntDistribution(1, 3)


def test_a_study_recorded_before_claws_were_searched_replays_with_its_own_box(start):
    """A study of schema-4 days has no `discrete` in its settings: it searches and replays the family
    (and its --vary fields) alone, so its recorded candidates still replay."""
    import chelonia

    copy, tag = start
    home = copy()
    with Ledger(home) as led:
        spec = codesign.study_spec(led, tag, ["sim:poppy"], "groups", "mean", 2, 1, 2, 4, 4, [], None)
        for key in ("discrete", "pareto"):
            del spec[key]
        studies.add_study(led, "cd-old", spec)
    done = chelonia.codesign(resume="cd-old", home=home)
    assert all(set(c["params"]) == set(codesign.FAMILY_KEYS) for c in done["candidates"])
    assert essence(chelonia.codesign(resume="cd-old", home=home)) == essence(done)


def test_a_schema_4_ledger_reads_its_candidates_and_migrates(start):
    copy, tag = start
    home = copy()
    with Ledger(home) as led:
        studies.add_study(led, "cd-old", {"tag": tag, "budget": 1})
    with sqlite3.connect(home / "chelonia.sqlite") as db:  # as schema 4 left it
        db.execute("ALTER TABLE candidates DROP COLUMN secondary")
        db.execute("INSERT INTO candidates VALUES ('cd-old', 0, '{}', NULL, NULL, NULL, NULL, 'cut', '[]', '{}', 0)")
        db.execute("UPDATE meta SET value='4' WHERE key='schema'")
    with Ledger(home, read_only=True) as led:
        (c,) = studies.candidates(led, "cd-old")
    assert (c.reason, c.secondary) == ("cut", {})
    with Ledger(home) as led:  # opened to write: the column is added, the old row reads as before
        (c,) = studies.candidates(led, "cd-old")
        assert led.db.execute("SELECT value FROM meta WHERE key='schema'").fetchone()[0] == str(SCHEMA)
    assert (c.reason, c.secondary) == ("cut", {})


def test_a_study_on_a_dask_cluster_ends_as_the_same_study_here(start):
    distributed = pytest.importorskip("dask.distributed")
    copy, tag = start
    args = ["codesign", tag, "--budget", "2", "--sessions", "2", "--iterations", "2", "--rollouts", "4", "--seed", "1"]
    here = here_json(copy("here"), *args)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        there = here_json(copy("there"), *args, "--scheduler", cluster.scheduler_address)
    assert essence(there) == essence(here)


def test_a_study_prints_its_fresh_seed_score_at_80_columns_and_writes_a_page_that_loads(start):
    from PIL import Image as PILImage

    from tests.browser import check_page
    from tests.conftest import require_tool

    copy, tag = start
    home = copy()
    code, out, err = run_here("codesign", tag, "--budget", "2", "--sessions", "1", "--iterations", "2",
                              "--rollouts", "4", "--seed", "2", home=home)
    assert code == 0, err
    lines = out.splitlines()
    wide = [line for line in lines if len(line) > 80 and not line.startswith("page: ")]  # a path is as long as it is
    assert wide == [], wide
    assert "|---" not in out and "± 0.00" not in out and "±" not in out  # one session: no standard errors
    quoted = next(i for i, line in enumerate(lines) if "fresh-seed score" in line)
    assert "the score to quote" in lines[quoted] and "search score" in lines[quoted + 1]
    assert any(line.startswith("  A caretta") for line in lines) and "hand-made fin" in out
    (listed,) = here_json(home, "studies")
    folder = home / "reports" / listed["study"]
    assert f"page: {folder / 'index.html'}" in out
    assert folder.stat().st_mode & 0o777 == 0o777 & ~_umask()  # a normal folder, not mkdtemp's 0700
    page = (folder / "index.html").read_text()
    assert "fresh seeds" in page and "beat" in page and "fin A caretta" in page
    result = check_page(require_tool("chromium"), folder / "index.html", screenshot=True, width=1280)
    assert result.errors == [] and [i["alt"] for i in result.images] == ["score history", "best fins"]
    assert all(i["ok"] for i in result.images) and PILImage.open(io.BytesIO(result.screenshot)).width <= 1280


def _umask() -> int:
    import os

    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_the_verdict_says_whether_the_winner_beats_the_hand_made_fins_and_whether_the_noise_allows_it():
    from chelonia.present.study_report import verdict

    won = Candidate(0, {}, "t0", "p", 10.0, 0.1, None, ["r"], {})
    fresh = {"n": 0, "tag": "t0", "search": 10.0, "search_stderr": 0.1, "fresh": 9.0, "fresh_stderr": 0.1,
             "seeds": [3, 4, 5], "runs": []}
    base = [{"fin": "A caretta", "tag": "a", "score": 8.0, "stderr": 0.1, "runs": []},
            {"fin": "B rectangle", "tag": "b", "score": 8.5, "stderr": 0.1, "runs": []}]
    said = verdict([won], base, fresh)
    assert "crawled 9.00 ± 0.10 cm on fresh seeds" in said and "beats the best hand-made fin, B rectangle" in said
    assert "more than two standard errors" in said
    close = verdict([won], [{**base[1], "score": 8.9}], fresh)
    assert "beats" in close and "within two standard errors" in close
    worse = verdict([won], [{**base[1], "score": 9.5, "stderr": None}], {**fresh, "fresh_stderr": None})
    assert "does not beat" in worse and "untested" in worse
