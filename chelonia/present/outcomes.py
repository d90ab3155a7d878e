"""The study's two outcome tables, read off a comparison:

- the fins ranked on each medium: the last-iteration reward of the sessions learned there, mean and
  95 % confidence interval (Student's t over sessions), and whether a fin's interval overlaps the next
  one's (then the order between them is not established by these sessions); fins are ranked only
  against fins learned with the same learner (algorithm, config and budget): two budgets of one fin
  are two rankings, never two places in one;
- the transfer matrix: for every design and learner configuration that has results in more than one
  environment, the last iteration's mean policy learned on one environment (rows) executed on another
  (columns); the diagonal is the learning environment itself.

Groups differ in algorithm or configuration only when the study has them; each is its own entry.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from chelonia.present.comparison import Comparison, Group, name_of
from chelonia.present.page import Table, table
from chelonia.markdown_text import escape as md_escape
from chelonia.present.plots import CI_LEVEL, mean_ci


@dataclass(frozen=True)
class Cell:
    """Last-iteration rewards of the sessions of one cell: mean, CI half-width (None below 2), n."""

    mean: float | None
    ci: float | None
    n: int

    @classmethod
    def of(cls, values: np.ndarray) -> "Cell":
        values = np.asarray(values, dtype=float)
        values = values[np.isfinite(values)]
        if not len(values):
            return cls(None, None, 0)
        mean, half, _ = mean_ci(values[:, None])
        return cls(float(mean[0]), None if np.isnan(half[0]) else float(half[0]), int(len(values)))

    def text(self) -> str:
        if self.mean is None:
            return "-"
        return f"{self.mean:.2f}" + (f" ± {self.ci:.2f}" if self.ci is not None else "") + f" (n={self.n})"

    def as_dict(self) -> dict:
        return {
            "mean": None if self.mean is None else round(self.mean, 3),
            "ci95": None if self.ci is None else round(self.ci, 3),
            "n": self.n,
        }


def _last_transfer(g: Group, env: str) -> np.ndarray:
    """Per session, the reward in `env` of the mean policy of the session's last finished iteration."""
    out = []
    for r in g.runs:
        values = r.transfer.get(env)
        k = len(r.curve) - 1
        out.append(np.nan if values is None or k >= len(values) or values[k] is None else values[k])
    return np.array(out, dtype=float)


def _learner(c: Comparison, g: Group) -> str:
    """What tells the groups of one design apart besides the environment: algorithm, config, budget."""
    return c.distinguishing(g, skip=("env",))


def ranking(c: Comparison) -> dict[str, list[dict]]:
    """env -> the groups learned there, in one block per learner (algorithm, config, budget) in the order
    the groups name them, best mean first within a block, ranked within it; `overlaps_next` when the CIs
    of neighbours in a block meet."""
    out: dict[str, list[dict]] = {}
    for env in sorted({g.env for g in c.groups}):
        blocks: dict[str, list[dict]] = {}
        for g in c.groups:
            if g.env == env:
                blocks.setdefault(_learner(c, g), []).append(
                    {
                        "design": g.tag,
                        "name": name_of(c.designs[g.tag]),
                        "learner": _learner(c, g),
                        "cell": Cell.of(g.last() if len(g.last()) else []),
                    }
                )
        out[env] = []
        for rows in blocks.values():
            rows.sort(key=lambda r: -np.inf if r["cell"].mean is None else -r["cell"].mean)
            for a, b in zip(rows, rows[1:]):
                ca, cb = a["cell"], b["cell"]
                a["overlaps_next"] = (
                    None
                    if ca.ci is None or cb.ci is None or cb.mean is None
                    else bool(ca.mean - ca.ci <= cb.mean + cb.ci)
                )
            for rank, r in enumerate(rows, 1):
                r["rank"] = rank
            out[env] += rows
    return out


def ranking_blocks(c: Comparison) -> list[tuple[str, str, list[dict]]]:
    """(env, learner, rows) per ranking: one for each medium and learner."""
    out = []
    for env, rows in ranking(c).items():
        for learner in dict.fromkeys(r["learner"] for r in rows):
            out.append((env, learner, [r for r in rows if r["learner"] == learner]))
    return out


