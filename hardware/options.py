"""What a lab sets about its robot — servo bus, camera, marker, floor, reset, motion limits — checked
in one place, and the TOML robot file that keeps it (`chelonia hardware check` writes the file it
verified; learning and evaluation read it).

    port = "/dev/ttyUSB0"
    baud = 1000000
    ids = [1, 2, 3, 4]                 # fin_left, fin_right, base_left, base_right
    camera = "0"                       # capture index, video/image file or stream URL
    reset = "manual"                   # manual | manual:SECONDS | ur:ADDRESS (with reset_poses)
    marker_dict = "DICT_4X4_50"
    marker_id = 0
    marker_side_cm = 5.0
    forward = [1.0, 0.0]               # the robot's forward direction in the image
    floor_px = [[100, 100], [500, 100], [500, 400], [100, 400]]   # four image points ...
    floor_cm = [[0, 0], [40, 0], [40, 30], [0, 30]]               # ... and where they lie on the floor
"""
from __future__ import annotations

import dataclasses
import math
import os
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hardware.profiles import PROFILES
from hardware.servo import ADAPTER_LATENCY_MS
from learning.protocol import JOINTS


# the baud rates the Dynamixel SDK's port handler accepts (dynamixel_sdk.PortHandler.getCFlagBaud)
BAUDS = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000, 1152000,
         2000000, 2500000, 3000000, 3500000, 4000000)
# OpenCV's predefined ArUco/AprilTag dictionaries and how many markers each holds (cv2.aruco)
MARKER_DICTS = {f"DICT_{b}X{b}_{n}": n for b in (4, 5, 6, 7) for n in (50, 100, 250, 1000)} | {
    "DICT_ARUCO_ORIGINAL": 1024, "DICT_APRILTAG_16H5": 30, "DICT_APRILTAG_25H9": 35,
    "DICT_APRILTAG_36H10": 2320, "DICT_APRILTAG_36H11": 587, "DICT_ARUCO_MIP_36H12": 250}
MAX_SERVO_ID = 252  # Dynamixel IDs 0..252; 253+ are reserved and 254 is broadcast (ROBOTIS e-Manual)


