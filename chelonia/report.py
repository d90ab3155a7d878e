"""Compare designs and their learning: a self-contained HTML page (inline PNGs, no network), the
PNG plots beside it, and a markdown summary for the terminal."""
from __future__ import annotations

import base64
import hashlib
import html
import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from chelonia.design import CrawlerDesign
from chelonia.designs import load_design
from chelonia.errors import UserError
from chelonia.ledger import Ledger
from fins.library import LETTERS


@dataclass
class Group:
    """Runs of one design in one environment with one algorithm: the sessions of a study cell."""

    tag: str
    env: str
    algo: str
    curves: list[list[float | None]] = field(default_factory=list)  # mean-policy reward per iteration
    runs: list[str] = field(default_factory=list)
    per_iteration: int = 21  # rollouts per iteration, the mean execution included
    transfer: dict[str, list[list[float | None]]] = field(default_factory=dict)  # env -> per run, per k

    def matrix(self, curves: list[list[float | None]] | None = None) -> np.ndarray:
        curves = self.curves if curves is None else curves
        n = max(len(c) for c in curves)
        return np.array([[np.nan if v is None else v for v in c] + [np.nan] * (n - len(c)) for c in curves])

    def last(self) -> np.ndarray:
        m = self.matrix()
        return m[:, -1][np.isfinite(m[:, -1])]


@dataclass
class Comparison:
    designs: dict[str, CrawlerDesign]
    groups: list[Group]
    diffs: list[tuple[str, str, list[tuple[str, Any, Any]]]]  # (tag, against, changes)


def resolve(ledger: Ledger, targets: list[str]) -> Comparison:
    """Designs and their runs from tags or run ids."""
    if not targets:
        raise UserError("compare: name at least one design tag or run id")
    run_rows: list[dict] = []
    tags: list[str] = []
    for t in targets:
        try:
            row = ledger.design(t)
            tags.append(row.tag)
            run_rows += ledger.runs(row.tag)
        except UserError:
            try:
                run = ledger.run(t)
            except UserError:
                raise UserError(f"compare: {t!r} is neither a design tag nor a run id in {ledger.path}") from None
            run_rows.append(run)
            tags.append(run["tag"])
    tags = list(dict.fromkeys(tags))
    designs = {t: load_design(ledger, t) for t in tags}
    groups: dict[tuple[str, str, str], Group] = {}
    seen = set()
    for run in run_rows:
        if run["id"] in seen:
            continue
        seen.add(run["id"])
        its = ledger.iterations(run["id"])
        if not its:
            continue
        g = groups.setdefault((run["tag"], run["env"], run["algo"]),
                              Group(run["tag"], run["env"], run["algo"], per_iteration=run["rollouts"] + 1))
        g.curves.append([i["mean_reward"] for i in its])
        g.runs.append(run["id"])
        for ev in ledger.evaluations(run["id"]):
            per_k: dict[int, list[float]] = {}
            for r in ev["results"]:
                if r["reward"] is not None:
                    per_k.setdefault(r["k"], []).append(r["reward"])
            g.transfer.setdefault(ev["env"], []).append(
                [float(np.mean(per_k[i["k"]])) if i["k"] in per_k else None for i in its])
    diffs = []
    first = tags[0]
    for t in tags[1:]:
        against = designs[t].parent if designs[t].parent in designs else first
        diffs.append((t, against, designs[against].diff(designs[t])))
    return Comparison(designs, sorted(groups.values(), key=lambda g: (g.env, tags.index(g.tag), g.algo)), diffs)


def name_of(d: CrawlerDesign) -> str:
    letter = LETTERS.get(d.fin.shape, "")
    return f"{d.label or d.fin.shape}" + (f" ({letter})" if letter and letter not in (d.label or "") else "")


