"""The robot side against real protocols: the Dynamixel SDK talking to an emulator on a pty,
OpenCV marker detection on synthetic frames, and HardwareEnv running learning on both."""
import json
import time

import numpy as np
import pytest

pytest.importorskip("dynamixel_sdk")
pytest.importorskip("cv2")

from hardware.camera import MarkerTracker, Scale, measure, synthetic_frame  # noqa: E402
from hardware.emulator import SYNC_WRITE, ServoEmulator, crc16  # noqa: E402
from hardware.profiles import profile  # noqa: E402
from hardware.reset import ManualReset, make_reset  # noqa: E402
from hardware.servo import RETRIES, BusError, JointMap, ServoBus, ServoFault  # noqa: E402
from learning.sim.morphology import default_morphology  # noqa: E402
from tests.conftest import run_cli  # noqa: E402
from tests.hardware_world import PX_PER_CM, START_PX  # noqa: E402
from tests.hardware_world import robot as emulated_robot  # noqa: E402

XL = profile("xl320")
M = default_morphology()


@pytest.fixture
def emu():
    with ServoEmulator() as e:
        yield e


@pytest.fixture
def bus(emu):
    with ServoBus(emu.port, XL) as b:
        yield b


# the bus --------------------------------------------------------------------------------------------
def test_ping_reads_model_numbers(bus):
    assert bus.models() == {1: 350, 2: 350, 3: 350, 4: 350}


def test_sync_write_puts_all_four_goals_in_one_packet(bus, emu):
    before = len(emu.wire)
    bus.sync_goal([600, 401, 700, 300])
    time.sleep(0.05)
    packets = [p for p in emu.wire[before:] if p[7] == SYNC_WRITE]
    assert len(packets) == 1
    p = packets[0]
    assert p[:5] == bytes([0xFF, 0xFF, 0xFD, 0x00, 0xFE])  # header, broadcast ID
    assert p[8:12] == bytes([30, 0, 2, 0])  # goal position address 30, 2 bytes each
    assert p[12:-2] == bytes([1, 0x58, 0x02, 2, 0x91, 0x01, 3, 0xBC, 0x02, 4, 0x2C, 0x01])
    assert int.from_bytes(p[-2:], "little") == crc16(p[:-2])


def test_servos_move_toward_their_goals(bus):
    bus.torque(True)
    bus.sync_goal([600, 400, 700, 300])
    time.sleep(0.3)
    assert np.abs(bus.positions() - [600, 400, 700, 300]).max() <= 1


def test_limits_go_to_eeprom_and_clip_the_goal(bus):
    bus.write_limits([[300, 700]] * 4)
    assert bus.read_limits() == {i: (300, 700) for i in (1, 2, 3, 4)}
    bus.torque(True)
    with pytest.raises(ServoFault, match="not available"):  # EEPROM is locked while torque is on
        bus.write(1, XL.control.cw_limit, 0, 2)
    bus.sync_goal([900, 900, 100, 100])
    time.sleep(0.3)
    assert list(bus.positions()) == [700, 700, 300, 300]


def test_a_status_packet_lost_once_is_asked_for_again(bus, emu):
    emu.corrupt(3, packets=RETRIES)
    assert bus.ping(3) == 350 and bus.errors == 0
    emu.corrupt(3, packets=1)
    assert bus.read(3, XL.control.present_position, 2) >= 0


def test_faults_are_reported_not_hidden(bus, emu):
    emu.mute(2)
    with pytest.raises(BusError, match="servo 2: ping: .*no status packet"):
        bus.ping(2)
    emu.mute(2, False)
    emu.corrupt(3, packets=RETRIES + 1)  # corrupted every time it is asked
    with pytest.raises(BusError, match="servo 3: ping: .*Incorrect status packet"):
        bus.ping(3)
    emu.overheat(4)
    state = bus.state(4)
    assert state.temperature_c == 80 and state.hardware_error & 0x02 and 4 in bus.alerts


