"""One owner per run, a ledger that needs no shared disk, workers that never outlive their parent,
and a ledger that stays readable and never half-written: leases, two resumes at once, kill -9 of a
--workers parent, Ctrl-C, real `dask scheduler` and `dask worker` processes with one killed mid-run,
read-only, damaged and full homes, and hints printed verbatim."""
import json
import os
import resource
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from chelonia.errors import UserError
from chelonia.store.ledger import LEASE_S, LeaseLost, Ledger, RunBusy
from chelonia.jobs.loop import check_count, create_runs, status_of
from chelonia.store.owner import Heartbeat
from learning.envs import Rollouts
from learning.runner import MemoryLog, Runner, RunSpec, rollout_each
from learning.sim.morphology import default_morphology
from tests.conftest import ROOT, run_cli, wait_until
from tests.inprocess import run_here

FAST = ["--iterations", "3", "--rollouts", "6"]
BLOCKER = Path(__file__).parent / "blocked_imports"


@pytest.fixture
def with_design(design_home, tmp_path):
    home = tmp_path / "home"
    shutil.copytree(design_home[0], home)
    return home, design_home[1]


def rows(home, sql, *args):
    db = sqlite3.connect(home / "chelonia.sqlite", timeout=30)
    try:
        return db.execute(sql, args).fetchall()
    finally:
        db.close()


def wait_for(predicate, timeout=180.0, every=0.1):
    return wait_until(predicate, timeout, every)


def count(home, sql, *args):
    try:
        return rows(home, sql, *args)[0][0]
    except sqlite3.Error:
        return 0


