"""An emulated world for the hardware stack: the servo emulator's goals drive the simulator, and a
synthetic camera renders the marker where the emulated robot went. Test support only."""
from __future__ import annotations

import os
import signal

import numpy as np

from hardware.camera import synthetic_frame
from hardware.emulator import SYNC_WRITE, ServoEmulator
from hardware.profiles import profile
from hardware.robot import HardwareEnv, HardwareOptions
from hardware.servo import JointMap
from learning.sim.crawler import Crawler
from learning.sim.media import medium
from learning.sim.morphology import Morphology, default_morphology

PX_PER_CM = 8.0
START_PX = (120.0, 240.0)
XL = profile("xl320")
M = default_morphology()
# fast motion for tests; the marker side makes the synthetic frames' pixels come out in cm
# watchdog_s and latency_ms: long enough that the emulator on a machine busy with other tests answers in
# time and the watchdog never trips (its own test sets 0.1)
FAST = dict(step_s=0.004, ramp_s=0.001, ramp_deg=10.0, watchdog_s=3.0, latency_ms=50.0,
            marker_side_cm=60.0 / PX_PER_CM)


class EmulatedWorld:
    """A FrameSource (still(), close()) and a Reset (reset(), close()) in one."""

    def __init__(self, emulator: ServoEmulator, morphology: Morphology, joint_map: JointMap):
        self.emu = emulator
        self.map = joint_map
        self.crawler = Crawler(morphology, medium("poppy"))
        self.x_cm = 0.0
        self.mark = len(emulator.wire)  # what the bus carried before this world began is not its motion
        self.calls = 0
        self.hide_marker_at: set[int] = set()  # still() calls that show no marker
        self.moved: list[float] = []
        self.on_reset = None  # fault injection: called with the trial number
        self.trial = -1  # the trial being run
        self.stop_when = None  # fault injection: stop_when(phase) -> True sends this process SIGINT there
        self.torque_at_stop: dict[int, bool] = {}
        self.lose_marker_when = None  # fault injection: called with a trial's raw goals; True hides the marker after it

    def _stop_here(self, phase: str) -> None:
        """phase: "reset" (before the trial moves) or "motion" (ramped to the first pose, torque on)."""
        if self.stop_when is not None and self.stop_when(phase):
            self.stop_when = None
            self.torque_at_stop = self.emu.torques()
            os.kill(os.getpid(), signal.SIGINT)  # as Ctrl-C would

    def goals_since_mark(self) -> np.ndarray:
        out = []
        for packet in self.emu.wire[self.mark:]:
            if packet[7] != SYNC_WRITE:
                continue
            body = packet[8:-2]
            size = body[2] | (body[3] << 8)
            goals = {}
            for i in range(4, len(body), size + 1):
                goals[body[i]] = body[i + 1] | (body[i + 2] << 8)
            out.append([goals[i] for i in self.map.ids])
        self.mark = len(self.emu.wire)
        return np.array(out)

    def still(self) -> np.ndarray:
        n = self.calls
        self.calls += 1
        goals = self.goals_since_mark()
        if n % 2 == 1 and len(goals) > 2:  # after a trial: the trajectory's goals (and the closing one)
            q = self.map.to_rad(goals[:-1])
            q = np.clip(q, self.crawler.limits[:, 0], self.crawler.limits[:, 1])
            dx = float(self.crawler.simulate(q[None]).reward[0])
            self.x_cm += dx
            self.moved.append(dx)
            if self.lose_marker_when is not None and self.lose_marker_when(goals):
                self.hide_marker_at.add(n)
        if n % 2 == 0:
            self._stop_here("motion")  # the before frame: ramped to the first pose, torque on
        if n in self.hide_marker_at:
            return synthetic_frame((-500.0, -500.0))
        return synthetic_frame((START_PX[0] + PX_PER_CM * self.x_cm, START_PX[1]), side_px=60.0,
                               rng=np.random.default_rng(n))

    def reset(self, trial: int) -> None:
        self.x_cm = 0.0
        self.trial = trial
        if self.on_reset is not None:
            self.on_reset(trial)
        self._stop_here("reset")

    def close(self) -> None:
        pass


def robot(emu: ServoEmulator, log_dir, **opts) -> tuple[HardwareEnv, EmulatedWorld]:
    """The robot on the emulator, its camera and reset the emulated world."""
    world = EmulatedWorld(emu, M, JointMap(XL))
    env = HardwareEnv(M, HardwareOptions(port=emu.port, log_dir=str(log_dir), **{**FAST, **opts}),
                      camera=world, resetter=world)
    return env, world
