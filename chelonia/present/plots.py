"""The report's plots as PNG bytes: one colour per design in every plot, a line style per configuration,
axes scaled to the data (never from 0 when all values are 26-28 cm), 95 % confidence intervals."""

from __future__ import annotations

import io
import json
import warnings
from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg", force=True)

import matplotlib.pyplot as plt  # noqa: E402 (the backend is chosen first)
import numpy as np  # noqa: E402
from matplotlib.ticker import LogFormatter  # noqa: E402
from scipy import stats  # noqa: E402

from chelonia.present.comparison import Comparison, Group, name_of  # noqa: E402
from chelonia.model.morphology import morphology_of
from learning.policy import PeriodicPolicy  # noqa: E402
from learning.runner import policy_for  # noqa: E402
from learning.protocol import JOINTS  # noqa: E402

STYLES = ("-", "--", ":", "-.")
MARKERS = ("o", "s", "^", "D", "v", "P")
CI_LEVEL = 0.95
BAND_FROM = 4  # sessions from which a group is drawn as its mean and CI band; fewer are drawn one by one
THIN = {"lw": 0.7, "alpha": 0.45}  # one session's line under its group's mean


def colours(c: Comparison) -> dict[str, str]:
    """One colour per design, in the order the designs were named, used by every plot."""
    return {tag: f"C{i % 10}" for i, tag in enumerate(c.designs)}


def env_styles(c: Comparison) -> dict[str, str]:
    """One line style per medium (environment), in the order the groups name them."""
    envs = list(dict.fromkeys(g.env for g in c.groups))
    return {env: STYLES[i % len(STYLES)] for i, env in enumerate(envs)}


def styles(c: Comparison) -> dict[int, tuple[str, str]]:
    """Line style and marker per group: the line style names the medium it learned in, the marker the
    rest of its configuration (algorithm, config, budget). With the colour per design every group of a
    comparison (design x medium x configuration) looks different from every other."""
    by_env = env_styles(c)
    kinds: dict[str, int] = {}
    out = {}
    for i, g in enumerate(c.groups):
        key = json.dumps({k: v for k, v in g.settings().items() if k != "env"}, sort_keys=True)
        n = kinds.setdefault(key, len(kinds))
        out[i] = (by_env[g.env], MARKERS[n % len(MARKERS)])
    return out


def legend_outside(fig, axes=None, ncol: int | None = None) -> None:
    """One legend for the whole figure, below the panels (never over the data): every labelled line of
    `axes` (all of the figure's) once."""
    handles, labels = [], []
    for ax in axes if axes is not None else fig.axes:
        for h, label in zip(*ax.get_legend_handles_labels()):
            if label not in labels:
                handles.append(h)
                labels.append(label)
    if handles:
        cols = ncol or min(3, len(labels))
        fig.legend(handles, labels, loc="outside lower center", ncol=cols, fontsize=8, frameon=False)


