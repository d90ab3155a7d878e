"""What a comparison compares: designs, and their runs grouped by everything that makes runs comparable.

A group is the sessions of one study cell: the same design, environment, algorithm and config, budget
(iterations x rollouts) and simulator model version. Different groups are never averaged together;
they are different curves. Within a group, runs of the same seed are one experiment repeated: each seed
counts once (its first finished run, or its first run when none finished), the others are named as left out. Evaluations count only when complete, once per run and environment (the
latest complete one; its repeats are averaged per iteration).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from chelonia.model.spec import CrawlerDesign
from chelonia.jobs.designs import load_design
from chelonia.errors import UserError
from chelonia.store.ledger import Ledger, recorded_version
from fins.library import LETTERS


@dataclass
class RunData:
    """One run as the report needs it."""

    row: dict[str, Any]
    curve: list[float | None]  # mean-policy reward per finished iteration
    mean_thetas: list[list]  # per finished iteration, (4, J)
    states: list[dict[str, Any]]  # the learner's state after each iteration
    exploration: np.ndarray  # (iterations, joints): spread of the sampled parameters per joint
    transfer: dict[str, list[float | None]] = field(default_factory=dict)  # env -> per iteration

    @property
    def id(self) -> str:
        return self.row["id"]


@dataclass
class Group:
    tag: str
    env: str
    algo: str
    config: dict[str, Any]
    iterations: int
    rollouts: int
    sim_version: str | None
    runs: list[RunData] = field(default_factory=list)
    repeats: list[str] = field(default_factory=list)  # ids of runs left out: their seed is counted already

    @property
    def per_iteration(self) -> int:
        return self.rollouts + 1  # the samples and one execution of the mean policy

    @property
    def curves(self) -> list[list[float | None]]:
        return [r.curve for r in self.runs]

    def matrix(self, curves: list[list[float | None]] | None = None) -> np.ndarray:
        """(runs, iterations) with NaN where a run has no (valid) value; iterations = the budget."""
        curves = self.curves if curves is None else curves
        n = max([self.iterations, *(len(c) for c in curves)])
        return np.array(
            [[np.nan if v is None else v for v in c] + [np.nan] * (n - len(c)) for c in curves], dtype=float
        ).reshape(len(curves), n)

    def last(self) -> np.ndarray:
        m = self.matrix()
        return m[:, -1][np.isfinite(m[:, -1])]

    def transfer_matrix(self, env: str) -> np.ndarray:
        return self.matrix([r.transfer[env] for r in self.runs if env in r.transfer])

    def transfer_envs(self) -> list[str]:
        return sorted({e for r in self.runs for e in r.transfer})

    def settings(self) -> dict[str, Any]:
        """Everything that defines the group but the design."""
        out = {
            "env": self.env,
            "algo": self.algo,
            "budget": budget_text(self.iterations, self.per_iteration),
            **{f"{self.algo}.{k}": v for k, v in sorted(self.config.items())},
        }
        if self.sim_version:
            out["sim"] = self.sim_version
        return out


@dataclass
class Comparison:
    designs: dict[str, CrawlerDesign]
    groups: list[Group]
    diffs: list[tuple[str, str, list[tuple[str, Any, Any]]]]  # (tag, against, changes)
    folders: dict[str, str] = field(default_factory=dict)  # tag -> design folder
    notes: list[str] = field(default_factory=list)

    def varying(self) -> list[str]:
        """The settings that differ between groups: the ones a legend must name."""
        keys = list(dict.fromkeys(k for g in self.groups for k in g.settings()))
        return [k for k in keys if len({json.dumps(g.settings().get(k), sort_keys=True) for g in self.groups}) > 1]

    def distinguishing(self, g: Group, skip: tuple[str, ...] = ()) -> str:
        """The group's settings that differ between the groups here, e.g. "power · budget=5 × 21 rollouts"."""
        settings = g.settings()
        return " · ".join(
            f"{k}={settings.get(k, '-')}" if k not in ("env", "algo") else str(settings[k])
            for k in self.varying()
            if k not in skip
        )

    def label(self, g: Group, skip: tuple[str, ...] = ()) -> str:
        """The legend entry: the design's name, the distinguishing settings and the number of sessions."""
        parts = [name_of(self.designs[g.tag]), self.distinguishing(g, skip)]
        return " · ".join(p for p in parts if p) + f" (n={len(g.runs)})"


