"""Servo profiles: mechanical interface, protocol, control table and units of each supported servo.

Every dimension is read from the manufacturer's drawing, cited where it is used:
- XL-320: ROBOTIS "DYNAMIXEL-X XL-320" datasheet, Drawing section (ROBOTIS e-manual, XL-320 >
  Drawings > XL-320.pdf): case 24 x 36, 27 deep with the horn (24 without), shaft 9 mm from the
  case end, OLLO holes on the 6 mm pitch, horn Ø17.8 with 4-Ø4 on P.C.D. Ø12 and a BTS 2.6x6 centre screw.
- AX-12A: ROBOTIS AX-12A e-manual, Drawings (ax-12a_dimension): case 32 x 50, 40 deep with the horn
  (32 without), shaft 11.5 mm from the case end, frame holes 27 mm apart in rows 6.5 + 3 x 8 mm
  behind the shaft, horn Ø22 with 4-M2 TAP on Ø16.
- SG90: TowerPro "SG90 9 g Micro Servo" datasheet drawing: case 22.2 x 11.8, 32.2 over the tabs,
  31 from the case bottom to the output, tabs' underside 16 above the bottom. The sheet does not
  dimension the tab holes or the shaft: see the entries.
Print `servo-template.svg` from a design folder at 100 % and hold your servo on it before cutting.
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
class ServoDrive:
    """The servo as a drive: its motor's torque-speed line at a stated voltage, the supply it takes and
    its position controller. The controller ramps its output from nothing at `margin_units` of position
    error to full at `margin_units + band_units` (position units of the profile)."""

    stall_torque_nm: float
    no_load_rpm: float
    stall_current_a: float
    rated_v: float  # the voltage the three numbers above are stated at
    supply_v: tuple[float, float, float]  # minimum, recommended, maximum
    margin_units: float
    band_units: float
    no_load_current_a: float = 0.0  # at rated_v and the no-load speed (0: not stated by the datasheet)


@dataclass(frozen=True)
class ServoProfile:
    """One servo model. Frame: origin on the output shaft axis at the mounting face (the face the
    servo is fastened by, opposite the output), x along the case away from its near end, z toward
    the output."""

    name: str
    model: str
    case_mm: tuple[float, float, float]  # length (x), width (y), height (z) of the case, output excluded
    case_x_mm: tuple[float, float]  # case extent along x relative to the shaft axis
    output_face_mm: float  # the output's outer face (stock horn face, or spline tip) above the mounting surface
    mount_holes: tuple[Point, ...]  # on the mounting face, shaft frame, mm
    mount_hole_mm: float  # hole diameter in the laminate
    mount_fastener: str  # what holds the case to the laminate, one per mount hole
    mass_g: float
    # output interface
    horn_holes: tuple[Point, ...]  # stock horn's fastener holes, shaft frame (empty for splined output)
    horn_hole_mm: float  # fastener diameter (rivet or screw) of the stock horn's holes
    horn_fastener: str  # what joins the printed horn to the stock horn (or to the spline)
    horn_head_mm: tuple[float, float]  # that fastener's head: diameter, height (counterbored into the link face)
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
    drive: ServoDrive | None = None  # None: no torque data, the simulator cannot drive it

    @property
    def stall_torque_nm(self) -> float:
        """At the drive's rated voltage (0 without torque data)."""
        return self.drive.stall_torque_nm if self.drive else 0.0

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

# OLLO rivet head (the recess ROBOTIS parts leave for it): Ø5.2, 0.8 high (Poppy project's robotis-scad
# ollo/ollo_def.scad, OlloOutDiameter / OlloTipThickness, drawn from ROBOTIS parts)
OLLO_HEAD_MM = (5.2, 0.8)
# M2 pan-head screw head: dk 4.0, k 1.6 (ISO 7045)
M2_PAN_HEAD_MM = (4.0, 1.6)
_OLLO_PITCH_MM = 6.0  # XL-320 drawing: every OLLO hole row is on 6 mm centres
_SG90_MID_X = 22.2 / 2.0 - 5.9  # the SG90 case's middle, from the shaft