def mean_ci(m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Column mean, half-width of the Student-t confidence interval (NaN below 2 values), and n."""
    m = np.atleast_2d(np.asarray(m, dtype=float))
    n = np.isfinite(m).sum(axis=0)
    mean = np.full(m.shape[1], np.nan)
    half = np.full(m.shape[1], np.nan)
    for j in range(m.shape[1]):
        col = m[np.isfinite(m[:, j]), j]
        if len(col):
            mean[j] = col.mean()
        if len(col) > 1:
            half[j] = stats.t.ppf(0.5 + CI_LEVEL / 2, len(col) - 1) * col.std(ddof=1) / np.sqrt(len(col))
    return mean, half, n


def policy_of(design, config: dict | None = None) -> PeriodicPolicy:
    """The periodic policy a run of `design` with learner `config` (its basis, T, J) used."""
    return policy_for(SimpleNamespace(morphology=morphology_of(design)), config)


def best_run(g: Group):
    """The session with the best last mean-policy reward (the first one when none is valid)."""
    last = [r.curve[-1] if r.curve and r.curve[-1] is not None else -np.inf for r in g.runs]
    return g.runs[int(np.argmax(last))]


def text_as_written():
    """A context in which every text of the figures made (titles, legends, tick labels) is drawn as
    written: matplotlib's mathtext would read a user's label with `$...$` as TeX, or fail on one `$`."""
    return matplotlib.rc_context({"text.parse_math": False})


class PlainLogFormatter(LogFormatter):
    """Log-axis tick labels as plain numbers (10000, 0.001): matplotlib's default writes them as TeX
    (`$\\mathdefault{10^{4}}$`), which shows as raw text where figures are drawn without mathtext."""

    def __call__(self, x, pos=None) -> str:
        return f"{x:g}" if super().__call__(x, pos) else ""


def log_scale(ax) -> None:
    """A logarithmic y axis whose ticks, major and minor, read as plain numbers."""
    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(PlainLogFormatter())
    ax.yaxis.set_minor_formatter(PlainLogFormatter())


def png_bytes(fig) -> bytes:
    """The figure (made with layout="constrained") as PNG; the figure is closed."""
    buf = io.BytesIO()
    with warnings.catch_warnings():  # a panel too small for the layout engine is drawn as it is, not reported
        warnings.filterwarnings("ignore", message="constrained_layout not applied", category=UserWarning)
        fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def _band(
    ax, x, m: np.ndarray, colour: str, style: str, marker: str, label: str | None, floor: float = -np.inf
) -> None:
    """The mean line; under it the confidence band with BAND_FROM sessions or more (cut at `floor` for
    quantities that cannot go below it), or each session as a thin line with fewer (a t-interval of two
    sessions is as wide as it is uninformative)."""
    m = np.atleast_2d(m)
    mean, half, _ = mean_ci(m)
    ax.plot(x, mean, ls=style, marker=marker, ms=3, color=colour, label=label)
    sessions = int(np.isfinite(m).any(axis=1).sum())
    if sessions < BAND_FROM:
        if sessions > 1:
            for row in m:
                ax.plot(x, row, ls=style, color=colour, **THIN)
        return
    ok = np.isfinite(half)
    if ok.any():
        ax.fill_between(x[ok], np.maximum(mean - half, floor)[ok], (mean + half)[ok], color=colour, alpha=0.15, lw=0)


def spread_text(c: Comparison) -> str:
    """How the plots show the spread over sessions, for their titles."""
    fewest = min((len(g.runs) for g in c.groups), default=0)
    if fewest >= BAND_FROM:
        return f"mean and {CI_LEVEL:.0%} CI over sessions"
    return f"mean; sessions as thin lines below {BAND_FROM}, {CI_LEVEL:.0%} CI band from {BAND_FROM}"


def plot_curves(c: Comparison) -> bytes:
    envs = sorted({g.env for g in c.groups})
    col, sty = colours(c), styles(c)
    fig, axes = plt.subplots(1, len(envs), figsize=(5.6 * len(envs), 4.6), squeeze=False, layout="constrained")
    for ax, env in zip(axes[0], envs):
        for i, g in enumerate(c.groups):
            if g.env == env:
                m = g.matrix()
                _band(ax, (np.arange(m.shape[1]) + 1) * g.per_iteration, m, col[g.tag], *sty[i], c.label(g))
        ax.set(title=f"learning in {env}", xlabel="rollouts used", ylabel="mean-policy reward (cm)")
        ax.grid(alpha=0.3)
    fig.suptitle(f"learning curves: {spread_text(c)}", fontsize=10)
    legend_outside(fig)
    return png_bytes(fig)


def plot_last(c: Comparison) -> bytes:
    """Each group's last-iteration rewards: the sessions as dots, the mean with its CI; one panel per
    environment, each axis spanning its data, so differences of a centimetre show."""
    col, sty = colours(c), styles(c)
    envs = sorted({g.env for g in c.groups})
    rows = [[(i, g) for i, g in enumerate(c.groups) if g.env == env] for env in envs]
    fig, axes = plt.subplots(
        len(envs),
        1,
        figsize=(7.5, sum(0.5 * len(r) + 1.2 for r in rows)),
        squeeze=False,
        layout="constrained",
        height_ratios=[len(r) + 1 for r in rows],
    )
    for ax, env, row in zip(axes[:, 0], envs, rows):
        for y, (i, g) in enumerate(reversed(row)):
            last = g.last()
            ax.scatter(
                last,
                np.full(len(last), y) + np.linspace(-0.12, 0.12, len(last)),
                s=12,
                color=col[g.tag],
                alpha=0.6,
                zorder=3,
            )
            if len(last):
                mean, half, _ = mean_ci(last[:, None])
                ax.errorbar(
                    mean,
                    [y],
                    xerr=None if np.isnan(half[0]) or len(last) < BAND_FROM else half,
                    fmt=sty[i][1],
                    color=col[g.tag],
                    ms=8,
                    capsize=5,
                    zorder=4,
                    mfc="white",
                    mew=2,
                )
        ax.set_yticks(range(len(row)), [c.label(g, skip=("env",)) for _, g in reversed(row)], fontsize=8)
        ax.set_ylim(-0.6, len(row) - 0.4)
        ax.set_title(
            f"{env}: last iteration, sessions (dots), mean (ring), {CI_LEVEL:.0%} CI from {BAND_FROM} sessions",
            fontsize=9,
        )
        ax.grid(axis="x", alpha=0.3)
    axes[-1, 0].set_xlabel("last-iteration mean-policy reward (cm)")
    return png_bytes(fig)


def plot_transfer(c: Comparison) -> bytes | None:
    """One panel per medium executed on: the mean policies learned elsewhere, executed there (line style:
    the medium learned on), beside the groups learned there (faint), each design in its colour."""
    targets = sorted({env for g in c.groups for env in g.transfer_envs()})
    if not targets:
        return None
    col, sty = colours(c), styles(c)
    fig, axes = plt.subplots(1, len(targets), figsize=(5.6 * len(targets), 4.6), squeeze=False, layout="constrained")
    for ax, target in zip(axes[0], targets):
        for i, g in enumerate(c.groups):
            if g.env == target:
                m = g.matrix()
                x = (np.arange(m.shape[1]) + 1) * g.per_iteration
                label = f"{name_of(c.designs[g.tag])} learned on {target} itself (n={len(m)})"
                ax.plot(x, mean_ci(m)[0], ls=sty[i][0], color=col[g.tag], alpha=0.45, lw=1.0, label=label)
            elif target in g.transfer_envs():
                m = g.transfer_matrix(target)
                x = (np.arange(m.shape[1]) + 1) * g.per_iteration
                label = f"{name_of(c.designs[g.tag])} learned on {g.env} (n={len(m)})"
                _band(ax, x, m, col[g.tag], sty[i][0], sty[i][1], label)
        ax.set(
            title=f"executed on {target}",
            xlabel="rollouts used in the learning medium",
            ylabel="mean-policy reward (cm)",
        )
        ax.grid(alpha=0.3)
    fig.suptitle(
        f"transfer: each iteration's mean policy executed in another medium ({spread_text(c)}); faint: learned there",
        fontsize=10,
    )
    legend_outside(fig)
    return png_bytes(fig)


def plot_fins(c: Comparison) -> bytes:
    """Each design's fin outline at one scale (mm), its area, span and aspect ratio under it."""
    col = colours(c)
    fins = {tag: d.fin_outline() for tag, d in c.designs.items()}
    fig, axes = plt.subplots(
        1, len(c.designs), figsize=(2.9 * len(c.designs), 3.1), squeeze=False, layout="constrained", sharey=True
    )
    for ax, (tag, d) in zip(axes[0], c.designs.items()):
        fin = fins[tag]
        p = np.vstack([fin.points, fin.points[:1]])
        ax.fill(p[:, 0], p[:, 1], alpha=0.35, color=col[tag])
        ax.plot(p[:, 0], p[:, 1], lw=1.2, color=col[tag])
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{name_of(d)}\n{tag}", fontsize=8, color=col[tag])
        ax.set_xlabel(
            f"mm · area {fin.area_mm2 / 100:.1f} cm² · span {fin.span_mm:.0f} mm · AR {fin.aspect_ratio:.2f}",
            fontsize=7,
        )
        ax.tick_params(labelsize=6)
        ax.grid(alpha=0.2)
    return png_bytes(fig)


def per_joint_axes(ylabel: str):
    """A figure with one panel per joint, in the joint order."""
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True, layout="constrained")
    for j, ax in enumerate(axes.flat):
        ax.set(title=JOINTS[j], ylabel=ylabel)
        ax.grid(alpha=0.3)
    return fig, axes


