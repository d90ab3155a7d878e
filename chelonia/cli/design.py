"""`chelonia design ...` and `chelonia fin list`: generate, register and inspect tagged designs."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Optional

import typer
from rich import box
from rich.table import Table

from chelonia.cli.common import JSON, WholeWordTable, id_column, ledger, read_ledger
from chelonia.cli.output import console, print_json
from chelonia.errors import UserError


def design_new(
    fin: Optional[str] = typer.Option(
        None, "--fin", help="caretta | natator | rectangle | ellipse | FILE (.dxf/.svg/.csv)"
    ),
    base: Optional[Path] = typer.Option(None, "--from", help="a TOML design file to start from"),
    sets: list[str] = typer.Option([], "--set", help="section.name=value, repeatable (see `design params`)"),
    parent: Optional[str] = typer.Option(None, "--parent", help="tag of the design this one iterates on"),
    label: Optional[str] = typer.Option(None, "--label", help="a human label (not part of the tag)"),
    fin_root: Optional[str] = typer.Option(
        None, "--fin-root", help="X,Y of the traced fin's root point, in the file's own coordinates"
    ),
    fin_tip: Optional[str] = typer.Option(
        None, "--fin-tip", help="X,Y of the traced fin's tip point, in the file's own coordinates"
    ),
    force: bool = typer.Option(False, "--force", help="write the files even if a check fails"),
    stock: Optional[str] = typer.Option(
        None,
        "--stock",
        help="WxH in mm, e.g. 600x400: nest the parts on stock sheets of this size, as many as they need",
    ),
    json_out: bool = JSON,
) -> None:
    """Generate cut files, horns and BUILD.md for a design; prints its tag and where the files are."""
    from chelonia.jobs.designs import build_design, new_design, parse_point, stock_sets

    d = build_design(
        base,
        sets + stock_sets(stock),
        fin,
        parent,
        label,
        parse_point(fin_root, "--fin-root"),
        parse_point(fin_tip, "--fin-tip"),
    )
    with ledger() as led:
        result = new_design(led, d, force=force)
    s = result.summary()
    if json_out:
        print_json(s)
        return
    console.print(f"design {s['tag']} ({d.fin.shape} fin) written to {s['folder']}")
    if result.lineage_kept:
        console.print(
            f"{s['tag']} was registered before: it keeps its label {s['label']!r} and parent "
            f"{s['parent'] or '-'} (change them with `chelonia design label {s['tag']} --label ... "
            f"--parent ...`)",
            highlight=False,
            markup=False,
            soft_wrap=True,
        )
    if result.body_unchanged_from:
        console.print(f"body files identical to {result.body_unchanged_from}: only the fin sheet needs cutting")
    console.print(f"estimated mass {s['mass_g']:.0f} g; checks {'all passed' if s['checks_ok'] else 'FAILED (forced)'}")
    for p in (p for p in s["files"] if p == "BUILD.md" or p.endswith(("preview.svg", "outline.dxf", "coupon.stl"))):
        console.print(f"  {s['files'][p]}", highlight=False)


def design_label(
    tag: str = typer.Argument(..., help="design tag (or a unique prefix)"),
    label: Optional[str] = typer.Option(None, "--label", help="the new label"),
    parent: Optional[str] = typer.Option(None, "--parent", help='the new parent tag ("" clears it)'),
    json_out: bool = JSON,
) -> None:
    """Change a design's label or parent: the only way to change them once a design is registered."""
    from chelonia.jobs.designs import set_lineage

    with ledger() as led:
        d = set_lineage(led, tag, label, parent)
    if json_out:
        print_json({"tag": d.tag, "label": d.label, "parent": d.parent})
        return
    console.print(
        f"design {d.tag}: label {d.label!r}, parent {d.parent or '-'}", highlight=False, markup=False, soft_wrap=True
    )


def design_list(json_out: bool = JSON) -> None:
    """Every registered design."""
    with read_ledger() as led:
        rows = led.designs()
    if json_out:
        print_json(
            [
                {
                    "tag": r.tag,
                    "label": r.label,
                    "parent": r.parent,
                    "fin": r.fin,
                    "body_tag": r.body_tag,
                    "folder": r.folder,
                    "created": r.created,
                }
                for r in rows
            ]
        )
        return
    t = Table(
        id_column("tag", [r.tag for r in rows]),
        "fin",
        "label",
        id_column("parent", [r.parent or "" for r in rows]),
        id_column("body", [r.body_tag for r in rows]),
    )
    for r in rows:
        t.add_row(r.tag, r.fin, r.label, r.parent or "", r.body_tag)
    console.print(t)