def test_joint_map_converts_with_the_profile_units():
    jm = JointMap(XL)
    assert XL.degrees_per_unit == pytest.approx(300 / 1023)
    raw = jm.to_raw(np.radians([[0.0, 0.0, 30.0, 30.0]]))[0]
    assert raw[0] == 512 and raw[2] == 512 + round(30 / XL.degrees_per_unit) and raw[3] == 512 - round(30 / XL.degrees_per_unit)
    q = np.radians([[10.0, -20.0, 5.0, 40.0]])
    assert jm.to_rad(jm.to_raw(q)) == pytest.approx(q, abs=np.radians(XL.degrees_per_unit))


# the camera -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("angle,blur,noise", [(0, 0, 0), (23, 0, 0), (-40, 1.5, 0), (65, 1.0, 6.0)])
def test_marker_displacement_within_one_pixel(angle, blur, noise):
    tracker = MarkerTracker()
    rng = np.random.default_rng(5)
    for _ in range(3):
        a = rng.uniform([200, 180], [440, 300])  # the marker well inside the view, as a camera is set up
        d = rng.uniform(-60, 60, 2)
        before = synthetic_frame(tuple(a), angle, 70, blur=blur, noise=noise, rng=rng)
        after = synthetic_frame(tuple(a + d), angle + 7, 70, blur=blur, noise=noise, rng=rng)
        m = measure(tracker, before, after, np.array([1.0, 0.0]))
        assert m.valid
        assert abs(m.forward_px - d[0]) < 1.0 and abs(m.distance_px - np.linalg.norm(d)) < 1.0


def test_a_missing_marker_makes_the_trial_invalid_with_a_reason():
    tracker = MarkerTracker()
    m = measure(tracker, synthetic_frame((200, 200)), synthetic_frame((-500, -500)), np.array([1.0, 0.0]))
    assert not m.valid and "not found in the frame after" in m.reason and m.forward_px is None


def test_pixels_to_cm_by_homography_and_by_marker_side():
    img = np.array([[100, 100], [500, 100], [500, 400], [100, 400]], float)
    floor = np.array([[0, 0], [40, 0], [40, 30], [0, 30]], float)  # 10 px per cm
    tracker = MarkerTracker()
    m = measure(tracker, synthetic_frame((200, 200)), synthetic_frame((250, 200)), np.array([1.0, 0.0]),
                Scale.from_points(img, floor))
    assert m.forward_cm == pytest.approx(5.0, abs=0.1)
    m2 = measure(tracker, synthetic_frame((200, 200), side_px=80), synthetic_frame((280, 200), side_px=80),
                 np.array([1.0, 0.0]), marker_side_cm=4.0)
    assert m2.forward_cm == pytest.approx(4.0, abs=0.1)


# the robot ------------------------------------------------------------------------------------------
def robot(emu, tmp_path, **opts):
    return emulated_robot(emu, tmp_path / "trials", **opts)


def gait():
    t = np.arange(20)
    q = np.zeros((20, 4))
    q[:, 2] = q[:, 3] = 0.5 * np.cos(4 * np.pi * t / 20)
    q[:, 0] = q[:, 1] = M.neutral_rad[0] - 0.4 * np.sin(4 * np.pi * t / 20)
    return q


def test_a_trial_measures_where_the_emulated_robot_went(emu, tmp_path):
    env, world = robot(emu, tmp_path)
    try:
        out = env.rollout(gait()[None], np.random.default_rng(0))
    finally:
        env.close()
    assert out.valid[0] and world.moved[0] > 2.0
    assert out.rewards[0] == pytest.approx(world.moved[0], abs=1.0 / PX_PER_CM + 0.02 * world.moved[0])
    log = [json.loads(line) for line in (tmp_path / "trials" / "trials.jsonl").read_text().splitlines()]
    assert [r["stage"] for r in log] == ["before", "after"] and log[1]["valid"] and log[0]["goals_raw"]
    assert (tmp_path / "trials" / "trial-00000-before.png").exists()
    assert emu.servos[1].table[XL.control.torque_enable] == 0  # torque off after close


