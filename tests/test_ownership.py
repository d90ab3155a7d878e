"""Runs owned from birth: the command that creates runs holds every one of them (queued ones included)
until it has executed them, under one owner in all its processes; liveness by host (a stopped process
keeps its lease, a dead or reused pid does not, another host by its heartbeat); a heartbeat that fails
stops the run — on the robot, with the torque off first."""
import json
import os
import re
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import time

import pytest

from chelonia.store import owner as owner_mod
from chelonia.store.ledger import LEASE_S, Ledger, RunBusy, lease_live, process_state
from chelonia.jobs.loop import create_runs, resumable, status_of
from chelonia.errors import UserError
from tests.conftest import ROOT, run_cli, wait_until


@pytest.fixture
def with_design(design_home, tmp_path):
    home = tmp_path / "home"
    shutil.copytree(design_home[0], home)
    return home, design_home[1]


def start(home, *args):
    env = {**os.environ, "CHELONIA_HOME": str(home)}
    return subprocess.Popen([sys.executable, "-m", "chelonia", *args], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def run_rows(home):
    db = sqlite3.connect(home / "chelonia.sqlite", timeout=30)
    try:
        return db.execute("SELECT id, seed, status FROM runs ORDER BY seed").fetchall()
    finally:
        db.close()


def lease_rows(home):
    db = sqlite3.connect(home / "chelonia.sqlite", timeout=30)
    try:
        return db.execute("SELECT run, owner, pid FROM leases").fetchall()
    except sqlite3.Error:
        return []
    finally:
        db.close()


def test_runs_are_leased_in_the_transaction_that_creates_them(with_design):
    home, tag = with_design
    with Ledger(home) as led:
        ids = create_runs(led, tag, "sim:poppy", "groups", 0, 3, 2, 4, owner="me")
        leases = {r: led.lease(r) for r in ids}
        assert all(lease is not None and lease["owner"] == "me" and lease["pid"] == os.getpid()
                   for lease in leases.values())
        assert [status_of(led.run(r)) for r in ids] == ["queued"] * 3
        with pytest.raises(UserError, match=f"run {ids[2]} is queued in process {os.getpid()}"):
            resumable(led, ids[2])
        with pytest.raises(RunBusy, match="queued in process"):
            led.claim(ids[2], "someone else")
        led.claim(ids[2], "me")  # its own creator executes it
        assert led.run(ids[2])["status"] == "running"
        assert create_runs(led, tag, "sim:poppy", "groups", 9, 1, 2, 4) and True  # no owner: no lease
        assert led.lease(led.runs()[-1]["id"]) is None


@pytest.mark.parametrize("workers", [1, 2])
def test_a_queued_run_of_a_live_command_is_refused_and_the_command_ends_normally(with_design, workers):
    home, tag = with_design
    proc = start(home, "learn", tag, "--sessions", "3", "--workers", str(workers), "--iterations", "10",
                 "--rollouts", "12", "--json")
    try:
        assert wait_until(lambda: len(run_rows(home)) == 3 and len(lease_rows(home)) == 3, 120, 0.05), \
            proc.poll() or run_rows(home)
        third = run_rows(home)[2][0]
        refused = run_cli("learn", "--resume", third, home=home)
        lines = refused.stderr.strip().splitlines()
        assert refused.returncode == 2 and len(lines) == 1, refused.stderr
        assert re.search(rf"run {third} is (queued in process {proc.pid}|running in process \d+)", lines[0]), lines
        out, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err  # never "is running in process N" for its own runs
    assert [r["status"] for r in json.loads(out)["runs"]] == ["finished"] * 3
    assert lease_rows(home) == []  # every lease given back


def _stopped_child():
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    time.sleep(0.3)
    os.kill(proc.pid, signal.SIGSTOP)
    assert wait_until(lambda: process_state(proc.pid) == "T", 10, 0.01)
    return proc


def test_on_this_host_a_live_process_keeps_its_lease_however_old_its_heartbeat(tmp_path):
    led = Ledger(tmp_path)
    led.add_run("r", "t", "sim:poppy", "groups", {}, 0, 1, 2)
    proc = _stopped_child()
    try:
        old = time.time() - 10 * LEASE_S
        led.db.execute("INSERT INTO leases VALUES ('r', 'A', ?, ?, ?, ?)", (socket.gethostname(), proc.pid, old,
                                                                           time.time()))
        led.db.execute("UPDATE runs SET status='running'")
        assert lease_live(led.lease("r"))  # stopped (Ctrl-Z, SIGSTOP) is not dead
        with pytest.raises(RunBusy, match=f"process {proc.pid} .*stopped"):
            led.claim("r", "B")
        # the same pid, but a process started after the lease was taken: not the owner (a reused pid)
        led.db.execute("UPDATE leases SET acquired=?", (time.time() - 3600,))
        assert not lease_live(led.lease("r"))
        led.db.execute("UPDATE leases SET acquired=?", (time.time(),))
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    assert not lease_live(led.lease("r"))  # dead: at once, whatever the heartbeat
    led.claim("r", "B")
    # on another host the heartbeat rules
    led.db.execute("UPDATE leases SET host='elsewhere', heartbeat=?", (time.time(),))
    assert lease_live(led.lease("r"))
    led.db.execute("UPDATE leases SET heartbeat=?", (time.time() - LEASE_S - 1,))
    assert not lease_live(led.lease("r"))


def test_a_heartbeat_that_cannot_renew_runs_its_hooks_and_interrupts_the_main_thread(tmp_path, monkeypatch):
    led = Ledger(tmp_path)
    led.add_run("r", "t", "sim:poppy", "groups", {}, 0, 1, 2)
    led.claim("r", "A")
    calls = []

    def broken(self, run_ids, owner):
        raise sqlite3.OperationalError("disk I/O error")

    monkeypatch.setattr(Ledger, "heartbeat", broken)
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        with owner_mod.Heartbeat(tmp_path, "A", ["r"], every_s=0.02, fail_s=0.3,
                                 on_fail=[lambda: calls.append(time.monotonic() - t0)]) as beat:
            while time.monotonic() - t0 < 20:
                time.sleep(0.01)
    assert calls and 0.3 <= calls[0] < 5 and "disk I/O error" in beat.failed
    monkeypatch.undo()
    # taken over by another owner: fails at the next beat
    led.db.execute("UPDATE leases SET owner='B'")
    with owner_mod.Heartbeat(tmp_path, "A", ["r"], every_s=0.02, interrupt=False) as beat:
        assert wait_until(lambda: beat.failed is not None, 10, 0.01)
    assert "taken over" in beat.failed and beat.lost == {"r"}


def test_a_robot_run_whose_heartbeat_fails_turns_the_torque_off_and_stops(design_home, tmp_path, monkeypatch):
    pytest.importorskip("dynamixel_sdk")
    pytest.importorskip("cv2")
    from chelonia.jobs.loop import execute_run
    from chelonia.store.ledger import LeaseLost
    from hardware.emulator import ServoEmulator
    from tests.hardware_world import robot

    home = tmp_path / "home"
    shutil.copytree(design_home[0], home)
    with Ledger(home) as led:
        (rid,) = create_runs(led, design_home[1], "hardware", "groups", 0, 1, 50, 4)
    seen = {}
    beat = Ledger.heartbeat

    def failing_once_torque_is_on(self, run_ids, owner):
        if any(emu.torques().values()):
            seen["torque_before"] = emu.torques()
            raise sqlite3.OperationalError("disk I/O error")
        return beat(self, run_ids, owner)

    monkeypatch.setattr(Ledger, "heartbeat", failing_once_torque_is_on)
    monkeypatch.setattr(owner_mod, "HEARTBEAT_S", 0.01)
    monkeypatch.setattr(owner_mod, "FAIL_S", 0.05)
    with ServoEmulator() as emu:
        env, _ = robot(emu, "")
        hooks = []
        real_fail = owner_mod.Heartbeat._fail

        def spy(self, why):
            real_fail(self, why)
            hooks.append(emu.torques())  # right after the hooks ran, before the main thread unwinds

        monkeypatch.setattr(owner_mod.Heartbeat, "_fail", spy)
        try:
            with pytest.raises(LeaseLost, match="could not be renewed"):
                execute_run(home, rid, env=env)
        finally:
            env.close()
    assert any(seen["torque_before"].values())
    assert hooks and not any(hooks[0].values())  # the torque was off before anything else happened
    with Ledger(home) as led:
        assert status_of(led.run(rid)) == "interrupted" and led.lease(rid) is None


def test_a_failed_heartbeat_stops_the_run_at_its_next_commit_when_sigint_is_ignored(with_design, monkeypatch):
    from chelonia.jobs.loop import execute_run
    from chelonia.store.ledger import LeaseLost

    home, tag = with_design
    with Ledger(home) as led:
        (rid,) = create_runs(led, tag, "sim:poppy", "groups", 0, 1, 40, 8)

    def broken(self, run_ids, owner):
        raise sqlite3.OperationalError("disk I/O error")

    monkeypatch.setattr(Ledger, "heartbeat", broken)
    monkeypatch.setattr(owner_mod, "HEARTBEAT_S", 0.01)
    monkeypatch.setattr(owner_mod, "FAIL_S", 0.05)
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)  # as under nohup: the main thread cannot be interrupted
    try:
        with pytest.raises(LeaseLost, match="could not be renewed"):
            execute_run(home, rid)
    finally:
        signal.signal(signal.SIGINT, before)
    with Ledger(home) as led:
        assert status_of(led.run(rid)) == "interrupted" and led.lease(rid) is None
        assert len(led.rollouts(rid)) < 40 * 9  # stopped, not run to the end