def budget_text(iterations: int, per_iteration: int) -> str:
    """The one way a budget is written, in tables, legends and summaries: iterations x rollouts per
    iteration (its samples and one execution of the mean policy), e.g. "10 × 21 rollouts"."""
    return f"{iterations} × {per_iteration} rollouts"


def name_of(d: CrawlerDesign) -> str:
    letter = LETTERS.get(d.fin.shape, "")
    return f"{d.label or d.fin.shape}" + (f" ({letter})" if letter and letter not in (d.label or "") else "")


def group_key(run: dict[str, Any]) -> tuple:
    config = dict(run["config"])
    sim_version = config.pop("sim_version", None) or recorded_version(run)
    return (
        run["tag"],
        run["env"],
        run["algo"],
        json.dumps(config, sort_keys=True),
        run["iterations"],
        run["rollouts"],
        sim_version,
    )


def one_per_seed(runs: list[RunData]) -> tuple[list[RunData], list[RunData]]:
    """(kept, left out): the first finished run of each seed (the first run of a seed none finished),
    in the given order, and the other runs of a seed already kept."""
    chosen: dict[int, RunData] = {}
    for r in runs:
        seed = r.row["seed"]
        if seed not in chosen or (chosen[seed].row["status"] != "finished" and r.row["status"] == "finished"):
            chosen[seed] = r
    kept = [r for r in runs if chosen[r.row["seed"]] is r]
    return kept, [r for r in runs if chosen[r.row["seed"]] is not r]


def complete_evaluations(
    ledger: Ledger, run_id: str, iterations: int, version: str | None = None
) -> dict[str, list[float | None]]:
    """env -> mean reward per iteration over the repeats of the latest complete evaluation in that env.
    An evaluation killed part-way (not finished, or fewer results than repeats x iterations) is ignored,
    and so is one in a simulator of another model than `version` (the run's, when it ran in one)."""
    latest: dict[str, dict] = {}
    for ev in ledger.evaluations(run_id):  # oldest first
        ks = {r["k"] for r in ev["results"]}
        other_model = version is not None and recorded_version(ev) not in (None, version)
        if ev["status"] == "finished" and len(ev["results"]) == ev["repeats"] * len(ks) and ks and not other_model:
            latest[ev["env"]] = ev
    out = {}
    for env, ev in latest.items():
        per_k: dict[int, list[float]] = {}
        for r in ev["results"]:
            if r["reward"] is not None:
                per_k.setdefault(r["k"], []).append(r["reward"])
        out[env] = [float(np.mean(per_k[k])) if k in per_k else None for k in range(iterations)]
    return out


def exploration(ledger: Ledger, run_id: str, iterations: int) -> np.ndarray:
    """(iterations, joints): the RMS over basis functions of the standard deviation of the sampled
    parameters around their mean, per joint: how widely the learner explores each joint."""
    thetas: dict[int, list] = {}
    for r in ledger.rollouts(run_id):
        if r["kind"] == "sample" and r["attempt"] == 0:
            thetas.setdefault(r["k"], []).append(r["theta"])
    rows = []
    for k in range(iterations):
        t = np.asarray(thetas.get(k, []), dtype=float)
        rows.append(
            np.sqrt(np.mean(t.std(axis=0) ** 2, axis=-1))
            if t.ndim == 3 and len(t) > 1
            else np.full(t.shape[1] if t.ndim == 3 else 4, np.nan)
        )
    return np.array(rows)


