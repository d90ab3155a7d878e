"""The servo bus as it comes up: the first ping of a freshly connected bus asked again like a lost status
packet, and `chelonia hardware scan`, which lists which ids answer at which baud (on the emulator, whose
servos answer only at their own rate)."""
import json

import pytest

pytest.importorskip("dynamixel_sdk")
pytest.importorskip("cv2")

from hardware.emulator import ServoEmulator  # noqa: E402
from hardware.servo import RETRIES, BusError, ServoBus  # noqa: E402
from tests.hardware_world import XL, robot  # noqa: E402
from tests.inprocess import run_here  # noqa: E402


@pytest.fixture
def emu():
    with ServoEmulator(ids=(1, 2, 3, 4, 7)) as e:
        e.servos[7].baud = 57_600
        yield e


def test_the_first_ping_of_a_fresh_bus_is_asked_again(emu):
    lost = RETRIES + 3  # more lost answers than one ping asks for
    emu.drop(2, lost)
    with ServoBus(emu.port, XL) as bus, pytest.raises(BusError, match="servo 2"):
        bus.ping(2)  # a plain ping gives up after RETRIES more asks
    emu.drop(1, lost)
    with ServoBus(emu.port, XL) as bus:
        assert bus.first_ping(1) == 350
    emu.drop(3, lost)
    env, _ = robot(emu, "", ids=(1, 2, 3, 4))
    try:
        env.connect()  # the robot's connection pings each servo the same way
        assert env.connected
    finally:
        env.close()
    emu.mute(4)
    with ServoBus(emu.port, XL) as bus, pytest.raises(BusError, match="servo 4"):
        bus.first_ping(4, settle_s=0.2)  # a servo that never answers is still silent


def test_hardware_scan_lists_the_ids_that_answer_at_each_baud(emu, tmp_path):
    code, out, err = run_here("hardware", "scan", "--port", emu.port, "--baud", "57600", "--baud", "115200",
                              "--baud", "1000000", "--json", home=tmp_path)
    assert code == 0, err
    found = {r["baud"]: r["ids"] for r in json.loads(out)["scan"]}
    assert found == {57600: [7], 115200: [], 1000000: [1, 2, 3, 4]}
    assert json.loads(out)["scan"][2]["models"] == {"1": 350, "2": 350, "3": 350, "4": 350}
    code, out, err = run_here("hardware", "scan", "--port", emu.port, "--baud", "1000000", "--ids", "2-3",
                              home=tmp_path)
    assert code == 0 and "2,3" in out and "1,2" not in out, out
    for args, needle in ((["--ids", "1-999"], "--ids"), (["--baud", "7"], "--baud"), (["--profile", "nope"],
                                                                                      "--profile")):
        code, _, err = run_here("hardware", "scan", "--port", emu.port, *args, home=tmp_path)
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and needle in lines[0], (args, err)
    for i in emu.servos:
        emu.mute(i)
    code, _, err = run_here("hardware", "scan", "--port", emu.port, "--baud", "1000000", home=tmp_path)
    assert code == 1 and "no servo answers" in err
    assert not any(tmp_path.iterdir())  # a scan writes nothing