@dataclass(frozen=True)
class HardwareOptions:
    port: str = "/dev/ttyUSB0"
    baud: int = 1_000_000  # the XL-320's factory rate (ROBOTIS e-Manual)
    ids: tuple[int, ...] = (1, 2, 3, 4)  # servo IDs in joint order
    camera: str = "0"  # capture device index, a video/image file, or a stream URL
    reset: str = "manual"  # manual | manual:SECONDS | ur:ADDRESS
    reset_poses: str = ""  # the UR arm's poses file (JSON), for reset = ur:ADDRESS
    profile: str = "xl320"
    marker_dict: str = "DICT_4X4_50"
    marker_id: int = 0
    marker_side_cm: float = 5.0
    forward: tuple[float, float] = (1.0, 0.0)  # the robot's forward direction in the image
    floor_px: tuple = ()  # four image points ...
    floor_cm: tuple = ()  # ... and where they are on the floor (cm): a homography
    step_s: float = 0.1  # time per trajectory step
    ramp_deg: float = 3.0  # largest joint change per ramp waypoint
    ramp_s: float = 0.05  # time per ramp waypoint
    max_step_deg: float = 40.0  # largest joint change between two trajectory steps
    watchdog_s: float = 1.0  # torque off if the control loop is silent this long during motion
    max_temperature_c: int = 60
    bus_error_limit: int = 3  # consecutive bus errors that abort a trial
    latency_ms: float = ADAPTER_LATENCY_MS  # a status packet is awaited 2x this + 2 ms
    log_dir: str = ""  # trial log and frames; empty: no files
    dry_run: bool = False

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _checked(f.name, getattr(self, f.name)))
        if bool(self.floor_px) != bool(self.floor_cm):
            raise ValueError("robot floor_px and floor_cm go together: four image points and their four floor points")
        if self.reset.startswith("ur:") and not self.reset_poses:
            raise ValueError(f"robot reset = {self.reset!r}: needs reset_poses, the arm's poses file "
                             f"(pick, lift, park, smooth, place)")

    def robot_file(self) -> dict[str, Any]:
        """The settings a robot file keeps (everything but where this run logs and dry runs)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name in ROBOT_FILE_KEYS}


ROBOT_FILE_KEYS = tuple(f.name for f in dataclasses.fields(HardwareOptions) if f.name not in ("log_dir", "dry_run"))
NUMBER_RANGES = {  # name: (lowest, highest, lowest allowed itself)
    "marker_side_cm": (0.0, 100.0, False), "step_s": (0.0, 10.0, False), "ramp_deg": (0.0, 90.0, False),
    "ramp_s": (0.0, 10.0, True), "max_step_deg": (0.0, 180.0, False), "watchdog_s": (0.0, 60.0, False),
    "max_temperature_c": (20, 99, True), "bus_error_limit": (1, 100, True), "latency_ms": (0.0, 1000.0, False)}


def _fail(name: str, value: Any, why: str) -> ValueError:
    return ValueError(f"robot {name} = {value!r}: {why}")


def _number(name: str, value: Any, integer: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (integer and not float(value).is_integer()):
        raise _fail(name, value, "must be an integer" if integer else "must be a number")
    if not math.isfinite(value):
        raise _fail(name, value, "must be a finite number")
    return int(value) if integer else float(value)


def _points(name: str, value: Any) -> tuple:
    if not isinstance(value, (list, tuple)) or (value and len(value) != 4):
        raise _fail(name, value, "must be four [x, y] points")
    pts = []
    for p in value:
        if not isinstance(p, (list, tuple)) or len(p) != 2:
            raise _fail(name, value, "must be four [x, y] points")
        pts.append((_number(name, p[0]), _number(name, p[1])))
    for i in range(len(pts)):  # no three of the four on one line, or the homography is singular
        a, b, c = pts[i], pts[(i + 1) % 4], pts[(i + 2) % 4]
        if abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])) < 1e-9:
            raise _fail(name, value, "three of the four points lie on one line")
    return tuple(pts)


def _checked(name: str, value: Any) -> Any:
    """The value of one option, normalised, or ValueError naming the option, the value and what is allowed."""
    if name in ("port", "camera", "reset", "reset_poses", "profile", "log_dir"):
        if not isinstance(value, str) or (name in ("port", "camera", "reset", "profile") and not value.strip()):
            raise _fail(name, value, "must be text")
        if name == "profile" and (value not in PROFILES or PROFILES[value].protocol is None):
            buses = [p for p, prof in PROFILES.items() if prof.protocol is not None]
            raise _fail(name, value, f"must be a servo on a bus: one of {', '.join(buses)}")
        if name == "reset":
            kind, _, arg = value.partition(":")
            if kind == "manual" and arg:
                try:
                    seconds = float(arg)
                except ValueError:
                    seconds = math.nan
                if not 0 <= seconds <= 3600:
                    raise _fail(name, value, "manual:SECONDS needs a countdown in [0, 3600] s")
            elif kind == "ur" and not arg:
                raise _fail(name, value, "ur:ADDRESS needs the arm's address")
            elif kind not in ("manual", "ur"):
                raise _fail(name, value, "must be manual, manual:SECONDS or ur:ADDRESS")
        return value
    if name == "dry_run":
        if not isinstance(value, bool):
            raise _fail(name, value, "must be true or false")
        return value
    if name == "baud":
        if _number(name, value, integer=True) not in BAUDS:
            raise _fail(name, value, f"must be one of {', '.join(map(str, BAUDS))}")
        return int(value)
    if name == "ids":
        if not isinstance(value, (list, tuple)) or len(value) != 4:
            raise _fail(name, value, f"need four servo IDs in joint order {', '.join(JOINTS)}")
        ids = tuple(_number(name, v, integer=True) for v in value)
        if len(set(ids)) != 4 or not all(0 <= i <= MAX_SERVO_ID for i in ids):
            raise _fail(name, value, f"need four different IDs in [0, {MAX_SERVO_ID}]")
        return ids
    if name == "marker_dict":
        key = str(value).upper()
        key = key if key.startswith("DICT_") else "DICT_" + key
        if key not in MARKER_DICTS:
            raise _fail(name, value, f"must be one of {', '.join(MARKER_DICTS)}")
        return key
    if name == "marker_id":
        marker = _number(name, value, integer=True)
        if marker < 0:
            raise _fail(name, value, "must be >= 0")
        return marker
    if name == "forward":
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            raise _fail(name, value, "must be an image direction [x, y]")
        f = (_number(name, value[0]), _number(name, value[1]))
        if math.hypot(*f) < 1e-9:
            raise _fail(name, value, "must not be zero")
        return f
    if name in ("floor_px", "floor_cm"):
        return _points(name, value)
    lo, hi, closed = NUMBER_RANGES[name]
    v = _number(name, value, integer=isinstance(lo, int))
    if not (lo <= v if closed else lo < v) or v > hi:
        raise _fail(name, value, f"must be in {'[' if closed else '('}{lo:g}, {hi:g}]")
    return v


def with_overrides(base: HardwareOptions | None = None, **values: Any) -> HardwareOptions:
    """`base` (default options) with the given values; ValueError for an unknown option or a bad value."""
    base = base or HardwareOptions()
    unknown = set(values) - {f.name for f in dataclasses.fields(HardwareOptions)}
    if unknown:
        raise ValueError(f"unknown robot option(s) {', '.join(sorted(unknown))}; known: {', '.join(ROBOT_FILE_KEYS)}")
    options = dataclasses.replace(base, **values)
    if options.marker_id >= MARKER_DICTS[options.marker_dict]:
        raise _fail("marker_id", options.marker_id, f"{options.marker_dict} holds ids 0..{MARKER_DICTS[options.marker_dict] - 1}")
    return options


def read_robot_file(path: Path) -> dict[str, Any]:
    """The settings in a robot file (checked by HardwareOptions when used); ValueError naming the file."""
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"robot file {path}: no such file") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise ValueError(f"robot file {path}: not a readable TOML file ({e})") from None
    unknown = set(data) - set(ROBOT_FILE_KEYS)
    if unknown:
        raise ValueError(f"robot file {path}: unknown key(s) {', '.join(sorted(unknown))}; known: "
                         f"{', '.join(ROBOT_FILE_KEYS)}")
    return data


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


def robot_file_text(options: HardwareOptions, comment: str = "") -> str:
    lines = [f"# {line}" for line in comment.splitlines()]
    lines += [f"{k} = {_toml_value(v)}" for k, v in options.robot_file().items()]
    return "\n".join(lines) + "\n"


def write_robot_file(options: HardwareOptions, path: Path, comment: str = "") -> Path:
    """Write the robot file atomically (a temporary file beside it, then a rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(robot_file_text(options, comment))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
