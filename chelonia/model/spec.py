"""The crawler design spec: frozen, validated dataclasses — the one source of truth for parameters.

All lengths in mm, angles in degrees. A bad value raises DesignError naming the field, the value
and the allowed range. The tag is a content hash of the canonical form (label and parent excluded).
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from chelonia.errors import DesignError
from chelonia.model.params import param, parse_value, section_fields, validate_section
from fins import family, mount
from fins.library import FAMILY_CLAWS, MAX_SCALLOPS, family_fin, library_fin, outline_from_polygon
from fins.outline import FinOutline, traced_polygon
from hardware.profiles import profile
from laminate.features import RELEASE_MARGIN_MM
from laminate.materials import Stack, five_layer

SPEC_SCHEMA = 1
FIN_SHAPES = ("caretta", "natator", "rectangle", "ellipse", "family", "traced")
RIVET_GRIP_MM = 6.5  # material an OLLO-type 4 mm rivet clamps


MAX_TOML_BYTES = 2**20  # a design file is a few KiB; anything far larger is not one


@dataclass(frozen=True)
class Body:
    length_mm: float = param(200.0, "mm", "body plate length, tail to nose", lo=120, hi=400)
    width_mm: float = param(130.0, "mm", "body plate width", lo=80, hi=300)
    apex_length_mm: float = param(32.0, "mm", "length of the apex flap ahead of its hinge", lo=10, hi=80)
    apex_upturn_deg: float = param(30.0, "deg", "how far the apex flap is folded up", lo=0, hi=75)
    apex_chamfer_mm: float = param(14.0, "mm", "chamfer of the flap's front corners", lo=0, hi=40)
    tail_length_mm: float = param(55.0, "mm", "length of the tapered tail", lo=0, hi=200)
    tail_width_ratio: float = param(0.55, "-", "tail end width / body width", lo=0.2, hi=1.0)
    shoulder_x_mm: float = param(-15.0, "mm", "base-servo shafts ahead of the plate centre", lo=-100, hi=150)
    shoulder_inset_mm: float = param(16.0, "mm", "base-servo shafts inside the side edges", lo=5, hi=60)

    def __post_init__(self) -> None:
        validate_section(self, "body")


@dataclass(frozen=True)
class Arm:
    length_mm: float = param(60.0, "mm", "base-servo shaft to fin-servo shaft", lo=20, hi=200)
    width_mm: float = param(26.0, "mm", "width of the arm's top face", lo=14, hi=60)
    base_range_deg: float = param(40.0, "deg", "base joint limit either side of sideways", lo=5, hi=80)
    fin_up_deg: float = param(35.0, "deg", "fin joint limit above horizontal", lo=0, hi=90)
    fin_down_deg: float = param(55.0, "deg", "fin joint limit below horizontal", lo=5, hi=90)
    fin_neutral_deg: float = param(-15.0, "deg", "fin joint neutral angle (+ up)", lo=-60, hi=45)

    def __post_init__(self) -> None:
        validate_section(self, "arm")
        if not -self.fin_down_deg <= self.fin_neutral_deg <= self.fin_up_deg:
            raise DesignError(
                f"arm.fin_neutral_deg = {self.fin_neutral_deg:g}: must lie within the fin joint's "
                f"limits, in [-{self.fin_down_deg:g}, {self.fin_up_deg:g}] deg "
                f"(-arm.fin_down_deg to arm.fin_up_deg)"
            )


@dataclass(frozen=True)
class Fin:
    shape: str = param("caretta", "-", "fin outline", choices=FIN_SHAPES)
    span_ratio: float = param(0.5, "-", "fin span / body width (all fins scale with the body)", lo=0.2, hi=1.2)
    family: tuple = param(
        (),
        "-",
        "smooth-family parameters (shape = family): " + ", ".join(family.NAMES),
        max_len=len(family.BOX),
        items=tuple((b.lo, b.hi) for b in family.BOX),
    )
    outline: tuple = param(
        (), "-", "traced outline (shape = traced): x0, y0, x1, y1, ... in spans from the root", max_len=4000
    )
    pitch_deg: float = param(
        0.0,
        "deg",
        "fin plate turned about its span axis on its mount (0: the plate "
        "holds the fin joint's axis; + turns the leading edge forward; the cut files build 0 only)",
        lo=-60,
        hi=60,
    )
    claws: int = param(
        0,
        "-",
        "claws on the leading edge (shape = family): the first n of the loggerhead's",
        lo=0,
        hi=len(FAMILY_CLAWS),
    )
    scallops: int = param(
        0,
        "-",
        "scallops along the trailing edge (shape = family), the loggerhead's depth over its scalloped stretch",
        lo=0,
        hi=MAX_SCALLOPS,
    )

    def __post_init__(self) -> None:
        validate_section(self, "fin")
        for name in ("claws", "scallops"):
            if getattr(self, name) and self.shape != "family":
                raise DesignError(
                    f"fin.{name} = {getattr(self, name)}: only allowed with fin.shape = family "
                    f"(the library's fins carry their own)"
                )
        object.__setattr__(self, "family", tuple(float(v) for v in self.family))
        object.__setattr__(self, "outline", tuple(float(v) for v in self.outline))
        if self.shape == "family":
            why = family.check_params(self.family)
            if why:
                raise DesignError(f"fin.family = {self.family!r}: {why}")
        elif self.family:
            raise DesignError(f"fin.family = {self.family!r}: only allowed with fin.shape = family")
        if self.shape == "traced":
            if len(self.outline) < 6 or len(self.outline) % 2:
                raise DesignError(f"fin.outline: needs x, y pairs of at least 3 points, got {len(self.outline)} values")
        elif self.outline:
            raise DesignError("fin.outline: only allowed with fin.shape = traced")


@dataclass(frozen=True)
class StackSpec:
    rigid_mm: float = param(1.0, "mm", "poster-board thickness (layers 1 and 5)", lo=0.3, hi=3)
    adhesive_mm: float = param(0.05, "mm", "heat-activated adhesive film (layers 2 and 4)", lo=0.01, hi=0.3)
    flexible_mm: float = param(0.05, "mm", "polyester film (layer 3)", lo=0.012, hi=0.5)
    # paperboard at 50 % RH: machine direction 4-8 GPa, cross direction 1.5-3.5 GPa (Niskanen (ed.), Paper
    # Physics, 2nd ed., 2008): a prior; measure your board (docs/simulator.md) and set it here
    board_modulus_mpa: float = param(
        5000.0,
        "MPa",
        "poster-board's Young's modulus along the fins' span (cut the fin sheet with the board's grain along x)",
        lo=100,
        hi=20000,
    )
    board_poisson: float = param(0.3, "-", "poster-board's Poisson's ratio", lo=0.0, hi=0.49)
    film_modulus_mpa: float = param(
        4900.0, "MPa", "polyester film's Young's modulus (Mylar bulletin H-37232-3)", lo=100, hi=20000
    )

    def __post_init__(self) -> None:
        validate_section(self, "stack")

    @property
    def thickness_mm(self) -> float:
        return 2 * self.rigid_mm + 2 * self.adhesive_mm + self.flexible_mm

    def model(self) -> Stack:
        return five_layer(
            self.rigid_mm,
            self.adhesive_mm,
            self.flexible_mm,
            self.board_modulus_mpa,
            self.board_poisson,
            self.film_modulus_mpa,
        )


@dataclass(frozen=True)
class HingeSpec:
    width_mm: float = param(
        1.5,
        "mm",
        "narrowest flexure hinge gap in the rigid layers; a hinge folded further "
        "gets the gap its fold angle needs, 2·d·tan(θ/2) (docs/hinges.md)",
        lo=0.2,
        hi=6,
    )
    min_ligament_mm: float = param(1.5, "mm", "narrowest material allowed between two cuts", lo=0.5, hi=5)

    def __post_init__(self) -> None:
        validate_section(self, "hinge")


@dataclass(frozen=True)
class CutSpec:
    kerf_mm: float = param(
        0.1, "mm", "laser kerf compensated at export (0 leaves it to the laser software)", lo=0, hi=0.5
    )
    # lo: a support bridge must reach across the widest release cut it survives (laminate.features)
    gap_mm: float = param(1.5, "mm", "gap the first pass clears around each part", lo=RELEASE_MARGIN_MM, hi=5)
    support_width_mm: float = param(1.0, "mm", "width of the bridges holding parts until release", lo=0.3, hi=5)
    spacing_mm: float = param(6.0, "mm", "web between neighbouring parts", lo=2, hi=30)
    margin_mm: float = param(15.0, "mm", "sheet border around the parts (holds the jig holes)", lo=8, hi=50)
    jig_hole_mm: float = param(5.0, "mm", "jig-pin hole diameter", lo=2, hi=10)
    bed_width_mm: float = param(600.0, "mm", "laser bed width", lo=100, hi=2000)
    bed_height_mm: float = param(400.0, "mm", "laser bed height", lo=100, hi=2000)
    stock_width_mm: float = param(
        0.0,
        "mm",
        "width of the stock sheets the parts are nested on, as many as they need (0: one sheet cut to fit the parts)",
        lo=0,
        hi=2000,
    )
    stock_height_mm: float = param(0.0, "mm", "height of the stock sheets (0: fit the parts)", lo=0, hi=2000)

    def __post_init__(self) -> None:
        validate_section(self, "cut")

    @property
    def jig_inset_mm(self) -> float:
        return self.margin_mm / 2.0

    @property
    def stock_mm(self) -> tuple[float, float] | None:
        """The stock sheet's size, or None when each sheet is cut to fit its parts."""
        return (self.stock_width_mm, self.stock_height_mm) if self.stock_width_mm > 0 else None


