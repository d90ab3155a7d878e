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


def colours(c: Comparison) -> dict[str, str]:
    """One colour per design, in the order the designs were named, used by every plot."""
    return {tag: f"C{i % 10}" for i, tag in enumerate(c.designs)}


def styles(c: Comparison) -> dict[int, tuple[str, str]]:
    """Line style and marker per group, one per configuration (the environment aside, which each plot
    shows apart): groups with the same settings look alike, whatever their design."""
    kinds: dict[str, int] = {}
    out = {}
    for i, g in enumerate(c.groups):
        key = json.dumps({k: v for k, v in g.settings().items() if k != "env"}, sort_keys=True)
        n = kinds.setdefault(key, len(kinds))
        out[i] = (STYLES[n % len(STYLES)], MARKERS[n % len(MARKERS)])
    return out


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
    """The mean line and its confidence band (cut at `floor` for quantities that cannot go below it)."""
    mean, half, _ = mean_ci(m)
    ax.plot(x, mean, ls=style, marker=marker, ms=3, color=colour, label=label)
    ok = np.isfinite(half)
    if ok.any():
        ax.fill_between(x[ok], np.maximum(mean - half, floor)[ok], (mean + half)[ok], color=colour, alpha=0.15, lw=0)


def plot_curves(c: Comparison) -> bytes:
    envs = sorted({g.env for g in c.groups})
    col, sty = colours(c), styles(c)
    fig, axes = plt.subplots(1, len(envs), figsize=(6.4 * len(envs), 4.3), squeeze=False, layout="constrained")
    for ax, env in zip(axes[0], envs):
        for i, g in enumerate(c.groups):
            if g.env == env:
                m = g.matrix()
                _band(
                    ax, (np.arange(m.shape[1]) + 1) * g.per_iteration, m, col[g.tag], *sty[i], c.label(g, skip=("env",))
                )
        ax.set(
            title=f"learning in {env}: mean and {CI_LEVEL:.0%} CI over sessions",
            xlabel="rollouts used",
            ylabel="mean-policy reward (cm)",
        )
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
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
                    xerr=None if np.isnan(half[0]) else half,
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
        ax.set_title(f"{env}: last iteration, sessions (dots), mean and {CI_LEVEL:.0%} CI", fontsize=9)
        ax.grid(axis="x", alpha=0.3)
    axes[-1, 0].set_xlabel("last-iteration mean-policy reward (cm)")
    return png_bytes(fig)


def plot_transfer(c: Comparison) -> bytes | None:
    rows = [(i, g, env) for i, g in enumerate(c.groups) for env in g.transfer_envs()]
    if not rows:
        return None
    col, sty = colours(c), styles(c)
    fig, ax = plt.subplots(figsize=(7.0, 4.3), layout="constrained")
    for i, g, env in rows:
        m = g.transfer_matrix(env)
        x = (np.arange(m.shape[1]) + 1) * g.per_iteration
        ax.plot(x, mean_ci(g.matrix())[0], ls=":", color=col[g.tag], alpha=0.7, label=f"{c.label(g)}, learned")
        _band(ax, x, m, col[g.tag], sty[i][0], sty[i][1], f"{c.label(g)} → {env} (n={len(m)})")
    ax.set(
        title=f"transfer: each iteration's mean policy executed elsewhere ({CI_LEVEL:.0%} CI)",
        xlabel="rollouts used in the learning environment",
        ylabel="mean-policy reward (cm)",
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return png_bytes(fig)


def plot_fins(c: Comparison) -> bytes:
    col = colours(c)
    fig, axes = plt.subplots(
        1, len(c.designs), figsize=(3.2 * len(c.designs), 2.9), squeeze=False, layout="constrained"
    )
    for ax, (tag, d) in zip(axes[0], c.designs.items()):
        fin = d.fin_outline()
        p = np.vstack([fin.points, fin.points[:1]])
        ax.fill(p[:, 0], p[:, 1], alpha=0.35, color=col[tag])
        ax.plot(p[:, 0], p[:, 1], lw=1.2, color=col[tag])
        ax.set_aspect("equal")
        ax.set_title(f"{name_of(d)}\n{tag}", fontsize=8)
        ax.text(
            0.02,
            0.02,
            f"area {fin.area_mm2 / 100:.1f} cm²\nspan {fin.span_mm:.0f} mm\nAR {fin.aspect_ratio:.2f}",
            transform=ax.transAxes,
            fontsize=7,
            va="bottom",
        )
        ax.set_xlabel("mm", fontsize=7)
        ax.tick_params(labelsize=6)
    return png_bytes(fig)


def per_joint_axes(ylabel: str):
    """A figure with one panel per joint, in the joint order."""
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True, layout="constrained")
    for j, ax in enumerate(axes.flat):
        ax.set(title=JOINTS[j], ylabel=ylabel)
        ax.grid(alpha=0.3)
    return fig, axes


def finish_per_joint(fig, axes, xlabel: str, title: str) -> bytes:
    for ax in axes[1]:
        ax.set_xlabel(xlabel)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(title)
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
                label=f"{c.label(g)}, best session" if j == 0 else None,
            )
    return finish_per_joint(fig, axes, f"time step (one cycle of {policy.T})", "learned gait: the final mean policy")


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
    return finish_per_joint(
        fig, axes, "iteration", f"exploration per joint over iterations (mean and {CI_LEVEL:.0%} CI over sessions)"
    )
