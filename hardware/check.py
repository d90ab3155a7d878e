"""`chelonia hardware check`: is the robot ready? Every servo answers as the right model, below its
temperature limit, inside its own voltage limits and without a hardware error; the camera gives a
frame with the marker in it; the reset can be made. Each failing item becomes one problem line."""
from __future__ import annotations

from typing import Any

import numpy as np

from hardware.camera import Camera, MarkerTracker, Scale
from hardware.options import JOINTS, HardwareOptions
from hardware.profiles import profile as servo_profile
from hardware.reset import make_reset
from hardware.robot import RobotUnavailable, require_extra
from hardware.servo import BusError, ServoBus, ServoFault


def _servo(bus: ServoBus, options: HardwareOptions, servo_id: int, joint: str) -> tuple[dict[str, Any], list[str]]:
    prof = bus.profile
    name = f"servo {servo_id} ({joint})"
    try:
        model = bus.ping(servo_id)
        state = bus.state(servo_id)
        low, high = (bus.read(servo_id, a, 1) / 10.0 for a in (prof.control.min_voltage, prof.control.max_voltage))
        limits = [bus.read(servo_id, prof.control.cw_limit, 2), bus.read(servo_id, prof.control.ccw_limit, 2)]
    except (BusError, ServoFault) as e:
        return {"error": str(e)}, [f"{name}: no good answer ({e}); check its power, wiring, ID and baud"]
    report = {"model": model, "limits_raw": limits, "temperature_c": state.temperature_c,
              "voltage_v": state.voltage_v, "voltage_limits_v": [low, high], "hardware_error": state.hardware_error}
    problems = []
    if model != prof.model_number:
        problems.append(f"{name}: model {model}, not a {prof.model} (model {prof.model_number})")
    if state.temperature_c >= options.max_temperature_c:
        problems.append(f"{name}: {state.temperature_c} °C, at or over the {options.max_temperature_c} °C limit")
    if not low <= state.voltage_v <= high:
        problems.append(f"{name}: supply {state.voltage_v:.1f} V outside its limits {low:.1f}–{high:.1f} V")
    if state.hardware_error:
        problems.append(f"{name}: hardware error status {state.hardware_error:#04x}")
    return report, problems


def _camera(options: HardwareOptions) -> tuple[dict[str, Any], list[str]]:
    try:
        cam = Camera(options.camera)
        try:
            frame = cam.still()
        finally:
            cam.close()
    except OSError as e:
        return {"found": False, "error": str(e)}, [f"camera {options.camera!r}: {e}"]
    found = MarkerTracker(options.marker_id, options.marker_dict).detect(frame)
    if found is None:
        return {"found": False}, [f"marker {options.marker_id} ({options.marker_dict}) not in the camera frame"]
    out: dict[str, Any] = {"found": True, "center_px": [float(v) for v in found.center], "side_px": found.side_px,
                           "frame_px": [int(frame.shape[1]), int(frame.shape[0])]}
    if options.floor_px:
        scale = Scale.from_points(np.array(options.floor_px), np.array(options.floor_cm))
        out["center_cm"] = [float(v) for v in scale.to_cm(found.center)[0]]
    else:
        out["cm_per_px"] = options.marker_side_cm / found.side_px
    return out, []


def check_robot(options: HardwareOptions) -> dict[str, Any]:
    """The check's report: servos, marker, reset, problems, ok. RobotUnavailable when there is no bus
    to check at all (the extra is missing, the port cannot be opened)."""
    require_extra()
    prof = servo_profile(options.profile)
    report: dict[str, Any] = {"port": options.port, "baud": options.baud, "profile": options.profile,
                              "servos": {}, "problems": []}
    try:
        bus = ServoBus(options.port, prof, options.ids, options.baud, options.latency_ms).connect()
    except (BusError, ValueError) as e:
        raise RobotUnavailable(str(e)) from None
    with bus:
        for joint, i in zip(JOINTS, options.ids):
            report["servos"][str(i)], problems = _servo(bus, options, i, joint)
            report["problems"] += problems
    report["marker"], problems = _camera(options)
    report["problems"] += problems
    try:
        make_reset(options.reset, options.reset_poses or None).close()
        report["reset"] = {"ok": True, "mode": options.reset}
    except (RuntimeError, ValueError, OSError) as e:
        report["reset"] = {"ok": False, "mode": options.reset, "error": str(e)}
        report["problems"].append(f"reset {options.reset}: {e}")
    report["ok"] = not report["problems"]
    return report