def design_show(tag: str = typer.Argument(..., help="design tag (or a unique prefix)"), json_out: bool = JSON) -> None:
    """A design's parameters, files and checks."""
    import json

    with read_ledger() as led:
        row = led.design(tag)
        files = led.artifacts(row.tag)
    meta_path = Path(row.folder) / "design.json"
    if not meta_path.is_file():  # the files were deleted, or the home moved without them
        missing = meta_path if Path(row.folder).is_dir() else Path(row.folder)
        raise UserError(
            f"design {row.tag}: {missing} is missing (deleted, or not copied with the home); "
            f"restore it from a copy of the home"
        )
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError):  # damaged: the checks are unknown, not passed
        meta = None
    out = {
        "tag": row.tag,
        "label": row.label,
        "parent": row.parent,
        "body_tag": row.body_tag,
        "spec": row.spec,
        "folder": row.folder,
        "files": files,
        "checks": (meta or {}).get("checks"),
        "mass": (meta or {}).get("mass", {}),
        "fin": (meta or {}).get("fin", {}),
    }
    if json_out:
        print_json(out)
        return
    console.print(f"{row.tag} {row.label}  parent {row.parent or '-'}  folder {row.folder}", highlight=False)
    t = Table("parameter", "value")
    for section, values in row.spec.items():
        for k, v in values.items():
            if isinstance(v, list) and len(v) > 6:
                v = f"[{len(v)} values]"
            t.add_row(f"{section}.{k}", str(v))
    console.print(t)
    if out["checks"] is None:
        console.print(f"{len(files)} files; checks: unknown ({meta_path} is unreadable)", highlight=False)
        return
    failed = [c for group in out["checks"].values() for c in group if not c["ok"]]
    console.print(f"{len(files)} files; checks: {'all passed' if not failed else f'{len(failed)} FAILED'}")


def design_diff(
    a: str = typer.Argument(..., help="a design tag (or a unique prefix)"),
    b: str = typer.Argument(..., help="the design to compare it with"),
    json_out: bool = JSON,
) -> None:
    """The parameters that differ between two designs."""
    from chelonia.jobs.designs import load_design

    with read_ledger() as led:
        da, db = load_design(led, a), load_design(led, b)
    rows = [{"parameter": k, "a": va, "b": vb} for k, va, vb in da.diff(db)]
    if json_out:
        print_json({"a": da.tag, "b": db.tag, "changed": rows})
        return
    t = Table("parameter", da.tag, db.tag, title=f"{len(rows)} changed parameter(s)")
    for r in rows:
        fmt = [f"[{len(v)} values]" if isinstance(v, list) and len(v) > 6 else str(v) for v in (r["a"], r["b"])]
        t.add_row(r["parameter"], *fmt)
    console.print(t)


def design_params(
    markdown: bool = typer.Option(False, "--markdown", help="as a markdown table"), json_out: bool = JSON
) -> None:
    """Every design parameter with its unit, default, range and help."""
    from chelonia.model.parameter_docs import parameter_rows, parameters_markdown

    if json_out:
        print_json(parameter_rows())
    elif markdown:
        sys.stdout.write(parameters_markdown())
    else:
        rows = parameter_rows()
        t = WholeWordTable(
            id_column("parameter", [r["parameter"] for r in rows]),
            "unit",
            "default",
            "range",
            "help",
            box=box.SIMPLE_HEAD,
        )
        for r in rows:
            t.add_row(r["parameter"], r["unit"], str(r["default"]), r["range"], r["help"])
        console.print(t)


def fin_list(
    width: float = typer.Option(130.0, "--body-width", help="body width the fins scale with (mm)"),
    json_out: bool = JSON,
) -> None:
    """The fin library with area, span, chord and aspect ratio."""
    from chelonia.model.spec import CrawlerDesign
    from chelonia.model.validate import validate
    from fins.library import LETTERS, LIBRARY, describe

    rows = []
    for name in LIBRARY:
        d = validate(CrawlerDesign().with_updates({"body.width_mm": str(width), "fin.shape": name}))
        rows.append({"fin": name, "letter": LETTERS[name], "description": describe(name), **d.fin_outline().summary()})
    if json_out:
        print_json(rows)
        return
    t = Table("", "fin", "area cm²", "span mm", "chord mm", "aspect", "outline", title=f"body width {width:g} mm")
    for r in rows:
        t.add_row(
            r["letter"],
            r["fin"],
            f"{r['area_mm2'] / 100:.1f}",
            f"{r['span_mm']:.1f}",
            f"{r['chord_mm']:.1f}",
            f"{r['aspect_ratio']:.2f}",
            r["description"][3:],
        )
    console.print(t)
