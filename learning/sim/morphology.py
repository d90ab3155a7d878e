"""The plain-numbers description of a crawler that the simulator consumes.

Body frame: origin at the centre of the belly's underside, x forward, y left, z up; lengths in mm
here, converted to cm once by the simulator. Limb of the left side: the base joint turns about
`base_axis` through `shoulder_mm`; the fin joint sits at `fin_joint_mm` from the shoulder (in the
base-rotated frame) and turns about `fin_axis`; `fin_frame` maps fin-frame vectors (span x, chord y,
normal z) into the base-rotated frame at zero fin angle. The right limb is the mirror image (y -> -y).
Positive base angles swing the fin forward; positive fin angles lift it.

The fin is a laminate plate, `fin_layers` bottom to top (thickness, modulus along its span, Poisson's
ratio), clamped by its mount up to span coordinate `fin_clamp_mm`; no layers: a rigid fin. The mount
plate it is riveted to, `fin_mount_mm` (its outline in the fin frame; empty: none given), is held by
the servo horn's disc up to span coordinate `fin_horn_mm` and is cut from the same laminate. The joints
are driven by `servo` (None: ideal joints that follow their commands); commands reach the servos every
`step_s` seconds and change by at most `max_step_rad` per step (the robot's own rate limit).
The body's weight acts at `com_mm` (body frame; empty: the belly's centroid) and its plate is
`belly_thickness_mm` thick (0: as thick as the fin's laminate).
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from learning.sim.servo import ServoModel

from learning.protocol import JOINTS  # the joint order, named once
DEFAULT_FILE = Path(__file__).with_name("default_morphology.json")


@dataclass(frozen=True)
class Morphology:
    belly_mm: tuple[tuple[float, float], ...]  # flat belly outline (up to the apex hinge)
    apex_hinge_x_mm: float
    apex_length_mm: float
    apex_width_mm: float
    apex_upturn_deg: float
    mass_kg: float
    shoulder_mm: tuple[float, float, float]
    base_axis: tuple[float, float, float]
    fin_joint_mm: tuple[float, float, float]
    fin_axis: tuple[float, float, float]
    fin_frame: tuple[tuple[float, float, float], ...]  # columns: fin x, y, z
    fin_mm: tuple[tuple[float, float], ...]  # left fin outline in the fin frame
    neutral_rad: tuple[float, float, float, float]  # joint order JOINTS
    limits_rad: tuple[tuple[float, float], ...]
    name: str = ""
    fin_clamp_mm: float = 0.0
    fin_layers: tuple[tuple[float, float, float], ...] = ()
    servo: ServoModel | None = None
    step_s: float = 0.1
    max_step_rad: float = float(np.radians(40.0))
    com_mm: tuple[float, ...] = ()
    belly_thickness_mm: float = 0.0
    fin_mount_mm: tuple[tuple[float, float], ...] = ()
    fin_horn_mm: float = 0.0

    def __post_init__(self) -> None:
        if self.mass_kg <= 0:
            raise ValueError(f"morphology: mass_kg = {self.mass_kg} must be > 0")
        if len(self.neutral_rad) != 4 or len(self.limits_rad) != 4:
            raise ValueError("morphology: neutral_rad and limits_rad need one entry per joint")
        for name, (lo, hi), n in zip(JOINTS, self.limits_rad, self.neutral_rad):
            if not lo <= n <= hi:
                raise ValueError(f"morphology: neutral of {name} = {n:.3f} rad outside [{lo:.3f}, {hi:.3f}]")
        if len(self.fin_mm) < 3 or len(self.belly_mm) < 3:
            raise ValueError("morphology: the fin and belly outlines need at least 3 points")
        if self.com_mm and (len(self.com_mm) != 3 or not all(np.isfinite(self.com_mm))):
            raise ValueError(f"morphology: com_mm = {self.com_mm}: must be three finite numbers (mm)")
        if not (np.isfinite(self.belly_thickness_mm) and self.belly_thickness_mm >= 0):
            raise ValueError(f"morphology: belly_thickness_mm = {self.belly_thickness_mm} must be >= 0 (mm)")
        if self.fin_mount_mm and (len(self.fin_mount_mm) < 3 or not 0 <= self.fin_horn_mm < self.fin_clamp_mm):
            raise ValueError(f"morphology: fin_mount_mm needs >= 3 points and fin_horn_mm = {self.fin_horn_mm} "
                             f"in [0, fin_clamp_mm = {self.fin_clamp_mm}) mm")
        if not (self.step_s > 0 and self.max_step_rad > 0):
            raise ValueError(f"morphology: step_s = {self.step_s} and max_step_rad = {self.max_step_rad} must be > 0")

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict) -> "Morphology":
        def tup(v):
            return tuple(tup(x) for x in v) if isinstance(v, (list, tuple)) else v

        values = {k: tup(v) for k, v in data.items()}
        if isinstance(values.get("servo"), dict):
            values["servo"] = ServoModel(**values["servo"])
        return cls(**values)

    def scaled(self, s: float) -> "Morphology":
        """All lengths times s (mass unchanged): for the scaling-invariance check."""
        d = self.to_json()
        if not d["belly_thickness_mm"]:  # as thick as the fin's laminate, whose layers do not scale
            d["belly_thickness_mm"] = sum(layer[0] for layer in d["fin_layers"])
        for k in ("belly_mm", "fin_mm", "fin_mount_mm"):
            d[k] = (np.asarray(d[k]) * s).tolist()
        for k in ("apex_hinge_x_mm", "apex_length_mm", "apex_width_mm", "fin_clamp_mm", "belly_thickness_mm",
                  "fin_horn_mm"):
            d[k] = d[k] * s
        for k in ("shoulder_mm", "fin_joint_mm", "com_mm"):
            d[k] = (np.asarray(d[k]) * s).tolist()
        return Morphology.from_json(d)


def default_morphology() -> Morphology:
    """The morphology of chelonia's default design (written by `chelonia.morphology`)."""
    return Morphology.from_json(json.loads(DEFAULT_FILE.read_text()))