def finish_per_joint(fig, axes, xlabel: str, title: str) -> bytes:
    for ax in axes[1]:
        ax.set_xlabel(xlabel)
    fig.suptitle(title)
    legend_outside(fig)
    return png_bytes(fig)


def plot_gait(c: Comparison) -> bytes | None:
    """The final mean policy of each group's best session: the joint targets over one cycle."""
    if not c.groups:
        return None
    col, sty = colours(c), styles(c)
    fig, axes = per_joint_axes("joint target (deg)")
    for i, g in enumerate(c.groups):
        run = best_run(g)
        policy = policy_of(c.designs[g.tag], g.config)
        q = policy.trajectories(np.asarray(run.mean_thetas[-1], dtype=float)[None])[0]
        q = np.degrees(np.vstack([q, q[:1]]))
        for j, ax in enumerate(axes.flat):
            ax.plot(
                np.arange(len(q)),
                q[:, j],
                ls=sty[i][0],
                color=col[g.tag],
                lw=1.5,
                label=c.label(g) if j == 0 else None,
            )
    return finish_per_joint(
        fig,
        axes,
        f"time step (one cycle of {policy.T})",
        "learned gait: the final mean policy of each group's best session",
    )


def plot_exploration(c: Comparison) -> bytes | None:
    """Exploration per joint: the spread of the sampled parameters around the mean at each iteration."""
    if not c.groups:
        return None
    col, sty = colours(c), styles(c)
    fig, axes = per_joint_axes("sample spread (rad, RMS over basis)")
    for i, g in enumerate(c.groups):
        n = max(len(r.exploration) for r in g.runs)
        stack = np.full((len(g.runs), n, 4), np.nan)
        for s, r in enumerate(g.runs):
            stack[s, : len(r.exploration)] = r.exploration
        for j, ax in enumerate(axes.flat):
            _band(
                ax,
                np.arange(n) + 1,
                stack[:, :, j],
                col[g.tag],
                sty[i][0],
                "",
                c.label(g) if j == 0 else None,
                floor=0.0,
            )
    return finish_per_joint(fig, axes, "iteration", f"exploration per joint over iterations ({spread_text(c)})")
