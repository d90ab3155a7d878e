"""GrouPS's synergy weights W, noise precisions tau and relevances alpha, read from the learner state
stored with each iteration, and their plot. Reads a state with explicit W / tau / alpha entries, or
derives them from the posterior's parameters (E[W] = Omega, E[tau] = shape / rate, E[alpha] = shape /
rate); anything else yields None and the report says the state holds no synergies.

The plot shows the distribution the next rollouts were sampled with (the state's `summary`, from
`GroupsLearner.sampling`): in "release" mode that is the posterior's W times the anti-convergence
factor 1.5 and its tau divided by 1.5, and with an exploration floor tau is capped; the posterior is
drawn beside it, faint, where the two differ."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.lines import Line2D

from chelonia.present.comparison import Comparison, Group
from chelonia.present.plots import MARKERS, best_run, colours, log_scale, plt, png_bytes
from learning.protocol import JOINTS

STYLES_BY_GROUP = ("-", "--")  # action group 0 solid, group 1 dashed


@dataclass(frozen=True)
class Synergies:
    W: np.ndarray  # (joints, latent) factor loadings
    tau: np.ndarray  # (action groups,) noise precision
    alpha: np.ndarray  # (action groups, latent) relevance of each latent dimension


def _array(value: Any) -> np.ndarray | None:
    if isinstance(value, dict) and "data" in value:
        return np.asarray(value["data"], dtype=float).reshape(value.get("shape", [-1]))
    if isinstance(value, (list, tuple, int, float)):
        return np.asarray(value, dtype=float)
    return None


def _expectation(state: dict[str, Any], name: str) -> np.ndarray | None:
    direct = _array(state.get(name))
    if direct is not None:
        return direct
    shape, rate = _array(state.get(f"{name}_shape")), _array(state.get(f"{name}_rate"))
    return shape / rate if shape is not None and rate is not None and shape.shape == rate.shape else None


def synergies_of(state: dict[str, Any] | None) -> Synergies | None:
    if not isinstance(state, dict):
        return None
    for nested in ("synergies", "posterior"):
        if isinstance(state.get(nested), dict):
            found = synergies_of(state[nested])
            if found is not None:
                return found
    W = _array(state.get("W")) if "W" in state else _array(state.get("Omega"))
    tau, alpha = _expectation(state, "tau"), _expectation(state, "alpha")
    if W is None or W.ndim != 2 or tau is None or alpha is None:
        return None
    return Synergies(W, np.atleast_1d(tau), np.atleast_2d(alpha))


def sampling_of(state: dict[str, Any] | None) -> Synergies | None:
    """The synergies the rollouts after this state were drawn with: the learner's `summary` (W and tau
    of its sampler), or, in a state without one, the posterior (which the sampler then used as it is)."""
    if isinstance(state, dict) and isinstance(state.get("summary"), dict):
        found = synergies_of(state["summary"])
        if found is not None:
            return found
    return synergies_of(state)


def _posterior_of(state: dict[str, Any] | None) -> Synergies | None:
    if not isinstance(state, dict):
        return None
    return synergies_of({k: v for k, v in state.items() if k != "summary"})


def groups_with_synergies(c: Comparison) -> list[tuple[int, Group, list[Synergies]]]:
    """The first GrouPS group of each design whose best session stores synergies at every iteration, as
    sampled (sampling_of)."""
    out, seen = [], set()
    for i, g in enumerate(c.groups):
        history = [sampling_of(s) for s in best_run(g).states]
        if g.algo == "groups" and g.tag not in seen and history and all(h is not None for h in history):
            seen.add(g.tag)
            out.append((i, g, history))
    return out


def _differs(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape != b.shape or not np.allclose(a, b, rtol=1e-3, atol=0.0)


def plot_synergies(c: Comparison) -> bytes | None:
    """Per design (its first GrouPS group, best session): the W the rollouts after the last iteration
    were drawn with; and tau and alpha over the iterations, every design in its colour, the posterior's
    tau beside the sampled one (thin, faint) where they differ."""
    rows = groups_with_synergies(c)
    if not rows:
        return None
    col = colours(c)
    fig = plt.figure(figsize=(max(10.0, 3.0 * len(rows)), 7.2), layout="constrained")
    top, bottom = fig.subfigures(2, 1, height_ratios=[1.0, 1.1])
    heat = top.subplots(1, len(rows), squeeze=False)[0]
    ax_t, ax_a = bottom.subplots(1, 2)
    lim = max(float(np.max(np.abs(h[-1].W))) for _, _, h in rows) or 1.0
    shown_posterior = False
    for ax, (i, g, history) in zip(heat, rows):
        W = history[-1].W
        im = ax.imshow(W, cmap="RdBu_r", vmin=-lim, vmax=lim, aspect="auto")
        ax.set_yticks(range(W.shape[0]), list(JOINTS[: W.shape[0]]) if W.shape[0] <= len(JOINTS) else None, fontsize=7)
        ax.set_xticks(range(W.shape[1]), [f"z{k + 1}" for k in range(W.shape[1])], fontsize=7)
        ax.set_title(f"W — {c.label(g)}", fontsize=7, color=col[g.tag])
        k = np.arange(len(history)) + 1
        tau, alpha = np.array([h.tau for h in history]), np.array([h.alpha for h in history])
        posterior = [_posterior_of(s) for s in best_run(g).states]
        if all(p is not None for p in posterior):
            post_tau = np.array([p.tau for p in posterior])
            if _differs(post_tau, tau):
                shown_posterior = True
                for m in range(min(tau.shape[1], post_tau.shape[1])):
                    ax_t.plot(
                        k,
                        post_tau[:, m],
                        ls=STYLES_BY_GROUP[m % 2],
                        marker="x",
                        ms=3,
                        lw=0.8,
                        alpha=0.5,
                        color=col[g.tag],
                        label=f"{c.label(g)}, group {m}, posterior",
                    )
        for m in range(tau.shape[1]):
            ax_t.plot(
                k,
                tau[:, m],
                ls=STYLES_BY_GROUP[m % 2],
                marker="o",
                ms=3,
                color=col[g.tag],
                label=f"{c.label(g)}, group {m}, sampled",
            )
        for m in range(alpha.shape[1]):
            for d in range(alpha.shape[2]):
                first = i == rows[0][0]  # one design's entries explain the styles and markers
                ax_a.plot(
                    k,
                    alpha[:, m, d],
                    ls=STYLES_BY_GROUP[m % 2],
                    marker=MARKERS[d % len(MARKERS)],
                    ms=3,
                    color=col[g.tag],
                    lw=1.0,
                    label=f"{c.label(g)}, group {m}, z{d + 1}" if first else None,
                )
    top.colorbar(im, ax=list(heat), fraction=0.03)
    top.suptitle(
        "GrouPS synergy weights W the rollouts after the last iteration were sampled with (joints x latent dimensions)",
        fontsize=9,
    )
    ax_t.set(
        xlabel="iteration",
        title="τ, noise precision sampled with" + (" (x: the posterior's)" if shown_posterior else ""),
    )
    ax_a.set(xlabel="iteration", title="α, relevance of each latent dimension (large = pruned)")
    # the legends name what the colours, line styles and markers mean, once each, beside the panels
    designs = [Line2D([], [], color=col[g.tag], lw=2, label=c.label(g)) for _, g, _ in rows]
    groups = [Line2D([], [], color="0.3", ls=STYLES_BY_GROUP[m], label=f"action group {m}") for m in range(2)]
    extra = [Line2D([], [], color="0.3", marker="x", ls="", label="posterior")] if shown_posterior else []
    latent = [
        Line2D([], [], color="0.3", marker=MARKERS[d % len(MARKERS)], ls="", label=f"z{d + 1}")
        for d in range(max(h[-1].alpha.shape[1] for _, _, h in rows))
    ]
    beside = {"fontsize": 7, "loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "frameon": False}
    ax_t.legend(handles=designs + groups + extra, **beside)
    ax_a.legend(handles=latent + groups, **beside)
    for ax in (ax_t, ax_a):
        log_scale(ax)
        ax.grid(alpha=0.3)
    return png_bytes(fig)
