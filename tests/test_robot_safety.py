"""Never lose a physical trial, and never leave the servos powered: interruptions at every trial
index, resumes that keep every attempt, stop signals from another process read off the emulator's
torque register, the serial port lock, and the robot's first hour on the command line."""
import json
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

pytest.importorskip("dynamixel_sdk")
pytest.importorskip("cv2")

from chelonia.store.ledger import Ledger  # noqa: E402
from chelonia.jobs.loop import LedgerLog, create_runs, execute_run  # noqa: E402
from hardware.camera import synthetic_frame  # noqa: E402
from hardware.emulator import ServoEmulator  # noqa: E402
from hardware.options import read_robot_file  # noqa: E402
from hardware.servo import BusError, ServoBus  # noqa: E402
from learning.runner import Runner, RunSpec  # noqa: E402
from tests.conftest import ROOT, run_cli, wait_until  # noqa: E402
from tests.hardware_world import START_PX, XL, robot  # noqa: E402

ITERATIONS, ROLLOUTS = 2, 2  # 3 trials per iteration (2 samples + the mean policy): 6 in all


@pytest.fixture
def emu():
    with ServoEmulator() as e:
        yield e


def new_ledger(tmp_path, run="hw"):
    ledger = Ledger(tmp_path / "home")
    ledger.add_run(run, "fa9958e9495c", "hardware", "groups", {}, 0, ITERATIONS, ROLLOUTS)
    return ledger


def committed(ledger):
    return len(ledger.rollouts("hw"))


def valid_trials(ledger):
    return len({(r["k"], r["n"]) for r in ledger.rollouts("hw") if r["valid"]})


class StopAfterCommit(LedgerLog):
    """The ledger log, with Ctrl-C arriving while the session's first valid trial is being committed."""

    def rollout(self, rec):
        if rec.valid and not getattr(self, "stopped", False):
            self.stopped = True
            os.kill(os.getpid(), signal.SIGINT)  # held by the robot until this commit is done
        super().rollout(rec)


def session(emu, tmp_path, ledger, stop=None, log_cls=LedgerLog, retries=2, hide_after_frames=()):
    """One learning session on the emulated robot, resuming what the ledger holds; True if it finished.
    `stop` = (phase, done[, count]): SIGINT at that phase of the first trial that starts once
    count(ledger) >= done (by default: trials of the run with a valid attempt)."""
    env, world = robot(emu, tmp_path / "trials")
    if stop is not None:
        phase, done, count = (*stop, valid_trials)[:3]
        world.stop_when = lambda now: now == phase and count(ledger) >= done
    world.hide_marker_at.update(hide_after_frames)
    log = log_cls(ledger, "hw")
    spec = RunSpec("groups", {"rollouts": ROLLOUTS}, iterations=ITERATIONS, rollouts=ROLLOUTS, seed=3, retries=retries)
    try:
        Runner(spec, env, log).run()
        return True, world
    except KeyboardInterrupt:
        world.torque_after_stop = emu.torques()  # before close(): the stop itself turned the servos off
        return False, world
    finally:
        env.close()


def assert_each_trial_once(rows):
    """Every trial of the run has exactly one valid attempt, its last; attempts count 0, 1, ... An
    invalid attempt (a lost marker; a missed reply, which a loaded machine can cause in the emulator)
    is retried by design, so extra invalid attempts are allowed; a second valid one is not."""
    by_trial = {}
    for r in rows:
        by_trial.setdefault((r["k"], r["n"]), []).append(r)
    assert sorted(by_trial) == [(k, n) for k in range(ITERATIONS) for n in range(ROLLOUTS + 1)]
    for attempts in by_trial.values():
        assert [r["attempt"] for r in attempts] == list(range(len(attempts)))
        assert [r["valid"] for r in attempts] == [0] * (len(attempts) - 1) + [1]
        assert all("status packet" in r["reason"] or "marker 0 not found" in r["reason"] for r in attempts[:-1])


def trial_log(tmp_path):
    return [json.loads(line) for line in (tmp_path / "trials" / "trials.jsonl").read_text().splitlines()]


