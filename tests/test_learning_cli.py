"""Learner options from the command line and TOML, kept with the run; policies exported and played."""
import csv
import json
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from chelonia import cli
from chelonia.jobs import evaluations
from tests.conftest import run_cli
from tests.inprocess import run_here

FAST = ["--iterations", "2", "--rollouts", "6"]


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    """One design and one GrouPS run with options from a file and from --algo-set."""
    home = tmp_path_factory.mktemp("home")
    tag = json.loads(run_cli("design", "new", "--json", home=home, check=True).stdout)["tag"]
    toml = home / "groups.toml"
    toml.write_text('latent = 3\ninit_std = 0.1\n[groups]\nfloor = 0.01\n[power]\nadapt_std = false\n')
    out = run_cli("learn", tag, "--json", *FAST, "--algo-config", str(toml), "--algo-set", "latent=2",
                  "--algo-set", "init_std=0.2", home=home, check=True)
    run = json.loads(out.stdout)["runs"][0]["id"]
    return home, tag, run


def test_options_are_stored_with_the_run_and_shown(learned):
    home, tag, run = learned
    rows = json.loads(run_cli("runs", "--json", home=home, check=True).stdout)
    cfg = rows[0]["config"]
    assert rows[0]["id"] == run
    assert cfg["latent"] == 2 and cfg["init_std"] == 0.2 and cfg["floor"] == 0.01  # --algo-set over the file
    assert cfg["mode"] == "consistent" and cfg["basis"] == "paper" and cfg["T"] == 20 and cfg["J"] == 10
    table = run_cli("runs", home=home, check=True, env={"COLUMNS": "400"}).stdout
    assert "latent=2" in table and "init_std=0.2" in table and "floor=0.01" in table
    state = sqlite3.connect(home / "chelonia.sqlite").execute(
        "SELECT state FROM iterations WHERE run=? ORDER BY k DESC", (run,)).fetchone()[0]
    summary = json.loads(state)["summary"]  # what reports read: W, tau, alpha, exploration per joint
    assert np.shape(summary["W"]) == (4, 2) and len(summary["tau"]) == 2 and np.shape(summary["alpha"]) == (2, 2)
    assert len(summary["exploration"]["action_std"]) == 4


@pytest.mark.parametrize("args,named", [
    (["--algo-set", "latent=x"], "--algo-set: latent = 'x': must be an integer"),
    (["--algo-set", "init_std=-1"], "--algo-set: init_std = -1.0: must be > 0"),
    (["--algo-set", "exp_h=inf"], "--algo-set: exp_h = inf: must be a finite number"),
    (["--algo-set", "floor=-inf"], "--algo-set: floor = -inf: must be a finite number"),
    (["--algo-set", "basis=harmonics"], "--algo-set: basis = 'harmonics' with J = 10, T = 20"),
    (["--algo-set", "shrink=2"], "--algo-set: unknown option 'shrink'"),
    (["--algo-set", "latent"], "--algo-set 'latent': expected key=value"),
    (["--algo-set", "rollouts=8"], "--algo-set rollouts: the population size is --rollouts"),
    (["--algo", "cma", "--mode", "release"], "--mode release: a GrouPS option"),
    (["--algo-config", "missing.toml"], "--algo-config missing.toml: cannot read it"),
])
def test_bad_options_are_named(args, named):
    from chelonia.cli.learn import _algo_options
    from chelonia.errors import UserError

    opts = {"--algo": "groups", "--algo-set": [], "--algo-config": None, "--mode": None}
    for key, value in zip(args[::2], args[1::2]):
        opts[key] = [*opts[key], value] if key == "--algo-set" else value
    with pytest.raises(UserError) as e:
        _algo_options(opts["--algo"], 6, opts["--algo-set"], opts["--algo-config"] and Path(opts["--algo-config"]),
                      opts["--mode"])
    assert str(e.value).startswith(named)