# plots ------------------------------------------------------------------------------------------------
def _figure():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _png(fig) -> bytes:
    """The figure as PNG bytes; the figure is closed."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def _axes(ax, title: str, xlabel: str, ylabel: str = "mean-policy reward (cm)", legend: int | None = None) -> None:
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if legend:
        ax.legend(fontsize=legend)


def plot_curves(c: Comparison) -> bytes:
    plt = _figure()
    envs = sorted({g.env for g in c.groups})
    fig, axes = plt.subplots(1, max(len(envs), 1), figsize=(6.2 * max(len(envs), 1), 4.2), squeeze=False)
    for ax, env in zip(axes[0], envs):
        for g in (g for g in c.groups if g.env == env):
            m = g.matrix()
            x = (np.arange(m.shape[1]) + 1) * g.per_iteration
            mean, std = np.nanmean(m, axis=0), np.nanstd(m, axis=0)
            label = f"{name_of(c.designs[g.tag])} {g.algo} (n={len(g.curves)})"
            ax.plot(x, mean, marker="o", ms=3, label=label)
            ax.fill_between(x, mean - std, mean + std, alpha=0.18)
        _axes(ax, f"learning curves — {env}", "rollouts used", legend=8)
    return _png(fig)


def plot_last(c: Comparison) -> bytes:
    plt = _figure()
    fig, ax = plt.subplots(figsize=(max(5.0, 1.3 * len(c.groups) + 2), 4.0))
    labels, means, stds = [], [], []
    for i, g in enumerate(c.groups):
        last = g.last()
        labels.append(f"{name_of(c.designs[g.tag])}\n{g.env} {g.algo}")
        means.append(last.mean() if len(last) else np.nan)
        stds.append(last.std() if len(last) else 0.0)
        ax.scatter(np.full(len(last), i) + np.linspace(-0.15, 0.15, len(last)), last, s=10, color="k", zorder=3)
    ax.bar(range(len(labels)), means, yerr=stds, capsize=4, alpha=0.7)
    ax.set_xticks(range(len(labels)), labels, fontsize=8)
    ax.set_ylabel("last-iteration mean-policy reward (cm)")
    ax.set_title("last iteration: mean ± std over sessions")
    ax.grid(axis="y", alpha=0.3)
    return _png(fig)


def plot_transfer(c: Comparison) -> bytes | None:
    rows = [(g, env, curves) for g in c.groups for env, curves in g.transfer.items()]
    if not rows:
        return None
    plt = _figure()
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for i, (g, env, curves) in enumerate(rows):
        m = g.matrix(curves)
        x = (np.arange(m.shape[1]) + 1) * g.per_iteration
        colour = f"C{i % 10}"  # a design's learned and transferred curves share a colour
        ax.plot(x, np.nanmean(g.matrix(), axis=0), ls="--", alpha=0.6, color=colour,
                label=f"{name_of(c.designs[g.tag])} in {g.env} (learned)")
        ax.plot(x, np.nanmean(m, axis=0), marker="s", ms=3, color=colour,
                label=f"{name_of(c.designs[g.tag])} in {env} (transfer)")
    _axes(ax, "transfer: each iteration's mean policy executed elsewhere", "rollouts used in the lab", legend=7)
    return _png(fig)


def plot_fins(c: Comparison) -> bytes:
    plt = _figure()
    n = len(c.designs)
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 2.8), squeeze=False)
    for ax, (tag, d) in zip(axes[0], c.designs.items()):
        fin = d.fin_outline()
        p = np.vstack([fin.points, fin.points[:1]])
        ax.fill(p[:, 0], p[:, 1], alpha=0.35)
        ax.plot(p[:, 0], p[:, 1], lw=1)
        ax.set_aspect("equal")
        ax.set_title(f"{name_of(d)}\n{tag}", fontsize=8)
        ax.text(0.02, 0.02, f"area {fin.area_mm2 / 100:.1f} cm²\nspan {fin.span_mm:.0f} mm\nAR {fin.aspect_ratio:.2f}",
                transform=ax.transAxes, fontsize=7, va="bottom")
        ax.tick_params(labelsize=6)
    return _png(fig)


# the page -----------------------------------------------------------------------------------------
def design_rows(c: Comparison) -> list[dict[str, Any]]:
    from chelonia.morphology import mass_kg

    rows = []
    for tag, d in c.designs.items():
        fin = d.fin_outline()
        rows.append({"tag": tag, "name": name_of(d), "parent": d.parent or "", "fin": d.fin.shape,
                     "area_cm2": round(fin.area_mm2 / 100, 2), "span_mm": round(fin.span_mm, 1),
                     "chord_mm": round(fin.chord_mm, 1), "aspect_ratio": round(fin.aspect_ratio, 3),
                     "mass_g": round(mass_kg(d) * 1000, 1)})
    return rows


def group_rows(c: Comparison) -> list[dict[str, Any]]:
    rows = []
    for g in c.groups:
        last = g.last()
        m = g.matrix()
        row = {"design": g.tag, "name": name_of(c.designs[g.tag]), "env": g.env, "algo": g.algo,
               "sessions": len(g.curves), "iterations": int(m.shape[1]),
               "last_mean": round(float(last.mean()), 3) if len(last) else None,
               "last_std": round(float(last.std()), 3) if len(last) else None,
               "best": round(float(np.nanmax(m)), 3) if np.isfinite(m).any() else None}
        for env, curves in g.transfer.items():
            t = g.matrix(curves)[:, -1]
            t = t[np.isfinite(t)]
            row[f"transfer_{env}"] = round(float(t.mean()), 3) if len(t) else None
        rows.append(row)
    return rows


def markdown(c: Comparison) -> str:
    lines = ["| design | env | algo | sessions | last mean ± std (cm) | best (cm) | transfer |",
             "|---|---|---|---:|---:|---:|---|"]
    for r in group_rows(c):
        transfer = ", ".join(f"{k[9:]}: {v}" for k, v in r.items() if k.startswith("transfer_"))
        last = f"{r['last_mean']} ± {r['last_std']}" if r["last_mean"] is not None else "-"
        lines.append(f"| {r['name']} `{r['design']}` | {r['env']} | {r['algo']} | {r['sessions']} | {last} | "
                     f"{r['best']} | {transfer} |")
    return "\n".join(lines) + "\n"


def _table(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return "<p>none</p>"
    keys = list(dict.fromkeys(k for r in rows for k in r))
    head = "".join(f"<th>{html.escape(k)}</th>" for k in keys)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(r.get(k, '')))}</td>" for k in keys) + "</tr>"
                   for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def write_report(c: Comparison, out: Path, title: str = "chelonia — designs compared") -> dict[str, Path]:
    """index.html (self-contained) and the PNGs beside it; returns the paths written."""
    out.parent.mkdir(parents=True, exist_ok=True)
    images = {"learning_curves.png": plot_curves(c), "last_iteration.png": plot_last(c),
              "fins.png": plot_fins(c)}
    transfer = plot_transfer(c)
    if transfer is not None:
        images["transfer.png"] = transfer
    paths = {}
    for name, data in images.items():
        p = out.parent / name
        p.write_bytes(data)
        paths[name] = p

    def img(name: str) -> str:
        if name not in images:
            return ""
        return f'<img alt="{name}" src="data:image/png;base64,{base64.b64encode(images[name]).decode()}"/>'

    diffs = "".join(
        f"<h3>{html.escape(name_of(c.designs[t]))} <code>{t}</code> vs <code>{a}</code></h3>"
        + _table([{"parameter": k, a: va if not isinstance(va, list) or len(va) < 7 else f"[{len(va)} values]",
                   t: vb if not isinstance(vb, list) or len(vb) < 7 else f"[{len(vb)} values]"} for k, va, vb in ch])
        for t, a, ch in c.diffs)
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;max-width:1200px;margin:2em auto;color:#222}}
table{{border-collapse:collapse;margin:0.5em 0 1.5em}}td,th{{border:1px solid #ccc;padding:3px 8px;font-size:0.9em}}
th{{background:#f2f2f2}}img{{max-width:100%}}code{{background:#f4f4f4}}</style></head><body>
<h1>{html.escape(title)}</h1>
<h2>Learning</h2>{img("learning_curves.png")}
{_table(group_rows(c))}
<h2>Last iteration</h2>{img("last_iteration.png")}
<h2>Transfer</h2>{img("transfer.png") or "<p>No evaluations in other environments (see <code>chelonia eval</code>).</p>"}
<h2>Designs</h2>{img("fins.png")}
{_table(design_rows(c))}
<h2>Parameter changes along the lineage</h2>{diffs or "<p>One design only.</p>"}
</body></html>
"""
    out.write_text(page)
    paths["index.html"] = out
    return paths


def default_out(home: Path, targets: list[str]) -> Path:
    key = hashlib.sha256("|".join(targets).encode()).hexdigest()[:8]
    return home / "reports" / f"compare-{key}" / "index.html"
