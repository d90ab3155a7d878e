"""The form-function loop end to end: learn, runs, eval, compare; kill -9 and resume; two writers;
Dask; bad input."""
import json
import re
import os
import signal
import sqlite3
import subprocess
import sys

import pytest

from tests.conftest import ROOT, run_cli, wait_until

FAST = ["--iterations", "3", "--rollouts", "6"]


def new_design(home, *args):
    return json.loads(run_cli("design", "new", "--json", *args, home=home, check=True).stdout)["tag"]


def mean_rewards(home, run_id):
    db = sqlite3.connect(home / "chelonia.sqlite")
    rows = db.execute("SELECT k, mean_reward, mean_theta FROM iterations WHERE run=? ORDER BY k", (run_id,)).fetchall()
    db.close()
    return rows


def test_design_to_report_end_to_end(home):
    a = new_design(home)
    b = new_design(home, "--fin", "rectangle", "--parent", a)
    out = json.loads(run_cli("learn", a, "--json", "--sessions", "2", *FAST, home=home, check=True).stdout)
    assert [r["seed"] for r in out["runs"]] == [0, 1]
    for r in out["runs"]:
        assert r["status"] == "finished" and len(r["mean_rewards"]) == 3
    run_b = json.loads(run_cli("learn", b, "--json", "--algo", "power", *FAST, home=home, check=True).stdout)["runs"][0]
    runs = json.loads(run_cli("runs", "--json", home=home, check=True).stdout)
    assert len(runs) == 3 and all(r["status"] == "finished" and r["iterations_done"] == 3 for r in runs)
    db = sqlite3.connect(home / "chelonia.sqlite")
    per_run = dict(db.execute("SELECT run, COUNT(*) FROM rollouts GROUP BY run").fetchall())
    assert set(per_run.values()) == {3 * 7}  # every sample and every mean execution is in the ledger
    ev = json.loads(run_cli("eval", run_b["id"], "--env", "sim:desert", "--repeats", "2", "--json", home=home,
                            check=True).stdout)
    assert len(ev["iterations"]) == 3 and all(len(i["rewards"]) == 2 for i in ev["iterations"])
    report = home / "cmp" / "index.html"
    cmp = json.loads(run_cli("compare", a, b, "--out", str(report), "--json", home=home, check=True).stdout)
    page = report.read_text()
    assert "http" not in page.split("<body>")[1]
    srcs = re.findall(r'<img [^>]*src="([^"]+)"', page)  # every image a file in the report's folder
    assert "learning_curves.png" in srcs and all((report.parent / s).is_file() for s in srcs), srcs
    for png in ("learning_curves.png", "last_iteration.png", "fins.png", "transfer.png"):
        assert (report.parent / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    groups = {(g["design"], g["algo"]): g for g in cmp["groups"]}
    assert groups[(a, "groups")]["sessions"] == 2 and "transfer_sim:desert" in groups[(b, "power")]
    assert "fin.shape" in page  # the parameter diff along the lineage
    md = run_cli("compare", a, b, "--out", str(report), home=home, check=True).stdout
    assert md.startswith("| design | env |") and "sim:poppy" in md


def _wait_for(predicate, timeout=120):
    return wait_until(predicate, timeout, 0.05)


def _rollout_count(home, k_min):
    try:
        db = sqlite3.connect(home / "chelonia.sqlite", timeout=5)
        n = db.execute("SELECT COUNT(*) FROM rollouts WHERE k >= ?", (k_min,)).fetchone()[0]
        db.close()
        return n
    except sqlite3.Error:
        return 0


def start_learn(home, *args):
    env = {**os.environ, "CHELONIA_HOME": str(home)}
    return subprocess.Popen([sys.executable, "-m", "chelonia", "learn", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_kill_9_mid_iteration_then_resume_is_bit_identical(home, tmp_path):
    tag = new_design(home)
    args = [tag, "--env", "sim:desert", "--iterations", "5", "--rollouts", "8", "--seed", "7", "--json"]
    proc = start_learn(home, *args)
    assert _wait_for(lambda: _rollout_count(home, 2) >= 3), proc.communicate()
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    runs = json.loads(run_cli("runs", "--json", home=home, check=True).stdout)
    assert len(runs) == 1 and runs[0]["status"] == "interrupted" and runs[0]["iterations_done"] < 5
    rid = runs[0]["id"]
    resumed = json.loads(run_cli("learn", "--resume", rid, "--json", home=home, check=True).stdout)
    assert resumed["runs"][0]["status"] == "finished"
    fresh_home = tmp_path / "fresh"
    fresh_home.mkdir()
    new_design(fresh_home)
    fresh = json.loads(run_cli("learn", *args, home=fresh_home, check=True).stdout)["runs"][0]
    assert mean_rewards(home, rid) == mean_rewards(fresh_home, fresh["id"])
    finished = run_cli("learn", "--resume", rid, home=home)
    assert finished.returncode == 2 and "already finished" in finished.stderr


def test_ctrl_c_leaves_a_resumable_run_and_says_how(home):
    tag = new_design(home)
    proc = start_learn(home, tag, "--iterations", "40", "--rollouts", "20")
    assert _wait_for(lambda: _rollout_count(home, 1) >= 1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "chelonia learn --resume" in err, err
    runs = json.loads(run_cli("runs", "--json", home=home, check=True).stdout)
    assert runs[0]["status"] == "interrupted"


def test_two_learn_processes_share_one_ledger(home):
    tag = new_design(home)
    procs = [start_learn(home, tag, "--iterations", "4", "--rollouts", "10", "--seed", str(s), "--json")
             for s in (1, 2)]
    outs = [p.communicate(timeout=600) for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    db = sqlite3.connect(home / "chelonia.sqlite")
    counts = db.execute("SELECT run, COUNT(*) FROM rollouts GROUP BY run").fetchall()
    its = db.execute("SELECT run, COUNT(*) FROM iterations GROUP BY run").fetchall()
    assert len(counts) == 2 and all(n == 4 * 11 for _, n in counts) and all(n == 4 for _, n in its)


def test_sessions_on_local_workers_and_on_a_dask_cluster(home):
    distributed = pytest.importorskip("dask.distributed")
    tag = new_design(home)
    local = json.loads(run_cli("learn", tag, "--sessions", "2", "--workers", "2", "--json", *FAST, home=home,
                               check=True).stdout)
    assert [r["status"] for r in local["runs"]] == ["finished", "finished"]
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        out = json.loads(run_cli("learn", tag, "--sessions", "2", "--seed", "10", "--scheduler",
                                 cluster.scheduler_address, "--json", *FAST, home=home, check=True).stdout)
    assert [r["status"] for r in out["runs"]] == ["finished", "finished"]
    assert [r["seed"] for r in out["runs"]] == [10, 11]
    # same seed, same numbers, wherever it ran
    again = json.loads(run_cli("learn", tag, "--seed", "10", "--json", *FAST, home=home, check=True).stdout)
    assert again["runs"][0]["mean_rewards"] == out["runs"][0]["mean_rewards"]


def test_bad_input_exits_2_with_one_line(home):
    tag = new_design(home)
    cases = [(["learn", "feedfacecafe"], "not found"), (["learn", tag, "--env", "sim:moon"], "--env"),
             (["learn", tag, "--algo", "sgd"], "--algo"), (["learn", "--resume", "nosuchrun"], "not found"),
             (["eval", "nosuchrun", "--env", "sim:desert"], "not found"), (["compare", "nothing"], "neither"),
             (["learn", tag, "--iterations", "0"], "--iterations"),
             (["learn", tag, "--rollouts", "0"], "--rollouts = 0: must be an integer in [2, 10000]"),
             (["learn", tag, "--mode", "foo"], "--mode foo: must be one of consistent, release")]
    for args, needle in cases:
        out = run_cli(*args, home=home)
        lines = [l for l in out.stderr.splitlines() if l.strip()]
        assert out.returncode == 2 and len(lines) == 1 and needle in lines[0], (args, out.stderr)


def test_a_ledger_from_a_newer_schema_is_refused(home):
    new_design(home)
    db = sqlite3.connect(home / "chelonia.sqlite")
    db.execute("UPDATE meta SET value='99' WHERE key='schema'")
    db.commit()
    db.close()
    out = run_cli("runs", home=home)
    assert out.returncode == 2 and "schema 99" in out.stderr