@pytest.mark.parametrize("phase", ["reset", "motion", "commit"])
def test_an_interruption_at_every_trial_index_loses_and_repeats_nothing(emu, tmp_path, phase):
    ledger = new_ledger(tmp_path)
    total = ITERATIONS * (ROLLOUTS + 1)
    for index in range(total):  # interrupt trial `index` of the run, resume, interrupt the next ...
        if phase == "commit":
            done, world = session(emu, tmp_path, ledger, log_cls=StopAfterCommit)
        else:  # the trial stopped before runs first when resumed; the one after it is stopped
            done, world = session(emu, tmp_path, ledger, stop=(phase, index))
        assert not done
        if phase != "commit":  # torque is on only while the robot moves
            assert all(world.torque_at_stop.values()) == (phase == "motion")
        assert not any(world.torque_after_stop.values())  # the signal turned every servo off at once
        # every trial that ended is in the ledger, once; the interrupted one is not
        assert valid_trials(ledger) == index + (phase == "commit")
    done, _ = session(emu, tmp_path, ledger)
    assert done
    rows = ledger.rollouts("hw")
    assert_each_trial_once(rows)
    log = trial_log(tmp_path)
    numbers = [r["trial"] for r in log if r["stage"] == "before"]
    assert numbers == list(range(len(numbers)))  # trial numbers continue across the resumes
    interrupted = total if phase != "commit" else 0
    assert len(numbers) == len(rows) + interrupted  # every trial started was committed, or was the one stopped
    after = {r["trial"] for r in log if r["stage"] == "after"}
    assert {r["info"]["trial"] for r in rows} == after  # the ledger and the trial log agree
    frames = {str(p) for p in (tmp_path / "trials").glob("trial-*.png")}
    referenced = [r["info"][w] for r in rows for w in ("before_frame", "after_frame") if w in r["info"]]
    assert sorted(referenced) == sorted(frames)  # every frame kept, each belongs to one committed trial
    assert len(ledger.iterations("hw")) == ITERATIONS


def test_resuming_twice_keeps_every_attempt(emu, tmp_path):
    ledger = new_ledger(tmp_path)
    # sample 0 loses its marker (invalid, to be retried); sample 1 is interrupted mid-motion
    done, _ = session(emu, tmp_path, ledger, stop=("motion", 1, committed), hide_after_frames={1})
    assert not done
    first = ledger.rollouts("hw")
    assert [(r["n"], r["attempt"], r["valid"]) for r in first] == [(0, a, False) for a in range(len(first))]
    assert "marker 0 not found" in first[-1]["reason"]
    # resumed: sample 0's retry is attempt 1 and loses its marker too; then sample 1 is interrupted again
    done, _ = session(emu, tmp_path, ledger, stop=("reset", len(first) + 1, committed), hide_after_frames={1})
    assert not done
    second = ledger.rollouts("hw")
    assert second[:len(first)] == first and len(second) > len(first)  # kept as they were, and more
    assert [(r["n"], r["attempt"], r["valid"]) for r in second] == [(0, a, False) for a in range(len(second))]
    done, _ = session(emu, tmp_path, ledger, retries=6)
    assert done
    rows = ledger.rollouts("hw")
    assert rows[:len(second)] == second  # nothing replaced: every invalid attempt is still there, as it was
    assert_each_trial_once(rows)  # attempt numbers continued after the logged ones; one valid attempt each
    numbers = [r["trial"] for r in trial_log(tmp_path) if r["stage"] == "before"]
    assert numbers == list(range(len(numbers)))


def test_a_robot_run_commits_every_trial_with_synchronous_full(emu, design_home, tmp_path, monkeypatch):
    home = tmp_path / "home"
    shutil.copytree(design_home[0], home)
    with Ledger(home) as led:
        (rid,) = create_runs(led, design_home[1], "hardware", "groups", 0, 1, 1, 2)
    levels = []
    add = Ledger.add_rollout

    def spy(self, *args, **kw):
        levels.append(self.synchronous)
        return add(self, *args, **kw)

    monkeypatch.setattr(Ledger, "add_rollout", spy)
    env, _ = robot(emu, "")
    try:
        execute_run(home, rid, env=env)
    finally:
        env.close()
    assert levels == [2, 2, 2]  # FULL: each trial is on the disk before the next one starts
    assert len((home / "hardware" / rid / "trials.jsonl").read_text().splitlines()) == 6
    assert _only_run(home)["status"] == "finished"


