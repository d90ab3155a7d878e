"""The robot as an environment: for each rollout reset, ramp to the first pose, run the trajectory
on the servos, measure the distance with the camera, report the trial, log.

Safety (docs/references.md#hardware): every command is clipped to the joint limits in software and the same
limits are written to the servos' EEPROM; changes per step are rate-limited; the first pose is
reached by a slow ramp; a watchdog drops torque when the control loop stalls; torque goes off after
each trial, at interpreter exit and at once on SIGINT, SIGTERM and SIGHUP (a signal ignored when the
robot connected, as under nohup, stays ignored); the serial port is locked while in use. A trial
aborts on repeated bus errors, a servo fault, over-temperature or a lost marker — it is then invalid,
with its reason, never a reward of 0.

No trial is lost or repeated: a trial is reported (`on_trial`, which commits it to the ledger) the
moment it ends, with stop signals held back until that report is done; trial numbers continue the
trial log of the folder, so frames are never overwritten. Every trial is logged before motion and
after, flushed and synced to disk, with its frames.
"""
from __future__ import annotations

import atexit
import contextlib
import json
import os
import signal
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from hardware.camera import Camera, FrameSource, MarkerTracker, Scale, measure
from hardware.options import HardwareOptions, with_overrides
from hardware.profiles import profile as servo_profile
from hardware.reset import Reset, make_reset
from hardware.servo import BusError, JointMap, ServoBus, ServoFault, ramp
from learning.protocol import Rollouts, command_path
from learning.protocol import JOINTS
from learning.sim.morphology import Morphology

STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name))
EXTRA_HINT = "pip install 'chelonia[hardware]'"


class RobotUnavailable(RuntimeError):
    """The robot cannot be used as configured: a missing extra, a port, a servo, the camera, the reset."""


def require_extra() -> None:
    """RobotUnavailable naming the install command when the [hardware] extra is missing."""
    try:
        import cv2  # noqa: F401
        import dynamixel_sdk  # noqa: F401
        import serial  # noqa: F401
    except ImportError as e:
        raise RobotUnavailable(f"the robot needs the hardware extra ({e.name or 'a module'} is missing): "
                               f"{EXTRA_HINT}") from None


class Watchdog:
    """Calls `trip` if `feed` was not called for `timeout_s` while armed."""

    def __init__(self, timeout_s: float, trip):
        self.timeout_s = timeout_s
        self.trip = trip
        self.fed = time.monotonic()
        self.armed = False
        self.tripped = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True, name="watchdog")
        self._thread.start()

    def feed(self) -> None:
        self.fed = time.monotonic()

    def arm(self, on: bool) -> None:
        self.feed()
        self.armed = on

    def _watch(self) -> None:
        while not self._stop.wait(self.timeout_s / 4):
            if self.armed and time.monotonic() - self.fed > self.timeout_s:
                self.tripped = True
                self.armed = False
                self.trip()

    def stop(self) -> None:
        self._stop.set()


def next_trial_number(log_path: Path | None) -> int:
    """One more than the highest trial number in a trial log (0 for none); a torn last line is skipped."""
    if log_path is None or not log_path.exists():
        return 0
    highest = -1
    for line in log_path.read_text(errors="replace").splitlines():
        try:
            highest = max(highest, int(json.loads(line)["trial"]))
        except (ValueError, KeyError, TypeError):
            continue
    return highest + 1


