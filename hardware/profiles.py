"""Servo profiles: mechanical interface, protocol, control table and units of each supported servo.

Numbers from the manufacturers' e-manuals (ROBOTIS XL-320 and AX-12A) and common SG90 datasheets;
the case mounting-hole patterns are this project's measurements of typical units: verify them
against your servos before cutting (`chelonia design new --set servo.profile=...`).
"""
from __future__ import annotations

from dataclasses import dataclass

Point = tuple[float, float]


@dataclass(frozen=True)
class ControlTable:
    """Addresses (and byte widths) of the registers chelonia uses."""

    model_number: int
    id: int
    baud: int
    cw_limit: int
    ccw_limit: int
    temperature_limit: int
    min_voltage: int
    max_voltage: int
    max_torque: int
    torque_enable: int
    goal_position: int
    moving_speed: int
    torque_limit: int
    present_position: int
    present_load: int
    present_voltage: int
    present_temperature: int
    hardware_error: int | None  # XL-320 has a hardware error status register; AX-12A reports in the error byte


@dataclass(frozen=True)
class ServoProfile:
    """One servo model. Frame: origin on the output shaft axis at the mounting face, x along the case."""

    name: str
    model: str
    case_mm: tuple[float, float, float]  # length (x), width (y), height (z)
    case_x_mm: tuple[float, float]  # case extent along x relative to the shaft axis
    mount_holes: tuple[Point, ...]  # on the mounting face, shaft frame, mm
    mount_hole_mm: float  # hole diameter in the laminate
    mass_g: float
    stall_torque_nm: float
    # output interface
    horn_holes: tuple[Point, ...]  # stock horn holes, shaft frame (empty for splined output)
    horn_hole_mm: float  # fastener diameter (rivet or screw) of the stock horn's holes
    horn_diameter_mm: float
    horn_thickness_mm: float
    spline_teeth: int | None
    spline_socket_mm: float | None
    # bus
    protocol: float | None  # 2.0, 1.0, or None for PWM servos
    model_number: int | None
    position_units: int  # raw position range is 0..position_units-1
    position_span_deg: float  # degrees covered by that range
    control: ControlTable | None

    @property
    def degrees_per_unit(self) -> float:
        return self.position_span_deg / (self.position_units - 1)

    @property
    def center_unit(self) -> int:
        return self.position_units // 2


XL320_TABLE = ControlTable(
    model_number=0, id=3, baud=4, cw_limit=6, ccw_limit=8, temperature_limit=12, min_voltage=13,
    max_voltage=14, max_torque=15, torque_enable=24, goal_position=30, moving_speed=32,
    torque_limit=35, present_position=37, present_load=41, present_voltage=45,
    present_temperature=46, hardware_error=50,
)

AX12A_TABLE = ControlTable(
    model_number=0, id=3, baud=4, cw_limit=6, ccw_limit=8, temperature_limit=11, min_voltage=12,
    max_voltage=13, max_torque=14, torque_enable=24, goal_position=30, moving_speed=32,
    torque_limit=34, present_position=36, present_load=40, present_voltage=42,
    present_temperature=43, hardware_error=None,
)

_CROSS6 = ((0.0, 0.0), (6.0, 0.0), (0.0, 6.0), (-6.0, 0.0), (0.0, -6.0))

PROFILES: dict[str, ServoProfile] = {
    "xl320": ServoProfile(
        name="xl320", model="ROBOTIS Dynamixel XL-320",
        case_mm=(36.0, 24.0, 27.0), case_x_mm=(-10.0, 26.0),
        mount_holes=((4.0, -8.0), (4.0, 8.0), (20.0, -8.0), (20.0, 8.0)), mount_hole_mm=4.3,
        mass_g=16.7, stall_torque_nm=0.39,
        horn_holes=_CROSS6, horn_hole_mm=4.0, horn_diameter_mm=19.0, horn_thickness_mm=3.0,
        spline_teeth=None, spline_socket_mm=None,
        protocol=2.0, model_number=350, position_units=1024, position_span_deg=300.0,
        control=XL320_TABLE,
    ),
    "ax12a": ServoProfile(
        name="ax12a", model="ROBOTIS Dynamixel AX-12A",
        case_mm=(50.0, 32.0, 40.0), case_x_mm=(-12.0, 38.0),
        mount_holes=((6.0, -12.0), (6.0, 12.0), (30.0, -12.0), (30.0, 12.0)), mount_hole_mm=2.5,
        mass_g=54.6, stall_torque_nm=1.5,
        horn_holes=((0.0, 0.0), (8.0, 0.0), (0.0, 8.0), (-8.0, 0.0), (0.0, -8.0)),
        horn_hole_mm=2.0, horn_diameter_mm=24.0, horn_thickness_mm=3.0,
        spline_teeth=None, spline_socket_mm=None,
        protocol=1.0, model_number=12, position_units=1024, position_span_deg=300.0,
        control=AX12A_TABLE,
    ),
    "sg90": ServoProfile(
        name="sg90", model="SG90-class micro servo (PWM)",
        case_mm=(22.8, 12.2, 28.5), case_x_mm=(-6.0, 16.8),
        mount_holes=((-8.5, 0.0), (19.3, 0.0)), mount_hole_mm=2.2,
        mass_g=13.0, stall_torque_nm=0.18,
        horn_holes=(), horn_hole_mm=2.0, horn_diameter_mm=7.0, horn_thickness_mm=4.0,
        spline_teeth=20, spline_socket_mm=4.6,
        protocol=None, model_number=None, position_units=1024, position_span_deg=180.0,
        control=None,
    ),
}


def profile(name: str) -> ServoProfile:
    """The profile called `name`; ValueError naming the known ones otherwise."""
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"servo profile {name!r} unknown: choose one of {', '.join(PROFILES)}") from None