@dataclass(frozen=True)
class ServoSpec:
    profile: str = param("xl320", "-", "servo profile", choices=("xl320", "ax12a", "sg90"))
    supply_v: float = param(0.0, "V", "servo supply voltage (0: the profile's recommended)", lo=0, hi=15)
    horn_plate_mm: float = param(3.0, "mm", "thickness of the printed horns' flange", lo=2.2, hi=6)
    print_clearance_mm: float = param(0.2, "mm", "radial clearance of printed sockets", lo=0.05, hi=0.6)
    hole_allowance_mm: float = param(0.35, "mm", "added to printed hole diameters", lo=0, hi=0.8)

    def __post_init__(self) -> None:
        validate_section(self, "servo")


@dataclass(frozen=True)
class Payload:
    controller_mass_g: float = param(15.0, "g", "controller board", lo=0, hi=300)
    battery_mass_g: float = param(40.0, "g", "battery", lo=0, hi=500)
    bay_length_mm: float = param(60.0, "mm", "room on the plate for board and battery, along x", lo=0, hi=250)
    bay_width_mm: float = param(40.0, "mm", "room on the plate for board and battery, across", lo=0, hi=200)

    def __post_init__(self) -> None:
        validate_section(self, "payload")


SECTIONS: dict[str, type] = {
    "body": Body,
    "arm": Arm,
    "fin": Fin,
    "stack": StackSpec,
    "hinge": HingeSpec,
    "cut": CutSpec,
    "servo": ServoSpec,
    "payload": Payload,
}
# fields added after designs were tagged: left out of the canonical form and the files at their defaults
LATER_FIELDS = (("fin", "claws"), ("fin", "scallops"))