def test_the_serial_port_is_locked_while_in_use(emu):
    with ServoBus(emu.port, XL):
        with pytest.raises(BusError, match="in use by another process"):
            ServoBus(emu.port, XL).connect()
    with ServoBus(emu.port, XL) as again:  # free once closed
        assert again.ping(1) == 350


# stop signals from outside, read off the emulator's torque register ----------------------------------
def _wait(predicate, timeout=60.0, every=0.005):
    return wait_until(predicate, timeout, every)


@pytest.fixture
def robot_home(emu, design_home, tmp_path):
    """A home with the design and a robot file for fast emulated trials; the camera sees a still marker."""
    import cv2

    home = tmp_path / "home"
    shutil.copytree(design_home[0], home)
    frame = tmp_path / "frame.png"
    cv2.imwrite(str(frame), synthetic_frame(START_PX))
    (home / "robot.toml").write_text("step_s = 0.05\nramp_s = 0.005\nramp_deg = 10.0\nmarker_side_cm = 5.0\nwatchdog_s = 3.0\nlatency_ms = 50.0\n")
    return home, design_home[1], frame


def start(home, *args):
    env = {**os.environ, "CHELONIA_HOME": str(home)}
    return subprocess.Popen([sys.executable, "-m", "chelonia", *args], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])  # SIGINT: the in-process tests above
def test_a_stop_signal_turns_the_servos_off_and_leaves_a_resumable_run(emu, robot_home, sig):
    home, tag, frame = robot_home
    proc = start(home, "learn", tag, "--env", "hardware", "--iterations", "1", "--rollouts", "3", "--json",
                 "--port", emu.port, "--camera", str(frame), "--reset", "manual:0")
    try:
        assert _wait(lambda: all(emu.torques().values()) or proc.poll() is not None), "torque never came on"
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(sig)
        t0 = time.monotonic()
        assert _wait(lambda: not any(emu.torques().values()), timeout=2.0)
        off_s = time.monotonic() - t0
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + sig, err
    assert off_s < 1.0
    assert err.strip().splitlines()[-1].endswith(f"resume with: chelonia learn --resume {_only_run(home)['id']}")
    row = _only_run(home)
    assert row["status"] == "interrupted"
    if sig == signal.SIGTERM:  # the robot's settings were stored with the run: resume needs no options
        done = json.loads(run_cli("learn", "--resume", row["id"], "--json", home=home, check=True).stdout)
        assert done["runs"][0]["status"] == "finished"
        db = sqlite3.connect(home / "chelonia.sqlite")
        rows = db.execute("SELECT n, attempt FROM rollouts WHERE run=? ORDER BY n, attempt", (row["id"],)).fetchall()
        assert rows == [(0, 0), (1, 0), (2, 0), (3, 0)]
        ev = json.loads(run_cli("eval", row["id"], "--env", "hardware", "--json", "--port", emu.port, "--camera",
                                str(frame), "--reset", "manual:0", home=home, check=True).stdout)
        assert len(ev["iterations"]) == 1 and ev["iterations"][0]["rewards"][0] == pytest.approx(0.0, abs=0.1)
        log = home / "hardware" / ev["eval"] / "trials.jsonl"
        assert [json.loads(line)["stage"] for line in log.read_text().splitlines()] == ["before", "after"]
        assert json.loads(log.read_text().splitlines()[0])["profile"] == "xl320"  # the design's servo profile


def _only_run(home):
    runs = json.loads(run_cli("runs", "--json", home=home, check=True).stdout)
    assert len(runs) == 1
    return runs[0]


@pytest.mark.parametrize("ending", ["sys.exit(0)", "raise RuntimeError('a bug')"])
def test_interpreter_exit_turns_the_servos_off(emu, tmp_path, ending):
    code = (f"import sys, time\nfrom hardware.robot import HardwareEnv, HardwareOptions\n"
            f"from learning.sim.morphology import default_morphology\n"
            f"env = HardwareEnv(default_morphology(), HardwareOptions(port={emu.port!r}), camera=object(), "
            f"resetter=object())\n"
            f"env.connect()\nenv.bus.torque(True)\nprint('on', flush=True)\ntime.sleep(0.3)\n{ending}\n")
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline().strip() == "on", proc.communicate()
    assert all(emu.torques().values())
    proc.communicate(timeout=60)
    assert not any(emu.torques().values())  # atexit: torque off though nobody closed the robot


