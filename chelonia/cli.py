"""The chelonia command line (typer + rich). Every command has --json."""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Optional

import typer
from rich.table import Table

from chelonia import __version__
from chelonia.errors import UserError
from chelonia.home import writable_home
from chelonia.ledger import Ledger
from chelonia.output import console, err_console, print_json

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Design, fabricate and teach laminate crawling robots inspired by sea turtles.")
design_app = typer.Typer(no_args_is_help=True, help="Generate and inspect tagged designs.")
fin_app = typer.Typer(no_args_is_help=True, help="The fin library.")
app.add_typer(design_app, name="design")
app.add_typer(fin_app, name="fin")

STATE: dict[str, Any] = {"home": None}
JSON = typer.Option(False, "--json", help="machine-readable output")


@app.callback()
def _global(home: Optional[Path] = typer.Option(None, "--home", help="home folder (default $CHELONIA_HOME or ./outputs)"),
            version: bool = typer.Option(False, "--version", help="print the version")) -> None:
    if version:
        console.print(f"chelonia {__version__}")
        raise typer.Exit()
    STATE["home"] = home


def ledger() -> Ledger:
    return Ledger(writable_home(STATE["home"]))


# design ---------------------------------------------------------------------------------------------
@design_app.command("new")
def design_new(
    fin: Optional[str] = typer.Option(None, "--fin", help="caretta | natator | rectangle | ellipse | FILE (.dxf/.svg/.csv)"),
    base: Optional[Path] = typer.Option(None, "--from", help="a TOML design file to start from"),
    sets: list[str] = typer.Option([], "--set", help="section.name=value, repeatable (see `design params`)"),
    parent: Optional[str] = typer.Option(None, "--parent", help="tag of the design this one iterates on"),
    label: Optional[str] = typer.Option(None, "--label", help="a human label (not part of the tag)"),
    fin_root: Optional[str] = typer.Option(None, "--fin-root", help="X,Y of the traced fin's root point (mm)"),
    fin_tip: Optional[str] = typer.Option(None, "--fin-tip", help="X,Y of the traced fin's tip point (mm)"),
    force: bool = typer.Option(False, "--force", help="write the files even if a check fails"),
    json_out: bool = JSON,
) -> None:
    """Generate cut files, horns and BUILD.md for a design; prints its tag and where the files are."""
    from chelonia.designs import build_design, new_design, parse_point

    d = build_design(base, sets, fin, parent, label, parse_point(fin_root, "--fin-root"),
                     parse_point(fin_tip, "--fin-tip"))
    with ledger() as led:
        result = new_design(led, d, force=force)
    s = result.summary()
    if json_out:
        print_json(s)
        return
    console.print(f"design [bold]{s['tag']}[/] ({d.fin.shape} fin) written to {s['folder']}")
    if result.body_unchanged_from:
        console.print(f"body files identical to {result.body_unchanged_from}: only the fin sheet needs cutting")
    console.print(f"estimated mass {s['mass_g']:.0f} g; checks {'all passed' if s['checks_ok'] else 'FAILED (forced)'}")
    for p in sorted(s["files"]):
        if p.endswith((".dxf", ".stl", ".svg", ".md")) and ("pass2" in p or "preview" in p or p.startswith(("horns/horn-fin_left", "BUILD"))):
            console.print(f"  {s['files'][p]}")


@design_app.command("list")
def design_list(json_out: bool = JSON) -> None:
    """Every registered design."""
    with ledger() as led:
        rows = led.designs()
    if json_out:
        print_json([{"tag": r.tag, "label": r.label, "parent": r.parent, "fin": r.fin, "body_tag": r.body_tag,
                     "folder": r.folder, "created": r.created} for r in rows])
        return
    t = Table("tag", "fin", "label", "parent", "body")
    for r in rows:
        t.add_row(r.tag, r.fin, r.label, r.parent or "", r.body_tag)
    console.print(t)


@design_app.command("show")
def design_show(tag: str, json_out: bool = JSON) -> None:
    """A design's parameters, files and checks."""
    import json

    with ledger() as led:
        row = led.design(tag)
        files = led.artifacts(row.tag)
    meta_path = Path(row.folder) / "design.json"
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    out = {"tag": row.tag, "label": row.label, "parent": row.parent, "body_tag": row.body_tag, "spec": row.spec,
           "folder": row.folder, "files": files, "checks": meta.get("checks", {}), "mass": meta.get("mass", {}),
           "fin": meta.get("fin", {})}
    if json_out:
        print_json(out)
        return
    console.print(f"[bold]{row.tag}[/] {row.label}  parent {row.parent or '-'}  folder {row.folder}")
    t = Table("parameter", "value")
    for section, values in row.spec.items():
        for k, v in values.items():
            if isinstance(v, list) and len(v) > 6:
                v = f"[{len(v)} values]"
            t.add_row(f"{section}.{k}", str(v))
    console.print(t)
    failed = [c for group in out["checks"].values() for c in group if not c["ok"]]
    console.print(f"{len(files)} files; checks: {'all passed' if not failed else f'{len(failed)} FAILED'}")


@design_app.command("diff")
def design_diff(a: str, b: str, json_out: bool = JSON) -> None:
    """The parameters that differ between two designs."""
    from chelonia.designs import load_design

    with ledger() as led:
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


@design_app.command("params")
def design_params(markdown: bool = typer.Option(False, "--markdown", help="as a markdown table"),
                  json_out: bool = JSON) -> None:
    """Every design parameter with its unit, default, range and help."""
    from chelonia.docs import parameter_rows, parameters_markdown

    if json_out:
        print_json(parameter_rows())
    elif markdown:
        sys.stdout.write(parameters_markdown())
    else:
        t = Table("parameter", "unit", "default", "range", "help")
        for r in parameter_rows():
            t.add_row(r["parameter"], r["unit"], str(r["default"]), r["range"], r["help"])
        console.print(t)


# fins -----------------------------------------------------------------------------------------------
@fin_app.command("list")
def fin_list(width: float = typer.Option(130.0, "--body-width", help="body width the fins scale with (mm)"),
             json_out: bool = JSON) -> None:
    """The fin library with area, span, chord and aspect ratio."""
    from chelonia.design import CrawlerDesign
    from fins.library import LETTERS, LIBRARY, describe

    rows = []
    for name in LIBRARY:
        d = CrawlerDesign().with_updates({"body.width_mm": str(width), "fin.shape": name})
        rows.append({"fin": name, "letter": LETTERS[name], "description": describe(name),
                     **d.fin_outline().summary()})
    if json_out:
        print_json(rows)
        return
    t = Table("", "fin", "area cm²", "span mm", "chord mm", "aspect", "outline", title=f"body width {width:g} mm")
    for r in rows:
        t.add_row(r["letter"], r["fin"], f"{r['area_mm2'] / 100:.1f}", f"{r['span_mm']:.1f}", f"{r['chord_mm']:.1f}",
                  f"{r['aspect_ratio']:.2f}", r["description"][3:])
    console.print(t)


def main() -> None:
    try:
        app()
    except UserError as e:
        err_console.print(f"error: {e}", highlight=False, soft_wrap=True)
        sys.exit(2)
    except KeyboardInterrupt:
        err_console.print("interrupted")
        sys.exit(130)


if __name__ == "__main__":
    main()