def _round(v: Any) -> Any:
    if isinstance(v, float):
        r = round(v, 6)
        return 0.0 if r == 0 else r
    if isinstance(v, (tuple, list)):
        return [_round(x) for x in v]
    if isinstance(v, dict):
        return {k: _round(x) for k, x in v.items()}
    return v


@dataclass(frozen=True)
class CrawlerDesign:
    body: Body = field(default_factory=Body)
    arm: Arm = field(default_factory=Arm)
    fin: Fin = field(default_factory=Fin)
    stack: StackSpec = field(default_factory=StackSpec)
    hinge: HingeSpec = field(default_factory=HingeSpec)
    cut: CutSpec = field(default_factory=CutSpec)
    servo: ServoSpec = field(default_factory=ServoSpec)
    payload: Payload = field(default_factory=Payload)
    label: str = field(default="", compare=False)
    parent: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        _check_consistency(self)

    # identity -----------------------------------------------------------------------------------
    def spec_dict(self) -> dict[str, dict[str, Any]]:
        """The parameters, section by section (no label, no parent)."""
        return {name: {k: v for k, v in dataclasses.asdict(getattr(self, name)).items()} for name in SECTIONS}

    def lasting_spec(self) -> dict[str, dict[str, Any]]:
        """The parameters rounded to 1e-6, without the fields added later while at their defaults: a
        design that does not use them keeps its tag and its files read by earlier chelonia."""
        spec = _round(self.spec_dict())
        for section, name in LATER_FIELDS:
            if spec[section][name] == getattr(SECTIONS[section](), name):
                del spec[section][name]
        return spec

    def canonical(self) -> str:
        """JSON, sorted keys, floats rounded to 1e-6: the same geometry gives the same text."""
        return json.dumps(self.lasting_spec(), sort_keys=True, separators=(",", ":"))

    @property
    def tag(self) -> str:
        return hashlib.sha256((self.canonical() + str(SPEC_SCHEMA)).encode()).hexdigest()[:12]

    @property
    def body_tag(self) -> str:
        """Hash of everything but the fin: designs with the same body_tag share their body files."""
        spec = _round(self.spec_dict())
        spec.pop("fin")
        text = json.dumps(spec, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256((text + str(SPEC_SCHEMA)).encode()).hexdigest()[:12]

    def to_json(self) -> dict[str, Any]:
        return {"schema": SPEC_SCHEMA, "spec": self.lasting_spec(), "label": self.label, "parent": self.parent}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> "CrawlerDesign":
        schema = data.get("schema", SPEC_SCHEMA)
        if not isinstance(schema, int) or schema > SPEC_SCHEMA:
            raise DesignError(
                f"design schema {schema!r}: this chelonia reads schema <= {SPEC_SCHEMA}; upgrade chelonia to load it"
            )
        spec = data.get("spec", {k: v for k, v in data.items() if k in SECTIONS})
        return cls.from_spec(spec, label=data.get("label") or "", parent=data.get("parent"))

    @classmethod
    def from_spec(cls, spec: dict[str, Any], label: str = "", parent: str | None = None) -> "CrawlerDesign":
        sections = {}
        for name, values in spec.items():
            if name not in SECTIONS:
                raise DesignError(f"{name}: unknown section{_suggest(name, SECTIONS)}")
            if not isinstance(values, dict):
                raise DesignError(f"{name}: must be a table of parameters")
            known = {f.name for f in dataclasses.fields(SECTIONS[name])}
            for key in values:
                if key not in known:
                    raise DesignError(f"{name}.{key}: unknown parameter{_suggest(key, known, name + '.')}")
            clean = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
            sections[name] = SECTIONS[name](**clean)
        return cls(**sections, label=label, parent=parent)

    @classmethod
    def from_toml(cls, path: Path) -> "CrawlerDesign":
        try:
            size = Path(path).stat().st_size
            if size > MAX_TOML_BYTES:
                raise DesignError(
                    f"--from {path}: {size} bytes; a TOML design file is at most {MAX_TOML_BYTES // 2**10} KiB"
                )
            data = tomllib.loads(Path(path).read_text())
        except FileNotFoundError:
            raise DesignError(f"--from {path}: no such file") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
            raise DesignError(f"--from {path}: not a TOML design file ({e})") from None
        except RecursionError:
            raise DesignError(f"--from {path}: not a TOML design file (nested too deeply)") from None
        label = data.pop("label", "")
        parent = data.pop("parent", None)
        schema = data.pop("schema", SPEC_SCHEMA)
        return cls.from_json({"schema": schema, "spec": data, "label": label, "parent": parent})

    # edits ----------------------------------------------------------------------------------------
    def with_updates(self, assignments: dict[str, Any]) -> "CrawlerDesign":
        """A new design with `section.name=value` assignments: values as text (as on the CLI) or as
        Python values ({"body.width_mm": 140}), validated like every other value."""
        spec = self.spec_dict()
        for key, text in assignments.items():
            section, _, name = key.partition(".")
            if section not in SECTIONS:
                raise DesignError(f"--set {key}: unknown section {section!r}{_suggest(section, SECTIONS)}")
            hints = typing.get_type_hints(SECTIONS[section])
            if name not in hints or name not in spec[section]:
                raise DesignError(f"--set {key}: unknown parameter{_suggest(name, spec[section], section + '.')}")
            if not isinstance(text, str):
                spec[section][name] = tuple(text) if isinstance(text, (list, tuple)) else text
                continue
            try:
                spec[section][name] = parse_value(text, hints[name])
            except ValueError:
                meta, default = {n: (m, d) for n, m, d in section_fields(SECTIONS[section])}[name]
                kind = {int: "an integer", float: "a number"}.get(type(default), "")
                unit = f" ({meta.unit})" if meta.unit != "-" else ""
                raise DesignError(
                    f"{key} = {text!r}: must be {kind + ' ' if kind else ''}{meta.range_text()}{unit}"
                ) from None
        return CrawlerDesign.from_spec(spec, label=self.label, parent=self.parent)

    def with_fin(
        self, name_or_path: str | Path, span_ratio: float | None = None, **import_options: Any
    ) -> "CrawlerDesign":
        """The same body with another fin: a library name or a traced outline file. A traced fin keeps the
        size it was drawn at (its span / body.width_mm) unless `span_ratio` scales it."""
        spec = self.spec_dict()
        text = str(name_or_path)
        if text in FIN_SHAPES and text not in ("family", "traced"):
            spec["fin"] = {**spec["fin"], "shape": text, "family": (), "outline": ()}
        else:
            from fins.importer import OutlineError, import_outline

            if not Path(text).suffix and not Path(text).exists():
                names = [s for s in FIN_SHAPES if s not in ("family", "traced")]
                raise DesignError(
                    f"--fin {text}: neither a fin of the library ({', '.join(names)}) nor an "
                    f"outline file (.dxf, .svg, .csv)"
                )
            try:
                outline = import_outline(Path(text), **import_options)
            except OutlineError as e:
                raise DesignError(f"--fin {text}: {e}") from None
            span = outline.span_mm
            pts = outline.points.copy()
            pts[:, 0] -= mount.ROOT_X_MM
            spec["fin"] = {
                "shape": "traced",
                "span_ratio": span / self.body.width_mm if span_ratio is None else span_ratio,
                "family": (),
                "outline": tuple(float(v) for v in (pts / span).ravel()),
            }
        return CrawlerDesign.from_spec(spec, label=self.label, parent=self.parent)

    def with_fin_and_updates(
        self, fin: str | Path | None, updates: dict[str, Any], **import_options: Any
    ) -> "CrawlerDesign":
        """The `section.name=value` updates, then the fin: the updates win where both speak (a traced fin
        takes a fin.span_ratio given as its size); DesignError if they name the fin's shape too."""
        clash = [k for k in updates if k in ("fin.shape", "fin.family", "fin.outline")]
        if fin is not None and clash:
            raise DesignError(f"--set {clash[0]}: --fin {fin} chooses the fin already; give one of them")
        d = self.with_updates(updates) if updates else self
        if fin is None:
            return d
        return d.with_fin(fin, span_ratio=d.fin.span_ratio if "fin.span_ratio" in updates else None, **import_options)

    def with_label(self, label: str | None = None, parent: str | None = None) -> "CrawlerDesign":
        return dataclasses.replace(
            self, label=self.label if label is None else label, parent=self.parent if parent is None else parent
        )

    # derived --------------------------------------------------------------------------------------
    @property
    def fin_span_mm(self) -> float:
        return self.fin.span_ratio * self.body.width_mm

    def fin_outline(self) -> FinOutline:
        if self.fin.shape == "family":
            return family_fin(self.fin.family, self.fin_span_mm, claws=self.fin.claws, scallops=self.fin.scallops)
        if self.fin.shape == "traced":
            return outline_from_polygon("traced", traced_polygon(self.fin.outline, self.fin_span_mm))
        return library_fin(self.fin.shape, self.fin_span_mm)

    def stack_model(self) -> Stack:
        return self.stack.model()

    def diff(self, other: "CrawlerDesign") -> list[tuple[str, Any, Any]]:
        """(parameter, this value, other value) for every parameter that differs."""
        a, b = _round(self.spec_dict()), _round(other.spec_dict())
        out = []
        for section in SECTIONS:
            for key in a[section]:
                if a[section][key] != b[section][key]:
                    out.append((f"{section}.{key}", a[section][key], b[section][key]))
        return out


def _suggest(word: str, options, prefix: str = "") -> str:
    close = difflib.get_close_matches(word, list(options), n=1)
    return f"; did you mean {prefix}{close[0]}?" if close else ""


def _check_consistency(d: CrawlerDesign) -> None:
    """Rules that tie parameters of different sections together and need no geometry (the rules that do:
    chelonia.model.validate)."""
    b, c, h = d.body, d.cut, d.hinge
    drive = profile(d.servo.profile).drive
    if d.servo.supply_v and drive is not None:
        lo, _, hi = drive.supply_v
        if not lo <= d.servo.supply_v <= hi:
            raise DesignError(
                f"servo.supply_v = {d.servo.supply_v:g}: must be in [{lo:g}, {hi:g}] V for the "
                f"{d.servo.profile} (or 0 for its recommended {drive.supply_v[1]:g} V)"
            )
    if h.width_mm <= 2 * c.kerf_mm:
        raise DesignError(
            f"hinge.width_mm = {h.width_mm:g}: must be > 2 x cut.kerf_mm = {2 * c.kerf_mm:g} mm "
            f"so the gap survives the kerf"
        )
    if (c.stock_width_mm > 0) != (c.stock_height_mm > 0):
        raise DesignError(
            f"cut.stock_height_mm = {c.stock_height_mm:g}: give both stock sides or neither "
            f"(cut.stock_width_mm = {c.stock_width_mm:g}); must be > 0 with the width set, 0 without"
        )
    if c.gap_mm <= c.kerf_mm:
        raise DesignError(f"cut.gap_mm = {c.gap_mm:g}: must be > cut.kerf_mm = {c.kerf_mm:g} mm")
    if c.margin_mm < c.jig_hole_mm + 4.0:
        raise DesignError(
            f"cut.margin_mm = {c.margin_mm:g}: must be >= cut.jig_hole_mm + 4 = "
            f"{c.jig_hole_mm + 4:g} mm to hold the jig holes"
        )
    if b.tail_length_mm + b.apex_length_mm > b.length_mm - 60.0:
        raise DesignError(
            f"body.tail_length_mm = {b.tail_length_mm:g}: tail and apex leave less than 60 mm "
            f"of plate; must be <= {b.length_mm - 60.0 - b.apex_length_mm:g} mm"
        )
    span_min = mount.PAD_END_X_MM - mount.ROOT_X_MM + 12.0
    if d.fin_span_mm < span_min:
        raise DesignError(
            f"fin.span_ratio = {d.fin.span_ratio:g}: a {d.fin_span_mm:.0f} mm fin cannot carry "
            f"the mount; must be >= {math.ceil(span_min / b.width_mm * 1000) / 1000:g} "
            f"for body.width_mm = {b.width_mm:g}"
        )
    thick = d.stack.thickness_mm + d.servo.horn_plate_mm
    if thick > RIVET_GRIP_MM:
        most = (RIVET_GRIP_MM - d.servo.horn_plate_mm - 2 * d.stack.adhesive_mm - d.stack.flexible_mm) / 2
        raise DesignError(
            f"stack.rigid_mm = {d.stack.rigid_mm:g}: laminate {d.stack.thickness_mm:g} mm + "
            f"horn flange {d.servo.horn_plate_mm:g} mm exceed the {RIVET_GRIP_MM:g} mm grip "
            f"of the rivets; must be <= {at_most(most)} mm"
        )


def at_most(bound: float) -> str:
    """An upper limit as text, rounded down (at a micrometre) so that the shown value is allowed and a
    refused value never looks allowed: 1.675 for 1.675, never 1.68."""
    return f"{math.floor(bound * 1e6 + 1e-6) / 1e6:.6f}".rstrip("0").rstrip(".")