# the robot's first hour -----------------------------------------------------------------------------
def test_nothing_is_recorded_until_the_robot_answers(emu, robot_home):
    home, tag, frame = robot_home
    emu.mute(2)
    out = run_cli("learn", tag, "--env", "hardware", "--port", emu.port, "--camera", str(frame), home=home)
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2 and len(lines) == 1 and "servo 2 (fin_right) does not answer" in lines[0]
    out = run_cli("learn", tag, "--env", "hardware", "--port", "/dev/no-such-adapter", home=home)
    assert out.returncode == 2 and "no such device; is the USB adapter" in out.stderr
    assert json.loads(run_cli("runs", "--json", home=home, check=True).stdout) == []


def test_hardware_check_fails_on_each_bad_item_and_writes_the_robot_file_it_verified(emu, robot_home, tmp_path):
    home, tag, frame = robot_home
    robot_file = tmp_path / "lab" / "robot.toml"

    def check(marker="0", *more):
        return run_cli("hardware", "check", "--robot", str(robot_file), "--port", emu.port, "--camera", str(frame),
                       "--baud", "1000000", "--ids", "1,2,3,4", "--marker-dict", "4x4_50", "--marker", marker,
                       "--marker-cm", "4.5", "--forward", "0,-1", "--reset", "manual:5",
                       "--floor", "100,100=0,0", "--floor", "500,100=40,0", "--floor", "500,400=40,30",
                       "--floor", "100,400=0,30", *more, home=home)

    emu.mute(2)
    out = check()
    assert out.returncode == 1 and "problem: servo 2 (fin_right): no good answer" in out.stderr
    assert not robot_file.exists()  # nothing written for a robot that failed
    emu.mute(2, False)
    emu.overheat(3)
    out = check()
    assert out.returncode == 1 and "servo 3 (base_left): 80 °C, at or over the 60 °C limit" in out.stderr
    emu.servos[3].table[XL.control.present_temperature] = 31
    emu.servos[3].table[XL.control.hardware_error] = 0
    out = check("7")
    assert out.returncode == 1 and "marker 7 (DICT_4X4_50) not in the camera frame" in out.stderr
    out = check("0", "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["robot_file"] == str(robot_file)
    saved = read_robot_file(robot_file)
    assert saved["port"] == emu.port and saved["camera"] == str(frame) and saved["ids"] == [1, 2, 3, 4]
    assert saved["marker_dict"] == "DICT_4X4_50" and saved["marker_side_cm"] == 4.5 and saved["forward"] == [0.0, -1.0]
    assert saved["floor_px"][2] == [500.0, 400.0] and saved["floor_cm"][2] == [40.0, 30.0]
    assert saved["reset"] == "manual:5" and saved["baud"] == 1_000_000
    bad = run_cli("hardware", "check", "--robot", str(robot_file), "--floor", "1,1=0,0", home=home)
    assert bad.returncode == 2 and "needs four image/floor point pairs" in bad.stderr
    # learning takes the verified file: its port and camera, no options needed
    out = run_cli("learn", tag, "--env", "hardware", "--robot", str(robot_file), "--iterations", "1", "--rollouts",
                  "2", "--reset", "manual:0", "--json", home=home)
    assert out.returncode == 0, out.stderr
    assert _only_run(home)["status"] == "finished"


def test_the_ur_reset_names_its_extra_verbatim(emu, robot_home, tmp_path):
    import importlib.util

    if importlib.util.find_spec("rtde_control") is not None:
        pytest.skip("ur-rtde is installed here")
    home, tag, frame = robot_home
    poses = tmp_path / "poses.json"
    poses.write_text("{}")
    out = run_cli("learn", tag, "--env", "hardware", "--port", emu.port, "--camera", str(frame),
                  "--reset", "ur:192.168.1.10", home=home)
    assert out.returncode == 2 and "reset_poses" in out.stderr  # the poses file is part of the setting
    (home / "robot.toml").write_text(f"reset_poses = {json.dumps(str(poses))}\n")
    out = run_cli("learn", tag, "--env", "hardware", "--port", emu.port, "--camera", str(frame),
                  "--reset", "ur:192.168.1.10", home=home)
    assert out.returncode == 2
    assert out.stderr == "error: reset ur: needs ur-rtde (pip install 'chelonia[ur]')\n"
    assert json.loads(run_cli("runs", "--json", home=home, check=True).stdout) == []
