"""A fin outline from a DXF drawing, read with ezdxf: blocks decomposed (INSERTs, nested, MINSERT arrays),
curves as they are (LINE, ARC, CIRCLE, ELLIPSE, SPLINE, LWPOLYLINE with bulges, POLYLINE), pieces
chained into loops, drawing units from `$INSUNITS` (unitless drawings are taken as mm)."""
from __future__ import annotations

import io
from collections.abc import Iterator

import numpy as np
from ezdxf import recover, units
from ezdxf.audit import AuditError
from ezdxf.disassemble import recursive_decompose
from ezdxf.lldxf.const import DXFError
from ezdxf.path import make_path

from fins.importer.drawing import MAX_ENTITIES, Drawing, OutlineError, collect, flatten, require_count

CURVES = ("LINE", "ARC", "CIRCLE", "ELLIPSE", "SPLINE", "LWPOLYLINE", "POLYLINE")
ANNOTATIONS = ("DIMENSION", "ARC_DIMENSION", "LARGE_RADIAL_DIMENSION", "LEADER", "MLEADER", "TEXT", "MTEXT",
               "ATTRIB", "ATTDEF", "HATCH", "MPOLYGON", "IMAGE", "WIPEOUT", "VIEWPORT")


def mm_per_unit(insunits: object) -> float:
    """mm per drawing unit for a `$INSUNITS` code (0, unitless, is taken as mm)."""
    try:
        code = int(insunits)  # type: ignore[call-overload]  # ValueError/TypeError below
        return 1.0 if code == 0 else units.conversion_factor(code, units.MM)  # type: ignore[arg-type]
    except (TypeError, ValueError, IndexError):
        raise OutlineError(f"$INSUNITS = {insunits!r} is not a unit code (0-24, 4 = mm)") from None


def visible(entity, doc) -> bool:
    """False for an entity on a layer that is switched off or frozen (construction lines, a hidden sketch)."""
    name = entity.dxf.get("layer", "0")
    if not doc.layers.has_entry(name):
        return True
    layer = doc.layers.get(name)
    return not (layer.is_off() or layer.is_frozen())


def decomposed(entities: list) -> Iterator:
    """ezdxf's block decomposition of `entities`, its failures on a damaged drawing as OutlineError."""
    stream = iter(recursive_decompose(entities))
    while True:
        try:
            yield next(stream)
        except StopIteration:
            return
        except (DXFError, ValueError, TypeError, ZeroDivisionError, IndexError, KeyError, RecursionError) as e:
            raise OutlineError(f"the DXF's blocks cannot be decomposed ({type(e).__name__})") from None


def read_dxf(data: bytes) -> Drawing:
    try:
        doc, auditor = recover.read(io.BytesIO(data))
    except (OSError, DXFError, UnicodeDecodeError, LookupError, ValueError, TypeError) as e:
        raise OutlineError(f"not a DXF file ({type(e).__name__})") from None
    if any(err.code == AuditError.INVALID_BLOCK_REFERENCE_CYCLE for err in auditor.errors):
        raise OutlineError("a block of the DXF inserts itself (a block reference cycle)")
    scale = mm_per_unit(doc.header.get("$INSUNITS", 0))
    to_mm = np.diag([scale, scale, 1.0])
    top = [e for e in doc.modelspace() if e.dxftype() not in ANNOTATIONS and visible(e, doc)]
    require_count(len(top), MAX_ENTITIES, "entities")
    pieces = []
    for count, entity in enumerate(decomposed(top), start=1):
        require_count(count, MAX_ENTITIES, "entities once its blocks are decomposed")
        if entity.dxftype() not in CURVES:
            continue
        try:
            curve = make_path(entity)
        except (ValueError, TypeError, ZeroDivisionError, IndexError):
            continue  # a degenerate curve (zero radius, a spline without control points) draws nothing
        pieces += flatten(curve, to_mm, f"the DXF's {entity.dxftype()} #{entity.dxf.get('handle', '?')}")
    return collect(pieces, to_mm)
