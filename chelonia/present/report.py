"""The comparison report: one self-contained HTML page (inline images, no script, no network), the PNG
plots beside it, and a markdown summary for the terminal."""

from __future__ import annotations

import base64
import hashlib
import html
import json
import os
import platform
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.colors import to_hex

from chelonia.version import __version__
from chelonia.present import outcomes
from chelonia.present.comparison import Comparison, name_of
from chelonia.jobs.loop import model_version
from chelonia.present.crawl import crawl_svg, simulate_crawl
from chelonia.markdown_text import escape as md_escape
from chelonia.model.morphology import mass_kg
from chelonia.present.plots import (
    best_run,
    colours,
    mean_ci,
    plot_curves,
    plot_exploration,
    plot_fins,
    plot_gait,
    plot_last,
    plot_transfer,
    policy_of,
    text_as_written,
)
from chelonia.present.synergies import plot_synergies
from chelonia.model.morphology import morphology_of

PACKAGES = (
    "numpy",
    "scipy",
    "numba",
    "shapely",
    "ezdxf",
    "manifold3d",
    "trimesh",
    "cma",
    "matplotlib",
    "rich",
    "typer",
)
MIME = {".png": "image/png", ".svg": "image/svg+xml"}


def design_rows(c: Comparison) -> list[dict[str, Any]]:
    rows = []
    for tag, d in c.designs.items():
        fin = d.fin_outline()
        rows.append(
            {
                "tag": tag,
                "name": name_of(d),
                "parent": d.parent or "",
                "fin": d.fin.shape,
                "area_cm2": round(fin.area_mm2 / 100, 2),
                "span_mm": round(fin.span_mm, 1),
                "chord_mm": round(fin.chord_mm, 1),
                "aspect_ratio": round(fin.aspect_ratio, 3),
                "mass_g": round(mass_kg(d) * 1000, 1),
            }
        )
    return rows


def _rounded(v: float) -> float | None:
    return round(float(v), 3) if np.isfinite(v) else None


def group_rows(c: Comparison) -> list[dict[str, Any]]:
    rows = []
    for g in c.groups:
        mean, half, n = mean_ci(g.last()[:, None]) if len(g.last()) else (np.array([np.nan]),) * 2 + (np.array([0]),)
        m = g.matrix()
        row = {
            "design": g.tag,
            "name": name_of(c.designs[g.tag]),
            "env": g.env,
            "algo": g.algo,
            "config": g.config,
            "iterations": g.iterations,
            "rollouts": g.rollouts,
            "sim_version": g.sim_version,
            "sessions": len(g.runs),
            "runs": [r.id for r in g.runs],
            "repeats_left_out": g.repeats,
            "last_mean": _rounded(mean[0]),
            "last_ci95": _rounded(half[0]),
            "last_std": _rounded(g.last().std()) if len(g.last()) else None,
            "best": _rounded(np.nanmax(m)) if np.isfinite(m).any() else None,
        }
        for env in g.transfer_envs():
            t = g.transfer_matrix(env)[:, -1]
            t = t[np.isfinite(t)]
            row[f"transfer_{env}"] = _rounded(t.mean()) if len(t) else None
            row[f"transfer_{env}_n"] = int(len(t))
        rows.append(row)
    return rows


def summary_rows(c: Comparison) -> list[dict[str, Any]]:
    """The groups as a person reads them: the settings that tell them apart instead of whole configs."""
    rows = []
    for g, r in zip(c.groups, group_rows(c)):
        rows.append(
            {
                "design": f"{r['name']} {g.tag}",
                "env": g.env,
                "algo": g.algo,
                "configuration": c.distinguishing(g, skip=("env", "algo", "budget")) or "-",
                "budget": f"{g.iterations}x{g.per_iteration}",
                "sessions": len(g.runs),
                **{k: v for k, v in r.items() if k.startswith(("last_", "best", "transfer_"))},
            }
        )
    return rows


def markdown(c: Comparison) -> str:
    lines = [
        "| design | env | algo | configuration | budget | sessions | last mean ± 95% CI (cm) | best (cm) | transfer |",
        "|---|---|---|---|---|---:|---:|---:|---|",
    ]
    for g, r in zip(c.groups, group_rows(c)):
        transfer = ", ".join(
            f"{k[9:]}: {'-' if v is None else v} (n={r[k + '_n']})"
            for k, v in r.items()
            if k.startswith("transfer_") and not k.endswith("_n")
        )
        last = (
            "-"
            if r["last_mean"] is None
            else f"{r['last_mean']}" + (f" ± {r['last_ci95']}" if r["last_ci95"] is not None else "")
        )
        config = c.distinguishing(g, skip=("env", "algo", "budget")) or "-"
        lines.append(
            f"| {md_escape(r['name'])} `{r['design']}` | {r['env']} | {r['algo']} | {md_escape(config)} | "
            f"{g.iterations}x{g.per_iteration} | {r['sessions']} | {last} | {r['best']} | {transfer} |"
        )
    tables = outcomes.markdown(c)
    return (
        "\n".join(lines)
        + "\n"
        + "".join(f"note: {md_escape(n)}\n" for n in c.notes)
        + (f"\n{tables}" if tables else "")
    )


