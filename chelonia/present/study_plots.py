"""A co-design study's pictures: the score of each candidate over the search with its standard error, the
fin outlines of the best candidates in order (small multiples), and the Pareto front of the score and
the secondary objectives."""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
from matplotlib.ticker import MaxNLocator

from chelonia.present.plots import png_bytes
from chelonia.jobs.secondaries import SECONDARIES
from chelonia.store.studies import Candidate
from fins.outline import FinOutline

BEST_SHOWN = 6


def plot_scores(cands: list[Candidate]) -> bytes:
    fig, ax = plt.subplots(figsize=(6.4, 3.2))
    scored = [c for c in cands if c.feasible]
    ax.errorbar(
        [c.n for c in scored],
        [c.score for c in scored],
        yerr=[c.stderr for c in scored],
        fmt="o",
        ms=4,
        capsize=2,
        label="candidate (mean ± s.e. over sessions)",
    )
    running, best = [], -math.inf
    for c in scored:
        best = max(best, c.score)
        running.append(best)
    ax.step([c.n for c in scored], running, where="post", lw=1, label="best so far")
    infeasible = [c.n for c in cands if not c.feasible]
    if infeasible:
        low = min([c.score for c in scored], default=0.0)
        ax.plot(infeasible, [low] * len(infeasible), "x", color="grey", label="infeasible")
    ax.set_xlabel("candidate")
    ax.set_ylabel("final mean-policy reward (cm)")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return png_bytes(fig)


def plot_best_fins(cands: list[Candidate], outlines: dict[str, FinOutline]) -> bytes:
    """The outlines of the best candidates, best first, each as its design cuts it (claws and scallops
    included); `outlines` holds each scored candidate's fin by tag."""
    top = sorted((c for c in cands if c.feasible), key=lambda c: (-c.score, c.n))[:BEST_SHOWN]
    fig, axes = plt.subplots(1, max(1, len(top)), figsize=(1.8 * max(1, len(top)), 2.4), squeeze=False)
    for ax, c in zip(axes[0], top):
        x, y = outlines[c.tag].polygon.exterior.xy
        ax.fill(x, y, alpha=0.4)
        ax.plot(x, y, lw=0.8)
        ax.set_aspect("equal")
        ax.set_title(f"#{c.n} {c.score:.1f} cm\n{c.tag}", fontsize=7)
        ax.axis("off")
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
