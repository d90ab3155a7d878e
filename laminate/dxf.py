"""DXF export: R2010, millimetres, closed LWPOLYLINEs and true CIRCLEs, one DXF layer per cut kind.

Files are byte-stable: the same paths give the same bytes (fixed header metadata, sorted paths,
coordinates rounded to 0.1 µm).
"""
from __future__ import annotations

import contextlib
import io

import ezdxf
from ezdxf import units
from ezdxf.enums import TextEntityAlignment

from laminate.features import Label
from laminate.paths import CutPath

LAYER_COLOURS = {"JIG": 5, "CUT": 1, "RELEASE": 6, "ETCH": 3}  # ACI: blue, red, magenta, green


@contextlib.contextmanager
def fixed_metadata():
    """Write constant creation/update dates and GUIDs so identical drawings give identical bytes."""
    before = ezdxf.options.write_fixed_meta_data_for_testing
    ezdxf.options.write_fixed_meta_data_for_testing = True
    try:
        yield
    finally:
        ezdxf.options.write_fixed_meta_data_for_testing = before


def dxf_bytes(paths: list[CutPath], labels: tuple[Label, ...] = (),
              extents: tuple[float, float, float, float] | None = None) -> bytes:
    with fixed_metadata():
        doc = ezdxf.new("R2010", setup=False)
        doc.units = units.MM
        doc.header["$MEASUREMENT"] = 1
        for name, colour in LAYER_COLOURS.items():
            doc.layers.add(name, color=colour)
        msp = doc.modelspace()
        for p in paths:
            attribs = {"layer": p.kind}
            if p.circle is not None:
                msp.add_circle((p.circle.x, p.circle.y), p.circle.d / 2.0, dxfattribs=attribs)
            else:
                msp.add_lwpolyline(p.points, format="xy", close=True, dxfattribs=attribs)
        for t in labels:
            text = msp.add_text(t.text, height=t.height_mm, dxfattribs={"layer": "ETCH"})
            text.set_placement((t.x, t.y), align=TextEntityAlignment.MIDDLE_CENTER)
        if extents is not None:
            doc.header["$EXTMIN"] = (extents[0], extents[1], 0.0)
            doc.header["$EXTMAX"] = (extents[2], extents[3], 0.0)
        # ezdxf registers the CLASSES of the entity types in use from a set, whose order follows the
        # string hash seed; registering them first, sorted, makes the section order fixed
        for name in sorted(doc.entitydb.dxf_types_in_use()):
            doc.classes.add_class(name)
        stream = io.StringIO()
        doc.write(stream)
    return stream.getvalue().encode("utf-8")