def test_bad_options_exit_2_with_one_line_and_record_nothing(learned, tmp_path):
    home, tag, _ = learned
    bad = tmp_path / "bad.toml"
    bad.write_text("[groups]\nlatent = -2\n")
    for args, named in ((["--algo-set", "latent=x"], "--algo-set: latent = 'x'"),
                        (["--algo-config", str(bad)], f"--algo-config {bad}: latent = -2: must be >= 0")):
        proc = run_cli("learn", tag, *FAST, *args, home=home)
        assert proc.returncode == 2 and named in proc.stderr, proc.stderr
        assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert sqlite3.connect(home / "chelonia.sqlite").execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 1


def test_an_exported_policy_plays_back_the_recorded_reward(learned, tmp_path):
    home, tag, run = learned
    out = json.loads(run_cli("policy", "export", run, "--best", "--out", str(tmp_path / "gait"), "--json",
                             home=home, check=True).stdout)
    doc = json.loads((tmp_path / "gait.json").read_text())
    assert out["json"] == str(tmp_path / "gait.json") and doc["design"] == tag and doc["run"] == run
    assert doc["policy"] == {"T": 20, "J": 10, "basis": "paper"} and doc["servo_profile"] == "xl320"
    db = sqlite3.connect(home / "chelonia.sqlite")
    assert doc["mean_reward"] == db.execute("SELECT MAX(mean_reward) FROM iterations WHERE run=?", (run,)).fetchone()[0]
    q = np.array(doc["targets_rad"])
    assert q.shape == (20, 4) and np.array(doc["targets_raw"]).shape == (20, 4)
    # raw units: XL-320, 300 degrees over units 0..1023 around 512 (hardware/profiles.py), right side mirrored
    raw = 512 + np.array([1, -1, 1, -1]) * np.degrees(q) / (300.0 / 1023)
    assert np.all(np.abs(np.array(doc["targets_raw"]) - raw) <= 0.5 + 1e-9)
    rows = list(csv.reader((tmp_path / "gait.csv").open()))
    assert rows[0][:2] == ["step", "fin_left_rad"] and len(rows) == 21
    assert np.allclose(np.array(rows[1:], dtype=float)[:, 1:5], q, rtol=0, atol=0)
    played = json.loads(run_cli("play", str(tmp_path / "gait.json"), "--env", "sim:poppy", "--repeats", "2",
                                "--json", home=home, check=True).stdout)
    assert len(played["rewards"]) == 2
    assert all(abs(r - doc["mean_reward"]) < 1e-9 for r in played["rewards"])
    (ev_run, env, repeats), = db.execute("SELECT run, env, repeats FROM evaluations WHERE id=?", (played["eval"],))
    assert (ev_run, env, repeats) == (run, "sim:poppy", 2)
    results = db.execute("SELECT k, r, reward FROM eval_results WHERE eval=? ORDER BY r", (played["eval"],)).fetchall()
    assert [(k, r) for k, r, _ in results] == [(doc["iteration"], 0), (doc["iteration"], 1)]
    first = json.loads(run_cli("play", run, "--iteration", "0", "--env", "sim:poppy", "--json", home=home,
                               check=True).stdout)
    recorded = db.execute("SELECT mean_reward FROM iterations WHERE run=? AND k=0", (run,)).fetchone()[0]
    assert first["iteration"] == 0 and abs(first["rewards"][0] - recorded) < 1e-9


