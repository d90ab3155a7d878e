"""Python logging on the command line: nothing without -v or --log-file; -v shows a run's steps on
stderr; --log-file keeps a robot session's servo-bus traffic at debug level; a log file that cannot be
opened is one line, exit 2."""

import logging
import re

import pytest

from chelonia.cli import logs
from tests.conftest import run_cli
from tests.inprocess import run_here

LINE = re.compile(r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3} (DEBUG|INFO|WARNING|ERROR) [\w.]+: ")


def test_nothing_is_logged_without_the_options_and_v_shows_a_runs_steps(design_home, tmp_path):
    import shutil

    source, tag = design_home
    home = tmp_path / "home"
    shutil.copytree(source, home)
    quiet = run_cli("learn", tag, "--iterations", "1", "--rollouts", "2", home=home, check=True)
    assert not any(LINE.match(line) for line in quiet.stderr.splitlines())
    shown = run_cli("-v", "learn", tag, "--iterations", "1", "--rollouts", "2", "--seed", "1", home=home, check=True)
    lines = [line for line in shown.stderr.splitlines() if LINE.match(line)]
    assert [line.split(": ", 1)[0].split()[-2:] for line in lines] == [["INFO", "chelonia.jobs.loop"]] * 3
    assert "0 of 1 iterations done" in lines[0] and "iteration 0 done, mean policy" in lines[1]
    assert lines[2].endswith(": finished")
    assert only_null_handlers()  # the subprocess's, not ours: ours untouched


def only_null_handlers() -> bool:
    return all(isinstance(h, logging.NullHandler) for n in logs.LOGGERS for h in logging.getLogger(n).handlers)


def test_a_log_file_keeps_the_robot_sessions_bus_traffic_at_debug(tmp_path, home):
    pytest.importorskip("dynamixel_sdk")
    cv2 = pytest.importorskip("cv2")
    from hardware.camera import synthetic_frame
    from hardware.emulator import ServoEmulator
    from tests.hardware_world import START_PX

    frame = tmp_path / "frame.png"
    cv2.imwrite(str(frame), synthetic_frame(START_PX))
    log = tmp_path / "session.log"
    with ServoEmulator() as emu:
        out = run_cli("--log-file", str(log), "hardware", "check", "--port", emu.port, "--camera", str(frame),
                      "--json", home=home)
    assert out.returncode == 0, out.stderr
    assert not any(LINE.match(line) for line in out.stderr.splitlines())  # the file only, not the terminal
    lines = log.read_text().splitlines()
    assert lines and all(LINE.match(line) for line in lines)
    bus = [line for line in lines if " hardware.servo: " in line]
    assert any(f"INFO hardware.servo: bus {emu.port} open at 1000000 baud" in line for line in bus)
    for servo in (1, 2, 3, 4):
        assert any(f"DEBUG hardware.servo: servo {servo}: ping -> model 350" in line for line in bus), servo
        assert any(re.search(rf"DEBUG hardware.servo: servo {servo}: read \d+ \(\d bytes\) -> \d+", line) for line in bus)
    assert any("closed" in line for line in bus)
    # appended, not replaced
    with ServoEmulator() as emu:
        run_cli("--log-file", str(log), "hardware", "check", "--port", emu.port, "--camera", str(frame), "--json",
                home=home, check=True)
    assert len(log.read_text().splitlines()) > len(lines)


def test_a_retried_status_packet_is_a_warning_in_the_log(caplog):
    pytest.importorskip("dynamixel_sdk")
    from hardware.emulator import ServoEmulator
    from hardware.profiles import profile
    from hardware.servo import ServoBus

    with ServoEmulator() as emu, ServoBus(emu.port, profile("xl320")) as bus:
        emu.corrupt(3, packets=1)
        with caplog.at_level(logging.DEBUG, logger="hardware"):
            assert bus.ping(3) == 350
    warned = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warned) == 1 and "servo 3: ping: status packet corrupt, asking again (1 of 2)" in warned[0].getMessage()


def test_a_log_file_that_cannot_be_opened_is_one_line_exit_2(home, tmp_path):
    code, out, err = run_here("--log-file", str(tmp_path / "no" / "such" / "dir.log"), "runs", home=home)
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1 and "No such file or directory" in err


def test_configure_installs_on_our_loggers_only_and_reset_takes_them_away(tmp_path):
    logs.configure(2, tmp_path / "x.log")
    try:
        assert all(logging.getLogger(n).level == logging.DEBUG for n in logs.LOGGERS)
        assert logging.getLogger("numba").handlers == []
        logging.getLogger("learning.runner").debug("hello")
    finally:
        logs.reset()
    assert "DEBUG learning.runner: hello" in (tmp_path / "x.log").read_text()
    assert only_null_handlers()


def test_without_the_options_a_warning_of_the_bus_reaches_no_terminal(capfd):
    pytest.importorskip("dynamixel_sdk")
    from hardware.emulator import ServoEmulator
    from hardware.profiles import profile
    from hardware.servo import ServoBus

    with ServoEmulator() as emu, ServoBus(emu.port, profile("xl320")) as bus:
        emu.corrupt(3, packets=1)
        assert bus.ping(3) == 350
    assert "asking again" not in capfd.readouterr().err  # not through logging's last-resort handler either