def test_a_learning_iteration_on_the_robot_with_faults(emu, tmp_path):
    from chelonia.store.ledger import Ledger
    from chelonia.jobs.loop import LedgerLog
    from learning.runner import Runner, RunSpec

    env, world = robot(emu, tmp_path)

    def faults(trial):
        if trial == 1:
            emu.mute(2)  # servo 2 stops answering during this trial's ramp
        elif trial == 2:
            emu.mute(2, False)
            emu.overheat(4)
        elif trial == 3:
            emu.servos[4].table[XL.control.present_temperature] = 31
            emu.servos[4].table[XL.control.hardware_error] = 0
            world.hide_marker_at.add(world.calls + 1)  # the marker is lost in the after frame

    world.on_reset = faults
    ledger = Ledger(tmp_path / "home")
    ledger.add_run("hw", default_morphology().name, "hardware", "groups", {}, 0, 1, 4)
    spec = RunSpec("groups", {"rollouts": 4}, iterations=1, rollouts=4, seed=3, retries=2)
    try:
        Runner(spec, env, LedgerLog(ledger, "hw")).run()
    finally:
        env.close()
    rows = ledger.rollouts("hw")
    reasons = [r["reason"] for r in rows if not r["valid"]]
    assert any("no status packet" in r for r in reasons)
    assert any("over temperature: servo 4" in r for r in reasons)
    assert any("marker 0 not found" in r for r in reasons)
    final = {}
    for r in rows:
        final[r["n"]] = r
    assert sorted(final) == [0, 1, 2, 3, 4]  # four samples and the mean policy, all in the ledger
    assert all(final[n]["valid"] for n in final)  # each failure was retried until it worked
    assert all(r["reward"] is None for r in rows if not r["valid"])  # invalid is never a reward of 0
    assert len(ledger.iterations("hw")) == 1


def test_the_watchdog_turns_torque_off_when_the_loop_stalls(emu, tmp_path):
    env, world = robot(emu, tmp_path, watchdog_s=0.1)
    env.connect()
    env.bus.torque(True)
    env.watchdog.arm(True)
    time.sleep(0.4)
    assert env.watchdog.tripped and emu.servos[1].table[XL.control.torque_enable] == 0
    env.close()


def test_commands_are_clipped_and_rate_limited(emu, tmp_path):
    env, _ = robot(emu, tmp_path, max_step_deg=10.0)
    q = np.zeros((4, 4))
    q[1:, 2] = 3.0  # far beyond the base limit, in one step
    goals = env.plan(q)
    lim = env.map.raw_limits(env.limits)
    assert np.all((goals >= lim[:, 0]) & (goals <= lim[:, 1]))
    assert np.max(np.abs(np.diff(goals[:, 2]))) <= round(10.0 / XL.degrees_per_unit) + 1
    env.close()


def test_manual_reset_and_ur_reset_without_its_package():
    asked = []
    ManualReset(ask=asked.append).reset(3)
    assert "trial 3" in asked[0]
    slept = []
    ManualReset(countdown_s=2.5, say=lambda m: None, sleep=slept.append).reset(1)
    assert sum(slept) == pytest.approx(2.5)
    with pytest.raises(RuntimeError, match="ur-rtde"):
        make_reset("ur:192.168.1.10")
    with pytest.raises(ValueError, match="manual"):
        make_reset("robot-arm")


# the command line ---------------------------------------------------------------------------------
def test_hardware_check_and_dry_run_on_the_cli(emu, home, tmp_path):
    import cv2

    frame = tmp_path / "frame.png"
    cv2.imwrite(str(frame), synthetic_frame(START_PX))
    out = run_cli("hardware", "check", "--port", emu.port, "--camera", str(frame), "--json", home=home, check=True)
    data = json.loads(out.stdout)
    assert data["servos"]["1"]["model"] == 350 and len(data["servos"]) == 4 and data["marker"]["found"]
    assert data["ok"]
    tag = json.loads(run_cli("design", "new", "--json", home=home, check=True).stdout)["tag"]
    dry = json.loads(run_cli("learn", tag, "--env", "hardware", "--dry-run", "--json", home=home, check=True).stdout)
    assert len(dry["trajectories_raw"]) == 20 and len(dry["trajectories_raw"][0]) == 21
    assert len(dry["limits_raw"]) == 4
    assert json.loads(run_cli("runs", "--json", home=home, check=True).stdout) == []  # nothing ran
    bad = run_cli("hardware", "check", "--port", "/dev/nonexistent-tty", "--camera", str(frame), home=home)
    assert bad.returncode == 2 and "no such device" in bad.stderr