def run_data(ledger: Ledger, run: dict[str, Any]) -> RunData | None:
    its = ledger.iterations(run["id"])
    if not its:
        return None
    return RunData(
        run,
        [i["mean_reward"] for i in its],
        [i["mean_theta"] for i in its],
        [i["state"] for i in its],
        exploration(ledger, run["id"], len(its)),
        complete_evaluations(ledger, run["id"], len(its), recorded_version(run)),
    )


def _runs_of(ledger: Ledger, targets: list[str]) -> tuple[list[str], list[dict[str, Any]]]:
    tags: list[str] = []
    runs: dict[str, dict[str, Any]] = {}
    for t in targets:
        try:
            row = ledger.design(t)
        except UserError as e:
            if "ambiguous" in str(e):
                raise
            row = None
        if row is not None:
            tags.append(row.tag)
            runs.update((r["id"], r) for r in ledger.runs(row.tag))
            continue
        try:
            run = ledger.run(t)
        except UserError as e:
            if "ambiguous" in str(e):
                raise
            raise UserError(f"compare: {t!r} is neither a design tag nor a run id in {ledger.path}") from None
        runs[run["id"]] = run
        tags.append(run["tag"])
    return list(dict.fromkeys(tags)), list(runs.values())


def resolve(ledger: Ledger, targets: list[str]) -> Comparison:
    """Designs and their runs from tags or run ids (any unique prefix), each run counted once."""
    if not targets:
        raise UserError("compare: name at least one design tag or run id")
    tags, runs = _runs_of(ledger, targets)
    runs.sort(key=lambda r: (r["created"], r["id"]))
    designs = {t: load_design(ledger, t) for t in tags}
    groups: dict[tuple, Group] = {}
    for run in runs:
        data = run_data(ledger, run)
        if data is None:
            continue
        key = group_key(run)
        g = groups.get(key)
        if g is None:
            config = {k: v for k, v in run["config"].items() if k != "sim_version"}
            g = groups[key] = Group(
                run["tag"], run["env"], run["algo"], config, run["iterations"], run["rollouts"], key[-1]
            )
        g.runs.append(data)
    for g in groups.values():
        g.runs, left_out = one_per_seed(g.runs)
        g.repeats = [r.id for r in left_out]
    if not groups and len(designs) < 2:
        raise UserError(
            f"compare: nothing to compare: no run of {', '.join(tags)} has finished an iteration "
            f"(start one with `chelonia learn {tags[0]}`)"
        )
    ordered = sorted(
        groups.values(),
        key=lambda g: (
            g.env,
            tags.index(g.tag),
            g.algo,
            g.iterations,
            g.rollouts,
            json.dumps(g.config, sort_keys=True),
        ),
    )
    diffs = []
    for t in tags[1:]:
        against = designs[t].parent if designs[t].parent in designs else tags[0]
        diffs.append((t, against, designs[against].diff(designs[t])))
    c = Comparison(designs, ordered, diffs, {t: ledger.design(t).folder for t in tags})
    designs_per_setting: dict[str, set[str]] = {}
    for g in ordered:
        designs_per_setting.setdefault(json.dumps(g.settings(), sort_keys=True), set()).add(g.tag)
    if len(designs) > 1 and ordered and all(len(t) < 2 for t in designs_per_setting.values()):
        c.notes.append(
            "no two designs share a configuration (environment, algorithm, config, budget): "
            "their curves are shown side by side, not as a like-for-like comparison"
        )
    repeats = [rid for g in ordered for rid in g.repeats]
    if repeats:
        c.notes.append(
            f"{len(repeats)} run{'s' if len(repeats) > 1 else ''} left out: each repeats the seed of "
            f"a run in its group, the same experiment, which counts once ({', '.join(repeats)})"
        )
    if not ordered:
        c.notes.append("no run has finished an iteration: the designs are compared by geometry only")
    return c