def run_rows(c: Comparison) -> list[dict[str, Any]]:
    return [
        {
            "run": r.id,
            "design": g.tag,
            "env": g.env,
            "algo": g.algo,
            "seed": r.row["seed"],
            "status": r.row["status"],
            "iterations": f"{len(r.curve)}/{g.iterations}",
            "rollouts": g.rollouts,
            "config": json.dumps(g.config, sort_keys=True),
            "evaluated in": ", ".join(sorted(r.transfer)) or "-",
        }
        for g in c.groups
        for r in g.runs
    ]


def software_rows(c: Comparison) -> list[dict[str, Any]]:
    rows = [
        {"software": "chelonia", "version": __version__},
        {"software": "python", "version": platform.python_version()},
    ]
    for name in PACKAGES:
        try:
            rows.append({"software": name, "version": metadata.version(name)})
        except metadata.PackageNotFoundError:
            rows.append({"software": name, "version": "not installed"})
    for v in sorted({g.sim_version for g in c.groups if g.sim_version}):
        rows.append({"software": "simulator model", "version": v})
    return rows


def _table(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return "<p>none</p>"
    keys = list(dict.fromkeys(k for r in rows for k in r))
    head = "".join(f"<th>{html.escape(k)}</th>" for k in keys)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(_cell(r.get(k, '')))}</td>" for k in keys) + "</tr>" for r in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _cell(v: Any) -> str:
    if isinstance(v, (dict, list)):
        return json.dumps(v, sort_keys=True)
    return "" if v is None else str(v)


def _img(name: str, data: bytes, mime: str, alt: str, css: str = "") -> str:
    return (
        f'<img alt="{html.escape(alt)}" title="{html.escape(name)}" class="{css}" '
        f'src="data:{mime};base64,{base64.b64encode(data).decode()}"/>'
    )


def design_pictures(c: Comparison) -> str:
    """Each design's sheets (the body once per distinct body) and any render PNG in its folder."""
    out, bodies = [], set()
    col = colours(c)
    for tag, d in c.designs.items():
        folder = Path(c.folders.get(tag, ""))
        pics = []
        if d.body_tag not in bodies and (folder / "body" / "preview.svg").exists():
            bodies.add(d.body_tag)
            pics.append(
                _img(
                    "body/preview.svg",
                    (folder / "body" / "preview.svg").read_bytes(),
                    MIME[".svg"],
                    f"body sheet {d.body_tag}",
                    "body",
                )
            )
        if (folder / "fins" / "preview.svg").exists():
            pics.append(
                _img(
                    "fins/preview.svg",
                    (folder / "fins" / "preview.svg").read_bytes(),
                    MIME[".svg"],
                    f"fin sheet of {tag}",
                    "sheet",
                )
            )
        for png in sorted(folder.glob("**/*.png")) if folder.is_dir() else []:
            pics.append(
                _img(str(png.relative_to(folder)), png.read_bytes(), MIME[".png"], f"{png.stem} of {tag}", "render")
            )
        out.append(
            f'<div class="design"><h3 style="color:{to_hex(col[tag])}">{html.escape(name_of(d))} '
            f"<code>{tag}</code></h3>{''.join(pics) or '<p>no files in the design folder</p>'}</div>"
        )
    return "".join(out)


def crawl_note(recorded: str | None, env: str) -> str:
    """Which model drew a crawl: the simulator re-runs the final mean policy, so the page says whether that is
    the model the run was recorded with, or another one (then the crawl is not one of the run's trials)."""
    now = model_version(env)
    if recorded in (None, now):
        return f"re-simulated with simulator model {now}, the model the run was recorded with"
    return (
        f"re-simulated with today's simulator model {now}; the run was recorded with model {recorded}, "
        f"so this is not one of its recorded trials"
    )


def crawl_animations(c: Comparison) -> str:
    """One animation per design: its first simulator group's best session, final mean policy, re-simulated (the
    caption names the model that re-ran it, crawl_note)."""
    col, shown, out = colours(c), set(), []
    for g in c.groups:
        if g.tag in shown or not g.env.startswith("sim:"):
            continue
        shown.add(g.tag)
        d, run = c.designs[g.tag], best_run(g)
        crawl = simulate_crawl(
            morphology_of(d), g.env, policy_of(d, g.config), np.asarray(run.mean_thetas[-1]), f"crawl|{run.id}|{g.env}"
        )
        title = f"{name_of(d)} in {g.env}, run {run.id}, iteration {len(run.curve) - 1}"
        svg = crawl_svg(morphology_of(d), crawl, title, to_hex(col[g.tag]))
        out.append(
            f"<figure>{_img(f'crawl-{g.tag}.svg', svg.encode(), MIME['.svg'], title, 'crawl')}"
            f"<figcaption>{html.escape(title)}: {html.escape(crawl_note(g.sim_version, g.env))}"
            f"</figcaption></figure>"
        )
    return "".join(out)


