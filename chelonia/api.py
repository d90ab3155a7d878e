"""The three jobs from Python, one import:

    import chelonia
    a = chelonia.design(fin="caretta", label="loggerhead")
    b = chelonia.design(fin="natator", label="flatback", parent=a)
    runs = chelonia.learn(b, env="sim:poppy", sessions=5)
    chelonia.evaluate(runs, env="sim:desert")
    chelonia.compare([a, b], out="r.html")

Everything goes to the same home as the command line (`home=`, else $CHELONIA_HOME, else ./outputs), so
`chelonia runs` and `chelonia compare` see what Python made and the other way round. Bad input raises
chelonia.errors.UserError (DesignError for design parameters) with the one-line message the CLI prints.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable

from chelonia.jobs.codesign import Study, create_study, open_storage
from chelonia.errors import UserError
from chelonia.jobs.cluster import connect as connect_cluster
from chelonia.present.comparison import resolve
from chelonia.model.spec import CrawlerDesign
from chelonia.jobs.designs import load_design, new_design, set_lineage
from chelonia.store.home import writable_home
from chelonia.store.ledger import Ledger
from chelonia.jobs.evaluations import evaluate as evaluate_run
from chelonia.jobs.loop import create_runs, learn as learn_runs, resumable
from chelonia.store.owner import new_owner
from chelonia.present.report import default_out, group_rows, write_report
from chelonia.present.study_report import write_report as write_report_of_study

Target = CrawlerDesign | dict | str


def _tag(d: CrawlerDesign | str) -> str:
    return d.tag if isinstance(d, CrawlerDesign) else str(d)


def _name(target: Target) -> str:
    """A design's tag, a run's id (a run summary as returned by `learn`), or the text as given."""
    if isinstance(target, dict):
        return target["id"]
    return _tag(target)


def design(
    fin: str | Path | None = None,
    label: str | None = None,
    parent: CrawlerDesign | str | None = None,
    updates: dict[str, Any] | None = None,
    base: str | Path | None = None,
    force: bool = False,
    home: str | Path | None = None,
    **fin_options: Any,
) -> CrawlerDesign:
    """Generate and register a design (cut files, horns, BUILD.md) and return it, tag and all.
    `fin`: a library name or a traced outline file (fin_options: root=(x, y), tip=(x, y));
    `updates`: {"body.width_mm": 140, ...}; `base`: a TOML design file to start from. A design
    registered before keeps its first label and parent (change them with `relabel`)."""
    d = CrawlerDesign.from_toml(Path(base)) if base else CrawlerDesign()
    d = d.with_fin_and_updates(fin, updates or {}, **fin_options)
    d = d.with_label(label, _tag(parent) if parent is not None else None)
    with Ledger(writable_home(home)) as ledger:
        made = new_design(ledger, d, force=force)
        return load_design(ledger, made.rendered.tag)


def relabel(
    d: CrawlerDesign | str,
    label: str | None = None,
    parent: CrawlerDesign | str | None = None,
    home: str | Path | None = None,
) -> CrawlerDesign:
    """Change a design's label and/or parent (as `chelonia design label`)."""
    with Ledger(writable_home(home)) as ledger:
        return set_lineage(ledger, _tag(d), label, _tag(parent) if parent is not None else None)


