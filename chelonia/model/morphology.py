"""A design turned into the simulator's Morphology: plain numbers and polygons (mm, rad, kg)."""

from __future__ import annotations

import functools
import json
import math

from chelonia.model import plan as planview
from chelonia.model.body import body_parts, fin_mount_outline
from chelonia.model.spec import CrawlerDesign
from chelonia.errors import DesignError
from fins import mount
from fins.sheet import fin_pair_parts
from hardware.horns import HornError, HornSpec, build_horns
from hardware.links import link_pattern
from learning.sim.morphology import DEFAULT_FILE, Morphology
from learning.sim.servo import ServoModel

# the robot's controller (hardware.robot.HardwareOptions): a command every 0.1 s, at most 40 deg apart
STEP_S = 0.1
MAX_STEP_DEG = 40.0


def mass_budget(d: CrawlerDesign, laminate_g: float, horns_g: float) -> dict[str, float]:
    """The robot's mass (g) from its laminate and horns, plus four servos and the payload."""
    servos = 4 * planview.servo_of(d).mass_g
    payload = d.payload.controller_mass_g + d.payload.battery_mass_g
    return {
        "laminate_g": laminate_g,
        "servos_g": servos,
        "horns_g": horns_g,
        "payload_g": payload,
        "total_g": laminate_g + servos + horns_g + payload,
    }


def horn_error(e: Exception) -> DesignError:
    """A horn the design's servo settings cannot build, as the design's error."""
    return DesignError(f"servo.{e}" if str(e).startswith("horn_plate_mm") else f"servo: {e}")


@functools.lru_cache(maxsize=32)
def horns_mass_g(spec: HornSpec) -> float:
    """The four printed horns' solid mass (g), as `render_prints` builds them."""
    try:
        return build_horns(spec).mass_g
    except (HornError, ValueError) as e:
        raise horn_error(e) from None


def design_mass(d: CrawlerDesign) -> dict[str, float]:
    """The mass budget (g) of a design, the one number design.json reports and the simulator weighs:
    the body sheet's parts and the fin pair as cut (each fin on the mount's standard rivets; a fin the
    load check gives more rivets is lighter by their holes, under 0.05 g), the horns' solid volume,
    four servos and the payload."""
    stack = d.stack_model()
    parts = body_parts(d) + fin_pair_parts(d.fin_outline(), stack, "", len(mount.RIVETS))
    laminate = sum(p.laminate.mass_g() for p in parts)
    budget = mass_budget(d, laminate, horns_mass_g(planview.horn_spec_of(d)))
    return {k: round(v, 2) for k, v in budget.items()}


def mass_kg(d: CrawlerDesign) -> float:
    return design_mass(d)["total_g"] / 1000.0


def centre_of_mass_mm(d: CrawlerDesign) -> tuple[float, float, float]:
    """The robot's centre of mass (mm, body frame) at its neutral pose, from the mass budget: the body
    plate at its centroid and its apex flap folded up, each base servo and horn over its footprint, each
    arm halfway to its fin joint, the fin servo, horn, mount plate and fin at the fin joint, the
    payload on the bay. Masses from `design_mass`' parts; heights from the plan (`plan.heights`)."""
    p, h = planview.plan(d), planview.heights(d)
    servo = planview.servo_of(d)
    parts = {q.name: q.laminate.mass_g() for q in body_parts(d)}
    fin_g = design_mass(d)["laminate_g"] - sum(parts.values())
    horn_g = horns_mass_g(planview.horn_spec_of(d)) / 4.0
    plate_share = p.plate.area / (p.plate.area + p.flap.area)
    th = math.radians(d.body.apex_upturn_deg)
    reach = p.flap.centroid.x - p.hinge_x
    sx, sy = p.shoulder
    fx, fy, fz = sx + h.fin_axis_forward_mm, sy + d.arm.length_mm, h.fin_axis_z_mm
    pieces = [
        (parts["body"] * plate_share, (p.plate.centroid.x, 0.0, h.laminate_mm / 2.0)),
        (parts["body"] * (1 - plate_share), (p.hinge_x + reach * math.cos(th), 0.0, reach * math.sin(th))),
        (d.payload.controller_mass_g + d.payload.battery_mass_g, (p.bay.centroid.x, 0.0, h.laminate_mm)),
    ]
    for side in (1.0, -1.0):
        c = p.servo_left.centroid
        pieces += [
            (servo.mass_g + horn_g, (c.x, side * c.y, h.laminate_mm + servo.case_mm[2] / 2.0)),
            (parts["arm-left"], (sx + h.fin_axis_forward_mm / 2.0, side * (sy + d.arm.length_mm / 2.0), h.arm_z_mm)),
            (servo.mass_g + horn_g + parts["fin-mount-left"] + fin_g / 2.0, (fx, side * fy, fz)),
        ]
    total = sum(m for m, _ in pieces)
    return tuple(round(sum(m * r[i] for m, r in pieces) / total, 6) for i in range(3))


