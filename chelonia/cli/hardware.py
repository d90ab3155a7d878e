"""`chelonia hardware check`: verify the robot and write its robot file."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from chelonia.cli.common import home_to_write, JSON
from chelonia.cli.output import console, err_console, print_json
from chelonia.errors import UserError


def hardware_check(
    robot: Optional[Path] = typer.Option(
        None, "--robot", help="robot file to start from and to write (default HOME/robot.toml)"
    ),
    port: Optional[str] = typer.Option(None, "--port", help="servo bus device"),
    baud: Optional[int] = typer.Option(None, "--baud", help="bus baud rate (XL-320 factory: 1000000)"),
    ids: Optional[str] = typer.Option(
        None, "--ids", help="servo IDs in joint order fin_left,fin_right,base_left,base_right (default 1,2,3,4)"
    ),
    camera: Optional[str] = typer.Option(None, "--camera", help="camera index, image/video file or stream URL"),
    reset: Optional[str] = typer.Option(None, "--reset", help="manual | manual:SECONDS | ur:ADDRESS"),
    reset_poses: Optional[str] = typer.Option(None, "--reset-poses", help="the UR arm's poses file"),
    profile_name: Optional[str] = typer.Option(None, "--profile", help="servo profile (default xl320)"),
    marker_dict: Optional[str] = typer.Option(None, "--marker-dict", help="ArUco dictionary, e.g. 4x4_50"),
    marker: Optional[int] = typer.Option(None, "--marker", help="ArUco marker id on the robot"),
    marker_cm: Optional[float] = typer.Option(None, "--marker-cm", help="printed marker side (cm)"),
    forward: Optional[str] = typer.Option(
        None, "--forward", help="the robot's forward direction in the image, X,Y (default 1,0)"
    ),
    floor: list[str] = typer.Option(
        [], "--floor", help="PX_X,PX_Y=CM_X,CM_Y: an image point and where it lies on the floor; four of them"
    ),
    json_out: bool = JSON,
) -> None:
    """Check the robot (servos, limits, temperatures, voltages, marker, reset) and write its robot file.

    If all is well, learning and evaluation then use that robot file. Exit 1 if not."""
    from chelonia.jobs.robot import ROBOT_FILE, cli_values, options_of, robot_values
    from hardware.check import check_robot
    from hardware.options import write_robot_file
    from hardware.robot import RobotUnavailable

    home = home_to_write()
    given = cli_values(
        port=port,
        baud=baud,
        ids=ids,
        camera=camera,
        reset=reset,
        reset_poses=reset_poses,
        profile=profile_name,
        marker_dict=marker_dict,
        marker_id=marker,
        marker_cm=marker_cm,
        forward=forward,
        floor=floor,
    )
    options = options_of(robot_values(home, robot, given, new_file=True))
    try:
        report = check_robot(options)
    except RobotUnavailable as e:
        raise UserError(str(e)) from None
    target = robot or home / ROBOT_FILE
    if report["ok"]:
        write_robot_file(options, target, comment="written by `chelonia hardware check`, which verified it")
        report["robot_file"] = str(target)
    if json_out:
        print_json(report)
    else:
        t = Table("servo", "model", "limits", "temperature", "voltage", "status")
        for i, s in report["servos"].items():
            if "error" in s:
                t.add_row(i, "-", "-", "-", "-", s["error"])
            else:
                t.add_row(
                    i,
                    str(s["model"]),
                    f"{s['limits_raw'][0]}..{s['limits_raw'][1]}",
                    f"{s['temperature_c']} °C",
                    f"{s['voltage_v']:.1f} V",
                    "ok" if not s["hardware_error"] else f"error {s['hardware_error']:#04x}",
                )
        console.print(t)
        m = report["marker"]
        console.print(
            f"marker {options.marker_id} ({options.marker_dict}): "
            + (f"found at {m['center_px']}" if m.get("found") else "NOT found"),
            highlight=False,
        )
        for problem in report["problems"]:
            err_console.print(f"problem: {problem}", highlight=False)
        if report["ok"]:
            console.print(f"all checks passed; robot file written: {target}", highlight=False)
    if not report["ok"]:
        raise typer.Exit(1)


def hardware_scan(
    port: str = typer.Option(..., "--port", help="servo bus device, e.g. /dev/ttyUSB0"),
    baud: list[int] = typer.Option([], "--baud", help="a baud rate to try, repeatable (default: the profile's)"),
    ids: Optional[str] = typer.Option(None, "--ids", help="the ids to look for, e.g. 1-20 or 1,2,3,4 (default 0-252)"),
    profile_name: str = typer.Option("xl320", "--profile", help="servo profile: its protocol (xl320, ax12a, ...)"),
    json_out: bool = JSON,
) -> None:
    """Which servo ids answer on the bus, at which baud rate: for a robot whose ids or rate are not known.

    Moves nothing and writes nothing. Exit 1 if no servo answers."""
    from hardware.profiles import profile as servo_profile
    from hardware.robot import RobotUnavailable, require_extra
    from hardware.servo import BusError, scan

    try:
        require_extra()
        prof = servo_profile(profile_name)
    except RobotUnavailable as e:
        raise UserError(str(e)) from None
    except (KeyError, ValueError) as e:
        raise UserError(f"--profile {profile_name}: {e}") from None
    if prof.protocol is None:
        raise UserError(f"--profile {profile_name}: a PWM servo has no bus to scan; use a Dynamixel profile")
    for b in baud:
        if not 300 <= b <= 10_000_000:
            raise UserError(f"--baud {b}: must be a rate in [300, 10000000] bit/s, e.g. 1000000")
    wanted = _id_list(ids) if ids else tuple(range(253))
    try:
        found = scan(port, prof, tuple(baud) or None, wanted)
    except BusError as e:
        raise UserError(str(e)) from None
    rows = [{"baud": b, "ids": sorted(f), "models": {str(i): m for i, m in f.items()}} for b, f in found.items()]
    if json_out:
        print_json({"port": port, "profile": profile_name, "scan": rows})
    else:
        t = Table("baud", "ids that answer", "models")
        for r in rows:
            t.add_row(
                str(r["baud"]),
                ",".join(map(str, r["ids"])) or "-",
                " ".join(sorted(set(map(str, r["models"].values())))) or "-",
            )
        console.print(t)
    if not any(r["ids"] for r in rows):
        err_console.print(
            f"no servo answers on {port} at {', '.join(str(r['baud']) for r in rows)} baud; check the power and wiring",
            highlight=False,
        )
        raise typer.Exit(1)


def _id_list(text: str) -> tuple[int, ...]:
    """`1-20`, `1,2,3,4` or both mixed, as ids in [0, 252]; UserError naming the option otherwise."""
    out: list[int] = []
    try:
        for part in text.split(","):
            lo, dash, hi = part.strip().partition("-")
            out += range(int(lo), int(hi) + 1) if dash else [int(lo)]
    except ValueError:
        out = [-1]
    if not out or any(not 0 <= i <= 252 for i in out):
        raise UserError(f"--ids {text!r}: expected ids in [0, 252], e.g. 1-20 or 1,2,3,4")
    return tuple(dict.fromkeys(out))
