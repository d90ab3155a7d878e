"""The comparison report: an HTML page (templates/report.html; no script, no network) with its images as
files beside it (the plots as palette PNGs, the design sheets and crawl animations as SVGs), and a
markdown summary for the terminal. The folder is the report: it opens from a disk or a web server."""

from __future__ import annotations

import hashlib
import json
import platform
import re
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.colors import to_hex

from chelonia.version import __version__
from chelonia.present import outcomes
from chelonia.present.comparison import Comparison, Group, budget_text, name_of
from chelonia.present.page import Image, Table, compact_png, compact_svg, render, svg_size, table, write_atomic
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
from laminate.svg import LEGEND_SIZE
from learning.algos import changed_options, full_config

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
    "jinja2",
    "pillow",
)
RENDER_WIDTH = 640  # px: a design folder's render PNG as the page shows it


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


def _num(v: float | None, digits: int = 2) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def group_table(c: Comparison) -> Table:
    """The groups as a person reads them: the settings that tell them apart instead of whole configs, the
    last iteration as mean ± 95 % CI (n), and the mean of each medium the sessions were executed in."""
    envs = sorted({e for g in c.groups for e in g.transfer_envs()})
    t = table(
        "design",
        "medium",
        "algorithm",
        ("configuration", "wrap"),
        "budget",
        ("sessions", "num"),
        ("last iteration (cm), mean ± 95% CI", "num"),
        ("best (cm)", "num"),
        *((f"executed on {e} (cm), mean (n)", "num") for e in envs),
    )
    for g, r in zip(c.groups, group_rows(c)):
        last = outcomes.Cell.of(g.last())
        transfer = [
            f"{_num(r[f'transfer_{e}'])} (n={r[f'transfer_{e}_n']})" if f"transfer_{e}" in r else "" for e in envs
        ]
        t.add(
            f"{r['name']} {g.tag}",
            g.env,
            g.algo,
            c.distinguishing(g, skip=("env", "algo", "budget")) or "-",
            budget_text(g.iterations, g.per_iteration),
            len(g.runs),
            last.text(),
            _num(r["best"]),
            *transfer,
        )
    return t


def design_table(c: Comparison) -> Table:
    t = table(
        "design",
        "parent",
        "fin",
        ("area (cm²)", "num"),
        ("span (mm)", "num"),
        ("chord (mm)", "num"),
        ("aspect ratio", "num"),
        ("mass (g)", "num"),
    )
    for r in design_rows(c):
        t.add(
            f"{r['name']} {r['tag']}",
            r["parent"] or "-",
            r["fin"],
            r["area_cm2"],
            r["span_mm"],
            r["chord_mm"],
            r["aspect_ratio"],
            r["mass_g"],
        )
    return t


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
            f"{budget_text(g.iterations, g.per_iteration)} | {r['sessions']} | {last} | {r['best']} | {transfer} |"
        )
    tables = outcomes.markdown(c)
    return (
        "\n".join(lines)
        + "\n"
        + "".join(f"note: {md_escape(n)}\n" for n in c.notes)
        + (f"\n{tables}" if tables else "")
    )


def config_text(g: Group) -> str:
    """What a group's learner config changes from its algorithm's defaults, "defaults" for nothing."""
    changed = changed_options(g.algo, g.config)
    return " ".join(f"{k}={json.dumps(v) if isinstance(v, (list, dict)) else v}" for k, v in changed.items()) or (
        "defaults"
    )


def run_table(c: Comparison) -> Table:
    t = table(
        "run",
        "design",
        "medium",
        "algorithm",
        ("seed", "num"),
        "status",
        ("iterations done", "num"),
        "budget",
        ("configuration vs the defaults", "wrap"),
        "evaluated in",
    )
    for g in c.groups:
        for r in g.runs:
            t.add(
                r.id,
                g.tag,
                g.env,
                g.algo,
                r.row["seed"],
                r.row["status"],
                f"{len(r.curve)}/{g.iterations}",
                budget_text(g.iterations, g.per_iteration),
                config_text(g),
                ", ".join(sorted(r.transfer)) or "-",
            )
    return t


def defaults_of(c: Comparison) -> list[tuple[str, str]]:
    """(algorithm with its population, its default config as JSON) for each one the runs use."""
    out = {}
    for g in c.groups:
        key = f"{g.algo} ({g.rollouts} rollouts)"
        if key not in out:
            try:
                out[key] = json.dumps(full_config(g.algo, {"rollouts": g.rollouts}), sort_keys=True)
            except ValueError:
                continue
    return list(out.items())


def software_table(c: Comparison) -> Table:
    t = table("software", "version")
    for r in software_rows(c):
        t.add(r["software"], r["version"])
    return t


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


