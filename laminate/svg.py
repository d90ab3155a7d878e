"""An SVG preview of a sheet: every layer's material and cuts, a colour per layer and a line style
per cut kind. Plain text, byte-stable."""
from __future__ import annotations

from html import escape

from laminate.geometry import polygons
from laminate.paths import CutPath
from laminate.sheet import Sheet

DASH = {"CUT": "", "JIG": "1.5,1", "RELEASE": "4,2", "ETCH": "0.5,0.5"}
WIDTH = {"CUT": 0.25, "JIG": 0.3, "RELEASE": 0.5, "ETCH": 0.2}
RELEASE_COLOUR = "#c000c0"


def _ring(coords) -> str:
    return "M" + "L".join(f"{x:.3f},{y:.3f}" for x, y in coords) + "Z"


def _path(p: CutPath) -> str:
    if p.circle is not None:
        c = p.circle
        r = c.d / 2.0
        return (f"M{c.x - r:.3f},{c.y:.3f}A{r:.3f},{r:.3f} 0 1 0 {c.x + r:.3f},{c.y:.3f}"
                f"A{r:.3f},{r:.3f} 0 1 0 {c.x - r:.3f},{c.y:.3f}Z")
    return _ring(p.points)


def sheet_svg(sheet: Sheet, layer_paths: list[list[CutPath]], release: list[CutPath], title: str) -> str:
    w, h = sheet.size_mm
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{w:.3f}mm" height="{h + 12:.3f}mm" '
        f'viewBox="0 -12 {w:.3f} {h + 12:.3f}">',
        f"<title>{escape(title)}</title>",
        f'<text x="2" y="-4" font-size="5" font-family="sans-serif">{escape(title)}</text>',
        f'<g transform="translate(0,{h:.3f}) scale(1,-1)">',
        f'<rect x="0" y="0" width="{w:.3f}" height="{h:.3f}" fill="#fafafa" stroke="#999" stroke-width="0.2"/>',
    ]
    for i, material in enumerate(sheet.stack.layers):
        shapes = [poly for part in sheet.parts for poly in polygons(part.laminate.layers[i])]
        d = "".join(_ring(p.exterior.coords) + "".join(_ring(r.coords) for r in p.interiors) for p in shapes)
        out.append(f'<g id="{escape(sheet.stack.file_stem(i))}">')
        if d:
            out.append(f'<path d="{d}" fill="{material.colour}" fill-opacity="0.12" fill-rule="evenodd" '
                       f'stroke="none"/>')
        for p in layer_paths[i]:
            out.append(f'<path d="{_path(p)}" fill="none" stroke="{material.colour}" '
                       f'stroke-width="{WIDTH[p.kind]}" stroke-dasharray="{DASH[p.kind]}"/>')
        out.append("</g>")
    out.append('<g id="pass2-release">')
    for p in release:
        if p.kind == "RELEASE":
            out.append(f'<path d="{_path(p)}" fill="none" stroke="{RELEASE_COLOUR}" '
                       f'stroke-width="{WIDTH[p.kind]}" stroke-dasharray="{DASH[p.kind]}"/>')
    out.append("</g>")
    for t in (t for part in sheet.parts for t in part.labels):
        out.append(f'<text x="{t.x:.3f}" y="{-t.y:.3f}" font-size="{t.height_mm:.3f}" text-anchor="middle" '
                   f'dominant-baseline="middle" fill="#555" font-family="sans-serif" '
                   f'transform="scale(1,-1)">{escape(t.text)}</text>')
    out.append("</g>")
    x = max(w * 0.45, 60.0)
    legend = [(sheet.stack.file_stem(i), m.colour) for i, m in enumerate(sheet.stack.layers)]
    legend.append(("release", RELEASE_COLOUR))
    for name, colour in legend:
        out.append(f'<text x="{x:.3f}" y="-4" font-size="3" fill="{colour}" '
                   f'font-family="sans-serif">{escape(name)}</text>')
        x += 3.0 * 0.6 * len(name) + 4.0
    out.append("</svg>")
    return "\n".join(out) + "\n"