def test_export_and_play_refuse_bad_input(learned, tmp_path):
    from chelonia.errors import UserError
    from chelonia.store.ledger import Ledger
    from chelonia.jobs.policies import play, policy_document

    home, _, run = learned
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "other"}))
    with Ledger(home) as led:
        for call, named in [(lambda: policy_document(led, run, 7), "--iteration 7: run"),
                            (lambda: policy_document(led, run, 0, True), "--iteration and --best"),
                            (lambda: play(led, run, "sim:moon"), "--env sim:moon"),
                            (lambda: play(led, run, "sim:poppy", 0), "--repeats = 0"),
                            (lambda: play(led, str(tmp_path / "none.json"), "sim:poppy"), "cannot read it"),
                            (lambda: play(led, str(bad), "sim:poppy"), "expected 'chelonia-policy/1'")]:
            with pytest.raises(UserError, match=named):
                call()
        assert not led.evaluations(run) or all("play" in e["id"] for e in led.evaluations(run))
    proc = run_cli("policy", "export", run, "--iteration", "7", home=home)
    assert proc.returncode == 2 and "--iteration 7: run" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize("args,line", [
    (["learn", "TAG", "--iterations", "abc"], "--iterations = 'abc': must be an integer in [1, 10000]"),
    (["learn", "TAG", "--rollouts=1e3"], "--rollouts = '1e3': must be an integer in [2, 10000]"),
    (["learn", "TAG", "--sessions", "2.5"], "--sessions = '2.5': must be an integer in [1, 1000]"),
    (["learn", "TAG", "--seed", "s"], f"--seed = 's': must be an integer in [0, {2**63 - 1}]"),
    (["learn", "TAG", "--workers", "many"], "--workers = 'many': must be an integer in [1, 256]"),
    (["fin", "list", "--body-width", "wide"], "--body-width = 'wide': must be a number in [80, 300] (mm)"),
    (["policy", "export", "RUN", "--iteration", "x"], "--iteration = 'x': must be an integer"),
])
def test_an_option_value_that_is_not_a_number_is_one_line_with_its_range(args, line, tmp_path):
    code, out, err = run_here(*args, home=tmp_path / "home")
    assert (code, out, err) == (2, "", f"error: {line}\n")
    assert not (tmp_path / "home").exists()


def test_eval_says_why_a_trial_is_invalid_in_one_line_per_iteration(learned, tmp_path, monkeypatch):
    home, _, run = learned
    shutil.copytree(home, tmp_path / "home")
    why = "simulator: no quasi-static balance in a sub-step " + "(the bed gave way under the fin) " * 8

    def invalid_second(env, q, rng, record):
        for h in range(len(q)):
            record(h, None, False, {"reason": why}) if h == 1 else record(h, 1.0, True, {})

    monkeypatch.setattr(evaluations, "rollout_each", invalid_second)
    code, out, err = run_here("eval", run, "--env", "sim:desert", home=tmp_path / "home")
    assert code == 0, err
    lines = out.splitlines()
    (said,) = [s for s in lines if s.startswith("iteration 1: 1 invalid: simulator: no quasi-static balance")]
    assert len(said) <= cli.console.width and said.endswith(" …") and not any(s.startswith("iteration 0:") for s in lines)


def test_a_played_policy_is_an_evaluation_of_the_runs_own_model_that_compare_shows(learned, tmp_path):
    from learning.sim.crawler import SIM_VERSION

    home, tag, run = learned
    shutil.copytree(home, tmp_path / "home")
    home = tmp_path / "home"
    played = json.loads(run_cli("play", run, "--env", "sim:desert", "--json", home=home, check=True).stdout)
    db = sqlite3.connect(home / "chelonia.sqlite")
    (version,), = db.execute("SELECT sim_version FROM evaluations WHERE id=?", (played["eval"],))
    assert version == SIM_VERSION  # recorded with the model it ran, as `eval` records it
    assert played["iteration"] == 1  # the last of the run's two iterations
    report = json.loads(run_cli("compare", tag, "--out", str(tmp_path / "r" / "index.html"), "--json", home=home,
                                check=True).stdout)
    (row,) = [g for g in report["groups"] if run in g["runs"]]
    assert row["sim_version"] == SIM_VERSION
    assert row["transfer_sim:desert_n"] == 1 and row["transfer_sim:desert"] == pytest.approx(played["rewards"][0], abs=1e-3)


def test_eval_shows_the_time_the_servos_work_above_their_continuous_duty(learned, tmp_path, monkeypatch):
    home, _, run = learned
    shutil.copytree(home, tmp_path / "home")

    def loaded(env, q, rng, record):
        for h in range(len(q)):
            record(h, 1.0, True, {"overload_share": 0.25 if h == 1 else 0.0})

    monkeypatch.setattr(evaluations, "rollout_each", loaded)
    code, out, err = run_here("eval", run, "--env", "sim:desert", home=tmp_path / "home")
    assert code == 0, err
    assert "time above 1/5 stall" in out
    rows = [line for line in out.splitlines() if "25 %" in line]
    assert len(rows) == 1 and rows[0].split("│")[1].strip() == "1"