def start(home, *args, **kw):
    env = {**os.environ, "CHELONIA_HOME": str(home)}
    return subprocess.Popen([sys.executable, "-m", "chelonia", *args], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def children(pid):
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def alive(pid):
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


# leases ---------------------------------------------------------------------------------------------
def test_a_run_has_one_owner_and_a_stale_lease_is_taken_over(tmp_path):
    led = Ledger(tmp_path)
    led.add_run("r", "t", "sim:poppy", "groups", {}, 0, 1, 2)
    led.claim("r", "A")
    with pytest.raises(RunBusy, match="is running in process"):
        led.claim("r", "B")
    assert status_of(led.run("r")) == "running"
    # the owner lives on another host (a Dask client, a lab PC): running while its heartbeat is fresh
    led.db.execute("UPDATE leases SET host='elsewhere', pid=1")
    assert status_of(led.run("r")) == "running"
    with pytest.raises(RunBusy):
        led.claim("r", "B")
    led.db.execute("UPDATE leases SET heartbeat=heartbeat-?", (LEASE_S + 1,))  # silent too long: stale
    assert status_of(led.run("r")) == "interrupted"
    led.claim("r", "B")
    with pytest.raises(LeaseLost, match="taken over"):  # the old owner's next commit is refused
        led.add_rollout("r", 0, 0, 0, "sample", [[0.0]], "d", 1.0, True, None, {}, owner="A")
    led.add_rollout("r", 0, 0, 0, "sample", [[0.0]], "d", 1.0, True, None, {}, owner="B")
    led.release("r", "A", "finished")  # a lost owner cannot change the status either
    assert led.run("r")["status"] == "running"
    led.release("r", "B", "interrupted")
    assert led.run("r")["status"] == "interrupted" and led.lease("r") is None
    # an owner on this host whose process is gone is stale at once (kill -9 then resume)
    led.db.execute("INSERT INTO leases VALUES ('r', 'C', ?, 999999999, ?, ?)",
                   (socket.gethostname(), time.time(), time.time()))
    led.claim("r", "D")


def test_the_heartbeat_keeps_a_lease_fresh(tmp_path):
    led = Ledger(tmp_path)
    led.add_run("r", "t", "sim:poppy", "groups", {}, 0, 1, 2)
    led.claim("r", "A")
    first = led.lease("r")["heartbeat"]
    with Heartbeat(tmp_path, "A", ["r"], every_s=0.05, interrupt=False) as beat:
        assert wait_for(lambda: led.lease("r")["heartbeat"] > first, timeout=10, every=0.02)
        led.db.execute("UPDATE leases SET owner='B'")
        assert wait_for(lambda: "r" in beat.lost, timeout=10, every=0.02)


def test_results_are_append_only(tmp_path):
    led = Ledger(tmp_path)
    led.add_run("r", "t", "sim:poppy", "groups", {}, 0, 1, 2)
    led.add_rollout("r", 0, 0, 0, "sample", [[0.0]], "d", 1.0, False, "lost", {})
    with pytest.raises(sqlite3.IntegrityError):
        led.add_rollout("r", 0, 0, 0, "sample", [[0.0]], "d", 2.0, True, None, {})
    assert [(r["reward"], r["reason"]) for r in led.rollouts("r")] == [(1.0, "lost")]


def test_two_resumes_at_once_run_the_run_once(with_design):
    home, tag = with_design
    with Ledger(home) as led:
        (rid,) = create_runs(led, tag, "sim:poppy", "groups", 0, 1, 8, 20)
    procs = [start(home, "learn", "--resume", rid, "--json") for _ in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    codes = sorted(p.returncode for p in procs)
    assert codes == [0, 2], outs
    refused = next(err for p, (_, err) in zip(procs, outs) if p.returncode == 2)
    # refused while the other holds it: about to execute it (queued there) or executing it
    assert len(refused.strip().splitlines()) == 1, refused
    assert f"run {rid} is running in process" in refused or f"run {rid} is queued in process" in refused
    assert count(home, "SELECT COUNT(*) FROM iterations WHERE run=?", rid) == 8
    assert count(home, "SELECT COUNT(*) FROM rollouts WHERE run=?", rid) == 8 * 21


# the simulator keeps batch semantics ------------------------------------------------------------------
class Batch:
    """A batch environment: every trial of a rollout() call ends at once."""

    deterministic = True
    morphology = default_morphology()

    def rollout(self, q, rng):
        r = q.sum(axis=(1, 2)) + rng.normal(size=len(q))
        return Rollouts(r, np.ones(len(q), bool), [{"i": i} for i in range(len(q))])


class OneByOne(Batch):
    trial_by_trial = True

    def __init__(self):
        self.reported = []

    def rollout(self, q, rng, on_trial=None):
        out = Batch.rollout(self, q, rng)
        for h in range(len(q)):
            on_trial(h, float(out.rewards[h]), True, out.info[h])
            self.reported.append(h)
        return out


def test_every_environment_reports_each_trial_once_in_order():
    seen = []
    q = np.zeros((3, 2, 4))
    rollout_each(Batch(), q, np.random.default_rng(0), lambda h, *rest: seen.append(h))
    assert seen == [0, 1, 2]
    env, seen = OneByOne(), []
    rollout_each(env, q, np.random.default_rng(0), lambda h, *rest: seen.append((h, list(env.reported))))
    assert seen == [(0, []), (1, [0]), (2, [0, 1])]  # each reported before the next trial ran


def test_a_partly_logged_simulator_iteration_is_rerun_identically_and_logged_once():
    spec = RunSpec("groups", {"rollouts": 4}, iterations=2, rollouts=4, seed=5)
    whole = MemoryLog()
    Runner(spec, Batch(), whole).run()
    partial = MemoryLog()
    partial.rollouts = [r for r in whole.rollouts if r.k == 0][:3]  # killed after three commits
    Runner(spec, Batch(), partial).run()
    assert [(r.k, r.n, r.attempt, r.reward) for r in partial.rollouts] == \
           [(r.k, r.n, r.attempt, r.reward) for r in whole.rollouts]
    assert [i.mean_reward for i in partial.iterations] == [i.mean_reward for i in whole.iterations]


# local workers --------------------------------------------------------------------------------------
def test_pool_workers_exit_with_a_killed_parent(with_design):
    home, tag = with_design
    proc = start(home, "learn", tag, "--sessions", "2", "--workers", "2", "--iterations", "400", "--rollouts", "20")
    try:
        assert wait_for(lambda: count(home, "SELECT COUNT(DISTINCT run) FROM rollouts") == 2), proc.communicate()
        kids = children(proc.pid)
        assert len(kids) >= 2
        proc.kill()
        proc.wait()
        assert wait_for(lambda: not any(alive(k) for k in kids), timeout=30), [k for k in kids if alive(k)]
    finally:
        for k in children(proc.pid):
            os.kill(k, signal.SIGKILL)
    runs = json.loads(run_cli("runs", "--json", home=home, check=True).stdout)
    assert [r["status"] for r in runs] == ["interrupted", "interrupted"]


def test_ctrl_c_stops_every_worker_at_once_and_starts_nothing_queued(with_design):
    home, tag = with_design
    proc = start(home, "learn", tag, "--sessions", "3", "--workers", "2", "--iterations", "400", "--rollouts", "20")
    assert wait_for(lambda: count(home, "SELECT COUNT(DISTINCT run) FROM rollouts") == 2), proc.communicate()
    kids = children(proc.pid)
    proc.send_signal(signal.SIGINT)  # to the parent alone: it has to stop the workers itself
    t0 = time.monotonic()
    _, err = proc.communicate(timeout=120)
    took = time.monotonic() - t0
    assert proc.returncode == 130 and "chelonia learn --resume" in err, err
    assert took < 20
    assert wait_for(lambda: not any(alive(k) for k in kids), timeout=20)
    runs = json.loads(run_cli("runs", "--json", home=home, check=True).stdout)
    assert sorted(r["status"] for r in runs) == ["created", "interrupted", "interrupted"]
    assert count(home, "SELECT COUNT(DISTINCT run) FROM rollouts") == 2  # the queued session never started


# a real Dask cluster: the client owns the ledger ----------------------------------------------------------
def test_dask_workers_share_no_disk_and_a_killed_worker_costs_nothing(with_design, tmp_path):
    pytest.importorskip("dask.distributed")
    home, tag = with_design
    dask = str(Path(sys.executable).parent / "dask")
    sched_dir, w_dirs = tmp_path / "scheduler", [tmp_path / "w1", tmp_path / "w2"]
    for d in (sched_dir, *w_dirs):
        d.mkdir()
    sched_file = sched_dir / "scheduler.json"
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(sched_file)], cwd=sched_dir, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        assert wait_for(lambda: sched_file.exists() and sched_file.read_text().strip(), timeout=120)
        address = json.loads(sched_file.read_text())["address"]
        for d in w_dirs:  # nothing of the client's home: own folder, own CHELONIA_HOME (which must stay empty)
            env = {**os.environ, "CHELONIA_HOME": str(d / "home-unused")}
            procs.append(subprocess.Popen([dask, "worker", address, "--nthreads", "1", "--no-nanny",
                                           "--no-dashboard", "--local-directory", str(d)], cwd=d, env=env,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        args = [tag, "--env", "sim:desert", "--sessions", "2", "--seed", "10", "--iterations", "6", "--rollouts",
                "8", "--json"]
        client = start(home, "learn", *args, "--scheduler", address)
        assert wait_for(lambda: count(home, "SELECT COUNT(*) FROM iterations") >= 2), client.communicate()
        procs[1].kill()  # a worker dies mid-run
        procs[1].wait()
        out, err = client.communicate(timeout=600)
        assert client.returncode == 0, err
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
    res = json.loads(out)["runs"]
    assert [r["status"] for r in res] == ["finished", "finished"]
    assert not any(any(d.rglob("chelonia.sqlite*")) or (d / "home-unused").exists() for d in w_dirs)
    for r in res:  # nothing lost, nothing twice
        assert count(home, "SELECT COUNT(*) FROM rollouts WHERE run=? AND attempt=0", r["id"]) == 6 * 9
        assert count(home, "SELECT COUNT(*) FROM iterations WHERE run=?", r["id"]) == 6
    here = json.loads(run_cli("learn", *args, home=home, check=True).stdout)["runs"]
    assert [r["mean_rewards"] for r in here] == [r["mean_rewards"] for r in res]  # bit-identical to a local run


def test_a_bad_scheduler_address_is_one_line(with_design):
    home, tag = with_design
    for address in ("garbage", "[/]", "tcp://127.0.0.1:99999"):
        code, _, err = run_here("learn", tag, "--scheduler", address, home=home)
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and "--scheduler" in lines[0], (address, err)
    assert count(home, "SELECT COUNT(*) FROM runs") == 0


# homes that are read-only, damaged, busy or full -----------------------------------------------------
@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders; the next test covers it")
def test_a_read_only_home_still_lists_and_shows(with_design):
    home, tag = with_design
    run_cli("learn", tag, *FAST, home=home, check=True)
    try:
        for p in [*home.rglob("*"), home]:
            p.chmod(0o555 if p.is_dir() else 0o444)
        before = sorted(p.name for p in home.iterdir())
        for args in (["runs", "--json"], ["design", "list", "--json"], ["design", "show", tag, "--json"]):
            out = run_cli(*args, home=home)
            assert out.returncode == 0 and json.loads(out.stdout), (args, out.stderr)
        assert sorted(p.name for p in home.iterdir()) == before  # nothing written
    finally:
        for p in [home, *home.rglob("*")]:
            p.chmod(0o755 if p.is_dir() else 0o644)


def test_a_home_that_cannot_be_written_is_read_without_writing(with_design, monkeypatch, capsys):
    from chelonia import cli
    from chelonia.cli import common
    from chelonia.store import home as home_mod, ledger as ledger_mod

    home, tag = with_design
    run_cli("learn", tag, *FAST, home=home, check=True)
    before = {p.name: p.read_bytes() for p in home.iterdir() if p.is_file()}

    def unwritable(option=None, init=True):
        raise UserError(f"--home {option}: cannot write there (Read-only file system)")

    connect = sqlite3.connect

    def no_shm(target, *args, **kw):  # what a read-only folder does to mode=ro on a WAL ledger
        if "mode=ro" in str(target):
            raise sqlite3.OperationalError("unable to open database file")
        return connect(target, *args, **kw)

    monkeypatch.setattr(home_mod, "writable_home", unwritable)
    monkeypatch.setattr(common, "writable_home", unwritable)
    monkeypatch.setattr(ledger_mod.sqlite3, "connect", no_shm)
    for args in (["runs", "--json"], ["design", "list", "--json"], ["design", "show", tag, "--json"]):
        assert cli.run(["--home", str(home), *args]) == 0, capsys.readouterr().err
        assert json.loads(capsys.readouterr().out)
    assert cli.run(["--home", str(home), "learn", tag, *FAST]) == 2
    assert "cannot write there" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in home.iterdir() if p.is_file()} == before  # not a byte written


def test_three_processes_opening_a_new_home_at_once(tmp_path):
    code = ("import sys, time\nfrom pathlib import Path\nfrom chelonia.store.ledger import Ledger\n"
            "go = Path(sys.argv[2])\nwhile not go.exists(): time.sleep(0.001)\n"
            "led = Ledger(Path(sys.argv[1]))\nled.add_run(sys.argv[3], 't', 'sim:poppy', 'groups', {}, 0, 1, 2)\n")
    for round_ in range(4):
        home, go = tmp_path / f"home{round_}", tmp_path / f"go{round_}"
        procs = [subprocess.Popen([sys.executable, "-c", code, str(home), str(go), f"r{i}"], cwd=ROOT,
                                  stderr=subprocess.PIPE, text=True) for i in range(3)]
        time.sleep(1.5)  # all three are waiting
        go.touch()
        errs = [p.communicate(timeout=120)[1] for p in procs]
        assert [p.returncode for p in procs] == [0, 0, 0], errs
        assert count(home, "SELECT COUNT(*) FROM runs") == 3


def test_a_damaged_ledger_is_one_line(with_design):
    home, tag = with_design
    run_cli("learn", tag, "--iterations", "4", "--rollouts", "20", home=home, check=True)
    db = home / "chelonia.sqlite"
    for wal in home.glob("chelonia.sqlite-*"):
        wal.unlink()
    data = db.read_bytes()
    for damaged in (data[: len(data) // 3], b"not a database, really" * 200):
        db.write_bytes(damaged)
        for args in (["runs"], ["learn", tag, *FAST], ["design", "list"]):
            code, _, err = run_here(*args, home=home)
            lines = err.strip().splitlines()
            assert code == 2 and len(lines) == 1 and "ledger" in lines[0], (args, err)


def test_a_full_disk_is_one_line_and_leaves_no_design(tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    Ledger(home).close()

    def small_files():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG instead
        resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))  # the ledger fits, the cut files do not

    env = {**os.environ, "CHELONIA_HOME": str(home)}
    out = subprocess.run([sys.executable, "-m", "chelonia", "design", "new"], capture_output=True, text=True,
                         cwd=ROOT, env=env, timeout=300, preexec_fn=small_files)
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2 and len(lines) == 1 and "File too large" in lines[0], out.stderr
    assert json.loads(run_cli("design", "list", "--json", home=home, check=True).stdout) == []


# text exactly as written ----------------------------------------------------------------------------
def blocked(*modules):
    """Run the CLI as if these modules were not installed."""
    return {"PYTHONPATH": str(BLOCKER), "CHELONIA_TEST_BLOCK": ",".join(modules)}


def test_install_hints_are_printed_verbatim_and_nothing_is_recorded(with_design):
    home, tag = with_design
    out = run_cli("learn", tag, "--scheduler", "tcp://127.0.0.1:8786", home=home, env=blocked("dask", "distributed"))
    assert (out.returncode, out.stderr) == (2, "error: --scheduler needs the distributed extra: "
                                               "pip install 'chelonia[distributed]'\n")
    hint = "error: the robot needs the hardware extra (cv2 is missing): pip install 'chelonia[hardware]'\n"
    for args in (["learn", tag, "--env", "hardware"], ["hardware", "check"], ["hardware", "check", "--port", "x"]):
        out = run_cli(*args, home=home, env=blocked("cv2", "dynamixel_sdk"))
        assert (out.returncode, out.stderr) == (2, hint), args
    assert count(home, "SELECT COUNT(*) FROM runs") == 0
    assert not (home / "robot.toml").exists()


def test_markup_in_user_text_is_printed_as_is(with_design):
    home, tag = with_design
    label = "[/] fin [bold]A[/bold] $x^2$"
    run_cli("design", "new", "--fin", "rectangle", "--label", label, home=home, check=True)
    listing = run_cli("design", "list", home=home, check=True, env={"COLUMNS": "200"}).stdout
    assert label in listing
    code, _, err = run_here("learn", "[/]nope", home=home)
    assert code == 2 and err == f"error: design '[/]nope' not found in {home / 'chelonia.sqlite'} " \
                                "(see `chelonia design list`)\n"


def test_design_show_does_not_claim_checks_it_cannot_see(with_design):
    home, tag = with_design
    code, out, _ = run_here("design", "show", tag, "--json", home=home)
    meta = Path(json.loads(out)["folder"]) / "design.json"
    meta.write_text("{damaged")
    code, out, _ = run_here("design", "show", tag, home=home)
    assert code == 0 and "checks: unknown" in out and "all passed" not in out
    assert json.loads(run_here("design", "show", tag, "--json", home=home)[1])["checks"] is None
    meta.unlink()  # missing: named as missing, one line
    code, out, err = run_here("design", "show", tag, home=home)
    assert code == 2 and err.strip().splitlines() == [f"error: design {tag}: {meta} is missing (deleted, or not "
                                                      f"copied with the home); restore it from a copy of the home"]


def test_refused_numbers_are_one_line_and_record_nothing(with_design):
    home, tag = with_design
    cases = [(["--seed", "-1"], "--seed"), (["--iterations", str(2**70)], "--iterations"),
             (["--rollouts", "1"], "--rollouts"), (["--sessions", "0"], "--sessions"), (["--workers", "0"], "--workers"),
             (["--seed", str(2**63 - 1), "--sessions", "2"], "--seed"), (["--iterations", "1e3"], "--iterations")]
    for extra, needle in cases:
        code, _, err = run_here("learn", tag, *extra, home=home)
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and needle in lines[0], (extra, err)
    code, _, err = run_here("design", "new", "--set", "fin.shape=traced", "--set", "fin.outline=0,0,1,nan,1,1",
                            home=home)
    assert code == 2 and "fin.outline" in err and "finite" in err
    assert count(home, "SELECT COUNT(*) FROM runs") == 0
    assert count(home, "SELECT COUNT(*) FROM designs") == 1
    bad = subprocess.run([sys.executable, "-m", "chelonia", "design", "new", "--label", b"\xff\xfe".decode(
        "utf-8", "surrogateescape")], capture_output=True, cwd=ROOT, env={**os.environ, "CHELONIA_HOME": str(home)})
    assert bad.returncode == 2 and b"not valid UTF-8" in bad.stderr and bad.stderr.count(b"\n") == 1
    with pytest.raises(UserError, match="--repeats"):
        check_count("--repeats", 0)