PROFILES: dict[str, ServoProfile] = {
    "xl320": ServoProfile(
        name="xl320", model="ROBOTIS Dynamixel XL-320",
        # XL-320 drawing: 36 long, 24 wide, 24 deep without the 3 mm horn (27 with it); shaft 9 mm from the end
        case_mm=(36.0, 24.0, 24.0), case_x_mm=(-9.0, 27.0), output_face_mm=27.0,
        # XL-320 drawing, back face: OLLO holes at 0 and +-6 mm across, at the shaft and 24 mm behind it
        # (33 - 9); the hole on the shaft axis carries the idler, so the case is riveted by the four corners
        mount_holes=((0.0, -_OLLO_PITCH_MM), (0.0, _OLLO_PITCH_MM), (24.0, -_OLLO_PITCH_MM), (24.0, _OLLO_PITCH_MM)),
        mount_hole_mm=4.3, mount_fastener="OLLO rivet",
        mass_g=16.7,
        # XL-320 drawing: horn Ø17.8, 4-Ø4 on P.C.D. Ø12, BTS 2.6x6 tapping screw in the centre (the printed
        # horn covers it; unrivet the horn to reach it)
        horn_holes=((6.0, 0.0), (0.0, 6.0), (-6.0, 0.0), (0.0, -6.0)), horn_hole_mm=4.0,
        horn_fastener="OLLO rivet", horn_head_mm=OLLO_HEAD_MM,
        horn_diameter_mm=17.8, horn_thickness_mm=3.0,
        spline_teeth=None, spline_socket_mm=None,
        protocol=2.0, model_number=350, position_units=1024, position_span_deg=300.0,
        control=XL320_TABLE,
        # ROBOTIS e-manual, XL-320 specifications: stall 0.39 N m at 7.4 V, 1.1 A; no load 114 rpm at 7.4 V, 0.18 A;
        # input 6-8.4 V, 7.4 V recommended. Controller: P gain 29 defaults to 32, which the e-manual's PID page
        # equates with a compliance slope of 32 position units (the table "Compliance Slope and PID")
        drive=ServoDrive(stall_torque_nm=0.39, no_load_rpm=114.0, stall_current_a=1.1, rated_v=7.4,
                         supply_v=(6.0, 7.4, 8.4), margin_units=0.0, band_units=32.0, no_load_current_a=0.18),
    ),
    "ax12a": ServoProfile(
        name="ax12a", model="ROBOTIS Dynamixel AX-12A",
        # AX-12A drawing: 50 long, 32 wide, 40 deep with the horn, 32 without; shaft 11.5 mm from the end
        case_mm=(50.0, 32.0, 32.0), case_x_mm=(-11.5, 38.5), output_face_mm=40.0,
        # AX-12A drawing: frame holes 27 mm apart in rows 6.5, 14.5, 22.5, 30.5 mm behind the shaft; M2 through
        # the first and last rows
        mount_holes=((6.5, -13.5), (6.5, 13.5), (30.5, -13.5), (30.5, 13.5)), mount_hole_mm=2.5,
        mount_fastener="M2 screw and nut",
        mass_g=54.6,
        # AX-12A drawing: horn Ø22, 4-M2 TAP DP4.0 on Ø16, a screw in the centre; horn plate 3 mm
        horn_holes=((8.0, 0.0), (0.0, 8.0), (-8.0, 0.0), (0.0, -8.0)),
        horn_hole_mm=2.0, horn_fastener="M2 pan-head screw", horn_head_mm=M2_PAN_HEAD_MM,
        horn_diameter_mm=22.0, horn_thickness_mm=3.0,
        spline_teeth=None, spline_socket_mm=None,
        protocol=1.0, model_number=12, position_units=1024, position_span_deg=300.0,
        control=AX12A_TABLE,
        # ROBOTIS e-manual, AX-12A specifications: stall 1.5 N m at 12 V, 1.5 A; no load 59 rpm at 12 V;
        # input 9-12 V, 11.1 V recommended. Controller: compliance margin 1 and slope 32 position units
        # (RAM 26-29 defaults): no output within the margin, full output beyond margin + slope
        drive=ServoDrive(stall_torque_nm=1.5, no_load_rpm=59.0, stall_current_a=1.5, rated_v=12.0,
                         supply_v=(9.0, 11.1, 12.0), margin_units=1.0, band_units=32.0),
    ),
    "sg90": ServoProfile(
        name="sg90", model="SG90-class micro servo (PWM)",
        # SG90 datasheet: case 22.2 x 11.8; the output boss is the Ø11.8 end of the case, so the shaft sits
        # 5.9 mm from that end; 31 from the case bottom to the output. The tabs are 16 mm up: the case
        # stands on 16 mm spacers under its tabs, so the output is 31 mm above the laminate.
        # The case is drawn 27 high here: the output boss and spline take the top 4 mm (horn_thickness_mm).
        case_mm=(22.2, 11.8, 27.0), case_x_mm=(-5.9, 16.3), output_face_mm=31.0,
        # tab holes 27.5 mm apart about the case centre: not dimensioned on the datasheet; measured models
        # (nnarain/openscad-servos vitamins/servos.scad 27.5; kartchnb/openscad-servo-library 27.9 on clones)
        mount_holes=((_SG90_MID_X - 13.75, 0.0), (_SG90_MID_X + 13.75, 0.0)), mount_hole_mm=2.2,
        mount_fastener="M2 screw with a 16 mm spacer",
        mass_g=9.0,  # SG90 datasheet: 9 g
        horn_holes=(), horn_hole_mm=2.0, horn_fastener="horn screw",
        horn_head_mm=M2_PAN_HEAD_MM, horn_diameter_mm=7.0, horn_thickness_mm=4.0,
        spline_teeth=20, spline_socket_mm=4.6,
        protocol=None, model_number=None, position_units=1024, position_span_deg=180.0,
        control=None,
        # TowerPro SG90 datasheet: stall torque 1.8 kgf cm (0.177 N m), 0.1 s / 60 deg, 4.8 V, dead band 10 us of
        # the 1000 us that span 180 deg (1.8 deg: a margin of 0.9 deg either side, 5.1 units). The sheet
        # states 4.8 V only and no current or proportional band: the stall current is resellers' 0.65 A, and
        # the controller is taken to reach full output one dead band (10.2 units) beyond the margin
        drive=ServoDrive(stall_torque_nm=0.177, no_load_rpm=100.0, stall_current_a=0.65, rated_v=4.8,
                         supply_v=(4.8, 4.8, 4.8), margin_units=5.1, band_units=10.2),
    ),
}


def profile(name: str) -> ServoProfile:
    """The profile called `name`; ValueError naming the known ones otherwise."""
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"servo profile {name!r} unknown: choose one of {', '.join(PROFILES)}") from None