class Files:
    """The images of one page: each written beside it (atomically) as it is added; `images` by name."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.images: dict[str, Image] = {}
        self.paths: dict[str, Path] = {}

    def png(self, name: str, data: bytes, alt: str, css: str = "plot", max_width: int | None = None) -> Image:
        small, w, h = compact_png(data, max_width)
        return self._add(name, small, Image(name, alt, w, h, css))

    def svg(self, name: str, text: str, alt: str, css: str, swatches: tuple = ()) -> Image:
        small = compact_svg(text)
        w, h = svg_size(small)
        return self._add(name, small.encode("utf-8"), Image(name, alt, w, h, css, swatches))

    def _add(self, name: str, data: bytes, image: Image) -> Image:
        path = self.folder / name
        write_atomic(path, data)
        self.paths[name] = path
        self.images[name] = image
        return image


LEGEND_TEXT = re.compile(rf'<text [^>]*font-size="{LEGEND_SIZE:g}" fill="(#[0-9a-fA-F]{{3,8}})"[^>]*>([^<]+)</text>')


def sheet_legend(svg: str) -> tuple[tuple[str, str], ...]:
    """The layer legend drawn in a sheet's SVG header, (name, colour) each, to show at a readable size."""
    return tuple((name, colour) for colour, name in LEGEND_TEXT.findall(svg))


def design_pictures(c: Comparison, files: Files) -> list[dict[str, Any]]:
    """Each design's sheets (the body once per distinct body, its layer legend beside it) and any render
    PNG in its folder, written into designs/ beside the page."""
    out, bodies = [], set()
    col = colours(c)
    for tag, d in c.designs.items():
        folder = Path(c.folders.get(tag, ""))
        pics = []
        body = folder / "body" / "preview.svg"
        if d.body_tag not in bodies and body.exists():
            bodies.add(d.body_tag)
            text = body.read_text()
            pics.append(
                files.svg(
                    f"designs/body-{d.body_tag}.svg", text, f"body sheet {d.body_tag}", "body", sheet_legend(text)
                )
            )
        if (folder / "fins" / "preview.svg").exists():
            pics.append(
                files.svg(
                    f"designs/{tag}-fins.svg",
                    (folder / "fins" / "preview.svg").read_text(),
                    f"fin sheet of {tag}",
                    "sheet",
                )
            )
        for png in sorted(folder.glob("**/*.png")) if folder.is_dir() else []:
            rel = png.relative_to(folder)
            pics.append(
                files.png(
                    f"designs/{tag}-{'-'.join(rel.with_suffix('').parts)}.png",
                    png.read_bytes(),
                    f"{png.stem} of {tag}",
                    "render",
                    max_width=RENDER_WIDTH,
                )
            )
        out.append({"tag": tag, "name": name_of(d), "colour": to_hex(col[tag]), "pictures": pics})
    return out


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


def crawl_animations(c: Comparison, files: Files) -> list[dict[str, Any]]:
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
        image = files.svg(f"crawl-{g.tag}.svg", svg, title, "crawl")
        out.append({"image": image, "caption": f"{title}: {crawl_note(g.sim_version, g.env)}"})
    return out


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


NO_TRANSFER = "<p>No complete evaluation in another environment (see <code>chelonia eval</code>).</p>"


def diff_tables(c: Comparison) -> list[dict[str, Any]]:
    def changed(v: Any) -> Any:
        if isinstance(v, list) and len(v) > 6:
            return f"[{len(v)} values]"
        return json.dumps(v, sort_keys=True) if isinstance(v, (dict, list)) else v

    out = []
    for t, a, ch in c.diffs:
        rows = table("parameter", (a, "wrap"), (t, "wrap"))
        for k, va, vb in ch:
            rows.add(k, changed(va), changed(vb))
        out.append({"name": name_of(c.designs[t]), "tag": t, "against": a, "table": rows})
    return out


def outcome_tables(c: Comparison) -> list[dict[str, Any]]:
    return [{"title": title, "caption": caption, "table": t} for title, caption, t in outcomes.tables(c)]


def write_report(c: Comparison, out: Path, title: str = "chelonia — designs compared") -> dict[str, Path]:
    """index.html and its images beside it, each written atomically; returns the paths by name."""
    out.parent.mkdir(parents=True, exist_ok=True)
    files = Files(out.parent)
    for name, data in render_plots(c).items():
        files.png(name, data, name)
    plots = dict(files.images)
    text = render(
        "report.html",
        title=title,
        notes=c.notes,
        images=plots,
        groups=group_table(c),
        outcomes=outcome_tables(c),
        no_transfer=NO_TRANSFER,
        designs=design_pictures(c, files),
        design_table=design_table(c),
        crawls=crawl_animations(c, files),
        diffs=diff_tables(c),
        runs=run_table(c),
        defaults=defaults_of(c),
        software=software_table(c),
    )
    write_atomic(out, text.encode("utf-8"))
    return {**files.paths, "index.html": out}


def default_out(home: Path, targets: list[str]) -> Path:
    key = hashlib.sha256("|".join(targets).encode()).hexdigest()[:8]
    return home / "reports" / f"compare-{key}" / "index.html"
