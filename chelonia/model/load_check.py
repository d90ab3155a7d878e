"""A design's load check: its servos against the fin and arm they carry, and its fin's rivet count
(the load case and the numbers are in chelonia.model.loads). A design that fails is refused, naming the
fin size it could carry."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from chelonia.model import plan as planview
from chelonia.model.spec import CrawlerDesign
from chelonia.model.validate import validate
from chelonia.errors import DesignError
from chelonia.model.loads import DESIGN_FRACTION, RIVET_FORCE_N, Loads, design_loads, fin_rivets_needed
from chelonia.model.morphology import morphology_of
from fins import mount
from learning.sim.morphology import Morphology


@dataclass(frozen=True)
class LoadReport:
    loads: Loads
    limit_nm: float  # DESIGN_FRACTION of the servo's stall torque
    fin_rivets: int | None

    @property
    def ok(self) -> bool:
        return (
            self.loads.base_nm <= self.limit_nm
            and self.loads.fin_nm <= self.limit_nm
            and self.fin_rivets is not None
            and self.loads.reach_mm > 0.0
        )

    def checks(self) -> list[dict[str, Any]]:
        L, lim = self.loads, self.limit_nm
        rows = [
            ("base servo load", L.base_nm <= lim, f"{L.base_nm:.3f} N·m of {lim:.3f} N·m allowed (1/5 of stall)"),
            ("fin servo load", L.fin_nm <= lim, f"{L.fin_nm:.3f} N·m of {lim:.3f} N·m allowed (1/5 of stall)"),
            (
                "fin rivets",
                self.fin_rivets is not None,
                f"{self.fin_rivets or mount.MAX_RIVETS} rivets, the most loaded at "
                f"{L.rivet_n[(self.fin_rivets or mount.MAX_RIVETS) - 2]:.2f} N of {RIVET_FORCE_N:.2f} N allowed",
            ),
            (
                "fin reaches the ground",
                L.reach_mm > 0.0,
                f"{L.reach_mm:.1f} mm deep at most over the fin joint's range, the body resting on the ground",
            ),
        ]
        return [{"name": n, "ok": bool(ok), "detail": t, "where": []} for n, ok, t in rows]


def fin_areal_g_mm2(d: CrawlerDesign) -> float:
    return sum(m.areal_mass_g_mm2 for m in d.stack_model().layers)


def load_report(d: CrawlerDesign, morphology: Morphology | None = None) -> LoadReport:
    loads = design_loads(morphology or morphology_of(d), fin_areal_g_mm2(d))
    limit = DESIGN_FRACTION * planview.servo_of(d).stall_torque_nm
    return LoadReport(loads, limit, fin_rivets_needed(loads))


def _largest_span_ratio(d: CrawlerDesign) -> float | None:
    """The largest fin.span_ratio (to 0.01) below the design's that passes the load check."""
    lo, hi = None, d.fin.span_ratio
    r = hi
    while r > 0.2:
        r = round(r - 0.05, 2)
        try:
            if load_report(validate(d.with_updates({"fin.span_ratio": str(r)}))).ok:
                lo = r
                break
        except DesignError:
            return None
    if lo is None:
        return None
    while hi - lo > 0.011:
        mid = round((lo + hi) / 2.0, 3)
        try:
            good = load_report(validate(d.with_updates({"fin.span_ratio": str(mid)}))).ok
        except DesignError:
            good = False
        lo, hi = (mid, hi) if good else (lo, mid)
    return lo


def check_loads(d: CrawlerDesign, morphology: Morphology | None = None) -> LoadReport:
    """The design's load report; DesignError naming fin.span_ratio if the design fails it."""
    report = load_report(d, morphology)
    if report.ok:
        report_pad(d, report)
        return report
    L, s = report.loads, planview.servo_of(d)
    if L.reach_mm <= 0.0:
        raise DesignError(
            f"fin.span_ratio = {d.fin.span_ratio:g}: the fin does not reach the ground anywhere in "
            f"the fin joint's range (arm.fin_up_deg to arm.fin_down_deg), so the robot cannot push "
            f"itself; make the fin longer or the arm's reach lower"
        )
    if L.base_nm > report.limit_nm or L.fin_nm > report.limit_nm:
        joint, need = ("base", L.base_nm) if L.base_nm > report.limit_nm else ("fin", L.fin_nm)
        why = (
            f"the fin at its neutral angle asks {need:.3f} N·m of the {joint} servo, over 1/5 of the "
            f"{s.name}'s {s.stall_torque_nm:g} N·m stall torque"
        )
    else:
        why = (
            f"the fin's drag would pull its most loaded rivet with {L.rivet_n[-1]:.1f} N even on "
            f"{mount.MAX_RIVETS} rivets, over the {RIVET_FORCE_N:.2f} N an OLLO rivet is given"
        )
    best = _largest_span_ratio(d)
    bound = f"must be <= {best:g}" if best is not None else "no smaller fin passes either"
    traced = best is not None and d.fin.shape == "traced"
    scale = f"; --set fin.span_ratio={best:g} scales the traced fin down" if traced else ""
    raise DesignError(
        f"fin.span_ratio = {d.fin.span_ratio:g}: {why}; {bound} (or choose a stronger servo.profile{scale})"
    )


def report_pad(d: CrawlerDesign, report: LoadReport) -> None:
    """A fin on more than two rivets must be solid around all of them."""
    n = report.fin_rivets or 2
    if n > 2 and not d.fin_outline().polygon.buffer(1e-6).contains(mount.mount_pad(n)):
        raise DesignError(
            f"fin.shape = {d.fin.shape}: its load needs {n} rivets, but the outline is not solid "
            f"to x = {mount.mount_pad(n).bounds[2]:g} mm within {mount.PAD_HALF_WIDTH_MM:g} mm of the "
            f"rivet line"
        )