def learn(
    d: CrawlerDesign | str | None = None,
    env: str = "sim:poppy",
    algo: str = "groups",
    sessions: int = 1,
    iterations: int = 10,
    rollouts: int = 20,
    seed: int = 0,
    workers: int = 1,
    scheduler: str | None = None,
    config: dict[str, Any] | None = None,
    home: str | Path | None = None,
    resume: str | None = None,
) -> list[dict[str, Any]]:
    """Learn a gait for a design: `sessions` runs with seeds seed .. seed + sessions - 1, or continue the
    interrupted run `resume` with its own options (as `chelonia learn --resume RUN`, by the same rules). Returns
    one summary per run: id, seed, status, mean_rewards (per iteration), best_mean_reward."""
    root = writable_home(home)
    owner = new_owner()  # holds the new runs from their creation until they are learned
    if scheduler:  # the cluster answers before a run is recorded
        scheduler = connect_cluster(scheduler)
    with Ledger(root) as ledger:
        if resume:
            row = resumable(ledger, resume, bool(config))
            if row["env"] == "hardware":
                raise UserError(
                    f"run {row['id']}: resume a robot run with `chelonia learn --resume {row['id']}`, "
                    f"which connects the robot"
                )
            run_ids = [row["id"]]
        elif d is None:
            raise UserError("learn: give a design, or resume=RUN")
        else:
            run_ids = create_runs(ledger, _tag(d), env, algo, seed, sessions, iterations, rollouts, config, owner=owner)
    return learn_runs(root, run_ids, workers, scheduler, owner=owner)


def codesign(
    d: CrawlerDesign | str | None = None,
    env: str | list[str] = "sim:poppy",
    budget: int = 40,
    sessions: int = 3,
    iterations: int = 10,
    rollouts: int = 20,
    seed: int = 0,
    objective: str = "mean",
    vary: list[str] | None = None,
    algo: str = "groups",
    workers: int = 1,
    resume: str | None = None,
    home: str | Path | None = None,
    pareto: str | None = None,
    scheduler: str | None = None,
    storage: str | None = None,
) -> dict[str, Any]:
    """Co-design fin and gait from design `d` (as `chelonia codesign`), or continue the study `resume`.
    Returns the study: its settings, candidates (params, tag, score, stderr, reason, runs, secondary)
    and the best (and its Pareto front when `pareto` names secondary objectives, e.g. "mass,torque"); the
    winner learned again on fresh seeds (`fresh`, the score to quote) and fins A-D (`baseline`), the
    verdict, the study's page (`page`, in HOME/reports/STUDY), and the Optuna storage the study is
    mirrored in (`storage`, an RDB URL; default sqlite:///HOME/studies/optuna.sqlite)."""
    root = writable_home(home)
    open_storage(storage, root)
    study_id = resume or create_study(
        root,
        _tag(d),
        [env] if isinstance(env, str) else list(env),
        algo,
        objective,
        budget,
        sessions,
        iterations,
        rollouts,
        seed,
        list(vary or []),
        pareto,
    )
    st = Study(root, study_id, workers, scheduler=scheduler, storage=storage)
    st.continue_()
    report = write_report_of_study(root, study_id, workers=workers, scheduler=scheduler, storage=storage)
    return {**report, "storage": st.storage_url}


def evaluate(
    runs: Iterable[Target] | Target, env: str = "sim:desert", repeats: int = 1, home: str | Path | None = None
) -> list[dict[str, Any]]:
    """Execute each iteration's mean policy of each run in `env` (the lab -> desert transfer)."""
    targets = [runs] if isinstance(runs, (dict, str)) else list(runs)
    with Ledger(writable_home(home)) as ledger:
        return [evaluate_run(ledger, ledger.run(_name(r))["id"], env, repeats) for r in targets]


def compare(
    targets: Iterable[Target] | Target,
    out: str | Path | None = None,
    home: str | Path | None = None,
    title: str = "chelonia — designs compared",
) -> dict[str, Any]:
    """Write the comparison report of designs and/or runs; returns the report's path, the files and the
    groups (each configuration's sessions, last-iteration mean and 95 % CI, transfer)."""
    names = [_name(t) for t in ([targets] if isinstance(targets, (CrawlerDesign, dict, str)) else targets)]
    root = writable_home(home)
    with Ledger(root) as ledger:
        comparison = resolve(ledger, names)
    paths = write_report(comparison, Path(out).resolve() if out else default_out(root, names), title)
    return {"report": paths["index.html"], "files": paths, "groups": group_rows(comparison), "notes": comparison.notes}
