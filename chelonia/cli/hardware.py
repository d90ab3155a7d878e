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
