"""A co-design study's pictures: the score of each candidate over the search with its standard error, the
fin outlines of the best candidates in order (small multiples), and the Pareto front of the score and
the secondary objectives."""

from __future__ import annotations

import math
from typing import Any

import matplotlib.pyplot as plt
from matplotlib.ticker import MaxNLocator

from chelonia.present.plots import png_bytes
from chelonia.jobs.secondaries import SECONDARIES
from chelonia.store.studies import Candidate
from fins.outline import FinOutline

BEST_SHOWN = 6


def plot_scores(
    cands: list[Candidate], baseline: list[dict[str, Any]] | None = None, fresh: dict[str, Any] | None = None
) -> bytes:
    """The score of each candidate over the search (its standard error where there is one), the best so
    far, and as reference lines the hand-made fins A-D and the winner learned again on fresh seeds; the
    legend below the panel."""
    fig, ax = plt.subplots(figsize=(8.0, 4.4), layout="constrained")
    scored = [c for c in cands if c.feasible]
    ax.errorbar(
        [c.n for c in scored],
        [c.score for c in scored],
        yerr=[math.nan if c.stderr is None else c.stderr for c in scored],
        fmt="o",
        ms=4,
        capsize=2,
        color="C0",
        label="candidate (mean over sessions, ± s.e. from 3 sessions)",
    )
    running, best = [], -math.inf
    for c in scored:
        best = max(best, c.score)
        running.append(best)
    ax.step([c.n for c in scored], running, where="post", lw=1, color="C0", alpha=0.6, label="best so far")
    infeasible = [c.n for c in cands if not c.feasible]
    if infeasible:
        low = min([c.score for c in scored], default=0.0)
        ax.plot(infeasible, [low] * len(infeasible), "x", color="grey", label="infeasible (drawn at the lowest score)")
    for k, b in enumerate(baseline or []):
        if b["score"] is not None:
            ax.axhline(b["score"], color=f"C{k + 2}", ls=":", lw=1.2, label=f"fin {b['fin']}: {b['score']:.2f} cm")
    if fresh is not None and fresh.get("fresh") is not None:
        ax.axhline(
            fresh["fresh"], color="black", lw=1.6, label=f"winner #{fresh['n']} on fresh seeds: {fresh['fresh']:.2f} cm"
        )
        if fresh.get("fresh_stderr") is not None:
            ax.axhspan(
                fresh["fresh"] - fresh["fresh_stderr"], fresh["fresh"] + fresh["fresh_stderr"], color="0.5", alpha=0.15
            )
    ax.set_xlabel("candidate")
    ax.set_ylabel("final mean-policy reward (cm)")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(alpha=0.3)
    ax.set_title("the search's score history, the hand-made fins and the winner on fresh seeds", fontsize=9)
    fig.legend(loc="outside lower center", ncol=2, fontsize=7, frameon=False)
    return png_bytes(fig)


def plot_best_fins(cands: list[Candidate], outlines: dict[str, FinOutline]) -> bytes:
    """The outlines of the best candidates, best first, each as its design cuts it (claws and scallops
    included), all at one scale (mm, shared axes); `outlines` holds each scored candidate's fin by tag."""
    top = sorted((c for c in cands if c.feasible), key=lambda c: (-c.score, c.n))[:BEST_SHOWN]
    n = max(1, len(top))
    fig, axes = plt.subplots(
        1, n, figsize=(2.2 * n, 2.6), squeeze=False, sharex=True, sharey=True, layout="constrained"
    )
    for ax, c in zip(axes[0], top):
        x, y = outlines[c.tag].polygon.exterior.xy
        ax.fill(x, y, alpha=0.4)
        ax.plot(x, y, lw=0.8)
        ax.set_aspect("equal", adjustable="box")
        ax.set_title(f"#{c.n} {c.score:.1f} cm\n{c.tag}", fontsize=7)
        ax.tick_params(labelsize=6)
        ax.grid(alpha=0.25)
        ax.set_xlabel("mm", fontsize=6)
    for ax in axes[0][len(top) :]:
        ax.axis("off")
    return png_bytes(fig)


def plot_pareto(cands: list[Candidate], front: list[Candidate], names: list[str]) -> bytes:
    """The score against each secondary objective, one panel each: every scored candidate, the front's
    members marked and numbered."""
    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 3.0), squeeze=False, sharey=True)
    on_front = {c.n for c in front}
    for ax, name in zip(axes[0], names):
        known = [c for c in cands if c.feasible and c.secondary.get(name) is not None]
        rest = [c for c in known if c.n not in on_front]
        ax.plot([c.secondary[name] for c in rest], [c.score for c in rest], "o", ms=4, color="0.6", label="candidate")
        ax.plot(
            [c.secondary[name] for c in front], [c.score for c in front], "o", ms=6, color="C3", label="Pareto front"
        )
        for c in front:
            ax.annotate(f"#{c.n}", (c.secondary[name], c.score), fontsize=6, xytext=(3, 3), textcoords="offset points")
        sec = SECONDARIES[name]
        ax.set_xlabel(f"{sec.name} ({sec.unit}): {sec.help}", fontsize=7, wrap=True)
    axes[0][0].set_ylabel("score: final mean-policy reward (cm)", fontsize=8)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(
        "score higher is better, the others lower; the front: no candidate beats one in all at once", fontsize=8
    )
    fig.tight_layout()
    return png_bytes(fig)