def servo_model(d: CrawlerDesign) -> ServoModel:
    """The design's servo as the simulator drives it: its profile's drive at the design's supply."""
    prof = planview.servo_of(d)
    drive = prof.drive
    if drive is None:
        raise DesignError(
            f"servo.profile = {prof.name}: has no torque data (stall torque, no-load speed, "
            f"controller); the simulator cannot drive it"
        )
    unit = math.radians(prof.degrees_per_unit)
    return ServoModel(
        prof.name,
        drive.stall_torque_nm,
        drive.no_load_rpm * 2.0 * math.pi / 60.0,
        drive.stall_current_a,
        drive.rated_v,
        d.servo.supply_v or drive.supply_v[1],
        drive.margin_units * unit,
        drive.band_units * unit,
        drive.no_load_current_a,
    )


def fin_layers(d: CrawlerDesign) -> tuple[tuple[float, float, float], ...]:
    """(thickness mm, modulus MPa along the span, Poisson's ratio) of the fin's laminate, bottom to top."""
    out = []
    for m in d.stack_model().layers:
        if m.modulus_mpa is None:
            raise DesignError(
                f"stack: the {m.name} layer has no elastic data (modulus_mpa); the simulator needs it to bend the fin"
            )
        out.append((m.thickness_mm, m.modulus_mpa, m.poisson))
    return tuple(out)


def fin_frame(pitch_deg: float) -> tuple[tuple[float, float, float], ...]:
    """Columns span, chord, normal of the fin in the base-rotated frame: the fin hangs as a paddle in
    front of its servo (span outward along y, chord down, normal back), turned by `pitch_deg` about
    its span axis (+: the leading edge, which points down, swings forward)."""
    c, s_ = math.cos(math.radians(pitch_deg)), math.sin(math.radians(pitch_deg))
    span, chord, normal = (0.0, 1.0, 0.0), (0.0, 0.0, -1.0), (-1.0, 0.0, 0.0)
    chord2 = tuple(round(c * a + s_ * -b, 12) for a, b in zip(chord, normal))
    normal2 = tuple(round(c * b + s_ * a, 12) for a, b in zip(chord, normal))
    return (span, tuple(0.0 if v == 0 else v for v in chord2), tuple(0.0 if v == 0 else v for v in normal2))


def morphology_of(d: CrawlerDesign) -> Morphology:
    p = planview.plan(d)
    h = planview.heights(d)
    sx, sy = p.shoulder
    a = d.arm
    fin = d.fin_outline()
    belly = tuple((round(x, 6), round(y, 6)) for x, y in list(p.plate.exterior.coords)[:-1])
    rad = math.radians
    return Morphology(
        belly_mm=belly,
        apex_hinge_x_mm=p.hinge_x,
        apex_length_mm=d.body.apex_length_mm,
        apex_width_mm=d.body.width_mm,
        apex_upturn_deg=d.body.apex_upturn_deg,
        mass_kg=round(mass_kg(d), 6),
        shoulder_mm=(sx, sy, h.arm_z_mm),
        base_axis=(0.0, 0.0, -1.0),
        fin_joint_mm=(h.fin_axis_forward_mm, a.length_mm, h.fin_axis_z_mm - h.arm_z_mm),
        fin_axis=(1.0, 0.0, 0.0),
        fin_frame=fin_frame(d.fin.pitch_deg),
        fin_mm=tuple((float(x), float(y)) for x, y in fin.points),
        neutral_rad=(rad(a.fin_neutral_deg), rad(a.fin_neutral_deg), 0.0, 0.0),
        limits_rad=(
            (-rad(a.fin_down_deg), rad(a.fin_up_deg)),
            (-rad(a.fin_down_deg), rad(a.fin_up_deg)),
            (-rad(a.base_range_deg), rad(a.base_range_deg)),
            (-rad(a.base_range_deg), rad(a.base_range_deg)),
        ),
        name=d.tag,
        fin_clamp_mm=round(fin_mount_outline(d).bounds[2], 6),  # the mount plate holds the fin up to its end
        fin_mount_mm=tuple((round(x, 6), round(y, 6)) for x, y in list(fin_mount_outline(d).exterior.coords)[:-1]),
        fin_horn_mm=round(link_pattern(planview.servo_of(d)).hub_radius_mm, 6),  # the horn's disc holds the plate
        fin_layers=fin_layers(d),
        servo=servo_model(d),
        step_s=STEP_S,
        max_step_rad=math.radians(MAX_STEP_DEG),
        com_mm=centre_of_mass_mm(d),
        belly_thickness_mm=h.laminate_mm,
    )


def write_default() -> None:
    """Refresh learning/sim/default_morphology.json from the default design."""
    m = morphology_of(CrawlerDesign())
    DEFAULT_FILE.write_text(json.dumps(m.to_json(), indent=1) + "\n")


if __name__ == "__main__":
    write_default()
