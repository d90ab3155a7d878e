"""The robot from the application's side: which settings a command uses (the robot file, the run's
stored settings, the command line), connecting before anything is recorded, and the check.

Settings, later ones winning: the defaults; the robot file (`--robot FILE`, else HOME/robot.toml if
there is one) — or, for a run that already exists, the settings stored with it; the command line.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from chelonia.model.spec import CrawlerDesign
from chelonia.errors import UserError
from hardware.options import HardwareOptions, read_robot_file, with_overrides
from chelonia.jobs.envs import make
from chelonia.model.morphology import morphology_of

ROBOT_FILE = "robot.toml"
STORED_KEYS = (
    "port",
    "baud",
    "ids",
    "camera",
    "reset",
    "reset_poses",
    "profile",
    "marker_dict",
    "marker_id",
    "marker_side_cm",
    "forward",
    "floor_px",
    "floor_cm",
    "step_s",
    "ramp_deg",
    "ramp_s",
    "max_step_deg",
    "watchdog_s",
    "max_temperature_c",
    "bus_error_limit",
)


def _numbers(option: str, text: str, count: int, integer: bool = False) -> tuple:
    parts = text.split(",")
    try:
        values = tuple(int(p) if integer else float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != count:
        kind = "integers" if integer else "numbers"
        raise UserError(f"{option} {text!r}: expected {count} {kind} separated by commas")
    return values


def cli_values(
    port: str | None = None,
    baud: int | None = None,
    ids: str | None = None,
    camera: str | None = None,
    reset: str | None = None,
    reset_poses: str | None = None,
    profile: str | None = None,
    marker_dict: str | None = None,
    marker_id: int | None = None,
    marker_cm: float | None = None,
    forward: str | None = None,
    floor: list[str] | None = None,
) -> dict[str, Any]:
    """Robot settings given on the command line (None: not given), as option values."""
    out: dict[str, Any] = {
        k: v
        for k, v in {
            "port": port,
            "baud": baud,
            "camera": camera,
            "reset": reset,
            "reset_poses": reset_poses,
            "profile": profile,
            "marker_dict": marker_dict,
            "marker_id": marker_id,
            "marker_side_cm": marker_cm,
        }.items()
        if v is not None
    }
    if ids is not None:
        out["ids"] = _numbers("--ids", ids, 4, integer=True)
    if forward is not None:
        out["forward"] = _numbers("--forward", forward, 2)
    if floor:
        if len(floor) != 4:
            raise UserError(f"--floor given {len(floor)} times: needs four image/floor point pairs PX_X,PX_Y=CM_X,CM_Y")
        pairs = []
        for item in floor:
            px, eq, cm = item.partition("=")
            if not eq:
                raise UserError(f"--floor {item!r}: expected PX_X,PX_Y=CM_X,CM_Y (image px = floor cm)")
            pairs.append((_numbers("--floor", px, 2), _numbers("--floor", cm, 2)))
        out["floor_px"] = tuple(p for p, _ in pairs)
        out["floor_cm"] = tuple(c for _, c in pairs)
    return out


def options_of(values: dict[str, Any]) -> HardwareOptions:
    """Checked options; UserError naming the setting, the value and what is allowed."""
    clean = {
        k: tuple(tuple(x) if isinstance(x, list) else x for x in v) if isinstance(v, list) else v
        for k, v in values.items()
    }
    try:
        return with_overrides(**clean)
    except ValueError as e:
        raise UserError(str(e)) from None


def robot_values(
    home: Path,
    robot_file: Path | None,
    given: dict[str, Any],
    stored: dict[str, Any] | None = None,
    design: CrawlerDesign | None = None,
    new_file: bool = False,
) -> dict[str, Any]:
    """The settings a command uses (see the module's docstring), checked; plain values to store.
    `new_file`: a robot file that does not exist yet is fine (the check is about to write it)."""
    if stored:
        values = dict(stored)
    else:
        path = Path(robot_file) if robot_file else Path(home) / ROBOT_FILE
        try:
            values = read_robot_file(path) if path.exists() or (robot_file and not new_file) else {}
        except ValueError as e:
            raise UserError(str(e)) from None
    values.update(given)
    if design is not None:
        wanted = design.servo.profile
        if values.setdefault("profile", wanted) != wanted:
            raise UserError(
                f"robot profile = {values['profile']!r}, but design {design.tag} is built for {wanted!r} "
                f"servos: check the robot with `chelonia hardware check --profile {wanted}`"
            )
    options = options_of(values)
    return {k: getattr(options, k) for k in STORED_KEYS}


def connect_robot(design: CrawlerDesign, values: dict[str, Any]):
    """The design's robot, connected: servos answered, limits written, camera and reset open — or
    UserError saying what is missing. Nothing is recorded before this has succeeded."""
    try:
        env = make("hardware", morphology_of(design), **values)
        env.connect()
    except (ValueError, RuntimeError) as e:
        raise UserError(str(e)) from None
    return env