def transfer(c: Comparison) -> tuple[list[str], list[dict]]:
    """(environments, rows): one row per (design, learner, learned-on environment) whose design has
    results in at least two environments; row["cells"][env] is a Cell."""
    envs = sorted({g.env for g in c.groups} | {e for g in c.groups for e in g.transfer_envs()})
    by_design: dict[tuple[str, str], list[Group]] = {}
    for g in c.groups:
        key = (g.tag, json.dumps({k: v for k, v in g.settings().items() if k != "env"}, sort_keys=True))
        by_design.setdefault(key, []).append(g)
    rows = []
    for (tag, _), groups in by_design.items():
        reached = {g.env for g in groups} | {e for g in groups for e in g.transfer_envs()}
        if len(reached) < 2:
            continue
        for g in sorted(groups, key=lambda g: g.env):
            cells = {
                env: Cell.of(g.last()) if env == g.env else Cell.of(_last_transfer(g, env))
                for env in envs
                if env == g.env or env in g.transfer_envs()
            }
            rows.append(
                {
                    "design": tag,
                    "name": name_of(c.designs[tag]),
                    "learner": _learner(c, g),
                    "learned_on": g.env,
                    "cells": cells,
                }
            )
    return envs, rows


def as_dict(c: Comparison) -> dict:
    """Both tables as plain data (for --json and results files)."""
    envs, rows = transfer(c)
    return {
        "ranking": {
            env: [{**{k: v for k, v in r.items() if k != "cell"}, **r["cell"].as_dict()} for r in rs]
            for env, rs in ranking(c).items()
        },
        "transfer": {
            "envs": envs,
            "rows": [
                {
                    **{k: v for k, v in r.items() if k != "cells"},
                    "cells": {e: cell.as_dict() for e, cell in r["cells"].items()},
                }
                for r in rows
            ],
        },
    }


def _with_learner(c: Comparison) -> bool:
    """Whether the groups differ in anything but the environment (then each row names its learner)."""
    return any(_learner(c, g) for g in c.groups)


def _ranking_title(env: str, learner: str) -> str:
    return f"Fins ranked on {env}" + (f" with {learner}" if learner else "")


def markdown(c: Comparison) -> str:
    """Both tables in markdown, with what they mean in one line each."""
    ci = f"{CI_LEVEL:.0%} CI"
    named = _with_learner(c)

    def learner(r: dict) -> str:
        return f" {md_escape(r['learner']) or '-'} |" if named else ""

    out = []
    for env, learned, rows in ranking_blocks(c):
        out += [
            f"**{md_escape(_ranking_title(env, learned))}** — last-iteration mean-policy reward (cm), mean ± {ci} "
            "over sessions; '≈ next' where the intervals of neighbours overlap",
            "",
            "| rank | design | reward (cm) | |",
            "|---:|---|---:|---|",
        ]
        for r in rows:
            tie = "≈ next" if r.get("overlaps_next") else ""
            out.append(f"| {r['rank']} | {md_escape(r['name'])} `{r['design']}` | {r['cell'].text()} | {tie} |")
        out.append("")
    envs, rows = transfer(c)
    if rows:
        out += [
            f"**Transfer matrix** — learned on (row) × executed on (column): the last iteration's mean policy, "
            f"reward (cm), mean ± {ci} over sessions",
            "",
            "| design |"
            + (" learner |" if named else "")
            + " learned on | "
            + " | ".join(f"on {e}" for e in envs)
            + " |",
            "|---|" + ("---|" if named else "") + "---|" + "---:|" * len(envs),
        ]
        for r in rows:
            cells = " | ".join(r["cells"][e].text() if e in r["cells"] else "-" for e in envs)
            out.append(f"| {md_escape(r['name'])} `{r['design']}` |{learner(r)} {r['learned_on']} | {cells} |")
        out.append("")
    return "\n".join(out)


def tables(c: Comparison) -> list[tuple[str, str, Table]]:
    """Both tables for a page: (title, caption, table) each."""
    ci = f"{CI_LEVEL:.0%} CI"
    named = _with_learner(c)
    parts = []
    for env, learned, rows in ranking_blocks(c):
        t = table(("rank", "num"), "design", ("reward (cm)", "num"), "")
        for r in rows:
            t.add(r["rank"], f"{r['name']} {r['design']}", r["cell"].text(), "≈ next" if r.get("overlaps_next") else "")
        parts.append(
            (
                _ranking_title(env, learned),
                f"Last-iteration mean-policy reward (cm), mean ± {ci} over sessions; ≈ next where neighbouring "
                "intervals overlap.",
                t,
            )
        )
    envs, rows = transfer(c)
    if rows:
        t = table(
            "design", *(["learner"] if named else []), "learned on", *((f"executed on {e} (cm)", "num") for e in envs)
        )
        for r in rows:
            t.add(
                f"{r['name']} {r['design']}",
                *([r["learner"] or "-"] if named else []),
                r["learned_on"],
                *(r["cells"][e].text() if e in r["cells"] else "-" for e in envs),
            )
        parts.append(
            (
                "Transfer matrix",
                f"Learned on (row) × executed on (column): the last iteration's mean policy, reward (cm), mean ± "
                f"{ci} over sessions.",
                t,
            )
        )
    return parts