def _write(path: Path, data: bytes) -> None:
    """Write a file atomically (a temporary file beside it, renamed into place)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def render_plots(c: Comparison) -> dict[str, bytes]:
    """Every plot of the report; labels are drawn as written (a label with `$...$` is not TeX)."""
    with text_as_written():
        made = {"fins.png": plot_fins(c)}
        if c.groups:
            made.update({"learning_curves.png": plot_curves(c), "last_iteration.png": plot_last(c)})
        for name, fn in (
            ("transfer.png", plot_transfer),
            ("gait.png", plot_gait),
            ("exploration.png", plot_exploration),
            ("synergies.png", plot_synergies),
        ):
            data = fn(c)
            if data is not None:
                made[name] = data
    return made


STYLE = """body{font-family:sans-serif;max-width:1250px;margin:2em auto;color:#222;padding:0 1em}
table{border-collapse:collapse;margin:0.5em 0 1.5em}td,th{border:1px solid #ccc;padding:3px 8px;font-size:0.85em}
th{background:#f2f2f2}img{max-width:100%}code{background:#f4f4f4}.note{background:#fff4d6;padding:0.5em}
.design{display:inline-block;vertical-align:top;margin:0 1em 1em 0}img.sheet{max-height:360px;
border:1px solid #ddd}img.body{width:1150px;border:1px solid #ddd}img.render{max-height:360px}
figure{display:inline-block;margin:0 1em 1em 0}"""


NO_TRANSFER = "<p>No complete evaluation in another environment (see <code>chelonia eval</code>).</p>"


def page(c: Comparison, images: dict[str, bytes], title: str) -> str:
    def img(name: str, missing: str = "") -> str:
        return _img(name, images[name], MIME[".png"], name) if name in images else missing

    def changed(v: Any) -> Any:
        return f"[{len(v)} values]" if isinstance(v, list) and len(v) > 6 else v

    diffs = "".join(
        f"<h3>{html.escape(name_of(c.designs[t]))} <code>{t}</code> vs <code>{a}</code></h3>"
        + _table([{"parameter": k, a: changed(va), t: changed(vb)} for k, va, vb in ch])
        for t, a, ch in c.diffs
    )
    notes = "".join(f'<p class="note">{html.escape(n)}</p>' for n in c.notes)
    synergies = img(
        "synergies.png",
        "<p>No GrouPS run here stores its synergy weights (W, τ, α) in the per-iteration learner state.</p>",
    )
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title><style>{STYLE}</style></head><body>
<h1>{html.escape(title)}</h1>{notes}
<h2>Learning</h2>{img("learning_curves.png", "<p>No run has finished an iteration.</p>")}
{_table(summary_rows(c))}
<h2>Last iteration</h2>{img("last_iteration.png")}
<h2>Outcomes</h2>{outcomes.html_tables(c) or "<p>No run has finished an iteration.</p>"}
<h2>Transfer</h2>{img("transfer.png", NO_TRANSFER)}
<h2>Designs</h2>{design_pictures(c)}{img("fins.png")}
{_table(design_rows(c))}
<h2>The learned gait</h2>{img("gait.png")}
<h2>Exploration</h2>{img("exploration.png")}
<h2>GrouPS synergies</h2>{synergies}
<h2>The simulated crawl</h2>{crawl_animations(c) or "<p>No simulator run to animate.</p>"}
<h2>Parameter changes along the lineage</h2>{diffs or "<p>One design only.</p>"}
<h2>Runs</h2>{_table(run_rows(c))}
<h2>Software</h2>{_table(software_rows(c))}
</body></html>
"""


def write_report(c: Comparison, out: Path, title: str = "chelonia — designs compared") -> dict[str, Path]:
    """index.html (self-contained) and the PNGs beside it, each written atomically; returns the paths."""
    out.parent.mkdir(parents=True, exist_ok=True)
    images = render_plots(c)
    text = page(c, images, title)
    paths = {}
    for name, data in images.items():
        paths[name] = out.parent / name
        _write(paths[name], data)
    _write(out, text.encode("utf-8"))
    paths["index.html"] = out
    return paths


def default_out(home: Path, targets: list[str]) -> Path:
    key = hashlib.sha256("|".join(targets).encode()).hexdigest()[:8]
    return home / "reports" / f"compare-{key}" / "index.html"