@dataclass
class HardwareEnv:
    morphology: Morphology
    options: HardwareOptions = field(default_factory=HardwareOptions)
    bus: ServoBus | None = None
    camera: FrameSource | None = None
    resetter: Reset | None = None
    joint_names: tuple[str, ...] = JOINTS
    deterministic: bool = False
    trial_by_trial: bool = True  # rollout() reports each trial through on_trial as it ends

    @classmethod
    def create(cls, morphology: Morphology, **overrides) -> "HardwareEnv":
        require_extra()
        if "ids" in overrides:
            overrides["ids"] = tuple(overrides["ids"])
        return cls(morphology, with_overrides(**overrides))

    def __post_init__(self) -> None:
        o = self.options
        self.profile = servo_profile(o.profile)
        self.map = JointMap(self.profile, o.ids)
        self.limits = np.asarray(self.morphology.limits_rad, dtype=float)
        self.tracker = MarkerTracker(o.marker_id, o.marker_dict)
        self.scale = Scale.from_points(np.array(o.floor_px), np.array(o.floor_cm)) if o.floor_px else None
        self.connected = False
        self.watchdog: Watchdog | None = None
        self._previous: dict[int, Any] = {}
        self._holding = False
        self._pending: tuple[int, Any] | None = None
        self.set_log_dir(o.log_dir)

    @property
    def dt(self) -> float:
        return self.options.step_s

    def set_log_dir(self, log_dir: str | Path) -> None:
        """Where the trial log and frames go (a run's folder); trial numbers continue what is there."""
        self.log_path = Path(log_dir) / "trials.jsonl" if log_dir else None
        self.trials = next_trial_number(self.log_path)

    # connection -------------------------------------------------------------------------------------
    def connect(self) -> None:
        """Open and lock the port, check the servos, write the limits, open the camera and the reset;
        RobotUnavailable with what to do when one of them is not there."""
        if self.connected:
            return
        o = self.options
        if o.dry_run:
            raise RuntimeError("hardware: a dry run does not move the robot")
        try:
            if self.bus is None:
                self.bus = ServoBus(o.port, self.profile, o.ids, o.baud, o.latency_ms)
            if self.bus.port is None:
                self.bus.connect()
            models = {}
            for joint, i in zip(JOINTS, o.ids):
                try:
                    models[i] = self.bus.first_ping(i)
                except BusError as e:
                    raise RobotUnavailable(f"servo {i} ({joint}) does not answer on {o.port} at {o.baud} baud "
                                           f"({e}); check its power, wiring, ID and baud (`chelonia hardware "
                                           f"check`)") from None
            wrong = {i: m for i, m in models.items() if m != self.profile.model_number}
            if wrong:
                raise RobotUnavailable(f"servos {wrong} are not {self.profile.model} "
                                       f"(model {self.profile.model_number})")
            self.bus.write_limits(self.map.raw_limits(self.limits))
            if self.camera is None:
                self.camera = Camera(o.camera)
            if self.resetter is None:
                self.resetter = make_reset(o.reset, Path(o.reset_poses) if o.reset_poses else None)
        except (BusError, ServoFault, OSError, ValueError, RuntimeError) as e:
            self.close()
            if isinstance(e, RobotUnavailable):
                raise
            raise RobotUnavailable(str(e)) from None
        self.watchdog = Watchdog(o.watchdog_s, self.bus.torque_off_quietly)
        self._install_stop_handlers()
        atexit.register(self.close)
        self.connected = True

    def close(self) -> None:
        """Torque off, release the port, camera and reset, put the signal handlers back. Idempotent."""
        if self.watchdog is not None:
            self.watchdog.stop()
            self.watchdog = None
        if self.bus is not None:
            self.bus.torque_off_quietly()
        for part in (self.camera, self.resetter):
            if part is not None:
                with contextlib.suppress(Exception):
                    part.close()
        if self.bus is not None:
            self.bus.close()
        self._restore_stop_handlers()
        atexit.unregister(self.close)
        self.connected = False

    # stop signals -----------------------------------------------------------------------------------
    def _install_stop_handlers(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in STOP_SIGNALS:
            previous = signal.getsignal(sig)
            if previous is signal.SIG_IGN:  # e.g. SIGHUP under nohup: the user asked to keep running
                continue
            self._previous[sig] = previous
            signal.signal(sig, self._on_stop_signal)

    def _restore_stop_handlers(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for sig, previous in self._previous.items():
            signal.signal(sig, previous if previous is not None else signal.SIG_DFL)
        self._previous.clear()

    def _on_stop_signal(self, signum: int, frame) -> None:
        """Torque off at once; then stop the program — after the report of a trial that has just ended."""
        if self.watchdog is not None:
            self.watchdog.arm(False)
        if self.bus is not None:
            self.bus.torque_off_quietly()
        if self._holding:
            self._pending = (signum, frame)
            return
        self._stop(signum, frame)

    def _stop(self, signum: int, frame) -> None:
        previous = self._previous.get(signum)
        if callable(previous):
            previous(signum, frame)  # the program's own handler (Ctrl-C's KeyboardInterrupt, the CLI's stop)
        raise KeyboardInterrupt(f"stopped by signal {signum}")

    @contextlib.contextmanager
    def _signals_held(self) -> Iterator[None]:
        """Stop signals that arrive inside are acted on when it ends (torque goes off at once anyway)."""
        self._holding = True
        try:
            yield
        finally:
            self._holding = False
            pending, self._pending = self._pending, None
            if pending is not None:
                self._stop(*pending)

    # trials ---------------------------------------------------------------------------------------
    def plan(self, q: np.ndarray) -> np.ndarray:
        """The raw goals of one trajectory (T + 1, 4): clipped to the limits, rate-limited, closed —
        the path the simulator executes for the same targets."""
        path = command_path(np.asarray(q, dtype=float)[None], self.limits, np.radians(self.options.max_step_deg))
        return self.map.to_raw(path[0])

    def _log(self, record: dict[str, Any]) -> None:
        if self.log_path is None:
            return
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log_path, "a") as f:
            f.write(json.dumps(record, default=float) + "\n")
            f.flush()
            os.fsync(f.fileno())

    def _frame(self, n: int, which: str) -> tuple[np.ndarray, str | None]:
        frame = self.camera.still()
        if self.log_path is None:
            return frame, None
        import cv2

        path = self.log_path.parent / f"trial-{n:05d}-{which}.png"
        ok, png = cv2.imencode(".png", frame)
        if ok:
            with open(path, "xb") as f:  # a frame is evidence: never overwritten
                f.write(png.tobytes())
        return frame, str(path)

    def _health(self) -> tuple[list[dict], str | None]:
        states = [asdict(s) for s in self.bus.states()]
        for s in states:
            if s["temperature_c"] >= self.options.max_temperature_c:
                return states, f"over temperature: servo {s['id']} at {s['temperature_c']} °C"
            if s["hardware_error"]:
                return states, f"servo {s['id']} hardware error status {s['hardware_error']:#04x}"
        return states, None

    def _send(self, raw: np.ndarray) -> None:
        """One goal packet, retried on bus errors up to the limit."""
        for attempt in range(self.options.bus_error_limit):
            try:
                self.bus.sync_goal(raw)
                self.watchdog.feed()
                return
            except BusError:
                if attempt + 1 >= self.options.bus_error_limit:
                    raise

    def trial(self, q: np.ndarray, on_done: Callable[[float | None, bool, dict], None] | None = None
              ) -> tuple[float | None, bool, dict[str, Any]]:
        """Run one trajectory q (T, 4) rad: (reward, valid, info); `on_done` gets them the moment the
        trial has ended, before anything else happens."""
        self.connect()
        o = self.options
        n = self.trials
        self.trials += 1
        goals = self.plan(q)
        self._log({"trial": n, "stage": "before", "time": time.time(), "profile": o.profile,
                   "goals_raw": goals.tolist(), "limits_raw": self.map.raw_limits(self.limits).tolist()})
        info: dict[str, Any] = {"trial": n}
        try:
            self.resetter.reset(n)
            states, bad = self._health()
            info["before_states"] = states
            if bad:
                return self._done(n, None, False, bad, info, on_done)
            self.bus.torque(True)
            self.watchdog.arm(True)
            start = self.map.to_rad(self.bus.positions())
            for wp in ramp(start, self.map.to_rad(goals[0]), np.radians(o.ramp_deg)):
                self._send(self.map.to_raw(wp))
                time.sleep(o.ramp_s)
            time.sleep(max(o.step_s, o.ramp_s))
            before, info["before_frame"] = self._frame(n, "before")
            t_next = time.monotonic()
            for raw in goals[1:]:
                self._send(raw)
                t_next += o.step_s
                time.sleep(max(0.0, t_next - time.monotonic()))
            self.watchdog.arm(False)
            if self.watchdog.tripped:
                self.watchdog.tripped = False
                return self._done(n, None, False, "watchdog: the control loop stalled; torque was turned off",
                                  info, on_done)
            time.sleep(o.step_s)
            after, info["after_frame"] = self._frame(n, "after")
            states, bad = self._health()
            info["after_states"] = states
            self.bus.torque_off_quietly()  # limp between trials: the reset handles a robot that does not fight back
            if bad:
                return self._done(n, None, False, bad, info, on_done)
            m = measure(self.tracker, before, after, np.array(o.forward), self.scale,
                        None if self.scale is not None else o.marker_side_cm)
            info.update(m.info())
            if not m.valid:
                return self._done(n, None, False, m.reason, info, on_done)
            return self._done(n, m.forward_cm, True, None, info, on_done)
        except (BusError, ServoFault) as e:
            self.watchdog.arm(False)
            self.bus.torque_off_quietly()
            return self._done(n, None, False, str(e), info, on_done)
        except BaseException:  # a stop, or anything unexpected: the servos go limp first
            if self.watchdog is not None:
                self.watchdog.arm(False)
            self.bus.torque_off_quietly()
            raise

    def _done(self, n: int, reward: float | None, valid: bool, reason: str | None, info: dict[str, Any],
              on_done: Callable[[float | None, bool, dict], None] | None):
        """Report the trial, then log it; a stop signal meanwhile waits until both are done."""
        info["reason"] = reason
        with self._signals_held():
            try:
                if on_done is not None:
                    on_done(reward, valid, info)
            finally:
                self._log({"trial": n, "stage": "after", "time": time.time(), "valid": valid, "reward_cm": reward,
                           **{k: v for k, v in info.items() if k != "trial"}})
        return reward, valid, info

    def rollout(self, q: np.ndarray, rng: np.random.Generator,
                on_trial: Callable[[int, float | None, bool, dict], None] | None = None) -> Rollouts:
        """One trial per trajectory, in order (the robot is one); each reported to on_trial(h, ...) as it ends."""
        q = np.asarray(q, dtype=float)
        rewards, valid, info = [], [], []
        for h, traj in enumerate(q):
            report = (lambda r, ok, i, h=h: on_trial(h, r, ok, i)) if on_trial is not None else None
            r, ok, i = self.trial(traj, report)
            rewards.append(np.nan if r is None else r)
            valid.append(ok)
            info.append(i)
        return Rollouts(np.array(rewards), np.array(valid), info)
