"""The printed parts of a design: the four horns and the coupon, and the print plate with its estimate."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from chelonia.model.spec import CrawlerDesign
from chelonia.model.morphology import horn_error
from chelonia.model.plan import horn_spec_of
from hardware.horns import HornError, HornSet, build_horns, mesh_of, stl_bytes
from hardware.printing import BED_MM, SETTINGS_TEXT, plate, print_minutes

PLATE_FILE = "horns/plate.stl"


@dataclass(frozen=True)
class Prints:
    horns: HornSet
    plate_stl: bytes
    plate_volume_mm3: float

    def table(self) -> list[dict[str, Any]]:
        """One row per file to print: the plate of four horns and the coupon (and each horn alone)."""
        rows = [
            {
                "file": PLATE_FILE,
                "what": f"the four horns on one {BED_MM[0]:g} x {BED_MM[1]:g} mm bed",
                "volume_mm3": self.plate_volume_mm3,
                "print_min": print_minutes(self.plate_volume_mm3),
            }
        ]
        for p in self.horns.parts:
            what = "fit-test coupon: print first" if p.joint == "coupon" else f"the {p.joint} horn alone"
            rows.append(
                {
                    "file": f"horns/{p.file}",
                    "what": what,
                    "volume_mm3": p.volume_mm3,
                    "print_min": print_minutes(p.volume_mm3),
                }
            )
        return rows

    @staticmethod
    def estimate_note() -> str:
        return (
            f"Print times are for {SETTINGS_TEXT}, in PLA, heat-up excluded (add a few minutes per print); "
            "the estimate follows PrusaSlicer's own for these parts to within 15 %."
        )


def render_prints(d: CrawlerDesign) -> Prints:
    """The horns, the coupon and the plate of a design; DesignError if a check fails."""
    try:
        horns = build_horns(horn_spec_of(d))
        meshes = [mesh_of(h.solid) for h in horns.horns]
        plated = plate(meshes)
    except (HornError, ValueError) as e:
        raise horn_error(e) from None
    return Prints(horns, stl_bytes(plated), float(plated.volume))
